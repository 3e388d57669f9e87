"""Differential-drive kinematics (the FumeBot paper's eq. A1) with the wheel-speed limit.

Forward: `v = r (φ1 + φ2) / 2`, `θ' = r (φ2 - φ1) / (2 l)` for wheel radius r, half axle l
and left and right wheel speeds φ1, φ2 (rad/s). Inverse: `φ1 = (v - l θ') / r`,
`φ2 = (v + l θ') / r`. When a wheel would exceed the limit, both are scaled by the same
factor, so the turn radius is kept (the paper's firmware does the same in rpm).

>>> from visavoid.robot.specs import FumeBotConfig
>>> left, right, executed = wheel_speeds(Command(0.25, math.radians(60)), FumeBotConfig())
>>> round(rpm(right), 1), round(executed.v_m_s, 3)  # 57.8 rpm asked, 41 allowed
(41.0, 0.177)
"""

from __future__ import annotations

import math

import numpy as np

from visavoid.robot.interfaces import Command


def rpm(rad_s: float) -> float:
    """rad/s -> revolutions per minute."""
    return rad_s * 60.0 / (2.0 * math.pi)


def wheel_speeds(command: Command, config) -> tuple[float, float, Command]:
    """(left rad/s, right rad/s, the command executed) for a differential-drive config.

    The speed and yaw rate are clipped to `speed_max_m_s` and `yaw_rate_max_deg_s`, then
    both wheels scaled down together if one exceeds `wheel_speed_max_rad_s`.
    """
    v = float(np.clip(command.v_m_s, -config.speed_max_m_s, config.speed_max_m_s))
    w_max = math.radians(config.yaw_rate_max_deg_s)
    w = float(np.clip(command.w_rad_s, -w_max, w_max))
    left = (v - w * config.half_axle_m) / config.wheel_radius_m
    right = (v + w * config.half_axle_m) / config.wheel_radius_m
    peak = max(abs(left), abs(right))
    if peak > config.wheel_speed_max_rad_s:
        scale = config.wheel_speed_max_rad_s / peak
        left, right, v, w = left * scale, right * scale, v * scale, w * scale
    return left, right, Command(v, w)


def body_speeds(left_rad_s: float, right_rad_s: float, config) -> Command:
    """Eq. A1 forward: the body's (v, θ') from the two wheel speeds."""
    r = config.wheel_radius_m
    return Command(
        r * (left_rad_s + right_rad_s) / 2,
        r * (right_rad_s - left_rad_s) / (2 * config.half_axle_m),
    )


__all__ = ["body_speeds", "rpm", "wheel_speeds"]
