"""The FumeBot course task: its start, its stops (goal, collision, time) and its metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from visavoid.evaluation.course_trials import CourseTrialSpec
from visavoid.robot.fumebot_keys import KEYS
from visavoid.robot.interfaces import Command, Observation, Truth
from visavoid.runtime import rollout
from visavoid.tasks import CourseTask


class Scripted:
    """Teleports through `poses` (one per step after the start), colliding from
    `collide_at` on."""

    def __init__(self, start, poses, collide_at=None):
        self.poses = [np.asarray(start, float)] + [np.asarray(p, float) for p in poses]
        self.k, self.collide_at = 0, collide_at

    def observe(self):
        hit = self.collide_at is not None and self.k >= self.collide_at
        truth = Truth(pose=self.poses[min(self.k, len(self.poses) - 1)], collision=hit)
        return Observation(t_s=self.k * 0.05, images={}, truth=truth)

    def apply(self, command):
        self.k += 1
        return command

    def close(self):
        pass


class Presses:
    """Presses `keys` in turn (None: no key, a rejection)."""

    def __init__(self, keys):
        self.keys, self.k, self.info = list(keys), 0, {}

    def act(self, obs):
        key = self.keys[self.k % len(self.keys)]
        self.k += 1
        self.info = {"key": key} if key else {}
        return Command(0.1, 0.0)


@pytest.fixture(scope="module")
def gate():
    return CourseTask(CourseTrialSpec("scripted", "gate", seconds=0.5, fps=20.0))


def test_the_start_is_drawn_from_the_trials_seed():
    a = CourseTask(CourseTrialSpec("scripted", "wall45", seed=1)).start_pose
    b = CourseTask(CourseTrialSpec("scripted", "wall45", seed=1)).start_pose
    c = CourseTask(CourseTrialSpec("scripted", "wall45", seed=2)).start_pose
    assert a == b and a != c
    assert math.degrees(abs(a[2])) == pytest.approx(45, abs=5)


def test_time_runs_out_after_seconds_times_fps_frames(gate):
    x, y, yaw = gate.start_pose
    robot = Scripted(gate.start_pose, [(x, y + 0.01 * k, yaw) for k in range(1, 30)])
    r = rollout(robot, Presses(["W", "W+A", None]), gate)
    assert (r.completed, r.collided, len(r.keys), r.time_s) == (False, False, 10, 0.5)
    assert r.keys.tolist() == [KEYS.index("W"), KEYS.index("W+A"), -1] * 3 + [KEYS.index("W")]
    assert r.rejected_share == pytest.approx(0.3) and r.stopped_share == 0.0
    assert r.distance_m == pytest.approx(0.1) and r.path.shape == (11, 3)
    assert r.switch_rate_hz > 0


def test_the_goal_ends_a_trial_completed(gate):
    gx, gy = gate.world.goal_m
    robot = Scripted(gate.start_pose, [gate.start_pose, (gx, gy, 0.0)])
    r = rollout(robot, Presses(["W"]), gate)
    assert (r.completed, r.collided, len(r.keys)) == (True, False, 2)


def test_a_collision_ends_a_trial_and_is_judged_in_or_out_of_view(gate):
    robot = Scripted(gate.start_pose, [gate.start_pose] * 5, collide_at=3)
    r = rollout(robot, Presses(["W"]), gate)
    assert (r.completed, r.collided, len(r.keys)) == (False, True, 3)
    assert r.unseen_collision == (r.unseen_for_s is not None)
