#!/usr/bin/env bash
# Build the libFuzzer target of the generated C API (tests/fuzz/generated_fuzz.c, model fatip3) with
# clang -fsanitize=fuzzer,address,undefined and run it for SECONDS (default 60) from the committed seed
# corpus tests/fuzz/corpus/generated/ (read only: new inputs go to a temporary folder).
# Exit status: 0 when no crash was found, non-zero otherwise (the crashing input is kept and named).
#   tests/fuzz/run_generated.sh [SECONDS]          needs: clang (apt: clang, libclang-rt-dev)
set -euo pipefail
seconds="${1:-60}"
case "$seconds" in ''|*[!0-9]*) echo "usage: $0 [SECONDS]  (a whole number, got '$seconds')" >&2; exit 2;; esac
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
model="$root/generated/fatip3"
work="$(mktemp -d "${TMPDIR:-/tmp}/standup-fuzz-generated.XXXXXX")"
exe="$work/generated_fuzz"
clang -g -O1 -std=c99 -Wall -Wextra -Werror -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
  -I"$model" "$here/generated_fuzz.c" "$model/fatip3.c" "$model/fatip3_casadi.c" -o "$exe" -lm
mkdir -p "$work/corpus" "$work/crashes"
echo "fuzzing the generated C API for ${seconds} s (work folder $work)" >&2
set +e
UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 ASAN_OPTIONS=abort_on_error=1 \
  "$exe" -max_total_time="$seconds" -timeout=5 -print_final_stats=1 -artifact_prefix="$work/crashes/" \
  "$work/corpus" "$here/corpus/generated" >"$work/fuzz.log" 2>&1
status=$?
set -e
tail -n 12 "$work/fuzz.log" >&2
if [ "$status" -ne 0 ]; then
  echo "FAILED (exit $status): crashing input(s) in $work/crashes/: $(ls "$work/crashes" | tr '\n' ' ')" >&2
  echo "reproduce: $exe $work/crashes/<file>; keep it as a regression seed in tests/fuzz/corpus/generated/" >&2
  exit 1
fi
rm -rf "$work"
echo "no crash in ${seconds} s" >&2
