"""Tests of labelled images: rendered from the outdoor worlds, and loaded from folders."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from visavoid.errors import DatasetError
from visavoid.mrf.images import (
    CAMVID_CLASS_MAP,
    ClassMap,
    LabelledImages,
    load_labelled_folder,
    render_labelled_images,
    train_val_split,
)
from visavoid.sim.worlds import make_world
from visavoid.sim.worlds.base import ObstacleClass

ROOT = Path(__file__).resolve().parents[2]  # the project root
CAMVID = ROOT.parent / "shared" / "data" / "camvid-160x120"
WORLD_CLASS = {"trees": ObstacleClass.TREE, "poles": ObstacleClass.POLE}


@pytest.fixture(scope="module")
def rendered():
    return render_labelled_images(4, ("trees", "poles"), seed=3, size=(48, 64), per_world=2)


def test_rendered_images_are_seeded(rendered):
    again = render_labelled_images(4, ("trees", "poles"), seed=3, size=(48, 64), per_world=2)
    assert rendered.images.tobytes() == again.images.tobytes()
    assert rendered.labels.tobytes() == again.labels.tobytes()
    assert rendered.names == again.names
    other = render_labelled_images(2, ("trees",), seed=4, size=(48, 64), per_world=2)
    assert other.images.tobytes() != rendered.images[:2].tobytes()


def test_rendered_labels_show_the_worlds_class_at_hover_poses(rendered):
    assert rendered.images.shape == (4, 48, 64, 3) and rendered.images.dtype == np.uint8
    assert rendered.labels.shape == (4, 48, 64) and rendered.labels.dtype == np.uint8
    assert rendered.groups == ("trees", "trees", "poles", "poles")
    for name, group, label, pose in zip(
        rendered.names, rendered.groups, rendered.labels, rendered.poses, strict=True
    ):
        klass = WORLD_CLASS[group]
        assert np.mean(label == klass) >= 0.01  # the world's class is in view
        assert set(np.unique(label).tolist()) <= {0, int(klass)}
        world_seed = int(name.split("-")[1])
        world = make_world(group, world_seed)
        clearance = world.clearance_m(pose[0], pose[1])
        assert 2.0 <= clearance <= 10.0  # hovering 2-10 m from the nearest obstacle
        assert 1.0 <= pose[2] <= 2.5


def test_render_rejects_indoor_worlds():
    with pytest.raises(ValueError, match=r"needs outdoor worlds .* got 'office'. Choose from"):
        render_labelled_images(1, ("office",))


def test_written_folder_loads_back(rendered, tmp_path):
    rendered.write_folder(tmp_path, "val")
    assert (tmp_path / "classes.json").is_file()
    assert len(list((tmp_path / "valannot").glob("*.png"))) == 4
    loaded = load_labelled_folder(tmp_path, "val")
    order = np.argsort(rendered.names)
    np.testing.assert_array_equal(loaded.images, rendered.images[order])
    np.testing.assert_array_equal(loaded.labels, rendered.labels[order])
    assert loaded.names == tuple(sorted(rendered.names)) and loaded.groups == ("val",) * 4


def test_train_val_split_is_seeded_and_stratified():
    groups = ["trees"] * 10 + ["poles"] * 5
    train, val = train_val_split(15, seed=1, groups=groups)
    assert len(val) == 3 and len(train) == 12 and not set(train) & set(val)
    assert sorted([*train, *val]) == list(range(15))
    assert {groups[i] for i in val} == {"trees", "poles"}
    again = train_val_split(15, seed=1, groups=groups)
    np.testing.assert_array_equal(again[1], val)
    other = [train_val_split(15, seed=s, groups=groups)[1].tolist() for s in range(2, 6)]
    assert any(o != val.tolist() for o in other)
    train, val = train_val_split(120)
    assert (len(train), len(val)) == (96, 24)


# ------------------------------------------------------------------------ CamVid
def test_camvid_folder_loads_with_the_paper_classes():
    if not CAMVID.is_dir():
        pytest.skip(f"the CamVid folder is absent: {CAMVID} (see shared/data/README.md)")
    val = load_labelled_folder(CAMVID, "val")
    assert val.images.shape == (101, 120, 160, 3) and val.labels.shape == (101, 120, 160)
    assert set(np.unique(val.labels).tolist()) <= {0, 1, 2, 3, 4}
    raw = cv2.imread(str(CAMVID / "valannot" / val.names[0]), cv2.IMREAD_UNCHANGED)
    for camvid_index, klass in ((5, "TREE"), (1, "BUILDING"), (2, "POLE"), (7, "FENCE")):
        np.testing.assert_array_equal(
            val.labels[0] == ObstacleClass[klass], raw == camvid_index, err_msg=klass
        )
    rgb = cv2.cvtColor(cv2.imread(str(CAMVID / "val" / val.names[0])), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(val.images[0], rgb)
    for klass in ("TREE", "BUILDING", "FENCE"):
        assert (val.labels == ObstacleClass[klass]).mean() > 0.01


# ---------------------------------------------------------------------- bad folders
def _folder(tmp_path, n=2, size=(6, 8), index=1):
    for sub in ("train", "trainannot"):
        (tmp_path / sub).mkdir(parents=True, exist_ok=True)
    for i in range(n):
        cv2.imwrite(str(tmp_path / "train" / f"im{i}.png"), np.full((*size, 3), 50, np.uint8))
        cv2.imwrite(str(tmp_path / "trainannot" / f"im{i}.png"), np.full(size, index, np.uint8))
    return tmp_path


def test_loader_maps_a_small_folder(tmp_path):
    data = load_labelled_folder(_folder(tmp_path, index=7), "train")
    assert isinstance(data, LabelledImages) and data.names == ("im0.png", "im1.png")
    assert np.all(data.labels == ObstacleClass.FENCE)  # CamVid 7 is a fence


BROKEN = {
    "missing annotation": (
        lambda root: (root / "trainannot" / "im1.png").unlink(),
        r"trainannot/im1.png not found: every image in .*/train needs a class-index PNG of the "
        r"same name in .*/trainannot; add it, or remove im1.png.",
    ),
    "size mismatch": (
        lambda root: cv2.imwrite(str(root / "trainannot" / "im0.png"), np.ones((5, 8), np.uint8)),
        r"trainannot/im0.png is 8x5 px but its image .*/train/im0.png is 8x6 px; resize the "
        r"annotation to the image with nearest-neighbour interpolation",
    ),
    "unknown class index": (
        lambda root: cv2.imwrite(
            str(root / "trainannot" / "im1.png"), np.full((6, 8), 12, np.uint8)
        ),
        r"trainannot/im1.png holds class index 12 in 48 px, which the class map does not know "
        r"\(it knows 0-11: Sky, Building, .*\)\. Add the class to the class map \(classes.json\)",
    ),
    "colour annotation": (
        lambda root: cv2.imwrite(
            str(root / "trainannot" / "im0.png"), np.ones((6, 8, 3), np.uint8)
        ),
        r"im0.png has shape \(6, 8, 3\) and dtype uint8; annotations must be single-channel",
    ),
    "images of two sizes": (
        lambda root: (
            cv2.imwrite(str(root / "train" / "im1.png"), np.zeros((7, 8, 3), np.uint8)),
            cv2.imwrite(str(root / "trainannot" / "im1.png"), np.ones((7, 8), np.uint8)),
        ),
        r"train/im1.png is 8x7 px but .*/train/im0.png is 8x6 px; all images of a split must",
    ),
    "no annotation folder": (
        lambda root: shutil.rmtree(root / "trainannot"),
        r"trainannot is not a folder: expected .*/train/ with RGB images and .*/trainannot/",
    ),
    "unreadable image": (
        lambda root: (root / "train" / "im0.png").write_bytes(b"not a png"),
        r"train/im0.png could not be read as an image; replace or remove it.",
    ),
    "bad class map": (
        lambda root: (root / "classes.json").write_text(json.dumps({"format": "x"})),
        r"classes.json is not a visavoid class map \(format 'visavoid.class_map'\)",
    ),
    "class map index out of range": (
        lambda root: (root / "classes.json").write_text(
            json.dumps(
                {
                    "format": "visavoid.class_map",
                    "format_version": 1,
                    "classes": ["free", "tree"],
                    "obstacles": {"tree": [2]},
                }
            )
        ),
        r"classes.json: Class map: 'tree' lists index 2, but the map knows indices 0-1 only.",
    ),
}


@pytest.mark.parametrize("case", list(BROKEN), ids=list(BROKEN))
def test_loader_errors_name_the_file_and_the_fix(tmp_path, case):
    root = _folder(tmp_path)
    damage, message = BROKEN[case]
    damage(root)
    with pytest.raises(DatasetError, match=message):
        load_labelled_folder(root, "train")


def test_loader_argument_errors(tmp_path):
    with pytest.raises(ValueError, match=re.escape("split must be one of ('train', 'val')")):
        load_labelled_folder(tmp_path, "test")
    custom = ClassMap(("free", "lamp post"), {"pole": (1,)})
    data = load_labelled_folder(_folder(tmp_path), "train", class_map=custom)
    assert np.all(data.labels == ObstacleClass.POLE)
    assert ClassMap.from_json(CAMVID_CLASS_MAP.to_json()) == CAMVID_CLASS_MAP
