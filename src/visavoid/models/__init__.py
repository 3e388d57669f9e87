"""Learned models: NumPy in prediction, PyTorch imported only to train.

- `NNOA`: the optical-flow heading network (optical-flow paper), with its metrics
  `within_tolerance`, `error_histogram` and `plot_error_histogram`.
"""

from visavoid.models.nnoa import (
    NNOA,
    CheckpointError,
    ConvergenceWarning,
    error_histogram,
    nguyen_widrow,
    plot_error_histogram,
    within_tolerance,
)

__all__ = [
    "NNOA",
    "CheckpointError",
    "ConvergenceWarning",
    "error_histogram",
    "nguyen_widrow",
    "plot_error_histogram",
    "within_tolerance",
]
