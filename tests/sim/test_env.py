"""Gymnasium contract over every registered world."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import visavoid.sim.env  # noqa: F401  (registers the ids)
from visavoid.sim.env import COLLISION_PENALTY, VisavoidEnv
from visavoid.sim.worlds import registry


@pytest.mark.parametrize("world", list(registry()), ids=list(registry()))
def test_check_env_over_every_world(world):
    robot = "aerial" if registry()[world].kind == "outdoor" else "pioneer"
    env = VisavoidEnv(world, robot, max_steps=4)
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    for _ in range(2):
        obs, reward, *_ = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs) and np.isfinite(reward)
    env.close()


def test_same_seed_same_episode():
    def episode():
        env = gym.make("visavoid/Ground-v0", world="lab", robot="fumebot", max_steps=5)
        obs, _ = env.reset(seed=7)
        env.action_space.seed(7)
        trace = [obs["images"]["front"]]
        for _ in range(5):
            obs, *_ = env.step(env.action_space.sample())
            trace.append(obs["images"]["front"])
        env.close()
        return np.stack(trace)

    np.testing.assert_array_equal(episode(), episode())


def test_collision_terminates_with_the_penalty():
    env = VisavoidEnv("corridor", "pioneer", max_steps=400)
    env.reset(seed=0, options={"start": 0})
    # a quarter turn on the spot (0.8 rad/s for 2 s) faces a side wall; then drive into it
    for _ in range(20):
        env.step(np.array([0.0, 0.8], np.float32))
    for _ in range(60):
        _, reward, terminated, truncated, info = env.step(np.array([0.4, 0.0], np.float32))
        if terminated or truncated:
            break
    assert terminated and info["collision"] and reward < -COLLISION_PENALTY / 2
    env.close()


def test_bad_arguments():
    with pytest.raises(ValueError, match="render_mode"):
        VisavoidEnv("office", render_mode="human")
    with pytest.raises(ValueError, match="max_steps"):
        VisavoidEnv("office", max_steps=0)
