"""Fine-tune an imitation CNN pilot by reinforcement learning in the simulated courses: the
FumeBot paper's own proposal for what imitation lacks (memory of what left the view, a plan).

Stable-Baselines3's PPO trains on `CourseEnv` (the course tests, a reward for progress to the
goal, a cost for contact and for key switching). The actor is the pilot's own network,
unchanged: SB3's features extractor runs it whole and its action layer is fixed to read the
network's three key logits, so before the first update the PPO policy is the imitation pilot
exactly (at `temperature` 1; below, the same keys more surely), and after the last one its
weights go back into the pilot's model files. The critic is a copy of the same network with
a value layer of its own. The fine-tuned model is a `visavoid train cnn` model like any
other: the `cnn` policy, int8, ONNX Runtime, the link and the web UI's autopilot run it
unchanged.

The critic starts at zero: its first advantages are the returns themselves, and PPO's first
updates push the actor by them. `critic_steps` first trains the critic alone on that many
frames of the imitation pilot's driving (the actor frozen), so that the actor's updates
read advantages against a value that has learnt the courses.

Dropout is off while fine-tuning (PPO's ratio needs the same policy in rollout and update).

Needs the `rl` extra (`pip install 'visavoid[rl]'`; `./setup.sh` installs it).
"""

from __future__ import annotations

import copy
import json
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from visavoid._validation import check_range
from visavoid.errors import ConfigError
from visavoid.fumebot.course_env import CourseEnv, CourseReward
from visavoid.robot.fumebot_keys import KEYS


@dataclass(frozen=True)
class FineTuneConfig:
    """PPO's settings for the fine-tune (small steps: the start is a working pilot).

    Attributes:
        steps: environment steps in all (frames), the critic's warm-up not counted.
        critic_steps: frames of driving on which the critic trains alone first (the actor,
            the imitation pilot, frozen); 0: none.
        rollout: steps collected per environment between updates (SB3's `n_steps`).
        envs: environments stepped side by side (in this process).
        batch_size: minibatch of an update.
        epochs: passes over each rollout.
        lr: Adam's learning rate.
        clip: PPO's ratio clip.
        gamma: discount per frame (0.99 at 20 fps: a horizon of about 5 s).
        gae_lambda: GAE's lambda.
        ent_coef: entropy bonus.
        temperature: the PPO policy's keys are drawn from softmax(logits / temperature):
            1, the imitation pilot's own probabilities; below 1, closer to the key it
            presses (the argmax, which every trial and the robot drive by), so that the
            rollouts' drives are the pilot's and not a noisier sampled copy of it.
        vf_coef: weight of the value loss.
        seconds: longest episode, simulated s.
        seed: PPO's seed (sampling, minibatch order).
        reward: the reward terms.
    """

    steps: int = 20_000
    critic_steps: int = 0
    rollout: int = 512
    envs: int = 1
    batch_size: int = 128
    epochs: int = 4
    lr: float = 1e-5
    clip: float = 0.1
    gamma: float = 0.99
    gae_lambda: float = 0.95
    ent_coef: float = 0.0
    temperature: float = 1.0
    vf_coef: float = 0.5
    seconds: float = 60.0
    seed: int = 0
    reward: CourseReward = field(default_factory=CourseReward)

    def __post_init__(self):
        for name, low, high in (("steps", 1, 10**9), ("rollout", 2, 10**6), ("envs", 1, 64),
                                ("batch_size", 2, 10**6), ("epochs", 1, 100)):  # fmt: skip
            check_range("FineTuneConfig", name, getattr(self, name), low, high, kind=int)
        check_range("FineTuneConfig", "critic_steps", self.critic_steps, 0, 10**9, kind=int)
        check_range("FineTuneConfig", "lr", self.lr, 0.0, 1.0, low_open=True)
        check_range("FineTuneConfig", "clip", self.clip, 0.0, 1.0, low_open=True)
        check_range("FineTuneConfig", "gamma", self.gamma, 0.0, 1.0)
        check_range("FineTuneConfig", "gae_lambda", self.gae_lambda, 0.0, 1.0)
        check_range("FineTuneConfig", "ent_coef", self.ent_coef, 0.0, 10.0)
        check_range("FineTuneConfig", "vf_coef", self.vf_coef, 0.0, 100.0)
        check_range("FineTuneConfig", "temperature", self.temperature, 0.0, 10.0, low_open=True)
        check_range("FineTuneConfig", "seconds", self.seconds, 0.0, 3600.0, low_open=True)

    def to_dict(self) -> dict:
        return asdict(self)


def require_sb3():
    try:
        import stable_baselines3
    except ImportError:
        raise ConfigError(
            "The RL fine-tune needs Stable-Baselines3: pip install 'visavoid[rl]' (./setup.sh "
            "installs it)."
        ) from None
    return stable_baselines3


def _no_dropout(net):
    import torch.nn as nn

    for m in net.modules():
        if isinstance(m, nn.Dropout):
            m.p = 0.0
    return net


def _extractor_class():
    """SB3's features extractor that runs a copy of the pilot's network whole (defined on
    first use: SB3 is an optional dependency)."""
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    class PilotNetwork(BaseFeaturesExtractor):
        """Features = the pilot network's outputs (3 key logits, then any side and ray
        outputs), from inputs SB3 has scaled to [0, 1] as the pilot's runtimes do."""

        def __init__(self, observation_space, net, outputs: int):
            super().__init__(observation_space, features_dim=outputs)
            self.net = _no_dropout(copy.deepcopy(net))

        def forward(self, x):
            return self.net(x)

    return PilotNetwork


def pilot_ppo(pilot, env, config: FineTuneConfig):
    """An SB3 PPO on `env` whose policy is `pilot`'s network (see the module's text)."""
    import torch

    sb3 = require_sb3()
    if pilot.memory == "recurrent":
        raise ConfigError("The RL fine-tune takes memory none, concat or stack pilots, not "
                          "recurrent ones.")  # fmt: skip
    net = pilot.net_
    sample = torch.zeros((1, *env.observation_space.shape))
    with torch.no_grad():
        outputs = int(net.eval()(sample).shape[1])
    ppo = sb3.PPO(
        "CnnPolicy",
        env,
        learning_rate=config.lr,
        n_steps=config.rollout,
        batch_size=config.batch_size,
        n_epochs=config.epochs,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        clip_range=config.clip,
        ent_coef=config.ent_coef,
        vf_coef=config.vf_coef,
        seed=config.seed,
        device="cpu",
        verbose=0,
        policy_kwargs=dict(
            features_extractor_class=_extractor_class(),
            features_extractor_kwargs=dict(net=net, outputs=outputs),
            share_features_extractor=False,
            net_arch=dict(pi=[], vf=[]),
            ortho_init=False,  # keep the imitation weights
            normalize_images=True,
        ),
    )
    # SB3's default logger makes a folder under the temp dir on every learn(); log nowhere
    from stable_baselines3.common.logger import Logger

    ppo.set_logger(Logger(folder=None, output_formats=[]))
    policy = ppo.policy
    with torch.no_grad():  # the action layer reads the key logits, and stays so
        weight = torch.zeros_like(policy.action_net.weight)
        weight[:, : len(KEYS)] = torch.eye(len(KEYS)) / config.temperature
        policy.action_net.weight.copy_(weight)
        policy.action_net.bias.zero_()
        policy.value_net.weight.zero_()
        policy.value_net.bias.zero_()
    policy.action_net.requires_grad_(False)
    return ppo


def trained_pilot(pilot, ppo):
    """A copy of `pilot` with the PPO actor's network weights (dropout as it was)."""
    trained = copy.deepcopy(pilot)
    state = ppo.policy.pi_features_extractor.net.state_dict()
    trained.net_.load_state_dict(state)  # the dropout rates are not in the state
    return trained


def fine_tune(
    model: str | Path,
    out: str | Path,
    *,
    tests: list[str],
    world_seed: int,
    config: FineTuneConfig | None = None,
    world_options: dict | None = None,
    progress: bool = True,
) -> dict:
    """Fine-tune the pilot at `model` by PPO on `tests` (episodes on world seeds from
    `world_seed`: development seeds), write it to `out` (and `out.policy.json` when the model
    has a configured policy), and return the report (also `out.rl.json`): the settings,
    steps, episodes, their completion and contacts, mean return, seconds.

    Raises:
        ConfigError: a bad setting, a recurrent pilot, or no Stable-Baselines3.
        CheckpointError: `model` is missing or invalid.
    """
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv

    from visavoid.fumebot.cnn import CNNPilot

    config = config or FineTuneConfig()
    require_sb3()
    pilot = CNNPilot.load(model)
    torch.manual_seed(config.seed)

    def make(i: int):
        return lambda: CourseEnv(
            tests,
            world_seed=world_seed + 10_000 * i,
            seed=config.seed + i,
            layout=pilot.layout,
            seconds=config.seconds,
            world_options=world_options,
            reward=config.reward,
        )

    env = DummyVecEnv([make(i) for i in range(config.envs)])
    ppo = pilot_ppo(pilot, env, config)
    episodes: list[dict] = []

    class Episodes(BaseCallback):
        def __init__(self, bar):
            super().__init__()
            self.bar = bar

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                if "episode_result" in info:
                    episodes.append(info["episode_result"])
            if self.bar is not None:
                self.bar.update(len(self.locals["infos"]))
                done = [e["completed"] for e in episodes[-20:]]
                if done:
                    self.bar.set_postfix(episodes=len(episodes),
                                         completed=f"{np.mean(done):.0%}")  # fmt: skip
            return True

    from tqdm import tqdm

    t0 = time.perf_counter()
    warm = config.critic_steps
    with tqdm(total=warm + config.steps, unit="frame", desc="rl fine-tune",
              disable=not progress) as bar:  # fmt: skip
        if warm:
            actor = ppo.policy.pi_features_extractor
            actor.requires_grad_(False)  # Adam skips parameters without gradients
            ppo.learn(total_timesteps=warm, callback=Episodes(bar))
            actor.requires_grad_(True)
            warm, warm_episodes = int(ppo.num_timesteps), len(episodes)  # whole rollouts
        ppo.learn(total_timesteps=config.steps, callback=Episodes(bar),
                  reset_num_timesteps=not warm)  # fmt: skip
    env.close()
    seconds = time.perf_counter() - t0
    tuned = trained_pilot(pilot, ppo)
    critic = {}
    if warm:  # the warm-up's drives are the imitation pilot's: reported apart
        critic = {
            "critic_steps": warm,
            "critic_episodes": warm_episodes,
            "critic_completed": sum(e["completed"] for e in episodes[:warm_episodes]),
        }
        episodes = episodes[warm_episodes:]
    report = {
        "from": str(model),
        "tests": list(tests),
        "world_seed": world_seed,
        "world_options": dict(world_options or {}),
        "settings": config.to_dict(),
        "steps": int(ppo.num_timesteps) - warm,
        **critic,
        "episodes": len(episodes),
        "completed": sum(e["completed"] for e in episodes),
        "collided": sum(e["collided"] for e in episodes),
        "first_half_completed": _share(episodes[: len(episodes) // 2]),
        "second_half_completed": _share(episodes[len(episodes) // 2 :]),
        "seconds": round(seconds, 1),
    }
    tuned.meta_ = {**pilot.meta_, "rl_fine_tune": report}
    tuned.history_ = list(pilot.history_)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tuned.save(out)
    policy_file = Path(f"{model}.policy.json")
    if policy_file.is_file():
        shutil.copyfile(policy_file, f"{out}.policy.json")
    Path(f"{out}.rl.json").write_text(json.dumps(report, indent=1) + "\n")
    return report


def _share(episodes: list[dict]) -> float | None:
    return round(float(np.mean([e["completed"] for e in episodes])), 4) if episodes else None


__all__ = ["FineTuneConfig", "fine_tune", "pilot_ppo", "trained_pilot"]
