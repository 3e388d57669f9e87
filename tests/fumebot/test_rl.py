"""The RL fine-tune: PPO (Stable-Baselines3) on the courses, with the pilot's own network as
the actor, written back as a model the `cnn` policy runs unchanged."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3", reason="the rl extra (pip install 'visavoid[rl]')")

from visavoid.errors import ConfigError
from visavoid.fumebot.cnn import CNNPilot
from visavoid.fumebot.course_env import CourseEnv
from visavoid.fumebot.rl import FineTuneConfig, fine_tune, pilot_ppo
from visavoid.fumebot.samples import KeySamples

TINY = FineTuneConfig(steps=24, rollout=12, batch_size=6, epochs=2, lr=1e-3, seconds=0.5)


@pytest.fixture(scope="module")
def pilot(tmp_path_factory):
    """A tiny frame-stack pilot with the previous key, configured with rejection off."""
    from visavoid.fumebot.policy import CNNPolicyConfig
    from visavoid.policies import save_policy_config

    rng = np.random.default_rng(0)
    n = 64
    samples = KeySamples(rng.integers(0, 256, (n, 60, 80), dtype=np.uint8),
                         rng.integers(0, 3, n).astype(np.int8), np.zeros(n, int),
                         np.arange(n))  # fmt: skip
    model = CNNPilot("small", "stack", stack_offsets=(0, 1), prev_key=True, epochs=1)
    path = tmp_path_factory.mktemp("rl") / "pilot"
    model.fit(samples).save(path)
    save_policy_config(path, "cnn", CNNPolicyConfig(threshold=0.0))
    return path


def test_before_any_update_the_ppo_policy_is_the_imitation_pilot(pilot):
    from dataclasses import replace

    from stable_baselines3.common.vec_env import DummyVecEnv

    model = CNNPilot.load(pilot)
    env = CourseEnv(["gate-0.6m"], layout=model.layout, seconds=1.0)
    ppo = pilot_ppo(model, DummyVecEnv([lambda: env]), TINY)
    xs = [env.reset(seed=0)[0]]
    for a in (1, 0, 2, 1):
        xs.append(env.step(a)[0])
    x = np.stack(xs)
    obs, _ = ppo.policy.obs_to_tensor(x)
    probs = ppo.policy.get_distribution(obs).distribution.probs.detach().numpy()
    np.testing.assert_allclose(probs, model.scores_of_inputs(x), atol=1e-5)
    assert not ppo.policy.action_net.weight.requires_grad  # it keeps reading the logits
    # at temperature 0.5 the keys are drawn from softmax(2 logits): the same key, surer
    cold = pilot_ppo(model, DummyVecEnv([lambda: env]), replace(TINY, temperature=0.5))
    sharp = cold.policy.get_distribution(obs).distribution.probs.detach().numpy()
    p = model.scores_of_inputs(x).astype(float)
    np.testing.assert_allclose(sharp, p**2 / (p**2).sum(1, keepdims=True), atol=1e-5)
    env.close()


def test_the_fine_tune_writes_a_model_the_cnn_policy_runs(pilot, tmp_path):
    from visavoid.policies import make_policy, policy_config
    from visavoid.robot.fumebot_keys import fumebot_config

    out = tmp_path / "tuned"
    report = fine_tune(pilot, out, tests=["gate-0.6m", "gate-1.2m"], world_seed=3000,
                       config=TINY, progress=False)  # fmt: skip
    assert report["steps"] == 24 and report["episodes"] >= 2  # 0.5 s episodes: 10 frames
    assert json.loads(out.with_name("tuned.rl.json").read_text()) == report
    before, after = CNNPilot.load(pilot), CNNPilot.load(out)
    changed = [
        k for k, v in after.net_.state_dict().items()
        if not np.allclose(v.numpy(), before.net_.state_dict()[k].numpy())
    ]  # fmt: skip
    assert changed  # PPO moved the weights
    assert after.params() == before.params() and after.meta_["rl_fine_tune"]["steps"] == 24
    assert policy_config("cnn", out) == policy_config("cnn", pilot)  # its config came along
    policy = make_policy("cnn", fumebot_config(), model=str(out))
    assert policy.threshold == 0.0
    from visavoid.evaluation.course_trials import CourseTrialSpec, run_course_trial

    result = run_course_trial(
        CourseTrialSpec(
            "cnn", "gate-0.6m", seconds=1.0, policy_options={"model": str(out), "int8": True}
        )
    )
    assert len(result.keys) == 20 and (result.keys >= 0).all()  # it drives, in int8 too


def test_the_critic_warms_up_alone_with_the_actor_frozen(pilot, tmp_path, monkeypatch):
    from dataclasses import replace

    from visavoid.fumebot import rl

    seen = {}

    def spy(ppo_pilot, env, config):  # the PPO fine_tune builds, its learn() watched
        ppo = pilot_ppo(ppo_pilot, env, config)
        learn = ppo.learn

        def watched(total_timesteps, **kw):
            actor = ppo.policy.pi_features_extractor.net.state_dict()
            critic = ppo.policy.vf_features_extractor.net.state_dict()
            before = [{k: v.clone() for k, v in net.items()} for net in (actor, critic)]
            out = learn(total_timesteps, **kw)
            moved = [any(not np.allclose(v.numpy(), was[k].numpy()) for k, v in now.items())
                     for now, was in zip((actor, critic), before, strict=True)]  # fmt: skip
            seen.setdefault("calls", []).append((total_timesteps, *moved))
            return out

        ppo.learn = watched
        return ppo

    monkeypatch.setattr(rl, "pilot_ppo", spy)
    config = replace(TINY, critic_steps=12)
    report = fine_tune(pilot, tmp_path / "w", tests=["gate-0.6m"], world_seed=3000,
                       config=config, progress=False)  # fmt: skip
    # first 12 frames where only the critic learns, then 24 where both do
    assert seen["calls"] == [(12, False, True), (24, True, True)]
    assert report["steps"] == 24 and report["critic_steps"] == 12
    assert report["critic_episodes"] >= 1  # 0.5 s episodes of 10 frames
    with pytest.raises(ConfigError, match="critic_steps"):
        FineTuneConfig(critic_steps=-1)
    with pytest.raises(ConfigError, match="temperature"):
        FineTuneConfig(temperature=0.0)


def test_the_same_seed_gives_the_same_fine_tune(pilot, tmp_path, monkeypatch):
    import tempfile

    temp = tmp_path / "temp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))  # where SB3's default logger writes
    a = fine_tune(pilot, tmp_path / "a", tests=["gate-1.2m"], world_seed=3000, config=TINY,
                  progress=False)  # fmt: skip
    b = fine_tune(pilot, tmp_path / "b", tests=["gate-1.2m"], world_seed=3000, config=TINY,
                  progress=False)  # fmt: skip
    assert {k: v for k, v in a.items() if k != "seconds"} == {
        k: v for k, v in b.items() if k != "seconds"
    }
    wa, wb = (CNNPilot.load(tmp_path / n).net_.state_dict() for n in "ab")
    assert all(np.array_equal(wa[k].numpy(), wb[k].numpy()) for k in wa)
    assert list(temp.iterdir()) == []  # no log folder left behind


def test_bad_settings_and_recurrent_pilots_are_refused(tmp_path):
    with pytest.raises(ConfigError, match="steps"):
        FineTuneConfig(steps=0)
    with pytest.raises(ConfigError, match="lr"):
        FineTuneConfig(lr=0.0)
    rng = np.random.default_rng(0)
    n = 40
    samples = KeySamples(rng.integers(0, 256, (n, 60, 80), dtype=np.uint8),
                         rng.integers(0, 3, n).astype(np.int8), np.zeros(n, int),
                         np.arange(n))  # fmt: skip
    CNNPilot("small", "recurrent", seq_len=2, epochs=1).fit(samples).save(tmp_path / "rec")
    with pytest.raises((ConfigError, ValueError), match="recurrent"):
        fine_tune(tmp_path / "rec", tmp_path / "out", tests=["gate"], world_seed=0,
                  config=TINY, progress=False)  # fmt: skip
