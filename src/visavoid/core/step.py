"""What one control step was (`Step`), what watches steps (`Hook`), and what decides when a
rollout ends and what it measured (`Task`).

`visavoid.runtime.rollout` is the loop that makes the steps; this module only names them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

if TYPE_CHECKING:
    from visavoid.robot.interfaces import Command, Manoeuvre, Observation


@dataclass(frozen=True)
class Step:
    """One control step: the policy saw `observation`, chose `action`, the robot executed
    `executed` and then read `next_observation`.

    Attributes:
        index: 0 for the first step of a rollout.
        t_s: simulated (or robot) time of `observation`, s.
        observation: what the policy acted on.
        action: what the policy chose (`Command` or `Manoeuvre`).
        executed: what the robot executed after its limits (`Robot.apply`'s answer).
        info: a shallow copy of the policy's `info` after `act` (mode, key, scores...);
            empty for a policy without one.
        next_observation: the robot's observation after the step.
        act_s: wall time of `policy.act`, s.
        apply_s: wall time of `robot.apply`, s.
        observe_s: wall time of reading `next_observation`, s.

    >>> from visavoid.robot.interfaces import Command, Observation
    >>> obs = Observation(t_s=0.0, images={})
    >>> step = Step(0, 0.0, obs, Command(0.2, 0.0), Command(0.2, 0.0), {}, obs)
    >>> step.index, step.executed.v_m_s, step.info
    (0, 0.2, {})
    """

    index: int
    t_s: float
    observation: Observation
    action: Command | Manoeuvre
    executed: Command | Manoeuvre
    info: Mapping[str, Any]
    next_observation: Observation
    act_s: float = 0.0
    apply_s: float = 0.0
    observe_s: float = 0.0


class Hook:
    """Watches a rollout; every method is optional (this base does nothing).

    `on_start` gets the first observation before the policy acts; `on_step` each `Step` in
    order, after the robot executed it and before the task decides whether to stop;
    `on_end` the last step (None when there was none) and the exception that ended the
    rollout (None for a normal end). `on_end` runs for every hook whose `on_start` ran,
    also when a hook or the policy raised; the exception then propagates.

    >>> class Count(Hook):
    ...     n = 0
    ...     def on_step(self, step):
    ...         self.n += 1
    >>> Count().n
    0
    """

    def on_start(self, observation: Observation) -> None:
        """Before the first step."""

    def on_step(self, step: Step) -> None:
        """After each step."""

    def on_end(self, last: Step | None, error: BaseException | None) -> None:
        """After the last step, or when the rollout failed (`error`)."""


@runtime_checkable
class Task(Protocol):
    """A trial kind: where the robot starts, when the rollout stops, what it measured.

    A task object serves one rollout: `start` resets its tallies.
    """

    def start(self, robot) -> Observation:
        """Put `robot` at the start (or leave it where it stands); the first observation."""
        ...

    def update(self, robot, step: Step) -> bool:
        """Account `step`; True ends the rollout after it."""
        ...

    def next_observation(self, robot, step: Step) -> Observation:
        """What the policy sees next (usually `step.next_observation`)."""
        ...

    def metrics(self) -> Any:
        """The result of the rollout (a trial result, a record of frames...)."""
        ...
