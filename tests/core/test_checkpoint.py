"""Checkpoint archives are checked from their zip directory before anything is inflated
(issue 27, items 8 and 9)."""

import io
import zipfile

import numpy as np
import pytest

from visavoid.core.checkpoint import read_npz, write_checkpoint
from visavoid.errors import CheckpointError

SHAPES = {"W1": (1536, 8), "b1": (8,)}


def _npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, array, allow_pickle=False)
    return buf.getvalue()


def _npz(path, members: dict[str, bytes]) -> None:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(name, data)


def test_a_zip_bomb_is_refused_before_it_is_inflated(tmp_path, monkeypatch):
    path = tmp_path / "m.npz"
    n = 100_000_000 // 8  # 100 MB of float64 zeros, a few hundred KB on disk
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("b1.npy", _npy(np.zeros(8)))
        with z.open("W1.npy", "w", force_zip64=True) as f:
            np.lib.format.write_array_header_1_0(
                f, {"descr": "<f8", "fortran_order": False, "shape": (n,)}
            )
            block = bytes(8 << 20)
            for _ in range(n * 8 // len(block)):
                f.write(block)
    assert path.stat().st_size < 1_000_000

    def inflate(*args, **kwargs):
        raise AssertionError("np.load ran: the archive was inflated before the size check")

    monkeypatch.setattr(np, "load", inflate)
    with pytest.raises(CheckpointError, match=r"m\.npz: member 'W1\.npy' declares [\d,]{10} "
                       r"bytes, but an array of shape \(1536, 8\) takes at most"):  # fmt: skip
        read_npz(path, SHAPES, tmp_path / "m.json")


@pytest.mark.parametrize("member", ["W1", "W1.txt", "notes/"])
def test_a_member_that_is_not_npy_is_one_checkpoint_error(tmp_path, member):
    path = tmp_path / "m.npz"
    _npz(path, {"b1.npy": _npy(np.zeros(8)), member: b"not an array"})
    with pytest.raises(CheckpointError, match=rf"m\.npz: member '{member}' is not a \.npy array"):
        read_npz(path, SHAPES, tmp_path / "m.json")


def test_write_checkpoint_keeps_the_old_model_when_saving_fails(tmp_path):
    json_path, npz_path = tmp_path / "m.json", tmp_path / "m.npz"
    arrays = {"W1": np.ones((1536, 8)), "b1": np.ones(8)}
    write_checkpoint(json_path, npz_path, {"v": 1}, arrays)
    before = json_path.read_bytes(), npz_path.read_bytes()
    with pytest.raises(TypeError):
        doubled = {k: 2 * v for k, v in arrays.items()}
        write_checkpoint(json_path, npz_path, {"v": object()}, doubled)  # not JSON
    assert (json_path.read_bytes(), npz_path.read_bytes()) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json", "m.npz"]  # no temporaries
    np.testing.assert_array_equal(read_npz(npz_path, SHAPES, json_path)["W1"], arrays["W1"])
