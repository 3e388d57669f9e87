"""The optical-flow paper's weights analysis (Section 7) of a trained NNOA network.

For each hidden neuron: its input weights from flow magnitude and from flow direction laid
out on the joined 64x12 image of both cameras, and its output weights over the 31 headings,
as Hinton-style diagrams (square size = |weight|, dark = positive, light = negative, as the
paper's Figure 11); the direction weights sorted into four ranges as a contour image (red,
blue, yellow, green from largest to smallest); and each neuron's class as in the paper's
Table 1: forward, strong left/right, weak left/right or scattered.

The paper classified its neurons by eye. Here a neuron's output weights `w` over headings `h`
are compared with two templates: a forward template (`-|h|`, peaked at 0 °/s) and a
left/right template (`h`, a ramp). With `r_f` and `r_lr` the correlations, the neuron is
*scattered* when neither exceeds `min_correlation`, *forward* when `|r_f| > |r_lr|`, and
otherwise *left/right*, *strong* when the norm of its output weights is at least the median
over the left/right neurons, else *weak*.

>>> w2 = np.stack([-np.abs(np.arange(-15, 16)), np.arange(-15, 16) * 2.0,
...                np.arange(-15, 16) * 0.5, np.sin(np.arange(31) * 2.3)])
>>> classify_neurons(w2, np.arange(-15, 16))
['forward', 'strong left/right', 'weak left/right', 'scattered']
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from visavoid.errors import ConfigError

ROWS, COLS = 12, 64  #: the joined flow image of both cameras
CLASSES = ("forward", "strong left/right", "weak left/right", "scattered")


def neuron_weights(model) -> dict[str, np.ndarray]:
    """Split a fitted NNOA's weights: `magnitude` and `direction` (H, 12, 64) input weights,
    `output` (H, 31) weights to the heading outputs (recovery outputs left out)."""
    W1, W2 = np.asarray(model.W1_), np.asarray(model.W2_)
    if W1.shape[0] != 2 * ROWS * COLS:
        raise ConfigError(
            f"The model takes {W1.shape[0]} features; the weights analysis needs "
            f"the 1536 polar flow features of a 64x12 field."
        )
    per_neuron = W1.T.reshape(-1, 2, ROWS, COLS)
    n_headings = len(model.headings_deg_s_)
    return {
        "magnitude": per_neuron[:, 0],
        "direction": per_neuron[:, 1],
        "output": W2[:, :n_headings],
    }


def classify_neurons(
    output_weights: np.ndarray, headings_deg_s: np.ndarray, *, min_correlation: float = 0.5
) -> list[str]:
    """The Table 1 class of each hidden neuron from its (H, n_headings) output weights."""
    h = np.asarray(headings_deg_s, dtype=float)
    templates = np.stack([-np.abs(h), h])
    w = np.asarray(output_weights, dtype=float)
    wc = w - w.mean(axis=1, keepdims=True)
    tc = templates - templates.mean(axis=1, keepdims=True)
    denom = np.linalg.norm(wc, axis=1)[:, None] * np.linalg.norm(tc, axis=1)[None] + 1e-12
    r = (wc @ tc.T) / denom  # (H, 2): forward, left/right
    norms = np.linalg.norm(w, axis=1)
    lr = (np.abs(r).max(axis=1) >= min_correlation) & (np.abs(r[:, 1]) >= np.abs(r[:, 0]))
    median = np.median(norms[lr]) if lr.any() else 0.0
    out = []
    for k in range(len(w)):
        if np.abs(r[k]).max() < min_correlation:
            out.append("scattered")
        elif abs(r[k, 0]) > abs(r[k, 1]):
            out.append("forward")
        else:
            out.append("strong left/right" if norms[k] >= median else "weak left/right")
    return out


def direction_contours(direction: np.ndarray) -> np.ndarray:
    """(12, 64) int levels 0-3 of one neuron's direction weights, 3 = largest quarter."""
    edges = np.quantile(direction, [0.25, 0.5, 0.75])
    return np.searchsorted(edges, direction, side="right")


def _hinton(ax, w: np.ndarray, scale: float) -> None:
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Rectangle

    rows, cols = w.shape
    ax.set_facecolor("#bbbbbb")
    side = 0.95 * np.sqrt(np.minimum(1.0, np.abs(w) / scale))
    ii, jj = np.indices(w.shape)
    boxes = [
        Rectangle((j - s / 2, rows - 1 - i - s / 2), s, s)
        for i, j, s in zip(ii.ravel(), jj.ravel(), side.ravel(), strict=True)
    ]
    colours = np.where(w.ravel() > 0, "black", "#ffef9a")
    ax.add_collection(PatchCollection(boxes, facecolors=colours, edgecolors="none"))
    ax.set_xlim(-0.5, cols - 0.5)
    ax.set_ylim(-0.5, rows - 0.5)
    ax.set_aspect("equal")
    ax.set_xticks([0, cols // 4 - 1, cols // 2 - 1, 3 * cols // 4 - 1, cols - 1])
    ax.set_yticks([])


def save_analysis(model, out: str | Path) -> dict:
    """Write `hinton_neuron<k>.png` per hidden neuron, `contours.png` and `neurons.json`
    (the Table 1 counts and each neuron's class); return the JSON content."""
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    w = neuron_weights(model)
    classes = classify_neurons(w["output"], model.headings_deg_s_)
    n = len(classes)
    for k in range(n):
        fig, axes = plt.subplots(
            3, 1, figsize=(10, 5.5), dpi=100, gridspec_kw={"height_ratios": [12, 12, 3]}
        )
        scale = np.abs(w["magnitude"][k]).max() + 1e-12
        _hinton(axes[0], w["magnitude"][k], scale)
        axes[0].set_title(f"neuron {k + 1} ({classes[k]}): weights from flow magnitude")
        _hinton(axes[1], w["direction"][k], scale)
        axes[1].set_title("weights from flow direction (same scale)")
        _hinton(axes[2], w["output"][k][None], np.abs(w["output"][k]).max() + 1e-12)
        axes[2].set_title("weights to the heading outputs, -15 ... +15 °/s (+ turns left)")
        fig.tight_layout()
        fig.savefig(out / f"hinton_neuron{k + 1}.png")
        plt.close(fig)
    from matplotlib.colors import ListedColormap

    fig, axes = plt.subplots(n, 1, figsize=(8, 1.6 * n), dpi=100, squeeze=False)
    cmap = ListedColormap(["green", "yellow", "blue", "red"])  # smallest ... largest
    for k in range(n):
        axes[k, 0].imshow(direction_contours(w["direction"][k]), cmap=cmap, vmin=0, vmax=3)
        axes[k, 0].set_title(f"neuron {k + 1} ({classes[k]}): direction weight ranges", fontsize=9)
        axes[k, 0].axis("off")
    fig.tight_layout()
    fig.savefig(out / "contours.png")
    plt.close(fig)
    table = {c: classes.count(c) for c in CLASSES}
    result = {
        "table1": table,
        "neurons": classes,
        "direction_to_magnitude_weight_ratio": round(
            float(np.abs(w["direction"]).mean() / (np.abs(w["magnitude"]).mean() + 1e-12)), 4
        ),
    }
    (out / "neurons.json").write_text(json.dumps(result, indent=1) + "\n")
    return result
