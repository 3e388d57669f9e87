"""Tests of the per-region classifiers and the region MRF (MRF paper, Sections IV.A-IV.D)."""

from __future__ import annotations

import itertools
import json
import re

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from visavoid.errors import CheckpointError, ConfigError, NotFittedError
from visavoid.mrf.filter_bank import FilterBankConfig
from visavoid.mrf.region_mrf import (
    RegionClassifier,
    RegionClassifierConfig,
    RegionMRF,
    RegionMRFConfig,
    band_of_rows,
    cell_labels,
    kmeans_1d,
)
from visavoid.mrf.spiking import SpikingConfig
from visavoid.sim.worlds.base import ObstacleClass


def linear_problem(n=8, shape=(6, 8), n_features=12, informative=8, seed=0):
    """Cell features and one class whose label is a noisy linear function of some features."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, *shape, n_features))
    w = np.zeros(n_features)
    w[:informative] = rng.uniform(0.5, 2.0, informative) * rng.choice([-1, 1], informative)
    z = X @ w + 0.5 * rng.normal(size=(n, *shape))
    return X, (z > 0)[:, None]


def blob_problem(n, shape=(24, 32), noise=1.2, seed=0):
    """Smooth blobs as truth; feature 0 is the truth plus strong per-cell noise."""
    rng = np.random.default_rng(seed)
    truth = np.stack([gaussian_filter(rng.normal(size=shape), 3.0) > 0.05 for _ in range(n)])
    X = rng.normal(size=(n, *shape, 3))
    X[..., 0] = truth + noise * rng.normal(size=(n, *shape))
    return X, truth[:, None]


def f1(pred, truth):
    tp = np.sum(pred & truth)
    return 2 * tp / (np.sum(pred) + np.sum(truth))


# ---------------------------------------------------------------------------- labels
def test_cell_labels_match_a_loop_reference():
    rng = np.random.default_rng(1)
    pixels = rng.choice([0, 1, 2, 3, 4], size=(3, 21, 30), p=[0.4, 0.3, 0.1, 0.1, 0.1])
    pixels[0, :8, :10] = ObstacleClass.TREE  # whole cells of one class
    classes = ["tree", "pole", "building"]
    for threshold in (0.5, 0.3, 1.0):
        got = cell_labels(pixels.astype(np.uint8), (4, 5), classes, threshold=threshold)
        assert got.shape == (3, 3, 5, 6) and got.dtype == bool
        want = np.zeros_like(got)
        for i, c, r, q in itertools.product(range(3), range(3), range(5), range(6)):
            block = pixels[i, 4 * r : 4 * r + 4, 5 * q : 5 * q + 5]
            value = int(ObstacleClass[classes[c].upper()])
            want[i, c, r, q] = np.mean(block == value) >= threshold
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(
            cell_labels(pixels[1], (4, 5), classes, threshold=threshold), want[1]
        )
    assert cell_labels(pixels, (4, 5), classes)[0, 0, :2, :2].all()  # the pure tree block


def test_cell_labels_threshold_is_inclusive_and_checked():
    pixels = np.zeros((2, 4), np.uint8)
    pixels[:, :2] = ObstacleClass.POLE  # half the 2x4 cell
    assert cell_labels(pixels, (2, 4), ["pole"], threshold=0.5)[0, 0, 0]
    assert not cell_labels(pixels, (2, 4), ["pole"], threshold=0.51)[0, 0, 0]
    with pytest.raises(ValueError, match=r"The 'threshold' parameter of cell_labels must be"):
        cell_labels(pixels, 2, ["pole"], threshold=0.0)
    with pytest.raises(ValueError, match=r"Unknown obstacle class 'lamp'; choose from tree"):
        cell_labels(pixels, 2, ["lamp"])


def test_band_of_rows_cuts_equal_horizontal_bands():
    assert band_of_rows(15, 3).tolist() == [0] * 5 + [1] * 5 + [2] * 5
    assert band_of_rows(4, 1).tolist() == [0, 0, 0, 0]


def test_kmeans_1d_is_optimal_against_brute_force():
    rng = np.random.default_rng(4)
    for _ in range(5):
        v = rng.normal(size=7)
        centres, assign = kmeans_1d(v, 3)
        got = sum(((v[assign == q] - centres[q]) ** 2).sum() for q in range(3))
        s = np.sort(v)
        best = min(
            sum(((p - p.mean()) ** 2).sum() for p in np.split(s, [i, j]))
            for i in range(1, 6)
            for j in range(i + 1, 7)
        )
        assert got == pytest.approx(best)
        assert len(np.unique(assign)) == 3 and np.all(np.diff(centres) > 0)


# ------------------------------------------------------------------------ the classifier
@pytest.fixture(scope="module")
def problem():
    return linear_problem()


def test_budget_sweep_respects_max_nonzero(problem):
    X, y = problem
    dense = RegionClassifier(["tree"]).fit(X, y)
    assert dense.n_nonzero_[0, 0] >= 8  # without a budget most weights are used
    for budget in (1, 3, 6):
        clf = RegionClassifier(["tree"], bands=3, max_nonzero=budget).fit(X, y)
        assert clf.n_nonzero_.shape == (1, 3)
        assert np.all(clf.n_nonzero_ <= budget) and np.all(clf.n_nonzero_ >= 1)
        assert np.all(clf.C_ < 1.0)  # the budget bound: C was swept down from C=1
    loose = RegionClassifier(["tree"], max_nonzero=12).fit(X, y)
    assert loose.C_[0, 0] == 1.0  # a budget the model already fits leaves C alone


def test_cardinality_limits_unique_nonzero_values(problem):
    X, y = problem
    full = RegionClassifier(["tree"], bands=3).fit(X, y)
    assert np.all(full.n_unique_nonzero_ > 8)
    acc_full = np.mean(full.predict(X) == y)
    for k in (8, 5, 3, 2):  # (k = 1 cannot tell the positive weights from the negative)
        clf = RegionClassifier(["tree"], bands=3, cardinality=k).fit(X, y)
        assert np.all(clf.n_unique_nonzero_ <= k)
        assert np.array_equal(clf.coef_ != 0, full.coef_ != 0)  # same features kept
        assert np.mean(clf.predict(X) == y) > 0.85 * acc_full
        twin = full.quantised(k, X, y)  # the same model without repeating the sweep
        np.testing.assert_allclose(twin.coef_, clf.coef_, atol=1e-9)
        np.testing.assert_allclose(twin.intercept_, clf.intercept_, atol=1e-9)


def test_bands_have_separate_parameters():
    rng = np.random.default_rng(2)
    X = rng.normal(size=(10, 6, 8, 2))
    rows = np.arange(6)[None, :, None]
    y = np.where(rows < 2, X[..., 0] > 0, np.where(rows < 4, X[..., 1] > 0, X[..., 0] < 0))
    y = y[:, None]
    one = RegionClassifier(["fence"], bands=1).fit(X, y)
    three = RegionClassifier(["fence"], bands=3).fit(X, y)
    w = three.coef_[0]
    assert w.shape == (3, 2)
    assert w[0, 0] > 1 and w[2, 0] < -1 and abs(w[1, 1]) > 1  # each band its own rule
    assert np.mean(three.predict(X) == y) > 0.9 > np.mean(one.predict(X) == y)
    # changing band 0's parameters changes the probabilities of band 0's rows only
    before = three.predict_proba(X[0])
    three.coef_[0, 0] = 0.0
    after = three.predict_proba(X[0])
    changed = np.any(before != after, axis=(0, 2))
    assert changed.tolist() == [True, True, False, False, False, False]


def test_max_samples_keeps_positives_and_is_seeded(problem):
    X, y = problem
    clf = RegionClassifier(["tree"], max_samples=100, seed=3)
    idx = clf._subset(y.reshape(-1), 0, 0)
    assert len(idx) == 100 and np.all(np.diff(idx) > 0)
    assert y.reshape(-1)[idx].sum() == 50
    np.testing.assert_array_equal(idx, clf._subset(y.reshape(-1), 0, 0))
    fitted = clf.fit(X, y)
    assert np.mean(fitted.predict(X) == y) > 0.85


def test_constant_model_warns_when_a_band_has_no_positives():
    X, y = linear_problem()
    y[:, :, :2] = False  # nothing in the top band
    with pytest.warns(UserWarning, match=r"class 'tree', band 0 are all negative .* constant"):
        clf = RegionClassifier(["tree"], bands=3).fit(X, y)
    assert np.all(clf.coef_[0, 0] == 0) and clf.intercept_[0, 0] < -5


def test_not_fitted_and_parameter_errors(problem):
    X, y = problem
    with pytest.raises(NotFittedError, match=r"This RegionMRF instance is not fitted yet"):
        RegionMRF().predict(X[0])
    with pytest.raises(NotFittedError, match=r"This RegionClassifier instance is not fitted"):
        RegionClassifier().predict_proba(X[0])
    msg = r"The mrf model's bands must be ≥ 1\. Got 0\."
    with pytest.raises(ValueError, match=msg):
        RegionMRF(bands=0).fit(X, y)
    with pytest.raises(ValueError, match=r"The mrf model's inference must be one of 'bp', "):
        RegionMRF(inference="gibbs").fit(X, y)
    with pytest.raises(ValueError, match=r"Label grid 0 has shape \(1, 6, 8\) .* cell_labels"):
        RegionClassifier(["tree", "pole"]).fit(X, y)
    fitted = RegionClassifier(["tree"]).fit(X, y)
    with pytest.raises(ValueError, match=r"F = 12, as in training; got shape \(6, 8, 5\)"):
        fitted.predict_proba(X[0, ..., :5])


# ---------------------------------------------------------------------------- the MRF
def test_mrf_removes_isolated_false_positives():
    p = np.full((1, 12, 12), 0.2)
    p[0, 4:9, 4:9] = 0.8  # an obstacle
    isolated = [(1, 1), (1, 10), (10, 2), (10, 10), (6, 1)]
    for r, c in isolated:
        p[0, r, c] = 0.7  # lone false positives of the local classifier
    local = p >= 0.5
    for model in (
        RegionMRF(["tree"], coupling=0.6),
        RegionMRF(["tree"], inference="paper", coupling=0.1),
        RegionMRF(["tree"], inference="spiking"),
    ):
        _, labels = model.smooth(p)
        assert all(local[0, r, c] and not labels[0, r, c] for r, c in isolated), model.inference
        assert labels[0, 5:8, 5:8].all(), model.inference  # the obstacle's core stays
        assert labels[0].sum() <= local[0].sum() - len(isolated) + 4


def test_mrf_improves_f1_on_a_noisy_problem():
    X, truth = blob_problem(14)
    mrf = RegionMRF(["tree"], coupling=0.4).fit(X[:10], truth[:10])
    local_f1, mrf_f1 = [], []
    for x, t in zip(X[10:], truth[10:], strict=True):
        out = mrf.predict(x)
        local_f1.append(f1(out.local_labels, t))
        mrf_f1.append(f1(out.labels, t))
    assert np.mean(local_f1) < 0.7  # measured: 0.62 local, 0.86 with the MRF
    assert np.mean(mrf_f1) > np.mean(local_f1) + 0.15
    assert min(m - loc for m, loc in zip(mrf_f1, local_f1, strict=True)) > 0.1
    local_only = mrf.set_params(coupling=0.0).predict(X[10])  # J = 0: the local classifier
    np.testing.assert_array_equal(local_only.labels, local_only.local_labels)


def test_classes_are_combined_with_or():
    rng = np.random.default_rng(5)
    X = rng.normal(size=(8, 6, 8, 2))
    truth = np.zeros((8, 2, 6, 8), bool)
    truth[:, 0, :, :3] = True  # trees on the left
    truth[:, 1, :, 5:] = True  # poles on the right
    X[..., 0] += 3 * truth[:, 0]
    X[..., 1] += 3 * truth[:, 1]
    mrf = RegionMRF(["tree", "pole"], coupling=0.3).fit(X, truth)
    out = mrf.predict(X[0])
    assert out.classes == ("tree", "pole") and out.labels.shape == (2, 6, 8)
    np.testing.assert_array_equal(out.obstacle, out.labels[0] | out.labels[1])
    assert out.obstacle[:, :3].all() and out.obstacle[:, 5:].all()
    assert not out.obstacle[:, 3:5].any()
    assert not (out.labels[0] & out.labels[1]).any()  # each class where it belongs


def test_fit_and_predict_from_images_and_pixel_labels():
    rng = np.random.default_rng(6)
    images, labels = [], []
    for _ in range(6):
        image = np.full((48, 64, 3), 128, np.uint8)
        label = np.zeros((48, 64), np.uint8)
        x0 = int(rng.integers(0, 40))
        image[:, x0 : x0 + 24] = rng.integers(0, 256, (48, 24, 3))  # a textured trunk
        label[:, x0 : x0 + 24] = ObstacleClass.TREE
        images.append(image)
        labels.append(label)
    mrf = RegionMRF(["tree"], max_nonzero=4, coupling=0.3).fit(images, labels)
    truth = cell_labels(labels[0], 8, ["tree"])
    out = mrf.predict(images[0])
    assert out.labels.shape == truth.shape == (1, 6, 8)
    assert np.mean(out.labels == truth) >= 0.9
    assert 1 <= len(mrf.selected_features()) <= 4
    assert all(isinstance(name, str) for name in mrf.selected_features())


# ------------------------------------------------------------------------ checkpoints
@pytest.fixture(scope="module")
def fitted():
    X, y = linear_problem(n=6, n_features=6, informative=4, seed=7)
    y2 = np.concatenate([y, ~y], axis=1)
    model = RegionMRF(
        ("pole", "fence"),
        bands=3,
        max_nonzero=3,
        cardinality=2,
        coupling=0.4,
        spiking=SpikingConfig(neighbour_weight=12),
        filter_bank=FilterBankConfig(cell_px=(4, 8), gabor_wavelengths_px=(4.0,)),
    )
    return model.fit(X, y2), X


@pytest.mark.parametrize("inference", ["bp", "spiking"])
def test_save_load_round_trip_gives_identical_predictions(fitted, tmp_path, inference):
    model, X = fitted
    model.set_params(inference=inference)
    json_path, npz_path = model.save(tmp_path / "run" / "mrf")
    assert (json_path.name, npz_path.name) == ("mrf.json", "mrf.npz")
    loaded = RegionMRF.load(tmp_path / "run" / "mrf.npz")  # either suffix may be given
    assert loaded.get_params() == model.get_params()
    for x in X[:3]:
        a, b = model.predict(x), loaded.predict(x)
        np.testing.assert_array_equal(a.probability, b.probability)
        np.testing.assert_array_equal(a.labels, b.labels)
        np.testing.assert_array_equal(a.marginals, b.marginals)
    np.testing.assert_array_equal(loaded.local_.C_, model.local_.C_)
    meta = json.loads(json_path.read_text())
    assert meta["format"] == "visavoid.region_mrf" and meta["classes"] == ["pole", "fence"]
    model.set_params(inference="bp")


def _edit_json(path, **changes):
    meta = json.loads(path.read_text())
    for key, value in changes.items():
        if "." in key:
            outer, inner = key.split(".")
            meta[outer][inner] = value
        else:
            meta[key] = value
    path.write_text(json.dumps(meta))


def _edit_npz(path, **arrays):
    with np.load(path) as z:
        data = dict(z)
    data.update(arrays)
    for name in [k for k, v in data.items() if v is None]:
        del data[name]
    np.savez(path, **data)


BAD_CHECKPOINTS = {
    "no json": (lambda j, n: j.unlink(), r"mrf.json not found: RegionMRF.load\(path\) reads"),
    "not json": (lambda j, n: j.write_text("{oops"), r"mrf.json is not valid JSON"),
    "foreign": (
        lambda j, n: _edit_json(j, format="visavoid.nnoa"),
        r"is not a RegionMRF checkpoint: its format is 'visavoid.nnoa'",
    ),
    "version": (
        lambda j, n: _edit_json(j, format_version=9),
        r"has format_version 9, but visavoid .* reads version 1 only",
    ),
    "bad param": (
        lambda j, n: _edit_json(j, **{"params.bands": 0}),
        r"mrf.json: The mrf model's bands must be ≥ 1\. Got 0\. Fix the file or save the model",
    ),
    "classes": (
        lambda j, n: _edit_json(j, classes=["tree", "fence"]),
        r"'classes' is \['tree', 'fence'\] but the parameters name \['pole', 'fence'\]",
    ),
    "C shape": (lambda j, n: _edit_json(j, C=[[1.0]]), r"'C' must be a 2x3 list of lists"),
    "no npz": (lambda j, n: n.unlink(), r"mrf.npz not found: the weights belong beside mrf.json"),
    "corrupt npz": (lambda j, n: n.write_bytes(b"junk"), r"mrf.npz is not a readable .npz"),
    "shape": (
        lambda j, n: _edit_npz(n, mean=np.zeros(5)),
        r"mean has shape \(5,\), but mrf.json describes \(6,\)",
    ),
    "nan": (
        lambda j, n: _edit_npz(n, intercept=np.full((2, 3), np.nan)),
        r"intercept is not all finite floats",
    ),
    "missing array": (
        lambda j, n: _edit_npz(n, scale=None),
        r"holds arrays \['coef', 'intercept', 'mean'\], expected",
    ),
    "cardinality": (
        lambda j, n: _edit_npz(n, coef=np.tile([0.1, 0.2, 0.3, 0.0, 0.0, 0.0], (2, 3, 1))),
        r"3 unique non-zero weights, more than cardinality=2",
    ),
    "budget": (
        lambda j, n: _edit_npz(n, coef=np.tile([0.1, 0.1, 0.2, 0.2, 0.0, 0.0], (2, 3, 1))),
        r"4 non-zero weights, more than max_nonzero=3",
    ),
}


@pytest.mark.parametrize("case", list(BAD_CHECKPOINTS), ids=list(BAD_CHECKPOINTS))
def test_bad_checkpoints_raise(fitted, tmp_path, case):
    model, _ = fitted
    json_path, npz_path = model.save(tmp_path / "mrf")
    damage, message = BAD_CHECKPOINTS[case]
    damage(json_path, npz_path)
    with pytest.raises(CheckpointError, match=message):
        RegionMRF.load(tmp_path / "mrf")


def test_checkpoint_errors_name_the_file(fitted, tmp_path):
    model, _ = fitted
    json_path, _ = model.save(tmp_path / "mrf")
    _edit_json(json_path, format="other")
    with pytest.raises(CheckpointError, match=re.escape(str(json_path))):
        RegionMRF.load(json_path)


def test_a_prior_for_obstacles_grows_what_the_mrf_labels_but_not_lone_cells():
    p = np.full((1, 12, 12), 0.2)
    p[0, 4:9, 4:9] = 0.45  # a weak obstacle: the local 0.5 threshold misses it
    p[0, 1, 1] = 0.45  # and a lone cell as weak
    for inference, coupling in (("bp", 0.6), ("paper", 0.1), ("spiking", 0.0)):
        plain = RegionMRF(["tree"], inference=inference, coupling=coupling)
        biased = RegionMRF(["tree"], inference=inference, coupling=coupling, prior_log_odds=1.0)
        assert not plain.smooth(p)[1].any(), inference
        labels = biased.smooth(p)[1][0]
        assert labels[5:8, 5:8].all(), inference
        if inference != "spiking":  # (its default coupling smooths less than these)
            assert not labels[1, 1], inference  # the lone cell stays out
            assert labels.sum() <= 25 + 4, inference
    with pytest.raises(ValueError, match="prior_log_odds"):
        RegionMRF(["tree"], prior_log_odds=50.0).smooth(p)


def test_models_saved_before_the_prior_load_with_none(fitted, tmp_path):
    model, X = fitted
    model.set_params(prior_log_odds=0.7)
    json_path, _ = model.save(tmp_path / "mrf")
    assert RegionMRF.load(tmp_path / "mrf").prior_log_odds == 0.7
    meta = json.loads(json_path.read_text())
    del meta["params"]["prior_log_odds"]
    json_path.write_text(json.dumps(meta))
    old = RegionMRF.load(tmp_path / "mrf")
    assert old.prior_log_odds == 0.0
    model.set_params(prior_log_odds=0.0)
    np.testing.assert_array_equal(old.predict(X[0]).labels, model.predict(X[0]).labels)


def test_the_models_are_scikit_learn_estimators_with_early_parameter_errors(fitted):
    """get_params round trip, clone (unfitted, same parameters), set_params (checked, the
    old values kept on refusal), errors at construction; for the MRF and its classifier."""
    from sklearn.base import clone
    from sklearn.exceptions import NotFittedError as SklearnNotFittedError
    from sklearn.utils.validation import check_is_fitted

    from visavoid.errors import ConfigError

    model, X = fitted
    params = model.get_params()
    assert RegionMRF(**params).get_params() == params
    for est in (model, model.local_):
        copy = clone(est)
        assert type(copy) is type(est) and copy.get_params() == est.get_params()
        check_is_fitted(est)
        with pytest.raises(SklearnNotFittedError):
            check_is_fitted(copy)
        with pytest.raises(NotFittedError, match="instance is not fitted yet"):
            copy.predict_proba(X[0])
    assert clone(model).spiking == model.spiking and clone(model).spiking is not model.spiking
    classes = ["tree"]
    assert RegionMRF(classes).classes is classes  # stored as given
    assert repr(RegionMRF(classes, coupling=0.6)) == "RegionMRF(classes=['tree'], coupling=0.6)"
    for make, match in (
        (lambda: RegionMRF(coupling=-1.0), "The mrf model's coupling must be ≥ 0"),
        (lambda: RegionMRF(bands=0), "The mrf model's bands must be ≥ 1"),
        (lambda: RegionClassifier(C=0.0), "The region classifier's C must be > 0"),
        (lambda: RegionMRF(classes=["lamp"]), "Unknown obstacle class 'lamp'"),
    ):
        with pytest.raises(ConfigError, match=match):
            make()
    before = model.get_params()
    with pytest.raises(ConfigError, match="The mrf model's neighbourhood must be one of 4 or 8"):
        model.set_params(coupling=0.1, neighbourhood=6)
    assert model.get_params() == before  # unchanged on refusal
    with pytest.raises(ConfigError, match=r"no parameter 'coupeling'\. Did you mean: 'coupling'"):
        model.set_params(coupeling=0.1)
    with pytest.raises(ConfigError, match="The region classifier's max_nonzero must be ≥ 0"):
        clone(model.local_).set_params(max_nonzero=-1)


# ------------------------------------------------------------------------ the configs
MRF_ERRORS = {
    "range": ({"epsilon": 0.6}, "The mrf model's epsilon must be ≤ 0.5. Got 0.6."),
    "range of a local parameter": ({"n_sweep": -1}, "The mrf model's n_sweep must be ≥ 0."),
    "choice": (
        {"unary": "potts"},
        "The mrf model's unary must be one of 'logit' or 'association'. Got 'potts'.",
    ),
    "kind": ({"bp_max_iter": 10.0}, "The mrf model's bp_max_iter must be a whole number."),
    "whole value: classes": (
        {"classes": ("pole", "pole")},
        "The mrf model's classes: classes must be distinct obstacle classes",
    ),
    "whole value: a config": (
        {"spiking": {"threshold": 100}},
        "The mrf model's spiking: must be a SpikingConfig or None (its defaults). Got {",
    ),
}


@pytest.mark.parametrize(("params", "message"), MRF_ERRORS.values(), ids=MRF_ERRORS)
def test_the_mrf_config_checks_construction_set_params_and_smoothing(params, message):
    """`RegionMRFConfig` checks the parameters as `get_params()` gives them: at
    construction, in `set_params` (the old values kept on refusal) and again before
    inference, one `ConfigError` in one template naming the field. (The MRF's parameters
    have no rule across fields; each is checked alone or, as `classes`, as a whole.)"""
    for check in (lambda: RegionMRF(**params), lambda: RegionMRFConfig(**params)):
        with pytest.raises(ConfigError) as e:
            check()
        assert str(e.value).startswith(message), str(e.value)
    model = RegionMRF(["pole"])
    with pytest.raises(ConfigError, match=re.escape(message)):
        model.set_params(**params)
    assert model.get_params() == RegionMRF(["pole"]).get_params()
    for name, value in params.items():
        setattr(model, name, value)
    with pytest.raises(ConfigError, match=re.escape(message)):
        model.smooth(np.full((1, 2, 2), 0.5))


def test_the_region_classifier_has_its_own_config():
    with pytest.raises(ConfigError, match=r"^The region classifier's cardinality must be ≥ 1"):
        RegionClassifier(cardinality=0)
    with pytest.raises(ConfigError, match=r"^The region classifier's class_weight must be one "):
        RegionClassifierConfig(class_weight="auto")
    assert RegionClassifier().config == RegionClassifierConfig()
    assert RegionMRF().config == RegionMRFConfig()  # the defaults agree


def test_the_mrf_config_round_trips_through_the_checkpoint_and_clone(fitted, tmp_path):
    from sklearn.base import clone

    model, _ = fitted
    config = model.config
    assert config == RegionMRFConfig(**model.get_params()) and config.bands == 3
    assert config.spiking == SpikingConfig(neighbour_weight=12)
    model.save(tmp_path / "mrf")
    loaded = RegionMRF.load(tmp_path / "mrf")
    assert loaded.config == config and loaded.get_params() == model.get_params()
    assert clone(loaded).config == config
    assert loaded.local_.config == RegionClassifierConfig(
        **{k: v for k, v in model.get_params().items() if k in RegionClassifier._get_param_names()}
    )
