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

Bad requests get a 400 (or FastAPI's 422) whose `detail` names the problem.
"""

from __future__ import annotations

import asyncio
from dataclasses import asdict
from pathlib import Path

from fastapi import FastAPI, HTTPException, Request
from fastapi.responses import HTMLResponse, StreamingResponse
from pydantic import BaseModel, Field

from visavoid.ui.session import UISession, UISettings

#: policies that drive from camera frames alone (no laser over the link)
CAMERA_POLICIES = ("cnn", "nnoa", "mrf", "constant")
STATIC = Path(__file__).parent / "static"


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


def make_app(session: UISession, settings_path: Path | None = None):
    """The FastAPI app serving `session`; settings changes are saved to `settings_path`."""
    app = FastAPI(title="visavoid UI")

    def bad(exc: Exception):
        raise HTTPException(status_code=400, detail=str(exc)) from None

    @app.get("/", response_class=HTMLResponse)
    def page() -> str:
        return (STATIC / "index.html").read_text()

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
                raise ValueError("Give pan_deg and tilt_deg, or a drag as dx_px and dy_px.")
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
        return asdict(session.settings)

    @app.post("/api/settings")
    async def set_settings(request: Request) -> dict:
        try:
            body = await request.json()
        except ValueError:
            bad(ValueError("The settings must be a JSON object."))
        if not isinstance(body, dict):
            bad(ValueError("The settings must be a JSON object."))
        current = asdict(session.settings)
        unknown = sorted(set(body) - set(current))
        if unknown:
            bad(ValueError(f"Unknown settings {unknown}; known: {sorted(current)}."))
        try:
            new = UISettings(**(current | body))
            new.check()
        except (TypeError, ValueError) as exc:
            bad(exc)
        reconnect = new.agent != session.settings.agent
        session.apply_settings(new)
        if settings_path is not None:
            new.save(settings_path)
        return asdict(new) | {"restart_needed": reconnect}

    return app
