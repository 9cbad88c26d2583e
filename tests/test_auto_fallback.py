"""solver "auto": riccati where the structure allows, and Ipopt (with its restoration phase) where a
riccati solve fails; the result says so in ``extra["fallback"]``.  The case: the default problem in
0.5 s, which riccati ends Line_Search_Failed (no restoration phase) and Ipopt solves from the same
minimum-jerk guess."""
from __future__ import annotations

import pytest

from ocp.collocation import OCPConfig, StandupOCP


@pytest.fixture(scope="module")
def fast(default_problem):
    return default_problem.with_(duration=0.5)


def test_a_failed_riccati_solve_is_resolved_by_ipopt_under_auto(fast):
    riccati = StandupOCP.for_problem(fast, OCPConfig(solver="riccati")).solve(fast, verify=False)
    assert not riccati.success and riccati.status.startswith("Line_Search_Failed")
    assert "fallback" not in riccati.extra                      # "riccati" asked for riccati only
    ipopt = StandupOCP.for_problem(fast, OCPConfig(solver="ipopt")).solve(fast, verify=False)
    assert ipopt.success
    auto = StandupOCP.for_problem(fast, OCPConfig(solver="auto")).solve(fast, verify=False)
    assert auto.success and auto.extra["solver"] == "ipopt"
    fb = auto.extra["fallback"]
    assert fb["solver"] == "riccati" and fb["status"] == riccati.status and fb["wall_time_s"] > 0
    assert auto.kl == pytest.approx(ipopt.kl, rel=1e-9, abs=1e-12)   # Ipopt's solve, from the same guess
    assert auto.nit == ipopt.nit
    assert auto.wall_time >= fb["wall_time_s"]                  # the failed attempt counts in the wall time


def test_auto_keeps_a_successful_riccati_solve(default_problem):
    auto = StandupOCP.for_problem(default_problem, OCPConfig(solver="auto")).solve(default_problem, verify=False)
    assert auto.success and auto.extra["solver"] == "riccati" and "fallback" not in auto.extra


def test_auto_multistart_falls_back_when_no_riccati_start_succeeds(fast):
    o = StandupOCP.for_problem(fast, OCPConfig(solver="auto"))
    # one start (the minimum-jerk guess): riccati's second start happens to solve this problem
    ms = o.solve_multistart(fast, starts=1, verify=False, workers=1)
    ric = StandupOCP.for_problem(fast, OCPConfig(solver="riccati")).solve_multistart(fast, starts=1, verify=False,
                                                                                    workers=1)
    assert not ric.success and "fallback" not in ric.extra
    assert ms.success and ms.extra["solver"] == "ipopt" and ms.extra["fallback"]["solver"] == "riccati"
    assert ms.extra["fallback"]["status"] == ric.status and len(ms.extra["multistart"]) == 1


def test_the_solve_step_line_says_ipopt_took_over():
    from types import SimpleNamespace

    from standup.pipeline import _fallback_text
    res = SimpleNamespace(success=True, extra={"fallback": {"solver": "riccati", "status": "Line_Search_Failed (no acceptable step)",
                                              "message": "", "wall_time_s": 0.0421}})
    assert _fallback_text(res) == "; solved by Ipopt after riccati failed (Line_Search_Failed, 0.042 s)"
    assert _fallback_text(SimpleNamespace(extra={})) == ""


def test_auto_verifies_the_result_it_returns_only(fast, default_problem, monkeypatch):
    """verify=True: the riccati result that Ipopt replaces is not verified (10-20 ms for nothing); the one
    returned is, whichever solver made it."""
    calls = []
    real = StandupOCP.verify

    def counting(self, problem, res, *a, **k):
        calls.append(res.extra.get("solver"))
        return real(self, problem, res, *a, **k)
    monkeypatch.setattr(StandupOCP, "verify", counting)
    o = StandupOCP.for_problem(fast, OCPConfig(solver="auto"))
    res = o.solve(fast)
    assert res.success and res.extra["solver"] == "ipopt" and calls == ["ipopt"]
    assert "fine_grid_max_violation" in res.extra
    calls.clear()
    ok = o.solve(default_problem)
    assert ok.extra["solver"] == "riccati" and calls == ["riccati"] and "fine_grid_max_violation" in ok.extra
