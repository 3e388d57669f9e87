"""Executed against commanded motion for the two ground robots (steady state, 2.5 s each).

python bench/command_tracking.py
"""

from __future__ import annotations

import math

import numpy as np

SCHEDULE = [(0.2, 0.0), (0.2, 15.0), (0.2, -15.0), (0.0, 30.0), (0.3, -45.0), (0.25, 60.0)]


def main() -> None:
    from visavoid.robot import Command
    from visavoid.robot.specs import FumeBotConfig, PioneerConfig
    from visavoid.sim.sim_robot import SimRobot
    from visavoid.sim.worlds.custom import custom_world

    world = custom_world(size_m=(40.0, 40.0), starts=[(20.0, 20.0, 0.0)])
    print(f"{'robot':<8} {'commanded':>17} {'executed':>17} {'measured':>17}  (m/s, deg/s)")
    for cfg in (PioneerConfig(cameras=()), FumeBotConfig(cameras=())):
        robot = SimRobot(world, cfg, seed=0, start=0)
        for v, w in SCHEDULE:
            ex = robot.apply(Command(v, math.radians(w)))
            poses = []
            for _ in range(35):
                robot.apply(ex)
                poses.append(robot.observe().truth.pose.copy())
            p = np.array(poses[10:])
            secs = (len(p) - 1) * cfg.control_period_s
            speed = np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1).sum() / secs
            yaw = math.degrees((np.unwrap(p[:, 2])[-1] - np.unwrap(p[:, 2])[0]) / secs)
            print(
                f"{cfg.name:<8} {v:8.3f} {w:8.1f} {ex.v_m_s:8.3f} {math.degrees(ex.w_rad_s):8.1f}"
                f" {speed:8.3f} {yaw:8.1f}"
            )
        robot.close()


if __name__ == "__main__":
    main()
