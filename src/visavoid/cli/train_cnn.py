"""`visavoid train cnn`: the FumeBot CNN pilot on a key-driving dataset, split by episode
(whole drives; never frames: neighbouring frames are near-duplicates) into training,
validation and test drives. Whatever the trainer chooses (the epoch whose weights are
kept: the best on validation) it chooses on the validation drives; the test drives are
read once, by the model kept, for the report's `test_*` figures.

Example:
    visavoid train cnn --data data/keys --epochs 15 --out models/cnn
    visavoid train cnn --data data/keys --val-fraction 0.2 --test-fraction 0.2 --out models/cnn
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from visavoid.errors import ConfigError

#: the report's words for how the weights kept were chosen
CHOSEN_BY = {
    "val": "the best validation accuracy (ties: the earlier epoch)",
    "none": "the last epoch (--val-fraction 0: no validation drives, nothing chosen)",
    "frames": (
        "the last epoch (--split frames, the paper's protocol, has no validation split: "
        "its per-epoch test_accuracy is on the test frames, which choose nothing)"
    ),
}

#: the report's note on what its held-out figures are
NOTES = {
    "val": (
        "test_*: the test drives, read once, by the model kept (chosen_epoch, the best on "
        "the validation drives: val_accuracy, and per epoch in history)"
    ),
    "none": "test_*: the test drives, read once, by the last epoch's model (no validation)",
    "frames": (
        "--split frames: no validation split; test_* are random frames of the balanced "
        "set, scored every epoch (history) as the paper did, and beside near-duplicates "
        "of training frames"
    ),
}


def run(cfg) -> dict:
    """Train, test (float32 and int8) and save; return the report (`OUT.report.json`).

    The test accuracy is over the test frames as they come (mostly W: the real share of
    each key when driving), and balanced (the mean of the per-key accuracies); beside it
    the references (`reference_scores`: always W, repeating the previous key, and the
    key-switch frames). With `--split episodes` the test drives are loaded only after
    training, so nothing during training can read them."""
    from visavoid.core.checkpoint import checkpoint_paths
    from visavoid.data import Dataset
    from visavoid.fumebot.cnn import CNNPilot, partial_model_path
    from visavoid.fumebot.cnn_train import (
        episode_splits,
        epoch_model_path,
        extra_val_split,
        fit_on_validation,
    )
    from visavoid.fumebot.metrics import (
        balanced_accuracy,
        confusion_matrix,
        head_errors,
        median_samples_per_s,
        plot_accuracy_history,
        quantized_accuracies,
    )
    from visavoid.fumebot.samples import (
        class_counts,
        concat_samples,
        load_key_samples,
        undersample,
    )

    if cfg.photos is not None:
        return _run_photos(cfg)
    data = cfg.data if cfg.data is not None else Path("visavoid-keys")
    try:
        offsets = tuple(int(v) for v in cfg.stack_offsets.split(",") if v.strip())
    except ValueError:
        raise ConfigError(
            f"--stack-offsets takes frame counts, comma-separated (e.g. 0,5,10). "
            f"Got {cfg.stack_offsets!r}."
        ) from None
    init, network = _initial_model(cfg, offsets)
    model = CNNPilot(
        network["arch"],
        network["memory"],
        epochs=cfg.epochs,
        lr=cfg.lr or None,
        batch_size=cfg.batch_size,
        balance=cfg.balance,
        past_frames=network["past_frames"],
        seq_len=network["seq_len"],
        seq_stride=network["seq_stride"],
        stack_offsets=network["stack_offsets"],
        prev_key=network["prev_key"],
        goal=network["goal"],
        key_noise=cfg.key_noise,
        side_weight=network["side_weight"],
        ray_weight=network["ray_weight"],
        ray_columns=network["ray_columns"],
        mirror=cfg.mirror,
        average=cfg.average,
        average_warmup=cfg.average_warmup,
        seed=cfg.seed,
        threads=cfg.threads or None,
    )
    ds = Dataset(data)  # the parameters are checked first: no data is read for bad ones
    heads = {"side": model.side_weight > 0, "rays": model.ray_weight > 0, "goal": model.goal}
    val = test = None
    val_eps: list[int] = []
    if cfg.split == "episodes":
        train_eps, val_eps, test_eps = episode_splits(
            [e.index for e in ds.episodes], cfg.val_fraction, cfg.test_fraction, cfg.seed
        )
        train = load_key_samples(data, train_eps, **heads)
        val = load_key_samples(data, val_eps, **heads) if val_eps else None
        train_idx = test_idx = None  # the test drives are loaded after training
        extra = [Path(p.strip()) for p in cfg.extra.split(",") if p.strip()]
        if cfg.extra_val and not extra:
            raise ConfigError("--extra-val holds out drives of the --extra sets: give --extra.")
        if cfg.extra_val and not val_eps:
            raise ConfigError("--extra-val needs validation drives: a --val-fraction above 0.")
        extra_val_eps: dict[str, list[int]] = {}
        trains, vals = [train], [val]
        for path in extra:  # aggregated sets (DAgger rounds): all their episodes train,
            if not cfg.extra_val:  # or all but a validation share of them
                trains.append(load_key_samples(path, **heads))
                continue
            rounds = [e.index for e in Dataset(path).episodes]
            fit_eps, held = extra_val_split(rounds, cfg.val_fraction, cfg.seed)
            extra_val_eps[str(path)] = held
            trains.append(load_key_samples(path, fit_eps, **heads))
            vals.append(load_key_samples(path, held, **heads))
        if extra:  # joined at once: each part's episode ids offset apart
            train = concat_samples(trains)
            val = concat_samples(vals) if len(vals) > 1 else val
    else:
        if cfg.extra.strip():
            raise ConfigError("--extra works with --split episodes only.")
        # the paper's protocol: balance the whole set, shuffle, hold out `test_frames`
        train = test = load_key_samples(data, **heads)
        order = (
            undersample(train.key, cfg.seed)
            if cfg.balance == "undersample"
            else (np.random.default_rng(cfg.seed).permutation(len(train)))
        )
        if not 0 < cfg.test_frames < len(order):
            raise ConfigError(
                f"--test-frames must be in 1..{len(order) - 1} for this dataset. "
                f"Got {cfg.test_frames}."
            )
        test_idx, train_idx = np.sort(order[: cfg.test_frames]), np.sort(order[cfg.test_frames :])
        train_eps = test_eps = sorted(e.index for e in ds.episodes)
    model.meta_ = {
        "dataset": str(data),
        "init": None if init is None else _init_record(cfg.init),
        "extra": cfg.extra,
        "extra_val_episodes": extra_val_eps if cfg.split == "episodes" else {},
        "split": cfg.split,
        "test_frames": cfg.test_frames if cfg.split == "frames" else None,
        "fps": ds.meta.label_semantics.get("fps"),
        "robot_config": ds.meta.robot_config,
        "train_episodes": train_eps,
        "val_episodes": val_eps,
        "test_episodes": test_eps,
    }
    n_train = len(train) if train_idx is None else len(train_idx)
    n_val = 0 if val is None else len(val)
    print(
        f"cnn ({cfg.arch}, memory {cfg.memory}): {n_train} training frames, "
        + (
            f"{n_val} validation frames in {len(val_eps)} episodes, {len(test_eps)} test "
            f"episodes kept aside until the model is chosen"
            if cfg.split == "episodes"
            else f"{len(test_idx)} test frames drawn at random from the same episodes (the "
            f"paper's split; no validation)"
        )
    )
    if cfg.resume:
        _check_same_data(cfg.out, model.meta_)
    t0 = time.perf_counter()
    partial = partial_model_path(cfg.out)

    def checkpoint(m, record):  # a long run keeps every finished epoch, and can go on
        m.save(partial)  # OUT itself keeps the previous model until the run is complete
        m.save_training_state(cfg.out)
        if cfg.keep_epochs:  # each epoch's model, for a choice made by driving
            m.save(epoch_model_path(cfg.out, record["epoch"]))

    resume = cfg.out if cfg.resume else None
    if val is not None:  # the weights kept are those of the best validation epoch
        chosen_by = "val"
        chosen = fit_on_validation(
            model,
            train,
            val,
            progress=cfg.progress,
            on_epoch=checkpoint,
            resume=resume,
            init=init,
        )
    else:  # --split frames scores its test frames every epoch, as before; keeps the last
        chosen_by = "frames" if cfg.split == "frames" else "none"
        model.fit(
            train,
            test,
            train_idx=train_idx,
            test_idx=test_idx,
            progress=cfg.progress,
            on_epoch=checkpoint,
            resume=resume,
            init=init,
        )
        chosen = len(model.history_)
    seconds = time.perf_counter() - t0
    model.meta_["chosen_epoch"] = chosen
    json_path, _ = model.save(cfg.out)
    for path in checkpoint_paths(partial):
        path.unlink(missing_ok=True)
    del train, val  # the model is final: now, and only now, the test drives are read
    if test is None:
        test = load_key_samples(data, test_eps, **heads)
    n_test = len(test) if test_idx is None else len(test_idx)
    idx = np.arange(len(test)) if test_idx is None else test_idx
    test_keys = test.key[idx]
    predicted = model.scores(test, test_idx).argmax(1)
    chosen_record = model.history_[chosen - 1]
    report = {
        "dataset": str(data),
        "init": model.meta_["init"],
        "arch": model.arch,
        "memory": model.memory,
        "prev_key": model.prev_key,
        "goal": model.goal,
        "parameters": int(sum(p.numel() for p in model.net_.parameters())),
        "split": cfg.split,
        "val_fraction": cfg.val_fraction if cfg.split == "episodes" else None,
        "test_fraction": cfg.test_fraction if cfg.split == "episodes" else None,
        "episodes": {"train": train_eps, "val": val_eps, "test": test_eps},
        "train_frames": n_train,
        "val_frames": n_val,
        "test_frames": n_test,
        "class_counts": model.class_counts_,
        "test_counts": class_counts(test_keys).tolist(),
        "epochs": cfg.epochs,
        "lr": model.lr,
        "seconds": round(seconds, 1),
        "train_samples_per_s": round(median_samples_per_s(model.history_), 1),
        "history": model.history_,
        "chosen_epoch": chosen,
        "chosen_by": CHOSEN_BY[chosen_by],
        "val_accuracy": _round4(chosen_record.get("val_accuracy")),
        "test_balanced_accuracy": round(balanced_accuracy(test_keys, predicted), 4),
        "confusion": confusion_matrix(test_keys, predicted).tolist(),
        # held-out episodes: where the errors are, by the key switches too
        **held_out_scores(test, predicted, idx, by_switches=test_idx is None),
    }
    report["notes"] = [
        NOTES[chosen_by],
        "test_accuracy_key_switches*: over the test frames whose key differs from the "
        "previous frame's; repeating the previous key scores 0 there by construction",
    ]
    for name, weight, target in (
        ("side", model.side_weight, test.side),
        ("rays", model.ray_weight, test.rays),
    ):
        if weight > 0:  # the head's held-out error, and that of its best constant
            estimate = model.side(test, idx) if name == "side" else model.rays(test, idx)
            mae, constant = head_errors(estimate, target[idx])
            report[f"test_{name}_mae"] = round(mae, 4)
            report[f"test_{name}_mae_constant"] = round(constant, 4)
    if model.memory != "recurrent":
        for runtime, value in quantized_accuracies(model, test, test_idx).items():
            report[f"test_accuracy_{runtime}"] = round(value, 4)
    figure = json_path.with_name(json_path.stem + ".accuracy.png")
    title = (f"{model.arch} / memory {model.memory}" + (" + previous key" if model.prev_key else "")
             + (" + goal" if model.goal else ""))  # fmt: skip
    plot_accuracy_history(figure, model.history_, title, chosen_epoch=chosen)
    report["figures"] = [str(figure)]
    json_path.with_name(json_path.stem + ".report.json").write_text(
        json.dumps(report, indent=1) + "\n"
    )
    int8 = report.get("test_accuracy_int8")
    val_acc = report["val_accuracy"]
    print(
        f"cnn: {cfg.epochs} epochs in {report['seconds']} s "
        f"({report['train_samples_per_s']} samples/s); epoch {chosen} kept"
        + ("" if val_acc is None else f" (validation accuracy {val_acc:.3f})")
        + f"; test accuracy {report['test_accuracy']:.3f}"
        + ("" if int8 is None else f" (int8 {int8:.3f})")
        + f" -> {json_path}"
    )
    return report


#: the settings that make the network (its layers and their shapes): with --init they are
#: the initial model's, not the command line's
NETWORK_FIELDS = (
    "arch",
    "memory",
    "past_frames",
    "seq_len",
    "seq_stride",
    "stack_offsets",
    "prev_key",
    "goal",
    "side_weight",
    "ray_weight",
    "ray_columns",
)


def _initial_model(cfg, offsets: tuple[int, ...]):
    """(the pilot to start from or None, the network settings to build): with `--init`,
    the saved model and its settings; else the command line's."""
    if cfg.init is None:
        network = {k: getattr(cfg, k, None) for k in NETWORK_FIELDS}
        network["stack_offsets"] = offsets
        network["past_frames"] = 10  # the paper's; not a command-line setting
        return None, network
    from visavoid.fumebot.cnn import CNNPilot

    init = CNNPilot.load(cfg.init)
    network = {k: getattr(init, k) for k in NETWORK_FIELDS}
    print(
        f"cnn: fine-tuning {cfg.init}: its network ({init.arch}, memory {init.memory}"
        + (", previous key" if init.prev_key else "")
        + "); this command's training settings"
    )
    return init, network


def _run_photos(cfg) -> dict:
    """`--init MODEL --photos DIR`: fine-tune on `--photo-count` blocked/free photos, score
    the photos not used before and after, save the model with the photos' names."""
    from sklearn.metrics import roc_auc_score

    from visavoid.data.photos import choose_photos, read_photos
    from visavoid.fumebot.cnn import CNNPilot
    from visavoid.fumebot.cnn_photos import (
        PhotoTuning,
        choose_tuning,
        fine_tune_on_photos,
        free_probability,
    )

    if cfg.init is None:
        raise ConfigError(
            "--photos fine-tunes a trained pilot: give the model to start from with --init "
            "(e.g. one `visavoid train cnn` trained in the simulator)."
        )
    if cfg.data is not None or cfg.extra.strip() or cfg.resume:
        raise ConfigError("--photos trains on photos alone: leave out --data, --extra, --resume.")
    photos = read_photos(cfg.photos)
    if photos.layout != "blocked-free":
        raise ConfigError(
            f"--photos needs the blocked/free layout ({cfg.photos}/blocked/, "
            f"{cfg.photos}/free/); {cfg.photos} holds per-pixel labels."
        )
    pilot = CNNPilot.load(cfg.init)
    used = choose_photos(photos.labels, cfg.photo_count, cfg.seed)
    rest = np.setdiff1d(np.arange(len(photos)), used)
    held = [photos.images[i] for i in rest]

    def auc() -> float | None:
        y = photos.labels[rest]
        if len(set(y.tolist())) < 2:
            return None
        return round(float(roc_auc_score(y, 1 - free_probability(pilot, held))), 4)

    before = auc()
    steps = _numbers("--photo-steps", cfg.photo_steps, int)
    lrs = _numbers("--photo-lr", cfg.photo_lr, float)
    images, labels = [photos.images[i] for i in used], photos.labels[used]
    t0 = time.perf_counter()
    choice, candidates = {"lr": lrs[0], "steps": steps[0]}, []
    if len(steps) * len(lrs) > 1:  # chosen on the photos fine-tuned on, by 3 folds
        choice, candidates = choose_tuning(
            lambda: CNNPilot.load(cfg.init), images, labels, lrs, steps, seed=cfg.seed
        )
        print(f"cnn: chosen by cross-validation on the {len(used)} photos: {choice}")
    tuning = PhotoTuning(steps=choice["steps"], lr=choice["lr"], seed=cfg.seed)
    history = fine_tune_on_photos(pilot, images, labels, tuning)
    seconds = round(time.perf_counter() - t0, 1)
    after = auc()
    names = [photos.names[i] for i in used]
    pilot.meta_ = {
        **pilot.meta_,
        "init": _init_record(cfg.init),
        "photos": {"folder": str(cfg.photos), "used": names, "seed": cfg.seed},
    }
    json_path, _ = pilot.save(cfg.out)
    report = {
        "init": pilot.meta_["init"],
        "photos": str(cfg.photos),
        "photos_used": names,
        "photo_count": len(used),
        "photos_not_used": len(rest),
        "broken": photos.broken,
        "tuning": {"steps": tuning.steps, "lr": tuning.lr, "seed": tuning.seed},
        "tuning_candidates": candidates,
        "seconds": seconds,
        "history": history,
        "not_used_auc_before": before,
        "not_used_auc_after": after,
        "notes": [
            "AUC: ROC AUC of blocked against free, score 1 - P(W), over the photos not used "
            "for fine-tuning, before and after"
        ],
    }
    json_path.with_name(json_path.stem + ".report.json").write_text(
        json.dumps(report, indent=1) + "\n"
    )
    print(
        f"cnn: fine-tuned on {len(used)} photos of {cfg.photos} in {seconds} s; on the "
        f"{len(rest)} not used, ROC AUC {before} -> {after} -> {json_path}"
    )
    return report


def _numbers(flag: str, text: str, kind) -> list:
    """The comma-separated numbers of an option, each > 0."""
    try:
        values = [kind(v) for v in text.split(",") if v.strip()]
    except ValueError:
        values = []
    if not values or any(not v > 0 for v in values):
        raise ConfigError(f"{flag} takes numbers > 0, comma-separated. Got {text!r}.")
    return values


def _init_record(path) -> dict:
    """Which model a fine-tuned one started from: its path and the SHA-256 of its weights."""
    import hashlib

    from visavoid.core.checkpoint import checkpoint_paths

    _, npz = checkpoint_paths(path)
    return {"path": str(path), "weights_sha256": hashlib.sha256(npz.read_bytes()).hexdigest()}


def _check_same_data(out, meta: dict) -> None:
    """A resumed run must train on what the saved run trained on."""
    from visavoid.core.checkpoint import checkpoint_paths, read_json
    from visavoid.fumebot.cnn import partial_model_path

    json_path, _ = checkpoint_paths(out)
    partial, _ = checkpoint_paths(partial_model_path(out))
    if partial.exists():  # an interrupted run: its last epoch is there, not at OUT
        json_path = partial
    saved = read_json(json_path, "CNNPilot").get("meta") or {}
    keys = (
        "dataset",
        "init",
        "extra",
        "extra_val_episodes",
        "split",
        "test_frames",
        "train_episodes",
        "val_episodes",
        "test_episodes",
    )
    # a run saved before the validation split has no val_episodes: it validated on nothing
    # nor extra_val_episodes: it held out none of its --extra drives
    missing = {"val_episodes": [], "extra_val_episodes": {}}
    differ = [k for k in keys if saved.get(k, missing.get(k)) != meta.get(k)]
    if differ:
        raise ConfigError(
            f"--resume: the run at {json_path} trained on other data ({', '.join(differ)} "
            f"differ: saved {[saved.get(k) for k in differ]}); give the same --data, --extra, "
            f"--split, --val-fraction, --test-fraction and --seed, or start a new run "
            f"without --resume (a run saved before there were validation drives goes on "
            f"only with --val-fraction 0)."
        )


def held_out_scores(test, predicted, idx, by_switches: bool = True) -> dict:
    """The `test_*` key scores of a report: the accuracy of `predicted` on the frames `idx`
    of `test`, beside the references (repeating the previous key: what an action-memory
    model must beat; always W), and with `by_switches` the accuracy around the operator's
    key switches (`idx` must then be every frame of whole episodes)."""
    from visavoid.fumebot.metrics import (
        accuracy,
        previous_key_accuracy,
        reference_scores,
        switch_scores,
    )
    from visavoid.fumebot.samples import frames_from_switch

    keys = test.key[idx]
    scores = {
        "accuracy": accuracy(keys, predicted),
        **reference_scores(test, predicted, idx),
        "accuracy_repeat_previous_key": previous_key_accuracy(test, idx),
    }
    if by_switches:
        scores.update(switch_scores(frames_from_switch(test), keys, predicted))
    return {f"test_{k}": _round4(v) for k, v in scores.items()}


def _round4(value: float | None) -> float | None:
    return None if value is None else round(value, 4)
