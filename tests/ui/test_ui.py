"""The web UI in a real headless Chromium: video arrives, W moves the simulated robot, T
records an episode to disk, N switches the autopilot, an alert shows, settings are saved;
and a killed UI keeps every finished episode."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request

import pytest
from tests.robot.test_link import TOKEN, _free_address

from visavoid.data import Dataset

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
UI_TOKEN = "ui-test-token-0123456789abcdef"  #: the page's secret in tests (`make_app(token=)`)
AUTH = {"Authorization": f"Bearer {UI_TOKEN}"}
needs_browser = pytest.mark.skipif(
    CHROMIUM is None, reason="Debian's chromium is not installed (./setup.sh installs it)"
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start_agent(address, log_path, *, world="gate", world_seed=0, start=0):
    env = dict(os.environ, VISAVOID_LINK_TOKEN=TOKEN, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    log = open(log_path, "ab")  # noqa: SIM115 - the child keeps it
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "visavoid.cli",
            "robot-agent",
            "--backend",
            "sim",
            "--robot",
            "fumebot",
            "--world",
            world,
            "--world-seed",
            str(world_seed),
            "--start",
            str(start),
            "--address",
            address,
            "--rate-hz",
            "20",
        ],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )


@pytest.fixture
def agent(tmp_path):
    """A simulated FumeBot at the gate course: a robot agent process on a free address."""
    address = _free_address()
    proc = _start_agent(address, tmp_path / "agent.log")
    yield address, proc
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()


def _pose(session):
    r = session.status()["readings"]
    return r.get("truth_x_m"), r.get("truth_y_m")


def _moved(session, start, metres) -> bool:
    """The robot is more than `metres` from `start` (the simulator's pace depends on the
    machine's load, so tests wait for a distance rather than sleep a fixed time)."""
    x, y = _pose(session)
    return ((x - start[0]) ** 2 + (y - start[1]) ** 2) ** 0.5 > metres


def _wait(predicate, timeout_s=10.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return False


@pytest.mark.slow
@needs_browser
def test_the_page_drives_records_and_switches_the_autopilot(agent, tmp_path):
    import uvicorn
    from playwright.sync_api import sync_playwright

    from visavoid.robot.specs import robot_config
    from visavoid.ui import UISession, UISettings
    from visavoid.ui.server import make_app

    address, _ = agent
    settings = UISettings(agent=address, out=str(tmp_path / "out"), thresholds={"eco2_ppm": 1500.0})
    session = UISession(settings, robot_config("fumebot"), token=TOKEN)
    assert _wait(lambda: session.status()["frames"] > 0, 30), "no frames from the agent"
    port = _free_port()
    server = uvicorn.Server(
        uvicorn.Config(
            make_app(session, tmp_path / "ui.json", token=UI_TOKEN),
            host="127.0.0.1",
            port=port,
            log_level="warning",
        )
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    assert _wait(lambda: server.started)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(
                executable_path=CHROMIUM,
                args=[
                    "--no-sandbox",
                    "--disable-gpu",
                    "--disable-background-networking",
                    "--disable-component-update",
                    "--disable-sync",
                    "--no-first-run",
                ],
            )
            page = browser.new_page()
            page.goto(f"http://127.0.0.1:{port}/?token={UI_TOKEN}")
            # video frames arrive: the <img> decodes the MJPEG stream, the HUD counts them
            page.wait_for_function(
                "document.getElementById('video').naturalWidth > 0", timeout=15_000
            )
            assert page.evaluate("document.getElementById('video').naturalWidth") == 320
            page.wait_for_function(
                "document.getElementById('hud').textContent.includes('fps')", timeout=5_000
            )
            assert _wait(lambda: session.status()["fps"] >= 10)
            assert "connected" in page.text_content("#connection")

            # W drives the robot forward
            page.click("body")
            start = _pose(session)
            page.keyboard.down("w")
            assert _wait(lambda: session.keys == "W")
            assert _wait(lambda: _moved(session, start, 0.2))  # however busy the machine
            page.keyboard.up("w")
            assert _wait(lambda: session.keys == "")

            # T records frames and keys; T again finishes the episode on disk
            page.keyboard.press("t")
            assert _wait(lambda: session.recording)
            page.keyboard.down("w")
            time.sleep(1.0)
            page.keyboard.down("a")
            time.sleep(0.5)
            page.keyboard.up("a")
            page.keyboard.up("w")
            page.keyboard.press("t")
            assert _wait(lambda: not session.recording)
            ds = Dataset(tmp_path / "out" / "keys")
            assert len(ds) == 1
            with ds.episode(ds.episodes[0].index) as ep:
                keys = ep["extra/key"][:].tolist()
                assert ep.attrs["driver"] == "web-ui"
            assert len(keys) >= 15
            assert set(keys) <= {0, 1} and 1 in keys and 0 in keys  # W, then W+A
            assert "frames recorded" in page.text_content("#rec-status")

            # N switches the autopilot on with the picked policy, and off again
            page.select_option("#policy", "constant")
            page.keyboard.press("n")
            assert _wait(lambda: session.autopilot)
            page.wait_for_function(
                "document.getElementById('hud').textContent.includes('autopilot')"
            )
            start = _pose(session)
            assert _wait(lambda: _moved(session, start, 0.1))  # it drives by itself
            page.keyboard.press("n")
            assert _wait(lambda: not session.autopilot)

            # an alert threshold crossed shows a visible alert; settings are saved
            page.fill("#thresholds", '{"truth_x_m": 0.0}')
            page.click("#save")
            page.wait_for_selector("#alerts", state="visible", timeout=5_000)
            assert "truth_x_m" in page.text_content("#alerts")
            saved = json.loads((tmp_path / "ui.json").read_text())
            assert saved["thresholds"] == {"truth_x_m": 0.0}
            browser.close()
    finally:
        server.should_exit = True
        thread.join(timeout=5)
        session.close()


def _post(port, path, body=None, token=UI_TOKEN):
    req = urllib.request.Request(
        f"http://127.0.0.1:{port}{path}",
        method="POST",
        data=json.dumps(body or {}).encode(),
        headers={"Content-Type": "application/json", "Authorization": f"Bearer {token}"},
    )
    with urllib.request.urlopen(req, timeout=5) as r:
        return json.loads(r.read())


def _get(port, path, token=UI_TOKEN):
    req = urllib.request.Request(
        f"http://127.0.0.1:{port}{path}", headers={"Authorization": f"Bearer {token}"}
    )
    with urllib.request.urlopen(req, timeout=5) as r:
        return json.loads(r.read())


def _printed_token(lines: list) -> str | None:
    """The token in the URL `visavoid ui` printed (its output is read into `lines`)."""
    for line in lines:
        if "?token=" in line:
            return line.split("?token=", 1)[1].split()[0]
    return None


@pytest.mark.slow
def test_a_killed_ui_keeps_every_finished_episode(agent, tmp_path):
    address, _ = agent
    port = _free_port()
    out = tmp_path / "out"
    env = dict(os.environ, VISAVOID_LINK_TOKEN=TOKEN)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "visavoid.cli",
            "ui",
            "--agent",
            address,
            "--port",
            str(port),
            "--settings",
            str(tmp_path / "ui.json"),
            "--out",
            str(out),
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True).start()
    try:
        assert _wait(lambda: _printed_token(lines), 40), f"no URL printed: {lines}"
        token = _printed_token(lines)

        def up():
            try:
                return _get(port, "/api/status", token)["frames"] > 5
            except OSError:
                return False

        assert _wait(up, 40), "the UI did not come up"
        with pytest.raises(urllib.error.HTTPError, match="401"):
            _get(port, "/api/status", token="")  # the secret of this start is needed

        def held(keys, seconds):  # the page re-sends held keys every 150 ms
            t_end = time.monotonic() + seconds
            while time.monotonic() < t_end:
                _post(port, "/api/keys", {"keys": keys}, token)
                time.sleep(0.15)

        for _ in range(2):  # two finished episodes
            _post(port, "/api/record", token=token)
            held("W", 0.8)
            _post(port, "/api/keys", {"keys": ""}, token)
            _post(port, "/api/record", token=token)
        _post(port, "/api/record", token=token)  # a third, still being recorded when the UI dies
        held("WD", 0.8)
        assert _get(port, "/api/status", token)["recording"]
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    ds = Dataset(out / "keys")
    assert len(ds) == 2 and all(e.n_frames >= 8 for e in ds.episodes)
    assert len(ds.dropped) == 1 and "interrupted" in ds.dropped[0][1]
    # the recordings are a training set as they are: a pilot trained elsewhere (here on
    # synthetic frames, as a simulator-trained one would be) is fine-tuned on them
    from tests.fumebot.test_cnn import _learnable

    from visavoid.cli import main
    from visavoid.fumebot.cnn import CNNPilot

    CNNPilot("small", epochs=1).fit(_learnable(n_episodes=2, n=20)).save(tmp_path / "sim")
    tuned = tmp_path / "tuned"
    assert main(["train", "cnn", "--data", str(out / "keys"), "--init", str(tmp_path / "sim"),
                 "--epochs", "1", "--val-fraction", "0", "--test-fraction", "0.5",
                 "--balance", "none", "--out", str(tuned)]) == 0  # fmt: skip
    report = json.loads(tuned.with_name("tuned.report.json").read_text())
    assert report["init"]["path"] == str(tmp_path / "sim")
    assert report["train_frames"] >= 8 and report["test_frames"] >= 8


def test_bad_requests_and_settings_are_refused(tmp_path):
    from visavoid.ui import UISettings

    with pytest.raises(ValueError, match="tcp://"):
        UISettings(agent="localhost:5555").check()
    (tmp_path / "ui.json").write_text('{"agnet": "tcp://x:1"}')
    with pytest.raises(ValueError, match="unknown settings"):
        UISettings.load(tmp_path / "ui.json")
    (tmp_path / "ui.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        UISettings.load(tmp_path / "ui.json")
    s = UISettings(agent="tcp://127.0.0.1:6000", rate_hz=10.0)
    s.save(tmp_path / "saved.json")
    assert UISettings.load(tmp_path / "saved.json") == s
    assert UISettings.load(tmp_path / "missing.json") == UISettings()


def test_the_api_validates_what_the_page_sends(agent, tmp_path, monkeypatch):
    from fastapi.testclient import TestClient

    from visavoid.robot.specs import robot_config
    from visavoid.ui import UISession, UISettings
    from visavoid.ui import session as session_module
    from visavoid.ui.server import make_app

    # the keys posted below must still be held at the end: no heartbeat here, and a loaded
    # machine can take longer than the 0.5 s hold between the requests
    monkeypatch.setattr(session_module, "KEYS_HOLD_S", 60.0)

    address, _ = agent
    session = UISession(
        UISettings(agent=address, out=str(tmp_path)), robot_config("fumebot"), token=TOKEN
    )
    try:
        client = TestClient(
            make_app(session, token=UI_TOKEN), base_url="http://127.0.0.1:8000", headers=AUTH
        )
        assert client.post("/api/keys", json={"keys": "WX"}).status_code == 422
        assert client.post("/api/keys", json={"keys": "wd", "shift": True}).json() == {"keys": "DW"}
        r = client.post("/api/autopilot", json={"on": True, "policy": "vff"})
        assert r.status_code == 400 and "autopilot runs" in r.json()["detail"]
        r = client.post("/api/autopilot", json={"on": True, "policy": "cnn", "model": ""})
        assert r.status_code == 400 and "model" in r.json()["detail"]
        r = client.post("/api/settings", json={"rate_hz": 500})
        assert r.status_code == 400 and "rate_hz" in r.json()["detail"]
        r = client.post("/api/settings", json={"colour": "red"})
        assert r.status_code == 400 and "Unknown settings" in r.json()["detail"]
        assert client.get("/video/rear").status_code == 404
        assert "W" in session.status()["keys"] and session.shift
    finally:
        session.close()


@pytest.mark.slow
def test_the_ui_reconnects_by_itself_when_the_agent_comes_back(tmp_path):
    from visavoid.robot.specs import robot_config
    from visavoid.ui import UISession, UISettings

    address = _free_address()
    first = _start_agent(address, tmp_path / "agent.log")
    session = UISession(
        UISettings(agent=address, out=str(tmp_path)), robot_config("fumebot"), token=TOKEN
    )
    second = None
    try:
        assert _wait(lambda: session.status()["connected"], 60), "no frames from the agent"
        first.send_signal(signal.SIGKILL)  # the robot's program dies: the link drops
        first.wait(timeout=10)
        assert _wait(lambda: not session.status()["connected"], 5)
        before = session.frames_received
        second = _start_agent(address, tmp_path / "agent.log")  # and comes back
        assert _wait(lambda: session.frames_received > before + 20, 60)
        assert session.status()["connected"]
        session.set_keys("W")  # and obeys the UI again
        assert _wait(lambda: (session.telemetry.get("executed") or {}).get("v_m_s", 0) > 0, 10)
    finally:
        session.close()
        for proc in (first, second):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait(timeout=10)
