"""Replay a cnn pilot's collisions with obstacles out of view: the keys it pressed in the
last second and the bearing of what it hit, from a course evaluation's results.

    python bench/cnn_unseen_collisions.py RESULTS.json LABEL MODEL [--trials 25]

The pilot's options (side guard, ray memory...) are read from the evaluation's config, so
a guarded pilot replays as it drove. Prints each replayed trial (test, world seed, bearing
of the nearest point of what was hit, positive = left; the last 20 keys, A = W+A, w = W,
D = W+D, . = stop) and how many hits came while turning towards that side.
"""

from __future__ import annotations

import argparse
import json
import math
import warnings
from pathlib import Path

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results", type=Path, help="results.json of `visavoid evaluate --tests`")
    parser.add_argument("label", help="the pilot's label in that evaluation")
    parser.add_argument("model", help="its model (the replay runs it again)")
    parser.add_argument("--trials", type=int, default=25, help="collisions to replay")
    args = parser.parse_args()
    warnings.filterwarnings("ignore")
    from visavoid.evaluation.course_trials import CourseTrialSpec, course_test, run_course_trial
    from visavoid.sim.worlds import make_world
    from visavoid.tasks.course import _hit_points

    results = json.loads(args.results.read_text())
    options = json.loads(results.get("config", {}).get("options") or "{}").get(args.label, {})
    options = {**options, "model": args.model, "threshold": options.get("threshold", 0)}
    trials = [t for t in results["trials"] if t["policy"] == args.label and t["unseen_collision"]][
        : args.trials
    ]
    if not trials:
        raise SystemExit(f"No out-of-view collisions of {args.label!r} in {args.results}.")
    letters = {0: "A", 1: "w", 2: "D", -1: "."}
    towards, ends = 0, {}
    for t in trials:
        spec = CourseTrialSpec(
            "cnn",
            t["test"],
            world_seed=t["world_seed"],
            seed=t["seed"],
            seconds=60,
            policy_options=options,
            label=args.label,
        )
        r = run_course_trial(spec)
        if not r.unseen_collision:
            raise SystemExit(f"{t['test']} seed {t['world_seed']}: the replay differs.")
        x, y, heading = r.path[-1]
        test = course_test(t["test"])
        world = make_world(test.world, t["world_seed"], **test.options)
        pts = _hit_points(world, r.path[-1])
        k = int(np.argmin(np.hypot(pts[:, 0] - x, pts[:, 1] - y)))
        bearing = math.degrees(math.atan2(pts[k, 1] - y, pts[k, 0] - x) - heading)
        bearing = (bearing + 180) % 360 - 180
        last = letters[int(r.keys[-1])]
        side = "left" if bearing > 0 else "right"
        towards += (last, side) in (("A", "left"), ("D", "right"))
        ends[f"{last} {side}"] = ends.get(f"{last} {side}", 0) + 1
        keys = "".join(letters[int(v)] for v in r.keys[-20:])
        print(f"{t['test']:<18} {t['world_seed']}  bearing {bearing:+4.0f}°  keys {keys}")
    print(
        f"{towards}/{len(trials)} hits while turning towards the obstacle's side; "
        f"last key and side: {dict(sorted(ends.items()))}"
    )


if __name__ == "__main__":
    main()
