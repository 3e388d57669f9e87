"""Kept for the older import path: the simulated ground robot moved to `visavoid.sim.sim_robot`.

`from visavoid.robot.sim_robot import SimRobot, make_sim_robot` still works; the simulator
is imported when a name is first asked for, not with this module, so that `visavoid.robot`
never imports `visavoid.sim` at module level (the simulator builds on the robot package,
not the other way round; `tests/test_import_graph.py`).
"""

from __future__ import annotations

__all__ = ["SimRobot", "make_sim_robot"]  # noqa: F822  (answered by __getattr__)


def __getattr__(name: str):
    # kept for older code (policies, benchmarks) until it imports from visavoid.sim.sim_robot
    from visavoid.sim import sim_robot

    try:
        return getattr(sim_robot, name)
    except AttributeError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
