"""probe8: a hostile probe of the OCP solve path's changes (ocp/prepared.py caches, warm starts from a
stage-wise result, malformed starts, the precheck on problems changed in place, threads).

Its findings 1-6 (a NaN initial guess or warm x not refused by name, non-numeric multipliers, a
warm_start of another type, a mass made negative in place, two threads reading each other's stats)
were strict xfails and are fixed (2026-12-15); finding 7 (fatrop hanging on a NaN initial guess) is
bench/probe8_reproducers.py.  The other cases guard behaviour found right.  Small problems (10
intervals)."""
from __future__ import annotations

import json
import threading

import numpy as np
import pytest

from ocp.cache import compiler
from ocp.problem import ProblemError

SOLVERS = ("ipopt", "riccati")
needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler: the riccati solver is compiled C")


@pytest.fixture(scope="module")
def problem(default_cohort):
    from ocp.problem import hoap3_problem
    tg = default_cohort.target
    return hoap3_problem(tg.s, tg.mean)


@pytest.fixture(scope="module")
def ocps():
    """One small OCP per solver (kept: the riccati library is built once)."""
    from ocp.collocation import OCPConfig, StandupOCP
    if compiler() is None:
        return {"ipopt": StandupOCP(OCPConfig(n_intervals=10, solver="ipopt"))}
    return {s: StandupOCP(OCPConfig(n_intervals=10, solver=s)) for s in SOLVERS}


@pytest.fixture(scope="module")
def solved(ocps, problem):
    """Each solver's result of the default problem."""
    return {s: o.solve(problem, verify=False) for s, o in ocps.items()}


def _own(problem):
    """``problem`` with its own copy of every array (so a test may change them in place)."""
    return problem.with_(**{k: np.array(getattr(problem, k)) for k in ("q_start", "q_end", "params", "u_max",
                                                                        "theta_limits")})


def _solver(request_param, ocps):
    if request_param not in ocps:
        pytest.skip("no C compiler: no riccati")
    return ocps[request_param]


# ---- 3. malformed initial guesses and warm starts ------------------------------------------------
@pytest.mark.parametrize("solver", SOLVERS)
def test_nan_initial_guess_refused_naming_the_key(ocps, problem, solver):
    o = _solver(solver, ocps)
    x0 = o.initial_guess(problem)
    x0[5] = np.nan
    with pytest.raises(ValueError, match="initial_guess"):
        o.solve(problem, verify=False, initial_guess=x0)


@pytest.mark.parametrize("solver", SOLVERS)
def test_nan_warm_x_refused_naming_the_key(ocps, solved, problem, solver):
    o = _solver(solver, ocps)
    w = solved[solver].extra["w"]
    bad = dict(w, x=np.full(np.asarray(w["x"]).size, np.nan))
    with pytest.raises(ValueError, match=r'warm_start\["x"\]'):
        o.solve(problem, verify=False, warm_start=bad)


@pytest.mark.parametrize("solver", SOLVERS)
def test_non_numeric_multipliers_refused_naming_the_key(ocps, solved, problem, solver):
    o = _solver(solver, ocps)
    w = solved[solver].extra["w"]
    bad = dict(w, lam_x=["a"] * np.asarray(w["lam_x"]).size)
    with pytest.raises(ValueError, match="lam_x"):
        o.solve(problem, verify=False, warm_start=bad)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("kind", ["array", "list", "string"])
def test_warm_start_of_another_type_refused(ocps, solved, problem, solver, kind):
    o = _solver(solver, ocps)
    x = np.asarray(solved[solver].extra["w"]["x"])
    value = {"array": x, "list": x.tolist(), "string": "yes"}[kind]
    with pytest.raises((TypeError, ValueError), match="warm_start"):
        o.solve(problem, verify=False, warm_start=value)


@pytest.mark.parametrize("solver", SOLVERS)
def test_short_warm_x_refused_naming_the_key(ocps, solved, problem, solver):
    """Guard: a warm start of another size is refused naming x, by both solvers."""
    o = _solver(solver, ocps)
    w = solved[solver].extra["w"]
    with pytest.raises(ValueError, match=r'warm_start\["x"\]'):
        o.solve(problem, verify=False, warm_start=dict(w, x=np.asarray(w["x"])[:-1]))


# ---- 2. a stage-wise point through a JSON round trip ------------------------------------------------
@needs_cc
def test_json_round_tripped_stage_point_is_used(ocps, solved, problem):
    """Guard: a riccati result's extra['w'] saved as JSON (lists) still warm-starts from its multipliers
    (a re-solve of the same problem converges at once, as from the arrays)."""
    o = ocps["riccati"]
    w = solved["riccati"].extra["w"]

    def plain(v):
        return {k: plain(x) for k, x in v.items()} if isinstance(v, dict) else \
            (np.asarray(v).tolist() if isinstance(v, np.ndarray) else v)
    back = json.loads(json.dumps(plain(w)))
    from ocp.fatrop import fatrop_for
    assert fatrop_for(o, problem, "riccati")._fits(back["stage_point"])
    r = o.solve(problem, verify=False, warm_start=back)
    assert r.success and r.nit <= 3
    assert abs(r.kl - solved["riccati"].kl) < 1e-6


@needs_cc
def test_stage_point_with_nan_multipliers_falls_back_to_primal(ocps, solved, problem):
    """Guard: a stage point whose multipliers hold a NaN is not taken (its primal point is)."""
    o = ocps["riccati"]
    w = solved["riccati"].extra["w"]
    sp = dict(w["stage_point"], lam_g=np.r_[np.nan, np.asarray(w["stage_point"]["lam_g"])[1:]])
    from ocp.fatrop import fatrop_for
    assert not fatrop_for(o, problem, "riccati")._fits(sp)
    r = o.solve(problem, verify=False, warm_start=dict(w, stage_point=sp))
    assert r.success and abs(r.kl - solved["riccati"].kl) < 1e-6


# ---- 1. caches keyed by content: arrays changed in place --------------------------------------------
@needs_cc
def test_torque_limit_lowered_in_place_is_a_new_problem(ocps, problem):
    """Guard: after a solve, the problem's u_max lowered in place (below the solution's peak on the hip,
    still above the static torques) gives a solution within the new limit, not the cached bounds'."""
    o = ocps["riccati"]
    p = _own(problem)
    r1 = o.solve(p, verify=False)
    peak = np.abs(r1.u).max(axis=0)
    hip = p.model.joint_names.index("hip")
    p.u_max[hip] = 0.9 * peak[hip]
    r2 = o.solve(p, verify=False)
    assert r2.success
    assert np.abs(r2.u[:, hip]).max() <= 0.9 * peak[hip] + 1e-6
    # what a new OCP (nothing cached) gives a new problem of these numbers (a lower optimum here:
    # the problem is not convex)
    from ocp.collocation import OCPConfig, StandupOCP
    fresh = StandupOCP(OCPConfig(n_intervals=10, solver="riccati")).solve(_own(p), verify=False)
    assert abs(r2.kl - fresh.kl) < 1e-9 and abs(r2.kl - r1.kl) > 1e-4


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("change", ["nan_range", "inverted_range", "inf_torque", "negative_torque"])
def test_limits_broken_in_place_are_refused(ocps, problem, solver, change):
    """Guard (ocp/precheck.py): a problem solved once, then its limits broken in place, is refused."""
    o = _solver(solver, ocps)
    p = _own(problem)
    o.solve(p, verify=False)
    if change == "nan_range":
        p.theta_limits[1, 0] = np.nan
    elif change == "inverted_range":
        p.theta_limits[1] = p.theta_limits[1, ::-1].copy()
    elif change == "inf_torque":
        p.u_max[0] = np.inf
    else:
        p.u_max[2] = -1.0
    with pytest.raises(ProblemError):
        o.solve(p, verify=False)


@pytest.mark.parametrize("solver", SOLVERS)
def test_negative_mass_in_place_refused(ocps, problem, solver):
    o = _solver(solver, ocps)
    p = _own(problem)
    p.params[p.model.index("m_1")] *= -1.0
    with pytest.raises(ProblemError, match="m_1"):
        o.solve(p, verify=False)


# ---- 1. threads: two solves of different problems on the same OCP at once ----------------------------
@needs_cc
def test_two_threads_same_ocp_get_their_own_stats(problem, monkeypatch):
    from ocp import riccati
    from ocp.collocation import OCPConfig, StandupOCP
    pa, pb = problem, problem.with_(duration=2.2)
    o = StandupOCP(OCPConfig(n_intervals=10, solver="riccati"))
    ra, rb = o.solve(pa, verify=False), o.solve(pb, verify=False)     # serial: their own counts
    assert ra.nit != rb.nit                                           # (18 and 17 here)
    a_done, b_done = threading.Event(), threading.Event()
    orig = riccati.RiccatiSolver.__call__

    def call(self, *a, **kw):
        # the window between a call's end and its stats read, widened: B's call runs after A's has
        # ended and before A reads its stats (as two threads' calls may interleave by themselves)
        if threading.current_thread().name == "A":
            sol = orig(self, *a, **kw)
            a_done.set()
            b_done.wait(30)
        else:
            a_done.wait(30)
            sol = orig(self, *a, **kw)
            b_done.set()
        return sol
    monkeypatch.setattr(riccati.RiccatiSolver, "__call__", call)
    out = {}
    ta = threading.Thread(name="A", target=lambda: out.__setitem__("a", o.solve(pa, verify=False)))
    tb = threading.Thread(name="B", target=lambda: out.__setitem__("b", o.solve(pb, verify=False)))
    ta.start()
    tb.start()
    ta.join(60)
    tb.join(60)
    assert abs(out["a"].kl - ra.kl) < 1e-9 and abs(out["b"].kl - rb.kl) < 1e-9
    assert (out["a"].nit, out["b"].nit) == (ra.nit, rb.nit)


@pytest.mark.parametrize("solver", SOLVERS)
def test_a_result_changed_in_place_does_not_change_the_next_warm_start(ocps, problem, solver):
    """The OCP keeps a warm start point of its own: a caller who edits a result's extra["w"] (its x,
    or riccati's stage point) after the solve does not move the next ``warm_start=True``."""
    o = _solver(solver, ocps)
    res = o.solve(problem, verify=False)
    new = problem.with_(target=np.clip(problem.target * 1.03, 1e-3, 1))
    ref = o.solve(new, warm_start=True, verify=False)
    res = o.solve(problem, verify=False)
    w = res.extra["w"]
    w["x"][:] = 0.0
    for v in w.get("stage_point", {}).values():
        if isinstance(v, np.ndarray):
            v[:] = 0.0
    again = o.solve(new, warm_start=True, verify=False)
    assert again.success and (again.nit, again.kl) == (ref.nit, ref.kl)


@pytest.mark.parametrize("solver", SOLVERS)
def test_a_guess_of_another_shape_is_named_by_its_shape(ocps, problem, solver):
    o = _solver(solver, ocps)
    x0 = o.initial_guess(problem)
    with pytest.raises(ValueError, match=r"initial_guess has shape \(1, \d+\); this OCP takes a vector of \d+"):
        o.solve(problem, verify=False, initial_guess=x0[None, :])
