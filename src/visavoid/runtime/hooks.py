"""Hooks for `rollout`: count progress, label steps with an expert, keep the steps.

Recording and filming hooks live beside what they write (`visavoid.data`,
`visavoid.evaluation.video`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from visavoid.core.step import Hook, Step


class Progress(Hook):
    """Advance a progress bar (anything with `update(n)`, e.g. `tqdm`) by one per step.

    >>> class Bar:
    ...     n = 0
    ...     def update(self, k): self.n += k
    >>> bar = Bar(); Progress(bar).on_step(None); bar.n
    1
    """

    def __init__(self, bar):
        self.bar = bar

    def on_step(self, step: Step) -> None:
        self.bar.update(1)


class Labeller(Hook):
    """The expert's label for the state of each step (dataset aggregation, DAgger): the
    policy drives, `label(step.observation)` says what the expert would have done there.

    Attributes:
        labels: one label per step, in order.
        last: the latest label (None before the first step).

    >>> from visavoid.robot.interfaces import Observation
    >>> hook = Labeller(lambda obs: obs.t_s * 10)
    >>> obs = Observation(t_s=0.5, images={})
    >>> hook.on_step(Step(0, 0.5, obs, None, None, {}, obs)); hook.labels
    [5.0]
    """

    def __init__(self, label: Callable[[Any], Any]):
        self.label = label
        self.labels: list = []
        self.last = None

    def on_start(self, observation) -> None:
        self.labels, self.last = [], None

    def on_step(self, step: Step) -> None:
        self.last = self.label(step.observation)
        self.labels.append(self.last)


class StepLog(Hook):
    """Keep every step and what `on_end` reported (for tests and debugging).

    >>> log = StepLog(); log.on_end(None, None); log.events
    [('end', None, None)]
    """

    def __init__(self):
        self.steps: list[Step] = []
        self.events: list[tuple] = []

    def on_start(self, observation) -> None:
        self.events.append(("start", observation))

    def on_step(self, step: Step) -> None:
        self.steps.append(step)
        self.events.append(("step", step.index))

    def on_end(self, last: Step | None, error: BaseException | None) -> None:
        self.events.append(("end", None if last is None else last.index, error))
