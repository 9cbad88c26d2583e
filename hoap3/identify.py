"""Identification of the pendulum's masses and lengths from the robot's measured ZMP (paper section II,
Table I): Differential Evolution (the paper's method) and a gradient-based least-squares fit (Ipopt),
with an identifiability analysis.

The model ZMP is eq. 1 evaluated on the recorded angles (velocities and accelerations by
:func:`hoap3.signals.smooth_derivatives`).  The ZMP does not change when all masses scale together,
so only mass ratios and lengths are identifiable from it: the scale is fixed by a total mass
(default: the sum of the reference parameters' masses, for the paper's pendulum Table I's, so that
torques stay comparable with the paper's).

Any chain model (:class:`derive.Model`, default: the default model) is identified the same way: theta
holds its :func:`fit_names`, the lengths, the masses and, as the model has them, the COM offsets c, d and
the inertias I (for the paper's pendulum (l1, l2, l3, m1, m2, m3) [m, kg], the order of the author's code
and of Table I); g and h are fixed.  A parameter the ZMP does not depend on (the last link's length of a
model whose COMs are offsets from the base joints) is held at its reference value and reported as not
identified.
"""
from __future__ import annotations

import inspect
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .robot import Robot, load_robot
from .runs import IdentificationData, check_run, load_identification_data  # noqa: F401 (moved to hoap3.runs; re-exported)
from .atomic import save_figure

__all__ = ["IdentificationData", "IdentificationResult", "load_identification_data", "zmp_function",
           "identify_lsq", "identify_de", "identifiability", "bootstrap", "rmse", "fit_names", "labels", "plot_fit",
           "check_run", "on_bounds", "Bounds", "predict"]

#: kinds of fitted parameters, in the order of theta (g and h are fixed)
_KINDS = ("l", "m", "c", "d", "I")


def fit_names(model) -> list[str]:
    """The parameters an identification of ``model`` fits, in the order of ``theta``: the lengths, the
    masses, then (as the model has them) the COM offsets c, d and the inertias I; g and h (and what
    the model fixes) are not fitted.  For a point-mass 3-link chain: (l_1, l_2, l_3, m_1, m_2, m_3),
    the order of Table I and of the author's code."""
    names = model.param_names
    return [p for kind in _KINDS for p in names if p.split("_")[0] == kind]


def labels(model) -> list[str]:
    """Short labels of :func:`fit_names` (``l_1`` -> ``l1``) used in results, summaries and reports."""
    return [p.replace("_", "") for p in fit_names(model)]


def _kind(name: str) -> str:
    return name.split("_")[0]


def _resolve(model, robot: Robot, zmp_mode: str, p_ref=None) -> tuple:
    """(model, reference p): the model (default: the default one) and its reference parameters (the
    robot's first parameter set for it unless given), with robot.toml's g and, for eq. 1, its ankle
    height (the author's ``paper`` formula has no sole: h = 0)."""
    from derive import Model
    model = Model.load() if model is None else Model.load(model)
    if zmp_mode not in ("eq1", "paper"):
        raise ValueError(f"zmp_mode = {zmp_mode!r}: use 'eq1' or 'paper'")
    if zmp_mode == "paper" and (model.n != 3 or model.spec.com_offset or model.spec.inertia):
        raise ValueError(f"zmp_mode = 'paper' is the author's formula for 3 point masses at the link tips; model "
                         f"{model.name} has {model.n} links" + (", COM offsets" if model.spec.com_offset else "")
                         + (", inertias" if model.spec.inertia else "") + ": use zmp_mode = 'eq1'")
    p = robot.model_params(model) if p_ref is None else model.check_p(p_ref, "p_ref").copy()
    p = np.array(p, dtype=float)
    if not np.all(np.isfinite(p)):
        k = int(np.flatnonzero(~np.isfinite(p))[0])
        raise ValueError(f"p_ref: {model.param_names[k]} = {p[k]} is not finite")
    names = model.param_names
    if "g" in names:
        p[names.index("g")] = robot.g
    if "h" in names:
        p[names.index("h")] = robot.ankle_height if zmp_mode == "eq1" else 0.0
    return model, p


def _theta_to_p(model, theta, p_ref):
    """p (CasADi) with the fitted parameters from ``theta`` and the others from ``p_ref``."""
    fit = fit_names(model)
    parts = [theta[fit.index(n)] if n in fit else float(p_ref[i]) for i, n in enumerate(model.param_names)]
    return ca.vertcat(*parts)


def _held(model, p_ref, fit=None) -> dict:
    """Parameters of :func:`fit_names` held at their reference value (label -> why): those the model's
    ZMP does not depend on (e.g. the last link's length when its COM is an offset from its base), and
    those ``fit`` (names ``m_2``, labels ``m2`` or kinds ``m``; default: all) leaves out."""
    names = fit_names(model)
    if fit is not None:
        fit = {str(f) for f in ([fit] if isinstance(fit, str) else fit)}
        known = set(names) | set(labels(model)) | set(_KINDS)
        unknown = sorted(fit - known)
        if unknown:
            raise ValueError(f"fit: {', '.join(unknown)} not among model {model.name}'s fitted parameters "
                             f"({', '.join(labels(model))}) or kinds ({', '.join(_KINDS)})")
    fz = model.functions["zmp"]
    q, qd, qdd = (ca.SX.sym(s, model.n) for s in ("q", "qd", "qdd"))
    th = ca.SX.sym("theta", len(names))
    z = fz(q, qd, qdd, _theta_to_p(model, th, p_ref))[0]
    out = {}
    for j, n in enumerate(names):
        lab, v = n.replace("_", ""), float(p_ref[model.index(n)])
        if not ca.depends_on(z, th[j]):
            out[lab] = f"does not enter the ZMP (held at {v:g})"
        elif fit is not None and not ({n, lab, _kind(n)} & fit):
            out[lab] = f"not fitted (held at {v:g})"
    return out


def zmp_function(mode: str = "eq1", h: float = 0.040, g: float = 9.80665, model=None, p_ref=None) -> ca.Function:
    """ZMP [m] of the model (default: the default model) as a CasADi Function (q, qd, qdd, theta) ->
    x_zmp, theta the parameters of :func:`fit_names`; g and h as given, the model's other parameters
    (none for a point-mass chain) from ``p_ref`` (default: the robot's first parameter set).

    mode ``eq1``: eq. 1 with the sole ``h`` below the ankle (the default).
    mode ``paper``: the author's MATLAB formula (``calculate_zmp_TP.m``), kept to show where Table I
    comes from: g = -9.80665 inside (z'' + g), only link 1 in the sum of m x'' z, sum(m_i l_i^2 q_i'')
    subtracted in place of the inertia term, and no sole height (3 point masses only).
    """
    robot = load_robot()
    model, p = _resolve(model, robot, mode, p_ref)
    names = model.param_names
    if "g" in names:
        p[names.index("g")] = g
    if "h" in names:
        p[names.index("h")] = h
    n = model.n
    q, qd, qdd = (ca.SX.sym(s, n) for s in ("q", "qd", "qdd"))
    th = ca.SX.sym("theta", len(fit_names(model)))
    if mode == "eq1":
        out = model.functions["zmp"](q, qd, qdd, _theta_to_p(model, th, p))[0]
    else:
        l_, m = th[0:3], th[3:6]
        gg = -g
        s, c = ca.sin(q), ca.cos(q)
        x = ca.cumsum(l_ * s)
        z = ca.cumsum(l_ * c)
        xdd = ca.cumsum(l_ * (c * qdd - s * qd**2))
        zdd = ca.cumsum(-l_ * (s * qdd + c * qd**2))
        num = ca.sum1(m * x * (zdd + gg)) - m[0] * xdd[0] * z[0] - ca.sum1(m * l_**2 * qdd)
        out = num / ca.sum1(m * (zdd + gg))
    return ca.Function(f"zmp_{mode}", [q, qd, qdd, th], [out], ["q", "qd", "qdd", "theta"], ["x_zmp"])


def _torque_function(model, p_ref) -> ca.Function:
    q, qd, qdd = (ca.SX.sym(s, model.n) for s in ("q", "qd", "qdd"))
    th = ca.SX.sym("theta", len(fit_names(model)))
    u = model.functions["id"](q, qd, qdd, _theta_to_p(model, th, p_ref))[1]
    return ca.Function("u_of_theta", [q, qd, qdd, th], [u])


@dataclass
class IdentificationResult:
    """Same fields for every method (scipy ``OptimizeResult`` style)."""
    method: str
    theta: np.ndarray           # the fitted parameters, in the order of ``names`` (:func:`fit_names`)
    rmse: float                 # [m] over the window
    max_abs_u: float            # [N m] over the window
    success: bool
    status: str
    message: str
    nfev: int
    nit: int
    wall_time: float
    zmp_mode: str
    total_mass: float
    extra: dict = field(default_factory=dict)
    #: parameters (or sums, or the torque limit) that sit on a bound or that the ZMP does not depend
    #: on: the data did not determine them; name -> why, e.g. {"m1": "mass_min = 0.5 kg"}
    not_identified: dict = field(default_factory=dict)
    #: labels of theta (``l1``, ..., ``m1``, ..., ``c1``, ``d1``, ``I1``)
    names: tuple = ()
    #: the model's whole parameter vector p with the fit (g and h from robot.toml)
    p: np.ndarray | None = None
    model: str = ""

    def as_dict(self) -> dict:
        return {"method": self.method, **{k: float(v) for k, v in zip(self.names, self.theta)},
                "model": self.model, "rmse_mm": self.rmse * 1e3, "max_abs_u_Nm": self.max_abs_u,
                "success": self.success, "status": self.status, "message": self.message, "nfev": self.nfev,
                "nit": self.nit, "wall_time_s": self.wall_time, "zmp_mode": self.zmp_mode,
                "total_mass_kg": self.total_mass, "not_identified": dict(self.not_identified)}

    def summary(self) -> str:
        """One line: the parameters, the RMSE, and which parameters sit on a bound (not identified)."""
        nid = self.not_identified
        vals = ", ".join(f"{k} = {v:.4f} {_UNIT[k[0]]}" + (f" (NOT IDENTIFIED: {'' if 'held at' in nid[k] else 'on '}{nid[k]})"
                                                            if k in nid else "")
                         for k, v in zip(self.names, self.theta))
        tail = "".join(f"; {k} on {b} (not identified)" for k, b in nid.items() if k not in self.names)
        return f"{self.method}: {vals}; ZMP RMSE {self.rmse * 1e3:.2f} mm{tail}"


_UNIT = {"l": "m", "m": "kg", "c": "m", "d": "m", "I": "kg m^2"}
#: per kind of bounded parameter: the Bounds field and how a message names it
_BOX = {"l": ("length", "length"), "c": ("com_along", "COM offset (along)"), "d": ("com_perp", "COM offset (across)"),
        "I": ("inertia", "inertia")}


def on_bounds(theta, bounds: "Bounds", total_mass: float, max_abs_u: float, rtol: float = 1e-6,
              model=None, held=()) -> dict:
    """Which parameters of a fit (``theta`` in the order of :func:`fit_names` of ``model``, default the
    default model) sit on a bound of the search (within ``rtol`` of the bound's size): the optimum is
    then the bound, not something the data determined.  ``held``: labels not fitted (skipped)."""
    from derive import Model
    model = Model.load() if model is None else Model.load(model)
    th = np.asarray(theta, dtype=float)
    names, labs = fit_names(model), labels(model)
    out = {}
    lengths = [j for j, n in enumerate(names) if _kind(n) == "l"]
    for j, n in enumerate(names):
        kind = _kind(n)
        if labs[j] in held:
            continue
        if kind == "m":
            if abs(th[j] - bounds.mass_min) <= rtol * max(bounds.mass_min, 1.0):
                out[labs[j]] = f"mass_min = {bounds.mass_min:g} kg"
            continue
        field_name, what = _BOX[kind]
        lo, hi = getattr(bounds, field_name)
        size = max(abs(lo), abs(hi))
        if abs(th[j] - lo) <= rtol * (abs(lo) if kind == "l" else size):
            out[labs[j]] = f"{what} lower bound {lo:g} {_UNIT[kind]}"
        elif abs(th[j] - hi) <= rtol * (abs(hi) if kind == "l" else size):
            out[labs[j]] = f"{what} upper bound {hi:g} {_UNIT[kind]}"
    if lengths and abs(th[lengths].sum() - bounds.sum_length_max) <= rtol * bounds.sum_length_max:
        out["+".join(labs[i] for i in lengths)] = f"sum_length_max = {bounds.sum_length_max:g} m"
    if abs(max_abs_u - bounds.torque_max) <= rtol * bounds.torque_max:
        out["max |u|"] = f"torque_max = {bounds.torque_max:g} N m"
    return out


def _with_bounds(message: str, nid: dict) -> str:
    return message + "".join(f"; {k} not identified ({b})" if "held at" in b else
                             f"; {k} not identified (on {b})" for k, b in nid.items())


class _Problem:
    """The windowed data bound into vectorised CasADi functions of theta (the parameters of
    :func:`fit_names`; the model's others from ``p_ref``)."""

    def __init__(self, data: IdentificationData, zmp_mode: str, model, p_ref):
        q, qd, qdd, z = data.windowed()
        if q.shape[1] != model.n:
            raise ValueError(f"identification data has {q.shape[1]} joint angles per sample, model {model.name} "
                             f"has {model.n} joints ({', '.join(model.joint_names)})")
        self.model, self.p_ref = model, np.asarray(p_ref, dtype=float)
        self.z = z
        self.k = z.size
        nth = len(fit_names(model))
        th = ca.MX.sym("theta", nth)
        g, h = float(model.param(p_ref, "g")), float(model.param(p_ref, "h"))
        zf = zmp_function(zmp_mode, h, g, model, p_ref).map(self.k, "serial")
        uf = _torque_function(model, p_ref).map(self.k, "serial")
        Q, QD, QDD = (ca.DM(a.T) for a in (q, qd, qdd))
        pred = zf(Q, QD, QDD, ca.repmat(th, 1, self.k)).T
        u = uf(Q, QD, QDD, ca.repmat(th, 1, self.k))
        self.theta = th
        self.residual_expr = pred - ca.DM(z)
        self.u_expr = ca.vec(u)
        self.residual = ca.Function("residual", [th], [self.residual_expr])
        self.rmse_and_u = ca.Function("rmse_u", [th], [ca.sqrt(ca.sumsqr(self.residual_expr) / self.k),
                                                       ca.mmax(ca.fabs(self.u_expr))])

    @property
    def jac(self) -> ca.Function:
        if not hasattr(self, "_jac"):
            self._jac = ca.Function("residual_jacobian", [self.theta], [ca.jacobian(self.residual_expr, self.theta)])
        return self._jac

    def evaluate(self, theta) -> tuple[float, float]:
        r, u = self.rmse_and_u(theta)
        return float(r), float(u)

    def p_of(self, theta) -> np.ndarray:
        """The model's whole p of fitted parameters ``theta``."""
        return np.asarray(ca.evalf(_theta_to_p(self.model, ca.DM(np.asarray(theta, float)), self.p_ref))).ravel()


@dataclass(frozen=True)
class Bounds:
    """The author's constraints (domain.md) and this tool's search box, per kind of parameter."""
    length: tuple = (0.05, 0.40)      # each l_i [m]
    sum_length_max: float = 0.70      # l_1 + ... + l_N <= [m]
    mass_min: float = 0.5             # each m_i >= [kg]
    torque_max: float = 9.0           # |u_i| <= [N m] at every sample (the author's 2 x 4.5)
    com_along: tuple = (-0.10, 0.40)  # each c_i [m]: from below the base joint to beyond the longest link
    com_perp: tuple = (-0.10, 0.10)   # each d_i [m]: HOAP-3's links are < 0.1 m deep (half the sole's length)
    inertia: tuple = (0.0, 0.20)      # each I_i about its COM [kg m^2]: 8 kg at a 0.15 m radius of gyration

    def box(self, name: str, total_mass: float) -> tuple[float, float]:
        """(lower, upper) of parameter ``name`` (``m_2``, ``c_1``, ...)."""
        kind = _kind(name)
        if kind == "m":
            return (self.mass_min, total_mass)
        return tuple(getattr(self, _BOX[kind][0]))


def _setup(data, model, robot, zmp_mode, p_ref, total_mass, problem=None):
    robot = robot or load_robot()
    model, p = _resolve(model, robot, zmp_mode, p_ref)
    prob = problem or _Problem(data, zmp_mode, model, p)
    ref_mass = float(np.sum(model.masses(p)))
    total_mass = ref_mass if total_mass is None else float(total_mass)
    return robot, model, p, prob, total_mass


def _theta_ref(model, p, total_mass) -> np.ndarray:
    """The reference parameters as theta, masses (and inertias, which scale with them) scaled to the
    total mass."""
    scale = total_mass / float(np.sum(model.masses(p)))
    return np.array([p[model.index(n)] * (scale if _kind(n) in ("m", "I") else 1.0) for n in fit_names(model)])


def identify_lsq(data: IdentificationData, theta0=None, total_mass: float | None = None, zmp_mode: str = "eq1",
                 bounds: Bounds = Bounds(), robot: Robot | None = None, verbose: bool = False,
                 _problem: _Problem | None = None, model=None, p_ref=None, fit=None) -> IdentificationResult:
    """Least-squares fit by Ipopt: min mean squared ZMP residual subject to sum(m) = total_mass (the
    scale), the bounds of each kind of parameter, and |u| <= torque_max at every sample.

    ``model``: a :class:`derive.Model` or its name (default: the default model); the fitted parameters
    are its :func:`fit_names`.  ``p_ref``: the model's reference p (default: the robot's first
    parameter set for it, robot.toml): the start (``theta0`` overrides it), the total mass, and the
    value of the parameters the ZMP does not depend on and of those ``fit`` (names, labels or kinds,
    e.g. ``("l", "m", "c")``; default: all) leaves out: held, reported as not identified.  Its g and h
    are replaced by robot.toml's (h = 0 for the ``paper`` formula).  The result's ``p`` is the model's
    whole parameter vector with the fit (what the OCP, the controller and the simulations take)."""
    t0 = time.perf_counter()
    robot, model, p, prob, total_mass = _setup(data, model, robot, zmp_mode, p_ref, total_mass, _problem)
    names, labs = fit_names(model), labels(model)
    th = prob.theta
    held = _held(model, p, fit)
    theta0 = _theta_ref(model, p, total_mass) if theta0 is None else np.asarray(theta0, dtype=float)
    if theta0.shape != (len(names),):
        raise ValueError(f"theta0: {theta0.size} values, model {model.name} fits {len(names)} ({', '.join(labs)})")
    lbx = np.array([bounds.box(n, total_mass)[0] for n in names])
    ubx = np.array([bounds.box(n, total_mass)[1] for n in names])
    for j, lab in enumerate(labs):
        if lab in held:                 # held exactly at the reference (not scaled to the total mass)
            lbx[j] = ubx[j] = theta0[j] = p[model.index(names[j])]
    theta0 = np.clip(theta0, lbx, ubx)
    il = [j for j, n in enumerate(names) if _kind(n) == "l"]
    im = [j for j, n in enumerate(names) if _kind(n) == "m"]
    f = 1e6 * ca.sumsqr(prob.residual_expr) / prob.k        # mm^2
    opts = {"ipopt.print_level": 5 if verbose else 0, "print_time": False, "ipopt.tol": 1e-10,
            "ipopt.max_iter": 200, "ipopt.sb": "yes", "ipopt.bound_relax_factor": 0.0,
            "ipopt.constr_viol_tol": 1e-10}
    # Constraint generation: the torque limit (N K inequalities) triples Ipopt's time and is rarely
    # active; solve without it first and re-solve with it (warm) only if the solution violates it.
    iters, rounds = 0, []
    for with_torque in (False, True):
        g = ca.vertcat(sum(th[j] for j in il), sum(th[j] for j in im), *([prob.u_expr] if with_torque else []))
        nu = prob.k * model.n if with_torque else 0
        lbg = np.concatenate([[0.0, total_mass], -bounds.torque_max * np.ones(nu)])
        ubg = np.concatenate([[bounds.sum_length_max, total_mass], bounds.torque_max * np.ones(nu)])
        solver = ca.nlpsol("ident", "ipopt", {"x": th, "f": f, "g": g}, opts)
        sol = solver(x0=theta0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = solver.stats()
        iters += int(stats["iter_count"])
        rounds.append("with torque limits" if with_torque else "without torque limits")
        theta0 = np.asarray(sol["x"]).ravel()
        if prob.evaluate(theta0)[1] <= bounds.torque_max * (1 + 1e-9):
            break
    theta = np.asarray(sol["x"]).ravel()
    r, umax = prob.evaluate(theta)
    success = bool(stats["success"]) and umax <= bounds.torque_max * (1 + 1e-6)
    nid = {**on_bounds(theta, bounds, total_mass, umax, model=model, held=held), **held}
    return IdentificationResult("least_squares_ipopt", theta, r, umax, success, stats["return_status"],
                                _with_bounds(f"{stats['return_status']} ({', then '.join(rounds)})", nid),
                                iters + len(rounds), iters, time.perf_counter() - t0, zmp_mode, total_mass,
                                not_identified=nid, names=tuple(labs), p=prob.p_of(theta), model=model.name)


def identify_de(data: IdentificationData, total_mass: float | None = None, zmp_mode: str = "eq1",
                bounds: Bounds = Bounds(), robot: Robot | None = None, seed: int = 1, maxiter: int = 300,
                popsize: int = 15, tol: float = 1e-8, progress=None, model=None, p_ref=None,
                fit=None) -> IdentificationResult:
    """Differential Evolution (scipy), the paper's method, under the same constraints as
    :func:`identify_lsq`.  Decision variables: the fitted parameters but the last mass (m_N = total_mass
    - the others) and those the ZMP does not depend on (held); constraints by scipy's feasibility rules
    (no penalty weights to tune)."""
    from scipy.optimize import LinearConstraint, NonlinearConstraint, differential_evolution

    t0 = time.perf_counter()
    robot, model, p, prob, total_mass = _setup(data, model, robot, zmp_mode, p_ref, total_mass)
    names, labs = fit_names(model), labels(model)
    held = _held(model, p, fit)
    ref = _theta_ref(model, p, total_mass)
    for j, lab in enumerate(labs):
        if lab in held:
            ref[j] = p[model.index(names[j])]
    im = [j for j, n in enumerate(names) if _kind(n) == "m"]
    free = [j for j in range(len(names)) if labs[j] not in held and j != im[-1]]
    cache: dict = {}

    def full(y):
        th = ref.copy()
        th[free] = y
        th[im[-1]] = total_mass - th[im[:-1]].sum()
        return th

    def ev(y):
        key = y.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = prob.evaluate(full(y))
        return cache[key]

    nfev = [0]

    def fitness(y):
        nfev[0] += 1
        return ev(y)[0] * 1e3        # RMSE [mm]

    a_len = np.array([[1.0 if _kind(names[j]) == "l" else 0.0 for j in free]])
    held_len = sum(ref[j] for j, n in enumerate(names) if _kind(n) == "l" and j not in free)
    a_mass = np.array([[1.0 if _kind(names[j]) == "m" else 0.0 for j in free]])
    cons = [LinearConstraint(a_len, -np.inf, bounds.sum_length_max - held_len),
            LinearConstraint(a_mass, -np.inf, total_mass - bounds.mass_min),
            NonlinearConstraint(lambda y: ev(y)[1], -np.inf, bounds.torque_max)]
    n_mass = len(im)
    box = [(bounds.mass_min, total_mass - (n_mass - 1) * bounds.mass_min) if _kind(names[j]) == "m"
           else bounds.box(names[j], total_mass) for j in free]
    kw = {"rng": seed} if "rng" in inspect.signature(differential_evolution).parameters else {"seed": seed}

    def cb(intermediate_result):
        if progress:
            progress(intermediate_result)

    res = differential_evolution(fitness, box, constraints=cons, maxiter=maxiter, popsize=popsize, tol=tol,
                                 mutation=(0.5, 1.0), recombination=0.8, polish=False, init="sobol",
                                 callback=cb, **kw)
    theta = full(res.x)
    r, umax = prob.evaluate(theta)
    nid = {**on_bounds(theta, bounds, total_mass, umax, rtol=1e-3, model=model, held=held), **held}  # DE stops near, not on, a bound
    return IdentificationResult("differential_evolution", theta, r, umax, bool(res.success), str(res.success),
                                _with_bounds(str(res.message), nid), nfev[0], int(res.nit), time.perf_counter() - t0,
                                zmp_mode, total_mass, not_identified=nid, names=tuple(labs), p=prob.p_of(theta),
                                model=model.name)


def rmse(data: IdentificationData, theta, zmp_mode: str = "eq1", robot: Robot | None = None, model=None,
         p_ref=None) -> float:
    """ZMP RMSE [m] of parameters theta (:func:`fit_names` of ``model``) over the data's window."""
    _, _, _, prob, _ = _setup(data, model, robot, zmp_mode, p_ref, None)
    return prob.evaluate(np.asarray(theta, dtype=float))[0]


def _scales(names, theta) -> np.ndarray:
    """Typical size of each parameter for a relative sensitivity: its value, or for a parameter near
    zero (a COM offset d, an inertia) a size of its kind (1 cm, 1e-3 kg m^2)."""
    floor = {"l": 1e-2, "m": 1e-2, "c": 1e-2, "d": 1e-2, "I": 1e-3}
    return np.array([abs(v) if abs(v) > floor[_kind(n)] else floor[_kind(n)] for n, v in zip(names, theta)])


def identifiability(data: IdentificationData, theta, zmp_mode: str = "eq1", robot: Robot | None = None,
                    profile_steps: int = 21, model=None, p_ref=None, fit=None) -> dict:
    """What the ZMP determines about theta (:func:`fit_names` of ``model``).

    * singular values of the residual Jacobian dr/dtheta (K x n, parameters scaled by their values,
      or a size of their kind near zero, so the numbers compare) over the parameters the ZMP depends
      on (``held``: those it does not): the smallest is ~0 and its direction is the mass scaling
      (masses and inertias together);
    * ``flat_directions``: the directions of the singular values below 1e-8 of the largest (the
      components >= 0.05 of each, by label); a chain with COM offsets and inertias has more than the
      scale (the ZMP sees each link's mass, first moment and inertia about its joint only in
      combinations), and ``scale_in_flat_space`` (1: the scale is one of them);
    * the same with the scale fixed (directions tangent to sum(m) = const);
    * a profile of the RMSE along the weakest remaining direction: the parameter change that costs
      only 1 % more RMSE.
    """
    robot, model, p, prob, _ = _setup(data, model, robot, zmp_mode, p_ref, None)
    names, labs = fit_names(model), labels(model)
    held = _held(model, p, fit)
    theta = np.asarray(theta, dtype=float)
    use = [j for j in range(len(names)) if labs[j] not in held]
    sc = _scales(names, theta)
    J = (np.asarray(prob.jac(theta)) * sc)[:, use]     # relative sensitivity: d r / d (theta / scale)
    _, s, vt = np.linalg.svd(J, full_matrices=False)
    kinds = [_kind(names[j]) for j in use]
    scale_dir = np.array([theta[j] / sc[j] if k in ("m", "I") else 0.0 for j, k in zip(use, kinds)])
    scale_dir /= np.linalg.norm(scale_dir)
    cos_scale = float(abs(vt[-1] @ scale_dir))
    flat = s <= 1e-8 * s[0]             # exactly flat directions (the scale, and any other the model has)
    flat_dirs = [{labs[j]: float(v) for j, v in zip(use, row) if abs(v) >= 0.05} for row in vt[flat]]
    # tangent space of sum(m) = const, in scaled coordinates: w . dx = 0 with w_j = scale_j for masses
    w = np.array([sc[j] if k == "m" else 0.0 for j, k in zip(use, kinds)])
    basis = np.linalg.svd(w[None, :])[2][1:].T        # (n, n - 1) orthonormal, orthogonal to w
    _, s_red, vt_red = np.linalg.svd(J @ basis, full_matrices=False)
    weak = np.zeros(len(names))
    weak[use] = basis @ vt_red[-1]                     # weakest direction, d (theta / scale)
    positive = np.array([_kind(n) in ("l", "m") and v > 0 for n, v in zip(names, theta)])
    r0 = prob.evaluate(theta)[0]
    steps = np.linspace(-0.5, 0.5, profile_steps)

    def moved(a):       # log steps for the positive kinds (as a relative change), linear for the others
        return np.where(positive, theta * np.exp(a * weak * sc / np.where(positive, theta, 1.0)), theta + a * weak * sc)

    prof = [prob.evaluate(moved(a))[0] for a in steps]
    ok = [a for a, r in zip(steps, prof) if r <= 1.01 * r0]
    return {"parameters": [labs[j] for j in use], "held": held,
            "singular_values": s.tolist(), "scale_direction_cosine": cos_scale,
            "flat_directions": flat_dirs,
            "scale_in_flat_space": float(np.linalg.norm(vt[flat] @ scale_dir)) if flat.any() else 0.0,
            "singular_values_scale_fixed": s_red.tolist(), "condition_scale_fixed": float(s_red[0] / s_red[-1]),
            "weakest_direction": {labs[j]: float(weak[j]) for j in use},
            "profile_step": steps.tolist(), "profile_rmse": prof,
            "weak_range_1pct": [float(min(ok)), float(max(ok))] if ok else [0.0, 0.0]}


def bootstrap(data: IdentificationData, theta0, n: int = 20, block_s: float = 0.2, seed: int = 0,
              zmp_mode: str = "eq1", robot: Robot | None = None, total_mass: float | None = None, model=None,
              p_ref=None, fit=None) -> dict:
    """Moving-block bootstrap over the window: refit by least squares on ``n`` resampled sets of
    contiguous blocks of ``block_s`` seconds; returns the mean, std and 5-95 % range of each parameter."""
    robot = robot or load_robot()
    model, p = _resolve(model, robot, zmp_mode, p_ref)
    labs = labels(model)
    rng = np.random.default_rng(seed)
    idx = np.flatnonzero(data.window & np.isfinite(data.zmp))
    dt = float(np.median(np.diff(data.t)))
    b = max(2, int(round(block_s / dt)))
    starts = np.arange(0, idx.size - b + 1)
    fits = []
    for _ in range(n):
        pick = rng.choice(starts, size=int(np.ceil(idx.size / b)))
        sel = np.concatenate([idx[s:s + b] for s in pick])[: idx.size]
        sub = IdentificationData(data.t[sel], data.q[sel], data.qd[sel], data.qdd[sel], data.zmp[sel],
                                 np.ones(sel.size, dtype=bool), data.seat_off_t, data.description)
        res = identify_lsq(sub, theta0=theta0, zmp_mode=zmp_mode, robot=robot, total_mass=total_mass,
                           model=model, p_ref=p, fit=fit)
        if res.success:
            fits.append(res.theta)
    fits = np.array(fits)
    if fits.size == 0:
        return {"n": 0}
    return {"n": int(len(fits)), "block_s": block_s,
            "mean": dict(zip(labs, fits.mean(0).tolist())),
            "std": dict(zip(labs, fits.std(0, ddof=1).tolist())),
            "p05": dict(zip(labs, np.percentile(fits, 5, axis=0).tolist())),
            "p95": dict(zip(labs, np.percentile(fits, 95, axis=0).tolist()))}


def predict(data: IdentificationData, theta, zmp_mode="eq1", robot: Robot | None = None, model=None,
            p_ref=None) -> np.ndarray:
    """Model ZMP [m] over the whole run (not only the window)."""
    robot = robot or load_robot()
    model, p = _resolve(model, robot, zmp_mode, p_ref)
    f = zmp_function(zmp_mode, model.param(p, "h"), model.param(p, "g"), model, p).map(data.t.size)
    th = np.tile(np.asarray(theta, dtype=float)[:, None], (1, data.t.size))
    return np.asarray(f(data.q.T, data.qd.T, data.qdd.T, th)).ravel()


def plot_fit(data: IdentificationData, fits: dict, path, robot: Robot | None = None, zmp_mode="eq1", model=None,
             p_ref=None):
    """Paper Fig. 2: measured vs model ZMP with the sole's limits; ``fits`` maps a label to theta."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    robot = robot or load_robot()
    fig, ax = plt.subplots(figsize=(8, 4.2))
    ax.plot(data.t, data.zmp * 1e3, color="0.35", lw=1.2, label=f"measured (FSR, {data.description['combine']})")
    for (label, theta), style in zip(fits.items(), ["-", "--", ":", "-."]):
        z = predict(data, theta, zmp_mode, robot, model, p_ref)
        ax.plot(data.t, z * 1e3, style, lw=1.6, label=label)
    for lim in robot.support:
        ax.axhline(lim * 1e3, color="m", ls=":", lw=1.2)
    ax.axvline(data.seat_off_t, color="k", ls="--", lw=0.8)
    ax.text(data.seat_off_t, robot.support[1] * 1e3, " seat-off", va="bottom", fontsize=8)
    ax.axvspan(data.t[0], data.seat_off_t, color="0.9", zorder=-1)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("sagittal ZMP from the ankle (mm)")
    ax.set_title("HOAP-3 stand-up: measured vs pendulum ZMP (sole limits dotted)")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    return path
