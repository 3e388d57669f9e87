"""Scoring single-image models on photos: the figures against scikit-learn, the most wrong
photos, Table I pooled over images, and tiny models scored end to end."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from sklearn.metrics import accuracy_score, confusion_matrix, roc_auc_score
from tests.conftest import SHARED_DATA
from tests.mrf.test_policy import _scene

from visavoid.data.photos import read_photos
from visavoid.errors import ConfigError
from visavoid.evaluation.real_images import (
    auc_interval,
    blocked_free_summary,
    load_single_image_policy,
    most_wrong,
    score_model,
    table_one,
    write_outputs,
)

JETBOT = SHARED_DATA / "jetbot-blocked-free"


def tiny_cnn(path):
    """A small CNN pilot with its initial weights (seeded), saved at `path`: its keys mean
    nothing, and it is made without the cost of a first training step."""
    import torch

    from visavoid.fumebot.cnn import CNNPilot, build_network

    pilot = CNNPilot("small")
    with torch.random.fork_rng():
        torch.manual_seed(0)
        pilot.net_ = build_network("small", pilot.in_channels).eval()
    pilot.save(path)
    return path


def tiny_mrf(path):
    """A pole region model trained on grass-and-sky scenes with red bars, saved at `path`."""
    from visavoid.mrf.region_mrf import RegionMRF

    rng = np.random.default_rng(0)
    scenes = [_scene(rng, poles=[(c, c + 16)]) for c in rng.integers(0, 13, 12) * 8]
    images, labels = zip(*scenes, strict=True)
    RegionMRF(("pole",), max_samples=1500).fit(list(images), list(labels)).save(path)
    return path


def photo_folder(root, n_blocked=5, n_free=6, broken=True):
    """Blocked photos with a wide red bar across the middle (the pole model's obstacle),
    free ones with a bar at the edge or none; a 0-byte JPEG among the free ones."""
    rng = np.random.default_rng(1)
    for sub in ("blocked", "free"):
        (root / sub).mkdir(parents=True)
    for i in range(n_blocked):
        image, _ = _scene(rng, poles=[(40 + 2 * i, 90)])
        cv2.imwrite(str(root / "blocked" / f"{i}.jpg"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    for i in range(n_free):
        image, _ = _scene(rng, poles=[(0, 12)] if i % 2 else ())
        cv2.imwrite(str(root / "free" / f"{i}.jpg"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    if broken:
        (root / "free" / "zero.jpg").write_bytes(b"")
    return root


@pytest.fixture(scope="module")
def cnn_model(tmp_path_factory):
    return tiny_cnn(tmp_path_factory.mktemp("cnn") / "cnn")


@pytest.fixture(scope="module")
def mrf_model(tmp_path_factory):
    return tiny_mrf(tmp_path_factory.mktemp("mrf") / "mrf")


def test_the_figures_agree_with_scikit_learn():
    rng = np.random.default_rng(0)
    labels = rng.integers(0, 2, 40)
    scores = np.clip(0.3 * labels + rng.normal(0.4, 0.25, 40), 0, 1)
    blocked = scores > 0.5
    names = [f"p{i}" for i in range(40)]
    s = blocked_free_summary(scores, blocked, labels, names, n_wrong=3)
    assert s["auc"] == pytest.approx(roc_auc_score(labels, scores), abs=1e-4)
    assert s["accuracy"]["rate"] == pytest.approx(accuracy_score(labels, blocked), abs=1e-4)
    (tn, fp), (fn, tp) = confusion_matrix(labels, blocked)
    assert s["confusion"] == {"tp": tp, "fn": fn, "fp": fp, "tn": tn}
    assert s["majority_accuracy"]["k"] == max(labels.sum(), 40 - labels.sum())
    assert s["operating_point"] == {
        "fpr": round(fp / (fp + tn), 4),
        "tpr": round(tp / (tp + fn), 4),
    }
    lo, hi = s["auc_interval"]
    assert lo < s["auc"] < hi
    assert hi - lo > auc_interval(s["auc"], 200, 200)[1] - auc_interval(s["auc"], 200, 200)[0]
    assert s["roc"]["fpr"][0] == 0.0 and s["roc"]["tpr"][-1] == 1.0
    wrong = s["most_wrong"]
    free_scores = sorted(scores[labels == 0], reverse=True)[:3]
    assert [w["score"] for w in wrong["free"]] == pytest.approx(free_scores, abs=1e-4)
    assert [w["score"] for w in wrong["blocked"]] == pytest.approx(
        sorted(scores[labels == 1])[:3], abs=1e-4
    )
    with pytest.raises(ConfigError, match="both classes; 0 blocked and 3 free"):
        blocked_free_summary([0.1, 0.2, 0.3], [False] * 3, [0, 0, 0], ["a", "b", "c"])


def test_most_wrong_orders_by_score_and_keeps_ties_in_order():
    scores = [0.5, 0.9, 0.9, 0.1, 0.3, 0.3, 0.8]
    labels = [0, 0, 0, 1, 1, 1, 1]
    assert most_wrong(scores, labels, 2) == {"free": [1, 2], "blocked": [3, 4]}
    assert most_wrong(scores, labels, 10) == {"free": [1, 2, 0], "blocked": [3, 4, 5, 6]}
    assert most_wrong(scores, labels, 0) == {"free": [], "blocked": []}


def test_a_region_model_scores_a_synthetic_folder_end_to_end(mrf_model, tmp_path):
    photos = read_photos(photo_folder(tmp_path / "photos"))
    results = score_model(mrf_model, photos, source=tmp_path / "photos", n_wrong=2)
    assert results["policy"] == "mrf"
    assert results["counts"] == {"photos": 11, "blocked": 5, "free": 6, "broken": 1}
    assert results["broken"] == [{"file": "free/zero.jpg", "reason": "empty file (0 bytes)"}]
    s = results["summary"]
    assert s["auc"] >= 0.9 and s["accuracy"]["rate"] >= 0.8  # the red bar is the obstacle
    assert results["soft_summary"]["auc"] >= 0.9
    assert set(results["baselines"]) == {"darker photo", "darker lower half"}
    per = {r["name"]: r for r in results["per_photo"]}
    assert all(r["blocked"] == (r["score"] >= 0.1) for r in per.values())
    assert {len(v) for v in s["most_wrong"].values()} == {2}
    written = write_outputs(results, photos, tmp_path / "out", command="visavoid score ...")
    assert {p.name for p in written} == {"roc.png", "scores.png", "results.json", "report.html"}
    back = json.loads((tmp_path / "out" / "results.json").read_text())
    assert back["counts"] == results["counts"] and back["figures"] == ["roc.png", "scores.png"]
    page = (tmp_path / "out" / "report.html").read_text()
    assert page.count("data:image/jpeg;base64,") == 4 and "free/zero.jpg" in page
    assert 'src="roc.png"' in page and "0 bytes" in page


@pytest.mark.parametrize(
    ("scores", "key", "blocked"),
    [
        ((0.2, 0.7, 0.1), "W", False),
        ((0.35, 0.4, 0.25), None, True),
        ((0.6, 0.3, 0.1), "W+A", True),
    ],
    ids=["W pressed", "W rejected under the threshold", "a turn pressed"],
)
def test_the_cnn_is_blocked_unless_it_would_press_w(cnn_model, monkeypatch, scores, key, blocked):
    _, policy = load_single_image_policy(cnn_model)
    monkeypatch.setattr(policy.pilot, "scores_of_inputs", lambda x: np.array([scores]))
    out = policy.obstacle_ahead(np.zeros((224, 224, 3), np.uint8))
    assert out["score"] == pytest.approx(1 - scores[1])
    assert (out["key"], out["blocked"]) == (key, blocked)
    assert (
        "1 - P(W)" in policy.obstacle_ahead_rule and "threshold 0.5" in policy.obstacle_ahead_rule
    )


def test_the_cnn_reads_the_photos_centre_at_its_aspect(cnn_model, tmp_path):
    from visavoid.fumebot.policy import photo_frame

    wide = np.zeros((120, 400, 3), np.uint8)
    wide[:, 120:280] = 255  # the centred 160 columns of a 4:3 crop
    tall = np.zeros((400, 120, 3), np.uint8)
    tall[155:245] = 255  # the centred 90 rows
    for photo in (wide, tall):
        assert (photo_frame(photo) == 255).all()
    photos = read_photos(photo_folder(tmp_path, broken=False))
    results = score_model(cnn_model, photos)
    for r in results["per_photo"]:
        assert r["score"] == pytest.approx(1 - r["scores"]["W"], abs=1e-4)
        assert r["blocked"] == (r["key"] != "W")
    assert results["summary"]["confusion"]["tp"] + results["summary"]["confusion"]["fn"] == 5


def test_table_one_pools_pixels_as_the_stacked_table(mrf_model, cnn_model, tmp_path):
    from visavoid.mrf.images import LabelledImages
    from visavoid.mrf.metrics import cells_to_pixels, class_masks, class_scores

    rng = np.random.default_rng(2)
    scenes = [_scene(rng, poles=[(c, c + 24)]) for c in (8, 48, 96)]
    data = LabelledImages(
        np.stack([s[0] for s in scenes]), np.stack([s[1] for s in scenes]),
        ("a.png", "b.png", "c.png"), ("val",) * 3,
    )  # fmt: skip
    data.write_folder(tmp_path, "val")
    photos = read_photos(tmp_path / "val")
    _, policy = load_single_image_policy(mrf_model)
    t = table_one(policy, photos)
    assert t["images"] == 3 and list(t["rows"]) == ["local only", "full MRF (bp)"]
    truth = class_masks(data.labels, ["pole"])
    mrf = np.stack([policy.obstacle_maps(im)[1].labels for im in photos.images])
    stacked = class_scores(cells_to_pixels(mrf, policy.cell_px, data.labels.shape[1:]), truth,
                           ["pole"], only_images_with_class=False)  # fmt: skip
    assert t["rows"]["full MRF (bp)"] == stacked
    assert t["rows"]["full MRF (bp)"]["pole"]["recall"] > 0.5
    assert "| full MRF (bp) |" in t["markdown"]
    written = write_outputs(score_model(mrf_model, photos, source=tmp_path / "val"),
                            photos, tmp_path / "out")  # fmt: skip
    assert {p.name for p in written} == {"table-one.png", "results.json", "report.html"}
    cnn = read_photos(tmp_path / "val")
    with pytest.raises(ConfigError, match="no per-pixel output"):
        score_model(cnn_model, cnn)


def test_a_model_that_reads_no_single_image_is_refused(tmp_path):
    (tmp_path / "flow.json").write_text(json.dumps({"format": "visavoid.nnoa"}))
    with pytest.raises(ConfigError, match="nnoa model, which does not score single images"):
        load_single_image_policy(tmp_path / "flow")


@pytest.mark.skipif(not JETBOT.is_dir(), reason=f"{JETBOT} is absent (../shared/data)")
def test_the_published_jetbot_photos_score(cnn_model):
    import torch

    photos = read_photos(JETBOT)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one photo at a time: a second thread only waits on a busy machine
    try:
        results = score_model(cnn_model, photos, source=JETBOT)
    finally:
        torch.set_num_threads(threads)
    assert results["counts"] == {"photos": 55, "blocked": 21, "free": 34, "broken": 0}
    assert 0.0 <= results["summary"]["auc"] <= 1.0 and len(results["per_photo"]) == 55
    assert results["baselines"]["darker lower half"] > 0.85  # the set's easy cue: 0.90


def test_the_region_model_with_local_inference_scores_its_probabilities(mrf_model):
    from visavoid.mrf.metrics import cells_to_pixels
    from visavoid.mrf.policy import MRFPolicy
    from visavoid.robot.specs import AerialConfig

    policy = MRFPolicy(AerialConfig(), mrf_model, inference="local", threshold=0.3)
    image, _ = _scene(np.random.default_rng(3), poles=[(48, 80)])
    out = policy.obstacle_ahead(image)
    p = policy.model.predict_proba(image)[0]
    forward = next(m for m in policy.masks if m.manoeuvre == "forward").pixels(*image.shape[:2])
    soft = cells_to_pixels(p, policy.cell_px, image.shape[:2])[forward].mean()
    hard = cells_to_pixels(p >= 0.5, policy.cell_px, image.shape[:2])[forward].mean()
    assert out["soft"] == pytest.approx(soft) and out["score"] == pytest.approx(hard)
    assert out["blocked"] == (hard >= 0.3) and out["score"] > 0.5
    assert "share at least 0.3" in policy.obstacle_ahead_rule
