"""The `flow-balance` baseline: it turns away from the camera with the larger flow, removes
the robot's own turn with the gyro, stops and turns at a large flow, and checks its config."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from visavoid.errors import ConfigError, UnknownOptionError
from visavoid.flow.balance import (
    FlowBalanceConfig,
    FlowBalancePolicy,
    balance_rate_rad_s,
    side_flow_px,
)
from visavoid.policies import is_learned, make_policy, policy_tasks
from visavoid.robot.interfaces import Observation
from visavoid.robot.specs import PioneerConfig

H, W = 96, 128  # the Pioneer's cameras


def _texture(seed: int, width: int = W + 40) -> np.ndarray:
    """(H, width) uint8 blurred noise: texture LK and DIS track to a fraction of a pixel."""
    noise = np.random.default_rng(seed).integers(0, 256, (H, width)).astype(np.float32)
    blurred = cv2.GaussianBlur(noise, (0, 0), 2.0)
    return cv2.normalize(blurred, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


TEXTURES = {"left": _texture(1), "right": _texture(2)}


def _frame(shift_px: dict[str, int], gyro_z: float = 0.0) -> Observation:
    """Both cameras' images, each camera's texture moved right by its `shift_px`."""
    images = {cam: TEXTURES[cam][:, 20 - s : 20 - s + W] for cam, s in shift_px.items()}
    return Observation(0.0, images, gyro_rad_s=np.array([0.0, 0.0, gyro_z], np.float32))


def _decide(policy, left_px: int, right_px: int):
    """The decision on a second frame whose left/right texture moved by these pixels."""
    assert policy.decide(_frame({"left": 0, "right": 0})).mode == "start"
    return policy.decide(_frame({"left": left_px, "right": right_px}))


def test_the_balance_law_turns_away_from_the_larger_flow():
    assert balance_rate_rad_s(2.0, 1.0, 1.0) < 0 < balance_rate_rad_s(1.0, 2.0, 1.0)
    assert balance_rate_rad_s(1.5, 1.5, 1.0) == 0.0
    assert balance_rate_rad_s(4.0, 0.0, 0.5) == pytest.approx(-0.5, rel=1e-3)  # bounded by gain
    field = np.zeros((12, 64, 2), np.float32)
    field[:, :32] = (3.0, 4.0)  # the left camera's half: 5 px
    field[:, 32:, 1] = 1.0
    assert side_flow_px(field) == pytest.approx((5.0, 1.0))


@pytest.mark.parametrize("backend", ["dis", "lk"])
def test_more_flow_on_one_side_turns_the_robot_away_from_it(backend):
    policy = FlowBalancePolicy(PioneerConfig(), backend=backend, stop_flow_px=None)
    left = _decide(policy, 4, 1)
    assert left.mode == "balance"
    assert left.info["left_px"] > 2 * left.info["right_px"]
    assert left.action.w_rad_s < -0.3 * math.radians(policy.config.gain_deg_s)  # to the right
    assert left.action.v_m_s == policy.config.speed_m_s
    policy.reset()
    right = _decide(policy, 1, 4)
    assert right.action.w_rad_s > 0.3 * math.radians(policy.config.gain_deg_s)  # to the left
    policy.reset()
    assert abs(_decide(policy, 2, 2).action.w_rad_s) < 0.1 * abs(right.action.w_rad_s)


def _rotated(image: np.ndarray, policy, camera: str, yaw_rad: float) -> np.ndarray:
    """`image` as `camera` sees it after the robot turned on the spot by `yaw_rad`."""
    kr, kr_inv = policy.flow._homography[camera]
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    turn = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    return cv2.warpPerspective(image, kr @ turn @ kr_inv, (W, H), borderMode=cv2.BORDER_REFLECT)


def test_the_gyro_removes_the_robots_own_turn():
    """A pure turn moves both images; with the gyro's yaw rate the policy sees no flow."""
    policy = FlowBalancePolicy(PioneerConfig(), stop_flow_px=None)
    yaw_rate = math.radians(15.0)  # 1.5° in a 0.1 s step: some 2.8 px across the image
    still = {cam: TEXTURES[cam][:, 20 : 20 + W] for cam in TEXTURES}
    turned = {cam: _rotated(still[cam], policy, cam, yaw_rate * 0.1) for cam in still}
    sides = {}
    for gyro in (0.0, yaw_rate):
        policy.reset()
        policy.decide(Observation(0.0, still, gyro_rad_s=np.float32([0, 0, gyro])))
        info = policy.decide(Observation(0.1, turned, gyro_rad_s=np.float32([0, 0, gyro]))).info
        sides[gyro] = (info["left_px"], info["right_px"])
    assert min(sides[0.0]) > 2.0  # the turn's flow, on both sides
    assert max(sides[yaw_rate]) < 0.3 * min(sides[0.0])  # derotated: little is left


def test_a_large_flow_stops_and_turns_away_then_restarts_the_flow():
    policy = FlowBalancePolicy(PioneerConfig(), stop_flow_px=2.0)
    first = _decide(policy, 6, 3)
    assert first.mode == "turn"
    assert (first.action.v_m_s, first.action.w_rad_s) == (0.0, -math.radians(15.0))  # right
    modes = [policy.decide(_frame({"left": 0, "right": 0})).mode for _ in range(policy.turn_steps)]
    assert modes == ["turn"] * (policy.turn_steps - 1) + ["start"]  # 45° at 15 °/s, then flow
    policy.reset()
    assert _decide(policy, 3, 6).action.w_rad_s > 0  # the other way round


def test_it_is_registered_as_a_ground_baseline():
    assert policy_tasks("flow-balance") == ("ground",) and not is_learned("flow-balance")
    policy = make_policy("flow-balance", PioneerConfig(), gain_deg_s="20", backend="lk")
    assert policy.config.gain_deg_s == 20.0 and policy.flow.config.backend == "lk"
    assert policy.flow.config.grid_cols == 64 and policy.flow.config.grid_rows == 24  # NNOA's


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"gain_deg_s": -1}, r"The flow-balance policy's gain_deg_s must be ≥ 0\. Got -1\."),
        ({"stop_flow_px": 0}, r"The flow-balance policy's stop_flow_px must be > 0\. Got 0\."),
        ({"speed_m_s": 3}, r"The flow-balance policy's speed_m_s must be ≤ 2\. Got 3\."),
        ({"backend": "farneback"}, r"The flow-balance policy's backend must be one of 'lk' or"),
    ],
)
def test_bad_values_are_refused_in_the_config_template(options, message):
    with pytest.raises(ConfigError, match=message):
        FlowBalanceConfig(**options)
    with pytest.raises(ConfigError, match=message):
        make_policy("flow-balance", PioneerConfig(), **options)


def test_an_unknown_option_names_the_closest():
    with pytest.raises(UnknownOptionError, match=r"Did you mean: `gain_deg_s`\?"):
        make_policy("flow-balance", PioneerConfig(), gain_deg=20)
