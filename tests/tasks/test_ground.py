"""The ground task: its time limit, its stop at a collision, and the `TrialResult` metrics."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from tests.runtime.test_rollout import Faster, LineRobot

from visavoid.evaluation.trials import TrialSpec, run_trial
from visavoid.runtime import rollout
from visavoid.tasks import GroundTask

CONFIG = SimpleNamespace(control_period_s=0.1, footprint_radius_m=0.2)


class OpenWorld:
    """Every point is 1 m from the nearest obstacle."""

    def clearance_m(self, x, y, max_height_m=None):
        return 1.0


def spec(**kw):
    return TrialSpec(policy="constant", world="corridor", **({"duration_s": 0.4} | kw))


def test_the_time_limit_is_the_duration_in_steps_at_least_one():
    assert GroundTask(spec(duration_s=0.4), OpenWorld(), CONFIG).n_steps == 4
    assert GroundTask(spec(duration_s=0.01), OpenWorld(), CONFIG).n_steps == 1


def test_a_trial_without_collision_runs_to_the_limit_and_measures_the_path():
    r = rollout(LineRobot(), Faster(), GroundTask(spec(), OpenWorld(), CONFIG))
    assert (r.steps, r.collided, r.time_to_collision_s) == (4, False, None)
    assert r.path.shape == (5, 3)
    assert r.distance_m == pytest.approx(0.04 + 0.05 * 3)
    assert r.min_clearance_m == pytest.approx(0.8)  # 1 m less the footprint
    assert r.switch_rate_hz == 0.0 and r.modes == {}
    assert r.area_m2 == 0.25  # one 0.5 m cell


def test_a_trial_stops_at_the_first_collision():
    r = rollout(LineRobot(collide_at_step=2), Faster(), GroundTask(spec(), OpenWorld(), CONFIG))
    assert (r.steps, r.collided, r.time_to_collision_s, r.min_clearance_m) == (2, True, 0.2, 0.0)


def test_a_trial_may_go_on_after_a_collision_keeping_the_first():
    task = GroundTask(spec(stop_on_collision=False), OpenWorld(), CONFIG)
    r = rollout(LineRobot(collide_at_step=2), Faster(), task)
    assert (r.steps, r.collided, r.time_to_collision_s) == (4, True, 0.2)


def test_modes_are_the_share_of_steps_in_each_policy_mode():
    class Moody(Faster):
        def act(self, obs):
            command = super().act(obs)
            self.info["mode"] = "turn" if self.info["n"] % 2 else "drive"
            return command

    r = rollout(LineRobot(), Moody(), GroundTask(spec(), OpenWorld(), CONFIG))
    assert r.modes == {"drive": 0.5, "turn": 0.5}


def test_the_task_gives_what_run_trial_gives():
    s = TrialSpec(policy="scripted", world="corridor", duration_s=1.0)
    a, b = run_trial(s), run_trial(s)
    np.testing.assert_array_equal(a.path, b.path)
    assert a.summary() | {"step_ms": 0} == b.summary() | {"step_ms": 0}
