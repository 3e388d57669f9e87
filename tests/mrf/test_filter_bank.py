"""Texture filter bank: shapes and names, orientation and scale selectivity, the per-cell loop
reference, colour means, the crop rule, input and config errors, and the filter picture."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from visavoid.mrf.filter_bank import (
    FilterBank,
    FilterBankConfig,
    _reference_transform,
    save_filter_picture,
)

ORIENTATIONS = (0, 30, 60, 90, 120, 150)


def random_image(shape, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, shape, dtype=np.uint8)


def grey_to_rgb(grey: np.ndarray) -> np.ndarray:
    return np.repeat(np.clip(grey, 0, 255).astype(np.uint8)[..., None], 3, axis=2)


def stripes(direction_deg: float, wavelength_px: float, size: int = 64) -> np.ndarray:
    """A sinusoidal grating whose stripes run at `direction_deg` counterclockwise from the
    x axis as seen on screen (rows grow downwards): 0 horizontal, 90 vertical stripes."""
    y, x = np.mgrid[0:size, 0:size].astype(np.float64)
    a = math.radians(direction_deg)
    across = x * math.sin(a) + y * math.cos(a)  # constant along (cos a, -sin a) in (x, row)
    return grey_to_rgb(127.5 + 100 * np.cos(2 * np.pi * across / wavelength_px))


def blobs(sd_px: float, spacing_px: int = 16, size: int = 64) -> np.ndarray:
    """Bright Gaussian blobs of standard deviation `sd_px` on a dark ground, on a grid."""
    y, x = np.mgrid[0:size, 0:size].astype(np.float64)
    image = np.zeros((size, size))
    for cy in range(spacing_px // 2, size, spacing_px):
        for cx in range(spacing_px // 2, size, spacing_px):
            image += np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * sd_px**2))
    return grey_to_rgb(40 + 180 * image)


def column(bank: FilterBank, features: np.ndarray, name: str) -> np.ndarray:
    return features[..., bank.feature_names().index(name)]


def test_output_shape_and_feature_count_match_the_names():
    bank = FilterBank()
    features = bank.transform(random_image((48, 64, 3)))
    names = bank.feature_names()
    assert features.shape == (6, 8, 59) and features.dtype == np.float32
    assert len(names) == len(set(names)) == features.shape[-1] == bank.config.n_features
    assert len(bank.filters()) == 14  # two Gabor scales x six orientations + two DoG scales
    for name in ("gabor_s1_o30_abs_max", "gabor_s2_o150_raw", "dog_s2_abs_mean", "rgb_g_mean"):
        assert name in names
    assert np.isfinite(features).all()

    plain = FilterBank(FilterBankConfig(colour=False, cell_px=(4, 16), gabor_orientations=4))
    out = plain.transform(random_image((48, 64, 3)))
    assert out.shape == (12, 4, 4 * (2 * 4 + 2)) == (12, 4, len(plain.feature_names()))
    assert not any(n.startswith("rgb") for n in plain.feature_names())
    assert "gabor_s1_o45_abs" in plain.feature_names()


def test_batch_equals_image_by_image():
    bank = FilterBank()
    batch = np.stack([random_image((40, 48, 3), seed) for seed in range(3)])
    out = bank.transform(batch)
    assert out.shape == (3, 5, 6, 59)
    for image, features in zip(batch, out, strict=True):
        assert_allclose(features, bank.transform(image), rtol=0, atol=0)
    assert bank.transform(batch[:0]).shape == (0, 5, 6, 59)


@pytest.mark.parametrize("scale, wavelength_px", [(1, 4.0), (2, 8.0)])
@pytest.mark.parametrize("direction_deg", [90, 0, 30, 150])
def test_gabor_responds_most_at_the_stripe_orientation(scale, wavelength_px, direction_deg):
    bank = FilterBank()
    features = bank.transform(stripes(direction_deg, wavelength_px))
    energy = {
        o: float(column(bank, features, f"gabor_s{scale}_o{o}_abs_mean")[2:-2, 2:-2].mean())
        for o in ORIENTATIONS  # interior cells: reflected borders break oblique gratings
    }
    ranked = sorted(energy, key=energy.get, reverse=True)
    assert ranked[0] == direction_deg, energy
    assert energy[ranked[0]] > 5 * energy[ranked[1]], energy
    # a matched grating of amplitude a gives |response| of mean about (pi / 4) a (2 / pi)
    assert energy[direction_deg] == pytest.approx(100 / 255 / 2, rel=0.1)


def test_orthogonal_stripes_swap_the_vertical_and_horizontal_gabors():
    bank = FilterBank()
    vertical = bank.transform(stripes(90, 8.0))
    horizontal = bank.transform(stripes(0, 8.0))
    v90, v0 = (column(bank, vertical, f"gabor_s2_o{o}_abs").mean() for o in (90, 0))
    h90, h0 = (column(bank, horizontal, f"gabor_s2_o{o}_abs").mean() for o in (90, 0))
    assert v90 > 20 * v0 and h0 > 20 * h90


@pytest.mark.parametrize("matched, other", [(1, 2), (2, 1)])
def test_dog_prefers_blobs_of_its_own_scale(matched, other):
    bank = FilterBank()
    sigma = bank.config.dog_sigmas_px[matched - 1]
    features = bank.transform(blobs(math.sqrt(bank.config.dog_surround_ratio) * sigma))
    mine = column(bank, features, f"dog_s{matched}_abs_max").mean()
    theirs = column(bank, features, f"dog_s{other}_abs_max").mean()
    assert mine > 1.3 * theirs, (mine, theirs)


@pytest.mark.parametrize(
    "config, shape",
    [
        (FilterBankConfig(), (43, 61, 3)),  # remainder rows and columns cropped
        (FilterBankConfig(), (16, 24, 3)),  # kernels wider than the image
        (
            FilterBankConfig(
                cell_px=(6, 10), pool_cells=5, gabor_phase_deg=90.0, gabor_orientations=3,
                gabor_wavelengths_px=(5.0,), dog_sigmas_px=(1.5,), gabor_aspect=1.0,
            ),
            (30, 52, 3),
        ),
    ],
    ids=["default", "small-image", "odd-phase-rectangular-cells"],
)  # fmt: skip
def test_per_cell_features_equal_the_explicit_loop_reference(config, shape):
    bank = FilterBank(config)
    image = random_image(shape, seed=3)
    assert_allclose(bank.transform(image), _reference_transform(bank, image), rtol=1e-4, atol=1e-5)


def test_patch_averaged_rgb_is_the_cell_mean():
    bank = FilterBank(FilterBankConfig(cell_px=(8, 4)))
    image = random_image((35, 22, 3), seed=4)  # 4 x 5 cells, 3 rows and 2 columns cropped
    features = bank.transform(image)
    expected = image[:32, :20].reshape(4, 8, 5, 4, 3).astype(np.float64).mean(axis=(1, 3)) / 255
    assert_allclose(features[..., -3:], expected, rtol=1e-6, atol=1e-7)
    assert bank.feature_names()[-3:] == ["rgb_r_mean", "rgb_g_mean", "rgb_b_mean"]


def test_pixels_past_the_last_cell_feed_the_filters_but_get_no_cell():
    bank = FilterBank()
    image = random_image((53, 70, 3), seed=5)
    changed = image.copy()
    changed[48:, :] = 255 - changed[48:, :]  # only the cropped bottom rows
    a, b = bank.transform(image), bank.transform(changed)
    assert a.shape == (6, 8, 59)
    assert_allclose(a[..., -3:], b[..., -3:], rtol=0, atol=0)  # colour of the cells unchanged
    assert np.abs(a[-1, :, :-3] - b[-1, :, :-3]).max() > 1e-3  # filters see past the crop


def test_flat_image_gives_zero_filter_responses():
    bank = FilterBank()
    features = bank.transform(np.full((32, 40, 3), (200, 100, 50), np.uint8))
    assert np.abs(features[..., :-3]).max() < 1e-5
    assert_allclose(features[0, 0, -3:], np.array([200, 100, 50]) / 255, rtol=1e-6)


def test_mirroring_the_image_swaps_mirror_orientations():
    bank = FilterBank()
    image = random_image((40, 64, 3), seed=6)
    names = bank.feature_names()
    mirrored = bank.transform(image[:, ::-1])[:, ::-1]

    def mirror_name(name: str) -> str:
        for o in (30, 60):
            if f"_o{o}_" in name:
                return name.replace(f"_o{o}_", f"_o{180 - o}_")
            if f"_o{180 - o}_" in name:
                return name.replace(f"_o{180 - o}_", f"_o{o}_")
        return name

    order = [names.index(mirror_name(n)) for n in names]
    assert order != list(range(len(names)))
    assert_allclose(bank.transform(image), mirrored[..., order], atol=1e-5)


def test_kernels_are_zero_mean_and_normalised():
    bank = FilterBank()
    kernels = bank.filters()
    assert list(kernels) == [f"gabor_s{s}_o{o}" for s in (1, 2) for o in ORIENTATIONS] + [
        "dog_s1",
        "dog_s2",
    ]
    for name, kernel in kernels.items():
        assert kernel.ndim == 2 and kernel.shape[0] == kernel.shape[1] and kernel.shape[0] % 2
        assert abs(kernel.sum()) < 1e-9, name
        if name.startswith("gabor"):
            assert np.abs(kernel).sum() == pytest.approx(1.0)
    assert kernels["gabor_s2_o0"].shape[0] > kernels["gabor_s1_o0"].shape[0]
    centre = kernels["dog_s1"].shape[0] // 2
    assert kernels["dog_s1"][centre, centre] > 0 > kernels["dog_s1"][centre, centre + 3]


@pytest.mark.parametrize(
    "images, match",
    [
        (np.zeros((16, 16, 3), np.float32), r"uint8 RGB images; got dtype float32\. Convert"),
        (np.zeros((16, 16), np.uint8), r"got shape \(16, 16\)\. Convert a grey image"),
        (np.zeros((16, 16, 4), np.uint8), r"got shape \(16, 16, 4\)\. Drop the alpha"),
        (np.zeros((1, 2, 16, 16, 3), np.uint8), r"batch of shape \(N, H, W, 3\); got shape"),
        (np.zeros((7, 16, 3), np.uint8), r"7x16 px \(H x W\) is smaller than one cell of 8x8"),
    ],
    ids=["float", "grey", "rgba", "5d", "too-small"],
)
def test_bad_input_says_what_to_do(images, match):
    with pytest.raises(ValueError, match=match):
        FilterBank().transform(images)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"pool_cells": 4}, r"'pool_cells' .* must be odd.*Got 4 instead; use 3 or 5"),
        ({"pool_cells": 0}, r"'pool_cells' .* range \[1, inf\)\. Got 0 instead"),
        ({"cell_px": 0}, r"'cell_px\[0\]' .* an int in the range \[1, inf\)\. Got 0"),
        ({"cell_px": (8, 8, 8)}, r"'cell_px' .* \(height, width\) pair"),
        ({"gabor_wavelengths_px": (4.0, 1.5)}, r"'gabor_wavelengths_px\[1\]'.*Nyquist"),
        ({"gabor_wavelengths_px": 4.0}, r"'gabor_wavelengths_px' .* tuple of numbers"),
        ({"dog_sigmas_px": (0.0,)}, r"'dog_sigmas_px\[0\]' .* \(0\.0, inf\)\. Got 0\.0"),
        ({"dog_surround_ratio": 1.0}, r"surround must be wider than the centre"),
        ({"gabor_orientations": 2.5}, r"'gabor_orientations' .* an int"),
        ({"colour": "yes"}, r"'colour' .* True or False\. Got 'yes'"),
        (
            {"gabor_wavelengths_px": (), "dog_sigmas_px": (), "colour": False},
            r"gives no features.*set colour=True",
        ),
    ],
)
def test_bad_config_names_the_value_and_the_fix(kwargs, match):
    with pytest.raises(ValueError, match=match):
        FilterBankConfig(**kwargs)


def test_filter_picture_draws_one_panel_per_filter(tmp_path):
    import matplotlib.image

    path = tmp_path / "filters.png"
    assert save_filter_picture(path, FilterBank(), dpi=60) == 14
    assert path.stat().st_size > 0 and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    height, width = matplotlib.image.imread(path).shape[:2]
    assert width > height > 0  # three rows of up to six panels

    few = FilterBank(
        FilterBankConfig(gabor_wavelengths_px=(6.0,), gabor_orientations=4, dog_sigmas_px=())
    )
    assert save_filter_picture(tmp_path / "few.png", few, dpi=60) == 4
    colour_only = FilterBank(FilterBankConfig(gabor_wavelengths_px=(), dog_sigmas_px=()))
    with pytest.raises(ValueError, match="no filters to draw"):
        save_filter_picture(tmp_path / "none.png", colour_only)
    assert not (tmp_path / "none.png").exists()
