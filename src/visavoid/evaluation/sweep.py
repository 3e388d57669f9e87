"""Sweeps: a grid or a random search over a policy's options (and a trainer's), every
configuration scored by closed-loop trials on validation seeds, scheduled by Ray Tune.

A sweep is a base evaluation (`visavoid evaluate`'s config: the policy, its model, the trial
kind, the worlds, the trials) and the parameters to vary:

- a policy option (`recovery_votes`, `guard.brake_s`): set over the policy's saved config,
  as `evaluate --policy.OPTION VALUE` sets it;
- a trainer option (`train.extra_weight`): each configuration first trains its own model
  with `visavoid train`'s config (`SweepJob.train_args` plus these values) and then drives
  it in the same trials.

Each configuration is one Ray Tune trial of one CPU; it runs its closed-loop trials one
after another (the trials of every configuration are the same: the same worlds, starts and
seeds), reports each as it finishes (the live count) and its score at the end: the success
rate (ground: collision-free and at least half the VFF expert's distance from the same
start, the expert driven once for all configurations; course: the goal reached without
contact; hover: the manoeuvre flown clear) with its 95 % Wilson interval. Every trial runs
in world seeds of the validation range: a sweep is for making choices, and choices are
made on validation.

>>> sorted(grid_values({"recovery_votes": "2,3,4", "turn_deg": "45, 90"}).items())
[('recovery_votes', [2, 3, 4]), ('turn_deg', [45, 90])]
>>> search_space({"a": [1, 2]}, "grid")["a"]
{'grid_search': [1, 2]}
"""

from __future__ import annotations

import dataclasses
import json
import math
import shlex
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from visavoid.errors import ConfigError

#: what a sweep ranks by: the success rate, ties broken by the next key (a ground policy's
#: distance, a course pilot's fewer key switches)
METRIC = "success"
SEARCHES = ("grid", "random")
#: the tasks' figures beside the success rate (ground, ground, course)
SECOND_FIGURES = ("collision_free", "mean_distance_m", "switch_rate_hz")
#: parameters with this prefix are the trainer's (`visavoid train`), the others the policy's
TRAIN_PREFIX = "train."


def grid_values(flags: dict[str, str]) -> dict[str, list]:
    """`{"PARAM": "v1,v2,..."}` (the `--grid.PARAM` flags) as lists of values, each parsed
    as JSON where it parses (`2`, `0.25`, `true`), else kept as text.

    Raises:
        ConfigError: a parameter without values, or given a value twice.
    """
    from visavoid.core.config import parse_value

    out = {}
    for name, text in flags.items():
        values = [parse_value(v.strip()) for v in str(text).split(",") if v.strip()]
        if not values:
            raise ConfigError(f"--grid.{name} has no values; give them comma-separated: 2,3,4.")
        if len({json.dumps(v) for v in values}) < len(values):
            raise ConfigError(f"--grid.{name} {text!r} names a value twice.")
        out[name] = values
    if not out:
        raise ConfigError(
            "A sweep needs at least one --grid.PARAM v1,v2,... (a policy option, or "
            "train.OPTION for the trainer's)."
        )
    return out


def search_space(values: dict[str, list], search: str) -> dict:
    """Ray Tune's parameter space: every combination (`grid`) or draws of one value of each
    list per sample (`random`). Tune's own `grid_search` and `choice` records."""
    if search not in SEARCHES:
        raise ConfigError(f"--search must be one of {', '.join(SEARCHES)}. Got {search!r}.")
    if search == "grid":
        return {k: {"grid_search": list(v)} for k, v in values.items()}
    from ray import tune

    return {k: tune.choice(list(v)) for k, v in values.items()}


def configuration_count(values: dict[str, list], search: str, samples: int) -> int:
    """How many configurations the sweep runs (`samples` times the grid, or `samples`)."""
    grid = math.prod(len(v) for v in values.values())
    return samples * grid if search == "grid" else samples


@dataclass
class SweepJob:
    """What every configuration of a sweep shares (sent once to Tune's workers).

    Attributes:
        evaluation: `visavoid evaluate`'s config of the base evaluation, the swept policy as
            its one entry, labelled `LABEL`.
        task: the trial kind ("ground", "course", "hover").
        references: ground: the reference's trials, one per start (`trials.reference_specs`).
        train_args: `visavoid train` arguments of the trainer swept (None: no training).
        models: folder for the models a trainer sweep trains, one per configuration.
    """

    evaluation: object
    task: str
    references: list = field(default_factory=list)
    train_args: str | None = None
    models: Path | None = None

    LABEL = "swept"

    def specs(self, config: dict, model: str | None = None) -> list:
        """The trials of one configuration (its policy options over the base's)."""
        from visavoid.cli import evaluate

        overrides = dict(self.evaluation.overrides)
        for name, value in config.items():
            if not name.startswith(TRAIN_PREFIX):
                overrides[f"{self.LABEL}.{name}"] = json.dumps(value)
        cfg = dataclasses.replace(self.evaluation, overrides=overrides)
        if model is not None:
            cfg.model = Path(model)
        if self.task == "course":
            return evaluate.course_specs(cfg)
        if self.task == "hover":
            return evaluate.aerial_specs(cfg)
        return evaluate.build_specs(cfg)

    def train(self, config: dict, name: str) -> str | None:
        """Train this configuration's model (a trainer sweep); its path, or None."""
        if self.train_args is None:
            return None
        from visavoid.cli import train

        cfg = train_config(self.train_args, self.models / name)
        for key, value in config.items():
            if key.startswith(TRAIN_PREFIX):
                setattr(cfg, key[len(TRAIN_PREFIX) :], value)
        train.run(cfg)
        return str(cfg.out)

    def run(self, spec):
        """One trial, in this process."""
        if self.task == "course":
            from visavoid.evaluation.course_trials import run_course_trial

            return run_course_trial(spec)
        if self.task == "hover":
            from visavoid.evaluation.aerial_trials import run_aerial_trial

            return run_aerial_trial(spec)
        from visavoid.evaluation.trials import run_trial

        return run_trial(spec)

    def score(self, results: Sequence) -> dict:
        """The configuration's figures: `success` (the rate), its interval and counts, and
        the task's own second figure."""
        import numpy as np

        from visavoid.evaluation.protocol import rate

        if self.task == "course":
            ok = [r.completed for r in results]
            second = {
                "switch_rate_hz": round(float(np.mean([r.switch_rate_hz for r in results])), 3)
            }
        elif self.task == "hover":
            ok = [r.success for r in results]
            second = {}
        else:
            from visavoid.evaluation.trials import score_success

            score_success(results, self.references)
            ok = [r.success for r in results]
            second = {
                "collision_free": round(float(np.mean([not r.collided for r in results])), 4),
                "mean_distance_m": round(float(np.mean([r.distance_m for r in results])), 3),
            }
        r = rate(sum(map(bool, ok)), len(ok))
        return {METRIC: r["rate"], "low": r["low"], "high": r["high"], "k": r["k"],
                "n": r["n"], **second}  # fmt: skip


def train_config(train_args: str, out: Path):
    """`visavoid train`'s config from its command-line arguments, writing to `out`.

    Raises:
        ConfigError: arguments `visavoid train` does not take.
    """
    from visavoid.cli import build_parser, config_from_args
    from visavoid.cli import train as train_cli

    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(["train", *shlex.split(train_args)])
        cfg = config_from_args(train_cli.Config, args, extra)
    except (SystemExit, ConfigError) as exc:
        why = f" ({exc})" if isinstance(exc, ConfigError) else ""
        raise ConfigError(
            f"--train {train_args!r}: not arguments of `visavoid train`{why}."
        ) from exc
    cfg.out = Path(out)
    return cfg


def trainable(config: dict, job: SweepJob) -> None:
    """Ray Tune's function trainable: one configuration's trials, each reported as it ends
    (`episodes`), the score reported last (`done`)."""
    from ray import tune

    model = job.train(config, tune.get_context().get_trial_id())
    specs = job.specs(config, model)
    results = []
    for spec in specs:
        results.append(job.run(spec))
        if len(results) < len(specs):
            tune.report({"episodes": len(results), "done": False})
    tune.report({"episodes": len(results), "done": True, **job.score(results)})


def run_sweep(
    job: SweepJob,
    values: dict[str, list],
    *,
    search: str = "grid",
    samples: int = 1,
    seed: int = 0,
    workers: int = 2,
    storage: Path,
    trials_per_config: int | None = None,
    progress: bool = True,
) -> list[dict]:
    """Run every configuration with Ray Tune (`workers` at once); the rows, best first:
    `{"config", "success", "low", "high", "k", "n", ...}`. Ray must be running
    (`visavoid.runtime.executor.RayExecutor`). `trials_per_config` sizes the progress bar
    (None: a bare count)."""
    import os

    # the sweep writes its own table: no per-trial CSV, JSON and TensorBoard loggers (the
    # last imports torch in every process)
    os.environ.setdefault("TUNE_DISABLE_AUTO_CALLBACK_LOGGERS", "1")
    from ray import tune
    from ray.tune.search.basic_variant import BasicVariantGenerator
    from tqdm import tqdm

    space = search_space(values, search)
    total = configuration_count(values, search, samples)
    bar = tqdm(
        total=total * trials_per_config if trials_per_config else None,
        unit="trial",
        desc=f"sweep of {total}",
        disable=not progress,
    )

    class LiveCount(tune.Callback):
        """The bar: trials done over all configurations, as Tune's workers report them."""

        def __init__(self):
            self.seen: dict[str, int] = {}

        def on_trial_result(self, iteration, trials, trial, result, **info):
            done = int(result.get("episodes", 0))
            bar.update(done - self.seen.get(trial.trial_id, 0))
            self.seen[trial.trial_id] = done

    tuner = tune.Tuner(
        tune.with_resources(tune.with_parameters(trainable, job=job), {"cpu": 1}),
        param_space=space,
        tune_config=tune.TuneConfig(
            num_samples=samples,
            reuse_actors=True,  # one worker process per slot, not one per configuration
            search_alg=BasicVariantGenerator(random_state=seed, max_concurrent=workers),
        ),
        run_config=tune.RunConfig(
            name="sweep",
            storage_path=str(Path(storage).resolve()),
            callbacks=[LiveCount()],
            verbose=0,
        ),
    )
    try:
        grid = tuner.fit()
    finally:
        bar.close()
    rows = []
    for result in grid:
        if result.error is not None:
            raise result.error
        metrics = {k: result.metrics[k] for k in ("success", "low", "high", "k", "n")}
        extra = {k: result.metrics[k] for k in SECOND_FIGURES if k in result.metrics}
        rows.append({"config": {k: result.config[k] for k in values}, **metrics, **extra})
    return rank(rows)


def rank(rows: list[dict]) -> list[dict]:
    """Best first: the success rate, then (ground) the distance or (course) fewer key
    switches, then the configuration's text (a fixed order for ties).

    >>> [r["config"]["v"] for r in rank([{"config": {"v": 1}, "success": 0.5},
    ...                                   {"config": {"v": 2}, "success": 0.7}])]
    [2, 1]
    """

    def key(r):
        second = r.get("mean_distance_m", 0.0) - r.get("switch_rate_hz", 0.0)
        return (-(r["success"] or 0.0), -second, json.dumps(r["config"], sort_keys=True))

    return sorted(rows, key=key)


def markdown_table(rows: list[dict], params: Sequence[str]) -> str:
    """The ranked rows as a Markdown table (success with its interval)."""
    extra = [k for k in SECOND_FIGURES if rows and k in rows[0]]
    head = ["rank", *params, "success", "95 % interval", "trials", *extra]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for i, r in enumerate(rows, 1):
        cells = [str(i), *(json.dumps(r["config"][p]) for p in params),
                 f"{r['success']:.1%}", f"{r['low']:.1%}-{r['high']:.1%}",
                 f"{r['k']}/{r['n']}", *(str(r[k]) for k in extra)]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def save_plot(path: Path, rows: list[dict], params: Sequence[str], title: str) -> Path:
    """Success rate with its 95 % interval per configuration, best at the top."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [", ".join(f"{p}={json.dumps(r['config'][p])}" for p in params) for r in rows]
    y = list(range(len(rows)))[::-1]
    rates = [r["success"] for r in rows]
    err = [[r["success"] - r["low"] for r in rows], [r["high"] - r["success"] for r in rows]]
    fig, ax = plt.subplots(figsize=(7, 0.9 + 0.38 * len(rows)))
    ax.barh(y, rates, xerr=err, color="#4c72b0", capsize=3)
    ax.set_yticks(y, labels, fontsize=8)
    ax.set_xlim(0, 1)
    ax.set_xlabel("success rate on validation seeds (95 % Wilson interval)")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


__all__ = [
    "METRIC",
    "SEARCHES",
    "TRAIN_PREFIX",
    "SweepJob",
    "configuration_count",
    "grid_values",
    "markdown_table",
    "rank",
    "run_sweep",
    "save_plot",
    "search_space",
    "train_config",
    "trainable",
]
