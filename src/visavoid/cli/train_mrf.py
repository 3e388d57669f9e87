"""`visavoid train mrf`: the single-image MRF paper's region model on labelled images.

Renders labelled images with the aerial robot in the outdoor worlds (or reads a labelled
folder in the CamVid layout) and splits them three ways **by world instance** (a world
name and seed: its renders share the layout, the obstacles and the light), per world:
train, validation and test (`--val-fraction`, `--test-fraction`, of the instances). It fits
the L1 logistic classifiers per class (and band) on the training images, chooses the MRF's
coupling and prior from the `--coupling` and `--prior-log-odds` candidates by the mean F1
over the classes on all validation images, saves the model with the chosen settings (its
`params` in `OUT.json`), and only then reads the test images, once: Table I's per-class
pixel precision and recall of chance, the local classifier and the full MRF, over all test
images (the headline) and, as the paper counts, over the images showing each class; the
3x5 cell precision-recall curve of the paper's Figure 6; and, with the spiking network, its
spikes and energy per image.

The L1 strength is not chosen on held-out images: the non-zero budget sets it on the
training cells (`RegionClassifier`'s sweep). With `--labelled` the folder's val split is
the test split and the validation images are blocks of 8 consecutive files of its train
split.

Example:
    visavoid train mrf --images 240 --out models/mrf
    visavoid train mrf --images 240 --coupling 0.4 --prior-log-odds 0 --out models/mrf-fixed
"""

from __future__ import annotations

import json
import math
import time
import warnings
from pathlib import Path

import numpy as np

from visavoid.errors import ConfigError, InputNotFoundError
from visavoid.mrf.metrics import class_scores, markdown_rows

#: the outdoor worlds the images are rendered in, shared out in turn
WORLDS = ("trees", "poles", "fences", "buildings")
#: renders per world instance (fewer when a world would otherwise get under 3 instances)
RENDERS_PER_INSTANCE = 8
#: what the MRF's settings are chosen by, on the validation images
CRITERION = "mean pixel F1 over the classes, all validation images"


def candidates(flag: str, value) -> tuple[float, ...]:
    """The candidate values of a numeric option: a number, or comma-separated numbers.

    >>> candidates("--coupling", "0.2, 0.4"), candidates("--coupling", 0.4)
    ((0.2, 0.4), (0.4,))
    """
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        out = (float(value),)
    else:
        try:
            out = tuple(float(v) for v in str(value).split(",") if v.strip())
        except ValueError:
            out = ()
    if not out or not all(math.isfinite(v) for v in out):
        raise ConfigError(
            f"{flag} takes a number or comma-separated numbers, e.g. 0.2,0.4. Got {value!r}."
        )
    if len(set(out)) != len(out):
        raise ConfigError(f"{flag} lists a value twice: {value!r}; give each candidate once.")
    return out


def split_images(data, *, instances, val_fraction, test_fraction, seed, strata=None):
    """(train, validation, test) `LabelledImages` and a JSON-able record of the split.

    Every image of an instance goes to one part (`images.instance_split`).
    """
    from visavoid.mrf.images import instance_split

    parts = instance_split(
        instances,
        val_fraction=val_fraction,
        test_fraction=test_fraction,
        seed=seed,
        strata=strata,
    )
    record = {"by": "world instance", "seed": seed}
    for name, idx in zip(("train", "validation", "test"), parts, strict=True):
        record[name] = {
            "images": len(idx),
            "instances": sorted({instances[i] for i in idx}),
        }
    return (*(data.subset(idx) for idx in parts), record)


def choose_on_validation(model, features, truth, couplings, priors, *, cell_px, shape) -> dict:
    """Set the model's MRF coupling and prior to the candidates that score best on the
    validation images, and return the record of the choice.

    Each (coupling, prior) pair is scored by `metrics.mean_f1` of its MRF labels over all
    the validation images (`CRITERION`); the first best in the order given is kept (ties go
    to the earlier pair). The local probabilities are computed once.

    Args:
        model: a fitted `RegionMRF`; its `coupling` and `prior_log_odds` are set.
        features: per validation image, its (h, w, F) cell features.
        truth: (N, C, H, W) bool true pixel maps of the validation images.
        couplings, priors: the candidates (with spiking inference, whose coupling is its
            network's, give one coupling).
        cell_px, shape: the model's cell size and the image (H, W), px.

    Returns:
        `{"criterion", "candidates": [{"coupling", "prior_log_odds", "mean_f1"}, ...],
        "chosen": {"coupling", "prior_log_odds", "mean_f1"}}`.
    """
    from visavoid.errors import ConvergenceWarning
    from visavoid.mrf.metrics import cells_to_pixels, mean_f1

    classes = model.classes_
    if not np.asarray(truth).any():
        raise ConfigError(
            f"The {len(truth)} validation images show none of the classes {list(classes)}, so "
            "no setting can be chosen on them; render more --images or raise --val-fraction."
        )
    probability = [model.predict_proba(f) for f in features]
    tried, best = [], None
    for coupling in couplings:
        for prior in priors:
            model.set_params(coupling=float(coupling), prior_log_odds=float(prior))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                cells = np.stack([model.smooth(p)[1] for p in probability])
            row = class_scores(
                cells_to_pixels(cells, cell_px, shape), truth, classes, only_images_with_class=False
            )
            entry = {
                "coupling": coupling,
                "prior_log_odds": prior,
                "mean_f1": mean_f1(row, classes),
            }
            tried.append(entry)
            if best is None or entry["mean_f1"] > best["mean_f1"]:
                best = entry
    model.set_params(coupling=best["coupling"], prior_log_odds=best["prior_log_odds"])
    return {"criterion": CRITERION, "candidates": tried, "chosen": dict(best)}


def score_images(model, features, truth, train_truth, *, cell_px, shape):
    """Table I rows of one split, over all its images and over the images with each class.

    Returns:
        (rows over all images, rows over the images with the class, the `HeldOutMaps`,
        the local and MRF pixel maps). Rows: "chance" (its exact expectation from the
        training class frequencies, `metrics.chance_scores`), "local only", "local only,
        prior P" (the local labels at the MRF's prior, when it is not 0) and "full MRF
        (INFERENCE)".
    """
    from visavoid.errors import ConvergenceWarning
    from visavoid.mrf.metrics import cells_to_pixels, chance_scores, held_out_maps

    classes, prior = model.classes_, model.prior_log_odds
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        held = held_out_maps(model, features, prior)
    maps = {"local only": cells_to_pixels(held.local, cell_px, shape)}
    if prior:  # what the prior alone buys
        maps[f"local only, prior {prior:g}"] = cells_to_pixels(held.shifted, cell_px, shape)
    maps[f"full MRF ({model.inference})"] = cells_to_pixels(held.smoothed, cell_px, shape)
    tables = []
    for only in (False, True):
        rows = {"chance": chance_scores(train_truth, truth, classes, only_images_with_class=only)}
        for name, px in maps.items():
            rows[name] = class_scores(px, truth, classes, only_images_with_class=only)
        tables.append(rows)
    return tables[0], tables[1], held, maps


def _data(cfg):
    """(train, validation, a function that reads the test images, source text, split
    record) of the configured images: the test images are read when the choice is made."""
    from visavoid.mrf.images import (
        file_blocks,
        load_labelled_folder,
        render_labelled_images,
        world_instance,
    )

    if cfg.labelled is not None:
        if not Path(cfg.labelled).is_dir():
            raise InputNotFoundError(
                f"--labelled {cfg.labelled} is not a folder: give a labelled image folder in "
                "the CamVid layout (train/, trainannot/, val/, valannot/)."
            )
        folder = load_labelled_folder(cfg.labelled, "train")
        blocks = file_blocks(folder.names)
        train, val, _, record = split_images(
            folder, instances=blocks, val_fraction=cfg.val_fraction, test_fraction=0.0,
            seed=cfg.seed,
        )  # fmt: skip
        record["by"] = "blocks of 8 consecutive files of the train folder; test: its val folder"
        record["test"] = {"images": None, "instances": ["the val folder"]}

        def read_test():
            test = load_labelled_folder(cfg.labelled, "val")
            record["test"]["images"] = len(test)
            return test

        source = f"{cfg.labelled} (validation: {len(val)} of its train images, in blocks of 8)"
        return train, val, read_test, source, record
    if cfg.images < 10:
        raise ConfigError(
            f"--images must be at least 10 (world instances to fit, validate and test on). Got "
            f"{cfg.images}."
        )
    if cfg.image_height < 24 or cfg.image_height % 3:
        raise ConfigError(
            f"--image-height must be a multiple of 3 and at least 24 (the width is 4/3 of "
            f"it). Got {cfg.image_height}."
        )
    size = (cfg.image_height, cfg.image_height * 4 // 3)
    per_world = cfg.images // len(WORLDS)
    per_instance = max(1, min(RENDERS_PER_INSTANCE, per_world // 3))
    sim = render_labelled_images(
        cfg.images, WORLDS, seed=cfg.seed, size=size, per_world=per_instance,
        randomize=cfg.randomize,
    )  # fmt: skip
    instances = [world_instance(n) for n in sim.names]
    train, val, test, record = split_images(
        sim, instances=instances, val_fraction=cfg.val_fraction,
        test_fraction=cfg.test_fraction, seed=cfg.seed, strata=sim.groups,
    )  # fmt: skip
    record |= {"val_fraction": cfg.val_fraction, "test_fraction": cfg.test_fraction,
               "renders_per_instance": per_instance}  # fmt: skip
    source = (
        f"{cfg.images} rendered{' domain-randomised' if cfg.randomize else ''} images of "
        f"{size[1]}x{size[0]} (seed {cfg.seed}, up to "
        f"{per_instance} per world instance), split by world instance per world "
        f"({len(record['train']['instances'])}/{len(record['validation']['instances'])}/"
        f"{len(record['test']['instances'])} instances)"
    )
    return train, val, lambda: test, source, record


def run(cfg) -> dict:
    """Fit, choose on validation, save, score the test images; return the report (also
    written to `OUT.report.json`)."""
    from visavoid.mrf.filter_bank import FilterBankConfig
    from visavoid.mrf.metrics import (
        any_cell_pr_curve,
        class_masks,
        paper_rows,
        plot_pr_curves,
    )
    from visavoid.mrf.region_mrf import RegionMRF

    if cfg.init is not None or cfg.photos is not None:
        return fine_tune(cfg)
    classes = tuple(c.strip() for c in cfg.classes.split(",") if c.strip())
    if not classes:
        raise ConfigError("--classes is empty; name obstacle classes, e.g. tree,fence,pole.")
    if cfg.cardinality < 0:
        raise ConfigError(f"--cardinality must be 0 (full) or at least 2. Got {cfg.cardinality}.")
    if cfg.cell_px < 2:
        raise ConfigError(f"--cell-px must be at least 2. Got {cfg.cell_px}.")
    fractions = [("--val-fraction", cfg.val_fraction)]
    if cfg.labelled is None:  # a labelled folder is tested on its own val split
        fractions.append(("--test-fraction", cfg.test_fraction))
    for flag, f in fractions:
        if not (isinstance(f, (int, float)) and 0 < f < 1):
            raise ConfigError(f"{flag} must be in (0, 1), a share of the instances. Got {f}.")
    if cfg.labelled is None and cfg.val_fraction + cfg.test_fraction >= 1:
        raise ConfigError(
            f"Got {cfg.val_fraction} for --val-fraction and {cfg.test_fraction} for "
            "--test-fraction; their sum must be below 1 to leave world instances for training."
        )
    couplings = candidates("--coupling", cfg.coupling)
    priors = candidates("--prior-log-odds", cfg.prior_log_odds)
    if any(c < 0 for c in couplings):
        raise ConfigError(f"--coupling must be at least 0. Got {cfg.coupling!r}.")
    if cfg.inference == "spiking":
        couplings = couplings[:1]  # the spiking network's coupling is its own

    t0 = time.perf_counter()
    train, val, read_test, source, split_record = _data(cfg)
    n_test = split_record["test"]["images"]
    for name, n in (("validation", len(val)), ("test", n_test), ("training", len(train))):
        if n == 0:
            raise ConfigError(
                f"No {name} images: {source} leaves none; render more --images (each world "
                "needs 3 world instances) or raise the fractions."
            )
    t_data = time.perf_counter() - t0
    tested = "the test images of its val folder" if n_test is None else f"{n_test} test images"
    print(f"mrf: {len(train)} training and {len(val)} validation images, {tested}, from "
          f"{source} ({t_data:.1f} s)", flush=True)  # fmt: skip
    model = RegionMRF(
        classes,
        filter_bank=FilterBankConfig(cell_px=(cfg.cell_px, cfg.cell_px))
        if cfg.cell_px != 8
        else None,
        bands=cfg.bands,
        max_nonzero=cfg.max_nonzero or None,
        max_samples=cfg.max_samples or None,
        cardinality=cfg.cardinality or None,
        coupling=couplings[0],
        inference=cfg.inference,
        prior_log_odds=priors[0],
        seed=cfg.seed,
    )
    t1 = time.perf_counter()
    bank = model.filter_bank_
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # constant models of empty bands
        model.fit(bank.transform(train.images), list(train.labels))
    fit_s = time.perf_counter() - t1
    cell = bank.config.cell_px
    shape = train.labels.shape[1:]
    train_truth = class_masks(train.labels, classes)

    # every choice on the validation images; the test images are not read before it is made
    val_truth = class_masks(val.labels, classes)
    f_val = bank.transform(val.images)
    selection = choose_on_validation(
        model, f_val, val_truth, couplings, priors, cell_px=cell, shape=shape
    )
    val_all, val_with, _, _ = score_images(
        model, f_val, val_truth, train_truth, cell_px=cell, shape=shape
    )
    json_path, _ = model.save(cfg.out)  # the chosen coupling and prior are its params
    chosen = selection["chosen"]
    print(f"mrf: chosen on {len(val)} validation images ({CRITERION}): coupling "
          f"{chosen['coupling']:g}, prior {chosen['prior_log_odds']:g} (mean F1 "
          f"{chosen['mean_f1']:.3f} of {len(selection['candidates'])} candidates)",
          flush=True)  # fmt: skip

    # the test figures, once, from the chosen configuration
    test = read_test()
    truth = class_masks(test.labels, classes)
    f_test = bank.transform(test.images)
    rows, rows_with, held, maps = score_images(
        model, f_test, truth, train_truth, cell_px=cell, shape=shape
    )
    mrf_name = f"full MRF ({cfg.inference})"
    curves = {k: any_cell_pr_curve(maps[k], truth) for k in ("local only", mrf_name)}
    figure = plot_pr_curves(
        json_path.with_name(json_path.stem + ".cell-pr.png"),
        curves,
        title="3x5 cells over the lower half, any obstacle (the paper's Figure 6)",
    )
    paper = paper_rows(classes, bands=cfg.bands)
    report = {
        "source": source,
        "classes": list(classes),
        "train_images": len(train),
        "val_images": len(val),
        "test_images": len(test),
        "splits": split_record,
        "bands": cfg.bands,
        "cell_px": cfg.cell_px,
        "max_nonzero": int(model.local_.n_nonzero_.max()),
        "max_unique_nonzero": int(model.local_.n_unique_nonzero_.max()),
        "inference": cfg.inference,
        "coupling": model.coupling,
        "prior_log_odds": model.prior_log_odds,
        "data_s": round(t_data, 1),
        "fit_s": round(fit_s, 1),
        "median_inference_ms": round(held.median_inference_ms, 2),
        "table": rows,
        "table_with_class": rows_with,
        "chance_method": "exact expectation of a labelling drawn per pixel from the training class "
        "frequencies: precision = the class's share of the scored pixels, recall = its "
        "training share",
        "validation": {
            **selection,
            "images": len(val),
            "table": val_all,
            "table_with_class": val_with,
        },
        "paper": paper,
        "cell_pr": {k: v.to_dict() for k, v in curves.items()},
        "spikes_per_image": held.spikes or None,
        "energy_j_per_image": held.energy_j or None,
        "selected_features": model.selected_features(),
        "figures": [str(figure)],
    }
    json_path.with_name(json_path.stem + ".report.json").write_text(
        json.dumps(report, indent=1) + "\n"
    )
    _print_tables(report, classes)
    if held.spikes:
        print(f"spiking: {held.mean_spikes:.0f} spikes, {held.mean_energy_j * 1e6:.2f} µJ per "
              f"image on average")  # fmt: skip
    avg = rows[mrf_name]["average"]
    print(
        f"mrf: fitted in {report['fit_s']} s; {mrf_name} average precision "
        f"{100 * (avg['precision'] or 0):.1f} %, recall {100 * (avg['recall'] or 0):.1f} % "
        f"over all {len(test)} test images -> {json_path}"
    )
    return report


def fine_tune(cfg) -> dict:
    """`--init MODEL --photos DIR`: fine-tune the region model on `--photo-count` real
    photos (blocked/free, or with per-pixel labels), score the folder's other photos before
    and after, save the model (with the photos' names) and its policy config."""
    import shutil

    from visavoid.core.config import policy_config_path
    from visavoid.data.photos import choose_photos, read_photos
    from visavoid.errors import ConvergenceWarning
    from visavoid.evaluation.real_images import score_model
    from visavoid.mrf.fine_tune import fine_tuned, labelled_cells, photo_cell_labels
    from visavoid.mrf.policy import DEFAULT_MASKS
    from visavoid.mrf.region_mrf import RegionMRF

    if cfg.init is None or cfg.photos is None:
        raise ConfigError(
            "Fine-tuning the region model needs both --init (the model to start from, e.g. "
            "one trained on rendered images) and --photos (the real photos)."
        )
    if cfg.labelled is not None:
        raise ConfigError("--photos fine-tunes on photos alone: leave out --labelled.")
    photos = read_photos(cfg.photos)
    model = RegionMRF.load(cfg.init)
    n = len(photos)
    if photos.layout == "blocked-free":
        used = choose_photos(photos.labels, cfg.photo_count, cfg.seed)
    else:
        if not 1 <= cfg.photo_count < n:
            raise ConfigError(f"--photo-count must be in 1..{n - 1} for {cfg.photos}.")
        used = np.sort(np.random.default_rng(cfg.seed).permutation(n)[: cfg.photo_count])
    rest = np.setdiff1d(np.arange(n), used)

    def figure(path) -> dict:
        res = score_model(path, photos.subset(rest), source=cfg.photos)
        if photos.layout == "labelled":
            return res["table_one"]["rows"]
        return {k: res["summary"][k] for k in ("auc", "accuracy")}

    before = figure(cfg.init)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        if photos.layout == "labelled":
            feats, labs = labelled_cells(
                model, [photos.images[i] for i in used], [photos.pixel_labels[i] for i in used]
            )
            known = None
        else:
            forward = next(m for m in DEFAULT_MASKS if m.manoeuvre == "forward")
            cells = [photo_cell_labels(model, photos.images[i], bool(photos.labels[i]), forward)
                     for i in used]  # fmt: skip
            feats, labs, known = (list(v) for v in zip(*cells, strict=True))
        tuned = fine_tuned(model, feats, labs, known, strength=cfg.strength)
    seconds = round(time.perf_counter() - t0, 1)
    names = [photos.names[i] for i in used]
    tuned.meta_ = {
        **getattr(model, "meta_", {}),
        "init": str(cfg.init),
        "photos": {"folder": str(cfg.photos), "used": names, "seed": cfg.seed},
        "strength": cfg.strength,
    }
    json_path, _ = tuned.save(cfg.out)
    saved_policy = policy_config_path(cfg.init)
    if saved_policy.exists():  # the policy the initial model ran with drives this one
        shutil.copyfile(saved_policy, policy_config_path(cfg.out))
    after = figure(cfg.out)
    report = {
        "init": str(cfg.init),
        "photos": str(cfg.photos),
        "layout": photos.layout,
        "photos_used": names,
        "photo_count": len(used),
        "photos_not_used": len(rest),
        "broken": photos.broken,
        "strength": cfg.strength,
        "seconds": seconds,
        "not_used_before": before,
        "not_used_after": after,
        "notes": [
            "not_used_*: the folder's photos not used for fine-tuning, scored by the initial "
            "and the fine-tuned model (blocked/free: ROC AUC and accuracy of the forward "
            "mask's test; labelled: Table I over all of them)"
        ],
    }
    json_path.with_name(json_path.stem + ".report.json").write_text(
        json.dumps(report, indent=1, default=float) + "\n"
    )
    if photos.layout == "blocked-free":
        change = f"ROC AUC {before['auc']} -> {after['auc']}"
    else:
        change = "Table I in the report"
    print(
        f"mrf: fine-tuned on {len(used)} photos of {cfg.photos} in {seconds} s; on the "
        f"{len(rest)} not used, {change} -> {json_path}"
    )
    return report


def _print_tables(report: dict, classes) -> None:
    """The candidates, the validation table and the two test tables, as markdown."""
    v = report["validation"]
    print(f"\nValidation ({v['images']} images): {v['criterion']} per candidate")
    print("| coupling J | prior, nats | mean F1 |\n|---|---|---|")
    for c in v["candidates"]:
        mark = " (chosen)" if c == v["chosen"] else ""
        print(f"| {c['coupling']:g} | {c['prior_log_odds']:g} | {c['mean_f1']:.3f}{mark} |")
    print(f"\nTable I on the {v['images']} validation images, all images, chosen settings:")
    print(markdown_rows(v["table"], classes))
    n = report["test_images"]
    print(f"\nTable I on the {n} test images, over all test images (the headline):")
    print(markdown_rows(report["table"], classes))
    print(f"\nTable I on the {n} test images, class c only over the test images showing c "
          "(the paper's count), with the paper's rows:")  # fmt: skip
    print(markdown_rows({**report["table_with_class"], **report["paper"]}, classes))
