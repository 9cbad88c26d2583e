"""The Hermite-Simpson transcription of StandupOCP in stage-wise form, for the riccati backend of
:class:`ocp.fatrop.FatropOCP` (docs/solvers.md, "Hermite-Simpson (riccati)"); and one point's
objective and path rows (:func:`point_terms`), which the trapezoidal stage functions share.

StandupOCP's Hermite-Simpson form is the separated one (``StandupOCP._defects``): node states Xn,
accelerations An, and the interval midpoints' Xm, Am as variables, 2N + 1 points.  With the stage
state x_k = (theta_k, theta'_k, theta''_k) and the control u_k = (theta''_k+1, theta''_m) its rows
are explicit and linear in (x_k, u_k)::

    theta'_k+1 = theta'_k + h/6 (a_k + 4 a_m + a_k+1),  theta'_m = (theta'_k + theta'_k+1)/2 + h/8 (a_k - a_k+1),
    theta_k+1  = theta_k + h/6 (theta'_k + 4 theta'_m + theta'_k+1),
    theta_m    = (theta_k + theta_k+1)/2 + h/8 (theta'_k - theta'_k+1),

so the midpoint state is a function of the stage: its torque, ZMP and contact rows and its joint
limits (theta_m inside the range, bounds of Xm in StandupOCP) are path rows of the stage.  Per stage
the path rows are (node k: torques, ZMP, contact; midpoint: the same; theta_m); the terminal point
has the node's rows and as many unbounded ones (bounds -inf, +inf: a free slack) so that it has as
many rows as a stage (the C core's ngN == ng).  The objective: the KL with the trapezoid weights
over the 2N + 1 points, the regularisation over consecutive points (node - midpoint - node).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .collocation import StandupOCP, _ZMP_SCALE
from .kl import kl_divergence, trapezoid_weights

__all__ = ["point_terms", "stage_symbols", "hs_stage_functions", "hs_midpoint_gradient", "hs_stage_inputs",
           "hs_stage_vector", "hs_ocp_parts", "hs_bounds", "hs_multipliers", "NPK"]

#: a stage's own numbers (PK's rows): node k's (target, w_zmp, trapezoid weight, regularisation / ds),
#: then the midpoint's
NPK = 8


def stage_symbols(ocp: StandupOCP, nu: int, npk: int):
    """The stage functions' symbols: x (3n), u (nu), pk (npk), and pg = (model parameters, support (2),
    u_max (n), factor, KL weight, duration) as (pg, pm, sup, umax, half, wkl, T) (the trapezoidal stage
    functions take the step h = duration / N in T's place)."""
    model = ocp.model
    n = model.n
    x, u, pk = ca.SX.sym("x", 3 * n), ca.SX.sym("u", nu), ca.SX.sym("pk", npk)
    pm, sup, umax = ca.SX.sym("params", model.n_params), ca.SX.sym("support", 2), ca.SX.sym("u_max", n)
    half, wkl, T = ca.SX.sym("factor"), ca.SX.sym("kl_weight"), ca.SX.sym("T")
    pg = ca.vertcat(pm, sup, umax, half, wkl, T)
    return x, u, pk, (pg, pm, sup, umax, half, wkl, T)


def point_terms(model, th, thd, a, target, w_zmp, weight_kl, pm, sup, umax, half):
    """One point's (trapezoid-weighted generalised KL integrand, path rows (n + 2)) from the relative
    angles, rates and accelerations: path = (joint torques u (n), x_zmp / 0.1 m, vertical ground force /
    weight), the rows of StandupOCP's torque, zmp and contact groups at the point."""
    f = model.functions
    n = model.n
    Lc = ca.DM(np.tril(np.ones((n, n))))
    q, qd, qa = ca.mtimes(Lc, th), ca.mtimes(Lc, thd), ca.mtimes(Lc, a)
    zmp, force = f["zmp"](q, qd, qa, pm)
    torque = f["id"](q, qd, qa, pm)[1]
    weight = model.total_mass(pm) * model.gravity(pm)
    reward = StandupOCP._reward_expr(zmp, torque, sup, umax, w_zmp, half)
    # ocp.kl's generalised integrand at this point, times its trapezoid weight: kl_divergence over two
    # samples at s = 0 and 2 (trapezoid weights 1 and 1), the second with p = q = 1, which adds 0
    point_kl = weight_kl * kl_divergence(ca.vertcat(target, 1), ca.vertcat(reward, 1), np.array([0.0, 2.0]), "generalised")
    return point_kl, ca.vertcat(torque, zmp / _ZMP_SCALE, force[1] / weight)


def _hs_interval(x, u, n, h):
    """(x_k+1 (3n), theta_m (n), theta'_m (n), a_m (n)) of one interval from x_k = (theta, theta', a)
    and u_k = (a_k+1, a_m): StandupOCP's Hermite-Simpson rows solved for the midpoint and x_k+1."""
    th, thd, a = x[0:n], x[n:2 * n], x[2 * n:3 * n]
    a1, am = u[0:n], u[n:2 * n]
    thd1 = thd + h / 6 * (a + 4 * am + a1)
    thdm = (thd + thd1) / 2 + h / 8 * (a - a1)
    th1 = th + h / 6 * (thd + 4 * thdm + thd1)
    thm = (th + th1) / 2 + h / 8 * (thd - thd1)
    return ca.vertcat(th1, thd1, a1), thm, thdm, am


def hs_stage_functions(ocp: StandupOCP) -> tuple[ca.Function, ca.Function]:
    """(stage, terminal) SX functions of the Hermite-Simpson structure.

    stage(x (3n), u (2n), pk (8), pg) -> (objective_k, gap_k (3n), path_k (3n + 4)),
    terminal(x (3n), pk (8), pg) -> (objective_N, path_N (3n + 4)); u = (theta''_k+1, theta''_m),
    pk = node k's (target, w_zmp, trapezoid weight, regularisation / ds), then the midpoint's;
    path_k = (node k's rows (n + 2), the midpoint's (n + 2), theta_m (n)); path_N = (node N's rows,
    2n + 2 zeros: unbounded padding rows)."""
    model = ocp.model
    n, N = model.n, ocp.config.n_intervals
    x, u, pk, (pg, pm, sup, umax, half, wkl, T) = stage_symbols(ocp, 2 * n, NPK)
    Lc = ca.DM(np.tril(np.ones((n, n))))
    gap, thm, thdm, am = _hs_interval(x, u, n, T / N)
    th, thd, a = x[0:n], x[n:2 * n], x[2 * n:3 * n]
    kl_k, path_k = point_terms(model, th, thd, a, pk[0], pk[1], pk[2], pm, sup, umax, half)
    kl_m, path_m = point_terms(model, thm, thdm, am, pk[4], pk[5], pk[6], pm, sup, umax, half)
    # the jerk regularisation between consecutive points: node k - midpoint - node k+1
    reg = pk[3] * ca.sumsqr(ca.mtimes(Lc, am - a)) + pk[7] * ca.sumsqr(ca.mtimes(Lc, u[0:n] - am))
    stage = ca.Function("riccati_hs_stage", [x, u, pk, pg], [wkl * (kl_k + kl_m) + reg, gap,
                                                             ca.vertcat(path_k, path_m, thm)],
                        ["x", "u", "pk", "pg"], ["obj", "gap", "path"])
    kl_N, path_N = point_terms(model, th, thd, a, pk[0], pk[1], pk[2], pm, sup, umax, half)
    terminal = ca.Function("riccati_hs_terminal", [x, pk, pg], [wkl * kl_N, ca.vertcat(path_N, ca.SX.zeros(2 * n + 2))],
                           ["x", "pk", "pg"], ["obj", "path"])
    return stage, terminal


def hs_midpoint_gradient(ocp: StandupOCP) -> ca.Function:
    """grad(xm (2n), am (n), pk (8), pg, y (n + 2)) -> the gradient in the midpoint state (theta_m,
    theta'_m) of its weighted KL term plus y . its path rows (the midpoint's part of the Lagrangian,
    CasADi's sign convention), for the multipliers of StandupOCP's midpoint rows; mapped over the N
    midpoints (one column each)."""
    model = ocp.model
    n = model.n
    _, _, pk, (pg, pm, sup, umax, half, wkl, _T) = stage_symbols(ocp, 2 * n, NPK)
    xm, am, y = ca.SX.sym("xm", 2 * n), ca.SX.sym("am", n), ca.SX.sym("y", n + 2)
    kl_m, path_m = point_terms(model, xm[:n], xm[n:], am, pk[4], pk[5], pk[6], pm, sup, umax, half)
    lag = wkl * kl_m + ca.dot(y, path_m)
    grad = ca.Function("riccati_hs_mid_grad", [xm, am, pk, pg, y], [ca.gradient(lag, xm)])
    return grad.map(ocp.config.n_intervals)


def hs_stage_inputs(ocp: StandupOCP, w, p):
    """(Xs (3n, N), Us (2n, N), PK (8, N + 1), pg, XN (3n)) from the stage-wise variables w and the
    parameters p (StandupOCP's own, then the duration): point 2k is node k, 2k + 1 its midpoint."""
    cfg = ocp.config
    n, N = ocp.model.n, cfg.n_intervals
    s = cfg.point_s()
    wq = trapezoid_weights(s)                          # ocp.kl's weights over the 2N + 1 points
    rs = cfg.regularisation / np.diff(s)                # over the 2N steps between consecutive points
    ps = ocp._p_slices
    pg = ca.vertcat(p[ps["params"]], p[ps["support"]], p[ps["u_max"]], p[ps["factor"]], p[ps["term_weights"]],
                    p[ocp._np])
    tg = [ps["target"].start + i for i in range(2 * N + 1)]
    wz = [ps["w_zmp"].start + i for i in range(2 * N + 1)]
    node = ca.vertcat(p[tg[0::2]].T, p[wz[0::2]].T, ca.DM(wq[0::2]).T, ca.DM(np.r_[rs[0::2], 0.0]).T)
    # the terminal point has no midpoint: its midpoint entries are not read (ones: a valid target)
    mid = ca.vertcat(ca.horzcat(p[tg[1::2]].T, 1), ca.horzcat(p[wz[1::2]].T, 0), ca.DM(np.r_[wq[1::2], 0.0]).T,
                     ca.DM(np.r_[rs[1::2], 0.0]).T)
    PK = ca.vertcat(node, mid)
    Z = ca.reshape(w[:N * 5 * n], 5 * n, N)
    return Z[:3 * n, :], Z[3 * n:, :], PK, pg, w[N * 5 * n:]


def hs_stage_vector(xn, an, am) -> np.ndarray:
    """Stage-wise w = (x_0, u_0, ..., x_N-1, u_N-1, x_N) from StandupOCP's Xn (2n, N+1), An (n, N+1),
    Am (n, N) (its Xm is a function of these: not a stage-wise variable)."""
    N = an.shape[1] - 1
    Z = np.vstack([xn[:, :N], an[:, :N], an[:, 1:], am])
    return np.r_[Z.reshape(-1, order="F"), xn[:, N], an[:, N]]


def hs_ocp_parts(z, n: int, N: int, T: float) -> dict:
    """StandupOCP's {"Xn", "An", "Xm", "Am"} of a stage-wise vector; Xm from the nodes by StandupOCP's
    own midpoint rows (so those rows hold exactly)."""
    z = np.asarray(z, dtype=float)
    Z = z[:N * 5 * n].reshape(5 * n, N, order="F")
    xn = np.column_stack([Z[:3 * n, :], z[N * 5 * n:]])
    X, A = xn[:2 * n], xn[2 * n:]
    h = T / N
    F = np.vstack([X[n:], A])
    Xm = (X[:, :N] + X[:, 1:]) / 2 + h / 8 * (F[:, :N] - F[:, 1:])
    return {"Xn": X, "An": A, "Xm": Xm, "Am": Z[4 * n:, :]}


def hs_bounds(ocp: StandupOCP, problem):
    """(lbx, ubx, lbg, ubg) of the stage-wise Hermite-Simpson NLP from StandupOCP's own bounds."""
    n, N = ocp.model.n, ocp.config.n_intervals
    lbx_o, ubx_o, lbg_o, ubg_o = ocp._bounds(problem)
    lo, hi = ocp._unpack(lbx_o)[0], ocp._unpack(ubx_o)[0]
    lbx, ubx = hs_stage_vector(lo["Xn"], lo["An"], lo["Am"]), hs_stage_vector(hi["Xn"], hi["An"], hi["Am"])
    sl = ocp._slices
    K = 2 * N + 1
    tq, zm, ct = (np.arange(sl[key].start, sl[key].stop) for key in ("torque", "zmp", "contact"))
    rows = np.column_stack([tq.reshape(K, n), zm, ct])           # (2N + 1, n + 2) row indices per point

    def side(g_o, xm, pad):
        pts = g_o[rows]
        stages = np.hstack([np.zeros((N, 3 * n)), pts[0:2 * N:2], pts[1:2 * N:2], xm[:n].T])
        return np.r_[stages.ravel(), pts[2 * N], np.full(2 * n + 2, pad)]
    return lbx, ubx, side(lbg_o, lo["Xm"], -np.inf), side(ubg_o, hi["Xm"], np.inf)


def hs_multipliers(ocp: StandupOCP, sp: dict, T: float, PK, pg, grad: ca.Function, ng_out: int) -> tuple:
    """(lam_x, lam_g) of StandupOCP's NLP from a stage-wise primal-dual point ``sp`` ({"x", "lam_x",
    "lam_g"}, CasADi's sign convention); ``PK``, ``pg``: the stage functions' numbers; ``grad``:
    :func:`hs_midpoint_gradient`'s; ``ng_out``: StandupOCP's row count.

    With the midpoint of StandupOCP's rows in the nodes, Xm = M(x_k, x_k+1), the stage's midpoint
    is Xm(x_k, u_k) = M - P (x_k+1 - F) (P = dM/dx_k+1): its Lagrangian is StandupOCP's with the gap
    multipliers mu' = mu - P' c, c = the midpoint's Lagrangian gradient in Xm (KL, y . its rows, the
    theta_m rows' y as Xm's bound multipliers).  The gap rows G are StandupOCP's Simpson rows S and
    midpoint rows M recombined (by hand: G_theta = S_theta + 2h/3 M_theta' + h/2 S_theta',
    G_theta' = S_theta' + h/6 G_a, G_a = a_k+1 - u_k's copy), so lam_S_theta = mu'_theta,
    lam_S_theta' = mu'_theta' + h/2 mu'_theta; and StandupOCP's stationarity in Xm gives
    lam_M = -c + (0, 2h/3 lam_S_theta).  a_k+1 is twice a stage-wise variable (x_k+1's, u_k's): its
    bound multiplier is the sum.  tests/test_riccati_hs.py checks StandupOCP's Lagrangian is
    stationary at the result."""
    n, N = ocp.model.n, ocp.config.n_intervals
    h = T / N
    ng = 3 * n + 4
    lx = np.asarray(sp["lam_x"], dtype=float)
    lg = np.asarray(sp["lam_g"], dtype=float)
    L = lx[:N * 5 * n].reshape(5 * n, N, order="F")
    xl = np.column_stack([L[:3 * n], lx[N * 5 * n:]])
    G = lg[:N * (3 * n + ng)].reshape(3 * n + ng, N, order="F")
    mu_th, mu_thd = G[:n], G[n:2 * n]
    y_mid, y_lim = G[3 * n + n + 2:3 * n + 2 * n + 4], G[3 * n + 2 * n + 4:]
    parts = hs_ocp_parts(sp["x"], n, N, T)
    gm = np.asarray(grad(parts["Xm"], parts["Am"], PK[:, :N], pg, y_mid))       # (2n, N)
    c_th, c_thd = gm[:n] + y_lim, gm[n:]              # the midpoint's Lagrangian gradient, bounds included
    # the stage's theta_m(x_k, u_k) is StandupOCP's midpoint row in x_k+1 less P (x_k+1 - F): mu - P' c
    mu_th, mu_thd = mu_th - c_th / 2, mu_thd + h / 8 * c_th - c_thd / 2
    lam_s_th, lam_s_thd = mu_th, mu_thd + h / 2 * mu_th
    lam_m_th, lam_m_thd = -c_th, -c_thd + 2 * h / 3 * lam_s_th
    an = xl[2 * n:].copy()
    an[:, 1:] += L[3 * n:4 * n]
    lam_x = ocp._pack({"Xn": xl[:2 * n], "An": an, "Xm": np.vstack([y_lim, np.zeros((n, N))]), "Am": L[4 * n:]}, 0.0)
    lam_g = np.zeros(ng_out)
    sl = ocp._slices
    lam_g[sl["dynamics"]] = np.vstack([lam_m_th, lam_m_thd, lam_s_th, lam_s_thd]).reshape(-1, order="F")
    # the path rows per point in time order: node k, midpoint k, ..., node N
    node = np.column_stack([G[3 * n:3 * n + n + 2], lg[N * (3 * n + ng):N * (3 * n + ng) + n + 2]])   # (n + 2, N + 1)
    path = np.zeros((n + 2, 2 * N + 1))
    path[:, 0::2], path[:, 1::2] = node, y_mid
    lam_g[sl["torque"]] = path[:n].reshape(-1, order="F")
    lam_g[sl["zmp"]] = path[n]
    lam_g[sl["contact"]] = path[n + 1]
    return lam_x, lam_g
