"""`visavoid train mrf`: the single-image MRF paper's region model on labelled images.

Renders labelled images with the aerial robot in the outdoor worlds (or reads a labelled
folder in the CamVid layout), fits the L1 logistic classifiers per class (and band), and
scores the local classifier and the full MRF on the held-out images: Table I's per-class
pixel precision and recall for this model, the 3x5 cell precision-recall curve of the
paper's Figure 6, and, with the spiking network, its spikes and energy per image.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from pathlib import Path

import numpy as np

from visavoid.errors import ConfigError, InputNotFoundError

TABLE_CLASSES = ("tree", "building", "fence", "pole")


def class_scores(pred_px: np.ndarray, truth_px: np.ndarray, classes) -> dict:
    """Table I scores of (N, C, H, W) predicted pixel maps against the truth.

    Per class (on the images whose truth shows it), the average over the classes shown (an
    undefined precision counting 0) and the OR-combined map against every obstacle pixel.
    """
    from visavoid.mrf.metrics import per_class_precision_recall, precision_recall

    per = per_class_precision_recall(pred_px, truth_px, classes, only_images_with_class=True)
    out = {k: v.to_dict() for k, v in per.items()}

    def zero(x):
        return 0.0 if math.isnan(x) else x

    shown = [per[c] for c in classes if per[c].tp + per[c].fn]
    out["average"] = {
        "precision": float(np.mean([zero(v.precision) for v in shown])) if shown else None,
        "recall": float(np.mean([v.recall for v in shown])) if shown else None,
    }
    out["any"] = precision_recall(pred_px.any(axis=1), truth_px.any(axis=1)).to_dict()
    return out


def markdown_rows(rows: dict, classes) -> str:
    """`rows` (name -> `class_scores`) as a markdown table of percent."""

    def pct(v):
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * v:.1f}"

    head = ["algorithm"] + [f"{c} {k}" for c in (*classes, "average", "any") for k in "PR"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, s in rows.items():
        cells = [name]
        for c in (*classes, "average", "any"):
            cells += [pct(s[c].get("precision")), pct(s[c].get("recall"))]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def run(cfg) -> dict:
    """Fit, score and save; return the report (also written to `OUT.report.json`)."""
    from visavoid.errors import ConvergenceWarning
    from visavoid.mrf.filter_bank import FilterBankConfig
    from visavoid.mrf.images import (
        load_labelled_folder,
        render_labelled_images,
        train_val_split,
    )
    from visavoid.mrf.metrics import cell_pr_curve, cells_to_pixels, plot_pr_curves
    from visavoid.mrf.region_mrf import RegionMRF, class_value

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

    truth = np.stack([test.labels == int(class_value(c)) for c in classes], axis=1)
    cell = bank.config.cell_px
    shape = test.labels.shape[1:]
    from visavoid.mrf.region_mrf import shift_log_odds

    local, shifted, smoothed, spikes, energy, infer_ms = [], [], [], [], [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        for f in f_test:
            t = time.perf_counter()
            out = model.predict(f)
            infer_ms.append(1e3 * (time.perf_counter() - t))
            local.append(out.local_labels)
            shifted.append(shift_log_odds(out.probability, cfg.prior_log_odds) >= 0.5)
            smoothed.append(out.labels)
            if out.n_spikes is not None:
                spikes.append(out.n_spikes)
                energy.append(out.energy_pj * 1e-12)
    local_px = cells_to_pixels(np.stack(local), cell, shape)
    mrf_px = cells_to_pixels(np.stack(smoothed), cell, shape)
    mrf_name = f"full MRF ({cfg.inference})"
    rows = {"local only": class_scores(local_px, truth, classes)}
    if cfg.prior_log_odds:  # the local labels at the MRF's prior: what the prior alone buys
        mrf_name += f", prior {cfg.prior_log_odds:g}"
        rows[f"local only, prior {cfg.prior_log_odds:g}"] = class_scores(
            cells_to_pixels(np.stack(shifted), cell, shape), truth, classes
        )
    rows[mrf_name] = class_scores(mrf_px, truth, classes)
    curves = {
        "local only": cell_pr_curve(local_px.any(axis=1), truth.any(axis=1)),
        mrf_name: cell_pr_curve(mrf_px.any(axis=1), truth.any(axis=1)),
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
        "median_inference_ms": round(float(np.median(infer_ms)), 2),
        "table": rows,
        "cell_pr": {k: v.to_dict() for k, v in curves.items()},
        "spikes_per_image": spikes or None,
        "energy_j_per_image": energy or None,
        "selected_features": model.selected_features(),
        "figures": [str(figure)],
    }
    json_path.with_name(json_path.stem + ".report.json").write_text(
        json.dumps(report, indent=1) + "\n"
    )
    print(markdown_rows(rows, classes))
    if spikes:
        print(f"spiking: {np.mean(spikes):.0f} spikes, {np.mean(energy) * 1e6:.2f} µJ per image "
              f"on average")  # fmt: skip
    avg = rows[mrf_name]["average"]
    print(
        f"mrf: fitted in {report['fit_s']} s; {mrf_name} average precision "
        f"{100 * (avg['precision'] or 0):.1f} %, recall {100 * (avg['recall'] or 0):.1f} % "
        f"-> {json_path}"
    )
    return report
