"""The project's own Riccati interior-point solver (ocp/riccati.py, ocp/c/riccati_ip.c).

References are independent of the code under test: a dense KKT solve in numpy (equality QP),
Ipopt on the same NLP (flat SX), and the default OCP solved by Ipopt (StandupOCP)."""
from __future__ import annotations

import shutil
import threading

import casadi as ca
import numpy as np
import pytest

from ocp import riccati
from ocp.cache import compiler

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler: the riccati solver is compiled C")


# ---- small stage-wise problems -------------------------------------------------------------------
def _double_integrator(weight_u=0.01, nonlinear=False):
    """stage(x, u, pk, pg) -> (f, F, g), terminal(x, pk, pg) -> (f, g); x = (position, velocity),
    u = force; pk = (position target at the stage,), pg = (step h, end target)."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    pk, pg = ca.SX.sym("pk", 1), ca.SX.sym("pg", 2)
    h = pg[0]
    acc = u[0] - ca.sin(x[0]) if nonlinear else u[0]
    F = ca.vertcat(x[0] + h * x[1] + h ** 2 / 2 * acc, x[1] + h * acc)
    f = (x[0] - pk[0]) ** 2 + 0.1 * x[1] ** 2 + weight_u * u[0] ** 2
    stage = ca.Function("stage", [x, u, pk, pg], [f, F, ca.vertcat(u[0] + 0.5 * x[1])])
    terminal = ca.Function("terminal", [x, pk, pg], [10 * (x[0] - pg[1]) ** 2, ca.vertcat(x[1])])
    return stage, terminal


def _split(N, npk=1, npg=2):
    """p = (PK column-major (npk x N+1), pg) -> (PK, pg)."""
    p = ca.SX.sym("p", npk * (N + 1) + npg)
    return ca.Function("split", [p], [ca.reshape(p[:npk * (N + 1)], npk, N + 1), p[npk * (N + 1):]])


def _flat_nlp(stage, terminal, N, nx, nu, ng, np_):
    """The same NLP in fatrop's layout as one SX NLP (the reference for Ipopt)."""
    w, p = ca.SX.sym("w", N * (nx + nu) + nx), ca.SX.sym("p", np_)
    PK, pg = _split(N)(p)
    f, g = 0, []
    nz = nx + nu
    for k in range(N):
        x, u = w[k * nz:k * nz + nx], w[k * nz + nx:(k + 1) * nz]
        fk, Fk, gk = stage(x, u, PK[:, k], pg)
        f += fk
        g += [w[(k + 1) * nz:(k + 1) * nz + nx] - Fk, gk]
    fN, gN = terminal(w[N * nz:], PK[:, N], pg)
    return {"x": w, "p": p, "f": f + fN, "g": ca.vertcat(*g, gN)}


@pytest.fixture(scope="module")
def di_lib(tmp_path_factory):
    stage, terminal = _double_integrator()
    lib, note = riccati.compiled_library(stage, terminal, tmp_path_factory.mktemp("ric"))
    assert lib is not None, note
    return stage, terminal, lib


def _bounds_di(N, fixed_end=True, box=True, u_max=2.0):
    nz, nw = 3, N * 3 + 2
    lbx, ubx = np.full(nw, -np.inf), np.full(nw, np.inf)
    if box:
        lbx[0:nw:3], ubx[0:nw:3] = -0.2, 1.05               # position limits at every point
    lbx[0:2] = ubx[0:2] = 0.0                               # x_0 at rest at 0
    if fixed_end:
        lbx[N * nz:] = ubx[N * nz:] = (1.0, 0.0)            # x_N at rest at 1
    nr = N * 3 + 1
    lbg, ubg = np.zeros(nr), np.zeros(nr)
    rows = np.r_[[k * 3 + 2 for k in range(N)], N * 3]
    lbg[rows], ubg[rows] = -u_max, u_max
    return lbx, ubx, lbg, ubg


def _params(N, T=2.0):
    s = np.linspace(0, 1, N + 1)
    return np.r_[s ** 2, T / N, 1.0]


def test_equality_qp_equals_a_dense_kkt_solve(di_lib):
    """No inequalities: the NLP is an equality-constrained QP.  The solver's point equals the
    dense KKT solution (numpy) with x_0, x_N, a middle state and a control fixed (the recursion's
    fixed x_0 and controls, the Schur rows of later states)."""
    stage, terminal, lib = di_lib
    N = 12
    nz, nw = 3, N * 3 + 2
    lbx, ubx, lbg, ubg = _bounds_di(N, box=False, u_max=np.inf)
    lbg[lbg == 0] = 0.0
    free = np.r_[[k * 3 + 2 for k in range(N)], N * 3]
    lbg[free], ubg[free] = -np.inf, np.inf
    lbx[6 * nz] = ubx[6 * nz] = 0.4                          # x_6's position fixed (a Schur row)
    lbx[3 * nz + 2] = ubx[3 * nz + 2] = 0.25                 # u_3 fixed (held in the recursion)
    pv = _params(N)
    sol = riccati.RiccatiSolver(lib, N, 2, 1, 1, _split(N), gap_pattern=riccati.gap_pattern(stage))(
        x0=np.zeros(nw), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=pv)
    # the reference: min 1/2 w'Hw + c'w s.t. gaps = 0, fixed = value (all linear/quadratic: exact)
    nlp = _flat_nlp(stage, terminal, N, 2, 1, 1, pv.size)
    w = nlp["x"]
    H = np.array(ca.Function("H", [w, nlp["p"]], [ca.hessian(nlp["f"], w)[0]])(np.zeros(nw), pv))
    c = np.array(ca.Function("c", [w, nlp["p"]], [ca.gradient(nlp["f"], w)])(np.zeros(nw), pv)).ravel()
    gap_rows = np.concatenate([k * 3 + np.arange(2) for k in range(N)])
    G = ca.Function("G", [w, nlp["p"]], [nlp["g"][gap_rows.tolist()], ca.jacobian(nlp["g"][gap_rows.tolist()], w)])
    g0, J = (np.array(v) for v in G(np.zeros(nw), pv))
    fixed = np.flatnonzero(lbx == ubx)
    E = np.eye(nw)[fixed]
    A = np.vstack([J, E])
    b = np.r_[-g0.ravel(), lbx[fixed]]
    K = np.block([[H, A.T], [A, np.zeros((A.shape[0], A.shape[0]))]])
    ref = np.linalg.solve(K, np.r_[-c, b])[:nw]
    assert sol["x"][fixed] == pytest.approx(lbx[fixed], abs=0)
    assert np.max(np.abs(sol["x"] - ref)) < 1e-9


def _ipopt(nlp, x0, lbx, ubx, lbg, ubg, pv):
    s = ca.nlpsol("ref", "ipopt", nlp, {"print_time": False, "ipopt.print_level": 0, "ipopt.tol": 1e-10})
    out = s(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=pv)
    assert s.stats()["success"]
    return np.array(out["x"]).ravel(), float(out["f"])


def test_inequalities_equal_ipopt_on_the_same_nlp(di_lib):
    """Position limits, force limits on a path row and the fixed ends: the solver's optimum is
    Ipopt's on the same NLP (a convex problem: one optimum), with the active limits active."""
    stage, terminal, lib = di_lib
    N = 20
    lbx, ubx, lbg, ubg = _bounds_di(N, u_max=0.9)
    pv = _params(N, T=2.5)
    nw = N * 3 + 2
    solver = riccati.RiccatiSolver(lib, N, 2, 1, 1, _split(N), {"tol": 1e-10}, gap_pattern=riccati.gap_pattern(stage))
    sol = solver(x0=np.zeros(nw), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=pv)
    st = solver.stats()
    assert st["success"], st["return_status"]
    ref_x, ref_f = _ipopt(_flat_nlp(stage, terminal, N, 2, 1, 1, pv.size), np.zeros(nw), lbx, ubx, lbg, ubg, pv)
    assert float(sol["f"][0]) == pytest.approx(ref_f, rel=1e-8, abs=1e-10)
    assert np.max(np.abs(sol["x"] - ref_x)) < 1e-5
    path = sol["g"][np.r_[[k * 3 + 2 for k in range(N)]]]
    assert np.max(np.abs(path)) == pytest.approx(0.9, abs=1e-6)          # the force limit is active
    assert np.all(np.abs(sol["g"][np.concatenate([k * 3 + np.arange(2) for k in range(N)])]) < 1e-8)   # gaps closed


def test_the_returned_f_and_g_are_the_returned_points(di_lib):
    """A position limit the target presses against: the last iterate lies past it by up to the bound
    relaxation (1e-8) and is clipped into the caller's bounds; the f and g returned are re-evaluated
    there (before: the unclipped point's, 1e-8 off), to rounding of CasADi's own evaluation."""
    stage, terminal, lib = di_lib
    N = 20
    lbx, ubx, lbg, ubg = _bounds_di(N, u_max=5.0)
    ubx[0:N * 3:3] = 0.5                                    # the target s^2 -> 1 presses against 0.5
    lbx[N * 3] = ubx[N * 3] = 0.5                           # x_N at rest at 0.5
    pv = _params(N, T=4.0)
    solver = riccati.RiccatiSolver(lib, N, 2, 1, 1, _split(N), {"tol": 1e-10}, gap_pattern=riccati.gap_pattern(stage))
    sol = solver(x0=np.zeros(N * 3 + 2), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=pv)
    assert solver.stats()["success"]
    free_at_bound = (sol["x"] == ubx) & (lbx < ubx)
    assert free_at_bound.any()                              # the clipping ran
    nlp = _flat_nlp(stage, terminal, N, 2, 1, 1, pv.size)
    f_at, g_at = (np.asarray(v).ravel() for v in ca.Function("fg", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]])(sol["x"], pv))
    assert np.all(sol["x"] >= lbx) and np.all(sol["x"] <= ubx)
    assert abs(float(sol["f"][0]) - f_at[0]) <= 1e-13 * max(1.0, abs(f_at[0]))
    np.testing.assert_allclose(sol["g"], g_at, rtol=0, atol=1e-13)


def test_a_point_rounding_holds_short_of_a_tight_tol_is_acceptable(di_lib):
    """Degenerate: the position pressed against its limit up to the fixed end (which sits on it, at
    rest).  At tol 1e-10 the dual infeasibility stalls at ~3e-8 (rounding) and no step is acceptable:
    the answer is Solved_To_Acceptable_Level (success, Ipopt's optimum), not Line_Search_Failed."""
    stage, terminal, lib = di_lib
    N = 20
    lbx, ubx, lbg, ubg = _bounds_di(N, u_max=5.0)
    ubx[0:N * 3:3] = 0.3
    lbx[N * 3] = ubx[N * 3] = 0.3
    pv = _params(N, T=2.5)
    solver = riccati.RiccatiSolver(lib, N, 2, 1, 1, _split(N), {"tol": 1e-10}, gap_pattern=riccati.gap_pattern(stage))
    sol = solver(x0=np.zeros(N * 3 + 2), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=pv)
    st = solver.stats()
    assert st["return_status"].startswith("Solved_To_Acceptable_Level") and st["success"], st["return_status"]
    assert st["inf_du"] <= 1e-6 and st["inf_pr"] <= 1e-8
    _, ref_f = _ipopt(_flat_nlp(stage, terminal, N, 2, 1, 1, pv.size), np.zeros(N * 3 + 2), lbx, ubx, lbg, ubg, pv)
    assert float(sol["f"][0]) == pytest.approx(ref_f, rel=1e-7)


def test_nonlinear_dynamics_equal_ipopt(tmp_path):
    """A pendulum-like F (sin in the dynamics: the Hessian has the gap multipliers' term)."""
    stage, terminal = _double_integrator(nonlinear=True)
    lib, note = riccati.compiled_library(stage, terminal, tmp_path)
    assert lib is not None, note
    N = 25
    lbx, ubx, lbg, ubg = _bounds_di(N, u_max=1.5)
    pv = _params(N, T=3.0)
    nw = N * 3 + 2
    solver = riccati.RiccatiSolver(lib, N, 2, 1, 1, _split(N), {"tol": 1e-10}, gap_pattern=riccati.gap_pattern(stage))
    sol = solver(x0=np.zeros(nw), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=pv)
    assert solver.stats()["success"], solver.stats()["return_status"]
    ref_x, ref_f = _ipopt(_flat_nlp(stage, terminal, N, 2, 1, 1, pv.size), np.zeros(nw), lbx, ubx, lbg, ubg, pv)
    assert float(sol["f"][0]) == pytest.approx(ref_f, rel=1e-7)
    assert np.max(np.abs(sol["x"] - ref_x)) < 1e-4


def test_negative_curvature_is_regularised(tmp_path):
    """A concave objective in the position (bounded by its limits): the recursion's factorisation
    is not positive definite, the inertia correction adds delta_w and the solve still converges to a
    KKT point on the limits."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    pk, pg = ca.SX.sym("pk", 1), ca.SX.sym("pg", 2)
    h = pg[0]
    F = ca.vertcat(x[0] + h * x[1], x[1] + h * u[0])
    stage = ca.Function("stage", [x, u, pk, pg], [-10 * (x[0] - 0.3) ** 2 + 0.1 * u[0] ** 2, F, ca.vertcat(u[0])])
    terminal = ca.Function("terminal", [x, pk, pg], [0 * x[0], ca.vertcat(x[1])])
    lib, note = riccati.compiled_library(stage, terminal, tmp_path)
    assert lib is not None, note
    N = 15
    lbx, ubx, lbg, ubg = _bounds_di(N, fixed_end=False, u_max=5.0)
    solver = riccati.RiccatiSolver(lib, N, 2, 1, 1, _split(N))
    solver(x0=np.full(N * 3 + 2, 0.1), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=_params(N))
    st = solver.stats()
    assert st["success"], st["return_status"]
    assert st["n_regularised"] >= 1
    assert st["inf_du"] < 1e-6 and st["inf_pr"] < 1e-8


def test_bad_input_is_named_not_crashed(di_lib):
    stage, terminal, lib = di_lib
    N = 8
    solver = riccati.RiccatiSolver(lib, N, 2, 1, 1, _split(N))
    lbx, ubx, lbg, ubg = _bounds_di(N)
    pv, nw = _params(N), N * 3 + 2
    bad = lbx.copy()
    bad[3 * 3 + 1] = np.nan
    with pytest.raises(ValueError, match=r"variable 10 \(x_3\[1\]\)"):
        solver(x0=np.zeros(nw), lbx=bad, ubx=ubx, lbg=lbg, ubg=ubg, p=pv)
    lo = lbx.copy()
    lo[5 * 3 + 2] = 3.0                                      # u_5: lower bound above its upper one
    ub = ubx.copy()
    ub[5 * 3 + 2] = 1.0
    with pytest.raises(ValueError, match=r"u_5\[0\]"):
        solver(x0=np.zeros(nw), lbx=lo, ubx=ub, lbg=lbg, ubg=ubg, p=pv)
    eq_l, eq_u = lbg.copy(), ubg.copy()
    eq_l[2] = eq_u[2] = 0.5
    with pytest.raises(ValueError, match="path row 0 of point 0.*equality"):
        solver(x0=np.zeros(nw), lbx=lbx, ubx=ubx, lbg=eq_l, ubg=eq_u, p=pv)
    with pytest.raises(ValueError, match="x0 has 3 numbers"):
        solver(x0=np.zeros(3), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=pv)
    # a NaN in a parameter: the evaluations give NaN; a status, no crash, no success
    p_nan = pv.copy()
    p_nan[3] = np.nan
    solver(x0=np.zeros(nw), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=p_nan)
    assert not solver.stats()["success"]
    assert solver.stats()["return_status"].startswith("Invalid_Number_Detected")


def test_an_unreachable_fixed_state_is_reported(di_lib):
    """x_N's velocity fixed at 0.5 and u_N-1 fixed and x_N-1 fixed at rest: the last gap row of the
    velocity touches only fixed variables and cannot be met (a row implied by the dynamics)."""
    stage, terminal, lib = di_lib
    N = 6
    lbx, ubx, lbg, ubg = _bounds_di(N, box=False)
    nz = 3
    lbx[N * nz + 1] = ubx[N * nz + 1] = 0.5                  # x_N velocity
    lbx[(N - 1) * nz:(N - 1) * nz + 3] = ubx[(N - 1) * nz:(N - 1) * nz + 3] = (1.0, 0.0, 0.0)   # x_N-1 at rest, u_N-1 = 0
    solver = riccati.RiccatiSolver(lib, N, 2, 1, 1, _split(N), gap_pattern=riccati.gap_pattern(stage))
    solver(x0=np.zeros(N * 3 + 2), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=_params(N))
    st = solver.stats()
    assert not st["success"]
    assert st["return_status"].startswith("Fixed_Variable_Unreachable")


def test_threads_give_the_serial_results(di_lib):
    """Two solver instances in two threads (the GIL released in the C call) return bit for bit
    what they return one after the other."""
    stage, terminal, lib = di_lib
    N = 30
    lbx, ubx, lbg, ubg = _bounds_di(N, u_max=1.2)
    nw = N * 3 + 2
    solvers = [riccati.RiccatiSolver(lib, N, 2, 1, 1, _split(N)) for _ in range(2)]
    params = [_params(N, T=2.0), _params(N, T=3.0)]
    serial = [s(x0=np.zeros(nw), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=p)["x"] for s, p in zip(solvers, params)]
    out = [None, None]

    def run(i):
        for _ in range(5):
            out[i] = solvers[i](x0=np.zeros(nw), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=params[i])["x"]

    th = [threading.Thread(target=run, args=(i,)) for i in range(2)]
    for t in th:
        t.start()
    for t in th:
        t.join()
    for a, b in zip(serial, out):
        assert np.array_equal(a, b)


def test_batch_of_starts_equals_single_solves(di_lib):
    """solve_batch (all starts in one C call on pthreads) returns, per start, what a single call
    returns: the same point bit for bit, for 1, 2 and 3 threads and more threads than starts."""
    stage, terminal, lib = di_lib
    N = 20
    lbx, ubx, lbg, ubg = _bounds_di(N, u_max=1.1)
    nw = N * 3 + 2
    solver = riccati.RiccatiSolver(lib, N, 2, 1, 1, _split(N), gap_pattern=riccati.gap_pattern(stage))
    rng = np.random.default_rng(3)
    x0s = [np.zeros(nw)] + [rng.uniform(-0.3, 0.3, nw) for _ in range(4)]
    pv = _params(N, T=2.2)
    single = [(solver(x0=x, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=pv), solver.stats()) for x in x0s]
    for threads in (1, 2, 3, 8):
        batch = solver.solve_batch(x0s, lbx, ubx, lbg, ubg, pv, threads=threads)
        assert len(batch) == len(x0s)
        for (a, sa), (b, sb) in zip(single, batch):
            assert np.array_equal(a["x"], b["x"]) and np.array_equal(a["lam_g"], b["lam_g"])
            assert sa["iter_count"] == sb["iter_count"] and sb["success"]
    assert solver.solve_batch([], lbx, ubx, lbg, ubg, pv) == []
    with pytest.raises(ValueError, match="threads"):
        solver.solve_batch(x0s, lbx, ubx, lbg, ubg, pv, threads=-1)


def test_the_cache_key_follows_the_core_source(di_lib, tmp_path, monkeypatch):
    stage, terminal, _ = di_lib
    monkeypatch.setenv("STANDUP_CACHE_DIR", str(tmp_path))     # a folder of its own (the variable wins)
    lib, note = riccati.compiled_library(stage, terminal, tmp_path)
    assert note == "built"
    assert riccati.compiled_library(stage, terminal, tmp_path, build=False)[1] == "hit"
    core = tmp_path / "riccati_ip.c"
    shutil.copy(riccati.CORE[1], core)
    core.write_text(core.read_text() + "\n/* changed */\n")
    monkeypatch.setattr(riccati, "CORE", (riccati.CORE[0], core))
    assert riccati.compiled_library(stage, terminal, tmp_path, build=False) == (None, "not cached")


# ---- the default OCP ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def default_problem(default_cohort):
    from ocp.problem import hoap3_problem
    tg = default_cohort.target
    return hoap3_problem(tg.s, tg.mean)


@pytest.fixture(scope="module")
def ocps():
    from ocp.collocation import OCPConfig, StandupOCP
    return StandupOCP(OCPConfig()), StandupOCP(OCPConfig(solver="riccati"))


def test_default_ocp_equals_ipopt(ocps, default_problem):
    ipopt, ric = ocps
    a = ipopt.solve(default_problem, verify=False)
    b = ric.solve(default_problem)
    assert b.extra["solver"] == "riccati" and a.extra.get("solver", "ipopt") == "ipopt"
    assert a.success and b.success
    assert abs(b.kl - a.kl) < 1e-6
    assert not b.extra.get("violations")


def test_warm_re_solve_takes_the_multipliers(ocps, default_problem):
    _, ric = ocps
    ric.solve(default_problem, verify=False)
    new = default_problem.with_(target=np.clip(default_problem.target * 1.03, 1e-3, 1))
    warm = ric.solve(new, warm_start=True, verify=False)
    from ocp.fatrop import fatrop_for
    fo = fatrop_for(ric, new, "riccati")
    cold = fo.solve(new)
    assert warm.success
    assert abs(warm.kl - cold["kl"]) < 1e-6
    warm_it = fo._warm_solver.stats()["iter_count"]
    assert warm_it <= cold["iterations"] // 2, (warm_it, cold["iterations"])


def test_a_results_dict_warm_starts_from_its_multipliers(ocps, default_problem):
    """``warm_start=result.extra["w"]``: a riccati result's dict carries its stage-wise primal-dual point,
    so riccati re-solves from it as from its own last solution (the warm options, the multipliers);
    Ipopt reads the OCP's point in it; an Ipopt result's dict gives riccati its primal point only."""
    ipopt, ric = ocps
    first = ric.solve(default_problem, verify=False)
    assert first.extra["w"]["stage_point"]["backend"] == "riccati"
    new = default_problem.with_(target=np.clip(default_problem.target * 1.05, 1e-3, 1))
    cold = ric.solve(new, verify=False)
    warm = ric.solve(new, warm_start=first.extra["w"], verify=False)
    assert warm.success and abs(warm.kl - cold.kl) < 1e-6
    assert warm.nit <= cold.nit // 2, (warm.nit, cold.nit)
    by_ipopt = ipopt.solve(new, warm_start=first.extra["w"], verify=False)
    assert by_ipopt.success and abs(by_ipopt.kl - cold.kl) < 1e-6
    from_ipopt = ric.solve(new, warm_start=ipopt.solve(default_problem, verify=False).extra["w"], verify=False)
    assert from_ipopt.success and abs(from_ipopt.kl - cold.kl) < 1e-6
    # a stage point of another layout (a tampered or foreign dict) is not taken: the primal point is
    bad = dict(first.extra["w"], stage_point=dict(first.extra["w"]["stage_point"], lam_g=np.zeros(3)))
    assert ric.solve(new, warm_start=bad, verify=False).success


def test_results_count_evaluations_and_multistart_entries_match_ipopts(ocps, default_problem):
    ipopt, ric = ocps
    r = ric.solve(default_problem, verify=False)
    assert r.nfev > r.nit > 0                      # full evaluations and line-search trials
    a = ipopt.solve_multistart(default_problem, 3, verify=False).extra["multistart"]
    b = ric.solve_multistart(default_problem, 3, verify=False).extra["multistart"]
    assert [sorted(e) for e in a] == [sorted(e) for e in b]
    assert [e["bump_deg"] for e in a] == [e["bump_deg"] for e in b]
    assert b[0]["bump_deg"] == [0.0] * default_problem.model.n


def test_multistart_threads_equal_serial(ocps, default_problem):
    _, ric = ocps
    one = ric.solve_multistart(default_problem, 4, workers=1, verify=False)
    two = ric.solve_multistart(default_problem, 4, workers=2, verify=False)
    assert [m["kl"] for m in one.extra["multistart"]] == [m["kl"] for m in two.extra["multistart"]]
    assert one.kl == two.kl


def test_structures_it_does_not_take_are_named(default_problem):
    from ocp.collocation import OCPConfig, StandupOCP
    from ocp.problem import ProblemError
    with pytest.raises(ProblemError, match="solver 'riccati' takes the default structure only.*chair"):
        StandupOCP(OCPConfig(solver="riccati", chair=True)).solve(default_problem, verify=False)
    auto = StandupOCP(OCPConfig(solver="auto", chair=True)).solve(default_problem, verify=False)
    assert auto.extra.get("solver", "ipopt") == "ipopt"


def test_trapezoidal_multipliers_make_standupocps_lagrangian_stationary(ocps, default_problem):
    """to_ocp_point's multipliers (gap rows recombined; theta''_k+1's bound multiplier = u_k's + x_k+1's)
    make StandupOCP's Lagrangian stationary in every variable but the fixed duration."""
    import casadi as ca
    from ocp.fatrop import fatrop_for
    ipopt, ric = ocps
    fo = fatrop_for(ric, default_problem, "riccati")
    out = fo.solve(default_problem)
    sol = fo.to_ocp_point(default_problem, out)
    nlp = ric._nlp
    lg = ca.SX.sym("lg", nlp["g"].shape[0])
    grad = ca.Function("gL", [nlp["x"], nlp["p"], lg], [ca.gradient(nlp["f"] + ca.dot(lg, nlp["g"]), nlp["x"])])
    r = np.asarray(grad(sol["x"], ric.parameters(default_problem), sol["lam_g"])).ravel() + sol["lam_x"]
    assert np.max(np.abs(sol["lam_x"])) > 1e-4 and np.max(np.abs(sol["lam_g"])) > 1e-3
    assert np.max(np.abs(r[:-1])) < 1e-7


# ---- mesh sequencing (OCPConfig.coarse_intervals; docs/solvers.md, "Mesh sequencing") --------------
@pytest.fixture(scope="module")
def sequenced():
    from ocp.collocation import OCPConfig, StandupOCP
    return StandupOCP(OCPConfig(solver="riccati", coarse_intervals=25))


def test_sequenced_cold_solve_reaches_the_plain_optimum(ocps, sequenced, default_problem):
    """The default problem by mesh sequencing (25 -> 100 intervals): Ipopt's optimum (KL within 1e-6),
    no violation; the record says what ran; both grids' iterations are counted, the fine grid's
    (from the refined point) fewer than half the plain cold solve's."""
    ipopt, ric = ocps
    a = ipopt.solve(default_problem, verify=False)
    plain = ric.solve(default_problem, verify=False)
    b = sequenced.solve(default_problem)
    seq = b.extra["sequence"]
    assert b.success and seq["success"] and seq["intervals"] == 25 and "fallback" not in seq
    assert abs(b.kl - a.kl) < 1e-6 and abs(b.kl - plain.kl) < 1e-6
    assert not b.extra.get("violations")
    fine = b.nit - seq["iterations"]
    assert seq["iterations"] >= 5 and 1 <= fine <= plain.nit // 2, (seq, b.nit, plain.nit)
    assert b.nfev > seq["nfev"] > 0
    assert "sequence" not in plain.extra


def test_sequencing_follows_the_initial_guess(ocps, sequenced, default_problem):
    """A given guess starts the coarse grid (restricted to it): from a bumped guess the sequenced solve
    ends where the plain solve from that guess ends, and the guess reaches the coarse grid (another
    guess, another coarse solve)."""
    _, ric = ocps
    g = sequenced.initial_guess(default_problem, np.radians([10.0, -5.0, 8.0]))
    plain = ric.solve(default_problem, verify=False, initial_guess=g)
    b = sequenced.solve(default_problem, verify=False, initial_guess=g)
    c = sequenced.solve(default_problem, verify=False)
    assert b.success and plain.success and abs(b.kl - plain.kl) < 1e-6
    assert b.extra["sequence"]["iterations"] != c.extra["sequence"]["iterations"] or b.nfev != c.nfev


@pytest.mark.parametrize("nc", [2, 3])
def test_a_coarse_grid_that_fails_falls_back_to_the_plain_cold_solve(ocps, default_problem, nc):
    """2 or 3 intervals cannot take the fixed end states (x_N's accelerations tie the last control, the
    rest is too short): the coarse solve fails, the plain cold solve runs and its answer is returned,
    the record names why; the iterations count both."""
    from ocp.collocation import OCPConfig, StandupOCP
    _, ric = ocps
    plain = ric.solve(default_problem, verify=False)
    r = StandupOCP(OCPConfig(solver="riccati", coarse_intervals=nc)).solve(default_problem, verify=False)
    seq = r.extra["sequence"]
    assert r.success and not seq["success"] and seq["fallback"].startswith("the coarse grid's solve: ")
    assert r.kl == plain.kl and r.nit == plain.nit + seq["iterations"]


def test_refine_interpolates_states_and_scales_multipliers(sequenced, default_problem):
    """_refine of a coarse point whose every entry is a line in s (its own slope and offset): the fine
    point is each line at its fine place (node rows at the nodes, the gap rows and the controls'
    bound multipliers at the intervals' midpoints, held at the first and last coarse midpoint beyond
    them), the multipliers of the rows a point's weight scales (the bounds, the path rows, the
    acceleration rows u_k = theta''_k+1) times nc / N, the theta and theta' gap rows' not."""
    from ocp.fatrop import fatrop_for
    fo = fatrop_for(sequenced, default_problem, "riccati")
    n, N, nc = 3, 100, 25
    nx, nu, ng = 3 * n, n, n + 2
    rng = np.random.default_rng(1)
    sc, sf = np.linspace(0, 1, nc + 1), np.linspace(0, 1, N + 1)
    mc, mf = (sc[:-1] + sc[1:]) / 2, (sf[:-1] + sf[1:]) / 2
    mf = np.clip(mf, mc[0], mc[-1])

    def lines(rows):
        a, b = rng.normal(size=rows), rng.normal(size=rows)
        return lambda s: a[:, None] + b[:, None] * s[None, :]

    X, LX, LU, G, Y = lines(nx), lines(nx), lines(nu), lines(nx), lines(ng)

    def pack(nodes, mids, k):                 # the stage-wise layouts at k intervals
        xs, lx, lu, gap, y = X(nodes), LX(nodes), LU(mids), G(mids), Y(nodes)
        z = np.r_[np.vstack([xs[:, :k], xs[2 * n:, 1:]]).reshape(-1, order="F"), xs[:, k]]
        lam_x = np.r_[np.vstack([lx[:, :k], lu]).reshape(-1, order="F"), lx[:, k]]
        lam_g = np.r_[np.vstack([gap, y[:, :k]]).reshape(-1, order="F"), y[:, k]]
        return z, lam_x, lam_g

    zc, lxc, lgc = pack(sc, mc, nc)
    ze, lxe, lge = pack(sf, mf, N)
    r = nc / N
    z, lam_x, lam_g = fo._refine({"x": zc, "lam_x": lxc, "lam_g": lgc}, nc)
    np.testing.assert_allclose(z, ze, atol=1e-12)
    np.testing.assert_allclose(lam_x, lxe * r, atol=1e-12)
    blocks = lge[:N * (nx + ng)].reshape(nx + ng, N, order="F").copy()
    blocks[2 * n:] *= r                              # the acceleration rows and the path rows
    np.testing.assert_allclose(lam_g, np.r_[blocks.reshape(-1, order="F"), lge[N * (nx + ng):] * r], atol=1e-12)


def test_coarse_intervals_is_checked():
    from ocp.collocation import OCPConfig
    for bad in (1, 100, 150, -1, True, 2.5, None):
        with pytest.raises(ValueError, match="coarse_intervals"):
            OCPConfig(solver="riccati", coarse_intervals=bad)
    for solver, transcription in (("ipopt", "trapezoidal"), ("fatrop", "trapezoidal"), ("riccati", "hermite_simpson"),
                                  ("auto", "hermite_simpson")):
        with pytest.raises(ValueError, match="coarse_intervals = 25: mesh sequencing is riccati's, on the trapezoidal"):
            OCPConfig(solver=solver, transcription=transcription, coarse_intervals=25)
    assert OCPConfig(solver="riccati", coarse_intervals=99).coarse_intervals == 99
    assert OCPConfig(solver="auto", coarse_intervals=2).coarse_intervals == 2


@pytest.mark.parametrize("tol", [1e-2, 1e-3])
def test_a_loose_tolerance_converges(default_problem, tol):
    """The barrier parameter's floor is min(tol, 1e-4) / 10: with tol / 10 it stayed above the
    convergence test's absolute bound on the complementarity (1e-4) for tol >= 1e-3, and every such
    solve iterated at the floor until the line search failed.  Ipopt converges there too."""
    from ocp.collocation import OCPConfig, StandupOCP
    from ocp.fatrop import fatrop_for
    o = StandupOCP(OCPConfig(solver="riccati", tol=tol))
    r = o.solve(default_problem, verify=False)
    st = fatrop_for(o, default_problem, "riccati").solver.stats()
    assert r.success and st["return_status"] == "Solve_Succeeded", st["return_status"]
    assert st["complementarity"] <= 1e-4 and st["inf_pr"] <= 1e-4 and st["mu"] <= 1e-5
    assert r.nit <= 30
    ipopt = StandupOCP(OCPConfig(tol=tol)).solve(default_problem, verify=False)
    assert ipopt.success and abs(r.kl - ipopt.kl) < 5e-3


def test_sequenced_multistart_equals_its_single_solves(default_problem):
    """solve_multistart with coarse_intervals: every start sequenced (coarse and refined solves batched on
    threads), each start's KL and iterations those of a single sequenced solve from its guess; the
    record per start and on the best."""
    from ocp.collocation import OCPConfig, StandupOCP
    o = StandupOCP(OCPConfig(solver="riccati", coarse_intervals=25))
    ms = o.solve_multistart(default_problem, starts=3, workers=2, verify=False)
    assert ms.success and ms.extra["sequence"]["intervals"] == 25
    bumps = o.start_bumps(3, 20.0, 0)
    for entry, b in zip(ms.extra["multistart"], bumps):
        single = o.solve(default_problem, verify=False, initial_guess=None if b is None else o.initial_guess(default_problem, b))
        assert "sequence" in entry and entry["iterations"] == single.nit and abs(entry["kl"] - single.kl) < 1e-12
