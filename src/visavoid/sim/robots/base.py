"""Kept for the older import path: the robot parts' specs are in `visavoid.robot.specs`,
their MJCF in `visavoid.sim.robots.mjcf`."""

from visavoid.robot.specs import (  # noqa: F401  kept for `visavoid.sim.robots.base.X`
    CameraConfig,
    DiffDriveConfig,
    LaserConfig,
    PanTiltConfig,
    ThermalCameraConfig,
)
