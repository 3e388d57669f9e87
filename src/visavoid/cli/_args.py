"""Build argparse options from a command's config dataclass, so each option is declared once."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import types
import typing
from pathlib import Path

from visavoid.errors import ConfigError, OutputExistsError


def opt(
    default,
    help: str,
    *,
    positional: bool = False,
    choices=None,
    short: str | None = None,
    dotted: tuple[str, ...] = (),
):
    """A config field with its command-line help (and optionally positional or choices).

    With `dotted` (a dict field), the field collects the command's dotted flags, `--PREFIX.
    PATH VALUE` (or `--PREFIX.PATH=VALUE`), as {"PREFIX.PATH": "VALUE"}: the options of a
    policy's typed config, `--policy.guard.brake_s 0.25`. `dotted` names the prefixes the
    help shows."""
    meta = {
        "help": help,
        "positional": positional,
        "choices": choices,
        "short": short,
        "dotted": dotted,
    }
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=lambda: type(default)(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


#: what the shared options mean, the same in every command that has them
SEED_HELP = "seed of the random draws other than the world layouts"
WORLD_SEED_HELP = "seed of the world layout"
WORKERS_HELP = "worker processes, 1..64 (with --ray: Ray tasks at once, up to 4096)"
RAY_HELP = (
    "run the parallel work on Ray: `auto` starts a local Ray of --workers CPUs, HOST:PORT "
    "(or ray://HOST:10001) joins a running cluster; needs pip install 'visavoid[cluster]'. "
    "Results are the same as on this machine's processes (the default)"
)
PROGRESS_HELP = "show a progress bar"


def seed_opt(draws: str, default: int = 0):
    """`--seed`: every random draw of the command but the world layouts (`draws` names them:
    start poses, sensor noise, slips, initial weights...)."""
    return opt(default, f"{SEED_HELP}: {draws}")


def world_seed_opt(note: str = "", default: int = 0):
    """`--world-seed`: the world layout (`note`: e.g. the first of a range)."""
    return opt(default, WORLD_SEED_HELP + (f" ({note})" if note else ""))


def workers_opt(default: int = 2):
    """`--workers`: worker processes (checked by `check_workers`)."""
    return opt(default, WORKERS_HELP)


def ray_opt():
    """`--ray`: the executor of the command's parallel work (`parallel`)."""
    return opt(None, RAY_HELP)


@contextlib.contextmanager
def parallel(cfg):
    """Run the command's parallel work on the executor its `--ray` names (none: this
    machine's processes); Ray is started or joined here and let go on exit. `--workers` is
    checked first, before Ray starts."""
    from visavoid.runtime.executor import executor_for, using

    ray = getattr(cfg, "ray", None)
    check_workers(cfg.workers, ray=ray)
    with using(executor_for(ray, cfg.workers) if ray else None) as executor:
        yield executor


def progress_opt():
    """`--progress/--no-progress`."""
    return opt(True, PROGRESS_HELP)


def add_arguments(parser: argparse.ArgumentParser, config_cls) -> None:
    """Add one option per field of `config_cls` (underscores become dashes)."""
    hints = typing.get_type_hints(config_cls)
    for f in dataclasses.fields(config_cls):
        meta = f.metadata
        kind = hints[f.name]
        if meta.get("dotted"):
            forms = ", ".join(f"--{p}.OPTION VALUE" for p in meta["dotted"])
            parser.epilog = (parser.epilog or "") + f"{forms}: {meta['help']}\n"
            continue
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


def config_from_args(config_cls, args: argparse.Namespace, extra: list[str] | None = None):
    """The config dataclass filled from parsed arguments; `extra`, the arguments argparse
    did not know, are the dotted flags of the config's `dotted` field.

    Raises:
        ConfigError: an argument that is no option of the command, or a dotted flag
            without its value.
    """
    values = {}
    dotted = None
    for f in dataclasses.fields(config_cls):
        if f.metadata.get("dotted"):
            dotted = f.name
        else:
            values[f.name] = getattr(args, f.name)
    pairs = dotted_flags(extra or [], allowed=dotted is not None)
    if dotted is not None:
        values[dotted] = pairs
    return config_cls(**values)


def dotted_flags(extra: list[str], *, allowed: bool = True) -> dict[str, str]:
    """`--a.b VALUE` and `--a.b=VALUE` pairs as {"a.b": "VALUE"}.

    >>> dotted_flags(["--policy.guard.brake_s", "0.25", "--pilot.threshold=0"])
    {'policy.guard.brake_s': '0.25', 'pilot.threshold': '0'}
    """
    out: dict[str, str] = {}
    i = 0
    while i < len(extra):
        arg = extra[i]
        name = arg[2:].split("=", 1)[0] if arg.startswith("--") else ""
        if not allowed or "." not in name or not all(name.split(".")):
            raise ConfigError(f"unrecognized argument {arg!r}; see --help for the options.")
        if "=" in arg:
            out[name] = arg.split("=", 1)[1]
            i += 1
            continue
        if i + 1 >= len(extra) or extra[i + 1].startswith("--"):
            raise ConfigError(f"{arg} needs a value: {arg} VALUE (or {arg}=VALUE).")
        out[name] = extra[i + 1]
        i += 2
    return out


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None


#: the longest simulated time one trial or episode may run: beyond it a run has no end in
#: sight and shows no progress (an hour of simulated driving is 36,000 control steps)
MAX_SECONDS = 3600.0
#: the most worker processes a command starts
MAX_WORKERS = 64
MAX_RAY_WORKERS = 4096  #: Ray tasks at once (a cluster's CPUs)


def check_seconds(flag: str, value: float, what: str, high: float = MAX_SECONDS) -> None:
    """Raise ConfigError (a ValueError) unless `0 < value <= high` (seconds; `what` says per
    what).

    >>> check_seconds("--seconds", float("inf"), "per trial")
    Traceback (most recent call last):
    ...
    visavoid.errors.ConfigError: --seconds must be above 0 s and at most 3600 s per trial. Got inf.
    """
    if not (isinstance(value, (int, float)) and 0 < value <= high):
        per = f" {what}" if what else ""
        raise ConfigError(f"{flag} must be above 0 s and at most {high:g} s{per}. Got {value}.")


def check_count(flag: str, value: int, low: int = 1, high: int | None = None, what: str = ""):
    """Raise ConfigError (a ValueError) unless `value` is an int in `low..high` (`what`: a
    note on why).

    >>> check_count("--workers", 1000, 1, 64, "worker processes")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    visavoid.errors.ConfigError: --workers must be a whole number in 1..64 (worker ... Got 1000.
    """
    ok = isinstance(value, int) and low <= value and (high is None or value <= high)
    if not ok:
        note = f" ({what})" if what else ""
        if high is None:
            raise ConfigError(f"{flag} must be at least {low}{note}. Got {value}.")
        raise ConfigError(f"{flag} must be a whole number in {low}..{high}{note}. Got {value}.")


def check_workers(value: int, flag: str = "--workers", *, ray: str | None = None) -> None:
    """Raise ConfigError (a ValueError) unless `1 <= value <= MAX_WORKERS` (with `ray`, a
    cluster's tasks at once: `MAX_RAY_WORKERS`)."""
    if ray:
        check_count(flag, value, 1, MAX_RAY_WORKERS, "Ray tasks at once")
    else:
        check_count(flag, value, 1, MAX_WORKERS, "worker processes")


def check_out_folder(path: Path, flag: str = "--out") -> None:
    """Raise OutputExistsError (a FileExistsError) when `path` exists and is not a folder
    (checked before a long run that would write into it only at its end)."""
    if path.exists() and not path.is_dir():
        raise OutputExistsError(f"{flag} {path} is a file, not a folder; pass a folder.")
    for parent in path.parents:
        if parent.exists() and not parent.is_dir():
            raise OutputExistsError(f"{flag} {path}: {parent} is a file, not a folder.")


def reuse_failed_collection(
    root: Path, done: Path, resume_hint: str = "", *, overwrite: bool = False
) -> None:
    """Make `root` ready for a new collection: absent is fine; a dataset folder with no
    finished episode (what a collection that failed early leaves: meta.json, perhaps an
    interrupted `.partial` episode) is emptied and reused, with a note; anything else is
    refused, the message saying what the folder holds. `done` is the file a finished
    collection writes (collect.json); `resume_hint` is how to go on with one that stopped.

    With `overwrite` (the user asked: `--overwrite`) the episodes and metadata of an
    earlier collection there, finished or not, are removed and the folder reused; files
    that a collection does not write are still refused.

    Raises:
        OutputExistsError: (a FileExistsError) `root` holds finished episodes or other
            files, or is a file.
    """
    from visavoid.data.dataset import EPISODE_RE

    if not root.exists():
        return
    if not root.is_dir():
        raise OutputExistsError(f"{root} is a file, not a folder; pass another --out.")
    if done.exists() and not overwrite:
        raise OutputExistsError(
            f"{root} already exists and holds a finished collection ({done.name}); pass "
            f"another --out."
        )
    files = list(root.iterdir())
    finished = [p for p in files if (m := EPISODE_RE.fullmatch(p.name)) and not m[2]]
    ours = ("meta.json", "collect.run.json")
    leftovers = [p for p in files if p.name in ours or EPISODE_RE.fullmatch(p.name)]
    if finished and not overwrite:
        raise OutputExistsError(
            f"{root} holds {len(finished)} finished episode(s) of a collection that did not "
            f"finish (no {done.name}); they are kept: {resume_hint}pass another --out (or "
            f"remove the folder) to collect anew."
        )
    if len(leftovers) != len(files):
        raise OutputExistsError(f"{root} already exists and holds other files; pass another --out.")
    for p in leftovers:  # meta.json and the episodes of an earlier run, nothing else
        p.unlink()
    if finished:
        done.unlink(missing_ok=True)
        print(
            f"note: --overwrite: removed the {len(finished)} episode(s) in {root}; collecting anew"
        )
    elif files:
        print(f"note: {root} holds no finished episode (a collection that failed); reusing it")


def prefixed(overrides: dict[str, str], prefix: str, needs: str | None = None) -> dict:
    """The dotted flags `--PREFIX.PATH VALUE` of `overrides` as {PATH: value}, each value read
    as JSON where it parses (`0.25`, `true`), else as text.

    Raises:
        ConfigError: a flag of another prefix, or flags given without `needs` (the option
            they need, named in the message) when `needs` is set to "".
    """
    from visavoid.core.config import parse_value

    out = {}
    for flag, text in overrides.items():
        head, _, path = flag.partition(".")
        if head != prefix:
            raise ConfigError(
                f"unrecognized argument --{flag}; this command's dotted flags are "
                f"--{prefix}.OPTION VALUE."
            )
        out[path] = parse_value(text)
    if out and needs == "":
        raise ConfigError(f"--{prefix}.OPTION sets the {prefix}'s options: it needs --{prefix}.")
    return out
