"""Build argparse options from a command's config dataclass, so each option is declared once."""

from __future__ import annotations

import argparse
import dataclasses
import types
import typing
from pathlib import Path


def opt(default, help: str, *, positional: bool = False, choices=None, short: str | None = None):
    """A config field with its command-line help (and optionally positional or choices)."""
    meta = {"help": help, "positional": positional, "choices": choices, "short": short}
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=lambda: type(default)(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def add_arguments(parser: argparse.ArgumentParser, config_cls) -> None:
    """Add one option per field of `config_cls` (underscores become dashes)."""
    hints = typing.get_type_hints(config_cls)
    for f in dataclasses.fields(config_cls):
        meta = f.metadata
        kind = hints[f.name]
        choices = meta.get("choices")
        if callable(choices):
            choices = choices()
        kw: dict = {"help": meta.get("help", "")}
        if kind is bool:
            flag = "--" + f.name.replace("_", "-")
            parser.add_argument(
                flag, action=argparse.BooleanOptionalAction, default=f.default, help=kw["help"]
            )
            continue
        union = typing.get_origin(kind) in (typing.Union, types.UnionType)
        base = typing.get_args(kind)[0] if union else kind
        kw["type"] = {int: _int, float: float, str: str, Path: Path}.get(base, str)
        if choices:
            kw["choices"] = choices
        if meta.get("positional"):
            if f.default is not dataclasses.MISSING:
                kw["nargs"] = "?"
                kw["default"] = f.default
            parser.add_argument(f.name, **kw)
        else:
            names = ["--" + f.name.replace("_", "-")]
            if meta.get("short"):
                names.insert(0, meta["short"])
            default = f.default if f.default is not dataclasses.MISSING else None
            parser.add_argument(*names, dest=f.name, default=default, **kw)
        if kw.get("default", f.default) is not dataclasses.MISSING and not meta.get("positional"):
            parser._actions[-1].help += " (default: %(default)s)"


def config_from_args(config_cls, args: argparse.Namespace):
    """The config dataclass filled from parsed arguments."""
    return config_cls(**{f.name: getattr(args, f.name) for f in dataclasses.fields(config_cls)})


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
