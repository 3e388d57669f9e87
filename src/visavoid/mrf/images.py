"""Images with per-pixel obstacle-class labels: rendered from the outdoor worlds, or loaded.

Two sources, one result type (`LabelledImages`: (N, H, W, 3) uint8 RGB images and (N, H, W)
uint8 per-pixel `ObstacleClass` labels):

- `render_labelled_images(n, worlds, seed)`: the aerial robot's camera at random free hover
  poses in the outdoor worlds (the MRF paper's data set: 120 images of trees, buildings,
  poles and fences taken by its aerial robot 2-10 m from them). Each world instance (a world
  seed drawn from `seed`) gives up to `per_world` images. A pose faces a random obstacle
  (horizontal distance 2-10 m to its outline), has at least `distance_m[0]` of horizontal
  clearance from every obstacle, looks at the obstacle's nearest point with a random yaw
  offset of up to a quarter of the field of view, and is kept only when at least
  `min_obstacle_fraction` of the image shows obstacles. Altitude is drawn per world instance
  in `altitude_m`. The same arguments give the same images, byte for byte.
- `load_labelled_folder(root, split)`: a folder in the CamVid layout (`root/train/*.png`,
  `root/trainannot/*.png` of the same names holding one uint8 class index per pixel, the same
  for `val`), with a class map from the data set's class indices to visavoid's obstacle
  classes. Without one given, `root/classes.json` is read if present, else the CamVid map
  (Tree 5, Building 1, Pole 2, Fence 7; every other class is free space).

`LabelledImages.write_folder(root, split)` writes the CamVid layout plus `classes.json`, so
rendered images can be loaded back (or shared) like the real data. `train_val_split` is the
seeded 80/20 split of the paper, by image. `instance_split` splits three ways (train,
validation, test) by the world instance an image comes from (`world_instance`; for a loaded
folder, blocks of consecutive files, `file_blocks`), so that no instance's renders are on
two sides: renders of one instance share the layout, the obstacles and the light, and an
image split lets the test images be near-copies of training images.

`classes.json`: ``{"format": "visavoid.class_map", "format_version": 1, "classes": [names by
index], "obstacles": {"tree": [indices], "building": [...], ...}}``; indices not listed
under "obstacles" are free space, indices past the class list are errors.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from visavoid._validation import check_range
from visavoid.errors import ConfigError, DatasetError
from visavoid.sim.worlds.base import ObstacleClass, points_segments_distance

CLASS_MAP_FORMAT = "visavoid.class_map"
CLASS_MAP_VERSION = 1
CLASS_MAP_FILE = "classes.json"
SPLITS = ("train", "val")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")
OUTDOOR_CLASSES = (
    ObstacleClass.TREE,
    ObstacleClass.BUILDING,
    ObstacleClass.POLE,
    ObstacleClass.FENCE,
)
CAMVID_CLASSES = (
    "Sky",
    "Building",
    "Pole",
    "Road",
    "Pavement",
    "Tree",
    "SignSymbol",
    "Fence",
    "Car",
    "Pedestrian",
    "Bicyclist",
    "Unlabelled",
)


# ---------------------------------------------------------------------- class maps
@dataclass(frozen=True)
class ClassMap:
    """How a data set's class indices map to visavoid's `ObstacleClass` values.

    Attributes:
        classes: the data set's class names by index; indices 0..len-1 are known.
        obstacles: visavoid class name ("tree", "building", "pole", "fence", ...) -> the
            data set's indices of that class. Known indices not listed are free space.

    >>> CAMVID_CLASS_MAP.lut()[[0, 1, 2, 5, 7, 11, 12]].tolist()
    [0, 4, 2, 1, 3, 0, 255]
    """

    classes: tuple[str, ...]
    obstacles: Mapping[str, tuple[int, ...]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.classes or len(self.classes) > 255:
            raise ConfigError(
                f"A class map needs 1-255 class names, one per index; got {len(self.classes)}."
            )
        seen: dict[int, str] = {}
        for name, indices in self.obstacles.items():
            try:
                ObstacleClass[name.upper()]
            except KeyError:
                choices = ", ".join(c.name.lower() for c in ObstacleClass if c)
                raise ConfigError(
                    f"Class map: unknown visavoid class {name!r}; choose from {choices}."
                ) from None
            for i in indices:
                if not (isinstance(i, int) and 0 <= i < len(self.classes)):
                    raise ConfigError(
                        f"Class map: {name!r} lists index {i!r}, but the map knows indices "
                        f"0-{len(self.classes) - 1} only."
                    )
                if i in seen:
                    raise ConfigError(
                        f"Class map: index {i} is listed for both {seen[i]!r} and {name!r}."
                    )
                seen[i] = name

    def lut(self) -> np.ndarray:
        """(256,) uint8: data set index -> `ObstacleClass` value, 255 for unknown indices."""
        lut = np.full(256, 255, np.uint8)
        lut[: len(self.classes)] = ObstacleClass.NONE
        for name, indices in self.obstacles.items():
            lut[list(indices)] = ObstacleClass[name.upper()]
        return lut

    def to_json(self) -> dict:
        """The `classes.json` object."""
        return {
            "format": CLASS_MAP_FORMAT,
            "format_version": CLASS_MAP_VERSION,
            "classes": list(self.classes),
            "obstacles": {k: list(v) for k, v in self.obstacles.items()},
        }

    @classmethod
    def from_json(cls, obj, *, source: str = "class map") -> ClassMap:
        """Read a `classes.json` object; `source` names it in errors (DatasetError)."""
        fix = f"Fix {source}: it must look like {json.dumps(CAMVID_CLASS_MAP.to_json())[:120]}..."
        if not isinstance(obj, dict) or obj.get("format") != CLASS_MAP_FORMAT:
            raise DatasetError(
                f"{source} is not a visavoid class map (format {CLASS_MAP_FORMAT!r}). {fix}"
            )
        if obj.get("format_version") != CLASS_MAP_VERSION:
            raise DatasetError(
                f"{source} has format_version {obj.get('format_version')!r}; this visavoid "
                f"reads version {CLASS_MAP_VERSION}. {fix}"
            )
        classes, obstacles = obj.get("classes"), obj.get("obstacles", {})
        if not (isinstance(classes, list) and all(isinstance(c, str) for c in classes)):
            raise DatasetError(f"{source}: 'classes' must be a list of names. {fix}")
        if not (
            isinstance(obstacles, dict) and all(isinstance(v, list) for v in obstacles.values())
        ):
            raise DatasetError(f"{source}: 'obstacles' must map class names to lists. {fix}")
        try:
            return cls(tuple(classes), {k: tuple(v) for k, v in obstacles.items()})
        except ValueError as e:
            raise DatasetError(f"{source}: {e}") from None


CAMVID_CLASS_MAP = ClassMap(
    CAMVID_CLASSES, {"tree": (5,), "building": (1,), "pole": (2,), "fence": (7,)}
)
VISAVOID_CLASS_MAP = ClassMap(
    tuple(c.name.lower() for c in ObstacleClass),
    {c.name.lower(): (int(c),) for c in ObstacleClass if c},
)


# ------------------------------------------------------------------- the data type
@dataclass(frozen=True)
class LabelledImages:
    """Images with per-pixel obstacle-class labels.

    Attributes:
        images: (N, H, W, 3) uint8 RGB.
        labels: (N, H, W) uint8 `ObstacleClass` values (0 = free space).
        names: (N,) file names (loaded) or "<world>-<world seed>-<index>.png" (rendered:
            `make_world(world, world_seed)` rebuilds the world an image was taken in).
        groups: (N,) what each image shows: its world's name (rendered) or its split
            (loaded); use it to split or report per group.
        poses: (N, 4) float64 camera `(x_m, y_m, altitude_m, yaw_rad)` (rendered), or None.

    >>> data = LabelledImages(np.zeros((3, 8, 8, 3), np.uint8), np.zeros((3, 8, 8), np.uint8),
    ...                       ("a.png", "b.png", "c.png"), ("trees", "poles", "trees"))
    >>> part = data.subset([2, 0])
    >>> len(part), part.names, part.groups
    (2, ('c.png', 'a.png'), ('trees', 'trees'))
    """

    images: np.ndarray
    labels: np.ndarray
    names: tuple[str, ...]
    groups: tuple[str, ...]
    poses: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.images)

    def subset(self, indices) -> LabelledImages:
        """The images at `indices`, in that order."""
        idx = np.asarray(indices, dtype=np.int64)
        return LabelledImages(
            self.images[idx],
            self.labels[idx],
            tuple(self.names[i] for i in idx),
            tuple(self.groups[i] for i in idx),
            None if self.poses is None else self.poses[idx],
        )

    def write_folder(self, root, split: str = "train") -> Path:
        """Write `root/<split>/`, `root/<split>annot/` (PNG, same names) and `classes.json`.

        Labels are written as `ObstacleClass` values with `VISAVOID_CLASS_MAP`, so
        `load_labelled_folder(root, split)` reads back the same arrays.

        Returns:
            `root`.
        """
        _check_split(split)
        root = Path(root)
        img_dir, ann_dir = root / split, root / f"{split}annot"
        img_dir.mkdir(parents=True, exist_ok=True)
        ann_dir.mkdir(parents=True, exist_ok=True)
        for name, image, label in zip(self.names, self.images, self.labels, strict=True):
            stem = Path(name).stem + ".png"
            cv2.imwrite(str(img_dir / stem), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
            cv2.imwrite(str(ann_dir / stem), label)
        (root / CLASS_MAP_FILE).write_text(json.dumps(VISAVOID_CLASS_MAP.to_json(), indent=1))
        return root


def world_instance(name: str) -> str:
    """The world instance, "<world>-<world seed>", that a rendered image was taken in.

    `render_labelled_images` names its images "<world>-<world seed>-<index>.png"; the
    renders of one instance share its layout, so they belong on one side of a split.

    Raises:
        ValueError: `name` is not in that form (a loaded file: use `file_blocks`).

    >>> world_instance("trees-1826701615-0009.png")
    'trees-1826701615'
    """
    parts = Path(name).stem.rsplit("-", 2)
    if len(parts) != 3 or not (parts[0] and parts[1].isdigit() and parts[2].isdigit()):
        raise ValueError(
            f"{name!r} is not the name of a rendered image (<world>-<world seed>-<index>.png), "
            "so its world instance is unknown; group loaded files with file_blocks(names)."
        )
    return f"{parts[0]}-{parts[1]}"


def file_blocks(names: Sequence[str], size: int = 8) -> tuple[str, ...]:
    """Groups of `size` consecutive files in file-name order, for splitting a loaded folder.

    A labelled folder says nothing of where its images were taken, but neighbouring names
    are usually neighbouring frames of one video (CamVid: `0016E5_08010.png`, one second
    apart), as alike as the renders of one world instance; blocks keep them together.

    Returns:
        (N,) block names, "block-<k>", in the order of `names`.

    >>> file_blocks(["b.png", "a.png", "c.png"], size=2)
    ('block-0', 'block-0', 'block-1')
    """
    check_range("file_blocks", "size", size, 1, kind=int)
    rank = np.empty(len(names), dtype=np.int64)
    rank[np.argsort(np.asarray(names, dtype=object), kind="stable")] = np.arange(len(names))
    return tuple(f"block-{r // size}" for r in rank)


def instance_split(
    instances: Sequence[str],
    *,
    val_fraction: float = 0.2,
    test_fraction: float = 0.2,
    seed: int = 0,
    strata: Sequence[str] | None = None,
):
    """Seeded three-way split by instance: all items of an instance go to one part.

    Within each stratum (e.g. each world; all items when None) the instances are shuffled
    with `seed` and `round(fraction * m)` of its m instances go to validation and to test,
    at least one each when the stratum has three or more instances (so every world is in
    every part), train always keeping at least one. The fractions count instances, not
    images: an instance given up early holds fewer renders.

    Args:
        instances: (N,) the instance of each item (`world_instance` of its name).
        val_fraction, test_fraction: shares of the instances, each in [0, 1), summing to
            less than 1.
        seed: the shuffle; the same seed and items give the same split.
        strata: (N,) the stratum of each item (constant over an instance), or None.

    Returns:
        (train, val, test): sorted int64 item indices; each item in exactly one.

    Raises:
        ConfigError: a fraction outside [0, 1) or fractions summing to 1 or more.
        ValueError: `strata` of another length, or an instance in two strata.

    >>> inst = ["a", "a", "b", "c", "c", "d", "e"]
    >>> train, val, test = instance_split(inst, seed=0)
    >>> len(train) + len(val) + len(test), len(val) > 0 and len(test) > 0
    (7, True)
    >>> {inst[i] for i in val} & {inst[i] for i in train}
    set()
    """
    for name, f in (("val_fraction", val_fraction), ("test_fraction", test_fraction)):
        check_range("instance_split", name, f, 0.0, 1.0)
    if val_fraction + test_fraction >= 1:
        raise ConfigError(
            f"Got {val_fraction} for val_fraction and {test_fraction} for test_fraction; "
            "their sum must be below 1 to leave instances for training."
        )
    instances = [str(i) for i in instances]
    strata = [""] * len(instances) if strata is None else [str(s) for s in strata]
    if len(strata) != len(instances):
        raise ValueError(
            f"strata has {len(strata)} labels for {len(instances)} items; give one per item."
        )
    stratum_of: dict[str, str] = {}
    for inst, stratum in zip(instances, strata, strict=True):
        if stratum_of.setdefault(inst, stratum) != stratum:
            raise ValueError(
                f"Instance {inst!r} is in strata {stratum_of[inst]!r} and {stratum!r}; an "
                "instance must lie in one stratum."
            )
    rng = np.random.default_rng(seed)
    part_of: dict[str, int] = {}  # instance -> 0 train, 1 validation, 2 test
    for stratum in dict.fromkeys(strata):
        members = [i for i, s in stratum_of.items() if s == stratum]
        m = len(members)
        counts = [math.floor(f * m + 0.5) for f in (val_fraction, test_fraction)]
        if m >= 3:
            counts = [
                max(k, 1 if f > 0 else 0)
                for k, f in zip(counts, (val_fraction, test_fraction), strict=True)
            ]
        while sum(counts) > m - 1 and sum(counts) > 0:
            counts[counts.index(max(counts))] -= 1
        order = rng.permutation(m)
        for rank, j in enumerate(order):
            part_of[members[j]] = 1 if rank < counts[0] else 2 if rank < sum(counts) else 0
    part = np.array([part_of[i] for i in instances], dtype=np.int64)
    return tuple(np.flatnonzero(part == k).astype(np.int64) for k in range(3))


def train_val_split(n: int, *, val_fraction: float = 0.2, seed: int = 0, groups=None):
    """Seeded split of `n` items into train and validation indices (the paper's 80/20).

    With `groups` (one label per item) each group is split on its own, so every group with
    at least two items has one in each part.

    Returns:
        (train (n_train,) int64 sorted, val (n_val,) int64 sorted).

    >>> train, val = train_val_split(10, seed=0)
    >>> len(train), len(val), sorted([*train, *val]) == list(range(10))
    (8, 2, True)
    """
    check_range("train_val_split", "n", n, 1, kind=int)
    check_range("train_val_split", "val_fraction", val_fraction, 0.0, 1.0, low_open=True)
    rng = np.random.default_rng(seed)
    if groups is None:
        groups = [0] * n
    groups = list(groups)
    if len(groups) != n:
        raise ValueError(f"groups has {len(groups)} labels for {n} items; give one per item.")
    val = []
    for g in dict.fromkeys(groups):
        members = np.flatnonzero([x == g for x in groups])
        k = round(val_fraction * len(members))
        if len(members) >= 2:
            k = min(max(k, 1), len(members) - 1)
        val.extend(rng.permutation(members)[:k].tolist())
    val_idx = np.array(sorted(val), dtype=np.int64)
    train_idx = np.setdiff1d(np.arange(n), val_idx)
    return train_idx, val_idx


# ------------------------------------------------------------------------ rendering
def render_labelled_images(
    n: int,
    worlds: Sequence[str] = ("trees", "poles", "fences", "buildings"),
    *,
    seed: int = 0,
    size: tuple[int, int] = (96, 128),
    per_world: int = 8,
    distance_m: tuple[float, float] = (2.0, 10.0),
    altitude_m: tuple[float, float] = (1.0, 2.5),
    min_obstacle_fraction: float = 0.01,
    randomize: bool = False,
    max_tries: int = 200,
) -> LabelledImages:
    """Render `n` labelled images with the aerial robot in outdoor worlds.

    Images are shared out over `worlds` in turn (image i's world is `worlds[i % len]`) and
    returned grouped by world, in the order of `worlds`.

    Args:
        n: images to render.
        worlds: outdoor world names (`visavoid.sim.worlds.world_names("outdoor")`).
        seed: seeds the world seeds, altitudes and poses; the same seed, the same images.
            A world seed drawn in the benchmark's reserved test range
            (`evaluation.protocol.TEST_SEEDS`) is drawn again.
        size: (height_px, width_px) of the camera image.
        per_world: images per world instance; more instances give more variety.
        distance_m: (min, max) horizontal distance to the obstacle faced, m; min is also the
            clearance from every obstacle.
        altitude_m: (min, max) hover altitude, m, drawn per world instance.
        min_obstacle_fraction: an image is kept only when at least this share of its
            pixels shows obstacles (of `OUTDOOR_CLASSES`).
        randomize: the worlds' domain randomisation (textures, colours, light).
        max_tries: poses tried per image before the world instance is given up.

    Returns:
        `LabelledImages` with world names as `groups` and camera poses.

    Raises:
        ValueError: bad arguments, or a world that is not outdoor.
    """
    from visavoid.evaluation.protocol import TEST_SEEDS as reserved
    from visavoid.robot.specs import AerialConfig
    from visavoid.sim.aerial_robot import AerialSimRobot
    from visavoid.sim.worlds import make_world, registry

    check_range("render_labelled_images", "n", n, 0, kind=int)
    check_range("render_labelled_images", "per_world", per_world, 1, kind=int)
    if isinstance(worlds, str):
        worlds = (worlds,)
    reg = registry()
    for name in worlds:
        if name not in reg or reg[name].kind != "outdoor":
            outdoor = [k for k, e in reg.items() if e.kind == "outdoor"]
            raise ConfigError(
                f"render_labelled_images needs outdoor worlds (the aerial robot's); got "
                f"{name!r}. Choose from {outdoor}."
            )
    if not worlds:
        raise ConfigError("render_labelled_images needs at least one world name.")
    h_px, w_px = size
    d_min, d_max = distance_m
    if not 0 < d_min <= d_max:
        raise ConfigError(f"distance_m must be (min, max) with 0 < min <= max; got {distance_m}.")
    if not 0 < altitude_m[0] <= altitude_m[1]:
        raise ConfigError(f"altitude_m must be (min, max) with 0 < min <= max; got {altitude_m}.")
    base = AerialConfig()
    camera = dataclasses.replace(base.camera, width_px=int(w_px), height_px=int(h_px))
    half_fov = math.radians(camera.hfov_deg) / 2
    rng = np.random.default_rng(seed)
    counts = [n // len(worlds) + (i < n % len(worlds)) for i in range(len(worlds))]
    images, labels, names, groups, poses = [], [], [], [], []
    for name, count in zip(worlds, counts, strict=True):
        made = 0
        while made < count:
            world_seed = int(rng.integers(2**31))
            while world_seed in reserved:  # never render the benchmark's test worlds
                world_seed = int(rng.integers(2**31))
            world = make_world(name, world_seed, randomize=randomize)
            altitude = float(rng.uniform(*altitude_m))
            config = dataclasses.replace(
                base, camera=camera, start_altitude_m=max(altitude, base.radius_m + 0.05)
            )
            targets = [ob for ob in world.obstacles if ob.klass in OUTDOOR_CLASSES]
            outlines = [ob.footprint() for ob in targets]
            with AerialSimRobot(world, config, seed=0, start=world.starts[0]) as robot:
                for _ in range(min(per_world, count - made)):
                    shot = _shoot(
                        robot,
                        world,
                        targets,
                        outlines,
                        rng,
                        config,
                        half_fov,
                        (d_min, d_max),
                        min_obstacle_fraction,
                        max_tries,
                    )
                    if shot is None:
                        break  # this instance has no more good poses: take a new one
                    image, label, pose = shot
                    images.append(image)
                    labels.append(label)
                    names.append(f"{name}-{world_seed}-{made:04d}.png")
                    groups.append(name)
                    poses.append(pose)
                    made += 1
    shape = (0, h_px, w_px)
    return LabelledImages(
        np.stack(images) if images else np.zeros((*shape, 3), np.uint8),
        np.stack(labels) if labels else np.zeros(shape, np.uint8),
        tuple(names),
        tuple(groups),
        np.array(poses, dtype=np.float64).reshape(-1, 4),
    )


def _shoot(robot, world, targets, outlines, rng, config, half_fov, dist, min_frac, tries):
    """One accepted image at a random pose, or None after `tries` rejected poses."""
    d_min, d_max = dist
    xmin, ymin, xmax, ymax = world.bounds_m
    margin = d_min
    obstacle_values = np.array([int(c) for c in OUTDOOR_CLASSES])
    for _ in range(tries):
        k = int(rng.integers(len(targets)))
        poly = outlines[k]
        centre = poly.mean(axis=0)
        reach = float(np.linalg.norm(poly - centre, axis=1).max())
        a = rng.uniform(-math.pi, math.pi)
        p = centre + rng.uniform(0.0, reach + d_max) * np.array([math.cos(a), math.sin(a)])
        if not (xmin + margin < p[0] < xmax - margin and ymin + margin < p[1] < ymax - margin):
            continue
        seg = points_segments_distance(p[None], poly, np.roll(poly, -1, axis=0))[0]
        if not d_min <= seg.min() <= d_max:
            continue
        if world.clearance_m(float(p[0]), float(p[1])) < d_min:
            continue
        e = int(np.argmin(seg))  # look at the nearest point of the outline
        a0, a1 = poly[e], np.roll(poly, -1, axis=0)[e]
        t = np.clip(np.dot(p - a0, a1 - a0) / max(np.dot(a1 - a0, a1 - a0), 1e-12), 0.0, 1.0)
        aim = a0 + t * (a1 - a0)
        yaw = math.atan2(aim[1] - p[1], aim[0] - p[0]) + rng.uniform(-0.5, 0.5) * half_fov
        obs = robot.reset(start=(float(p[0]), float(p[1]), yaw))
        label = obs.truth.labels[config.camera.name]
        if np.isin(label, obstacle_values).mean() < min_frac:
            continue
        image = obs.images[config.camera.name]
        return image.copy(), label.copy(), (float(p[0]), float(p[1]), obs.truth.altitude_m, yaw)
    return None


# -------------------------------------------------------------------------- loading
def load_class_map(path) -> ClassMap:
    """Read a `classes.json` file (DatasetError naming the file when it is bad)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path} not found: give the class map file of the data set.")
    try:
        obj = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as e:
        raise DatasetError(f"{path} is not valid JSON ({e}); fix or rewrite the file.") from None
    return ClassMap.from_json(obj, source=str(path))


def _check_split(split) -> None:
    if split not in SPLITS:
        raise ConfigError(f"split must be one of {SPLITS}. Got {split!r} instead.")


def _resolve_class_map(root: Path, class_map) -> ClassMap:
    if isinstance(class_map, ClassMap):
        return class_map
    if isinstance(class_map, dict):
        return ClassMap.from_json(class_map, source="the class_map argument")
    if class_map is not None:
        return load_class_map(class_map)
    own = root / CLASS_MAP_FILE
    return load_class_map(own) if own.exists() else CAMVID_CLASS_MAP


def load_labelled_folder(root, split: str = "train", *, class_map=None) -> LabelledImages:
    """Load a folder in the CamVid layout, mapping its classes to visavoid's obstacle classes.

    Layout: `root/<split>/` holds RGB images (PNG, JPEG or BMP) and `root/<split>annot/` one
    single-channel uint8 class-index PNG per image, of the same name (or the same stem with
    `.png`). All images of a split share one size.

    Args:
        root: the data set folder (e.g. `../shared/data/camvid-160x120`).
        split: "train" or "val".
        class_map: a `ClassMap`, a `classes.json` object or path, or None: `root/classes.json`
            if present, else `CAMVID_CLASS_MAP`.

    Returns:
        `LabelledImages` with labels as `ObstacleClass` values, file names as `names` and
        the split as `groups`, in file-name order.

    Raises:
        DatasetError: a folder, image or annotation is missing, unreadable, of the wrong
            shape or size, or holds a class index the class map does not know; the message
            names the file and the fix.
        ValueError: `split` is not "train" or "val".
    """
    _check_split(split)
    root = Path(root)
    img_dir, ann_dir = root / split, root / f"{split}annot"
    layout = (
        f"expected {root}/{split}/ with RGB images and {root}/{split}annot/ with one class-index "
        "PNG of the same name per image (the CamVid layout)"
    )
    for folder in (img_dir, ann_dir):
        if not folder.is_dir():
            raise DatasetError(f"{folder} is not a folder: {layout}.")
    cmap = _resolve_class_map(root, class_map)
    lut = cmap.lut()
    files = sorted(p for p in img_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise DatasetError(f"{img_dir} holds no images ({'/'.join(IMAGE_SUFFIXES)}): {layout}.")
    images, labels, first = [], [], None
    for path in files:
        ann = ann_dir / path.name
        if not ann.is_file() and (ann_dir / (path.stem + ".png")).is_file():
            ann = ann_dir / (path.stem + ".png")
        if not ann.is_file():
            raise DatasetError(
                f"{ann} not found: every image in {img_dir} needs a class-index PNG of the same "
                f"name in {ann_dir}; add it, or remove {path.name}."
            )
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise DatasetError(f"{path} could not be read as an image; replace or remove it.")
        image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
        index = cv2.imread(str(ann), cv2.IMREAD_UNCHANGED)
        if index is None:
            raise DatasetError(f"{ann} could not be read as an image; replace or remove it.")
        if index.ndim != 2 or index.dtype != np.uint8:
            raise DatasetError(
                f"{ann} has shape {index.shape} and dtype {index.dtype}; annotations must be "
                "single-channel uint8 PNGs holding one class index per pixel. Convert colour-"
                "coded masks to class indices first."
            )
        if index.shape != image.shape[:2]:
            raise DatasetError(
                f"{ann} is {index.shape[1]}x{index.shape[0]} px but its image {path} is "
                f"{image.shape[1]}x{image.shape[0]} px; resize the annotation to the image with "
                "nearest-neighbour interpolation (cv2.INTER_NEAREST)."
            )
        if first is None:
            first = (path, image.shape)
        elif image.shape != first[1]:
            raise DatasetError(
                f"{path} is {image.shape[1]}x{image.shape[0]} px but {first[0]} is "
                f"{first[1][1]}x{first[1][0]} px; all images of a split must share one size: "
                "resize them (annotations with nearest-neighbour interpolation)."
            )
        mapped = lut[index]
        if (mapped == 255).any():
            bad = np.unique(index[mapped == 255])
            n_bad = int((mapped == 255).sum())
            raise DatasetError(
                f"{ann} holds class index {int(bad[0])}"
                f"{f' (and {len(bad) - 1} more unknown)' if len(bad) > 1 else ''} in {n_bad} px, "
                f"which the class map does not know (it knows 0-{len(cmap.classes) - 1}: "
                f"{', '.join(cmap.classes)}). Add the class to the class map "
                f"({CLASS_MAP_FILE}) or fix the annotation."
            )
        images.append(image)
        labels.append(mapped)
    return LabelledImages(
        np.stack(images),
        np.stack(labels),
        tuple(p.name for p in files),
        tuple([split] * len(files)),
    )


__all__ = [
    "CAMVID_CLASSES",
    "CAMVID_CLASS_MAP",
    "OUTDOOR_CLASSES",
    "VISAVOID_CLASS_MAP",
    "ClassMap",
    "LabelledImages",
    "file_blocks",
    "instance_split",
    "load_class_map",
    "load_labelled_folder",
    "render_labelled_images",
    "train_val_split",
    "world_instance",
]
