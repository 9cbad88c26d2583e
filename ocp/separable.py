"""The OCP's Hessian of the Lagrangian assembled from one point's and one interval's Hessians.

The NLP of :class:`ocp.collocation.StandupOCP` is a sum of pieces that each see a few variables:

* at every point k, the objective's reward-KL integrand (the separable variants, ``ocp.kl.SEPARABLE``),
  the ``Tracking``, ``ControlEffort`` and ``Expression`` integrands (over time t, or seeing t:
  T is then one of z_k's variables), the rows of the user's path constraints and the nonlinear rows (torques, ZMP, contact, the lifted rows, the chair's hip rows) are functions
  of that point's relative angles, rates and accelerations (and its lifted torques and ZMP, its chair
  force): z_k;
* over every interval i, the collocation defects and the regularisation are functions of its nodes'
  (and midpoint's) states and accelerations and of the duration T: z_i.

So the Lagrangian sigma f + lam' g is sum_k L_k(z_k) + sum_i L_i(z_i), and its Hessian is the sum of
the small Hessians of L_k and L_i, each put at its variables' places.  Here L_k and L_i are built
from the OCP's own expressions (``StandupOCP._point_quantities``, ``_point_rows``, ``_defects``,
``_regularisation``: nothing is re-derived), their Hessians by CasADi's SX AD on ONE point and ONE
interval, evaluated at all points by ``Function.map``, and scattered into the NLP's Hessian (upper
triangle, what Ipopt takes) by one constant sparse matrix.  The generated C is one point's and one
interval's code in a loop: a few hundred kB, compiled in seconds (``ocp/cache.py``), instead of the
15 MB of the flat graph's Hessian.

Used for the compiled NLP (``OCPConfig.compiled``) when the structure allows it (:func:`unsupported`
says why not: the ``normalised`` KL, whose normalisations couple all points); otherwise the OCP runs
its scalar graph in CasADi's virtual machine.
"""
from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from .kl import SEPARABLE, kl_integrand, trapezoid_weights
from .terms import ControlEffort, Expression, RewardKL, Tracking, point_function, quadrature_weights

__all__ = ["unsupported", "Blocks", "derivative_functions"]


def unsupported(ocp, objective, constraints) -> str | None:
    """Why the Hessian cannot be assembled point by point for this structure (None: it can)."""
    for t in objective:
        if isinstance(t, (Tracking, ControlEffort, Expression)):
            continue
        if not isinstance(t, RewardKL):
            return f"objective term {t.label}"
        if (t.variant or ocp.config.kl_variant) not in SEPARABLE:
            return f"KL variant {t.variant or ocp.config.kl_variant!r} (not separable over the points)"
    return None


def _offsets(layout: dict) -> dict:
    out, off = {}, 0
    for key, (r, c) in layout.items():
        out[key] = off
        off += r * c
    out["T"] = off
    return out


def _scatter(rows: np.ndarray, cols: np.ndarray, nrow: int, ncol: int, upper: bool = False):
    """The sparsity of the entries (rows, cols) (duplicates summed; ``upper``: folded into the upper
    triangle) and the constant 0/1 matrix taking the entries' values, in the given order, to that
    sparsity's nonzeros."""
    if upper:
        rows, cols = np.minimum(rows, cols), np.maximum(rows, cols)
    pairs, where = np.unique(cols * nrow + rows, return_inverse=True)        # sorted by column, then row
    c, r = pairs // nrow, pairs % nrow
    sp = ca.Sparsity(nrow, ncol, np.searchsorted(c, np.arange(ncol + 1)).tolist(), r.tolist())
    M = ca.DM(ca.Sparsity.triplet(pairs.size, rows.size, where.tolist(), list(range(rows.size))), 1.0)
    return sp, M


class Blocks:
    """One point's and one interval's pieces of ``ocp``'s NLP (built: ``ocp._layout``, ``ocp._slices``
    set) as SX expressions, and where their variables and rows sit in the NLP: cheap to make
    (tens of ms), and all that the compiled library depends on (:meth:`key_parts`)."""

    def __init__(self, ocp, objective, constraints=()):
        model, cfg = ocp.model, ocp.config
        n, N, K = model.n, cfg.n_intervals, cfg.n_points
        nx = 2 * n
        hs = cfg.transcription == "hermite_simpson"
        lifted, chair = ocp._lifted, cfg.chair
        off = _offsets(ocp._layout)
        sl = ocp._slices
        self.N, self.K, self.nw, self.ng, self.np = N, K, off["T"] + 1, max(v.stop for v in sl.values()), ocp._np
        Lc = ca.DM(np.tril(np.ones((n, n))))
        nt, n_par = len(objective), model.n_params

        # --- one point: z = (theta, theta', theta'' [, lifted U, ZMP] [, chair force]) ------------------
        # the duration T too where a term integrates over time or a user's function sees t
        timed = bool(constraints) or any(isinstance(t, (ControlEffort, Expression)) or
                                         (isinstance(t, Tracking) and t.time_base == "t") for t in objective)
        nzp = 3 * n + (n + 1 if lifted else 0) + (2 if chair else 0) + (1 if timed else 0)
        z = self.z = ca.SX.sym("z", nzp)
        # its parameters: target, w_zmp, quadrature weight, params, support, u_max, factor, term weights
        # the terms' own numbers at a point: a Tracking term's reference (n) and joint weights (n)
        n_own = [2 * n if isinstance(t, Tracking) else 0 for t in objective]
        pp = self.pp = ca.SX.sym("pp", 3 + n_par + 2 + n + 1 + nt + 3 + sum(n_own))
        th, thd, thdd = z[0:n], z[n:2 * n], z[2 * n:3 * n]
        j = 3 * n
        Uv, Zv = (z[j:j + n], z[j + n]) if lifted else (ca.SX.zeros(n, 1), ca.SX.zeros(1, 1))
        j += n + 1 if lifted else 0
        Fs = z[j:j + 2] if chair else ca.SX.zeros(2, 1)
        T_pt = z[nzp - 1] if timed else None
        target, wz, qw = pp[0], pp[1], pp[2]
        p_model = pp[3:3 + n_par]
        q = 3 + n_par
        support, umax, half, weights = pp[q:q + 2], pp[q + 2:q + 2 + n], pp[q + 2 + n], pp[q + 3 + n:q + 3 + n + nt]
        Qa, QDa, Aa = ca.mtimes(Lc, th), ca.mtimes(Lc, thd), ca.mtimes(Lc, thdd)     # absolute q, q', q''
        U, zmp, fz, reward, g_lift_u, g_lift_z, _, _, x_hip, z_hip = ocp._point_quantities(
            Qa, QDa, Aa, p_model, umax, support, wz, half, Uv, Zv, Fs)
        qw_s, s_k, end_k = pp[q + 3 + n + nt], pp[q + 4 + n + nt], pp[q + 5 + n + nt]   # quadrature weight, s, last?
        t_k = s_k * T_pt if timed else None

        def user(fn, name):                       # a user's fn(t, q, qd, qdd, u, zmp) at this point
            return point_function(fn, n, name)(t_k, Qa, QDa, Aa, U, zmp)
        weight = model.total_mass(p_model) * model.gravity(p_model)
        rows = ocp._point_rows(U, zmp, fz, weight, g_lift_u, g_lift_z, x_hip, z_hip)
        groups = [("torque", n), ("zmp", 1), ("contact", 1)] + ([("lifted_u", n), ("lifted_z", 1)] if lifted else []) \
            + ([("seat_z", 1), ("seat_x", 1)] if chair else [])
        if chair:
            mu = cfg.friction
            rows["friction_a"], rows["friction_b"] = Fs[0] - mu * Fs[1], -Fs[0] - mu * Fs[1]
            groups += [("friction_a", 1), ("friction_b", 1)]
        for c in constraints:                     # the user's path constraints: m rows at every point
            rows[f"user:{c.name}"] = user(c.fn, c.name)
            groups.append((f"user:{c.name}", rows[f"user:{c.name}"].shape[0]))
        self.r_pt = ca.vertcat(*[ca.vec(rows[g]) for g, _ in groups])
        own = q + 6 + n + nt
        obj = ca.SX(0)
        for k_t, t in enumerate(objective):
            if isinstance(t, Tracking):           # int sum_i w_i (theta_i - ref_i)^2 ds or dt (Tracking.expression)
                ref, wj = pp[own:own + n], pp[own + n:own + 2 * n]
                obj = obj + weights[k_t] * qw_s * ca.dot(wj, (th - ref) ** 2) * (T_pt if t.time_base == "t" else 1)
            elif isinstance(t, ControlEffort):    # int sum_i (u_i / u_max,i)^2 dt (ControlEffort.expression)
                obj = obj + weights[k_t] * qw_s * T_pt * ca.sumsqr(U / umax)
            elif isinstance(t, Expression):       # int fn dt, or fn at the end point (Expression.expression)
                val = user(t.fn, t.name)
                obj = obj + weights[k_t] * (end_k * val if t.over == "end" else qw_s * T_pt * val)
            else:
                obj = obj + weights[k_t] * qw * kl_integrand(target, reward[0, 0], t.variant or cfg.kl_variant)
            own += n_own[k_t]
        self.obj = obj

        # global indices of each point's z (columns: points) and of its rows
        zi = np.empty((nzp, K), dtype=int)
        ri = np.empty((self.r_pt.shape[0], K), dtype=int)
        group_of = {"lifted_u": "lifted", "lifted_z": "lifted", "seat_z": "seat", "seat_x": "seat",
                    "friction_a": "friction", "friction_b": "friction"}
        for k in range(K):
            if hs and k % 2:
                xo, ao, col = off["Xm"], off["Am"], k // 2
            else:
                xo, ao, col = off["Xn"], off["An"], k // 2 if hs else k
            idx = list(xo + nx * col + np.arange(nx)) + list(ao + n * col + np.arange(n))
            if lifted:
                idx += list(off["Uv"] + n * k + np.arange(n)) + [off["Zv"] + k]
            if chair:
                idx += list(off["Fs"] + 2 * k + np.arange(2))
            if timed:
                idx += [off["T"]]
            zi[:, k] = idx
            r = []
            for g, m in groups:
                base = sl[group_of.get(g, g)].start
                if g == "lifted_z":
                    base += n * K                   # the lifted group: n K torque rows, then K ZMP rows
                if g in ("seat_x", "friction_b"):
                    base += K                       # these groups: K rows, then K more
                r += list(base + m * k + np.arange(m))
            ri[:, k] = r
        self.zi, self.ri = zi, ri

        # --- one interval: zv = (x_k, a_k, x_k+1, a_k+1, T [, midpoint x, a]) ----------------------------
        step = 2 if hs else 1
        x0, a0, x1, a1 = ca.SX.sym("x0", nx), ca.SX.sym("a0", n), ca.SX.sym("x1", nx), ca.SX.sym("a1", n)
        T = ca.SX.sym("T")
        ziv = [x0, a0, x1, a1, T]
        if hs:
            xm, am = ca.SX.sym("xm", nx), ca.SX.sym("am", n)
            ziv += [xm, am]
            self.d = ocp._defects(x0, a0, x1, a1, T / N, xm, am)
            Ap = ca.mtimes(Lc, ca.horzcat(a0, am, a1))
        else:
            self.d = ocp._defects(x0, a0, x1, a1, T / N)
            Ap = ca.mtimes(Lc, ca.horzcat(a0, a1))
        self.inv_ds = ca.SX.sym("inv_ds", step)
        self.zv = ca.vertcat(*ziv)
        self.reg = ocp._regularisation(Ap, self.inv_ds)
        zvi = np.empty((self.zv.shape[0], N), dtype=int)
        for i in range(N):
            idx = list(off["Xn"] + nx * i + np.arange(nx)) + list(off["An"] + n * i + np.arange(n)) \
                + list(off["Xn"] + nx * (i + 1) + np.arange(nx)) + list(off["An"] + n * (i + 1) + np.arange(n)) \
                + [off["T"]]
            if hs:
                idx += list(off["Xm"] + nx * i + np.arange(nx)) + list(off["Am"] + n * i + np.arange(n))
            zvi[:, i] = idx
        rows_iv = self.d.shape[0]
        self.zvi = zvi
        self.rvi = sl["dynamics"].start + rows_iv * np.arange(N)[None, :] + np.arange(rows_iv)[:, None]
        self.inv = (1.0 / np.diff(ocp._s)).reshape(N, step).T
        self.qw = trapezoid_weights(ocp._s)
        # the NLP parameters of each point (StandupOCP's layout): offsets of its groups
        ps = ocp._p_slices
        self.po = np.array([ps[g].start for g in ("target", "params", "support", "u_max", "w_zmp", "factor",
                                                  "term_weights")] + [ps["term_weights"].stop])
        self.qw_s = quadrature_weights(ocp._s, cfg.transcription)
        self.s_end = np.vstack([ocp._s, np.arange(K) == K - 1]).astype(float)    # s and "the end point" per point
        # where each Tracking term's numbers sit in p (after the weights: the terms' values in order)
        self.own, off_v = [], self.po[-1]
        for t in objective:
            m = t.n_values(n, K)
            if isinstance(t, Tracking):
                self.own.append((off_v, n))
            off_v += m

    def key_parts(self) -> list:
        """What the compiled library depends on: the point's and the interval's expressions, the
        places of their variables and rows, the numbers built in, this module's code."""
        pt = ca.Function("point", [self.z, self.pp], [self.obj, self.r_pt])
        iv = ca.Function("interval", [self.zv, self.inv_ds], [self.reg, self.d])
        arrays = (self.zi, self.ri, self.zvi, self.rvi, self.inv, self.qw, self.po, self.qw_s, self.s_end,
                  np.array(self.own, dtype=int),
                  np.array([self.nw, self.ng, self.np]))
        return [pt.serialize(), iv.serialize(), *(np.ascontiguousarray(a).tobytes() for a in arrays),
                Path(__file__).read_text()]

    def functions(self) -> dict:
        """{"nlp", "grad_f", "jac_g", "hess_lag"}: the NLP {x, p, f, g} as maps of the point's and the
        interval's functions (the same f and g as the OCP's), (x, p) -> (f, grad f), (x, p) -> (g, jac g)
        and (x, p, lam_f, lam_g) -> the upper triangle of the Hessian of lam_f f + lam_g' g, named as
        CasADi's Ipopt interface names its own (``nlp_grad_f``, ``nlp_jac_g``, ``nlp_hess_l``)."""
        z, pp, zv, inv_ds = self.z, self.pp, self.zv, self.inv_ds
        N, K, nw, ng = self.N, self.K, self.nw, self.ng
        zi, ri, zvi, rvi, po = self.zi, self.ri, self.zvi, self.rvi, self.po
        sigma = ca.SX.sym("sigma")
        lam, lam_i = ca.SX.sym("lam", self.r_pt.shape[0]), ca.SX.sym("lam_i", self.d.shape[0])
        Hp = ca.triu(ca.hessian(sigma * self.obj + ca.dot(lam, self.r_pt), z)[0])
        Hi = ca.triu(ca.hessian(sigma * self.reg + ca.dot(lam_i, self.d), zv)[0])
        Jp, Ji = ca.jacobian(self.r_pt, z), ca.jacobian(self.d, zv)
        fp_h = ca.Function("hess_point", [z, pp, sigma, lam], [ca.vertcat(*Hp.nonzeros())])
        fi_h = ca.Function("hess_interval", [zv, inv_ds, sigma, lam_i], [ca.vertcat(*Hi.nonzeros())])
        fp_f, fp_g = ca.Function("point_f", [z, pp], [self.obj]), ca.Function("point_g", [z, pp], [self.r_pt])
        fp_df = ca.Function("point_grad_f", [z, pp], [self.obj, ca.gradient(self.obj, z)])
        fp_dg = ca.Function("point_jac_g", [z, pp], [self.r_pt, ca.vertcat(*Jp.nonzeros())])
        fi_f = ca.Function("interval_f", [zv, inv_ds], [self.reg])
        fi_g = ca.Function("interval_g", [zv, inv_ds], [self.d])
        fi_df = ca.Function("interval_grad_f", [zv, inv_ds], [self.reg, ca.gradient(self.reg, zv)])
        fi_dg = ca.Function("interval_jac_g", [zv, inv_ds], [self.d, ca.vertcat(*Ji.nonzeros())])
        def triplet(m):
            return (np.asarray(v, dtype=int) for v in m.sparsity().get_triplet())
        (hp_r, hp_c), (jp_r, jp_c), (hi_r, hi_c), (ji_r, ji_c) = (triplet(m) for m in (Hp, Jp, Hi, Ji))

        x, p, lf, lg = ca.MX.sym("x", nw), ca.MX.sym("p", self.np), ca.MX.sym("lam_f"), ca.MX.sym("lam_g", ng)
        P_pt = ca.vertcat(ca.reshape(p[po[0]:po[1]], 1, K), ca.reshape(p[po[4]:po[5]], 1, K), ca.DM(self.qw).T,
                          ca.repmat(ca.vertcat(p[po[1]:po[2]], p[po[2]:po[3]], p[po[3]:po[4]], p[po[5]:po[6]],
                                               p[po[6]:po[7]]), 1, K),
                          ca.DM(self.qw_s).T, ca.DM(self.s_end),
                          *[ca.vertcat(ca.reshape(p[o:o + m * K], m, K), ca.repmat(p[o + m * K:o + m * K + m], 1, K))
                            for o, m in self.own])
        Zp = ca.reshape(x[zi.T.ravel().tolist()], zi.shape[0], K)
        Lp = ca.reshape(lg[ri.T.ravel().tolist()], ri.shape[0], K)
        Zv = ca.reshape(x[zvi.T.ravel().tolist()], zvi.shape[0], N)
        Lv = ca.reshape(lg[rvi.T.ravel().tolist()], rvi.shape[0], N)
        inv = ca.DM(self.inv)
        # the Hessian: each block entry to its place in the NLP's upper triangle (summed where blocks share)
        sp_h, M_h = _scatter(np.r_[zi[hp_r, :].T.ravel(), zvi[hi_r, :].T.ravel()],
                             np.r_[zi[hp_c, :].T.ravel(), zvi[hi_c, :].T.ravel()], nw, nw, upper=True)
        vals = ca.vertcat(ca.vec(fp_h.map(K)(Zp, P_pt, ca.repmat(lf, 1, K), Lp)),
                          ca.vec(fi_h.map(N)(Zv, inv, ca.repmat(lf, 1, N), Lv)))
        hess = ca.Function("nlp_hess_l", [x, p, lf, lg], [ca.MX(sp_h, ca.mtimes(M_h, vals))],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
        # values, gradient and Jacobian: every row of g is one point's or one interval's
        row_all = np.r_[ri.T.ravel(), rvi.T.ravel()]
        if not np.array_equal(np.sort(row_all), np.arange(ng)):
            raise AssertionError("the point and interval rows do not cover the NLP's rows once each")   # a bug here
        _, M_g = _scatter(row_all, np.zeros(row_all.size, dtype=int), ng, 1)
        sp_f, M_f = _scatter(np.r_[zi.T.ravel(), zvi.T.ravel()], np.zeros(zi.size + zvi.size, dtype=int), nw, 1)
        sp_j, M_j = _scatter(np.r_[ri[jp_r, :].T.ravel(), rvi[ji_r, :].T.ravel()],
                             np.r_[zi[jp_c, :].T.ravel(), zvi[ji_c, :].T.ravel()], ng, nw)

        def objective_of(obj_p, reg_v):
            return ca.sum2(obj_p) + ca.sum2(reg_v)

        def rows_of(r_p, d_v):
            return ca.mtimes(M_g, ca.vertcat(ca.vec(r_p), ca.vec(d_v)))

        f = objective_of(fp_f.map(K)(Zp, P_pt), fi_f.map(N)(Zv, inv))
        g = rows_of(fp_g.map(K)(Zp, P_pt), fi_g.map(N)(Zv, inv))
        (obj_p, g_p), (reg_v, g_v) = fp_df.map(K)(Zp, P_pt), fi_df.map(N)(Zv, inv)
        grad = ca.densify(ca.MX(sp_f, ca.mtimes(M_f, ca.vertcat(ca.vec(g_p), ca.vec(g_v)))))
        (r_p, j_p), (d_v, j_v) = fp_dg.map(K)(Zp, P_pt), fi_dg.map(N)(Zv, inv)
        jac = ca.MX(sp_j, ca.mtimes(M_j, ca.vertcat(ca.vec(j_p), ca.vec(j_v))))
        return {"nlp": {"x": x, "p": p, "f": f, "g": g},
                "grad_f": ca.Function("nlp_grad_f", [x, p], [objective_of(obj_p, reg_v), grad], ["x", "p"],
                                      ["f", "grad_f_x"]),
                "jac_g": ca.Function("nlp_jac_g", [x, p], [rows_of(r_p, d_v), jac], ["x", "p"], ["g", "jac_g_x"]),
                "hess_lag": hess}


def derivative_functions(ocp, objective=None, constraints=None) -> dict:
    """:meth:`Blocks.functions` of ``ocp``'s NLP (its built objective terms and constraints by default)."""
    return Blocks(ocp, ocp._terms if objective is None else objective,
                  ocp._constraints if constraints is None else constraints).functions()
