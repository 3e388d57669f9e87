"""Optical flow of the two-camera rig, as in Section 3.2 of the optical-flow paper.

Per camera and step: grayscale, bottom half (128x48 of a 128x96 frame), optional
undistortion, flow at a 64x24 point grid (pyramidal Lucas-Kanade, 15x15 window, or DIS dense
flow sampled at the same points; points that fail a forward-backward check or move farther
than the LK pyramid can follow are dropped), removal of the rotational flow predicted from
the gyro's yaw rate (eq. 4, integrated over the frame interval), a 5x5 Gaussian (sigma 1.25
grid cells) over the matched grid points, subsampling by two to 32x12, and the cameras side
by side: a 12x64 field of vectors for the 1536-input network. The rotational flow is removed
before the filter rather than after it as in the paper: the filter is linear, and the
unmatched points it skips then carry no rotation either.

Image coordinates follow OpenCV: x right, y down, pixel centres at integers, so the principal
point of a WxH camera is ((W - 1) / 2, (H - 1) / 2). Flow is in pixels per frame.

Mirroring about the vertical axis (Section 4.2) maps a field of the rig to the field the
mirrored world would give: the cameras swap halves, columns reverse and x components change
sign; the heading (yaw rate) changes sign.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import cv2
import numpy as np

from visavoid._validation import check_range

if TYPE_CHECKING:
    from visavoid.robot.specs import CameraConfig

_REPLICATE = cv2.BORDER_REPLICATE
_DIS_PRESETS = {
    "ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
    "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
    "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
}


def _check_choice(name: str, value: object, choices: Sequence[str]) -> None:
    if value not in choices:
        listed = ", ".join(repr(c) for c in sorted(choices))
        raise ValueError(
            f"The {name!r} parameter of FlowConfig must be one of {listed}. Got {value!r} instead."
        )


def pyramid_reach_px(window_px: int, layers: int) -> float:
    """The farthest displacement pyramidal LK can follow, px: `(window_px // 2) * (2**layers - 1)`.

    Each layer recovers up to half a window at its own scale on top of the doubled estimate
    of the layer above (Bouguet 2000, `d_max_final = (2**(L + 1) - 1) d_max`).

    >>> pyramid_reach_px(15, 3), pyramid_reach_px(15, 2), pyramid_reach_px(15, 1)
    (49.0, 21.0, 7.0)
    """
    return float(window_px // 2 * (2**layers - 1))


@dataclass(frozen=True)
class FlowConfig:
    """Parameters of `FlowPipeline`; the defaults are the paper's, with the flow filtered.

    `pyramid_levels` counts pyramid layers including the full-resolution image (the paper's
    "three-layer pyramidal" LK), so OpenCV's `maxLevel` is `pyramid_levels - 1`. OpenCV stops
    the pyramid where a layer would be no larger than the window, so on the 128x48 crop with a
    15x15 window it builds two layers (128x48, 64x24) for any `pyramid_levels >= 2`.

    A point is *unmatched* when LK loses it (OpenCV status 0: its window left the image or has
    too little texture), when LK's error, the mean absolute grey-level difference between the
    point's window and the matched one, exceeds `lk_max_error`, when a DIS target's window
    lies wholly outside the image (LK's rule), when the forward-backward check fails
    (tracking the match back to the previous frame lands more than `fb_max_px` from the
    point), or when it moves farther than `max_motion_px`. Unmatched points are left out of
    the Gaussian filter (normalised convolution) and counted in `FlowField.unmatched`.

    The forward-backward check is on by default (both backends), the motion bound for LK:
    the paper counts only the points LK loses, but LK's status passes tracks that run away.
    On 1500 pairs of consecutive rendered frames (`python bench/bench_flow.py --accuracy`:
    office and lab, validation seeds, the VFF expert driving, ray-cast true flow of 2 px
    median) the status-1 LK tracks are off by 0.26 px on average, 0.58 % of them by more
    than 5 px (up to 130 px). A 1 px check drops 65 % of the tracks off by more than 1 px
    and 0.5 % of those within 0.5 px; it keeps 95.3 % of the points (97.9 % with status
    alone) at 0.17 px, 0.03 % of them off by more than 5 px (at most 18 px). 0.5 px drops
    76 % of the wrong tracks but three times as many good ones; 2 px only 41 % of the wrong
    ones. DIS has no status: without the check an unrelated frame pair leaves almost every
    point matched. The check costs a second flow call per camera (LK: some 1.7-2x the step
    of `bench/bench_flow.py`), and raises the unmatched points of a rendered pair from a
    median of 49 (of 3072) to 127: 40 % of the pairs instead of 7.6 % would have more than
    the paper's 150 that `SampleFilter.max_unmatched` removes, so that filter counts what
    the paper's LK counted, the points LK lost (`FlowField.lost`).

    `max_motion_px` (LK) is the pyramid's reach: each layer recovers up to half a window,
    `window_px // 2` px at its scale, on top of the doubled estimate of the layer above, so
    `n` layers follow at most `(window_px // 2) * (2**n - 1)` px (Bouguet's
    `(2**(L + 1) - 1) d_max`): 49 px for the default 3 layers. The pipeline lowers it to the
    reach of the layers OpenCV builds on a crop (`FlowPipeline.max_motion_px`: 21 px on the
    128x48 crop, against true motions of at most 12 px on the pairs above); a track
    beyond it cannot be right, and some pass the forward-backward check.

    `fb_max_px=math.inf` turns off both (`max_motion_px` then defaults to inf): the
    unfiltered LK of the paper and of models saved before the checks became the default
    (their flow settings record `fb_max_px` as inf and no `max_motion_px`). A finite
    `lk_max_error` is a cheap extra test, but grey-level differences scale with contrast: 20
    flags 0.04 % of the points of consecutive rendered frames, and border points, whose
    windows reach past the image, of a high-contrast pair.

    Attributes:
        grid_cols: flow points across each camera crop.
        grid_rows: flow points down each camera crop.
        crop_top_fraction: the crop starts this fraction of the image height down (0.5: the
            bottom half; 0: the whole image).
        grid_margin_px: the grid fills the crop less this margin on every side, px; the
            points sit at the centres of equal cells.
        window_px: LK window side, px (odd).
        pyramid_levels: LK pyramid layers including full resolution (`maxLevel + 1`).
        lk_max_iterations: LK termination: iterations per pyramid layer.
        lk_epsilon_px: LK termination: stop when an update moves less than this, px.
        lk_max_error: largest LK error (mean absolute grey-level difference, 0-255, over the
            window) of a matched point; `math.inf` keeps every point with status 1.
        fb_max_px: largest forward-backward distance of a matched point, px; `math.inf`
            turns the check off. None (the default) is replaced by 1.0 (so `asdict` shows
            the value in force).
        max_motion_px: largest displacement of a matched point, px; `math.inf` turns the
            bound off. None (the default) is replaced by the LK pyramid's reach,
            `(window_px // 2) * (2**pyramid_levels - 1)`, for "lk" with the
            forward-backward check on, and by `math.inf` otherwise.
        smooth_kernel_cells: Gaussian kernel side over the flow grid, grid cells (odd).
        smooth_sigma_cells: Gaussian standard deviation over the flow grid, grid cells.
        subsample: the filtered grid is reduced by this factor (mean of each block).
        backend: "lk" (pyramidal Lucas-Kanade at the grid points) or "dis" (OpenCV's DIS
            dense flow, sampled bilinearly at the grid points).
        dis_preset: DIS preset, "ultrafast", "fast" or "medium".
        derotate: subtract the image motion of the robot's yaw over the frame interval
            (`FlowPipeline.rotational_flow`).

    >>> config = FlowConfig()
    >>> config.max_level, config.fb_max_px, config.max_motion_px
    (2, 1.0, 49.0)
    >>> FlowConfig(fb_max_px=math.inf).max_motion_px, FlowConfig(backend="dis").max_motion_px
    (inf, inf)
    """

    grid_cols: int = 64  # 1536 points per camera with grid_rows
    grid_rows: int = 24
    crop_top_fraction: float = 0.5  # bottom half of each frame
    grid_margin_px: float = 0.0
    window_px: int = 15  # large enough to avoid aperture problems (paper)
    pyramid_levels: int = 3  # "three-layer pyramidal" LK (Bouguet)
    lk_max_iterations: int = 30  # OpenCV's default criteria
    lk_epsilon_px: float = 0.01
    lk_max_error: float = math.inf  # the paper counts only the points LK loses
    fb_max_px: float | None = None  # set in __post_init__: 1.0
    max_motion_px: float | None = None  # set in __post_init__: the pyramid's reach or inf
    smooth_kernel_cells: int = 5
    smooth_sigma_cells: float = 1.25
    subsample: int = 2  # 64x24 -> 32x12 per camera
    backend: Literal["lk", "dis"] = "lk"
    dis_preset: str = "fast"
    derotate: bool = True

    def __post_init__(self) -> None:
        owner = "FlowConfig"
        _check_choice("backend", self.backend, ("lk", "dis"))
        _check_choice("dis_preset", self.dis_preset, tuple(_DIS_PRESETS))
        check_range(owner, "grid_cols", self.grid_cols, 1, kind=int)
        check_range(owner, "grid_rows", self.grid_rows, 1, kind=int)
        check_range(owner, "crop_top_fraction", self.crop_top_fraction, 0.0, 0.9)
        check_range(owner, "grid_margin_px", self.grid_margin_px, 0.0)
        check_range(owner, "window_px", self.window_px, 3, kind=int)
        check_range(owner, "pyramid_levels", self.pyramid_levels, 1, 8, kind=int)
        check_range(owner, "lk_max_iterations", self.lk_max_iterations, 1, kind=int)
        check_range(owner, "lk_epsilon_px", self.lk_epsilon_px, 0.0, low_open=True)
        check_range(owner, "lk_max_error", self.lk_max_error, 0.0, low_open=True)
        if self.fb_max_px is None:
            object.__setattr__(self, "fb_max_px", 1.0)
        check_range(owner, "fb_max_px", self.fb_max_px, 0.0, low_open=True)
        if self.max_motion_px is None:
            checked = self.backend == "lk" and self.fb_max_px < math.inf
            reach = pyramid_reach_px(self.window_px, self.pyramid_levels)
            object.__setattr__(self, "max_motion_px", reach if checked else math.inf)
        check_range(owner, "max_motion_px", self.max_motion_px, 0.0, low_open=True)
        check_range(owner, "smooth_kernel_cells", self.smooth_kernel_cells, 1, kind=int)
        check_range(owner, "smooth_sigma_cells", self.smooth_sigma_cells, 0.0, low_open=True)
        check_range(owner, "subsample", self.subsample, 1, kind=int)
        for name in ("window_px", "smooth_kernel_cells"):
            if getattr(self, name) % 2 == 0:
                raise ValueError(
                    f"The {name!r} parameter of FlowConfig must be odd. Got {getattr(self, name)}."
                )
        if self.grid_rows % self.subsample or self.grid_cols % self.subsample:
            raise ValueError(
                f"Got {self.grid_cols}x{self.grid_rows} for the grid and {self.subsample} for "
                f"`subsample`; subsample must divide both grid_cols and grid_rows."
            )

    @property
    def max_level(self) -> int:
        """OpenCV's `maxLevel` for `calcOpticalFlowPyrLK`."""
        return self.pyramid_levels - 1

    @property
    def lk_criteria(self) -> tuple[int, int, float]:
        """OpenCV termination criteria of the LK iterations."""
        kind = cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS
        return kind, self.lk_max_iterations, self.lk_epsilon_px


@dataclass(frozen=True)
class FlowField:
    """The flow between two steps of the rig.

    Attributes:
        raw: camera name -> (grid_rows, grid_cols, 2) float32 flow at the grid points, px per
            frame, as the backend measured it (before derotation and filtering).
        status: camera name -> (grid_rows, grid_cols) bool, True where matched.
        vectors: (grid_rows / subsample, n_cameras * grid_cols / subsample, 2) float32, the
            derotated, filtered, subsampled field, cameras side by side in the pipeline's
            camera order (the rig: left camera in columns 0-31), px per frame.
        unmatched: number of unmatched grid points over all cameras.
        lost: the points the backend itself lost, the paper's count that
            `SampleFilter.max_unmatched` bounds: for LK those of status 0 (and over
            `lk_max_error`), before the forward-backward check and the motion bound, which
            the paper's LK did not have; for DIS, whose only status is its forward-backward
            check, the unmatched ones.
    """

    raw: dict[str, np.ndarray]
    status: dict[str, np.ndarray]
    vectors: np.ndarray
    unmatched: int
    lost: int

    def features(self) -> np.ndarray:
        """The network input: `flow_features(self.vectors)`, (1536,) float32 for the rig."""
        return flow_features(self.vectors)


def flow_features(vectors: np.ndarray) -> np.ndarray:
    """Polar form of a field, flattened: all magnitudes, then all directions.

    The direction is the angle of a vector from the image's downward axis, positive towards
    the image's right: `atan2(u, v)`, in [-pi, pi]. Its wrap-around points straight up, which
    the flow of the bottom half-image hardly ever does while the robot drives forwards (the
    focus of expansion lies above the crop), so small vectors pointing left or right do not
    jump by 2 pi from frame to frame. `features.reshape(2, rows, cols)` gives the magnitude
    and direction images.

    Args:
        vectors: (rows, cols, 2) flow, px per frame.

    Returns:
        (2 * rows * cols,) float32: magnitudes (px per frame, row-major), then directions
        (rad, row-major).
    """
    u, v = vectors[..., 0], vectors[..., 1]
    return np.concatenate([np.hypot(u, v).ravel(), np.arctan2(u, v).ravel()]).astype(np.float32)


def mirror_field(vectors: np.ndarray) -> np.ndarray:
    """Mirror a (rows, cols, 2) field about the vertical axis (an involution).

    For the stitched rig field this swaps the camera halves (a mirrored left camera sees what
    the right one would in the mirrored world), reverses the columns and negates u.
    """
    out = vectors[:, ::-1].copy()
    out[..., 0] *= -1
    return out


def mirror_features(features: np.ndarray, rows: int = 12) -> np.ndarray:
    """Mirror `flow_features` output: the features of `mirror_field` of the same field.

    Directions are measured from the image's downward axis, so mirroring negates them (in
    the usual `atan2(v, u)` convention it would be theta -> pi - theta).

    Args:
        features: (2 * rows * cols,) features, or a (..., 2 * rows * cols) batch.
        rows: rows of the field (12 for the rig).

    Returns:
        Features of the same shape: columns reversed, directions negated.
    """
    x = np.asarray(features)
    grid = x.reshape(*x.shape[:-1], 2, rows, -1)[..., ::-1]
    out = grid * np.array([1, -1], x.dtype).reshape(2, 1, 1)
    return out.reshape(x.shape)


def mirror_heading(yaw_rate_rad_s: float) -> float:
    """The heading of the mirrored sample: the yaw rate negated (a 31-bin target reverses)."""
    return -yaw_rate_rad_s


def _cell_centres(size_px: int, n: int, margin_px: float) -> np.ndarray:
    """(n,) centres of n equal cells spanning [margin, size - margin], OpenCV pixel coordinates."""
    if size_px <= 2 * margin_px:
        raise ValueError(
            f"Got {margin_px} for `grid_margin_px` and a {size_px} px crop side; the margin "
            f"must leave part of the crop (grid_margin_px < {size_px / 2})."
        )
    return margin_px + (np.arange(n) + 0.5) * (size_px - 2 * margin_px) / n - 0.5


def _camera_rotation(cam: CameraConfig) -> np.ndarray:
    """(3, 3) rotation taking robot-frame vectors (x fwd, y left, z up) to camera frame."""
    yaw, pitch = math.radians(cam.yaw_deg), math.radians(cam.pitch_deg)
    fwd = np.array(
        [math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), math.sin(pitch)]
    )
    right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    down = -np.cross(right, fwd)
    return np.stack([right, down, fwd])


class FlowPipeline:
    """Flow of a camera rig, step by step: one vectorised OpenCV call per camera, no loop
    over points. (One LK call on the cameras side by side would not do: windows at the seam
    see the other camera, and such points move by up to 13 px on rendered frames.)

    Args:
        cameras: the cameras, in the order their fields are stitched left to right.
        config: flow parameters.
        undistort: camera name -> function mapping the grayscale crop, (crop_h, W) uint8, to
            its undistorted version of the same shape (maps built for the crop: the
            principal point moves up by the crop offset). Identity when absent.

    Attributes:
        max_motion_px: camera name -> the largest displacement of a matched point, px:
            `config.max_motion_px`, for LK lowered to the reach (`pyramid_reach_px`) of the
            layers OpenCV builds on the camera's crop (two on a 128x48 crop: 21 px); inf
            when `config.max_motion_px` is.

    Raises:
        ValueError: no cameras, `undistort` names an unknown camera, or the grid margin
            leaves nothing of a crop.

    >>> from visavoid.robot.specs import PioneerConfig
    >>> pipe = FlowPipeline(PioneerConfig().cameras)
    >>> rng = np.random.default_rng(0)
    >>> frame = {c: rng.integers(0, 256, (96, 128, 3), dtype=np.uint8) for c in ("left", "right")}
    >>> pipe.step(frame, 0.0, 0.1) is None  # the first frame has nothing to compare with
    True
    >>> field = pipe.step(frame, 0.0, 0.1)
    >>> field.vectors.shape, field.features().shape, field.unmatched
    ((12, 64, 2), (1536,), 0)
    """

    def __init__(
        self,
        cameras: Sequence[CameraConfig],
        config: FlowConfig | None = None,
        *,
        undistort: Mapping[str, Callable[[np.ndarray], np.ndarray]] | None = None,
    ):
        self.cameras = tuple(cameras)
        self.config = config = config or FlowConfig()
        self.undistort = dict(undistort or {})
        if not self.cameras:
            raise ValueError("FlowPipeline needs at least one camera. Got none.")
        unknown = set(self.undistort) - {c.name for c in self.cameras}
        if unknown:
            raise ValueError(f"`undistort` names unknown cameras {sorted(unknown)}.")
        self._top, self._points, self._homography = {}, {}, {}
        self.max_motion_px: dict[str, float] = {}
        for cam in self.cameras:
            top = round(cam.height_px * config.crop_top_fraction)
            self.max_motion_px[cam.name] = self._motion_bound(cam.height_px - top, cam.width_px)
            gx, gy = np.meshgrid(
                _cell_centres(cam.width_px, config.grid_cols, config.grid_margin_px),
                _cell_centres(cam.height_px - top, config.grid_rows, config.grid_margin_px),
            )
            self._top[cam.name] = top
            self._points[cam.name] = np.stack([gx, gy], -1).astype(np.float32)
            # the camera's K R and (K R)^-1: robot-frame directions to full-image pixels
            f, cx, cy = cam.focal_px, (cam.width_px - 1) / 2, (cam.height_px - 1) / 2
            kr = np.array([[f, 0, cx], [0, f, cy], [0, 0, 1]]) @ _camera_rotation(cam)
            self._homography[cam.name] = (kr, np.linalg.inv(kr))
        if config.backend == "dis":
            self._dis = cv2.DISOpticalFlow_create(_DIS_PRESETS[config.dis_preset])
        self.reset()

    def reset(self) -> None:
        """Forget the previous frame (call at the start of an episode)."""
        self._prev: dict[str, np.ndarray] | None = None

    def step(
        self, images: Mapping[str, np.ndarray], yaw_rate_rad_s: float, dt_s: float
    ) -> FlowField | None:
        """Flow from the previous call's images to these.

        Args:
            images: camera name -> (H, W, 3) uint8 RGB or (H, W) uint8 grayscale.
            yaw_rate_rad_s: the robot's yaw rate over the frame interval (positive turns
                left), rad/s: `obs.gyro_rad_s[2]`, best averaged over both frames. A ground
                robot's cameras rotate with its yaw only; its gyro's roll and pitch readings
                are chassis vibration sampled once a frame, which would add error.
            dt_s: time between the two frames, s.

        Returns:
            The flow field, or None on the first call after construction or `reset`.

        Raises:
            KeyError: an image of a camera is missing.
            ValueError: an image does not have its camera's size.
        """
        crops = {cam.name: self._crop(cam, images) for cam in self.cameras}
        prev, self._prev = self._prev, crops
        if prev is None:
            return None
        cfg = self.config
        raw, status, halves, lost = {}, {}, [], 0
        for cam in self.cameras:
            pts = self._points[cam.name]
            flow, ok, tracked = self._measure(prev[cam.name], crops[cam.name], pts, cam.name)
            lost += (
                int(tracked.size - tracked.sum())
                if cfg.backend == "lk"
                else int(ok.size - ok.sum())
            )
            raw[cam.name], status[cam.name] = flow, ok
            if cfg.derotate:
                flow = flow - self.rotational_flow(cam.name, yaw_rate_rad_s * dt_s)
            halves.append(self._smooth(flow, ok))
        unmatched = sum(int(ok.size - ok.sum()) for ok in status.values())
        return FlowField(raw, status, np.concatenate(halves, axis=1), unmatched, lost)

    def rotational_flow(self, camera: str, yaw_rad: float) -> np.ndarray:
        """The image motion of `camera`'s grid when the robot turns on the spot by `yaw_rad`.

        Exact for a rotation: a pixel p moves to p' ~ K R Rz(yaw)^T R^T K^-1 p, with K the
        intrinsics (focal length `focal_px`, principal point at the image centre), R the
        mounting (robot x fwd, y left, z up to camera x right, y down, z forward; yaw and
        pitch) and the grid in full-image coordinates (the crop offset added). To first order
        in the angle this is eq. 4's rotational terms times dt, for w = R (0, 0, yaw rate):
            u = w_x x y / f - w_y (f + x^2 / f) + w_z y
            v = w_x (f + y^2 / f) - w_y x y / f - w_z x
        (x, y from the principal point; the paper prints v with the opposite sign, a typo:
        its (w_z y, w_z x) would not be a rotation). The exact form matters at the paper's
        3 Hz: after 15°/s for 1/3 s eq. 4 is off by 0.3 px (median; 1.2 px at 30°/s).

        Args:
            camera: camera name.
            yaw_rad: the robot's turn between the frames, rad (positive left).

        Returns:
            (grid_rows, grid_cols, 2) float32 displacement, px.
        """
        kr, kr_inv = self._homography[camera]
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        turn = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # Rz(yaw)^T
        pixels = self.points_px(camera)
        return cv2.perspectiveTransform(pixels, kr @ turn @ kr_inv) - pixels

    def points_px(self, camera: str) -> np.ndarray:
        """(grid_rows, grid_cols, 2) float32 (x, y) of `camera`'s grid in its full image, px."""
        return self._points[camera] + np.float32([0, self._top[camera]])

    def draw_flow(
        self, image: np.ndarray, field: FlowField, camera: str, *, scale: float = 2.0
    ) -> np.ndarray:
        """A copy of `image` (H, W, 3) uint8 with `camera`'s raw grid flow drawn on it.

        Matched points get green arrows `scale` times their flow, unmatched ones a red dot.
        """
        out = image.copy()
        start = self.points_px(camera)
        end = start + scale * field.raw[camera]
        ok = field.status[camera]
        for p, q in zip(start[ok].round().astype(int), end[ok].round().astype(int), strict=True):
            cv2.arrowedLine(out, tuple(p), tuple(q), (0, 255, 0), 1, tipLength=0.3)
        for p in start[~ok].round().astype(int):
            cv2.circle(out, tuple(p), 1, (255, 0, 0), -1)
        return out

    # ----------------------------------------------------------------- helpers
    def _crop(self, cam: CameraConfig, images: Mapping[str, np.ndarray]) -> np.ndarray:
        image = images[cam.name]
        if image.shape[:2] != (cam.height_px, cam.width_px):
            raise ValueError(
                f"The {cam.name!r} image has shape {image.shape}, but camera {cam.name!r} is "
                f"{cam.width_px}x{cam.height_px}; pass (H, W, 3) RGB or (H, W) grayscale."
            )
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        crop = np.ascontiguousarray(gray[self._top[cam.name] :])
        fix = self.undistort.get(cam.name)
        return crop if fix is None else np.ascontiguousarray(fix(crop))

    def _track(self, prev: np.ndarray, cur: np.ndarray, points: np.ndarray):
        """Flow (rows, cols, 2) float32, px per frame, at `points` and (rows, cols) matched."""
        cfg = self.config
        if cfg.backend == "lk":
            pts = points.reshape(-1, 1, 2)
            nxt, st, err = cv2.calcOpticalFlowPyrLK(
                prev,
                cur,
                pts,
                None,
                winSize=(cfg.window_px, cfg.window_px),
                maxLevel=cfg.max_level,
                criteria=cfg.lk_criteria,
            )
            ok = (st.ravel() == 1) & (err.ravel() <= cfg.lk_max_error)
            return (nxt - pts).reshape(points.shape), ok.reshape(points.shape[:2])
        dense = self._dis.calc(prev, cur, None)
        flow = cv2.remap(dense, points[..., 0], points[..., 1], cv2.INTER_LINEAR, None, _REPLICATE)
        # as LK: lost once the window around the target lies wholly outside the image
        h, w = prev.shape
        half = cfg.window_px // 2
        tx, ty = points[..., 0] + flow[..., 0], points[..., 1] + flow[..., 1]
        inside = (tx >= -half) & (ty >= -half) & (tx <= w - 1 + half) & (ty <= h - 1 + half)
        return flow, inside

    def _motion_bound(self, height_px: int, width_px: int) -> float:
        """`max_motion_px` of a height_px x width_px crop (see the class docstring)."""
        cfg = self.config
        if cfg.backend != "lk" or cfg.max_motion_px == math.inf:
            return cfg.max_motion_px
        window = (cfg.window_px, cfg.window_px)
        blank = np.zeros((height_px, width_px), np.uint8)
        top, _ = cv2.buildOpticalFlowPyramid(blank, window, cfg.max_level, withDerivatives=False)
        return min(cfg.max_motion_px, pyramid_reach_px(cfg.window_px, top + 1))

    def _measure(self, prev: np.ndarray, cur: np.ndarray, points: np.ndarray, camera: str):
        """`_track`, with the motion bound and the forward-backward check where configured:
        (flow, matched, tracked: what `_track` alone kept)."""
        flow, ok = self._track(prev, cur, points)
        tracked = ok.copy()
        bound = self.max_motion_px[camera]
        if bound < math.inf:
            ok &= np.hypot(flow[..., 0], flow[..., 1]) <= bound
        limit = self.config.fb_max_px
        if limit < math.inf:
            back, ok_back = self._track(cur, prev, points + flow)
            loop = flow + back
            ok &= ok_back & (np.hypot(loop[..., 0], loop[..., 1]) <= limit)
        return flow, ok, tracked

    def _smooth(self, flow: np.ndarray, ok: np.ndarray) -> np.ndarray:
        """Gaussian over the matched points only (normalised convolution), then block means."""
        cfg = self.config
        k, s = (cfg.smooth_kernel_cells, cfg.smooth_kernel_cells), cfg.smooth_sigma_cells
        weight = ok.astype(np.float32)
        num = cv2.GaussianBlur(flow * weight[..., None], k, s)
        den = cv2.GaussianBlur(weight, k, s)[..., None]
        smooth = num / np.maximum(den, 1e-6)  # 0 where no neighbour is matched (num = 0)
        rows, cols = smooth.shape[0] // cfg.subsample, smooth.shape[1] // cfg.subsample
        return cv2.resize(smooth, (cols, rows), interpolation=cv2.INTER_AREA)  # block means
