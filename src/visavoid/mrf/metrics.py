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
  and `plot_pr_curves` draws curves to a PNG; `any_cell_pr_curve` is the curve of any
  obstacle, of per-class maps OR-ed over the classes.
- **The report of `visavoid train mrf`**: `class_masks` makes the per-class truth of label
  images, `held_out_maps` runs a fitted region model over held-out images (its local,
  prior-shifted and MRF cell labels, spikes, energy and time per image), `class_scores`
  assembles one row of Table I (per class, their average and any obstacle) over all the
  images or, as the paper counts, only over the images showing each class,
  `chance_scores` the row of a chance labelling, `mean_f1` the score that picks the MRF's
  settings on validation images, `paper_rows` the paper's own rows, and `markdown_rows`
  formats rows as a markdown table of percent.

**All images or only those showing the class.** Counted only over the images whose truth
shows class c, a classifier's false positives on every other image are left out: on the
rendered worlds (`visavoid train mrf --images 240`) the full MRF's fence labels have 88.8 %
precision counted that way and 57.8 % over all 56 test images, its pole labels 64.3 % and
44.1 %. `visavoid train mrf` reports both, with all images as its headline.

The lower region is the bottom `lower_fraction` of the image rows (half by default; the
paper does not say how much). Grid boundaries are `round(k * size / n)`, so every pixel of
the region belongs to exactly one grid cell.

Precision is NaN when nothing is predicted and recall NaN when nothing is true; F1 is NaN
when either is.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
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


def any_cell_pr_curve(pred_px, truth_px, **options) -> PRCurve:
    """`cell_pr_curve` of any obstacle: per-class maps OR-ed over the classes first.

    Args:
        pred_px: (N, C, H, W) predicted obstacle maps per class, bool or float in [0, 1].
        truth_px: (N, C, H, W) bool true maps per class.
        **options: `cell_pr_curve`'s keywords (thresholds, grid, ...).

    Returns:
        `PRCurve` over the grid cells of the N images.

    >>> truth = np.zeros((1, 2, 6, 5), bool); truth[0, 0, 3, 0] = truth[0, 1, 4, 1] = True
    >>> pred = truth[:, ::-1]  # both obstacles found, each under the other class
    >>> c = any_cell_pr_curve(pred, truth, thresholds=[0.5])
    >>> c.tp.tolist(), c.fp.tolist()
    ([2], [0])
    """
    return cell_pr_curve(
        np.asarray(pred_px).any(axis=1), np.asarray(truth_px).any(axis=1), **options
    )


#: the obstacle classes of the paper's Table I
TABLE_CLASSES = ("tree", "building", "fence", "pole")


def class_masks(labels, classes: Sequence[str]) -> np.ndarray:
    """The per-class truth of label images: where each class's pixels are.

    Args:
        labels: (N, H, W) integer class values per pixel (`region_mrf.class_value`).
        classes: C class names.

    Returns:
        (N, C, H, W) bool, channel c true on the pixels of `classes[c]`.

    >>> from visavoid.mrf.region_mrf import class_value
    >>> labels = np.zeros((1, 1, 3), np.int64)  # free space, 0
    >>> labels[0, 0, 1] = int(class_value("pole"))
    >>> class_masks(labels, ["pole", "tree"]).astype(int).tolist()
    [[[[0, 1, 0]], [[0, 0, 0]]]]
    """
    from visavoid.mrf.region_mrf import class_value

    labels = np.asarray(labels)
    return np.stack([labels == int(class_value(c)) for c in classes], axis=1)


def class_scores(
    pred_px, truth_px, classes: Sequence[str], *, only_images_with_class: bool = True
) -> dict:
    """One row of Table I: pixel precision and recall of predicted maps against the truth.

    Args:
        pred_px: (N, C, H, W) bool predicted pixel maps per class.
        truth_px: (N, C, H, W) bool true pixel maps (`class_masks`).
        classes: the C class names.
        only_images_with_class: score class c over the images whose truth shows c (the
            paper's per-class test images), or over all N images (False: false positives
            on images without the class count too).

    Returns:
        JSON-able: per class, `PRScore.to_dict()` over the images counted; `average`, the
        mean precision and recall over the classes shown (an undefined precision counting
        0; None when no class shows); `any`, the OR-combined map against every obstacle
        pixel of every image (the same either way).

    >>> truth = np.zeros((2, 2, 1, 2), bool); truth[0, 0, 0, 0] = True
    >>> pred = np.zeros_like(truth); pred[:, 0, 0, :] = True  # class a everywhere, b never
    >>> s = class_scores(pred, truth, ["a", "b"])
    >>> s["a"]["precision"], s["b"]["recall"], s["average"], s["any"]["precision"]
    (0.5, None, {'precision': 0.5, 'recall': 1.0}, 0.25)
    >>> class_scores(pred, truth, ["a", "b"], only_images_with_class=False)["a"]["precision"]
    0.25
    """
    pred_px, truth_px = np.asarray(pred_px), np.asarray(truth_px)
    per = per_class_precision_recall(
        pred_px, truth_px, classes, only_images_with_class=only_images_with_class
    )
    out = {k: v.to_dict() for k, v in per.items()}

    def zero(x):
        return 0.0 if math.isnan(x) else x

    shown = [per[c] for c in classes if per[c].tp + per[c].fn]
    out["average"] = {
        "precision": float(np.mean([zero(v.precision) for v in shown])) if shown else None,
        "recall": float(np.mean([v.recall for v in shown])) if shown else None,
    }
    out["any"] = precision_recall(pred_px.any(axis=1), truth_px.any(axis=1)).to_dict()
    return out


def chance_scores(
    train_truth_px, truth_px, classes: Sequence[str], *, only_images_with_class: bool
) -> dict:
    """The Table I row of chance, exactly: its expected precision and recall, no draw.

    Chance labels each pixel with a class drawn from the training images' pixel frequencies
    (q_c of the pixels are class c), independently of the image. Over any set of scored
    pixels its expected true positives of class c are q_c times the true c pixels and its
    predictions q_c times all pixels, so (to within the sampling noise of one draw, under
    0.1 point on a 24-image test set) its precision is the share of c among the scored
    pixels and its recall is q_c. Given exactly, the row needs no seed.

    Args:
        train_truth_px: (N_train, C, H, W) bool true maps of the training images.
        truth_px: (N, C, H', W') bool true maps of the scored images.
        classes: the C class names.
        only_images_with_class: score class c only over the images whose truth shows c, as
            `class_scores`.

    Returns:
        As `class_scores`, per class, `average` and `any` (the OR map: predicted with
        probability sum q_c), but each entry holds `precision`, `recall` and `f1` only (None
        where undefined: nothing predicted for q_c = 0, nothing true).

    >>> train = np.zeros((1, 2, 1, 4), bool); train[0, 0, 0, 0] = True  # a: 1/4, b: 0
    >>> test = np.zeros((2, 2, 1, 2), bool); test[0, 0, 0, :] = True  # a: 2 of 4 pixels
    >>> s = chance_scores(train, test, ["a", "b"], only_images_with_class=False)
    >>> s["a"]["precision"], s["a"]["recall"], s["b"]["precision"], s["any"]["recall"]
    (0.5, 0.25, None, 0.25)
    >>> chance_scores(train, test, ["a", "b"], only_images_with_class=True)["a"]["precision"]
    1.0
    """
    train_t, t = np.asarray(train_truth_px, dtype=bool), np.asarray(truth_px, dtype=bool)
    for name, a in (("train_truth_px", train_t), ("truth_px", t)):
        if a.ndim != 4 or a.shape[1] != len(classes):
            raise ValueError(
                f"{name} must be (N, C, H, W) with C = {len(classes)} classes; got {a.shape}."
            )
    rate = train_t.mean(axis=(0, 2, 3))  # (C,) q_c

    def entry(share: float, q: float, n_true: int) -> dict:
        p = share if q > 0 else math.nan
        r = q if n_true else math.nan
        f1 = math.nan if math.isnan(p) or math.isnan(r) else (2 * p * r / (p + r) if p + r else 0.0)
        return {k: None if math.isnan(v) else float(v) for k, v in
                (("precision", p), ("recall", r), ("f1", f1))}  # fmt: skip

    out, shown = {}, []
    for c, name in enumerate(classes):
        keep = t[:, c].any(axis=(1, 2)) if only_images_with_class else np.ones(len(t), bool)
        n_true, n_px = int(t[keep, c].sum()), int(t[keep, c].size)
        out[name] = entry(n_true / n_px if n_px else math.nan, float(rate[c]), n_true)
        if n_true:
            shown.append(out[name])
    out["average"] = {
        "precision": float(np.mean([e["precision"] or 0.0 for e in shown])) if shown else None,
        "recall": float(np.mean([e["recall"] for e in shown])) if shown else None,
    }
    any_true = t.any(axis=1)
    out["any"] = entry(float(any_true.mean()), float(rate.sum()), int(any_true.sum()))
    return out


def mean_f1(row: Mapping[str, dict], classes: Sequence[str]) -> float:
    """The mean pixel F1 over the classes of a Table I row (`class_scores`) that show in the
    truth: the one number `visavoid train mrf` compares settings by on validation images.

    An undefined precision (nothing predicted) gives F1 0; NaN when no class shows.

    >>> mean_f1({"a": {"precision": 0.5, "recall": 0.5}, "b": {"precision": None,
    ...          "recall": 1.0}, "c": {"precision": None, "recall": None}}, ["a", "b", "c"])
    0.25
    """
    f1 = []
    for c in classes:
        p, r = row[c].get("precision"), row[c].get("recall")
        if r is None:
            continue  # the class does not show
        p = p or 0.0
        f1.append(2 * p * r / (p + r) if p + r else 0.0)
    return float(np.mean(f1)) if f1 else math.nan


#: The paper's Table I (MRF paper, Section VI.A), percent as fractions, full cardinality
#: ("110"): per class and the average over the classes; its test images are 20 % of 120.
PAPER_TABLE_I = {
    "chance": {"tree": (0.507, 0.520), "building": (0.701, 0.653), "fence": (0.289, 0.215),
               "pole": (0.054, 0.044), "average": (0.293, 0.264)},
    "local only, one model": {"tree": (0.800, 0.815), "building": (0.836, 0.910),
                              "fence": (0.615, 0.926), "pole": (0.566, 0.947),
                              "average": (0.718, 0.882)},
    "local only, spatially varying": {"tree": (0.759, 0.855), "building": (0.912, 0.861),
                                      "fence": (0.803, 0.921), "pole": (0.540, 0.867),
                                      "average": (0.754, 0.876)},
    "full MRF, one model": {"tree": (0.798, 0.948), "building": (0.890, 0.942),
                            "fence": (0.821, 0.874), "pole": (0.808, 0.917),
                            "average": (0.822, 0.923)},
    "full MRF, spatially varying": {"tree": (0.819, 0.940), "building": (0.877, 0.963),
                                    "fence": (0.950, 0.940), "pole": (0.631, 0.901),
                                    "average": (0.819, 0.936)},
}  # fmt: skip


def paper_rows(classes: Sequence[str], *, bands: int) -> dict[str, dict]:
    """The paper's Table I rows to set beside a model's: chance, local only and full MRF,
    of its spatially varying models when `bands` > 1, else of its one model.

    Returns:
        Row name ("paper: ...") -> per class, `average` and `any`, each `{"precision",
        "recall"}` (empty for a class the paper has not, for `any`, which it does not give,
        and for `average` unless `classes` are the paper's four, which it averages): the
        form `markdown_rows` reads.

    >>> rows = paper_rows(TABLE_CLASSES, bands=3)
    >>> list(rows)[2], rows["paper: full MRF, spatially varying"]["average"]
    ('paper: full MRF, spatially varying', {'precision': 0.819, 'recall': 0.936})
    >>> chance = paper_rows(["pole", "car"], bands=3)["paper: chance"]
    >>> chance["pole"], chance["car"], chance["average"]
    ({'precision': 0.054, 'recall': 0.044}, {}, {})
    """
    kind = "spatially varying" if bands > 1 else "one model"
    out = {}
    for name in ("chance", f"local only, {kind}", f"full MRF, {kind}"):
        paper = PAPER_TABLE_I[name]
        row = {}
        for c in (*classes, "average", "any"):
            given = c in paper and (c != "average" or set(classes) == set(TABLE_CLASSES))
            row[c] = dict(zip(("precision", "recall"), paper[c], strict=True)) if given else {}
        out[f"paper: {name}"] = row
    return out


def markdown_rows(rows: Mapping[str, dict], classes: Sequence[str]) -> str:
    """Table I rows (name -> `class_scores`) as a markdown table of percent, one decimal
    ("-" where undefined): P and R per class, their average and any obstacle.

    >>> row = {c: {"precision": 0.5, "recall": None} for c in ("a", "average", "any")}
    >>> print(markdown_rows({"mrf": row}, ["a"]))
    | algorithm | a P | a R | average P | average R | any P | any R |
    |---|---|---|---|---|---|---|
    | mrf | 50.0 | - | 50.0 | - | 50.0 | - |
    """

    def pct(v):
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * v:.1f}"

    head = ["algorithm"] + [f"{c} {k}" for c in (*classes, "average", "any") for k in "PR"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, s in rows.items():
        cells = [name]
        for c in (*classes, "average", "any"):
            cells += [pct(s[c].get("precision")), pct(s[c].get("recall"))]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


@dataclass(frozen=True)
class HeldOutMaps:
    """What a fitted region model predicts on held-out images (`held_out_maps`).

    Attributes:
        local: (N, C, h, w) bool cell labels of the local classifiers alone.
        shifted: (N, C, h, w) bool local labels with the prior added to their log-odds
            (`region_mrf.shift_log_odds`, probability at least 0.5).
        smoothed: (N, C, h, w) bool cell labels after the MRF.
        spikes: per image, the spiking network's spike count (empty without it).
        energy_j: per image, its energy estimate, J (empty without it).
        inference_ms: per image, the wall time of `predict`, ms.

    >>> cells = np.zeros((2, 1, 1, 1), bool)
    >>> maps = HeldOutMaps(cells, cells, cells, [10, 30], [1e-9, 3e-9], [2.0, 4.0])
    >>> maps.mean_spikes, round(maps.mean_energy_j * 1e9, 6), maps.median_inference_ms
    (20.0, 2.0, 3.0)
    """

    local: np.ndarray
    shifted: np.ndarray
    smoothed: np.ndarray
    spikes: list[int] = field(default_factory=list)
    energy_j: list[float] = field(default_factory=list)
    inference_ms: list[float] = field(default_factory=list)

    @property
    def median_inference_ms(self) -> float:
        """Median over the images of `inference_ms`."""
        return float(np.median(self.inference_ms))

    @property
    def mean_spikes(self) -> float:
        """Mean over the images of `spikes` (NaN without the spiking network)."""
        return float(np.mean(self.spikes)) if self.spikes else math.nan

    @property
    def mean_energy_j(self) -> float:
        """Mean over the images of `energy_j`, J (NaN without the spiking network)."""
        return float(np.mean(self.energy_j)) if self.energy_j else math.nan


def held_out_maps(model, features, prior_log_odds: float = 0.0) -> HeldOutMaps:
    """Run a fitted `RegionMRF` over held-out images, one at a time, timing each.

    Args:
        model: a fitted `RegionMRF`.
        features: per image, its (h, w, F) cell features (`model.filter_bank_.transform`).
        prior_log_odds: added to each cell's log-odds for `HeldOutMaps.shifted`, nats (the
            prior the MRF adds, to score the local labels at it).

    Returns:
        `HeldOutMaps`. A `ConvergenceWarning` of the MRF's inference is passed on.
    """
    import time

    from visavoid.mrf.region_mrf import shift_log_odds

    local, shifted, smoothed, spikes, energy_j, inference_ms = [], [], [], [], [], []
    for f in features:
        t = time.perf_counter()
        out = model.predict(f)
        inference_ms.append(1e3 * (time.perf_counter() - t))
        local.append(out.local_labels)
        shifted.append(shift_log_odds(out.probability, prior_log_odds) >= 0.5)
        smoothed.append(out.labels)
        if out.n_spikes is not None:
            spikes.append(out.n_spikes)
            energy_j.append(out.energy_pj * 1e-12)
    return HeldOutMaps(
        np.stack(local), np.stack(shifted), np.stack(smoothed), spikes, energy_j, inference_ms
    )


__all__ = [
    "PAPER_TABLE_I",
    "TABLE_CLASSES",
    "HeldOutMaps",
    "PRCurve",
    "PRScore",
    "any_cell_pr_curve",
    "cell_occupancy",
    "cell_pr_curve",
    "cells_to_pixels",
    "chance_scores",
    "class_masks",
    "class_scores",
    "held_out_maps",
    "markdown_rows",
    "mean_f1",
    "paper_rows",
    "per_class_precision_recall",
    "plot_pr_curves",
    "precision_recall",
]
