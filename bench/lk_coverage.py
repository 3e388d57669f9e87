"""How much of a 64x24 Lucas–Kanade grid the cameras can track, per ground world.

The optical-flow paper's set-up: bottom half of each 128x96 frame, a 64x24 point grid,
15x15 window, 3 pyramid levels, frames 0.1 s apart while driving straight at 0.2 m/s from
each start pose. Prints the tracked fraction (LK status) per world.

    python bench/lk_coverage.py [--seeds 2] [--steps 5]
"""

from __future__ import annotations

import argparse

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--steps", type=int, default=5)
    args = parser.parse_args()

    import cv2

    from visavoid.robot import Command
    from visavoid.sim.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world, registry

    ys, xs = np.mgrid[0:24, 0:64]
    grid = np.stack([(xs + 0.5) * 2.0, (ys + 0.5) * 2.0], -1).reshape(-1, 1, 2)
    grid = grid.astype(np.float32)
    print(f"{'world':<20} tracked fraction (mean, worst frame)")
    for name, entry in registry().items():
        if entry.kind == "outdoor":
            continue
        fractions = []
        for seed in range(args.seeds):
            world = make_world(name, seed)
            robot = make_sim_robot(world, "pioneer", seed=seed)
            for start in range(len(world.starts)):
                prev = robot.reset(start=start).images
                for _ in range(args.steps):
                    robot.apply(Command(0.2, 0.0))
                    obs = robot.observe()
                    if obs.truth.collision:
                        break
                    for cam in ("left", "right"):
                        a = cv2.cvtColor(prev[cam][48:], cv2.COLOR_RGB2GRAY)
                        b = cv2.cvtColor(obs.images[cam][48:], cv2.COLOR_RGB2GRAY)
                        _, status, _ = cv2.calcOpticalFlowPyrLK(
                            a, b, grid, None, winSize=(15, 15), maxLevel=3
                        )
                        fractions.append(float(status.mean()))
                    prev = obs.images
            robot.close()
        print(f"{name:<20} {np.mean(fractions):.3f}  {np.min(fractions):.3f}")


if __name__ == "__main__":
    main()
