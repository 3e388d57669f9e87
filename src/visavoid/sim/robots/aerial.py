"""A kinematic aerial robot: hover, capture one image, fly a fixed manoeuvre."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from visavoid._validation import check_range
from visavoid.robot.interfaces import MANOEUVRES
from visavoid.sim.robots.base import CameraConfig


def _aerial_camera() -> CameraConfig:
    return CameraConfig(
        "front",
        yaw_deg=0.0,
        pitch_deg=0.0,
        pos_m=(0.0, 0.0, 0.0),
        width_px=128,
        height_px=96,
        hfov_deg=70.0,
    )


def _default_library() -> dict[str, tuple[tuple[float, float, float], ...]]:
    # Waypoints in the body frame at the start of the manoeuvre: (forward, left, up), m.
    # The diagonals run 30° out, inside the camera's 35° half view, so the image shows
    # where they go.
    return {
        "forward": ((5.0, 0.0, 0.0),),
        "diagonal-left": ((6.0, 3.5, 0.0),),
        "diagonal-right": ((6.0, -3.5, 0.0),),
        "up": ((0.0, 0.0, 3.0), (5.0, 0.0, 3.0)),
    }


@dataclass(frozen=True)
class AerialConfig:
    """The aerial robot.

    Attributes:
        name: robot name.
        camera: the forward camera.
        radius_m: radius of the sphere that must stay clear of obstacles, m.
        start_altitude_m: hover height at reset, m.
        manoeuvres: manoeuvre name -> body-frame waypoints (forward, left, up), m.
        check_step_m: spacing of the collision checks along a manoeuvre, m.
        speed_m_s: flight speed, for the time a manoeuvre takes, m/s.
        execution_noise_m: standard deviation of a random offset added to every waypoint of
            a flown manoeuvre (per axis, from the robot's seed), m: wind and drift; 0 flies
            the plan exactly.

    >>> AerialConfig().camera.width_px
    128
    """

    name: str = "aerial"
    camera: CameraConfig = field(default_factory=_aerial_camera)
    radius_m: float = 0.35
    start_altitude_m: float = 1.5
    manoeuvres: dict = field(default_factory=_default_library)
    check_step_m: float = 0.1
    speed_m_s: float = 1.0
    execution_noise_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("radius_m", "start_altitude_m", "check_step_m", "speed_m_s"):
            check_range("AerialConfig", name, getattr(self, name), 0.0, low_open=True)
        check_range("AerialConfig", "execution_noise_m", self.execution_noise_m, 0.0, 5.0)
        if self.start_altitude_m <= self.radius_m:
            raise ValueError(
                f"Got {self.start_altitude_m} for `start_altitude_m` and {self.radius_m} for "
                f"`radius_m`; the robot must start above the ground (altitude > radius)."
            )
        if sorted(self.manoeuvres) != sorted(MANOEUVRES):
            raise ValueError(
                f"AerialConfig.manoeuvres must define exactly {list(MANOEUVRES)}. "
                f"Got {sorted(self.manoeuvres)}."
            )

    @property
    def cameras(self) -> tuple[CameraConfig, ...]:
        return (self.camera,)

    def to_dict(self) -> dict:
        """JSON-able copy (for dataset metadata)."""
        return asdict(self)
