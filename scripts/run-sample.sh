#!/usr/bin/env bash
# THE main job (README): installs what is missing, builds, and runs Sunshift on the bundled
# sample scene, writing into out/sample/: info, decompose (layers, lighting, casters), eval
# against the ground truth (when the scene has one), and a relight for a new sun (+30° azimuth,
# same elevation as the photographed sun) into out/sample/relit/demo/.
set -euo pipefail
cd "$(dirname "$0")/.."
scene=${1:-samples/courtyard}
out=${2:-out/sample}
bash scripts/install-deps.sh
bash scripts/build.sh
sunshift=build/bin/sunshift
mkdir -p "$out"
"$sunshift" info "$scene" | tee "$out/info.txt"
"$sunshift" info "$scene" --json -q > "$out/info.json"
"$sunshift" -q decompose "$scene" -o "$out"
# Scoring needs ground truth; the bundled sample has it, a user's scene may not.
if grep -q '"gt"' "$scene/scene.json"; then
  "$sunshift" -q eval "$scene" "$out" --json "$out/report.json"
fi
# The new sun: the photographed one (lighting.json) turned 30° about world Z (the sample's up).
read -r x y z < <(/usr/bin/python3 - "$out/lighting.json" <<'PY'
import json, math, sys
d = json.load(open(sys.argv[1]))["sun"]["direction"]
a = math.radians(30)
print(d[0] * math.cos(a) - d[1] * math.sin(a), d[0] * math.sin(a) + d[1] * math.cos(a), d[2])
PY
)
"$sunshift" -q relight "$out" --sun-dir "$x" "$y" "$z" --tag demo
echo "run-sample: outputs in $out (relit views in $out/relit/demo/)" >&2
