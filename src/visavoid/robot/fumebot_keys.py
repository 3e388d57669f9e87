"""FumeBot's key vocabulary: the keys, their motions and velocity commands, the CNN's frame.

The FumeBot paper drives its robot with the WASD keys: eight basic motions (Figure A1b),
W, S, A, D and their diagonal pairs, and its CNN learns three of them (`KEYS`, in the
network's output order). One definition serves everything that speaks in keys: the robot
agent and the web UI (held keys -> motor command), the scripted course operator, the
key-driving datasets and the CNN policy.

Nothing here imports MuJoCo, torch or the simulator (OpenCV is imported inside
`gray_input` only): the motion numbers come from the robot spec, `FumeBotConfig`
(`visavoid.robot.specs`), so a robot and its simulation drive the same motions.

>>> keys_command("WA") == motion_command("W+A")
True
>>> motion_key("AW"), motion_key("S")
('W+A', None)
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from visavoid._validation import did_you_mean
from visavoid.errors import ConfigError
from visavoid.robot.interfaces import Command
from visavoid.robot.specs import FumeBotConfig

#: the three key combinations of the FumeBot CNN, in the paper's output order
KEYS: tuple[str, ...] = ("W+A", "W", "W+D")

#: key -> (forward sign, turn sign); "+A" turns left, "+D" right.
FUMEBOT_MOTIONS: dict[str, tuple[int, int]] = {
    "W": (1, 0),
    "S": (-1, 0),
    "A": (0, 1),
    "D": (0, -1),
    "W+A": (1, 1),
    "W+D": (1, -1),
    "S+A": (-1, 1),
    "S+D": (-1, -1),
}

DEFAULT_FPS = 20.0  #: frames (and key decisions) per second of the key-driving data
GRAY_SIZE = (80, 60)  #: the CNN input, (width, height) pixels, as the paper states it


def motion_command(key: str, config: FumeBotConfig | None = None) -> Command:
    """The velocity command of FumeBot motion `key` (one of `FUMEBOT_MOTIONS`), with the
    speeds of `config` (default `FumeBotConfig()`).

    >>> motion_command("W+A").w_rad_s > 0, motion_command("A").v_m_s
    (True, 0.0)

    Raises:
        UnknownNameError: for a key that is not a FumeBot motion.
    """
    if key not in FUMEBOT_MOTIONS:
        raise did_you_mean("FumeBot motion", key, FUMEBOT_MOTIONS)
    cfg = config or FumeBotConfig()
    fwd, turn = FUMEBOT_MOTIONS[key]
    if fwd == 0:
        return Command(0.0, turn * math.radians(cfg.turn_speed_deg_s))
    v = fwd * cfg.motion_speed_m_s
    # Curved motion: yaw rate v / R; turning direction follows the key whichever way we drive.
    return Command(v, turn * cfg.motion_speed_m_s / cfg.turn_radius_m)


def held_motion(keys: str) -> str | None:
    """The FumeBot motion of a set of held WASD keys (W and S cancel, as do A and D), or
    None when they ask for none.

    >>> held_motion("DW"), held_motion("S"), held_motion("WS"), held_motion("AD")
    ('W+D', 'S', None, None)
    """
    fwd = ("W" in keys) - ("S" in keys)
    turn = ("A" in keys) - ("D" in keys)
    if fwd == 0 and turn == 0:
        return None
    return next(k for k, v in FUMEBOT_MOTIONS.items() if v == (fwd, turn))


def keys_command(keys: str, config: FumeBotConfig | None = None) -> Command:
    """The velocity command of a set of held WASD keys (a stop when they cancel out).

    >>> keys_command("WA").v_m_s > 0, keys_command("WA").w_rad_s > 0, keys_command("WS")
    (True, True, Command(v_m_s=0.0, w_rad_s=0.0))
    """
    motion = held_motion(keys)
    return Command(0.0, 0.0) if motion is None else motion_command(motion, config)


def motion_key(keys: str) -> str | None:
    """The CNN key (one of `KEYS`) of a set of held keys ('WA' -> 'W+A'), or None for any
    other motion.

    >>> motion_key("AW"), motion_key("W"), motion_key("S"), motion_key("")
    ('W+A', 'W', None, None)
    """
    motion = held_motion(keys)
    return motion if motion in KEYS else None


def fumebot_config(
    fps: float = DEFAULT_FPS, raw_size: tuple[int, int] = (160, 120), **kw
) -> FumeBotConfig:
    """FumeBot with one control step per frame at `fps` and its camera at `raw_size`
    (width, height) pixels; other `FumeBotConfig` fields from `kw`.

    >>> cfg = fumebot_config(20.0, (160, 120))
    >>> cfg.control_period_s, cfg.cameras[0].width_px
    (0.05, 160)

    Raises:
        ConfigError: `fps` outside [1, 60] or `raw_size` outside 16x12 to 1280x960.
    """
    if not 1 <= fps <= 60:
        raise ConfigError(f"fps must be in [1, 60]. Got {fps}.")
    w, h = raw_size
    if not (16 <= w <= 1280 and 12 <= h <= 960):
        raise ConfigError(f"The raw frame size must be 16x12 to 1280x960. Got {w}x{h}.")
    base = FumeBotConfig(control_period_s=1.0 / fps, **kw)
    cam = dataclasses.replace(base.cameras[0], width_px=int(w), height_px=int(h))
    return dataclasses.replace(base, cameras=(cam,))


def gray_input(image: np.ndarray, size: tuple[int, int] = GRAY_SIZE) -> np.ndarray:
    """The CNN input of an RGB frame: grayscale, resized (INTER_AREA) to `size` = (width,
    height); (height, width) uint8.

    >>> gray_input(np.zeros((240, 320, 3), np.uint8)).shape
    (60, 80)

    Raises:
        ValueError: `image` is not (H, W, 3) uint8.
    """
    import cv2

    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(
            f"A camera frame must be (H, W, 3) uint8 RGB. Got {image.shape} {image.dtype}."
        )
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    if gray.shape[::-1] == tuple(size):
        return gray
    return cv2.resize(gray, tuple(size), interpolation=cv2.INTER_AREA)


def switch_rate_hz(keys: np.ndarray, fps: float) -> float:
    """Key changes per second of a key sequence.

    >>> switch_rate_hz(np.array([0, 0, 1, 1, 0]), fps=1.0)
    0.5
    """
    keys = np.asarray(keys)
    if len(keys) < 2:
        return 0.0
    return float(np.count_nonzero(np.diff(keys)) / (len(keys) - 1) * fps)


__all__ = [
    "DEFAULT_FPS",
    "FUMEBOT_MOTIONS",
    "GRAY_SIZE",
    "KEYS",
    "fumebot_config",
    "gray_input",
    "held_motion",
    "keys_command",
    "motion_command",
    "motion_key",
    "switch_rate_hz",
]
