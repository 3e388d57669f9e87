"""Course trials read back from `visavoid evaluate` results files, to compare runs side by side.

A pilot's 300 trials often come from several runs (seeds 0-4 first, 5-19 later) and pilots
from separate commands. `combine_course_runs` reads each run's `results.json`, takes one
policy's trials under a label of the caller's choosing, and refuses a trial counted twice;
the records work with `summarize_courses` and `save_course_summary` as live results do.

>>> parse_runs("keys=a/results.json@p, keys=b, path=c/results.json")
[('keys', 'a/results.json', 'p'), ('keys', 'b', None), ('path', 'c/results.json', None)]
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from visavoid.errors import ConfigError, InputNotFoundError

#: what each trial of a results file must hold, and the types it may have
_FIELDS: dict[str, tuple[type, ...]] = {
    "policy": (str,),
    "test": (str,),
    "world_seed": (int,),
    "seed": (int,),
    "completed": (bool,),
    "collided": (bool,),
    "unseen_collision": (bool,),
    "switch_rate_hz": (int, float),
    "rejected_share": (int, float),
}


@dataclass(frozen=True)
class RecordedSpec:
    """The part of a `CourseTrialSpec` a results file keeps: `name` is the label."""

    name: str
    test: str
    world_seed: int
    seed: int


@dataclass(frozen=True)
class RecordedTrial:
    """One trial as `CourseTrialResult.summary` wrote it (no path or keys)."""

    spec: RecordedSpec
    completed: bool
    collided: bool
    unseen_collision: bool
    switch_rate_hz: float
    rejected_share: float
    unseen_for_s: float | None = None
    source: str = ""
    stopped_share: float = 0.0  # absent from results written before the brake


def parse_runs(text: str) -> list[tuple[str, str, str | None]]:
    """'LABEL=PATH[@POLICY],...' -> [(label, path, policy or None), ...]."""
    runs = []
    for item in (part.strip() for part in text.split(",")):
        if not item:
            continue
        label, sep, rest = item.partition("=")
        path, _, policy = rest.partition("@")
        if not sep or not label.strip() or not path.strip():
            raise ConfigError(
                f"A run is LABEL=PATH or LABEL=PATH@POLICY (PATH: an evaluation folder or its "
                f"results.json), e.g. keys=/tmp/ev/results.json@p. Got {item!r}."
            )
        runs.append((label.strip(), path.strip(), policy.strip() or None))
    if not runs:
        raise ConfigError("No runs given; e.g. --runs keys=/tmp/ev1,keys=/tmp/ev2,veto=/tmp/ev3")
    return runs


def load_course_trials(path: str | Path, policy: str | None, label: str) -> list[RecordedTrial]:
    """The trials of `policy` (None: the file's only policy) in the course-test results at
    `path` (a folder holding results.json, or the file), named `label`."""
    path = Path(path)
    if path.is_dir():
        path = path / "results.json"
    if not path.is_file():
        raise InputNotFoundError(
            f"{path}: no such file; give an evaluation folder of `visavoid evaluate --tests` "
            f"or its results.json."
        )
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ConfigError(f"{path}: not JSON ({e}); is it a results.json?") from None
    trials = data.get("trials") if isinstance(data, dict) else None
    if not isinstance(trials, list) or not trials:
        raise ConfigError(
            f"{path}: no 'trials' list; course results come from `visavoid evaluate --tests ...`."
        )
    for i, t in enumerate(trials):
        _check_trial(path, i, t)
    names = list(dict.fromkeys(t["policy"] for t in trials))
    if policy is None:
        if len(names) > 1:
            raise ConfigError(
                f"{path} holds the trials of {len(names)} policies ({', '.join(names)}); "
                f"name one: {label}={path}@{names[0]}."
            )
        policy = names[0]
    elif policy not in names:
        raise ConfigError(f"{path} has no policy {policy!r}; it has: {', '.join(names)}.")
    return [
        RecordedTrial(
            spec=RecordedSpec(label, t["test"], t["world_seed"], t["seed"]),
            completed=t["completed"],
            collided=t["collided"],
            unseen_collision=t["unseen_collision"],
            switch_rate_hz=float(t["switch_rate_hz"]),
            rejected_share=float(t["rejected_share"]),
            unseen_for_s=None if t.get("unseen_for_s") is None else float(t["unseen_for_s"]),
            source=str(path),
            stopped_share=float(t.get("stopped_share", 0.0)),
        )
        for t in trials
        if t["policy"] == policy
    ]


def _check_trial(path: Path, i: int, t) -> None:
    if not isinstance(t, dict):
        raise ConfigError(f"{path}: trial {i} is not an object.")
    for key, types in _FIELDS.items():
        value = t.get(key)
        ok = isinstance(value, types) and (bool in types or not isinstance(value, bool))
        if not ok:
            raise ConfigError(
                f"{path}: trial {i} has {key}={value!r}, expected "
                f"{' or '.join(ty.__name__ for ty in types)}; was it written by `visavoid "
                f"evaluate --tests`? Evaluate again to get a complete file."
            )
    if isinstance(t["switch_rate_hz"], float) and not math.isfinite(t["switch_rate_hz"]):
        raise ConfigError(f"{path}: trial {i} has switch_rate_hz={t['switch_rate_hz']}.")
    unseen = t.get("unseen_for_s")
    if unseen is not None and (
        isinstance(unseen, bool) or not isinstance(unseen, (int, float)) or not unseen >= 0
    ):
        raise ConfigError(
            f"{path}: trial {i} has unseen_for_s={unseen!r}, expected s >= 0 or null."
        )
    stopped = t.get("stopped_share", 0.0)
    if isinstance(stopped, bool) or not isinstance(stopped, (int, float)) or not 0 <= stopped <= 1:
        raise ConfigError(
            f"{path}: trial {i} has stopped_share={stopped!r}, expected a share in [0, 1]."
        )


def combine_course_runs(runs: Sequence[tuple[str, str | Path, str | None]]) -> list[RecordedTrial]:
    """Every run's trials under its label, in order; a trial (label, test, world seed, seed)
    found twice is refused, so overlapping seed ranges are not counted double."""
    out: list[RecordedTrial] = []
    seen: dict[tuple, str] = {}
    for label, path, policy in runs:
        for trial in load_course_trials(path, policy, label):
            key = (label, trial.spec.test, trial.spec.world_seed, trial.spec.seed)
            if key in seen:
                raise ConfigError(
                    f"{label}: the trial {trial.spec.test} (world seed {trial.spec.world_seed}, "
                    f"seed {trial.spec.seed}) is in both {seen[key]} and {trial.source}; "
                    f"runs under one label must cover different seeds."
                )
            seen[key] = trial.source
            out.append(trial)
    return out
