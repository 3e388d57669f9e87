"""Run the whole protocol for the three systems and write `results.json` and one `report.html`:
collect and train on development seeds (every choice on validation), then test once on the
reserved test seeds, with the trivial and classical baselines in the same run.

Per system (`--systems`, default all three):
- **flow**: optical-flow samples with the VFF expert in `office`, the faithful and the
  recovery NNOA, then ground trials in `office` (layouts never collected in) and the unseen
  `lab` beside standstill, spin in place, constant forward, the flow-balance controller and
  the VFF expert. A trial succeeds when collision-free and the robot drove at least half the
  distance the VFF expert drives from the same start: standing still never succeeds.
- **mrf**: labelled renders, the region model (Table I over all test images, beside
  local-only and chance), and aerial trials on the paper's protocol and the harder one
  (randomised placement and a flanking obstacle) beside blind, random and the true labels'
  choice. A trial succeeds when the manoeuvre flew clear and ended past the obstacle.
- **fumebot**: the course operator's key drives, the small CNN (held-out accuracy beside
  always W and pressing the previous key again), then course tests beside the operator and
  always W. A trial succeeds when the goal is reached without contact in time.

`--scale smoke` runs in a few minutes (a check that the protocol runs, not a figure);
`small` in under half an hour on two cores; `paper` at the papers' scale (hours). Test world
seeds start at `--test-seed` (default the reserved range, 90,000): any other first seed runs
the same protocol on layouts nobody has seen.

Example:
    visavoid benchmark --scale smoke --out /tmp/bench
    visavoid benchmark --scale small --test-seed 91000 --out bench-91000
    visavoid benchmark --scale small --systems fumebot --pilot runs/pilot/pilot --out bench-pilot
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

from visavoid.cli._args import (
    check_workers,
    opt,
    parallel,
    progress_opt,
    ray_opt,
    seed_opt,
    workers_opt,
)
from visavoid.errors import ConfigError, OutputExistsError
from visavoid.evaluation.benchmark import (
    RECOVERY_OPTIONS,
    TestRun,
    aerial_test,
    cnn_rows,
    course_test,
    ground_test,
    nnoa_rows,
    real_test,
    save_table_one,
    table_one_rows,
)
from visavoid.evaluation.protocol import TEST_SEEDS, VALIDATION_SEEDS
from visavoid.evaluation.report import rows_markdown, write_report


@dataclass(frozen=True)
class Scale:
    """The sizes of one benchmark scale (per system)."""

    flow_train_samples: int
    flow_test_samples: int
    collect_seconds: float
    max_epochs: int
    ground_trials: int  # per policy and world
    ground_seconds: float
    mrf_images: int
    aerial_trials: int  # per class and protocol
    cnn_episodes: int
    cnn_epochs: int
    cnn_seconds: float
    course_trials: int  # per course test
    course_tests: str
    flow_rounds: int = 0  # aggregation rounds: the network drives, the expert labels
    flow_round_samples: int = 0  # usable samples collected in each round


SCALES = {
    "smoke": Scale(250, 80, 20.0, 30, 2, 6.0, 16, 1, 5, 1, 6.0, 1,
                   "corridor-a,corridor-b,corridor-c"),
    "small": Scale(6000, 1500, 60.0, 500, 10, 60.0, 120, 10, 12, 8, 60.0, 4,
                   "corridor-a,corridor-b,corridor-c"),
    "paper": Scale(90000, 17000, 60.0, 500, 50, 60.0, 600, 50, 60, 15, 60.0, 20, "all",
                   flow_rounds=3, flow_round_samples=20000),
}  # fmt: skip
#: every system's stage, in the order they run
SYSTEM_NAMES = ("flow", "mrf", "fumebot")
#: where `--real auto` looks for the real data sets (the project's shared data)
DEFAULT_REAL = Path("../shared/data")


@dataclass
class Config:
    scale: str = opt("smoke", "how big: smoke (minutes), small (< 30 min), paper (hours)",
                     choices=list(SCALES))  # fmt: skip
    systems: str = opt("flow,mrf,fumebot", "the systems to run, comma-separated")
    test_seed: int = opt(
        TEST_SEEDS.start,
        f"the first test world seed (reserved: {TEST_SEEDS.start}-{TEST_SEEDS.stop - 1}); "
        "any other runs the same protocol on other unseen layouts",
    )
    seed: int = seed_opt("the collection, the training, the starts and the sensor noise")
    workers: int = workers_opt()
    ray: str | None = ray_opt()
    out: Path = opt(Path("visavoid-benchmark"), "folder for results.json, report.html, data")
    real: str = opt(
        "auto",
        "folder holding real data sets (jetbot-blocked-free/, camvid-160x120/val/) for the "
        "real-images section, where the simulator-trained CNN and region model score real "
        f"photos; auto: {DEFAULT_REAL} when it exists; an empty string skips the section",
    )
    pilot: Path | None = opt(
        None,
        "a pilot from `visavoid train-pilot` (its OUT/pilot): the fumebot stage tests it on "
        "all fifteen course tests (the scale's trials per test) beside the operator and "
        "always W, instead of training a corridor CNN of its own",
    )
    progress: bool = progress_opt()


def _systems(cfg: Config) -> list[str]:
    names = [s.strip() for s in cfg.systems.split(",") if s.strip()]
    bad = [s for s in names if s not in SYSTEM_NAMES]
    if bad or not names:
        raise ConfigError(
            f"--systems takes some of {', '.join(SYSTEM_NAMES)}, comma-separated; got "
            f"{cfg.systems!r}."
        )
    return names


def _fumebot_pilot(cfg: Config, scale: Scale, root: Path) -> dict:
    """The recipe's pilot at `cfg.pilot` on every course test, on the test seeds."""
    from visavoid.evaluation.course_trials import COURSE_TESTS

    tests = [t.name for t in COURSE_TESTS]
    done = course_test(root, {"pilot": str(cfg.pilot)}, tests=tests, trials=scale.course_trials,
                       seconds=scale.cnn_seconds, run=_run(cfg))  # fmt: skip
    report_file = Path(f"{cfg.pilot}.report.json")
    if report_file.is_file():
        done["rows"] += cnn_rows({"pilot": json.loads(report_file.read_text())})
    recipe = cfg.pilot.parent / "recipe.json"
    if recipe.is_file():
        done["recipe"] = json.loads(recipe.read_text()).get("summary")
    return {**done, "model": str(cfg.pilot)}


def _check(cfg: Config) -> list[str]:
    check_workers(cfg.workers, ray=cfg.ray)
    if cfg.pilot is not None:
        from visavoid.core.checkpoint import checkpoint_paths

        missing = [str(p) for p in checkpoint_paths(cfg.pilot) if not p.is_file()]
        if missing:
            raise ConfigError(
                f"--pilot {cfg.pilot}: no model there ({', '.join(missing)} missing); give "
                f"the OUT/pilot of `visavoid train-pilot --out OUT`."
            )
    systems = _systems(cfg)
    if cfg.test_seed < VALIDATION_SEEDS.stop:
        raise ConfigError(
            f"--test-seed {cfg.test_seed} is a development or validation seed (below "
            f"{VALIDATION_SEEDS.stop}): test figures need layouts no choice was made on; use "
            f"the reserved {TEST_SEEDS.start} or any seed from {VALIDATION_SEEDS.stop} up."
        )
    if cfg.real not in ("auto", "") and not Path(cfg.real).is_dir():
        raise ConfigError(
            f"--real {cfg.real} is not a folder: give the folder holding jetbot-blocked-free/ "
            f"and camvid-160x120/, 'auto' ({DEFAULT_REAL} when it exists) or '' to skip."
        )
    for part in ("results.json", "report.html", *systems):
        if (cfg.out / part).exists():
            raise OutputExistsError(
                f"{cfg.out / part} already exists; pass another --out or remove it."
            )
    return systems


def command_line(cfg: Config) -> str:
    """The command that reproduces this run."""
    return (
        f"visavoid benchmark --scale {cfg.scale} --systems {cfg.systems} --test-seed "
        f"{cfg.test_seed} --seed {cfg.seed} --out {cfg.out}"
        + ("" if cfg.real == "auto" else f" --real '{cfg.real}'")
    )


def run(cfg: Config, scale: Scale | None = None) -> dict:
    """`_run_protocol` on the executor `--ray` names (this machine's processes by default)."""
    with parallel(cfg):
        return _run_protocol(cfg, scale)


def _run_protocol(cfg: Config, scale: Scale | None = None) -> dict:
    """Run the protocol of every system asked for; write `results.json` (after each system,
    so that a later failure keeps what finished) and `report.html`; return the results.
    `scale` replaces `cfg.scale`'s sizes (tests run a tinier one)."""
    systems = _check(cfg)
    scale = scale or SCALES[cfg.scale]
    from visavoid.runtime import executor

    t0 = time.perf_counter()
    results = {
        "scale": cfg.scale,
        "sizes": dataclasses.asdict(scale),
        "test_seed": cfg.test_seed,
        "seed": cfg.seed,
        "command": command_line(cfg),
        "executor": {**executor.describe(), "workers": cfg.workers},
        "rows": [],
        "figures": {},
        "systems": {},
        "seconds": 0.0,
    }
    cfg.out.mkdir(parents=True, exist_ok=True)
    stages = {"flow": _flow, "mrf": _mrf, "fumebot": _fumebot}
    for name in systems:
        t = time.perf_counter()
        part = stages[name](cfg, scale)
        results["rows"] += part.pop("rows")
        results["figures"][name] = part.pop("figures")
        results["systems"][name] = {**part, "seconds": round(time.perf_counter() - t, 1)}
        results["seconds"] = round(time.perf_counter() - t0, 1)
        _write(cfg, results)
    real = _real_root(cfg)
    models = {k: results["systems"][s]["model"] for k, s in (("cnn", "fumebot"), ("mrf", "mrf"))
              if s in results["systems"]}  # fmt: skip
    if real is not None and models:
        t = time.perf_counter()
        part = real_test(cfg.out / "real", models, root=real)
        results["rows"] += part.pop("rows")
        results["figures"]["real"] = part.pop("figures")
        results["systems"]["real"] = {**part, "root": str(real),
                                      "seconds": round(time.perf_counter() - t, 1)}  # fmt: skip
        results["seconds"] = round(time.perf_counter() - t0, 1)
        _write(cfg, results)
    markdown = rows_markdown(results["rows"])
    (cfg.out / "results.md").write_text(markdown + "\n")
    print(markdown)
    print(f"wrote {cfg.out / 'results.json'}, {cfg.out / 'results.md'} and "
          f"{cfg.out / 'report.html'} in {results['seconds']} s")  # fmt: skip
    return results


def _real_root(cfg: Config) -> Path | None:
    """The folder of real data sets, or None to skip the real-images section."""
    if cfg.real == "auto":
        return DEFAULT_REAL if DEFAULT_REAL.is_dir() else None
    return Path(cfg.real) if cfg.real else None


def _write(cfg: Config, results: dict) -> None:
    (cfg.out / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    write_report(results, cfg.out / "report.html")


# ---------------------------------------------------------------- the systems
def _run(cfg: Config) -> TestRun:
    return TestRun(cfg.test_seed, cfg.seed, cfg.workers, cfg.progress)


def _flow(cfg: Config, scale: Scale) -> dict:
    """Samples in `office` (development seeds), the faithful and the recovery NNOA, then
    the ground trials on test seeds with the baselines."""
    from visavoid.cli import collect, train

    root = cfg.out / "flow"
    data = root / "samples"
    collect.run(
        collect.Config(out=data, train_samples=scale.flow_train_samples,
                       test_samples=scale.flow_test_samples, seconds=scale.collect_seconds,
                       backend="dis", workers=cfg.workers, seed=cfg.seed,
                       progress=cfg.progress)
    )  # fmt: skip
    models, reports = {}, {}

    def fit(label: str, name: str, recovery: bool, extra: list[str], weight: float) -> None:
        models[label] = root / "models" / name
        more = {"extra": ",".join(extra), "extra_weight": weight} if extra else {}
        reports[label] = train.run(
            train.Config(model="nnoa", data=data, out=models[label], recovery=recovery,
                         max_epochs=scale.max_epochs, seed=cfg.seed, **more)
        )  # fmt: skip

    fit("nnoa", "nnoa", False, [], 1.0)
    fit("nnoa-recovery", "nnoa-recovery", True, [], 1.0)
    rounds: list[str] = []
    for r in range(1, scale.flow_rounds + 1):
        # the recipe's rounds (bench/nnoa_recipe.sh): the faithful network drives round 1,
        # the recovery network (three votes) the later ones; the expert labels every state
        driver = models["nnoa" if r == 1 else "nnoa-recovery"]
        options = {} if r == 1 else {f"driver.{k}": str(v) for k, v in RECOVERY_OPTIONS.items()}
        rounds.append(str(root / f"round-{r}"))
        collect.run(
            collect.Config(out=Path(rounds[-1]), train_samples=scale.flow_round_samples,
                           test_samples=0, seconds=scale.collect_seconds, backend="dis",
                           workers=cfg.workers, seed=cfg.seed + 10 + r, driver=driver,
                           driver_options=options, progress=cfg.progress)
        )  # fmt: skip
        if r == 1:  # the faithful network learns round 1, weighted 3 to 1, as in the recipe
            fit("nnoa", "nnoa-r1", False, rounds[:1], 3.0)
        fit("nnoa-recovery", f"nnoa-recovery-r{r}", True, rounds, 4.5)
    done = ground_test(root, {k: str(v) for k, v in models.items()},
                       trials=scale.ground_trials, seconds=scale.ground_seconds,
                       run=_run(cfg))  # fmt: skip
    done["rows"] += nnoa_rows(reports)
    done["trials"] = [r.summary() for rs in done.pop("results").values() for r in rs]
    return {**done, "models": {k: str(v) for k, v in models.items()}, "rounds": rounds}


def _mrf(cfg: Config, scale: Scale) -> dict:
    """Labelled renders (split by world instance), the region model with its choices made on
    validation, Table I on its test images, then the aerial trials on test seeds."""
    from visavoid.cli import train

    root = cfg.out / "mrf"
    model = root / "models" / "mrf"
    report = train.run(train.Config(model="mrf", out=model, images=scale.mrf_images,
                                    seed=cfg.seed))  # fmt: skip
    done = aerial_test(root, str(model), trials=scale.aerial_trials, run=_run(cfg))
    done["rows"] += table_one_rows(report)
    done["figures"].append(
        (
            "Table I: precision and recall per class, over all test images",
            str(save_table_one(root / "table_one.png", report)),
        )
    )
    done["figures"] += [("Figure 6: precision and recall over the 3x5 cells", f)
                        for f in report.get("figures", [])[:1]]  # fmt: skip
    return {**done, "model": str(model), "report": report}


def _fumebot(cfg: Config, scale: Scale) -> dict:
    """The operator's drives of the corridor (development seeds), the small CNN (choices on
    validation drives, accuracy on test drives), then the course tests on test seeds; with
    --pilot, that pilot on all fifteen tests instead."""
    from visavoid.cli import collect_keys, train

    root = cfg.out / "fumebot"
    if cfg.pilot is not None:
        return _fumebot_pilot(cfg, scale, root)
    data = root / "keys"
    collected = collect_keys.run(
        collect_keys.Config(out=data, courses="corridor-obstacles", episodes=scale.cnn_episodes,
                            seconds=scale.cnn_seconds, lag_frames=0, slip_rate=0.0,
                            world_seed=0, seed=cfg.seed, workers=cfg.workers,
                            progress=cfg.progress)
    )  # fmt: skip
    model = root / "models" / "cnn"
    report = train.run(
        train.Config(model="cnn", data=data, out=model, epochs=scale.cnn_epochs, seed=cfg.seed,
                     arch="small", memory="stack", stack_offsets="0,1,3", balance="none",
                     progress=cfg.progress)
    )  # fmt: skip
    from visavoid.tasks.course import course_tests

    tests = course_tests(scale.course_tests)
    done = course_test(root, {"cnn": str(model)}, tests=tests, trials=scale.course_trials,
                       seconds=scale.cnn_seconds, run=_run(cfg))  # fmt: skip
    done["rows"] += cnn_rows({"cnn": report})
    return {
        **done,
        "data": {k: collected[k] for k in ("episodes", "frames", "keys", "outcomes")},
        "model": str(model),
        "report": {k: v for k, v in report.items() if not isinstance(v, (list, dict))},
    }
