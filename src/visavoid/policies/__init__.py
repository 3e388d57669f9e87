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

import difflib
import inspect
import re
from collections.abc import Callable
from typing import Protocol, runtime_checkable

from visavoid._validation import did_you_mean
from visavoid.errors import ConfigError, UnknownOptionError
from visavoid.robot.interfaces import Command, Manoeuvre, Observation


@runtime_checkable
class Policy(Protocol):
    """Maps observations to commands."""

    info: dict

    def reset(self, seed: int | None = None) -> None: ...

    def act(self, obs: Observation) -> Command | Manoeuvre: ...


_FACTORIES: dict[str, Callable[..., Policy]] = {}
_LEARNED: set[str] = set()
_OPTIONS_OF: dict[str, Callable[[], Callable]] = {}
_NOT_OPTIONS = ("self", "robot_config", "angles_rad", "args", "kwargs")


def register_policy(
    name: str,
    factory: Callable[..., Policy],
    *,
    learned: bool = False,
    options_of: Callable[[], Callable] | None = None,
) -> None:
    """Register `factory(robot_config, **options) -> Policy` under `name`; a `learned` policy
    takes a `model=PATH` option. `options_of()` returns the callable whose keyword
    parameters are the options (for the error that lists them), imported only then."""
    if name in _FACTORIES:
        raise ValueError(f"Policy {name!r} is registered twice.")
    _FACTORIES[name] = factory
    if learned:
        _LEARNED.add(name)
    if options_of is not None:
        _OPTIONS_OF[name] = options_of


def is_learned(name: str) -> bool:
    """True for policies that load a trained model (`model=PATH`)."""
    return name in _LEARNED


def policy_names() -> list[str]:
    return list(_FACTORIES)


def policy_options(name: str) -> list[str]:
    """The options policy `name` takes (keyword names), [] where it does not say.

    >>> policy_options("constant")
    ['v_m_s', 'w_rad_s']
    """
    if name not in _OPTIONS_OF:
        return []
    params = inspect.signature(_OPTIONS_OF[name]()).parameters.values()
    kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    return [p.name for p in params if p.kind in kinds and p.name not in _NOT_OPTIONS]


def make_policy(name: str, robot_config, **options) -> Policy:
    """Build policy `name` for a robot.

    Raises:
        UnknownNameError: no policy of that name (with the closest one).
        UnknownOptionError: an option the policy does not take (with the valid ones).

    >>> from visavoid.sim.robots import PioneerConfig
    >>> make_policy("constant", PioneerConfig(), v_ms=0.1)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    visavoid.errors.UnknownOptionError: The constant policy has no option `v_ms`. Did you ...
    """
    if name not in _FACTORIES:
        raise did_you_mean("Policy", name, _FACTORIES)
    try:
        return _FACTORIES[name](robot_config, **options)
    except TypeError as e:
        bad = re.search(r"(?:unexpected keyword argument|no field\(s\)) \[?'(\w+)'", str(e))
        if bad is None or bad[1] not in options or isinstance(e, UnknownOptionError):
            raise
        raise unknown_option(name, bad[1]) from None


def unknown_option(name: str, option: str) -> UnknownOptionError:
    """The error for `option`, which policy `name` does not take: the closest and all valid.

    >>> str(unknown_option("constant", "v"))
    'The constant policy has no option `v`. Options: v_m_s, w_rad_s.'
    """
    valid = policy_options(name)
    close = difflib.get_close_matches(option, valid, n=1)
    hint = f" Did you mean: `{close[0]}`?" if close else ""
    listed = f" Options: {', '.join(valid)}." if valid else " It takes no options."
    return UnknownOptionError(f"The {name} policy has no option `{option}`.{hint}{listed}")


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
        raise ConfigError(
            "The nnoa policy needs a trained model: pass model=PATH "
            "(on the command line: --model PATH)."
        )
    return NNOAPolicy(robot_config, **options)


def _mrf(robot_config, **options):
    from visavoid.policies.mrf import MRFPolicy

    if "model" not in options:
        raise ConfigError(
            "The mrf policy needs a trained region model: pass model=PATH "
            "(on the command line: --model PATH; `visavoid train mrf` makes one)."
        )
    return MRFPolicy(robot_config, **options)


def _cnn(robot_config, **options):
    from visavoid.policies.cnn import CNNPolicy

    if "model" not in options:
        raise ConfigError(
            "The cnn policy needs a trained model: pass model=PATH "
            "(on the command line: --model PATH; `visavoid train cnn` makes one)."
        )
    return CNNPolicy(robot_config, **options)


def _of(module: str, attr: str) -> Callable[[], Callable]:
    def target():
        import importlib

        return getattr(importlib.import_module(module), attr)

    return target


register_policy(
    "scripted", _scripted, options_of=_of("visavoid.experts.scripted", "ScriptedDriver")
)
register_policy("vff", _vff, options_of=_of("visavoid.experts.vff", "VFFConfig"))
register_policy(
    "vff-nofailsafe",
    lambda robot_config, **o: _vff(robot_config, failsafe=False, **o),
    options_of=_of("visavoid.experts.vff", "VFFConfig"),
)
register_policy("nnoa", _nnoa, learned=True, options_of=_of("visavoid.policies.nnoa", "NNOAPolicy"))
register_policy("mrf", _mrf, learned=True, options_of=_of("visavoid.policies.mrf", "MRFPolicy"))
register_policy("cnn", _cnn, learned=True, options_of=_of("visavoid.policies.cnn", "CNNPolicy"))
register_policy(
    "constant",
    lambda robot_config, **options: ConstantPolicy(**options),
    options_of=lambda: ConstantPolicy,
)
