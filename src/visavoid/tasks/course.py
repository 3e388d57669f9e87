"""The FumeBot course task (paper Section 4): a key-pressing policy drives a course from its
entrance (or a harder start) to its goal.

`CourseTrialSpec` names a trial, `CourseTask` runs it: the start pose drawn from the
trial's seed, a stop at the goal, the first collision or the time limit, and the
`CourseTrialResult` metrics (completion, whether what was hit had left the camera's view,
keys, switch rate).

>>> [t.name for t in COURSE_TESTS][-2:]
['gate-0.6m', 'gate-1.2m']
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from visavoid.core.step import Step
from visavoid.robot.fumebot_keys import DEFAULT_FPS, KEYS, fumebot_config, switch_rate_hz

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


def course_tests(text: str) -> list[str]:
    """The test names of `text`: `all`, or names comma-separated (each checked, with the
    closest names when unknown).

    >>> course_tests("wall90, gate"), len(course_tests("all"))
    (['wall90', 'gate'], 15)
    """
    from visavoid.errors import ConfigError

    names = [t.strip() for t in text.split(",") if t.strip()]
    if names == ["all"]:
        return [t.name for t in COURSE_TESTS]
    if not names:
        raise ConfigError(f"No course test in {text!r}; e.g. all, or wall45,gate.")
    for name in names:
        course_test(name)  # an unknown name fails here
    return names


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


def give_goal(policy, world, start_pose) -> None:
    """Tell a policy that drives to a goal (`wants_goal`: a `cnn` goal model) where
    `world`'s goal lies from the robot's `start_pose` (x, y, yaw); others are left alone."""
    if getattr(policy, "wants_goal", False) and world.goal_m is not None:
        from visavoid.fumebot.samples import goal_in_robot_frame

        policy.set_goal(goal_in_robot_frame(start_pose, world.goal_m)[0])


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
        world_options: more options of the course's world, on top of the test's own
            (`{"randomize": True}`: domain randomisation, as `collect-keys --randomize`).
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
    world_options: dict = field(default_factory=dict)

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

    >>> from visavoid.robot.specs import FumeBotConfig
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

    >>> from visavoid.robot.specs import FumeBotConfig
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


class CourseTask:
    """A `CourseTrialSpec` as a task.

    Building it makes the course world and the robot config and draws the start pose from
    `(spec.seed, spec.world_seed)`; the rollout stops at the first collision, at the goal
    (the course operator's goal test) or after `spec.seconds` (at least one frame).

    Attributes:
        test: the `CourseTest`.
        world: the course.
        config: the FumeBot config (`spec.fps`, `spec.raw_size`).
        start_pose: `(x_m, y_m, yaw_rad)`.
        n_steps: the time limit, frames.

    >>> task = CourseTask(CourseTrialSpec("scripted", "gate", seconds=2.0, fps=20.0))
    >>> task.n_steps, task.test.world
    (40, 'gate')
    """

    def __init__(self, spec: CourseTrialSpec):
        from visavoid.fumebot.operator import CourseOperator
        from visavoid.sim.worlds import make_world

        self.spec = spec
        self.test = course_test(spec.test)
        options = {**self.test.options, **spec.world_options}
        self.world = make_world(self.test.world, spec.world_seed, **options)
        self.config = fumebot_config(spec.fps, spec.raw_size)
        rng = np.random.default_rng([spec.seed, spec.world_seed])
        self.start_pose = start_pose(self.world, self.test.start, rng)
        self.judge = CourseOperator(self.world, self.config)  # for its goal test
        self.n_steps = max(1, round(spec.seconds * spec.fps))

    def start(self, robot):
        obs = robot.observe()
        self.poses = [obs.truth.pose.copy()]
        self.keys: list[int] = []
        self.step_s: list[float] = []
        self.completed = self.collided = self.unseen = False
        self.unseen_for: float | None = None
        self.rejected = self.stopped = 0
        return obs

    def update(self, robot, step: Step) -> bool:
        self.step_s.append(step.act_s + step.apply_s)
        key, refused, braked = frame_keys(step.info)
        self.keys.append(key)
        self.rejected += refused
        self.stopped += braked
        before = step.observation.truth.pose
        obs = step.next_observation
        self.poses.append(obs.truth.pose.copy())
        if obs.truth.collision:
            self.collided = True
            camera = self.config.cameras[0]
            hit = _hit_points(self.world, obs.truth.pose)
            self.unseen = not in_view(hit, before, camera)
            if self.unseen:  # up to the frame the policy last decided on
                self.unseen_for = out_of_view_s(
                    hit, np.array(self.poses[:-1]), camera, self.spec.fps
                )
            return True
        if self.judge.done(*obs.truth.pose[:2]):
            self.completed = True
            return True
        return len(self.keys) >= self.n_steps

    def next_observation(self, robot, step: Step):
        return step.next_observation

    def metrics(self) -> CourseTrialResult:
        spec = self.spec
        path = np.array(self.poses)
        keys = np.array(self.keys, np.int8)
        n = len(self.keys)
        return CourseTrialResult(
            spec=spec,
            completed=self.completed,
            collided=self.collided,
            unseen_collision=self.unseen,
            time_s=n / spec.fps,
            distance_m=float(np.linalg.norm(np.diff(path[:, :2], axis=0), axis=1).sum()),
            switch_rate_hz=switch_rate_hz(keys, spec.fps),
            rejected_share=self.rejected / max(1, n),
            stopped_share=self.stopped / max(1, n),
            step_ms=float(np.median(self.step_s) * 1000) if self.step_s else 0.0,
            path=path,
            keys=keys,
            unseen_for_s=self.unseen_for,
        )
