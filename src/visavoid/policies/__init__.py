"""The policy registry: names -> factories, so the CLI can list and build policies.

A policy has `reset(seed)`, `decide(obs) -> Decision` (the action, the mode, the scores
and the rest it reports), `act(obs)` (the action alone) and `info` (the last decision as a
flat record). A policy registered with a typed config (`config_of`) is built from one: the
config saved beside its model (`MODEL.policy.json`), if any, with the options given on top;
the others take keyword options.

Beside every headline run its baselines (issue 29): `standstill`, `spin` (on the spot at
the robot's spin rate), `forward` (straight on at its cruise speed: FumeBot's W) and
`constant` (any fixed command), and on the ground `flow-balance`, the classical optical-flow
balance steering on the `nnoa` policy's flow pipeline (`visavoid.flow.balance`).

>>> from visavoid.policies import make_policy, policy_names
>>> "scripted" in policy_names()
True
>>> from visavoid.robot.specs import PioneerConfig
>>> make_policy("scripted", PioneerConfig()).speed_m_s
0.2
"""

from __future__ import annotations

import inspect
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal, Protocol, runtime_checkable

from pydantic import Field

from visavoid._validation import did_you_mean
from visavoid.core import config as configs
from visavoid.core.step import Decision
from visavoid.errors import CheckpointError, ConfigError, InputNotFoundError, UnknownOptionError
from visavoid.robot.interfaces import Command, Manoeuvre, Observation


@runtime_checkable
class Policy(Protocol):
    """Maps observations to decisions: `decide(obs)` is a `Decision` (the action, the mode,
    the scores and the rest of what the policy reports), `act(obs)` its action alone, for
    callers that need no more; `info` keeps the last decision as a flat record
    (`Decision.as_info`) for interactive use."""

    info: dict

    def reset(self, seed: int | None = None) -> None: ...

    def decide(self, obs: Observation) -> Decision: ...

    def act(self, obs: Observation) -> Command | Manoeuvre: ...


@dataclass(frozen=True)
class _Entry:
    """What the registry knows of one policy (`register_policy`'s arguments)."""

    factory: Callable[..., Policy]
    learned: bool
    options_of: Callable[[], Callable] | None
    config_of: Callable[[], type] | None
    tasks: tuple[str, ...]
    torch: bool


_REGISTRY: dict[str, _Entry] = {}
#: the trial kinds (`visavoid.tasks`) by name: `evaluate --task`
TASK_KINDS = ("ground", "course", "hover", "sequence")
_NOT_OPTIONS = ("self", "robot_config", "angles_rad", "args", "kwargs")
#: the `format` of a model's JSON file -> the policy that drives it
_POLICY_OF_FORMAT = {"visavoid-cnn": "cnn", "visavoid.nnoa": "nnoa", "visavoid.region_mrf": "mrf"}


def register_policy(
    name: str,
    factory: Callable[..., Policy],
    *,
    learned: bool = False,
    options_of: Callable[[], Callable] | None = None,
    config_of: Callable[[], type] | None = None,
    tasks: tuple[str, ...] = ("ground",),
    torch: bool = False,
) -> None:
    """Register a policy under `name`. With `config_of` (returning its typed config class,
    imported only then) the factory is `factory(robot_config, config, model=PATH)`;
    without, `factory(robot_config, **options)` and `options_of()` returns the callable
    whose keyword parameters are the options (for the error that lists them). A `learned`
    policy takes a `model=PATH` option. `tasks`: the trial kinds (of `TASK_KINDS`) it can
    drive, its own first. `torch`: it runs a torch network when it acts (its worker
    processes then start fresh: `visavoid.runtime.pool`)."""
    if name in _REGISTRY:
        raise ValueError(f"Policy {name!r} is registered twice.")
    if not tasks or not set(tasks) <= set(TASK_KINDS):
        raise ValueError(f"Policy {name!r}: tasks must be some of {TASK_KINDS}; got {tasks}.")
    _REGISTRY[name] = _Entry(factory, learned, options_of, config_of, tuple(tasks), torch)


def _entry(name: str) -> _Entry:
    """The registry's entry of `name`.

    Raises:
        UnknownNameError: no policy of that name (with the closest one).
    """
    if name not in _REGISTRY:
        raise did_you_mean("Policy", name, _REGISTRY)
    return _REGISTRY[name]


def is_learned(name: str) -> bool:
    """True for policies that load a trained model (`model=PATH`)."""
    return name in _REGISTRY and _REGISTRY[name].learned


def policy_names() -> list[str]:
    return list(_REGISTRY)


def runs_torch(name: str) -> bool:
    """True for a policy that runs a torch network when it acts (`cnn`).

    >>> runs_torch("cnn"), runs_torch("nnoa")
    (True, False)
    """
    return name in _REGISTRY and _REGISTRY[name].torch


def policy_tasks(name: str) -> tuple[str, ...]:
    """The trial kinds policy `name` drives, its own first.

    >>> policy_tasks("cnn"), policy_tasks("constant")
    (('course',), ('ground', 'course'))
    """
    return _entry(name).tasks


def config_class(name: str) -> type | None:
    """The typed config class of policy `name`, or None for one that takes keyword options."""
    config_of = _entry(name).config_of
    return config_of() if config_of is not None else None


def policy_options(name: str) -> list[str]:
    """The options policy `name` takes (dotted paths of its config, or keyword names), []
    where it does not say.

    >>> policy_options("constant")
    ['v_m_s', 'w_rad_s']
    """
    entry = _entry(name)
    if entry.config_of is not None:
        return configs.options_of(entry.config_of())
    if entry.options_of is None:
        return []
    params = inspect.signature(entry.options_of()).parameters.values()
    kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    return [p.name for p in params if p.kind in kinds and p.name not in _NOT_OPTIONS]


def model_policy(model) -> str:
    """The policy that drives the model at `model`: the one its saved policy config names,
    else the one its JSON's format belongs to.

    Raises:
        InputNotFoundError: no model there. CheckpointError: a file of no known model.
    """
    saved = configs.read_policy_config(model)
    if saved is not None:
        return saved[0]
    from visavoid.core.checkpoint import checkpoint_paths, read_json

    json_path, _ = checkpoint_paths(model)
    if not json_path.is_file():
        raise InputNotFoundError(
            f"{json_path} not found: a model is MODEL.json with MODEL.npz beside it (as "
            f"`visavoid train` writes them); check the path."
        )
    fmt = read_json(json_path, "the model").get("format")
    if fmt not in _POLICY_OF_FORMAT:
        raise CheckpointError(f"{json_path}: format {fmt!r} is not a model a policy drives.")
    return _POLICY_OF_FORMAT[fmt]


def policy_config(name: str, model=None, options: dict | None = None):
    """The config policy `name` runs with: its defaults, or the config saved beside `model`
    (`MODEL.policy.json`), with `options` on top (fields, dotted paths or groups), checked.

    Raises:
        ConfigError: the saved config belongs to another policy, or a bad value.
        UnknownOptionError: an option the config lacks.
    """
    cls = config_class(name)
    if cls is None:
        raise ConfigError(f"The {name} policy has no typed config; it takes keyword options.")
    cfg = cls()
    saved = configs.read_policy_config(model) if model is not None else None
    if saved is not None:
        where = str(configs.policy_config_path(model))
        if saved[0] != name:
            raise ConfigError(
                f"{where} configures the {saved[0]} policy, not {name}; run the model with "
                f"`--policy {saved[0]}`."
            )
        cfg = configs.from_dict(cls, saved[1], where=where)
    return configs.with_overrides(cfg, options or {})


def resolve_config(name: str, model, config=None, options: dict | None = None):
    """What a policy class built with `(robot_config, model, config=None, **options)` runs
    with: `config` with `options` on top, or without one the config saved beside `model`
    (else the defaults) with `options` on top (`policy_config`)."""
    if config is None:
        return policy_config(name, model, options)
    return configs.with_overrides(config, options) if options else config


def make_policy(name: str, robot_config, **options) -> Policy:
    """Build policy `name` for a robot; a learned policy's model is `model=PATH`. A policy
    with a typed config runs the one saved beside its model (else its defaults), or
    `config=` if given, with the other options on top.

    Raises:
        UnknownNameError: no policy of that name (with the closest one).
        UnknownOptionError: an option the policy does not take (with the valid ones).

    >>> from visavoid.robot.specs import PioneerConfig
    >>> make_policy("constant", PioneerConfig(), v_ms=0.1)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    visavoid.errors.UnknownOptionError: The constant policy has no option `v_ms`. Did you ...
    """
    entry = _entry(name)
    if entry.config_of is not None:
        model = options.pop("model", None)
        if entry.learned and model is None:
            raise ConfigError(
                f"The {name} policy needs a trained model: pass model=PATH (on the command "
                f"line: --model PATH, or the model's path as the policy; `visavoid train "
                f"{name}` makes one)."
            )
        cfg = resolve_config(name, model, options.pop("config", None), options)
        return entry.factory(robot_config, cfg, model=model)
    try:
        return entry.factory(robot_config, **options)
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
    return configs.unknown_option(f"the {name} policy", option, policy_options(name))


def save_policy_config(model, name: str, cfg) -> Path:
    """Save `cfg`, a config of policy `name`, beside the model at `model`
    (`MODEL.policy.json`): `make_policy(name, ..., model=MODEL)` then starts from it."""
    if not isinstance(cfg, config_class(name)):
        raise ConfigError(f"{cfg!r} is not a config of the {name} policy.")
    return configs.write_policy_config(model, name, cfg)


def _scripted(robot_config, **options):
    from visavoid.experts.scripted import ScriptedDriver

    laser = robot_config.laser or robot_config.truth_laser
    return ScriptedDriver(laser.angles_rad, **options)


@configs.config("the constant policy")
class ConstantConfig:
    """The command the `constant` policy sends: forward speed (m/s) and yaw rate (rad/s)."""

    v_m_s: float = 0.2
    w_rad_s: float = 0.0


class ConstantPolicy:
    """Always the same command: a baseline, and a way to drive into things on purpose."""

    name = "constant"
    expert = False

    def __init__(self, v_m_s: float = 0.2, w_rad_s: float = 0.0):
        self.config = ConstantConfig(v_m_s, w_rad_s)
        self.command = Command(self.config.v_m_s, self.config.w_rad_s)
        self.info: dict = {}

    def reset(self, seed: int | None = None) -> None:
        self.info = {}

    def act(self, obs: Observation) -> Command:
        return self.command

    def decide(self, obs: Observation) -> Decision:
        return Decision(self.command)


@configs.config("the standstill policy")
class StandstillConfig:
    """The `standstill` baseline takes no options: it never moves."""


@configs.config("the spin policy")
class SpinConfig:
    """How the `spin` baseline turns on the spot."""

    #: yaw rate, °/s; None: the robot's own spin rate (`spin_command`)
    turn_deg_s: Annotated[float, Field(gt=0, le=180)] | None = None
    #: the way it turns
    side: Literal["left", "right"] = "left"


@configs.config("the forward policy")
class ForwardConfig:
    """How fast the `forward` baseline drives straight on."""

    #: forward speed, m/s; None: the robot's cruise speed (`cruise_command`)
    speed_m_s: Annotated[float, Field(gt=0, le=2)] | None = None


def cruise_command(robot_config) -> Command:
    """Straight on at the robot's cruise speed: FumeBot's W key (`motion_command("W")`, so
    the `forward` baseline is the course tests' "always W"), else the speed the VFF expert
    and the `nnoa` policy drive the Pioneer at (0.2 m/s, the paper's).

    >>> from visavoid.robot.specs import FumeBotConfig, PioneerConfig
    >>> cruise_command(PioneerConfig()), cruise_command(FumeBotConfig()).v_m_s
    (Command(v_m_s=0.2, w_rad_s=0.0), 0.25)
    """
    from visavoid.robot.fumebot_keys import motion_command
    from visavoid.robot.specs import FumeBotConfig

    if isinstance(robot_config, FumeBotConfig):
        return motion_command("W", robot_config)
    from visavoid.flow.vff import VFFConfig

    return Command(VFFConfig().speed_m_s, 0.0)


def spin_command(robot_config) -> Command:
    """A left turn on the spot at the robot's spin rate: FumeBot's A key, else the Pioneer's
    on-the-spot turn of the VFF fail-safe and the `nnoa` recovery (15 °/s).

    >>> from visavoid.robot.specs import PioneerConfig
    >>> round(math.degrees(spin_command(PioneerConfig()).w_rad_s), 6)
    15.0
    """
    from visavoid.robot.fumebot_keys import motion_command
    from visavoid.robot.specs import FumeBotConfig

    if isinstance(robot_config, FumeBotConfig):
        return motion_command("A", robot_config)
    from visavoid.flow.vff import VFFConfig

    return Command(0.0, math.radians(VFFConfig().failsafe_turn_deg_s))


class BaselinePolicy:
    """A trivial baseline (`standstill`, `spin`, `forward`): the same command every step,
    reported with its mode; on FumeBot also with the key it equals (None for a stop or a
    key the CNN lacks), so the course tests count its presses and do not take its frames
    for rejections.

    >>> from visavoid.robot.specs import PioneerConfig
    >>> d = make_policy("spin", PioneerConfig(), side="right").decide(None)
    >>> d.mode, d.action.v_m_s, d.action.w_rad_s < 0
    ('spin', 0.0, True)
    """

    expert = False

    def __init__(self, name: str, command: Command, mode: str, robot_config=None, config=None):
        from visavoid.robot.specs import FumeBotConfig

        self.name, self.command, self.mode, self.config = name, command, mode, config
        self._report: dict = {}
        if isinstance(robot_config, FumeBotConfig):
            from visavoid.robot.fumebot_keys import FUMEBOT_MOTIONS, motion_command

            keys = [k for k in FUMEBOT_MOTIONS if motion_command(k, robot_config) == command]
            self._report = {"key": keys[0] if keys else None, "rejected": False}
        self.info: dict = {}

    def reset(self, seed: int | None = None) -> None:
        self.info = {}

    def act(self, obs: Observation) -> Command:
        return self.decide(obs).action

    def decide(self, obs: Observation) -> Decision:
        decision = Decision(self.command, mode=self.mode, info=self._report)
        self.info = decision.as_info()
        return decision


def _standstill(robot_config, config, model=None):
    return BaselinePolicy("standstill", Command(0.0, 0.0), "stand", robot_config, config)


def _spin(robot_config, config, model=None):
    w = spin_command(robot_config).w_rad_s
    if config.turn_deg_s is not None:
        w = math.radians(config.turn_deg_s)
    w = abs(w) if config.side == "left" else -abs(w)
    return BaselinePolicy("spin", Command(0.0, w), "spin", robot_config, config)


def _forward(robot_config, config, model=None):
    command = cruise_command(robot_config)
    if config.speed_m_s is not None:
        command = Command(config.speed_m_s, 0.0)
    return BaselinePolicy("forward", command, "forward", robot_config, config)


def _flow_balance(robot_config, config, model=None):
    from visavoid.flow.balance import FlowBalancePolicy

    return FlowBalancePolicy(robot_config, config)


def _vff(robot_config, **options):
    from visavoid.flow.vff import VFFNavigator

    return VFFNavigator.for_robot(robot_config, **options)


def _learned(module: str, cls: str):
    def factory(robot_config, config, *, model):
        import importlib

        return getattr(importlib.import_module(module), cls)(robot_config, model, config)

    return factory


def _of(module: str, attr: str) -> Callable[[], Callable]:
    def target():
        import importlib

        return getattr(importlib.import_module(module), attr)

    return target


#: the ground robots' laser and constant drivers run in the course tests too
_BOTH = ("ground", "course")
register_policy(
    "scripted",
    _scripted,
    options_of=_of("visavoid.experts.scripted", "ScriptedDriver"),
    tasks=_BOTH,
)
register_policy("vff", _vff, options_of=_of("visavoid.flow.vff", "VFFConfig"), tasks=_BOTH)
register_policy(
    "vff-nofailsafe",
    lambda robot_config, **o: _vff(robot_config, failsafe=False, **o),
    options_of=_of("visavoid.flow.vff", "VFFConfig"),
    tasks=_BOTH,
)
for _name, _module, _cls, _tasks in (
    ("nnoa", "visavoid.flow.policy", "NNOAPolicy", ("ground",)),
    ("mrf", "visavoid.mrf.policy", "MRFPolicy", ("hover", "sequence")),
    ("cnn", "visavoid.fumebot.policy", "CNNPolicy", ("course",)),
):
    register_policy(
        _name,
        _learned(_module, _cls),
        learned=True,
        config_of=_of(_module, _cls.replace("Policy", "PolicyConfig")),
        tasks=_tasks,
        torch=_name == "cnn",  # NNOA and the region MRF predict with NumPy
    )
register_policy(
    "constant",
    lambda robot_config, config, model=None: ConstantPolicy(config.v_m_s, config.w_rad_s),
    config_of=lambda: ConstantConfig,
    tasks=_BOTH,
)
#: the trivial baselines beside every headline (issue 29): they drive the course tests too
for _name, _factory, _config in (
    ("standstill", _standstill, StandstillConfig),
    ("spin", _spin, SpinConfig),
    ("forward", _forward, ForwardConfig),
):
    register_policy(_name, _factory, config_of=lambda c=_config: c, tasks=_BOTH)
register_policy(
    "flow-balance",
    _flow_balance,
    config_of=_of("visavoid.flow.balance", "FlowBalanceConfig"),
    tasks=("ground",),
)
