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
from visavoid.sim.worlds.parts import Randomizer, add_texture

#: materials every custom world provides: `solid` for boxes, `round` for round solids
MATERIALS = ("floor", "wall", "solid", "round")
_FLOOR = TextureStyle((90, 100, 110), n_marks=600, mark_px=(2, 6))
_WALL = TextureStyle((180, 170, 150))
_SOLID = TextureStyle((150, 110, 70))
_ROUND = TextureStyle((120, 120, 120))


def custom_world(
    obstacles: list[Obstacle] = (),
    *,
    size_m: tuple[float, float] = (10.0, 10.0),
    walls: bool = True,
    outdoor: bool = False,
    starts: list[tuple[float, float, float]] | None = None,
    randomize_seed: int | None = None,
) -> World:
    """A `size_m` rectangle from (0, 0), walled unless `walls=False`, holding `obstacles`.

    Args:
        obstacles: solids, each with material "solid" (boxes) or "round" (round solids).
        size_m: (x, y) extent, m.
        walls: surround the area with walls 2.5 m high.
        outdoor: add a sky (for the aerial robot).
        starts: start poses `(x_m, y_m, yaw_rad)`; the centre, facing +x, by default.
        randomize_seed: draw randomised looks from this seed (`Randomizer`: materials,
            lights, decor, camera model); None for the plain looks.

    Raises:
        ValueError: an obstacle names a material the world does not have.
    """
    for ob in obstacles:
        if ob.material not in MATERIALS:
            raise ConfigError(f"Obstacle material must be one of {MATERIALS}. Got {ob.material!r}.")
    rng = np.random.default_rng(0)
    looks = None
    if randomize_seed is not None:
        looks = Randomizer(np.random.default_rng([int(randomize_seed), 1]))
    bank = TextureBank()
    for name, style, kind, per_m, surface in (
        ("floor", _FLOOR, "2d", 2.0, "ground" if outdoor and not walls else "floor"),
        ("wall", _WALL, "2d", 1.0, "wall"),
        ("solid", _SOLID, "2d", None, "solid"),
        ("round", _ROUND, "cube", None, "solid"),
    ):
        add_texture(bank, name, style, rng, looks, kind=kind, per_m=per_m, surface=surface)
    sx, sy = size_m
    world = World(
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
    if looks is not None:
        looks.finish(world)
        world.options = {"randomize": True, "randomize_seed": int(randomize_seed)}
    return world
