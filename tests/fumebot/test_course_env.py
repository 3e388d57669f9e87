"""The course tests as a Gymnasium environment: what the pilot's RL fine-tune trains in."""

from __future__ import annotations

import numpy as np
import pytest

from visavoid.errors import ConfigError, UnknownNameError
from visavoid.fumebot.cnn_inputs import InputLayout
from visavoid.fumebot.course_env import CourseEnv, CourseReward
from visavoid.robot.fumebot_keys import KEYS

W, LEFT, RIGHT = KEYS.index("W"), KEYS.index("W+A"), KEYS.index("W+D")


def _drive(env, keys, seed=0):
    x, info = env.reset(seed=seed)
    out = [(x, 0.0, False, False, info)]
    for a in keys:
        out.append(env.step(a))
        if out[-1][2] or out[-1][3]:
            break
    return out


def test_it_is_a_gymnasium_env_with_the_pilots_input():
    import gymnasium as gym

    layout = InputLayout("stack", stack_offsets=(0, 1, 3), prev_key=True)
    env = CourseEnv(["gate-0.6m"], layout=layout, seconds=1.0)
    assert isinstance(env, gym.Env) and env.action_space == gym.spaces.Discrete(3)
    x, _ = env.reset(seed=0)
    assert x.shape == (6, 60, 80) and x.dtype == np.uint8
    assert env.observation_space.contains(x)
    x, *_ = env.step(LEFT)
    assert env.observation_space.contains(x)
    assert x[3 + LEFT].min() == 255 and x[3 + W].max() == 0  # the key just pressed
    env.close()


def test_the_same_seeds_give_the_same_episodes_and_episodes_walk_the_tests():
    keys = [W] * 10 + [LEFT] * 5 + [W] * 10
    a = _drive(CourseEnv(["gate-0.6m", "corridor-a"], world_seed=7, seconds=2.0), keys)
    b = _drive(CourseEnv(["gate-0.6m", "corridor-a"], world_seed=7, seconds=2.0), keys)
    assert [r for _, r, *_ in a] == [r for _, r, *_ in b]
    assert all(np.array_equal(x, y) for (x, *_), (y, *_) in zip(a, b, strict=True))
    env = CourseEnv(["gate-0.6m", "corridor-a"], world_seed=7, seconds=0.5)
    seen = []
    for _ in range(3):
        _, info = env.reset()
        seen.append((info["test"], info["world_seed"]))
    assert seen == [("gate-0.6m", 7), ("corridor-a", 8), ("gate-0.6m", 9)]


def test_progress_pays_and_the_goal_ends_the_episode():
    env = CourseEnv(["gate-0.6m"], world_seed=3, seconds=30.0)
    steps = _drive(env, [W] * 600)
    rewards = [r for _, r, *_ in steps[1:]]
    assert sum(r > 0 for r in rewards[:20]) >= 15  # driving at the goal shortens the path
    # the operator's drive reaches the goal: the bonus, and the episode ends there
    from visavoid.fumebot.operator import CourseOperator

    env.reset(seed=0)
    operator = CourseOperator(env._task.world, env._task.config)
    for _ in range(600):
        pose = env._run.observation.truth.pose
        _, reward, terminated, truncated, info = env.step(KEYS.index(operator.press(pose)))
        if terminated or truncated:
            break
    assert terminated and info["completed"] and not info["collided"]
    assert reward > CourseReward().goal * 0.9
    assert info["episode_result"]["completed"]


def test_contact_costs_and_ends_it_and_switches_cost_each_time():
    # turned 90 degrees to a corridor wall, W drives into it
    env = CourseEnv(["wall90"], world_seed=0, seconds=20.0,
                    reward=CourseReward(progress=0.0, goal=0.0, switch=0.0))  # fmt: skip
    steps = _drive(env, [W] * 400)
    _, reward, terminated, truncated, info = steps[-1]
    assert terminated and not truncated and info["collided"] and reward == -5.0
    assert all(r == 0.0 for _, r, *_ in steps[1:-1])
    only_switches = CourseReward(progress=0.0, contact=0.0, goal=0.0, switch=1.0)
    env = CourseEnv(["gate-1.2m"], world_seed=0, seconds=2.0, reward=only_switches)
    keys = [W, W, LEFT, LEFT, RIGHT, W, W]
    rewards = [r for _, r, *_ in _drive(env, keys)[1:]]
    assert rewards == [0.0, 0.0, -1.0, 0.0, -1.0, -1.0, 0.0]
    assert env.switches == 3


def test_the_time_limit_truncates():
    env = CourseEnv(["gate-1.2m"], seconds=0.5)
    steps = _drive(env, [W] * 50)
    assert len(steps) == 1 + 10 and steps[-1][3] and not steps[-1][2]


def test_bad_input_is_refused_with_what_to_do():
    with pytest.raises(UnknownNameError, match="Did you mean: `corridor-c`"):
        CourseEnv(["corridor-x"])
    with pytest.raises(ValueError, match="recurrent"):
        CourseEnv(["gate"], layout=InputLayout("recurrent"))
    with pytest.raises(ConfigError, match="contact"):
        CourseReward(contact=-1.0)
    env = CourseEnv(["gate"], seconds=1.0)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(W)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="key index"):
        env.step(3)
    env.close()


def test_the_path_length_falls_towards_the_goal_and_is_a_length():
    from visavoid.fumebot.operator import CourseOperator
    from visavoid.robot.fumebot_keys import fumebot_config
    from visavoid.sim.worlds import make_world

    world = make_world("gate", 0, variant="standing")
    op = CourseOperator(world, fumebot_config())
    gx, gy = world.goal_m
    assert op.path_length_m(gx, gy) < 0.05
    x0, y0, _ = world.starts[0]
    straight = float(np.hypot(gx - x0, gy - y0))
    assert straight - 0.1 <= op.path_length_m(x0, y0) <= straight * 1.5
