"""Mesh sequencing's coarse grid, scanned: riccati's cold solve of the default problem by mesh
sequencing from K intervals for each K given, beside the plain cold solve, in one run (docs/solvers.md,
"Mesh sequencing", "Which coarse grid").

    .venv/bin/python bench/bench_coarse_grid.py [--grids 10 15 20 25 30 40 50] [--tols 1e-8] [--reps 25] [--out bench/out/bench_coarse_grid.json]

Default problem (built-in cohort target, HOAP-3 Table I, real postures), N = 100, trapezoidal.  The
solvers take turns (one cold solve of each per repetition, so each sees the same load); per K: the
median wall time of ``StandupOCP.solve(problem, verify=False)``, the median C core time of each grid
(the coarse solver's and the refined solver's own ``t_total``), both grids' iterations, the KL against
the plain cold solve's, and whether the seat-off instant is a node of the coarse grid (K * s_seat-off an
integer: the coarse problem then puts the ZMP rows' switch where the fine one does).  ``--tols``: each
grid (and the plain solve) at each of these tolerances (``OCPConfig.tol``; the KL then against the plain
solve at the default 1e-8): what a looser tolerance buys and what it costs in KL.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hoap3.atomic import write_atomic  # noqa: E402
from humans import build_cohort  # noqa: E402
from ocp import coarse_intervals_problem  # noqa: E402
from ocp.collocation import OCPConfig, StandupOCP  # noqa: E402
from ocp.fatrop import fatrop_for  # noqa: E402
from ocp.problem import hoap3_problem  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grids", type=int, nargs="+", default=[10, 15, 20, 25, 30, 40, 50],
                    help="the coarse grids' intervals K (OCPConfig.coarse_intervals)")
    ap.add_argument("--tols", type=float, nargs="+", default=[OCPConfig().tol],
                    help="the solves' tolerances (OCPConfig.tol; each grid at each)")
    ap.add_argument("--reps", type=int, default=25, help="cold solves of each (medians)")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "out" / "bench_coarse_grid.json")
    args = ap.parse_args(argv)
    if args.reps < 1:
        ap.error("--reps: need at least 1")
    for tol in args.tols:
        if not 0 < tol < 1:
            ap.error(f"--tols {tol}: need a tolerance in (0, 1)")
    N = OCPConfig().n_intervals
    for K in args.grids:
        why = coarse_intervals_problem(K, N, "riccati", "trapezoidal")
        if why or K == 0:
            ap.error(f"--grids {K}: {why or 'need a coarse grid (K >= 2)'}")
    tg = build_cohort().target
    prob = hoap3_problem(tg.s, tg.mean)
    seat_off = float(prob.seat_off)
    tols = list(dict.fromkeys(args.tols))
    grids = [(K, tol) for tol in tols for K in [0] + list(dict.fromkeys(args.grids))]
    # the reference: the plain solve at the default tolerance
    tight = StandupOCP.for_problem(prob, OCPConfig(solver="riccati")).solve(prob, verify=False)
    runs = {}
    for K, tol in grids:
        o = StandupOCP.for_problem(prob, OCPConfig(solver="riccati", coarse_intervals=K, tol=tol))
        o.solve(prob, verify=False)                      # built, the libraries loaded, the coarse grid made
        fo = fatrop_for(o, prob, "riccati")
        if fo.backend != "riccati":
            raise SystemExit(f"riccati is not available here: {fo.library_note}")
        runs[K, tol] = {"ocp": o, "fo": fo, "wall": [], "coarse_core": [], "fine_core": [], "res": None}
    for _ in range(args.reps):
        for K, tol in grids:
            r = runs[K, tol]
            t0 = time.perf_counter()
            res = r["ocp"].solve(prob, verify=False)
            r["wall"].append(time.perf_counter() - t0)
            if K == 0:
                r["fine_core"].append(r["fo"].solver.stats()["t_total"])
            else:
                r["coarse_core"].append(r["fo"]._coarse_solver(prob).solver.stats()["t_total"])
                r["fine_core"].append(r["fo"]._refined().stats()["t_total"])
            r["res"] = res
    rows = []
    print(f"== riccati cold solve of the default problem (N = {N}), plain and by mesh sequencing; {args.reps} turns; "
          f"dKL: against the plain solve at tol {OCPConfig().tol:g}")
    print(f"  {'K':>5} {'tol':>6} {'wall ms':>8} {'coarse ms':>9} {'fine ms':>8} {'coarse it':>9} {'fine it':>7} {'dKL':>9}  "
          f"seat-off node")
    for K, tol in grids:
        r, res = runs[K, tol], runs[K, tol]["res"]
        seq = res.extra.get("sequence") or {}
        coarse_it = int(seq.get("iterations", 0))
        row = {"coarse_intervals": K, "tol": tol, "wall_median_ms": statistics.median(r["wall"]) * 1e3,
               "coarse_core_median_ms": statistics.median(r["coarse_core"]) * 1e3 if r["coarse_core"] else 0.0,
               "fine_core_median_ms": statistics.median(r["fine_core"]) * 1e3,
               "coarse_iterations": coarse_it, "fine_iterations": res.nit - coarse_it,
               "kl": res.kl, "kl_minus_plain": res.kl - tight.kl, "success": res.success,
               "fallback": seq.get("fallback"),
               "seat_off_is_coarse_node": None if not K else
               bool(abs(K * seat_off - round(K * seat_off)) < 1e-9)}
        rows.append(row)
        node = "" if row["seat_off_is_coarse_node"] is None else ("yes" if row["seat_off_is_coarse_node"] else "no")
        print(f"  {'plain' if K == 0 else K:>5} {tol:6.0e} {row['wall_median_ms']:8.2f} {row['coarse_core_median_ms']:9.2f} "
              f"{row['fine_core_median_ms']:8.2f} {row['coarse_iterations']:9d} {row['fine_iterations']:7d} "
              f"{row['kl_minus_plain']:9.1e}  {node}{'  fallback: ' + row['fallback'] if row['fallback'] else ''}")
    report = {"problem": "default (cohort target, Table I, real postures)", "n_intervals": N, "reps": args.reps,
              "seat_off": seat_off, "grids": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(args.out, json.dumps(report, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
