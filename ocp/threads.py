"""Solver calls on threads: one call's outputs and stats, and many calls spread over one thread per
solver instance (CasADi and the riccati core release the GIL inside a call)."""
from __future__ import annotations

import queue
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

__all__ = ["on_threads", "BUILD_LOCK"]

#: held while an OCP or a solver is built (StandupOCP's NLP, a FatropOCP, a coarse grid's OCP, a solver
#: instance made on first use inside a solve): CasADi's Function and nlpsol construction is not
#: thread-safe (two threads building at once crashed in nlpsol), and two threads must not build one thing
#: twice.  Re-entrant: a build may build another.  Solving holds it not (the calls release the GIL).
BUILD_LOCK = threading.RLock()


def _call(solver, kw: dict):
    """One solver call: (its outputs as flat arrays, a copy of its stats, wall time [s])."""
    t0 = time.perf_counter()
    sol = solver(**kw)
    wall = time.perf_counter() - t0
    return {k: np.asarray(v).ravel() for k, v in sol.items()}, dict(solver.stats()), wall


def on_threads(call, items: list, solvers: list) -> list:
    """``call(solver, item)`` for every item, on one thread per solver (each thread calls only its own
    solver instance: CasADi releases the GIL inside a solver call); results in the items' order.  One
    solver: in this thread."""
    out = [None] * len(items)
    if len(solvers) <= 1:
        for k, item in enumerate(items):
            out[k] = call(solvers[0], item)
        return out
    jobs = queue.SimpleQueue()
    for k in range(len(items)):
        jobs.put(k)

    def work(solver):
        while True:
            try:
                k = jobs.get_nowait()
            except queue.Empty:
                return
            out[k] = call(solver, items[k])

    with ThreadPoolExecutor(max_workers=len(solvers)) as ex:
        for f in [ex.submit(work, sv) for sv in solvers]:
            f.result()
    return out
