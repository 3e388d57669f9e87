"""The harder hover protocol and the references: placement from the seeds, success past the
obstacle, the blind, random and truth policies, and the comparison's rate records."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from visavoid.errors import UnknownNameError
from visavoid.evaluation.aerial_trials import (
    HARDER,
    aerial_comparison,
    aerial_specs,
    comparison_markdown,
    run_aerial_trials,
)
from visavoid.evaluation.protocol import rate
from visavoid.mrf.baselines import BlindPolicy, RandomPolicy, TruthPolicy
from visavoid.robot.interfaces import MANOEUVRES
from visavoid.sim.worlds.outdoor import faced_solid, ray_interval
from visavoid.tasks.aerial import (
    RANDOM_DISTANCE_M,
    RANDOM_HEADING_DEG,
    AerialTrialSpec,
    HoverTask,
)

#: six quick validation trials of the harder protocol, without execution noise (the
#: flown manoeuvre is its exact flight)
HARD = [
    dataclasses.replace(s, execution_noise_m=0.0)
    for s in aerial_specs(["pole"], "", 6, world_seed=50_000, seed=0, **HARDER)
]


@pytest.fixture(scope="module")
def blind():
    return run_aerial_trials(
        [dataclasses.replace(s, policy="blind") for s in HARD], workers=1, progress=False
    )


@pytest.fixture(scope="module")
def truth():
    return run_aerial_trials(
        [dataclasses.replace(s, policy="truth") for s in HARD], workers=1, progress=False
    )


def test_the_same_seeds_give_the_same_hover_and_other_seeds_another():
    spec = dataclasses.replace(HARD[3], flank=True)
    a, b = HoverTask(spec), HoverTask(spec)
    assert a.start_pose == b.start_pose and a.sight == b.sight and a.far_m == b.far_m
    assert a.flank == b.flank and a.world.obstacles == b.world.obstacles
    other = HoverTask(dataclasses.replace(spec, seed=spec.seed + 1))
    assert other.start_pose != a.start_pose
    # the hover stands RANDOM_DISTANCE_M from the faced solid, turned within the jitter
    x, y, yaw = a.start_pose
    start = a.world.starts[spec.start]
    heading = math.degrees(yaw - start[2])
    assert abs(heading - a.placement["heading_deg"]) < 1e-9
    assert abs(heading) <= RANDOM_HEADING_DEG
    if not a.placement["fallback"]:
        lo, hi = RANDOM_DISTANCE_M
        assert lo <= a.placement["distance_m"] <= hi
        _, t_in, _ = faced_solid(a.world, x, y, start[2])
        assert t_in == pytest.approx(a.placement["distance_m"], abs=1e-6)


def test_the_papers_placement_keeps_the_worlds_start():
    spec = dataclasses.replace(HARD[0], placement="paper", flank=False)
    task = HoverTask(spec)
    x, y, yaw = task.world.starts[spec.start]
    assert task.start_pose == spec.start and task.placement is None
    assert task.sight == pytest.approx((x, y, math.cos(yaw), math.sin(yaw)))
    # the faced solid is the one the start looks at: its far side lies beyond its near side
    _, t_in, t_out = faced_solid(task.world, x, y, yaw)
    assert 2.5 - 1e-6 <= t_in < t_out == task.far_m


def test_a_hover_or_a_flight_that_stops_short_never_passes():
    task = HoverTask(HARD[0])
    x, y, ux, uy = task.sight
    assert task.past_m((x, y)) < 0  # hovering ("stop") where it is
    assert task.past_m((x - ux, y - uy)) < task.past_m((x, y))  # backing off
    assert task.past_m((x, y, 4.5)) < 0  # the climb of `up`, before its leg forward
    beyond = np.array([x, y]) + (task.far_m + 0.05) * np.array([ux, uy])
    assert task.past_m(beyond) == pytest.approx(0.05)


def test_the_ray_meets_a_square_where_it_enters_and_leaves():
    square = np.array([[1.0, -1.0], [3.0, -1.0], [3.0, 1.0], [1.0, 1.0]])
    assert ray_interval(square, (0.0, 0.0), (1.0, 0.0)) == pytest.approx((1.0, 3.0))
    assert ray_interval(square[::-1], (0.0, 0.0), (1.0, 0.0)) == pytest.approx((1.0, 3.0))
    assert ray_interval(square, (0.0, 0.0), (-1.0, 0.0)) is None
    assert ray_interval(square, (2.0, 0.0), (0.0, 1.0)) == pytest.approx((0.0, 1.0))


def test_blind_flies_the_first_of_the_order_and_passes_exactly_when_that_is_clear(blind):
    assert {r.chosen for r in blind} == {"diagonal-left"}
    for r in blind:
        assert r.success == r.flight_safe[r.chosen]  # no noise: the exact flight
        assert r.passed == r.flight_passed[r.chosen]
        assert r.passed <= r.success
        assert math.isnan(r.found) and not r.classification_ok  # no map to judge
    # the harder protocol blocks the blind choice on a good share of these seeds
    assert sum(not r.passed for r in blind) >= 2


def test_truth_passes_whenever_some_manoeuvre_does(truth, blind):
    for r, b in zip(truth, blind, strict=True):
        assert r.spec.placement == "random" and r.placement == b.placement
        assert r.flight_passed == b.flight_passed  # the same hover and flank obstacle
        assert r.found == 1.0 and r.false_share == 0.0
        if r.passable:
            assert r.passed, (r.spec, r.chosen, r.truth_scores, r.flight_passed)
    assert sum(r.passable for r in truth) >= 5


def test_the_references_need_no_model_and_decide_as_named():
    blind = BlindPolicy(["fence"])
    assert blind.act(None).name == "forward" and blind.info["safe"]["up"]
    draws = [RandomPolicy(["pole"], seed=4).act(None).name for _ in range(3)]
    assert len(set(draws)) == 1  # a fresh policy of the same seed draws the same
    policy = RandomPolicy(["pole"], seed=4)
    names = [policy.act(None).name for _ in range(60)]
    assert set(names) == set(MANOEUVRES) and names[0] == draws[0]
    policy.reset(4)
    assert [policy.act(None).name for _ in range(60)] == names
    with pytest.raises(ValueError, match="reads the simulator's labels"):
        TruthPolicy(["pole"]).act(None)
    task = HoverTask(dataclasses.replace(HARD[0], policy="random", per_class=False))
    made = task.make_policy()
    assert isinstance(made, RandomPolicy) and set(made.classes) == {
        "tree",
        "pole",
        "fence",
        "building",
    }


def test_bad_policy_and_placement_names_are_named():
    with pytest.raises(UnknownNameError, match="Did you mean: `blind`"):
        AerialTrialSpec("pole", "", policy="blnd")
    with pytest.raises(UnknownNameError, match="Did you mean: `random`"):
        AerialTrialSpec("pole", "", placement="randon")
    with pytest.raises(ValueError, match="needs a region model"):
        aerial_comparison(None, ["pole"], 1, world_seed=50_000, policies=["mrf"])
    with pytest.raises(ValueError, match="hover-trial policies"):
        aerial_comparison(None, ["pole"], 1, world_seed=50_000, policies=["forward"])


def test_the_comparison_gives_rate_records_of_the_same_trials():
    out = aerial_comparison(
        None, ["pole"], 1, world_seed=50_000, policies=["blind", "truth"], workers=1, **HARDER
    )
    assert out["protocol"]["placement"] == "random" and out["protocol"]["flank"]
    trials = out["trials"]
    assert [t["policy"] for t in trials] == ["blind", "truth"]
    assert trials[0]["hover"] == trials[1]["hover"] and trials[0]["seed"] == trials[1]["seed"]
    for policy in ("blind", "truth"):
        mine = [t for t in trials if t["policy"] == policy]
        row = out["table"][policy]["pole"]
        assert row["passed"] == rate(sum(t["passed"] for t in mine), 1)
        assert row["avoidable"] == rate(sum(t["avoidable"] for t in mine), 1)
        assert out["table"][policy]["total"]["passed"] == row["passed"]
    assert out["table"]["blind"]["pole"]["classification"] is None
    assert out["table"]["truth"]["pole"]["classification"]["n"] == 1
    assert "| blind | pole | " in comparison_markdown(out)
