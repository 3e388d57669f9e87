"""Simulated robots behind the `Robot` protocol.

`SimRobot` drives a differential-drive base (Pioneer, FumeBot) through MuJoCo physics;
`AerialSimRobot` flies the kinematic aerial robot. `make_sim_robot` builds either from a
world and a robot name.

>>> from visavoid.sim.worlds import make_world
>>> robot = make_sim_robot(make_world("office", seed=0), "pioneer", seed=0)
>>> executed = robot.apply(Command(0.2, 0.0))
>>> obs = robot.observe()
>>> obs.images["left"].shape, obs.laser_m.shape
((96, 128, 3), (181,))
>>> robot.close()
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from visavoid.robot.interfaces import Command, Observation, Odometry, Truth
from visavoid.robot.specs import AerialConfig, DiffDriveConfig, robot_config
from visavoid.sim.robots.mjcf import ground_robot_mjcf
from visavoid.sim.scene import Sim
from visavoid.sim.worlds.base import World


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def _start_pose(world: World, start, rng: np.random.Generator) -> tuple[float, float, float]:
    if start is None:
        return world.starts[int(rng.integers(len(world.starts)))]
    if isinstance(start, (int, np.integer)):
        if not 0 <= start < len(world.starts):
            raise ValueError(
                f"World {world.name!r} has {len(world.starts)} start poses; "
                f"start index {start} is out of range."
            )
        return world.starts[int(start)]
    x, y, yaw = (float(v) for v in start)
    return x, y, yaw


#: the stream of a robot's seed that draws its camera model's noise and shake
CAMERA_STREAM = 1


def camera_rng(seed: int) -> np.random.Generator:
    """The per-episode generator of a camera model's frame noise, from the robot's seed."""
    return np.random.default_rng([int(seed), CAMERA_STREAM])


class SimRobot:
    """A simulated differential-drive robot.

    In a randomised world (`World.camera_model` set), the RGB cameras render at the lens's
    field of view and size (`CameraModel.render_camera`) and every frame goes through the
    camera model (labels through its lens map); the images keep the cameras' sizes.

    Args:
        world: the world to drive in.
        config: the robot (e.g. `PioneerConfig()`).
        seed: seeds the start-pose choice and sensor noise.
        start: start pose index into `world.starts`, an `(x_m, y_m, yaw_rad)` tuple, or
            None for a random start from `seed`.
    """

    def __init__(self, world: World, config: DiffDriveConfig, *, seed: int = 0, start=None):
        self.world, self.config = world, config
        # The offscreen buffer is as large as the largest camera: a larger one costs time.
        max_w = max([c.width_px for c in config.cameras] + [64])
        max_h = max([c.height_px for c in config.cameras] + [48])
        self._lens = world.camera_model
        built = config
        if self._lens is not None:
            built = replace(config, cameras=tuple(map(self._lens.render_camera, config.cameras)))
        self._render_cameras = {c.name: c for c in built.cameras}
        self.sim = Sim(world, ground_robot_mjcf(built), offscreen=(max_w, max_h))
        m = self.sim.model
        self._n_substeps = max(1, round(config.control_period_s / m.opt.timestep))
        self._wheel_dofs = [m.jnt_dofadr[m.joint(f"wheel_{s}").id] for s in ("left", "right")]
        self._gyro_adr = m.sensor_adr[m.sensor("gyro").id]
        self._laser_dirs = self._ray_directions(config.laser or config.truth_laser)
        self._mount = None
        if config.pan_tilt is not None:
            self._mount = (
                [m.jnt_qposadr[m.joint(f"camera_{j}").id] for j in ("pan", "tilt")],
                [m.actuator(f"camera_{j}").id for j in ("pan", "tilt")],
            )
        self._thermal = None
        self._seed = seed
        self.reset(seed=seed, start=start)

    # ----------------------------------------------------------------- Robot protocol
    def reset(self, *, seed: int | None = None, start=None) -> Observation:
        """Put the robot at a start pose, at rest; return the first observation."""
        import mujoco

        if seed is not None:
            self._rng = np.random.default_rng(seed)
            self._camera_rng = camera_rng(seed)
        m, d = self.sim.model, self.sim.data
        mujoco.mj_resetData(m, d)
        self.start_pose = _start_pose(self.world, start, self._rng)
        x, y, yaw = self.start_pose
        d.qpos[0:3] = (x, y, 0.001)
        d.qpos[3:7] = _yaw_quat(yaw)
        mujoco.mj_forward(m, d)
        self.t_s = 0.0
        self._collision = False
        self._obs: Observation | None = None
        self._pan_tilt_target = np.zeros(2)  # rad
        self._pan_tilt_ctrl = np.zeros(2)  # the servo set points, slewing to the target
        return self.observe()

    def apply(self, command: Command) -> Command:
        """Drive with `command` for one control period; return the command executed.

        The speed and yaw rate are clipped to the config limits, then both wheel speeds are
        scaled down together if one exceeds `wheel_speed_max_rad_s`.
        """
        import mujoco

        if not isinstance(command, Command):
            raise TypeError(
                f"{self.config.name} takes a Command(v_m_s, w_rad_s). Got {type(command).__name__}."
            )
        from visavoid.robot.kinematics import wheel_speeds

        left, right, executed = wheel_speeds(command, self.config)
        wheels = np.array([left, right])
        v, w = executed.v_m_s, executed.w_rad_s
        d = self.sim.data
        d.ctrl[:2] = wheels
        if self._mount is not None:
            step = np.radians(self.config.pan_tilt.speed_deg_s) * self.config.control_period_s
            delta = np.clip(self._pan_tilt_target - self._pan_tilt_ctrl, -step, step)
            self._pan_tilt_ctrl = self._pan_tilt_ctrl + delta
            d.ctrl[self._mount[1]] = self._pan_tilt_ctrl
        mujoco.mj_step(self.sim.model, d, nstep=self._n_substeps)
        self.t_s += self._n_substeps * self.sim.model.opt.timestep
        self._collision = self.sim.robot_collision()
        self._obs = None
        return Command(v, w)

    def observe(self, *, render: bool = True) -> Observation:
        """Render the cameras, scan, read gyro and encoders (cached until the next apply).

        Args:
            render: False skips the cameras (`images` and `truth.labels` are empty), for
                experts and data collectors that need the laser only on most steps.
        """
        if self._obs is not None and (self._obs.images or not render or not self.config.cameras):
            return self._obs
        cfg, sim = self.config, self.sim
        d = sim.data
        images, labels = {}, {}
        for cam in cfg.cameras if render else ():
            r = self._render_cameras[cam.name]
            rgb, lab = sim.render(cam.name, r.height_px, r.width_px, labels=cfg.render_labels)
            if self._lens is not None:
                rgb, lab = self._lens.apply(
                    rgb,
                    lab,
                    self._camera_rng,
                    frame_hw=(cam.height_px, cam.width_px),
                    yaw_rate_rad_s=float(d.sensordata[self._gyro_adr + 2]),
                )
            images[cam.name] = rgb
            if lab is not None:
                labels[cam.name] = lab
        scan = self._scan()
        laser = None
        if cfg.laser is not None:
            laser = scan
            if cfg.laser.noise_std_m > 0:
                noise = self._rng.normal(0.0, cfg.laser.noise_std_m, scan.shape)
                laser = np.clip(scan + noise, 0.0, cfg.laser.max_range_m).astype(np.float32)
        wl, wr = d.qvel[self._wheel_dofs]
        r = cfg.wheel_radius_m
        odom = Odometry(float(r * (wl + wr) / 2), float(r * (wr - wl) / (2 * cfg.half_axle_m)))
        pose = sim.body_pose()
        truth = Truth(
            pose=pose,
            collision=self._collision,
            labels=labels,
            scan_m=scan,
            clearance_m=max(0.0, float(scan.min()) - 0.0) if cfg.laser else math.inf,
        )
        self._obs = Observation(
            t_s=round(self.t_s, 9),
            images=images,
            laser_m=laser,
            gyro_rad_s=d.sensordata[self._gyro_adr : self._gyro_adr + 3].astype(np.float32),
            odometry=odom,
            truth=truth,
        )
        return self._obs

    # ----------------------------------------------------------------- camera mount
    def point_camera(self, pan_deg: float, tilt_deg: float) -> tuple[float, float]:
        """Send the pan/tilt servos to these angles (clipped to the mount's range); they get
        there at the servo's slew rate over the next `apply` calls. Returns the target.

        Raises:
            ValueError: the robot has no pan/tilt mount, or an angle is not finite.
        """
        if self._mount is None:
            raise ValueError(
                f"The {self.config.name} robot has no pan/tilt mount (its config's `pan_tilt` "
                "is None); use fumebot, or give the config a PanTiltConfig."
            )
        if not (math.isfinite(pan_deg) and math.isfinite(tilt_deg)):
            raise ValueError(f"Pan and tilt must be finite degrees. Got {pan_deg}, {tilt_deg}.")
        target = self.config.pan_tilt.clip(float(pan_deg), float(tilt_deg))
        self._pan_tilt_target = np.radians(target)
        return target

    @property
    def camera_angles_deg(self) -> tuple[float, float] | None:
        """(pan, tilt) the mount is at now, degrees; None without a mount."""
        if self._mount is None:
            return None
        pan, tilt = np.degrees(self.sim.data.qpos[self._mount[0]])
        return float(pan), float(tilt)

    def thermal_image(self, sources=()) -> np.ndarray:
        """(H, W) float32 temperatures (degrees C) the thermal camera sees now.

        Args:
            sources: the world's `SensorSource`s; temperature sources warm what is near them
                (read on the first call).

        Raises:
            ValueError: the robot has no thermal camera.
        """
        if self.config.thermal is None:
            raise ValueError(
                f"The {self.config.name} robot has no thermal camera (its config's `thermal` is "
                "None); use fumebot, or give the config a ThermalCameraConfig."
            )
        if self._thermal is None:
            from visavoid.sim.thermal import ThermalRenderer

            self._thermal = ThermalRenderer(
                self.sim, self.config.thermal, sources=sources, seed=self._seed
            )
        return self._thermal.render()

    def close(self) -> None:
        """Free the renderers."""
        self.sim.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ----------------------------------------------------------------- helpers
    @staticmethod
    def _ray_directions(laser) -> np.ndarray:
        a = laser.angles_rad
        return np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)

    def _scan(self) -> np.ndarray:
        """(n_rays,) float32 exact ranges of the (truth) laser, m."""
        laser = self.config.laser or self.config.truth_laser
        d = self.sim.data
        rot = d.xmat[self.sim.root_body].reshape(3, 3)
        origin = d.xpos[self.sim.root_body] + rot @ np.asarray(laser.pos_m)
        dist, _ = self.sim.ray_scan(origin, self._laser_dirs @ rot.T, laser.max_range_m)
        return dist.astype(np.float32)


def make_sim_robot(
    world: World,
    robot: str | DiffDriveConfig | AerialConfig = "pioneer",
    *,
    seed: int = 0,
    start=None,
):
    """A simulated robot of name or config `robot` in `world`."""
    config = robot_config(robot) if isinstance(robot, str) else robot
    if isinstance(config, AerialConfig):
        from visavoid.sim.aerial_robot import AerialSimRobot

        return AerialSimRobot(world, config, seed=seed, start=start)
    return SimRobot(world, config, seed=seed, start=start)


__all__ = ["CAMERA_STREAM", "SimRobot", "camera_rng", "make_sim_robot"]
