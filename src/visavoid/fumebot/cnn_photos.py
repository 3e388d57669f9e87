"""Fine-tuning the FumeBot CNN on a few real photos labelled blocked or free (the JetBot
layout, `visavoid.data.photos`): `visavoid train cnn --init MODEL --photos DIR`.

A blocked/free photo says whether the way straight on may be driven, not which way to turn,
so the loss is on the one thing it says: the binary cross-entropy of P(W), the network's
belief that W is the key (free: 1, blocked: 0). How the remaining probability splits between
W+A and W+D is left to what the model learned in the simulator. Each photo enters as the
policy sees a camera frame (`policy.photo_frame`: centre crop to 4:3, 80x60 gray) and as the
first frame of an episode (`CNNPilot.input_from_history`), with light augmentation drawn
afresh every step: mirrored (a mirrored free photo is as free), brightness and contrast
jitter, and a shift of up to 4 pixels.

The photos used are chosen by `visavoid.data.photos.choose_photos` (a seeded draw,
balanced between the two labels) and their names saved with the model (`meta_["photos"]`),
so that `visavoid score` can leave them out: a figure on a fine-tuned model is over the
photos it was not trained on.

The learning rate and the number of steps are chosen by cross-validation over the photos
fine-tuned on (`choose_tuning`: 3 folds, ROC AUC of the held-out fold), so that nothing the
run chooses is chosen on the photos a figure is reported on; the other settings
(`PhotoTuning`: Adam on the whole batch, every layer trained, the augmentation) are fixed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from visavoid._validation import check_range
from visavoid.errors import ConfigError


@dataclass(frozen=True)
class PhotoTuning:
    """Settings of `fine_tune_on_photos`.

    Attributes:
        steps: Adam steps, each on every chosen photo (augmented afresh).
        lr: Adam learning rate.
        shift_px: largest shift of the augmentation, pixels of the 80x60 frame.
        jitter: largest relative change of brightness and of contrast.
        seed: augmentation and torch seed.
    """

    steps: int = 60
    lr: float = 1e-4
    shift_px: int = 4
    jitter: float = 0.25
    seed: int = 0

    def __post_init__(self) -> None:
        check_range("PhotoTuning", "steps", self.steps, 1, 100_000, kind=int)
        check_range("PhotoTuning", "lr", self.lr, 0.0, 1.0, low_open=True)
        check_range("PhotoTuning", "shift_px", self.shift_px, 0, 20, kind=int)
        check_range("PhotoTuning", "jitter", self.jitter, 0.0, 0.9)
        check_range("PhotoTuning", "seed", self.seed, 0, kind=int)


def photo_inputs(pilot, images) -> np.ndarray:
    """The uint8 network inputs of RGB photos, each as the first frame of an episode."""
    from visavoid.fumebot.cnn_inputs import PHOTO_GOAL
    from visavoid.fumebot.policy import photo_frame

    return np.concatenate(
        [pilot.input_from_history([photo_frame(im)], goal=PHOTO_GOAL) for im in images]
    )


def free_probability(pilot, images) -> np.ndarray:
    """P(W) of each photo, in [0, 1] (1 − the `obstacle ahead` score)."""
    from visavoid.robot.fumebot_keys import KEYS

    return pilot.scores_of_inputs(photo_inputs(pilot, images))[:, KEYS.index("W")]


def _augment(x: np.ndarray, rng: np.random.Generator, tuning: PhotoTuning, layout):
    """A fresh augmented copy of uint8 inputs `x` (n, C, H, W): mirrored at random,
    brightness and contrast jittered, shifted; goal and key planes untouched."""
    out = x.astype(np.float32)
    frames = layout.frame_planes
    for i in range(len(out)):
        img = out[i, :frames]
        if rng.random() < 0.5:
            img = img[..., ::-1]
        gain = 1 + rng.uniform(-tuning.jitter, tuning.jitter)
        bias = 255 * rng.uniform(-tuning.jitter, tuning.jitter) / 2
        mean = img.mean()
        img = (img - mean) * gain + mean + bias
        if tuning.shift_px:
            dy, dx = rng.integers(-tuning.shift_px, tuning.shift_px + 1, 2)
            img = np.roll(img, (int(dy), int(dx)), axis=(-2, -1))
        out[i, :frames] = np.clip(img, 0, 255)
    return out


def fine_tune_on_photos(
    pilot, images, labels, tuning: PhotoTuning | None = None, *, on_step=None
) -> list[dict]:
    """Train `pilot` (fitted, in torch float32) in place on RGB photos labelled blocked (1)
    or free (0): the binary cross-entropy of P(W) (see the module's docstring).

    `on_step(step)`, if given, runs after every step with the network in eval mode (to
    score the run as it goes: `choose_tuning`).

    Returns:
        Per step {"step", "loss"}, the history of the run.

    Raises:
        ConfigError: a recurrent pilot (it reads windows of frames, not one photo), or
            labels other than 0 and 1.
    """
    import torch

    from visavoid.robot.fumebot_keys import KEYS

    tuning = tuning or PhotoTuning()
    if pilot.memory == "recurrent":
        raise ConfigError(
            "Fine-tuning on photos needs a pilot of memory none, concat or stack: a recurrent "
            "one reads windows of frames, and a photo is one."
        )
    labels = np.asarray(labels)
    if not np.isin(labels, (0, 1)).all():
        raise ConfigError("Photo labels must be 1 (blocked) or 0 (free).")
    pilot._check_fitted()
    x = photo_inputs(pilot, images)
    target = torch.from_numpy((labels == 0).astype(np.float32))
    rng = np.random.default_rng(tuning.seed)
    torch.manual_seed(tuning.seed)
    net = pilot.net_
    opt = torch.optim.Adam(net.parameters(), lr=tuning.lr)
    w = KEYS.index("W")
    history = []
    for step in range(tuning.steps):
        net.train()
        xb = torch.from_numpy(_augment(x, rng, tuning, pilot.layout)).div_(255.0)
        logits = pilot._logits(xb)
        p_free = torch.softmax(logits, dim=1)[:, w].clamp(1e-6, 1 - 1e-6)
        loss = torch.nn.functional.binary_cross_entropy(p_free, target)
        opt.zero_grad()
        loss.backward()
        opt.step()
        history.append({"step": step + 1, "loss": round(float(loss.detach()), 5)})
        if on_step is not None:
            net.eval()
            pilot.net_ = net  # a fresh runtime: the weights changed
            on_step(step + 1)
    net.eval()
    pilot.net_ = net  # a fresh runtime: the weights changed
    return history


def folds_of(labels, k: int, seed: int = 0) -> np.ndarray:
    """Fold index (0..k-1) of each photo: each label dealt round-robin in a seeded order, so
    every fold holds both labels when each has at least k photos.

    >>> folds_of([1, 1, 1, 0, 0, 0], 3).tolist()
    [1, 2, 0, 2, 1, 0]
    """
    labels = np.asarray(labels)
    rng = np.random.default_rng(seed)
    fold = np.zeros(len(labels), int)
    for value in (1, 0):
        idx = rng.permutation(np.flatnonzero(labels == value))
        fold[idx] = np.arange(len(idx)) % k
    return fold


def choose_tuning(load, images, labels, lrs, steps, *, folds: int = 3, seed: int = 0):
    """The learning rate and step count of `PhotoTuning` with the best ROC AUC by k-fold
    cross-validation over the photos to fine-tune on: nothing else is looked at.

    Each fold's photos are scored (1 - P(W)) by a pilot fine-tuned on the other folds'
    (`load()` gives a fresh copy of the pilot to start from), after every count in `steps`
    of one run per learning rate; the scores of all folds are pooled into one AUC per
    candidate. Ties go to the fewer steps, then the smaller rate.

    Returns:
        ({"lr", "steps", "cv_auc"} chosen, [{"lr", "steps", "cv_auc"} per candidate]).

    Raises:
        ConfigError: fewer than `folds` photos of a label.
    """
    from sklearn.metrics import roc_auc_score

    labels = np.asarray(labels)
    if min((labels == 1).sum(), (labels == 0).sum()) < folds:
        raise ConfigError(
            f"Choosing the fine-tuning settings by {folds}-fold cross-validation needs at "
            f"least {folds} blocked and {folds} free photos; give one --photo-steps and one "
            f"--lr to skip the choice, or more photos."
        )
    fold = folds_of(labels, folds, seed)
    steps = sorted(set(int(s) for s in steps))
    scores = {(lr, s): np.zeros(len(labels)) for lr in lrs for s in steps}
    for lr in lrs:
        for f in range(folds):
            train, held = np.flatnonzero(fold != f), np.flatnonzero(fold == f)
            pilot = load()
            held_images = [images[i] for i in held]

            def score(step, lr=lr, held=held, held_images=held_images, pilot=pilot):
                if step in steps:
                    scores[(lr, step)][held] = 1 - free_probability(pilot, held_images)

            fine_tune_on_photos(
                pilot,
                [images[i] for i in train],
                labels[train],
                PhotoTuning(steps=max(steps), lr=lr, seed=seed),
                on_step=score,
            )
    table = [
        {"lr": lr, "steps": s, "cv_auc": round(float(roc_auc_score(labels, v)), 4)}
        for (lr, s), v in scores.items()
    ]
    best = max(table, key=lambda r: (r["cv_auc"], -r["steps"], -r["lr"]))
    return best, table
