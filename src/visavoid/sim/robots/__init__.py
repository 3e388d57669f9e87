"""Simulated robots: the MJCF of each robot spec (`visavoid.sim.robots.mjcf`).

The specs themselves (config dataclasses with units in field names) live in
`visavoid.robot.specs`, which imports neither MuJoCo nor the simulator, and FumeBot's
motions in `visavoid.robot.fumebot_keys`; the simulated robots that run them are
`visavoid.sim.sim_robot` and `visavoid.sim.aerial_robot`.
"""
