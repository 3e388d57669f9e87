"""Damaged episode files are found (checksums), never read back wrong or crash the reader;
episodes are known by their numbers, gaps included (issue 27, item 7)."""

import shutil

import h5py
import numpy as np
import pytest
from tests.data._record_forever import expected_arrays, record_dataset, synthetic_frames

from visavoid.data import Dataset, Recorder
from visavoid.data.dataset import CHECKSUM_ATTR
from visavoid.errors import ChecksumWarning, DatasetError, EpisodeNotFoundError

N_FRAMES = 20


def _read_all(ds: Dataset) -> tuple[dict, dict]:
    """(field -> array, attrs) of the dataset's only episode, read in full."""
    (info,) = ds.episodes
    with ds.episode(info.index) as ep:
        return {k: ep[k][:] for k in ep.fields}, dict(ep.attrs)


def _same(got: dict, want: dict) -> bool:
    return got.keys() == want.keys() and all(
        got[k].dtype == want[k].dtype and np.array_equal(got[k], want[k], equal_nan=True)
        for k in want
    )


def test_fuzz_flipped_bytes_are_reported_or_read_back_identical(tmp_path):
    clean = record_dataset(tmp_path / "clean", [N_FRAMES])
    want, want_attrs = _read_all(Dataset(clean))
    raw = (clean / "episode_000000.h5").read_bytes()
    rng = np.random.default_rng(27)
    outcomes = {"damaged": 0, "identical": 0}
    for trial in range(100):
        root = tmp_path / f"flipped{trial}"
        shutil.copytree(clean, root)
        data = bytearray(raw)
        for offset in rng.integers(0, len(data), int(rng.integers(1, 4))):
            data[offset] ^= int(rng.integers(1, 256))
        path = root / "episode_000000.h5"
        path.write_bytes(bytes(data))
        try:
            ds = Dataset(root)
            got, attrs = _read_all(ds)
            streamed = {
                k: np.concatenate([b[k] for b in ds.iter_frames(batch_size=7)]) for k in got
            }
        except DatasetError as e:
            assert str(path) in str(e), e
            outcomes["damaged"] += 1
        else:
            assert _same(got, want) and attrs == want_attrs, f"trial {trial}: read back wrong"
            assert _same(streamed, want), f"trial {trial}: streamed back wrong"
            outcomes["identical"] += 1
        shutil.rmtree(root)
    assert outcomes["damaged"] > 50, outcomes  # most bytes of the file matter


def _chunk_offset(path, name: str) -> int:
    with h5py.File(path, "r") as f:
        return f[name].id.get_chunk_info(0).byte_offset


def test_damaged_frames_raise_dataset_error_when_read(tmp_path):
    root = record_dataset(tmp_path, [N_FRAMES])
    path = root / "episode_000000.h5"
    ds = Dataset(root)  # listed while whole: the damage comes later
    data = bytearray(path.read_bytes())
    data[_chunk_offset(path, "images/left") + 5] ^= 0x10
    path.write_bytes(bytes(data))
    with ds.episode(0) as ep:
        np.testing.assert_array_equal(
            ep["pose"][:], expected_arrays(synthetic_frames(0, 20))["pose"]
        )
        with pytest.raises(DatasetError, match=r"episode_000000\.h5: damaged episode file"):
            ep["images/left"][:]
        with pytest.raises(DatasetError, match=r"episode_000000\.h5: damaged episode file"):
            ep.frame(3)
    with pytest.raises(DatasetError, match=r"episode_000000\.h5: damaged .*delete or move it"):
        list(ds.iter_frames(fields=["images/left"]))


def test_changed_attrs_fail_their_checksum(tmp_path):
    root = record_dataset(tmp_path, [3])
    with h5py.File(root / "episode_000000.h5", "a") as f:
        f.attrs["world"] = "offjce"  # what a flipped bit in the string heap would do
    with pytest.raises(
        DatasetError, match=r"episode_000000\.h5: .*attrs do not match their checksum"
    ):
        Dataset(root)


def _strip_checksums(path) -> None:
    """Rewrite `path` as visavoid wrote episodes before checksums: no filters, no attr."""
    old = path.with_suffix(".old")
    with h5py.File(path, "r") as src, h5py.File(old, "w") as dst:
        dst.attrs.update({k: v for k, v in src.attrs.items() if k != CHECKSUM_ATTR})

        def copy(name, obj):
            if isinstance(obj, h5py.Dataset):
                dst.create_dataset(name, data=obj[:], maxshape=(None, *obj.shape[1:]), chunks=True)

        src.visititems(copy)
    old.replace(path)


def test_episodes_without_checksums_still_read_with_a_warning(tmp_path):
    root = record_dataset(tmp_path, [4, 6])
    _strip_checksums(root / "episode_000001.h5")
    with pytest.warns(ChecksumWarning, match=r"1 episode\(s\) \(episode_000001\.h5\) were recorded "
                      r"without checksums .* re-record them"):  # fmt: skip
        ds = Dataset(root)
    assert [e.checked for e in ds.episodes] == [True, False]
    with ds.episode(1) as ep:
        for name, array in expected_arrays(synthetic_frames(1, 6)).items():
            np.testing.assert_array_equal(ep[name][:], array, err_msg=name)


def test_episodes_iterate_by_number_across_gaps(tmp_path):
    root = record_dataset(tmp_path, [2, 3, 4])
    with Recorder(root, Dataset(root).meta) as rec:  # episode 3 fails, episode 4 is fine
        with pytest.raises(RuntimeError), rec.episode(seed=3) as ep:
            ep.add(*synthetic_frames(3, 1)[0])
            raise RuntimeError("simulator died")
        with rec.episode(seed=4) as ep:
            ep.add(*synthetic_frames(4, 1)[0])
    (root / "episode_000001.h5").rename(root / "episode_000001.h5.partial")  # interrupted
    ds = Dataset(root)
    assert len(ds) == 3 and ds.episode_ids == [0, 2, 4]
    readers = []
    for ep in ds:
        readers.append(ep)
        assert ep["t_s"].shape == (ep.n_frames,)
    assert [(ep.index, ep.n_frames) for ep in readers] == [(0, 2), (2, 4), (4, 1)]
    with pytest.raises(EpisodeNotFoundError, match=r"Episode 3 .*\(dropped: recording stopped by "
                       r"RuntimeError\('simulator died'\).*episodes \[0, 2, 4\]"):  # fmt: skip
        ds.episode(3)
    with pytest.raises(
        IndexError, match=r"Episode 1 .*interrupted recording.*not range\(len\(ds\)\)"
    ):
        for i in range(len(ds)):
            ds.episode(i).close()
