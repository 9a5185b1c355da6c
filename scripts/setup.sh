#!/usr/bin/env bash
# Installs Dream2Real and everything its tests need into a virtual environment (.venv/ beside this
# folder) on a fresh Debian/Ubuntu machine that has only the system Python 3.10+.
#
# Why a venv: a stock Debian/Ubuntu Python refuses `pip install` outside one (PEP 668), and has no
# `python` command. The venv gives both, on stock machines and on ones with a user-level Python.
# torch goes first and pinned: an unpinned torch requirement would pull a multi-GB CUDA build.
#
# Environment: PYTHON (the interpreter to build the venv from; default python3),
# DREAM2REAL_VENV (where; default .venv), DREAM2REAL_TORCH (default 2.13.0),
# DREAM2REAL_EXTRAS (default dev,ray: the tests' extras).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
venv=${DREAM2REAL_VENV:-$root/.venv}
py=${PYTHON:-python3}
say() { echo "setup: $*" >&2; }

if [ "$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi
apt_install() {
  say "installing Debian packages: $*"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "$@" >/dev/null
}

if ! command -v "$py" >/dev/null 2>&1; then
  say "no '$py' on PATH: install Python 3.10 or newer (apt-get install python3), or set PYTHON=/path/to/python3"
  exit 1
fi
if ! "$py" -c 'import sys; sys.exit(sys.version_info < (3, 10))'; then
  say "$("$py" --version 2>&1) is too old: Dream2Real needs Python 3.10 or newer (set PYTHON=/path/to/python3.10+)"
  exit 1
fi

# Open3D's and PyBullet's shared-library needs, and the venv module (Debian ships it separately,
# as python3.X-venv, which carries ensurepip).
need=()
for pkg in libusb-1.0-0 libgl1 libgomp1; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if ! "$py" -c 'import ensurepip, venv' >/dev/null 2>&1; then
  need+=("python3-venv" "python$("$py" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')-venv")
fi
if [ ${#need[@]} -gt 0 ]; then
  apt_install "${need[@]}"
fi

# A venv left half-made by an interrupted run (no working pip) is made again.
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -m pip --version >/dev/null 2>&1; then
  say "creating the virtual environment $venv"
  rm -rf "$venv"
  "$py" -m venv "$venv"
fi
pip=("$venv/bin/python" -m pip install -q --disable-pip-version-check)

torch_version=${DREAM2REAL_TORCH:-2.13.0}
if ! "$venv/bin/python" -c "import torch, sys; sys.exit(torch.__version__.split('+')[0] != '$torch_version')" \
    >/dev/null 2>&1; then
  say "installing torch $torch_version (the CPU build from download.pytorch.org where it can be reached)"
  # The CPU wheel index first (a few hundred MB instead of a CUDA build of several GB); where that
  # index cannot be reached, pip's own configuration (PyPI, a mirror, a local wheel folder) decides.
  "${pip[@]}" --retries 1 --timeout 15 --index-url https://download.pytorch.org/whl/cpu \
      "torch==$torch_version" 2>/dev/null || "${pip[@]}" "torch==$torch_version"
fi
say "installing dream2real[${DREAM2REAL_EXTRAS:-dev,ray}]"
"${pip[@]}" -e ".[${DREAM2REAL_EXTRAS:-dev,ray}]"
say "done: run $venv/bin/dream2real (or 'source $venv/bin/activate' first)"
