"""`visavoid train-pilot`: the FumeBot pilot recipe in one command.

1. **The operator drives the course tests** (`collect-keys --tests`: every test's world,
   variant and start, on development world seeds; domain randomisation on by default).
2. **Imitation**: the CNN learns the operator's keys (`train cnn`: training, validation and
   test drives; the epoch kept is the best on validation).
3. **Dataset aggregation rounds** (DAgger): the latest pilot drives, the operator labels
   the states it drives into, and a new pilot trains on everything (`--focus N`: N more
   drives of the same pilot on every test it failed in the round). After each round the
   pilot drives the course tests on **validation** world seeds (from 54,000); the rounds
   stop at `--rounds`, or after `--patience` rounds in a row that complete no more of those
   trials than the best so far, and the best is kept.
4. **Reinforcement learning** (`--rl-steps`, Stable-Baselines3's PPO in the simulated
   courses: progress to the goal, a cost for contact and for key switches; the network,
   input and runtime stay the CNN pilot's). The fine-tuned pilot replaces the imitation one
   only if it completes more validation trials.
5. **The key hysteresis** (`--margins`): the kept pilot drives the validation trials again
   with each switch margin (the key pressed stays until another beats it by the margin),
   and the margin completing most (ties: the fewer key switches a second; 0, none, is the
   pilot as kept) goes into its policy config.

The chosen pilot is written to `OUT/pilot` (a `train cnn` model with its policy config:
rejection off), ready for `visavoid evaluate --policies OUT/pilot`, the benchmark, the robot
link and the web UI's autopilot. `OUT/recipe.json` records every stage (data, reports,
validation figures, the choice), `OUT/recipe.md` tabulates it and `OUT/recipe.png` plots the
validation completion per stage. Test figures come from the benchmark on its reserved test
seeds, never from here. A stopped run goes on with `--resume`: finished stages are kept.

Example:
    visavoid train-pilot --out runs/pilot
    visavoid train-pilot --out runs/pilot-corridor --tests corridor-a,corridor-b,corridor-c
    visavoid train-pilot --out runs/pilot --episodes 20 --rounds 4 --rl-steps 200000 --ray auto
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from visavoid.cli._args import (
    check_count,
    check_seconds,
    check_workers,
    opt,
    parallel,
    progress_opt,
    ray_opt,
    seed_opt,
    workers_opt,
    world_seed_opt,
)
from visavoid.errors import ConfigError, OutputExistsError
from visavoid.evaluation.protocol import TRAIN_SEEDS, VALIDATION_SEEDS

#: the first validation world seed of the course trials (the benchmark's course offset)
VALIDATION_COURSE_SEED = VALIDATION_SEEDS.start + 4000
#: world seeds of a round's drives: the operator's from --world-seed, round r's 1000 r on
ROUND_SEED_STEP = 1000
#: a round's --focus drives from its seeds + 200 (the fine-tune's start at + 500)
FOCUS_SEED_OFFSET = 200
#: the most --focus drives per test (their seeds stay below the fine-tune's)
MAX_FOCUS = 300


@dataclass
class Config:
    out: Path = opt(Path("visavoid-pilot"), "folder to write (must not exist, unless --resume)")
    tests: str = opt(
        "all", "course tests to drive and to validate on, comma-separated names or `all`"
    )
    episodes: int = opt(4, "the operator's drives per test")
    rounds: int = opt(3, "aggregation rounds at most")
    patience: int = opt(
        2,
        "stop the rounds after this many in a row complete no more validation trials than "
        "the best so far",
    )
    round_episodes: int = opt(2, "drives per test in each aggregation round")
    focus: int = opt(
        0,
        "in each round, this many more drives of the same pilot on every test whose round "
        "drives did not all reach the goal (development seeds; 0: none)",
    )
    arch: str = opt("small", "network (fumebot = the paper's 21.6 M)", choices=["fumebot", "small"])
    memory: str = opt("stack", "memory model", choices=["none", "concat", "stack"])
    stack_offsets: str = opt("0,1,3", "stack memory: frames back of each channel")
    prev_key: bool = opt(False, "the network also reads the key pressed at the previous frame")
    goal: bool = opt(
        False,
        "the network also reads where the goal lies from the robot (the plan: given at the "
        "start, carried by the odometry and gyro)",
    )
    epochs: int = opt(8, "training epochs of each imitation model (the best on validation kept)")
    choose_epoch: str = opt(
        "trials",
        "how each imitation model's epoch is chosen: `trials`, every epoch drives the "
        "validation trials and the one completing most is kept (ties: the earlier; measured "
        "better, fumebot-pilot-notes.md); `drives`, the best key accuracy on the operator's "
        "validation drives (train cnn's own choice: one validation per stage, cheaper)",
        choices=["trials", "drives"],
    )
    balance: str = opt("none", "class balancing", choices=["undersample", "weights", "none"])
    extra_weight: float = opt(1.0, "weight of an aggregation round's frame against the operator's")
    extra_val: bool = opt(
        False,
        "choose each model's epoch on validation drives of the rounds too (train cnn "
        "--extra-val), not on the operator's drives alone",
    )
    randomize: bool = opt(
        True, "domain randomisation of every drive (the pilot meant for a real robot)"
    )
    rl_steps: int = opt(
        0, "frames of reinforcement-learning fine-tune (PPO) after the rounds (0: none)"
    )
    rl_lr: float = opt(1e-5, "the fine-tune's learning rate")
    rl_critic_steps: int = opt(
        0,
        "frames on which the fine-tune's critic learns alone first, the imitation pilot "
        "driving (0: none; its value then starts at zero)",
    )
    margins: str = opt(
        "",
        "key switch margins to try on the kept pilot, comma-separated (the key pressed stays "
        "until another's score beats it by the margin); the one completing most validation "
        "trials (ties: the fewest switches/s; 0: none) goes into its policy config",
    )
    val_trials: int = opt(2, "validation trials per test (world seeds from 54,000)")
    seconds: float = opt(60.0, "longest drive and trial, simulated s")
    world_seed: int = world_seed_opt(
        "the operator's first drive (development seeds; round r's drives from 1000 r on)",
        default=3000,
    )
    seed: int = seed_opt("the drives' starts, the networks and the fine-tune")
    threads: int = opt(0, "torch threads of training (0: torch's default)")
    workers: int = workers_opt()
    ray: str | None = ray_opt()
    resume: bool = opt(False, "go on with a stopped run at --out: its finished stages are kept")
    progress: bool = progress_opt()


def run(cfg: Config) -> dict:
    """`_run_recipe` on the executor `--ray` names (this machine's processes by default)."""
    _check(cfg)
    with parallel(cfg):
        return _run_recipe(cfg)


def _check(cfg: Config) -> None:
    check_count("--episodes", cfg.episodes, 1)
    check_count("--rounds", cfg.rounds, 0, 100)
    check_count("--patience", cfg.patience, 1, 100)
    # a round's drives keep below its --focus drives' seeds
    check_count("--round-episodes", cfg.round_episodes, 1, FOCUS_SEED_OFFSET)
    check_count("--focus", cfg.focus, 0, MAX_FOCUS)
    check_count("--epochs", cfg.epochs, 1, 10_000)
    check_count("--rl-steps", cfg.rl_steps, 0)
    check_count("--rl-critic-steps", cfg.rl_critic_steps, 0)
    check_count("--val-trials", cfg.val_trials, 1)
    check_seconds("--seconds", cfg.seconds, "per drive and trial")
    check_workers(cfg.workers, ray=cfg.ray)
    if not 0 < cfg.extra_weight <= 10:
        raise ConfigError(f"--extra-weight must be in (0, 10]. Got {cfg.extra_weight}.")
    if not 0 < cfg.rl_lr <= 1:
        raise ConfigError(f"--rl-lr must be in (0, 1]. Got {cfg.rl_lr}.")
    last = cfg.world_seed + ROUND_SEED_STEP * (cfg.rounds + 1)
    if cfg.world_seed not in TRAIN_SEEDS or last not in TRAIN_SEEDS:
        raise ConfigError(
            f"--world-seed {cfg.world_seed}: the drives (seeds {cfg.world_seed}-{last}) must lie "
            f"in the development range {TRAIN_SEEDS.start}-{TRAIN_SEEDS.stop - 1}; validation "
            f"and test seeds stay unseen by training."
        )
    parse_margins(cfg.margins)
    if cfg.rl_steps:
        from visavoid.fumebot.rl import require_sb3

        require_sb3()  # no Stable-Baselines3: fail before hours of work
    if cfg.out.exists() and not cfg.resume and any(cfg.out.iterdir()):
        raise OutputExistsError(
            f"{cfg.out} already exists; pass --resume to go on with it, or another --out."
        )
    if cfg.resume and not (cfg.out / "recipe.json").is_file():
        raise ConfigError(f"--resume: {cfg.out} holds no recipe.json to go on with.")


def parse_margins(text: str) -> list[float]:
    """The `--margins` list: switch margins in (0, 1], each once, in order.

    >>> parse_margins("0.1, 0.2"), parse_margins("")
    ([0.1, 0.2], [])
    """
    out: list[float] = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        try:
            m = float(part)
        except ValueError:
            m = float("nan")
        if not 0 < m <= 1:
            raise ConfigError(
                f"--margins: {part!r} is not a switch margin; give numbers in (0, 1], "
                f"comma-separated, like 0.1,0.2,0.3 (0, no hysteresis, is always compared)."
            )
        if m not in out:
            out.append(m)
    return out


class _Recipe:
    """The run's record (`OUT/recipe.json`), written after every stage; with --resume a stage
    already recorded is not run again."""

    def __init__(self, cfg: Config):
        self.cfg, self.path = cfg, cfg.out / "recipe.json"
        options = _options(cfg)
        if cfg.resume:
            self.doc = json.loads(self.path.read_text())
            # an option added since the run was recorded reads as its default there
            saved = {**_options(Config()), **self.doc["options"]}
            differ = sorted(k for k in options if saved.get(k) != options[k])
            if differ:
                raise ConfigError(
                    f"--resume: the run at {cfg.out} used other options: "
                    + ", ".join(f"--{k.replace('_', '-')} {saved.get(k)}" for k in differ)
                    + "; give the same options to go on with it."
                )
        else:
            self.doc = {"options": options, "stages": {}, "order": []}

    def stage(self, name: str, fn):
        """The stage `name`'s record: recorded before, or `fn()` run now and recorded."""
        if name in self.doc["stages"]:
            return self.doc["stages"][name]
        t0 = time.perf_counter()
        record = fn()
        self.doc["stages"][name] = record
        # how long each stage took, apart from the records (which the same seeds repeat)
        self.doc.setdefault("seconds", {})[name] = round(time.perf_counter() - t0, 1)
        self.doc["order"].append(name)
        self.save()
        return record

    def save(self) -> None:
        self.cfg.out.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".json.partial")
        tmp.write_text(json.dumps(self.doc, indent=1) + "\n")
        tmp.replace(self.path)


def _options(cfg: Config) -> dict:
    """The options a resumed run must share with the stopped one. The fine-tune's and the
    margins' may differ: `--resume --rl-steps N` adds a fine-tune to a finished imitation
    run, `--resume --margins 0.1,0.2` the hysteresis."""
    skip = {"out", "resume", "progress", "workers", "ray", "threads", "rl_steps", "rl_lr",
            "rl_critic_steps",
            "margins"}  # fmt: skip
    return {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(cfg).items()
            if k not in skip}  # fmt: skip


def _run_recipe(cfg: Config) -> dict:
    from visavoid.cli import collect_keys, train
    from visavoid.tasks.course import course_tests

    tests = course_tests(cfg.tests)
    recipe = _Recipe(cfg)
    t0 = time.perf_counter()
    out = cfg.out

    def collect(name: str, world_seed: int, episodes: int, driver: str | None,
                only: list[str] | None = None) -> dict:  # fmt: skip
        def go():
            folder = out / "data" / name
            # a stage that a stopped run left unfinished goes on where it stopped
            stopped = (folder / collect_keys.RUN_FILE).is_file()
            done = collect_keys.run(
                collect_keys.Config(
                    out=folder,
                    tests=",".join(only or tests),
                    episodes=episodes,
                    seconds=cfg.seconds,
                    lag_frames=0,
                    slip_rate=0.0,
                    randomize=cfg.randomize,
                    world_seed=world_seed,
                    seed=cfg.seed,
                    driver=None if driver is None else Path(driver),
                    workers=cfg.workers,
                    ray=None,
                    resume=stopped,
                    progress=cfg.progress,
                )
            )
            keep = ("episodes", "frames", "keys", "key_switch_hz_mean", "outcomes",
                    "test_outcomes")  # fmt: skip
            return {"path": str(folder), "driver": driver, **{k: done[k] for k in keep}}

        return recipe.stage(f"data-{name}", go)

    def fit(name: str, extra: list[str]) -> dict:
        def go():
            model = out / "models" / name
            report = train.run(
                train.Config(
                    model="cnn",
                    data=Path(recipe.doc["stages"]["data-operator"]["path"]),
                    extra=",".join(extra),
                    extra_weight=cfg.extra_weight,
                    extra_val=cfg.extra_val and bool(extra),
                    keep_epochs=cfg.choose_epoch == "trials",
                    out=model,
                    arch=cfg.arch,
                    memory=cfg.memory,
                    stack_offsets=cfg.stack_offsets,
                    prev_key=cfg.prev_key,
                    goal=cfg.goal,
                    key_noise=0.3 if cfg.prev_key else 0.0,
                    epochs=cfg.epochs,
                    balance=cfg.balance,
                    seed=cfg.seed,
                    threads=cfg.threads,
                    overwrite=True,  # a stage left unfinished: ours
                    progress=cfg.progress,
                )
            )
            _configure(model)
            keep = ("train_frames", "val_frames", "test_frames", "chosen_epoch", "val_accuracy",
                    "test_accuracy", "test_accuracy_always_w",
                    "test_accuracy_repeat_previous_key")  # fmt: skip
            return {"model": str(model), **{k: report.get(k) for k in keep}}

        return recipe.stage(f"model-{name}", go)

    def validate(name: str, model: str, epochs: int | None = None) -> dict:
        if not epochs:
            return recipe.stage(f"validation-{name}", lambda: _validate(cfg, tests, model, name))
        return recipe.stage(f"validation-{name}",
                            lambda: _validate_epochs(cfg, tests, model, name, epochs))  # fmt: skip

    def driven(name: str) -> str:
        return _stage_model(recipe.doc, name)

    by_trials = cfg.epochs if cfg.choose_epoch == "trials" else None

    collect("operator", cfg.world_seed, cfg.episodes, None)
    candidates = [("r0", fit("r0", []))]
    scores = {"r0": validate("r0", candidates[0][1]["model"], by_trials)}
    best, since = "r0", 0
    extra: list[str] = []
    stopped = f"all {cfg.rounds} rounds run" if cfg.rounds else "no rounds asked"
    for r in range(1, cfg.rounds + 1):
        # DAgger: the latest pilot drives, the operator labels, the next trains on everything
        driver = driven(f"r{r - 1}")
        data = collect(f"round{r}", cfg.world_seed + ROUND_SEED_STEP * r, cfg.round_episodes,
                       driver)  # fmt: skip
        extra.append(data["path"])
        missed = failed_tests(data["test_outcomes"], cfg.round_episodes) if cfg.focus else []
        if missed:
            # more of the same pilot's drives where it failed: the labels it lacks most
            more = collect(f"round{r}-focus", cfg.world_seed + ROUND_SEED_STEP * r
                           + FOCUS_SEED_OFFSET, cfg.focus, driver, only=missed)  # fmt: skip
            extra.append(more["path"])
        model = fit(f"r{r}", list(extra))
        scores[f"r{r}"] = validate(f"r{r}", model["model"], by_trials)
        if _better(scores[f"r{r}"], scores[best]):
            best, since = f"r{r}", 0
        else:
            since += 1
        if since >= cfg.patience and r < cfg.rounds:
            stopped = (f"stopped after round {r}: {since} round(s) in a row completed no more "
                       f"validation trials than {best}")  # fmt: skip
            break
    imitation = best
    if cfg.rl_steps:
        done = recipe.doc["stages"].get("model-rl")
        if done is not None and (_rl_settings(done) != _rl_settings(cfg)
                                 or done["from"] != best):  # fmt: skip
            raise ConfigError(
                f"--resume: the run at {cfg.out} fine-tuned {done['from']} with --rl-steps "
                "{} --rl-lr {} --rl-critic-steps {}; give those, or another --out for another "
                "fine-tune.".format(*_rl_settings(done))
            )
        rl = recipe.stage("model-rl", lambda: _fine_tune(cfg, tests, recipe, best))
        scores["rl"] = validate("rl", rl["model"])
        if _better(scores["rl"], scores[best]):
            best = "rl"
    chosen = driven(best)
    margin = 0.0
    margins = parse_margins(cfg.margins)
    if margins:
        done = recipe.doc["stages"].get("margins")
        if done is not None and (done["tried"] != margins or done["pilot"] != chosen):
            raise ConfigError(
                f"--resume: the run at {cfg.out} tried --margins "
                f"{','.join(f'{m:g}' for m in done['tried'])} on {done['pilot']}; give "
                f"those, or another --out."
            )
        found = recipe.stage(
            "margins", lambda: _choose_margin(cfg, tests, chosen, scores[best], margins)
        )
        margin = found["chosen"]
    pilot = out / "pilot"
    for suffix in (".json", ".npz", ".policy.json", ".report.json"):
        if Path(chosen + suffix).is_file():
            shutil.copyfile(chosen + suffix, str(pilot) + suffix)
    if margin:
        _configure(pilot, switch_margin=margin)
    summary = {
        "pilot": str(pilot),
        "chosen": best,
        "chosen_by": "the most validation trials completed (ties: the earlier stage)",
        "imitation": imitation,
        "rounds_stopped": stopped,
        "validation": {k: v for k, v in scores.items()},
        "switch_margin": margin,
        "validation_seeds": [VALIDATION_COURSE_SEED, VALIDATION_COURSE_SEED + cfg.val_trials - 1],
        "tests": tests,
        "seconds": round(time.perf_counter() - t0, 1),  # this invocation's
        # every stage's, over the resumed runs too
        "stage_seconds": round(sum(recipe.doc.get("seconds", {}).values()), 1),
    }
    recipe.doc["summary"] = summary
    recipe.save()
    (out / "recipe.md").write_text(_markdown(recipe.doc) + "\n")
    _plot(out / "recipe.png", scores, best)
    kept = recipe.doc["stages"]["margins"]["scores"][f"{margin:g}"] if margin else scores[best]
    print(
        f"train-pilot: {best} kept"
        + (f" with switch margin {margin:g}" if margin else "")
        + f" ({kept['completed']}/{kept['trials']} validation trials completed, "
        f"{kept['switch_rate_hz']:.2f} key switches/s); {stopped}; pilot at {pilot}"
    )
    return summary


def failed_tests(outcomes: dict, drives: int) -> list[str]:
    """The tests (in order) of a round's `test_outcomes` whose `drives` drives did not all
    reach the goal.

    >>> failed_tests({"gate": {"goal": 2}, "wall90": {"goal": 1, "collision": 1}}, 2)
    ['wall90']
    """
    return [t for t, ends in outcomes.items() if ends.get("goal", 0) < drives]


def _configure(model: Path, switch_margin: float = 0.0) -> None:
    """Save the pilot's policy config: rejection off (every closed-loop figure drives so),
    the key hysteresis `switch_margin`."""
    from visavoid.fumebot.policy import CNNPolicyConfig
    from visavoid.policies import save_policy_config

    save_policy_config(model, "cnn", CNNPolicyConfig(threshold=0.0, switch_margin=switch_margin))


def _choose_margin(cfg: Config, tests: list[str], model: str, plain: dict,
                   margins: list[float]) -> dict:  # fmt: skip
    """The validation trials of the pilot at `model` with each switch margin; `plain` is its
    record without one. The margin completing most is chosen (ties: the fewer key switches a
    second, then the smaller margin)."""
    scores = {"0": plain}
    for m in margins:
        scores[f"{m:g}"] = _validate(cfg, tests, model, f"margin {m:g}", {"switch_margin": m})
    order = sorted(scores, key=lambda k: (-scores[k]["completed"],
                                          scores[k]["switch_rate_hz"], float(k)))  # fmt: skip
    return {"pilot": model, "tried": margins, "scores": scores, "chosen": float(order[0])}


def _validate(cfg: Config, tests: list[str], model: str, label: str,
              options: dict | None = None, skip: int = 0) -> dict:  # fmt: skip
    """The pilot at `model` on every test, `--val-trials` validation world seeds each, after
    the first `skip` (its saved policy config, `options` on top)."""
    from visavoid.evaluation.course_trials import CourseTrialSpec, run_course_trials

    specs = [
        CourseTrialSpec(policy="cnn", test=test, world_seed=VALIDATION_COURSE_SEED + skip + i,
                        seed=cfg.seed + i, seconds=cfg.seconds,
                        policy_options={"model": model, **(options or {})},
                        label=label)
        for test in tests
        for i in range(cfg.val_trials)
    ]  # fmt: skip
    results = run_course_trials(specs, workers=cfg.workers, progress=cfg.progress)
    n = len(results)
    return {
        "trials": n,
        "completed": sum(r.completed for r in results),
        "collided": sum(r.collided for r in results),
        "unseen_collisions": sum(r.unseen_collision for r in results),
        "switch_rate_hz": round(sum(r.switch_rate_hz for r in results) / n, 3),
        "per_test": {t: sum(r.completed for r in results if r.spec.test == t) for t in tests},
    }


def _validate_epochs(cfg: Config, tests: list[str], model: str, label: str, epochs: int) -> dict:
    """`_validate` of every epoch's model of the run at `model` (`train cnn --keep-epochs`);
    the record of the epoch completing most (ties: the earlier), with "epoch", "model" (its
    path) and "epochs" (each epoch's trials completed)."""
    from visavoid.fumebot.cnn_train import epoch_model_path

    best, done = None, {}
    for e in range(1, epochs + 1):
        path = epoch_model_path(model, e)
        _configure(path)
        score = _validate(cfg, tests, str(path), label)
        done[str(e)] = score["completed"]
        if best is None or _better(score, best):
            best = {**score, "epoch": e, "model": str(path)}
    _epoch_report(best["model"], best["epoch"])
    return {**best, "epochs": done}


def _epoch_report(path: str, epoch: int) -> None:
    """`PATH.report.json` for the epoch model kept by the trials: its accuracy on the test
    drives of its run (read now, once the epoch is chosen) beside the references, as `train
    cnn` reports the epoch it keeps (what the benchmark's offline row reads)."""
    import numpy as np

    from visavoid.cli.train_cnn import held_out_scores
    from visavoid.fumebot.cnn import CNNPilot
    from visavoid.fumebot.samples import load_key_samples

    model = CNNPilot.load(path)
    meta = model.meta_
    heads = {"side": model.side_weight > 0, "rays": model.ray_weight > 0, "goal": model.goal}
    test = load_key_samples(meta["dataset"], meta["test_episodes"], **heads)
    idx = np.arange(len(test))
    predicted = model.scores(test).argmax(1)
    report = {
        "dataset": meta["dataset"],
        "test_frames": len(test),
        "chosen_epoch": epoch,
        "chosen_by": "the validation trials completed (train-pilot --choose-epoch trials)",
        **held_out_scores(test, predicted, idx),
    }
    Path(f"{path}.report.json").write_text(json.dumps(report, indent=1) + "\n")


def _stage_model(doc: dict, name: str) -> str:
    """The model stage `name` of the recipe record `doc` stands for: the epoch its
    validation chose (`--choose-epoch trials`), else the stage's model."""
    stages = doc["stages"]
    return stages.get(f"validation-{name}", {}).get("model", stages[f"model-{name}"]["model"])


def _better(a: dict, b: dict) -> bool:
    return a["completed"] > b["completed"]


def _fine_tune(cfg: Config, tests: list[str], recipe: _Recipe, start: str) -> dict:
    from visavoid.fumebot.rl import FineTuneConfig, fine_tune

    model = _stage_model(recipe.doc, start)
    out = cfg.out / "models" / "rl"
    report = fine_tune(
        model, out, tests=tests,
        world_seed=cfg.world_seed + ROUND_SEED_STEP * (cfg.rounds + 1) - 500,
        config=FineTuneConfig(steps=cfg.rl_steps, critic_steps=cfg.rl_critic_steps,
                              rollout=min(512, max(2, cfg.rl_steps)),
                              batch_size=min(128, max(2, cfg.rl_steps)), lr=cfg.rl_lr,
                              seconds=cfg.seconds, seed=cfg.seed),
        world_options={"randomize": True} if cfg.randomize else None, progress=cfg.progress,
    )  # fmt: skip
    keep = ("steps", "episodes", "completed", "collided", "first_half_completed",
            "second_half_completed", "seconds")  # fmt: skip
    warm = ("critic_steps", "critic_episodes", "critic_completed")  # with --rl-critic-steps
    return {
        "model": str(out),
        "from": start,
        "settings": _rl_settings(cfg),
        **{k: report[k] for k in keep},
        **{k: report[k] for k in warm if k in report},
    }


def _rl_settings(of) -> list:
    """[--rl-steps, --rl-lr, --rl-critic-steps] of a config, or of a fine-tune's record (one
    recorded before the critic's warm-up had two: its warm-up was 0)."""
    if isinstance(of, dict):
        return [*of["settings"], 0][:3]
    return [of.rl_steps, of.rl_lr, of.rl_critic_steps]


def _markdown(doc: dict) -> str:
    s = doc["summary"]
    lines = [
        "# The pilot recipe",
        "",
        f"Kept: **{s['chosen']}** ({s['chosen_by']}); aggregation rounds: {s['rounds_stopped']}.",
        f"Validation: the tests {', '.join(s['tests'])}, world seeds "
        f"{s['validation_seeds'][0]}-{s['validation_seeds'][1]}.",
        "",
        "| stage | completed | collisions (out of view) | key switches / s |",
        "|---|---|---|---|",
    ]
    for name, v in s["validation"].items():
        if "epoch" in v:  # --choose-epoch trials: the epoch kept, and what each completed
            per = ", ".join(f"{e}: {n}" for e, n in v["epochs"].items())
            name = f"{name}, epoch {v['epoch']} (completed by epoch: {per})"
        lines.append(
            f"| {name} | {v['completed']}/{v['trials']} | {v['collided']} "
            f"({v['unseen_collisions']}) | {v['switch_rate_hz']:.2f} |"
        )
    if "margins" in doc["stages"]:
        m = doc["stages"]["margins"]
        lines += ["", f"Switch margins on the kept pilot (chosen: {m['chosen']:g}):", "",
                  "| margin | completed | collisions (out of view) | key switches / s |",
                  "|---|---|---|---|"]  # fmt: skip
        for k, v in m["scores"].items():
            lines.append(f"| {k} | {v['completed']}/{v['trials']} | {v['collided']} "
                         f"({v['unseen_collisions']}) | {v['switch_rate_hz']:.2f} |")  # fmt: skip
    lines += [
        "",
        "| data | drives | frames | keys W+A / W / W+D | outcomes |",
        "|---|---|---|---|---|",
    ]
    for name in doc["order"]:
        if name.startswith("data-"):
            d = doc["stages"][name]
            keys = " / ".join(str(k) for k in d["keys"])
            lines.append(f"| {name[5:]} | {d['episodes']} | {d['frames']} | {keys} | "
                         f"{d['outcomes']} |")  # fmt: skip
    spent = {"data": 0.0, "model": 0.0, "validation": 0.0}
    for name in doc["order"]:
        kind = name.split("-")[0]
        spent[kind] = spent.get(kind, 0.0) + doc.get("seconds", {}).get(name, 0.0)
    if any(spent.values()):  # runs recorded before the stages were timed have no times
        lines += ["", "Time: " + ", ".join(f"{k} {v:.0f} s" for k, v in spent.items()) + "."]
    return "\n".join(lines)


def _plot(path: Path, scores: dict, best: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(scores)
    share = [scores[n]["completed"] / scores[n]["trials"] for n in names]
    fig, ax = plt.subplots(figsize=(1.2 * len(names) + 2, 3.2))
    bars = ax.bar(names, share, color=["tab:green" if n == best else "tab:gray" for n in names])
    for bar, n in zip(bars, names, strict=True):
        v = scores[n]
        ax.text(bar.get_x() + bar.get_width() / 2, bar.get_height() + 0.01,
                f"{v['completed']}/{v['trials']}\n{v['switch_rate_hz']:.1f}/s", ha="center",
                va="bottom", fontsize=8)  # fmt: skip
    ax.set_ylim(0, 1.2)
    ax.set_ylabel("validation trials completed")
    ax.set_title(f"the pilot recipe: {best} kept (green)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
