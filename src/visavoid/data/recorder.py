"""Record episodes into a crash-safe dataset folder (layout in `visavoid.data.dataset`).

An episode is written to `episode_XXXXXX.h5.partial` in blocks of `BLOCK_FRAMES` frames and
renamed to `episode_XXXXXX.h5` only once it is flushed and closed. An exception inside the
episode's `with` block still saves every frame (attrs `complete=False`, `error`); a killed
process leaves the `.partial` file behind and never touches finished episodes.

Every dataset is written with HDF5's fletcher32 checksum, the file in the HDF5 1.10 format
(checksummed metadata; HDF5 1.10 or newer reads it), and the attr `checksum` holds the
SHA-256 of the other attrs, so that `Dataset` finds flipped bytes instead of reading them.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from visavoid.data.dataset import (
    BLOCK_FRAMES,
    CHECKSUM_ATTR,
    EPISODE_FORMAT,
    EPISODE_RE,
    EXTRA_PREFIX,
    FORMAT_VERSION,
    DatasetMeta,
    attrs_checksum,
    episode_name,
    read_meta,
)
from visavoid.errors import ConfigError, DatasetError
from visavoid.robot.interfaces import Command, Manoeuvre, Observation

_RESERVED_ATTRS = ("format", "format_version", "n_frames", "complete", "error", CHECKSUM_ATTR)
# meta.json fields an appending Recorder must agree with (robot_config may differ)
_MATCHED_META = (
    "robot",
    "cameras",
    "action_names",
    "features",
    "laser_angles_rad",
    "label_semantics",
)


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _action(action: Command | Manoeuvre) -> tuple[float, ...]:
    if isinstance(action, Command):
        return action.v_m_s, action.w_rad_s
    if isinstance(action, Manoeuvre):
        return (action.index,)
    raise TypeError(f"An action must be a Command or a Manoeuvre. Got {action!r} instead.")


class EpisodeWriter:
    """One episode being recorded; made by `Recorder.episode`, used as a context manager.

    Frames are validated, buffered and written every `BLOCK_FRAMES` frames. Leaving the
    `with` block (or `close`) flushes, stamps the attrs and renames the `.partial` file.

    Attributes:
        index: the episode's number.
        path: the final episode file, `root/episode_<index>.h5`.

    >>> import tempfile
    >>> from visavoid.data import DatasetMeta, Recorder
    >>> from visavoid.robot.interfaces import Manoeuvre, Observation
    >>> tmp = tempfile.TemporaryDirectory()
    >>> obs = Observation(t_s=0.0, images={"front": np.zeros((4, 6, 3), np.uint8)})
    >>> meta = DatasetMeta.from_observation(obs, robot="drone", action_names=["manoeuvre"])
    >>> with Recorder(tmp.name, meta) as rec, rec.episode(seed=1) as ep:
    ...     ep.add(obs, executed=Manoeuvre("up"), expert=None)
    ...     print(ep.index, ep.n_frames, ep.path.name)
    0 1 episode_000000.h5
    >>> tmp.cleanup()
    """

    def __init__(
        self,
        root: Path,
        index: int,
        meta: DatasetMeta,
        attrs: dict[str, Any],
        durable: bool = False,
        compression: str | None = None,
    ) -> None:
        self._durable = durable
        for key, value in attrs.items():
            if key in _RESERVED_ATTRS:
                raise ValueError(f"Episode attr {key!r} is reserved; rename it.")
            if not isinstance(value, (str, bool, int, float, np.number, np.bool_)):
                raise ValueError(
                    f"Episode attr {key!r} must be a str, bool, int or float. Got {value!r}."
                )
        self.index = index
        self.path = root / episode_name(index)
        self._partial = root / (self.path.name + ".partial")
        # the 1.10 format checksums the file's metadata (object headers, chunk indices)
        self._file: h5py.File | None = h5py.File(self._partial, "x", libver=("v110", "latest"))
        self._file.attrs.update(attrs)
        self._file.attrs.update(
            format=EPISODE_FORMAT, format_version=FORMAT_VERSION, n_frames=0, complete=False
        )
        self._buf: dict[str, np.ndarray] = {}
        self._out: dict[str, h5py.Dataset] = {}
        for name, spec in meta.features.items():
            shape, dtype = tuple(spec["shape"]), np.dtype(spec["dtype"])
            frame_bytes = max(dtype.itemsize * int(np.prod(shape)), 1)
            rows = min(BLOCK_FRAMES, max(32, 4096 // frame_bytes))  # >= 32 frames and 4 KiB
            packed = compression if name.startswith("images/") else None
            self._out[name] = self._file.create_dataset(
                name,
                (0, *shape),
                dtype,
                maxshape=(None, *shape),
                chunks=(rows, *shape),
                compression=packed,
                fletcher32=True,  # a checksum per chunk, checked on every read
            )
            self._buf[name] = np.empty((BLOCK_FRAMES, *shape), dtype)
        self._no_expert = np.full(len(meta.action_names), np.nan, np.float32)
        self._written = self._buffered = 0

    @property
    def n_frames(self) -> int:
        """Frames added so far."""
        return self._written + self._buffered

    def add(
        self,
        obs: Observation,
        executed: Command | Manoeuvre,
        expert: Command | Manoeuvre | None = None,
        extras: dict[str, Any] | None = None,
    ) -> None:
        """Append one frame.

        Args:
            obs: the observation; its fields must match the dataset's `features`.
            executed: the action the robot executed (`Robot.apply`'s return value), stored
                as `action_executed`: [v_m_s, w_rad_s] for a `Command`, [index] for a
                `Manoeuvre`.
            expert: the expert's action for `obs`, or None (stored as a NaN row).
            extras: free-form values stored as `extra/<name>`; the dataset's meta must
                declare each of them (`DatasetMeta.from_observation(..., extras=...)`).

        Raises:
            ValueError: a field is missing, unexpected, or of the wrong shape or dtype; the
                message names the field, the expected and the got shape.
            TypeError: an action is neither a Command nor a Manoeuvre.
            RuntimeError: the episode is closed.
        """
        if self._file is None:
            raise RuntimeError(f"{self.path}: the episode is closed; start a new one.")
        values: dict[str, Any] = {"t_s": obs.t_s}
        values |= {f"images/{c}": im for c, im in obs.images.items()}
        if obs.laser_m is not None:
            values["laser_m"] = obs.laser_m
        values["gyro_rad_s"] = obs.gyro_rad_s
        if obs.odometry is not None:
            values["odometry"] = (obs.odometry.v_m_s, obs.odometry.w_rad_s)
        if obs.truth is not None:
            values |= {"pose": obs.truth.pose, "collision": obs.truth.collision}
            values |= {f"labels/{c}": m for c, m in obs.truth.labels.items()}
        values["action_executed"] = _action(executed)
        values["action_expert"] = self._no_expert if expert is None else _action(expert)
        for name, value in (extras or {}).items():
            values[f"{EXTRA_PREFIX}{name}"] = value
        if values.keys() != self._buf.keys():
            missing = [k for k in self._buf if k not in values]
            extra = [k for k in values if k not in self._buf]
            raise ValueError(
                f"Frame {self.n_frames} does not match the dataset's features: missing "
                f"{missing}, unexpected {extra}. Expected fields: {', '.join(self._buf)}."
            )
        row = self._buffered
        for name, value in values.items():
            buf, arr = self._buf[name], np.asarray(value)
            if arr.shape != buf.shape[1:] or not np.can_cast(arr.dtype, buf.dtype, "same_kind"):
                raise ValueError(
                    f"{name}: expected shape {buf.shape[1:]} {buf.dtype}, "
                    f"got shape {arr.shape} {arr.dtype}."
                )
            buf[row] = arr
        self._buffered += 1
        if self._buffered == BLOCK_FRAMES:
            self._flush()

    def _flush(self) -> None:
        n, k = self._written, self._buffered
        for name, buf in self._buf.items():
            self._out[name].resize(n + k, axis=0)
            self._out[name][n:] = buf[:k]
        self._written, self._buffered = n + k, 0

    def _finish(self, error: BaseException | None) -> None:
        if self._file is None:
            return
        try:
            self._flush()
            self._file.attrs.update(n_frames=self._written, complete=error is None)
            if error is not None:
                self._file.attrs["error"] = repr(error)
            # fixed-length bytes, so it lives in the (checksummed) object header
            checksum = attrs_checksum(dict(self._file.attrs.items()))
            self._file.attrs[CHECKSUM_ATTR] = np.bytes_(checksum)
        finally:
            self._file.close()
            self._file = None
        if self._durable:
            _fsync(self._partial)
        os.replace(self._partial, self.path)

    @property
    def closed(self) -> bool:
        """True once the episode file is finalised."""
        return self._file is None

    def close(self) -> None:
        """Flush, mark the episode complete and rename it to its final name."""
        self._finish(None)

    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(self, exc_type: object, exc: BaseException | None, tb: object) -> None:
        self._finish(exc)  # returns None: an exception propagates after its frames are saved


class Recorder:
    """Writes episodes into a dataset folder; appends when the folder is already a dataset.

    Args:
        root: the dataset folder; created with `meta.json` if missing (or empty).
        meta: what every frame holds. For an existing dataset it must match the stored
            meta.json (robot, cameras, action names, features, laser angles, label
            semantics); new episodes are numbered after the highest existing one,
            `.partial` files included.
        durable: also `fsync` every finished episode before renaming it, so that it
            survives a power cut, not only a crash or kill of the recording process. Costs
            about 5 % of a Pioneer step with 256-step episodes (`bench/bench_record.py`).
        compression: None, or "lzf" or "gzip" to compress the `images/*` features
            (lossless; HDF5 filters, read back transparently).

    Raises:
        DatasetError: `root` holds a different dataset, or files but no meta.json, or is a
            file.

    >>> import tempfile
    >>> from visavoid.data import Dataset, DatasetMeta
    >>> from visavoid.robot.interfaces import Command, Observation
    >>> tmp = tempfile.TemporaryDirectory()
    >>> obs = Observation(t_s=0.0, images={"front": np.zeros((4, 6, 3), np.uint8)})
    >>> meta = DatasetMeta.from_observation(obs, robot="pioneer", action_names=["v", "w"])
    >>> with Recorder(tmp.name, meta) as rec:
    ...     with rec.episode(world="office", seed=3) as ep:
    ...         for _ in range(40):
    ...             ep.add(obs, executed=Command(0.2, 0.0), expert=Command(0.3, 0.1))
    >>> [(e.index, e.n_frames, e.attrs["world"]) for e in Dataset(tmp.name).episodes]
    [(0, 40, 'office')]
    >>> tmp.cleanup()
    """

    def __init__(
        self,
        root: str | os.PathLike,
        meta: DatasetMeta,
        *,
        durable: bool = False,
        compression: str | None = None,
    ) -> None:
        if compression not in (None, "lzf", "gzip"):
            raise ConfigError(
                f"Recorder compression must be None, 'lzf' or 'gzip'. Got {compression!r}."
            )
        self.root = Path(root)
        self.meta = meta
        self.durable = durable
        self.compression = compression
        meta_path = self.root / "meta.json"
        if self.root.exists() and not self.root.is_dir():
            raise DatasetError(
                f"{self.root} is a file, not a dataset folder; record into a new or empty "
                f"folder (nothing was written)."
            )
        if meta_path.exists():
            stored = read_meta(self.root)
            for name in _MATCHED_META:
                if getattr(stored, name) != getattr(meta, name):
                    raise DatasetError(
                        f"{meta_path}: the dataset has {name} {getattr(stored, name)!r} but "
                        f"the Recorder was given {getattr(meta, name)!r}; record into a new "
                        f"folder or use the same {name}."
                    )
        elif self.root.exists() and any(self.root.iterdir()):
            raise DatasetError(
                f"{self.root}: folder holds files but no meta.json, so it is not a visavoid "
                f"dataset; record into a new or empty folder."
            )
        else:
            self.root.mkdir(parents=True, exist_ok=True)
            tmp = meta_path.with_name("meta.json.tmp")
            tmp.write_text(meta.to_json())
            _fsync(tmp)
            os.replace(tmp, meta_path)
        found = (EPISODE_RE.fullmatch(p.name) for p in self.root.iterdir())
        self._next_index = max((int(m[1]) for m in found if m), default=-1) + 1
        self._episode: EpisodeWriter | None = None
        self._closed = False

    def episode(self, **attrs: str | bool | int | float) -> EpisodeWriter:
        """Start the next episode; `attrs` (world=, seed=, ...) are stored as HDF5 attrs.

        Raises:
            ValueError: an attr is not a str/bool/int/float or has a reserved name.
            RuntimeError: the Recorder is closed or another episode is still open.
        """
        if self._closed:
            raise RuntimeError(f"The Recorder of {self.root} is closed.")
        if self._episode is not None and not self._episode.closed:
            raise RuntimeError(
                f"{self._episode.path} is still open; close it (leave its `with` block) "
                f"before starting another episode."
            )
        self._episode = EpisodeWriter(
            self.root, self._next_index, self.meta, attrs, self.durable, self.compression
        )
        self._next_index += 1
        return self._episode

    def close(self) -> None:
        """Finish an episode that is still open (as complete); later `episode` calls fail."""
        self._close(None)

    def _close(self, error: BaseException | None) -> None:
        if self._episode is not None:
            self._episode._finish(error)
        self._closed = True

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, exc_type: object, exc: BaseException | None, tb: object) -> None:
        self._close(exc)
