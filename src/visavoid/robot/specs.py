"""Robot specs: the config dataclasses of the Pioneer, FumeBot and aerial robots and their
parts (cameras, laser, pan/tilt mount, thermal camera), with units in the field names.

Plain data: nothing here imports MuJoCo, torch or the simulator, so the robot agent, the
web UI and a remote client read the same specs the simulator builds its robots from (the
MJCF of a spec is `visavoid.sim.robots.mjcf`). `visavoid.sim.robots` re-exports every name
here, the import path of older code.

FumeBot numbers from the FumeBot paper's Table A1: half axle 166 mm, wheel radius 70 mm,
forward speed 0.2-0.3 m/s, turn speed 45-75 °/s, turn radius 332 mm for curved motion.

>>> robot_names()
['pioneer', 'fumebot', 'aerial']
>>> robot_config("pioneer").cameras[0].name
'left'
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from visavoid._validation import check_range, did_you_mean
from visavoid.robot.interfaces import MANOEUVRES


@dataclass(frozen=True)
class CameraConfig:
    """A pinhole RGB camera on the robot.

    Attributes:
        name: camera name, the key in `Observation.images`.
        yaw_deg: optical axis left of the robot's forward axis, degrees.
        pitch_deg: optical axis above the horizon, degrees (negative looks down).
        pos_m: (x, y, z) in the robot frame, m.
        width_px: image width, pixels.
        height_px: image height, pixels.
        hfov_deg: horizontal field of view, degrees.
    """

    name: str
    yaw_deg: float = 0.0
    pitch_deg: float = 0.0
    pos_m: tuple[float, float, float] = (0.0, 0.0, 0.4)
    width_px: int = 128  # paper resolution of the optical-flow cameras
    height_px: int = 96
    hfov_deg: float = 60.0

    def __post_init__(self) -> None:
        owner = f"CameraConfig({self.name!r})"
        check_range(owner, "width_px", self.width_px, 8, 2048, kind=int)
        check_range(owner, "height_px", self.height_px, 8, 2048, kind=int)
        check_range(owner, "hfov_deg", self.hfov_deg, 1.0, 170.0)
        check_range(owner, "pitch_deg", self.pitch_deg, -89.0, 89.0)

    @property
    def fovy_deg(self) -> float:
        """Vertical field of view, degrees (what MuJoCo takes)."""
        t = math.tan(math.radians(self.hfov_deg) / 2) * self.height_px / self.width_px
        return math.degrees(2 * math.atan(t))

    @property
    def focal_px(self) -> float:
        """Focal length, pixels."""
        return self.width_px / 2 / math.tan(math.radians(self.hfov_deg) / 2)


@dataclass(frozen=True)
class LaserConfig:
    """A planar laser scanner (SICK-like).

    Attributes:
        n_rays: number of beams, evenly spread over `fov_deg`, first beam on the right.
        fov_deg: angular span, degrees, centred on the forward axis.
        max_range_m: readings beyond this are reported as this value, m.
        pos_m: (x, y, z) of the scanner in the robot frame, m.
        noise_std_m: Gaussian range noise, m (0 for exact ranges).
    """

    n_rays: int = 181
    fov_deg: float = 180.0
    max_range_m: float = 8.0
    pos_m: tuple[float, float, float] = (0.2, 0.0, 0.3)
    noise_std_m: float = 0.0

    def __post_init__(self) -> None:
        check_range("LaserConfig", "n_rays", self.n_rays, 2, 10000, kind=int)
        check_range("LaserConfig", "fov_deg", self.fov_deg, 0.0, 360.0, low_open=True)
        check_range("LaserConfig", "max_range_m", self.max_range_m, 0.0, low_open=True)
        check_range("LaserConfig", "noise_std_m", self.noise_std_m, 0.0)

    @property
    def angles_rad(self) -> np.ndarray:
        """(n_rays,) beam angles, rad, from -fov/2 (right) to +fov/2 (left)."""
        half = math.radians(self.fov_deg) / 2
        return np.linspace(-half, half, self.n_rays)


@dataclass(frozen=True)
class PanTiltConfig:
    """A pan/tilt camera mount: two hobby servos (FumeBot: Tower Pro SG90) under the cameras.

    In the simulator the mount is two hinge joints (pan about the vertical, then tilt about
    the sideways axis) with position servos; every camera rides on it. Angles are relative to
    each camera's own `yaw_deg` and `pitch_deg`.

    Attributes:
        pos_m: (x, y, z) of the pivot in the robot frame, m.
        pan_range_deg: (right, left) pan limits, degrees (positive pans left).
        tilt_range_deg: (down, up) tilt limits, degrees (positive tilts up).
        speed_deg_s: servo slew rate, degrees per second (SG90: 0.1 s per 60°).
    """

    pos_m: tuple[float, float, float] = (0.17, 0.0, 0.2)
    pan_range_deg: tuple[float, float] = (-90.0, 90.0)
    tilt_range_deg: tuple[float, float] = (-30.0, 45.0)
    speed_deg_s: float = 600.0

    def __post_init__(self) -> None:
        for name in ("pan_range_deg", "tilt_range_deg"):
            lo, hi = getattr(self, name)
            if not -180.0 <= lo <= 0.0 <= hi <= 180.0:
                raise ValueError(
                    f"PanTiltConfig.{name} must be (low, high) with -180 <= low <= 0 <= high "
                    f"<= 180 degrees. Got {(lo, hi)}."
                )
        check_range("PanTiltConfig", "speed_deg_s", self.speed_deg_s, 0.0, low_open=True)

    def clip(self, pan_deg: float, tilt_deg: float) -> tuple[float, float]:
        """The angles within the mount's limits.

        >>> PanTiltConfig().clip(120.0, -50.0)
        (90.0, -30.0)
        """
        (p0, p1), (t0, t1) = self.pan_range_deg, self.tilt_range_deg
        return float(min(max(pan_deg, p0), p1)), float(min(max(tilt_deg, t0), t1))


@dataclass(frozen=True)
class ThermalCameraConfig:
    """A thermal camera (FumeBot: FLIR Lepton 3, 160x120 at 9 fps, 57° across).

    The simulator renders it from per-object temperatures (`visavoid.sim.thermal`): each
    pixel shows the temperature of the surface it sees, then the image is blurred by the
    lens and gets the sensor's noise.

    Attributes:
        camera: where it sits and what it sees (name, pose, size, field of view).
        fps: frames per second.
        noise_c: temporal noise, degrees C (the Lepton's NETD is under 0.05).
        blur_px: Gaussian blur of the optics, pixels (0 for none).
    """

    camera: CameraConfig = field(
        default_factory=lambda: CameraConfig(
            "thermal",
            pitch_deg=-8.0,
            pos_m=(0.17, 0.0, 0.23),
            width_px=160,
            height_px=120,
            hfov_deg=57.0,
        )
    )
    fps: float = 9.0
    noise_c: float = 0.05
    blur_px: float = 0.8

    def __post_init__(self) -> None:
        check_range("ThermalCameraConfig", "fps", self.fps, 0.0, 60.0, low_open=True)
        check_range("ThermalCameraConfig", "noise_c", self.noise_c, 0.0)
        check_range("ThermalCameraConfig", "blur_px", self.blur_px, 0.0, 10.0)


@dataclass(frozen=True)
class DiffDriveConfig:
    """A differential-drive ground robot.

    Attributes:
        name: robot name.
        wheel_radius_m: drive wheel radius, m.
        half_axle_m: half the distance between the drive wheels, m.
        wheel_half_width_m: half the tyre width, m.
        chassis_half_m: (x, y, z) half sizes of the chassis box, m.
        chassis_mass_kg: chassis mass, kg.
        speed_max_m_s: forward speed limit (both directions), m/s.
        yaw_rate_max_deg_s: yaw-rate limit, degrees per second.
        wheel_speed_max_rad_s: wheel speed limit; both wheels are scaled down together when
            one would exceed it (as the FumeBot firmware does), rad/s.
        wheel_armature: rotor inertia added to each wheel joint, kg m^2 (motor + gearbox;
            without it wheels slip whenever the command changes).
        control_period_s: physics time per `apply`, s.
        cameras: the cameras.
        laser: the laser scanner, or None (a truth scan is still computed from `truth_laser`).
        truth_laser: where the simulator's truth range scan comes from.
        render_labels: also render per-pixel class labels into `Observation.truth`.
        pan_tilt: the cameras' pan/tilt mount, or None for cameras fixed to the chassis.
        thermal: a thermal camera (on the mount when there is one), or None.
    """

    name: str = "diffdrive"
    wheel_radius_m: float = 0.0975
    half_axle_m: float = 0.165
    wheel_half_width_m: float = 0.025
    chassis_half_m: tuple[float, float, float] = (0.22, 0.14, 0.07)
    chassis_mass_kg: float = 9.0
    speed_max_m_s: float = 0.6
    yaw_rate_max_deg_s: float = 100.0
    wheel_speed_max_rad_s: float = 12.0
    wheel_armature: float = 0.01
    control_period_s: float = 0.1
    cameras: tuple[CameraConfig, ...] = ()
    laser: LaserConfig | None = None
    truth_laser: LaserConfig = field(default_factory=LaserConfig)
    render_labels: bool = False
    pan_tilt: PanTiltConfig | None = None
    thermal: ThermalCameraConfig | None = None

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for name in (
            "wheel_radius_m",
            "half_axle_m",
            "wheel_half_width_m",
            "chassis_mass_kg",
            "speed_max_m_s",
            "yaw_rate_max_deg_s",
            "wheel_speed_max_rad_s",
        ):
            check_range(owner, name, getattr(self, name), 0.0, low_open=True)
        check_range(owner, "wheel_armature", self.wheel_armature, 0.0)
        check_range(owner, "control_period_s", self.control_period_s, 0.002, 10.0)
        names = [c.name for c in self.all_cameras]
        if len(set(names)) != len(names):
            raise ValueError(f"{owner} camera names must be unique. Got {names}.")
        if self.half_axle_m <= self.chassis_half_m[1]:
            raise ValueError(
                f"Got {self.half_axle_m} for `half_axle_m` and {self.chassis_half_m[1]} for the "
                f"chassis half width; the wheels must sit outside the chassis (half_axle_m > "
                f"chassis_half_m[1])."
            )

    @property
    def footprint_radius_m(self) -> float:
        """Radius of a disc around the wheel axle centre holding the whole robot, m."""
        hx, hy, _ = self.chassis_half_m
        return math.hypot(hx + 0.03, max(hy, self.half_axle_m + self.wheel_half_width_m))

    @property
    def all_cameras(self) -> tuple[CameraConfig, ...]:
        """The RGB cameras, then the thermal camera's optics when there is one."""
        return self.cameras + ((self.thermal.camera,) if self.thermal is not None else ())

    def to_dict(self) -> dict:
        """JSON-able copy (for dataset metadata)."""
        return asdict(self)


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

    >>> FumeBotConfig().motion_speed_m_s, FumeBotConfig().laser is None
    (0.25, True)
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


_CONFIGS = {"pioneer": PioneerConfig, "fumebot": FumeBotConfig, "aerial": AerialConfig}


def robot_names() -> list[str]:
    """Names of the robots."""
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
    "AerialConfig",
    "CameraConfig",
    "DiffDriveConfig",
    "FumeBotConfig",
    "LaserConfig",
    "PanTiltConfig",
    "PioneerConfig",
    "ThermalCameraConfig",
    "robot_config",
    "robot_names",
]
