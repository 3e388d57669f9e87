"""Serve the web UI for a robot agent: live video with a HUD, WASD driving (Shift faster,
Ctrl brake), T to record frames and keys into a key-driving dataset, V to record the video
to a new timestamped file, N to switch the autopilot (a policy picker), the telemetry panel
with alert thresholds, and connection settings saved between runs.

Example:
    visavoid robot-agent --backend sim --robot fumebot --world gate &
    visavoid ui --agent tcp://127.0.0.1:5555   # then open the URL it prints (with ?token=)

Each start makes a new secret and prints the page's URL with it
(`http://127.0.0.1:8000/?token=...`); the page keeps it as a cookie. Only loopback Host
names are answered unless `--allowed-host` (or `allowed_hosts` in the settings file) names
more; to use the UI from another machine, prefer an SSH tunnel
(`ssh -L 8000:127.0.0.1:8000 robot-laptop`) to `--host 0.0.0.0`.
"""

from __future__ import annotations

import secrets
from dataclasses import dataclass
from pathlib import Path

from visavoid.cli._args import opt
from visavoid.errors import ConfigError


@dataclass
class Config:
    agent: str | None = opt(None, "the robot agent's tcp://HOST:PORT (default: the saved one)")
    host: str = opt("127.0.0.1", "address to serve the page on (127.0.0.1: this machine only)")
    port: int = opt(8000, "port of the page")
    settings: Path = opt(
        Path.home() / ".config" / "visavoid" / "ui.json", "settings file, restored and saved"
    )
    out: Path | None = opt(
        None,
        "data folder for recordings and videos (default: the saved one); the page cannot "
        "send them anywhere else",
    )
    token_file: Path | None = opt(None, "file holding the link token (or set VISAVOID_LINK_TOKEN)")
    robot: str = opt("fumebot", "the robot behind the agent", choices=["fumebot", "pioneer"])
    allowed_host: str | None = opt(
        None,
        "host names the page answers to besides 127.0.0.1, localhost and [::1], comma-"
        "separated (e.g. robot-laptop.local); for this run only (`allowed_hosts` in the "
        "settings file keeps them)",
    )


def page_url(host: str, port: int, token: str) -> str:
    """The URL to open (an address that serves every interface is shown as 127.0.0.1).

    >>> page_url("0.0.0.0", 8000, "abc")
    'http://127.0.0.1:8000/?token=abc'
    >>> page_url("::1", 8080, "abc")
    'http://[::1]:8080/?token=abc'
    """
    shown = {"0.0.0.0": "127.0.0.1", "::": "[::1]", "": "127.0.0.1"}.get(host, host)
    if ":" in shown and not shown.startswith("["):
        shown = f"[{shown}]"
    return f"http://{shown}:{port}/?token={token}"


def run(cfg: Config) -> dict:
    """Serve until Ctrl-C."""
    import uvicorn

    from visavoid.cli.robot_agent import read_token
    from visavoid.robot.specs import robot_config
    from visavoid.ui import UISession, UISettings
    from visavoid.ui.server import make_app

    if not 1 <= cfg.port <= 65535:
        raise ConfigError(f"--port must be in 1..65535. Got {cfg.port}.")
    settings = UISettings.load(cfg.settings)
    if cfg.agent is not None:
        settings.agent = cfg.agent
    if cfg.out is not None:
        settings.out = str(cfg.out)
    if cfg.token_file is not None:
        settings.token_file = str(cfg.token_file)
    settings.check()
    hosts = [h.strip() for h in (cfg.allowed_host or "").split(",") if h.strip()]
    UISettings.from_dict({"allowed_hosts": hosts})  # the same check as in the file
    settings.save(cfg.settings)
    token = read_token(settings.token_file or None)
    session = UISession(settings, robot_config(cfg.robot), token=token)
    try:
        secret = secrets.token_urlsafe(32)
        app = make_app(session, cfg.settings, token=secret, allowed_hosts=hosts)
        print(f"visavoid ui: open {page_url(cfg.host, cfg.port, secret)} "
              f"(robot agent {settings.agent})", flush=True)  # fmt: skip
        served = sorted({"127.0.0.1", "localhost", "[::1]", *hosts, *settings.allowed_hosts})
        if cfg.host not in ("127.0.0.1", "localhost", "::1"):
            print(f"visavoid ui: serving {cfg.host}, answering only Host names {served}; "
                  "anyone who reaches the port still needs the token", flush=True)  # fmt: skip
        uvicorn.run(app, host=cfg.host, port=cfg.port, log_level="warning")
    finally:
        session.close()
    return {"frames": session.frames_received, "recorded": session.recorded_frames}
