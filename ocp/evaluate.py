"""Evaluate a trajectory against a problem: ZMP, torques, reward, KL and every constraint's worst
violation (with where and by how much).  Shared by the OCP, the DE baseline and the verification."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from derive import Model
from .kl import DEFAULT_VARIANT, kl_divergence
from .problem import StandupProblem, relative_angles
from .reward import total_reward

__all__ = ["model_functions", "TrajectoryEval", "evaluate_trajectory", "Violation", "CONTACT_MARGIN"]

#: the pendulum's vertical ground force must stay above this fraction of its weight (feet stay down)
CONTACT_MARGIN = 0.05


def model_functions(model: Model | str | None = None) -> dict:
    """The CasADi functions of ``model`` (default ``Model.load()``; built once per process)."""
    return Model.load(model).functions


@dataclass
class Violation:
    constraint: str
    amount: float      # > 0 is a violation, in the constraint's unit
    unit: str
    t: float
    detail: str

    def __str__(self):
        return f"{self.constraint}: violated by {self.amount:.3g} {self.unit} at t = {self.t:.3f} s ({self.detail})"


@dataclass
class TrajectoryEval:
    t: np.ndarray
    s: np.ndarray
    zmp: np.ndarray
    fz: np.ndarray
    u: np.ndarray
    reward: np.ndarray
    kl: float
    violations: dict = field(default_factory=dict)   # constraint -> Violation (worst)

    @property
    def max_violation(self) -> float:
        return max([0.0] + [v.amount for v in self.violations.values()])

    def worst(self) -> Violation | None:
        if not self.violations:
            return None
        return max(self.violations.values(), key=lambda v: v.amount)


def _worst(name, excess, t, unit, detail_fn):
    k = int(np.argmax(excess))
    return Violation(name, float(excess[k]), unit, float(t[k]), detail_fn(k)) if excess[k] > 0 else None


def seat_generalised_force(q, seat, params, model: Model | None = None):
    """J_hip(q)^T f: the generalised force (K, N) of a seat force f = (f_x, f_z) (K, 2) [N] at the
    model's hip point (``model.joint_position(q, p, model.hip_joint)``: sum over the links j below it
    of l_j (sin q_j, cos q_j), so row j is l_j (cos q_j f_x - sin q_j f_z), zero for the links above)."""
    model = Model.load(model)
    ls = model.lengths(params)
    fx, fz = seat[:, 0], seat[:, 1]
    return np.column_stack([ls[j] * (np.cos(q[:, j]) * fx - np.sin(q[:, j]) * fz) if j < model.hip_joint else 0 * fx
                            for j in range(model.n)])


_MAPS: dict = {}


def _mapped(model: Model, name: str, k: int):
    """``model.functions[name].map(k)``, kept (building a map costs ~0.15 ms, a solve's evaluation
    makes two): per model hash, function and length; at most 64 kept."""
    key = (model.hash, name, k)
    fn = _MAPS.get(key)
    if fn is None:
        if len(_MAPS) >= 64:
            _MAPS.clear()
        fn = _MAPS[key] = model.functions[name].map(k)
    return fn


def _at(exc, i: int) -> int:
    """The column of row ``i``'s largest entry (the worst joint at sample i)."""
    return int(np.argmax(exc[i]))


_WEIGHTS: dict = {}


def _weight(problem: StandupProblem) -> float:
    """The model's weight m g [N] for the problem's parameters (kept per model and parameter values)."""
    key = (problem.model, problem.params.tobytes())
    w = _WEIGHTS.get(key)
    if w is None:
        if len(_WEIGHTS) >= 64:
            _WEIGHTS.clear()
        w = _WEIGHTS[key] = problem.total_mass * problem.gravity
    return w


def evaluate_trajectory(problem: StandupProblem, t, q, qd, qdd, kl_variant: str = DEFAULT_VARIANT,
                        tol: float = 0.0, boundary_tol_deg: float = 0.0, seat=None, dynamics=None) -> TrajectoryEval:
    """ZMP, torques, reward (on s = t / T) and KL of a sampled trajectory, plus the worst violation of
    each constraint of eq. 19 (violations <= tol are not reported, tol in SI units: N m, rad, N, m, so
    that one tol means one precision whatever unit a violation is reported in (the ZMP's in mm: 1e-6 is
    1 um, not 1 nm below the solvers' own bound relaxation); the start/end postures and rest are checked
    to tol degrees plus ``boundary_tol_deg``, for trajectories that only track them).

    ``seat`` (K, 2): the chair's force on the hip [N] (chair model): the joint torques then carry it,
    ``zmp`` is the feet's centre of pressure and it must lie in the sole for the whole motion.  The
    reward keeps the pendulum's chair-less ZMP and joint torques, the quantities the human profiles
    are made of (their inverse dynamics has no chair either).

    ``dynamics``: (x_zmp (K,), force (2, K), tau (K, N), u (K, N)), the model's ZMP and inverse
    dynamics at these samples when the caller has evaluated them already (the same functions on the
    same numbers: ``ocp.prepared.ResultEvaluator``); default evaluated here."""
    t = np.asarray(t, dtype=float)
    T = t[-1] - t[0]
    s = (t - t[0]) / T
    k = t.size
    model = problem.model
    if dynamics is None:
        P = np.tile(problem.params[:, None], (1, k))
        xz, force = (np.asarray(v) for v in _mapped(model, "zmp", k)(q.T, qd.T, qdd.T, P))
        tau, u = (np.asarray(v).T for v in _mapped(model, "id", k)(q.T, qd.T, qdd.T, P))
        xz = xz.ravel()
    else:
        xz, force, tau, u = dynamics
    fz = force[1]
    xz_reward, u_reward = xz, u
    if seat is not None:
        seat = np.asarray(seat, dtype=float)
        tau = tau - seat_generalised_force(q, seat, problem.params, model)
        u = model.joint_torques(tau)
        fz = force[1] - seat[:, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            xz = -(u[:, 0] + model.ankle_height(problem.params) * (force[0] - seat[:, 0])) / fz
    weight = _weight(problem)
    with np.errstate(invalid="ignore"):
        r = total_reward(s, np.where(force[1] > 0, xz_reward, np.nan), u_reward, problem.support, problem.u_max,
                         problem.weights)
    if problem.target is None:
        kl = float("nan")
    else:
        kl = kl_divergence(problem.target_at(s), r, s, kl_variant) if np.all(np.isfinite(r)) else float("inf")
    v = {}
    names = model.joint_names
    umax = problem.u_max_planned
    exc_u = np.abs(u) - umax
    # the worst joint of a sample is looked up only for the detail of a violation (_worst calls it then)
    v["torque"] = _worst("torque limit |u| <= u_max", exc_u.max(axis=1) - tol, t, "N m",
                         lambda i: f"{names[_at(exc_u, i)]} u = {u[i, _at(exc_u, i)]:+.3f} N m, limit "
                                   f"{umax[_at(exc_u, i)]:.3f}")
    th = relative_angles(q)
    lo, hi = problem.theta_limits[:, 0], problem.theta_limits[:, 1]
    exc_th = np.maximum(lo - th, th - hi)
    v["joint"] = _worst("joint limit", np.degrees(exc_th.max(axis=1) - tol), t, "deg",
                        lambda i: f"{names[_at(exc_th, i)]} angle {np.degrees(th[i, _at(exc_th, i)]):+.2f} deg, range "
                                  f"[{np.degrees(lo[_at(exc_th, i)]):+.1f}, {np.degrees(hi[_at(exc_th, i)]):+.1f}]")
    v["contact"] = _worst("vertical ground force F_z >= 5 % of weight", CONTACT_MARGIN * weight - fz - tol, t, "N",
                          lambda i: f"F_z = {fz[i]:.3f} N")
    after = s >= problem.seat_off if seat is None else np.ones_like(s, dtype=bool)
    lo, hi = problem.support_planned
    with np.errstate(invalid="ignore"):
        exc = np.where(after, np.maximum(lo - xz, xz - hi), -np.inf)
    exc = np.where(np.isnan(exc), np.inf, exc)
    v["zmp"] = _worst("ZMP inside the sole after seat-off", (exc - tol) * 1e3, t, "mm",
                      lambda i: f"ZMP {xz[i] * 1e3:+.1f} mm, sole [{lo * 1e3:+.0f}, {hi * 1e3:+.0f}] mm"
                                + (" (less the margin)" if problem.zmp_margin else ""))
    bnd = np.degrees(np.abs(np.concatenate([q[0] - problem.q_start, q[-1] - problem.q_end, qd[0], qd[-1]])))
    v["boundary"] = _worst("start/end postures at rest", np.array([bnd.max() - tol - boundary_tol_deg]), t[[0]],
                           "deg or deg/s",
                           lambda i: "start seated and end standing, both at rest")
    for c in problem.constraints:
        v[c.name] = _path_constraint_violation(c, model, t, s, q, qd, qdd, u, xz, tol)
    return TrajectoryEval(t, s, xz, fz, u, r, kl, {k_: x for k_, x in v.items() if x is not None})


def _path_constraint_violation(c, model, t, s, q, qd, qdd, u, xz, tol):
    """Worst violation of a user's :class:`ocp.terms.PathConstraint` on the samples."""
    from .terms import point_function
    f = point_function(c.fn, model.n, c.name).map(t.size)
    val = np.asarray(f(t[None, :], q.T, qd.T, qdd.T, u.T, xz[None, :]))            # (m, K)
    lo, hi = c.bounds(model, s)
    with np.errstate(invalid="ignore"):
        exc = np.maximum(lo - val, val - hi)
    exc = np.where(np.isnan(val), np.inf, exc)
    row = np.argmax(exc, axis=0)
    worst = exc.max(axis=0)
    unit = c.unit or "(its unit)"
    return _worst(c.name, worst - tol, t, unit,
                  lambda i: f"value{'' if val.shape[0] == 1 else f'[{row[i]}]'} {val[row[i], i]:+.4g}, bounds "
                            f"[{lo[row[i], i]:+.4g}, {hi[row[i], i]:+.4g}]")
