"""Speed of reading a HOAP-3 run folder: find_run (the files by content) and load_run (read, check,
differentiate, seat-off) on the shared run, medians of ``--repeats`` in one process.

    .venv/bin/python bench/bench_runs.py [--data ../shared/data/hoap3] [--repeats 5] [--sil]

``--sil`` also times a SIL stand-up written as a run folder (hoap3.sil.write_sil_run) and read back.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hoap3.runs import find_run, load_identification_data, load_run  # noqa: E402


def _median(fn, repeats: int) -> tuple[float, list]:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "hoap3"))
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--sil", action="store_true")
    args = ap.parse_args()
    load_run(args.data)                                  # imports, the model's CasADi functions
    rows = [("find_run", lambda: find_run(args.data)),
            ("load_run (folder: find_run + read + checks + derivatives)", lambda: load_run(args.data)),
            ("load_run (encoder angles)", lambda: load_run(args.data, angles="encoders")),
            ("load_identification_data (shared layout, no discovery)", lambda: load_identification_data(args.data))]
    print(f"{args.data}, median of {args.repeats}")
    for name, fn in rows:
        med, times = _median(fn, args.repeats)
        print(f"  {name:58s} {med * 1e3:7.1f} ms  (min {min(times) * 1e3:.1f}, max {max(times) * 1e3:.1f})")
    if args.sil:
        from derive import Model
        from hoap3 import load_robot
        from hoap3.export import template_sequence
        from hoap3.sil import run_sil, write_sil_run
        from sim.plans import posture_plan
        model, robot = Model.load(), load_robot()
        t, q, qd, qdd = posture_plan(model)
        t0 = time.perf_counter()
        sil = run_sil(t, q, qd, qdd, robot.model_params(model), robot.torque_limits(model, "peak"), robot.support, 1.4,
                      template_sequence(robot).joints[0], model=model)
        t_sil = time.perf_counter() - t0
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            write_sil_run(Path(tmp) / "sil", sil)
            t_write = time.perf_counter() - t0
            med, _ = _median(lambda: load_run(Path(tmp) / "sil", angles="encoders"), args.repeats)
        print(f"  SIL stand-up ({sil.t[-1]:.1f} s simulated) {t_sil:.2f} s; written as a run {t_write * 1e3:.0f} ms; "
              f"read back {med * 1e3:.0f} ms (median)")


if __name__ == "__main__":
    main()
