"""The robot side: observations, commands and the Robot protocol (`interfaces`), the robot
specs (`specs`), FumeBot's key vocabulary (`fumebot_keys`), the link, the agent and the
hardware backends.

Nothing here imports MuJoCo, torch or `visavoid.sim` at module level: the simulator builds
on this package, and only the agent's simulated backend (`agent.SimBackend`) imports it,
when it is made.
"""

from visavoid.robot.interfaces import (
    MANOEUVRES,
    Command,
    Manoeuvre,
    Observation,
    Odometry,
    Robot,
    Truth,
)

__all__ = ["MANOEUVRES", "Command", "Manoeuvre", "Observation", "Odometry", "Robot", "Truth"]
