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

Not in the paper: **passed**, the chosen manoeuvre flown (with the noise) touched nothing
*and* ended past the obstacle along the hover's line of sight to it
(`visavoid.tasks.aerial`), a success a manoeuvre that only keeps away cannot meet; with it
`avoidable` (some manoeuvre of the library flies clear) and `passable` (some flies clear
and ends past the obstacle), the ceilings of the two successes.

For vertical obstacles the paper's order starts with diagonal-left, and one obstacle ahead
seldom blocks a diagonal, so a policy that never looks does well on that protocol. With
`flank=True` (not in the paper) a copy of an obstacle of the trial's class stands on the
path of the left or the right diagonal (the side drawn from the trial's seed), 2.5-5 m out
and in view: a fixed choice now fails about half the time and only the image tells which
side is free.

**The harder protocol** (`HARDER`: `placement="random"` and `flank=True`; not in the paper):
the hover is also moved along its line of sight to 2-4 m from the obstacle (so that every
manoeuvre reaches past it) and turned by up to 20°, both drawn from the trial's seeds, so
the obstacle ahead can stand in the way of a diagonal too. `aerial_comparison` runs the
`mrf` policy and the references (`blind`, `random`, `truth`: `visavoid.mrf.baselines`) on
the same trials and gives every rate with its Wilson interval; measured in
docs/aerial-trials-notes.md ("A harder protocol and its baselines").
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from visavoid._validation import check_range
from visavoid.errors import ConfigError
from visavoid.evaluation.protocol import format_rate, rate
from visavoid.robot.interfaces import MANOEUVRES
from visavoid.tasks.aerial import (
    CLASS_WORLDS,
    FALSE_SHARE_MAX,
    FOUND_MIN,
    PLACEMENTS,
    POLICIES,
    AerialTrialResult,
    AerialTrialSpec,
    HoverTask,
)

#: the harder protocol's options of `AerialTrialSpec` (see the module docstring)
HARDER = {"placement": "random", "flank": True}
#: the policies `aerial_comparison` runs by default: the references, then the learned one
COMPARISON_POLICIES = ("blind", "random", "truth", "mrf")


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
        overall, blocked, overall_blocked, unavoidable, overall_avoidable, passed,
        passable, passed_passable, all_unsafe, chosen (manoeuvre -> share),
        spikes_per_frame, energy_j_per_frame, median_ms}. Classification and found are
        over the trials whose policy made a map (NaN for `blind` and `random`).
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
    passable = [r for r in rs if r.passable]
    mapped = [r for r in rs if not np.isnan(r.found)]
    spikes = [r.n_spikes for r in rs if r.n_spikes is not None]
    energy = [r.energy_j for r in rs if r.energy_j is not None]
    return {
        "trials": len(rs),
        "classification": share(r.classification_ok for r in mapped),
        "verdicts": share(r.verdicts_ok for r in rs),
        "found": share(r.found for r in mapped),
        "motion": share(r.motion_ok for r in rs),
        "overall": share(r.success for r in rs),
        "blocked": len(blocked),
        "overall_blocked": share(r.success for r in blocked),
        "unavoidable": len(rs) - len(avoidable),
        "overall_avoidable": share(r.success for r in avoidable),
        "passed": share(r.passed for r in rs),
        "passable": len(passable),
        "passed_passable": share(r.passed for r in passable),
        "all_unsafe": share(r.all_unsafe for r in rs),
        "chosen": {m: share(r.chosen == m for r in rs) for m in MANOEUVRES},
        "spikes_per_frame": float(np.mean(spikes)) if spikes else None,
        "energy_j_per_frame": float(np.mean(energy)) if energy else None,
        "median_ms": float(np.median([r.ms for r in rs])),
    }


def table_two_markdown(table: dict) -> str:
    """Table II as markdown, one row per label and class ("passed": clear and past the
    obstacle; "passable": trials where some manoeuvre is; "-": no map to classify)."""
    head = ("policy", "class", "tests", "class.", "motion", "overall", "blocked",
            "overall when blocked", "unavoidable", "passed", "passable", "spikes/frame",
            "energy/frame", "ms")  # fmt: skip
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
            c = r["classification"]
            classified = "-" if np.isnan(c) else f"{100 * c:.1f} %"
            lines.append(
                f"| {label} | {klass} | {r['trials']} | {classified} | "
                f"{100 * r['motion']:.1f} % | {100 * r['overall']:.1f} % | {r['blocked']} | "
                f"{blocked_rate} | {r['unavoidable']} | {100 * r['passed']:.1f} % | "
                f"{r['passable']} | {spikes} | {energy} | {r['median_ms']:.1f} |"
            )
    return "\n".join(lines)


def aerial_comparison(
    model,
    classes: Sequence[str],
    trials: int,
    *,
    world_seed: int,
    seed: int = 0,
    placement: str = "paper",
    flank: bool = False,
    policies: Sequence[str] = COMPARISON_POLICIES,
    execution_noise_m: float = 0.2,
    workers: int = 2,
    progress: bool = False,
) -> dict:
    """Every policy of `policies` on the same hover trials: `trials` per class from world
    seed `world_seed` on (`aerial_specs`), the same hovers, flank obstacles and noise draws.

    The paper's protocol is `placement="paper", flank=False`; the harder one `**HARDER`
    (`placement="random", flank=True`). The caller picks the seeds: validation seeds
    (50,000-59,999, `visavoid.evaluation.protocol`) for every choice, the reserved test
    seeds for the benchmark's figures only.

    Args:
        model: the region model (`visavoid train mrf`) for "mrf"; None when `policies`
            holds only references.
        classes: the obstacle classes faced, each in its world ("tree", "fence", "pole").
        trials: trials per class and policy.
        world_seed, seed: the first world seed and the first robot seed.
        placement, flank: the protocol (`AerialTrialSpec`).
        policies: hover-trial policies (`visavoid.tasks.aerial.POLICIES`).
        execution_noise_m: per-axis noise of the flown waypoints, m.
        workers: processes running trials.

    Returns:
        {"protocol": the options above, "table": policy -> class (and "total") ->
        {"trials": n, "passed", "overall", "motion", "classification" (None for a policy
        without a map), "blocked", "avoidable", "passable", "passed_when_passable":
        `protocol.rate` records (rate, k, n and the 95 % Wilson interval), "chosen":
        manoeuvre -> share}, "trials": the trials' `summary()` records}.

    Raises:
        ConfigError: an unknown policy or placement, or "mrf" without a model.

    >>> out = aerial_comparison(None, ["pole"], 1, world_seed=50_000, policies=["blind"],
    ...                         workers=1)
    >>> out["table"]["blind"]["pole"]["overall"]["n"], out["protocol"]["placement"]
    (1, 'paper')
    """
    unknown = [p for p in policies if p not in POLICIES]
    if unknown or not policies:
        raise ConfigError(
            f"aerial_comparison runs hover-trial policies of {list(POLICIES)}; got "
            f"{list(policies)}."
        )
    if placement not in PLACEMENTS:
        raise ConfigError(f"placement must be one of {list(PLACEMENTS)}; got {placement!r}.")
    if "mrf" in policies and model is None:
        raise ConfigError(
            "aerial_comparison: policy 'mrf' needs a region model (`visavoid train mrf`); "
            "pass model=PATH or leave 'mrf' out of policies."
        )
    protocol = {"classes": list(classes), "trials": int(trials), "world_seed": int(world_seed),
                "seed": int(seed), "placement": placement, "flank": bool(flank),
                "execution_noise_m": float(execution_noise_m),
                "policies": list(policies)}  # fmt: skip
    specs = []
    for policy in policies:
        specs += aerial_specs(
            classes, "" if model is None else str(model), trials, world_seed=world_seed,
            seed=seed, placement=placement, flank=flank, policy=policy,
            execution_noise_m=execution_noise_m,
        )  # fmt: skip
    results = run_aerial_trials(specs, workers=workers, progress=progress)
    table = {}
    for policy in policies:
        mine = [r for r in results if r.spec.policy == policy]
        groups = {k: [r for r in mine if r.spec.klass == k] for k in classes}
        groups["total"] = mine
        table[policy] = {k: _rate_records(v) for k, v in groups.items()}
    return {"protocol": protocol, "table": table, "trials": [r.summary() for r in results]}


def _rate_records(rs: Sequence[AerialTrialResult]) -> dict:
    def count(flags) -> dict:
        flags = [bool(f) for f in flags]
        return rate(sum(flags), len(flags))

    mapped = [r for r in rs if not np.isnan(r.found)]
    return {
        "trials": len(rs),
        "passed": count(r.passed for r in rs),
        "overall": count(r.success for r in rs),
        "motion": count(r.motion_ok for r in rs),
        "classification": count(r.classification_ok for r in mapped) if mapped else None,
        "blocked": count(r.blocked for r in rs),
        "avoidable": count(r.avoidable for r in rs),
        "passable": count(r.passable for r in rs),
        "passed_when_passable": count(r.passed for r in rs if r.passable),
        "chosen": {
            m: round(float(np.mean([r.chosen == m for r in rs])), 4) if rs else None
            for m in MANOEUVRES
        },
    }


def comparison_markdown(comparison: dict) -> str:
    """`aerial_comparison`'s table as markdown: one row per policy and class, each rate
    as "85 % [78-90] (17/20)"."""
    cols = ("passed", "overall", "motion", "classification", "avoidable", "passable")
    head = ("policy", "class", "passed (clear, past)", "overall (clear)", "motion",
            "class.", "avoidable", "passable")  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for policy, rows in comparison["table"].items():
        for klass, r in rows.items():
            cells = ["-" if r[c] is None else format_rate(r[c]) for c in cols]
            lines.append(f"| {policy} | {klass} | " + " | ".join(cells) + " |")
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
    "COMPARISON_POLICIES",
    "FALSE_SHARE_MAX",
    "FOUND_MIN",
    "HARDER",
    "AerialTrialResult",
    "AerialTrialSpec",
    "HoverTask",
    "aerial_comparison",
    "aerial_specs",
    "comparison_markdown",
    "run_aerial_trial",
    "run_aerial_trials",
    "save_trial_sheet",
    "table_two",
    "table_two_markdown",
]
