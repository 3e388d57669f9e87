"""The link's camera and capture commands, thermal frames, and the agent that obeys them."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from tests.robot.test_link import TOKEN, _free_address

from visavoid.robot.agent import RobotAgent, SimBackend
from visavoid.robot.interfaces import Command
from visavoid.robot.link import (
    AgentLink,
    ClientLink,
    LinkError,
    decode,
    encode_command,
    encode_frame,
)
from visavoid.robot.thermal import blend, colourize, from_grey, to_grey
from visavoid.sim.worlds import make_world


def _command(**fields):
    return encode_command(seq=0, session="ab", **fields)


def test_camera_and_capture_commands_are_checked():
    assert decode(_command(kind="camera", pan_deg=10, tilt_deg=-5.5)).header["pan_deg"] == 10
    decode(_command(kind="capture", width=160, height=120, grayscale=True, fps=10))
    bad = [
        dict(kind="camera", pan_deg=10),  # no tilt
        dict(kind="camera", pan_deg=500, tilt_deg=0),
        dict(kind="camera", pan_deg="left", tilt_deg=0),
        dict(kind="camera", pan_deg=0, tilt_deg=0, speed=3),
        dict(kind="capture", width=8, height=120, grayscale=True, fps=10),
        dict(kind="capture", width=160, height=120, grayscale="yes", fps=10),
        dict(kind="capture", width=160, height=120, grayscale=False, fps=1000),
        dict(kind="capture", width=160.5, height=120, grayscale=False, fps=10),
    ]
    for fields in bad:
        with pytest.raises(LinkError):
            encode_command(seq=0, session="ab", **fields)


def test_thermal_frames_carry_their_scale_and_round_trip():
    t = np.linspace(18.0, 40.0, 160 * 120, dtype=np.float32).reshape(120, 160)
    grey, scale = to_grey(t)
    msg = decode(encode_frame(grey, camera="thermal", frame=3, capture_t=1.0, seq=0,
                              encoding="png", scale_c=scale))  # fmt: skip
    assert msg.header["scale_c"] == [18.0, 40.0]
    back = from_grey(msg.image(), msg.header["scale_c"])
    assert np.abs(back - t).max() <= 22.0 / 255 / 2 + 1e-4  # half a grey level
    _flat, flat_scale = to_grey(np.full((4, 4), 21.3, np.float32))
    assert flat_scale[1] - flat_scale[0] >= 4.0  # a uniform scene keeps a usable span
    header, payload = encode_frame(grey, camera="thermal", frame=3, capture_t=1.0, seq=0,
                                   encoding="png", scale_c=scale)  # fmt: skip
    for bad in ([40.0, 18.0], [18.0], ["a", 3], [18.0, 5000.0]):
        import json

        h = json.loads(header)
        h["scale_c"] = bad
        with pytest.raises(LinkError, match="scale_c"):
            decode([json.dumps(h).encode(), payload])
    hot = colourize(np.array([[0, 255]], np.uint8))
    assert hot[0, 1].sum() > hot[0, 0].sum() + 300  # hot is bright, cold dark
    mixed = blend(np.zeros((4, 4, 3), np.uint8), np.full((4, 4, 3), 100, np.uint8), 0.25)
    assert int(mixed[0, 0, 0]) == 25
    with pytest.raises(ValueError, match="finite"):
        to_grey(np.array([[np.nan]]))


def _drain(client, seconds):
    got = []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        msg = client.recv(timeout_s=0.05)
        if msg is not None:
            got.append(msg)
    return got


def test_the_agent_points_the_mount_changes_capture_and_sends_thermal_frames():
    address = _free_address()
    backend = SimBackend(make_world("gate", seed=0), "fumebot", start=0)
    with AgentLink(address, token=TOKEN) as link, ClientLink(address, token=TOKEN) as client:
        agent = RobotAgent(backend, link, rate_hz=20)
        agent.step()
        time.sleep(0.3)  # let the client connect
        _drain(client, 0.1)
        client.send_command("camera", pan_deg=30.0, tilt_deg=10.0)
        time.sleep(0.1)
        for _ in range(20):
            agent.step()
        got = _drain(client, 0.3)
        telemetry = [m.header["readings"] for m in got if m.type == "telemetry"]
        assert abs(telemetry[-1]["camera_pan_deg"] - 30.0) < 0.5
        assert abs(telemetry[-1]["camera_tilt_deg"] - 10.0) < 0.5
        assert telemetry[-1]["watchdog_stopped"] == 1.0  # a camera command is no drive command
        thermal = [m for m in got if m.type == "frame" and m.header["camera"] == "thermal"]
        front = [m for m in got if m.type == "frame" and m.header["camera"] == "front"]
        assert len(front) == 20 and len(thermal) == 9  # 9 fps of 20 cycles, evenly spread
        assert (thermal[0].header["width"], thermal[0].header["height"]) == (160, 120)
        temps = from_grey(thermal[0].image(), thermal[0].header["scale_c"])
        assert 15.0 < float(np.median(temps)) < 25.0  # the course at room temperature

        client.send_command("capture", width=160, height=120, grayscale=True, fps=5.0)
        time.sleep(0.1)
        for _ in range(20):
            agent.step()
        got = _drain(client, 0.3)
        front = [m for m in got if m.type == "frame" and m.header["camera"] == "front"]
        assert len(front) == 5
        image = front[0].image()
        assert image.shape == (120, 160, 3)
        assert np.array_equal(image[..., 0], image[..., 2])  # grey
        full = encode_frame(backend.capture()["front"], camera="front", frame=0, capture_t=0.0,
                            seq=0)  # fmt: skip
        assert len(front[0].payload) < len(full[1]) / 2
    backend.close()


def test_a_camera_command_to_a_robot_without_a_mount_is_logged_not_obeyed(caplog):
    class Fixed:
        def capture(self):
            return {"front": np.zeros((24, 32, 3), np.uint8)}

        def drive(self, command):
            return command

        def readings(self):
            return {}

        def close(self):
            pass

    address = _free_address()
    with AgentLink(address, token=TOKEN) as link, ClientLink(address, token=TOKEN) as client:
        agent = RobotAgent(Fixed(), link, rate_hz=20)
        agent.step()
        time.sleep(0.3)
        client.send_command("camera", pan_deg=30.0, tilt_deg=0.0)
        client.send_command("velocity", v_m_s=0.1, w_rad_s=0.0)
        time.sleep(0.1)
        with caplog.at_level("WARNING", logger="visavoid.agent"):
            assert agent.step() == Command(0.1, 0.0)  # the drive command still obeyed
        assert "no pan/tilt mount" in caplog.text


def test_robot_agent_command_raises_alerts_from_sources_and_calls_its_notifier(tmp_path):
    import sys

    from visavoid.cli import robot_agent

    x, y, _ = make_world("gate", seed=0).starts[0]
    out = tmp_path / "alert.json"
    script = f"import sys; open({str(out)!r}, 'w').write(sys.stdin.read())"
    cfg = robot_agent.Config(
        address=_free_address(), robot="fumebot", world="gate", seconds=1.5,
        sources=f"eco2_ppm:{x},{y},5000", alerts="eco2_ppm>1000; temperature_c<-30",
        notify_command=f'{sys.executable} -c "{script}"',
    )  # fmt: skip
    counts = robot_agent.run(cfg)
    assert counts["frames"] >= 5  # 1.5 s at 20 Hz less the start-up: a loaded machine's margin
    alert = json.loads(out.read_text())
    assert alert["sensor"] == "eco2_ppm" and alert["value"] > 1000
    for bad in ("eco2_ppm=5", "eco2_ppm>lots", "smell>3"):
        with pytest.raises(ValueError):
            robot_agent.parse_alerts(bad)
    with pytest.raises(ValueError, match="need --alerts"):
        robot_agent.run(robot_agent.Config(address=_free_address(), notify_webhook="http://x"))
