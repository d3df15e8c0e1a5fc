#!/usr/bin/env bash
# The ASan + UBSan pass (README "Reliability"; .ci/run runs it after the normal tests). Builds the
# "asan" preset into build-asan/ and runs, against the sanitized code:
#   1. the C++ unit tests, in one process, with LeakSanitizer;
#   2. the Python tests: the CLI from build-asan/bin, the module with libasan preloaded into
#      /usr/bin/python3 (tests/CMakeLists.txt sets that up);
#   3. the Blender tests, with the sanitized module inside Blender (libasan preloaded into Blender);
#   4. LeakSanitizer on the CLI over the bad-input corpus (info on every case, decompose on the
#      valid ones).
# UBSan is fatal (-fno-sanitize-recover=all); a sanitizer finding exits 99 and fails this script.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
bash scripts/install-deps.sh
start=$SECONDS
cmake --preset asan >/dev/null
cmake --build build-asan -j"$(nproc)"
built=$SECONDS

export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1:exitcode=99
export LSAN_OPTIONS=suppressions=$root/scripts/lsan.supp
# Full malloc stacks, so that the third-party suppressions in lsan.supp can match.
leak_checks=exitcode=99:detect_leaks=1:fast_unwind_on_malloc=0:detect_stack_use_after_return=1

tests=$(build-asan/native/sunshift_tests --gtest_list_tests | grep -c '^  ' || true)
if [ "${tests:-0}" -eq 0 ]; then
  echo "test-asan: no C++ tests found: refusing to pass" >&2
  exit 1
fi
ASAN_OPTIONS=$leak_checks build-asan/native/sunshift_tests --gtest_brief=1
cpp_done=$SECONDS

for label in python blender; do
  count=$(cd build-asan && ctest -N -L "^${label}\$" | sed -n 's/^Total Tests: //p')
  if [ "${count:-0}" -eq 0 ]; then
    echo "test-asan: no '$label' tests registered: refusing to pass" >&2
    exit 1
  fi
done
(cd build-asan && ctest --output-on-failure -L '^(python|blender)$')
pytest_done=$SECONDS

# One CLI run under LeakSanitizer; a leak report is re-checked with full malloc stacks, which the
# third-party suppressions need (fast unwinding stops in libstdc++; full stacks cost ~1 s a run).
sanitized_cli() {
  local rc=0
  ASAN_OPTIONS=$fast_leak_checks build-asan/bin/sunshift -q "$@" >/dev/null 2>"$scratch/stderr" || rc=$?
  if [ "$rc" -eq 99 ] && grep -q "LeakSanitizer: detected memory leaks" "$scratch/stderr"; then
    rc=0
    ASAN_OPTIONS=$leak_checks build-asan/bin/sunshift -q "$@" >/dev/null 2>"$scratch/stderr" || rc=$?
  fi
  return "$rc"
}

failed=0
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
fast_leak_checks=exitcode=99:detect_leaks=1:detect_stack_use_after_return=1
for dir in tests/data/bad/*/; do
  commands=info
  case "$(basename "$dir")" in valid_*) commands="info decompose" ;; esac
  for command in $commands; do
    rc=0
    if [ "$command" = info ]; then
      sanitized_cli info "$dir" || rc=$?
    else
      sanitized_cli decompose "$dir" -o "$scratch/out" || rc=$?
    fi
    if [ "$rc" -ne 0 ] && [ "$rc" -ne 1 ]; then  # 1: the case's documented bad-input error
      echo "test-asan: sunshift $command $dir exited $rc:" >&2
      cat "$scratch/stderr" >&2
      failed=1
    fi
    rm -rf "$scratch/out"
  done
done
if [ "$failed" -ne 0 ]; then
  echo "test-asan: sanitizer findings in the CLI leak checks" >&2
  exit 1
fi
echo "test-asan: build $((built - start)) s, C++ tests $((cpp_done - built)) s," \
     "Python + Blender tests $((pytest_done - cpp_done)) s, CLI leak checks $((SECONDS - pytest_done)) s," \
     "total $((SECONDS - start)) s" >&2
