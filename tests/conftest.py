"""Shared test helpers: hand-built worlds with solids at known places."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from visavoid.sim.textures import TextureBank, TextureStyle
from visavoid.sim.worlds.base import Obstacle, ObstacleClass, World, rect_room

SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def hand_world(obstacles=(), *, size_m=(10.0, 10.0), walls=True, outdoor=False, starts=None):
    """A textured square room (or open ground) holding exactly `obstacles`."""
    rng = np.random.default_rng(0)
    bank = TextureBank()
    bank.add(
        "floor",
        TextureStyle((90, 100, 110), n_marks=600, mark_px=(2, 6)),
        rng,
        repeat=(2, 2),
        uniform=True,
    )
    bank.add("wall", TextureStyle((180, 170, 150)), rng, repeat=(1, 1), uniform=True)
    bank.add("solid", TextureStyle((150, 110, 70)), rng)
    bank.add("round", TextureStyle((120, 120, 120)), rng, kind="cube")
    sx, sy = size_m
    return World(
        name="hand",
        seed=0,
        options={},
        description="hand-built test world",
        bounds_m=(0.0, 0.0, sx, sy),
        textures=bank,
        floor_material="floor",
        obstacles=list(obstacles),
        walls=rect_room(0, 0, sx, sy, 2.5, "wall") if walls else [],
        starts=starts or [(sx / 2, sy / 2, 0.0)],
        outdoor=outdoor,
    )


@pytest.fixture
def make_hand_world():
    return hand_world


__all__ = ["SHARED_DATA", "Obstacle", "ObstacleClass", "hand_world"]
