"""A pilot configured once (`visavoid configure`) runs as configured, with no options, from
the web UI's autopilot and over the robot link (`evaluate --robot tcp://...`)."""

from __future__ import annotations

import json

import pytest
from tests.fumebot.pilots import GUARDED_FLAGS, ray_pilot
from tests.robot.test_link import TOKEN
from tests.ui.test_ui import _wait, agent  # noqa: F401 - the agent fixture

from visavoid.cli import main

pytestmark = pytest.mark.slow

GUARDED = GUARDED_FLAGS


@pytest.fixture
def pilot(tmp_path):
    """A tiny CNN with a ray range head, configured with the guards of the notes' pilot."""
    path = ray_pilot(tmp_path / "pilot")
    assert main(["configure", str(path), *GUARDED]) == 0
    return path


def test_the_ui_autopilot_runs_the_configured_pilot(agent, pilot, tmp_path):  # noqa: F811
    from visavoid.policies import policy_config
    from visavoid.robot.specs import robot_config
    from visavoid.ui import UISession, UISettings

    address, _ = agent
    session = UISession(
        UISettings(agent=address, out=str(tmp_path)), robot_config("fumebot"), token=TOKEN
    )
    try:
        assert _wait(lambda: session.status()["frames"] > 0, timeout_s=30)
        session.set_autopilot(True, "cnn", str(pilot))
        assert session.policy.config == policy_config("cnn", pilot)
        assert session.policy.config.guard.brake_s == 0.25 and session.policy.threshold == 0
        assert [g.name for g in session.policy.guards.guards] == ["veto", "sweep", "brake"]
        # it drives: each frame the policy acts, its ray memory and the sweep check report
        assert _wait(lambda: "contact_s" in session.policy_info, timeout_s=30)
        assert session.policy_info["mode"] in ("drive", "guard", "brake")
        assert isinstance(session.policy_info["guards"], list)  # which guards changed the key
    finally:
        session.close()


def test_evaluate_drives_it_over_the_link(agent, pilot, tmp_path, monkeypatch):  # noqa: F811
    from visavoid.robot.remote import RemoteRobot
    from visavoid.robot.specs import robot_config

    address, _ = agent
    out = tmp_path / "remote"
    monkeypatch.setenv("VISAVOID_LINK_TOKEN", TOKEN)  # the agent's token
    with RemoteRobot(address, robot_config("fumebot"), token=TOKEN, timeout_s=30.0) as robot:
        robot.observe()  # the agent process is up and serving (it starts slowly under load)
    args = ["evaluate", "--policies", str(pilot), "--robot", address, "--remote-robot",
            "fumebot", "--seconds", "1", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    row = json.loads((out / "results.json").read_text())["remote"]["pilot"]
    assert row["policy"] == "cnn" and row["steps"] == 10
    assert row["config"]["guard"]["brake_s"] == 0.25 and row["config"]["memory"]["hold_s"] == 5
