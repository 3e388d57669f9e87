"""Show or set the policy config a trained model runs with (`MODEL.policy.json`).

Example:
    visavoid configure runs/keys/pilot
    visavoid configure runs/keys/pilot --policy.memory.hold_s 5 --policy.guard.veto_m 0.2 \
        --policy.guard.path_m 0.35 --policy.guard.sweep_s 1 --policy.guard.brake_s 0.25

Without dotted flags it prints every option of the model's policy with the value it runs
with (saved, else the default). With them it checks the new config and saves it beside the
model, so that `visavoid evaluate --policy MODEL`, a robot over the link, the web UI's
autopilot and `make_policy(..., model=MODEL)` all run it with no options. The previous
config is printed before it is replaced.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from visavoid.cli._args import opt, prefixed
from visavoid.errors import ConfigError


@dataclass
class Config:
    model: Path | None = opt(None, "a model written by `visavoid train`", positional=True)
    overrides: dict = opt(
        {}, "set an option of the model's policy config and save it", dotted=("policy",)
    )


def _flat(cfg) -> dict:
    """{dotted option: value} of a config."""
    from visavoid.core.config import options_of

    out = {}
    for path in options_of(type(cfg)):
        value = cfg
        for part in path.split("."):
            value = getattr(value, part)
        out[path] = value
    return out


def run(cfg: Config) -> dict:
    """Print (and with overrides, save) the model's policy config; return it as a dict."""
    from visavoid.core.config import policy_config_path, read_policy_config, to_dict
    from visavoid.policies import config_class, model_policy, policy_config, save_policy_config

    if cfg.model is None:
        raise ConfigError("Name the model: visavoid configure MODEL [--policy.OPTION VALUE ...].")
    name = model_policy(cfg.model)
    options = prefixed(cfg.overrides, "policy")
    before = policy_config(name, cfg.model)
    after = policy_config(name, cfg.model, options)
    defaults = _flat(config_class(name)())
    path = policy_config_path(cfg.model)
    saved = read_policy_config(cfg.model) is not None
    if options:
        _check_builds(name, cfg.model, after)
        if saved:
            print(f"replacing {path}: " + _line(_flat(before)))
        save_policy_config(cfg.model, name, after)
        print(f"wrote {path}")
    source = "saved" if saved or options else "defaults: nothing saved"
    print(f"{cfg.model}: the {name} policy ({source})")
    for key, value in _flat(after).items():
        mark = "" if value == defaults.get(key) else "   (default " + repr(defaults[key]) + ")"
        print(f"  {key} = {value!r}{mark}")
    return {"policy": name, "config": to_dict(after)}


#: the robot each learned policy drives, to check a config against its model before saving
_ROBOT_OF = {"cnn": "fumebot", "nnoa": "pioneer", "mrf": "aerial"}


def _check_builds(name: str, model, config) -> None:
    """Build the policy with `config` on `model`, so that a config the model cannot run (a
    ray memory without a ray head) is refused before it is saved."""
    from visavoid.policies import make_policy
    from visavoid.robot.specs import robot_config

    make_policy(name, robot_config(_ROBOT_OF.get(name, "pioneer")), model=str(model), config=config)


def _line(values: dict) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in values.items())
