"""CNN pilot files: `PATH.json` (format, key order, "params": the pilot's `CNNConfig` as
JSON, history, class counts, meta) beside `PATH.npz` (the network's weights, one array per
tensor), no pickle.

`CNNPilot.save` and `CNNPilot.load` are `save_pilot` and `load_pilot`. Parameters retired
since a model was saved (`RETIRED_PARAMS`: training settings inference does not read) are
dropped on loading, so every saved model still loads and drives.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import torch

from visavoid.core.checkpoint import checkpoint_paths, read_json, read_npz, write_checkpoint
from visavoid.errors import CheckpointError
from visavoid.fumebot.cnn_nets import build_network
from visavoid.robot.fumebot_keys import KEYS

if TYPE_CHECKING:
    from visavoid.fumebot.cnn import CNNPilot

FORMAT = "visavoid-cnn"
FORMAT_VERSION = 1
#: parameters of models saved before their option was retired: `ray_quantile` (the ray
#: head's pinball loss, `--ray-quantile`, measured no help), a training setting only
RETIRED_PARAMS = ("ray_quantile",)


def save_pilot(pilot: CNNPilot, path) -> tuple[Path, Path]:
    """Write `PATH.json` and `PATH.npz` of a trained `pilot`; a run killed while saving
    keeps the previous model (both files) as it was."""
    pilot._check_fitted()
    json_path, npz_path = checkpoint_paths(path)
    state = {k: v.detach().cpu().numpy() for k, v in pilot.net_.state_dict().items()}
    doc = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "keys": list(KEYS),
        "params": pilot.params(),
        "history": pilot.history_,
        "class_counts": pilot.class_counts_,
        "meta": pilot.meta_,
    }
    write_checkpoint(json_path, npz_path, doc, {k.replace(".", "/"): v for k, v in state.items()})
    return json_path, npz_path


def load_pilot(cls: type[CNNPilot], path) -> CNNPilot:
    """A `cls` read from the files `save_pilot` wrote, every array's name and shape checked.

    Raises:
        CheckpointError: missing, foreign or corrupt files, or weights of another model.
    """
    json_path, npz_path = checkpoint_paths(path)
    doc = read_json(json_path, "CNNPilot")
    if doc.get("format") != FORMAT:
        raise CheckpointError(
            f"{json_path}: not a visavoid CNN model (format {doc.get('format')!r}); "
            f"train one with `visavoid train cnn`."
        )
    if doc.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{json_path}: format version {doc.get('format_version')!r}, this code reads "
            f"{FORMAT_VERSION}; upgrade visavoid or train the model again."
        )
    if doc.get("keys") != list(KEYS):
        raise CheckpointError(f"{json_path}: key order {doc.get('keys')}, expected {KEYS}.")
    params = dict(doc.get("params") or {})
    for name in RETIRED_PARAMS:
        params.pop(name, None)
    try:
        model = cls(**params)  # checked by its `CNNConfig`; a field missing takes its default
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"{json_path}: bad parameters ({e}); train it again.") from None
    net = build_network(
        model.arch,
        model.in_channels,
        model.memory,
        model.side_outputs,
        model.ray_outputs,
        model.ray_columns,
    )
    shapes = {k.replace(".", "/"): tuple(v.shape) for k, v in net.state_dict().items()}
    arrays = read_npz(npz_path, shapes, json_path)
    net.load_state_dict({k.replace("/", "."): torch.from_numpy(v) for k, v in arrays.items()})
    net.eval()
    model.net_ = net
    model.history_ = list(doc.get("history") or [])
    model.class_counts_ = dict(doc.get("class_counts") or {})
    model.meta_ = dict(doc.get("meta") or {})
    return model
