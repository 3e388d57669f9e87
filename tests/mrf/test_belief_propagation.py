"""Loopy BP on the grid Ising MRF against exact enumeration, the per-node loop and the paper's
update (eqs. 8-12)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from visavoid.errors import ConvergenceWarning
from visavoid.mrf.belief_propagation import (
    association_potential,
    exact_inference,
    grid_edges,
    loopy_bp,
    loopy_bp_naive,
)


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


def blocks(shape=(12, 16), p_obstacle=0.95, p_clear=0.05):
    """A typical local-classifier map: clear ground with two confident obstacle blocks."""
    p = np.full(shape, p_clear)
    p[2:7, 3:7] = p_obstacle
    p[5:11, 10:15] = p_obstacle
    return p


def half_logit(p):
    """The unary field whose single-node marginal is p: sigma(2 h) = p."""
    return 0.5 * np.log(p / (1.0 - p))


@pytest.mark.parametrize("shape", [(1, 10), (10, 1)], ids=["row", "column"])
def test_bp_is_exact_on_a_chain(shape):
    h = np.random.default_rng(0).normal(0, 1.0, shape)
    bp = loopy_bp(h, coupling=0.8, tol=1e-13)
    exact = exact_inference(h, coupling=0.8)
    assert bp.converged
    assert_allclose(bp.marginals, exact.marginals, rtol=0, atol=1e-10)
    assert_array_equal(bp.labels, exact.marginals > 0.5)


@pytest.mark.parametrize("neighbourhood", [4, 8])
@pytest.mark.parametrize("shape", [(3, 3), (4, 4)], ids=["3x3", "4x4"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bp_is_close_to_exact_on_small_loopy_grids(shape, neighbourhood, seed):
    # Loopy BP is approximate on loops; weak coupling keeps it close (measured <= 2e-3).
    h = np.random.default_rng(seed).normal(0, 1.0, shape)
    bp = loopy_bp(h, coupling=0.1, neighbourhood=neighbourhood)
    exact = exact_inference(h, coupling=0.1, neighbourhood=neighbourhood)
    assert bp.converged
    assert_allclose(bp.marginals, exact.marginals, rtol=0, atol=0.02)
    # ... and not trivially so: BP is much closer to exact than the local marginals are.
    bp_error = np.abs(bp.marginals - exact.marginals).max()
    assert bp_error < 0.2 * np.abs(_sigmoid(2 * h) - exact.marginals).max()


@pytest.mark.parametrize(("neighbourhood", "atol"), [(4, 1e-6), (8, 1e-4)])
def test_bp_error_vanishes_with_the_coupling(neighbourhood, atol):
    # Loop corrections shrink fast with J: measured 1.3e-7 (4) and 2.4e-5 (8) at J = 0.02.
    for seed in range(3):
        h = np.random.default_rng(seed).normal(0, 1.0, (4, 4))
        bp = loopy_bp(h, coupling=0.02, neighbourhood=neighbourhood, tol=1e-12)
        exact = exact_inference(h, coupling=0.02, neighbourhood=neighbourhood)
        assert_allclose(bp.marginals, exact.marginals, rtol=0, atol=atol)


@pytest.mark.parametrize("neighbourhood", [4, 8])
@pytest.mark.parametrize("seed", range(4))
def test_map_labels_agree_with_exact_for_strong_unaries(neighbourhood, seed):
    rng = np.random.default_rng(seed)
    h = rng.choice([-1.0, 1.0], (4, 4)) * rng.uniform(1.0, 2.0, (4, 4))
    exact = exact_inference(h, coupling=0.3, neighbourhood=neighbourhood)
    for method in ("sum-product", "max-product"):
        bp = loopy_bp(h, coupling=0.3, neighbourhood=neighbourhood, method=method, damping=0.3)
        assert_array_equal(bp.labels, exact.labels, err_msg=method)


def test_max_product_finds_the_exact_map_where_neighbours_overrule_a_node():
    h = np.full((3, 3), 0.4)
    h[1, 1] = -1.0  # alone it says clear; its 4 neighbours say obstacle
    exact = exact_inference(h, coupling=0.5)
    bp = loopy_bp(h, coupling=0.5, method="max-product")
    assert exact.labels.all()  # the MAP labelling fills the hole
    assert_array_equal(bp.labels, exact.labels)
    assert not loopy_bp(h, coupling=0.0, method="max-product").labels[1, 1]


def test_zero_coupling_gives_the_local_marginals():
    h = np.random.default_rng(3).normal(0, 2.0, (5, 7))
    bp = loopy_bp(h, coupling=0.0)
    assert bp.converged and bp.n_iter == 1
    assert_allclose(bp.marginals, _sigmoid(2 * h), rtol=1e-12)


@pytest.mark.parametrize("method", ["sum-product", "max-product"])
@pytest.mark.parametrize("neighbourhood", [4, 8])
@pytest.mark.parametrize("damping", [0.0, 0.5])
def test_vectorised_bp_equals_the_per_node_loop(method, neighbourhood, damping):
    h = np.random.default_rng(4).normal(0, 1.0, (5, 6))
    kw = dict(coupling=0.4, neighbourhood=neighbourhood, method=method, damping=damping)
    fast, slow = loopy_bp(h, **kw, max_iter=300), loopy_bp_naive(h, **kw, max_iter=300)
    assert fast.n_iter == slow.n_iter
    assert fast.converged == slow.converged
    assert_allclose(fast.beliefs, slow.beliefs, rtol=0, atol=1e-10)


def test_strong_coupling_uses_the_log_sum_exp_form():
    # tanh(J) rounds to 1 above J = 19: the vectorised BP must still give finite messages.
    h = np.random.default_rng(5).normal(0, 1.0, (3, 4))
    fast, slow = loopy_bp(h, coupling=25.0), loopy_bp_naive(h, coupling=25.0)
    assert np.isfinite(fast.beliefs).all()
    assert_allclose(fast.beliefs, slow.beliefs, atol=1e-9)


def test_damping_keeps_the_fixed_point_and_slows_convergence():
    h = np.random.default_rng(6).normal(0, 1.0, (8, 9))
    plain = loopy_bp(h, coupling=0.3, tol=1e-10)
    damped = loopy_bp(h, coupling=0.3, tol=1e-10, damping=0.6)
    assert plain.converged and damped.converged
    assert damped.n_iter > plain.n_iter
    assert_allclose(damped.marginals, plain.marginals, atol=1e-8)


def test_bp_smooths_an_isolated_node():
    p = np.full((7, 7), 0.1)
    p[3, 3] = 0.7  # a weak false positive among confident clear nodes
    local = association_potential(p)
    assert loopy_bp(local, coupling=0.0).labels[3, 3]
    smoothed = loopy_bp(local, coupling=0.15)
    assert not smoothed.labels.any()


def test_warns_with_advice_when_not_converged():
    h = np.random.default_rng(7).normal(0, 1.0, (6, 6))
    with pytest.warns(ConvergenceWarning, match=r"max_iter=2 .*Raise max_iter, add damping"):
        result = loopy_bp(h, coupling=0.5, max_iter=2)
    assert not result.converged and result.n_iter == 2
    assert result.max_change >= 1e-6


def test_grid_edges_count_and_are_unique():
    for neighbourhood, expected in ((4, 4 * 4 + 3 * 5), (8, 4 * 4 + 3 * 5 + 2 * 3 * 4)):
        edges = grid_edges((4, 5), neighbourhood)
        assert len(edges) == expected
        assert len({tuple(e) for e in edges.tolist()}) == expected
        rows, cols = np.divmod(edges, 5)
        assert (np.abs(np.diff(rows, axis=1)) <= 1).all()
        assert (np.abs(np.diff(cols, axis=1)) <= 1).all()


# --- the paper's update, eqs. 8-12 -----------------------------------------------------


def test_paper_update_matches_its_closed_form():
    # Two nodes, one neighbour each: log mu = log psi + w log mu, so mu = psi ** (1 / (1 - w)).
    p = np.array([[0.9, 0.9]])
    result = loopy_bp(half_logit(p), coupling=0.2, method="paper", tol=1e-12)
    assert result.converged
    assert_allclose(result.marginals, 0.9 ** (1 / 0.8), rtol=1e-9)


def test_paper_update_floors_at_epsilon():
    p = np.array([[1e-6, 0.95, 0.95]])
    result = loopy_bp(half_logit(p), coupling=0.1, method="paper", epsilon=1e-3)
    assert result.marginals[0, 0] == pytest.approx(1e-3)  # eq. 11's max(log eps, ...)
    assert result.marginals.min() >= 1e-3 - 1e-15


def test_paper_update_agrees_with_standard_bp_on_typical_inputs():
    # Confident blocks and weak coupling: the labels are the same.
    rng = np.random.default_rng(8)
    p = np.clip(blocks() + rng.normal(0, 0.02, (12, 16)), 0.01, 0.99)
    h = half_logit(p)
    paper = loopy_bp(h, coupling=0.05, method="paper")
    standard = loopy_bp(h, coupling=0.05)
    assert paper.converged and standard.converged
    assert_array_equal(paper.labels, standard.labels)
    assert paper.labels.sum() == 20 + 30


def test_paper_update_differs_where_documented():
    h = half_logit(blocks())
    standard = loopy_bp(h, coupling=0.1)
    paper = loopy_bp(h, coupling=0.1, method="paper")
    # 1. mu never exceeds the local evidence psi (eqs. 9, 12 only multiply by mu_j <= 1) ...
    assert (paper.marginals <= _sigmoid(2 * h) + 1e-12).all()
    # 2. ... so it never adds an obstacle; it erodes obstacles from their edges (a clear
    #    neighbour contributes w log mu_j, about w log 0.05), where standard BP keeps them.
    assert not (paper.labels & ~standard.labels).any()
    assert_array_equal(standard.labels, blocks() > 0.5)
    eroded = standard.labels & ~paper.labels
    assert (
        eroded[[2, 2, 6, 6], [3, 6, 3, 6]].all() and eroded[[5, 5, 10, 10], [10, 14, 10, 14]].all()
    )
    assert paper.labels[6:10, 10:15].all()  # the larger block keeps its middle rows
    # 3. ... and it erodes more as the coupling grows: at 0.15 most of the obstacles go.
    assert loopy_bp(h, coupling=0.15, method="paper").labels.sum() < 0.3 * standard.labels.sum()
    # 4. A hole in an obstacle is filled by standard BP with strong coupling, never by eq. 12.
    p = np.full((5, 5), 0.95)
    p[2, 2] = 0.3
    assert loopy_bp(half_logit(p), coupling=0.6, damping=0.3).labels[2, 2]
    assert not loopy_bp(half_logit(p), coupling=0.6, method="paper").labels[2, 2]


def test_paper_update_always_converges_monotonically():
    # From log mu = log psi_s the update only decreases log mu, and it is bounded by log eps.
    h = np.random.default_rng(9).normal(0, 2.0, (10, 12))
    result = loopy_bp(h, coupling=0.2, neighbourhood=8, method="paper", max_iter=500)
    assert result.converged
    one_step = loopy_bp(h, coupling=0.2, neighbourhood=8, method="paper", max_iter=1, tol=1e3)
    assert (result.marginals <= one_step.marginals + 1e-12).all()


# --- errors ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(coupling=-0.1), r"'coupling' parameter of loopy_bp must be a number in the range "
                              r"\[0.0, inf\). Got -0.1 instead"),
        (dict(coupling=0.1, neighbourhood=6), r"'neighbourhood' .* must be 4 or 8. Got 6"),
        (dict(coupling=0.1, damping=1.0), r"'damping' .* \[0.0, 0.999\]. Got 1.0"),
        (dict(coupling=0.1, max_iter=0), r"'max_iter' .* an int in the range \[1, inf\). Got 0"),
        (dict(coupling=0.1, method="mean-field"), r"'method' .* one of .*Got 'mean-field'"),
        (dict(coupling=0.1, method="paper", epsilon=0.0), r"'epsilon' .* \(0.0, 0.5\]"),
    ],
)  # fmt: skip
def test_parameter_errors_name_the_value_and_the_range(kwargs, match):
    with pytest.raises(ValueError, match=match):
        loopy_bp(np.zeros((2, 2)), **kwargs)


def test_input_errors_say_how_to_fix_them():
    with pytest.raises(ValueError, match=r"shape \(4,\)\. Reshape .* unary.reshape\(H, W\)"):
        loopy_bp(np.zeros(4), coupling=0.1)
    with pytest.raises(ValueError, match=r"1 non-finite values; clip"):
        loopy_bp(np.array([[0.0, math.inf]]), coupling=0.1)
    with pytest.raises(ValueError, match=r"a 5x5 grid has 25 nodes, more than 20\. Use loopy_bp"):
        exact_inference(np.zeros((5, 5)), coupling=0.1)
    with pytest.raises(ValueError, match=r"must lie in \[0, 1\]; got values in \[0.2, 1.5\]"):
        association_potential([[0.2, 1.5]])
