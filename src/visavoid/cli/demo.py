"""The main job, end to end on an embedded default world: build the `office` world, drive the
Pioneer robot with the scripted driver, record the run as a dataset, and draw the world map
with the path and both cameras' views.

Example:
    visavoid demo
    visavoid demo --out /tmp/demo --steps 600 --seed 2
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from visavoid.cli._args import opt


@dataclass
class Config:
    out: Path = opt(Path("visavoid-demo"), "folder for the dataset, picture and summary")
    world: str = opt("office", "world to drive in")
    seed: int = opt(0, "world and episode seed")
    steps: int = opt(300, "control steps of 0.1 s")
    progress: bool = opt(True, "show a progress bar")


def run(cfg: Config) -> dict:
    """Run the demo; return the summary that is also written to `out/summary.json`."""
    from visavoid.cli import drive
    from visavoid.data import Dataset
    from visavoid.evaluation.plots import save_view

    dataset_dir = cfg.out / "dataset"
    if dataset_dir.exists():
        raise FileExistsError(f"{dataset_dir} already exists; pass another --out or remove it.")
    t0 = time.perf_counter()
    result = drive.run(
        drive.Config(
            out=dataset_dir,
            world=cfg.world,
            seed=cfg.seed,
            robot="pioneer",
            episodes=1,
            steps=cfg.steps,
            progress=cfg.progress,
        )
    )
    elapsed = time.perf_counter() - t0
    ds = Dataset(dataset_dir)  # read back what was recorded
    n_recorded = sum(e.n_frames for e in ds.episodes)
    picture = save_view(
        cfg.out / "demo.png",
        result.world,
        result.last_observation,
        result.robot_config,
        paths={"scripted driver": result.paths[0]},
        title=f"{cfg.world} (seed {cfg.seed}): {n_recorded} steps recorded, "
        f"robot at its final pose",
    )
    summary = {
        "world": cfg.world,
        "seed": cfg.seed,
        "steps": n_recorded,
        "distance_m": round(result.distance_m, 3),
        "collisions": result.collisions,
        "steps_per_s": round(result.frames / elapsed, 1),
        "dataset": str(dataset_dir),
        "picture": str(picture),
    }
    (cfg.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"demo: {summary['steps']} steps, {summary['distance_m']} m, "
        f"{summary['collisions']} collision(s), {summary['steps_per_s']} steps/s "
        f"(rendering, laser, physics and recording) -> {picture}"
    )
    return summary
