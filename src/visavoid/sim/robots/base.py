"""Shared robot parts: cameras, the planar laser and the differential-drive base."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from visavoid._validation import check_range
from visavoid.sim.scene import ROBOT_GROUP, RobotMJCF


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

    def mjcf(self) -> str:
        yaw, pitch = math.radians(self.yaw_deg), math.radians(self.pitch_deg)
        fwd = np.array(
            [math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), math.sin(pitch)]
        )
        right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
        up = np.cross(right, fwd)
        axes = " ".join(f"{v:.6g}" for v in (*right, *up))
        pos = " ".join(f"{v:.6g}" for v in self.pos_m)
        return (
            f'<camera name="{self.name}" pos="{pos}" xyaxes="{axes}" fovy="{self.fovy_deg:.6g}"/>'
        )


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

    def mjcf(self) -> RobotMJCF:
        """The robot's MJCF at the origin; `SimRobot` places it at a start pose."""
        r, axle = self.wheel_radius_m, self.half_axle_m
        hx, hy, hz = self.chassis_half_m
        cz = max(r + 0.01, hz + 0.03)  # chassis centre height: its bottom clears the floor
        caster_r = 0.03
        caster_x = hx - caster_r
        g = f'group="{ROBOT_GROUP}"'
        cams = self._cameras_mjcf()
        # Wheels collide as spheres: one contact point each. A cylinder touches the floor at
        # several points across the tyre, which scrub when turning and cut the yaw rate by up
        # to a quarter.
        wheels = []
        for side, y in (("left", axle), ("right", -axle)):
            wheels.append(f"""
      <body name="wheel_{side}" pos="0 {y:.6g} {r:.6g}">
        <joint name="wheel_{side}" type="hinge" axis="0 1 0" armature="{self.wheel_armature}"
               damping="0.01"/>
        <geom name="wheel_{side}" type="sphere" size="{r:.6g}" mass="0.6" friction="1.5"
              solref="0.004 1" {g} rgba="0.1 0.1 0.1 1"/>
      </body>""")
        body = f"""
    <body name="robot" pos="0 0 0.001">
      <freejoint name="robot_root"/>
      <geom name="chassis" type="box" size="{hx:.6g} {hy:.6g} {hz:.6g}" pos="-0.03 0 {cz:.6g}"
            mass="{self.chassis_mass_kg}" {g} rgba="0.7 0.1 0.1 1"/>
      <geom name="caster_rear" type="sphere" size="{caster_r:.6g}" pos="{-caster_x:.6g} 0
            {caster_r:.6g}" mass="0.1" condim="1" {g}/>
      <geom name="caster_front" type="sphere" size="{caster_r:.6g}" pos="{caster_x:.6g} 0
            {caster_r + 0.004:.6g}" mass="0.1" condim="1" {g}/>
      <site name="imu" pos="0 0 {cz:.6g}"/>
{cams}{"".join(wheels)}
    </body>"""
        kv = 20.0  # velocity servo gain, N m per rad/s
        acts = "".join(
            f'<velocity name="{s}" joint="wheel_{s}" kv="{kv}" '
            f'ctrlrange="{-self.wheel_speed_max_rad_s:.6g} {self.wheel_speed_max_rad_s:.6g}"/>'
            for s in ("left", "right")
        )
        if self.pan_tilt is not None:
            kp = 0.5  # N m per rad: with the 2e-4 armature a ~50 rad/s, critically damped servo
            acts += "".join(
                f'<position name="{j}" joint="{j}" kp="{kp}" ctrlrange="{lo:.6g} {hi:.6g}"/>'
                for j, (lo, hi) in (
                    ("camera_pan", np.radians(self.pan_tilt.pan_range_deg)),
                    ("camera_tilt", np.radians(self.pan_tilt.tilt_range_deg)),
                )
            )
        sensors = '<gyro name="gyro" site="imu"/>'
        return RobotMJCF(body=body, actuators=acts, sensors=sensors, root_body="robot")

    def _cameras_mjcf(self) -> str:
        """The cameras, on the pan/tilt mount's two hinges when there is one."""
        cams = self.all_cameras
        mount = self.pan_tilt
        if mount is None:
            return "\n".join(c.mjcf() for c in cams)
        px, py, pz = mount.pos_m
        local = [
            replace(c, pos_m=(c.pos_m[0] - px, c.pos_m[1] - py, c.pos_m[2] - pz)).mjcf()
            for c in cams
        ]
        (p0, p1), (t0, t1) = np.radians(mount.pan_range_deg), np.radians(mount.tilt_range_deg)
        # Light bodies (their inertia at the pivot: no gravity torque), armature for the servo
        # rotor, damping for a critically damped position loop.
        inertial = '<inertial pos="0 0 0" mass="0.01" diaginertia="1e-6 1e-6 1e-6"/>'
        joint = 'armature="2e-4" damping="0.02" limited="true"'
        return f"""
      <body name="camera_pan" pos="{px:.6g} {py:.6g} {pz:.6g}">
        {inertial}
        <joint name="camera_pan" type="hinge" axis="0 0 1" range="{p0:.6g} {p1:.6g}" {joint}/>
        <body name="camera_tilt">
          {inertial}
          <joint name="camera_tilt" type="hinge" axis="0 -1 0" range="{t0:.6g} {t1:.6g}"
                 {joint}/>
          {chr(10).join(local)}
        </body>
      </body>"""
