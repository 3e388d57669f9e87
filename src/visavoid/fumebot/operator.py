"""A scripted FumeBot operator: drives a course to its goal with the keys W+A, W and W+D.

The FumeBot paper's training data came from a person pressing three key combinations while
watching the video. This operator stands in for that person in the simulator: it knows the
course (it is an expert: it reads the world's geometry and the robot's true pose), plans
once per episode a cost-to-goal field over a grid of the floor (Dijkstra, costlier near
obstacles), and at each frame looks `lookahead_m` ahead along the field's descent and
presses the key that turns towards that point. Reaction lag (frames between seeing and
pressing) and slips (a random key held for a few frames) make it drive like a human.

>>> from visavoid.sim.worlds import make_world
>>> world = make_world("gate", seed=0, variant="standing")
>>> op = CourseOperator(world)
>>> op.reset(seed=0)
>>> op.key_for_pose(*world.starts[0]) in KEYS
True
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy import ndimage

from visavoid._validation import check_range
from visavoid.core.step import ReportingPolicy
from visavoid.errors import ConfigError
from visavoid.robot.fumebot_keys import KEYS, motion_command
from visavoid.robot.interfaces import Command, Observation
from visavoid.robot.specs import FumeBotConfig
from visavoid.sim.worlds.base import World


def clearance_grid(world: World, cell_m: float, max_height_m: float = 1.0) -> np.ndarray:
    """(ny, nx) distance from each cell centre of `world.bounds_m` to the nearest wall or
    obstacle footprint, m (0 inside one); obstacles starting above `max_height_m` ignored.

    Footprints are rasterised at `cell_m` and measured with a Euclidean distance transform,
    so distances are exact to about half a cell.
    """
    x0, y0, x1, y1 = world.bounds_m
    nx, ny = math.ceil((x1 - x0) / cell_m), math.ceil((y1 - y0) / cell_m)
    occupied = np.zeros((ny, nx), np.uint8)

    def px(points: np.ndarray) -> np.ndarray:
        return np.round((np.asarray(points) - (x0, y0)) / cell_m - 0.5).astype(np.int32)

    for ob in world.obstacles:
        if ob.z_range_m[0] <= max_height_m:
            cv2.fillPoly(occupied, [px(ob.footprint())], 1)
    for wall in world.walls:
        a, b = px([wall.start_m]), px([wall.end_m])
        cv2.line(occupied, tuple(int(v) for v in a[0]), tuple(int(v) for v in b[0]), 1, 1)
    occupied[[0, -1], :] = 1  # the map's border counts as a wall
    occupied[:, [0, -1]] = 1
    return ndimage.distance_transform_edt(occupied == 0) * cell_m


def cost_to_goal(cost: np.ndarray, goal: tuple[int, int]) -> np.ndarray:
    """Dijkstra from `goal` (row, col) over an 8-connected grid of per-cell `cost`
    (np.inf = impassable): (ny, nx) cost of the cheapest path from each cell, in cells. A
    step between neighbours costs its length (1 or sqrt 2) times the mean of their two
    costs. Runs as SciPy's compiled Dijkstra on the grid's graph (the same distances, bit
    for bit, as a heap over the cells in Python, 40-60 times faster).

    >>> cost_to_goal(np.array([[1.0, 1.0, np.inf, 1.0]]), (0, 0)).tolist()
    [[0.0, 1.0, inf, inf]]
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    ny, nx = cost.shape
    index = np.arange(ny * nx).reshape(ny, nx)
    passable = np.isfinite(cost)
    rows, cols, weights = [], [], []
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if not (dr or dc):
                continue
            r0, r1, c0, c1 = max(0, -dr), ny - max(0, dr), max(0, -dc), nx - max(0, dc)
            a = (slice(r0, r1), slice(c0, c1))
            b = (slice(r0 + dr, r1 + dr), slice(c0 + dc, c1 + dc))
            both = passable[a] & passable[b]
            rows.append(index[a][both])
            cols.append(index[b][both])
            weights.append(math.hypot(dr, dc) * 0.5 * (cost[a][both] + cost[b][both]))
    graph = coo_matrix(
        (np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
        shape=(ny * nx, ny * nx),
    ).tocsr()
    return dijkstra(graph, directed=True, indices=int(index[goal])).reshape(ny, nx)


@dataclass
class CourseOperator(ReportingPolicy):
    """Drives a FumeBot course to `world.goal_m` with the three keys of `KEYS`.

    Args:
        world: the course (it must have a `goal_m`).
        config: the robot (its half width sets how close the plan may pass obstacles).
        lag_frames: reaction lag, frames between the pose the operator judges and the key
            being pressed (a person at 20 fps reacts in 4-6 frames).
        slip_rate: chance per frame of a slip: a random key held for 1-`slip_frames` frames.
        slip_frames: longest slip, frames.
        cell_m: grid cell of the plan, m.
        margin_m: the plan keeps the robot's side this far from obstacles where it can, m.
        soft_m: within this distance of an obstacle (beyond the margin) a path costs more, m.
        lookahead_m: how far along the plan the operator aims, m.
        deadband_deg: heading errors smaller than this are driven straight (W), degrees.
        release_deg: a turn, once started, continues until the error is below this,
            degrees (None: half the deadband). Equal to the deadband, the key is a function
            of the pose alone; below it, of the pose and the key before (hysteresis).
        goal_radius_m: the course is done within this distance of its goal, m.
        smooth_aim: aim at the bilinear blend of the aim points of the four plan cells
            around the robot, weighted by its position between their centres, instead of
            the aim of the cell it stands in: the aim then moves continuously with the
            robot, where the cell's aim jumps as the robot crosses a cell edge (a bearing
            change the camera cannot see, which sets off a third of the key switches).

    Attributes:
        key: the key pressed last (after lag and slips), one of `KEYS`.
        info: {"key", "planned_key", "heading_error_deg", "slip", "goal_m"}.
    """

    world: World
    config: FumeBotConfig = field(default_factory=FumeBotConfig)
    lag_frames: int = 0
    slip_rate: float = 0.0
    slip_frames: int = 5
    cell_m: float = 0.04
    margin_m: float = 0.05
    soft_m: float = 0.35
    lookahead_m: float = 0.5
    deadband_deg: float = 12.0
    release_deg: float | None = None
    goal_radius_m: float = 0.4
    smooth_aim: bool = False

    name = "course-operator"
    expert = True  # it reads the world's geometry and the true pose

    def __post_init__(self) -> None:
        if self.world.goal_m is None:
            raise ConfigError(
                f"World {self.world.name!r} has no goal; the course operator drives FumeBot "
                f"courses (`visavoid worlds --kind course`)."
            )
        check_range("CourseOperator", "lag_frames", self.lag_frames, 0, 100)
        check_range("CourseOperator", "slip_rate", self.slip_rate, 0.0, 1.0)
        check_range("CourseOperator", "slip_frames", self.slip_frames, 1, 100)
        check_range("CourseOperator", "cell_m", self.cell_m, 0.005, 0.5)
        check_range("CourseOperator", "lookahead_m", self.lookahead_m, self.cell_m, 5.0)
        check_range("CourseOperator", "deadband_deg", self.deadband_deg, 0.0, 90.0)
        if self.release_deg is None:
            self.release_deg = self.deadband_deg / 2
        check_range("CourseOperator", "release_deg", self.release_deg, 0.0, self.deadband_deg)
        half_width = self.config.half_axle_m + self.config.wheel_half_width_m
        self._clear = clearance_grid(self.world, self.cell_m)
        hard = half_width + self.margin_m
        excess = np.clip((hard + self.soft_m - self._clear) / self.soft_m, 0.0, None)
        cost = 1.0 + 8.0 * excess**2
        cost[self._clear < hard] *= 20.0  # squeezing past is possible, but costly
        cost[self._clear < half_width * 0.5] = np.inf
        self._dist = cost_to_goal(cost, self._cell(*self.world.goal_m))
        self._cell_aims: dict[tuple[int, int], tuple[float, float]] = {}
        self._length: np.ndarray | None = None
        self.info: dict = {}
        self.reset(seed=0)

    def reset(self, seed: int | None = None) -> None:
        """Forget the turn in progress, the lag queue and slips; reseed the slips."""
        self._rng = np.random.default_rng(seed)
        self._turning = 0
        self._queue: deque[str] = deque()
        self._slip_key, self._slip_left = "W", 0
        self.key = "W"

    def _cell(self, x: float, y: float) -> tuple[int, int]:
        x0, y0, *_ = self.world.bounds_m
        ny, nx = self._clear.shape
        c = min(max(int((x - x0) / self.cell_m), 0), nx - 1)
        r = min(max(int((y - y0) / self.cell_m), 0), ny - 1)
        return r, c

    def _blend(self, x: float, y: float) -> tuple[int, int, float, float]:
        """(r0, c0, fu, fv): the plan cell whose centre is the lower corner of the four
        centres around (x, y), and the position's fractions between them (bilinear weights)."""
        x0, y0, *_ = self.world.bounds_m
        ny, nx = self._clear.shape
        # position in cell-centre coordinates: cell (r, c) has its centre at (c, r)
        u = min(max((x - x0) / self.cell_m - 0.5, 0.0), nx - 1.0)
        v = min(max((y - y0) / self.cell_m - 0.5, 0.0), ny - 1.0)
        c0, r0 = min(int(u), nx - 2), min(int(v), ny - 2)
        return r0, c0, u - c0, v - r0

    def path_length_m(self, x: float, y: float) -> float:
        """Length of the shortest path from (x, y) to the goal that keeps the robot's half
        width clear of obstacles, m (the course's progress measure; the plan's own field
        weighs clearance and is not a length). Computed on first use, then cached; inf
        where the goal cannot be reached. Interpolated between the centres of the four
        cells around (x, y), so that it falls smoothly as the robot drives (a centimetre a
        frame), not by whole cells."""
        if self._length is None:
            half_width = self.config.half_axle_m + self.config.wheel_half_width_m
            unit = np.where(self._clear < half_width, np.inf, 1.0)
            self._length = cost_to_goal(unit, self._cell(*self.world.goal_m)) * self.cell_m
        length = self._length
        r0, c0, fu, fv = self._blend(x, y)
        corners = length[r0 : r0 + 2, c0 : c0 + 2]
        if not np.isfinite(corners).all():  # beside an obstacle: the cell's own value
            return float(length[self._cell(x, y)])
        top = corners[0, 0] * (1 - fu) + corners[0, 1] * fu
        bottom = corners[1, 0] * (1 - fu) + corners[1, 1] * fu
        return float(top * (1 - fv) + bottom * fv)

    def done(self, x: float, y: float) -> bool:
        """True within `goal_radius_m` of the goal."""
        gx, gy = self.world.goal_m
        return math.hypot(gx - x, gy - y) < self.goal_radius_m

    def aim(self, x: float, y: float) -> tuple[float, float]:
        """The point `lookahead_m` ahead of (x, y) along the plan's steepest descent, m
        (with `smooth_aim`, blended over the four cells around (x, y))."""
        if not self.smooth_aim:
            return self._cell_aim(*self._cell(x, y))
        r0, c0, fu, fv = self._blend(x, y)
        ax = ay = 0.0
        for dr, dc, weight in (
            (0, 0, (1 - fu) * (1 - fv)),
            (0, 1, fu * (1 - fv)),
            (1, 0, (1 - fu) * fv),
            (1, 1, fu * fv),
        ):
            cx, cy = self._cell_aim(r0 + dr, c0 + dc)
            ax, ay = ax + weight * cx, ay + weight * cy
        return ax, ay

    def _cell_aim(self, r: int, c: int) -> tuple[float, float]:
        """The aim of plan cell (r, c): the centre of the cell `lookahead_m` down the plan
        (the goal itself once the descent reaches the goal's cell); cached."""
        start = (r, c)
        if start in self._cell_aims:
            return self._cell_aims[start]
        ny, nx = self._dist.shape
        for _ in range(max(1, round(self.lookahead_m / self.cell_m))):
            best = (self._dist[r, c], r, c)
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    rr, cc = r + dr, c + dc
                    if 0 <= rr < ny and 0 <= cc < nx and self._dist[rr, cc] < best[0]:
                        best = (self._dist[rr, cc], rr, cc)
            if (best[1], best[2]) == (r, c):
                break
            r, c = best[1], best[2]
        x0, y0, *_ = self.world.bounds_m
        if (r, c) == self._cell(*self.world.goal_m):
            point = tuple(map(float, self.world.goal_m))
        else:
            point = (x0 + (c + 0.5) * self.cell_m, y0 + (r + 0.5) * self.cell_m)
        self._cell_aims[start] = point
        return point

    def key_for_pose(self, x: float, y: float, yaw: float) -> str:
        """The key the plan asks for at pose (x, y, yaw), before lag and slips."""
        ax, ay = self.aim(x, y)
        err = math.remainder(math.atan2(ay - y, ax - x) - yaw, math.tau)
        band = math.radians(self.deadband_deg)
        if self._turning and err * self._turning < math.radians(self.release_deg):
            self._turning = 0
        if not self._turning and abs(err) > band:
            self._turning = 1 if err > 0 else -1
        self.info["heading_error_deg"] = math.degrees(err)
        return {1: "W+A", 0: "W", -1: "W+D"}[self._turning]

    def press(self, pose: np.ndarray) -> str:
        """The key pressed this frame for true pose `pose` ([x, y, yaw]), with lag and slips."""
        planned = self.key_for_pose(*map(float, pose))
        self._queue.append(planned)
        key = self._queue.popleft() if len(self._queue) > self.lag_frames else self.key
        if self._slip_left == 0 and self.slip_rate and self._rng.random() < self.slip_rate:
            self._slip_key = KEYS[int(self._rng.integers(len(KEYS)))]
            self._slip_left = int(self._rng.integers(1, self.slip_frames + 1))
        slip = self._slip_left > 0
        if slip:
            key, self._slip_left = self._slip_key, self._slip_left - 1
        self.key = key
        self.info.update(key=key, planned_key=planned, slip=slip, goal_m=self.world.goal_m)
        return key

    def _act(self, obs: Observation) -> Command:
        """The velocity command of `press(obs.truth.pose)` (`decide`: with the key, the
        planned key and the aim in `info`)."""
        if obs.truth is None:
            raise ValueError(
                "The course operator needs the simulator's true pose (obs.truth); it drives "
                "simulated courses only."
            )
        return motion_command(self.press(obs.truth.pose), self.config)


# `KEYS` (the CNN's three keys) lives in `visavoid.robot.fumebot_keys`; it is also kept as
# `visavoid.fumebot.operator.KEYS` for older code (models, policies, cli/train_cnn.py)
__all__ = ["KEYS", "CourseOperator", "clearance_grid", "cost_to_goal"]
