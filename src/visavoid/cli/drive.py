"""Drive a ground robot with a scripted driver through a world and record every step as a
dataset (one HDF5 file per episode plus meta.json).

Example:
    visavoid drive --world office --robot pioneer --episodes 3 --steps 300 --out data/office
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from visavoid.cli._args import (
    check_count,
    check_out_folder,
    opt,
    progress_opt,
    seed_opt,
    world_seed_opt,
)
from visavoid.cli.view import world_options
from visavoid.sim.worlds import world_names


@dataclass
class Config:
    out: Path = opt(Path("visavoid-data"), "dataset folder to create or append to")
    world: str = opt("office", "world name (see `visavoid worlds`)", choices=world_names)
    world_seed: int = world_seed_opt()
    seed: int = seed_opt("the start poses (episode e: seed*1000+e) and the sensor noise")
    robot: str = opt("pioneer", "ground robot", choices=["pioneer", "fumebot"])
    episodes: int = opt(2, "episodes to record")
    steps: int = opt(300, "control steps (0.1 s each) per episode at most")
    driver: str = opt("scripted", "driving policy", choices=["scripted"])
    variant: str | None = opt(None, "world variant, for worlds that have one")
    stop_on_collision: bool = opt(True, "end an episode at its first collision")
    durable: bool = opt(False, "fsync each finished episode (survives a power cut; slower)")
    progress: bool = progress_opt()


@dataclass
class DriveSummary:
    """What a drive recorded."""

    out: Path
    episodes: list[int] = field(default_factory=list)
    frames: int = 0
    collisions: int = 0
    distance_m: float = 0.0
    paths: list[np.ndarray] = field(default_factory=list)
    world: object = None  #: the World driven in
    robot_config: object = None
    last_observation: object = None  #: the final observation of the last episode


def run(cfg: Config) -> DriveSummary:
    """Record `cfg.episodes` episodes; return a summary (also printed)."""
    from tqdm import tqdm

    from visavoid.data import DatasetMeta, Recorder
    from visavoid.policies import make_policy
    from visavoid.runtime import Progress, rollout
    from visavoid.sim.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world
    from visavoid.tasks import DriveTask

    check_count("--episodes", cfg.episodes, 1)
    check_count("--steps", cfg.steps, 1, 36_000, "0.1 s each: at most an hour an episode")
    check_out_folder(cfg.out)
    world = make_world(cfg.world, cfg.world_seed, **world_options(cfg.world, cfg.variant))
    summary = DriveSummary(out=cfg.out, world=world)
    with make_sim_robot(world, cfg.robot, seed=cfg.seed) as robot:
        summary.robot_config = robot.config
        policy = make_policy(cfg.driver, robot.config)
        first = robot.observe()
        laser = robot.config.laser
        meta = DatasetMeta.from_observation(
            first,
            robot=cfg.robot,
            action_names=["v_m_s", "w_rad_s"],
            robot_config=robot.config.to_dict(),
            laser_angles_rad=None if laser is None else laser.angles_rad.tolist(),
            label_semantics={"action": "executed and expert commands [v_m_s, w_rad_s]"},
        )
        bar = tqdm(
            total=cfg.episodes * cfg.steps,
            unit="step",
            disable=not cfg.progress,
            desc=f"drive {cfg.world}",
        )
        with Recorder(cfg.out, meta, durable=cfg.durable) as rec:
            for e in range(cfg.episodes):
                ep_seed = cfg.seed * 1000 + e
                obs = robot.reset(seed=ep_seed)
                policy.reset(ep_seed)
                with rec.episode(
                    world=cfg.world,
                    world_seed=cfg.world_seed,
                    episode_seed=ep_seed,
                    driver=cfg.driver,
                    start=str(robot.start_pose),
                ) as ep:
                    task = DriveTask(cfg.steps, stop_on_collision=cfg.stop_on_collision)
                    hooks = [_Record(ep), Progress(bar)]
                    drive = rollout(robot, policy, task, hooks=hooks)
                    summary.collisions += drive["collisions"]
                    obs = hooks[0].last
                    summary.frames += ep.n_frames
                    summary.episodes.append(ep.index)
                summary.last_observation = obs
                p = np.ascontiguousarray(drive["path"][:, :2])
                summary.paths.append(p)
                summary.distance_m += float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())
        bar.close()
    print(
        f"recorded {len(summary.episodes)} episode(s), {summary.frames} frames, "
        f"{summary.distance_m:.1f} m driven, {summary.collisions} collision(s) -> {cfg.out}"
    )
    return summary


class _Record:
    """The rollout hook of `run`: each step's observation with the executed and the expert
    command into the recorder's episode `ep`; `last` is the latest observation."""

    def __init__(self, ep):
        self.ep, self.last = ep, None

    def on_step(self, step) -> None:
        self.ep.add(step.observation, executed=step.executed, expert=step.action)
        self.last = step.next_observation


__all__ = ["Config", "DriveSummary", "run"]
