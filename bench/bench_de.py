"""The DE baseline run to scipy's convergence criterion, each speed-up measured apart, against the OCP's
cold solve of the same problem, all in one run (issue 15, "OCP vs DE").

    .venv/bin/python bench/bench_de.py [--seeds 1 2 3] [--quick] [--solver ipopt|fatrop|riccati] [--out bench/out/bench_de.json]

Default problem (built-in cohort target, HOAP-3 Table I, real postures, no margins), the full budget
(``standup baseline --full``: popsize 15, up to 300 generations, tol 0.01; every run here stops on
scipy's criterion well before).  DE variants (ocp.baseline.BaselineConfig ``evaluation`` / ``updating``
/ ``workers``), each over every seed:

* ``python/immediate``  the original path: scipy's CubicSpline and the C rollout per point, scipy's
  default immediate updating (the paper's DE as the project ran it before);
* ``c/immediate``       spline and rollout in one C call per point (fewer Python calls per evaluation);
* ``c/deferred``        the same, the population updated once per generation (isolates the algorithm
  change that batching needs);
* ``batch/deferred``    the whole population's rollouts in one C call per generation (scipy
  ``vectorized``);
* ``c/deferred x2``     two worker processes (scipy ``workers=2``), one C call per point;
* ``batch/deferred 2 threads``  the batch split between two threads (one C call each).

Also: one fitness evaluation by each path and the C rollout's cost per 1 ms step (with and without the
feed-forward inverse dynamics).  Then the OCP (``ocp.StandupOCP.for_problem``, N = 100, trapezoidal):
build once, cold solves (median of ``--reps``), and the ratio of the fastest DE's median to the OCP's.
``--original DIR``: also the DE of another checkout (the code before the speed-ups), in a child process,
taking its turn like the variants; the speed-up is quoted against it (else against ``python/immediate``,
the same algorithm and evaluations with the original evaluation path).  ``--quick``: only the python
and the batch variants.  ``--coarse K`` (riccati): also the OCP by mesh sequencing from K intervals
(docs/solvers.md, "Mesh sequencing"), its solves beside the plain one's, its own ratio.  ``--loose-tol TOL``:
also the OCP at tolerance TOL (``OCPConfig.tol``; by mesh sequencing from ``--loose-coarse`` intervals, default
``--coarse``'s), its turns
beside the others, its KL against the plain solve's and the fastest DE's, its own ratio: the comparison with
DE asks for "a KL no worse", which a looser tolerance than the default 1e-8 still gives (at 1e-4 the KL is
3.4e-4 above the tight optimum's, a plan still strictly inside every bound; docs/solvers.md, "What the
tolerance costs").  Writes the numbers to ``--out`` (JSON).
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
from ocp import coarse_intervals_problem  # noqa: E402
from ocp.baseline import Baseline, BaselineConfig, solve_baseline  # noqa: E402
from ocp.collocation import OCPConfig, StandupOCP  # noqa: E402
from ocp.problem import hoap3_problem  # noqa: E402

#: name -> BaselineConfig fields (on top of the full budget)
VARIANTS = {
    "python/immediate": dict(evaluation="python", updating="immediate"),
    "c/immediate": dict(evaluation="c", updating="immediate"),
    "c/deferred": dict(evaluation="c", updating="deferred"),
    "batch/deferred": dict(evaluation="batch", updating="deferred"),
    "c/deferred x2": dict(evaluation="c", updating="deferred", workers=2),
    "batch/deferred 2 threads": dict(evaluation="batch", updating="deferred", threads=2),
}
QUICK = ("python/immediate", "batch/deferred")
#: ``--variants`` names: any of VARIANTS


def med(xs):
    return statistics.median(xs)


def per_evaluation(prob, reps):
    """Median CPU time of one fitness evaluation by each path, and of the C rollout per step; the paths
    take turns (one of each per repetition) so they share the machine's load."""
    rng = np.random.default_rng(0)
    base = Baseline(prob)
    lo, hi = np.array(base.bounds()).T
    # points whose rollouts run to the end (a failed rollout stops early and would flatter the numbers)
    pts = []
    while len(pts) < 60:
        x = lo + (hi - lo) * rng.random(lo.size)
        if base.rollout_batch(x[None]).status[0] == 0:
            pts.append(x)
    X = np.array(pts)
    bases = {ev: Baseline(prob, BaselineConfig(evaluation=ev)) for ev in ("python", "c", "batch")}
    ff_off = Baseline(prob, BaselineConfig(feedforward=False))
    times = {k: [] for k in ("python", "c", "batch", "rollout_on", "rollout_off")}
    for i in range(reps):
        for name, fn in (("python", lambda: bases["python"].evaluate(X[i % 60] + 1e-12 * i)),
                         ("c", lambda: bases["c"].evaluate(X[i % 60] + 1e-12 * i)),
                         ("batch", lambda: bases["batch"].evaluate_batch(X + 1e-12 * i)),
                         ("rollout_on", lambda: base.rollout_batch(X)),
                         ("rollout_off", lambda: ff_off.rollout_batch(X))):
            t0 = time.process_time()
            fn()
            times[name].append(time.process_time() - t0)
    n = base.n
    return {"evaluation_python_ms": med(times["python"]) * 1e3, "evaluation_c_ms": med(times["c"]) * 1e3,
            "evaluation_batch_ms_per_point": med(times["batch"]) * 1e3 / 60,
            "rollout_step_ns_feedforward_on": med(times["rollout_on"]) / 60 / n * 1e9,
            "rollout_step_ns_feedforward_off": med(times["rollout_off"]) / 60 / n * 1e9, "steps_per_rollout": n,
            "reps": reps}


def cpu_now():
    """CPU seconds of this process and its finished children (scipy's worker pool)."""
    import resource
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + ch.ru_utime + ch.ru_stime


def de_run(prob, fields, seed, maxiter):
    cfg = BaselineConfig(maxiter=maxiter, seed=seed, **fields)
    c0, t0 = cpu_now(), time.perf_counter()
    r = solve_baseline(prob, cfg)
    wall, cpu = time.perf_counter() - t0, cpu_now() - c0
    return {"seed": seed, "wall_s": wall, "cpu_s": cpu, "generations": r.nit, "evaluations": r.extra["rollouts"],
            "objective_evaluations": r.nfev, "kl": r.kl, "converged": r.status == "converged",
            "feasible": r.max_violation == 0.0, "message": r.message}


def summary(rows):
    return {"runs": rows, "median_wall_s": med(r["wall_s"] for r in rows),
            "median_cpu_s": med(r["cpu_s"] for r in rows),
            "median_generations": med(r["generations"] for r in rows),
            "median_evaluations": med(r["evaluations"] for r in rows), "median_kl": med(r["kl"] for r in rows),
            "best_kl": min(r["kl"] for r in rows), "all_converged": all(r["converged"] for r in rows),
            "all_feasible": all(r["feasible"] for r in rows)}


_ORIGINAL = """
import json, sys, time
from humans import build_cohort
from ocp.baseline import BaselineConfig, solve_baseline
from ocp.problem import hoap3_problem
tg = build_cohort().target
prob = hoap3_problem(tg.s, tg.mean)
solve_baseline(prob, BaselineConfig(maxiter=1, seed=1))          # compile / load the rollout first
c0, t0 = time.process_time(), time.perf_counter()
r = solve_baseline(prob, BaselineConfig(maxiter=int(sys.argv[1]), seed=int(sys.argv[2])))
wall, cpu = time.perf_counter() - t0, time.process_time() - c0
print(json.dumps({"wall_s": wall, "cpu_s": cpu, "generations": r.nit, "evaluations": r.extra["rollouts"],
                  "objective_evaluations": r.nfev, "kl": r.kl, "converged": r.status == "converged",
                  "feasible": r.max_violation == 0.0, "message": r.message}))
"""


def original_run(folder: Path, seed, maxiter):
    """solve_baseline of another checkout (``--original``: the code before these speed-ups), in a child
    process with that folder first on the path; its own timing of the call."""
    import os
    import subprocess
    env = {**os.environ, "PYTHONPATH": str(folder)}
    out = subprocess.run([sys.executable, "-W", "ignore", "-c", _ORIGINAL, str(maxiter), str(seed)], cwd=folder,
                         env=env, capture_output=True, text=True, timeout=3600)
    if out.returncode != 0:
        raise SystemExit(f"--original {folder}: the run failed:\n{out.stderr[-2000:]}")
    return {"seed": seed, **json.loads(out.stdout.strip().splitlines()[-1])}


def ocp_cold(ocp, prob):
    c0, t0 = time.process_time(), time.perf_counter()
    r = ocp.solve(prob, verify=False)
    return time.perf_counter() - t0, time.process_time() - c0, r


def other_ocp(report: dict, key: str, runs: list, fields: dict, de: dict) -> None:
    """report["ocp_<key>"] for the cold solves ``runs`` of another OCP than the plain one (``fields`` its
    settings), its KL against the plain solve's, the fastest DE's (``de``) median wall time over its own
    and whether its KL is no worse than that DE's best."""
    walls, cpus, sols = ([o[i] for o in runs] for i in range(3))
    report[f"ocp_{key}"] = {**fields, "cold_solve_median_s": med(walls), "cold_solve_cpu_median_s": med(cpus),
                            "iterations": sols[0].nit,
                            "sequence": {k: v for k, v in sols[0].extra.get("sequence", {}).items() if k != "core_time"},
                            "kl": sols[0].kl, "kl_minus_plain": sols[0].kl - report["ocp"]["kl"],
                            "max_violation": max(s.max_violation for s in sols),
                            "success": all(s.success for s in sols), "solves": len(sols)}
    report[f"ratio_de_over_ocp_{key}"] = de["median_wall_s"] / med(walls)
    report[f"ocp_{key}_kl_no_worse"] = bool(sols[0].kl <= de["best_kl"])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--maxiter", type=int, default=300, help="DE generation cap ([baseline] full_maxiter)")
    ap.add_argument("--reps", type=int, default=7, help="at least this many OCP cold solves (median)")
    ap.add_argument("--eval-reps", type=int, default=100, help="repetitions of the per-evaluation timings")
    ap.add_argument("--quick", action="store_true", help="only the python and the batch DE")
    ap.add_argument("--variants", nargs="+", choices=list(VARIANTS), help="run only these DE variants")
    ap.add_argument("--original", type=Path, help="a checkout of the code before the DE speed-ups (e.g. `git "
                                                  "worktree add /tmp/old ed1fb64`): its DE joins the turns")
    ap.add_argument("--solver", choices=("ipopt", "fatrop", "riccati"), default="ipopt",
                    help="the OCP's solver (OCPConfig.solver; fatrop, riccati: the default structure, docs/solvers.md)")
    ap.add_argument("--coarse", type=int, default=0, help="also the OCP by mesh sequencing from this many intervals "
                                                          "(OCPConfig.coarse_intervals; riccati), its turns beside the plain one")
    ap.add_argument("--loose-tol", type=float, default=0.0,
                    help="also the OCP at this tolerance (OCPConfig.tol; sequenced from --coarse intervals when given)")
    ap.add_argument("--loose-coarse", type=int, default=None,
                    help="the --loose-tol OCP's coarse grid (default --coarse; 0: plain)")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "out" / "bench_de.json")
    args = ap.parse_args(argv)
    if args.loose_coarse is None:
        args.loose_coarse = args.coarse
    if args.loose_tol:
        try:
            OCPConfig(solver=args.solver, tol=args.loose_tol)
        except ValueError as exc:
            ap.error(f"--loose-tol {args.loose_tol}: {exc}")
        why = coarse_intervals_problem(args.loose_coarse, OCPConfig().n_intervals, args.solver, "trapezoidal")
        if why:
            ap.error(f"--loose-coarse {args.loose_coarse}: {why}")
    if args.coarse and args.solver != "riccati":
        ap.error("--coarse: mesh sequencing is riccati's (--solver riccati)")
    why = coarse_intervals_problem(args.coarse, OCPConfig().n_intervals, args.solver, "trapezoidal")
    if why:
        ap.error(f"--coarse {args.coarse}: {why}")
    if len(args.seeds) < 1 or args.reps < 1 or args.maxiter < 1 or args.eval_reps < 1:
        ap.error("need at least one seed, --reps, --eval-reps and --maxiter >= 1")
    tg = build_cohort().target
    prob = hoap3_problem(tg.s, tg.mean)
    report = {"problem": "default (cohort target, Table I, real postures)", "seeds": args.seeds,
              "maxiter": args.maxiter, "popsize": BaselineConfig().popsize, "tol": BaselineConfig().tol}
    print("== one fitness evaluation (3001-step 1 kHz rollout + reward + KL + constraints), CPU time", flush=True)
    pe = per_evaluation(prob, args.eval_reps)
    report["per_evaluation"] = pe
    print(f"  python (CubicSpline + C rollout): {pe['evaluation_python_ms']:.3f} ms | c (one C call): "
          f"{pe['evaluation_c_ms']:.3f} ms | batch of 60 (one C call): {pe['evaluation_batch_ms_per_point']:.3f} ms "
          f"per point | C rollout {pe['rollout_step_ns_feedforward_on']:.0f} ns per step "
          f"({pe['rollout_step_ns_feedforward_off']:.0f} without the feed-forward inverse dynamics)", flush=True)
    t0 = time.perf_counter()
    ocp = StandupOCP.for_problem(prob, OCPConfig(solver=args.solver))
    report["ocp_solver"] = args.solver
    build = time.perf_counter() - t0
    seq = StandupOCP.for_problem(prob, OCPConfig(solver=args.solver, coarse_intervals=args.coarse)) if args.coarse else None
    if seq is not None:
        seq.solve(prob, verify=False)                   # its coarse grid's solver built
    loose = StandupOCP.for_problem(prob, OCPConfig(solver=args.solver, coarse_intervals=args.loose_coarse,
                                                   tol=args.loose_tol)) \
        if args.loose_tol else None
    if loose is not None:
        loose.solve(prob, verify=False)
    names = [n for n in VARIANTS if (n in args.variants if args.variants else not args.quick or n in QUICK)]
    if "python/immediate" not in names and not args.original:
        ap.error("the speed-up is quoted against --original DIR or the python/immediate variant: give one")
    if args.original:
        names.insert(0, "original")
    print(f"== DE to scipy's convergence criterion (popsize {report['popsize']}, tol {report['tol']}, up to "
          f"{args.maxiter} generations), seeds {args.seeds}; the variants take turns, one OCP cold solve after "
          "each DE run", flush=True)
    rows = {n: [] for n in names}
    ocp_runs, seq_runs, loose_runs = [], [], []
    for seed in args.seeds:
        for name in names:
            rows[name].append(original_run(args.original, seed, args.maxiter) if name == "original"
                              else de_run(prob, VARIANTS[name], seed, args.maxiter))
            r = rows[name][-1]
            print(f"  seed {seed} {name:17s} {r['wall_s']:6.2f} s (cpu {r['cpu_s']:6.2f} s), "
                  f"{r['generations']} generations, "
                  f"{r['evaluations']} evaluations, KL {r['kl']:.5f}, converged {r['converged']}", flush=True)
            ocp_runs.append(ocp_cold(ocp, prob))
            if seq is not None:
                seq_runs.append(ocp_cold(seq, prob))
            if loose is not None:
                loose_runs.append(ocp_cold(loose, prob))
    while len(ocp_runs) < args.reps:
        ocp_runs.append(ocp_cold(ocp, prob))
        if seq is not None:
            seq_runs.append(ocp_cold(seq, prob))
        if loose is not None:
            loose_runs.append(ocp_cold(loose, prob))
    report["de"] = {n: summary(rows[n]) for n in names}
    for name, v in report["de"].items():
        print(f"  {name:17s} median {v['median_wall_s']:6.2f} s (cpu {v['median_cpu_s']:6.2f} s), "
              f"{v['median_generations']:.0f} generations, "
              f"{v['median_evaluations']:.0f} evaluations, KL median {v['median_kl']:.5f} best {v['best_kl']:.5f}, "
              f"all converged {v['all_converged']}, all feasible {v['all_feasible']}")
    walls, cpus, sols = ([o[i] for o in ocp_runs] for i in range(3))
    ocp_wall, ocp_cpu = med(walls), med(cpus)
    report["ocp"] = {"build_s": build, "cold_solve_median_s": ocp_wall, "cold_solve_cpu_median_s": ocp_cpu,
                     "cold_solve_internal_median_s": med(s.wall_time for s in sols), "iterations": sols[0].nit,
                     "kl": sols[0].kl, "success": all(s.success for s in sols), "solves": len(sols)}
    print(f"== OCP (StandupOCP.for_problem, N = 100, trapezoidal): build {build:.2f} s | cold solve median "
          f"{ocp_wall * 1e3:.1f} ms (cpu {ocp_cpu * 1e3:.1f} ms) over {len(sols)} (solver's own "
          f"{report['ocp']['cold_solve_internal_median_s'] * 1e3:.1f} ms), {sols[0].nit} iterations, KL "
          f"{sols[0].kl:.5f}, success {report['ocp']['success']}")
    de = report["de"]
    # the best DE: the fastest median among the variants that converged and ended feasible on every seed
    ok = [k for k in de if de[k]["all_converged"] and de[k]["all_feasible"]] or list(de)
    fastest = min(ok, key=lambda k: de[k]["median_wall_s"])
    orig = de.get("original", de["python/immediate"])
    report["original_is"] = "original" if "original" in de else "python/immediate"
    report["fastest_de"] = fastest
    report["de_speedup_vs_original"] = orig["median_wall_s"] / de[fastest]["median_wall_s"]
    report["ratio_de_over_ocp"] = de[fastest]["median_wall_s"] / ocp_wall
    report["ratio_original_de_over_ocp"] = orig["median_wall_s"] / ocp_wall
    report["de_speedup_vs_original_cpu"] = orig["median_cpu_s"] / de[fastest]["median_cpu_s"]
    report["ratio_de_over_ocp_cpu"] = de[fastest]["median_cpu_s"] / ocp_cpu
    report["ocp_kl_no_worse"] = bool(report["ocp"]["kl"] <= de[fastest]["best_kl"])
    report["ocp_kl_no_worse_than_any_de_run"] = bool(report["ocp"]["kl"] <= min(v["best_kl"] for v in de.values()))
    for key, runs, fields in (("sequenced", seq_runs, {"coarse_intervals": args.coarse}),
                              ("loose", loose_runs, {"tol": args.loose_tol, "coarse_intervals": args.loose_coarse})):
        if runs:
            other_ocp(report, key, runs, fields, de[fastest])
    print(f"== fastest DE: {fastest}, {report['de_speedup_vs_original']:.1f}x the original's median (cpu "
          f"{report['de_speedup_vs_original_cpu']:.1f}x) | OCP vs fastest DE: {report['ratio_de_over_ocp']:.0f}x (cpu "
          f"{report['ratio_de_over_ocp_cpu']:.0f}x; vs the original DE: "
          f"{report['ratio_original_de_over_ocp']:.0f}x); KL OCP {report['ocp']['kl']:.5f} vs DE best "
          f"{de[fastest]['best_kl']:.5f} / median {de[fastest]['median_kl']:.5f}: OCP no worse "
          f"{report['ocp_kl_no_worse']} (than every DE run: {report['ocp_kl_no_worse_than_any_de_run']})")
    if seq is not None:
        q = report["ocp_sequenced"]
        print(f"== OCP by mesh sequencing (coarse_intervals {args.coarse}): cold solve median "
              f"{q['cold_solve_median_s'] * 1e3:.2f} ms, {q['iterations']} iterations ({q['sequence']['iterations']} "
              f"on the coarse grid), KL {q['kl']:.7f} ({q['kl_minus_plain']:+.1e} vs the plain solve) | fastest DE / "
              f"it: {report['ratio_de_over_ocp_sequenced']:.0f}x, KL no worse {report['ocp_sequenced_kl_no_worse']}")
    if loose is not None:
        q = report["ocp_loose"]
        how = f"by mesh sequencing from {args.loose_coarse} intervals" if args.loose_coarse else "plain"
        print(f"== OCP at tol {args.loose_tol:g} ({how}): cold solve median {q['cold_solve_median_s'] * 1e3:.2f} ms, "
              f"{q['iterations']} iterations, KL {q['kl']:.7f} ({q['kl_minus_plain']:+.1e} vs the plain solve at the "
              f"default tol), worst violation {q['max_violation']:.1e}, success {q['success']} | fastest DE / it: "
              f"{report['ratio_de_over_ocp_loose']:.0f}x, KL no worse {report['ocp_loose_kl_no_worse']}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(args.out, json.dumps(report, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
