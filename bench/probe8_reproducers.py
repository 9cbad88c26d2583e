"""probe8's reproducers too slow or unsafe for the test suite (tests/test_probe8.py has the rest).

finding 7: OCPConfig(solver="fatrop") with a NaN in initial_guess does not return: the solve hangs
(over 60 s with max_iter=10; CasADi warns "NaN detected" and fatrop never stops).  Expected: a
ValueError naming initial_guess (StandupOCP._point checking finiteness), as for a wrong size.
Run: timeout 120 .venv/bin/python bench/probe8_reproducers.py   (prints HANG after 20 s)"""
import multiprocessing as mp
import time

import numpy as np


def _nan_start_fatrop(q):
    from humans import build_cohort
    from ocp.collocation import OCPConfig, StandupOCP
    from ocp.problem import hoap3_problem
    tg = build_cohort().target
    prob = hoap3_problem(tg.s, tg.mean)
    o = StandupOCP(OCPConfig(n_intervals=10, solver="fatrop", max_iter=10))
    o.solve(prob, verify=False)
    x0 = o.initial_guess(prob)
    x0[5] = np.nan
    try:
        r = o.solve(prob, verify=False, initial_guess=x0)
        q.put(f"returned: success {r.success}, status {r.status}")
    except ValueError as exc:
        q.put(f"refused: {exc}")


def main(limit_s: float = 20.0) -> None:
    q = mp.Queue()
    p = mp.Process(target=_nan_start_fatrop, args=(q,))
    t0 = time.perf_counter()
    p.start()
    p.join(limit_s)
    if p.is_alive():
        p.terminate()
        p.join()
        print(f"finding 7: HANG (no answer after {limit_s:.0f} s)")
    else:
        print(f"finding 7: {q.get()} after {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
