"""riccati against Ipopt beyond the default problem: random stand-up problems, each from several
starting points, both solvers from the same start (issue 15; docs/solvers.md "How far riccati
goes").

    .venv/bin/python bench/bench_riccati_broad.py [--problems 30] [--starts 3] [--seed 7]
                                                  [--transcription trapezoidal|hermite_simpson] [--coarse K]
                                                  [--out bench/out/bench_riccati_broad.json]

A problem: the built-in cohort's subjects mixed with random (Dirichlet) weights as the target, the
torque limits scaled by U(0.85, 1.6), seat-off at U(0.15, 0.35) of the motion, a duration U(2.5,
3.5) s, and in 3 of 10 a seated knee angle moved by U(-3, 3) deg.  Starts: the minimum-jerk guess
and ``--starts - 1`` random bumps (StandupOCP.initial_guess, up to 20 deg per joint).  For each
(problem, start): success, iterations, time, and the KL of riccati against Ipopt's from the same
start: the same optimum (within 1e-6), a worse one or a better one (a nonconvex problem: another
local optimum is not a failure of either, but the counts say how often they part).  ``--coarse K``:
riccati by mesh sequencing from K intervals (docs/solvers.md, "Mesh sequencing").  ``--multistart M``:
per problem each solver's ``solve_multistart(problem, M)`` (iterations: summed over the starts),
the best against the best.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hoap3.atomic import write_atomic  # noqa: E402
from humans import build_cohort  # noqa: E402
from ocp import coarse_intervals_problem  # noqa: E402
from ocp.collocation import OCPConfig, StandupOCP  # noqa: E402
from ocp.problem import absolute_angles, hoap3_problem, relative_angles  # noqa: E402

SOLVERS = ("ipopt", "riccati")


def problems(prob, cohort, n: int, rng) -> list:
    subs = cohort.subjects
    out = []
    for _ in range(n):
        w = rng.dirichlet(np.ones(len(subs)))
        target = np.clip(sum(wi * sp.mean for wi, sp in zip(w, subs)), 1e-3, 1)
        p = prob.with_(target=target, u_max=prob.u_max * rng.uniform(0.85, 1.6), seat_off=rng.uniform(0.15, 0.35),
                       duration=rng.uniform(2.5, 3.5))
        if rng.random() < 0.3:
            th = relative_angles(p.q_start)
            th[1] += np.radians(rng.uniform(-3, 3))
            p = p.with_(q_start=absolute_angles(th))
        out.append(p)
    return out


def summary(rows: list) -> dict:
    ok = [r for r in rows if r["success"]]
    its = np.array([r["iterations"] for r in rows])
    return {"runs": len(rows), "failures": len(rows) - len(ok), "iterations_sum": int(its.sum()),
            "iterations_median": float(np.median(its)), "iterations_p90": float(np.percentile(its, 90)),
            "iterations_max": int(its.max()), "wall_median_ms": float(np.median([r["wall_s"] for r in rows]) * 1e3)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--problems", type=int, default=30)
    ap.add_argument("--starts", type=int, default=3, help="starting points per problem (the first: minimum jerk)")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--transcription", choices=("trapezoidal", "hermite_simpson"), default="trapezoidal")
    ap.add_argument("--coarse", type=int, default=0, help="riccati by mesh sequencing from this many intervals "
                                                          "(OCPConfig.coarse_intervals; 0: plain)")
    ap.add_argument("--multistart", type=int, default=0, help="instead of single starts: each solver's "
                                                              "solve_multistart with this many starts, best against best")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "out" / "bench_riccati_broad.json")
    args = ap.parse_args(argv)
    if args.problems < 1 or args.starts < 1 or args.multistart < 0:
        ap.error("--problems and --starts must be >= 1, --multistart >= 0")
    why = coarse_intervals_problem(args.coarse, OCPConfig().n_intervals, "riccati", args.transcription)
    if why:
        ap.error(f"--coarse {args.coarse}: {why}")
    rng = np.random.default_rng(args.seed)
    cohort = build_cohort()
    prob = hoap3_problem(cohort.target.s, cohort.target.mean)
    ocps = {s: StandupOCP.for_problem(prob, OCPConfig(solver=s, transcription=args.transcription,
                                                      coarse_intervals=args.coarse if s == "riccati" else 0))
            for s in SOLVERS}
    for o in ocps.values():
        o.solve(prob, verify=False)                              # build / load first
    rows = {s: [] for s in SOLVERS}
    for i, p in enumerate(problems(prob, cohort, args.problems, rng)):
        starts = [None] + [ocps["ipopt"].initial_guess(p, rng.uniform(-1, 1, prob.model.n) * np.radians(20))
                           for _ in range(args.starts - 1)]
        if args.multistart:
            for s, o in ocps.items():
                t0 = time.perf_counter()
                r = o.solve_multistart(p, args.multistart, verify=False)
                rows[s].append({"problem": i, "start": f"best of {args.multistart}", "success": bool(r.success),
                                "kl": float(r.kl), "iterations": int(sum(m["iterations"] for m in r.extra["multistart"])),
                                "wall_s": time.perf_counter() - t0})
            continue
        for j, x0 in enumerate(starts):
            for s, o in ocps.items():
                t0 = time.perf_counter()
                r = o.solve(p, verify=False, initial_guess=x0)
                rows[s].append({"problem": i, "start": j, "success": bool(r.success), "kl": float(r.kl),
                                "iterations": int(r.nit), "wall_s": time.perf_counter() - t0})
    a, b = rows["ipopt"], rows["riccati"]
    both = [(x["kl"], y["kl"]) for x, y in zip(a, b) if x["success"] and y["success"]]
    d = np.array([y - x for x, y in both])
    report = {"problems": args.problems, "starts": args.starts, "seed": args.seed, "transcription": args.transcription,
              "coarse_intervals": args.coarse, "multistart": args.multistart,
              "solvers": {s: summary(rows[s]) for s in SOLVERS},
              "riccati_vs_ipopt_kl": {"both_succeeded": len(both), "same_within_1e-6": int(np.sum(np.abs(d) <= 1e-6)),
                                      "riccati_worse": int(np.sum(d > 1e-6)), "riccati_better": int(np.sum(d < -1e-6)),
                                      "largest_worse": float(d.max()) if d.size else 0.0,
                                      "largest_better": float(-d.min()) if d.size else 0.0},
              "rows": rows}
    for s in SOLVERS:
        v = report["solvers"][s]
        print(f"{s:8s} {v['runs']} runs, {v['failures']} failed; iterations sum {v['iterations_sum']}, median "
              f"{v['iterations_median']:.0f}, p90 {v['iterations_p90']:.0f}, max {v['iterations_max']}; wall median "
              f"{v['wall_median_ms']:.1f} ms")
    k = report["riccati_vs_ipopt_kl"]
    print(f"KL, riccati vs Ipopt from the same start ({k['both_succeeded']} both solved): the same optimum "
          f"{k['same_within_1e-6']}, riccati's worse {k['riccati_worse']} (by up to {k['largest_worse']:.2e}), "
          f"better {k['riccati_better']} (by up to {k['largest_better']:.2e})")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(args.out, json.dumps(report, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
