"""What the FumeBot CNN reads: its input planes from recorded samples or a live episode.

Memory (`MEMORY`, FumeBot paper Sections 4.3-4.4):
- "none": the current frame;
- "concat": the paper's snapshot memory: the bottom halves (80x30) of the frame
  `past_frames` back (top) and of the current frame (bottom), one 80x60 image;
- "stack": the frames `stack_offsets` back as channels;
- "recurrent": the last `seq_len` frames (every `seq_stride`-th), oldest first, for the
  recurrent network, trained on windows inside one episode.

Action memory (`prev_key`, with memory none, concat or stack): the key pressed at the
previous frame as three more input planes (one-hot, constant over the image). Training reads
the operator's previous key (W at an episode's first frame); driving, the pilot's own.

The goal (`goal`, with memory none, concat or stack): where the course's goal lies from the
robot, as `GOAL_PLANES` more planes after the frames (`goal_planes`): a bright column at the
goal's bearing across the camera's view (at the image's edge when the goal is outside it),
the bearing's cosine and sine and the distance as constant planes. Training reads it from
the simulator's recorded pose (`visavoid.fumebot.samples.goal_vectors`); driving, from the
goal given at the start and the pose the robot dead-reckons from its odometry and gyro
(`visavoid.fumebot.policy.Odometer`). It is the plan the FumeBot paper's pilot lacks: which
way round an obstacle leads on.

Past frames are clamped to the episode's first frame, in training (`KeySamples.past`) and
while driving (`InputLayout.from_history`) alike, so that both give the same input.

>>> layout = InputLayout("stack", stack_offsets=(0, 2), prev_key=True)
>>> layout.in_channels, layout.history_frames
(5, 2)
>>> frames = [np.full((60, 80), v, np.uint8) for v in (1, 2, 3)]
>>> x = layout.from_history(frames, prev_key=0)
>>> x.shape, x[0, :2, 0, 0].tolist(), x[0, 2:, 0, 0].tolist()
((1, 5, 60, 80), [3, 1], [255, 0, 0])
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from visavoid.fumebot.cnn_nets import H, W
from visavoid.fumebot.samples import SIDE_POINTS_M, KeySamples
from visavoid.robot.fumebot_keys import KEYS

MEMORY = ("none", "concat", "stack", "recurrent")

#: planes of the goal input: the bearing's column, cos, sin, the distance
GOAL_PLANES = 4
#: the camera's horizontal field of view the goal column is drawn over (FumeBot's Pi camera)
GOAL_FOV_DEG = 62.0
#: distance of the goal plane's full scale, m (farther reads as this)
GOAL_FAR_M = 10.0
#: width (standard deviation) of the goal column, px of the 80-px frame
GOAL_COLUMN_PX = 3.0
#: the goal a photo is scored with (a goal model asked whether the way straight on is free)
PHOTO_GOAL = (GOAL_FAR_M, 0.0)


def goal_planes(goal: np.ndarray) -> np.ndarray:
    """(n, GOAL_PLANES, 60, 80) uint8 planes of `goal` (n, 2): the goal's position in the
    robot's frame, (forward, left) m.

    Plane 0: a vertical band at the goal's bearing across `GOAL_FOV_DEG` (left of the frame
    for a goal to the left), clamped to the frame's edge column outside the view; 1 and 2:
    the bearing's cosine and sine, (v + 1) * 127.5; 3: the distance over `GOAL_FAR_M`.

    >>> x = goal_planes(np.array([[2.0, 0.0], [0.0, 3.0]]))
    >>> x.shape, int(x[0, 0, 0].argmax()), int(x[1, 0, 0].argmax()), x[1, 2:, 0, 0].tolist()
    ((2, 4, 60, 80), 39, 0, [255, 76])
    """
    goal = np.asarray(goal, np.float64).reshape(-1, 2)
    bearing = np.arctan2(goal[:, 1], goal[:, 0])
    half = np.radians(GOAL_FOV_DEG) / 2
    # column of the bearing on a pinhole camera: the first column at +half, the last at
    # -half, symmetric about the frame's centre (so that a mirrored frame is a mirrored goal)
    col = (W - 1) / 2 * (1 - np.tan(np.clip(bearing, -half, half)) / np.tan(half))
    band = np.exp(-0.5 * ((np.arange(W)[None] - col[:, None]) / GOAL_COLUMN_PX) ** 2)
    out = np.empty((len(goal), GOAL_PLANES, H, W), np.uint8)
    out[:, 0] = np.round(255 * band)[:, None, :]
    out[:, 1] = np.round((np.cos(bearing) + 1) * 127.5)[:, None, None]
    out[:, 2] = np.round((np.sin(bearing) + 1) * 127.5)[:, None, None]
    dist = np.clip(np.hypot(goal[:, 0], goal[:, 1]) / GOAL_FAR_M, 0, 1)
    out[:, 3] = np.round(255 * dist)[:, None, None]
    return out


def previous_keys(samples: KeySamples, idx: np.ndarray) -> np.ndarray:
    """The key of the frame before each sample `idx` in its episode (W at the first)."""
    idx = np.asarray(idx)
    first = samples.frame[idx] == 0
    return np.where(first, KEYS.index("W"), samples.key[idx - (~first)]).astype(np.int64)


def with_key_planes(x: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """`x` (n, C, 60, 80) uint8 with 3 one-hot planes of `keys` (n,) after its C planes."""
    planes = np.zeros((len(x), len(KEYS), H, W), np.uint8)
    planes[np.arange(len(x)), np.asarray(keys, np.int64)] = 255
    return np.concatenate([x, planes], axis=1)


@dataclass(frozen=True)
class InputLayout:
    """The input of a CNN pilot with `memory` (one of `MEMORY`) and its settings (as for
    `CNNPilot`): uint8 planes, (n, C, 60, 80), or (n, T, 60, 80) frames for "recurrent"."""

    memory: str = "none"
    past_frames: int = 10
    stack_offsets: tuple[int, ...] = (0, 5, 10)
    seq_len: int = 8
    seq_stride: int = 2
    prev_key: bool = False
    goal: bool = False

    @property
    def frame_planes(self) -> int:
        """Planes of camera frames (stacked for "stack"; the window's frames for
        "recurrent")."""
        if self.memory == "recurrent":
            return self.seq_len
        return len(self.stack_offsets) if self.memory == "stack" else 1

    @property
    def in_channels(self) -> int:
        """Input planes: the frames (stacked for "stack"), then `GOAL_PLANES` with `goal`,
        then 3 key planes with `prev_key`."""
        frames = len(self.stack_offsets) if self.memory == "stack" else 1
        return frames + (GOAL_PLANES if self.goal else 0) + (len(KEYS) if self.prev_key else 0)

    @property
    def history_frames(self) -> int:
        """Past frames (besides the current one) the model reads."""
        return {
            "none": 0,
            "concat": self.past_frames,
            "stack": max(self.stack_offsets),
            "recurrent": (self.seq_len - 1) * self.seq_stride,
        }[self.memory]

    def new_history(self) -> deque:
        """A frame buffer long enough for this memory."""
        return deque(maxlen=self.history_frames + 1)

    def _backs(self) -> list[int]:
        """Frames back of each frame of a recurrent window, oldest first."""
        return [(self.seq_len - 1 - k) * self.seq_stride for k in range(self.seq_len)]

    def of_samples(
        self, samples: KeySamples, idx: np.ndarray, prev_keys: np.ndarray | None = None
    ) -> np.ndarray:
        """uint8 inputs of samples `idx`; with `prev_key` the last 3 planes hold the previous
        key (`prev_keys`, default the recorded one: `previous_keys`)."""
        idx = np.asarray(idx)
        g = samples.gray
        if self.memory == "none":
            x = g[idx][:, None]
        elif self.memory == "concat":
            past = g[samples.past(idx, self.past_frames)]
            x = np.concatenate([past[:, H // 2 :], g[idx][:, H // 2 :]], axis=1)[:, None]
        elif self.memory == "stack":
            x = np.stack([g[samples.past(idx, o)] for o in self.stack_offsets], axis=1)
        else:
            x = np.stack([g[samples.past(idx, b)] for b in self._backs()], axis=1)
        if self.goal:
            if samples.goal is None:
                raise ValueError(
                    "This pilot reads the goal, and these samples have none: load them with "
                    "load_key_samples(..., goal=True)."
                )
            x = np.concatenate([x, goal_planes(samples.goal[idx])], axis=1)
        if self.prev_key:
            keys = previous_keys(samples, idx) if prev_keys is None else prev_keys
            x = with_key_planes(x, keys)
        return x

    def from_history(
        self, frames: list[np.ndarray], prev_key: int | None = None, goal=None
    ) -> np.ndarray:
        """The (1, ...) input from the (60, 80) frames seen so far in this episode (newest
        last); `prev_key` (the index of the key pressed at the previous frame, None = W)
        feeds a `prev_key` model, `goal` ((forward, left) m: the goal from the robot now) a
        `goal` model.

        Raises:
            ValueError: `prev_key` is not a key index; a `goal` model without a goal."""
        n = len(frames)

        def back(k):
            return frames[max(0, n - 1 - k)]

        if self.memory == "none":
            x = frames[-1][None, None]
        elif self.memory == "concat":
            x = np.concatenate([back(self.past_frames)[H // 2 :], frames[-1][H // 2 :]])[None, None]
        elif self.memory == "stack":
            x = np.stack([back(o) for o in self.stack_offsets])[None]
        else:
            x = np.stack([back(b) for b in self._backs()])[None]
        if self.goal:
            if goal is None:
                raise ValueError(
                    "This pilot drives to a goal and was given none: set the goal (the cnn "
                    "policy's goal_m, the goal from the robot's start, (forward, left) m)."
                )
            x = np.concatenate([x, goal_planes(np.asarray(goal, np.float64)[None])], axis=1)
        if self.prev_key:
            k = KEYS.index("W") if prev_key is None else int(prev_key)
            if not 0 <= k < len(KEYS):
                raise ValueError(f"prev_key must be a key index 0..{len(KEYS) - 1}. Got {k}.")
            x = with_key_planes(x, np.array([k]))
        return x

    def mirrored(self, x, y, side, flip, rays=None):
        """Samples `flip` mirrored left to right: frames flipped, W+A and W+D swapped (in the
        label and the previous-key planes), left and right side targets swapped, the rays'
        order reversed. Returns (x, y, side), or (x, y, side, rays) when given `rays`."""
        if rays is not None:
            x, y, side = self.mirrored(x, y, side, flip)
            if flip.any():
                rays = rays.copy()
                rays[flip] = rays[flip][:, ::-1]
            return x, y, side, rays
        if not flip.any():
            return x, y, side
        x, y = x.copy(), y.copy()
        x[flip] = x[flip][..., ::-1]
        y[flip] = len(KEYS) - 1 - y[flip]  # W+A <-> W+D, W stays
        if self.goal:  # the goal's column flipped with the frame; its bearing's sine negated
            sine = self.frame_planes + 2
            x[flip, sine] = 255 - x[flip, sine]
        if self.prev_key:
            planes = x[flip]
            planes[:, -len(KEYS) :] = planes[:, -len(KEYS) :][:, ::-1]
            x[flip] = planes
        if side is not None:
            half = len(SIDE_POINTS_M) // 2  # the left points, then the right in the same order
            side = side.copy()
            side[flip] = np.concatenate([side[flip][:, half:], side[flip][:, :half]], axis=1)
        return x, y, side
