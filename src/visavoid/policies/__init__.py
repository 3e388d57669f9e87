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
_LEARNED: set[str] = set()


def register_policy(name: str, factory: Callable[..., Policy], *, learned: bool = False) -> None:
    """Register `factory(robot_config, **options) -> Policy` under `name`; a `learned` policy
    takes a `model=PATH` option."""
    if name in _FACTORIES:
        raise ValueError(f"Policy {name!r} is registered twice.")
    _FACTORIES[name] = factory
    if learned:
        _LEARNED.add(name)


def is_learned(name: str) -> bool:
    """True for policies that load a trained model (`model=PATH`)."""
    return name in _LEARNED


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


def _vff(robot_config, **options):
    from visavoid.experts.vff import VFFNavigator

    return VFFNavigator.for_robot(robot_config, **options)


def _nnoa(robot_config, **options):
    from visavoid.policies.nnoa import NNOAPolicy

    if "model" not in options:
        raise ValueError(
            "The nnoa policy needs a trained model: pass model=PATH "
            "(on the command line: --model PATH)."
        )
    return NNOAPolicy(robot_config, **options)


def _mrf(robot_config, **options):
    from visavoid.policies.mrf import MRFPolicy

    if "model" not in options:
        raise ValueError(
            "The mrf policy needs a trained region model: pass model=PATH "
            "(on the command line: --model PATH; `visavoid train mrf` makes one)."
        )
    return MRFPolicy(robot_config, **options)


def _cnn(robot_config, **options):
    from visavoid.policies.cnn import CNNPolicy

    if "model" not in options:
        raise ValueError(
            "The cnn policy needs a trained model: pass model=PATH "
            "(on the command line: --model PATH; `visavoid train cnn` makes one)."
        )
    return CNNPolicy(robot_config, **options)


register_policy("scripted", _scripted)
register_policy("vff", _vff)
register_policy("vff-nofailsafe", lambda robot_config, **o: _vff(robot_config, failsafe=False, **o))
register_policy("nnoa", _nnoa, learned=True)
register_policy("mrf", _mrf, learned=True)
register_policy("cnn", _cnn, learned=True)
register_policy("constant", lambda robot_config, **options: ConstantPolicy(**options))
