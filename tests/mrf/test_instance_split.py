"""Splitting labelled images three ways by world instance, never an instance across parts."""

from __future__ import annotations

import numpy as np
import pytest

from visavoid.errors import ConfigError
from visavoid.mrf.images import (
    file_blocks,
    instance_split,
    render_labelled_images,
    world_instance,
)


def _rendered_names(per_world: dict[str, list[int]]) -> tuple[list[str], list[str]]:
    """Names as `render_labelled_images` writes them (index counted per world) and worlds."""
    names, worlds = [], []
    for world, renders in per_world.items():
        made = 0
        for seed, n in zip(range(1000, 1000 + len(renders)), renders, strict=True):
            for _ in range(n):
                names.append(f"{world}-{seed * 7919}-{made:04d}.png")
                worlds.append(world)
                made += 1
    return names, worlds


# instances of 8 renders and last ones cut short, as 30 images a world give
NAMES, WORLDS = _rendered_names({"trees": [8, 8, 8, 6], "poles": [8, 8, 8, 6],
                                 "fences": [8, 8, 8, 8, 8, 2], "buildings": [8, 2, 5]})  # fmt: skip
INSTANCES = [world_instance(n) for n in NAMES]


def test_the_parts_are_disjoint_by_instance_and_cover_every_image():
    train, val, test = instance_split(INSTANCES, seed=3, strata=WORLDS)
    parts = [set(p.tolist()) for p in (train, val, test)]
    assert sorted([*train, *val, *test]) == list(range(len(NAMES)))  # each image once
    inst = [{INSTANCES[i] for i in p} for p in parts]
    assert not inst[0] & inst[1] and not inst[0] & inst[2] and not inst[1] & inst[2]
    for world in ("trees", "poles", "fences", "buildings"):  # 3+ instances: in every part
        assert all(any(WORLDS[i] == world for i in p) for p in parts), world
    # 60/20/20 of each world's instances: 6 fence instances give 4/1/1
    fences = [sum(1 for i in sorted(s) if i.startswith("fences-")) for s in inst]
    assert fences == [4, 1, 1]


def test_the_same_seed_gives_the_same_split_and_other_seeds_others():
    first = instance_split(INSTANCES, seed=3, strata=WORLDS)
    again = instance_split(INSTANCES, seed=3, strata=WORLDS)
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)
    others = [instance_split(INSTANCES, seed=s, strata=WORLDS)[2].tolist() for s in range(4, 9)]
    assert any(o != first[2].tolist() for o in others)


def test_small_strata_keep_training_instances_first():
    inst = ["a", "a", "b", "c", "c", "c"]  # one stratum of 3 instances: one in each part
    train, val, test = instance_split(inst, seed=0)
    assert sorted(len({inst[i] for i in p}) for p in (train, val, test)) == [1, 1, 1]
    train, val, test = instance_split(["a", "b"], seed=0)  # 2 instances: all to training
    assert train.tolist() == [0, 1] and len(val) == len(test) == 0


def test_bad_fractions_and_strata_are_refused():
    with pytest.raises(ConfigError, match="their sum must be below 1 to leave instances"):
        instance_split(INSTANCES, val_fraction=0.5, test_fraction=0.5)
    with pytest.raises(ConfigError, match="'test_fraction' parameter of instance_split"):
        instance_split(INSTANCES, test_fraction=-0.1)
    with pytest.raises(ValueError, match="Instance 'a' is in strata 'x' and 'y'"):
        instance_split(["a", "a"], strata=["x", "y"])


def test_world_instances_and_file_blocks():
    assert world_instance("fences-12-0003.png") == "fences-12"
    with pytest.raises(ValueError, match="group loaded files with file_blocks"):
        world_instance("0016E5_08010.png")
    blocks = file_blocks([f"f{i:02d}.png" for i in range(10)][::-1], size=4)
    assert blocks == ("block-2", "block-2", "block-1", *["block-1"] * 3, *["block-0"] * 4)


def test_renders_name_their_instance_and_skip_the_reserved_test_worlds(monkeypatch):
    from visavoid.evaluation import protocol

    data = render_labelled_images(4, ("poles",), seed=5, size=(48, 64), per_world=2)
    instances = [world_instance(n) for n in data.names]
    assert len(set(instances)) == 2 and instances[0] == instances[1]  # two renders each
    first = int(instances[0].split("-")[1])
    # were the first world seed drawn reserved for the benchmark's test, it is drawn again
    monkeypatch.setattr(protocol, "TEST_SEEDS", range(first, first + 1))
    redrawn = render_labelled_images(1, ("poles",), seed=5, size=(48, 64), per_world=2)
    assert int(world_instance(redrawn.names[0]).split("-")[1]) != first
