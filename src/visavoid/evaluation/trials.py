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

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from visavoid._validation import check_range
from visavoid.evaluation.protocol import rate
from visavoid.tasks.ground import (
    REFERENCE_POLICY,
    GroundTask,
    TrialResult,
    TrialSpec,
    covered_area_m2,
    ground_success,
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
    specs: Sequence[TrialSpec],
    *,
    workers: int = 2,
    progress: bool = True,
    reference: bool = False,
) -> list[TrialResult]:
    """Run `specs` in `workers` processes (1: in this process); results in spec order.

    With `reference`, the reference policy (`REFERENCE_POLICY`, the VFF expert) also drives
    from every distinct start, in the same pool, and every result is scored against it
    (`TrialResult.success`)."""
    refs = reference_specs(specs) if reference else []
    # a start where the reference already drives as one of `specs` needs no second run
    own = {_start_key(s) for s in specs if _is_reference(s)}
    refs = [r for r in refs if _start_key(r) not in own]
    done = run_parallel(
        run_trial, [*specs, *refs], workers=workers, progress=progress, desc="trials"
    )
    results, ref_results = done[: len(specs)], done[len(specs) :]
    if reference:
        score_success(results, [*ref_results, *(r for r in results if _is_reference(r.spec))])
    return results


def _is_reference(spec: TrialSpec) -> bool:
    """The spec is the reference's own trial (the reference policy, default options)."""
    return spec.policy == REFERENCE_POLICY and not spec.policy_options and spec.stop_on_collision


def _start_key(spec: TrialSpec) -> tuple:
    """What makes two trials start alike: the world, its layout, the start, the time, the
    robot and its seed (the policy aside)."""
    return (
        spec.world,
        spec.world_seed,
        spec.start,
        spec.duration_s,
        spec.seed,
        spec.robot,
        tuple(sorted(spec.world_options.items())),
    )


def reference_specs(specs: Sequence[TrialSpec]) -> list[TrialSpec]:
    """The reference's trial from every distinct start of `specs` (in first-seen order)."""
    out = {}
    for spec in specs:
        out.setdefault(
            _start_key(spec),
            dataclasses.replace(
                spec,
                policy=REFERENCE_POLICY,
                policy_options={},
                label="reference",
                stop_on_collision=True,
            ),
        )
    return list(out.values())


def score_success(results: Sequence[TrialResult], references: Sequence[TrialResult]) -> None:
    """Set every result's `success` against the reference trial from its start.

    Raises:
        ValueError: a result with no reference trial from its start.
    """
    by_start = {_start_key(r.spec): r.distance_m for r in references}
    for r in results:
        key = _start_key(r.spec)
        if key not in by_start:
            raise ValueError(
                f"No reference trial from the start of {r.spec.name} (world {r.spec.world} "
                f"seed {r.spec.world_seed}, start {r.spec.start}); run the references with "
                f"`reference_specs`."
            )
        r.score(by_start[key])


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
    stop-and-turn). Rates come as `protocol.rate` records too (with their 95 % Wilson
    intervals): `collision_free_rate`, and `success` where the trials were scored against
    the reference (`run_trials(..., reference=True)`), with the reference's mean distance."""
    groups: dict[str, list[TrialResult]] = {}
    for r in results:
        groups.setdefault(r.spec.name, []).append(r)
    out = {}
    for name, rs in groups.items():
        hits = [r.time_to_collision_s for r in rs if r.collided]
        free = sum(not r.collided for r in rs)
        scored = all(r.success is not None for r in rs)
        out[name] = {
            "trials": len(rs),
            "collision_free": round(free / len(rs), 4),
            "collision_free_rate": rate(free, len(rs)),
            "success": rate(sum(bool(r.success) for r in rs), len(rs)) if scored else None,
            "mean_reference_distance_m": round(
                float(np.mean([r.reference_distance_m for r in rs])), 3
            )
            if scored
            else None,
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
    "ground_success",
    "random_starts",
    "reference_specs",
    "run_parallel",
    "run_trial",
    "run_trials",
    "score_success",
    "summarize",
    "trial_result",
]
