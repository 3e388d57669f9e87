"""The `flow-balance` policy: the classical optical-flow balance strategy, the non-learned
method the flow-based literature compares with, on the `nnoa` policy's own flow pipeline.

Bees fly down the middle of a corridor by balancing the image motion on both eyes
(Srinivasan), and robots copy them (Santos-Victor et al. 1995, Coombs et al. 1998): while
the robot translates, a near surface moves faster across the image than a far one, so it
turns away from the side whose flow is larger. Here the two cameras 30° out give the two
sides. Each camera's half of the field that NNOA sees (`FlowPipeline`: bottom half of the
frame, the 64x24 grid, LK or DIS, derotated, Gaussian-filtered and subsampled to 12x32 a
camera) is reduced to its mean flow magnitude, `left_px` and `right_px` (px per frame), and

    w = gain · (right − left) / (left + right + eps)

at a constant forward speed: positive w turns left (as in `Command`), so more flow on the
left turns the robot right. The ratio lies in [−1, 1]: `gain_deg_s` is the yaw rate when
all the flow is on one side.

**Rotation.** Balancing needs the translational flow alone. A left turn moves the image to
the right in both cameras; the left camera's translational flow points left (away from the
focus of expansion, 30° to its right) and the right camera's points right, so the turn
shrinks the left magnitude and grows the right one, which asks for more left turn: positive
feedback. The pipeline removes it (`FlowConfig.derotate`, on by default): it subtracts the
exact image motion of the robot's yaw over the frame interval from every grid point
(`FlowPipeline.rotational_flow`), with the gyro's yaw rate averaged over both frames as the
`nnoa` policy does.

**Large flow.** When the mean of both sides exceeds `stop_flow_px` something is close ahead
(the inner edges of both cameras see the front) or all around: the robot stops and turns on
the spot by `turn_deg` away from the side with more flow, blind (a robot that stands sees no
translational flow), as the `nnoa` policy's recovery turn does, then restarts its flow.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from visavoid.core.config import config
from visavoid.core.step import ReportingPolicy
from visavoid.robot.interfaces import Command, Observation

#: added to the sum of the two sides' flow, px per frame: a field without flow steers straight
EPS_PX = 1e-3


@config("the flow-balance policy")
class FlowBalanceConfig:
    """How the `flow-balance` policy drives (`FlowBalancePolicy`'s options); the defaults
    were chosen on validation worlds (`docs/optical-flow-notes.md`, "The flow-balance
    baseline")."""

    #: constant forward speed while balancing, m/s (the speed NNOA is trained and driven at)
    speed_m_s: Annotated[float, Field(gt=0, le=2)] = 0.2
    #: yaw rate when all the flow is on one side, °/s
    gain_deg_s: Annotated[float, Field(ge=0, le=180)] = 20.0
    #: stop and turn when the mean flow of both sides exceeds this, px per frame; None: never.
    #: Chosen for the Pioneer's 128x96 cameras at 10 Hz: FumeBot's 320x240 camera sees some
    #: 2.5x the pixels of flow and stops at once with it (choose its own on validation seeds)
    stop_flow_px: Annotated[float, Field(gt=0, le=100)] | None = 3.0
    #: the on-the-spot turn after a stop, degrees (as the nnoa policy's recovery turn)
    turn_deg: Annotated[float, Field(gt=0, le=360)] = 45.0
    #: its turn rate, °/s
    turn_rate_deg_s: Annotated[float, Field(gt=0, le=180)] = 15.0
    #: the flow backend (`FlowConfig.backend`): "dis", as the first NNOA recipe, or "lk",
    #: the paper's (some 6x slower a step)
    backend: Literal["lk", "dis"] = "dis"


def side_flow_px(vectors: np.ndarray) -> tuple[float, float]:
    """Mean flow magnitude of the left and the right half of a stitched field.

    Args:
        vectors: (rows, cols, 2) flow, px per frame, cameras side by side left to right
            (`FlowField.vectors`): with two cameras each half is one camera, with one
            camera the halves of its image. An odd middle column counts on neither side.

    Returns:
        (left_px, right_px), px per frame.

    >>> field = np.zeros((12, 64, 2), np.float32); field[:, :32, 0] = -2.0; field[:, 32:, 0] = 1.0
    >>> side_flow_px(field)
    (2.0, 1.0)
    """
    magnitude = np.hypot(vectors[..., 0], vectors[..., 1])
    half = magnitude.shape[1] // 2
    left, right = magnitude[:, :half], magnitude[:, magnitude.shape[1] - half :]
    return float(left.mean()), float(right.mean())


def balance_rate_rad_s(left_px: float, right_px: float, gain_rad_s: float) -> float:
    """The balance law's yaw rate, rad/s (positive turns left): away from the larger flow.

    >>> balance_rate_rad_s(3.0, 1.0, 1.0)  # more flow on the left: turn right
    -0.4998...
    >>> balance_rate_rad_s(0.0, 0.0, 1.0)
    0.0
    """
    return gain_rad_s * (right_px - left_px) / (left_px + right_px + EPS_PX)


class FlowBalancePolicy(ReportingPolicy):
    """Drive at `speed_m_s`, turning away from the camera whose flow is larger.

    Args:
        robot_config: the robot; its cameras feed the flow pipeline, ordered left to right
            by their yaw (a single camera is split into its image halves).
        config: the settings (`FlowBalanceConfig`; default its defaults).
        **options: fields of the config to set on top of `config`.

    After each step `info` holds `mode` ("start": no flow before the second frame,
    "balance", or "turn": the on-the-spot turn after a large flow), `heading_deg_s` (the
    commanded yaw rate), `left_px` and `right_px` (each side's mean flow magnitude), and
    while balancing `unmatched` and the field (`vectors`) for overlays.

    Raises:
        ConfigError: a config value out of range, an unknown option.

    >>> from visavoid.robot.specs import PioneerConfig
    >>> policy = FlowBalancePolicy(PioneerConfig())
    >>> policy.config.gain_deg_s, policy.turn_steps  # 45° at 15 °/s in 0.1 s steps
    (20.0, 30)
    """

    name = "flow-balance"
    expert = False

    def __init__(self, robot_config, config: FlowBalanceConfig | None = None, **options):
        from visavoid.core.config import with_overrides
        from visavoid.flow.optical_flow import FlowConfig, FlowPipeline

        config = config or FlowBalanceConfig()
        self.config = config = with_overrides(config, options) if options else config
        cameras = sorted(robot_config.cameras, key=lambda cam: -cam.yaw_deg)  # left first
        self.flow = FlowPipeline(cameras, FlowConfig(backend=config.backend))
        self.period_s = robot_config.control_period_s
        self.gain_rad_s = math.radians(config.gain_deg_s)
        self.turn_rate_rad_s = math.radians(config.turn_rate_deg_s)
        self.turn_steps = max(1, round(config.turn_deg / config.turn_rate_deg_s / self.period_s))
        self.info: dict = {}
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.flow.reset()
        self._turning = 0
        self._turn_sign = 0.0
        self._gyro = 0.0

    def _act(self, obs: Observation) -> Command:
        cfg = self.config
        if self._turning > 0:
            self._turning -= 1
            if self._turning == 0:
                self.flow.reset()  # the frame before the turn is no flow partner
            return self._turn()
        gyro = float(obs.gyro_rad_s[2])
        field = self.flow.step(obs.images, (gyro + self._gyro) / 2, self.period_s)
        self._gyro = gyro
        if field is None:
            self.info = {"mode": "start", "heading_deg_s": 0.0}
            return Command(cfg.speed_m_s, 0.0)
        left, right = side_flow_px(field.vectors)
        if cfg.stop_flow_px is not None and (left + right) / 2 > cfg.stop_flow_px:
            self._turn_sign = -1.0 if left > right else 1.0
            self._turning = self.turn_steps - 1
            if self._turning == 0:
                self.flow.reset()
            return self._turn(left_px=left, right_px=right)
        w = balance_rate_rad_s(left, right, self.gain_rad_s)
        self.info = {
            "mode": "balance",
            "heading_deg_s": math.degrees(w),
            "left_px": left,
            "right_px": right,
            "unmatched": field.unmatched,
            "vectors": field.vectors,
        }
        return Command(cfg.speed_m_s, w)

    def _turn(self, **flows: float) -> Command:
        w = self._turn_sign * self.turn_rate_rad_s
        self.info = {"mode": "turn", "heading_deg_s": math.degrees(w), **flows}
        return Command(0.0, w)
