"""The ray memory: obstacle points seen along the rays, carried by the robot's motion."""

from __future__ import annotations

import math

import numpy as np
import pytest

from visavoid.fumebot.ray_memory import RayMemory
from visavoid.fumebot.samples import RAY_COUNT, RAY_MAX_M, RAY_ORIGIN_M, ray_bearings_rad


def _one_ray(i, metres):
    r = np.ones(RAY_COUNT)
    r[i] = metres / RAY_MAX_M
    return r


def test_a_point_seen_ahead_left_is_beside_the_robot_after_driving_past_it():
    m = RayMemory(hold_s=5.0)
    m.add(_one_ray(0, 0.6))  # 0.6 m along the leftmost ray (28 deg left of ahead)
    b = ray_bearings_rad()[0]
    seen = np.array(RAY_ORIGIN_M) + 0.6 * np.array([math.cos(b), math.sin(b)])
    np.testing.assert_allclose(m.points, [seen])
    for _ in range(20):  # 0.5 m straight on at 0.25 m/s, 20 steps of 0.1 s
        m.move(0.25, 0.0, 0.1)
    np.testing.assert_allclose(m.points, [seen - (0.5, 0.0)], atol=1e-9)
    left, right = m.clearance(np.array([[0.2, 0.3], [0.2, -0.3]]))
    assert left < 0.05 and right > 0.5  # now beside the robot, on its left


def test_an_arc_keeps_its_centre_of_turning_where_it_was():
    """Driving an arc of radius r about the point (0, r), that point stays put in the robot's
    frame whatever the angle; and a turn on the spot rotates points the other way."""
    m = RayMemory(hold_s=60.0)
    v, w = 0.25, 0.25 / 0.332
    m.place([[0.0, 0.332], [1.0, 0.0]])
    for _ in range(13):
        m.move(v, w, 0.05)
    np.testing.assert_allclose(m.points[0], [0.0, 0.332], atol=1e-9)
    assert np.hypot(*(m.points[1] - (0, 0.332))) == pytest.approx(np.hypot(1.0, 0.332))
    m.reset()
    m.place([[1.0, 0.0]])
    m.move(0.0, math.pi / 2, 1.0)  # a quarter turn left: what was ahead is now on the right
    np.testing.assert_allclose(m.points, [[0.0, -1.0]], atol=1e-9)


def test_points_are_forgotten_when_old_or_far_and_only_hits_are_kept():
    m = RayMemory(hold_s=1.0, radius_m=1.0)
    m.add(np.ones(RAY_COUNT))  # nothing within range: nothing to remember
    assert len(m.points) == 0 and np.isinf(m.clearance(np.zeros((2, 2)))).all()
    m.add(_one_ray(7, 0.5))
    m.move(0.0, 0.0, 0.6)
    m.add(_one_ray(7, 0.5))
    assert len(m.points) == 2
    m.move(0.0, 0.0, 0.6)  # the first is 1.2 s old now
    assert len(m.points) == 1 and m.ages_s[0] == pytest.approx(0.6)
    m.move(-1.0, 0.0, 0.35)  # backing 0.35 m: it is 0.17 + 0.5 + 0.35 m off, past 1 m
    assert len(m.points) == 0
    m.add(_one_ray(7, 0.5))
    m.reset()
    assert len(m.points) == 0


def test_bad_settings_and_ranges_are_refused():
    with pytest.raises(ValueError, match="hold_s must be > 0"):
        RayMemory(hold_s=0)
    with pytest.raises(ValueError, match="hit_below"):
        RayMemory(hit_below=1.5)
    with pytest.raises(ValueError, match=f"Expected {RAY_COUNT} ray ranges"):
        RayMemory().add(np.ones(4))


def test_time_to_contact_matches_driving_the_arc_step_by_step():
    """For points around the robot and FumeBot's three arcs, the time to contact is the first
    step at which `move` carries a point into the footprint (inf when none comes within the
    horizon), and a point inside the footprint already is left out."""
    from visavoid.robot.fumebot_keys import motion_command

    half_l, half_w, step = 0.22, 0.2, 0.05
    rng = np.random.default_rng(3)
    points = rng.uniform([-0.6, -0.6], [0.8, 0.6], size=(40, 2))
    points = points[(np.abs(points[:, 0]) > half_l) | (np.abs(points[:, 1]) > half_w)]
    found = {"finite": 0, "inf": 0}
    for key in ("W+A", "W", "W+D"):
        cmd = motion_command(key)
        for p in points:
            m = RayMemory(hold_s=60.0)
            m.place([p])
            got = m.time_to_contact(
                cmd.v_m_s, cmd.w_rad_s, half_length_m=half_l, half_width_m=half_w, horizon_s=1.5
            )
            walk = RayMemory(hold_s=60.0)
            walk.place([p])
            want = math.inf
            for k in range(1, 31):
                walk.move(cmd.v_m_s, cmd.w_rad_s, step)
                q = walk.points[0]
                if abs(q[0]) <= half_l and abs(q[1]) <= half_w:
                    want = k * step
                    break
            assert got == pytest.approx(want), (key, p)
            found["finite" if want < math.inf else "inf"] += 1
    assert found["finite"] > 5 and found["inf"] > 5  # both outcomes were exercised
    m = RayMemory(hold_s=60.0)
    m.place([[0.1, 0.0], [0.5, 0.0]])  # one inside the body, one 0.5 m ahead
    assert m.time_to_contact(0.25, 0.0, half_length_m=0.2, half_width_m=0.2, horizon_s=2.0) == (
        pytest.approx(1.2)
    )
    with pytest.raises(ValueError, match="horizon_s > 0"):
        m.time_to_contact(0.25, 0.0, half_length_m=0.2, half_width_m=0.2, horizon_s=0.0)
