"""Checkpoint files shared by the models: `PATH.json` (hyperparameters, metadata) beside
`PATH.npz` (plain float arrays), read without pickle and checked with errors that name the
file and the fix."""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np

from visavoid.errors import CheckpointError


def checkpoint_paths(path) -> tuple[Path, Path]:
    """`(PATH.json, PATH.npz)` for `PATH`, `PATH.json` or `PATH.npz`."""
    path = Path(path)
    if path.suffix in (".json", ".npz"):
        path = path.with_suffix("")
    return path.with_name(path.name + ".json"), path.with_name(path.name + ".npz")


def read_json(path: Path, owner: str) -> dict:
    """The JSON object in `path`, written by `owner.save(path)`.

    Raises:
        CheckpointError: the file is missing, not JSON, or not an object.
    """
    if not path.is_file():
        raise CheckpointError(
            f"{path} not found: {owner}.load(path) reads path.json and path.npz, as written "
            f"by {owner}.save(path); check the path."
        )
    try:
        meta = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as e:
        raise CheckpointError(
            f"{path} is not valid JSON ({e}); the file is corrupt: save the model again."
        ) from None
    if not isinstance(meta, dict):
        raise CheckpointError(f"{path} holds a JSON {type(meta).__name__}, not an object.")
    return meta


#: bytes a member may hold beyond its array's data: the .npy header (64 to a few KiB)
NPY_HEADER_MAX_BYTES = 65_536


def _check_members(path: Path, shapes: dict[str, tuple]) -> None:
    """Check the zip directory of `path` before anything is inflated: one `NAME.npy` member
    per expected array, none declaring more bytes than its shape's float64 data and a .npy
    header (a crafted archive of a few KB can declare gigabytes).

    Raises:
        CheckpointError: not a zip, a member that is not `.npy`, or one too large.
    """
    try:
        with zipfile.ZipFile(path) as z:
            members = z.infolist()
    except (OSError, zipfile.BadZipFile, ValueError, EOFError) as e:
        raise CheckpointError(
            f"{path} is not a readable .npz of plain arrays ({e}); it is corrupt or foreign: "
            "save the model again."
        ) from None
    for m in members:
        if not m.filename.endswith(".npy") or m.is_dir():
            raise CheckpointError(
                f"{path}: member {m.filename!r} is not a .npy array; the file is corrupt or "
                f"foreign: save the model again."
            )
    names = [m.filename[: -len(".npy")] for m in members]
    if not set(names) <= set(shapes):
        raise CheckpointError(
            f"{path} holds arrays {sorted(names)}, expected {sorted(shapes)}; save the model again."
        )
    for m, name in zip(members, names, strict=True):
        limit = 8 * int(np.prod(shapes[name], dtype=np.int64)) + NPY_HEADER_MAX_BYTES
        if m.file_size > limit:
            raise CheckpointError(
                f"{path}: member {m.filename!r} declares {m.file_size:,} bytes, but an array "
                f"of shape {shapes[name]} takes at most {limit:,}; the file is corrupt or "
                f"crafted: save the model again."
            )


def read_npz(
    path: Path, shapes: dict[str, tuple], json_path: Path, *, corrupt_hint: str = "corrupt"
) -> dict[str, np.ndarray]:
    """The arrays of `path`, exactly the names and shapes of `shapes`, all finite floats.

    The zip directory is checked first (`_check_members`), so that nothing is inflated
    beyond what `shapes` needs.

    Raises:
        CheckpointError: the file is missing or unreadable, or an array is missing, extra,
            of another shape, or not finite.
    """
    if not path.is_file():
        raise CheckpointError(
            f"{path} not found: the weights belong beside {json_path.name}; copy both files "
            "together, or save the model again."
        )
    _check_members(path, shapes)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {name: z[name] for name in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, KeyError, RuntimeError) as e:
        raise CheckpointError(
            f"{path} is not a readable .npz of plain arrays ({e}); it is corrupt or foreign: "
            "save the model again."
        ) from None
    if set(arrays) != set(shapes):
        raise CheckpointError(
            f"{path} holds arrays {sorted(arrays)}, expected {sorted(shapes)}; save the model "
            "again."
        )
    for name, shape in shapes.items():
        a = arrays[name]
        if a.shape != shape:
            raise CheckpointError(
                f"{path}: {name} has shape {a.shape}, but {json_path.name} describes {shape}; "
                "the two files come from different models: save the model again."
            )
        if a.dtype.kind != "f" or not np.isfinite(a).all():
            raise CheckpointError(
                f"{path}: {name} is not all finite floats (dtype {a.dtype}); the file is "
                f"{corrupt_hint}: save the model again."
            )
    return arrays


def write_checkpoint(json_path: Path, npz_path: Path, doc: dict, arrays: dict) -> None:
    """Write `doc` as `json_path` and `arrays` as `npz_path`, each to a temporary name in the
    same folder first and moved into place (`os.replace`) only once both are complete: a run
    killed while saving leaves the previous model as it was, never a half-written file.

    The weights are replaced first, then the JSON; a load between the two moves fails its
    shape check or reads the new weights with the old metadata.
    """
    json_path.parent.mkdir(parents=True, exist_ok=True)
    tmp_npz = npz_path.with_name(npz_path.name + ".tmp")
    tmp_json = json_path.with_name(json_path.name + ".tmp")
    try:
        with open(tmp_npz, "wb") as f:  # a file object: np.savez adds no second suffix
            np.savez(f, **arrays)
        tmp_json.write_text(json.dumps(doc, indent=1) + "\n")
        os.replace(tmp_npz, npz_path)
        os.replace(tmp_json, json_path)
    finally:
        for tmp in (tmp_npz, tmp_json):
            tmp.unlink(missing_ok=True)
