"""`bench/nnoa_recipe.sh`, the paper-scale NNOA commands (docs/measured.md), follows the CLI."""

from __future__ import annotations

import re
import shlex
import subprocess
from pathlib import Path

from visavoid.cli import build_parser
from visavoid.cli._args import dotted_flags

RECIPE = Path(__file__).parents[2] / "bench" / "nnoa_recipe.sh"
VARIABLES = {"OUT": "/tmp/r", "M": "/tmp/r/models", "BACKEND": "lk", "WORLD_SEED": "500"}


def recipe_commands() -> list[list[str]]:
    """Every `visavoid ...` command of the script, continuation lines joined, variables set."""
    text = RECIPE.read_text().replace("\\\n", " ")
    commands = []
    for line in text.splitlines():
        line = line.strip()
        if not line.startswith("visavoid "):
            continue
        line = re.sub(
            r"\$\{?(\w+)\}?",
            lambda m: VARIABLES.get(m.group(1), "office" if m.group(1) == "world" else m[0]),
            line,
        )
        commands.append(shlex.split(line)[1:])
    return commands


def test_recipe_commands_parse_and_chain():
    commands = recipe_commands()
    assert [c[0] for c in commands].count("collect") == 4
    parser = build_parser()
    made = set()
    for argv in commands:
        args, extra = parser.parse_known_args(argv)
        args.overrides = dotted_flags(extra)
        if args.command == "collect":
            assert args.backend == "lk"
            made.add(str(args.out))
        elif args.command == "train":
            assert Path(args.data) == Path("/tmp/r")
            for extra in filter(None, args.extra.split(",")):
                assert extra in made, f"{extra} is used before a collect writes it"
            made.add(str(args.out))
        if getattr(args, "driver", None):
            assert str(args.driver) in made, f"driver {args.driver} is used before it is trained"
        if args.command == "configure":
            assert str(args.model) in made, f"{args.model} is configured untrained"
            assert args.overrides, "configure without options only prints"
        if args.command == "evaluate":
            for entry in args.policies.split(","):
                target = entry.split("=")[-1]
                if "/" in target:
                    assert target in made, f"{target} is evaluated untrained"
    assert commands[-1][0] == "evaluate"


def test_recipe_rejects_an_unknown_backend_before_it_runs_anything():
    done = subprocess.run(["bash", str(RECIPE), "flow"], capture_output=True, text=True)
    assert done.returncode == 2
    assert "backend must be lk or dis" in done.stderr
