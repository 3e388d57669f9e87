"""The simple tasks: fixed steps, a drive that stops at a collision or a goal, a timed drive."""

from __future__ import annotations

import numpy as np
import pytest
from tests.runtime.test_rollout import Faster, LineRobot

from visavoid.robot.interfaces import Command, Observation
from visavoid.runtime import rollout
from visavoid.tasks import DriveTask, FixedSteps, TimedDrive


@pytest.mark.parametrize("make", [FixedSteps, DriveTask, lambda n: TimedDrive(n, period_s=0.1)])
@pytest.mark.parametrize("n", [0, -1, 1.5])
def test_the_step_count_must_be_a_positive_int(make, n):
    with pytest.raises(ValueError, match="n_steps must be a positive int"):
        make(n)


def test_a_drive_runs_out_of_time():
    out = rollout(LineRobot(), Faster(), DriveTask(4))
    assert (out["steps"], out["collisions"], out["outcome"]) == (4, 0, "timeout")
    assert out["path"].shape == (5, 3)
    np.testing.assert_allclose(out["path"][:, 0], [0.0, 0.04, 0.09, 0.14, 0.19])


def test_a_drive_stops_at_the_first_collision():
    robot = LineRobot(collide_at_step=2)
    out = rollout(robot, Faster(), DriveTask(10))
    assert (out["steps"], out["collisions"], out["outcome"], robot.steps) == (2, 1, "collision", 2)


def test_a_drive_may_go_on_after_collisions_and_counts_them():
    out = rollout(LineRobot(collide_at_step=2), Faster(), DriveTask(5, stop_on_collision=False))
    assert (out["steps"], out["collisions"], out["outcome"]) == (5, 4, "timeout")


def test_a_drive_stops_at_the_goal():
    out = rollout(LineRobot(), Faster(), DriveTask(10, goal=lambda x, y: x > 0.1))
    assert (out["steps"], out["outcome"]) == (3, "goal")


def test_a_collision_at_the_goal_counts_as_a_collision():
    out = rollout(LineRobot(collide_at_step=1), Faster(), DriveTask(10, goal=lambda x, y: True))
    assert out["outcome"] == "collision"


def test_a_drive_resets_the_robot_when_asked():
    class Resettable(LineRobot):
        def reset(self, *, seed=None, start=None):
            self.reset_with = (seed, start)
            self.x, self._obs = 1.0, None
            return self.observe()

    robot = Resettable()
    out = rollout(robot, Faster(), DriveTask(1, reset={"seed": 3, "start": 2}))
    assert robot.reset_with == (3, 2) and out["path"][0, 0] == 1.0


class Blind(LineRobot):
    """A real robot: no ground truth."""

    def observe(self):
        return Observation(t_s=round(self.t, 9), images={})


def test_a_timed_drive_without_truth_measures_distance_by_the_executed_speed():
    out = rollout(Blind(), Faster(), TimedDrive(3, period_s=0.1))
    assert out["steps"] == 3 and out["collided"] is None and out["path"] == []
    assert out["distance_m"] == pytest.approx(0.1 * (0.4 + 0.5 + 0.5))
    assert out["median_step_ms"] >= 0.0


def test_a_timed_drive_with_truth_follows_the_path_and_never_stops_early():
    robot = LineRobot(collide_at_step=1)
    out = rollout(robot, Faster(), TimedDrive(3, period_s=0.1))
    assert robot.steps == 3 and out["collided"] is True
    assert len(out["path"]) == 3  # the poses after each step
    assert out["distance_m"] == pytest.approx(0.1)  # from the first step's end to the last's


def test_fixed_steps_count_from_where_the_robot_stands():
    robot = LineRobot()
    robot.apply(Command(0.5, 0.0))
    assert rollout(robot, Faster(), FixedSteps(2)) == {"steps": 2} and robot.steps == 3
