"""The benchmark's protocol: which world seeds are for what, and rates with their intervals.

World seeds are split three ways, by world instance (a seed is a layout):

- **train** (0-49,999): everything development uses (collection, training, the notes' trials);
- **validation** (50,000-59,999): every choice (epochs, votes, weights, thresholds, guard
  settings) is made on these;
- **test** (90,000-99,999, reserved): no development run uses them; `visavoid benchmark`
  computes its test figures there, once, from the frozen configuration, and `--test-seed N`
  runs the same protocol from any other first seed.

>>> split_of(12), split_of(50_003), split_of(90_000)
('train', 'validation', 'test')
>>> wilson_interval(9, 10)
(0.5958, 0.9821)
"""

from __future__ import annotations

import math

#: world seeds of development: collection, training and the notes' trials
TRAIN_SEEDS = range(0, 50_000)
#: world seeds on which choices are made
VALIDATION_SEEDS = range(50_000, 60_000)
#: world seeds reserved for the benchmark's test figures
TEST_SEEDS = range(90_000, 100_000)


def split_of(world_seed: int) -> str:
    """ "train", "validation", "test", or "other" (seeds outside the three ranges)."""
    for name, seeds in (("train", TRAIN_SEEDS), ("validation", VALIDATION_SEEDS),
                        ("test", TEST_SEEDS)):  # fmt: skip
        if world_seed in seeds:
            return name
    return "other"


def reserved_warning(world_seeds, command: str) -> str | None:
    """The warning for a development command (`command`) that runs in reserved test seeds,
    or None when none of `world_seeds` is one."""
    hits = sorted(s for s in set(world_seeds) if s in TEST_SEEDS)
    if not hits:
        return None
    return (
        f"{command}: world seeds {hits[0]}-{hits[-1]} are in the benchmark's reserved test "
        f"range ({TEST_SEEDS.start}-{TEST_SEEDS.stop - 1}); make choices on validation seeds "
        f"({VALIDATION_SEEDS.start}-{VALIDATION_SEEDS.stop - 1}) and leave these to "
        f"`visavoid benchmark`."
    )


def wilson_interval(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score interval of a rate of `k` successes in `n` trials (95 % by default),
    rounded to 4 places; (0, 1) when `n` is 0.

    >>> wilson_interval(0, 20)
    (0.0, 0.1611)
    >>> wilson_interval(20, 20)
    (0.8389, 1.0)
    """
    if n < 0 or not 0 <= k <= max(n, 0):
        raise ValueError(f"A rate needs 0 <= k <= n; got k={k}, n={n}.")
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (round(max(0.0, centre - half), 4), round(min(1.0, centre + half), 4))


def rate(k: int, n: int) -> dict:
    """`{"rate", "k", "n", "low", "high"}`: a rate with its 95 % Wilson interval.

    >>> rate(3, 4)
    {'rate': 0.75, 'k': 3, 'n': 4, 'low': 0.3006, 'high': 0.9544}
    """
    low, high = wilson_interval(k, n)
    return {"rate": round(k / n, 4) if n else None, "k": int(k), "n": int(n),
            "low": low, "high": high}  # fmt: skip


def format_rate(r: dict) -> str:
    """ "85 % [78-90] (170/200)" for a `rate` record.

    >>> format_rate(rate(3, 4))
    '75 % [30-95] (3/4)'
    """
    if not r["n"]:
        return "n/a (0 trials)"
    return (
        f"{100 * r['rate']:.0f} % [{100 * r['low']:.0f}-{100 * r['high']:.0f}] ({r['k']}/{r['n']})"
    )


__all__ = [
    "TEST_SEEDS",
    "TRAIN_SEEDS",
    "VALIDATION_SEEDS",
    "format_rate",
    "rate",
    "reserved_warning",
    "split_of",
    "wilson_interval",
]
