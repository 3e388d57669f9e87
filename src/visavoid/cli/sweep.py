"""Sweep a policy's options (or a trainer's) over a grid or a random search with Ray Tune,
every configuration scored by closed-loop trials on validation seeds; writes a ranked
table (`sweep.md`, `sweep.json`) and a plot (`sweep.png`).

Example:
    visavoid sweep --policy runs/nnoa-rec --grid.recovery_votes 2,3,4 --trials 20
    visavoid sweep --policy runs/pilot --grid.guard.brake_s 0.25,0.5 --grid.guard.sweep_s 0,0.4
    visavoid sweep --policy nnoa --train "nnoa --data data/flow --extra data/round1" \
        --grid.train.extra_weight 1,3,4.5,7 --trials 20
    visavoid sweep --policy nnoa --model runs/nnoa --search random --samples 8 \
        --grid.recovery_votes 2,3,4 --grid.turn_deg 45,60,90 --ray HEAD:6379 --workers 64

A parameter is a policy option (as `visavoid evaluate --policy.OPTION` sets it over the
model's saved config; `visavoid configure MODEL` lists them), or `train.OPTION`, an option of
`visavoid train`: then `--train "ARGS"` names the trainer's other arguments and every
configuration trains its own model (kept under `OUT/models/`) before its trials. The
trials are `visavoid evaluate`'s (`--task`, `--world`, `--trials`, `--seconds`, `--tests`,
`--classes`), all in world seeds of the validation range (50,000-59,999): a sweep is for
making choices, and choices are made on validation; the benchmark's test seeds stay unseen.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

from visavoid.cli._args import (
    check_count,
    check_seconds,
    check_workers,
    opt,
    parallel,
    progress_opt,
    seed_opt,
    workers_opt,
    world_seed_opt,
)
from visavoid.errors import ConfigError, OutputExistsError
from visavoid.evaluation.protocol import VALIDATION_SEEDS


@dataclass
class Config:
    policy: str = opt("nnoa", "the policy swept: a policy name or a trained model's path")
    model: Path | None = opt(None, "model of a learned policy named without one")
    grid: dict = opt(
        {},
        "a parameter and its values, comma-separated: a policy option (guard.brake_s) or "
        "train.OPTION (an option of `visavoid train`, with --train)",
        dotted=("grid",),
    )
    search: str = opt(
        "grid", "grid: every combination; random: --samples draws", choices=["grid", "random"]
    )
    samples: int = opt(1, "random: configurations drawn; grid: repeats of the grid")
    train: str | None = opt(
        None, "the arguments of `visavoid train` for a trainer sweep (train.OPTION parameters)"
    )
    task: str = opt(
        "",
        "the trial kind: ground, course or hover (default: the policy's own)",
        choices=["", "ground", "course", "hover"],
    )
    world: str = opt("office", "ground: the world")
    world_seed: int = world_seed_opt(
        "the first; trials run in validation seeds, 50000-59999", default=VALIDATION_SEEDS.start
    )
    starts_per_world: int = opt(10, "ground: trials per world seed before the next seed")
    trials: int = opt(10, "trials per configuration (course: per test; hover: per class)")
    seconds: float = opt(60.0, "simulated seconds per trial")
    tests: str = opt("", "course: the course tests, comma-separated, or all")
    classes: str = opt("tree,fence,pole", "hover: the obstacle classes")
    seed: int = seed_opt("the start poses, sensor noise, policies and the random search")
    workers: int = workers_opt()
    ray: str | None = opt(
        "auto",
        "where Ray Tune runs: auto (a local Ray of --workers CPUs) or a running cluster's "
        "HOST:PORT; needs pip install 'visavoid[cluster]'",
    )
    out: Path = opt(Path("visavoid-sweep"), "folder for sweep.md, sweep.json, sweep.png")
    overwrite: bool = opt(False, "replace an earlier sweep's results in --out")
    progress: bool = progress_opt()


def _absolute(text: str) -> str:
    """A model path made absolute (Tune's workers run in their own folders); a policy name
    as it is."""
    from visavoid.cli.evaluate import _TRIAL_ONLY
    from visavoid.policies import policy_names

    if text in policy_names() or text in _TRIAL_ONLY:
        return text
    return str(Path(text).resolve())


def evaluation_config(cfg: Config):
    """`visavoid evaluate`'s config of the base evaluation (the swept policy, labelled
    `SweepJob.LABEL`) and its trial kind.

    Raises:
        ConfigError: a trial kind a sweep does not run.
    """
    from visavoid.cli import evaluate
    from visavoid.evaluation.sweep import SweepJob

    base = evaluate.Config(
        policies=f"{SweepJob.LABEL}={_absolute(cfg.policy)}",
        model=None if cfg.model is None else Path(cfg.model).resolve(),
        task=cfg.task,
        world=cfg.world,
        world_seed=cfg.world_seed,
        starts_per_world=cfg.starts_per_world,
        trials=cfg.trials,
        seconds=cfg.seconds,
        tests=cfg.tests,
        classes=cfg.classes,
        seed=cfg.seed,
        workers=1,
        progress=False,
        reference=False,
        out=cfg.out / "evaluate",
    )
    task = evaluate.trial_task(base)
    if task not in ("ground", "course", "hover"):
        raise ConfigError(f"visavoid sweep runs ground, course or hover trials, not {task}.")
    base.robot = {"hover": "aerial", "course": None}.get(task, "pioneer")
    if task == "course":  # the course trials run in world seeds 1000 + world_seed + i
        base.world_seed = cfg.world_seed - 1000
    return base, task


def _check(cfg: Config) -> None:
    check_count("--trials", cfg.trials, 1)
    check_count("--samples", cfg.samples, 1)
    check_count("--starts-per-world", cfg.starts_per_world, 1)
    check_seconds("--seconds", cfg.seconds, "per trial")
    check_workers(cfg.workers, ray=cfg.ray)
    if not cfg.ray:
        raise ConfigError(
            "visavoid sweep runs on Ray Tune: pass --ray auto (a local Ray) or a cluster's address."
        )
    trainer = [k for k in cfg.grid if k.startswith("grid.train.")]
    if trainer and not cfg.train:
        raise ConfigError(
            f"--{trainer[0]} is a trainer option: name the trainer's other arguments with "
            f'--train "nnoa --data DIR ..." (every configuration trains its own model).'
        )
    if cfg.train and not trainer:
        raise ConfigError("--train is given but no --grid.train.OPTION varies the trainer.")
    if cfg.world_seed not in VALIDATION_SEEDS:  # the exact check follows, on the trials
        _check_validation([], dataclasses.replace(cfg, trials=1))
    done = cfg.out / "sweep.json"
    if done.exists() and not cfg.overwrite:
        raise OutputExistsError(
            f"{done} holds an earlier sweep; pass --overwrite to replace it, or another --out."
        )


def _check_validation(specs, cfg: Config) -> None:
    seeds = sorted(
        {s.world_seed for s in specs} or range(cfg.world_seed, cfg.world_seed + cfg.trials)
    )
    outside = [s for s in seeds if s not in VALIDATION_SEEDS]
    if outside:
        raise ConfigError(
            f"The sweep's trials would run in world seeds {outside[0]}-{outside[-1]}, outside "
            f"the validation range {VALIDATION_SEEDS.start}-{VALIDATION_SEEDS.stop - 1}: "
            f"choices are made on validation seeds. Lower --world-seed or --trials."
        )


def run(cfg: Config) -> dict:
    """Run the sweep on Ray Tune; write and return the ranked table."""
    from visavoid.cli import evaluate
    from visavoid.evaluation import sweep

    _check(cfg)
    values = sweep.grid_values({k.removeprefix("grid."): v for k, v in cfg.grid.items()})
    params = list(values)
    base, task = evaluation_config(cfg)
    job = sweep.SweepJob(
        evaluation=base,
        task=task,
        train_args=cfg.train,
        models=(cfg.out / "models").resolve() if cfg.train else None,
    )
    if cfg.train:
        sweep.train_config(cfg.train, cfg.out / "models" / "check")  # bad arguments stop here
        probe = dataclasses.replace(base, policies="vff") if task == "ground" else None
        specs = evaluate.build_specs(probe) if probe is not None else []
    else:
        # every option value is checked here (a bad one stops before Ray starts)
        for k, vs in values.items():
            for v in vs:
                job.specs({k: v})
        specs = job.specs({})
    _check_validation(specs, cfg)
    cfg.out.mkdir(parents=True, exist_ok=True)
    with parallel(cfg):
        if task == "ground":
            job.references = _references(specs, cfg)
        rows = sweep.run_sweep(
            job,
            values,
            search=cfg.search,
            samples=cfg.samples,
            seed=cfg.seed,
            workers=cfg.workers,
            storage=cfg.out / "tune",
            trials_per_config=len(specs) or None,
            progress=cfg.progress,
        )
    title = (
        f"{cfg.policy}: {task} trials on validation seeds from {cfg.world_seed}, "
        f"{rows[0]['n']} per configuration"
    )
    record = {
        "config": {k: str(v) for k, v in vars(cfg).items()},
        "task": task,
        "parameters": params,
        "metric": "success rate (95 % Wilson interval), on validation seeds",
        "rows": rows,
        "best": rows[0]["config"],
    }
    (cfg.out / "sweep.json").write_text(json.dumps(record, indent=1) + "\n")
    table = sweep.markdown_table(rows, params)
    (cfg.out / "sweep.md").write_text(f"# {title}\n\n{table}")
    sweep.save_plot(cfg.out / "sweep.png", rows, params, title)
    print(title)
    print(table, end="")
    print(f"best: {json.dumps(rows[0]['config'])}")
    print(f"wrote {cfg.out / 'sweep.md'}, sweep.json and sweep.png")
    return record


def _references(specs, cfg: Config) -> list:
    """Ground: the VFF expert's trial from every start, driven once for all configurations
    (on the executor)."""
    from visavoid.evaluation.trials import reference_specs, run_trials

    return run_trials(reference_specs(specs), workers=cfg.workers, progress=cfg.progress)
