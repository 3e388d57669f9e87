"""The `cnn` policy: the FumeBot CNN pilot presses one of W+A, W, W+D each frame.

As in the paper, the class scores are rounded to a one-hot key; when no class is clearly
preferred (the highest score under `threshold`) the prediction is rejected and the robot
stops. Memory models read the frames of the current episode from a buffer that `reset`
empties; an action-memory model (`prev_key`) reads the key this policy pressed at the
previous frame (W after a stop or a reset, as the robot then is not turning).

With `memory.hold_s` > 0 (a model with a ray range head, `visavoid train cnn
--ray-weight`) the policy keeps the obstacle points the head sees in a `RayMemory`, carried
by the gyro and wheel odometry for that many seconds, and its guards (`visavoid.policies.
guards`: veto, path check, sweep check, brake) may change the network's key by what the
memory holds, including what has left the camera's view.

A goal model (`visavoid train cnn --goal`) also reads where the course's goal lies from the
robot (`visavoid.fumebot.cnn_inputs.goal_planes`). The goal is given once, from the robot's
start pose (`goal_m`, or `set_goal` by the course trials and drives, which know the
course); the policy then dead-reckons its pose from the wheel odometry's speed and the
gyro's yaw rate (`Odometer`) and turns the goal into the robot's frame every step.

The settings are one typed config, `CNNPolicyConfig`, saved beside a model
(`MODEL.policy.json`, `visavoid configure`) and loaded with it by `make_policy`.

"Obstacle ahead" in one photo (`CNNPolicy.obstacle_ahead`, what `visavoid score` ranks real
photos by): the score is 1 - P(W), the network's probability of a key other than straight
on; the photo is blocked when the policy would not press W. A photo of another size or
aspect is brought to the network's input by `photo_frame`: centre-cropped to the input's
4:3, then grayscale and resized (INTER_AREA) to 80x60, as a camera frame is.

>>> photo_frame(np.zeros((224, 224, 3), np.uint8)).shape  # rows 28-195 of a square photo
(60, 80)
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from visavoid.core.config import config
from visavoid.core.step import Decision
from visavoid.errors import ConfigError
from visavoid.fumebot.guards import GuardConfig, GuardPipeline, GuardView
from visavoid.fumebot.ray_memory import RayMemory
from visavoid.fumebot.samples import SIDE_CLEAR_M, SIDE_POINTS_M
from visavoid.robot.fumebot_keys import GRAY_SIZE, KEYS, gray_input, motion_command
from visavoid.robot.interfaces import Command, Observation
from visavoid.robot.specs import FumeBotConfig

_POINTS = np.asarray(SIDE_POINTS_M)
_LEFT = _POINTS[:, 1] > 0  # the robot's left (+y): W+A turns towards it
_AHEAD = _POINTS[:, 0] > 0
#: the key that drives straight on: the network's "the way ahead is free"
FREE_KEY = "W"


def photo_frame(image: np.ndarray, size: tuple[int, int] = GRAY_SIZE) -> np.ndarray:
    """The (height, width) gray network frame of an RGB photo of any size: the largest
    centred crop of the aspect of `size` = (width, height) (a taller photo loses rows above
    and below, a wider one columns at the sides: nothing is stretched), then `gray_input`.
    A frame of the camera's own 4:3 aspect is only resized, as while driving.

    Raises:
        ValueError: `image` is not (H, W, 3) uint8.
    """
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"A photo must be (H, W, 3) uint8 RGB. Got {image.shape} {image.dtype}.")
    h, w = image.shape[:2]
    cw, ch = min(w, round(h * size[0] / size[1])), min(h, round(w * size[1] / size[0]))
    top, left = (h - ch) // 2, (w - cw) // 2
    return gray_input(image[top : top + ch, left : left + cw], size)


class Odometer:
    """The robot's pose in the frame of its pose at `reset` (x forward, y left, yaw), by
    integrating speed and yaw rate (midpoint rule).

    >>> odo = Odometer()
    >>> for _ in range(10):
    ...     odo.move(0.2, 0.0, 0.1)
    >>> [round(v, 6) for v in odo.pose]
    [0.2, 0.0, 0.0]
    >>> [round(v, 3) for v in Odometer().to_robot((1.0, 0.5))]
    [1.0, 0.5]
    """

    def __init__(self):
        self.reset()

    def reset(self) -> None:
        self.pose = (0.0, 0.0, 0.0)

    def move(self, v_m_s: float, w_rad_s: float, dt_s: float) -> None:
        x, y, yaw = self.pose
        mid, step = yaw + 0.5 * w_rad_s * dt_s, v_m_s * dt_s
        self.pose = (x + step * math.cos(mid), y + step * math.sin(mid), yaw + w_rad_s * dt_s)

    def to_robot(self, point) -> tuple[float, float]:
        """`point` (x, y) of the start frame, as (forward, left) from the robot now."""
        x, y, yaw = self.pose
        dx, dy = point[0] - x, point[1] - y
        c, s = np.cos(yaw), np.sin(yaw)
        return float(c * dx + s * dy), float(-s * dx + c * dy)


@config("the cnn policy's memory")
class MemoryConfig:
    """The ray memory (`RayMemory`).

    Attributes:
        hold_s: keep the obstacle points the ray head sees this many seconds (0: no memory;
            5 in the notes). Needs a model with a ray range head.
        yaw: what turns the memory: "gyro" (the body's yaw rate: wheel odometry under-reads
            FumeBot's turns by about 15 % in the simulator, as skidding wheels do) or
            "odometry" (for a robot without a gyro).
    """

    hold_s: Annotated[float, Field(ge=0, le=60)] = 0.0
    yaw: Literal["gyro", "odometry"] = "gyro"


@config("the cnn policy")
class CNNPolicyConfig:
    """How the `cnn` policy drives a trained model.

    Attributes:
        threshold: the highest class score must reach this, else the robot stops (the
            paper's rejection of uncertain predictions); 0 never rejects.
        int8: run the dense layers in int8 (dynamic quantisation): faster on a CPU.
        runtime: "torch", or "onnx" for ONNX Runtime (the `onnx` extra; feedforward
            models), int8 or float32 as `int8` says.
        camera: camera to read (default: the robot's first).
        memory: the ray memory (`MemoryConfig`).
        guard: the guards that read it (`visavoid.fumebot.guards.GuardConfig`).
        goal_m: for a goal model: the goal from the robot's pose at the episode's start,
            (forward, left) m (the course trials and drives set it from the course; on a
            real robot, where it should drive to). Other models ignore it.
        switch_margin: hysteresis of the keys: the key pressed at the previous frame stays
            pressed unless another key's score beats it by at least this much (0: the
            highest score always wins). Damps the weave between W+A and W+D; `train-pilot
            --margins` chooses it on validation trials.
    """

    threshold: Annotated[float, Field(ge=0, le=1)] = 0.5
    switch_margin: Annotated[float, Field(ge=0, le=1)] = 0.0
    int8: bool = False
    runtime: Literal["torch", "onnx"] = "torch"
    camera: str | None = None
    memory: MemoryConfig = dataclasses.field(default_factory=MemoryConfig)
    guard: GuardConfig = dataclasses.field(default_factory=GuardConfig)
    goal_m: tuple[float, float] | None = None

    def __post_init__(self):
        if self.guard.any and not self.memory.hold_s:
            raise ValueError(
                "the guards read the ray memory; set memory.hold_s > 0 (with a model "
                "trained with --ray-weight), or turn the guards off."
            )


class CNNPolicy:
    """Frames of the robot's first camera -> a FumeBot key -> a velocity command.

    Args:
        robot_config: the robot; its first camera feeds the network. On a robot other than
            FumeBot the keys map to FumeBot's motions at their default speeds.
        model: path of a model written by `visavoid train cnn`.
        config: the settings (`CNNPolicyConfig`); without it, the config saved beside the
            model (`MODEL.policy.json`), else the defaults. Keyword arguments set its
            fields on top (`threshold=0`, `memory={"hold_s": 5}`, `guard=GuardConfig(
            veto_m=0.2)`, `**{"guard.brake_s": 0.25}`).

    Attributes:
        config: the settings it runs with.
        info: {"scores": {key: score}, "key": pressed key or None, "rejected": bool,
            "mode": "drive", "rejected", "guard" (a guard changed the key) or "brake",
            "guards": names of the guards that changed it, "infer_ms": float,
            "motion": the FumeBot motion driven}; with the ray memory also "side":
            {"left", "right"} (the clearances the guards read, on the side scale),
            "remembered" (its point count) and, with the sweep check, "contact_s"; a goal
            model also "goal": [forward, left] m, the goal from the dead-reckoned pose.

    Raises:
        CheckpointError: the model files are missing or invalid.
        ConfigError: a bad setting, a ray memory for a model without a ray head, or a
            camera the robot does not have.
    """

    name = "cnn"
    expert = False

    def __init__(
        self, robot_config, model: str | Path, config: CNNPolicyConfig | None = None, **options
    ):
        from visavoid.fumebot.cnn import CNNPilot
        from visavoid.policies import resolve_config

        self.config = config = resolve_config("cnn", model, config, options)
        cameras = [c.name for c in robot_config.cameras]
        if not cameras:
            raise ConfigError("The cnn policy needs a robot with a camera.")
        if config.camera is not None and config.camera not in cameras:
            raise ConfigError(f"Camera {config.camera!r} is not on the robot; it has {cameras}.")
        self.camera = config.camera or cameras[0]
        self.pilot = CNNPilot.load(model)
        if config.runtime == "onnx":
            self.pilot = self.pilot.onnx(int8=config.int8)
        elif config.int8:
            self.pilot = self.pilot.quantized()
        self.threshold = config.threshold
        if config.memory.hold_s and not self.pilot.ray_outputs:
            raise ConfigError(
                f"{model}: memory.hold_s needs a model with a ray range head; train one with "
                f"`visavoid train cnn --ray-weight 3`, or set memory.hold_s 0."
            )
        self.memory = RayMemory(hold_s=config.memory.hold_s) if config.memory.hold_s else None
        self.guards = GuardPipeline.from_config(config.guard)
        self.robot_config = (
            robot_config if isinstance(robot_config, FumeBotConfig) else FumeBotConfig()
        )
        self.info: dict = {}
        self.odometer = Odometer()
        self.reset()

    @property
    def wants_goal(self) -> bool:
        """The model reads the goal (`set_goal`, or the config's `goal_m`)."""
        return bool(self.pilot.layout.goal)

    def set_goal(self, goal_m) -> None:
        """The goal of this episode, from the robot's pose now (at its start): (forward,
        left) m; `reset` goes back to the config's `goal_m`."""
        goal = tuple(float(v) for v in goal_m)
        if len(goal) != 2 or not all(np.isfinite(goal)):
            raise ValueError(f"A goal is (forward, left) metres, finite. Got {goal_m!r}.")
        self._goal = goal
        self.odometer.reset()

    def goal_now(self) -> tuple[float, float] | None:
        """The goal from the robot's dead-reckoned pose now, (forward, left) m."""
        return None if self._goal is None else self.odometer.to_robot(self._goal)

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode: forget the past frames and what the memory holds."""
        self._goal = self.config.goal_m
        self.odometer.reset()
        self._frames = self.pilot.new_history()
        self._prev_key: int | None = None
        self._view: GuardView | None = None
        self._reasons: list[str] = []
        self._last_t: float | None = None
        self._last_cmd = Command(0.0, 0.0)
        if self.memory is not None:
            self.memory.reset()
        self.info = {}

    def choose_key(self, image: np.ndarray) -> tuple[str | None, np.ndarray]:
        """(key or None when rejected or braked, (3,) scores) for the next RGB frame."""
        self._frames.append(gray_input(image))
        goal = self.goal_now()
        if self.wants_goal and goal is None:
            raise ConfigError(
                "This cnn model drives to a goal (trained with --goal) and has none: set the "
                "policy's goal_m, (forward, left) m from the robot's start."
            )
        x = self.pilot.input_from_history(list(self._frames), self._prev_key, goal)
        scores, heads = self.pilot.outputs_of_inputs(x)
        scores = scores[0]
        best = int(scores.argmax())
        chosen = best
        prev = self._prev_key
        if prev is not None and scores[best] - scores[prev] < self.config.switch_margin:
            chosen = prev  # hysteresis: not beaten by the margin, the key stays
        key = KEYS[chosen] if scores[best] >= self.threshold else None
        self._view, self._reasons = None, []
        if self.memory is not None:
            self.memory.add(heads["rays"][0])
            side = np.clip(self.memory.clearance(_POINTS) / SIDE_CLEAR_M, 0, 1)
            left, right = (float(side[_AHEAD & m].min()) for m in (_LEFT, ~_LEFT))
            self._view = GuardView(scores, (left, right), self.memory, self.robot_config)
            key, self._reasons = self.guards(key, self._view)
        self._prev_key = None if key is None else KEYS.index(key)
        return key, scores

    @property
    def obstacle_ahead_rule(self) -> str:
        """How `obstacle_ahead` scores and decides, in words (for a report)."""
        return (
            "score 1 - P(W) of the photo centre-cropped to 4:3 and made an 80x60 gray frame; "
            f"blocked when the policy would not press W (W not the highest score, or the "
            f"highest under the rejection threshold {self.threshold:g})"
        )

    def obstacle_ahead(self, image: np.ndarray) -> dict:
        """Whether the way straight on is blocked in one RGB photo of any size, seen alone.

        The photo (`photo_frame`) is the first frame of an episode: a memory model reads it
        as every past frame, an action-memory model W before it. The ray memory and its
        guards, which build up over a drive, are not read; the policy's episode is left as
        it was.

        Returns:
            {"score": 1 - P(W) in [0, 1], higher for an obstacle ahead; "blocked": the
            policy would not press W: W is not the highest score, or the highest is under
            `threshold` (rejected: the robot stops); "key": the key pressed, None when
            rejected; "scores": {key: score}}.
        """
        from visavoid.fumebot.cnn_inputs import PHOTO_GOAL

        x = self.pilot.input_from_history([photo_frame(image)], goal=PHOTO_GOAL)
        scores = self.pilot.scores_of_inputs(x)[0]
        best = int(scores.argmax())
        key = KEYS[best] if scores[best] >= self.threshold else None
        return {
            "score": 1.0 - float(scores[KEYS.index(FREE_KEY)]),
            "blocked": key != FREE_KEY,
            "key": key,
            "scores": {k: round(float(s), 4) for k, s in zip(KEYS, scores, strict=True)},
        }

    def act(self, obs: Observation) -> Command:
        """The command of `decide(obs)`."""
        return self.decide(obs).action

    def decide(self, obs: Observation) -> Decision:
        """The key for the next frame as a `Decision`: the FumeBot motion's command, the
        mode ("drive", "guard", "brake" or "rejected"), the rounded key scores, and in
        `info` the key, the guards that changed it and the memory's readings."""
        if self.camera not in obs.images:
            raise ValueError(
                f"The cnn policy reads camera {self.camera!r}, but the observation has "
                f"{sorted(obs.images)}."
            )
        t0 = time.perf_counter()
        if self.memory is not None or self.wants_goal:  # carried by how far the robot went
            dt = 0.0 if self._last_t is None else obs.t_s - self._last_t
            moved = obs.odometry if obs.odometry is not None else self._last_cmd
            gyro = self.config.memory.yaw == "gyro" and obs.gyro_rad_s is not None
            w = float(obs.gyro_rad_s[2]) if gyro else moved.w_rad_s
            if self.memory is not None:
                self.memory.move(moved.v_m_s, w, dt)
            self.odometer.move(moved.v_m_s, w, dt)
            self._last_t = obs.t_s
        key, scores = self.choose_key(obs.images[self.camera])
        braked = "brake" in self._reasons
        self.info = {
            "scores": {k: round(float(s), 4) for k, s in zip(KEYS, scores, strict=True)},
            "key": key,
            "rejected": key is None and not braked,
            "mode": (
                "brake"
                if braked
                else "rejected"
                if key is None
                else ("guard" if self._reasons else "drive")
            ),
            "guards": list(self._reasons),
            "infer_ms": round((time.perf_counter() - t0) * 1000, 3),
        }
        if self._view is not None:
            left, right = self._view.side
            self.info["side"] = {"left": round(left, 4), "right": round(right, 4)}
            self.info["remembered"] = len(self.memory.points)
            if self._view.contact_s is not None:
                self.info["contact_s"] = self._view.contact_s
        if self.wants_goal:
            self.info["goal"] = [round(v, 3) for v in self.goal_now()]
        self.info["motion"] = key
        self._last_cmd = (
            Command(0.0, 0.0) if key is None else motion_command(key, self.robot_config)
        )
        return Decision.from_info(self._last_cmd, self.info)
