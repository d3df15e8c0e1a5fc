#!/usr/bin/env bash
# Installs everything Sunshift needs to build, test and run, from Debian 12's packages only.
# Idempotent: packages already present are left alone; safe to run on every CI run.
set -euo pipefail

packages=(
  # toolchain
  build-essential cmake pkg-config git
  # the host application and the Python it embeds (3.11)
  blender python3 python3-dev python3-numpy python3-pytest
  # scripts/panel-screenshot.sh: Blender with a window on a virtual X display
  xvfb xauth
  # bench/ plots (speed against error)
  python3-matplotlib
  # native dependencies (what each is for: README "Dependencies")
  libembree-dev libtbb-dev libeigen3-dev libceres-dev
  libopenimageio-dev libopenexr-dev libassimp-dev
  nlohmann-json3-dev libcli11-dev pybind11-dev libboost-graph-dev
  libgtest-dev googletest
  # samples/generate/exr_io.py deflates the generator's EXRs with it (ctypes)
  libdeflate0
  # the fuzz pass (scripts/test-fuzz.sh): clang with libFuzzer and the sanitizer runtimes
  clang-14 libclang-rt-14-dev
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present" >&2
  exit 0
fi

echo "install-deps: installing ${missing[*]}" >&2
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "install-deps: done" >&2
