"""Typed configs: frozen dataclasses whose fields declare their constraints, checked when one
is built, written as JSON beside a model and read back with it, and changed by dotted paths.

A config class is a pydantic dataclass made with `@config("the cnn policy")`: each field's
type and `Field(ge=..., le=...)` say what it accepts, `__post_init__` checks what fields must
satisfy together (raise `ValueError`), and every failure becomes one `ConfigError` (or an
`UnknownOptionError` for a name the config lacks) in one template:

>>> from pydantic import Field
>>> @config("the example policy")
... class Example:
...     speed_m_s: float = Field(0.2, ge=0, le=2)
>>> Example(speed_m_s=3)
Traceback (most recent call last):
...
visavoid.errors.ConfigError: The example policy's speed_m_s must be ≤ 2. Got 3.
>>> with_overrides(Example(), {"speed_m_s": "0.5"})
Example(speed_m_s=0.5)
>>> with_overrides(Example(), {"sped_m_s": "0.5"})  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
visavoid.errors.UnknownOptionError: The example policy has no option `sped_m_s`. Did you ...

Values are converted as pydantic's lax mode does (a number field takes `0.5` and "0.5", a
flag `true` and "yes"); `with_overrides` reads command-line strings as JSON first (`0.5`,
`true`, `null`), else as text.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from visavoid.errors import CheckpointError, ConfigError, UnknownOptionError

_OWNER = "__config_owner__"


def config(owner: str):
    """Class decorator: a frozen, checked pydantic dataclass named `owner` in its errors
    ("the cnn policy"); nested configs may be given as dicts."""
    from pydantic import ConfigDict
    from pydantic.dataclasses import dataclass

    settings = ConfigDict(extra="forbid", allow_inf_nan=False)

    def wrap(cls):
        setattr(cls, _OWNER, owner)
        built = dataclass(frozen=True, config=settings)(cls)
        init = built.__init__

        def checked_init(self, *args, **kwargs):
            from pydantic import ValidationError

            try:
                init(self, *args, **kwargs)
            except ValidationError as e:
                raise config_error(owner, e, built) from None

        checked_init.__doc__ = init.__doc__
        built.__init__ = checked_init
        return built

    return wrap


def is_config(obj) -> bool:
    """True for a config class made with `config` or one of its instances (or any other
    dataclass: its errors then name its class)."""
    return dataclasses.is_dataclass(obj)


def owner_of(cfg) -> str:
    """The name a config's errors give it ("the cnn policy"; a plain dataclass's class)."""
    return getattr(cfg, _OWNER, type(cfg).__name__ if not isinstance(cfg, type) else cfg.__name__)


def options_of(cls, prefix: str = "") -> list[str]:
    """Every option of config class `cls` as a dotted path, nested configs expanded.

    >>> @config("the inner part")
    ... class Inner:
    ...     a: int = 1
    >>> @config("the outer part")
    ... class Outer:
    ...     b: float = 0.0
    ...     inner: Inner = dataclasses.field(default_factory=Inner)
    >>> options_of(Outer)
    ['b', 'inner.a']
    """
    out = []
    for f in dataclasses.fields(cls):
        kind = _field_class(cls, f)
        if kind is not None:
            out += options_of(kind, f"{prefix}{f.name}.")
        else:
            out.append(prefix + f.name)
    return out


def _field_class(cls, f: dataclasses.Field):
    """The config class of a nested field (its default's class), or None."""
    default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
    return type(default) if is_config(default) else None


def to_dict(cfg) -> dict:
    """The config as plain JSON-able values (nested configs as dicts)."""
    return dataclasses.asdict(cfg)


def from_dict(cls, values: Mapping, *, where: str = ""):
    """`cls` built from plain values (nested configs as dicts), checked.

    Raises:
        ConfigError, UnknownOptionError: as `cls(...)`, with `where` (a file) first.
    """
    try:
        if not isinstance(values, Mapping):
            raise ConfigError(
                f"{_capital(owner_of(cls))}'s config must be an object of options. Got {values!r}."
            )
        names = {f.name for f in dataclasses.fields(cls) if f.init}
        for name in values:  # a plain dataclass would raise a bare TypeError
            if name not in names:
                raise unknown_option(owner_of(cls), name, options_of(cls))
        return cls(**values)
    except (ConfigError, UnknownOptionError) as e:
        if not where:
            raise
        raise type(e)(f"{where}: {e}") from None


def with_overrides(cfg, overrides: Mapping[str, Any]):
    """A copy of `cfg` with `overrides` applied and checked: each key a field or a dotted
    path (`guard.brake_s`), or a group of fields given as a mapping or a config
    (`guard={"brake_s": 0.25}`). Values are taken as given (`parse_value` reads
    command-line text).

    Raises:
        UnknownOptionError: a path the config lacks (with the closest one).
        ConfigError: a value the field does not take, alone or with the others.
    """
    cls = type(cfg)
    values = to_dict(cfg)
    for path, value in overrides.items():
        _set(cls, values, path, value)
    return from_dict(cls, values)


def _set(root, values: dict, path: str, value) -> None:
    node, kind = values, root
    parts = path.split(".")
    for i, part in enumerate(parts):
        names = {f.name: f for f in dataclasses.fields(kind)}
        if part not in names:
            raise unknown_option(_owner(root), path, options_of(root))
        nested = _field_class(kind, names[part])
        if i < len(parts) - 1:
            if nested is None:
                raise unknown_option(_owner(root), path, options_of(root))
            node, kind = node[part], nested
        elif nested is None:
            node[part] = value
        elif is_config(value) or isinstance(value, Mapping):
            items = to_dict(value) if is_config(value) else value
            for name, v in items.items():
                _set(root, values, f"{path}.{name}", v)
        else:
            raise ConfigError(
                f"{_capital(_owner(root))}'s {path} is a group of options; set one of them "
                f"({', '.join(options_of(nested, path + '.'))}) or give an object."
            )


def _owner(cls) -> str:
    return getattr(cls, _OWNER, cls.__name__)


def parse_value(value):
    """A command-line string as JSON when it parses (`0.25`, `true`, `null`), else as text;
    anything else as given."""
    if not isinstance(value, str):
        return value
    try:
        return json.loads(value)
    except ValueError:
        return value


def unknown_option(owner: str, option: str, valid: list[str]) -> UnknownOptionError:
    """The error for `option`, which `owner` does not take: the closest and all valid.

    >>> str(unknown_option("the constant policy", "v", ["v_m_s", "w_rad_s"]))
    'The constant policy has no option `v`. Options: v_m_s, w_rad_s.'
    """
    close = difflib.get_close_matches(option, valid, n=1)
    hint = f" Did you mean: `{close[0]}`?" if close else ""
    listed = f" Options: {', '.join(valid)}." if valid else " It takes no options."
    return UnknownOptionError(f"{_capital(owner)} has no option `{option}`.{hint}{listed}")


_BOUNDS = {
    "greater_than": ("> {gt}", "gt"),
    "greater_than_equal": ("≥ {ge}", "ge"),
    "less_than": ("< {lt}", "lt"),
    "less_than_equal": ("≤ {le}", "le"),
}
_KINDS = {
    "float_type": "a number",
    "float_parsing": "a number",
    "int_type": "a whole number",
    "int_parsing": "a whole number",
    "int_from_float": "a whole number",
    "bool_type": "true or false",
    "bool_parsing": "true or false",
    "string_type": "text",
    "finite_number": "a finite number",
    "dataclass_type": "an object of options",
    "dict_type": "an object",
    "tuple_type": "a list",
}


def config_error(owner: str, error, cls=None) -> Exception:
    """One `ConfigError` (or `UnknownOptionError`) for a pydantic `ValidationError` raised
    by config class `cls`: the first problem, as "The OWNER's FIELD must be CONSTRAINT.
    Got VALUE."."""
    problem = error.errors()[0]
    kind, ctx = problem["type"], problem.get("ctx") or {}
    path = ".".join(str(p) for p in problem["loc"])
    got = problem.get("input")
    if kind in ("unexpected_keyword_argument", "extra_forbidden"):
        return unknown_option(owner, path, options_of(cls) if cls is not None else [])
    if kind == "value_error":
        message = str(ctx.get("error", problem["msg"]))
        where = f"'s {path}" if path else ""
        return ConfigError(f"{_capital(owner)}{where}: {message}")
    if kind == "missing":
        return ConfigError(f"{_capital(owner)}'s {path} is missing. Got {got!r} around it.")
    if kind in _BOUNDS:
        template, key = _BOUNDS[kind]
        must = template.format(**{key: _number(ctx[key])})
    elif kind == "literal_error":
        must = f"one of {ctx.get('expected')}"
    else:
        must = _KINDS.get(kind, problem["msg"].lower())
    return ConfigError(f"{_capital(owner)}'s {path} must be {must}. Got {got!r}.")


def _number(x) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


def _capital(owner: str) -> str:
    return owner[:1].upper() + owner[1:]


# ------------------------------------------------------------------ policy configs on disk
POLICY_FORMAT = "visavoid.policy-config"
POLICY_FORMAT_VERSION = 1


def policy_config_path(model) -> Path:
    """`MODEL.policy.json`: the policy config saved beside the model at `MODEL` (the stem
    of `MODEL.json` and `MODEL.npz`)."""
    model = Path(model)
    if model.suffix in (".json", ".npz"):
        model = model.with_suffix("")
    return model.with_name(model.name + ".policy.json")


def write_policy_config(model, policy: str, cfg) -> Path:
    """Write `cfg` (the config of policy `policy`) beside the model at `model`, to a
    temporary name first and moved into place."""
    import os

    path = policy_config_path(model)
    doc = {
        "format": POLICY_FORMAT,
        "format_version": POLICY_FORMAT_VERSION,
        "policy": policy,
        "config": to_dict(cfg),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n")
    os.replace(tmp, path)
    return path


def read_policy_config(model) -> tuple[str, dict] | None:
    """(policy name, config values) saved beside the model at `model`, or None when there
    is no `MODEL.policy.json`.

    Raises:
        CheckpointError: the file is not a policy config this code reads.
    """
    path = policy_config_path(model)
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as e:
        raise CheckpointError(
            f"{path} is not valid JSON ({e}); fix it or delete it (the policy then runs with "
            f"its defaults)."
        ) from None
    if not isinstance(doc, dict) or doc.get("format") != POLICY_FORMAT:
        raise CheckpointError(f"{path}: not a visavoid policy config; delete it or save anew.")
    if doc.get("format_version") != POLICY_FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: format version {doc.get('format_version')!r}, this code reads "
            f"{POLICY_FORMAT_VERSION}; upgrade visavoid or save the config again."
        )
    if not isinstance(doc.get("policy"), str) or not isinstance(doc.get("config"), dict):
        raise CheckpointError(f"{path}: needs a policy name and a config object.")
    return doc["policy"], doc["config"]


def read_options_file(path, policy: str) -> dict:
    """The options in a config file for policy `policy`: a saved policy config
    (`MODEL.policy.json`, or one `visavoid configure` wrote elsewhere) or a plain JSON object
    of options (groups as objects: `{"guard": {"brake_s": 0.25}}`).

    Raises:
        InputNotFoundError: no such file. ConfigError: not JSON, not an object, or a saved
            config of another policy.
    """
    from visavoid.errors import InputNotFoundError

    path = Path(path)
    if not path.is_file():
        raise InputNotFoundError(f"{path} not found: name a JSON file of the policy's options.")
    try:
        doc = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as e:
        raise ConfigError(f"{path} is not valid JSON ({e}).") from None
    if isinstance(doc, dict) and doc.get("format") == POLICY_FORMAT:
        if doc.get("policy") != policy:
            raise ConfigError(f"{path} configures the {doc.get('policy')} policy, not {policy}.")
        doc = doc.get("config")
    if not isinstance(doc, dict):
        raise ConfigError(f"{path} must hold a JSON object of options. Got {type(doc).__name__}.")
    return doc
