"""Aerial trials (Table II): ground-truth flights, the three rates, determinism, the table."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest

from visavoid.evaluation.aerial_trials import (
    AerialTrialResult,
    AerialTrialSpec,
    aerial_specs,
    run_aerial_trial,
    run_aerial_trials,
    save_trial_sheet,
    table_two,
    table_two_markdown,
)
from visavoid.mrf.images import render_labelled_images
from visavoid.mrf.region_mrf import RegionMRF
from visavoid.robot.interfaces import MANOEUVRES, Manoeuvre
from visavoid.robot.specs import AerialConfig
from visavoid.sim.aerial_robot import AerialSimRobot
from visavoid.sim.worlds import make_world


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    images = render_labelled_images(24, ("poles", "fences"), seed=3)
    path = tmp_path_factory.mktemp("aerial") / "mrf"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        RegionMRF(("pole", "fence"), max_nonzero=20, max_samples=2000).fit(
            list(images.images), list(images.labels)
        ).save(path)
    return str(path)


def test_execution_noise_moves_the_flight_and_exact_does_not():
    world = make_world("fences", 0)
    noisy = AerialConfig(execution_noise_m=0.5)
    with AerialSimRobot(world, AerialConfig(), seed=0, start=0) as robot:
        robot.apply(Manoeuvre("up"))
        plan = robot.last_path
    with AerialSimRobot(world, noisy, seed=0, start=0) as robot:
        robot.apply(Manoeuvre("up"), exact=True)
        np.testing.assert_allclose(robot.last_path, plan)
        robot.reset(start=0)
        robot.apply(Manoeuvre("up"))
        drift = np.linalg.norm(robot.last_path[-1] - plan[-1])
    assert plan.shape == (3, 3) and 0.05 < drift < 3.0  # start, the climb, the leg forward


@pytest.mark.slow
def test_a_trial_flies_every_manoeuvre_and_scores_the_choice(model):
    spec = AerialTrialSpec("fence", model, world_seed=0, start=0, execution_noise_m=0.0)
    result, image, info = run_aerial_trial(spec, keep_image=True)
    assert image.shape == (96, 128, 3) and info["chosen"] == result.chosen
    assert result.order == ("forward", "up") and result.chosen in result.order
    # the ground truth: each manoeuvre flown on its own robot from the same start
    world = make_world("fences", 0)
    for name in MANOEUVRES:
        with AerialSimRobot(world, AerialConfig(), seed=0, start=0) as robot:
            robot.apply(Manoeuvre(name))
            assert result.flight_safe[name] == (not robot.observe().truth.collision)
    # starts face a fence 2.5-7.5 m away, taller than the hover height minus the radius,
    # across the way: forward hits it and up clears it
    assert result.blocked and result.flight_safe["up"]
    assert result.motion_ok == result.flight_safe[result.chosen]
    assert result.success == result.motion_ok  # no execution noise: the exact flight
    assert result.classification_ok == (result.found >= 0.5 and result.false_share < 0.1)
    assert set(result.scores) == set(MANOEUVRES)
    again = run_aerial_trial(spec)
    assert {k: v for k, v in again.summary().items() if k != "ms"} == {
        k: v for k, v in result.summary().items() if k != "ms"
    }


@pytest.mark.slow
def test_parallel_trials_match_serial_ones_and_fill_table_two(model, tmp_path):
    specs = aerial_specs(["pole", "fence"], model, 3, world_seed=0, seed=1)
    assert [s.klass for s in specs] == ["pole"] * 3 + ["fence"] * 3
    assert [s.start for s in specs[:3]] == [0, 1, 2] and len({s.seed for s in specs}) == 6
    serial = run_aerial_trials(specs, workers=1, progress=False)
    parallel = run_aerial_trials(specs, workers=2, progress=False)
    strip = [{k: v for k, v in r.summary().items() if k != "ms"} for r in serial]
    assert strip == [{k: v for k, v in r.summary().items() if k != "ms"} for r in parallel]
    table = table_two(serial)["mrf"]
    assert table["total"]["trials"] == 6 and table["pole"]["trials"] == 3
    for klass in ("pole", "fence"):
        mine = [r for r in serial if r.spec.klass == klass]
        assert table[klass]["overall"] == pytest.approx(np.mean([r.success for r in mine]))
        assert table[klass]["blocked"] == sum(r.blocked for r in mine)
    assert "| mrf | pole | 3 |" in table_two_markdown(table_two(serial))
    shots = [run_aerial_trial(s, keep_image=True) for s in specs[:2]]
    assert save_trial_sheet(tmp_path / "sheet.png", shots).stat().st_size > 10_000


def _fake(klass, *, success, motion, classified, blocked, label="mrf"):
    safe = {m: True for m in MANOEUVRES}
    safe["forward"] = not blocked
    spec = AerialTrialSpec(klass, "model", label=label)
    return AerialTrialResult(
        spec=spec, chosen="up", order=("forward", "up"), scores={}, truth_scores={},
        predicted_safe={}, truth_mask_safe={}, flight_safe=safe, found=1.0 if classified else 0.0,
        false_share=0.0, verdicts_ok=classified, classification_ok=classified, motion_ok=motion,
        success=success, all_unsafe=False, flank=None, start_pose=(0.0, 0.0, 1.5, 0.0),
        path=np.zeros((2, 3)), plans={}, n_spikes=100, energy_j=4.5e-9, ms=1.0,
    )  # fmt: skip


def test_table_two_counts_each_rate_per_class_and_label():
    results = [
        _fake("tree", success=True, motion=True, classified=True, blocked=True),
        _fake("tree", success=False, motion=True, classified=True, blocked=True),
        _fake("tree", success=True, motion=True, classified=False, blocked=False),
        _fake("fence", success=True, motion=True, classified=True, blocked=True),
        _fake("fence", success=True, motion=False, classified=True, blocked=False, label="b"),
    ]
    table = table_two(results)
    assert set(table) == {"mrf", "b"}
    tree = table["mrf"]["tree"]
    assert tree["trials"] == 3 and tree["overall"] == pytest.approx(2 / 3)
    assert tree["classification"] == pytest.approx(2 / 3) and tree["motion"] == 1.0
    assert tree["blocked"] == 2 and tree["overall_blocked"] == 0.5
    assert table["mrf"]["total"]["trials"] == 4 and table["mrf"]["total"]["overall"] == 0.75
    assert table["b"]["total"]["motion"] == 0.0
    assert table["mrf"]["total"]["spikes_per_frame"] == 100
    assert table["mrf"]["total"]["energy_j_per_frame"] == pytest.approx(4.5e-9)
    assert math.isnan(table["b"]["fence"]["overall_blocked"])  # no blocked trial
    assert "| b | fence | 1 | 100.0 % | 0.0 % | 100.0 % | 0 | - |" in table_two_markdown(table)


def test_bad_specs_are_named(model):
    with pytest.raises(ValueError, match="face one of"):
        AerialTrialSpec("car", model)
    spec = AerialTrialSpec("pole", model, start=99)
    with pytest.raises(ValueError, match="start 99 is not one of them"):
        run_aerial_trial(spec)
    with pytest.raises(ValueError, match="execution_noise_m"):
        dataclasses.replace(spec, execution_noise_m=-1.0)
