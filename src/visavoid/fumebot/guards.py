"""The `cnn` policy's guards: small rules that may change the key the network chose, each
reading the ray memory (what the ray head saw, carried by odometry), applied in a fixed order.

A guard is `guard(key, view) -> (key, reason)`: the key it lets through (None: stop) and,
when it changed the key, why (None when it left it alone). `GuardView` holds what guards
read: the network's scores, the side clearances, the memory and the robot. The pipeline
(`GuardPipeline`, built from a `GuardConfig`) runs them in this order, each on the key the
one before let through; a key of None (the network rejected the frame, or the brake) ends it:

1. `SideVeto` (`veto_m`): a turn towards a side whose clearance is under `veto_m` becomes W.
2. `PathCheck` (`path_m`): a remembered point in the swept path within `path_m` ahead turns
   the robot to the side whose clearance reads larger.
3. `SweepCheck` (`sweep_s`): the key that would bring a remembered point into the body within
   `sweep_s` gives way to the least change that keeps clear (or the one that touches last).
4. `Brake` (`brake_s`): when even that key touches within `brake_s`, stop.

These four earned their place in the course tests ("A brake" in docs/fumebot-cnn-notes.md:
186/300 completed against the memoryless keys' 168/300 on unseen seeds, 63 % fewer
out-of-view hits). The rules tried and retired, and what each measured, are listed there.

>>> GuardPipeline.from_config(GuardConfig()).guards
[]
>>> [g.name for g in GuardPipeline.from_config(GuardConfig(veto_m=0.2, sweep_s=1.0)).guards]
['veto', 'sweep']
"""

from __future__ import annotations

import dataclasses
from typing import Annotated, Protocol

import numpy as np
from pydantic import Field

from visavoid.core.config import config
from visavoid.fumebot.samples import RAY_MAX_M, SIDE_CLEAR_M
from visavoid.robot.fumebot_keys import KEYS, motion_command

#: `PathCheck`: the swept path checked ahead is this much wider than the robot each side, m
PATH_MARGIN_M = 0.02
#: `SweepCheck`: the footprint checked is this much larger than the body each way, m (the
#: rays, 4 degrees apart, end on an obstacle's face rather than at its edge; 0.05 did worse)
SWEEP_MARGIN_M = 0.02


@config("the cnn policy's guard")
class GuardConfig:
    """Which guards run, and their settings (0 turns a guard off). Every guard reads the
    ray memory, so any of them needs the policy's `memory.hold_s` > 0.

    Attributes:
        veto_m: `SideVeto`: a turn towards a side whose clearance ahead of the axle is under
            this becomes W (m, below `SIDE_CLEAR_M`; 0.2 in the notes).
        path_m: `PathCheck`: look this far ahead of the axle along the swept path (m; 0.35).
        sweep_s: `SweepCheck`: drive each key this many seconds ahead in the memory (s; 1).
        brake_s: `Brake`: stop when even the sweep check's key touches within this (s, at
            most `sweep_s`; 0.25).
    """

    veto_m: Annotated[float, Field(ge=0, lt=SIDE_CLEAR_M)] = 0.0
    path_m: Annotated[float, Field(ge=0, le=RAY_MAX_M)] = 0.0
    sweep_s: Annotated[float, Field(ge=0, le=5)] = 0.0
    brake_s: Annotated[float, Field(ge=0, le=5)] = 0.0

    def __post_init__(self):
        if self.brake_s and not self.sweep_s:
            raise ValueError(
                "brake_s reads the sweep check's times to contact; set sweep_s too "
                "(at least brake_s), or brake_s 0."
            )
        if self.brake_s > self.sweep_s:
            raise ValueError(
                f"brake_s must be at most sweep_s ({self.sweep_s} s), as the sweep check "
                f"looks no farther. Got {self.brake_s}."
            )

    @property
    def any(self) -> bool:
        return any(dataclasses.astuple(self))


@dataclasses.dataclass
class GuardView:
    """What the guards read for one frame.

    Attributes:
        scores: (3,) the network's scores of `KEYS`.
        side: (left, right) clearance ahead of the axle on each side, on the side scale
            ([0, 1] of `SIDE_CLEAR_M`).
        memory: the ray memory (`RayMemory`), already moved and fed this frame.
        robot: the FumeBot config (its footprint and motions).
        contact_s: set by `SweepCheck`: each key's seconds to contact (None: not within
            its horizon).
    """

    scores: np.ndarray
    side: tuple[float, float]
    memory: object
    robot: object
    contact_s: dict | None = None


class Guard(Protocol):
    name: str

    def __call__(self, key: str, view: GuardView) -> tuple[str | None, str | None]: ...


@dataclasses.dataclass
class SideVeto:
    """A turn towards the nearer side, when its clearance is under `below_m`, becomes W; it
    never turns the robot on its own (a range read too near then costs a straight stretch,
    not a turn into something else)."""

    below_m: float
    name: str = "veto"

    def __call__(self, key, view):
        left, right = view.side
        if min(left, right) >= self.below_m / SIDE_CLEAR_M:
            return key, None
        toward = "W+A" if left < right else "W+D"
        return ("W", self.name) if key == toward else (key, None)


@dataclasses.dataclass
class PathCheck:
    """When a remembered point lies in the swept path (the robot's half width plus
    `PATH_MARGIN_M` either side of the centre line) within `ahead_m` of the axle, turn
    towards the side whose clearance reads larger, whatever was chosen: a gap narrower
    than the robot is then turned away from before its posts leave the view."""

    ahead_m: float
    name: str = "path"

    def __call__(self, key, view):
        cfg = view.robot
        half = cfg.half_axle_m + cfg.wheel_half_width_m + PATH_MARGIN_M
        p = view.memory.points
        blocked = np.any((p[:, 0] > 0) & (p[:, 0] < self.ahead_m) & (np.abs(p[:, 1]) < half))
        if not blocked:
            return key, None
        left, right = view.side
        turn = "W+A" if left > right else "W+D"
        return turn, (self.name if turn != key else None)


@dataclasses.dataclass
class SweepCheck:
    """Drive each of W+A, W, W+D `horizon_s` ahead in the memory (the whole footprint plus
    `SWEEP_MARGIN_M`, `RayMemory.time_to_contact`); when the key chosen would bring a
    remembered point into the body within that time, press the key that keeps clear (the
    least change of those that do: W for a turn, the likelier turn for W), or, when none
    does, the one that touches last. It sees what the other guards miss: the outer front
    corner swinging into something beside the robot while the front turns away from it."""

    horizon_s: float
    name: str = "sweep"

    def __call__(self, key, view):
        contact = {k: contact_time(view, k, self.horizon_s) for k in KEYS}
        view.contact_s = {k: (None if t == np.inf else t) for k, t in contact.items()}
        if contact[key] == np.inf:
            return key, None
        at = KEYS.index(key)
        best = max(
            KEYS,
            key=lambda k: (contact[k], -abs(KEYS.index(k) - at), view.scores[KEYS.index(k)]),
        )
        if contact[best] > contact[key]:
            return best, self.name
        return key, None


@dataclasses.dataclass
class Brake:
    """When even the key the sweep check let through touches a remembered point within
    `within_s`, stop (None). Backing away is no escape: the memory holds only what the
    camera saw ahead."""

    within_s: float
    name: str = "brake"

    def __call__(self, key, view):
        t = (view.contact_s or {}).get(key)
        if t is not None and t <= self.within_s:
            return None, self.name
        return key, None


def contact_time(view: GuardView, motion: str, horizon_s: float) -> float:
    """Seconds until FumeBot `motion` brings a remembered point into the body plus
    `SWEEP_MARGIN_M` (inf: not within `horizon_s`)."""
    cfg = view.robot
    cmd = motion_command(motion, cfg)
    return view.memory.time_to_contact(
        cmd.v_m_s,
        cmd.w_rad_s,
        half_length_m=cfg.chassis_half_m[0] + SWEEP_MARGIN_M,
        half_width_m=cfg.half_axle_m + cfg.wheel_half_width_m + SWEEP_MARGIN_M,
        horizon_s=horizon_s,
    )


@dataclasses.dataclass
class GuardPipeline:
    """Guards applied in order to the network's key."""

    guards: list

    @classmethod
    def from_config(cls, cfg: GuardConfig) -> GuardPipeline:
        guards = []
        if cfg.veto_m:
            guards.append(SideVeto(cfg.veto_m))
        if cfg.path_m:
            guards.append(PathCheck(cfg.path_m))
        if cfg.sweep_s:
            guards.append(SweepCheck(cfg.sweep_s))
        if cfg.brake_s:
            guards.append(Brake(cfg.brake_s))
        return cls(guards)

    def __call__(self, key: str | None, view: GuardView) -> tuple[str | None, list[str]]:
        """(the key to press or None, the names of the guards that changed it)."""
        reasons = []
        for guard in self.guards:
            if key is None:
                break
            key, reason = guard(key, view)
            if reason is not None:
                reasons.append(reason)
        return key, reasons
