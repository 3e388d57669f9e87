"""Checkpoint files shared by the models: `PATH.json` (hyperparameters, metadata) beside
`PATH.npz` (plain float arrays), read without pickle and checked with errors that name the
file and the fix."""

from __future__ import annotations

import json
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


def read_npz(
    path: Path, shapes: dict[str, tuple], json_path: Path, *, corrupt_hint: str = "corrupt"
) -> dict[str, np.ndarray]:
    """The arrays of `path`, exactly the names and shapes of `shapes`, all finite floats.

    Raises:
        CheckpointError: the file is missing or unreadable, or an array is missing, extra,
            of another shape, or not finite.
    """
    if not path.is_file():
        raise CheckpointError(
            f"{path} not found: the weights belong beside {json_path.name}; copy both files "
            "together, or save the model again."
        )
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {name: z[name] for name in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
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
