"""Probe 15: today's changes attacked (solver "auto"'s Ipopt fallback, riccati's feasibility restoration,
mesh sequencing's acceptable coarse stop and refinement, FORCE_PLATFORM:ZERO).

Each test is a finding, fixed (the comment above it says what it was); references are computed independently of the code under test (a fresh OCP's
own solve, the returned rows' own maximum, the channels' truth as written)."""
from __future__ import annotations

import numpy as np
import pytest

from ocp.cache import compiler

needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler: the riccati solver is compiled C")


@pytest.fixture(scope="module")
def fast(default_problem):
    """The default problem in 0.5 s: riccati ends Line_Search_Failed, Ipopt solves it (test_auto_fallback)."""
    return default_problem.with_(duration=0.5)


# ---- solver "auto": the fallback to Ipopt -------------------------------------------------------------

@needs_cc
# fixed, was finding 1: after a fallback, warm_start=True starts riccati cold (its own last point, none), not from the OCP's last successful solution (Ipopt's), as documented
def test_a_warm_start_after_a_fallback_starts_from_ipopts_solution(fast):
    from ocp.collocation import OCPConfig, StandupOCP
    nxt = fast.with_(duration=0.52)
    o = StandupOCP.for_problem(fast, OCPConfig(solver="auto"))
    a = o.solve(fast, verify=False)
    assert a.success and a.extra["solver"] == "ipopt" and "fallback" in a.extra
    b = o.solve(nxt, warm_start=True, verify=False)
    # the reference: a fresh OCP warm-started from that same solution given explicitly
    ref = StandupOCP.for_problem(fast, OCPConfig(solver="auto")).solve(nxt, warm_start=a.extra["w"], verify=False)
    assert ref.success and ref.extra["solver"] == "riccati"
    assert b.success and b.extra["solver"] == "riccati"
    assert b.nit == ref.nit and b.kl == pytest.approx(ref.kl, rel=1e-9, abs=1e-12)


@needs_cc
def test_a_successful_riccati_solve_is_the_next_ipopt_fallbacks_warm_start(default_problem, fast):
    """Finding 1's other half: under "auto", riccati solves the default problem; a warm start of the 0.5 s
    problem that riccati cannot solve goes to Ipopt from that solution (warm_start=True: the last successful
    one), as a fresh OCP given it explicitly does."""
    from ocp.collocation import OCPConfig, StandupOCP
    o = StandupOCP.for_problem(fast, OCPConfig(solver="auto"))
    a = o.solve(default_problem, verify=False)
    assert a.success and a.extra["solver"] == "riccati"
    b = o.solve(fast, warm_start=True, verify=False)
    ref = StandupOCP.for_problem(fast, OCPConfig(solver="auto")).solve(fast, warm_start=a.extra["w"], verify=False)
    assert b.extra["solver"] == ref.extra["solver"] and b.success == ref.success
    assert b.nit == ref.nit and b.kl == pytest.approx(ref.kl, rel=1e-9, abs=1e-12)


@needs_cc
# fixed, was finding 2: the solve's step line says 'solved by Ipopt' when Ipopt failed too
def test_the_step_line_does_not_say_solved_when_ipopt_failed_too(fast):
    from ocp.collocation import OCPConfig, StandupOCP
    from standup.pipeline import _fallback_text
    r = StandupOCP.for_problem(fast, OCPConfig(solver="auto", max_iter=3)).solve(fast, verify=False)
    assert not r.success and r.extra["solver"] == "ipopt" and r.extra["fallback"]["solver"] == "riccati"
    said = _fallback_text(r)
    assert "solved by" not in said and "Ipopt" in said and "failed" in said, said


@needs_cc
# fixed, was finding 3: results.json's OCP summary (StandupResult.summary) drops extra['fallback'] (a dict): a run's record does not say riccati failed and Ipopt took over
def test_the_summary_records_the_fallback(fast):
    from ocp.collocation import OCPConfig, StandupOCP
    r = StandupOCP.for_problem(fast, OCPConfig(solver="auto")).solve(fast, verify=False)
    fb = r.extra["fallback"]
    s = r.summary()
    assert s["solver"] == "ipopt"
    assert s["fallback_solver"] == "riccati" and s["fallback_status"] == fb["status"]
    assert s["fallback_wall_time_s"] == fb["wall_time_s"]
    import json
    json.dumps(s)                                          # results.json takes it


# ---- riccati's restoration phase ------------------------------------------------------------------------

@needs_cc
# fixed, was finding 4: after a failed (or cut off) restoration, stats inf_pr is the point's where the restoration began, not the point returned
@pytest.mark.parametrize("max_iter", [8, 15, 3000])
def test_inf_pr_after_a_restoration_is_the_returned_points(max_iter):
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).parent))
    from test_probe13 import StageOCP
    from test_riccati_edges import _unreachable_end
    prob = _unreachable_end()
    o = StageOCP(prob[0].stage, prob[0].terminal, prob[0].N, options={"max_iter": max_iter})
    r = o.solve(*prob[1:])
    assert r["stats"]["n_restoration"] >= 1 and not r["success"], r["status"]
    worst = np.max(np.abs(r["g"][o.solver._gap_rows]))      # no path rows here: the gaps' largest
    assert abs(r["stats"]["inf_pr"] - worst) <= 1e-6 * max(1.0, worst), (r["stats"]["inf_pr"], worst)


# ---- FORCE_PLATFORM:ZERO with a NaN sample ------------------------------------------------------------------

def _zero_file_with_nan(path, nan_at):
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).parent))
    from humans.synthetic import synthetic_forces, synthetic_pendulum_trials
    from test_c3d_spec import _OFFSET, _fp
    from test_probe11 import SUBJ, Z_DOWN, _at, _corners, _lab, _plate, _write_c3d
    single = synthetic_pendulum_trials(SUBJ.id, 1, np.random.default_rng(7))[0]
    rate = 100.0
    t, q = _at(single, rate)
    labels, xyz = _lab(q)
    F, P = synthetic_forces(SUBJ, t, q)
    F[:10] = 0.0
    centre, origin = np.array([100.0, 0.0, 0.0]), (0.5, -0.3, -40.0)
    analog = _plate(F, P, t, rate, centre, Z_DOWN, origin, 1) + _OFFSET[:, None]
    analog[nan_at] = np.nan
    _write_c3d(path, labels, xyz * 1e3, rate, analog=analog, plates=_fp(6, _corners(centre, Z_DOWN), origin, zero=(1, 10)))
    return F


# fixed, was finding 5: one NaN analog sample inside the ZERO frames makes the baseline NaN: the offset is kept and the note calls it a load of 'nan N (>= 20 N)'
def test_a_nan_sample_in_the_zero_frames_leaves_the_others_to_make_the_baseline(tmp_path):
    from humans.c3d import read_markers
    F = _zero_file_with_nan(tmp_path / "P1_01.c3d", (2, 3))      # Fz's 4th sample (frame 4)
    md = read_markers(tmp_path / "P1_01.c3d")
    assert not any("nan N" in n for n in md.notes), md.notes
    f = md.forces.force
    ok = np.all(np.isfinite(f), axis=1)
    ok[3] = False                                                 # the frame of the NaN sample aside
    np.testing.assert_allclose(f[ok], F[ok], atol=1e-3)          # the offset removed: the truth


# fixed, was finding 5 (b): a plate channel with no finite sample in the ZERO frames is said as a load of 'nan N', not as a baseline that cannot be computed
def test_a_channel_with_no_finite_sample_in_the_zero_frames_is_said_so(tmp_path):
    from humans.c3d import read_markers
    _zero_file_with_nan(tmp_path / "P1_01.c3d", (2, slice(0, 10)))
    md = read_markers(tmp_path / "P1_01.c3d")
    said = [n for n in md.notes if "ZERO" in n]
    assert said and not any("nan N" in n or "a load" in n for n in said), said
    assert any("no finite" in n and "not subtracted" in n for n in said), said
