"""Train a model. `nnoa`: the optical-flow paper's 1536-8-31 tanh network with RPROP and
early stopping, on `DATA/train` from `visavoid collect`, tested on `DATA/test`; writes the
model, its report (MSE per epoch, within ±5 °/s on train and test) and the error histogram
of the paper's Figure 5. `mrf`: the single-image MRF paper's region model (L1 logistic
classifiers per obstacle class and band, MRF smoothing) on rendered labelled images or a
labelled folder; writes the model, its Table I scores and the Figure 6 cell curve. `cnn`:
the FumeBot CNN pilot (or its small variant, or a memory model) on a key-driving dataset,
tested on held-out episodes; writes the model, accuracy per epoch, the int8 model's
accuracy, and the confusion matrix.

Example:
    visavoid train nnoa --data data/flow --out models/nnoa
    visavoid train nnoa --data data/flow --out models/nnoa-recovery --recovery
    visavoid train mrf --images 120 --bands 3 --out models/mrf
    visavoid train mrf --labelled ../shared/data/camvid-160x120 --out models/mrf-camvid
    visavoid train cnn --data data/keys --arch fumebot --epochs 15 --out models/cnn
    visavoid train cnn --data data/keys --memory concat --out models/cnn-concat
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from visavoid.cli._args import check_out_folder, opt, progress_opt, seed_opt
from visavoid.errors import ConfigError, OutputExistsError


@dataclass
class Config:
    model: str = opt("nnoa", "what to train", positional=True, choices=["nnoa", "mrf", "cnn"])
    data: Path | None = opt(
        None,
        "nnoa: folder holding train/ and test/ (visavoid collect; default visavoid-flow); "
        "cnn: a key-driving dataset (visavoid collect-keys; default visavoid-keys)",
    )
    out: Path | None = opt(
        None, "model path: writes OUT.json and OUT.npz (default visavoid-models/MODEL)"
    )
    recovery: bool = opt(False, "add the recovery outputs (stop and turn left or right)")
    recovery_share: float = opt(
        0.25,
        "with --recovery: share of the training loss carried by the (rare) recovery samples, "
        "by weighting them; 0 weights every sample alike",
    )
    extra: str = opt(
        "",
        "more training sets to add, comma-separated: nnoa, folders holding train/ (the rounds "
        "of `visavoid collect --driver`); cnn, key-driving datasets (`visavoid collect-keys "
        "--driver`), all their episodes for training",
    )
    extra_val: bool = opt(
        False,
        "cnn: hold out validation drives from each --extra set too (whole episodes, the share "
        "--val-fraction), so that the epoch kept is the best on the states the earlier pilots "
        "drove into as well as on the operator's own drives",
    )
    keep_epochs: bool = opt(
        False,
        "cnn: also save the model of every epoch as OUT.epoch-N (.json, .npz): the candidates "
        "for a choice made by driving (`train-pilot --choose-epoch trials`)",
    )
    extra_weight: float = opt(
        0.3,
        "weight of each --extra sample against a sample of --data, in (0, 10]: the states a "
        "network drives into are mostly close encounters with saturated labels, and at full "
        "weight they turn the network into a bang-bang steerer; above 1 a small aggregation "
        "round can balance a large expert set",
    )
    n_hidden: int = opt(8, "hidden neurons")
    max_epochs: int = opt(500, "RPROP epochs at most")
    patience: int = opt(30, "early-stopping patience, epochs")
    seed: int = seed_opt(
        "the initial weights and the batch order (mrf: also the rendered images and the split)"
    )
    images: int = opt(
        120,
        "mrf: labelled images to render, split by world instance into train, validation and "
        "test (--val-fraction, --test-fraction, per world)",
    )
    val_fraction: float = opt(
        0.2,
        "mrf: share of the world instances held out for validation, where the coupling and the "
        "prior are chosen (with --labelled: of the train folder, in blocks of 8 files); cnn: "
        "share of the episodes held out for validation, where the epoch kept is chosen (the "
        "best; ties: the earlier; 0: none, the last epoch is kept)",
    )
    labelled: Path | None = opt(
        None,
        "mrf: a labelled image folder in the CamVid layout (train/, trainannot/, val/, "
        "valannot/) instead of rendered images",
    )
    classes: str = opt("tree,building,fence,pole", "mrf: obstacle classes, comma-separated")
    bands: int = opt(3, "mrf: horizontal bands with their own models (1: one model)")
    max_nonzero: int = opt(20, "mrf: non-zero weight budget per model (0: no budget)")
    max_samples: int = opt(4000, "mrf: training cells per model (0: all)")
    cardinality: int = opt(0, "mrf: unique non-zero weights per model (0: full)")
    coupling: str = opt(
        "0.2,0.4,0.6,0.8",
        "mrf: MRF coupling J, nats; comma-separated candidates: the best on the validation "
        "images (mean F1 over the classes) is kept (not tried with --inference spiking, "
        "whose coupling is its own)",
    )
    prior_log_odds: str = opt(
        "0,0.3,0.6",
        "mrf: added to each cell's log-odds before the MRF, nats; comma-separated candidates, "
        "chosen on the validation images with --coupling",
    )
    cell_px: int = opt(8, "mrf: side of a feature cell, px (the paper: e.g. 8x8)")
    image_height: int = opt(96, "mrf: height of the rendered images, px (width 4/3 of it)")
    inference: str = opt("bp", "mrf: MRF inference", choices=["bp", "paper", "spiking"])
    arch: str = opt(
        "small", "cnn: network (fumebot = the paper's 21.6 M)", choices=["fumebot", "small"]
    )
    memory: str = opt("none", "cnn: memory model", choices=["none", "concat", "stack", "recurrent"])
    epochs: int = opt(15, "cnn: epochs (the paper: 12, 15, 20, 40)")
    seq_len: int = opt(8, "cnn, recurrent memory: frames per window")
    seq_stride: int = opt(2, "cnn, recurrent memory: frames between the window's frames")
    stack_offsets: str = opt("0,5,10", "cnn, stack memory: frames back of each channel")
    prev_key: bool = opt(
        False,
        "cnn: action memory: the network also reads the key pressed at the previous frame "
        "(memory none, concat or stack)",
    )
    goal: bool = opt(
        False,
        "cnn: the network also reads where the course's goal lies from the robot (the plan; "
        "from the recorded poses here, from the goal given at the start and the odometry "
        "when driving; memory none, concat or stack)",
    )
    key_noise: float = opt(
        0.0, "cnn, --prev-key: share of training samples whose previous key is made random"
    )
    side_weight: float = opt(
        0.0,
        "cnn: weight of a second target, the clearance beside the robot (mostly out of "
        "view) from the simulator's pose and world, against the key loss; 0 = none",
    )
    ray_weight: float = opt(
        0.0,
        "cnn: weight of a third target, the range to the first obstacle along rays across "
        "the view (from the simulator's pose and world), for the cnn policy's ray memory; "
        "0 = none",
    )
    ray_columns: bool = opt(
        False,
        "cnn, --ray-weight: the ray head also reads a column map of its own (20 of the "
        "frame's 80 columns), for ranges at the view's edges",
    )
    mirror: bool = opt(
        False,
        "cnn: also train on mirrored samples (half of them, chosen afresh every epoch: frame "
        "flipped left to right, W+A and W+D swapped)",
    )
    average: float = opt(
        0.0,
        "cnn: decay of a moving average of the weights (e.g. 0.999), tested, saved and "
        "driven in place of the last weights; 0 = none",
    )
    average_warmup: float = opt(
        10.0,
        "cnn, --average: the average's decay is min(average, (1 + n) / (average_warmup + n)) "
        "after n steps (10, usual: the averaged steps are about n / 10 steps old until the "
        "decay takes over; 2: the mean of every step until then)",
    )
    lr: float = opt(0.0, "cnn: Adam learning rate (0: 1e-4 for fumebot, 1e-3 for the others)")
    batch_size: int = opt(32, "cnn: batch size")
    balance: str = opt(
        "undersample", "cnn: class balancing", choices=["undersample", "weights", "none"]
    )
    test_fraction: float = opt(
        0.2,
        "cnn: share of the episodes held out for testing, read only by the model kept; mrf: "
        "share of the world instances held out for testing (rendered images; --labelled "
        "tests on its val folder)",
    )
    split: str = opt(
        "episodes",
        "cnn: test on held-out episodes, or on random frames of the balanced set as the paper "
        "did (`frames`: neighbouring frames are near-duplicates, so this flatters)",
        choices=["episodes", "frames"],
    )
    test_frames: int = opt(500, "cnn: with --split frames, test frames (the paper: 500)")
    threads: int = opt(0, "cnn: torch threads (0: torch's default)")
    randomize: bool = opt(
        False,
        "mrf: render the images in domain-randomised worlds (textures, lights, clutter and a "
        "real camera's model), for a model meant for real cameras; off for the paper's figures",
    )
    init: Path | None = opt(
        None,
        "cnn, mrf: fine-tune: start from the weights of this saved model, with its network "
        "settings (arch, memory and its frames, --prev-key, heads); the training settings "
        "(epochs, lr, balance, ...) are this command's. E.g. a simulator-trained pilot on a "
        "real robot's recordings (`visavoid ui` records them under OUT/keys)",
    )
    photos: Path | None = opt(
        None,
        "cnn, mrf, with --init: fine-tune on real photos instead of training: a folder of "
        "blocked/ and free/ photos (the JetBot layout; cnn: the loss is on P(W), free: W, "
        "blocked: not W; mrf: the forward mask's cells, see `visavoid.mrf.fine_tune`), or "
        "for mrf a folder of images with per-pixel labels beside it (CamVid's train/ with "
        "trainannot/). The photos used are saved with the model; the report scores the "
        "folder's other photos before and after, and `visavoid score` leaves them out",
    )
    photo_count: int = opt(
        20,
        "--photos: photos to fine-tune on, drawn by --seed (blocked/free: half of each)",
    )
    photo_steps: str = opt(
        "60,200,500",
        "cnn, --photos: Adam steps on the photos, comma-separated candidates chosen with "
        "--photo-lr by 3-fold cross-validation over the photos fine-tuned on",
    )
    photo_lr: str = opt(
        "0.0003,0.001", "cnn, --photos: learning rates, candidates as for --photo-steps"
    )
    strength: float = opt(
        0.1,
        "mrf, --photos: pull toward the initial model's weights (a Gaussian prior, per unit "
        "of mean loss; 0: a plain refit of the weights it uses)",
    )
    resume: bool = opt(
        False,
        "cnn: go on with the run saved at --out (OUT.train.pt, written after every epoch) "
        "up to --epochs, with the same settings and data; the result is that of an unbroken "
        "run",
    )
    overwrite: bool = opt(
        False,
        "replace a model already at --out (without it an existing OUT.json or OUT.npz is "
        "refused); the old model stays until the new one is complete",
    )
    progress: bool = progress_opt()


def run(cfg: Config) -> dict:
    """Train, test and save; return the report (also written to `OUT.report.json`)."""
    if cfg.out is None:
        cfg.out = Path("visavoid-models") / cfg.model
    cnn = cfg.model == "cnn"
    check_new_model(cfg.out, overwrite=cfg.overwrite, resume=cfg.resume and cnn, cnn=cnn)
    if cfg.model == "mrf":
        from visavoid.cli import train_mrf

        return train_mrf.run(cfg)
    if cfg.model == "cnn":
        from visavoid.cli import train_cnn

        return train_cnn.run(cfg)
    if cfg.data is None:
        cfg.data = Path("visavoid-flow")
    from visavoid.data.dataset import Dataset
    from visavoid.flow.metrics import plot_mse, recovery_scores
    from visavoid.flow.nnoa import NNOA, plot_error_histogram, within_tolerance
    from visavoid.flow.samples import concat_samples, load_flow_samples

    if not 0 < cfg.extra_weight <= 10:
        raise ConfigError(f"--extra-weight must be in (0, 10]. Got {cfg.extra_weight}.")
    if not 0 <= cfg.recovery_share < 1:
        raise ConfigError(f"--recovery-share must be in [0, 1). Got {cfg.recovery_share}.")
    roots = [cfg.data] + [Path(p.strip()) for p in cfg.extra.split(",") if p.strip()]
    sets = [load_flow_samples(root / "train", recovery=cfg.recovery) for root in roots]
    train = concat_samples(sets)
    source_weight = np.concatenate(
        [np.full(len(s.y), 1.0 if i == 0 else cfg.extra_weight) for i, s in enumerate(sets)]
    )
    test = load_flow_samples(cfg.data / "test", recovery=cfg.recovery)
    model = NNOA(
        n_hidden=cfg.n_hidden,
        recovery=cfg.recovery,
        max_epochs=cfg.max_epochs,
        patience=cfg.patience,
        seed=cfg.seed,
    )
    t0 = time.perf_counter()
    # validation: the last 15 % of the samples, as NNOA's val_fraction takes the end of X,
    # with the episodes in a seeded random order, so that the validation part holds whole
    # episodes (mirrored halves included) from every training set
    rank = np.random.default_rng(cfg.seed).permutation(int(train.episode.max()) + 1)
    order = rank[train.episode].argsort(kind="stable")
    weight = source_weight[order]
    is_rec = train.recovery[order] > 0
    rec_w, rest_w = float(weight[is_rec].sum()), float(weight[~is_rec].sum())
    recovery_weight = None
    if cfg.recovery and cfg.recovery_share > 0 and rec_w > 0 and rest_w > 0:
        # recovery samples scaled by w: w rec_w / (w rec_w + rest_w) is the recovery share
        # of the loss (never scaled down: where they are common they keep their weight)
        w = cfg.recovery_share * rest_w / ((1 - cfg.recovery_share) * rec_w)
        recovery_weight = max(w, 1.0)
        weight = np.where(is_rec, recovery_weight * weight, weight)
    weight = None if np.all(weight == 1.0) else weight
    model.fit(
        train.X[order],
        train.y[order],
        recovery=train.recovery[order] if cfg.recovery else None,
        sample_weight=weight,
    )
    seconds = time.perf_counter() - t0
    json_path, _ = model.save(cfg.out)
    flow_meta = Dataset(cfg.data / "train").meta.label_semantics
    sidecar = json_path.with_name(json_path.stem + ".flow.json")
    sidecar.write_text(
        json.dumps(
            {"flow_config": flow_meta["flow_config"], "sample_hz": flow_meta["sample_hz"]}, indent=1
        )
        + "\n"
    )
    report = {
        "train_sets": [str(r) for r in roots],
        "extra_weight": cfg.extra_weight if len(roots) > 1 else None,
        "recovery_weight": None if recovery_weight is None else round(recovery_weight, 3),
        "train_samples": len(train.y),
        "test_samples": len(test.y),
        "train_counts": train.counts,
        "test_counts": test.counts,
        "epochs": len(model.history_),
        "best_epoch": model.best_epoch_,
        "seconds": round(seconds, 1),
    }
    sets = {}
    for name, s in (("train", train), ("test", test)):
        heading, rec = model.predict_action(s.X)
        drive = s.recovery == 0
        report[f"{name}_within_5"] = round(within_tolerance(s.y[drive], heading[drive]), 4)
        if cfg.recovery:
            scores = recovery_scores(s.recovery, rec)
            report[f"{name}_recovery_accuracy"] = scores["accuracy"]
            report[f"{name}_recovery_recall"] = scores["recall"]
            report[f"{name}_false_recovery"] = scores["false_recovery"]
        sets[name] = (s.y[drive], heading[drive])
    report["final_train_mse"] = model.history_[model.best_epoch_ - 1]["train_mse"]
    report["final_val_mse"] = model.history_[model.best_epoch_ - 1]["val_mse"]
    figure = plot_error_histogram(json_path.with_name(json_path.stem + ".errors.png"), sets)
    plot_mse(json_path.with_name(json_path.stem + ".mse.png"), model.history_)
    report["figures"] = [str(figure), str(json_path.with_name(json_path.stem + ".mse.png"))]
    json_path.with_name(json_path.stem + ".report.json").write_text(
        json.dumps(report, indent=1) + "\n"
    )
    print(
        f"nnoa: {report['epochs']} epochs in {report['seconds']} s (best {model.best_epoch_});"
        f" within ±5 °/s: train {report['train_within_5']:.3f}, test "
        f"{report['test_within_5']:.3f} -> {json_path}"
    )
    return report


def check_new_model(out: Path, *, overwrite: bool, resume: bool = False, cnn: bool = False) -> None:
    """Refuse to train into `out` when a model (or, with `cnn`, an unfinished cnn run) is
    already there, unless `overwrite` (or `resume`, which goes on with the run at `out`).

    Raises:
        FileExistsError: naming the file and the flag that allows it.
    """
    from visavoid.core.checkpoint import checkpoint_paths

    json_path, npz_path = checkpoint_paths(out)
    base = json_path.with_name(json_path.name[: -len(".json")])  # what cnn.py names them
    state = base.with_name(base.name + ".train.pt")
    partial = base.with_name(base.name + ".partial.json")
    check_out_folder(out.parent, f"--out {out}: the folder")
    if resume or overwrite:
        return
    for path in (json_path, npz_path):
        if path.exists():
            raise OutputExistsError(
                f"{path} already exists; pass --overwrite to replace the model, or another --out."
            )
    if cnn and (state.exists() or partial.exists()):
        raise OutputExistsError(
            f"{state} holds an unfinished cnn run; pass --resume to go on with it, "
            f"--overwrite to start anew, or another --out."
        )
