"""Indoor worlds: `office` (seen), `lab` (unseen) and `corridor`."""

from __future__ import annotations

import math

import numpy as np

from visavoid.sim.worlds import parts
from visavoid.sim.worlds.base import World, pick_starts, place_obstacles
from visavoid.sim.worlds.parts import ObstacleClass as C
from visavoid.sim.worlds.parts import Randomizer

_ROBOT_CLEAR_M = 0.45  # start poses keep this far from anything (a Pioneer is ~0.45 m long)
_GAP_M = 0.9  # free space kept between furniture so a robot can pass


def office(rng: np.random.Generator, randomize: Randomizer | None) -> World:
    """A 9-12 x 7-9 m office: desks, cabinets and cardboard boxes on carpet."""
    sx, sy = rng.uniform(9, 12), rng.uniform(7, 9)
    world = parts.room(rng, randomize, sx, sy, parts.CARPET, parts.PAINT)
    wood = parts.add_texture(world.textures, "wood", parts.WOOD, rng, randomize)
    metal = parts.add_texture(world.textures, "metal", parts.METAL, rng, randomize)
    card = parts.add_texture(world.textures, "cardboard", parts.CARDBOARD, rng, randomize)

    def desk(r, x, y):
        return parts.box(x, y, 0.7, 0.35, 0.75, C.FURNITURE, wood, yaw=r.choice([0, math.pi / 2]))

    def cabinet(r, x, y):
        return parts.box(
            x,
            y,
            r.uniform(0.2, 0.45),
            0.22,
            r.uniform(1.0, 2.0),
            C.FURNITURE,
            metal,
            yaw=r.uniform(-math.pi, math.pi),
        )

    def carton(r, x, y):
        s = r.uniform(0.15, 0.3)
        return parts.box(
            x,
            y,
            s,
            s * r.uniform(0.8, 1.2),
            r.uniform(0.3, 0.6),
            C.FURNITURE,
            card,
            yaw=r.uniform(-math.pi, math.pi),
        )

    region = (0.5, 0.5, sx - 0.5, sy - 0.5)
    for make, n in ((desk, 5), (cabinet, 5), (carton, 9)):
        place_obstacles(world, rng, make, n, region=region, gap_m=_GAP_M)
    pick_starts(world, rng, 8, _ROBOT_CLEAR_M + 0.3, region=region)
    return world


def lab(rng: np.random.Generator, randomize: Randomizer | None) -> World:
    """A 9-12 x 7-9 m laboratory: benches, shelves, round bins and carts on vinyl."""
    sx, sy = rng.uniform(9, 12), rng.uniform(7, 9)
    world = parts.room(rng, randomize, sx, sy, parts.VINYL, parts.LAB_PAINT)
    white = parts.add_texture(world.textures, "bench", parts.PLASTIC_WHITE, rng, randomize)
    metal = parts.add_texture(world.textures, "steel", parts.METAL, rng, randomize)
    bin_ = parts.add_texture(
        world.textures, "bin", parts.BLUE, rng, randomize, kind="cube", per_m=1.0
    )

    def bench(r, x, y):
        return parts.box(
            x, y, r.uniform(0.8, 1.2), 0.4, 0.9, C.FURNITURE, white, yaw=r.choice([0, math.pi / 2])
        )

    def shelf(r, x, y):
        return parts.box(
            x,
            y,
            0.5,
            0.2,
            r.uniform(1.5, 2.2),
            C.FURNITURE,
            metal,
            yaw=r.uniform(-math.pi, math.pi),
        )

    def round_bin(r, x, y):
        return parts.cylinder(x, y, r.uniform(0.18, 0.3), r.uniform(0.4, 0.8), C.FURNITURE, bin_)

    def cart(r, x, y):
        return parts.box(
            x, y, 0.35, 0.25, 0.9, C.FURNITURE, metal, yaw=r.uniform(-math.pi, math.pi)
        )

    region = (0.5, 0.5, sx - 0.5, sy - 0.5)
    for make, n in ((bench, 4), (shelf, 4), (round_bin, 6), (cart, 4)):
        place_obstacles(world, rng, make, n, region=region, gap_m=_GAP_M)
    pick_starts(world, rng, 8, _ROBOT_CLEAR_M + 0.3, region=region)
    return world


def corridor(rng: np.random.Generator, randomize: Randomizer | None) -> World:
    """A 2.2-2.8 m wide, 18-24 m long corridor with a few boxes against the walls."""
    width, length = rng.uniform(2.2, 2.8), rng.uniform(18, 24)
    world = parts.room(rng, randomize, length, width, parts.CARPET, parts.PAINT)
    card = parts.add_texture(world.textures, "cardboard", parts.CARDBOARD, rng, randomize)
    for i in range(4):
        x = (i + 1) * length / 5 + rng.uniform(-1, 1)
        side = rng.choice([0.3, width - 0.3])
        world.obstacles.append(
            parts.box(x, side, 0.25, 0.2, 0.5, C.FURNITURE, card, yaw=rng.uniform(-0.3, 0.3))
        )
    for _ in range(6):
        x = rng.uniform(1.0, length - 1.0)
        if world.is_free(x, width / 2, 0.6):
            world.starts.append((float(x), width / 2, float(rng.choice([0.0, math.pi]))))
    if not world.starts:
        world.starts.append((0.8, width / 2, 0.0))
    world.goal_m = (length - 0.5, width / 2)
    return world
