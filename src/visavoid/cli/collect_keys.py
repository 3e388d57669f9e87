"""Record key-driving data as the FumeBot paper does: a scripted operator drives the courses
with the keys W+A, W and W+D (reaction lag and slips as options) at 20 frames a second;
every frame is stored as the raw camera image, the CNN's 80x60 grayscale input and the key.

The paper's two training sets are one command each: the corridor (about 45,000 frames
before balancing) and the lab cylinder course (about 63,000).

Example:
    visavoid collect-keys --out data/keys-corridor --courses corridor-obstacles --frames 45000
    visavoid collect-keys --out data/keys-lab --courses cylinder-course:plain --frames 63000
    visavoid collect-keys --out /tmp/keys --episodes 4
    visavoid collect-keys --out data/keys-dagger --driver models/cnn --frames 20000
    visavoid collect-keys --out data/keys-real --randomize --frames 63000
    visavoid collect-keys --out data/keys-tests --tests all --episodes 4 --randomize
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from itertools import chain, count
from pathlib import Path

from visavoid.cli._args import (
    check_count,
    check_seconds,
    check_workers,
    opt,
    parallel,
    prefixed,
    progress_opt,
    ray_opt,
    reuse_failed_collection,
    seed_opt,
    workers_opt,
    world_seed_opt,
)
from visavoid.errors import ConfigError


@dataclass
class Config:
    out: Path = opt(
        Path("visavoid-keys"),
        "dataset folder to write (must not exist, or hold no finished episode: what a "
        "failed run leaves is reused)",
    )
    courses: str = opt(
        "corridor-obstacles,cylinder-course:plain",
        "courses to drive, comma-separated, NAME or NAME:VARIANT (a bare name cycles its "
        "variants); `visavoid worlds` lists them",
    )
    tests: str = opt(
        "",
        "drive the course tests instead of --courses: their worlds, variants and starts "
        "(turned to a wall, before the gate), comma-separated names or `all` (`visavoid "
        "evaluate --tests`); a pilot then trains on the situations it is tested in, on "
        "other world seeds",
    )
    episodes: int = opt(8, "episodes per course (one world seed each), or per test")
    frames: int = opt(
        0, "record until this many frames in all, adding episodes round-robin (0: --episodes)"
    )
    seconds: float = opt(60.0, "longest episode, simulated s (it ends at the goal)")
    fps: float = opt(20.0, "frames and key decisions per simulated second")
    raw_size: str = opt("160x120", "stored camera frame, WIDTHxHEIGHT px (the paper: 320x240)")
    lag_frames: int = opt(5, "operator reaction lag, frames")
    slip_rate: float = opt(0.02, "operator slips (a random key held briefly) per frame")
    smooth_aim: bool = opt(
        False,
        "the operator's aim moves continuously with the robot (blended over the four plan "
        "cells around it) instead of jumping at plan-cell edges",
    )
    randomize: bool = opt(
        False,
        "domain randomisation of every episode's course (textures, lights, decor, camera "
        "lens, exposure, colour cast, noise, blur, JPEG; drawn from its world seed), for "
        "a model meant for the real robot",
    )
    world_seed: int = world_seed_opt("the first; evaluation uses 1000 and up")
    seed: int = seed_opt("the starts and the operator's slips")
    driver: Path | None = opt(
        None,
        "a CNN model that drives while the operator only labels (dataset aggregation, DAgger: "
        "then train on both sets with `visavoid train cnn --extra`)",
    )
    driver_threshold: float = opt(0.0, "the driver's rejection threshold (0: never stops)")
    driver_options: dict = opt(
        {},
        "set an option of the driver's cnn policy over its saved config (e.g. "
        "--driver.memory.hold_s 5 --driver.guard.veto_m 0.2: a ray-memory pilot drives)",
        dotted=("driver",),
    )
    workers: int = workers_opt()
    ray: str | None = ray_opt()
    compression: str = opt("lzf", "image compression in the episode files", choices=["lzf", "none"])
    resume: bool = opt(
        False,
        "go on with a collection into --out that stopped before it finished (no "
        "collect.json): its finished episodes are kept and not driven again; give the same "
        "options as before",
    )
    progress: bool = progress_opt()


#: written when a collection starts: the options that decide which episodes it drives
RUN_FILE = "collect.run.json"
#: how the episodes are planned, kept in RUN_FILE as "plan_version" (a file without it is
#: 1): 1 cycled a course's variants within each --frames round of --workers episodes, so
#: that two workers recorded only corridor a and b (issue 29); 2 cycles them over the
#: whole collection (`plan_key_episodes`' first_episode). --episodes plans are the same
PLAN_VERSION = 2


def _plan_options(cfg: Config) -> dict[str, str]:
    """The options a resumed run must share with the stopped one (the workers too when
    --frames plans rounds of --workers episodes)."""
    skip = {"progress", "resume"} | ({"workers"} if not cfg.frames else set())
    if not cfg.randomize:  # as a run file written before the option was
        skip.add("randomize")
    if not cfg.tests:
        skip.add("tests")
    return {
        k: json.dumps(v, sort_keys=True) if isinstance(v, dict) else str(v)
        for k, v in vars(cfg).items()
        if k not in skip
    }


def _resumed_episodes(cfg: Config) -> tuple[dict[tuple, object], int]:
    """(the finished episodes of the stopped collection at `cfg.out` by their spec's key,
    the `PLAN_VERSION` it was planned with).

    Raises:
        ValueError: nothing to resume there, it already finished, or other options.
    """
    from visavoid.data import Dataset

    run_file = cfg.out / RUN_FILE
    if (cfg.out / "collect.json").exists():
        raise ConfigError(f"--resume: {cfg.out} holds a finished collection; nothing to resume.")
    if not run_file.is_file():
        raise ConfigError(
            f"--resume: {cfg.out} holds no stopped collection to go on with (no {RUN_FILE}, "
            f"which a collection writes when it starts); drop --resume or pass another --out."
        )
    before = json.loads(run_file.read_text())
    version = int(before.pop("plan_version", 1))
    now = _plan_options(cfg)
    differ = sorted(k for k in now.keys() | before.keys() if now.get(k) != before.get(k))
    if differ:
        raise ConfigError(
            f"--resume: the collection at {cfg.out} ran with other options: "
            + ", ".join(
                f"--{k.replace('_', '-')} {before.get(k)} (now {now.get(k)})" for k in differ
            )
            + "; give the same options to go on with it."
        )
    return {_episode_key(info.attrs): info for info in Dataset(cfg.out).episodes}, version


def _check_resumable(cfg: Config, done: dict, version: int, rounds: Iterator[list]) -> None:
    """Every finished episode of a stopped run must be one this run plans, or it would
    stay in the set beside the episode planned in its place. A run writes its episodes in
    plan order, so they are among the first rounds of `rounds` (`_rounds`).

    Raises:
        ValueError: a finished episode is not in the plan (a folder planned by an earlier
            `PLAN_VERSION`, whose later --frames rounds drove other variants).
    """
    planned: set[tuple] = set()
    for specs in rounds:
        planned |= {_episode_key(spec) for spec in specs}
        if len(planned) >= len(done):
            break
    foreign = [key for key in done if key not in planned]
    if not foreign:
        return
    if version < PLAN_VERSION:
        raise ConfigError(
            f"--resume: the collection at {cfg.out} was planned by an earlier visavoid, whose "
            f"--frames rounds cycled the course variants within each round of --workers "
            f"episodes (a corridor set without corridor c); {len(foreign)} of its "
            f"{len(done)} finished episodes are not in today's plan, which cycles them over "
            f"the whole collection. Start the collection again with another --out."
        )
    raise ConfigError(
        f"--resume: {len(foreign)} of the {len(done)} finished episodes at {cfg.out} are "
        f"not in this collection's plan (e.g. world, variant, world seed, start, seed "
        f"{foreign[0]}): the folder holds another collection's episodes; pass another --out."
    )


def _rounds(cfg: Config, courses: list[str], fields: dict) -> Iterator[list]:
    """The episode specs of each round: --episodes per course in one round, or with
    --frames rounds of --workers per course, without end (the caller stops at --frames).
    The variants cycle over the whole collection (`first_episode`), the world seeds run
    on from round to round; with --randomize every course is randomised."""
    from visavoid.fumebot.driving import plan_key_episodes, plan_test_episodes

    per = max(1, cfg.workers) if cfg.frames else cfg.episodes
    plan = plan_test_episodes if cfg.tests else plan_key_episodes
    for round_no in count() if cfg.frames else (0,):
        specs = plan(
            courses,
            per,
            world_seed=cfg.world_seed + round_no * per,
            seed=cfg.seed + round_no,
            first_episode=round_no * per,
            **fields,
        )
        if cfg.randomize:
            looks = {"randomize": True}
            specs = [replace(s, world_options={**s.world_options, **looks}) for s in specs]
        yield specs


def _courses(cfg: Config) -> list[str]:
    """The courses to drive, or with --tests the course test names (checked)."""
    if cfg.tests:
        from visavoid.tasks.course import course_tests

        return course_tests(cfg.tests)
    courses = [c.strip() for c in cfg.courses.split(",") if c.strip()]
    if not courses:
        raise ConfigError("--courses names no course; e.g. --courses gate:standing")
    return courses


def _episode_key(attrs) -> tuple:
    """What identifies a planned episode (a `KeyEpisodeSpec`, or a stored episode's attrs)."""
    if not isinstance(attrs, dict):
        spec = attrs
        variant = str(spec.world_options.get("variant", ""))
        return spec.world, variant, spec.world_seed, spec.start, spec.seed
    return tuple(attrs.get(k) for k in ("world", "variant", "world_seed", "start", "seed"))


def _driver_options(cfg: Config) -> dict:
    """The `--driver.OPTION VALUE` flags as the driver policy's options."""
    options = prefixed(cfg.driver_options, "driver", None if cfg.driver else "")
    if "threshold" in options:
        raise ConfigError("--driver.threshold: the threshold is --driver-threshold; use that.")
    return options


def _stored(rec, done: dict, specs) -> Iterator[tuple]:
    """(spec, frames) of the episodes a stopped run finished, read back for the summary."""
    from visavoid.data import Dataset

    ds = Dataset(rec.root)
    for spec in specs:
        with ds.episode(done[_episode_key(spec)].index) as ep:
            yield spec, {"key": ep["extra/key"][:], "outcome": ep.attrs["outcome"]}


def parse_size(text: str) -> tuple[int, int]:
    """'160x120' -> (160, 120)."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ConfigError(
            f"A frame size must be WIDTHxHEIGHT, e.g. 160x120. Got {text!r}."
        ) from None
    return w, h


def run(cfg: Config) -> dict:
    """`_run_command` on the executor `--ray` names (this machine's processes by default)."""
    with parallel(cfg):
        return _run_command(cfg)


def _run_command(cfg: Config) -> dict:
    """Drive, record and summarise (also written to `OUT/collect.json`)."""
    from tqdm import tqdm

    from visavoid.data import Recorder
    from visavoid.fumebot.driving import (
        collect_key_episodes,
        fumebot_config,
        key_meta,
        plan_key_episodes,
        switch_rate_hz,
        write_key_episode,
    )

    courses = _courses(cfg)
    for name, value, least in (
        ("episodes", cfg.episodes, 1),
        ("frames", cfg.frames, 0),
        ("lag-frames", cfg.lag_frames, 0),
    ):
        check_count(f"--{name}", value, least)
    check_workers(cfg.workers, ray=cfg.ray)
    check_seconds("--seconds", cfg.seconds, "per episode")
    if not (isinstance(cfg.fps, (int, float)) and 0 < cfg.fps <= 1000):
        raise ConfigError(f"--fps must be above 0 and at most 1000. Got {cfg.fps}.")
    if not (isinstance(cfg.slip_rate, (int, float)) and 0 <= cfg.slip_rate <= 1):
        raise ConfigError(f"--slip-rate must be in [0, 1] (slips per frame). Got {cfg.slip_rate}.")
    # a folder that a failed run left without finished episodes is reused
    done, version = _resumed_episodes(cfg) if cfg.resume else ({}, PLAN_VERSION)
    if not cfg.resume:
        reuse_failed_collection(
            cfg.out, cfg.out / "collect.json", resume_hint="pass --resume to go on with it, or "
        )
    raw = parse_size(cfg.raw_size)
    fields = dict(
        seconds=cfg.seconds,
        fps=cfg.fps,
        raw_size=raw,
        lag_frames=cfg.lag_frames,
        slip_rate=cfg.slip_rate,
        smooth_aim=cfg.smooth_aim,
        driver=None if cfg.driver is None else str(cfg.driver),
        driver_options={**_driver_options(cfg), "threshold": cfg.driver_threshold},
    )
    config = fumebot_config(cfg.fps, raw)
    if cfg.driver is not None:
        from visavoid.policies import make_policy

        # a bad model or option fails here, not in every worker
        make_policy("cnn", config, model=str(cfg.driver), **fields["driver_options"])
    if not cfg.tests:
        plan_key_episodes(courses[:1], 1, **fields)  # a bad course or option fails here
    if done:
        _check_resumable(cfg, done, version, _rounds(cfg, courses, fields))
    rec = Recorder(
        cfg.out,
        key_meta(config),
        compression=None if cfg.compression == "none" else cfg.compression,
    )
    if not cfg.resume:
        plan = {**_plan_options(cfg), "plan_version": PLAN_VERSION}
        (cfg.out / RUN_FILE).write_text(json.dumps(plan, indent=1) + "\n")
    elif done:
        print(f"resume: {len(done)} finished episode(s) at {cfg.out} are kept")
    t0 = time.perf_counter()
    summary = {"episodes": 0, "frames": 0, "outcomes": {}, "keys": [0, 0, 0], "switch_hz": []}
    summary["course_episodes"] = {}
    if cfg.tests:  # how each test's drives ended (train-pilot --focus reads it)
        summary["test_outcomes"] = {name: {} for name in courses}
    target = cfg.frames or None
    bar = tqdm(total=target, unit="frame", desc="collect-keys", disable=not cfg.progress)
    with rec, bar:
        for specs in _rounds(cfg, courses, fields):
            if cfg.tests:  # a round plans its episodes test by test, as many for each
                per = max(1, len(specs) // len(courses))
                test_of = {id(spec): courses[i // per] for i, spec in enumerate(specs)}
            # with --resume, the episodes the stopped run finished are read back, not driven
            kept = [spec for spec in specs if _episode_key(spec) in done]
            todo = [spec for spec in specs if _episode_key(spec) not in done]
            stored = {id(spec) for spec in kept}
            for spec, frames in chain(
                _stored(rec, done, kept), collect_key_episodes(todo, cfg.workers)
            ):
                if id(spec) not in stored:
                    write_key_episode(rec, spec, frames)
                n = len(frames["key"])
                summary["episodes"] += 1
                summary["frames"] += n
                summary["outcomes"][frames["outcome"]] = (
                    summary["outcomes"].get(frames["outcome"], 0) + 1
                )
                for k in frames["key"]:
                    summary["keys"][int(k)] += 1
                summary["switch_hz"].append(switch_rate_hz(frames["key"], cfg.fps))
                course = ":".join(filter(None, (spec.world, spec.world_options.get("variant"))))
                if spec.start_kind != "entrance":
                    course += f"@{spec.start_kind}"
                summary["course_episodes"][course] = summary["course_episodes"].get(course, 0) + 1
                if cfg.tests:
                    ends = summary["test_outcomes"][test_of[id(spec)]]
                    ends[frames["outcome"]] = ends.get(frames["outcome"], 0) + 1
                bar.update(n)
                bar.set_postfix(episodes=summary["episodes"], refresh=False)
            if target is None or summary["frames"] >= target:
                break
    rates = summary.pop("switch_hz")
    summary["key_switch_hz_mean"] = round(sum(rates) / len(rates), 3)
    summary["seconds"] = round(time.perf_counter() - t0, 1)
    summary["config"] = {k: str(v) for k, v in vars(cfg).items()}
    (cfg.out / "collect.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(
        f"collect-keys: {summary['frames']} frames in {summary['episodes']} episodes "
        f"({summary['outcomes']}), keys W+A/W/W+D {summary['keys']} -> {cfg.out} "
        f"in {summary['seconds']} s"
    )
    return summary
