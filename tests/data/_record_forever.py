"""Record synthetic episodes forever (the victim of the kill test), and the synthetic frames.

Run as `python tests/data/_record_forever.py ROOT`: episode i holds `synthetic_frames(i)`,
with a short sleep after each frame so an episode takes about 0.2 s. The tests import this
module for `make_meta`, `synthetic_frames`, `expected_arrays` and `record_dataset`.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from visavoid.data import DatasetMeta, Recorder
from visavoid.robot.interfaces import Command, Observation, Odometry, Truth

CAMERAS = ("left", "right")
HEIGHT, WIDTH, N_RAYS = 12, 16, 9
FRAMES_PER_EPISODE = 20


def synthetic_frames(
    seed: int, n_frames: int = FRAMES_PER_EPISODE
) -> list[tuple[Observation, Command, Command | None]]:
    """(observation, executed, expert-or-None) per frame, deterministic in `seed`."""
    rng = np.random.default_rng(seed)
    frames = []
    for i in range(n_frames):
        obs = Observation(
            t_s=0.05 * i,
            images={c: rng.integers(0, 256, (HEIGHT, WIDTH, 3), np.uint8) for c in CAMERAS},
            laser_m=rng.uniform(0.1, 5.0, N_RAYS).astype(np.float32),
            gyro_rad_s=rng.normal(size=3).astype(np.float32),
            odometry=Odometry(*rng.normal(size=2)),
            truth=Truth(
                pose=rng.normal(size=3),
                collision=bool(rng.random() < 0.2),
                labels={c: rng.integers(0, 4, (HEIGHT, WIDTH), np.uint8) for c in CAMERAS},
            ),
        )
        executed = Command(*rng.normal(size=2))
        expert = Command(*rng.normal(size=2)) if rng.random() < 0.7 else None
        frames.append((obs, executed, expert))
    return frames


def make_meta() -> DatasetMeta:
    """The meta of datasets of `synthetic_frames`."""
    return DatasetMeta.from_observation(
        synthetic_frames(0, 1)[0][0],
        robot="pioneer",
        action_names=["v_m_s", "w_rad_s"],
        robot_config={"speed_max_m_s": 0.5},
        laser_angles_rad=np.linspace(-np.pi / 2, np.pi / 2, N_RAYS).tolist(),
        label_semantics={"classes": ["free", "wall", "box", "person"]},
    )


def expected_arrays(frames: list[tuple[Observation, Command, Command | None]]) -> dict:
    """Field name -> (n_frames, *shape) array that a dataset must hold for `frames`."""
    nan = (np.nan, np.nan)
    out = {
        "t_s": [o.t_s for o, _, _ in frames],
        "laser_m": [o.laser_m for o, _, _ in frames],
        "gyro_rad_s": [o.gyro_rad_s for o, _, _ in frames],
        "odometry": [(o.odometry.v_m_s, o.odometry.w_rad_s) for o, _, _ in frames],
        "pose": [o.truth.pose for o, _, _ in frames],
        "collision": [o.truth.collision for o, _, _ in frames],
        "action_executed": [(c.v_m_s, c.w_rad_s) for _, c, _ in frames],
        "action_expert": [nan if e is None else (e.v_m_s, e.w_rad_s) for _, _, e in frames],
    }
    for c in CAMERAS:
        out[f"images/{c}"] = [o.images[c] for o, _, _ in frames]
        out[f"labels/{c}"] = [o.truth.labels[c] for o, _, _ in frames]
    meta = make_meta()
    return {k: np.array(v, dtype=meta.features[k]["dtype"]) for k, v in out.items()}


def record_dataset(root: Path, lengths: list[int], *, durable: bool = False) -> Path:
    """Record one episode of `synthetic_frames(i, lengths[i])` per entry; return `root`."""
    with Recorder(root, make_meta(), durable=durable) as rec:
        for seed, n in enumerate(lengths):
            with rec.episode(world="office", seed=seed) as ep:
                for frame in synthetic_frames(seed, n):
                    ep.add(*frame)
    return root


def record_forever(root: Path, sleep_s: float = 0.01) -> None:
    """Record episodes until killed; episode i holds `synthetic_frames(i)`."""
    with Recorder(root, make_meta()) as rec:
        while True:
            ep = rec.episode(world="office")
            with ep:
                for frame in synthetic_frames(ep.index):
                    ep.add(*frame)
                    time.sleep(sleep_s)


if __name__ == "__main__":
    record_forever(Path(sys.argv[1]))
