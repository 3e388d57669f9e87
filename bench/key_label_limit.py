"""How well can any memoryless pilot predict the operator's keys? An upper bound.

The scripted operator presses W+A / W / W+D from the heading error to its plan, with a
deadband, hysteresis (a turn runs on until the error falls below `release_deg`), reaction
lag and slips. This drives `--episodes` cylinder-course episodes per setting and reports the
best balanced accuracy (mean of per-key accuracies) of any rule that sees the heading error
of the current frame only, against a rule that also knows the key pressed `lag + 1` frames
before (what a memory model can read off the motion between past frames), and one that
sees the error `lag` frames back and that key (the frames a stack memory holds). A CNN sees
less than the exact heading error, so the first number bounds a memoryless CNN from above.

    python bench/key_label_limit.py [--episodes 8]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

BINS = np.arange(-40, 41, 1.0)  # heading error bins, degrees


def drive(lag: int, slip: float, release: float | None, episodes: int):
    from visavoid.fumebot.driving import fumebot_config
    from visavoid.fumebot.operator import KEYS, CourseOperator
    from visavoid.robot.fumebot_keys import motion_command
    from visavoid.sim.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world

    errs, keys, prev, lagged = [], [], [], []
    for seed in range(episodes):
        world = make_world("cylinder-course", seed, variant="plain")
        cfg = fumebot_config()
        op = CourseOperator(world, cfg, lag_frames=lag, slip_rate=slip, release_deg=release)
        op.reset(seed)
        robot = make_sim_robot(world, cfg, seed=seed, start=seed % len(world.starts))
        obs = robot.observe(render=False)
        ep_keys, ep_errs = [], []
        for _ in range(1200):
            key = op.press(obs.truth.pose)
            errs.append(op.info["heading_error_deg"])
            ep_errs.append(errs[-1])
            lagged.append(ep_errs[max(0, len(ep_errs) - 1 - lag)])
            ep_keys.append(KEYS.index(key))
            prev.append(ep_keys[-lag - 2] if len(ep_keys) > lag + 1 else 1)
            robot.apply(motion_command(key, cfg))
            obs = robot.observe(render=False)
            if op.done(*obs.truth.pose[:2]) or obs.truth.collision:
                break
        robot.close()
        keys += ep_keys
    return np.array(errs), np.array(keys), np.array(prev), np.array(lagged)


def balanced(pred: np.ndarray, keys: np.ndarray) -> float:
    return float(np.mean([np.mean(pred[keys == c] == c) for c in np.unique(keys)]))


def best_from_error(err, keys, prev=None, bins=BINS) -> float:
    """Best balanced accuracy of a lookup table from binned error (and the earlier key):
    each cell predicts the key that maximises the balanced score, i.e. the key with the
    highest count divided by its class size."""
    cell = np.digitize(err, bins)
    if prev is not None:
        cell = cell * 3 + prev
    size = np.bincount(keys, minlength=3).astype(float)
    pred = np.empty_like(keys)
    for c in np.unique(cell):
        m = cell == c
        pred[m] = np.argmax(np.bincount(keys[m], minlength=3) / np.maximum(size, 1))
    return balanced(pred, keys)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--out", type=Path, default=Path("visavoid-data/key-label-limit"))
    args = parser.parse_args()
    settings = [
        ("lag 0, no slips, hysteresis 12/6 deg", 0, 0.0, None),
        ("lag 5, slips 0.02, hysteresis 12/6 deg (collect-keys default)", 5, 0.02, None),
        ("lag 0, no slips, no hysteresis", 0, 0.0, 12.0),
    ]
    rows = []
    print(
        f"{'operator':<62} {'frames':>6} {'error only':>10} {'+ earlier key':>13} "
        f"{'lagged error + key':>18} {'switch/s':>8}"
    )
    for name, lag, slip, release in settings:
        err, keys, prev, lagged = drive(lag, slip, release, args.episodes)
        row = {
            "operator": name,
            "frames": len(keys),
            "error_only": round(best_from_error(err, keys), 4),
            "with_earlier_key": round(best_from_error(err, keys, prev), 4),
            "lagged_error_with_key": round(best_from_error(lagged, keys, prev), 4),
            "switch_hz": round(np.count_nonzero(np.diff(keys)) / len(keys) * 20, 3),
        }
        rows.append(row)
        print(
            f"{name:<62} {row['frames']:>6} {row['error_only']:>10.3f} "
            f"{row['with_earlier_key']:>13.3f} {row['lagged_error_with_key']:>18.3f} "
            f"{row['switch_hz']:>8.2f}"
        )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "limit.json").write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
