"""Fine-tuning a trained region model on a few real images: `visavoid train mrf --init MODEL`.

The region model's local classifiers are sparse logistic models on standardised cell
features (`RegionClassifier`). Fine-tuning keeps what makes them the paper's model, the
features chosen (the non-zero weights), their budget and cardinality, the standardisation
and the MRF's coupling and prior, and refits the values: each class's and band's non-zero
weights (or, for a quantised model, its weight levels) and intercept minimise the
class-balanced logistic loss on the real cells plus `strength / 2` times the squared
distance to the weights they start from (a Gaussian prior centred on the simulator's model,
the usual way to adapt a model from few samples; `strength` 0 is a plain refit of those
weights). The optimiser is L-BFGS (scipy).

Two kinds of real labels:

- per-pixel class labels (the CamVid layout, `read_labelled_folder`): every cell is known
  for every class (`cell_labels`);
- blocked/free photos (the JetBot layout): only the forward manoeuvre's mask says anything.
  In a free photo its cells are free for every class; in a blocked photo each of its cells
  is an obstacle of the class the model already finds most likely there (the usual
  assignment of multiple-instance learning), and nothing is said of the other classes or of
  the cells outside the mask (`photo_cell_labels`).
"""

from __future__ import annotations

import copy

import numpy as np

from visavoid.errors import ConfigError
from visavoid.mrf.region_mrf import (
    RegionClassifier,
    RegionMRF,
    _cell_hw,
    _row_bands,
    _stack,
    cell_labels,
)

#: the default pull toward the initial weights, per unit of mean loss
DEFAULT_STRENGTH = 0.1


def _parameters(w: np.ndarray, cardinality: int | None) -> np.ndarray:
    """(F, P) map from the free parameters of one model to its F weights: one column per
    non-zero weight, or per weight level of a quantised model (its weights held in groups)."""
    nz = np.flatnonzero(w)
    if cardinality is None or len(np.unique(w[nz])) > cardinality:
        g = np.zeros((len(w), len(nz)))
        g[nz, np.arange(len(nz))] = 1.0
        return g
    levels = np.unique(w[nz])
    g = np.zeros((len(w), len(levels)))
    g[nz, np.searchsorted(levels, w[nz])] = 1.0
    return g


def _refit(z: np.ndarray, y: np.ndarray, theta0: np.ndarray, b0: float, strength: float,
           balanced: bool) -> tuple[np.ndarray, float]:  # fmt: skip
    """Minimise the (balanced) mean logistic loss of `z @ theta + b` on `y` plus
    `strength / 2 * (|theta - theta0|^2 + (b - b0)^2)`, from (theta0, b0)."""
    from scipy.optimize import minimize

    weight = np.ones(len(y))
    if balanced:
        present = [v for v in (False, True) if (y == v).any()]
        for v in present:
            weight[y == v] = len(y) / (len(present) * (y == v).sum())
    weight /= weight.sum()
    target = y.astype(np.float64)
    start = np.concatenate([theta0, [b0]])

    def loss(params):
        theta, b = params[:-1], params[-1]
        s = z @ theta + b
        # log(1 + e^s) - y s, stably
        value = np.sum(weight * (np.logaddexp(0.0, s) - target * s))
        diff = params - start
        value += 0.5 * strength * float(diff @ diff)
        r = weight * (0.5 * (1.0 + np.tanh(0.5 * s)) - target)
        grad = np.concatenate([z.T @ r, [r.sum()]]) + strength * diff
        return value, grad

    out = minimize(loss, start, jac=True, method="L-BFGS-B", options={"maxiter": 500})
    return out.x[:-1], float(out.x[-1])


def fine_tuned_classifier(
    local: RegionClassifier, features, labels, known=None, *, strength: float = DEFAULT_STRENGTH
) -> RegionClassifier:
    """A copy of the fitted `local`, its non-zero weights (or levels) and intercepts refitted
    on real cells (see the module's docstring).

    Args:
        features: list of (h, w, F) cell feature grids.
        labels: list of (C, h, w) bool cell labels, classes in `local.classes_` order.
        known: list of (C, h, w) bool: which labels say something (None: all of them).
        strength: the pull toward `local`'s values, >= 0.

    Raises:
        ConfigError: a negative strength, or no known cell at all.
    """
    if not strength >= 0:
        raise ConfigError(f"The fine-tuning strength must be >= 0. Got {strength}.")
    local._check_fitted()
    n_c = len(local.classes_)
    X, rows, y = _stack(features, labels, n_c, "fine_tuned_classifier")
    if known is None:
        k = np.ones_like(y)
    else:
        _, _, k = _stack(features, known, n_c, "fine_tuned_classifier")
    if not k.any():
        raise ConfigError("Fine-tuning found no labelled cell in the images given.")
    new = copy.deepcopy(local)
    Xs = (X - local.mean_) / local.scale_
    band = _row_bands(rows, local.bands)
    balanced = local.class_weight == "balanced"
    for c in range(n_c):
        for b in range(local.bands):
            sel = (band == b) & k[:, c]
            w0 = local.coef_[c, b]
            if not sel.any():
                continue
            g = _parameters(w0, local.cardinality)
            theta0 = np.linalg.lstsq(g, w0, rcond=None)[0] if g.shape[1] else np.zeros(0)
            theta, b1 = _refit(Xs[sel] @ g, y[sel, c], theta0, local.intercept_[c, b],
                               strength, balanced)  # fmt: skip
            new.coef_[c, b], new.intercept_[c, b] = g @ theta, b1
    return new


def fine_tuned(model: RegionMRF, features, labels, known=None, *, strength=DEFAULT_STRENGTH):
    """A copy of `model` whose local classifiers are `fine_tuned_classifier`; the MRF's
    settings (coupling, prior, inference) and the filter bank stay as they are."""
    model._check_fitted()
    new = copy.deepcopy(model)
    new.local_ = fine_tuned_classifier(model.local_, features, labels, known, strength=strength)
    return new


def labelled_cells(model: RegionMRF, images, pixel_labels):
    """(features, labels) of images with per-pixel `ObstacleClass` labels, per cell as
    `RegionMRF.fit` makes them."""
    names = model.classes_
    feats = [model._features(im) for im in images]
    labs = [cell_labels(y, model.filter_bank_.config.cell_px, names,
                        threshold=model.cell_threshold) for y in pixel_labels]  # fmt: skip
    return feats, labs


def photo_cell_labels(model: RegionMRF, image, blocked: bool, mask):
    """(features, labels, known) of one blocked/free photo (see the module's docstring):
    the cells whose centres lie in the manoeuvre `mask` (a `ManoeuvreMask`) are known."""
    features = model._features(image)
    h, w = features.shape[:2]
    ch, cw = _cell_hw(model.filter_bank_.config.cell_px)
    inside = mask.pixels(*np.shape(image)[:2])
    ys = np.minimum((np.arange(h) + 0.5) * ch, inside.shape[0] - 1).astype(int)
    xs = np.minimum((np.arange(w) + 0.5) * cw, inside.shape[1] - 1).astype(int)
    in_mask = inside[np.ix_(ys, xs)]
    n_c = len(model.classes_)
    labels = np.zeros((n_c, h, w), bool)
    known = np.zeros((n_c, h, w), bool)
    if blocked:
        likely = model.predict_proba(features).argmax(axis=0)
        for c in range(n_c):
            labels[c] = known[c] = in_mask & (likely == c)
    else:
        known[:] = in_mask
    return features, labels, known
