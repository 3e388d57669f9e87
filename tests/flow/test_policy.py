"""The `nnoa` policy's recovery decision: margin and consecutive votes, then a blind turn."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from visavoid.flow.nnoa import NNOA
from visavoid.flow.policy import NNOAPolicy
from visavoid.robot.specs import PioneerConfig
from visavoid.sim.sim_robot import make_sim_robot
from visavoid.sim.worlds import make_world


@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    rng = np.random.default_rng(0)
    X = rng.normal(size=(40, 1536)).astype(np.float32)
    y = rng.integers(-15, 16, 40).astype(float)
    rec = np.where(np.arange(40) % 5 == 0, 1, 0)
    path = tmp_path_factory.mktemp("m") / "rec"
    with pytest.warns(Warning):  # two epochs: stops at max_epochs
        NNOA(recovery=True, max_epochs=2).fit(X, y, recovery=rec).save(path)
    (path.parent / "rec.flow.json").write_text(
        json.dumps({"flow_config": {"backend": "dis"}, "sample_hz": 3.0})
    )
    return path


def scripted(policy, votes):
    """Make the network answer: recovery left by `votes[k]` (tanh units) at the k-th field."""
    calls = iter(votes)

    def decide(X):
        s = np.full((1, 33), -1.0)
        s[0, 20] = 0.0  # heading +5 °/s at 0.0
        s[0, 31] = next(calls)  # recovery left
        return s

    policy.model.decision_function = decide


def drive(policy, steps):
    with make_sim_robot(make_world("office", 0), "pioneer", seed=0, start=0) as robot:
        obs, modes = robot.observe(), []
        for _ in range(steps):
            cmd = policy.act(obs)
            modes.append((policy.info["mode"], round(cmd.v_m_s, 3), round(cmd.w_rad_s, 4)))
            robot.apply(cmd)
            obs = robot.observe()
    return modes


def test_votes_and_margin_decide_the_recovery_turn(model_path):
    policy = NNOAPolicy(PioneerConfig(), model_path, recovery_votes=3, recovery_margin=0.2)
    # field 1: +0.5 (vote), 2: +0.1 (under the margin: no vote), 3-5: three votes -> turn
    scripted(policy, [0.5, 0.1, 0.5, 0.5, 0.5] + [-1.0] * 50)
    modes = drive(policy, 6 + policy.turn_steps)
    assert modes[0][0] == "start"  # no flow before the second frame
    assert [m[0] for m in modes[1:5]] == ["drive"] * 4
    assert modes[1][2] == pytest.approx(round(math.radians(5.0), 4))
    turn = modes[5 : 5 + policy.turn_steps]
    assert {m for m in turn} == {("recovery", 0.0, round(math.radians(15.0), 4))}
    assert policy.turn_steps == 30  # 45° at 15 °/s in 0.1 s steps
    assert modes[5 + policy.turn_steps][0] == "start"  # flow restarts after the blind turn


def test_one_vote_turns_at_once_and_bad_options_raise(model_path):
    policy = NNOAPolicy(PioneerConfig(), model_path)
    scripted(policy, [0.5] + [-1.0] * 50)
    assert [m[0] for m in drive(policy, 3)] == ["start", "recovery", "recovery"]
    with pytest.raises(ValueError, match=r"The nnoa policy's recovery_votes must be ≥ 1\. Got 0\."):
        NNOAPolicy(PioneerConfig(), model_path, recovery_votes=0)
    with pytest.raises(ValueError, match="The nnoa policy's recovery_margin must be ≥ 0"):
        NNOAPolicy(PioneerConfig(), model_path, recovery_margin=-1.0)
