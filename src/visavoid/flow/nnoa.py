"""NNOA: the optical-flow obstacle-avoidance network (optical-flow paper, Sections 4-6).

A 1536-8-31 fully connected network, tanh in every neuron, trained full-batch with RPROP
against Gaussian-smoothed one-hot heading targets. The input is one optical-flow field as a
vector (the paper: 64x12 flow vectors in polar coordinates, 1536 values); the 31 outputs are
heading rates -15..+15 °/s at 1 °/s, and the chosen heading is the most active one.

Label and target encoding:
    `y` holds headings in °/s (float, within ±`heading_limit_deg_s`; off-grid values are
    allowed). Output k stands for `-heading_limit_deg_s + k * heading_step_deg_s` °/s, so
    0 °/s is index 15 (the paper's "16th array position"). The target of a heading h is a
    Gaussian over the bin indices centred on h's (possibly fractional) index c, with peak 1
    and standard deviation `target_sigma_bins`, rescaled to the tanh range:
    `t_k = 2 * exp(-(k - c)**2 / (2 * sigma**2)) - 1`, so the chosen bin aims at +1 and far
    bins at -1 (FANN's symmetric-tanh convention).

    With `recovery=True` two outputs follow the heading bins: "recovery turn left" and
    "recovery turn right" (the stop-and-turn the paper's robot needs when no heading is safe).
    Labels then come as an extra int array `recovery` of {0: none, 1: left, 2: right}. A
    recovery sample targets +1 on its recovery output and -1 on every other output; its
    heading `y` is ignored (it may be NaN). `predict_action` picks recovery when a recovery
    output beats every heading output.

Checkpoints (`NNOA.save(path)`): two files beside each other, `path.json` (format name
"visavoid.nnoa", format_version, visavoid version, hyperparameters, feature count, best
epoch, training history) and `path.npz` (float arrays `W1` (n_features, n_hidden), `b1`,
`W2` (n_hidden, n_outputs), `b2`). `NNOA.load` reads them without pickle and checks every
field, raising `CheckpointError` that names the file and the fix.

Prediction is plain NumPy (no torch import): one 1536-8-31 forward pass takes tens of
microseconds, cheap enough for every control step. Only `fit` imports torch.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, StrictBool, StrictFloat, StrictInt, StrictStr, field_validator
from sklearn.base import RegressorMixin

import visavoid
from visavoid.core.checkpoint import (
    checkpoint_paths,
    read_json,
    read_npz,
    write_checkpoint,
)
from visavoid.core.config import config
from visavoid.core.estimator import CheckedEstimator
from visavoid.errors import CheckpointError, ConvergenceWarning, NotFittedError

FORMAT = "visavoid.nnoa"
FORMAT_VERSION = 1  # the version this code writes and the only one it reads
TOLERANCE_DEG_S = 5.0  # the paper's accuracy band: chosen heading within ±5 °/s
_ARRAYS = ("W1", "b1", "W2", "b2")


def nguyen_widrow(n_in: int, n_out: int, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """Nguyen–Widrow initialisation of one tanh layer (Nguyen and Widrow, 1990).

    Each neuron's weight vector is drawn uniformly in [-1, 1]^n_in, then scaled to the norm
    `beta = 0.7 * n_out ** (1 / n_in)`; biases are uniform in [-beta, beta]. The method
    assumes inputs roughly in [-1, 1].

    Args:
        n_in: inputs of the layer (fan-in).
        n_out: neurons of the layer.
        rng: the random generator to draw from.

    Returns:
        W: (n_in, n_out) float64 weights, one column per neuron, each of norm `beta`.
        b: (n_out,) float64 biases.

    >>> W, b = nguyen_widrow(1536, 8, np.random.default_rng(0))
    >>> np.round(np.linalg.norm(W, axis=0), 4)
    array([0.7009, 0.7009, 0.7009, 0.7009, 0.7009, 0.7009, 0.7009, 0.7009])
    """
    beta = 0.7 * n_out ** (1.0 / n_in)
    W = rng.uniform(-1.0, 1.0, (n_in, n_out))
    W *= beta / np.linalg.norm(W, axis=0)
    return W, rng.uniform(-beta, beta, n_out)


def within_tolerance(y_true, y_pred, tol_deg_s: float = TOLERANCE_DEG_S) -> float:
    """Fraction of headings predicted within ±`tol_deg_s` (the paper: 71.5 % train, 79.6 % test).

    Args:
        y_true: (n,) true headings, °/s.
        y_pred: (n,) predicted headings, °/s.
        tol_deg_s: the accepted absolute error, °/s.

    >>> within_tolerance([0, 10, -3], [4, 2, -3])
    0.6666666666666666
    """
    err = _errors(y_true, y_pred)
    return float(np.mean(np.abs(err) <= tol_deg_s + 1e-6))


def error_histogram(y_true, y_pred, bins=None) -> tuple[np.ndarray, np.ndarray]:
    """Histogram of heading errors `y_pred - y_true` (the paper's Figure 5).

    Args:
        y_true: (n,) true headings, °/s.
        y_pred: (n,) predicted headings, °/s.
        bins: bin edges, °/s, as for `np.histogram`; by default 1 °/s wide bins centred on
            whole errors, covering the largest error.

    Returns:
        counts: (n_bins,) int samples per bin.
        edges: (n_bins + 1,) bin edges, °/s.

    >>> counts, edges = error_histogram([0, 0, 5], [0, 1, 3])
    >>> dict(zip((edges[:-1] + 0.5).tolist(), counts.tolist()))
    {-2.0: 1, -1.0: 0, 0.0: 1, 1.0: 1, 2.0: 0}
    """
    err = _errors(y_true, y_pred)
    if bins is None:
        bins = _unit_edges(np.abs(err).max())
    return np.histogram(err, bins=bins)


def plot_error_histogram(path, sets: Mapping[str, tuple], *, bins=None) -> Path:
    """Write the paper's Figure 5 as a PNG: percent of samples per heading error, per set.

    Args:
        path: the PNG file to write; missing folders are made.
        sets: label -> (y_true, y_pred), °/s, e.g. {"train": (y, p), "test": (y2, p2)}.
        bins: bin edges, °/s; by default 1 °/s bins covering the largest error of any set.

    Returns:
        The path written.
    """
    from matplotlib.figure import Figure

    if bins is None:
        bins = _unit_edges(max(np.abs(_errors(*pair)).max() for pair in sets.values()))
    fig = Figure(figsize=(7, 4), dpi=110)
    ax = fig.add_subplot()
    for label, (y_true, y_pred) in sets.items():
        counts, edges = error_histogram(y_true, y_pred, bins)
        centres = (edges[:-1] + edges[1:]) / 2
        ax.plot(centres, 100 * counts / counts.sum(), "o-", ms=3, label=label)
    ax.set_xlabel("heading error (°/s)")
    ax.set_ylabel("samples (%)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path


_Pair = tuple[StrictFloat, StrictFloat]


@config("the nnoa model")
class NNOAConfig:
    """The hyperparameters of `NNOA` (see its Args), each with its constraint; `NNOA`
    builds one from `get_params()` to check them (`NNOA(...).config`).

    >>> NNOAConfig(val_fraction=0.7)
    Traceback (most recent call last):
    ...
    visavoid.errors.ConfigError: The nnoa model's val_fraction must be ≤ 0.5. Got 0.7.
    """

    n_hidden: Annotated[StrictInt, Field(ge=1)] = 8
    heading_limit_deg_s: Annotated[StrictFloat, Field(gt=0)] = 15
    heading_step_deg_s: Annotated[StrictFloat, Field(gt=0)] = 1
    target_sigma_bins: Annotated[StrictFloat, Field(gt=0)] = 1.0
    recovery: StrictBool = False
    max_epochs: Annotated[StrictInt, Field(ge=1)] = 300
    patience: Annotated[StrictInt, Field(ge=1)] = 30
    val_fraction: Annotated[StrictFloat, Field(gt=0, le=0.5)] = 0.15
    rprop_etas: _Pair = (0.5, 1.2)  # (decrease, increase): 0 < decrease < 1 < increase
    rprop_step_sizes: _Pair = (1e-6, 50.0)  # (min, max): 0 <= min < max
    rprop_step_init: Annotated[StrictFloat, Field(gt=0)] = 0.01
    init: Literal["nguyen-widrow", "uniform"] = "nguyen-widrow"
    seed: Annotated[StrictInt, Field(ge=0)] = 0
    dtype: Literal["float32", "float64"] = "float32"
    device: StrictStr = "cpu"  # a torch device: "cpu", "cuda", "cuda:1"
    standardize: StrictBool = True

    @field_validator("rprop_etas")
    @classmethod
    def _etas(cls, value):
        if not 0 < value[0] < 1 < value[1]:
            raise ValueError(
                f"(decrease, increase) must hold 0 < decrease < 1 < increase. Got {value}."
            )
        return value

    @field_validator("rprop_step_sizes")
    @classmethod
    def _step_sizes(cls, value):
        if not 0 <= value[0] < value[1]:
            raise ValueError(f"(min, max) must hold 0 <= min < max. Got {value}.")
        return value

    def __post_init__(self):
        steps = self.heading_limit_deg_s / self.heading_step_deg_s
        if abs(steps - round(steps)) > 1e-9:
            raise ValueError(
                f"heading_step_deg_s must divide heading_limit_deg_s, so that the bins hold "
                f"0 °/s and both limits. Got {self.heading_step_deg_s!r} and "
                f"{self.heading_limit_deg_s!r}."
            )


class NNOA(RegressorMixin, CheckedEstimator):
    """The paper's heading network: optical flow (n, 1536) -> heading rate, °/s.

    A scikit-learn regressor (`get_params`, `set_params`, `clone`, `score` as R² of the
    headings): the parameters are stored as given and checked at once, by `__init__` and
    `set_params` (`ConfigError`), and again by `fit`, through its typed config
    (`NNOAConfig`, `self.config`).

    Args:
        n_hidden: hidden tanh neurons (the paper: 8).
        heading_limit_deg_s: largest heading rate, °/s; outputs span ±this.
        heading_step_deg_s: spacing of the heading outputs, °/s; must divide the limit.
        target_sigma_bins: standard deviation of the Gaussian that smooths the one-hot
            target, in bins (the paper only says "Gaussian filter"; 1.0 is our choice).
        recovery: add two outputs, recovery turn left / right (see the module docstring).
        max_epochs: RPROP epochs at most (one epoch = one full-batch step).
        patience: stop after this many epochs without a lower validation MSE; the weights of
            the best validation epoch are kept.
        val_fraction: share of samples held out for early stopping, taken from the end of
            `X` (like Keras's `validation_split`: with episode-ordered data the validation
            frames do not interleave with training frames). Ignored with `validation_data`.
        rprop_etas: (decrease, increase) factors of the RPROP step sizes.
        rprop_step_sizes: (min, max) RPROP step size.
        rprop_step_init: initial RPROP step size of every weight.
        init: "nguyen-widrow" (`nguyen_widrow` on both layers, the paper's choice) or
            "uniform" (every weight and bias uniform in ±0.1, FANN's default).
        seed: seed of the weight initialisation (training itself is deterministic).
        dtype: "float32" or "float64", for training and prediction.
        device: torch device for training, e.g. "cpu" or "cuda"; prediction is NumPy.
        standardize: train on features scaled to zero mean and unit variance (statistics of
            the training part); the scaling is folded into `W1_` and `b1_` afterwards, so
            the fitted model takes raw features. Without it, polar flow features (magnitudes
            around 1.5 px, directions in ±pi) saturate the tanh units and the network learns
            to answer 0 °/s: 46 % within ±5 °/s on collected samples, against 94 % with it.

    Attributes:
        n_features_in_: features seen by `fit`.
        n_outputs_: heading bins, plus 2 with `recovery`.
        headings_deg_s_: (n_bins,) heading of each heading output, °/s.
        W1_: (n_features_in_, n_hidden) input-to-hidden weights; `b1_`: (n_hidden,) biases.
        W2_: (n_hidden, n_outputs_) hidden-to-output weights; `b2_`: (n_outputs_,) biases.
        history_: one dict per epoch: `epoch` (1-based), `train_mse` (measured during the
            epoch, before its update, as FANN reports it), `val_mse` (after the update),
            `train_within_5`, `val_within_5` (share of samples whose action is right: a
            heading within ±5 °/s, or the right recovery turn).
        best_epoch_: the epoch (1-based) whose weights were kept: lowest `val_mse`.

    >>> rng = np.random.default_rng(0)
    >>> X = rng.uniform(-1, 1, (1000, 40)).astype(np.float32)  # 1000 small flow fields
    >>> turn = 30 * X[:, :4].mean(axis=1) + rng.normal(0, 1, 1000)  # noisy expert, °/s
    >>> y = np.clip(np.round(turn), -15, 15)
    >>> model = NNOA().fit(X[:800], y[:800])  # early stopping on the last 15 %
    >>> model.decision_function(X[:2]).shape
    (2, 31)
    >>> within_tolerance(y[800:], model.predict(X[800:])) > 0.9
    True
    """

    config_class = NNOAConfig

    def __init__(
        self,
        n_hidden: int = 8,
        heading_limit_deg_s: float = 15,
        heading_step_deg_s: float = 1,
        target_sigma_bins: float = 1.0,
        recovery: bool = False,
        max_epochs: int = 300,
        patience: int = 30,
        val_fraction: float = 0.15,
        rprop_etas: tuple[float, float] = (0.5, 1.2),
        rprop_step_sizes: tuple[float, float] = (1e-6, 50.0),
        rprop_step_init: float = 0.01,
        init: str = "nguyen-widrow",
        seed: int = 0,
        dtype: str = "float32",
        device: str = "cpu",
        standardize: bool = True,
    ):
        self.n_hidden = n_hidden
        self.heading_limit_deg_s = heading_limit_deg_s
        self.heading_step_deg_s = heading_step_deg_s
        self.target_sigma_bins = target_sigma_bins
        self.recovery = recovery
        self.max_epochs = max_epochs
        self.patience = patience
        self.val_fraction = val_fraction
        self.rprop_etas = rprop_etas
        self.rprop_step_sizes = rprop_step_sizes
        self.rprop_step_init = rprop_step_init
        self.init = init
        self.seed = seed
        self.dtype = dtype
        self.device = device
        self.standardize = standardize
        self._validate_params()

    def __sklearn_is_fitted__(self) -> bool:
        return hasattr(self, "W1_")

    def encode_targets(self, y, recovery=None) -> np.ndarray:
        """Training targets of headings `y` (and `recovery` labels), as the module docstring says.

        Args:
            y: (n,) headings, °/s, within ±`heading_limit_deg_s`; ignored (may be NaN) where
                `recovery` is not 0.
            recovery: (n,) int in {0: none, 1: left, 2: right}, or None (all 0). Nonzero
                values need `recovery=True`.

        Returns:
            (n, n_outputs) targets in [-1, 1], in the model's dtype.

        Raises:
            ValueError: a hyperparameter or label is invalid.

        >>> t = NNOA().encode_targets([0.0])
        >>> t.shape, int(t.argmax()), t[0, 13:18].astype(float).round(3).tolist()
        ((1, 31), 15, [-0.729, 0.213, 1.0, 0.213, -0.729])
        """
        self._validate_params()
        return self._targets(*self._check_labels(y, recovery))

    def fit(self, X, y, *, recovery=None, sample_weight=None, validation_data=None) -> NNOA:
        """Train with full-batch RPROP on the MSE to `encode_targets(y, recovery)`.

        Args:
            X: (n, n_features) optical-flow vectors, finite (roughly in [-1, 1] per feature
                for Nguyen–Widrow to fit).
            y: (n,) headings, °/s.
            recovery: (n,) recovery labels {0, 1, 2}, or None.
            sample_weight: (n,) non-negative weight of each sample in the MSE (scaled to a
                mean of 1), e.g. to let rare recovery samples count; None: all equal. The
                default validation part is weighted alike; `validation_data` is not.
            validation_data: (X_val, y_val) or (X_val, y_val, recovery_val) for early
                stopping; by default the last `val_fraction` of the samples.

        Returns:
            self, fitted.

        Raises:
            ValueError: a hyperparameter, input or label is invalid.

        Warns:
            ConvergenceWarning: `max_epochs` was reached before early stopping.
        """
        self._validate_params()
        X, T, y, rec = self._check_data(X, y, recovery, n_features=None)
        w = self._check_weights(sample_weight, len(X))
        if validation_data is None:
            cut = len(X) - max(1, round(self.val_fraction * len(X)))
            if cut < 1:
                raise ValueError(
                    f"X has {len(X)} sample; NNOA needs at least 2 (to train on and to "
                    "validate on), or validation_data."
                )
            train = X[:cut], T[:cut], y[:cut], rec[:cut], w[:cut]
            val = X[cut:], T[cut:], y[cut:], rec[cut:], w[cut:]
        else:
            X_val, y_val, *rec_val = validation_data
            train = X, T, y, rec, w
            rec_val = rec_val[0] if rec_val else None
            val = self._check_data(X_val, y_val, rec_val, n_features=X.shape[1])
            val = (*val, np.ones(len(val[0]), self.dtype))
        self.n_features_in_ = X.shape[1]
        self.headings_deg_s_ = self._headings()
        self.n_outputs_ = T.shape[1]
        if not self.standardize:
            self._train(train, val)
            return self
        mean = train[0].mean(axis=0, dtype=np.float64)
        scale = train[0].std(axis=0, dtype=np.float64)
        scale[scale < 1e-8] = 1.0  # constant features stay as they are

        def scaled(part):
            return ((part[0] - mean) / scale).astype(part[0].dtype), *part[1:]

        self._train(scaled(train), scaled(val))
        # fold the scaling into the first layer: tanh(((x - m) / s) W1 + b1) = tanh(x W1' + b1')
        W1 = self.W1_.astype(np.float64) / scale[:, None]
        self.b1_ = (self.b1_ - mean @ W1).astype(self.W1_.dtype)
        self.W1_ = W1.astype(self.b1_.dtype)
        return self

    def decision_function(self, X) -> np.ndarray:
        """Raw tanh outputs, (n, n_outputs_) in [-1, 1]: heading bins, then recovery left/right.

        Args:
            X: (n, n_features_in_) optical-flow vectors.
        """
        self._check_fitted()
        X = self._check_X(X, n_features=self.n_features_in_)
        return np.tanh(np.tanh(X @ self.W1_ + self.b1_) @ self.W2_ + self.b2_)

    def predict(self, X) -> np.ndarray:
        """Chosen heading, (n,) °/s: the most active heading output (recovery outputs aside)."""
        return self._actions(self.decision_function(X))[0]

    def predict_action(self, X) -> tuple[np.ndarray, np.ndarray]:
        """Chosen action: `(heading_deg_s (n,) float, recovery (n,) int in {0, 1, 2})`.

        `recovery` is 1 (turn left) or 2 (turn right) where that output beats every heading
        output, else 0; it is always 0 without `recovery=True`. `heading_deg_s` is `predict`.
        """
        return self._actions(self.decision_function(X))

    def save(self, path) -> tuple[Path, Path]:
        """Write `path.json` and `path.npz` (a `.json` or `.npz` suffix on `path` is dropped).

        Returns:
            The JSON and NPZ paths written.
        """
        self._check_fitted()
        json_path, npz_path = checkpoint_paths(path)
        meta = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "visavoid_version": visavoid.__version__,
            "params": self.get_params(),
            "n_features_in": self.n_features_in_,
            "best_epoch": self.best_epoch_,
            "history": self.history_,
        }
        arrays = {name: getattr(self, name + "_") for name in _ARRAYS}
        write_checkpoint(json_path, npz_path, meta, arrays)
        return json_path, npz_path

    @classmethod
    def load(cls, path) -> NNOA:
        """Read a model written by `save(path)`; no pickle is involved.

        Raises:
            CheckpointError: a file is missing, corrupt, foreign, of another format version,
                or its contents disagree (hyperparameters, shapes, non-finite weights).
        """
        json_path, npz_path = checkpoint_paths(path)
        meta = read_json(json_path, "NNOA")
        resave = "save the model again"
        if meta.get("format") != FORMAT:
            raise CheckpointError(
                f"{json_path} is not an NNOA checkpoint: its format is {meta.get('format')!r}, "
                f"expected {FORMAT!r}. Load it with the class that saved it."
            )
        if meta.get("format_version") != FORMAT_VERSION:
            raise CheckpointError(
                f"{json_path} has format_version {meta.get('format_version')!r}, but visavoid "
                f"{visavoid.__version__} reads version {FORMAT_VERSION} only: load it with the "
                f"visavoid that wrote it ({meta.get('visavoid_version')}) and {resave}."
            )
        params, names = meta.get("params"), cls._get_param_names()
        if not isinstance(params, dict) or set(params) != set(names):
            got = sorted(params) if isinstance(params, dict) else params
            raise CheckpointError(
                f"{json_path}: 'params' must hold exactly {names}, got {got}; {resave}."
            )
        try:
            model = cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in params.items()})
        except ValueError as e:
            raise CheckpointError(f"{json_path}: {e} Fix the file or {resave}.") from None
        n_features = meta.get("n_features_in")
        if not (isinstance(n_features, int) and n_features >= 1):
            raise CheckpointError(
                f"{json_path}: 'n_features_in' must be an int >= 1, got {n_features!r}; fix the "
                f"file or {resave}."
            )
        history, best = meta.get("history"), meta.get("best_epoch")
        if not (isinstance(history, list) and isinstance(best, int) and 1 <= best <= len(history)):
            raise CheckpointError(
                f"{json_path}: 'history' must be a list of epochs and 'best_epoch' an int in "
                f"[1, len(history)]; got best_epoch={best!r}. Fix the file or {resave}."
            )
        model.n_features_in_ = n_features
        model.headings_deg_s_ = model._headings()
        model.n_outputs_ = len(model.headings_deg_s_) + 2 * model.recovery
        model.history_, model.best_epoch_ = history, best
        h, k = model.n_hidden, model.n_outputs_
        shapes = {"W1": (model.n_features_in_, h), "b1": (h,), "W2": (h, k), "b2": (k,)}
        for name, array in read_npz(
            npz_path, shapes, json_path, corrupt_hint="corrupt or the training diverged"
        ).items():
            setattr(model, name + "_", array.astype(model.dtype))
        return model

    # -- internals ------------------------------------------------------------------------

    def _headings(self) -> np.ndarray:
        n = round(self.heading_limit_deg_s / self.heading_step_deg_s)
        return np.arange(-n, n + 1) * float(self.heading_step_deg_s)

    def _targets(self, y: np.ndarray, rec: np.ndarray) -> np.ndarray:
        centres = self._headings()
        pos = np.where(rec == 0, (y - centres[0]) / self.heading_step_deg_s, np.nan)
        dist = np.arange(len(centres)) - pos[:, None]
        g = np.nan_to_num(np.exp(-(dist**2) / (2 * self.target_sigma_bins**2)))  # NaN: recovery
        if self.recovery:
            g = np.concatenate([g, rec[:, None] == np.array([1, 2])], axis=1)
        return (2 * g - 1).astype(self.dtype)

    def _check_data(self, X, y, recovery, n_features: int | None) -> tuple[np.ndarray, ...]:
        X = self._check_X(X, n_features)
        y, rec = self._check_labels(y, recovery, n=len(X))
        return X, self._targets(y, rec), y, rec

    def _check_weights(self, sample_weight, n: int) -> np.ndarray:
        if sample_weight is None:
            return np.ones(n, self.dtype)
        w = np.asarray(sample_weight, dtype=np.float64)
        if w.shape != (n,) or not np.isfinite(w).all() or (w < 0).any() or w.sum() <= 0:
            raise ValueError(
                f"sample_weight must be {n} finite non-negative numbers, not all 0; got shape "
                f"{w.shape}" + (f", min {w.min()!r}" if w.size else "") + "."
            )
        return w.astype(self.dtype)

    def _check_fitted(self) -> None:
        if not hasattr(self, "W1_"):
            raise NotFittedError("This NNOA instance is not fitted yet. Call 'fit' first.")

    def _check_X(self, X, n_features: int | None) -> np.ndarray:
        X = np.asarray(X)
        if X.ndim != 2:
            raise ValueError(
                f"Expected a 2-D array X of shape (n_samples, n_features), got shape {X.shape}; "
                "pass one sample as X[None] or X.reshape(1, -1)."
            )
        if n_features is not None and X.shape[1] != n_features:
            raise ValueError(
                f"X has {X.shape[1]} features, but NNOA is expecting {n_features} features "
                "as input."
            )
        if len(X) == 0 or X.shape[1] == 0:
            raise ValueError(f"X of shape {X.shape} is empty; NNOA needs at least 1 sample.")
        if X.dtype.kind not in "biuf":
            raise ValueError(f"X must hold numbers, got dtype {X.dtype}.")
        X = X.astype(self.dtype, copy=False)
        if not np.isfinite(X).all():
            row, col = np.argwhere(~np.isfinite(X))[0]
            raise ValueError(
                f"X holds NaN or infinity (first at row {row}, column {col}); drop or repair "
                "those samples."
            )
        return X

    def _check_labels(self, y, recovery, n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        y = np.asarray(y, dtype=np.float64)
        if y.ndim != 1 or (n is not None and len(y) != n):
            raise ValueError(f"y must have shape ({n if n else 'n_samples'},), got {y.shape}.")
        rec = np.zeros(len(y), np.int64) if recovery is None else np.asarray(recovery)
        if rec.shape != y.shape or not np.isin(rec, (0, 1, 2)).all():
            raise ValueError(
                f"recovery must be {len(y)} ints in {{0: none, 1: left, 2: right}}, got "
                f"shape {rec.shape} with values {np.unique(rec)[:5].tolist()}."
            )
        rec = rec.astype(np.int64)
        if not self.recovery and rec.any():
            raise ValueError(
                "recovery labels 1/2 need the recovery outputs: use NNOA(recovery=True)."
            )
        heading = y[rec == 0]
        bad = ~(np.abs(heading) <= self.heading_limit_deg_s + 1e-9)
        if bad.any():
            idx = np.flatnonzero(rec == 0)[bad]
            lim = self.heading_limit_deg_s
            raise ValueError(
                f"y holds {bad.sum()} heading(s) outside ±{lim} °/s or not finite (e.g. "
                f"{y[idx[0]]!r} at index {idx[0]}); clip them with np.clip(y, -{lim}, {lim}) "
                "or raise heading_limit_deg_s."
            )
        return y, rec

    def _actions(self, scores: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n_bins = len(self.headings_deg_s_)
        heading = self.headings_deg_s_[scores[:, :n_bins].argmax(axis=1)]
        rec = np.zeros(len(scores), np.int64)
        if self.recovery:
            best_rec = scores[:, n_bins:].argmax(axis=1)
            beats = scores[:, n_bins:].max(axis=1) > scores[:, :n_bins].max(axis=1)
            rec = np.where(beats, best_rec + 1, 0)
        return heading, rec

    def _action_accuracy(self, scores: np.ndarray, y: np.ndarray, rec: np.ndarray) -> float:
        heading, rec_pred = self._actions(scores)
        near = np.abs(heading - np.where(rec == 0, y, 0)) <= TOLERANCE_DEG_S + 1e-6
        return float(np.mean(np.where(rec == 0, near & (rec_pred == 0), rec_pred == rec)))

    def _init_weights(self) -> list[np.ndarray]:
        rng = np.random.default_rng(self.seed)
        sizes = [(self.n_features_in_, self.n_hidden), (self.n_hidden, self.n_outputs_)]
        if self.init == "uniform":
            layers = [(rng.uniform(-0.1, 0.1, s), rng.uniform(-0.1, 0.1, s[1])) for s in sizes]
        else:
            layers = [nguyen_widrow(n_in, n_out, rng) for n_in, n_out in sizes]
        return [a for layer in layers for a in layer]

    def _train(self, train: tuple, val: tuple) -> None:
        import torch

        device, dtype = torch.device(self.device), getattr(torch, self.dtype)
        Xt, Tt = (torch.as_tensor(a, device=device) for a in train[:2])
        Xv, Tv = (torch.as_tensor(a, device=device) for a in val[:2])
        # weights scaled to a mean of 1 per part, as a column that multiplies the errors
        wt, wv = (torch.as_tensor(p[4] / p[4].mean(), device=device)[:, None] for p in (train, val))
        params = [torch.tensor(a, dtype=dtype, device=device) for a in self._init_weights()]
        opt = torch.optim.Rprop(
            params,
            lr=self.rprop_step_init,
            etas=tuple(self.rprop_etas),
            step_sizes=tuple(self.rprop_step_sizes),
        )
        history, best_mse, best_epoch, best_params = [], math.inf, 0, params
        for epoch in range(1, self.max_epochs + 1):
            out, train_mse = _loss_and_grads(params, Xt, Tt, wt)
            train_acc = self._action_accuracy(out.cpu().numpy(), *train[2:4])
            opt.step()
            out_val = _torch_forward(params, Xv)[1]
            val_mse = float((out_val - Tv).square().mul_(wv).mean())
            history.append(
                {
                    "epoch": epoch,
                    "train_mse": train_mse,
                    "val_mse": val_mse,
                    "train_within_5": train_acc,
                    "val_within_5": self._action_accuracy(out_val.cpu().numpy(), *val[2:4]),
                }
            )
            if val_mse < best_mse:
                best_mse, best_epoch, best_params = val_mse, epoch, [p.clone() for p in params]
            elif epoch - best_epoch >= self.patience:
                break
        else:
            warnings.warn(
                f"NNOA reached max_epochs={self.max_epochs} before early stopping (the "
                f"validation MSE last improved at epoch {best_epoch}, patience="
                f"{self.patience}); the best validation weights were kept. Raise max_epochs "
                "to train to convergence, or lower patience to stop sooner.",
                ConvergenceWarning,
                stacklevel=3,
            )
        self.history_, self.best_epoch_ = history, best_epoch
        for name, p in zip(_ARRAYS, best_params, strict=True):
            setattr(self, name + "_", p.cpu().numpy())


def _torch_forward(params, X):
    """(hidden (n, n_hidden), outputs (n, n_outputs)) tanh activations, torch."""
    import torch

    W1, b1, W2, b2 = params
    H = torch.tanh(torch.addmm(b1, X, W1))
    return H, torch.tanh(torch.addmm(b2, H, W2))


def _loss_and_grads(params, X, T, weight=None):
    """Outputs and MSE of `params` on (X, T) (each row's errors times `weight`, (n, 1), when
    given); the MSE gradients go to each `p.grad`.

    Backpropagation by hand, not autograd: `(dZ1.T @ X).T` reads X row by row and takes half
    the time of autograd's `X.T @ dZ1` on 90,000 x 1536 inputs.
    """
    W1, b1, W2, b2 = params
    H, out = _torch_forward(params, X)
    err = out - T
    if weight is None:
        mse = float(err.square().mean())
    else:
        mse = float(err.square().mul_(weight).mean())
        err = err.mul_(weight)
    dZ2 = err.mul_(2 / err.numel()).mul_(1 - out * out)
    dZ1 = (dZ2 @ W2.T).mul_(1 - H * H)
    W1.grad, b1.grad = (dZ1.T @ X).T, dZ1.sum(0)
    W2.grad, b2.grad = H.T @ dZ2, dZ2.sum(0)
    return out, mse


def _errors(y_true, y_pred) -> np.ndarray:
    y_true, y_pred = np.asarray(y_true, float), np.asarray(y_pred, float)
    if y_true.shape != y_pred.shape or y_true.ndim != 1 or len(y_true) == 0:
        raise ValueError(
            f"y_true and y_pred must be 1-D, non-empty and of one shape; got {y_true.shape} "
            f"and {y_pred.shape}."
        )
    return y_pred - y_true


def _unit_edges(max_abs_err: float) -> np.ndarray:
    m = max(1, math.ceil(max_abs_err))
    return np.arange(-m, m + 2) - 0.5
