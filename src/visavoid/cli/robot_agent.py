"""Run the robot agent: serve camera frames and telemetry over the link and drive the motors
with the commands received; the motors stop when no valid command comes for 0.5 s.

Backends: `sim` (a simulated pioneer or fumebot in a visavoid world, paced in real time, so
the whole path runs on one machine) and `hardware` (an OpenCV or Picamera2 camera and the
serial motor controller, eq. A1 with the wheel-speed limit). The token comes from
`--token-file` or the `VISAVOID_LINK_TOKEN` environment variable (never from the command
line, where other users could read it); CurveZMQ keys from `visavoid keys`.

Example:
    visavoid robot-agent --world office --robot pioneer
    VISAVOID_LINK_TOKEN=... visavoid robot-agent --address tcp://0.0.0.0:5555
    visavoid robot-agent --address tcp://0.0.0.0:5555 --server-key keys/server.key_secret \
        --client-keys keys/allowed
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

from visavoid.cli._args import opt
from visavoid.sim.worlds import world_names

TOKEN_ENV = "VISAVOID_LINK_TOKEN"


@dataclass
class Config:
    address: str = opt("tcp://127.0.0.1:5555", "address to bind (the command port is PORT + 1)")
    backend: str = opt("sim", "the robot's hardware", choices=["sim", "hardware"])
    camera: str = opt("0", "hardware: OpenCV camera index, device or video file; 'picamera2'")
    camera_name: str = opt("front", "hardware: the camera's name on the link")
    width: int = opt(320, "hardware: frame width, px")
    height: int = opt(240, "hardware: frame height, px")
    grayscale: bool = opt(False, "hardware: grey frames")
    serial: str = opt("", "hardware: the motor controller's serial device (none: no motors)")
    thermal: str = opt("", "hardware: a Lepton UVC thermal camera's index or device (none: no)")
    baud: int = opt(115200, "hardware: serial line speed")
    world: str = opt("office", "sim: world", choices=world_names)
    world_seed: int = opt(0, "sim: world seed")
    robot: str = opt("pioneer", "sim: ground robot", choices=["pioneer", "fumebot"])
    start: int = opt(0, "sim: index of the world's start pose")
    sources: str = opt(
        "", "sim: sensor sources 'SENSOR:X,Y,PEAK[,RADIUS];...', e.g. 'temperature_c:2,1,30'"
    )
    rate_hz: float = opt(0.0, "cycles (frames per camera) per second; 0: the robot's control rate")
    alerts: str = opt("", "alert rules checked on the robot, 'SENSOR>VALUE;SENSOR<VALUE'")
    notify_command: str = opt(
        "", "on an alert run this command (split as a shell would, no shell), alert JSON on stdin"
    )
    notify_webhook: str = opt("", "on an alert POST it as JSON to this http(s) URL")
    watchdog_s: float = opt(0.5, "stop the motors when no valid command came for this long, s")
    encoding: str = opt("jpeg", "frame encoding", choices=["jpeg", "png"])
    token_file: Path | None = opt(None, f"file holding the shared token (or set {TOKEN_ENV})")
    server_key: Path | None = opt(None, "CurveZMQ: the robot's secret key file")
    client_keys: Path | None = opt(None, "CurveZMQ: folder of the allowed clients' public keys")
    seconds: float = opt(0.0, "run this long, s; 0: until Ctrl-C")


def read_token(token_file) -> str | None:
    """The link token from a file or the environment (None when neither gives one)."""
    if token_file is not None:
        path = Path(token_file)
        if not path.is_file():
            raise FileNotFoundError(f"--token-file {path} not found.")
        token = path.read_text().strip()
        if not token:
            raise ValueError(f"--token-file {path} is empty; put the shared token in it.")
        return token
    return os.environ.get(TOKEN_ENV) or None


def parse_sources(text: str) -> list:
    """`SensorSource`s of 'SENSOR:X,Y,PEAK[,RADIUS];...'.

    >>> [(s.sensor, s.peak) for s in parse_sources("temperature_c:2,1,30; eco2_ppm:0,0,900,2")]
    [('temperature_c', 30.0), ('eco2_ppm', 900.0)]
    """
    from visavoid.robot.telemetry import SensorSource

    out = []
    for item in filter(None, (part.strip() for part in text.split(";"))):
        sensor, _, numbers = item.partition(":")
        try:
            values = [float(v) for v in numbers.split(",")]
        except ValueError:
            values = []
        if len(values) not in (3, 4):
            raise ValueError(
                f"--sources item {item!r} must be SENSOR:X,Y,PEAK[,RADIUS], e.g. "
                "temperature_c:2,1,30."
            )
        out.append(SensorSource(sensor.strip(), *values))
    return out


def parse_alerts(text: str) -> list:
    """`AlertRule`s of 'SENSOR>VALUE;SENSOR<VALUE;...'.

    >>> [(r.sensor, r.above, r.below) for r in parse_alerts("eco2_ppm>1500; temperature_c<5")]
    [('eco2_ppm', 1500.0, None), ('temperature_c', None, 5.0)]
    """
    from visavoid.robot.telemetry import AlertRule

    rules = []
    for item in filter(None, (part.strip() for part in text.split(";"))):
        op = ">" if ">" in item else "<" if "<" in item else None
        sensor, _, value = item.partition(op or " ")
        try:
            level = float(value)
        except ValueError:
            op = None
        if op is None:
            raise ValueError(
                f"--alerts item {item!r} must be SENSOR>VALUE or SENSOR<VALUE, e.g. eco2_ppm>1500."
            )
        rules.append(AlertRule(sensor.strip(), above=level) if op == ">" else
                     AlertRule(sensor.strip(), below=level))  # fmt: skip
    return rules


def _monitor(cfg: Config):
    import shlex

    from visavoid.robot.telemetry import AlertMonitor, CommandNotifier, WebhookNotifier

    rules = parse_alerts(cfg.alerts)
    notifiers = []
    if cfg.notify_command:
        notifiers.append(CommandNotifier(shlex.split(cfg.notify_command)))
    if cfg.notify_webhook:
        notifiers.append(WebhookNotifier(cfg.notify_webhook))
    if notifiers and not rules:
        raise ValueError("--notify-command and --notify-webhook need --alerts rules to act on.")
    return AlertMonitor(rules, notifiers) if rules else None


def run(cfg: Config) -> dict:
    """Serve until `seconds` pass (or Ctrl-C); return the agent's counts."""
    from visavoid.robot.agent import RobotAgent, SimBackend
    from visavoid.robot.link import AgentLink
    from visavoid.sim.robots import robot_config
    from visavoid.sim.worlds import make_world

    if cfg.seconds < 0 or cfg.rate_hz < 0 or not cfg.watchdog_s > 0:
        raise ValueError("--seconds and --rate-hz must be >= 0 and --watchdog-s above 0.")
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    token = read_token(cfg.token_file)
    monitor = _monitor(cfg)
    config = robot_config(cfg.robot)
    rate = cfg.rate_hz or 1.0 / config.control_period_s
    if cfg.backend == "sim":
        backend = SimBackend(make_world(cfg.world, cfg.world_seed), config, start=cfg.start,
                             sources=parse_sources(cfg.sources))  # fmt: skip
    else:
        backend = _hardware(cfg, config)
    try:
        with AgentLink(
            cfg.address, token=token, server_key=cfg.server_key, client_keys=cfg.client_keys
        ) as link:
            agent = RobotAgent(backend, link, rate_hz=rate, watchdog_s=cfg.watchdog_s,
                               encoding=cfg.encoding, monitor=monitor)  # fmt: skip
            auth = "token" if token else ("CurveZMQ" if cfg.server_key else "none (loopback)")
            where = (f"in {cfg.world} (seed {cfg.world_seed})" if cfg.backend == "sim"
                     else f"camera {cfg.camera}, motors {cfg.serial or 'none'}")  # fmt: skip
            print(f"robot-agent: {cfg.robot} {where} on {cfg.address}, {rate:g} Hz, "
                  f"authentication {auth}", flush=True)  # fmt: skip
            agent.run(seconds=cfg.seconds or None)
            counts = {
                "frames": agent.frame,
                "accepted": link.accepted,
                "rejected": sum(link.rejected.values()),
                "watchdog_stopped_cycles": agent.stops,
            }
    finally:
        backend.close()
    print("robot-agent: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    return counts


def _hardware(cfg: Config, config):
    from visavoid.robot.hardware import (
        HardwareBackend,
        LeptonUVCCamera,
        OpenCVCamera,
        Picamera2Camera,
    )
    from visavoid.robot.serial_motors import SerialMotors

    size = {"width": cfg.width, "height": cfg.height, "grayscale": cfg.grayscale}
    if cfg.camera == "picamera2":
        camera = Picamera2Camera(**size)
    else:
        camera = OpenCVCamera(int(cfg.camera) if cfg.camera.isdigit() else cfg.camera, **size)
    motors = thermal = None
    try:
        if cfg.serial:
            motors = SerialMotors(cfg.serial, config, baud=cfg.baud)
        if cfg.thermal:
            thermal = LeptonUVCCamera(int(cfg.thermal) if cfg.thermal.isdigit() else cfg.thermal)
    except BaseException:
        camera.close()
        if motors is not None:
            motors.close()
        raise
    return HardwareBackend({cfg.camera_name: camera}, motors, thermal=thermal)
