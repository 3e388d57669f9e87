"""The spiking BP network: eq. 1 step by step, agreement with loopy BP, smoothing, settling,
energy, seeds and the config's checks."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_array_equal
from scipy.ndimage import gaussian_filter

from visavoid.mrf.belief_propagation import association_potential, loopy_bp
from visavoid.mrf.spiking import SpikingConfig, run_spiking


def smooth_probabilities(seed, shape=(24, 32), *, gain=4.0, noise=0.0, sigma_px=3.0):
    """A random smooth obstacle map: sigmoid(gain * (smoothed noise + white noise))."""
    rng = np.random.default_rng(seed)
    field = gaussian_filter(rng.normal(size=shape), sigma_px, mode="reflect")
    field = field / field.std() + noise * rng.normal(size=shape)
    return 1.0 / (1.0 + np.exp(-gain * field))


def bp_labels(p, cfg):
    return loopy_bp(
        association_potential(p), coupling=cfg.bp_coupling, neighbourhood=cfg.neighbourhood
    ).labels


def reference_run(cfg, input_spikes):
    """Eq. 1 node by node in plain Python, driven by the recorded ψ spikes."""
    n_steps, rows, cols = input_spikes.shape
    offsets = [(0, 1), (0, -1), (1, 0), (-1, 0)]
    if cfg.neighbourhood == 8:
        offsets += [(1, 1), (-1, -1), (1, -1), (-1, 1)]
    z = [[0] * cols for _ in range(rows)]
    s = [[0] * cols for _ in range(rows)]
    spikes, potentials = [], []
    for t in range(n_steps):
        new_s = [[0] * cols for _ in range(rows)]
        for y in range(rows):
            for x in range(cols):
                total = z[y][x] + cfg.self_weight * int(input_spikes[t, y, x]) - cfg.leak
                for dy, dx in offsets:
                    if 0 <= y + dy < rows and 0 <= x + dx < cols:
                        total += cfg.neighbour_weight * s[y + dy][x + dx]
                fired = total >= cfg.threshold
                new_s[y][x] = int(fired)
                if cfg.reset == "subtract":
                    rest = total - cfg.threshold if fired else total
                    z[y][x] = min(max(rest, 0), cfg.threshold - 1)
                else:
                    z[y][x] = 0 if fired else max(total, 0)
        s = new_s
        spikes.append([row[:] for row in s])
        potentials.append([row[:] for row in z])
    return np.array(spikes), np.array(potentials)


@pytest.mark.parametrize("reset", ["subtract", "zero"])
@pytest.mark.parametrize("neighbourhood", [4, 8])
def test_vectorised_step_equals_eq_1_node_by_node(reset, neighbourhood):
    cfg = SpikingConfig(reset=reset, neighbourhood=neighbourhood, neighbour_weight=10)
    p = np.random.default_rng(0).uniform(0.0, 1.0, (5, 6))
    run = run_spiking(p, cfg, seed=1)
    spikes, potentials = reference_run(cfg, run.input_spikes)
    assert_array_equal(run.spikes, spikes)
    assert_array_equal(run.potentials, potentials)
    assert 0 < run.spikes.mean() < 1  # the comparison is not vacuous


def test_labels_agree_with_bp_map_labels_on_random_smooth_grids():
    cfg = SpikingConfig()
    agreement = []
    for seed in range(6):
        for gain, noise in ((4.0, 0.0), (2.0, 1.0)):
            p = smooth_probabilities(seed, gain=gain, noise=noise)
            run = run_spiking(p, cfg, seed=seed)
            assert run.settled
            agreement.append(np.mean(run.labels == bp_labels(p, cfg)))
    # Measured: mean 0.98, lowest 0.95 (docs/mrf-notes.md).
    assert np.mean(agreement) >= 0.95
    assert min(agreement) >= 0.9


def test_noisy_inputs_are_smoothed_towards_bp():
    # On noisy maps, the spiking labels are closer to BP's than the local labels p >= 0.5 are.
    cfg = SpikingConfig()
    spiking, local = [], []
    for seed in range(6):
        p = smooth_probabilities(seed, gain=2.0, noise=1.0)
        bp = bp_labels(p, cfg)
        spiking.append(np.mean(run_spiking(p, cfg, seed=seed).labels == bp))
        local.append(np.mean((p >= 0.5) == bp))
    assert np.mean(spiking) >= np.mean(local) + 0.01


@pytest.mark.parametrize("neighbourhood", [4, 8])
def test_isolated_noisy_nodes_are_smoothed_away(neighbourhood):
    cfg = SpikingConfig(neighbourhood=neighbourhood, neighbour_weight=10 + 5 * (neighbourhood == 4))
    false_positive = np.full((9, 9), 0.1)
    false_positive[4, 4] = 0.7  # the local classifier alone says obstacle
    run = run_spiking(false_positive, cfg, seed=0)
    assert not run.labels.any()
    hole = np.full((9, 9), 0.9)
    hole[4, 4] = 0.3  # the local classifier alone says clear
    run = run_spiking(hole, cfg, seed=0)
    assert run.labels.all()
    assert run.rates[4, 4] < run.rates[1:-1, 1:-1].max()  # filled in, but less sure


def test_balanced_coding_is_centred_and_probability_coding_favours_obstacles():
    weak_clear = np.full((10, 10), 0.35)
    weak_obstacle = np.full((10, 10), 0.65)
    balanced = SpikingConfig()
    assert not run_spiking(weak_clear, balanced).labels.any()
    assert run_spiking(weak_obstacle, balanced).labels.all()
    biased = SpikingConfig(input_coding="probability")
    assert run_spiking(weak_clear, biased).labels[2:-2, 2:-2].all()


def test_rates_and_labels_come_from_the_last_window():
    cfg = SpikingConfig()
    p = smooth_probabilities(2, gain=2.0, noise=1.0)
    run = run_spiking(p, cfg, seed=0)
    n = cfg.rate_window_steps
    assert run.spikes.shape == run.potentials.shape == (run.n_steps, *p.shape)
    assert run.spikes.dtype == np.uint8 and run.potentials.dtype == np.int32
    assert_array_equal(run.rates, run.spikes[-n:].mean(axis=0))
    assert_array_equal(run.spike_counts[-1], run.spikes.sum(axis=0))
    assert ((run.potentials >= 0) & (run.potentials < cfg.threshold)).all()
    # Labels: rate >= label_rate, or kept within the hysteresis band.
    assert (run.labels >= (run.rates >= cfg.label_rate)).all()
    assert (run.labels <= (run.rates >= cfg.label_rate - cfg.hysteresis_spikes / n)).all()


def test_regular_input_spikes_have_the_exact_rate():
    p = np.linspace(0.0, 1.0, 20).reshape(4, 5)
    cfg = SpikingConfig(input_coding="probability", settle_steps=400, max_steps=432)
    run = run_spiking(p, cfg, seed=3)
    assert run.n_steps >= 400
    rate = run.input_spikes.mean(axis=0)
    assert np.abs(rate - np.rint(100 * p) / 100).max() <= 1 / run.n_steps
    assert_array_equal(run.input_rates, p)


def test_bernoulli_input_spikes_follow_the_rate_and_the_seed():
    p = np.linspace(0.1, 0.9, 12).reshape(3, 4)
    cfg = SpikingConfig(input_spikes="bernoulli", settle_steps=400, max_steps=432)
    run = run_spiking(p, cfg, seed=4)
    assert np.abs(run.input_spikes.mean(axis=0) - run.input_rates).max() < 0.08
    again = run_spiking(p, cfg, seed=4)
    assert_array_equal(again.input_spikes, run.input_spikes)
    assert not np.array_equal(run_spiking(p, cfg, seed=5).input_spikes, run.input_spikes)


def test_same_seed_gives_the_same_run_and_another_seed_another():
    p = smooth_probabilities(3, gain=2.0, noise=1.0)
    a, b = run_spiking(p, seed=7), run_spiking(p, seed=np.random.default_rng(7))
    assert_array_equal(a.spikes, b.spikes)
    assert_array_equal(a.potentials, b.potentials)
    assert a.n_spikes == b.n_spikes and a.n_steps == b.n_steps
    c = run_spiking(p, seed=8)
    assert not np.array_equal(a.spikes[: c.n_steps], c.spikes[: a.n_steps])
    assert np.mean(a.labels == c.labels) > 0.95  # the phases differ, the answer hardly


def test_energy_is_spikes_times_energy_per_spike():
    p = smooth_probabilities(4)
    run = run_spiking(p, SpikingConfig(energy_per_spike_pj=30.0), seed=0)
    n = int(run.spikes.sum()) + int(run.input_spikes.sum())
    assert run.n_spikes == n > 0
    assert run.energy_pj == pytest.approx(30.0 * n)
    assert run_spiking(p, seed=0).energy_pj == pytest.approx(45.0 * run_spiking(p, seed=0).n_spikes)


def test_clear_input_spikes_little_and_settles_early():
    clear = run_spiking(np.full((6, 8), 0.05), seed=0)
    assert clear.settled and clear.n_spikes == 0 and not clear.labels.any()
    cfg = SpikingConfig()
    assert clear.n_steps == cfg.rate_window_steps + cfg.settle_steps - 1


def test_settles_after_a_full_window_and_the_settle_steps():
    # The first full window changes the labels (all obstacle); 16 unchanged steps follow.
    cfg = SpikingConfig(rate_window_steps=32, settle_steps=16, max_steps=48)
    run = run_spiking(np.full((4, 4), 0.95), cfg, seed=0)
    assert run.settled and run.n_steps == 48 and run.labels.all()


def test_stops_at_max_steps_when_the_labelling_keeps_changing():
    # Undecided nodes (p = 0.5) with random input spikes keep crossing the labelling rate.
    cfg = SpikingConfig(input_spikes="bernoulli", max_steps=200)
    run = run_spiking(np.full((6, 8), 0.5), cfg, seed=0)
    assert not run.settled and run.n_steps == 200 and len(run.spikes) == 200


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(self_weight=100), r"'self_weight' .* \[80, 99\]\. Got 100 instead\. It is the "
                                r"paper's w_ii, set slightly below the threshold alpha=100; "
                                r"e\.g\. self_weight=90"),
        (dict(neighbour_weight=25), r"'neighbour_weight' .* \[10, 20\]\. Got 25 .*10-20 % of "
                                    r"the threshold alpha=100; e\.g\. neighbour_weight=15"),
        (dict(leak=3), r"'leak' .* \[5, 10\]\. Got 3 .*5-10 % of the threshold alpha=100; "
                       r"e\.g\. leak=8"),
        (dict(threshold=1000), r"'self_weight' .* \[800, 999\]\. Got 90 .*e\.g\. self_weight=900"),
        (dict(neighbourhood=6), r"'neighbourhood' .* must be 4 or 8 .*Got 6"),
        (dict(reset="floor"), r"'reset' .* one of \('subtract', 'zero'\)\. Got 'floor'"),
        (dict(max_steps=40), r"Got 40 for `max_steps`, 32 for `rate_window_steps` and 16 for "
                             r"`settle_steps`; max_steps must be .* at least .* = 48"),
        (dict(label_rate=1.5), r"'label_rate' .* \[0.0, 1.0\]\. Got 1.5"),
    ],
)  # fmt: skip
def test_invalid_config_raises_naming_the_value_and_the_fix(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SpikingConfig(**kwargs)


@pytest.mark.parametrize(
    ("field", "low", "high"),
    [("self_weight", 160, 199), ("neighbour_weight", 20, 40), ("leak", 10, 20)],
)
def test_config_takes_the_paper_ranges_up_to_their_limits_and_not_beyond(field, low, high):
    """The ranges scale with the threshold (alpha = 200 here): both ends are taken and
    kept, one past either end is refused, naming the range."""
    base = dict(threshold=200, self_weight=180, neighbour_weight=30, leak=15)
    for value in (low, high):
        assert getattr(SpikingConfig(**{**base, field: value}), field) == value
    for value in (low - 1, high + 1):
        with pytest.raises(ValueError, match=rf"'{field}' .* \[{low}, {high}\]\. Got {value} "):
            SpikingConfig(**{**base, field: value})


def test_input_errors_say_how_to_fix_them():
    with pytest.raises(ValueError, match=r"must lie in \[0, 1\]; got values in \[-0.5, 0.5\]"):
        run_spiking(np.array([[-0.5, 0.5]]))
    with pytest.raises(ValueError, match=r"shape \(6,\)\. Reshape"):
        run_spiking(np.zeros(6))
