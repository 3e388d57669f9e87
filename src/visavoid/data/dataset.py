"""Read crash-safe episode datasets: a folder of `meta.json` plus one HDF5 file per episode.

Layout::

    root/
        meta.json               # DatasetMeta, written once by the first Recorder
        episode_000000.h5       # finished episodes (complete=True, or False after an error)
        episode_000001.h5
        episode_000002.h5.partial   # an interrupted recording (process killed): never read

Each episode file holds one HDF5 dataset per feature (`t_s`, `images/<camera>`, ...), all
with the same number of rows (frames), and the attrs `format="visavoid-episode"`,
`format_version`, `n_frames`, `complete` (and `error` when the recording raised), plus the
attrs given to `Recorder.episode` (`world`, `seed`, ...).

Damage is found, not read back: every dataset of an episode carries HDF5's fletcher32
checksum (checked chunk by chunk as frames are read), the file's own metadata is checksummed
(HDF5 1.10 object headers), and the attr `checksum` holds the SHA-256 of the other attrs.
Any read that fails raises `DatasetError` naming the file. Episodes recorded before these
checksums still read, with a `ChecksumWarning`: damage to them can go unnoticed, so
re-record them when it matters.
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import json
import math
import os
import re
import warnings
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

import visavoid
from visavoid._validation import did_you_mean
from visavoid.errors import ChecksumWarning, ConfigError, DatasetError, EpisodeNotFoundError
from visavoid.robot.interfaces import Observation

DATASET_FORMAT = "visavoid-dataset"
EPISODE_FORMAT = "visavoid-episode"
FORMAT_VERSION = 1  # the newest version this code reads and the one it writes
EPISODE_RE = re.compile(r"episode_(\d+)\.h5(\.partial)?")
EXTRA_PREFIX = "extra/"  # features under this prefix are free-form: any dtype and shape
BLOCK_FRAMES = 128  # frames per write (Recorder) and per read (Dataset.iter_frames)
_HINT = "delete or move it, or re-record it with `visavoid drive`"
_INTERRUPTED = "interrupted recording (the recorder was killed before closing it); delete it"
CHECKSUM_ATTR = "checksum"  # "sha256:<hex>" of the other attrs (`attrs_checksum`)
# what h5py and HDF5 raise when a damaged file is read (a KeyError for a lost object, a
# RuntimeError or SystemError from deep in the library, a ValueError for garbled metadata)
_READ_ERRORS = (OSError, RuntimeError, SystemError, KeyError, ValueError, TypeError, IndexError)


def episode_name(index: int) -> str:
    """File name of episode `index`: `episode_000012.h5`."""
    return f"episode_{index:06d}.h5"


@dataclass
class DatasetMeta:
    """What a dataset holds, shared by all its episodes and stored as `meta.json`.

    Attributes:
        robot: robot name, e.g. "pioneer".
        cameras: camera name -> {"height": int, "width": int}, pixels.
        action_names: names of the action vector's entries: ["v_m_s", "w_rad_s"] for a
            ground robot (`Command`), ["manoeuvre"] for the aerial one (`Manoeuvre` index).
        features: stored field name -> {"dtype": str, "shape": list[int]}, the per-frame
            shape. Names: `t_s`, `images/<camera>`, `laser_m`, `gyro_rad_s`, `odometry`,
            `pose`, `collision`, `labels/<camera>`, `action_executed`, `action_expert`.
            `DatasetMeta.from_observation` builds it from one observation.
        robot_config: the robot's configuration, any JSON.
        laser_angles_rad: (n_rays,) laser ray angles, rad, counter-clockwise from forward, or
            None without a laser.
        label_semantics: what label values mean (class names, heading bins...), any JSON.

    Raises:
        ValueError: a field is malformed or `features` disagrees with the other fields.

    >>> from visavoid.robot.interfaces import Observation
    >>> obs = Observation(t_s=0.0, images={"front": np.zeros((4, 6, 3), np.uint8)})
    >>> meta = DatasetMeta.from_observation(obs, robot="drone", action_names=["manoeuvre"])
    >>> meta.features["images/front"]
    {'dtype': 'uint8', 'shape': [4, 6, 3]}
    >>> DatasetMeta.from_json(meta.to_json()) == meta
    True
    """

    robot: str
    cameras: dict[str, dict[str, int]]
    action_names: list[str]
    features: dict[str, dict[str, Any]]
    robot_config: dict[str, Any] = field(default_factory=dict)
    laser_angles_rad: list[float] | None = None
    label_semantics: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        cameras = self.cameras
        if not isinstance(self.robot, str) or not self.robot:
            raise ValueError(f"DatasetMeta.robot must be a non-empty str. Got {self.robot!r}.")
        try:
            self.cameras = {
                c: {"height": int(s["height"]), "width": int(s["width"])}
                for c, s in self.cameras.items()
                if isinstance(c, str) and c and "/" not in c
            }
        except (AttributeError, TypeError, KeyError, ValueError):
            self.cameras = {}
        if len(self.cameras) != len(cameras):
            raise ValueError(
                f"DatasetMeta.cameras must map camera names (without '/') to "
                f"{{'height': int, 'width': int}}. Got {cameras!r}."
            )
        if not self.action_names or not all(isinstance(a, str) for a in self.action_names):
            raise ValueError(
                f"DatasetMeta.action_names must be a non-empty list of str. "
                f"Got {self.action_names!r}."
            )
        self.action_names = list(self.action_names)
        if self.laser_angles_rad is not None:
            self.laser_angles_rad = [float(a) for a in self.laser_angles_rad]
        for name in ("robot_config", "label_semantics"):
            try:
                json.dumps(getattr(self, name), allow_nan=False)
            except (TypeError, ValueError) as e:
                raise ValueError(f"DatasetMeta.{name} must be JSON-serialisable: {e}.") from e
        self.features = {
            k: {"dtype": np.dtype(f["dtype"]).name, "shape": [int(n) for n in f["shape"]]}
            for k, f in self.features.items()
        }
        self._check_features()

    def _check_features(self) -> None:
        a = len(self.action_names)
        rules = {
            "t_s": ("float64", [], True),
            "gyro_rad_s": ("float32", [3], True),
            "action_executed": ("float32", [a], True),
            "action_expert": ("float32", [a], True),
            "odometry": ("float32", [2], False),
            "pose": ("float64", [3], False),
            "collision": ("bool", [], False),
        }
        if self.laser_angles_rad is not None:
            rules["laser_m"] = ("float32", [len(self.laser_angles_rad)], True)
        for cam, size in self.cameras.items():
            rules[f"images/{cam}"] = ("uint8", [size["height"], size["width"], 3], True)
            rules[f"labels/{cam}"] = ("uint8", [size["height"], size["width"]], False)
        for name, spec in self.features.items():
            if name.startswith(EXTRA_PREFIX) and len(name) > len(EXTRA_PREFIX):
                continue  # free-form per-frame values (flow features, labels, flags...)
            if name not in rules:
                hint = " (set laser_angles_rad)" if name == "laser_m" else ""
                raise ValueError(
                    f"DatasetMeta.features has unknown field {name!r}{hint}. "
                    f"Allowed: {', '.join(rules)}."
                )
            dtype, shape, _ = rules[name]
            if [spec["dtype"], spec["shape"]] != [dtype, shape]:
                raise ValueError(
                    f"DatasetMeta.features[{name!r}] must be {dtype} of shape {shape}. "
                    f"Got {spec['dtype']} of shape {spec['shape']}."
                )
        missing = [n for n, (*_, required) in rules.items() if required and n not in self.features]
        if ("pose" in self.features) != ("collision" in self.features):
            missing.append("collision" if "pose" in self.features else "pose")
        if missing:
            raise ValueError(f"DatasetMeta.features lacks {', '.join(missing)}.")

    @classmethod
    def from_observation(
        cls,
        obs: Observation,
        *,
        robot: str,
        action_names: list[str],
        robot_config: dict[str, Any] | None = None,
        laser_angles_rad: list[float] | None = None,
        label_semantics: dict[str, Any] | None = None,
        extras: dict[str, Any] | None = None,
    ) -> DatasetMeta:
        """Build the meta of a dataset whose frames all look like `obs`.

        The cameras and their sizes come from `obs.images` (none is fine: a dataset of flow
        samples stores no images); `laser_m`, `odometry`, `pose` and `collision`, and
        `labels/<camera>` are stored when `obs` has them. `extras` holds one example value of
        each free-form per-frame field, stored as `extra/<name>` with its dtype and shape.

        Raises:
            ValueError: `obs` has a laser but `laser_angles_rad` does not match its rays.
        """
        n_rays = None if obs.laser_m is None else len(obs.laser_m)
        if n_rays != (None if laser_angles_rad is None else len(laser_angles_rad)):
            raise ValueError(
                f"The observation has {n_rays} laser rays but laser_angles_rad has "
                f"{None if laser_angles_rad is None else len(laser_angles_rad)} angles; "
                f"pass one angle per ray (None without a laser)."
            )
        a = len(action_names)
        shapes: dict[str, tuple[str, tuple[int, ...]]] = {"t_s": ("float64", ())}
        shapes |= {f"images/{c}": ("uint8", np.shape(im)) for c, im in obs.images.items()}
        if n_rays is not None:
            shapes["laser_m"] = ("float32", (n_rays,))
        shapes["gyro_rad_s"] = ("float32", (3,))
        if obs.odometry is not None:
            shapes["odometry"] = ("float32", (2,))
        if obs.truth is not None:
            shapes |= {"pose": ("float64", (3,)), "collision": ("bool", ())}
            shapes |= {f"labels/{c}": ("uint8", np.shape(m)) for c, m in obs.truth.labels.items()}
        shapes |= {"action_executed": ("float32", (a,)), "action_expert": ("float32", (a,))}
        for name, value in (extras or {}).items():
            arr = np.asarray(value)
            shapes[f"{EXTRA_PREFIX}{name}"] = (arr.dtype.name, arr.shape)
        return cls(
            robot=robot,
            cameras={c: {"height": m.shape[0], "width": m.shape[1]} for c, m in obs.images.items()},
            action_names=action_names,
            features={k: {"dtype": d, "shape": list(s)} for k, (d, s) in shapes.items()},
            robot_config=robot_config or {},
            laser_angles_rad=laser_angles_rad,
            label_semantics=label_semantics or {},
        )

    def to_json(self) -> str:
        """The `meta.json` text, with format, version, code version and creation time."""
        head = {
            "format": DATASET_FORMAT,
            "format_version": FORMAT_VERSION,
            "code_version": visavoid.__version__,
            "created_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        }
        return json.dumps(head | dataclasses.asdict(self), indent=2, allow_nan=False) + "\n"

    @classmethod
    def from_json(cls, text: str, path: str | os.PathLike = "meta.json") -> DatasetMeta:
        """Parse and validate `meta.json` text; `path` names the file in error messages.

        Raises:
            DatasetError: not JSON, a foreign format, a newer format version or bad fields.
        """
        try:
            raw = json.loads(text)
        except json.JSONDecodeError as e:
            raise DatasetError(f"{path}: not valid JSON ({e}); {_HINT}.") from e
        fmt = raw.get("format") if isinstance(raw, dict) else None
        if fmt != DATASET_FORMAT:
            raise DatasetError(
                f"{path}: not a visavoid dataset: format is {fmt!r}, expected "
                f"{DATASET_FORMAT!r}; point to a folder recorded with `visavoid drive`."
            )
        _check_version(path, raw.get("format_version"))
        names = [f.name for f in dataclasses.fields(cls)]
        try:
            return cls(**{k: v for k, v in raw.items() if k in names})
        except (TypeError, ValueError, KeyError) as e:
            raise DatasetError(f"{path}: invalid meta.json: {e}; {_HINT}.") from e


def _check_version(path: str | os.PathLike, version: Any) -> None:
    if not isinstance(version, (int, np.integer)) or version < 1:
        raise DatasetError(f"{path}: invalid format_version {version!r}; {_HINT}.")
    if version > FORMAT_VERSION:
        raise DatasetError(
            f"{path}: format_version {version} was written by a newer visavoid (this one "
            f"reads up to {FORMAT_VERSION}); upgrade visavoid."
        )


def read_meta(root: str | os.PathLike) -> DatasetMeta:
    """Read and validate `root/meta.json`.

    Raises:
        DatasetError: `root` or its meta.json is missing or invalid.
    """
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: no such dataset folder; check the path.")
    path = root / "meta.json"
    if not path.is_file():
        raise DatasetError(
            f"{root}: not a visavoid dataset: no meta.json; record one with `visavoid drive`."
        )
    return DatasetMeta.from_json(path.read_text(), path)


def _python(value: Any) -> Any:
    return value.item() if isinstance(value, np.generic) else value


def attrs_checksum(attrs: dict[str, Any]) -> str:
    """`"sha256:<hex>"` of an episode's attrs (all but `checksum`), as stored in `checksum`.

    >>> attrs_checksum({"world": "office", "n_frames": 3})[:7]
    'sha256:'
    >>> attrs_checksum({"b": 1, "a": 2.5}) == attrs_checksum({"a": 2.5, "b": 1})
    True
    """
    items = sorted(
        (k, type(v).__name__, repr(v))
        for k, v in ((k, _python(v)) for k, v in attrs.items())
        if k != CHECKSUM_ATTR
    )
    return "sha256:" + hashlib.sha256(json.dumps(items).encode()).hexdigest()


def _damaged(path: Path, error: BaseException) -> DatasetError:
    return DatasetError(
        f"{path}: damaged episode file, reading it failed ({type(error).__name__}: {error}); "
        f"{_HINT}."
    )


@contextmanager
def _reading(path: Path) -> Iterator[None]:
    """Turn whatever h5py raises while reading `path` into a DatasetError naming it."""
    try:
        yield
    except DatasetError:
        raise
    except _READ_ERRORS as e:
        raise _damaged(path, e) from e


@dataclass(frozen=True)
class EpisodeInfo:
    """One episode file of a dataset, as listed (its frames are not loaded).

    Attributes:
        index: episode number, from the file name `episode_<index>.h5`.
        path: the episode file.
        n_frames: number of frames.
        attrs: the file's attrs: `world`, `seed`, ..., `complete`, `error` (if any),
            `checksum`.
        checked: True when the file carries checksums (recorded by this version), so
            damage to it is found; False for older episodes.

    >>> EpisodeInfo(3, Path("episode_000003.h5"), 20, {"complete": True}).n_frames
    20
    """

    index: int
    path: Path
    n_frames: int
    attrs: dict[str, Any]
    checked: bool = True


def _inspect(path: Path, index: int, meta: DatasetMeta) -> EpisodeInfo:
    """Open an episode file and check it against `meta`; raise DatasetError if it disagrees
    or is damaged (its attrs checksum fails, or HDF5 finds its metadata corrupt)."""
    try:
        f = h5py.File(path, "r")
    except _READ_ERRORS as e:
        raise DatasetError(
            f"{path}: not a readable HDF5 file (truncated or corrupt: {e}); {_HINT}."
        ) from e
    with _reading(path), f:
        raw_attrs = dict(f.attrs.items())
        attrs = {k: _python(v) for k, v in raw_attrs.items()}
        if attrs.get("format") != EPISODE_FORMAT:
            raise DatasetError(
                f"{path}: not a visavoid episode (attr format is {attrs.get('format')!r}, "
                f"expected {EPISODE_FORMAT!r}); {_HINT}."
            )
        _check_version(path, attrs.get("format_version"))
        n = attrs.get("n_frames")
        if not isinstance(n, int) or n < 0:
            raise DatasetError(f"{path}: invalid n_frames attr {n!r}; {_HINT}.")
        checksum = attrs.get(CHECKSUM_ATTR)
        if isinstance(checksum, bytes):
            checksum = checksum.decode("ascii", "replace")
        if checksum is not None and checksum != attrs_checksum(raw_attrs):
            raise DatasetError(
                f"{path}: damaged episode file: its attrs do not match their checksum; {_HINT}."
            )
        stored: dict[str, h5py.Dataset] = {}
        f.visititems(lambda k, v: stored.update({k: v}) if isinstance(v, h5py.Dataset) else None)
        if stored.keys() != meta.features.keys():
            raise DatasetError(
                f"{path}: datasets {sorted(stored)} differ from the features in meta.json "
                f"{sorted(meta.features)}; {_HINT}."
            )
        for name, ds in stored.items():
            spec = meta.features[name]
            if (ds.dtype.name, list(ds.shape[1:])) != (spec["dtype"], spec["shape"]):
                raise DatasetError(
                    f"{path}: {name} is {ds.dtype.name} of per-frame shape {list(ds.shape[1:])}, "
                    f"but meta.json says {spec['dtype']} {spec['shape']}; {_HINT}."
                )
            if ds.shape[:1] != (n,):
                raise DatasetError(
                    f"{path}: {name} has shape {ds.shape} but the file's n_frames is {n} "
                    f"(inconsistent lengths); {_HINT}."
                )
            if checksum is not None and not ds.fletcher32:
                raise DatasetError(
                    f"{path}: damaged episode file: {name} lost its fletcher32 checksum, "
                    f"which every dataset of a checksummed episode has; {_HINT}."
                )
    if checksum is not None:
        attrs[CHECKSUM_ATTR] = checksum
    return EpisodeInfo(index, path, n, attrs, checked=checksum is not None)


class _Field:
    """One field of an open episode: an h5py dataset whose reads raise DatasetError (naming
    the file) when the file is damaged. Slice it to read: `ep["pose"][:]`, `ep["t_s"][3]`."""

    def __init__(self, ds: h5py.Dataset, path: Path) -> None:
        self._ds = ds
        self._path = path

    @property
    def shape(self) -> tuple[int, ...]:
        return self._ds.shape

    @property
    def dtype(self) -> np.dtype:
        return self._ds.dtype

    def __len__(self) -> int:
        return len(self._ds)

    def __getitem__(self, key: Any) -> Any:
        with _reading(self._path):
            return self._ds[key]

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        out = self[()]
        return out if dtype is None else out.astype(dtype)

    def __repr__(self) -> str:
        return f"<field {self._ds.name!r} of {self._path}: shape {self.shape}, {self.dtype}>"


class EpisodeReader:
    """One open episode file; fields are read lazily, a slice at a time.

    Use it as a context manager (`with dataset.episode(n) as ep`, `n` the episode's number)
    or call `close`; iterating a `Dataset` yields them open, one at a time.

    Attributes:
        info: the episode's `EpisodeInfo`.

    >>> import tempfile
    >>> from visavoid.data import Recorder
    >>> from visavoid.robot.interfaces import Command, Observation
    >>> tmp = tempfile.TemporaryDirectory()
    >>> obs = Observation(t_s=0.5, images={"front": np.full((4, 6, 3), 7, np.uint8)})
    >>> meta = DatasetMeta.from_observation(obs, robot="pioneer", action_names=["v", "w"])
    >>> with Recorder(tmp.name, meta) as rec, rec.episode(world="office") as w:
    ...     w.add(obs, executed=Command(0.2, 0.0))
    >>> with Dataset(tmp.name).episode(0) as ep:
    ...     print(ep.n_frames, ep.attrs["world"], ep["images/front"][0, 0, 0], ep.frame(0)["t_s"])
    1 office [7 7 7] 0.5
    >>> tmp.cleanup()
    """

    def __init__(self, info: EpisodeInfo, fields: Iterable[str]) -> None:
        self.info = info
        self._fields = tuple(fields)
        with _reading(info.path):
            self._file = h5py.File(info.path, "r")

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return self.info.n_frames

    @property
    def attrs(self) -> dict[str, Any]:
        """The episode file's attrs (`world`, `seed`, `complete`, ...)."""
        return self.info.attrs

    @property
    def fields(self) -> tuple[str, ...]:
        """Names of the stored fields, as in `DatasetMeta.features`."""
        return self._fields

    @property
    def index(self) -> int:
        """The episode's number (`episode_<index>.h5`)."""
        return self.info.index

    def __getitem__(self, name: str) -> _Field:
        """The lazily read (n_frames, *shape) array of field `name`; slice it to read.

        Raises:
            UnknownNameError: no such field.
            DatasetError: the file is damaged (also when a slice of it is read).
        """
        if name not in self._fields:
            raise did_you_mean("Field", name, self._fields)
        with _reading(self.info.path):
            return _Field(self._file[name], self.info.path)

    def frame(self, i: int) -> dict[str, np.ndarray]:
        """All fields of frame `i` (negative counts from the end).

        Raises:
            IndexError: `i` is out of range.
            DatasetError: the file is damaged.
        """
        if not -self.n_frames <= i < self.n_frames:
            raise IndexError(f"Frame {i} is out of range for {self.n_frames} frames.")
        i %= self.n_frames
        with _reading(self.info.path):
            return {k: self._file[k][i] for k in self._fields}

    def close(self) -> None:
        """Close the file."""
        self._file.close()

    def __enter__(self) -> EpisodeReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Dataset:
    """A recorded dataset folder, listed and validated on construction; frames load lazily.

    Args:
        root: the dataset folder.
        include_incomplete: also list episodes whose recording raised (attr complete=False);
            by default they go to `dropped`.

    Episodes are known by their numbers, which can have gaps (an interrupted or failed
    recording leaves one): iterate the dataset (`for ep in ds`, open readers one at a time)
    or `ds.episode_ids`, never `range(len(ds))`.

    Attributes:
        meta: the dataset's `DatasetMeta`.
        episodes: the usable episodes, in the order of their numbers.
        dropped: (path, reason) for each file left out: `.partial` files (interrupted
            recordings) and, unless `include_incomplete`, episodes whose recording raised.

    Raises:
        DatasetError: the folder, meta.json or an episode file is missing, foreign, of a
            newer version, corrupt or damaged (a checksum fails); the message starts with
            the file's path. Reading frames later raises it too for damaged data.

    Warns:
        ChecksumWarning: some episodes carry no checksums (recorded by an older visavoid),
            so damage to them would go unnoticed.

    >>> import tempfile
    >>> from visavoid.data import Recorder
    >>> from visavoid.robot.interfaces import Command, Observation
    >>> tmp = tempfile.TemporaryDirectory()
    >>> obs = Observation(t_s=0.0, images={"front": np.zeros((4, 6, 3), np.uint8)})
    >>> meta = DatasetMeta.from_observation(obs, robot="pioneer", action_names=["v", "w"])
    >>> with Recorder(tmp.name, meta) as rec:
    ...     for seed in range(3):
    ...         with rec.episode(seed=seed) as ep:
    ...             ep.add(obs, executed=Command(0.2, 0.0))
    >>> ds = Dataset(tmp.name)
    >>> len(ds), ds.episode_ids, [ep.n_frames for ep in ds]
    (3, [0, 1, 2], [1, 1, 1])
    >>> ds.split(val_fraction=0.3, test_fraction=0.3, seed=0)
    {'train': [1], 'val': [2], 'test': [0]}
    >>> [batch["images/front"].shape for batch in ds.iter_frames(batch_size=2)]
    [(2, 4, 6, 3), (1, 4, 6, 3)]
    >>> tmp.cleanup()
    """

    def __init__(self, root: str | os.PathLike, *, include_incomplete: bool = False) -> None:
        self.root = Path(root)
        self.meta = read_meta(self.root)
        self.episodes: list[EpisodeInfo] = []
        self.dropped: list[tuple[Path, str]] = []
        found = sorted(
            (int(m[1]), p) for p in self.root.iterdir() if (m := EPISODE_RE.fullmatch(p.name))
        )
        for index, path in found:
            if path.suffix == ".partial":
                self.dropped.append((path, _INTERRUPTED))
                continue
            info = _inspect(path, index, self.meta)
            if info.attrs.get("complete") or include_incomplete:
                self.episodes.append(info)
            else:
                reason = (
                    f"recording stopped by {info.attrs.get('error')}; pass "
                    f"include_incomplete=True to use its {info.n_frames} frames"
                )
                self.dropped.append((path, reason))
        self._by_index = {e.index: e for e in self.episodes}
        unchecked = [e.path.name for e in self.episodes if not e.checked]
        if unchecked:
            warnings.warn(
                f"{self.root}: {len(unchecked)} episode(s) ({', '.join(unchecked[:3])}"
                f"{', ...' if len(unchecked) > 3 else ''}) were recorded without checksums "
                f"by an older visavoid; they read as before, but damaged bytes in them can "
                f"go unnoticed: re-record them to have them checked.",
                ChecksumWarning,
                stacklevel=2,
            )

    def __len__(self) -> int:
        return len(self.episodes)

    @property
    def episode_ids(self) -> list[int]:
        """The usable episodes' numbers, ascending; gaps where an episode was dropped."""
        return [e.index for e in self.episodes]

    def __iter__(self) -> Iterator[EpisodeReader]:
        """Each usable episode, opened in turn and closed when the loop moves on.

        Raises:
            DatasetError: an episode file can no longer be opened.
        """
        for info in self.episodes:
            with EpisodeReader(info, self.meta.features) as ep:
                yield ep

    def __repr__(self) -> str:
        return f"Dataset({str(self.root)!r}, episodes={len(self)}, dropped={len(self.dropped)})"

    def _info(self, index: int) -> EpisodeInfo:
        if index not in self._by_index:
            why = {
                int(m[1]): reason
                for path, reason in self.dropped
                if (m := EPISODE_RE.fullmatch(path.name))
            }
            dropped = f" (dropped: {why[index]})" if index in why else ""
            raise EpisodeNotFoundError(
                f"Episode {index} is not in {self.root}{dropped}; it has episodes "
                f"{_ranges(self.episode_ids)}. Episode numbers can have gaps: iterate the "
                f"dataset or `ds.episode_ids`, not range(len(ds))."
            )
        return self._by_index[index]

    def episode(self, index: int) -> EpisodeReader:
        """Open episode number `index` (as in `episode_ids`, `EpisodeInfo.index`) for reading.

        Raises:
            EpisodeNotFoundError: (an IndexError) no usable episode has that number; the
                message says why when it was dropped.
            DatasetError: the file can no longer be opened.
        """
        return EpisodeReader(self._info(index), self.meta.features)

    def split(
        self, val_fraction: float = 0.1, test_fraction: float = 0.1, *, seed: int = 0
    ) -> dict[str, list[int]]:
        """Split episode indices into train/val/test, by episode (never by frame).

        The episodes are shuffled with `seed`; val and test get `round(fraction * n)`
        episodes, at least one when their fraction is positive, as long as train keeps one.

        Returns:
            {"train": [...], "val": [...], "test": [...]}, sorted episode indices; each
            episode is in exactly one list and train is never empty.

        Raises:
            ValueError: a fraction outside [0, 1), fractions summing to 1 or more, or an
                empty dataset.
        """
        for name, f in (("val_fraction", val_fraction), ("test_fraction", test_fraction)):
            if not isinstance(f, (int, float)) or not 0 <= f < 1:
                raise ConfigError(f"{name} must be in [0, 1). Got {f!r} instead.")
        if val_fraction + test_fraction >= 1:
            raise ConfigError(
                f"Got {val_fraction} for val_fraction and {test_fraction} for test_fraction; "
                f"their sum must be below 1 to leave episodes for training."
            )
        n = len(self.episodes)
        if n == 0:
            raise ValueError(f"{self.root} has no episodes to split.")
        counts = [max(round(f * n), math.ceil(f)) for f in (val_fraction, test_fraction)]
        while sum(counts) > n - 1:
            counts[counts.index(max(counts))] -= 1
        order = np.random.default_rng(seed).permutation([e.index for e in self.episodes])
        n_val, n_test = counts
        parts = order[n_val + n_test :], order[:n_val], order[n_val : n_val + n_test]
        return {
            k: sorted(int(i) for i in p)
            for k, p in zip(("train", "val", "test"), parts, strict=True)
        }

    def iter_frames(
        self,
        episodes: Iterable[int] | None = None,
        fields: Iterable[str] | None = None,
        batch_size: int | None = None,
    ) -> Iterator[dict[str, Any]]:
        """Stream frames, reading `max(BLOCK_FRAMES, batch_size)` frames of a file at a time.

        Args:
            episodes: episode indices to read, in this order; None reads all.
            fields: field names to read; None reads all of `meta.features`.
            batch_size: None yields one dict per frame; otherwise dicts of stacked
                (batch_size, *shape) arrays, batches running across episode boundaries
                (the last one may be shorter).

        Returns:
            An iterator of dicts: field name -> array, plus "episode" and "frame": the
            frame's episode index and its position in the episode (ints, or (batch,) int64
            arrays when batched).

        Raises:
            UnknownNameError: a field is not in `meta.features`.
            EpisodeNotFoundError: (an IndexError) an episode number is not in the dataset.
            DatasetError: an episode file is damaged (raised when its frames are read).
            ValueError: `batch_size` is not a positive int.
        """
        infos = [self._info(i) for i in (self._by_index if episodes is None else episodes)]
        names = list(self.meta.features if fields is None else fields)
        for name in names:
            if name not in self.meta.features:
                raise did_you_mean("Field", name, self.meta.features)
        if batch_size is None:
            return _frames(_read_blocks(infos, names, BLOCK_FRAMES), names)
        if not isinstance(batch_size, int) or batch_size < 1:
            raise ConfigError(f"batch_size must be a positive int or None. Got {batch_size!r}.")
        return _batches(_read_blocks(infos, names, max(BLOCK_FRAMES, batch_size)), batch_size)


def _ranges(ids: list[int]) -> str:
    """Episode numbers for a message: up to 8 as they are, more with runs shortened.

    >>> _ranges([0, 1, 2, 5])
    '[0, 1, 2, 5]'
    >>> _ranges([0, 1, 2, 3, 4, 7, 9, 10, 11])
    '[0..4, 7, 9, 10, 11]'
    """
    if len(ids) <= 8:
        return str(ids)
    runs: list[list[int]] = []
    for i in ids:
        if runs and i == runs[-1][-1] + 1:
            runs[-1].append(i)
        else:
            runs.append([i])
    parts = [f"{r[0]}..{r[-1]}" if len(r) > 3 else ", ".join(map(str, r)) for r in runs]
    return "[" + ", ".join(parts) + "]"


def _read_blocks(
    infos: list[EpisodeInfo], names: list[str], block: int
) -> Iterator[dict[str, np.ndarray]]:
    """Yield {field: (<=block, *shape) array, "episode": ..., "frame": ...} slices in order."""
    for info in infos:
        with _reading(info.path):
            f = h5py.File(info.path, "r")
        with f:
            for start in range(0, info.n_frames, block):
                stop = min(start + block, info.n_frames)
                with _reading(info.path):
                    out = {k: f[k][start:stop] for k in names}
                out["episode"] = np.full(stop - start, info.index, np.int64)
                out["frame"] = np.arange(start, stop, dtype=np.int64)
                yield out


def _frames(blocks: Iterator[dict[str, np.ndarray]], names: list[str]) -> Iterator[dict]:
    for block in blocks:
        for j in range(len(block["frame"])):
            index = {"episode": int(block["episode"][j]), "frame": int(block["frame"][j])}
            yield {k: block[k][j] for k in names} | index


def _batches(blocks: Iterator[dict[str, np.ndarray]], batch_size: int) -> Iterator[dict]:
    carry: dict[str, np.ndarray] | None = None  # the < batch_size frames left of a block
    for block in blocks:
        if carry is not None:
            block = {k: np.concatenate([carry[k], v]) for k, v in block.items()}
        n = len(block["frame"])
        full = n - n % batch_size
        for start in range(0, full, batch_size):
            yield {k: v[start : start + batch_size] for k, v in block.items()}
        carry = {k: v[full:] for k, v in block.items()} if full < n else None
    if carry is not None:
        yield carry
