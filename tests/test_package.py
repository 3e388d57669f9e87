"""Package-level promises: a light import and a working console script."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HEAVY = ("mujoco", "torch", "cv2", "h5py", "matplotlib", "gymnasium", "sklearn")


def test_import_stays_light():
    code = (
        "import sys, visavoid, visavoid.robot, visavoid.sim.worlds, visavoid.policies; "
        f"print([m for m in {HEAVY!r} if m in sys.modules])"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "[]"


def test_importing_visavoid_first_makes_mujoco_render_headless():
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    code = "import visavoid, os; import mujoco; print(os.environ['MUJOCO_GL'])"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    ).stdout
    assert out.strip() == "egl"


# the console script of the environment running the tests (setup.sh's .venv)
SCRIPT = shutil.which("visavoid", path=str(Path(sys.executable).parent)) or shutil.which("visavoid")


@pytest.mark.skipif(SCRIPT is None, reason="console script not installed")
def test_console_script_lists_worlds_and_answers_help():
    out = subprocess.run(
        [SCRIPT, "worlds", "--kind", "course"], capture_output=True, text=True, check=True
    ).stdout
    assert out.split()[0] == "corridor-obstacles" and "gate" in out
    helped = subprocess.run([SCRIPT, "drive", "--help"], capture_output=True, text=True)
    assert helped.returncode == 0 and "--episodes" in helped.stdout
    bad = subprocess.run([SCRIPT, "view", "office", "--seed", "x"], capture_output=True, text=True)
    assert bad.returncode == 2 and "expected a whole number" in bad.stderr


def test_demo_help_describes_the_three_systems_it_runs():
    from visavoid.cli import build_parser
    from visavoid.cli.demo import Config

    parser = build_parser()
    listing = parser.format_help()
    demo_line = next(line for line in listing.splitlines() if line.strip().startswith("demo "))
    assert all(name in demo_line for name in ("NNOA", "MRF", "FumeBot"))
    demo = parser._subparsers._group_actions[0].choices["demo"].format_help()
    described = demo.split("options:")[0]
    for stage in ("optical flow", "single image", "FumeBot", "summary"):
        assert stage in described, f"demo --help does not say it runs {stage!r}"
    # the stages it names can be skipped by the flags it names
    fields = set(Config.__dataclass_fields__)
    assert {"mrf", "cnn"} <= fields and "--no-mrf" in demo and "--no-cnn" in demo
