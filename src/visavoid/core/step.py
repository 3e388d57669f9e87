"""What a policy chose (`Decision`), what one control step was (`Step`), what watches steps
(`Hook`), and what decides when a rollout ends and what it measured (`Task`).

`visavoid.runtime.rollout` is the loop that makes the steps; this module only names them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

if TYPE_CHECKING:
    from visavoid.robot.interfaces import Command, Manoeuvre, Observation


@dataclass(frozen=True)
class Decision:
    """What a policy chose for one observation, and why: `policy.decide(obs)`.

    Attributes:
        action: the `Command` or `Manoeuvre` to apply.
        mode: what the policy did ("drive", "guard", "brake", "rejected", "recovery",
            "turn"...), None for a policy without modes.
        scores: how it scored its choices (key -> score, manoeuvre -> obstacle share,
            heading outputs), None when it has none.
        info: everything else it reports for this decision (internal outputs for plots,
            overlays and tables: the key pressed, the flow field, times to contact...).

    >>> from visavoid.robot.interfaces import Command
    >>> d = Decision(Command(0.2, 0.0), mode="drive", info={"key": "W"})
    >>> d.as_info()
    {'key': 'W', 'mode': 'drive'}
    >>> Decision.from_info(Command(0.2, 0.0), {"mode": "turn", "bias": 0.1}).mode
    'turn'
    """

    action: Command | Manoeuvre
    mode: str | None = None
    scores: Any = None
    info: Mapping[str, Any] = field(default_factory=dict)

    def as_info(self) -> dict:
        """`info` with `mode` and `scores` where set: the flat record a `Step` keeps."""
        out = dict(self.info)
        if self.mode is not None:
            out["mode"] = self.mode
        if self.scores is not None:
            out["scores"] = self.scores
        return out

    @classmethod
    def from_info(cls, action, info: Mapping[str, Any] | None) -> Decision:
        """A decision from an action and a flat record (`mode` and `scores` lifted out)."""
        rest = dict(info or {})
        return cls(action, rest.pop("mode", None), rest.pop("scores", None), rest)


class ReportingPolicy:
    """Base of a policy whose `_act(obs)` returns the action and leaves what it reports in
    `self.info`: `decide` makes the two a `Decision`, `act` gives the action alone.

    >>> from visavoid.robot.interfaces import Command
    >>> class Slow(ReportingPolicy):
    ...     def _act(self, obs):
    ...         self.info = {"mode": "drive", "why": "always"}
    ...         return Command(0.1, 0.0)
    >>> Slow().decide(None).mode, Slow().act(None).v_m_s
    ('drive', 0.1)
    """

    info: dict

    def act(self, obs):
        """The action of `decide(obs)`."""
        return self.decide(obs).action

    def decide(self, obs) -> Decision:
        """The action for `obs` and what the policy reports of it, as a `Decision`."""
        action = self._act(obs)
        return Decision.from_info(action, self.info)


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
        info: the policy's `Decision` as a flat record (`Decision.as_info`: mode, scores
            and the rest); empty for a policy that reports nothing.
        next_observation: the robot's observation after the step.
        act_s: wall time of the policy's decision (`decide`, or `act`), s.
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
