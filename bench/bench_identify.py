"""Speed and quality of the pendulum identification (issue 14): one run and three runs jointly.

    .venv/bin/python bench/bench_identify.py [--repeats 5] [--de-runs 3] [--model fatip3 [--fit l m]]

1. The shared HOAP-3 run, commanded vs encoder angles: fit RMSE, parameters on a bound, the
   cross-validation by contiguous blocks (held-out RMSE of the fit, of Table I, of the fit with the
   prior Table I +- 10 %).
2. Three simulated stand-ups (the SIL on three posture plans, a known pendulum unlike Table I, written
   as HOAP-3 logs and read back as run folders by hoap3.runs.load_runs): joint least squares cold
   (first fit of these samples: build + compile, or a load from the disk cache) and warm (the solver built; median of
   ``--repeats``), DE over the three runs (seeds 1..N, median), leave-one-run-out cross-validation
   cold (a new problem) and after the joint fit (the CLI's order), the truth against the intervals.
Times are wall-clock medians of runs in this process (the machine is shared: compare the ratios).
The compiled functions go to an empty compile cache unless ``--cached`` (then a cold fit may be a load).
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from derive import DEFAULT_MODEL, Model  # noqa: E402
from hoap3 import identify as ident  # noqa: E402
from hoap3 import load_robot  # noqa: E402
from hoap3.crossval import cross_validate  # noqa: E402
from hoap3.identify import Prior, fit_names, identifiability, identify_de, identify_lsq, load_identification_data  # noqa: E402

#: the simulated pendulum (tests/test_runs.py's known truth) and three posture plans
TRUTH = {"m": [0.70, 0.75, 3.45605], "l": [0.170, 0.255, 0.260]}
PLANS = ({"lean": 0.25, "t_lean": 1.2, "duration": 3.0}, {"lean": 0.25, "t_lean": 1.2, "duration": 2.6, "tilt": 0.05},
         {"lean": 0.20, "t_lean": 1.4, "duration": 3.2})


def _cpu() -> float:
    """CPU seconds of this process and its finished children (the JIT's compiler): on the shared machine
    the wall-clock time waits for the other engineers' jobs, the CPU time does not."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _on_bounds(res) -> str:
    return ", ".join(res.not_identified) or "none"


def real_run(data_dir, model, fit, prior) -> None:
    print("== the shared HOAP-3 run: commanded vs encoder angles ==")
    print("| angles | fit RMSE mm | on a bound | CV held-out: fit mm | Table I mm | fit with prior mm |")
    print("|---|---|---|---|---|---|")
    for angles in ("commanded", "encoders"):
        data = load_identification_data(data_dir, model=model, angles=angles)
        res = identify_lsq(data, model=model, fit=fit)
        cv = cross_validate([data], prior=prior, model=model, fit=fit)
        print(f"| {angles} | {res.rmse * 1e3:.2f} | {_on_bounds(res)} | {cv.mean('rmse_identified_mm'):.2f} | "
              f"{cv.mean('rmse_reference_mm'):.2f} | {cv.mean('rmse_prior_mm'):.2f} |")
        print("  " + cv.verdict())


def simulated_runs(folder: Path, model) -> tuple:
    from hoap3.export import template_sequence
    from hoap3.runs import load_runs
    from hoap3.sil import run_sil, write_sil_run
    from sim.plans import posture_plan
    robot = load_robot()
    p = model.pack({"g": robot.g, "h": robot.ankle_height, **TRUTH})
    for i, plan in enumerate(PLANS):
        t, q, qd, qdd = posture_plan(model, **plan)
        sil = run_sil(t, q, qd, qdd, p, robot.torque_limits(model, "peak"), robot.support, plan["t_lean"] + 0.2,
                      template_sequence(robot).joints[0], model=model, settle_s=0.1, substeps=2, encoder_noise=0,
                      fsr_noise=0.0)
        write_sil_run(folder / f"plan{i}", sil, meta={"params": p, "plan": plan})
    runs = load_runs([folder / f"plan{i}" for i in range(len(PLANS))], model=model, angles="encoders",
                     diff_window_s=0.05)
    return p, runs


def three_runs(model, args, prior) -> None:
    print("\n== three simulated runs (SIL, known truth), measured angles ==")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        p, runs = simulated_runs(Path(tmp), model)
        print(f"simulated and read back in {time.perf_counter() - t0:.1f} s: "
              + ", ".join(f"{r.description['run']} ({int(r.window.sum())} samples)" for r in runs))
    truth = np.array([p[model.index(n)] for n in fit_names(model)])
    total = float(np.sum(model.masses(p)))
    kw = dict(model=model, total_mass=total, fit=args.fit)
    ident._PROBLEMS.clear()
    t0, c0 = time.perf_counter(), _cpu()
    res = identify_lsq(runs, **kw)
    cold, cold_cpu = time.perf_counter() - t0, _cpu() - c0
    warm, warm_cpu = [], []
    for _ in range(args.repeats):
        t0, c0 = time.perf_counter(), _cpu()
        identify_lsq(runs, **kw)
        warm.append(time.perf_counter() - t0)
        warm_cpu.append(_cpu() - c0)
    print(res.summary())
    print(f"least squares over 3 runs: cold {cold:.2f} s wall, {cold_cpu:.2f} s CPU (build + compile); warm median "
          f"{statistics.median(warm):.3f} s wall, {statistics.median(warm_cpu):.3f} s CPU over {len(warm)} (target <= 1 s); "
          f"ratio cold/warm (wall) {cold / statistics.median(warm):.0f}x")
    info = identifiability(runs, res.theta, model=model, fit=args.fit, total_mass=total)
    for k, v in info["intervals"].items():
        tv = truth[list(info["intervals"]).index(k)]
        inside = v["lo"] <= tv <= v["hi"]
        print(f"  {k}: {v['value']:.4f} [{v['lo']:.4f}, {v['hi']:.4f}] {v['method']}; truth {tv:.4f} "
              f"{'inside' if inside else 'OUTSIDE'}; " + ("identified" if v["identified"] else f"NOT IDENTIFIED ({v['why']})"))
    cv_after, cv_after_cpu = [], []
    for _ in range(args.repeats):
        t0, c0 = time.perf_counter(), _cpu()
        cv = cross_validate(runs, model=model, total_mass=total, fit=args.fit)
        cv_after.append(time.perf_counter() - t0)
        cv_after_cpu.append(_cpu() - c0)
    ident._PROBLEMS.clear()
    t0, c0 = time.perf_counter(), _cpu()
    cross_validate(runs, model=model, total_mass=total, fit=args.fit)
    cv_cold, cv_cold_cpu = time.perf_counter() - t0, _cpu() - c0
    print(cv.markdown())
    print(f"cross-validation of 3 runs (least squares): after the joint fit median {statistics.median(cv_after):.2f} s wall, "
          f"{statistics.median(cv_after_cpu):.2f} s CPU; cold (new problem, compile included) {cv_cold:.2f} s wall, "
          f"{cv_cold_cpu:.2f} s CPU (target <= 5 s)")
    cvp = cross_validate(runs, model=model, total_mass=total, fit=args.fit, prior=prior)
    print("with the prior: " + cvp.verdict())
    de, de_cpu = [], []
    for s in range(1, args.de_runs + 1):
        c0 = _cpu()
        de.append(identify_de(runs, seed=s, **kw))
        de_cpu.append(_cpu() - c0)
    for d, c in zip(de, de_cpu):
        print(f"DE: RMSE {d.rmse * 1e3:.3f} mm, {d.nit} generations, {d.nfev} evaluations, {d.wall_time:.1f} s wall, "
              f"{c:.1f} s CPU")
    print(f"DE over 3 runs: median {statistics.median(d.wall_time for d in de):.1f} s wall, {statistics.median(de_cpu):.1f} s "
          f"CPU (target <= 30 s); ratio DE / LSQ warm (wall) {statistics.median(d.wall_time for d in de) / statistics.median(warm):.0f}x")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "hoap3"))
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--model", default=DEFAULT_MODEL)
    ap.add_argument("--fit", nargs="*", default=None, help="what to fit: kinds (m l c d I), names or labels")
    ap.add_argument("--de-runs", type=int, default=3, help="seeded DE runs (seeds 1..N)")
    ap.add_argument("--skip-real", action="store_true")
    ap.add_argument("--skip-sim", action="store_true")
    ap.add_argument("--cached", action="store_true", help="use the user's compile cache (default: an empty one, "
                                                          "so 'cold' includes the compile)")
    args = ap.parse_args()
    if not args.cached:                # the cold figures are a compile, not a load from an earlier run's cache
        import atexit
        import shutil
        os.environ["STANDUP_CACHE_DIR"] = tempfile.mkdtemp(prefix="bench_identify_cache_")
        atexit.register(shutil.rmtree, os.environ["STANDUP_CACHE_DIR"], True)
    model = Model.load(args.model)
    prior = Prior(spread=0.10)
    if not args.skip_real:
        real_run(args.data, model, args.fit, prior)
    if not args.skip_sim:
        three_runs(model, args, prior)


if __name__ == "__main__":
    main()
