"""Fine-tuning the FumeBot CNN (issue 30): `CNNPilot.fit(init=...)` and `visavoid train cnn
--init` start from a trained pilot's weights, with its network settings."""

from __future__ import annotations

import json

import numpy as np
import pytest
from tests.fumebot.test_cnn import _learnable
from tests.fumebot.test_driving import key_dataset  # noqa: F401 - a fixture

from visavoid.errors import ConfigError
from visavoid.fumebot.cnn import CNNPilot


def _scores(pilot, samples):
    return pilot.scores(samples)


def test_fit_with_init_starts_from_its_weights():
    s = _learnable(n_episodes=2, n=30)
    trained = CNNPilot("small", epochs=2, seed=0).fit(s)
    # a learning rate too small to move the weights: the fine-tuned pilot is the init one
    tuned = CNNPilot("small", epochs=1, lr=1e-12, seed=5).fit(s, init=trained)
    fresh = CNNPilot("small", epochs=1, lr=1e-12, seed=5).fit(s)
    np.testing.assert_allclose(_scores(tuned, s), _scores(trained, s), atol=1e-5)
    assert np.abs(_scores(fresh, s) - _scores(trained, s)).max() > 1e-2
    # the init pilot is not changed by the run that started from it
    before = _scores(trained, s)
    CNNPilot("small", epochs=1, seed=1).fit(s, init=trained)
    np.testing.assert_array_equal(_scores(trained, s), before)


def test_fine_tuning_goes_on_learning_from_the_init_weights():
    s, held = _learnable(n_episodes=3, n=50), _learnable(n_episodes=1, seed=3)
    half = CNNPilot("small", epochs=1, seed=0).fit(s)
    tuned = CNNPilot("small", epochs=2, seed=0).fit(s, init=half)
    assert tuned.history_[0]["loss"] < half.history_[0]["loss"]  # it did not start afresh
    assert tuned.accuracy(held) > 0.8


@pytest.mark.parametrize(
    ("settings", "match"),
    [({"arch": "fumebot"}, "shape|no float layer"), ({"memory": "stack"}, "shape")],
)
def test_init_of_another_network_is_refused_with_the_layer(settings, match):
    s = _learnable(n_episodes=2, n=20)
    trained = CNNPilot("small", epochs=1).fit(s)
    with pytest.raises(ConfigError, match=match):
        CNNPilot(**{"arch": "small", "epochs": 1, **settings}).fit(s, init=trained)
    with pytest.raises(ConfigError, match="not trained"):
        CNNPilot("small", epochs=1).fit(s, init=CNNPilot("small"))


def test_train_cnn_init_takes_the_network_settings_of_the_model(key_dataset, tmp_path):  # noqa: F811
    from visavoid.cli import main

    root, _ = key_dataset
    base = tmp_path / "base"
    common = ["--data", str(root), "--epochs", "1", "--val-fraction", "0", "--balance", "none"]
    assert main(["train", "cnn", *common, "--memory", "stack", "--stack-offsets", "0,2",
                 "--out", str(base)]) == 0  # fmt: skip
    tuned = tmp_path / "tuned"
    # the command line says memory none: the network is the init model's, a 2-frame stack
    assert main(["train", "cnn", *common, "--init", str(base), "--lr", "0.0001",
                 "--out", str(tuned)]) == 0  # fmt: skip
    back = CNNPilot.load(tuned)
    assert back.memory == "stack" and back.stack_offsets == (0, 2) and back.lr == 1e-4
    report = json.loads(tuned.with_name("tuned.report.json").read_text())
    assert report["init"]["path"] == str(base) and len(report["init"]["weights_sha256"]) == 64
    assert report["memory"] == "stack" and back.meta_["init"] == report["init"]
    # a missing model: one line naming it, exit status 2
    assert main(["train", "cnn", *common, "--init", str(tmp_path / "nope"),
                 "--out", str(tmp_path / "x")]) == 2  # fmt: skip


# ---- fine-tuning on blocked/free photos ---------------------------------------------------
def _photo_folder(root, n_each=12, seed=0, size=160):
    """blocked/: a bright box low in the middle of noise; free/: noise alone (size x size)."""
    import cv2

    rng = np.random.default_rng(seed)
    for label in ("blocked", "free"):
        (root / label).mkdir(parents=True)
        for i in range(n_each):
            img = rng.integers(0, 90, (size, size, 3), dtype=np.uint8)
            if label == "blocked":
                k = size / 160
                x = int(rng.integers(40, 70) * k)
                img[int(70 * k) : int(150 * k), x : x + int(50 * k)] = 220
            cv2.imwrite(str(root / label / f"{i:02d}.png"), img)
    (root / "free" / "broken.jpg").write_bytes(b"")  # counted, not trained on
    return root


def test_fine_tuning_on_photos_learns_blocked_from_free(tmp_path):
    from visavoid.cli import main
    from visavoid.data.photos import choose_photos

    photos = _photo_folder(tmp_path / "photos", n_each=8, size=96)
    CNNPilot("small", epochs=1).fit(_learnable(n_episodes=2, n=20)).save(tmp_path / "sim")
    out = tmp_path / "tuned"
    assert main(["train", "cnn", "--init", str(tmp_path / "sim"), "--photos", str(photos),
                 "--photo-count", "8", "--photo-steps", "30", "--photo-lr", "0.0003",
                 "--out", str(out)]) == 0  # fmt: skip
    report = json.loads(out.with_name("tuned.report.json").read_text())
    assert report["photo_count"] == 8 and report["photos_not_used"] == 8
    assert sum(n.startswith("blocked/") for n in report["photos_used"]) == 4
    assert report["broken"] == [["free/broken.jpg", "empty file (0 bytes)"]]
    assert report["not_used_auc_after"] > max(0.9, report["not_used_auc_before"])
    assert report["history"][-1]["loss"] < report["history"][0]["loss"]
    assert CNNPilot.load(out).meta_["photos"]["used"] == report["photos_used"]
    # scored on the same folder, the photos it was tuned on are left out
    assert main(["score", "--model", str(out), "--photos", str(photos),
                 "--out", str(tmp_path / "score")]) == 0  # fmt: skip
    scored = json.loads((tmp_path / "score" / "results.json").read_text())
    assert scored["left_out"] == sorted(report["photos_used"])
    assert scored["counts"]["photos"] == 8
    assert not set(report["photos_used"]) & {r["name"] for r in scored["per_photo"]}
    # the draw is balanced and seeded
    labels = np.array([1] * 12 + [0] * 12)
    assert (choose_photos(labels, 10, 3) == choose_photos(labels, 10, 3)).all()
    assert labels[choose_photos(labels, 7, 0)].sum() == 3
    # photos need a model to start from
    assert main(["train", "cnn", "--photos", str(photos), "--out", str(tmp_path / "y")]) == 2


def test_the_tuning_is_chosen_by_folds_of_the_photos_tuned_on(tmp_path):
    from visavoid.data.photos import read_photos
    from visavoid.fumebot.cnn_photos import choose_tuning, folds_of

    photos = read_photos(_photo_folder(tmp_path / "photos", n_each=4, size=64))
    sim = CNNPilot("small", epochs=1).fit(_learnable(n_episodes=2, n=20))
    sim.save(tmp_path / "sim")
    calls = []

    def load():
        calls.append(1)
        return CNNPilot.load(tmp_path / "sim")

    best, table = choose_tuning(load, photos.images, photos.labels, [1e-9, 1e-3], [2, 20])
    assert len(calls) == 2 * 3  # a run per rate and fold, scored at every step count
    assert {(r["lr"], r["steps"]) for r in table} == {(1e-9, 2), (1e-9, 20), (1e-3, 2), (1e-3, 20)}
    # a rate too small to move the weights learns nothing; the chosen one learns
    tiny = [r["cv_auc"] for r in table if r["lr"] == 1e-9]
    assert tiny[0] == tiny[1] and best["lr"] == 1e-3 and best["cv_auc"] > tiny[0]
    fold = folds_of(photos.labels, 3)
    assert all(set(photos.labels[fold == f]) == {0, 1} for f in range(3))
