"""Key-driving datasets, as the FumeBot paper records them: frames and the keys pressed.

Every frame stores the raw camera image (`images/front`), the network's input (80x60
grayscale, `extra/gray`, laid out as 60 rows by 80 columns), the key pressed (`extra/key`,
an index into the dataset's `label_semantics["key_order"]`, which is `KEYS`), and in the
simulator the true pose and collision flag. The scripted operator
(`visavoid.fumebot.operator`) records them here; the web UI's recorder writes the same
format from a person's keys.

>>> spec = KeyEpisodeSpec("gate", {"variant": "standing"}, world_seed=0, seconds=1.0)
>>> frames = drive_episode(spec)
>>> frames["gray"].shape, frames["key"].dtype.name, frames["outcome"]
((20, 60, 80), 'int8', 'timeout')
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

from visavoid.errors import ConfigError

# FumeBot's key vocabulary and the CNN's frame live in `visavoid.robot.fumebot_keys`; the
# names are also kept here (`visavoid.fumebot.driving.gray_input` ...) for older code
from visavoid.robot.fumebot_keys import (
    DEFAULT_FPS,
    GRAY_SIZE,
    KEYS,
    fumebot_config,
    gray_input,
    motion_command,
    switch_rate_hz,
)

#: the paper's two training sets: the corridor and the lab cylinder course
TRAIN_COURSES = ("corridor-obstacles", "cylinder-course:plain")


def parse_course(text: str) -> tuple[str, dict]:
    """'cylinder-course:plain' -> ('cylinder-course', {'variant': 'plain'}); a bare name has
    no options (a course with variants then takes its default).

    >>> parse_course("gate:lying"), parse_course("blue-wall")
    (('gate', {'variant': 'lying'}), ('blue-wall', {}))
    """
    name, _, variant = text.strip().partition(":")
    from visavoid.sim.worlds import registry

    worlds = registry()
    if name not in worlds or worlds[name].kind != "course":
        courses = [n for n, e in worlds.items() if e.kind == "course"]
        raise ConfigError(f"{text!r} is not a FumeBot course; the courses are {courses}.")
    return name, ({"variant": variant} if variant else {})


def course_variants(name: str) -> list[dict]:
    """Options of each variant of course `name` ([{}] for a course without variants)."""
    from visavoid.sim.worlds import registry

    variants = registry()[name].options.get("variant")
    return [{"variant": v} for v in variants] if variants else [{}]


@dataclass(frozen=True)
class KeyEpisodeSpec:
    """One recorded drive of the scripted operator through a course.

    Attributes:
        world: a course name (`visavoid worlds --kind course`).
        world_options: its options, e.g. {"variant": "c"}.
        world_seed: the course's seed.
        start: index into `world.starts` (taken modulo their number).
        seed: the robot's and the operator's seed (slips).
        seconds: longest drive, s; it also ends at the goal or a collision.
        fps: frames (and key decisions) per simulated second.
        raw_size: (width, height) of the stored camera frame, pixels.
        lag_frames: the operator's reaction lag, frames.
        slip_rate: the operator's slip chance per frame.
        smooth_aim: the operator's aim moves continuously (`CourseOperator.smooth_aim`).
        driver: a CNN model (`visavoid train cnn`) that drives while the operator only
            labels: dataset aggregation (DAgger), the states the network drives into
            labelled with what the operator would press. None: the operator drives.
        driver_options: options of the driver's `cnn` policy (threshold, int8...).
        start_kind: "entrance" (the course's start `start`) or another kind of
            `visavoid.tasks.course.START_KINDS` (a course test's start: turned to a wall,
            before the gate), drawn from (seed, world_seed) as the course tests draw it.
    """

    world: str
    world_options: dict = field(default_factory=dict)
    world_seed: int = 0
    start: int = 0
    seed: int = 0
    seconds: float = 60.0
    fps: float = DEFAULT_FPS
    raw_size: tuple[int, int] = (160, 120)
    lag_frames: int = 5
    slip_rate: float = 0.02
    smooth_aim: bool = False
    driver: str | None = None
    driver_options: dict = field(default_factory=dict)
    start_kind: str = "entrance"

    def start_pose(self, world):
        """Where the robot starts in `world` (this spec's course): a start index, or a pose."""
        if self.start_kind == "entrance":
            return self.start % len(world.starts)
        from visavoid.tasks.course import start_pose

        return start_pose(
            world, self.start_kind, np.random.default_rng([self.seed, self.world_seed])
        )


def drive_episode(spec: KeyEpisodeSpec) -> dict:
    """Drive one episode; return its frames: "raw" (n, H, W, 3) uint8, "gray" (n, 60, 80)
    uint8, "key" (n,) int8 (index into `KEYS`), "planned" (n,) int8 (the key without lag or
    slips), "driven" (n,) int8 (the key executed: the operator's, or the driver's, -1 when
    the driver stopped), "v"/"w" (n,) executed command, "pose" (n, 3), "collision" (n,)
    bool, "t_s" (n,), and "outcome": "goal", "collision" or "timeout".

    Frame i is the image seen before key i was pressed.
    """
    from visavoid.fumebot.operator import CourseOperator
    from visavoid.runtime import Labeller, rollout
    from visavoid.sim.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world
    from visavoid.tasks import DriveTask

    world = make_world(spec.world, spec.world_seed, **spec.world_options)
    config = fumebot_config(spec.fps, spec.raw_size)
    operator = CourseOperator(
        world,
        config,
        lag_frames=spec.lag_frames,
        slip_rate=spec.slip_rate,
        smooth_aim=spec.smooth_aim,
    )
    operator.reset(spec.seed)
    driver = None
    if spec.driver is not None:
        import torch

        from visavoid.fumebot.policy import CNNPolicy

        torch.set_num_threads(1)  # one worker per core
        driver = CNNPolicy(config, spec.driver, **spec.driver_options)
        driver.reset(spec.seed)
    robot = make_sim_robot(world, config, seed=spec.seed, start=spec.start_pose(world))
    if driver is not None:
        from visavoid.tasks.course import give_goal

        give_goal(driver, world, robot.start_pose)
    hooks: list = []
    policy = operator  # the operator drives ...
    if driver is not None:  # ... or the network drives and the operator labels
        policy = driver
        hooks.append(Labeller(lambda obs: operator.press(obs.truth.pose)))
    frames_hook = _KeyFrames(operator, hooks[0] if hooks else None)
    task = DriveTask(max(1, round(spec.seconds * spec.fps)), goal=operator.done)
    outcome = rollout(robot, policy, task, hooks=[*hooks, frames_hook], close=True)["outcome"]
    out = frames_hook.out
    frames = {
        "raw": np.stack(out["raw"]).astype(np.uint8),
        "gray": np.stack(out["gray"]).astype(np.uint8),
        "key": np.asarray(out["key"], np.int8),
        "planned": np.asarray(out["planned"], np.int8),
        "driven": np.asarray(out["driven"], np.int8),
        "v": np.asarray(out["v"], np.float32),
        "w": np.asarray(out["w"], np.float32),
        "pose": np.asarray(out["pose"], np.float64),
        "collision": np.asarray(out["collision"], bool),
        "t_s": np.asarray(out["t_s"], np.float64),
    }
    return frames | {"outcome": outcome}


class _KeyFrames:
    """The rollout hook of `drive_episode`: each step's frame (the image before the key),
    the key the operator pressed (the action, or the `labeller`'s when a network drives),
    the key executed, the command executed and the collision after it."""

    def __init__(self, operator, labeller=None):
        self.operator, self.labeller = operator, labeller
        names = ("raw", "gray", "key", "planned", "driven", "v", "w", "pose", "collision", "t_s")
        self.out: dict[str, list] = {k: [] for k in names}

    def on_step(self, step) -> None:
        out, obs = self.out, step.observation
        if self.labeller is None:
            key = driven = step.info["key"]
        else:
            key, driven = self.labeller.last, step.info["key"]
        out["driven"].append(KEYS.index(driven) if driven in KEYS else -1)
        image = obs.images["front"]
        out["raw"].append(image)
        out["gray"].append(gray_input(image))
        out["key"].append(KEYS.index(key))
        out["planned"].append(KEYS.index(self.operator.info["planned_key"]))
        out["v"].append(step.executed.v_m_s)
        out["w"].append(step.executed.w_rad_s)
        out["pose"].append(obs.truth.pose.copy())
        out["t_s"].append(obs.t_s)
        out["collision"].append(step.next_observation.truth.collision)


def key_meta(config, gray_size: tuple[int, int] = GRAY_SIZE, *, simulated: bool = True):
    """The `DatasetMeta` of a key-driving dataset for robot `config` (camera "front")."""
    from visavoid.data import DatasetMeta
    from visavoid.robot.interfaces import Observation, Truth

    cam = config.cameras[0]
    truth = Truth(pose=np.zeros(3), collision=False) if simulated else None
    obs = Observation(
        t_s=0.0, images={"front": np.zeros((cam.height_px, cam.width_px, 3), np.uint8)}, truth=truth
    )
    w, h = gray_size
    return DatasetMeta.from_observation(
        obs,
        robot=config.name,
        action_names=["v_m_s", "w_rad_s"],
        robot_config=config.to_dict(),
        label_semantics={
            "key_order": list(KEYS),
            "fps": round(1.0 / config.control_period_s, 6),
            "gray": f"extra/gray: the CNN input, {w}x{h} grayscale (cv2.INTER_AREA)",
            "key": "extra/key: index into key_order of the key pressed after this frame",
            "driven": "extra/driven: the key executed (the driver's under DAgger; -1: stop)",
        },
        extras={
            "gray": np.zeros((h, w), np.uint8),
            "key": np.int8(0),
            "planned": np.int8(0),
            "driven": np.int8(0),
        },
    )


def write_key_episode(rec, spec: KeyEpisodeSpec, frames: dict) -> int:
    """Store `drive_episode`'s frames with `Recorder` `rec`; return the episode index."""
    from visavoid.robot.interfaces import Command, Observation, Truth

    attrs = {
        "world": spec.world,
        "variant": str(spec.world_options.get("variant", "")),
        "world_seed": spec.world_seed,
        "start": spec.start,
        "start_kind": spec.start_kind,
        "seed": spec.seed,
        "lag_frames": spec.lag_frames,
        "slip_rate": spec.slip_rate,
        "smooth_aim": spec.smooth_aim,
        "driver": spec.driver or "course-operator",
        "driver_options": json.dumps(spec.driver_options if spec.driver else {}, sort_keys=True),
        "outcome": frames["outcome"],
    }
    with rec.episode(**attrs) as ep:
        for i in range(len(frames["key"])):
            obs = Observation(
                t_s=float(frames["t_s"][i]),
                images={"front": frames["raw"][i]},
                truth=Truth(pose=frames["pose"][i], collision=bool(frames["collision"][i])),
            )
            planned = motion_command(KEYS[frames["planned"][i]])
            ep.add(
                obs,
                executed=Command(float(frames["v"][i]), float(frames["w"][i])),
                expert=planned,
                extras={
                    "gray": frames["gray"][i],
                    "key": frames["key"][i],
                    "planned": frames["planned"][i],
                    "driven": frames["driven"][i],
                },
            )
        return ep.index


def plan_key_episodes(
    courses: Sequence[str],
    episodes_per_course: int,
    *,
    world_seed: int = 0,
    seed: int = 0,
    first_episode: int = 0,
    **spec_fields,
) -> list[KeyEpisodeSpec]:
    """Episode specs for each course text ('name' or 'name:variant'; a bare name with
    variants cycles through them), one world seed per episode, starts cycling.

    Args:
        courses: course texts, e.g. ["corridor-obstacles", "cylinder-course:plain"].
        episodes_per_course: episodes planned per course in this call.
        world_seed: the world seed of episode k is `world_seed + k`.
        seed: the robot's and operator's seeds derive from it, the course and k.
        first_episode: this call's episodes are episodes `first_episode + k` of a
            collection planned call by call (`collect-keys --frames` plans rounds of
            `--workers` episodes): the variant of episode k is variant `(first_episode +
            k) mod n`, so the variants cycle over the whole collection. Planned from k
            alone, two workers drove only corridor a and b, one worker only a. World
            seeds, starts and seeds do not depend on it.
        spec_fields: the other `KeyEpisodeSpec` fields (seconds, fps, ...).

    >>> [s.world_options["variant"] for s in plan_key_episodes(["gate"], 1, first_episode=1)]
    ['lying']
    """
    specs = []
    for c, text in enumerate(courses):
        name, options = parse_course(text)
        variants = [options] if options else course_variants(name)
        for k in range(episodes_per_course):
            specs.append(
                KeyEpisodeSpec(
                    name,
                    variants[(first_episode + k) % len(variants)],
                    world_seed=world_seed + k,
                    start=k,
                    seed=seed * 100_003 + c * 10_007 + k,
                    **spec_fields,
                )
            )
    return specs


def plan_test_episodes(
    tests: Sequence[str],
    episodes: int,
    *,
    world_seed: int = 0,
    seed: int = 0,
    first_episode: int = 0,
    **spec_fields,
) -> list[KeyEpisodeSpec]:
    """Episode specs that drive the course tests `tests` (`visavoid.tasks.course.
    COURSE_TESTS` names): their worlds, variants and kinds of start, `episodes` per test,
    so that a pilot trains on the situations it is tested in (on other world seeds). The
    world seed of episode k of test t is `world_seed + k`; seeds as `plan_key_episodes`.

    >>> [(s.world, s.start_kind) for s in plan_test_episodes(["wall90", "gate-0.6m"], 1)]
    [('corridor-obstacles', 'wall90'), ('gate', 'gate0.6')]
    """
    from visavoid.tasks.course import course_test

    specs = []
    for c, name in enumerate(tests):
        test = course_test(name)
        for k in range(episodes):
            specs.append(
                KeyEpisodeSpec(
                    test.world,
                    dict(test.options),
                    world_seed=world_seed + k,
                    start=first_episode + k,
                    seed=seed * 100_003 + c * 10_007 + k,
                    start_kind=test.start,
                    **spec_fields,
                )
            )
    return specs


def collect_key_episodes(specs: Sequence[KeyEpisodeSpec], workers: int = 2) -> Iterator:
    """(spec, frames) for each spec, in spec order, driven by `workers` processes (1: here);
    results stream, so the caller can write each episode as it arrives."""
    from visavoid.runtime.pool import imap

    specs = list(specs)
    uses_torch = any(s.driver is not None for s in specs)  # workers that run a network
    done = imap(drive_episode, specs, workers=max(1, workers), uses_torch=uses_torch)
    try:
        yield from zip(specs, done, strict=True)
    finally:
        done.close()


def frames_ago(seconds: float, fps: float) -> int:
    """Frames in `seconds` at `fps` (at least 1)."""
    return max(1, math.floor(seconds * fps + 0.5))


__all__ = [
    "DEFAULT_FPS",
    "GRAY_SIZE",
    "KEYS",
    "TRAIN_COURSES",
    "KeyEpisodeSpec",
    "collect_key_episodes",
    "course_variants",
    "drive_episode",
    "frames_ago",
    "fumebot_config",
    "gray_input",
    "key_meta",
    "motion_command",
    "parse_course",
    "plan_key_episodes",
    "switch_rate_hz",
    "write_key_episode",
]
