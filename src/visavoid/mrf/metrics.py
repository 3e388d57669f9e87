"""Offline metrics of obstacle maps: per-class precision and recall, the 3x5 cell curve.

What the MRF paper reports (Section VI.A):

- **Table I**: precision and recall per obstacle class, in percent. `precision_recall`
  counts true and false positives over any boolean arrays (pixels or cells);
  `per_class_precision_recall` does it per class over a batch, optionally only over the
  images whose ground truth shows the class (the paper's per-class test images).
- **Figure 6**: "we discretized the lower region of each test image into a 3x5 grid of
  cells, and considered a cell to be ground-truth occupied if it contained at least 10%
  ground-truth obstacles", and swept the threshold on the predicted occupancy ratio.
  `cell_occupancy` gives each grid cell's obstacle fraction, `cell_pr_curve` the curve over
  the thresholds (a cell is predicted occupied when its predicted fraction is at least the
  threshold, so the predicted set shrinks as the threshold grows and recall never rises),
  and `plot_pr_curves` draws curves to a PNG.

The lower region is the bottom `lower_fraction` of the image rows (half by default; the
paper does not say how much). Grid boundaries are `round(k * size / n)`, so every pixel of
the region belongs to exactly one grid cell.

Precision is NaN when nothing is predicted and recall NaN when nothing is true; F1 is NaN
when either is.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class PRScore:
    """Counts and rates of one binary comparison.

    Attributes:
        tp, fp, fn, tn: true and false positives, false and true negatives.

    >>> s = precision_recall([1, 1, 0, 0], [1, 0, 1, 0])
    >>> (s.tp, s.fp, s.fn, s.tn), s.precision, s.recall, s.f1
    ((1, 1, 1, 1), 0.5, 0.5, 0.5)
    """

    tp: int
    fp: int
    fn: int
    tn: int

    @property
    def precision(self) -> float:
        """tp / (tp + fp); NaN when nothing is predicted positive."""
        return self.tp / (self.tp + self.fp) if self.tp + self.fp else math.nan

    @property
    def recall(self) -> float:
        """tp / (tp + fn); NaN when nothing is truly positive."""
        return self.tp / (self.tp + self.fn) if self.tp + self.fn else math.nan

    @property
    def f1(self) -> float:
        """Harmonic mean of precision and recall (NaN when either is)."""
        p, r = self.precision, self.recall
        if math.isnan(p) or math.isnan(r):
            return math.nan
        return 2 * p * r / (p + r) if p + r else 0.0

    @property
    def positive_rate(self) -> float:
        """Share of all items that are truly positive (the precision of chance)."""
        n = self.tp + self.fp + self.fn + self.tn
        return (self.tp + self.fn) / n if n else math.nan

    def __add__(self, other: PRScore) -> PRScore:
        return PRScore(
            self.tp + other.tp, self.fp + other.fp, self.fn + other.fn, self.tn + other.tn
        )

    def to_dict(self) -> dict:
        """Counts and rates, JSON-able (NaN as None)."""
        out = {"tp": self.tp, "fp": self.fp, "fn": self.fn, "tn": self.tn}
        for k in ("precision", "recall", "f1"):
            v = getattr(self, k)
            out[k] = None if math.isnan(v) else v
        return out


def precision_recall(pred, truth, *, mask=None) -> PRScore:
    """Count a predicted boolean map against the truth (any equal shapes).

    Args:
        pred: predicted positives, bool (or 0/1).
        truth: true positives, same shape.
        mask: where to count (same shape, bool), or None for everywhere.

    Returns:
        `PRScore`.

    Raises:
        ValueError: the shapes differ.
    """
    p, t = np.asarray(pred).astype(bool), np.asarray(truth).astype(bool)
    if p.shape != t.shape:
        raise ValueError(
            f"pred has shape {p.shape} but truth has shape {t.shape}; they must match."
        )
    if mask is not None:
        m = np.broadcast_to(np.asarray(mask, dtype=bool), p.shape)
        p, t = p[m], t[m]
    tp = int(np.count_nonzero(p & t))
    fp = int(np.count_nonzero(p & ~t))
    fn = int(np.count_nonzero(~p & t))
    return PRScore(tp, fp, fn, int(p.size) - tp - fp - fn)


def per_class_precision_recall(
    pred, truth, classes: Sequence[str], *, only_images_with_class: bool = False
) -> dict[str, PRScore]:
    """Precision and recall of each class over a batch.

    Args:
        pred: (N, C, H, W) bool predicted labels per class (pixels or cells).
        truth: (N, C, H, W) bool true labels.
        classes: C names, the keys of the result.
        only_images_with_class: count class c only over the images whose truth has some c
            (the paper's per-class test images: 63 of trees, 45 of buildings, ...).

    Returns:
        class name -> `PRScore`.

    >>> truth = np.zeros((2, 1, 2, 2), bool); truth[0, 0, 0] = True
    >>> pred = np.ones((2, 1, 2, 2), bool)
    >>> per_class_precision_recall(pred, truth, ["tree"])["tree"].precision
    0.25
    >>> only = per_class_precision_recall(pred, truth, ["tree"], only_images_with_class=True)
    >>> only["tree"].precision
    0.5
    """
    p, t = np.asarray(pred, dtype=bool), np.asarray(truth, dtype=bool)
    if p.shape != t.shape or p.ndim != 4 or p.shape[1] != len(classes):
        raise ValueError(
            f"pred and truth must both be (N, C, H, W) with C = {len(classes)} classes; got "
            f"{p.shape} and {t.shape}."
        )
    out = {}
    for c, name in enumerate(classes):
        keep = t[:, c].any(axis=(1, 2)) if only_images_with_class else np.ones(len(t), bool)
        out[name] = precision_recall(p[keep, c], t[keep, c])
    return out


def cells_to_pixels(cell_labels, cell_px, image_shape) -> np.ndarray:
    """Spread per-cell values over their pixels (the grid starts at the top-left pixel).

    Args:
        cell_labels: (..., h, w) per-cell values.
        cell_px: (height, width) of a cell, px, or an int.
        image_shape: (H, W) of the image; pixels past the last whole cell get 0 (False).

    Returns:
        (..., H, W) of the dtype of `cell_labels`.

    >>> cells_to_pixels(np.array([[1, 0]]), 2, (3, 4)).tolist()
    [[1, 1, 0, 0], [1, 1, 0, 0], [0, 0, 0, 0]]
    """
    a = np.asarray(cell_labels)
    ch, cw = (cell_px, cell_px) if isinstance(cell_px, (int, np.integer)) else cell_px
    big = np.repeat(np.repeat(a, ch, axis=-2), cw, axis=-1)
    height, width = image_shape
    out = np.zeros((*a.shape[:-2], height, width), dtype=a.dtype)
    h, w = min(height, big.shape[-2]), min(width, big.shape[-1])
    out[..., :h, :w] = big[..., :h, :w]
    return out


def _edges(size: int, n: int) -> np.ndarray:
    return np.round(np.arange(n + 1) * size / n).astype(int)


def cell_occupancy(masks, *, grid=(3, 5), lower_fraction: float = 0.5) -> np.ndarray:
    """Obstacle fraction of each cell of a grid over the lower part of each image.

    Args:
        masks: (H, W) or (N, H, W) obstacle masks, bool or float in [0, 1] (a float mask's
            cell mean is a soft occupancy).
        grid: (rows, cols) of the grid (the paper: 3x5).
        lower_fraction: the bottom share of the image rows the grid covers, in (0, 1].

    Returns:
        (rows, cols) or (N, rows, cols) float64 fractions in [0, 1].

    >>> m = np.zeros((4, 10), bool); m[3, 0] = True
    >>> cell_occupancy(m, grid=(2, 5)).tolist()
    [[0.0, 0.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0, 0.0]]
    """
    a = np.asarray(masks, dtype=np.float64)
    if a.ndim not in (2, 3):
        raise ValueError(f"masks must be (H, W) or (N, H, W); got shape {a.shape}.")
    if not 0.0 < lower_fraction <= 1.0:
        raise ValueError(f"lower_fraction must be in (0, 1]; got {lower_fraction!r}.")
    rows, cols = grid
    height, width = a.shape[-2:]
    top = height - round(lower_fraction * height)
    region = a[..., top:, :]
    if region.shape[-2] < rows or width < cols:
        raise ValueError(
            f"The lower {lower_fraction:g} of a {height}x{width} px image is smaller than a "
            f"{rows}x{cols} grid."
        )
    ry, rx = _edges(region.shape[-2], rows), _edges(width, cols)
    out = np.empty((*a.shape[:-2], rows, cols))
    for i in range(rows):
        for j in range(cols):
            out[..., i, j] = region[..., ry[i] : ry[i + 1], rx[j] : rx[j + 1]].mean(axis=(-2, -1))
    return out


@dataclass(frozen=True)
class PRCurve:
    """The cell metric's precision and recall at each occupancy threshold.

    Attributes:
        thresholds: (T,) ascending predicted-occupancy thresholds.
        precision, recall: (T,) float64 (NaN where undefined).
        tp, fp, fn: (T,) int64 counts of grid cells.

    >>> truth = np.zeros((1, 6, 5), bool); truth[0, 3:, 0] = True
    >>> c = cell_pr_curve(truth.astype(float), truth, thresholds=[0.0, 0.5, 1.0], grid=(3, 5))
    >>> c.recall.tolist(), c.precision.tolist()
    ([1.0, 1.0, 1.0], [0.2, 1.0, 1.0])
    """

    thresholds: np.ndarray
    precision: np.ndarray
    recall: np.ndarray
    tp: np.ndarray
    fp: np.ndarray
    fn: np.ndarray

    def to_dict(self) -> dict:
        """JSON-able lists (NaN as None)."""

        def clean(a):
            return [None if isinstance(v, float) and math.isnan(v) else v for v in a.tolist()]

        return {
            "thresholds": self.thresholds.tolist(),
            "precision": clean(self.precision),
            "recall": clean(self.recall),
            "tp": self.tp.tolist(),
            "fp": self.fp.tolist(),
            "fn": self.fn.tolist(),
        }


def cell_pr_curve(
    pred,
    truth,
    *,
    thresholds=None,
    grid=(3, 5),
    lower_fraction: float = 0.5,
    occupied_fraction: float = 0.10,
) -> PRCurve:
    """The paper's cell metric: precision and recall of occupied grid cells per threshold.

    A grid cell is truly occupied when at least `occupied_fraction` of its pixels are true
    obstacles, and predicted occupied at threshold t when at least t of its pixels are
    predicted obstacles (t = 0 predicts every cell).

    Args:
        pred: (N, H, W) predicted obstacle masks, bool or float in [0, 1].
        truth: (N, H, W) bool true obstacle masks.
        thresholds: ascending occupancy thresholds in [0, 1]; default 0, 0.05, ..., 1.
        grid, lower_fraction: as for `cell_occupancy`.
        occupied_fraction: truth's occupancy threshold (the paper: 10 %).

    Returns:
        `PRCurve`; its recall is non-increasing in the threshold.
    """
    p, t = np.asarray(pred), np.asarray(truth, dtype=bool)
    if p.shape != t.shape:
        raise ValueError(
            f"pred has shape {p.shape} but truth has shape {t.shape}; they must match."
        )
    th = np.linspace(0.0, 1.0, 21) if thresholds is None else np.asarray(thresholds, float)
    if th.ndim != 1 or np.any(np.diff(th) < 0):
        raise ValueError("thresholds must be a 1-D ascending sequence.")
    occ_pred = cell_occupancy(p, grid=grid, lower_fraction=lower_fraction).ravel()
    occ_true = cell_occupancy(t, grid=grid, lower_fraction=lower_fraction).ravel()
    true = occ_true >= occupied_fraction - 1e-12
    scores = [precision_recall(occ_pred >= x - 1e-12, true) for x in th]
    return PRCurve(
        thresholds=th,
        precision=np.round(np.array([s.precision for s in scores]), 4),
        recall=np.round(np.array([s.recall for s in scores]), 4),
        tp=np.array([s.tp for s in scores], dtype=np.int64),
        fp=np.array([s.fp for s in scores], dtype=np.int64),
        fn=np.array([s.fn for s in scores], dtype=np.int64),
    )


def plot_pr_curves(
    path, curves: Mapping[str, PRCurve], *, title: str | None = None, dpi: int = 100
) -> Path:
    """Draw precision against recall for each named curve into a PNG.

    Args:
        path: the PNG to write (folders are made).
        curves: legend label -> `PRCurve`.
        title: figure title.
        dpi: resolution.

    Returns:
        The path written.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(5, 4), dpi=dpi)
    try:
        for label, curve in curves.items():
            ok = ~(np.isnan(curve.precision) | np.isnan(curve.recall))
            ax.plot(curve.recall[ok], curve.precision[ok], marker="o", ms=3, label=label)
        ax.set_xlabel("recall")
        ax.set_ylabel("precision")
        ax.set_xlim(0, 1.02)
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower left")
        if title:
            ax.set_title(title)
        fig.tight_layout()
        fig.savefig(path)
    finally:
        plt.close(fig)
    return path


__all__ = [
    "PRCurve",
    "PRScore",
    "cell_occupancy",
    "cell_pr_curve",
    "cells_to_pixels",
    "per_class_precision_recall",
    "plot_pr_curves",
    "precision_recall",
]
