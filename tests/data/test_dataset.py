"""Dataset: listing, splits, streaming, and the errors for corrupt or foreign files."""

import json
import re

import h5py
import numpy as np
import pytest
from tests.data._record_forever import expected_arrays, record_dataset, synthetic_frames

from visavoid.data import Dataset
from visavoid.errors import DatasetError, UnknownNameError

LENGTHS = [5, 300, 1, 40]


@pytest.fixture(scope="module")
def dataset_root(tmp_path_factory):
    return record_dataset(tmp_path_factory.mktemp("ds"), LENGTHS)


@pytest.fixture
def small_root(tmp_path):
    return record_dataset(tmp_path, [3, 2, 4])


def test_listing_does_not_load_frames(dataset_root):
    ds = Dataset(dataset_root)
    assert len(ds) == 4
    assert [e.n_frames for e in ds.episodes] == LENGTHS
    assert ds.episodes[1].path == dataset_root / "episode_000001.h5"
    assert "episodes=4" in repr(ds)
    with pytest.raises(IndexError, match=r"Episode 9 is not in .*episodes \[0, 1, 2, 3\]"):
        ds.episode(9)
    with ds.episode(0) as ep:
        with pytest.raises(UnknownNameError, match="Did you mean: `images/left`"):
            ep["images/lft"]
        with pytest.raises(IndexError, match="Frame 5 is out of range for 5 frames"):
            ep.frame(5)


def test_split_is_by_episode_deterministic_and_complete(tmp_path):
    record_dataset(tmp_path, [1] * 20)
    ds = Dataset(tmp_path)
    split = ds.split(val_fraction=0.2, test_fraction=0.1, seed=4)
    assert split == ds.split(val_fraction=0.2, test_fraction=0.1, seed=4)
    assert [len(split[k]) for k in ("train", "val", "test")] == [14, 4, 2]
    assert sorted(split["train"] + split["val"] + split["test"]) == list(range(20))
    assert all(split[k] == sorted(split[k]) for k in split)
    others = [ds.split(val_fraction=0.2, test_fraction=0.1, seed=s)["val"] for s in range(5)]
    assert len({tuple(v) for v in others}) > 1  # the seed matters


def test_split_small_datasets_keep_a_train_episode(small_root):
    ds = Dataset(small_root)
    assert ds.split(val_fraction=0.0, test_fraction=0.0) == {
        "train": [0, 1, 2],
        "val": [],
        "test": [],
    }
    split = ds.split(val_fraction=0.1, test_fraction=0.1)
    assert [len(split[k]) for k in ("train", "val", "test")] == [1, 1, 1]
    split = ds.split(val_fraction=0.5, test_fraction=0.45)
    assert len(split["train"]) == 1


@pytest.mark.parametrize(
    ("val", "test", "match"),
    [
        (-0.1, 0.1, r"val_fraction must be in \[0, 1\). Got -0.1"),
        (0.1, 1.0, r"test_fraction must be in \[0, 1\). Got 1.0"),
        (0.5, 0.5, "their sum must be below 1"),
    ],
)
def test_split_rejects_bad_fractions(small_root, val, test, match):
    with pytest.raises(ValueError, match=match):
        Dataset(small_root).split(val_fraction=val, test_fraction=test)


def test_iter_frames_matches_direct_reads(dataset_root):
    ds = Dataset(dataset_root)
    frames = list(ds.iter_frames(episodes=[3, 1]))
    assert len(frames) == 340
    assert (frames[0]["episode"], frames[0]["frame"], frames[40]["episode"]) == (3, 0, 1)
    want = {
        3: expected_arrays(synthetic_frames(3, 40)),
        1: expected_arrays(synthetic_frames(1, 300)),
    }
    for frame in frames[::7] + frames[-1:]:
        for name, array in want[frame["episode"]].items():
            np.testing.assert_array_equal(frame[name], array[frame["frame"]], err_msg=name)


@pytest.mark.parametrize(("batch_size", "sizes"), [(24, [24] * 14 + [10]), (200, [200, 146])])
def test_iter_frames_batches_and_fields(dataset_root, batch_size, sizes):
    ds = Dataset(dataset_root)
    fields = ["images/right", "action_expert"]
    batches = list(ds.iter_frames(fields=fields, batch_size=batch_size))
    assert [len(b["frame"]) for b in batches] == sizes
    assert all(set(b) == {*fields, "episode", "frame"} for b in batches)
    assert batches[0]["images/right"].shape == (batch_size, 12, 16, 3)
    assert batches[0]["action_expert"].shape == (batch_size, 2)
    everything = {k: np.concatenate([b[k] for b in batches]) for k in batches[0]}
    np.testing.assert_array_equal(everything["episode"], np.repeat([0, 1, 2, 3], LENGTHS))
    for i, n in enumerate(LENGTHS):
        want = expected_arrays(synthetic_frames(i, n))
        mine = everything["episode"] == i
        np.testing.assert_array_equal(everything["frame"][mine], np.arange(n))
        for name in fields:
            np.testing.assert_array_equal(everything[name][mine], want[name], err_msg=name)
    with pytest.raises(UnknownNameError, match="Did you mean: `laser_m`"):
        ds.iter_frames(fields=["laser"])
    with pytest.raises(ValueError, match="batch_size must be a positive int"):
        ds.iter_frames(batch_size=0)
    with pytest.raises(IndexError, match="Episode 7 is not in"):
        ds.iter_frames(episodes=[0, 7])


def test_iter_frames_reads_block_by_block(dataset_root, monkeypatch):
    reads = []
    original = h5py.Dataset.__getitem__

    def spy(self, key):
        out = original(self, key)
        reads.append(len(out))
        return out

    monkeypatch.setattr(h5py.Dataset, "__getitem__", spy)
    ds = Dataset(dataset_root)
    stream = ds.iter_frames(episodes=[1], fields=["images/left"])
    next(stream)
    assert reads == [128]  # one block, not the 300-frame episode
    assert sum(1 for _ in stream) == 299
    assert reads == [128, 128, 44]


def _corrupt(root, how):
    """Damage `root` in one way; return a regex the DatasetError must match."""
    ep1 = root / "episode_000001.h5"
    if how == "truncated":
        ep1.write_bytes(ep1.read_bytes()[:-1])  # one byte short
        return r"episode_000001\.h5: not a readable HDF5 file \(truncated or corrupt"
    if how == "random bytes":
        ep1.write_bytes(np.random.default_rng(0).bytes(2048))
        return r"episode_000001\.h5: not a readable HDF5 file"
    if how == "foreign hdf5":
        with h5py.File(root / "episode_000007.h5", "w") as f:
            f["x"] = np.arange(3)
        return r"episode_000007\.h5: not a visavoid episode \(attr format is None"
    if how == "newer episode":
        with h5py.File(ep1, "a") as f:
            f.attrs["format_version"] = 2
        return r"episode_000001\.h5: format_version 2 was written by a newer visavoid"
    if how == "short dataset":
        with h5py.File(ep1, "a") as f:
            f["t_s"].resize(1, axis=0)
        return r"episode_000001\.h5: t_s has shape \(1,\) but the file's n_frames is 2"
    if how == "wrong shape":
        with h5py.File(ep1, "a") as f:
            del f["laser_m"]
            f["laser_m"] = np.zeros((2, 4), np.float32)
        return r"episode_000001\.h5: laser_m is float32 of per-frame shape \[4\], but .* \[9\]"
    if how == "missing dataset":
        with h5py.File(ep1, "a") as f:
            del f["odometry"]
        return r"episode_000001\.h5: datasets .* differ from the features in meta\.json"
    meta = root / "meta.json"
    if how == "missing meta":
        meta.unlink()
        return r"not a visavoid dataset: no meta\.json; record one with `visavoid drive`"
    if how == "meta not json":
        meta.write_text("{not json")
        return r"meta\.json: not valid JSON"
    raw = json.loads(meta.read_text())
    if how == "foreign meta":
        raw["format"] = "lerobot"
        match = r"meta\.json: not a visavoid dataset: format is 'lerobot'"
    elif how == "newer meta":
        raw["format_version"] = 3
        match = r"meta\.json: format_version 3 was written by a newer visavoid.*upgrade"
    else:
        assert how == "bad meta field"
        del raw["robot"]
        match = r"meta\.json: invalid meta\.json: .*robot"
    meta.write_text(json.dumps(raw))
    return match


CORRUPTIONS = ["truncated", "random bytes", "foreign hdf5", "newer episode", "short dataset",
               "wrong shape", "missing dataset", "missing meta", "meta not json", "foreign meta",
               "newer meta", "bad meta field"]  # fmt: skip


@pytest.mark.parametrize("how", CORRUPTIONS)
def test_corrupt_files_raise_naming_the_file(small_root, how):
    match = _corrupt(small_root, how)
    with pytest.raises(DatasetError, match=match) as info:
        Dataset(small_root)
    assert str(info.value).startswith(str(small_root))


def test_missing_root_raises(tmp_path):
    with pytest.raises(DatasetError, match=re.escape(f"{tmp_path / 'nope'}: no such dataset")):
        Dataset(tmp_path / "nope")
