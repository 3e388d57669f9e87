"""The FumeBot test courses: corridor obstacles, the lab cylinder course, gate, hallway, blue wall.

Every course runs along +x: the robot starts at the entrance (x near 0) facing the course and
`World.goal_m` lies at its far end. The paper cylinders are ~130 mm across and orange.
"""

from __future__ import annotations

import math

import numpy as np

from visavoid.sim.textures import TextureStyle
from visavoid.sim.worlds import parts
from visavoid.sim.worlds.base import World, place_obstacles
from visavoid.sim.worlds.parts import ObstacleClass as C
from visavoid.sim.worlds.parts import Randomizer

_ROBOT_CLEAR_M = 0.45  # start poses keep this far from anything (FumeBot is 0.4 m long)
_CYL_R = 0.065  # the paper cylinders: ~130 mm diameter
_GAP_M = 0.7  # free space kept between scattered course obstacles
_COLOURS = (parts.ORANGE, parts.MAGENTA, parts.BLUE, parts.GREEN, parts.PLASTIC_WHITE)


def _materials(world, rng, randomize, styles: tuple[TextureStyle, ...]) -> list[str]:
    """One cube material per style for cylinders, named cyl0, cyl1, ...

    They are mapped per metre (`per_m`), so marks keep their shape on tall thin solids.
    """
    return [
        parts.add_texture(world.textures, f"cyl{i}", s, rng, randomize, kind="cube", per_m=1.0)
        for i, s in enumerate(styles)
    ]


def _add_starts(world, rng, x, y, n=4) -> None:
    """Set `n` start poses jittered ±0.2 m and ±15° around (x, y), facing `world.goal_m`."""
    gx, gy = world.goal_m
    for _ in range(200):
        if len(world.starts) == n:
            return
        sx, sy = x + rng.uniform(-0.2, 0.2), y + rng.uniform(-0.2, 0.2)
        yaw = math.atan2(gy - sy, gx - sx) + math.radians(rng.uniform(-15, 15))
        if world.is_free(sx, sy, _ROBOT_CLEAR_M, max_height_m=1.0):
            world.starts.append((float(sx), float(sy), float(yaw)))
    raise RuntimeError(f"Only {len(world.starts)} free start poses near ({x:.2f}, {y:.2f}).")


def _carton(rng, world, material, x, offset_of):
    """A 0.4-0.5 m cardboard box, turned a little, at `x` along the corridor `world`.

    `offset_of(half width)` gives its offset from the centre line, m.
    """
    hx, height = rng.uniform(0.2, 0.25), rng.uniform(0.4, 0.5)
    hy, yaw = hx * rng.uniform(0.85, 1.0), rng.uniform(-0.2, 0.2)
    y = world.bounds_m[3] / 2 + offset_of(hy)
    return parts.box(x, y, hx, hy, height, C.OBSTACLE, material, yaw=yaw)


def _corridor(rng, randomize, length_m, wall_style, wall_name="wall"):
    """A 1.8-2.2 m wide corridor of length `length_m` with carpet and a cardboard material."""
    width = rng.uniform(1.8, 2.2)
    world = parts.room(rng, randomize, length_m, width, parts.CARPET, wall_style, wall_name)
    card = parts.add_texture(world.textures, "cardboard", parts.CARDBOARD, rng, randomize)
    world.goal_m = (length_m - 0.6, width / 2)
    return world, width, card


def corridor_obstacles(
    rng: np.random.Generator, randomize: Randomizer | None, variant: str
) -> World:
    """Figure 4 of the FumeBot paper: a 10-12 m corridor with cardboard boxes in the path.

    Args:
        variant: "a" one box in the middle; "b" one box off centre, near a wall; "c" two
            boxes off centre on opposite sides, 2-3 m apart.
    """
    length = rng.uniform(10, 12)
    world, width, card = _corridor(rng, randomize, length, parts.PAINT)
    x = length * rng.uniform(0.4, 0.5)
    side = rng.choice([-1, 1])

    def off_centre(x, side):  # a box whose near edge is 0.15-0.35 m from a side wall
        return _carton(
            rng, world, card, x, lambda hy: side * (width / 2 - hy - rng.uniform(0.15, 0.35))
        )

    if variant == "a":
        world.obstacles.append(_carton(rng, world, card, x, lambda _: rng.uniform(-0.05, 0.05)))
    elif variant == "b":
        world.obstacles.append(off_centre(x, side))
    else:
        world.obstacles += [off_centre(x, side), off_centre(x + rng.uniform(2, 3), -side)]
    _add_starts(world, rng, 0.8, width / 2)
    return world


def cylinder_course(rng: np.random.Generator, randomize: Randomizer | None, variant: str) -> World:
    """Figures 5-6: a ~6 x 5 m lab with a course marked by two rows of paper cylinders.

    Scattered obstacles inside the course keep 0.7 m gaps.

    Args:
        variant: "plain" orange cylinders; "colours" cylinders of five colours (orange,
            magenta, blue, green, white); "boxes" small cardboard and white boxes instead.
    """
    sx, sy = rng.uniform(5.5, 6.5), rng.uniform(4.5, 5.5)
    world = parts.room(rng, randomize, sx, sy, parts.VINYL, parts.LAB_PAINT)
    cy, half_w, height = sy / 2, rng.uniform(1.3, 1.5), rng.uniform(0.3, 0.5)
    if variant == "boxes":
        mats = [
            parts.add_texture(world.textures, n, s, rng, randomize)
            for n, s in (("cardboard", parts.CARDBOARD), ("white", parts.PLASTIC_WHITE))
        ]
    else:
        mats = _materials(
            world, rng, randomize, _COLOURS if variant == "colours" else (parts.ORANGE,)
        )

    def make(r, x, y):
        mat = mats[int(r.integers(len(mats)))]
        if variant != "boxes":
            return parts.cylinder(x, y, _CYL_R, height, C.OBSTACLE, mat)
        hx, yaw = r.uniform(0.07, 0.12), r.uniform(-math.pi, math.pi)
        hy, box_h = hx * r.uniform(0.7, 1.0), r.uniform(0.25, 0.45)
        return parts.box(x, y, hx, hy, box_h, C.OBSTACLE, mat, yaw=yaw)

    for x in np.arange(1.3, sx - 0.9, rng.uniform(0.55, 0.75)):  # the two edge rows
        for side in (-1, 1):
            dx, dy = rng.uniform(-0.03, 0.03, 2)
            world.obstacles.append(make(rng, x + dx, cy + side * half_w + dy))
    world.goal_m = (sx - 0.6, cy)
    inner = (1.8, cy - half_w + 0.75, sx - 1.4, cy + half_w - 0.75)
    keep = [(0.7, cy, 1.0), (*world.goal_m, 0.8)]  # the entrance and the goal
    n = int(rng.integers(3, 6))
    place_obstacles(
        world, rng, make, n, region=inner, gap_m=_GAP_M, keep_clear=keep, max_tries_each=30
    )
    _add_starts(world, rng, 0.7, cy)
    return world


def gate(rng: np.random.Generator, randomize: Randomizer | None, variant: str) -> World:
    """Figure 7: a line of obstacles across a 5-6 x 4-5 m room with one gap to drive through.

    The gaps between the other obstacles of the line (and the walls) are 0.2 m at most.

    Args:
        variant: "standing" upright orange cylinders (or cardboard boxes, per seed) with a
            0.70 m gap; "lying" orange cylinders lying end to end with a 0.90 m gap.
    """
    sx, sy = rng.uniform(5, 6), rng.uniform(4, 5)
    world = parts.room(rng, randomize, sx, sy, parts.VINYL, parts.LAB_PAINT)
    boxes = variant == "standing" and rng.random() < 0.5
    mat = (
        parts.add_texture(world.textures, "cardboard", parts.CARDBOARD, rng, randomize)
        if boxes
        else _materials(world, rng, randomize, (parts.ORANGE,))[0]
    )
    line_x, gap_y = sx * rng.uniform(0.45, 0.55), sy / 2 + rng.uniform(-0.5, 0.5)
    half, height = rng.uniform(0.08, 0.12) if boxes else _CYL_R, rng.uniform(0.3, 0.5)
    gap = 0.90 if variant == "lying" else 0.70
    for side in (-1, 1):  # from each post of the gate out to its wall
        post = gap_y + side * gap / 2
        span = sy - 0.02 - post if side > 0 else post - 0.02
        if variant == "lying":  # slots of a cylinder and a 5-12 cm gap, up to 0.5 m long
            n = math.ceil(span / 0.5)
            for k in range(n):
                length = span / n - rng.uniform(0.05, 0.12)
                y = post + side * (k * span / n + length / 2)
                world.obstacles.append(
                    parts.lying_cylinder(line_x, y, _CYL_R, length, math.pi / 2, C.OBSTACLE, mat)
                )
            continue
        n = math.ceil((span - 2 * half) / (2 * half + 0.2)) + 1
        for k in range(n):
            y = post + side * (half + k * (span - 2 * half) / (n - 1))
            world.obstacles.append(
                parts.box(line_x, y, half, half, height, C.OBSTACLE, mat)
                if boxes
                else parts.cylinder(line_x, y, half, height, C.OBSTACLE, mat)
            )
    world.goal_m = (min(line_x + rng.uniform(1.5, 2.0), sx - 0.6), gap_y)
    _add_starts(world, rng, max(0.7, line_x - 2.0), gap_y)
    return world


def hallway(rng: np.random.Generator, randomize: Randomizer | None, variant: str) -> World:
    """Figure 8: a 2-2.5 m wide, ~5 m long lane lined with cylinders of random colours.

    Args:
        variant: "none" an empty lane; "end" an orange cylinder in the lane at its end;
            "middle" one half way along it.
    """
    lane_w = rng.uniform(2.0, 2.5)
    sx, sy = rng.uniform(6.5, 7.5), lane_w + 2 * rng.uniform(0.8, 1.2)
    world = parts.room(rng, randomize, sx, sy, parts.VINYL, parts.LAB_PAINT)
    mats = _materials(world, rng, randomize, _COLOURS)
    cy, height, x0, x1 = sy / 2, rng.uniform(0.3, 0.5), 1.2, sx - 1.0
    for x in np.arange(x0, x1, 0.6):
        for side in (-1, 1):
            y = cy + side * (lane_w / 2 + rng.uniform(-0.03, 0.03))
            mat = mats[int(rng.integers(len(mats)))]
            world.obstacles.append(
                parts.cylinder(x + rng.uniform(-0.05, 0.05), y, _CYL_R, height, C.OBSTACLE, mat)
            )
    if variant != "none":
        x = x1 - 0.3 if variant == "end" else (x0 + x1) / 2 + rng.uniform(-0.3, 0.3)
        world.obstacles.append(
            parts.cylinder(x, cy + rng.uniform(-0.1, 0.1), _CYL_R, height, C.OBSTACLE, mats[0])
        )
    world.goal_m = (sx - 0.5, cy)
    _add_starts(world, rng, x0 - 0.5, cy)
    return world


def blue_wall(rng: np.random.Generator, randomize: Randomizer | None) -> World:
    """The unfamiliar-environment test: an 8-10 m corridor with blue walls and 2-3 boxes.

    The boxes stand off centre on alternate sides, 2-3 m apart.
    """
    length = rng.uniform(8, 10)
    world, width, card = _corridor(rng, randomize, length, parts.BLUE, "wall_blue")
    x, side = rng.uniform(2.5, 3.5), rng.choice([-1, 1])
    while x < length - 2.0:
        world.obstacles.append(
            _carton(rng, world, card, x, lambda _, s=side: s * rng.uniform(0.2, 0.4))
        )
        x, side = x + rng.uniform(2, 3), -side
    _add_starts(world, rng, 0.8, width / 2)
    return world
