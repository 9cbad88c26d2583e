"""Probe9: a hostile probe of the riccati solve path's changes of 2026-12-15 (mesh sequencing,
``OCPConfig.coarse_intervals``; the trapezoidal stage functions' step h = T / N; the core's barrier
floor min(tol, 1e-4) / 10).

Its eight findings (strict xfails when written) were fixed the same day; the cases now guard the
fixes and what a change of that code could plausibly break.  References: Ipopt on
StandupOCP (an independent solver), a fresh OCP object (no state carried over), hand-computed
numbers.  Small grids (20 intervals, coarse 5) keep the file fast."""
from __future__ import annotations

import dataclasses
import threading

import numpy as np
import pytest

from ocp.cache import compiler

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler: the riccati solver is compiled C")

N, NC = 20, 5


@pytest.fixture(scope="module")
def problem(default_problem):
    return default_problem


def _ocp(**kw):
    from ocp.collocation import OCPConfig, StandupOCP
    return StandupOCP(OCPConfig(**{"n_intervals": N, **kw}))


@pytest.fixture(scope="module")
def ipopt_kl(problem):
    r = _ocp().solve(problem, verify=False)
    assert r.success
    return r.kl


def _variants(p):
    """Problems of one structure that a sequenced OCP's coarse grid must follow (each its own numbers)."""
    return {"T2.5": dataclasses.replace(p, duration=2.5), "u0.9": dataclasses.replace(p, u_max=p.u_max * 0.9),
            "seat0.35": dataclasses.replace(p, seat_off=0.35), "default": p}


# ---- mesh sequencing: no state of one problem leaks into another -----------------------------------
def test_one_sequenced_ocp_solves_each_problem_as_a_fresh_one_does(problem):
    """One sequenced OCP solving a run of problems (duration, torque limits, seat-off, back to the
    first): each answer is the one a fresh sequenced OCP gives for that problem alone (the coarse
    FatropOCP and its problem cache are kept per fine FatropOCP: a stale coarse start would differ)."""
    kept = _ocp(solver="riccati", coarse_intervals=NC)
    for name, q in [("default", problem), *_variants(problem).items()]:
        a = kept.solve(q, verify=False)
        b = _ocp(solver="riccati", coarse_intervals=NC).solve(q, verify=False)
        assert a.success and b.success, name
        assert a.extra["sequence"]["success"] and "fallback" not in a.extra["sequence"], (name, a.extra["sequence"])
        assert abs(a.kl - b.kl) < 1e-12 and a.nit == b.nit, (name, a.kl, b.kl, a.nit, b.nit)


def test_two_threads_on_one_sequenced_ocp_get_their_own_answers(problem):
    """Two threads solving different problems on the SAME sequenced OCP, its coarse grid not built yet:
    each gets what a serial solve of its problem gives."""
    qs = [problem, _variants(problem)["T2.5"]]
    ref = [_ocp(solver="riccati", coarse_intervals=NC).solve(q, verify=False).kl for q in qs]
    shared = _ocp(solver="riccati", coarse_intervals=NC)
    got, errors = [[], []], []

    def run(i):
        try:
            for _ in range(3):
                got[i].append(shared.solve(qs[i], verify=False).kl)
        except Exception as exc:            # noqa: BLE001 - reported below
            errors.append(repr(exc))
    threads = [threading.Thread(target=run, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    for i in range(2):
        assert len(got[i]) == 3 and max(abs(k - ref[i]) for k in got[i]) < 1e-12, (got[i], ref[i])


def test_switching_models_on_one_sequenced_ocp(problem):
    """One sequenced OCP (lifted=False, so hoap3seg's structure is riccati's too) switching between two
    models' problems (StandupOCP._select): each model's answer is a fresh OCP's, its own coarse grid."""
    from derive import Model
    from ocp.problem import hoap3_problem
    seg = hoap3_problem(problem.target_s, problem.target, model=Model.load("hoap3seg"))
    kept = _ocp(solver="riccati", coarse_intervals=NC, lifted=False)
    ref = {q.model.name: _ocp(solver="riccati", coarse_intervals=NC, lifted=False).solve(q, verify=False)
           for q in (problem, seg)}
    for q in (problem, seg, problem, seg):
        r = kept.solve(q, verify=False)
        want = ref[q.model.name]
        assert r.success and r.extra["solver"] == "riccati" and "fallback" not in r.extra["sequence"]
        assert abs(r.kl - want.kl) < 1e-12 and r.nit == want.nit, (q.model.name, r.kl, want.kl)


def test_multistart_sequences_or_refuses(problem):
    """The good behaviour: each start sequenced (recorded), or coarse_intervals refused with starts > 1."""
    o = _ocp(solver="riccati", coarse_intervals=NC)
    try:
        r = o.solve_multistart(problem, starts=2, verify=False)
    except ValueError as exc:
        assert "coarse_intervals" in str(exc)
        return
    assert r.success and ("sequence" in r.extra or all("sequence" in m for m in r.extra["multistart"]))


def test_the_run_record_says_what_the_sequencing_did(problem):
    r = _ocp(solver="riccati", coarse_intervals=2).solve(problem, verify=False)      # 2: always falls back
    assert r.extra["sequence"]["fallback"].startswith("the coarse grid's solve")
    summary = r.summary()
    assert any(k.startswith("sequence") for k in summary), sorted(summary)


def test_warm_starts_after_a_sequenced_solve(problem):
    """warm_start=True and warm_start=result.extra["w"] after a sequenced cold solve: the fine grid's
    own primal-dual point (not a coarse one): the same optimum in a few iterations, no sequencing."""
    o = _ocp(solver="riccati", coarse_intervals=NC)
    cold = o.solve(problem, verify=False)
    for warm in (True, cold.extra["w"]):
        r = o.solve(problem, warm_start=warm, verify=False)
        assert r.success and abs(r.kl - cold.kl) < 1e-8 and r.nit <= 3 and "sequence" not in r.extra, r.nit


def test_a_bad_initial_guess_is_refused_before_the_coarse_grid(problem):
    """The guess is restricted to the coarse grid by interpolation: a NaN or a guess of the coarse
    grid's size must be refused by the OCP's own check (naming initial_guess), not interpolated."""
    o = _ocp(solver="riccati", coarse_intervals=NC)
    g = o.initial_guess(problem)
    g[5] = np.nan
    with pytest.raises(ValueError, match="initial_guess has 1 non-finite"):
        o.solve(problem, initial_guess=g)
    small = _ocp(n_intervals=NC, solver="riccati").initial_guess(problem)
    with pytest.raises(ValueError, match="initial_guess has"):
        o.solve(problem, initial_guess=small)


@pytest.mark.parametrize("nc", [7, 19])
def test_odd_ratios_reach_ipopts_optimum(problem, ipopt_kl, nc):
    """Coarse grids that do not divide the fine one (20 / 7) and one interval short of it (19: the
    intervals' midpoints extrapolated at both ends): Ipopt's optimum, verified."""
    r = _ocp(solver="riccati", coarse_intervals=nc).solve(problem)
    assert r.success and r.extra["sequence"]["success"] and "fallback" not in r.extra["sequence"]
    assert abs(r.kl - ipopt_kl) < 1e-6 and not r.extra.get("violations")


def test_hermite_simpson_with_coarse_intervals_is_refused_or_recorded(problem):
    """Docs and OCPConfig say mesh sequencing is riccati + trapezoidal.  The good behaviour: either
    OCPConfig refuses (naming coarse_intervals) or the result says why it did not sequence."""
    try:
        o = _ocp(n_intervals=6, transcription="hermite_simpson", solver="riccati", coarse_intervals=3)
    except ValueError as exc:
        assert "coarse_intervals" in str(exc)
        return
    r = o.solve(problem, verify=False)
    assert "sequence" in r.extra, "coarse_intervals = 3 was ignored without a word"


def test_toml_refuses_coarse_intervals_with_hermite_simpson():
    from standup.config import ConfigError, load_config
    import tempfile
    from pathlib import Path
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "c.toml"
        f.write_text('[ocp]\nsolver = "riccati"\ntranscription = "hermite_simpson"\ncoarse_intervals = 25\n'
                     '[deploy]\nchair_model = false\n')
        with pytest.raises(ConfigError, match="coarse_intervals"):
            load_config(f)


@pytest.mark.parametrize("solver", ["ipopt", "fatrop"])
def test_ocpconfig_refuses_coarse_intervals_for_a_solver_that_does_not_sequence(solver):
    from ocp.collocation import OCPConfig
    with pytest.raises(ValueError, match="coarse_intervals"):
        OCPConfig(n_intervals=N, solver=solver, coarse_intervals=NC)


def test_the_coarse_grid_takes_the_fine_solvers_options(problem):
    """FatropOCP(..., options={"max_iter": 0}) on a sequenced OCP: no iteration anywhere (the plain
    cold solve with max_iter 0 runs none)."""
    from ocp.fatrop import FatropOCP
    fo = FatropOCP(_ocp(solver="riccati", coarse_intervals=NC), backend="riccati", options={"max_iter": 0},
                   compiled="yes")
    out = fo.solve(problem)
    assert out["iterations"] == 0, out.get("sequence")


# ---- the riccati options at their edges ----------------------------------------------------------
def _fo(tol=1e-8, **options):
    from ocp.fatrop import FatropOCP
    return FatropOCP(_ocp(tol=tol), backend="riccati", options=options, compiled="yes")


@pytest.mark.parametrize("options", [{"bound_push": 0.5}, {"fixed_penalty": 1e12}, {"bound_relax_factor": 0.0},
                                     {"mult_bound_push": 1e9}, {"mu_min": 1e-12}])
def test_options_at_their_edges_still_reach_ipopts_optimum(problem, ipopt_kl, options):
    fo = _fo(**options)
    r = fo.to_result(problem, fo.solve(problem), verify=True)
    assert r.success and abs(r.kl - ipopt_kl) < 1e-6 and not r.extra.get("violations"), r.message


@pytest.mark.parametrize("options, status", [({"max_iter": 0}, "Maximum_Iterations_Exceeded"),
                                             ({"max_iter": 1}, "Maximum_Iterations_Exceeded")])
def test_options_that_stop_early_say_so(problem, options, status):
    """A stop short of convergence is a clear status and never a successful result."""
    fo = _fo(**options)
    r = fo.to_result(problem, fo.solve(problem), verify=True)
    assert r.status == status and not r.success


def test_an_acceptable_stop_is_a_success_only_where_it_verifies(problem):
    """Solved_To_Acceptable_Level counts as the solver's success (as CasADi counts Ipopt's), and the
    result's success still needs the verification: no violation past 1e-6 between the nodes."""
    fo = _fo(acceptable_tol=1e6, acceptable_iter=1)
    out = fo.solve(problem)
    r = fo.to_result(problem, out, verify=True)
    assert r.status == "Solved_To_Acceptable_Level" and out["success"]
    assert r.success == (r.max_violation <= 1e-6)
    assert r.nit < _fo().solve(problem)["iterations"]           # it stopped early


@pytest.mark.parametrize("tol", [0.5, 1e-3])
def test_a_loose_tolerance_converges_when_sequenced(problem, tol):
    """The barrier floor min(tol, 1e-4) / 10 on both grids (the coarse at max(tol, 1e-4), the fine's
    warm start at the floor): success, no violation, the coarse grid's solve succeeded."""
    r = _ocp(solver="riccati", tol=tol, coarse_intervals=NC).solve(problem)
    assert r.success and r.extra["sequence"]["success"] and "fallback" not in r.extra["sequence"]
    assert not r.extra.get("violations")


def test_max_iter_0_when_sequenced_is_a_clear_failure(problem):
    r = _ocp(solver="riccati", max_iter=0, coarse_intervals=NC).solve(problem)
    assert not r.success and r.status == "Maximum_Iterations_Exceeded" and r.nit == 0
    assert r.extra["sequence"]["fallback"] == "the coarse grid's solve: Maximum_Iterations_Exceeded"


@pytest.mark.parametrize("tol, mu_min", [(1e-8, 1e-3), (1e-10, 1e-9)])
def test_an_unreachable_mu_min_is_refused_or_converges(problem, tol, mu_min):
    try:
        fo = _fo(tol=tol, mu_min=mu_min)
    except ValueError as exc:
        assert "mu_min" in str(exc)
        return
    out = fo.solve(problem)
    assert out["success"], out["status"]


def test_mu_init_below_the_floor(problem):
    try:
        fo = _fo(mu_init=1e-12, mu_min=1e-9)
    except ValueError as exc:
        assert "mu_init" in str(exc)
        return
    out = fo.solve(problem)
    assert fo.solver.stats()["mu"] >= 1e-9
    r = fo.to_result(problem, out, verify=True)
    assert r.success, r.message


@pytest.mark.parametrize("tol", [1e-10, 1e-12])
def test_a_tight_tolerance_succeeds_as_ipopt_does(problem, tol):
    ip = _ocp(tol=tol).solve(problem)
    assert ip.success
    r = _ocp(solver="riccati", tol=tol).solve(problem)
    assert r.success and abs(r.kl - ip.kl) < 1e-8, r.message


# ---- the step h = T / N as the last global parameter ---------------------------------------------
def test_stage_function_takes_the_step_and_one_library_serves_every_grid(problem):
    """The trapezoidal stage function's last global parameter is the step h (hand-computed gap:
    theta'_1 = theta'_0 + h/2 (theta''_0 + u), theta_1 = theta_0 + h/2 (theta'_0 + theta'_1)); the
    riccati library of 20 and 13 intervals is one file, Hermite-Simpson's another."""
    from ocp.fatrop import fatrop_for, stage_functions
    o = _ocp(solver="riccati")
    stage, _ = stage_functions(o)
    n = o.model.n
    th, thd, a, u = np.array([0.1, -0.2, 0.3]), np.array([1.0, 2.0, -1.0]), np.array([3.0, -4.0, 5.0]), \
        np.array([-1.0, 0.5, 2.0])
    h = 0.07
    pg = np.r_[np.zeros(stage.size1_in(3) - 1), h]
    gap = np.asarray(stage(np.r_[th, thd, a], u, np.zeros(4), pg)[1]).ravel()
    thd1 = thd + h / 2 * (a + u)
    np.testing.assert_allclose(gap, np.r_[th + h / 2 * (thd + thd1), thd1, u], rtol=0, atol=1e-14)
    assert n == 3
    libs = [fatrop_for(_ocp(n_intervals=k, solver="riccati"), problem, "riccati")._library for k in (N, 13)]
    hs = fatrop_for(_ocp(n_intervals=6, transcription="hermite_simpson", solver="riccati"), problem,
                    "riccati")._library
    assert libs[0] == libs[1] and hs != libs[0]


@pytest.mark.parametrize("duration", [2.5, 4.0])
def test_stagewise_solvers_reach_ipopts_optimum_at_other_grids_and_durations(problem, duration):
    """fatrop (CasADi's virtual machine) and riccati on 13 intervals: Ipopt's optimum (the step
    T / N reaches both the same way)."""
    q = dataclasses.replace(problem, duration=duration)
    ip = _ocp(n_intervals=13).solve(q)
    assert ip.success
    for solver in ("fatrop", "riccati"):
        r = _ocp(n_intervals=13, solver=solver).solve(q)
        assert r.success and r.extra["solver"] == solver and abs(r.kl - ip.kl) < 1e-6, (solver, r.kl - ip.kl)
