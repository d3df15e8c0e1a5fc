#!/usr/bin/env bash
# Configures and builds Sunshift (Release) into build/: the CLI build/bin/sunshift, the module
# blender_addon/sunshift/_native*.so, and the test binaries. Pass --asan for build-asan/.
set -euo pipefail
cd "$(dirname "$0")/.."
preset=release
[ "${1:-}" = "--asan" ] && preset=asan
cmake --preset "$preset" >/dev/null
build_dir=build
[ "$preset" = asan ] && build_dir=build-asan
cmake --build "$build_dir" -j"$(nproc)"
