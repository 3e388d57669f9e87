"""Draw a world from above (obstacles, start poses, the robot's laser and fields of view) with
each camera's view, as one PNG; with --randomize, a grid of the robot's camera view in the
plain world and in --draws randomised looks of the same layout (draw k: `make_world(...,
randomize=True, randomize_seed=WORLD_SEED + k)`).

Example:
    visavoid view office --seed 3 --out office.png
    visavoid view gate --variant lying --robot fumebot --out gate.png
    visavoid view trees --robot aerial --out trees.png
    visavoid view cylinder-course --robot fumebot --randomize --draws 11 --out looks.png
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from visavoid.cli._args import opt, seed_opt, world_seed_opt
from visavoid.errors import ConfigError
from visavoid.robot.specs import robot_names
from visavoid.sim.worlds import world_names


@dataclass
class Config:
    world: str = opt(
        "office", "world name (see `visavoid worlds`)", positional=True, choices=world_names
    )
    world_seed: int = world_seed_opt()
    seed: int = seed_opt("the sensor noise of the robot shown")
    out: Path = opt(Path("view.png"), "PNG file to write")
    robot: str = opt("pioneer", "robot whose cameras are shown", choices=robot_names)
    variant: str | None = opt(None, "world variant, for worlds that have one")
    start: int = opt(0, "index of the start pose to place the robot at")
    randomize: bool = opt(
        False,
        "a grid of camera views under domain randomisation (textures, lights, decor, camera "
        "model), the plain view first",
    )
    draws: int = opt(8, "with --randomize: the randomised looks shown, 1..64")


def world_options(world: str, variant: str | None) -> dict:
    """`{"variant": variant}` when given, after checking that `world` has variants."""
    if variant is None:
        return {}
    from visavoid.sim.worlds import registry

    if "variant" not in registry()[world].options:
        raise ConfigError(f"World {world!r} has no variants; leave out --variant.")
    return {"variant": variant}


def run(cfg: Config) -> Path:
    """Build the world, place the robot at a start pose, write the picture; return its path."""
    from visavoid.evaluation.plots import save_view
    from visavoid.sim.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world

    if cfg.out.suffix.lower() != ".png":
        raise ConfigError(f"--out must name a .png file. Got {str(cfg.out)!r}.")
    if cfg.randomize:
        return draws_grid(cfg)
    world = make_world(cfg.world, cfg.world_seed, **world_options(cfg.world, cfg.variant))
    with make_sim_robot(world, cfg.robot, seed=cfg.seed, start=cfg.start) as robot:
        path = save_view(
            cfg.out,
            world,
            robot.observe(),
            robot.config,
            title=f"{cfg.world} (seed {cfg.world_seed}), {cfg.robot} at start {cfg.start}",
        )
    print(f"wrote {path}")
    return path


def draws_grid(cfg: Config) -> Path:
    """Write the grid of `cfg.draws` randomised camera views (after the plain one); return
    its path. Each tile is the robot's cameras side by side, under a line naming the draw."""
    import cv2
    import numpy as np

    from visavoid.sim.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world

    if not (isinstance(cfg.draws, int) and 1 <= cfg.draws <= 64):
        raise ConfigError(f"--draws must be an int in 1..64. Got {cfg.draws!r}.")
    options = world_options(cfg.world, cfg.variant)
    tiles = []
    for k in range(-1, cfg.draws):
        looks = {} if k < 0 else {"randomize": True, "randomize_seed": cfg.world_seed + k}
        world = make_world(cfg.world, cfg.world_seed, **options, **looks)
        with make_sim_robot(world, cfg.robot, seed=cfg.seed, start=cfg.start) as robot:
            images = robot.observe().images
        view = np.hstack([images[name] for name in images])
        if view.shape[1] < 320:  # small cameras: doubled, so that the grid can be read
            view = cv2.resize(view, None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)
        tiles.append(_labelled(view, "plain" if k < 0 else _describe(k, world)))
    cols = min(len(tiles), 3 if tiles[0].shape[1] > 400 else 4)
    blank = np.zeros_like(tiles[0])
    tiles += [blank] * (-len(tiles) % cols)
    grid = np.vstack([np.hstack(tiles[i : i + cols]) for i in range(0, len(tiles), cols)])
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(cfg.out), cv2.cvtColor(grid, cv2.COLOR_RGB2BGR)):
        raise ConfigError(f"Could not write {cfg.out}; check the folder is writable.")
    print(f"wrote {cfg.out}")
    return cfg.out


def _describe(k: int, world) -> str:
    lens, lit = world.camera_model, world.lighting
    shadow = ", shadows" if lit.shadow_size_px else ""
    jpeg = f", JPEG {lens.jpeg_quality}" if lens.jpeg_quality else ""
    return f"draw {k}: {lens.hfov_deg:.0f} deg lens{jpeg}, {len(lit.lights)} light(s){shadow}"


def _labelled(view, text: str):
    """`view` under a 16-pixel strip holding `text`."""
    import cv2
    import numpy as np

    strip = np.full((16, view.shape[1], 3), 255, np.uint8)
    cv2.putText(strip, text, (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    return np.vstack([strip, view])
