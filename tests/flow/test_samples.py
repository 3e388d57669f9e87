"""Flow-sample collection: expert episodes, storage, the paper's filters and mirroring."""

from __future__ import annotations

import numpy as np
import pytest

from visavoid.data import Recorder
from visavoid.errors import DatasetError
from visavoid.flow.optical_flow import FlowConfig, mirror_features
from visavoid.flow.samples import (
    MODE_DRIVE,
    RECOVERY_LEFT,
    RECOVERY_NONE,
    RECOVERY_RIGHT,
    EpisodeSpec,
    FlowSamples,
    SampleFilter,
    collect,
    collect_episode,
    concat_samples,
    load_flow_samples,
    plan_episodes,
    sample_meta,
    usable,
    write_episode,
)
from visavoid.robot.specs import PioneerConfig

DIS = FlowConfig(backend="dis")


@pytest.fixture(scope="module")
def episodes():
    specs = [
        EpisodeSpec(
            world="office",
            world_seed=0,
            start=s,
            seconds=6.0,
            strength=0.25,
            side=side,
            flow=DIS,
            seed=s,
        )
        for s, side in ((0, "left"), (1, "right"))
    ]
    return specs, [samples for _, samples in collect(specs, workers=1)]


def test_episode_samples_at_the_sample_rate_with_expert_labels(episodes):
    specs, results = episodes
    for samples in results:
        n = len(samples["t_s"])
        onsets = int((samples["mode"] == 1).sum())  # fail-safe onsets are sampled too
        assert 17 <= n <= 18 + onsets or samples["collided"][0]
        assert samples["features"].shape == (n, 1536) and np.isfinite(samples["features"]).all()
        assert np.all(np.abs(samples["heading_deg_s"]) <= 15.0 + 1e-4)
        assert np.all(np.diff(samples["t_s"]) > 0) and np.diff(samples["t_s"]).max() < 0.45
        driving = samples["mode"] == MODE_DRIVE
        assert np.allclose(samples["speed_m_s"][driving], 0.2, atol=1e-6)
    again = collect_episode(specs[0])
    np.testing.assert_array_equal(again["features"], results[0]["features"])


def test_filters_follow_the_paper():
    s = {
        "speed_m_s": np.array([0.2, 0.1, 0.2, 0.2, 0.2]),
        "rotation_deg_s": np.array([5.0, 0.0, 40.0, 0.0, 0.0]),
        "unmatched": np.array([10, 10, 10, 151, 10]),
        "mode": np.array([0, 0, 0, 0, 1]),
    }
    np.testing.assert_array_equal(usable(s), [True, False, False, False, False])
    np.testing.assert_array_equal(usable(s, recovery=True), [True, False, False, False, True])
    assert usable(s, SampleFilter(max_unmatched=200)).sum() == 2


def test_stored_samples_load_filtered_and_mirrored(tmp_path, episodes):
    specs, results = episodes
    with Recorder(tmp_path, sample_meta(PioneerConfig(), DIS, 3.0)) as rec:
        for spec, samples in zip(specs, results, strict=True):
            write_episode(rec, spec, samples)
    plain = load_flow_samples(tmp_path, mirror=False)
    kept = sum(int(usable(r).sum()) for r in results)
    assert len(plain.y) == kept == plain.counts["kept"]
    both = load_flow_samples(tmp_path)
    n = len(plain.y)
    assert len(both.y) == 2 * n
    np.testing.assert_array_equal(both.X[n:], mirror_features(plain.X))
    np.testing.assert_array_equal(both.y[n:], -plain.y)
    np.testing.assert_array_equal(mirror_features(both.X[n:]), both.X[:n])  # an involution
    rec = load_flow_samples(tmp_path, recovery=True)
    first = rec.recovery[: len(rec.y) // 2]
    mirrored = rec.recovery[len(rec.y) // 2 :]
    np.testing.assert_array_equal(mirrored[first == RECOVERY_LEFT], RECOVERY_RIGHT)
    assert set(np.unique(rec.recovery)) <= {RECOVERY_NONE, RECOVERY_LEFT, RECOVERY_RIGHT}
    with pytest.raises(DatasetError, match="not an optical-flow sample dataset"):
        from tests.data._record_forever import record_dataset

        load_flow_samples(record_dataset(tmp_path / "other", [2]))


def test_plan_covers_the_twelve_strengths_on_both_walls():
    specs = plan_episodes(25, starts_per_world=8, seed=3)
    draws = {(s.strength, s.side) for s in specs[:24]}
    assert len(draws) == 24  # 12 strengths x 2 walls, each once
    assert (specs[24].strength, specs[24].side) == (0.0, None)  # every 25th: plain VFF
    assert [s.world_seed for s in specs[::8]] == [0, 1, 2, 3]
    assert plan_episodes(25, seed=3) == specs
    assert plan_episodes(25, seed=4) != specs


def test_concatenated_sets_keep_their_episodes_apart():
    def part(episodes, value):
        n = len(episodes)
        s = FlowSamples(
            np.full((n, 1536), value, np.float32),
            np.full(n, value, np.float32),
            np.zeros(n, np.uint8),
            np.asarray(episodes, np.int32),
        )
        s.counts = {"recorded": n, "kept": n, "samples": n}
        return s

    one = part([0, 0, 3], 1.0)
    both = concat_samples([one, part([0, 1], 2.0)])
    np.testing.assert_array_equal(both.episode, [0, 0, 3, 4, 5])  # offset past episode 3
    np.testing.assert_array_equal(both.y, [1, 1, 1, 2, 2])
    assert both.X.shape == (5, 1536) and both.counts["samples"] == 5
    assert concat_samples([one]) is one
