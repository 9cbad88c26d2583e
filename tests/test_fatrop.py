"""fatrop on the default OCP (ocp/fatrop.py, ocp/fatrop_lib.py) against Ipopt on StandupOCP's own NLP.

Expected values come from the other path: Ipopt's optimum of StandupOCP (a different NLP: other
variables, rows and derivatives), StandupOCP's own objective and rows at the same point, and the
virtual machine's solution against the compiled library's."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from humans import build_cohort
from ocp.cache import compiler
from ocp.collocation import OCPConfig, StandupOCP
from ocp.fatrop import FatropOCP, fatrop_for, solve_fatrop, supported
from ocp.problem import ProblemError, hoap3_problem
from ocp.terms import ControlEffort, RewardKL


@pytest.fixture(scope="module")
def cohort():
    return build_cohort(n_trials=5)


@pytest.fixture(scope="module")
def ocp():
    return StandupOCP(OCPConfig())


@pytest.fixture(scope="module")
def flat(ocp):
    return FatropOCP(ocp)          # the flat form in the virtual machine


def _problems(cohort):
    base = hoap3_problem(cohort.target.s, cohort.target.mean)
    other = cohort.subjects[3]
    return {"cohort": base,
            "subject 3": hoap3_problem(other.s, other.mean),
            "tighter torques": base.with_(u_max=np.array([8.0, 8.0, 5.5]))}


@pytest.mark.parametrize("name", ["cohort", "subject 3", "tighter torques"])
def test_fatrop_reaches_ipopts_optimum(cohort, ocp, flat, name):
    problem = _problems(cohort)[name]
    ref = ocp.solve(problem, verify=False)
    out = flat.solve(problem)
    assert ref.success and out["success"], (ref.message, out["status"])
    assert abs(out["kl"] - ref.kl) < 1e-6
    res = flat.to_result(problem, out, verify=False)
    assert res.success and res.max_violation <= 1e-6
    assert np.max(np.abs(res.q - ref.q)) < 1e-3          # rad
    assert np.max(np.abs(res.u - ref.u)) < 1e-2          # N m


def test_stage_form_has_the_ocps_objective_and_rows(cohort, ocp, flat):
    """At a seeded random point: the stage-wise NLP's objective equals StandupOCP's, its path rows
    are StandupOCP's torque, ZMP and contact rows, and its gap rows vanish where StandupOCP's
    collocation rows do (the accelerations copied into u_k)."""
    problem = _problems(cohort)["cohort"]
    rng = np.random.default_rng(3)
    w0 = ocp.initial_guess(problem)
    parts, T = ocp._unpack(w0 + 0.05 * rng.standard_normal(w0.size))
    w = ocp._pack(parts, T)
    pv = ocp.parameters(problem)
    f_ocp, g_ocp = (np.asarray(v).ravel() for v in ca.Function("o", [ocp._nlp["x"], ocp._nlp["p"]],
                                                                 [ocp._nlp["f"], ocp._nlp["g"]])(w, pv))
    nlp = flat._nlp
    z = flat._stage_vector(parts["Xn"], parts["An"])
    f_st, g_st = (np.asarray(v).ravel() for v in ca.Function("s", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]])(
        z, np.r_[pv, T]))
    assert f_st[0] == pytest.approx(f_ocp[0], rel=1e-12)
    n, N = flat._n, flat._N
    rows = g_st[:N * (4 * n + 2)].reshape(4 * n + 2, N, order="F")
    sl = ocp._slices
    assert np.allclose(np.column_stack([rows[3 * n:3 * n + n], g_st[-(n + 2):-2]]),
                       g_ocp[sl["torque"]].reshape(n, N + 1, order="F"), rtol=1e-12, atol=1e-12)
    assert np.allclose(np.r_[rows[4 * n], g_st[-2]], g_ocp[sl["zmp"]], rtol=1e-12, atol=1e-12)
    assert np.allclose(np.r_[rows[4 * n + 1], g_st[-1]], g_ocp[sl["contact"]], rtol=1e-12, atol=1e-12)
    # the theta' gap row is StandupOCP's theta' row; the theta row is its theta row + h/2 theta' row
    dyn = g_ocp[sl["dynamics"]].reshape(2 * n, N, order="F")
    h = T / N
    assert np.allclose(rows[n:2 * n], dyn[n:], atol=1e-12)
    assert np.allclose(rows[:n], dyn[:n] + h / 2 * dyn[n:], atol=1e-12)
    assert np.allclose(rows[2 * n:3 * n], 0.0, atol=1e-15)


def test_multipliers_warm_start_ipopt(cohort, ocp, flat):
    """The multipliers mapped to StandupOCP's rows are Ipopt's: warm-started from fatrop's point,
    Ipopt stops within a few iterations (with the constraint multipliers zeroed it needs more)."""
    problem = _problems(cohort)["cohort"]
    res = flat.to_result(problem, flat.solve(problem), verify=False)
    warm = ocp.solve(problem, warm_start=res.extra["w"], verify=False)
    zero = dict(res.extra["w"], lam_g=np.zeros_like(res.extra["w"]["lam_g"]))
    cold_mult = ocp.solve(problem, warm_start=zero, verify=False)
    assert warm.success and abs(warm.kl - res.kl) < 1e-6
    assert warm.nit <= 5 < cold_mult.nit


@pytest.mark.parametrize("config, objective, words", [
    (OCPConfig(transcription="hermite_simpson", n_intervals=4), None, "transcription 'hermite_simpson'"),
    (OCPConfig(chair=True, n_intervals=4), None, "the chair model"),
    (OCPConfig(lifted=True, n_intervals=4), None, "the lifted formulation"),
    (OCPConfig(n_intervals=4), (RewardKL(), ControlEffort()), "objective terms RewardKL, ControlEffort"),
    (OCPConfig(n_intervals=4, kl_variant="normalised"), None, "KL variant 'normalised'"),
])
def test_refuses_a_structure_it_does_not_take_and_names_it(config, objective, words):
    o = StandupOCP(config, objective=objective)
    assert words in supported(o)
    with pytest.raises(ProblemError, match="FatropOCP: not supported: .*" + words.replace("(", r"\(")):
        FatropOCP(o)


@pytest.mark.skipif(compiler() is None, reason="no C compiler")
def test_compiled_library_equals_the_virtual_machine(cohort, tmp_path, monkeypatch):
    monkeypatch.setenv("STANDUP_CACHE_DIR", str(tmp_path))
    problem = _problems(cohort)["cohort"]
    o = StandupOCP(OCPConfig(n_intervals=30))            # N = 30: compiles in about a second
    lib = FatropOCP(o, compiled="yes")
    assert lib.library_note == "built" and lib._library.stat().st_size < 1_000_000
    again = FatropOCP(o, compiled="cached")
    assert again.library_note == "hit"
    a, b = FatropOCP(o).solve(problem), again.solve(problem)
    assert b["success"] and b["iterations"] == a["iterations"]
    assert abs(a["kl"] - b["kl"]) < 1e-9 and np.max(np.abs(a["w"] - b["w"])) < 1e-6


def test_without_a_c_compiler_it_runs_in_the_virtual_machine(cohort, tmp_path, monkeypatch):
    monkeypatch.setenv("STANDUP_CC", "")            # no compiler
    monkeypatch.setenv("STANDUP_CACHE_DIR", str(tmp_path))
    o = StandupOCP(OCPConfig(n_intervals=30, compiled="yes"))
    fo = FatropOCP(o, compiled="yes")
    assert fo._library is None and "no C compiler" in fo.library_note
    problem = hoap3_problem(cohort.target.s, cohort.target.mean)
    assert fatrop_for(o, problem)._library is None
    res = solve_fatrop(o, problem, verify=False)
    ref = o.solve(problem, verify=False)
    assert res.success and res.extra["solver"] == "fatrop" and abs(res.kl - ref.kl) < 1e-6
    assert not list(tmp_path.glob("*.so"))


def test_multistart_threads_equal_serial_and_keep_the_best(cohort):
    o = StandupOCP(OCPConfig(n_intervals=30))
    fo = FatropOCP(o, form="mapped")                 # the mapped form in the virtual machine
    problem = _problems(cohort)["cohort"]
    serial = fo.solve_multistart(problem, starts=3, workers=1)
    threaded = fo.solve_multistart(problem, starts=3, workers=2)
    assert threaded["multistart_workers"] == 2
    assert [r["kl"] for r in serial["multistart"]] == [r["kl"] for r in threaded["multistart"]]
    ok = [r["kl"] for r in serial["multistart"] if r["success"]]
    assert ok and serial["kl"] == min(ok) and serial["success"]
    ipopt = o.solve_multistart(problem, starts=3, verify=False, workers=1)
    assert abs(serial["kl"] - ipopt.kl) < 1e-6


def test_config_solver_routes_solve_and_multistart(cohort, ocp):
    """OCPConfig(solver=...): "fatrop" solves the default structure with fatrop (to Ipopt's optimum),
    refuses another structure naming what it lacks; "auto" falls back to Ipopt there."""
    problem = _problems(cohort)["cohort"]
    ref = ocp.solve(problem, verify=False)
    assert ref.extra["solver"] == "ipopt"
    fo = StandupOCP(OCPConfig(solver="fatrop"))
    res = fo.solve(problem, verify=False)
    assert res.extra["solver"] == "fatrop" and res.success and abs(res.kl - ref.kl) < 1e-6
    ms = fo.solve_multistart(problem, starts=2, verify=False, workers=1)
    assert ms.extra["solver"] == "fatrop" and len(ms.extra["multistart"]) == 2 and ms.kl <= res.kl + 1e-9
    with pytest.raises(ProblemError, match="solver 'fatrop' takes the default structure only.*the chair model"):
        StandupOCP(OCPConfig(solver="fatrop", chair=True, n_intervals=20)).solve(problem, verify=False)
    auto = StandupOCP(OCPConfig(solver="auto", chair=True, n_intervals=20)).solve(problem, verify=False)
    assert auto.success and auto.extra["solver"] == "ipopt"
    with pytest.raises(ValueError, match="solver = 'knitro'"):
        OCPConfig(solver="knitro")
