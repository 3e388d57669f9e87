"""Web UI latency on loopback: frame capture to display, and key press to motor command.

A simulated FumeBot agent (`visavoid robot-agent --backend sim`, 320x240 JPEG frames at
20 fps) runs in its own process; the UI (session + FastAPI server) runs here.

- capture to display: an HTTP client reads `/video/view` as the page does; each MJPEG
  part carries the frame's capture time (`X-Capture-T`), compared with the time the part
  arrives (the browser then only decodes it);
- key press to motor command: `POST /api/keys {"keys": "W"}` as the page sends it, until
  the agent reports the command obeyed: the agent takes commands between its cycles and
  commands real motors at once (`command_now`), saying so in a telemetry message; the
  simulated backend's physics then runs it at the next cycle. Then the key is released
  and the robot waits to stop.

Target: medians under 30 ms at 20 fps. Both ends share this 2-core machine.

    python bench/bench_ui.py [--seconds 20] [--presses 40]
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import socket
import statistics
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

TOKEN = "bench-ui-token-0123456789"


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _post(port, path, body):
    req = urllib.request.Request(
        f"http://127.0.0.1:{port}{path}",
        method="POST",
        data=json.dumps(body).encode(),
        headers={"Content-Type": "application/json"},
    )
    with urllib.request.urlopen(req, timeout=5) as r:
        return json.loads(r.read())


def display_latencies(port: int, seconds: float) -> list[float]:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    conn.request("GET", "/video/view")  # what the page shows
    resp = conn.getresponse()
    out, t_end = [], time.monotonic() + seconds
    while time.monotonic() < t_end:
        line = resp.readline()  # decodes the chunked transfer
        if not line.startswith(b"Content-Length:"):
            continue
        n, stamp = int(line.split(b":", 1)[1]), None
        while (line := resp.readline()) not in (b"\r\n", b""):
            if line.startswith(b"X-Capture-T:"):
                stamp = float(line.split(b":", 1)[1])
        resp.read(n)
        if stamp is not None:
            out.append(1000 * (time.time() - stamp))
    conn.close()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--presses", type=int, default=40)
    parser.add_argument("--out", type=Path, default=Path("visavoid-data/ui-bench"))
    args = parser.parse_args()
    import uvicorn

    from visavoid.robot.link import free_address
    from visavoid.robot.specs import robot_config
    from visavoid.ui import UISession, UISettings
    from visavoid.ui.server import make_app

    address = free_address()
    env = dict(os.environ, VISAVOID_LINK_TOKEN=TOKEN)
    agent = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "visavoid.cli",
            "robot-agent",
            "--backend",
            "sim",
            "--robot",
            "fumebot",
            "--world",
            "corridor",
            "--address",
            address,
            "--rate-hz",
            "20",
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    session = UISession(
        UISettings(agent=address, out="/tmp/visavoid-ui-bench"),
        robot_config("fumebot"),
        token=TOKEN,
    )
    port = _port()
    server = uvicorn.Server(
        uvicorn.Config(make_app(session), host="127.0.0.1", port=port, log_level="warning")
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        deadline = time.monotonic() + 60
        while session.frames_received < 20 and time.monotonic() < deadline:
            time.sleep(0.1)
        if session.frames_received < 20:
            raise SystemExit("no frames from the agent within 60 s")
        display = display_latencies(port, args.seconds)
        key = []
        for _ in range(args.presses):
            t0 = time.time()
            _post(port, "/api/keys", {"keys": "W"})
            while True:
                done = [
                    tel["t"]
                    for tel in (session.telemetry, session.command_ack)
                    if (tel.get("executed") or {}).get("v_m_s", 0) > 0 and tel.get("t", 0) >= t0
                ]
                if done:
                    key.append(1000 * (min(done) - t0))
                    break
                if time.time() - t0 > 2:
                    key.append(float("nan"))
                    break
                time.sleep(0.0005)
            _post(port, "/api/keys", {"keys": ""})
            while (session.telemetry.get("executed") or {}).get("v_m_s", 1) > 0:
                time.sleep(0.005)
            time.sleep(0.05 + 0.037 * (len(key) % 3))  # spread presses over the cycle
    finally:
        server.should_exit = True
        thread.join(timeout=5)
        session.close()
        agent.terminate()
        agent.wait(timeout=10)

    def summary(v):
        ok = sorted(x for x in v if x == x)
        return {
            "n": len(v),
            "lost": len(v) - len(ok),
            "median_ms": round(statistics.median(ok), 2),
            "p95_ms": round(ok[int(0.95 * (len(ok) - 1))], 2),
        }

    result = {"capture_to_display": summary(display), "key_to_motor": summary(key)}
    for name, r in result.items():
        print(
            f"{name:<20} median {r['median_ms']:6.2f} ms   95th percentile {r['p95_ms']:6.2f} "
            f"ms   ({r['n']} samples{', ' + str(r['lost']) + ' lost' if r['lost'] else ''};"
            " target median < 30 ms)"
        )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "ui.json").write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
