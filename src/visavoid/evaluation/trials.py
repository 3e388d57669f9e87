"""Closed-loop trials: a policy drives a robot in a world from a start pose for a while.

A trial is `(policy, world, seed, start pose, duration)`. Every policy is run through the same
`TrialSpec`s, so that paths and collision rates compare like for like; trials run in parallel
worker processes.

>>> spec = TrialSpec(policy="scripted", world="corridor", start=0, duration_s=2.0)
>>> result = run_trial(spec)
>>> result.collided, result.steps, round(result.distance_m, 1)
(False, 20, 0.4)
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from visavoid._validation import check_range


@dataclass(frozen=True)
class TrialSpec:
    """One closed-loop trial.

    Attributes:
        policy: registered policy name (see `visavoid.policies.policy_names()`).
        world: registered world name.
        world_seed: the world's seed.
        start: index into `world.starts`, or an explicit `(x_m, y_m, yaw_rad)`.
        duration_s: simulated time, s.
        seed: the policy's and robot's seed.
        robot: simulated ground robot.
        policy_options: keyword options of the policy factory.
        world_options: options of the world generator.
        stop_on_collision: end the trial at the first collision.
        label: name for tables and plots (defaults to the policy name).
    """

    policy: str
    world: str
    world_seed: int = 0
    start: int | tuple[float, float, float] = 0
    duration_s: float = 60.0
    seed: int = 0
    robot: str = "pioneer"
    policy_options: dict = field(default_factory=dict)
    world_options: dict = field(default_factory=dict)
    stop_on_collision: bool = True
    label: str | None = None

    def __post_init__(self) -> None:
        check_range("TrialSpec", "duration_s", self.duration_s, 0.0, low_open=True)

    @property
    def name(self) -> str:
        return self.label or self.policy


@dataclass
class TrialResult:
    """What happened in a trial.

    Attributes:
        spec: the trial.
        collided: whether the robot touched anything but the floor.
        steps: control steps run.
        time_to_collision_s: simulated time of the first collision, or None.
        distance_m: distance driven, m (to the first collision if it stopped there).
        min_clearance_m: smallest gap between the robot's footprint disc and any obstacle or
            wall over the trial, m (0 when touching).
        switch_rate_hz: how often the commanded yaw rate changed by more than 1 °/s, per s.
        step_ms: median wall time of one step (policy + robot), ms.
        modes: share of steps per `policy.info["mode"]` value, when the policy reports one.
        area_m2: floor area of the distinct 0.5 m grid cells the path went through, m²: a
            robot circling on the spot drives far but covers little.
        path: (steps + 1, 3) poses `[x_m, y_m, yaw_rad]`.
    """

    spec: TrialSpec
    collided: bool
    steps: int
    time_to_collision_s: float | None
    distance_m: float
    min_clearance_m: float
    switch_rate_hz: float
    step_ms: float
    modes: dict[str, float]
    area_m2: float
    path: np.ndarray

    def summary(self) -> dict:
        """JSON-able numbers (no path)."""
        return {
            "policy": self.spec.name,
            "world": self.spec.world,
            "world_seed": self.spec.world_seed,
            "start": self.spec.start,
            "seed": self.spec.seed,
            "collided": self.collided,
            "steps": self.steps,
            "time_to_collision_s": self.time_to_collision_s,
            "distance_m": round(self.distance_m, 4),
            "min_clearance_m": round(self.min_clearance_m, 4),
            "switch_rate_hz": round(self.switch_rate_hz, 4),
            "step_ms": round(self.step_ms, 3),
            "modes": self.modes,
            "area_m2": self.area_m2,
        }


def run_trial(spec: TrialSpec) -> TrialResult:
    """Run one trial in this process."""
    from visavoid.policies import make_policy
    from visavoid.robot.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world

    world = make_world(spec.world, spec.world_seed, **spec.world_options)
    robot = make_sim_robot(world, spec.robot, seed=spec.seed, start=spec.start)
    try:
        policy = make_policy(spec.policy, robot.config, **spec.policy_options)
        policy.reset(spec.seed)
        obs = robot.observe()
        period = robot.config.control_period_s
        n_steps = max(1, round(spec.duration_s / period))
        poses, yaw_rates, step_s, modes = [obs.truth.pose.copy()], [], [], {}
        collided_at = None
        for k in range(n_steps):
            t0 = time.perf_counter()
            command = policy.act(obs)
            executed = robot.apply(command)
            obs = robot.observe()
            step_s.append(time.perf_counter() - t0)
            poses.append(obs.truth.pose.copy())
            yaw_rates.append(executed.w_rad_s)
            mode = getattr(policy, "info", {}).get("mode")
            if mode is not None:
                modes[mode] = modes.get(mode, 0) + 1
            if obs.truth.collision and collided_at is None:
                collided_at = k + 1
                if spec.stop_on_collision:
                    break
        return trial_result(spec, world, robot.config, poses, yaw_rates, step_s, modes, collided_at)
    finally:
        robot.close()


def trial_result(
    spec: TrialSpec,
    world,
    robot_config,
    poses: Sequence[np.ndarray],
    yaw_rates: Sequence[float],
    step_s: Sequence[float],
    modes: dict[str, int],
    collided_at: int | None,
) -> TrialResult:
    """The numbers of a finished trial loop: `poses` (steps + 1 `[x, y, yaw]`), executed yaw
    rates, wall time and policy mode of each step, and the step of the first collision."""
    period = robot_config.control_period_s
    path = np.array(poses)
    clearance = min(world.clearance_m(x, y, max_height_m=1.0) for x, y, _ in path)
    steps = len(path) - 1
    switches = int(np.sum(np.abs(np.diff(yaw_rates)) > math.radians(1.0)))
    return TrialResult(
        spec=spec,
        collided=collided_at is not None,
        steps=steps,
        time_to_collision_s=None if collided_at is None else round(collided_at * period, 9),
        distance_m=float(np.linalg.norm(np.diff(path[:, :2], axis=0), axis=1).sum()),
        min_clearance_m=0.0
        if collided_at
        else max(0.0, clearance - robot_config.footprint_radius_m),
        switch_rate_hz=switches / (steps * period),
        step_ms=float(np.median(step_s) * 1000),
        modes={m: round(c / steps, 4) for m, c in sorted(modes.items())},
        area_m2=covered_area_m2(path),
        path=path,
    )


def covered_area_m2(path: np.ndarray, cell_m: float = 0.5) -> float:
    """Floor area of the distinct `cell_m` grid cells that `path` ((n, 2+) positions, m)
    passes through, m²; the path is sampled every `cell_m / 4` so that no cell is skipped.

    >>> covered_area_m2(np.array([[0.1, 0.1], [1.9, 0.1]]))  # 1.8 m along one row of cells
    1.0
    """
    pts = np.asarray(path, dtype=float)[:, :2]
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    fine = [pts[:1]]
    for a, b, n in zip(pts[:-1], pts[1:], np.ceil(seg / (cell_m / 4)).astype(int), strict=True):
        fine.append(a + (b - a) * (np.arange(1, n + 1)[:, None] / max(n, 1)))
    cells = np.unique(np.floor(np.concatenate(fine) / cell_m).astype(np.int64), axis=0)
    return round(float(len(cells) * cell_m**2), 4)


def run_trials(
    specs: Sequence[TrialSpec], *, workers: int = 2, progress: bool = True
) -> list[TrialResult]:
    """Run `specs` in `workers` processes (1: in this process); results in spec order."""
    return run_parallel(run_trial, specs, workers=workers, progress=progress, desc="trials")


def run_parallel(fn, specs: Sequence, *, workers: int = 2, progress: bool = True, desc: str):
    """`[fn(spec) for spec in specs]` in `workers` processes (1: here), with a progress bar."""
    from tqdm import tqdm

    check_range(f"run {desc}", "workers", workers, 1, kind=int)
    results: list = []
    with tqdm(total=len(specs), unit="trial", disable=not progress, desc=desc) as bar:
        if workers == 1:
            for spec in specs:
                results.append(fn(spec))
                bar.update(1)
            return results
        import multiprocessing
        import sys

        # a forked child of a process whose torch thread pool has run can hang in it
        context = multiprocessing.get_context("spawn" if "torch" in sys.modules else None)
        with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            for result in pool.map(fn, specs):
                results.append(result)
                bar.update(1)
    return results


def random_starts(
    world_name: str,
    n: int,
    *,
    seed: int = 0,
    clearance_m: float = 0.8,
    world_seed: int = 0,
    world_options: dict | None = None,
) -> list[tuple[float, float, float]]:
    """`n` random free start poses in a world (clearance over `clearance_m`), from `seed`.

    Raises:
        RuntimeError: when the world has too little free space for `n` such poses.
    """
    from visavoid.sim.worlds import make_world

    world = make_world(world_name, world_seed, **(world_options or {}))
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = world.bounds_m
    starts: list[tuple[float, float, float]] = []
    for _ in range(200 * n):
        if len(starts) == n:
            return starts
        x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
        if world.is_free(x, y, clearance_m, max_height_m=1.0):
            starts.append((float(x), float(y), float(rng.uniform(-math.pi, math.pi))))
    raise RuntimeError(
        f"Found only {len(starts)} of {n} free start poses in {world_name!r} "
        f"(clearance {clearance_m} m); lower the clearance or the count."
    )


def summarize(results: Sequence[TrialResult]) -> dict[str, dict]:
    """Per policy label: trials, collision-free share, mean time to collision (of those that
    collided), mean distance, mean area covered, median of the trials' minimum clearances,
    switch rate, step time,
    and the mean share of steps in each `info["mode"]` (e.g. how long a policy spent in its
    stop-and-turn)."""
    groups: dict[str, list[TrialResult]] = {}
    for r in results:
        groups.setdefault(r.spec.name, []).append(r)
    out = {}
    for name, rs in groups.items():
        hits = [r.time_to_collision_s for r in rs if r.collided]
        out[name] = {
            "trials": len(rs),
            "collision_free": round(sum(not r.collided for r in rs) / len(rs), 4),
            "mean_time_to_collision_s": round(float(np.mean(hits)), 3) if hits else None,
            "mean_distance_m": round(float(np.mean([r.distance_m for r in rs])), 3),
            "mean_area_m2": round(float(np.mean([r.area_m2 for r in rs])), 3),
            "median_min_clearance_m": round(float(np.median([r.min_clearance_m for r in rs])), 3),
            "switch_rate_hz": round(float(np.mean([r.switch_rate_hz for r in rs])), 3),
            "step_ms": round(float(np.median([r.step_ms for r in rs])), 3),
            "modes": {
                m: round(float(np.mean([r.modes.get(m, 0.0) for r in rs])), 4)
                for m in sorted({m for r in rs for m in r.modes})
            },
        }
    return out
