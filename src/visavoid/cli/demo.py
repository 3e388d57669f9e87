"""Run the three systems end to end at a small scale, each beside its expert, its operator
and the benchmark's baselines (`visavoid benchmark`'s protocol at the demo's scale):
1. optical flow -> heading rate: record a scripted drive, collect optical-flow samples with
   the VFF laser expert in `office`, train the NNOA network (and its recovery variant), run
   closed-loop trials on test seeds in `office` and the unseen `lab` beside standstill, spin,
   forward, the flow-balance controller and the VFF expert, analyse the network's weights,
   and film one closed-loop `lab` run;
2. single image -> obstacle map -> manoeuvre: render labelled outdoor images, train the
   region model (its choices made on validation instances), fly aerial avoidance trials (the
   paper's Table II protocol and the harder one) beside blind, random and the true labels'
   choice;
3. FumeBot, camera frame -> WASD key: the pilot recipe (`visavoid train-pilot`) on the
   corridor tests: the course operator drives them, the small CNN learns its keys (epoch
   chosen on validation drives), aggregation rounds let the latest CNN drive while the
   operator labels, for as long as validation trials say they help; the imitation CNN and
   the recipe's pilot then drive the corridor tests on test seeds beside the operator and
   always W;
then write a summary of every number, led by the benchmark's rows (`--no-mrf`, `--no-cnn`
skip stages 2 and 3), and `report.html`, the same rows with their pictures.

What it writes under OUT: `dataset/` and `demo.png` (the scripted drive, recorded and read
back), `flow/` (train and test samples), `models/` (the networks, their reports and error
histograms), `eval/office` and `eval/lab` (results.json and path maps), `eval/success.png`,
`analysis/` (Hinton diagrams, contours, neurons.json), `demo-lab.mp4`, `models/mrf*` (the
region model, its report and Figure 6 curve), `eval/aerial` (each protocol's table as JSON
and markdown, `aerial.png`), `pilot/` (the recipe: `data/` the operator's drives and the
aggregation rounds', `models/` the CNNs with their reports, `pilot` the one kept,
`recipe.json`, `recipe.md`, `recipe.png`),
`eval/courses` (the course table, path maps, `pilots.png`, `completed.png`), `summary.json`,
`summary.md` and `report.html`.
`--quick` shrinks every stage that is left at its default to a smoke-test scale.

Example:
    visavoid demo
    visavoid demo --out /tmp/demo --quick
    visavoid demo --out /tmp/demo --train-samples 20000 --test-samples 4000 --trials 10
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

from visavoid.cli._args import (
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
from visavoid.evaluation.benchmark import GROUND_WORLDS
from visavoid.evaluation.protocol import TEST_SEEDS, format_rate
from visavoid.evaluation.report import rows_markdown, write_report
from visavoid.sim.worlds import world_names

#: trial worlds: the collection's world (in layouts it did not collect in) and the unseen
#: one; the trials are the benchmark's (`visavoid.evaluation.benchmark`)
TRIAL_WORLDS = GROUND_WORLDS
VIDEO_NAME = "demo-lab.mp4"
#: what `--quick` sets, for options left at their defaults
QUICK = {
    "steps": 100,
    "train_samples": 1000,
    "test_samples": 300,
    "collect_seconds": 30.0,
    "max_epochs": 100,
    "trials": 1,
    "trial_seconds": 10.0,
    "video_seconds": 10.0,
    "mrf_images": 24,
    "aerial_trials": 1,
    "cnn_episodes": 3,
    "cnn_epochs": 1,
    "cnn_seconds": 20.0,
    "cnn_trials": 1,
}
#: the FumeBot stage: the pilot recipe on the paper's corridor tests (its Table 1 course), the
#: small frame-stack CNN, then the corridor tests with the operator beside the pilots
CNN_COURSE = "corridor-obstacles"
CNN_TRAIN = {"arch": "small", "memory": "stack", "stack_offsets": "0,1,3", "balance": "none"}
CNN_TESTS = "corridor-a,corridor-b,corridor-c"
#: the recipe's rounds stop after this many in a row that complete no more validation trials
CNN_PATIENCE = 2
#: validation trials per corridor test for each test trial (validation chooses the round)
CNN_VAL_TRIALS = 2
#: key hysteresis margins the recipe tries on its kept pilot (validation keeps one or none;
#: at this scale 0.2 completed 9 of 12 validation trials against 8 without, fumebot-pilot-notes)
CNN_MARGINS = "0.1,0.2,0.3,0.5"
CNN_REPORT = ("train_frames", "val_frames", "test_frames", "epochs", "chosen_epoch",
              "seconds", "val_accuracy", "test_accuracy", "test_balanced_accuracy",
              "test_accuracy_repeat_previous_key", "test_accuracy_always_w",
              "test_accuracy_key_switches", "test_key_switch_frames",
              "test_accuracy_key_switches_always_w", "test_accuracy_int8", "figures")  # fmt: skip


@dataclass
class Config:
    out: Path = opt(Path("visavoid-demo"), "folder for everything the demo writes")
    world: str = opt("office", "world of the scripted-driver recording", choices=world_names)
    seed: int = seed_opt(
        "the recording's episode, the collection, the training and the trial starts (the "
        "recording and the collection drive in world layouts of this seed too; the trials in "
        "those of --world-seed)"
    )
    steps: int = opt(300, "control steps of 0.1 s of the scripted-driver recording")
    train_samples: int = opt(6000, "usable training samples to collect (mirrored included)")
    test_samples: int = opt(1500, "usable test samples to collect (mirrored included)")
    backend: str = opt(
        "dis", "flow backend of the collection and the models", choices=["lk", "dis"]
    )
    collect_seconds: float = opt(60.0, "simulated seconds per collection episode")
    max_epochs: int = opt(500, "RPROP epochs at most per network")
    recovery: bool = opt(True, "also train and run the recovery variant (the video then shows it)")
    trials: int = opt(4, "closed-loop trials per policy and world")
    trial_seconds: float = opt(30.0, "simulated seconds per trial")
    world_seed: int = world_seed_opt(
        "the first test seed of the trials (the benchmark's reserved range: layouts no "
        "development run uses; office from it, lab from it + 1000, the aerial and course "
        "trials from + 2000, + 3000 and + 4000)",
        default=TEST_SEEDS.start,
    )
    video_seconds: float = opt(30.0, "simulated seconds of the lab video")
    mrf: bool = opt(True, "also run the single-image MRF pipeline (region model, aerial trials)")
    mrf_images: int = opt(120, "labelled images rendered for the region model (80/20 split)")
    aerial_trials: int = opt(6, "aerial trials per obstacle class and protocol")
    cnn: bool = opt(
        True, "also run the FumeBot CNN pipeline (key-driving data, the CNN, course tests)"
    )
    cnn_episodes: int = opt(
        12,
        "drives of the corridor tests (a, b, c in turn, rounded up to a multiple of 3) by the "
        "operator, and in each aggregation round; one in five of the operator's held out for "
        "validation, one in five for the test",
    )
    cnn_epochs: int = opt(8, "training epochs of each small CNN")
    cnn_rounds: int = opt(
        3,
        "aggregation rounds at most: the latest CNN drives, the operator labels, a CNN trains "
        "on all; the recipe (`visavoid train-pilot`) keeps the best on validation seeds and "
        f"stops after {CNN_PATIENCE} rounds in a row that complete no more",
    )
    cnn_seconds: float = opt(60.0, "longest operator drive and course trial, simulated s")
    cnn_trials: int = opt(
        2,
        f"course trials per corridor test and pilot on test seeds ({CNN_VAL_TRIALS} times as "
        "many on validation seeds for each round)",
    )
    workers: int = workers_opt()
    ray: str | None = ray_opt()
    quick: bool = opt(False, "smoke-test scale for the stage options left at their defaults")
    progress: bool = progress_opt()


def _apply_quick(cfg: Config) -> Config:
    """`cfg` with the `QUICK` sizes where `--quick` is on and the option is at its default."""
    if not cfg.quick:
        return cfg
    defaults = {f.name: f.default for f in dataclasses.fields(Config)}
    changes = {k: v for k, v in QUICK.items() if getattr(cfg, k) == defaults[k]}
    return dataclasses.replace(cfg, **changes)


def _check(cfg: Config) -> None:
    for name in ("steps", "train_samples", "test_samples", "max_epochs", "trials", "workers",
                 "aerial_trials", "cnn_epochs", "cnn_trials"):  # fmt: skip
        if getattr(cfg, name) < 1:
            raise ConfigError(
                f"--{name.replace('_', '-')} must be at least 1. Got {getattr(cfg, name)}."
            )
    if cfg.mrf_images < 10:
        raise ConfigError(f"--mrf-images must be at least 10. Got {cfg.mrf_images}.")
    if cfg.cnn_rounds < 0:
        raise ConfigError(f"--cnn-rounds must be at least 0. Got {cfg.cnn_rounds}.")
    if cfg.cnn_episodes < 3:
        raise ConfigError(
            "--cnn-episodes must be at least 3 (whole drives are held out: one for validation, "
            f"one for the test). Got {cfg.cnn_episodes}."
        )
    for name in ("collect_seconds", "trial_seconds", "video_seconds", "cnn_seconds"):
        check_seconds(f"--{name.replace('_', '-')}", getattr(cfg, name), "")
    check_workers(cfg.workers, ray=cfg.ray)
    for part in ("dataset", "flow", "models", "eval", "analysis", "pilot", VIDEO_NAME,
                 "summary.json"):  # fmt: skip
        if (cfg.out / part).exists():
            raise OutputExistsError(
                f"{cfg.out / part} already exists; pass another --out or remove it."
            )


def run(cfg: Config) -> dict:
    """`_run_command` on the executor `--ray` names (this machine's processes by default)."""
    with parallel(cfg):
        return _run_command(cfg)


def _run_command(cfg: Config) -> dict:
    """Run the demo; return the summary that is also written to `out/summary.json` (and, for
    reading, `out/summary.md`).

    Raises:
        ValueError: for a size below 1 or a duration not above 0.
        FileExistsError: when OUT already holds a demo's results.
    """
    cfg = _apply_quick(cfg)
    _check(cfg)
    t_start = time.perf_counter()
    seconds: dict[str, float] = {}
    summary = _record(cfg)
    seconds["record"] = time.perf_counter() - t_start

    t0 = time.perf_counter()
    summary["flow"] = _collect(cfg)
    seconds["collect"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    summary["models"] = _train(cfg)
    seconds["train"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    summary["trials"], lab_results, ground_figures = _trials(cfg, summary["models"])
    seconds["trials"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    summary["analysis"] = _analyze(cfg)
    seconds["analysis"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    summary["video"] = _video(cfg, summary["models"], lab_results)
    seconds["video"] = time.perf_counter() - t0

    if cfg.mrf:
        t0 = time.perf_counter()
        summary["mrf"] = _mrf(cfg)
        seconds["mrf"] = time.perf_counter() - t0

    if cfg.cnn:
        t0 = time.perf_counter()
        summary["cnn"] = _cnn(cfg)
        seconds["cnn"] = time.perf_counter() - t0

    summary["stage_seconds"] = {k: round(v, 1) for k, v in seconds.items()}
    summary["seconds"] = round(time.perf_counter() - t_start, 1)
    summary["rows"], summary["figures"] = _benchmark_rows(summary, ground_figures)
    summary["command"], summary["test_seed"] = _command(cfg), cfg.world_seed
    summary["report"] = str(
        write_report(
            {"rows": summary["rows"], "figures": summary["figures"], "scale": "demo",
             "test_seed": cfg.world_seed, "command": _command(cfg),
             "seconds": summary["seconds"]},
            cfg.out / "report.html",
        )
    )  # fmt: skip
    summary["summary_md"] = str(cfg.out / "summary.md")
    summary["config"] = {k: str(v) for k, v in vars(cfg).items()}
    text = json.dumps(summary, indent=1) + "\n"
    (cfg.out / "summary.json").write_text(text)
    summary = json.loads(text)  # what was written (tuples as lists)
    (cfg.out / "summary.md").write_text(summary_markdown(summary))
    _print_summary(summary)
    return summary


def _command(cfg: Config) -> str:
    """The command that reproduces this demo (its options that differ from the defaults)."""
    defaults = {f.name: f.default for f in dataclasses.fields(Config)}
    parts = ["visavoid demo"]
    for name, value in vars(cfg).items():
        if name in defaults and value != defaults[name]:
            flag = "--" + name.replace("_", "-")
            if isinstance(value, bool):
                parts.append(flag if value else f"--no-{name.replace('_', '-')}")
            else:
                parts.append(f"{flag} {value}")
    return " ".join(parts)


def _benchmark_rows(s: dict, ground_figures: list) -> tuple[list, dict]:
    """The benchmark's rows and pictures of this run: the ground trials of both worlds and
    the networks' offline figures, then the MRF's and the CNN's stages when they ran."""
    from visavoid.evaluation.benchmark import nnoa_rows

    networks = {name: m for name, m in s["models"].items() if "model" in m}
    rows = [r for world in TRIAL_WORLDS for r in s["trials"][world]["rows"]]
    rows += nnoa_rows(networks)
    figures = {"flow": ground_figures}
    if "mrf" in s:
        rows += s["mrf"]["rows"]
        figures["mrf"] = s["mrf"]["figures"] + [
            ("Figure 6: precision and recall over the 3x5 cells", f)
            for f in s["mrf"]["report"].get("figures", [])[:1]
        ]
    if "cnn" in s:
        rows += s["cnn"]["rows"]
        figures["fumebot"] = s["cnn"]["figures"]
    return rows, figures


# --------------------------------------------------------------------- stages
def _record(cfg: Config) -> dict:
    """The scripted driver's recording, read back, and its picture (the foundation demo)."""
    from visavoid.cli import drive
    from visavoid.data import Dataset
    from visavoid.evaluation.plots import save_view

    dataset_dir = cfg.out / "dataset"
    t0 = time.perf_counter()
    result = drive.run(
        drive.Config(
            out=dataset_dir,
            world=cfg.world,
            world_seed=cfg.seed,
            seed=cfg.seed,
            robot="pioneer",
            episodes=1,
            steps=cfg.steps,
            progress=cfg.progress,
        )
    )
    elapsed = time.perf_counter() - t0
    ds = Dataset(dataset_dir)  # read back what was recorded
    n_recorded = sum(e.n_frames for e in ds.episodes)
    picture = save_view(
        cfg.out / "demo.png",
        result.world,
        result.last_observation,
        result.robot_config,
        paths={"scripted driver": result.paths[0]},
        title=f"{cfg.world} (seed {cfg.seed}): {n_recorded} steps recorded, "
        f"robot at its final pose",
    )
    return {
        "world": cfg.world,
        "seed": cfg.seed,
        "steps": n_recorded,
        "distance_m": round(result.distance_m, 3),
        "collisions": result.collisions,
        "steps_per_s": round(result.frames / elapsed, 1),
        "dataset": str(dataset_dir),
        "picture": str(picture),
    }


def _collect(cfg: Config) -> dict:
    from visavoid.cli import collect

    result = collect.run(
        collect.Config(
            out=cfg.out / "flow",
            train_samples=cfg.train_samples,
            test_samples=cfg.test_samples,
            world="office",
            seconds=cfg.collect_seconds,
            backend=cfg.backend,
            workers=cfg.workers,
            seed=cfg.seed,
            progress=cfg.progress,
        )
    )
    out = {k: v for k, v in result.items() if k != "config"}
    out["path"] = str(cfg.out / "flow")
    out["backend"] = cfg.backend
    return out


def _train(cfg: Config) -> dict:
    """The faithful network and, with `recovery`, the recovery variant; each entry holds the
    model path and its report (as `OUT.report.json`)."""
    from visavoid.cli import train

    models = {}
    variants = [("nnoa", False)] + ([("nnoa-recovery", True)] if cfg.recovery else [])
    for name, recovery in variants:
        path = cfg.out / "models" / name
        try:
            report = train.run(
                train.Config(
                    model="nnoa",
                    data=cfg.out / "flow",
                    out=path,
                    recovery=recovery,
                    max_epochs=cfg.max_epochs,
                    seed=cfg.seed,
                )
            )
        except ValueError as exc:  # e.g. too few fail-safe samples for the recovery outputs
            if not recovery:
                raise
            print(f"nnoa-recovery: not trained ({exc}); the demo goes on without it")
            models[name] = {"error": str(exc)}
            continue
        models[name] = {"model": str(path), **report}
    return models


def _test_run(cfg: Config):
    """The benchmark's test stages run from `--world-seed` (the reserved test seeds)."""
    from visavoid.evaluation.benchmark import TestRun

    return TestRun(cfg.world_seed, cfg.seed, cfg.workers, cfg.progress)


def _trials(cfg: Config, models: dict) -> tuple[dict, list, list]:
    """The benchmark's ground stage (`visavoid.evaluation.benchmark.ground_test`): both
    networks and the baselines from the same starts in both worlds, scored against the VFF
    expert; results.json and up to three maps per world. Returns the summary per world
    (with its benchmark rows), the lab results and the stage's pictures."""
    from visavoid.evaluation.benchmark import ground_test

    networks = {name: m["model"] for name, m in models.items() if "model" in m}
    run = _test_run(cfg)
    done = ground_test(cfg.out / "eval", networks, trials=cfg.trials,
                       seconds=cfg.trial_seconds, run=run, maps=3)  # fmt: skip
    out = {}
    for world in TRIAL_WORLDS:
        table, folder = done["tables"][world], cfg.out / "eval" / world
        record = {"world": world, "world_seed": run.world_seed(world), "trials": cfg.trials,
                  "seconds": cfg.trial_seconds, "summary": table,
                  "results": [r.summary() for r in done["results"][world]]}  # fmt: skip
        (folder / "results.json").write_text(json.dumps(record, indent=1) + "\n")
        out[world] = {
            "world_seed": run.world_seed(world),
            "trials": cfg.trials,
            "seconds": cfg.trial_seconds,
            "summary": table,
            "modes": {n: row["modes"] for n, row in table.items()},
            "rows": done["world_rows"][world],
            "results": str(folder / "results.json"),
            "maps": done["maps"][world],
        }
    return out, done["results"]["lab"], done["figures"]


def _analyze(cfg: Config) -> dict:
    from visavoid.cli import analyze

    folder = cfg.out / "analysis"
    result = analyze.run(analyze.Config(model=cfg.out / "models" / "nnoa", out=folder))
    figures = sorted(str(p) for p in folder.glob("*.png"))
    return {**result, "path": str(folder), "figures": figures}


def _video(cfg: Config, models: dict, lab_results: list) -> dict:
    """The video of one lab trial of the recovery NNOA (the faithful one without it): the
    trial that drove farthest without a collision or, when every trial collided, the one
    that drove farthest."""
    from visavoid.evaluation.video import record_trial

    name = "nnoa-recovery" if "model" in models.get("nnoa-recovery", {}) else "nnoa"
    runs = [r for r in lab_results if r.spec.name == name]
    index = max(range(len(runs)), key=lambda i: (not runs[i].collided, runs[i].distance_m))
    clear = not runs[index].collided
    why = f"lab trial {index} of {len(runs)}, the one of {name} that drove farthest " + (
        "without a collision" if clear else "(every trial collided)"
    )
    spec = dataclasses.replace(runs[index].spec, duration_s=cfg.video_seconds)
    result = record_trial(spec, cfg.out / VIDEO_NAME, progress=cfg.progress)
    print(
        f"video: {result.frames} frames of {name} in lab ({why}), "
        f"{'collided' if result.collided else 'no collision'} -> {result.path}"
    )
    return {**result.summary(), "trial_index": index, "chosen": why}


# --------------------------------------------------------------------- reports
def _mrf(cfg: Config) -> dict:
    """The region model on rendered images (split by world instance, its choices made on
    validation), then the benchmark's aerial trials: the paper's protocol and the harder one
    (random hover, a flanking obstacle), each beside blind, random and the true labels'
    choice."""
    from visavoid.cli import train
    from visavoid.evaluation.aerial_trials import comparison_markdown
    from visavoid.evaluation.benchmark import aerial_test, save_table_one, table_one_rows

    model = cfg.out / "models" / "mrf"
    report = train.run(train.Config(model="mrf", out=model, images=cfg.mrf_images, seed=cfg.seed))
    folder = cfg.out / "eval" / "aerial"
    folder.mkdir(parents=True, exist_ok=True)
    done = aerial_test(folder, str(model), trials=cfg.aerial_trials, run=_test_run(cfg))
    trials = {}
    for name, comparison in done["tables"].items():
        path = folder / f"{name}.json"
        path.write_text(json.dumps(comparison, indent=1) + "\n")
        (folder / f"{name}.md").write_text(comparison_markdown(comparison) + "\n")
        trials[name] = {"table": comparison["table"], "protocol": comparison["protocol"],
                        "results": str(path)}  # fmt: skip
    bars = save_table_one(folder / "table_one.png", report)
    figures = [*done["figures"], ("Table I: precision and recall per class, over all test "
                                  "images", str(bars))]  # fmt: skip
    return {"model": str(model), "report": report, "trials": trials,
            "rows": done["rows"] + table_one_rows(report), "figures": figures}  # fmt: skip


def _cnn(cfg: Config) -> dict:
    """The pilot recipe (`visavoid train-pilot`) on the corridor tests: the operator's drives,
    the small CNN, aggregation rounds while validation says they help; then the corridor
    tests on test seeds: the imitation model alone (`cnn`) and the recipe's pilot beside
    the operator and always W."""
    from visavoid.cli import train_pilot
    from visavoid.cli.evaluate import courses_markdown

    per_test = -(-cfg.cnn_episodes // len(CNN_TESTS.split(",")))
    recipe_cfg = train_pilot.Config(
        out=cfg.out / "pilot", tests=CNN_TESTS, episodes=per_test, rounds=cfg.cnn_rounds,
        patience=CNN_PATIENCE, round_episodes=per_test, epochs=cfg.cnn_epochs,
        randomize=False, rl_steps=0, val_trials=CNN_VAL_TRIALS * cfg.cnn_trials,
        choose_epoch="drives",  # the demo's scale was chosen so; one validation a stage
        margins=CNN_MARGINS,
        seconds=cfg.cnn_seconds,
        seed=cfg.seed, workers=cfg.workers, progress=cfg.progress, **CNN_TRAIN,
    )  # fmt: skip
    recipe = train_pilot.run(recipe_cfg)
    doc = json.loads((cfg.out / "pilot" / "recipe.json").read_text())
    stages = doc["stages"]
    keep = ("path", "driver", "episodes", "frames", "keys", "key_switch_hz_mean", "outcomes")
    data = {("operator" if name == "data-operator" else f"round {name[10:]}"):
            {k: stages[name][k] for k in keep}
            for name in doc["order"] if name.startswith("data-")}  # fmt: skip

    def report(name: str) -> dict:
        path = stages[f"model-{name}"]["model"]
        rep = json.loads(Path(path + ".report.json").read_text())
        return {"model": path, **{k: rep.get(k) for k in CNN_REPORT}}

    models = {("cnn" if name == "model-r0" else f"cnn-{name[6:]}"): report(name[6:])
              for name in doc["order"] if name.startswith("model-")}  # fmt: skip
    chosen = "cnn" if recipe["chosen"] == "r0" else f"cnn-{recipe['chosen']}"
    models["pilot"] = {**models[chosen], "model": recipe["pilot"], "stage": chosen}
    from visavoid.evaluation.benchmark import cnn_rows, course_test

    tested = {"cnn": models["cnn"]["model"], "pilot": recipe["pilot"]}
    eval_out = cfg.out / "eval" / "courses"
    eval_out.mkdir(parents=True, exist_ok=True)
    done = course_test(eval_out, tested, tests=CNN_TESTS.split(","), trials=cfg.cnn_trials,
                       seconds=cfg.cnn_seconds, run=_test_run(cfg))  # fmt: skip
    (eval_out / "results.json").write_text(
        json.dumps({"courses": done["courses"], "trials": done["trials"]}, indent=1) + "\n"
    )
    (eval_out / "courses.md").write_text(courses_markdown(done["courses"]) + "\n")
    return {
        "data": data,
        "models": models,
        "recipe": {
            k: recipe[k]
            for k in (
                "chosen",
                "chosen_by",
                "rounds_stopped",
                "validation",
                "validation_seeds",
                "switch_margin",
            )
        },
        "recipe_md": str(cfg.out / "pilot" / "recipe.md"),
        "courses": done["courses"],
        "results": str(eval_out / "results.json"),
        "courses_md": str(eval_out / "courses.md"),
        "pilots": str(eval_out / "pilots.png"),
        "maps": done["maps"],
        "rows": done["rows"] + cnn_rows({label: models[label] for label in tested}),
        "figures": done["figures"],
    }


def _cnn_markdown(c: dict) -> list[str]:
    from visavoid.cli.evaluate import courses_markdown

    r = c["recipe"]
    first, last = r["validation_seeds"]
    lines = [
        "## 8. FumeBot CNN: the pilot recipe and the corridor tests",
        "",
        f"`visavoid train-pilot` on the corridor tests (`{c['recipe_md']}`): kept "
        f"**{r['chosen']}**, {r['chosen_by']}; rounds: {r['rounds_stopped']}. Validation "
        f"trials (world seeds {first}-{last}):",
        "",
        "| stage | completed | collisions | key switches / s |",
        "|---|---|---|---|",
        *(
            f"| {name} | {v['completed']}/{v['trials']} | {v['collided']} | "
            f"{v['switch_rate_hz']:.2f} |"
            for name, v in r["validation"].items()
        ),
        "",
        f"The key hysteresis (the key pressed stays until another's score beats it by the "
        f"margin), margins {CNN_MARGINS} tried on the same validation trials: "
        + (f"margin {r['switch_margin']:g} kept." if r.get("switch_margin") else "none kept."),
        "",
        f"Drives of `{CNN_COURSE}` at 20 fps (a, b and c in turn):",
        "",
        "| data | drives | frames | keys W+A / W / W+D | key switches / s | how they ended |",
        "|---|---|---|---|---|---|",
    ]
    for name, d in c["data"].items():
        who = "the course operator" if name == "operator" else f"{name}: `{d['driver']}` drove"
        ends = ", ".join(f"{k} {v}" for k, v in d["outcomes"].items())
        lines.append(
            f"| {who}, `{d['path']}` | {d['episodes']} | {d['frames']} | "
            f"{' / '.join(str(n) for n in d['keys'])} | {d['key_switch_hz_mean']} | {ends} |"
        )
    lines += [
        "",
        "The small CNN (frames t, t-1, t-3), tested on the operator's held-out drives:",
        "",
        "| model | training frames | epochs | s | held out | balanced | int8 | "
        "pressing the previous key again |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, m in c["models"].items():
        lines.append(
            f"| {label} (`{m['model']}`) | {m['train_frames']} | {m['epochs']} | {m['seconds']} | "
            f"{_pct(m['test_accuracy'])} | {_pct(m['test_balanced_accuracy'])} | "
            f"{_pct(m['test_accuracy_int8'])} | {_pct(m['test_accuracy_repeat_previous_key'])} |"
        )
    maps = ", ".join(f"`{m}`" for m in c["maps"])
    lines += [
        "",
        "Course tests on unseen world seeds, every model beside the operator:",
        "",
        courses_markdown(c["courses"]),
        "",
        f"Numbers: `{c['results']}`; pilots side by side: `{c['pilots']}`; path maps (start X, "
        f"end Y): {maps}.",
        "",
    ]
    return lines


def _mrf_markdown(m: dict) -> list[str]:
    from visavoid.mrf.metrics import markdown_rows

    r = m["report"]
    lines = [
        "## 7. Single-image MRF: region model and aerial trials",
        "",
        f"Region model `{m['model']}` on {r['source']}: {r['train_images']} training and "
        f"{r['test_images']} test images, {r['bands']} band(s), at most {r['max_nonzero']} "
        f"non-zero weights per model, fitted in {r['fit_s']} s; pixel precision (P) and "
        "recall (R) on the test images, percent (the paper's Table I for this model):",
        "",
        markdown_rows(r["table"], r["classes"]),
        "",
        f"Figure 6 (3x5 cells): `{r['figures'][0]}`.",
        "",
    ]
    from visavoid.evaluation.aerial_trials import comparison_markdown

    for name, t in m["trials"].items():
        what = (
            "the paper's Table II protocol: hover 2.5-7.5 m before one obstacle, one image, "
            "one manoeuvre"
            if name == "aerial"
            else "the harder protocol: the hover 2-4 m from the obstacle and turned up to 20°, "
            "a second obstacle on one diagonal's path"
        )
        lines += [
            f"Aerial trials on test seeds, {what} (`blind` never looks: it flies the first "
            "manoeuvre of the preference order; `random` picks one; `truth` is the choice from "
            "the true labels; passed: flown clear and ended past the obstacle):",
            "",
            comparison_markdown(t),
            "",
            f"Numbers: `{t['results']}`.",
            "",
        ]
    return lines


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def summary_markdown(s: dict) -> str:
    """The summary for reading: every number and file of `s` (the demo's summary)."""
    out = s.get("config", {}).get("out", "")
    lines = [
        "# visavoid demo",
        "",
        f"Everything below was written to `{out}` in {s['seconds']} s "
        f"({', '.join(f'{k} {v} s' for k, v in s['stage_seconds'].items())}).",
        "",
        "## Results at a glance",
        "",
        f"The benchmark's protocol at the demo's scale (`{s.get('command', 'visavoid demo')}`): "
        f"closed-loop trials on test world seeds from {s.get('test_seed')} (reserved: no "
        "development run uses them), every figure beside its baselines from the same run, "
        "rates with 95 % Wilson intervals. A small scale gives wide intervals: quote "
        "`visavoid benchmark --scale small` or `paper` for figures. The same table with "
        f"pictures: `{s.get('report')}`.",
        "",
        rows_markdown(s.get("rows", [])),
        "",
        "## 1. Scripted drive, recorded and read back",
        "",
        f"- world `{s['world']}` (seed {s['seed']}): {s['steps']} steps, {s['distance_m']} m, "
        f"{s['collisions']} collision(s), {s['steps_per_s']} steps/s "
        "(physics, renders, laser, driver, recording)",
        f"- dataset: `{s['dataset']}`; picture: `{s['picture']}`",
        "",
        "## 2. Optical-flow samples (VFF laser expert in `office`)",
        "",
    ]
    flow = s["flow"]
    for part in ("train", "test"):
        f = flow[part]
        lines.append(
            f"- {part}: {f['usable_mirrored']} usable samples (mirrored included) from "
            f"{f['recorded']} recorded in {f['episodes']} episodes "
            f"({f['collided_episodes']} with a collision): `{f['path']}`"
        )
    lines += [
        f"- {flow['backend']} flow, collected in {flow['seconds']} s; counts in "
        f"`{flow['path']}/collect.json`",
        "",
    ]
    lines += [
        "## 3. Networks (1536-8-31 tanh, RPROP)",
        "",
        "Within ±5 °/s of the expert's heading (the paper: 71.5 % train, 79.6 % test).",
        "",
        "| model | train samples | test samples | epochs (best) | train ±5 °/s | "
        "test ±5 °/s | recovery accuracy train / test | s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, m in s["models"].items():
        if "error" in m:
            lines.append(f"| {name} | not trained: {m['error']} | | | | | | |")
            continue
        rec = (
            f"{_pct(m['train_recovery_accuracy'])} / {_pct(m['test_recovery_accuracy'])}"
            if "train_recovery_accuracy" in m
            else "-"
        )
        lines.append(
            f"| {name} | {m['train_samples']} | {m['test_samples']} | {m['epochs']} "
            f"({m['best_epoch']}) | {_pct(m['train_within_5'])} | {_pct(m['test_within_5'])} | "
            f"{rec} | {m['seconds']} |"
        )
    lines.append("")
    for name, m in s["models"].items():
        if "model" in m:
            files = ", ".join(f"`{f}`" for f in m["figures"])
            lines.append(
                f"- {name}: `{m['model']}.json` / `.npz` / `.flow.json` / `.report.json`; {files}"
            )
    lines += ["", "## 4. Closed-loop trials", ""]
    for world, t in s["trials"].items():
        unseen = " (unseen)" if world == "lab" else " (layouts not collected in)"
        lines += [
            f"`{world}`{unseen}, test world seeds from {t['world_seed']}, {t['trials']} "
            f"trial(s) of {t['seconds']:g} s per policy, the same starts for every policy "
            "(success: collision-free and at least half the VFF expert's distance from the "
            "same start):",
            "",
            "| policy | trials | success [95 %] | collision-free | mean time to collision s | "
            "distance m | median min. clearance m | switch rate Hz | step ms | steps per mode |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for name, row in t["summary"].items():
            ttc = row["mean_time_to_collision_s"]
            modes = ", ".join(f"{m} {_pct(v)}" for m, v in t["modes"].get(name, {}).items())
            success = format_rate(row["success"]) if row.get("success") else "-"
            lines.append(
                f"| {name} | {row['trials']} | {success} | {_pct(row['collision_free'])} | "
                f"{'-' if ttc is None else ttc} | {row['mean_distance_m']} | "
                f"{row['median_min_clearance_m']} | {row['switch_rate_hz']} | {row['step_ms']} | "
                f"{modes or '-'} |"
            )
        maps = ", ".join(f"`{m}`" for m in t["maps"])
        lines += ["", f"Numbers: `{t['results']}`; path maps: {maps}", ""]
    a = s["analysis"]
    table1 = ", ".join(f"{k} {v}" for k, v in a["table1"].items())
    lines += [
        "## 5. Weights analysis of `nnoa` (the paper's Section 7)",
        "",
        f"- Table 1 classes: {table1} (paper: forward 2, strong left/right 2, weak "
        "left/right 3, scattered 1)",
        f"- direction / magnitude weight size: {a['direction_to_magnitude_weight_ratio']} "
        "(paper: about 0.5)",
        f"- figures in `{a['path']}`: "
        + ", ".join(f"`{Path(f).name}`" for f in a["figures"])
        + ", and `neurons.json`",
        "",
    ]
    v = s["video"]
    outcome = f"collided at {v['time_to_collision_s']} s" if v["collided"] else "no collision"
    lines += [
        "## 6. Video of a closed-loop `lab` run",
        "",
        f"- `{v['video']}`: {v['frames']} frames of {v['size_px'][0]}x{v['size_px'][1]} at "
        f"{v['fps']:g} fps ({v['video_s']} s), written in {v['wall_s']} s",
        f"- {v['policy']}, world seed {v['world_seed']}, {v['chosen']}: {outcome}"
        f", {v['steps']} steps, {v['distance_m']} m, min. clearance {v['min_clearance_m']} m, "
        "steps per mode: " + ", ".join(f"{m} {_pct(x)}" for m, x in v["modes"].items()),
        "",
        f"Numbers: `{out}/summary.json`.",
        "",
    ]
    if "mrf" in s:
        lines += _mrf_markdown(s["mrf"])
    if "cnn" in s:
        lines += _cnn_markdown(s["cnn"])
    return "\n".join(lines)


def _print_summary(s: dict) -> None:
    m = s["models"]["nnoa"]
    print("")
    print(
        f"demo: scripted drive {s['steps']} steps, {s['distance_m']} m, "
        f"{s['collisions']} collision(s), {s['steps_per_s']} steps/s -> {s['picture']}"
    )
    print(
        f"  samples: {s['flow']['train']['usable_mirrored']} train, "
        f"{s['flow']['test']['usable_mirrored']} test; nnoa within ±5 °/s: train "
        f"{_pct(m['train_within_5'])}, test {_pct(m['test_within_5'])}"
    )
    for world, t in s["trials"].items():
        row = ", ".join(
            f"{name} {round(r['collision_free'] * r['trials'])}/{r['trials']}"
            for name, r in t["summary"].items()
        )
        print(f"  {world}: collision-free {row}")
    v = s["video"]
    print(f"  video: {v['video']} ({v['frames']} frames, {v['policy']})")
    if "mrf" in s:
        avg = s["mrf"]["report"]["table"]["full MRF (bp)"]["average"]
        print(f"  region MRF: average precision {_pct(avg['precision'])}, recall "
              f"{_pct(avg['recall'])} over all test images")  # fmt: skip
        for name, t in s["mrf"]["trials"].items():
            row = ", ".join(f"{label} {_pct(r['total']['passed']['rate'])}"
                            for label, r in t["table"].items())  # fmt: skip
            print(f"  {name} trials, passed: {row}")
    if "cnn" in s:
        c = s["cnn"]
        r = c["models"]["cnn"]
        done = ", ".join(
            f"{label} {_pct(t['all']['completed'])}" for label, t in c["courses"].items()
        )
        print(f"  FumeBot CNN: {_pct(r['test_accuracy'])} on held-out drives (repeating the "
              f"previous key {_pct(r['test_accuracy_repeat_previous_key'])}); corridor tests "
              f"completed: {done}")  # fmt: skip
    met = [r for r in s["rows"] if r["met"] is not None]
    print(
        f"  benchmark rows: {sum(r['met'] for r in met)} of {len(met)} targets met at this "
        f"scale (test seeds from {s['test_seed']}); the table with pictures: {s['report']}"
    )
    print(f"  in {s['seconds']} s; every number and file: {s['summary_md']}")  # fmt: skip
