"""Learned models: NumPy in prediction, PyTorch imported only to train.

- `NNOA`: the optical-flow heading network (optical-flow paper), with its metrics
  `within_tolerance`, `error_histogram` and `plot_error_histogram`.

The names load on first use (`visavoid.models.NNOA`), so importing one model's module
(`visavoid.models.cnn`) does not import the others' dependencies (scikit-learn's base).
"""

from __future__ import annotations

import importlib

__all__ = [
    "NNOA",
    "CheckpointError",
    "ConvergenceWarning",
    "error_histogram",
    "nguyen_widrow",
    "plot_error_histogram",
    "within_tolerance",
]


def __getattr__(name: str):
    if name in __all__:
        return getattr(importlib.import_module("visavoid.models.nnoa"), name)
    raise AttributeError(f"module 'visavoid.models' has no attribute {name!r}")
