"""The options most commands share are declared once (`cli/_args.py`) and mean the same in
every command: `--world-seed` the world layout, `--seed` every other random draw."""

from __future__ import annotations

import dataclasses
import importlib

import numpy as np
import pytest

from visavoid.cli import COMMANDS
from visavoid.cli._args import PROGRESS_HELP, SEED_HELP, WORKERS_HELP, WORLD_SEED_HELP

SHARED = {
    "seed": SEED_HELP,
    "world_seed": WORLD_SEED_HELP,
    "workers": WORKERS_HELP,
    "progress": PROGRESS_HELP,
}


def _fields():
    for command, (module, _) in COMMANDS.items():
        for f in dataclasses.fields(importlib.import_module(module).Config):
            if f.name in SHARED:
                yield command, f


@pytest.mark.parametrize(("command", "field"), list(_fields()), ids=lambda x: getattr(x, "name", x))
def test_a_shared_option_says_what_it_means_in_the_same_words(command, field):
    assert field.metadata["help"].startswith(SHARED[field.name]), (
        f"visavoid {command} --{field.name.replace('_', '-')}: declare it with "
        f"visavoid.cli._args.{field.name}_opt"
    )


def test_every_command_that_builds_worlds_has_both_seeds():
    have = {(c, f.name) for c, f in _fields()}
    for command in ("view", "drive", "evaluate", "collect-keys", "demo"):
        assert {(command, "seed"), (command, "world_seed")} <= have, command


def test_in_drive_the_world_seed_picks_the_layout_and_the_seed_the_starts(tmp_path):
    from visavoid.cli import drive

    def run(out, **seeds):
        cfg = drive.Config(
            out=tmp_path / out, world="office", episodes=1, steps=3, progress=False, **seeds
        )
        return drive.run(cfg)

    a = run("a", world_seed=1, seed=0)
    b = run("b", world_seed=1, seed=5)
    c = run("c", world_seed=2, seed=0)
    assert a.world.describe() == b.world.describe() != c.world.describe()
    assert not np.array_equal(a.paths[0][0], b.paths[0][0])  # another start pose
