"""The paper's laser virtual-force-field (VFF) navigator (Section 2), the expert whose headings
label the optical-flow training data.

The laser field is truncated to the cameras' combined field of view (±60° on the Pioneer) and
split into `n_regions` equal polar regions. The closest range `r` in each region, at the region
centre angle `θ`, becomes an elliptical potential (eq. 1)

    Vff(θ) = r · sqrt(cos²θ / m² + sin²θ),

and each region with `Vff < d` pushes with the magnitude of one term of eq. 2,
`f = k · v · (1 − Vff / d)`, directed away from the obstacle. The heading is the sum of the
forces' components perpendicular to the forward axis, `ω = −Σ f · sin θ`: positive ω turns
left (as in `Command`), so an obstacle on the left (θ > 0) turns the robot right.

When the frontal region's potential is within `d`, the anti-trap bias of eq. 3, `k_b / r²`
with `r` the frontal range, is added to the forces of the side holding the lowest potential,
turning the robot away from it. The side is chosen once and kept until the front clears:
re-deciding it every step flip-flops on symmetric approaches (room corners) and drives the
robot straight in. Wall following (Section 2.2) adds `wall_follow_gain` (a fraction of the
yaw-rate limit) to the chosen wall's side as an attraction, so the robot turns towards that
wall until the wall's repulsion balances it, and then runs along it.

The fail-safe stops the robot and turns it on the spot when the frontal range is below
`failsafe_front_m`, when the commanded motion would touch anything within `stop_horizon_s`,
or when it can no longer turn away in time: no arc from hard right to hard left (the 0.2 m/s,
15 °/s limits give a 0.76 m turning radius) stays clear of the scan until it has turned
`escape_turn_deg`. It turns towards the side where the smaller turn frees the way ahead
through a sweep that touches nothing (a spot turn swings the chassis corners), keeps that
side, and drives on once the front is farther than `failsafe_free_m` and the way is clear
with twice the margin. Clearance checks move the robot's collision outline (boxes in the
axle frame) along the arc against the whole 180° scan, so they also see what has left the
cameras' field beside the robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from visavoid._validation import check_range
from visavoid.core.step import ReportingPolicy
from visavoid.errors import ConfigError
from visavoid.experts import read_scan
from visavoid.robot.interfaces import Command, Observation

#: The 12 wall-following strengths of the paper's data collection (Section 5.2), as fractions
#: of the yaw-rate limit: 1/16 to 12/16 (0.75) in even steps, each usable with either wall.
#: A zero strength is left out: it is plain VFF, not a perturbation.
WALL_FOLLOW_STRENGTHS: tuple[float, ...] = tuple(i / 16 for i in range(1, 13))

#: The Pioneer's collision outline in the axle frame, boxes of (x_min_m, x_max_m, half_width_m):
#: the chassis up to the front caster, and the strip of the two spherical wheels.
PIONEER_BODY_M: tuple[tuple[float, float, float], ...] = (
    (-0.25, 0.22, 0.14),
    (-0.0975, 0.0975, 0.2625),
)
_CHASSIS_X_M = -0.03  # the chassis box centre is this far ahead of the axle (base.py MJCF)
_TIE_M = 0.02  # side potentials closer than this count as equal when choosing the bias side
_SPIN_STEPS_RAD = np.radians(np.arange(3, 91, 3))  # on-the-spot turns tried by the fail-safe
_LEFT, _RIGHT = 1, -1  # turn directions, the sign of ω
_SIDE_NAMES = {_LEFT: "left", _RIGHT: "right", 0: None}


def potential_m(range_m, angle_rad, elongation: float):
    """Eq. 1, the elliptical potential `r · sqrt(cos²θ / m² + sin²θ)`, m.

    >>> [round(float(potential_m(1.5, theta, 1.5)), 6) for theta in (0.0, np.pi / 2)]
    [1.0, 1.5]
    """
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return range_m * np.sqrt(c**2 / elongation**2 + s**2)


@dataclass(frozen=True)
class VFFConfig:
    """Constants of the VFF navigator (defaults: the paper's setup with the constants that
    were measured collision-free in `SIMULATION-NOTES.md`).

    Raises:
        ValueError: for a value out of range, `failsafe_free_m < failsafe_front_m`, or a
            wall-following gain without a wall side.
    """

    n_regions: int = 11  # polar regions the truncated laser field is split into (paper: 11)
    fov_deg: float = 120.0  # laser field kept: the cameras' combined field of view, degrees
    elongation_m: float = 1.5  # m of eq. 1, ellipse elongation along the forward axis (a ratio)
    range_limit_m: float = 1.5  # d of eq. 2: potentials beyond this exert no force, m
    gain: float = 2.0  # k of eq. 2, rad per m: yaw rate (rad/s) per m/s of forward speed
    bias_gain_m2: float = 0.3  # k of eq. 3: anti-trap bias k / r², rad/s at r = 1 m
    speed_m_s: float = 0.2  # constant forward speed (paper Section 4.2: 200 mm/s), m/s
    yaw_rate_limit_deg_s: float = 15.0  # heading limit (paper: ±15 °/s), degrees per second
    failsafe: bool = True  # stop and turn on the spot when the robot cannot avoid in time
    failsafe_front_m: float = 0.5  # stop when the frontal region is closer than this, m
    failsafe_free_m: float = 1.0  # drive on once the frontal region is farther than this, m
    failsafe_turn_deg_s: float = 15.0  # on-the-spot turn rate, degrees per second
    escape_turn_deg: float = 90.0  # an escape arc must stay clear until it turned this, degrees
    stop_horizon_s: float = 1.0  # the commanded motion must stay clear for this long, s
    margin_m: float = 0.05  # clearance kept around the robot's outline in the checks, m
    wall_follow_gain: float = 0.0  # attraction to the chosen wall, fraction of the yaw limit
    wall_side: str | None = None  # wall to follow: "left", "right" or None

    def __post_init__(self) -> None:
        owner = "VFFConfig"
        check_range(owner, "n_regions", self.n_regions, 1, kind=int)
        check_range(owner, "fov_deg", self.fov_deg, 0.0, 360.0, low_open=True)
        for name in (
            "elongation_m",
            "range_limit_m",
            "speed_m_s",
            "yaw_rate_limit_deg_s",
            "failsafe_front_m",
            "failsafe_turn_deg_s",
        ):
            check_range(owner, name, getattr(self, name), 0.0, low_open=True)
        for name in ("gain", "bias_gain_m2", "stop_horizon_s", "margin_m"):
            check_range(owner, name, getattr(self, name), 0.0)
        check_range(owner, "escape_turn_deg", self.escape_turn_deg, 0.0, 180.0)
        check_range(owner, "wall_follow_gain", self.wall_follow_gain, 0.0, 1.0)
        if not isinstance(self.failsafe, bool):
            raise ConfigError(
                f"The 'failsafe' parameter of {owner} must be a bool. Got {self.failsafe!r} "
                "instead."
            )
        if self.failsafe_free_m < self.failsafe_front_m:
            raise ConfigError(
                f"Got {self.failsafe_free_m} for `failsafe_free_m` and {self.failsafe_front_m} "
                "for `failsafe_front_m`; failsafe_free_m must not be below failsafe_front_m."
            )
        if self.wall_side not in ("left", "right", None):
            raise ConfigError(
                f"The 'wall_side' parameter of {owner} must be 'left', 'right' or None. "
                f"Got {self.wall_side!r} instead."
            )
        if self.wall_follow_gain > 0 and self.wall_side is None:
            raise ConfigError(
                f"Got {self.wall_follow_gain} for `wall_follow_gain` and None for `wall_side`; "
                "choose the wall to follow ('left' or 'right')."
            )


@dataclass
class VFFNavigator(ReportingPolicy):
    """The paper's laser VFF navigator with the stop-and-turn fail-safe.

    Args:
        angles_rad: (n,) beam angles of the laser scan it reads, rad (0 = forward, + = left).
        config: the navigator's constants.
        laser_x_m: the laser's position ahead of the wheel axle, m.
        body_m: the robot's collision outline in the axle frame, boxes of
            (x_min_m, x_max_m, half_width_m).

    After each `act`, `info` holds `mode` ("drive" or "failsafe"), `heading_deg_s` (the
    commanded yaw rate), `turn_side` (the on-the-spot turn direction in the fail-safe, the
    kept anti-trap side while driving, "left", "right" or None), `regions_m` ((n_regions,)
    closest range per region, right to left, m) and `bias` (the eq. 3 bias applied, rad/s).

    Raises:
        ValueError: when `fov_deg` is wider than the laser, or a region holds no beam.

    >>> angles = np.linspace(-np.pi / 2, np.pi / 2, 181)
    >>> nav = VFFNavigator(angles)
    >>> scan = np.full(181, 8.0, np.float32); scan[100:130] = 1.0   # obstacle ahead-left
    >>> cmd = nav.act(Observation(0.0, {}, laser_m=scan))
    >>> cmd.v_m_s, cmd.w_rad_s < 0, nav.info["mode"]   # keeps its speed, turns right
    (0.2, True, 'drive')
    """

    angles_rad: np.ndarray
    config: VFFConfig = field(default_factory=VFFConfig)
    laser_x_m: float = 0.2
    body_m: tuple[tuple[float, float, float], ...] = PIONEER_BODY_M

    name = "vff"
    expert = True  # it reads the laser

    def __post_init__(self) -> None:
        cfg = self.config
        a = self.angles_rad = np.asarray(self.angles_rad, dtype=np.float64)
        half = math.radians(cfg.fov_deg) / 2
        if half > np.abs(a).max() + 1e-9:
            raise ConfigError(
                f"fov_deg is {cfg.fov_deg}, but the laser only covers "
                f"{math.degrees(a.min()):.1f}° to {math.degrees(a.max()):.1f}°."
            )
        edges = np.linspace(-half, half, cfg.n_regions + 1)
        region = np.clip(np.searchsorted(edges, a, side="right") - 1, 0, cfg.n_regions - 1)
        self._in_field = np.abs(a) <= half + 1e-9
        self._region = region[self._in_field]
        if np.unique(self._region).size != cfg.n_regions:
            raise ConfigError(
                f"With {cfg.n_regions} regions over {cfg.fov_deg}°, some region holds no laser "
                "beam; use fewer regions or a denser laser."
            )
        self.region_angles_rad = (edges[:-1] + edges[1:]) / 2
        self._front = np.abs(a) <= half / cfg.n_regions + 1e-9
        self._dirs = np.stack([np.cos(a), np.sin(a)], axis=1)
        self._body_radius_m = max(math.hypot(max(-x0, x1), hw) for x0, x1, hw in self.body_m)
        self.info: dict = {}
        self.reset(seed=0)

    @classmethod
    def for_robot(cls, robot_config, **config_overrides) -> VFFNavigator:
        """A navigator for a differential-drive robot config, reading its laser (or truth
        laser), with `VFFConfig` fields overridden by `config_overrides`.

        Raises:
            TypeError: for an unknown `VFFConfig` field.
        """
        unknown = set(config_overrides) - {f.name for f in fields(VFFConfig)}
        if unknown:
            raise TypeError(f"VFFConfig has no field(s) {sorted(unknown)}.")
        laser = robot_config.laser or robot_config.truth_laser
        hx, hy, _ = robot_config.chassis_half_m
        r = robot_config.wheel_radius_m
        body = (
            (_CHASSIS_X_M - hx, hx, hy),  # the front caster's sphere reaches x = hx
            (-r, r, robot_config.half_axle_m + r),
        )
        return cls(laser.angles_rad, VFFConfig(**config_overrides), laser.pos_m[0], body)

    def reset(self, seed: int | None = None) -> None:
        """Forget the kept turn side and leave the fail-safe (the navigator is deterministic;
        `seed` is accepted for the policy protocol)."""
        self._side = 0  # kept turn direction: _LEFT, _RIGHT or 0 (none)
        self._mode = "drive"

    def _act(self, obs: Observation) -> Command:
        """The command for one control step, from the laser scan in `obs` (`decide`: with
        its mode and the forces in `info`).

        Raises:
            ValueError: when `obs` has no scan or the scan does not match `angles_rad`.
        """
        cfg = self.config
        scan = self._read_scan(obs)
        v = cfg.speed_m_s
        w_max = math.radians(cfg.yaw_rate_limit_deg_s)
        regions = np.full(cfg.n_regions, np.inf)
        np.minimum.at(regions, self._region, scan[self._in_field])
        pot = potential_m(regions, self.region_angles_rad, cfg.elongation_m)
        force = np.where(pot < cfg.range_limit_m, cfg.gain * v * (1 - pot / cfg.range_limit_m), 0)
        w = -float(np.sum(force * np.sin(self.region_angles_rad)))  # eq. 2, perpendicular part
        front_m = float(scan[self._front].min())
        bias = 0.0
        if front_m / cfg.elongation_m < cfg.range_limit_m:  # frontal potential within d
            if self._side == 0:
                self._side = self._freer_side(pot)
            bias = cfg.bias_gain_m2 / max(front_m, 1e-3) ** 2  # eq. 3
        elif self._mode == "drive":
            self._side = 0  # the front is clear: decide afresh next time
        if cfg.wall_side is not None:
            wall = _LEFT if cfg.wall_side == "left" else _RIGHT
            w += wall * cfg.wall_follow_gain * w_max
        w = float(np.clip(w + self._side * bias, -w_max, w_max))
        if cfg.failsafe and self._needs_failsafe(scan, front_m, v, w):
            self._mode = "failsafe"
            v, w = 0.0, self._side * math.radians(cfg.failsafe_turn_deg_s)
        else:
            self._mode = "drive"
        self.info = {
            "mode": self._mode,
            "heading_deg_s": math.degrees(w),
            "turn_side": _SIDE_NAMES[self._side],
            "regions_m": regions,
            "bias": bias,
        }
        return Command(v, w)

    def label(self, obs: Observation) -> Command:
        """The expert's decision for a state it did not drive into (labelling another
        driver's steps, DAgger): `act` with the fail-safe disengaged first, so the label is
        the stop-and-turn only where the fail-safe would fire now, not where an earlier
        firing still holds it (it holds until the front is clear by `failsafe_free_m`)."""
        self._mode = "drive"
        return self.act(obs)

    # ----------------------------------------------------------------- helpers
    def _read_scan(self, obs: Observation) -> np.ndarray:
        return read_scan(obs, self.angles_rad, "VFFNavigator")

    @staticmethod
    def _freer_side(pot: np.ndarray) -> int:
        """Away from the side holding the lowest potential. Lowest potentials within
        `_TIE_M` (a wall met head-on shows the same one to both sides) are a tie, decided by
        the larger total potential, then left."""
        n = pot.size
        left, right = pot[n // 2 + n % 2 :], pot[: n // 2]
        if abs(left.min() - right.min()) >= _TIE_M:
            return _LEFT if left.min() > right.min() else _RIGHT
        return _LEFT if left.sum() >= right.sum() else _RIGHT

    def _needs_failsafe(self, scan, front_m, v, w) -> bool:
        """Enter (or stay in) the fail-safe; on entry choose and keep the turn side."""
        cfg = self.config
        pts = scan[:, None] * self._dirs + (self.laser_x_m, 0.0)
        if self._mode == "failsafe":
            return front_m < cfg.failsafe_free_m or self._blocked(pts, v, w, 2 * cfg.margin_m)
        if front_m >= cfg.failsafe_front_m and not self._blocked(pts, v, w, cfg.margin_m):
            return False
        self._side = self._spin_side(scan, pts)
        return True

    def _spin_side(self, scan: np.ndarray, pts: np.ndarray) -> int:
        """The on-the-spot turn direction: towards the smaller turn (up to 90°) after which the
        robot could drive `failsafe_free_m` straight on, through a sweep that touches nothing.
        When both are equal (or impossible), away from the nearest scan point, unless that
        sweep touches something first. The whole scan counts, so what has just left the
        cameras' field is not turned into."""
        cfg = self.config
        rate = math.radians(cfg.failsafe_turn_deg_s)
        sweep_s, turn = {}, {}
        for s in (_LEFT, _RIGHT):
            sweep_s[s] = self._contact_s(pts, 0.0, s * rate, math.pi / rate, cfg.margin_m)
            turn[s] = next(
                (
                    a
                    for a in _SPIN_STEPS_RAD
                    if a < sweep_s[s] * rate and self._free_after(pts, s * a)
                ),
                math.inf,
            )
        if turn[_LEFT] != turn[_RIGHT]:
            return _LEFT if turn[_LEFT] < turn[_RIGHT] else _RIGHT
        dist = np.hypot(pts[:, 0], pts[:, 1])
        a = self.angles_rad
        side = _LEFT if dist[a > 0].min() >= dist[a < 0].min() else _RIGHT
        if sweep_s[side] < min(sweep_s[-side], math.pi / 2 / rate):  # its sweep hits first
            side = -side
        return side

    def _free_after(self, pts: np.ndarray, turn_rad: float) -> bool:
        """After turning `turn_rad` on the spot, `failsafe_free_m` straight ahead is clear
        with twice the margin."""
        cfg = self.config
        c, s = math.cos(turn_rad), math.sin(turn_rad)
        turned = pts @ np.array([[c, -s], [s, c]])  # the points in the turned robot's frame
        horizon_s = cfg.failsafe_free_m / cfg.speed_m_s
        return self._contact_s(turned, cfg.speed_m_s, 0.0, horizon_s, 2 * cfg.margin_m) == math.inf

    def _blocked(self, pts: np.ndarray, v: float, w: float, margin_m: float) -> bool:
        """The commanded arc touches a scan point within `stop_horizon_s`, or every arc from
        hard right to hard left does before it has turned `escape_turn_deg`."""
        cfg = self.config
        if self._contact_s(pts, v, w, cfg.stop_horizon_s, margin_m) < math.inf:
            return True
        w_max = math.radians(cfg.yaw_rate_limit_deg_s)
        horizon_s = math.radians(cfg.escape_turn_deg) / w_max
        return all(
            self._contact_s(pts, v, f * w_max, horizon_s, margin_m) < math.inf
            for f in (0.0, -0.5, 0.5, -1.0, 1.0)
        )

    def _contact_s(
        self, pts: np.ndarray, v: float, w: float, horizon_s: float, margin_m: float
    ) -> float:
        """First time, moving at (v, w) for `horizon_s`, that one of `pts` ((n, 2) in the axle
        frame, m) comes closer to the outline than `margin_m`, or than half its present gap if
        it is already inside the margin (so the robot may move away from what it is near);
        inf when none does."""
        reach = abs(v) * horizon_s + self._body_radius_m + margin_m
        pts = pts[np.hypot(pts[:, 0], pts[:, 1]) < reach]  # only these can be reached
        dt = min(0.1, math.radians(3) / abs(w)) if w else 0.1  # ≤ 2 cm and ≤ 3° per sample
        t = np.arange(0.0, horizon_s + dt / 2, dt)
        yaw = w * t
        if abs(w) > 1e-9:
            x, y = v / w * np.sin(yaw), v / w * (1 - np.cos(yaw))
        else:
            x, y = v * t, np.zeros_like(t)
        dx, dy = pts[None, :, 0] - x[:, None], pts[None, :, 1] - y[:, None]
        c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        lx, ly = c * dx + s * dy, c * dy - s * dx
        gap = np.full(lx.shape, np.inf)
        for x0, x1, hw in self.body_m:  # distance to each box, 0 inside
            out_x = np.maximum(np.maximum(x0 - lx, lx - x1), 0.0)
            gap = np.minimum(gap, np.hypot(out_x, np.maximum(np.abs(ly) - hw, 0.0)))
        first = np.flatnonzero((gap < np.minimum(margin_m, gap[0] / 2)).any(axis=1))
        return float(t[first[0]]) if first.size else math.inf
