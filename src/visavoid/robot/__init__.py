"""Robot-side interfaces: observations, commands and the Robot protocol."""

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
