"""The FumeBot course tests (paper Section 4): a key-pressing policy drives a course from its
entrance to its goal.

A test is a course (world and variant) and a kind of start: the course's entrance
("entrance"), 45 or 90 degrees to a corridor wall ("wall45", "wall90"), or 0.6 m / 1.2 m
before the gate ("gate0.6", "gate1.2"). Per trial: completed (goal reached), the first
collision and whether what was hit had left the camera's view, the path, and the key switch
rate (the paper's saw-tooth driving).

>>> [t.name for t in COURSE_TESTS][:4]
['corridor-a', 'corridor-b', 'corridor-c', 'cylinders']
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from visavoid.tasks.course import (
    COURSE_TESTS,
    START_KINDS,
    CourseTask,
    CourseTest,
    CourseTrialResult,
    CourseTrialSpec,
    course_test,
    frame_keys,
    give_goal,
    in_view,
    out_of_view_s,
    start_pose,
)


def run_course_trial(spec: CourseTrialSpec) -> CourseTrialResult:
    """Run one course trial in this process."""
    from visavoid.fumebot.operator import CourseOperator
    from visavoid.policies import make_policy
    from visavoid.runtime import rollout
    from visavoid.sim.sim_robot import make_sim_robot

    task = CourseTask(spec)
    if spec.policy == "course-operator":
        policy = CourseOperator(task.world, task.config, **spec.policy_options)
    else:
        policy = make_policy(spec.policy, task.config, **spec.policy_options)
    policy.reset(spec.seed)
    robot = make_sim_robot(task.world, task.config, seed=spec.seed, start=task.start_pose)
    give_goal(policy, task.world, robot.start_pose)
    return rollout(robot, policy, task, close=True)


def run_course_trials(
    specs: Sequence[CourseTrialSpec], *, workers: int = 2, progress: bool = True
) -> list[CourseTrialResult]:
    """Run `specs` in worker processes; results in spec order."""
    from visavoid.evaluation.trials import run_parallel

    fn = run_course_trial if workers == 1 else _run_on_one_core
    return run_parallel(fn, specs, workers=workers, progress=progress, desc="course")


def _run_on_one_core(spec: CourseTrialSpec) -> CourseTrialResult:
    """`run_course_trial` in a worker process: torch on one thread, one worker per core."""
    import torch

    torch.set_num_threads(1)
    return run_course_trial(spec)


def summarize_courses(results: Sequence[CourseTrialResult]) -> dict[str, dict[str, dict]]:
    """policy -> test -> {"trials", "completed", "collisions", "unseen_collisions",
    "unseen_for_median_s" (how long what was hit out of view had been out of view, median;
    None without such hits), "switch_rate_hz", "rejected_share", "stopped_share"}, plus an
    "all" row per policy."""
    table: dict[str, dict[str, dict]] = {}
    groups: dict[tuple[str, str], list[CourseTrialResult]] = {}
    for r in results:
        groups.setdefault((r.spec.name, r.spec.test), []).append(r)
        groups.setdefault((r.spec.name, "all"), []).append(r)
    for (policy, test), rs in groups.items():
        table.setdefault(policy, {})[test] = {
            "trials": len(rs),
            "completed": round(float(np.mean([r.completed for r in rs])), 4),
            "collisions": int(sum(r.collided for r in rs)),
            "unseen_collisions": int(sum(r.unseen_collision for r in rs)),
            "unseen_for_median_s": _median_or_none(
                [r.unseen_for_s for r in rs if r.unseen_for_s is not None]
            ),
            "switch_rate_hz": round(float(np.mean([r.switch_rate_hz for r in rs])), 3),
            "rejected_share": round(float(np.mean([r.rejected_share for r in rs])), 4),
            "stopped_share": round(float(np.mean([r.stopped_share for r in rs])), 4),
        }
    return table


def _median_or_none(values: list[float]) -> float | None:
    return round(float(np.median(values)), 3) if values else None


OUTCOMES = ("completed", "hit in view", "hit out of view", "time ran out")


def outcome_shares(row: dict) -> dict[str, float]:
    """How a policy's trials ended (a `summarize_courses` row): shares of `OUTCOMES`.

    >>> outcome_shares({"trials": 10, "completed": 0.5, "collisions": 4, "unseen_collisions": 1})
    {'completed': 0.5, 'hit in view': 0.3, 'hit out of view': 0.1, 'time ran out': 0.1}
    """
    n = row["trials"]
    done = round(row["completed"] * n)
    seen = row["collisions"] - row["unseen_collisions"]
    counts = (done, seen, row["unseen_collisions"], n - done - row["collisions"])
    return {k: round(c / n, 4) for k, c in zip(OUTCOMES, counts, strict=True)}


def save_course_summary(
    path, table: dict[str, dict[str, dict]], results: Sequence[CourseTrialResult] = ()
):
    """Every policy side by side over all its trials: how they ended (stacked bars), the key
    switch rate (the paper's saw-tooth driving), and, given the trials' `results`, how long
    each thing hit out of view had been out of view (a dot per hit, the median as a bar)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from visavoid.evaluation.plots import _save

    policies = list(table)
    shares = [outcome_shares(table[p]["all"]) for p in policies]
    unseen = {
        p: [r.unseen_for_s for r in results if r.spec.name == p and r.unseen_for_s is not None]
        for p in policies
    }
    panels = 3 if any(unseen.values()) else 2
    fig, axes = plt.subplots(
        1,
        panels,
        figsize=(10 + 3.5 * (panels - 2), 0.5 * len(policies) + 2),
        dpi=110,
        gridspec_kw={"width_ratios": [3, 2, 2][:panels]},
    )
    ax, bx = axes[0], axes[1]
    y = np.arange(len(policies))
    left = np.zeros(len(policies))
    colours = ("tab:green", "tab:orange", "tab:red", "tab:grey")
    for outcome, colour in zip(OUTCOMES, colours, strict=True):
        width = np.array([s[outcome] for s in shares])
        ax.barh(y, width, left=left, color=colour, label=outcome)
        left += width
    ax.set_yticks(y, [f"{p} ({table[p]['all']['trials']})" for p in policies])
    ax.invert_yaxis()
    ax.set_xlim(0, 1)
    ax.set_xlabel("share of trials")
    ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=4, fontsize=8, frameon=False)
    rates = [table[p]["all"]["switch_rate_hz"] for p in policies]
    bx.barh(y, rates, color="tab:blue")
    bx.set_yticks(y, [""] * len(policies))
    bx.invert_yaxis()
    bx.set_xlim(0, 1.2 * max(max(rates), 0.1))
    bx.set_xlabel("key switches per second")
    for yi, r in zip(y, rates, strict=True):
        bx.text(r, yi, f" {r:.2f}", va="center", fontsize=8)
    if panels == 3:
        cx = axes[2]
        jitter = np.random.default_rng(0)
        for yi, p in zip(y, policies, strict=True):
            times = np.asarray(unseen[p])
            if len(times):
                cx.plot(times, yi + jitter.uniform(-0.25, 0.25, len(times)), ".", color="tab:red")
                cx.plot([np.median(times)] * 2, [yi - 0.35, yi + 0.35], color="black", lw=2)
        cx.set_yticks(y, [""] * len(policies))
        cx.set_ylim(len(policies) - 0.5, -0.5)
        cx.set_xlim(left=0)
        cx.set_xlabel("out of view before the hit, s")
    fig.tight_layout()
    return _save(fig, path)


def save_course_paths(path, results: Sequence[CourseTrialResult], title: str | None = None):
    """One course's trials on its top-down map: each path, start X, end Y, collisions
    crossed (the paper's Figures 6-8)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from visavoid.evaluation.plots import _save, draw_map
    from visavoid.sim.worlds import make_world

    first = results[0].spec
    test = course_test(first.test)
    world = make_world(test.world, first.world_seed, **test.options)
    fig, ax = plt.subplots(figsize=(7.5, 6), dpi=110)
    draw_map(
        ax, world, paths={f"{r.spec.name} {i}": r.path for i, r in enumerate(results)}, starts=False
    )
    for r in results:
        ax.text(*r.path[0, :2], "X", ha="center", va="center", fontsize=11, weight="bold")
        ax.text(
            *r.path[-1, :2],
            "Y",
            ha="center",
            va="center",
            fontsize=11,
            weight="bold",
            color="red" if r.collided else "black",
        )
        if r.collided:
            ax.plot(*r.path[-1, :2], "x", color="red", ms=12, mew=2.5)
    ax.plot(*world.goal_m, "*", color="gold", ms=14, mec="black")
    ax.set_title(title or f"{first.test} (seed {first.world_seed})")
    return _save(fig, path)


__all__ = [
    "COURSE_TESTS",
    "OUTCOMES",
    "START_KINDS",
    "CourseTask",
    "CourseTest",
    "CourseTrialResult",
    "CourseTrialSpec",
    "course_test",
    "frame_keys",
    "in_view",
    "out_of_view_s",
    "outcome_shares",
    "run_course_trial",
    "run_course_trials",
    "save_course_paths",
    "save_course_summary",
    "start_pose",
    "summarize_courses",
]
