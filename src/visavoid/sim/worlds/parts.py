"""Building blocks shared by the world generators: solids, texture palettes and the
`Randomizer` that draws a randomised world's looks."""

from __future__ import annotations

import colorsys
import math

import numpy as np

from visavoid.sim.camera_model import draw_camera_model
from visavoid.sim.textures import (
    FAMILIES,
    TextureBank,
    TextureStyle,
    procedural_texture,
    skip_noise_texture,
)
from visavoid.sim.worlds.base import Light, Lighting, Obstacle, ObstacleClass, World, rect_room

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
    randomize: Randomizer | None,
    *,
    kind: str = "2d",
    per_m: float | None = None,
    surface: str = "solid",
) -> str:
    """Add a noise texture of `style` as material `name`; planes tile `per_m` per metre.

    With a `Randomizer`, the material is drawn by it instead (family, colour, scale,
    shine; `surface` is "floor", "ground", "wall" or "solid"), and `rng` skips the plain
    texture's draws, so that the world's layout stays the plain world's.
    """
    if randomize:
        skip_noise_texture(style, rng)
        return randomize.texture(bank, name, style, surface=surface, kind=kind, per_m=per_m)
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
    randomize: Randomizer | None,
    size_x: float,
    size_y: float,
    floor_style: TextureStyle,
    wall_style: TextureStyle,
    wall_name: str = "wall",
) -> World:
    """An empty rectangular room (0, 0)-(size_x, size_y): textured floor, 2.5 m walls, light."""
    bank = TextureBank()
    floor = add_texture(bank, "floor", floor_style, rng, randomize, per_m=2.0, surface="floor")
    wall = add_texture(bank, wall_name, wall_style, rng, randomize, per_m=1.0, surface="wall")
    light_dir, diffuse = light()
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


def light() -> tuple[tuple[float, float, float], float]:
    """Direction and brightness of a plain world's light (a randomised world's lights are
    drawn by `Randomizer.finish`)."""
    return (0.3, 0.2, -1.0), 0.7


# ---------------------------------------------------------------------------- randomisation
#: chance of a texture family per kind of surface, in the order of `FAMILIES` (wood,
#: carpet, tiles, marble, noise, stripes, text)
FAMILY_WEIGHTS = {
    "floor": (0.2, 0.2, 0.2, 0.2, 0.15, 0.05, 0.0),
    "ground": (0.05, 0.3, 0.15, 0.1, 0.35, 0.05, 0.0),
    "wall": (0.1, 0.1, 0.15, 0.1, 0.25, 0.15, 0.15),
    "solid": (0.15, 0.1, 0.1, 0.15, 0.2, 0.15, 0.15),
}
#: side of one texture on each kind of surface, m (min, max)
TEXTURE_SIZE_M = {
    "floor": (0.4, 2.0),
    "ground": (0.5, 3.0),
    "wall": (0.5, 2.0),
    "solid": (0.3, 1.5),
}
#: share of randomised worlds whose main light casts shadows, indoors and outdoors (the
#: sun): a shadow-casting light renders the scene twice more, which doubles a control
#: step (bench/bench_randomize.py); the aerial robot renders once a manoeuvre
SHADOW_SHARE = {"indoor": 0.05, "outdoor": 0.25}
SHADOW_SIZE_PX = 512
_SHINY = ("marble", "tiles", "wood")  # surfaces that may show highlights
_DECOR_TEXTURE_PX = 128
#: base colours of the decor (drawn around them half the time)
RUG_RGB = (130, 60, 50)
PAPER_RGB = (225, 222, 210)
SKIRTING_RGB = (90, 70, 55)
DIRT_RGB = (120, 100, 75)
CEILING_RGB = (225, 225, 220)
LAMP_RGB = (250, 248, 240)
TAPE_RGB = ((225, 195, 40), (235, 235, 230), (35, 35, 35), (200, 40, 40))  # and paint


class Randomizer:
    """Draws the looks of a randomised world from its own generator.

    `make_world(..., randomize=True)` makes one from the world seed (a generator apart
    from the layout's, which keeps the plain world's draws: a randomised world has the
    plain world's layout) and hands it to the generator in place of `randomize`; every
    material goes through `texture` (by `add_texture`), and `finish` adds the lights,
    the decor and the camera model to the built world.

    >>> from visavoid.sim.worlds import make_world
    >>> w = make_world("gate", 3, randomize=True)
    >>> len(w.lighting.lights) in (1, 2, 3), w.camera_model is not None
    (True, True)
    >>> w.obstacles == make_world("gate", 3).obstacles
    True
    """

    def __init__(self, rng: np.random.Generator):
        self.rng = rng

    def colour(self, base_rgb) -> np.ndarray:
        """(3,) RGB 0-255: near `base_rgb` (within 60 a channel) half the time, else any hue."""
        r = self.rng
        if r.random() < 0.5:
            return np.clip(np.asarray(base_rgb, float) + r.uniform(-60, 60, 3), 0, 255)
        rgb = colorsys.hsv_to_rgb(r.random(), r.uniform(0.0, 0.8), r.uniform(0.25, 0.95))
        return np.array(rgb) * 255

    def texture(
        self,
        bank: TextureBank,
        name: str,
        style: TextureStyle,
        *,
        surface: str,
        kind: str = "2d",
        per_m: float | None = None,
    ) -> str:
        """Draw material `name`: a family of `FAMILIES` for `surface` (see
        `FAMILY_WEIGHTS`), a colour around `style`'s, a scale (`TEXTURE_SIZE_M`: per metre
        of a mesh's texture coordinates, or per metre of a plane or primitive, `texuniform`,
        when it has a plain tiling `per_m`) and a shine."""
        r = self.rng
        family = FAMILIES[int(r.choice(len(FAMILIES), p=FAMILY_WEIGHTS[surface]))]
        image = procedural_texture(family, self.colour(style.base_rgb), r, style.size_px)
        repeat = 1.0 / r.uniform(*TEXTURE_SIZE_M[surface])
        shiny = family in _SHINY and r.random() < 0.6
        return bank.add_image(
            name,
            image,
            repeat=(repeat, repeat),
            kind=kind,
            uniform=per_m is not None,
            specular=float(r.uniform(0.2, 0.7) if shiny else r.uniform(0.0, 0.15)),
            shininess=float(r.uniform(0.3, 0.9)),
        )

    def finish(self, world: World) -> None:
        """Give the built `world` its lights, decor and camera model."""
        world.lighting = self.lighting(outdoor=world.outdoor)
        main = world.lighting.lights[0]
        world.light_dir, world.light_diffuse = main.dir, float(np.mean(main.diffuse_rgb))
        if world.walls:
            self._indoor_decor(world)
        else:
            self._ground_decor(world)
        world.camera_model = draw_camera_model(self.rng)

    # ------------------------------------------------------------------ lights
    def lighting(self, *, outdoor: bool) -> Lighting:
        """1-3 directional lights of random directions, colours and strengths (the main
        one casting shadows in `SHADOW_SHARE` of draws), ambient light, the headlight and,
        outdoors, a sky. All together they light a white surface facing them with 0.75-1.5
        (the plain world: 1.3), so that a draw is dim or bright but rarely burnt out."""
        r = self.rng
        share = SHADOW_SHARE["outdoor" if outdoor else "indoor"]
        drawn = []  # (direction, colour times strength, specular, shadows) of each light
        for k in range(int(r.integers(1, 4))):
            shadows = k == 0 and r.random() < share
            # elevation, degrees: a shadow-casting light low enough for its shadows to show
            el = math.radians(r.uniform(30, 60) if shadows else r.uniform(30 if k else 15, 88))
            az = r.uniform(-math.pi, math.pi)
            strength = r.uniform(0.35, 0.9) if k == 0 else r.uniform(0.1, 0.4)
            drawn.append(
                (
                    (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), -math.sin(el)),
                    strength * self._tint(0.25),
                    float(r.uniform(0.0, 0.35)),
                    shadows,
                )
            )
        ambient = r.uniform(0.12, 0.45) * self._tint(0.15)
        head = r.uniform(0.0, 0.3)
        total = sum(float(d[1].mean()) for d in drawn) + float(ambient.mean()) + head
        scale = r.uniform(0.75, 1.5) / total
        lights = tuple(
            Light(d, tuple(float(c) for c in np.minimum(rgb * scale, 1.0)), spec, shadows)
            for d, rgb, spec, shadows in drawn
        )
        horizon = np.clip(np.array([0.55, 0.72, 0.95]) + r.uniform(-0.3, 0.25, 3), 0, 1)
        if outdoor and r.random() < 0.3:  # overcast
            horizon = np.full(3, r.uniform(0.6, 0.9))
        return Lighting(
            lights=lights,
            ambient_rgb=tuple(float(c) for c in np.minimum(ambient * scale, 1.0)),
            headlight_diffuse=float(min(head * scale, 1.0)),
            shadow_size_px=SHADOW_SIZE_PX if lights[0].castshadow else 0,
            sky_rgb=(
                tuple(float(c) for c in horizon),
                tuple(float(c) for c in np.clip(horizon + r.uniform(0.0, 0.3, 3), 0, 1)),
            ),
        )

    def _tint(self, amount: float) -> np.ndarray:
        """(3,) light colour near white: warm (tungsten) to cool (shade), up to `amount`."""
        t = self.rng.uniform(-amount, amount)
        rgb = np.array([1.0 + t, 1.0 + 0.2 * t, 1.0 - t]) * self.rng.uniform(0.95, 1.05, 3)
        return rgb / rgb.max()

    # ------------------------------------------------------------------ decor
    def _decor_material(
        self, world: World, name: str, families, base_rgb, *, size_m=1.0, emission=None
    ) -> str:
        r = self.rng
        family = families[int(r.integers(len(families)))]
        image = procedural_texture(family, self.colour(base_rgb), r, _DECOR_TEXTURE_PX)
        return world.textures.add_image(
            name,
            image[::-1],  # upright on a wall board's face (`_on_wall`), its rows bottom-up
            repeat=(1.0 / size_m, 1.0 / size_m),
            specular=float(r.uniform(0.0, 0.2)),
            emission=emission,
        )

    def _indoor_decor(self, world: World) -> None:
        """A ceiling with lamps (a wide lens sees over the walls), rugs and tape on the
        floor, posters and skirting boards on the walls."""
        r = self.rng
        x0, y0, x1, y1 = world.bounds_m
        top = max(wall.height_m for wall in world.walls)
        ceiling = self._decor_material(
            world, "ceiling", ("tiles", "noise"), CEILING_RGB, size_m=r.uniform(0.6, 2.0)
        )
        cx, cy, hx, hy = (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2, (y1 - y0) / 2
        world.decor.append(box(cx, cy, hx, hy, 0.01, ObstacleClass.NONE, ceiling, z0=top))
        n_lamps = int(r.integers(0, 4))
        if n_lamps:
            lamp = self._decor_material(
                world, "lamp_panel", ("noise",), LAMP_RGB, emission=float(r.uniform(0.6, 1.0))
            )
        for _ in range(n_lamps):
            lx, ly = (0.3, 0.3) if r.random() < 0.5 else (0.6, 0.1)
            x, y = r.uniform(x0 + 0.7, x1 - 0.7), r.uniform(y0 + 0.7, y1 - 0.7)
            world.decor.append(
                box(x, y, lx, ly, 0.004, ObstacleClass.NONE, lamp, z0=top - 0.005,
                    yaw=r.choice([0.0, math.pi / 2]))
            )  # fmt: skip
        n_rugs = int(r.integers(0, 3))
        rugs = [
            self._decor_material(world, f"rug{k}", ("carpet", "stripes", "noise", "tiles"), RUG_RGB)
            for k in range(min(n_rugs, 2))
        ]
        for k in range(n_rugs):
            hx, hy = r.uniform(0.3, 1.2), r.uniform(0.25, 0.9)
            x, y = r.uniform(x0 + hx, x1 - hx), r.uniform(y0 + hy, y1 - hy)
            world.decor.append(
                box(x, y, hx, hy, 0.004, ObstacleClass.NONE, rugs[k % len(rugs)],
                    yaw=r.uniform(0, 3.2))
            )  # fmt: skip
        n_tape = int(r.integers(0, 3))
        if n_tape:
            tape = self._decor_material(world, "tape", ("noise",), TAPE_RGB[int(r.integers(4))])
        for _ in range(n_tape):
            length, yaw = r.uniform(0.8, 4.0), r.choice([0.0, math.pi / 2]) + r.normal(0, 0.05)
            x, y = r.uniform(x0 + 0.5, x1 - 0.5), r.uniform(y0 + 0.5, y1 - 0.5)
            world.decor.append(
                box(x, y, length / 2, r.uniform(0.015, 0.03), 0.003, ObstacleClass.NONE, tape,
                    yaw=yaw)
            )  # fmt: skip
        n_posters = int(r.integers(0, 5))
        posters = [
            self._decor_material(world, f"poster{k}", ("text", "stripes", "noise"), PAPER_RGB)
            for k in range(min(n_posters, 3))
        ]
        for k in range(n_posters):
            wall = world.walls[int(r.integers(len(world.walls)))]
            w, h = r.uniform(0.3, 1.2), r.uniform(0.3, 1.0)
            if wall.length_m < w + 0.4:
                continue
            t = r.uniform((w / 2 + 0.2) / wall.length_m, 1 - (w / 2 + 0.2) / wall.length_m)
            z = r.uniform(0.5 + h / 2, min(2.2, wall.height_m - 0.1) - h / 2)
            world.decor.append(self._on_wall(wall, t, w, h, z, posters[k % len(posters)]))
        if r.random() < 0.3:
            height = r.uniform(0.05, 0.12)
            board = self._decor_material(world, "skirting", ("wood", "noise"), SKIRTING_RGB)
            for wall in world.walls:
                world.decor.append(self._on_wall(wall, 0.5, wall.length_m, height, height / 2,
                                                 board))  # fmt: skip

    @staticmethod
    def _on_wall(wall, t: float, width: float, height: float, z: float, material) -> Obstacle:
        """A 1 cm board of `width` x `height` on `wall`, its centre `t` along it at `z`."""
        (ax, ay), (bx, by) = wall.start_m, wall.end_m
        dx, dy = (bx - ax) / wall.length_m, (by - ay) / wall.length_m
        off = 0.01  # from the wall plane to the board's centre, m (inward: the left side)
        x, y = ax + t * (bx - ax) - dy * off, ay + t * (by - ay) + dx * off
        return Obstacle(
            "box",
            (float(x), float(y), float(z)),
            (width / 2, 0.005, height / 2),
            ObstacleClass.WALL,
            material,
            (0.0, 0.0, math.atan2(-dy, -dx)),  # its -y face inward: textures read left to right
        )

    def _ground_decor(self, world: World) -> None:
        """Patches of another ground (dirt, paving) and painted lines on an open field."""
        r = self.rng
        x0, y0, x1, y1 = world.bounds_m
        patches = [
            self._decor_material(world, f"patch{k}", ("noise", "carpet", "tiles"), DIRT_RGB)
            for k in range(2)
        ]
        for k in range(int(r.integers(1, 6))):
            hx, hy = r.uniform(0.5, 4.0), r.uniform(0.5, 4.0)
            x, y = r.uniform(x0 + hx, x1 - hx), r.uniform(y0 + hy, y1 - hy)
            world.decor.append(
                box(x, y, hx, hy, 0.005, ObstacleClass.NONE, patches[k % 2],
                    yaw=r.uniform(0, 3.2))
            )  # fmt: skip
        n_lines = int(r.integers(0, 3))
        if n_lines:
            paint = self._decor_material(world, "line", ("noise",), TAPE_RGB[int(r.integers(4))])
        for _ in range(n_lines):
            x, y = r.uniform(x0 + 5, x1 - 5), r.uniform(y0 + 5, y1 - 5)
            world.decor.append(
                box(x, y, r.uniform(2.0, 8.0), r.uniform(0.05, 0.1), 0.005, ObstacleClass.NONE,
                    paint, yaw=r.uniform(0, 3.2))
            )  # fmt: skip


__all__ = [
    "ObstacleClass",
    "Randomizer",
    "add_texture",
    "box",
    "cylinder",
    "light",
    "lying_cylinder",
    "room",
]
