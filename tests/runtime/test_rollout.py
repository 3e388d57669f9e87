"""`rollout`: hooks see every step in order, the task ends the loop, errors propagate with
the hooks ended and the robot closed."""

from __future__ import annotations

import numpy as np
import pytest

from visavoid.core import Hook, Step
from visavoid.robot.interfaces import Command, Observation, Truth
from visavoid.runtime import Labeller, Progress, StepLog, rollout
from visavoid.tasks import FixedSteps


class LineRobot:
    """Drives along x: each step moves it by the executed speed (clipped to 0.5 m/s) times
    0.1 s; `observe` is cached until the next `apply`, as the simulated robots."""

    def __init__(self, collide_at_step: int | None = None):
        self.x, self.t, self.steps, self.closed = 0.0, 0.0, 0, False
        self.collide_at_step = collide_at_step
        self.applied: list[Command] = []
        self._obs = None

    def observe(self) -> Observation:
        if self._obs is None:
            hit = self.collide_at_step is not None and self.steps >= self.collide_at_step
            truth = Truth(pose=np.array([self.x, 0.0, 0.0]), collision=hit)
            self._obs = Observation(t_s=round(self.t, 9), images={}, truth=truth)
        return self._obs

    def apply(self, command: Command) -> Command:
        executed = Command(min(command.v_m_s, 0.5), command.w_rad_s)
        self.applied.append(command)
        self.x += 0.1 * executed.v_m_s
        self.t += 0.1
        self.steps += 1
        self._obs = None
        return executed

    def close(self) -> None:
        self.closed = True


class Faster:
    """Asks for 0.4 m/s more each step; its `info` dict is changed in place."""

    def __init__(self):
        self.info: dict = {"n": 0}
        self.seeds: list = []

    def reset(self, seed=None):
        self.seeds.append(seed)

    def act(self, obs):
        self.info["n"] += 1
        return Command(0.4 * self.info["n"], 0.0)


class Recorder(Hook):
    def __init__(self, name, events):
        self.name, self.events = name, events

    def on_start(self, obs):
        self.events.append((self.name, "start", obs.t_s))

    def on_step(self, step):
        self.events.append((self.name, "step", step.index))

    def on_end(self, last, error):
        self.events.append((self.name, "end", None if last is None else last.index, error))


def test_hooks_are_called_in_order_with_each_step():
    events: list = []
    robot, log = LineRobot(), StepLog()
    rollout(
        robot,
        Faster(),
        FixedSteps(3),
        hooks=[Recorder("a", events), Recorder("b", events), log],
    )
    assert events == [
        ("a", "start", 0.0),
        ("b", "start", 0.0),
        ("a", "step", 0),
        ("b", "step", 0),
        ("a", "step", 1),
        ("b", "step", 1),
        ("a", "step", 2),
        ("b", "step", 2),
        ("a", "end", 2, None),
        ("b", "end", 2, None),
    ]
    steps = log.steps
    assert [s.index for s in steps] == [0, 1, 2]
    assert [s.t_s for s in steps] == [0.0, 0.1, 0.2]
    # the chosen action is the policy's, the executed one the robot's answer after its limit
    assert [s.action.v_m_s for s in steps] == pytest.approx([0.4, 0.8, 1.2])
    assert [s.executed.v_m_s for s in steps] == pytest.approx([0.4, 0.5, 0.5])
    assert robot.applied == [s.action for s in steps]
    # each step's next observation is what the policy saw in the next step
    assert steps[0].next_observation is steps[1].observation
    assert steps[1].next_observation is steps[2].observation
    # info is a copy per step, not the policy's live dict
    assert [s.info["n"] for s in steps] == [1, 2, 3]
    assert all(s.act_s >= 0 and s.apply_s >= 0 and s.observe_s >= 0 for s in steps)


def test_the_task_stops_the_loop_and_its_metrics_are_returned():
    robot = LineRobot()
    assert rollout(robot, Faster(), FixedSteps(5)) == {"steps": 5}
    assert robot.steps == 5 and not robot.closed


def test_a_task_may_stop_after_the_first_step():
    robot = LineRobot()
    assert rollout(robot, Faster(), FixedSteps(1), close=True) == {"steps": 1}
    assert robot.steps == 1 and robot.closed


def test_seed_resets_the_policy_before_the_start():
    policy = Faster()
    rollout(LineRobot(), policy, FixedSteps(1), seed=7)
    rollout(LineRobot(), policy, FixedSteps(1))
    assert policy.seeds == [7]


class Boom(Hook):
    def on_step(self, step):
        if step.index == 1:
            raise RuntimeError("hook failed at step 1")


def test_a_hooks_error_propagates_after_the_hooks_end_and_the_robot_closes():
    events: list = []
    robot = LineRobot()
    with pytest.raises(RuntimeError, match="hook failed at step 1"):
        rollout(robot, Faster(), FixedSteps(5), hooks=[Recorder("a", events), Boom()], close=True)
    assert robot.closed and robot.steps == 2
    end = events[-1]
    assert end[:3] == ("a", "end", 1) and isinstance(end[3], RuntimeError)


def test_a_policys_error_ends_the_hooks_with_no_step():
    class Broken:
        def act(self, obs):
            raise ValueError("no scan")

    events: list = []
    robot = LineRobot()
    with pytest.raises(ValueError, match="no scan"):
        rollout(robot, Broken(), FixedSteps(2), hooks=[Recorder("a", events)], close=True)
    assert events[-1][:3] == ("a", "end", None) and robot.closed and robot.steps == 0


def test_hooks_may_leave_out_methods():
    class OnlyStep:
        def __init__(self):
            self.n = 0

        def on_step(self, step):
            self.n += 1

    hook = OnlyStep()
    rollout(LineRobot(), Faster(), FixedSteps(2), hooks=[hook])
    assert hook.n == 2


def test_the_labeller_labels_the_state_each_step_saw():
    labeller = Labeller(lambda obs: round(float(obs.truth.pose[0]), 6))
    log = StepLog()
    rollout(LineRobot(), Faster(), FixedSteps(3), hooks=[labeller, log])
    assert labeller.labels == [round(float(s.observation.truth.pose[0]), 6) for s in log.steps]
    assert labeller.labels == [0.0, 0.04, 0.09] and labeller.last == 0.09


def test_progress_counts_steps():
    class Bar:
        n = 0

        def update(self, k):
            self.n += k

    bar = Bar()
    rollout(LineRobot(), Faster(), FixedSteps(4), hooks=[Progress(bar)])
    assert bar.n == 4


def test_step_is_frozen():
    obs = Observation(t_s=0.0, images={})
    step = Step(0, 0.0, obs, Command(0, 0), Command(0, 0), {}, obs)
    with pytest.raises(AttributeError):
        step.index = 1


def test_a_policys_decision_is_the_steps_record_and_act_is_not_called():
    """A policy with `decide` gives the rollout a typed `Decision`: the step keeps its
    action, mode and scores (and the rest of its info), and `act` is never asked."""
    from visavoid.core import Decision

    class Deciding:
        def decide(self, obs):
            mode = "slow" if obs.t_s < 0.15 else "fast"
            return Decision(Command(0.1, 0.0), mode=mode, scores={"go": 0.9}, info={"k": 1})

        def act(self, obs):
            raise AssertionError("rollout must use decide")

    log = StepLog()
    rollout(LineRobot(), Deciding(), FixedSteps(3), hooks=[log])
    assert [s.info["mode"] for s in log.steps] == ["slow", "slow", "fast"]
    assert all(s.info == {"k": 1, "mode": s.info["mode"], "scores": {"go": 0.9}} for s in log.steps)
    assert [s.action for s in log.steps] == [Command(0.1, 0.0)] * 3


def test_the_environment_steps_the_same_loop():
    """`VisavoidEnv.step` advances a `Rollout`: the reward is the distance of the step and
    the episode's steps are counted by its task."""
    import gymnasium as gym

    import visavoid.sim.env  # noqa: F401 - registers the ids

    env = gym.make("visavoid/Ground-v0", world="corridor", robot="pioneer", max_steps=3)
    env.reset(seed=0, options={"start": 0})
    rewards = [env.step(np.array([0.2, 0.0], np.float32))[1] for _ in range(2)]
    inner = env.unwrapped
    assert inner._run.last.index == 1 and inner._task.steps == 2
    assert all(0.01 < r < 0.03 for r in rewards)  # 0.2 m/s for 0.1 s
    *_, truncated, _ = env.step(np.array([0.2, 0.0], np.float32))
    assert truncated
    env.close()
