"""Per-region obstacle classifiers and their MRF smoothing (MRF paper, Sections IV.A-IV.D).

`RegionClassifier` is the local association term: for each obstacle class an L1-regularised
logistic regression on the texture features of one image cell (`FilterBank.transform`), so
`P(obstacle) = σ(θᵀX)` per cell. Its hardware constraints, from the paper:

- **Non-zero budget** (Section IV.A: "we vary the β parameter until the number of non-zero
  weights fits within what is allowed in the hardware"). With `max_nonzero`, C = 1/β is
  swept upwards from scikit-learn's `l1_min_c` (where the first weight enters) in steps of
  4x while the model fits the budget and C stays at most `C`, then log C is bisected
  `n_sweep` times between the last C that fits and the first that does not; the largest C
  whose model fits is kept. Every model kept fits the budget; the budget is per model (one
  class, one band). Without a budget the model is fitted at `C`.
- **Weight cardinality** (Section III: "each neuron's weights may take at most k unique
  nonzero values"). With `cardinality=k`, the non-zero weights of each model are grouped
  into k levels by optimal 1-D k-means (dynamic programming over the sorted weights, so it
  is exact and needs no seed), then the k level values and the intercept are refitted by
  logistic regression on the k group sums with the grouping held fixed (almost no penalty,
  C = 1e4). The refit gives each level the value that best fits the data for that grouping,
  rather than the cluster mean of weights that were fitted to be used unquantised. At most
  k unique non-zero values remain (a refitted level may land on another or on 0).
- **Spatially varying models** (Section IV.D): with `bands=3` the cell grid is cut into
  three horizontal bands of rows (row r of an H-row grid is in band `r * bands // H`), each
  with its own θ; `bands=1` is one model for the whole image.

Features are standardised (training-set mean and standard deviation, one scaler shared by
every class and band) before the penalty compares weights. The weights, the budget and the
cardinality are those on the standardised features: the standardisation is a fixed offset
and gain per feature, part of computing the feature, not a synaptic weight.

`RegionMRF` adds the MRF of eqs. 3-4: per class, the local probabilities become unary
potentials on the cell grid and are smoothed by loopy BP (`inference="bp"`, sum-product,
`unary="logit"` gives `h = logit(p) / 2`, so a node alone keeps its local probability and
`coupling=0` is the local classifier; `unary="association"` gives the paper's `h = 2p - 1`),
by the paper's own update (eqs. 8-12, `inference="paper"`) or by the spiking network
(`inference="spiking"`). The classes' labels are combined with a logical OR into one obstacle
map (Section IV.D: "if any classifier classifies a region as obstacle, it is considered to be
an obstacle").

Labels: a cell is of class c when at least `threshold` of its pixels are (`cell_labels`);
per-cell labels are (C, rows, cols) bool stacks in the order of `classes`.

Checkpoints (`RegionMRF.save(path)`): `path.json` (format "visavoid.region_mrf",
format_version, visavoid version, hyperparameters, classes, feature count, the C chosen for
each model) and `path.npz` (float64 arrays `mean` (F,), `scale` (F,), `coef` (C, bands, F),
`intercept` (C, bands)). `RegionMRF.load` reads them without pickle and checks every field,
raising `CheckpointError` that names the file and the fix.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, StrictFloat, StrictInt, ValidationInfo, field_validator
from threadpoolctl import threadpool_limits

import visavoid
from visavoid._validation import check_range
from visavoid.core.checkpoint import (
    checkpoint_paths,
    read_json,
    read_npz,
    write_checkpoint,
)
from visavoid.core.config import config
from visavoid.core.estimator import CheckedEstimator
from visavoid.errors import CheckpointError, ConfigError, NotFittedError
from visavoid.mrf.belief_propagation import association_potential, loopy_bp
from visavoid.mrf.filter_bank import FilterBank, FilterBankConfig
from visavoid.mrf.spiking import SpikingConfig, run_spiking
from visavoid.sim.worlds.base import ObstacleClass

FORMAT = "visavoid.region_mrf"
FORMAT_VERSION = 1  # the version this code writes and the only one it reads
OBSTACLE_CLASSES = ("tree", "building", "fence", "pole")  # the paper's four, its Table I order
CARDINALITIES = (None, 8, 5, 3)  # Table I: full, 8, 5 and 3 unique non-zero weights
_ARRAYS = ("mean", "scale", "coef", "intercept")
_REFIT_C = 1e4  # the level refit of a quantised model is (almost) unpenalised
_SCALING = 10.0  # liblinear penalises the intercept; a larger scaling penalises it less
_MAX_UNARY = 15.0  # |h| cap of logit unaries (p within 1e-13 of 0 or 1)


# ------------------------------------------------------------------------------ labels
def class_value(name) -> ObstacleClass:
    """The `ObstacleClass` of a class given by name ("tree", case-insensitive) or value.

    >>> class_value("Tree"), class_value(4)
    (<ObstacleClass.TREE: 1>, <ObstacleClass.BUILDING: 4>)
    """
    if isinstance(name, str):
        try:
            return ObstacleClass[name.upper()]
        except KeyError:
            choices = ", ".join(c.name.lower() for c in ObstacleClass if c)
            raise ConfigError(f"Unknown obstacle class {name!r}; choose from {choices}.") from None
    if isinstance(name, (int, np.integer)) and not isinstance(name, bool):
        try:
            return ObstacleClass(int(name))
        except ValueError:
            raise ConfigError(
                f"Unknown obstacle class value {name!r}; ObstacleClass values are "
                f"{[int(c) for c in ObstacleClass]}."
            ) from None
    raise ConfigError(f"An obstacle class is a name or an ObstacleClass value. Got {name!r}.")


def _class_names(classes) -> tuple[str, ...]:
    if isinstance(classes, (str, int, np.integer)):
        classes = (classes,)
    names = tuple(class_value(c).name.lower() for c in classes)
    if not names or len(set(names)) != len(names) or "none" in names:
        raise ConfigError(
            f"classes must be distinct obstacle classes (not 'none'), e.g. {OBSTACLE_CLASSES}. "
            f"Got {classes!r} instead."
        )
    return names


def _cell_hw(cell_px) -> tuple[int, int]:
    cell = (cell_px, cell_px) if isinstance(cell_px, (int, np.integer)) else tuple(cell_px)
    if len(cell) != 2 or not all(isinstance(c, (int, np.integer)) and c >= 1 for c in cell):
        raise ConfigError(
            f"cell_px must be an int >= 1 or a (height, width) pair of them. Got {cell_px!r}."
        )
    return int(cell[0]), int(cell[1])


def cell_labels(pixel_labels, cell_px, classes=OBSTACLE_CLASSES, *, threshold: float = 0.5):
    """Per-cell class labels from per-pixel class labels.

    A cell is of class c when the fraction of its pixels labelled c is at least `threshold`.
    The grid starts at the top-left pixel, as `FilterBank`'s does; the bottom `H % cell_h`
    rows and the right `W % cell_w` columns belong to no cell.

    Args:
        pixel_labels: (H, W) or (N, H, W) int per-pixel `ObstacleClass` values.
        cell_px: cell (height, width), px, or an int for square cells.
        classes: obstacle classes (names or values), in the order of the output.
        threshold: fraction of a cell's pixels, in (0, 1].

    Returns:
        (C, H // cell_h, W // cell_w) bool, or (N, C, ...) for a batch.

    Raises:
        ValueError: bad shapes, classes or threshold.

    >>> px = np.zeros((4, 4), np.uint8)
    >>> px[:2, :3] = ObstacleClass.TREE
    >>> cell_labels(px, 2, ["tree", "pole"])[:, :, :].astype(int).tolist()
    [[[1, 1], [0, 0]], [[0, 0], [0, 0]]]
    """
    check_range("cell_labels", "threshold", threshold, 0.0, 1.0, low_open=True)
    ch, cw = _cell_hw(cell_px)
    labels = np.asarray(pixel_labels)
    if labels.ndim not in (2, 3) or labels.dtype.kind not in "iu":
        raise ValueError(
            f"pixel_labels must be an (H, W) or (N, H, W) int array of ObstacleClass values; "
            f"got shape {labels.shape} and dtype {labels.dtype}."
        )
    rows, cols = labels.shape[-2] // ch, labels.shape[-1] // cw
    if rows == 0 or cols == 0:
        raise ValueError(
            f"pixel_labels of {labels.shape[-2]}x{labels.shape[-1]} px hold no whole "
            f"{ch}x{cw} px cell; use smaller cells."
        )
    values = [int(class_value(c)) for c in _class_names(classes)]
    crop = labels[..., : rows * ch, : cols * cw]
    blocks = crop.reshape(*crop.shape[:-2], rows, ch, cols, cw)
    need = threshold * ch * cw - 1e-9
    out = [(blocks == v).sum(axis=(-3, -1)) >= need for v in values]
    return np.stack(out, axis=-3)


def band_of_rows(n_rows: int, bands: int) -> np.ndarray:
    """(n_rows,) int: the band of each cell row, `r * bands // n_rows` (equal thirds for 3).

    >>> band_of_rows(12, 3).tolist()
    [0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2]
    """
    return (np.arange(n_rows) * bands) // n_rows


# -------------------------------------------------------------------- quantisation
def kmeans_1d(values, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Optimal 1-D k-means (least squares) by dynamic programming over the sorted values.

    Args:
        values: (m,) floats.
        k: clusters, at most m.

    Returns:
        (centres (k,) ascending, assignment (m,) int index into centres).

    >>> c, a = kmeans_1d([0.1, 0.12, 1.0, 1.1, -2.0], 3)
    >>> np.round(c, 2).tolist(), a.tolist()
    ([-2.0, 0.11, 1.05], [1, 1, 2, 2, 0])
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    m = len(v)
    if not 1 <= k <= m:
        raise ValueError(f"kmeans_1d needs 1 <= k <= len(values); got k={k}, {m} values.")
    order = np.argsort(v, kind="stable")
    s = v[order]
    c1 = np.concatenate([[0.0], np.cumsum(s)])
    c2 = np.concatenate([[0.0], np.cumsum(s * s)])

    def sse(i, j):  # cost of s[i:j] as one cluster, vectorised over i
        n = j - i
        return c2[j] - c2[i] - (c1[j] - c1[i]) ** 2 / n

    cost = np.full((k + 1, m + 1), np.inf)
    arg = np.zeros((k + 1, m + 1), dtype=np.int64)
    cost[0, 0] = 0.0
    for q in range(1, k + 1):
        for j in range(q, m + 1):
            i = np.arange(q - 1, j)
            total = cost[q - 1, i] + sse(i, j)
            best = int(np.argmin(total))
            cost[q, j], arg[q, j] = total[best], i[best]
    bounds, j = [], m
    for q in range(k, 0, -1):
        i = int(arg[q, j])
        bounds.append((i, j))
        j = i
    bounds.reverse()
    centres = np.array([s[i:j].mean() for i, j in bounds])
    assign_sorted = np.concatenate([np.full(j - i, q) for q, (i, j) in enumerate(bounds)])
    assignment = np.empty(m, dtype=np.int64)
    assignment[order] = assign_sorted
    return centres, assignment


def _logistic(C: float, *, l1: bool, class_weight, seed: int, tol: float, max_iter: int):
    """A scikit-learn LogisticRegression with an L1 (liblinear) or an L2 (lbfgs) penalty."""
    import sklearn
    from sklearn.linear_model import LogisticRegression

    major, minor = (int(x) for x in sklearn.__version__.split(".")[:2])
    new_api = (major, minor) >= (1, 8)  # `penalty` is deprecated from 1.8 on
    kw: dict[str, Any] = dict(C=C, class_weight=class_weight, tol=tol, max_iter=max_iter)
    if l1:
        kw.update(solver="liblinear", intercept_scaling=_SCALING, random_state=seed)
        kw.update(l1_ratio=1.0) if new_api else kw.update(penalty="l1")
    else:
        kw.update(solver="lbfgs")
    return LogisticRegression(**kw)


# ------------------------------------------------------------------ the configs
@config("the region classifier")
class RegionClassifierConfig:
    """The parameters of `RegionClassifier` (see its Args), each with its constraint;
    `RegionClassifier` builds one from `get_params()` to check them (`.config`).

    >>> RegionClassifierConfig(classes=("pole", "car"))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    visavoid.errors.ConfigError: The region classifier's classes: Unknown obstacle class 'car'; ...
    """

    classes: Any = OBSTACLE_CLASSES  # names or `ObstacleClass` values, distinct, not "none"
    bands: Annotated[StrictInt, Field(ge=1)] = 1
    max_nonzero: Annotated[StrictInt, Field(ge=0)] | None = None
    C: Annotated[StrictFloat, Field(gt=0)] = 1.0
    cardinality: Annotated[StrictInt, Field(ge=1)] | None = None
    class_weight: Literal["balanced", None] = "balanced"
    max_samples: Annotated[StrictInt, Field(ge=2)] | None = None
    n_sweep: Annotated[StrictInt, Field(ge=0)] = 6
    tol: Annotated[StrictFloat, Field(gt=0)] = 1e-4
    max_iter: Annotated[StrictInt, Field(ge=1)] = 1000
    seed: Annotated[StrictInt, Field(ge=0)] = 0

    @field_validator("classes")
    @classmethod
    def _classes(cls, value):
        _class_names(value)
        return value


# ------------------------------------------------------------------ the classifier
class RegionClassifier(CheckedEstimator):
    """L1 logistic obstacle classifiers per class (and per horizontal band) on cell features.

    A scikit-learn estimator (`get_params`, `set_params`, `clone`): the parameters are
    stored as given and checked at once, by `__init__` and `set_params` (`ConfigError`),
    through its typed config (`RegionClassifierConfig`, `self.config`).

    Args:
        classes: obstacle classes (names or `ObstacleClass` values); one model each.
        bands: 1 (one model per class) or more horizontal bands of the cell grid, each with
            its own parameters (the paper's spatially varying model: 3).
        max_nonzero: most non-zero weights per model; None for no budget (the model at `C`).
        C: inverse L1 strength 1/β; with `max_nonzero`, the largest C tried.
        cardinality: most unique non-zero weight values per model (k), or None (full).
        class_weight: "balanced" (positives and negatives weigh the same in total) or None.
        max_samples: fit each model on at most this many training cells (a seeded subset
            with up to half positives), or None for all; it bounds the time of the sweep.
        n_sweep: bisection steps of the C sweep.
        tol, max_iter: the logistic solver's tolerance and iteration limit.
        seed: liblinear's random state.

    Attributes (after `fit`):
        classes_: the class names, in output order.
        n_features_in_: F, features per cell.
        mean_, scale_: (F,) the standardisation, `(X - mean_) / scale_`.
        coef_: (C, bands, F) float64 weights on the standardised features.
        intercept_: (C, bands) float64.
        C_: (C, bands) float64, the C each model was fitted at (NaN: constant model).

    >>> rng = np.random.default_rng(0)
    >>> X = rng.normal(size=(20, 6, 8, 5))
    >>> y = (X[..., 0] + 0.3 * rng.normal(size=(20, 6, 8)) > 0.5)[:, None]
    >>> clf = RegionClassifier(["pole"], bands=3, max_nonzero=2, cardinality=1).fit(X, y)
    >>> clf.coef_.shape, int(clf.n_nonzero_.max()) <= 2, clf.predict_proba(X[0]).shape
    ((1, 3, 5), True, (1, 6, 8))
    """

    config_class = RegionClassifierConfig

    def __init__(
        self,
        classes=OBSTACLE_CLASSES,
        *,
        bands: int = 1,
        max_nonzero: int | None = None,
        C: float = 1.0,
        cardinality: int | None = None,
        class_weight: str | None = "balanced",
        max_samples: int | None = None,
        n_sweep: int = 6,
        tol: float = 1e-4,
        max_iter: int = 1000,
        seed: int = 0,
    ) -> None:
        self.classes = classes
        self.bands = bands
        self.max_nonzero = max_nonzero
        self.C = C
        self.cardinality = cardinality
        self.class_weight = class_weight
        self.max_samples = max_samples
        self.n_sweep = n_sweep
        self.tol = tol
        self.max_iter = max_iter
        self.seed = seed
        self._validate_params()

    # -- fitting ----------------------------------------------------------------------
    def fit(self, features, labels) -> RegionClassifier:
        """Fit one model per class and band.

        Args:
            features: (N, H, W, F) float cell features, or a list of (H_i, W_i, F) grids.
            labels: per-cell labels matching `features`: (N, C, H, W) bool, or a list of
                (C, H_i, W_i) bool (`cell_labels`), classes in the order of `classes`.

        Returns:
            self.

        Raises:
            ValueError: bad hyperparameters or inputs that do not match.
        """
        self._validate_params()
        names = _class_names(self.classes)
        X, rows, y = _stack(features, labels, len(names), type(self).__name__)
        band = _row_bands(rows, self.bands)
        mean = X.mean(axis=0)
        scale = X.std(axis=0)
        scale[scale < 1e-12] = 1.0
        Xs = (X - mean) / scale
        n_f = X.shape[1]
        coef = np.zeros((len(names), self.bands, n_f))
        intercept = np.zeros((len(names), self.bands))
        chosen = np.full((len(names), self.bands), np.nan)
        with threadpool_limits(1):  # small problems: BLAS threads only cost time
            for c, name in enumerate(names):
                for b in range(self.bands):
                    sel = np.flatnonzero(band == b)
                    sel = sel[self._subset(y[sel, c], c, b)]
                    coef[c, b], intercept[c, b], chosen[c, b] = self._fit_one(
                        Xs[sel], y[sel, c], f"class {name!r}, band {b}"
                    )
        self.classes_ = names
        self.n_features_in_ = n_f
        self.mean_, self.scale_ = mean, scale
        self.coef_, self.intercept_, self.C_ = coef, intercept, chosen
        return self

    def quantised(self, cardinality: int, features, labels) -> RegionClassifier:
        """A copy limited to `cardinality` unique non-zero weights per model.

        Equal to fitting a copy with `cardinality=cardinality` on the same data (the budget
        sweep does not depend on the cardinality), without repeating the sweep: each model
        with more non-zero weights than `cardinality` is quantised and its levels refitted.

        Args:
            cardinality: k, unique non-zero values per model.
            features, labels: the data this model was fitted on, as for `fit`.

        Returns:
            A new fitted `RegionClassifier` with `cardinality=cardinality`.

        Raises:
            ValueError: this model is already quantised, or the data do not match it.
        """
        self._check_fitted()
        if self.cardinality is not None:
            raise ValueError(
                f"quantised() starts from a full-cardinality model (cardinality=None); this "
                f"one has cardinality={self.cardinality}. Fit one with cardinality=None."
            )
        new = type(self)(**{**self.get_params(), "cardinality": cardinality})
        X, rows, y = _stack(features, labels, len(self.classes_), type(self).__name__)
        if X.shape[1] != self.n_features_in_:
            raise ValueError(
                f"features have {X.shape[1]} features, but {type(self).__name__} is expecting "
                f"{self.n_features_in_} features as input."
            )
        Xs = (X - self.mean_) / self.scale_
        band = _row_bands(rows, self.bands)
        new.classes_, new.n_features_in_ = self.classes_, self.n_features_in_
        new.mean_, new.scale_, new.C_ = self.mean_, self.scale_, self.C_.copy()
        new.coef_, new.intercept_ = self.coef_.copy(), self.intercept_.copy()
        with threadpool_limits(1):
            for c in range(len(self.classes_)):
                for b in range(self.bands):
                    w = self.coef_[c, b]
                    if np.count_nonzero(w) > cardinality:
                        sel = np.flatnonzero(band == b)
                        sel = sel[self._subset(y[sel, c], c, b)]
                        new.coef_[c, b], new.intercept_[c, b] = new._quantise(Xs[sel], y[sel, c], w)
        return new

    def _subset(self, y, c: int, b: int) -> np.ndarray:
        """Sorted indices of the training cells of model (c, b): all, or `max_samples`.

        A seeded subset keeps up to half of `max_samples` positives (all of them when they
        are fewer) and fills the rest with negatives; with balanced class weights the
        objective then weighs both as before.
        """
        n = len(y)
        if self.max_samples is None or n <= self.max_samples:
            return np.arange(n)
        rng = np.random.default_rng([self.seed, c, b])
        pos, neg = np.flatnonzero(y), np.flatnonzero(~y)
        n_pos = min(len(pos), self.max_samples // 2)
        n_neg = min(len(neg), self.max_samples - n_pos)
        n_pos = min(len(pos), self.max_samples - n_neg)
        keep = [rng.choice(pos, n_pos, replace=False), rng.choice(neg, n_neg, replace=False)]
        return np.sort(np.concatenate(keep))

    def _fit_one(self, X, y, what: str) -> tuple[np.ndarray, float, float]:
        n_pos = int(y.sum())
        if n_pos == 0 or n_pos == len(y):
            rate = (n_pos + 0.5) / (len(y) + 1.0)
            warnings.warn(
                f"{type(self).__name__}: the training cells of {what} are all "
                f"{'positive' if n_pos else 'negative'} ({len(y)} cells); that model is a "
                "constant. Add training images that show both the class and other things.",
                UserWarning,
                stacklevel=3,
            )
            return np.zeros(X.shape[1]), math.log(rate / (1.0 - rate)), math.nan
        w, b, C = self._budget_fit(X, y)
        if self.cardinality is not None and np.count_nonzero(w) > self.cardinality:
            w, b = self._quantise(X, y, w)
        return w, b, C

    def _l1_fit(self, X, y, C: float) -> tuple[np.ndarray, float]:
        model = _logistic(
            C,
            l1=True,
            class_weight=self.class_weight,
            seed=self.seed,
            tol=self.tol,
            max_iter=self.max_iter,
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", category=UserWarning)  # sklearn deprecation notes
            model.fit(X, y)
        return model.coef_[0].astype(np.float64), float(model.intercept_[0])

    def _budget_fit(self, X, y) -> tuple[np.ndarray, float, float]:
        """The model at `C`, or with a budget the largest C found whose model fits it.

        The sweep starts at scikit-learn's `l1_min_c` (about where the first weight enters;
        divided by 10 until the model fits the budget), multiplies C by 4 while the model
        still fits and C stays below `C`, then bisects log C `n_sweep` times between the last
        C that fits and the first that does not. Small C are cheap to fit, so the sweep never
        fits a model much denser than the budget.
        """
        if self.max_nonzero is None:
            w, b = self._l1_fit(X, y, self.C)
            return w, b, float(self.C)
        from sklearn.svm import l1_min_c

        budget, top = self.max_nonzero, math.log(self.C)
        c_min = l1_min_c(X, y, loss="log", fit_intercept=True, intercept_scaling=_SCALING)
        lo = min(math.log(c_min), top)
        for _ in range(12):  # a C small enough to fit the budget
            w, b = self._l1_fit(X, y, math.exp(lo))
            if np.count_nonzero(w) <= budget:
                best = (w, b, math.exp(lo))
                break
            lo -= math.log(10.0)
        else:  # no C tried fits: every weight zero, the intercept of the last fit
            return np.zeros(X.shape[1]), b, math.exp(lo)
        hi = None
        while lo < top:  # grow C by 4x while the model still fits
            c = min(lo + math.log(4.0), top)
            w, b = self._l1_fit(X, y, math.exp(c))
            if np.count_nonzero(w) > budget:
                hi = c
                break
            lo, best = c, (w, b, math.exp(c))
        if hi is None:
            return best
        for _ in range(self.n_sweep):
            mid = 0.5 * (lo + hi)
            w, b = self._l1_fit(X, y, math.exp(mid))
            if np.count_nonzero(w) <= budget:
                lo, best = mid, (w, b, math.exp(mid))
            else:
                hi = mid
        return best

    def _quantise(self, X, y, w) -> tuple[np.ndarray, float]:
        """k levels by 1-D k-means, then refit the levels and the intercept, grouping held."""
        nz = np.flatnonzero(w)
        _, assign = kmeans_1d(w[nz], self.cardinality)
        groups = np.zeros((len(w), self.cardinality))
        groups[nz, assign] = 1.0
        model = _logistic(
            _REFIT_C,
            l1=False,
            class_weight=self.class_weight,
            seed=self.seed,
            tol=self.tol,
            max_iter=self.max_iter,
        )
        model.fit(X @ groups, y)
        levels = model.coef_[0].astype(np.float64)
        return groups @ levels, float(model.intercept_[0])

    # -- prediction -------------------------------------------------------------------
    def decision_function(self, features) -> np.ndarray:
        """θᵀX per class and cell: (H, W, F) -> (C, H, W), or (N, H, W, F) -> (N, C, H, W)."""
        self._check_fitted()
        X = np.asarray(features, dtype=np.float64)
        if X.ndim not in (3, 4) or X.shape[-1] != self.n_features_in_:
            raise ValueError(
                f"features must be an (H, W, F) or (N, H, W, F) grid with F = "
                f"{self.n_features_in_}, as in training; got shape {X.shape}. Compute them "
                "with the FilterBank configuration the model was trained with."
            )
        Xs = (X - self.mean_) / self.scale_
        band = band_of_rows(X.shape[-3], self.bands)
        # z[..., c, h, w] = Xs[..., h, w, :] @ coef[c, band[h]] + intercept[c, band[h]]
        z = np.einsum("...hwf,chf->...chw", Xs, self.coef_[:, band, :])
        return z + self.intercept_[:, band][..., None]

    def predict_proba(self, features) -> np.ndarray:
        """Local P(obstacle) per class and cell, σ(θᵀX): (C, H, W) or (N, C, H, W)."""
        return _sigmoid(self.decision_function(features))

    def predict(self, features) -> np.ndarray:
        """Local labels, P(obstacle) >= 0.5: (C, H, W) bool or (N, C, H, W) bool."""
        return self.decision_function(features) >= 0.0

    @property
    def n_nonzero_(self) -> np.ndarray:
        """(C, bands) int: non-zero weights of each model."""
        self._check_fitted()
        return np.count_nonzero(self.coef_, axis=-1)

    @property
    def n_unique_nonzero_(self) -> np.ndarray:
        """(C, bands) int: unique non-zero weight values of each model (its cardinality)."""
        self._check_fitted()
        return np.array(
            [[len(np.unique(w[w != 0])) for w in per_class] for per_class in self.coef_]
        )

    def __sklearn_is_fitted__(self) -> bool:
        return hasattr(self, "coef_")

    def _check_fitted(self) -> None:
        if not hasattr(self, "coef_"):
            raise NotFittedError(
                f"This {type(self).__name__} instance is not fitted yet. Call 'fit' first."
            )


def _stack(features, labels, n_classes: int, owner: str):
    """Rows of features (n, F), their cell row and grid height (n, 2), labels (n, C)."""
    if isinstance(features, np.ndarray) and features.ndim == 3:
        raise ValueError(
            f"{owner}.fit takes a batch of feature grids, (N, H, W, F) or a list of (H, W, F); "
            f"got one grid of shape {features.shape}. Wrap it in a list: [features]."
        )
    feats, labs = list(features), list(labels)
    if len(feats) != len(labs) or not feats:
        raise ValueError(
            f"{owner}.fit needs one label grid per feature grid; got {len(feats)} feature grids "
            f"and {len(labs)} label grids."
        )
    Xs, rows, ys = [], [], []
    n_f = None
    for i, (f, y) in enumerate(zip(feats, labs, strict=True)):
        f, y = np.asarray(f, dtype=np.float64), np.asarray(y)
        if f.ndim != 3 or (n_f is not None and f.shape[-1] != n_f):
            raise ValueError(
                f"Feature grid {i} has shape {f.shape}; every grid must be (H, W, F) with the "
                f"same F{'' if n_f is None else f' = {n_f}'}."
            )
        n_f = f.shape[-1]
        if y.dtype != bool or y.shape != (n_classes, *f.shape[:2]):
            raise ValueError(
                f"Label grid {i} has shape {y.shape} and dtype {y.dtype}; expected bool of shape "
                f"{(n_classes, *f.shape[:2])} (classes, rows, cols) to match feature grid {i}. "
                "Make it from per-pixel labels with cell_labels(pixel_labels, cell_px, classes)."
            )
        if not np.isfinite(f).all():
            raise ValueError(f"Feature grid {i} holds non-finite values.")
        h, w = f.shape[:2]
        Xs.append(f.reshape(-1, n_f))
        r = np.repeat(np.arange(h), w)
        rows.append(np.stack([r, np.full_like(r, h)], axis=1))
        ys.append(y.reshape(n_classes, -1).T)
    return np.concatenate(Xs), np.concatenate(rows), np.concatenate(ys)


def _row_bands(rows: np.ndarray, bands: int) -> np.ndarray:
    return (rows[:, 0] * bands) // rows[:, 1]


def _sigmoid(z):
    return 0.5 * (1.0 + np.tanh(0.5 * np.asarray(z, dtype=np.float64)))


# ---------------------------------------------------------------------- the MRF
def shift_log_odds(probability, offset: float) -> np.ndarray:
    """Probabilities with `offset` nats added to their log-odds.

    >>> shift_log_odds(np.array([0.5, 0.2]), math.log(4.0)).round(3).tolist()
    [0.8, 0.5]
    """
    p = np.clip(np.asarray(probability, dtype=np.float64), 1e-12, 1 - 1e-12)
    return 1.0 / (1.0 + np.exp(-(np.log(p / (1 - p)) + offset)))


def logit_unary(probability) -> np.ndarray:
    """BP unaries `h = logit(p) / 2` (so a lone node's marginal `σ(2h)` is p), |h| <= 15.

    >>> np.round(logit_unary([[0.5, 0.9, 0.0]]), 3).tolist()
    [[0.0, 1.099, -14.967]]
    """
    p = np.clip(np.asarray(probability, dtype=np.float64), 1e-13, 1.0 - 1e-13)
    return np.clip(0.5 * (np.log(p) - np.log1p(-p)), -_MAX_UNARY, _MAX_UNARY)


@dataclass(frozen=True)
class RegionPrediction:
    """What `RegionMRF.predict` returns for one image (C classes on an HxW cell grid).

    Attributes:
        probability: (C, H, W) float64 local P(obstacle), σ(θᵀX).
        local_labels: (C, H, W) bool, `probability >= 0.5` (the local classifier alone).
        marginals: (C, H, W) float64 smoothed P(obstacle): BP marginals ("bp"), the paper's
            μ ("paper") or μ spike rates ("spiking").
        labels: (C, H, W) bool MRF labels per class.
        obstacle: (H, W) bool, the logical OR of `labels` over the classes.
        classes: the class names, in the order of the first axis.
        n_spikes: spikes of the spiking network over all classes (ψ and μ neurons);
            None for the other inference methods.
        energy_pj: their energy, pJ (`SpikingConfig.energy_per_spike_pj` each), or None.

    >>> X = np.zeros((3, 2, 4, 1)); X[:, :, 2:] = 1.0
    >>> out = RegionMRF(["pole"], coupling=0.0).fit(X, X[:, None, :, :, 0] > 0).predict(X[0])
    >>> out.classes, out.labels.shape, out.obstacle.astype(int).tolist()
    (('pole',), (1, 2, 4), [[0, 0, 1, 1], [0, 0, 1, 1]])
    """

    probability: np.ndarray
    local_labels: np.ndarray
    marginals: np.ndarray
    labels: np.ndarray
    obstacle: np.ndarray
    classes: tuple[str, ...]
    n_spikes: int | None = None
    energy_pj: float | None = None


@config("the mrf model")
class RegionMRFConfig(RegionClassifierConfig):
    """The parameters of `RegionMRF` (see its Args): those of `RegionClassifierConfig`
    and the MRF's, each with its constraint; `RegionMRF` builds one from `get_params()` to
    check them (`.config`).

    >>> RegionMRFConfig(inference="exact")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    visavoid.errors.ConfigError: The mrf model's inference must be one of 'bp', 'paper' or ...
    """

    inference: Literal["bp", "paper", "spiking"] = "bp"
    coupling: Annotated[StrictFloat, Field(ge=0)] = 0.4
    neighbourhood: Literal[4, 8] = 4
    unary: Literal["logit", "association"] = "logit"
    damping: Annotated[StrictFloat, Field(ge=0, le=0.999)] = 0.5
    bp_max_iter: Annotated[StrictInt, Field(ge=1)] = 300
    epsilon: Annotated[StrictFloat, Field(gt=0, le=0.5)] = 1e-3
    spiking: SpikingConfig | None = None
    filter_bank: FilterBankConfig | None = None
    cell_threshold: Annotated[StrictFloat, Field(gt=0, le=1)] = 0.5
    prior_log_odds: Annotated[StrictFloat, Field(ge=-10, le=10)] = 0.0

    @field_validator("spiking", "filter_bank", mode="before")
    @classmethod
    def _given_config(cls, value, info: ValidationInfo):
        kind = SpikingConfig if info.field_name == "spiking" else FilterBankConfig
        if value is not None and not isinstance(value, kind):
            raise ValueError(f"must be a {kind.__name__} or None (its defaults). Got {value!r}.")
        return value


class RegionMRF(CheckedEstimator):
    """Local L1 logistic classifiers per obstacle class, smoothed by an MRF, OR-combined.

    A scikit-learn estimator (`get_params`, `set_params`, `clone`): the parameters are
    stored as given and checked at once, by `__init__` and `set_params` (`ConfigError`; the
    inference parameters apply to a fitted model at once), and again by `fit`, through its
    typed config (`RegionMRFConfig`, `self.config`).

    Args:
        classes, bands, max_nonzero, C, cardinality, class_weight, max_samples, n_sweep, tol,
            max_iter, seed: the local model, as for `RegionClassifier` (`seed` also seeds
            the spiking network's input spikes).
        inference: "bp" (loopy sum-product BP), "paper" (eqs. 8-12) or "spiking".
        coupling: "bp": the Ising coupling J, nats; "paper": eq. 9's exponent w_ij. The
            spiking network's coupling is `spiking.neighbour_weight / spiking.threshold`.
        neighbourhood: 4 or 8 neighbours per cell ("bp" and "paper"; the spiking network's
            is `spiking.neighbourhood`).
        unary: "bp" only: "logit" (h = logit(p) / 2: a lone cell keeps p) or "association"
            (the paper's eq. 4, h = 2p - 1).
        damping, bp_max_iter: loopy BP's damping and iteration limit.
        epsilon: the paper's smoothing floor ε ("paper" only).
        spiking: `SpikingConfig` of the spiking network; None for its defaults.
        filter_bank: `FilterBankConfig` that turns images into features in `fit` and
            `predict`; None for the defaults.
        cell_threshold: `fit` turns per-pixel labels into per-cell labels with this fraction.
        prior_log_odds: added to every cell's local log-odds before MRF inference (any
            `inference`), nats: a prior for obstacle (positive) or free space (negative).
            Positive values label more cells obstacle and the smoothing then removes the
            isolated ones, so the MRF can buy recall that the 0.5 threshold of the local
            labels leaves; 0 is the plain MRF. The local labels stay `p >= 0.5`.

    Attributes (after `fit`):
        local_: the fitted `RegionClassifier`.
        classes_, n_features_in_: as on `local_`.

    >>> rng = np.random.default_rng(0)
    >>> X = rng.normal(size=(12, 6, 8, 4))
    >>> truth = np.zeros((12, 1, 6, 8), bool)
    >>> truth[:, :, :, 4:] = True  # the right half is a pole
    >>> X[..., 0] += 2.0 * truth[:, 0]
    >>> mrf = RegionMRF(["pole"], coupling=0.6).fit(X, truth)
    >>> out = mrf.predict(X[0])
    >>> out.obstacle.astype(int).tolist()[0], bool((out.labels == truth[0]).mean() >= 0.9)
    ([0, 0, 0, 0, 1, 1, 1, 1], True)
    """

    config_class = RegionMRFConfig

    def __init__(
        self,
        classes=OBSTACLE_CLASSES,
        *,
        bands: int = 1,
        max_nonzero: int | None = None,
        C: float = 1.0,
        cardinality: int | None = None,
        class_weight: str | None = "balanced",
        max_samples: int | None = None,
        n_sweep: int = 6,
        tol: float = 1e-4,
        max_iter: int = 1000,
        seed: int = 0,
        inference: str = "bp",
        coupling: float = 0.4,
        neighbourhood: int = 4,
        unary: str = "logit",
        damping: float = 0.5,
        bp_max_iter: int = 300,
        epsilon: float = 1e-3,
        spiking: SpikingConfig | None = None,
        filter_bank: FilterBankConfig | None = None,
        cell_threshold: float = 0.5,
        prior_log_odds: float = 0.0,
    ) -> None:
        self.classes = classes
        self.bands = bands
        self.max_nonzero = max_nonzero
        self.C = C
        self.cardinality = cardinality
        self.class_weight = class_weight
        self.max_samples = max_samples
        self.n_sweep = n_sweep
        self.tol = tol
        self.max_iter = max_iter
        self.seed = seed
        self.prior_log_odds = prior_log_odds
        self.inference = inference
        self.coupling = coupling
        self.neighbourhood = neighbourhood
        self.unary = unary
        self.damping = damping
        self.bp_max_iter = bp_max_iter
        self.epsilon = epsilon
        self.spiking = spiking
        self.filter_bank = filter_bank
        self.cell_threshold = cell_threshold
        self._validate_params()

    # -- features ---------------------------------------------------------------------
    @property
    def filter_bank_(self) -> FilterBank:
        """The `FilterBank` of `filter_bank` (made once)."""
        cfg = self.filter_bank if self.filter_bank is not None else FilterBankConfig()
        bank = getattr(self, "_bank", None)
        if bank is None or bank.config != cfg:
            bank = self._bank = FilterBank(cfg)
        return bank

    def _features(self, item) -> np.ndarray:
        a = np.asarray(item)
        if a.dtype == np.uint8 and a.ndim == 3 and a.shape[-1] == 3:
            return self.filter_bank_.transform(a)
        return a

    def _labels(self, item, n_classes: int, names) -> np.ndarray:
        y = np.asarray(item)
        if y.ndim == 2 and y.dtype.kind in "iu":  # per-pixel ObstacleClass values
            cell = self.filter_bank_.config.cell_px
            return cell_labels(y, cell, names, threshold=self.cell_threshold)
        return y

    # -- fitting ----------------------------------------------------------------------
    def fit(self, features_list, labels_list) -> RegionMRF:
        """Fit the local classifiers (the MRF's coupling is set by hand, as in the paper).

        Args:
            features_list: images ((H, W, 3) uint8, turned into features by `filter_bank`)
                or cell feature grids ((h, w, F) float), as a list or a stacked array.
            labels_list: per image, (C, h, w) bool per-cell labels, or (H, W) int per-pixel
                `ObstacleClass` labels (made per-cell with `cell_threshold`).

        Returns:
            self.
        """
        self._validate_params()
        names = _class_names(self.classes)
        feats = [self._features(f) for f in features_list]
        labs = [self._labels(y, len(names), names) for y in labels_list]
        self.local_ = local = self._local().fit(feats, labs)
        self.classes_, self.n_features_in_ = local.classes_, local.n_features_in_
        return self

    def quantised(self, cardinality: int, features_list, labels_list) -> RegionMRF:
        """A copy whose local models have at most `cardinality` unique non-zero weights.

        Equal to `fit` with `cardinality=cardinality` on the same data, without repeating the
        budget sweep (see `RegionClassifier.quantised`).
        """
        self._check_fitted()
        names = self.classes_
        feats = [self._features(f) for f in features_list]
        labs = [self._labels(y, len(names), names) for y in labels_list]
        new = type(self)(**{**self.get_params(), "cardinality": cardinality})
        new.local_ = self.local_.quantised(cardinality, feats, labs)
        new.classes_, new.n_features_in_ = self.classes_, self.n_features_in_
        return new

    # -- prediction -------------------------------------------------------------------
    def predict_proba(self, image_or_features) -> np.ndarray:
        """(C, h, w) local P(obstacle) of one image or feature grid."""
        self._check_fitted()
        return self.local_.predict_proba(self._features(image_or_features))

    def smooth(self, probability) -> tuple[np.ndarray, np.ndarray]:
        """MRF inference on local probabilities.

        Args:
            probability: (C, h, w) local P(obstacle) per class.

        Returns:
            (marginals (C, h, w) float64, labels (C, h, w) bool).
        """
        marg, lab, _ = self._smooth(probability)
        return marg, lab

    def _smooth(self, probability) -> tuple[np.ndarray, np.ndarray, tuple | None]:
        """`smooth`, plus (spikes, energy pJ) of the spiking network (None otherwise)."""
        self._validate_params()
        p = np.asarray(probability, dtype=np.float64)
        if self.prior_log_odds:
            p = shift_log_odds(p, self.prior_log_odds)
        marg, lab = np.empty_like(p), np.empty(p.shape, bool)
        spikes, energy = 0, 0.0
        for c in range(p.shape[0]):
            if self.inference == "spiking":
                cfg = self.spiking if self.spiking is not None else SpikingConfig()
                r = run_spiking(p[c], cfg, seed=self.seed + c)
                marg[c], lab[c] = r.rates, r.labels
                spikes, energy = spikes + r.n_spikes, energy + r.energy_pj
                continue
            if self.inference == "paper" or self.unary == "logit":
                h = logit_unary(p[c])
            else:
                h = association_potential(p[c])
            r = loopy_bp(
                h,
                coupling=self.coupling,
                neighbourhood=self.neighbourhood,
                method="paper" if self.inference == "paper" else "sum-product",
                damping=self.damping,
                max_iter=self.bp_max_iter,
                epsilon=self.epsilon,
            )
            marg[c], lab[c] = r.marginals, r.labels
        return marg, lab, ((spikes, energy) if self.inference == "spiking" else None)

    def predict(self, image_or_features, *, classes=None) -> RegionPrediction:
        """Per-class MRF labels and their OR-combined obstacle map for one image.

        Args:
            image_or_features: (H, W, 3) uint8 RGB image or (h, w, F) cell features.
            classes: the class names (a subset of `classes_`) to run the MRF for, in the
                order wanted; None for every class.

        Returns:
            `RegionPrediction` (local probabilities and labels, MRF marginals and labels,
            the OR-combined obstacle map).
        """
        p = self.predict_proba(image_or_features)
        names = self.classes_
        if classes is not None:
            wanted = [classes] if isinstance(classes, str) else list(classes)
            for name in wanted:
                if name not in self.classes_:
                    raise ConfigError(
                        f"The model has no {name!r} classifier; it has {list(self.classes_)}."
                    )
            if not wanted:
                raise ConfigError("classes is empty: name at least one class, or pass None.")
            p = p[[self.classes_.index(name) for name in wanted]]
            names = tuple(wanted)
        marg, lab, spiking = self._smooth(p)
        return RegionPrediction(
            probability=p,
            local_labels=p >= 0.5,
            marginals=marg,
            labels=lab,
            obstacle=lab.any(axis=0),
            classes=names,
            n_spikes=None if spiking is None else int(spiking[0]),
            energy_pj=None if spiking is None else float(spiking[1]),
        )

    def selected_features(self) -> list[str]:
        """Names of the features some model gives a non-zero weight (those to compute)."""
        self._check_fitted()
        names = self.filter_bank_.feature_names()
        used = np.flatnonzero(np.any(self.local_.coef_ != 0, axis=(0, 1)))
        if len(names) != self.n_features_in_:
            return [f"feature_{i}" for i in used]
        return [names[i] for i in used]

    # -- checkpoints ------------------------------------------------------------------
    def save(self, path) -> tuple[Path, Path]:
        """Write `path.json` and `path.npz` (a `.json` or `.npz` suffix on `path` is dropped).

        Returns:
            The JSON and NPZ paths written.
        """
        self._check_fitted()
        json_path, npz_path = checkpoint_paths(path)
        local = self.local_
        arrays = {
            "mean": local.mean_,
            "scale": local.scale_,
            "coef": local.coef_,
            "intercept": local.intercept_,
        }
        meta = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "visavoid_version": visavoid.__version__,
            "params": _params_to_json(self.get_params()),
            "classes": list(self.classes_),
            "n_features_in": self.n_features_in_,
            "C": [[None if math.isnan(c) else c for c in row] for row in local.C_.tolist()],
        }
        if getattr(self, "meta_", None):  # what the caller recorded (a fine-tuning's photos)
            meta["meta"] = self.meta_
        write_checkpoint(json_path, npz_path, meta, arrays)
        return json_path, npz_path

    @classmethod
    def load(cls, path) -> RegionMRF:
        """Read a model written by `save(path)`; no pickle is involved.

        Raises:
            CheckpointError: a file is missing, corrupt, foreign, of another format version,
                or its contents disagree (hyperparameters, shapes, budget, cardinality).
        """
        json_path, npz_path = checkpoint_paths(path)
        meta = read_json(json_path, "RegionMRF")
        resave = "save the model again"
        if meta.get("format") != FORMAT:
            raise CheckpointError(
                f"{json_path} is not a RegionMRF checkpoint: its format is "
                f"{meta.get('format')!r}, expected {FORMAT!r}. Load it with the class that "
                "saved it."
            )
        if meta.get("format_version") != FORMAT_VERSION:
            raise CheckpointError(
                f"{json_path} has format_version {meta.get('format_version')!r}, but visavoid "
                f"{visavoid.__version__} reads version {FORMAT_VERSION} only: load it with the "
                f"visavoid that wrote it ({meta.get('visavoid_version')}) and {resave}."
            )
        params, param_names = meta.get("params"), cls._get_param_names()
        if isinstance(params, dict):
            params = {"prior_log_odds": 0.0} | params  # models saved before the prior existed
        if not isinstance(params, dict) or set(params) != set(param_names):
            got = sorted(params) if isinstance(params, dict) else params
            raise CheckpointError(
                f"{json_path}: 'params' must hold exactly {param_names}, got {got}; {resave}."
            )
        try:
            model = cls(**_params_from_json(params))
            names = _class_names(model.classes)
        except (TypeError, ValueError) as e:
            raise CheckpointError(f"{json_path}: {e} Fix the file or {resave}.") from None
        if meta.get("classes") != list(names):
            raise CheckpointError(
                f"{json_path}: 'classes' is {meta.get('classes')!r} but the parameters name "
                f"{list(names)}; fix the file or {resave}."
            )
        n_f = meta.get("n_features_in")
        if not (isinstance(n_f, int) and not isinstance(n_f, bool) and n_f >= 1):
            raise CheckpointError(
                f"{json_path}: 'n_features_in' must be an int >= 1, got {n_f!r}; fix the file "
                f"or {resave}."
            )
        n_c, n_b = len(names), model.bands
        chosen = meta.get("C")
        try:
            chosen = np.array(
                [[math.nan if v is None else float(v) for v in row] for row in chosen]
            )
            assert chosen.shape == (n_c, n_b)
        except (TypeError, ValueError, AssertionError):
            raise CheckpointError(
                f"{json_path}: 'C' must be a {n_c}x{n_b} list of lists of numbers (or null), "
                f"one per class and band; got {meta.get('C')!r}. Fix the file or {resave}."
            ) from None
        shapes = {"mean": (n_f,), "scale": (n_f,), "coef": (n_c, n_b, n_f), "intercept": (n_c, n_b)}
        arrays = {k: a.astype(np.float64) for k, a in read_npz(npz_path, shapes, json_path).items()}
        if np.any(arrays["scale"] <= 0):
            raise CheckpointError(
                f"{npz_path}: 'scale' must be positive (it divides the features); the file is "
                f"corrupt: {resave}."
            )
        local = model._local()
        local.classes_, local.n_features_in_, local.C_ = names, n_f, chosen
        local.mean_, local.scale_ = arrays["mean"], arrays["scale"]
        local.coef_, local.intercept_ = arrays["coef"], arrays["intercept"]
        if model.max_nonzero is not None and local.n_nonzero_.max() > model.max_nonzero:
            raise CheckpointError(
                f"{npz_path}: a model has {int(local.n_nonzero_.max())} non-zero weights, more "
                f"than max_nonzero={model.max_nonzero} in {json_path.name}; the files come from "
                f"different models: {resave}."
            )
        if model.cardinality is not None and local.n_unique_nonzero_.max() > model.cardinality:
            raise CheckpointError(
                f"{npz_path}: a model has {int(local.n_unique_nonzero_.max())} unique non-zero "
                f"weights, more than cardinality={model.cardinality} in {json_path.name}; the "
                f"files come from different models: {resave}."
            )
        model.local_, model.classes_, model.n_features_in_ = local, names, n_f
        extra = meta.get("meta", {})
        if not isinstance(extra, dict):
            raise CheckpointError(
                f"{json_path}: 'meta' must be a JSON object, got {extra!r}; fix the file or "
                f"{resave}."
            )
        model.meta_ = extra
        return model

    # -- internals --------------------------------------------------------------------
    def _local(self) -> RegionClassifier:
        """An unfitted `RegionClassifier` of this model's local parameters."""
        names = RegionClassifier._get_param_names()
        return RegionClassifier(**{k: getattr(self, k) for k in names})

    def __sklearn_is_fitted__(self) -> bool:
        return hasattr(self, "local_")

    def _check_fitted(self) -> None:
        if not hasattr(self, "local_"):
            raise NotFittedError("This RegionMRF instance is not fitted yet. Call 'fit' first.")


# ------------------------------------------------------------------ checkpoint I/O
def _params_to_json(params: dict) -> dict:
    out = dict(params)
    cls = params["classes"]
    out["classes"] = (
        [cls] if isinstance(cls, (str, int)) else [c if isinstance(c, str) else int(c) for c in cls]
    )
    for name in ("spiking", "filter_bank"):
        if params[name] is not None:
            out[name] = dataclasses.asdict(params[name])
    return out


def _tuples(value):
    return tuple(_tuples(v) for v in value) if isinstance(value, list) else value


def _params_from_json(params: dict) -> dict:
    out = dict(params)
    if isinstance(out["classes"], list):
        out["classes"] = tuple(out["classes"])
    if isinstance(out["spiking"], dict):
        out["spiking"] = SpikingConfig(**out["spiking"])
    if isinstance(out["filter_bank"], dict):
        out["filter_bank"] = FilterBankConfig(
            **{k: _tuples(v) for k, v in out["filter_bank"].items()}
        )
    return out


__all__ = [
    "CARDINALITIES",
    "OBSTACLE_CLASSES",
    "RegionClassifier",
    "RegionMRF",
    "RegionPrediction",
    "band_of_rows",
    "cell_labels",
    "class_value",
    "kmeans_1d",
    "logit_unary",
    "shift_log_odds",
]
