"""The default OCP in stage-wise form for fatrop (a structure-exploiting interior-point solver), to
compare with Ipopt on the same problem (``bench/bench_ocp.py --levers``; docs/method.md, "Speed").

Only the default structure: trapezoidal, fixed time, no chair, not lifted, the reward KL as the one
objective term, no user constraints.  The trapezoidal rule couples q''_k and q''_k+1 in one interval,
which fatrop's x_k+1 = F(x_k, u_k) cannot take directly, so the stage state carries the acceleration:
x_k = (theta_k, theta'_k, theta''_k), u_k = theta''_k+1, and

    theta'_k+1 = theta'_k + h/2 (theta''_k + u_k),  theta_k+1 = theta_k + h/2 (theta'_k + theta'_k+1),
    theta''_k+1 = u_k,

the same equations as :class:`ocp.collocation.StandupOCP`'s trapezoidal rows.  The objective (the
generalised KL is a sum over the points; the jerk regularisation couples x_k and u_k only) and the
path constraints (torques, ZMP, contact) are stage-wise.  The NLP parameters are the OCP's own
(``StandupOCP.parameters``), so one build serves every problem of the structure.
"""
from __future__ import annotations

import time

import casadi as ca
import numpy as np

from .collocation import StandupOCP, _ZMP_SCALE
from .evaluate import CONTACT_MARGIN
from .kl import kl_divergence
from .problem import ProblemError, StandupProblem
from .terms import RewardKL

__all__ = ["FatropOCP"]


class FatropOCP:
    """fatrop on ``ocp``'s default-structure problem (see the module's docstring)."""

    def __init__(self, ocp: StandupOCP, options: dict | None = None):
        cfg = ocp.config
        if (cfg.transcription != "trapezoidal" or cfg.free_time or cfg.chair or ocp._lifted
                or tuple(type(t) for t in ocp._terms) != (RewardKL,) or ocp._constraints):
            raise ProblemError("FatropOCP: only the default structure (trapezoidal, fixed time, no chair, not lifted, "
                               "the reward KL alone, no path constraints)")
        t0 = time.perf_counter()
        self.ocp = ocp
        model = ocp.model
        f = model.functions
        n, N, K = model.n, cfg.n_intervals, cfg.n_points
        s_pts = cfg.point_s()
        p = ca.SX.sym("p", ocp._np)
        off = 0

        def take(m):
            nonlocal off
            out = p[off:off + m]
            off += m
            return out
        p_target, p_model, p_support, p_umax, p_wz, p_half = take(K), take(model.n_params), take(2), take(n), take(K), take(1)
        p_weight = take(1)
        T = ca.SX.sym("T_fixed")          # the duration: a parameter too (appended), the time is fixed
        h = T / N
        X = [ca.SX.sym(f"x{k}", 3 * n) for k in range(N + 1)]
        U = [ca.SX.sym(f"u{k}", n) for k in range(N)]
        Lc = ca.DM(np.tril(np.ones((n, n))))
        zmps, torques, g, eq = [], [], [], []
        weight = model.total_mass(p_model) * model.gravity(p_model)
        for k in range(N + 1):
            th, thd, a = X[k][0:n], X[k][n:2 * n], X[k][2 * n:3 * n]
            q, qd, qa = ca.mtimes(Lc, th), ca.mtimes(Lc, thd), ca.mtimes(Lc, a)
            zmp, force = f["zmp"](q, qd, qa, p_model)
            _, u = f["id"](q, qd, qa, p_model)
            zmps.append(zmp)
            torques.append(u)
            if k < N:                     # fatrop: each stage's gap-closing rows first, then its path rows
                thd1 = thd + h / 2 * (a + U[k])
                nxt = ca.vertcat(th + h / 2 * (thd + thd1), thd1, U[k])
                g.append(X[k + 1] - nxt)
                eq += [True] * (3 * n)
            g += [u, zmp / _ZMP_SCALE, force[1] / weight]
            eq += [False] * (n + 2)
        zmp_row, U_all = ca.horzcat(*zmps), ca.horzcat(*torques)
        reward = StandupOCP._reward_expr(zmp_row, U_all, p_support, p_umax, p_wz, p_half)
        kl = kl_divergence(p_target.T, reward.T, s_pts, cfg.kl_variant)
        ds = np.diff(s_pts)
        reg = sum(cfg.regularisation / ds[k] * ca.sumsqr(ca.mtimes(Lc, U[k] - X[k][2 * n:3 * n])) for k in range(N))
        w = ca.vertcat(*[v for k in range(N) for v in (X[k], U[k])], X[N])
        self._nlp = {"x": w, "p": ca.vertcat(p, T), "f": p_weight * kl + reg, "g": ca.vertcat(*g)}
        self._n, self._N = n, N
        opts = {"structure_detection": "auto", "equality": eq, "print_time": False,
                "fatrop": {"print_level": 0, "tol": cfg.tol, "max_iter": cfg.max_iter, **(options or {})}}
        self.solver = ca.nlpsol("standup_fatrop", "fatrop", self._nlp, opts)
        self.build_time = time.perf_counter() - t0

    def _stage_vector(self, xn, an) -> np.ndarray:
        n, N = self._n, self._N
        out = []
        for k in range(N):
            out += [xn[:, k], an[:, k], an[:, k + 1]]
        out += [xn[:, N], an[:, N]]
        return np.concatenate(out)

    def solve(self, problem: StandupProblem) -> dict:
        """Solve from the OCP's minimum-jerk guess: {"w" (StandupOCP's layout), "kl", "iterations",
        "success", "status", "wall_time"}; the KL evaluated by the OCP's own diagnostic function."""
        o = self.ocp
        n, N = self._n, self._N
        t0 = time.perf_counter()
        parts, T = o._unpack(o.initial_guess(problem))
        x0 = self._stage_vector(parts["Xn"], parts["An"])
        lbx_o, ubx_o, lbg_o, ubg_o = o._bounds(problem)
        lo, hi = o._unpack(lbx_o)[0], o._unpack(ubx_o)[0]
        lbx, ubx = self._stage_vector(lo["Xn"], lo["An"]), self._stage_vector(hi["Xn"], hi["An"])
        sl = o._slices
        # torque/zmp/contact bounds from the OCP's rows, in stage order
        lbg, ubg = [], []
        tq, zm, ct = (np.arange(sl[key].start, sl[key].stop) for key in ("torque", "zmp", "contact"))
        for k in range(N + 1):
            rows = np.r_[tq[k * n:(k + 1) * n], zm[k], ct[k]]
            if k < N:
                lbg.append(np.zeros(3 * n)), ubg.append(np.zeros(3 * n))
            lbg.append(lbg_o[rows]), ubg.append(ubg_o[rows])
        pv = np.r_[o.parameters(problem), problem.duration]
        sol = self.solver(x0=x0, lbx=lbx, ubx=ubx, lbg=np.concatenate(lbg), ubg=np.concatenate(ubg), p=pv)
        wall = time.perf_counter() - t0
        st = self.solver.stats()
        z = np.asarray(sol["x"]).ravel()
        size = 4 * n
        xn = np.column_stack([z[k * size:k * size + 3 * n] for k in range(N)] + [z[N * size:N * size + 3 * n]])
        w = o._pack({"Xn": xn[:2 * n], "An": xn[2 * n:]}, problem.duration)
        kl = float(o._diag(w, o.parameters(problem))[0])
        return {"w": w, "kl": kl, "iterations": int(st.get("iter_count", -1)), "success": bool(st.get("success")),
                "status": st.get("return_status"), "wall_time": wall}
