"""What the web UI holds: the link to a robot agent, the newest frames and telemetry, the
driving state (held keys, autopilot), the recorder and the video writer.

`UISession` runs a receiving thread (frames and telemetry from the agent) and a control
thread (one command every cycle: the held keys, or the autopilot's policy on the newest
frame; a stop when nothing is held, which also keeps the robot's watchdog fed). A key
event from the page is also sent at once, so a press reaches the motors without waiting
for the next cycle. Recording (T) writes the key-driving dataset format of
`visavoid collect-keys`: one episode per recording, every finished one kept if the UI is
killed. Video recording (V) writes a new timestamped file per recording.

The video the page shows (`view_jpeg`) is the optical cameras side by side, with the
autopilot's flow field or obstacle map drawn over them when its policy provides one; or the
thermal camera in the inferno palette; or both blended. Dragging the mouse over it moves the
camera's pan/tilt mount ("camera" commands). The capture settings (frame size, grey, frames
per second) go to the robot at the start, on every change and every 2 s (an agent that
restarted gets them again), with the mount's target.

Held keys expire: the page re-sends them every ~150 ms while a key is down, and when
nothing has come for `KEYS_HOLD_S` the session clears them and stops the robot (a crashed
tab or a dropped network never leaves it driving). The receiving thread survives any bad
message and recreates the link when its socket fails; `status()["link"]` says how it is.

Settings are typed (`settings_schema`, pydantic) and checked before they are used or saved;
`FILE_ONLY` settings (commands run on alerts, the host names served) come only from the
settings file or the command line, and recordings go only under the data folder the session
started with (`UISession.data_root`).
"""

from __future__ import annotations

import datetime
import functools
import json
import logging
import math
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from visavoid.errors import ConfigError
from visavoid.robot.fumebot_keys import KEYS, fumebot_config, gray_input, keys_command, motion_key
from visavoid.robot.specs import FumeBotConfig

log = logging.getLogger(__name__)

KEYS_HOLD_S = 0.5  #: held keys expire when the page has not re-sent them for this long, s
WARN_EVERY_S = 5.0  #: a repeated receive problem is logged at most this often, s
#: settings only the settings file (or a command-line flag) may set, never the web API
FILE_ONLY = ("notify_command", "notify_webhook", "allowed_hosts")

SHIFT_FACTOR = 1.2  #: Shift drives this much faster (within the robot's speed limit)
#: the keys a ground robot drives for each aerial manoeuvre (the mrf policy in the UI)
MANOEUVRE_KEYS = {"forward": "W", "diagonal-left": "WA", "diagonal-right": "WD", "up": ""}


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
        fps: frames per second asked of the robot (at most its cycle rate).
        overlay: draw the policy's flow field or obstacle map over the video.
        drag_deg_per_px: camera degrees per pixel of mouse drag over the video.
        notify_command: a command (argv list, no shell) run for each new alert, the alert
            as JSON on its standard input; [] for none.
        notify_webhook: an http(s) URL each new alert is POSTed to as JSON; "" for none.
        allowed_hosts: host names the page answers to besides 127.0.0.1, localhost and
            [::1] (e.g. "robot-laptop.local"); [] for loopback only.

    `notify_command`, `notify_webhook` and `allowed_hosts` (`FILE_ONLY`) are set in the
    settings file only (allowed hosts also with `visavoid ui --allowed-host`); the web API
    shows them but refuses to change them.

    >>> UISettings(rate_hz=10).check()
    >>> try:
    ...     UISettings(rate_hz="10").check()
    ... except ValueError as e:
    ...     print(e)
    Setting 'rate_hz': Input should be a valid number; got '10'.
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
    fps: float = 20.0
    overlay: bool = True
    drag_deg_per_px: float = 0.1
    notify_command: list = field(default_factory=list)
    notify_webhook: str = ""
    allowed_hosts: list = field(default_factory=list)

    def check(self) -> None:
        """Raise ValueError naming a bad field and how to fix it (`SettingsTypeError`, a
        ValueError, when a field has the wrong type)."""
        check_types(asdict(self))
        if not self.agent.startswith("tcp://"):
            raise ConfigError(f"agent must be tcp://HOST:PORT. Got {self.agent!r}.")
        if not 1 <= float(self.rate_hz) <= 100:
            raise ConfigError(f"rate_hz must be in [1, 100]. Got {self.rate_hz}.")
        if self.view not in ("optical", "thermal", "blend"):
            raise ConfigError(f"view must be optical, thermal or blend. Got {self.view!r}.")
        if not isinstance(self.thresholds, dict) or not all(
            isinstance(v, (int, float)) and math.isfinite(v) for v in self.thresholds.values()
        ):
            raise ConfigError("thresholds must map sensor names to finite numbers.")
        from visavoid.robot.link import CAPTURE_FPS, CAPTURE_SIZE_PX

        w, _, h = str(self.frame_size).partition("x")
        lo, hi = CAPTURE_SIZE_PX
        if not (w.isdigit() and h.isdigit() and lo <= int(w) <= hi and lo <= int(h) <= hi):
            raise ConfigError(
                f"frame_size must be WIDTHxHEIGHT, each {lo}-{hi} px. Got {self.frame_size!r}."
            )
        if not CAPTURE_FPS[0] <= float(self.fps) <= CAPTURE_FPS[1]:
            raise ConfigError(f"fps must be in {list(CAPTURE_FPS)}. Got {self.fps}.")
        if not 0.0 < float(self.drag_deg_per_px) <= 5.0:
            raise ConfigError(f"drag_deg_per_px must be in (0, 5]. Got {self.drag_deg_per_px}.")
        for name in ("grayscale", "overlay"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{name} must be true or false. Got {getattr(self, name)!r}.")
        if not (isinstance(self.notify_command, list)
                and all(isinstance(a, str) and a for a in self.notify_command)):  # fmt: skip
            raise ConfigError(
                "notify_command must be a list of non-empty strings (the program and its "
                f'arguments, e.g. ["notify-send", "visavoid"]). Got {self.notify_command!r}.'
            )
        if self.notify_webhook and not str(self.notify_webhook).startswith(("http://", "https://")):
            raise ConfigError(
                f"notify_webhook must be an http:// or https:// URL. Got {self.notify_webhook!r}."
            )
        if not self.out:
            raise ConfigError("out must name a folder for the recordings. Got ''.")
        bad = [h for h in self.allowed_hosts
               if not h or h.count(":") == 1 or any(c in h for c in "/@ []")]  # fmt: skip
        if bad:
            raise ConfigError(
                "allowed_hosts must be host names or addresses without a port (e.g. "
                f"robot-laptop.local, 192.168.1.20, fe80::1). Got {bad!r}."
            )

    @property
    def size(self) -> tuple[int, int]:
        """`frame_size` as (width, height), px."""
        w, _, h = self.frame_size.partition("x")
        return int(w), int(h)

    def save(self, path) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(json.dumps(asdict(self), indent=1) + "\n")
        tmp.replace(path)

    @classmethod
    def from_dict(cls, raw: dict) -> UISettings:
        """Settings from a dict of (some of) the fields, typed and checked.

        Raises:
            SettingsTypeError: a field has the wrong type (a ValueError naming the field).
            ValueError: the dict is not a dict of known fields, or a value is out of range.
        """
        if not isinstance(raw, dict):
            raise ConfigError(f"Expected a JSON object of settings; got {type(raw).__name__}.")
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(raw) - known)
        if unknown:
            raise ConfigError(f"Unknown settings {unknown}; known: {sorted(known)}.")
        check_types(raw, partial=True)
        settings = cls(**raw)
        settings.check()
        return settings

    @classmethod
    def load(cls, path) -> UISettings:
        """The settings in `path`, or the defaults when it does not exist.

        Raises:
            ValueError: the file cannot be read, or is not a JSON object of known, valid
                fields (one line, naming the file and the field).
        """
        path = Path(path)
        if path.is_dir():
            raise ConfigError(
                f"{path} is a folder; the settings are a file (e.g. {path / 'ui.json'})."
            )
        if not path.exists():
            return cls()
        try:
            raw = json.loads(path.read_text())
        except OSError as e:
            raise ConfigError(f"{path}: cannot read the settings ({e.strerror}).") from None
        except ValueError as e:
            raise ConfigError(f"{path}: not valid JSON ({e}); fix or delete it.") from None
        if not isinstance(raw, dict):
            raise ConfigError(f"{path}: expected a JSON object of settings.")
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(raw) - known)
        if unknown:
            raise ConfigError(f"{path}: unknown settings {unknown}; known: {sorted(known)}.")
        try:
            return cls.from_dict(raw)
        except ValueError as e:
            raise type(e)(f"{path}: {e}") from None


class SettingsTypeError(ConfigError):
    """A setting of the wrong type (the message names the field)."""


@functools.cache
def settings_schema():
    """The pydantic model of `UISettings`: each field's type, strictly (no "50" for 50)."""
    from pydantic import BaseModel, ConfigDict

    class Settings(BaseModel):
        model_config = ConfigDict(strict=True, extra="forbid")

        agent: str
        token_file: str
        rate_hz: float
        out: str
        policy: str
        model: str
        thresholds: dict[str, float]
        view: str
        grayscale: bool
        frame_size: str
        fps: float
        overlay: bool
        drag_deg_per_px: float
        notify_command: list[str]
        notify_webhook: str
        allowed_hosts: list[str]

    return Settings


def check_types(raw: dict, *, partial: bool = False) -> None:
    """Raise `SettingsTypeError` naming the first field of `raw` whose type is wrong.

    Args:
        raw: field name -> value (as parsed from JSON).
        partial: `raw` may hold only some of the fields.
    """
    from pydantic import ValidationError

    schema = settings_schema()
    if partial:
        defaults = asdict(UISettings())
        raw = defaults | {k: v for k, v in raw.items() if k in defaults}
    try:
        schema.model_validate(raw)
    except ValidationError as exc:
        err = exc.errors()[0]
        name = ".".join(str(part) for part in err["loc"])
        value = err.get("input")
        shown = repr(value) if len(repr(value)) <= 80 else repr(value)[:77] + "..."
        raise SettingsTypeError(f"Setting {name!r}: {err['msg']}; got {shown}.") from None


class UISession:
    """The UI's connection to one robot agent.

    Args:
        settings: the `UISettings`.
        robot_config: the robot (FumeBot by default): the motions of the keys, and the
            cameras the autopilot reads.
        token: the link token (overrides `settings.token_file`).
        data_root: the one folder recordings may go under (default: `settings.out` now);
            a later `out` outside it (`..`, another absolute path, a symlink out of it) is
            refused.

    >>> from visavoid.robot.link import free_address
    >>> session = UISession(UISettings(agent=free_address()))
    >>> session.status()["link"]
    'no frames yet'
    >>> session.close()
    """

    def __init__(
        self,
        settings: UISettings,
        robot_config=None,
        *,
        token: str | None = None,
        data_root=None,
    ):
        settings.check()
        self.settings = settings
        self.config = robot_config or FumeBotConfig()
        self.data_root = Path(settings.out if data_root is None else data_root).resolve()
        self._token = token
        self.link = self._make_link()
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
        self._keys_lock = threading.Lock()
        self._keys_heard = -math.inf  # when the page last sent the held keys (monotonic)
        self.keys_expired = 0  # held keys cleared because the page went quiet
        self._started_t = time.time()
        self.bad_messages = 0  # messages from the agent dropped by the receiver
        self.link_failures = 0  # times the link's socket failed and was made anew
        self._link_problem: str | None = None
        self._warned: dict[str, tuple[float, int]] = {}  # what -> (last logged, suppressed)
        self.autopilot = False
        self.policy = None
        self.policy_info: dict = {}
        self.alerts: list[str] = []
        self._alerting: set[str] = set()
        self.notified = 0  # alerts handed to a notifier
        self.notifier_error: str | None = None
        self.recording = False
        self.video_recording = False
        self._recorder = None
        self._episode = None
        self.recorded_frames = 0
        self.skipped_frames = 0
        self._video = None
        self.video_path: Path | None = None
        self.error: str | None = None
        # the composed view (optical side by side with overlays, thermal, or blend)
        self.view_jpeg: bytes | None = None
        self.view_seq = 0
        self.view_capture_t = 0.0
        self._overlay_info: dict = {}
        self.thermal_grey: np.ndarray | None = None
        self.thermal_scale: tuple[float, float] | None = None
        self.thermal_frames = 0
        thermal = getattr(self.config, "thermal", None)
        self.thermal_camera = None if thermal is None else thermal.camera.name
        self.camera_target = (0.0, 0.0)  # the pan/tilt mount's target, degrees
        self._last_settings_sent = -math.inf
        self._stop = threading.Event()
        self._threads = [
            threading.Thread(target=self._receive, name="ui-receive", daemon=True),
            threading.Thread(target=self._control, name="ui-control", daemon=True),
        ]
        for t in self._threads:
            t.start()

    # ---- from the robot ---------------------------------------------------------------
    def _make_link(self):
        from visavoid.robot.link import ClientLink

        return ClientLink(self.settings.agent, token=self._token)

    def _warn(self, what: str, message: str) -> None:
        """Log `message` at most every `WARN_EVERY_S` for each kind of problem `what`."""
        now = time.monotonic()
        last, suppressed = self._warned.get(what, (-math.inf, 0))
        if now - last < WARN_EVERY_S:
            self._warned[what] = (last, suppressed + 1)
            return
        more = f" ({suppressed} more like it not logged)" if suppressed else ""
        log.warning("%s%s", message, more)
        self._warned[what] = (now, 0)

    def _receive(self) -> None:
        """Frames and telemetry from the agent until `close()`: a bad message is counted and
        dropped, a failed socket is made anew; nothing but `close()` ends this thread."""
        import zmq

        failures = 0
        while not self._stop.is_set():
            try:
                msg = self.link.recv(0.1)
            except zmq.ZMQError as exc:
                if self._stop.is_set():  # the context is closing
                    return
                failures += 1
                self._relink(exc, failures)
                continue
            except Exception as exc:  # a message the link failed to decode
                self._dropped(exc)
                continue
            failures = 0
            self._link_problem = None
            if msg is None:
                continue
            try:
                self._on_message(msg)
            except Exception as exc:  # a bad message never stops the receiver
                self._dropped(exc)

    def _dropped(self, exc: Exception) -> None:
        self.bad_messages += 1
        self._warn("bad message", f"dropped a bad message from the agent: {exc!r}"[:300])

    def _relink(self, exc: Exception, failures: int) -> None:
        """The link's socket failed: wait a little (longer each time), then make it anew."""
        self.link_failures += 1
        self._link_problem = f"reconnecting after a link error ({exc})"
        self._warn("link", f"link receive failed ({exc}); making the link anew")
        self._stop.wait(min(2.0, 0.1 * 2 ** min(failures, 5)))
        if self._stop.is_set():
            return
        with self._send_lock:
            old = self.link
            try:
                self.link = self._make_link()
            except Exception as err:
                self._link_problem = f"cannot make the link ({err})"
                self._warn("link", self._link_problem)
                return
        try:
            old.close()
        except Exception as err:
            log.debug("closing the failed link: %s", err)

    def _on_message(self, msg) -> None:
        h = msg.header
        now = time.time()
        if msg.type == "frame" and "scale_c" in h:
            try:
                self._on_thermal(msg)
            except Exception as exc:  # a bad thermal frame is dropped, counted as such
                self._warn("thermal", f"thermal frame dropped: {exc}")
        elif msg.type == "frame":
            with self._lock:
                self.jpeg[h["camera"]] = msg.payload
                self.capture_t[h["camera"]] = float(h["capture_t"])
                self.image_seq[h["camera"]] = self.image_seq.get(h["camera"], 0) + 1
                self.frames_received += 1
                self.latency_ms = 1000 * (now - float(h["capture_t"]))
                self._frame_times = [t for t in self._frame_times if now - t < 2.0] + [now]
            if h["camera"] == self.config.cameras[-1].name:  # the cycle's last camera
                try:
                    self._on_frame(msg, now)
                except Exception as exc:
                    self.error = f"frame {h['frame']} dropped: {exc}"
                    self._warn("frame", self.error)
        elif msg.type == "telemetry":
            executed = h.get("executed") or {}
            if "frame" in executed and executed["frame"] is None:
                self.command_ack = h  # a command obeyed between cycles
                return
            with self._lock:
                self.telemetry = h
            self._check_alerts(h.get("readings") or {})

    def link_state(self) -> str:
        """How the link is, for the page: "ok", "no frames for N s", "no frames yet",
        "another client took over the robot (...)" or a reconnection under way."""
        superseded = getattr(self.link, "superseded_by", None)
        if superseded:
            return f"another client took over the robot (session {superseded})"
        if self._link_problem:
            return self._link_problem
        with self._lock:
            last = self._frame_times[-1] if self._frame_times else None
        if last is None:
            return "no frames yet"
        age = time.time() - last
        return "ok" if age < 1.0 else f"no frames for {age:.0f} s"

    def _check_alerts(self, readings: dict) -> None:
        crossed = {
            name: float(readings[name])
            for name, level in self.settings.thresholds.items()
            if name in readings and readings[name] >= level
        }
        alerts = [f"{n} {v:.0f} >= {self.settings.thresholds[n]:g}" for n, v in crossed.items()]
        if alerts and alerts != self.alerts:
            log.warning("alert: %s", "; ".join(alerts))
        new = [n for n in crossed if n not in self._alerting]  # raised now, not still high
        self._alerting = set(crossed)
        self.alerts = alerts
        for name in new:
            level = float(self.settings.thresholds[name])
            alert = {"sensor": name, "value": crossed[name], "threshold": level, "t": time.time()}
            threading.Thread(target=self._notify, args=(alert,), daemon=True).start()

    def _notify(self, alert: dict) -> None:
        """Hand one new alert to the configured notifiers (a failure is shown, not raised)."""
        from visavoid.robot.telemetry import CommandNotifier, WebhookNotifier

        class _Alert:  # what the robot-side notifiers take: `to_json()`
            def to_json(self):
                return alert

        notifiers = []
        if self.settings.notify_command:
            notifiers.append(CommandNotifier(self.settings.notify_command))
        if self.settings.notify_webhook:
            notifiers.append(WebhookNotifier(self.settings.notify_webhook))
        for notify in notifiers:
            try:
                notify(_Alert())
                self.notified += 1
            except Exception as exc:
                self.notifier_error = f"notifier failed for {alert['sensor']}: {exc}"
                log.warning(self.notifier_error)

    def _images(self, msg) -> dict[str, np.ndarray]:
        """The newest image of every optical camera (`msg` is the last of the cycle)."""
        import cv2

        images = {}
        for cam in self.config.cameras:
            if cam.name == msg.header["camera"]:
                images[cam.name] = msg.image()
                continue
            jpeg = self.jpeg.get(cam.name)
            if jpeg is None:
                raise ValueError(f"no frame of camera {cam.name!r} yet")
            bgr = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
            images[cam.name] = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        return images

    def _on_frame(self, msg, now: float) -> None:
        """Record and film the main camera's frame; feed the autopilot; compose the view."""
        main = self.config.cameras[0].name
        single = len(self.config.cameras) == 1
        overlay = self.settings.overlay and self.autopilot
        need = (self.recording or self.video_recording or self.autopilot or overlay
                or not single or self.settings.view == "blend")  # fmt: skip
        images = self._images(msg) if need else {}
        image = images.get(main)
        with self._rec_lock:
            if self.video_recording and self._video is not None:
                import cv2

                self._video.write(cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
            if self.recording:
                self._record(image, now)
        if self.autopilot and self.policy is not None:
            self._autopilot_step(images, now)
        if self.settings.view != "thermal" or self.thermal_grey is None:
            self._compose(images, msg, float(msg.header["capture_t"]))

    def _compose(self, images: dict, msg, capture_t: float) -> None:
        """The page's view of this cycle's optical frames (see the module docstring)."""
        import cv2

        from visavoid.robot.thermal import blend, colourize
        from visavoid.ui.overlays import draw_overlay

        if not images:  # one camera, nothing drawn: pass its JPEG on as it came
            jpeg = msg.payload
        else:
            names = [c.name for c in self.config.cameras]
            sizes = {images[n].shape[:2] for n in names}
            frame = (np.hstack([images[n] for n in names]) if len(sizes) == 1
                     else images[names[0]])  # fmt: skip
            drawn = None
            if self.settings.overlay and self.autopilot and self._overlay_info:
                drawn = draw_overlay(frame, self._overlay_info, n_cameras=len(names),
                                     flow_width_px=self.config.cameras[0].width_px)  # fmt: skip
            frame = frame if drawn is None else drawn
            if self.settings.view == "blend" and self.thermal_grey is not None:
                frame = blend(frame, colourize(self.thermal_grey))
            if drawn is None and self.settings.view != "blend" and len(names) == 1:
                jpeg = msg.payload
            else:
                _ok, buf = cv2.imencode(".jpg", cv2.cvtColor(frame, cv2.COLOR_RGB2BGR),
                                       [cv2.IMWRITE_JPEG_QUALITY, 85])  # fmt: skip
                jpeg = buf.tobytes()
        with self._lock:
            self.view_jpeg, self.view_capture_t = jpeg, capture_t
            self.view_seq += 1

    def _on_thermal(self, msg) -> None:
        """A thermal frame: keep its temperatures, serve it colourized, and as the view."""
        import cv2

        from visavoid.robot.thermal import colourize

        h = msg.header
        grey = msg.image()[..., 0]
        rgb = colourize(grey)
        _ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        with self._lock:
            self.thermal_grey = grey
            self.thermal_scale = tuple(h["scale_c"])
            self.thermal_frames += 1
            camera = h["camera"]
            self.jpeg[camera] = buf.tobytes()
            self.capture_t[camera] = float(h["capture_t"])
            self.image_seq[camera] = self.image_seq.get(camera, 0) + 1
            if self.settings.view == "thermal":
                self.view_jpeg, self.view_capture_t = self.jpeg[camera], float(h["capture_t"])
                self.view_seq += 1

    def thermal_stats(self) -> dict | None:
        """Lowest, highest and centre temperature of the newest thermal frame, degrees C."""
        from visavoid.robot.thermal import from_grey

        with self._lock:
            grey, scale = self.thermal_grey, self.thermal_scale
        if grey is None:
            return None
        t = from_grey(grey, scale)
        h, w = t.shape
        return {"min_c": round(float(t.min()), 1), "max_c": round(float(t.max()), 1),
                "centre_c": round(float(t[h // 2, w // 2]), 1)}  # fmt: skip

    # ---- the camera mount and capture settings ---------------------------------------------
    def point_camera(self, pan_deg: float, tilt_deg: float) -> tuple[float, float]:
        """Send the pan/tilt mount to these angles (clipped to its range); returns them.

        Raises:
            ValueError: the robot has no pan/tilt mount, or an angle is not finite.
        """
        mount = getattr(self.config, "pan_tilt", None)
        if mount is None:
            raise ConfigError(f"The {self.config.name} robot has no pan/tilt mount.")
        if not (math.isfinite(pan_deg) and math.isfinite(tilt_deg)):
            raise ConfigError(f"Pan and tilt must be finite degrees. Got {pan_deg}, {tilt_deg}.")
        self.camera_target = mount.clip(float(pan_deg), float(tilt_deg))
        with self._send_lock:
            pan, tilt = self.camera_target
            self.link.send_command("camera", pan_deg=pan, tilt_deg=tilt)
        return self.camera_target

    def drag_camera(self, dx_px: float, dy_px: float) -> tuple[float, float]:
        """Move the mount by a mouse drag over the video: right pans right, up tilts up."""
        k = float(self.settings.drag_deg_per_px)
        pan, tilt = self.camera_target
        return self.point_camera(pan - k * dx_px, tilt - k * dy_px)

    def send_settings(self) -> None:
        """The capture settings (and the mount's target) to the robot."""
        w, h = self.settings.size
        with self._send_lock:
            self.link.send_command("capture", width=w, height=h, fps=float(self.settings.fps),
                                   grayscale=bool(self.settings.grayscale))  # fmt: skip
            if getattr(self.config, "pan_tilt", None) is not None:
                pan, tilt = self.camera_target
                self.link.send_command("camera", pan_deg=pan, tilt_deg=tilt)
        self._last_settings_sent = time.monotonic()

    def apply_settings(self, settings: UISettings) -> None:
        """Take new settings (checked) and send the capture settings at once.

        Raises:
            ValueError: a setting is bad, or `out` is not inside `data_root`.
        """
        settings.check()
        self.check_out(settings.out)
        self.settings = settings
        self.send_settings()

    def check_out(self, out) -> Path:
        """`out` resolved (symlinks followed), when it is inside `data_root`.

        Raises:
            ValueError: `out` has a `..`, or resolves outside `data_root`.
        """
        path = Path(out)
        if ".." in path.parts:
            raise ConfigError(f"out must not contain '..'. Got {str(out)!r}.")
        resolved = path.resolve()
        if not resolved.is_relative_to(self.data_root):
            raise ConfigError(
                f"out must be a folder inside the data folder {self.data_root} (set it with "
                f"`visavoid ui --out`). Got {str(out)!r}, which is {resolved}."
            )
        return resolved

    # ---- driving ----------------------------------------------------------------------
    def command(self):
        """The command of the held keys: Ctrl brakes, Shift is faster."""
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
        """Held keys from the page (any of WASD); sent at once unless on autopilot.

        The page sends them again every ~150 ms while any is held: keys not heard of for
        `KEYS_HOLD_S` are cleared and the robot stopped.
        """
        keys = "".join(sorted(set(str(keys).upper()) & set("WASD")))
        with self._keys_lock:
            self._keys_heard = time.monotonic()
            self.keys, self.shift, self.ctrl = keys, bool(shift), bool(ctrl)
        if not self.autopilot:
            self._send(self.command())

    def _held(self) -> bool:
        return bool(self.keys or self.shift or self.ctrl)

    def _expire_keys(self) -> bool:
        """Clear the held keys when the page has not sent them for `KEYS_HOLD_S`."""
        with self._keys_lock:
            quiet_s = time.monotonic() - self._keys_heard
            if not self._held() or quiet_s < KEYS_HOLD_S:
                return False
            self.keys, self.shift, self.ctrl = "", False, False
            self.keys_expired += 1
        self._warn("keys", f"held keys cleared: the page sent nothing for {quiet_s:.2f} s")
        return True

    def _control(self) -> None:
        period = 1.0 / float(self.settings.rate_hz)
        t_next = time.monotonic()
        while not self._stop.is_set():
            if self._expire_keys() and not self.autopilot:
                self._send(self.command())  # the stop, at once
            if time.monotonic() >= t_next:
                if not self.autopilot or self.ctrl:
                    self._send(self.command())
                if time.monotonic() - self._last_settings_sent > 2.0:
                    self.send_settings()
                t_next = max(t_next + period, time.monotonic() - period)
            wake = t_next
            if self._held():  # wake when the held keys would expire, not a cycle later
                wake = min(wake, self._keys_heard + KEYS_HOLD_S)
            self._stop.wait(max(0.0, wake - time.monotonic()))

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
                raise ConfigError(f"The {name} autopilot needs a model path (the Model field).")
            built = make_policy(name, self.config, **options)
            built.reset(0)
            self.policy, self.settings.policy, self.settings.model = built, name, model
        self.autopilot = bool(on)
        if not on:
            self.policy_info = {}
            self._overlay_info = {}
            self._send(self.command())

    def _autopilot_step(self, images: dict, now: float) -> None:
        from visavoid.robot.interfaces import Manoeuvre, Observation

        gyro = float((self.telemetry.get("readings") or {}).get("gyro_z_rad_s", 0.0))
        obs = Observation(t_s=now, images=images,
                          gyro_rad_s=np.array([0.0, 0.0, gyro], np.float32))  # fmt: skip
        try:
            if hasattr(self.policy, "decide"):
                decision = self.policy.decide(obs)
                cmd, info = decision.action, decision.as_info()
            else:  # a plain callable policy: `act` and, if it has one, its `info`
                cmd, info = self.policy.act(obs), dict(getattr(self.policy, "info", {}))
            if isinstance(cmd, Manoeuvre):  # an aerial manoeuvre on a ground robot
                cmd = keys_command(MANOEUVRE_KEYS[cmd.name], self.config)
        except Exception as exc:  # a policy failure stops the robot, never the UI
            self.error = f"autopilot stopped: {exc}"
            log.warning(self.error)
            self.autopilot = False
            self._send(self.command())
            return
        self._overlay_info = info
        self.policy_info = {  # what the page shows: plain values (the cnn's guards: a list)
            k: (list(v) if isinstance(v, tuple) else v)
            for k, v in info.items()
            if isinstance(v, (str, int, float, bool, dict, type(None)))
            or (isinstance(v, (list, tuple)) and all(isinstance(x, (str, int, float)) for x in v))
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
        self.check_out(self.settings.out)  # a symlink swapped in since is refused too
        self._want_episode = True
        self.recording = True
        return True

    def _record(self, image: np.ndarray, now: float) -> None:
        from visavoid.data import Recorder
        from visavoid.fumebot.driving import key_meta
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
        folder = self.check_out(self.settings.out) / "videos"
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
            "notified": self.notified,
            "notifier_error": self.notifier_error,
            "error": self.error,
            "cameras": sorted(self.jpeg),
            "view": self.settings.view,
            "camera_target": list(self.camera_target),
            "thermal": self.thermal_stats(),
            "thermal_frames": self.thermal_frames,
            "link_lost": self.link.sequence.lost if hasattr(self.link.sequence, "lost") else 0,
            "link": self.link_state(),
            "bad_messages": self.bad_messages,
            "keys_expired": self.keys_expired,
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
