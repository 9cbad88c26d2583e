"""An OCP problem sweep through the executor (:mod:`standup.executor`): each problem (plain data, its
model re-loaded on the worker by name and root) solved from the minimum-jerk guess and, optionally,
from ``starts`` starting points, on an OCP each worker builds once for the sweep's configuration.

    rows = ocp_sweep(problems, OCPConfig(), starts=8, executor=ex)     # bench/bench_ocp.py's sweep
"""
from __future__ import annotations

import pickle

__all__ = ["ocp_sweep", "solve_item"]


def _ocp(config, problem):
    from ocp.collocation import StandupOCP
    from .executor import worker_cache
    key = ("sweep-ocp", pickle.dumps((config, problem.model.name, str(problem.model.root), problem.objective,
                                      problem.constraints)))
    return worker_cache(key, lambda: StandupOCP.for_problem(problem, config))


def solve_item(config, item) -> dict:
    """``item`` = (name, problem, starts): the single-start solve (success, kl, nit, wall_s, message) and,
    with starts > 1, the multi-start's (ms_success, ms_kl, ms_wall_s); ``refused`` when the problem is
    refused as infeasible (:class:`ocp.problem.ProblemError`)."""
    from ocp.problem import ProblemError
    from .executor import worker_problem
    name, problem, starts = item
    problem = worker_problem(problem)
    o = _ocp(config, problem)
    row = {"name": name, "refused": None}
    try:
        r = o.solve(problem, verify=False)
    except ProblemError as exc:
        row["refused"] = str(exc)
        return row
    row.update({"success": bool(r.success), "kl": float(r.kl), "nit": int(r.nit), "wall_s": float(r.wall_time),
                "message": r.message})
    if starts > 1:
        m = o.solve_multistart(problem, starts=starts, verify=False)
        row.update({"ms_success": bool(m.success), "ms_kl": float(m.kl), "ms_wall_s": float(m.wall_time)})
    return row


def ocp_sweep(problems, config=None, starts: int = 1, executor=None) -> list[dict]:
    """One row per (name, problem) of ``problems`` (a dict or pairs), in order (:func:`solve_item`)."""
    from ocp.collocation import OCPConfig
    from .executor import Executor
    config = OCPConfig() if config is None else config
    pairs = list(problems.items()) if isinstance(problems, dict) else list(problems)
    items = [(name, p, int(starts)) for name, p in pairs]
    if executor is None:
        with Executor(workers=1) as ex:
            return ex.map(solve_item, items, common=config)
    return executor.map(solve_item, items, common=config)
