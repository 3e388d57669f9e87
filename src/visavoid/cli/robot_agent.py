"""Run the robot agent: serve camera frames and telemetry over the link and drive the motors
with the commands received; the motors stop when no valid command comes for 0.5 s.

Backends: `sim` (a simulated pioneer or fumebot in a visavoid world, paced in real time, so
the whole path runs on one machine) and `hardware` (an OpenCV or Picamera2 camera and the
serial motor controller, eq. A1 with the wheel-speed limit).

Authentication is on by default. The token comes from `--token-file` or the
`VISAVOID_LINK_TOKEN` environment variable (never from the command line, where other users
could read it); with neither, and no CurveZMQ keys (`visavoid keys`), the agent makes a
random token on its first start and keeps it in `$XDG_CONFIG_HOME/visavoid/link-token`
(`~/.config/visavoid/link-token`; readable by its owner only, reused, never overwritten),
where clients of the same user on this machine (`visavoid ui`, `visavoid evaluate
--robot`) find it by themselves. The token signs commands, frames and telemetry but does not
encrypt them: anyone who reaches the ports can watch. CurveZMQ keys encrypt everything.
`--insecure-no-auth` turns authentication off (127.0.0.1 only): any program on this machine
may then drive the robot.

Example:
    visavoid robot-agent --world office --robot pioneer
    visavoid robot-agent --world office --insecure-no-auth
    VISAVOID_LINK_TOKEN=... visavoid robot-agent --address tcp://0.0.0.0:5555
    visavoid robot-agent --address tcp://0.0.0.0:5555 --server-key keys/server.key_secret \
        --client-keys keys/allowed
"""

from __future__ import annotations

import logging
import math
import os
import secrets
from dataclasses import dataclass
from pathlib import Path

from visavoid.cli._args import opt, world_seed_opt
from visavoid.errors import ConfigError, InputNotFoundError

TOKEN_ENV = "VISAVOID_LINK_TOKEN"
#: the largest watchdog timeout the agent takes, s (longer is no watchdog at all)
MAX_WATCHDOG_S = 5.0


def _world_names() -> list[str]:
    """The worlds of the sim backend (the simulator is imported only when they are listed)."""
    from visavoid.sim.worlds import world_names

    return world_names()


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
    world: str = opt("office", "sim: world", choices=_world_names)
    world_seed: int = world_seed_opt("sim backend")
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
    token_file: Path | None = opt(
        None,
        f"file holding the shared token (or set {TOKEN_ENV}; neither: a token made on first "
        "start, in $XDG_CONFIG_HOME/visavoid/link-token)",
    )
    server_key: Path | None = opt(None, "CurveZMQ: the robot's secret key file")
    client_keys: Path | None = opt(None, "CurveZMQ: folder of the allowed clients' public keys")
    seconds: float = opt(0.0, "run this long, s; 0: until Ctrl-C")
    insecure_no_auth: bool = opt(
        False, "no authentication (127.0.0.1 only): any program on this machine may drive"
    )


def default_token_path() -> Path:
    """Where the agent keeps the token it made: `$XDG_CONFIG_HOME/visavoid/link-token`,
    or `~/.config/visavoid/link-token` when XDG_CONFIG_HOME is unset (or not absolute)."""
    base = os.environ.get("XDG_CONFIG_HOME", "")
    root = Path(base) if base and Path(base).is_absolute() else Path.home() / ".config"
    return root / "visavoid" / "link-token"


def _read_token_file(path: Path, what: str) -> str:
    token = path.read_text().strip()
    if not token:
        raise ConfigError(f"{what} {path} is empty; put the shared token in it.")
    return token


def ensure_token(path=None) -> tuple[str, Path, bool]:
    """The token in `path` (default: `default_token_path()`), made when there is none yet.

    A new token is 32 random hex digits, in a file readable by its owner only (mode 0600)
    in a folder of mode 0700; an existing file is read, never overwritten.

    Returns:
        (token, path, whether it was made now).
    """
    path = Path(path) if path is not None else default_token_path()
    if path.exists():
        return _read_token_file(path, "The token file"), path, False
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    path.parent.chmod(0o700)
    token = secrets.token_hex(16)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:  # another agent made it just now: use that one
        return _read_token_file(path, "The token file"), path, False
    with os.fdopen(fd, "w") as f:
        f.write(token + "\n")
    return token, path, True


def read_token(token_file=None) -> str | None:
    """The link token for a client: from `token_file`, else the `VISAVOID_LINK_TOKEN`
    environment variable, else the agent's default token file when it exists
    (`default_token_path()`); None when none gives one."""
    if token_file is not None:
        path = Path(token_file)
        if not path.is_file():
            raise InputNotFoundError(f"--token-file {path} not found.")
        return _read_token_file(path, "--token-file")
    if os.environ.get(TOKEN_ENV):
        return os.environ[TOKEN_ENV].strip() or None
    path = default_token_path()
    return _read_token_file(path, "The token file") if path.is_file() else None


def _authentication(cfg: Config) -> tuple[str | None, list[str]]:
    """The agent's token (None: keys only, or none at all) and the lines that say how
    clients authenticate."""
    given = cfg.token_file is not None or bool(os.environ.get(TOKEN_ENV))
    if cfg.insecure_no_auth:
        if given or cfg.server_key is not None:
            raise ConfigError(
                "--insecure-no-auth turns authentication off, but a token (--token-file or "
                f"{TOKEN_ENV}) or --server-key was given too: drop one of them."
            )
        return None, [
            "WARNING: authentication is off (--insecure-no-auth): any program on this "
            "machine may drive the robot and watch its cameras."
        ]
    lines = []
    if given:
        token = read_token(cfg.token_file)
        where = f"--token-file {cfg.token_file}" if cfg.token_file else f"${TOKEN_ENV}"
        lines.append(f"token from {where}: clients pass the same token (--token-file or "
                     f"{TOKEN_ENV}).")  # fmt: skip
    elif cfg.server_key is not None:
        token = None
    else:
        token, path, made = ensure_token()
        if path.stat().st_mode & 0o077:
            lines.append(f"WARNING: {path} is readable by other users: chmod 600 {path}")
        lines.append(
            f"token {'made and stored' if made else 'read from'} {path} (mode 0600). Clients "
            "of this user on this machine find it there; elsewhere copy it and pass "
            f"--token-file FILE or set {TOKEN_ENV}."
        )
    if token is not None:
        lines.append(
            "the token signs commands, frames and telemetry but does not encrypt them: "
            "anyone who reaches the ports can watch the video and telemetry; CurveZMQ keys "
            "(`visavoid keys`, --server-key) encrypt them."
        )
    if cfg.server_key is not None:
        lines.append("CurveZMQ: video, telemetry and commands are encrypted; only the "
                     f"clients whose keys are in {cfg.client_keys} get in.")  # fmt: skip
    return token, lines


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
            raise ConfigError(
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
            raise ConfigError(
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
        raise ConfigError("--notify-command and --notify-webhook need --alerts rules to act on.")
    return AlertMonitor(rules, notifiers) if rules else None


def run(cfg: Config) -> dict:
    """Serve until `seconds` pass (or Ctrl-C); return the agent's counts."""
    from visavoid.robot.agent import RobotAgent, SimBackend
    from visavoid.robot.link import AgentLink
    from visavoid.robot.specs import robot_config

    for name in ("seconds", "rate_hz"):
        value = getattr(cfg, name)
        if not (math.isfinite(value) and value >= 0):
            flag = "--" + name.replace("_", "-")
            raise ConfigError(f"{flag} must be a finite number >= 0; got {value}.")
    if not (math.isfinite(cfg.watchdog_s) and 0 < cfg.watchdog_s <= MAX_WATCHDOG_S):
        raise ConfigError(
            f"--watchdog-s must be in (0, {MAX_WATCHDOG_S:g}] s (the motors stop when no "
            f"command came for this long); got {cfg.watchdog_s}."
        )
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    token, auth_lines = _authentication(cfg)
    monitor = _monitor(cfg)
    config = robot_config(cfg.robot)
    rate = cfg.rate_hz or 1.0 / config.control_period_s
    if cfg.backend == "sim":
        from visavoid.sim.worlds import make_world  # the simulator, only for the sim backend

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
            auth = " and ".join(
                [n for n, on in (("token", token), ("CurveZMQ", cfg.server_key)) if on]
            ) or "none (loopback)"  # fmt: skip
            where = (f"in {cfg.world} (seed {cfg.world_seed})" if cfg.backend == "sim"
                     else f"camera {cfg.camera}, motors {cfg.serial or 'none'}")  # fmt: skip
            print(f"robot-agent: {cfg.robot} {where} on {cfg.address}, {rate:g} Hz, "
                  f"authentication {auth}", flush=True)  # fmt: skip
            for line in auth_lines:
                print(f"robot-agent: {line}", flush=True)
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
