"""Ground success: collision-free and at least half the VFF expert's distance from the same
start, so that standing still and spinning on the spot score 0 %."""

from __future__ import annotations

import pytest

from visavoid.evaluation.protocol import rate
from visavoid.evaluation.trials import (
    TrialSpec,
    random_starts,
    reference_specs,
    run_trial,
    run_trials,
    score_success,
    summarize,
)
from visavoid.tasks.ground import MIN_PROGRESS_M, PROGRESS_SHARE, ground_success

#: (label, constant-policy options): the trivial policies that "collision-free" let pass
TRIVIAL = {"standstill": {"v_m_s": 0.0, "w_rad_s": 0.0}, "spin": {"v_m_s": 0.0, "w_rad_s": 0.8}}


@pytest.fixture(scope="module")
def scored():
    """Standstill, spin and the VFF expert from two office starts, 6 s each, scored."""
    starts = random_starts("office", 2, seed=7, world_seed=50_000)
    specs = [
        TrialSpec(
            policy=policy,
            world="office",
            world_seed=50_000,
            start=start,
            duration_s=6.0,
            seed=i,
            policy_options=options,
            label=label,
        )
        for i, start in enumerate(starts)
        for label, policy, options in (
            *((label, "constant", options) for label, options in TRIVIAL.items()),
            ("vff", "vff", {}),
        )
    ]
    return specs, run_trials(specs, workers=1, progress=False, reference=True)


def test_standstill_and_spin_never_succeed_though_collision_free(scored):
    _, results = scored
    table = summarize(results)
    for label in TRIVIAL:
        assert table[label]["collision_free"] == 1.0  # what the old headline counted
        assert table[label]["success"]["rate"] == 0.0
        assert table[label]["success"]["high"] < 0.7  # a real interval around 0 of 2
    spin = [r for r in results if r.spec.name == "spin"]
    assert all(r.distance_m < MIN_PROGRESS_M for r in spin)  # it turned, it did not drive
    # the expert itself drives well past the bar from every start
    vff = [r for r in results if r.spec.name == "vff"]
    assert all(r.success for r in vff)
    assert all(r.distance_m == pytest.approx(r.reference_distance_m) for r in vff)
    assert table["vff"]["success"] == rate(2, 2)


def test_every_result_is_scored_against_the_reference_from_its_own_start(scored):
    specs, results = scored
    refs = reference_specs(specs)
    assert len(refs) == 2  # one per distinct start, not one per policy
    assert {r.policy for r in refs} == {"vff"} and all(not r.policy_options for r in refs)
    distances = {r.spec.start: r.reference_distance_m for r in results}
    assert len(set(distances.values())) == 2  # two starts, two different bars
    for r in results:
        assert r.summary()["success"] is r.success
        assert r.reference_distance_m == distances[r.spec.start]


def test_three_quarter_speed_succeeds_and_quarter_speed_does_not():
    start = random_starts("office", 1, seed=3, world_seed=50_001)[0]

    def drive(speed):
        options = {} if speed is None else {"speed_m_s": speed}
        return run_trial(
            TrialSpec(
                policy="vff",
                world="office",
                world_seed=50_001,
                start=start,
                duration_s=6.0,
                policy_options=options,
            )
        )

    ref, fast, slow = drive(None), drive(0.15), drive(0.05)
    score_success([fast, slow], [ref])
    assert not fast.collided and not slow.collided
    assert fast.distance_m > PROGRESS_SHARE * ref.distance_m > slow.distance_m
    assert fast.success and not slow.success
    assert ground_success(True, 100.0, 1.0) is False  # a collision fails whatever the distance


def test_scoring_without_a_reference_from_that_start_is_an_error():
    a = run_trial(TrialSpec(policy="constant", world="corridor", duration_s=0.5))
    b = run_trial(TrialSpec(policy="constant", world="corridor", duration_s=0.5, start=1))
    with pytest.raises(ValueError, match="No reference trial from the start"):
        score_success([a], [b])
