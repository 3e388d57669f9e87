"""Texture features of single images, as in Section IV.C of the MRF obstacle-map paper.

The paper's basic features are "a standard set of texture filter responses": two scales of
Gabor filters at six orientations and two scales of difference-of-Gaussian (DoG) filters
(its Figure 3), and for each filter the raw response, its absolute value, and the maximum and
the mean of the absolute value over a local area; plus patch-averaged RGB. Each image region
(a node of the MRF) gets one feature vector `X^i`, which the per-region logistic model weighs
(`A(X, θ) = 2σ(Xᵀθ) - 1`) with an L1 penalty that selects the few features the hardware must
compute.

Here a region is a cell of `cell_px` pixels (8x8 by default) on a grid anchored at the image's
top-left pixel, and `FilterBank.transform` maps an (H, W, 3) uint8 RGB image to an
(H // cell_h, W // cell_w, F) float32 array, one feature vector per cell. For each filter, in
the order of `FilterBank.filters`, four columns:

- ``raw``: the mean over the cell of the filter response,
- ``abs``: the mean over the cell of the absolute response,
- ``abs_max``: the maximum of the absolute response over the cell's local area,
- ``abs_mean``: the mean of the absolute response over the cell's local area,

where the local area is the `pool_cells` x `pool_cells` block of cells centred on the cell,
clipped to the grid (so border cells pool over fewer pixels, none of them invented). Then,
with `colour`, the mean R, G and B of the cell. `FilterBank.feature_names` names each column.

Filtering runs on the luminance `0.299 R + 0.587 G + 0.114 B` scaled to [0, 1]: the
correlation with each kernel of `filters()` that `cv2.filter2D` computes, with reflected
borders (OpenCV's BORDER_REFLECT_101), over the whole image before the cell grid is cut out of
it (the Gabor filters through one shared DFT of the image, the DoG filters as separable blurs).
Everything else is OpenCV calls on whole planes: no Python loop over cells or pixels.
Rows and columns past the last whole cell (the bottom `H % cell_h` rows and the right
`W % cell_w` columns) get no cell of their own but still feed the filters of the cells beside
them. Gabor kernels have zero mean and unit L1 norm, so a grating of the matched wavelength
and orientation with amplitude `a` (in [0, 1] intensity units) gives responses of about
`±0.79 a`; DoG kernels are differences of two unit-sum Gaussians, so they are zero-mean too
and a bright Gaussian blob of the matched size `sqrt(surround_ratio) * sigma` gives the same
peak response at every scale. All features are bounded: |Gabor| <= 0.5, |DoG| <= 1, RGB in
[0, 1].
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from visavoid._validation import check_range

_BORDER = cv2.BORDER_REFLECT_101
_STATS = ("raw", "abs", "abs_max", "abs_mean")
_GREY_WEIGHTS = (0.299, 0.587, 0.114)  # OpenCV's RGB -> grey (ITU-R BT.601)
_OWNER = "FilterBankConfig"


def _check(name: str, value: object, low: float | None, *, hint: str, **kwargs) -> None:
    """`check_range` with a sentence on how to fix the value appended to its message."""
    try:
        check_range(_OWNER, name, value, low, **kwargs)  # type: ignore[arg-type]
    except ValueError as exc:
        raise ValueError(f"{exc} {hint}") from None


def _as_tuple(name: str, value: object, example: str, *, allow_empty: bool) -> tuple:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise ValueError(
            f"The {name!r} parameter of {_OWNER} must be a tuple of numbers, e.g. {example}. "
            f"Got {value!r} instead."
        )
    if not value and not allow_empty:
        raise ValueError(
            f"The {name!r} parameter of {_OWNER} must hold at least one value, e.g. {example}. "
            f"Got {value!r} instead."
        )
    return tuple(value)


@dataclass(frozen=True)
class FilterBankConfig:
    """Parameters of `FilterBank`; the defaults give the paper's 14 filters on 8x8 cells.

    The paper names the filter families and counts (Figure 3) but no sizes; the defaults put
    the two Gabor scales an octave apart, at and below the cell size, and the DoG scales an
    octave apart over the same band (see docs/filter-bank-notes.md).

    A Gabor kernel of wavelength λ and orientation θ is, at column offset x and row offset y
    from its centre (px), with `u = -x sin θ - y cos θ` (across the stripes) and
    `t = x cos θ - y sin θ` (along them), and σ = `gabor_sigma_per_wavelength` λ:
    `exp(-u²/2σ² - γ² t²/2σ²) (cos(2π u/λ + ψ) - c)`, with `c` making its mean zero, then
    scaled to unit L1 norm. θ is the direction of the stripes the filter matches, in degrees
    counterclockwise from the image's x axis as displayed (y up on screen): 0° matches
    horizontal stripes, 90° vertical ones. The orientations are `180° k / gabor_orientations`.

    Attributes:
        cell_px: (height, width) of one cell, px; an int means a square cell.
        gabor_wavelengths_px: carrier wavelength of each Gabor scale, px (at least 2: below
            it the carrier aliases). Empty: no Gabor filters.
        gabor_orientations: orientations per Gabor scale, evenly spaced over 180°.
        gabor_sigma_per_wavelength: envelope standard deviation across the stripes, in
            wavelengths (0.56: a one-octave frequency bandwidth).
        gabor_aspect: γ, the envelope's across/along ratio of standard deviations (0.5: the
            envelope is twice as long along the stripes as across them).
        gabor_phase_deg: ψ, the carrier's phase, degrees (0: even, bar-like kernels;
            90: odd, edge-like ones).
        dog_sigmas_px: centre standard deviation of each DoG scale, px. Empty: no DoG.
        dog_surround_ratio: surround standard deviation over centre standard deviation.
        truncate_sigmas: kernels reach this many of their largest standard deviation (the
            Gabor envelope along its stripes, the DoG surround) from their centre.
        pool_cells: side of the local area of `abs_max` and `abs_mean`, cells (odd; the
            area is centred on its cell).
        colour: append the cell's mean R, G and B (three columns).

    >>> cfg = FilterBankConfig()
    >>> cfg.cell_px, cfg.n_filters, cfg.n_features
    ((8, 8), 14, 59)
    """

    cell_px: tuple[int, int] = (8, 8)  # int accepted: a square cell
    gabor_wavelengths_px: tuple[float, ...] = (4.0, 8.0)  # two scales, an octave apart
    gabor_orientations: int = 6  # 0, 30, ..., 150 degrees
    gabor_sigma_per_wavelength: float = 0.56  # one-octave bandwidth
    gabor_aspect: float = 0.5  # envelope twice as long along the stripes
    gabor_phase_deg: float = 0.0  # even (cosine) carrier
    dog_sigmas_px: tuple[float, ...] = (1.0, 2.0)  # two scales, an octave apart
    dog_surround_ratio: float = 1.6  # Marr-Hildreth's approximation of the Laplacian
    truncate_sigmas: float = 3.0
    pool_cells: int = 3  # 24x24 px local area with 8x8 cells
    colour: bool = True

    def __post_init__(self) -> None:
        cell = self.cell_px
        if isinstance(cell, int) and not isinstance(cell, bool):
            cell = (cell, cell)
        cell = _as_tuple("cell_px", cell, "(8, 8)", allow_empty=False)
        if len(cell) != 2:
            raise ValueError(
                f"The 'cell_px' parameter of {_OWNER} must be an int or a (height, width) "
                f"pair of ints, e.g. (8, 8). Got {self.cell_px!r} instead."
            )
        for i, v in enumerate(cell):
            _check(f"cell_px[{i}]", v, 1, kind=int, hint="Use a whole number of pixels, e.g. 8.")
        object.__setattr__(self, "cell_px", (int(cell[0]), int(cell[1])))

        wavelengths = _as_tuple(
            "gabor_wavelengths_px", self.gabor_wavelengths_px, "(4.0, 8.0)", allow_empty=True
        )
        for i, v in enumerate(wavelengths):
            _check(
                f"gabor_wavelengths_px[{i}]", v, 2.0,
                hint="Wavelengths under 2 px alias (Nyquist); use 4.0 or more.",
            )  # fmt: skip
        object.__setattr__(self, "gabor_wavelengths_px", tuple(float(v) for v in wavelengths))
        sigmas = _as_tuple("dog_sigmas_px", self.dog_sigmas_px, "(1.0, 2.0)", allow_empty=True)
        for i, v in enumerate(sigmas):
            _check(f"dog_sigmas_px[{i}]", v, 0.0, low_open=True, hint="Use e.g. 1.0.")
        object.__setattr__(self, "dog_sigmas_px", tuple(float(v) for v in sigmas))

        _check("gabor_orientations", self.gabor_orientations, 1, kind=int, hint="The paper uses 6.")
        _check(
            "gabor_sigma_per_wavelength", self.gabor_sigma_per_wavelength, 0.0, low_open=True,
            hint="0.56 gives a one-octave bandwidth.",
        )  # fmt: skip
        _check("gabor_aspect", self.gabor_aspect, 0.0, low_open=True, hint="Use e.g. 0.5.")
        _check("gabor_phase_deg", self.gabor_phase_deg, None, hint="Use 0 (even) or 90 (odd).")
        _check(
            "dog_surround_ratio", self.dog_surround_ratio, 1.0, low_open=True,
            hint="The surround must be wider than the centre; 1.6 approximates a Laplacian.",
        )  # fmt: skip
        _check(
            "truncate_sigmas", self.truncate_sigmas, 1.0,
            hint="Shorter kernels cut their Gaussians off; 3.0 keeps 99.7 % of each.",
        )  # fmt: skip
        _check("pool_cells", self.pool_cells, 1, kind=int, hint="Use an odd number, e.g. 3.")
        if self.pool_cells % 2 == 0:
            raise ValueError(
                f"The 'pool_cells' parameter of {_OWNER} must be odd, so that the local area "
                f"is centred on its cell. Got {self.pool_cells!r} instead; use "
                f"{self.pool_cells - 1} or {self.pool_cells + 1}."
            )
        if not isinstance(self.colour, bool):
            raise ValueError(
                f"The 'colour' parameter of {_OWNER} must be True or False. "
                f"Got {self.colour!r} instead."
            )
        if self.n_features == 0:
            raise ValueError(
                f"{_OWNER} gives no features: 'gabor_wavelengths_px' and 'dog_sigmas_px' are "
                "empty and 'colour' is False. Give at least one filter scale or set colour=True."
            )

    @property
    def orientations_deg(self) -> tuple[float, ...]:
        """Gabor orientations, degrees: `180 k / gabor_orientations`, k = 0, 1, ..."""
        return tuple(180.0 * k / self.gabor_orientations for k in range(self.gabor_orientations))

    @property
    def n_filters(self) -> int:
        """Number of filters: Gabor scales x orientations plus DoG scales."""
        return len(self.gabor_wavelengths_px) * self.gabor_orientations + len(self.dog_sigmas_px)

    @property
    def n_features(self) -> int:
        """Number of feature columns: four per filter, plus three with `colour`."""
        return len(_STATS) * self.n_filters + (3 if self.colour else 0)


def _gabor_kernel(cfg: FilterBankConfig, wavelength_px: float, theta_deg: float) -> np.ndarray:
    sigma = cfg.gabor_sigma_per_wavelength * wavelength_px
    radius = math.ceil(cfg.truncate_sigmas * sigma * max(1.0, 1.0 / cfg.gabor_aspect))
    y, x = np.mgrid[-radius : radius + 1, -radius : radius + 1].astype(np.float64)
    theta = math.radians(theta_deg)
    u = -x * math.sin(theta) - y * math.cos(theta)  # across the stripes
    t = x * math.cos(theta) - y * math.sin(theta)  # along the stripes
    envelope = np.exp(-(u**2 + (cfg.gabor_aspect * t) ** 2) / (2 * sigma**2))
    carrier = np.cos(2 * math.pi * u / wavelength_px + math.radians(cfg.gabor_phase_deg))
    kernel = envelope * (carrier - np.sum(envelope * carrier) / np.sum(envelope))
    return kernel / np.sum(np.abs(kernel))


def _gaussian_1d(size: int, sigma: float) -> np.ndarray:
    return cv2.getGaussianKernel(size, sigma, cv2.CV_64F)[:, 0]


class FilterBank:
    """Gabor and difference-of-Gaussian texture features per image cell (Section IV.C).

    Args:
        config: the filters, cell size and pooling; defaults to `FilterBankConfig()`.

    >>> bank = FilterBank()
    >>> image = np.random.default_rng(0).integers(0, 256, (48, 64, 3), dtype=np.uint8)
    >>> features = bank.transform(image)
    >>> features.shape, features.dtype, len(bank.feature_names())
    ((6, 8, 59), dtype('float32'), 59)
    >>> bank.feature_names()[2], bank.feature_names()[-4], bank.feature_names()[-1]
    ('gabor_s1_o0_abs_max', 'dog_s2_abs_mean', 'rgb_b_mean')
    """

    def __init__(self, config: FilterBankConfig | None = None) -> None:
        self.config = config if config is not None else FilterBankConfig()
        cfg = self.config
        self._gabor: dict[str, np.ndarray] = {}
        for s, wavelength in enumerate(cfg.gabor_wavelengths_px, start=1):
            for theta in cfg.orientations_deg:
                self._gabor[f"gabor_s{s}_o{theta:g}"] = _gabor_kernel(cfg, wavelength, theta)
        # DoG: (1-D centre Gaussian, 1-D surround Gaussian), both of the surround's length
        self._dog: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for s, sigma in enumerate(cfg.dog_sigmas_px, start=1):
            surround = cfg.dog_surround_ratio * sigma
            size = 2 * math.ceil(cfg.truncate_sigmas * surround) + 1
            self._dog[f"dog_s{s}"] = (_gaussian_1d(size, sigma), _gaussian_1d(size, surround))
        self._gabor_radius = max((k.shape[0] // 2 for k in self._gabor.values()), default=0)
        self._cell_kernel = np.ones(cfg.cell_px, np.uint8)
        self._pool_kernel = np.ones((cfg.pool_cells, cfg.pool_cells), np.uint8)
        self._spectra: dict[tuple[int, int], tuple[int, int, list[np.ndarray]]] = {}

    def __repr__(self) -> str:
        return f"FilterBank({self.config!r})"

    def filters(self) -> dict[str, np.ndarray]:
        """The kernels, name -> (k, k) float64 correlation kernel, in feature order.

        Gabor kernels first (scale by scale, orientations in increasing order), then the DoG
        kernels (centre Gaussian minus surround Gaussian; `transform` applies them as two
        separable blurs). Each kernel's side is odd; the sides differ with the scale.
        """
        out = {name: k.copy() for name, k in self._gabor.items()}
        for name, (centre, surround) in self._dog.items():
            out[name] = np.outer(centre, centre) - np.outer(surround, surround)
        return out

    def feature_names(self) -> list[str]:
        """One name per feature column, e.g. "gabor_s1_o30_abs_max" or "rgb_g_mean"."""
        names = [f"{f}_{stat}" for f in [*self._gabor, *self._dog] for stat in _STATS]
        if self.config.colour:
            names += ["rgb_r_mean", "rgb_g_mean", "rgb_b_mean"]
        return names

    def grid_shape(self, height_px: int, width_px: int) -> tuple[int, int]:
        """(rows, cols) of the cell grid of an image of `height_px` x `width_px` pixels."""
        ch, cw = self.config.cell_px
        return height_px // ch, width_px // cw

    def transform(self, images: np.ndarray) -> np.ndarray:
        """Features of each cell of one image or of a batch.

        Args:
            images: (H, W, 3) uint8 RGB image, or a batch (N, H, W, 3) of them. H and W need
                not be multiples of the cell size: the cell grid starts at the top-left pixel
                and the rows and columns past the last whole cell get no cell.

        Returns:
            (H // cell_h, W // cell_w, F) float32 features, or (N, H // cell_h, W // cell_w, F)
            for a batch; F = `config.n_features`, columns named by `feature_names()`.
            `features.reshape(-1, F)` gives one row per cell for a per-region classifier.

        Raises:
            ValueError: if `images` is not uint8, not of shape (H, W, 3) or (N, H, W, 3), or
                smaller than one cell.
        """
        images = self._check_images(images)
        if images.ndim == 3:
            return self._transform_one(images)
        rows, cols = self.grid_shape(*images.shape[1:3])
        out = np.empty((len(images), rows, cols, self.config.n_features), np.float32)
        for i, image in enumerate(images):
            out[i] = self._transform_one(image)
        return out

    def _check_images(self, images: np.ndarray) -> np.ndarray:
        images = np.asarray(images)
        shape = images.shape
        if images.ndim not in (3, 4) or shape[-1] != 3:
            hint = "Pass an RGB image (H, W, 3) or a batch (N, H, W, 3)."
            if images.ndim == 2:
                hint = "Convert a grey image with cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)."
            elif images.ndim in (3, 4) and shape[-1] == 4:
                hint = "Drop the alpha channel with image[..., :3]."
            raise ValueError(
                f"FilterBank.transform expects an RGB image of shape (H, W, 3) or a batch of "
                f"shape (N, H, W, 3); got shape {shape}. {hint}"
            )
        if images.dtype != np.uint8:
            raise ValueError(
                f"FilterBank.transform expects uint8 RGB images; got dtype {images.dtype}. "
                "Convert images in [0, 1] with (np.clip(image, 0, 1) * 255).round()"
                ".astype(np.uint8)."
            )
        height, width = shape[-3:-1]
        ch, cw = self.config.cell_px
        if height < ch or width < cw:
            raise ValueError(
                f"An image of {height}x{width} px (H x W) is smaller than one cell of "
                f"{ch}x{cw} px; pass images of at least {ch}x{cw} px or use a smaller "
                "'cell_px'."
            )
        return images

    def _gabor_spectra(self, height: int, width: int) -> tuple[int, int, list[np.ndarray]]:
        """DFT size and the Gabor kernels' spectra for images of `height` x `width` px."""
        key = (height, width)
        if key not in self._spectra:
            pad = self._gabor_radius
            dh = cv2.getOptimalDFTSize(height + 2 * pad)
            dw = cv2.getOptimalDFTSize(width + 2 * pad)
            spectra = []
            for kernel in self._gabor.values():
                r = kernel.shape[0] // 2
                placed = np.zeros((dh, dw), np.float32)
                placed[: 2 * r + 1, : 2 * r + 1] = kernel
                spectra.append(cv2.dft(np.roll(placed, (-r, -r), axis=(0, 1))))
            if len(self._spectra) >= 8:  # a few image sizes in use at a time
                self._spectra.clear()
            self._spectra[key] = (dh, dw, spectra)
        return self._spectra[key]

    def _responses(self, grey: np.ndarray) -> Iterator[np.ndarray]:
        """Yield each filter's (H, W) float32 response to `grey`, in `filters()` order.

        Gabor filters share one DFT of the image, reflect-padded by the largest kernel radius
        (so the circular convolution equals `cv2.filter2D` with BORDER_REFLECT_101, and costs
        about a third of it); the DoG filters are two separable Gaussian blurs each.
        """
        height, width = grey.shape
        if self._gabor:
            dh, dw, spectra = self._gabor_spectra(height, width)
            pad = self._gabor_radius
            padded = cv2.copyMakeBorder(
                grey, pad, dh - height - pad, pad, dw - width - pad, _BORDER
            )
            image_spectrum = cv2.dft(padded)
            for spectrum in spectra:
                product = cv2.mulSpectrums(image_spectrum, spectrum, 0, conjB=True)
                full = cv2.idft(product, flags=cv2.DFT_SCALE | cv2.DFT_REAL_OUTPUT)
                yield full[pad : pad + height, pad : pad + width]
        for centre, surround in self._dog.values():
            c = cv2.sepFilter2D(grey, cv2.CV_32F, centre, centre, borderType=_BORDER)
            s = cv2.sepFilter2D(grey, cv2.CV_32F, surround, surround, borderType=_BORDER)
            yield cv2.subtract(c, s)

    def _transform_one(self, image: np.ndarray) -> np.ndarray:
        cfg = self.config
        ch, cw = cfg.cell_px
        rows, cols = self.grid_shape(*image.shape[:2])
        hc, wc = rows * ch, cols * cw
        rgb = np.ascontiguousarray(image, dtype=np.float32) * np.float32(1 / 255)
        grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        p = cfg.pool_cells
        # cells of the local area inside the grid, for the clipped mean
        count = cv2.boxFilter(
            np.ones((rows, cols), np.float32), -1, (p, p), normalize=False,
            borderType=cv2.BORDER_CONSTANT,
        )  # fmt: skip

        n = cfg.n_filters
        out = np.empty((rows, cols, cfg.n_features), np.float32)
        stats = out[..., : len(_STATS) * n].reshape(rows, cols, n, len(_STATS))
        size = (cols, rows)
        for k, response in enumerate(self._responses(grey)):
            response = response[:hc, :wc]
            magnitude = np.abs(response)
            cell_abs = cv2.resize(magnitude, size, interpolation=cv2.INTER_AREA)  # exact means
            # anchor (0, 0): each cell's top-left pixel gets the maximum over the cell
            cell_max = cv2.dilate(magnitude, self._cell_kernel, anchor=(0, 0))[::ch, ::cw]
            stats[..., k, 0] = cv2.resize(response, size, interpolation=cv2.INTER_AREA)
            stats[..., k, 1] = cell_abs
            # dilate's default border never wins a maximum: the area is clipped to the grid
            stats[..., k, 2] = cv2.dilate(cell_max, self._pool_kernel)
            total = cv2.boxFilter(
                cell_abs, -1, (p, p), normalize=False, borderType=cv2.BORDER_CONSTANT
            )
            stats[..., k, 3] = total / count
        if cfg.colour:
            out[..., -3:] = cv2.resize(rgb[:hc, :wc], size, interpolation=cv2.INTER_AREA)
        return out


def _reference_transform(bank: FilterBank, image: np.ndarray) -> np.ndarray:
    """`FilterBank.transform` of one image by explicit loops over cells, in float64.

    The slow, independent definition the tests and the benchmark compare against: the 2-D
    kernels of `bank.filters()` correlated with a reflect-padded grey image cell by cell, and
    the local areas gathered cell by cell.
    """
    cfg = bank.config
    ch, cw = cfg.cell_px
    rows, cols = bank.grid_shape(*image.shape[:2])
    rgb = image.astype(np.float64) / 255
    grey = rgb @ np.array(_GREY_WEIGHTS)
    kernels = list(bank.filters().values())
    n, half = len(kernels), cfg.pool_cells // 2
    out = np.zeros((rows, cols, cfg.n_features))
    blocks = np.zeros((rows, cols, n, ch, cw))  # |response| of every pixel, cell by cell
    for k, kernel in enumerate(kernels):
        r = kernel.shape[0] // 2
        padded = np.pad(grey, r, mode="reflect")  # numpy's "reflect" is BORDER_REFLECT_101
        for i in range(rows):
            for j in range(cols):
                window = padded[i * ch : (i + 1) * ch + 2 * r, j * cw : (j + 1) * cw + 2 * r]
                views = np.lib.stride_tricks.sliding_window_view(window, kernel.shape)
                response = np.tensordot(views, kernel, axes=([2, 3], [0, 1]))  # (ch, cw)
                out[i, j, 4 * k] = response.mean()
                out[i, j, 4 * k + 1] = np.abs(response).mean()
                blocks[i, j, k] = np.abs(response)
    for i in range(rows):
        for j in range(cols):
            area = blocks[max(i - half, 0) : i + half + 1, max(j - half, 0) : j + half + 1]
            for k in range(n):
                out[i, j, 4 * k + 2] = area[:, :, k].max()
                out[i, j, 4 * k + 3] = area[:, :, k].mean()
            if cfg.colour:
                out[i, j, -3:] = rgb[i * ch : (i + 1) * ch, j * cw : (j + 1) * cw].mean(axis=(0, 1))
    return out


def save_filter_picture(path: str | os.PathLike, bank: FilterBank, *, dpi: int = 100) -> int:
    """Draw the filter set as the paper's Figure 3 does and save it as a PNG.

    One row per Gabor scale (orientations left to right), then one row of DoG filters; every
    kernel is drawn on a canvas of the largest kernel's size, so the scales keep their relative
    sizes, in grey with zero at mid-grey and each kernel's own symmetric range.

    Args:
        path: the PNG file to write.
        bank: the filter bank to draw.
        dpi: resolution of the PNG, dots per inch.

    Returns:
        The number of filter panels drawn (one per filter).

    Raises:
        ValueError: if the bank has no filters (colour features only).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cfg = bank.config
    kernels = bank.filters()
    if not kernels:
        raise ValueError(
            "The filter bank has no filters to draw (no Gabor wavelengths and no DoG sigmas); "
            "give FilterBankConfig at least one of 'gabor_wavelengths_px' or 'dog_sigmas_px'."
        )
    n_gabor_rows = len(cfg.gabor_wavelengths_px)
    layout = [[f"gabor_s{s + 1}_o{t:g}" for t in cfg.orientations_deg] for s in range(n_gabor_rows)]
    if cfg.dog_sigmas_px:
        layout.append([f"dog_s{s + 1}" for s in range(len(cfg.dog_sigmas_px))])
    n_cols = max(len(row) for row in layout)
    side = max(k.shape[0] for k in kernels.values())
    fig, axes = plt.subplots(
        len(layout), n_cols, figsize=(1.3 * n_cols, 1.45 * len(layout)), squeeze=False
    )
    panels = 0
    try:
        for r, row in enumerate(layout):
            for c in range(n_cols):
                ax = axes[r][c]
                ax.set_axis_off()
                if c >= len(row):
                    continue
                kernel = kernels[row[c]]
                canvas = np.zeros((side, side))
                o = (side - kernel.shape[0]) // 2
                canvas[o : o + kernel.shape[0], o : o + kernel.shape[1]] = kernel
                vmax = float(np.abs(kernel).max())
                ax.imshow(canvas, cmap="gray", vmin=-vmax, vmax=vmax, interpolation="nearest")
                ax.set_title(row[c].replace("_", " "), fontsize=7)
                panels += 1
        height_in = fig.get_size_inches()[1]
        fig.suptitle(
            f"{cfg.n_filters} filters: Gabor at {n_gabor_rows} scales x "
            f"{cfg.gabor_orientations} orientations, DoG at {len(cfg.dog_sigmas_px)} scales",
            fontsize=8,
            y=1 - 0.12 / height_in,
        )
        fig.subplots_adjust(
            left=0.01, right=0.99, bottom=0.01, top=1 - 0.55 / height_in, wspace=0.08, hspace=0.3
        )  # a fixed grid: tight_layout would cost more than the drawing
        fig.savefig(path, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    return panels
