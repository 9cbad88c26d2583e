"""The OCP's targets of issue 15 for each solver of the default structure, in one run: Ipopt (the
default, compiled NLP), fatrop (compiled) and riccati (the project's own Riccati interior-point
method, ocp/riccati.py).

    .venv/bin/python bench/bench_riccati.py [--reps 9] [--coarse 25] [--out bench/out/bench_riccati.json]

Default problem (built-in cohort target, HOAP-3 Table I, real postures), N = 100, trapezoidal.  Each
measurement runs round-robin over the solvers (each sees the same load), ``--reps`` times; medians of
wall and CPU time:

* build: ``StandupOCP(OCPConfig(solver=...))`` and its first solve's library load (the disk cache
  holds the compiled libraries after the first run of a structure);
* cold: ``StandupOCP.solve(problem, verify=False)`` from the minimum-jerk guess (what a caller waits
  for: the solver and the StandupResult); for riccati also the C core's own time (its stats);
* warm: the default problem solved, then a new target (x 1.03) re-solved from that solution
  (``warm_start=True``; riccati takes the multipliers too);
* 8 starts: ``solve_multistart(problem, 8)`` on the machine's cores (threads);
* the KL of each against Ipopt's cold solve.

``--coarse K`` (default 25; 0: left out): also riccati by mesh sequencing from K intervals
(``OCPConfig.coarse_intervals``, opt-in: docs/solvers.md, "Mesh sequencing"), as "riccati+seq".
"""
from __future__ import annotations

import argparse
import json
import os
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
from ocp.collocation import OCPConfig, StandupOCP  # noqa: E402
from ocp.problem import hoap3_problem  # noqa: E402

SOLVERS = ("ipopt", "fatrop", "riccati")
TARGETS = {"cold_ms": 20.0, "warm_ms": 10.0, "starts8_ms": 100.0}


def timed(fn):
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn()
    return time.perf_counter() - w0, time.process_time() - c0, out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=9)
    ap.add_argument("--coarse", type=int, default=25, help="also riccati by mesh sequencing from this many intervals "
                                                           "(0: not)")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "out" / "bench_riccati.json")
    args = ap.parse_args(argv)
    if args.reps < 1:
        ap.error("--reps must be >= 1")
    why = coarse_intervals_problem(args.coarse, OCPConfig().n_intervals, "riccati", "trapezoidal")
    if why:
        ap.error(f"--coarse {args.coarse}: {why}")
    configs = {name: OCPConfig(solver=name) for name in SOLVERS}
    if args.coarse:
        configs["riccati+seq"] = OCPConfig(solver="riccati", coarse_intervals=args.coarse)
    names = tuple(configs)
    tg = build_cohort().target
    prob = hoap3_problem(tg.s, tg.mean)
    new = prob.with_(target=np.clip(prob.target * 1.03, 1e-3, 1))
    print(f"== the default OCP (N = 100, trapezoidal) by solver; medians of {args.reps}, round-robin; "
          f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}")
    ocps, build = {}, {}
    for name in names:
        w, c, o = timed(lambda: StandupOCP(configs[name]))
        w1, c1, r = timed(lambda: o.solve(prob, verify=False))          # the first solve loads the library
        ocps[name], build[name] = o, (w, w1, r.extra.get("library", ""))
    rows = {name: {"cold": [], "core": [], "warm": [], "starts": []} for name in names}
    kl, warm_kl, warm_it, ms_kl, iters = {}, {}, {}, {}, {}
    for _ in range(args.reps):
        for name, o in ocps.items():
            w, c, r = timed(lambda: o.solve(prob, verify=False))
            rows[name]["cold"].append((w, c))
            kl[name], iters[name] = r.kl, r.nit
            if "core_time_s" in r.extra:                                 # riccati's C core (both grids)
                rows[name]["core"].append(r.extra["core_time_s"])
        for name, o in ocps.items():
            o.solve(prob, verify=False)                                   # the solution to start from
            w, c, r = timed(lambda: o.solve(new, warm_start=True, verify=False))
            rows[name]["warm"].append((w, c))
            warm_kl[name] = r.kl
            warm_it[name] = r.nit
        for name, o in ocps.items():
            w, c, r = timed(lambda: o.solve_multistart(prob, 8, verify=False))
            rows[name]["starts"].append((w, c))
            ms_kl[name] = r.kl
    med = statistics.median
    report = {"reps": args.reps, "load_end": os.getloadavg()[0], "solvers": {}}
    print(f"{'':11s} {'build+load':>12s} {'cold wall|cpu':>16s} {'warm wall|cpu':>16s} {'8 starts wall':>14s}  "
          f"KL cold (vs Ipopt)")
    ref = kl["ipopt"]
    for name in names:
        r = rows[name]
        cw, cc = med(x[0] for x in r["cold"]), med(x[1] for x in r["cold"])
        ww, wc = med(x[0] for x in r["warm"]), med(x[1] for x in r["warm"])
        sw = med(x[0] for x in r["starts"])
        b = build[name]
        core = f" (core {1e3 * med(r['core']):.1f} ms)" if r["core"] else ""
        print(f"{name:11s} {b[0]:5.2f}+{b[1]:5.2f} s {1e3 * cw:7.1f}|{1e3 * cc:6.1f} ms {1e3 * ww:7.1f}|{1e3 * wc:6.1f} ms "
              f"{1e3 * sw:10.1f} ms  {kl[name]:.10f} ({kl[name] - ref:+.1e}){core}")
        report["solvers"][name] = {"build_s": b[0], "first_solve_s": b[1], "library": str(b[2]), "cold_ms": 1e3 * cw,
                                   "cold_cpu_ms": 1e3 * cc, "warm_ms": 1e3 * ww, "warm_cpu_ms": 1e3 * wc,
                                   "starts8_ms": 1e3 * sw, "kl": kl[name], "kl_minus_ipopt": kl[name] - ref,
                                   "warm_kl": warm_kl[name], "warm_iterations": warm_it[name],
                                   "iterations": iters[name], "starts8_kl": ms_kl[name],
                                   "core_ms": 1e3 * med(r["core"]) if r["core"] else None}
    for rname in [n for n in names if n.startswith("riccati")]:
        ric = report["solvers"][rname]
        for key, lim in TARGETS.items():
            ratio = report["solvers"]["ipopt"][key] / ric[key]
            print(f"  {rname} {key}: {ric[key]:.1f} ms (target <= {lim:.0f}: {'met' if ric[key] <= lim else 'NOT met'}); "
                  f"Ipopt / {rname} {ratio:.1f}x, fatrop / {rname} {report['solvers']['fatrop'][key] / ric[key]:.1f}x")
    print(f"  warm re-solve: riccati {warm_it['riccati']} iterations, KL {warm_kl['riccati']:.10f} "
          f"(Ipopt's warm {warm_kl['ipopt']:.10f}); best of 8 starts KL riccati {ms_kl['riccati']:.10f}, "
          f"Ipopt {ms_kl['ipopt']:.10f}")
    print(f"  load average at the end: {os.getloadavg()[0]:.1f}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(args.out, json.dumps(report, indent=1))
    print(f"  written {args.out}")


if __name__ == "__main__":
    main()
