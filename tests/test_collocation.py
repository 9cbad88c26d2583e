"""The collocation OCP's transcription, piece by piece, on small meshes (fast; the mutation runner's
selection for ocp/collocation.py).  tests/test_ocp.py solves the real problems on fine meshes.

Each NLP piece is compared with an independent evaluation written here from the textbook formulas
(trapezoidal and separated Hermite-Simpson defects, Betts, "Practical Methods for Optimal Control",
2nd ed., sec. 4.6) or with hand values: constraint rows, bounds, parameters, objective, the
interpolants on polynomials they must reproduce exactly, and a violation of known size.
"""
import math
import time

import casadi as ca
import numpy as np
import pytest

from ocp.collocation import OCPConfig, StandupOCP, interpolate_solution, precheck
from ocp.evaluate import CONTACT_MARGIN, model_functions
from ocp.kl import kl_divergence
from ocp.problem import ProblemError, relative_angles
from ocp.reward import RewardWeights, total_reward

from conftest import synthetic_problem, synthetic_target

N = 6          # intervals: enough for a feasible stand-up, small enough to build in ~0.1 s
_target = synthetic_target


@pytest.fixture(scope="module")
def problem():
    return synthetic_problem()


@pytest.fixture(scope="module")
def ocp_for():
    """One StandupOCP per configuration for the whole module (building one takes ~0.1 s).  A fixture,
    not a module-level cache: the mutation runner's workers reuse the imported test module, and an OCP
    cached there would have been built by the unmutated code."""
    built = {}

    def get(**kw):
        key = tuple(sorted(kw.items()))
        if key not in built:
            built[key] = StandupOCP(OCPConfig(n_intervals=N, **kw))
        return built[key]
    return get


def nlp_functions(ocp):
    nlp = ocp._nlp
    return ca.Function("fg", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]])


def _lc(x):
    """q = A theta: cumulative sums over the joints (rows of a (3, K) array)."""
    return np.cumsum(x, axis=0)


def independent_rows(ocp, problem, w, reg):
    """Objective and constraint groups of the NLP at w, computed here from their definitions."""
    cfg = ocp.config
    parts, T = ocp._unpack(w)
    Xn, An = parts["Xn"], parts["An"]
    h = T / N
    dyn = []
    if cfg.transcription == "hermite_simpson":
        Xm, Am = parts["Xm"], parts["Am"]
        for k in range(N):
            f0 = np.r_[Xn[3:, k], An[:, k]]
            f1 = np.r_[Xn[3:, k + 1], An[:, k + 1]]
            fm = np.r_[Xm[3:, k], Am[:, k]]
            dyn += [Xm[:, k] - (Xn[:, k] + Xn[:, k + 1]) / 2 - h / 8 * (f0 - f1),
                    Xn[:, k + 1] - Xn[:, k] - h / 6 * (f0 + 4 * fm + f1)]
        X = np.empty((6, 2 * N + 1))
        A = np.empty((3, 2 * N + 1))
        X[:, 0::2], X[:, 1::2] = Xn, Xm
        A[:, 0::2], A[:, 1::2] = An, Am
    else:
        for k in range(N):
            f0 = np.r_[Xn[3:, k], An[:, k]]
            f1 = np.r_[Xn[3:, k + 1], An[:, k + 1]]
            dyn.append(Xn[:, k + 1] - Xn[:, k] - h / 2 * (f0 + f1))
        X, A = Xn, An
    q, qd, qdd = _lc(X[:3]), _lc(X[3:]), _lc(A)
    f = model_functions()
    K = q.shape[1]
    zmp = np.array([float(f["zmp"](q[:, k], qd[:, k], qdd[:, k], problem.params)[0]) for k in range(K)])
    fz = np.array([float(f["zmp"](q[:, k], qd[:, k], qdd[:, k], problem.params)[1][1]) for k in range(K)])
    u = np.array([np.asarray(f["id"](q[:, k], qd[:, k], qdd[:, k], problem.params)[1]).ravel() for k in range(K)])
    s = np.linspace(0, 1, K)
    r = total_reward(s, zmp, u, problem.support, problem.u_max, problem.weights)
    kl = kl_divergence(problem.target_at(s), r, s, cfg.kl_variant)
    ds = np.diff(s)
    regularisation = reg * sum(np.sum((qdd[:, k + 1] - qdd[:, k]) ** 2) / ds[k] for k in range(K - 1))
    weight = problem.total_mass * problem.params[0]
    return {"f": kl + regularisation, "kl": kl, "reg": regularisation, "dynamics": np.concatenate(dyn),
            "torque": u.reshape(-1), "zmp": zmp / 0.1, "contact": fz / weight, "reward": r, "u": u, "zmp_m": zmp,
            "q": q, "qd": qd, "qdd": qdd}


def test_config_checks_and_mesh():
    with pytest.raises(ValueError, match=r"^transcription = 'euler': use 'trapezoidal' or 'hermite_simpson'$"):
        OCPConfig(transcription="euler")
    for bad in (1, 2.0, "10"):
        with pytest.raises(ValueError, match=rf"^n_intervals = {bad!r}: need an integer >= 2$"):
            OCPConfig(n_intervals=bad)
    OCPConfig(n_intervals=2, regularisation=0.0, seat_clearance_m=0.0, seat_clearance_after=0.0)   # the edges
    OCPConfig(seat_clearance_after=1.0)
    for bad in (-1e-9, float("nan")):
        with pytest.raises(ValueError, match=r"^regularisation must be >= 0$"):
            OCPConfig(regularisation=bad)
    for kw in ({"seat_clearance_m": -1e-9}, {"seat_clearance_after": -0.01}, {"seat_clearance_after": 1.01},
               {"seat_clearance_m": float("nan")}, {"seat_clearance_after": float("nan")}):
        with pytest.raises(ValueError, match=r"^seat_clearance_m must be >= 0 and seat_clearance_after in \[0, 1\]$"):
            OCPConfig(**kw)
    assert OCPConfig(n_intervals=4).n_points == 5
    assert OCPConfig(n_intervals=4, transcription="hermite_simpson").n_points == 9
    assert OCPConfig(n_intervals=4).point_s() == pytest.approx([0, 0.25, 0.5, 0.75, 1], abs=1e-15)
    assert OCPConfig(n_intervals=2, transcription="hermite_simpson").point_s() == pytest.approx(
        [0, 0.25, 0.5, 0.75, 1], abs=1e-15)
    d = OCPConfig()
    assert (d.n_intervals, d.transcription, d.free_time, d.duration_bounds, d.kl_variant) == \
        (100, "trapezoidal", False, (1.0, 6.0), "generalised")
    assert (d.regularisation, d.tol, d.max_iter, d.print_level, d.chair, d.friction) == (1e-5, 1e-8, 500, 0, False, 0.5)
    assert (d.seat_clearance_m, d.seat_clearance_after) == (0.005, 0.05)
    assert d.ipopt == {}
    assert StandupOCP.solver_options(d)["ipopt.mu_strategy"] == "monotone"
    assert StandupOCP.solver_options(d, warm=True)["ipopt.mu_strategy"] == "adaptive"
    assert StandupOCP.solver_options(OCPConfig(chair=True), warm=True)["ipopt.mu_strategy"] == "monotone"
    assert StandupOCP.solver_options(OCPConfig(ipopt={"ipopt.mu_strategy": "x"}), warm=True)["ipopt.mu_strategy"] == "x"
    assert (d.workers, d.cache_dir) == (0, None)     # compiled: tests/test_ocp_cache.py


def test_precheck_names_constraint_and_amount(problem):
    precheck(problem)                                            # the real postures are feasible
    th = relative_angles(problem.q_end)
    hi = problem.theta_limits[2, 1]
    # stand with the hip 3 deg beyond its upper limit: q3 = q2 + hi + 3 deg
    q_end = problem.q_end.copy()
    q_end[2] = q_end[1] + hi + math.radians(3.0)
    msg = (rf"^infeasible: standing \(end\) posture violates the hip joint limit by 3\.00 deg "
           rf"\({math.degrees(hi) + 3:+.2f} deg, range \[{math.degrees(problem.theta_limits[2, 0]):+.1f}, "
           rf"{math.degrees(hi):+.1f}\] deg\)$")
    with pytest.raises(ProblemError, match=msg.replace("+", r"\+")):
        precheck(problem.with_(q_end=q_end))
    # and below a lower limit (the ankle, seated), 2 deg
    lo = problem.theta_limits[0, 0]
    q_start = problem.q_start + (lo - math.radians(2.0) - problem.q_start[0])    # shift every link: theta_1 only
    with pytest.raises(ProblemError, match=r"^infeasible: seated \(start\) posture violates the ankle joint limit "
                                           r"by 2\.00 deg"):
        precheck(problem.with_(q_start=q_start))
    assert th[2] <= hi
    # holding the seated posture: the static torques are u = A^T G (statics, docs/conventions.md), here
    # from the model's inverse dynamics at rest; a knee limit 0.25 N m below the need is refused by 0.250
    u_seated = np.asarray(model_functions()["id"](problem.q_start, np.zeros(3), np.zeros(3), problem.params)[1]).ravel()
    umax = problem.u_max.copy()
    umax[1] = abs(u_seated[1]) - 0.25
    with pytest.raises(ProblemError, match=rf"^infeasible: holding the seated \(start\) posture at rest needs knee "
                                           rf"torque \|u\| = {abs(u_seated[1]):.3f} N m, above its limit "
                                           rf"{umax[1]:.3f} N m by 0\.250 N m$"):
        precheck(problem.with_(u_max=umax))
    # the standing ZMP (= COM at rest) 5 mm in front of a shortened sole
    xz = float(model_functions()["zmp"](problem.q_end, np.zeros(3), np.zeros(3), problem.params)[0])
    with pytest.raises(ProblemError, match=rf"^infeasible: at the standing \(end\) posture the ZMP \(= centre of "
                                           rf"mass at rest\) is \+?{xz * 1e3:.1f} mm, outside the sole "
                                           rf"\[-40\.0, \+?{(xz - 0.005) * 1e3:.1f}\] mm \(less the margin\) by "
                                           rf"5\.0 mm$"):
        precheck(problem.with_(support=(problem.support[0], xz - 0.005)))
    with pytest.raises(ProblemError, match=r"by 5\.0 mm$"):
        precheck(problem.with_(support=(xz + 0.005, problem.support[1])))
    # the amounts are printed in mm: a sole 80 mm ahead of the standing ZMP
    with pytest.raises(ProblemError) as err:
        precheck(problem.with_(support=(xz + 0.080, xz + 0.2)))
    assert str(err.value) == (f"infeasible: at the standing (end) posture the ZMP (= centre of mass at rest) is "
                              f"{xz * 1e3:+.1f} mm, outside the sole [{(xz + 0.080) * 1e3:+.1f}, "
                              f"{(xz + 0.2) * 1e3:+.1f}] mm (less the margin) by 80.0 mm")
    # on a limit is inside it: postures exactly at joint limits, a torque limit exactly the need, the
    # ZMP exactly at the toe or the heel
    th0, th1 = relative_angles(problem.q_start), relative_angles(problem.q_end)
    precheck(problem.with_(theta_limits=np.column_stack([np.minimum(th0, th1), np.maximum(th0, th1)])))
    u_end = np.asarray(model_functions()["id"](problem.q_end, np.zeros(3), np.zeros(3), problem.params)[1]).ravel()
    precheck(problem.with_(u_max=np.maximum(np.abs(u_seated), np.abs(u_end))))
    precheck(problem.with_(support=(problem.support[0], xz)))
    precheck(problem.with_(support=(xz, problem.support[1])))
    # seated, the ZMP is behind the heel: refused only if it must be inside from the start (seat_off = 0)
    precheck(problem.with_(seat_off=0.01))
    with pytest.raises(ProblemError, match=r"^infeasible: at the seated \(start\) posture the ZMP"):
        precheck(problem.with_(seat_off=0.0))


def test_initial_guess_is_minimum_jerk_with_bumps(problem, ocp_for):
    T = problem.duration
    th0, th1 = relative_angles(problem.q_start), relative_angles(problem.q_end)
    for tr in ("trapezoidal", "hermite_simpson"):
        ocp = ocp_for(transcription=tr)
        parts, T_guess = ocp._unpack(ocp.initial_guess(problem))
        assert T_guess == T
        Xn = parts["Xn"]
        # min-jerk 10 s^3 - 15 s^4 + 6 s^5: value 0, 1/2, 1 at s = 0, 1/2, 1; slope (30 s^2 - 60 s^3 +
        # 30 s^4) / T = 15 / (8 T) at s = 1/2; curvature (60 s - 180 s^2 + 120 s^3) / T^2 = 0 at s = 1/2
        assert Xn[:3, 0] == pytest.approx(th0, abs=1e-15) and Xn[:3, -1] == pytest.approx(th1, abs=1e-15)
        assert Xn[:3, N // 2] == pytest.approx((th0 + th1) / 2, abs=1e-15)
        assert Xn[3:, N // 2] == pytest.approx((th1 - th0) * 15 / 8 / T, abs=1e-15)
        assert parts["An"][:, N // 2] == pytest.approx(np.zeros(3), abs=1e-14)
        assert Xn[3:, [0, -1]] == pytest.approx(np.zeros((3, 2)), abs=1e-15)
        # at s = 1/6 (node 1): 10/216 - 15/1296 + 6/7776 = 0.035751...
        s1 = 1 / 6
        assert Xn[:3, 1] == pytest.approx(th0 + (th1 - th0) * (10 * s1**3 - 15 * s1**4 + 6 * s1**5), abs=1e-15)
        if tr == "hermite_simpson":       # midpoints at s = (k + 1/2) / N
            sm = 0.5 / N
            assert parts["Xm"][:3, 0] == pytest.approx(th0 + (th1 - th0) * (10 * sm**3 - 15 * sm**4 + 6 * sm**5),
                                                       abs=1e-15)
            s2 = 2.5 / N
            assert parts["Xm"][:3, 2] == pytest.approx(th0 + (th1 - th0) * (10 * s2**3 - 15 * s2**4 + 6 * s2**5),
                                                       abs=1e-15)
            assert parts["Am"][:, 0] == pytest.approx((th1 - th0) * (60 * sm - 180 * sm**2 + 120 * sm**3) / T**2,
                                                      abs=1e-14)
        # a bump b sin^2(pi s): + b at s = 1/2, slope b pi sin(2 pi s) / T, curvature 2 pi^2 b cos(2 pi s) / T^2
        b = np.radians([5.0, -3.0, 2.0])
        bp, _ = ocp._unpack(ocp.initial_guess(problem, bump=b))
        assert bp["Xn"][:3, N // 2] - Xn[:3, N // 2] == pytest.approx(b, abs=1e-15)
        assert bp["An"][:, N // 2] - parts["An"][:, N // 2] == pytest.approx(-2 * np.pi**2 * b / T**2, abs=1e-14)
        # s = 1/6: sin^2(pi/6) = 1/4, sin(2 pi/6) = sqrt(3)/2, cos(2 pi/6) = 1/2
        assert bp["Xn"][:3, 1] - Xn[:3, 1] == pytest.approx(0.25 * b, abs=1e-15)
        assert bp["Xn"][3:, 1] - Xn[3:, 1] == pytest.approx(b * np.pi * math.sqrt(3) / 2 / T, abs=1e-15)
        assert bp["An"][:, 1] - parts["An"][:, 1] == pytest.approx(np.pi**2 * b / T**2, abs=1e-14)
        assert bp["Xn"][:, [0, -1]] == pytest.approx(Xn[:, [0, -1]], abs=1e-15)   # the ends are kept
        row = ocp._unpack(ocp.initial_guess(problem, bump=[list(b)]))[0]            # a (1, 3) bump
        assert row["Xn"] == pytest.approx(bp["Xn"], abs=0)
    chair = ocp_for(chair=True)
    x0 = chair.initial_guess(problem)
    g, T_chair = chair._unpack(x0)
    assert x0.shape == (chair._nw,) and T_chair == T
    assert g["Fs"].shape == (2, N + 1) and np.all(g["Fs"] == 0)


def test_interpolants_reproduce_the_polynomials_of_their_order():
    """Trapezoidal (Betts): q'' linear, q' quadratic, q quadratic between nodes; Hermite-Simpson: q''
    quadratic, q' its integral (cubic), q cubic.  Each must be exact for polynomials of its order."""
    t_fine = np.linspace(0.0, 2.0, 81)

    def poly(c, t):      # q = sum c_j t^j, and its two derivatives
        q = sum(cj * t**j for j, cj in enumerate(c))
        qd = sum(j * cj * t ** (j - 1) for j, cj in enumerate(c) if j >= 1)
        qdd = sum(j * (j - 1) * cj * t ** (j - 2) for j, cj in enumerate(c) if j >= 2)
        return np.stack([q, q, q], 1), np.stack([qd, qd, qd], 1) + 0 * t[:, None], np.stack([qdd] * 3, 1) + 0 * t[:, None]

    t_nodes = np.array([0.0, 0.4, 1.1, 2.0])                           # unequal intervals
    quad = (0.3, -1.0, 2.5)                                           # q quadratic: exact for trapezoidal
    fq, fqd, fqdd = poly(quad, t_fine)
    out = interpolate_solution(t_nodes, *poly(quad, t_nodes), "trapezoidal", t_fine)
    for a, b in zip(out, (fq, fqd, fqdd)):
        assert a == pytest.approx(b, abs=1e-12)
    cub = (0.3, -1.0, 2.5, -0.7)        # q cubic: trapezoidal q'' (linear) and q' (quadratic) exact, q not
    fq, fqd, fqdd = poly(cub, t_fine)
    oq, oqd, oqdd = interpolate_solution(t_nodes, *poly(cub, t_nodes), "trapezoidal", t_fine)
    assert oqdd == pytest.approx(fqdd, abs=1e-12) and oqd == pytest.approx(fqd, abs=1e-12)
    assert np.max(np.abs(oq - fq)) > 1e-3
    # Hermite-Simpson: nodes and midpoints
    t_hs = np.array([0.0, 0.2, 0.4, 0.75, 1.1, 1.55, 2.0])
    oq, oqd, oqdd = interpolate_solution(t_hs, *poly(cub, t_hs), "hermite_simpson", t_fine)
    for a, b in zip((oq, oqd, oqdd), (fq, fqd, fqdd)):
        assert a == pytest.approx(b, abs=1e-12)
    quart = (0.3, -1.0, 2.5, -0.7, 0.4)  # q quartic: HS q'' (quadratic) and q' (cubic) exact, q not
    fq, fqd, fqdd = poly(quart, t_fine)
    oq, oqd, oqdd = interpolate_solution(t_hs, *poly(quart, t_hs), "hermite_simpson", t_fine)
    assert oqdd == pytest.approx(fqdd, abs=1e-12) and oqd == pytest.approx(fqd, abs=1e-12)
    assert np.max(np.abs(oq - fq)) > 1e-4
    # beyond the ends the first and last intervals' polynomials go on (exact for the same polynomials),
    # and an interval without fine samples is skipped, not the end of the work
    t_out = np.array([-0.3, -0.01, 1.5, 1.9, 2.4])                       # none in (0, 1.1)
    fq, fqd, fqdd = poly(quad, t_out)
    for a, b in zip(interpolate_solution(t_nodes, *poly(quad, t_nodes), "trapezoidal", t_out), (fq, fqd, fqdd)):
        assert a == pytest.approx(b, abs=1e-12)
    fq, fqd, fqdd = poly(cub, t_out)
    for a, b in zip(interpolate_solution(t_hs, *poly(cub, t_hs), "hermite_simpson", t_out), (fq, fqd, fqdd)):
        assert a == pytest.approx(b, abs=1e-12)
    # any samples: each interval starts from its node's values; q'' is linear between the nodes
    q_n = np.column_stack([np.sin(t_nodes), np.cos(t_nodes), t_nodes**3])
    oq, oqd, oqdd = interpolate_solution(t_nodes, q_n, 2 * q_n, 3 * q_n, "trapezoidal", t_nodes)
    assert oqdd == pytest.approx(3 * q_n, abs=1e-14)
    assert oq[:-1] == pytest.approx(q_n[:-1], abs=1e-15) and oqd[:-1] == pytest.approx(2 * q_n[:-1], abs=1e-15)
    # the last node is reached through the last interval's interpolant: q(t1) = q0 + h (q'0 + q'1) / 2
    h = t_nodes[-1] - t_nodes[-2]
    assert oq[-1] == pytest.approx(q_n[-2] + h * (2 * q_n[-2] + 2 * q_n[-1]) / 2, abs=1e-14)


@pytest.mark.parametrize("config", [dict(transcription="trapezoidal", regularisation=1e-3),
                                    dict(transcription="hermite_simpson", regularisation=1e-3),
                                    dict(transcription="trapezoidal", regularisation=1e-3, kl_variant="normalised")])
def test_nlp_rows_and_objective_match_an_independent_evaluation(problem, config, rng, ocp_for):
    """At a perturbed guess (every constraint group off its bounds somewhere) the NLP's objective and
    each group of constraint rows equal the ones computed here from their definitions."""
    ocp = ocp_for(**config)
    problem = problem.with_(u_max=np.array([9.5, 8.5, 6.0]))     # a different limit per joint
    w = ocp.initial_guess(problem) * (1 + 0.05 * rng.standard_normal(ocp._nw))
    w[-1] = problem.duration * 1.1
    pv = ocp.parameters(problem)
    f, g = (np.asarray(v).ravel() for v in nlp_functions(ocp)(w, pv))
    ref = independent_rows(ocp, problem, w, config["regularisation"])
    assert f[0] == pytest.approx(ref["f"], rel=1e-10)
    assert ref["reg"] > 0.01 * ref["f"]                    # the regularisation is part of what is checked
    for name in ("dynamics", "torque", "zmp", "contact"):
        got = g[ocp._slices[name]]
        assert got.shape == ref[name].shape, name
        assert got == pytest.approx(ref[name], rel=1e-10, abs=1e-12), name
    assert set(ocp._slices) == {"dynamics", "torque", "zmp", "contact"}
    assert max(sl.stop for sl in ocp._slices.values()) == g.size
    assert np.max(np.abs(ref["dynamics"])) > 1e-3           # a real defect, not a trivially zero row


def test_chair_rows_match_an_independent_evaluation(problem, rng, ocp_for):
    """Chair model: the seat force f = (f_x, f_z) at the hip enters the joint torques as
    u = A^T (tau - J_hip^T f), the feet's centre of pressure and F_z; friction and seat rows."""
    ocp = ocp_for(chair=True)
    w = ocp.initial_guess(problem)
    parts, T = ocp._unpack(w)
    parts["Fs"] = np.vstack([rng.uniform(-5, 5, N + 1), rng.uniform(0, 20, N + 1)])
    w = ocp._pack(parts, T)
    f, g = (np.asarray(v).ravel() for v in nlp_functions(ocp)(w, ocp.parameters(problem)))
    ref = independent_rows(ocp, problem, w, ocp.config.regularisation)
    q, qd, qdd = ref["q"], ref["qd"], ref["qdd"]
    l1, l2, h = problem.params[5], problem.params[6], problem.params[1]
    fx, fzs = parts["Fs"]
    jtf = np.vstack([l1 * (np.cos(q[0]) * fx - np.sin(q[0]) * fzs), l2 * (np.cos(q[1]) * fx - np.sin(q[1]) * fzs),
                     np.zeros(N + 1)])
    mf = model_functions()
    tau = np.column_stack([np.asarray(mf["id"](q[:, k], qd[:, k], qdd[:, k], problem.params)[0]).ravel()
                           for k in range(N + 1)]) - jtf
    u = np.vstack([tau[0] + tau[1] + tau[2], tau[1] + tau[2], tau[2]])
    force = np.column_stack([np.asarray(mf["zmp"](q[:, k], qd[:, k], qdd[:, k], problem.params)[1]).ravel()
                             for k in range(N + 1)])
    fz = force[1] - fzs
    cop = -(u[0] + h * (force[0] - fx)) / fz
    weight = problem.total_mass * problem.params[0]
    sl = ocp._slices
    assert g[sl["torque"]] == pytest.approx(u.T.reshape(-1), rel=1e-10, abs=1e-12)
    assert g[sl["zmp"]] == pytest.approx(cop / 0.1, rel=1e-10)
    assert g[sl["contact"]] == pytest.approx(fz / weight, rel=1e-10)
    mu = 0.5
    assert g[sl["friction"]] == pytest.approx(np.r_[fx - mu * fzs, -fx - mu * fzs], rel=1e-12, abs=1e-12)
    hip_z = l1 * np.cos(q[0]) + l2 * np.cos(q[1])
    hip_x = l1 * np.sin(q[0]) + l2 * np.sin(q[1])
    assert g[sl["seat"]] == pytest.approx(np.r_[hip_z, hip_x], rel=1e-12)
    # the reward keeps the chair-less pendulum's ZMP and torques (what the human profiles are made of)
    assert f[0] == pytest.approx(ref["f"], rel=1e-10)


def test_bounds_and_parameters(problem, ocp_for):
    pr = problem.with_(zmp_margin=0.01, torque_margin=0.9, seat_off=0.5)     # s = 1/2 is a mesh point
    for tr in ("trapezoidal", "hermite_simpson"):
        ocp = ocp_for(transcription=tr)
        lbx, ubx, lbg, ubg = ocp._bounds(pr)
        lo, hi = ocp._unpack(lbx), ocp._unpack(ubx)
        assert lo[1] == hi[1] == pr.duration                    # fixed time
        th0, th1 = relative_angles(pr.q_start), relative_angles(pr.q_end)
        for p in (lo[0], hi[0]):
            assert p["Xn"][:, 0] == pytest.approx(np.r_[th0, 0, 0, 0], abs=0)
            assert p["Xn"][:, -1] == pytest.approx(np.r_[th1, 0, 0, 0], abs=0)
            assert np.all(p["An"][:, [0, -1]] == 0)
        for key in (("Xn", "Xm") if tr == "hermite_simpson" else ("Xn",)):
            inner = slice(1, None) if key == "Xm" else slice(1, -1)
            assert np.all(lo[0][key][:3, inner] == pr.theta_limits[:, :1])
            assert np.all(hi[0][key][:3, inner] == pr.theta_limits[:, 1:])
            assert np.all(np.isneginf(lo[0][key][3:, inner])) and np.all(np.isposinf(hi[0][key][3:, inner]))
        assert np.all(np.isneginf(lo[0]["An"][:, 1:-1])) and np.all(np.isposinf(hi[0]["An"][:, 1:-1]))
        sl, K = ocp._slices, ocp.config.n_points
        assert np.all(lbg[sl["dynamics"]] == 0) and np.all(ubg[sl["dynamics"]] == 0)
        assert ubg[sl["torque"]] == pytest.approx(np.tile(0.9 * pr.u_max, K), rel=1e-15)
        assert lbg[sl["torque"]] == pytest.approx(np.tile(-0.9 * pr.u_max, K), rel=1e-15)
        s = ocp.config.point_s()
        after = s >= 0.5
        assert after.sum() == (K + 1) // 2                      # seat-off itself is constrained
        assert np.all(np.isneginf(lbg[sl["zmp"]][~after])) and np.all(np.isposinf(ubg[sl["zmp"]][~after]))
        assert lbg[sl["zmp"]][after] == pytest.approx((pr.support[0] + 0.01) / 0.1, rel=1e-14)
        assert ubg[sl["zmp"]][after] == pytest.approx((pr.support[1] - 0.01) / 0.1, rel=1e-14)
        assert np.all(lbg[sl["contact"]] == CONTACT_MARGIN) and np.all(np.isposinf(ubg[sl["contact"]]))
        # parameters: target at the points, model, support, u_max (the reward's, without margins),
        # w_zmp at the points, the factor 1/2 and the objective's weights (the reward KL alone: 1)
        pv = ocp.parameters(pr)
        assert pv == pytest.approx(np.concatenate([_target(s), pr.params, pr.support, pr.u_max,
                                                   3 * s**2 - 2 * s**3, [0.5], [1.0]]), rel=1e-2, abs=1e-3)
        assert pv[:K] == pytest.approx(np.interp(s, pr.target_s, pr.target), rel=1e-15)
        assert pv[K:] == pytest.approx(np.concatenate([pr.params, pr.support, pr.u_max, 3 * s**2 - 2 * s**3, [0.5],
                                                       [1.0]]),
                                       rel=1e-15, abs=1e-16)
    pv = ocp.parameters(pr.with_(weights=RewardWeights(zmp="one", halve=False)))
    assert pv[-(ocp.config.n_points + 1):] == pytest.approx(np.ones(ocp.config.n_points + 1), abs=0)
    free = StandupOCP(OCPConfig(n_intervals=2, free_time=True, duration_bounds=(1.5, 4.0)))
    lbx, ubx, _, _ = free._bounds(pr)
    assert (lbx[-1], ubx[-1]) == (1.5, 4.0)


def test_chair_bounds(problem, ocp_for):
    pr = problem.with_(seat_off=0.5)
    ocp = ocp_for(chair=True)
    late = ocp_for(chair=True, seat_clearance_after=0.5)       # lifted from s = 1/2 + 1/2 = 1 (a point) on
    lbg_late = late._bounds(pr)[2][late._slices["seat"]]
    l1, l2 = pr.params[5], pr.params[6]
    z_seat = l1 * math.cos(pr.q_start[0]) + l2 * math.cos(pr.q_start[1])
    assert lbg_late[N] == pytest.approx(z_seat + 0.005, abs=1e-12)
    assert lbg_late[N - 1] == pytest.approx(z_seat - 1e-4, abs=1e-12)
    lbx, ubx, lbg, ubg = ocp._bounds(pr)
    lo, hi = ocp._unpack(lbx)[0]["Fs"], ocp._unpack(ubx)[0]["Fs"]
    s = ocp.config.point_s()
    seated = s < 0.5
    cap = 3 * pr.total_mass * pr.params[0]                  # three times the weight
    assert np.all(lo[0, seated] == -cap) and np.all(hi[0, seated] == cap)
    assert np.all(lo[1] == 0) and np.all(hi[1, seated] == cap)
    assert np.all(lo[:, ~seated] == 0) and np.all(hi[:, ~seated] == 0)
    sl = ocp._slices
    assert np.all(np.isneginf(lbg[sl["friction"]])) and np.all(ubg[sl["friction"]] == 0)
    # the ZMP (feet's centre of pressure) in the sole at every point, not only after seat-off
    assert np.all(np.isfinite(lbg[sl["zmp"]])) and np.all(np.isfinite(ubg[sl["zmp"]]))
    l1, l2 = pr.params[5], pr.params[6]
    z0 = l1 * math.cos(pr.q_start[0]) + l2 * math.cos(pr.q_start[1])
    x0 = l1 * math.sin(pr.q_start[0]) + l2 * math.sin(pr.q_start[1])
    K = N + 1
    zl, xl = lbg[sl["seat"]][:K], lbg[sl["seat"]][K:]
    zu, xu = ubg[sl["seat"]][:K], ubg[sl["seat"]][K:]
    lifted = s >= 0.55
    # on the seat: the hip within 0.1 mm of where it sat; lifted: at least 5 mm above it
    assert zl[seated] == pytest.approx(z0 - 1e-4, abs=1e-12) and zu[seated] == pytest.approx(z0 + 1e-4, abs=1e-12)
    assert xl[seated] == pytest.approx(x0 - 1e-4, abs=1e-12) and xu[seated] == pytest.approx(x0 + 1e-4, abs=1e-12)
    assert zl[lifted] == pytest.approx(z0 + 0.005, abs=1e-12) and np.all(np.isposinf(zu[~seated]))
    assert np.all(np.isneginf(xl[~seated])) and np.all(np.isposinf(xu[~seated]))
    between = ~seated & ~lifted
    assert np.all(zl[between] == pytest.approx(z0 - 1e-4, abs=1e-12))


def test_a_known_defect_is_reported_with_its_interval(problem, ocp_for):
    """A guess that satisfies the dynamics except for a 0.02 rad jump of the knee at node 3: the worst
    row is the defect of interval 2 (node 2 -> 3), 0.02 rad, named."""
    ocp = ocp_for()
    parts, T = ocp._unpack(ocp.initial_guess(problem))
    # make the guess dynamically consistent: integrate the trapezoidal rule from node 0
    h = T / N
    X = parts["Xn"]
    for k in range(N):
        X[3:, k + 1] = X[3:, k] + h / 2 * (parts["An"][:, k] + parts["An"][:, k + 1])
        X[:3, k + 1] = X[:3, k] + h / 2 * (X[3:, k] + X[3:, k + 1])
    X[1, 3] += 0.02
    w = ocp._pack(parts, T)
    _, g = nlp_functions(ocp)(w, ocp.parameters(problem))
    g = np.asarray(g).ravel()
    lbg, ubg = np.zeros(g.size), np.zeros(g.size)       # only the dynamics matter here: all rows = 0
    dyn = g[ocp._slices["dynamics"]]
    assert np.abs(dyn).max() == pytest.approx(0.02, rel=1e-12)
    assert np.flatnonzero(np.abs(dyn) > 1e-9).tolist() == [6 * 2 + 1, 6 * 3 + 1]
    other = np.zeros(g.size, dtype=bool)
    other[ocp._slices["dynamics"]] = True
    lbg[~other], ubg[~other] = -np.inf, np.inf
    t_pts = ocp.config.point_s() * T
    v = ocp._nlp_violation(g, lbg, ubg, t_pts)
    assert v.constraint == "dynamics (collocation defect)" and v.detail == "interval 2"
    assert v.amount == pytest.approx(0.02, rel=1e-12) and v.t == pytest.approx(t_pts[2])
    assert v.unit == "rad or rad/s"
    # below 1e-6 nothing is reported; another group's violation is not a defect
    assert ocp._nlp_violation(np.where(other, 0.0, g), lbg, ubg, t_pts) is None
    ubg2 = ubg.copy()
    ubg2[ocp._slices["torque"]] = g[ocp._slices["torque"]] - 0.5
    assert ocp._nlp_violation(np.where(other, 0.0, g), lbg, ubg2, t_pts) is None


@pytest.fixture(scope="module")
def solved(problem, ocp_for):
    return ocp_for().solve(problem)


def test_small_solve_is_consistent_with_an_independent_evaluation(problem, solved, ocp_for):
    r = solved
    assert r.success, r.message
    assert r.status == r.message == "Solve_Succeeded" and r.method == "ocp_trapezoidal"
    assert r.max_violation == 0.0 and r.violations == {}
    assert r.t == pytest.approx(np.linspace(0, problem.duration, N + 1), abs=1e-14)
    assert r.s == pytest.approx(np.linspace(0, 1, N + 1), abs=1e-15) and r.duration == problem.duration
    ref = independent_rows(ocp_for(), problem, r.extra["w"]["x"], OCPConfig().regularisation)
    assert r.q == pytest.approx(ref["q"].T, abs=1e-14) and r.qdd == pytest.approx(ref["qdd"].T, abs=1e-14)
    assert r.u == pytest.approx(ref["u"], rel=1e-9, abs=1e-12) and r.zmp == pytest.approx(ref["zmp_m"], rel=1e-9)
    assert r.reward == pytest.approx(ref["reward"], rel=1e-12)
    assert r.kl == pytest.approx(ref["kl"], rel=1e-10) and r.objective == pytest.approx(ref["f"], rel=1e-10)
    assert r.extra["kl_without_regularisation"] == pytest.approx(ref["kl"], rel=1e-10)
    assert r.extra["regularisation_term"] == pytest.approx(ref["reg"], rel=1e-10)
    assert 0 < r.extra["build_time_s"] < 30 and 0 < r.wall_time < 30
    assert 3 <= r.nit < 200 and r.nfev >= r.nit
    assert np.all(np.abs(r.u) <= problem.u_max * (1 + 1e-8))
    after = r.s >= problem.seat_off
    assert np.all(r.zmp[after] >= problem.support[0] - 1e-9) and np.all(r.zmp[after] <= problem.support[1] + 1e-9)
    assert r.q[0] == pytest.approx(problem.q_start, abs=1e-9) and r.q[-1] == pytest.approx(problem.q_end, abs=1e-9)
    # verification: the constraints between nodes and a 1 kHz tracking re-simulation
    if r.extra["fine_grid_max_violation"] == 0:
        assert r.extra["fine_grid_worst"] == "none"
    else:
        assert "violated by" in r.extra["fine_grid_worst"]
    assert r.extra["fine_grid_kl"] == pytest.approx(r.kl, rel=0.1)      # N = 6: O(h^2) with h = T / 6
    assert 0 < r.extra["tracking_drift_max_deg"] < 1.0 and r.extra["tracking_drift_final_deg"] < 1.0
    assert len(r.extra["tracking_max_abs_u"]) == 3


def test_verify_checks_the_fine_grid_and_a_tracking_rollout(problem, solved, ocp_for):
    ocp = ocp_for()
    v = ocp.verify(problem, solved, refine=4)
    assert set(v) == {"fine_grid_max_violation", "fine_grid_worst", "fine_grid_kl", "tracking_drift_max_deg",
                      "tracking_drift_final_deg", "tracking_max_abs_u"}
    t_fine = np.linspace(0, solved.duration, 4 * N + 1)
    q, qd, a = interpolate_solution(solved.t, solved.q, solved.qd, solved.qdd, "trapezoidal", t_fine)
    mf = model_functions()
    zmp = np.array([float(mf["zmp"](q[k], qd[k], a[k], problem.params)[0]) for k in range(t_fine.size)])
    u = np.array([np.asarray(mf["id"](q[k], qd[k], a[k], problem.params)[1]).ravel() for k in range(t_fine.size)])
    s = t_fine / solved.duration
    kl = kl_divergence(problem.target_at(s), total_reward(s, zmp, u, problem.support, problem.u_max), s)
    assert v["fine_grid_kl"] == pytest.approx(kl, rel=1e-9)
    exc_u = np.max(np.abs(u) - problem.u_max)
    after = s >= problem.seat_off
    exc_z = 1e3 * np.max(np.maximum(problem.support[0] - zmp[after], zmp[after] - problem.support[1]))
    assert v["fine_grid_max_violation"] == pytest.approx(max(0.0, exc_u, exc_z), rel=1e-6, abs=1e-9)
    # the re-simulation runs at 1 kHz whatever the refinement of the constraint grid
    other = ocp.verify(problem, solved, refine=2)
    assert other["tracking_drift_max_deg"] == v["tracking_drift_max_deg"]
    assert other["fine_grid_kl"] != v["fine_grid_kl"]
    assert 0.5 < max(v["tracking_max_abs_u"]) < 2 * max(problem.u_max)


def test_warm_start_and_rebuild_free_resolve(problem, solved, ocp_for):
    ocp = ocp_for()
    other = problem.with_(target=np.clip(problem.target * 1.05, 1e-3, 1.0))
    cold = ocp.solve(other, verify=False)
    warm = ocp.solve(other, warm_start=solved.extra["w"], verify=False)
    last = ocp.solve(other, warm_start=True, verify=False)        # from the last success (warm)
    assert cold.success and warm.success and last.success
    assert warm.nit < cold.nit and last.nit < cold.nit
    assert warm.kl == pytest.approx(cold.kl, rel=1e-4) and last.kl == pytest.approx(cold.kl, rel=1e-4)
    assert "verify" not in cold.extra and "fine_grid_kl" not in cold.extra
    with pytest.raises(ValueError, match=rf"^initial_guess has 3 entries; this OCP takes a vector of {ocp._nw} decision variables$"):
        ocp.solve(problem, initial_guess=np.zeros(3))
    same = ocp.solve(problem, verify=False, initial_guess=ocp.initial_guess(problem))
    assert same.kl == pytest.approx(solved.kl, rel=1e-9) and same.nit == solved.nit


def test_solver_failure_names_what_cannot_be_met(problem, ocp_for):
    ocp = ocp_for()
    res = ocp.solve(problem.with_(duration=0.25), verify=False)
    assert not res.success and res.status != "Solve_Succeeded"
    assert res.message.startswith(res.status + ": ")
    worst = max(res.violations.values(), key=lambda v: v.amount)
    assert res.message.startswith(f"{res.status}: cannot meet {worst}")     # then the limits it sits at, if any
    assert res.max_violation == pytest.approx(worst.amount) and worst.amount > 1e-6


def test_multistart_reports_each_start_and_keeps_the_best(problem):
    ocp = StandupOCP(OCPConfig(n_intervals=N))
    t0 = time.perf_counter()
    res = ocp.solve_multistart(problem, starts=3, amplitude_deg=15.0, seed=7)
    took = time.perf_counter() - t0
    runs = res.extra["multistart"]
    rng = np.random.default_rng(7)
    expect_bumps = [[0.0, 0.0, 0.0]] + [np.degrees(np.radians(rng.uniform(-15.0, 15.0, 3))).tolist() for _ in range(2)]
    assert [r["start"] for r in runs] == [0, 1, 2]
    assert np.array([r["bump_deg"] for r in runs]) == pytest.approx(np.array(expect_bumps), abs=1e-12)
    for key in ("x", "lam_x", "lam_g"):                        # the next warm start continues from the best
        np.testing.assert_array_equal(ocp._warm[key], res.extra["w"][key])   # (a copy of its own)
    for k, r in enumerate(runs):       # each start is the single solve from its guess
        one = ocp.solve(problem, verify=False,
                        initial_guess=ocp.initial_guess(problem, None if k == 0 else np.radians(r["bump_deg"])))
        assert r["kl"] == pytest.approx(one.kl, rel=1e-9) and r["success"] == one.success
        assert r["iterations"] == one.nit
    ok = [r for r in runs if r["success"]]
    assert res.success and res.kl == min(r["kl"] for r in ok)
    assert runs[res.extra["multistart_best_start"]]["kl"] == res.kl
    assert max(r["wall_time_s"] for r in runs) <= res.wall_time <= took     # the starts may run in parallel
    assert "fine_grid_kl" in res.extra                          # the best one is verified
    for bad in (0, 1.5, None):
        with pytest.raises(ValueError, match=rf"^starts = {bad!r}: need an integer >= 1$"):
            ocp.solve_multistart(problem, starts=bad)
    one = ocp.solve_multistart(problem, starts=1, verify=False)
    assert len(one.extra["multistart"]) == 1 and "fine_grid_kl" not in one.extra
    # the defaults: 8 starts, bumps of up to 20 deg, seed 0
    default = ocp.solve_multistart(problem, verify=False)
    rng = np.random.default_rng(0)
    bumps = [[0.0] * 3] + [np.degrees(np.radians(rng.uniform(-20.0, 20.0, 3))).tolist() for _ in range(7)]
    assert np.array([r["bump_deg"] for r in default.extra["multistart"]]) == pytest.approx(np.array(bumps), abs=1e-12)


def test_chair_and_free_time_solves(problem, ocp_for):
    """Chair model: the seat force is reported and zero from seat-off; the 1 kHz re-simulation has no
    chair, so its figures are NaN, not numbers.  Free time: T is a variable within its bounds."""
    res = ocp_for(chair=True).solve(problem)
    assert res.success, res.message
    sf = res.extra["seat_force"]
    assert sf.shape == (N + 1, 2) and np.all(sf[res.s >= problem.seat_off] == 0) and sf[0, 1] > 1.0
    assert math.isnan(res.extra["tracking_drift_max_deg"]) and math.isnan(res.extra["tracking_drift_final_deg"])
    assert res.extra["tracking_max_abs_u"] is None and np.isfinite(res.extra["fine_grid_kl"])
    ref = independent_rows(ocp_for(chair=True), problem, res.extra["w"]["x"], OCPConfig().regularisation)
    assert res.extra["kl_without_regularisation"] == pytest.approx(ref["kl"], rel=1e-10)
    # the reported torques and ZMP are the chair model's (the NLP rows, checked row by row above)
    chair = ocp_for(chair=True)
    g = np.asarray(nlp_functions(chair)(res.extra["w"]["x"], chair.parameters(problem))[1]).ravel()
    assert res.u.reshape(-1) == pytest.approx(g[chair._slices["torque"]], rel=1e-9, abs=1e-12)
    assert res.zmp == pytest.approx(0.1 * g[chair._slices["zmp"]], rel=1e-9, abs=1e-12)
    assert np.max(np.abs(res.u - ref["u"])) > 0.1                 # not the chair-less torques
    free = StandupOCP(OCPConfig(n_intervals=8, free_time=True, duration_bounds=(1.5, 4.0)))
    r = free.solve(problem, verify=False)
    # (Ipopt relaxes every bound by bound_relax_factor = 1e-8 of its size: T may end 4e-8 s beyond it)
    assert r.success and 1.5 - 1.5e-8 <= r.duration <= 4.0 + 4e-8 and r.duration != problem.duration
    assert r.t == pytest.approx(np.linspace(0, r.duration, 9), abs=1e-12)


def test_solve_is_quiet_and_a_first_warm_start_is_cold(problem, capfd):
    ocp = StandupOCP(OCPConfig(n_intervals=N))
    capfd.readouterr()
    warm = ocp.solve(problem, warm_start=True, verify=False)       # nothing to warm-start from yet
    out, err = capfd.readouterr()
    assert out == "" and err == ""                                  # print_level 0: no Ipopt banner or timing
    cold = ocp.solve(problem, verify=False)
    assert warm.success and warm.kl == cold.kl and warm.nit == cold.nit


def test_failed_solves_say_why(problem, solved):
    """Stopped at once (max_iter = 0) from the optimum with a 0.02 rad/s jump of the knee rate at node
    3: the worst violation is that collocation defect, named by interval; from the optimum itself
    nothing is violated and the message says the solver stopped."""
    ocp = StandupOCP(OCPConfig(n_intervals=N, max_iter=0))
    parts, T = ocp._unpack(solved.extra["w"]["x"].copy())      # (_unpack gives views)
    parts["Xn"][4, 3] += 0.02
    res = ocp.solve(problem, initial_guess=ocp._pack(parts, T), verify=False)
    assert not res.success and res.status == "Maximum_Iterations_Exceeded"
    v = res.violations["dynamics"]
    assert set(res.violations) == {"dynamics"} and v.constraint == "dynamics (collocation defect)"
    # node 3 ends interval 2 and starts interval 3: both defects are the 0.02 jump (which one is the
    # larger by rounding depends on the optimum), each named with the time of its first node
    assert v.amount == pytest.approx(0.02, rel=1e-9) and v.detail in ("interval 2", "interval 3")
    assert v.t == solved.t[int(v.detail.split()[-1])]
    assert res.max_violation == v.amount and res.message == f"Maximum_Iterations_Exceeded: cannot meet {v}"
    still = ocp.solve(problem, warm_start=solved.extra["w"], verify=False)
    assert not still.success and still.violations == {} and still.max_violation == 0.0
    assert still.message == "Maximum_Iterations_Exceeded: the solver stopped without converging"


def test_starting_points_are_used(problem, solved, ocp_for):
    """A warm start (point, multipliers, small mu) from a problem's own optimum ends in a few
    iterations; a cold start from that point in fewer than from the minimum-jerk guess."""
    ocp = ocp_for()
    warm = ocp.solve(problem, warm_start=solved.extra["w"], verify=False)
    assert warm.success and warm.nit <= 3 and warm.kl == pytest.approx(solved.kl, rel=1e-6)
    # the monotone barrier update (the default; mu from its initial value down) is the one for which a
    # cold start from the optimum saves iterations; the adaptive one restarts mu from the point's
    # complementarity and may not
    mono = StandupOCP(OCPConfig(n_intervals=N, ipopt={"ipopt.mu_strategy": "monotone"}))
    first = mono.solve(problem, verify=False)
    cold = mono.solve(problem, initial_guess=solved.extra["w"]["x"], verify=False)
    assert cold.success and cold.nit < first.nit and cold.kl == pytest.approx(solved.kl, rel=1e-6)
    assert first.kl == pytest.approx(solved.kl, rel=1e-6)


def test_the_configured_kl_variant_is_reported(problem, ocp_for):
    ocp = ocp_for(transcription="trapezoidal", regularisation=1e-3, kl_variant="normalised")
    res = ocp.solve(problem, verify=False)
    assert res.success, res.message
    s = res.s
    assert res.kl == pytest.approx(kl_divergence(problem.target_at(s), res.reward, s, "normalised"), rel=1e-10)
    assert res.kl == pytest.approx(res.extra["kl_without_regularisation"], rel=1e-10)
    assert abs(res.kl - kl_divergence(problem.target_at(s), res.reward, s, "generalised")) > 1e-4


def _fine_eval(problem, res, transcription, refine, kl_variant="generalised", seat=None):
    """The verification's fine grid, recomputed here: the transcription's interpolants on a grid
    ``refine`` x finer, the model's ZMP and torques (with the seat force, if any), the KL."""
    from ocp.evaluate import evaluate_trajectory
    t_fine = np.linspace(0, res.duration, (res.t.size - 1) // (2 if transcription == "hermite_simpson" else 1)
                         * refine + 1)
    q, qd, a = interpolate_solution(res.t, res.q, res.qd, res.qdd, transcription, t_fine)
    sf = None if seat is None else np.column_stack([np.interp(t_fine, res.t, seat[:, j]) for j in range(2)])
    return evaluate_trajectory(problem, t_fine, q, qd, a, kl_variant, seat=sf)


def test_verify_in_every_configuration(problem, solved, ocp_for):
    """verify() on Hermite-Simpson (its own interpolants), the normalised KL, the chair model (the seat
    force interpolated onto the fine grid; no re-simulation), and the 1 kHz re-simulation replayed
    here: samples 0, 1 ms, ..., T inclusive, from rest at the seated posture, with feed-forward."""
    from ocp.rollout import run_rollout
    hs = ocp_for(transcription="hermite_simpson")
    r = hs.solve(problem, verify=False)
    v = hs.verify(problem, r, refine=3)
    ref = _fine_eval(problem, r, "hermite_simpson", 3)
    assert v["fine_grid_kl"] == pytest.approx(ref.kl, rel=1e-12)
    assert v["fine_grid_max_violation"] == ref.max_violation
    t_sim = np.arange(0, 3001) * 0.001                  # the HS plan's re-simulation follows its own interpolant
    qs, qds, qdds = interpolate_solution(r.t, r.q, r.qd, r.qdd, "hermite_simpson", t_sim)
    ro = run_rollout(problem.params, np.array([60.0, 60.0, 40.0]), np.array([2.0, 2.0, 1.5]),     # default gains
                     problem.q_start, np.zeros(3), relative_angles(qs), relative_angles(qds), relative_angles(qdds),
                     0.001, True)
    assert v["tracking_max_abs_u"] == np.max(np.abs(ro.u), axis=0).tolist()
    assert hs.verify(problem, r) == hs.verify(problem, r, refine=10)      # the default refinement
    assert "seat_force" not in r.extra
    nz = ocp_for(transcription="trapezoidal", regularisation=1e-3, kl_variant="normalised")
    rn = nz.solve(problem, verify=False)
    assert nz.verify(problem, rn, refine=3)["fine_grid_kl"] == pytest.approx(
        _fine_eval(problem, rn, "trapezoidal", 3, "normalised").kl, rel=1e-12)
    ch = ocp_for(chair=True)
    rc = ch.solve(problem, verify=False)
    vc = ch.verify(problem, rc, refine=3)
    refc = _fine_eval(problem, rc, "trapezoidal", 3, seat=rc.extra["seat_force"])
    assert set(vc) == {"fine_grid_max_violation", "fine_grid_worst", "fine_grid_kl", "tracking_drift_max_deg",
                       "tracking_drift_final_deg", "tracking_max_abs_u"}
    assert vc["fine_grid_kl"] == pytest.approx(refc.kl, rel=1e-12)
    assert vc["fine_grid_max_violation"] == refc.max_violation
    assert vc["fine_grid_worst"] == (str(refc.worst()) if refc.worst() else "none")
    # the re-simulation
    v = ocp_for().verify(problem, solved, refine=2)
    t_sim = np.arange(0, 3001) * 0.001
    qs, qds, qdds = interpolate_solution(solved.t, solved.q, solved.qd, solved.qdd, "trapezoidal", t_sim)
    ro = run_rollout(problem.params, np.array([60.0, 60.0, 40.0]), np.array([2.0, 2.0, 1.5]), problem.q_start, np.zeros(3),
                     relative_angles(qs), relative_angles(qds), relative_angles(qdds), 0.001, True)
    assert ro.status == 0
    drift = np.degrees(np.max(np.abs(relative_angles(ro.q) - relative_angles(qs)), axis=1))
    assert v["tracking_drift_max_deg"] == drift.max() and v["tracking_drift_final_deg"] == drift[-1]
    assert v["tracking_max_abs_u"] == np.max(np.abs(ro.u), axis=0).tolist()
    assert v["fine_grid_worst"] == (str(_fine_eval(problem, solved, "trapezoidal", 2).worst() or "none"))


def test_defect_report_uses_the_real_bounds(problem, solved, ocp_for):
    """With every row's real bounds: a defect is reported only when it is the worst excess of all
    rows (a torque row 0.5 N m below its lower bound wins over a 0.02 defect); satisfied rows with
    finite bounds add nothing; on Hermite-Simpson interval k starts at point 2k."""
    ocp = ocp_for()
    lbx, ubx, lbg, ubg = ocp._bounds(problem)
    g = np.asarray(nlp_functions(ocp)(solved.extra["w"]["x"], ocp.parameters(problem))[1]).ravel().copy()
    sl = ocp._slices
    g[sl["dynamics"].start + 6 * 4] = -0.02            # interval 4, first row: a negative defect
    v = ocp._nlp_violation(g, lbg, ubg, solved.t)
    assert v is not None and v.detail == "interval 4" and v.amount == pytest.approx(0.02, rel=1e-9)
    g2 = g.copy()
    g2[sl["torque"].start + 3] = lbg[sl["torque"].start + 3] - 0.5      # knee at point 1, under its limit
    assert ocp._nlp_violation(g2, lbg, ubg, solved.t) is None
    hs = ocp_for(transcription="hermite_simpson")
    gh = np.zeros(hs._slices["dynamics"].stop)
    gh[12 * 3 + 2] = 0.03                                # interval 3 (12 rows each: midpoint, Simpson)
    t_hs = np.linspace(0, 3, 2 * N + 1)
    vh = hs._nlp_violation(gh, np.zeros(gh.size), np.zeros(gh.size), t_hs)
    assert vh.detail == "interval 3" and vh.t == t_hs[6] and vh.amount == pytest.approx(0.03)


# --- composable terms (ocp/terms.py) ------------------------------------------------------------------
def test_quadrature_weights_hand_values():
    from ocp.terms import quadrature_weights
    s = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    assert quadrature_weights(s, "trapezoidal") == pytest.approx([0.125, 0.25, 0.25, 0.25, 0.125], abs=1e-15)
    # Simpson on two intervals of 0.5 (node, midpoint, node): h / 6 (1, 4, 1) each
    assert quadrature_weights(s, "hermite_simpson") == pytest.approx([1 / 12, 4 / 12, 2 / 12, 4 / 12, 1 / 12], abs=1e-15)


@pytest.mark.parametrize("transcription", ["trapezoidal", "hermite_simpson"])
def test_objective_terms_match_an_independent_evaluation(problem, rng, transcription):
    """The NLP objective of a weighted sum of every kind of term, at a perturbed guess, against the
    terms computed here: effort T int sum (u / u_max)^2, tracking of a coarse reference (interpolated
    here) over s and over t, a user's expression integrated over t and one taken at the end; new
    weights and references change the objective without a rebuild."""
    from ocp.terms import ControlEffort, Expression, RewardKL, Tracking
    s_ref = np.linspace(0, 1, 5)
    ref = rng.uniform(-0.5, 0.5, (5, 3))
    t_ref = np.linspace(0, 2.0, 7)
    ref_t = rng.uniform(-0.5, 0.5, (7, 3))
    terms = (RewardKL(weight=0.7), ControlEffort(weight=2.0), Tracking(ref, s_ref=s_ref, joint_weights=(1, 2, 3), weight=0.5),
             Tracking(ref_t, t_ref=t_ref, weight=0.25, name="tracking in time"),
             Expression(lambda t, q, qd, qdd, u, zmp: ca.sumsqr(qdd) * t, weight=1e-3, name="t qdd^2"),
             Expression(lambda t, q, qd, qdd, u, zmp: (q[2] - 0.1) ** 2, over="end", weight=3.0, name="end"))
    pr = problem.with_(objective=terms, duration=2.0)
    ocp = StandupOCP(OCPConfig(n_intervals=N, transcription=transcription, regularisation=0.0), objective=terms)
    w = ocp.initial_guess(pr) * (1 + 0.05 * rng.standard_normal(ocp._nw))
    pv = ocp.parameters(pr)
    f = float(nlp_functions(ocp)(w, pv)[0])
    rows = independent_rows(ocp, pr, w, 0.0) if transcription == "trapezoidal" else None
    parts, T = ocp._unpack(w)
    X, A = parts["Xn"], parts["An"]
    if transcription == "hermite_simpson":
        X = np.empty((6, 2 * N + 1)); A = np.empty((3, 2 * N + 1))
        X[:, 0::2], X[:, 1::2], A[:, 0::2], A[:, 1::2] = parts["Xn"], parts["Xm"], parts["An"], parts["Am"]
    q, qd, qdd = _lc(X[:3]), _lc(X[3:]), _lc(A)
    s = ocp.config.point_s()
    wq = np.zeros_like(s)
    if transcription == "hermite_simpson":       # Simpson per interval
        for k in range(N):
            wq[2 * k:2 * k + 3] += np.array([1, 4, 1]) / (6 * N)
    else:
        wq[:-1] += 0.5 / N
        wq[1:] += 0.5 / N
    mf = model_functions()
    u = np.array([np.asarray(mf["id"](q[:, k], qd[:, k], qdd[:, k], pr.params)[1]).ravel() for k in range(s.size)])
    zmp = np.array([float(mf["zmp"](q[:, k], qd[:, k], qdd[:, k], pr.params)[0]) for k in range(s.size)])
    r = total_reward(s, zmp, u, pr.support, pr.u_max, pr.weights)
    kl = kl_divergence(pr.target_at(s), r, s, "generalised")
    th = relative_angles(q.T)
    effort = T * np.dot(wq, np.sum((u / pr.u_max) ** 2, axis=1))
    ref_s = np.column_stack([np.interp(s, s_ref, ref[:, j]) for j in range(3)])
    track_s = np.dot(wq, np.sum(np.array([1, 2, 3]) * (th - ref_s) ** 2, axis=1))
    ref_at_t = np.column_stack([np.interp(s * 2.0, t_ref, ref_t[:, j]) for j in range(3)])
    track_t = T * np.dot(wq, np.sum((th - ref_at_t) ** 2, axis=1))
    user = T * np.dot(wq, np.sum(qdd**2, axis=0) * s * T)
    end = (q[2, -1] - 0.1) ** 2
    expect = 0.7 * kl + 2.0 * effort + 0.5 * track_s + 0.25 * track_t + 1e-3 * user + 3.0 * end
    assert f == pytest.approx(expect, rel=1e-10)
    if rows is not None:
        assert rows["kl"] == pytest.approx(kl, rel=1e-12)
    assert min(0.7 * kl, 2.0 * effort, 0.5 * track_s, 0.25 * track_t, 1e-3 * user, 3.0 * end) > 1e-4 * expect
    # new numbers, same NLP: weights and the reference are parameters
    solver = ocp.solver
    pr2 = pr.with_(objective=(RewardKL(weight=0.7), ControlEffort(weight=1.0), Tracking(ref * 0, s_ref=s_ref, weight=0.5),
                              terms[3], terms[4], terms[5]))
    f2 = float(nlp_functions(ocp)(w, ocp.parameters(pr2))[0])
    track_0 = np.dot(wq, np.sum(th**2, axis=1))
    assert f2 == pytest.approx(expect - effort - 0.5 * track_s + 0.5 * track_0, rel=1e-10)
    ocp._select(pr2)
    assert ocp.solver is solver


def test_structure_changes_rebuild_and_switching_back_reuses(problem, ocp_for):
    from ocp.terms import ControlEffort, PathConstraint
    ocp = StandupOCP(OCPConfig(n_intervals=N))
    kl_solver = ocp.solver
    r1 = ocp.solve(problem, verify=False)
    pe = problem.with_(objective=(ControlEffort(),))
    r2 = ocp.solve(pe, verify=False)
    assert ocp.solver is not kl_solver and r2.success and set(r2.extra["terms"]) == {"ControlEffort"}
    assert np.isnan(r2.extra["kl_without_regularisation"])
    effort_solver = ocp.solver
    r3 = ocp.solve(problem, verify=False)
    assert ocp.solver is kl_solver and r3.kl == pytest.approx(r1.kl, rel=1e-12)
    ocp.solve(pe.with_(objective=(ControlEffort(weight=3.0),)), verify=False)
    assert ocp.solver is effort_solver                                  # a weight is a number, not structure
    pc = PathConstraint(lambda t, q, qd, qdd, u, zmp: qd[2], -5.0, 5.0, name="hip rate")
    ocp.solve(pe.with_(constraints=(pc,)), verify=False)
    assert ocp.solver is not effort_solver


def test_path_constraint_rows_bounds_and_violation_names_it(problem, rng):
    """A user's path constraint: its rows are fn at the points, its bounds those given where s is in
    [s_from, s_to] (free elsewhere), and an impossible one is reported under its name and unit."""
    from ocp.evaluate import evaluate_trajectory
    from ocp.terms import PathConstraint
    pc = PathConstraint(lambda t, q, qd, qdd, u, zmp: ca.vertcat(q[2] - q[1], u[0] * t), lower=(-0.2, -50.0),
                        upper=(0.9, 50.0), name="hip and ankle", unit="rad or N m s", s_from=0.3, s_to=0.7)
    pr = problem.with_(constraints=(pc,))
    ocp = StandupOCP(OCPConfig(n_intervals=N), constraints=(pc,))
    w = ocp.initial_guess(pr) * (1 + 0.05 * rng.standard_normal(ocp._nw))
    g = np.asarray(nlp_functions(ocp)(w, ocp.parameters(pr))[1]).ravel()
    rows = independent_rows(ocp, pr, w, 0.0)
    q, u, s = rows["q"], rows["u"], ocp.config.point_s()
    T = ocp._unpack(w)[1]
    got = g[ocp._slices["user:hip and ankle"]].reshape(2, -1, order="F")
    assert got[0] == pytest.approx(q[2] - q[1], rel=1e-12) and got[1] == pytest.approx(u[:, 0] * s * T, rel=1e-12)
    lbx, ubx, lbg, ubg = ocp._bounds(pr)
    lo = lbg[ocp._slices["user:hip and ankle"]].reshape(2, -1, order="F")
    hi = ubg[ocp._slices["user:hip and ankle"]].reshape(2, -1, order="F")
    on = (s >= 0.3) & (s <= 0.7)
    assert np.all(lo[:, on] == np.array([[-0.2], [-50.0]])) and np.all(hi[:, on] == np.array([[0.9], [50.0]]))
    assert np.all(np.isneginf(lo[:, ~on])) and np.all(np.isposinf(hi[:, ~on]))
    # impossible: the hip straighter than it can be mid-motion
    bad = PathConstraint(lambda t, q, qd, qdd, u, zmp: q[2] - q[1], lower=3.0, name="hip beyond range", unit="rad",
                         s_from=0.4, s_to=0.6)
    res = StandupOCP(OCPConfig(n_intervals=N), constraints=(bad,)).solve(problem.with_(constraints=(bad,)), verify=False)
    assert not res.success and "hip beyond range" in res.message and "rad" in res.message
    ev = evaluate_trajectory(problem.with_(constraints=(bad,)), res.t, res.q, res.qd, res.qdd)
    v = ev.violations["hip beyond range"]
    th = relative_angles(res.q)[:, 2]
    sel = (res.s >= 0.4) & (res.s <= 0.6)
    assert v.amount == pytest.approx(np.max(3.0 - th[sel]), rel=1e-12) and v.unit == "rad"


def test_terms_refuse_bad_input_by_name(problem):
    from ocp.terms import ControlEffort, Expression, PathConstraint, Tracking
    with pytest.raises(ProblemError, match=r"tracking: theta_ref must be \(M, 3\) for model fatip3 \(ankle, knee, hip\)"):
        problem.with_(objective=(Tracking(np.zeros((4, 2)), s_ref=np.linspace(0, 1, 4)),))
    with pytest.raises(ProblemError, match=r"give the reference's sample times as s_ref .* one of them"):
        problem.with_(objective=(Tracking(np.zeros((4, 3))),))
    with pytest.raises(ProblemError, match=r"objective term ControlEffort: weight = nan must be a finite number >= 0"):
        problem.with_(objective=(ControlEffort(weight=float("nan")),))
    with pytest.raises(ProblemError, match=r"objective: two terms are labelled 'ControlEffort'; give them different names"):
        problem.with_(objective=(ControlEffort(), ControlEffort(weight=2.0)))
    with pytest.raises(ProblemError, match=r"the objective has no term"):
        problem.with_(objective=())
    with pytest.raises(ProblemError, match=r"is not an ocp.terms term"):
        problem.with_(objective=("effort",))
    f = lambda t, q, qd, qdd, u, zmp: q[0]                                      # noqa: E731
    with pytest.raises(ProblemError, match=r"two path constraints are named 'a'"):
        problem.with_(constraints=(PathConstraint(f, 0, 1, name="a"), PathConstraint(f, 0, 2, name="a")))
    with pytest.raises(ProblemError, match=r"constraint 'b': lower 1.0 > upper 0.0"):
        problem.with_(constraints=(PathConstraint(f, 1.0, 0.0, name="b"),))
    with pytest.raises(ProblemError, match=r"constraint 'c': lower must be one number or 1, not NaN"):
        problem.with_(constraints=(PathConstraint(f, float("nan"), 0.0, name="c"),))
    with pytest.raises(ProblemError, match=r"mine: fn\(t, q, qd, qdd, u, zmp\) failed on CasADi symbols .*IndexError"):
        problem.with_(objective=(Expression(lambda t, q, qd, qdd, u, zmp: [][0], name="mine"),))
    with pytest.raises(ProblemError, match=r"mine: an objective term's fn must return a scalar"):
        problem.with_(objective=(Expression(lambda t, q, qd, qdd, u, zmp: q, name="mine"),))
    with pytest.raises(ProblemError, match=r"the objective's reward KL needs a target profile"):
        problem.with_(target_s=None, target=None)
    timed = problem.with_(objective=(Tracking(np.zeros((2, 3)), t_ref=(0.0, 3.0)),))
    ocp = StandupOCP(OCPConfig(n_intervals=N, free_time=True), objective=timed.objective)
    with pytest.raises(ProblemError, match=r"tracking: a reference in time t_ref needs a fixed-time OCP"):
        ocp.solve(timed)


def test_lifted_formulation_has_the_same_optimum(problem, ocp_for):
    """Joint torques and ZMP as variables (the default for models with COM offsets or inertias) is
    the same NLP reduced differently: on fatip3 (plain by default) both give the same plan; the
    lifted rows vanish at the solution and the guess starts them on the model's own values."""
    plain = ocp_for()
    assert not plain._lifted and "lifted" not in plain._slices
    lifted = ocp_for(lifted=True)
    a, b = plain.solve(problem, verify=False), lifted.solve(problem, verify=False)
    assert a.success and b.success
    assert b.kl == pytest.approx(a.kl, rel=1e-5) and np.max(np.abs(a.q - b.q)) < 1e-4
    w = lifted.initial_guess(problem)
    g = np.asarray(nlp_functions(lifted)(w, lifted.parameters(problem))[1]).ravel()
    assert np.max(np.abs(g[lifted._slices["lifted"]])) < 1e-12
    parts, _ = lifted._unpack(b.extra["w"]["x"])
    assert np.max(np.abs(parts["Uv"].T - b.u)) < 1e-6 and np.max(np.abs(parts["Zv"].ravel() - b.zmp)) < 1e-7


def test_two_threads_solving_two_structures_on_one_ocp_get_each_its_own_answer(problem):
    """One StandupOCP used from two threads for problems of different structures at once (the KL and a
    control-effort objective): each call runs on its own structure's NLP, a call of the other structure
    waiting until it has ended, so every result equals the serial solve of its problem.  The threads
    are made to meet where it matters: thread "kl" pauses before evaluating its answer until thread
    "effort" has selected its structure (or, as it must, cannot: then "kl" goes on after 1 s); switching
    under a running call evaluated one structure's answer with the other's functions."""
    import threading
    from ocp.terms import ControlEffort
    pe = problem.with_(objective=(ControlEffort(),))
    serial = StandupOCP(OCPConfig(n_intervals=N))
    want = {"kl": serial.solve(problem, verify=False), "effort": serial.solve(pe, verify=False)}
    ocp = StandupOCP(OCPConfig(n_intervals=N))
    got, errors = {}, []
    effort_in = threading.Event()
    result = ocp._result

    def meeting(pr, *args, **kwargs):   # the solve's evaluation of its answer, after its solver call
        if threading.current_thread().name == "kl":
            effort_in.wait(timeout=1.0)
        else:
            effort_in.set()
        return result(pr, *args, **kwargs)

    ocp._result = meeting

    def run(name, pr):
        try:
            got[name] = ocp.solve(pr, verify=False)
        except Exception as exc:                   # noqa: BLE001 - reported below
            errors.append(exc)

    kl = threading.Thread(target=run, args=("kl", problem), name="kl")
    kl.start()
    while ocp._lease_users == 0 and kl.is_alive():  # "kl" holds its structure ...
        threading.Event().wait(0.001)
    effort = threading.Thread(target=run, args=("effort", pe), name="effort")
    effort.start()                                  # ... when "effort" asks for the other one
    for t in (kl, effort):
        t.join(timeout=120)
    assert not errors, errors
    for name in want:
        r = got[name]
        assert r.success and r.extra["terms"].keys() == want[name].extra["terms"].keys()
        for term, value in want[name].extra["terms"].items():
            assert r.extra["terms"][term] == pytest.approx(value, rel=1e-8), (name, term)
        assert r.objective == pytest.approx(want[name].objective, rel=1e-8)
        assert r.kl == pytest.approx(want[name].kl, rel=1e-8)
        assert np.allclose(r.q, want[name].q, atol=1e-7)
    assert ocp._lease_users == 0


def test_a_call_of_another_structure_inside_a_call_is_refused_not_a_deadlock(problem):
    """In one thread, a call for another structure while a call holds the OCP's structure would wait for
    itself: it is a RuntimeError naming the cause; the OCP works afterwards."""
    from ocp.terms import ControlEffort
    ocp = StandupOCP(OCPConfig(n_intervals=N))
    pe = problem.with_(objective=(ControlEffort(),))
    with ocp._lease(problem):
        assert ocp.initial_guess(problem).shape == (ocp._nw,)        # the same structure: nested is fine
        with pytest.raises(RuntimeError, match="another model or term structure"):
            ocp.solve(pe, verify=False)
    assert ocp._lease_users == 0
    assert ocp.solve(pe, verify=False).success and ocp.solve(problem, verify=False).success
