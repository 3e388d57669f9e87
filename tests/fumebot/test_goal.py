"""The goal input (the plan): where the course's goal lies from the robot, as input planes,
trained from the recorded poses and driven from the goal given at the start and the
dead-reckoned pose."""

from __future__ import annotations

import math

import numpy as np
import pytest

from visavoid.errors import ConfigError
from visavoid.fumebot.cnn import CNNPilot
from visavoid.fumebot.cnn_inputs import GOAL_PLANES, InputLayout, goal_planes
from visavoid.fumebot.policy import Odometer
from visavoid.fumebot.samples import KeySamples, goal_in_robot_frame
from visavoid.robot.fumebot_keys import KEYS


def test_the_goal_column_follows_the_bearing_and_saturates_outside_the_view():
    ahead, left, right, behind = goal_planes(
        np.array([[3.0, 0.0], [3.0, 1.0], [3.0, -1.0], [-3.0, 0.5]])
    )
    cols = [int(p[0, 30].argmax()) for p in (ahead, left, right, behind)]
    assert cols[1] < cols[0] < cols[2]  # a goal to the left is drawn left of the centre
    assert abs(cols[0] - 39.5) <= 0.5 and cols[3] == 0  # behind, to the left: the edge
    assert (ahead[0] == ahead[0, :1]).all()  # a vertical band: every row alike
    # cos, sin: constant planes; the distance grows with the distance
    assert ahead[1, 0, 0] == 255 and ahead[2, 0, 0] in (127, 128) and behind[1, 0, 0] < 5
    assert left[2, 5, 5] > 128 > right[2, 5, 5]
    near, far = goal_planes(np.array([[1.0, 0.0], [4.0, 0.0]]))
    assert near[3, 0, 0] < far[3, 0, 0]


def test_a_mirrored_input_holds_the_mirrored_goal():
    layout = InputLayout("stack", stack_offsets=(0, 1), prev_key=True, goal=True)
    assert layout.in_channels == 2 + GOAL_PLANES + len(KEYS)
    rng = np.random.default_rng(0)
    n = 6
    goal = rng.uniform(-3, 3, (n, 2)).astype(np.float32)
    samples = KeySamples(rng.integers(0, 256, (n, 60, 80), dtype=np.uint8),
                         rng.integers(0, 3, n).astype(np.int8), np.zeros(n, int), np.arange(n),
                         goal=goal)  # fmt: skip
    x = layout.of_samples(samples, np.arange(n))
    flip = np.ones(n, bool)
    xm, ym, _ = layout.mirrored(x, samples.key.copy(), None, flip)
    planes = slice(2, 2 + GOAL_PLANES)
    expected = goal_planes(goal * np.array([1.0, -1.0], np.float32))
    np.testing.assert_allclose(xm[:, planes], expected, atol=1)
    assert (ym == 2 - samples.key).all()
    assert (xm[:, -3:] == x[:, -3:][:, ::-1]).all()  # the previous key's planes swap too
    with pytest.raises(ValueError, match="goal=True"):
        layout.of_samples(KeySamples(samples.gray, samples.key, samples.episode, samples.frame),
                          np.arange(n))  # fmt: skip
    with pytest.raises(ValueError, match="given none"):
        layout.from_history([samples.gray[0]])


def test_goal_in_robot_frame_and_the_odometer_agree():
    rng = np.random.default_rng(1)
    odo, pose = Odometer(), np.zeros(3)
    for _ in range(200):  # an arc: the odometer and the exact pose stay together
        v, w, dt = 0.2, rng.uniform(-0.6, 0.6), 0.05
        odo.move(v, w, dt)
        if abs(w) > 1e-9:
            yaw, r = pose[2], v / w
            dx = r * (math.sin(yaw + w * dt) - math.sin(yaw))
            dy = r * (math.cos(yaw) - math.cos(yaw + w * dt))
            pose = pose + np.array([dx, dy, w * dt])
    goal = (3.0, 1.0)
    np.testing.assert_allclose(odo.pose, pose, atol=1e-3)
    np.testing.assert_allclose(odo.to_robot(goal), goal_in_robot_frame(pose, goal)[0], atol=1e-3)


def _toward_the_goal(rng, n):
    """Noise frames labelled with the key that turns towards the goal (W when it is ahead)."""
    left = rng.uniform(-2, 2, n)
    goal = np.stack([rng.uniform(0.5, 3, n), left], 1).astype(np.float32)
    key = np.where(left > 0.3, 0, np.where(left < -0.3, 2, 1)).astype(np.int8)
    return KeySamples(rng.integers(0, 256, (n, 60, 80), dtype=np.uint8), key,
                      np.arange(n) // 64, np.arange(n) % 64, goal=goal)  # fmt: skip


def test_a_goal_model_learns_the_side_the_goal_is_on():
    rng = np.random.default_rng(0)
    train, held_out = _toward_the_goal(rng, 256), _toward_the_goal(rng, 200)
    pilot = CNNPilot("small", "none", goal=True, epochs=4, balance="none", seed=0).fit(train)
    # the frames are noise: only the goal tells (the largest class is about 42 %)
    assert pilot.accuracy(held_out) > 0.75
    with pytest.raises(ConfigError, match="goal works with memory none"):
        CNNPilot("small", "recurrent", goal=True)


@pytest.fixture(scope="module")
def goal_model(tmp_path_factory):
    from visavoid.fumebot.policy import CNNPolicyConfig
    from visavoid.policies import save_policy_config

    rng = np.random.default_rng(0)
    n = 64
    samples = KeySamples(rng.integers(0, 256, (n, 60, 80), dtype=np.uint8),
                         rng.integers(0, 3, n).astype(np.int8), np.zeros(n, int), np.arange(n),
                         goal=rng.uniform(-3, 3, (n, 2)).astype(np.float32))  # fmt: skip
    path = tmp_path_factory.mktemp("goal") / "pilot"
    CNNPilot("small", "stack", stack_offsets=(0, 1), goal=True, epochs=1).fit(samples).save(path)
    save_policy_config(path, "cnn", CNNPolicyConfig(threshold=0.0))
    return path


def test_the_policy_needs_a_goal_and_dead_reckons_it(goal_model):
    from visavoid.policies import make_policy
    from visavoid.robot.fumebot_keys import fumebot_config
    from visavoid.runtime import rollout
    from visavoid.sim.sim_robot import make_sim_robot
    from visavoid.tasks.course import CourseTask, CourseTrialSpec, give_goal

    task = CourseTask(CourseTrialSpec("cnn", "gate-1.2m", world_seed=3000, seconds=2.0))
    policy = make_policy("cnn", task.config, model=str(goal_model))
    assert policy.wants_goal
    robot = make_sim_robot(task.world, task.config, seed=0, start=task.start_pose)
    with pytest.raises(ConfigError, match="goal_m"):
        policy.decide(robot.observe())
    with pytest.raises(ValueError, match="finite"):
        policy.set_goal((1.0, float("nan")))
    give_goal(policy, task.world, robot.start_pose)
    start = goal_in_robot_frame(robot.start_pose, task.world.goal_m)[0]
    np.testing.assert_allclose(policy.goal_now(), start, atol=1e-6)
    seen: list = []

    class Goals:
        def on_step(self, step):
            truth = goal_in_robot_frame(step.observation.truth.pose, task.world.goal_m)[0]
            seen.append((step.info["goal"], truth))

    rollout(robot, policy, task, hooks=[Goals()], close=True)
    assert len(seen) == 40
    # dead reckoning from the wheels and the gyro keeps within a few centimetres here
    err = max(float(np.hypot(*(np.subtract(a, b)))) for a, b in seen)
    assert err < 0.1, err
    policy.reset()
    assert policy.goal_now() is None  # a new episode waits for its goal
    configured = make_policy("cnn", fumebot_config(), model=str(goal_model), goal_m=(2.0, 0.5))
    assert configured.goal_now() == (2.0, 0.5)
    configured.reset()
    assert configured.goal_now() == (2.0, 0.5)  # the config's goal comes back at reset


def test_course_trials_and_the_environment_give_a_goal_model_its_goal(goal_model):
    from visavoid.evaluation.course_trials import CourseTrialSpec, run_course_trial
    from visavoid.fumebot.course_env import CourseEnv

    result = run_course_trial(
        CourseTrialSpec("cnn", "gate-0.6m", seconds=0.5, policy_options={"model": str(goal_model)})
    )
    assert len(result.keys) == 10  # it drove (a goal model without a goal raises)
    model = CNNPilot.load(goal_model)
    env = CourseEnv(["gate-0.6m"], layout=model.layout, seconds=1.0)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (model.in_channels, 60, 80)
    start = goal_in_robot_frame(env._run.robot.start_pose, env._task.world.goal_m)
    np.testing.assert_array_equal(obs[2 : 2 + GOAL_PLANES], goal_planes(start)[0])
    env.close()
