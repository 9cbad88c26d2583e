"""The DE baseline's fast paths (ocp/baseline.py, ocp/c/rollout.c): the population's spline + rollouts in
one C call equal the original one-at-a-time path (scipy's CubicSpline + the C rollout + the constraints
from the sampled arrays), and DE on them gets where the original gets."""
import numpy as np
import pytest

from ocp.baseline import Baseline, BaselineConfig, solve_baseline
from ocp.problem import hoap3_problem, relative_angles
from ocp.rollout import rollout_stats, run_spline_batch
from humans import build_cohort


@pytest.fixture(scope="module")
def target():
    return build_cohort(n_trials=5).target


@pytest.fixture(scope="module")
def problem(target):
    return hoap3_problem(target.s, target.mean)


def random_via_points(base, n, seed):
    lo, hi = np.array(base.bounds()).T
    return lo + (hi - lo) * np.random.default_rng(seed).random((n, lo.size))


def test_batched_c_evaluation_equals_the_one_at_a_time_python_path(problem):
    """24 random via points within the DE's bounds: the batch's KL and the five violations equal the
    python path's (CubicSpline, run_rollout, constraints from the arrays) to 1e-12 (relative, for the
    violations in N m, mm, N and deg); the torques and ZMP of each step to 1e-12 relative; a rollout that
    fails does so at the same step in both."""
    slow = Baseline(problem, BaselineConfig(evaluation="python"))
    fast = Baseline(problem, BaselineConfig(evaluation="batch"))
    X = random_via_points(slow, 24, seed=11)
    kl_b, viol_b = fast.evaluate_batch(X)
    ref = [slow.evaluate(x) for x in X]
    kl_s, viol_s = np.array([r[0] for r in ref]), np.array([r[1] for r in ref])
    assert np.all(np.isfinite(kl_s)) and np.sum(kl_s < 1e3) >= 10          # most roll out to the end
    assert np.max(np.abs(kl_b - kl_s)) <= 1e-12
    assert np.max(np.abs(viol_b - viol_s) / np.maximum(1.0, np.abs(viol_s))) <= 1e-12
    b = fast.rollout_batch(X)
    for j, x in enumerate(X):
        ro = slow.rollout(x)
        assert b.status[j] == ro.status
        if ro.status == 0:
            scale_u = np.max(np.abs(ro.u))
            assert np.max(np.abs(b.u[j] - ro.u)) <= 1e-12 * scale_u
            assert np.max(np.abs(b.zmp[j] - ro.zmp)) <= 1e-12 * np.max(np.abs(ro.zmp))
            st = rollout_stats(relative_angles(ro.q)[None], ro.u[None], ro.zmp[None], ro.fz[None], fast.k_after)[0]
            assert np.max(np.abs(b.stats[j] - st) / np.maximum(1.0, np.abs(st))) <= 1e-12


def test_one_point_c_path_and_lazy_kl(problem):
    """The "c" path (one C call per point) equals the batch; asked for the constraints only, the KL is
    computed for the points scipy counts feasible (exactly) and left NaN for the others, and asking
    for the objective afterwards computes it (equal to the full evaluation)."""
    full = Baseline(problem, BaselineConfig(evaluation="batch"))
    X = random_via_points(full, 16, seed=3)
    X = np.vstack([X, np.r_[relative_angles((problem.q_start + problem.q_end) / 2), 0.5]])
    kl_full, viol_full = full.evaluate_batch(X)
    one = Baseline(problem, BaselineConfig(evaluation="c"))
    for x, k, v in zip(X, kl_full, viol_full):
        kk, vv = one.evaluate(x)
        assert kk == k and np.array_equal(vv, v)
    lazy = Baseline(problem, BaselineConfig(evaluation="batch"))
    kl_lazy, viol_lazy = lazy.evaluate_batch(X, need_kl=False)
    assert np.array_equal(viol_lazy, viol_full)
    feasible = ~(np.sum(np.maximum(viol_full, 0), axis=1) > 0)
    assert np.array_equal(kl_lazy[feasible], kl_full[feasible])
    computed = kl_full < 1e3
    assert np.all(np.isnan(kl_lazy[computed & ~feasible])) and np.any(computed & ~feasible)
    n = lazy.nfev
    assert np.array_equal(lazy.evaluate_batch(X)[0], kl_full)                   # the objective: computed now
    assert lazy.nfev == n + int(np.sum(computed & ~feasible))                    # ... only where it was missing


def test_fast_de_gets_where_the_original_gets(problem):
    """Fixed seed, short budget: DE on the fast paths retraces the original (python) path generation
    for generation, so it ends at the same KL (to 1e-12), never a worse one: the C path with scipy's
    immediate updating against the python path with it, and the batch (one C call per generation)
    against the python path with the same deferred updating.  (Deferred against immediate is another
    algorithm: at this budget either wins on about half the seeds; bench/bench_de.py compares them at
    convergence.)"""
    cfg = dict(popsize=5, maxiter=8, seed=2)
    for fast, updating in (("c", "immediate"), ("batch", "deferred")):
        slow = solve_baseline(problem, BaselineConfig(**cfg, evaluation="python", updating=updating))
        new = solve_baseline(problem, BaselineConfig(**cfg, evaluation=fast, updating=updating))
        assert slow.extra["updating"] == new.extra["updating"] == updating and new.extra["evaluation"] == fast
        assert (new.nit, new.nfev, new.extra["rollouts"]) == (slow.nit, slow.nfev, slow.extra["rollouts"])
        assert new.extra["via_theta_deg"] == pytest.approx(slow.extra["via_theta_deg"], abs=1e-9)
        assert new.kl == pytest.approx(slow.kl, abs=1e-12) and new.max_violation == slow.max_violation == 0.0


def test_bad_settings_are_refused_by_name(problem):
    with pytest.raises(ValueError, match="baseline evaluation = 'gpu': choose one of batch, c, python"):
        BaselineConfig(evaluation="gpu")
    with pytest.raises(ValueError, match="baseline updating = 'lazy'"):
        BaselineConfig(updating="lazy")
    with pytest.raises(ValueError, match="updating = 'immediate' needs evaluation 'c' or 'python' and workers = 1"):
        BaselineConfig(updating="immediate")                                      # batch is the default
    with pytest.raises(ValueError, match="updating = 'immediate' needs"):
        BaselineConfig(evaluation="c", updating="immediate", workers=2)
    assert BaselineConfig(evaluation="c").scipy_updating == "immediate"
    assert BaselineConfig(evaluation="c", workers=2).scipy_updating == "deferred"
    assert BaselineConfig().vectorized and not BaselineConfig(workers=2).vectorized
    base = Baseline(problem)
    with pytest.raises(ValueError, match=r"run_spline_batch: x has shape \(2, 3\), model fatip3 needs \(M, 4\)"):
        base.rollout_batch(np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"run_spline_batch: kp has shape \(2,\), model fatip3 needs \(3,\)"):
        run_spline_batch(np.zeros((1, 4)), base.t, 3.0, base.th0, base.th1, problem.params, base.kp[:2], base.kd,
                         problem.q_start, np.zeros(3), 0.001, model=problem.model)
    # a via time outside (0, T) (DE never proposes one; a user might): a failed member, not a crash
    b = base.rollout_batch(np.array([[0.1, -0.1, 0.2, 0.0], [0.1, -0.1, 0.2, np.nan]]))
    assert b.status.tolist() == [1, 1]


def test_batch_on_a_four_link_model(chain4_model, target):
    """The C batch is written once for any model: on chain4 (4 joints) it equals the python path."""
    tg = target
    from hoap3 import load_robot
    robot = load_robot()
    u_max = np.r_[robot.torque_limit_peak, robot.torque_limit_peak[2]]
    lim = np.vstack([robot.theta_limits, np.radians([[-30.0, 30.0]])])
    prob = hoap3_problem(tg.s, tg.mean, model=chain4_model, u_max=u_max, theta_limits=lim)
    slow = Baseline(prob, BaselineConfig(evaluation="python"))
    fast = Baseline(prob)
    X = np.vstack([random_via_points(slow, 3, seed=5), np.r_[relative_angles((prob.q_start + prob.q_end) / 2), 0.5]])
    kl_b, viol_b = fast.evaluate_batch(X)
    for x, k, v in zip(X, kl_b, viol_b):
        ks, vs = slow.evaluate(x)
        assert abs(k - ks) <= 1e-12 and np.max(np.abs(v - vs) / np.maximum(1.0, np.abs(vs))) <= 1e-12
    assert np.sum(kl_b < 1e3) >= 1


def test_threads_give_the_same_numbers(problem):
    """The batch split between threads (one C call each, in parallel) returns exactly the one-call batch."""
    one = Baseline(problem)
    two = Baseline(problem, BaselineConfig(threads=3))
    X = random_via_points(one, 7, seed=8)
    a, b = one.rollout_batch(X), two.rollout_batch(X)
    assert np.array_equal(a.status, b.status) and np.array_equal(a.stats, b.stats)
    ok = a.status == 0
    assert np.array_equal(a.u[ok], b.u[ok]) and np.array_equal(a.zmp[ok], b.zmp[ok])
    with pytest.raises(ValueError, match="baseline threads = 0: need an integer >= 1"):
        BaselineConfig(threads=0)
