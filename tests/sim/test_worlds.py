"""World registry contract: determinism, options, start poses, textures that LK can track."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from visavoid.errors import UnknownNameError
from visavoid.sim.scene import RobotMJCF, world_mjcf
from visavoid.sim.worlds import make_world, registry, world_names

CASES = [
    (name, variant)
    for name, e in registry().items()
    for variant in (e.options.get("variant") or (None,))
]
IDS = [n if v is None else f"{n}-{v}" for n, v in CASES]
EMPTY = RobotMJCF(body="")


def _make(name, variant, seed, **kw):
    return make_world(name, seed, **({"variant": variant} if variant else {}), **kw)


@pytest.mark.parametrize(("name", "variant"), CASES, ids=IDS)
def test_same_seed_same_world_bit_for_bit(name, variant):
    a, b = _make(name, variant, 3), _make(name, variant, 3)
    assert a.obstacles == b.obstacles and a.walls == b.walls and a.starts == b.starts
    assert a.textures.assets() == b.textures.assets()
    assert world_mjcf(a, EMPTY) == world_mjcf(b, EMPTY)
    c = _make(name, variant, 4)
    assert c.textures.assets() != a.textures.assets() or c.obstacles != a.obstacles


@pytest.mark.parametrize(("name", "variant"), CASES, ids=IDS)
def test_world_has_free_starts_and_obstacles(name, variant):
    w = _make(name, variant, 0)
    assert w.obstacles, "every world holds obstacles"
    assert len(w.starts) >= 3
    clear = 1.0 if w.outdoor else 0.3
    for x, y, _ in w.starts:
        assert w.clearance_m(x, y, max_height_m=1.0) > clear
        x0, y0, x1, y1 = w.bounds_m
        assert x0 <= x <= x1 and y0 <= y <= y1


def test_randomize_changes_looks_deterministically():
    plain = make_world("office", 1)
    r1, r2 = make_world("office", 1, randomize=True), make_world("office", 1, randomize=True)
    assert r1.textures.assets() == r2.textures.assets()
    assert r1.textures.assets() != plain.textures.assets()
    assert r1.light_diffuse != plain.light_diffuse or r1.light_dir != plain.light_dir


def test_unknown_world_suggests_the_closest_name():
    with pytest.raises(
        UnknownNameError, match=r"`coridor` doesn't exist\. Did you mean: `corridor`"
    ):
        make_world("coridor")


def test_bad_options_and_seeds_are_named():
    with pytest.raises(ValueError, match="option 'variant' must be one of"):
        make_world("gate", variant="open")
    with pytest.raises(ValueError, match="has no option"):
        make_world("office", colour="red")
    with pytest.raises(ValueError, match="non-negative int"):
        make_world("office", -1)


def test_world_names_by_kind():
    assert set(world_names("outdoor")) == {
        "trees",
        "poles",
        "fences",
        "buildings",
        "mixed",
        "sequence",
    }
    assert {"office", "lab", "corridor"} <= set(world_names("indoor"))


@pytest.mark.parametrize("name", ["office", "lab", "corridor", "hallway"])
def test_lucas_kanade_tracks_most_of_a_64x24_grid(name):
    """The paper's flow set-up: bottom half of 128x96 frames, 64x24 grid, 15x15, 3 levels."""
    from visavoid.robot import Command
    from visavoid.sim.sim_robot import make_sim_robot

    world = make_world(name, 0)
    robot = make_sim_robot(world, "pioneer", seed=0, start=0)
    ys, xs = np.mgrid[0:24, 0:64]
    grid = np.stack([(xs + 0.5) * 2.0, (ys + 0.5) * 2.0], -1).reshape(-1, 1, 2).astype(np.float32)
    fractions = []
    for _ in range(3):
        robot.apply(Command(0.2, 0.0))
    prev = robot.observe().images
    for _ in range(4):
        robot.apply(Command(0.2, 0.0))
        cur = robot.observe().images
        for cam in ("left", "right"):
            a = cv2.cvtColor(prev[cam][48:], cv2.COLOR_RGB2GRAY)
            b = cv2.cvtColor(cur[cam][48:], cv2.COLOR_RGB2GRAY)
            _, status, _ = cv2.calcOpticalFlowPyrLK(a, b, grid, None, winSize=(15, 15), maxLevel=3)
            fractions.append(status.mean())
        prev = cur
    robot.close()
    assert np.mean(fractions) > 0.85, fractions
