"""The Pioneer-like base of the optical-flow experiments: two cameras 30° out, a SICK laser."""

from __future__ import annotations

from dataclasses import dataclass, field

from visavoid.sim.robots.base import CameraConfig, DiffDriveConfig, LaserConfig


def _pioneer_cameras(hfov_deg: float = 60.0) -> tuple[CameraConfig, ...]:
    return (
        CameraConfig(
            "left", yaw_deg=30.0, pitch_deg=-12.0, pos_m=(0.12, 0.08, 0.42), hfov_deg=hfov_deg
        ),
        CameraConfig(
            "right", yaw_deg=-30.0, pitch_deg=-12.0, pos_m=(0.12, -0.08, 0.42), hfov_deg=hfov_deg
        ),
    )


@dataclass(frozen=True)
class PioneerConfig(DiffDriveConfig):
    """Pioneer P3-DX-like robot: 195 mm wheels, two 128x96 cameras with axes ±30°, a 180°
    181-ray 8 m laser, gyro and wheel odometry.

    >>> cfg = PioneerConfig()
    >>> [c.yaw_deg for c in cfg.cameras], cfg.laser.n_rays
    ([30.0, -30.0], 181)
    """

    name: str = "pioneer"
    cameras: tuple[CameraConfig, ...] = field(default_factory=_pioneer_cameras)
    laser: LaserConfig | None = field(default_factory=LaserConfig)
