"""`visavoid train mrf --init MODEL --photos DIR` (issue 30): the region model fine-tuned on
a few real photos, blocked/free or with per-pixel labels, scored on the folder's others."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from visavoid.cli import main
from visavoid.mrf.region_mrf import RegionMRF


def striped_pole_model(path):
    """A pole model fitted on synthetic images (a striped pole on noise), saved at `path`:
    a stand-in for a model trained on rendered images, and blind to flat obstacles."""
    from visavoid.mrf.images import load_labelled_folder

    folder = _labelled(path.parent / "pole-images", n=6, seed=5)
    data = load_labelled_folder(folder.parent, "train")
    RegionMRF(["pole"]).fit(data.images, data.labels).save(path)
    return path


@pytest.fixture(scope="module")
def sim_model(tmp_path_factory):
    return striped_pole_model(tmp_path_factory.mktemp("sim") / "mrf")


def _blocked_free(root, n_each=10, seed=0):
    """blocked/: a flat pink box low in the middle of noise, which the rendered worlds'
    model does not call an obstacle; free/: noise alone."""
    rng = np.random.default_rng(seed)
    for label in ("blocked", "free"):
        (root / label).mkdir(parents=True)
        for i in range(n_each):
            img = rng.integers(60, 200, (96, 128, 3), dtype=np.uint8)
            if label == "blocked":
                img[30:, 35:95] = (200, 120, 160)
            cv2.imwrite(str(root / label / f"{i:02d}.png"), img)
    return root


def _labelled(root, n=8, seed=0):
    """train/ and trainannot/: a striped pole region labelled pole (CamVid index 2)."""
    rng = np.random.default_rng(seed)
    images, annot = root / "train", root / "trainannot"
    images.mkdir(parents=True)
    annot.mkdir()
    for i in range(n):
        img = rng.integers(100, 140, (96, 128, 3), dtype=np.uint8)
        lab = np.full((96, 128), 3, np.uint8)  # road
        x = int(rng.integers(10, 90))
        img[:, x : x + 24 : 3] = 255
        lab[:, x : x + 24] = 2  # pole
        cv2.imwrite(str(images / f"{i}.png"), img)
        cv2.imwrite(str(annot / f"{i}.png"), lab)
    return images


def test_fine_tuning_on_blocked_free_photos(sim_model, tmp_path):
    model = sim_model
    photos = _blocked_free(tmp_path / "photos")
    out = tmp_path / "tuned"
    assert main(["train", "mrf", "--init", str(model), "--photos", str(photos),
                 "--photo-count", "8", "--strength", "0.01", "--out", str(out)]) == 0  # fmt: skip
    report = json.loads(out.with_name("tuned.report.json").read_text())
    assert report["photo_count"] == 8 and report["photos_not_used"] == 12
    assert report["layout"] == "blocked-free"
    assert report["not_used_before"]["auc"] <= 0.6  # the model starts blind to it
    assert report["not_used_after"]["auc"] >= 0.9
    tuned = RegionMRF.load(out)
    assert tuned.meta_["photos"]["used"] == report["photos_used"]
    base = RegionMRF.load(model)
    np.testing.assert_array_equal(tuned.local_.coef_ != 0, base.local_.coef_ != 0)
    assert (tuned.coupling, tuned.prior_log_odds) == (base.coupling, base.prior_log_odds)


def test_fine_tuning_on_labelled_images_and_bad_input(sim_model, tmp_path):
    model = sim_model
    images = _labelled(tmp_path / "set")
    out = tmp_path / "tuned"
    assert main(["train", "mrf", "--init", str(model), "--photos", str(images),
                 "--photo-count", "4", "--out", str(out)]) == 0  # fmt: skip
    report = json.loads(out.with_name("tuned.report.json").read_text())
    assert report["layout"] == "labelled" and report["photos_not_used"] == 4
    after = report["not_used_after"]
    assert set(after) == set(report["not_used_before"]) and "local only" in after
    # refused: no model to start from, too many photos, a folder of neither layout
    assert main(["train", "mrf", "--photos", str(images), "--out", str(tmp_path / "a")]) == 2
    assert main(["train", "mrf", "--init", str(model), "--photos", str(images),
                 "--photo-count", "8", "--out", str(tmp_path / "b")]) == 2  # fmt: skip
    assert main(["train", "mrf", "--init", str(model), "--photos", str(tmp_path),
                 "--out", str(tmp_path / "c")]) == 2  # fmt: skip
