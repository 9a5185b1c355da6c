#!/usr/bin/env bash
# Installs everything Dream2Real and its tests need on a fresh Debian/Ubuntu machine.
# torch goes first and pinned: an unpinned torch requirement would pull a multi-GB CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
need=()
for pkg in libusb-1.0-0 libgl1 libgomp1; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if [ ${#need[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}" >/dev/null
fi
python -m pip install -q --disable-pip-version-check "torch==${DREAM2REAL_TORCH:-2.13.0}"
python -m pip install -q --disable-pip-version-check -e ".[dev]"
