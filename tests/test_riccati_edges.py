"""The riccati core's endings and safeguards added after probe13 (docs/solvers.md, "riccati", "Since
probe13"): the barrier re-starts on a line-search failure (never on a solve that finds its steps),
the divergence test, the honest Line_Search_Failed text, the feasibility restoration phase.  The problems are tests/test_probe13.py's."""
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
    assert r["stats"]["n_restarts"] == 0 and r["stats"]["n_restoration"] == 0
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


# ---- the feasibility restoration phase --------------------------------------------------------------

def _unreachable_end(N=10, h=0.1, target=10.0):
    """x_k+1 = x_k + h u_k, |u| <= 1, x_0 = 0, x_N = target fixed, min sum u^2: with |u| <= 1 the end is
    at most N h = 1 from 0, so for target 10 the rows are infeasible and (by hand) the smallest l1
    violation of the gap rows is target - N h = 9: x_N - x_0 = sum_k (h u_k + gap_k)."""
    import casadi as ca
    from test_probe13 import StageOCP
    x, u = ca.SX.sym("x", 1), ca.SX.sym("u", 1)
    pk, pg = ca.SX.sym("pk", 1), ca.SX.sym("pg", 1)
    st = ca.Function("unreach_stage", [x, u, pk, pg], [u[0] ** 2, x + pg[0] * u, ca.SX(0, 1)])
    te = ca.Function("unreach_term", [x, pk, pg], [0 * x[0], ca.SX(0, 1)])
    o = StageOCP(st, te, N)
    lbx, ubx, lbg, ubg = o.bounds()
    lbx[o.xi(0)] = ubx[o.xi(0)] = 0.0
    lbx[o.xi(N)] = ubx[o.xi(N)] = target
    for k in range(N):
        lbx[o.ui(k)], ubx[o.ui(k)] = -1.0, 1.0
    return o, np.zeros(o.nw), lbx, ubx, lbg, ubg, o.params([h])


def test_an_infeasible_end_state_ends_restoration_failed_at_the_least_violation():
    """A fixed end the control bound cannot reach: the restoration phase runs, minimises the violation
    (the gap rows' l1 sum: 9 by hand) and ends Restoration_Failed within a bounded number of iterations,
    naming a dynamics row as the worst; Ipopt calls it infeasible too."""
    from test_probe13 import both
    prob = _unreachable_end()
    o = prob[0]
    r, i = both(prob)
    assert not i["success"] and i["status"] == "Infeasible_Problem_Detected", i["status"]
    st = r["stats"]
    assert r["status"].startswith("Restoration_Failed") and st["status_code"] == 11, r["status"]
    assert r["iter"] <= 200 and 1 <= st["n_restoration"] <= r["iter"], (r["iter"], st["n_restoration"])
    gap = np.asarray(r["g"])[o.solver._gap_rows]
    assert abs(np.sum(np.abs(gap)) - 9.0) <= 1e-4, np.sum(np.abs(gap))
    assert np.all(np.abs(r["x"][[o.ui(k)[0] for k in range(o.N)]]) <= 1.0)
    assert st["worst_row"].startswith("the dynamics x_"), st["worst_row"]


def test_the_restoration_failure_text_names_the_ending():
    text = riccati.STATUS[11]
    assert text.startswith("Restoration_Failed") and "locally infeasible" in text and "worst_row" in text


def test_via_points_are_solved_through_the_restoration_phase():
    """The cart-pole with x_5, x_10, x_15 fixed at the free optimum (test_probe13's via-points case): the
    line search fails after the re-starts, the restoration phase runs (several times, a few iterations
    each) and the solve ends at Ipopt's optimum of the free problem."""
    from test_probe13 import _cartpole_with_via_points
    prob, free = _cartpole_with_via_points([5, 10, 15])
    o = prob[0]
    r = o.solve(*prob[1:])
    assert r["success"], r["status"]
    assert r["stats"]["n_restoration"] >= 1 and r["stats"]["n_restarts"] == 3
    assert abs(r["f"] - free["f"]) <= 1e-6 * free["f"]
