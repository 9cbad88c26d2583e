"""ocp/riccati.py's Python layer: the cases mutation testing found untested (docs/testing.md,
"Mutation testing"): the checks' exact refusals, the defaults of omitted arrays, the layouts of
the multipliers in and out, the stats, the six stage functions' values.

References are not the code under test: hand-computed derivatives and messages, the C core's own
enums (ocp/c/riccati_kkt.c), docs/solvers.md's option values, CasADi's derivatives of the same
NLP (the Lagrangian's stationarity) and properties (a round trip, a solve equal to another)."""
from __future__ import annotations

import re
import threading

import casadi as ca
import numpy as np
import pytest

from ocp import riccati
from ocp.cache import compiler
from test_riccati import _bounds_di, _double_integrator, _flat_nlp, _params, _split

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler: the riccati solver is compiled C")

N = 6                     # stages of the double integrator here (nw = 3 N + 2 = 20, nr = 3 N + 1 = 19)
NW, NR = 3 * N + 2, 3 * N + 1
PATH = [k * 3 + 2 for k in range(N)] + [3 * N]           # the path rows (u_k + v_k / 2; v_N) in CasADi's order


@pytest.fixture(scope="module")
def di():
    stage, terminal = _double_integrator()
    lib, note = riccati.compiled_library(stage, terminal)
    assert lib is not None, note
    return stage, terminal, lib


def _solver(di, options=None, n=N, warm=False, split=None):
    stage, _, lib = di
    return riccati.RiccatiSolver(lib, n, 2, 1, 1, split or _split(n), options, warm=warm,
                                 gap_pattern=riccati.gap_pattern(stage))


def _problem(n=N):
    lbx, ubx, lbg, ubg = _bounds_di(n, u_max=0.9)
    return dict(lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=_params(n, T=2.5))


def _message(call) -> str:
    with pytest.raises(ValueError) as exc:
        call()
    return str(exc.value)


# ---- options and the barrier floor ---------------------------------------------------------------
def test_mu_floor_by_hand():
    """min(tol, 1e-4) / 10, at least 1e-11; below tol 1e-10 Ipopt's tol / 22; a given mu_min instead."""
    assert riccati.mu_floor({"tol": 1e-8}) == pytest.approx(1e-9, rel=1e-14)
    assert riccati.mu_floor({"tol": 1e-2}) == pytest.approx(1e-5, rel=1e-14)           # 1e-4 / 10, not tol / 10
    assert riccati.mu_floor({"tol": 1e-10}) == pytest.approx(1e-11, rel=1e-14)         # the floor's floor
    assert riccati.mu_floor({"tol": 1e-12}) == pytest.approx(0.5e-12 / 11, rel=1e-14)  # below it: tol / 22
    assert riccati.mu_floor({"tol": 1e-8, "mu_min": 0.0}) == pytest.approx(1e-9, rel=1e-14)
    assert riccati.mu_floor({"tol": 1e-8, "mu_min": 3e-10}) == 3e-10


def test_compl_tol_is_the_c_cores():
    text = riccati.CORE[1].read_text()
    assert float(re.search(r"#define SIP_COMPL_TOL (\S+)", text).group(1)) == riccati.COMPL_TOL == 1e-4


def test_check_options_refusals_name_the_option():
    known = sorted(["tol", "max_iter", "mu_init", "bound_push", "mult_bound_push", "acceptable_tol", "acceptable_iter",
                    "mu_min", "fixed_penalty", "mu_linear_decrease_factor", "mu_superlinear_decrease_power",
                    "bound_relax_factor"])
    assert _message(lambda: riccati.check_options({"tol": 1e-8, "bogus": 1})) == \
        f"riccati: unknown options ['bogus'] (known: {known})"
    assert _message(lambda: riccati.check_options({"tol": True})) == "riccati: option tol = True: need a number in (0, 1)"
    assert _message(lambda: riccati.check_options({"max_iter": True})) == \
        "riccati: option max_iter = True: need an integer in [0, 1e9]"          # a bool is no count either
    assert _message(lambda: riccati.check_options({"tol": "1e-8"})) == \
        "riccati: option tol = '1e-8': need a number in (0, 1)"
    assert "option mu_init = nan: need a number > 0" in _message(lambda: riccati.check_options({"mu_init": np.nan}))
    assert "option tol = 1.5" in _message(lambda: riccati.check_options({"tol": 1.5}))
    # numpy scalars are numbers; every value comes back a float, in a new dict
    given = {"tol": np.float64(1e-6), "max_iter": np.int64(40)}
    out = riccati.check_options(given)
    assert out == {"tol": 1e-6, "max_iter": 40.0} and all(type(v) is float for v in out.values()) and out is not given


def test_mu_min_must_lie_below_min_tol_and_1e_4():
    ok = riccati.check_options({"tol": 1e-2, "mu_min": 9.9e-5})
    assert ok["mu_min"] == 9.9e-5
    assert _message(lambda: riccati.check_options({"tol": 1e-2, "mu_min": 1e-4})) == (
        "riccati: option mu_min = 0.0001: need 0 (the floor min(tol, 1e-4) / 10) or a number below min(tol = 0.01, "
        "1e-4), which the convergence test asks of the complementarity")
    assert "tol = 1e-06" in _message(lambda: riccati.check_options({"tol": 1e-6, "mu_min": 1e-6}))
    assert riccati.check_options({"tol": 1e-6, "mu_min": 9e-7})["mu_min"] == 9e-7
    # no tol given: the default's (1e-8)
    assert riccati.check_options({"mu_min": 9e-9}) == {"mu_min": 9e-9}
    assert "tol = 1e-08" in _message(lambda: riccati.check_options({"mu_min": 1e-8}))
    assert riccati.check_options({"tol": 1e-2}) == {"tol": 1e-2}          # no mu_min: nothing to compare


# ---- the six stage functions and the gap pattern (hand-derived) -----------------------------------
def _hand_stage():
    """f = pk0 x0^2 + pk1 x1 u, F = (x0 x1, sin u + pg0 x0), g = u^2 + x0 u; terminal f = pg1 x0 x1, g = x1^2."""
    x, u, pk, pg = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("pk", 2), ca.SX.sym("pg", 2)
    stage = ca.Function("stage", [x, u, pk, pg], [pk[0] * x[0] ** 2 + pk[1] * x[1] * u,
                                                   ca.vertcat(x[0] * x[1], ca.sin(u) + pg[0] * x[0]), u ** 2 + x[0] * u])
    terminal = ca.Function("terminal", [x, pk, pg], [pg[1] * x[0] * x[1], x[1] ** 2])
    return stage, terminal


def test_stage_ip_functions_by_hand():
    stage, terminal = _hand_stage()
    fns = riccati.stage_ip_functions(stage, terminal)
    assert [f.name() for f in fns] == ["sip_stage_eval", "sip_stage_fg", "sip_stage_hess", "sip_term_eval", "sip_term_fg",
                                       "sip_term_hess"]
    for f in fns:                                  # the C core reads dense column-major outputs
        assert all(f.sparsity_out(i).is_dense() for i in range(f.n_out())), f.name()
    x0, x1, u, pk0, pk1, pg0, pg1 = 0.3, -0.7, 0.4, 1.5, 0.8, 2.0, 3.0
    x, pk, pg = [x0, x1], [pk0, pk1], [pg0, pg1]
    f, grad, F, dF, g, dg = (np.array(v) for v in fns[0](x, u, pk, pg))
    assert f.item() == pytest.approx(pk0 * x0 ** 2 + pk1 * x1 * u, abs=1e-15)
    np.testing.assert_allclose(grad.ravel(), [2 * pk0 * x0, pk1 * u, pk1 * x1], atol=1e-15)
    np.testing.assert_allclose(F.ravel(), [x0 * x1, np.sin(u) + pg0 * x0], atol=1e-15)
    np.testing.assert_allclose(dF, [[x1, x0, 0], [pg0, 0, np.cos(u)]], atol=1e-15)
    assert g.item() == pytest.approx(u ** 2 + x0 * u, abs=1e-15)
    np.testing.assert_allclose(dg.ravel(), [u, 0, 2 * u + x0], atol=1e-15)
    f2, F2, g2 = (np.array(v) for v in fns[1](x, u, pk, pg))
    assert f2.item() == f.item() and np.array_equal(F2, F) and g2.item() == g.item()
    sig, l1, l2, y = 2.0, 0.5, -1.5, 0.75
    H = np.array(fns[2](x, u, pk, pg, sig, [l1, l2], y))
    np.testing.assert_allclose(H, [[2 * pk0 * sig, l1, y], [l1, 0, sig * pk1], [y, sig * pk1, 2 * y - l2 * np.sin(u)]],
                               atol=1e-15)
    fN, gradN, gN, dgN = (np.array(v) for v in fns[3](x, pk, pg))
    assert fN.item() == pytest.approx(pg1 * x0 * x1, abs=1e-15) and gN.item() == pytest.approx(x1 ** 2, abs=1e-15)
    np.testing.assert_allclose(gradN.ravel(), [pg1 * x1, pg1 * x0], atol=1e-15)
    np.testing.assert_allclose(dgN.ravel(), [0, 2 * x1], atol=1e-15)
    fN2, gN2 = (float(v) for v in fns[4](x, pk, pg))
    assert fN2 == fN.item() and gN2 == gN.item()
    HN = np.array(fns[5](x, pk, pg, sig, y))
    np.testing.assert_allclose(HN, [[0, sig * pg1], [sig * pg1, 2 * y]], atol=1e-15)


def test_a_terminal_with_other_path_rows_is_refused():
    stage, _ = _hand_stage()
    x, pk, pg = ca.SX.sym("x", 2), ca.SX.sym("pk", 2), ca.SX.sym("pg", 2)
    two = ca.Function("terminal", [x, pk, pg], [x[0], ca.vertcat(x[0], x[1])])
    assert _message(lambda: riccati.stage_ip_functions(stage, two)) == \
        "riccati: the terminal point has 2 path rows, a stage 1: they must match"


def test_gap_pattern_by_hand():
    stage, _ = _hand_stage()
    pat = riccati.gap_pattern(stage)
    assert pat.shape == (2, 3) and np.array_equal(pat, [[1, 1, 0], [1, 0, 1]])
    di_stage, _ = _double_integrator()                   # F = (p + h v + h^2/2 u, v + h u)
    assert np.array_equal(riccati.gap_pattern(di_stage), [[1, 1, 1], [0, 1, 1]])
    # the parameters' own entries (two each): (pk0 - pk1) u and x1 (pg0 - pg1) are structurally nonzero
    x, u, pk, pg = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("pk", 2), ca.SX.sym("pg", 2)
    st = ca.Function("stage", [x, u, pk, pg], [x[0], ca.vertcat(x[0] + (pk[0] - pk[1]) * u, x[1] * pg[0] - x[1] * pg[1]), u])
    assert np.array_equal(riccati.gap_pattern(st), [[1, 0, 1], [0, 1, 0]])


# ---- the solver's construction -------------------------------------------------------------------
def test_dimensions_not_the_librarys_are_named(di):
    stage, _, lib = di
    R = riccati.RiccatiSolver
    head = "riccati: dimensions not the library's stage functions': "
    assert _message(lambda: R(lib, N, 3, 1, 1, _split(N))) == head + "nx = 3 (the library's: 2)"
    assert _message(lambda: R(lib, N, 2, 2, 1, _split(N))) == head + "nu = 2 (the library's: 1)"
    assert _message(lambda: R(lib, N, 2, 1, 2, _split(N))) == head + "ng = 2 (the library's: 1)"
    assert _message(lambda: R(lib, N, 2, 1, 1, _split(N, npk=2))) == head + "npk = 2 (the library's: 1)"
    assert _message(lambda: R(lib, N, 2, 1, 1, _split(N, npg=3))) == head + "npg = 3 (the library's: 2)"
    assert _message(lambda: R(lib, N, 4, 3, 1, _split(N))) == head + "nx = 4 (the library's: 2), nu = 3 (the library's: 1)"


def test_n_and_the_split_are_checked(di):
    _, _, lib = di
    R = riccati.RiccatiSolver
    for bad in (0, -3, 2.5, 10_000_001):
        assert _message(lambda: R(lib, bad, 2, 1, 1, _split(N))) == f"riccati: N = {bad!r}: need an integer in [1, 1e7]"
    # N = 1 and N = 1e7 pass that check (here the split, made for 6 stages, is refused next)
    for good in (1, 10_000_000):
        assert _message(lambda: R(lib, good, 2, 1, 1, _split(N))) == (
            f"riccati: split must give (PK (1 x {good + 1}), pg): it gives PK 1 x {N + 1} for N = {good} stages")
    assert riccati.RiccatiSolver(lib, 1, 2, 1, 1, _split(1)).nw == 5
    p = ca.SX.sym("p", N + 3)
    three = ca.Function("split", [p], [ca.reshape(p[:N + 1], 1, N + 1), p[N + 1:], p[0]])
    assert "split must give (PK (1 x 7), pg): it gives PK 1 x 7" in _message(lambda: R(lib, N, 2, 1, 1, three))


def test_a_bad_gap_pattern_is_named(di):
    _, _, lib = di
    R = riccati.RiccatiSolver
    want = "need (2, 3) finite numbers (dF/d(x, u)'s structural nonzeros: gap_pattern(stage))"
    assert _message(lambda: R(lib, N, 2, 1, 1, _split(N), gap_pattern=np.ones((2, 2)))) == \
        f"riccati: gap_pattern has shape (2, 2), {want}"
    nan = np.ones((2, 3))
    nan[1, 0] = np.nan
    assert _message(lambda: R(lib, N, 2, 1, 1, _split(N), gap_pattern=nan)) == f"riccati: gap_pattern has shape (2, 3), {want}"


def test_where_names_the_stage_wise_variables(di):
    s = _solver(di)
    assert [s.where(i) for i in (0, 1, 2, 3, 5, 17, 18, 19)] == \
        ["x_0[0]", "x_0[1]", "u_0[0]", "x_1[0]", "u_1[0]", "u_5[0]", "x_6[0]", "x_6[1]"]
    assert s.where(np.int64(8)) == "u_2[0]"


# ---- the problem's arrays ------------------------------------------------------------------------
def test_bounds_refusals_name_the_first_and_count_the_rest(di):
    s = _solver(di)
    pr = _problem()

    def msg(**kw):
        return _message(lambda: s.prepare(**{**pr, **kw}))

    lo = pr["lbx"].copy()
    lo[4] = np.inf                                        # lower bound +inf (its upper bound is +inf too)
    assert msg(lbx=lo) == "riccati: variable 4 (x_1[1]): bounds [inf, inf] (need lower <= upper, no NaN)"
    hi = pr["ubx"].copy()
    hi[5] = -np.inf                                       # upper bound -inf (its lower bound is -inf too)
    assert msg(ubx=hi) == "riccati: variable 5 (u_1[0]): bounds [-inf, -inf] (need lower <= upper, no NaN)"
    lo[6], lo[11] = 3.0, np.nan                          # x_2[0] above its upper bound 1.05, u_3 NaN: two more
    assert msg(lbx=lo) == "riccati: variable 4 (x_1[1]): bounds [inf, inf] (need lower <= upper, no NaN); 2 more"
    lg, ug = pr["lbg"].copy(), pr["ubg"].copy()
    lg[PATH[2]], ug[PATH[2]] = 1.0, 0.5
    assert msg(lbg=lg, ubg=ug) == "riccati: path row 0 of point 2: bounds [1.0, 0.5]: need lower < upper, no NaN"
    lg[PATH[4]] = ug[PATH[4]] = 0.25
    assert msg(lbg=lg, ubg=ug) == ("riccati: path row 0 of point 2: bounds [1.0, 0.5]: need lower < upper, no NaN"
                                   "; 1 more")
    lg2 = pr["lbg"].copy()
    lg2[PATH[N]] = pr["ubg"][PATH[N]]                     # the last point's row: an equality
    assert msg(lbg=lg2) == ("riccati: path row 0 of point 6: bounds [0.9, 0.9]: an equality path row (not supported: "
                            "no interior for its slack)")
    for inf in (np.inf, -np.inf):                          # an infinite "equality" is no row at all
        a, b = pr["lbg"].copy(), pr["ubg"].copy()
        a[PATH[3]] = b[PATH[3]] = inf
        assert msg(lbg=a, ubg=b) == (f"riccati: path row 0 of point 3: bounds [{inf}, {inf}]: need lower < upper, "
                                     "no NaN")
    for lo_g, up_g in ((-1.0, 0.0), (0.0, 1.0)):          # a gap row's either bound
        a, b = pr["lbg"].copy(), pr["ubg"].copy()
        a[1], b[1] = lo_g, up_g
        assert msg(lbg=a, ubg=b) == "riccati: the gap rows x_k+1 - F_k are equalities (bounds 0, 0)"


def test_omitted_arrays_take_their_documented_defaults(di):
    """lbx -inf, ubx +inf, lbg and ubg: the gap rows 0, the path rows free (-inf, +inf: as nlpsol), p 0;
    a scalar broadcasts."""
    s = _solver(di)
    pr = _problem()
    a = s.prepare(lbg=pr["lbg"], ubg=pr["ubg"]).arrays
    assert len(a) == 6
    assert np.all(a[2] == -np.inf) and np.all(a[3] == np.inf) and a[2].size == NW
    assert np.array_equal(a[0], np.zeros(N + 1)) and np.array_equal(a[1], np.zeros(2))       # p omitted: zeros
    assert np.array_equal(a[4], pr["lbg"][PATH]) and np.array_equal(a[5], pr["ubg"][PATH])
    b = s.prepare(lbx=-5.0, ubx=pr["ubx"], ubg=pr["ubg"], p=pr["p"]).arrays
    assert np.array_equal(b[2], np.full(NW, -5.0)) and np.all(b[4] == -np.inf) and b[4].size == N + 1  # lbg omitted
    assert np.array_equal(b[0], pr["p"][:N + 1]) and np.array_equal(b[1], pr["p"][N + 1:])
    c = s.prepare(lbg=pr["lbg"], p=pr["p"]).arrays
    assert np.all(c[5] == np.inf) and c[5].size == N + 1                                         # ubg omitted
    assert _message(lambda: s.prepare(lbx=np.zeros(3))) == "riccati: lbx has 3 numbers, the NLP needs 20"
    assert _message(lambda: s.prepare(ubx=np.zeros(4))) == "riccati: ubx has 4 numbers, the NLP needs 20"
    assert _message(lambda: s.prepare(lbg=np.zeros(5))) == "riccati: lbg has 5 numbers, the NLP needs 19"
    assert _message(lambda: s.prepare(ubg=np.zeros(6))) == "riccati: ubg has 6 numbers, the NLP needs 19"
    assert _message(lambda: s.prepare(lbg=pr["lbg"], ubg=pr["ubg"], p=np.zeros(4))) == \
        "riccati: p has 4 numbers, the NLP needs 9"
    # x0 omitted: zeros
    assert np.array_equal(s(**pr)["x"], s(x0=np.zeros(NW), **pr)["x"])


def test_prepared_problems_are_frozen_copies(di):
    s = _solver(di)
    pr = _problem()
    lbx = pr["lbx"].copy()
    prep = s.prepare(**{**pr, "lbx": lbx})
    assert prep.shape == (N, 2, 1, 1, 1, 2) and type(prep.shape) is tuple
    lbx[0] = -1.0                                         # the caller's array changes: the prepared one does not
    assert prep.arrays[2][0] == 0.0
    for a in prep.arrays:
        assert not a.flags.writeable
        with pytest.raises(ValueError):
            a[0] = 1.0
    p2 = _params(N, T=3.0)
    new = s.prepare_parameters(prep, p2)
    assert len(new.arrays) == 6 and all(new.arrays[i] is prep.arrays[i] for i in range(2, 6))
    assert np.array_equal(new.arrays[0], p2[:N + 1]) and np.array_equal(new.arrays[1], p2[N + 1:])
    assert not new.arrays[0].flags.writeable
    a = s(x0=np.zeros(NW), problem=new)
    b = s(x0=np.zeros(NW), **{**pr, "p": p2})
    assert np.array_equal(a["x"], b["x"]) and np.array_equal(a["lam_g"], b["lam_g"])


def test_a_prepared_problem_is_checked_before_use(di):
    s = _solver(di)
    pr = _problem()
    prep = s.prepare(**pr)
    with pytest.raises(TypeError) as exc:
        s(x0=np.zeros(NW), problem=dict(pr))
    assert str(exc.value) == "riccati: problem = dict: need RiccatiSolver.prepare's result"
    with pytest.raises(TypeError):
        s.prepare_parameters(dict(pr), pr["p"])
    both = "riccati: give either problem (prepared) or lbx, ubx, lbg, ubg, p, not both"
    assert _message(lambda: s(x0=np.zeros(NW), problem=prep, p=pr["p"])) == both
    assert _message(lambda: s(x0=np.zeros(NW), problem=prep, lbx=pr["lbx"])) == both
    assert _message(lambda: s.solve_batch([np.zeros(NW)], problem=prep, ubg=pr["ubg"])) == both
    other = _solver(di, n=4)
    assert _message(lambda: other(x0=np.zeros(14), problem=prep)) == (
        "riccati: the prepared problem is of dimensions (N, nx, nu, ng, npk, npg) = (6, 2, 1, 1, 1, 2), this solver's "
        "are (4, 2, 1, 1, 1, 2)")


# ---- starting points and multipliers --------------------------------------------------------------
def test_a_non_finite_start_is_named(di):
    s = _solver(di)
    pr = _problem()
    x0 = np.zeros(NW)
    x0[4] = np.nan
    assert _message(lambda: s(x0=x0, **pr)) == "riccati: x0 has nan at 4 (x_1[1]): need finite numbers"
    x0[4], x0[2], x0[9] = 0.0, np.inf, -np.inf
    assert _message(lambda: s(x0=x0, **pr)) == "riccati: x0 has inf at 2 (u_0[0]): need finite numbers"
    w = _solver(di, warm=True)
    lg, lx = np.zeros(NR), np.zeros(NW)
    lg[3] = np.nan
    assert _message(lambda: w(x0=np.zeros(NW), lam_x0=lx, lam_g0=lg, **pr)) == \
        "riccati: lam_g0 has 1 non-finite numbers (a warm start's multipliers must be finite)"
    assert _message(lambda: w(x0=np.zeros(NW), lam_x0=lx, lam_g0=np.zeros(3), **pr)) == \
        "riccati: lam_g0 has 3 numbers, the NLP needs 19"
    assert _message(lambda: w(x0=np.zeros(NW), lam_x0=np.zeros(4), lam_g0=np.zeros(NR), **pr)) == \
        "riccati: lam_x0 has 4 numbers, the NLP needs 20"
    assert _message(lambda: w(x0=np.zeros(NW), lam_x0=[None] + [0.0] * (NW - 1), lam_g0=np.zeros(NR), **pr)) == \
        "riccati: lam_x0 has 1 non-finite numbers (a warm start's multipliers must be finite)"
    lx[[0, 7]] = np.inf
    assert _message(lambda: w(x0=np.zeros(NW), lam_x0=lx, lam_g0=np.zeros(NR), **pr)) == \
        "riccati: lam_x0 has 2 non-finite numbers (a warm start's multipliers must be finite)"


@pytest.fixture(scope="module")
def optimum(di):
    """The double integrator's optimum (tol 1e-10) and its problem."""
    s = _solver(di, {"tol": 1e-10})
    pr = _problem()
    sol = s(x0=np.zeros(NW), **pr)
    assert s.stats()["success"]
    return pr, sol


def test_the_multipliers_make_the_flat_nlps_lagrangian_stationary(di, optimum):
    """CasADi's convention (grad f + J_g' lam_g + lam_x = 0) on the same NLP written flat: the
    returned lam_g (gap rows and path rows in their places, signs) and lam_x are the optimum's."""
    stage, terminal, _ = di
    pr, sol = optimum
    nlp = _flat_nlp(stage, terminal, N, 2, 1, 1, pr["p"].size)
    lg = ca.SX.sym("lg", NR)
    grad = ca.Function("gL", [nlp["x"], nlp["p"], lg], [ca.gradient(nlp["f"] + ca.dot(lg, nlp["g"]), nlp["x"])])
    r = np.asarray(grad(sol["x"], pr["p"], sol["lam_g"])).ravel() + sol["lam_x"]
    assert np.max(np.abs(sol["lam_g"][PATH])) > 0.1 and np.max(np.abs(sol["lam_x"])) > 0.1    # active rows and bounds
    assert np.max(np.abs(r)) < 1e-7
    f_at, g_at = (np.asarray(v).ravel() for v in ca.Function("fg", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]])(sol["x"], pr["p"]))
    assert sol["f"].shape == (1,) and float(sol["f"][0]) == pytest.approx(f_at[0], rel=1e-12)
    np.testing.assert_allclose(sol["g"], g_at, atol=1e-12)
    assert np.array_equal(sol["lam_p"], np.zeros(pr["p"].size))


def test_a_warm_start_takes_its_multipliers_and_returns_them_unchanged_at_max_iter_0(di, optimum):
    """max_iter 0: the warm solver returns the point it was given, multipliers in CasADi's layout, as
    given (to the bound multipliers' push, 1e-8): the layouts in (_start) and out (_finish) agree."""
    pr, sol = optimum
    w = _solver(di, {"max_iter": 0, **riccati.WARM_OPTIONS}, warm=True)
    out = w(x0=sol["x"], lam_x0=sol["lam_x"], lam_g0=sol["lam_g"], **pr)
    assert w.stats()["return_status"].startswith("Maximum_Iterations_Exceeded") and not w.stats()["success"]
    assert np.max(np.abs(out["lam_g"] - sol["lam_g"])) < 1e-7
    assert np.max(np.abs(out["lam_x"] - sol["lam_x"])) < 1e-7
    assert np.array_equal(out["x"], sol["x"])


def test_multipliers_are_taken_by_a_warm_solver_the_missing_one_as_zeros(di, optimum):
    pr, sol = optimum
    opts = {"tol": 1e-10, **riccati.WARM_OPTIONS}
    w = _solver(di, opts, warm=True)
    start = dict(x0=sol["x"], **pr)
    neither = w(**start)
    it_neither = w.stats()["iter_count"]
    for lx, lg in ((sol["lam_x"], None), (None, sol["lam_g"])):          # one of them: the other as zeros
        one = w(lam_x0=lx, lam_g0=lg, **start)
        it_one = w.stats()["iter_count"]
        zeros = w(lam_x0=np.zeros_like(sol["lam_x"]) if lx is None else lx,
                  lam_g0=np.zeros_like(sol["lam_g"]) if lg is None else lg, **start)
        assert np.array_equal(one["x"], zeros["x"]) and w.stats()["iter_count"] == it_one
    both = w(lam_x0=sol["lam_x"], lam_g0=sol["lam_g"], **start)
    assert w.stats()["iter_count"] < it_neither                        # from its own optimum: fewer iterations
    assert np.max(np.abs(both["x"] - sol["x"])) < 1e-6
    cold = _solver(di, opts, warm=False)                                # a cold solver ignores them
    c1 = cold(lam_x0=sol["lam_x"], lam_g0=sol["lam_g"], **start)
    c2 = cold(**start)
    assert np.array_equal(c1["x"], c2["x"]) and np.array_equal(c1["lam_g"], c2["lam_g"])
    assert _solver(di, warm=1).warm is True and riccati.RiccatiSolver(di[2], N, 2, 1, 1, _split(N)).warm is False


# ---- stats ---------------------------------------------------------------------------------------
#: the stats' names and the C core's slots (ocp/c/riccati_kkt.c's enum, in its order)
_STATS_C = {"iter_count": "S_ITER", "status": "S_STATUS", "objective": "S_OBJ", "inf_pr": "S_INF_PR",
            "inf_du": "S_INF_DU", "complementarity": "S_COMPL", "mu": "S_MU", "regularisation": "S_REG",
            "t_eval": "S_T_EVAL", "t_total": "S_T_TOTAL", "n_regularised": "S_N_REG", "n_soc": "S_N_SOC",
            "fixed_residual": "S_WORST", "alpha_at_failure": "S_LS_FAIL", "t_factor": "S_T_FACTOR",
            "t_schur": "S_T_SCHUR", "t_solve": "S_T_SOLVE", "t_line_search": "S_T_LS", "n_eval": "S_N_EVAL",
            "n_eval_fg": "S_N_FG", "n_eval_hess": "S_N_HESS", "n_restarts": "S_N_RESTART",
             "n_restoration": "S_N_RESTO"}
_OPTS_C = {"tol": "O_TOL", "max_iter": "O_MAXIT", "mu_init": "O_MU_INIT", "bound_push": "O_PUSH", "warm": "O_WARM",
           "mult_bound_push": "O_MULT_PUSH", "fixed_penalty": "O_RHO", "acceptable_tol": "O_ACC_TOL",
           "acceptable_iter": "O_ACC_ITER", "mu_min": "O_MU_MIN", "mu_linear_decrease_factor": "O_KAPPA_MU",
           "mu_superlinear_decrease_power": "O_THETA_MU", "bound_relax_factor": "O_RELAX"}


def _c_enum(first: str) -> list[str]:
    text = riccati.CORE[0].read_text()
    body = re.search(r"enum \{ (" + first + r",[^}]*)\}", text).group(1)
    return [s.strip() for s in body.split(",") if s.strip()]


def test_the_stats_and_options_are_in_the_c_cores_order(di, optimum):
    assert [_STATS_C[k] for k in riccati._STATS] == _c_enum("S_ITER")
    assert [_OPTS_C[k] for k in riccati._OPT_ORDER] == _c_enum("O_TOL")
    s = _solver(di, {"tol": 1e-9, "max_iter": 77})
    o = s._opts()
    assert o[riccati._OPT_ORDER.index("tol")] == 1e-9 and o[riccati._OPT_ORDER.index("max_iter")] == 77
    assert o[riccati._OPT_ORDER.index("warm")] == 0.0 and _solver(di, warm=True)._opts()[4] == 1.0
    pr, sol = optimum
    s(x0=np.zeros(NW), **pr)
    st = s.stats()
    assert set(st) == set(_STATS_C) | {"status_code", "return_status", "success", "t_wall_total", "t_wall_evaluations"}
    assert type(st["iter_count"]) is int and st["iter_count"] > 3 and st["status_code"] == 0 and st["success"] is True
    assert st["return_status"] == "Solve_Succeeded"
    assert st["t_wall_total"] == st["t_total"] > 0 and st["t_wall_evaluations"] == st["t_eval"] > 0
    assert st["objective"] == pytest.approx(float(sol["f"][0]), rel=1e-8)
    assert st["n_eval"] >= 1 and st["n_eval_hess"] >= st["iter_count"] - 1


def test_stats_are_per_thread_and_copies(di, optimum):
    pr, _ = optimum
    s = _solver(di)
    assert s.stats() == {}                                # before a call
    s(x0=np.zeros(NW), **pr)
    st = s.stats()
    st["iter_count"] = -5
    assert s.stats()["iter_count"] > 0                    # a copy: changing it changes nothing
    seen = {}

    def other():
        seen["before"] = s.stats()
        s(x0=np.zeros(NW), **{**pr, "p": _params(N, T=3.0)})
        seen["after"] = s.stats()

    t = threading.Thread(target=other)
    t.start()
    t.join()
    assert seen["before"] == {} and seen["after"]["success"]
    assert s.stats()["objective"] != seen["after"]["objective"]          # this thread's call, not the other's


def test_the_cores_failures_come_back_as_statuses(di):
    s = _solver(di, {"max_iter": 1})
    pr = _problem()
    s(x0=np.zeros(NW), **pr)
    st = s.stats()
    assert st["status_code"] == 1 and not st["success"] and st["iter_count"] == 1
    assert st["return_status"] == "Maximum_Iterations_Exceeded"
    # the core's own checks, past Python's (a Prepared made by hand): Invalid_Input, not a crash
    good = s.prepare(**pr)
    lbz = np.array(good.arrays[2])
    lbz[4] = np.nan
    bad = riccati.Prepared(good.arrays[:2] + (lbz,) + good.arrays[3:], good.shape)
    ints = riccati.Prepared([[1] * (N + 1), [2, 3]] + [list(a) for a in good.arrays[2:]], list(good.shape))
    assert all(a.dtype == np.float64 for a in ints.arrays) and ints.shape == good.shape      # doubles for the core
    s(x0=np.zeros(NW), problem=bad)
    st = s.stats()
    assert st["status_code"] == 5 and not st["success"] and st["return_status"].startswith("Invalid_Input")


# ---- batches -------------------------------------------------------------------------------------
def test_a_warm_batch_equals_its_single_warm_solves(di, optimum):
    """Each start's every output (x, f, g, both multipliers, stats) is the single call's, with its
    own multipliers (several starts: the slices of the batch's arrays); stats() is the last start's."""
    pr, sol = optimum
    w = _solver(di, {"tol": 1e-10, **riccati.WARM_OPTIONS}, warm=True)
    rng = np.random.default_rng(7)
    x0s = [sol["x"], sol["x"] + rng.uniform(-0.05, 0.05, NW), np.zeros(NW)]
    lxs = [sol["lam_x"], 0.5 * sol["lam_x"], np.zeros(NW)]
    lgs = [sol["lam_g"], 1.5 * sol["lam_g"], sol["lam_g"]]
    single = []
    for x0, lx, lg in zip(x0s, lxs, lgs):
        single.append((w(x0=x0, lam_x0=lx, lam_g0=lg, **pr), w.stats()))
    batch = w.solve_batch(x0s, threads=2, lam_x0s=lxs, lam_g0s=lgs, **pr)
    timing = {k for k in _STATS_C if k.startswith("t_")} | {"t_wall_total", "t_wall_evaluations"}
    for (a, sa), (b, sb) in zip(single, batch):
        for key in ("x", "f", "g", "lam_x", "lam_g", "lam_p"):
            assert np.array_equal(a[key], b[key]), key
        assert {k: v for k, v in sa.items() if k not in timing} == {k: v for k, v in sb.items() if k not in timing}
    assert len({s["iter_count"] for _, s in batch}) > 1                  # the starts differ
    assert w.stats()["iter_count"] == batch[-1][1]["iter_count"] and w.stats()["t_total"] == batch[-1][1]["t_total"]
    assert w.solve_batch([], **pr) == []
    for bad in (-1, 1.5, None):
        assert _message(lambda: w.solve_batch(x0s, threads=bad, **pr)) == \
            f"threads = {bad!r}: need an integer >= 0 (0: one per CPU core)"
    zero = w.solve_batch(x0s[:2], threads=0, lam_x0s=lxs[:2], lam_g0s=lgs[:2], **pr)
    assert all(np.array_equal(a["x"], b["x"]) for (a, _), (b, _) in zip(single, zero))


def test_the_gap_pattern_given_is_the_one_the_recursion_uses(di):
    """Dense (no pattern) and the true pattern: the same point bit for bit; a pattern that drops
    dF_0/dv (the step h) hides the path from x_0 to the fixed x_N: Fixed_Variable_Unreachable once its least-squares steps fail 5 times in a row."""
    stage, _, lib = di
    pr = _problem()
    out = []
    for pat in (None, riccati.gap_pattern(stage), np.array([[1.0, 0, 1], [0, 1, 1]])):
        s = riccati.RiccatiSolver(lib, N, 2, 1, 1, _split(N), {"tol": 1e-10}, gap_pattern=pat)
        out.append((s(x0=np.zeros(NW), **pr)["x"], s.stats()))
    assert np.array_equal(out[0][0], out[1][0]) and out[0][1]["success"] and out[1][1]["success"]
    assert out[2][1]["return_status"].startswith("Fixed_Variable_Unreachable")
    assert out[0][1]["iter_count"] == out[1][1]["iter_count"]
    assert out[2][1]["iter_count"] == 5          # unreachable after SIP_FIXED_PERSIST least-squares iterations
