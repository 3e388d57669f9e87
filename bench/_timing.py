"""Timing helpers: alternate the candidates in rounds on one core and report medians."""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable


def pin_one_core() -> None:
    """Run on one core, as the figures are per core (no-op where unsupported)."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})


def rates(
    candidates: dict[str, Callable[[], None]], *, n: int, rounds: int = 5, warmup: int = 20
) -> dict[str, float]:
    """Median calls per second of each candidate, interleaving them round by round."""
    for fn in candidates.values():
        for _ in range(warmup):
            fn()
    samples: dict[str, list[float]] = {k: [] for k in candidates}
    for _ in range(rounds):
        for name, fn in candidates.items():
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            samples[name].append(n / (time.perf_counter() - t0))
    return {k: statistics.median(v) for k, v in samples.items()}
