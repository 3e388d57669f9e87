"""Serve the web UI for a robot agent: live video with a HUD, WASD driving (Shift faster,
Ctrl brake), T to record frames and keys into a key-driving dataset, V to record the video
to a new timestamped file, N to switch the autopilot (a policy picker), the telemetry panel
with alert thresholds, and connection settings saved between runs.

Example:
    visavoid robot-agent --backend sim --robot fumebot --world gate &
    visavoid ui --agent tcp://127.0.0.1:5555        # then open http://127.0.0.1:8000
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from visavoid.cli._args import opt


@dataclass
class Config:
    agent: str | None = opt(None, "the robot agent's tcp://HOST:PORT (default: the saved one)")
    host: str = opt("127.0.0.1", "address to serve the page on (127.0.0.1: this machine only)")
    port: int = opt(8000, "port of the page")
    settings: Path = opt(
        Path.home() / ".config" / "visavoid" / "ui.json", "settings file, restored and saved"
    )
    out: Path | None = opt(None, "folder for recordings and videos (default: the saved one)")
    token_file: Path | None = opt(None, "file holding the link token (or set VISAVOID_LINK_TOKEN)")
    robot: str = opt("fumebot", "the robot behind the agent", choices=["fumebot", "pioneer"])


def run(cfg: Config) -> dict:
    """Serve until Ctrl-C."""
    import uvicorn

    from visavoid.cli.robot_agent import read_token
    from visavoid.sim.robots import robot_config
    from visavoid.ui import UISession, UISettings
    from visavoid.ui.server import make_app

    if not 1 <= cfg.port <= 65535:
        raise ValueError(f"--port must be in 1..65535. Got {cfg.port}.")
    settings = UISettings.load(cfg.settings)
    if cfg.agent is not None:
        settings.agent = cfg.agent
    if cfg.out is not None:
        settings.out = str(cfg.out)
    if cfg.token_file is not None:
        settings.token_file = str(cfg.token_file)
    settings.check()
    settings.save(cfg.settings)
    token = read_token(settings.token_file or None)
    session = UISession(settings, robot_config(cfg.robot), token=token)
    print(f"visavoid ui: http://{cfg.host}:{cfg.port} (robot agent {settings.agent})")
    try:
        uvicorn.run(
            make_app(session, cfg.settings), host=cfg.host, port=cfg.port, log_level="warning"
        )
    finally:
        session.close()
    return {"frames": session.frames_received, "recorded": session.recorded_frames}
