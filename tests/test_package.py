"""Package-level promises: a light import and a working console script."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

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


@pytest.mark.skipif(shutil.which("visavoid") is None, reason="console script not installed")
def test_console_script_lists_worlds_and_answers_help():
    out = subprocess.run(
        ["visavoid", "worlds", "--kind", "course"], capture_output=True, text=True, check=True
    ).stdout
    assert out.split()[0] == "corridor-obstacles" and "gate" in out
    helped = subprocess.run(["visavoid", "drive", "--help"], capture_output=True, text=True)
    assert helped.returncode == 0 and "--episodes" in helped.stdout
    bad = subprocess.run(
        ["visavoid", "view", "office", "--seed", "x"], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "expected a whole number" in bad.stderr
