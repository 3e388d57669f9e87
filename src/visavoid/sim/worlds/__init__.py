"""The world registry: procedurally generated worlds from `(name, seed, options)`.

Generators are imported only when a world of theirs is made.

>>> from visavoid.sim.worlds import make_world
>>> w = make_world("office", seed=1)
>>> w.name, len(w.walls), len(w.obstacles) > 5
('office', 4, True)
>>> make_world("office", seed=1).obstacles == w.obstacles
True
"""

from __future__ import annotations

import importlib
import zlib
from dataclasses import dataclass, field

import numpy as np

from visavoid._validation import did_you_mean
from visavoid.errors import ConfigError
from visavoid.sim.worlds.base import Obstacle, ObstacleClass, Wall, World
from visavoid.sim.worlds.parts import Randomizer

__all__ = [
    "Obstacle",
    "ObstacleClass",
    "Wall",
    "World",
    "WorldEntry",
    "make_world",
    "registry",
    "world_names",
]


@dataclass(frozen=True)
class WorldEntry:
    """A registered world generator.

    Attributes:
        name: registry name, as on the command line.
        entry_point: "module:function"; the function takes `(rng, randomize, **options)`
            (`randomize`: None, or the `Randomizer` that draws every material's looks) and
            returns a `World`.
        description: one line for `visavoid worlds`.
        kind: "indoor", "course" or "outdoor" (outdoor worlds suit the aerial robot).
        options: option name -> allowed values; the first value is the default.
    """

    name: str
    entry_point: str
    description: str
    kind: str
    options: dict[str, tuple] = field(default_factory=dict)


_REGISTRY: dict[str, WorldEntry] = {}


def register(entry: WorldEntry) -> None:
    """Add a generator to the registry (names must be unique)."""
    if entry.name in _REGISTRY:
        raise ValueError(f"World {entry.name!r} is registered twice.")
    _REGISTRY[entry.name] = entry


def registry() -> dict[str, WorldEntry]:
    """All registered worlds by name, in registration order."""
    return dict(_REGISTRY)


def world_names(kind: str | None = None) -> list[str]:
    """Registered world names, optionally of one kind."""
    return [n for n, e in _REGISTRY.items() if kind is None or e.kind == kind]


def make_world(
    name: str,
    seed: int = 0,
    *,
    randomize: bool = False,
    randomize_seed: int | None = None,
    **options,
) -> World:
    """Generate world `name` for `seed`; the same arguments give the same world, bit for bit.

    Args:
        name: a registered name (see `world_names()`).
        seed: any non-negative int.
        randomize: domain randomisation (`visavoid.sim.worlds.parts.Randomizer`): texture
            families, colours, scales and shine of every surface, 1-3 coloured lights
            (shadows in some draws), decor (rugs, tape, posters) and the camera model
            (`World.camera_model`: lens, exposure, colour cast, noise, blur, JPEG). The
            layout stays that of the plain world of `seed`.
        randomize_seed: seed of the randomised looks (default: `seed`), to draw other looks
            of one layout.
        **options: world-specific options (see `registry()[name].options`).

    Raises:
        UnknownNameError: for an unknown world name.
        ValueError: for a bad seed, an unknown option or a value it does not allow.
    """
    if name not in _REGISTRY:
        raise did_you_mean("World", name, _REGISTRY)
    _check_seed("seed", seed)
    if randomize_seed is not None:
        _check_seed("randomize_seed", randomize_seed)
        if not randomize:
            raise ConfigError("randomize_seed draws randomised looks; give randomize=True too.")
    entry = _REGISTRY[name]
    resolved = {}
    for opt, allowed in entry.options.items():
        value = options.pop(opt, allowed[0])
        if value not in allowed:
            raise ConfigError(
                f"World {name!r} option {opt!r} must be one of {list(allowed)}. Got {value!r}."
            )
        resolved[opt] = value
    if options:
        valid = ", ".join(entry.options) or "none"
        raise ConfigError(
            f"World {name!r} has no option(s) {sorted(options)}; its options are: {valid}."
        )
    module, func = entry.entry_point.split(":")
    generate = getattr(importlib.import_module(module), func)
    key = zlib.crc32(name.encode())
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), key]))
    randomizer = None
    if randomize:  # its own stream: the layout's draws stay those of the plain world
        look = int(seed if randomize_seed is None else randomize_seed)
        randomizer = Randomizer(np.random.default_rng(np.random.SeedSequence([look, key, 1])))
    world = generate(rng, randomizer, **resolved)
    if randomizer is not None:
        randomizer.finish(world)
    world.name, world.seed, world.options = name, int(seed), {**resolved, "randomize": randomize}
    if randomize_seed is not None:
        world.options["randomize_seed"] = int(randomize_seed)
    world.description = entry.description
    return world


def _check_seed(what: str, value) -> None:
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 0:
        raise ConfigError(f"The {what} of a world must be a non-negative int. Got {value!r}.")


_IN = "visavoid.sim.worlds.indoor"
_FB = "visavoid.sim.worlds.courses"
_OUT = "visavoid.sim.worlds.outdoor"
for _e in [
    WorldEntry(
        "office",
        f"{_IN}:office",
        "Office room: carpet floor, desks, cabinets, boxes (the familiar indoor environment)",
        "indoor",
    ),
    WorldEntry(
        "lab",
        f"{_IN}:lab",
        "Laboratory: vinyl floor, benches, shelves, bins, carts (the unseen indoor environment)",
        "indoor",
    ),
    WorldEntry(
        "corridor",
        f"{_IN}:corridor",
        "Long textured corridor with doorway recesses and a few boxes",
        "indoor",
    ),
    WorldEntry(
        "corridor-obstacles",
        f"{_FB}:corridor_obstacles",
        "FumeBot corridor: box in the middle (a), off centre (b) or two on opposite sides (c)",
        "course",
        {"variant": ("a", "b", "c")},
    ),
    WorldEntry(
        "cylinder-course",
        f"{_FB}:cylinder_course",
        "FumeBot course of ~130 mm cylinders; variants with coloured cylinders or boxes",
        "course",
        {"variant": ("plain", "colours", "boxes")},
    ),
    WorldEntry(
        "gate",
        f"{_FB}:gate",
        "FumeBot gate: a 70 cm gap in a line of obstacles, or a "
        "90 cm gap between cylinders lying down",
        "course",
        {"variant": ("standing", "lying")},
    ),
    WorldEntry(
        "hallway",
        f"{_FB}:hallway",
        "FumeBot hallway lined with obstacles on both "
        "sides, optionally one at the end or in the middle",
        "course",
        {"variant": ("none", "end", "middle")},
    ),
    WorldEntry(
        "blue-wall",
        f"{_FB}:blue_wall",
        "FumeBot corridor course with walls of an unfamiliar blue colour",
        "course",
    ),
    WorldEntry("trees", f"{_OUT}:trees", "Outdoor field of trees on grass under a sky", "outdoor"),
    WorldEntry("poles", f"{_OUT}:poles", "Outdoor field of light poles", "outdoor"),
    WorldEntry("fences", f"{_OUT}:fences", "Outdoor fences with posts across the field", "outdoor"),
    WorldEntry(
        "buildings", f"{_OUT}:buildings", "Outdoor buildings with textured facades", "outdoor"
    ),
    WorldEntry(
        "mixed", f"{_OUT}:mixed", "Outdoor mix of trees, poles, fences and buildings", "outdoor"
    ),
    WorldEntry(
        "sequence",
        f"{_OUT}:sequence",
        "Outdoor course of a fence line, then a light pole, to a goal 25 m on (Figure 8)",
        "outdoor",
    ),
]:
    register(_e)
