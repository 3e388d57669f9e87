#!/usr/bin/env bash
# Everything visavoid needs on a fresh Debian/Ubuntu machine: the GL libraries for headless
# MuJoCo rendering, CPU PyTorch, then the project itself (editable, with test tools).
set -euo pipefail
cd "$(dirname "$0")"

# GL for headless MuJoCo; chromium for the web UI's browser test (Playwright drives it)
GL_PACKAGES="libegl1 libegl-mesa0 libopengl0 libgl1-mesa-dri chromium"
# shellcheck disable=SC2086
if ! dpkg -s $GL_PACKAGES >/dev/null 2>&1; then
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  # shellcheck disable=SC2086
  $SUDO apt-get install -y -qq $GL_PACKAGES >/dev/null
fi

# CPU PyTorch first: left to itself, pip would resolve `torch` to a multi-GB CUDA build.
python3 -m pip install -q torch==2.13.0
python3 -m pip install -q -e ".[test]"
echo "visavoid installed: try 'visavoid demo'"
