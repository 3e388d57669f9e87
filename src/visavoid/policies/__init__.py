"""The policy registry: names -> factories, so the CLI can list and build policies.

A policy has `reset(seed)`, `act(obs) -> Command | Manoeuvre` and `info` (its last internal
outputs). Factories take the robot config and keyword options.

>>> from visavoid.policies import make_policy, policy_names
>>> "scripted" in policy_names()
True
>>> from visavoid.sim.robots import PioneerConfig
>>> make_policy("scripted", PioneerConfig()).speed_m_s
0.2
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

from visavoid._validation import did_you_mean
from visavoid.robot.interfaces import Command, Manoeuvre, Observation


@runtime_checkable
class Policy(Protocol):
    """Maps observations to commands."""

    info: dict

    def reset(self, seed: int | None = None) -> None: ...

    def act(self, obs: Observation) -> Command | Manoeuvre: ...


_FACTORIES: dict[str, Callable[..., Policy]] = {}


def register_policy(name: str, factory: Callable[..., Policy]) -> None:
    """Register `factory(robot_config, **options) -> Policy` under `name`."""
    if name in _FACTORIES:
        raise ValueError(f"Policy {name!r} is registered twice.")
    _FACTORIES[name] = factory


def policy_names() -> list[str]:
    return list(_FACTORIES)


def make_policy(name: str, robot_config, **options) -> Policy:
    """Build policy `name` for a robot."""
    if name not in _FACTORIES:
        raise did_you_mean("Policy", name, _FACTORIES)
    return _FACTORIES[name](robot_config, **options)


def _scripted(robot_config, **options):
    from visavoid.experts.scripted import ScriptedDriver

    laser = robot_config.laser or robot_config.truth_laser
    return ScriptedDriver(laser.angles_rad, **options)


class ConstantPolicy:
    """Always the same command: a baseline, and a way to drive into things on purpose."""

    name = "constant"
    expert = False

    def __init__(self, v_m_s: float = 0.2, w_rad_s: float = 0.0):
        self.command = Command(v_m_s, w_rad_s)
        self.info: dict = {}

    def reset(self, seed: int | None = None) -> None:
        self.info = {}

    def act(self, obs: Observation) -> Command:
        return self.command


register_policy("scripted", _scripted)
register_policy("constant", lambda robot_config, **options: ConstantPolicy(**options))
