"""Ground-robot contract: shapes, determinism, command tracking, collisions, laser accuracy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from tests.conftest import hand_world

from visavoid.robot import Command, Robot
from visavoid.robot.fumebot_keys import motion_command
from visavoid.robot.specs import FumeBotConfig, PioneerConfig
from visavoid.sim.sim_robot import SimRobot, make_sim_robot
from visavoid.sim.worlds import make_world, registry
from visavoid.sim.worlds.base import Obstacle, ObstacleClass

GROUND_WORLDS = [n for n, e in registry().items() if e.kind != "outdoor"]


def _tilt_deg(robot: SimRobot) -> float:
    q = robot.sim.data.qpos[3:7]
    return math.degrees(2 * math.asin(min(1.0, math.hypot(q[1], q[2]))))


@pytest.mark.parametrize("robot_name", ["pioneer", "fumebot"])
@pytest.mark.parametrize("world_name", GROUND_WORLDS)
def test_observation_contract_and_determinism(world_name, robot_name):
    world = make_world(world_name, 0)

    def run():
        robot = make_sim_robot(world, robot_name, seed=5)
        assert isinstance(robot, Robot)
        trace = []
        for k in range(6):
            robot.apply(Command(0.15, 0.2 * math.sin(k)))
            obs = robot.observe()
            trace.append((obs.truth.pose.copy(), {c: im.copy() for c, im in obs.images.items()}))
        robot.close()
        return robot.config, obs, trace

    cfg, obs, trace = run()
    for cam in cfg.cameras:
        im = obs.images[cam.name]
        assert im.shape == (cam.height_px, cam.width_px, 3) and im.dtype == np.uint8
        assert im.std() > 5, "the camera sees texture, not a blank frame"
    scan = obs.truth.scan_m
    assert scan.dtype == np.float32 and np.isfinite(scan).all() and (scan > 0).all()
    if cfg.laser is not None:
        assert obs.laser_m.shape == (cfg.laser.n_rays,)
    else:
        assert obs.laser_m is None
    assert obs.gyro_rad_s.shape == (3,) and np.isfinite(obs.gyro_rad_s).all()
    assert math.isfinite(obs.odometry.v_m_s) and math.isfinite(obs.odometry.w_rad_s)
    assert obs.t_s == pytest.approx(0.6)
    _, _, again = run()
    for (p1, i1), (p2, i2) in zip(trace, again, strict=True):
        np.testing.assert_array_equal(p1, p2)
        for cam in i1:
            np.testing.assert_array_equal(i1[cam], i2[cam])


SCHEDULE_DEG = [(0.2, 0.0), (0.2, 15.0), (0.2, -15.0), (0.0, 30.0), (0.3, -45.0), (0.2, 0.0)]


@pytest.mark.parametrize(
    "config", [PioneerConfig(cameras=()), FumeBotConfig(cameras=())], ids=["pioneer", "fumebot"]
)
def test_executed_speed_and_yaw_rate_follow_the_command(config):
    world = hand_world(size_m=(30.0, 30.0), starts=[(15.0, 15.0, 0.0)])
    robot = SimRobot(world, config, seed=0, start=0)
    for v, w_deg in SCHEDULE_DEG:
        executed = robot.apply(Command(v, math.radians(w_deg)))
        poses, peak_yaw = [], 0.0
        for _ in range(25):
            robot.apply(executed)
            obs = robot.observe()
            poses.append(obs.truth.pose.copy())
            peak_yaw = max(peak_yaw, abs(float(obs.gyro_rad_s[2])))
            assert _tilt_deg(robot) < 2.0, "no tipping when starting or switching commands"
        # no spinning: the yaw rate never overshoots the command by much
        assert peak_yaw <= abs(executed.w_rad_s) * 1.25 + math.radians(3)
        p = np.array(poses[10:])
        seconds = (len(p) - 1) * config.control_period_s
        yaw_rate = np.unwrap(p[:, 2])[-1] - np.unwrap(p[:, 2])[0]
        yaw_rate /= seconds
        arc = np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1).sum() / seconds
        if abs(executed.v_m_s) > 0:
            assert arc == pytest.approx(abs(executed.v_m_s), rel=0.05)
        if abs(executed.w_rad_s) > 0:
            assert yaw_rate == pytest.approx(executed.w_rad_s, rel=0.05)
        else:
            assert abs(yaw_rate) < math.radians(0.5)
    robot.close()


def test_commands_are_limited_and_the_limits_reported():
    cfg = PioneerConfig(cameras=())
    robot = SimRobot(hand_world(), cfg, seed=0, start=0)
    executed = robot.apply(Command(5.0, 0.0))
    assert executed.v_m_s == pytest.approx(cfg.speed_max_m_s)
    executed = robot.apply(Command(0.0, -10.0))
    assert executed.w_rad_s == pytest.approx(-math.radians(cfg.yaw_rate_max_deg_s))
    with pytest.raises(TypeError, match="takes a Command"):
        robot.apply("forward")
    robot.close()


def test_fumebot_curves_scale_both_wheels_at_the_stepper_limit():
    cfg = FumeBotConfig(cameras=())
    robot = SimRobot(hand_world(), cfg, seed=0, start=0)
    asked = motion_command("W+A", cfg)
    executed = robot.apply(asked)
    # the outer wheel is held at 41 rpm; the turn radius (v / w) is kept
    outer = (executed.v_m_s + executed.w_rad_s * cfg.half_axle_m) / cfg.wheel_radius_m
    assert outer == pytest.approx(2 * math.pi * 41 / 60)
    assert executed.v_m_s / executed.w_rad_s == pytest.approx(cfg.turn_radius_m)
    assert motion_command("S+D", cfg).v_m_s < 0 and motion_command("S+D", cfg).w_rad_s < 0
    robot.close()


@pytest.mark.parametrize("robot_name", ["pioneer", "fumebot"])
def test_driving_into_a_wall_is_a_collision(robot_name):
    world = hand_world(size_m=(4.0, 4.0), starts=[(2.0, 2.0, 0.0)])
    robot = make_sim_robot(world, robot_name, seed=0, start=0)
    hits = []
    for _ in range(90):
        robot.apply(Command(0.3, 0.0))
        hits.append(robot.observe().truth.collision)
    robot.close()
    first = hits.index(True)
    # the wall is 2 m ahead: 6.7 s at 0.3 m/s, less the 0.2-0.25 m of robot ahead of its axle
    assert 55 <= first <= 66 and all(hits[first:]), first
    assert not any(hits[:first])


@pytest.mark.parametrize("dist_m", [1.0, 2.37, 5.5])
def test_laser_sees_a_box_where_it_was_placed(dist_m):
    cfg = PioneerConfig(cameras=())
    lx = cfg.laser.pos_m[0]
    box = Obstacle(
        "box",
        (3.0 + lx + dist_m + 0.25, 5.0, 0.5),
        (0.25, 0.6, 0.5),
        ObstacleClass.FURNITURE,
        "solid",
    )
    robot = SimRobot(
        hand_world([box], size_m=(14.0, 10.0), starts=[(3.0, 5.0, 0.0)]), cfg, seed=0, start=0
    )
    scan = robot.observe().laser_m
    centre = cfg.laser.n_rays // 2
    assert scan[centre] == pytest.approx(dist_m, abs=0.02)
    # a beam passing 1.5 m left of the box's centre misses it and meets the room's wall
    side = np.argmin(np.abs(cfg.laser.angles_rad - math.atan2(1.5, dist_m)))
    assert scan[side] > dist_m + 0.5
    robot.close()


def test_config_validation_names_the_problem():
    with pytest.raises(ValueError, match="'speed_max_m_s' parameter of PioneerConfig"):
        PioneerConfig(speed_max_m_s=0.0)
    with pytest.raises(ValueError, match="wheels must sit outside the chassis"):
        PioneerConfig(half_axle_m=0.1)
    with pytest.raises(ValueError, match="'turn_speed_deg_s' parameter of FumeBotConfig"):
        FumeBotConfig(turn_speed_deg_s=120.0)
    with pytest.raises(ValueError, match="start index 99 is out of range"):
        SimRobot(hand_world(), PioneerConfig(cameras=()), start=99)


def test_observe_without_rendering_skips_the_cameras_only():
    robot = make_sim_robot(make_world("office", 0), "pioneer", seed=0, start=0)
    robot.apply(Command(0.2, 0.1))
    quick = robot.observe(render=False)
    full = robot.observe()
    assert quick.images == {} and set(full.images) == {"left", "right"}
    np.testing.assert_array_equal(quick.laser_m, full.laser_m)
    np.testing.assert_array_equal(quick.truth.pose, full.truth.pose)
    assert robot.observe(render=False) is full  # a full observation serves both
    robot.close()
