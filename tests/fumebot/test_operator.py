"""The scripted FumeBot operator: its clearance map, its plan, lag, slips, and that it
drives the courses to their goals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from tests.conftest import hand_world

from visavoid.fumebot.driving import fumebot_config
from visavoid.fumebot.operator import KEYS, CourseOperator, clearance_grid, cost_to_goal
from visavoid.robot.interfaces import Observation, Truth
from visavoid.sim.worlds import make_world
from visavoid.sim.worlds.base import Obstacle, ObstacleClass


def _box_world():
    box = Obstacle("box", (4.0, 2.0, 0.3), (0.5, 0.5, 0.3), ObstacleClass.OBSTACLE, "solid")
    world = hand_world([box], size_m=(8.0, 4.0), starts=[(1.0, 2.0, 0.0)])
    world.goal_m = (7.0, 2.0)
    return world


def test_clearance_grid_matches_the_exact_distance():
    world = _box_world()
    grid = clearance_grid(world, cell_m=0.04)
    x0, y0, *_ = world.bounds_m
    for x, y in [(2.0, 2.0), (4.0, 0.8), (6.5, 3.0), (1.0, 1.0)]:
        r, c = int((y - y0) / 0.04), int((x - x0) / 0.04)
        assert grid[r, c] == pytest.approx(world.clearance_m(x, y), abs=0.06)
    r, c = int((2.0 - y0) / 0.04), int((4.0 - x0) / 0.04)
    assert grid[r, c] == 0.0  # inside the box


def test_cost_to_goal_is_zero_at_the_goal_and_goes_around_walls():
    cost = np.ones((5, 7))
    cost[:4, 3] = np.inf  # a wall with a gap at the bottom row
    dist = cost_to_goal(cost, (0, 6))
    assert dist[0, 6] == 0
    assert np.isinf(dist[0, 3])
    # from (0, 0): down to the gap in row 4 (3 diagonal + 1 straight step) and up again
    assert dist[0, 0] == pytest.approx(2 * (3 * math.sqrt(2) + 1))  # 6 on a free grid


def test_the_plan_turns_away_from_an_obstacle_ahead():
    world = _box_world()
    op = CourseOperator(world, fumebot_config())
    aim = op.aim(2.8, 2.05)  # the box blocks the straight line to the goal
    assert abs(aim[1] - 2.0) > 0.1
    assert op.key_for_pose(2.8, 2.05, 0.0) in ("W+A", "W+D")
    op.reset()
    assert op.key_for_pose(6.0, 3.2, 0.0) == "W+D"  # past the box: back down to the goal


def test_lag_delays_the_key_by_that_many_frames():
    world = _box_world()
    plain = CourseOperator(world, fumebot_config())
    lagged = CourseOperator(world, fumebot_config(), lag_frames=3)
    poses = [
        np.array([1.0 + 0.1 * k, 2.0, math.radians(40) if 2 <= k < 6 else 0.0]) for k in range(12)
    ]
    a = [plain.press(p) for p in poses]
    b = [lagged.press(p) for p in poses]
    assert a != b
    assert b[3:] == a[:-3]


def test_slips_happen_at_about_their_rate():
    world = _box_world()
    op = CourseOperator(world, fumebot_config(), slip_rate=0.1, slip_frames=3)
    op.reset(seed=1)
    pose = np.array([1.0, 2.0, 0.0])
    slips = [op.press(pose) and op.info["slip"] for _ in range(2000)]
    # a slip starts in ~10 % of the frames not already slipping, lasting 2 frames on average
    assert 0.1 < np.mean(slips) < 0.25
    op.reset(seed=1)
    again = [op.press(pose) and op.info["slip"] for _ in range(2000)]
    assert again == slips  # seeded


def test_worlds_without_a_goal_and_observations_without_truth_are_refused():
    with pytest.raises(ValueError, match="no goal"):
        CourseOperator(make_world("office", 0))
    op = CourseOperator(_box_world())
    with pytest.raises(ValueError, match="true pose"):
        op.act(Observation(0.0, {}))
    cmd = op.act(Observation(0.0, {}, truth=Truth(pose=np.array([1.0, 2.0, 0.0]), collision=False)))
    assert cmd.v_m_s > 0 and op.key in KEYS


def test_the_smooth_aim_moves_with_the_robot_where_the_cell_aim_jumps():
    world = make_world("cylinder-course", seed=3, variant="plain")
    cell = CourseOperator(world, fumebot_config())
    smooth = CourseOperator(world, fumebot_config(), smooth_aim=True)
    x0, y0, *_ = world.bounds_m
    # at a cell centre the blend is that cell's own aim
    cx, cy = x0 + 40.5 * cell.cell_m, y0 + 30.5 * cell.cell_m
    assert smooth.aim(cx, cy) == pytest.approx(cell.aim(cx, cy))
    # walk 1 mm steps across a dozen cell edges from the first start
    sx, sy, yaw = world.starts[0]
    path = [(sx + d * math.cos(yaw), sy + d * math.sin(yaw)) for d in np.arange(0, 0.5, 0.001)]
    steps = {}
    for name, op in (("cell", cell), ("smooth", smooth)):
        aims = np.array([op.aim(x, y) for x, y in path])
        steps[name] = np.hypot(*np.diff(aims, axis=0).T)
    assert steps["cell"].max() >= cell.cell_m * 0.99  # jumps a whole cell at an edge
    assert np.count_nonzero(steps["cell"]) < len(path) / 10  # and stands still between
    assert steps["smooth"].max() < cell.cell_m / 4  # moves a little every step
    assert np.count_nonzero(steps["smooth"] > 1e-9) > len(path) / 2


@pytest.mark.slow
@pytest.mark.parametrize(
    "world,options",
    [
        ("gate", {"variant": "standing"}),
        ("corridor-obstacles", {"variant": "c"}),
        ("cylinder-course", {"variant": "plain"}),
        ("cylinder-course", {"variant": "plain", "smooth_aim": True}),
    ],
)
def test_the_operator_drives_the_course_to_its_goal(world, options):
    from visavoid.fumebot.driving import KeyEpisodeSpec, drive_episode

    options = dict(options)
    smooth = options.pop("smooth_aim", False)
    spec = KeyEpisodeSpec(world, options, world_seed=3, seed=3, lag_frames=5, smooth_aim=smooth)
    frames = drive_episode(spec)
    assert frames["outcome"] == "goal"
    assert not frames["collision"].any()
    counts = np.bincount(frames["key"], minlength=3)
    assert counts[1] > counts[0] and counts[1] > counts[2]  # mostly straight, as a person drives
