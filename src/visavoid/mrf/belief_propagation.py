"""Loopy belief propagation on a binary Ising MRF over an HxW grid (MRF paper, Section IV).

The model is the paper's eq. 3-4 without the learning term: labels `y_i` in {-1, +1}
(+1 = obstacle) on the nodes of an HxW grid, each node joined to its 4 or 8 neighbours,

    P(y) ∝ exp( sum_i h_i y_i + J sum_(i,j) y_i y_j ),

where `h_i` is the node's unary log-potential (the paper's association potential
`A(X^i, θ) = 2 σ(θᵀX^i) - 1`, see `association_potential`) and `J >= 0` the pairwise
coupling (the paper's `w_ij` of eq. 4), which favours equal labels. With `J = 0` a node's
marginal is `σ(2 h_i)`.

Three inference routines share one result type, `BPResult`:

- `loopy_bp(..., method="sum-product")`: standard log-domain loopy sum-product BP with a
  flooding (fully parallel) schedule, damping and a convergence tolerance, vectorised over
  the grid (one array shift per neighbour direction, no loop over nodes). Marginals are
  exact on trees and approximate on the grid's loops. `method="max-product"` swaps the
  log-sum-exp for a max and gives max-marginal (MAP) decisions.
- `loopy_bp(..., method="paper")`: the paper's own update, eqs. 8-12: node beliefs
  `log μ_i = max(log ε, log ψ_s,i + Σ_j w_ij log μ_j)` with `log ψ_s,i = max(log ε,
  log σ_i)`. It is a different fixed-point iteration, not sum-product: see that section of
  `docs/mrf-notes.md` for where it agrees and where it does not.
- `exact_inference`: exact marginals and the exact MAP labelling by enumerating all
  `2**(H*W)` labellings (vectorised), for grids of at most 20 nodes; the reference the tests
  compare BP against. `loopy_bp_naive` is the same sum-product BP as `loopy_bp` written as a
  Python loop over nodes, kept as a second implementation for tests and `bench/bench_bp.py`.

Messages are stored as log-ratios: the message from node j to node i is the single number
`m_ji = log M_ji(+1) - log M_ji(-1)`, the normalised form of the two-entry log-domain
message (a binary message has one degree of freedom). The sum-product update is

    u = 2 h_j + Σ_{k ∈ N(j) \\ i} m_kj                   (j's cavity log-ratio)
    m_ji = logaddexp(J + u, -J) - logaddexp(u - J, J) = 2 atanh(tanh(J) tanh(u / 2))

(`loopy_bp` evaluates the tanh form, `loopy_bp_naive` the log-sum-exp form; max-product's
message is `clip(u, -2J, 2J)`), and the node belief is `b_i = 2 h_i + Σ_j m_ji`, so
`P(y_i = +1) = σ(b_i)`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Literal

import numpy as np

from visavoid._validation import check_range
from visavoid.errors import ConfigError, ConvergenceWarning

Method = Literal["sum-product", "max-product", "paper"]
METHODS = ("sum-product", "max-product", "paper")
MAX_EXACT_NODES = 20  # 2**20 labellings: about a second and 100 MB, the limit of "tiny"

# (dy, dx) neighbour offsets; each list holds every direction with its opposite.
OFFSETS = {
    4: ((0, 1), (0, -1), (1, 0), (-1, 0)),
    8: ((0, 1), (0, -1), (1, 0), (-1, 0), (1, 1), (-1, -1), (1, -1), (-1, 1)),
}


@dataclass(frozen=True)
class BPResult:
    """What belief propagation (or exact inference) returns on an HxW grid.

    Attributes:
        marginals: (H, W) float64, P(obstacle) of each node (for `method="paper"`, the
            paper's μ_i of eq. 10; for "max-product", σ of the max-marginal log-ratio).
        labels: (H, W) bool, True = obstacle: `marginals > 0.5` for BP, the most probable
            joint labelling for `exact_inference`.
        n_iter: message-passing iterations run (0 for exact inference).
        converged: whether the largest message change fell below `tol`.
        max_change: the largest message change of the last iteration, nats.
        beliefs: (H, W) float64 log-ratio `log P(+1) - log P(-1)` of each node (for
            `method="paper"`, `log μ_i`).

    >>> r = loopy_bp(np.array([[1.0, -1.0]]), coupling=0.0)
    >>> r.labels.tolist(), r.converged, np.round(r.marginals, 3).tolist()
    ([[True, False]], True, [[0.881, 0.119]])
    """

    marginals: np.ndarray
    labels: np.ndarray
    n_iter: int
    converged: bool
    max_change: float
    beliefs: np.ndarray


def association_potential(probability) -> np.ndarray:
    """The paper's unary potential `A = 2 σ(θᵀX) - 1` (eq. 4) from local probabilities.

    Args:
        probability: (H, W) local classifier P(obstacle), in [0, 1].

    Returns:
        (H, W) float64 unary log-potentials `h` in [-1, 1] for `loopy_bp`.

    >>> association_potential([[0.5, 1.0, 0.25]]).tolist()
    [[0.0, 1.0, -0.5]]
    """
    p = np.asarray(probability, dtype=np.float64)
    if p.size and (np.nanmin(p) < 0 or np.nanmax(p) > 1 or np.isnan(p).any()):
        raise ValueError(
            f"probability must lie in [0, 1]; got values in [{float(np.nanmin(p))!r}, "
            f"{float(np.nanmax(p))!r}]{' and NaN' if np.isnan(p).any() else ''}. Pass the local "
            "classifier's P(obstacle), e.g. sigmoid(X @ theta)."
        )
    return 2.0 * p - 1.0


def grid_edges(shape: tuple[int, int], neighbourhood: int = 4) -> np.ndarray:
    """Undirected edges of an HxW grid, as pairs of flat (row-major) node indices.

    Args:
        shape: (H, W) of the grid.
        neighbourhood: 4 (up, down, left, right) or 8 (and the diagonals).

    Returns:
        (n_edges, 2) int64, each edge once, `i < j`.

    >>> grid_edges((2, 2)).tolist()
    [[0, 1], [2, 3], [0, 2], [1, 3]]
    """
    _check_neighbourhood("grid_edges", neighbourhood)
    h, w = shape
    idx = np.arange(h * w).reshape(h, w)
    pairs = []
    for dy, dx in OFFSETS[neighbourhood][::2]:  # one of each opposite pair
        src = idx[max(0, -dy) : h - max(0, dy), max(0, -dx) : w - max(0, dx)]
        dst = idx[max(0, dy) : h + min(0, dy), max(0, dx) : w + min(0, dx)]
        pairs.append(np.stack([src.ravel(), dst.ravel()], axis=1))
    edges = np.concatenate(pairs) if pairs else np.zeros((0, 2), np.int64)
    return np.sort(edges, axis=1).astype(np.int64)


def loopy_bp(
    unary,
    *,
    coupling: float,
    neighbourhood: int = 4,
    method: Method = "sum-product",
    damping: float = 0.0,
    tol: float = 1e-6,
    max_iter: int = 200,
    epsilon: float = 1e-3,
) -> BPResult:
    """Loopy belief propagation on the grid Ising MRF, vectorised over the grid.

    Every iteration updates all messages at once from the previous ones (the flooding
    schedule, like one clock cycle of the paper's hardware), then mixes them with the old
    messages: `m <- (1 - damping) * m_new + damping * m_old`.

    Args:
        unary: (H, W) float unary log-potentials `h_i`, nats: `log φ_i(y) = h_i y`;
            positive favours obstacle (e.g. `association_potential(p)`).
        coupling: the Ising coupling `J >= 0`, nats, of every edge (eq. 4's `w_ij`). For
            `method="paper"` it is eq. 9's exponent `w_ij`.
        neighbourhood: 4 or 8 neighbours per interior node.
        method: "sum-product" (marginals), "max-product" (MAP decisions) or "paper" (eqs.
            8-12; its unary probability is `ψ_i = σ(2 h_i)`).
        damping: share of the old message kept each iteration, in [0, 1).
        tol: stop when no message changes by more than this, nats.
        max_iter: iterations at most.
        epsilon: the paper's additive-smoothing floor ε, used by `method="paper"` only.

    Returns:
        `BPResult` with marginals, labels, iterations and convergence.

    Raises:
        ValueError: a parameter is out of range or `unary` is not a finite 2-D array.

    Warns:
        ConvergenceWarning: `max_iter` was reached with messages still changing by `tol`
            or more; the message says what to try.
    """
    h = _check_unary(unary)
    _check_common("loopy_bp", coupling, neighbourhood, damping, tol, max_iter)
    if method not in METHODS:
        raise ConfigError(
            f"The 'method' parameter of loopy_bp must be one of {METHODS}. Got {method!r} instead."
        )
    if method == "paper":
        check_range("loopy_bp", "epsilon", epsilon, 0.0, 0.5, low_open=True, kind=float)
        result = _paper_bp(h, coupling, neighbourhood, damping, tol, max_iter, epsilon)
    else:
        result = _flooding_bp(h, coupling, neighbourhood, method, damping, tol, max_iter)
    if not result.converged:
        _warn_not_converged(result, method, coupling, damping, max_iter, tol)
    return result


def _flooding_bp(h, coupling, neighbourhood, method, damping, tol, max_iter) -> BPResult:
    offsets = OFFSETS[neighbourhood]
    opposite = [offsets.index((-dy, -dx)) for dy, dx in offsets]
    n_dir, (rows, cols) = len(offsets), h.shape
    # msgs[d, y, x]: the message node (y, x) receives from its neighbour (y + dy, x + dx);
    # 0 (no information) where that neighbour is outside the grid, and it stays 0.
    msgs = np.zeros((n_dir, rows, cols))
    # Where each direction's messages land (receivers) and come from (senders).
    land = [
        (slice(max(0, -dy), rows - max(0, dy)), slice(max(0, -dx), cols - max(0, dx)))
        for dy, dx in offsets
    ]
    send = [
        (slice(max(0, dy), rows + min(0, dy)), slice(max(0, dx), cols + min(0, dx)))
        for dy, dx in offsets
    ]
    t_j = math.tanh(coupling)
    field2 = 2.0 * h
    new = np.empty_like(msgs)
    converged, change, it = False, math.inf, 0
    while it < max_iter:
        it += 1
        belief = field2 + msgs.sum(axis=0)
        # cav[d] at j: j's log-ratio without the message from j - d, the node it sends to.
        cav = belief[None] - msgs[opposite]
        if method == "max-product":  # max(J + u, -J) - max(u - J, J)
            out = np.clip(cav, -2.0 * coupling, 2.0 * coupling)
        elif t_j < 1.0:  # the same as the logaddexp form, and 15 times faster
            out = 2.0 * np.arctanh(t_j * np.tanh(0.5 * cav))
        else:  # tanh(J) rounds to 1 for J > 19: use the log-sum-exp form
            out = np.logaddexp(coupling + cav, -coupling) - np.logaddexp(cav - coupling, coupling)
        new.fill(0.0)
        for d in range(n_dir):
            new[d][land[d]] = out[d][send[d]]
        change = float(np.abs(new - msgs).max()) if msgs.size else 0.0
        if damping:
            msgs = (1.0 - damping) * new + damping * msgs
        else:
            msgs, new = new, msgs
        if change < tol:
            converged = True
            break
    belief = field2 + msgs.sum(axis=0)
    return BPResult(_sigmoid(belief), belief > 0, it, converged, change, belief)


def _paper_bp(h, w, neighbourhood, damping, tol, max_iter, epsilon) -> BPResult:
    """Eqs. 8-12: log μ_i = max(log ε, log ψ_s,i + w Σ_j log μ_j), from log μ = log ψ_s."""
    log_eps = math.log(epsilon)
    log_psi = np.maximum(log_eps, _log_sigmoid(2.0 * h))  # eq. 11
    log_mu = log_psi.copy()
    converged, change, it = False, math.inf, 0
    while it < max_iter:
        it += 1
        new = np.maximum(log_eps, log_psi + w * _neighbour_sum(log_mu, neighbourhood))  # eq. 12
        change = float(np.abs(new - log_mu).max()) if new.size else 0.0
        log_mu = (1.0 - damping) * new + damping * log_mu
        if change < tol:
            converged = True
            break
    mu = np.exp(log_mu)  # eq. 10: P(Y_i = 1 | X) = μ_i
    return BPResult(mu, mu > 0.5, it, converged, change, log_mu)


def loopy_bp_naive(
    unary,
    *,
    coupling: float,
    neighbourhood: int = 4,
    method: Literal["sum-product", "max-product"] = "sum-product",
    damping: float = 0.0,
    tol: float = 1e-6,
    max_iter: int = 200,
) -> BPResult:
    """The same flooding BP as `loopy_bp`, as a Python loop over nodes and neighbours.

    A second, deliberately plain implementation (one dict entry per directed edge), for the
    tests and the benchmark; hundreds of times slower than `loopy_bp`. It does not warn.

    Args:
        unary, coupling, neighbourhood, damping, tol, max_iter: as for `loopy_bp`.
        method: "sum-product" or "max-product".

    Returns:
        `BPResult`, equal to `loopy_bp`'s up to rounding.

    >>> h = np.array([[0.5, -0.2], [0.1, 0.3]])
    >>> a, b = loopy_bp_naive(h, coupling=0.3), loopy_bp(h, coupling=0.3)
    >>> bool(np.allclose(a.marginals, b.marginals)), a.n_iter == b.n_iter
    (True, True)
    """
    h = _check_unary(unary)
    _check_common("loopy_bp_naive", coupling, neighbourhood, damping, tol, max_iter)
    rows, cols = h.shape
    nodes = [(y, x) for y in range(rows) for x in range(cols)]
    nbrs = {
        (y, x): [
            (y + dy, x + dx)
            for dy, dx in OFFSETS[neighbourhood]
            if 0 <= y + dy < rows and 0 <= x + dx < cols
        ]
        for y, x in nodes
    }
    msgs = {(j, i): 0.0 for i in nodes for j in nbrs[i]}  # (sender, receiver) -> log-ratio

    def combine(a, b):
        if method == "sum-product":
            return max(a, b) + math.log1p(math.exp(-abs(a - b)))
        return max(a, b)

    converged, change, it = False, math.inf, 0
    while it < max_iter:
        it += 1
        new = {}
        for j, i in msgs:
            u = 2.0 * h[j] + sum(msgs[(k, j)] for k in nbrs[j] if k != i)
            new[(j, i)] = combine(coupling + u, -coupling) - combine(u - coupling, coupling)
        change = max((abs(new[e] - msgs[e]) for e in msgs), default=0.0)
        msgs = {e: (1.0 - damping) * new[e] + damping * msgs[e] for e in msgs}
        if change < tol:
            converged = True
            break
    belief = np.array(
        [
            [2.0 * h[y, x] + sum(msgs[(j, (y, x))] for j in nbrs[(y, x)]) for x in range(cols)]
            for y in range(rows)
        ]
    ).reshape(rows, cols)
    return BPResult(_sigmoid(belief), belief > 0, it, converged, change, belief)


def exact_inference(unary, *, coupling: float, neighbourhood: int = 4) -> BPResult:
    """Exact marginals and MAP labelling of the grid Ising MRF by enumerating every labelling.

    All `2**(H*W)` labellings are scored at once (vectorised); a 4x4 grid (65,536
    labellings) takes about 0.1 s.

    Args:
        unary: (H, W) float unary log-potentials `h_i`, nats, with `H * W <= 20`.
        coupling: the Ising coupling `J`, nats (any sign).
        neighbourhood: 4 or 8.

    Returns:
        `BPResult` with exact marginals, the most probable joint labelling as `labels`,
        `n_iter=0`, `converged=True`, `max_change=0.0` and exact log-ratio `beliefs`.

    Raises:
        ValueError: the grid has more than 20 nodes, or `unary` is not finite and 2-D.

    >>> r = exact_inference(np.array([[2.0, -0.1]]), coupling=1.0)
    >>> r.labels.tolist(), np.round(r.marginals, 3).tolist()
    ([[True, True]], [[0.979, 0.842]])
    """
    h = _check_unary(unary)
    _check_neighbourhood("exact_inference", neighbourhood)
    check_range("exact_inference", "coupling", coupling)
    n = h.size
    if n > MAX_EXACT_NODES:
        raise ValueError(
            f"exact_inference enumerates 2**(H*W) labellings; a {h.shape[0]}x{h.shape[1]} grid "
            f"has {n} nodes, more than {MAX_EXACT_NODES}. Use loopy_bp for larger grids."
        )
    codes = np.arange(2**n, dtype=np.int64)[:, None]
    up = ((codes >> np.arange(n)) & 1).astype(bool)  # (2**n, n): labelling k's obstacles
    spins = np.where(up, 1.0, -1.0)
    edges = grid_edges(h.shape, neighbourhood)
    score = spins @ h.ravel()  # log of the unnormalised probability of each labelling
    if len(edges):
        score += coupling * (up[:, edges[:, 0]] == up[:, edges[:, 1]]).sum(axis=1) * 2.0
        score -= coupling * len(edges)  # y_i y_j = 2 [y_i == y_j] - 1
    top = score.max()
    weight = np.exp(score - top)
    z = weight.sum()
    marginals = ((weight @ up) / z).reshape(h.shape)
    labels = up[int(np.argmax(score))].reshape(h.shape)
    with np.errstate(divide="ignore"):
        beliefs = np.log(marginals) - np.log1p(-marginals)
    return BPResult(marginals, labels, 0, True, 0.0, beliefs)


def _neighbour_sum(a: np.ndarray, neighbourhood: int) -> np.ndarray:
    """Sum of each node's neighbours' values (missing neighbours count 0), by array shifts."""
    rows, cols = a.shape
    padded = np.zeros((rows + 2, cols + 2), dtype=a.dtype)
    padded[1:-1, 1:-1] = a
    out = np.zeros_like(a)
    for dy, dx in OFFSETS[neighbourhood]:
        out += padded[1 + dy : 1 + dy + rows, 1 + dx : 1 + dx + cols]
    return out


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def _log_sigmoid(x: np.ndarray) -> np.ndarray:
    return -np.logaddexp(0.0, -x)


def _check_unary(unary) -> np.ndarray:
    h = np.asarray(unary, dtype=np.float64)
    if h.ndim != 2 or 0 in h.shape:
        raise ValueError(
            f"unary must be a non-empty (H, W) array of per-node log-potentials; got shape "
            f"{h.shape}. Reshape a flat vector to the grid, e.g. unary.reshape(H, W)."
        )
    if not np.isfinite(h).all():
        raise ValueError(
            f"unary has {int((~np.isfinite(h)).sum())} non-finite values; clip log-potentials "
            "to a finite range (e.g. np.clip(unary, -20, 20)) before inference."
        )
    return h


def _check_neighbourhood(owner: str, neighbourhood) -> None:
    if neighbourhood not in OFFSETS or isinstance(neighbourhood, bool):
        raise ConfigError(
            f"The 'neighbourhood' parameter of {owner} must be 4 or 8. "
            f"Got {neighbourhood!r} instead."
        )


def _check_common(owner, coupling, neighbourhood, damping, tol, max_iter) -> None:
    check_range(owner, "coupling", coupling, 0.0)
    _check_neighbourhood(owner, neighbourhood)
    check_range(owner, "damping", damping, 0.0, 0.999)
    check_range(owner, "tol", tol, 0.0, low_open=True)
    check_range(owner, "max_iter", max_iter, 1, kind=int)


def _warn_not_converged(result, method, coupling, damping, max_iter, tol) -> None:
    if method == "paper":
        advice = "Raise max_iter, or lower the coupling (the update contracts when "
        advice += "coupling * neighbours < 1)."
    else:
        more_damping = max(0.5, min(0.9, damping + 0.3))
        advice = (
            f"Raise max_iter, add damping (e.g. damping={more_damping:g}), or lower the "
            f"coupling (strong couplings, here {coupling!r}, make loopy BP oscillate)."
        )
    warnings.warn(
        f"loopy_bp ({method}) stopped at max_iter={max_iter} with messages still changing by "
        f"{result.max_change:.3g} (tol={tol!r}); the marginals may be inaccurate. {advice}",
        ConvergenceWarning,
        stacklevel=3,
    )
