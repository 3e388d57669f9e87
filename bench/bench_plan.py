"""The course operator's plan (`cost_to_goal`, Dijkstra over the 4 cm clearance grid): SciPy's
compiled Dijkstra, which the operator runs, against a heap over the cells in Python (what it
ran before), on the same grids in one process.

Every course trial builds the operator (its goal test) and every key-driving episode plans
once, so the plan is part of each trial's and episode's start. The grids are the operator's
own, from each course's first `--worlds` seeds; the distances are checked equal, bit for
bit, and the ratio printed is the heap's median time over SciPy's.

    python bench/bench_plan.py [--worlds 3] [--repeats 3]
"""

from __future__ import annotations

import argparse
import heapq
import math
import statistics
import time

import numpy as np

COURSES = (("gate", {"variant": "standing"}), ("corridor-obstacles", {"variant": "a"}),
           ("cylinder-course", {"variant": "plain"}), ("hallway", {"variant": "end"}),
           ("blue-wall", {}))  # fmt: skip


def heap_cost_to_goal(cost: np.ndarray, goal: tuple[int, int]) -> np.ndarray:
    """The baseline: Dijkstra with a heap over the cells, in Python."""
    ny, nx = cost.shape
    dist = np.full((ny, nx), np.inf)
    dist[goal] = 0.0
    heap = [(0.0, goal)]
    steps = [(dr, dc, math.hypot(dr, dc)) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if d > dist[r, c]:
            continue
        for dr, dc, length in steps:
            rr, cc = r + dr, c + dc
            if 0 <= rr < ny and 0 <= cc < nx and np.isfinite(cost[rr, cc]):
                nd = d + length * 0.5 * (cost[r, c] + cost[rr, cc])
                if nd < dist[rr, cc]:
                    dist[rr, cc] = nd
                    heapq.heappush(heap, (nd, (rr, cc)))
    return dist


def operator_grid(world):
    """(per-cell cost, goal cell) exactly as `CourseOperator` builds them."""
    from visavoid.fumebot.operator import CourseOperator
    from visavoid.robot.fumebot_keys import fumebot_config

    op = CourseOperator(world, fumebot_config())
    half = op.config.half_axle_m + op.config.wheel_half_width_m
    hard = half + op.margin_m
    excess = np.clip((hard + op.soft_m - op._clear) / op.soft_m, 0.0, None)
    cost = 1.0 + 8.0 * excess**2
    cost[op._clear < hard] *= 20.0
    cost[op._clear < half * 0.5] = np.inf
    return cost, op._cell(*world.goal_m)


def main() -> None:
    from visavoid.fumebot.operator import cost_to_goal
    from visavoid.sim.worlds import make_world

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    ratios = []
    print(f"{'course':<20} {'seed':>4} {'grid':>9} {'heap ms':>8} {'scipy ms':>8} {'ratio':>6}")
    for name, options in COURSES:
        for seed in range(args.worlds):
            cost, goal = operator_grid(make_world(name, seed, **options))
            times = {"heap": [], "scipy": []}
            for _ in range(args.repeats):  # alternate, so both see the same machine
                for label, fn in (("heap", heap_cost_to_goal), ("scipy", cost_to_goal)):
                    t0 = time.perf_counter()
                    out = fn(cost, goal)
                    times[label].append(time.perf_counter() - t0)
                    if label == "heap":
                        reference = out
                    elif not np.array_equal(out, reference):
                        raise SystemExit(f"{name} seed {seed}: the distances differ")
            heap, fast = (statistics.median(times[k]) * 1e3 for k in ("heap", "scipy"))
            ratios.append(heap / fast)
            shape = "x".join(map(str, cost.shape))
            print(f"{name:<20} {seed:>4} {shape:>9} {heap:>8.1f} {fast:>8.1f} {heap / fast:>6.1f}")
    spread = f"{min(ratios):.1f}-{max(ratios):.1f}x over {len(ratios)} grids"
    print(f"heap / scipy: median {statistics.median(ratios):.1f}x ({spread}); distances equal")


if __name__ == "__main__":
    main()
