#!/usr/bin/env bash
# One-time set-up on a fresh Debian/Ubuntu machine: the system libraries for headless EGL
# rendering, a virtual environment in .venv and xrobot installed into it (editable, with tests).
# Idempotent: rerunning it only installs what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."

# MuJoCo renders off-screen through EGL; on a machine without a GPU, Mesa's software driver
# (libegl-mesa0 + libgl1-mesa-dri) provides it (~80 ms per 256x256 frame).
EGL_PKGS="libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri"
missing=""
for p in $EGL_PKGS; do dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"; done
if [ -n "$missing" ]; then
  if command -v apt-get >/dev/null 2>&1; then
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq $missing
  else
    echo "warning: install the EGL libraries ($missing) for off-screen video" >&2
  fi
fi

PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
# torch==2.13.0 is pinned in pyproject.toml: here it resolves to the local CPU wheel, where an
# unpinned torch would pull a multi-GB CUDA build.
# the test extra, Ray for `xrobot table --backend ray` (its test runs a local Ray), pyarrow for
# `xrobot export --format lerobot` (its test writes a dataset) and the RL baselines' libraries
# (stable-baselines3, scikit-learn, dtaidistance: --method cca / ifo / xirl)
.venv/bin/python -m pip install -q -e ".[test,ray,export,baselines]"
# robomimic 0.3's own SequenceDataset reads our demo files in a test; its source alone is needed
# (its dependencies pin versions robosuite 1.5.2 cannot share), so without its dependencies
.venv/bin/python -m pip install -q --no-deps robomimic==0.3.0
echo "xrobot installed in .venv ($(.venv/bin/xrobot --version))"
