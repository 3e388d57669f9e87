"""FumeBot's pan/tilt camera mount and thermal camera in the simulator."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from visavoid.robot.interfaces import Command
from visavoid.robot.specs import FumeBotConfig, PanTiltConfig, robot_config
from visavoid.robot.telemetry import SensorSource
from visavoid.sim.sim_robot import SimRobot
from visavoid.sim.thermal import AMBIENT_C, SKY_C, geom_temperatures
from visavoid.sim.worlds import make_world
from visavoid.sim.worlds.base import Obstacle, ObstacleClass
from visavoid.sim.worlds.custom import custom_world


def _room(temperature_c=None, outdoor=False):
    """A 6 m room with one cylinder 1.5 m ahead of the start (3, 3) facing +x."""
    ob = Obstacle("cylinder", (4.5, 3.0, 0.3), (0.2, 0.3), ObstacleClass.OBSTACLE, "round",
                  temperature_c=temperature_c)  # fmt: skip
    return custom_world([ob], size_m=(6.0, 6.0), walls=not outdoor, outdoor=outdoor,
                        starts=[(3.0, 3.0, 0.0)])  # fmt: skip


def test_the_mount_slews_at_the_servo_rate_and_stops_at_its_limits():
    world = make_world("gate", seed=0)
    with SimRobot(world, FumeBotConfig(), seed=0, start=0) as robot:
        assert robot.camera_angles_deg == (0.0, 0.0)
        assert robot.point_camera(170.0, -80.0) == (90.0, -30.0)  # clipped to the mount
        robot.apply(Command(0.0, 0.0))
        pan, tilt = robot.camera_angles_deg
        step = 600.0 * robot.config.control_period_s  # SG90: 60° per 0.1 s
        assert 0.5 * step < pan <= step + 1.0 and -step - 1.0 <= tilt < 0
        for _ in range(5):
            robot.apply(Command(0.0, 0.0))
        pan, tilt = robot.camera_angles_deg
        assert abs(pan - 90.0) < 0.5 and abs(tilt + 30.0) < 0.5
        with pytest.raises(ValueError, match="finite"):
            robot.point_camera(math.nan, 0.0)
        robot.reset(start=0)
        assert robot.camera_angles_deg == (0.0, 0.0)


def test_panning_turns_the_view_and_leaves_the_drive_alone():
    world = _room()
    config = FumeBotConfig()

    def column_of_obstacle(robot):
        labels = robot.sim.render("front", 120, 160, labels=True)[1]
        cols = np.nonzero((labels == ObstacleClass.OBSTACLE).any(axis=0))[0]
        return cols.mean() if len(cols) else None

    with SimRobot(world, config, seed=0, start=0) as robot:
        ahead = column_of_obstacle(robot)
        assert ahead is not None and abs(ahead - 80) < 10  # straight ahead: the centre
        robot.point_camera(20.0, 0.0)  # pan left: the obstacle slides to the right
        for _ in range(3):
            robot.apply(Command(0.0, 0.0))
        assert column_of_obstacle(robot) > ahead + 25
        robot.point_camera(-60.0, 0.0)  # far right: out of view
        for _ in range(3):
            robot.apply(Command(0.0, 0.0))
        assert column_of_obstacle(robot) is None

    def drive(pan_deg):
        with SimRobot(world, config, seed=0, start=(3.0, 3.0, math.pi)) as robot:
            robot.point_camera(pan_deg, 10.0)
            for _ in range(20):
                robot.apply(Command(0.2, 0.3))
            return robot.observe().truth.pose

    assert np.abs(drive(0.0) - drive(80.0)).max() < 2e-3  # the mount does not steer


def test_a_robot_without_a_mount_or_thermal_camera_says_so():
    world = make_world("office", seed=0)
    with SimRobot(world, robot_config("pioneer"), seed=0) as robot:
        assert robot.camera_angles_deg is None
        with pytest.raises(ValueError, match="no pan/tilt mount"):
            robot.point_camera(10.0, 0.0)
        with pytest.raises(ValueError, match="no thermal camera"):
            robot.thermal_image()
    with pytest.raises(ValueError, match="pan_range_deg"):
        PanTiltConfig(pan_range_deg=(10.0, 90.0))


def test_the_thermal_camera_sees_a_warm_object_and_the_room():
    with SimRobot(_room(temperature_c=36.0), FumeBotConfig(), seed=3, start=0) as robot:
        t = robot.thermal_image()
        again = SimRobot(_room(temperature_c=36.0), FumeBotConfig(), seed=3, start=0)
        assert np.array_equal(t, again.thermal_image())  # seeded noise
        again.close()
        assert t.shape == (120, 160) and t.dtype == np.float32
        labels = robot.sim.render("thermal", 120, 160, labels=True)[1]
        on = labels == ObstacleClass.OBSTACLE
        assert on.sum() > 200
        inner = on & np.roll(on, 3, 0) & np.roll(on, -3, 0) & np.roll(on, 3, 1) & np.roll(on, -3, 1)
        assert abs(np.median(t[inner]) - 36.0) < 0.3
        walls = labels == ObstacleClass.WALL
        assert abs(np.median(t[walls]) - AMBIENT_C) < 0.3
        assert t[on].mean() > t[~on].mean() + 10


def test_temperature_sources_warm_what_is_near_them_and_the_sky_is_cold():
    world = _room()
    with SimRobot(world, FumeBotConfig(), seed=0, start=0) as robot:
        near = geom_temperatures(
            robot.sim, sources=[SensorSource("temperature_c", 4.5, 3.2, 20.0, 0.5)]
        )
        plain = geom_temperatures(robot.sim)
        ob = next(i for i in range(robot.sim.model.ngeom) if robot.sim.model.geom(i).name == "ob0")
        assert plain[ob] == pytest.approx(AMBIENT_C)
        assert near[ob] == pytest.approx(AMBIENT_C + 20.0 * math.exp(-0.04 / 0.5), abs=0.01)
        walls = [
            i
            for i in range(robot.sim.model.ngeom)
            if robot.sim.model.geom(i).name.startswith("wall")
        ]
        # the nearest wall (x = 6 m) is 1.5 m from the source at its nearest point
        assert max(near[walls]) == pytest.approx(AMBIENT_C + 20.0 * math.exp(-2.25 / 0.5), abs=0.01)
    outdoor = _room(outdoor=True)
    cfg = replace(FumeBotConfig(), thermal=replace(FumeBotConfig().thermal, noise_c=0.0))
    with SimRobot(outdoor, cfg, seed=0, start=0) as robot:
        robot.point_camera(0.0, 45.0)  # look up
        for _ in range(3):
            robot.apply(Command(0.0, 0.0))
        t = robot.thermal_image()
        assert t[:10].mean() < SKY_C + 1.0  # the top rows see the sky
