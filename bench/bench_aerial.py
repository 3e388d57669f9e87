"""Aerial capture: one 128x96 image plus its per-pixel class labels, per second.

Moves the aerial robot to a new hover pose and captures, against a bare MuJoCo loop that sets
the same mocap pose and renders the RGB image only (target: at least 400 captures/s).

    python bench/bench_aerial.py [--n 300] [--rounds 5]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _timing import pin_one_core, rates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=300)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    pin_one_core()

    from visavoid.robot.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world

    robot = make_sim_robot(make_world("mixed", 0), "aerial", seed=0, start=0)
    sim, cam = robot.sim, robot.config.camera
    d = sim.data
    renderer = sim.renderer(cam.height_px, cam.width_px)
    k = [0]

    def move():
        k[0] += 1
        robot._pos = robot._pos + np.array([0.001 * np.sin(k[0]), 0.001, 0.0])
        robot._place(robot._pos)

    def bare_rgb():
        move()
        renderer.update_scene(d, camera=cam.name)
        renderer.render()

    def capture():
        move()
        robot._obs = None
        robot.observe()

    r = rates(
        {"bare rgb render": bare_rgb, "visavoid capture+labels": capture},
        n=args.n,
        rounds=args.rounds,
    )
    for name, rate in r.items():
        print(f"{name:<26} {rate:7.1f} per s")
    print(
        f"capture+labels: {r['visavoid capture+labels']:.0f}/s (target >= 400); ratio to a "
        f"bare rgb-only render {r['visavoid capture+labels'] / r['bare rgb render']:.3f}"
    )
    robot.close()


if __name__ == "__main__":
    main()
