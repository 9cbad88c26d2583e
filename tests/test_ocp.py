"""The reward-matching OCP and the DE baseline on HOAP-3's real postures."""
import functools

import numpy as np
import pytest

from ocp.baseline import Baseline, BaselineConfig, solve_baseline
from ocp.collocation import OCPConfig, StandupOCP
from ocp.problem import ProblemError, hoap3_problem, relative_angles
from hoap3 import load_robot
from humans import build_cohort
from conftest import need_shared


@pytest.fixture(scope="module")
def target():
    return build_cohort(n_trials=5).target


@pytest.fixture(scope="module")
def problem(target):
    return hoap3_problem(target.s, target.mean)


@pytest.fixture(scope="module")
def ocp_trap():
    return StandupOCP(OCPConfig(n_intervals=60, transcription="trapezoidal"))


@pytest.fixture(scope="module")
def solved(ocp_trap, problem):
    return ocp_trap.solve(problem)


def test_default_postures_are_the_recorded_ones():
    from hoap3.files import read_sequence
    from ocp.problem import robot_postures
    seq = read_sequence(need_shared() / "data" / "hoap3" / "identification" / "levantate.csv")
    seated, standing = robot_postures(load_robot())
    assert seated == pytest.approx(seq.q[0], abs=1e-12) and standing == pytest.approx(seq.q[-1], abs=1e-12)


def test_solution_is_feasible_on_nodes_and_fine_grid(solved, problem):
    r = solved
    assert r.success, r.message
    assert r.max_violation == 0.0
    assert r.nit <= 60
    assert r.q[0] == pytest.approx(problem.q_start, abs=1e-9) and r.q[-1] == pytest.approx(problem.q_end, abs=1e-9)
    assert np.all(np.abs(r.u) <= problem.u_max * (1 + 1e-6))
    after = r.s >= problem.seat_off
    assert np.all((r.zmp[after] >= problem.support[0] - 1e-8) & (r.zmp[after] <= problem.support[1] + 1e-8))
    assert r.zmp[0] < problem.support[0]             # it really starts seated: ZMP behind the heel
    # between the nodes (10x finer grid, the transcription's own interpolants) the constraints hold to
    # 0.014 mm of ZMP / N m at N = 60 (8.8 at N = 30, 0.004 at N = 120): 0.1 leaves 7x
    assert r.extra["fine_grid_max_violation"] < 0.1
    # the 1 kHz PD + feed-forward re-simulation follows the plan within 0.0065 deg (0.0025 at N = 120)
    assert r.extra["tracking_drift_max_deg"] < 0.05
    # the nodal KL is a trapezoidal quadrature of the reward: O(h^2); measured +0.21 % at N = 60 (+1.06 %
    # at N = 30, +0.05 % at N = 120, a ratio ~4 per halving): 1 % is 5x the measured error
    assert r.extra["fine_grid_kl"] == pytest.approx(r.kl, rel=0.01)


def test_transcriptions_agree(problem, solved):
    hs = StandupOCP(OCPConfig(n_intervals=60, transcription="hermite_simpson")).solve(problem)
    assert hs.success
    # both discretise the same continuous problem and land on the same local optimum from the same
    # guess; the KLs differ by 0.2 % at N = 60 (3.8 % at N = 30, 0.04 % at N = 120: O(h^2)); 2 % is 10x
    assert hs.kl == pytest.approx(solved.kl, rel=0.02)
    # the angles need not agree (the problem is flat in directions the reward does not see); what the
    # objective determines, the reward profile, must: max difference 0.0014 at N = 60 (0.011 at N = 30,
    # 0.0004 at N = 120), a tenth of 0.01
    ri = np.interp(solved.s, hs.s, hs.reward)
    assert np.max(np.abs(ri - solved.reward)) < 0.01


def test_resolve_without_rebuild_with_warm_start(ocp_trap, problem, solved, target):
    solver = ocp_trap.solver
    other = problem.with_(target=np.clip(target.mean * 1.05, 1e-3, 1.0))
    warm = ocp_trap.solve(other, warm_start=solved.extra["w"], verify=False)
    cold = ocp_trap.solve(other, verify=False)
    assert ocp_trap.solver is solver
    assert warm.success and cold.success
    assert warm.nit < cold.nit
    assert warm.kl == pytest.approx(cold.kl, rel=0.05)
    tighter = ocp_trap.solve(problem.with_(u_max=np.array([8.0, 8.0, 5.5])), verify=False)
    assert tighter.success and np.all(np.abs(tighter.u) <= np.array([8.0, 8.0, 5.5]) * (1 + 1e-6))
    # (no ordering of the KLs: the problem is non-convex and each solve finds a local optimum)


def test_recovers_an_achievable_profile(ocp_trap, problem, solved):
    """Target = the reward profile of a feasible robot motion: the OCP must match it (KL ~ 0)."""
    own = problem.with_(target_s=solved.s, target=solved.reward)
    res = ocp_trap.solve(own, verify=False)
    # the regularisation keeps it off 0: measured KL 2.2 % of the original's, reward within 0.037
    assert res.success and res.kl < 0.05 * solved.kl
    assert np.max(np.abs(res.reward - solved.reward)) < 0.05


@pytest.mark.parametrize("change, words", [
    (dict(u_max=np.array([9.0, 5.0, 6.0])), "holding the seated (start) posture at rest needs knee torque"),
    (dict(support=(0.02, 0.068)), "standing (end) posture the ZMP"),
    (dict(q_end=np.radians([27.7, -17.6, 70.0])), "standing (end) posture violates the hip joint limit"),
])
def test_provably_infeasible_problems_name_the_constraint(ocp_trap, problem, change, words):
    with pytest.raises(ProblemError, match=words.replace("(", r"\(").replace(")", r"\)")):
        ocp_trap.solve(problem.with_(**change))


def test_infeasible_by_the_solver_is_reported_with_the_constraint(ocp_trap, problem):
    """Too short a rise for the torque limits: no precheck can tell; the solver's failure is named."""
    res = ocp_trap.solve(problem.with_(duration=0.25), verify=False)
    assert not res.success
    assert "cannot meet" in res.message or "stopped without converging" in res.message
    assert "Traceback" not in res.message and "EXIT" not in res.message


def test_baseline_rollout_speed_independent_and_feasible(problem):
    base = Baseline(problem)
    x = np.r_[relative_angles((problem.q_start + problem.q_end) / 2), 0.5]
    kl, viol = base.evaluate(x)
    ro = base.rollout(x)
    th, _, _ = base.reference(x)
    assert ro.status == 0 and np.degrees(np.max(np.abs(relative_angles(ro.q) - th))) < 1.0
    assert np.isfinite(kl) and viol.shape == (5,)


def test_baseline_de_is_feasible_and_ocp_is_no_worse(problem, solved):
    de = solve_baseline(problem, BaselineConfig(popsize=8, maxiter=25, seed=2))
    assert de.max_violation == 0.0 and set(de.summary()) >= {"kl", "max_violation", "success", "wall_time_s"}
    assert solved.kl <= de.kl


def test_free_final_time(problem):
    ocp = StandupOCP(OCPConfig(n_intervals=40, free_time=True, duration_bounds=(1.5, 4.0)))
    res = ocp.solve(problem, verify=False)
    assert res.success, res.message
    assert 1.5 - 1.5e-8 <= res.duration <= 4.0 + 4e-8        # Ipopt's bound_relax_factor: 1e-8 of the bound
    assert res.t[-1] == pytest.approx(res.duration)
    assert np.all(np.abs(res.u) <= problem.u_max * (1 + 1e-6))


def test_baseline_violations_have_the_planted_sizes(problem):
    """The DE's constraint vector (torque N m, ZMP mm, contact N, joint deg, final posture deg) on a
    rollout whose limits are set just inside the motion by known amounts; the contact row against
    F_z = sum m_i (z_i'' + g) of the paper's point masses, computed here."""
    x = np.r_[relative_angles((problem.q_start + problem.q_end) / 2), 0.5]
    ro = Baseline(problem).rollout(x)          # the rollout does not depend on the limits below
    th = relative_angles(ro.q)
    s = np.linspace(0, 1, ro.q.shape[0])
    after = s >= problem.seat_off
    u_lim = np.max(np.abs(ro.u), axis=0) + np.array([1.0, -0.5, 1.0])           # knee over by 0.5 N m
    lim = problem.theta_limits.copy()
    lim[:, 0] = np.minimum(lim[:, 0], th.min(axis=0) - 0.1)
    lim[:, 1] = np.maximum(lim[:, 1], th.max(axis=0) + 0.1)
    lim[2, 1] = th[:, 2].max() - np.radians(2.0)                                  # hip over by 2 deg
    toe = ro.zmp[after].max() - 0.003                                             # ZMP over by 3 mm
    heel = min(problem.support[0], ro.zmp[after].min() - 0.01)
    pr = problem.with_(u_max=u_lim, theta_limits=lim, support=(heel, toe))
    kl, viol = Baseline(pr, BaselineConfig(final_tolerance_deg=0.0)).evaluate(x)
    assert viol.shape == (5,)
    m, l, g = problem.params[2:5], problem.params[5:8], problem.params[0]
    q, qd, qdd = ro.q, ro.qd, ro.qdd
    zdd = np.cumsum(l * (-np.sin(q) * qdd - np.cos(q) * qd**2), axis=1)          # z_i'' of each point mass
    fz = np.sum(m * (zdd + g), axis=1)
    assert ro.fz == pytest.approx(fz, rel=1e-9)
    final = np.degrees(np.max(np.abs(th[-1] - relative_angles(problem.q_end))))
    assert viol == pytest.approx([0.5, 3.0, 0.05 * m.sum() * g - fz.min(), 2.0, final], rel=1e-9)
    assert viol[2] < 0 and np.isfinite(kl)


def test_parallel_de_equals_serial(problem, monkeypatch):
    """workers = 2 gives the serial answer for the same seed.  scipy's parallel DE updates the
    population once per generation ("deferred"), its serial default at every trial ("immediate"), a
    different algorithm: the serial reference is run deferred."""
    import scipy.optimize
    cfg = dict(popsize=5, maxiter=4, seed=4)
    original = scipy.optimize.differential_evolution

    @functools.wraps(original)          # keeps the signature solve_baseline inspects for ``rng``
    def deferred(*args, **kw):
        return original(*args, **{**kw, "updating": "deferred"})
    monkeypatch.setattr(scipy.optimize, "differential_evolution", deferred)
    serial = solve_baseline(problem, BaselineConfig(**cfg, workers=1))
    monkeypatch.undo()
    par = solve_baseline(problem, BaselineConfig(**cfg, workers=2))
    assert par.method == "de_spline_pd" and par.nit == serial.nit == 4
    assert par.extra["via_theta_deg"] == serial.extra["via_theta_deg"] and par.extra["via_s"] == serial.extra["via_s"]
    assert par.kl == serial.kl and par.objective == serial.objective and par.nfev == serial.nfev
    other = solve_baseline(problem, BaselineConfig(**{**cfg, "seed": 5}, workers=1))
    assert other.extra["via_theta_deg"] != serial.extra["via_theta_deg"]     # the seed matters


def test_reward_weights_reach_the_ocp(ocp_trap, problem):
    """The OCP's own reward equals ocp.reward's for the problem's weights (not a hard-coded copy)."""
    from ocp.reward import RewardWeights, total_reward
    for w in (RewardWeights(), RewardWeights(zmp="one", halve=False)):
        p = problem.with_(weights=w, target=np.clip(problem.target * (1 if w.halve else 2), 1e-3, 2))
        res = ocp_trap.solve(p, verify=False)
        ref = total_reward(res.s, res.zmp, res.u, p.support, p.u_max, w)
        assert res.success and np.allclose(res.reward, ref, rtol=1e-9)
        pv = ocp_trap.parameters(p)
        own = np.asarray(ocp_trap._diag(res.extra["w"]["x"], pv)[4]).ravel()
        assert np.allclose(own, ref, rtol=1e-9)


def test_chair_model_keeps_the_feet_centre_of_pressure_in_the_sole(problem):
    """OCPConfig(chair=True): the seat pushes on the hip before seat-off (friction cone), the joint
    torques carry that force, and the feet's centre of pressure stays in the sole for the whole motion."""
    ocp = StandupOCP(OCPConfig(n_intervals=60, chair=True))
    res = ocp.solve(problem)
    assert res.success, res.message
    seat = res.extra["seat_force"]
    before = res.s < problem.seat_off
    assert np.all(seat[~before] == 0.0) and np.all(seat[:, 1] >= -1e-9)
    assert np.all(np.abs(seat[:, 0]) <= 0.5 * seat[:, 1] + 1e-6)
    assert seat[0, 1] > 1.0                                   # the chair does carry weight at the start
    assert np.all((res.zmp >= problem.support[0] - 1e-8) & (res.zmp <= problem.support[1] + 1e-8))
    assert res.extra["fine_grid_max_violation"] < 1.0
    # a rigid seat: the hip stays where it sat until seat-off, then rises and clears it by 5 mm
    l1, l2 = problem.params[5], problem.params[6]
    hip = np.column_stack([l1 * np.sin(res.q[:, 0]) + l2 * np.sin(res.q[:, 1]),
                           l1 * np.cos(res.q[:, 0]) + l2 * np.cos(res.q[:, 1])])
    assert np.abs(hip[before] - hip[0]).max() < 1.5e-4
    lifted = res.s >= problem.seat_off + 0.05
    assert np.all(hip[lifted, 1] >= hip[0, 1] + 0.005 - 1e-6) and np.all(hip[:, 1] >= hip[0, 1] - 1.5e-4)


def test_multistart_keeps_the_best_feasible_local_optimum(target):
    """The OCP is non-convex: on the main job's problem (identified pendulum, deployment margins) eight
    seeded starts find a lower KL than the minimum-jerk start alone, every reported best is feasible,
    and the outcome of each start is reported."""
    r = load_robot()
    from derive import Model
    prob = hoap3_problem(target.s, target.mean, params=r.model_params(Model.load(), "identified"),
                         zmp_margin=0.015, torque_margin=0.85)
    ocp = StandupOCP(OCPConfig(n_intervals=60))
    res = ocp.solve_multistart(prob, starts=8, seed=0)
    runs = res.extra["multistart"]
    assert len(runs) == 8 and runs[0]["bump_deg"] == [0.0, 0.0, 0.0]
    assert res.success and res.max_violation <= 1e-6 and res.extra["fine_grid_max_violation"] < 1.0
    assert res.kl == min(x["kl"] for x in runs if x["success"])
    assert res.kl < runs[0]["kl"] - 1e-4, runs                 # the first start is not the best here
    with pytest.raises(ValueError, match="starts"):
        ocp.solve_multistart(prob, starts=0)
    with pytest.raises(ValueError, match="initial_guess"):
        ocp.solve(prob, initial_guess=np.zeros(3))


def test_config_postures_are_the_recorded_ones():
    from standup.config import load_config
    from ocp.problem import robot_postures
    cfg = load_config()["problem"]
    seated, standing = robot_postures(load_robot())
    assert np.degrees(seated) == pytest.approx(cfg["q_start_deg"], abs=1e-7)
    assert np.degrees(standing) == pytest.approx(cfg["q_end_deg"], abs=1e-7)


# --- other models ------------------------------------------------------------------------------------
def test_problem_checks_every_array_against_its_model(problem):
    from derive import Model
    chain4 = Model.load("chain4")
    with pytest.raises(ProblemError, match=r"q_start must be \(4,\) finite numbers for model chain4 \(4 joints: "
                                           r"ankle, knee, hip, lumbar\), got shape \(3,\)"):
        problem.with_(model=chain4)
    p4 = load_robot().model_params(chain4)
    with pytest.raises(ProblemError, match=r"params must be \(22,\) finite numbers for model chain4"):
        problem.with_(model=chain4, q_start=np.zeros(4), q_end=np.zeros(4), u_max=np.ones(4),
                      theta_limits=np.tile([-1.0, 1.0], (4, 1)), params=p4[:-1])
    with pytest.raises(ProblemError, match=r"theta_limits must be \(4, 2\)"):
        problem.with_(model=chain4, q_start=np.zeros(4), q_end=np.zeros(4), u_max=np.ones(4), params=p4)
    with pytest.raises(ProblemError, match=r"u_max must be \(4,\) finite numbers .* got \[1.0, nan, 1.0, 1.0\] "
                                           r"\(not all finite\)"):
        problem.with_(model=chain4, q_start=np.zeros(4), q_end=np.zeros(4), u_max=[1, np.nan, 1, 1],
                      theta_limits=np.tile([-1.0, 1.0], (4, 1)), params=p4)
    with pytest.raises(ProblemError, match=r"u_max = \[1\. 0\. 1\. 1\.\] must be > 0 for every joint"):
        problem.with_(model=chain4, q_start=np.zeros(4), q_end=np.zeros(4), u_max=[1, 0, 1, 1],
                      theta_limits=np.tile([-1.0, 1.0], (4, 1)), params=p4)


def test_rollout_of_a_four_link_model_matches_its_forward_dynamics():
    """ocp/c/rollout.c compiled against chain4's standup_model.h: 200 steps of PD + feed-forward
    tracking against the same semi-implicit Euler written here on derive's CasADi forward and inverse
    dynamics (relative-angle reference, tau_i = u_i - u_i+1)."""
    from derive import Model
    from ocp.rollout import run_rollout
    model = Model.load("chain4")
    p = load_robot().model_params(model)
    f = model.functions
    k, dt = 200, 0.001
    t = np.arange(k) * dt
    th0 = np.radians([20.0, -40.0, 30.0, 5.0])
    ref = th0 + np.radians([5.0, -5.0, 3.0, 2.0]) * np.sin(3 * t)[:, None]
    refd = np.radians([5.0, -5.0, 3.0, 2.0]) * 3 * np.cos(3 * t)[:, None]
    refdd = -np.radians([5.0, -5.0, 3.0, 2.0]) * 9 * np.sin(3 * t)[:, None]
    kp, kd = np.array([60.0, 60.0, 40.0, 30.0]), np.array([2.0, 2.0, 1.5, 1.0])
    q0 = np.cumsum(th0) + 0.01
    ro = run_rollout(p, kp, kd, q0, np.zeros(4), ref, refd, refdd, dt, True, model=model)
    assert ro.status == 0 and ro.q.shape == (k, 4)
    q, qd = q0.copy(), np.zeros(4)
    for i in range(k):
        th, thd = relative_angles(q), relative_angles(qd)
        u_ff = np.asarray(f["id"](np.cumsum(ref[i]), np.cumsum(refd[i]), np.cumsum(refdd[i]), p)[1]).ravel()
        u = u_ff + kp * (ref[i] - th) + kd * (refd[i] - thd)
        tau = u - np.r_[u[1:], 0.0]
        qdd = np.asarray(f["fd"](q, qd, tau, p)).ravel()
        assert np.allclose(ro.q[i], q, rtol=0, atol=1e-10) and np.allclose(ro.u[i], u, rtol=0, atol=1e-8)
        qd = qd + qdd * dt
        q = q + qd * dt
    with pytest.raises(ValueError, match=r"run_rollout: kp has shape \(3,\), model chain4 needs \(4,\)"):
        run_rollout(p, kp[:3], kd, q0, np.zeros(4), ref, refd, refdd, dt, True, model=model)


def test_chair_model_on_a_model_with_com_offsets(target):
    """hoap3seg (2-D COM offsets, inertias) with the chair: the seat carries the hip point
    (joint_position at hip_joint) until seat-off, which stays put there, and the plan is feasible."""
    from derive import Model
    model = Model.load("hoap3seg")
    prob = hoap3_problem(target.s, target.mean, model=model)
    ocp = StandupOCP(OCPConfig(n_intervals=40, chair=True), model=model)
    res = ocp.solve(prob, verify=False)
    assert res.success, res.message
    p = prob.params
    lengths = [p[model.index(f"l_{i}")] for i in (1, 2)]
    hip = np.column_stack([sum(lengths[j] * np.sin(res.q[:, j]) for j in range(2)),
                           sum(lengths[j] * np.cos(res.q[:, j]) for j in range(2))])
    on = res.s < prob.seat_off
    assert np.max(np.abs(hip[on] - hip[0])) < 2e-4                  # the hip rests on the seat (0.1 mm tol)
    assert np.max(res.extra["seat_force"][on, 1]) > 1.0             # ... which carries weight
    assert np.all(res.extra["seat_force"][~on] == 0.0)


def test_baseline_on_a_four_link_model(target):
    """The DE baseline's fitness on chain4: N + 1 decision variables (the via point's N angles and
    its time), gains by joint name (the lumbar joint takes the hip's), the rollout on chain4's C; the
    via point halfway between the postures tracks to a feasible-looking, finite evaluation."""
    from derive import Model
    model = Model.load("chain4")
    robot = load_robot()
    u_max = np.r_[robot.torque_limit_peak, robot.torque_limit_peak[2]]
    lim = np.vstack([robot.theta_limits, np.radians([[-30.0, 30.0]])])
    prob = hoap3_problem(target.s, target.mean, model=model, u_max=u_max, theta_limits=lim)
    base = Baseline(prob)
    assert len(base.bounds()) == 5 and base.bounds()[3] == pytest.approx((-np.pi / 6, np.pi / 6))
    assert base.kp.tolist() == [60.0, 60.0, 40.0, 40.0] and base.kd.tolist() == [2.0, 2.0, 1.5, 1.5]
    x = np.r_[relative_angles((prob.q_start + prob.q_end) / 2), 0.5]
    kl, viol = base.evaluate(x)
    ro = base.rollout(x)
    assert ro.status == 0 and ro.q.shape == (base.n, 4) and np.isfinite(kl) and viol.shape == (5,)
    th = relative_angles(ro.q)
    assert np.degrees(np.max(np.abs(th[-1] - relative_angles(prob.q_end)))) < 1.0     # it tracks to the end
    with pytest.raises(ValueError, match=r"baseline kp = \(1.0, 2.0, 3.0\): need 4 finite gains, one per joint of "
                                         r"model chain4 \(ankle, knee, hip, lumbar\)"):
        Baseline(prob, BaselineConfig(kp=(1.0, 2.0, 3.0)))


def test_a_constraints_tolerance_is_in_si_units_whatever_unit_it_is_reported_in(problem):
    """evaluate_trajectory's tol is one precision for every constraint: the ZMP's excess (reported in mm)
    is compared in metres, so 2 nm past the toe (below the solvers' bound relaxation, ~1e-8 m) is no
    violation at tol 1e-6 and 2 um past it is one of 1e-3 mm; a joint 2e-7 rad past its range is none,
    2e-6 rad is one of 1e-6 rad in degrees."""
    from ocp.evaluate import evaluate_trajectory
    x = np.r_[relative_angles((problem.q_start + problem.q_end) / 2), 0.5]
    ro = Baseline(problem).rollout(x)
    t = np.linspace(0.0, problem.duration, ro.q.shape[0])
    after = t / problem.duration >= problem.seat_off
    th = relative_angles(ro.q)
    for past, expect in ((2e-9, None), (2e-6, 1e-3)):
        toe = ro.zmp[after].max() - past
        pr = problem.with_(support=(min(problem.support[0], ro.zmp[after].min() - 0.01), toe), zmp_margin=0.0)
        ev = evaluate_trajectory(pr, t, ro.q, ro.qd, ro.qdd, tol=1e-6)
        got = ev.violations.get("zmp")
        if expect is None:
            assert got is None, got
        else:
            assert got.amount == pytest.approx(expect, rel=1e-6) and got.unit == "mm"
    for past, expect in ((2e-7, None), (2e-6, np.degrees(1e-6))):
        lim = problem.theta_limits.copy()
        lim[:, 0] = np.minimum(lim[:, 0], th.min(axis=0) - 0.1)
        lim[:, 1] = np.maximum(lim[:, 1], th.max(axis=0) + 0.1)
        lim[2, 1] = th[:, 2].max() - past
        ev = evaluate_trajectory(problem.with_(theta_limits=lim), t, ro.q, ro.qd, ro.qdd, tol=1e-6)
        got = ev.violations.get("joint")
        if expect is None:
            assert got is None, got
        else:
            assert got.amount == pytest.approx(expect, rel=1e-6) and got.unit == "deg"
