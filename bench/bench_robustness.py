"""The robustness Monte Carlo of a run's deployed plan (``standup robustness``) and its wall time, and
the main job's eight MuJoCo cases serially and on local processes (issue 15, scale-out).

    .venv/bin/python bench/bench_robustness.py RUN_DIR [--runs 1000] [--workers 2] [--scheduler ADDR]
                                               [--out DIR] [--cases]

RUN_DIR: a folder of ``standup run`` (its deployed plan, config and target profile: the chair is
re-planned).  Prints the success rates with their 95 % Wilson intervals, the study's wall time, the
CPU time its runs took (summed over the workers: on a shared machine the wall time depends on the
other load, the CPU time much less; ``CPU / workers`` is the wall time on that many idle cores) and the
load average.  ``--cases``: the pipeline's eight fixed cases (sim.robustness.check_cases) on 1 and on
``--workers`` processes, with their rows compared (equal but for the timings).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def study(args) -> None:
    from standup import cli
    out = Path(args.out or ROOT / "bench" / "out" / "robustness")
    argv = (["--scheduler", args.scheduler] if args.scheduler else []) + [
        "robustness", args.run_dir, "--runs", str(args.runs), "--workers", str(args.workers), "--out", str(out)]
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    rc = cli.main(argv)
    wall = time.perf_counter() - t0
    if rc != 0:
        sys.exit(rc)
    data = json.loads((out / "robustness.json").read_text())
    cpu = data["run_cpu_s_total"]
    print(f"{data['runs']} runs: {data['wall_s']:.1f} s wall for the study ({wall:.1f} s with loading the run) on "
          f"{data['executor']}; runs: median {data['run_wall_s_median']:.2f} s wall each, {cpu:.1f} s CPU in total "
          f"({cpu / data['runs']:.3f} s a run; CPU / {args.workers} workers = {cpu / args.workers:.1f} s); load average "
          f"{load0[0]:.1f} before, {os.getloadavg()[0]:.1f} after (2 cores)")


def cases(args) -> None:
    import numpy as np
    from ocp.collocation import interpolate_solution
    from sim.robustness import ReplanSpec, RunItem, StudyPlan, check_cases, run_items
    from standup.cli import _replan_problem
    from standup.executor import Executor
    from standup.runfiles import load_problem, load_results, load_trajectory, run_dir
    run = run_dir(args.run_dir)
    res = load_results(run)
    _, transcription, data = load_trajectory(run, res)
    pr = load_problem(run, res)
    d = float(data["t"][-1])
    t = np.arange(0.0, d + 1e-9, 0.001)
    q, qd, qdd = interpolate_solution(data["t"], data["q"], data["qd"], data["qdd"], transcription, t)
    spec = _replan_problem(run, pr["params"], say=lambda *a: None)
    m = pr["model"]
    plan = StudyPlan(t, q, qd, qdd, pr["params"], pr["u_max"], tuple(pr["support"]), pr["seat_off"] * d, m.name,
                     str(m.root), m.hash, 1, ReplanSpec(*spec, duration=d) if spec else None)
    items = [RunItem(i, p, 0) for i, p in enumerate(check_cases(replan=spec is not None))]
    rows, walls = {}, {1: [], args.workers: []}
    run_items(plan, items[:1], Executor(workers=1))          # this process's imports and re-plan OCP: paid once
    for w in (args.workers, 1, args.workers, 1):              # alternated: the machine's load drifts
        t0 = time.perf_counter()
        with Executor(workers=w) as ex:                       # a new pool each time: its start is counted
            rows[w] = run_items(plan, items, ex)
        walls[w].append(time.perf_counter() - t0)
    strip = [[{k: v for k, v in r.items() if k not in ("wall_s", "cpu_s")} for r in rows[w]] for w in rows]
    ok = sum(r["stood_up"] for r in rows[1])
    s, p = statistics.median(walls[1]), statistics.median(walls[args.workers])
    print(f"8 cases: stood up {ok}/{len(items)}; serial {s:.1f} s, {args.workers} processes (pool start included) "
          f"{p:.1f} s (medians of 2; serial / processes {s / p:.2f}); rows equal: {strip[0] == strip[1]}; load average "
          f"{os.getloadavg()[0]:.1f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir")
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scheduler", help="a Dask scheduler address (default: local processes)")
    ap.add_argument("--out", help="folder for robustness.csv/.json/.png (default: bench/out/robustness)")
    ap.add_argument("--cases", action="store_true", help="only the pipeline's 8 cases, serial vs --workers processes")
    args = ap.parse_args()
    cases(args) if args.cases else study(args)


if __name__ == "__main__":
    main()
