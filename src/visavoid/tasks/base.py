"""The simplest tasks: a fixed number of steps, and a drive that stops at a collision or a
goal."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from visavoid.core.step import Step


class FixedSteps:
    """Run exactly `n_steps` steps from wherever the robot stands; metrics `{"steps"}`.

    >>> task = FixedSteps(2)
    >>> task.n_steps
    2
    """

    def __init__(self, n_steps: int):
        if not isinstance(n_steps, int) or n_steps < 1:
            raise ValueError(f"n_steps must be a positive int. Got {n_steps!r}.")
        self.n_steps = n_steps
        self.steps = 0

    def start(self, robot):
        self.steps = 0
        return robot.observe()

    def update(self, robot, step: Step) -> bool:
        self.steps += 1
        return self.steps >= self.n_steps

    def next_observation(self, robot, step: Step):
        return step.next_observation

    def metrics(self) -> dict:
        return {"steps": self.steps}


class DriveTask:
    """Drive up to `n_steps` steps; stop at a collision (with `stop_on_collision`) or when
    `goal(x_m, y_m)` holds for the pose after a step.

    Args:
        n_steps: the time limit, control steps (at least 1).
        stop_on_collision: end at the first step whose observation reports a collision.
        goal: `(x_m, y_m) -> bool`, or None for no goal.
        reset: when not None, `start` calls `robot.reset(**reset)` (e.g. `{"seed": 3,
            "start": 0}`); None starts from where the robot stands.

    Metrics: `{"steps", "collisions" (steps that ended touching something), "outcome"
    ("goal", "collision" or "timeout"), "path" ((steps + 1, 3) poses, or None without
    `obs.truth`)}`.

    >>> DriveTask(5, stop_on_collision=False).n_steps
    5
    """

    def __init__(
        self,
        n_steps: int,
        *,
        stop_on_collision: bool = True,
        goal: Callable[[float, float], bool] | None = None,
        reset: dict | None = None,
    ):
        if not isinstance(n_steps, int) or n_steps < 1:
            raise ValueError(f"n_steps must be a positive int. Got {n_steps!r}.")
        self.n_steps = n_steps
        self.stop_on_collision = stop_on_collision
        self.goal = goal
        self.reset = reset

    def start(self, robot):
        obs = robot.observe() if self.reset is None else robot.reset(**self.reset)
        self.steps, self.collisions, self.outcome = 0, 0, "timeout"
        self.poses = None if obs.truth is None else [obs.truth.pose.copy()]
        return obs

    def update(self, robot, step: Step) -> bool:
        self.steps += 1
        truth = step.next_observation.truth
        if truth is None:
            return self.steps >= self.n_steps
        if self.poses is not None:
            self.poses.append(truth.pose.copy())
        if truth.collision:
            self.collisions += 1
            if self.stop_on_collision:
                self.outcome = "collision"
                return True
        if self.goal is not None and self.goal(*truth.pose[:2]):
            self.outcome = "goal"
            return True
        return self.steps >= self.n_steps

    def next_observation(self, robot, step: Step):
        return step.next_observation

    def metrics(self) -> dict:
        return {
            "steps": self.steps,
            "collisions": self.collisions,
            "outcome": self.outcome,
            "path": None if self.poses is None else np.array(self.poses),
        }


class TimedDrive:
    """Drive `n_steps` steps from wherever the robot stands, whatever happens (a real robot
    cannot be reset); for remote evaluation over the robot link.

    Metrics: `{"steps", "distance_m" (along the true path when the robot reports truth,
    else `|v| * period_s` of the executed commands), "collided" (None without truth),
    "median_step_ms" (policy, link and robot), "path" (the true poses after each step, as
    lists; empty without truth)}`.

    >>> TimedDrive(3, period_s=0.1).metrics()["collided"] is None
    True
    """

    def __init__(self, n_steps: int, *, period_s: float):
        if not isinstance(n_steps, int) or n_steps < 1:
            raise ValueError(f"n_steps must be a positive int. Got {n_steps!r}.")
        self.n_steps, self.period_s = n_steps, period_s
        self.poses: list = []
        self.distance_m, self.collided, self.step_ms = 0.0, False, []

    def start(self, robot):
        self.poses, self.distance_m, self.collided, self.step_ms = [], 0.0, False, []
        return robot.observe()

    def update(self, robot, step: Step) -> bool:
        self.step_ms.append(1e3 * (step.act_s + step.apply_s + step.observe_s))
        truth = step.next_observation.truth
        if truth is not None:
            self.poses.append(truth.pose.tolist())
            self.collided |= truth.collision
        else:
            self.distance_m += abs(step.executed.v_m_s) * self.period_s
        return len(self.step_ms) >= self.n_steps

    def next_observation(self, robot, step: Step):
        return step.next_observation

    def metrics(self) -> dict:
        distance = self.distance_m
        if len(self.poses) > 1:
            p = np.array(self.poses)
            distance = float(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1).sum())
        return {
            "steps": self.n_steps,
            "distance_m": distance,
            "collided": self.collided if self.poses else None,
            "median_step_ms": float(np.median(self.step_ms)) if self.step_ms else 0.0,
            "path": self.poses,
        }
