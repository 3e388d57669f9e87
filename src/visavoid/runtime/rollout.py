"""`rollout`: the only loop that steps a robot.

Every closed-loop use (trials of each kind, data collection, dataset aggregation, videos,
`visavoid drive`, remote evaluation) is `rollout(robot, policy, task, hooks=...)`; what
differs comes in as the task (start, stop rule, metrics) and the hooks (record, label,
film, count).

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

    Each step: the policy acts on the observation, the robot applies the action and is
    observed again; the `Step` goes to every hook's `on_step` (in `hooks` order), then to
    `task.update`, which ends the rollout by returning True. The policy then sees
    `task.next_observation(robot, step)`.

    Args:
        robot: a `visavoid.robot.Robot` (`observe`, `apply`, `close`).
        policy: anything with `act(obs)`; its `info` dict, if any, is copied into each step.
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
    started: list = []
    last: Step | None = None
    error: BaseException | None = None
    try:
        if seed is not None:
            policy.reset(seed)
        obs = task.start(robot)
        for hook in hooks:
            if hasattr(hook, "on_start"):
                hook.on_start(obs)
            started.append(hook)
        index = 0
        while True:
            t0 = time.perf_counter()
            action = policy.act(obs)
            t1 = time.perf_counter()
            executed = robot.apply(action)
            t2 = time.perf_counter()
            after = robot.observe()
            t3 = time.perf_counter()
            info = getattr(policy, "info", None)
            step = Step(
                index=index,
                t_s=obs.t_s,
                observation=obs,
                action=action,
                executed=executed,
                info=dict(info) if info else {},
                next_observation=after,
                act_s=t1 - t0,
                apply_s=t2 - t1,
                observe_s=t3 - t2,
            )
            last = step
            for hook in hooks:
                if hasattr(hook, "on_step"):
                    hook.on_step(step)
            if task.update(robot, step):
                break
            obs = task.next_observation(robot, step)
            index += 1
    except BaseException as exc:
        error = exc
        raise
    finally:
        try:
            for hook in started:
                if hasattr(hook, "on_end"):
                    hook.on_end(last, error)
        finally:
            if close:
                robot.close()
    return task.metrics()
