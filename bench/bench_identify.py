"""Speed of the pendulum identification on the shared HOAP-3 run (issue: HOAP-3 model from real data).

    .venv/bin/python bench/bench_identify.py [--repeats 5]

Least squares (Ipopt) cold (first call in the process: includes the symbolic derivation) and warm,
and Differential Evolution to its convergence criterion (scipy tol 1e-8, maxiter 1000), seeded.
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

from hoap3 import load_robot  # noqa: E402
from hoap3.identify import identify_de, identify_lsq, load_identification_data, rmse  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "hoap3"))
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    t0 = time.perf_counter()
    data = load_identification_data(args.data)
    cold = identify_lsq(data)
    t_cold = time.perf_counter() - t0
    warm = [identify_lsq(data).wall_time for _ in range(args.repeats)]
    de_runs = [identify_de(data, maxiter=1000, seed=s) for s in range(1, 4)]
    r = load_robot()
    ref = rmse(data, np.r_[r.length, r.mass])
    print(f"window: {data.description}")
    print(f"Table I RMSE on this window: {ref * 1e3:.2f} mm")
    print(f"least squares: RMSE {cold.rmse * 1e3:.3f} mm; cold (load + derive + solve) {t_cold:.2f} s, "
          f"warm median {statistics.median(warm):.2f} s over {len(warm)} (target <= 2 s)")
    for d in de_runs:
        print(f"DE: RMSE {d.rmse * 1e3:.3f} mm, {d.nit} generations, {d.nfev} evaluations, {d.wall_time:.1f} s")
    print(f"DE median wall time {statistics.median(d.wall_time for d in de_runs):.1f} s (target <= 60 s); "
          f"ratio DE / LSQ warm {statistics.median(d.wall_time for d in de_runs) / statistics.median(warm):.0f}x")


if __name__ == "__main__":
    main()
