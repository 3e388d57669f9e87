"""RemoteRobot and `visavoid evaluate --robot tcp://...` against a sim robot agent."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from tests.robot.test_link import _free_address

from visavoid.robot.interfaces import Command
from visavoid.robot.remote import RemoteRobot, RemoteRobotError
from visavoid.robot.specs import PioneerConfig


def _agent(address: str, seconds: float, env_extra=None):
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), **(env_extra or {})}
    cmd = [sys.executable, "-m", "visavoid.cli", "robot-agent", "--address", address,
           "--world", "corridor", "--seconds", str(seconds)]  # fmt: skip
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def test_no_agent_is_a_clear_error():
    robot = RemoteRobot(_free_address(), PioneerConfig(), timeout_s=0.3)
    with pytest.raises(RemoteRobotError, match="is it running"):
        robot.observe()
    robot.close()


@pytest.mark.slow
def test_remote_robot_observes_and_drives_the_sim_agent(tmp_path):
    from visavoid.cli.robot_agent import ensure_token

    address = _free_address()
    token, _, _ = ensure_token()  # the agent's default token (evaluate reads it by itself)
    proc = _agent(address, 8)
    try:
        with RemoteRobot(address, PioneerConfig(), token=token, timeout_s=5.0) as robot:
            obs = robot.observe()
            assert set(obs.images) == {"left", "right"}
            assert obs.images["left"].shape == (96, 128, 3) and obs.truth is not None
            x0 = obs.truth.pose[0]
            executed = []
            for _ in range(15):
                executed.append(robot.apply(Command(0.2, 0.0)))
                obs = robot.observe()
            assert executed[-1].v_m_s == pytest.approx(0.2, abs=0.02)
            assert obs.truth.pose[0] - x0 > 0.15 and obs.odometry.v_m_s > 0.1
            with pytest.raises(TypeError, match="takes a Command"):
                robot.apply("forward")
        # evaluate drives the same agent with a policy, through the command line
        from visavoid.cli import main

        out = tmp_path / "remote"
        args = ["evaluate", "--policies", "constant", "--robot", address, "--seconds", "1",
                "--constant.v_m_s", "0.1", "--out", str(out)]  # fmt: skip
        assert main(args) == 0
        import json

        row = json.loads((out / "results.json").read_text())["remote"]["constant"]
        assert row["steps"] == 10 and row["collided"] is False
        assert 0.03 < row["distance_m"] < 0.2 and len(row["path"]) == 10
        path = np.array(row["path"])
        assert np.all(np.diff(path[:, 0]) >= -1e-3)  # driving on along the corridor
    finally:
        proc.kill()
        proc.communicate(timeout=10)


def test_evaluate_over_the_link_checks_every_policy_before_the_robot_moves(tmp_path):
    """A bad model of the second policy stops the run before the first one drives: with no
    agent listening, the error is the model's, not the link's."""
    from visavoid.cli import evaluate
    from visavoid.errors import CheckpointError

    cfg = evaluate.Config(
        policies="constant,nnoa",
        model=tmp_path / "missing",
        robot=_free_address(),
        seconds=1.0,
        out=tmp_path / "remote",
    )
    with pytest.raises(CheckpointError, match=r"missing\.json not found"):
        evaluate.run(cfg)


class _TwoCameras:
    """A stand-in robot with the Pioneer's two cameras (no simulator)."""

    def capture(self):
        return {name: np.zeros((96, 128, 3), np.uint8) for name in ("left", "right")}

    def drive(self, command):
        return command

    def readings(self):
        return {"gyro_z_rad_s": 0.0}

    def close(self):
        pass


def test_remote_robot_is_told_when_another_client_takes_the_robot_over():
    """Issue 27: the first client's commands were rejected and it was never told."""
    import threading

    from tests.robot.test_link import TOKEN

    from visavoid.robot.agent import RobotAgent
    from visavoid.robot.link import AgentLink, ClientLink

    address = _free_address()
    done = threading.Event()
    with AgentLink(address, token=TOKEN) as link:
        agent = RobotAgent(_TwoCameras(), link, rate_hz=20)
        thread = threading.Thread(target=agent.run, kwargs={"stop": done.is_set}, daemon=True)
        thread.start()
        try:
            with RemoteRobot(address, PioneerConfig(), token=TOKEN, timeout_s=5.0) as robot:
                robot.observe()
                for _ in range(3):
                    assert robot.apply(Command(0.1, 0.0)) == Command(0.1, 0.0)
                with ClientLink(address, token=TOKEN) as other:
                    other.send_command("velocity", v_m_s=0.0, w_rad_s=0.3)  # takes over
                    match = rf"another client took over the robot \(session {other.session}\)"
                    with pytest.raises(RemoteRobotError, match=match):
                        for _ in range(40):
                            robot.apply(Command(0.1, 0.0))
                            robot.observe()
                    assert link.session == other.session  # the other client drives
        finally:
            done.set()
            thread.join(5)
