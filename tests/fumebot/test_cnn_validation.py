"""Three splits for the FumeBot CNN (issue 29): train / validation / test by episode, the
epoch kept chosen on validation, and the test references beside the model's accuracy."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tests.fumebot.test_cnn import _learnable

from visavoid.errors import CheckpointError
from visavoid.fumebot.cnn import CNNPilot
from visavoid.fumebot.cnn_train import episode_splits, fit_on_validation
from visavoid.fumebot.metrics import key_switch_frames, reference_scores
from visavoid.fumebot.samples import KeySamples, episode_split


# ---- the split --------------------------------------------------------------------------
@pytest.mark.parametrize("n", [3, 5, 12, 40])
@pytest.mark.parametrize("seed", [0, 7])
def test_the_three_splits_are_disjoint_cover_the_episodes_and_repeat(n, seed):
    episodes = list(range(100, 100 + n))[::-1]  # any order, any indices
    train, val, test = episode_splits(episodes, 0.2, 0.2, seed)
    assert sorted(train + val + test) == sorted(episodes)
    assert len(set(train) | set(val) | set(test)) == n  # disjoint
    assert train and val and test
    assert (train, val, test) == episode_splits(episodes, 0.2, 0.2, seed)
    # the seed holds out the test drives it held out before the validation split existed
    assert test == episode_split(episodes, 0.2, seed)[1]
    # no validation: exactly the two-way split
    assert episode_splits(episodes, 0.0, 0.2, seed) == (*episode_split(episodes, 0.2, seed)[:1],
                                                        [], test)  # fmt: skip


def test_the_split_depends_on_the_seed_and_follows_the_fractions():
    splits = {tuple(map(tuple, episode_splits(range(40), 0.25, 0.1, s))) for s in range(5)}
    assert len(splits) == 5
    train, val, test = episode_splits(range(40), 0.25, 0.1, 0)
    assert (len(train), len(val), len(test)) == (26, 10, 4)


@pytest.mark.parametrize(
    ("n", "val", "test", "match"),
    [
        (2, 0.2, 0.2, r"2 episodes leave none to train on with --val-fraction 0.2 .*"
                      r"--test-fraction 0.2 .*--val-fraction 0 to train"),
        (5, 0.6, 0.4, r"5 episodes leave none to train on"),
        (1, 0.0, 0.2, r"needs at least 2 episodes; got 1"),
        (10, 1.0, 0.2, r"--val-fraction must be in \[0, 1\)"),
        (10, 0.2, 0.0, r"--test-fraction must be in \(0, 1\)"),
    ],
)  # fmt: skip
def test_too_few_episodes_or_bad_fractions_are_refused(n, val, test, match):
    with pytest.raises(ValueError, match=match):
        episode_splits(range(n), val, test)


def test_two_episodes_split_in_two_without_validation():
    train, val, test = episode_splits([3, 4], 0.0, 0.5)
    assert val == [] and sorted(train + test) == [3, 4] and len(test) == 1


# ---- the epoch kept ---------------------------------------------------------------------
def _scripted_validation(monkeypatch, val: KeySamples, script: list[float]) -> None:
    """The validation accuracy of epoch e is script[e - 1] (every other score is real)."""
    real = CNNPilot.accuracy

    def accuracy(self, samples, idx=None):
        if samples is val:
            return script[len(self.history_)]  # the epoch being recorded
        return real(self, samples, idx)

    monkeypatch.setattr(CNNPilot, "accuracy", accuracy)


def _weights(pilot) -> dict:
    return {k: v.detach().clone() for k, v in pilot.net_.state_dict().items()}


def _same(a: dict, b: dict) -> bool:
    return all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize("average", [0.0, 0.9])
def test_the_weights_kept_are_the_best_validation_epochs_the_earlier_on_a_tie(monkeypatch, average):
    """Epoch 2 and 4 tie for the best: epoch 2 is kept, neither the last nor the later."""
    train, val = _learnable(n_episodes=2, n=30), _learnable(n_episodes=1, n=30, seed=1)
    _scripted_validation(monkeypatch, val, [0.5, 0.9, 0.7, 0.9])
    epochs: list[dict] = []
    pilot = CNNPilot("small", epochs=4, seed=0, average=average)
    kept = fit_on_validation(pilot, train, val, on_epoch=lambda p, r: epochs.append(_weights(p)))
    assert kept == 2
    assert [h["val_accuracy"] for h in pilot.history_] == [0.5, 0.9, 0.7, 0.9]
    assert all("test_accuracy" not in h for h in pilot.history_)
    assert all(("val_accuracy_raw" in h) == bool(average) for h in pilot.history_)
    assert _same(_weights(pilot), epochs[1]) and not _same(_weights(pilot), epochs[3])


def test_a_resumed_run_keeps_the_epoch_an_unbroken_run_keeps(monkeypatch, tmp_path):
    """The best epoch so far is saved with the run's state: epoch 1 is best, and the run
    stopped after epoch 2 still ends with epoch 1's weights."""
    train, val = _learnable(n_episodes=2, n=30), _learnable(n_episodes=1, n=30, seed=1)
    _scripted_validation(monkeypatch, val, [0.9, 0.6, 0.7])
    whole = CNNPilot("small", epochs=3, seed=2)
    assert fit_on_validation(whole, train, val) == 1

    def save(p, record):
        p.save_training_state(tmp_path / "m")

    fit_on_validation(CNNPilot("small", epochs=2, seed=2), train, val, on_epoch=save)
    resumed = CNNPilot("small", epochs=3, seed=2)
    assert fit_on_validation(resumed, train, val, resume=tmp_path / "m") == 1
    assert _same(_weights(resumed), _weights(whole))

    def untimed(history):
        return [{k: v for k, v in h.items() if k not in ("seconds", "samples_per_s")}
                for h in history]  # fmt: skip

    assert untimed(resumed.history_) == untimed(whole.history_)


def test_a_run_saved_without_validation_does_not_go_on_with_it(tmp_path):
    train, val = _learnable(n_episodes=2, n=30), _learnable(n_episodes=1, n=30, seed=1)
    CNNPilot("small", epochs=1).fit(train, on_epoch=lambda p, r: p.save_training_state(tmp_path))
    with pytest.raises(CheckpointError, match="without validation samples"):
        fit_on_validation(CNNPilot("small", epochs=2), train, val, resume=tmp_path)


# ---- the references on the test drives --------------------------------------------------
def _hand_made() -> KeySamples:
    """Two drives: keys W W W+A W+A W | W+D W+D W (0 W+A, 1 W, 2 W+D)."""
    key = np.array([1, 1, 0, 0, 1, 2, 2, 1], np.int8)
    return KeySamples(
        np.zeros((8, 60, 80), np.uint8),
        key,
        np.array([0, 0, 0, 0, 0, 1, 1, 1]),
        np.array([0, 1, 2, 3, 4, 0, 1, 2]),
    )


def test_the_references_on_a_hand_made_set():
    s = _hand_made()
    # the switches: frames 2 (W -> W+A), 4 (W+A -> W) and 7 (W+D -> W); frame 5 opens a
    # drive, so it has no key before it
    assert np.flatnonzero(key_switch_frames(s)).tolist() == [2, 4, 7]
    predicted = np.array([1, 1, 0, 1, 1, 2, 1, 1])  # wrong at frames 3 and 6
    r = reference_scores(s, predicted)
    assert r["accuracy_always_w"] == 4 / 8
    # repeating: W at each drive's first frame (right at 0, wrong at 5), then the key before:
    # right at 1, 3 and 6, wrong at the switches 2, 4 and 7
    assert r["accuracy_repeat_previous_key"] == 4 / 8
    assert r["key_switch_frames"] == 3
    assert r["accuracy_key_switches"] == 1.0  # right at 2, 4 and 7
    assert r["accuracy_key_switches_always_w"] == 2 / 3  # frames 4 and 7 are W
    assert r["accuracy_key_switches_repeat_previous_key"] == 0.0
    # over some frames only: 0, 1, 5, 6, which hold no switch
    some = reference_scores(s, predicted[[0, 1, 5, 6]], np.array([0, 1, 5, 6]))
    assert some["accuracy_always_w"] == 0.5 and some["key_switch_frames"] == 0
    assert some["accuracy_key_switches"] is None
    assert some["accuracy_repeat_previous_key"] == 3 / 4  # right at 0, 1 and 6
