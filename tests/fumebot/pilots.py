"""Tiny FumeBot pilots for the tests that drive the `cnn` policy's ray memory and guards."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from tests.fumebot.test_cnn import _learnable

#: `visavoid configure` flags of the guarded pilot of the notes ("A brake"), path check left out
GUARDED_FLAGS = [
    "--policy.threshold", "0",
    "--policy.memory.hold_s", "5",
    "--policy.guard.veto_m", "0.2",
    "--policy.guard.sweep_s", "1",
    "--policy.guard.brake_s", "0.25",
]  # fmt: skip


def ray_pilot(path: Path) -> Path:
    """Train and save at `path` a memoryless small CNN with a ray range head (1 epoch on
    learnable frames; its ray estimates mean nothing): what the guard tests drive."""
    from visavoid.fumebot.cnn import CNNPilot
    from visavoid.fumebot.samples import RAY_COUNT

    s = _learnable(n_episodes=2)
    s.rays = np.ones((len(s), RAY_COUNT), np.float32)
    CNNPilot("small", epochs=1, ray_weight=1.0).fit(s).save(path)
    return path
