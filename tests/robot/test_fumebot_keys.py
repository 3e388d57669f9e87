"""FumeBot's key vocabulary: keys, motions, held keys -> command, the specs they read."""

from __future__ import annotations

import math
import re

import pytest

from visavoid.errors import ConfigError, UnknownNameError
from visavoid.robot.fumebot_keys import (
    FUMEBOT_MOTIONS,
    KEYS,
    fumebot_config,
    held_motion,
    keys_command,
    motion_command,
    motion_key,
)
from visavoid.robot.specs import FumeBotConfig, robot_config


def test_the_cnn_keys_are_three_forward_motions_in_the_paper_order():
    assert KEYS == ("W+A", "W", "W+D")
    assert all(FUMEBOT_MOTIONS[k][0] == 1 for k in KEYS)
    assert [FUMEBOT_MOTIONS[k][1] for k in KEYS] == [1, 0, -1]


def test_motions_use_the_speeds_of_the_spec():
    cfg = FumeBotConfig(motion_speed_m_s=0.2, turn_speed_deg_s=45.0, turn_radius_m=0.5)
    assert motion_command("W", cfg).v_m_s == 0.2 and motion_command("W", cfg).w_rad_s == 0.0
    assert motion_command("A", cfg).v_m_s == 0.0
    assert motion_command("D", cfg).w_rad_s == pytest.approx(-math.radians(45.0))
    curve = motion_command("W+A", cfg)
    assert curve.w_rad_s == pytest.approx(0.2 / 0.5)
    back = motion_command("S+A", cfg)  # turning follows the key whichever way it drives
    assert back.v_m_s == -0.2 and back.w_rad_s > 0
    assert motion_command("W") == motion_command("W", FumeBotConfig())


def test_held_keys_cancel_and_name_their_motion():
    assert [held_motion(k) for k in ("W", "AW", "SD", "A", "WS", "AD", "WSAD", "")] == [
        "W", "W+A", "S+D", "A", None, None, None, None,
    ]  # fmt: skip
    assert keys_command("WS") == keys_command("") == keys_command("AD")
    assert keys_command("").v_m_s == 0.0 and keys_command("").w_rad_s == 0.0
    cfg = FumeBotConfig(motion_speed_m_s=0.3)
    assert keys_command("DW", cfg) == motion_command("W+D", cfg)
    assert [motion_key(k) for k in ("WA", "W", "WD", "S", "A", "WAS")] == [
        "W+A", "W", "W+D", None, None, None,
    ]  # fmt: skip


def test_unknown_motion_and_bad_frame_settings_are_refused():
    with pytest.raises(UnknownNameError, match=re.escape("FumeBot motion `W+S` doesn't exist")):
        motion_command("W+S")
    with pytest.raises(ConfigError, match=r"fps must be in \[1, 60\]. Got 0.5"):
        fumebot_config(fps=0.5)
    with pytest.raises(ConfigError, match="The raw frame size must be 16x12 to 1280x960"):
        fumebot_config(raw_size=(8, 8))


def test_robot_specs_answer_by_name():
    assert robot_config("fumebot") == FumeBotConfig()
    assert robot_config("fumebot", turn_speed_deg_s=50.0).turn_speed_deg_s == 50.0
    hint = "Robot `fumebt` doesn't exist. Did you mean: `fumebot`?"
    with pytest.raises(UnknownNameError, match=re.escape(hint)):
        robot_config("fumebt")
