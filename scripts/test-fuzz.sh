#!/usr/bin/env bash
# The fuzz pass (README "Reliability"; .ci/run runs it after the ASan pass). Builds the libFuzzer
# targets (preset "fuzz": clang, ASan + UBSan, build-fuzz/) and runs each for a bounded time:
#   fuzz_mesh        the PLY/OBJ proxy loader        seeds tests/fuzz/corpus/mesh
#   fuzz_colmap      the COLMAP text loader          seeds tests/fuzz/corpus/colmap
#   fuzz_scene_json  scene.json and the sun          seeds tests/fuzz/corpus/scene_json
#   fuzz_image       the photo loader (OIIO)         seeds tests/fuzz/corpus/image
# Every run first replays its seeds and tests/fuzz/regressions/<target>/ (past crashes), then
# mutates. Any crash, sanitizer report, leak, timeout or out-of-memory fails this script; the
# input is kept in build-fuzz/artifacts/<target>/ (reproduce: build-fuzz/fuzz/fuzz_<target> FILE).
# Fix it in native/src/io/, then add the input to tests/fuzz/regressions/<target>/.
# Each target runs a fixed number of inputs (about a minute each on an idle 2-core machine), with
# FUZZ_SECONDS as a cap: a time-bounded run explores further on a faster machine, so the same commit
# could pass here and fail in CI; with -runs and -seed the inputs are the same on every machine.
#   FUZZ_RUNS     inputs per target (default: mesh 20000, colmap and scene_json 1000000, image 4000)
#   FUZZ_SECONDS  cap in seconds per target (default 120)     FUZZ_SEED  libFuzzer seed (default 1)
#   FUZZ_TARGETS  the targets to run (default "mesh colmap scene_json image")
# A finding that cannot be fixed at once is recorded in tests/fuzz/open/README.md and its target
# leaves the default list until it is fixed.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
bash scripts/install-deps.sh
seconds=${FUZZ_SECONDS:-120}
declare -A default_runs=([mesh]=20000 [colmap]=1000000 [scene_json]=1000000 [image]=4000)
seed=${FUZZ_SEED:-1}
read -r -a targets <<<"${FUZZ_TARGETS:-mesh colmap scene_json image}"

start=$SECONDS
cmake --preset fuzz >/dev/null
cmake --build build-fuzz -j"$(nproc)" --target "${targets[@]/#/fuzz_}"
built=$SECONDS

export ASAN_OPTIONS=detect_leaks=1:allocator_may_return_null=0
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
export LSAN_OPTIONS=suppressions=$root/scripts/lsan.supp
failed=()
summary=()
for target in "${targets[@]}"; do
  seeds=tests/fuzz/corpus/$target
  regressions=tests/fuzz/regressions/$target
  if [ -z "$(ls -A "$seeds" 2>/dev/null)" ]; then
    echo "test-fuzz: no seeds in $seeds: refusing to pass" >&2
    exit 1
  fi
  work=build-fuzz/corpus/$target  # grows across local runs; never committed
  artifacts=build-fuzz/artifacts/$target
  mkdir -p "$work" "$artifacts" "$regressions"
  log=build-fuzz/fuzz_$target.log
  target_start=$SECONDS
  rc=0
  asan=$ASAN_OPTIONS
  # lsan.supp's OpenImageIO suppression needs full malloc stacks (slower: the image target only).
  [ "$target" = image ] && asan=$asan:fast_unwind_on_malloc=0
  # -rss_limit_mb / -malloc_limit_mb: a loader that allocates what a corrupt header claims is a
  # finding (Blender would swap or be killed); -timeout: one input may not take 10 s.
  target_runs=${FUZZ_RUNS:-${default_runs[$target]:-10000}}
  ASAN_OPTIONS=$asan build-fuzz/fuzz/fuzz_"$target" -seed="$seed" -runs="$target_runs" -max_total_time="$seconds" -timeout=10 \
    -rss_limit_mb=2048 -malloc_limit_mb=1024 -max_len=65536 -print_final_stats=1 \
    -dict=tests/fuzz/dict/$target.dict -artifact_prefix="$artifacts/" \
    "$work" "$seeds" "$regressions" >"$log" 2>&1 || rc=$?
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  cover=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | cut -d' ' -f2)
  summary+=("$target: ${runs:-?} inputs, coverage ${cover:-?} edges, $((SECONDS - target_start)) s")
  if [ "$rc" -ne 0 ]; then
    echo "test-fuzz: fuzz_$target failed (exit $rc); its log:" >&2
    tail -60 "$log" >&2
    ls -l "$artifacts" >&2
    failed+=("$target")
  fi
done

printf 'test-fuzz: %s\n' "${summary[@]}" >&2
echo "test-fuzz: build $((built - start)) s, fuzzing $((SECONDS - built)) s (seed $seed," \
     "fixed inputs per target, cap $seconds s), total $((SECONDS - start)) s" >&2
if [ ${#failed[@]} -ne 0 ]; then
  echo "test-fuzz: crashes in: ${failed[*]} (inputs under build-fuzz/artifacts/)" >&2
  exit 1
fi
