"""Aerial robot: labels agree with geometry, manoeuvres stop short of solids."""

from __future__ import annotations

import math

import numpy as np
import pytest
from tests.conftest import hand_world

from visavoid.robot import MANOEUVRES, Manoeuvre
from visavoid.robot.specs import AerialConfig
from visavoid.sim.aerial_robot import AerialSimRobot
from visavoid.sim.worlds.base import Obstacle, ObstacleClass

C = ObstacleClass


def _open_world(obstacles, start=(2.0, 10.0, 0.0)):
    return hand_world(obstacles, size_m=(30.0, 20.0), walls=False, outdoor=True, starts=[start])


def test_labels_agree_with_the_projected_geometry():
    pole = Obstacle("cylinder", (8.0, 10.0, 4.0), (0.15, 4.0), C.POLE, "round")
    house = Obstacle("box", (14.0, 4.0, 3.0), (2.0, 2.0, 3.0), C.BUILDING, "solid")
    cfg = AerialConfig()
    robot = AerialSimRobot(_open_world([pole, house]), cfg, seed=0, start=0)
    labels = robot.observe().truth.labels["front"]
    robot.close()
    f = cfg.camera.focal_px
    cx, cy = cfg.camera.width_px / 2, cfg.camera.height_px / 2
    rows, cols = np.nonzero(labels == C.POLE)
    # pole 6 m ahead on the optical axis: centred, 2 * f * r / d pixels wide
    assert cols.mean() == pytest.approx(cx - 0.5, abs=0.7)
    assert cols.max() - cols.min() + 1 == pytest.approx(2 * f * 0.15 / 6.0, abs=1.5)
    # its foot meets the ground 1.5 m below the camera: row cy + f * 1.5 / 6
    assert rows.max() == pytest.approx(cy + f * 1.5 / 6.0, abs=1.5)
    # the house's centre, 12 m ahead and 6 m right at camera height, projects onto its label
    u, v = cx + f * 6.0 / 12.0, cy + f * (1.5 - 3.0) / 12.0
    assert labels[int(v), int(u)] == C.BUILDING
    assert labels[-1, 5] == C.NONE and labels[0, 5] == C.NONE  # ground and sky
    assert set(np.unique(labels)) == {C.NONE, C.POLE, C.BUILDING}


def test_manoeuvre_stops_short_of_a_wall_and_up_clears_it():
    wall = Obstacle("box", (5.25, 10.0, 1.0), (0.25, 1.0, 1.0), C.FENCE, "solid")
    cfg = AerialConfig()
    robot = AerialSimRobot(_open_world([wall]), cfg, seed=0, start=0)
    assert robot.apply(Manoeuvre("forward")) == Manoeuvre("forward")
    obs = robot.observe()
    x = obs.truth.pose[0]
    assert obs.truth.collision
    assert 5.0 - cfg.radius_m - cfg.check_step_m - 1e-9 <= x <= 5.0 - cfg.radius_m
    assert obs.truth.clearance_m >= 0

    robot.reset(start=0)
    robot.apply(Manoeuvre("up"))
    obs = robot.observe()
    assert not obs.truth.collision
    np.testing.assert_allclose(obs.truth.pose[:2], [7.0, 10.0], atol=1e-9)
    assert obs.truth.altitude_m == pytest.approx(cfg.start_altitude_m + 3.0)

    robot.reset(start=0)
    robot.apply(Manoeuvre("diagonal-left"))
    obs = robot.observe()
    assert not obs.truth.collision
    np.testing.assert_allclose(obs.truth.pose[:2], [8.0, 13.5], atol=1e-9)
    assert obs.t_s == pytest.approx(math.hypot(6, 3.5) / cfg.speed_m_s)
    robot.close()


def test_manoeuvres_turn_with_the_heading():
    robot = AerialSimRobot(
        _open_world([], start=(10.0, 10.0, math.pi / 2)), AerialConfig(), seed=0, start=0
    )
    robot.apply(Manoeuvre("diagonal-right"))
    np.testing.assert_allclose(robot.observe().truth.pose[:2], [13.5, 16.0], atol=1e-9)
    robot.close()


def test_manoeuvre_names_are_checked():
    with pytest.raises(KeyError, match="Did you mean: `up`"):
        Manoeuvre("upp")
    assert [Manoeuvre(n).index for n in MANOEUVRES] == [0, 1, 2, 3]
    with pytest.raises(ValueError, match="must start above the ground"):
        AerialConfig(start_altitude_m=0.2)
