"""The README's typical runs follow the CLI: each parses, names known policies and worlds, and
reads only what an earlier command of the same block wrote."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from visavoid.cli import build_parser
from visavoid.cli._args import dotted_flags
from visavoid.policies import policy_names
from visavoid.sim.worlds import world_names

README = Path(__file__).parents[2] / "README.md"


def usage_block(text: str) -> list[list[str]]:
    """The `visavoid ...` lines of the first bash block under "## Using it", comments cut."""
    section = text[text.index("## Using it\n") :]
    block = re.search(r"```bash\n(.*?)```", section, re.S)
    assert block, "no bash block under '## Using it'"
    commands = []
    for line in block.group(1).splitlines():
        line = line.split("  #")[0].strip().removesuffix("&").strip()
        if line.startswith("visavoid "):
            commands.append(shlex.split(line)[1:])
    return commands


def policies_of(value: str) -> list[str]:
    return [p.split("=", 1)[-1] for p in value.split(",")]


def check_chain(commands: list[list[str]]) -> None:
    parser = build_parser()
    made: set[str] = set()
    for argv in commands:
        args, extra = parser.parse_known_args(argv)
        args.overrides = dotted_flags(extra)
        read = ("data",) if args.command == "train" else ("model",)  # train's `model`: the kind
        for name in read:
            path = getattr(args, name, None)
            if path is not None:
                assert str(path) in made, f"`{shlex.join(argv)}` reads {path} before it is written"
        if args.command == "evaluate":
            known = policy_names() + (["course-operator"] if args.tests else [])  # its expert
            for policy in policies_of(args.policies):
                if "/" in policy:  # a model's path
                    assert policy in made, f"`{shlex.join(argv)}` reads {policy} unwritten"
                else:
                    assert policy in known, f"unknown policy {policy!r}"
            for flag in args.overrides:
                label = flag.split(".")[0]
                assert label == "policy" or f"{label}=" in args.policies, (
                    f"--{flag} names {label!r}, not a label"
                )
        if getattr(args, "world", None) is not None:
            assert args.world in world_names()
        out = getattr(args, "out", None)
        if out is not None:
            made.add(str(out))


def test_readme_runs_parse_and_chain():
    commands = usage_block(README.read_text())
    assert {c[0] for c in commands} >= {"collect", "train", "evaluate", "collect-keys", "ui"}
    check_chain(commands)


def test_the_check_catches_a_model_read_before_it_is_trained():
    text = README.read_text().replace("--out runs/keys/cnn", "--out runs/keys/other")
    with pytest.raises(AssertionError, match="before it is written"):
        check_chain(usage_block(text))


def test_the_check_catches_an_unknown_policy():
    text = README.read_text().replace("--policies cnn,course-operator", "--policies cnn,operator")
    with pytest.raises(AssertionError, match="unknown policy 'operator'"):
        check_chain(usage_block(text))
