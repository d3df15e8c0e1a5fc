#!/usr/bin/env bash
# THE test command (README, CI): installs what is missing, builds, and runs all three kinds of
# tests through CTest: C++ (GoogleTest), Python (pytest on /usr/bin/python3), Blender (pytest
# driving `blender -b`). Fails if any kind has no test registered or any test fails or skips.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
cd build
for label in cpp python blender; do
  count=$(ctest -N -L "^${label}\$" | sed -n 's/^Total Tests: //p')
  if [ "${count:-0}" -eq 0 ]; then
    echo "test.sh: no '$label' tests registered: refusing to pass" >&2
    exit 1
  fi
done
ctest --output-on-failure -j2
