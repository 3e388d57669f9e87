"""Folders of real photos: blocked/free photos (the JetBot layout) or images with per-pixel
class labels (the CamVid layout), read into one `PhotoSet`.

Layouts (`LAYOUTS`):

- "blocked-free": `ROOT/blocked/` (an obstacle close ahead: label 1) and `ROOT/free/` (the
  way ahead is open: label 0), any image files, as the JetBot collision-avoidance example
  saves them (`read_photo_folder`).
- "labelled": a folder of RGB images and a folder of single-channel uint8 class-index PNGs
  of the same names (the CamVid layout: `val/` and `valannot/`), the class indices mapped to
  visavoid's `ObstacleClass` values as `visavoid train mrf --labelled` maps them: by
  `classes.json` beside the image folder if present, else the CamVid map
  (`read_labelled_folder`).

`read_photos` tells the two apart. Every non-hidden file of a photo folder is read as an
image (PIL, fully decoded); a file that does not decode (0 bytes, truncated, not an image,
an annotation that is missing or of another size) is put in `broken` with the reason and
skipped, never raised: published photo sets hold such files. Images keep their own sizes.

>>> import tempfile, cv2
>>> root = Path(tempfile.mkdtemp())
>>> for label in ("blocked", "free"):
...     (root / label).mkdir()
...     _ = cv2.imwrite(str(root / label / "a.png"), np.zeros((6, 8, 3), np.uint8))
>>> (root / "free" / "b.jpg").write_bytes(b"")
0
>>> photos = read_photos(root)
>>> photos.layout, photos.names, photos.labels.tolist(), photos.broken
('blocked-free', ['blocked/a.png', 'free/a.png'], [1, 0], [('free/b.jpg', 'empty file (0 bytes)')])
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from visavoid.errors import ConfigError, DatasetError, InputNotFoundError

LAYOUTS = ("blocked-free", "labelled")
#: the subfolders of the blocked/free layout and their labels
BLOCKED_FREE = {"blocked": 1, "free": 0}
#: the label of an image that has per-pixel labels instead of a blocked/free one
NO_LABEL = -1
#: the suffix of the label folder beside an image folder in the CamVid layout (`val/`,
#: `valannot/`)
ANNOT_SUFFIX = "annot"

_BLOCKED_FREE_HELP = (
    "the blocked/free layout is ROOT/blocked/ and ROOT/free/ holding the photos (the "
    "JetBot collision-avoidance set); the labelled layout is a folder of images with "
    "--labels, a folder of class-index PNGs of the same names (CamVid: val/ and valannot/)"
)


@dataclass(frozen=True)
class PhotoSet:
    """Photos read from a folder, with what could not be read.

    Attributes:
        images: per photo, (H, W, 3) uint8 RGB; sizes may differ.
        labels: (N,) int8: 1 blocked, 0 free ("blocked-free"); `NO_LABEL` for every image
            of the "labelled" layout, whose labels are `pixel_labels`.
        names: per photo, its path relative to the folder read ("blocked/x.jpg", "x.png").
        broken: (file, reason) of every file skipped, in the order met.
        layout: one of `LAYOUTS`.
        pixel_labels: "labelled" only: per image, (H, W) uint8 `ObstacleClass` values (0
            free space); None for "blocked-free".

    >>> s = PhotoSet([np.zeros((2, 2, 3), np.uint8)], np.array([1], np.int8), ["b/x.png"], [],
    ...              "blocked-free")
    >>> len(s), s.counts()
    (1, {'photos': 1, 'blocked': 1, 'free': 0, 'broken': 0})
    """

    images: list[np.ndarray]
    labels: np.ndarray
    names: list[str]
    broken: list[tuple[str, str]]
    layout: str
    pixel_labels: list[np.ndarray] | None = None

    def __post_init__(self) -> None:
        if self.layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {LAYOUTS}. Got {self.layout!r}.")
        if not len(self.images) == len(self.labels) == len(self.names):
            raise ValueError(
                f"PhotoSet needs one label and one name per image; got {len(self.images)} "
                f"images, {len(self.labels)} labels and {len(self.names)} names."
            )

    def __len__(self) -> int:
        return len(self.images)

    def subset(self, indices) -> PhotoSet:
        """The photos at `indices`, in that order (the broken files listed as before)."""
        pick = [int(i) for i in indices]

        def take(values):
            return None if values is None else [values[i] for i in pick]

        return PhotoSet(take(self.images), np.asarray(self.labels)[pick], take(self.names),
                        list(self.broken), self.layout, take(self.pixel_labels))  # fmt: skip

    def counts(self) -> dict[str, int]:
        """{"photos": read, "blocked", "free" (0 for the labelled layout), "broken"}."""
        labels = np.asarray(self.labels)
        return {
            "photos": len(self),
            "blocked": int((labels == 1).sum()),
            "free": int((labels == 0).sum()),
            "broken": len(self.broken),
        }


def decode_image(path: Path) -> np.ndarray:
    """The (H, W, 3) uint8 RGB image in `path`, fully decoded (so a truncated file fails).

    Raises:
        OSError: the file is empty, truncated or not an image PIL can read; the message says
            which.
    """
    from PIL import Image

    if path.stat().st_size == 0:
        raise OSError("empty file (0 bytes)")
    try:
        with Image.open(path) as im:
            im.load()
            return np.asarray(im.convert("RGB"))
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as e:
        raise OSError(_reason(e)) from None


def _reason(e: Exception) -> str:
    """A decoding error as a short reason, without the file's path."""
    text = str(e)
    if "cannot identify image file" in text:
        return "not an image (PIL cannot identify it)"
    if "truncated" in text.lower():
        return f"truncated ({text})"
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


def _files(folder: Path) -> list[Path]:
    """The non-hidden files of `folder`, by name."""
    return sorted(p for p in folder.iterdir() if p.is_file() and not p.name.startswith("."))


def _check_folder(path: Path, flag: str) -> Path:
    path = Path(path)
    if not path.exists():
        raise InputNotFoundError(f"{flag} {path} not found; {_BLOCKED_FREE_HELP}.")
    if not path.is_dir():
        raise DatasetError(f"{flag} {path} is a file, not a folder; {_BLOCKED_FREE_HELP}.")
    return path


def read_photo_folder(path) -> PhotoSet:
    """The photos of `path/blocked/` (label 1) and `path/free/` (label 0), each folder in
    file-name order, blocked first.

    Raises:
        InputNotFoundError: `path` is missing.
        DatasetError: `path` is a file, or lacks `blocked/` or `free/` (the message names the
            layout expected).
    """
    root = _check_folder(path, "The photo folder")
    missing = [name for name in BLOCKED_FREE if not (root / name).is_dir()]
    if missing:
        raise DatasetError(
            f"{root} has no {' or '.join(m + '/' for m in missing)} folder; {_BLOCKED_FREE_HELP}."
        )
    images, labels, names, broken = [], [], [], []
    for sub, label in BLOCKED_FREE.items():
        for file in _files(root / sub):
            name = f"{sub}/{file.name}"
            try:
                images.append(decode_image(file))
            except OSError as e:
                broken.append((name, str(e)))
                continue
            labels.append(label)
            names.append(name)
    return PhotoSet(images, np.array(labels, np.int8), names, broken, "blocked-free")


def read_labelled_folder(images_dir, labels_dir=None, *, class_map=None) -> PhotoSet:
    """The images of `images_dir` with the per-pixel class labels of `labels_dir`.

    Each image's label is the PNG of the same name (or the same stem with `.png`) in
    `labels_dir`: single-channel uint8 class indices of the image's size, mapped to
    `ObstacleClass` values by `class_map`. An image whose label is missing, unreadable, of
    another size or holds an index the class map does not know is put in `broken`.

    Args:
        images_dir: the image folder (e.g. `camvid-160x120/val`).
        labels_dir: the label folder; None for `images_dir`'s sibling `<name>annot`
            (`valannot`).
        class_map: as for `visavoid.mrf.images.load_labelled_folder`: a `ClassMap`, a
            `classes.json` object or path, or None for `classes.json` beside `images_dir`
            if present, else the CamVid map.

    Raises:
        InputNotFoundError: a folder is missing.
        DatasetError: a folder is a file, or the class map is bad.
    """
    from visavoid.mrf.images import _resolve_class_map

    images_root = _check_folder(images_dir, "The image folder")
    if labels_dir is None:
        labels_dir = images_root.with_name(images_root.name + ANNOT_SUFFIX)
    labels_root = _check_folder(labels_dir, "The label folder")
    lut = _resolve_class_map(images_root.parent, class_map).lut()
    images, names, pixel_labels, broken = [], [], [], []
    for file in _files(images_root):
        label = labels_root / file.name
        if not label.is_file():
            label = labels_root / (file.stem + ".png")
        try:
            image = decode_image(file)
            if not label.is_file():
                raise OSError(f"no label file {file.name} or {file.stem}.png in {labels_root}")
            mapped = _read_label(label, image.shape[:2], lut)
        except OSError as e:
            broken.append((file.name, str(e)))
            continue
        images.append(image)
        names.append(file.name)
        pixel_labels.append(mapped)
    labels = np.full(len(images), NO_LABEL, np.int8)
    return PhotoSet(images, labels, names, broken, "labelled", pixel_labels)


def _read_label(path: Path, shape: tuple[int, int], lut: np.ndarray) -> np.ndarray:
    """The (H, W) `ObstacleClass` values of a class-index PNG of an image of `shape`.

    Raises:
        OSError: it does not decode, is not single-channel uint8, is of another size or
            holds an index `lut` does not know; the message says which.
    """
    from PIL import Image

    try:
        with Image.open(path) as im:
            im.load()
            index = np.asarray(im)
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as e:
        raise OSError(f"label {path.name}: {_reason(e)}") from None
    if index.ndim != 2 or index.dtype != np.uint8:
        raise OSError(
            f"label {path.name} is {index.dtype} of shape {index.shape}, not single-channel "
            "uint8 class indices"
        )
    if index.shape != tuple(shape):
        raise OSError(
            f"label {path.name} is {index.shape[1]}x{index.shape[0]} px, its image "
            f"{shape[1]}x{shape[0]} px"
        )
    mapped = lut[index]
    if (mapped == 255).any():
        raise OSError(
            f"label {path.name} holds class index {int(index[mapped == 255][0])}, which the "
            "class map does not know"
        )
    return mapped


def choose_photos(labels, n: int, seed: int = 0) -> np.ndarray:
    """Indices of `n` photos to fine-tune on, as balanced as the labels allow (`n // 2`
    blocked, the rest free, or fewer of the rarer label when it runs out), drawn by `seed`;
    sorted.

    Raises:
        ConfigError: `n` below 2 or above the photos there are, or a label missing.

    >>> choose_photos([1, 1, 0, 0, 0, 0], 4, seed=0).tolist()
    [0, 1, 2, 4]
    """
    labels = np.asarray(labels)
    blocked, free = np.flatnonzero(labels == 1), np.flatnonzero(labels == 0)
    if not 2 <= n <= len(blocked) + len(free):
        raise ConfigError(
            f"--photo-count must be in 2..{len(blocked) + len(free)} (the labelled photos "
            f"read). Got {n}."
        )
    if not len(blocked) or not len(free):
        raise ConfigError(
            "Fine-tuning on photos needs blocked and free ones; the folder has "
            f"{len(blocked)} blocked and {len(free)} free."
        )
    rng = np.random.default_rng(seed)
    n_blocked = min(len(blocked), max(1, n // 2), n - 1)
    n_free = min(len(free), n - n_blocked)
    n_blocked = n - n_free
    picked = np.concatenate([rng.permutation(blocked)[:n_blocked], rng.permutation(free)[:n_free]])
    return np.sort(picked)


def read_photos(path, labels_dir=None, *, class_map=None) -> PhotoSet:
    """Read `path` in whichever layout it has: with `labels_dir`, or when `path` has a
    sibling `<name>annot/` folder, the labelled layout (`read_labelled_folder`); with
    `blocked/` and `free/` inside it, the blocked/free layout (`read_photo_folder`).

    Raises:
        InputNotFoundError: a folder is missing.
        DatasetError: `path` has neither layout (the message says what each looks like).
    """
    root = _check_folder(path, "The photo folder")
    sibling = root.with_name(root.name + ANNOT_SUFFIX)
    if labels_dir is not None or sibling.is_dir():
        return read_labelled_folder(root, labels_dir, class_map=class_map)
    if any((root / name).is_dir() for name in BLOCKED_FREE):
        return read_photo_folder(root)
    splits = sorted(
        p.name for p in root.iterdir() if p.is_dir() and (root / (p.name + ANNOT_SUFFIX)).is_dir()
    )
    hint = (
        f" {root} looks like a labelled data set's root: name one split, e.g. {root / splits[0]}."
        if splits
        else ""
    )
    raise DatasetError(f"{root} has neither layout: {_BLOCKED_FREE_HELP}.{hint}")


__all__ = [
    "BLOCKED_FREE",
    "LAYOUTS",
    "NO_LABEL",
    "PhotoSet",
    "choose_photos",
    "decode_image",
    "read_labelled_folder",
    "read_photo_folder",
    "read_photos",
]
