"""Reference policies for the aerial robot: what the `mrf` policy is measured against.

- `TruthPolicy` (`truth`): the `mrf` policy's own decision rule (masks, threshold,
  preference order) applied to the simulator's true per-pixel labels: the choice a perfect
  obstacle map would make. An expert: it reads `obs.truth`.
- `BlindPolicy` (`blind`): never looks; always the first manoeuvre of the preference order.
- `RandomPolicy` (`random`): a manoeuvre drawn uniformly from the whole library
  (`MANOEUVRES`: forward, diagonal-left, diagonal-right, up; all of them go forward, the
  library has no stop or back-off), from its seed.

They report what `visavoid.tasks.aerial.HoverTask` judges an `mrf` policy by (`classes`,
`masks`, `threshold`, `order`, `cell_px`; `info` with `scores`, `safe`, `all_unsafe`,
`obstacle`), so a hover trial runs any of them by name (`AerialTrialSpec(policy=...)`).
The two that never look have no obstacle map (`info["obstacle"]` None, `cell_px` None):
their trials have no classification rate.

>>> BlindPolicy(["pole"]).decide(None).action.name
'diagonal-left'
>>> a, b = RandomPolicy(["pole"], seed=3), RandomPolicy(["pole"], seed=3)
>>> [a.act(None).name for _ in range(5)] == [b.act(None).name for _ in range(5)]
True
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from visavoid.core.step import ReportingPolicy
from visavoid.mrf.policy import DEFAULT_MASKS, choose, preference_order, truth_scores
from visavoid.robot.interfaces import MANOEUVRES, Manoeuvre

#: the classes of the sequence course (the paper's fence-and-pole flight)
SEQUENCE_CLASSES = ("fence", "pole")


class _HoverBaseline(ReportingPolicy):
    """What the three share: classes, the masks, the threshold and the preference order."""

    name = "baseline"
    expert = False
    cell_px = None  # no obstacle map of cells

    def __init__(self, classes: Sequence[str], *, threshold: float = 0.1, order=None):
        from visavoid._validation import check_range

        self.classes = (classes,) if isinstance(classes, str) else tuple(classes)
        check_range(type(self).__name__, "threshold", threshold, 0.0, 1.0, low_open=True)
        self.threshold = float(threshold)
        self.order = tuple(order or preference_order(self.classes))
        for name in self.order:
            Manoeuvre(name)
        self.masks = DEFAULT_MASKS
        self.info: dict = {}

    def reset(self, seed: int | None = None) -> None:
        self.info = {}

    def _report(self, chosen: str, scores: dict, safe: dict, obstacle=None) -> Manoeuvre:
        self.info = {
            "scores": scores,
            "safe": safe,
            "order": self.order,
            "chosen": chosen,
            "all_unsafe": not any(safe[m] for m in self.order),
            "obstacle": obstacle,
            "classes": self.classes,
            "n_spikes": None,
            "energy_j": None,
        }
        return Manoeuvre(chosen)


class TruthPolicy(_HoverBaseline):
    """The true per-pixel labels through the manoeuvre masks and preference order: the
    choice a perfect obstacle map would make (an expert: it reads `obs.truth`).

    Args:
        classes: the obstacle classes looked at.
        threshold: a manoeuvre is safe below this share of obstacle pixels in its mask.
        order: the preference order (default: the classes', as the mrf policy).

    Its obstacle map (`info["obstacle"]`) is the true labels of `classes`, one pixel a cell.
    """

    name = "truth"
    expert = True
    cell_px = 1

    def __init__(self, classes=SEQUENCE_CLASSES, *, threshold: float = 0.1, order=None):
        super().__init__(classes, threshold=threshold, order=order)

    def _act(self, obs) -> Manoeuvre:
        from visavoid.mrf.region_mrf import class_value

        if obs is None or obs.truth is None or not obs.truth.labels:
            raise ValueError("TruthPolicy reads the simulator's labels; this robot has none.")
        labels = next(iter(obs.truth.labels.values()))
        scores = truth_scores(labels, self.classes, self.masks)
        chosen, _ = choose(scores, self.order, self.threshold)
        safe = {m: s < self.threshold for m, s in scores.items()}
        obstacle = np.isin(labels, [int(class_value(c)) for c in self.classes])
        return self._report(chosen, scores, safe, obstacle)


class BlindPolicy(_HoverBaseline):
    """Never looks: the first manoeuvre of the preference order, every manoeuvre taken for
    safe (what `mrf` with threshold 1.0 flies, without running a model).

    Args:
        classes: the obstacle classes (they set the order).
        order: the preference order (default: the classes').
    """

    name = "blind"

    def _act(self, obs) -> Manoeuvre:
        safe = {m.manoeuvre: True for m in self.masks}
        return self._report(self.order[0], {}, safe)


class RandomPolicy(_HoverBaseline):
    """A manoeuvre drawn uniformly from the whole library (`MANOEUVRES`), never looking.

    Args:
        classes: the obstacle classes (for the order that the trial reports).
        seed: seeds the draws (`reset(seed)` seeds them again).
        choices: the manoeuvres drawn from (default: the whole library).
    """

    name = "random"

    def __init__(self, classes: Sequence[str], *, seed: int = 0, choices=MANOEUVRES, **kw):
        super().__init__(classes, **kw)
        self.choices = tuple(choices)
        for name in self.choices:
            Manoeuvre(name)
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        self.info = {}
        if seed is not None:
            self._rng = np.random.default_rng([int(seed), 29])

    def _act(self, obs) -> Manoeuvre:
        chosen = self.choices[int(self._rng.integers(len(self.choices)))]
        safe = {m.manoeuvre: True for m in self.masks}
        return self._report(chosen, {}, safe)


#: hover-trial policy name -> class (`AerialTrialSpec.policy`; "mrf" is `MRFPolicy`)
BASELINES = {"truth": TruthPolicy, "blind": BlindPolicy, "random": RandomPolicy}

__all__ = ["BASELINES", "SEQUENCE_CLASSES", "BlindPolicy", "RandomPolicy", "TruthPolicy"]
