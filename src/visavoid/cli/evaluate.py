"""Run closed-loop trials of one or more policies from the same random free starts, and
write the numbers (JSON), a table, and top-down maps with every policy's path.

Example:
    visavoid evaluate --policies scripted,constant --world office --trials 10 --seconds 60
    visavoid evaluate --policies vff,vff-nofailsafe --world lab --trials 50 --out eval/lab
    visavoid evaluate --policies vff-nofailsafe,nnoa,rec=models/nnoa-rec --model models/nnoa \
        --rec.recovery_votes 3

A policy entry is a policy name, a trained model's path (it runs as its saved config,
`MODEL.policy.json`, says: `visavoid configure` writes one), or `label=` either, so one
policy can run with several models or settings side by side. Dotted flags set a policy's
options over its saved config: `--LABEL.OPTION VALUE` for one entry, `--policy.OPTION
VALUE` for all (`--policy.guard.brake_s 0.25`; `visavoid configure MODEL` lists them);
`--LABEL.config FILE` reads a file of options (a saved policy config, or a JSON object of
options), under the other dotted flags.

The `cnn` policy (and `course-operator`, the scripted expert) drives FumeBot through the
paper's course tests (`--tests`, default all), `--trials` per test on unseen world seeds:
    visavoid evaluate --policies runs/keys/pilot,keys=runs/keys/pilot,course-operator \
        --keys.guard.sweep_s 0 --trials 20

The `mrf` policy flies the aerial robot (the MRF paper's Table II): each trial hovers before
an obstacle of one of `--classes` in that class's world, takes one image, picks a manoeuvre
and flies it; `--trials` per class:
    visavoid evaluate --policy mrf --model models/mrf --classes tree,fence,pole --trials 50
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from visavoid.cli._args import (
    check_out_folder,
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
from visavoid.errors import ConfigError
from visavoid.evaluation.course_trials import COURSE_TESTS
from visavoid.sim.worlds import world_names


@dataclass
class Config:
    policies: str = opt(
        "scripted",
        "comma-separated policy names (see the policy registry), each `name` or `label=name`",
        short="--policy",
    )
    world: str = opt("office", "world to run in", choices=world_names)
    world_seed: int = world_seed_opt(
        "the first: trial i runs in world seed + i // starts_per_world"
    )
    starts_per_world: int = opt(10, "trials per world seed before moving to the next seed")
    trials: int = opt(10, "trials per policy")
    seconds: float = opt(60.0, "simulated seconds per trial")
    seed: int = seed_opt("the start poses, the sensor noise and the policies")
    robot: str | None = opt(
        None,
        "pioneer, fumebot or aerial (default: aerial for mrf, else pioneer); or "
        "tcp://HOST:PORT of a robot agent (`visavoid robot-agent`)",
    )
    remote_robot: str = opt(
        "pioneer",
        "with --robot tcp://...: the robot the agent serves",
        choices=["pioneer", "fumebot"],
    )
    classes: str = opt("tree,fence,pole", "aerial: obstacle classes faced, each in its world")
    per_class: bool = opt(
        True,
        "aerial: run only the classifier of the class faced (the paper's Table II); "
        "--no-per-class runs every class and flies only manoeuvres safe for all",
    )
    execution_noise_m: float = opt(
        0.2, "aerial: per-axis standard deviation of the flown waypoints' offsets, m"
    )
    flank: bool = opt(
        False,
        "aerial: a copy of an obstacle of the trial's class stands on the left or the right "
        "diagonal's path (trees, poles, buildings), so that a fixed first choice fails about "
        "half the time",
    )
    placement: str = opt(
        "paper",
        "aerial: where the hover stands: paper (the world's start, 2.5-7.5 m before the "
        "obstacle, facing it) or random (2-4 m from it, turned up to 20°: with --flank, the "
        "benchmark's harder protocol, where a blind choice passes about a third of trials)",
        choices=["paper", "random"],
    )
    task: str = opt(
        "",
        "the trial kind: ground (random free starts in --world), course (FumeBot's course "
        "tests), hover (the aerial robot before one obstacle: Table II), sequence (the aerial "
        "sequence course of Figure 8: a fence line, then a pole, to a goal 25 m on, --trials "
        "course seeds, beside the true labels' choice and always-forward); default: the "
        "policies' own (course for cnn, hover for mrf, ground for the rest; course with "
        "--tests)",
        choices=["", "ground", "course", "hover", "sequence"],
    )
    tests: str = opt(
        "",
        "FumeBot course tests, comma-separated, or `all` (the default for the cnn policy): "
        + ", ".join(t.name for t in COURSE_TESTS)
        + "; `course-operator` (the scripted expert) may run beside cnn",
    )
    model: Path | None = opt(None, "model for the learned policies named without one")
    overrides: dict = opt(
        {},
        "set a policy option over its saved config (LABEL: one entry of --policies; policy: "
        "every entry)",
        dotted=("LABEL", "policy"),
    )
    reference: bool = opt(
        True,
        "ground: also drive the VFF laser expert from every start and score success "
        "(collision-free and at least half its distance: standing still never succeeds); "
        "--no-reference skips it",
    )
    workers: int = workers_opt()
    ray: str | None = ray_opt()
    maps: int = opt(3, "how many starts get a map with every policy's path")
    out: Path = opt(Path("visavoid-eval"), "folder for results.json and the maps")
    progress: bool = progress_opt()


def build_specs(cfg: Config) -> list:
    """The trials: for every policy the same worlds, starts and seeds."""
    from visavoid.evaluation.trials import TrialSpec, random_starts
    from visavoid.policies import is_learned, make_policy, policy_names
    from visavoid.robot.specs import robot_config

    robot = cfg.robot or "pioneer"
    if robot == "aerial":
        raise ConfigError(
            "The aerial robot flies the mrf policy only (`--policy mrf`); ground policies "
            "drive pioneer or fumebot."
        )
    policy_of = _entries(cfg)
    if not policy_of:
        raise ConfigError("--policies is empty; name at least one policy.")
    for name in policy_of.values():
        if name not in policy_names():
            make_policy(name, robot_config(robot))  # raises the did-you-mean error
    per_label = _label_options(cfg, policy_of)
    for name in ("trials", "starts_per_world", "workers"):
        if getattr(cfg, name) < 1:
            raise ConfigError(
                f"--{name.replace('_', '-')} must be at least 1. Got {getattr(cfg, name)}."
            )
    options = {}
    for label, name in policy_of.items():
        options[label] = dict(per_label.get(label, {}))
        if is_learned(name):
            if cfg.model is not None:
                options[label].setdefault("model", str(cfg.model))
            if "model" not in options[label]:
                raise ConfigError(f"{label} needs a trained model: pass --model PATH.")
        # a missing or bad model, or a bad option, stops here, before any trial runs
        make_policy(name, robot_config(robot), **options[label])
    per_world = cfg.starts_per_world
    starts: dict[int, list] = {}
    specs = []
    for i in range(cfg.trials):
        w_seed = cfg.world_seed + i // per_world
        if w_seed not in starts:
            starts[w_seed] = random_starts(
                cfg.world, per_world, seed=cfg.seed + w_seed, world_seed=w_seed
            )
        for label, name in policy_of.items():
            specs.append(
                TrialSpec(
                    policy=name,
                    world=cfg.world,
                    world_seed=w_seed,
                    start=starts[w_seed][i % per_world],
                    duration_s=cfg.seconds,
                    seed=cfg.seed + i,
                    robot=robot,
                    policy_options=options[label],
                    label=label,
                )
            )
    return specs


def _write_results(cfg: Config, **parts) -> None:
    """`OUT/results.json`: the command's config (as text), what each label ran (its policy,
    options and, for a typed config, the whole config it ran with), and `parts`."""
    cfg.out.mkdir(parents=True, exist_ok=True)
    record = {
        "config": {k: str(v) for k, v in vars(cfg).items()},
        "policies": _policy_records(cfg),
        **parts,
    }
    (cfg.out / "results.json").write_text(json.dumps(record, indent=1) + "\n")


def _resolved(cfg: Config) -> dict[str, tuple[str, dict]]:
    """The entries of `--policies`: label -> (policy name, options), an entry that is a
    model's path driven by the policy its files name, with the dotted flags of that label
    (and of `policy`, for every label) as its options.

    Raises:
        ConfigError: a label twice, a dotted flag for no label, or a dotted path for a
            policy that takes plain options.
        UnknownNameError: a policy that does not exist.
    """
    key = (cfg.policies, tuple(sorted(cfg.overrides.items())))
    cached = getattr(cfg, "_resolved", None)  # read the model and option files once a run
    if cached is not None and cached[0] == key:
        return cached[1]
    out = _resolve(cfg)
    cfg._resolved = (key, out)
    return out


def _resolve(cfg: Config) -> dict[str, tuple[str, dict]]:
    from visavoid.core.config import parse_value
    from visavoid.policies import config_class, model_policy, policy_names

    out: dict[str, tuple[str, dict]] = {}
    for entry in (e.strip() for e in cfg.policies.split(",")):
        if not entry:
            continue
        label, _, target = entry.rpartition("=")
        target = target.strip()
        options = {}
        if target in policy_names() or target in _TRIAL_ONLY:
            name = target
        elif "/" in target or Path(target + ".json").is_file() or Path(target).suffix == ".json":
            name = model_policy(target)
            options["model"] = target
            label = label or Path(target).with_suffix("").name
        else:
            from visavoid._validation import did_you_mean

            raise did_you_mean("Policy", target, [*policy_names(), *_TRIAL_ONLY])
        label = (label or name).strip()
        if label in out:
            raise ConfigError(f"--policies names {label!r} twice; give one a label=name entry.")
        out[label] = (name, options)
    from visavoid.core.config import read_options_file

    files_first = sorted(cfg.overrides.items(), key=lambda kv: kv[0].partition(".")[2] != "config")
    for flag, text in files_first:
        prefix, _, path = flag.partition(".")
        if prefix != "policy" and prefix not in out:
            raise ConfigError(
                f"--{flag}: {prefix!r} is no entry of --policies (labels: {', '.join(out)}); "
                f"use --LABEL.OPTION for one entry or --policy.OPTION for all."
            )
        for label, (name, options) in out.items():
            if prefix not in ("policy", label):
                continue
            if "." in path and (name in _TRIAL_ONLY or config_class(name) is None):
                raise ConfigError(
                    f"--{flag}: the {name} policy takes plain options (--{prefix}.OPTION "
                    f"VALUE), not dotted groups."
                )
            if path == "config":  # a file of options, under the dotted flags
                options.update(read_options_file(text, name))
            else:
                options[path] = parse_value(text)
    return out


def _policy_records(cfg: Config) -> dict[str, dict]:
    """label -> {"policy", "options", "config"} (config: the typed config the policy ran
    with, its saved one with the options on top; None for the experts' plain options)."""
    from visavoid.core.config import to_dict
    from visavoid.policies import config_class, policy_config

    out = {}
    for label, (name, options) in _resolved(cfg).items():
        options = dict(options)
        if name not in _TRIAL_ONLY and cfg.model is not None:
            options.setdefault("model", str(cfg.model))
        typed = name not in _TRIAL_ONLY and config_class(name) is not None
        model = options.pop("model", None)
        config = to_dict(policy_config(name, model, options)) if typed else None
        out[label] = {"policy": name, "model": model, "options": options, "config": config}
    return out


def _label_options(cfg: Config, labels) -> dict[str, dict]:
    """label -> the options of its policy (its model path and the dotted flags)."""
    return {label: dict(options) for label, (_, options) in _resolved(cfg).items()}


def _entries(cfg: Config) -> dict[str, str]:
    """label -> the policy each entry of `--policies` runs."""
    return {label: name for label, (name, _) in _resolved(cfg).items()}


#: the course tests' scripted expert, built by the course runner itself
_COURSE_EXPERT = "course-operator"
#: policies that only one trial kind's runner builds (no registry entry), with that kind:
#: the course operator, and the hover trials' baselines (`visavoid.mrf.baselines`: never
#: looks, a random manoeuvre, the true labels' choice)
_TRIAL_ONLY = {_COURSE_EXPERT: ("course",), "blind": ("hover",), "random": ("hover",),
               "truth": ("hover",)}  # fmt: skip


def trial_task(cfg: Config) -> str:
    """The trial kind to run: `--task`, else the one the policies share (the first entry's
    own first: course for cnn, hover for mrf, ground for the rest; course with `--tests`).

    Raises:
        ConfigError: a policy that does not drive that task, or policies with none in common.
    """
    from visavoid.policies import policy_tasks

    entries = _entries(cfg)
    if not entries:
        raise ConfigError("--policies is empty; name at least one policy.")
    tasks = {
        label: _TRIAL_ONLY[name] if name in _TRIAL_ONLY else policy_tasks(name)
        for label, name in entries.items()
    }
    wanted = cfg.task or ("course" if cfg.tests else "")
    if wanted:
        bad = [f"{label} ({'/'.join(t)})" for label, t in tasks.items() if wanted not in t]
        if bad:
            raise ConfigError(
                f"--task {wanted}: not a trial kind of {', '.join(bad)}; run those in another "
                f"evaluation."
            )
        return wanted
    first = next(iter(tasks.values()))
    for task in first:
        if all(task in t for t in tasks.values()):
            return task
    raise ConfigError(
        "--policies mixes policies of different trial kinds: "
        + ", ".join(f"{label} ({'/'.join(t)})" for label, t in tasks.items())
        + "; run them in separate evaluations."
    )


def run(cfg: Config) -> dict:
    """`_run_command` on the executor `--ray` names (this machine's processes by default)."""
    with parallel(cfg):
        return _run_command(cfg)


def _run_command(cfg: Config) -> dict:
    """Run the trials of `trial_task(cfg)`; write `results.json` and maps; print and return
    the summary table."""
    from visavoid.evaluation.plots import save_paths
    from visavoid.evaluation.protocol import format_rate
    from visavoid.evaluation.trials import run_trials, summarize
    from visavoid.sim.worlds import make_world

    check_seconds("--seconds", cfg.seconds, "per trial")
    check_workers(cfg.workers, ray=cfg.ray)
    check_out_folder(cfg.out)
    if (cfg.robot or "").startswith("tcp://"):
        return run_remote(cfg)
    task = trial_task(cfg)
    if task == "course":
        return run_courses(cfg)
    if task in ("hover", "sequence"):
        cfg.robot = cfg.robot or "aerial"
        return run_sequence(cfg) if task == "sequence" else run_aerial(cfg)
    cfg.robot = cfg.robot or "pioneer"
    if cfg.robot not in ("pioneer", "fumebot"):
        raise ConfigError(
            f"--robot {cfg.robot!r}: ground trials drive pioneer or fumebot (the aerial robot "
            "flies --task hover or sequence), or give a robot agent's address tcp://HOST:PORT."
        )
    specs = build_specs(cfg)
    _warn_reserved({s.world_seed for s in specs})
    results = run_trials(specs, workers=cfg.workers, progress=cfg.progress, reference=cfg.reference)
    table = summarize(results)
    _write_results(cfg, summary=table, trials=[r.summary() for r in results])
    n_policies = len(table)
    for k in range(min(cfg.maps, cfg.trials)):
        group = results[k * n_policies : (k + 1) * n_policies]
        spec = group[0].spec
        world = make_world(spec.world, spec.world_seed)
        save_paths(
            cfg.out / f"paths_{k:02d}.png",
            world,
            {r.spec.name: r.path for r in group},
            collisions={r.spec.name: r.collided for r in group},
            title=f"{spec.world} (seed {spec.world_seed}), trial {k}: "
            + ", ".join(f"{r.spec.name} {'hit' if r.collided else 'clear'}" for r in group),
        )
    header = (
        f"{'policy':<18} {'trials':>6} {'success':>22} {'collision-free':>14} {'distance m':>10} "
        f"{'area m2':>7} {'clearance m':>11} {'step ms':>8}  modes"
    )
    print(f"{cfg.world}, {cfg.trials} trials of {cfg.seconds:g} s")
    if cfg.reference:
        ref = next(iter(table.values()))["mean_reference_distance_m"]
        print(
            f"success: collision-free and at least half the VFF expert's distance from the "
            f"same start (its mean {ref:.2f} m); 95 % intervals"
        )
    print(header)
    for name, row in table.items():
        success = format_rate(row["success"]) if row["success"] else "-"
        print(
            f"{name:<18} {row['trials']:>6} {success:>22} {row['collision_free']:>14.2f} "
            f"{row['mean_distance_m']:>10.2f} {row['mean_area_m2']:>7.2f} "
            f"{row['median_min_clearance_m']:>11.3f} "
            f"{row['step_ms']:>8.2f}  "
            + ", ".join(f"{m} {share:.2f}" for m, share in row["modes"].items())
        )
    print(f"wrote {cfg.out / 'results.json'} and {min(cfg.maps, cfg.trials)} map(s)")
    return table


def _warn_reserved(world_seeds) -> None:
    """A warning on stderr when an evaluation runs in the benchmark's reserved test seeds."""
    import sys

    from visavoid.evaluation.protocol import reserved_warning

    warning = reserved_warning(world_seeds, "evaluate")
    if warning:
        print(f"warning: {warning}", file=sys.stderr)


def aerial_specs(cfg: Config) -> list:
    """The aerial trials: for every label the same hover starts of every class (`mrf` with
    its region model; `blind`, `random` and `truth` need none)."""
    from visavoid.evaluation.aerial_trials import CLASS_WORLDS, aerial_specs
    from visavoid.policies import make_policy
    from visavoid.robot.specs import AerialConfig

    entries = _entries(cfg)
    if not entries:
        raise ConfigError("--policies is empty; name at least one policy.")
    hover = ("mrf", "blind", "random", "truth")
    others = sorted({name for name in entries.values() if name not in hover})
    if others or cfg.robot != "aerial":
        raise ConfigError(
            f"The aerial robot flies the mrf policy (and its baselines blind, random and "
            f"truth) only, and they fly the aerial robot; got policies "
            f"{others or sorted(set(entries.values()))} with --robot {cfg.robot}. Run ground "
            "policies and mrf in separate evaluations."
        )
    classes = [c.strip() for c in cfg.classes.split(",") if c.strip()]
    bad = [c for c in classes if c not in CLASS_WORLDS]
    if bad or not classes:
        raise ConfigError(
            f"--classes takes classes of {sorted(CLASS_WORLDS)}; got {cfg.classes!r}."
        )
    per_label = _label_options(cfg, entries)
    if cfg.trials < 1 or cfg.workers < 1:
        raise ConfigError("--trials and --workers must be at least 1.")
    specs = []
    for label, name in entries.items():
        options = dict(per_label.get(label, {}))
        model = options.pop("model", None) or (None if cfg.model is None else str(cfg.model))
        if name == "mrf":
            if model is None:
                raise ConfigError(f"{label} needs a trained region model: pass --model PATH.")
            # a missing model or a bad option stops here, not in every trial
            make_policy("mrf", AerialConfig(), model=model, **{"classes": classes, **options})
        specs += aerial_specs(
            classes,
            model or "",
            cfg.trials,
            world_seed=cfg.world_seed,
            seed=cfg.seed,
            per_class=cfg.per_class,
            execution_noise_m=cfg.execution_noise_m,
            flank=cfg.flank,
            placement=cfg.placement,
            policy=name,
            policy_options=options,
            label=label,
        )
    return specs


def course_specs(cfg: Config) -> list:
    """The course trials: for every label the same tests, world seeds (1000 + world_seed +
    trial, never a training seed) and starts."""
    from visavoid.evaluation.course_trials import CourseTrialSpec
    from visavoid.policies import is_learned, make_policy, policy_names
    from visavoid.robot.specs import robot_config
    from visavoid.tasks.course import course_tests

    entries = _entries(cfg)
    if not entries:
        raise ConfigError("--policies is empty; name at least one policy.")
    if cfg.robot not in (None, "fumebot"):
        raise ConfigError(f"The course tests drive the fumebot robot, not --robot {cfg.robot}.")
    tests = course_tests(cfg.tests or "all")  # unknown names: the did-you-mean error
    for name in ("trials", "workers"):
        if getattr(cfg, name) < 1:
            raise ConfigError(f"--{name} must be at least 1. Got {getattr(cfg, name)}.")
    per_label = _label_options(cfg, entries)
    options = {}
    for label, name in entries.items():
        if name != "course-operator" and name not in policy_names():
            make_policy(name, robot_config("fumebot"))  # raises the did-you-mean error
        options[label] = dict(per_label.get(label, {}))
        if name != "course-operator" and is_learned(name):
            if cfg.model is not None:
                options[label].setdefault("model", str(cfg.model))
            if "model" not in options[label]:
                raise ConfigError(f"{label} needs a trained model: pass --model PATH.")
        if name != "course-operator":
            # a missing or bad model, or a bad option, stops here, before any trial runs
            make_policy(name, robot_config("fumebot"), **options[label])
    specs = []
    for test in tests:
        for i in range(cfg.trials):
            for label, name in entries.items():
                specs.append(
                    CourseTrialSpec(
                        policy=name,
                        test=test,
                        world_seed=1000 + cfg.world_seed + i,
                        seed=cfg.seed + i,
                        seconds=cfg.seconds,
                        policy_options=options[label],
                        label=label,
                    )
                )
    return specs


def run_courses(cfg: Config) -> dict:
    """The FumeBot course tests: a table per policy and test, and a path map per test."""
    from visavoid.evaluation.course_trials import (
        run_course_trials,
        save_course_paths,
        save_course_summary,
        summarize_courses,
    )

    specs = course_specs(cfg)
    _warn_reserved({s.world_seed for s in specs})
    results = run_course_trials(specs, workers=cfg.workers, progress=cfg.progress)
    table = summarize_courses(results)
    _write_results(cfg, courses=table, trials=[r.summary() for r in results])
    tests = list(dict.fromkeys(r.spec.test for r in results))
    maps = []
    for test in tests[: max(cfg.maps, 0) * 5]:
        first_seed = min(r.spec.world_seed for r in results if r.spec.test == test)
        group = [r for r in results if r.spec.test == test and r.spec.world_seed == first_seed]
        maps.append(save_course_paths(cfg.out / f"paths_{test}.png", group))
    summary = save_course_summary(cfg.out / "pilots.png", table, results)
    markdown = courses_markdown(table)
    (cfg.out / "courses.md").write_text(markdown + "\n")
    print(markdown)
    print(
        f"wrote {cfg.out / 'results.json'}, {cfg.out / 'courses.md'}, {summary} and "
        f"{len(maps)} map(s)"
    )
    return table


def courses_markdown(table: dict) -> str:
    """Completed share / collisions (out of view) / key switches per s (and the share of
    frames a brake stopped the robot, where there were any), per test and policy."""
    policies = list(table)
    tests = [t for t in dict.fromkeys(t for p in policies for t in table[p]) if t != "all"]
    tests.append("all")
    head = "| test | " + " | ".join(policies) + " |"
    rule = "|---|" + "---|" * len(policies)
    rows = []
    for t in tests:
        cells = []
        for p in policies:
            r = table[p].get(t)
            cells.append(
                ""
                if r is None
                else f"{r['completed']:.0%} done, {r['collisions']} hit "
                f"({r['unseen_collisions']} unseen{_unseen_for(r)}), {r['switch_rate_hz']:.2f}/s"
                + (f", stopped {r['stopped_share']:.0%}" if r.get("stopped_share") else "")
            )
        rows.append(f"| {t} | " + " | ".join(cells) + " |")
    return "\n".join([head, rule, *rows])


def _unseen_for(row: dict) -> str:
    """ ", out of view for 1.2 s" (the median) where a row has out-of-view hits."""
    median = row.get("unseen_for_median_s")
    return "" if median is None else f", out of view {median:.1f} s"


def run_aerial(cfg: Config) -> dict:
    """Aerial trials of the mrf policy: Table II (JSON, markdown) and a sheet of trials."""
    from visavoid.evaluation.aerial_trials import (
        run_aerial_trial,
        run_aerial_trials,
        save_trial_sheet,
        table_two,
        table_two_markdown,
    )

    specs = aerial_specs(cfg)
    _warn_reserved({s.world_seed for s in specs})
    results = run_aerial_trials(specs, workers=cfg.workers, progress=cfg.progress)
    table = table_two(results)
    _write_results(cfg, table_two=table, trials=[r.summary() for r in results])
    markdown = table_two_markdown(table)
    (cfg.out / "table_two.md").write_text(markdown + "\n")
    # the sheet: the first failures, then the first trials of each class, up to 12
    mapped = [r for r in results if r.spec.policy == "mrf"]  # the baselines draw no map
    sheet = [r for r in mapped if not r.success][:6]
    for klass in dict.fromkeys(r.spec.klass for r in mapped):
        sheet += [r for r in mapped if r.spec.klass == klass and r not in sheet][:2]
    sheet = sheet[: max(cfg.maps, 0) * 4]
    if sheet:
        shots = [run_aerial_trial(r.spec, keep_image=True) for r in sheet]
        save_trial_sheet(cfg.out / "trials.png", shots)
    n = len(specs) // max(len(table), 1)
    print(f"aerial trials: {n} per policy over {cfg.classes}")
    print(markdown)
    print(f"wrote {cfg.out / 'results.json'}, {cfg.out / 'table_two.md'}"
          + (f" and {cfg.out / 'trials.png'}" if sheet else ""))  # fmt: skip
    return table


def run_sequence(cfg: Config) -> dict:
    """The sequence course (Figure 8) for every mrf label, with the two references."""
    from visavoid.evaluation.aerial_sequence import (
        SEQUENCE_CLASSES,
        ForwardPolicy,
        TruthPolicy,
        run_sequences,
        save_sequence_map,
        sequence_markdown,
        sequence_table,
    )
    from visavoid.mrf.policy import MRFPolicy
    from visavoid.policies import make_policy
    from visavoid.robot.specs import AerialConfig

    entries = _entries(cfg)
    if set(entries.values()) != {"mrf"}:
        raise ConfigError(
            f"--sequence flies the mrf policy only; got {sorted(set(entries.values()))}."
        )
    if cfg.trials < 1:
        raise ConfigError("--trials (course seeds) must be at least 1.")
    per_label = _label_options(cfg, entries)
    factories = {}
    for label in entries:
        options = {"classes": list(SEQUENCE_CLASSES)} | dict(per_label.get(label, {}))
        model = options.pop("model", None) or (None if cfg.model is None else str(cfg.model))
        if model is None:
            raise ConfigError(f"{label} needs a trained region model: pass --model PATH.")
        make_policy("mrf", AerialConfig(), model=model, **options)  # bad options fail here
        factories[label] = lambda m=model, o=options: MRFPolicy(AerialConfig(), m, **o)
    factories |= {"truth": TruthPolicy, "forward": ForwardPolicy}
    seeds = range(cfg.world_seed, cfg.world_seed + cfg.trials)
    results = run_sequences(factories, seeds, execution_noise_m=cfg.execution_noise_m,
                            seed=cfg.seed, progress=cfg.progress)  # fmt: skip
    table = sequence_table(results)
    _write_results(cfg, sequence=table, flights=[r.summary() for r in results])
    markdown = sequence_markdown(table)
    (cfg.out / "sequence.md").write_text(markdown + "\n")
    figure = save_sequence_map(cfg.out / "sequence.png",
                               [r for r in results if r.world_seed == cfg.world_seed])  # fmt: skip
    print(f"sequence flights: {cfg.trials} courses per policy (fence, then pole)")
    print(markdown)
    print(f"wrote {cfg.out / 'results.json'}, {cfg.out / 'sequence.md'} and {figure}")
    return table


def run_remote(cfg: Config) -> dict:
    """Each policy drives the robot agent at `--robot` for `--seconds`, one after the other
    from wherever the robot stands (a real robot cannot be reset); `results.json` and a
    table. The path and collisions come from the agent's truth readings when it has them
    (the sim backend), else distance from odometry."""
    from visavoid.cli.robot_agent import read_token
    from visavoid.core.config import is_config, to_dict
    from visavoid.policies import is_learned, make_policy
    from visavoid.robot.remote import RemoteRobot
    from visavoid.robot.specs import robot_config
    from visavoid.runtime import rollout
    from visavoid.tasks import TimedDrive

    entries = _entries(cfg)
    if not entries:
        raise ConfigError("--policies is empty; name at least one policy.")
    per_label = _label_options(cfg, entries)
    config = robot_config(cfg.remote_robot)
    token = read_token(None)
    policies = {}  # all built first: a bad model or option stops before the robot moves
    for label, name in entries.items():
        options = dict(per_label.get(label, {}))
        if is_learned(name) and cfg.model is not None:
            options.setdefault("model", str(cfg.model))
        policies[label] = make_policy(name, config, **options)
    rows = {}
    for label, name in entries.items():
        policy = policies[label]
        policy_config = getattr(policy, "config", None)  # what it runs with
        policy.reset(cfg.seed)
        n = max(1, round(cfg.seconds / config.control_period_s))
        task = TimedDrive(n, period_s=config.control_period_s)
        with RemoteRobot(cfg.robot, config, token=token) as robot:
            drive = rollout(robot, policy, task)
        poses, distance, collided = drive["path"], drive["distance_m"], drive["collided"]
        rows[label] = {
            "policy": name,
            "config": to_dict(policy.config) if is_config(policy_config) else None,
            "steps": n,
            "distance_m": round(distance, 3),
            "collided": collided,
            "median_step_ms": round(drive["median_step_ms"], 2),
            "path": poses,
        }
        hit = "unknown" if not poses else collided
        ms = rows[label]["median_step_ms"]
        print(f"{label:<18} {n} steps, {distance:.2f} m, collision: {hit}, step {ms} ms")
        _write_results(cfg, remote=rows)  # after each policy: a later failure keeps these
    print(f"wrote {cfg.out / 'results.json'}")
    return rows
