"""Hermite-Simpson through the riccati backend (ocp/stagewise_hs.py) against Ipopt's Hermite-Simpson
(StandupOCP, compiled NLP), in one run.

    .venv/bin/python bench/bench_riccati_hs.py [--reps 7]
    .venv/bin/python bench/bench_riccati_hs.py --trace 3     # riccati's iterates against Ipopt's

``--trace SUBJECT`` (the default cohort's subject, -1: the built-in target): Ipopt on the same
stage-wise NLP (the stage functions inlined) and riccati, each stopped after k = 1, 2, ...
iterations from the same start: the largest difference of their iterates, Ipopt's and riccati's
inertia correction (delta_w) at each iteration; where the two paths part.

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

import casadi as ca
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from humans import build_cohort  # noqa: E402
from ocp.collocation import OCPConfig, StandupOCP  # noqa: E402
from ocp import riccati  # noqa: E402
from ocp.fatrop import FatropOCP, fatrop_for, stage_functions  # noqa: E402
from ocp.problem import hoap3_problem  # noqa: E402

HS = "hermite_simpson"


def med(xs) -> float:
    return statistics.median(xs) * 1e3


def stagewise_nlp(fo) -> dict:
    """The stage-wise NLP that ``fo`` (riccati backend) solves, as one SX NLP for Ipopt."""
    stage, terminal = stage_functions(fo.ocp)
    n, N, nu = fo._n, fo._N, fo._nu
    w, p = ca.SX.sym("w", N * (3 * n + nu) + 3 * n), ca.SX.sym("p", fo._np_all)
    Xs, Us, PK, pg, XN = fo._stage_inputs(w, p)
    f, g = 0, []
    for k in range(N):
        fk, Fk, gk = stage(Xs[:, k], Us[:, k], PK[:, k], pg)
        f += fk
        g += [(Xs[:, k + 1] if k + 1 < N else XN) - Fk, gk]
    fN, gN = terminal(XN, PK[:, N], pg)
    return {"x": w, "p": p, "f": f + fN, "g": ca.vertcat(*g, gN)}


def trace(subject: int, iterations: int = 30) -> None:
    cohort = build_cohort()
    src = cohort.target if subject < 0 else cohort.subjects[subject]
    prob = hoap3_problem(src.s, src.mean)
    o = StandupOCP(OCPConfig(transcription=HS))
    fo = FatropOCP(o, backend="riccati", compiled="yes")
    nlp = stagewise_nlp(fo)
    parts, _ = o._unpack(o.initial_guess(prob))
    kw = dict(zip(("lbx", "ubx", "lbg", "ubg"), fo.bounds(prob)), x0=fo._stage_point(parts),
              p=np.r_[o.parameters(prob), prob.duration])
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.tol": o.config.tol, "ipopt.sb": "yes"}
    full = ca.nlpsol("stagewise", "ipopt", nlp, opts)
    full(**kw)
    reg = full.stats()["iterations"]["regularization_size"]
    print(f"== {'the built-in target' if subject < 0 else f'subject {subject}'}, Hermite-Simpson N = 100: "
          f"Ipopt on the stage-wise NLP {full.stats()['iter_count']} it; stopped after k iterations:")
    n_prev = 0
    for k in range(1, iterations + 1):
        ip = ca.nlpsol("stagewise", "ipopt", nlp, {**opts, "ipopt.max_iter": k})
        xi = np.asarray(ip(**kw)["x"]).ravel()
        rs = riccati.RiccatiSolver(fo._library, fo._N, 3 * fo._n, fo._nu, fo._ng, fo._split,
                                   dict(fo.options, max_iter=k), gap_pattern=fo._pattern)
        xr = rs(**kw)["x"]
        st = rs.stats()
        print(f"  k {k:2d}: max |x_ipopt - x_riccati| {np.max(np.abs(xi - xr)):.1e} | delta_w Ipopt "
              f"{reg[k] if k < len(reg) else float('nan'):.0e}, riccati {st['regularisation']:.0e} "
              f"({int(st['n_regularised']) - n_prev} attempts) | riccati mu {st['mu']:.0e}")
        n_prev = int(st["n_regularised"])


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--trace", type=int, default=None, metavar="SUBJECT")
    args = ap.parse_args()
    if args.trace is not None:
        trace(args.trace)
        return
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
