"""The FumeBot course tests as a Gymnasium environment: the pilot's reinforcement-learning
fine-tune trains here (`visavoid.fumebot.rl`).

The agent presses one of the three keys (`Discrete(3)`, an index into `KEYS`) and sees what
the CNN pilot sees: its input planes (`InputLayout`: the 80x60 gray frames of its memory, and
the previous key's planes with `prev_key`), uint8, channels first. Each episode is one course
test (`CourseTask`: the test's world, variant and start, the goal test, the first contact
ends it) on the next world seed: episode k drives test `tests[k % len(tests)]` on world seed
`world_seed + k`, so the same seeds give the same episodes.

The reward (`CourseReward`) pays progress to the goal (the drop in the shortest clear path's
length, per metre), costs a contact and each key switch, and pays reaching the goal.

>>> env = CourseEnv(["gate-0.6m"], world_seed=0, seconds=1.0)
>>> x, info = env.reset(seed=0)
>>> x.shape, x.dtype.name, info["test"]
((1, 60, 80), 'uint8', 'gate-0.6m')
>>> x, reward, terminated, truncated, info = env.step(1)  # W
>>> reward > 0, terminated
(True, False)
>>> env.close()
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from visavoid._validation import check_range
from visavoid.fumebot.cnn_inputs import InputLayout
from visavoid.fumebot.cnn_nets import H, W
from visavoid.robot.fumebot_keys import DEFAULT_FPS, KEYS, gray_input, motion_command


@dataclass(frozen=True)
class CourseReward:
    """The fine-tune's reward terms.

    Attributes:
        progress: per metre the shortest clear path to the goal got shorter (negative when
            it got longer).
        contact: lost on the first contact, which ends the episode.
        switch: lost at each frame whose key differs from the frame before's (the paper's
            saw-tooth driving; the course target is at most 2 switches a second).
        goal: paid on reaching the goal without contact.
    """

    progress: float = 1.0
    contact: float = 5.0
    switch: float = 0.02
    goal: float = 2.0

    def __post_init__(self):
        for name in ("progress", "contact", "switch", "goal"):
            check_range("CourseReward", name, getattr(self, name), 0.0, 1000.0)

    def to_dict(self) -> dict:
        return asdict(self)


class CourseEnv(gym.Env):
    """FumeBot on course tests, driven by keys, observed as the CNN pilot's input.

    Args:
        tests: course test names (`visavoid.tasks.course.COURSE_TESTS`), taken in turn.
        world_seed: world seed of the first episode; episode k uses `world_seed + k`.
        seed: the trials' seed (start jitter, the robot's noise): episode k uses
            `seed * 100_003 + k`.
        layout: the pilot's input (memory and previous-key planes).
        seconds: time limit of an episode, simulated s (truncation).
        fps: key decisions per simulated second.
        raw_size: camera frame (width, height), px.
        world_options: more world options (`{"randomize": True}`: domain randomisation).
        reward: the reward terms.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": DEFAULT_FPS}  # noqa: RUF012

    def __init__(
        self,
        tests: Sequence[str],
        *,
        world_seed: int = 0,
        seed: int = 0,
        layout: InputLayout | None = None,
        seconds: float = 60.0,
        fps: float = DEFAULT_FPS,
        raw_size: tuple[int, int] = (160, 120),
        world_options: dict | None = None,
        reward: CourseReward | None = None,
        render_mode: str | None = None,
    ):
        from visavoid.tasks.course import course_test

        self.tests = [course_test(t).name for t in tests]  # unknown names fail here
        if not self.tests:
            raise ValueError("CourseEnv needs at least one course test.")
        check_range("CourseEnv", "seconds", seconds, 1.0 / fps, 3600.0)
        self.world_seed, self.seed_base = int(world_seed), int(seed)
        self.layout = layout or InputLayout()
        if self.layout.memory == "recurrent":
            raise ValueError("CourseEnv: a recurrent pilot reads windows, not planes; use "
                             "memory none, concat or stack.")  # fmt: skip
        self.seconds, self.fps, self.raw_size = float(seconds), float(fps), tuple(raw_size)
        self.world_options = dict(world_options or {})
        self.reward_terms = reward or CourseReward()
        self.render_mode = render_mode
        self.observation_space = spaces.Box(0, 255, (self.layout.in_channels, H, W), dtype=np.uint8)
        self.action_space = spaces.Discrete(len(KEYS))
        self.episodes = 0
        self._run = self._task = None

    # ---- the episode ----------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """The next episode (`seed` restarts the count: episode `seed` is driven next)."""
        from visavoid.runtime import Rollout
        from visavoid.sim.sim_robot import make_sim_robot
        from visavoid.tasks.course import CourseTask, CourseTrialSpec

        super().reset(seed=seed)
        if seed is not None:
            self.episodes = int(seed)
        self._end()
        k = self.episodes
        self.episodes += 1
        spec = CourseTrialSpec(
            policy="rl",
            test=self.tests[k % len(self.tests)],
            world_seed=self.world_seed + k,
            seed=self.seed_base * 100_003 + k,
            seconds=self.seconds,
            fps=self.fps,
            raw_size=self.raw_size,
            world_options=self.world_options,
        )
        task = self._task = CourseTask(spec)
        robot = make_sim_robot(task.world, task.config, seed=spec.seed, start=task.start_pose)
        self._run = Rollout(robot, task, close=True)
        obs = self._run.start()
        # a goal pilot's goal, dead-reckoned as the cnn policy does
        from visavoid.fumebot.policy import Odometer
        from visavoid.fumebot.samples import goal_in_robot_frame

        self._odometer, self._t = Odometer(), obs.t_s
        self._goal = tuple(goal_in_robot_frame(robot.start_pose, task.world.goal_m)[0])
        self._frames = self.layout.new_history()
        self._last_image = obs.images["front"]
        self._frames.append(gray_input(self._last_image))
        self._prev_key: int | None = None
        self._length = task.judge.path_length_m(*obs.truth.pose[:2])
        self.switches = 0
        return self._observation(), {"test": spec.test, "world_seed": spec.world_seed}

    def step(self, action):
        if self._run is None:
            raise RuntimeError("Call reset() before step().")
        a = int(action)
        if not 0 <= a < len(KEYS):
            raise ValueError(f"An action is a key index 0..{len(KEYS) - 1}. Got {action!r}.")
        key, task, terms = KEYS[a], self._task, self.reward_terms
        step, done = self._run.step(motion_command(key, task.config), info={"key": key})
        obs = step.next_observation
        moved = obs.odometry if obs.odometry is not None else step.executed
        self._odometer.move(moved.v_m_s, float(obs.gyro_rad_s[2]), obs.t_s - self._t)
        self._t = obs.t_s
        length = task.judge.path_length_m(*obs.truth.pose[:2])
        progress = self._length - length if math.isfinite(length + self._length) else 0.0
        self._length = length
        reward = terms.progress * progress
        if self._prev_key is not None and a != self._prev_key:
            reward -= terms.switch
            self.switches += 1
        if task.collided:
            reward -= terms.contact
        elif task.completed:
            reward += terms.goal
        terminated = bool(task.collided or task.completed)
        truncated = bool(done and not terminated)
        self._prev_key = a
        self._last_image = obs.images["front"]
        self._frames.append(gray_input(self._last_image))
        info = {"key": key, "collided": task.collided, "completed": task.completed,
                "progress_m": progress}  # fmt: skip
        if done:
            info["episode_result"] = self._end()
        return self._observation(), float(reward), terminated, truncated, info

    def _observation(self) -> np.ndarray:
        goal = self._odometer.to_robot(self._goal) if self.layout.goal else None
        return self.layout.from_history(list(self._frames), self._prev_key, goal)[0]

    def _end(self) -> dict | None:
        """Close the running episode; its course result's summary (None when none ran)."""
        if self._run is None:
            return None
        self._run.end()
        result = self._task.metrics().summary()
        self._run = None
        return result

    def render(self):
        if self.render_mode == "rgb_array" and self._run is not None:
            return self._last_image
        return None

    def close(self) -> None:
        self._end()


__all__ = ["CourseEnv", "CourseReward"]
