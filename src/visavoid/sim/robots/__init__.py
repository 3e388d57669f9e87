"""Simulated robots: configs (dataclasses with units in field names) and their MJCF.

>>> from visavoid.sim.robots import robot_config, robot_names
>>> robot_names()
['pioneer', 'fumebot', 'aerial']
>>> robot_config("pioneer").cameras[0].name
'left'
"""

from __future__ import annotations

from visavoid._validation import did_you_mean
from visavoid.sim.robots.aerial import AerialConfig
from visavoid.sim.robots.base import (
    CameraConfig,
    DiffDriveConfig,
    LaserConfig,
    PanTiltConfig,
    ThermalCameraConfig,
)
from visavoid.sim.robots.fumebot import FUMEBOT_MOTIONS, FumeBotConfig, motion_command
from visavoid.sim.robots.pioneer import PioneerConfig

_CONFIGS = {"pioneer": PioneerConfig, "fumebot": FumeBotConfig, "aerial": AerialConfig}


def robot_names() -> list[str]:
    """Names of the simulated robots."""
    return list(_CONFIGS)


def robot_config(name: str, **overrides):
    """The default config of robot `name`, with field `overrides`.

    Raises:
        UnknownNameError: for an unknown robot.
        TypeError: for an unknown field.
    """
    if name not in _CONFIGS:
        raise did_you_mean("Robot", name, _CONFIGS)
    return _CONFIGS[name](**overrides)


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
