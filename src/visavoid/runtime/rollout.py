"""`rollout`: the only loop that steps a robot.

Every closed-loop use (trials of each kind, data collection, dataset aggregation, videos,
`visavoid drive`, remote evaluation) is `rollout(robot, policy, task, hooks=...)`; what
differs comes in as the task (start, stop rule, metrics) and the hooks (record, label,
film, count). The Gymnasium environment, whose caller chooses each action, advances the
same loop one step at a time (`Rollout`).

>>> from visavoid.core import Hook
>>> from visavoid.tasks import FixedSteps
>>> from visavoid.robot.interfaces import Command, Observation
>>> class Still:  # a robot that never moves
...     def observe(self): return Observation(t_s=0.0, images={})
...     def apply(self, command): return command
...     def close(self): pass
>>> class Stop:
...     def act(self, obs): return Command(0.0, 0.0)
>>> rollout(Still(), Stop(), FixedSteps(3))
{'steps': 3}
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from visavoid.core.step import Hook, Step, Task


class Rollout:
    """The loop's state, advanced one action at a time: what `rollout` runs, and what a
    caller that owns the loop drives (the Gymnasium environment, whose `step(action)` is
    the agent's). `start()` once, then `step(action)` until it says done, then `end()`.

    Attributes:
        observation: the observation the next action answers (None before `start`).
        last: the last `Step` (None before the first).
    """

    def __init__(self, robot, task: Task, *, hooks: Sequence[Hook] = (), close: bool = False):
        self.robot, self.task, self.hooks, self.close = robot, task, tuple(hooks), close
        self.observation = None
        self.last: Step | None = None
        self._started: list = []
        self._index = 0
        self._ended = False

    def start(self):
        """The task's first observation; the hooks' `on_start` sees it."""
        obs = self.task.start(self.robot)
        for hook in self.hooks:
            if hasattr(hook, "on_start"):
                hook.on_start(obs)
            self._started.append(hook)
        self.observation = obs
        return obs

    def step(self, action, *, info: dict | None = None, act_s: float = 0.0) -> tuple[Step, bool]:
        """Apply `action` (chosen for `observation`), observe, and hand the `Step` to the
        hooks then the task; (the step, whether the task says stop). `info`: the policy's
        outputs for this action (copied); `act_s`: how long choosing it took."""
        if self.observation is None:
            raise RuntimeError("Rollout.step before start().")
        t1 = time.perf_counter()
        executed = self.robot.apply(action)
        t2 = time.perf_counter()
        after = self.robot.observe()
        t3 = time.perf_counter()
        step = Step(
            index=self._index,
            t_s=self.observation.t_s,
            observation=self.observation,
            action=action,
            executed=executed,
            info=dict(info) if info else {},
            next_observation=after,
            act_s=act_s,
            apply_s=t2 - t1,
            observe_s=t3 - t2,
        )
        self.last = step
        for hook in self.hooks:
            if hasattr(hook, "on_step"):
                hook.on_step(step)
        done = bool(self.task.update(self.robot, step))
        if not done:
            self.observation = self.task.next_observation(self.robot, step)
            self._index += 1
        return step, done

    def end(self, error: BaseException | None = None) -> None:
        """The hooks that started get `on_end(last, error)` (each once), and the robot is
        closed when asked; `task.metrics()` then has the result."""
        if not self._ended:
            self._ended = True
            try:
                for hook in self._started:
                    if hasattr(hook, "on_end"):
                        hook.on_end(self.last, error)
            finally:
                if self.close:
                    self.robot.close()


def rollout(
    robot,
    policy,
    task: Task,
    *,
    hooks: Sequence[Hook] = (),
    seed: int | None = None,
    close: bool = False,
):
    """Drive `robot` with `policy` until `task` says stop; return `task.metrics()`.

    Each step: the policy decides on the observation (`policy.decide(obs)`, a `Decision`;
    a policy with only `act(obs)` gives the action and its `info`), the robot applies the
    action and is observed again; the `Step` goes to every hook's `on_step` (in `hooks`
    order), then to `task.update`, which ends the rollout by returning True. The policy
    then sees `task.next_observation(robot, step)`.

    Args:
        robot: a `visavoid.robot.Robot` (`observe`, `apply`, `close`).
        policy: a `Policy` (`decide(obs) -> Decision`), or anything with `act(obs)`.
        task: the `visavoid.core.Task` (start, stop rule, metrics).
        hooks: `visavoid.core.Hook`s; a hook may leave out any of its methods.
        seed: when given, `policy.reset(seed)` before the start.
        close: close the robot when the rollout ends (also when it fails).

    Returns:
        Whatever `task.metrics()` returns.

    Raises:
        Whatever the policy, the robot, a hook or the task raised; hooks that were started
        get `on_end(last_step, error)` first, and with `close` the robot is closed.
    """
    run = Rollout(robot, task, hooks=hooks, close=close)
    error: BaseException | None = None
    try:
        if seed is not None:
            policy.reset(seed)
        obs = run.start()
        decide = getattr(policy, "decide", None)
        while True:
            t0 = time.perf_counter()
            if decide is not None:
                decision = decide(obs)
                action, info = decision.action, decision.as_info()
            else:  # a plain callable policy: `act` and, if it has one, its `info`
                action = policy.act(obs)
                info = getattr(policy, "info", None)
            act_s = time.perf_counter() - t0
            _, done = run.step(action, info=info, act_s=act_s)
            if done:
                break
            obs = run.observation
    except BaseException as exc:
        error = exc
        raise
    finally:
        run.end(error)
    return task.metrics()
