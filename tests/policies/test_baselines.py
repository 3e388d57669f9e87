"""The trivial baselines beside every headline (issue 29): `standstill` never moves, `spin`
turns on the spot, `forward` drives straight at the robot's cruise speed (FumeBot's W)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from visavoid.errors import ConfigError, UnknownOptionError
from visavoid.evaluation.trials import TrialSpec, run_trial
from visavoid.policies import make_policy, policy_config, policy_tasks
from visavoid.robot.fumebot_keys import motion_command
from visavoid.robot.specs import FumeBotConfig, PioneerConfig
from visavoid.tasks.course import frame_keys

SECONDS = 2.0


@pytest.fixture(scope="module")
def trials():
    """Each baseline drives the Pioneer in the corridor for 2 s from the same start."""
    return {
        name: run_trial(TrialSpec(policy=name, world="corridor", duration_s=SECONDS))
        for name in ("standstill", "spin", "forward")
    }


def _turned_rad(path: np.ndarray) -> float:
    return float(np.unwrap(path[:, 2])[-1] - path[0, 2])


def test_standstill_never_moves(trials):
    r = trials["standstill"]
    assert not r.collided and r.steps == round(SECONDS / 0.1)
    assert r.distance_m < 1e-3
    assert abs(_turned_rad(r.path)) < math.radians(0.5)
    assert r.modes == {"stand": 1.0}


def test_spin_turns_on_the_spot_at_the_pioneers_spin_rate(trials):
    r = trials["spin"]
    assert not r.collided
    assert r.distance_m < 0.05  # the axle centre stays put
    # 15 °/s, left, less the wheels' spin-up in the first steps
    assert math.radians(15.0) * SECONDS * 0.8 < _turned_rad(r.path) < math.radians(15.0) * SECONDS
    assert r.modes == {"spin": 1.0}


def test_forward_goes_straight_at_the_cruise_speed(trials):
    r = trials["forward"]
    assert not r.collided
    assert 0.2 * SECONDS * 0.85 < r.distance_m <= 0.2 * SECONDS + 1e-3
    assert abs(_turned_rad(r.path)) < math.radians(1.0)
    end = r.path[-1, :2] - r.path[0, :2]  # along the start heading, not beside it
    heading = np.array([math.cos(r.path[0, 2]), math.sin(r.path[0, 2])])
    assert np.dot(end, heading) == pytest.approx(r.distance_m, rel=0.01)


@pytest.mark.parametrize("speed", [0.2, 0.3])
def test_forward_on_fumebot_is_pressing_w(speed):
    robot = FumeBotConfig(motion_speed_m_s=speed)
    decision = make_policy("forward", robot).decide(None)
    assert decision.action == motion_command("W", robot)
    assert decision.action.v_m_s == speed
    key, rejected, stopped = frame_keys(decision.as_info())
    assert (key, rejected, stopped) == (1, False, False)  # KEYS.index("W"): a key press
    assert "course" in policy_tasks("forward")  # the course tests' "always W"


def test_spin_and_standstill_on_fumebot_are_its_a_key_and_a_stop():
    robot = FumeBotConfig()
    spin = make_policy("spin", robot).decide(None)
    assert spin.action == motion_command("A", robot)
    right = make_policy("spin", robot, side="right").decide(None)
    assert right.action == motion_command("D", robot)
    stand = make_policy("standstill", robot).decide(None)
    assert frame_keys(stand.as_info()) == (-1, False, True)  # a stop, not a rejection


def test_spin_options_set_its_rate_and_side():
    w = make_policy("spin", PioneerConfig(), turn_deg_s=30, side="right").act(None).w_rad_s
    assert w == pytest.approx(-math.radians(30))
    assert make_policy("forward", PioneerConfig(), speed_m_s=0.35).act(None).v_m_s == 0.35


def test_bad_options_fail_in_the_config_template():
    with pytest.raises(ConfigError, match=r"The spin policy's side must be one of 'left' or "):
        make_policy("spin", PioneerConfig(), side="up")
    with pytest.raises(ConfigError, match=r"The forward policy's speed_m_s must be > 0\. Got 0"):
        make_policy("forward", PioneerConfig(), speed_m_s=0)
    with pytest.raises(UnknownOptionError, match=r"standstill policy has no option `v_m_s`\. It "):
        make_policy("standstill", PioneerConfig(), v_m_s=0.1)
    assert policy_config("spin", options={"turn_deg_s": "20"}).turn_deg_s == 20.0  # CLI text
