"""Training samples from key-driving datasets: loading, class counts, balancing, and the
inputs of the memory models (past frames of the same episode, never of another).

Samples are held in memory in episode order (80x60 grayscale is 4.8 kB a frame: the paper's
63,000 lab samples take 300 MB), so a past frame is a fixed offset back in the same arrays,
clamped to the episode's first frame.

>>> s = KeySamples(gray=np.arange(6, dtype=np.uint8)[:, None, None] * np.ones((1, 60, 80),
...     np.uint8), key=np.array([0, 1, 1, 2, 1, 1], np.int8),
...     episode=np.array([0, 0, 0, 1, 1, 1]), frame=np.array([0, 1, 2, 0, 1, 2]))
>>> s.past(np.arange(6), 2).tolist()          # never reaches into the previous episode
[0, 0, 0, 3, 3, 3]
>>> class_counts(s.key).tolist()
[1, 4, 1]
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from visavoid.errors import ConfigError
from visavoid.robot.fumebot_keys import KEYS

BALANCE = ("undersample", "weights", "none")


#: body-frame points (m ahead of the axle, m to the left) of the "side clearance" targets:
#: beside the robot, where an obstacle the wheels will graze is once it has left the view
#: (it leaves the 62.2 degree view 0.5-0.67 m ahead of the axle)
SIDE_POINTS_M = tuple((x, side * 0.3) for side in (1, -1) for x in (-0.15, 0.05, 0.25, 0.45))
#: clearances are clipped to this and divided by it: targets in [0, 1], 0 = touching
SIDE_CLEAR_M = 0.4
#: the "ray range" targets: RAY_COUNT rays across the camera's view (FumeBot's 62.2 degree
#: camera, 0.17 m ahead of the axle), each the distance to the first obstacle, up to RAY_MAX_M
RAY_COUNT = 15
RAY_MAX_M = 1.5
RAY_ORIGIN_M = (0.17, 0.0)
RAY_SPAN_DEG = 56.0


def ray_bearings_rad() -> np.ndarray:
    """(RAY_COUNT,) ray directions in the robot frame, rad, left (+) to right (-): evenly
    over `RAY_SPAN_DEG`, inside the camera's view. Mirroring the image reverses their order.

    >>> b = np.degrees(ray_bearings_rad()); float(b[0]), float(b[-1])
    (28.0, -28.0)
    """
    half = np.radians(RAY_SPAN_DEG / 2)
    return np.linspace(half, -half, RAY_COUNT)


@dataclass
class KeySamples:
    """Frames in episode order: `gray` (n, 60, 80) uint8, `key` (n,) int8 class index,
    `episode` (n,) episode index, `frame` (n,) position in its episode; `side` (n, 8)
    float32, optional: the side clearance targets (`side_clearance`); `rays` (n, RAY_COUNT)
    float32, optional: the ray range targets (`ray_ranges`); `goal` (n, 2) float32,
    optional: the course's goal from the robot, (forward, left) m (`goal_vectors`)."""

    gray: np.ndarray
    key: np.ndarray
    episode: np.ndarray
    frame: np.ndarray
    side: np.ndarray | None = None
    rays: np.ndarray | None = None
    goal: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.key)

    def past(self, idx: np.ndarray, frames_back: int) -> np.ndarray:
        """Indices of the frames `frames_back` before samples `idx`, in the same episode
        (clamped to its first frame)."""
        idx = np.asarray(idx)
        return idx - np.minimum(frames_back, self.frame[idx])

    def subset(self, mask: np.ndarray) -> KeySamples:
        """The samples where `mask` is true (whole episodes keep their order)."""
        side = None if self.side is None else self.side[mask]
        rays = None if self.rays is None else self.rays[mask]
        goal = None if self.goal is None else self.goal[mask]
        return KeySamples(
            self.gray[mask], self.key[mask], self.episode[mask], self.frame[mask], side, rays,
            goal,
        )  # fmt: skip


def load_key_samples(
    root,
    episodes: Sequence[int] | None = None,
    *,
    progress=False,
    side: bool = False,
    rays: bool = False,
    goal: bool = False,
):
    """The samples of the key-driving dataset at `root` (all episodes, or `episodes`);
    with `side`, their side clearance targets too (`side_clearance`); with `rays`, their
    ray range targets (`ray_ranges`); with `goal`, where the goal lay (`goal_vectors`).

    Raises:
        DatasetError: `root` is not a key-driving dataset (no `extra/gray` and `extra/key`,
            or another key order); the message says how to make one. With `side` or
            `rays`, an episode lacks the simulator's world or the robot's pose.
    """
    from visavoid.data import Dataset
    from visavoid.errors import DatasetError

    ds = Dataset(root)
    need = ("extra/gray", "extra/key")
    if any(n not in ds.meta.features for n in need):
        raise DatasetError(
            f"{root}: not a key-driving dataset (it lacks {', '.join(need)}); record one "
            f"with `visavoid collect-keys` or the web UI's recorder."
        )
    order = ds.meta.label_semantics.get("key_order")
    if order != list(KEYS):
        raise DatasetError(
            f"{root}: key_order is {order!r}, expected {list(KEYS)}; the CNN learns these "
            f"three key combinations."
        )
    shape = ds.meta.features["extra/gray"]["shape"]
    if shape != [60, 80]:
        raise DatasetError(f"{root}: extra/gray is {shape}, expected [60, 80] (80x60 frames).")
    parts = {k: [] for k in ("gray", "key", "episode", "frame")}
    for block in ds.iter_frames(episodes, fields=need, batch_size=1024):
        parts["gray"].append(block["extra/gray"])
        parts["key"].append(block["extra/key"])
        parts["episode"].append(block["episode"])
        parts["frame"].append(block["frame"])
    if not parts["key"]:
        raise DatasetError(f"{root}: no frames in the episodes asked for ({episodes}).")
    samples = KeySamples(*(np.concatenate(parts[k]) for k in parts))
    if side:
        samples.side = side_clearance(ds, list(dict.fromkeys(samples.episode.tolist())))
    if rays:
        samples.rays = ray_ranges(ds, list(dict.fromkeys(samples.episode.tolist())))
    if goal:
        samples.goal = goal_vectors(ds, list(dict.fromkeys(samples.episode.tolist())))
    bad = (samples.key < 0) | (samples.key >= len(KEYS))
    if bad.any():
        raise DatasetError(
            f"{root}: {int(bad.sum())} frames have a key index outside 0..{len(KEYS) - 1}."
        )
    return samples


def goal_in_robot_frame(pose, goal_m) -> np.ndarray:
    """(n, 2) float32: the point `goal_m` (x, y) seen from each pose (n, 3) (x, y, yaw),
    as (forward, left) m.

    >>> goal_in_robot_frame(np.array([[0.0, 0.0, np.pi / 2]]), (0.0, 2.0)).round(6).tolist()
    [[2.0, 0.0]]
    """
    pose = np.asarray(pose, np.float64).reshape(-1, 3)
    dx, dy = goal_m[0] - pose[:, 0], goal_m[1] - pose[:, 1]
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=1).astype(np.float32)


def _episode_worlds(ds, episodes: Sequence[int], what: str):
    """(true poses (n, 3), the world) of each of `episodes` of `ds`, in order, for the
    targets called `what` in error messages."""
    from visavoid.errors import DatasetError
    from visavoid.sim.worlds import make_world

    if "pose" not in ds.meta.features:
        raise DatasetError(
            f"{ds.root}: no `pose` field; {what} targets need the simulator's true "
            f"pose: record with `visavoid collect-keys`, or train without them."
        )
    for e in episodes:
        with ds.episode(e) as ep:
            a = ep.attrs
            if not isinstance(a.get("world"), str) or "world_seed" not in a:
                raise DatasetError(
                    f"{ds.root}: episode {e} does not name its simulated world (attrs world, "
                    f"world_seed); {what} targets need it: record with `visavoid "
                    f"collect-keys`, or train without them."
                )
            options = {"variant": a["variant"]} if a.get("variant") else {}
            world = make_world(a["world"], int(a["world_seed"]), **options)
            pose = np.asarray(ep["pose"][:], np.float64)
        yield pose, world


def goal_vectors(ds, episodes: Sequence[int]) -> np.ndarray:
    """(n, 2) float32: the goal of each frame's course from the robot's true pose, (forward,
    left) m (`goal_in_robot_frame`), for the frames of `episodes` of dataset `ds` in order.

    Raises:
        DatasetError: an episode lacks its world or the `pose` field, or its world has no
            goal (only the course worlds have one).
    """
    from visavoid.errors import DatasetError

    out = []
    for pose, world in _episode_worlds(ds, episodes, "goal"):
        if world.goal_m is None:
            raise DatasetError(
                f"{ds.root}: world {world.name!r} has no goal; a goal pilot trains on the "
                f"course tests' drives (`visavoid collect-keys --tests`)."
            )
        out.append(goal_in_robot_frame(pose, world.goal_m))
    return np.concatenate(out) if out else np.zeros((0, 2), np.float32)


def _episode_grids(ds, episodes: Sequence[int], what: str):
    """(true poses (n, 3), clearance grid, its origin (x0, y0)) of each of `episodes` of `ds`,
    in order, for the geometric targets called `what` in error messages."""
    from visavoid.fumebot.operator import clearance_grid

    for pose, world in _episode_worlds(ds, episodes, what):
        yield pose, clearance_grid(world, _CELL_M), world.bounds_m[:2]


_CELL_M = 0.02


def _lookup(grid: np.ndarray, origin, wx: np.ndarray, wy: np.ndarray) -> np.ndarray:
    col = np.clip(((wx - origin[0]) / _CELL_M).astype(np.int64), 0, grid.shape[1] - 1)
    row = np.clip(((wy - origin[1]) / _CELL_M).astype(np.int64), 0, grid.shape[0] - 1)
    return grid[row, col]


def side_clearance(ds, episodes: Sequence[int]) -> np.ndarray:
    """(n, 8) float32 targets of the frames of `episodes` of dataset `ds`, in order: the
    distance from each of `SIDE_POINTS_M` (carried by the robot's true pose) to the nearest
    wall or obstacle, over `SIDE_CLEAR_M` and clipped to [0, 1]. What lies beside the robot,
    mostly out of the camera's view: a training target for what a memory must remember.

    Raises:
        DatasetError: an episode lacks its world (`world`, `variant`, `world_seed` attrs)
            or the `pose` field: only simulator recordings have these.
    """
    points = np.asarray(SIDE_POINTS_M)
    out = []
    for pose, grid, origin in _episode_grids(ds, episodes, "side clearance"):
        c, s = np.cos(pose[:, 2:3]), np.sin(pose[:, 2:3])
        wx = pose[:, 0:1] + c * points[:, 0] - s * points[:, 1]
        wy = pose[:, 1:2] + s * points[:, 0] + c * points[:, 1]
        out.append(np.clip(_lookup(grid, origin, wx, wy) / SIDE_CLEAR_M, 0, 1).astype(np.float32))
    return np.concatenate(out) if out else np.zeros((0, len(points)), np.float32)


def ray_ranges(ds, episodes: Sequence[int]) -> np.ndarray:
    """(n, RAY_COUNT) float32 targets of the frames of `episodes` of dataset `ds`: along
    each of `ray_bearings_rad()` from the camera (`RAY_ORIGIN_M`, carried by the robot's
    true pose), the distance to the first wall or obstacle, over `RAY_MAX_M` and clipped to
    [0, 1] (1 = nothing within `RAY_MAX_M`). What the camera sees in each direction: a
    target one frame shows, which a memory can carry once it has left the view.

    Raises:
        DatasetError: as `side_clearance`.
    """
    out = []
    for pose, grid, origin in _episode_grids(ds, episodes, "ray range"):
        out.append(ray_cast(grid, origin, pose))
    return np.concatenate(out) if out else np.zeros((0, RAY_COUNT), np.float32)


def ray_cast(grid: np.ndarray, origin, pose: np.ndarray) -> np.ndarray:
    """(n, RAY_COUNT) scaled ranges of the rays of robots at `pose` ((n, 3) world x, y,
    yaw) in the clearance `grid` (`clearance_grid` at 0.02 m, `origin` its lower-left
    corner): sphere tracing, each step as long as the clearance where the ray stands (less
    a cell), until the ray is inside an occupied cell: exact to about a cell.

    >>> grid = np.full((100, 200), 9.0); grid[:, 100:] = 0.0   # a wall at x = 2 m
    >>> grid[:, :100] = (2.0 - 0.02 * (np.arange(100) + 0.5))[None]
    >>> r = ray_cast(grid, (0.0, 0.0), np.array([[1.0, 1.0, 0.0]]))[0]
    >>> bool(abs(r[RAY_COUNT // 2] * RAY_MAX_M - (1.0 - RAY_ORIGIN_M[0])) < 0.03)
    True
    """
    pose = np.asarray(pose, np.float64)
    yaw = pose[:, 2:3]
    cx = pose[:, 0:1] + np.cos(yaw) * RAY_ORIGIN_M[0] - np.sin(yaw) * RAY_ORIGIN_M[1]
    cy = pose[:, 1:2] + np.sin(yaw) * RAY_ORIGIN_M[0] + np.cos(yaw) * RAY_ORIGIN_M[1]
    angle = yaw + ray_bearings_rad()[None]
    dx, dy = np.cos(angle), np.sin(angle)
    t = np.zeros(angle.shape)
    for _ in range(128):  # long steps in the open, quarter cells by a surface, until inside
        c = _lookup(grid, origin, cx + t * dx, cy + t * dy)
        going = (c > 0) & (t < RAY_MAX_M)
        if not going.any():
            break
        t = np.where(going, t + np.maximum(c - _CELL_M, _CELL_M / 4), t)
    return np.clip(t / RAY_MAX_M, 0.0, 1.0).astype(np.float32)


def concat_samples(parts: Sequence[KeySamples]) -> KeySamples:
    """One sample set from several (each in episode order); episode ids of part k are
    offset by k * 1,000,000 so that they stay distinct. Side and ray targets and goals are
    kept only if every part has them."""
    if not parts:
        raise ValueError("No sample sets to join.")
    sides, rays, goals = [p.side for p in parts], [p.rays for p in parts], [p.goal for p in parts]
    return KeySamples(
        gray=np.concatenate([p.gray for p in parts]),
        key=np.concatenate([p.key for p in parts]),
        episode=np.concatenate([p.episode + k * 1_000_000 for k, p in enumerate(parts)]),
        frame=np.concatenate([p.frame for p in parts]),
        side=None if any(x is None for x in sides) else np.concatenate(sides),
        rays=None if any(x is None for x in rays) else np.concatenate(rays),
        goal=None if any(x is None for x in goals) else np.concatenate(goals),
    )


def frames_from_switch(samples: KeySamples) -> np.ndarray:
    """(n,) frames from each sample to the nearest key switch of its episode: 0 at the
    first frame of a new key, 1 at the last frame of the old key and at the second of the
    new, and so on; an episode without a switch gets its length.

    >>> s = KeySamples(gray=np.zeros((7, 60, 80), np.uint8),
    ...     key=np.array([1, 1, 1, 0, 0, 1, 1], np.int8),
    ...     episode=np.array([0, 0, 0, 0, 0, 1, 1]), frame=np.array([0, 1, 2, 3, 4, 0, 1]))
    >>> frames_from_switch(s).tolist()
    [3, 2, 1, 0, 1, 2, 2]
    """
    n = len(samples)
    out = np.empty(n, np.int64)
    same = np.r_[False, samples.episode[1:] == samples.episode[:-1]]
    switch = same & np.r_[False, samples.key[1:] != samples.key[:-1]]
    starts = np.flatnonzero(~same)
    for a, b in zip(starts, np.r_[starts[1:], n], strict=True):
        at = np.flatnonzero(switch[a:b])
        pos = np.arange(b - a)
        if not len(at):
            out[a:b] = b - a
            continue
        k = np.clip(np.searchsorted(at, pos), 1, len(at)) - 1  # the switch at or before
        nxt = np.minimum(k + 1, len(at) - 1)
        out[a:b] = np.minimum(np.abs(pos - at[k]), np.abs(pos - at[nxt]))
    return out


def class_counts(keys: np.ndarray) -> np.ndarray:
    """(3,) frames per key class."""
    return np.bincount(np.asarray(keys, np.int64), minlength=len(KEYS))


def undersample(keys: np.ndarray, seed: int = 0) -> np.ndarray:
    """Sample indices with every class cut to the smallest class's count, shuffled: the
    paper's balancing. Classes with no samples are ignored.

    >>> idx = undersample(np.array([1, 1, 1, 1, 0, 2, 2]), seed=0)
    >>> sorted(np.bincount(np.array([1, 1, 1, 1, 0, 2, 2])[idx]).tolist())
    [1, 1, 1]
    """
    keys = np.asarray(keys)
    counts = class_counts(keys)
    present = np.flatnonzero(counts)
    if len(present) == 0:
        raise ValueError("No samples to balance.")
    n = counts[present].min()
    rng = np.random.default_rng(seed)
    idx = np.concatenate([rng.choice(np.flatnonzero(keys == c), n, replace=False) for c in present])
    return rng.permutation(idx)


def class_weights(keys: np.ndarray) -> np.ndarray:
    """(3,) loss weights inversely proportional to class frequency, mean 1 over the samples
    (0 for a class without samples).

    >>> class_weights(np.array([0, 1, 1, 1, 2, 2])).round(3).tolist()
    [2.0, 0.667, 1.0]
    """
    counts = class_counts(keys).astype(float)
    w = np.where(counts > 0, len(keys) / (len(KEYS) * np.maximum(counts, 1)), 0.0)
    present = counts > 0
    return w * (present.sum() / len(KEYS)) if present.any() else w


def episode_split(episodes: Sequence[int], test_fraction: float, seed: int = 0):
    """(train, test) episode indices: whole episodes to each side, never frames.

    >>> train, test = episode_split(range(10), 0.2, seed=0)
    >>> len(test), set(train) & set(test)
    (2, set())
    """
    episodes = sorted(set(int(e) for e in episodes))
    if not 0 < test_fraction < 1:
        raise ConfigError(f"test_fraction must be in (0, 1). Got {test_fraction}.")
    if len(episodes) < 2:
        raise ConfigError(
            f"Splitting by episode needs at least 2 episodes; got {len(episodes)}. Record more."
        )
    n_test = min(len(episodes) - 1, max(1, round(test_fraction * len(episodes))))
    order = np.random.default_rng(seed).permutation(episodes)
    return sorted(int(e) for e in order[n_test:]), sorted(int(e) for e in order[:n_test])
