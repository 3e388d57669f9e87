"""Belief propagation with leaky integrate-and-fire neurons (MRF paper, Sections III, IV.B).

Each grid node has two neurons, as in the paper: a ψ unit carrying the local classifier's
evidence as a spike rate (eq. 13), and a μ unit that integrates the ψ unit's spikes
(weight `w_ii`) and its grid neighbours' μ spikes (weight `w_ij`, 4 or 8 neighbours) and
fires by eq. 1, the linear-leak integrate-and-fire rule with integer potentials:

    Z+_t = Z_t + w_ii S^ψ_t + Σ_j w_ij S^μ_t,j - λ,     S^μ_t+1 = 1{Z+_t >= α}

A node's μ spike rate over the last `rate_window_steps` steps is its belief (eq. 14), and a
node is an obstacle when that rate is at least `label_rate` (the paper: "threshold the g_μ
terms once the network has converged"). The run stops once the labelling has not changed
for `settle_steps` steps, or after `max_steps`.

Reset (`reset`): eq. 1 resets a neuron that fires to 0 ("zero"), but then its rate under a
constant input x is `1 / ceil(α / x)`, a staircase, not eq. 2's ramp `x / α`. "subtract"
(default) subtracts α instead and keeps the rest (at most α - 1), which makes eq. 2 exact
on average. Either way the potential is floored at 0 (eq. 1 leaves a silent neuron's
potential falling without bound, so it could never answer its neighbours later).

Input coding (`input_coding`, eq. 13's g_ψ, which the paper fits but does not give):

- "balanced" (default): with eq. 2's ramp as g, the network's rate equation is
  `r_i = g(w_ii r^ψ_i + Σ_j w_ij r_j - λ, α)`. The ψ rate

      r^ψ_i = clip((α p_i - d_i w_ij / 2 + λ) / w_ii, 0, 1)     (d_i: i's neighbours)

  turns it into `r_i = clip(p_i + J Σ_j (r_j - 1/2), 0, 1)` with `J = w_ij / α`: the
  clipped-linear mean-field equation of eq. 4's Ising MRF with field `A_i = 2 p_i - 1`
  (write `r = (1 + m) / 2` in `m_i = tanh(A_i + J Σ_j m_j)` and clip tanh). A rate of 1/2
  then means "undecided", so labels follow `loopy_bp(association_potential(p),
  coupling=config.bp_coupling)`. Only excitatory weights exist, so evidence below
  `p = (d_i w_ij / 2 - λ) / α` (0.22 with the defaults) is clipped to a silent ψ unit.
- "probability": the ψ unit fires at the local probability itself, `r^ψ_i = p_i`. With the
  paper's weight ranges and subtractive reset this biases labels towards obstacle (a node
  of p = 0.3 among like neighbours fires at rate 1/2); with reset "zero" the μ units lock
  into firing every other step and the labels follow `p >= 0.5`, with less smoothing.

ψ spikes (`input_spikes`) are either "regular" (an integrator that adds `round(α r^ψ)` each
step and subtracts α when it fires, so the rate is exact, with a seeded random initial
phase per node) or "bernoulli" (each step a seeded coin with probability `r^ψ`).

Energy: every spike of every neuron (ψ and μ) costs `energy_per_spike_pj` (the paper's
hardware: 45 pJ).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from visavoid._validation import check_range
from visavoid.errors import ConfigError
from visavoid.mrf.belief_propagation import OFFSETS, _neighbour_sum

INPUT_CODINGS = ("balanced", "probability")
INPUT_SPIKES = ("regular", "bernoulli")
RESETS = ("subtract", "zero")


def _check(name: str, value, low, high, meaning: str, *, kind=int) -> None:
    """`check_range`, with the paper's meaning of the parameter appended to the message."""
    try:
        check_range("SpikingConfig", name, value, low, high, kind=kind)
    except ValueError as err:
        raise ConfigError(f"{err} {meaning}") from None


@dataclass(frozen=True)
class SpikingConfig:
    """Neuron parameters of the spiking BP network, in integer potential units.

    The weight and leak ranges are the paper's settings (Section IV.E) and are checked.

    Attributes:
        threshold: α, the firing threshold of every neuron (potential units).
        self_weight: w_ii, the weight of a node's ψ spike on its μ neuron; the paper sets it
            slightly below α (allowed: [0.8 α, α - 1]).
        neighbour_weight: w_ij, the weight of a neighbour's μ spike; 10-20 % of α.
        leak: λ, the linear decay subtracted every step; 5-10 % of α.
        neighbourhood: 4 or 8 neighbours per interior node. With 8, keep
            `8 * neighbour_weight - leak` below α (e.g. `neighbour_weight=0.1 α`), or a
            fully firing neighbourhood keeps a node without evidence firing at full rate.
        input_coding: "balanced" or "probability" (see the module docstring).
        input_spikes: "regular" or "bernoulli" ψ spike trains.
        reset: "subtract" (eq. 2 exact) or "zero" (eq. 1 as printed).
        label_rate: a node is an obstacle when its μ spike rate is at least this.
        hysteresis_spikes: an obstacle label is kept until the window's μ spike count
            falls more than this below `label_rate * rate_window_steps`.
        rate_window_steps: steps over which the μ spike rate (and so the label) is counted.
        settle_steps: stop once the labelling has been unchanged for this many steps.
        max_steps: steps at most.
        energy_per_spike_pj: energy of one spike, pJ (the paper's hardware: 45 pJ).

    >>> SpikingConfig().self_weight, SpikingConfig().neighbour_weight, SpikingConfig().leak
    (90, 15, 8)
    >>> SpikingConfig(leak=30)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    visavoid.errors.ConfigError: The 'leak' parameter of SpikingConfig ... range [5, 10]. ...
    """

    threshold: int = 100  # α: fire when the potential reaches this
    self_weight: int = 90  # w_ii: just below α, so evidence alone cannot fire every step
    neighbour_weight: int = 15  # w_ij: 15 % of α
    leak: int = 8  # λ: 8 % of α, subtracted every step
    neighbourhood: int = 4  # 4- or 8-connected grid
    input_coding: Literal["balanced", "probability"] = "balanced"
    input_spikes: Literal["regular", "bernoulli"] = "regular"
    reset: Literal["subtract", "zero"] = "subtract"
    label_rate: float = 0.5  # obstacle when the μ rate over the window is at least this
    hysteresis_spikes: int = 2  # an obstacle stays one until its count drops this far below
    rate_window_steps: int = 32  # window of the spike rate and the labelling
    settle_steps: int = 16  # settled: labelling unchanged for this many steps
    max_steps: int = 500  # give up settling after this many steps
    energy_per_spike_pj: float = 45.0  # the paper's hardware: 45 pJ per spike

    def __post_init__(self) -> None:
        check_range("SpikingConfig", "threshold", self.threshold, 10, kind=int)
        a = self.threshold
        _check(
            "self_weight",
            self.self_weight,
            -(-8 * a // 10),
            a - 1,
            f"It is the paper's w_ii, set slightly below the threshold alpha={a}; "
            f"e.g. self_weight={round(0.9 * a)}.",
        )
        _check(
            "neighbour_weight",
            self.neighbour_weight,
            -(-a // 10),
            a // 5,
            f"It is the paper's w_ij, 10-20 % of the threshold alpha={a}; "
            f"e.g. neighbour_weight={round(0.15 * a)}.",
        )
        _check(
            "leak",
            self.leak,
            -(-5 * a // 100),
            a // 10,
            f"It is the paper's decay lambda, 5-10 % of the threshold alpha={a}; "
            f"e.g. leak={round(0.08 * a)}.",
        )
        if self.neighbourhood not in OFFSETS or isinstance(self.neighbourhood, bool):
            raise ConfigError(
                "The 'neighbourhood' parameter of SpikingConfig must be 4 or 8 (the paper's "
                f"4- or 8-way connectivity). Got {self.neighbourhood!r} instead."
            )
        for name, choices in (
            ("input_coding", INPUT_CODINGS),
            ("input_spikes", INPUT_SPIKES),
            ("reset", RESETS),
        ):
            if getattr(self, name) not in choices:
                raise ConfigError(
                    f"The {name!r} parameter of SpikingConfig must be one of "
                    f"{choices}. Got {getattr(self, name)!r} instead."
                )
        _check(
            "label_rate",
            self.label_rate,
            0.0,
            1.0,
            "It is the spike rate at which a node is labelled obstacle.",
            kind=(int, float),
        )
        check_range("SpikingConfig", "rate_window_steps", self.rate_window_steps, 1, kind=int)
        check_range(
            "SpikingConfig",
            "hysteresis_spikes",
            self.hysteresis_spikes,
            0,
            self.rate_window_steps,
            kind=int,
        )
        check_range("SpikingConfig", "settle_steps", self.settle_steps, 1, kind=int)
        low = self.rate_window_steps + self.settle_steps
        if not isinstance(self.max_steps, int) or self.max_steps < low:
            raise ConfigError(
                f"Got {self.max_steps!r} for `max_steps`, {self.rate_window_steps} for "
                f"`rate_window_steps` and {self.settle_steps} for `settle_steps`; max_steps "
                f"must be an int of at least rate_window_steps + settle_steps = {low}."
            )
        check_range("SpikingConfig", "energy_per_spike_pj", self.energy_per_spike_pj, 0.0)

    @property
    def bp_coupling(self) -> float:
        """`J = w_ij / α`, nats: the eq. 4 coupling that "balanced" coding implements.

        Give it to `loopy_bp` to compare labels. Spike rates are clipped mean-field values
        `(1 + m) / 2` (m: the expected label), not BP marginals, so only labels compare.
        """
        return self.neighbour_weight / self.threshold

    def input_rates(self, probability) -> np.ndarray:
        """ψ spike rates (eq. 13's g_ψ) of local probabilities.

        Args:
            probability: (H, W) local P(obstacle), in [0, 1].

        Returns:
            (H, W) float64 ψ rates in [0, 1], spikes per step.
        """
        p = np.asarray(probability, dtype=np.float64)
        if self.input_coding == "probability":
            return p.copy()
        degree = _neighbour_sum(np.ones(p.shape), self.neighbourhood)
        current = self.threshold * p - degree * self.neighbour_weight / 2 + self.leak
        return np.clip(current / self.self_weight, 0.0, 1.0)


@dataclass(frozen=True)
class SpikingResult:
    """A run of the spiking BP network on an HxW grid for T steps.

    Attributes:
        labels: (H, W) bool, True = obstacle: μ rate over the last window >= `label_rate`.
        rates: (H, W) float64 μ spike rate over the last `rate_window_steps` steps.
        spikes: (T, H, W) uint8 μ spikes of each node at each step (0 or 1).
        input_spikes: (T, H, W) uint8 ψ spikes of each node at each step.
        potentials: (T, H, W) int32 μ membrane potential after each step (after reset).
        input_rates: (H, W) float64 target ψ rates, spikes per step (`input_rates`).
        n_steps: T, the steps run.
        settled: whether the labelling was unchanged for `settle_steps` steps.
        n_spikes: spikes of all neurons (ψ and μ) over the run.
        energy_pj: `n_spikes * energy_per_spike_pj`, pJ.

    >>> p = np.full((3, 4), 0.05)
    >>> p[:, 2:] = 0.95
    >>> r = run_spiking(p, seed=0)
    >>> r.labels.astype(int).tolist(), r.settled, r.energy_pj == 45.0 * r.n_spikes
    ([[0, 0, 1, 1], [0, 0, 1, 1], [0, 0, 1, 1]], True, True)
    """

    labels: np.ndarray
    rates: np.ndarray
    spikes: np.ndarray
    input_spikes: np.ndarray
    potentials: np.ndarray
    input_rates: np.ndarray
    n_steps: int
    settled: bool
    n_spikes: int
    energy_pj: float

    @property
    def spike_counts(self) -> np.ndarray:
        """(T, H, W) int64 cumulative μ spikes of each node up to and including each step."""
        return np.cumsum(self.spikes, axis=0, dtype=np.int64)


def run_spiking(
    probability, config: SpikingConfig | None = None, *, seed: int | np.random.Generator = 0
) -> SpikingResult:
    """Run the spiking BP network on local obstacle probabilities until its labels settle.

    Every step updates all neurons at once (vectorised over the grid; the only loop is
    over time), as one clock cycle of the paper's hardware.

    Args:
        probability: (H, W) local classifier P(obstacle) per node, in [0, 1]
            (eq. 8's ψ = σ(θᵀX)).
        config: neuron parameters; `SpikingConfig()` by default.
        seed: seed or generator of the ψ spike trains (initial phases for "regular",
            the coins for "bernoulli"). The same seed gives the same run.

    Returns:
        `SpikingResult` with labels, rates, spikes, potentials, steps and energy.

    Raises:
        ValueError: `probability` is not a non-empty 2-D array of values in [0, 1].
    """
    cfg = SpikingConfig() if config is None else config
    p = np.asarray(probability, dtype=np.float64)
    if p.ndim != 2 or 0 in p.shape:
        raise ValueError(
            f"probability must be a non-empty (H, W) array; got shape {p.shape}. Reshape a "
            "flat vector to the grid, e.g. probability.reshape(H, W)."
        )
    if np.isnan(p).any() or p.min() < 0 or p.max() > 1:
        raise ValueError(
            f"probability must lie in [0, 1]; got values in [{float(np.nanmin(p))!r}, "
            f"{float(np.nanmax(p))!r}]{' and NaN' if np.isnan(p).any() else ''}. Pass the "
            "local classifier's P(obstacle), e.g. sigmoid(X @ theta)."
        )
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    alpha, shape, n_max, nbhd = cfg.threshold, p.shape, cfg.max_steps, cfg.neighbourhood
    rate_psi = cfg.input_rates(p)
    if cfg.input_spikes == "regular":
        current_psi = np.rint(alpha * rate_psi).astype(np.int32)
        z_psi = rng.integers(0, alpha, shape, dtype=np.int32)  # random phase per node
    spikes = np.zeros((n_max, *shape), dtype=np.uint8)
    spikes_psi = np.zeros((n_max, *shape), dtype=np.uint8)
    potentials = np.zeros((n_max, *shape), dtype=np.int32)
    z = np.zeros(shape, dtype=np.int32)
    s = np.zeros(shape, dtype=np.int32)  # μ spikes of the previous step
    window = np.zeros(shape, dtype=np.int32)  # μ spikes over the last rate_window_steps
    n_window, need = cfg.rate_window_steps, cfg.label_rate * cfg.rate_window_steps
    labels = np.zeros(shape, dtype=bool)
    unchanged, settled, t = 0, False, 0
    for t in range(n_max):
        if cfg.input_spikes == "regular":
            z_psi += current_psi
            s_psi = z_psi >= alpha
            z_psi -= alpha * s_psi
        else:
            s_psi = rng.random(shape) < rate_psi
        # eq. 1: integrate the ψ spike and the neighbours' μ spikes of the last step, leak.
        drive = cfg.self_weight * s_psi + cfg.neighbour_weight * _neighbour_sum(s, nbhd)
        z_plus = z + drive - cfg.leak
        fired = z_plus >= alpha
        if cfg.reset == "subtract":  # keep the rest, saturating at α - 1 (rate 1 at most)
            z = np.clip(z_plus - alpha * fired, 0, alpha - 1).astype(np.int32)
        else:
            z = np.where(fired, 0, np.maximum(z_plus, 0)).astype(np.int32)
        s = fired.astype(np.int32)
        spikes[t], spikes_psi[t], potentials[t] = fired, s_psi, z
        window += s
        if t >= n_window:
            window -= spikes[t - n_window]
        if t + 1 >= n_window:
            new_labels = window >= np.where(labels, need - cfg.hysteresis_spikes, need) - 1e-9
            unchanged = unchanged + 1 if np.array_equal(new_labels, labels) else 0
            labels = new_labels
            if unchanged >= cfg.settle_steps:
                settled = True
                break
    n_steps = t + 1
    spikes, spikes_psi = spikes[:n_steps], spikes_psi[:n_steps]
    n_spikes = int(spikes.sum(dtype=np.int64) + spikes_psi.sum(dtype=np.int64))
    return SpikingResult(
        labels=labels,
        rates=window / n_window,
        spikes=spikes,
        input_spikes=spikes_psi,
        potentials=potentials[:n_steps],
        input_rates=rate_psi,
        n_steps=n_steps,
        settled=settled,
        n_spikes=n_spikes,
        energy_pj=n_spikes * cfg.energy_per_spike_pj,
    )
