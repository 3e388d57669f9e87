"""The web UI: drive, record and supervise a robot agent from a browser (`visavoid ui`).

`UISession` (session.py) holds the link to the agent and the driving, recording and
autopilot state; `make_app` (server.py) serves the page, the MJPEG video and the JSON API.
Importing this package imports neither FastAPI nor torch; `make_app` needs FastAPI.
"""

from visavoid.ui.session import UISession, UISettings

__all__ = ["UISession", "UISettings"]
