"""The web UI against a hostile page and a careless user (issue 27): the secret of each
start, Host and Origin checks, JSON bodies only, typed settings, no alert commands over
HTTP, recordings kept in the data folder, held keys that expire, and a receiver that
survives bad messages."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import threading
import time

import numpy as np
import pytest
from tests.robot.test_link import TOKEN
from tests.ui.test_camera_ui import BROWSER_ARGS, _serve
from tests.ui.test_ui import (  # noqa: F401
    AUTH,
    CHROMIUM,
    UI_TOKEN,
    _free_port,
    _wait,
    agent,
    needs_browser,
)

from visavoid.robot.link import encode_frame, free_address
from visavoid.ui import UISession, UISettings
from visavoid.ui.session import KEYS_HOLD_S

ORIGIN = "http://127.0.0.1:8000"  #: the UI's own origin in the TestClient's requests
REPRO = '{"notify_command":["sh","-c","id > PWNED"],"thresholds":{"sim_t_s":0}}'


@pytest.fixture
def session(tmp_path):
    """A session whose agent is not there (enough for the HTTP side)."""
    s = UISession(UISettings(agent=free_address(), out=str(tmp_path / "data")))
    yield s
    s.close()


def _client(session, settings_path=None, **kw):
    from fastapi.testclient import TestClient

    from visavoid.ui.server import make_app

    app = make_app(session, settings_path, token=UI_TOKEN, **kw)
    return TestClient(app, base_url=ORIGIN)


class _Acks:
    """Every command the agent obeyed between cycles, as (agent time, v_m_s), sampled from
    `session.command_ack` by a thread (the agent acknowledges each command it takes)."""

    def __init__(self, session):
        self.session, self.seen, self._stop = session, [], threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        last = None
        while not self._stop.wait(0.002):
            ack = self.session.command_ack
            if ack and ack is not last:
                last = ack
                self.seen.append((float(ack["t"]), float(ack["executed"]["v_m_s"])))

    def first_stop_after(self, t: float) -> float | None:
        return next((at for at, v in list(self.seen) if at > t and v == 0.0), None)

    def moving_after(self, t: float) -> bool:
        return any(at > t and v > 0 for at, v in list(self.seen))

    def close(self):
        self._stop.set()
        self._thread.join(2)


# ---- the secret, Host, Origin, content type -------------------------------------------
@pytest.mark.slow
def test_a_cross_origin_text_plain_post_is_refused_and_runs_nothing(agent, tmp_path):  # noqa: F811
    """The issue's repro: from any origin, a text/plain POST set a shell command that ran
    on the next alert and was saved for the next start."""
    from visavoid.robot.specs import robot_config

    pwned = tmp_path / "pwned"
    body = REPRO.replace("PWNED", str(pwned))
    settings_path = tmp_path / "ui.json"
    session = UISession(UISettings(agent=agent[0], out=str(tmp_path / "data")),
                        robot_config("fumebot"), token=TOKEN)  # fmt: skip
    try:
        assert _wait(lambda: session.status()["frames"] > 0, 30), "no frames from the agent"
        client = _client(session, settings_path)
        attack = {"Origin": "http://evil.example", "Content-Type": "text/plain"}
        r = client.post("/api/settings", content=body, headers=attack)
        assert r.status_code == 403 and "Origin" in r.json()["detail"]
        # even with the secret: not text/plain, and never a command over HTTP
        r = client.post("/api/settings", content=body, headers=attack | AUTH | {"Origin": ORIGIN})
        assert r.status_code == 415
        r = client.post("/api/settings", json=json.loads(body), headers=AUTH)
        assert r.status_code == 403 and "notify_command" in r.json()["detail"]
        for path in ("/api/record", "/api/video"):  # nor recording from another origin
            r = client.post(path, json={}, headers=AUTH | {"Origin": "http://evil.example"})
            assert r.status_code == 403
        n = session.frames_received
        assert _wait(lambda: session.frames_received > n + 20, 10)
        time.sleep(2.0)  # the old UI ran the command within 2 s
        assert not pwned.exists()
        assert session.settings.notify_command == [] and "sim_t_s" not in session.alerts
        assert not session.recording and not session.video_recording
        assert not settings_path.exists() or "notify" not in json.loads(settings_path.read_text())
    finally:
        session.close()


def test_every_route_needs_the_secret(session):
    client = _client(session)
    routes = [("GET", "/"), ("GET", "/api/status"), ("GET", "/api/settings"),
              ("GET", "/api/policies"), ("GET", "/video/view"), ("GET", "/video/front"),
              ("POST", "/api/keys"), ("POST", "/api/record"), ("POST", "/api/video"),
              ("POST", "/api/autopilot"), ("POST", "/api/camera"),
              ("POST", "/api/settings")]  # fmt: skip
    for method, path in routes:
        r = client.request(method, path, json={})
        assert r.status_code == 401, (method, path, r.status_code)
        assert "token" in r.json()["detail"]
        wrong = {"Authorization": "Bearer " + "x" * len(UI_TOKEN)}
        assert client.request(method, path, json={}, headers=wrong).status_code == 403
        assert client.request(method, path, json={}, params={"token": "nope"}).status_code == 403
    # the secret as ?token= or a Bearer header
    assert client.get("/api/status", params={"token": UI_TOKEN}).status_code == 200
    assert client.get("/api/status", headers=AUTH).json()["keys"] == ""
    # the page opened with ?token= keeps it in an HttpOnly, SameSite=Strict cookie ...
    r = client.get("/", params={"token": UI_TOKEN}, follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == "/"
    cookie = r.headers["set-cookie"]
    assert "HttpOnly" in cookie and "samesite=strict" in cookie.lower()
    # ... which then carries every request of the page
    assert "<title>visavoid</title>" in client.get("/").text
    assert client.post("/api/keys", json={"keys": "w"}).json() == {"keys": "W"}
    client.cookies.clear()
    assert client.get("/api/status").status_code == 401


def test_a_new_token_each_start_unless_given(session):
    from visavoid.ui.server import make_app

    first, second = make_app(session).state.token, make_app(session).state.token
    assert first != second and len(first) >= 32
    with pytest.raises(ValueError, match="at least 16 characters"):
        make_app(session, token="short")


def test_host_and_origin_are_checked(session):
    from fastapi.testclient import TestClient

    from visavoid.ui.server import make_app

    client = _client(session, allowed_hosts=("robot-laptop.local",))
    for host in ("127.0.0.1:8000", "localhost:8000", "[::1]:8000", "LOCALHOST",
                 "robot-laptop.local:8000"):  # fmt: skip
        assert client.get("/api/status", headers=AUTH | {"Host": host}).status_code == 200
    for host in ("evil.example", "evil.example:8000", "127.0.0.1.evil.example", ""):
        r = client.get("/api/status", headers=AUTH | {"Host": host})
        assert r.status_code == 403 and "--allowed-host" in r.json()["detail"], host
    # no allowed host: only the loopback names (a DNS-rebinding page is not answered)
    for base in ("http://robot-laptop.local:8000", "http://evil.example"):
        rebound = TestClient(make_app(session, token=UI_TOKEN), base_url=base)
        assert rebound.get("/api/status", headers=AUTH).status_code == 403
    # Origin: this UI's own, or none (a typed URL); any other is refused, "null" too
    origins = {ORIGIN: 200, "https://127.0.0.1:8000": 200, "http://evil.example": 403,
               "null": 403, "http://127.0.0.1:9999": 403}  # fmt: skip
    for origin, status in origins.items():
        r = client.post("/api/keys", json={"keys": ""}, headers=AUTH | {"Origin": origin})
        assert r.status_code == status, origin
    site = {"Sec-Fetch-Site": "cross-site", "Sec-Fetch-Mode": "no-cors"}
    assert client.get("/video/view", headers=AUTH | site).status_code == 403


def test_json_bodies_need_the_json_content_type(session):
    client = _client(session)
    for kind in ("text/plain", "application/x-www-form-urlencoded", "multipart/form-data", None):
        headers = AUTH | ({"Content-Type": kind} if kind else {})
        r = client.post("/api/keys", content=b'{"keys": "W"}', headers=headers)
        assert r.status_code == 415, kind
        assert "application/json" in r.json()["detail"]
    assert session.keys == ""
    headers = AUTH | {"Content-Type": "application/json; charset=utf-8"}
    assert client.post("/api/keys", content=b'{"keys": "W"}', headers=headers).status_code == 200
    assert session.keys == "W"


# ---- settings ---------------------------------------------------------------------------
WRONG_TYPES = {  # the repros (`out` to `agent`), and two more
    "out": {"out": None},
    "token_file": {"token_file": ["x"]},
    "policy": {"policy": 5},
    "rate_hz": {"rate_hz": "50"},
    "agent": {"agent": 5},
    "thresholds.eco2_ppm": {"thresholds": {"eco2_ppm": "high"}},
    "grayscale": {"grayscale": 1},
}


@pytest.mark.parametrize("field", list(WRONG_TYPES))
def test_settings_of_the_wrong_type_are_refused_and_never_saved(session, tmp_path, field):
    settings_path = tmp_path / "ui.json"
    before = session.settings
    r = _client(session, settings_path).post("/api/settings", json=WRONG_TYPES[field], headers=AUTH)
    assert r.status_code == 422, r.text
    assert f"'{field}'" in r.json()["detail"]
    assert not settings_path.exists() and session.settings == before


def test_alert_commands_are_set_on_disk_only(session, tmp_path):
    client = _client(session, tmp_path / "ui.json")
    for body in ({"notify_command": ["true"]}, {"notify_webhook": "https://example.org/h"},
                 {"allowed_hosts": ["evil.example"]}):  # fmt: skip
        r = client.post("/api/settings", json=body, headers=AUTH)
        assert r.status_code == 403 and "never over HTTP" in r.json()["detail"]
    shown = client.get("/api/settings", headers=AUTH).json()
    assert shown["notify_command"] == [] and "notify_command" in shown["read_only"]
    assert not (tmp_path / "ui.json").exists()


def test_recordings_stay_in_the_data_folder(session, tmp_path):
    root = session.data_root
    assert root == (tmp_path / "data").resolve()
    (tmp_path / "elsewhere").mkdir()
    root.mkdir(parents=True)
    (root / "escape").symlink_to(tmp_path / "elsewhere")
    client = _client(session, tmp_path / "ui.json")
    for out in ("../elsewhere", "sub/../../elsewhere", str(tmp_path / "elsewhere"), "/tmp",
                "escape", str(root / "escape" / "deeper")):  # fmt: skip
        r = client.post("/api/settings", json={"out": out}, headers=AUTH)
        assert r.status_code == 400 and "out must" in r.json()["detail"], out
    assert not (tmp_path / "ui.json").exists()
    r = client.post("/api/settings", json={"out": "run-2"}, headers=AUTH)  # inside: fine
    assert r.status_code == 200 and r.json()["out"] == str(root / "run-2")
    assert json.loads((tmp_path / "ui.json").read_text())["out"] == str(root / "run-2")
    # a folder swapped for a symlink out of the data folder afterwards is refused too
    (root / "run-2").symlink_to(tmp_path / "elsewhere")
    r = client.post("/api/record", json={}, headers=AUTH)
    assert r.status_code == 400 and "data folder" in r.json()["detail"]
    assert not session.recording


@pytest.mark.parametrize("field", [*list(WRONG_TYPES)[:5], "a folder"])
def test_an_invalid_settings_file_is_a_one_line_error(tmp_path, capsys, monkeypatch, field):
    import uvicorn

    from visavoid.cli import main

    def serve(*args, **kw):
        raise AssertionError("the UI started with invalid settings")

    monkeypatch.setattr(uvicorn, "run", serve)
    path = tmp_path / "ui.json"
    content = json.dumps(WRONG_TYPES.get(field))
    if field == "a folder":  # `visavoid ui --settings DIR`
        path.mkdir()
    else:
        path.write_text(content)
    assert main(["ui", "--settings", str(path), "--port", "8765"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert str(path) in err and ("is a folder" if field == "a folder" else f"'{field}'") in err
    if path.is_file():
        assert path.read_text() == content  # left as it was


# ---- held keys expire -------------------------------------------------------------------
@pytest.mark.slow
def test_held_keys_expire_without_a_heartbeat(agent, tmp_path):  # noqa: F811
    """The issue's repro: one POST of W and nothing more drove the robot for ever."""
    from visavoid.robot.specs import robot_config

    session = UISession(UISettings(agent=agent[0], out=str(tmp_path / "data")),
                        robot_config("fumebot"), token=TOKEN)  # fmt: skip
    acks = _Acks(session)
    try:
        assert _wait(lambda: session.status()["frames"] > 0, 30), "no frames from the agent"
        client = _client(session)
        t_first = time.time()
        sent = []  # when each beat's POST set off
        while time.time() < t_first + 1.2:  # the page's heartbeat: W again every 150 ms
            sent.append(time.time())
            assert client.post("/api/keys", json={"keys": "W"}, headers=AUTH).status_code == 200
            t_last = time.time()
            time.sleep(0.15)
        expired = session.status()["keys_expired"]
        assert session.keys == "W" and acks.moving_after(t_last - 0.5)  # it kept driving
        # not stopped while it beats: a stop before the last beat is one the page earned by
        # going quiet for KEYS_HOLD_S (a loaded machine can stretch a beat that long)
        seen = list(acks.seen)
        moving = min(at for at, v in seen if at > t_first and v > 0)  # W obeyed from here
        stops = [at for at, v in seen if moving < at < sent[-1] and v == 0]
        for stop in stops:
            quiet = stop - max(t for t in sent if t < stop)
            assert quiet > KEYS_HOLD_S - 0.02, f"stopped {quiet:.3f} s after a beat"
        assert expired > 0 or not stops  # and every stop between beats was an expiry
        # then nothing: the robot stops within 0.6 s of the last POST, and stays stopped
        assert _wait(lambda: acks.first_stop_after(t_last) is not None, 3), "never stopped"
        stopped = acks.first_stop_after(t_last) - t_last
        assert 0.4 < stopped < 0.6, stopped
        assert session.keys == "" and session.status()["keys_expired"] == expired + 1
        time.sleep(0.5)
        assert not acks.moving_after(t_last + 0.6)
    finally:
        acks.close()
        session.close()


@contextlib.contextmanager
def _own_chromium(tmp_path):
    """A headless Chromium started here (so the test can kill it), driven over CDP."""
    from playwright.sync_api import sync_playwright

    port = _free_port()
    proc = subprocess.Popen(
        [CHROMIUM, "--headless", f"--remote-debugging-port={port}",
         f"--user-data-dir={tmp_path / 'chromium'}", *BROWSER_ARGS, "about:blank"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )  # fmt: skip
    try:
        with sync_playwright() as p:
            deadline = time.monotonic() + 30
            while True:
                try:
                    browser = p.chromium.connect_over_cdp(f"http://127.0.0.1:{port}")
                    break
                except Exception:
                    if time.monotonic() > deadline or proc.poll() is not None:
                        raise
                    time.sleep(0.2)
            yield browser, proc
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)


@pytest.mark.slow
@needs_browser
def test_a_killed_browser_with_w_held_stops_the_robot(agent, tmp_path):  # noqa: F811
    """The issue's browser test: a browser killed while W is held (no keyup, no unload,
    nothing more from the page) stops the robot within 0.6 s: the page's heartbeat stops
    and the UI's hold on the keys runs out."""
    from visavoid.robot.specs import robot_config

    session = UISession(UISettings(agent=agent[0], out=str(tmp_path / "data")),
                        robot_config("fumebot"), token=TOKEN)  # fmt: skip
    acks = _Acks(session)
    try:
        assert _wait(lambda: session.status()["frames"] > 0, 30), "no frames from the agent"
        with _serve(session, None) as port, _own_chromium(tmp_path) as (browser, proc):
            page = browser.contexts[0].new_page()
            page.goto(f"http://127.0.0.1:{port}/?token={UI_TOKEN}")
            page.wait_for_function(
                "document.getElementById('video').naturalWidth > 0", timeout=15_000
            )
            assert "?token" not in page.url  # kept as a cookie, not in the address bar
            page.click("body")
            page.keyboard.down("w")  # held: no key repeat comes from Playwright
            assert _wait(lambda: session.keys == "W", 5)
            time.sleep(1.5)  # longer than the hold: the heartbeat keeps it
            assert session.keys == "W" and acks.moving_after(time.time() - 0.5)
            assert session.status()["keys_expired"] == 0
            t_kill = time.time()
            os.killpg(proc.pid, signal.SIGKILL)  # the browser and its tabs die at once
            assert _wait(lambda: acks.first_stop_after(t_kill) is not None, 3), "never stopped"
            stopped = acks.first_stop_after(t_kill) - t_kill
            assert stopped < 0.6, stopped
            assert session.keys == "" and session.status()["keys_expired"] == 1
    finally:
        acks.close()
        session.close()


# ---- the receiver ------------------------------------------------------------------------
def test_the_receiver_survives_a_bad_message_and_says_how_the_link_is(tmp_path):
    """The issue's repro: 2,000 `[` then 2,000 `]` from the agent's side killed the UI's
    receiving thread; the page showed no video and said nothing."""
    import zmq

    address = free_address()
    host, port = address.rsplit(":", 1)
    ctx = zmq.Context()
    pub, pull = ctx.socket(zmq.PUB), ctx.socket(zmq.PULL)  # a raw agent
    for sock in (pub, pull):
        sock.setsockopt(zmq.LINGER, 0)
    pub.bind(address)
    pull.bind(f"{host}:{int(port) + 1}")
    image = np.zeros((48, 64, 3), np.uint8)
    seq = [0]

    def good_frames(session, n_more, timeout_s=5.0):
        target = session.frames_received + n_more
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and session.frames_received < target:
            seq[0] += 1
            pub.send_multipart(encode_frame(image, camera="front", frame=seq[0],
                                            capture_t=time.time(), seq=seq[0]))  # fmt: skip
            time.sleep(0.02)
        return session.frames_received >= target

    session = UISession(UISettings(agent=address, out=str(tmp_path)))
    try:
        assert session.status()["link"] == "no frames yet"
        assert good_frames(session, 3), "the UI never received"
        assert session.status()["link"] == "ok"
        pub.send_multipart([b"[" * 2000 + b"]" * 2000])
        pub.send_multipart([b"\xff\xfe not json", b"x"])
        pub.send_multipart([b'{"v": 1, "type": "frame"}', b"x"])
        assert good_frames(session, 5), "the receiver died on a bad message"
        receiver = next(t for t in session._threads if t.name == "ui-receive")
        assert receiver.is_alive()
        dropped = session.bad_messages + sum(getattr(session.link, "rejected", {}).values())
        assert dropped >= 3, (session.bad_messages, session.link.rejected)
        # the socket itself fails: the link is made anew, and frames come again
        old_link = session.link

        def broken(timeout_s=0.0):
            raise zmq.ZMQError(zmq.ETERM)

        old_link.recv = broken
        assert _wait(lambda: session.link is not old_link, 5), "the link was not made anew"
        assert session.link_failures >= 1
        assert good_frames(session, 3), "no frames after making the link anew"
        assert session.status()["link"] == "ok"
        # the page is told when the frames stop, and when another client took the robot
        assert _wait(lambda: session.status()["link"].startswith("no frames for"), 3)
        session.link.superseded_by = "c0ffee"
        assert "another client took over" in session.status()["link"]
    finally:
        session.close()
        pub.close()
        pull.close()
        ctx.term()
