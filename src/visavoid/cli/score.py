"""Score a saved single-image model (the FumeBot CNN, the region model) on a folder of real
photos, and write `results.json` and `report.html`.

Example:
    visavoid score --model runs/keys/pilot --photos ../shared/data/jetbot-blocked-free \
        --out score/cnn-jetbot
    visavoid score --model models/mrf --photos ../shared/data/camvid-160x120/val \
        --out score/mrf-camvid

Blocked/free photos (`PHOTOS/blocked/`, `PHOTOS/free/`: the JetBot layout) give the ROC
AUC of the model's "obstacle ahead" score (the CNN: 1 - P(W); the region model: the share
of obstacle in the forward manoeuvre's mask), its accuracy at its own decision (the CNN:
it would not press W; the region model: forward is not safe) and the photos it gets most
wrong. Images with per-pixel class labels (`--labels`, or a sibling folder named
`PHOTOSannot`: the CamVid layout) give the region model's Table I over all the images.
Files that do not decode (published photo sets hold 0-byte JPEGs) are counted, listed and
skipped. The model is scored with the policy config saved beside it (`visavoid configure`).
"""

from __future__ import annotations

import shlex
import time
from dataclasses import dataclass
from pathlib import Path

from visavoid.cli._args import check_count, check_out_folder, opt, progress_opt
from visavoid.errors import ConfigError, OutputExistsError


@dataclass
class Config:
    model: Path | None = opt(
        None, "a single-image model: written by `visavoid train cnn` or `visavoid train mrf`"
    )
    photos: Path | None = opt(
        None,
        "the photo folder: blocked/ and free/ inside it (the JetBot layout), or images with "
        "per-pixel labels (--labels)",
    )
    labels: Path | None = opt(
        None,
        "the folder of class-index PNGs of the photos' names (the CamVid layout); default: "
        "the photo folder's sibling PHOTOSannot/ when it exists",
    )
    out: Path = opt(Path("visavoid-score"), "folder for results.json, report.html, figures")
    wrong: int = opt(8, "the most wrong photos of each class shown in the report")
    overwrite: bool = opt(False, "write into an --out that already holds files")
    progress: bool = progress_opt()


def run(cfg: Config) -> dict:
    """Read the photos, score the model, write the outputs; print and return the results."""
    from visavoid.data.photos import read_photos
    from visavoid.evaluation.real_images import (
        OUTPUTS,
        score_model,
        summary_line,
        without_tuned_photos,
        write_outputs,
    )

    if cfg.model is None:
        raise ConfigError("Name the model: --model PATH (`visavoid train cnn` or `train mrf`).")
    if cfg.photos is None:
        raise ConfigError(
            "Name the photo folder: --photos DIR (blocked/ and free/ inside it, or images "
            "with --labels DIR)."
        )
    check_count("--wrong", cfg.wrong, 0, 1000, "photos shown per class")
    check_out_folder(cfg.out)
    if cfg.out.is_dir() and any(cfg.out.iterdir()) and not cfg.overwrite:
        raise OutputExistsError(
            f"--out {cfg.out} already exists and holds files; pass --overwrite to write into "
            "it, or another --out."
        )
    t0 = time.perf_counter()
    photos = read_photos(cfg.photos, cfg.labels)
    counts = photos.counts()
    print(f"score: {counts['photos']} photos read from {cfg.photos} ({photos.layout} layout), "
          f"{counts['broken']} broken", flush=True)  # fmt: skip
    for name, reason in photos.broken:
        print(f"  broken: {name}: {reason}")
    photos, left_out = without_tuned_photos(cfg.model, photos, cfg.photos)
    if left_out:
        print(f"score: {len(left_out)} photos left out: the model was fine-tuned on them")
    results = score_model(
        cfg.model,
        photos,
        source=cfg.photos,
        n_wrong=cfg.wrong,
        progress=cfg.progress,
        left_out=left_out,
    )
    results["seconds"] = round(time.perf_counter() - t0, 1)
    command = shlex.join(["visavoid", "score", "--model", str(cfg.model), "--photos",
                          str(cfg.photos), *(["--labels", str(cfg.labels)] if cfg.labels else []),
                          "--out", str(cfg.out)])  # fmt: skip
    for name in OUTPUTS:  # --overwrite: no figure of an earlier run is left beside these
        (cfg.out / name).unlink(missing_ok=True)
    write_outputs(results, photos, cfg.out, command=command)
    if "table_one" in results:
        print(results["table_one"]["markdown"])
    print(f"score: {summary_line(results)} -> {cfg.out / 'report.html'}")
    return results
