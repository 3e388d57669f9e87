"""Optical flow of the rig: known shifts, the checks, grid order, Middlebury, rendered motion,
mirroring."""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import asdict

import cv2
import numpy as np
import pytest
from tests.conftest import SHARED_DATA

from visavoid.flow.optical_flow import (
    FlowConfig,
    FlowPipeline,
    flow_features,
    mirror_features,
    mirror_field,
    mirror_heading,
    pyramid_reach_px,
)
from visavoid.flow.samples import sample_meta
from visavoid.robot import Command
from visavoid.robot.specs import CameraConfig, PioneerConfig
from visavoid.sim.sim_robot import make_sim_robot
from visavoid.sim.worlds import make_world

CAMERAS = PioneerConfig().cameras
SHIFT = (1.5, -0.7)
MIDDLEBURY = SHARED_DATA / "middlebury"
# README of the shared data: LK, 64x24 grid with 8 px margin, 15x15, 3 levels, tracked points
REFERENCE_EPE_PX = {"RubberWhale": 0.29, "Dimetrodon": 0.19}


def texture_at(seed: int, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """A sum of random sinusoids (5-20 px wavelengths) evaluated at (x, y), px: uint8."""
    rng = np.random.default_rng(seed)
    image = np.zeros(np.shape(x))
    for _ in range(40):
        k, a = 2 * np.pi / rng.uniform(5, 20), rng.uniform(0, 2 * np.pi)
        image += np.sin(k * (np.cos(a) * x + np.sin(a) * y) + rng.uniform(0, 2 * np.pi))
    return np.clip(128 + 6 * image, 0, 255).astype(np.uint8)


def texture(seed: int, shift=(0.0, 0.0), shape=(96, 128)) -> np.ndarray:
    """The texture moved by exactly `shift` (x, y), px."""
    y, x = np.mgrid[0 : shape[0], 0 : shape[1]].astype(np.float64)
    return texture_at(seed, x - shift[0], y - shift[1])


def camera_axes(cam: CameraConfig) -> np.ndarray:
    """(3, 3) rows: the camera's x (right), y (down), z (optical axis) in the robot frame."""
    yaw, pitch = math.radians(cam.yaw_deg), math.radians(cam.pitch_deg)
    forward = np.array(
        [math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), math.sin(pitch)]
    )
    right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    return np.stack([right, np.cross(forward, right), forward])


def turned(cam: CameraConfig, seed: int, yaw_rad: float) -> np.ndarray:
    """`cam`'s view of a texture at infinity after the robot turns by `yaw_rad` on the spot."""
    f, cx, cy = cam.focal_px, (cam.width_px - 1) / 2, (cam.height_px - 1) / 2
    kr = np.array([[f, 0, cx], [0, f, cy], [0, 0, 1]]) @ camera_axes(cam)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    back = kr @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.linalg.inv(kr)
    y, x = np.mgrid[0 : cam.height_px, 0 : cam.width_px].astype(np.float64)
    p = np.stack([x, y, np.ones_like(x)], -1) @ back.T  # where each pixel looked before
    return texture_at(seed, p[..., 0] / p[..., 2], p[..., 1] / p[..., 2])


def rig_pair(shifts=(SHIFT, SHIFT), seeds=(1, 2)):
    before = {c.name: texture(s) for c, s in zip(CAMERAS, seeds, strict=True)}
    after = {c.name: texture(s, d) for c, s, d in zip(CAMERAS, seeds, shifts, strict=True)}
    return before, after


def flow(pipe: FlowPipeline, before, after, yaw_rate_rad_s=0.0, dt_s=0.1):
    pipe.reset()
    assert pipe.step(before, 0.0, dt_s) is None
    return pipe.step(after, yaw_rate_rad_s, dt_s)


# ----------------------------------------------------------------- synthetic shifts
def test_lk_recovers_a_known_shift():
    field = flow(FlowPipeline(CAMERAS), *rig_pair())
    for cam in CAMERAS:
        # interior: windows inside the crop in both frames (the border ones see new content)
        interior = field.raw[cam.name][5:-5, 5:-5]
        np.testing.assert_allclose(interior, np.broadcast_to(SHIFT, interior.shape), atol=0.05)
        assert field.status[cam.name][5:-5, 5:-5].all()
    np.testing.assert_allclose(np.median(field.vectors.reshape(-1, 2), 0), SHIFT, atol=0.02)
    # only border points, whose windows see content that moved in, may fail the fb check
    assert field.unmatched < 20


def test_dis_recovers_a_known_shift():
    field = flow(FlowPipeline(CAMERAS, FlowConfig(backend="dis")), *rig_pair())
    for cam in CAMERAS:
        raw = field.raw[cam.name].reshape(-1, 2)
        # DIS "fast" estimates at a quarter of the 128x48 resolution: biased by ~0.1 px
        np.testing.assert_allclose(np.median(raw, 0), SHIFT, atol=0.15)
        assert np.percentile(np.abs(raw - SHIFT).max(1), 90) < 0.3
    assert field.unmatched == 0


@pytest.mark.parametrize(
    ("config", "at_least"),
    [
        (FlowConfig(fb_max_px=math.inf), 150),  # LK status alone: the paper's threshold
        (FlowConfig(fb_max_px=math.inf, lk_max_error=20.0), 1500),
        (FlowConfig(), 1500),  # forward-backward checked by default
        (FlowConfig(backend="dis"), 1500),
    ],
    ids=["lk-status", "lk-error", "lk-fb", "dis-fb"],
)
def test_unrelated_frames_leave_points_unmatched(config, at_least):
    before, _ = rig_pair()
    unrelated = {c.name: texture(s) for c, s in zip(CAMERAS, (3, 4), strict=True)}
    field = flow(FlowPipeline(CAMERAS, config), before, unrelated)
    assert at_least < field.unmatched <= 2 * 1536
    assert field.unmatched == sum(int((~s).sum()) for s in field.status.values())


def test_tracks_farther_than_the_pyramid_follows_are_dropped():
    # half a window per layer, doubled down the layers: 7 * (1 + 2 + 4) px for three
    assert FlowConfig().max_motion_px == pyramid_reach_px(15, 3) == 49.0
    # OpenCV builds two layers on the 128x48 crops, three on a 584x388 image
    assert FlowPipeline(CAMERAS).max_motion_px == {"left": 21.0, "right": 21.0}
    big = CameraConfig("big", width_px=584, height_px=388)
    assert FlowPipeline([big], FlowConfig(crop_top_fraction=0.0)).max_motion_px["big"] == 49.0
    assert FlowPipeline(CAMERAS, FlowConfig(fb_max_px=math.inf)).max_motion_px["left"] == math.inf
    for fb_max_px in (1.0, math.inf):  # the bound holds with the fb check on or off
        tight = FlowConfig(fb_max_px=fb_max_px, max_motion_px=1.0)
        field = flow(FlowPipeline(CAMERAS, tight), *rig_pair())  # a 1.66 px shift
        assert field.unmatched == 2 * 1536 and not field.vectors.any()
        # the sample filter's count is the paper's: what LK lost, not what the checks drop
        assert field.lost == flow(FlowPipeline(CAMERAS, FlowConfig(fb_max_px=math.inf)),
                                  *rig_pair()).unmatched < field.unmatched  # fmt: skip
    loose = FlowConfig(fb_max_px=math.inf, max_motion_px=2.0)
    field = flow(FlowPipeline(CAMERAS, loose), *rig_pair())
    assert all(field.status[cam.name][5:-5, 5:-5].all() for cam in CAMERAS)
    # DIS has no status of its own: its forward-backward check is its count
    field = flow(FlowPipeline(CAMERAS, FlowConfig(backend="dis", max_motion_px=1.0)), *rig_pair())
    assert field.lost == field.unmatched


def test_saved_flow_settings_come_back_with_their_checks():
    def reload(saved):  # JSON, then null as inf, as `NNOAPolicy` reads a model's settings
        return FlowConfig(
            **{k: math.inf if v is None else v for k, v in json.loads(json.dumps(saved)).items()}
        )

    for config in (FlowConfig(), FlowConfig(fb_max_px=math.inf), FlowConfig(backend="dis")):
        saved = sample_meta(PioneerConfig(), config, 3.0).label_semantics["flow_config"]
        assert reload(saved) == config
    # saved before the checks were on for LK: fb_max_px inf (null), no max_motion_px
    old = asdict(FlowConfig(fb_max_px=math.inf)) | {"fb_max_px": None}
    del old["max_motion_px"]
    assert reload(old) == FlowConfig(fb_max_px=math.inf)
    assert reload(old).max_motion_px == math.inf


def test_shapes_and_stitch_order():
    field = flow(FlowPipeline(CAMERAS), *rig_pair(shifts=((1.0, 0.0), (-1.0, 0.5))))
    assert field.vectors.shape == (12, 64, 2) and field.vectors.dtype == np.float32
    for cam in CAMERAS:
        assert field.raw[cam.name].shape == (24, 64, 2) and field.raw[cam.name].dtype == np.float32
        assert field.status[cam.name].shape == (24, 64) and field.status[cam.name].dtype == bool
    left, right = field.vectors[:, :32].reshape(-1, 2), field.vectors[:, 32:].reshape(-1, 2)
    np.testing.assert_allclose(np.median(left, 0), [1.0, 0.0], atol=0.02)
    np.testing.assert_allclose(np.median(right, 0), [-1.0, 0.5], atol=0.02)
    assert (left[:, 0] > 0.5).all() and (right[:, 0] < -0.5).all()
    features = field.features()
    assert features.shape == (1536,) and features.dtype == np.float32
    magnitude, direction = features.reshape(2, 12, 64)
    assert np.median(magnitude[:, :32]) == pytest.approx(1.0, abs=0.02)
    assert np.median(direction[:, :32]) == pytest.approx(math.pi / 2, abs=0.02)  # down = 0
    assert np.median(direction[:, 32:]) == pytest.approx(math.atan2(-1.0, 0.5), abs=0.02)


def test_undistortion_hook_is_applied_to_the_crop():
    seen = []

    def mirror(crop):
        seen.append(crop.shape)
        return crop[:, ::-1]

    pipe = FlowPipeline(CAMERAS, undistort={"left": mirror})
    field = flow(pipe, *rig_pair())
    assert seen == [(48, 128), (48, 128)]
    assert np.median(field.raw["left"][..., 0]) == pytest.approx(-SHIFT[0], abs=0.05)
    assert np.median(field.raw["right"][..., 0]) == pytest.approx(SHIFT[0], abs=0.05)


def test_draw_flow_marks_the_camera_image():
    pipe = FlowPipeline(CAMERAS)
    before, after = rig_pair()
    field = flow(pipe, before, after)
    image = np.zeros((96, 128, 3), np.uint8)
    drawn = pipe.draw_flow(image, field, "left")
    assert drawn.shape == image.shape and drawn[48:].any() and not drawn[:40].any()
    assert not image.any()


# ----------------------------------------------------------------- derotation
def test_rotational_flow_is_eq4_to_first_order():
    pipe, angle = FlowPipeline(CAMERAS), 1e-4
    for cam in CAMERAS:
        wx, wy, wz = camera_axes(cam) @ [0.0, 0.0, 1.0]  # unit yaw rate in the camera frame
        f = cam.focal_px
        x, y = (pipe.points_px(cam.name) - [(cam.width_px - 1) / 2, (cam.height_px - 1) / 2]).T
        u = wx * x * y / f - wy * (f + x * x / f) + wz * y  # eq. 4, image y down
        v = wx * (f + y * y / f) - wy * x * y / f - wz * x
        eq4 = np.stack([u.T, v.T], -1)
        np.testing.assert_allclose(pipe.rotational_flow(cam.name, angle) / angle, eq4, atol=0.05)
        assert np.abs(eq4[..., 1]).max() > 20  # the 12° pitch tilts the rotation: it shows


@pytest.mark.parametrize("yaw_rate_deg_s", [15.0, -30.0])
def test_derotation_removes_an_exact_rotation(yaw_rate_deg_s):
    yaw_rate, dt_s = math.radians(yaw_rate_deg_s), 0.1
    before = {cam.name: turned(cam, i, 0.0) for i, cam in enumerate(CAMERAS)}
    after = {cam.name: turned(cam, i, yaw_rate * dt_s) for i, cam in enumerate(CAMERAS)}
    field = flow(FlowPipeline(CAMERAS), before, after, yaw_rate, dt_s)
    for cam in CAMERAS:
        raw = field.raw[cam.name]
        assert np.median(raw[..., 0]) * yaw_rate > 0 and np.median(np.abs(raw)) > 1.0
    assert np.median(np.linalg.norm(field.vectors, axis=-1)) < 0.06  # eq. 4 x dt: 0.12 px at 30°/s


# ----------------------------------------------------------------- Middlebury
def read_flo(path) -> np.ndarray:
    """(H, W, 2) float32 flow of a Middlebury .flo file; NaN where there is no ground truth."""
    data = path.read_bytes()
    assert np.frombuffer(data[:4], "<f4")[0] == 202021.25, f"{path} is not a .flo file"
    width, height = np.frombuffer(data[4:12], "<i4")
    flow = np.frombuffer(data[12:], "<f4").reshape(height, width, 2).copy()
    flow[(np.abs(flow) >= 1e9).any(-1)] = np.nan
    return flow


@pytest.mark.parametrize("sequence", sorted(REFERENCE_EPE_PX))
def test_middlebury_default_lk_is_no_worse_than_bare_lk(sequence, record_property):
    folder = MIDDLEBURY / sequence
    if not folder.is_dir():
        pytest.skip(f"Middlebury data not found at {folder} (see ../shared/data/README.md)")
    frames = [cv2.imread(str(folder / f"frame1{i}.png"), cv2.IMREAD_GRAYSCALE) for i in (0, 1)]
    truth = read_flo(folder / "flow10.flo")
    height, width = frames[0].shape
    cam = CameraConfig("cam", width_px=width, height_px=height)
    # the grid, independently: centres of 64x24 equal cells inside an 8 px margin
    xs = 8 + (np.arange(64) + 0.5) * (width - 16) / 64 - 0.5
    ys = 8 + (np.arange(24) + 0.5) * (height - 16) / 24 - 0.5
    grid = np.stack(np.meshgrid(xs, ys), -1).astype(np.float32)
    pts = grid.reshape(-1, 1, 2)
    nxt, status, _ = cv2.calcOpticalFlowPyrLK(
        frames[0], frames[1], pts, None, winSize=(15, 15), maxLevel=2,
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01),
    )  # fmt: skip
    measured = {"bare LK": ((nxt - pts).reshape(24, 64, 2), status.reshape(24, 64) == 1)}
    grid_only = {"crop_top_fraction": 0.0, "grid_margin_px": 8.0}
    for name, config in {
        "LK, checks off": FlowConfig(fb_max_px=math.inf, **grid_only),
        "LK": FlowConfig(**grid_only),
        "DIS": FlowConfig(backend="dis", **grid_only),
    }.items():
        field = flow(FlowPipeline([cam], config), {"cam": frames[0]}, {"cam": frames[1]})
        measured[name] = field.raw["cam"], field.status["cam"]
    # the pipeline's grid flow is bare LK's; the checks, on by default, only drop points
    for name in ("LK, checks off", "LK"):
        deviation = np.abs(measured[name][0] - measured["bare LK"][0]).max()
        record_property(f"max_deviation_from_bare_lk_px ({name})", float(deviation))
        assert deviation <= 0.01
    np.testing.assert_array_equal(measured["LK, checks off"][1], measured["bare LK"][1])
    assert not (measured["LK"][1] & ~measured["bare LK"][1]).any()
    gt = truth[np.rint(grid[..., 1]).astype(int), np.rint(grid[..., 0]).astype(int)]
    valid = np.isfinite(gt).all(-1)
    epe, lines = {}, []
    for name, (raw, matched) in measured.items():
        errors, kept = np.linalg.norm(raw - gt, axis=-1)[valid], matched[valid]
        epe[name] = float(errors.mean()), float(errors[kept].mean()), float(kept.mean())
        for what, value in zip(("all", "kept", "share_kept"), epe[name], strict=True):
            record_property(f"{name} {what}", round(value, 4))
        lines.append(f"{name}: EPE all {epe[name][0]:.3f} px, kept {epe[name][1]:.3f} px, "
                     f"{epe[name][2]:.2%} kept")  # fmt: skip
    print(f"{sequence}, {valid.sum()} grid points with ground truth: " + "; ".join(lines))
    assert abs(epe["bare LK"][1] - REFERENCE_EPE_PX[sequence]) < 0.05
    assert epe["LK"][1] <= epe["bare LK"][1] and epe["LK"][2] > 0.95
    assert epe["DIS"][2] > 0.9
    assert epe["DIS"][0] < 0.6 * {"RubberWhale": 1.26, "Dimetrodon": 2.06}[sequence]  # zero flow


# ----------------------------------------------------------------- rendered motion
def render(command: Command, n_frames: int = 3, warmup: int = 4):
    """Frames of the pioneer in `office` after `warmup` steps of `command` (wheels spun up)."""
    robot = make_sim_robot(make_world("office", 0), "pioneer", seed=0, start=0)
    for _ in range(warmup):
        robot.apply(command)
    frames = []
    for _ in range(n_frames):
        frames.append(robot.observe())
        robot.apply(command)
    robot.close()
    return frames


@pytest.fixture(scope="module")
def drives():
    spin = math.radians(15)
    return {
        "forward": render(Command(0.2, 0.0)),
        "spin-left": render(Command(0.0, spin)),
        "spin-right": render(Command(0.0, -spin)),
    }


def rendered_fields(frames, config=None):
    """The pipeline and its fields over rendered frames.

    Derotated with the true yaw change between the frames, so that the tests measure the
    derotation rather than how well two gyro samples tell the mean rate (the mean of the
    gyro readings leaves 6-17 % of a 15°/s spin, the true rate 13 %, which is parallax: the
    cameras sit 0.14 m from the turning axis).
    """
    pipe = FlowPipeline(CAMERAS, config)
    pipe.step(frames[0].images, 0.0, 0.1)
    fields = []
    for a, b in itertools.pairwise(frames):
        dt_s = b.t_s - a.t_s
        turn = math.remainder(b.truth.pose[2] - a.truth.pose[2], 2 * math.pi)
        fields.append(pipe.step(b.images, turn / dt_s, dt_s))
    return pipe, fields


def focus_of_expansion(cam: CameraConfig) -> np.ndarray:
    """Image position (x, y), px, of the robot's forward axis for a camera yawed and pitched."""
    yaw, pitch = math.radians(cam.yaw_deg), math.radians(cam.pitch_deg)
    cx, cy = (cam.width_px - 1) / 2, (cam.height_px - 1) / 2
    # forward axis in the camera frame: (sin yaw, cos yaw sin pitch, cos yaw cos pitch)
    return np.array([cx + cam.focal_px * math.tan(yaw) / math.cos(pitch),
                     cy + cam.focal_px * math.tan(pitch)])  # fmt: skip


def test_forward_motion_expands_from_the_focus_of_expansion(drives):
    foe = {cam.name: focus_of_expansion(cam) for cam in CAMERAS}
    assert foe["left"][0] > 127 and foe["right"][0] < 0  # each camera looks 30° off the axis
    pipe, fields = rendered_fields(drives["forward"])
    for field in fields:
        for cam in CAMERAS:
            away = ((pipe.points_px(cam.name) - foe[cam.name]) * field.raw[cam.name]).sum(-1)
            assert (away[field.status[cam.name]] > 0).mean() > 0.8
            assert field.status[cam.name].mean() > 0.9


@pytest.mark.parametrize("backend", ["lk", "dis"])
def test_derotation_cancels_a_spin_on_the_spot(drives, backend):
    for field in rendered_fields(drives["spin-left"], FlowConfig(backend=backend))[1]:
        raw = np.concatenate([field.raw[c.name] for c in CAMERAS], axis=1)
        assert np.median(raw[..., 0]) > 1.0  # turning left moves the scene right
        derotated = np.median(np.linalg.norm(field.vectors, axis=-1))
        assert derotated < 0.2 * np.median(np.linalg.norm(raw, axis=-1))


# ----------------------------------------------------------------- mirroring
def test_mirroring_is_an_involution_and_negates_the_heading():
    rng = np.random.default_rng(0)
    vectors = rng.normal(size=(12, 64, 2)).astype(np.float32)
    mirrored = mirror_field(vectors)
    np.testing.assert_array_equal(mirrored[:, :32, 1], vectors[:, 32:, 1][:, ::-1])
    np.testing.assert_array_equal(mirrored[..., 0], -vectors[:, ::-1, 0])
    np.testing.assert_array_equal(mirror_field(mirrored), vectors)
    features = flow_features(vectors)
    np.testing.assert_allclose(mirror_features(features), flow_features(mirrored), atol=1e-6)
    np.testing.assert_array_equal(mirror_features(mirror_features(features)), features)
    batch = np.stack([features, 2 * features])
    np.testing.assert_array_equal(mirror_features(batch)[1], mirror_features(2 * features))
    assert mirror_heading(0.2) == -0.2 and mirror_heading(mirror_heading(0.2)) == 0.2


def test_mirrored_left_spin_looks_like_a_right_spin(drives):
    config = FlowConfig(derotate=False)
    _, left = rendered_fields(drives["spin-left"], config)
    _, right = rendered_fields(drives["spin-right"], config)
    for a, b in zip(left, right, strict=True):
        diff = np.linalg.norm(mirror_field(a.vectors) - b.vectors, axis=-1)
        assert np.median(diff) < 0.1 * np.median(np.linalg.norm(b.vectors, axis=-1))
        # directions: a left spin's flow points right (+pi/2), a right spin's left (-pi/2)
        mirrored = mirror_features(a.features()).reshape(2, -1)
        original = a.features().reshape(2, -1)
        target = b.features().reshape(2, -1)
        assert np.median(np.abs(original[1] - target[1])) > 2.5
        assert np.median(np.abs(mirrored[1] - target[1])) < 0.1
        assert np.median(np.abs(mirrored[0] - target[0])) < 0.1 * np.median(target[0])


# ----------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"window_px": 14}, "'window_px' parameter of FlowConfig must be odd. Got 14"),
        ({"pyramid_levels": 0}, r"'pyramid_levels' parameter .* range \[1, 8\]. Got 0"),
        ({"backend": "lucas"}, "'backend' parameter of FlowConfig must be one of 'dis', 'lk'"),
        ({"dis_preset": "slow"}, "must be one of 'fast', 'medium', 'ultrafast'. Got 'slow'"),
        ({"subsample": 5}, "subsample must divide both grid_cols and grid_rows"),
        ({"fb_max_px": 0.0}, r"'fb_max_px' parameter .* \(0.0, inf\). Got 0.0"),
        ({"max_motion_px": -1.0}, r"'max_motion_px' parameter .* \(0.0, inf\). Got -1.0"),
        ({"smooth_sigma_cells": -1.0}, "'smooth_sigma_cells' parameter"),
    ],
)
def test_config_validation(kwargs, message):
    with pytest.raises(ValueError, match=message):
        FlowConfig(**kwargs)


def test_pipeline_input_validation():
    with pytest.raises(ValueError, match="needs at least one camera"):
        FlowPipeline([])
    with pytest.raises(ValueError, match=r"`undistort` names unknown cameras \['centre'\]"):
        FlowPipeline(CAMERAS, undistort={"centre": lambda crop: crop})
    with pytest.raises(ValueError, match="the margin must leave part of the crop"):
        FlowPipeline(CAMERAS, FlowConfig(grid_margin_px=24.0))
    pipe = FlowPipeline(CAMERAS)
    small = {c.name: np.zeros((48, 64, 3), np.uint8) for c in CAMERAS}
    with pytest.raises(ValueError, match=r"'left' image has shape \(48, 64, 3\).* is 128x96"):
        pipe.step(small, 0.0, 0.1)
    with pytest.raises(KeyError, match="right"):
        pipe.step({"left": np.zeros((96, 128), np.uint8)}, 0.0, 0.1)
