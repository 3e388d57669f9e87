"""Where an NNOA policy's collisions come from: its collided trials in a `visavoid evaluate`
results file replayed, with the policy's last modes and headings before the hit and the
bearing of the nearest laser return (the laser only watches; the policy sees the cameras).

    python bench/nnoa_collisions.py RESULTS.json LABEL MODEL [--votes 3] [--turn-deg 45]

A bearing at the scan's edge (±90°) means the robot hit something beside it, outside both
cameras' view (±60° together on the Pioneer).
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np


def replay(job: tuple) -> dict | None:
    """Re-run one trial; the moment before its first collision, or None if it stayed clear."""
    world_name, world_seed, start, seed, options, seconds = job
    from visavoid.policies import make_policy
    from visavoid.sim.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world

    robot = make_sim_robot(make_world(world_name, world_seed), "pioneer", seed=seed, start=start)
    try:
        policy = make_policy("nnoa", robot.config, **options)
        policy.reset(seed)
        angles = np.degrees(robot.config.laser.angles_rad)
        obs, history = robot.observe(), []
        for step in range(round(seconds / robot.config.control_period_s)):
            command = policy.act(obs)
            robot.apply(command)
            history.append((policy.info.get("mode"), round(np.degrees(command.w_rad_s))))
            before, obs = obs, robot.observe()
            if obs.truth.collision:
                nearest = int(np.argmin(before.laser_m))
                return {
                    "step": step,
                    "last_modes": [m for m, _ in history[-10:]],
                    "last_yaw_rates_deg_s": [w for _, w in history[-10:]],
                    "nearest_m": round(float(before.laser_m[nearest]), 3),
                    "nearest_bearing_deg": round(float(angles[nearest]), 1),
                }
        return None
    finally:
        robot.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results", type=Path, help="results.json of `visavoid evaluate`")
    parser.add_argument("label", help="the policy's label in that file")
    parser.add_argument("model", help="the NNOA model it ran")
    parser.add_argument("--votes", type=int, default=3, help="recovery_votes it ran with")
    parser.add_argument("--turn-deg", type=float, default=45.0, help="its recovery turn")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    try:
        results = json.loads(args.results.read_text())
        trials = [t for t in results["trials"] if t["policy"] == args.label and t["collided"]]
        seconds = float(results["config"]["seconds"])
    except (OSError, ValueError, KeyError) as exc:
        sys.exit(f"{args.results}: not a `visavoid evaluate` results file ({exc})")
    if not trials:
        sys.exit(f"no collided trials of {args.label!r} in {args.results}")
    options = {"model": args.model, "recovery_votes": args.votes}
    options["recovery_turn_deg"] = args.turn_deg
    jobs = [
        (t["world"], t["world_seed"], tuple(t["start"]), t["seed"], options, seconds)
        for t in trials
    ]
    edge, after_turn = 0, 0
    with ProcessPoolExecutor(args.workers) as pool:
        for trial, hit in zip(trials, pool.map(replay, jobs), strict=True):
            print(trial["world_seed"], trial["time_to_collision_s"], hit)
            if hit is None:
                continue
            edge += abs(hit["nearest_bearing_deg"]) >= 80
            after_turn += "recovery" in hit["last_modes"]
    print(
        f"{len(trials)} collisions: nearest return within 10° of the scan's edge in {edge}; "
        f"a recovery turn in the last second in {after_turn}"
    )


if __name__ == "__main__":
    main()
