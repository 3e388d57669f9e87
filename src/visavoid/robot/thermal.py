"""Thermal frames: temperatures over the link, and the views the UI shows.

A thermal frame travels as an 8-bit grey PNG with its temperature scale in the frame header
(`scale_c`, [low, high] degrees C: grey 0 is `low`, 255 is `high`), as a radiometric camera's
automatic gain control would send it; the client recovers temperatures to a quantum of
(high - low) / 255. Needs only numpy and OpenCV (it runs on the robot).

>>> t = np.array([[20.0, 21.0], [30.0, 40.0]], np.float32)
>>> grey, scale = to_grey(t)
>>> scale
(20.0, 40.0)
>>> bool(np.abs(from_grey(grey, scale) - t).max() < (scale[1] - scale[0]) / 255)
True
"""

from __future__ import annotations

import numpy as np

#: the smallest span of a frame's scale, degrees C (a uniform scene stays readable)
MIN_SPAN_C = 4.0
VIEWS = ("optical", "thermal", "blend")


def to_grey(temperature_c: np.ndarray) -> tuple[np.ndarray, tuple[float, float]]:
    """(H, W) uint8 grey and its (low, high) scale, degrees C, of a temperature image."""
    t = np.asarray(temperature_c, np.float32)
    if t.ndim != 2 or not np.isfinite(t).all():
        raise ValueError(f"A thermal image must be a finite (H, W) array; got shape {t.shape}.")
    low = float(np.floor(t.min()))
    high = max(float(np.ceil(t.max())), low + MIN_SPAN_C)
    grey = np.rint((t - low) * (255.0 / (high - low))).clip(0, 255).astype(np.uint8)
    return grey, (low, high)


def from_grey(grey: np.ndarray, scale_c) -> np.ndarray:
    """(H, W) float32 degrees C of a grey thermal frame (2-D, or 3-D with equal channels)."""
    g = np.asarray(grey)
    if g.ndim == 3:
        g = g[..., 0]
    low, high = (float(v) for v in scale_c)
    return (low + g.astype(np.float32) * ((high - low) / 255.0)).astype(np.float32)


def colourize(grey: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB of a grey thermal frame: the inferno palette (cold dark, hot
    yellow)."""
    import cv2

    g = np.asarray(grey)
    if g.ndim == 3:
        g = g[..., 0]
    return cv2.cvtColor(cv2.applyColorMap(np.ascontiguousarray(g), cv2.COLORMAP_INFERNO),
                        cv2.COLOR_BGR2RGB)  # fmt: skip


def blend(optical: np.ndarray, thermal_rgb: np.ndarray, alpha: float = 0.5) -> np.ndarray:
    """The optical image with the colourized thermal image laid over it (resized to the
    optical size; both cameras sit on the same mount and look the same way).

    >>> out = blend(np.zeros((4, 6, 3), np.uint8), np.full((2, 3, 3), 200, np.uint8))
    >>> out.shape, int(out[0, 0, 0])
    ((4, 6, 3), 100)
    """
    import cv2

    if not 0.0 <= alpha <= 1.0:
        raise ValueError(f"The blend's alpha must be in [0, 1]; got {alpha}.")
    h, w = optical.shape[:2]
    over = cv2.resize(thermal_rgb, (w, h), interpolation=cv2.INTER_LINEAR)
    return cv2.addWeighted(optical, 1.0 - alpha, over, alpha, 0.0)


__all__ = ["MIN_SPAN_C", "VIEWS", "blend", "colourize", "from_grey", "to_grey"]
