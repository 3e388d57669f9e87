"""`visavoid train mrf`: the single-image MRF paper's region model on labelled images.

Renders labelled images with the aerial robot in the outdoor worlds (or reads a labelled
folder in the CamVid layout), fits the L1 logistic classifiers per class (and band), and
scores the local classifier and the full MRF on the held-out images: Table I's per-class
pixel precision and recall for this model, the 3x5 cell precision-recall curve of the
paper's Figure 6, and, with the spiking network, its spikes and energy per image.
"""

from __future__ import annotations

import json
import time
import warnings
from pathlib import Path

from visavoid.errors import ConfigError, InputNotFoundError
from visavoid.mrf.metrics import class_scores, markdown_rows


def run(cfg) -> dict:
    """Fit, score and save; return the report (also written to `OUT.report.json`)."""
    from visavoid.errors import ConvergenceWarning
    from visavoid.mrf.filter_bank import FilterBankConfig
    from visavoid.mrf.images import (
        load_labelled_folder,
        render_labelled_images,
        train_val_split,
    )
    from visavoid.mrf.metrics import (
        any_cell_pr_curve,
        cells_to_pixels,
        class_masks,
        held_out_maps,
        plot_pr_curves,
    )
    from visavoid.mrf.region_mrf import RegionMRF

    classes = tuple(c.strip() for c in cfg.classes.split(",") if c.strip())
    if not classes:
        raise ConfigError("--classes is empty; name obstacle classes, e.g. tree,fence,pole.")
    if cfg.cardinality < 0:
        raise ConfigError(f"--cardinality must be 0 (full) or at least 2. Got {cfg.cardinality}.")
    t0 = time.perf_counter()
    if cfg.labelled is not None:
        if not Path(cfg.labelled).is_dir():
            raise InputNotFoundError(
                f"--labelled {cfg.labelled} is not a folder: give a labelled image folder in "
                "the CamVid layout (train/, trainannot/, val/, valannot/)."
            )
        train = load_labelled_folder(cfg.labelled, "train")
        test = load_labelled_folder(cfg.labelled, "val")
        source = str(cfg.labelled)
    else:
        if cfg.images < 10:
            raise ConfigError(
                f"--images must be at least 10 (8 to fit, 2 to test). Got {cfg.images}."
            )
        worlds = ("trees", "poles", "fences", "buildings")
        if cfg.image_height < 24 or cfg.image_height % 3:
            raise ConfigError(
                f"--image-height must be a multiple of 3 and at least 24 (the width is 4/3 of "
                f"it). Got {cfg.image_height}."
            )
        size = (cfg.image_height, cfg.image_height * 4 // 3)
        sim = render_labelled_images(cfg.images, worlds, seed=cfg.seed, size=size)
        tr, te = train_val_split(len(sim), val_fraction=0.2, seed=cfg.seed, groups=sim.groups)
        train, test = sim.subset(tr), sim.subset(te)
        source = (
            f"{cfg.images} rendered images of {size[1]}x{size[0]} (seed {cfg.seed}), "
            "80/20 per world"
        )
    t_data = time.perf_counter() - t0
    print(f"mrf: {len(train)} training and {len(test)} test images from {source} "
          f"({t_data:.1f} s)", flush=True)  # fmt: skip
    if cfg.cell_px < 2:
        raise ConfigError(f"--cell-px must be at least 2. Got {cfg.cell_px}.")
    model = RegionMRF(
        classes,
        filter_bank=FilterBankConfig(cell_px=(cfg.cell_px, cfg.cell_px))
        if cfg.cell_px != 8
        else None,
        bands=cfg.bands,
        max_nonzero=cfg.max_nonzero or None,
        max_samples=cfg.max_samples or None,
        cardinality=cfg.cardinality or None,
        coupling=cfg.coupling,
        inference=cfg.inference,
        prior_log_odds=cfg.prior_log_odds,
        seed=cfg.seed,
    )
    t1 = time.perf_counter()
    bank = model.filter_bank_
    f_train, f_test = bank.transform(train.images), bank.transform(test.images)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # constant models of empty bands
        model.fit(f_train, list(train.labels))
    fit_s = time.perf_counter() - t1
    json_path, _ = model.save(cfg.out)

    truth = class_masks(test.labels, classes)
    cell = bank.config.cell_px
    shape = test.labels.shape[1:]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        held = held_out_maps(model, f_test, cfg.prior_log_odds)
    local_px = cells_to_pixels(held.local, cell, shape)
    mrf_px = cells_to_pixels(held.smoothed, cell, shape)
    mrf_name = f"full MRF ({cfg.inference})"
    rows = {"local only": class_scores(local_px, truth, classes)}
    if cfg.prior_log_odds:  # the local labels at the MRF's prior: what the prior alone buys
        mrf_name += f", prior {cfg.prior_log_odds:g}"
        rows[f"local only, prior {cfg.prior_log_odds:g}"] = class_scores(
            cells_to_pixels(held.shifted, cell, shape), truth, classes
        )
    rows[mrf_name] = class_scores(mrf_px, truth, classes)
    curves = {
        "local only": any_cell_pr_curve(local_px, truth),
        mrf_name: any_cell_pr_curve(mrf_px, truth),
    }
    figure = plot_pr_curves(
        json_path.with_name(json_path.stem + ".cell-pr.png"),
        curves,
        title="3x5 cells over the lower half, any obstacle (the paper's Figure 6)",
    )
    report = {
        "source": source,
        "classes": list(classes),
        "train_images": len(train),
        "test_images": len(test),
        "bands": cfg.bands,
        "cell_px": cfg.cell_px,
        "max_nonzero": int(model.local_.n_nonzero_.max()),
        "max_unique_nonzero": int(model.local_.n_unique_nonzero_.max()),
        "inference": cfg.inference,
        "coupling": cfg.coupling,
        "prior_log_odds": cfg.prior_log_odds,
        "data_s": round(t_data, 1),
        "fit_s": round(fit_s, 1),
        "median_inference_ms": round(held.median_inference_ms, 2),
        "table": rows,
        "cell_pr": {k: v.to_dict() for k, v in curves.items()},
        "spikes_per_image": held.spikes or None,
        "energy_j_per_image": held.energy_j or None,
        "selected_features": model.selected_features(),
        "figures": [str(figure)],
    }
    json_path.with_name(json_path.stem + ".report.json").write_text(
        json.dumps(report, indent=1) + "\n"
    )
    print(markdown_rows(rows, classes))
    if held.spikes:
        print(f"spiking: {held.mean_spikes:.0f} spikes, {held.mean_energy_j * 1e6:.2f} µJ per "
              f"image on average")  # fmt: skip
    avg = rows[mrf_name]["average"]
    print(
        f"mrf: fitted in {report['fit_s']} s; {mrf_name} average precision "
        f"{100 * (avg['precision'] or 0):.1f} %, recall {100 * (avg['recall'] or 0):.1f} % "
        f"-> {json_path}"
    )
    return report
