"""The closed-loop trial video: frames, sizes, the path on the map, MP4 and GIF, errors."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from visavoid.evaluation.trials import TrialSpec, run_trial
from visavoid.evaluation.video import (
    PATH_RGB,
    FrameComposer,
    draw_vectors,
    record_trial,
)
from visavoid.robot.specs import PioneerConfig
from visavoid.sim.worlds import make_world

SPEC = TrialSpec(policy="vff", world="office", world_seed=3, start=2, duration_s=5.0)


def _read_video(path) -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(path))
    assert cap.isOpened(), f"{path} does not open"
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
    cap.release()
    return frames


@pytest.fixture(scope="module")
def mp4(tmp_path_factory):
    path = tmp_path_factory.mktemp("video") / "run.mp4"
    return record_trial(SPEC, path, hold_end_s=0.5)


def test_mp4_has_a_frame_per_step_and_the_frame_size(mp4):
    assert mp4.trial.steps == 50 and not mp4.collided
    assert mp4.frames == 50 + 1 + 5  # the start, one per step, the last frame held 0.5 s
    frames = _read_video(mp4.path)
    assert len(frames) == mp4.frames
    w, h = mp4.size_px
    assert frames[0].shape == (h, w, 3) and w % 2 == 0 == h % 2
    cap = cv2.VideoCapture(str(mp4.path))
    assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(10.0)
    assert mp4.summary()["video_s"] == pytest.approx(5.6)


def test_the_trial_is_the_one_run_trial_runs(mp4):
    plain = run_trial(SPEC).summary()
    recorded = mp4.trial.summary()
    plain.pop("step_ms"), recorded.pop("step_ms")
    assert recorded == plain
    np.testing.assert_array_equal(mp4.trial.path, run_trial(SPEC).path)


def test_frames_change_over_time_and_the_held_end_does_not(mp4):
    frames = _read_video(mp4.path)
    first, mid, last = (f.astype(int) for f in (frames[0], frames[25], frames[50]))
    assert np.abs(mid - first).mean() > 2 and np.abs(last - mid).mean() > 2
    assert np.abs(frames[-1].astype(int) - last).mean() < 1  # the held last frame


def test_the_map_shows_the_path_where_the_robot_went(mp4):
    composer = FrameComposer(make_world(SPEC.world, SPEC.world_seed), PioneerConfig())
    assert composer.size_px == mp4.size_px
    last = _read_video(mp4.path)[-1].astype(int)
    first = _read_video(mp4.path)[0].astype(int)
    # points of the path behind the robot's outline (0.31 m radius) at the end, past the
    # start marker
    path = mp4.trial.path
    gone = np.linalg.norm(path[:, :2] - path[-1, :2], axis=1) > 0.4
    behind = path[gone & (np.linalg.norm(path[:, :2] - path[0, :2], axis=1) > 0.15)]
    assert len(behind) >= 5
    px = composer.map_px(behind).round().astype(int)
    colours = last[px[:, 1], px[:, 0]]
    near = np.abs(colours - np.array(PATH_RGB)).max(axis=1) < 60
    assert near.mean() > 0.9, colours
    # not drawn there before the robot got there
    assert (np.abs(first[px[:, 1], px[:, 0]] - np.array(PATH_RGB)).max(axis=1) >= 60).all()
    # and the path colour is nowhere on the map far from the path
    x0, y0, _, _ = make_world(SPEC.world, SPEC.world_seed).bounds_m
    corner = composer.map_px([[x0 + 0.3, y0 + 0.3]]).round().astype(int)[0]
    assert np.abs(last[corner[1], corner[0]] - np.array(PATH_RGB)).max() >= 60


def test_gif_is_written_with_every_frame(tmp_path):
    from PIL import Image

    spec = TrialSpec(policy="scripted", world="corridor", start=0, duration_s=1.0)
    result = record_trial(spec, tmp_path / "sub" / "run.gif", hold_end_s=0.0, camera_scale=1)
    assert result.frames == 11 and result.path.exists()
    with Image.open(result.path) as gif:
        assert gif.n_frames == 11 and gif.size == result.size_px
        assert gif.info["duration"] == 100  # ms, 10 fps


def test_arrows_start_at_the_points_and_scale_with_the_flow():
    image = np.zeros((96, 128, 3), np.uint8)
    points = np.array([[[20.0, 60.0], [100.0, 80.0]]])
    draw_vectors(image, points, np.array([[[5.0, 0.0], [0.0, 0.0]]]), arrow_scale=2.0)
    assert image[60, 21:30, 1].min() > 100  # an arrow 10 px to the right
    assert image[60, 32:, 1].max() == 0 and image[50:57].max() == 0
    assert image[80, 100, 1] > 0 and image[70:78, 100].max() == 0  # a dot
    big = np.zeros((288, 384, 3), np.uint8)  # the same on a view 3x the image
    draw_vectors(big, points, np.array([[[5.0, 0.0], [0.0, 0.0]]]), image_scale=3.0)
    assert big[181, 64:90, 1].min() > 100 and big[181, 95:, 1].max() == 0
    still = np.zeros((96, 128, 3), np.uint8)  # no flow: two dots of a few pixels each
    draw_vectors(still, points, np.zeros((1, 2, 2)))
    assert still[60, 20, 1] > 0 and still[80, 100, 1] > 0 and still.any(axis=2).sum() <= 40


def _tiny_nnoa(folder):
    import json
    import math
    from dataclasses import asdict

    from visavoid.flow.nnoa import NNOA
    from visavoid.flow.optical_flow import FlowConfig

    rng = np.random.default_rng(0)
    X = rng.normal(1.0, 0.5, (60, 1536)).astype(np.float32)
    model = NNOA(n_hidden=2, max_epochs=3).fit(X, rng.uniform(-10, 10, 60))
    model.save(folder / "tiny")
    flow = {k: (None if v == math.inf else v) for k, v in asdict(FlowConfig()).items()}
    sidecar = {"flow_config": flow, "sample_hz": 3.0}
    (folder / "tiny.flow.json").write_text(json.dumps(sidecar))
    return folder / "tiny"


def test_frames_show_the_policy_flow_or_the_video_own(tmp_path, monkeypatch):
    from visavoid.evaluation import video

    seen = []
    original = video.FrameComposer.frame

    def spy(self, obs, path_m, **kw):
        seen.append((kw.get("info", {}).get("mode"), kw.get("flow"), kw.get("flow_is_policy")))
        return original(self, obs, path_m, **kw)

    monkeypatch.setattr(video.FrameComposer, "frame", spy)
    model = _tiny_nnoa(tmp_path)
    spec = TrialSpec(
        policy="nnoa", world="office", start=0, duration_s=0.5, policy_options={"model": model}
    )
    record_trial(spec, tmp_path / "nnoa.mp4", hold_end_s=0.0)
    modes = [m for m, _, _ in seen[:-1]]
    assert modes[0] == "start" and set(modes[1:]) == {"drive"}
    for _, flow, is_policy in seen[1:-1]:  # the network's input, cameras side by side
        assert is_policy and flow.shape == (12, 64, 2)
    assert seen[0][1] is None  # no flow before a second frame
    assert seen[-1][1] is None  # the end: the policy is not asked, its flow not measured
    seen.clear()
    short = TrialSpec(policy="vff", world="office", start=2, duration_s=0.5)
    record_trial(short, tmp_path / "vff.mp4", hold_end_s=0.0)
    assert seen[0][1] is None
    for _, flow, is_policy in seen[1:]:  # vff reads the laser: the video measures the flow
        assert not is_policy and flow.shape == (12, 64, 2)
    seen.clear()
    record_trial(short, tmp_path / "vff-plain.mp4", hold_end_s=0.0, own_flow=False)
    assert all(flow is None for _, flow, _ in seen)


def test_bad_arguments_raise_with_the_fix(tmp_path):
    with pytest.raises(ValueError, match=r"must end in \.mp4 or \.gif.*pass e\.g\. '.*run\.mp4'"):
        record_trial(SPEC, tmp_path / "run.avi")
    with pytest.raises(ValueError, match=r"'fps' parameter of record_trial .* Got 0 instead"):
        record_trial(SPEC, tmp_path / "run.mp4", fps=0)
    with pytest.raises(ValueError, match=r"'hold_end_s' parameter of record_trial"):
        record_trial(SPEC, tmp_path / "run.mp4", hold_end_s=-1.0)
    aerial = TrialSpec(policy="scripted", world="trees", robot="aerial", duration_s=1.0)
    with pytest.raises(ValueError, match=r"drives ground robots.*robot='pioneer'"):
        record_trial(aerial, tmp_path / "run.mp4")
    with pytest.raises(ValueError, match=r"'camera_scale' parameter of record_trial"):
        record_trial(SPEC, tmp_path / "run.mp4", camera_scale=0)
    with pytest.raises(ValueError, match=r"'height_px' parameter of FrameComposer .* \[408"):
        record_trial(SPEC, tmp_path / "run.mp4", height_px=300)
    assert not list(tmp_path.iterdir())  # nothing written
