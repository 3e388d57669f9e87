"""Training the FumeBot CNN pilot: the loop over epochs, the weight average, the epoch
kept, resuming.

`CNNPilot.fit` runs one `TrainingRun`: Adam on the key loss (cross-entropy, balanced per
`balance`) plus the side clearance head's squared errors and the ray range head's
near-weighted squared errors (`ray_loss`), optionally on mirrored samples, with an
exponential moving average of the weights (`WeightAverage`) tested, saved and driven in
place of the raw weights. After every epoch `on_epoch` may save the model and the run's
state (`TrainingRun.save_state`, `PATH.train.pt`), from which `TrainingRun.resume` goes on
with the same weights, Adam moments and random streams: the resumed run ends where an
unbroken run of the same epochs ends.

`fit_on_validation` is `fit` with validation episodes instead of test ones: after every
epoch it scores them, and it keeps the weights of the epoch best there (`TrainingRun`'s
`validation`). `episode_splits` draws the three sets of drives, train / validation / test,
so that nothing the trainer chooses is chosen on the drives it is tested on.

>>> near, far = torch.tensor([[0.1]]), torch.tensor([[1.0]])
>>> bool(ray_loss(near + 0.1, near) > 5 * ray_loss(far - 0.1, far))
True
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn

from visavoid.core.checkpoint import checkpoint_paths
from visavoid.errors import CheckpointError, ConfigError
from visavoid.fumebot.cnn_nets import build_network
from visavoid.fumebot.samples import KeySamples, class_weights, episode_split, undersample
from visavoid.robot.fumebot_keys import KEYS

if TYPE_CHECKING:
    from visavoid.fumebot.cnn import CNNPilot

TRAIN_FORMAT = "visavoid-cnn-training"
#: the ray loss weighs each ray's squared error by 1 / (target + RAY_LOSS_NEAR): a ray
#: ending on an obstacle close by (what the ray memory is for, and 1 % of the rays) counts
#: up to 11 times one that sees nothing. Unweighted, the head read 0.4-0.8 m as 0.73 m.
RAY_LOSS_NEAR = 0.1
#: settings added to `CNNPilot` since the first training states: a state without one
#: trained with its default
_ADDED_DEFAULTS = {
    "ray_weight": 0.0,
    "ray_columns": False,
    "average": 0.0,
    "average_warmup": 10.0,
}
#: settings a resumed run may change: how long it trains, and its torch threads (a speed
#: setting, in the saved settings since they are the pilot's `CNNConfig`)
_NOT_COMPARED = ("epochs", "threads")
#: settings retired since (measured no help): a state trained with one set cannot go on
_RETIRED = {"ray_quantile": "--ray-quantile"}


def partial_model_path(path) -> Path:
    """`PATH.partial`: where a run at `PATH` saves its model after every epoch (as
    `PATH.partial.json` / `.npz`), so that `PATH` keeps the previous model until the run ends.
    """
    json_path, _ = checkpoint_paths(path)
    return json_path.with_name(json_path.name[: -len(".json")] + ".partial")


def epoch_model_path(path, epoch: int) -> Path:
    """`PATH.epoch-N`: where `train cnn --keep-epochs` saves the model of epoch N (1-based),
    as `PATH.epoch-N.json` / `.npz`.

    >>> epoch_model_path("runs/r1", 3).name
    'r1.epoch-3'
    """
    json_path, _ = checkpoint_paths(path)
    return json_path.with_name(json_path.name[: -len(".json")] + f".epoch-{int(epoch)}")


def training_state_path(path) -> Path:
    """`PATH.train.pt`, where a run saved at `PATH` keeps what resuming it needs."""
    json_path, _ = checkpoint_paths(path)
    return json_path.with_name(json_path.name[: -len(".json")] + ".train.pt")


def episode_splits(
    episodes, val_fraction: float, test_fraction: float, seed: int = 0
) -> tuple[list[int], list[int], list[int]]:
    """(train, validation, test) episode indices: whole episodes (drives) to each side,
    never frames, drawn from one seeded permutation.

    The test episodes are the first `n_test = min(n - 1, max(1, round(test_fraction *
    n)))` of the permutation, as `visavoid.fumebot.samples.episode_split` draws them: a
    seed holds out the drives it held out before there was a validation split, so test
    figures stay comparable. The validation episodes are the next `max(1,
    round(val_fraction * n))` (none for `val_fraction` 0), the rest train.

    Args:
        episodes: episode indices (duplicates and order do not matter).
        val_fraction: share of the episodes for validation, in [0, 1).
        test_fraction: share of the episodes for testing, in (0, 1).
        seed: the permutation's seed.

    Returns:
        Three sorted lists of ints, disjoint, together the episodes.

    Raises:
        ConfigError: a fraction out of range, or too few episodes for the splits asked:
            three need at least 3 episodes; with 2, pass val_fraction 0 (no validation).

    >>> train, val, test = episode_splits(range(10), 0.2, 0.2, seed=0)
    >>> len(train), len(val), len(test), sorted(train + val + test) == list(range(10))
    (6, 2, 2, True)
    """
    episodes = sorted(set(int(e) for e in episodes))
    n = len(episodes)
    for name, value, low_open in (("test", test_fraction, True), ("val", val_fraction, False)):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if not (ok and (0 < value < 1 if low_open else 0 <= value < 1)):
            interval = "(0, 1)" if low_open else "[0, 1)"
            raise ConfigError(
                f"--{name}-fraction must be in {interval}: the share of the episodes held "
                f"out for {'testing' if name == 'test' else 'validation'}. Got {value!r}."
            )
    if n < 2:
        raise ConfigError(f"Splitting by episode needs at least 2 episodes; got {n}. Record more.")
    n_test = min(n - 1, max(1, round(test_fraction * n)))
    n_val = max(1, round(val_fraction * n)) if val_fraction > 0 else 0
    if n - n_test - n_val < 1:
        raise ConfigError(
            f"{n} episodes leave none to train on with --val-fraction {val_fraction} "
            f"({n_val} validation episode(s)) and --test-fraction {test_fraction} ({n_test} "
            f"test episode(s)): a training, a validation and a test split need at least 3 "
            f"episodes. Record more, lower the fractions, or pass --val-fraction 0 to train "
            f"on the rest without validation (the last epoch is kept)."
        )
    order = [int(e) for e in np.random.default_rng(seed).permutation(episodes)]
    test, val = order[:n_test], order[n_test : n_test + n_val]
    return sorted(order[n_test + n_val :]), sorted(val), sorted(test)


def extra_val_split(episodes, val_fraction: float, seed: int = 0) -> tuple[list[int], list[int]]:
    """(train, validation) episode indices of an aggregated set (a DAgger round, which
    has no test drives of its own): `max(1, round(val_fraction * n))` whole episodes drawn
    by a seeded permutation validate, the rest train.

    Raises:
        ConfigError: fewer than 2 episodes, or a fraction outside (0, 1).

    >>> extra_val_split(range(10), 0.2, seed=0)[1] == extra_val_split(range(10), 0.2, 0)[1]
    True
    >>> [len(p) for p in extra_val_split(range(10), 0.2)]
    [8, 2]
    """
    episodes = sorted(set(int(e) for e in episodes))
    if not 0 < val_fraction < 1:
        raise ConfigError(f"--val-fraction must be in (0, 1) with --extra-val. Got {val_fraction}.")
    if len(episodes) < 2:
        raise ConfigError(
            f"--extra-val: an --extra set of {len(episodes)} episode(s) cannot spare one for "
            f"validation and keep one to train on; record more drives, or leave --extra-val off."
        )
    return episode_split(episodes, val_fraction, seed)  # the held-out share validates


def fit_on_validation(
    pilot: CNNPilot,
    train: KeySamples,
    val: KeySamples,
    *,
    train_idx: np.ndarray | None = None,
    progress: bool = False,
    on_epoch=None,
    resume=None,
    init: CNNPilot | None = None,
) -> int:
    """`CNNPilot.fit`, scoring `val` (validation samples, all of them) after every epoch
    in place of test samples: each epoch's record holds `val_accuracy` (and, with
    `average`, `val_accuracy_raw`: the raw weights'), and the pilot ends with the weights
    of the epoch of the best `val_accuracy`, the earlier epoch on a tie (with `average`
    the averaged weights, which are the ones tested, saved and driven). `resume` goes on
    with the best epoch so far too. The history keeps every epoch.

    Returns:
        The epoch kept, 1-based.

    Raises:
        CheckpointError: as `CNNPilot.fit`, and a `resume` run saved without validation.
    """
    pilot.fit(train, val, train_idx=train_idx, progress=progress, on_epoch=on_epoch,
              resume=resume, validation=True, init=init)  # fmt: skip
    return pilot._training.best["epoch"]


def load_initial_weights(net: nn.Module, init: CNNPilot) -> None:
    """Start `net` from the weights of the trained pilot `init` (fine-tuning: `visavoid
    train cnn --init`), which must have the same network: the same layers, of the same
    shapes.

    Raises:
        ConfigError: `init` is untrained, runs another runtime than torch's float32 one
            (a `quantized()` or `onnx()` copy), or its network differs (names the first
            layer that differs).
    """
    source = getattr(init, "net_", None)
    if source is None:
        raise ConfigError("--init: the model to start from is not trained.")
    theirs, ours = source.state_dict(), net.state_dict()
    for name, value in ours.items():
        other = theirs.get(name)
        if other is None or not hasattr(other, "shape") or other.dtype != value.dtype:
            raise ConfigError(
                f"--init: the model to start from has no float layer {name!r} of this "
                f"network (an int8 copy, or another network); start from the float32 model "
                f"`visavoid train cnn` saved."
            )
        if tuple(other.shape) != tuple(value.shape):
            raise ConfigError(
                f"--init: the model to start from has layer {name!r} of shape "
                f"{tuple(other.shape)}, this network {tuple(value.shape)}: fine-tuning needs "
                f"the same network settings (arch, memory, its frames, prev_key, heads)."
            )
    extra = sorted(set(theirs) - set(ours))
    if extra:
        raise ConfigError(
            f"--init: the model to start from has layers this network lacks ({extra[0]!r}, "
            f"...): fine-tuning needs the same network settings (arch, memory, heads)."
        )
    net.load_state_dict({k: v.detach().clone() for k, v in theirs.items()})


def ray_loss(estimate: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """The ray head's loss: squared errors weighted toward near rays (`RAY_LOSS_NEAR`)."""
    return ((target - estimate) ** 2 / (target + RAY_LOSS_NEAR)).mean()


class WeightAverage:
    """An exponential moving average of a network's parameters, warmed up so that the
    first steps do not drag the start in: decay min(`decay`, (1 + n) / (warmup + n)) after
    n updates. While the warm-up rules, the averaged steps are on average n / warmup steps
    old (under `decay` alone, 1 / (1 - decay)); it rules until n = (warmup - 1) /
    (1 - decay): with the usual warmup 10 and decay 0.9995, for the first 18,000 steps.
    `swap()` exchanges the network's weights with the average's in place (no copy), so
    the network is tested with the average, then goes on training."""

    def __init__(self, net: nn.Module, decay: float, warmup: float = 10.0):
        self.params = [p for p in net.parameters()]
        self.other = [p.detach().clone() for p in self.params]
        self.decay, self.updates, self.swapped = decay, 0, False
        self.warmup = warmup

    @torch.no_grad()
    def update(self) -> None:
        d = min(self.decay, (1 + self.updates) / (self.warmup + self.updates))
        for o, p in zip(self.other, self.params, strict=True):
            o.lerp_(p.detach(), 1.0 - d)
        self.updates += 1

    @torch.no_grad()
    def swap(self) -> None:
        for p, o in zip(self.params, self.other, strict=True):
            tmp = p.data
            p.data = o.data
            o.data = tmp
        self.swapped = not self.swapped

    def averaged(self) -> list[torch.Tensor]:
        return self.params if self.swapped else self.other

    def state(self) -> dict:
        return {"updates": self.updates, "weights": [t.detach().clone() for t in self.averaged()]}

    @torch.no_grad()
    def load(self, state: dict) -> None:
        weights = state["weights"]
        if len(weights) != len(self.other) or any(
            w.shape != o.shape for w, o in zip(weights, self.other, strict=True)
        ):
            raise ValueError("the saved weight average has other shapes than this network")
        for o, w in zip(self.other, weights, strict=True):
            o.copy_(w)
        self.updates = int(state["updates"])


class TrainingRun:
    """One training run of `pilot` (see `CNNPilot.fit` for the arguments): builds a fresh
    network into `pilot.net_`, then `run()` trains it, filling `pilot.history_` and
    `pilot.class_counts_`. The run keeps its optimiser, random streams and weight average
    for `save_state`, so that `resume` can go on from there; on validation samples
    (`run(validation=True)`) also the best epoch so far (`best`: its "epoch", "accuracy"
    and "weights"), whose weights the network gets when the run ends."""

    def __init__(self, pilot: CNNPilot, train: KeySamples, *, train_idx=None, init=None):
        if len(train) == 0:
            raise ValueError("No training samples.")
        self.pilot, p = pilot, pilot
        torch.manual_seed(p.seed)
        if p.threads:
            torch.set_num_threads(p.threads)
        self.rng = np.random.default_rng(p.seed)
        if p.side_weight > 0 and train.side is None:
            raise ConfigError(
                "side_weight > 0 trains a side clearance head: it needs samples with side "
                "targets (load_key_samples(..., side=True); `visavoid train cnn --side-weight` "
                "loads them)."
            )
        if p.ray_weight > 0 and train.rays is None:
            raise ConfigError(
                "ray_weight > 0 trains a ray range head: it needs samples with ray targets "
                "(load_key_samples(..., rays=True); `visavoid train cnn --ray-weight` loads "
                "them)."
            )
        p.net_ = build_network(
            p.arch, p.in_channels, p.memory, p.side_outputs, p.ray_outputs, p.ray_columns
        )
        if init is not None:
            load_initial_weights(p.net_, init)
        idx = np.arange(len(train)) if train_idx is None else np.asarray(train_idx)
        before = np.bincount(train.key[idx], minlength=len(KEYS))
        weight = None
        if p.balance == "undersample":
            idx = np.sort(idx[undersample(train.key[idx], p.seed)])
        elif p.balance == "weights":
            weight = torch.tensor(class_weights(train.key[idx]), dtype=torch.float32)
        p.class_counts_ = {
            "before": before.tolist(),
            "after": np.bincount(train.key[idx], minlength=len(KEYS)).tolist(),
        }
        self.train, self.idx = train, idx
        self.loss_fn = nn.CrossEntropyLoss(weight=weight)
        self.opt = torch.optim.Adam(p.net_.parameters(), lr=p.lr)
        p.history_ = []
        self.average = None if not p.average else WeightAverage(p.net_, p.average, p.average_warmup)
        self.first_epoch = 0
        self.best: dict | None = None

    def run(
        self, test=None, *, test_idx=None, progress=False, on_epoch=None, validation=False
    ) -> None:
        """Train from `first_epoch` (0, or where `resume` left off) to `pilot.epochs`,
        scoring the held-out samples `test_idx` of `test` after every epoch; the run lets
        go of the training samples when it ends.

        `validation`: the held-out samples are validation ones: the records name them
        `val_accuracy` (not `test_accuracy`), and the network ends with the weights of the
        epoch best on them (`best`; ties: the earlier epoch), not the last.

        Raises:
            CheckpointError: `validation`, resumed from a run saved without it."""
        if validation and (test is None or not len(test)):
            raise ValueError("validation=True needs validation samples.")
        if validation and self.first_epoch and self.best is None:
            raise CheckpointError(
                "The saved run was trained without validation samples, so its best epoch is "
                "unknown; start the run again without resuming."
            )
        try:
            self._epochs(test, test_idx, progress, on_epoch, "val" if validation else "test")
            if validation:
                self.pilot.net_.load_state_dict(self.best["weights"])
        finally:
            self.train = self.idx = None  # the pilot keeps the run, not the data

    def _keep_if_best(self, record: dict) -> None:
        """Keep the network's weights (the averaged ones under `average`) when this epoch's
        validation accuracy beats every earlier epoch's (a tie keeps the earlier)."""
        accuracy = record["val_accuracy"]
        if self.best is not None and not accuracy > self.best["accuracy"]:
            return
        weights = {k: v.detach().clone() for k, v in self.pilot.net_.state_dict().items()}
        self.best = {"epoch": record["epoch"], "accuracy": accuracy, "weights": weights}

    def _epochs(self, test, test_idx, progress, on_epoch, held="test") -> None:
        from tqdm import tqdm

        p, train, idx, rng, opt = self.pilot, self.train, self.idx, self.rng, self.opt
        for epoch in range(self.first_epoch, p.epochs):
            p.net_.train()
            order = rng.permutation(idx)
            t0, total, seen = time.perf_counter(), 0.0, 0
            bar = tqdm(
                range(0, len(order), p.batch_size),
                desc=f"epoch {epoch + 1}/{p.epochs}",
                unit="batch",
                disable=not progress,
                leave=False,
            )
            for start in bar:
                b = order[start : start + p.batch_size]
                loss = self._loss(b)
                opt.zero_grad()
                loss.backward()
                opt.step()
                if self.average is not None:
                    self.average.update()
                total += float(loss.detach()) * len(b)
                seen += len(b)
            seconds = time.perf_counter() - t0
            raw = None
            if self.average is not None:
                if test is not None and len(test):
                    raw = p.accuracy(test, test_idx)
                self.average.swap()  # the averaged weights are tested, saved and driven
            record = {
                "epoch": epoch + 1,
                "loss": total / seen,
                "seconds": round(seconds, 2),
                "samples_per_s": round(seen / seconds, 1),
                "train_accuracy": p.accuracy(train, idx[: min(len(idx), 5000)]),
            }
            if test is not None and len(test):
                record[f"{held}_accuracy"] = p.accuracy(test, test_idx)
            if raw is not None:
                record[f"{held}_accuracy_raw"] = raw
            p.history_.append(record)
            if held == "val":
                self._keep_if_best(record)
            if on_epoch is not None:
                p.net_.eval()
                on_epoch(p, record)
            if self.average is not None and epoch + 1 < p.epochs:
                self.average.swap()  # back to the raw weights, which Adam goes on from
            if progress:
                shown = {k: round(v, 4) for k, v in record.items() if k != "epoch"}
                tqdm.write(f"epoch {epoch + 1}: {shown}")
        p.net_.eval()

    def _loss(self, b: np.ndarray) -> torch.Tensor:
        """The training loss of the samples `b` (drawing key noise and mirroring)."""
        p, train, rng = self.pilot, self.train, self.rng
        keys = None
        if p.prev_key and p.key_noise > 0:
            keys = p.previous_keys(train, b)
            swap = rng.random(len(b)) < p.key_noise
            keys[swap] = rng.integers(0, len(KEYS), int(swap.sum()))
        x, y = p.inputs(train, b, keys), train.key[b].astype(np.int64)
        side = None if train.side is None else train.side[b]
        rays = None if train.rays is None else train.rays[b]
        if p.mirror:
            flip = rng.random(len(b)) < 0.5
            if rays is None:  # the same random draws as before ray heads existed
                x, y, side = p.layout.mirrored(x, y, side, flip)
            else:
                x, y, side, rays = p.layout.mirrored(x, y, side, flip, rays)
        xb = torch.from_numpy(x).float().div_(255.0)
        out = p._outputs(xb)
        loss = self.loss_fn(out[:, : len(KEYS)], torch.from_numpy(y))
        k, n_side = len(KEYS), p.side_outputs
        if n_side:
            loss = loss + p.side_weight * nn.functional.mse_loss(
                torch.sigmoid(out[:, k : k + n_side]), torch.from_numpy(side)
            )
        if p.ray_outputs:
            loss = loss + p.ray_weight * ray_loss(
                torch.sigmoid(out[:, k + n_side :]), torch.from_numpy(rays)
            )
        return loss

    # ---- the state of a run --------------------------------------------------------------
    def save_state(self, path) -> Path:
        """Write `PATH.train.pt` (see `CNNPilot.save_training_state`)."""
        p = self.pilot
        out = training_state_path(path)
        out.parent.mkdir(parents=True, exist_ok=True)
        state = {
            "format": TRAIN_FORMAT,
            "epoch": len(p.history_),
            "params": json.dumps(p.params(), sort_keys=True),
            "history": json.dumps(p.history_),
            "model": self._raw_state(),
            "optimizer": self.opt.state_dict(),
            "torch_rng": torch.get_rng_state(),
            "numpy_rng": json.dumps(self.rng.bit_generator.state),
        }
        if self.average is not None:
            state["average"] = self.average.state()
        if self.best is not None:
            state["best"] = dict(self.best)
        tmp = out.with_name(out.name + ".tmp")
        torch.save(state, tmp)
        os.replace(tmp, out)
        return out

    def _raw_state(self) -> dict:
        """The weights Adam trains (the averaged ones are in the network between epochs)."""
        net = self.pilot.net_
        sd = net.state_dict()
        if self.average is None or not self.average.swapped:
            return sd
        raw = dict(zip((n for n, _ in net.named_parameters()), self.average.other, strict=True))
        return {k: raw.get(k, v) for k, v in sd.items()}

    def resume(self, path) -> int:
        """Load the run saved at `path` into the fresh network, the optimiser and the random
        streams; set `first_epoch` to the epochs it had done and return them.

        Raises:
            CheckpointError: the state is missing, corrupt, of other settings, or of a run
                with a retired setting.
            ConfigError: the saved run has done `epochs` epochs already."""
        p = self.pilot
        state_path = training_state_path(path)
        if not state_path.is_file():
            raise CheckpointError(
                f"{state_path} not found: nothing to resume. A run saves it after every epoch "
                f"(`visavoid train cnn` does); start without resuming, or check --out."
            )
        try:
            state = torch.load(state_path, weights_only=True)
        except Exception as e:  # torch raises many types for a foreign or truncated file
            raise CheckpointError(
                f"{state_path} is not a readable training state ({type(e).__name__}: {e}); "
                f"it is corrupt or foreign: start the run again without resuming."
            ) from None
        if not isinstance(state, dict) or state.get("format") != TRAIN_FORMAT:
            raise CheckpointError(f"{state_path}: not a visavoid CNN training state.")
        try:
            theirs = json.loads(state["params"])
            history = json.loads(state["history"])
            epoch = int(state["epoch"])
        except (KeyError, TypeError, ValueError) as e:
            raise CheckpointError(f"{state_path}: incomplete training state ({e}).") from None
        for name, option in _RETIRED.items():
            if theirs.get(name) is not None:
                raise CheckpointError(
                    f"{state_path}: the saved run trains with {name} {theirs[name]!r} "
                    f"({option}), an option retired since (it measured no help), so it cannot "
                    f"go on; its model still loads and drives. Start a new run with "
                    f"--overwrite instead of --resume."
                )
        ours = p.params()
        differ = sorted(
            k
            for k in ours
            if k not in _NOT_COMPARED and theirs.get(k, _ADDED_DEFAULTS.get(k)) != ours[k]
        )
        if differ:
            raise CheckpointError(
                f"{state_path}: the saved run differs in {', '.join(differ)} "
                f"(saved {[theirs.get(k) for k in differ]}, asked {[ours[k] for k in differ]}); "
                f"resume with the same settings, or start a new run."
            )
        if epoch != len(history) or epoch < 1:
            raise CheckpointError(f"{state_path}: {epoch} epochs but {len(history)} records.")
        if epoch >= p.epochs:
            raise ConfigError(
                f"The run at {path} has done {epoch} epochs already; ask for more than that "
                f"to go on (epochs {p.epochs})."
            )
        try:
            p.net_.load_state_dict(state["model"])
            self.opt.load_state_dict(state["optimizer"])
            torch.set_rng_state(state["torch_rng"])
            self.rng.bit_generator.state = json.loads(state["numpy_rng"])
            if self.average is not None:
                self.average.load(state["average"])
            if "best" in state:
                best = state["best"]
                self.best = {
                    "epoch": int(best["epoch"]),
                    "accuracy": float(best["accuracy"]),
                    "weights": dict(best["weights"]),
                }
        except (KeyError, TypeError, ValueError, RuntimeError) as e:
            raise CheckpointError(
                f"{state_path}: the saved state does not fit this model ({e}); start the run again."
            ) from None
        p.history_ = history
        self.first_epoch = epoch
        return epoch
