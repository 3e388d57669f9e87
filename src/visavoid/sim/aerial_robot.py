"""The kinematic aerial robot: hover, capture, fly a manoeuvre from a fixed library.

The robot is a mocap body carrying the camera. A manoeuvre is flown as straight legs
through body-frame waypoints; every `check_step_m` along them the robot's sphere is tested
against the world's solids (and the ground) with `mj_geomDistance`, and the flight stops at
the first point that would touch one.

>>> from visavoid.sim.worlds import make_world
>>> robot = AerialSimRobot(make_world("poles", seed=0), AerialConfig(), seed=0)
>>> obs = robot.observe()
>>> obs.images["front"].shape, obs.truth.labels["front"].dtype.name
((96, 128, 3), 'uint8')
>>> robot.apply(Manoeuvre("up")).name
'up'
>>> robot.close()
"""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np

from visavoid.robot.interfaces import Manoeuvre, Observation, Truth
from visavoid.robot.specs import AerialConfig
from visavoid.sim.render import import_mujoco
from visavoid.sim.robots.mjcf import aerial_robot_mjcf
from visavoid.sim.scene import Sim
from visavoid.sim.sim_robot import _start_pose, camera_rng
from visavoid.sim.worlds.base import World


class AerialSimRobot:
    """The simulated aerial robot.

    Args:
        world: usually an outdoor world.
        config: the robot.
        seed: picks the start pose when `start` is None.
        start: index into `world.starts`, an `(x_m, y_m, yaw_rad)` tuple, or None.
    """

    def __init__(self, world: World, config: AerialConfig, *, seed: int = 0, start=None):
        mujoco = import_mujoco()
        self.world, self.config = world, config
        cam = config.camera
        self._lens = world.camera_model  # a randomised world's camera (see `SimRobot`)
        built = config
        if self._lens is not None:
            built = replace(config, camera=self._lens.render_camera(cam))
        self._render_camera = built.camera
        self.sim = Sim(world, aerial_robot_mjcf(built), offscreen=(cam.width_px, cam.height_px))
        m = self.sim.model
        self._hull = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "hull")
        solid = ~self.sim.robot_geom & ~self.sim.decor_geom
        solid[self.sim.floor_geom] = False
        self._solids = np.flatnonzero(solid[: m.ngeom])
        self._fromto = np.zeros(6)
        self.reset(seed=seed, start=start)

    def reset(self, *, seed: int | None = None, start=None) -> Observation:
        """Hover at a start pose at `start_altitude_m`; return the first observation."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
            self._camera_rng = camera_rng(seed)
        x, y, yaw = _start_pose(self.world, start, self._rng)
        self.start_pose = (x, y, yaw)
        self._pos = np.array([x, y, self.config.start_altitude_m])
        self._yaw = yaw
        self.t_s = 0.0
        self._collision = False
        self._place(self._pos)
        self._obs: Observation | None = None
        self.last_path = self._pos[None].copy()
        return self.observe()

    def observe(self) -> Observation:
        """Capture one image with its per-pixel class labels (cached until the next apply)."""
        if self._obs is None:
            cam, r = self.config.camera, self._render_camera
            rgb, labels = self.sim.render(cam.name, r.height_px, r.width_px, labels=True)
            if self._lens is not None:  # a hover: no turn during the exposure
                rgb, labels = self._lens.apply(
                    rgb, labels, self._camera_rng, frame_hw=(cam.height_px, cam.width_px)
                )
            self._obs = Observation(
                t_s=round(self.t_s, 9),
                images={cam.name: rgb},
                truth=Truth(
                    pose=np.array([self._pos[0], self._pos[1], self._yaw]),
                    collision=self._collision,
                    labels={cam.name: labels},
                    clearance_m=self.clearance_m(self._pos),
                    altitude_m=float(self._pos[2]),
                ),
            )
        return self._obs

    def apply(self, command: Manoeuvre, *, exact: bool = False) -> Manoeuvre:
        """Fly manoeuvre `command`, stopping short of the first collision; return it.

        The points flown through (start, each waypoint reached, the stop) are left in
        `last_path` ((K, 3), m). `exact` flies the plan without `execution_noise_m` (for
        checking which manoeuvres are truly safe).
        """
        if not isinstance(command, Manoeuvre):
            raise TypeError(
                f"The aerial robot takes a Manoeuvre (one of forward, "
                f"diagonal-left, diagonal-right, up). Got {type(command).__name__}."
            )
        c, s = math.cos(self._yaw), math.sin(self._yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        start = self._pos.copy()
        plan = np.asarray(self.config.manoeuvres[command.name], dtype=np.float64)
        if self.config.execution_noise_m > 0 and not exact:
            plan = plan + self._rng.normal(0.0, self.config.execution_noise_m, plan.shape)
        points = [start] + [start + rot @ wp for wp in plan]
        self._collision = False
        travelled = 0.0
        flown = [start]
        for a, b in itertools.pairwise(points):
            length = float(np.linalg.norm(b - a))
            n = max(1, math.ceil(length / self.config.check_step_m))
            for k in range(1, n + 1):
                p = a + (b - a) * k / n
                if self.clearance_m(p, reach_m=self.config.check_step_m) <= 0.0:
                    self._collision = True
                    break
                self._pos = p
            travelled += float(np.linalg.norm(self._pos - a))
            flown.append(self._pos.copy())
            if self._collision:
                break
        self.last_path = np.array(flown)
        self._place(self._pos)
        self.t_s += travelled / self.config.speed_m_s
        self._obs = None
        return command

    def face(self, yaw_rad: float) -> None:
        """Turn on the spot to heading `yaw_rad` (a hover turn: nothing is touched)."""
        if not math.isfinite(yaw_rad):
            raise ValueError(f"The heading must be finite radians. Got {yaw_rad}.")
        self._yaw = float(yaw_rad)
        self._place(self._pos)
        self._obs = None

    def clearance_m(self, position: np.ndarray, *, reach_m: float = 10.0) -> float:
        """Gap between the robot's sphere at `position` and the nearest solid or the ground, m.

        Solids farther than `reach_m` are not looked at: the answer is capped at `reach_m`.
        """
        mujoco = import_mujoco()
        self._place(position)
        m, d = self.sim.model, self.sim.data
        reach = self.config.radius_m + reach_m
        dist = np.linalg.norm(d.geom_xpos[self._solids] - position, axis=1)
        near = self._solids[dist < reach + m.geom_rbound[self._solids]]
        best = min(float(position[2] - self.config.radius_m), reach_m)
        for gid in near:
            gap = mujoco.mj_geomDistance(m, d, self._hull, int(gid), reach_m, self._fromto)
            best = min(best, gap)
        return best

    def _place(self, position: np.ndarray) -> None:
        mujoco = import_mujoco()
        d = self.sim.data
        d.mocap_pos[0] = position
        d.mocap_quat[0] = (math.cos(self._yaw / 2), 0.0, 0.0, math.sin(self._yaw / 2))
        mujoco.mj_kinematics(self.sim.model, d)
        mujoco.mj_camlight(self.sim.model, d)

    def close(self) -> None:
        """Free the renderers."""
        self.sim.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
