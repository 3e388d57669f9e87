"""The aerial tasks: the hover flies one manoeuvre after probing them all; the sequence
stops at the goal line, a collision or its manoeuvre limit."""

from __future__ import annotations

import numpy as np
import pytest

from visavoid.evaluation.aerial_sequence import ForwardPolicy, TruthPolicy
from visavoid.evaluation.aerial_trials import AerialTrialSpec
from visavoid.mrf.region_mrf import class_value
from visavoid.robot.interfaces import MANOEUVRES
from visavoid.runtime import StepLog, rollout
from visavoid.sim.aerial_robot import AerialSimRobot
from visavoid.tasks import HoverTask, SequenceTask


class PerfectMap(TruthPolicy):
    """The true labels as the obstacle map, one pixel a cell: what an `mrf` policy reports,
    made from the truth."""

    cell_px = 1

    def _act(self, obs):  # what `decide` reports (`ReportingPolicy`)
        manoeuvre = super()._act(obs)
        labels = next(iter(obs.truth.labels.values()))
        values = [int(class_value(c)) for c in self.classes]
        self.info |= {
            "safe": {m: s < self.threshold for m, s in self.info["scores"].items()},
            "obstacle": np.isin(labels, values),
            "n_spikes": None,
            "energy_j": None,
        }
        return manoeuvre


def hover(**kw):
    spec = AerialTrialSpec("fence", "no-model", execution_noise_m=0.0, **kw)
    task = HoverTask(spec)
    task.policy = PerfectMap(classes=("fence",))
    return task


def test_the_hover_probes_every_manoeuvre_then_flies_one_step():
    task = hover()
    log = StepLog()
    with AerialSimRobot(task.world, task.config, seed=0, start=task.start_pose) as robot:
        r = rollout(robot, task.policy, task, hooks=[log])
    assert len(log.steps) == 1
    assert set(r.flight_safe) == set(MANOEUVRES) == set(r.plans)
    assert r.chosen == log.steps[0].action.name
    assert r.motion_ok == r.flight_safe[r.chosen]
    assert r.success == r.motion_ok  # no execution noise: the flight is the exact one
    assert r.verdicts_ok and r.found == 1.0 and r.false_share == 0.0 and r.classification_ok
    assert r.start_pose[:2] == tuple(task.world.starts[0][:2]) and r.ms >= 0.0


def test_the_hover_needs_a_policy_to_judge():
    task = hover()
    task.policy = None
    with (
        AerialSimRobot(task.world, task.config, seed=0, start=0) as robot,
        pytest.raises(ValueError, match="HoverTask judges a policy"),
    ):
        rollout(robot, ForwardPolicy(), task)


def test_the_hover_refuses_a_start_the_world_lacks():
    with pytest.raises(ValueError, match="start 99 is not one of them"):
        hover(start=99)


def sequence(policy, **kw):
    task = SequenceTask(world_seed=0, label="t", **kw)
    with AerialSimRobot(task.world, task.config, seed=0, start=task.start_pose) as robot:
        return rollout(robot, policy, task, seed=0)


def test_the_sequence_stops_after_max_steps():
    r = sequence(TruthPolicy(), max_steps=1)
    assert len(r.chosen) == 1 and not r.reached and r.label == "t"
    assert r.path.shape[1] == 3 and r.progress_m > 0


def test_the_sequence_stops_at_the_goal_line():
    r = sequence(TruthPolicy())
    assert r.reached and not r.collided and len(r.chosen) < 12
    assert len(r.scores) == len(r.chosen)


def test_the_sequence_stops_at_a_collision():
    r = sequence(ForwardPolicy())
    assert r.collided and not r.reached and r.scores == [{}] * len(r.chosen)


def test_the_sequence_needs_a_step():
    with pytest.raises(ValueError, match="max_steps must be at least 1"):
        SequenceTask(max_steps=0)
