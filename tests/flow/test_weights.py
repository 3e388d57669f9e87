"""Weights analysis of NNOA: the neuron classes, the contour levels and the figures."""

from __future__ import annotations

import json

import numpy as np
import pytest

from visavoid.cli import analyze
from visavoid.flow.nnoa import NNOA
from visavoid.flow.weights import (
    classify_neurons,
    direction_contours,
    neuron_weights,
    save_analysis,
)

HEADINGS = np.arange(-15, 16)


def test_classes_follow_the_templates():
    rng = np.random.default_rng(0)
    w = np.stack(
        [
            np.exp(-(HEADINGS**2) / 20.0),  # peaked at 0 °/s: forward
            3.0 * HEADINGS + rng.normal(0, 1, 31),  # a strong ramp: left/right
            -0.3 * HEADINGS + rng.normal(0, 0.1, 31),  # a weak, reversed ramp
            rng.normal(0, 1, 31),  # noise
        ]
    )
    assert classify_neurons(w, HEADINGS) == [
        "forward",
        "strong left/right",
        "weak left/right",
        "scattered",
    ]


def test_contours_split_into_four_equal_ranges():
    levels = direction_contours(np.arange(12 * 64, dtype=float).reshape(12, 64))
    assert np.bincount(levels.ravel()).tolist() == [192, 192, 192, 192]
    assert levels[0, 0] == 0 and levels[-1, -1] == 3


@pytest.fixture(scope="module")
def model():
    rng = np.random.default_rng(1)
    X = rng.normal(0, 1, (300, 1536)).astype(np.float32)
    y = np.clip(np.round(10 * X[:, :32].mean(1) * 5), -15, 15)
    return NNOA(max_epochs=20, seed=0).fit(X, y)


def test_analysis_writes_the_figures_and_table(tmp_path, model, capsys):
    w = neuron_weights(model)
    assert w["magnitude"].shape == (8, 12, 64) and w["output"].shape == (8, 31)
    # the layout: feature 768 + 64 is the direction of row 1, column 0
    np.testing.assert_array_equal(w["direction"][:, 1, 0], model.W1_[768 + 64])
    result = save_analysis(model, tmp_path / "a")
    assert sum(result["table1"].values()) == 8 and len(result["neurons"]) == 8
    for k in range(1, 9):
        assert (tmp_path / "a" / f"hinton_neuron{k}.png").stat().st_size > 5_000
    assert json.loads((tmp_path / "a" / "neurons.json").read_text()) == result
    model.save(tmp_path / "m")
    printed = analyze.run(analyze.Config(model=tmp_path / "m", out=tmp_path / "b"))
    assert printed == result and "Table" not in capsys.readouterr().err


def test_analysis_needs_flow_features():
    small = NNOA(max_epochs=5).fit(np.zeros((20, 10), np.float32) + np.arange(10), np.zeros(20))
    with pytest.raises(ValueError, match="needs the 1536 polar flow features"):
        neuron_weights(small)
