"""Tasks: one object per trial kind, owning its start pose, its stop rule and its metrics.

- `FixedSteps`, `DriveTask` (`visavoid.tasks.base`): a number of steps; a drive that stops
  at a collision or a goal (data collection, `visavoid drive`); `TimedDrive`, a drive
  that never stops early (remote evaluation);
- `GroundTask` (`visavoid.tasks.ground`): a Pioneer (or FumeBot) trial in a world;
- `CourseTask` (`visavoid.tasks.course`): a FumeBot course from entrance to goal;
- `HoverTask` (`visavoid.tasks.aerial`): one manoeuvre from a hover before an obstacle;
- `SequenceTask` (`visavoid.tasks.sequence`): the aerial fence-then-pole course.

The trial modules are imported when first named here.
"""

from __future__ import annotations

import importlib

from visavoid.tasks.base import DriveTask, FixedSteps, TimedDrive

_LAZY = {
    "GroundTask": "visavoid.tasks.ground",
    "CourseTask": "visavoid.tasks.course",
    "HoverTask": "visavoid.tasks.aerial",
    "SequenceTask": "visavoid.tasks.sequence",
}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'visavoid.tasks' has no attribute {name!r}")


__all__ = [
    "CourseTask",
    "DriveTask",
    "FixedSteps",
    "GroundTask",
    "HoverTask",
    "SequenceTask",
    "TimedDrive",
]
