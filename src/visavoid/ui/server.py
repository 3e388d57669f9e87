"""The web UI's HTTP side (FastAPI): the page, live video as MJPEG, and a small JSON API.

| route | what |
|---|---|
| `GET /` | the page (`static/index.html`) |
| `GET /video/view` | the page's view: optical (with the policy's overlay), thermal or blend |
| `GET /video/{camera}` | one camera's JPEG frames as they arrive (thermal: colourized) |
| `GET /api/status` | HUD, telemetry, alerts, recording state (`UISession.status`) |
| `POST /api/keys` | `{"keys": "WA", "shift": false, "ctrl": false}`: the keys held now |
| `POST /api/record`, `POST /api/video` | toggle recording to the dataset / to a video file |
| `POST /api/autopilot` | `{"on": true, "policy": "cnn", "model": "models/cnn"}` |
| `POST /api/camera` | `{"pan_deg": 10, "tilt_deg": 0}`, or a drag `{"dx_px": 5, "dy_px": -2}` |
| `GET /api/policies` | the policies the autopilot can run (camera policies) |
| `GET /api/settings`, `POST /api/settings` | read / change and save the settings |

Bad requests get a 400 (or a 422 for a value of the wrong type) whose `detail` names the
problem.

Every request, the page and the video included, passes `Guard` first:

- **Host**: a loopback name (127.0.0.1, localhost, [::1], any port) or one of the allowed
  hosts (`visavoid ui --allowed-host`, `allowed_hosts` in the settings file), else 403: a
  DNS-rebinding page that renamed itself 127.0.0.1 is not answered.
- **Origin**, when the browser sends one: this UI's own, else 403; so is a `Sec-Fetch-Site:
  cross-site` request other than a link followed to the page.
- **The token**, made anew at each start and printed in the URL
  (`http://127.0.0.1:8000/?token=...`, as Jupyter does): as `?token=`, an
  `Authorization: Bearer` header, or the cookie the page sets when opened with it (HttpOnly,
  SameSite=Strict, one per port). Missing: 401; wrong: 403 (compared in constant time).
- **Bodies**: a POST must be `Content-Type: application/json` (415 otherwise), so no HTML
  form or `text/plain` fetch from another site gets past the browser's CORS preflight.

Settings that run commands or widen access (`FILE_ONLY`: `notify_command`,
`notify_webhook`, `allowed_hosts`) are shown by `GET /api/settings` but never set over
HTTP (403); `out` must stay inside the data folder the UI started with.
"""

from __future__ import annotations

import asyncio
import hmac
import secrets
from dataclasses import asdict
from pathlib import Path
from urllib.parse import urlsplit

from fastapi import FastAPI, HTTPException, Request
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, StreamingResponse
from pydantic import BaseModel, Field

from visavoid.errors import ConfigError
from visavoid.ui.session import FILE_ONLY, SettingsTypeError, UISession, UISettings

#: policies that drive from camera frames alone (no laser over the link)
CAMERA_POLICIES = ("cnn", "nnoa", "mrf", "constant")
STATIC = Path(__file__).parent / "static"
#: the Host names always answered (with any port)
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")
_BODY_METHODS = ("POST", "PUT", "PATCH", "DELETE")


def split_host(value: str) -> tuple[str, str]:
    """(host, port) of a Host header; the port is "" when none is given.

    >>> split_host("[::1]:8000"), split_host("LocalHost"), split_host("127.0.0.1:80")
    (('::1', '8000'), ('localhost', ''), ('127.0.0.1', '80'))
    """
    value = value.strip().lower()
    if value.startswith("["):
        host, _, rest = value[1:].partition("]")
        return host, rest[1:] if rest.startswith(":") else ""
    host, sep, port = value.rpartition(":")
    if not sep or ":" in host:  # no port, or a bare IPv6 address
        return value, ""
    return host, port


def same_origin(origin: str, host_header: str) -> bool:
    """Whether an Origin header names the site at `host_header` (default ports ignored).

    >>> same_origin("http://127.0.0.1:8000", "127.0.0.1:8000")
    True
    >>> same_origin("http://evil.example", "127.0.0.1:8000"), same_origin("null", "x")
    (False, False)
    """
    url = urlsplit(origin.strip().lower())
    if url.scheme not in ("http", "https") or not url.netloc:
        return False
    default = {"http": ":80", "https": ":443"}[url.scheme]
    return url.netloc.removesuffix(default) == host_header.strip().lower().removesuffix(default)


class Guard:
    """ASGI middleware: Host, Origin, token and content type of every request (see the
    module docstring); a refused request gets `{"detail": ...}` and never reaches a route.

    Args:
        app: the ASGI app behind it.
        token: the secret every request must carry.
        allowed_hosts: Host names answered besides `LOOPBACK_HOSTS`.
    """

    def __init__(self, app, *, token: str, allowed_hosts=()):
        self.app = app
        self.token = token
        self.hosts = set(LOOPBACK_HOSTS) | {h.strip().lower() for h in allowed_hosts}

    async def __call__(self, scope, receive, send):
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        refused = self.refusal(Request(scope))
        if refused is not None:
            status, detail = refused
            headers = {"WWW-Authenticate": "Bearer"} if status == 401 else None
            return await JSONResponse({"detail": detail}, status, headers)(scope, receive, send)
        return await self.app(scope, receive, send)

    def refusal(self, request: Request) -> tuple[int, str] | None:
        """(status, why) when `request` is refused, else None."""
        headers = request.headers
        host_header = headers.get("host", "")
        host, _ = split_host(host_header)
        if host not in self.hosts:
            return 403, (
                f"Host {host_header!r} is not served: this UI answers "
                f"{sorted(self.hosts)} (add a name with `visavoid ui --allowed-host NAME`)."
            )
        origin = headers.get("origin")
        if origin is not None and not same_origin(origin, host_header):
            return 403, f"Cross-origin request refused: Origin {origin!r} is not this UI."
        site, mode = headers.get("sec-fetch-site"), headers.get("sec-fetch-mode")
        if site == "cross-site" and not (mode == "navigate" and request.method == "GET"):
            return 403, "Cross-site request refused."
        given = self.given_token(request)
        if given is None:
            return 401, (
                "This UI needs its token: open the URL `visavoid ui` printed "
                "(http://HOST:PORT/?token=...), or send `Authorization: Bearer TOKEN`."
            )
        if not hmac.compare_digest(given.encode(), self.token.encode()):
            return 403, "Wrong token: open the URL this start of `visavoid ui` printed."
        if request.method in _BODY_METHODS:
            kind = headers.get("content-type", "").partition(";")[0].strip().lower()
            if kind != "application/json":
                return 415, f"Send JSON with Content-Type: application/json; got {kind!r}."
        return None

    @staticmethod
    def given_token(request: Request) -> str | None:
        """The token of a request: `?token=`, then a Bearer header, then the cookie."""
        if "token" in request.query_params:
            return request.query_params["token"]
        scheme, _, value = request.headers.get("authorization", "").partition(" ")
        if scheme.lower() == "bearer" and value.strip():
            return value.strip()
        return request.cookies.get(cookie_name(request))


def cookie_name(request: Request) -> str:
    """The token cookie's name: one per port, as cookies do not tell ports apart."""
    _, port = split_host(request.headers.get("host", ""))
    return f"visavoid-ui-token-{port or '80'}"


class Keys(BaseModel):
    """The keys held now (any of WASD), Shift and Ctrl."""

    keys: str = Field("", max_length=8, pattern=r"^[WASDwasd]*$")
    shift: bool = False
    ctrl: bool = False


class CameraMove(BaseModel):
    """Point the pan/tilt mount (degrees), or move it by a mouse drag (pixels)."""

    pan_deg: float | None = Field(None, ge=-180, le=180)
    tilt_deg: float | None = Field(None, ge=-180, le=180)
    dx_px: float | None = Field(None, ge=-4000, le=4000)
    dy_px: float | None = Field(None, ge=-4000, le=4000)


class Autopilot(BaseModel):
    """Switch the autopilot on (with a policy and model) or off."""

    on: bool
    policy: str | None = Field(None, max_length=64)
    model: str | None = Field(None, max_length=4096)


def make_app(
    session: UISession,
    settings_path: Path | None = None,
    *,
    token: str | None = None,
    allowed_hosts=(),
):
    """The FastAPI app serving `session`; settings changes are saved to `settings_path`.

    Args:
        session: the `UISession`.
        settings_path: where changed settings are saved (None: nowhere).
        token: the secret every request must carry (None: a new random one); the app
            keeps it as `app.state.token`.
        allowed_hosts: Host names answered besides the loopback ones (with those of
            `session.settings.allowed_hosts`).
    """
    token = token or secrets.token_urlsafe(32)
    if len(token) < 16:
        raise ConfigError(f"The UI token must have at least 16 characters. Got {len(token)}.")
    hosts = (*allowed_hosts, *session.settings.allowed_hosts)
    app = FastAPI(title="visavoid UI", docs_url=None, redoc_url=None, openapi_url=None)
    app.state.token = token
    app.add_middleware(Guard, token=token, allowed_hosts=hosts)

    def bad(exc: Exception, status: int = 400):
        raise HTTPException(status_code=status, detail=str(exc)) from None

    @app.get("/", response_class=HTMLResponse)
    def page(request: Request):
        if "token" in request.query_params:  # (checked by the Guard): keep it as a cookie
            response = RedirectResponse("/", status_code=303)
            response.set_cookie(cookie_name(request), token, httponly=True, samesite="strict")
            return response
        return HTMLResponse((STATIC / "index.html").read_text())

    @app.get("/video/{camera}")
    async def video(camera: str, request: Request):
        names = [c.name for c in session.config.cameras] + [session.thermal_camera] * bool(
            session.thermal_camera
        )
        if camera != "view" and camera not in names:
            raise HTTPException(404, f"No camera {camera!r}; the robot has {names} (or 'view').")

        def newest():
            if camera == "view":
                return session.view_seq, session.view_jpeg, session.view_capture_t
            return (session.image_seq.get(camera, 0), session.jpeg.get(camera),
                    session.capture_t.get(camera, 0.0))  # fmt: skip

        async def frames():
            seen = -1
            while not await request.is_disconnected():
                seq, jpeg, stamp = newest()  # the capture time: for latency measurements
                if jpeg is not None and seq != seen:
                    seen = seq
                    yield (
                        b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: "
                        + str(len(jpeg)).encode()
                        + b"\r\nX-Capture-T: "
                        + f"{stamp:.6f}".encode()
                        + b"\r\n\r\n"
                        + jpeg
                        + b"\r\n"
                    )
                await asyncio.sleep(0.004)

        return StreamingResponse(frames(), media_type="multipart/x-mixed-replace; boundary=frame")

    @app.get("/api/status")
    def status() -> dict:
        return session.status()

    @app.post("/api/keys")
    def keys(body: Keys) -> dict:
        session.set_keys(body.keys, body.shift, body.ctrl)
        return {"keys": session.keys}

    @app.post("/api/record")
    def record() -> dict:
        try:
            return {"recording": session.toggle_recording()}
        except (ValueError, OSError) as exc:
            bad(exc)

    @app.post("/api/video")
    def video_file() -> dict:
        try:
            on = session.toggle_video()
        except (ValueError, OSError) as exc:
            bad(exc)
        return {"video_recording": on, "path": str(session.video_path)}

    @app.post("/api/camera")
    def camera(body: CameraMove) -> dict:
        try:
            if body.dx_px is not None or body.dy_px is not None:
                target = session.drag_camera(body.dx_px or 0.0, body.dy_px or 0.0)
            elif body.pan_deg is not None and body.tilt_deg is not None:
                target = session.point_camera(body.pan_deg, body.tilt_deg)
            else:
                raise ConfigError("Give pan_deg and tilt_deg, or a drag as dx_px and dy_px.")
        except ValueError as exc:
            bad(exc)
        return {"pan_deg": target[0], "tilt_deg": target[1]}

    @app.post("/api/autopilot")
    def autopilot(body: Autopilot) -> dict:
        from visavoid.errors import VisavoidError

        if body.on and body.policy is not None and body.policy not in CAMERA_POLICIES:
            bad(ValueError(f"The autopilot runs {list(CAMERA_POLICIES)}; got {body.policy!r}."))
        try:
            session.set_autopilot(body.on, body.policy, body.model)
        except (ValueError, KeyError, VisavoidError, OSError) as exc:
            bad(exc)
        if settings_path is not None:
            session.settings.save(settings_path)
        return {"autopilot": session.autopilot, "policy": session.settings.policy}

    @app.get("/api/policies")
    def policies() -> dict:
        return {"policies": list(CAMERA_POLICIES), "current": session.settings.policy}

    @app.get("/api/settings")
    def get_settings() -> dict:
        return asdict(session.settings) | {
            "read_only": list(FILE_ONLY),
            "data_root": str(session.data_root),
        }

    @app.post("/api/settings")
    async def set_settings(request: Request) -> dict:
        try:
            body = await request.json()
        except ValueError:
            bad(ValueError("The settings must be a JSON object."))
        if not isinstance(body, dict):
            bad(ValueError("The settings must be a JSON object."))
        current = asdict(session.settings)  # unknown fields: refused by from_dict below
        file_only = sorted(set(body) & set(FILE_ONLY))
        if file_only:
            bad(ValueError(f"{file_only} are set only in the settings file "
                           f"({settings_path or 'ui.json'}), never over HTTP."), 403)  # fmt: skip
        out = body.get("out")
        if isinstance(out, str) and ".." in Path(out).parts:
            bad(ValueError(f"out must not contain '..'. Got {out!r}."))
        if isinstance(out, str) and out and not Path(out).is_absolute():
            body["out"] = str(session.data_root / out)  # a folder inside the data folder
        try:
            new = UISettings.from_dict(current | body)
            session.check_out(new.out)
        except SettingsTypeError as exc:
            bad(exc, 422)
        except (TypeError, ValueError) as exc:
            bad(exc)
        reconnect = new.agent != session.settings.agent
        session.apply_settings(new)
        if settings_path is not None:
            new.save(settings_path)
        return asdict(new) | {"restart_needed": reconnect}

    return app
