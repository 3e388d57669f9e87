"""The robot agent: commands drive the simulated robot, the watchdog stops it, bad commands
are never obeyed."""

from __future__ import annotations

import time

import pytest
from tests.robot.test_link import TOKEN, _free_address

from visavoid.robot.agent import STOP, RobotAgent, SimBackend, Watchdog, keys_command
from visavoid.robot.interfaces import Command
from visavoid.robot.link import AgentLink, ClientLink
from visavoid.sim.worlds import make_world


def test_watchdog_expires_after_its_timeout():
    now = [0.0]
    dog = Watchdog(0.5, clock=lambda: now[0])
    assert dog.expired  # nothing fed yet
    dog.feed()
    now[0] = 0.49
    assert not dog.expired
    now[0] = 0.51
    assert dog.expired
    with pytest.raises(ValueError, match="above 0 s"):
        Watchdog(0.0)


def test_keys_follow_fumebot_motions():
    assert keys_command("") == STOP and keys_command("AD") == STOP
    w, wa, s = keys_command("W"), keys_command("WA"), keys_command("S")
    assert w.v_m_s > 0 and w.w_rad_s == 0 and s.v_m_s < 0
    assert wa.v_m_s == w.v_m_s and wa.w_rad_s > 0 and keys_command("WD").w_rad_s < 0


def _telemetry(client, seconds=0.5):
    last = None
    while (msg := client.recv(timeout_s=seconds)) is not None:
        if msg.type == "telemetry":
            last = msg
        seconds = 0.0
    return last


@pytest.mark.slow
def test_commands_drive_the_sim_robot_and_the_watchdog_stops_it():
    address = _free_address()
    backend = SimBackend(make_world("corridor", 0), "pioneer", seed=0, start=0)
    with AgentLink(address, token=TOKEN) as link, ClientLink(address, token=TOKEN) as client:
        agent = RobotAgent(backend, link, rate_hz=20, watchdog_s=0.5, encoding="png")
        start = backend.obs.truth.pose.copy()
        # the subscription needs a moment; the motors stay stopped without commands
        for _ in range(10):
            assert agent.step() == STOP
            time.sleep(0.02)
        frames = set()
        t_last = time.monotonic()
        for _ in range(30):  # 1.5 s of commands at 20 Hz
            client.send_command("velocity", v_m_s=0.2, w_rad_s=0.0)
            t_last = time.monotonic()
            time.sleep(0.01)
            executed = agent.step()
            while (msg := client.recv(timeout_s=0.0)) is not None:
                if msg.type == "frame":
                    frames.add(msg.header["camera"])
                    assert msg.image().shape == (96, 128, 3)
            time.sleep(0.04)
        assert executed.v_m_s == pytest.approx(0.2, abs=0.02)
        assert frames == {"left", "right"}
        moved = backend.obs.truth.pose[:2] - start[:2]
        # 30 steps of the sim's 0.1 s control period at 0.2 m/s (less the start-up)
        assert 0.45 < float((moved**2).sum() ** 0.5) < 0.62
        # commands stop: the robot must stop once the watchdog's 0.5 s have passed, not before.
        # Each poll is timed when it starts, where the agent checks the watchdog, so a slow
        # step on a busy machine does not move the figure.
        polls = []  # (seconds since the last command, stopped?)
        while time.monotonic() - t_last < 1.0:
            t = time.monotonic() - t_last
            polls.append((t, agent.step() == STOP))
            time.sleep(0.05)
        moving = [t for t, stopped in polls if not stopped]
        halted = [t for t, stopped in polls if stopped]
        assert halted and moving, polls
        assert max(moving) < min(halted), polls  # once stopped, it stays stopped
        assert min(halted) >= 0.45 and max(moving) < 0.56, polls
        tel = _telemetry(client)
        assert tel.header["readings"]["watchdog_stopped"] == 1.0
        assert tel.header["executed"]["v_m_s"] == 0.0
        # a client with the wrong token moves nothing
        with ClientLink(address, token="not-the-token-123456") as intruder:
            for _ in range(10):
                intruder.send_command("velocity", v_m_s=0.3, w_rad_s=0.0)
                time.sleep(0.02)
                assert agent.step() == STOP
        assert sum(link.rejected.values()) >= 5
        # keys work too
        for _ in range(5):
            client.send_command("keys", keys="WA")
            time.sleep(0.02)
            executed = agent.step()
        assert executed.v_m_s > 0 and executed.w_rad_s > 0
    backend.close()


def test_sim_backend_refuses_the_aerial_robot():
    with pytest.raises(ValueError, match="ground robot"):
        SimBackend(make_world("trees", 0), "aerial")


def test_manoeuvres_are_not_obeyed_by_a_ground_robot():
    from visavoid.robot.agent import command_of
    from visavoid.robot.link import decode, encode_command

    msg = decode(encode_command("manoeuvre", seq=0, session="ab", manoeuvre="up"))
    with pytest.raises(ValueError, match="cannot fly manoeuvre 'up'"):
        command_of(msg)
    vel = decode(encode_command("velocity", seq=0, session="ab", v_m_s=0.1, w_rad_s=0.2))
    assert command_of(vel) == Command(0.1, 0.2)


@pytest.mark.slow
def test_robot_agent_command_serves_a_sim_robot_to_a_remote_client(tmp_path):
    import os
    import subprocess
    import sys

    address = _free_address()
    token_file = tmp_path / "token"
    token_file.write_text(TOKEN + "\n")
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    cmd = [sys.executable, "-m", "visavoid.cli", "robot-agent", "--address", address,
           "--world", "corridor", "--seconds", "6", "--token-file", str(token_file)]  # fmt: skip
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        with ClientLink(address, token=TOKEN) as client:
            cameras, xs, executed = set(), [], []
            started = time.monotonic()  # the agent takes a few seconds to build its world
            while client.recv(timeout_s=0.5) is None:
                assert time.monotonic() - started < 60, "the agent sent nothing for 60 s"
            t0 = time.monotonic()
            while time.monotonic() - t0 < 3.0:
                client.send_command("velocity", v_m_s=0.2, w_rad_s=0.0)
                while (msg := client.recv(timeout_s=0.05)) is not None:
                    if msg.type == "frame":
                        cameras.add(msg.header["camera"])
                    elif msg.type == "telemetry" and msg.header["executed"]["frame"] is not None:
                        xs.append(msg.header["readings"]["truth_x_m"])
                        executed.append(msg.header["executed"]["v_m_s"])
        out, _ = proc.communicate(timeout=30)
    finally:
        proc.kill()
    text = out.decode()
    assert proc.returncode == 0, text
    assert cameras == {"left", "right"} and len(xs) > 10
    assert xs[-1] - xs[0] > 0.2 and max(executed) == pytest.approx(0.2, abs=0.02)
    assert "authentication token" in text and "accepted" in text


def test_the_agent_runs_without_mujoco_torch_or_the_training_stack():
    import subprocess
    import sys

    code = """
import sys
for name in ("mujoco", "torch", "h5py", "sklearn", "matplotlib", "gymnasium", "scipy"):
    sys.modules[name] = None  # importing any of them now fails
import numpy as np
from visavoid.robot.agent import RobotAgent, keys_command
from visavoid.robot.interfaces import Command
from visavoid.robot.link import AgentLink, free_address

class Camera:  # a stand-in for the robot's hardware
    def capture(self):
        return {"front": np.zeros((24, 32, 3), np.uint8)}
    def drive(self, command):
        return command
    def readings(self):
        return {"battery_v": 7.4}
    def close(self):
        pass

with AgentLink(free_address()) as link:
    agent = RobotAgent(Camera(), link)
    assert agent.step() == Command(0.0, 0.0)  # no command yet: stopped
assert keys_command("W").v_m_s > 0
print("agent ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "agent ok" in out.stdout


def test_a_command_between_cycles_reaches_real_motors_at_once():
    import numpy as np

    class Motors:  # hardware that takes a command at once
        def __init__(self):
            self.now = []

        def capture(self):
            return {"front": np.zeros((24, 32, 3), np.uint8)}

        def drive(self, command):
            return command

        def command_now(self, command):
            self.now.append((time.monotonic(), command))
            return command

        def readings(self):
            return {}

        def close(self):
            pass

    address = _free_address()
    backend = Motors()
    with AgentLink(address, token=TOKEN) as link, ClientLink(address, token=TOKEN) as client:
        agent = RobotAgent(backend, link, rate_hz=2)  # cycles 0.5 s apart
        agent.step()
        time.sleep(0.3)  # let the client connect
        sent = time.monotonic()
        client.send_command("velocity", v_m_s=0.2, w_rad_s=0.0)
        agent._between_cycles(time.monotonic() + 0.4)
        assert backend.now and backend.now[0][1] == Command(0.2, 0.0)
        assert backend.now[0][0] - sent < 0.1  # not at the next cycle, 0.4 s later
        assert agent.command == Command(0.2, 0.0)
        acks = []
        while (msg := client.recv(timeout_s=0.2)) is not None:
            if msg.type == "telemetry" and msg.header["executed"]["frame"] is None:
                acks.append(msg.header["executed"]["v_m_s"])
        assert acks == [0.2]


def test_a_late_cycle_drops_the_missed_cycles_instead_of_bursting():
    import numpy as np

    class Slow:  # hardware whose fourth cycle stalls for ten periods
        def __init__(self):
            self.starts = []

        def capture(self):
            return {"front": np.zeros((24, 32, 3), np.uint8)}

        def drive(self, command):
            self.starts.append(time.monotonic())
            if len(self.starts) == 4:
                time.sleep(0.2)
            return command

        def readings(self):
            return {}

        def close(self):
            pass

    backend = Slow()
    with AgentLink(_free_address(), token=TOKEN) as link:
        RobotAgent(backend, link, rate_hz=50).run(seconds=0.5)  # a period of 20 ms
    gaps = np.diff(backend.starts)
    # after the stall one cycle starts at once, then the 20 ms rhythm goes on; running the
    # ten missed cycles back to back would leave a row of ten gaps near zero (a busy machine
    # may make a cycle or two late on its own)
    assert np.sum(gaps < 0.005) <= 3, np.round(gaps, 3).tolist()
    assert 0.19 < gaps[3] < 0.3
    assert len(backend.starts) < 0.5 * 50 - 5
