"""The FumeBot course tests: starts, the field-of-view judgement of collisions, trials."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from tests.conftest import hand_world

from visavoid.evaluation.course_trials import (
    COURSE_TESTS,
    CourseTrialResult,
    CourseTrialSpec,
    course_test,
    in_view,
    out_of_view_s,
    outcome_shares,
    run_course_trial,
    save_course_paths,
    save_course_summary,
    start_pose,
    summarize_courses,
)
from visavoid.robot.specs import FumeBotConfig
from visavoid.sim.worlds import make_world
from visavoid.sim.worlds.base import Obstacle, ObstacleClass
from visavoid.tasks.course import _hit_points


def test_every_paper_test_is_there_and_names_are_checked():
    names = [t.name for t in COURSE_TESTS]
    for name in (
        "corridor-a",
        "corridor-b",
        "corridor-c",
        "cylinders",
        "cylinders-colours",
        "cylinders-boxes",
        "gate",
        "gate-lying",
        "hallway-end",
        "hallway-middle",
        "wall45",
        "wall90",
        "blue-wall",
        "gate-0.6m",
        "gate-1.2m",
    ):
        assert name in names
    with pytest.raises(KeyError, match="gate"):
        course_test("gates")


def test_start_kinds_face_a_wall_or_stand_before_the_gate():
    rng = np.random.default_rng(0)
    corridor = make_world("corridor-obstacles", 1000, variant="b")
    for kind, deg in (("wall45", 45), ("wall90", 90)):
        x, y, yaw = start_pose(corridor, kind, rng)
        assert abs(abs(math.degrees(yaw)) - deg) <= 5
        assert corridor.is_free(x, y, 0.3)
    gate = make_world("gate", 1000, variant="standing")
    line_x = np.median([ob.pos_m[0] for ob in gate.obstacles])
    for kind, d in (("gate0.6", 0.6), ("gate1.2", 1.2)):
        x, y, yaw = start_pose(gate, kind, rng)
        assert line_x - x == pytest.approx(d)
        assert abs(yaw) < math.radians(25)
    with pytest.raises(ValueError, match="Start kind"):
        start_pose(gate, "sideways", rng)


def test_a_collision_with_what_left_the_view_is_told_from_one_in_view():
    cam = FumeBotConfig().cameras[0]
    box = Obstacle("box", (2.0, 2.4, 0.2), (0.2, 0.2, 0.2), ObstacleClass.OBSTACLE, "solid")
    world = hand_world([box], size_m=(6.0, 6.0), starts=[(2.0, 2.0, 0.0)])
    beside = np.array([2.0, 2.0, 0.0])  # the box is on the robot's left, out of the camera's view
    facing = np.array([2.0, 2.0, math.pi / 2])  # turned to it
    points = _hit_points(world, beside)
    assert points[:, 1].min() == pytest.approx(2.2)  # the box, not a wall
    assert not in_view(points, beside, cam)
    assert in_view(points, facing, cam)


@pytest.mark.slow
def test_the_expert_completes_a_course_and_a_blind_policy_does_not(tmp_path):
    runs = [
        CourseTrialSpec("course-operator", "gate", world_seed=1000, seconds=30),
        CourseTrialSpec(
            "constant",
            "wall90",
            world_seed=1000,
            seconds=30,
            policy_options={"v_m_s": 0.25},
            label="straight",
        ),
    ]
    expert, straight = (run_course_trial(s) for s in runs)
    assert expert.completed and not expert.collided
    assert expert.keys.min() >= 0 and expert.switch_rate_hz > 0
    assert straight.collided and not straight.completed
    assert not straight.unseen_collision  # it drove into the wall it was facing
    assert straight.rejected_share == 1.0  # a policy without keys
    assert straight.time_s < 10
    table = summarize_courses([expert, straight])
    assert table["course-operator"]["gate"]["completed"] == 1.0
    assert table["straight"]["all"]["collisions"] == 1
    png = save_course_paths(tmp_path / "gate.png", [expert])
    assert png.stat().st_size > 10_000
    shares = {p: outcome_shares(table[p]["all"]) for p in table}
    assert shares["course-operator"]["completed"] == 1.0
    assert shares["straight"] == {
        "completed": 0.0,
        "hit in view": 1.0,
        "hit out of view": 0.0,
        "time ran out": 0.0,
    }
    assert save_course_summary(tmp_path / "pilots.png", table).stat().st_size > 5_000


def test_outcome_shares_add_up_and_tell_the_collisions_apart():
    row = {"trials": 20, "completed": 0.35, "collisions": 11, "unseen_collisions": 4}
    shares = outcome_shares(row)
    assert shares == {
        "completed": 0.35,
        "hit in view": 0.35,
        "hit out of view": 0.2,
        "time ran out": 0.1,
    }
    assert sum(shares.values()) == pytest.approx(1.0)


def test_out_of_view_time_is_when_the_obstacle_crossed_the_edge_of_the_view():
    cam = FumeBotConfig().cameras[0]
    fps, v = 20.0, 0.25
    # the robot drives along x past a point 0.3 m to its left
    poses = np.array([[v * k / fps, 0.0, 0.0] for k in range(61)])
    point = np.array([[1.0, 0.3]])
    half = math.radians(cam.hfov_deg) / 2
    # the point leaves the view where its bearing from the camera passes half the FOV
    x_edge = 1.0 - cam.pos_m[0] - (0.3 - cam.pos_m[1]) / math.tan(half)
    last_in_view = math.floor(x_edge / (v / fps))
    expected = (60 - last_in_view) / fps
    assert out_of_view_s(point, poses, cam, fps) == pytest.approx(expected)
    assert expected > 1.0  # a wide robot passes what left its view a second later
    assert out_of_view_s(point, poses[:5], cam, fps) == 0.0  # still in view
    assert out_of_view_s(np.array([[-1.0, 0.0]]), poses, cam, fps) == 3.0  # never in view


def _trial(label: str, unseen_for: float | None) -> CourseTrialResult:
    """A finished trial: completed, or (unseen_for not None) hit something out of view."""
    return CourseTrialResult(
        spec=CourseTrialSpec("cnn", "gate", label=label),
        completed=unseen_for is None,
        collided=unseen_for is not None,
        unseen_collision=unseen_for is not None,
        time_s=5.0,
        distance_m=1.0,
        switch_rate_hz=0.5,
        rejected_share=0.0,
        step_ms=1.0,
        path=np.zeros((3, 3)),
        keys=np.zeros(2, np.int8),
        unseen_for_s=unseen_for,
    )


def test_summary_gives_the_median_time_out_of_view_of_unseen_hits():
    result = functools.partial(_trial, "p")
    table = summarize_courses([result(0.5), result(None), result(2.0), result(1.5)])
    assert table["p"]["all"]["unseen_collisions"] == 3
    assert table["p"]["all"]["unseen_for_median_s"] == 1.5
    assert summarize_courses([result(None)])["p"]["all"]["unseen_for_median_s"] is None
    assert result(1.25).summary()["unseen_for_s"] == 1.25


def test_pilots_figure_adds_the_out_of_view_times_when_given_the_trials(tmp_path):
    results = [_trial("a", 1.8), _trial("a", None), _trial("b", 0.4), _trial("b", 0.9)]
    table = summarize_courses(results)

    def png_width(path):
        return int.from_bytes(path.read_bytes()[16:20], "big")

    two = save_course_summary(tmp_path / "two.png", table)
    three = save_course_summary(tmp_path / "three.png", table, results)
    assert png_width(three) > png_width(two)  # the third panel
    none_unseen = [_trial("a", None)]
    plain = save_course_summary(tmp_path / "plain.png", summarize_courses(none_unseen), none_unseen)
    assert png_width(plain) == png_width(two)  # nothing to draw: two panels
