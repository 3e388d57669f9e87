"""The robot link: ZeroMQ multipart messages between a robot agent and its clients.

Every message is `[header]` or `[header, payload]`: the header a UTF-8 JSON object of at
most `MAX_HEADER_BYTES`, the payload raw bytes (an encoded image) of at most
`MAX_PAYLOAD_BYTES`. Header fields every message has: `v` (`PROTOCOL_VERSION`), `type`,
`seq` (a counter per sender and type, from 0), `t` (the sender's clock, s). By type:

- `frame` (robot -> client): `camera`, `frame` (index), `capture_t`, `encoding` ("jpeg" or
  "png"), `width`, `height`, and for a thermal camera `scale_c` ([low, high] degrees C of
  grey 0 and 255, see `visavoid.robot.thermal`); the payload is the encoded image (colour,
  or one grey channel). Each camera is its own sequence.
- `telemetry` (robot -> client): `readings` (name -> number, e.g. temperature_c),
  `executed` (the command the motors run, or null), `battery_v` (or null).
- `command` (client -> robot): `session` (hex id of the client run), `kind` ("velocity"
  with `v_m_s`, `w_rad_s`; "keys" with `keys`, a string of W/A/S/D; "manoeuvre" with
  `manoeuvre`; "stop"; "camera" with `pan_deg`, `tilt_deg` for the pan/tilt mount;
  "capture" with `width`, `height`, `grayscale`, `fps` for the frames sent), `issued_t`.
  The watchdog is fed by motion commands only (velocity, keys, manoeuvre, stop).

Commands are authenticated before they are obeyed. With a shared token each command carries
`mac`, an HMAC-SHA256 (hex) of the header without `mac` (canonical JSON) and the payload;
a command replayed within its session (a `seq` not above the last accepted one) or from an
earlier session is rejected. With CurveZMQ (`make_keys`, `visavoid keys`) the sockets are
encrypted and only clients holding an allowed key get through. A link binds 127.0.0.1 by
default and refuses to bind any other address without a token or keys.

The robot side (`AgentLink`) publishes frames and telemetry on PUB at `port` and pulls
commands on PULL at `port + 1`; the client side (`ClientLink`) subscribes and pushes.
ZeroMQ reconnects by itself when a peer comes back. A rejected message is logged with its
reason (logger `visavoid.link`) and counted in `AgentLink.rejected`; `recv_command` returns
only valid, authenticated commands.

>>> header, payload = encode_frame(np.zeros((4, 6, 3), np.uint8), camera="front", frame=7,
...                                capture_t=1.5, seq=0, encoding="png")
>>> msg = decode([header, payload])
>>> msg.type, msg.header["frame"], msg.image().shape
('frame', 7, (4, 6, 3))
"""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
import json
import logging
import math
import secrets
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlparse

import numpy as np

from visavoid.errors import VisavoidError

PROTOCOL_VERSION = 1
MAX_HEADER_BYTES = 4096
MAX_PAYLOAD_BYTES = 4 * 1024 * 1024
TYPES = ("frame", "telemetry", "command")
COMMAND_KINDS = ("velocity", "keys", "manoeuvre", "stop", "camera", "capture")
#: the largest pan or tilt angle a camera command may carry, degrees (the mount clips further)
MAX_CAMERA_DEG = 180.0
#: the capture settings a client may ask for: frame size, px, and frames per second
CAPTURE_SIZE_PX, CAPTURE_FPS = (16, 1920), (0.5, 120.0)
ENCODINGS = ("jpeg", "png")
#: the largest magnitudes a velocity command may carry (a robot clamps to its own limits)
MAX_V_M_S, MAX_W_RAD_S = 5.0, 10.0
DEFAULT_PORT = 5555

log = logging.getLogger("visavoid.link")


class LinkError(VisavoidError, ValueError):
    """A link message is malformed, unauthenticated or not allowed; or a bad link setting."""


@dataclass(frozen=True)
class Message:
    """A decoded link message.

    Attributes:
        type: "frame", "telemetry" or "command".
        header: the JSON header (validated).
        payload: the bytes after the header (b"" when none).
    """

    type: str
    header: dict
    payload: bytes = b""

    @property
    def seq(self) -> int:
        return self.header["seq"]

    def image(self) -> np.ndarray:
        """The frame's image, (H, W, 3) uint8 RGB (LinkError when it does not decode)."""
        import cv2

        if self.type != "frame":
            raise LinkError(f"A {self.type} message has no image.")
        raw = np.frombuffer(self.payload, np.uint8)
        bgr = cv2.imdecode(raw, cv2.IMREAD_COLOR) if raw.size else None
        h = self.header
        if bgr is None or bgr.shape[:2] != (h["height"], h["width"]):
            raise LinkError(
                f"Frame {h['frame']} of camera {h['camera']!r}: the payload is not a "
                f"{h['width']}x{h['height']} {h['encoding']} image."
            )
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


# ------------------------------------------------------------------------ encoding
def _header_bytes(header: dict) -> bytes:
    return json.dumps(header, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def _mac(token: str, header: dict, payload: bytes) -> str:
    body = {k: v for k, v in header.items() if k != "mac"}
    return hmac.new(token.encode(), _header_bytes(body) + payload, hashlib.sha256).hexdigest()


def encode_frame(
    image: np.ndarray,
    *,
    camera: str,
    frame: int,
    capture_t: float,
    seq: int,
    encoding: str = "jpeg",
    quality: int = 85,
    scale_c: tuple[float, float] | None = None,
) -> list[bytes]:
    """`[header, payload]` of one camera frame ((H, W, 3) uint8 RGB, or (H, W) uint8 grey,
    sent as one channel); `scale_c` marks a thermal frame (see the module docstring)."""
    import cv2

    image = np.asarray(image)
    grey = image.ndim == 2
    if image.dtype != np.uint8 or not (grey or (image.ndim == 3 and image.shape[2] == 3)):
        raise LinkError(f"A frame must be an (H, W, 3) uint8 RGB or (H, W) uint8 grey image; "
                        f"got {image.dtype} {image.shape}.")  # fmt: skip
    if encoding not in ENCODINGS:
        raise LinkError(f"Frame encoding must be one of {ENCODINGS}; got {encoding!r}.")
    bgr = image if grey else cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)] if encoding == "jpeg" else []
    ok, buf = cv2.imencode(".jpg" if encoding == "jpeg" else ".png", bgr, params)
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
        raise LinkError("OpenCV could not encode the frame.")
    header = {
        "v": PROTOCOL_VERSION,
        "type": "frame",
        "seq": int(seq),
        "t": time.time(),
        "camera": str(camera),
        "frame": int(frame),
        "capture_t": float(capture_t),
        "encoding": encoding,
        "width": int(image.shape[1]),
        "height": int(image.shape[0]),
    }
    if scale_c is not None:
        header["scale_c"] = [float(scale_c[0]), float(scale_c[1])]
        _check_scale(header["scale_c"])
    return [_header_bytes(header), buf.tobytes()]


def encode_telemetry(
    readings: dict, *, seq: int, executed: dict | None = None, battery_v: float | None = None
) -> list[bytes]:
    """`[header]` of one telemetry message."""
    header = {
        "v": PROTOCOL_VERSION,
        "type": "telemetry",
        "seq": int(seq),
        "t": time.time(),
        "readings": {str(k): float(v) for k, v in readings.items()},
        "executed": executed,
        "battery_v": None if battery_v is None else float(battery_v),
    }
    return [_header_bytes(header)]


def encode_command(
    kind: str,
    *,
    seq: int,
    session: str,
    token: str | None = None,
    issued_t: float | None = None,
    **fields,
) -> list[bytes]:
    """`[header]` of one command, signed with `token` when given.

    `kind` "velocity" takes `v_m_s` and `w_rad_s`; "keys" takes `keys` (e.g. "WA");
    "manoeuvre" takes `manoeuvre`; "stop" nothing; "camera" `pan_deg` and `tilt_deg`;
    "capture" `width`, `height`, `grayscale` and `fps`.
    """
    now = time.time()
    header = {
        "v": PROTOCOL_VERSION,
        "type": "command",
        "seq": int(seq),
        "t": now,
        "session": session,
        "kind": kind,
        "issued_t": now if issued_t is None else float(issued_t),
        **fields,
    }
    _check_command(header)
    if token is not None:
        header["mac"] = _mac(token, header, b"")
    return [_header_bytes(header)]


# ------------------------------------------------------------------------ decoding
def _need(header: dict, name: str, kinds, what: str) -> object:
    if name not in header:
        raise LinkError(f"A {header.get('type')} message needs {name!r} ({what}); it is missing.")
    value = header[name]
    if not isinstance(value, kinds) or isinstance(value, bool):
        raise LinkError(
            f"The {name!r} field of a {header.get('type')} message must be {what}; got "
            f"{type(value).__name__}."
        )
    if isinstance(value, float) and not math.isfinite(value):
        raise LinkError(f"The {name!r} field must be finite; got {value}.")
    return value


def _check_scale(scale) -> None:
    if not (
        isinstance(scale, list)
        and len(scale) == 2
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in scale)
        and all(math.isfinite(v) and -273.15 <= v <= 2000.0 for v in scale)
        and scale[0] < scale[1]
    ):
        raise LinkError(
            "A thermal frame's 'scale_c' must be [low, high] degrees C, finite, within "
            f"[-273.15, 2000], low < high; got {scale!r}."
        )


def _check_command(h: dict) -> None:
    session = _need(h, "session", str, "a hex session id")
    if not (1 <= len(session) <= 64 and all(c in "0123456789abcdef" for c in session)):
        raise LinkError("The 'session' of a command must be 1-64 lower-case hex digits.")
    _need(h, "issued_t", (int, float), "a time, s")
    kind = _need(h, "kind", str, f"one of {COMMAND_KINDS}")
    if kind not in COMMAND_KINDS:
        raise LinkError(f"Unknown command kind {kind!r}; expected one of {COMMAND_KINDS}.")
    allowed = {"v", "type", "seq", "t", "session", "kind", "issued_t", "mac"}
    if kind == "velocity":
        v = _need(h, "v_m_s", (int, float), "a speed, m/s")
        w = _need(h, "w_rad_s", (int, float), "a yaw rate, rad/s")
        if abs(v) > MAX_V_M_S or abs(w) > MAX_W_RAD_S:
            raise LinkError(
                f"Velocity command out of range: |v| <= {MAX_V_M_S} m/s and |w| <= "
                f"{MAX_W_RAD_S} rad/s; got {v}, {w}."
            )
        allowed |= {"v_m_s", "w_rad_s"}
    elif kind == "keys":
        keys = _need(h, "keys", str, "a string of W, A, S, D")
        if len(keys) > 4 or set(keys) - set("WASD") or len(set(keys)) != len(keys):
            raise LinkError(f"'keys' must be distinct letters of W, A, S, D; got {keys!r}.")
        allowed.add("keys")
    elif kind == "manoeuvre":
        from visavoid.robot.interfaces import MANOEUVRES

        name = _need(h, "manoeuvre", str, f"one of {MANOEUVRES}")
        if name not in MANOEUVRES:
            raise LinkError(f"Unknown manoeuvre {name!r}; expected one of {MANOEUVRES}.")
        allowed.add("manoeuvre")
    elif kind == "camera":
        for name in ("pan_deg", "tilt_deg"):
            angle = _need(h, name, (int, float), "an angle, degrees")
            if abs(angle) > MAX_CAMERA_DEG:
                raise LinkError(f"'{name}' must be within +-{MAX_CAMERA_DEG} degrees; got {angle}.")
        allowed |= {"pan_deg", "tilt_deg"}
    elif kind == "capture":
        lo, hi = CAPTURE_SIZE_PX
        for name in ("width", "height"):
            size = _need(h, name, int, "a size, px")
            if not lo <= size <= hi:
                raise LinkError(f"Capture '{name}' must be {lo}-{hi} px; got {size}.")
        gray = h.get("grayscale")
        if not isinstance(gray, bool):
            raise LinkError("A capture command needs 'grayscale', true or false.")
        fps = _need(h, "fps", (int, float), "frames per second")
        if not CAPTURE_FPS[0] <= fps <= CAPTURE_FPS[1]:
            raise LinkError(f"Capture 'fps' must be in {list(CAPTURE_FPS)}; got {fps}.")
        allowed |= {"width", "height", "grayscale", "fps"}
    extra = set(h) - allowed
    if extra:
        raise LinkError(f"A {kind} command has unexpected fields {sorted(extra)}.")


def decode(parts, *, expect: str | None = None) -> Message:
    """Validate a received multipart message and return it (LinkError names the problem).

    Args:
        parts: the frames of the multipart message (bytes).
        expect: the one type allowed here, or None for any.
    """
    if not isinstance(parts, (list, tuple)) or not 1 <= len(parts) <= 2:
        n = len(parts) if isinstance(parts, (list, tuple)) else "?"
        raise LinkError(f"A link message has 1 or 2 parts (header, payload); got {n}.")
    raw = parts[0]
    if not isinstance(raw, (bytes, bytearray, memoryview)):
        raise LinkError("The header part must be bytes.")
    raw = bytes(raw)
    if len(raw) > MAX_HEADER_BYTES:
        raise LinkError(f"Header of {len(raw)} bytes; at most {MAX_HEADER_BYTES} are allowed.")
    try:
        header = json.loads(raw.decode("utf-8"), parse_constant=_reject_constant)
    except (UnicodeDecodeError, ValueError) as exc:
        raise LinkError(f"The header is not UTF-8 JSON ({exc}).") from None
    if not isinstance(header, dict):
        raise LinkError(f"The header must be a JSON object; got {type(header).__name__}.")
    if header.get("v") != PROTOCOL_VERSION:
        raise LinkError(
            f"Protocol version {header.get('v')!r}; this visavoid speaks version "
            f"{PROTOCOL_VERSION}: run the same visavoid on both ends."
        )
    kind = header.get("type")
    if kind not in TYPES:
        raise LinkError(f"Unknown message type {kind!r}; expected one of {TYPES}.")
    if expect is not None and kind != expect:
        raise LinkError(f"Expected a {expect} message here; got a {kind} message.")
    seq = _need(header, "seq", int, "an integer >= 0")
    if seq < 0 or seq >= 2**53:
        raise LinkError(f"'seq' must be in [0, 2**53); got {seq}.")
    _need(header, "t", (int, float), "a time, s")
    payload = bytes(parts[1]) if len(parts) == 2 else b""
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise LinkError(f"Payload of {len(payload)} bytes; at most {MAX_PAYLOAD_BYTES}.")
    if kind == "frame":
        _need(header, "camera", str, "a camera name")
        frame = _need(header, "frame", int, "a frame index")
        _need(header, "capture_t", (int, float), "a capture time, s")
        enc = _need(header, "encoding", str, f"one of {ENCODINGS}")
        w = _need(header, "width", int, "a width, px")
        h = _need(header, "height", int, "a height, px")
        if enc not in ENCODINGS or frame < 0 or not (1 <= w <= 8192 and 1 <= h <= 8192):
            raise LinkError(
                f"Bad frame header: encoding {enc!r} (one of {ENCODINGS}), frame {frame} "
                f"(>= 0), size {w}x{h} (1-8192 px)."
            )
        if not payload:
            raise LinkError("A frame message needs its image as the second part.")
        if "scale_c" in header:
            _check_scale(header["scale_c"])
    elif kind == "telemetry":
        readings = _need(header, "readings", dict, "an object of numbers")
        for name, value in readings.items():
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise LinkError(f"Telemetry reading {name!r} must be a number.")
        battery = header.get("battery_v")
        if battery is not None and (
            not isinstance(battery, (int, float)) or isinstance(battery, bool)
        ):
            raise LinkError("Telemetry 'battery_v' must be a number or null.")
        if len(parts) != 1:
            raise LinkError("A telemetry message has no payload.")
    else:
        _check_command(header)
        if len(parts) != 1:
            raise LinkError("A command message has no payload.")
    return Message(kind, header, payload)


def _reject_constant(name: str):
    raise ValueError(f"{name} is not allowed")


# ------------------------------------------------------------------------ sequences
class SequenceCheck:
    """Notices lost, repeated and reordered messages from their sequence numbers.

    `check(msg)` returns "ok", "gap" (messages were lost before this one: `lost` grows by
    how many), or "late" (a repeat or an older message than one already seen).

    >>> check = SequenceCheck()
    >>> [check.check_seq("frame", s) for s in (0, 1, 3, 2)], check.lost, check.late
    (['ok', 'ok', 'gap', 'late'], 1, 1)
    """

    def __init__(self) -> None:
        self.last: dict[str, int] = {}
        self.lost = 0
        self.late = 0
        self.received = 0

    def check(self, msg: Message) -> str:
        stream = msg.type + ":" + str(msg.header.get("camera", ""))
        return self.check_seq(stream, msg.seq)

    def check_seq(self, stream: str, seq: int) -> str:
        self.received += 1
        last = self.last.get(stream)
        if last is not None and seq <= last:
            self.late += 1
            return "late"
        self.last[stream] = seq
        if last is not None and seq > last + 1:
            self.lost += seq - last - 1
            return "gap"
        if last is None and seq > 0:
            self.lost += seq
            return "gap"
        return "ok"


# ------------------------------------------------------------------------ endpoints
def _endpoints(address: str, *, bind: bool, authenticated: bool) -> tuple[str, str]:
    """(PUB/SUB endpoint, PUSH/PULL endpoint) for `tcp://HOST:PORT`."""
    url = urlparse(address)
    if url.scheme != "tcp" or url.hostname is None or url.port is None:
        raise LinkError(
            f"Link address {address!r}: give tcp://HOST:PORT, e.g. tcp://127.0.0.1:{DEFAULT_PORT}."
        )
    if not 1 <= url.port <= 65534:
        raise LinkError(f"Link port {url.port}: give 1-65534 (the link also uses port + 1).")
    host = url.hostname
    if bind and not authenticated:
        try:
            loopback = host == "localhost" or ipaddress.ip_address(host).is_loopback
        except ValueError:
            loopback = False
        if not loopback:
            raise LinkError(
                f"Refusing to bind {host} without authentication: pass a token or CurveZMQ "
                "keys (`visavoid keys`), or bind 127.0.0.1."
            )
    shown = f"[{host}]" if ":" in host else host
    return f"tcp://{shown}:{url.port}", f"tcp://{shown}:{url.port + 1}"


def free_address(host: str = "127.0.0.1") -> str:
    """`tcp://HOST:PORT` with PORT and PORT + 1 free now (for tests, benchmarks and a quick
    local agent; another program may still take them before they are bound)."""
    import socket

    for _ in range(100):
        with socket.socket() as first:
            first.bind((host, 0))
            port = first.getsockname()[1]
        if port >= 65534:
            continue
        with socket.socket() as second:
            try:
                second.bind((host, port + 1))
            except OSError:
                continue
        return f"tcp://{host}:{port}"
    raise LinkError(f"Found no two free neighbouring ports on {host}.")


def make_keys(folder) -> dict[str, Path]:
    """Write CurveZMQ key pairs for the robot ("server") and one client into `folder`.

    Returns:
        {"server": server.key_secret, "client": client.key_secret, "server_public":
        server.key, "client_public": client.key} paths. Secret files are readable by
        their owner only.
    """
    import zmq.auth

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = {}
    for name in ("server", "client"):
        public, secret = zmq.auth.create_certificates(str(folder), name)
        Path(secret).chmod(0o600)
        out[name], out[f"{name}_public"] = Path(secret), Path(public)
    return out


def _load_keys(path) -> tuple[bytes, bytes | None]:
    import zmq.auth

    path = Path(path)
    if not path.is_file():
        raise LinkError(f"Key file {path} not found: make keys with `visavoid keys --out DIR`.")
    try:
        return zmq.auth.load_certificate(str(path))
    except (ValueError, OSError) as exc:
        raise LinkError(f"{path} is not a CurveZMQ key file ({exc}).") from None


class AgentLink:
    """The robot's end: publish frames and telemetry, receive authenticated commands.

    Args:
        address: `tcp://HOST:PORT` to bind (port + 1 is the command port).
        token: shared secret that signs commands (None: no token).
        server_key: path of the robot's CurveZMQ secret key file (`make_keys`), or None.
        client_keys: folder of allowed clients' public key files (with `server_key`).
        max_age_s: commands issued longer ago than this (by this machine's clock) are
            rejected as stale, s; None turns the check off (robot and client clocks not in
            step). One client drives at a time: a command from a new session ends the
            previous one, whose later commands are rejected.

    Attributes:
        rejected: reason -> count of rejected messages.
        accepted: commands returned by `recv_command`.
    """

    def __init__(
        self,
        address: str = f"tcp://127.0.0.1:{DEFAULT_PORT}",
        *,
        token: str | None = None,
        server_key=None,
        client_keys=None,
        max_age_s: float | None = 2.0,
    ):
        import zmq

        if token is not None and len(token) < 16:
            raise LinkError(
                "A link token must have at least 16 characters; make one with "
                "`python -c 'import secrets; print(secrets.token_hex(16))'`."
            )
        pub, pull = _endpoints(
            address, bind=True, authenticated=token is not None or server_key is not None
        )
        self.token, self.max_age_s = token, max_age_s
        self.ctx = zmq.Context()
        self._auth = None
        self.pub, self.pull = self.ctx.socket(zmq.PUB), self.ctx.socket(zmq.PULL)
        for sock in (self.pub, self.pull):
            sock.setsockopt(zmq.LINGER, 0)
            sock.setsockopt(zmq.MAXMSGSIZE, MAX_HEADER_BYTES + MAX_PAYLOAD_BYTES + 1024)
        self.pull.setsockopt(zmq.RCVHWM, 1000)
        if server_key is not None:
            from zmq.auth.thread import ThreadAuthenticator

            public, secret = _load_keys(server_key)
            if secret is None:
                raise LinkError(f"{server_key} holds no secret key; pass the .key_secret file.")
            if client_keys is None or not Path(client_keys).is_dir():
                raise LinkError("With a server key, pass client_keys: the folder of the "
                                "allowed clients' public keys.")  # fmt: skip
            self._auth = ThreadAuthenticator(self.ctx)
            self._auth.start()
            self._auth.configure_curve(domain="*", location=str(client_keys))
            for sock in (self.pub, self.pull):
                sock.curve_secretkey, sock.curve_publickey = secret, public
                sock.curve_server = True
        self.pub.bind(pub)
        self.pull.bind(pull)
        self._seq: Counter = Counter()
        self._session: str | None = None
        self._session_seq = -1
        self._old_sessions: set[str] = set()
        self.rejected: Counter = Counter()
        self.accepted = 0

    def _next(self, kind: str) -> int:
        seq = self._seq[kind]
        self._seq[kind] += 1
        return seq

    def send_frame(self, image, *, camera: str, frame: int, capture_t: float, **kw) -> None:
        """Publish one camera frame (dropped, not queued without bound, when clients lag)."""
        parts = encode_frame(
            image,
            camera=camera,
            frame=frame,
            capture_t=capture_t,
            seq=self._next(f"frame:{camera}"),
            **kw,
        )
        self.pub.send_multipart(parts, copy=False)

    def send_telemetry(self, readings: dict, **kw) -> None:
        self.pub.send_multipart(encode_telemetry(readings, seq=self._next("telemetry"), **kw))

    def recv_command(self, timeout_s: float = 0.0) -> Message | None:
        """The next valid, authenticated command within `timeout_s`, or None.

        Every invalid message met on the way is rejected: logged and counted, never obeyed.
        """
        import zmq

        deadline = time.monotonic() + timeout_s
        while True:
            left = max(0.0, deadline - time.monotonic())
            if not self.pull.poll(int(left * 1000)):
                return None
            parts = self.pull.recv_multipart(zmq.NOBLOCK)
            try:
                msg = decode(parts, expect="command")
                self._authenticate(msg)
            except LinkError as exc:
                reason = str(exc).split(";")[0][:80]
                self.rejected[reason] += 1
                log.warning("rejected a command: %s", exc)
                continue
            self.accepted += 1
            return msg

    def _authenticate(self, msg: Message) -> None:
        h = msg.header
        if self.token is not None:
            mac = h.get("mac")
            if not isinstance(mac, str) or not hmac.compare_digest(
                mac, _mac(self.token, h, msg.payload)
            ):
                raise LinkError("The command's signature is missing or wrong (token mismatch).")
        if self.max_age_s is not None and abs(time.time() - h["issued_t"]) > self.max_age_s:
            raise LinkError(f"The command was issued more than {self.max_age_s} s ago (stale).")
        session = h["session"]
        if session in self._old_sessions:
            raise LinkError("The command belongs to an earlier session (replayed).")
        if session != self._session:
            if self._session is not None:
                self._old_sessions.add(self._session)
            self._session, self._session_seq = session, -1
        if h["seq"] <= self._session_seq:
            raise LinkError("The command's seq is not above the last one accepted (replayed).")
        self._session_seq = h["seq"]

    def close(self) -> None:
        if self._auth is not None:
            self._auth.stop()
        self.pub.close()
        self.pull.close()
        self.ctx.term()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class ClientLink:
    """A client's end (UI, RemoteRobot): receive frames and telemetry, send commands.

    Args:
        address: the agent's `tcp://HOST:PORT`.
        token: the agent's shared token, or None.
        server_public: path of the robot's public key file (CurveZMQ), or None.
        client_key: path of this client's secret key file (CurveZMQ), or None.
    """

    def __init__(
        self,
        address: str = f"tcp://127.0.0.1:{DEFAULT_PORT}",
        *,
        token: str | None = None,
        server_public=None,
        client_key=None,
    ):
        import zmq

        sub, push = _endpoints(address, bind=False, authenticated=True)
        self.token = token
        self.ctx = zmq.Context()
        self.sub, self.push = self.ctx.socket(zmq.SUB), self.ctx.socket(zmq.PUSH)
        for sock in (self.sub, self.push):
            sock.setsockopt(zmq.LINGER, 0)
            sock.setsockopt(zmq.RECONNECT_IVL, 100)
            sock.setsockopt(zmq.RECONNECT_IVL_MAX, 1000)
        self.sub.setsockopt(zmq.MAXMSGSIZE, MAX_HEADER_BYTES + MAX_PAYLOAD_BYTES + 1024)
        self.sub.setsockopt(zmq.RCVHWM, 100_000)
        self.push.setsockopt(zmq.SNDHWM, 100)
        if (server_public is None) != (client_key is None):
            raise LinkError("CurveZMQ needs both server_public and client_key (or neither).")
        if server_public is not None:
            server, _ = _load_keys(server_public)
            public, secret = _load_keys(client_key)
            if secret is None:
                raise LinkError(f"{client_key} holds no secret key; pass the .key_secret file.")
            for sock in (self.sub, self.push):
                sock.curve_serverkey, sock.curve_publickey = server, public
                sock.curve_secretkey = secret
        self.sub.setsockopt(zmq.SUBSCRIBE, b"")
        self.sub.connect(sub)
        self.push.connect(push)
        self.session = secrets.token_hex(8)
        self._seq = 0
        self.sequence = SequenceCheck()
        self.rejected: Counter = Counter()

    def send_command(self, kind: str, **fields) -> None:
        """Send one command (signed with the token), without blocking when the agent is
        away (then the command is dropped: a watchdog on the robot stops it)."""
        import zmq

        parts = encode_command(kind, seq=self._seq, session=self.session, token=self.token,
                               **fields)  # fmt: skip
        self._seq += 1
        try:
            self.push.send_multipart(parts, zmq.NOBLOCK)
        except zmq.Again:
            log.warning("command %s dropped: the agent is not reachable", kind)

    def recv(self, timeout_s: float = 0.0) -> Message | None:
        """The next valid frame or telemetry message within `timeout_s`, or None; its
        sequence number is checked (`sequence.lost`, `sequence.late`)."""
        import zmq

        deadline = time.monotonic() + timeout_s
        while True:
            left = max(0.0, deadline - time.monotonic())
            if not self.sub.poll(int(left * 1000)):
                return None
            parts = self.sub.recv_multipart(zmq.NOBLOCK)
            try:
                msg = decode(parts)
                if msg.type == "command":
                    raise LinkError("A robot does not send commands.")
            except LinkError as exc:
                self.rejected[str(exc)[:80]] += 1
                log.warning("rejected a message from the robot: %s", exc)
                continue
            self.sequence.check(msg)
            return msg

    def close(self) -> None:
        self.sub.close()
        self.push.close()
        self.ctx.term()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = [
    "COMMAND_KINDS",
    "DEFAULT_PORT",
    "MAX_CAMERA_DEG",
    "MAX_HEADER_BYTES",
    "MAX_PAYLOAD_BYTES",
    "PROTOCOL_VERSION",
    "AgentLink",
    "ClientLink",
    "LinkError",
    "Message",
    "SequenceCheck",
    "decode",
    "encode_command",
    "encode_frame",
    "encode_telemetry",
    "free_address",
    "make_keys",
]
