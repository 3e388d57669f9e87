"""`visavoid train cnn` with training, validation and test drives (issue 29): the split in
the report and the model, the epoch kept chosen on validation, the test drives read only
by the final model, the references beside its accuracy, and too small a dataset refused.

The datasets are written here, not driven: learnable frames (a bright bar where the key
says) stored as a key-driving dataset, a few drives of 30 frames.
"""

from __future__ import annotations

import numpy as np
import pytest
from tests.cli.helpers import key_test_samples
from tests.fumebot.test_cnn import _learnable

import visavoid.fumebot.samples as key_samples
from visavoid.cli import train
from visavoid.data import Recorder
from visavoid.fumebot.cnn import CNNPilot
from visavoid.fumebot.cnn_train import TrainingRun
from visavoid.fumebot.driving import KeyEpisodeSpec, fumebot_config, key_meta, write_key_episode
from visavoid.fumebot.metrics import key_switch_frames

FRAMES = 30


def _dataset(root, n_episodes: int):
    """A key-driving dataset of `n_episodes` learnable drives; their keys switch often."""
    s = _learnable(n_episodes=n_episodes, n=FRAMES)
    with Recorder(root, key_meta(fumebot_config(20.0, (32, 24)))) as rec:
        for e in range(n_episodes):
            at = s.episode == e
            n = int(at.sum())
            frames = {
                "raw": np.zeros((n, 24, 32, 3), np.uint8),
                "gray": s.gray[at],
                "key": s.key[at],
                "planned": s.key[at],
                "driven": s.key[at],
                "v": np.zeros(n, np.float32),
                "w": np.zeros(n, np.float32),
                "pose": np.zeros((n, 3)),
                "collision": np.zeros(n, bool),
                "t_s": np.arange(n) / 20.0,
                "outcome": "timeout",
            }
            write_key_episode(rec, KeyEpisodeSpec("gate", world_seed=e, seed=e), frames)
    return root


@pytest.fixture(scope="module")
def keys(tmp_path_factory):
    return _dataset(tmp_path_factory.mktemp("keys") / "keys", 6)


def _train(data, out, **options):
    kw = dict(model="cnn", data=data, out=out, epochs=3, seed=0, threads=1) | options
    return train.run(train.Config(**kw))


def test_the_report_holds_three_splits_the_epoch_kept_and_the_references(keys, tmp_path):
    report = _train(keys, tmp_path / "m")
    eps = report["episodes"]
    assert sorted(eps["train"] + eps["val"] + eps["test"]) == list(range(6))
    assert (len(eps["train"]), len(eps["val"]), len(eps["test"])) == (4, 1, 1)
    assert report["val_frames"] == report["test_frames"] == FRAMES
    assert report["train_frames"] == 4 * FRAMES
    net, test = key_test_samples(tmp_path / "m", keys)
    assert net.meta_["val_episodes"] == eps["val"] and net.meta_["test_episodes"] == eps["test"]
    # the epoch kept: the first of the best validation accuracies; its figure is reported
    val = [h["val_accuracy"] for h in report["history"]]
    assert report["chosen_epoch"] == 1 + int(np.argmax(val)) == net.meta_["chosen_epoch"]
    assert report["val_accuracy"] == pytest.approx(max(val), abs=1e-4)
    assert "best validation accuracy" in report["chosen_by"]
    assert all("test_accuracy" not in h for h in report["history"])
    # the test figures are the saved (kept) model's on the test drives
    predicted = net.scores(test).argmax(1)
    assert report["test_accuracy"] == pytest.approx(np.mean(predicted == test.key), abs=1e-4)
    assert report["test_accuracy_always_w"] == pytest.approx(np.mean(test.key == 1), abs=1e-4)
    switch = key_switch_frames(test)
    assert report["test_key_switch_frames"] == int(switch.sum()) > 0
    assert report["test_accuracy_key_switches"] == pytest.approx(
        np.mean(predicted[switch] == test.key[switch]), abs=1e-4
    )
    assert report["test_accuracy_key_switches_repeat_previous_key"] == 0.0
    assert any("by construction" in note for note in report["notes"])
    for key in ("test_accuracy_repeat_previous_key", "test_accuracy_int8", "test_counts"):
        assert key in report


def test_the_weights_kept_are_the_best_validation_epochs(keys, tmp_path, monkeypatch):
    """Validation accuracy 0.5, 0.8, 0.8, 0.6 (scripted): epoch 2 is kept, and the report's
    test figures are that model's, not the last epoch's."""
    real, script = CNNPilot.accuracy, [0.5, 0.8, 0.8, 0.6]
    last: dict = {}

    def accuracy(self, samples, idx=None):
        if set(np.unique(samples.episode)) == set(self.meta_["val_episodes"]):
            return script[len(self.history_)]
        return real(self, samples, idx)

    def checkpoint(self, path):  # the weights of every epoch, as the run saves them
        last[len(self.history_)] = {k: v.clone() for k, v in self.net_.state_dict().items()}
        return real_save(self, path)

    real_save = CNNPilot.save_training_state
    monkeypatch.setattr(CNNPilot, "accuracy", accuracy)
    monkeypatch.setattr(CNNPilot, "save_training_state", checkpoint)
    report = _train(keys, tmp_path / "m", epochs=4)
    assert report["chosen_epoch"] == 2 and report["val_accuracy"] == 0.8
    saved = CNNPilot.load(tmp_path / "m").net_.state_dict()
    assert all(np.allclose(saved[k], last[2][k]) for k in saved)
    assert not all(np.allclose(saved[k], last[4][k]) for k in saved)


def test_the_test_drives_are_read_only_by_the_final_model(keys, tmp_path, monkeypatch):
    """Every load and every score is logged: the test drives are loaded after training
    ends and the model is saved, and nothing scored before then holds a test frame."""
    log: list[tuple] = []
    real_load, real_run, real_scores = (
        key_samples.load_key_samples,
        TrainingRun.run,
        CNNPilot.scores,
    )

    def load(root, episodes=None, **kw):
        saved = (tmp_path / "m.json").is_file()
        log.append(("load", tuple(sorted(episodes)), saved))
        return real_load(root, episodes, **kw)

    def run(self, *args, **kw):
        log.append(("fit",))
        real_run(self, *args, **kw)
        log.append(("fitted",))

    def scores(self, samples, idx=None):
        idx = np.arange(len(samples)) if idx is None else idx
        log.append(("score", tuple(np.unique(samples.episode[idx]))))
        return real_scores(self, samples, idx)

    monkeypatch.setattr(key_samples, "load_key_samples", load)
    monkeypatch.setattr(TrainingRun, "run", run)
    monkeypatch.setattr(CNNPilot, "scores", scores)
    report = _train(keys, tmp_path / "m", average=0.9)
    test = tuple(report["episodes"]["test"])
    loads = [entry for entry in log if entry[0] == "load"]
    assert [entry[1] for entry in loads] == [
        tuple(report["episodes"][k]) for k in ("train", "val", "test")
    ]
    assert loads[-1][2]  # the final model is saved when the test drives are first read
    at = log.index(("load", test, True))
    assert log.index(("fitted",)) < at
    before = [entry for entry in log[:at] if entry[0] == "score"]
    assert before and all(not set(entry[1]) & set(test) for entry in before)
    assert any(entry[0] == "score" and set(entry[1]) == set(test) for entry in log[at:])


def test_two_drives_are_too_few_for_three_splits(tmp_path):
    data = _dataset(tmp_path / "keys", 2)
    with pytest.raises(ValueError, match=r"2 episodes leave none.*--val-fraction 0\.2.*"
                                         r"--test-fraction 0\.2"):  # fmt: skip
        _train(data, tmp_path / "m")
    # without validation: one drive trains, one tests, the last epoch is kept
    report = _train(data, tmp_path / "m", val_fraction=0.0, epochs=2)
    assert report["val_frames"] == 0 and report["episodes"]["val"] == []
    assert report["chosen_epoch"] == 2 and report["val_accuracy"] is None
    assert "no validation" in report["chosen_by"]
    assert report["train_frames"] == report["test_frames"] == FRAMES


def test_the_frames_split_says_it_has_no_validation(keys, tmp_path):
    report = _train(keys, tmp_path / "m", split="frames", test_frames=20, epochs=1)
    assert report["val_frames"] == 0 and report["val_accuracy"] is None
    assert "no validation split" in report["chosen_by"]
    assert any("no validation split" in note for note in report["notes"])
    assert "test_accuracy" in report["history"][0]  # scored every epoch, as the paper did
