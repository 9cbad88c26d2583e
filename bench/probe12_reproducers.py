"""Probe 12's reproducers too slow for the default test run (tests/test_probe12.py holds the rest).

    .venv/bin/python bench/probe12_reproducers.py

Finding 6 (low, maybe local optima): on chain4 (4 links, COM offsets and inertias), trapezoidal, 10
intervals, lifted=False, Ipopt and riccati start from the same minimum-jerk guess but end at KLs
1.8e-4 apart (Ipopt 0.0081916 in 38 iterations, riccati 0.0080116 in 11, equal to Ipopt's own lifted
formulation to 2e-10).  The first run builds riccati's library for 4 links (about 12 s).  Exit 1 while
the two disagree by more than 1e-6.
"""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ocp.collocation import OCPConfig, StandupOCP  # noqa: E402
from ocp.problem import hoap3_problem  # noqa: E402


def main() -> int:
    s = np.linspace(0.0, 1.0, 21)
    target = 0.2 + 0.6 * (3 * s**2 - 2 * s**3)
    prob = hoap3_problem(s, target, model="chain4", duration=2.5, seat_off=0.3, u_max=np.array([8.0, 8.0, 6.0, 4.0]),
                         theta_limits=np.radians([[-60, 60], [-150, 0], [-60, 120], [-45, 45]]))
    kls = {}
    for solver, lifted in (("ipopt", False), ("riccati", False), ("ipopt", True)):
        r = StandupOCP.for_problem(prob, OCPConfig(n_intervals=10, compiled="no", solver=solver, lifted=lifted)).solve(prob)
        kls[(solver, lifted)] = r.kl
        print(f"{solver:8s} lifted={lifted!s:5s} {r.message[:40]:40s} KL {r.kl:.10f} {r.nit} iterations")
    gap = abs(kls[("ipopt", False)] - kls[("riccati", False)])
    print(f"Ipopt - riccati (same NLP, unlifted): {gap:.3g}")
    return 0 if gap < 1e-6 else 1


if __name__ == "__main__":
    sys.exit(main())
