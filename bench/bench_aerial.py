"""Aerial capture: one 128x96 image plus its per-pixel class labels, per second.

The robot hovers at each of the `mixed` world's start poses in turn (a small offset each
capture) and captures; the baseline does the same two renders (RGB, then segmentation) with
a stock `mujoco.Renderer` on the same model, in the same process. Target: at least 400
captures per second.

    python bench/bench_aerial.py [--n 320] [--rounds 5]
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
    parser.add_argument("--n", type=int, default=320)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    pin_one_core()

    from visavoid.sim.render import import_mujoco
    from visavoid.sim.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world

    mujoco = import_mujoco()
    world = make_world("mixed", 0)
    robot = make_sim_robot(world, "aerial", seed=0, start=0)
    cam = robot.config.camera
    stock = mujoco.Renderer(robot.sim.model, cam.height_px, cam.width_px)
    k = [0]

    def move():
        k[0] += 1
        x, y, yaw = world.starts[k[0] % len(world.starts)]
        robot._yaw = yaw
        robot._pos = np.array([x, y, robot.config.start_altitude_m + 0.01 * (k[0] % 7)])
        robot._place(robot._pos)

    def bare():
        move()
        stock.update_scene(robot.sim.data, camera=cam.name)
        stock.render()
        stock.enable_segmentation_rendering()
        stock.render()
        stock.disable_segmentation_rendering()

    def capture():
        move()
        robot._obs = None
        robot.observe()

    r = rates(
        {"stock Renderer rgb+seg": bare, "visavoid capture+labels": capture},
        n=args.n,
        rounds=args.rounds,
    )
    for name, rate in r.items():
        print(f"{name:<26} {rate:7.1f} per s")
    ratio = r["visavoid capture+labels"] / r["stock Renderer rgb+seg"]
    print(
        f"capture+labels: {r['visavoid capture+labels']:.0f}/s (target >= 400); "
        f"ratio to the stock renderer doing the same renders: {ratio:.3f}"
    )
    stock.close()
    robot.close()


if __name__ == "__main__":
    main()
