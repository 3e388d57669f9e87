"""Offline metrics of the FumeBot CNN pilot on held-out frames (`visavoid train cnn`'s report).

Every key metric counts over test frames: `truth` is the key the operator pressed at each
frame and `predicted` the pilot's best-scoring key, both (n,) class indices into
`visavoid.robot.fumebot_keys.KEYS` (0 W+A, 1 W, 2 W+D).

- `accuracy`: the share of frames predicted right, over the frames as they come (mostly W:
  the real share of each key when driving); `per_key_accuracy` the same per key pressed,
  and `balanced_accuracy` their mean over the keys present;
- `confusion_matrix`: frame counts per key pressed and key predicted;
- `previous_key_accuracy`: the reference an action-memory model must beat, pressing again
  the key pressed at the frame before;
- `reference_scores`: beside the model's accuracy, always pressing W and repeating the
  previous key, over all the frames and over the key-switch frames (`key_switch_frames`);
- `switch_scores`: where the errors are, near the operator's key switches or away from them;
- `head_errors`: a second head's (side clearance, ray ranges) mean absolute error beside
  that of its best constant;
- `quantized_accuracies`: the accuracy of the pilot's int8 runtimes (torch, ONNX Runtime);
- `median_samples_per_s` and `plot_accuracy_history`: the training history's speed and its
  accuracy-per-epoch figure.

Rates are plain floats (unrounded; NaN over no frames, None where the docstring says so).
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np

from visavoid.robot.fumebot_keys import KEYS

#: frames this close to an operator key switch (`frames_from_switch`) count as "near" one
NEAR_SWITCH_FRAMES = 2


def accuracy(truth, predicted) -> float:
    """Share of frames whose predicted key is the key pressed.

    Args:
        truth: (n,) keys pressed, class indices.
        predicted: (n,) keys predicted.

    Returns:
        The share in [0, 1] (NaN for no frames).

    >>> accuracy([1, 1, 0, 2], [1, 0, 0, 2])
    0.75
    """
    return float(np.mean(np.asarray(predicted) == np.asarray(truth)))


def per_key_accuracy(truth, predicted) -> np.ndarray:
    """Per key, the share of the frames where it was pressed that are predicted right (its
    recall).

    Args:
        truth: (n,) keys pressed, class indices.
        predicted: (n,) keys predicted.

    Returns:
        (3,) float64 shares in the order of `KEYS`; NaN for a key never pressed.

    >>> per_key_accuracy([1, 1, 0, 0], [1, 0, 0, 0]).tolist()
    [1.0, 0.5, nan]
    """
    truth, predicted = np.asarray(truth), np.asarray(predicted)
    return np.array(
        [
            np.mean(predicted[truth == c] == c) if np.any(truth == c) else np.nan
            for c in range(len(KEYS))
        ],
        np.float64,
    )


def balanced_accuracy(truth, predicted) -> float:
    """Mean over the keys pressed at least once of `per_key_accuracy`: the accuracy as if
    every key were pressed equally often.

    >>> balanced_accuracy([1, 1, 1, 0], [1, 1, 1, 1])
    0.5
    """
    per_key = per_key_accuracy(truth, predicted)
    return float(np.mean(per_key[~np.isnan(per_key)]))


def confusion_matrix(truth, predicted) -> np.ndarray:
    """Frame counts per key pressed (rows) and key predicted (columns).

    Args:
        truth: (n,) keys pressed, class indices.
        predicted: (n,) keys predicted.

    Returns:
        (3, 3) int64 counts in the order of `KEYS`; they sum to n, the diagonal to the
        frames predicted right.

    >>> confusion_matrix([0, 1, 1, 2], [0, 1, 2, 2]).tolist()
    [[1, 0, 0], [0, 1, 1], [0, 0, 1]]
    """
    m = np.zeros((len(KEYS), len(KEYS)), np.int64)
    np.add.at(m, (np.asarray(truth, np.int64), np.asarray(predicted, np.int64)), 1)
    return m


def previous_key_accuracy(samples, idx=None) -> float:
    """Accuracy of repeating the previous key: the share of frames `idx` whose key pressed
    is the one pressed at the frame before in its episode (W at an episode's first frame,
    as `visavoid.fumebot.cnn_inputs.previous_keys` gives an action-memory model).

    Args:
        samples: `KeySamples`, in episode order.
        idx: (m,) sample indices to count over (all by default).

    Returns:
        The share in [0, 1] (NaN for no frames).

    >>> from visavoid.fumebot.samples import KeySamples
    >>> s = KeySamples(gray=np.zeros((5, 60, 80), np.uint8), key=np.array([1, 1, 0, 0, 2]),
    ...     episode=np.array([0, 0, 0, 1, 1]), frame=np.array([0, 1, 2, 0, 1]))
    >>> previous_key_accuracy(s)  # right at frames 0 and 1 of episode 0 only
    0.4
    """
    from visavoid.fumebot.cnn_inputs import previous_keys

    idx = np.arange(len(samples)) if idx is None else np.asarray(idx)
    return float(np.mean(previous_keys(samples, idx) == samples.key[idx]))


def key_switch_frames(samples) -> np.ndarray:
    """(n,) bool: the frames where the key pressed differs from the one pressed at the
    frame before in the same episode (an episode's first frame is none: it has no frame
    before). Repeating the previous key is wrong at every one of them, by definition.

    Args:
        samples: `KeySamples`, in episode order.

    >>> from visavoid.fumebot.samples import KeySamples
    >>> s = KeySamples(gray=np.zeros((5, 60, 80), np.uint8), key=np.array([0, 1, 1, 2, 1]),
    ...     episode=np.array([0, 0, 0, 1, 1]), frame=np.array([0, 1, 2, 0, 1]))
    >>> key_switch_frames(s).tolist()
    [False, True, False, False, True]
    """
    from visavoid.fumebot.samples import frames_from_switch

    return frames_from_switch(samples) == 0


def reference_scores(samples, predicted, idx=None) -> dict[str, float | int | None]:
    """The references beside a model's accuracy on frames `idx`: always W (the majority
    key when driving) and repeating the previous key (`previous_key_accuracy`), and all
    three over the key-switch frames among them (`key_switch_frames`), where a model
    that only holds its key scores nothing.

    Args:
        samples: `KeySamples`, in episode order.
        predicted: (m,) the model's keys at the frames `idx`.
        idx: (m,) sample indices (all by default).

    Returns:
        `accuracy_always_w`, `accuracy_repeat_previous_key`; `key_switch_frames` (their
        number), `accuracy_key_switches` (the model's), `accuracy_key_switches_always_w`
        and `accuracy_key_switches_repeat_previous_key` (0 by construction: at a switch
        the previous key is never the key pressed), the three None without a switch frame.

    >>> from visavoid.fumebot.samples import KeySamples
    >>> s = KeySamples(gray=np.zeros((4, 60, 80), np.uint8), key=np.array([1, 1, 0, 0]),
    ...     episode=np.zeros(4, int), frame=np.arange(4))
    >>> r = reference_scores(s, np.array([1, 1, 1, 0]))
    >>> r["accuracy_always_w"], r["key_switch_frames"], r["accuracy_key_switches"]
    (0.5, 1, 0.0)
    """
    from visavoid.fumebot.cnn_inputs import previous_keys

    idx = np.arange(len(samples)) if idx is None else np.asarray(idx)
    truth, predicted = samples.key[idx], np.asarray(predicted)
    always_w = np.full(len(idx), KEYS.index("W"))
    repeat = previous_keys(samples, idx)
    switch = key_switch_frames(samples)[idx]

    def on_switches(keys):
        return accuracy(truth[switch], keys[switch]) if switch.any() else None

    return {
        "accuracy_always_w": accuracy(truth, always_w),
        "accuracy_repeat_previous_key": accuracy(truth, repeat),
        "key_switch_frames": int(switch.sum()),
        "accuracy_key_switches": on_switches(predicted),
        "accuracy_key_switches_always_w": on_switches(always_w),
        "accuracy_key_switches_repeat_previous_key": on_switches(repeat),
    }


def switch_scores(
    distance, truth, predicted, *, near_frames: int = NEAR_SWITCH_FRAMES
) -> dict[str, float | None]:
    """Where the errors are: accuracy on the frames near an operator key switch and on the
    others (held-out episodes only: frames drawn at random have no neighbours to measure
    from).

    Args:
        distance: (n,) frames from each test frame to the nearest key switch of its
            episode (`visavoid.fumebot.samples.frames_from_switch`).
        truth: (n,) keys pressed, class indices.
        predicted: (n,) keys predicted.
        near_frames: a frame at most this many frames from a switch is near it.

    Returns:
        `share_near_switches` (share of the frames near a switch),
        `accuracy_near_switches` and `accuracy_away_from_switches` (accuracy over the
        frames near a switch and over the others; None where there are none), and
        `errors_near_switches` (share of the wrong frames that are near a switch; None
        without errors).

    >>> s = switch_scores([0, 1, 3, 5], [1, 1, 1, 1], [0, 1, 1, 1], near_frames=1)
    >>> s["share_near_switches"], s["accuracy_near_switches"], s["errors_near_switches"]
    (0.5, 0.5, 1.0)
    """
    distance = np.asarray(distance)
    near, wrong = distance <= near_frames, np.asarray(predicted) != np.asarray(truth)

    def acc(mask):
        return float(np.mean(~wrong[mask])) if mask.any() else None

    return {
        "share_near_switches": float(near.mean()),
        "accuracy_near_switches": acc(near),
        "accuracy_away_from_switches": acc(~near),
        "errors_near_switches": float(near[wrong].mean()) if wrong.any() else None,
    }


def head_errors(estimate, target) -> tuple[float, float]:
    """A second head's held-out error, and that of its best constant.

    Args:
        estimate: (n, k) the head's outputs on the test frames (the targets' scale, e.g.
            side clearance or ray range in [0, 1]).
        target: (n, k) the targets of those frames.

    Returns:
        (mean absolute error over every frame and output, the same for the constant that
        predicts each output's median over the frames), in the targets' units.

    >>> head_errors(np.array([[0.0], [0.5], [0.5]]), np.array([[0.0], [0.5], [1.0]]))
    (0.16666666666666666, 0.3333333333333333)
    """
    estimate, target = np.asarray(estimate), np.asarray(target)
    mae = float(np.abs(estimate - target).mean())
    constant = float(np.abs(target - np.median(target, axis=0)).mean())
    return mae, constant


def quantized_accuracies(pilot, samples, idx=None) -> dict[str, float]:
    """Held-out `accuracy` of the pilot's int8 runtimes on samples `idx` (all by default).

    Args:
        pilot: a fitted `CNNPilot`, feedforward or recurrent.
        samples: `KeySamples` to test on.
        idx: (m,) sample indices (None: all).

    Returns:
        `int8`: torch's dynamic quantisation (`CNNPilot.quantized`); `onnx_int8`: ONNX
        Runtime's (`CNNPilot.onnx`), only for a feedforward pilot and with the `onnx`
        extra installed.
    """
    out = {"int8": pilot.quantized().accuracy(samples, idx)}
    if pilot.memory != "recurrent":
        with contextlib.suppress(ImportError):  # without the onnx extra: torch int8 only
            out["onnx_int8"] = pilot.onnx().accuracy(samples, idx)
    return out


def median_samples_per_s(history: list[dict]) -> float:
    """Median over the epochs of the training speed, samples per second (`CNNPilot.history_`
    entries' `samples_per_s`; the median leaves out a slow first epoch).

    >>> median_samples_per_s([{"samples_per_s": 90.0}, {"samples_per_s": 300.0},
    ...                       {"samples_per_s": 310.0}])
    300.0
    """
    return float(np.median([h["samples_per_s"] for h in history]))


def plot_accuracy_history(
    path, history: list[dict], title: str, *, chosen_epoch: int | None = None
) -> Path:
    """Draw the training (balanced) and, where recorded, validation or test accuracy per
    epoch, with the paper's 95 %, into a PNG.

    Args:
        path: the PNG to write (its folder must exist).
        history: `CNNPilot.history_`: per epoch `epoch`, `train_accuracy` and optionally
            `val_accuracy` (validation drives) or `test_accuracy` (`--split frames`: the
            test frames, scored every epoch as the paper did).
        title: the figure's title.
        chosen_epoch: the epoch whose weights were kept, marked (None: not marked).

    Returns:
        The path written.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 3.5), dpi=110)
    ax = fig.add_subplot()
    epochs = [h["epoch"] for h in history]
    ax.plot(epochs, [h["train_accuracy"] for h in history], label="train (balanced)")
    for key, label in (
        ("val_accuracy", "validation (held-out drives)"),
        ("test_accuracy", "test (held-out episodes)"),
    ):
        if history and key in history[0]:
            ax.plot(epochs, [h[key] for h in history], label=label)
    if chosen_epoch is not None:
        ax.axvline(chosen_epoch, color="black", lw=0.8, ls=":", label="epoch kept")
    ax.axhline(0.95, color="grey", lw=0.8, ls="--", label="paper 95 %")
    ax.set_xlabel("epoch")
    ax.set_ylabel("accuracy")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    return Path(path)


__all__ = [
    "NEAR_SWITCH_FRAMES",
    "accuracy",
    "balanced_accuracy",
    "confusion_matrix",
    "head_errors",
    "key_switch_frames",
    "median_samples_per_s",
    "per_key_accuracy",
    "plot_accuracy_history",
    "previous_key_accuracy",
    "quantized_accuracies",
    "reference_scores",
    "switch_scores",
]
