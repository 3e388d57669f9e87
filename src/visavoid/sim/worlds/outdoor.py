"""Outdoor worlds for the aerial robot: trees, light poles, fences, buildings and a mix.

A 40 x 40 m field under a sky, centred on the origin, with no walls. Obstacles keep gaps of
2 m or more so that the aerial robot fits between them. Every start is a hover position
facing one obstacle 2-10 m ahead (the paper's test images) with 1.5 m of clearance around
it and a clear line of sight to that obstacle.
"""

from __future__ import annotations

import math

import numpy as np

from visavoid.sim.textures import TextureBank
from visavoid.sim.worlds import parts
from visavoid.sim.worlds.base import (
    Obstacle,
    World,
    place_obstacles,
    points_segments_distance,
    polygon_distance,
)
from visavoid.sim.worlds.parts import ObstacleClass as C
from visavoid.sim.worlds.parts import Randomizer

_HALF_M = 20.0  # the field spans -20..20 m in x and y
_REGION = (-17.0, -17.0, 17.0, 17.0)  # where obstacle centres go
_GAP_M = 2.0  # free space between obstacles: the robot (0.35 m radius) fits through
_START_CLEAR_M = 1.5  # horizontal clearance of a start from everything
_MIN_STARTS = 4


def _field(rng, randomize, ground_style) -> World:
    """An empty field with a textured ground."""
    bank = TextureBank()
    ground = parts.add_texture(
        bank, "ground", ground_style, rng, randomize, per_m=1.0, surface="ground"
    )
    light_dir, diffuse = parts.light()
    return World(
        name="",
        seed=0,
        options={},
        description="",
        bounds_m=(-_HALF_M, -_HALF_M, _HALF_M, _HALF_M),
        textures=bank,
        floor_material=ground,
        outdoor=True,
        light_dir=light_dir,
        light_diffuse=diffuse,
    )


def _ground_style(rng):
    """Grass or concrete, at random."""
    return (parts.GRASS, parts.CONCRETE)[int(rng.integers(2))]


def _cube(world, rng, randomize, name, style) -> str:
    """A material for round solids, mapped per metre so that marks never stretch."""
    return parts.add_texture(world.textures, name, style, rng, randomize, kind="cube", per_m=1.0)


def _inside(x, y, radius_m) -> tuple[float, float]:
    """(x, y) moved so that a disc of `radius_m` around it lies 1 m inside the field."""
    reach = _HALF_M - 1.0 - radius_m
    return float(np.clip(x, -reach, reach)), float(np.clip(y, -reach, reach))


def _place(world, rng, make, count, gap_m) -> list[list[Obstacle]]:
    """Place up to `count` objects from `make(rng, x, y)`; return the placed ones.

    `make` returns the solids of one object, its outline (the solid whose footprint holds
    the others, near enough) first; the outline keeps `gap_m` from everything placed.
    """
    made = {}

    def outline(r, x, y):
        solids = make(r, x, y)
        made[id(solids[0])] = solids
        return solids[0]

    first = len(world.obstacles)
    place_obstacles(world, rng, outline, count, region=_REGION, gap_m=gap_m)
    objects = [made[id(ob)] for ob in world.obstacles[first:]]
    for solids in objects:
        world.obstacles += solids[1:]
    return objects


# ---------------------------------------------------------------------------- objects
def _trees(world, rng, randomize, count) -> list[list[Obstacle]]:
    """Trees: a bark trunk under a leafy ellipsoid canopy 1-3 m up, both `TREE`."""
    bark = _cube(world, rng, randomize, "bark", parts.BARK)
    leaves = _cube(world, rng, randomize, "leaves", parts.LEAVES)

    def tree(r, x, y):
        rad, rz, bottom = r.uniform(1.0, 2.0), r.uniform(1.2, 2.5), r.uniform(1.0, 3.0)
        size, yaw = (rad * r.uniform(0.85, 1.15), rad, rz), r.uniform(-math.pi, math.pi)
        canopy = Obstacle("ellipsoid", (x, y, bottom + rz), size, C.TREE, leaves, (0.0, 0.0, yaw))
        trunk = parts.cylinder(x, y, r.uniform(0.12, 0.3), canopy.pos_m[2], C.TREE, bark)
        return [canopy, trunk]

    return _place(world, rng, tree, count, _GAP_M)


def _poles(world, rng, randomize, count) -> list[list[Obstacle]]:
    """Light poles: a thin 5-8 m metal or concrete column with a lamp head, both `POLE`."""
    metal = _cube(world, rng, randomize, "pole", parts.METAL)
    concrete = _cube(world, rng, randomize, "pole_concrete", parts.CONCRETE)
    lamp = parts.add_texture(world.textures, "lamp", parts.METAL, rng, randomize)

    def pole(r, x, y):
        height, radius, yaw = r.uniform(5, 8), r.uniform(0.08, 0.15), r.uniform(-math.pi, math.pi)
        mat = metal if r.random() < 0.6 else concrete
        column = parts.cylinder(x, y, radius, height, C.POLE, mat)
        head = parts.box(x, y, 0.3, 0.1, 0.12, C.POLE, lamp, yaw=yaw, z0=height - 0.12)
        return [column, head]

    return _place(world, rng, pole, count, _GAP_M + 0.6)  # + the lamp head's overhang


def _fences(world, rng, randomize, count) -> list[list[Obstacle]]:
    """Fence lines: a 6-14 m long, 1.2-2 m high, 5 cm thick panel with posts, all `FENCE`."""
    mats = [
        parts.add_texture(world.textures, n, s, rng, randomize)
        for n, s in (("fence_wood", parts.WOOD), ("fence_metal", parts.METAL))
    ]
    post_mat = _cube(world, rng, randomize, "post", parts.WOOD)

    def fence(r, x, y):
        length, height, yaw = r.uniform(6, 14), r.uniform(1.2, 2.0), r.uniform(-math.pi, math.pi)
        x, y = _inside(x, y, length / 2 + 0.1)
        mat = mats[int(r.integers(len(mats)))]
        panel = parts.box(x, y, length / 2, 0.025, height, C.FENCE, mat, yaw=yaw)
        along = np.linspace(-length / 2, length / 2, math.ceil(length / 2.5) + 1)  # <= 2.5 m
        c, s = math.cos(yaw), math.sin(yaw)
        posts = [
            parts.cylinder(x + a * c, y + a * s, 0.06, height + 0.1, C.FENCE, post_mat)
            for a in along
        ]
        return [panel, *posts]

    return _place(world, rng, fence, count, _GAP_M + 0.15)  # + the posts' overhang


def _buildings(world, rng, randomize, count, max_half_m=10.0) -> list[list[Obstacle]]:
    """Buildings: boxes 6-20 m (at most `2 max_half_m`) across and 5-15 m high, `BUILDING`."""
    mats = [
        parts.add_texture(world.textures, n, s, rng, randomize)
        for n, s in (("facade", parts.FACADE), ("facade_concrete", parts.CONCRETE))
    ]

    def building(r, x, y):
        hx, hy = r.uniform(3, max_half_m), r.uniform(3, max_half_m)
        height, yaw, mat = r.uniform(5, 15), r.uniform(-math.pi, math.pi), r.integers(len(mats))
        x, y = _inside(x, y, math.hypot(hx, hy))
        return [parts.box(x, y, hx, hy, height, C.BUILDING, mats[int(mat)], yaw=yaw)]

    return _place(world, rng, building, count, _GAP_M + 1.0)


# ---------------------------------------------------------------------------- starts
def _exit_m(poly, q, u) -> float:
    """How far a ray from `q` along unit `u` runs inside convex polygon `poly` (CCW), m."""
    edges = np.roll(poly, -1, 0) - poly
    normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)  # outward
    nu = normals @ u
    out = nu > 1e-12
    return float((((poly - q) * normals).sum(axis=1)[out] / nu[out]).min())


def _hover_starts(world, rng, groups, n=8, tries=400) -> None:
    """Add up to `n` starts, each facing an object of `groups` (lists of objects, tried in turn).

    A start looks at its object's first solid (a tree: its trunk; a fence: a point of its
    panel, from the side) from 2.5-7.5 m away along the line of sight, which is clear, and
    has `_START_CLEAR_M` of clearance. Bounding circles skip the exact tests for far solids.
    """
    groups = [g for g in groups if g]
    polys = [ob.footprint() for ob in world.obstacles]
    centres = np.array([q.mean(axis=0) for q in polys])
    radii = np.array([np.linalg.norm(q - centres[i], axis=1).max() for i, q in enumerate(polys)])
    index = {id(ob): i for i, ob in enumerate(world.obstacles)}
    lim = _HALF_M - _START_CLEAR_M
    for k in range(tries):
        if len(world.starts) == n:
            return
        objects = groups[k % len(groups)]
        solids = objects[int(rng.integers(len(objects)))]
        target = solids[1] if solids[0].klass == C.TREE else solids[0]
        poly = polys[index[id(target)]]
        x, y, _ = target.pos_m
        yaw_t = target.euler_rad[2]
        if target.klass == C.FENCE:  # a point on the panel, seen from within 35° of square on
            along = rng.uniform(-0.3, 0.3) * target.size_m[0]
            x, y = x + along * math.cos(yaw_t), y + along * math.sin(yaw_t)
            a = yaw_t + rng.choice([-1, 1]) * math.pi / 2 + rng.uniform(-0.6, 0.6)
        else:
            a = rng.uniform(-math.pi, math.pi)
        u = np.array([math.cos(a), math.sin(a)])
        p = np.array([x, y]) + (_exit_m(poly, (x, y), u) + rng.uniform(2.5, 7.5)) * u
        if np.abs(p).max() > lim:
            continue
        near = np.linalg.norm(centres - p, axis=1) - radii <= _START_CLEAR_M
        if near.any() and not world.is_free(p[0], p[1], _START_CLEAR_M):
            continue
        sight = np.array([p, (x, y)])
        near = points_segments_distance(centres, sight[:1], sight[1:])[:, 0] - radii < 0.3
        near[[index[id(s)] for s in solids]] = False
        if any(polygon_distance(sight, polys[i]) < 0.3 for i in np.flatnonzero(near)):
            continue
        world.starts.append((float(p[0]), float(p[1]), math.atan2(y - p[1], x - p[0])))
    if len(world.starts) < _MIN_STARTS:
        raise RuntimeError(f"Only {len(world.starts)} hover starts found after {k + 1} tries.")


# ---------------------------------------------------------------------------- worlds
def trees(rng: np.random.Generator, randomize: Randomizer | None) -> World:
    """14 trees on grass."""
    world = _field(rng, randomize, parts.GRASS)
    _hover_starts(world, rng, [_trees(world, rng, randomize, 14)])
    return world


def poles(rng: np.random.Generator, randomize: Randomizer | None) -> World:
    """12 light poles on grass or concrete."""
    world = _field(rng, randomize, _ground_style(rng))
    _hover_starts(world, rng, [_poles(world, rng, randomize, 12)])
    return world


def fences(rng: np.random.Generator, randomize: Randomizer | None) -> World:
    """6 fence lines at random angles on grass or concrete."""
    world = _field(rng, randomize, _ground_style(rng))
    _hover_starts(world, rng, [_fences(world, rng, randomize, 6)])
    return world


def buildings(rng: np.random.Generator, randomize: Randomizer | None) -> World:
    """3-5 buildings on concrete or grass."""
    world = _field(rng, randomize, _ground_style(rng))
    _hover_starts(world, rng, [_buildings(world, rng, randomize, int(rng.integers(3, 6)))])
    return world


def mixed(rng: np.random.Generator, randomize: Randomizer | None) -> World:
    """2 buildings (up to 14 m across), 3 fence lines, 7 trees and 6 poles on grass.

    Starts face each class in turn.
    """
    world = _field(rng, randomize, parts.GRASS)
    groups = [
        _buildings(world, rng, randomize, 2, max_half_m=7.0),
        _fences(world, rng, randomize, 3),
        _trees(world, rng, randomize, 7),
        _poles(world, rng, randomize, 6),
    ]
    _hover_starts(world, rng, groups)
    return world


#: the sequence course (the paper's Figure 8): start, fence line, pole, goal line (x, m)
SEQUENCE_START_X, SEQUENCE_FENCE_X, SEQUENCE_POLE_X, SEQUENCE_GOAL_X = -13.0, -8.0, 2.0, 12.0


def sequence(rng: np.random.Generator, randomize: Randomizer | None) -> World:
    """The paper's Figure 8 course along +x: a fence line across the whole field 5 m ahead
    of the start (2 m high, above the robot's 1.5 m start altitude: over it, not round it),
    a light pole on the path 10 m past it, the goal line 25 m from the start. The seed moves
    the pole sideways (up to 0.4 m) and the fence's height (1.8-2.2 m) and picks the textures.

    Its starts stand on the start line facing the travel direction, +x: the first on the
    path, two 2 m to either side.
    """
    world = _field(rng, randomize, parts.GRASS)
    fence_mat = parts.add_texture(world.textures, "fence_wood", parts.WOOD, rng, randomize)
    post_mat = _cube(world, rng, randomize, "post", parts.WOOD)
    metal = _cube(world, rng, randomize, "pole", parts.METAL)
    lamp = parts.add_texture(world.textures, "lamp", parts.METAL, rng, randomize)
    height = float(rng.uniform(1.8, 2.2))
    x = SEQUENCE_FENCE_X
    world.obstacles.append(parts.box(x, 0.0, 0.025, _HALF_M, height, C.FENCE, fence_mat))
    for y in np.arange(-_HALF_M, _HALF_M + 0.1, 2.5):
        world.obstacles.append(parts.cylinder(x, y, 0.06, height + 0.1, C.FENCE, post_mat))
    y_pole = float(rng.uniform(-0.4, 0.4))  # on the path: flying straight on hits it
    world.obstacles.append(parts.cylinder(SEQUENCE_POLE_X, y_pole, 0.12, 7.0, C.POLE, metal))
    world.obstacles.append(
        parts.box(SEQUENCE_POLE_X, y_pole, 0.3, 0.1, 0.12, C.POLE, lamp, z0=7.0 - 0.12)
    )
    world.starts.extend((SEQUENCE_START_X, y, 0.0) for y in (0.0, -2.0, 2.0))
    world.goal_m = (SEQUENCE_GOAL_X, 0.0)
    return world


# ---------------------------------------------------------------------------- hover geometry
def ray_interval(poly: np.ndarray, q, u) -> tuple[float, float] | None:
    """Where the ray `q + t u` (t >= 0, `u` a unit vector) crosses convex polygon `poly`:
    `(t_in, t_out)` in m (t_in 0 when `q` is inside), or None when it misses."""
    poly = np.asarray(poly, dtype=np.float64)
    q, u = np.asarray(q, dtype=np.float64), np.asarray(u, dtype=np.float64)
    edges = np.roll(poly, -1, 0) - poly
    normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
    if ((poly - poly.mean(axis=0)) * normals).sum() < 0:  # clockwise: flip outward
        normals = -normals
    den = normals @ u
    num = ((poly - q) * normals).sum(axis=1)  # inside where n . (q + t u - a) <= 0
    lo, hi = 0.0, math.inf
    for d, n in zip(den, num, strict=True):
        if abs(d) < 1e-12:
            if n < 0:
                return None
        elif d > 0:
            hi = min(hi, n / d)
        else:
            lo = max(lo, n / d)
    return (float(lo), float(hi)) if lo <= hi else None


def faced_solid(world: World, x: float, y: float, yaw: float) -> tuple[int, float, float]:
    """The solid a hover at (x, y) looking along `yaw` faces: the first solid the line of
    sight meets, or the solid standing on the ground at its centre (a tree's trunk under
    its canopy, a pole's column under its lamp head), the one `_hover_starts` aims at.

    Returns:
        (index into `world.obstacles`, t_in, t_out): where the line of sight enters and
        leaves that solid's footprint, m from (x, y).

    Raises:
        ValueError: the line of sight meets nothing.
    """
    u = (math.cos(yaw), math.sin(yaw))
    hits = []
    for i, ob in enumerate(world.obstacles):
        span = ray_interval(ob.footprint(), (x, y), u)
        if span is not None:
            hits.append((span[0], i, span))
    if not hits:
        raise ValueError(f"The hover at ({x:.2f}, {y:.2f}) faces nothing along yaw {yaw:.3f}.")
    _, first, span = min(hits)
    centre = (round(world.obstacles[first].pos_m[0], 6), round(world.obstacles[first].pos_m[1], 6))
    for _, i, s in sorted(hits):
        ob = world.obstacles[i]
        same = (round(ob.pos_m[0], 6), round(ob.pos_m[1], 6)) == centre
        if same and ob.z_range_m[0] <= 1e-6:
            return i, s[0], s[1]
    return first, span[0], span[1]


def jittered_hover(
    world: World,
    start: int,
    rng: np.random.Generator,
    *,
    distance_m: tuple[float, float],
    heading_rad: float,
    clear_m: float = 1.0,
    tries: int = 20,
) -> dict:
    """A hover before start `start`'s obstacle at a drawn distance and a drawn heading.

    The hover moves along the start's line of sight to `distance_m` (uniform) from the
    faced solid's surface; its heading turns by a uniform draw in +-`heading_rad`, so the
    obstacle stands off the axis, up to a diagonal's path. A distance whose hover has less
    than `clear_m` of clearance, or whose line of sight meets another solid first, is drawn
    again (`tries` times); after that the start's own distance is kept (`fallback`).

    Returns:
        {"pose": (x, y, yaw), "sight": (x, y, ux, uy) origin and unit line of sight,
        "far_m": where the line of sight leaves the faced solid, m from the hover,
        "distance_m", "heading_deg", "fallback", "solid": index into `world.obstacles`}.
    """
    x0, y0, yaw0 = world.starts[start]
    solid, t_in, t_out = faced_solid(world, x0, y0, yaw0)
    u = np.array([math.cos(yaw0), math.sin(yaw0)])
    half = 0.5 * (t_out - t_in)
    centre = np.array([x0, y0]) + 0.5 * (t_in + t_out) * u
    jitter = float(rng.uniform(-heading_rad, heading_rad))
    pose, dist, fallback = None, t_in, True
    for _ in range(tries):
        d = float(rng.uniform(*distance_m))
        p = centre - (half + d) * u
        if world.clearance_m(p[0], p[1]) < clear_m:
            continue
        if faced_solid(world, p[0], p[1], yaw0)[0] != solid:
            continue
        pose, dist, fallback = p, d, False
        break
    if pose is None:
        pose = np.array([x0, y0])
    return {
        "pose": (float(pose[0]), float(pose[1]), float(yaw0 + jitter)),
        "sight": (float(pose[0]), float(pose[1]), float(u[0]), float(u[1])),
        "far_m": float(dist + 2 * half),
        "distance_m": float(dist),
        "heading_deg": math.degrees(jitter),
        "fallback": fallback,
        "solid": int(solid),
    }
