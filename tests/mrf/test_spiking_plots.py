"""The paper's Figure 4: the PNG is written at the stated size and draws the run's own data."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from visavoid.mrf.spiking import run_spiking
from visavoid.mrf.spiking_plots import (
    LOWER_IN,
    PANEL_IN,
    plot_spiking_run,
    snapshot_steps,
)


@pytest.fixture(scope="module")
def run_and_input():
    p = np.full((6, 8), 0.1)
    p[1:5, 4:7] = 0.9
    p[3, 1] = 0.7  # an isolated false positive, smoothed away
    return run_spiking(p, seed=0), p


def png_size(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def test_writes_a_png_of_the_stated_size(tmp_path, run_and_input):
    run, p = run_and_input
    fig = plot_spiking_run(tmp_path / "sub" / "fig4.png", run, p, n_snapshots=4, dpi=30)
    assert fig.path.stat().st_size > 1000
    assert png_size(fig.path) == (PANEL_IN * 5 * 30, (3 * PANEL_IN + LOWER_IN) * 30)


def test_draws_the_runs_own_arrays(tmp_path, run_and_input):
    run, p = run_and_input
    steps = [0, 5, run.n_steps - 1]
    fig = plot_spiking_run(tmp_path / "fig4.png", run, p, steps=steps, dpi=20)
    assert_array_equal(fig.steps, steps)
    assert_array_equal(fig.potentials, run.potentials[steps])
    assert_array_equal(fig.spikes, run.spikes[steps])
    assert_array_equal(fig.counts[-1], run.spikes.sum(axis=0))
    assert_array_equal(fig.counts[1], run.spikes[:6].sum(axis=0))
    assert_array_equal(fig.raster[3 * 8 + 5], run.spikes[:, 3, 5])
    assert_array_equal(fig.spikes_per_step, run.spikes.sum(axis=(1, 2)))
    assert_array_equal(fig.baseline, p >= 0.5)
    assert_array_equal(fig.labels, run.labels)
    assert fig.baseline[3, 1] and not fig.labels[3, 1]  # the figure shows the smoothing
    assert fig.spikes_per_step[0] == 0 < fig.spikes_per_step[-1]  # warm-up, then firing


def test_snapshot_steps_span_the_run_without_repeats():
    assert snapshot_steps(3, 6).tolist() == [0, 1, 2]
    assert snapshot_steps(61, 4).tolist() == [0, 20, 40, 60]


def test_rejects_mismatched_input_and_steps(tmp_path, run_and_input):
    run, p = run_and_input
    with pytest.raises(ValueError, match=r"shape \(3, 3\), but the run is on a 6x8 grid"):
        plot_spiking_run(tmp_path / "x.png", run, np.zeros((3, 3)))
    with pytest.raises(ValueError, match=rf"steps in \[0, {run.n_steps - 1}\]"):
        plot_spiking_run(tmp_path / "x.png", run, p, steps=[run.n_steps])
    assert not (tmp_path / "x.png").exists()
