"""Closed-loop trials of the VFF expert, with and without its fail-safe, from free starts.

Trial i drives in world seed `seed + i // 5` from start `i % len(world.starts)` until it
collides or the time is up. With `--wall`, a third setting follows a wall: trial i uses
strength `WALL_FOLLOW_STRENGTHS[i % 12]` on the left wall for even i, the right for odd i.
Cameras are left out (the VFF reads only the laser), two worker processes.

python bench/vff_trials.py --trials 20 --seconds 60 --worlds office lab --wall
"""

from __future__ import annotations

import argparse
import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np

SETTINGS = ("failsafe", "no-failsafe", "failsafe+wall")


def trial(world_name: str, world_seed: int, index: int, setting: str, seconds: float) -> dict:
    """One run: distance driven, distance at the first collision (or None), minimum laser
    range, share of steps in the fail-safe."""
    from visavoid.flow.vff import WALL_FOLLOW_STRENGTHS, VFFNavigator
    from visavoid.robot.specs import PioneerConfig
    from visavoid.sim.sim_robot import SimRobot
    from visavoid.sim.worlds import make_world

    world = make_world(world_name, world_seed)
    cfg = PioneerConfig(cameras=())
    options = {"failsafe": setting != "no-failsafe"}
    if setting == "failsafe+wall":
        options["wall_follow_gain"] = WALL_FOLLOW_STRENGTHS[index % len(WALL_FOLLOW_STRENGTHS)]
        options["wall_side"] = ("left", "right")[index % 2]
    nav = VFFNavigator.for_robot(cfg, **options)
    nav.reset(seed=index)
    robot = SimRobot(world, cfg, seed=index, start=index % len(world.starts))
    obs = robot.observe()
    dist, hit_at, min_range, n_failsafe = 0.0, None, math.inf, 0
    n_steps = round(seconds / cfg.control_period_s)
    for _ in range(n_steps):
        before = obs.truth.pose[:2].copy()
        robot.apply(nav.act(obs))
        obs = robot.observe()
        dist += float(np.linalg.norm(obs.truth.pose[:2] - before))
        min_range = min(min_range, float(obs.truth.scan_m.min()))
        n_failsafe += nav.info["mode"] == "failsafe"
        if obs.truth.collision:
            hit_at = dist
            break
    robot.close()
    return {
        "dist_m": dist,
        "hit_at_m": hit_at,
        "min_range_m": min_range,
        "fs": n_failsafe / n_steps,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=20, help="trials per world and setting")
    p.add_argument("--seconds", type=float, default=60.0, help="length of a trial, s")
    p.add_argument("--worlds", nargs="+", default=["office", "lab"])
    p.add_argument("--seed", type=int, default=0, help="first world seed")
    p.add_argument("--wall", action="store_true", help="also run a wall-following setting")
    args = p.parse_args()
    settings = SETTINGS if args.wall else SETTINGS[:2]
    jobs = [
        (w, s, args.seed + i // 5, i)
        for w in args.worlds
        for s in settings
        for i in range(args.trials)
    ]
    with ProcessPoolExecutor(max_workers=2) as pool:
        futures = [pool.submit(trial, w, seed, i, s, args.seconds) for w, s, seed, i in jobs]
        results = [f.result() for f in futures]
    print(
        f"{args.trials} trials of {args.seconds:g} s per row, world seeds "
        f"{args.seed}-{args.seed + (args.trials - 1) // 5}"
    )
    print(
        f"{'world':<8} {'setting':<14} {'collision-free':>14} {'to 1st hit m':>12} "
        f"{'driven m':>9} {'min range m':>11} {'fail-safe':>9}"
    )
    for w in args.worlds:
        for s in settings:
            rows = [
                r for (jw, js, _, _), r in zip(jobs, results, strict=True) if (jw, js) == (w, s)
            ]
            hits = [r["hit_at_m"] for r in rows if r["hit_at_m"] is not None]
            free = len(rows) - len(hits)
            to_hit = f"{np.mean(hits):.2f}" if hits else "-"
            print(
                f"{w:<8} {s:<14} {f'{free}/{len(rows)}':>14} {to_hit:>12} "
                f"{np.mean([r['dist_m'] for r in rows]):>9.2f} "
                f"{min(r['min_range_m'] for r in rows):>11.3f} "
                f"{np.mean([r['fs'] for r in rows]):>9.1%}"
            )


if __name__ == "__main__":
    main()
