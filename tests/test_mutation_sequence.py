"""Mesh sequencing (ocp/fatrop.py: _coarse_solver, _sequenced, _refine, _refined, _with_sequence and
solve / solve_multistart's use of them): the cases mutation testing found untested (docs/testing.md,
"Mutation testing").

References are not the code under test: the coarse grid's own plain cold solve (a separate OCP of
those intervals and that tolerance), the fine grid's plain cold solve, hand-computed numbers and
lines in s, and a fault planted by hand where no problem makes a grid fail.  Small grids (20
intervals, coarse 5) keep the file fast."""
from __future__ import annotations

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
    return StandupOCP(OCPConfig(**{"n_intervals": N, "solver": "riccati", **kw}))


@pytest.fixture(scope="module")
def plain(problem):
    """The fine grid's plain cold solve and the coarse grid's (5 intervals at its tolerance 1e-4)."""
    fine = _ocp().solve(problem, verify=False)
    coarse = _ocp(n_intervals=NC, tol=1e-4).solve(problem, verify=False)
    assert fine.success and coarse.success
    return fine, coarse


def test_the_record_is_the_coarse_grids_own_solve(problem, plain):
    """The coarse grid solved as a plain OCP of 5 intervals at tol max(1e-8, 1e-4) from its own
    minimum-jerk guess: the record's iterations and evaluations are that solve's; the result's count
    both grids' (the fine grid's warm solve: at least one iteration, fewer than a cold solve's)."""
    fine, coarse = plain
    r = _ocp(coarse_intervals=NC).solve(problem, verify=False)
    seq = r.extra["sequence"]
    assert set(seq) == {"intervals", "iterations", "success", "nfev", "core_time"}
    assert seq["intervals"] == NC and seq["success"] is True
    assert seq["iterations"] == coarse.nit and seq["nfev"] == coarse.nfev
    assert type(seq["iterations"]) is int and type(seq["nfev"]) is int and 0 < seq["core_time"] < 1.0
    assert 1 <= r.nit - seq["iterations"] < fine.nit and r.nfev - seq["nfev"] >= r.nit - seq["iterations"]
    assert r.success and abs(r.kl - fine.kl) < 1e-6


def test_an_explicit_minimum_jerk_guess_sequences_as_no_guess(problem):
    """The fine grid's minimum-jerk guess given as initial_guess is restricted to the coarse nodes
    (every 4th fine node here): the coarse grid starts where it starts with no guess, the same solve."""
    o = _ocp(coarse_intervals=NC)
    a = o.solve(problem, verify=False)
    b = o.solve(problem, verify=False, initial_guess=o.initial_guess(problem))
    assert a.extra["sequence"]["iterations"] == b.extra["sequence"]["iterations"]
    assert a.nit == b.nit and a.nfev == b.nfev and abs(a.kl - b.kl) < 1e-12


def test_the_coarse_solver_is_built_once_at_the_coarse_tolerance(problem):
    from ocp.fatrop import FatropOCP, fatrop_for
    fo = fatrop_for(_ocp(coarse_intervals=NC), problem, "riccati")
    fc = fo._coarse_solver(problem)
    assert fc is fo._coarse_solver(problem) and fc.backend == "riccati"
    assert fc._N == NC and fc.ocp.config.n_intervals == NC and fc.ocp.config.coarse_intervals == 0
    assert fc.ocp.config.tol == 1e-4 and fc.options["tol"] == 1e-4 and fc.options["max_iter"] == fo.options["max_iter"]
    loose = fatrop_for(_ocp(coarse_intervals=NC, tol=1e-3), problem, "riccati")._coarse_solver(problem)
    assert loose.options["tol"] == 1e-3 and loose.ocp.config.tol == 1e-3          # max(tol, 1e-4)
    assert fatrop_for(_ocp(), problem, "riccati")._coarse_solver(problem) is None   # coarse_intervals 0
    by_fatrop = FatropOCP(_ocp(coarse_intervals=NC))                               # fatrop does not sequence
    assert by_fatrop._coarse_solver(problem) is None and "sequence" not in by_fatrop.solve(problem)


def test_a_loose_fine_tolerance_stops_the_coarse_grid_at_an_acceptable_point(problem):
    """The coarse grid's acceptable test at 100 x the fine tolerance, at most 0.1, only where that is looser
    than its own tolerance max(tol, 1e-4): tol 1e-8 and 1e-6 leave it off; tol 1e-5 / 1e-4 / 1e-2 give
    1e-3 / 1e-2 / 0.1 (one acceptable point ends it); a user's own acceptable_tol is kept.  At tol 1e-4
    the sequenced solve stops its coarse grid earlier than a coarse solve to 1e-4 and ends where the
    plain solve at tol 1e-4 does, to that tolerance."""
    from ocp.fatrop import FatropOCP, fatrop_for

    def coarse_opts(tol, options=None):
        o = _ocp(coarse_intervals=NC, tol=tol)
        fo = FatropOCP(o, options=options, backend="riccati") if options else fatrop_for(o, problem, "riccati")
        return fo._coarse_solver(problem).options

    for tol in (1e-8, 1e-6):
        assert not coarse_opts(tol)["acceptable_tol"] and coarse_opts(tol)["acceptable_iter"] == 0
    for tol, acc in ((1e-5, 1e-3), (1e-4, 1e-2), (1e-2, 0.1)):
        got = coarse_opts(tol)
        assert got["acceptable_tol"] == pytest.approx(acc, rel=1e-12) and got["acceptable_iter"] == 1, tol
    assert coarse_opts(1e-4, {"acceptable_tol": 0.5, "acceptable_iter": 3})["acceptable_tol"] == 0.5
    plain4 = _ocp(tol=1e-4).solve(problem, verify=False)
    coarse4 = _ocp(n_intervals=NC, tol=1e-4).solve(problem, verify=False)
    seq = _ocp(coarse_intervals=NC, tol=1e-4).solve(problem, verify=False)
    assert seq.success and plain4.success and coarse4.success
    assert seq.extra["sequence"]["iterations"] < coarse4.nit
    assert abs(seq.kl - plain4.kl) < 1e-4 * max(1.0, plain4.kl)


def test_no_coarse_grid_falls_back_with_the_reason(problem, plain, monkeypatch):
    """A coarse FatropOCP that cannot be built (planted: its constructor raises as a missing library
    does): the plain cold solve's answer, the record says why, once (the note is kept)."""
    import ocp.fatrop as fatrop
    fine, _ = plain
    fo = fatrop.fatrop_for(_ocp(coarse_intervals=NC), problem, "riccati")
    calls = []

    def no_library(*args, **kw):
        calls.append(1)
        raise RuntimeError("riccati: no library (planted)")

    monkeypatch.setattr(fatrop, "FatropOCP", no_library)
    for _ in range(2):
        out = fo.solve(problem)
        assert out["sequence"] == {"intervals": NC, "iterations": 0, "success": False, "nfev": 0, "core_time": 0.0,
                                   "fallback": "no coarse grid: riccati: no library (planted)"}
        assert out["success"] and out["iterations"] == fine.nit and out["nfev"] == fine.nfev
        assert abs(out["kl"] - fine.kl) < 1e-12
    assert len(calls) == 1
    ms = fo.solve_multistart(problem, starts=2, workers=1)
    assert all(m["sequence"]["fallback"].startswith("no coarse grid: ") for m in ms["multistart"])
    assert ms["multistart"][0]["iterations"] == fine.nit


def test_a_refined_solve_that_fails_falls_back_and_counts_both(problem, plain):
    """The fine grid's warm solve from the refined point stopped after one iteration (planted: its
    solver's max_iter 1): the plain cold solve's answer; the record names the refined solve's status,
    its iteration and evaluations are counted with the coarse grid's."""
    from ocp.fatrop import fatrop_for
    from ocp.riccati import mu_floor
    fine, coarse = plain
    fo = fatrop_for(_ocp(coarse_intervals=NC), problem, "riccati")
    fo._refined_solver = fo._make_solver("planted", {"mu_init": mu_floor(fo.options), "max_iter": 1})
    out = fo.solve(problem)
    seq = out["sequence"]
    assert seq["fallback"] == "the refined warm solve: Maximum_Iterations_Exceeded"
    assert seq["fine_iterations_failed"] == 1 and seq["success"] is True and seq["iterations"] == coarse.nit
    assert seq["nfev"] > coarse.nfev                                       # the failed solve's evaluations too
    assert out["success"] and abs(out["kl"] - fine.kl) < 1e-12
    assert out["iterations"] == fine.nit + coarse.nit + 1 and out["nfev"] == fine.nfev + seq["nfev"]


def test_with_sequence_adds_both_grids_by_hand():
    from ocp.fatrop import FatropOCP
    out = {"iterations": 5, "nfev": 7, "core_time": 0.5}
    info = {"iterations": 3, "nfev": 4, "core_time": 0.25, "fine_iterations_failed": 2}
    FatropOCP._with_sequence(None, out, info)
    assert out == {"iterations": 10, "nfev": 11, "core_time": 0.75, "sequence": info}
    out = {"iterations": 5, "nfev": 7, "core_time": 0.5}
    FatropOCP._with_sequence(None, out, {"iterations": 3, "nfev": 4, "core_time": 0.25})
    assert out["iterations"] == 8 and out["nfev"] == 11 and out["core_time"] == 0.75


def test_the_refined_solver_is_warm_at_the_barrier_floor(problem):
    from ocp.fatrop import fatrop_for
    from ocp.riccati import WARM_OPTIONS
    fo = fatrop_for(_ocp(coarse_intervals=NC), problem, "riccati")
    s = fo._refined()
    assert s is fo._refined() and s.warm
    assert s.options["mu_init"] == pytest.approx(1e-9, rel=1e-12)        # min(1e-8, 1e-4) / 10
    assert s.options["bound_push"] == WARM_OPTIONS["bound_push"] == 1e-8 and s.options["tol"] == 1e-8
    loose = fatrop_for(_ocp(coarse_intervals=NC, tol=1e-2), problem, "riccati")._refined()
    assert loose.options["mu_init"] == pytest.approx(1e-5, rel=1e-12)    # min(1e-2, 1e-4) / 10


def _lines(rng, rows):
    a, b = rng.normal(size=rows), rng.normal(size=rows)
    return lambda s: a[:, None] + b[:, None] * s[None, :]


def test_refine_follows_the_coarse_grid_it_is_given(problem):
    """_refine of lines in s from a 5-interval grid, then from a 4-interval one (its interpolation maps
    are made again): each fine point the lines at the fine places (as tests/test_riccati.py's
    test_refine_interpolates_states_and_scales_multipliers, at other grids)."""
    from ocp.fatrop import fatrop_for
    fo = fatrop_for(_ocp(coarse_intervals=NC), problem, "riccati")
    n = 3
    nx, nu, ng = 3 * n, n, n + 2
    rng = np.random.default_rng(5)
    X, LX, LU, G, Y = (_lines(rng, k) for k in (nx, nx, nu, nx, ng))

    def pack(k, clip_to=None):
        nodes = np.linspace(0, 1, k + 1)
        mids = (nodes[:-1] + nodes[1:]) / 2
        if clip_to is not None:
            mids = np.clip(mids, clip_to[0], clip_to[-1])
        xs, lx, lu, gap, y = X(nodes), LX(nodes), LU(mids), G(mids), Y(nodes)
        z = np.r_[np.vstack([xs[:, :k], xs[2 * n:, 1:]]).reshape(-1, order="F"), xs[:, k]]
        lam_x = np.r_[np.vstack([lx[:, :k], lu]).reshape(-1, order="F"), lx[:, k]]
        lam_g = np.r_[np.vstack([gap, y[:, :k]]).reshape(-1, order="F"), y[:, k]]
        return z, lam_x, lam_g

    for nc in (5, 4, 5):
        zc, lxc, lgc = pack(nc)
        mc = (np.linspace(0, 1, nc + 1)[:-1] + np.linspace(0, 1, nc + 1)[1:]) / 2
        ze, lxe, lge = pack(N, clip_to=mc)
        r = nc / N
        z, lam_x, lam_g = fo._refine({"x": zc, "lam_x": lxc, "lam_g": lgc}, nc)
        np.testing.assert_allclose(z, ze, atol=1e-12)
        np.testing.assert_allclose(lam_x, lxe * r, atol=1e-12)
        blocks = lge[:N * (nx + ng)].reshape(nx + ng, N, order="F").copy()
        blocks[2 * n:] *= r
        np.testing.assert_allclose(lam_g, np.r_[blocks.reshape(-1, order="F"), lge[N * (nx + ng):] * r], atol=1e-12)


def test_multistart_returns_the_successful_start_of_lowest_kl(problem):
    """Each start's entry (sequenced), the best the successful start of lowest KL, its index and the
    thread count (at most the starts)."""
    o = _ocp(coarse_intervals=NC)
    r = o.solve_multistart(problem, starts=3, workers=8, verify=False)
    ms = r.extra["multistart"]
    ok = [m for m in ms if m["success"]]
    best = min(ok, key=lambda m: m["kl"])
    assert abs(r.kl - best["kl"]) < 1e-12 and r.extra["multistart_best_start"] == best["start"]
    assert r.extra["multistart_workers"] == 3 and [m["start"] for m in ms] == [0, 1, 2]
    assert all(m["sequence"]["intervals"] == NC and m["sequence"]["success"] for m in ms)
    assert r.extra["sequence"] == ms[best["start"]]["sequence"]


def test_coarse_intervals_problem_by_hand():
    """ocp.coarse_intervals_problem, the one rule OCPConfig and the TOML check call: its exact answers."""
    from ocp import coarse_intervals_problem as why
    assert why(0, 100, "ipopt", "hermite_simpson") is None                 # off: any solver, any transcription
    assert why(2, 100, "riccati", "trapezoidal") is None and why(99, 100, "auto", "trapezoidal") is None
    for bad, n in ((1, 100), (100, 100), (-1, 100), (True, 100), (False, 100), (2.5, 100), (None, 100), (20, 20),
                   ("25", 100), (1, 20)):
        assert why(bad, n, "riccati", "trapezoidal") == \
            f"need 0 (off) or an integer in [2, n_intervals = {n}) (a coarser grid)", bad
    for solver, transcription in (("ipopt", "trapezoidal"), ("fatrop", "trapezoidal"), ("riccati", "hermite_simpson"),
                                  ("auto", "hermite_simpson")):
        assert why(25, 100, solver, transcription) == (
            f"mesh sequencing is riccati's, on the trapezoidal rule (got solver {solver!r}, transcription "
            f"{transcription!r}; use coarse_intervals = 0)")
    assert why(1, 100, "ipopt", "hermite_simpson").startswith("need 0 (off)")   # the range is checked first


def test_multistart_refuses_bad_counts_and_runs_on_fatrop_too(problem, plain):
    """FatropOCP.solve_multistart's own checks (StandupOCP hands the stage-wise solvers its workers
    unchecked); fatrop's branch (its worker solvers on threads): each start as riccati's, the same optimum."""
    from ocp.fatrop import FatropOCP, fatrop_for
    fine, _ = plain
    fo = fatrop_for(_ocp(coarse_intervals=NC), problem, "riccati")
    for workers in (-1, 1.5, None):
        with pytest.raises(ValueError) as exc:
            fo.solve_multistart(problem, starts=2, workers=workers)
        assert str(exc.value) == f"workers = {workers!r}: need an integer >= 0 (0: one per CPU core)"
    for starts in (0, 2.0):
        with pytest.raises(ValueError) as exc:
            fo.solve_multistart(problem, starts=starts)
        assert str(exc.value) == f"starts = {starts!r}: need an integer >= 1"
    import time
    ft = FatropOCP(_ocp())
    t0 = time.perf_counter()
    ms = ft.solve_multistart(problem, starts=2, workers=2)
    assert 0 < ms["wall_time"] <= time.perf_counter() - t0                  # the whole call's, measured around it
    assert ms["success"] and ms["multistart_workers"] == 2 and len(ms["multistart"]) == 2
    assert abs(ms["multistart"][0]["kl"] - fine.kl) < 1e-6 and "sequence" not in ms


def test_multistart_with_no_success_returns_the_first_start(problem):
    """"else the first start's": max_iter 0 (no start succeeds), and a single start; the default workers."""
    from ocp.fatrop import fatrop_for
    none = fatrop_for(_ocp(max_iter=0), problem, "riccati").solve_multistart(problem, starts=3, workers=1)
    assert not none["success"] and none["multistart_best_start"] == 0
    assert [m["success"] for m in none["multistart"]] == [False] * 3
    import os
    by_default = fatrop_for(_ocp(max_iter=0), problem, "riccati").solve_multistart(problem, starts=3)
    assert by_default["multistart_workers"] == min(3, os.cpu_count())        # workers 0: one per CPU core
    one = fatrop_for(_ocp(), problem, "riccati").solve_multistart(problem, starts=1, workers=0)
    assert one["success"] and one["multistart_best_start"] == 0 and one["multistart_workers"] == 1


def test_the_fine_solve_starts_from_the_coarse_primal_dual_point(problem, plain):
    """The refined solver is handed the coarse solution's multipliers (both kinds, this grid's sizes,
    not zeros) and, from them, needs well under the plain cold solve's iterations (here 7 of 16;
    without the multipliers it needed 15)."""
    from ocp.fatrop import fatrop_for
    fine, _ = plain
    fo = fatrop_for(_ocp(coarse_intervals=NC), problem, "riccati")
    s = fo._refined()
    seen = []

    def spy(x0s, **kw):
        seen.append(kw)
        return type(s).solve_batch(s, x0s, **kw)

    s.solve_batch = spy
    try:
        out = fo.solve(problem)
    finally:
        del s.solve_batch
    (kw,) = seen
    for key, size in (("lam_x0s", s.nw), ("lam_g0s", s.nr)):
        (lam,) = kw[key]
        assert lam.shape == (size,) and np.all(np.isfinite(lam)) and np.max(np.abs(lam)) > 1e-3, key
    assert out["success"] and "fallback" not in out["sequence"]
    assert out["iterations"] - out["sequence"]["iterations"] <= fine.nit - 5
