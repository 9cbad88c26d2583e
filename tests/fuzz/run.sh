#!/bin/sh
# Coverage-guided fuzzing of the hand-written controller C, then its static analysis.
#   tests/fuzz/run.sh [SECONDS]     (default 60 s per target; needs clang with libFuzzer, cppcheck,
#                                    clang-tidy: apt packages clang, cppcheck, clang-tidy)
# Builds each target (fuzz_<name>.c) with clang -fsanitize=fuzzer,address,undefined, runs it for
# SECONDS from its seed corpus (tests/fuzz/corpus/<name>/, never modified: new inputs go to a temporary
# folder), and exits non-zero on a crash, a sanitizer report or an invariant failure (the input is
# kept as tests/fuzz/crash-<name>-*: add it to the corpus as a regression once fixed).  Then
# cppcheck on the controller's C (library, unit tests, fuzz targets, benchmark) and clang-tidy on
# standup_controller.c; any finding fails the script.
set -eu
SECONDS_PER_TARGET=${1:-60}
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
CTL="$ROOT/hoap3/controller"
GEN="$ROOT/generated/fatip3"
WORK=$(mktemp -d "${TMPDIR:-/tmp}/standup-fuzz.XXXXXX")
trap 'rm -rf "$WORK"' EXIT INT TERM
CC=${CC_FUZZ:-clang}
status=0

for target in blob step; do
  exe="$WORK/fuzz_$target"
  "$CC" -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -fno-sanitize=function \
    -I"$CTL" -I"$GEN" -I"$HERE" "$HERE/fuzz_$target.c" "$CTL/standup_controller.c" "$GEN/fatip3.c" \
    "$GEN/fatip3_casadi.c" -lm -o "$exe"
  mkdir -p "$WORK/new_$target"
  echo "fuzz_$target: ${SECONDS_PER_TARGET} s from $(ls "$HERE/corpus/$target" | wc -l) seeds"
  if ! UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 "$exe" -max_total_time="$SECONDS_PER_TARGET" \
       -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix="$HERE/crash-$target-" \
       "$WORK/new_$target" "$HERE/corpus/$target" > "$WORK/log_$target" 2>&1; then
    tail -n 40 "$WORK/log_$target"
    echo "fuzz_$target: FAILED (input kept as $HERE/crash-$target-*)"
    status=1
  else
    grep -E "^stat::number_of_executed_units|^stat::peak_rss_mb|cov:" "$WORK/log_$target" | tail -n 3
    echo "fuzz_$target: clean"
  fi
done

echo "cppcheck:"
cppcheck --enable=warning,performance,portability --error-exitcode=1 --inline-suppr --quiet \
  -I"$CTL" -I"$HERE" "$CTL/standup_controller.c" "$CTL/test_controller.c" "$CTL/test_watchdogs.c" "$HERE/fuzz_blob.c" "$HERE/fuzz_step.c" \
  "$HERE/replay_main.c" "$ROOT/bench/c/bench_controller.c" || status=1
echo "clang-tidy:"
if ! clang-tidy --quiet --warnings-as-errors='*' \
     --checks='-*,clang-analyzer-*,bugprone-*,-bugprone-easily-swappable-parameters,cert-flp30-c,cert-err34-c,misc-redundant-expression' \
     "$CTL/standup_controller.c" -- -std=c99 -I"$CTL" -I"$GEN" > "$WORK/tidy" 2>&1; then
  cat "$WORK/tidy"; status=1
fi
[ "$status" -eq 0 ] && echo "fuzzing and static analysis: clean"
exit "$status"
