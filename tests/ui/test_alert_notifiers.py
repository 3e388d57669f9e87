"""The UI's alert thresholds call the configured notifiers: a command and a webhook, once
per crossing; a failing notifier is shown, never raised."""

from __future__ import annotations

import json
import sys

import pytest
from tests.robot.test_link import TOKEN
from tests.ui.test_ui import _wait, agent  # noqa: F401

from visavoid.ui import UISession, UISettings


@pytest.mark.slow
def test_a_crossed_threshold_calls_the_notifiers_once(agent, webhook, tmp_path):  # noqa: F811
    from visavoid.robot.specs import robot_config

    url, posted = webhook
    out = tmp_path / "alert.json"
    command = [
        sys.executable,
        "-c",
        f"import sys; open({str(out)!r}, 'a').write(sys.stdin.read() + '\\n')",
    ]
    settings = UISettings(
        agent=agent[0], out=str(tmp_path / "ui"), thresholds={"truth_x_m": -100.0},
        notify_command=command, notify_webhook=url,
    )  # fmt: skip
    session = UISession(settings, robot_config("fumebot"), token=TOKEN)
    try:
        assert _wait(lambda: session.status()["alerts"], 30), "no alert"
        assert _wait(lambda: session.notified == 2, 10), session.status()
        lines = out.read_text().splitlines()
        assert len(lines) == 1 and json.loads(lines[0])["sensor"] == "truth_x_m"
        assert _wait(lambda: len(posted) == 1, 5) and posted[0]["threshold"] == -100.0
        n = session.status()["frames"]
        assert _wait(lambda: session.status()["frames"] > n + 10, 5)  # the reading stays high:
        assert len(out.read_text().splitlines()) == 1 and len(posted) == 1  # no new alert
        # a failing notifier is reported and the alert still shows
        session.settings.notify_command = [sys.executable, "-c", "raise SystemExit(3)"]
        session.settings.notify_webhook = ""
        session.settings.thresholds = {"truth_x_m": -100.0, "sim_t_s": 0.0}
        assert _wait(lambda: session.notifier_error is not None, 10)
        assert "sim_t_s" in session.notifier_error and len(session.status()["alerts"]) == 2
    finally:
        session.close()


def test_bad_notifier_settings_are_refused():
    for bad in ({"notify_command": "notify-send"}, {"notify_command": ["", "x"]},
                {"notify_webhook": "ftp://example.org"}):  # fmt: skip
        with pytest.raises(ValueError, match="notify_"):
            UISettings(**bad).check()
    UISettings(notify_command=["true"], notify_webhook="https://example.org/hook").check()
