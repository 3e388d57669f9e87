"""The FumeBot base: stepper-driven differential drive, one centred Raspberry Pi camera.

Parameters from the FumeBot paper's Table A1: half axle 166 mm, wheel radius 70 mm, forward
speed 0.2-0.3 m/s, turn speed 45-75 °/s, turn radius 332 mm for curved motion. Its eight
basic motions (Figure A1b) are the keys W, S, A, D and their diagonal pairs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from visavoid._validation import check_range, did_you_mean
from visavoid.robot.interfaces import Command
from visavoid.sim.robots.base import (
    CameraConfig,
    DiffDriveConfig,
    LaserConfig,
    PanTiltConfig,
    ThermalCameraConfig,
)

#: key -> (forward sign, turn sign); "+A" turns left, "+D" right.
FUMEBOT_MOTIONS: dict[str, tuple[int, int]] = {
    "W": (1, 0),
    "S": (-1, 0),
    "A": (0, 1),
    "D": (0, -1),
    "W+A": (1, 1),
    "W+D": (1, -1),
    "S+A": (-1, 1),
    "S+D": (-1, -1),
}


def _fumebot_camera() -> tuple[CameraConfig, ...]:
    # Raspberry Pi camera v2: 62.2° x 48.8°, captured at 320x240.
    return (
        CameraConfig(
            "front",
            yaw_deg=0.0,
            pitch_deg=-8.0,
            pos_m=(0.17, 0.0, 0.2),
            width_px=320,
            height_px=240,
            hfov_deg=62.2,
        ),
    )


@dataclass(frozen=True)
class FumeBotConfig(DiffDriveConfig):
    """FumeBot: 400 x 357 x 216 mm, 70 mm wheels 166 mm from the centre, an optical and a
    thermal camera on a pan/tilt mount (Appendix A.1).

    Attributes:
        motion_speed_m_s: forward speed of the W/S motions, m/s (paper: 0.2-0.3).
        turn_speed_deg_s: spin rate of the A/D motions, °/s (paper: 45-75).
        turn_radius_m: radius of the curved motions W+A etc., m (paper: 0.332).

    >>> motion_command("W+A").w_rad_s > 0
    True
    """

    name: str = "fumebot"
    wheel_radius_m: float = 0.070
    half_axle_m: float = 0.166
    wheel_half_width_m: float = 0.015
    chassis_half_m: tuple[float, float, float] = (0.20, 0.14, 0.08)
    chassis_mass_kg: float = 4.0
    speed_max_m_s: float = 0.3
    yaw_rate_max_deg_s: float = 75.0
    wheel_speed_max_rad_s: float = 2 * math.pi * 41 / 60  # 41 rpm stepper limit
    motion_speed_m_s: float = 0.25
    turn_speed_deg_s: float = 60.0
    turn_radius_m: float = 0.332
    cameras: tuple[CameraConfig, ...] = field(default_factory=_fumebot_camera)
    laser: LaserConfig | None = None
    truth_laser: LaserConfig = field(
        default_factory=lambda: LaserConfig(pos_m=(0.21, 0.0, 0.12), max_range_m=6.0)
    )
    pan_tilt: PanTiltConfig | None = field(default_factory=PanTiltConfig)
    thermal: ThermalCameraConfig | None = field(default_factory=ThermalCameraConfig)

    def __post_init__(self) -> None:
        super().__post_init__()
        check_range("FumeBotConfig", "motion_speed_m_s", self.motion_speed_m_s, 0.2, 0.3)
        check_range("FumeBotConfig", "turn_speed_deg_s", self.turn_speed_deg_s, 45.0, 75.0)
        check_range("FumeBotConfig", "turn_radius_m", self.turn_radius_m, 0.0, low_open=True)


def motion_command(key: str, config: FumeBotConfig | None = None) -> Command:
    """The velocity command of FumeBot motion `key` (one of `FUMEBOT_MOTIONS`).

    Raises:
        UnknownNameError: for a key that is not a FumeBot motion.
    """
    if key not in FUMEBOT_MOTIONS:
        raise did_you_mean("FumeBot motion", key, FUMEBOT_MOTIONS)
    cfg = config or FumeBotConfig()
    fwd, turn = FUMEBOT_MOTIONS[key]
    if fwd == 0:
        return Command(0.0, turn * math.radians(cfg.turn_speed_deg_s))
    v = fwd * cfg.motion_speed_m_s
    # Curved motion: yaw rate v / R; turning direction follows the key whichever way we drive.
    return Command(v, turn * cfg.motion_speed_m_s / cfg.turn_radius_m)
