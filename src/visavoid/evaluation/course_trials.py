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

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from visavoid.data.key_driving import DEFAULT_FPS, fumebot_config, switch_rate_hz
from visavoid.experts.key_operator import KEYS

START_KINDS = ("entrance", "wall45", "wall90", "gate0.6", "gate1.2")


@dataclass(frozen=True)
class CourseTest:
    """One of the paper's course tests: `world` with `options`, started as `start`."""

    name: str
    world: str
    options: dict = field(default_factory=dict)
    start: str = "entrance"


#: every test of the paper's Section 4, in its order
COURSE_TESTS: tuple[CourseTest, ...] = (
    CourseTest("corridor-a", "corridor-obstacles", {"variant": "a"}),
    CourseTest("corridor-b", "corridor-obstacles", {"variant": "b"}),
    CourseTest("corridor-c", "corridor-obstacles", {"variant": "c"}),
    CourseTest("cylinders", "cylinder-course", {"variant": "plain"}),
    CourseTest("cylinders-colours", "cylinder-course", {"variant": "colours"}),
    CourseTest("cylinders-boxes", "cylinder-course", {"variant": "boxes"}),
    CourseTest("gate", "gate", {"variant": "standing"}),
    CourseTest("gate-lying", "gate", {"variant": "lying"}),
    CourseTest("hallway-end", "hallway", {"variant": "end"}),
    CourseTest("hallway-middle", "hallway", {"variant": "middle"}),
    CourseTest("wall45", "corridor-obstacles", {"variant": "b"}, "wall45"),
    CourseTest("wall90", "corridor-obstacles", {"variant": "b"}, "wall90"),
    CourseTest("blue-wall", "blue-wall", {}),
    CourseTest("gate-0.6m", "gate", {"variant": "standing"}, "gate0.6"),
    CourseTest("gate-1.2m", "gate", {"variant": "standing"}, "gate1.2"),
)


def course_test(name: str) -> CourseTest:
    """The test called `name` (one of `COURSE_TESTS`)."""
    from visavoid._validation import did_you_mean

    tests = {t.name: t for t in COURSE_TESTS}
    if name not in tests:
        raise did_you_mean("Course test", name, tests)
    return tests[name]


def start_pose(world, kind: str, rng: np.random.Generator) -> tuple[float, float, float]:
    """A start pose of `kind` in `world` (see `START_KINDS`), jittered by `rng`."""
    if kind not in START_KINDS:
        raise ValueError(f"Start kind must be one of {START_KINDS}. Got {kind!r}.")
    if kind == "entrance":
        return world.starts[int(rng.integers(len(world.starts)))]
    if kind.startswith("wall"):
        # in a corridor along +x: 1.0-1.5 m in, on the centre line, turned to a side wall
        _, y0, _, y1 = world.bounds_m
        side = 1 if rng.random() < 0.5 else -1
        angle = math.radians(45 if kind == "wall45" else 90) + math.radians(rng.uniform(-5, 5))
        return float(rng.uniform(1.0, 1.5)), (y0 + y1) / 2, side * angle
    line_x = float(np.median([ob.pos_m[0] for ob in world.obstacles]))
    gx, gy = world.goal_m
    d = 0.6 if kind == "gate0.6" else 1.2
    x, y = line_x - d, gy + rng.uniform(-0.1, 0.1)
    return x, y, math.atan2(gy - y, gx - x) + math.radians(rng.uniform(-10, 10))


@dataclass(frozen=True)
class CourseTrialSpec:
    """One course trial.

    Attributes:
        policy: registered policy name ("cnn", or "course-operator" for the expert).
        test: a `COURSE_TESTS` name.
        world_seed: the course's seed (training collects on seeds below 1000).
        seed: the policy's, the robot's and the start's seed.
        seconds: time limit, simulated s.
        fps: control steps per second (the training frame rate).
        raw_size: camera frame (width, height), px.
        policy_options: keyword options of the policy factory (model=..., threshold=...).
        label: name for tables and plots.
    """

    policy: str
    test: str
    world_seed: int = 1000
    seed: int = 0
    seconds: float = 60.0
    fps: float = DEFAULT_FPS
    raw_size: tuple[int, int] = (160, 120)
    policy_options: dict = field(default_factory=dict)
    label: str | None = None

    @property
    def name(self) -> str:
        return self.label or self.policy


@dataclass
class CourseTrialResult:
    """What happened: `completed` (goal reached without a collision), `collided`,
    `unseen_collision` (what was hit lay outside the camera's view at that moment),
    `unseen_for_s` (with an unseen collision: how long what was hit had been out of view,
    s, the memory a pilot would have needed; the whole trial if it never was in view;
    None otherwise), `time_s`, `distance_m`, `switch_rate_hz` (key changes per second),
    `rejected_share` (frames the policy refused to decide), `stopped_share` (frames it
    pressed no key without a rejection: a brake, `cnn`'s `guard_brake_s`), `path` (n, 3)
    and `keys` (n,) (-1 = stop)."""

    spec: CourseTrialSpec
    completed: bool
    collided: bool
    unseen_collision: bool
    time_s: float
    distance_m: float
    switch_rate_hz: float
    rejected_share: float
    step_ms: float
    path: np.ndarray
    keys: np.ndarray
    unseen_for_s: float | None = None
    stopped_share: float = 0.0

    def summary(self) -> dict:
        return {
            "policy": self.spec.name,
            "test": self.spec.test,
            "world_seed": self.spec.world_seed,
            "seed": self.spec.seed,
            "completed": self.completed,
            "collided": self.collided,
            "unseen_collision": self.unseen_collision,
            "unseen_for_s": None if self.unseen_for_s is None else round(self.unseen_for_s, 3),
            "time_s": round(self.time_s, 3),
            "distance_m": round(self.distance_m, 3),
            "switch_rate_hz": round(self.switch_rate_hz, 3),
            "rejected_share": round(self.rejected_share, 4),
            "stopped_share": round(self.stopped_share, 4),
            "step_ms": round(self.step_ms, 3),
        }


def frame_keys(info: dict) -> tuple[int, bool, bool]:
    """(key index, -1 for none; rejected; stopped) of one frame from a policy's `info`:
    a frame without a key is a rejection unless the policy says it is not (a brake).

    >>> frame_keys({"key": "W"}), frame_keys({}), frame_keys({"key": None, "rejected": False})
    ((1, False, False), (-1, True, False), (-1, False, True))
    """
    key = info.get("key")
    pressed = key in KEYS
    refused = bool(info.get("rejected", not pressed))
    return (KEYS.index(key) if pressed else -1), refused, not pressed and not refused


def in_view(points: np.ndarray, pose: np.ndarray, camera, max_range_m: float = 8.0) -> bool:
    """True when any of `points` ((n, 2), m) lies inside the horizontal field of view of
    `camera` on a robot at `pose` ([x, y, yaw]); occlusion is ignored.

    >>> from visavoid.sim.robots.fumebot import FumeBotConfig
    >>> cam = FumeBotConfig().cameras[0]
    >>> in_view(np.array([[2.0, 0.0]]), np.zeros(3), cam), in_view(np.array([[0.0, 1.0]]),
    ...     np.zeros(3), cam)
    (True, False)
    """
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    cx, cy = (
        x + c * camera.pos_m[0] - s * camera.pos_m[1],
        y + s * camera.pos_m[0] + c * camera.pos_m[1],
    )
    rel = np.asarray(points, float) - (cx, cy)
    bearing = np.arctan2(rel[:, 1], rel[:, 0]) - (yaw + math.radians(camera.yaw_deg))
    bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
    dist = np.hypot(rel[:, 0], rel[:, 1])
    half = math.radians(camera.hfov_deg) / 2
    return bool(np.any((np.abs(bearing) <= half) & (dist > 0.0) & (dist <= max_range_m)))


def out_of_view_s(points: np.ndarray, poses: np.ndarray, camera, fps: float) -> float:
    """Seconds since any of `points` was last inside the view of `camera` over the poses
    `poses` ((n, 3), one per frame, the last the present); 0 when in view now, the whole
    span (n - 1 frames) when never.

    >>> from visavoid.sim.robots.fumebot import FumeBotConfig
    >>> cam = FumeBotConfig().cameras[0]
    >>> poses = np.array([[0.0, 0.0, 0.0]] * 3 + [[0.0, 0.0, 1.6]] * 2)  # turned away
    >>> out_of_view_s(np.array([[2.0, 0.0]]), poses, cam, fps=20.0)
    0.1
    """
    n = len(poses)
    for k in range(n - 1, -1, -1):
        if in_view(points, poses[k], camera):
            return (n - 1 - k) / fps
    return (n - 1) / fps


def _hit_points(world, pose: np.ndarray) -> np.ndarray:
    """Outline points of the obstacle or wall nearest to the robot at `pose`."""
    from visavoid.sim.worlds.base import points_segments_distance

    p = np.asarray(pose[:2], float)[None]
    best, points = math.inf, np.zeros((0, 2))
    for ob in world.obstacles:
        poly = ob.footprint()
        d = float(points_segments_distance(p, poly, np.roll(poly, -1, 0)).min())
        if d < best:
            best, points = d, poly
    for w in world.walls:
        a, b = np.asarray(w.start_m, float), np.asarray(w.end_m, float)
        d = float(points_segments_distance(p, a[None], b[None]).min())
        if d < best:
            n = max(2, int(np.linalg.norm(b - a) / 0.05))
            best, points = d, a + (b - a) * np.linspace(0, 1, n)[:, None]
    if len(points) and len(points) < 64:  # densify a polygon's outline
        ring = np.vstack([points, points[:1]])
        points = np.concatenate(
            [
                ring[i] + (ring[i + 1] - ring[i]) * np.linspace(0, 1, 8)[:, None]
                for i in range(len(ring) - 1)
            ]
        )
    return points


def run_course_trial(spec: CourseTrialSpec) -> CourseTrialResult:
    """Run one course trial in this process."""
    from visavoid.experts.key_operator import CourseOperator
    from visavoid.policies import make_policy
    from visavoid.robot.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world

    test = course_test(spec.test)
    world = make_world(test.world, spec.world_seed, **test.options)
    config = fumebot_config(spec.fps, spec.raw_size)
    rng = np.random.default_rng([spec.seed, spec.world_seed])
    start = start_pose(world, test.start, rng)
    judge = CourseOperator(world, config)  # for its goal test
    if spec.policy == "course-operator":
        policy = CourseOperator(world, config, **spec.policy_options)
    else:
        policy = make_policy(spec.policy, config, **spec.policy_options)
    policy.reset(spec.seed)
    robot = make_sim_robot(world, config, seed=spec.seed, start=start)
    poses, keys, step_s = [], [], []
    completed = collided = unseen = False
    unseen_for = None
    rejected = stopped = 0
    try:
        obs = robot.observe()
        poses.append(obs.truth.pose.copy())
        for _ in range(max(1, round(spec.seconds * spec.fps))):
            t0 = time.perf_counter()
            robot.apply(policy.act(obs))
            step_s.append(time.perf_counter() - t0)
            key, refused, braked = frame_keys(getattr(policy, "info", {}))
            keys.append(key)
            rejected += refused
            stopped += braked
            before = obs.truth.pose
            obs = robot.observe()
            poses.append(obs.truth.pose.copy())
            if obs.truth.collision:
                collided = True
                hit = _hit_points(world, obs.truth.pose)
                unseen = not in_view(hit, before, config.cameras[0])
                if unseen:  # up to the frame the policy last decided on
                    unseen_for = out_of_view_s(
                        hit, np.array(poses[:-1]), config.cameras[0], spec.fps
                    )
                break
            if judge.done(*obs.truth.pose[:2]):
                completed = True
                break
    finally:
        robot.close()
    path = np.array(poses)
    keys_arr = np.array(keys, np.int8)
    return CourseTrialResult(
        spec=spec,
        completed=completed,
        collided=collided,
        unseen_collision=unseen,
        time_s=len(keys) / spec.fps,
        distance_m=float(np.linalg.norm(np.diff(path[:, :2], axis=0), axis=1).sum()),
        switch_rate_hz=switch_rate_hz(keys_arr, spec.fps),
        rejected_share=rejected / max(1, len(keys)),
        stopped_share=stopped / max(1, len(keys)),
        step_ms=float(np.median(step_s) * 1000) if step_s else 0.0,
        path=path,
        keys=keys_arr,
        unseen_for_s=unseen_for,
    )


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
