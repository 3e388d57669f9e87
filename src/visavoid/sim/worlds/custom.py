"""Hand-built worlds: a textured room (or open ground) holding exactly the solids you give.

For experiments and tests that need obstacles at known places.

>>> from visavoid.sim.worlds.base import Obstacle, ObstacleClass
>>> box = Obstacle("box", (3.0, 5.0, 0.5), (0.25, 0.6, 0.5), ObstacleClass.FURNITURE, "solid")
>>> w = custom_world([box], size_m=(8.0, 10.0), starts=[(1.0, 5.0, 0.0)])
>>> round(w.clearance_m(1.0, 5.0), 3)
1.0
"""

from __future__ import annotations

import numpy as np

from visavoid.errors import ConfigError
from visavoid.sim.textures import TextureBank, TextureStyle
from visavoid.sim.worlds.base import Obstacle, World, rect_room

#: materials every custom world provides: `solid` for boxes, `round` for round solids
MATERIALS = ("floor", "wall", "solid", "round")


def custom_world(
    obstacles: list[Obstacle] = (),
    *,
    size_m: tuple[float, float] = (10.0, 10.0),
    walls: bool = True,
    outdoor: bool = False,
    starts: list[tuple[float, float, float]] | None = None,
) -> World:
    """A `size_m` rectangle from (0, 0), walled unless `walls=False`, holding `obstacles`.

    Args:
        obstacles: solids, each with material "solid" (boxes) or "round" (round solids).
        size_m: (x, y) extent, m.
        walls: surround the area with walls 2.5 m high.
        outdoor: add a sky (for the aerial robot).
        starts: start poses `(x_m, y_m, yaw_rad)`; the centre, facing +x, by default.

    Raises:
        ValueError: an obstacle names a material the world does not have.
    """
    for ob in obstacles:
        if ob.material not in MATERIALS:
            raise ConfigError(f"Obstacle material must be one of {MATERIALS}. Got {ob.material!r}.")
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
        name="custom",
        seed=0,
        options={},
        description="hand-built world",
        bounds_m=(0.0, 0.0, sx, sy),
        textures=bank,
        floor_material="floor",
        obstacles=list(obstacles),
        walls=rect_room(0, 0, sx, sy, 2.5, "wall") if walls else [],
        starts=starts or [(sx / 2, sy / 2, 0.0)],
        outdoor=outdoor,
    )
