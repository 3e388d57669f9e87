"""Shared test helpers."""

from __future__ import annotations

import json
import os
import threading
from http.server import BaseHTTPRequestHandler, HTTPServer
from pathlib import Path

import pytest

from visavoid.sim.worlds.custom import custom_world as hand_world

if os.environ.get("PYTEST_XDIST_WORKER"):
    # one of `-n auto`'s workers, one per core: torch's and OpenMP's thread pools on one
    # thread each (set before torch is imported), else every worker spins a pool as large
    # as the machine and they fight over the cores (the test_cnn.py tests took 2.5x as long)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")

SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
#: session fixtures that cost a pipeline run each: the tests that use them share one worker
SHARED_RUNS = ("tiny_demo", "mrf_pole_fence")


def pytest_collection_modifyitems(config, items):
    """With pytest-xdist (`-n auto --dist loadgroup`, the README's test command), run every
    test of a shared pipeline run (`SHARED_RUNS`) on one worker, and the tests of a module
    that share one of its module-scoped fixtures on one worker (the fixture is built once);
    every other test goes wherever a worker is free."""
    for item in items:
        defs = getattr(getattr(item, "_fixtureinfo", None), "name2fixturedefs", {})
        if any(f in SHARED_RUNS for f in getattr(item, "fixturenames", ())):
            group = "shared-runs"
        elif any(d.scope in ("module", "package") and d.baseid for ds in defs.values() for d in ds):
            group = item.nodeid.split("::")[0]
        else:
            continue
        item.add_marker(pytest.mark.xdist_group(group))


@pytest.fixture(scope="module")
def ray_session():
    """One local Ray of 2 CPUs (about 8 s to start) for a module's tests, which therefore
    share a worker; shut down after them, so that the worker's other tests fork their
    pools without Ray's threads in the process. Skipped where Ray is not installed."""
    pytest.importorskip("ray", reason="Ray is not installed: pip install 'visavoid[cluster]'")
    from visavoid.runtime.executor import RayExecutor

    ex = RayExecutor("auto", local_cpus=2)
    ex.open()
    yield ex
    ex.close()


@pytest.fixture(autouse=True)
def _own_config_home(tmp_path_factory, monkeypatch):
    """Every test gets its own config folder: the robot agent's default token file
    (`$XDG_CONFIG_HOME/visavoid/link-token`) is made there, never in the real ~/.config, and
    a token in the environment does not leak in."""
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path_factory.mktemp("config")))
    monkeypatch.delenv("VISAVOID_LINK_TOKEN", raising=False)


@pytest.fixture
def webhook():
    """A local HTTP server keeping every POSTed JSON body: (url, bodies)."""
    got = []

    class Hook(BaseHTTPRequestHandler):
        def do_POST(self):
            got.append(json.loads(self.rfile.read(int(self.headers["Content-Length"]))))
            self.send_response(204)
            self.end_headers()

        def log_message(self, *args):
            pass

    server = HTTPServer(("127.0.0.1", 0), Hook)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{server.server_address[1]}/alert", got
    server.shutdown()
    server.server_close()


__all__ = ["SHARED_DATA", "hand_world", "webhook"]
