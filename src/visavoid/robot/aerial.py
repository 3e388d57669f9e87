"""Kept for the older import path: the simulated aerial robot moved to
`visavoid.sim.aerial_robot`.

`from visavoid.robot.aerial import AerialSimRobot` still works; the simulator is imported
when the name is first asked for, not with this module (see `visavoid.robot.sim_robot`).
"""

from __future__ import annotations

__all__ = ["AerialSimRobot"]  # noqa: F822  (answered by __getattr__)


def __getattr__(name: str):
    # kept for older code until it imports from visavoid.sim.aerial_robot
    from visavoid.sim import aerial_robot

    try:
        return getattr(aerial_robot, name)
    except AttributeError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
