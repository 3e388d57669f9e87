"""The cnn policy: keys to commands, the paper's rejection rule, memory over an episode."""

from __future__ import annotations

import numpy as np
import pytest
from tests.models.test_cnn import _learnable

from visavoid.data.key_driving import fumebot_config
from visavoid.experts.key_operator import KEYS
from visavoid.models.cnn import CNNPilot
from visavoid.policies import make_policy
from visavoid.robot.interfaces import Command, Observation
from visavoid.sim.robots.fumebot import motion_command


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    path = tmp_path_factory.mktemp("cnn") / "m"
    CNNPilot("small", "concat", epochs=4, past_frames=3).fit(_learnable()).save(path)
    return path


def _frame(bar_x):
    rgb = np.full((120, 160, 3), 20, np.uint8)
    rgb[40:, 2 * bar_x : 2 * bar_x + 12] = 230
    return rgb


def test_keys_become_fumebot_motions_with_their_scores(model):
    config = fumebot_config()
    policy = make_policy("cnn", config, model=str(model), threshold=0.0)
    policy.reset()
    cmd = policy.act(Observation(0.0, {"front": _frame(10)}))
    assert policy.info["key"] == "W+D" and cmd == motion_command("W+D", config)
    assert set(policy.info["scores"]) == {"W+A", "W", "W+D"}
    assert sum(policy.info["scores"].values()) == pytest.approx(1.0, abs=1e-3)
    for _ in range(4):  # the memory needs the past frames to see the bar in both halves
        policy.act(Observation(0.0, {"front": _frame(65)}))
    assert policy.info["key"] == "W+A"


def test_an_uncertain_prediction_is_rejected_and_the_robot_stops(model):
    policy = make_policy("cnn", fumebot_config(), model=str(model), threshold=1.0)
    cmd = policy.act(Observation(0.0, {"front": _frame(40)}))
    assert cmd == Command(0.0, 0.0)
    assert policy.info["rejected"] and policy.info["key"] is None
    assert policy.info["mode"] == "rejected"


def test_reset_forgets_the_past_frames(model):
    policy = make_policy("cnn", fumebot_config(), model=str(model), threshold=0.0)
    for _ in range(5):
        policy.act(Observation(0.0, {"front": _frame(65)}))
    policy.reset()
    assert len(policy._frames) == 0
    policy.act(Observation(0.0, {"front": _frame(10)}))
    assert len(policy._frames) == 1


def test_bad_options_are_refused(model):
    with pytest.raises(ValueError, match="needs a trained model"):
        make_policy("cnn", fumebot_config())
    with pytest.raises(ValueError, match="threshold"):
        make_policy("cnn", fumebot_config(), model=str(model), threshold=2.0)
    with pytest.raises(ValueError, match="Camera 'rear'"):
        make_policy("cnn", fumebot_config(), model=str(model), camera="rear")
    policy = make_policy("cnn", fumebot_config(), model=str(model))
    with pytest.raises(ValueError, match="observation has"):
        policy.act(Observation(0.0, {"left": _frame(10)}))


def test_an_action_memory_model_reads_the_key_the_policy_pressed_before(tmp_path):
    path = tmp_path / "pk"
    CNNPilot("small", epochs=4, prev_key=True, key_noise=0.3).fit(_learnable()).save(path)
    policy = make_policy("cnn", fumebot_config(), model=str(path), threshold=0.0)
    fed = []
    original = policy.pilot.input_from_history

    def spy(frames, prev_key=None):
        fed.append(prev_key)
        return original(frames, prev_key)

    policy.pilot.input_from_history = spy
    policy.reset()
    pressed = []
    for bar in (10, 65, 65, 40):
        policy.act(Observation(0.0, {"front": _frame(bar)}))
        pressed.append(KEYS.index(policy.info["key"]))
    assert fed == [None, *pressed[:-1]]  # W (None) first, then its own last key
    policy.threshold = 1.0  # every prediction rejected: the robot stops, so no key is held
    policy.act(Observation(0.0, {"front": _frame(10)}))
    policy.act(Observation(0.0, {"front": _frame(10)}))
    assert fed[-1] is None
    policy.reset()
    policy.threshold = 0.0
    policy.act(Observation(0.0, {"front": _frame(10)}))
    assert fed[-1] is None
