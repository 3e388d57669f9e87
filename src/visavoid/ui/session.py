"""What the web UI holds: the link to a robot agent, the newest frames and telemetry, the
driving state (held keys, autopilot), the recorder and the video writer.

`UISession` runs a receiving thread (frames and telemetry from the agent) and a control
thread (one command every cycle: the held keys, or the autopilot's policy on the newest
frame; a stop when nothing is held, which also keeps the robot's watchdog fed). A key
event from the page is also sent at once, so a press reaches the motors without waiting
for the next cycle. Recording (T) writes the key-driving dataset format of
`visavoid collect-keys`: one episode per recording, every finished one kept if the UI is
killed. Video recording (V) writes a new timestamped file per recording.
"""

from __future__ import annotations

import datetime
import json
import logging
import math
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from visavoid.experts.key_operator import KEYS

log = logging.getLogger(__name__)

SHIFT_FACTOR = 1.2  #: Shift drives this much faster (within the robot's speed limit)
_KEYS_OF_MOTION = {"WA": "W+A", "W": "W", "WD": "W+D"}


@dataclass
class UISettings:
    """What the UI remembers between runs (saved as JSON, restored at start).

    Attributes:
        agent: the robot agent's `tcp://HOST:PORT`.
        token_file: file holding the link's shared token ("" = none, or
            `VISAVOID_LINK_TOKEN`).
        rate_hz: commands per second.
        out: folder for recordings (`keys/`, a key-driving dataset) and videos (`videos/`).
        policy: the autopilot's policy name; model: its model path ("" for none).
        thresholds: sensor name -> alert level (readings at or above it raise an alert).
        view: "optical", "thermal" or "blend".
        grayscale: ask for grayscale capture (smaller JPEGs, as the paper preferred).
        frame_size: requested capture size, "WIDTHxHEIGHT".
    """

    agent: str = "tcp://127.0.0.1:5555"
    token_file: str = ""
    rate_hz: float = 20.0
    out: str = "visavoid-ui"
    policy: str = "cnn"
    model: str = ""
    thresholds: dict = field(default_factory=lambda: {"eco2_ppm": 1500.0, "tvoc_ppb": 500.0})
    view: str = "optical"
    grayscale: bool = False
    frame_size: str = "320x240"

    def check(self) -> None:
        """Raise ValueError naming a bad field and how to fix it."""
        if not self.agent.startswith("tcp://"):
            raise ValueError(f"agent must be tcp://HOST:PORT. Got {self.agent!r}.")
        if not 1 <= float(self.rate_hz) <= 100:
            raise ValueError(f"rate_hz must be in [1, 100]. Got {self.rate_hz}.")
        if self.view not in ("optical", "thermal", "blend"):
            raise ValueError(f"view must be optical, thermal or blend. Got {self.view!r}.")
        if not isinstance(self.thresholds, dict) or not all(
            isinstance(v, (int, float)) and math.isfinite(v) for v in self.thresholds.values()
        ):
            raise ValueError("thresholds must map sensor names to finite numbers.")
        w, _, h = str(self.frame_size).partition("x")
        if not (w.isdigit() and h.isdigit()):
            raise ValueError(f"frame_size must be WIDTHxHEIGHT. Got {self.frame_size!r}.")

    def save(self, path) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(json.dumps(asdict(self), indent=1) + "\n")
        tmp.replace(path)

    @classmethod
    def load(cls, path) -> UISettings:
        """The settings in `path`, or the defaults when it does not exist.

        Raises:
            ValueError: the file is not a JSON object of known, valid fields.
        """
        path = Path(path)
        if not path.exists():
            return cls()
        try:
            raw = json.loads(path.read_text())
        except ValueError as e:
            raise ValueError(f"{path}: not valid JSON ({e}); fix or delete it.") from None
        if not isinstance(raw, dict):
            raise ValueError(f"{path}: expected a JSON object of settings.")
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(raw) - known)
        if unknown:
            raise ValueError(f"{path}: unknown settings {unknown}; known: {sorted(known)}.")
        settings = cls(**raw)
        settings.check()
        return settings


def motion_key(keys: str) -> str | None:
    """The CNN key of a set of held keys ('WA' -> 'W+A'), or None for any other motion.

    >>> motion_key("AW"), motion_key("W"), motion_key("S"), motion_key("")
    ('W+A', 'W', None, None)
    """
    fwd = ("W" in keys) - ("S" in keys)
    turn = ("A" in keys) - ("D" in keys)
    if fwd != 1:
        return None
    return _KEYS_OF_MOTION["W" + {1: "A", 0: "", -1: "D"}[turn]]


class UISession:
    """The UI's connection to one robot agent.

    Args:
        settings: the `UISettings`.
        robot_config: the robot (FumeBot by default): the motions of the keys, and the
            cameras the autopilot reads.
        token: the link token (overrides `settings.token_file`).
    """

    def __init__(self, settings: UISettings, robot_config=None, *, token: str | None = None):
        from visavoid.robot.link import ClientLink
        from visavoid.sim.robots.fumebot import FumeBotConfig

        settings.check()
        self.settings = settings
        self.config = robot_config or FumeBotConfig()
        self.link = ClientLink(settings.agent, token=token)
        self._send_lock = threading.Lock()
        self._lock = threading.Lock()
        self._rec_lock = threading.Lock()  # recorder and video writer: page vs. receiver
        self.jpeg: dict[str, bytes] = {}  # camera -> newest JPEG
        self.image_seq: dict[str, int] = {}
        self.capture_t: dict[str, float] = {}  # camera -> capture time of the newest frame
        self.telemetry: dict = {}
        self.command_ack: dict = {}  # the agent's last between-cycles command telemetry
        self.frames_received = 0
        self.latency_ms: float | None = None
        self._frame_times: list[float] = []
        self.keys = ""
        self.shift = self.ctrl = False
        self.autopilot = False
        self.policy = None
        self.policy_info: dict = {}
        self.alerts: list[str] = []
        self.recording = False
        self.video_recording = False
        self._recorder = None
        self._episode = None
        self.recorded_frames = 0
        self.skipped_frames = 0
        self._video = None
        self.video_path: Path | None = None
        self.error: str | None = None
        self._stop = threading.Event()
        self._threads = [
            threading.Thread(target=self._receive, name="ui-receive", daemon=True),
            threading.Thread(target=self._control, name="ui-control", daemon=True),
        ]
        for t in self._threads:
            t.start()

    # ---- from the robot ---------------------------------------------------------------
    def _receive(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.link.recv(0.1)
            except Exception as exc:  # the context is closing
                if not self._stop.is_set():
                    log.warning("link receive failed: %s", exc)
                return
            if msg is None:
                continue
            h = msg.header
            now = time.time()
            if msg.type == "frame":
                with self._lock:
                    self.jpeg[h["camera"]] = msg.payload
                    self.capture_t[h["camera"]] = float(h["capture_t"])
                    self.image_seq[h["camera"]] = self.image_seq.get(h["camera"], 0) + 1
                    self.frames_received += 1
                    self.latency_ms = 1000 * (now - float(h["capture_t"]))
                    self._frame_times = [t for t in self._frame_times if now - t < 2.0] + [now]
                if h["camera"] == self.config.cameras[0].name:
                    self._on_frame(msg, now)
            elif msg.type == "telemetry":
                executed = h.get("executed") or {}
                if "frame" in executed and executed["frame"] is None:
                    self.command_ack = h  # a command obeyed between cycles
                    continue
                with self._lock:
                    self.telemetry = h
                self._check_alerts(h.get("readings") or {})

    def _check_alerts(self, readings: dict) -> None:
        alerts = [
            f"{name} {readings[name]:.0f} >= {level:g}"
            for name, level in self.settings.thresholds.items()
            if name in readings and readings[name] >= level
        ]
        if alerts and alerts != self.alerts:
            log.warning("alert: %s", "; ".join(alerts))
        self.alerts = alerts

    def _on_frame(self, msg, now: float) -> None:
        """Record and film the main camera's frame; feed the autopilot."""
        image = None
        if self.recording or self.video_recording or self.autopilot:
            image = msg.image()
        with self._rec_lock:
            if self.video_recording and self._video is not None:
                import cv2

                self._video.write(cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
            if self.recording:
                self._record(image, now)
        if self.autopilot and self.policy is not None:
            self._autopilot_step(image, now)

    # ---- driving ----------------------------------------------------------------------
    def command(self):
        """The command of the held keys: Ctrl brakes, Shift is faster."""
        from visavoid.robot.agent import keys_command
        from visavoid.robot.interfaces import Command

        if self.ctrl:
            return Command(0.0, 0.0)
        cmd = keys_command(self.keys, self.config)
        if self.shift:
            v = max(
                -self.config.speed_max_m_s, min(self.config.speed_max_m_s, cmd.v_m_s * SHIFT_FACTOR)
            )
            cmd = Command(v, cmd.w_rad_s * (v / cmd.v_m_s if cmd.v_m_s else SHIFT_FACTOR))
        return cmd

    def _send(self, cmd) -> None:
        with self._send_lock:
            if cmd.v_m_s == 0 and cmd.w_rad_s == 0:
                self.link.send_command("stop")
            else:
                self.link.send_command("velocity", v_m_s=cmd.v_m_s, w_rad_s=cmd.w_rad_s)
        self.last_command = cmd

    def set_keys(self, keys: str, shift: bool = False, ctrl: bool = False) -> None:
        """Held keys from the page (any of WASD); sent at once unless on autopilot."""
        keys = "".join(sorted(set(str(keys).upper()) & set("WASD")))
        self.keys, self.shift, self.ctrl = keys, bool(shift), bool(ctrl)
        if not self.autopilot:
            self._send(self.command())

    def _control(self) -> None:
        period = 1.0 / float(self.settings.rate_hz)
        t_next = time.monotonic()
        while not self._stop.is_set():
            if not self.autopilot or self.ctrl:
                self._send(self.command())
            t_next += period
            self._stop.wait(max(0.0, t_next - time.monotonic()))

    def set_autopilot(self, on: bool, policy: str | None = None, model: str | None = None):
        """Switch the autopilot on (building `policy` with `model`) or off.

        Raises:
            ValueError, CheckpointError: an unknown policy or a bad model; the autopilot
                stays off.
        """
        if on:
            from visavoid.policies import is_learned, make_policy

            name = policy or self.settings.policy
            model = self.settings.model if model is None else model
            options = {"model": model} if is_learned(name) else {}
            if is_learned(name) and not model:
                raise ValueError(f"The {name} autopilot needs a model path (the Model field).")
            built = make_policy(name, self.config, **options)
            built.reset(0)
            self.policy, self.settings.policy, self.settings.model = built, name, model
        self.autopilot = bool(on)
        if not on:
            self.policy_info = {}
            self._send(self.command())

    def _autopilot_step(self, image: np.ndarray, now: float) -> None:
        from visavoid.robot.interfaces import Observation

        obs = Observation(t_s=now, images={self.config.cameras[0].name: image})
        try:
            cmd = self.policy.act(obs)
        except Exception as exc:  # a policy failure stops the robot, never the UI
            self.error = f"autopilot stopped: {exc}"
            log.warning(self.error)
            self.autopilot = False
            self._send(self.command())
            return
        self.policy_info = {
            k: v
            for k, v in getattr(self.policy, "info", {}).items()
            if isinstance(v, (str, int, float, bool, dict, type(None)))
        }
        if not self.ctrl:
            self._send(cmd)

    # ---- recording --------------------------------------------------------------------
    def toggle_recording(self) -> bool:
        """Start a new episode, or finish the one being recorded; True when recording."""
        with self._rec_lock:
            return self._toggle_recording()

    def _toggle_recording(self) -> bool:
        if self.recording:
            if self._episode is not None:
                self._episode.close()  # on disk before the page hears it stopped
            self._episode = None
            self.recording = False
            return False
        self._want_episode = True
        self.recording = True
        return True

    def _record(self, image: np.ndarray, now: float) -> None:
        from visavoid.data import Recorder
        from visavoid.data.key_driving import fumebot_config, gray_input, key_meta
        from visavoid.robot.interfaces import Command, Observation

        key = None if self.autopilot else motion_key(self.keys)
        if key is None or self.ctrl:  # the paper records frames while a motion key is held
            self.skipped_frames += 1
            return
        h, w = image.shape[:2]
        if self._recorder is None:
            config = fumebot_config(self.settings.rate_hz, (w, h))
            self._recorder = Recorder(
                Path(self.settings.out) / "keys", key_meta(config, simulated=False)
            )
        if self._episode is None or getattr(self, "_want_episode", False):
            self._want_episode = False
            self._episode = self._recorder.episode(driver="web-ui", world="", outcome="")
        cmd = getattr(self, "last_command", None) or Command(0.0, 0.0)
        index = np.int8(KEYS.index(key))
        self._episode.add(
            Observation(t_s=now, images={"front": image}),
            executed=cmd,
            extras={"gray": gray_input(image), "key": index, "planned": index, "driven": index},
        )
        self.recorded_frames += 1

    def toggle_video(self) -> bool:
        """Start a new timestamped video file, or close the one being written."""
        with self._rec_lock:
            return self._toggle_video()

    def _toggle_video(self) -> bool:
        import cv2

        if self.video_recording:
            self.video_recording = False
            if self._video is not None:
                self._video.release()
            self._video = None
            return False
        camera = self.config.cameras[0].name
        jpeg = self.jpeg.get(camera)
        if jpeg is None:
            raise ValueError("No video has arrived yet; connect to the robot first.")
        frame = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S-%f")[:-3]
        folder = Path(self.settings.out) / "videos"
        folder.mkdir(parents=True, exist_ok=True)
        self.video_path = folder / f"{camera}-{stamp}.avi"
        self._video = cv2.VideoWriter(
            str(self.video_path),
            cv2.VideoWriter_fourcc(*"MJPG"),
            float(self.settings.rate_hz),
            frame.shape[1::-1],
        )
        self.video_recording = True
        return True

    # ---- the page's view ----------------------------------------------------------------
    def status(self) -> dict:
        """What the HUD and panels show."""
        with self._lock:
            now = time.time()
            fps = len([t for t in self._frame_times if now - t < 1.0])
            readings = dict(self.telemetry.get("readings") or {})
            executed = self.telemetry.get("executed")
        return {
            "connected": bool(self._frame_times) and now - self._frame_times[-1] < 1.0,
            "frames": self.frames_received,
            "fps": fps,
            "latency_ms": None if self.latency_ms is None else round(self.latency_ms, 1),
            "mode": "autopilot" if self.autopilot else "manual",
            "policy": self.settings.policy if self.autopilot else None,
            "policy_info": self.policy_info,
            "keys": self.keys,
            "recording": self.recording,
            "recorded_frames": self.recorded_frames,
            "video_recording": self.video_recording,
            "video_path": None if self.video_path is None else str(self.video_path),
            "readings": readings,
            "executed": executed,
            "alerts": self.alerts,
            "error": self.error,
            "cameras": sorted(self.jpeg),
            "link_lost": self.link.sequence.lost if hasattr(self.link.sequence, "lost") else 0,
        }

    def close(self) -> None:
        """Stop the robot, finish recordings, close the link."""
        if self.recording:
            self.toggle_recording()
        if self._recorder is not None:
            self._recorder.close()
        if self.video_recording:
            self.toggle_video()
        self._stop.set()
        for t in self._threads:
            t.join(timeout=2.0)
        with self._send_lock:
            self.link.send_command("stop")
        self.link.close()
