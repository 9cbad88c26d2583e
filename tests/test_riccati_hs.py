"""The Hermite-Simpson transcription through the riccati backend (ocp/stagewise_hs.py, ocp/fatrop.py)
against StandupOCP's own separated Hermite-Simpson NLP and Ipopt's optimum of it.

Expected values come from the other path: StandupOCP's rows and objective at the same point (its
midpoints are variables, the stage-wise form's are functions of the stage), the recombination of its
rows derived by hand, Ipopt's optimum of StandupOCP, and StandupOCP's Lagrangian at the mapped
multipliers."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from humans import build_cohort
from ocp.cache import compiler
from ocp.collocation import OCPConfig, StandupOCP
from ocp.fatrop import FatropOCP, fatrop_for, stage_functions, supported
from ocp.problem import ProblemError, hoap3_problem, relative_angles

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler: the riccati solver is compiled C")

HS = "hermite_simpson"


@pytest.fixture(scope="module")
def cohort():
    return build_cohort(n_trials=5)


def _problems(cohort):
    base = hoap3_problem(cohort.target.s, cohort.target.mean)
    other = cohort.subjects[3]
    return {"cohort": base,
            "subject 3": hoap3_problem(other.s, other.mean),
            "tighter torques": base.with_(u_max=np.array([8.0, 8.0, 5.5]))}


@pytest.fixture(scope="module")
def ipopt():
    return StandupOCP(OCPConfig(transcription=HS))


@pytest.fixture(scope="module")
def ric():
    return StandupOCP(OCPConfig(transcription=HS, solver="riccati"))


@pytest.fixture(scope="module")
def fo(ric, cohort):
    return fatrop_for(ric, _problems(cohort)["cohort"], "riccati")


def _ocp_fg(o):
    return ca.Function("o", [o._nlp["x"], o._nlp["p"]], [o._nlp["f"], o._nlp["g"]])


def _stage_eval(fo, z, pv_all):
    """Per stage (objective, gap, path) and the terminal's (objective, path) of stage-wise vector z."""
    stage, terminal = stage_functions(fo.ocp)
    n, N, nu = fo._n, fo._N, fo._nu
    PK, pg = fo._split(pv_all)
    nz = 3 * n + nu
    outs = [stage(z[k * nz:k * nz + 3 * n], z[k * nz + 3 * n:(k + 1) * nz], PK[:, k], pg) for k in range(N)]
    obj = np.array([float(o[0]) for o in outs])
    gap = np.column_stack([np.asarray(o[1]).ravel() for o in outs])
    path = np.column_stack([np.asarray(o[2]).ravel() for o in outs])
    objN, pathN = terminal(z[N * nz:], PK[:, N], pg)
    return obj, gap, path, float(objN), np.asarray(pathN).ravel()


def test_explicit_rows_recombine_standupocps_rows(cohort, ric, fo):
    """At a seeded random point (midpoints and the copied a_k+1 not consistent with anything): the
    stage's gap rows G = x_k+1 - F(x_k, u_k) are StandupOCP's midpoint rows M and Simpson rows S
    recombined (by hand: G_theta = S_theta + 2h/3 M_theta' + h/2 S_theta', G_theta' = S_theta' +
    h/6 G_a, G_a = a_k+1 - u_k's copy of it)."""
    problem = _problems(cohort)["cohort"]
    rng = np.random.default_rng(5)
    w0 = ric.initial_guess(problem)
    parts, T = ric._unpack(w0 + 0.1 * rng.standard_normal(w0.size))
    w = ric._pack(parts, T)
    pv = ric.parameters(problem)
    g_ocp = np.asarray(_ocp_fg(ric)(w, pv)[1]).ravel()
    n, N = fo._n, fo._N
    z = fo._stage_point(parts)
    nz = 5 * n
    u1 = np.arange(N)[:, None] * nz + 3 * n + np.arange(n)[None, :]
    z[u1.ravel()] += 0.1 * rng.standard_normal(N * n)          # u_k's copy of a_k+1 differs from x_k+1's
    _, F, _, _, _ = _stage_eval(fo, z, np.r_[pv, T])
    X1 = np.column_stack([z[(k + 1) * nz:(k + 1) * nz + 3 * n] for k in range(N)])
    G = X1 - F
    D = g_ocp[ric._slices["dynamics"]].reshape(4 * n, N, order="F")
    M_thd, S_th, S_thd = D[n:2 * n], D[2 * n:3 * n], D[3 * n:]
    h = T / N
    G_a = parts["An"][:, 1:] - z[u1].T
    assert np.max(np.abs(G_a)) > 0.01
    assert np.allclose(G[2 * n:], G_a, rtol=0, atol=1e-14)
    assert np.allclose(G[n:2 * n], S_thd + h / 6 * G_a, rtol=0, atol=1e-12)
    assert np.allclose(G[:n], S_th + 2 * h / 3 * M_thd + h / 2 * S_thd, rtol=0, atol=1e-12)


def test_stage_form_has_the_ocps_objective_and_rows(cohort, ric, fo):
    """On a trajectory rolled out by the stage's own gap from seeded random controls: StandupOCP's
    collocation rows vanish at the mapped point (the explicit rows solve them), its objective equals
    the sum of the stage objectives, its torque, ZMP and contact rows at the nodes and midpoints are
    the stage's path rows, the midpoints' angles the theta_m rows; the bounds match StandupOCP's."""
    problem = _problems(cohort)["tighter torques"]
    rng = np.random.default_rng(11)
    parts, T = ric._unpack(ric.initial_guess(problem))
    n, N = fo._n, fo._N
    pv = ric.parameters(problem)
    PK, pg = fo._split(np.r_[pv, T])
    stage, _ = stage_functions(ric)
    nz = 5 * n
    z = np.zeros(N * nz + 3 * n)
    x = np.r_[parts["Xn"][:, 0], parts["An"][:, 0]]
    for k in range(N):
        u = np.r_[parts["An"][:, k + 1], parts["Am"][:, k]] + 0.5 * rng.standard_normal(2 * n)
        z[k * nz:(k + 1) * nz] = np.r_[x, u]
        x = np.asarray(stage(x, u, PK[:, k], pg)[1]).ravel()
    z[N * nz:] = x
    obj, gap, path, objN, pathN = _stage_eval(fo, z, np.r_[pv, T])
    mp = fo._ocp_parts(z, T)
    f_ocp, g_ocp = (np.asarray(v).ravel() for v in _ocp_fg(ric)(ric._pack(mp, T), pv))
    sl = ric._slices
    assert np.max(np.abs(g_ocp[sl["dynamics"]])) < 1e-12
    assert f_ocp[0] == pytest.approx(obj.sum() + objN, rel=1e-12)
    K = 2 * N + 1
    tq = g_ocp[sl["torque"]].reshape(n, K, order="F")
    ocp_rows = np.vstack([tq, g_ocp[sl["zmp"]], g_ocp[sl["contact"]]])             # (n + 2, 2N + 1)
    assert np.allclose(path[:n + 2], ocp_rows[:, 0:2 * N:2], rtol=1e-12, atol=1e-12)
    assert np.allclose(path[n + 2:2 * n + 4], ocp_rows[:, 1::2], rtol=1e-12, atol=1e-12)
    assert np.allclose(pathN[:n + 2], ocp_rows[:, 2 * N], rtol=1e-12, atol=1e-12)
    assert np.array_equal(pathN[n + 2:], np.zeros(2 * n + 2))
    assert np.allclose(path[2 * n + 4:], mp["Xm"][:n], rtol=0, atol=1e-12)
    # bounds: the midpoints' joint ranges on the theta_m rows; the terminal's padding unbounded
    lbx, ubx, lbg, ubg = fo.bounds(problem)
    ng = 3 * n + 4
    B = lbg[:N * (3 * n + ng)].reshape(3 * n + ng, N, order="F")
    assert np.array_equal(B[3 * n + 2 * n + 4:], np.repeat(problem.theta_limits[:, :1], N, axis=1))
    assert np.all(lbg[-(2 * n + 2):] == -np.inf) and np.all(ubg[-(2 * n + 2):] == np.inf)
    assert np.array_equal(lbx[N * nz:], np.r_[relative_angles(problem.q_end), np.zeros(2 * n)])
    assert np.array_equal(lbx[N * nz:], ubx[N * nz:])


@pytest.mark.parametrize("name", ["cohort", "subject 3", "tighter torques"])
def test_riccati_hs_reaches_ipopts_hs_optimum(cohort, ipopt, ric, name):
    problem = _problems(cohort)[name]
    ref = ipopt.solve(problem, verify=False)
    res = ric.solve(problem, verify=False)
    assert ref.success and res.success, (ref.message, res.message)
    assert res.extra["solver"] == "riccati" and res.method == "ocp_hermite_simpson"
    assert abs(res.kl - ref.kl) < 1e-6
    assert res.max_violation <= 1e-6
    assert np.max(np.abs(res.q - ref.q)) < 1e-3          # rad, at the 2N + 1 points
    assert np.max(np.abs(res.u - ref.u)) < 1e-2          # N m


def test_mapped_multipliers_are_standupocps(cohort, ipopt, fo):
    """The multipliers mapped to StandupOCP's rows and bounds make its Lagrangian stationary (but in
    the fixed duration), and Ipopt warm-started from them stops at once (zeroed: it needs more)."""
    problem = _problems(cohort)["cohort"]
    out = fo.solve(problem)
    sol = fo.to_ocp_point(problem, out)
    nlp = ipopt._nlp
    lg = ca.SX.sym("lg", nlp["g"].shape[0])
    grad = ca.Function("gL", [nlp["x"], nlp["p"], lg], [ca.gradient(nlp["f"] + ca.dot(lg, nlp["g"]), nlp["x"])])
    r = np.asarray(grad(sol["x"], ipopt.parameters(problem), sol["lam_g"])).ravel() + sol["lam_x"]
    assert np.max(np.abs(sol["lam_g"])) > 1e-3            # multipliers of a size ...
    assert np.max(np.abs(r[:-1])) < 1e-8                    # ... that balance the gradient (the last: T, fixed)
    res = fo.to_result(problem, out, verify=False)
    warm = ipopt.solve(problem, warm_start=res.extra["w"], verify=False)
    zero = dict(res.extra["w"], lam_g=np.zeros_like(res.extra["w"]["lam_g"]))
    cold_mult = ipopt.solve(problem, warm_start=zero, verify=False)
    assert warm.success and abs(warm.kl - res.kl) < 1e-6
    assert warm.nit <= 3 < cold_mult.nit


def test_warm_re_solve_takes_the_multipliers(cohort, ric, fo):
    problem = _problems(cohort)["cohort"]
    ric.solve(problem, verify=False)
    new = problem.with_(target=np.clip(problem.target * 1.03, 1e-3, 1))
    warm = ric.solve(new, warm_start=True, verify=False)
    warm_it = fo._warm_solver.stats()["iter_count"]
    cold = fo.solve(new)
    assert warm.success and cold["success"]
    assert abs(warm.kl - cold["kl"]) < 1e-6
    assert warm_it <= cold["iterations"] // 2, (warm_it, cold["iterations"])


def test_auto_picks_riccati_for_hs_and_other_structures_are_named(cohort, ipopt):
    problem = _problems(cohort)["cohort"]
    assert supported(ipopt, "riccati") is None
    words = "transcription 'hermite_simpson' (only 'trapezoidal'; 'hermite_simpson' riccati only)"
    assert supported(ipopt, "fatrop") == words
    with pytest.raises(ProblemError, match="FatropOCP: not supported: transcription 'hermite_simpson'"):
        FatropOCP(ipopt)                                   # fatrop itself: trapezoidal only
    with pytest.raises(ProblemError, match="solver 'fatrop' takes the default structure only.*riccati only"):
        StandupOCP(OCPConfig(transcription=HS, solver="fatrop")).solve(problem, verify=False)
    with pytest.raises(ProblemError, match="solver 'riccati' takes the default structure only.*the chair model"):
        StandupOCP(OCPConfig(transcription=HS, solver="riccati", chair=True, n_intervals=10)).solve(problem, verify=False)
    auto = StandupOCP(OCPConfig(transcription=HS, solver="auto")).solve(problem, verify=False)
    assert auto.success and auto.extra["solver"] == "riccati"


def test_without_a_library_hs_is_named_or_left_to_ipopt(cohort, tmp_path, monkeypatch):
    """No C compiler: Hermite-Simpson is not the riccati backend's ('auto' gives it to Ipopt, 'riccati'
    names why); a library not in the cache with compiled = "cached": a ProblemError saying so."""
    problem = _problems(cohort)["cohort"]
    monkeypatch.setenv("STANDUP_CACHE_DIR", str(tmp_path))
    cached = StandupOCP(OCPConfig(transcription=HS, solver="riccati", n_intervals=10, compiled="cached"))
    with pytest.raises(ProblemError, match=r"riccati: no library \(not cached\): the 'hermite_simpson' "
                                           r"transcription has no other stage-wise solver"):
        cached.solve(problem, verify=False)
    monkeypatch.setenv("STANDUP_CC", "")
    with pytest.raises(ProblemError, match="hermite_simpson' without a C compiler"):
        StandupOCP(OCPConfig(transcription=HS, solver="riccati", n_intervals=10)).solve(problem, verify=False)
    auto = StandupOCP(OCPConfig(transcription=HS, solver="auto", n_intervals=10)).solve(problem, verify=False)
    assert auto.success and auto.extra["solver"] == "ipopt"
    assert not list(tmp_path.glob("*.so"))


def test_multistart_threads_equal_serial_and_verify(cohort, ipopt, ric):
    """StandupOCP's starting points through the Hermite-Simpson layout: two threads give the serial
    results, and the best equals Ipopt's multi-start, StandupOCP's fine-grid re-check and 1 kHz
    tracking re-simulation included."""
    problem = _problems(cohort)["cohort"]
    one = ric.solve_multistart(problem, 3, workers=1, verify=False)
    two = ric.solve_multistart(problem, 3, workers=2)
    assert [m["kl"] for m in one.extra["multistart"]] == [m["kl"] for m in two.extra["multistart"]]
    assert two.success and two.extra["solver"] == "riccati" and two.kl == one.kl
    ref = ipopt.solve_multistart(problem, 3, workers=1)
    assert abs(two.kl - ref.kl) < 1e-6
    assert abs(two.extra["fine_grid_max_violation"] - ref.extra["fine_grid_max_violation"]) < 1e-5
    assert abs(two.extra["tracking_drift_max_deg"] - ref.extra["tracking_drift_max_deg"]) < 1e-4
