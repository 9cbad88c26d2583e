"""The DE baseline run to scipy's convergence criterion, each speed-up measured apart, against the OCP's
cold solve of the same problem, all in one run (issue 15, "OCP vs DE").

    .venv/bin/python bench/bench_de.py [--seeds 1 2 3] [--quick] [--out bench/out/bench_de.json]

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
* ``c/deferred x2``     two worker processes (scipy ``workers=2``), one C call per point.

Also: one fitness evaluation by each path and the C rollout's cost per 1 ms step (with and without the
feed-forward inverse dynamics).  Then the OCP (``ocp.StandupOCP.for_problem``, N = 100, trapezoidal):
build once, cold solves (median of ``--reps``), and the ratio of the fastest DE's median to the OCP's.
``--quick``: only the original and the batch variants.  Writes the numbers to ``--out`` (JSON).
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
from ocp.baseline import Baseline, BaselineConfig, solve_baseline  # noqa: E402
from ocp.collocation import StandupOCP  # noqa: E402
from ocp.problem import hoap3_problem  # noqa: E402

#: name -> BaselineConfig fields (on top of the full budget)
VARIANTS = {
    "python/immediate": dict(evaluation="python", updating="immediate"),
    "c/immediate": dict(evaluation="c", updating="immediate"),
    "c/deferred": dict(evaluation="c", updating="deferred"),
    "batch/deferred": dict(evaluation="batch", updating="deferred"),
    "c/deferred x2": dict(evaluation="c", updating="deferred", workers=2),
}
QUICK = ("python/immediate", "batch/deferred")


def med(xs):
    return statistics.median(xs)


def timed(fn, reps):
    ts = []
    for i in range(reps):
        t0 = time.perf_counter()
        fn(i)
        ts.append(time.perf_counter() - t0)
    return med(ts)


def per_evaluation(prob, reps):
    """Median time of one fitness evaluation by each path, and of the C rollout per step."""
    rng = np.random.default_rng(0)
    base = Baseline(prob)
    lo, hi = np.array(base.bounds()).T
    out = {}
    # points whose rollouts run to the end (a failed rollout stops early and would flatter the numbers)
    pts = []
    while len(pts) < 60:
        x = lo + (hi - lo) * rng.random(lo.size)
        if base.rollout_batch(x[None]).status[0] == 0:
            pts.append(x)
    X = np.array(pts)
    for ev in ("python", "c"):
        b = Baseline(prob, BaselineConfig(evaluation=ev))
        out[f"evaluation_{ev}_ms"] = timed(lambda i: b.evaluate(X[i % 60] + 1e-12 * i), reps) * 1e3
    b = Baseline(prob, BaselineConfig(evaluation="batch"))
    out["evaluation_batch_ms_per_point"] = timed(lambda i: b.evaluate_batch(X + 1e-12 * (i + 1)), max(3, reps // 20)) \
        * 1e3 / X.shape[0]
    for ff in (True, False):
        cfg = BaselineConfig(feedforward=ff)
        b = Baseline(prob, cfg)
        t = timed(lambda i: b.rollout_batch(X), max(3, reps // 20))
        out[f"rollout_step_ns_feedforward_{'on' if ff else 'off'}"] = t / X.shape[0] / b.n * 1e9
    out["steps_per_rollout"] = Baseline(prob).n
    return out


def run_variant(prob, fields, seeds, maxiter):
    rows = []
    for seed in seeds:
        cfg = BaselineConfig(maxiter=maxiter, seed=seed, **fields)
        t0 = time.perf_counter()
        r = solve_baseline(prob, cfg)
        wall = time.perf_counter() - t0
        rows.append({"seed": seed, "wall_s": wall, "generations": r.nit, "evaluations": r.extra["rollouts"],
                     "objective_evaluations": r.nfev, "kl": r.kl, "converged": r.status == "converged",
                     "feasible": r.max_violation == 0.0, "message": r.message})
    return {"runs": rows, "median_wall_s": med(r["wall_s"] for r in rows),
            "median_generations": med(r["generations"] for r in rows),
            "median_evaluations": med(r["evaluations"] for r in rows), "median_kl": med(r["kl"] for r in rows),
            "best_kl": min(r["kl"] for r in rows), "all_converged": all(r["converged"] for r in rows)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--maxiter", type=int, default=300, help="DE generation cap ([baseline] full_maxiter)")
    ap.add_argument("--reps", type=int, default=7, help="OCP cold solves (median)")
    ap.add_argument("--quick", action="store_true", help="only the original and the batch DE")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "out" / "bench_de.json")
    args = ap.parse_args(argv)
    if len(args.seeds) < 1 or args.reps < 1 or args.maxiter < 1:
        ap.error("need at least one seed, --reps >= 1 and --maxiter >= 1")
    tg = build_cohort().target
    prob = hoap3_problem(tg.s, tg.mean)
    report = {"problem": "default (cohort target, Table I, real postures)", "seeds": args.seeds,
              "maxiter": args.maxiter, "popsize": BaselineConfig().popsize, "tol": BaselineConfig().tol}
    print("== one fitness evaluation (3001-step 1 kHz rollout + reward + KL + constraints)")
    pe = per_evaluation(prob, 200)
    report["per_evaluation"] = pe
    print(f"  python (CubicSpline + C rollout): {pe['evaluation_python_ms']:.3f} ms | c (one C call): "
          f"{pe['evaluation_c_ms']:.3f} ms | batch of 60 (one C call): {pe['evaluation_batch_ms_per_point']:.3f} ms "
          f"per point | C rollout {pe['rollout_step_ns_feedforward_on']:.0f} ns per step "
          f"({pe['rollout_step_ns_feedforward_off']:.0f} without the feed-forward inverse dynamics)")
    print(f"== DE to scipy's convergence criterion (popsize {report['popsize']}, tol {report['tol']}, up to "
          f"{args.maxiter} generations), seeds {args.seeds}")
    report["de"] = {}
    for name, fields in VARIANTS.items():
        if args.quick and name not in QUICK:
            continue
        v = run_variant(prob, fields, args.seeds, args.maxiter)
        report["de"][name] = v
        print(f"  {name:17s} median {v['median_wall_s']:6.2f} s, {v['median_generations']:.0f} generations, "
              f"{v['median_evaluations']:.0f} evaluations, KL median {v['median_kl']:.5f} best {v['best_kl']:.5f}, "
              f"all converged {v['all_converged']} | per seed: "
              + ", ".join(f"{r['wall_s']:.1f} s / {r['generations']} gen / KL {r['kl']:.5f}" for r in v["runs"]),
              flush=True)
    print("== OCP (StandupOCP.for_problem, N = 100, trapezoidal), cold solves")
    t0 = time.perf_counter()
    ocp = StandupOCP.for_problem(prob)
    build = time.perf_counter() - t0
    sols, walls = [], []
    for _ in range(args.reps):
        t0 = time.perf_counter()
        sols.append(ocp.solve(prob, verify=False))
        walls.append(time.perf_counter() - t0)
    ocp_wall = med(walls)
    report["ocp"] = {"build_s": build, "cold_solve_median_s": ocp_wall,
                     "cold_solve_internal_median_s": med(s.wall_time for s in sols), "iterations": sols[0].nit,
                     "kl": sols[0].kl, "success": all(s.success for s in sols), "reps": args.reps}
    print(f"  build {build:.2f} s | cold solve median {ocp_wall * 1e3:.1f} ms (solver's own "
          f"{report['ocp']['cold_solve_internal_median_s'] * 1e3:.1f} ms), {sols[0].nit} iterations, KL "
          f"{sols[0].kl:.5f}, success {report['ocp']['success']}")
    de = report["de"]
    fastest = min(de, key=lambda k: de[k]["median_wall_s"])
    orig = de["python/immediate"]
    report["fastest_de"] = fastest
    report["de_speedup_vs_original"] = orig["median_wall_s"] / de[fastest]["median_wall_s"]
    report["ratio_de_over_ocp"] = de[fastest]["median_wall_s"] / ocp_wall
    report["ratio_original_de_over_ocp"] = orig["median_wall_s"] / ocp_wall
    report["ocp_kl_no_worse"] = bool(report["ocp"]["kl"] <= de[fastest]["best_kl"])
    print(f"== fastest DE: {fastest}, {report['de_speedup_vs_original']:.1f}x the original's median | OCP vs "
          f"fastest DE: {report['ratio_de_over_ocp']:.0f}x (vs the original DE: "
          f"{report['ratio_original_de_over_ocp']:.0f}x); KL OCP {report['ocp']['kl']:.5f} vs DE best "
          f"{de[fastest]['best_kl']:.5f} / median {de[fastest]['median_kl']:.5f}: OCP no worse "
          f"{report['ocp_kl_no_worse']}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(args.out, json.dumps(report, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
