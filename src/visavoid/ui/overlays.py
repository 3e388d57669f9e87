"""What the UI draws over the video when the autopilot's policy provides it: the optical-flow
field (`nnoa`: `info["vectors"]`) or the obstacle map (`mrf`: `info["obstacle"]`).

>>> image = np.zeros((48, 64, 3), np.uint8)
>>> cells = np.zeros((3, 4), bool); cells[0, 0] = True
>>> out = draw_overlay(image, {"obstacle": cells})
>>> int(out[2, 2, 0]) > 0, int(out[40, 60, 0])
(True, 0)
>>> draw_overlay(image, {"mode": "drive"}) is None
True
"""

from __future__ import annotations

import math

import numpy as np

FLOW_COLOUR = (40, 255, 40)  #: RGB of the flow arrows
OBSTACLE_COLOUR = (255, 40, 40)  #: RGB of the obstacle cells


def flow_overlay(
    image: np.ndarray,
    vectors: np.ndarray,
    *,
    n_cameras: int = 1,
    top_fraction: float = 0.5,
    flow_width_px: float | None = None,
    gain: float = 4.0,
) -> np.ndarray:
    """Arrows of a flow field over the camera images laid side by side.

    Args:
        image: (H, n_cameras * W, 3) uint8 RGB, the cameras left to right in the order the
            field stitches them.
        vectors: (rows, n_cameras * cols, 2) flow per grid block, px per frame at the flow
            pipeline's camera width (`flow_width_px`, default: the camera width here).
        n_cameras: cameras in `image` and `vectors`.
        top_fraction: the flow crop starts this far down each image (0.5: the bottom half).
        gain: arrows are this many times the flow.
    """
    import cv2

    out = np.ascontiguousarray(image).copy()
    v = np.asarray(vectors, np.float32)
    if v.ndim != 3 or v.shape[2] != 2 or v.shape[1] % n_cameras:
        raise ValueError(f"Flow vectors must be (rows, n_cameras * cols, 2); got {v.shape}.")
    h, w = out.shape[:2]
    cam_w = w / n_cameras
    rows, cols = v.shape[0], v.shape[1] // n_cameras
    top = h * top_fraction
    scale = gain * cam_w / (flow_width_px or cam_w)
    for k in range(n_cameras):
        ys, xs = np.mgrid[0:rows, 0:cols]
        x0 = k * cam_w + (xs + 0.5) * cam_w / cols
        y0 = top + (ys + 0.5) * (h - top) / rows
        block = v[:, k * cols : (k + 1) * cols]
        for x, y, (dx, dy) in zip(x0.ravel(), y0.ravel(), block.reshape(-1, 2), strict=True):
            if scale * math.hypot(dx, dy) < 1.0:  # under a pixel: nothing to see
                continue
            end = (round(x + scale * dx), round(y + scale * dy))
            cv2.arrowedLine(out, (round(x), round(y)), end, FLOW_COLOUR, 1,
                            tipLength=0.3)  # fmt: skip
    return out


def obstacle_overlay(image: np.ndarray, cells: np.ndarray, *, alpha: float = 0.45) -> np.ndarray:
    """The image with its obstacle cells ((rows, cols) bool over the whole image) tinted."""
    import cv2

    out = np.ascontiguousarray(image).copy()
    mask = np.asarray(cells, bool)
    if mask.ndim != 2:
        raise ValueError(f"An obstacle map must be (rows, cols) booleans; got {mask.shape}.")
    h, w = out.shape[:2]
    full = cv2.resize(mask.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST)
    tint = np.empty_like(out)
    tint[:] = OBSTACLE_COLOUR
    tinted = cv2.addWeighted(out, 1.0 - alpha, tint, alpha, 0.0)
    return np.where(full[..., None] > 0, tinted, out)


def draw_overlay(image: np.ndarray, info: dict, *, n_cameras: int = 1, flow_width_px=None):
    """The image with the policy's flow field or obstacle map drawn on it, or None when the
    policy's `info` has neither."""
    if info.get("obstacle") is not None:
        return obstacle_overlay(image, info["obstacle"])
    if info.get("vectors") is not None:
        return flow_overlay(image, info["vectors"], n_cameras=n_cameras,
                            flow_width_px=flow_width_px)  # fmt: skip
    return None


__all__ = ["draw_overlay", "flow_overlay", "obstacle_overlay"]
