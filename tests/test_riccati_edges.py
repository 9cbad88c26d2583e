"""The riccati core's endings and safeguards added after probe13 (docs/solvers.md, "riccati", "Since
probe13"): the barrier re-starts on a line-search failure (never on a solve that finds its steps),
the divergence test, the honest Line_Search_Failed text.  The problems are tests/test_probe13.py's."""
from __future__ import annotations

import numpy as np
import pytest

import ocp.riccati as riccati
from test_probe13 import acrobot, mpc, unbounded


def test_a_solve_that_finds_every_step_never_restarts():
    """The convex MPC QP (optimum 155.7755793..., test_probe13.mpc's docstring): solved with no
    re-start, to the optimum."""
    o, x0, lbx, ubx, lbg, ubg, p = mpc()
    r = o.solve(x0, lbx, ubx, lbg, ubg, p)
    assert r["success"], r["status"]
    assert r["stats"]["n_restarts"] == 0
    assert abs(r["f"] - 155.7755793) <= 1e-6


def test_the_acrobot_needs_a_restart_and_then_meets_its_constraints():
    """Spong's acrobot (N 60, T 5 s): the line search fails once from the cold start; after the
    re-start the solve succeeds at a point meeting the dynamics and the bounds (checked here on the
    returned g and x, not on the solver's own residuals)."""
    o, x0, lbx, ubx, lbg, ubg, p = acrobot(N=60, T=5.0)
    r = o.solve(x0, lbx, ubx, lbg, ubg, p)
    assert r["success"], r["status"]
    assert 1 <= r["stats"]["n_restarts"] <= 3
    x = np.asarray(r["x"]).ravel()
    assert np.all(x >= lbx - 1e-8) and np.all(x <= ubx + 1e-8)
    gap = np.asarray(r["g"]).ravel()[o.solver._gap_rows]
    assert np.max(np.abs(gap)) <= 1e-6


def test_an_unbounded_problem_is_diverging_with_its_own_code():
    """min sum u_k with u free and x_k+1 = x_k + u_k (x_0 = 1): unbounded below; ends with status 9."""
    o, *prob = unbounded()
    r = o.solve(*prob)
    assert r["stats"]["status_code"] == 9 and r["status"].startswith("Diverging_Iterates")
    assert np.max(np.abs(r["x"])) > 1e20


def test_the_line_search_failure_text_does_not_call_the_problem_infeasible():
    text = riccati.STATUS[2]
    assert text.startswith("Line_Search_Failed") and "no feasibility restoration" in text
    assert "may be feasible" in text
    assert riccati.STATUS[10].startswith("Numerical_Error") and riccati.STATUS[4].startswith("Invalid_Number")


@pytest.mark.parametrize("case", ["torque_limit", "path_rows"])
def test_a_failed_solve_names_the_row_furthest_from_its_bounds(case):
    """An infeasible problem is reported with the constraint that cannot be met: a failed solve's stats
    carry "worst_row", the row furthest from its bounds at the last point, checked here against the
    returned g by hand (the cart-pole whose 1 N cannot reach upright: the dynamics or the end; two path
    rows of point 5 that cannot both hold: one of them)."""
    from test_probe13 import cartpole, many_rows
    if case == "torque_limit":
        o, x0, lbx, ubx, lbg, ubg, p = cartpole(u_max=1.0)
    else:
        o, x0, lbx, ubx, lbg, ubg, p = many_rows()
        lbg, ubg = lbg.copy(), ubg.copy()
        lbg[o.gi(5, 0)] = 2.9
        lbg[o.gi(5, 4)], ubg[o.gi(5, 4)] = -3.0, -2.95
    r = o.solve(x0, lbx, ubx, lbg, ubg, p)
    assert not r["success"]
    said = r["stats"]["worst_row"]
    g = r["g"]
    exc = np.maximum(np.asarray(lbg) - g, g - np.asarray(ubg))       # gap rows: bounds 0, 0
    worst = float(np.max(exc))
    assert worst > 1e-6 and f"{worst:.3g}" in said, (said, worst)
    if case == "path_rows":
        assert said.startswith("path row ") and "of point 5" in said, said
