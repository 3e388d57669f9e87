"""Tests of the obstacle-map metrics: precision/recall, Table I rows, the paper's 3x5 cell
curve, and the held-out maps of `visavoid train mrf`."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from visavoid.mrf.metrics import (
    HeldOutMaps,
    PRScore,
    any_cell_pr_curve,
    cell_occupancy,
    cell_pr_curve,
    cells_to_pixels,
    class_masks,
    class_scores,
    held_out_maps,
    markdown_rows,
    per_class_precision_recall,
    plot_pr_curves,
    precision_recall,
)
from visavoid.mrf.region_mrf import class_value


def test_precision_recall_against_hand_counts():
    truth = np.array([[1, 1, 1, 1, 1, 0], [0, 0, 0, 0, 0, 0]], bool)
    pred = np.array([[1, 1, 0, 0, 0, 1], [0, 0, 0, 0, 0, 0]], bool)
    s = precision_recall(pred, truth)
    assert (s.tp, s.fp, s.fn, s.tn) == (2, 1, 3, 6)
    assert s.precision == pytest.approx(2 / 3) and s.recall == pytest.approx(2 / 5)
    assert s.f1 == pytest.approx(0.5) and s.positive_rate == pytest.approx(5 / 12)
    masked = precision_recall(pred, truth, mask=np.arange(6) < 3)  # the first 3 columns
    assert (masked.tp, masked.fp, masked.fn, masked.tn) == (2, 0, 1, 3)
    total = s + masked
    assert (total.tp, total.fp, total.fn, total.tn) == (4, 1, 4, 9)


def test_undefined_rates_are_nan_and_shapes_must_match():
    none = precision_recall(np.zeros(4, bool), np.zeros(4, bool))
    assert math.isnan(none.precision) and math.isnan(none.recall) and math.isnan(none.f1)
    assert none.to_dict() == {"tp": 0, "fp": 0, "fn": 0, "tn": 4, "precision": None,
                              "recall": None, "f1": None}  # fmt: skip
    assert PRScore(0, 3, 2, 0).f1 == 0.0
    with pytest.raises(ValueError, match=r"pred has shape \(3,\) but truth has shape \(4,\)"):
        precision_recall(np.zeros(3), np.zeros(4))


def test_per_class_scores_and_images_with_the_class():
    truth = np.zeros((3, 2, 2, 2), bool)
    truth[0, 0, 0, :] = True  # image 0 shows class a (2 px)
    truth[1, 1, :, :] = True  # image 1 is all class b
    pred = np.zeros_like(truth)
    pred[0, 0, 0, 0] = True  # 1 tp for a
    pred[2, 0] = True  # 4 fp for a in image 2, which has no a
    pred[1, 1, 0] = True  # 2 tp for b
    everywhere = per_class_precision_recall(pred, truth, ["a", "b"])
    assert (everywhere["a"].tp, everywhere["a"].fp, everywhere["a"].fn) == (1, 4, 1)
    assert everywhere["a"].precision == pytest.approx(0.2)
    assert everywhere["b"].recall == pytest.approx(0.5) and everywhere["b"].precision == 1.0
    own = per_class_precision_recall(pred, truth, ["a", "b"], only_images_with_class=True)
    assert (own["a"].tp, own["a"].fp, own["a"].fn, own["a"].tn) == (1, 0, 1, 2)
    assert own["b"].tn == 0  # only image 1 counts for b
    with pytest.raises(ValueError, match=r"\(N, C, H, W\) with C = 3 classes"):
        per_class_precision_recall(pred, truth, ["a", "b", "c"])


def test_cells_to_pixels_spreads_cells():
    cells = np.array([[[True, False], [False, True]]])
    px = cells_to_pixels(cells, (2, 3), (5, 7))
    assert px.shape == (1, 5, 7) and px.dtype == bool
    assert px[0, :2, :3].all() and px[0, 2:4, 3:6].all()
    assert px.sum() == 12 and not px[0, 4].any() and not px[0, :, 6].any()


def test_cell_occupancy_of_the_lower_region_against_hand_values():
    mask = np.zeros((6, 10), bool)
    mask[:3] = True  # the upper half is ignored
    mask[3, 0] = True  # half of grid cell (0, 0), which is 1x2 px
    mask[5, 8:] = True  # all of grid cell (2, 4)
    occ = cell_occupancy(mask)
    assert occ.shape == (3, 5)
    want = np.zeros((3, 5))
    want[0, 0], want[2, 4] = 0.5, 1.0
    np.testing.assert_array_equal(occ, want)
    whole = cell_occupancy(mask, grid=(1, 1), lower_fraction=1.0)
    assert whole[0, 0] == pytest.approx((30 + 1 + 2) / 60)
    np.testing.assert_array_equal(cell_occupancy(np.stack([mask, ~mask]))[0], want)
    with pytest.raises(ValueError, match=r"smaller than a 3x5 grid"):
        cell_occupancy(np.zeros((4, 10)))


def test_cell_pr_curve_against_hand_counts():
    # 20x50 px images: the lower half is a 3x5 grid whose cells are about 3x10 px
    truth = np.zeros((2, 20, 50), bool)
    pred = np.zeros((2, 20, 50), float)
    truth[0, 10:13, 0:3] = True  # 9 of 30 px of cell (0, 0): 30 %, occupied
    truth[0, 10:13, 10:11] = True  # 3 of 30 px of cell (0, 1): exactly 10 %, occupied
    truth[1, 10:12, 20:21] = True  # 2 of 30 px of cell (0, 2): under 10 %, free
    pred[0, 10:13, 0:10] = 1.0  # cell (0, 0) fully predicted
    pred[0, 10:13, 10:13] = 1.0  # cell (0, 1): 30 % predicted
    pred[1, 10:13, 40:50] = 0.5  # cell (0, 4) of image 1: soft 50 %
    c = cell_pr_curve(pred, truth, thresholds=[0.0, 0.2, 0.4, 0.6, 1.0])
    assert c.tp.tolist() == [2, 2, 1, 1, 1]
    assert c.fp.tolist() == [28, 1, 1, 0, 0]
    assert c.fn.tolist() == [0, 0, 1, 1, 1]
    np.testing.assert_allclose(c.recall, [1.0, 1.0, 0.5, 0.5, 0.5])
    np.testing.assert_allclose(c.precision, [round(2 / 30, 4), round(2 / 3, 4), 0.5, 1.0, 1.0])
    stricter = cell_pr_curve(pred, truth, thresholds=[0.0], occupied_fraction=0.2)
    assert stricter.tp.tolist() == [1] and stricter.fn.tolist() == [0]


def test_pr_curve_is_monotone_in_the_threshold():
    rng = np.random.default_rng(0)
    truth = rng.random((6, 30, 40)) < 0.2
    pred = np.clip(truth * 0.6 + rng.random((6, 30, 40)) * 0.5, 0, 1)
    c = cell_pr_curve(pred, truth, thresholds=np.linspace(0, 1, 41))
    predicted = c.tp + c.fp
    assert np.all(np.diff(predicted) <= 0) and np.all(np.diff(c.tp) <= 0)
    assert np.all(np.diff(c.fp) <= 0) and np.all(np.diff(c.fn) >= 0)
    recall = c.recall[~np.isnan(c.recall)]
    assert np.all(np.diff(recall) <= 0) and recall[0] == 1.0
    assert predicted[0] == 6 * 15 and predicted[-1] < predicted[0]
    assert (c.tp + c.fn == c.tp[0]).all()  # the truth does not depend on the threshold
    with pytest.raises(ValueError, match="ascending"):
        cell_pr_curve(pred, truth, thresholds=[0.5, 0.1])


def test_plot_pr_curves_writes_a_png(tmp_path):
    rng = np.random.default_rng(1)
    truth = rng.random((2, 30, 40)) < 0.3
    curves = {
        "local": cell_pr_curve(rng.random((2, 30, 40)), truth),
        "mrf": cell_pr_curve(truth.astype(float), truth),
    }
    path = plot_pr_curves(tmp_path / "figs" / "pr.png", curves, title="trees")
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    d = curves["mrf"].to_dict()
    assert set(d) == {"thresholds", "precision", "recall", "tp", "fp", "fn"}
    assert len(d["recall"]) == 21


def _table_case():
    """2 images of 1x4 px, classes a, b, c: a shows in image 0, b in image 1, c nowhere."""
    truth = np.zeros((2, 3, 1, 4), bool)
    pred = np.zeros_like(truth)
    truth[0, 0, 0, :2] = True  # a: px 0 and 1 of image 0
    truth[1, 1, 0, 0] = True  # b: px 0 of image 1
    pred[0, 0, 0, [0, 3]] = True  # a: 1 tp, 1 fp, 1 fn in image 0
    pred[1, 0, 0, 2] = True  # a in image 1, which shows no a: not counted for a
    pred[0, 2, 0, 2] = True  # c, which shows nowhere: not counted for c, nor in the average
    return pred, truth


def test_a_table_row_against_hand_counts():
    pred, truth = _table_case()
    row = class_scores(pred, truth, ["a", "b", "c"])
    assert list(row) == ["a", "b", "c", "average", "any"]
    assert row["a"] == {"tp": 1, "fp": 1, "fn": 1, "tn": 1, "precision": 0.5, "recall": 0.5,
                        "f1": 0.5}  # fmt: skip
    assert (row["b"]["tp"], row["b"]["fn"], row["b"]["precision"], row["b"]["recall"]) == (
        0, 1, None, 0.0,
    )  # fmt: skip
    assert row["c"]["tp"] + row["c"]["fp"] + row["c"]["fn"] + row["c"]["tn"] == 0
    # the classes shown, a and b; b's undefined precision counts 0
    assert row["average"] == {"precision": 0.25, "recall": 0.25}
    # any obstacle, both images: predicted {0, 2, 3} and {2}, true {0, 1} and {0}
    assert (row["any"]["tp"], row["any"]["fp"], row["any"]["fn"], row["any"]["tn"]) == (1, 3, 2, 2)
    assert row["any"]["precision"] == 0.25 and row["any"]["recall"] == pytest.approx(1 / 3)
    nothing = class_scores(pred, np.zeros_like(truth), ["a", "b", "c"])
    assert nothing["average"] == {"precision": None, "recall": None}


def test_markdown_rows_give_percent_with_a_dash_where_undefined():
    pred, truth = _table_case()
    rows = {"local only": class_scores(pred, truth, ["a", "b", "c"])}
    text = markdown_rows(rows, ["a", "b", "c"])
    assert text.splitlines() == [
        "| algorithm | a P | a R | b P | b R | c P | c R | average P | average R | any P | any R |",
        "|" + "---|" * 11,
        "| local only | 50.0 | 50.0 | - | 0.0 | - | - | 25.0 | 25.0 | 25.0 | 33.3 |",
    ]
    nan = {c: {"precision": math.nan, "recall": 1.0} for c in ("a", "average", "any")}
    assert markdown_rows({"x": nan}, ["a"]).splitlines()[-1] == (
        "| x | - | 100.0 | - | 100.0 | - | 100.0 |"
    )


def test_class_masks_mark_each_class_of_the_label_images():
    labels = np.zeros((2, 2, 3), np.int64)
    labels[0, 0, 0] = int(class_value("pole"))
    labels[1, :, 2] = int(class_value("fence"))
    labels[1, 1, 1] = int(class_value("tree"))  # a class not asked for
    masks = class_masks(labels, ["fence", "pole"])
    assert masks.shape == (2, 2, 2, 3) and masks.dtype == bool
    assert masks[:, 0].sum() == 2 and masks[1, 0, :, 2].all()
    assert masks[:, 1].sum() == 1 and masks[0, 1, 0, 0]


def test_any_obstacle_curve_counts_an_obstacle_under_any_class():
    rng = np.random.default_rng(2)
    truth = rng.random((3, 2, 30, 40)) < 0.15
    pred = rng.random((3, 2, 30, 40)) < 0.2
    a, b = any_cell_pr_curve(pred, truth), cell_pr_curve(pred.any(axis=1), truth.any(axis=1))
    np.testing.assert_array_equal(a.tp, b.tp)
    np.testing.assert_array_equal(a.fp, b.fp)
    swapped = any_cell_pr_curve(truth[:, ::-1], truth, thresholds=[0.1])  # classes confused
    assert swapped.fp.tolist() == [0] and swapped.fn.tolist() == [0]


class _FakeRegionModel:
    """Duck-typed `RegionMRF`: predict gives the cell probabilities it is given."""

    def __init__(self, spiking: bool):
        self.spiking = spiking

    def predict(self, f):
        p = np.asarray(f, float)
        return SimpleNamespace(
            local_labels=p >= 0.5,
            probability=p,
            labels=p >= 0.3,  # the "MRF": a lower bar
            n_spikes=int(10 * p.sum()) if self.spiking else None,
            energy_pj=1e6 * p.sum() if self.spiking else None,
        )


def test_held_out_maps_stack_each_image_and_shift_the_local_labels_by_the_prior():
    features = [np.array([[[0.4, 0.6]]]), np.array([[[0.2, 0.45]]])]  # 2 images, 1 class
    maps = held_out_maps(_FakeRegionModel(spiking=True), features, prior_log_odds=math.log(2))
    assert isinstance(maps, HeldOutMaps) and maps.local.shape == (2, 1, 1, 2)
    assert maps.local[:, 0, 0].tolist() == [[False, True], [False, False]]
    # at log-odds + log 2: 0.4 -> 0.571, 0.2 -> 0.333, 0.45 -> 0.621
    assert maps.shifted[:, 0, 0].tolist() == [[True, True], [False, True]]
    assert maps.smoothed[:, 0, 0].tolist() == [[True, True], [False, True]]
    assert maps.spikes == [10, 6] and maps.mean_spikes == 8.0
    np.testing.assert_allclose(maps.energy_j, [1e-6, 0.65e-6])  # pJ -> J
    assert len(maps.inference_ms) == 2 and maps.median_inference_ms >= 0
    plain = held_out_maps(_FakeRegionModel(spiking=False), features)
    assert plain.shifted.tolist() == plain.local.tolist()  # no prior: the local labels
    assert plain.spikes == [] and math.isnan(plain.mean_spikes)
    assert math.isnan(plain.mean_energy_j)
