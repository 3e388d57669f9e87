"""The `nnoa` policy: optical flow of both cameras -> NNOA heading, at the training speed.

With a recovery model, a recovery output stops the robot and turns it on the spot by a fixed
angle (flow vanishes when the robot stops, so the turn is executed blind), then flow restarts.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated

from pydantic import Field

from visavoid.core.config import config
from visavoid.core.step import ReportingPolicy
from visavoid.robot.interfaces import Command, Observation


@config("the nnoa policy")
class NNOAPolicyConfig:
    """How the `nnoa` policy drives a trained network (`NNOAPolicy`'s options)."""

    speed_m_s: Annotated[float, Field(gt=0, le=2)] = 0.2
    recovery_turn_deg: Annotated[float, Field(gt=0, le=360)] = 45.0
    recovery_rate_deg_s: Annotated[float, Field(gt=0, le=180)] = 15.0
    recovery_margin: Annotated[float, Field(ge=0, le=2)] = 0.0
    recovery_votes: Annotated[int, Field(ge=1, le=100)] = 1


class NNOAPolicy(ReportingPolicy):
    """Drive at `speed_m_s`, steering with the network's heading.

    Args:
        robot_config: the robot (its cameras feed the flow pipeline).
        model: path of a model written by `visavoid train nnoa` (`.json`/`.npz` pair and the
            `.flow.json` flow settings beside them).
        speed_m_s: forward speed; the paper drives at the training speed, 0.2 m/s.
        recovery_turn_deg: on-the-spot turn of a recovery action, degrees.
        recovery_rate_deg_s: its turn rate, °/s.
        recovery_margin: a recovery output must beat every heading output by this much
            (tanh units) to count as a vote.
        recovery_votes: consecutive votes that start a recovery turn; one false alarm at
            10 Hz costs a whole turn, so a single vote is easily too eager.
        config: the settings as one `NNOAPolicyConfig` (its fields are the options above);
            without it, the config saved beside the model, with the options on top.

    Raises:
        CheckpointError: the model files are missing or invalid.
    """

    name = "nnoa"
    expert = False

    def __init__(
        self, robot_config, model: str | Path, config: NNOAPolicyConfig | None = None, **options
    ):
        from visavoid.errors import CheckpointError
        from visavoid.flow.nnoa import NNOA
        from visavoid.flow.optical_flow import FlowConfig, FlowPipeline

        self.model = NNOA.load(model)
        base = Path(model)
        base = base.with_suffix("") if base.suffix in (".json", ".npz") else base
        sidecar = base.with_name(base.name + ".flow.json")
        try:
            settings = json.loads(sidecar.read_text())
            flow = {k: (math.inf if v is None else v) for k, v in settings["flow_config"].items()}
            self.flow = FlowPipeline(robot_config.cameras, FlowConfig(**flow))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise CheckpointError(
                f"{sidecar}: cannot read the flow settings of the model "
                f"({exc}); retrain it with `visavoid train nnoa`."
            ) from exc
        from visavoid.policies import resolve_config

        self.config = config = resolve_config("nnoa", model, config, options)
        speed_m_s, recovery_turn_deg = config.speed_m_s, config.recovery_turn_deg
        recovery_rate_deg_s = config.recovery_rate_deg_s
        recovery_margin, recovery_votes = config.recovery_margin, config.recovery_votes
        self.recovery_margin = recovery_margin
        self.recovery_votes = recovery_votes
        self.period_s = robot_config.control_period_s
        self.speed_m_s = speed_m_s
        self.turn_steps = max(1, round(recovery_turn_deg / recovery_rate_deg_s / self.period_s))
        self.turn_rate = math.radians(recovery_rate_deg_s)
        self.info: dict = {}
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.flow.reset()
        self._turning = 0
        self._turn_sign = 0.0
        self._gyro = 0.0
        self._votes = 0

    def _act(self, obs: Observation) -> Command:
        """The command for the next observation (`decide` gives it as a `Decision`: mode
        "start", "drive" or "recovery", the network's outputs as scores, the flow field in
        `info`)."""
        if self._turning > 0:
            self._turning -= 1
            self.info = {"mode": "recovery", "heading_deg_s": 0.0}
            if self._turning == 0:
                self.flow.reset()
            return Command(0.0, self._turn_sign * self.turn_rate)
        n_bins, margin = len(self.model.headings_deg_s_), self.recovery_margin
        gyro = float(obs.gyro_rad_s[2])
        field = self.flow.step(obs.images, (gyro + self._gyro) / 2, self.period_s)
        self._gyro = gyro
        if field is None:
            self.info = {"mode": "start", "heading_deg_s": 0.0}
            return Command(self.speed_m_s, 0.0)
        scores = self.model.decision_function(field.features()[None])[0]
        heading = float(self.model.headings_deg_s_[scores[:n_bins].argmax()])
        recovery = 0
        if self.model.recovery and scores[n_bins:].max() > scores[:n_bins].max() + margin:
            recovery = 1 + int(scores[n_bins:].argmax())
        self._votes = self._votes + 1 if recovery else 0
        if self._votes >= self.recovery_votes:
            self._votes = 0
            self._turn_sign = 1.0 if recovery == 1 else -1.0
            self._turning = self.turn_steps - 1
            self.info = {"mode": "recovery", "heading_deg_s": 0.0, "unmatched": field.unmatched}
            return Command(0.0, self._turn_sign * self.turn_rate)
        self.info = {
            "mode": "drive",
            "heading_deg_s": heading,
            "scores": scores,
            "unmatched": field.unmatched,
            "vectors": field.vectors,
        }
        return Command(self.speed_m_s, math.radians(heading))
