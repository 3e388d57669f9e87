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
from collections.abc import Sequence

import numpy as np

from visavoid._validation import check_range
from visavoid.tasks.ground import (
    GroundTask,
    TrialResult,
    TrialSpec,
    covered_area_m2,
    trial_result,
)


def run_trial(spec: TrialSpec) -> TrialResult:
    """Run one trial in this process."""
    from visavoid.policies import make_policy
    from visavoid.runtime import rollout
    from visavoid.sim.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world

    world = make_world(spec.world, spec.world_seed, **spec.world_options)
    robot = make_sim_robot(world, spec.robot, seed=spec.seed, start=spec.start)
    try:
        task = GroundTask(spec, world, robot.config)
        policy = make_policy(spec.policy, robot.config, **spec.policy_options)
        return rollout(robot, policy, task, seed=spec.seed)
    finally:
        robot.close()


def run_trials(
    specs: Sequence[TrialSpec], *, workers: int = 2, progress: bool = True
) -> list[TrialResult]:
    """Run `specs` in `workers` processes (1: in this process); results in spec order."""
    return run_parallel(run_trial, specs, workers=workers, progress=progress, desc="trials")


def run_parallel(fn, specs: Sequence, *, workers: int = 2, progress: bool = True, desc: str):
    """`[fn(spec) for spec in specs]` in `workers` processes (1: here), with a progress bar
    (`visavoid.runtime.pool.run_all`, the one pool)."""
    from visavoid.policies import runs_torch
    from visavoid.runtime.pool import run_all

    check_range(f"run {desc}", "workers", workers, 1, kind=int)
    torch = any(runs_torch(getattr(spec, "policy", "")) for spec in specs)
    return run_all(fn, specs, workers=workers, progress=progress, desc=desc, uses_torch=torch)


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


__all__ = [
    "GroundTask",
    "TrialResult",
    "TrialSpec",
    "covered_area_m2",
    "random_starts",
    "run_parallel",
    "run_trial",
    "run_trials",
    "summarize",
    "trial_result",
]
