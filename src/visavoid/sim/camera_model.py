"""What a real robot camera does to the image: lens, exposure, colour, noise, blur and JPEG.

MuJoCo renders an ideal pinhole image, evenly exposed, noiseless and sharp. A robot's camera
gives wide-angle distortion, vignetting, auto exposure, a white balance off by a colour cast
(the JetBot's pink), sensor noise, motion blur and the link's JPEG artefacts. A
`CameraModel` holds one camera's properties, drawn per randomised world by
`draw_camera_model`; `CameraModel.apply` turns a render into what that camera would give.
The effects run in a camera's order:

1. lens: the renderer's pinhole camera is set to `render_hfov_deg` (wider than the lens when
   the lens is a fisheye) and `render_size` (smaller than the frame for a soft lens: it
   costs less, too), and the image is remapped to the frame's size and the lens projection
   `r = f tan(alpha theta) / alpha` (alpha 1: pinhole, 0.5: stereographic, towards 0:
   equidistant fisheye) with vignetting; what the pinhole render does not reach stays black,
   as outside a fisheye's image circle. Labels take the same map (nearest), nothing else.
2. motion blur: a linear kernel along the image motion during the exposure, from the
   robot's yaw rate, plus a random shake per frame.
3. sensor noise, then exposure (fixed and auto: the gain amplifies the noise), white
   balance, saturation and colour cast in one colour matrix, and the tone curve (gamma).
4. a JPEG round trip at the link's quality.

The remap tables are made once per image size and model, and reused.

>>> import numpy as np
>>> model = CameraModel(hfov_deg=120.0, lens_alpha=0.5, noise_std=2.0)
>>> rgb, labels = np.full((96, 128, 3), 128, np.uint8), np.ones((96, 128), np.uint8)
>>> out, out_labels = model.apply(rgb, labels, np.random.default_rng(0), frame_hw=(96, 128))
>>> out.shape, out.dtype.name, out_labels.shape, round(model.render_hfov_deg(128, 96))
((96, 128, 3), 'uint8', (96, 128), 123)
>>> CameraModel(sharpness=0.75).render_size(128, 96)
(96, 72)
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from visavoid._validation import check_range

#: JPEG quality of the robot link's camera frames (`visavoid.robot.link.encode_frame`)
JPEG_QUALITY = 85
#: share of drawn cameras whose frames come over the robot link, as JPEG
JPEG_SHARE = 0.5
#: widest pinhole view rendered for a fisheye: tan(70 deg) = 2.7 already spreads the centre
MAX_RENDER_HFOV_DEG = 140.0
#: most a lens centre may magnify the render (pixels of the lens image per render pixel)
MAX_MAGNIFICATION = 1.6
#: mean brightness (0-255) that auto exposure steers a frame to
AUTO_EXPOSURE_TARGET = 118.0

_CIRCLE_EDGE_DEG = 3.0
#: a frame's noise is a crop of a bank this many pixels wider and taller: 4096 crops
_NOISE_MARGIN_PX = 64


@dataclass(frozen=True)
class CameraModel:
    """One camera's optical and electronic properties.

    Attributes:
        hfov_deg: horizontal field of view of the lens, degrees (the Pi camera v2: 62;
            wide-angle lenses up to 160).
        lens_alpha: lens projection `r = f tan(alpha theta) / alpha`, 0.2-1: 1 a pinhole
            (no distortion), 0.5 stereographic, smaller ever more like an equidistant
            fisheye (barrel distortion).
        sharpness: the detail the lens resolves, as a share of the frame's resolution,
            0.5-1: the simulator renders at this share of the frame's width and height.
        vignette: share of brightness lost in the image corners, 0-1.
        exposure: brightness gain, 1 as rendered.
        auto_exposure: 0 a fixed exposure; 1 every frame scaled to a mean brightness of
            `AUTO_EXPOSURE_TARGET` (bright views darken, dark views brighten).
        exposure_ms: shutter time, ms: the robot's own turning blurs the image by its yaw
            rate times this.
        shake_px: length of a random motion blur per frame, up to this many pixels.
        wb_rgb: white balance gains per channel (a colour temperature off by its warm or
            cool cast; a green deficit gives the JetBot's pink).
        cast_rgb: colour offset per channel, 0-255 units.
        gamma: tone curve exponent (out = in ** (1 / gamma)).
        saturation: colour saturation, 1 as rendered, 0 grey.
        noise_std: sensor noise std, 0-255 units before the exposure gain (which
            amplifies it: dark views brightened by auto exposure get noisier).
        jpeg_quality: JPEG round trip at this quality, 1-100; 0 for none.
    """

    hfov_deg: float = 62.0
    lens_alpha: float = 1.0
    sharpness: float = 1.0
    vignette: float = 0.0
    exposure: float = 1.0
    auto_exposure: float = 0.0
    exposure_ms: float = 10.0
    shake_px: float = 0.0
    wb_rgb: tuple[float, float, float] = (1.0, 1.0, 1.0)
    cast_rgb: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gamma: float = 1.0
    saturation: float = 1.0
    noise_std: float = 0.0
    jpeg_quality: int = JPEG_QUALITY

    def __post_init__(self) -> None:
        own = "CameraModel"
        check_range(own, "hfov_deg", self.hfov_deg, 20.0, 170.0)
        check_range(own, "lens_alpha", self.lens_alpha, 0.2, 1.0)
        check_range(own, "sharpness", self.sharpness, 0.5, 1.0)
        check_range(own, "vignette", self.vignette, 0.0, 1.0)
        check_range(own, "exposure", self.exposure, 0.05, 20.0)
        check_range(own, "auto_exposure", self.auto_exposure, 0.0, 1.0)
        check_range(own, "exposure_ms", self.exposure_ms, 0.0, 1000.0)
        check_range(own, "shake_px", self.shake_px, 0.0, 50.0)
        check_range(own, "gamma", self.gamma, 0.2, 5.0)
        check_range(own, "saturation", self.saturation, 0.0, 3.0)
        check_range(own, "noise_std", self.noise_std, 0.0, 50.0)
        check_range(own, "jpeg_quality", self.jpeg_quality, 0, 100, kind=int)
        for name in ("wb_rgb", "cast_rgb"):
            value = getattr(self, name)
            if len(value) != 3 or not all(math.isfinite(v) for v in value):
                raise ValueError(f"CameraModel {name} must be 3 finite numbers. Got {value!r}.")
        if min(self.wb_rgb) < 0:
            raise ValueError(f"CameraModel wb_rgb gains must be >= 0. Got {self.wb_rgb!r}.")

    # ------------------------------------------------------------------ geometry
    def focal_px(self, width_px: int) -> float:
        """Focal length at the image centre, pixels, of an image `width_px` wide."""
        a = self.lens_alpha
        return width_px / 2 * a / math.tan(a * math.radians(self.hfov_deg) / 2)

    def render_hfov_deg(self, width_px: int, height_px: int) -> float:
        """Horizontal field of view of the pinhole render that the lens map reads from,
        degrees: it holds every pixel of the lens image, up to `MAX_RENDER_HFOV_DEG`."""
        return _tables(self, int(height_px), int(width_px)).render_hfov_deg

    def render_size(self, width_px: int, height_px: int) -> tuple[int, int]:
        """(width, height) of the render for a frame of `width_px` x `height_px`, pixels."""
        return _tables(self, int(height_px), int(width_px)).render_wh

    def render_camera(self, camera):
        """`camera` (a `CameraConfig`) with the field of view and size of the pinhole
        render that this lens reads from: the camera the simulator builds."""
        w, h = self.render_size(camera.width_px, camera.height_px)
        fov = self.render_hfov_deg(camera.width_px, camera.height_px)
        return dataclasses.replace(camera, hfov_deg=fov, width_px=w, height_px=h)

    # ------------------------------------------------------------------ the camera
    def apply(
        self,
        rgb: np.ndarray,
        labels: np.ndarray | None,
        rng: np.random.Generator,
        *,
        frame_hw: tuple[int, int],
        yaw_rate_rad_s: float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """What this camera gives for a pinhole render at `render_hfov_deg` and
        `render_size` (`render_camera`).

        Args:
            rgb: (h, w, 3) uint8 render.
            labels: (h, w) uint8 per-pixel classes of the render, or None; they take the
                lens map (nearest; 0 outside the image circle) and nothing else.
            rng: draws the frame's noise and shake (the robot's per-episode generator).
            frame_hw: (H, W) of the camera's frame, pixels.
            yaw_rate_rad_s: the camera's turn rate during the exposure, for motion blur.

        Returns:
            ((H, W, 3) uint8 RGB, (H, W) uint8 labels or None).

        Raises:
            ValueError: the render is not of `render_size`.
        """
        import cv2

        h, w = frame_hw
        t = _tables(self, int(h), int(w))
        if rgb.shape[1::-1] != t.render_wh:
            raise ValueError(
                f"This camera reads a {t.render_wh[0]}x{t.render_wh[1]} render for a {w}x{h} "
                f"frame; got {rgb.shape[1]}x{rgb.shape[0]}. Render with `render_camera`."
            )
        img = rgb
        if t.map1 is not None:
            img = cv2.remap(rgb, t.map1, t.map2, cv2.INTER_LINEAR, borderValue=0)
            if labels is not None:
                labels = cv2.remap(labels, t.near1, t.near2, cv2.INTER_NEAREST, borderValue=0)
        # the frame's draws: shake length and direction, where its noise starts in the bank
        shake, turn, oy, ox = rng.random(4)
        # motion blur: the robot's turn smears along x; the shake in a random direction
        turn_px = abs(yaw_rate_rad_s) * self.exposure_ms / 1000.0 * t.focal_px
        shake *= self.shake_px
        dx, dy = turn_px + shake * math.cos(turn * math.pi), shake * math.sin(turn * math.pi)
        if dx * dx + dy * dy >= 1.0:
            img = cv2.filter2D(img, -1, t.kernel(dx, dy))
        if t.shade is not None:  # vignetting and the image circle
            img = cv2.multiply(img, t.shade, scale=1.0 / 255.0)
        if t.noise_up is not None:  # a crop of the noise banks, added with saturation
            y0, x0 = int(oy * _NOISE_MARGIN_PX), int(ox * _NOISE_MARGIN_PX)
            up, down = t.noise_up[y0 : y0 + h, x0 : x0 + w], t.noise_down[y0 : y0 + h, x0 : x0 + w]
            img = cv2.subtract(cv2.add(img, up), down)
        gain = self.exposure
        if self.auto_exposure > 0:
            mean = max(sum(cv2.mean(img)[:3]) / 3.0, 4.0)
            gain *= min(max(AUTO_EXPOSURE_TARGET / mean, 0.25), 4.0) ** self.auto_exposure
        # exposure, white balance, saturation and colour cast: one colour matrix
        out = cv2.transform(img, t.colour(gain))
        if t.tone is not None:
            out = cv2.LUT(out, t.tone)
        if self.jpeg_quality:
            ok, buf = cv2.imencode(
                ".jpg",
                cv2.cvtColor(out, cv2.COLOR_RGB2BGR),
                [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality],
            )
            if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
                raise RuntimeError("OpenCV could not JPEG-encode the frame.")
            out = cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        return out, labels


@dataclass(frozen=True)
class _Tables:
    """What `CameraModel.apply` precomputes per image size."""

    render_hfov_deg: float
    render_wh: tuple[int, int]
    focal_px: float
    map1: np.ndarray | None  # fixed-point lens map (None: the lens is the render's pinhole)
    map2: np.ndarray | None
    near1: np.ndarray | None  # the same map rounded, for labels
    near2: np.ndarray | None
    shade: np.ndarray | None  # (H, W, 3) uint8 vignetting and image circle, 255: none
    noise_up: np.ndarray | None  # (H+M, W+M, 3) uint8 positive and negative parts of the
    noise_down: np.ndarray | None  # noise: a frame's noise is a crop of them (None: none)
    balance: np.ndarray  # (3, 3) white balance and saturation
    cast: np.ndarray  # (3,) colour offset, 0-255
    tone: np.ndarray | None  # (256,) uint8 tone curve (None: gamma 1)
    _made: dict = dataclasses.field(default_factory=dict)  # the tables below, by key

    def colour(self, gain: float) -> np.ndarray:
        """(3, 4) float32 colour matrix of `cv2.transform`: exposure `gain` (in steps of
        1/64), white balance and saturation, then the cast."""
        key = ("colour", round(gain * 64))
        if key not in self._made:
            m = np.hstack([self.balance * (key[1] / 64), self.cast[:, None]])
            self._made[key] = m.astype(np.float32)
        return self._made[key]

    def kernel(self, dx: float, dy: float) -> np.ndarray:
        """A normalised linear blur kernel along (dx, dy) pixels (in steps of 1/4)."""
        key = ("kernel", round(dx * 4), round(dy * 4))
        if key not in self._made:
            self._made[key] = _line_kernel(key[1] / 4, key[2] / 4)
        return self._made[key]


@functools.lru_cache(maxsize=64)
def _tables(model: CameraModel, h: int, w: int) -> _Tables:
    import cv2

    f_out = model.focal_px(w)
    a = model.lens_alpha
    u = (np.arange(w, dtype=np.float64) + 0.5 - w / 2) / f_out
    v = (np.arange(h, dtype=np.float64) + 0.5 - h / 2) / f_out
    x, y = np.meshgrid(u, v)
    r = np.hypot(x, y)
    theta = np.arctan(a * r) / a  # angle off the optical axis of each lens pixel
    ahead = theta < math.radians(89.0)
    tan_r = np.where(ahead, np.tan(np.minimum(theta, math.radians(89.0))), 0.0)
    scale = np.divide(tan_r, r, out=np.ones_like(r), where=r > 1e-12)
    tx, ty = x * scale, y * scale  # where each lens pixel looks, on the pinhole's image plane
    need = _pinhole_half_tan(model, w / 2 / f_out, h / 2 / f_out)
    # a wider render holds more of the lens image but spreads its centre over fewer pixels:
    # beyond MAX_MAGNIFICATION, the corners stay black (outside the image circle)
    half = min(
        math.atan(need),
        math.atan(MAX_MAGNIFICATION * w / 2 / f_out),
        math.radians(MAX_RENDER_HFOV_DEG) / 2,
    )
    hfov = math.degrees(2 * half)
    # A lens image that the render cannot hold is cut to a round image circle, as a
    # fisheye's: the widest circle of view directions whose pixels the render holds, with
    # a soft edge of `_CIRCLE_EDGE_DEG` (dark corners, or a full circle for the widest).
    rw, rh = max(8, round(w * model.sharpness)), max(8, round(h * model.sharpness))
    t_half = math.tan(half)
    held = ahead & (np.abs(tx) <= t_half) & (np.abs(ty) <= t_half * rh / rw)
    circle = float(theta[~held].min()) if not held.all() else math.inf
    seen = held & (theta < circle)
    identity = a == 1.0 and abs(hfov - model.hfov_deg) < 1e-9 and (rw, rh) == (w, h)
    maps: tuple = (None, None, None, None)
    if not identity:
        f_in = rw / 2 / math.tan(half)  # the render's focal length, render pixels
        mx = np.where(seen, tx * f_in + rw / 2 - 0.5, -10.0).astype(np.float32)
        my = np.where(seen, ty * f_in + rh / 2 - 0.5, -10.0).astype(np.float32)
        maps = (
            *cv2.convertMaps(mx, my, cv2.CV_16SC2),
            *cv2.convertMaps(mx, my, cv2.CV_16SC2, nninterpolation=True),
        )
    corner = math.hypot(w / 2, h / 2) / f_out
    fall = 1.0 - model.vignette * (r / corner) ** 2
    fall *= np.clip((circle - theta) / math.radians(_CIRCLE_EDGE_DEG), 0.0, 1.0)
    shade = None
    if fall.min() < 1.0:
        shade = np.repeat(np.round(255.0 * fall).astype(np.uint8)[..., None], 3, axis=2)
    # Drawing a frame's noise costs more than the rest of the camera (160 us for the bytes
    # of a 128x96 frame); a crop of fixed banks costs nothing, and the frame's generator
    # still picks it.
    noise = (None, None)
    if model.noise_std > 0:
        m = _NOISE_MARGIN_PX
        n = np.round(
            np.random.default_rng([h, w]).standard_normal((h + m, w + m, 3)) * model.noise_std
        )
        noise = (np.clip(n, 0, 255).astype(np.uint8), np.clip(-n, 0, 255).astype(np.uint8))
    tone = None
    if model.gamma != 1.0:
        curve = 255.0 * (np.arange(256) / 255.0) ** (1.0 / model.gamma) + 0.5
        tone = np.clip(curve, 0, 255).astype(np.uint8)
    return _Tables(
        hfov,
        (rw, rh),
        f_out,
        *maps,
        shade,
        *noise,
        _saturation_matrix(model.saturation) @ np.diag(model.wb_rgb),
        np.asarray(model.cast_rgb, np.float64),
        tone,
    )


def _saturation_matrix(saturation: float) -> np.ndarray:
    """(3, 3) RGB matrix that scales colours' distance from their grey (Rec. 601 luma)."""
    luma = np.array([0.299, 0.587, 0.114])
    return saturation * np.eye(3) + (1.0 - saturation) * np.outer(np.ones(3), luma)


def _pinhole_half_tan(model: CameraModel, half_w: float, half_h: float) -> float:
    """tan of the half field of view that a pinhole render needs to hold the whole lens
    image, whose edges lie at x = +-`half_w`, y = +-`half_h` (in lens focal lengths)."""
    a = model.lens_alpha
    s = np.linspace(-1.0, 1.0, 65)
    edge_x = np.concatenate([np.full(65, half_w), s * half_w])  # a side and the top edge
    edge_y = np.concatenate([s * half_h, np.full(65, half_h)])
    r = np.hypot(edge_x, edge_y)
    scale = np.tan(np.minimum(np.arctan(a * r) / a, math.radians(89.0))) / r
    return float(max((edge_x * scale).max(), (edge_y * scale).max() * half_w / half_h))


def _line_kernel(dx: float, dy: float) -> np.ndarray:
    """A normalised linear blur kernel along (dx, dy) pixels, centred."""
    import cv2

    half = math.ceil(max(abs(dx), abs(dy)) / 2)
    k = np.zeros((2 * half + 1, 2 * half + 1), np.float32)
    shift = 4  # sub-pixel end points (cv2 fixed point, 1/16 px)
    p0 = (round((half - dx / 2) * 16), round((half - dy / 2) * 16))
    p1 = (round((half + dx / 2) * 16), round((half + dy / 2) * 16))
    cv2.line(k, p0, p1, 1.0, 1, cv2.LINE_AA, shift)
    return k / max(float(k.sum()), 1e-6)


def draw_camera_model(rng: np.random.Generator) -> CameraModel:
    """A random camera with the spread of small robots' cameras.

    Half the draws are standard lenses (55-80 deg: Pi cameras, webcams; two in five exact
    pinholes, the others with a little barrel distortion), half wide-angle (80-160 deg,
    the wider the rarer, barrel to fisheye: the JetBot's 160 deg lens); about one in four
    shows dark corners or an image circle. The distorting lenses resolve 60-100 % of the
    frame's resolution (wide ones 75-100 %), the pinholes all of it. One in five has the
    JetBot's pink cast (a green deficit of 15-30 %). `JPEG_SHARE` of the cameras send
    their frames over the link (JPEG at `JPEG_QUALITY`), the others straight to the
    computer.
    """
    if rng.random() < 0.5:
        hfov = rng.uniform(55.0, 80.0)
        alpha = 1.0 if rng.random() < 0.4 else rng.uniform(0.85, 1.0)
        sharpness = 1.0 if alpha == 1.0 else rng.uniform(0.6, 1.0)
    else:
        hfov = 80.0 + 80.0 * rng.random() ** 2  # the widest, full-circle fisheyes, rarer
        top = 1.0 - 0.6 * (hfov - 55.0) / 105.0
        alpha = rng.uniform(max(0.2, top - 0.25), top)
        sharpness = rng.uniform(0.75, 1.0)
    wide = (hfov - 55.0) / 105.0
    warm = rng.uniform(-0.2, 0.2)  # colour temperature: + warm (red), - cool (blue)
    tint = rng.uniform(0.15, 0.3) if rng.random() < 0.2 else rng.uniform(-0.08, 0.12)
    wb = (1.0 + warm + 0.3 * tint, 1.0 - tint, 1.0 - warm + 0.2 * tint)
    return CameraModel(
        hfov_deg=float(hfov),
        lens_alpha=float(alpha),
        sharpness=float(sharpness),
        vignette=float(rng.uniform(0.0, 0.3) + 0.3 * wide),
        exposure=float(np.exp(rng.normal(0.0, 0.3))),
        auto_exposure=float(rng.uniform(0.3, 1.0) if rng.random() < 0.5 else 0.0),
        exposure_ms=float(rng.uniform(4.0, 33.0)),
        shake_px=float(rng.uniform(0.0, 2.5)),
        wb_rgb=tuple(float(g) for g in wb),
        cast_rgb=tuple(float(c) for c in rng.uniform(-8.0, 8.0, 3)),
        gamma=float(rng.uniform(0.8, 1.25) if rng.random() < 0.3 else 1.0),
        saturation=float(rng.uniform(0.6, 1.3) if rng.random() < 0.5 else 1.0),
        noise_std=float(rng.uniform(0.5, 5.0)),
        jpeg_quality=JPEG_QUALITY if rng.random() < JPEG_SHARE else 0,
    )


__all__ = [
    "JPEG_QUALITY",
    "JPEG_SHARE",
    "MAX_MAGNIFICATION",
    "MAX_RENDER_HFOV_DEG",
    "CameraModel",
    "draw_camera_model",
]
