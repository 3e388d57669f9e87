"""Tests of the CNN pilot's offline metrics against hand-counted small cases."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from visavoid.fumebot.metrics import (
    NEAR_SWITCH_FRAMES,
    accuracy,
    balanced_accuracy,
    confusion_matrix,
    head_errors,
    median_samples_per_s,
    per_key_accuracy,
    plot_accuracy_history,
    previous_key_accuracy,
    quantized_accuracies,
    switch_scores,
)
from visavoid.fumebot.samples import KeySamples, frames_from_switch
from visavoid.robot.fumebot_keys import KEYS

WA, W, WD = KEYS.index("W+A"), KEYS.index("W"), KEYS.index("W+D")


def _samples(keys, episode, frame) -> KeySamples:
    n = len(keys)
    return KeySamples(
        gray=np.zeros((n, 60, 80), np.uint8),
        key=np.array(keys, np.int8),
        episode=np.array(episode),
        frame=np.array(frame),
    )


def test_confusion_matrix_of_five_known_predictions():
    truth = np.array([W, W, WA, WD, W])
    predicted = np.array([W, WA, WA, WD, WD])
    m = confusion_matrix(truth, predicted)
    assert m.dtype == np.int64
    # rows: pressed W+A, W, W+D; columns: predicted
    assert m.tolist() == [[1, 0, 0], [1, 1, 1], [0, 0, 1]]
    assert m.sum() == 5 and np.trace(m) == 3
    assert accuracy(truth, predicted) == pytest.approx(3 / 5)
    assert np.trace(m) / m.sum() == pytest.approx(accuracy(truth, predicted))
    assert confusion_matrix([], []).tolist() == [[0, 0, 0]] * 3


def test_accuracy_per_key_and_balanced_over_the_keys_pressed():
    truth = np.array([W, W, WA, WD, W])
    predicted = np.array([W, WA, WA, WD, WD])
    np.testing.assert_allclose(per_key_accuracy(truth, predicted), [1.0, 1 / 3, 1.0])
    assert balanced_accuracy(truth, predicted) == pytest.approx((1 + 1 / 3 + 1) / 3)
    # a key never pressed is NaN per key and left out of the balanced mean
    only_w = per_key_accuracy([W, W, W, W], [W, W, W, WA])
    assert math.isnan(only_w[WA]) and math.isnan(only_w[WD]) and only_w[W] == 0.75
    assert balanced_accuracy([W, W, W, W], [W, W, W, WA]) == 0.75
    # always W: right on 3 of 5 frames, but on one key of three
    assert accuracy(truth, np.full(5, W)) == pytest.approx(0.6)
    assert balanced_accuracy(truth, np.full(5, W)) == pytest.approx(1 / 3)


def test_repeating_the_previous_key_is_wrong_exactly_at_the_switches():
    # episode 0: W W W+A W+A W (switches at frames 2 and 4); episode 1: W+D W+D W
    s = _samples([W, W, WA, WA, W, WD, WD, W], [0, 0, 0, 0, 0, 1, 1, 1], [0, 1, 2, 3, 4, 0, 1, 2])
    # previous keys: W (first frame), W, W, W+A, W+A, W (first frame), W+D, W+D
    assert previous_key_accuracy(s) == pytest.approx(4 / 8)
    assert previous_key_accuracy(s, np.array([0, 1, 3, 6])) == 1.0
    assert previous_key_accuracy(s, np.array([2, 4, 5, 7])) == 0.0
    # the wrong frames: a switch of the operator's (distance 0), or an episode that
    # starts with a key other than W (what the baseline assumes at a first frame)
    at_switch = frames_from_switch(s) == 0
    first_not_w = (s.frame == 0) & (s.key != W)
    wrong = np.array([previous_key_accuracy(s, [i]) == 0.0 for i in range(len(s))])
    np.testing.assert_array_equal(wrong, at_switch | first_not_w)


def test_switch_scores_split_the_errors_by_distance_to_a_switch():
    distance = np.array([0, 1, 2, 3, 4, 10])
    truth = np.full(6, W)
    predicted = np.array([WA, W, W, W, WD, W])  # wrong at distances 0 and 4
    s = switch_scores(distance, truth, predicted)
    assert NEAR_SWITCH_FRAMES == 2 and list(s) == [
        "share_near_switches",
        "accuracy_near_switches",
        "accuracy_away_from_switches",
        "errors_near_switches",
    ]
    assert s["share_near_switches"] == 0.5  # distances 0, 1, 2 of 6
    assert s["accuracy_near_switches"] == pytest.approx(2 / 3)
    assert s["accuracy_away_from_switches"] == pytest.approx(2 / 3)
    assert s["errors_near_switches"] == 0.5
    # the near and away accuracies weighted by their shares give the accuracy
    share = s["share_near_switches"]
    mixed = share * s["accuracy_near_switches"] + (1 - share) * s["accuracy_away_from_switches"]
    assert mixed == pytest.approx(accuracy(truth, predicted))
    strict = switch_scores(distance, truth, predicted, near_frames=0)
    assert strict["accuracy_near_switches"] == 0.0 and strict["errors_near_switches"] == 0.5
    assert strict["accuracy_away_from_switches"] == pytest.approx(4 / 5)
    # no errors: no share of them; every frame near: no accuracy away
    clean = switch_scores(distance, truth, truth)
    assert clean["errors_near_switches"] is None and clean["accuracy_near_switches"] == 1.0
    assert switch_scores([0, 1], [W, W], [W, WA])["accuracy_away_from_switches"] is None


def test_head_errors_against_hand_values():
    target = np.array([[0.0, 1.0], [0.2, 0.5], [1.0, 0.6]])
    estimate = np.array([[0.1, 1.0], [0.2, 0.3], [0.7, 0.6]])
    mae, constant = head_errors(estimate, target)
    assert mae == pytest.approx((0.1 + 0.0 + 0.0 + 0.2 + 0.3 + 0.0) / 6)
    # the medians are 0.2 and 0.6: |0-.2| + 0 + .8 and .4 + .1 + 0
    assert constant == pytest.approx((0.2 + 0.0 + 0.8 + 0.4 + 0.1 + 0.0) / 6)
    assert head_errors(target, target)[0] == 0.0


class _FakePilot:
    """Duck-typed `CNNPilot`: each runtime's accuracy is fixed, and what was asked is noted."""

    def __init__(self, memory="none", onnx_installed=True):
        self.memory, self.onnx_installed, self.asked = memory, onnx_installed, []

    def _runtime(self, name, value):
        def acc(samples, idx):
            self.asked.append((name, idx))
            return value

        return SimpleNamespace(accuracy=acc)

    def quantized(self):
        return self._runtime("int8", 0.75)

    def onnx(self):
        if not self.onnx_installed:
            raise ImportError("onnxruntime")
        if self.memory == "recurrent":
            raise ValueError("feedforward models only")
        return self._runtime("onnx", 0.5)


def test_quantized_accuracies_test_each_runtime_on_the_same_frames():
    idx = np.array([3, 4])
    pilot = _FakePilot()
    assert quantized_accuracies(pilot, "samples", idx) == {"int8": 0.75, "onnx_int8": 0.5}
    assert [name for name, _ in pilot.asked] == ["int8", "onnx"]
    assert all(asked is idx for _, asked in pilot.asked)
    assert quantized_accuracies(_FakePilot(onnx_installed=False), "samples") == {"int8": 0.75}
    assert quantized_accuracies(_FakePilot("recurrent"), "samples") == {"int8": 0.75}


def test_training_speed_and_the_accuracy_figure(tmp_path):
    history = [
        {"epoch": 1, "samples_per_s": 50.0, "train_accuracy": 0.5, "test_accuracy": 0.4},
        {"epoch": 2, "samples_per_s": 400.0, "train_accuracy": 0.7, "test_accuracy": 0.6},
        {"epoch": 3, "samples_per_s": 420.0, "train_accuracy": 0.8, "test_accuracy": 0.7},
        {"epoch": 4, "samples_per_s": 410.0, "train_accuracy": 0.9, "test_accuracy": 0.7},
    ]
    assert median_samples_per_s(history) == 405.0  # the slow first epoch does not count
    train_only = [{k: v for k, v in h.items() if k != "test_accuracy"} for h in history]
    for name, hist in (("both", history), ("train-only", train_only), ("none", [])):
        path = plot_accuracy_history(tmp_path / f"{name}.png", hist, name)
        assert path == tmp_path / f"{name}.png"
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 5000
