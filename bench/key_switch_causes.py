"""What sets the frame of a key switch in a recorded key-driving dataset?

Two counts over the episodes of a `visavoid collect-keys` dataset driven by the operator:

- how long each key is held between two switches (a turn that always lasted the same
  number of frames could be ended by counting; one that varies needs the image), and what
  the best counting rule ("end every turn after k frames") would gain over repeating the
  previous key, in frames of the set (the turn's hazard at k must pass one half), and
- how much the bearing to the operator's aim point changes from one frame to the next,
  over all frames and at the switch frames, replaying `CourseOperator.aim` on the recorded
  poses: the aim is the centre of a plan cell `lookahead_m` ahead, so the bearing jumps as
  the robot crosses cell edges, which the camera cannot see (unless the set was recorded
  with `--smooth-aim`, replayed as such), and the largest change.

    python bench/key_switch_causes.py DATA [--episodes N]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> dict:
    import h5py

    from visavoid.fumebot.driving import fumebot_config
    from visavoid.fumebot.operator import KEYS, CourseOperator
    from visavoid.sim.worlds import make_world

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", type=Path, help="a key-driving dataset folder")
    ap.add_argument("--episodes", type=int, default=0, help="episodes to read (0: all)")
    args = ap.parse_args(argv)
    paths = sorted(args.data.glob("episode_*.h5"))
    if not paths:
        raise SystemExit(f"{args.data}: no episode_*.h5 files; record some with collect-keys.")
    paths = paths[: args.episodes or None]
    runs: dict[str, list[int]] = {k: [] for k in KEYS}
    d_aim, d_aim_switch, d_yaw_switch = [], [], []
    for path in paths:
        with h5py.File(path, "r") as f:
            pose, key, attrs = f["pose"][:], f["extra/key"][:], dict(f.attrs)
        if attrs.get("driver") != "course-operator":
            continue  # an aggregation round: another driver chose the poses
        switch = np.flatnonzero(np.diff(key)) + 1
        edges = np.r_[0, switch, len(key)]
        for a, b in itertools.pairwise(edges[1:-1]):  # whole runs only
            runs[KEYS[int(key[a])]].append(int(b - a))
        world = make_world(
            str(attrs["world"]), int(attrs["world_seed"]), variant=str(attrs["variant"])
        )
        op = CourseOperator(world, fumebot_config(), smooth_aim=bool(attrs.get("smooth_aim")))
        bearing = np.unwrap(
            [
                math.atan2(ay - y, ax - x)
                for (x, y, _), (ax, ay) in zip(
                    pose, (op.aim(x, y) for x, y, _ in pose), strict=True
                )
            ]
        )
        step = np.abs(np.degrees(np.diff(bearing)))
        d_aim += list(step)
        d_aim_switch += list(step[switch - 1])
        d_yaw_switch += list(np.abs(np.degrees(np.diff(np.unwrap(pose[:, 2]))))[switch - 1])
    if not d_aim:
        raise SystemExit(f"{args.data}: no episodes driven by the course operator.")
    out = {
        "episodes": len(paths),
        "frames": len(d_aim) + len(paths),
        "switches": len(d_aim_switch),
        "run_frames": {
            k: {"runs": len(v), "quartiles": np.percentile(v, [25, 50, 75]).tolist()}
            for k, v in runs.items()
            if v
        },
        "turn_end_by_counting": _counting_rule(runs["W+A"] + runs["W+D"]),
        "aim_jump_over_1deg_share": {
            "all_frames": round(float(np.mean(np.array(d_aim) > 1)), 3),
            "switch_frames": round(float(np.mean(np.array(d_aim_switch) > 1)), 3),
        },
        "aim_change_percentiles_deg": {
            str(q): round(float(np.percentile(d_aim, q)), 2) for q in (50, 90, 99, 99.9)
        },
        "aim_change_over_3deg_share": round(float(np.mean(np.array(d_aim) > 3)), 4),
        "largest_aim_change_deg": round(float(np.max(d_aim)), 2),
        "mean_heading_change_at_switch_deg": round(float(np.mean(d_yaw_switch)), 2),
    }
    print(json.dumps(out, indent=1))
    return out


def _counting_rule(turns: list[int]) -> dict:
    """The best "end every turn after k frames" rule: against repeating the previous key it
    gains the first W frame of each turn that lasts exactly k and loses one frame of each
    turn that lasts longer."""
    if not turns:
        return {}
    lengths = np.asarray(turns)
    net = {int(k): int(np.sum(lengths == k) - np.sum(lengths > k)) for k in np.unique(lengths)}
    best = max(net, key=net.get)
    return {
        "best_k": best,
        "hazard_at_best_k": round(float(np.sum(lengths == best) / np.sum(lengths >= best)), 3),
        "net_frames": net[best],
    }


if __name__ == "__main__":
    main()
