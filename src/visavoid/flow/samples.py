"""Optical-flow training samples: the VFF expert drives, flow fields are paired with its
headings (the optical-flow paper's data collection, Sections 2.2 and 4.2).

Episodes run the expert with one of the 12 wall-following strengths on the left or right
wall. Every `1 / sample_hz` s of simulated time, and at every moment the expert's fail-safe
fires, the flow over the last control step (0.1 s) is computed and stored with the expert's
heading (or fail-safe decision) for that moment, unfiltered and unmirrored, as
a dataset of the foundation's format (one HDF5 file per episode, no images, the flow features
and flags under `extra/`). `load_flow_samples` applies the paper's filters and mirroring:

- samples driven slower than 150 mm/s, turning faster than 30 °/s, or with more than 150
  unmatched flow points are removed;
- samples whose label is the expert's stop-and-turn fail-safe are left out (the paper's
  model) or kept as recovery-left/right labels (the recovery variant);
- every field is mirrored about its vertical axis, with the mirrored heading.

>>> spec = EpisodeSpec(world="office", world_seed=0, start=0, seconds=2.0)
>>> samples = collect_episode(spec)
>>> samples["features"].shape[1], len(samples["heading_deg_s"]) >= 5
(1536, True)
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from visavoid._validation import check_range
from visavoid.runtime.pool import imap

MODE_DRIVE, MODE_FAILSAFE = 0, 1
RECOVERY_NONE, RECOVERY_LEFT, RECOVERY_RIGHT = 0, 1, 2  # the NNOA model's recovery labels
_SIDES = {"left": 1, "right": -1, None: 0}


@dataclass(frozen=True)
class SampleFilter:
    """The paper's sample filters (Section 4.2).

    Attributes:
        min_speed_m_s: samples driven slower than this are removed (paper: 150 mm/s).
        max_rotation_deg_s: samples turning faster than this are removed (paper: 30 °/s).
        max_unmatched: samples with more unmatched flow points are removed (paper: 150),
            counted as the paper counts them: the points the backend lost
            (`FlowField.lost`; LK's forward-backward check and motion bound, which the
            paper's LK did not have, leave them out of the field but not of this count).
    """

    min_speed_m_s: float = 0.15
    max_rotation_deg_s: float = 30.0
    max_unmatched: int = 150


@dataclass(frozen=True)
class EpisodeSpec:
    """One collection episode.

    Attributes:
        world, world_seed: where.
        start: start-pose index or `(x_m, y_m, yaw_rad)`.
        strength: wall-following gain, a fraction of the yaw-rate limit (0: plain VFF).
        side: the wall followed, "left" or "right" (None with strength 0).
        seconds: simulated duration, s (the episode ends early at a collision).
        sample_hz: samples per simulated second.
        seed: robot seed.
        flow: the flow pipeline's config (`FlowConfig`; None for the default).
        driver: path of an NNOA model (`visavoid train nnoa`) that drives the robot while the
            expert only labels (dataset aggregation, DAgger); None: the expert drives.
        driver_options: keyword options of the driver's `NNOAPolicy` (e.g.
            `{"recovery_votes": 3}`).
    """

    world: str = "office"
    world_seed: int = 0
    start: int | tuple[float, float, float] = 0
    strength: float = 0.0
    side: str | None = None
    seconds: float = 60.0
    sample_hz: float = 3.0
    seed: int = 0
    flow: object = None
    driver: str | None = None
    driver_options: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_range("EpisodeSpec", "seconds", self.seconds, 0.0, low_open=True)
        check_range("EpisodeSpec", "sample_hz", self.sample_hz, 0.0, 10.0, low_open=True)


def collect_episode(spec: EpisodeSpec, robot=None) -> dict[str, np.ndarray]:
    """Drive one episode with the VFF expert (or `spec.driver`, the expert labelling) and
    return its samples.

    Args:
        spec: the episode.
        robot: a `SimRobot` already built for `spec.world` / `spec.world_seed` (reused across
            episodes by the workers), or None to build one.

    Returns:
        Arrays with one row per sample: `features` (n, 1536) float32 polar flow,
        `heading_deg_s` (n,) the expert's yaw-rate command for that moment, `mode` (n,)
        `MODE_DRIVE` or `MODE_FAILSAFE`, `turn_side` (n,) +1 left / -1 right / 0,
        `speed_m_s` (n,) forward speed over the flow interval, `rotation_deg_s` (n,) gyro
        yaw rate over it, `unmatched` (n,), `t_s` (n,), `pose` (n, 3), and `collided` (1,).
    """
    from visavoid.flow.optical_flow import FlowConfig, FlowPipeline
    from visavoid.flow.vff import VFFNavigator
    from visavoid.runtime import Labeller, rollout
    from visavoid.sim.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world
    from visavoid.tasks import DriveTask

    own = robot is None
    if own:
        robot = make_sim_robot(make_world(spec.world, spec.world_seed), "pioneer", seed=spec.seed)
    try:
        cfg = robot.config
        vff = VFFNavigator.for_robot(cfg, wall_follow_gain=spec.strength, wall_side=spec.side)
        pipe = FlowPipeline(cfg.cameras, spec.flow or FlowConfig())
        hooks: list = []
        policy = vff  # the expert drives ...
        if spec.driver is not None:  # ... or the network drives and the expert labels
            from visavoid.flow.policy import NNOAPolicy

            options = {"speed_m_s": vff.config.speed_m_s, **spec.driver_options}
            policy = NNOAPolicy(cfg, spec.driver, **options)
            policy.reset(spec.seed)
            hooks.append(Labeller(vff.label))
        sampler = _FlowSampler(spec, vff, pipe, cfg.control_period_s, hooks[0] if hooks else None)
        n_steps = round(spec.seconds / cfg.control_period_s)
        reset = {"seed": spec.seed, "start": spec.start}
        if n_steps < 1:
            robot.reset(**reset)
        else:
            task = DriveTask(n_steps, reset=reset)
            rollout(robot, policy, task, hooks=[*hooks, sampler])
        return sampler.arrays()
    finally:
        if own:
            robot.close()


class _FlowSampler:
    """The rollout hook of `collect_episode`: every `1 / sample_hz` s, and when the
    fail-safe fires, the flow from the previous observation to this one with the expert's
    label for this one.

    The label of a step's observation is the action (the expert drives) or the
    `labeller`'s (another driver). The last observation of an episode that ran out of
    time is never acted on; `on_end` asks the expert for its label.
    """

    def __init__(self, spec: EpisodeSpec, vff, pipe, period: float, labeller=None):
        self.spec, self.vff, self.pipe, self.period = spec, vff, pipe, period
        self.labeller = labeller
        self.rows: dict[str, list] = {k: [] for k in _ROWS}
        self.collided = False
        self.next_sample = 1

    def on_step(self, step) -> None:
        if self.labeller is None:
            label, mode, side = step.action, step.info["mode"], step.info["turn_side"]
        else:
            label, mode, side = (
                self.labeller.last,
                self.vff.info["mode"],
                self.vff.info["turn_side"],
            )
        if step.index > 0:
            self._sample(step.index, step.observation, label, mode, side)
        self.before, self.executed, self.mode = step.observation, step.executed, mode

    def on_end(self, last, error) -> None:
        if error is not None or last is None:
            return
        obs = last.next_observation
        if obs.truth.collision:
            self.collided = True
            return
        label = self.vff.act(obs) if self.labeller is None else self.vff.label(obs)
        self._sample(last.index + 1, obs, label, self.vff.info["mode"], self.vff.info["turn_side"])

    def _sample(self, k: int, obs, label, mode: str, side) -> None:
        """The sample of the observation `obs` after `k` steps, if one is due."""
        spec, period, rows = self.spec, self.period, self.rows
        periodic = math.floor(k * period * spec.sample_hz + 1e-9) >= self.next_sample
        # the moment the fail-safe fires is a sample too: the recovery variant learns it,
        # and a 3 Hz clock alone would catch only about a third of these moments
        onset = mode == "failsafe" and self.mode == "drive"
        if not (periodic or onset):
            return
        self.next_sample += periodic
        before = self.before
        yaw_rate = (float(before.gyro_rad_s[2]) + float(obs.gyro_rad_s[2])) / 2
        self.pipe.reset()
        self.pipe.step(before.images, 0.0, period)
        flow = self.pipe.step(obs.images, yaw_rate, period)
        rows["features"].append(flow.features())
        rows["heading_deg_s"].append(math.degrees(label.w_rad_s))
        rows["mode"].append(MODE_FAILSAFE if mode == "failsafe" else MODE_DRIVE)
        rows["turn_side"].append(_SIDES[side])
        rows["speed_m_s"].append(self.executed.v_m_s)
        rows["rotation_deg_s"].append(math.degrees(yaw_rate))
        rows["unmatched"].append(flow.lost)  # the paper's count (`FlowField.lost`)
        rows["t_s"].append(obs.t_s)
        rows["pose"].append(obs.truth.pose)

    def arrays(self) -> dict[str, np.ndarray]:
        rows = self.rows
        dtypes = {
            "features": np.float32,
            "mode": np.uint8,
            "turn_side": np.int8,
            "unmatched": np.int32,
            "pose": np.float64,
            "t_s": np.float64,
        }
        out = {k: np.asarray(v, dtype=dtypes.get(k, np.float32)) for k, v in rows.items()}
        if not rows["features"]:
            out["features"] = np.zeros((0, 1536), np.float32)
            out["pose"] = np.zeros((0, 3))
        out["collided"] = np.array([self.collided])
        return out


_ROWS = (
    "features",
    "heading_deg_s",
    "mode",
    "turn_side",
    "speed_m_s",
    "rotation_deg_s",
    "unmatched",
    "t_s",
    "pose",
)


def plan_episodes(
    n: int,
    *,
    world: str = "office",
    world_seed: int = 0,
    starts_per_world: int = 8,
    seconds: float = 60.0,
    sample_hz: float = 3.0,
    seed: int = 0,
    flow=None,
    driver: str | None = None,
    driver_options: dict | None = None,
) -> list[EpisodeSpec]:
    """`n` episodes cycling through the 12 wall-following strengths and both walls (plus plain
    VFF every 25th episode), over world seeds `world_seed, world_seed + 1, ...` with
    `starts_per_world` start poses each; the strength and side order is shuffled by `seed`.
    """
    from visavoid.flow.vff import WALL_FOLLOW_STRENGTHS

    rng = np.random.default_rng(seed)
    draws = [(s, side) for s in WALL_FOLLOW_STRENGTHS for side in ("left", "right")]
    specs = []
    for i in range(n):
        if i % len(draws) == 0:
            order = rng.permutation(len(draws))
        strength, side = draws[order[i % len(draws)]]
        if i % 25 == 24:
            strength, side = 0.0, None
        specs.append(
            EpisodeSpec(
                world=world,
                world_seed=world_seed + i // starts_per_world,
                start=i % starts_per_world,
                strength=strength,
                side=side,
                seconds=seconds,
                sample_hz=sample_hz,
                seed=seed * 100_003 + i,
                flow=flow,
                driver=driver,
                driver_options=dict(driver_options or {}),
            )
        )
    return specs


def _run_group(specs: Sequence[EpisodeSpec]) -> list[dict[str, np.ndarray]]:
    """Worker: episodes sharing one world, on one robot."""
    from visavoid.sim.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world

    first = specs[0]
    with make_sim_robot(
        make_world(first.world, first.world_seed), "pioneer", seed=first.seed
    ) as robot:
        return [collect_episode(s, robot) for s in specs]


def collect(
    specs: Sequence[EpisodeSpec], *, workers: int = 2, episodes_per_task: int = 2
) -> Iterator[tuple]:
    """Run `specs` in worker processes, yielding `(spec, samples)` in spec order.

    Consecutive episodes of one world go to a worker together (at most
    `episodes_per_task`), sharing its robot. Closing the generator early cancels the episodes
    not yet started.
    """
    check_range("collect", "workers", workers, 1, kind=int)
    groups: list[list[EpisodeSpec]] = []
    for spec in specs:
        last = groups[-1] if groups else None
        if (
            last
            and len(last) < episodes_per_task
            and (last[0].world, last[0].world_seed) == (spec.world, spec.world_seed)
        ):
            last.append(spec)
        else:
            groups.append([spec])
    done = imap(_run_group, groups, workers=workers)  # the one pool (`runtime.pool`)
    try:
        for group, samples in zip(groups, done, strict=True):
            yield from zip(group, samples, strict=True)
    finally:
        done.close()  # cancels the groups not started


def usable(
    samples: dict[str, np.ndarray], filt: SampleFilter = SampleFilter(), *, recovery: bool = False
) -> np.ndarray:
    """(n,) bool: the samples that pass the paper's filters; fail-safe labels only with
    `recovery`."""
    ok = (
        (samples["speed_m_s"] >= filt.min_speed_m_s)
        & (np.abs(samples["rotation_deg_s"]) <= filt.max_rotation_deg_s)
        & (samples["unmatched"] <= filt.max_unmatched)
    )
    if not recovery:
        ok &= samples["mode"] == MODE_DRIVE
    return ok


# ------------------------------------------------------------------------------ storage
FIELDS = ("heading_deg_s", "mode", "turn_side", "speed_m_s", "rotation_deg_s", "unmatched")


def sample_meta(robot_config, flow_config, sample_hz: float):
    """The `DatasetMeta` of a flow-sample dataset."""
    from dataclasses import asdict

    from visavoid.data.dataset import DatasetMeta
    from visavoid.robot.interfaces import Observation

    example = Observation(t_s=0.0, images={}, gyro_rad_s=np.zeros(3, np.float32))
    extras = {
        "flow": np.zeros(1536, np.float32),
        "heading_deg_s": np.float32(0),
        "mode": np.uint8(0),
        "turn_side": np.int8(0),
        "speed_m_s": np.float32(0),
        "rotation_deg_s": np.float32(0),
        "unmatched": np.int32(0),
        "pose": np.zeros(3, np.float64),
    }
    return DatasetMeta.from_observation(
        example,
        robot=robot_config.name,
        action_names=["v_m_s", "w_rad_s"],
        robot_config=robot_config.to_dict(),
        extras=extras,
        label_semantics={
            "kind": "optical-flow samples",
            "flow": "polar flow features: 768 magnitudes then 768 directions (px per 0.1 s)",
            "heading_deg_s": "the VFF expert's yaw-rate command for the sample, deg/s",
            "mode": {"0": "drive", "1": "fail-safe (stop and turn)"},
            "turn_side": {"1": "left", "-1": "right", "0": "none"},
            "flow_config": {
                k: (v if not isinstance(v, float) or math.isfinite(v) else None)
                for k, v in asdict(flow_config).items()
            },
            "sample_hz": sample_hz,
        },
    )


def write_episode(rec, spec: EpisodeSpec, samples: dict[str, np.ndarray]) -> int:
    """Store one episode's samples with `Recorder` `rec`; return the episode index."""
    from visavoid.robot.interfaces import Command, Observation

    attrs = {
        "world": spec.world,
        "world_seed": spec.world_seed,
        "start": str(spec.start),
        "strength": spec.strength,
        "side": str(spec.side),
        "seed": spec.seed,
        "driver": str(spec.driver or "expert"),
        "collided": bool(samples["collided"][0]),
    }
    with rec.episode(**attrs) as ep:
        for i in range(len(samples["t_s"])):
            obs = Observation(
                t_s=float(samples["t_s"][i]),
                images={},
                gyro_rad_s=np.array([0, 0, math.radians(samples["rotation_deg_s"][i])], np.float32),
            )
            w = math.radians(float(samples["heading_deg_s"][i]))
            extras = {k: samples[k][i] for k in FIELDS}
            extras["flow"] = samples["features"][i]
            extras["pose"] = samples["pose"][i]
            ep.add(
                obs,
                executed=Command(float(samples["speed_m_s"][i]), w),
                expert=Command(0.0 if samples["mode"][i] else 0.2, w),
                extras=extras,
            )
        return ep.index


@dataclass
class FlowSamples:
    """Training arrays: `X` (n, 1536) float32, `y` (n,) heading deg/s, `recovery` (n,) uint8
    (`RECOVERY_NONE`, `RECOVERY_LEFT`, `RECOVERY_RIGHT`), and `episode` (n,) source episode."""

    X: np.ndarray
    y: np.ndarray
    recovery: np.ndarray
    episode: np.ndarray
    counts: dict = field(default_factory=dict)


def load_flow_samples(
    root: str | Path,
    *,
    recovery: bool = False,
    mirror: bool = True,
    filt: SampleFilter = SampleFilter(),
    episodes: Sequence[int] | None = None,
) -> FlowSamples:
    """Read a flow-sample dataset, filter it as the paper did and add the mirrored samples.

    Raises:
        DatasetError: `root` is not a flow-sample dataset.
    """
    from visavoid.data.dataset import Dataset
    from visavoid.errors import DatasetError
    from visavoid.flow.optical_flow import mirror_features

    ds = Dataset(root)
    if ds.meta.label_semantics.get("kind") != "optical-flow samples":
        raise DatasetError(
            f"{ds.root}: not an optical-flow sample dataset (record one with `visavoid collect`)."
        )
    parts = {k: [] for k in ("X", "y", "recovery", "episode")}
    total = kept = 0
    for info in ds.episodes:
        if episodes is not None and info.index not in episodes:
            continue
        with ds.episode(info.index) as ep:
            if ep.n_frames == 0:
                continue
            s = {k: ep[f"extra/{k}"][:] for k in FIELDS}
            ok = usable(s, filt, recovery=recovery)
            total += ep.n_frames
            kept += int(ok.sum())
            rec = np.where(
                s["mode"] == MODE_FAILSAFE,
                np.where(s["turn_side"] > 0, RECOVERY_LEFT, RECOVERY_RIGHT),
                RECOVERY_NONE,
            )[ok].astype(np.uint8)
            parts["X"].append(ep["extra/flow"][:][ok])
            parts["y"].append(np.where(rec > 0, 0.0, s["heading_deg_s"][ok]).astype(np.float32))
            parts["recovery"].append(rec)
            parts["episode"].append(np.full(int(ok.sum()), info.index, np.int32))
    if not parts["X"]:
        raise DatasetError(f"{ds.root}: no usable samples (after filtering) to load.")
    out = FlowSamples(*(np.concatenate(parts[k]) for k in ("X", "y", "recovery", "episode")))
    if mirror:
        swapped = np.array([RECOVERY_NONE, RECOVERY_RIGHT, RECOVERY_LEFT], np.uint8)
        out = FlowSamples(
            np.concatenate([out.X, mirror_features(out.X)]),
            np.concatenate([out.y, -out.y]),
            np.concatenate([out.recovery, swapped[out.recovery]]),
            np.concatenate([out.episode, out.episode]),
        )
    out.counts = {"recorded": total, "kept": kept, "samples": len(out.y)}
    return out


def concat_samples(parts: Sequence[FlowSamples]) -> FlowSamples:
    """Several sample sets as one; episode numbers are offset so that they stay distinct."""
    if len(parts) == 1:
        return parts[0]
    offsets = np.cumsum([0] + [int(p.episode.max()) + 1 for p in parts[:-1]])
    out = FlowSamples(
        np.concatenate([p.X for p in parts]),
        np.concatenate([p.y for p in parts]),
        np.concatenate([p.recovery for p in parts]),
        np.concatenate([p.episode + o for p, o in zip(parts, offsets, strict=True)]),
    )
    out.counts = {k: sum(p.counts.get(k, 0) for p in parts) for k in parts[0].counts}
    return out
