"""`visavoid robot-agent` authenticates by default (issue 27): a token made on the first
start, kept in the config folder (never the real one: see conftest.py), read by clients;
`--insecure-no-auth` only on loopback; a bounded watchdog."""

from __future__ import annotations

import math
import os
import stat
import threading
import time
from pathlib import Path

import pytest
from tests.robot.test_link import _free_address

from visavoid.cli import main, robot_agent
from visavoid.robot.link import ClientLink, LinkError


def _run_while(cfg, client_action) -> dict:
    """Run the agent in a thread while `client_action()` is called in this one."""
    out = {}
    thread = threading.Thread(target=lambda: out.update(robot_agent.run(cfg)), daemon=True)
    thread.start()
    while thread.is_alive():
        client_action()
        time.sleep(0.02)
    thread.join()
    return out


def test_the_agent_makes_a_token_on_first_start_and_obeys_no_unsigned_command(capsys, monkeypatch):
    path = robot_agent.default_token_path()
    assert path == Path(os.environ["XDG_CONFIG_HOME"]) / "visavoid" / "link-token"
    assert not path.exists()
    address = _free_address()
    cfg = robot_agent.Config(address=address, world="corridor", seconds=1.5)
    with ClientLink(address) as stranger:  # no token: as a second program on the machine
        counts = _run_while(cfg, lambda: stranger.send_command("velocity", v_m_s=0.2, w_rad_s=0.0))
    assert counts["accepted"] == 0 and counts["rejected"] > 5
    token = path.read_text().strip()
    assert len(token) == 32 and int(token, 16) >= 0
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert stat.S_IMODE(path.parent.stat().st_mode) == 0o700
    text = capsys.readouterr().out
    assert "authentication token" in text and str(path) in text
    assert "VISAVOID_LINK_TOKEN" in text and "does not encrypt" in text
    # clients find it by themselves; the environment comes first
    assert robot_agent.read_token(None) == token
    with monkeypatch.context() as env:
        env.setenv("VISAVOID_LINK_TOKEN", "from-the-environment-0000")
        assert robot_agent.read_token(None) == "from-the-environment-0000"
    # a later start reuses it, and a client holding it drives
    address = _free_address()
    cfg = robot_agent.Config(address=address, world="corridor", seconds=1.5)
    with ClientLink(address, token=token) as client:
        counts = _run_while(cfg, lambda: client.send_command("velocity", v_m_s=0.2, w_rad_s=0.0))
    assert counts["accepted"] > 5
    assert path.read_text().strip() == token
    assert "read from" in capsys.readouterr().out


def test_insecure_no_auth_keeps_the_old_behaviour_on_loopback_only(capsys, monkeypatch):
    address = _free_address()
    cfg = robot_agent.Config(address=address, world="corridor", seconds=1.0, insecure_no_auth=True)
    with ClientLink(address) as client:
        counts = _run_while(cfg, lambda: client.send_command("velocity", v_m_s=0.2, w_rad_s=0.0))
    assert counts["accepted"] > 5
    assert "WARNING: authentication is off" in capsys.readouterr().out
    assert not robot_agent.default_token_path().exists()
    public = robot_agent.Config(address=address.replace("127.0.0.1", "0.0.0.0"), seconds=0.1,
                                insecure_no_auth=True)  # fmt: skip
    with pytest.raises(LinkError, match=r"Refusing to bind 0\.0\.0\.0"):
        robot_agent.run(public)
    monkeypatch.setenv("VISAVOID_LINK_TOKEN", "from-the-environment-0000")
    with pytest.raises(ValueError, match="drop one of them"):
        robot_agent.run(robot_agent.Config(address=address, insecure_no_auth=True))


@pytest.mark.parametrize("bad", [1e9, math.inf, math.nan, 0.0, -1.0, 5.01])
def test_the_watchdog_timeout_must_be_finite_and_at_most_5_s(bad, capsys):
    """`--watchdog-s 1e9` was accepted: no watchdog at all."""
    cfg = robot_agent.Config(address=_free_address(), world="corridor", seconds=0.2,
                             watchdog_s=bad)  # fmt: skip
    with pytest.raises(ValueError, match=r"--watchdog-s must be in \(0, 5\] s"):
        robot_agent.run(cfg)
    args = ["robot-agent", "--address", _free_address(), "--world", "corridor", "--seconds",
            "0.2", "--watchdog-s", str(bad)]  # fmt: skip
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--watchdog-s must be in (0, 5] s" in err


def test_a_token_file_is_never_overwritten(tmp_path):
    path = tmp_path / "conf" / "link-token"
    token, where, made = robot_agent.ensure_token(path)
    assert made and where == path and path.read_text() == token + "\n"
    again, _, made = robot_agent.ensure_token(path)
    assert again == token and not made
    path.write_text("my-own-token-0123456789\n")
    assert robot_agent.ensure_token(path)[0] == "my-own-token-0123456789"
    path.write_text("")
    with pytest.raises(ValueError, match="is empty"):
        robot_agent.ensure_token(path)
