"""What `visavoid train nnoa` reports beside the heading accuracy (`nnoa.within_tolerance`):
how well a recovery network calls its recovery turns, and the training curve.

>>> s = recovery_scores([0, 0, 1, 2, 0], [0, 1, 1, 0, 0])
>>> s["accuracy"], s["recall"], s["false_recovery"]
(0.6, 0.5, 0.3333)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def recovery_scores(truth, predicted) -> dict[str, float | None]:
    """The recovery outputs against the labels (0: drive on, 1 and 2: turn left or right on
    the spot), over every sample.

    Returns:
        `accuracy` (share of samples with the right output), `recall` (share of the
        recovery samples called with the right turn: a miss is a collision in closed loop;
        None without recovery samples) and `false_recovery` (share of the driving samples
        called a recovery: a blind turn where the robot could drive on), each to 4 places.
    """
    truth, predicted = np.asarray(truth), np.asarray(predicted)
    drive = truth == 0
    hit = predicted[~drive] == truth[~drive]
    return {
        "accuracy": round(float((predicted == truth).mean()), 4),
        "recall": round(float(hit.mean()), 4) if hit.size else None,
        "false_recovery": round(float((predicted[drive] > 0).mean()), 4) if drive.any() else None,
    }


def plot_mse(path: Path, history: list[dict]) -> Path:
    """The training and validation MSE per epoch (log scale), written to `path`."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 3.5), dpi=110)
    ax = fig.add_subplot()
    epochs = [h["epoch"] for h in history]
    ax.plot(epochs, [h["train_mse"] for h in history], label="train")
    ax.plot(epochs, [h["val_mse"] for h in history], label="validation")
    ax.set_xlabel("epoch (one RPROP step)")
    ax.set_ylabel("MSE")
    ax.set_yscale("log")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    return Path(path)
