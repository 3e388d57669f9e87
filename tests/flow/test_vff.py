"""The paper's VFF navigator: eqs. 1-3 on hand-made scans, the anti-trap bias, wall following,
the stop-and-turn fail-safe, config errors and one closed-loop run in the office."""

from __future__ import annotations

import math

import numpy as np
import pytest

from visavoid.flow.vff import (
    PIONEER_BODY_M,
    WALL_FOLLOW_STRENGTHS,
    VFFConfig,
    VFFNavigator,
    potential_m,
)
from visavoid.robot.interfaces import Observation
from visavoid.robot.specs import PioneerConfig

ANGLES = PioneerConfig().laser.angles_rad  # 181 beams, 1° apart, right to left
LIMIT = math.radians(15)
FREE = 8.0


def nav(**overrides) -> VFFNavigator:
    return VFFNavigator.for_robot(PioneerConfig(), **overrides)


def obs(scan) -> Observation:
    return Observation(0.0, {}, laser_m=np.asarray(scan, np.float32))


def beam(deg: float) -> int:
    return round(deg) + 90


def walls(front=None, left=None, right=None) -> np.ndarray:
    """Ranges from the laser to straight walls `front` m ahead and `left`/`right` m aside."""
    c, s = np.cos(ANGLES), np.sin(ANGLES)
    r = np.full(ANGLES.shape, FREE)
    with np.errstate(divide="ignore"):
        for dist, proj in ((front, c), (left, s), (right, -s)):
            if dist is not None:
                r = np.where(proj > 1e-9, np.minimum(r, dist / proj), r)
    return np.minimum(r, FREE)


def test_eq1_elliptical_potential():
    theta = math.radians(30)
    expected = 2.0 * math.sqrt(math.cos(theta) ** 2 / 1.5**2 + math.sin(theta) ** 2)
    assert potential_m(2.0, theta, 1.5) == pytest.approx(expected)
    assert potential_m(2.0, 0.0, 1.5) == pytest.approx(2.0 / 1.5)  # stretched ahead
    assert potential_m(2.0, math.pi / 2, 1.5) == pytest.approx(2.0)  # plain range aside


def test_eq2_heading_by_hand():
    scan = np.full(181, FREE)
    scan[beam(40)], scan[beam(-20)] = 1.0, 1.2
    n = nav()
    cmd = n.act(obs(scan))
    # 11 regions over ±60°: 40° falls in region 9, -20° in region 3 (centres 43.6° and -21.8°)
    edges = np.linspace(-60, 60, 12)
    k, v, d, m = 2.0, 0.2, 1.5, 1.5
    expected = 0.0
    for i, r in ((9, 1.0), (3, 1.2)):
        theta = math.radians((edges[i] + edges[i + 1]) / 2)
        vff = r * math.sqrt(math.cos(theta) ** 2 / m**2 + math.sin(theta) ** 2)
        assert vff < d
        expected -= k * v * (1 - vff / d) * math.sin(theta)  # left obstacles turn right
    assert cmd.w_rad_s == pytest.approx(expected)
    assert cmd.v_m_s == 0.2
    assert n.info["mode"] == "drive" and n.info["bias"] == 0.0 and n.info["turn_side"] is None
    want = np.full(11, FREE)
    want[9], want[3] = 1.0, 1.2
    np.testing.assert_allclose(n.info["regions_m"], want, rtol=1e-6)
    assert n.info["heading_deg_s"] == pytest.approx(math.degrees(expected))


def test_turns_away_from_obstacles_and_goes_straight_in_free_space():
    left = np.full(181, FREE)
    left[beam(25) : beam(45)] = 1.0
    assert nav().act(obs(left)).w_rad_s < 0  # ahead-left: turn right
    assert nav().act(obs(left[::-1])).w_rad_s > 0  # ahead-right: turn left
    free = nav()
    cmd = free.act(obs(np.full(181, FREE)))
    assert cmd.v_m_s == 0.2 and cmd.w_rad_s == pytest.approx(0.0, abs=1e-12)
    assert free.info["mode"] == "drive"


def test_obstacles_out_of_range_or_outside_the_field_are_ignored():
    scan = np.full(181, FREE)
    scan[beam(50)] = 1.9  # potential beyond d = 1.5 m
    scan[beam(75)] = 0.6  # outside the cameras' ±60°
    assert nav(failsafe=False).act(obs(scan)).w_rad_s == 0.0


def test_corner_bias_turns_away_from_the_closer_wall():
    n = nav(failsafe=False)
    cmd = n.act(obs(walls(front=1.2, left=0.8)))
    assert n.info["bias"] == pytest.approx(0.3 / 1.2**2, rel=1e-3)  # eq. 3, frontal range
    assert cmd.w_rad_s < 0 and n.info["turn_side"] == "right"


def test_symmetric_corner_keeps_its_side_until_the_front_clears():
    n = nav(failsafe=False)
    sides = []
    for step in range(8):  # the closer side wall alternates every step
        a, b = (0.92, 0.88) if step % 2 == 0 else (0.88, 0.92)
        cmd = n.act(obs(walls(front=1.2 - 0.02 * step, left=a, right=b)))
        assert n.info["bias"] > 0 and cmd.w_rad_s > 0
        sides.append(n.info["turn_side"])
    assert sides == ["left"] * 8
    fresh = nav(failsafe=False)
    fresh.act(obs(walls(front=1.2, left=0.88, right=0.92)))
    assert fresh.info["turn_side"] == "right"  # deciding afresh would have flipped
    n.act(obs(np.full(181, FREE)))  # front clear: the side is forgotten
    assert n.info["turn_side"] is None and n.info["bias"] == 0.0
    n.act(obs(walls(front=1.2, left=0.88, right=0.92)))
    assert n.info["turn_side"] == "right"


def test_blocked_front_stops_and_turns_until_free():
    n = nav()
    cmd = n.act(obs(walls(front=0.4, right=0.7)))  # the right is closer: turn left
    assert n.info["mode"] == "failsafe" and n.info["turn_side"] == "left"
    assert cmd.v_m_s == 0.0 and cmd.w_rad_s == pytest.approx(LIMIT)
    assert n.info["heading_deg_s"] == pytest.approx(15.0)
    for front in (0.4, 0.6, 0.8):  # mirrored, and the front still within failsafe_free_m
        cmd = n.act(obs(walls(front=front, left=0.7)))
        assert n.info["mode"] == "failsafe" and cmd.v_m_s == 0.0
        assert cmd.w_rad_s == pytest.approx(LIMIT)
    cmd = n.act(obs(np.full(181, FREE)))
    assert n.info["mode"] == "drive" and cmd.v_m_s == 0.2
    off = nav(failsafe=False)
    for front in (0.4, 0.3, 0.2):
        assert off.act(obs(walls(front=front, right=0.7))).v_m_s == 0.2
        assert off.info["mode"] == "drive"


def test_label_judges_the_state_afresh_where_act_holds_the_failsafe():
    held, fresh = nav(), nav()
    for n in (held, fresh):
        n.act(obs(walls(front=0.4, right=0.7)))  # the fail-safe fires
    assert held.act(obs(walls(front=0.9))).v_m_s == 0.0  # held until the front is 1 m away
    cmd = fresh.label(obs(walls(front=0.9)))  # this state alone does not fire it
    assert fresh.info["mode"] == "drive" and cmd.v_m_s == 0.2
    assert cmd.w_rad_s == pytest.approx(LIMIT)  # the kept side (left) and the bias
    cmd = fresh.label(obs(walls(front=0.4, right=0.7)))
    assert fresh.info["mode"] == "failsafe" and cmd.v_m_s == 0.0


def test_failsafe_when_it_cannot_turn_away_in_time():
    # 0.9 m from the axle: beyond failsafe_front_m, but a 90° turn on the 0.76 m radius needs
    # about 1.1 m with the wheels and margin
    n = nav()
    n.act(obs(walls(front=0.7)))
    assert n.info["mode"] == "failsafe"
    n = nav()
    n.act(obs(walls(front=1.2)))
    assert n.info["mode"] == "drive" and n.info["bias"] > 0


def test_failsafe_turns_the_other_way_when_its_sweep_is_blocked():
    scan = walls(front=0.45, right=1.0)
    n = nav()
    n.act(obs(scan))
    assert n.info["turn_side"] == "left"
    scan[beam(75)] = 0.2  # a post beside the front-left corner, in the way of a left turn
    n = nav()
    n.act(obs(scan))
    assert n.info["mode"] == "failsafe" and n.info["turn_side"] == "right"


def test_failsafe_turns_away_from_what_the_cameras_no_longer_see():
    for deg, side in ((85, "right"), (-85, "left")):
        scan = walls(front=0.45)
        scan[beam(deg) - 2 : beam(deg) + 3] = 0.4  # just passed, outside the ±60° field
        n = nav()
        n.act(obs(scan))
        assert n.info["mode"] == "failsafe" and n.info["turn_side"] == side


def test_heading_is_limited():
    scan = np.full(181, FREE)
    scan[beam(10) : beam(60) + 1] = 0.9  # a wall ahead-left
    n = nav(failsafe=False)
    assert n.act(obs(scan)).w_rad_s == pytest.approx(-LIMIT)
    assert abs(n.info["heading_deg_s"]) == pytest.approx(15.0)
    wide = nav(failsafe=False, yaw_rate_limit_deg_s=30.0)
    assert -math.radians(30) <= wide.act(obs(scan)).w_rad_s < -LIMIT


def test_wall_following_turns_towards_the_chosen_wall():
    assert len(WALL_FOLLOW_STRENGTHS) == 12
    assert list(WALL_FOLLOW_STRENGTHS) == sorted(WALL_FOLLOW_STRENGTHS)
    assert WALL_FOLLOW_STRENGTHS[0] > 0 and WALL_FOLLOW_STRENGTHS[-1] == 0.75
    free = np.full(181, FREE)
    for side, sign in (("left", 1), ("right", -1)):
        for g in WALL_FOLLOW_STRENGTHS:
            cmd = nav(wall_follow_gain=g, wall_side=side).act(obs(free))
            assert cmd.w_rad_s == pytest.approx(sign * g * LIMIT)
    # a left wall 1 m aside pushes back: the attraction is partly balanced
    near = nav(wall_follow_gain=0.5, wall_side="left").act(obs(walls(left=1.0)))
    plain = nav().act(obs(walls(left=1.0)))
    assert plain.w_rad_s < near.w_rad_s < 0.5 * LIMIT


def test_runs_are_deterministic():
    scans = [
        walls(front=f, left=0.9, right=0.9 + 0.01 * (-1) ** i)
        for i, f in enumerate((1.2, 1.0, 0.5, 0.45))
    ]
    a, b = nav(), nav()
    cmds = [a.act(obs(s)) for s in scans]
    assert cmds == [b.act(obs(s)) for s in scans]
    a.reset(seed=1)
    assert [a.act(obs(s)) for s in scans] == cmds


def test_reset_leaves_the_failsafe_and_forgets_the_side():
    post = np.full(181, FREE)
    post[beam(-2) : beam(2) + 1] = 0.8  # a post ahead: no reason to stop, but not free space
    n = nav()
    n.act(obs(walls(front=0.4, right=0.7)))
    n.act(obs(post))
    assert n.info["mode"] == "failsafe" and n.info["turn_side"] == "left"
    n.reset(seed=1)
    cmd = n.act(obs(post))
    assert n.info["mode"] == "drive" and cmd.v_m_s == 0.2
    n.reset(seed=1)
    n.act(obs(walls(front=1.2, left=0.8)))
    assert n.info["turn_side"] == "right"


def test_for_robot_uses_the_robots_laser_and_outline():
    n = nav()
    np.testing.assert_allclose(n.body_m, PIONEER_BODY_M)
    assert n.laser_x_m == pytest.approx(0.2) and n.angles_rad.shape == (181,)
    assert n.name == "vff" and n.expert is True
    assert n.config == VFFConfig()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"range_limit_m": 0.0}, r"'range_limit_m' parameter of VFFConfig .* \(0.0, inf\)"),
        ({"n_regions": 0}, r"'n_regions' parameter of VFFConfig must be an int"),
        ({"n_regions": 2.5}, r"'n_regions' parameter of VFFConfig must be an int"),
        ({"failsafe": 1}, r"'failsafe' parameter of VFFConfig must be a bool"),
        ({"wall_side": "up"}, r"'wall_side' .* must be 'left', 'right' or None\. Got 'up'"),
        ({"wall_follow_gain": 0.5}, r"None for `wall_side`; choose the wall to follow"),
        ({"wall_follow_gain": 1.5, "wall_side": "left"}, r"\[0.0, 1.0\]\. Got 1.5"),
        ({"failsafe_free_m": 0.3}, r"failsafe_free_m must not be below failsafe_front_m"),
    ],
)
def test_config_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        VFFConfig(**kwargs)


def test_navigator_errors():
    with pytest.raises(ValueError, match=r"fov_deg is 200\.0, but the laser only covers"):
        VFFNavigator(ANGLES, VFFConfig(fov_deg=200.0))
    with pytest.raises(ValueError, match="some region holds no laser beam"):
        VFFNavigator(ANGLES, VFFConfig(n_regions=200))
    with pytest.raises(TypeError, match=r"VFFConfig has no field\(s\) \['speed'\]"):
        nav(speed=0.3)
    with pytest.raises(ValueError, match="Scan has 10 beams, but VFFNavigator was made for 181"):
        nav().act(obs(np.ones(10)))
    with pytest.raises(ValueError, match="needs a laser scan"):
        nav().act(Observation(0.0, {}))


def test_office_closed_loop_without_collision():
    from visavoid.sim.sim_robot import make_sim_robot
    from visavoid.sim.worlds import make_world

    robot = make_sim_robot(make_world("office", 0), "pioneer", seed=0)
    n = VFFNavigator.for_robot(robot.config)
    n.reset(seed=0)
    o = robot.observe()
    dist = 0.0
    for _ in range(300):
        before = o.truth.pose[:2].copy()
        robot.apply(n.act(o))
        o = robot.observe()
        assert not o.truth.collision
        dist += float(np.linalg.norm(o.truth.pose[:2] - before))
    robot.close()
    assert dist > 3.0
