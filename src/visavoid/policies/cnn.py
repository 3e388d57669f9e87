"""The `cnn` policy: the FumeBot CNN pilot presses one of W+A, W, W+D each frame.

As in the paper, the class scores are rounded to a one-hot key; when no class is clearly
preferred (the highest score under `threshold`) the prediction is rejected and the robot
stops. Memory models read the frames of the current episode from a buffer that `reset`
empties; an action-memory model (`prev_key`) reads the key this policy pressed at the
previous frame (W after a stop or a reset, as the robot then is not turning).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from visavoid.data.key_driving import gray_input
from visavoid.experts.key_operator import KEYS
from visavoid.robot.interfaces import Command, Observation
from visavoid.sim.robots.fumebot import FumeBotConfig, motion_command


class CNNPolicy:
    """Frames of the robot's first camera -> a FumeBot key -> a velocity command.

    Args:
        robot_config: the robot; its first camera feeds the network. On a robot other than
            FumeBot the keys map to FumeBot's motions at their default speeds.
        model: path of a model written by `visavoid train cnn`.
        threshold: the highest class score must reach this, else the robot stops (the
            paper's rejection of uncertain predictions); 0 never rejects.
        int8: run the dense layers in int8 (dynamic quantisation): faster on a CPU.
        runtime: "torch", or "onnx" for ONNX Runtime (the `onnx` extra; feedforward
            models), int8 or float32 as `int8` says.
        camera: camera to read (default: the robot's first).

    Attributes:
        info: {"scores": {key: score}, "key": pressed key or None, "rejected": bool,
            "mode": "drive" or "rejected", "infer_ms": float}.

    Raises:
        CheckpointError: the model files are missing or invalid.
        ValueError: a bad threshold, or a camera the robot does not have.
    """

    name = "cnn"
    expert = False

    def __init__(
        self,
        robot_config,
        model: str | Path,
        *,
        threshold: float = 0.5,
        int8: bool = False,
        runtime: str = "torch",
        camera: str | None = None,
    ):
        from visavoid.models.cnn import CNNPilot

        if not 0 <= threshold <= 1:
            raise ValueError(f"The cnn policy's threshold must be in [0, 1]. Got {threshold}.")
        cameras = [c.name for c in robot_config.cameras]
        if not cameras:
            raise ValueError("The cnn policy needs a robot with a camera.")
        if camera is not None and camera not in cameras:
            raise ValueError(f"Camera {camera!r} is not on the robot; it has {cameras}.")
        self.camera = camera or cameras[0]
        if runtime not in ("torch", "onnx"):
            raise ValueError(f"The cnn policy's runtime is torch or onnx. Got {runtime!r}.")
        self.pilot = CNNPilot.load(model)
        if runtime == "onnx":
            self.pilot = self.pilot.onnx(int8=bool(int8))
        elif int8:
            self.pilot = self.pilot.quantized()
        self.threshold = float(threshold)
        self.robot_config = (
            robot_config if isinstance(robot_config, FumeBotConfig) else FumeBotConfig()
        )
        self.info: dict = {}
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode: forget the past frames."""
        self._frames = self.pilot.new_history()
        self._prev_key: int | None = None
        self.info = {}

    def decide(self, image: np.ndarray) -> tuple[str | None, np.ndarray]:
        """(key or None when rejected, (3,) scores) for the next RGB frame."""
        self._frames.append(gray_input(image))
        x = self.pilot.input_from_history(list(self._frames), self._prev_key)
        scores = self.pilot.scores_of_inputs(x)[0]
        best = int(scores.argmax())
        key = KEYS[best] if scores[best] >= self.threshold else None
        self._prev_key = None if key is None else best
        return key, scores

    def act(self, obs: Observation) -> Command:
        if self.camera not in obs.images:
            raise ValueError(
                f"The cnn policy reads camera {self.camera!r}, but the observation has "
                f"{sorted(obs.images)}."
            )
        t0 = time.perf_counter()
        key, scores = self.decide(obs.images[self.camera])
        self.info = {
            "scores": {k: round(float(s), 4) for k, s in zip(KEYS, scores, strict=True)},
            "key": key,
            "rejected": key is None,
            "mode": "rejected" if key is None else "drive",
            "infer_ms": round((time.perf_counter() - t0) * 1000, 3),
        }
        if key is None:
            return Command(0.0, 0.0)
        return motion_command(key, self.robot_config)
