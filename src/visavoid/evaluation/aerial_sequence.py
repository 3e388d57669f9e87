"""Obstacles in sequence (the MRF paper's Figure 8): the aerial robot flies the `sequence`
course, a fence line and then a light pole, to a goal line 25 m on.

After every manoeuvre the robot turns back to the course's travel direction (the paper:
"re-oriented to its goal travel direction after each motion") and looks again; the models
of both classes run on every image and only manoeuvres safe for both are flown. A flight
ends at the goal line, at a collision, or after `max_steps` manoeuvres.

Beside the learned policy, two references fly the same courses: `truth`, the simulator's
per-pixel labels through the same masks and preference order (what a perfect obstacle
map would choose; `visavoid.mrf.baselines.TruthPolicy`, shared with the hover trials),
and `forward`, which never looks.

>>> result = fly_sequence(TruthPolicy(), world_seed=0)
>>> result.reached, result.collided, result.chosen[:2]
(True, False, ['up', 'forward'])
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from visavoid.core.step import Decision
from visavoid.mrf.baselines import SEQUENCE_CLASSES, TruthPolicy  # shared with the hover
from visavoid.robot.interfaces import Manoeuvre
from visavoid.tasks.sequence import SequenceResult, SequenceTask


class ForwardPolicy:
    """Always forward: the policy that never looks."""

    name = "forward"
    expert = False

    def __init__(self):
        self.info: dict = {}

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, obs) -> Manoeuvre:
        self.info = {"chosen": "forward"}
        return Manoeuvre("forward")

    def decide(self, obs) -> Decision:
        return Decision(self.act(obs), info={"chosen": "forward"})


def fly_sequence(
    policy,
    *,
    world_seed: int = 0,
    label: str | None = None,
    execution_noise_m: float = 0.0,
    seed: int = 0,
    max_steps: int = 12,
) -> SequenceResult:
    """Fly `policy` (a `decide(obs)` or `act(obs)` giving a `Manoeuvre`) over the sequence
    course."""
    from visavoid.runtime import rollout
    from visavoid.sim.aerial_robot import AerialSimRobot

    task = SequenceTask(
        world_seed=world_seed,
        label=label or getattr(policy, "name", type(policy).__name__),
        execution_noise_m=execution_noise_m,
        max_steps=max_steps,
    )
    with AerialSimRobot(task.world, task.config, seed=seed, start=task.start_pose) as robot:
        return rollout(robot, policy, task, seed=seed)


def run_sequences(
    policies: dict[str, Callable[[], object]],
    world_seeds: Sequence[int],
    *,
    execution_noise_m: float = 0.2,
    seed: int = 0,
    progress: bool = False,
) -> list[SequenceResult]:
    """Every policy (label -> factory) over every course seed, the same noise draws."""
    from tqdm import tqdm

    jobs = [(label, s) for label in policies for s in world_seeds]
    out = []
    built = {label: make() for label, make in policies.items()}
    for label, s in tqdm(jobs, desc="sequence flights", disable=not progress):
        flight = fly_sequence(
            built[label], world_seed=int(s), label=label,
            execution_noise_m=execution_noise_m, seed=seed + int(s),
        )  # fmt: skip
        out.append(flight)
    return out


def sequence_table(results: Sequence[SequenceResult]) -> dict:
    """label -> {flights, reached, collided, reached_rate, mean manoeuvres}."""
    table = {}
    for label in dict.fromkeys(r.label for r in results):
        rs = [r for r in results if r.label == label]
        table[label] = {
            "flights": len(rs),
            "reached": sum(r.reached for r in rs),
            "collided": sum(r.collided for r in rs),
            "reached_rate": sum(r.reached for r in rs) / len(rs),
            "manoeuvres": round(float(np.mean([len(r.chosen) for r in rs])), 2),
            "progress_m": round(float(np.mean([r.progress_m for r in rs])), 2),
        }
    return table


def sequence_markdown(table: dict) -> str:
    lines = ["| policy | flights | reached the goal | collided | manoeuvres | progress (m) |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for label, t in table.items():
        lines.append(f"| {label} | {t['flights']} | {t['reached']} ({100 * t['reached_rate']:.0f} "
                     f"%) | {t['collided']} | {t['manoeuvres']} | {t['progress_m']} |")  # fmt: skip
    return "\n".join(lines)


def save_sequence_map(path, results: Sequence[SequenceResult]) -> Path:
    """Figure 8's picture for one course: the map from above with every policy's path
    (obstacles red, the start a dot) and the altitude along the course (fence and pole
    drawn to their heights)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from visavoid.evaluation.plots import _save
    from visavoid.sim.worlds import make_world
    from visavoid.sim.worlds.outdoor import SEQUENCE_GOAL_X, SEQUENCE_START_X

    if not results:
        raise ValueError("save_sequence_map needs at least one flight.")
    world = make_world("sequence", results[0].world_seed)
    fig, (top, side) = plt.subplots(2, 1, figsize=(9, 7), height_ratios=(1.3, 1))
    for ob in world.obstacles:
        top.add_patch(plt.Polygon(ob.footprint(), closed=True, fc="#d62728", ec="black", lw=0.4))
        z0, z1 = ob.z_range_m
        half = ob.size_m[0]  # a cylinder's radius, a box's half length along x
        side.add_patch(Rectangle((ob.pos_m[0] - half, z0), 2 * half, z1 - z0, fc="#d62728",
                                 ec="none", alpha=0.6))  # fmt: skip
    for r in results:
        outcome = "reached" if r.reached else "collided" if r.collided else "stopped"
        line = top.plot(r.path[:, 0], r.path[:, 1], lw=1.6, label=f"{r.label}: {outcome}")
        side.plot(r.path[:, 0], r.path[:, 2], lw=1.6, color=line[0].get_color())
        if r.collided:
            top.plot(*r.path[-1, :2], "x", color=line[0].get_color(), ms=9, mew=2)
    x0, y0, _ = world.starts[0]
    for ax in (top, side):
        ax.axvline(SEQUENCE_GOAL_X, color="gold", lw=2, ls="--")
        ax.set_xlim(SEQUENCE_START_X - 1.5, SEQUENCE_GOAL_X + 3)
    top.plot(x0, y0, "o", color="#1f77b4", ms=8)
    top.set_ylim(-8, 8)
    top.set_aspect("equal")
    top.set_ylabel("y (m)")
    top.legend(loc="upper left", fontsize=8)
    top.set_title(f"Fence, then pole (course seed {world.seed}): from above")
    side.set_ylim(0, 9)
    side.set_xlabel("x along the course (m)")
    side.set_ylabel("altitude (m)")
    side.set_title("from the side")
    fig.tight_layout()
    return _save(fig, path)


__all__ = [
    "SEQUENCE_CLASSES",
    "ForwardPolicy",
    "SequenceResult",
    "SequenceTask",
    "TruthPolicy",
    "fly_sequence",
    "run_sequences",
    "save_sequence_map",
    "sequence_markdown",
    "sequence_table",
]
