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
                "total_mass_kg": self.total_mass, "not_identified": dict(self.not_identified),
                **{k: self.extra[k] for k in ("runs", "run_weights", "prior") if k in self.extra}}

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


def as_runs(data) -> list:
    """One :class:`IdentificationData` or a list of them (runs fitted jointly) -> a list."""
    runs = list(data) if isinstance(data, (list, tuple)) else [data]
    if not runs:
        raise ValueError("identification: no runs given")
    for i, r in enumerate(runs):
        if not isinstance(r, IdentificationData):
            raise TypeError(f"identification run {i + 1}: {type(r).__name__}, not IdentificationData")
    return runs


def run_label(data: IdentificationData, i: int = 0) -> str:
    """A run's label: its ``description["run"]`` (set by the run loader), else ``run <i + 1>``."""
    return str(data.description.get("run") or f"run {i + 1}")


#: identification's functions and solvers compiled to C through the project's disk cache (ocp/cache.py);
#: False: CasADi's virtual machine (the same numbers, ~5x slower; no compiler needed)
COMPILED = True
#: the compile cache's folder for them (None: ``ocp.cache.cache_dir()``'s default; $STANDUP_CACHE_DIR wins);
#: the pipeline sets it from the configuration's ``[ocp] cache_dir`` while it identifies
CACHE_DIR: str | None = None


def _compiled_function(fn: ca.Function) -> ca.Function:
    """``fn`` as C from the project's compile cache (``ocp.cache``: keyed by the function, built once
    under a lock, written atomically inside the cache folder, never into the working directory), else
    (``COMPILED`` off, no compiler, a failed compile) ``fn`` itself, interpreted by CasADi."""
    if not COMPILED:
        return fn
    from ocp.cache import cache_dir, compiled_library, loaded
    from ocp.fatrop_lib import _Generator
    ext, _ = loaded(lambda: compiled_library(None, cache_dir(CACHE_DIR), make_solver=lambda: _Generator([fn]),
                                             key_parts=[fn.serialize(), "hoap3.identify"]),
                    lambda lib: ca.external(fn.name(), str(lib)))
    return fn if ext is None else ext


def _compiled_nlpsol(name: str, nlp: dict, opts: dict) -> ca.Function:
    """An Ipopt solver of ``nlp`` whose functions come from the project's compile cache (keyed by the
    NLP's structure; its numbers are parameters), else (``COMPILED`` off, no compiler, a failed compile)
    of the expressions in CasADi's virtual machine."""
    if COMPILED:
        from ocp.cache import cache_dir, compiled_library, loaded
        solver, _ = loaded(lambda: compiled_library(nlp, cache_dir(CACHE_DIR)),
                           lambda lib: ca.nlpsol(name, "ipopt", str(lib), opts))
        if solver is not None:
            return solver
    return ca.nlpsol(name, "ipopt", nlp, opts)


class _Problem:
    """The windowed samples of one or several runs, stacked, bound into CasADi functions of theta (the
    parameters of :func:`fit_names`; the model's others from ``p_ref``).  The least-squares objective
    takes per-sample weights ``w`` (a run's share, a cross-validation fold, a bootstrap resample) and a
    Gaussian prior as parameters, so one solver, built once and compiled (the disk cache), serves every fit on these
    samples."""

    def __init__(self, data, zmp_mode: str, model, p_ref):
        runs = as_runs(data)
        parts = [r.windowed() for r in runs]
        self.labels = [run_label(r, i) for i, r in enumerate(runs)]
        for lab, (q, _, _, z) in zip(self.labels, parts):
            if q.shape[1] != model.n:
                raise ValueError(f"identification data ({lab}) has {q.shape[1]} joint angles per sample, model "
                                 f"{model.name} has {model.n} joints ({', '.join(model.joint_names)})")
            if z.size == 0:
                raise ValueError(f"identification data ({lab}): no sample in the fit's window")
        edges = np.cumsum([0] + [p[3].size for p in parts])
        self.slices = [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]
        q, qd, qdd, z = (np.concatenate([p[i] for p in parts]) for i in range(4))
        self.model, self.p_ref = model, np.asarray(p_ref, dtype=float)
        self.z = z
        self.k = z.size
        nth = len(fit_names(model))
        th = ca.MX.sym("theta", nth)
        g, h = float(model.param(p_ref, "g")), float(model.param(p_ref, "h"))
        zf = zmp_function(zmp_mode, h, g, model, p_ref).map(self.k, "serial")
        uf = _torque_function(model, p_ref).map(self.k, "serial")
        # the samples are a parameter of the functions, not constants in them: the compiled code is one
        # loop over the samples whatever their number (small, quick to compile)
        n = model.n
        self.data = ca.DM(np.vstack([q.T, qd.T, qdd.T, z[None, :]]))
        D = ca.MX.sym("data", 3 * n + 1, self.k)
        self._data_sym = D
        pred = zf(D[:n, :], D[n:2 * n, :], D[2 * n:3 * n, :], ca.repmat(th, 1, self.k)).T
        u = uf(D[:n, :], D[n:2 * n, :], D[2 * n:3 * n, :], ca.repmat(th, 1, self.k))
        self.theta = th
        self.residual_expr = pred - D[3 * n, :].T
        self.u_expr = ca.vec(u)          # sample-major: u_1..u_N of sample 1, then sample 2, ...
        self._residual = ca.Function("residual", [th, D], [self.residual_expr])
        w = ca.MX.sym("w", self.k)
        self.w = w
        self.prior_a, self.prior_theta = ca.MX.sym("prior_a", nth), ca.MX.sym("prior_theta", nth)
        r2 = self.residual_expr ** 2
        self.objective = 1e6 * ca.dot(w, r2) / ca.sum1(w) + ca.sumsqr(self.prior_a * (th - self.prior_theta))
        active = ca.repmat(ca.gt(w, 0).T, model.n, 1)
        outs = [ca.sqrt(ca.dot(w, r2) / ca.sum1(w)), ca.mmax(ca.fabs(u) * active)]
        self._rmse_and_u = _compiled_function(ca.Function("rmse_u", [th, w, D], outs))
        self._ones = ca.DM.ones(self.k)
        self._solvers: dict = {}

    def residual(self, theta) -> ca.DM:
        """Model minus measured ZMP [m] of every stacked windowed sample."""
        return self._residual(theta, self.data)

    def jac(self, theta) -> ca.DM:
        """d residual / d theta (K x n)."""
        if not hasattr(self, "_jac"):
            self._jac = ca.Function("residual_jacobian", [self.theta, self._data_sym],
                                    [ca.jacobian(self.residual_expr, self.theta)])
        return self._jac(theta, self.data)

    def weights(self, run_weights: str = "sample", weights=None) -> np.ndarray:
        """Per-sample weights: ``sample`` (each sample counts once: a longer run counts more) or ``run``
        (each run the same total), times ``weights`` (a mask or multiplicities over the stacked samples)."""
        if run_weights not in ("sample", "run"):
            raise ValueError(f"run_weights = {run_weights!r}: use 'sample' or 'run'")
        w = np.ones(self.k)
        if run_weights == "run":
            for s in self.slices:
                w[s] = self.k / (len(self.slices) * (s.stop - s.start))
        if weights is not None:
            m = np.asarray(weights, dtype=float)
            if m.shape != (self.k,) or not np.all(m >= 0) or not (m.sum() > 0):
                raise ValueError(f"weights: {m.shape} values >= 0, not all 0, needed: one per windowed sample ({self.k})")
            w = w * m
        return w

    def evaluate(self, theta, w=None) -> tuple[float, float]:
        """(ZMP RMSE [m], max |u| [N m]) over the samples of weight > 0 (default: all, equally)."""
        r, u = self._rmse_and_u(theta, self._ones if w is None else w, self.data)
        return float(r), float(u)

    def solver(self, il, im, with_torque: bool, verbose: bool = False):
        """The Ipopt solver of the weighted fit: constraints sum(l) (il), sum(m) (im) and, ``with_torque``,
        every sample's torques; built (and compiled) once per problem."""
        key = (tuple(il), tuple(im), with_torque, verbose)
        if key not in self._solvers:
            th = self.theta
            g = ca.vertcat(sum(th[j] for j in il), sum(th[j] for j in im), *([self.u_expr] if with_torque else []))
            opts = {"ipopt.print_level": 5 if verbose else 0, "print_time": False, "ipopt.tol": 1e-10,
                    "ipopt.max_iter": 200, "ipopt.sb": "yes", "ipopt.bound_relax_factor": 0.0,
                    "ipopt.constr_viol_tol": 1e-10}
            nlp = {"x": th, "f": self.objective, "g": g,
                   "p": ca.vertcat(self.w, self.prior_a, self.prior_theta, ca.vec(self._data_sym))}
            self._solvers[key] = _compiled_nlpsol("ident", nlp, opts)
        return self._solvers[key]

    def p_of(self, theta) -> np.ndarray:
        """The model's whole p of fitted parameters ``theta``."""
        return np.asarray(ca.evalf(_theta_to_p(self.model, ca.DM(np.asarray(theta, float)), self.p_ref))).ravel()


#: the last few problems built (fingerprint of the data, model, formula and p_ref -> _Problem): a second
#: fit of the same samples (a warm fit, a cross-validation fold, a bootstrap resample) reuses its solver
_PROBLEMS: dict = {}


def _problem_for(data, zmp_mode, model, p) -> _Problem:
    import hashlib
    h = hashlib.sha1()
    for i, r in enumerate(as_runs(data)):
        for a in (r.q, r.qd, r.qdd, r.zmp, r.window):
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(run_label(r, i).encode("utf-8", "surrogateescape"))     # a run folder's name may not be UTF-8
    key = (model.name, model.hash, str(model.root), zmp_mode, np.asarray(p, float).tobytes(), h.hexdigest(),
           COMPILED, CACHE_DIR)                 # compiled or interpreted, and from which cache: another problem
    if key not in _PROBLEMS:
        while len(_PROBLEMS) >= 4:
            _PROBLEMS.pop(next(iter(_PROBLEMS)))
        _PROBLEMS[key] = _Problem(data, zmp_mode, model, p)
    return _PROBLEMS[key]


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
    prob = problem or _problem_for(data, zmp_mode, model, p)
    ref_mass = float(np.sum(model.masses(p)))
    total_mass = ref_mass if total_mass is None else float(total_mass)
    if not (total_mass > 0 and np.isfinite(total_mass)):
        raise ValueError(f"total_mass = {total_mass}: a positive mass [kg] is needed")
    return robot, model, p, prob, total_mass


def _theta_ref(model, p, total_mass) -> np.ndarray:
    """The reference parameters as theta, masses (and inertias, which scale with them) scaled to the
    total mass."""
    scale = total_mass / float(np.sum(model.masses(p)))
    return np.array([p[model.index(n)] * (scale if _kind(n) in ("m", "I") else 1.0) for n in fit_names(model)])


@dataclass(frozen=True)
class Prior:
    """A Gaussian prior on the fitted parameters for :func:`identify_lsq`: the robot's parameter set
    ``reference`` (robot.toml; ``table1`` is the paper's Table I; masses and inertias scaled to the fit's
    total mass), each parameter with a standard deviation of ``spread`` x its value (for a parameter
    near zero, x the size of its kind: 1 cm, 1e-3 kg m^2), or ``sigma`` (label -> sigma) where given.

    The penalty is the MAP one: sum(w r^2) / s^2 + sum(((theta - ref) / sigma)^2), s the residual's size,
    ``noise_mm`` (default: the RMSE of the same fit without the prior), each sample counted as one
    observation."""
    reference: str = "table1"
    spread: float = 0.10
    sigma: tuple = ()
    noise_mm: float | None = None

    def __post_init__(self):
        if not (self.spread > 0 and np.isfinite(self.spread)):
            raise ValueError(f"prior spread = {self.spread}: a positive relative standard deviation is needed (0.1 = 10 %)")
        for k, v in dict(self.sigma).items():
            if not (v > 0 and np.isfinite(v)):
                raise ValueError(f"prior sigma of {k} = {v}: a positive standard deviation is needed")
        if self.noise_mm is not None and not (self.noise_mm > 0 and np.isfinite(self.noise_mm)):
            raise ValueError(f"prior noise_mm = {self.noise_mm}: a positive residual size [mm] is needed")

    @classmethod
    def parse(cls, text: str | None) -> "Prior | None":
        """``none`` -> None; ``table1`` (10 %), ``table1:20%`` or ``table1:0.2`` -> a prior."""
        if text is None or str(text).strip().lower() in ("", "none"):
            return None
        ref, _, spread = str(text).strip().partition(":")
        if not spread:
            return cls(reference=ref)
        try:
            s = float(spread[:-1]) / 100 if spread.endswith("%") else float(spread)
        except ValueError:
            raise ValueError(f"prior {text!r}: the spread after ':' must be a number (0.1) or a percentage (10%)") from None
        return cls(reference=ref, spread=s)

    def describe(self) -> str:
        return f"{self.reference} +- {self.spread * 100:g} %" + (f" ({dict(self.sigma)})" if self.sigma else "")

    def mean_sigma(self, model, robot: Robot, total_mass: float) -> tuple[np.ndarray, np.ndarray]:
        """(theta of the reference set at ``total_mass``, sigma of each fitted parameter)."""
        sets = robot.parameter_sets(model)
        if self.reference not in sets:
            raise ValueError(f"prior reference {self.reference!r}: model {model.name}'s parameter sets (hoap3/robot.toml) "
                             f"are {', '.join(sets) or 'none'}")
        mean = _theta_ref(model, robot.model_params(model, self.reference), total_mass)
        labs = labels(model)
        unknown = sorted(set(dict(self.sigma)) - set(labs))
        if unknown:
            raise ValueError(f"prior sigma: {', '.join(unknown)} not among model {model.name}'s parameters ({', '.join(labs)})")
        sig = self.spread * _scales(fit_names(model), mean)
        for k, v in dict(self.sigma).items():
            sig[labs.index(k)] = float(v)
        return mean, sig


def _lsq_bounds(model, p, names, labs, held, theta0, bounds, total_mass):
    lbx = np.array([bounds.box(n, total_mass)[0] for n in names])
    ubx = np.array([bounds.box(n, total_mass)[1] for n in names])
    for j, lab in enumerate(labs):
        if lab in held:                 # held exactly at the reference (not scaled to the total mass)
            lbx[j] = ubx[j] = theta0[j] = p[model.index(names[j])]
    return lbx, ubx, np.clip(theta0, lbx, ubx)


def _per_run(prob: _Problem, theta, w) -> dict:
    """Each run's samples and ZMP RMSE [mm] (over its samples of weight > 0)."""
    r = np.asarray(prob.residual(np.asarray(theta, float))).ravel()
    out = {}
    for lab, s in zip(prob.labels, prob.slices):
        use = w[s] > 0
        out[lab] = {"samples": int(use.sum()),
                    "rmse_mm": float(np.sqrt(np.mean(r[s][use] ** 2)) * 1e3) if use.any() else None}
    return out


def identify_lsq(data, theta0=None, total_mass: float | None = None, zmp_mode: str = "eq1",
                 bounds: Bounds = Bounds(), robot: Robot | None = None, verbose: bool = False,
                 _problem: _Problem | None = None, model=None, p_ref=None, fit=None, prior: Prior | None = None,
                 run_weights: str = "sample", weights=None) -> IdentificationResult:
    """Least-squares fit by Ipopt: min mean squared ZMP residual subject to sum(m) = total_mass (the
    scale), the bounds of each kind of parameter, and |u| <= torque_max at every sample.

    ``data``: one :class:`IdentificationData` or a list (runs fitted jointly, each with its own window):
    the residual stacks the runs' windowed samples; ``run_weights`` ``sample`` (default: every sample
    counts once, so a longer run counts more: the residual's noise is per sample) or ``run`` (each run
    the same total weight); ``weights``: extra per-sample weights over the stacked samples (0 leaves a
    sample out: a cross-validation fold; counts: a bootstrap resample).  ``prior``: a :class:`Prior`
    (Gaussian penalty towards a robot parameter set), default none.

    ``model``: a :class:`derive.Model` or its name (default: the default model); the fitted parameters
    are its :func:`fit_names`.  ``p_ref``: the model's reference p (default: the robot's first
    parameter set for it, robot.toml): the start (``theta0`` overrides it), the total mass, and the
    value of the parameters the ZMP does not depend on and of those ``fit`` (names, labels or kinds,
    e.g. ``("l", "m", "c")``; default: all) leaves out: held, reported as not identified.  Its g and h
    are replaced by robot.toml's (h = 0 for the ``paper`` formula).  The result's ``p`` is the model's
    whole parameter vector with the fit (what the OCP, the controller and the simulations take);
    ``extra["runs"]`` each run's samples and RMSE."""
    t0 = time.perf_counter()
    robot, model, p, prob, total_mass = _setup(data, model, robot, zmp_mode, p_ref, total_mass, _problem)
    names, labs = fit_names(model), labels(model)
    held = _held(model, p, fit)
    theta0 = _theta_ref(model, p, total_mass) if theta0 is None else np.asarray(theta0, dtype=float)
    if theta0.shape != (len(names),):
        raise ValueError(f"theta0: {theta0.size} values, model {model.name} fits {len(names)} ({', '.join(labs)})")
    lbx, ubx, theta0 = _lsq_bounds(model, p, names, labs, held, theta0.copy(), bounds, total_mass)
    w = prob.weights(run_weights, weights)
    a, mean = np.zeros(len(names)), np.zeros(len(names))
    prior_info = None
    if prior is not None:
        mean, sig = prior.mean_sigma(model, robot, total_mass)
        noise = prior.noise_mm
        if noise is None:               # the residual's size: the same fit without the prior
            free = identify_lsq(data, theta0, total_mass, zmp_mode, bounds, robot, False, prob, model, p_ref, fit,
                                None, run_weights, weights)
            noise, theta0 = free.rmse * 1e3, np.clip(free.theta, lbx, ubx)
        a = noise / np.sqrt(w.sum()) / sig
        prior_info = {"reference": prior.reference, "spread": prior.spread, "noise_mm": float(noise),
                      "mean": dict(zip(labs, mean.tolist())), "sigma": dict(zip(labs, sig.tolist()))}
    il = [j for j, n in enumerate(names) if _kind(n) == "l"]
    im = [j for j, n in enumerate(names) if _kind(n) == "m"]
    active = np.repeat(w > 0, model.n)
    # Constraint generation: the torque limit (N K inequalities) triples Ipopt's time and is rarely
    # active; solve without it first and re-solve with it (warm) only if the solution violates it.
    iters, rounds = 0, []
    for with_torque in (False, True):
        umax_b = np.where(active, bounds.torque_max, np.inf) if with_torque else np.zeros(0)
        solver = prob.solver(il, im, with_torque, verbose)
        sol = solver(x0=theta0, lbx=lbx, ubx=ubx, lbg=np.concatenate([[0.0, total_mass], -umax_b]),
                     ubg=np.concatenate([[bounds.sum_length_max, total_mass], umax_b]),
                     p=ca.vertcat(np.concatenate([w, a, mean]), ca.vec(prob.data)))
        stats = solver.stats()
        iters += int(stats["iter_count"])
        rounds.append("with torque limits" if with_torque else "without torque limits")
        theta0 = np.asarray(sol["x"]).ravel()
        if prob.evaluate(theta0, w)[1] <= bounds.torque_max * (1 + 1e-9):
            break
    theta = np.asarray(sol["x"]).ravel()
    r, umax = prob.evaluate(theta, w)
    success = bool(stats["success"]) and umax <= bounds.torque_max * (1 + 1e-6)
    nid = {**on_bounds(theta, bounds, total_mass, umax, model=model, held=held), **held}
    extra = {"runs": _per_run(prob, theta, w), "run_weights": run_weights}
    if prior_info:
        extra["prior"] = prior_info
    return IdentificationResult("least_squares_ipopt", theta, r, umax, success, stats["return_status"],
                                _with_bounds(f"{stats['return_status']} ({', then '.join(rounds)})", nid),
                                iters + len(rounds), iters, time.perf_counter() - t0, zmp_mode, total_mass,
                                extra=extra, not_identified=nid, names=tuple(labs), p=prob.p_of(theta), model=model.name)


def identify_de(data, total_mass: float | None = None, zmp_mode: str = "eq1",
                bounds: Bounds = Bounds(), robot: Robot | None = None, seed: int = 1, maxiter: int = 300,
                popsize: int = 15, tol: float = 1e-8, progress=None, model=None, p_ref=None,
                fit=None, run_weights: str = "sample", weights=None) -> IdentificationResult:
    """Differential Evolution (scipy), the paper's method, under the same constraints as
    :func:`identify_lsq` (and on the same stacked runs, ``run_weights`` and ``weights``).  Decision
    variables: the fitted parameters but the last mass (m_N = total_mass - the others) and those the ZMP
    does not depend on (held); constraints by scipy's feasibility rules (no penalty weights to tune)."""
    from scipy.optimize import LinearConstraint, NonlinearConstraint, differential_evolution

    t0 = time.perf_counter()
    robot, model, p, prob, total_mass = _setup(data, model, robot, zmp_mode, p_ref, total_mass)
    names, labs = fit_names(model), labels(model)
    held = _held(model, p, fit)
    w = prob.weights(run_weights, weights)
    wdm = ca.DM(w)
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
            cache[key] = prob.evaluate(full(y), wdm)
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
    r, umax = prob.evaluate(theta, wdm)
    nid = {**on_bounds(theta, bounds, total_mass, umax, rtol=1e-3, model=model, held=held), **held}  # DE stops near, not on, a bound
    return IdentificationResult("differential_evolution", theta, r, umax, bool(res.success), str(res.success),
                                _with_bounds(str(res.message), nid), nfev[0], int(res.nit), time.perf_counter() - t0,
                                zmp_mode, total_mass, extra={"runs": _per_run(prob, theta, w), "run_weights": run_weights},
                                not_identified=nid, names=tuple(labs), p=prob.p_of(theta), model=model.name)


def rmse(data, theta, zmp_mode: str = "eq1", robot: Robot | None = None, model=None,
         p_ref=None) -> float:
    """ZMP RMSE [m] of parameters theta (:func:`fit_names` of ``model``) over the data's window (one
    run or a list: over all their windowed samples)."""
    _, _, _, prob, _ = _setup(data, model, robot, zmp_mode, p_ref, None)
    return prob.evaluate(np.asarray(theta, dtype=float))[0]


def _scales(names, theta) -> np.ndarray:
    """Typical size of each parameter for a relative sensitivity: its value, or for a parameter near
    zero (a COM offset d, an inertia) a size of its kind (1 cm, 1e-3 kg m^2)."""
    floor = {"l": 1e-2, "m": 1e-2, "c": 1e-2, "d": 1e-2, "I": 1e-3}
    return np.array([abs(v) if abs(v) > floor[_kind(n)] else floor[_kind(n)] for n, v in zip(names, theta)])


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


__all__ += ["Prior", "as_runs", "run_label"]



def __getattr__(name):
    """The identifiability analysis and the bootstrap live in hoap3/identifiability.py, re-exported here
    lazily: that module imports this one, so a process whose first import is hoap3.identifiability (a
    worker unpickling a bootstrap job) would otherwise meet a half-initialised module."""
    if name in ("bootstrap", "identifiability"):
        from . import identifiability as _module
        return getattr(_module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
