"""Speed and robustness of the reward-matching OCP against the DE baseline (issue: OCP + baseline).

    .venv/bin/python bench/bench_ocp.py [--quick]

On the default problem (built-in cohort target, HOAP-3 Table I, real seated/standing postures):
build time, cold solve time and iterations (N = 100, both transcriptions), warm re-solve, one DE
fitness evaluation (a 1 kHz rollout), DE run to scipy's convergence criterion (tol 0.01) over 3
seeds, the KL of both, the effect of the regularisation, and a sweep of 17 problems, each also solved
from 8 starting points (the main job's multi-start),
through ``standup.executor`` (local processes; ``--scheduler ADDRESS``: a Dask cluster).  Then the same default problem on the 4-link
chain4 model (2-D COM offsets, inertias; the lifted formulation): build and cold solve at N = 100.
``--model-only`` runs the fatip3 OCP lines and the 4-link case, without DE and the sweep.
``--levers`` (also part of every run) measures the speed levers of issue 15 in one run, medians of
``--reps`` (default 7; 3 with ``--quick``) with wall AND CPU time (the machine is shared; CPU time is the
steadier one): the compiled NLP library (``OCPConfig.compiled``, the default) against CasADi's virtual
machine, Ipopt options, the lifted formulation, warm re-solve, threads for the 8 starts,
Hermite-Simpson, build and cached load, the KL against the reference optimum.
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
from ocp.baseline import Baseline, BaselineConfig, solve_baseline  # noqa: E402
from ocp.collocation import OCPConfig, StandupOCP  # noqa: E402
from ocp.problem import hoap3_problem, relative_angles, absolute_angles  # noqa: E402
from standup.executor import Executor  # noqa: E402
from standup.sweep import ocp_sweep  # noqa: E402


def med(xs):
    return statistics.median(xs)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--model-only", action="store_true", help="the OCP lines of fatip3 and chain4 only")
    ap.add_argument("--scheduler", help="run the problem sweep on this Dask scheduler (default: local processes)")
    ap.add_argument("--workers", type=int, default=None, help="local processes for the sweep (default: one per core)")
    ap.add_argument("--levers", action="store_true", help="the speed levers only")
    ap.add_argument("--reps", type=int, default=7, help="repeats of each timing in the levers section")
    args = ap.parse_args()
    cohort = build_cohort()
    tg = cohort.target
    prob = hoap3_problem(tg.s, tg.mean)
    reps = 3 if args.quick else 7
    if args.levers:
        levers(prob, 3 if args.quick else args.reps)
        return
    print("== OCP, default problem (Table I, real postures, N = 100)")
    ocps = {}
    for tr in ("trapezoidal", "hermite_simpson"):
        builds, cpus = [], []
        for _ in range(3):
            c0 = time.process_time()
            o = StandupOCP(OCPConfig(transcription=tr))
            cpus.append(time.process_time() - c0)
            builds.append(o.build_time)
        ocps[tr] = o
        sols = [o.solve(prob, verify=False) for _ in range(reps)]
        v = o.solve(prob)
        warm = [o.solve(prob.with_(target=np.clip(tg.mean * 1.03, 1e-3, 1)), warm_start=True, verify=False)
                for _ in range(reps)]
        print(f"{tr:16s} build {med(builds):.2f} s (cpu {med(cpus):.2f} s) | cold solve "
              f"{med(s.wall_time for s in sols) * 1e3:.0f} ms, "
              f"{sols[0].nit} iterations, KL {sols[0].kl:.5f}, success {sols[0].success} | warm re-solve (new target) "
              f"{med(w.wall_time for w in warm) * 1e3:.0f} ms, {warm[0].nit} it | fine-grid worst "
              f"{v.extra['fine_grid_max_violation']:.3g} ({v.extra['fine_grid_worst'][:40]}), tracking drift "
              f"{v.extra['tracking_drift_max_deg']:.3f} deg")
    o = ocps["trapezoidal"]
    if args.model_only:
        four_links(tg, reps)
        return
    levers(prob, max(reps, 5))
    print("== regularisation effect (trapezoidal)")
    for reg in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8):
        r = StandupOCP(OCPConfig(regularisation=reg)).solve(prob, verify=False)
        print(f"  reg {reg:.0e}: KL {r.kl:.5f}, regularisation term {r.extra['regularisation_term']:.2e}, "
              f"{r.nit} it, success {r.success}")
    print("== DE baseline")
    base = Baseline(prob)
    x = np.r_[relative_angles((prob.q_start + prob.q_end) / 2), 0.5]
    times = []
    for i in range(200):
        xi = x + 1e-7 * i
        t0 = time.perf_counter()
        base.evaluate(xi)
        times.append(time.perf_counter() - t0)
    print(f"  one fitness evaluation (3001-step 1 kHz rollout + reward + KL): median {med(times) * 1e3:.2f} ms")
    des = [solve_baseline(prob, BaselineConfig(maxiter=300, seed=s)) for s in (1, 2, 3)]
    for d in des:
        print(f"  seed: KL {d.kl:.5f}, {d.nit} generations, {d.nfev} evaluations ({d.extra['rollouts']} rollouts), "
              f"{d.wall_time:.1f} s, {d.message}")
    ocp_t = med(s.wall_time for s in [o.solve(prob, verify=False) for _ in range(reps)])
    ocp_kl = o.solve(prob, verify=False).kl
    print(f"  DE median {med(d.wall_time for d in des):.1f} s vs OCP {ocp_t * 1e3:.0f} ms: "
          f"{med(d.wall_time for d in des) / ocp_t:.0f}x; KL DE best {min(d.kl for d in des):.5f} vs OCP {ocp_kl:.5f}")
    print("== robustness sweep")
    problems = [("cohort mean", prob)]
    for sp in cohort.subjects:
        problems.append((f"target {sp.subject}", prob.with_(target=sp.mean)))
    for f in (0.9, 1.2, 1.5):
        problems.append((f"torque limits x{f}", prob.with_(u_max=prob.u_max * f)))
    for d in (-3.0, 3.0):
        th = relative_angles(prob.q_start)
        th[1] += np.radians(d)
        problems.append((f"seated knee {d:+.0f} deg", prob.with_(q_start=absolute_angles(th))))
    for so in (0.15, 0.35):
        problems.append((f"seat-off {so}", prob.with_(seat_off=so)))
    problems.append(("duration 2.5 s", prob.with_(duration=2.5)))
    ok = feasible = 0
    gains, ms_times = [], []
    t_sweep = time.perf_counter()
    with Executor(args.scheduler, args.workers) as ex:      # standup.executor: local processes by default
        rows = ocp_sweep(problems, o.config, starts=8, executor=ex)   # 8: the main job's default ([ocp] starts)
    t_sweep = time.perf_counter() - t_sweep
    for r in rows:
        name = r["name"]
        if r["refused"]:
            print(f"  {name:22s} refused as infeasible: {r['refused']}")
            continue
        feasible += 1
        ok += r["success"]
        ms_times.append(r["ms_wall_s"])
        if r["success"] and r["ms_success"]:
            gains.append(r["ms_kl"] / r["kl"])
        print(f"  {name:22s} success {r['success']}, KL {r['kl']:.5f}, {r['nit']} it, {r['wall_s'] * 1e3:.0f} ms"
              + ("" if r["success"] else f" ({r['message']})")
              + f" | 8 starts: KL {r['ms_kl']:.5f} ({r['ms_wall_s']:.2f} s)")
    print(f"  solved {ok} of {feasible} feasible problems ({len(problems)} posed); the sweep took {t_sweep:.1f} s "
          f"wall on {ex.describe()}")
    g = np.array(gains)
    print(f"  multi-start (8): KL lower than the single start on {int(np.sum(g < 0.999))} of {g.size} problems; "
          f"KL ratio best/single median {np.median(g):.3f}, min {g.min():.3f}; median {med(ms_times):.2f} s per problem")
    four_links(tg, reps)


def _timed(fn, reps):
    """(median wall [s], median CPU [s], last result) of ``reps`` calls of fn()."""
    walls, cpus = [], []
    for _ in range(reps):
        c0, t0 = time.process_time(), time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return med(walls), med(cpus), out


REFERENCE_KL = 0.0049908995       # the default problem's cold-solve optimum (issue 15: the same within 1e-6)


def levers(prob, reps):
    """Issue 15's OCP levers and targets on the default problem (N = 100, trapezoidal), in one run, wall
    AND CPU medians of ``reps``: the NLP in CasADi's virtual machine (the scalar graph) against the
    compiled library (one point's and one interval's code in a loop, ocp/separable.py; compiled into a
    fresh temporary cache, so the first build includes the compiler), Ipopt options, the lifted
    formulation; warm re-solve; 8 starts serial and threaded; Hermite-Simpson; build and cached load."""
    import os
    import tempfile
    print(f"== speed levers, default problem, N = 100, trapezoidal (medians of {reps}; wall | cpu; "
          f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f})")
    with tempfile.TemporaryDirectory(prefix="bench-ocp-cache-") as tmp:
        cache = {"cache_dir": tmp}
        os.environ.pop("STANDUP_CACHE_DIR", None)         # the bench's own fresh cache (config cache_dir)
        configs = {"VM (scalar graph)": OCPConfig(compiled="no"),
                   "VM + lifted": OCPConfig(compiled="no", lifted=True),
                   "compiled (default)": OCPConfig(compiled="yes", **cache),
                   "compiled + lifted": OCPConfig(compiled="yes", lifted=True, **cache),
                   "compiled + adaptive mu": OCPConfig(compiled="yes", ipopt={"ipopt.mu_strategy": "adaptive"}, **cache),
                   "compiled + relaxed fixed vars": OCPConfig(
                       compiled="yes", ipopt={"ipopt.fixed_variable_treatment": "relax_bounds"}, **cache),
                   "compiled + MUMPS PORD": OCPConfig(compiled="yes", ipopt={"ipopt.mumps_pivot_order": 4}, **cache)}
        rows, builds = {}, {}
        for name, cfg in configs.items():
            first = None
            if cfg.compiled == "yes":
                c0, t0 = time.process_time(), time.perf_counter()
                o = StandupOCP(cfg)
                first = (time.perf_counter() - t0, time.process_time() - c0, o.library_note)
            bw, bc, o = _timed(lambda: StandupOCP(cfg), 5)
            if cfg.compiled == "yes" and o._library is None:
                print(f"  {name:30s} no library: {o.library_note}")
            rows[name], builds[name] = o, (bw, bc, first)
        # the cold solves round-robin (each configuration sees the same load over the run)
        times = {name: [] for name in rows}
        for _ in range(reps):
            for name, o in rows.items():
                times[name].append(_timed(lambda: o.solve(prob, verify=False), 1))
        ref = None
        for name, o in rows.items():
            w, c, r = med(t[0] for t in times[name]), med(t[1] for t in times[name]), times[name][-1][2]
            ref = ref or (w, c, r)
            o.solve(prob, verify=False)
            st = o.solver.stats()
            ev = sum(st[f"t_wall_{k}"] for k in ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l"))
            bw, bc, first = builds[name]
            fb = f"first build (compiling) {first[0]:.2f} | {first[1]:.2f} s, " if first else ""
            print(f"  {name:30s} {fb}build {bw:.3f} | {bc:.3f} s | cold {w * 1e3:6.1f} | {c * 1e3:6.1f} ms "
                  f"(x{ref[0] / w:.2f} | x{ref[1] / c:.2f}), {r.nit} it, evaluations {ev * 1e3:.1f} ms | "
                  f"KL {r.kl:.10f} (vs reference {r.kl - REFERENCE_KL:+.1e}), success {r.success}")
        vm, cc = rows["VM (scalar graph)"], rows["compiled (default)"]
        new = prob.with_(target=np.clip(prob.target * 1.03, 1e-3, 1))
        for name, oo in (("VM", vm), ("compiled", cc)):
            oo.solve(new, warm_start=oo.solve(prob, verify=False).extra["w"], verify=False)     # the warm solver, once
            start = oo.solve(prob, verify=False).extra["w"]
            w, c, r = _timed(lambda: oo.solve(new, warm_start=start, verify=False), reps)
            print(f"  warm re-solve (new target), {name:9s} {w * 1e3:6.1f} | {c * 1e3:6.1f} ms, {r.nit} it, KL {r.kl:.10f}")
        for name, oo in (("VM", vm), ("compiled", cc)):
            oo.solve_multistart(prob, starts=8, verify=False)                  # the per-thread solvers, once
            for workers in (1, 0):
                w, c, r = _timed(lambda: oo.solve_multistart(prob, starts=8, verify=False, workers=workers),
                                 max(3, reps // 2))
                print(f"  8 starts, {name:9s} workers {r.extra['multistart_workers']}: {w * 1e3:6.0f} | {c * 1e3:6.0f} ms, "
                      f"KL {r.kl:.10f}, {sum(m['iterations'] for m in r.extra['multistart'])} iterations in all")
        hs = {}
        for name, cfg in (("VM", OCPConfig(transcription="hermite_simpson", compiled="no")),
                          ("compiled", OCPConfig(transcription="hermite_simpson", compiled="yes", **cache))):
            t0 = time.perf_counter()
            StandupOCP(cfg)
            first = time.perf_counter() - t0
            bw, bc, hs[name] = _timed(lambda: StandupOCP(cfg), 3)
            print(f"  Hermite-Simpson {name:9s} build {'(first, compiling) %.2f s, ' % first if cfg.compiled == 'yes' else ''}"
                  f"{bw:.3f} | {bc:.3f} s", end="")
            w, c, r = _timed(lambda: hs[name].solve(prob, verify=False), reps)
            print(f" | cold {w * 1e3:6.1f} | {c * 1e3:6.1f} ms, {r.nit} it, KL {r.kl:.10f}")
    from ocp.fatrop import FatropOCP
    plain = StandupOCP(OCPConfig(lifted=False, compiled="no"))
    bw, bc, fo = _timed(lambda: FatropOCP(plain), 1)
    w, c, fr = _timed(lambda: fo.solve(prob), reps)
    wi, ci, ri = _timed(lambda: plain.solve(prob, verify=False), reps)
    print(f"  fatrop (stage-wise, structure detection) build {bw:.2f} | {bc:.2f} s, cold {w * 1e3:6.1f} | {c * 1e3:6.1f} ms, "
          f"{fr['iterations']} it, KL {fr['kl']:.10f}, success {fr['success']} | Ipopt on the same NLP (VM): "
          f"{wi * 1e3:6.1f} | {ci * 1e3:6.1f} ms, {ri.nit} it, KL {ri.kl:.10f}")


def four_links(tg, reps):
    """The default problem on chain4 (shank, thigh, pelvis, torso: 2-D COM offsets and inertias, HOAP-3's
    estimate in robot.toml): build and cold solve, both transcriptions, N = 100."""
    from derive import Model
    from hoap3 import load_robot
    model = Model.load("chain4")
    model.functions                                   # derived once per process, not part of a build
    robot = load_robot()
    try:
        prob = hoap3_problem(tg.s, tg.mean, model=model)
        note = "HOAP-3's limits"
    except (KeyError, ValueError) as exc:             # robot.toml has no lumbar (waist pitch) limits yet
        u_max = np.array([robot.torque_limit_peak[("ankle", "knee", "hip").index(j)] if j in ("ankle", "knee", "hip")
                          else robot.torque_limit_peak[2] for j in model.joint_names])
        lim = np.array([robot.theta_limits[("ankle", "knee", "hip").index(j)] if j in ("ankle", "knee", "hip")
                        else np.radians([-30.0, 30.0]) for j in model.joint_names])
        prob = hoap3_problem(tg.s, tg.mean, model=model, u_max=u_max, theta_limits=lim)
        note = f"lumbar: the hip's torque limit and +-30 deg; robot.toml has none: {exc!r}"
    print(f"== 4-link chain4 (COM offsets, inertias), default problem, N = 100 ({note})")
    for tr in ("trapezoidal", "hermite_simpson"):
        builds, cpus = [], []
        for _ in range(3):
            c0 = time.process_time()
            o = StandupOCP(OCPConfig(transcription=tr), model=model)
            cpus.append(time.process_time() - c0)
            builds.append(o.build_time)
        sols = [o.solve(prob, verify=False) for _ in range(reps)]
        v = o.solve(prob)
        print(f"{tr:16s} build {med(builds):.2f} s (cpu {med(cpus):.2f} s) | cold solve "
              f"{med(s.wall_time for s in sols) * 1e3:.0f} ms, "
              f"{sols[0].nit} iterations, KL {sols[0].kl:.5f}, success {sols[0].success} | fine-grid worst "
              f"{v.extra['fine_grid_max_violation']:.3g}, tracking drift {v.extra['tracking_drift_max_deg']:.3f} deg")


if __name__ == "__main__":
    main()
