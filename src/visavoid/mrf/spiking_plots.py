"""The MRF paper's Figure 4: a spiking BP run over time (matplotlib, imported when plotting).

Left column: the local probabilities, the baseline labels (`p >= 0.5`) and the settled
spiking labels. Then one column per snapshot step, left to right: the μ units' membrane
potentials (top), where μ units spiked at that step (middle) and each node's spike count
so far (bottom). Under the maps, a raster of every node's μ spikes over the run and the
number of spikes per step, which show the paper's phases (warm-up, propagation, steady
state).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from visavoid.mrf.spiking import SpikingResult

PANEL_IN = 2  # inches per map panel
LOWER_IN = 3  # inches for the raster and the spikes-per-step plot together


@dataclass(frozen=True)
class SpikingFigure:
    """The file `plot_spiking_run` wrote and the arrays it drew, for checks and reuse.

    The figure is `PANEL_IN * (len(steps) + 1)` by `3 * PANEL_IN + LOWER_IN` inches at
    `dpi`, so `(PANEL_IN * (len(steps) + 1) * dpi, (3 * PANEL_IN + LOWER_IN) * dpi)` pixels.

    Attributes:
        path: the PNG written.
        steps: (K,) int snapshot steps (0-based), one column each.
        potentials: (K, H, W) int32 μ potentials at those steps.
        spikes: (K, H, W) uint8 μ spikes at those steps.
        counts: (K, H, W) int64 μ spikes of each node up to and including those steps.
        probability: (H, W) the local probabilities drawn in the left column.
        baseline: (H, W) bool, `probability >= 0.5`.
        labels: (H, W) bool, the spiking labels.
        raster: (H * W, T) uint8 μ spikes, one row per node (row-major node order).
        spikes_per_step: (T,) int64 μ spikes of the whole grid at each step.

    >>> import tempfile
    >>> from visavoid.mrf.spiking import run_spiking
    >>> p = np.full((4, 5), 0.1)
    >>> p[:, 3:] = 0.9
    >>> run = run_spiking(p, seed=0)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     fig = plot_spiking_run(f"{tmp}/fig4.png", run, p, n_snapshots=3, dpi=20)
    ...     fig.path.stat().st_size > 0, fig.potentials.shape
    (True, (3, 4, 5))
    """

    path: Path
    steps: np.ndarray
    potentials: np.ndarray
    spikes: np.ndarray
    counts: np.ndarray
    probability: np.ndarray
    baseline: np.ndarray
    labels: np.ndarray
    raster: np.ndarray
    spikes_per_step: np.ndarray


def snapshot_steps(n_steps: int, n_snapshots: int) -> np.ndarray:
    """Evenly spaced steps from the first to the last, without repeats.

    Args:
        n_steps: T, the steps of the run.
        n_snapshots: how many to pick (fewer when the run is shorter).

    Returns:
        (K,) int64 increasing steps in [0, T - 1].

    >>> snapshot_steps(100, 5).tolist()
    [0, 25, 50, 74, 99]
    """
    return np.unique(np.linspace(0, n_steps - 1, max(1, n_snapshots)).round().astype(np.int64))


def plot_spiking_run(
    path,
    result: SpikingResult,
    probability,
    *,
    steps=None,
    n_snapshots: int = 6,
    dpi: int = 80,
    title: str | None = None,
) -> SpikingFigure:
    """Write the paper's Figure 4 for one spiking run as a PNG, and return what it drew.

    Args:
        path: the PNG to write; missing folders are made.
        result: the run, from `run_spiking`.
        probability: (H, W) the local probabilities the run was given.
        steps: snapshot steps (0-based, within the run); by default `n_snapshots` evenly
            spaced from the first step to the last.
        n_snapshots: number of snapshot columns when `steps` is None.
        dpi: pixels per inch of the PNG.
        title: figure title; by default the steps, spikes and energy of the run.

    Returns:
        `SpikingFigure` with the path and every array drawn.

    Raises:
        ValueError: `probability` does not match the run's grid, or a step is outside it.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    p = np.asarray(probability, dtype=np.float64)
    n_steps, rows, cols = result.spikes.shape
    if p.shape != (rows, cols):
        raise ValueError(
            f"probability has shape {p.shape}, but the run is on a {rows}x{cols} grid; pass "
            "the probabilities the run was given."
        )
    steps = snapshot_steps(n_steps, n_snapshots) if steps is None else np.asarray(steps)
    steps = steps.astype(np.int64).ravel()
    if steps.size == 0 or steps.min() < 0 or steps.max() >= n_steps:
        raise ValueError(
            f"steps must be a non-empty list of steps in [0, {n_steps - 1}] (the run has "
            f"{n_steps} steps); got {steps.tolist()}."
        )
    counts_all = result.spike_counts
    data = SpikingFigure(
        path=Path(path),
        steps=steps,
        potentials=result.potentials[steps],
        spikes=result.spikes[steps],
        counts=counts_all[steps],
        probability=p,
        baseline=p >= 0.5,
        labels=result.labels,
        raster=result.spikes.reshape(n_steps, -1).T,
        spikes_per_step=result.spikes.reshape(n_steps, -1).sum(axis=1, dtype=np.int64),
    )

    n_cols = len(steps) + 1
    fig = Figure(figsize=(PANEL_IN * n_cols, 3 * PANEL_IN + LOWER_IN), dpi=dpi)
    grid = fig.add_gridspec(
        5, n_cols, height_ratios=[PANEL_IN] * 3 + [LOWER_IN * 0.6, LOWER_IN * 0.4]
    )
    z_max = max(1, int(result.potentials.max()))
    c_max = max(1, int(counts_all[-1].max()))
    left = (
        ("local P(obstacle)", data.probability, 1.0, "viridis"),
        ("baseline p >= 0.5", data.baseline, 1, "gray"),
        ("spiking labels", data.labels, 1, "gray"),
    )
    for row, (name, image, vmax, cmap) in enumerate(left):
        ax = fig.add_subplot(grid[row, 0])
        ax.imshow(image, vmin=0, vmax=vmax, cmap=cmap, interpolation="nearest")
        ax.set_title(name, fontsize=8)
        ax.set_axis_off()
    for k, step in enumerate(steps):
        for row, (image, vmax, cmap) in enumerate(
            (
                (data.potentials[k], z_max, "magma"),
                (data.spikes[k], 1, "gray"),
                (data.counts[k], c_max, "viridis"),
            )
        ):
            ax = fig.add_subplot(grid[row, k + 1])
            ax.imshow(image, vmin=0, vmax=vmax, cmap=cmap, interpolation="nearest")
            ax.set_axis_off()
            ax.set_title(f"{('potential', 'spikes', 'spike count')[row]}, step {step}", fontsize=8)
    ax = fig.add_subplot(grid[3, :])
    ax.imshow(
        data.raster,
        aspect="auto",
        cmap="gray_r",
        interpolation="nearest",
        extent=(-0.5, n_steps - 0.5, data.raster.shape[0] - 0.5, -0.5),
    )
    ax.set_ylabel("node", fontsize=8)
    ax.tick_params(labelsize=7, labelbottom=False)
    for step in steps:
        ax.axvline(step, color="tab:red", lw=0.6, alpha=0.6)
    ax = fig.add_subplot(grid[4, :], sharex=ax)
    ax.plot(np.arange(n_steps), data.spikes_per_step, lw=1)
    ax.set_xlabel("step", fontsize=8)
    ax.set_ylabel("spikes", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.set_xlim(-0.5, n_steps - 0.5)
    fig.suptitle(
        title
        or f"{n_steps} steps, {result.n_spikes} spikes, {result.energy_pj / 1e3:.1f} nJ"
        + ("" if result.settled else " (not settled)"),
        fontsize=9,
    )
    fig.subplots_adjust(left=0.04, right=0.99, top=0.93, bottom=0.06, hspace=0.25, wspace=0.08)
    data.path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(data.path, dpi=dpi)
    return data
