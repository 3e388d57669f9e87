"""Grid BP and the spiking network on a 60x80 grid, against a per-node Python-loop BP.

Input: a seeded random smooth obstacle map (smoothed noise plus white noise through a
sigmoid), unary `A = 2p - 1`, coupling J = 0.15, 4 neighbours. Prints the vectorised
`loopy_bp` time per iteration, `loopy_bp_naive` (a Python loop over nodes and edges) on the
same input in the same process and their ratio, the spiking network's time per step, and
what each costs to converge. With `--agreement`, also the label agreement with BP of the
spiking network's variants and of the paper's update (eqs. 8-12), on seeded 24x32 maps.
One core, medians over rounds.

    python bench/bench_bp.py [--rounds 5] [--agreement]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _timing import pin_one_core, rates


def smooth_map(seed: int, shape: tuple[int, int], *, gain: float, noise: float) -> np.ndarray:
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(seed)
    field = gaussian_filter(rng.normal(size=shape), 3.0, mode="reflect")
    field = field / field.std() + noise * rng.normal(size=shape)
    return 1.0 / (1.0 + np.exp(-gain * field))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--agreement", action="store_true")
    args = parser.parse_args()
    pin_one_core()

    from visavoid.errors import ConvergenceWarning
    from visavoid.mrf.belief_propagation import association_potential, loopy_bp, loopy_bp_naive
    from visavoid.mrf.spiking import SpikingConfig, run_spiking

    warnings.simplefilter("ignore", ConvergenceWarning)  # fixed iteration counts on purpose
    p = smooth_map(0, (60, 80), gain=2.0, noise=1.0)
    h, coupling, iters = association_potential(p), 0.15, 3
    fixed = dict(coupling=coupling, tol=1e-300, max_iter=iters)
    steps_cfg = SpikingConfig(settle_steps=168, max_steps=200)  # runs all 200 steps

    fast = loopy_bp(h, **fixed)
    slow = loopy_bp_naive(h, **fixed)
    assert np.allclose(fast.beliefs, slow.beliefs, atol=1e-9), "the two BPs disagree"
    r = rates(
        {
            "vectorised": lambda: loopy_bp(h, **fixed),
            "vectorised 8": lambda: loopy_bp(h, **fixed, neighbourhood=8),
            "naive": lambda: loopy_bp_naive(h, **fixed),
            "spiking": lambda: run_spiking(p, steps_cfg, seed=0),
        },
        n=1,
        rounds=args.rounds,
        warmup=1,
    )
    per_iter = {k: 1e3 / (r[k] * iters) for k in ("vectorised", "vectorised 8", "naive")}
    n_steps = run_spiking(p, steps_cfg, seed=0).n_steps
    step_ms = 1e3 / (r["spiking"] * n_steps)
    print(f"grid 60x80, J={coupling}, {iters} iterations per call, one core")
    print(f"loopy_bp, 4 neighbours:        {per_iter['vectorised']:8.3f} ms per iteration")
    print(f"loopy_bp, 8 neighbours:        {per_iter['vectorised 8']:8.3f} ms per iteration")
    print(f"loopy_bp_naive, 4 neighbours:  {per_iter['naive']:8.1f} ms per iteration")
    print(f"ratio naive / vectorised:      {per_iter['naive'] / per_iter['vectorised']:8.0f}x")
    print(f"spiking step (4 neighbours):   {step_ms:8.3f} ms per step ({n_steps} steps timed)")
    print(f"ratio naive BP iteration / spiking step: {per_iter['naive'] / step_ms:.0f}x")

    t0 = time.perf_counter()
    bp = loopy_bp(h, coupling=coupling)
    bp_ms = 1e3 * (time.perf_counter() - t0)
    t0 = time.perf_counter()
    run = run_spiking(p, seed=0)
    run_ms = 1e3 * (time.perf_counter() - t0)
    print(f"loopy_bp to tol 1e-6:          {bp.n_iter} iterations, {bp_ms:.1f} ms")
    print(
        f"spiking to settled:            {run.n_steps} steps (settled={run.settled}), "
        f"{run_ms:.1f} ms, {run.n_spikes} spikes, {run.energy_pj / 1e6:.2f} uJ at 45 pJ/spike"
    )
    print(f"spiking labels equal to BP's:  {np.mean(run.labels == bp.labels):.3f} of nodes")

    if args.agreement:
        print("\nlabel agreement with loopy_bp(2p - 1, J = w_ij / alpha), 24x32 maps, 8 seeds:")
        variants = {
            "subtract, balanced (default)": {},
            "zero, balanced": dict(reset="zero"),
            "subtract, probability": dict(input_coding="probability"),
            "zero, probability": dict(reset="zero", input_coding="probability"),
            "default, no hysteresis": dict(hysteresis_spikes=0),
            "default, bernoulli input": dict(input_spikes="bernoulli"),
            "default, 8 neighbours, w_ij 10": dict(neighbourhood=8, neighbour_weight=10),
            "default, 8 neighbours, w_ij 15": dict(neighbourhood=8, neighbour_weight=15),
        }
        cases = {"smooth (gain 4)": (4.0, 0.0), "noisy (gain 2, noise 1)": (2.0, 1.0)}
        print(f"{'variant':34s}" + "".join(f"{c:>26s}" for c in cases) + "   mean steps, settled")
        maps = {c: [smooth_map(s, (24, 32), gain=g, noise=n) for s in range(8)]
                for c, (g, n) in cases.items()}  # fmt: skip
        local = {c: [] for c in cases}
        for name, kw in variants.items():
            cfg = SpikingConfig(**kw)
            cells, steps, settled = [], [], 0
            for c, ps in maps.items():
                agree = []
                for seed, q in enumerate(ps):
                    ref = loopy_bp(association_potential(q), coupling=cfg.bp_coupling,
                                   neighbourhood=cfg.neighbourhood).labels  # fmt: skip
                    out = run_spiking(q, cfg, seed=seed)
                    agree.append(np.mean(out.labels == ref))
                    steps.append(out.n_steps)
                    settled += out.settled
                    if not kw:
                        local[c].append(np.mean((q >= 0.5) == ref))
                cells.append(f"{np.mean(agree):.3f} (min {np.min(agree):.3f})")
            tail = f"   {np.mean(steps):6.0f}, {settled}/{len(steps)}"
            print(f"{name:34s}" + "".join(f"{x:>26s}" for x in cells) + tail)
        cells = [f"{np.mean(v):.3f} (min {np.min(v):.3f})" for v in local.values()]
        print(f"{'local labels p >= 0.5':34s}" + "".join(f"{x:>26s}" for x in cells))

        print("\nthe paper's update (eqs. 8-12, eps 1e-3) against sum-product, unary logit(p) / 2:")
        for c, ps in maps.items():
            cells = []
            for w in (0.05, 0.1, 0.15):
                agree = []
                for q in ps:
                    h_q = 0.5 * np.log(q / (1.0 - q))
                    std = loopy_bp(h_q, coupling=w).labels
                    paper = loopy_bp(h_q, coupling=w, method="paper").labels
                    agree.append(np.mean(std == paper))
                cells.append(f"J = w = {w}: {np.mean(agree):.3f}")
            print(f"  {c:26s}" + "   ".join(cells))


if __name__ == "__main__":
    main()
