"""NNOA: targets, initialisation, training, early stopping, checkpoints and error messages."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from visavoid.errors import CheckpointError, ConfigError, ConvergenceWarning, NotFittedError
from visavoid.flow.nnoa import (
    NNOA,
    NNOAConfig,
    _loss_and_grads,
    _torch_forward,
    error_histogram,
    nguyen_widrow,
    plot_error_histogram,
    within_tolerance,
)

FAST = {"max_epochs": 60}  # enough for the problems below; they are still improving


def groups_problem(n: int, seed: int, *, background: float = 0.0, recovery: bool = False):
    """1536 features; two groups of 64 carry latents a, b in [-1, 1]; heading = 12a - 6b.

    The other features are uniform noise of half-width `background` (with n < 1536, any
    noise lets the network memorise, so the learnable problems use none). With `recovery`,
    a third group carries c, and |c| > 0.6 labels a recovery turn (left for c > 0).
    """
    rng = np.random.default_rng(seed)
    a, b, c = rng.uniform(-1, 1, (3, n, 1))
    X = rng.uniform(-background, background, (n, 1536)).astype(np.float32)
    for k, latent in enumerate((a, b, c)[: 2 + recovery]):
        X[:, 64 * k : 64 * (k + 1)] = latent + rng.normal(0, 0.1, (n, 64))
    y = np.clip(np.round(12 * a[:, 0] - 6 * b[:, 0]), -15, 15)
    rec = np.where(np.abs(c[:, 0]) > 0.6, np.where(c[:, 0] > 0, 1, 2), 0) if recovery else None
    if recovery:
        y[rec != 0] = np.nan  # a recovery sample's heading is ignored
    return X, y, rec


@pytest.fixture(scope="module")
def fitted():
    X, y, _ = groups_problem(400, 0)
    with pytest.warns(ConvergenceWarning):
        return NNOA(**FAST).fit(X, y)


def test_learns_a_separable_problem_train_and_held_out(fitted):
    X, y, _ = groups_problem(400, 0)
    X_test, y_test, _ = groups_problem(200, 1)
    assert within_tolerance(y, fitted.predict(X)) >= 0.95
    assert within_tolerance(y_test, fitted.predict(X_test)) >= 0.95
    all_off_mse = float(np.mean((fitted.encode_targets(y_test) + 1) ** 2))  # outputs all -1
    test_mse = float(
        np.mean((fitted.decision_function(X_test) - fitted.encode_targets(y_test)) ** 2)
    )
    assert test_mse < 0.6 * all_off_mse
    best = fitted.history_[fitted.best_epoch_ - 1]
    assert best["train_mse"] < 0.6 * all_off_mse and best["val_within_5"] >= 0.95
    assert fitted.n_features_in_ == 1536 and fitted.W1_.shape == (1536, 8)
    assert fitted.W2_.shape == (8, 31) and fitted.W1_.dtype == np.float32


def test_gaussian_targets_peak_at_the_16th_position_and_are_symmetric():
    t = NNOA().encode_targets([0.0, 15.0, 0.5])
    assert t.shape == (3, 31) and t.dtype == np.float32
    assert t[0].argmax() == 15 and t[0, 15] == 1.0
    np.testing.assert_array_equal(t[0, :15], t[0, 16:][::-1])
    k = np.arange(31)
    np.testing.assert_allclose(t[0], 2 * np.exp(-((k - 15) ** 2) / 2) - 1, rtol=1e-6)
    assert t[1].argmax() == 30 and t[1, 30] == 1.0  # +15 °/s: the last bin
    assert t[2, 15] == t[2, 16] < 1.0  # an off-grid heading spreads over its two bins
    wide = NNOA(target_sigma_bins=2.0).encode_targets([-3.0])[0]
    np.testing.assert_allclose(wide[12 + 2], 2 * np.exp(-(2**2) / 8) - 1, rtol=1e-6)
    fine = NNOA(heading_limit_deg_s=10, heading_step_deg_s=0.5).encode_targets([1.0])
    assert fine.shape == (1, 41) and fine[0].argmax() == 22


@pytest.mark.parametrize("bad", [15.5, -16.0, np.nan])
def test_headings_out_of_range_raise(bad):
    msg = r"y holds 1 heading\(s\) outside ±15 °/s or not finite .* at index 1\); clip them"
    with pytest.raises(ValueError, match=msg):
        NNOA().encode_targets([0.0, bad])


def test_recovery_targets_and_label_checks():
    t = NNOA(recovery=True).encode_targets([3.0, np.nan, np.nan], recovery=[0, 1, 2])
    assert t.shape == (3, 33)
    assert t[0].argmax() == 18 and t[0, 31] == t[0, 32] == -1
    np.testing.assert_array_equal(t[1], [-1] * 31 + [1, -1])
    np.testing.assert_array_equal(t[2], [-1] * 32 + [1])
    with pytest.raises(ValueError, match=re.escape("use NNOA(recovery=True)")):
        NNOA().encode_targets([0.0, 0.0], recovery=[0, 1])
    with pytest.raises(ValueError, match=r"recovery must be 2 ints in \{0: none, 1: left"):
        NNOA(recovery=True).encode_targets([0.0, 0.0], recovery=[0, 3])
    with pytest.raises(ValueError, match="not finite"):  # NaN only where recovery != 0
        NNOA(recovery=True).encode_targets([np.nan], recovery=[0])


def test_nguyen_widrow_is_seeded_and_scales_each_neuron():
    for n_in, n_out in [(1536, 8), (8, 31)]:
        W, b = nguyen_widrow(n_in, n_out, np.random.default_rng(7))
        W2, b2 = nguyen_widrow(n_in, n_out, np.random.default_rng(7))
        np.testing.assert_array_equal(W, W2)
        np.testing.assert_array_equal(b, b2)
        beta = 0.7 * n_out ** (1 / n_in)
        np.testing.assert_allclose(np.linalg.norm(W, axis=0), beta, rtol=1e-12)
        assert W.shape == (n_in, n_out) and np.all(np.abs(b) <= beta)
    assert not np.array_equal(W, nguyen_widrow(8, 31, np.random.default_rng(8))[0])


@pytest.mark.filterwarnings("ignore::visavoid.errors.ConvergenceWarning")
def test_fit_is_deterministic_for_a_seed():
    X, y, _ = groups_problem(100, 3)
    fit = [NNOA(max_epochs=5, seed=s).fit(X, y) for s in (1, 1, 2)]
    np.testing.assert_array_equal(fit[0].W1_, fit[1].W1_)
    assert fit[0].history_ == fit[1].history_
    assert not np.array_equal(fit[0].W1_, fit[2].W1_)


def test_save_load_round_trip_gives_identical_outputs(fitted, tmp_path):
    json_path, npz_path = fitted.save(tmp_path / "run" / "nnoa")
    assert (json_path.name, npz_path.name) == ("nnoa.json", "nnoa.npz")
    loaded = NNOA.load(tmp_path / "run" / "nnoa.json")  # the suffix may be given
    X, _, _ = groups_problem(50, 5)
    np.testing.assert_array_equal(loaded.decision_function(X), fitted.decision_function(X))
    assert loaded.get_params() == fitted.get_params()
    assert loaded.history_ == fitted.history_ and loaded.best_epoch_ == fitted.best_epoch_
    meta = json.loads(json_path.read_text())
    assert meta["format"] == "visavoid.nnoa" and meta["format_version"] == 1


def _edit_json(path, **changes):
    meta = json.loads(path.read_text())
    meta.update(changes)
    path.write_text(json.dumps(meta))


def _rewrite_npz(path, **changes):
    with np.load(path) as z:
        arrays = dict(z)
    arrays.update(changes)
    for name in [k for k, v in arrays.items() if v is None]:
        del arrays[name]
    np.savez(path, **arrays)


BROKEN = {
    "missing json": (lambda j, n: j.unlink(), "nnoa.json not found"),
    "missing npz": (lambda j, n: n.unlink(), "nnoa.npz not found: the weights belong beside"),
    "json garbage": (lambda j, n: j.write_text("{oops"), "nnoa.json is not valid JSON"),
    "foreign format": (
        lambda j, n: _edit_json(j, format="visavoid.cnn"),
        "nnoa.json is not an NNOA checkpoint: its format is 'visavoid.cnn'",
    ),
    "newer version": (
        lambda j, n: _edit_json(j, format_version=2),
        "nnoa.json has format_version 2, but visavoid",
    ),
    "bad parameter": (
        lambda j, n: _edit_json(j, params={**json.loads(j.read_text())["params"], "n_hidden": 0}),
        "nnoa.json: The nnoa model's n_hidden must be ≥ 1. Got 0. Fix the file",
    ),
    "unknown parameter": (
        lambda j, n: _edit_json(j, params={**json.loads(j.read_text())["params"], "lr": 1}),
        "nnoa.json: 'params' must hold exactly",
    ),
    "npz garbage": (lambda j, n: n.write_bytes(b"not a zip"), "nnoa.npz is not a readable .npz"),
    "pickled array": (
        lambda j, n: _rewrite_npz(n, W1=np.array([{"evil": 1}], dtype=object)),
        r"nnoa.npz is not a readable .npz of plain arrays \(Object arrays cannot be loaded",
    ),
    "missing array": (lambda j, n: _rewrite_npz(n, b2=None), r"nnoa.npz holds arrays \['W1'"),
    "wrong shape": (
        lambda j, n: _rewrite_npz(n, W1=np.zeros((768, 8), np.float32)),
        r"nnoa.npz: W1 has shape \(768, 8\), but nnoa.json describes \(1536, 8\)",
    ),
    "non-finite": (
        lambda j, n: _rewrite_npz(n, b1=np.full(8, np.nan, np.float32)),
        "nnoa.npz: b1 is not all finite floats",
    ),
}


@pytest.mark.parametrize("case", BROKEN, ids=list(BROKEN))
def test_broken_checkpoints_raise_naming_the_file(fitted, tmp_path, case):
    json_path, npz_path = fitted.save(tmp_path / "nnoa")
    breaker, message = BROKEN[case]
    breaker(json_path, npz_path)
    with pytest.raises(CheckpointError, match=message):
        NNOA.load(tmp_path / "nnoa")


def test_use_before_fit_raises_not_fitted(tmp_path):
    model = NNOA()
    msg = re.escape("This NNOA instance is not fitted yet. Call 'fit' first.")
    for call in (model.predict, model.decision_function, model.predict_action):
        with pytest.raises(NotFittedError, match=msg):
            call(np.zeros((1, 1536)))
    with pytest.raises(NotFittedError, match=msg):
        model.save(tmp_path / "m")


def test_bad_inputs_raise_the_data_templates(fitted):
    with pytest.raises(
        ValueError,
        match=re.escape("X has 768 features, but NNOA is expecting 1536 features as input."),
    ):
        fitted.predict(np.zeros((2, 768)))
    with pytest.raises(ValueError, match=r"Expected a 2-D array X .* got shape \(1536,\)"):
        fitted.predict(np.zeros(1536))
    X = np.zeros((3, 1536))
    X[2, 5] = np.inf
    with pytest.raises(ValueError, match=r"X holds NaN or infinity \(first at row 2, column 5\)"):
        fitted.predict(X)
    with pytest.raises(ValueError, match=r"y must have shape \(3,\), got \(2,\)"):
        NNOA().fit(np.zeros((3, 4)), [0.0, 1.0])
    with pytest.raises(ValueError, match="X has 1 sample; NNOA needs at least 2"):
        NNOA().fit(np.zeros((1, 4)), [0.0])


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"n_hidden": 0}, "The nnoa model's n_hidden must be ≥ 1. Got 0."),
        ({"max_epochs": 2.5}, "The nnoa model's max_epochs must be a whole number. Got 2.5."),
        ({"val_fraction": 0.7}, "The nnoa model's val_fraction must be ≤ 0.5. Got 0.7."),
        ({"target_sigma_bins": 0}, "The nnoa model's target_sigma_bins must be > 0. Got 0."),
        ({"recovery": 1}, "The nnoa model's recovery must be true or false. Got 1."),
        (
            {"init": "xavier"},
            "The nnoa model's init must be one of 'nguyen-widrow' or 'uniform'. Got 'xavier'.",
        ),
        ({"dtype": "float16"}, "The nnoa model's dtype must be one of 'float32' or 'float64'"),
        (
            {"rprop_etas": (1.2, 0.5)},
            "The nnoa model's rprop_etas: (decrease, increase) must hold "
            "0 < decrease < 1 < increase. Got (1.2, 0.5).",
        ),
        (
            {"rprop_step_sizes": (1.0, 1.0)},
            "The nnoa model's rprop_step_sizes: (min, max) must hold 0 <= min < max.",
        ),
        (
            {"heading_step_deg_s": 0.7},
            "The nnoa model: heading_step_deg_s must divide heading_limit_deg_s, so that the "
            "bins hold 0 °/s and both limits. Got 0.7 and 15.0.",
        ),
        ({"device": 0}, "The nnoa model's device must be text. Got 0."),
    ],
)
def test_bad_hyperparameters_raise_the_parameter_template(params, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        NNOA(**params).fit(np.zeros((4, 3)), np.zeros(4))


def test_early_stopping_keeps_the_best_validation_weights():
    X, y, _ = groups_problem(300, 0, background=0.05)  # noise to memorise: overfits early
    X_val, y_val, _ = groups_problem(100, 1, background=0.05)
    model = NNOA(max_epochs=300, patience=10).fit(X, y, validation_data=(X_val, y_val))
    val_mse = [h["val_mse"] for h in model.history_]
    assert model.best_epoch_ < len(model.history_) == model.best_epoch_ + 10
    assert model.best_epoch_ == 1 + int(np.argmin(val_mse))
    targets = model.encode_targets(y_val)
    restored = float(np.mean((model.decision_function(X_val) - targets) ** 2))
    np.testing.assert_allclose(restored, min(val_mse), rtol=1e-5)


def test_convergence_warning_at_max_epochs():
    X, y, _ = groups_problem(100, 0)
    with pytest.warns(ConvergenceWarning, match=r"reached max_epochs=3 .* Raise max_epochs"):
        model = NNOA(max_epochs=3).fit(X, y)
    assert len(model.history_) == 3


@pytest.mark.filterwarnings("ignore::visavoid.errors.ConvergenceWarning")
def test_recovery_variant_learns_recovery_labels():
    X, y, rec = groups_problem(800, 0, recovery=True)
    model = NNOA(recovery=True, max_epochs=150).fit(X, y, recovery=rec)
    assert model.decision_function(X[:2]).shape == (2, 33) and model.n_outputs_ == 33
    X_test, y_test, rec_test = groups_problem(200, 1, recovery=True)
    heading, rec_pred = model.predict_action(X_test)
    assert np.mean(rec_pred == rec_test) >= 0.9
    steer = (rec_test == 0) & (rec_pred == 0)
    assert within_tolerance(y_test[steer], heading[steer]) >= 0.9
    np.testing.assert_array_equal(model.predict(X_test), heading)
    assert model.history_[model.best_epoch_ - 1]["val_within_5"] >= 0.8


def test_numpy_forward_equals_torch_forward(fitted):
    import torch

    X, _, _ = groups_problem(64, 9)
    params = [torch.from_numpy(getattr(fitted, n + "_")) for n in ("W1", "b1", "W2", "b2")]
    expected = _torch_forward(params, torch.from_numpy(X))[1].numpy()
    np.testing.assert_allclose(fitted.decision_function(X), expected, rtol=1e-5, atol=5e-6)


def test_hand_written_gradients_equal_autograd():
    import torch

    gen = torch.Generator().manual_seed(0)
    X, T = torch.randn(50, 20, generator=gen), torch.rand(50, 7, generator=gen) * 2 - 1
    shapes = [(20, 4), (4,), (4, 7), (7,)]
    params = [torch.randn(s, generator=gen, dtype=torch.float64) for s in shapes]
    X, T = X.double(), T.double()
    _, mse = _loss_and_grads(params, X, T)
    leaves = [p.clone().requires_grad_() for p in params]
    loss = (_torch_forward(leaves, X)[1] - T).square().mean()
    loss.backward()
    assert mse == pytest.approx(loss.item(), rel=1e-12)
    for p, leaf in zip(params, leaves, strict=True):
        np.testing.assert_allclose(p.grad.numpy(), leaf.grad.numpy(), rtol=1e-10, atol=1e-14)


def test_loaded_model_predicts_without_importing_torch(fitted, tmp_path):
    fitted.save(tmp_path / "nnoa")
    code = (
        "import sys, numpy as np; from visavoid.flow.nnoa import NNOA; "
        f"m = NNOA.load({str(tmp_path / 'nnoa')!r}); h, r = m.predict_action(np.zeros((1, 1536))); "
        "print('torch' in sys.modules, r.tolist())"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "[0]"]


def test_metrics_and_error_histogram_plot(tmp_path):
    y_true, y_pred = np.array([0, 0, 5, -15]), np.array([0, 1, 3, 4])
    assert within_tolerance(y_true, y_pred) == 0.75
    assert within_tolerance(y_true, y_pred, tol_deg_s=1) == 0.5
    counts, edges = error_histogram(y_true, y_pred)
    assert counts.sum() == 4 and edges[0] == -19.5 and edges[-1] == 19.5
    assert counts[np.searchsorted(edges, 0) - 1] == 1  # the bin centred on 0
    with pytest.raises(ValueError, match="must be 1-D, non-empty and of one shape"):
        within_tolerance([1, 2], [1])
    png = plot_error_histogram(
        tmp_path / "fig" / "errors.png", {"train": (y_true, y_pred), "test": (y_true, y_true)}
    )
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_standardisation_is_folded_into_the_first_layer():
    rng = np.random.default_rng(3)
    n = 600
    X = rng.normal(0.0, 1.0, (n, 60)).astype(np.float32)
    X[:, 30:] = 1.5 + 3.0 * X[:, 30:]  # offset, widely spread features, as polar flow has
    y = np.clip(np.round(6 * (X[:, 30] - 1.5) / 3.0), -15, 15)
    model = NNOA(max_epochs=150, seed=1).fit(X, y)
    assert within_tolerance(y, model.predict(X)) > 0.9
    # the model takes raw features: the fold reproduces the standardised network exactly
    mean, scale = X[:510].mean(0, dtype=np.float64), X[:510].std(0, dtype=np.float64)
    W1 = model.W1_.astype(np.float64) * scale[:, None]
    b1 = model.b1_ + mean @ model.W1_.astype(np.float64)
    Z = (X - mean) / scale
    expected = np.tanh(np.tanh(Z @ W1 + b1) @ model.W2_ + model.b2_)
    np.testing.assert_allclose(model.decision_function(X), expected, atol=2e-4)
    with pytest.raises(ValueError, match="The nnoa model's standardize must be true or false"):
        NNOA(standardize="yes").fit(X, y)


@pytest.mark.filterwarnings("ignore::visavoid.errors.ConvergenceWarning")
def test_sample_weights_of_one_change_nothing_and_weighting_lifts_a_rare_class():
    X, y, rec = groups_problem(800, 0, recovery=True)
    rare = rec.copy()
    rare[rare != 0] = np.where(np.arange((rare != 0).sum()) % 6 == 0, rare[rare != 0], 0)
    y = np.where(rare == 0, np.nan_to_num(y), np.nan)  # rare recovery: about 1 in 15 samples
    plain = NNOA(recovery=True, max_epochs=40).fit(X, y, recovery=rare)
    ones = NNOA(recovery=True, max_epochs=40).fit(X, y, recovery=rare, sample_weight=np.ones(800))
    np.testing.assert_array_equal(plain.W1_, ones.W1_)
    w = np.where(rare > 0, 10.0, 1.0)
    weighted = NNOA(recovery=True, max_epochs=40).fit(X, y, recovery=rare, sample_weight=w)

    def recall(model):
        return float(np.mean(model.predict_action(X)[1][rare > 0] == rare[rare > 0]))

    assert recall(weighted) > recall(plain) + 0.2
    with pytest.raises(ValueError, match=r"sample_weight must be 800 finite non-negative"):
        NNOA().fit(X, np.nan_to_num(y), sample_weight=-np.ones(800))
    with pytest.raises(ValueError, match=r"got shape \(3,\)"):
        NNOA().fit(X, np.nan_to_num(y), sample_weight=np.ones(3))


def test_weighted_gradients_equal_autograd():
    import torch

    gen = torch.Generator().manual_seed(1)
    X, T = torch.randn(30, 10, generator=gen).double(), torch.rand(30, 5, generator=gen).double()
    w = torch.rand(30, 1, generator=gen).double() * 3
    params = [
        torch.randn(s, generator=gen, dtype=torch.float64) for s in [(10, 3), (3,), (3, 5), (5,)]
    ]
    _, mse = _loss_and_grads(params, X, T, w)
    leaves = [p.clone().requires_grad_() for p in params]
    loss = ((_torch_forward(leaves, X)[1] - T).square() * w).mean()
    loss.backward()
    assert mse == pytest.approx(loss.item(), rel=1e-12)
    for p, leaf in zip(params, leaves, strict=True):
        np.testing.assert_allclose(p.grad.numpy(), leaf.grad.numpy(), rtol=1e-10, atol=1e-14)


def test_nnoa_is_a_scikit_learn_regressor_with_early_parameter_errors(fitted):
    """get_params round trip, clone (unfitted, same parameters, stored as given), set_params
    (checked, the old values kept on refusal), errors at construction, the repr, R²."""
    from sklearn.base import clone, is_regressor
    from sklearn.exceptions import NotFittedError as SklearnNotFittedError
    from sklearn.utils.validation import check_is_fitted

    from visavoid.errors import ConfigError

    params = fitted.get_params()
    assert NNOA(**params).get_params() == params and params["max_epochs"] == 60
    etas = [0.4, 1.3]  # a list, stored as given (sklearn's clone checks identity)
    model = NNOA(n_hidden=4, rprop_etas=etas)
    assert model.rprop_etas is etas
    copy = clone(fitted)
    assert copy.get_params() == params and not hasattr(copy, "W1_")
    check_is_fitted(fitted)
    with pytest.raises(SklearnNotFittedError):
        check_is_fitted(copy)
    with pytest.raises(NotFittedError, match="This NNOA instance is not fitted yet"):
        copy.predict(np.zeros((1, 1536)))
    assert clone(model).rprop_etas == etas and repr(model) == (
        "NNOA(n_hidden=4, rprop_etas=[0.4, 1.3])"
    )
    with pytest.raises(ConfigError, match=r"The nnoa model's n_hidden must be ≥ 1\. Got 0\."):
        NNOA(n_hidden=0)
    with pytest.raises(ConfigError, match=r"The nnoa model's init must be .* Got 'xavier'\."):
        model.set_params(n_hidden=6, init="xavier")
    assert model.n_hidden == 4 and model.init == "nguyen-widrow"  # unchanged on refusal
    with pytest.raises(ConfigError, match=r"NNOA has no parameter 'n_hiden'\. Did you mean"):
        model.set_params(n_hiden=6)
    assert model.set_params(n_hidden=6) is model and model.n_hidden == 6
    assert is_regressor(fitted)
    X, y, _ = groups_problem(200, 1)
    assert fitted.score(X, y) > 0.9  # R² of the headings


# ------------------------------------------------------------------------ the config
NNOA_ERRORS = {
    "range": ({"patience": 0}, "The nnoa model's patience must be ≥ 1. Got 0."),
    "choice": ({"dtype": "half"}, "The nnoa model's dtype must be one of 'float32' or 'float64'."),
    "kind": ({"n_hidden": "8"}, "The nnoa model's n_hidden must be a whole number. Got '8'."),
    "pair": (
        {"rprop_step_sizes": (-1, 2)},
        "The nnoa model's rprop_step_sizes: (min, max) must hold 0 <= min < max. Got (-1.0, 2.0).",
    ),
    "cross-field": (
        {"heading_limit_deg_s": 10, "heading_step_deg_s": 3},
        "The nnoa model: heading_step_deg_s must divide heading_limit_deg_s",
    ),
}


@pytest.mark.parametrize(("params", "message"), NNOA_ERRORS.values(), ids=NNOA_ERRORS)
def test_the_nnoa_config_checks_construction_set_params_and_fit(params, message):
    """`NNOAConfig` checks the parameters as `get_params()` gives them: at construction, in
    `set_params` (which keeps the old values on refusal) and in `fit` (attributes assigned
    directly), one `ConfigError` in one template naming the field."""
    for check in (
        lambda: NNOA(**params),
        lambda: NNOAConfig(**params),
        lambda: NNOA().set_params(**params),
    ):
        with pytest.raises(ConfigError) as e:
            check()
        assert str(e.value).startswith(message), str(e.value)
    model = NNOA()
    with pytest.raises(ConfigError, match="The nnoa model"):
        model.set_params(**params)
    assert model.get_params() == NNOA().get_params()
    for name, value in params.items():
        setattr(model, name, value)
    with pytest.raises(ConfigError, match=re.escape(message)):
        model.fit(np.zeros((4, 3)), np.zeros(4))


def test_the_nnoa_config_round_trips_through_the_checkpoint_and_clone(fitted, tmp_path):
    from sklearn.base import clone

    assert fitted.config == NNOAConfig(**fitted.get_params()) and fitted.config.max_epochs == 60
    fitted.save(tmp_path / "nnoa")
    loaded = NNOA.load(tmp_path / "nnoa")
    assert loaded.get_params() == fitted.get_params() and loaded.config == fitted.config
    assert clone(loaded).config == fitted.config
    assert NNOA().config == NNOAConfig()  # the defaults agree
