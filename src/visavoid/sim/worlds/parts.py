"""Building blocks shared by the world generators: solids and texture palettes."""

from __future__ import annotations

import math

import numpy as np

from visavoid.sim.textures import TextureBank, TextureStyle, jitter_style
from visavoid.sim.worlds.base import Obstacle, ObstacleClass, World, rect_room

# Palettes (base RGB, mark spread, mark count, mark size): carpet and vinyl are the seen and
# unseen indoor floors of the optical-flow experiments.
CARPET = TextureStyle((70, 80, 105), spread=45, n_marks=1400, mark_px=(1, 4))
VINYL = TextureStyle((190, 185, 170), spread=70, n_marks=500, mark_px=(2, 10))
PAINT = TextureStyle((200, 195, 180), spread=50, n_marks=350, mark_px=(2, 12))
LAB_PAINT = TextureStyle((175, 200, 190), spread=50, n_marks=350, mark_px=(2, 12))
WOOD = TextureStyle((150, 105, 60), spread=40, n_marks=400, mark_px=(2, 10), rect_fraction=0.9)
METAL = TextureStyle((140, 145, 150), spread=45, n_marks=350, mark_px=(2, 8))
CARDBOARD = TextureStyle((170, 130, 85), spread=40, n_marks=350, mark_px=(2, 9))
PLASTIC_WHITE = TextureStyle((220, 220, 215), spread=50, n_marks=300, mark_px=(2, 9))
GRASS = TextureStyle((70, 120, 50), spread=45, n_marks=1600, mark_px=(1, 4))
BARK = TextureStyle((90, 65, 45), spread=35, n_marks=500, mark_px=(1, 6), rect_fraction=0.8)
LEAVES = TextureStyle((50, 110, 45), spread=50, n_marks=700, mark_px=(2, 7), rect_fraction=0.1)
CONCRETE = TextureStyle((150, 150, 145), spread=40, n_marks=500, mark_px=(2, 8))
FACADE = TextureStyle((165, 120, 95), spread=55, n_marks=300, mark_px=(4, 14), rect_fraction=1.0)
BLUE = TextureStyle((40, 70, 170), spread=45, n_marks=350, mark_px=(2, 12))
# Paper cylinders of the FumeBot courses: orange, and the colours that replaced some of them.
ORANGE = TextureStyle((230, 120, 35), spread=45, n_marks=350, mark_px=(2, 10))
MAGENTA = TextureStyle((200, 45, 160), spread=45, n_marks=350, mark_px=(2, 10))
GREEN = TextureStyle((50, 160, 70), spread=45, n_marks=350, mark_px=(2, 10))


def add_texture(
    bank: TextureBank,
    name: str,
    style: TextureStyle,
    rng: np.random.Generator,
    randomize: bool,
    *,
    kind: str = "2d",
    per_m: float | None = None,
) -> str:
    """Add a material, jittering its colours when `randomize`; planes tile `per_m` per metre."""
    if randomize:
        style = jitter_style(style, rng)
    if per_m is None:
        return bank.add(name, style, rng, kind=kind)
    return bank.add(name, style, rng, kind=kind, repeat=(per_m, per_m), uniform=True)


def box(x, y, half_x, half_y, height, klass, material, *, yaw=0.0, z0=0.0) -> Obstacle:
    """A box standing on the floor (or from height `z0`), footprint half sizes in metres."""
    return Obstacle(
        "box",
        (float(x), float(y), z0 + height / 2),
        (float(half_x), float(half_y), height / 2),
        klass,
        material,
        (0.0, 0.0, float(yaw)),
    )


def cylinder(x, y, radius, height, klass, material, *, z0=0.0) -> Obstacle:
    """An upright cylinder standing on the floor."""
    return Obstacle(
        "cylinder",
        (float(x), float(y), z0 + height / 2),
        (float(radius), height / 2),
        klass,
        material,
    )


def lying_cylinder(x, y, radius, length, yaw, klass, material) -> Obstacle:
    """A cylinder lying on the floor, its axis along `yaw`."""
    return Obstacle(
        "cylinder",
        (float(x), float(y), float(radius)),
        (float(radius), length / 2),
        klass,
        material,
        (0.0, math.pi / 2, float(yaw)),
    )


def room(
    rng: np.random.Generator,
    randomize: bool,
    size_x: float,
    size_y: float,
    floor_style: TextureStyle,
    wall_style: TextureStyle,
    wall_name: str = "wall",
) -> World:
    """An empty rectangular room (0, 0)-(size_x, size_y): textured floor, 2.5 m walls, light."""
    bank = TextureBank()
    floor = add_texture(bank, "floor", floor_style, rng, randomize, per_m=2.0)
    wall = add_texture(bank, wall_name, wall_style, rng, randomize, per_m=1.0)
    light_dir, diffuse = light(rng, randomize)
    return World(
        name="",
        seed=0,
        options={},
        description="",
        bounds_m=(0.0, 0.0, size_x, size_y),
        textures=bank,
        floor_material=floor,
        walls=rect_room(0.0, 0.0, size_x, size_y, 2.5, wall),
        light_dir=light_dir,
        light_diffuse=diffuse,
    )


def light(rng: np.random.Generator, randomize: bool) -> tuple[tuple[float, float, float], float]:
    """Direction and brightness of the main light; random within a range when `randomize`."""
    if not randomize:
        return (0.3, 0.2, -1.0), 0.7
    d = (float(rng.uniform(-0.6, 0.6)), float(rng.uniform(-0.6, 0.6)), -1.0)
    return d, float(rng.uniform(0.45, 0.95))


__all__ = ["ObstacleClass", "add_texture", "box", "cylinder", "light", "lying_cylinder", "room"]
