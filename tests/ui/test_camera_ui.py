"""The UI's camera side in a real headless Chromium: dragging over the video pans and tilts
the simulated FumeBot's camera mount, the view switches between optical, thermal and
blended, capture settings reach the robot and are restored; and the policy overlays."""

from __future__ import annotations

import contextlib
import json
import threading
import time

import cv2
import numpy as np
import pytest
from tests.robot.test_link import TOKEN
from tests.ui.test_ui import (  # noqa: F401
    CHROMIUM,
    UI_TOKEN,
    _free_port,
    _wait,
    agent,
    needs_browser,
)

from visavoid.robot.interfaces import Manoeuvre
from visavoid.ui.overlays import FLOW_COLOUR, draw_overlay, flow_overlay, obstacle_overlay

BROWSER_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--no-first-run"]  # fmt: skip


@contextlib.contextmanager
def _serve(session, settings_path):
    import uvicorn

    from visavoid.ui.server import make_app

    port = _free_port()
    app = make_app(session, settings_path, token=UI_TOKEN)
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port,
                                           log_level="warning"))  # fmt: skip
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    assert _wait(lambda: server.started)
    try:
        yield port
    finally:
        server.should_exit = True
        thread.join(timeout=5)


def _reading(session, name):
    return (session.status()["readings"] or {}).get(name)


@pytest.mark.slow
@needs_browser
def test_drag_pans_the_mount_and_the_view_switches(agent, tmp_path):  # noqa: F811
    from playwright.sync_api import sync_playwright

    from visavoid.robot.specs import robot_config
    from visavoid.ui import UISession, UISettings

    address, _ = agent
    settings_path = tmp_path / "ui.json"
    session = UISession(UISettings(agent=address, out=str(tmp_path / "out")),
                        robot_config("fumebot"), token=TOKEN)  # fmt: skip
    assert _wait(lambda: session.status()["frames"] > 0, 30), "no frames from the agent"
    try:
        with _serve(session, settings_path) as port, sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=BROWSER_ARGS)
            page = browser.new_page()
            page.goto(f"http://127.0.0.1:{port}/?token={UI_TOKEN}")
            width = "document.getElementById('video').naturalWidth"
            page.wait_for_function(f"{width} === 320", timeout=15_000)

            # drag left by 100 px: the camera pans left by 100 x 0.1 = 10 degrees
            box = page.locator("#video").bounding_box()
            cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
            page.mouse.move(cx, cy)
            page.mouse.down()
            page.mouse.move(cx - 100, cy, steps=10)
            page.mouse.move(cx - 100, cy - 50, steps=5)  # then up 50 px: tilt up 5 degrees
            page.mouse.up()
            assert _wait(lambda: session.camera_target == (10.0, 5.0), 5), session.camera_target
            assert _wait(lambda: abs(_reading(session, "camera_pan_deg") - 10.0) < 0.5
                         and abs(_reading(session, "camera_tilt_deg") - 5.0) < 0.5, 5)  # fmt: skip
            page.wait_for_function(
                "document.getElementById('hud').textContent.includes('pan 10')", timeout=5_000
            )

            # the thermal view: the Lepton's 160x120 frames, at about 9 fps
            page.select_option("#view-mode", "thermal")
            page.wait_for_function(f"{width} === 160", timeout=10_000)
            n0, t0 = session.thermal_frames, time.monotonic()
            time.sleep(2.0)
            rate = (session.thermal_frames - n0) / (time.monotonic() - t0)
            assert 6.0 < rate < 11.0, rate
            page.wait_for_function(
                "document.getElementById('hud').textContent.includes('thermal')", timeout=5_000
            )
            stats = session.status()["thermal"]
            assert 15.0 < stats["centre_c"] < 30.0  # a room-temperature course

            # blend: optical size, and neither the optical nor the thermal picture alone
            page.select_option("#view-mode", "blend")
            page.wait_for_function(f"{width} === 320", timeout=10_000)
            assert _wait(lambda: session.view_jpeg not in (session.jpeg.get("front"), None), 5)

            # capture settings: 160x120 grey at 10 fps reach the robot, and are saved
            page.select_option("#view-mode", "optical")
            page.fill("#frame_size", "160x120")
            page.fill("#fps", "10")
            page.check("#grayscale")
            page.click("#save")
            page.wait_for_function(f"{width} === 160", timeout=10_000)
            time.sleep(1.5)
            assert 7 <= session.status()["fps"] <= 12
            jpeg = session.jpeg["front"]
            image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_UNCHANGED)
            assert image.ndim == 2  # one grey channel on the wire
            saved = json.loads(settings_path.read_text())
            assert (saved["frame_size"], saved["fps"], saved["grayscale"]) == ("160x120", 10, True)
            assert UISettings.load(settings_path).frame_size == "160x120"  # restored next run
            browser.close()
    finally:
        session.close()


def test_overlays_draw_the_flow_field_and_the_obstacle_map():
    image = np.zeros((96, 256, 3), np.uint8)  # two 128x96 cameras side by side
    vectors = np.zeros((12, 64, 2), np.float32)
    vectors[6, 10] = (3.0, 0.0)  # one block of the left camera flows right
    out = flow_overlay(image, vectors, n_cameras=2)
    green = (out == FLOW_COLOUR).all(axis=2)
    ys, xs = np.nonzero(green)
    cx, cy = (10 + 0.5) * 128 / 32, 48 + (6 + 0.5) * 48 / 12
    assert xs.max() >= cx + 10 and xs.min() >= cx - 2  # the arrow points right from its block
    assert abs(ys.mean() - cy) < 3
    assert not green[:, 128:].any() or green[:, 128:].sum() < green[:, :128].sum()
    cells = np.zeros((3, 4), bool)
    cells[2, 3] = True  # the bottom-right cell
    tinted = obstacle_overlay(np.full((48, 64, 3), 100, np.uint8), cells)
    assert tinted[40, 60, 0] > 150 and tinted[40, 60, 1] < 100  # red there
    assert (tinted[:30, :40] == 100).all()  # untouched elsewhere
    assert draw_overlay(image, {"vectors": vectors}, n_cameras=2) is not None
    assert draw_overlay(image, {"scores": [1, 2]}) is None
    with pytest.raises(ValueError, match="rows, n_cameras"):
        flow_overlay(image, np.zeros((12, 63, 2)), n_cameras=2)


@pytest.mark.slow
def test_the_view_shows_the_autopilots_obstacle_map(agent, tmp_path):  # noqa: F811
    from visavoid.robot.specs import robot_config
    from visavoid.ui import UISession, UISettings

    class Mapper:  # a policy that marks the left half of the image as obstacle
        def __init__(self):
            self.info = {}

        def reset(self, seed=None):
            pass

        def act(self, obs):
            cells = np.zeros((6, 8), bool)
            cells[:, :4] = True
            self.info = {"obstacle": cells, "chosen": "diagonal-right"}
            return Manoeuvre("diagonal-right")  # a ground robot drives it as W+D

    address, _ = agent
    session = UISession(UISettings(agent=address, out=str(tmp_path / "out")),
                        robot_config("fumebot"), token=TOKEN)  # fmt: skip
    try:
        assert _wait(lambda: session.status()["frames"] > 0, 30)
        session.policy, session.autopilot = Mapper(), True
        seq = session.view_seq
        assert _wait(lambda: session.view_seq > seq + 3, 5)
        view = cv2.imdecode(np.frombuffer(session.view_jpeg, np.uint8), cv2.IMREAD_COLOR)
        raw = cv2.imdecode(np.frombuffer(session.jpeg["front"], np.uint8), cv2.IMREAD_COLOR)
        red_gain = view[..., 2].astype(int) - raw[..., 2].astype(int)  # BGR: red is last
        assert red_gain[:, :150].mean() > 30 and abs(red_gain[:, 170:].mean()) < 8
        assert session.status()["policy_info"]["chosen"] == "diagonal-right"
        executed = session.status()["executed"]
        assert executed["v_m_s"] > 0 and executed["w_rad_s"] < 0  # forward, turning right
        session.settings.overlay = False  # the overlay can be switched off
        seq = session.view_seq
        assert _wait(lambda: session.view_seq > seq + 2, 5)
        view = cv2.imdecode(np.frombuffer(session.view_jpeg, np.uint8), cv2.IMREAD_COLOR)
        assert abs(view[..., 2].astype(int).mean() - raw[..., 2].astype(int).mean()) < 15
    finally:
        session.autopilot = False
        session.close()
