"""Mesh sequencing's fine solve alone, at other tolerances and barrier floors (docs/solvers.md, "Which
coarse grid"): riccati's coarse-grid solution of the default problem refined to the fine grid
(``FatropOCP._refine``, as a sequenced cold solve makes it), then solved on the fine grid from there
with each (tol, mu) given: the barrier parameter starting at and held above mu (mu_init = mu_min = mu),
the convergence test at tol.  What it shows: how many of the fine grid's iterations the tolerance costs
once the barrier's floor no longer moves with it (a sequenced solve's fine grid runs at the OCP's tol,
its floor min(tol, 1e-4) / 10).

    .venv/bin/python bench/bench_sequence_fine.py [--grids 10 20 25] [--tols 1e-8 1e-6 1e-5 1e-4] [--mus 1e-9] [--reps 15] [--out bench/out/bench_sequence_fine.json]

Per (K, tol, mu): the fine solve's iterations, the median of its C core time (``t_total``) over
``--reps`` solves (the settings take turns), its KL against the plain cold solve's at the default
tolerance, its primal and dual infeasibility and its status.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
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
    ap.add_argument("--grids", type=int, nargs="+", default=[10, 20, 25], help="coarse grids K")
    ap.add_argument("--tols", type=float, nargs="+", default=[1e-8, 1e-6, 1e-5, 1e-4], help="the fine solve's tol")
    ap.add_argument("--mus", type=float, nargs="+", default=[1e-9], help="its barrier floor (and start)")
    ap.add_argument("--reps", type=int, default=15)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "out" / "bench_sequence_fine.json")
    args = ap.parse_args(argv)
    if args.reps < 1:
        ap.error("--reps: need at least 1")
    N = OCPConfig().n_intervals
    for K in args.grids:
        why = coarse_intervals_problem(K, N, "riccati", "trapezoidal")
        if why or K == 0:
            ap.error(f"--grids {K}: {why or 'need a coarse grid (K >= 2)'}")
    for tol in args.tols:
        if not 0 < tol < 1:
            ap.error(f"--tols {tol}: need a tolerance in (0, 1)")
    for mu in args.mus:
        if not (0 < mu < min(min(args.tols), 1e-4)):
            ap.error(f"--mus {mu}: need 0 < mu < min(tol, 1e-4) (the core's convergence test)")
    tg = build_cohort().target
    prob = hoap3_problem(tg.s, tg.mean)
    tight = StandupOCP.for_problem(prob, OCPConfig(solver="riccati")).solve(prob, verify=False)
    cases = []
    for K in dict.fromkeys(args.grids):
        o = StandupOCP.for_problem(prob, OCPConfig(solver="riccati", coarse_intervals=K))
        o.solve(prob, verify=False)
        fo = fatrop_for(o, prob, "riccati")
        if fo.backend != "riccati":
            raise SystemExit(f"riccati is not available here: {fo.library_note}")
        data = fo._problems.get(prob)
        fc = fo._coarse_solver(prob)
        (sol, st), = fc.solver.solve_batch([fc._problems.get(prob).start()], problem=fc._problems.get(prob).core,
                                           threads=1)
        if not st["success"]:
            raise SystemExit(f"K = {K}: the coarse solve failed ({st['return_status']})")
        start = fo._refine(sol, fc._N)
        for tol in dict.fromkeys(args.tols):
            for mu in dict.fromkeys(args.mus):
                solver = fo._make_solver(f"fine_{K}_{tol:g}_{mu:g}", {"mu_init": mu, "mu_min": mu, "tol": tol})
                cases.append({"K": K, "tol": tol, "mu": mu, "fo": fo, "data": data, "solver": solver, "start": start,
                              "core": [], "last": None})
    for _ in range(args.reps):
        for c in cases:
            z, lx, lg = c["start"]
            (s2, st2), = c["solver"].solve_batch([z], problem=c["data"].core, threads=1, lam_x0s=[lx], lam_g0s=[lg])
            c["core"].append(st2["t_total"])
            c["last"] = (s2, st2)
    rows = []
    print(f"== the fine grid's solve (N = {N}) from the refined coarse solution; {args.reps} turns; dKL: against the "
          f"plain cold solve at tol {OCPConfig().tol:g}")
    print(f"  {'K':>3} {'tol':>6} {'mu':>6} {'it':>3} {'core ms':>8} {'dKL':>9} {'inf_pr':>8} {'inf_du':>8}  status")
    for c in cases:
        s2, st2 = c["last"]
        kl = c["fo"]._out(c["data"], s2, st2, 0.0)["kl"]
        row = {"coarse_intervals": c["K"], "tol": c["tol"], "mu": c["mu"], "iterations": int(st2["iter_count"]),
               "core_median_ms": statistics.median(c["core"]) * 1e3, "kl": kl, "kl_minus_plain": kl - tight.kl,
               "inf_pr": st2["inf_pr"], "inf_du": st2["inf_du"], "status": st2["return_status"],
               "success": bool(st2["success"])}
        rows.append(row)
        print(f"  {c['K']:3d} {c['tol']:6.0e} {c['mu']:6.0e} {row['iterations']:3d} {row['core_median_ms']:8.2f} "
              f"{row['kl_minus_plain']:+9.1e} {row['inf_pr']:8.1e} {row['inf_du']:8.1e}  {row['status']}")
    report = {"problem": "default (cohort target, Table I, real postures)", "n_intervals": N, "reps": args.reps,
              "plain_kl": tight.kl, "cases": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(args.out, json.dumps(report, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
