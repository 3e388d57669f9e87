"""World description shared by every generator: obstacles, walls, floor, light, start poses.

A `World` is plain data made from `(name, seed, options)`; `visavoid.sim.scene` turns it
and a robot into a MuJoCo model. Boxes become meshes with texture coordinates in metres, so
textures keep their scale on every face instead of streaking along long thin boxes; room
walls are inward-facing planes. A randomised world also carries its `Lighting`, its
`decor` (rugs, tape, posters: seen, but neither solid nor obstacles) and the
`CameraModel` its robot's cameras see through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from visavoid.errors import ConfigError
from visavoid.sim.camera_model import CameraModel
from visavoid.sim.textures import TextureBank


class ObstacleClass(IntEnum):
    """Per-pixel label values and obstacle kinds. 0 is free space (floor, ground, sky)."""

    NONE = 0
    TREE = 1
    POLE = 2
    FENCE = 3
    BUILDING = 4
    WALL = 5
    FURNITURE = 6
    OBSTACLE = 7


SHAPES = ("box", "cylinder", "sphere", "ellipsoid")


@dataclass(frozen=True)
class Obstacle:
    """One static solid.

    Attributes:
        shape: one of `SHAPES`.
        pos_m: (x, y, z) centre, m.
        size_m: MuJoCo half sizes, m: box (hx, hy, hz); cylinder (radius, half height);
            sphere (radius,); ellipsoid (rx, ry, rz).
        klass: what it is, for labels and maps.
        material: material name in the world's `TextureBank`.
        euler_rad: (roll, pitch, yaw) orientation, rad; a cylinder lies down with pitch pi/2.
        temperature_c: its surface temperature for thermal cameras, degrees C (None: the
            room's, see `visavoid.sim.thermal`).
    """

    shape: str
    pos_m: tuple[float, float, float]
    size_m: tuple[float, ...]
    klass: ObstacleClass
    material: str
    euler_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    temperature_c: float | None = None

    def __post_init__(self) -> None:
        if self.temperature_c is not None and not -100.0 <= self.temperature_c <= 1000.0:
            raise ConfigError(
                f"Obstacle temperature_c must be in [-100, 1000] degrees C. Got "
                f"{self.temperature_c!r}."
            )
        if self.shape not in SHAPES:
            raise ConfigError(f"Obstacle shape must be one of {SHAPES}. Got {self.shape!r}.")
        need = {"box": 3, "cylinder": 2, "sphere": 1, "ellipsoid": 3}[self.shape]
        if len(self.size_m) != need or min(self.size_m) <= 0:
            raise ConfigError(
                f"A {self.shape} needs {need} positive half sizes. Got {self.size_m!r}."
            )

    @property
    def z_range_m(self) -> tuple[float, float]:
        """Lowest and highest point, m (conservative for rotated shapes)."""
        r = self.bounding_radius_m if any(self.euler_rad[:2]) else self._half_height()
        return self.pos_m[2] - r, self.pos_m[2] + r

    def _half_height(self) -> float:
        return self.size_m[1] if self.shape == "cylinder" else self.size_m[-1]

    @property
    def bounding_radius_m(self) -> float:
        """Radius of a sphere around the centre that holds the whole solid."""
        return float(np.linalg.norm(self.size_m)) if self.shape != "sphere" else self.size_m[0]

    def footprint(self) -> np.ndarray:
        """Outline seen from above as a (K, 2) polygon, m (circles as 16-gons)."""
        x, y, _ = self.pos_m
        roll, pitch, yaw = self.euler_rad
        if self.shape == "cylinder" and abs(pitch) < 1e-9 and abs(roll) < 1e-9:
            return _circle(x, y, self.size_m[0])
        if self.shape == "sphere":
            return _circle(x, y, self.size_m[0])
        if self.shape == "cylinder":  # lying: a rectangle, length along yaw
            hx, hy = self.size_m[1], self.size_m[0]
        else:
            hx, hy = self.size_m[0], self.size_m[1]
        corners = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
        c, s = math.cos(yaw), math.sin(yaw)
        return corners @ np.array([[c, s], [-s, c]]) + (x, y)


def _circle(x: float, y: float, r: float, n: int = 16) -> np.ndarray:
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.stack([x + r * np.cos(a), y + r * np.sin(a)], axis=1)


@dataclass(frozen=True)
class Wall:
    """A room wall from `start_m` to `end_m`, solid on its right-hand side (outside).

    Walls of a room run counter-clockwise, so the inside is on their left.
    """

    start_m: tuple[float, float]
    end_m: tuple[float, float]
    height_m: float
    material: str

    @property
    def length_m(self) -> float:
        return math.dist(self.start_m, self.end_m)


@dataclass(frozen=True)
class Light:
    """A directional light.

    Attributes:
        dir: (x, y, z) direction it shines in (z < 0: downwards).
        diffuse_rgb: colour and brightness per channel, 0-1.
        specular: strength of its highlights, 0-1.
        castshadow: whether it casts shadows (`Lighting.shadow_size_px` sets their map).
    """

    dir: tuple[float, float, float]
    diffuse_rgb: tuple[float, float, float]
    specular: float = 0.0
    castshadow: bool = False


@dataclass(frozen=True)
class Lighting:
    """The light of a randomised world; a plain world has none (one white sun, from
    `World.light_dir` and `World.light_diffuse`, and a grey headlight).

    Attributes:
        lights: 1-3 directional lights, the main one first.
        ambient_rgb: ambient light per channel, 0-1.
        headlight_diffuse: brightness of the light from the camera, 0-1.
        shadow_size_px: side of the shadow map; 0 when no light casts shadows.
        sky_rgb: (horizon, zenith) colours of an outdoor sky, 0-1.
    """

    lights: tuple[Light, ...]
    ambient_rgb: tuple[float, float, float] = (0.35, 0.35, 0.35)
    headlight_diffuse: float = 0.25
    shadow_size_px: int = 0
    sky_rgb: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (0.55, 0.72, 0.95),
        (0.95, 0.97, 1.0),
    )


@dataclass
class World:
    """A generated world: everything needed to build the MuJoCo scene and draw its map.

    Attributes:
        name, seed, options: what generated it.
        description: one line for `visavoid worlds`.
        bounds_m: (xmin, ymin, xmax, ymax) of the area to map, m.
        obstacles: static solids.
        walls: room walls (inward-facing planes).
        textures: the textures and materials of this world.
        floor_material: material of the floor plane.
        starts: candidate start poses `(x_m, y_m, yaw_rad)`, free of obstacles.
        outdoor: True adds a sky and suits the aerial robot.
        light_dir: direction of the main directional light.
        light_diffuse: its brightness, 0-1.
        goal_m: optional target point a trial drives towards (courses), or None.
        lighting: the lights of a randomised world (`light_dir` and `light_diffuse` are
            then those of its first light), or None for the plain light.
        decor: what cameras see but nothing touches and no map holds: rugs, tape and
            posters (boxes turned about z only; `klass` is their pixels' label: NONE on
            floors and ceilings, WALL on walls).
        camera_model: the camera a randomised world's robot sees through, or None.
    """

    name: str
    seed: int
    options: dict
    description: str
    bounds_m: tuple[float, float, float, float]
    textures: TextureBank
    floor_material: str
    obstacles: list[Obstacle] = field(default_factory=list)
    walls: list[Wall] = field(default_factory=list)
    starts: list[tuple[float, float, float]] = field(default_factory=list)
    outdoor: bool = False
    light_dir: tuple[float, float, float] = (0.3, 0.2, -1.0)
    light_diffuse: float = 0.7
    goal_m: tuple[float, float] | None = None
    lighting: Lighting | None = None
    decor: list[Obstacle] = field(default_factory=list)
    camera_model: CameraModel | None = None

    # ----------------------------------------------------------------- geometry queries
    def clearance_m(self, x: float, y: float, *, max_height_m: float = math.inf) -> float:
        """Horizontal distance from (x, y) to the nearest wall or obstacle footprint, m.

        Obstacles whose lowest point is above `max_height_m` (a tree canopy over a ground
        robot) are ignored. Inside a footprint the distance is 0.
        """
        p = np.array([[x, y]], dtype=float)
        best = math.inf
        if self.walls:
            a = np.array([w.start_m for w in self.walls], float)
            b = np.array([w.end_m for w in self.walls], float)
            best = float(points_segments_distance(p, a, b).min())
        for ob in self.obstacles:
            if ob.z_range_m[0] > max_height_m:
                continue
            poly = ob.footprint()
            if _inside_convex(p, poly)[0]:
                return 0.0
            best = min(best, float(points_segments_distance(p, poly, np.roll(poly, -1, 0)).min()))
        return best

    def is_free(self, x: float, y: float, radius_m: float, **kw) -> bool:
        """True when a disc of `radius_m` at (x, y) touches nothing."""
        return self.clearance_m(x, y, **kw) > radius_m

    def describe(self) -> dict:
        """A JSON-able summary (counts by class) for reports and `meta.json`."""
        counts: dict[str, int] = {}
        for ob in self.obstacles:
            counts[ob.klass.name.lower()] = counts.get(ob.klass.name.lower(), 0) + 1
        return {
            "name": self.name,
            "seed": self.seed,
            "options": dict(self.options),
            "bounds_m": list(self.bounds_m),
            "obstacles": counts,
            "walls": len(self.walls),
        }


def points_segments_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n, m) distances from points `p` (n, 2) to segments `a`-`b` (m, 2 each)."""
    ab = b - a
    rel = p[:, None, :] - a[None, :, :]
    t = np.clip((rel * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(rel - t[..., None] * ab, axis=-1)


def _inside_convex(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """(n,) True where points `p` (n, 2) lie inside the convex polygon `poly` (k, 2)."""
    edges = np.roll(poly, -1, axis=0) - poly
    rel = p[:, None, :] - poly[None, :, :]
    cross = edges[None, :, 0] * rel[..., 1] - edges[None, :, 1] * rel[..., 0]
    return np.all(cross >= 0, axis=1) | np.all(cross <= 0, axis=1)


def _edges_cross(pa: np.ndarray, pb: np.ndarray) -> bool:
    """True when an edge of polygon `pa` properly crosses an edge of polygon `pb`."""
    a0, a1 = pa, np.roll(pa, -1, 0)
    b0, b1 = pb, np.roll(pb, -1, 0)

    def orient(p, q, r):
        return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (
            r[..., 0] - p[..., 0]
        )

    A0, A1 = a0[:, None], a1[:, None]
    B0, B1 = b0[None], b1[None]
    d1, d2 = orient(A0, A1, B0), orient(A0, A1, B1)
    d3, d4 = orient(B0, B1, A0), orient(B0, B1, A1)
    return bool(np.any((d1 * d2 < 0) & (d3 * d4 < 0)))


def polygon_distance(pa: np.ndarray, pb: np.ndarray) -> float:
    """Distance between two convex polygons, 0 when they overlap."""
    if _inside_convex(pa, pb).any() or _inside_convex(pb, pa).any() or _edges_cross(pa, pb):
        return 0.0
    d_ab = points_segments_distance(pa, pb, np.roll(pb, -1, 0)).min()
    d_ba = points_segments_distance(pb, pa, np.roll(pa, -1, 0)).min()
    return float(min(d_ab, d_ba))


def rect_room(x0: float, y0: float, x1: float, y1: float, height_m: float, material: str):
    """Four counter-clockwise walls around the rectangle (x0, y0)-(x1, y1)."""
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    return [Wall(corners[i], corners[(i + 1) % 4], height_m, material) for i in range(4)]


def place_obstacles(
    world: World,
    rng: np.random.Generator,
    make,
    count: int,
    *,
    region: tuple[float, float, float, float],
    gap_m: float,
    keep_clear: list[tuple[float, float, float]] = (),
    max_tries_each: int = 60,
) -> int:
    """Add up to `count` obstacles from `make(rng, x, y)` at random spots in `region`.

    A candidate is kept when its footprint stays `gap_m` from every wall and obstacle
    already placed (so a robot can pass between them) and from the `keep_clear` discs
    `(x, y, radius)`. Returns how many were placed.
    """
    placed = 0
    x0, y0, x1, y1 = region
    for _ in range(max_tries_each * count):
        if placed == count:
            break
        x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
        cand = make(rng, x, y)
        poly = cand.footprint()
        if _too_close(world, poly, gap_m) or any(
            _inside_convex(np.array([c[:2]]), poly)[0]
            or points_segments_distance(np.array([c[:2]]), poly, np.roll(poly, -1, 0)).min() < c[2]
            for c in keep_clear
        ):
            continue
        world.obstacles.append(cand)
        placed += 1
    return placed


def _too_close(world: World, poly: np.ndarray, gap_m: float) -> bool:
    centre = poly.mean(axis=0)
    reach = np.linalg.norm(poly - centre, axis=1).max()
    for ob in world.obstacles:
        other = ob.footprint()
        # cheap bounding-circle test before the exact one
        if np.linalg.norm(centre - other.mean(axis=0)) - reach - ob.bounding_radius_m > gap_m:
            continue
        if polygon_distance(poly, other) < gap_m:
            return True
    if not world.walls:
        return False
    a = np.array([w.start_m for w in world.walls], float)
    b = np.array([w.end_m for w in world.walls], float)
    return bool(points_segments_distance(poly, a, b).min() < gap_m)


def pick_starts(
    world: World,
    rng: np.random.Generator,
    n: int,
    radius_m: float,
    *,
    region: tuple[float, float, float, float] | None = None,
    max_tries: int = 2000,
) -> None:
    """Append `n` random free start poses (clearance over `radius_m`) to `world.starts`."""
    x0, y0, x1, y1 = region or world.bounds_m
    for _ in range(max_tries):
        if len(world.starts) >= n:
            return
        x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
        if world.is_free(x, y, radius_m, max_height_m=1.0):
            world.starts.append((float(x), float(y), float(rng.uniform(-np.pi, np.pi))))
    if not world.starts:
        raise RuntimeError(f"No free start pose found in world {world.name!r} (seed {world.seed}).")
