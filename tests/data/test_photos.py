"""Real-photo folders: the blocked/free and labelled layouts, broken files, layout errors."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from tests.conftest import SHARED_DATA

from visavoid.data.photos import NO_LABEL, read_labelled_folder, read_photo_folder, read_photos
from visavoid.errors import DatasetError, InputNotFoundError
from visavoid.sim.worlds.base import ObstacleClass

JETBOT = SHARED_DATA / "jetbot-blocked-free"
CAMVID = SHARED_DATA / "camvid-160x120"


def _jpeg(path, shape=(30, 40), value=100):
    image = np.full((*shape, 3), value, np.uint8)
    image[:, : shape[1] // 2, 0] = 250  # a red left half, to check the channel order
    cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    return image


def _blocked_free(root):
    """Two good photos per class (one of another size), and three broken files in free/."""
    for sub in ("blocked", "free"):
        (root / sub).mkdir(parents=True)
        _jpeg(root / sub / "a.jpg")
        _jpeg(root / sub / "b.png", shape=(24, 24))
    (root / "free" / "empty.jpg").write_bytes(b"")
    (root / "free" / "text.jpg").write_text("not a photo\n")
    data = (root / "blocked" / "a.jpg").read_bytes()
    (root / "free" / "cut.jpg").write_bytes(data[: len(data) // 2])
    (root / "free" / ".DS_Store").write_bytes(b"\0\1")  # hidden: not a photo
    return root


def test_the_blocked_free_layout_reads_good_photos_and_reports_broken_ones(tmp_path):
    photos = read_photo_folder(_blocked_free(tmp_path))
    assert photos.layout == "blocked-free"
    assert photos.names == ["blocked/a.jpg", "blocked/b.png", "free/a.jpg", "free/b.png"]
    assert photos.labels.tolist() == [1, 1, 0, 0]
    assert [im.shape for im in photos.images] == [(30, 40, 3), (24, 24, 3)] * 2
    assert all(im.dtype == np.uint8 for im in photos.images)
    assert photos.images[0][0, 0, 0] > 200 > photos.images[0][0, 0, 2]  # RGB, not BGR
    reasons = dict(photos.broken)
    assert sorted(reasons) == ["free/cut.jpg", "free/empty.jpg", "free/text.jpg"]
    assert "0 bytes" in reasons["free/empty.jpg"]
    assert "truncated" in reasons["free/cut.jpg"]
    assert "not an image" in reasons["free/text.jpg"]
    assert photos.counts() == {"photos": 4, "blocked": 2, "free": 2, "broken": 3}
    assert photos.pixel_labels is None
    assert read_photos(tmp_path).names == photos.names  # the layout is detected


def test_wrong_layouts_raise_errors_that_name_the_expected_one(tmp_path):
    with pytest.raises(InputNotFoundError, match=r"nowhere not found.*blocked/ and ROOT/free/"):
        read_photos(tmp_path / "nowhere")
    (tmp_path / "file.jpg").write_bytes(b"")
    with pytest.raises(DatasetError, match="is a file, not a folder"):
        read_photo_folder(tmp_path / "file.jpg")
    (tmp_path / "half" / "blocked").mkdir(parents=True)
    with pytest.raises(DatasetError, match=r"has no free/ folder.*JetBot"):
        read_photos(tmp_path / "half")
    (tmp_path / "flat").mkdir()
    _jpeg(tmp_path / "flat" / "x.jpg")
    with pytest.raises(DatasetError, match=r"neither layout.*--labels"):
        read_photos(tmp_path / "flat")
    (tmp_path / "set" / "val").mkdir(parents=True)
    (tmp_path / "set" / "valannot").mkdir()
    with pytest.raises(DatasetError, match=r"name one split, e.g. .*set/val"):
        read_photos(tmp_path / "set")
    with pytest.raises(InputNotFoundError, match="label folder"):
        read_labelled_folder(tmp_path / "flat")  # no flatannot/ beside it


def test_the_labelled_layout_maps_classes_and_skips_bad_labels(tmp_path):
    images, annot = tmp_path / "val", tmp_path / "valannot"
    images.mkdir()
    annot.mkdir()
    index = np.zeros((30, 40), np.uint8)
    index[:, 20:] = 5  # CamVid's Tree
    index[0, 0] = 2  # a Pole pixel
    for name in ("a", "b", "c", "d"):
        _jpeg(images / f"{name}.jpg")
    cv2.imwrite(str(annot / "a.png"), index)
    cv2.imwrite(str(annot / "b.png"), index[:20])  # another size
    bad = index.copy()
    bad[3, 3] = 40  # an index past CamVid's classes
    cv2.imwrite(str(annot / "c.png"), bad)  # d.png is missing
    (images / "e.jpg").write_bytes(b"")
    photos = read_photos(images)  # valannot/ is found beside val/
    assert photos.layout == "labelled" and photos.names == ["a.jpg"]
    assert photos.labels.tolist() == [NO_LABEL]
    (labels,) = photos.pixel_labels
    assert (labels[:, 20:] == ObstacleClass.TREE).all() and labels[0, 0] == ObstacleClass.POLE
    assert (labels[1:, :20] == ObstacleClass.NONE).all()
    reasons = dict(photos.broken)
    assert sorted(reasons) == ["b.jpg", "c.jpg", "d.jpg", "e.jpg"]
    assert "40x20 px, its image 40x30 px" in reasons["b.jpg"]
    assert "class index 40" in reasons["c.jpg"]
    assert "no label file" in reasons["d.jpg"]
    assert photos.counts()["broken"] == 4
    same = read_labelled_folder(images, annot)
    assert same.names == photos.names and (same.pixel_labels[0] == labels).all()


@pytest.mark.skipif(not JETBOT.is_dir(), reason=f"{JETBOT} is absent (../shared/data)")
def test_the_published_jetbot_photos_all_read():
    photos = read_photos(JETBOT)
    assert photos.counts() == {"photos": 55, "blocked": 21, "free": 34, "broken": 0}
    assert {im.shape for im in photos.images} == {(224, 224, 3)}


@pytest.mark.skipif(not CAMVID.is_dir(), reason=f"{CAMVID} is absent (../shared/data)")
def test_camvid_val_reads_in_the_labelled_layout():
    photos = read_photos(CAMVID / "val")
    assert photos.counts()["photos"] == 101 and not photos.broken
    assert photos.images[0].shape == (120, 160, 3) and photos.pixel_labels[0].shape == (120, 160)
    values = np.unique(np.concatenate([p.ravel() for p in photos.pixel_labels]))
    assert set(values.tolist()) <= {0, *(int(c) for c in ObstacleClass)} and len(values) > 2
