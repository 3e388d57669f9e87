"""Collect optical-flow training samples: the VFF laser expert drives `office` worlds with the
12 wall-following perturbations while the flow of both cameras is paired with its heading.

The paper's scale (about 90,000 training samples after filtering and mirroring, and a
separate test set of about 17,000 from other world seeds and perturbation draws) is the
default: it writes `OUT/train` and `OUT/test`.

Example:
    visavoid collect --out data/flow
    visavoid collect --out /tmp/small --train-samples 2000 --test-samples 500 --seconds 30
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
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
)
from visavoid.errors import ConfigError

TEST_WORLD_SEED = 1000  #: the test set's worlds start here, far from the training seeds


@dataclass
class Config:
    out: Path = opt(Path("visavoid-flow"), "folder for the train/ and test/ datasets")
    train_samples: int = opt(90000, "usable training samples wanted (mirrored ones included)")
    test_samples: int = opt(17000, "usable test samples wanted (mirrored ones included)")
    world: str = opt("office", "world to collect in (keep `lab` unseen)")
    seconds: float = opt(60.0, "simulated seconds per episode")
    sample_hz: float = opt(3.0, "samples per simulated second")
    backend: str = opt("lk", "flow backend", choices=["lk", "dis"])
    workers: int = workers_opt()
    ray: str | None = ray_opt()
    seed: int = seed_opt("the perturbation draws (the worlds are seeds 0 and up, test 1000 and up)")
    driver: Path | None = opt(
        None,
        "an NNOA model that drives while the expert only labels (dataset aggregation, "
        "DAgger: collect where the network goes, then train on both sets with "
        "`visavoid train nnoa --extra`)",
    )
    driver_options: dict = opt(
        {},
        "set an option of the driver's nnoa policy over its saved config (e.g. "
        "--driver.recovery_votes 3)",
        dotted=("driver",),
    )
    progress: bool = progress_opt()
    overwrite: bool = opt(
        False, "collect anew into an --out that holds an earlier collection (it is removed)"
    )


def _collect_set(cfg: Config, root: Path, target: int, world_seed: int, seed: int, bar) -> dict:
    from visavoid.data import Recorder
    from visavoid.flow.optical_flow import FlowConfig
    from visavoid.flow.samples import (
        collect,
        plan_episodes,
        sample_meta,
        usable,
        write_episode,
    )
    from visavoid.robot.specs import PioneerConfig

    flow = FlowConfig(backend=cfg.backend)
    rec = Recorder(root, sample_meta(PioneerConfig(), flow, cfg.sample_hz))
    got = recorded = episodes = collided = planned = 0
    with rec:
        while got < target:
            # usable samples per episode are not known in advance: plan for the target at
            # half of the samples usable, and plan again if that was not enough
            per_episode = max(1.0, 2 * 0.5 * cfg.seconds * cfg.sample_hz)
            n = planned + max(2 * cfg.workers, math.ceil((target - got) / per_episode))
            specs = plan_episodes(
                n,
                world=cfg.world,
                world_seed=world_seed,
                seconds=cfg.seconds,
                sample_hz=cfg.sample_hz,
                seed=seed,
                flow=flow,
                driver=None if cfg.driver is None else str(cfg.driver),
                driver_options=_driver_options(cfg),
            )[planned:]
            planned = n
            results = collect(specs, workers=cfg.workers)
            for spec, samples in results:
                write_episode(rec, spec, samples)
                usable_n = 2 * int(usable(samples).sum())  # each usable field also mirrored
                got += usable_n
                recorded += len(samples["t_s"])
                episodes += 1
                collided += bool(samples["collided"][0])
                bar.update(min(usable_n, max(0, target - (got - usable_n))))
                bar.set_postfix(episodes=episodes, refresh=False)
                if got >= target:
                    results.close()  # cancels the episodes not started
                    break
    return {
        "episodes": episodes,
        "recorded": recorded,
        "usable_mirrored": got,
        "collided_episodes": collided,
        "path": str(root),
    }


def _driver_options(cfg: Config) -> dict:
    """The `--driver.OPTION VALUE` flags as the driver policy's options."""
    return prefixed(cfg.driver_options, "driver", None if cfg.driver else "")


def run(cfg: Config) -> dict:
    """`_run_command` on the executor `--ray` names (this machine's processes by default)."""
    with parallel(cfg):
        return _run_command(cfg)


def _run_command(cfg: Config) -> dict:
    """Collect the train and test sets; return (and write `OUT/collect.json`) their counts."""
    from tqdm import tqdm

    for name, least in (("train_samples", 1), ("test_samples", 0)):
        check_count(f"--{name.replace('_', '-')}", getattr(cfg, name), least)
    check_workers(cfg.workers, ray=cfg.ray)
    check_seconds("--seconds", cfg.seconds, "per episode")
    if not (isinstance(cfg.sample_hz, (int, float)) and 0 < cfg.sample_hz <= 100):
        raise ConfigError(f"--sample-hz must be above 0 and at most 100. Got {cfg.sample_hz}.")
    if cfg.driver is not None:
        from visavoid.policies import make_policy
        from visavoid.robot.specs import PioneerConfig

        options = _driver_options(cfg)
        # a bad model or option fails here, not in every worker
        make_policy("nnoa", PioneerConfig(), model=cfg.driver, **options)
    if cfg.world == "lab":
        print("note: `lab` is the unseen environment of the paper's evaluation")
    parts = ("train", "test") if cfg.test_samples else ("train",)
    for part in parts:  # a folder that a failed run left without finished episodes is reused
        reuse_failed_collection(
            cfg.out / part,
            cfg.out / "collect.json",
            "rerun with --overwrite to collect anew there, or ",
            overwrite=cfg.overwrite,
        )
    t0 = time.perf_counter()
    summary = {}
    bar = tqdm(
        total=cfg.train_samples + cfg.test_samples,
        unit="sample",
        desc="collect",
        disable=not cfg.progress,
    )
    try:
        summary["train"] = _collect_set(cfg, cfg.out / "train", cfg.train_samples, 0, cfg.seed, bar)
        if cfg.test_samples:
            summary["test"] = _collect_set(
                cfg, cfg.out / "test", cfg.test_samples, TEST_WORLD_SEED, cfg.seed + 1, bar
            )
    finally:
        bar.close()
    summary["seconds"] = round(time.perf_counter() - t0, 1)
    summary["config"] = {k: str(v) for k, v in vars(cfg).items()}
    (cfg.out / "collect.json").write_text(json.dumps(summary, indent=1) + "\n")
    for part in parts:
        s = summary[part]
        print(
            f"{part}: {s['usable_mirrored']} usable samples (mirrored included) from "
            f"{s['recorded']} recorded in {s['episodes']} episodes -> {s['path']}"
        )
    print(f"collected in {summary['seconds']} s with {cfg.workers} worker(s)")
    return summary
