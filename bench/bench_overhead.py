"""The Python overhead of a riccati solve: ``StandupOCP.solve(problem, verify=False)``'s wall time
less the C core's own (its stats' ``t_total``), issue 15's "1000x faster than DE" (docs/solvers.md,
"Python overhead of a solve").

    .venv/bin/python bench/bench_overhead.py [--reps 60] [--others] [--out bench/out/bench_overhead.json]

Default problem (built-in cohort target), N = 100, trapezoidal, ``OCPConfig(solver="riccati")``
(the NLP compiled: the default).  The cases take turns in ``--rounds`` rounds of ``reps / rounds``
consecutive solves each (each case sees the same load; within a round a case runs as a loop of
solves does); per solve the difference wall - t_total, then medians over ``--reps`` (>= 30):

* ``cold``: the same problem again (what a re-plan of one problem costs: its bounds, parameters
  and start are served by the per-problem caches);
* ``cold_new``: a new problem every solve (its target scaled by 1 + 1e-9 k: a miss in every
  cache, the first solve of a problem);
* ``warm``: a re-solve from the last solution (``warm_start=True``) of a changed target;
* ``--others``: Ipopt's and fatrop's cold solves of the same problem (wall only), to show they are
  not slower.

Runs on any checkout with ``ocp.fatrop.fatrop_for`` (before/after: run it in two clones).
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hoap3.atomic import write_atomic  # noqa: E402
from humans import build_cohort  # noqa: E402
from ocp.collocation import OCPConfig, StandupOCP  # noqa: E402
from ocp.fatrop import fatrop_for  # noqa: E402
from ocp.problem import hoap3_problem  # noqa: E402

TARGET_US = 700.0          # the brief's: wall - t_total <= 0.7 ms (median, quiet machine)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=60)
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--others", action="store_true", help="also time Ipopt's and fatrop's cold solves")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "out" / "bench_overhead.json")
    args = ap.parse_args(argv)
    if args.reps < 30:
        ap.error("--reps must be >= 30 (medians of at least 30 solves)")
    if not 1 <= args.rounds <= args.reps:
        ap.error("--rounds must be in [1, reps]")
    tg = build_cohort().target
    prob = hoap3_problem(tg.s, tg.mean)
    changed = prob.with_(target=np.clip(prob.target * 1.03, 1e-3, 1))
    ocp = StandupOCP.for_problem(prob, OCPConfig(solver="riccati"))
    first = ocp.solve(prob, verify=False)                      # builds (or loads) the libraries
    core = fatrop_for(ocp, prob, "riccati")
    others = {name: StandupOCP.for_problem(prob, OCPConfig(solver=name)) for name in ("ipopt", "fatrop")} \
        if args.others else {}
    for o in others.values():
        o.solve(prob, verify=False)
    rows = {k: {"wall": [], "core": [], "diff": []} for k in ("cold", "cold_new", "warm")}
    other_wall = {name: [] for name in others}

    def one(case, fn, solver):
        t0 = time.perf_counter()
        res = fn()
        wall = time.perf_counter() - t0
        t_core = solver.stats()["t_total"]
        r = rows[case]
        r["wall"].append(wall)
        r["core"].append(t_core)
        r["diff"].append(wall - t_core)
        return res

    ocp.solve(changed, warm_start=True, verify=False)           # makes the warm solver
    per = [args.reps // args.rounds + (r < args.reps % args.rounds) for r in range(args.rounds)]
    k = 0
    for m in per:
        for _ in range(m):
            one("cold", lambda: ocp.solve(prob, verify=False), core.solver)
        for _ in range(m):
            k += 1
            new = prob.with_(target=prob.target * (1 + 1e-9 * k))
            one("cold_new", lambda: ocp.solve(new, verify=False), core.solver)
        for _ in range(m):
            ocp.solve(prob, verify=False)
            one("warm", lambda: ocp.solve(changed, warm_start=True, verify=False), core._warm_solver)
        for name, o in others.items():
            for _ in range(m):
                t0 = time.perf_counter()
                o.solve(prob, verify=False)
                other_wall[name].append(time.perf_counter() - t0)
    med = {case: {f"{key}_ms": 1e3 * statistics.median(v) for key, v in r.items()} for case, r in rows.items()}
    print(f"== riccati, default problem (N = 100, trapezoidal): medians of {args.reps} solves in {args.rounds} rounds")
    print(f"{'case':10s} {'wall ms':>9s} {'core ms':>9s} {'wall-core us':>13s}")
    for case, m in med.items():
        print(f"{case:10s} {m['wall_ms']:9.3f} {m['core_ms']:9.3f} {1e3 * m['diff_ms']:13.1f}")
    ok = 1e3 * med["cold"]["diff_ms"] <= TARGET_US
    print(f"cold overhead {1e3 * med['cold']['diff_ms']:.0f} us (target <= {TARGET_US:.0f} us: "
          f"{'met' if ok else 'NOT met'}); share of the wall time "
          f"{med['cold']['diff_ms'] / med['cold']['wall_ms']:.1%}; KL {first.kl:.12g}, {first.nit} iterations")
    out = {"reps": args.reps, "medians": med, "kl": first.kl, "iterations": first.nit, "target_us": TARGET_US,
           "cold_target_met": ok}
    for name, walls in other_wall.items():
        out[f"{name}_cold_wall_ms"] = 1e3 * statistics.median(walls)
        print(f"{name} cold wall {out[f'{name}_cold_wall_ms']:.2f} ms (median)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(args.out, json.dumps(out, indent=1))
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
