"""The recipe's pilot drives a simulated FumeBot through a course over the link, from the web
UI's autopilot: the robot agent serves the gate course in its own process, the UI session
runs the pilot on the frames it streams, and the robot reaches the goal without contact.

The pilot in `gate-pilot/` is a `visavoid train-pilot` model (the command is in
`gate-pilot/README.md`), trained on development world seeds from 3000; this course is world
seed 0 of the gate from its third start, a layout it never drove. The same pilot completes
this drive in this process (checked too: without that the link would be the wrong suspect;
from the first two starts it grazes the gate's far post, in this process as over the
link)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest
from tests.robot.test_link import TOKEN, _free_address
from tests.ui.test_ui import _start_agent, _wait

pytestmark = pytest.mark.slow

PILOT = Path(__file__).parent / "gate-pilot" / "pilot"
WORLD, WORLD_SEED, START = "gate", 0, 2


@pytest.fixture
def gate_agent(tmp_path):
    address = _free_address()
    proc = _start_agent(address, tmp_path / "agent.log", world=WORLD, world_seed=WORLD_SEED,
                        start=START)  # fmt: skip
    yield address
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except Exception:
        proc.kill()


def test_the_pilot_completes_the_gate_course_in_process():
    from visavoid.fumebot.driving import KeyEpisodeSpec, drive_episode

    spec = KeyEpisodeSpec(WORLD, world_seed=WORLD_SEED, start=START, seconds=40, lag_frames=0,
                          slip_rate=0.0, driver=str(PILOT))  # fmt: skip
    drive = drive_episode(spec)
    assert drive["outcome"] == "goal" and not drive["collision"].any()


def test_the_ui_autopilot_drives_the_pilot_through_the_course_over_the_link(gate_agent, tmp_path):
    from visavoid.fumebot.operator import CourseOperator
    from visavoid.robot.fumebot_keys import fumebot_config
    from visavoid.robot.specs import robot_config
    from visavoid.sim.worlds import make_world
    from visavoid.ui import UISession, UISettings

    world = make_world(WORLD, WORLD_SEED)  # the agent's world
    judge = CourseOperator(world, fumebot_config())  # its goal test
    session = UISession(UISettings(agent=gate_agent, out=str(tmp_path)), robot_config("fumebot"),
                        token=TOKEN)  # fmt: skip
    try:
        assert _wait(lambda: "truth_x_m" in session.status()["readings"], timeout_s=30)
        r = session.status()["readings"]
        start = (r["truth_x_m"], r["truth_y_m"])
        session.set_autopilot(True, "cnn", str(PILOT))
        assert session.policy.threshold == 0  # the pilot runs as its recipe configured it
        reached = collided = False
        deadline = time.monotonic() + 90  # 15-25 simulated s at 20 fps, real time
        while time.monotonic() < deadline and not (reached or collided):
            r = session.status()["readings"]
            collided = r.get("truth_collision", 0.0) > 0
            reached = judge.done(r["truth_x_m"], r["truth_y_m"])
            time.sleep(0.02)
        x, y = r["truth_x_m"], r["truth_y_m"]
        assert not collided, f"contact at ({x:.2f}, {y:.2f})"
        assert reached, f"still at ({x:.2f}, {y:.2f}), goal {world.goal_m}"
        assert math.dist(start, (x, y)) > 1.0
        assert session.policy_info["key"] in ("W+A", "W", "W+D")  # it drove by keys
    finally:
        session.set_autopilot(False)
        session.close()
