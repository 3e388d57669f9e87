"""Texture filter bank: the vectorised transform against the explicit per-cell loop reference.

One RGB image (a seeded random texture; 320x240 by default), the default `FilterBank` (14
filters on 8x8 cells: 40x30 cells x 59 features at 320x240). Prints the vectorised `transform`
time, the time of the per-cell loop reference (`_reference_transform`, float64, loops over cells
and filters) on the same image in the same process, their ratio and their largest difference;
and, for the Gabor stage alone, the shared-DFT path `transform` uses against one `cv2.filter2D`
call per kernel. One core, `cv2.setNumThreads(1)`, medians over rounds.

    python bench/bench_filter_bank.py [--size 320x240] [--rounds 5] [--reference-runs 1]
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _timing import pin_one_core, rates


def texture(height: int, width: int, seed: int) -> np.ndarray:
    """Sinusoids of 4-40 px wavelengths in random directions plus noise: (H, W, 3) uint8."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:height, 0:width].astype(np.float64)
    image = np.zeros((height, width, 3))
    for _ in range(30):
        k, a = 2 * np.pi / rng.uniform(4, 40), rng.uniform(0, 2 * np.pi)
        wave = np.sin(k * (np.cos(a) * x + np.sin(a) * y) + rng.uniform(0, 2 * np.pi))
        image += wave[..., None] * rng.uniform(0.2, 1.0, 3)
    image += rng.normal(0, 0.5, image.shape)
    return np.clip(128 + 12 * image, 0, 255).astype(np.uint8)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", default="320x240", help="image width x height, px")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--reference-runs", type=int, default=1)
    args = parser.parse_args()
    pin_one_core()

    import cv2

    from visavoid.mrf.filter_bank import FilterBank, _reference_transform

    cv2.setNumThreads(1)
    bank = FilterBank()
    width, height = (int(v) for v in args.size.lower().split("x"))
    image = texture(height, width, seed=0)
    features = bank.transform(image)

    vectorised = rates({"transform": lambda: bank.transform(image)}, n=10, rounds=args.rounds)
    vectorised_ms = 1e3 / vectorised["transform"]
    reference_s = []
    for _ in range(args.reference_runs):
        t0 = time.perf_counter()
        reference = _reference_transform(bank, image)
        reference_s.append(time.perf_counter() - t0)
    reference_ms = 1e3 * statistics.median(reference_s)

    grey = cv2.cvtColor(image.astype(np.float32) / 255, cv2.COLOR_RGB2GRAY)
    gabors = [k.astype(np.float32) for n, k in bank.filters().items() if n.startswith("gabor")]
    n_gabor = len(gabors)

    def shared_dft() -> None:
        for _ in itertools.islice(bank._responses(grey), n_gabor):
            pass

    def filter2d() -> None:
        for kernel in gabors:
            cv2.filter2D(grey, cv2.CV_32F, kernel, borderType=cv2.BORDER_REFLECT_101)

    gabor = rates({"shared_dft": shared_dft, "filter2d": filter2d}, n=10, rounds=args.rounds)

    print(f"image {width}x{height}, {bank.config.n_filters} filters, features {features.shape}")
    print(f"vectorised transform:     {vectorised_ms:8.2f} ms")
    print(f"per-cell loop reference:  {reference_ms:8.1f} ms")
    print(f"ratio reference / vectorised: {reference_ms / vectorised_ms:.0f}x")
    print(f"largest difference: {np.abs(features - reference).max():.2e}")
    print(
        f"Gabor stage ({n_gabor} kernels): shared DFT {1e3 / gabor['shared_dft']:.2f} ms, "
        f"filter2D {1e3 / gabor['filter2d']:.2f} ms, "
        f"ratio {gabor['shared_dft'] / gabor['filter2d']:.2f}x"
    )


if __name__ == "__main__":
    main()
