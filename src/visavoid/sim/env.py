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
from visavoid.robot.specs import AerialConfig, robot_config
from visavoid.sim.sim_robot import make_sim_robot
from visavoid.sim.worlds import make_world

COLLISION_PENALTY = 10.0  #: reward lost on a collision, which also ends the episode


class EpisodeTask:
    """The environment's task: start where `reset` says; after each step, the reward (the
    distance travelled, minus `COLLISION_PENALTY` on a collision), termination (a
    collision) and truncation (`max_steps`)."""

    def __init__(self, seed: int | None, start: int, max_steps: int):
        self.seed, self.start_index, self.max_steps = seed, start, max_steps
        self.steps, self.reward, self.terminated, self.truncated = 0, 0.0, False, False

    def start(self, robot) -> Observation:
        self.steps = 0
        return robot.reset(seed=self.seed, start=self.start_index)

    def update(self, robot, step) -> bool:
        before, after = step.observation.truth, step.next_observation.truth
        moved = math.hypot(
            *(after.pose[:2] - before.pose[:2]), after.altitude_m - before.altitude_m
        )
        self.steps += 1
        self.terminated = bool(after.collision)
        self.reward = moved - (COLLISION_PENALTY if self.terminated else 0.0)
        self.truncated = self.steps >= self.max_steps
        return self.terminated or self.truncated

    def next_observation(self, robot, step) -> Observation:
        return step.next_observation

    def metrics(self) -> dict:
        return {"steps": self.steps, "terminated": self.terminated, "truncated": self.truncated}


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
        self._run = None  # the episode's `Rollout`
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
        from visavoid.runtime import Rollout

        super().reset(seed=seed)
        start = (options or {}).get("start")
        if start is None:
            start = int(self.np_random.integers(len(self.world.starts)))
        if self._run is not None:
            self._run.end()
        self._task = EpisodeTask(seed, start, self.max_steps)
        self._run = Rollout(self.robot, self._task)
        obs = self._last = self._run.start()
        return self._convert(obs), self._info(obs)

    def step(self, action):
        """One step of the episode's rollout (`visavoid.runtime.Rollout`): the action is
        applied, the robot observed, and `EpisodeTask` scores the step."""
        if self._run is None:
            raise RuntimeError("Call reset() before step().")
        if self.aerial:
            command = Manoeuvre(MANOEUVRES[int(action)])
        else:
            a = np.asarray(action, dtype=np.float64).reshape(2)
            command = Command(float(a[0]), float(a[1]))
        step, _ = self._run.step(command)
        obs = self._last = step.next_observation
        t = self._task
        info = self._info(obs, step.executed)
        return self._convert(obs), float(t.reward), t.terminated, t.truncated, info

    def render(self):
        if self.render_mode == "rgb_array" and self._last is not None:
            return next(iter(self._last.images.values())).copy()
        return None

    def close(self) -> None:
        if self._run is not None:
            self._run.end()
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
