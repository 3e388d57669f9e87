"""The `visavoid` command line: one module per command, each a thin layer over the library.

Every command module holds a `Config` dataclass and `run(cfg)`, which tests call directly.

Errors: a `VisavoidError` (a bad option, a missing or foreign input, an output that exists)
is printed as one line, ``visavoid COMMAND: error: MESSAGE``, and the exit status is 2. So
is an error the operating system raised on a path (`FileNotFoundError`, `FileExistsError`,
`NotADirectoryError`, `IsADirectoryError`, `PermissionError` carrying the path in
`filename`): a command's paths are the user's, and the line names the path. Every other
exception is a bug, not a user mistake, and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from visavoid import __version__
from visavoid.cli._args import add_arguments, config_from_args
from visavoid.errors import VisavoidError

#: command -> (module, one-line help)
COMMANDS = {
    "demo": ("visavoid.cli.demo", "run the three systems at small scale (NNOA, MRF, FumeBot CNN)"),
    "worlds": ("visavoid.cli.worlds", "list the registered worlds"),
    "view": ("visavoid.cli.view", "draw a world from above with each camera's view"),
    "drive": ("visavoid.cli.drive", "drive a robot with a scripted driver, recording a dataset"),
    "collect": ("visavoid.cli.collect", "collect optical-flow samples with the VFF expert"),
    "collect-keys": ("visavoid.cli.collect_keys", "record key-driving data on FumeBot courses"),
    "train": ("visavoid.cli.train", "train a model (nnoa, mrf, cnn)"),
    "train-pilot": (
        "visavoid.cli.train_pilot",
        "the FumeBot pilot recipe: operator drives, imitation, aggregation rounds and RL, "
        "chosen on validation seeds",
    ),
    "evaluate": ("visavoid.cli.evaluate", "closed-loop trials of policies from the same starts"),
    "score": (
        "visavoid.cli.score",
        "score a single-image model on real photos: ROC AUC (blocked/free) or Table I (labelled)",
    ),
    "benchmark": (
        "visavoid.cli.benchmark",
        "the whole protocol on reserved test seeds, with baselines: results.json, report.html",
    ),
    "sweep": (
        "visavoid.cli.sweep",
        "sweep a policy's (or trainer's) options with Ray Tune, scored on validation seeds",
    ),
    "configure": ("visavoid.cli.configure", "show or set the policy config a model runs with"),
    "analyze": ("visavoid.cli.analyze", "weights analysis of a trained model (nnoa)"),
    "keys": ("visavoid.cli.keys", "make CurveZMQ key pairs for the robot link"),
    "robot-agent": ("visavoid.cli.robot_agent", "serve a robot over the link (sim or hardware)"),
    "ui": ("visavoid.cli.ui", "the web UI: drive, record and supervise a robot agent"),
}


#: errors the operating system raises on a path that a user names; printed as one line when
#: they carry the path (`filename`)
OS_PATH_ERRORS = (
    FileExistsError,
    FileNotFoundError,
    NotADirectoryError,
    IsADirectoryError,
    PermissionError,
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="visavoid",
        description="Learned obstacle avoidance from camera images, in simulated worlds and "
        "on real robots.",
    )
    parser.add_argument("--version", action="version", version=f"visavoid {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_text) in COMMANDS.items():
        mod = importlib.import_module(module)
        p = sub.add_parser(
            name,
            help=help_text,
            description=mod.__doc__.split("\n\n")[0],
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        add_arguments(p, mod.Config)
        p.set_defaults(_module=mod)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `visavoid` console script; returns the exit status.

    A user error (a `VisavoidError`, or an `OS_PATH_ERRORS` error naming its path) prints one
    line and returns 2; any other exception propagates with its traceback.
    """
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if args.command is None:
        if extra:
            parser.error(f"unrecognized arguments: {' '.join(extra)}")
        parser.print_help()
        return 2
    mod = args._module
    try:
        cfg = config_from_args(mod.Config, args, extra)
        mod.run(cfg)
    except VisavoidError as exc:
        return _user_error(args.command, str(exc))
    except OS_PATH_ERRORS as exc:
        if exc.filename is None:  # raised by hand, not by the OS: a VisavoidError is due
            raise
        return _user_error(args.command, f"{exc.strerror}: {exc.filename}")
    return 0


def _user_error(command: str, message: str) -> int:
    print(f"visavoid {command}: error: {message}", file=sys.stderr)
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
