"""Objectives and path constraints of the stand-up OCP as composable terms.

The OCP minimises a weighted sum of objective terms (``StandupProblem.objective``; default the reward
KL of eqs. 16-18 alone) under eq. 19's constraints plus any :class:`PathConstraint`
(``StandupProblem.constraints``).  Every term sees the trajectory at the collocation points
(:class:`Points`: t, q, q', q'', the joint torques u, the ZMP x_zmp, the reward) and says

* ``structure()``: what changes the NLP's structure (a rebuild); weights, reference trajectories and
  bounds are not in it: they are NLP parameters or bounds, so a new value needs no rebuild;
* ``expression(pts, values)``: its (unweighted) value as a CasADi expression of the points and of its
  own NLP parameters ``values`` (a column of ``n_values`` symbols);
* ``values(problem, s, free_time)``: the numbers of those parameters for one problem.

Terms:

``RewardKL()``         eq. 18 between the problem's target profile and the robot's reward (eq. 17)
``ControlEffort()``    int_0^T sum_i (u_i / u_max,i)^2 dt
``Tracking(theta)``    int sum_i w_i (theta_i - theta_ref,i)^2 over normalised time s (``s_ref``) or
                       over time t [s] (``t_ref``; fixed-time problems): relative joint angles against
                       a given trajectory, e.g. a human's (kinematic similarity)
``Expression(fn)``     a user's own fn(t, q, qd, qdd, u, zmp) -> scalar per point (CasADi; q... are
                       (N, 1) columns at one point), integrated over time, or its value at the end

Integrals over the points use the transcription's own quadrature (trapezoidal: the trapezoidal
rule on the nodes; Hermite-Simpson: Simpson's rule on node, midpoint, node).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import casadi as ca
import numpy as np

__all__ = ["Points", "Term", "RewardKL", "ControlEffort", "Tracking", "Expression", "PathConstraint",
           "quadrature_weights", "check_terms", "point_function"]


def quadrature_weights(s, transcription: str) -> np.ndarray:
    """Weights w with sum_k w_k f(s_k) ~ int_0^1 f ds over the points s of the transcription."""
    s = np.asarray(s, dtype=float)
    if transcription == "hermite_simpson":
        w = np.zeros_like(s)
        h = s[2::2] - s[:-2:2]
        w[:-2:2] += h / 6
        w[1::2] += 4 * h / 6
        w[2::2] += h / 6
        return w
    h = np.diff(s)
    w = np.zeros_like(s)
    w[:-1] += h / 2
    w[1:] += h / 2
    return w


@dataclass
class Points:
    """The trajectory at the K collocation points, as the OCP's CasADi expressions.

    s (K,) normalised time (numbers); T duration (symbol); t (1, K); q, qd, qdd, u (N, K) absolute
    angles, their derivatives and the joint torques [N m]; zmp (1, K) [m] (with the chair model: the
    feet's centre of pressure); reward (1, K) eq. 17; target (1, K) the target profile; u_max (N,);
    params the model's parameters; kl_variant the OCP's eq. 18 variant."""
    model: object
    s: np.ndarray
    transcription: str
    T: ca.SX
    q: ca.SX
    qd: ca.SX
    qdd: ca.SX
    u: ca.SX
    zmp: ca.SX
    reward: ca.SX
    target: ca.SX
    u_max: ca.SX
    params: ca.SX
    kl_variant: str

    @property
    def t(self):
        return ca.DM(self.s).T * self.T

    @property
    def theta(self):
        """Relative joint angles (N, K)."""
        return ca.vertcat(self.q[0, :], self.q[1:, :] - self.q[:-1, :]) if self.q.shape[0] > 1 else self.q

    def integral_ds(self, f):
        """int_0^1 f ds of a (1, K) expression."""
        return ca.dot(ca.DM(quadrature_weights(self.s, self.transcription)), ca.vec(f))

    def integral_dt(self, f):
        """int_0^T f dt of a (1, K) expression."""
        return self.T * self.integral_ds(f)

    def per_point(self, fn: Callable, name: str):
        """fn(t, q, qd, qdd, u, zmp) evaluated at every point: (m, K)."""
        f = point_function(fn, self.model.n, name)
        return f.map(self.s.size)(self.t, self.q, self.qd, self.qdd, self.u, self.zmp)


def point_function(fn: Callable, n: int, name: str) -> ca.Function:
    """A user's fn(t, q, qd, qdd, u, zmp) as a CasADi Function of one point (t, zmp scalars; q, qd,
    qdd, u (n, 1)); ValueError naming ``name`` when fn is not a CasADi expression of them."""
    args = [ca.SX.sym("t"), ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n), ca.SX.sym("u", n),
            ca.SX.sym("zmp")]
    try:
        out = ca.SX(fn(*args))
    except Exception as exc:       # a user's function: say whose it is, whatever went wrong
        raise ValueError(f"{name}: fn(t, q, qd, qdd, u, zmp) failed on CasADi symbols (q... are ({n}, 1)): "
                         f"{type(exc).__name__}: {exc}") from None
    if out.shape[1] != 1 or out.shape[0] < 1:
        raise ValueError(f"{name}: fn must return a scalar or a column, got shape {out.shape}")
    return ca.Function("user_term", args, [out])         # the name is the user's label, not a C identifier


class Term:
    """Base of an objective term: ``weight`` times its value enters the objective."""
    weight: float = 1.0
    needs_target = False

    @property
    def label(self) -> str:
        return getattr(self, "name", None) or type(self).__name__

    def structure(self):
        return (type(self).__name__,)

    def n_values(self, n: int, k: int) -> int:
        return 0

    def values(self, problem, s, free_time: bool) -> np.ndarray:
        return np.zeros(0)

    def expression(self, pts: Points, values):
        raise NotImplementedError

    def check(self, model) -> None:
        if not (isinstance(self.weight, (int, float)) and np.isfinite(self.weight) and self.weight >= 0):
            raise ValueError(f"objective term {self.label}: weight = {self.weight!r} must be a finite number >= 0")


@dataclass(frozen=True)
class RewardKL(Term):
    """Eq. 18 (the OCP's ``kl_variant``, or ``variant``) between the target and the robot's reward."""
    weight: float = 1.0
    variant: str | None = None
    needs_target = True

    def structure(self):
        return ("RewardKL", self.variant)

    def expression(self, pts, values):
        from .kl import kl_divergence
        return kl_divergence(pts.target, pts.reward, pts.s, self.variant or pts.kl_variant)


@dataclass(frozen=True)
class ControlEffort(Term):
    """int_0^T sum_i (u_i / u_max,i)^2 dt [s], u_max the problem's torque limits."""
    weight: float = 1.0

    def expression(self, pts, values):
        n = pts.u.shape[0]
        scaled = pts.u / ca.repmat(pts.u_max, 1, pts.u.shape[1])
        return pts.integral_dt(ca.sum1(scaled**2) if n > 1 else scaled**2)


@dataclass(frozen=True)
class Tracking(Term):
    """int sum_i w_i (theta_i - theta_ref,i)^2 of the relative joint angles against ``theta_ref`` (M, N)
    [rad] sampled at normalised times ``s_ref`` (M,) (integral over s), or at times ``t_ref`` (M,) [s]
    (integral over t; the problem's duration must be fixed).  Linear interpolation between the
    samples, the end values held outside them; ``joint_weights`` (N,) default ones."""
    theta_ref: tuple
    s_ref: tuple | None = None
    t_ref: tuple | None = None
    joint_weights: tuple | None = None
    weight: float = 1.0
    name: str = "tracking"

    def __post_init__(self):
        for key in ("theta_ref", "s_ref", "t_ref", "joint_weights"):
            val = getattr(self, key)
            if val is not None:
                object.__setattr__(self, key, _frozen(val))

    @property
    def time_base(self) -> str:
        return "t" if self.t_ref is not None else "s"

    def structure(self):
        return ("Tracking", self.time_base)

    def check(self, model):
        super().check(model)
        ref = np.asarray(self.theta_ref, dtype=float)
        grid = self.t_ref if self.t_ref is not None else self.s_ref
        if (self.s_ref is None) == (self.t_ref is None):
            raise ValueError(f"{self.name}: give the reference's sample times as s_ref (normalised) or t_ref [s], one of them")
        grid = np.asarray(grid, dtype=float)
        if ref.ndim != 2 or ref.shape[1] != model.n or ref.shape[0] != grid.size or grid.ndim != 1:
            raise ValueError(f"{self.name}: theta_ref must be (M, {model.n}) for model {model.name} "
                             f"({', '.join(model.joint_names)}) with M = len(sample times) = {grid.size}; "
                             f"got {ref.shape}")
        if not (np.all(np.isfinite(ref)) and np.all(np.diff(grid) > 0) and np.all(np.isfinite(grid))):
            raise ValueError(f"{self.name}: theta_ref must be finite, its sample times finite and increasing")
        if self.joint_weights is not None:
            w = np.asarray(self.joint_weights, dtype=float)
            if w.shape != (model.n,) or not np.all(np.isfinite(w) & (w >= 0)):
                raise ValueError(f"{self.name}: joint_weights must be ({model.n},) finite numbers >= 0 (one per joint "
                                 f"of model {model.name}: {', '.join(model.joint_names)}), got {list(self.joint_weights)}")

    def n_values(self, n, k):
        return n * k + n

    def values(self, problem, s, free_time):
        ref = np.asarray(self.theta_ref, dtype=float)
        if self.t_ref is not None:
            if free_time:
                raise ValueError(f"{self.name}: a reference in time t_ref needs a fixed-time OCP (free_time = "
                                 "False); give it in normalised time (s_ref) for a free one")
            x, grid = np.asarray(s) * problem.duration, np.asarray(self.t_ref, dtype=float)
        else:
            x, grid = np.asarray(s), np.asarray(self.s_ref, dtype=float)
        at = np.column_stack([np.interp(x, grid, ref[:, j]) for j in range(ref.shape[1])])   # (K, N)
        w = np.ones(ref.shape[1]) if self.joint_weights is None else np.asarray(self.joint_weights, dtype=float)
        return np.concatenate([at.T.reshape(-1, order="F"), w])

    def expression(self, pts, values):
        n, k = pts.q.shape
        ref = ca.reshape(values[:n * k], n, k)
        w = values[n * k:]
        err = (pts.theta - ref) ** 2
        f = ca.mtimes(w.T, err)
        return pts.integral_dt(f) if self.time_base == "t" else pts.integral_ds(f)


@dataclass(frozen=True)
class Expression(Term):
    """A user's own term: fn(t, q, qd, qdd, u, zmp) -> scalar at one point (CasADi), integrated over
    time (``over = "time"``) or taken at the end point (``over = "end"``)."""
    fn: Callable
    weight: float = 1.0
    over: str = "time"
    name: str = "expression"

    def structure(self):
        return ("Expression", self.fn, self.over, self.name)

    def check(self, model):
        super().check(model)
        if self.over not in ("time", "end"):
            raise ValueError(f"{self.name}: over = {self.over!r}; use 'time' or 'end'")
        if point_function(self.fn, model.n, self.name).size1_out(0) != 1:
            raise ValueError(f"{self.name}: an objective term's fn must return a scalar")

    def expression(self, pts, values):
        f = pts.per_point(self.fn, self.name)
        return f[0, -1] if self.over == "end" else pts.integral_dt(f)


@dataclass(frozen=True)
class PathConstraint:
    """lower <= fn(t, q, qd, qdd, u, zmp) <= upper at every point with s in [s_from, s_to]; fn returns a
    scalar or an (m, 1) column (bounds broadcast).  ``name`` (and ``unit``) label the constraint in
    the infeasibility and violation messages."""
    fn: Callable
    lower: float | tuple = -np.inf
    upper: float | tuple = np.inf
    name: str = "path constraint"
    unit: str = ""
    s_from: float = 0.0
    s_to: float = 1.0

    def __post_init__(self):
        for key in ("lower", "upper"):
            val = np.asarray(getattr(self, key), dtype=float)
            object.__setattr__(self, key, float(val) if val.ndim == 0 else _frozen(val))

    def structure(self):
        return ("PathConstraint", self.fn, self.name)

    def rows(self, model) -> int:
        return point_function(self.fn, model.n, self.name).size1_out(0)

    def bounds(self, model, s) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) (m, K): the bounds where the constraint applies, -inf / inf elsewhere."""
        m = self.rows(model)
        lo = np.broadcast_to(np.asarray(self.lower, dtype=float).reshape(-1, 1), (m, 1))
        hi = np.broadcast_to(np.asarray(self.upper, dtype=float).reshape(-1, 1), (m, 1))
        on = (np.asarray(s) >= self.s_from) & (np.asarray(s) <= self.s_to)
        return np.where(on, lo, -np.inf), np.where(on, hi, np.inf)

    def check(self, model):
        m = self.rows(model)
        for key in ("lower", "upper"):
            val = np.asarray(getattr(self, key), dtype=float).reshape(-1)
            if val.size not in (1, m) or np.any(np.isnan(val)):
                raise ValueError(f"constraint {self.name!r}: {key} must be one number or {m}, not NaN")
        lo = np.broadcast_to(np.asarray(self.lower, dtype=float).reshape(-1), (m,))
        hi = np.broadcast_to(np.asarray(self.upper, dtype=float).reshape(-1), (m,))
        if not np.all(lo <= hi):
            raise ValueError(f"constraint {self.name!r}: lower {self.lower} > upper {self.upper}")
        if np.any(lo == np.inf) or np.any(hi == -np.inf):
            raise ValueError(f"constraint {self.name!r}: lower = +inf or upper = -inf (lower {self.lower}, upper "
                             f"{self.upper}) cannot be met; -inf / +inf mean no lower / upper bound")
        if not 0.0 <= self.s_from <= self.s_to <= 1.0:
            raise ValueError(f"constraint {self.name!r}: need 0 <= s_from <= s_to <= 1")


def check_terms(objective, constraints, model) -> None:
    """ValueError naming the term at fault: not a term, a bad weight or shape, a duplicate name."""
    if not objective:
        raise ValueError("the objective has no term")
    labels = set()
    for t in objective:
        if not isinstance(t, Term):
            raise ValueError(f"objective: {t!r} is not an ocp.terms term (RewardKL, ControlEffort, Tracking, Expression)")
        t.check(model)
        if t.label in labels:
            raise ValueError(f"objective: two terms are labelled {t.label!r}; give them different names")
        labels.add(t.label)
    names = set()
    for c in constraints:
        if not isinstance(c, PathConstraint):
            raise ValueError(f"constraints: {c!r} is not an ocp.terms.PathConstraint")
        if c.name in names:
            raise ValueError(f"constraints: two path constraints are named {c.name!r}")
        names.add(c.name)
        c.check(model)


def _frozen(val):
    """A nested tuple of floats (hashable, immutable) from an array-like."""
    arr = np.asarray(val, dtype=float)
    return tuple(map(tuple, arr)) if arr.ndim == 2 else tuple(arr.tolist())
