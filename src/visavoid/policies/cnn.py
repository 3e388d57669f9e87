"""The `cnn` policy: the FumeBot CNN pilot presses one of W+A, W, W+D each frame.

As in the paper, the class scores are rounded to a one-hot key; when no class is clearly
preferred (the highest score under `threshold`) the prediction is rejected and the robot
stops. Memory models read the frames of the current episode from a buffer that `reset`
empties; an action-memory model (`prev_key`) reads the key this policy pressed at the
previous frame (W after a stop or a reset, as the robot then is not turning).

A model with a side clearance head (`visavoid train cnn --side-weight`) can also steer by
what it remembers beside the robot: with `side_guard` g > 0, when the head's estimate of the
clearance ahead of the axle on one side (the least over that side's points with x > 0 in
`key_samples.SIDE_POINTS_M`, on the head's [0, 1] scale) is under g and under the other
side's, the robot presses the turn away from that side whatever key the network chose.
With `ray_memory_s` > 0 the guard reads its clearances from a `RayMemory` instead: the
obstacle points a ray range head (`--ray-weight`) saw, carried by the wheel odometry for
that many seconds (`guard_unseen_only`: only those that have left the view). Further guards
read the same memory: `guard_veto`, `guard_path_m` (a point in the swept path ahead),
`guard_sweep_s` (where the whole body would sweep on each key, `RayMemory.time_to_contact`)
and `guard_brake_s` (stop when every key would touch soon).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from visavoid.data.key_driving import gray_input
from visavoid.data.key_samples import (
    RAY_COUNT,
    RAY_MAX_M,
    RAY_SPAN_DEG,
    SIDE_CLEAR_M,
    SIDE_POINTS_M,
)
from visavoid.errors import ConfigError
from visavoid.experts.key_operator import KEYS
from visavoid.policies.ray_memory import RayMemory
from visavoid.robot.interfaces import Command, Observation
from visavoid.sim.robots.fumebot import FumeBotConfig, motion_command

_POINTS = np.asarray(SIDE_POINTS_M)
_LEFT = _POINTS[:, 1] > 0  # the robot's left (+y): W+A turns towards it
_AHEAD = _POINTS[:, 0] > 0
#: with the ray memory, the guard turns away only if the view's half that way is clear this far
GUARD_OPEN_M = 0.5
#: `guard_path_m`: the swept path checked ahead is this much wider than the robot each side, m
GUARD_PATH_MARGIN_M = 0.02
#: `guard_sweep_s`: the footprint checked is by default this much larger than the body, m
GUARD_SWEEP_MARGIN_M = 0.02


def _memory_option(
    name: str, value, high: float, unit: str, ray_memory_s, model, *, needs: bool = True
) -> float:
    """A guard option in [0, high]; with `needs`, one that is set reads the ray memory."""
    if not 0 <= value <= high:
        raise ConfigError(f"The cnn policy's {name} must be in [0, {high}]{unit}. Got {value}.")
    if needs and value and not ray_memory_s:
        raise ConfigError(
            f"{model}: {name} reads the ray memory; set ray_memory_s > 0 (with a model trained "
            f"with --ray-weight), or {name} 0."
        )
    return float(value)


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
        side_guard: turn away from a side whose estimated clearance ahead of the axle is
            under this, on the side head's [0, 1] scale (0.5 = 0.2 m); 0 (the default)
            drives by the keys alone. Needs a model with a side clearance head, or
            `ray_memory_s`.
        ray_memory_s: > 0: keep the obstacle points the model's ray range head sees for
            this many seconds, carried by odometry (`RayMemory`), and let the side guard
            read the clearance to them; 0 (the default): no ray memory. Needs a model with
            a ray range head.
        memory_yaw: what turns the ray memory: "gyro" (the body's yaw rate, the default:
            wheel odometry under-reads FumeBot's turns by about 15 % in the simulator, as
            skidding wheels do) or "odometry" (for a robot without a gyro).
        guard_unseen_only: with the ray memory, let the guard read only the points that
            have left the view (default: every remembered point, which did better with
            true ranges).
        ray_hit_m: with the ray memory, a ray whose estimated range is under this ended on
            an obstacle and its point is kept (default 1.425 m, 95 % of `RAY_MAX_M`).
            Lower keeps fewer phantom points from rays that saw nothing (an obstacle
            leaves FumeBot's view 0.5-0.67 m ahead of the axle, so it was last seen nearer
            than 1 m).
        ray_memory_deg: with the ray memory, only rays at most this far off the camera's
            axis add points (default 28: every ray; `RayMemory.max_bearing_deg`).
        ray_confirm: with the ray memory, the guard reads only points seen again: with
            remembered points from at least this many frames within 0.1 m
            (`RayMemory.confirmed`; default 1: every point). A misread ray's phantom
            comes and goes; an obstacle stays where odometry carries it.
        guard_between: when both sides' clearances are under `side_guard` (a gate post
            or a wall on each side), do not turn away from the nearer into the other: a
            turn towards the nearer becomes W, any other key stands (default False:
            turn away from the nearer side).
        guard_veto: the side guard only vetoes: a turn towards the nearer side, when its
            clearance is under `side_guard`, becomes W, and nothing else changes (it never
            turns the robot on its own; between two near sides a turn towards the farther
            stands). A range read too near then costs a straight stretch, not a turn into
            something else (default False: turn away from the nearer side).
        guard_hold: hysteresis of the guard's side, on the clearances' [0, 1] scale: once
            the guard has taken one side for the nearer, it keeps it while it stays engaged
            unless the other side reads nearer by more than this (default 0: the nearer
            side of each frame). With two near sides read alike the plain guard otherwise
            swaps the side it turns away from every frame or two.
        guard_path_m: with the ray memory, look this far ahead of the axle along the
            robot's swept path (its half width plus `GUARD_PATH_MARGIN_M` either side of
            the centre line): when a remembered point lies in it, turn towards the side
            whose clearance reads larger, whatever the network and the side guard chose
            (default 0: no path check). A gap narrower than the robot is then turned away
            from before the posts leave the view.
        guard_spin: with the side guard, when the nearer side's clearance reads under
            this (on the same [0, 1] scale, below `side_guard`), spin in place away from
            it (FumeBot's A or D motion) instead of driving on, whatever was chosen before
            (default 0: never spin). A curved turn away (radius 0.33 m) still carries the
            robot's outer side forward into what is beside it; a spin moves it far less.
            `info["key"]` then names the turn's direction (W+A or W+D) and
            `info["motion"]` the spin.
        guard_sweep_s: with the ray memory, the last word: drive each of W+A, W, W+D
            ahead this many seconds in the memory (`RayMemory.time_to_contact`, the whole
            footprint plus `guard_sweep_margin_m`); when the key chosen so far would bring a
            remembered point into the body within that time, press the key that keeps clear
            (the least change of those that do: W for a turn, the network's likelier turn
            for W), or, when none does, the one that touches last (default 0: no sweep
            check). It sees what the other guards miss: the outer front corner swinging
            into something beside the robot while the front turns away from it.
            `info["contact_s"]` has each key's time.
        guard_sweep_margin_m: the sweep check's footprint is this much larger than the body
            each way (default `GUARD_SWEEP_MARGIN_M`, 0.02 m). The rays, 4 degrees apart,
            end on an obstacle's face rather than at its edge, so the memory tends to place
            an obstacle short of the edge nearest the path.
        guard_brake_s: with the sweep check, when even the key it chose would touch a
            remembered point within this many seconds, stop (default 0: never brake).
            Then `info["key"]` is None and `info["mode"]` "brake"; a course trial counts
            the frame as no key and no rejection. (Backing away is no escape: the memory
            holds only what the camera saw ahead, and a robot that backed blind hit the
            wall behind it in the first trial tried.)
        guard_brake_turn: when the brake is on, spin in place (FumeBot's A or D) instead of
            standing, towards the side whose clearance reads larger, if that spin keeps
            the body clear of the memory for `guard_brake_s` (else the other way, else
            stop; the same test the brake puts the keys to); a spin once begun keeps its
            direction while it stays clear, so the robot turns until a forward key is
            free again. `info["motion"]` names it.

    Attributes:
        info: {"scores": {key: score}, "key": pressed key or None, "rejected": bool,
            "mode": "drive", "rejected" or "guard" (the side guard chose the key),
            "infer_ms": float}; with a side head or the ray memory also "side":
            {"left", "right"}: the clearance estimates the guard reads, with the ray
            memory "remembered": its points, and "motion": the FumeBot motion driven (the
            key, or the spin A or D of `guard_spin`).

    Raises:
        CheckpointError: the model files are missing or invalid.
        ValueError: a bad threshold or side guard (or a side guard for a model without a
            side head), or a camera the robot does not have.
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
        side_guard: float = 0.0,
        ray_memory_s: float = 0.0,
        memory_yaw: str = "gyro",
        guard_unseen_only: bool = False,
        ray_hit_m: float = 0.95 * RAY_MAX_M,
        ray_memory_deg: float = RAY_SPAN_DEG / 2,
        ray_confirm: int = 1,
        guard_between: bool = False,
        guard_veto: bool = False,
        guard_hold: float = 0.0,
        guard_path_m: float = 0.0,
        guard_spin: float = 0.0,
        guard_sweep_s: float = 0.0,
        guard_sweep_margin_m: float = GUARD_SWEEP_MARGIN_M,
        guard_brake_s: float = 0.0,
        guard_brake_turn: bool = False,
    ):
        from visavoid.models.cnn import CNNPilot

        if not 0 <= threshold <= 1:
            raise ConfigError(f"The cnn policy's threshold must be in [0, 1]. Got {threshold}.")
        cameras = [c.name for c in robot_config.cameras]
        if not cameras:
            raise ConfigError("The cnn policy needs a robot with a camera.")
        if camera is not None and camera not in cameras:
            raise ConfigError(f"Camera {camera!r} is not on the robot; it has {cameras}.")
        self.camera = camera or cameras[0]
        if runtime not in ("torch", "onnx"):
            raise ConfigError(f"The cnn policy's runtime is torch or onnx. Got {runtime!r}.")
        self.pilot = CNNPilot.load(model)
        if runtime == "onnx":
            self.pilot = self.pilot.onnx(int8=bool(int8))
        elif int8:
            self.pilot = self.pilot.quantized()
        self.threshold = float(threshold)
        if not 0 <= side_guard < 1:
            raise ConfigError(f"The cnn policy's side_guard must be in [0, 1). Got {side_guard}.")
        if not 0 <= ray_memory_s <= 60:
            raise ConfigError(
                f"The cnn policy's ray_memory_s must be in [0, 60] s. Got {ray_memory_s}."
            )
        if ray_memory_s and not self.pilot.ray_outputs:
            raise ConfigError(
                f"{model}: ray_memory_s needs a model with a ray range head; train one with "
                f"`visavoid train cnn --ray-weight 3`, or set ray_memory_s 0."
            )
        if side_guard and not (self.pilot.side_outputs or ray_memory_s):
            raise ConfigError(
                f"{model}: side_guard needs a model with a side clearance head (train one with "
                f"`visavoid train cnn --side-weight 3`) or the ray memory (ray_memory_s > 0), "
                f"or set side_guard 0."
            )
        if memory_yaw not in ("gyro", "odometry"):
            raise ConfigError(
                f"The cnn policy's memory_yaw is gyro or odometry. Got {memory_yaw!r}."
            )
        self.memory_yaw = memory_yaw
        self.guard_unseen_only = bool(guard_unseen_only)
        self.guard_between = bool(guard_between)
        self.guard_veto = bool(guard_veto)
        if not 0 <= guard_hold < 1:
            raise ConfigError(
                f"The cnn policy's guard_hold must be in [0, 1) (a clearance margin on the "
                f"guard's scale). Got {guard_hold}."
            )
        self.guard_hold = float(guard_hold)
        self.guard_path_m = _memory_option(
            "guard_path_m", guard_path_m, RAY_MAX_M, " m", ray_memory_s, model
        )
        if not 0 <= guard_spin < max(side_guard, 1e-9) or (guard_spin and not side_guard):
            raise ConfigError(
                f"The cnn policy's guard_spin must be in [0, side_guard) (a clearance on the "
                f"guard's scale, nearer than where the guard engages; side_guard is "
                f"{side_guard}). Got {guard_spin}."
            )
        self.guard_spin = float(guard_spin)
        self.guard_sweep_s = _memory_option(
            "guard_sweep_s", guard_sweep_s, 5, " s", ray_memory_s, model
        )
        self.guard_sweep_margin_m = _memory_option(
            "guard_sweep_margin_m",
            guard_sweep_margin_m,
            0.5,
            " m",
            ray_memory_s,
            model,
            needs=False,
        )
        if not 0 <= guard_brake_s <= guard_sweep_s or (guard_brake_s and not guard_sweep_s):
            raise ConfigError(
                f"The cnn policy's guard_brake_s must be in [0, guard_sweep_s] (it reads the "
                f"sweep check's times; guard_sweep_s is {guard_sweep_s}). Got {guard_brake_s}."
            )
        self.guard_brake_s = float(guard_brake_s)
        if guard_brake_turn and not guard_brake_s:
            raise ConfigError(
                "The cnn policy's guard_brake_turn turns the braked robot; set guard_brake_s "
                "> 0 too, or guard_brake_turn false."
            )
        self.guard_brake_turn = bool(guard_brake_turn)
        if not isinstance(ray_confirm, int) or not 1 <= ray_confirm <= 100:
            raise ConfigError(
                f"The cnn policy's ray_confirm is a frame count in [1, 100]. Got {ray_confirm!r}."
            )
        self.ray_confirm = ray_confirm
        self.side_guard = float(side_guard)
        if not 0 < ray_hit_m <= RAY_MAX_M:
            raise ConfigError(
                f"The cnn policy's ray_hit_m must be in (0, {RAY_MAX_M}] m (the ray head's "
                f"reach). Got {ray_hit_m}."
            )
        self.memory = (
            RayMemory(
                hold_s=ray_memory_s,
                hit_below=ray_hit_m / RAY_MAX_M,
                max_bearing_deg=ray_memory_deg,
            )
            if ray_memory_s
            else None
        )
        self.robot_config = (
            robot_config if isinstance(robot_config, FumeBotConfig) else FumeBotConfig()
        )
        self.info: dict = {}
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode: forget the past frames."""
        self._frames = self.pilot.new_history()
        self._prev_key: int | None = None
        self._side: dict | None = None
        self._guarded = False
        self._spin: str | None = None  # the spin (A or D) `guard_spin` chose this frame
        self._contact: dict | None = None  # `guard_sweep_s`: each key's time to contact
        self._brake = False  # `guard_brake_s` stopped the robot this frame
        self._brake_spin: str | None = None  # `guard_brake_turn`: the spin under way
        self._near_left: bool | None = None  # the side the engaged guard took for nearer
        self._last_t: float | None = None
        self._last_cmd = Command(0.0, 0.0)
        if self.memory is not None:
            self.memory.reset()
        self.info = {}

    def decide(self, image: np.ndarray) -> tuple[str | None, np.ndarray]:
        """(key or None when rejected, (3,) scores) for the next RGB frame."""
        self._frames.append(gray_input(image))
        x = self.pilot.input_from_history(list(self._frames), self._prev_key)
        scores, heads = self.pilot.outputs_of_inputs(x)
        scores = scores[0]
        best = int(scores.argmax())
        key = KEYS[best] if scores[best] >= self.threshold else None
        self._side, self._guarded, self._spin, self._contact = None, False, None, None
        self._brake = False
        side = heads.get("side")
        if self.memory is not None:
            self.memory.add(heads["rays"][0])
            near = self.memory.clearance(
                _POINTS, unseen_only=self.guard_unseen_only, confirm=self.ray_confirm
            )
            side = np.clip(near / SIDE_CLEAR_M, 0, 1)[None]
        if side is not None:
            left, right = (float(side[0, _AHEAD & m].min()) for m in (_LEFT, ~_LEFT))
            self._side = {"left": round(left, 4), "right": round(right, 4)}
            engaged = self.side_guard and key is not None and min(left, right) < self.side_guard
            if not engaged:
                self._near_left = None
            else:
                near_left = left < right
                if self.guard_hold and self._near_left is not None:
                    gap = (right - left) if self._near_left else (left - right)
                    near_left = self._near_left if gap > -self.guard_hold else not self._near_left
                self._near_left = near_left
                toward, away = ("W+A", "W+D") if near_left else ("W+D", "W+A")
                chosen = away
                between = self.guard_between and max(left, right) < self.side_guard
                blocked = "rays" in heads and not self._open(heads["rays"][0], away)
                if self.guard_veto or between or blocked:  # no turn away; none towards
                    chosen = "W" if key == toward else key
                self._guarded = key != chosen
                key = chosen
            if self.guard_path_m and key is not None and self._path_blocked():
                open_turn = "W+A" if left > right else "W+D"
                self._guarded = self._guarded or key != open_turn
                key = open_turn
            if self.guard_sweep_s and key is not None:
                key = self._sweep_checked(key, scores)
                t = self._contact[key]
                if self.guard_brake_s and t is not None and t <= self.guard_brake_s:
                    self._brake, key = True, None
                    if self.guard_brake_turn:
                        self._spin = self._brake_spin_towards("A" if left > right else "D")
            if not self._brake:
                self._brake_spin = None
            if self.guard_spin and key is not None and min(left, right) < self.guard_spin:
                key, self._spin = ("W+D", "D") if left < right else ("W+A", "A")
                self._guarded = True
        self._prev_key = None if key is None else KEYS.index(key)
        return key, scores

    def _brake_spin_towards(self, clearer: str) -> str | None:
        """`guard_brake_turn`: the spin to make (the one under way while it stays clear,
        else towards the clearer side, else the other way), None when neither is clear."""
        other = "D" if clearer == "A" else "A"
        order = [self._brake_spin] if self._brake_spin else []
        order += [m for m in (clearer, other) if m not in order]
        clear = [m for m in order if self._contact_of(m, self.guard_brake_s) == np.inf]
        self._brake_spin = clear[0] if clear else None
        return self._brake_spin

    def _contact_of(self, motion: str, horizon_s: float | None = None) -> float:
        """Seconds until FumeBot `motion` brings a remembered point into the body (inf:
        not within `horizon_s`, by default `guard_sweep_s`)."""
        cfg = self.robot_config
        cmd = motion_command(motion, cfg)
        return self.memory.time_to_contact(
            cmd.v_m_s,
            cmd.w_rad_s,
            half_length_m=cfg.chassis_half_m[0] + self.guard_sweep_margin_m,
            half_width_m=cfg.half_axle_m + cfg.wheel_half_width_m + self.guard_sweep_margin_m,
            horizon_s=horizon_s or self.guard_sweep_s,
        )

    def _sweep_checked(self, key: str, scores: np.ndarray) -> str:
        """`guard_sweep_s`: `key`, or the key that keeps the body clear of the memory."""
        contact = {k: self._contact_of(k) for k in KEYS}
        self._contact = {k: (None if t == np.inf else t) for k, t in contact.items()}
        if contact[key] == np.inf:
            return key
        at = KEYS.index(key)  # the least change first: a turn blocked becomes W
        best = max(
            KEYS,
            key=lambda k: (contact[k], -abs(KEYS.index(k) - at), scores[KEYS.index(k)]),
        )
        if contact[best] > contact[key]:
            self._guarded = True
            return best
        return key

    def _path_blocked(self) -> bool:
        """Whether a remembered point lies in the swept path within `guard_path_m` ahead."""
        cfg = self.robot_config
        half = cfg.half_axle_m + cfg.wheel_half_width_m + GUARD_PATH_MARGIN_M
        p = self.memory.points
        return bool(
            np.any((p[:, 0] > 0) & (p[:, 0] < self.guard_path_m) & (np.abs(p[:, 1]) < half))
        )

    @staticmethod
    def _open(rays: np.ndarray, turn: str) -> bool:
        """Whether the view's half towards `turn` is clear for `GUARD_OPEN_M` on every ray
        (the rays run left to right)."""
        half = rays[: RAY_COUNT // 2] if turn == "W+A" else rays[RAY_COUNT - RAY_COUNT // 2 :]
        return bool(half.min() * RAY_MAX_M >= GUARD_OPEN_M)

    def act(self, obs: Observation) -> Command:
        if self.camera not in obs.images:
            raise ValueError(
                f"The cnn policy reads camera {self.camera!r}, but the observation has "
                f"{sorted(obs.images)}."
            )
        t0 = time.perf_counter()
        if self.memory is not None:  # carry what was seen by how far the robot went
            dt = 0.0 if self._last_t is None else obs.t_s - self._last_t
            moved = obs.odometry if obs.odometry is not None else self._last_cmd
            w = float(obs.gyro_rad_s[2]) if self.memory_yaw == "gyro" else moved.w_rad_s
            self.memory.move(moved.v_m_s, w, dt)
            self._last_t = obs.t_s
        key, scores = self.decide(obs.images[self.camera])
        self.info = {
            "scores": {k: round(float(s), 4) for k, s in zip(KEYS, scores, strict=True)},
            "key": key,
            "rejected": key is None and not self._brake,
            "mode": (
                "brake"
                if self._brake
                else "rejected"
                if key is None
                else ("guard" if self._guarded else "drive")
            ),
            "infer_ms": round((time.perf_counter() - t0) * 1000, 3),
        }
        if self._side is not None:
            self.info["side"] = self._side
        if self.memory is not None:
            self.info["remembered"] = len(self.memory.points)
        if self._contact is not None:
            self.info["contact_s"] = self._contact
        motion = self._spin or key
        self.info["motion"] = motion
        self._last_cmd = (
            Command(0.0, 0.0) if motion is None else motion_command(motion, self.robot_config)
        )
        return self._last_cmd
