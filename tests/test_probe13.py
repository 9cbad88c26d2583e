"""Probe 13: ocp.riccati.RiccatiSolver (the generic stage-wise API, docs/tutorials/07) on textbook
optimal-control problems nobody on the team wrote for it, each also solved by CasADi's Ipopt on the
same flat NLP built from the same stage functions (and, where one exists, an exact independent
answer: the discrete algebraic Riccati equation, a dense KKT solve of the active set).

Cases marked xfail(strict=True) are findings: they assert the right behaviour and flip when fixed.
The problems' builders are shared with bench/probe13_public_problems.py (timings, long horizons)."""
from __future__ import annotations

import time

import casadi as ca
import pytest
import scipy.linalg as sl
import numpy as np

from ocp import riccati


#: options over StageOCP's Ipopt defaults for every problem (bench/probe13_public_problems.py --jit sets
#: CasADi's jit here: Ipopt with the NLP's functions compiled too, not in CasADi's virtual machine)
IPOPT_EXTRA: dict = {}


def rk4(rate, x, u, h):
    k1 = rate(x, u)
    k2 = rate(x + h / 2 * k1, u)
    k3 = rate(x + h / 2 * k2, u)
    k4 = rate(x + h * k3, u)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


class StageOCP:
    """One stage-wise OCP: the riccati solver and the flat Ipopt NLP of the same stage functions, the
    layout (w = (x_0, u_0, ..., x_N); rows per stage nx gaps then ng path rows; the last point's ng)."""

    def __init__(self, stage, terminal, N, options=None, warm=False, cache=None, ipopt_opts=None):
        self.stage, self.terminal, self.N = stage, terminal, N
        self.nx, self.nu = stage.size1_in(0), stage.size1_in(1)
        self.npk, self.npg = stage.size1_in(2), stage.size1_in(3)
        self.ng = stage.size1_out(2) * stage.size2_out(2)
        self.nz = self.nx + self.nu
        self.nw = N * self.nz + self.nx
        self.nr = N * (self.nx + self.ng) + self.ng
        self.lib, note = riccati.compiled_library(stage, terminal, cache)
        assert self.lib is not None, note
        p = ca.SX.sym("p", self.npk * (N + 1) + self.npg)
        self.split = ca.Function("split", [p], [ca.reshape(p[:self.npk * (N + 1)], self.npk, N + 1),
                                                p[self.npk * (N + 1):]])
        self.options = options
        self.solver = riccati.RiccatiSolver(self.lib, N, self.nx, self.nu, self.ng, self.split, options, warm=warm,
                                            gap_pattern=riccati.gap_pattern(stage))
        self._ipopt_opts = ipopt_opts or {}
        self._ipopt = None

    # ---- layout
    def xi(self, k, c=None):
        """indices of x_k (or x_k[c]) in w"""
        base = k * self.nz
        return np.arange(base, base + self.nx) if c is None else base + c

    def ui(self, k, c=None):
        base = k * self.nz + self.nx
        return np.arange(base, base + self.nu) if c is None else base + c

    def gi(self, k, r=None):
        """indices of point k's path rows (or row r) in g"""
        base = k * (self.nx + self.ng) + (self.nx if k < self.N else 0)
        return np.arange(base, base + self.ng) if r is None else base + r

    def bounds(self):
        lbx, ubx = np.full(self.nw, -np.inf), np.full(self.nw, np.inf)
        lbg, ubg = np.zeros(self.nr), np.zeros(self.nr)
        for k in range(self.N + 1):
            lbg[self.gi(k)], ubg[self.gi(k)] = -np.inf, np.inf
        return lbx, ubx, lbg, ubg

    def params(self, pg, pk=None):
        PK = np.ones((self.npk, self.N + 1)) if pk is None else np.asarray(pk, float).reshape(self.npk, self.N + 1)
        return np.r_[PK.reshape(-1, order="F"), np.asarray(pg, float)]

    # ---- the flat NLP (Ipopt)
    def nlp(self):
        w, p = ca.SX.sym("w", self.nw), ca.SX.sym("p", self.npk * (self.N + 1) + self.npg)
        PK, pg = self.split(p)
        f, g = 0, []
        for k in range(self.N):
            fk, Fk, gk = self.stage(w[self.xi(k)], w[self.ui(k)] if self.nu else ca.SX(0, 1), PK[:, k], pg)
            f += fk
            g += [w[self.xi(k + 1)] - Fk, gk]
        fN, gN = self.terminal(w[self.xi(self.N)], PK[:, self.N], pg)
        return {"x": w, "p": p, "f": f + fN, "g": ca.vertcat(*g, gN)}

    def ipopt(self):
        if self._ipopt is None:
            opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.tol": 1e-10, "ipopt.max_iter": 3000,
                    "ipopt.sb": "yes"}
            opts.update(IPOPT_EXTRA)
            opts.update(self._ipopt_opts)
            self._ipopt = ca.nlpsol("ipopt", "ipopt", self.nlp(), opts)
        return self._ipopt

    def solve(self, x0, lbx, ubx, lbg, ubg, p, **kw):
        t0 = time.perf_counter()
        sol = self.solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=p, **kw)
        wall = time.perf_counter() - t0
        st = self.solver.stats()
        return {"x": np.asarray(sol["x"]).ravel(), "f": float(sol["f"][0]), "g": np.asarray(sol["g"]).ravel(),
                "lam_x": np.asarray(sol["lam_x"]).ravel(), "lam_g": np.asarray(sol["lam_g"]).ravel(),
                "status": st["return_status"], "success": st["success"], "iter": st["iter_count"], "wall": wall,
                "stats": st}

    def solve_ipopt(self, x0, lbx, ubx, lbg, ubg, p, **kw):
        solver = self.ipopt()
        t0 = time.perf_counter()
        sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=p, **kw)
        wall = time.perf_counter() - t0
        st = solver.stats()
        return {"x": np.asarray(sol["x"]).ravel(), "f": float(sol["f"]), "g": np.asarray(sol["g"]).ravel(),
                "lam_x": np.asarray(sol["lam_x"]).ravel(), "lam_g": np.asarray(sol["lam_g"]).ravel(),
                "status": st["return_status"], "success": st["success"], "iter": st["iter_count"], "wall": wall,
                "stats": st}


# ---------------------------------------------------------------------------------------------------
# the problems: each returns (StageOCP, x0, lbx, ubx, lbg, ubg, p)

def cartpole(N=50, T=2.0, u_max=20.0, d_max=2.0, d=1.0, cache=None, **kw):
    """Kelly (2017, SIAM Review, "An introduction to trajectory optimization") cart-pole swing-up:
    m1 = 1 cart, m2 = 0.3 pole, l = 0.5, min int u^2, x = (q1, q2, q1', q2'), q2 = 0 hanging;
    |u| <= 20, |q1| <= 2; from rest hanging to q = (d, pi) at rest; RK4."""
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 1)
    pk, pg = ca.SX.sym("pk", 1), ca.SX.sym("pg", 1)
    h = pg[0]
    m1, m2, ell, g0 = 1.0, 0.3, 0.5, 9.81

    def rate(x, u):
        q2, dq2 = x[1], x[3]
        den = m1 + m2 * (1 - ca.cos(q2) ** 2)
        ddq1 = (ell * m2 * ca.sin(q2) * dq2 ** 2 + u[0] + m2 * g0 * ca.cos(q2) * ca.sin(q2)) / den
        ddq2 = -(ell * m2 * ca.cos(q2) * ca.sin(q2) * dq2 ** 2 + u[0] * ca.cos(q2)
                 + (m1 + m2) * g0 * ca.sin(q2)) / (ell * den)
        return ca.vertcat(x[2], x[3], ddq1, ddq2)

    stage = ca.Function("cp_stage", [x, u, pk, pg], [pk[0] * h * u[0] ** 2, rk4(rate, x, u, h), ca.SX(0, 1)])
    terminal = ca.Function("cp_term", [x, pk, pg], [0 * x[0], ca.SX(0, 1)])
    o = StageOCP(stage, terminal, N, cache=cache, **kw)
    lbx, ubx, lbg, ubg = o.bounds()
    for k in range(N + 1):
        lbx[o.xi(k, 0)], ubx[o.xi(k, 0)] = -d_max, d_max
    for k in range(N):
        lbx[o.ui(k)], ubx[o.ui(k)] = -u_max, u_max
    lbx[o.xi(0)] = ubx[o.xi(0)] = 0.0
    lbx[o.xi(N)] = ubx[o.xi(N)] = (d, np.pi, 0.0, 0.0)
    x0 = np.zeros(o.nw)
    for k in range(N + 1):     # Kelly's guess: linear interpolation of the positions
        x0[o.xi(k, 0)], x0[o.xi(k, 1)] = d * k / N, np.pi * k / N
    return o, x0, lbx, ubx, lbg, ubg, o.params([T / N])


def acrobot(N=80, T=4.0, u_max=10.0, cache=None, **kw):
    """Spong's acrobot (Underactuated Robotics, Tedrake, ch. 3; m1 = m2 = 1, l1 = 1, lc1 = lc2 = 0.5,
    I1 = I2 = 1/12 about the COM + ...): only the elbow actuated (tau = (0, u)); from hanging at rest
    to upright at rest (q = (pi, 0)), min int u^2, |u| <= u_max, RK4."""
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 1)
    pk, pg = ca.SX.sym("pk", 1), ca.SX.sym("pg", 1)
    h = pg[0]
    m1 = m2 = 1.0
    l1, lc1, lc2 = 1.0, 0.5, 0.5
    I1, I2 = 0.33, 0.33      # about the joints (Tedrake's example numbers)
    g0 = 9.81

    def rate(x, u):
        q1, q2, dq1, dq2 = x[0], x[1], x[2], x[3]
        c2, s1, s2, s12 = ca.cos(q2), ca.sin(q1), ca.sin(q2), ca.sin(q1 + q2)
        M11 = I1 + I2 + m2 * l1 ** 2 + 2 * m2 * l1 * lc2 * c2
        M12 = I2 + m2 * l1 * lc2 * c2
        M22 = I2
        C1 = -2 * m2 * l1 * lc2 * s2 * dq2 * dq1 - m2 * l1 * lc2 * s2 * dq2 ** 2
        C2 = m2 * l1 * lc2 * s2 * dq1 ** 2
        G1 = -m1 * g0 * lc1 * s1 - m2 * g0 * (l1 * s1 + lc2 * s12)
        G2 = -m2 * g0 * lc2 * s12
        r1 = G1 - C1
        r2 = G2 - C2 + u[0]
        det = M11 * M22 - M12 ** 2
        dd1 = (M22 * r1 - M12 * r2) / det
        dd2 = (-M12 * r1 + M11 * r2) / det
        return ca.vertcat(dq1, dq2, dd1, dd2)

    stage = ca.Function("ac_stage", [x, u, pk, pg], [pk[0] * h * u[0] ** 2, rk4(rate, x, u, h), ca.SX(0, 1)])
    terminal = ca.Function("ac_term", [x, pk, pg], [0 * x[0], ca.SX(0, 1)])
    o = StageOCP(stage, terminal, N, cache=cache, **kw)
    lbx, ubx, lbg, ubg = o.bounds()
    for k in range(N):
        lbx[o.ui(k)], ubx[o.ui(k)] = -u_max, u_max
    lbx[o.xi(0)] = ubx[o.xi(0)] = 0.0
    lbx[o.xi(N)] = ubx[o.xi(N)] = (np.pi, 0.0, 0.0, 0.0)
    x0 = np.zeros(o.nw)
    for k in range(N + 1):
        x0[o.xi(k, 0)] = np.pi * k / N
    return o, x0, lbx, ubx, lbg, ubg, o.params([T / N])


def linear(A, B, Q, R, P, ng_rows=None, name="lin", cache=None, **kw):
    """x+ = A x + B u, stage cost x'Qx + u'Ru, terminal x'Px; path rows ``ng_rows(x, u)`` (stage) / (x, 0)."""
    nx, nu = B.shape
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    pk, pg = ca.SX.sym("pk", 1), ca.SX.sym("pg", 1)
    A_, B_, Q_, R_, P_ = (ca.DM(M) for M in (A, B, Q, R, P))
    g = ca.SX(0, 1) if ng_rows is None else ng_rows(x, u)
    gN = ca.SX(0, 1) if ng_rows is None else ng_rows(x, ca.SX.zeros(nu))
    stage = ca.Function(f"{name}_stage", [x, u, pk, pg], [pk[0] * (ca.bilin(Q_, x, x) + ca.bilin(R_, u, u)),
                                                          ca.mtimes(A_, x) + ca.mtimes(B_, u), g])
    terminal = ca.Function(f"{name}_term", [x, pk, pg], [ca.bilin(P_, x, x), gN])
    return stage, terminal


def vdp(N=20, T=10.0, x1_min=-0.4, as_row=True, cache=None, **kw):
    """CasADi's direct multiple shooting example (Van der Pol): x1' = (1 - x2^2) x1 - x2 + u, x2' = x1,
    min int x1^2 + x2^2 + u^2, |u| <= 1, x1 >= -0.4 (a path row, or a state bound), x(0) = (0, 1); RK4."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    pk, pg = ca.SX.sym("pk", 1), ca.SX.sym("pg", 1)
    h = pg[0]

    def rate(x, u):
        return ca.vertcat((1 - x[1] ** 2) * x[0] - x[1] + u[0], x[0])

    # the cost: the integral by the same RK4 (quadrature of the running cost at the stage's start
    # as CasADi's example's; here the rectangle rule, exact enough for a comparison of two solvers)
    L = h * (x[0] ** 2 + x[1] ** 2 + u[0] ** 2)
    g = ca.vertcat(x[0]) if as_row else ca.SX(0, 1)
    stage = ca.Function(f"vdp_stage{int(as_row)}", [x, u, pk, pg], [pk[0] * L, rk4(rate, x, u, h), g])
    terminal = ca.Function(f"vdp_term{int(as_row)}", [x, pk, pg], [0 * x[0], ca.vertcat(x[0]) if as_row else ca.SX(0, 1)])
    o = StageOCP(stage, terminal, N, cache=cache, **kw)
    lbx, ubx, lbg, ubg = o.bounds()
    for k in range(N):
        lbx[o.ui(k)], ubx[o.ui(k)] = -1.0, 1.0
    lbx[o.xi(0)] = ubx[o.xi(0)] = (0.0, 1.0)
    for k in range(1, N + 1):
        if as_row:
            lbg[o.gi(k)] = x1_min
        else:
            lbx[o.xi(k, 0)] = x1_min
    return o, np.zeros(o.nw), lbx, ubx, lbg, ubg, o.params([T / N])


def double_integrator(N=40, T=2.05, mode="energy", cache=None, **kw):
    """Rest-to-rest double integrator from 0 to 1, |u| <= 1 (minimum time 2 s), exact discretisation
    (zero-order hold).  mode "energy": min int u^2 at T near the minimum time (bang-bang: the bounds
    active at most stages); "fuel": u = u+ - u- (both in [0, 1]), min int (u+ + u-) (a linear cost:
    bang-coast-bang)."""
    nu = 1 if mode == "energy" else 2
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", nu)
    pk, pg = ca.SX.sym("pk", 1), ca.SX.sym("pg", 1)
    h = pg[0]
    a = u[0] if nu == 1 else u[0] - u[1]
    F = ca.vertcat(x[0] + h * x[1] + h ** 2 / 2 * a, x[1] + h * a)
    f = h * u[0] ** 2 if nu == 1 else h * (u[0] + u[1])
    stage = ca.Function(f"di_{mode}_stage", [x, u, pk, pg], [pk[0] * f, F, ca.SX(0, 1)])
    terminal = ca.Function(f"di_{mode}_term", [x, pk, pg], [0 * x[0], ca.SX(0, 1)])
    o = StageOCP(stage, terminal, N, cache=cache, **kw)
    lbx, ubx, lbg, ubg = o.bounds()
    for k in range(N):
        lbx[o.ui(k)], ubx[o.ui(k)] = (-1.0, 1.0) if nu == 1 else (0.0, 1.0)
    lbx[o.xi(0)] = ubx[o.xi(0)] = 0.0
    lbx[o.xi(N)] = ubx[o.xi(N)] = (1.0, 0.0)
    return o, np.zeros(o.nw), lbx, ubx, lbg, ubg, o.params([T / N])


def singular_arc(N=40, T=2.0, cache=None, **kw):
    """min int x^2, x' = u, |u| <= 1, x(0) = 1 (explicit Euler): u = -1 until x = 0 (t = 1), then the
    singular arc u = 0; the cost is linear in u (H_uu = 0)."""
    x, u = ca.SX.sym("x", 1), ca.SX.sym("u", 1)
    pk, pg = ca.SX.sym("pk", 1), ca.SX.sym("pg", 1)
    h = pg[0]
    stage = ca.Function("sa_stage", [x, u, pk, pg], [pk[0] * h * x[0] ** 2, x + h * u, ca.SX(0, 1)])
    terminal = ca.Function("sa_term", [x, pk, pg], [0 * x[0], ca.SX(0, 1)])
    o = StageOCP(stage, terminal, N, cache=cache, **kw)
    lbx, ubx, lbg, ubg = o.bounds()
    for k in range(N):
        lbx[o.ui(k)], ubx[o.ui(k)] = -1.0, 1.0
    lbx[o.xi(0)] = ubx[o.xi(0)] = 1.0
    return o, np.zeros(o.nw), lbx, ubx, lbg, ubg, o.params([T / N])


def mpc(N=20, S=1.0, c=1.0, as_row=False, options=None, ipopt_opts=None, cache=None):
    """Linear MPC of a double integrator (dt 0.2) from position -4 S at rest: |u| <= S, |v| <= S (state
    bounds, or path rows with ``as_row``), cost c (x'Qx + u'Ru)/S^2, terminal the DARE's P (a QP).
    S, c: the states' and the cost's scales (S = c = 1: optimum 155.7755793...)."""
    dt = 0.2
    A, B = np.array([[1, dt], [0, 1]]), np.array([[dt ** 2 / 2], [dt]])
    Q, R = np.diag([1.0, 0.1]) * c / S ** 2, np.array([[0.1]]) * c / S ** 2
    P = sl.solve_discrete_are(A, B, Q, R)
    rows = (lambda x, u: ca.vertcat(x[1])) if as_row else None
    tag = f"mpc{int(as_row)}_{S:g}_{c:g}".replace(".", "p").replace("-", "m").replace("+", "")
    st, te = linear(A, B, Q, R, P, ng_rows=rows, name=tag)
    o = StageOCP(st, te, N, options=options, ipopt_opts=ipopt_opts, cache=cache)
    lbx, ubx, lbg, ubg = o.bounds()
    lbx[o.xi(0)] = ubx[o.xi(0)] = (-4.0 * S, 0.0)
    for k in range(N):
        lbx[o.ui(k)], ubx[o.ui(k)] = -S, S
    for k in range(1, N + 1):
        if as_row:
            lbg[o.gi(k)], ubg[o.gi(k)] = -S, S
        else:
            lbx[o.xi(k, 1)], ubx[o.xi(k, 1)] = -S, S
    return o, np.zeros(o.nw), lbx, ubx, lbg, ubg, o.params([0.0])


def many_rows(N=30, cache=None, **kw):
    """A double integrator (h 0.1) with 6 path rows per point, more than nz = 3 (some redundant, one
    nonlinear), the terminal point's 6 (one of them x_N[0] + x_N[1]): from (2, 0)."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    pk, pg = ca.SX.sym("pk", 1), ca.SX.sym("pg", 1)
    h = 0.1
    g = ca.vertcat(x[0], x[1], u[0], x[0] + x[1], x[0] - u[0], x[1] ** 2 + u[0] ** 2)
    st = ca.Function("ngbig_stage", [x, u, pk, pg], [x[0] ** 2 + 0.1 * x[1] ** 2 + 0.01 * u[0] ** 2,
                                                     ca.vertcat(x[0] + h * x[1], x[1] + h * u[0]), g])
    te = ca.Function("ngbig_term", [x, pk, pg], [10 * x[0] ** 2, ca.vertcat(x[0], x[1], 0 * x[0], x[0] + x[1], x[0],
                                                                            x[1] ** 2)])
    o = StageOCP(st, te, N, cache=cache, **kw)
    lbx, ubx, lbg, ubg = o.bounds()
    lbx[o.xi(0)] = ubx[o.xi(0)] = (2.0, 0.0)
    for k in range(N + 1):
        lbg[o.gi(k)] = (-3, -1, -2, -2, -3, -np.inf)
        ubg[o.gi(k)] = (3, 1, 2, 2, 3, 1.5)
    return o, np.zeros(o.nw), lbx, ubx, lbg, ubg, o.params([0.0])


def no_controls(N=10, cache=None, **kw):
    """nu = 0: a damped oscillator whose only freedom is x_0 in a box; a path row |x[0]| <= 0.5."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 0)
    pk, pg = ca.SX.sym("pk", 1), ca.SX.sym("pg", 1)
    st = ca.Function("nu0_stage", [x, u, pk, pg], [(x[0] - 1) ** 2 + x[1] ** 2,
                                                   ca.vertcat(x[0] + 0.1 * x[1], x[1] - 0.1 * x[0] - 0.02 * x[1]),
                                                   ca.vertcat(x[0])])
    te = ca.Function("nu0_term", [x, pk, pg], [x[0] ** 2, ca.vertcat(x[0])])
    o = StageOCP(st, te, N, cache=cache, **kw)
    lbx, ubx, lbg, ubg = o.bounds()
    lbx[o.xi(0)], ubx[o.xi(0)] = -1.0, 1.0
    for k in range(N + 1):
        lbg[o.gi(k)], ubg[o.gi(k)] = -0.5, 0.5
    return o, np.zeros(o.nw), lbx, ubx, lbg, ubg, o.params([0.0])


def tank(N=20, cache=None, **kw):
    """x' = -sqrt(x) + u (a draining tank), x(0) = 1, 0 <= u <= 2, min int (x - 0.5)^2 + 0.1 u^2:
    sqrt of a negative where a start puts x < 0."""
    x, u = ca.SX.sym("x", 1), ca.SX.sym("u", 1)
    pk, pg = ca.SX.sym("pk", 1), ca.SX.sym("pg", 1)
    h = pg[0]
    st = ca.Function("tank_stage", [x, u, pk, pg], [h * ((x[0] - 0.5) ** 2 + 0.1 * u[0] ** 2),
                                                    x + h * (-ca.sqrt(x[0]) + u[0]), ca.SX(0, 1)])
    te = ca.Function("tank_term", [x, pk, pg], [0 * x[0], ca.SX(0, 1)])
    o = StageOCP(st, te, N, cache=cache, **kw)
    lbx, ubx, lbg, ubg = o.bounds()
    lbx[o.xi(0)] = ubx[o.xi(0)] = 1.0
    for k in range(N):
        lbx[o.ui(k)], ubx[o.ui(k)] = 0.0, 2.0
    return o, np.full(o.nw, 0.5), lbx, ubx, lbg, ubg, o.params([0.1])


def violation(r, lbx, ubx, lbg, ubg):
    return max(np.max(np.maximum(lbg - r["g"], r["g"] - ubg)), np.max(np.maximum(lbx - r["x"], r["x"] - ubx)))


def both(prob):
    o, x0, lbx, ubx, lbg, ubg, p = prob
    return o.solve(x0, lbx, ubx, lbg, ubg, p), o.solve_ipopt(x0, lbx, ubx, lbg, ubg, p)


def assert_same_optimum(r, i, f_rel=1e-6, x_abs=1e-5):
    assert r["success"], r["status"]
    assert i["success"], i["status"]
    assert abs(r["f"] - i["f"]) <= f_rel * max(1.0, abs(i["f"])), (r["f"], i["f"])
    assert np.max(np.abs(r["x"] - i["x"])) <= x_abs


# ---------------------------------------------------------------------------------------------------
# guards: the answers that must not regress

@pytest.mark.parametrize("nx,nu,N", [(2, 1, 30), (4, 2, 40), (6, 3, 50), (3, 1, 1)])
def test_lqr_equals_the_discrete_algebraic_riccati_equation(nx, nu, N):
    """Unconstrained LQR with the DARE's P as terminal cost: the finite-horizon optimum IS the
    infinite-horizon one, u_k = -K x_k and cost x0' P x0 (scipy.linalg.solve_discrete_are: exact and
    independent), to 1e-8, in one Newton step (a QP with only x_0 fixed)."""
    rng = np.random.default_rng(nx * 10 + nu)
    A = rng.normal(size=(nx, nx))
    A = 1.1 * A / max(abs(np.linalg.eigvals(A)))                  # open loop unstable
    B = rng.normal(size=(nx, nu))
    Q, R = np.diag(rng.uniform(0.5, 2, nx)), np.diag(rng.uniform(0.1, 1, nu))
    P = sl.solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    st, te = linear(A, B, Q, R, P, name=f"lqr{nx}{nu}")
    o = StageOCP(st, te, N)
    lbx, ubx, lbg, ubg = o.bounds()
    xinit = rng.normal(size=nx)
    lbx[o.xi(0)] = ubx[o.xi(0)] = xinit
    r = o.solve(np.zeros(o.nw), lbx, ubx, lbg, ubg, o.params([0.0]))
    xs, ref = [xinit], []
    for k in range(N):
        uk = -K @ xs[-1]
        ref += [xs[-1], uk]
        xs.append(A @ xs[-1] + B @ uk)
    ref = np.concatenate(ref + [xs[-1]])
    J = xinit @ P @ xinit
    assert r["status"] == "Solve_Succeeded" and r["iter"] == 1
    assert abs(r["f"] - J) <= 1e-8 * J
    assert np.max(np.abs(r["x"] - ref)) <= 1e-8


def test_cartpole_swing_up_equals_ipopt():
    """Kelly's cart-pole swing-up (force and track bounds, RK4, N = 50): Ipopt's optimum (59.1319...)."""
    r, i = both(cartpole())
    assert_same_optimum(r, i)
    assert r["iter"] <= 2 * i["iter"]


@pytest.mark.parametrize("as_row", [False, True])
def test_linear_mpc_equals_ipopt_and_the_active_set_kkt_solve(as_row):
    """A box-constrained MPC QP (velocity bound as a variable bound or as a path row): riccati's optimum
    is Ipopt's, and a dense numpy KKT solve of the equality QP on riccati's active set (independent
    linear algebra) gives the same point."""
    prob = mpc(as_row=as_row)
    o, x0, lbx, ubx, lbg, ubg, p = prob
    r, i = both(prob)
    assert_same_optimum(r, i)
    nlp = o.nlp()
    fun = ca.Function("f", [nlp["x"], nlp["p"]], [ca.hessian(nlp["f"], nlp["x"])[0], ca.gradient(nlp["f"], nlp["x"]),
                                                  nlp["g"], ca.jacobian(nlp["g"], nlp["x"])])
    H, gr, g, J = (np.asarray(v) for v in fun(np.zeros(o.nw), p))    # a QP: exact at any point
    g, gr = g.ravel(), gr.ravel()
    x = r["x"]
    act_lx, act_ux = np.abs(x - lbx) < 1e-6, np.abs(x - ubx) < 1e-6
    gx = np.asarray(fun(x, p)[2]).ravel()
    act_g = (lbg == ubg) | (np.abs(gx - lbg) < 1e-6) | (np.abs(gx - ubg) < 1e-6)
    Ex = np.eye(o.nw)[act_lx | act_ux]
    ex = np.where(act_lx, lbx, ubx)[act_lx | act_ux]
    Eg, eg = J[act_g], np.where(np.abs(gx - ubg) < 1e-6, ubg, lbg)[act_g] - g[act_g]
    E = np.vstack([Ex, Eg])
    e = np.r_[ex, eg]
    m = E.shape[0]
    KKT = np.block([[H, E.T], [E, np.zeros((m, m))]])
    sol = np.linalg.lstsq(KKT, np.r_[-gr, e], rcond=None)[0]
    xk = sol[:o.nw]
    assert np.max(np.abs(xk - x)) <= 1e-6


@pytest.mark.parametrize("as_row", [True, False])
def test_van_der_pol_with_a_state_path_constraint_equals_ipopt(as_row):
    """CasADi's Van der Pol example with x1 >= -0.4 (as a path row, or as a state bound)."""
    r, i = both(vdp(as_row=as_row))
    assert_same_optimum(r, i)
    assert np.min(r["x"][0::3]) >= -0.4 - 1e-7


@pytest.mark.parametrize("make", [lambda: double_integrator(T=2.05), lambda: double_integrator(T=2.0),
                                  lambda: double_integrator(T=3.0, mode="fuel"), lambda: singular_arc()],
                         ids=["energy_T2.05", "energy_at_min_time", "fuel_T3", "singular_arc"])
def test_bang_bang_and_singular_problems_equal_ipopts_objective(make):
    """Bounds active at most stages (min energy near the minimum time, at it: only bang-bang is
    feasible), a linear cost (min fuel, bang-coast-bang), a singular arc (H_uu = 0): Ipopt's
    objective to 1e-6 (the points: where the optimum is unique, to 1e-5)."""
    prob = make()
    r, i = both(prob)
    assert r["success"] and i["success"], (r["status"], i["status"])
    assert abs(r["f"] - i["f"]) <= 1e-6 * max(1.0, abs(i["f"]))
    o = prob[0]
    if o.nu == 1 and o.nx == 2:                               # min energy: strictly convex in u, unique
        assert np.max(np.abs(r["x"] - i["x"])) <= 1e-5
    # the singular arc: u_N-1 is free (x_N has no cost) and the arc ill-conditioned: the objective only


def test_structures_nu0_many_rows_terminal_row_fixed_control_and_one_stage_equal_ipopt():
    """nu = 0; ng = 6 > nz = 3 with a terminal row made active; a fixed intermediate control; N = 1."""
    assert_same_optimum(*both(no_controls()))
    prob = many_rows()
    o, x0, lbx, ubx, lbg, ubg, p = prob
    assert_same_optimum(*both(prob))
    lbg2 = lbg.copy()
    lbg2[o.gi(o.N, 3)] = 0.5                                   # x_N[0] + x_N[1] >= 0.5
    r, i = both((o, x0, lbx, ubx, lbg2, ubg, p))
    assert_same_optimum(r, i)
    assert abs(r["g"][o.gi(o.N, 3)] - 0.5) <= 1e-7
    lbx2, ubx2 = lbx.copy(), ubx.copy()
    lbx2[o.ui(5)] = ubx2[o.ui(5)] = 0.5                        # a fixed control mid-horizon
    r, i = both((o, x0, lbx2, ubx2, lbg, ubg, p))
    assert_same_optimum(r, i)
    assert r["x"][o.ui(5)] == 0.5
    # N = 1: x_1[1] <= 0 (the terminal row x[0] + x[1] <= 2) is weakly active (zero multiplier): the
    # objective to 1e-6, the point only to 1e-3 (riccati at tol 1e-8 3.6e-4 from the optimum u = 0)
    r, i = both(many_rows(N=1))
    assert_same_optimum(r, i, x_abs=1e-3)


def test_an_equality_path_row_is_the_documented_value_error():
    """docs/solvers.md "Errors": an equality path row is a ValueError naming the row and the point."""
    o, x0, lbx, ubx, lbg, ubg, p = many_rows()
    lbg, ubg = lbg.copy(), ubg.copy()
    lbg[o.gi(7, 2)] = ubg[o.gi(7, 2)] = 0.3
    with pytest.raises(ValueError, match=r"path row 2 of point 7.*equality path row"):
        o.solve(x0, lbx, ubx, lbg, ubg, p)


@pytest.mark.parametrize("case", ["torque_limit", "path_rows", "fixed_states"])
def test_infeasible_problems_end_without_success_promptly(case):
    """A swing-up with a force limit of 1 N (the upright end unreachable), two path rows that cannot
    both hold, intermediate states fixed out of reach: no success, no hang (Ipopt: infeasible)."""
    if case == "torque_limit":
        prob = cartpole(u_max=1.0)
    else:
        prob = many_rows()
        o, x0, lbx, ubx, lbg, ubg, p = prob
        lbx, ubx, lbg, ubg = lbx.copy(), ubx.copy(), lbg.copy(), ubg.copy()
        if case == "path_rows":
            lbg[o.gi(5, 0)] = 2.9                              # x[0] >= 2.9 and x[0] - u <= -2.95 with u <= 2
            lbg[o.gi(5, 4)], ubg[o.gi(5, 4)] = -3.0, -2.95
        else:
            lbx[o.xi(10)] = ubx[o.xi(10)] = (1.5, -0.5)
            lbx[o.xi(20, 0)] = ubx[o.xi(20, 0)] = 0.2
        prob = (o, x0, lbx, ubx, lbg, ubg, p)
    t0 = time.perf_counter()
    r, i = both(prob)
    assert time.perf_counter() - t0 < 20
    assert not r["success"] and not i["success"], (r["status"], i["status"])
    assert r["status"].startswith(("Restoration_Failed", "Line_Search_Failed", "Fixed_Variable_Unreachable")), r["status"]
    assert violation(r, *prob[2:6]) > 1e-3


@pytest.mark.parametrize("where", ["sqrt", "division"])
def test_a_nan_from_the_dynamics_at_the_start_is_invalid_number(where):
    """sqrt of a negative state, 1/0 in the dynamics, at the starting point: Invalid_Number_Detected."""
    if where == "sqrt":
        o, x0, lbx, ubx, lbg, ubg, p = tank()
        x0 = x0.copy()
        x0[o.xi(5)] = -1.0
    else:
        x, u = ca.SX.sym("x", 1), ca.SX.sym("u", 1)
        pk, pg = ca.SX.sym("pk", 1), ca.SX.sym("pg", 1)
        st = ca.Function("inv_stage", [x, u, pk, pg], [pg[0] * (x[0] ** 2 + u[0] ** 2), x + pg[0] * (1 / x[0] + u[0]),
                                                       ca.SX(0, 1)])
        te = ca.Function("inv_term", [x, pk, pg], [0 * x[0], ca.SX(0, 1)])
        o = StageOCP(st, te, 20)
        lbx, ubx, lbg, ubg = o.bounds()
        lbx[o.xi(0)] = ubx[o.xi(0)] = 1.0
        x0, p = np.zeros(o.nw), o.params([0.1])
    r = o.solve(x0, lbx, ubx, lbg, ubg, p)
    assert not r["success"]
    assert r["status"].startswith("Invalid_Number_Detected")


@pytest.mark.parametrize("make", [cartpole, vdp, lambda: acrobot(N=60, T=5.0)], ids=["cartpole", "vdp", "acrobot"])
def test_a_warm_start_from_ipopts_solution_converges_at_once_to_it(make):
    """lam_x0 / lam_g0 from Ipopt's solution (WARM_OPTIONS): at most 3 iterations, Ipopt's point."""
    o, x0, lbx, ubx, lbg, ubg, p = make()
    i = o.solve_ipopt(x0, lbx, ubx, lbg, ubg, p)
    assert i["success"]
    warm = StageOCP(o.stage, o.terminal, o.N, options=riccati.WARM_OPTIONS, warm=True)
    r = warm.solve(i["x"], lbx, ubx, lbg, ubg, p, lam_x0=i["lam_x"], lam_g0=i["lam_g"])
    assert r["success"] and r["iter"] <= 3
    assert abs(r["f"] - i["f"]) <= 1e-6 * max(1.0, abs(i["f"]))
    assert np.max(np.abs(r["x"] - i["x"])) <= 1e-5
    assert np.max(np.abs(r["lam_g"] - i["lam_g"])) <= 1e-4 * max(1.0, np.max(np.abs(i["lam_g"])))


def _cartpole_with_via_points(ks):
    """The cart-pole swing-up with the whole state x_k, k in ks, fixed at Ipopt's optimum of the free
    problem: feasible, and its optimum is that same one (59.1319...)."""
    o, x0, lbx, ubx, lbg, ubg, p = cartpole()
    i = o.solve_ipopt(x0, lbx, ubx, lbg, ubg, p)
    assert i["success"]
    lbx, ubx = lbx.copy(), ubx.copy()
    for k in ks:
        lbx[o.xi(k)] = ubx[o.xi(k)] = i["x"][o.xi(k)]
    return (o, x0, lbx, ubx, lbg, ubg, p), i


def test_fixed_intermediate_states_at_the_optimum_keep_the_optimum():
    """Three whole states fixed mid-horizon (the Schur rows with nonlinear dynamics, at 10, 25, 40) at
    the free problem's optimum: riccati and Ipopt both return it, multipliers included."""
    prob, free = _cartpole_with_via_points([10, 25, 40])
    r, i = both(prob)
    assert_same_optimum(r, i)
    assert abs(r["f"] - free["f"]) <= 1e-8 * free["f"]
    assert np.max(np.abs(r["lam_g"] - i["lam_g"])) <= 1e-5 * max(1.0, np.max(np.abs(i["lam_g"])))


def test_per_stage_parameters_reach_their_own_stage_and_the_terminal_point():
    """A tracking problem whose weights and reference differ per stage (PK's columns, the terminal point
    its last) and whose path row carries the reference too, nonlinear dynamics: Ipopt's optimum on the
    flat NLP built with the same split (a column mixed up in the core would move the optimum)."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    pk, pg = ca.SX.sym("pk", 3), ca.SX.sym("pg", 2)
    h = pg[0]
    st = ca.Function("trk_stage", [x, u, pk, pg], [pk[0] * (x[0] - pk[1]) ** 2 + pg[1] * u[0] ** 2 + pk[2] * x[1] ** 2,
                                                   ca.vertcat(x[0] + h * x[1] + ca.sin(x[0]) * h ** 2 / 2, x[1] + h * u[0]),
                                                   ca.vertcat(x[1] + pk[1])])
    te = ca.Function("trk_term", [x, pk, pg], [pk[0] * (x[0] - pk[1]) ** 2 + pk[2] * x[1] ** 2, ca.vertcat(x[1] + pk[1])])
    N = 40
    o = StageOCP(st, te, N)
    rng = np.random.default_rng(3)
    PK = np.vstack([rng.uniform(0.5, 2, N + 1), np.sin(np.linspace(0, 3, N + 1)), rng.uniform(0, 0.2, N + 1)])
    lbx, ubx, lbg, ubg = o.bounds()
    lbx[o.xi(0)] = ubx[o.xi(0)] = (0.0, 0.0)
    for k in range(N + 1):
        lbg[o.gi(k)], ubg[o.gi(k)] = -1.5, 1.5
    for k in range(N):
        lbx[o.ui(k)], ubx[o.ui(k)] = -3.0, 3.0
    assert_same_optimum(*both((o, np.zeros(o.nw), lbx, ubx, lbg, ubg, o.params([0.1, 0.01], pk=PK))))


def test_a_reachable_fixed_state_with_redundant_rows_in_a_linear_problem_is_solved():
    """Linear dynamics, nx 4, nu 1: x_2 (or x_1) fixed at a state reached by given controls: its four
    rows have rank 2 (1) given x_0; the pivoted Schur factor drops the redundant ones (consistent:
    the linearisation is exact). The counterpart of finding 4, which is about nonlinear dynamics."""
    rng = np.random.default_rng(5)
    nx, nu, N = 4, 1, 10
    A = rng.normal(size=(nx, nx))
    A = A / max(abs(np.linalg.eigvals(A)))
    B = rng.normal(size=(nx, nu))
    st, te = linear(A, B, np.eye(nx), np.eye(nu), sl.solve_discrete_are(A, B, np.eye(nx), np.eye(nu)), name="lin41")
    o = StageOCP(st, te, N)
    lbx, ubx, lbg, ubg = o.bounds()
    x0 = rng.normal(size=nx)
    lbx[o.xi(0)] = ubx[o.xi(0)] = x0
    x1 = A @ x0 + B @ [0.3]
    x2 = A @ x1 + B @ [-0.2]
    for k, val in ((2, x2), (1, x1)):
        lb, ub = lbx.copy(), ubx.copy()
        lb[o.xi(k)] = ub[o.xi(k)] = val
        for j in range(N):
            lb[o.ui(j)], ub[o.ui(j)] = -5.0, 5.0
        assert_same_optimum(*both((o, np.zeros(o.nw), lb, ub, lbg, ubg, o.params([0.0]))))


# ---------------------------------------------------------------------------------------------------
# findings (xfail strict: each asserts the right behaviour)

def test_acrobot_swing_up_is_solved_as_ipopt_solves_it():
    """Spong's acrobot, elbow actuated only, from hanging to upright (N = 60, T = 5 s, |u| <= 10):
    Ipopt: Optimal Solution Found (88.9105 in 61 iterations, restoration at 19-20).  (A workaround:
    mu_init 1 or 10 converges, to another local optimum, 67.97 / 68.84; 0.01, bound_push 0.1 and
    fixed_penalty 1e2 / 1e6 fail the same way.)"""
    r, i = both(acrobot(N=60, T=5.0))
    assert i["success"], i["status"]
    assert r["success"], r["status"]


def test_a_badly_scaled_qp_is_solved():
    """The MPC QP with states and bounds x 1e-4 and the cost x 1e6 (the same problem in other units)."""
    r, i = both(mpc(S=1e-4, c=1e6))
    assert i["success"], i["status"]
    assert r["success"], r["status"]
    assert abs(r["f"] / i["f"] - 1) <= 1e-4


@pytest.mark.xfail(strict=True, reason="finding 3: at iteration 63 (mu 1e-11, tau 1 - 1e-11) the tiny-step "
                   "branch (riccati_ip.c:520) takes z + amax dz unchecked and several variables land exactly on "
                   "their relaxed bound (d = 0: printed from an instrumented copy of the core); sip_mult_update's "
                   "clamp mu / (1e10 d) makes their multipliers inf and the solve ends 'Invalid_Number_Detected "
                   "(an evaluation gave NaN or inf)' though every evaluation was finite")
def test_a_tight_tolerance_on_a_large_cost_converges_with_finite_multipliers():
    """The MPC QP with its cost x 1e6 at tol 1e-10 (at tol 1e-8 and 1e-9 it converges; Ipopt at 1e-10 too)."""
    r, i = both(mpc(c=1e6, options={"tol": 1e-10}))
    assert i["success"], i["status"]
    assert np.all(np.isfinite(r["lam_x"]))
    assert r["success"], r["status"]
    assert abs(r["f"] - i["f"]) <= 1e-6 * abs(i["f"])


def test_via_points_at_the_optimum_are_solved():
    """Finding 1 (b), fixed by the restoration phase: x_5, x_10, x_15 fixed at the free optimum (feasible,
    same optimum); Ipopt enters restoration at iteration 5 and solves it; riccati ended Line_Search_Failed
    at iteration 4 (inf_du 5e4) before it had a restoration phase."""
    prob, free = _cartpole_with_via_points([5, 10, 15])
    r, i = both(prob)
    assert i["success"], i["status"]
    assert r["success"], r["status"]
    assert abs(r["f"] - free["f"]) <= 1e-6 * free["f"]


@pytest.mark.parametrize("k", [2, 48])
def test_a_fixed_state_close_to_another_is_not_declared_unreachable(k):
    prob, free = _cartpole_with_via_points([k])
    r, i = both(prob)
    assert i["success"], i["status"]
    assert not r["status"].startswith("Fixed_Variable_Unreachable"), r["status"]
    assert r["success"], r["status"]
    assert abs(r["f"] - free["f"]) <= 1e-6 * free["f"]


def test_left_out_row_bounds_leave_the_path_rows_free_as_nlpsol_does():
    o, x0, lbx, ubx, lbg, ubg, p = many_rows()
    sol = o.solver(x0=x0, lbx=lbx, ubx=ubx, p=p)
    _, _, free_lbg, free_ubg = o.bounds()
    ref = o.solve(x0, lbx, ubx, free_lbg, free_ubg, p)
    assert o.solver.stats()["success"]
    assert np.array_equal(np.asarray(sol["x"]).ravel(), ref["x"])


def test_a_stage_over_the_cores_size_limit_is_refused_up_front(tmp_path):
    x, u = ca.SX.sym("x", 257), ca.SX.sym("u", 0)
    pk, pg = ca.SX.sym("pk", 1), ca.SX.sym("pg", 1)
    st = ca.Function("big257_stage", [x, u, pk, pg], [ca.sumsqr(x), 0.9 * x, ca.SX(0, 1)])
    te = ca.Function("big257_term", [x, pk, pg], [ca.sumsqr(x), ca.SX(0, 1)])
    with pytest.raises(ValueError, match="256"):
        riccati.compiled_library(st, te, tmp_path, build=False)      # build=False: no compile on a miss


def test_a_numpy_integer_horizon_is_an_integer():
    o = cartpole()[0]
    s = riccati.RiccatiSolver(o.lib, np.int64(o.N), o.nx, o.nu, o.ng, o.split)
    assert s.N == o.N


def test_a_tolerance_below_the_barrier_floor_converges_or_is_refused():
    try:
        prob = mpc(options={"tol": 1e-12}, ipopt_opts={"ipopt.tol": 1e-12})
    except ValueError as e:                                   # refusing it, naming tol, is right too
        assert "tol" in str(e)
        return
    r, i = both(prob)
    assert i["success"], i["status"]
    assert r["success"], r["status"]


def unbounded():
    """min sum u_k with u free and x_k+1 = x_k + u_k (x_0 = 1), 5 stages: unbounded below."""
    x, u = ca.SX.sym("x", 1), ca.SX.sym("u", 1)
    pk, pg = ca.SX.sym("pk", 1), ca.SX.sym("pg", 1)
    st = ca.Function("unbounded_stage", [x, u, pk, pg], [u[0], x + u, ca.SX(0, 1)])
    te = ca.Function("unbounded_term", [x, pk, pg], [0 * x[0], ca.SX(0, 1)])
    o = StageOCP(st, te, 5)
    lbx, ubx, lbg, ubg = o.bounds()
    lbx[o.xi(0)] = ubx[o.xi(0)] = 1.0
    return o, np.zeros(o.nw), lbx, ubx, lbg, ubg, o.params([0.0])


def test_an_unbounded_problem_ends_promptly_as_diverging():
    r, i = both(unbounded())
    assert i["status"] == "Diverging_Iterates"
    assert not r["success"]
    assert r["iter"] <= 200 and not r["status"].startswith("Maximum_Iterations"), (r["status"], r["iter"])


def test_a_warm_start_given_lam_g0_alone_takes_it_with_lam_x0_zero():
    o, x0, lbx, ubx, lbg, ubg, p = vdp()
    i = o.solve_ipopt(x0, lbx, ubx, lbg, ubg, p)
    w = StageOCP(o.stage, o.terminal, o.N, options=riccati.WARM_OPTIONS, warm=True)
    alone = w.solve(i["x"], lbx, ubx, lbg, ubg, p, lam_g0=i["lam_g"])
    zeros = w.solve(i["x"], lbx, ubx, lbg, ubg, p, lam_x0=np.zeros(o.nw), lam_g0=i["lam_g"])
    assert alone["iter"] == zeros["iter"]
    assert np.array_equal(alone["x"], zeros["x"])
