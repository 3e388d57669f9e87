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

from visavoid.errors import ConfigError
from visavoid.fumebot.samples import RAY_COUNT, RAY_MAX_M, RAY_ORIGIN_M, ray_bearings_rad

#: a ray whose range reads under this share of `RAY_MAX_M` ended on an obstacle (an obstacle
#: leaves FumeBot's view 0.5-0.67 m ahead of the axle, so it was last seen well within it)
HIT_BELOW = 0.95


class RayMemory:
    """Obstacle points seen along the rays, in the robot frame (x ahead of the axle, y to
    the left, m), each forgotten `hold_s` after it was seen or beyond `radius_m`.

    Args:
        hold_s: seconds a point is kept (the graze the memory is for comes 2-2.7 s after an
            obstacle leaves the view at FumeBot's speed).
        radius_m: points farther from the axle than this are dropped.
        hit_below: a ray whose scaled range is under this ended on an obstacle (1 = the
            ray saw nothing within `RAY_MAX_M`; the default, 0.95, keeps what ended nearer
            than 1.425 m).

    Raises:
        ValueError: a non-positive hold, radius or hit level.
    """

    def __init__(
        self,
        hold_s: float = 3.0,
        radius_m: float = 2.0,
        hit_below: float = HIT_BELOW,
    ):
        for name, value in (("hold_s", hold_s), ("radius_m", radius_m)):
            if not value > 0:
                raise ConfigError(f"The ray memory's {name} must be > 0. Got {value}.")
        if not 0 < hit_below <= 1:
            raise ConfigError(f"The ray memory's hit_below must be in (0, 1]. Got {hit_below}.")
        self.hold_s, self.radius_m, self.hit_below = float(hold_s), float(radius_m), hit_below
        b = ray_bearings_rad()
        self._dirs = np.stack([np.cos(b), np.sin(b)], axis=1)
        self.reset()

    def reset(self) -> None:
        """Forget every point."""
        self.points = np.zeros((0, 2))
        self.ages_s = np.zeros(0)

    def add(self, ranges: np.ndarray) -> None:
        """Remember where the rays that hit something ended: `ranges` (RAY_COUNT,) on the
        ray head's scale ([0, 1] of `RAY_MAX_M`)."""
        ranges = np.asarray(ranges, np.float64).reshape(-1)
        if len(ranges) != RAY_COUNT:
            raise ValueError(f"Expected {RAY_COUNT} ray ranges, got {len(ranges)}.")
        hit = ranges < self.hit_below
        self.place(np.asarray(RAY_ORIGIN_M) + self._dirs[hit] * (ranges[hit, None] * RAY_MAX_M))

    def place(self, new: np.ndarray) -> None:
        """Remember obstacle points `new` ((k, 2), robot frame, m) as seen now, in one frame
        (what `add` does with the rays' points; another sensor's, a bumper's, fit too)."""
        new = np.asarray(new, np.float64).reshape(-1, 2)
        self.points = np.concatenate([self.points, new])
        self.ages_s = np.concatenate([self.ages_s, np.zeros(len(new))])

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

    def clearance(self, body_points: np.ndarray) -> np.ndarray:
        """(n,) distance from each of `body_points` ((n, 2), robot frame, m) to the nearest
        remembered point; inf with none."""
        q = np.asarray(body_points, np.float64)
        if not len(self.points):
            return np.full(len(q), np.inf)
        d = np.hypot(
            q[:, None, 0] - self.points[None, :, 0], q[:, None, 1] - self.points[None, :, 1]
        )
        return d.min(axis=1)
