"""What flows between a robot and a policy: `Observation` in, `Command` out.

A ground robot takes a `Command` (forward speed and yaw rate); the aerial robot takes a
`Manoeuvre` (one of `MANOEUVRES`). `Robot.apply` returns the command actually executed, after
the robot's limits, and that is what a recorder stores.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

#: The aerial robot's manoeuvre library, in a fixed order (index = action id).
MANOEUVRES: tuple[str, ...] = ("forward", "diagonal-left", "diagonal-right", "up")


@dataclass(frozen=True)
class Command:
    """A ground-robot velocity command.

    Attributes:
        v_m_s: forward speed, m/s (negative drives backwards).
        w_rad_s: yaw rate, rad/s, positive turns left (counter-clockwise seen from above).

    >>> Command(0.2, math.radians(10)).w_deg_s
    10.0
    """

    v_m_s: float
    w_rad_s: float

    def __post_init__(self) -> None:
        for name in ("v_m_s", "w_rad_s"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.floating, np.integer)) or not math.isfinite(
                value
            ):
                raise ValueError(f"Command.{name} must be a finite number. Got {value!r} instead.")
        object.__setattr__(self, "v_m_s", float(self.v_m_s))
        object.__setattr__(self, "w_rad_s", float(self.w_rad_s))

    @property
    def w_deg_s(self) -> float:
        """Yaw rate in degrees per second."""
        return round(math.degrees(self.w_rad_s), 9)

    def as_array(self) -> np.ndarray:
        """(2,) float32 `[v_m_s, w_rad_s]`."""
        return np.array([self.v_m_s, self.w_rad_s], dtype=np.float32)


@dataclass(frozen=True)
class Manoeuvre:
    """A named aerial manoeuvre, one of `MANOEUVRES`.

    >>> Manoeuvre("up").index
    3
    """

    name: str

    def __post_init__(self) -> None:
        if self.name not in MANOEUVRES:
            from visavoid._validation import did_you_mean

            raise did_you_mean("Manoeuvre", str(self.name), MANOEUVRES)

    @property
    def index(self) -> int:
        """Position in `MANOEUVRES`, used as a discrete action id."""
        return MANOEUVRES.index(self.name)


@dataclass(frozen=True)
class Odometry:
    """Wheel odometry: forward speed (m/s) and yaw rate (rad/s) from the wheel encoders."""

    v_m_s: float
    w_rad_s: float


@dataclass(frozen=True)
class Truth:
    """What only a simulator knows. A policy that reads it is an expert.

    Attributes:
        pose: (3,) float64 `[x_m, y_m, yaw_rad]` in the world frame.
        collision: True when the robot touched anything but the floor during the last step.
        labels: camera name -> (H, W) uint8 per-pixel `ObstacleClass` values (empty unless
            the robot renders labels).
        scan_m: (n_rays,) float32 planar range scan from the robot's laser position, or None.
        clearance_m: distance from the robot's footprint to the nearest obstacle, m.
        altitude_m: height of the robot's body above the ground, m (aerial robot).
    """

    pose: np.ndarray
    collision: bool
    labels: dict[str, np.ndarray] = field(default_factory=dict)
    scan_m: np.ndarray | None = None
    clearance_m: float = math.inf
    altitude_m: float = 0.0


@dataclass(frozen=True)
class Observation:
    """One sensor snapshot.

    Attributes:
        t_s: time since reset, s.
        images: camera name -> (H, W, 3) uint8 RGB.
        laser_m: (n_rays,) float32 ranges, m (angles in the robot config), or None.
        gyro_rad_s: (3,) float32 angular velocity in the body frame, rad/s.
        odometry: wheel odometry, or None for robots without wheels.
        truth: simulator ground truth, or None on a real robot.
    """

    t_s: float
    images: dict[str, np.ndarray]
    laser_m: np.ndarray | None = None
    gyro_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(3, np.float32))
    odometry: Odometry | None = None
    truth: Truth | None = None


@runtime_checkable
class Robot(Protocol):
    """Anything a policy can drive: a simulated robot or a remote one."""

    def observe(self) -> Observation:
        """Return the latest observation."""
        ...

    def apply(self, command: Command | Manoeuvre) -> Command | Manoeuvre:
        """Execute `command` for one control step; return what was actually executed."""
        ...

    def close(self) -> None:
        """Release the robot (simulator, sockets, motors)."""
        ...
