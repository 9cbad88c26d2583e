"""Hermite-Simpson through the riccati backend (ocp/stagewise_hs.py) against Ipopt's Hermite-Simpson
(StandupOCP, compiled NLP), in one run.

    .venv/bin/python bench/bench_riccati_hs.py [--reps 7]

Default problem (built-in cohort target, HOAP-3 Table I, real postures), N = 100, Hermite-Simpson
(2N + 1 points); for reference the trapezoidal riccati solve of the same problem.  Cold solves
round-robin over the solvers (each sees the same load), medians of ``--reps``: the wall time of
``StandupOCP.solve(problem, verify=False)`` (Python and result evaluation included), for riccati also
its C core's own ``stats()["t_total"]`` (and the stage functions' share ``t_eval``), for Ipopt the
wall time of its nlpsol call (the result's ``wall_time``).  Then a warm re-solve (new target, from
the primal-dual solution), 8 starts, and the KL against Ipopt's on the other problems: every
subject's target of the cohort, tighter torque limits (a different local optimum is reported with
the stats of the riccati solve).
The compiled libraries are built into the cache on the first run (a few seconds), hits afterwards.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from humans import build_cohort  # noqa: E402
from ocp.collocation import OCPConfig, StandupOCP  # noqa: E402
from ocp.fatrop import fatrop_for  # noqa: E402
from ocp.problem import hoap3_problem  # noqa: E402

HS = "hermite_simpson"


def med(xs) -> float:
    return statistics.median(xs) * 1e3


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--reps", type=int, default=7)
    args = ap.parse_args()
    reps = args.reps
    cohort = build_cohort()
    prob = hoap3_problem(cohort.target.s, cohort.target.mean)
    new = prob.with_(target=np.clip(prob.target * 1.03, 1e-3, 1))
    print(f"== riccati Hermite-Simpson vs Ipopt Hermite-Simpson (compiled), default problem, N = 100; "
          f"medians of {reps} (ms)")
    builds = {}
    ocps = {}
    for name, cfg in (("Ipopt HS compiled", OCPConfig(transcription=HS)),
                      ("riccati HS", OCPConfig(transcription=HS, solver="riccati")),
                      ("riccati trapezoidal", OCPConfig(solver="riccati"))):
        b0 = time.perf_counter()
        o = StandupOCP(cfg)
        o.solve(prob, verify=False)               # builds the stage-wise library (or hits the cache)
        builds[name] = time.perf_counter() - b0
        ocps[name] = o
    ip = ocps["Ipopt HS compiled"]
    print(f"  Ipopt's library: {ip.library_note}; riccati's: "
          f"{fatrop_for(ocps['riccati HS'], prob, 'riccati').library_note}")
    walls = {k: [] for k in ocps}
    cores = {k: [] for k in ocps}
    evals = {k: [] for k in ocps}
    last = {}
    for _ in range(reps):
        for name, o in ocps.items():
            w0 = time.perf_counter()
            last[name] = o.solve(prob, verify=False)
            walls[name].append(time.perf_counter() - w0)
            if name.startswith("riccati"):
                st = fatrop_for(o, prob, "riccati").solver.stats()
                cores[name].append(st["t_total"])
                evals[name].append(st["t_eval"])
            else:
                cores[name].append(last[name].wall_time)        # the nlpsol call
    ref = last["Ipopt HS compiled"].kl
    base = med(walls["Ipopt HS compiled"])
    for name in ocps:
        r = last[name]
        extra = ""
        if name.startswith("riccati"):
            st = fatrop_for(ocps[name], prob, "riccati").solver.stats()
            extra = (f", evaluations {med(evals[name]):5.1f}, n_regularised {int(st['n_regularised'])}, "
                     f"n_soc {int(st['n_soc'])}")
        dkl = f" (dKL vs Ipopt HS {r.kl - ref:+.1e})" if name != "Ipopt HS compiled" else ""
        print(f"  {name:20s} cold solve(verify=False) {med(walls[name]):6.1f} (x{base / med(walls[name]):.2f}) | "
              f"solver core {med(cores[name]):6.1f}{extra} | {r.nit} it, {r.status} | KL {r.kl:.10f}{dkl} | "
              f"first build+solve {builds[name]:.1f} s")
    # warm re-solve and 8 starts, riccati HS
    ric = ocps["riccati HS"]
    fo = fatrop_for(ric, prob, "riccati")
    ww, wc = [], []
    for _ in range(reps):
        ric.solve(prob, verify=False)
        w0 = time.perf_counter()
        rw = ric.solve(new, warm_start=True, verify=False)
        ww.append(time.perf_counter() - w0)
        wc.append(fo._warm_solver.stats()["t_total"])
    cold_new = ip.solve(new, verify=False)
    print(f"  riccati HS warm re-solve (new target) {med(ww):6.1f} | core {med(wc):6.1f}, "
          f"{fo._warm_solver.stats()['iter_count']} it, dKL vs Ipopt's cold {rw.kl - cold_new.kl:+.1e}")
    ric.solve_multistart(prob, 8, verify=False)           # the per-thread solvers, once
    for workers in (1, 0):
        ms = []
        for _ in range(max(3, reps // 2)):
            w0 = time.perf_counter()
            rm = ric.solve_multistart(prob, 8, verify=False, workers=workers)
            ms.append(time.perf_counter() - w0)
        print(f"  riccati HS 8 starts, workers {rm.extra['multistart_workers']}: {med(ms):6.0f}, KL {rm.kl:.10f}, "
              f"iterations {[s['iterations'] for s in rm.extra['multistart']]}")
    problems = [(f"subject {i}", hoap3_problem(sub.s, sub.mean)) for i, sub in enumerate(cohort.subjects)]
    problems.append(("tighter torques", prob.with_(u_max=np.array([8.0, 8.0, 5.5]))))
    same = 0
    for label, p in problems:
        a, b = ip.solve(p, verify=False), ric.solve(p, verify=False)
        st = fo.solver.stats()
        ok = b.success and abs(b.kl - a.kl) < 1e-6
        same += ok
        note = "" if ok else "  <- another local optimum"
        if not ok:
            ms = ric.solve_multistart(p, 4, verify=False, workers=1)
            note += f" (riccati 4 starts: dKL {ms.kl - a.kl:+.1e})"
        print(f"  {label:16s} Ipopt HS {a.nit} it, KL {a.kl:.10f} | riccati HS {b.nit} it ({st['return_status']}, "
              f"n_regularised {int(st['n_regularised'])}, n_soc {int(st['n_soc'])}), dKL {b.kl - a.kl:+.1e}{note}")
    print(f"  Ipopt's HS optimum (|dKL| < 1e-6) on {same} of {len(problems)} other problems")


if __name__ == "__main__":
    main()
