"""Control step of `pioneer` against a bare MuJoCo loop doing the same work.

One step = 0.1 s of physics, both 128x96 cameras rendered, a 181-ray laser scan. The bare
loop calls `mj_step`, the two renders and `mj_multiRay` on the same model in the same
process; the figure is the ratio of the two rates (target: at least 0.85).

    python bench/bench_step.py [--steps 200] [--rounds 5]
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
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    pin_one_core()

    from visavoid.robot import Command
    from visavoid.sim.render import import_mujoco
    from visavoid.sim.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world

    mujoco = import_mujoco()

    robot = make_sim_robot(make_world("office", 0), "pioneer", seed=0, start=0)
    sim, cfg = robot.sim, robot.config
    m, d = sim.model, sim.data
    renderer = mujoco.Renderer(m, 96, 128)  # the stock renderer, for a bare MuJoCo loop
    angles = cfg.laser.angles_rad
    dirs = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], 1).ravel()
    geomid, dist = np.empty(len(angles), np.int32), np.empty(len(angles))
    group = np.array([1, 1, 1, 0, 1, 1], np.uint8)
    nstep = round(cfg.control_period_s / m.opt.timestep)
    # Both loops drive the same slow circle (0.2 m/s, 0.5 rad/s) from the same start, each
    # round, so that they render the same views.
    command = Command(0.2, 0.5)
    wheels = (
        np.array(
            [
                command.v_m_s - command.w_rad_s * cfg.half_axle_m,
                command.v_m_s + command.w_rad_s * cfg.half_axle_m,
            ]
        )
        / cfg.wheel_radius_m
    )

    def setup():
        robot.reset(start=0)

    def bare():
        d.ctrl[:2] = wheels
        mujoco.mj_step(m, d, nstep=nstep)
        pnt = d.xpos[sim.root_body] + d.xmat[sim.root_body].reshape(3, 3) @ [0.2, 0.0, 0.3]
        for cam in ("left", "right"):
            renderer.update_scene(d, camera=cam)
            renderer.render()
        mujoco.mj_multiRay(m, d, pnt, dirs, group, True, -1, geomid, dist, None, len(angles), 8.0)

    k = [0]

    def visavoid_step():
        k[0] += 1
        robot.apply(Command(0.2, 0.3 * np.sin(k[0] / 20)))
        robot.observe()

    r = rates(
        {"bare MuJoCo loop": bare, "visavoid pioneer step": visavoid_step},
        n=args.steps,
        rounds=args.rounds,
    )
    for name, rate in r.items():
        print(f"{name:<24} {rate:7.1f} steps/s")
    print(
        f"ratio visavoid / bare: {r['visavoid pioneer step'] / r['bare MuJoCo loop']:.3f} "
        f"(target >= 0.85)"
    )
    robot.close()


if __name__ == "__main__":
    main()
