"""Simulated robots: the MJCF of each robot spec (`visavoid.sim.robots.mjcf`).

The specs themselves (config dataclasses with units in field names) live in
`visavoid.robot.specs`, which imports neither MuJoCo nor the simulator; they and FumeBot's
motions (`visavoid.robot.fumebot_keys`) are re-exported here, kept for the code that
imports them from this older path.

>>> from visavoid.sim.robots import robot_config, robot_names
>>> robot_names()
['pioneer', 'fumebot', 'aerial']
>>> robot_config("pioneer").cameras[0].name
'left'
"""

from __future__ import annotations

# kept for the older import path (`from visavoid.sim.robots import PioneerConfig` ...)
from visavoid.robot.fumebot_keys import FUMEBOT_MOTIONS, motion_command
from visavoid.robot.specs import (
    AerialConfig,
    CameraConfig,
    DiffDriveConfig,
    FumeBotConfig,
    LaserConfig,
    PanTiltConfig,
    PioneerConfig,
    ThermalCameraConfig,
    robot_config,
    robot_names,
)

__all__ = [
    "FUMEBOT_MOTIONS",
    "AerialConfig",
    "CameraConfig",
    "DiffDriveConfig",
    "FumeBotConfig",
    "LaserConfig",
    "PanTiltConfig",
    "PioneerConfig",
    "ThermalCameraConfig",
    "motion_command",
    "robot_config",
    "robot_names",
]
