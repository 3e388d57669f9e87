"""Aerial avoidance trials (the MRF paper's Table II): hover before an obstacle, capture one
image, pick a manoeuvre with the `mrf` policy, fly it.

A trial starts at one of an outdoor world's hover starts: 2.5-7.5 m before an obstacle of
the trial's class, facing it (`visavoid.sim.worlds.outdoor`). Before the policy flies, every
manoeuvre of the library is flown exactly from the start to learn which are truly safe.
Three rates, as the paper's:

- **classification**: the obstacle map was right where the controller looks (the union of
  the default masks of the preference order's manoeuvres): it labels at least half of the
  true obstacle pixels there (`found`), and obstacle on less than 10 % of the truly free
  ones (`false_share`; the policy's default threshold), so that false alarms alone cannot
  make a free mask unsafe. It judges the map, not the policy's threshold or masks. (Comparing
  each mask's verdict on the map with its verdict on the true labels is also reported,
  as `verdicts_ok`; it counts a conservative map of a thin pole as wrong even when the
  pole blocks the way.)
- **motion**: the chosen manoeuvre is safe (its exact flight touches nothing);
- **overall**: the chosen manoeuvre, flown with the robot's execution noise, touched nothing.

`blocked` marks the trials whose forward flight would hit something: there the policy had
to see the obstacle and evade it.

For vertical obstacles the paper's order starts with diagonal-left, and one obstacle ahead
seldom blocks a diagonal, so a policy that never looks does well on that protocol. With
`flank=True` (not in the paper) a copy of an obstacle of the trial's class stands on the
path of the left or the right diagonal (the side drawn from the trial's seed), 2.5-5 m out
and in view: a fixed choice now fails about half the time and only the image tells which
side is free.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from visavoid._validation import check_range
from visavoid.robot.interfaces import MANOEUVRES
from visavoid.tasks.aerial import (
    CLASS_WORLDS,
    FALSE_SHARE_MAX,
    FOUND_MIN,
    AerialTrialResult,
    AerialTrialSpec,
    HoverTask,
)


def run_aerial_trial(spec: AerialTrialSpec, *, keep_image: bool = False):
    """Run one trial; with `keep_image`, return `(result, image, policy.info)`."""
    from visavoid.runtime import rollout
    from visavoid.sim.aerial_robot import AerialSimRobot

    task = HoverTask(spec)
    policy = task.make_policy()
    with AerialSimRobot(task.world, task.config, seed=spec.seed, start=task.start_pose) as robot:
        result = rollout(robot, policy, task)
    return (result, task.image, policy.info) if keep_image else result


def run_aerial_trials(
    specs: Sequence[AerialTrialSpec], *, workers: int = 2, progress: bool = True
) -> list[AerialTrialResult]:
    """Run `specs` in `workers` processes (1: in this process); results in spec order."""
    from visavoid.evaluation.trials import run_parallel

    return run_parallel(
        run_aerial_trial, specs, workers=workers, progress=progress, desc="aerial trials"
    )


def aerial_specs(
    classes: Sequence[str],
    model: str,
    trials: int,
    *,
    world_seed: int = 0,
    seed: int = 0,
    **options,
) -> list[AerialTrialSpec]:
    """`trials` trials per class: every hover start of world seed `world_seed`, then of the
    next seeds, until there are enough. `options` go to every `AerialTrialSpec`."""
    from visavoid.sim.worlds import make_world

    check_range("aerial_specs", "trials", trials, 1, kind=int)
    specs = []
    for klass in classes:
        probe = AerialTrialSpec(klass, str(model), **options)
        w_seed, made = world_seed, 0
        while made < trials:
            n_starts = len(make_world(probe.world_name, w_seed).starts)
            for start in range(min(n_starts, trials - made)):
                specs.append(
                    dataclasses.replace(
                        probe, world_seed=w_seed, start=start, seed=seed + len(specs)
                    )
                )
                made += 1
            w_seed += 1
    return specs


def table_two(results: Sequence[AerialTrialResult]) -> dict:
    """Table II: per label, per class and in total, the three success rates and more.

    Returns:
        label -> class (and "total") -> {trials, classification, verdicts, found, motion,
        overall, blocked, overall_blocked, unavoidable, overall_avoidable, all_unsafe,
        chosen (manoeuvre -> share), spikes_per_frame, energy_j_per_frame, median_ms}.
    """
    out: dict = {}
    for label in dict.fromkeys(r.spec.name for r in results):
        mine = [r for r in results if r.spec.name == label]
        groups = {k: [r for r in mine if r.spec.klass == k] for k in dict.fromkeys(
            r.spec.klass for r in mine)}  # fmt: skip
        groups["total"] = mine
        out[label] = {k: _rates(v) for k, v in groups.items()}
    return out


def _rates(rs: Sequence[AerialTrialResult]) -> dict:
    def share(flags) -> float:
        flags = list(flags)
        return float(np.mean(flags)) if flags else float("nan")

    blocked = [r for r in rs if r.blocked]
    avoidable = [r for r in rs if r.avoidable]
    spikes = [r.n_spikes for r in rs if r.n_spikes is not None]
    energy = [r.energy_j for r in rs if r.energy_j is not None]
    return {
        "trials": len(rs),
        "classification": share(r.classification_ok for r in rs),
        "verdicts": share(r.verdicts_ok for r in rs),
        "found": share(r.found for r in rs),
        "motion": share(r.motion_ok for r in rs),
        "overall": share(r.success for r in rs),
        "blocked": len(blocked),
        "overall_blocked": share(r.success for r in blocked),
        "unavoidable": len(rs) - len(avoidable),
        "overall_avoidable": share(r.success for r in avoidable),
        "all_unsafe": share(r.all_unsafe for r in rs),
        "chosen": {m: share(r.chosen == m for r in rs) for m in MANOEUVRES},
        "spikes_per_frame": float(np.mean(spikes)) if spikes else None,
        "energy_j_per_frame": float(np.mean(energy)) if energy else None,
        "median_ms": float(np.median([r.ms for r in rs])),
    }


def table_two_markdown(table: dict) -> str:
    """Table II as markdown, one row per label and class."""
    head = ("policy", "class", "tests", "class.", "motion", "overall", "blocked",
            "overall when blocked", "unavoidable", "spikes/frame", "energy/frame",
            "ms")  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for label, rows in table.items():
        for klass, r in rows.items():
            spikes = "-" if r["spikes_per_frame"] is None else f"{r['spikes_per_frame']:.0f}"
            energy = (
                "-"
                if r["energy_j_per_frame"] is None
                else (f"{r['energy_j_per_frame'] * 1e9:.2f} nJ")
            )
            blocked_rate = "-" if not r["blocked"] else f"{100 * r['overall_blocked']:.1f} %"
            lines.append(
                f"| {label} | {klass} | {r['trials']} | {100 * r['classification']:.1f} % | "
                f"{100 * r['motion']:.1f} % | {100 * r['overall']:.1f} % | {r['blocked']} | "
                f"{blocked_rate} | {r['unavoidable']} | {spikes} | {energy} | "
                f"{r['median_ms']:.1f} |"
            )
    return "\n".join(lines)


def save_trial_sheet(path, shots, *, title: str | None = None, columns: int = 4):
    """A PNG of trials: each camera image with the masks (green safe, red not; the chosen
    one bold) over the obstacle map, and the outcome.

    Args:
        shots: `(result, image, info)` tuples from `run_aerial_trial(..., keep_image=True)`.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from visavoid.evaluation.plots import _save
    from visavoid.mrf.metrics import cells_to_pixels

    if not shots:
        raise ValueError("save_trial_sheet needs at least one trial.")
    n = len(shots)
    cols = min(columns, n)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.75 * rows), dpi=100,
                             squeeze=False)  # fmt: skip
    for ax in axes.flat:
        ax.axis("off")
    for ax, (result, image, info) in zip(axes.flat, shots, strict=False):
        h, w = image.shape[:2]
        cell = info["labels"].shape[-2:]
        obstacle = cells_to_pixels(info["obstacle"], (h // cell[0], w // cell[1]), (h, w))
        shown = image.astype(np.float32) / 255.0
        shown[obstacle] = 0.5 * shown[obstacle] + 0.5 * np.array([1.0, 0.1, 0.6])
        ax.imshow(shown)
        from visavoid.mrf.policy import DEFAULT_MASKS

        for mask in DEFAULT_MASKS:
            if mask.manoeuvre not in result.order:
                continue
            x0, x1, y0, y1 = mask.box
            safe = result.predicted_safe[mask.manoeuvre]
            chosen = mask.manoeuvre == result.chosen
            ax.add_patch(Rectangle(
                (x0 * w - 0.5, y0 * h - 0.5), (x1 - x0) * w, (y1 - y0) * h, fill=False,
                edgecolor="lime" if safe else "red", lw=3.0 if chosen else 1.0,
                ls="-" if chosen else "--"))  # fmt: skip
        verdict = "avoided" if result.success else "HIT"
        ax.set_title(
            f"{result.spec.klass} {result.spec.world_seed}/{result.spec.start}: "
            f"{result.chosen}, {verdict}",
            fontsize=8,
            color="black" if result.success else "red",
        )
    fig.suptitle(title or "aerial trials: masks (green safe, red not, bold chosen)", fontsize=9)
    return _save(fig, path)


__all__ = [
    "CLASS_WORLDS",
    "FALSE_SHARE_MAX",
    "FOUND_MIN",
    "AerialTrialResult",
    "AerialTrialSpec",
    "HoverTask",
    "aerial_specs",
    "run_aerial_trial",
    "run_aerial_trials",
    "save_trial_sheet",
    "table_two",
    "table_two_markdown",
]
