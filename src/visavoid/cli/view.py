"""Draw a world from above (obstacles, start poses, the robot's laser and fields of view) with
each camera's view, as one PNG.

Example:
    visavoid view office --seed 3 --out office.png
    visavoid view gate --variant lying --robot fumebot --out gate.png
    visavoid view trees --robot aerial --out trees.png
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
    randomize: bool = opt(False, "domain randomisation of textures, colours and light")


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
    world = make_world(
        cfg.world, cfg.world_seed, randomize=cfg.randomize, **world_options(cfg.world, cfg.variant)
    )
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
