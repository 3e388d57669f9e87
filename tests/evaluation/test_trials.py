"""Closed-loop trials: results, collisions, determinism, parallel runs, summaries, plots."""

from __future__ import annotations

import math

import numpy as np
import pytest

from visavoid.evaluation.plots import save_paths
from visavoid.evaluation.trials import TrialSpec, random_starts, run_trial, run_trials, summarize
from visavoid.sim.worlds import make_world


def test_driving_straight_into_a_wall_is_a_collision_with_its_time():
    world = make_world("corridor", 0)
    x, y, _ = world.starts[0]
    # face the side wall, which is about width / 2 away
    spec = TrialSpec(
        policy="constant",
        world="corridor",
        start=(x, y, math.pi / 2),
        duration_s=20.0,
        policy_options={"v_m_s": 0.3},
    )
    result = run_trial(spec)
    width = world.bounds_m[3]
    assert result.collided and result.min_clearance_m == 0.0
    # reaching the wall takes (width/2 - front overhang) / 0.3 m/s
    assert result.time_to_collision_s == pytest.approx((width / 2 - 0.22) / 0.3, abs=0.6)
    assert result.distance_m == pytest.approx(0.3 * result.time_to_collision_s, rel=0.1)
    assert result.steps == len(result.path) - 1 < 200


def test_trials_are_deterministic_and_parallel_runs_match():
    specs = [
        TrialSpec(policy="scripted", world="office", start=s, duration_s=3.0, seed=s)
        for s in range(3)
    ]
    serial = run_trials(specs, workers=1, progress=False)
    parallel = run_trials(specs, workers=2, progress=False)
    for a, b in zip(serial, parallel, strict=True):
        np.testing.assert_array_equal(a.path, b.path)
        assert a.spec == b.spec and not a.collided
        assert a.min_clearance_m > 0 and a.distance_m > 0.4
        assert a.modes and abs(sum(a.modes.values()) - 1.0) < 1e-6


def test_summary_counts_and_random_starts(tmp_path):
    starts = random_starts("office", 4, seed=1)
    assert len(starts) == 4 and starts == random_starts("office", 4, seed=1)
    world = make_world("office", 0)
    assert all(world.is_free(x, y, 0.8, max_height_m=1.0) for x, y, _ in starts)
    specs = [
        TrialSpec(
            policy="constant",
            world="office",
            start=starts[0],
            duration_s=30.0,
            policy_options={"v_m_s": 0.3},
            label="straight",
        ),
        TrialSpec(policy="scripted", world="office", start=starts[0], duration_s=3.0),
    ]
    results = run_trials(specs, workers=1, progress=False)
    table = summarize(results)
    assert set(table) == {"straight", "scripted"}
    assert table["straight"]["collision_free"] == 0.0  # 9 m straight ahead hits something
    assert table["scripted"]["collision_free"] == 1.0
    assert table["scripted"]["modes"] == results[1].modes  # one trial: its own shares
    out = save_paths(
        tmp_path / "paths.png",
        world,
        {r.spec.name: r.path for r in results},
        collisions={r.spec.name: r.collided for r in results},
    )
    assert out.stat().st_size > 10_000
    with pytest.raises(RuntimeError, match="free start poses"):
        random_starts("office", 3, clearance_m=50.0)
    with pytest.raises(ValueError, match="'duration_s' parameter of TrialSpec"):
        TrialSpec(policy="scripted", world="office", duration_s=0.0)
