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


class FakeClock:
    """A monotonic clock that moves only when a test (or the agent's `sleep`) moves it."""

    def __init__(self):
        self.t = 0.0

    def __call__(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.t += seconds


class FakeLink:
    """The agent end of a link in memory: commands queued by the test, everything sent kept."""

    def __init__(self):
        self.commands, self.frames, self.telemetry = [], [], []

    def command(self, kind: str, **fields) -> None:
        from visavoid.robot.link import decode, encode_command

        seq = len(self.commands)
        self.commands.append(decode(encode_command(kind, seq=seq, session="ab", **fields)))

    def recv_command(self, timeout_s: float = 0.0):
        return self.commands.pop(0) if self.commands else None

    def send_frame(self, image, **kw) -> None:
        self.frames.append(kw)

    def send_telemetry(self, readings: dict, **kw) -> None:
        self.telemetry.append((readings, kw))


class Motors:
    """Hardware that executes what it is told; `command_now` takes a command at once."""

    def __init__(self, clock=time.monotonic, stall_at: int | None = None):
        self.clock, self.stall_at = clock, stall_at
        self.starts, self.now = [], []

    def capture(self):
        import numpy as np

        return {"front": np.zeros((24, 32, 3), np.uint8)}

    def drive(self, command):
        self.starts.append(self.clock())
        if len(self.starts) == self.stall_at:  # this cycle stalls for ten 20 ms periods
            self.clock.sleep(0.2)
        return command

    def command_now(self, command):
        self.now.append((self.clock(), command))
        return command

    def readings(self):
        return {}

    def close(self):
        pass


def _stop_time_s(watchdog_s: float) -> tuple[float, float]:
    """(the last poll still moving, the first poll stopped), in seconds after the last
    command, for an agent whose watchdog is `watchdog_s`, polled every 0.05 s on a fake
    clock (off the 0.05 s grid by 0.025 s, so no poll falls on the timeout itself)."""
    clock, link = FakeClock(), FakeLink()
    agent = RobotAgent(Motors(clock), link, rate_hz=20, watchdog_s=watchdog_s, clock=clock)
    link.command("velocity", v_m_s=0.2, w_rad_s=0.0)
    assert agent.step() == Command(0.2, 0.0)
    polls = []
    for k in range(30):
        clock.t = 0.025 + 0.05 * k
        polls.append((clock.t, agent.step() == STOP))
    moving = [t for t, stopped in polls if not stopped]
    halted = [t for t, stopped in polls if stopped]
    assert max(moving) < min(halted), polls  # once stopped, it stays stopped
    return max(moving), min(halted)


def test_the_agent_stops_the_motors_once_the_watchdog_timeout_has_passed():
    moving, halted = _stop_time_s(0.5)
    assert moving == pytest.approx(0.475) and halted == pytest.approx(0.525)
    assert moving < 0.5 < halted < 0.55  # the bound the agent is held to
    # a watchdog a little too long breaks that bound (the check has teeth)
    late_moving, late_halted = _stop_time_s(0.62)
    assert late_halted > 0.6 and not late_moving < 0.5 < late_halted < 0.55
    clock, link = FakeClock(), FakeLink()
    agent = RobotAgent(Motors(clock), link, rate_hz=20, watchdog_s=0.5, clock=clock)
    assert agent.step() == STOP  # nothing commanded yet: stopped from the start
    assert link.telemetry[-1][0]["watchdog_stopped"] == 1.0 and agent.stops == 1


def _telemetry_of_frame(client, frame: int, seconds: float = 10.0):
    """The telemetry message the agent sent with cycle `frame` (None after `seconds`)."""
    deadline = time.monotonic() + seconds
    while (left := deadline - time.monotonic()) > 0:
        msg = client.recv(timeout_s=left)
        if msg is not None and msg.type == "telemetry" and msg.header["executed"]["frame"] == frame:
            return msg
    return None


@pytest.mark.slow
def test_commands_drive_the_sim_robot_and_the_watchdog_stops_it():
    """Over a real link; the watchdog's time is a fake clock, so a busy machine cannot move
    the stop (the exact timing is `test_the_agent_stops_the_motors_once_...`)."""
    address = _free_address()
    backend = SimBackend(make_world("corridor", 0), "pioneer", seed=0, start=0)
    clock = FakeClock()
    with AgentLink(address, token=TOKEN) as link, ClientLink(address, token=TOKEN) as client:
        agent = RobotAgent(backend, link, rate_hz=20, watchdog_s=0.5, encoding="png",
                           clock=clock)  # fmt: skip
        start = backend.obs.truth.pose.copy()
        # the subscription needs a moment; the motors stay stopped without commands
        for _ in range(10):
            assert agent.step() == STOP
            time.sleep(0.02)
            clock.t += 0.05
        frames = set()
        for _ in range(30):  # 1.5 s of commands at 20 Hz, on the agent's clock
            client.send_command("velocity", v_m_s=0.2, w_rad_s=0.0)
            time.sleep(0.01)
            executed = agent.step()
            while (msg := client.recv(timeout_s=0.0)) is not None:
                if msg.type == "frame":
                    frames.add(msg.header["camera"])
                    assert msg.image().shape == (96, 128, 3)
            time.sleep(0.01)
            clock.t += 0.05
        deadline = time.monotonic() + 10.0  # commands still on their way are taken first
        while link.accepted < 30 and time.monotonic() < deadline:
            executed = agent.step()
            time.sleep(0.01)
        assert link.accepted == 30
        assert executed.v_m_s == pytest.approx(0.2, abs=0.02)
        assert frames == {"left", "right"}
        moved = backend.obs.truth.pose[:2] - start[:2]
        # about 30 steps of the sim's 0.1 s control period at 0.2 m/s (less the start-up)
        assert 0.45 < float((moved**2).sum() ** 0.5) < 0.7
        # commands stop: the robot stops once the watchdog's 0.5 s have passed, not before
        t_last = agent.watchdog.last
        clock.t = t_last + 0.45
        assert agent.step() == Command(0.2, 0.0)
        clock.t = t_last + 0.55
        assert agent.step() == STOP
        tel = _telemetry_of_frame(client, agent.frame - 1)  # that step's telemetry
        assert tel.header["readings"]["watchdog_stopped"] == 1.0
        assert tel.header["executed"]["v_m_s"] == 0.0
        # a client with the wrong token moves nothing
        with ClientLink(address, token="not-the-token-123456") as intruder:
            for _ in range(10):
                intruder.send_command("velocity", v_m_s=0.3, w_rad_s=0.0)
                time.sleep(0.02)
                assert agent.step() == STOP
        assert sum(link.rejected.values()) >= 5 and link.accepted == 30
        # keys work too
        deadline = time.monotonic() + 10.0
        while link.accepted == 30 and time.monotonic() < deadline:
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
    clock, link = FakeClock(), FakeLink()
    backend = Motors(clock)
    agent = RobotAgent(backend, link, rate_hz=2, clock=clock, sleep=clock.sleep)  # 0.5 s
    agent.step()
    link.command("velocity", v_m_s=0.2, w_rad_s=0.0)
    agent._between_cycles(0.4)
    # taken at once (t = 0), not at the next cycle; then the agent waits out the cycle
    assert backend.now == [(0.0, Command(0.2, 0.0))] and clock.t == pytest.approx(0.4)
    assert agent.command == Command(0.2, 0.0) and agent.watchdog.last == 0.0
    acks = [kw["executed"] for _, kw in link.telemetry if kw["executed"]["frame"] is None]
    assert acks == [{"v_m_s": 0.2, "w_rad_s": 0.0, "frame": None}]


def test_a_late_cycle_drops_the_missed_cycles_instead_of_bursting():
    import numpy as np

    clock = FakeClock()
    backend = Motors(clock, stall_at=4)  # the fourth cycle stalls for ten periods
    agent = RobotAgent(backend, FakeLink(), rate_hz=50, clock=clock, sleep=clock.sleep)
    agent.run(seconds=0.5)  # a period of 20 ms
    gaps = np.diff(backend.starts)
    # after the stall the next cycle starts at once, then the 20 ms rhythm goes on; running
    # the ten missed cycles back to back would leave a row of ten gaps of 0
    assert gaps[3] == pytest.approx(0.2)
    assert np.delete(gaps, 3) == pytest.approx(0.02)
    # 0 to 0.06 s, then 0.26 s until 0.5 s (0.48 s or, float sums being inexact, 0.5 s)
    assert len(backend.starts) in (4 + 12, 4 + 13) and backend.starts[-1] < 0.5 + 1e-9
