#!/bin/sh
# The closed loops (sim/c) and the DE rollout (ocp/c) built with their own CMake file / the compiler's
# strict warnings as errors, for each shipped model, and cppcheck on them; any warning fails the script.
#   tests/fuzz/check_loops.sh            (PYTHON default .venv/bin/python: finds MuJoCo's headers)
set -eu
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
PY=${PYTHON:-$ROOT/.venv/bin/python}
MJ_INC=$("$PY" -c "import mujoco, os; print(os.path.join(os.path.dirname(mujoco.__file__), 'include'))")
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
for model in fatip3 hoap3seg chain4; do
  echo "sim/c loops, $model:"
  cmake -S "$ROOT/sim/c" -B "$WORK/$model" -DSTANDUP_MODEL=$model -DMUJOCO_INCLUDE_DIR="$MJ_INC" >/dev/null
  cmake --build "$WORK/$model" -j 2 >/dev/null
  echo "ocp/c rollout, $model:"
  cc -std=c99 -Wall -Wextra -Werror -pedantic -fsyntax-only -I "$ROOT/generated/$model" "$ROOT"/ocp/c/rollout.c
done
# The riccati core (ocp/c/riccati_kkt.c + riccati_ip.c): appended by ocp/riccati.py to CasADi's C of a
# problem's stage functions, so built here as that one translation unit with the stage functions
# declared (tests/c/riccati_decl.h); its runs are tests/test_riccati_c.py's (ASan, UBSan, memcheck).
echo "ocp/c riccati core:"
{ echo '#include "riccati_decl.h"'; cat "$ROOT/ocp/c/riccati_kkt.c" "$ROOT/ocp/c/riccati_ip.c"; } > "$WORK/riccati_core.c"
cc -std=c99 -Wall -Wextra -Werror -pedantic -fsyntax-only -I "$ROOT/tests/c" "$WORK/riccati_core.c"
if command -v clang >/dev/null; then
  clang -std=c99 -Wall -Wextra -Werror -pedantic -fsyntax-only -I "$ROOT/tests/c" "$WORK/riccati_core.c"
fi
echo "cppcheck (sim/c, ocp/c):"
cppcheck --enable=warning,performance,portability --error-exitcode=1 --inline-suppr --quiet \
  -I "$ROOT/generated/fatip3" -I "$ROOT/hoap3/controller" -I "$ROOT/sim/c" -I "$ROOT/tests/c" \
  --suppress=missingIncludeSystem "$ROOT"/sim/c/*.c "$ROOT"/ocp/c/rollout.c "$WORK/riccati_core.c"
echo "loops: ok"
