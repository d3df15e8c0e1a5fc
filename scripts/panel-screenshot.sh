#!/usr/bin/env bash
# Screenshot of the Sunshift sidebar panel for the README and docs/blender.md: Blender with a
# window under Xvfb (package xvfb, from scripts/install-deps.sh), the add-on from this tree, the
# fixture scene imported and decomposed.  Usage: bash scripts/panel-screenshot.sh [OUT.png]
set -euo pipefail
cd "$(dirname "$0")/.."
out=$(realpath -m "${1:-docs/sunshift_panel.png}")
ls blender_addon/sunshift/_native*.so >/dev/null 2>&1 || { echo "panel-screenshot: build the module first (scripts/build.sh)" >&2; exit 1; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$work/scripts/addons"
cp -r blender_addon/sunshift "$work/scripts/addons/"
rm -rf "$work/scripts/addons/sunshift/__pycache__"
# Opening a file skips the splash screen, which would cover part of the window.
blender -b --factory-startup --python-expr \
  "import bpy; bpy.ops.wm.save_as_mainfile(filepath='$work/start.blend')" >/dev/null 2>&1
BLENDER_USER_SCRIPTS="$work/scripts" PYTHONDONTWRITEBYTECODE=1 \
  xvfb-run -a -s "-screen 0 1400x1000x24" \
  blender "$work/start.blend" --factory-startup --python-exit-code 1 --python scripts/panel_screenshot.py -- \
  "$out" "$PWD/tests/data/fixture_scene" "$work" 2>&1 | grep -E "^panel_screenshot.py" || true
[ -s "$out" ] || { echo "panel-screenshot: no screenshot written" >&2; exit 1; }
