"""The aerial sequence task (the MRF paper's Figure 8): fly the `sequence` course, a fence
line and then a light pole, to a goal line 25 m on.

After every manoeuvre the robot turns back to the course's travel direction and looks
again. `SequenceTask` stops at the goal line, at a collision, or after `max_steps`
manoeuvres; its metrics are a `SequenceResult`.

>>> SequenceTask(world_seed=0, max_steps=3).n_steps
3
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from visavoid.core.step import Step


@dataclass
class SequenceResult:
    """One flight of the sequence course.

    Attributes:
        label: the policy's label; world_seed: the course.
        chosen: the manoeuvres flown, in order.
        path: (K, 3) points flown through (x, y, altitude), m.
        reached: crossed the goal line without touching anything.
        collided: touched an obstacle or the ground.
        progress_m: distance along the travel direction from the start, m.
    """

    label: str
    world_seed: int
    chosen: list[str]
    path: np.ndarray
    reached: bool
    collided: bool
    progress_m: float
    scores: list[dict] = field(default_factory=list)

    def summary(self) -> dict:
        return {
            "label": self.label,
            "world_seed": self.world_seed,
            "chosen": self.chosen,
            "reached": self.reached,
            "collided": self.collided,
            "progress_m": round(self.progress_m, 2),
            "path": np.round(self.path, 3).tolist(),
        }


class SequenceTask:
    """One flight of the sequence course of seed `world_seed`.

    Args:
        world_seed: the course.
        label: the policy's label in the result.
        execution_noise_m: the robot's execution noise, m (`AerialConfig`).
        max_steps: the most manoeuvres flown (at least 1).

    Attributes:
        world, config: the course and the robot config; start_pose: `world.starts` index 0.

    >>> SequenceTask(world_seed=1, execution_noise_m=0.2).config.execution_noise_m
    0.2
    """

    def __init__(
        self,
        *,
        world_seed: int = 0,
        label: str = "",
        execution_noise_m: float = 0.0,
        max_steps: int = 12,
    ):
        from visavoid.robot.specs import AerialConfig
        from visavoid.sim.worlds import make_world

        if max_steps < 1:
            raise ValueError(f"max_steps must be at least 1. Got {max_steps}.")
        self.world_seed, self.label, self.n_steps = world_seed, label, max_steps
        self.world = make_world("sequence", world_seed)
        self.config = AerialConfig(execution_noise_m=execution_noise_m)
        self.start_pose = 0

    def start(self, robot):
        self.points = [robot.last_path[0]]
        self.chosen: list[str] = []
        self.scores: list[dict] = []
        self.collided = self.reached = False
        return robot.observe()

    def update(self, robot, step: Step) -> bool:
        from visavoid.sim.worlds.outdoor import SEQUENCE_GOAL_X

        self.chosen.append(step.action.name)
        self.scores.append(dict(step.info.get("scores") or {}))
        self.points += list(robot.last_path[1:])
        if step.next_observation.truth.collision:
            self.collided = True
            return True
        robot.face(self.world.starts[0][2])  # back to the travel direction
        if self.points[-1][0] >= SEQUENCE_GOAL_X:
            self.reached = True
            return True
        return len(self.chosen) >= self.n_steps

    def next_observation(self, robot, step: Step):
        return robot.observe()  # after the turn back

    def metrics(self) -> SequenceResult:
        x0, y0, travel_yaw = self.world.starts[0]
        path = np.array(self.points)
        progress = float(
            (path[-1][0] - x0) * math.cos(travel_yaw) + (path[-1][1] - y0) * math.sin(travel_yaw)
        )
        return SequenceResult(
            label=self.label,
            world_seed=self.world_seed,
            chosen=self.chosen,
            path=path,
            reached=self.reached,
            collided=self.collided,
            progress_m=progress,
            scores=self.scores,
        )
