"""The README's set-up: which environment `setup.sh` installs into, and that CI runs the
README's own test command.

`setup.sh` runs here against stand-ins for `dpkg` and Python that log what they are asked,
so each case takes milliseconds; `.ci/run` runs the real set-up twice (the CI's Python, and
the machine's stock `/usr/bin/python3` in a fresh copy).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BASH = shutil.which("bash")
pytestmark = pytest.mark.skipif(BASH is None, reason="setup.sh needs bash")

# A Python stand-in: logs its arguments, makes a venv of itself, answers version checks.
FAKE_PYTHON = textwrap.dedent(
    """\
    #!/usr/bin/env bash
    echo "$0 $*" >> "$SETUP_LOG"
    case "$1" in
      -V) echo "Python ${FAKE_VERSION:-3.11.9}" ;;
      -c) case "$2" in
            *version_info*) [ "${FAKE_VERSION:-3.11.9}" != "3.9.2" ] ;;
            *) exit 0 ;;
          esac ;;
      -m) if [ "$2" = venv ]; then
            mkdir -p "$3/bin" && cp "$0" "$3/bin/python"
            printf '#!/bin/sh\\necho "$0 $*" >> "$SETUP_LOG"\\n' > "$3/bin/visavoid"
            chmod +x "$3/bin/visavoid"
          fi ;;
    esac
    """
)


def _tool(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    path.chmod(0o755)
    return path


@pytest.fixture
def project(tmp_path):
    """A copy of setup.sh beside stand-ins: `dpkg` says every package is there."""
    proj = tmp_path / "proj"
    proj.mkdir()
    shutil.copy(ROOT / "setup.sh", proj / "setup.sh")
    bin_dir = tmp_path / "bin"
    _tool(bin_dir / "dpkg", "#!/bin/sh\nexit 0\n")
    _tool(bin_dir / "python3", FAKE_PYTHON)
    return proj, bin_dir, tmp_path / "log"


def _setup(project, **env):
    proj, bin_dir, log = project
    full = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHON")}
    full.update(PATH=f"{bin_dir}:/usr/bin:/bin", SETUP_LOG=str(log), **env)
    done = subprocess.run(
        [BASH, "setup.sh"], cwd=proj, env=full, capture_output=True, text=True, timeout=60
    )
    calls = log.read_text().splitlines() if log.exists() else []
    return done, calls


def _pip_calls(calls):
    return [c.split(" -m pip ", 1)[1] for c in calls if " -m pip " in c]


def test_setup_makes_a_venv_with_python3_and_installs_only_there(project):
    proj, bin_dir, _ = project
    done, calls = _setup(project)
    assert done.returncode == 0, done.stderr
    assert f"{bin_dir}/python3 -m venv .venv" in calls
    assert (proj / ".venv/bin/python").is_file() and not (proj / ".venv").is_symlink()
    installers = {c.split(" -m pip ")[0] for c in calls if " -m pip " in c}
    assert installers == {".venv/bin/python"}, "pip ran outside the new environment"
    # CPU torch before the project, or pip resolves torch to a CUDA build
    assert _pip_calls(calls) == ["install -q torch==2.13.0", "install -q -e .[test,cluster,rl]"]
    assert ".venv/bin/visavoid demo" in done.stdout and "source .venv/bin/activate" in done.stdout


def test_setup_reuses_the_venv_it_made(project):
    log = project[2]
    assert _setup(project)[0].returncode == 0
    log.unlink()
    done, calls = _setup(project)
    assert done.returncode == 0, done.stderr
    assert not any(" -m venv " in c for c in calls), "a second run made a new environment"
    assert "reusing .venv" in done.stdout
    assert len(_pip_calls(calls)) == 2


def test_setup_installs_into_an_active_venv_and_links_it(project, tmp_path):
    proj, _, _ = project
    active = tmp_path / "active-env"
    _tool(active / "bin/python", FAKE_PYTHON)
    _tool(active / "bin/visavoid", "#!/bin/sh\nexit 0\n")
    done, calls = _setup(project, VIRTUAL_ENV=str(active))
    assert done.returncode == 0, done.stderr
    assert (proj / ".venv").is_symlink() and (proj / ".venv").resolve() == active
    assert not any(" -m venv " in c for c in calls)
    assert {c.split(" -m pip ")[0] for c in calls if " -m pip " in c} == {".venv/bin/python"}


def test_setup_refuses_an_old_python_with_the_fix(project):
    proj, _, _ = project
    done, calls = _setup(project, FAKE_VERSION="3.9.2")
    assert done.returncode != 0
    assert "needs Python 3.11 or newer" in done.stderr and "PYTHON=" in done.stderr
    assert not (proj / ".venv").exists() and not _pip_calls(calls)


def test_setup_names_the_fix_for_a_broken_venv(project):
    proj, _, _ = project
    (proj / ".venv/bin").mkdir(parents=True)  # e.g. its Python was removed
    done, calls = _setup(project)
    assert done.returncode != 0
    assert "remove .venv and run ./setup.sh again" in done.stderr
    assert not _pip_calls(calls)


def _readme_setup_commands() -> list[str]:
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Set-up", 1)[1]
    block = re.search(r"```bash\n(.*?)```", section, re.S).group(1)
    return [line.split("#", 1)[0].strip() for line in block.splitlines() if line.strip()]


def test_ci_runs_the_readmes_set_up_and_test_command():
    setup_cmd, test_cmd = _readme_setup_commands()
    assert setup_cmd.startswith("./setup.sh && .venv/bin/visavoid ")
    ci = [
        line.strip()
        for line in (ROOT / ".ci/run").read_text().splitlines()
        if line.strip() and not line.lstrip().startswith("#")
    ]
    assert "./setup.sh" in ci
    assert ci[-1] == test_cmd, "the last thing CI runs must be the README's test command"
    # and the stock-Python case is checked in a fresh copy
    assert any('PATH="/usr/bin:' in line and "./setup.sh" in line for line in ci)
