"""The `mrf` policy: one image -> obstacle map per class -> the preferred safe manoeuvre.

The single-image MRF paper's Section V: a library of (manoeuvre, image mask) pairs; a
manoeuvre is safe when the share of obstacle pixels inside its mask is below a threshold;
of the safe manoeuvres the first in a fixed preference order is flown. The order depends on
the obstacle classes in use: vertical obstacles (trees, poles, buildings) prefer
diagonal-left, diagonal-right, forward; horizontal ones (fences) forward, up. With several
classes a manoeuvre must be safe for every class's map (the paper's fence-and-pole run).

Masks are boxes in image fractions, so they apply to any image size:

>>> masks = {m.manoeuvre: m for m in DEFAULT_MASKS}
>>> masks["forward"].pixels(96, 128).sum(axis=1).max()  # columns 0.38-0.62 of 128
np.int64(30)
>>> preference_order(["tree"]), preference_order(["fence"])
(('diagonal-left', 'diagonal-right', 'forward'), ('forward', 'up'))
>>> obstacle = np.zeros((96, 128), bool); obstacle[30:, 50:80] = True  # a trunk ahead
>>> choose(mask_scores(obstacle, DEFAULT_MASKS), preference_order(["pole"]), 0.1)
('diagonal-left', True)

"Obstacle ahead" in one photo (`MRFPolicy.obstacle_ahead`, what `visavoid score` ranks real
photos by) is the forward manoeuvre's own test: the share of obstacle in its mask of the
model's labels, the worst over the classes, and the photo is blocked when forward is not
safe (the share at least `threshold`). A soft share, from the MRF's marginals, is given
beside it.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, field_validator

from visavoid.core.config import config
from visavoid.core.step import ReportingPolicy
from visavoid.errors import ConfigError
from visavoid.robot.interfaces import MANOEUVRES, Manoeuvre, Observation

#: obstacle classes that stand up from the ground: avoided sideways
VERTICAL_CLASSES = ("tree", "pole", "building")
#: obstacle classes that run across the way: avoided over the top
HORIZONTAL_CLASSES = ("fence",)
#: the paper's preference orders (Section V)
PREFERENCE = {
    "vertical": ("diagonal-left", "diagonal-right", "forward"),
    "horizontal": ("forward", "up"),
}
#: the order when vertical and horizontal classes run together (not in the paper): the
#: travel direction first, then the sideways evasions, then over the top
MIXED_ORDER = ("forward", "diagonal-left", "diagonal-right", "up")


@dataclass(frozen=True)
class ManoeuvreMask:
    """The image region a manoeuvre flies through.

    Attributes:
        manoeuvre: one of `MANOEUVRES`.
        box: (left, right, top, bottom) as fractions of the image width and height.
    """

    manoeuvre: str
    box: tuple[float, float, float, float]

    def __post_init__(self) -> None:
        Manoeuvre(self.manoeuvre)  # KeyError with a did-you-mean for unknown names
        x0, x1, y0, y1 = self.box
        if not (0.0 <= x0 < x1 <= 1.0 and 0.0 <= y0 < y1 <= 1.0):
            raise ConfigError(
                f"The mask of {self.manoeuvre!r} must be (left, right, top, bottom) fractions "
                f"with 0 <= left < right <= 1 and 0 <= top < bottom <= 1. Got {self.box}."
            )

    def pixels(self, height: int, width: int) -> np.ndarray:
        """(height, width) bool mask: the pixels whose centres lie inside the box."""
        x0, x1, y0, y1 = self.box
        cols = (np.arange(width) + 0.5) / width
        rows = (np.arange(height) + 0.5) / height
        return ((rows >= y0) & (rows < y1))[:, None] & ((cols >= x0) & (cols < x1))[None, :]


#: The default library for the aerial robot's 70° camera, level at hover height: the
#: horizon is the middle row. Obstacles at the robot's height lie around it, the ground
#: below it. Forward, diagonal-left and diagonal-right look from just above the horizon to
#: the bottom of the centre (±10° about the axis), left and right parts of the image (the
#: diagonals fly 30° out; the side masks span 14-35° off the axis); up looks at the upper
#: part of the centre, well above a fence's top seen from 2 m. (Masks of 30-70 % and
#: 0-35 % / 65-100 % of the width avoided fewer flanked obstacles: docs/aerial-trials-notes.md.)
DEFAULT_MASKS: tuple[ManoeuvreMask, ...] = (
    ManoeuvreMask("forward", (0.38, 0.62, 0.35, 1.0)),
    ManoeuvreMask("diagonal-left", (0.0, 0.3, 0.35, 1.0)),
    ManoeuvreMask("diagonal-right", (0.7, 1.0, 0.35, 1.0)),
    ManoeuvreMask("up", (0.25, 0.75, 0.0, 0.3)),
)


def preference_order(classes: Sequence[str]) -> tuple[str, ...]:
    """The manoeuvre order for the obstacle classes in use (see the module docstring)."""
    classes = [classes] if isinstance(classes, str) else list(classes)
    unknown = [c for c in classes if c not in VERTICAL_CLASSES + HORIZONTAL_CLASSES]
    if unknown or not classes:
        raise ConfigError(
            f"No preference order for classes {classes}; use classes of "
            f"{VERTICAL_CLASSES + HORIZONTAL_CLASSES}, or give the order explicitly."
        )
    kinds = {"vertical" if c in VERTICAL_CLASSES else "horizontal" for c in classes}
    return PREFERENCE[kinds.pop()] if len(kinds) == 1 else MIXED_ORDER


def mask_scores(obstacle: np.ndarray, masks: Sequence[ManoeuvreMask]) -> dict[str, float]:
    """Share of obstacle pixels inside each manoeuvre's mask.

    Args:
        obstacle: (H, W) bool obstacle map at image resolution.
        masks: the library.

    Returns:
        manoeuvre -> share in [0, 1] (0 for a mask with no pixel at this size).
    """
    obstacle = np.asarray(obstacle, dtype=bool)
    if obstacle.ndim != 2:
        raise ValueError(f"mask_scores needs an (H, W) obstacle map; got shape {obstacle.shape}.")
    out = {}
    for mask in masks:
        px = mask.pixels(*obstacle.shape)
        n = int(px.sum())
        out[mask.manoeuvre] = float(obstacle[px].sum() / n) if n else 0.0
    return out


def choose(scores: dict[str, float], order: Sequence[str], threshold: float) -> tuple[str, bool]:
    """The first manoeuvre of `order` whose score is below `threshold`.

    Returns:
        (manoeuvre, safe). When none is safe: the manoeuvre of `order` with the lowest
        score (the earliest among equals) and False.
    """
    for name in order:
        if scores[name] < threshold:
            return name, True
    best = min(order, key=lambda name: (scores[name], order.index(name)))
    return best, False


def _names(value):
    """Comma-separated text as a tuple of names; anything else as given."""
    if isinstance(value, str):
        return tuple(v.strip() for v in value.split(",") if v.strip())
    return value


@config("the mrf policy")
class MRFPolicyConfig:
    """How the `mrf` policy picks a manoeuvre (the fields of `MRFPolicy`'s options)."""

    classes: tuple[str, ...] | None = None
    threshold: Annotated[float, Field(gt=0, le=1)] = 0.1
    order: tuple[str, ...] | None = None
    masks: dict[str, tuple[float, float, float, float]] | None = None
    inference: Literal["bp", "paper", "spiking", "local"] | None = None

    @field_validator("classes", "order", mode="before")
    @classmethod
    def _split(cls, value):
        return _names(value)


class MRFPolicy(ReportingPolicy):
    """Pick a manoeuvre from one camera image with a trained region MRF.

    Args:
        robot_config: the robot (its first camera is read), usually `AerialConfig`.
        model: path of a model written by `visavoid train mrf` (`.json`/`.npz` pair).
        classes: obstacle classes whose maps are used (comma-separated text or a list);
            None for every class of the model.
        threshold: a manoeuvre is safe when less than this share of its mask is obstacle.
        order: the preference order (comma-separated text or a list of manoeuvres); None
            for `preference_order(classes)`.
        masks: a mapping manoeuvre -> (left, right, top, bottom) box that replaces those
            manoeuvres' masks in `DEFAULT_MASKS` (or `ManoeuvreMask`s); None for the
            defaults.
        inference: override the model's MRF inference ("bp", "paper", "spiking", or
            "local" for the local classifier alone).
        config: the settings as one `MRFPolicyConfig` (its fields are the options above);
            without it, the config saved beside the model, with the options on top.

    `info` after `act`: `scores` (manoeuvre -> obstacle share, the worst over the classes),
    `per_class` (class -> manoeuvre -> share), `safe` (manoeuvre -> bool), `order`,
    `chosen`, `all_unsafe`, `labels` ((C, h, w) bool cell maps), `obstacle` ((h, w) OR map),
    `classes`, `n_spikes` and `energy_j` (spiking inference; else None), `ms` (features,
    inference, total).

    Raises:
        CheckpointError: the model files are missing or invalid.
        ValueError: bad options.
    """

    name = "mrf"
    expert = False

    def __init__(
        self, robot_config, model: str | Path, config: MRFPolicyConfig | None = None, **options
    ):
        from visavoid.mrf.region_mrf import RegionMRF

        if isinstance(options.get("masks"), (list, tuple)):
            options["masks"] = {m.manoeuvre: m.box for m in options["masks"]}
        from visavoid.policies import resolve_config

        self.config = config = resolve_config("mrf", model, config, options)
        classes, threshold, order = config.classes, config.threshold, config.order
        masks, inference = config.masks, config.inference
        self.model = RegionMRF.load(model)
        self.local_only = inference == "local"
        if inference is not None and not self.local_only:
            self.model.set_params(inference=inference)
            self.model._validate_params()
        self.classes = tuple(self.model.classes_ if classes is None else classes)
        missing = [c for c in self.classes if c not in self.model.classes_]
        if missing or not self.classes:
            raise ConfigError(
                f"MRFPolicy: the model {model} has classifiers for {list(self.model.classes_)}; "
                f"classes {list(self.classes)} are not all among them."
            )
        self.threshold = float(threshold)
        self.order = tuple(preference_order(self.classes) if order is None else order)
        for name in self.order:
            Manoeuvre(name)
        if not self.order or len(set(self.order)) != len(self.order):
            raise ConfigError(f"MRFPolicy: order must name distinct manoeuvres; got {self.order}.")
        if isinstance(masks, dict):
            boxes = {m.manoeuvre: m.box for m in DEFAULT_MASKS}
            for name, box in masks.items():
                Manoeuvre(name)
                if not (isinstance(box, (list, tuple)) and len(box) == 4):
                    raise ConfigError(
                        f"MRFPolicy: the mask of {name!r} must be [left, right, top, bottom] "
                        f"fractions; got {box!r}."
                    )
                boxes[name] = tuple(float(v) for v in box)
            masks = [ManoeuvreMask(name, box) for name, box in boxes.items()]
        self.masks = tuple(DEFAULT_MASKS if masks is None else masks)
        have = {m.manoeuvre for m in self.masks}
        if len(have) != len(self.masks) or not set(self.order) <= have:
            raise ConfigError(
                f"MRFPolicy: the mask library must hold one mask per manoeuvre of the order "
                f"{self.order}; it has {[m.manoeuvre for m in self.masks]}."
            )
        self.camera = robot_config.cameras[0].name
        self.cell_px = self.model.filter_bank_.config.cell_px
        self.info: dict = {}

    def reset(self, seed: int | None = None) -> None:
        self.info = {}

    def obstacle_maps(self, image: np.ndarray):
        """(labels (C, h, w) bool cell maps of `classes`, prediction, ms dict) for an image."""
        t0 = time.perf_counter()
        if np.ndim(image) != 3:
            raise ValueError(f"MRFPolicy needs one (H, W, 3) image; got shape {np.shape(image)}.")
        features = self.model.filter_bank_.transform(image)
        t1 = time.perf_counter()
        if self.local_only:
            idx = [self.model.classes_.index(c) for c in self.classes]
            labels, prediction = self.model.predict_proba(features)[idx] >= 0.5, None
        else:
            prediction = self.model.predict(features, classes=self.classes)
            labels = prediction.labels
        t2 = time.perf_counter()
        ms = {"features": 1e3 * (t1 - t0), "inference": 1e3 * (t2 - t1)}
        return labels, prediction, ms

    @property
    def obstacle_ahead_rule(self) -> str:
        """How `obstacle_ahead` scores and decides, in words (for a report)."""
        return (
            f"score: the share of obstacle ({', '.join(self.classes)}: the worst class) in "
            f"the forward manoeuvre's mask of the model's labels, the photo at its own size; "
            f"blocked when forward is not safe (share at least {self.threshold:g})"
        )

    def obstacle_ahead(self, image: np.ndarray) -> dict:
        """Whether the way straight on is blocked in one RGB image of any size: the forward
        manoeuvre's test of `decide` (its mask of the model's labels, the worst over the
        classes, against `threshold`).

        The score is the hard share, the quantity the policy thresholds, so that a ranking
        by it and the blocked decision describe the same test; "soft" is the mean of the
        MRF's marginals (the local probabilities with `inference="local"`) over the mask,
        which ties less often.

        Returns:
            {"score": obstacle share in [0, 1]; "soft": the soft share in [0, 1];
            "blocked": score >= threshold; "per_class": {class: share}}.

        Raises:
            ConfigError: the mask library has no forward mask.
        """
        from visavoid.mrf.metrics import cells_to_pixels

        mask = next((m for m in self.masks if m.manoeuvre == "forward"), None)
        if mask is None:
            raise ConfigError(
                f"MRFPolicy: obstacle_ahead reads the forward mask; the library has "
                f"{[m.manoeuvre for m in self.masks]}."
            )
        labels, prediction, _ = self.obstacle_maps(image)
        if prediction is not None:
            soft = prediction.marginals
        else:  # inference "local": the local probabilities
            idx = [self.model.classes_.index(c) for c in self.classes]
            soft = self.model.predict_proba(image)[idx]
        shape = np.shape(image)[:2]
        px = mask.pixels(*shape)
        n = max(int(px.sum()), 1)
        hard = cells_to_pixels(labels, self.cell_px, shape)[:, px].sum(axis=1) / n
        soft = cells_to_pixels(soft, self.cell_px, shape)[:, px].sum(axis=1) / n
        score = float(hard.max())
        return {
            "score": score,
            "soft": float(soft.max()),
            "blocked": score >= self.threshold,
            "per_class": {c: float(v) for c, v in zip(self.classes, hard, strict=True)},
        }

    def _act(self, obs: Observation) -> Manoeuvre:
        """The manoeuvre for the image (`decide`: with its scores, manoeuvre -> obstacle share,
        and in `info` the maps, the safe set and the timings)."""
        from visavoid.mrf.metrics import cells_to_pixels

        t0 = time.perf_counter()
        if self.camera not in obs.images:
            raise ValueError(
                f"MRFPolicy reads camera {self.camera!r}; the observation has {sorted(obs.images)}."
            )
        image = obs.images[self.camera]
        labels, prediction, ms = self.obstacle_maps(image)
        pixels = cells_to_pixels(labels, self.cell_px, image.shape[:2])
        per_class = {c: mask_scores(pixels[k], self.masks) for k, c in enumerate(self.classes)}
        scores = {m.manoeuvre: max(per_class[c][m.manoeuvre] for c in self.classes)
                  for m in self.masks}  # fmt: skip
        chosen, safe = choose(scores, self.order, self.threshold)
        energy = (
            None
            if prediction is None or prediction.energy_pj is None
            else (prediction.energy_pj * 1e-12)
        )
        ms["total"] = 1e3 * (time.perf_counter() - t0)
        self.info = {
            "scores": scores,
            "per_class": per_class,
            "safe": {m: scores[m] < self.threshold for m in scores},
            "order": self.order,
            "chosen": chosen,
            "all_unsafe": not safe,
            "labels": labels,
            "obstacle": labels.any(axis=0),
            "classes": self.classes,
            "n_spikes": None if prediction is None else prediction.n_spikes,
            "energy_j": energy,
            "ms": ms,
        }
        return Manoeuvre(chosen)


def truth_scores(labels_px: np.ndarray, classes: Sequence[str], masks=DEFAULT_MASKS) -> dict:
    """Mask scores of the true per-pixel labels, the worst over `classes` (as the policy)."""
    from visavoid.mrf.region_mrf import class_value

    per = [mask_scores(labels_px == int(class_value(c)), masks) for c in classes]
    return {m.manoeuvre: max(p[m.manoeuvre] for p in per) for m in masks}


__all__ = [
    "DEFAULT_MASKS",
    "HORIZONTAL_CLASSES",
    "MANOEUVRES",
    "MIXED_ORDER",
    "PREFERENCE",
    "VERTICAL_CLASSES",
    "MRFPolicy",
    "ManoeuvreMask",
    "choose",
    "mask_scores",
    "preference_order",
    "truth_scores",
]
