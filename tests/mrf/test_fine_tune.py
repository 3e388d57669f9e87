"""Fine-tuning the region model on a few real images (issue 30): the non-zero weights are
refitted toward the real cells, pulled toward the simulator's model."""

from __future__ import annotations

import numpy as np
import pytest

from visavoid.errors import ConfigError
from visavoid.mrf.fine_tune import fine_tuned_classifier, photo_cell_labels
from visavoid.mrf.policy import DEFAULT_MASKS
from visavoid.mrf.region_mrf import RegionClassifier, RegionMRF


def _grids(n, shift, seed):
    """Cells whose class is feature 0 above a threshold that moves with `shift` (the
    domain gap); feature 1 is noise."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, 6, 8, 3))
    y = (X[..., 0] > shift)[:, None]
    X[..., 0] += 1.5 * y[:, 0]
    X[..., 2] = 0.5 * X[..., 0] + shift  # the real images shift this feature
    return list(X), list(y)


def _accuracy(clf, X, y):
    return float(np.mean([(clf.predict(x) == t).mean() for x, t in zip(X, y, strict=True)]))


def test_fine_tuning_adapts_to_the_real_cells_and_keeps_the_sparsity():
    sim_x, sim_y = _grids(40, 0.0, 0)
    real_x, real_y = _grids(6, 1.2, 1)
    test_x, test_y = _grids(20, 1.2, 2)
    sim = RegionClassifier(["pole"], bands=3, max_nonzero=2).fit(sim_x, sim_y)
    tuned = fine_tuned_classifier(sim, real_x, real_y, strength=0.01)
    assert _accuracy(tuned, test_x, test_y) > _accuracy(sim, test_x, test_y) + 0.05
    # the features chosen stay chosen, no others enter, the standardisation is kept
    np.testing.assert_array_equal(tuned.coef_ != 0, sim.coef_ != 0)
    np.testing.assert_array_equal(tuned.mean_, sim.mean_)
    # a strong pull keeps the simulator's model; the original is untouched
    stiff = fine_tuned_classifier(sim, real_x, real_y, strength=1e6)
    np.testing.assert_allclose(stiff.coef_, sim.coef_, atol=1e-4)
    assert not np.array_equal(tuned.coef_, sim.coef_)


def test_a_quantised_model_keeps_its_levels_shared():
    sim_x, sim_y = _grids(30, 0.0, 0)
    sim = RegionClassifier(["pole"], max_nonzero=3, cardinality=1).fit(sim_x, sim_y)
    tuned = fine_tuned_classifier(sim, *_grids(5, 1.0, 3), strength=0.01)
    assert (tuned.n_unique_nonzero_ <= 1).all()
    np.testing.assert_array_equal(tuned.coef_ != 0, sim.coef_ != 0)


def test_unknown_cells_say_nothing_and_bad_settings_are_refused():
    sim_x, sim_y = _grids(30, 0.0, 0)
    sim = RegionClassifier(["pole"]).fit(sim_x, sim_y)
    real_x, real_y = _grids(4, 1.2, 1)
    known = [np.zeros_like(y) for y in real_y]
    with pytest.raises(ConfigError, match="no labelled cell"):
        fine_tuned_classifier(sim, real_x, real_y, known)
    with pytest.raises(ConfigError, match="strength"):
        fine_tuned_classifier(sim, real_x, real_y, strength=-1)
    # the cells not known do not move the model: flipping their labels changes nothing
    known = [np.ones_like(y) for y in real_y]
    known[0][:, :3] = False
    flipped = [y.copy() for y in real_y]
    flipped[0][:, :3] = ~flipped[0][:, :3]
    a = fine_tuned_classifier(sim, real_x, real_y, known, strength=0.1)
    b = fine_tuned_classifier(sim, real_x, flipped, known, strength=0.1)
    np.testing.assert_allclose(a.coef_, b.coef_)


def test_photo_labels_say_free_in_the_forward_mask_or_the_likely_class():
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) for _ in range(4)]
    labels = [np.zeros((48, 64), np.uint8) for _ in images]
    for y in labels:
        y[:, 20:40], y[:, 40:] = 1, 2  # trees, then poles (ObstacleClass values)
    model = RegionMRF(["tree", "pole"]).fit(images, labels)
    forward = next(m for m in DEFAULT_MASKS if m.manoeuvre == "forward")
    _, lab, known = photo_cell_labels(model, images[0], False, forward)
    assert known.any() and not lab.any()  # free: the mask's cells, free for every class
    assert known[0].sum() == known[1].sum() and not known[:, 0, 0].any()
    _, lab, known = photo_cell_labels(model, images[0], True, forward)
    np.testing.assert_array_equal(lab, known)  # blocked: one class per cell of the mask
    assert (known.sum(axis=0) <= 1).all() and known.any()
