"""fatrop (ocp/fatrop.py) against Ipopt (today's StandupOCP) on the default problem, in one run.

    .venv/bin/python bench/bench_fatrop.py [--reps 7]

Default problem (built-in cohort target, HOAP-3 Table I, real postures), N = 100, trapezoidal.
Medians of ``--reps`` with wall AND CPU time (the machine is shared; CPU time is the steadier one):
cold solve, warm re-solve (new target, from the old solution), 8 starts (serial and threads),
iterations, KL; for fatrop each lever on its own line (the NLP form, compiled C, options), and a
profile of one solve: the NLP functions' evaluation (CasADi's ``t_wall_*`` stats) against the rest
(fatrop's own linear algebra and iterations; the Python around the call).  The compiled library
is built into the cache on the first run (a few seconds), a hit afterwards.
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
from ocp.fatrop import FatropOCP  # noqa: E402
from ocp.problem import hoap3_problem  # noqa: E402

EVALS = ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l")


def timed(fn, reps):
    """(median wall [s], median CPU [s], last result)."""
    walls, cpus, out = [], [], None
    for _ in range(reps):
        c0, w0 = time.process_time(), time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return statistics.median(walls), statistics.median(cpus), out


def evals_ms(solver) -> float:
    st = solver.stats()
    return 1e3 * sum(st.get(f"t_wall_{k}", 0.0) for k in EVALS)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--reps", type=int, default=7)
    args = ap.parse_args()
    reps = args.reps
    tg = build_cohort().target
    prob = hoap3_problem(tg.s, tg.mean)
    new = prob.with_(target=np.clip(prob.target * 1.03, 1e-3, 1))
    print(f"== fatrop vs Ipopt, default problem, N = 100 trapezoidal; medians of {reps}, wall | CPU")

    b0 = time.perf_counter()
    ipopt = StandupOCP(OCPConfig())
    ib = time.perf_counter() - b0
    levers = [("flat SX NLP, VM, mu_init 0.1 (fatrop's default)", dict(form="flat", options={"mu_init": 0.1, "linsol_it_ref": True})),
              ("mapped MX NLP, VM", dict(form="mapped", options={"mu_init": 0.1, "linsol_it_ref": True})),
              ("mapped, own derivatives compiled to C", dict(compiled="yes", options={"mu_init": 0.1, "linsol_it_ref": True})),
              ("  + mu_init 5e-3", dict(compiled="yes", options={"linsol_it_ref": True})),
              ("  + linsol_it_ref false (the default)", dict(compiled="yes")),
              ("flat SX NLP, VM, the default options (no compiler)", dict(form="flat"))]
    built = []
    for label, kw in levers:
        b0, c0 = time.perf_counter(), time.process_time()
        fo = FatropOCP(ipopt, **kw)
        built.append((label, kw, fo, time.perf_counter() - b0, time.process_time() - c0))
    comp = StandupOCP(OCPConfig(compiled="cached"))
    # the cold solves round-robin over the solvers, so that each sees the same load
    runs = [("Ipopt", lambda: ipopt.solve(prob, verify=False))]
    if comp._library is not None:
        runs.append(("Ipopt compiled", lambda: comp.solve(prob, verify=False)))
    runs += [(label, (lambda fo=fo: fo.solve(prob))) for label, _, fo, _, _ in built]
    times = {name: ([], []) for name, _ in runs}
    last = {}
    for _ in range(reps):
        for name, fn in runs:
            w, c, last[name] = timed(fn, 1)
            times[name][0].append(w)
            times[name][1].append(c)
    med2 = {name: (statistics.median(a), statistics.median(b)) for name, (a, b) in times.items()}
    ri = last["Ipopt"]
    ref = ri.kl
    w, c = med2["Ipopt"]
    print(f"Ipopt (StandupOCP, VM)         build {ib:.2f} s | cold {w * 1e3:6.1f} | {c * 1e3:6.1f} ms, {ri.nit} it, "
          f"evaluations {evals_ms(ipopt.solver):.1f} ms, KL {ri.kl:.10f}")
    ipopt.solve(new, warm_start=True, verify=False)                  # the warm solver, built once
    start = ipopt.solve(prob, verify=False).extra["w"]
    w, c, rw = timed(lambda: ipopt.solve(new, warm_start=start, verify=False), reps)
    print(f"  warm re-solve (new target)                 {w * 1e3:6.1f} | {c * 1e3:6.1f} ms, {rw.nit} it, KL {rw.kl:.10f}")
    ipopt.solve_multistart(prob, starts=8, verify=False)             # the per-thread solvers, once
    for workers in (1, 0):
        w, c, rm = timed(lambda: ipopt.solve_multistart(prob, starts=8, verify=False, workers=workers), max(3, reps // 2))
        print(f"  8 starts, workers {rm.extra['multistart_workers']}                        {w * 1e3:6.0f} | "
              f"{c * 1e3:6.0f} ms, KL {rm.kl:.10f}")
    if comp._library is not None:
        w, c = med2["Ipopt compiled"]
        rc = last["Ipopt compiled"]
        print(f"Ipopt, compiled NLP (cache hit)            {w * 1e3:6.1f} | {c * 1e3:6.1f} ms, {rc.nit} it, "
              f"evaluations {evals_ms(comp.solver):.1f} ms, KL {rc.kl:.10f}")
    else:
        print(f"Ipopt, compiled NLP: not in the cache ({comp.library_note}; bench/bench_ocp.py --levers --compile)")
    print("fatrop levers (each line adds to the one above unless it says otherwise; cold solves round-robin with Ipopt's):")
    best = None
    for label, kw, fo, bw, bc in built:
        w, c = med2[label]
        r = last[label]
        note = f", library: {fo.library_note}" if kw.get("compiled") else ""
        print(f"  {label:47s} build {bw:5.2f} | {bc:5.2f} s | cold {w * 1e3:6.1f} | {c * 1e3:6.1f} ms (x{med2['Ipopt'][1] / c:.2f} CPU), "
              f"{r['iterations']} it, evaluations {evals_ms(fo.solver):5.1f} ms, KL {r['kl']:.10f} (dKL {r['kl'] - ref:+.1e}){note}")
        if "(the default)" in label:
            best = fo
    fo = best
    if fo._library is not None:
        b0 = time.perf_counter()
        FatropOCP(ipopt, compiled="cached")
        print(f"  compiled library from the cache: build {time.perf_counter() - b0:.2f} s")
    # profile of one solve of the default fatrop
    w0 = time.perf_counter()
    r = fo.solve(prob)
    wall = (time.perf_counter() - w0) * 1e3
    st = fo.solver.stats()
    ev = evals_ms(fo.solver)
    call = r["wall_time"] * 1e3
    per = {k: 1e3 * st.get(f"t_wall_{k}", 0.0) / max(1, st.get(f"n_call_{k}", 1)) for k in EVALS}
    print(f"  profile of one solve: {wall:.1f} ms = evaluations {ev:.1f} ms + fatrop {call - ev:.1f} ms "
          f"({(call - ev) / max(1, r['iterations']):.2f} ms per iteration, {r['iterations']} it) + Python {wall - call:.1f} ms; "
          f"per call: " + ", ".join(f"{k[4:]} {v:.3f}" for k, v in per.items()) + " ms")
    start = fo.solve(prob)["stage_point"]
    fo.solve_warm(new, start)
    w, c, rw = timed(lambda: fo.solve_warm(new, start), reps)
    print(f"  warm re-solve (new target, primal start, mu_init 1e-7) {w * 1e3:6.1f} | {c * 1e3:6.1f} ms, "
          f"{rw['iterations']} it, KL {rw['kl']:.10f}")
    fo.solve_multistart(prob, starts=8)
    for workers in (1, 0):
        w, c, rm = timed(lambda: fo.solve_multistart(prob, starts=8, workers=workers), max(3, reps // 2))
        print(f"  8 starts, workers {rm['multistart_workers']}                        {w * 1e3:6.0f} | {c * 1e3:6.0f} ms, "
              f"KL {rm['kl']:.10f}, iterations {[s['iterations'] for s in rm['multistart']]}")


if __name__ == "__main__":
    main()
