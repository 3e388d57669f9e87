"""`visavoid collect-keys` plans: every course variant in every set, whatever the workers,
and `--resume` recognising the episodes a stopped run finished (issue 29).

Most cases replace the driving with a stub (`collect_key_episodes` yielding three frames a
spec), so that what is tested is the plan: which course, variant, world seed, start and
seed each recorded episode has. One case drives for real, with two worker processes.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import visavoid.fumebot.driving as key_driving
from visavoid.cli import collect_keys
from visavoid.data import Dataset, Recorder
from visavoid.fumebot.driving import course_variants, key_meta, plan_key_episodes

RAW = (32, 24)
#: frames of a stub episode
STUB_FRAMES = 3
COURSES = "corridor-obstacles,gate"


def _stub_frames(spec) -> dict:
    n, (w, h) = STUB_FRAMES, spec.raw_size
    return {
        "raw": np.zeros((n, h, w, 3), np.uint8),
        "gray": np.zeros((n, 60, 80), np.uint8),
        "key": np.ones(n, np.int8),
        "planned": np.ones(n, np.int8),
        "driven": np.ones(n, np.int8),
        "v": np.zeros(n, np.float32),
        "w": np.zeros(n, np.float32),
        "pose": np.zeros((n, 3)),
        "collision": np.zeros(n, bool),
        "t_s": np.arange(n) / spec.fps,
        "outcome": "timeout",
    }


@pytest.fixture
def driven(monkeypatch) -> list:
    """The specs the collection drives (stubbed), in order."""
    specs: list = []

    def stub(todo, workers=2):
        for spec in todo:
            specs.append(spec)
            yield spec, _stub_frames(spec)

    monkeypatch.setattr(key_driving, "collect_key_episodes", stub)
    return specs


def _config(out, **options) -> collect_keys.Config:
    kw = dict(courses=COURSES, seconds=1.0, raw_size="32x24", progress=False)
    return collect_keys.Config(out=out, **(kw | options))


def _recorded(root) -> list[tuple]:
    return [
        tuple(e.attrs[k] for k in ("world", "variant", "world_seed", "start", "seed"))
        for e in Dataset(root).episodes
    ]


def _variants(root) -> dict[str, set]:
    out: dict[str, set] = {}
    for world, variant, *_ in _recorded(root):
        out.setdefault(world, set()).add(variant)
    return out


ALL_VARIANTS = {name: {o["variant"] for o in course_variants(name)} for name in COURSES.split(",")}


@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.parametrize(
    "size", [{"frames": 3 * 2 * STUB_FRAMES}, {"episodes": 3}], ids=["frames", "episodes"]
)
def test_every_course_variant_is_recorded_in_every_set(tmp_path, driven, workers, size):
    """With --frames a round plans --workers episodes a course; the variants must still
    cycle over the whole collection (before, one worker recorded only corridor a)."""
    summary = collect_keys.run(_config(tmp_path / "k", workers=workers, **size))
    assert _variants(tmp_path / "k") == ALL_VARIANTS
    n = len(_recorded(tmp_path / "k"))
    assert sum(summary["course_episodes"].values()) == n == summary["episodes"]
    assert set(summary["course_episodes"]) == {
        f"{c}:{v}" for c, vs in ALL_VARIANTS.items() for v in vs
    }
    for course in ALL_VARIANTS:  # one world seed per episode of a course, from --world-seed
        seeds = [s for c, _, s, _, _ in _recorded(tmp_path / "k") if c == course]
        assert sorted(seeds) == list(range(len(seeds)))


def test_the_fix_keeps_the_world_seeds_starts_and_seeds(tmp_path, driven):
    """Only the variants moved: world seed, start and seed are those planned before."""
    # two rounds' frames and one more: three rounds of two episodes a course
    collect_keys.run(_config(tmp_path / "k", workers=2, frames=2 * 2 * 2 * STUB_FRAMES + 1))
    before = []  # the earlier plan: round r planned alone, its variants from 0
    for r in range(3):
        before += plan_key_episodes(
            COURSES.split(","), 2, world_seed=2 * r, seed=r, seconds=1.0, raw_size=RAW
        )
    now = sorted((w, ws, st, sd) for w, _, ws, st, sd in _recorded(tmp_path / "k"))
    assert now == sorted((s.world, s.world_seed, s.start, s.seed) for s in before)
    corridor = [v for w, v, *_ in _recorded(tmp_path / "k") if w == "corridor-obstacles"]
    assert corridor == ["a", "b", "c", "a", "b", "c"]  # before: a, b, a, b, a, b


@pytest.mark.slow
def test_two_workers_drive_every_corridor_variant(tmp_path):
    """For real: two worker processes, --frames, the corridor's three variants."""
    summary = collect_keys.run(
        collect_keys.Config(
            out=tmp_path / "k",
            courses="corridor-obstacles",
            frames=5,  # each episode has 2 frames: two rounds of two
            seconds=0.25,
            fps=8.0,
            raw_size="32x24",
            workers=2,
            progress=False,
        )
    )
    assert summary["episodes"] == 4
    assert [v for _, v, *_ in _recorded(tmp_path / "k")] == ["a", "b", "c", "a"]


def _stop_after(monkeypatch, n: int) -> None:
    """Make the collection raise after writing `n` episodes (a killed run)."""
    real, calls = key_driving.write_key_episode, []

    def dies(rec, spec, frames):
        if len(calls) == n:
            raise RuntimeError("worker died")
        calls.append(spec)
        return real(rec, spec, frames)

    monkeypatch.setattr(key_driving, "write_key_episode", dies)


def test_a_stopped_frames_collection_resumes_its_finished_episodes(tmp_path, driven, monkeypatch):
    options = dict(workers=1, frames=4 * 2 * STUB_FRAMES)
    collect_keys.run(_config(tmp_path / "whole", **options))
    with monkeypatch.context() as m:
        _stop_after(m, 5)  # in round 2, whose corridor episode is variant c
        with pytest.raises(RuntimeError, match="worker died"):
            collect_keys.run(_config(tmp_path / "k", **options))
    assert json.loads((tmp_path / "k" / collect_keys.RUN_FILE).read_text())["plan_version"] == 2
    driven.clear()
    collect_keys.run(_config(tmp_path / "k", resume=True, **options))
    assert len(driven) == 8 - 5  # the 5 finished episodes are kept, not driven again
    assert _recorded(tmp_path / "k") == _recorded(tmp_path / "whole")


def _old_folder(root, *, rounds: int) -> None:
    """What the earlier collect-keys left of a stopped `--frames` run with one worker:
    its RUN_FILE without a plan version, and the episodes of its first `rounds` rounds,
    each round's variants counted from the first."""
    cfg = _config(root, workers=1, frames=4 * 2 * STUB_FRAMES)
    with Recorder(root, key_meta(key_driving.fumebot_config(20.0, RAW))) as rec:
        for r in range(rounds):
            fields = dict(seconds=1.0, raw_size=RAW, lag_frames=5, slip_rate=0.02)
            fields |= dict(driver=None, driver_options={"threshold": 0.0})
            for spec in plan_key_episodes(COURSES.split(","), 1, world_seed=r, seed=r, **fields):
                key_driving.write_key_episode(rec, spec, _stub_frames(spec))
    (root / collect_keys.RUN_FILE).write_text(json.dumps(collect_keys._plan_options(cfg)))


def test_a_folder_of_the_earlier_plan_resumes_only_where_the_plans_agree(tmp_path, driven):
    options = dict(workers=1, frames=4 * 2 * STUB_FRAMES, resume=True)
    # stopped after its first round, which both plans drive alike: it goes on
    _old_folder(tmp_path / "first", rounds=1)
    collect_keys.run(_config(tmp_path / "first", **options))
    assert len(driven) == 8 - 2
    assert _variants(tmp_path / "first") == ALL_VARIANTS
    # stopped later: its corridor episode of round 1 is variant a, today's plan drives b
    _old_folder(tmp_path / "later", rounds=2)
    driven.clear()
    with pytest.raises(ValueError, match=r"planned by an earlier visavoid.*another --out"):
        collect_keys.run(_config(tmp_path / "later", **options))
    assert not driven and len(Dataset(tmp_path / "later")) == 4  # nothing driven or written
