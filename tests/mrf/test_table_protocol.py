"""Table I's counting: over all images or only those showing the class, and chance exactly."""

from __future__ import annotations

import numpy as np
import pytest

from visavoid.mrf.metrics import (
    chance_scores,
    class_scores,
    mean_f1,
    paper_rows,
    precision_recall,
)

CLASSES = ["fence", "pole"]


def _case():
    """Three 4x4 images: a fence in the first; the classifier also fires on the second,
    which shows no fence (bark taken for a fence); poles in the second and third."""
    truth = np.zeros((3, 2, 4, 4), bool)
    truth[0, 0, :2] = True  # 8 fence pixels in image 0
    truth[1, 1, :, 0] = truth[2, 1, :, 3] = True  # 4 pole pixels in each of images 1 and 2
    pred = np.zeros_like(truth)
    pred[0, 0, :3] = True  # 8 true and 4 false fence pixels in image 0
    pred[1, 0, 2:] = True  # 8 false fence pixels in image 1, which has no fence
    pred[1, 1, :, 0] = True  # pole: all 4 of image 1, none of image 2
    return pred, truth


def test_precision_over_all_images_counts_false_positives_on_images_without_the_class():
    pred, truth = _case()
    every = class_scores(pred, truth, CLASSES, only_images_with_class=False)
    shown = class_scores(pred, truth, CLASSES, only_images_with_class=True)
    assert every["fence"]["precision"] == pytest.approx(8 / 20)  # image 1's 8 count
    assert shown["fence"]["precision"] == pytest.approx(8 / 12)  # image 0 alone
    assert every["fence"]["precision"] < shown["fence"]["precision"]
    assert every["fence"]["recall"] == shown["fence"]["recall"] == 1.0
    # poles are predicted only on an image with poles: the same either way
    assert every["pole"]["precision"] == shown["pole"]["precision"] == 1.0
    assert every["pole"]["recall"] == shown["pole"]["recall"] == 0.5
    assert every["any"] == shown["any"]
    assert class_scores(pred, truth, CLASSES) == shown  # the default: the paper's count


def test_chance_is_the_class_frequencies_exactly():
    train = np.zeros((2, 2, 4, 4), bool)  # 32 training pixels: 8 fence, 2 pole
    train[0, 0, :2] = True
    train[1, 1, :2, 0] = True
    _, truth = _case()  # 48 test pixels: 8 fence (in 16 of image 0), 8 pole (in 32)
    every = chance_scores(train, truth, CLASSES, only_images_with_class=False)
    shown = chance_scores(train, truth, CLASSES, only_images_with_class=True)
    assert every["fence"]["precision"] == pytest.approx(8 / 48)
    assert shown["fence"]["precision"] == pytest.approx(8 / 16)
    assert every["pole"]["precision"] == pytest.approx(8 / 48)
    assert shown["pole"]["precision"] == pytest.approx(8 / 32)
    for row in (every, shown):
        assert row["fence"]["recall"] == pytest.approx(8 / 32)
        assert row["pole"]["recall"] == pytest.approx(2 / 32)
        assert row["any"]["recall"] == pytest.approx(10 / 32)
        assert row["any"]["precision"] == pytest.approx(16 / 48)
    assert every["average"]["precision"] == pytest.approx(8 / 48)
    assert shown["average"]["recall"] == pytest.approx((8 / 32 + 2 / 32) / 2)


def test_chance_matches_the_average_of_seeded_random_labellings():
    rng = np.random.default_rng(0)
    train = rng.random((4, 2, 16, 16)) < np.array([0.3, 0.05])[None, :, None, None]
    truth = np.zeros((6, 2, 16, 16), bool)
    truth[:3, 0, :8] = True  # fence in the first three images
    truth[3:, 1, :, :2] = True  # poles in the others
    exact = chance_scores(train, truth, CLASSES, only_images_with_class=False)
    q = train.mean(axis=(0, 2, 3))
    scores = []
    for _ in range(40):
        draw = rng.random(truth.shape[:1] + truth.shape[2:])  # one class per pixel
        pred = np.stack([draw < q[0], (draw >= q[0]) & (draw < q[0] + q[1])], axis=1)
        scores.append([precision_recall(pred[:, c], truth[:, c]) for c in range(2)])
    for c, name in enumerate(CLASSES):
        total = sum((s[c] for s in scores[1:]), scores[0][c])
        assert total.precision == pytest.approx(exact[name]["precision"], abs=0.02)
        assert total.recall == pytest.approx(exact[name]["recall"], abs=0.02)


def test_mean_f1_is_over_the_classes_that_show():
    pred, truth = _case()
    row = class_scores(pred, truth, CLASSES, only_images_with_class=False)
    f_fence = 2 * 0.4 * 1.0 / 1.4
    f_pole = 2 * 1.0 * 0.5 / 1.5
    assert mean_f1(row, CLASSES) == pytest.approx((f_fence + f_pole) / 2)
    nothing = class_scores(np.zeros_like(pred), truth, CLASSES, only_images_with_class=False)
    assert mean_f1(nothing, CLASSES) == 0.0  # nothing predicted: F1 0, not skipped


def test_paper_rows_are_the_papers_table_one():
    varying = paper_rows(["tree", "building", "fence", "pole"], bands=3)
    mrf = varying["paper: full MRF, spatially varying"]
    assert (mrf["average"]["precision"], mrf["average"]["recall"]) == (0.819, 0.936)
    assert np.mean([mrf[c]["precision"] for c in ("tree", "building", "fence", "pole")]) == (
        pytest.approx(0.819, abs=0.001)
    )
    one = paper_rows(["pole"], bands=1)
    assert one["paper: local only, one model"]["pole"] == {"precision": 0.566, "recall": 0.947}
