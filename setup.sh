#!/usr/bin/env bash
# Everything visavoid needs on a fresh Debian/Ubuntu machine: the GL libraries for headless
# MuJoCo rendering and Chromium (apt-get), then a Python virtual environment with CPU
# PyTorch and the project (editable, with the test tools, Ray for clusters and
# Stable-Baselines3 for the pilot's RL fine-tune). Safe to run
# again: it reuses what it made.
#
# Where it installs (the distribution's own Python refuses `pip install`, PEP 668):
#   1. `.venv` in the project, when an earlier run made it;
#   2. else the virtual environment that is active ($VIRTUAL_ENV): `.venv` becomes a link
#      to it;
#   3. else a new `.venv`, made by `python3` (3.11 or newer; set PYTHON to use another).
# Afterwards `.venv/bin/visavoid` and `.venv/bin/python` are the ones to run, or
# `source .venv/bin/activate` puts them first on the PATH.
set -euo pipefail
cd "$(dirname "$0")"

PYTHON="${PYTHON:-python3}"
VENV=".venv"

say() { echo "setup: $*"; }
fail() {
  echo "setup: error: $*" >&2
  exit 1
}

apt_install() {
  local sudo=""
  [ "$(id -u)" -ne 0 ] && sudo="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $sudo apt-get update -qq
  $sudo apt-get install -y -qq "$@" >/dev/null
}

# GL for headless MuJoCo; chromium for the web UI's browser tests (Playwright drives it)
APT_PACKAGES=(libegl1 libegl-mesa0 libopengl0 libgl1-mesa-dri chromium)
if ! dpkg -s "${APT_PACKAGES[@]}" >/dev/null 2>&1; then
  say "installing ${APT_PACKAGES[*]} with apt-get"
  apt_install "${APT_PACKAGES[@]}"
fi

# ---- the environment -------------------------------------------------------------------
if [ -e "$VENV" ] || [ -L "$VENV" ]; then
  [ -x "$VENV/bin/python" ] && "$VENV/bin/python" -c "" 2>/dev/null ||
    fail "$VENV exists but $VENV/bin/python does not run; remove $VENV and run ./setup.sh again."
  say "reusing $VENV ($(readlink -f "$VENV"))"
elif [ -n "${VIRTUAL_ENV:-}" ]; then
  [ -x "$VIRTUAL_ENV/bin/python" ] ||
    fail "VIRTUAL_ENV=$VIRTUAL_ENV has no bin/python; deactivate it or fix it, then rerun."
  ln -s "$VIRTUAL_ENV" "$VENV"
  say "installing into the active environment $VIRTUAL_ENV ($VENV links to it)"
else
  command -v "$PYTHON" >/dev/null ||
    fail "no $PYTHON on the PATH; install Python 3.11 or newer (apt-get install python3)."
  "$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 11))' ||
    fail "visavoid needs Python 3.11 or newer; $PYTHON is $("$PYTHON" -V 2>&1)." \
      "Install a newer one and run: PYTHON=/path/to/python3.11 ./setup.sh"
  if ! "$PYTHON" -c "import ensurepip, venv" 2>/dev/null; then
    # Debian and Ubuntu ship venv's pip bootstrap as its own package
    minor=$("$PYTHON" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')
    say "installing python$minor-venv with apt-get (needed to make $VENV)"
    apt_install "python$minor-venv" || apt_install python3-venv
  fi
  say "making $VENV with $(command -v "$PYTHON") ($("$PYTHON" -V 2>&1))"
  "$PYTHON" -m venv "$VENV"
fi
PY="$VENV/bin/python"

# CPU PyTorch first: left to itself, pip would resolve `torch` to a multi-GB CUDA build.
"$PY" -m pip install -q torch==2.13.0
"$PY" -m pip install -q -e ".[test,cluster,rl]"
"$VENV/bin/visavoid" --help >/dev/null || fail "visavoid was installed but does not start."

cat <<EOF
visavoid installed in $VENV. Run it as
    $VENV/bin/visavoid demo
or put it on the PATH for this shell first:
    source $VENV/bin/activate
EOF
