#!/usr/bin/env bash
# THE main job (README): installs what is missing, builds, and runs Sunshift on the bundled
# sample scene, writing into out/sample/. Runs every stage that is built so far and says plainly
# which are not (they exit 2 with "not implemented yet").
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
stages=("decompose $scene -o $out")
# Scoring needs ground truth; the bundled sample has it, a user's scene may not.
grep -q '"gt"' "$scene/scene.json" && stages+=("eval $scene $out --json $out/report.json")
stages+=("relight $out --sun-dir 0.3 -0.4 0.866 --tag demo")
for stage in "${stages[@]}"; do
  set +e
  # shellcheck disable=SC2086
  "$sunshift" -q $stage
  rc=$?
  set -e
  if [ $rc -eq 2 ]; then
    echo "run-sample: '${stage%% *}' is not built yet; stopping after the stages that are." >&2
    exit 0
  fi
  [ $rc -eq 0 ] || exit $rc
done
echo "run-sample: outputs in $out" >&2
