"""Full-batch RPROP training of `NNOA` on the paper's data size (target: under 2 minutes).

90,000 training samples of 1536 features (the paper's set after mirroring), float32, torch
on 2 threads, plus a 17,000-sample test set. The data are synthetic but structured like
flow fields: two 12x64 channels (as flow magnitude and angle) mixing four smooth patterns
(left and right obstacle looming, forward expansion, a side wall) with pixel noise; the
heading is a smooth function of the pattern strengths, plus label noise, rounded to 1 °/s.
The baseline is the floor of one epoch, run in the same process: the two passes over X
that no implementation can skip (`X @ W1` forward, `dZ1.T @ X` backward).

    python bench/bench_nnoa_train.py [--samples 90000] [--threads 2] [--max-epochs N] [--patience N]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

GRID = (12, 64)  # rows, columns of the flow grid: 2 * 12 * 64 = 1536 features


def make_data(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(X (n, 1536) float32 roughly in [-1, 1], heading (n,) °/s in [-15, 15])."""
    rows, cols = np.mgrid[0 : GRID[0], 0 : GRID[1]] / np.array(GRID)[:, None, None]

    def blob(r, c, s):
        return np.exp(-((rows - r) ** 2 + (cols - c) ** 2) / (2 * s**2)).ravel()

    patterns = np.stack(
        [
            np.concatenate([blob(0.8, 0.25, 0.15), blob(0.5, 0.2, 0.3) - 0.5]),  # left looming
            np.concatenate([blob(0.8, 0.75, 0.15), 0.5 - blob(0.5, 0.8, 0.3)]),  # right looming
            np.concatenate([blob(1.0, 0.5, 0.4), np.sign(cols - 0.5).ravel() * 0.3]),  # forward
            np.concatenate([blob(0.9, 0.0, 0.2), blob(0.9, 0.0, 0.2) * 0.5]),  # wall on the left
        ]
    ).astype(np.float32)
    z = rng.standard_normal((n, 4), dtype=np.float32)
    X = z @ (0.5 * patterns)
    X += rng.standard_normal(X.shape, dtype=np.float32) * np.float32(0.3)
    turn = np.tanh(0.7 * (z[:, 0] - z[:, 1]) + 0.3 * z[:, 3] * (z[:, 2] > 0))
    heading = np.round(15 * turn + rng.normal(0, 1.5, n))
    return X, np.clip(heading, -15, 15)


def floor_s(X: np.ndarray) -> float:
    """Median time of the two unavoidable passes over X of one epoch, s."""
    import torch

    Xt = torch.from_numpy(X)
    W, dZ = torch.randn(X.shape[1], 8), torch.randn(len(X), 8)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        Xt @ W
        dZ.T @ Xt
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--samples", type=int, default=90_000)
    parser.add_argument("--test-samples", type=int, default=17_000)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--max-epochs", type=int, default=None, help="default: NNOA's")
    parser.add_argument("--patience", type=int, default=None, help="default: NNOA's")
    args = parser.parse_args()

    import torch

    from visavoid.flow.nnoa import NNOA, within_tolerance

    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    X, y = make_data(args.samples + args.test_samples, rng)
    X_train, y_train = X[: args.samples], y[: args.samples]
    X_test, y_test = X[args.samples :], y[args.samples :]
    made_s = time.perf_counter() - t0
    print(f"data: {X_train.shape} train, {X_test.shape} test, made in {made_s:.1f} s")

    given = {"max_epochs": args.max_epochs, "patience": args.patience}
    model = NNOA(**{k: v for k, v in given.items() if v is not None})
    load = os.getloadavg()[0]
    t0, cpu0 = time.perf_counter(), time.process_time()
    model.fit(X_train, y_train)
    fit_s, cpu_s = time.perf_counter() - t0, time.process_time() - cpu0
    epochs = len(model.history_)
    floor = floor_s(X_train)
    best = model.history_[model.best_epoch_ - 1]
    print(
        f"fit: {epochs} epochs (best {model.best_epoch_}, max {model.max_epochs}) in "
        f"{fit_s:.1f} s, {fit_s / epochs:.3f} s/epoch on {args.threads} threads; "
        f"floor (two passes over X) {floor:.3f} s: {fit_s / epochs / floor:.2f}x the floor"
    )
    print(f"fit CPU time {cpu_s:.1f} s; load average {load:.2f} when it began")
    print(f"best epoch: train MSE {best['train_mse']:.4f}, val MSE {best['val_mse']:.4f}")
    print(
        f"within ±5 °/s: train {within_tolerance(y_train, model.predict(X_train)):.3f}, "
        f"test {within_tolerance(y_test, model.predict(X_test)):.3f} "
        "(the paper: 0.715 train, 0.796 test on real flow)"
    )
    x = X_test[:1]
    t0 = time.perf_counter()
    for _ in range(1000):
        model.predict(x)
    print(f"predict one sample (NumPy): {(time.perf_counter() - t0):.3f} ms per call")


if __name__ == "__main__":
    main()
