"""The robot link: ZeroMQ multipart messages between a robot agent and its clients.

A message is `[header]`, `[header, payload]`, or, signed, `[header, payload, mac]` (the
payload then b"" when there is none). The header is a UTF-8 JSON object of at most
`MAX_HEADER_BYTES`, nested at most `MAX_DEPTH` deep, with integers of at most
`MAX_INT_DIGITS` digits and finite numbers only; the payload raw bytes (an encoded image) of
at most `MAX_PAYLOAD_BYTES`; `mac` the 32-byte HMAC-SHA256, keyed with the shared token, of
`MAC_DOMAIN`, the header's length (4 bytes, big-endian), the raw header bytes and the raw
payload bytes. Header fields every message has: `v` (`PROTOCOL_VERSION`), `type`, `seq` (a
counter per sender and type, from 0), `t` (the sender's clock, s). By type:

- `frame` (robot -> client): `camera`, `frame` (index), `capture_t`, `encoding` ("jpeg" or
  "png"), `width`, `height`, and for a thermal camera `scale_c` ([low, high] degrees C of
  grey 0 and 255, see `visavoid.robot.thermal`); the payload is the encoded image (colour,
  or one grey channel). Each camera is its own sequence.
- `telemetry` (robot -> client): `readings` (name -> number, e.g. temperature_c),
  `executed` (the command the motors run: name -> number or null; or null), `battery_v`
  (or null).
- `session` (robot -> client): `session` (hex id of the client session now in control),
  `previous` (the session it replaced, or null). Sent when a session takes over, and again
  about once a second with the telemetry while it drives.
- `command` (client -> robot): `session` (hex id of the client run), `kind` ("velocity"
  with `v_m_s`, `w_rad_s`; "keys" with `keys`, a string of W/A/S/D; "manoeuvre" with
  `manoeuvre`; "stop"; "release" (stop, and end this session so that another client may
  drive at once); "camera" with `pan_deg`, `tilt_deg` for the pan/tilt mount; "capture"
  with `width`, `height`, `grayscale`, `fps` for the frames sent), `issued_t`. The watchdog
  is fed by motion commands only (velocity, keys, manoeuvre, stop, release).

Authentication comes before decoding: with a token the signature is checked on the raw bytes
(`hmac.compare_digest`) before the header is parsed, so an unsigned stranger's bytes never
reach the JSON decoder. An agent with a token accepts only signed commands and signs all it
publishes (frames, telemetry, session notices); a client with a token signs its commands and
accepts only signed messages (with CurveZMQ keys as well, a signature is checked when there
is one). The token signs, it does not encrypt: anyone who reaches the ports can watch the
video and telemetry. With CurveZMQ (`make_keys`, `visavoid keys`) the sockets are encrypted
and only clients holding an allowed key get through. A command replayed within its session
(a `seq` not above the last accepted one), from an earlier session, or issued more than
`max_age_s` ago is rejected. One client drives at a time: with a token or keys a new
session takes over (and the agent tells the others with a `session` notice); without
authentication the agent cannot tell clients apart, so a new session is refused while the
current one is active (it sent a command within `session_idle_s`) and has not released. A
link binds 127.0.0.1 by default and refuses to bind any other address without a token or
keys.

The robot side (`AgentLink`) publishes frames and telemetry on PUB at `port` and pulls
commands on PULL at `port + 1`; the client side (`ClientLink`) subscribes and pushes.
ZeroMQ reconnects by itself when a peer comes back. A rejected message is counted in
`AgentLink.rejected` and logged (logger `visavoid.link`, at most one line a second, with
the number of rejections not logged since); `recv_command` returns only valid,
authenticated commands.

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
import re
import secrets
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlparse

import numpy as np

from visavoid.errors import VisavoidError

PROTOCOL_VERSION = 2
MAX_HEADER_BYTES = 4096
MAX_PAYLOAD_BYTES = 4 * 1024 * 1024
#: the deepest nesting of objects and arrays a header may have (telemetry needs 2)
MAX_DEPTH = 4
#: the most digits an integer in a header may have (2**53 has 16)
MAX_INT_DIGITS = 18
#: what every signature starts with: the protocol it belongs to
MAC_DOMAIN = b"visavoid-link-v2\x00"
MAC_BYTES = 32
TYPES = ("frame", "telemetry", "session", "command")
COMMAND_KINDS = ("velocity", "keys", "manoeuvre", "stop", "release", "camera", "capture")
#: the largest pan or tilt angle a camera command may carry, degrees (the mount clips further)
MAX_CAMERA_DEG = 180.0
#: the capture settings a client may ask for: frame size, px, and frames per second
CAPTURE_SIZE_PX, CAPTURE_FPS = (16, 1920), (0.5, 120.0)
ENCODINGS = ("jpeg", "png")
#: the largest magnitudes a velocity command may carry (a robot clamps to its own limits)
MAX_V_M_S, MAX_W_RAD_S = 5.0, 10.0
DEFAULT_PORT = 5555
#: how many different rejection reasons `rejected` keeps apart (the rest count as "other")
MAX_REASONS = 100

log = logging.getLogger("visavoid.link")


class LinkError(VisavoidError, ValueError):
    """A link message is malformed, unauthenticated or not allowed; or a bad link setting."""


@dataclass(frozen=True)
class Message:
    """A decoded link message.

    Attributes:
        type: "frame", "telemetry", "session" or "command".
        header: the JSON header (validated).
        payload: the bytes after the header (b"" when none).
        signed: whether a signature came with it and was checked against the token.
    """

    type: str
    header: dict
    payload: bytes = b""
    signed: bool = False

    @property
    def seq(self) -> int:
        return self.header["seq"]

    def image(self) -> np.ndarray:
        """The frame's image, (H, W, 3) uint8 RGB (LinkError when it does not decode)."""
        import cv2

        if self.type != "frame":
            raise LinkError(f"A {self.type} message has no image.")
        raw = np.frombuffer(self.payload, np.uint8)
        try:
            bgr = cv2.imdecode(raw, cv2.IMREAD_COLOR) if raw.size else None
        except cv2.error:
            bgr = None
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


def _mac(token: str, header: bytes, payload: bytes) -> bytes:
    """The signature of one message's raw header and payload bytes."""
    mac = hmac.new(token.encode(), MAC_DOMAIN, hashlib.sha256)
    mac.update(len(header).to_bytes(4, "big"))
    mac.update(header)
    mac.update(payload)
    return mac.digest()


def _parts(header: dict, payload: bytes | None, token: str | None) -> list[bytes]:
    """The multipart message of a header and payload, signed when a token is given."""
    raw = _header_bytes(header)
    if token is not None:
        body = b"" if payload is None else payload
        return [raw, body, _mac(token, raw, body)]
    return [raw] if payload is None else [raw, payload]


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
    token: str | None = None,
) -> list[bytes]:
    """`[header, payload]` of one camera frame ((H, W, 3) uint8 RGB, or (H, W) uint8 grey,
    sent as one channel), `[header, payload, mac]` signed with `token`; `scale_c` marks a
    thermal frame (see the module docstring)."""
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
    return _parts(header, buf.tobytes(), token)


def encode_telemetry(
    readings: dict,
    *,
    seq: int,
    executed: dict | None = None,
    battery_v: float | None = None,
    token: str | None = None,
) -> list[bytes]:
    """`[header]` of one telemetry message (`[header, b"", mac]` signed with `token`)."""
    header = {
        "v": PROTOCOL_VERSION,
        "type": "telemetry",
        "seq": int(seq),
        "t": time.time(),
        "readings": {str(k): float(v) for k, v in readings.items()},
        "executed": executed,
        "battery_v": None if battery_v is None else float(battery_v),
    }
    return _parts(header, None, token)


def encode_session(
    session: str, *, seq: int, previous: str | None = None, token: str | None = None
) -> list[bytes]:
    """`[header]` of a session notice: client session `session` now drives the robot
    (`[header, b"", mac]` signed with `token`)."""
    header = {
        "v": PROTOCOL_VERSION,
        "type": "session",
        "seq": int(seq),
        "t": time.time(),
        "session": session,
        "previous": previous,
    }
    _check_session(header)
    return _parts(header, None, token)


def encode_command(
    kind: str,
    *,
    seq: int,
    session: str,
    token: str | None = None,
    issued_t: float | None = None,
    **fields,
) -> list[bytes]:
    """`[header]` of one command, `[header, b"", mac]` signed with `token` when given.

    `kind` "velocity" takes `v_m_s` and `w_rad_s`; "keys" takes `keys` (e.g. "WA");
    "manoeuvre" takes `manoeuvre`; "stop" and "release" nothing; "camera" `pan_deg` and
    `tilt_deg`; "capture" `width`, `height`, `grayscale` and `fps`.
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
    return _parts(header, None, token)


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


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_hex(value, what: str) -> None:
    if not (
        isinstance(value, str)
        and 1 <= len(value) <= 64
        and all(c in "0123456789abcdef" for c in value)
    ):
        raise LinkError(f"The {what} must be 1-64 lower-case hex digits.")


def _check_scale(scale) -> None:
    if not (
        isinstance(scale, list)
        and len(scale) == 2
        and all(_is_number(v) for v in scale)
        and all(math.isfinite(v) and -273.15 <= v <= 2000.0 for v in scale)
        and scale[0] < scale[1]
    ):
        raise LinkError(
            "A thermal frame's 'scale_c' must be [low, high] degrees C, finite, within "
            f"[-273.15, 2000], low < high; got {scale!r}."
        )


def _check_session(h: dict) -> None:
    _check_hex(h.get("session"), "'session' of a session notice")
    if h.get("previous") is not None:
        _check_hex(h["previous"], "'previous' of a session notice")


def _check_command(h: dict) -> None:
    _need(h, "session", str, "a hex session id")
    _check_hex(h["session"], "'session' of a command")
    _need(h, "issued_t", (int, float), "a time, s")
    kind = _need(h, "kind", str, f"one of {COMMAND_KINDS}")
    if kind not in COMMAND_KINDS:
        raise LinkError(f"Unknown command kind {kind!r}; expected one of {COMMAND_KINDS}.")
    allowed = {"v", "type", "seq", "t", "session", "kind", "issued_t"}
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
        raise LinkError(f"A {kind} command has unexpected fields {sorted(extra)[:5]}.")


#: escapes, quotes and brackets: the tokens that decide how deep a JSON text nests
_DEPTH_TOKENS = re.compile(rb'\\.|["\[\]{}]', re.DOTALL)


def json_depth(raw: bytes, limit: int | None = None) -> int:
    """How deep the objects and arrays of a JSON text nest (brackets inside strings do not
    count), found in one pass without parsing; for text that is not JSON, at least the
    depth a parser reaches before it fails. With `limit` only the question "deeper than
    `limit`?" is answered exactly: the scan stops as soon as the depth passes it (returning
    limit + 1), and a text of at most `limit` brackets returns their count.

    >>> json_depth(b'{"a": [1, {"b": "[[["}]}'), json_depth(b"[" * 9 + b"]" * 9, limit=4)
    (3, 5)
    """
    brackets = raw.count(b"[") + raw.count(b"{")
    if brackets <= 1 or (limit is not None and brackets <= limit):
        return brackets  # no deeper than the number of brackets
    depth = deepest = 0
    in_string = False
    for token in _DEPTH_TOKENS.finditer(raw):
        c = token.group()
        if c == b'"':
            in_string = not in_string
        elif in_string or len(c) == 2:
            continue
        elif c in (b"[", b"{"):
            depth += 1
            deepest = max(deepest, depth)
            if limit is not None and deepest > limit:
                break
        else:
            depth -= 1
    return deepest


def _parse_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise ValueError(f"an integer of {len(text)} digits (at most {MAX_INT_DIGITS})")
    return int(text)


def _parse_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"the number {text[:20]} is out of range")
    return value


def _reject_constant(name: str):
    raise ValueError(f"{name} is not allowed")


_DECODER = json.JSONDecoder(
    parse_int=_parse_int, parse_float=_parse_float, parse_constant=_reject_constant
)


def _bytes(part, what: str) -> bytes:
    if not isinstance(part, (bytes, bytearray, memoryview)):
        raise LinkError(f"The {what} part must be bytes; got {type(part).__name__}.")
    return bytes(part)


def decode(
    parts,
    *,
    expect: str | None = None,
    token: str | None = None,
    need_mac: bool | None = None,
) -> Message:
    """Check a received multipart message and return it (LinkError names the problem).

    The signature is checked on the raw bytes before the header is parsed; every way a
    header can fail to parse or to be what its type needs is a LinkError.

    Args:
        parts: the frames of the multipart message (bytes).
        expect: the one type allowed here, or None for any.
        token: the shared token the signature is checked with (None: a signature that
            comes along is not checked, there being nothing to check it with).
        need_mac: refuse unsigned messages (default: whenever a token is given).

    Raises:
        LinkError: the message is malformed, too big, too deep, unsigned or wrongly signed.
    """
    if not isinstance(parts, (list, tuple)) or not 1 <= len(parts) <= 3:
        n = len(parts) if isinstance(parts, (list, tuple)) else "?"
        raise LinkError(f"A link message has 1 to 3 parts (header, payload, signature); got {n}.")
    raw = _bytes(parts[0], "header")
    if len(raw) > MAX_HEADER_BYTES:
        raise LinkError(f"Header of {len(raw)} bytes; at most {MAX_HEADER_BYTES} are allowed.")
    payload = _bytes(parts[1], "payload") if len(parts) >= 2 else b""
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise LinkError(f"Payload of {len(payload)} bytes; at most {MAX_PAYLOAD_BYTES}.")
    mac = _bytes(parts[2], "signature") if len(parts) == 3 else None
    if mac is not None and len(mac) != MAC_BYTES:
        raise LinkError(f"A signature has {MAC_BYTES} bytes; got {len(mac)}.")
    if need_mac is None:
        need_mac = token is not None
    signed = False
    if mac is None:
        if need_mac:
            raise LinkError("The message is not signed (the sender has no token, or not this one).")
    elif token is not None:
        if not hmac.compare_digest(mac, _mac(token, raw, payload)):
            raise LinkError("The message's signature is wrong (token mismatch or altered).")
        signed = True
    if json_depth(raw, limit=MAX_DEPTH) > MAX_DEPTH:
        raise LinkError(f"The header nests deeper than {MAX_DEPTH}, the most allowed.")
    try:
        header = _DECODER.decode(raw.decode("utf-8"))
    except (RecursionError, UnicodeDecodeError, ValueError, TypeError, OverflowError) as exc:
        raise LinkError(f"The header is not UTF-8 JSON ({str(exc)[:100]}).") from None
    if not isinstance(header, dict):
        raise LinkError(f"The header must be a JSON object; got {type(header).__name__}.")
    try:
        kind = _check_header(header, expect, len(parts), payload)
    except LinkError:
        raise
    except Exception as exc:  # the trust boundary: nothing else may escape
        raise LinkError(f"The header is malformed ({type(exc).__name__}).") from None
    return Message(kind, header, payload, signed)


def _check_header(header: dict, expect: str | None, n_parts: int, payload: bytes) -> str:
    if header.get("v") != PROTOCOL_VERSION:
        version = header.get("v")
        shown = repr(version)[:20] if _is_number(version) or isinstance(version, str) else "?"
        raise LinkError(
            f"Protocol version {shown}; this visavoid speaks version "
            f"{PROTOCOL_VERSION}: run the same visavoid on both ends."
        )
    kind = header.get("type")
    if kind not in TYPES:
        shown = repr(kind)[:30] if isinstance(kind, str) else type(kind).__name__
        raise LinkError(f"Unknown message type {shown}; expected one of {TYPES}.")
    if expect is not None and kind != expect:
        raise LinkError(f"Expected a {expect} message here; got a {kind} message.")
    seq = _need(header, "seq", int, "an integer >= 0")
    if seq < 0 or seq >= 2**53:
        raise LinkError(f"'seq' must be in [0, 2**53); got {seq}.")
    _need(header, "t", (int, float), "a time, s")
    if kind != "frame" and payload:
        raise LinkError(f"A {kind} message has no payload.")
    if kind == "frame":
        _need(header, "camera", str, "a camera name")
        frame = _need(header, "frame", int, "a frame index")
        _need(header, "capture_t", (int, float), "a capture time, s")
        enc = _need(header, "encoding", str, f"one of {ENCODINGS}")
        w = _need(header, "width", int, "a width, px")
        h = _need(header, "height", int, "a height, px")
        if enc not in ENCODINGS or frame < 0 or not (1 <= w <= 8192 and 1 <= h <= 8192):
            raise LinkError(
                f"Bad frame header: encoding {enc[:10]!r} (one of {ENCODINGS}), frame "
                f"{frame} (>= 0), size {w}x{h} (1-8192 px)."
            )
        if not payload:
            raise LinkError("A frame message needs its image as the second part.")
        if "scale_c" in header:
            _check_scale(header["scale_c"])
    elif kind == "telemetry":
        readings = _need(header, "readings", dict, "an object of numbers")
        for name, value in readings.items():
            if not _is_number(value):
                raise LinkError(f"Telemetry reading {name[:40]!r} must be a number.")
        executed = header.get("executed")
        if executed is not None and not (
            isinstance(executed, dict)
            and all(v is None or _is_number(v) for v in executed.values())
        ):
            raise LinkError("Telemetry 'executed' must be an object of numbers (or null).")
        battery = header.get("battery_v")
        if battery is not None and not _is_number(battery):
            raise LinkError("Telemetry 'battery_v' must be a number or null.")
    elif kind == "session":
        _check_session(header)
    else:
        _check_command(header)
    return kind


def _reason(message: str) -> str:
    """The part of a rejection message that names the kind of problem (before any number,
    `;` or `: `), so that messages differing only in their values count together.

    >>> _reason("Header of 4186 bytes; at most 4096 are allowed.")
    'Header of'
    """
    return re.split(r";|: | -?\d", message)[0][:80]


class _Rejections:
    """Counts every rejected message by reason and logs at most one line per `every_s`,
    with how many rejections went unlogged since the last line."""

    def __init__(self, what: str, every_s: float = 1.0, clock=time.monotonic):
        self.what, self.every_s, self.clock = what, every_s, clock
        self.counts: Counter = Counter()
        self._last_log = -float("inf")
        self._unlogged = 0

    def add(self, exc: Exception) -> None:
        reason = _reason(str(exc))
        if reason not in self.counts and len(self.counts) >= MAX_REASONS:
            reason = "other"
        self.counts[reason] += 1
        now = self.clock()
        if now - self._last_log < self.every_s:
            self._unlogged += 1
            return
        more = f" ({self._unlogged} more rejected since the last report)" if self._unlogged else ""
        log.warning("rejected %s: %s%s", self.what, exc, more)
        self._last_log, self._unlogged = now, 0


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
        token: shared secret that signs commands and everything published (None: no
            token; then only 127.0.0.1 unless CurveZMQ keys are given).
        server_key: path of the robot's CurveZMQ secret key file (`make_keys`), or None.
        client_keys: folder of allowed clients' public key files (with `server_key`).
        max_age_s: commands issued longer ago than this (by this machine's clock) are
            rejected as stale, s; None turns the check off (robot and client clocks not in
            step).
        session_idle_s: without a token or keys, a new session may take over only when
            the current one sent no accepted command for this long, s (or released). With
            authentication a new session takes over at once. Either way the agent
            publishes a `session` notice, so the client that lost the robot knows.

    Attributes:
        rejected: reason -> count of rejected messages (every one, logged or not).
        accepted: commands returned by `recv_command`.
        session: the hex id of the client session in control, or None.
        authenticated: whether commands are authenticated (token or CurveZMQ keys).

    >>> with AgentLink(free_address()) as link:
    ...     link.recv_command(0.0) is None, link.session
    (True, None)
    """

    def __init__(
        self,
        address: str = f"tcp://127.0.0.1:{DEFAULT_PORT}",
        *,
        token: str | None = None,
        server_key=None,
        client_keys=None,
        max_age_s: float | None = 2.0,
        session_idle_s: float = 2.0,
    ):
        import zmq

        if token is not None and len(token) < 16:
            raise LinkError(
                "A link token must have at least 16 characters; make one with "
                "`python -c 'import secrets; print(secrets.token_hex(16))'`."
            )
        if not (isinstance(session_idle_s, (int, float)) and 0 < session_idle_s <= 60):
            raise LinkError(f"session_idle_s must be in (0, 60] s; got {session_idle_s!r}.")
        self.authenticated = token is not None or server_key is not None
        pub, pull = _endpoints(address, bind=True, authenticated=self.authenticated)
        self.token, self.max_age_s, self.session_idle_s = token, max_age_s, session_idle_s
        self.ctx = zmq.Context()
        self._auth = None
        self.pub, self.pull = self.ctx.socket(zmq.PUB), self.ctx.socket(zmq.PULL)
        for sock in (self.pub, self.pull):
            sock.setsockopt(zmq.LINGER, 0)
            sock.setsockopt(zmq.MAXMSGSIZE, MAX_HEADER_BYTES + MAX_PAYLOAD_BYTES + 1024)
        self.pull.setsockopt(zmq.RCVHWM, 1000)
        try:
            if server_key is not None:
                self._curve(server_key, client_keys)
            self.pub.bind(pub)
            self.pull.bind(pull)
        except BaseException:
            self.close()
            raise
        self._seq: Counter = Counter()
        self.session: str | None = None
        self._session_seq = -1
        self._session_t = -float("inf")  # when the session's last command was accepted
        self._announced_t = -float("inf")
        self._old_sessions: set[str] = set()
        self._rejections = _Rejections("a command")
        self.rejected: Counter = self._rejections.counts
        self.accepted = 0

    def _curve(self, server_key, client_keys) -> None:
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
            token=self.token,
            **kw,
        )
        self.pub.send_multipart(parts, copy=False)

    def send_telemetry(self, readings: dict, **kw) -> None:
        """Publish one telemetry message (and, about once a second, who drives)."""
        if self.session is not None and time.monotonic() - self._announced_t >= 1.0:
            self._announce(None)
        parts = encode_telemetry(readings, seq=self._next("telemetry"), token=self.token, **kw)
        self.pub.send_multipart(parts)

    def _announce(self, previous: str | None) -> None:
        parts = encode_session(self.session, seq=self._next("session"), previous=previous,
                               token=self.token)  # fmt: skip
        self.pub.send_multipart(parts)
        self._announced_t = time.monotonic()

    def recv_command(self, timeout_s: float = 0.0) -> Message | None:
        """The next valid, authenticated command within `timeout_s`, or None.

        Every invalid message met on the way is rejected: counted, logged (rate-limited),
        never obeyed.
        """
        import zmq

        deadline = time.monotonic() + timeout_s
        while True:
            left = max(0.0, deadline - time.monotonic())
            if not self.pull.poll(int(left * 1000)):
                return None
            parts = self.pull.recv_multipart(zmq.NOBLOCK)
            try:
                msg = decode(parts, expect="command", token=self.token)
                self._authenticate(msg)
            except LinkError as exc:
                self._rejections.add(exc)
                continue
            self.accepted += 1
            return msg

    def _authenticate(self, msg: Message) -> None:
        """Stale, replayed and session checks (the signature was checked by `decode`)."""
        h = msg.header
        if self.max_age_s is not None and abs(time.time() - h["issued_t"]) > self.max_age_s:
            raise LinkError(f"A stale command: issued more than {self.max_age_s} s ago.")
        session, now = h["session"], time.monotonic()
        if session in self._old_sessions:
            raise LinkError("The command belongs to an earlier session (replayed).")
        previous = self.session
        if h["kind"] == "release" and session != previous:
            raise LinkError("A release from a session that does not drive the robot (ignored).")
        if session != previous:
            if (
                previous is not None
                and not self.authenticated
                and now - self._session_t < self.session_idle_s
            ):
                raise LinkError(
                    "Another client's session drives the robot; without a token or keys a "
                    f"new session takes over only after {self.session_idle_s} s of silence"
                )
            if previous is not None:
                self._old_sessions.add(previous)
            self.session, self._session_seq = session, -1
        if h["seq"] <= self._session_seq:
            raise LinkError("The command's seq is not above the last one accepted (replayed).")
        self._session_seq, self._session_t = h["seq"], now
        if h["kind"] == "release":
            self._old_sessions.add(session)
            self.session = None
            return
        if session != previous:
            self._announce(previous)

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
        token: the agent's shared token, or None. With a token every message from the
            robot must be signed with it (unless CurveZMQ keys are given too: then a
            signature is checked when there is one).
        server_public: path of the robot's public key file (CurveZMQ), or None.
        client_key: path of this client's secret key file (CurveZMQ), or None.

    Attributes:
        session: this client's session id (hex), in every command it sends.
        controlling: whether the agent's latest session notice named this client.
        superseded_by: the session named by the latest notice when that was another
            client's (another client drives the robot now), else None (also before any
            notice).
        rejected: reason -> count of messages from the robot that were rejected.

    >>> with ClientLink(free_address()) as client:
    ...     client.recv(0.0), client.superseded_by, client.controlling
    (None, None, False)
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
        if (server_public is None) != (client_key is None):
            raise LinkError("CurveZMQ needs both server_public and client_key (or neither).")
        self.token = token
        self._need_mac = token is not None and server_public is None
        self.ctx = zmq.Context()
        self.sub, self.push = self.ctx.socket(zmq.SUB), self.ctx.socket(zmq.PUSH)
        for sock in (self.sub, self.push):
            sock.setsockopt(zmq.LINGER, 0)
            sock.setsockopt(zmq.RECONNECT_IVL, 100)
            sock.setsockopt(zmq.RECONNECT_IVL_MAX, 1000)
        self.sub.setsockopt(zmq.MAXMSGSIZE, MAX_HEADER_BYTES + MAX_PAYLOAD_BYTES + 1024)
        self.sub.setsockopt(zmq.RCVHWM, 100_000)
        self.push.setsockopt(zmq.SNDHWM, 100)
        self.session = secrets.token_hex(8)
        self._seq = 0
        try:
            if server_public is not None:
                server, _ = _load_keys(server_public)
                public, secret = _load_keys(client_key)
                if secret is None:
                    raise LinkError(f"{client_key} holds no secret key; pass the .key_secret file.")
                for sock in (self.sub, self.push):
                    sock.curve_serverkey, sock.curve_publickey = server, public
                    sock.curve_secretkey = secret
        except BaseException:
            self.close()
            raise
        self.sub.setsockopt(zmq.SUBSCRIBE, b"")
        self.sub.connect(sub)
        self.push.connect(push)
        self.sequence = SequenceCheck()
        self.controlling = False
        self.superseded_by: str | None = None
        self._rejections = _Rejections("a message from the robot")
        self.rejected: Counter = self._rejections.counts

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
        """The next valid frame, telemetry or session message within `timeout_s`, or None;
        its sequence number is checked (`sequence.lost`, `sequence.late`). A session
        notice sets `controlling` and `superseded_by`."""
        import zmq

        deadline = time.monotonic() + timeout_s
        while True:
            left = max(0.0, deadline - time.monotonic())
            if not self.sub.poll(int(left * 1000)):
                return None
            parts = self.sub.recv_multipart(zmq.NOBLOCK)
            try:
                msg = decode(parts, token=self.token, need_mac=self._need_mac)
                if msg.type == "command":
                    raise LinkError("A robot does not send commands.")
            except LinkError as exc:
                self._rejections.add(exc)
                continue
            if msg.type == "session":
                self.controlling = msg.header["session"] == self.session
                self.superseded_by = None if self.controlling else msg.header["session"]
            self.sequence.check(msg)
            return msg

    def close(self) -> None:
        """Release the robot (when this client drove it) and close the sockets."""
        import zmq

        if self._seq > 0 and not self.push.closed:
            try:
                parts = encode_command("release", seq=self._seq, session=self.session,
                                       token=self.token)  # fmt: skip
                self.push.setsockopt(zmq.LINGER, 200)  # let the release go out
                self.push.send_multipart(parts, zmq.NOBLOCK)
            except zmq.ZMQError:
                pass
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
    "MAX_DEPTH",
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
    "encode_session",
    "encode_telemetry",
    "free_address",
    "json_depth",
    "make_keys",
]
