"""The ground trial: a policy drives a ground robot in a world from a start pose for a while.

`TrialSpec` names the trial, `GroundTask` runs it (start pose, stop at the time limit or the
first collision, the `TrialResult` metrics) under `visavoid.runtime.rollout`.

>>> from visavoid.robot.specs import PioneerConfig
>>> spec = TrialSpec(policy="constant", world="corridor", duration_s=0.5)
>>> task = GroundTask(spec, world=None, robot_config=PioneerConfig())
>>> task.n_steps, task.start_pose
(5, 0)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from visavoid._validation import check_range
from visavoid.core.step import Step


@dataclass(frozen=True)
class TrialSpec:
    """One closed-loop trial.

    Attributes:
        policy: registered policy name (see `visavoid.policies.policy_names()`).
        world: registered world name.
        world_seed: the world's seed.
        start: index into `world.starts`, or an explicit `(x_m, y_m, yaw_rad)`.
        duration_s: simulated time, s.
        seed: the policy's and robot's seed.
        robot: simulated ground robot.
        policy_options: keyword options of the policy factory.
        world_options: options of the world generator.
        stop_on_collision: end the trial at the first collision.
        label: name for tables and plots (defaults to the policy name).
    """

    policy: str
    world: str
    world_seed: int = 0
    start: int | tuple[float, float, float] = 0
    duration_s: float = 60.0
    seed: int = 0
    robot: str = "pioneer"
    policy_options: dict = field(default_factory=dict)
    world_options: dict = field(default_factory=dict)
    stop_on_collision: bool = True
    label: str | None = None

    def __post_init__(self) -> None:
        check_range("TrialSpec", "duration_s", self.duration_s, 0.0, low_open=True)

    @property
    def name(self) -> str:
        return self.label or self.policy


@dataclass
class TrialResult:
    """What happened in a trial.

    Attributes:
        spec: the trial.
        collided: whether the robot touched anything but the floor.
        steps: control steps run.
        time_to_collision_s: simulated time of the first collision, or None.
        distance_m: distance driven, m (to the first collision if it stopped there).
        min_clearance_m: smallest gap between the robot's footprint disc and any obstacle or
            wall over the trial, m (0 when touching).
        switch_rate_hz: how often the commanded yaw rate changed by more than 1 °/s, per s.
        step_ms: median wall time of one step (policy + robot), ms.
        modes: share of steps per `policy.info["mode"]` value, when the policy reports one.
        area_m2: floor area of the distinct 0.5 m grid cells the path went through, m²: a
            robot circling on the spot drives far but covers little.
        path: (steps + 1, 3) poses `[x_m, y_m, yaw_rad]`.
        reference_distance_m: the distance the reference (the VFF laser expert) drove from
            the same start in the same world and time, m; None until `score_success`.
        success: collision-free and at least `PROGRESS_SHARE` of the reference's distance
            (and `MIN_PROGRESS_M`): None until `score_success`. Standing still or
            spinning on the spot never succeeds.
    """

    spec: TrialSpec
    collided: bool
    steps: int
    time_to_collision_s: float | None
    distance_m: float
    min_clearance_m: float
    switch_rate_hz: float
    step_ms: float
    modes: dict[str, float]
    area_m2: float
    path: np.ndarray
    reference_distance_m: float | None = None
    success: bool | None = None

    def score(self, reference_distance_m: float) -> None:
        """Set `success` against the reference's distance from the same start."""
        self.reference_distance_m = float(reference_distance_m)
        self.success = ground_success(self.collided, self.distance_m, reference_distance_m)

    def summary(self) -> dict:
        """JSON-able numbers (no path)."""
        return {
            "policy": self.spec.name,
            "world": self.spec.world,
            "world_seed": self.spec.world_seed,
            "start": self.spec.start,
            "seed": self.spec.seed,
            "collided": self.collided,
            "steps": self.steps,
            "time_to_collision_s": self.time_to_collision_s,
            "distance_m": round(self.distance_m, 4),
            "min_clearance_m": round(self.min_clearance_m, 4),
            "switch_rate_hz": round(self.switch_rate_hz, 4),
            "step_ms": round(self.step_ms, 3),
            "modes": self.modes,
            "area_m2": self.area_m2,
            "reference_distance_m": None
            if self.reference_distance_m is None
            else round(self.reference_distance_m, 4),
            "success": self.success,
        }


#: a ground trial succeeds when collision-free and it drove at least this share of the
#: distance the reference (the VFF expert) drives from the same start ...
PROGRESS_SHARE = 0.5
#: ... and at least this far, m (a reference that is itself stuck sets no bar of zero)
MIN_PROGRESS_M = 0.5
#: the reference policy of ground success: the laser VFF expert with its fail-safe
REFERENCE_POLICY = "vff"


def ground_success(collided: bool, distance_m: float, reference_distance_m: float) -> bool:
    """Success of a ground trial: no collision, and at least `PROGRESS_SHARE` of the
    reference's distance from the same start (and `MIN_PROGRESS_M`). "Collision-free" alone
    is met by a robot that stands still; this is not.

    >>> ground_success(False, 6.0, 10.0), ground_success(False, 4.0, 10.0)
    (True, False)
    >>> ground_success(False, 0.0, 0.0), ground_success(True, 9.0, 10.0)
    (False, False)
    """
    need = max(PROGRESS_SHARE * reference_distance_m, MIN_PROGRESS_M)
    return (not collided) and distance_m >= need


def trial_result(
    spec: TrialSpec,
    world,
    robot_config,
    poses: Sequence[np.ndarray],
    yaw_rates: Sequence[float],
    step_s: Sequence[float],
    modes: dict[str, int],
    collided_at: int | None,
) -> TrialResult:
    """The numbers of a finished trial loop: `poses` (steps + 1 `[x, y, yaw]`), executed yaw
    rates, wall time and policy mode of each step, and the step of the first collision."""
    period = robot_config.control_period_s
    path = np.array(poses)
    clearance = min(world.clearance_m(x, y, max_height_m=1.0) for x, y, _ in path)
    steps = len(path) - 1
    switches = int(np.sum(np.abs(np.diff(yaw_rates)) > math.radians(1.0)))
    return TrialResult(
        spec=spec,
        collided=collided_at is not None,
        steps=steps,
        time_to_collision_s=None if collided_at is None else round(collided_at * period, 9),
        distance_m=float(np.linalg.norm(np.diff(path[:, :2], axis=0), axis=1).sum()),
        min_clearance_m=0.0
        if collided_at
        else max(0.0, clearance - robot_config.footprint_radius_m),
        switch_rate_hz=switches / (steps * period),
        step_ms=float(np.median(step_s) * 1000),
        modes={m: round(c / steps, 4) for m, c in sorted(modes.items())},
        area_m2=covered_area_m2(path),
        path=path,
    )


def covered_area_m2(path: np.ndarray, cell_m: float = 0.5) -> float:
    """Floor area of the distinct `cell_m` grid cells that `path` ((n, 2+) positions, m)
    passes through, m²; the path is sampled every `cell_m / 4` so that no cell is skipped.

    >>> covered_area_m2(np.array([[0.1, 0.1], [1.9, 0.1]]))  # 1.8 m along one row of cells
    1.0
    """
    pts = np.asarray(path, dtype=float)[:, :2]
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    fine = [pts[:1]]
    for a, b, n in zip(pts[:-1], pts[1:], np.ceil(seg / (cell_m / 4)).astype(int), strict=True):
        fine.append(a + (b - a) * (np.arange(1, n + 1)[:, None] / max(n, 1)))
    cells = np.unique(np.floor(np.concatenate(fine) / cell_m).astype(np.int64), axis=0)
    return round(float(len(cells) * cell_m**2), 4)


class GroundTask:
    """A `TrialSpec` as a task: start at `spec.start`, stop after `spec.duration_s` (at
    least one step) or at the first collision (`spec.stop_on_collision`), metrics a
    `TrialResult`.

    Args:
        spec: the trial.
        world: the world the robot drives in (for the clearance metric).
        robot_config: the robot's config (control period, footprint).

    Attributes:
        start_pose: where the robot is built (`make_sim_robot(..., start=task.start_pose)`).
        n_steps: the time limit, control steps.
    """

    def __init__(self, spec: TrialSpec, world, robot_config):
        self.spec, self.world, self.robot_config = spec, world, robot_config
        self.start_pose = spec.start
        self.n_steps = max(1, round(spec.duration_s / robot_config.control_period_s))

    def start(self, robot):
        obs = robot.observe()
        self.poses = [obs.truth.pose.copy()]
        self.yaw_rates: list[float] = []
        self.step_s: list[float] = []
        self.modes: dict[str, int] = {}
        self.collided_at: int | None = None
        return obs

    def update(self, robot, step: Step) -> bool:
        obs = step.next_observation
        self.step_s.append(step.act_s + step.apply_s + step.observe_s)
        self.poses.append(obs.truth.pose.copy())
        self.yaw_rates.append(step.executed.w_rad_s)
        mode = step.info.get("mode")
        if mode is not None:
            self.modes[mode] = self.modes.get(mode, 0) + 1
        if obs.truth.collision and self.collided_at is None:
            self.collided_at = step.index + 1
            if self.spec.stop_on_collision:
                return True
        return step.index + 1 >= self.n_steps

    def next_observation(self, robot, step: Step):
        return step.next_observation

    def metrics(self) -> TrialResult:
        return trial_result(
            self.spec,
            self.world,
            self.robot_config,
            self.poses,
            self.yaw_rates,
            self.step_s,
            self.modes,
            self.collided_at,
        )
