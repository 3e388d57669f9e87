"""Aerial avoidance trials (the MRF paper's Table II): hover before an obstacle, capture one
image, pick a manoeuvre with the `mrf` policy, fly it.

A trial starts at one of an outdoor world's hover starts: 2.5-7.5 m before an obstacle of
the trial's class, facing it (`visavoid.sim.worlds.outdoor`). Before the policy flies, every
manoeuvre of the library is flown exactly from the start to learn which are truly safe.
Three rates, as the paper's:

- **classification**: the obstacle map was right where the controller looks (the union of
  the default masks of the preference order's manoeuvres): it labels at least half of the
  true obstacle pixels there (`found`), and obstacle on less than 10 % of the truly free
  ones (`false_share`; the policy's default threshold), so that false alarms alone cannot
  make a free mask unsafe. It judges the map, not the policy's threshold or masks. (Comparing
  each mask's verdict on the map with its verdict on the true labels is also reported,
  as `verdicts_ok`; it counts a conservative map of a thin pole as wrong even when the
  pole blocks the way.)
- **motion**: the chosen manoeuvre is safe (its exact flight touches nothing);
- **overall**: the chosen manoeuvre, flown with the robot's execution noise, touched nothing.

`blocked` marks the trials whose forward flight would hit something: there the policy had
to see the obstacle and evade it.

For vertical obstacles the paper's order starts with diagonal-left, and one obstacle ahead
seldom blocks a diagonal, so a policy that never looks does well on that protocol. With
`flank=True` (not in the paper) a copy of an obstacle of the trial's class stands on the
path of the left or the right diagonal (the side drawn from the trial's seed), 2.5-5 m out
and in view: a fixed choice now fails about half the time and only the image tells which
side is free.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from visavoid._validation import check_range
from visavoid.robot.interfaces import MANOEUVRES

#: a map is right ("classification") when it finds at least this share of the obstacle
#: pixels the controller looks at ...
FOUND_MIN = 0.5
#: ... and calls less than this share of the free ones obstacle (the policy's default
#: threshold: false alarms alone then cannot make a free mask unsafe)
FALSE_SHARE_MAX = 0.1
#: the outdoor world of each obstacle class
CLASS_WORLDS = {"tree": "trees", "pole": "poles", "fence": "fences", "building": "buildings"}


@dataclass(frozen=True)
class AerialTrialSpec:
    """One aerial trial.

    Attributes:
        klass: the obstacle class faced ("tree", "pole", "fence", "building").
        model: path of the region model (`visavoid train mrf`).
        world_seed: the world's seed.
        start: index into the world's hover starts.
        seed: the robot's seed (its execution noise).
        world: the world; None for `CLASS_WORLDS[klass]`.
        per_class: True runs the classifier of `klass` only, as in the paper's Table II;
            False runs every class of the model, a manoeuvre safe only when safe for all.
        execution_noise_m: per-axis standard deviation of the waypoint offsets of the flown
            manoeuvre, m (wind, drift).
        flank: put a copy of an obstacle of the class on one diagonal's path (vertical
            classes only; see the module docstring).
        policy_options: more options of `MRFPolicy` (threshold, order, inference).
        label: name for tables (default "mrf").
    """

    klass: str
    model: str
    world_seed: int = 0
    start: int = 0
    seed: int = 0
    world: str | None = None
    per_class: bool = True
    execution_noise_m: float = 0.2
    flank: bool = False
    policy_options: dict = field(default_factory=dict)
    label: str | None = None

    def __post_init__(self) -> None:
        if self.klass not in CLASS_WORLDS:
            raise ValueError(
                f"Aerial trials face one of {sorted(CLASS_WORLDS)}; got class {self.klass!r}."
            )
        check_range("AerialTrialSpec", "execution_noise_m", self.execution_noise_m, 0.0, 5.0)

    @property
    def name(self) -> str:
        return self.label or "mrf"

    @property
    def world_name(self) -> str:
        return self.world or CLASS_WORLDS[self.klass]


@dataclass
class AerialTrialResult:
    """What happened in one aerial trial (see the module docstring for the rates)."""

    spec: AerialTrialSpec
    chosen: str
    order: tuple[str, ...]
    scores: dict[str, float]
    truth_scores: dict[str, float]
    predicted_safe: dict[str, bool]
    truth_mask_safe: dict[str, bool]
    flight_safe: dict[str, bool]
    found: float
    false_share: float
    verdicts_ok: bool
    classification_ok: bool
    motion_ok: bool
    success: bool
    all_unsafe: bool
    flank: str | None
    start_pose: tuple[float, float, float, float]
    path: np.ndarray
    plans: dict[str, np.ndarray]
    n_spikes: int | None
    energy_j: float | None
    ms: float

    @property
    def blocked(self) -> bool:
        """The forward flight would hit something."""
        return not self.flight_safe["forward"]

    @property
    def avoidable(self) -> bool:
        """Some manoeuvre of the library flies clear."""
        return any(self.flight_safe.values())

    def summary(self) -> dict:
        """JSON-able record (without the paths)."""
        s = self.spec
        return {
            "label": s.name,
            "class": s.klass,
            "world": s.world_name,
            "world_seed": s.world_seed,
            "start": s.start,
            "seed": s.seed,
            "chosen": self.chosen,
            "order": list(self.order),
            "scores": self.scores,
            "truth_scores": self.truth_scores,
            "flight_safe": self.flight_safe,
            "found": self.found,
            "false_share": self.false_share,
            "verdicts_ok": self.verdicts_ok,
            "classification_ok": self.classification_ok,
            "motion_ok": self.motion_ok,
            "success": self.success,
            "blocked": self.blocked,
            "avoidable": self.avoidable,
            "all_unsafe": self.all_unsafe,
            "flank": self.flank,
            "start_pose": list(self.start_pose),
            "end_pose": self.path[-1].tolist(),
            "n_spikes": self.n_spikes,
            "energy_j": self.energy_j,
            "ms": round(self.ms, 3),
        }


def run_aerial_trial(spec: AerialTrialSpec, *, keep_image: bool = False):
    """Run one trial; with `keep_image`, return `(result, image, policy.info)`."""
    from visavoid.policies.mrf import MRFPolicy, truth_scores
    from visavoid.robot.aerial import AerialSimRobot
    from visavoid.robot.interfaces import Manoeuvre
    from visavoid.sim.robots import AerialConfig
    from visavoid.sim.worlds import make_world

    world = make_world(spec.world_name, spec.world_seed)
    if not world.starts:
        raise ValueError(f"World {spec.world_name} (seed {spec.world_seed}) has no hover starts.")
    if not 0 <= spec.start < len(world.starts):
        raise ValueError(
            f"World {spec.world_name} (seed {spec.world_seed}) has {len(world.starts)} hover "
            f"starts; start {spec.start} is not one of them."
        )
    config = AerialConfig(execution_noise_m=spec.execution_noise_m)
    flank = _add_flank(world, spec, config) if spec.flank else None
    options = dict(spec.policy_options)
    if spec.per_class:
        options["classes"] = [spec.klass]
    policy = MRFPolicy(config, spec.model, **options)
    with AerialSimRobot(world, config, seed=spec.seed, start=spec.start) as robot:
        pose = robot.start_pose
        obs = robot.observe()
        image = obs.images[config.camera.name]
        labels_px = obs.truth.labels[config.camera.name]
        altitude = obs.truth.altitude_m
        flight_safe, plans = {}, {}
        for name in MANOEUVRES:
            robot.reset(start=pose)
            robot.apply(Manoeuvre(name), exact=True)
            flight_safe[name] = not robot.observe().truth.collision
            plans[name] = robot.last_path
        robot.reset(start=pose)
        t0 = time.perf_counter()
        chosen = policy.act(obs).name
        ms = 1e3 * (time.perf_counter() - t0)
        robot.apply(Manoeuvre(chosen))
        collided = robot.observe().truth.collision
        path = robot.last_path
    info = policy.info
    truth = truth_scores(labels_px, policy.classes, policy.masks)
    truth_safe = {m: truth[m] < policy.threshold for m in truth}
    predicted_safe = info["safe"]
    found, false_share = _map_quality(info, labels_px, policy)
    result = AerialTrialResult(
        spec=spec,
        chosen=chosen,
        order=policy.order,
        scores=info["scores"],
        truth_scores=truth,
        predicted_safe=predicted_safe,
        truth_mask_safe=truth_safe,
        flight_safe=flight_safe,
        found=found,
        false_share=false_share,
        verdicts_ok=all(predicted_safe[m] == truth_safe[m] for m in policy.order),
        classification_ok=found >= FOUND_MIN and false_share < FALSE_SHARE_MAX,
        motion_ok=flight_safe[chosen],
        success=not collided,
        all_unsafe=info["all_unsafe"],
        flank=flank,
        start_pose=(pose[0], pose[1], altitude, pose[2]),
        path=path,
        plans=plans,
        n_spikes=info["n_spikes"],
        energy_j=info["energy_j"],
        ms=ms,
    )
    return (result, image, info) if keep_image else result


def _add_flank(world, spec: AerialTrialSpec, config) -> str | None:
    """Move a copy of an obstacle of the trial's class onto one diagonal's path; return the
    diagonal, or None (a horizontal class, or no placement keeps the start clear)."""
    from visavoid.models.region_mrf import class_value
    from visavoid.policies.mrf import VERTICAL_CLASSES

    if spec.klass not in VERTICAL_CLASSES:
        return None
    rng = np.random.default_rng([spec.seed, spec.world_seed, spec.start, 11])
    x0, y0, yaw = world.starts[spec.start]
    side = "diagonal-left" if rng.random() < 0.5 else "diagonal-right"
    fwd, left = np.asarray(config.manoeuvres[side][-1][:2], dtype=np.float64)
    heading = yaw + np.arctan2(left, fwd)
    u = np.array([np.cos(heading), np.sin(heading)])
    value = class_value(spec.klass)
    groups: dict[tuple[float, float], list] = {}
    for ob in world.obstacles:  # one object = the solids sharing a centre (trunk + canopy)
        if ob.klass == value:
            groups.setdefault((round(ob.pos_m[0], 6), round(ob.pos_m[1], 6)), []).append(ob)
    keys = list(groups)
    for _ in range(30):
        kx, ky = keys[int(rng.integers(len(keys)))]
        target = np.array([x0, y0]) + rng.uniform(2.5, 5.0) * u + rng.normal(0.0, 0.15, 2)
        moved = [
            dataclasses.replace(
                ob, pos_m=(target[0] + ob.pos_m[0] - kx, target[1] + ob.pos_m[1] - ky, ob.pos_m[2])
            )
            for ob in groups[(kx, ky)]
        ]
        world.obstacles.extend(moved)
        if world.clearance_m(x0, y0) >= 1.0:
            return side
        del world.obstacles[-len(moved) :]
    return None


def _map_quality(info: dict, labels_px: np.ndarray, policy) -> tuple[float, float]:
    """(share of true obstacle pixels found, share of free pixels called obstacle) in the
    union of the default masks of the order's manoeuvres (the same region whatever masks a
    run gives the policy); found is 1.0 when there is no obstacle there."""
    from visavoid.evaluation.region_metrics import cells_to_pixels
    from visavoid.models.region_mrf import class_value
    from visavoid.policies.mrf import DEFAULT_MASKS

    h, w = labels_px.shape
    view = np.zeros((h, w), bool)
    for mask in DEFAULT_MASKS:
        if mask.manoeuvre in policy.order:
            view |= mask.pixels(h, w)
    truth = np.isin(labels_px, [int(class_value(c)) for c in policy.classes]) & view
    predicted = cells_to_pixels(info["obstacle"], policy.cell_px, (h, w)) & view
    n_true, n_free = int(truth.sum()), int((view & ~truth).sum())
    found = float((predicted & truth).sum() / n_true) if n_true else 1.0
    false_share = float((predicted & ~truth).sum() / n_free) if n_free else 0.0
    return found, false_share


def run_aerial_trials(
    specs: Sequence[AerialTrialSpec], *, workers: int = 2, progress: bool = True
) -> list[AerialTrialResult]:
    """Run `specs` in `workers` processes (1: in this process); results in spec order."""
    from visavoid.evaluation.trials import run_parallel

    return run_parallel(
        run_aerial_trial, specs, workers=workers, progress=progress, desc="aerial trials"
    )


def aerial_specs(
    classes: Sequence[str],
    model: str,
    trials: int,
    *,
    world_seed: int = 0,
    seed: int = 0,
    **options,
) -> list[AerialTrialSpec]:
    """`trials` trials per class: every hover start of world seed `world_seed`, then of the
    next seeds, until there are enough. `options` go to every `AerialTrialSpec`."""
    from visavoid.sim.worlds import make_world

    check_range("aerial_specs", "trials", trials, 1, kind=int)
    specs = []
    for klass in classes:
        probe = AerialTrialSpec(klass, str(model), **options)
        w_seed, made = world_seed, 0
        while made < trials:
            n_starts = len(make_world(probe.world_name, w_seed).starts)
            for start in range(min(n_starts, trials - made)):
                specs.append(
                    dataclasses.replace(
                        probe, world_seed=w_seed, start=start, seed=seed + len(specs)
                    )
                )
                made += 1
            w_seed += 1
    return specs


def table_two(results: Sequence[AerialTrialResult]) -> dict:
    """Table II: per label, per class and in total, the three success rates and more.

    Returns:
        label -> class (and "total") -> {trials, classification, verdicts, found, motion,
        overall, blocked, overall_blocked, unavoidable, overall_avoidable, all_unsafe,
        chosen (manoeuvre -> share), spikes_per_frame, energy_j_per_frame, median_ms}.
    """
    out: dict = {}
    for label in dict.fromkeys(r.spec.name for r in results):
        mine = [r for r in results if r.spec.name == label]
        groups = {k: [r for r in mine if r.spec.klass == k] for k in dict.fromkeys(
            r.spec.klass for r in mine)}  # fmt: skip
        groups["total"] = mine
        out[label] = {k: _rates(v) for k, v in groups.items()}
    return out


def _rates(rs: Sequence[AerialTrialResult]) -> dict:
    def share(flags) -> float:
        flags = list(flags)
        return float(np.mean(flags)) if flags else float("nan")

    blocked = [r for r in rs if r.blocked]
    avoidable = [r for r in rs if r.avoidable]
    spikes = [r.n_spikes for r in rs if r.n_spikes is not None]
    energy = [r.energy_j for r in rs if r.energy_j is not None]
    return {
        "trials": len(rs),
        "classification": share(r.classification_ok for r in rs),
        "verdicts": share(r.verdicts_ok for r in rs),
        "found": share(r.found for r in rs),
        "motion": share(r.motion_ok for r in rs),
        "overall": share(r.success for r in rs),
        "blocked": len(blocked),
        "overall_blocked": share(r.success for r in blocked),
        "unavoidable": len(rs) - len(avoidable),
        "overall_avoidable": share(r.success for r in avoidable),
        "all_unsafe": share(r.all_unsafe for r in rs),
        "chosen": {m: share(r.chosen == m for r in rs) for m in MANOEUVRES},
        "spikes_per_frame": float(np.mean(spikes)) if spikes else None,
        "energy_j_per_frame": float(np.mean(energy)) if energy else None,
        "median_ms": float(np.median([r.ms for r in rs])),
    }


def table_two_markdown(table: dict) -> str:
    """Table II as markdown, one row per label and class."""
    head = ("policy", "class", "tests", "class.", "motion", "overall", "blocked",
            "overall when blocked", "unavoidable", "spikes/frame", "energy/frame",
            "ms")  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for label, rows in table.items():
        for klass, r in rows.items():
            spikes = "-" if r["spikes_per_frame"] is None else f"{r['spikes_per_frame']:.0f}"
            energy = (
                "-"
                if r["energy_j_per_frame"] is None
                else (f"{r['energy_j_per_frame'] * 1e9:.2f} nJ")
            )
            blocked_rate = "-" if not r["blocked"] else f"{100 * r['overall_blocked']:.1f} %"
            lines.append(
                f"| {label} | {klass} | {r['trials']} | {100 * r['classification']:.1f} % | "
                f"{100 * r['motion']:.1f} % | {100 * r['overall']:.1f} % | {r['blocked']} | "
                f"{blocked_rate} | {r['unavoidable']} | {spikes} | {energy} | "
                f"{r['median_ms']:.1f} |"
            )
    return "\n".join(lines)


def save_trial_sheet(path, shots, *, title: str | None = None, columns: int = 4):
    """A PNG of trials: each camera image with the masks (green safe, red not; the chosen
    one bold) over the obstacle map, and the outcome.

    Args:
        shots: `(result, image, info)` tuples from `run_aerial_trial(..., keep_image=True)`.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from visavoid.evaluation.plots import _save
    from visavoid.evaluation.region_metrics import cells_to_pixels

    if not shots:
        raise ValueError("save_trial_sheet needs at least one trial.")
    n = len(shots)
    cols = min(columns, n)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.75 * rows), dpi=100,
                             squeeze=False)  # fmt: skip
    for ax in axes.flat:
        ax.axis("off")
    for ax, (result, image, info) in zip(axes.flat, shots, strict=False):
        h, w = image.shape[:2]
        cell = info["labels"].shape[-2:]
        obstacle = cells_to_pixels(info["obstacle"], (h // cell[0], w // cell[1]), (h, w))
        shown = image.astype(np.float32) / 255.0
        shown[obstacle] = 0.5 * shown[obstacle] + 0.5 * np.array([1.0, 0.1, 0.6])
        ax.imshow(shown)
        from visavoid.policies.mrf import DEFAULT_MASKS

        for mask in DEFAULT_MASKS:
            if mask.manoeuvre not in result.order:
                continue
            x0, x1, y0, y1 = mask.box
            safe = result.predicted_safe[mask.manoeuvre]
            chosen = mask.manoeuvre == result.chosen
            ax.add_patch(Rectangle(
                (x0 * w - 0.5, y0 * h - 0.5), (x1 - x0) * w, (y1 - y0) * h, fill=False,
                edgecolor="lime" if safe else "red", lw=3.0 if chosen else 1.0,
                ls="-" if chosen else "--"))  # fmt: skip
        verdict = "avoided" if result.success else "HIT"
        ax.set_title(
            f"{result.spec.klass} {result.spec.world_seed}/{result.spec.start}: "
            f"{result.chosen}, {verdict}",
            fontsize=8,
            color="black" if result.success else "red",
        )
    fig.suptitle(title or "aerial trials: masks (green safe, red not, bold chosen)", fontsize=9)
    return _save(fig, path)


__all__ = [
    "CLASS_WORLDS",
    "AerialTrialResult",
    "AerialTrialSpec",
    "aerial_specs",
    "run_aerial_trial",
    "run_aerial_trials",
    "save_trial_sheet",
    "table_two",
    "table_two_markdown",
]
