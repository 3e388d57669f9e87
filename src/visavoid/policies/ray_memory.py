"""A memory of what the camera saw, carried by odometry: the `cnn` policy's ray memory.

Each frame, a ray range head (`visavoid train cnn --ray-weight`) estimates how far the first
obstacle lies along `RAY_COUNT` rays across the view; where a ray ends short of `RAY_MAX_M`
there is an obstacle, and its point goes into the memory in the robot's frame. As the robot
drives, every point is moved by the robot's own motion (wheel odometry, or the command
when a robot reports none), so an obstacle that has left the view stays where it is beside
the robot, for `hold_s` seconds. `clearance` measures the distance from body points to the
nearest remembered point: what the side guard needs, and what the frames alone cannot say.

>>> m = RayMemory(hold_s=3.0)
>>> m.add(np.array([0.2] + [1.0] * (RAY_COUNT - 1)))  # one ray ends 0.3 m off, 28 deg left
>>> m.move(v_m_s=0.25, w_rad_s=0.0, dt_s=1.0)            # 0.25 m on: the point falls back
>>> p = m.points[0]; bool(abs(p[0] - (0.17 + 0.3 * np.cos(np.radians(28)) - 0.25)) < 1e-9)
True
"""

from __future__ import annotations

import math

import numpy as np

from visavoid.data.key_samples import (
    RAY_COUNT,
    RAY_MAX_M,
    RAY_ORIGIN_M,
    RAY_SPAN_DEG,
    SIDE_CLEAR_M,
    ray_bearings_rad,
)
from visavoid.errors import ConfigError

#: points from different frames this near each other are one obstacle seen again
CONFIRM_RADIUS_M = 0.1
#: `clearance(confirm=k)` checks only points this near a body point (farther ones are
#: clipped to the side scale's far end anyway)
CONFIRM_REACH_M = SIDE_CLEAR_M


class RayMemory:
    """Obstacle points seen along the rays, in the robot frame (x ahead of the axle, y to
    the left, m), each forgotten `hold_s` after it was seen or beyond `radius_m`.

    Args:
        hold_s: seconds a point is kept (the graze the memory is for comes 2-2.7 s after an
            obstacle leaves the view at FumeBot's speed).
        radius_m: points farther from the axle than this are dropped.
        hit_below: a ray whose scaled range is under this ended on an obstacle (1 = the
            ray saw nothing within `RAY_MAX_M`).
        max_bearing_deg: only rays at most this far off the axis add points (28, the
            default, is every ray; the outer rays look along the frame's last few pixel
            columns, where an obstacle shows only a sliver and its range is a guess).

    Raises:
        ValueError: a non-positive hold, radius or hit level.
    """

    def __init__(
        self,
        hold_s: float = 3.0,
        radius_m: float = 2.0,
        hit_below: float = 0.95,
        max_bearing_deg: float = RAY_SPAN_DEG / 2,
    ):
        for name, value in (("hold_s", hold_s), ("radius_m", radius_m)):
            if not value > 0:
                raise ConfigError(f"The ray memory's {name} must be > 0. Got {value}.")
        if not 0 < hit_below <= 1:
            raise ConfigError(f"The ray memory's hit_below must be in (0, 1]. Got {hit_below}.")
        self.hold_s, self.radius_m, self.hit_below = float(hold_s), float(radius_m), hit_below
        if not 0 <= max_bearing_deg <= RAY_SPAN_DEG / 2:
            raise ConfigError(
                f"The ray memory's max_bearing_deg must be in [0, {RAY_SPAN_DEG / 2}] (the "
                f"rays' reach). Got {max_bearing_deg}."
            )
        b = ray_bearings_rad()
        self._used = np.abs(np.degrees(b)) <= max_bearing_deg + 1e-9
        self._dirs = np.stack([np.cos(b), np.sin(b)], axis=1)
        self.reset()

    def reset(self) -> None:
        """Forget every point."""
        self.points = np.zeros((0, 2))
        self.ages_s = np.zeros(0)
        self.frames = np.zeros(0, np.int64)  # which `add` each point came from
        self._added = 0

    def add(self, ranges: np.ndarray) -> None:
        """Remember where the rays that hit something ended: `ranges` (RAY_COUNT,) on the
        ray head's scale ([0, 1] of `RAY_MAX_M`)."""
        ranges = np.asarray(ranges, np.float64).reshape(-1)
        if len(ranges) != RAY_COUNT:
            raise ValueError(f"Expected {RAY_COUNT} ray ranges, got {len(ranges)}.")
        hit = (ranges < self.hit_below) & self._used
        self.place(np.asarray(RAY_ORIGIN_M) + self._dirs[hit] * (ranges[hit, None] * RAY_MAX_M))

    def place(self, new: np.ndarray) -> None:
        """Remember obstacle points `new` ((k, 2), robot frame, m) as seen now, in one frame
        (what `add` does with the rays' points; another sensor's, a bumper's, fit too)."""
        new = np.asarray(new, np.float64).reshape(-1, 2)
        self.points = np.concatenate([self.points, new])
        self.ages_s = np.concatenate([self.ages_s, np.zeros(len(new))])
        self.frames = np.concatenate([self.frames, np.full(len(new), self._added)])
        self._added += 1

    def move(self, v_m_s: float, w_rad_s: float, dt_s: float) -> None:
        """The robot drove `dt_s` seconds at forward speed `v_m_s` and yaw rate `w_rad_s`
        (an arc): carry every point into the new robot frame, age it, drop the old and far."""
        if dt_s <= 0 or not len(self.points):
            return
        turn = w_rad_s * dt_s
        if abs(turn) < 1e-9:
            dx, dy = v_m_s * dt_s, 0.0
        else:
            r = v_m_s / w_rad_s
            dx, dy = r * math.sin(turn), r * (1 - math.cos(turn))
        c, s = math.cos(turn), math.sin(turn)
        p = self.points - (dx, dy)
        self.points = np.stack([c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1]], axis=1)
        self.ages_s = self.ages_s + dt_s
        keep = (self.ages_s <= self.hold_s) & (np.hypot(*self.points.T) <= self.radius_m)
        self.points, self.ages_s = self.points[keep], self.ages_s[keep]
        self.frames = self.frames[keep]

    def time_to_contact(
        self,
        v_m_s: float,
        w_rad_s: float,
        *,
        half_length_m: float,
        half_width_m: float,
        horizon_s: float,
        step_s: float = 0.05,
    ) -> float:
        """Seconds until a remembered point would lie inside the robot's footprint (a
        rectangle `half_length_m` ahead and behind the axle, `half_width_m` either side)
        if it drove the arc (`v_m_s`, `w_rad_s`) from now, checked every `step_s` up to
        `horizon_s`; inf when none does within the horizon. Points inside the footprint
        already are left out (a misread ray's phantom, or what the robot touches now: no
        motion's choice changes that). Every part of the body counts: on an arc the rear
        swings out as the front turns away, which a check of the path ahead alone misses.

        >>> m = RayMemory(hold_s=3.0)
        >>> m.place(np.array([[0.5, 0.0]]))  # 0.5 m ahead of the axle
        >>> m.time_to_contact(0.25, 0.0, half_length_m=0.2, half_width_m=0.18, horizon_s=2.0)
        1.2
        >>> m.time_to_contact(0.25, 0.0, half_length_m=0.2, half_width_m=0.18, horizon_s=1.0)
        inf
        """
        if not (horizon_s > 0 and step_s > 0):
            raise ValueError(
                f"time_to_contact needs horizon_s > 0 and step_s > 0. Got {horizon_s}, {step_s}."
            )
        if not len(self.points):
            return math.inf
        t = np.arange(0, round(horizon_s / step_s) + 1) * step_s  # (k,)
        turn = w_rad_s * t
        if abs(w_rad_s) < 1e-9:
            x, y = v_m_s * t, np.zeros_like(t)
        else:
            r = v_m_s / w_rad_s
            x, y = r * np.sin(turn), r * (1 - np.cos(turn))
        c, s = np.cos(turn)[:, None], np.sin(turn)[:, None]
        px = self.points[None, :, 0] - x[:, None]
        py = self.points[None, :, 1] - y[:, None]
        bx, by = c * px + s * py, -s * px + c * py  # (k, n) in the robot frame at each step
        inside = (np.abs(bx) <= half_length_m) & (np.abs(by) <= half_width_m)
        hit = np.flatnonzero(inside[:, ~inside[0]].any(axis=1))
        return float(round(t[hit[0]], 9)) if len(hit) else math.inf

    def out_of_view(self, hfov_deg: float = 62.2) -> np.ndarray:
        """(m,) bool: which points lie outside the camera's horizontal view (the camera at
        `RAY_ORIGIN_M`, looking ahead): those the network can no longer see."""
        rel = self.points - np.asarray(RAY_ORIGIN_M)
        bearing = np.abs(np.arctan2(rel[:, 1], rel[:, 0]))
        return bearing > math.radians(hfov_deg) / 2

    def confirmed(
        self, frames: int, among: np.ndarray | None = None, radius_m: float = CONFIRM_RADIUS_M
    ) -> np.ndarray:
        """(m,) bool: which points have points from at least `frames` different frames
        (their own included) within `radius_m` (with `among`, a bool mask, only those
        points are checked; the others are False). An obstacle is seen again frame after
        frame where odometry carries it; a misread ray's phantom is seen once or twice."""
        m = len(self.points)
        idx = np.arange(m) if among is None else np.flatnonzero(among)
        out = np.zeros(m, bool)
        if frames <= 1:
            out[idx] = True
            return out
        if not len(idx):
            return out
        p, q = self.points, self.points[idx]
        near = np.hypot(q[:, None, 0] - p[None, :, 0], q[:, None, 1] - p[None, :, 1])
        rows, cols = np.nonzero(near <= radius_m)
        seen = np.zeros((len(idx), self._added), bool)  # point idx[i] has one from frame j
        seen[rows, self.frames[cols]] = True
        out[idx] = seen.sum(axis=1) >= frames
        return out

    def clearance(
        self, body_points: np.ndarray, *, unseen_only: bool = False, confirm: int = 1
    ) -> np.ndarray:
        """(n,) distance from each of `body_points` ((n, 2), robot frame, m) to the nearest
        remembered point (with `unseen_only`, of those out of view; with `confirm` k > 1,
        of those `confirmed` by k frames); inf with none."""
        q = np.asarray(body_points, np.float64)
        keep = self.out_of_view() if unseen_only else np.ones(len(self.points), bool)
        if confirm > 1 and len(self.points):
            d = np.hypot(
                q[:, None, 0] - self.points[None, :, 0], q[:, None, 1] - self.points[None, :, 1]
            )
            keep &= d.min(axis=0) <= CONFIRM_REACH_M  # only these could matter to the guard
            keep = self.confirmed(confirm, among=keep)
        pts = self.points[keep]
        if not len(pts):
            return np.full(len(q), np.inf)
        d = np.hypot(q[:, None, 0] - pts[None, :, 0], q[:, None, 1] - pts[None, :, 1])
        return d.min(axis=1)
