"""The recovery network's scores and the training curve of `visavoid train nnoa`."""

from __future__ import annotations

import numpy as np

from visavoid.flow.metrics import plot_mse, recovery_scores


def test_missed_and_false_recoveries_are_counted_apart():
    truth = np.array([0, 0, 0, 0, 1, 1, 2, 2])
    predicted = np.array([0, 1, 0, 0, 1, 2, 2, 0])  # a false alarm; a wrong turn, a miss
    s = recovery_scores(truth, predicted)
    assert s == {"accuracy": 0.625, "recall": 0.5, "false_recovery": 0.25}
    assert recovery_scores([0, 0], [0, 2])["recall"] is None  # no recovery samples


def test_the_mse_curve_is_written(tmp_path):
    history = [{"epoch": e, "train_mse": 1 / e, "val_mse": 1.2 / e} for e in range(1, 6)]
    out = plot_mse(tmp_path / "mse.png", history)
    assert out.stat().st_size > 5000
