"""Gymnasium environments over every (world, robot) pair.

>>> import gymnasium as gym
>>> import visavoid.sim.env  # registers the ids
>>> env = gym.make("visavoid/Ground-v0", world="corridor", robot="pioneer", max_steps=5)
>>> obs, info = env.reset(seed=0)
>>> sorted(obs)
['gyro_rad_s', 'images', 'laser_m', 'odometry']
>>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
>>> env.close()
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from visavoid.robot.interfaces import MANOEUVRES, Command, Manoeuvre, Observation
from visavoid.robot.sim_robot import make_sim_robot
from visavoid.sim.robots import AerialConfig, robot_config
from visavoid.sim.worlds import make_world

COLLISION_PENALTY = 10.0  #: reward lost on a collision, which also ends the episode


class VisavoidEnv(gym.Env):
    """One robot in one generated world.

    Ground robots take `[v_m_s, w_rad_s]` (a Box within the robot's limits); the aerial robot
    takes a manoeuvre index (Discrete over `MANOEUVRES`). The reward is the distance
    travelled in the step, minus `COLLISION_PENALTY` on a collision, which terminates the
    episode; `max_steps` truncates it.

    Args:
        world: registered world name.
        robot: "pioneer", "fumebot" or "aerial".
        world_seed: seed of the world (the episode seed of `reset` picks the start pose).
        world_options: options of the world generator (e.g. `{"variant": "b"}`).
        max_steps: steps before truncation.
        render_mode: None or "rgb_array" (the first camera's image).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012 (gymnasium API)

    def __init__(
        self,
        world: str = "office",
        robot: str = "pioneer",
        *,
        world_seed: int = 0,
        world_options: dict | None = None,
        max_steps: int = 600,
        render_mode: str | None = None,
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array'. Got {render_mode!r}.")
        if not isinstance(max_steps, int) or max_steps < 1:
            raise ValueError(f"max_steps must be a positive int. Got {max_steps!r}.")
        self.world = make_world(world, world_seed, **(world_options or {}))
        self.config = robot_config(robot)
        self.robot = make_sim_robot(self.world, self.config, seed=0, start=0)
        self.render_mode, self.max_steps = render_mode, max_steps
        self.aerial = isinstance(self.config, AerialConfig)
        cams = {
            c.name: spaces.Box(0, 255, (c.height_px, c.width_px, 3), np.uint8)
            for c in self.config.cameras
        }
        obs_spaces: dict[str, spaces.Space] = {"images": spaces.Dict(cams)}
        if self.aerial:
            self.action_space = spaces.Discrete(len(MANOEUVRES))
            obs_spaces["altitude_m"] = spaces.Box(-np.inf, np.inf, (1,), np.float32)
        else:
            w = math.radians(self.config.yaw_rate_max_deg_s)
            v = self.config.speed_max_m_s
            self.action_space = spaces.Box(
                np.array([-v, -w], np.float32), np.array([v, w], np.float32), dtype=np.float32
            )
            if self.config.laser is not None:
                obs_spaces["laser_m"] = spaces.Box(
                    0.0, self.config.laser.max_range_m, (self.config.laser.n_rays,), np.float32
                )
            obs_spaces["gyro_rad_s"] = spaces.Box(-np.inf, np.inf, (3,), np.float32)
            obs_spaces["odometry"] = spaces.Box(-np.inf, np.inf, (2,), np.float32)
        self.observation_space = spaces.Dict(obs_spaces)
        self._steps = 0
        self._last: Observation | None = None

    def _convert(self, obs: Observation) -> dict:
        out: dict = {"images": dict(obs.images)}
        if self.aerial:
            out["altitude_m"] = np.array([obs.truth.altitude_m], np.float32)
            return out
        if obs.laser_m is not None:
            out["laser_m"] = obs.laser_m.astype(np.float32)
        out["gyro_rad_s"] = np.asarray(obs.gyro_rad_s, np.float32)
        out["odometry"] = np.array([obs.odometry.v_m_s, obs.odometry.w_rad_s], np.float32)
        return out

    def _info(self, obs: Observation, executed=None) -> dict:
        t = obs.truth
        return {
            "pose": t.pose.copy(),
            "collision": t.collision,
            "clearance_m": t.clearance_m,
            "executed": executed,
            "t_s": obs.t_s,
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode; `seed` picks the start pose, `options={"start": i}` fixes it."""
        super().reset(seed=seed)
        start = (options or {}).get("start")
        if start is None:
            start = int(self.np_random.integers(len(self.world.starts)))
        obs = self.robot.reset(seed=seed, start=start)
        self._steps, self._last = 0, obs
        return self._convert(obs), self._info(obs)

    def step(self, action):
        if self._last is None:
            raise RuntimeError("Call reset() before step().")
        before = self._last.truth.pose[:2].copy()
        alt_before = self._last.truth.altitude_m
        if self.aerial:
            executed = self.robot.apply(Manoeuvre(MANOEUVRES[int(action)]))
        else:
            a = np.asarray(action, dtype=np.float64).reshape(2)
            executed = self.robot.apply(Command(float(a[0]), float(a[1])))
        obs = self.robot.observe()
        self._steps += 1
        self._last = obs
        moved = math.hypot(*(obs.truth.pose[:2] - before), obs.truth.altitude_m - alt_before)
        terminated = bool(obs.truth.collision)
        reward = moved - (COLLISION_PENALTY if terminated else 0.0)
        truncated = self._steps >= self.max_steps
        return self._convert(obs), float(reward), terminated, truncated, self._info(obs, executed)

    def render(self):
        if self.render_mode == "rgb_array" and self._last is not None:
            return next(iter(self._last.images.values())).copy()
        return None

    def close(self) -> None:
        self.robot.close()


def _register() -> None:
    for env_id in ("visavoid/Ground-v0", "visavoid/Aerial-v0"):
        if env_id not in gym.registry:
            kwargs = {"robot": "aerial", "world": "trees"} if "Aerial" in env_id else {}
            gym.register(
                env_id,
                entry_point="visavoid.sim.env:VisavoidEnv",
                kwargs=kwargs,
                disable_env_checker=True,
            )


_register()
