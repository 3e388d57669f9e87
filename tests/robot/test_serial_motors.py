"""The serial motor backend against a pseudo-terminal that plays the microcontroller."""

from __future__ import annotations

import math
import os
import threading
import time

import pytest

from visavoid.robot.interfaces import Command
from visavoid.robot.kinematics import body_speeds, rpm, wheel_speeds
from visavoid.robot.serial_motors import SerialMotors, SerialMotorsError
from visavoid.robot.specs import FumeBotConfig, PioneerConfig


class Microcontroller(threading.Thread):
    """Reads `M l r` / `S` lines from the pty's controlling end and replies like firmware
    (or, with `mode`, wrongly or not at all); keeps every line it got."""

    def __init__(self, mode: str = "ok"):
        super().__init__(daemon=True)
        self.master, self.slave = os.openpty()
        self.device = os.ttyname(self.slave)
        self.mode, self.lines = mode, []
        self.running = True

    def run(self):
        buf = b""
        while self.running:
            try:
                chunk = os.read(self.master, 256)
            except OSError:
                return
            buf += chunk
            while b"\n" in buf:
                line, _, buf = buf.partition(b"\n")
                text = line.decode().strip()
                self.lines.append(text)
                if self.mode == "silent":
                    continue
                if self.mode == "garbage":
                    reply = "HELLO"
                elif text == "S":
                    reply = "OK 0 0"
                elif self.mode == "refuse":
                    reply = "ERR stepper driver fault"
                else:
                    _, left, right = text.split()
                    reply = f"OK {left} {right}"
                os.write(self.master, (reply + "\n").encode())

    def close(self):
        self.running = False
        os.close(self.master)
        os.close(self.slave)


@pytest.fixture
def mcu():
    made = []

    def make(mode="ok"):
        m = Microcontroller(mode)
        m.start()
        made.append(m)
        return m

    yield make
    for m in made:
        m.close()


def test_eq_a1_round_trips_and_the_limit_keeps_the_turn_radius():
    cfg = FumeBotConfig()
    for command in (Command(0.1, 0.3), Command(-0.05, 0.0), Command(0.0, -0.5)):
        left, right, executed = wheel_speeds(command, cfg)
        back = body_speeds(left, right, cfg)
        assert back.v_m_s == pytest.approx(executed.v_m_s)
        assert back.w_rad_s == pytest.approx(executed.w_rad_s)
    left, right, executed = wheel_speeds(Command(0.25, 0.5), cfg)
    assert max(abs(rpm(left)), abs(rpm(right))) == pytest.approx(41.0)
    assert executed.v_m_s / executed.w_rad_s == pytest.approx(0.25 / 0.5)  # same radius


def test_drive_sends_wheel_rpm_and_reports_what_runs(mcu):
    m = mcu()
    cfg = FumeBotConfig()
    motors = SerialMotors(m.device, cfg, timeout_s=1.0)
    executed = motors.drive(Command(0.2, 0.0))  # 27.3 rpm
    assert m.lines[-1] == "M 27.28 27.28"
    assert executed.v_m_s == pytest.approx(0.2, rel=1e-3) and executed.w_rad_s == 0.0
    executed = motors.drive(Command(0.25, math.radians(60)))  # the outer wheel at 57.8 rpm
    left, right = (float(v) for v in m.lines[-1].split()[1:])
    assert right == 41.0 and left == pytest.approx(7.37, abs=0.01)  # scaled together
    assert executed.v_m_s == pytest.approx(0.177, abs=1e-3)
    executed = motors.drive(Command(0.0, 0.5))
    left, right = (float(v) for v in m.lines[-1].split()[1:])
    assert left == pytest.approx(-right) and right > 0  # turning left on the spot
    assert executed.w_rad_s == pytest.approx(0.5, rel=1e-2) and executed.v_m_s == 0.0
    assert motors.drive(Command(0.0, 0.0)) == Command(0.0, 0.0) and m.lines[-1] == "S"
    motors.close()
    assert m.lines[-1] == "S"  # closing stops the wheels


def test_a_silent_refusing_or_garbled_controller_is_an_error(mcu):
    for mode, match in (
        ("silent", "No reply from the motor controller"),
        ("refuse", "refused: 'stepper driver fault'"),
        ("garbage", "Unexpected reply 'HELLO'"),
    ):
        m = mcu(mode)
        motors = SerialMotors(m.device, PioneerConfig(), timeout_s=0.2)
        with pytest.raises(SerialMotorsError, match=match):
            motors.drive(Command(0.1, 0.0))
        os.close(motors.fd)
    with pytest.raises(SerialMotorsError, match="Cannot open"):
        SerialMotors("/dev/no-such-tty", PioneerConfig())
    with pytest.raises(ValueError, match="baud"):
        SerialMotors("/dev/null", PioneerConfig(), baud=1234)


@pytest.mark.slow
def test_robot_agent_hardware_backend_streams_a_camera_and_drives_the_serial_motors(mcu, tmp_path):
    import subprocess
    import sys

    import cv2
    import numpy as np
    from tests.robot.test_link import _free_address

    from visavoid.cli.robot_agent import ensure_token
    from visavoid.robot.link import ClientLink

    token, _, _ = ensure_token()  # the agent's default token, as a client on this machine finds it
    clip = str(tmp_path / "camera.avi")
    out = cv2.VideoWriter(clip, cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48))
    for i in range(200):
        out.write(np.full((48, 64, 3), i % 256, np.uint8))
    out.release()
    m = mcu()
    address = _free_address()
    cmd = [sys.executable, "-m", "visavoid.cli", "robot-agent", "--backend", "hardware",
           "--address", address, "--camera", clip, "--width", "64", "--height", "48",
           "--serial", m.device, "--robot", "fumebot", "--rate-hz", "20",
           "--seconds", "3"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        with ClientLink(address, token=token) as client:
            frames = 0
            started = time.monotonic()  # the agent needs a moment to open camera and line
            while client.recv(timeout_s=0.5) is None:
                assert time.monotonic() - started < 60, "the agent sent nothing for 60 s"
            for _ in range(40):
                client.send_command("keys", keys="W")
                while (msg := client.recv(timeout_s=0.05)) is not None:
                    if msg.type == "frame":
                        assert msg.header["camera"] == "front"
                        assert msg.image().shape == (48, 64, 3)
                        frames += 1
        text = proc.communicate(timeout=30)[0].decode()
    finally:
        proc.kill()
    assert proc.returncode == 0, text
    assert frames > 10
    moves = [line for line in m.lines if line.startswith("M ")]
    assert moves and all(line.split()[1] == line.split()[2] for line in moves)  # straight on
    assert float(moves[-1].split()[1]) > 20  # W: 0.2 m/s on 35 mm wheels, about 27 rpm
    assert m.lines[-1] == "S"  # stopped at the end


def test_the_camera_mount_moves_over_the_serial_line(mcu):
    from visavoid.robot.hardware import HardwareBackend

    m = mcu()
    motors = SerialMotors(m.device, FumeBotConfig())
    assert motors.point_camera(30.0, 200.0) == (30.0, 45.0)  # clipped to the mount's range
    assert m.lines[-1] == "P 30.0 45.0"
    backend = HardwareBackend({"front": object()}, motors)
    assert backend.point_camera(-12.34, -5.0) == (-12.3, -5.0)
    with pytest.raises(SerialMotorsError, match="no pan/tilt mount"):
        SerialMotors(m.device, PioneerConfig()).point_camera(0.0, 0.0)
    assert not hasattr(HardwareBackend({"front": object()}, None), "point_camera")
    refusing = mcu("refuse")
    with pytest.raises(SerialMotorsError, match="refused"):
        SerialMotors(refusing.device, FumeBotConfig()).point_camera(0.0, 0.0)


def test_a_thermal_camera_joins_the_hardware_backend():
    import numpy as np

    from visavoid.robot.hardware import CameraError, HardwareBackend, LeptonUVCCamera

    class Lepton:  # a radiometric frame source standing in for the USB board
        fps = 9.0

        def read(self):
            return LeptonUVCCamera.to_celsius(np.full((120, 160), 29315 + 1500, np.uint16))

        def close(self):
            self.closed = True

    lepton = Lepton()
    backend = HardwareBackend({"front": object()}, None, thermal=lepton)
    assert backend.thermal_fps == 9.0
    frame = backend.capture_thermal()["thermal"]
    assert frame.shape == (120, 160) and float(frame[0, 0]) == pytest.approx(35.0)
    with pytest.raises(CameraError, match="radiometry"):
        LeptonUVCCamera.to_celsius(np.zeros((120, 160, 3), np.uint8))
