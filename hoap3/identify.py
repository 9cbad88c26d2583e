"""Identification of the pendulum's masses and lengths from the robot's measured ZMP (paper section II,
Table I): Differential Evolution (the paper's method) and a gradient-based least-squares fit (Ipopt),
with an identifiability analysis.

The model ZMP is eq. 1 evaluated on the recorded angles (velocities and accelerations by
:func:`hoap3.signals.smooth_derivatives`).  The ZMP does not change when all masses scale together,
so only mass ratios and lengths are identifiable from it: the scale is fixed by a total mass
(default: the sum of Table I's masses, so that torques stay comparable with the paper's).

theta = (l1, l2, l3, m1, m2, m3) [m, kg], the order of the author's code and of Table I.
"""
from __future__ import annotations

import inspect
import time
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from derive import ModelSpec, cached_functions
from .files import COUNTS_PER_DEG, FSR_COLUMNS, SAGITTAL, HoapFileError, read_sensors, read_sequence, read_zmp_file
from .fsr import combine_feet, foot_zmp, load_calibration
from .robot import Robot, load_robot
from .signals import seat_off_index, smooth_derivatives

__all__ = ["IdentificationData", "IdentificationResult", "load_identification_data", "zmp_function",
           "identify_lsq", "identify_de", "identifiability", "bootstrap", "rmse", "PARAM_NAMES", "plot_fit",
           "check_run", "on_bounds"]

PARAM_NAMES = ("l1", "l2", "l3", "m1", "m2", "m3")
_SPEC = ModelSpec(name="fatip3", n_links=3)

# Data checks before a fit (the recorded run spans: FSR channels constant for at most 47 lines in a row,
# i.e. 3 % of the run; the sagittal joints move 1182..10681 counts; the hip rises by 0.093 m; the ZMP
# files agree with the raw sensors to 1e-3 mm).
_FROZEN_SHARE = 0.5        # an FSR channel constant over this share of the run is frozen
_MIN_JOINT_MOTION_DEG = 2.0  # the largest sagittal joint excursion of a stand-up is tens of degrees
_MIN_HIP_RISE = 0.02       # [m] with Table I's lengths; a stand-up raises the hip
_ZMP_FILE_TOL_MM = 1.0     # the ZMP files are computed from the raw sensors by the author's code


@dataclass
class IdentificationData:
    """Samples used for a fit: angles and derivatives (K, 3), measured ZMP (K,) [m] about the ankle."""
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    zmp: np.ndarray
    window: np.ndarray          # boolean (K,): samples the fit uses
    seat_off_t: float
    description: dict = field(default_factory=dict)

    def windowed(self):
        w = self.window & np.isfinite(self.zmp)
        return self.q[w], self.qd[w], self.qdd[w], self.zmp[w]


def load_identification_data(data_dir, robot: Robot | None = None, angles: str = "commanded",
                             combine: str = "force_weighted", window: str | tuple = "after_seat_off",
                             diff_window_s: float = 0.1, diff_order: int = 3) -> IdentificationData:
    """Read the shared HOAP-3 run (``data_dir`` = ``.../shared/data/hoap3``) for identification.

    angles : ``commanded`` (the sequence file the author used) or ``encoders`` (measured).
    combine : two feet ``force_weighted`` (physically right) or ``mean`` (the original code).
    window : ``after_seat_off`` (default: the chair no longer carries weight, see
        :func:`hoap3.signals.seat_off_index`), ``all``, or (t_start, t_end) in seconds.
    """
    from .files import counts_to_q, read_encoders
    robot = robot or load_robot()
    if angles not in ("commanded", "encoders"):
        raise ValueError(f"angles = {angles!r}: use 'commanded' or 'encoders'")
    d = Path(data_dir)
    seq = read_sequence(d / "identification" / "levantate_sinRs.csv")
    t = seq.t
    joints, joints_path = seq.joints, seq.path
    if angles == "encoders":
        joints_path = str(d / "standup_levantate" / "readsequence.csv")
        joints = read_encoders(joints_path)
        _same_length(joints_path, len(joints), seq.path, len(t))
    q = counts_to_q(joints[:, SAGITTAL["r_hip_pitch"]], joints[:, SAGITTAL["r_knee"]], joints[:, SAGITTAL["r_ankle_pitch"]])
    sensors = read_sensors(d / "standup_levantate" / "readsensors.csv")
    _same_length(sensors.path, len(sensors.fsr_left), seq.path, len(t))
    left, right = foot_zmp(sensors.fsr_left, load_calibration("left")), foot_zmp(sensors.fsr_right, load_calibration("right"))
    check_run(seq, joints, joints_path, q, sensors, robot)
    for foot, z in (("left", left), ("right", right)):
        _check_zmp_file(d / "identification" / f"ZMP_{foot}_leg", z, sensors.path)
    feet = combine_feet(left, right, mode=combine)
    qs, qd, qdd = smooth_derivatives(t, q, diff_window_s, diff_order)
    try:
        k0 = seat_off_index(t, feet.y, robot.support)
    except ValueError as exc:
        raise HoapFileError(f"{sensors.path}: {exc} (the foot sensors never carry the robot on its soles)") from None
    if window == "after_seat_off":
        mask = t >= t[k0]
    elif window == "all":
        mask = np.ones_like(t, dtype=bool)
    else:
        t0, t1 = window
        mask = (t >= t0) & (t <= t1)
        if mask.sum() < 20:
            raise ValueError(f"window {window} s holds {mask.sum()} samples; the run spans 0..{t[-1]:.2f} s")
    desc = {"angles": angles, "combine": combine, "window": window if isinstance(window, str) else list(window),
            "differentiation": f"Savitzky-Golay, {diff_window_s} s window, order {diff_order}",
            "samples": int(mask.sum()), "seat_off_s": float(t[k0])}
    return IdentificationData(t, q, qd, qdd, feet.y, mask, float(t[k0]), desc)


def _same_length(path, n, ref_path, n_ref) -> None:
    if n != n_ref:
        raise HoapFileError(f"{path} has {n} lines, {ref_path} has {n_ref}: one line per sequence line is needed")


def check_run(seq, joints, joints_path, q, sensors, robot: Robot) -> None:
    """Refuse a recording that would give a garbage fit: a frozen FSR channel, joint values far too small
    for encoder counts (degrees written as counts), a non-uniform period, or a run that is not a stand-up
    (the hip must rise: a time-reversed sequence lowers it).  Messages name file, line and channel."""
    period = np.asarray(seq.period)
    step = np.flatnonzero(period != period[0])
    if step.size:
        raise HoapFileError(f"{seq.path}:{step[0] + 1}: period {period[step[0]] * 1e3:g} ms after "
                            f"{period[0] * 1e3:g} ms: identification needs one period for the whole run")
    k = len(period)
    for foot, cols in FSR_COLUMNS.items():
        raw = sensors.fsr_right if foot == "right" else sensors.fsr_left
        for ch in range(4):
            x = raw[:, ch]
            change = np.flatnonzero(np.diff(x) != 0)
            edges = np.concatenate([[0], change + 1, [k]])
            j = int(np.argmax(np.diff(edges)))
            a, b = int(edges[j]), int(edges[j + 1])
            if b - a >= _FROZEN_SHARE * k:
                raise HoapFileError(f"{sensors.path}:{a + 1}..{b}: column {cols[ch] + 1} ({foot} FSR CH{ch}) stays at "
                                    f"{x[a]} for {b - a} of {k} lines: a frozen or disconnected sensor")
    sag = joints[:, [SAGITTAL["r_hip_pitch"], SAGITTAL["r_knee"], SAGITTAL["r_ankle_pitch"]]]
    motion = int(np.ptp(sag, axis=0).max())
    if not (motion >= _MIN_JOINT_MOTION_DEG * COUNTS_PER_DEG):
        raise HoapFileError(f"{joints_path}: the right leg's hip pitch, knee and ankle pitch (columns "
                            f"{', '.join(str(c + 1) for c in _columns(joints_path, seq))}) move by at most {motion} "
                            f"counts ({motion / COUNTS_PER_DEG:.2f} deg) over the run: values in degrees, not "
                            f"counts ({COUNTS_PER_DEG:g} per degree)?")
    l1, l2 = robot.length[0], robot.length[1]
    hip = l1 * np.cos(q[:, 0]) + l2 * np.cos(q[:, 1])
    n = max(1, k // 20)
    z0, z1 = float(np.median(hip[:n])), float(np.median(hip[-n:]))
    if not (z1 - z0 >= _MIN_HIP_RISE):
        raise HoapFileError(f"{joints_path}: the hip goes from {z0 * 1e3:.0f} mm to {z1 * 1e3:.0f} mm above the ankle "
                            f"over the run; a stand-up raises it by at least {_MIN_HIP_RISE * 1e3:.0f} mm "
                            "(time-reversed or not a stand-up?)")


def _columns(joints_path, seq):
    """1-based file columns of the right leg's sagittal joints (sequence files have 2 leading fields)."""
    off = 2 if str(joints_path) == str(seq.path) else 0
    return [SAGITTAL[n] + off for n in ("r_hip_pitch", "r_knee", "r_ankle_pitch")]


def _check_zmp_file(path: Path, z, sensors_path) -> None:
    """When the run's per-foot ZMP file is there (computed by the author's code from the same raw
    sensors), it must agree with the calibration's ZMP; a disagreement means one of the two is corrupt."""
    if not path.exists():
        return
    ref = read_zmp_file(path)
    _same_length(path, len(ref), sensors_path, len(z.y))
    mine = np.column_stack([z.x * 1e3, z.y * 1e3, z.force])
    with np.errstate(invalid="ignore"):
        diff = np.abs(ref - mine)
    bad = np.argwhere(z.valid[:, None] & ~(diff <= _ZMP_FILE_TOL_MM))
    if bad.size:
        k, c = bad[0]
        raise HoapFileError(f"{path}:{k + 1}: column {c + 1} ({('x_mm', 'y_mm', 'force')[c]}) = {ref[k, c]:g}, the raw "
                            f"sensors of {sensors_path}:{k + 1} give {mine[k, c]:.4g}: the ZMP file and the sensor log "
                            "disagree")


def zmp_function(mode: str = "eq1", h: float = 0.040, g: float = 9.80665) -> ca.Function:
    """ZMP [m] of the point-mass pendulum as a CasADi Function (q, qd, qdd, theta) -> x_zmp.

    mode ``eq1``: eq. 1 with the sole ``h`` below the ankle (the default).
    mode ``paper``: the author's MATLAB formula (``calculate_zmp_TP.m``), kept to show where Table I
    comes from: g = -9.80665 inside (z'' + g), only link 1 in the sum of m x'' z, sum(m_i l_i^2 q_i'')
    subtracted in place of the inertia term, and no sole height.
    """
    q, qd, qdd = (ca.SX.sym(s, 3) for s in ("q", "qd", "qdd"))
    th = ca.SX.sym("theta", 6)
    l_, m = th[0:3], th[3:6]
    if mode == "eq1":
        fz = cached_functions(_SPEC)["zmp"]
        p = ca.vertcat(g, h, m, l_)
        out = fz(q, qd, qdd, p)[0]
    elif mode == "paper":
        gg = -g
        s, c = ca.sin(q), ca.cos(q)
        x = ca.cumsum(l_ * s)
        z = ca.cumsum(l_ * c)
        xdd = ca.cumsum(l_ * (c * qdd - s * qd**2))
        zdd = ca.cumsum(-l_ * (s * qdd + c * qd**2))
        num = ca.sum1(m * x * (zdd + gg)) - m[0] * xdd[0] * z[0] - ca.sum1(m * l_**2 * qdd)
        out = num / ca.sum1(m * (zdd + gg))
    else:
        raise ValueError(f"mode = {mode!r}: use 'eq1' or 'paper'")
    return ca.Function(f"zmp_{mode}", [q, qd, qdd, th], [out], ["q", "qd", "qdd", "theta"], ["x_zmp"])




def _torque_function(g: float) -> ca.Function:
    q, qd, qdd = (ca.SX.sym(s, 3) for s in ("q", "qd", "qdd"))
    th = ca.SX.sym("theta", 6)
    u = cached_functions(_SPEC)["id"](q, qd, qdd, ca.vertcat(g, 0.0, th[3:6], th[0:3]))[1]
    return ca.Function("u_of_theta", [q, qd, qdd, th], [u])


@dataclass
class IdentificationResult:
    """Same fields for every method (scipy ``OptimizeResult`` style)."""
    method: str
    theta: np.ndarray           # (l1, l2, l3, m1, m2, m3)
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
    #: parameters (or sums, or the torque limit) that sit on a bound: the data did not determine them;
    #: name -> the bound, e.g. {"m1": "mass_min = 0.5 kg"}
    not_identified: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"method": self.method, **{k: float(v) for k, v in zip(PARAM_NAMES, self.theta)},
                "rmse_mm": self.rmse * 1e3, "max_abs_u_Nm": self.max_abs_u, "success": self.success,
                "status": self.status, "message": self.message, "nfev": self.nfev, "nit": self.nit,
                "wall_time_s": self.wall_time, "zmp_mode": self.zmp_mode, "total_mass_kg": self.total_mass,
                "not_identified": dict(self.not_identified)}

    def summary(self) -> str:
        """One line: the parameters, the RMSE, and which parameters sit on a bound (not identified)."""
        nid = self.not_identified
        vals = ", ".join(f"{k} = {v:.4f} {'m' if k[0] == 'l' else 'kg'}"
                         + (f" (NOT IDENTIFIED: on {nid[k]})" if k in nid else "") for k, v in zip(PARAM_NAMES, self.theta))
        tail = "".join(f"; {k} on {b} (not identified)" for k, b in nid.items() if k not in PARAM_NAMES)
        return f"{self.method}: {vals}; ZMP RMSE {self.rmse * 1e3:.2f} mm{tail}"


def on_bounds(theta, bounds: "Bounds", total_mass: float, max_abs_u: float, rtol: float = 1e-6) -> dict:
    """Which parameters of a fit sit on a bound of the search (within ``rtol`` of the bound's size):
    the optimum is then the bound, not something the data determined."""
    th = np.asarray(theta, dtype=float)
    out = {}
    lo, hi = bounds.length
    for i, name in enumerate(PARAM_NAMES[:3]):
        if abs(th[i] - lo) <= rtol * lo:
            out[name] = f"length lower bound {lo:g} m"
        elif abs(th[i] - hi) <= rtol * hi:
            out[name] = f"length upper bound {hi:g} m"
    if abs(th[:3].sum() - bounds.sum_length_max) <= rtol * bounds.sum_length_max:
        out["l1+l2+l3"] = f"sum_length_max = {bounds.sum_length_max:g} m"
    for i, name in enumerate(PARAM_NAMES[3:], start=3):
        if abs(th[i] - bounds.mass_min) <= rtol * max(bounds.mass_min, 1.0):
            out[name] = f"mass_min = {bounds.mass_min:g} kg"
    if abs(max_abs_u - bounds.torque_max) <= rtol * bounds.torque_max:
        out["max |u|"] = f"torque_max = {bounds.torque_max:g} N m"
    return out


def _with_bounds(message: str, nid: dict) -> str:
    return message + "".join(f"; {k} not identified (on {b})" for k, b in nid.items())


class _Problem:
    """The windowed data bound into vectorised CasADi functions of theta."""

    def __init__(self, data: IdentificationData, zmp_mode: str, h: float, g: float):
        q, qd, qdd, z = data.windowed()
        self.z = z
        self.k = z.size
        th = ca.MX.sym("theta", 6)
        zf = zmp_function(zmp_mode, h, g).map(self.k, "serial")
        uf = _torque_function(g).map(self.k, "serial")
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


@dataclass(frozen=True)
class Bounds:
    """The author's constraints (domain.md) and this tool's search box."""
    length: tuple = (0.05, 0.40)      # each l_i [m]
    sum_length_max: float = 0.70      # l1 + l2 + l3 <= [m]
    mass_min: float = 0.5             # each m_i >= [kg]
    torque_max: float = 9.0           # |u_i| <= [N m] at every sample (the author's 2 x 4.5)


def _default_mass(robot: Robot) -> float:
    return float(np.sum(robot.mass))


def identify_lsq(data: IdentificationData, theta0=None, total_mass: float | None = None, zmp_mode: str = "eq1",
                 bounds: Bounds = Bounds(), robot: Robot | None = None, verbose: bool = False,
                 _problem: _Problem | None = None) -> IdentificationResult:
    """Least-squares fit by Ipopt: min mean squared ZMP residual subject to sum(m) = total_mass (the
    scale), the author's bounds, and |u| <= torque_max at every sample."""
    robot = robot or load_robot()
    total_mass = _default_mass(robot) if total_mass is None else float(total_mass)
    h = robot.ankle_height if zmp_mode == "eq1" else 0.0
    t0 = time.perf_counter()
    prob = _problem or _Problem(data, zmp_mode, h, robot.g)
    th = prob.theta
    theta0 = np.concatenate([robot.length, robot.mass / robot.mass.sum() * total_mass]) if theta0 is None else \
        np.asarray(theta0, dtype=float)
    lbx = [bounds.length[0]] * 3 + [bounds.mass_min] * 3
    ubx = [bounds.length[1]] * 3 + [total_mass] * 3
    f = 1e6 * ca.sumsqr(prob.residual_expr) / prob.k        # mm^2
    opts = {"ipopt.print_level": 5 if verbose else 0, "print_time": False, "ipopt.tol": 1e-10,
            "ipopt.max_iter": 200, "ipopt.sb": "yes", "ipopt.bound_relax_factor": 0.0,
            "ipopt.constr_viol_tol": 1e-10}
    # Constraint generation: the torque limit (3 K inequalities) triples Ipopt's time and is rarely
    # active; solve without it first and re-solve with it (warm) only if the solution violates it.
    iters, rounds = 0, []
    for with_torque in (False, True):
        g = ca.vertcat(ca.sum1(th[0:3]), ca.sum1(th[3:6]), *([prob.u_expr] if with_torque else []))
        nu = prob.k * 3 if with_torque else 0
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
    nid = on_bounds(theta, bounds, total_mass, umax)
    return IdentificationResult("least_squares_ipopt", theta, r, umax, success, stats["return_status"],
                                _with_bounds(f"{stats['return_status']} ({', then '.join(rounds)})", nid),
                                iters + len(rounds), iters, time.perf_counter() - t0, zmp_mode, total_mass,
                                not_identified=nid)


def identify_de(data: IdentificationData, total_mass: float | None = None, zmp_mode: str = "eq1",
                bounds: Bounds = Bounds(), robot: Robot | None = None, seed: int = 1, maxiter: int = 300,
                popsize: int = 15, tol: float = 1e-8, progress=None) -> IdentificationResult:
    """Differential Evolution (scipy), the paper's method, under the same constraints as
    :func:`identify_lsq`.  Decision variables (l1, l2, l3, m1, m2) with m3 = total_mass - m1 - m2;
    constraints by scipy's feasibility rules (no penalty weights to tune)."""
    from scipy.optimize import LinearConstraint, NonlinearConstraint, differential_evolution

    robot = robot or load_robot()
    total_mass = _default_mass(robot) if total_mass is None else float(total_mass)
    h = robot.ankle_height if zmp_mode == "eq1" else 0.0
    t0 = time.perf_counter()
    prob = _Problem(data, zmp_mode, h, robot.g)
    cache: dict = {}

    def full(y):
        return np.array([y[0], y[1], y[2], y[3], y[4], total_mass - y[3] - y[4]])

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

    cons = [LinearConstraint(np.array([[1, 1, 1, 0, 0]]), -np.inf, bounds.sum_length_max),
            LinearConstraint(np.array([[0, 0, 0, 1, 1]]), -np.inf, total_mass - bounds.mass_min),
            NonlinearConstraint(lambda y: ev(y)[1], -np.inf, bounds.torque_max)]
    box = [bounds.length] * 3 + [(bounds.mass_min, total_mass - 2 * bounds.mass_min)] * 2
    kw = {"rng": seed} if "rng" in inspect.signature(differential_evolution).parameters else {"seed": seed}

    def cb(intermediate_result):
        if progress:
            progress(intermediate_result)

    res = differential_evolution(fitness, box, constraints=cons, maxiter=maxiter, popsize=popsize, tol=tol,
                                 mutation=(0.5, 1.0), recombination=0.8, polish=False, init="sobol",
                                 callback=cb, **kw)
    theta = full(res.x)
    r, umax = prob.evaluate(theta)
    nid = on_bounds(theta, bounds, total_mass, umax, rtol=1e-3)      # DE stops near, not on, a bound
    return IdentificationResult("differential_evolution", theta, r, umax, bool(res.success), str(res.success),
                                _with_bounds(str(res.message), nid), nfev[0], int(res.nit), time.perf_counter() - t0,
                                zmp_mode, total_mass, not_identified=nid)


def rmse(data: IdentificationData, theta, zmp_mode: str = "eq1", robot: Robot | None = None) -> float:
    """ZMP RMSE [m] of parameters theta over the data's window."""
    robot = robot or load_robot()
    h = robot.ankle_height if zmp_mode == "eq1" else 0.0
    return _Problem(data, zmp_mode, h, robot.g).evaluate(np.asarray(theta, dtype=float))[0]


def identifiability(data: IdentificationData, theta, zmp_mode: str = "eq1", robot: Robot | None = None,
                    profile_steps: int = 21) -> dict:
    """What the ZMP determines about theta.

    * singular values of the residual Jacobian dr/dtheta (K x 6, parameters scaled by their values so
      the numbers compare): the smallest is ~0 and its direction is the mass scaling;
    * the same with the scale fixed (directions tangent to sum(m) = const);
    * a profile of the RMSE along the weakest remaining direction: the parameter change that costs
      only 1 % more RMSE.
    """
    robot = robot or load_robot()
    h = robot.ankle_height if zmp_mode == "eq1" else 0.0
    prob = _Problem(data, zmp_mode, h, robot.g)
    theta = np.asarray(theta, dtype=float)
    J = np.asarray(prob.jac(theta)) * theta          # relative sensitivity: d r / d log theta
    _, s, vt = np.linalg.svd(J, full_matrices=False)
    scale_dir = np.r_[0, 0, 0, theta[3:]] / theta      # d log theta of scaling all masses: (0,0,0,1,1,1)
    scale_dir /= np.linalg.norm(scale_dir)
    cos_scale = float(abs(vt[-1] @ scale_dir))
    # tangent space of sum(m) = const, in log coordinates: w . dlog = 0 with w = (0,0,0,m1,m2,m3)
    w = np.r_[0, 0, 0, theta[3:]]
    basis = np.linalg.svd(w[None, :])[2][1:].T        # (6, 5) orthonormal, orthogonal to w
    _, s_red, vt_red = np.linalg.svd(J @ basis, full_matrices=False)
    weak = basis @ vt_red[-1]                          # weakest direction, d log theta
    r0 = prob.evaluate(theta)[0]
    steps = np.linspace(-0.5, 0.5, profile_steps)
    prof = [prob.evaluate(theta * np.exp(a * weak))[0] for a in steps]
    ok = [a for a, r in zip(steps, prof) if r <= 1.01 * r0]
    return {"singular_values": s.tolist(), "scale_direction_cosine": cos_scale,
            "singular_values_scale_fixed": s_red.tolist(), "condition_scale_fixed": float(s_red[0] / s_red[-1]),
            "weakest_direction": dict(zip(PARAM_NAMES, weak.tolist())),
            "profile_step": steps.tolist(), "profile_rmse": prof,
            "weak_range_1pct": [float(min(ok)), float(max(ok))] if ok else [0.0, 0.0]}


def bootstrap(data: IdentificationData, theta0, n: int = 20, block_s: float = 0.2, seed: int = 0,
              zmp_mode: str = "eq1", robot: Robot | None = None, total_mass: float | None = None) -> dict:
    """Moving-block bootstrap over the window: refit by least squares on ``n`` resampled sets of
    contiguous blocks of ``block_s`` seconds; returns the mean, std and 5-95 % range of each parameter."""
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
        res = identify_lsq(sub, theta0=theta0, zmp_mode=zmp_mode, robot=robot, total_mass=total_mass)
        if res.success:
            fits.append(res.theta)
    fits = np.array(fits)
    if fits.size == 0:
        return {"n": 0}
    return {"n": int(len(fits)), "block_s": block_s,
            "mean": dict(zip(PARAM_NAMES, fits.mean(0).tolist())),
            "std": dict(zip(PARAM_NAMES, fits.std(0, ddof=1).tolist())),
            "p05": dict(zip(PARAM_NAMES, np.percentile(fits, 5, axis=0).tolist())),
            "p95": dict(zip(PARAM_NAMES, np.percentile(fits, 95, axis=0).tolist()))}


def predict(data: IdentificationData, theta, zmp_mode="eq1", robot: Robot | None = None) -> np.ndarray:
    """Model ZMP [m] over the whole run (not only the window)."""
    robot = robot or load_robot()
    h = robot.ankle_height if zmp_mode == "eq1" else 0.0
    f = zmp_function(zmp_mode, h, robot.g).map(data.t.size)
    th = np.tile(np.asarray(theta, dtype=float)[:, None], (1, data.t.size))
    return np.asarray(f(data.q.T, data.qd.T, data.qdd.T, th)).ravel()


def plot_fit(data: IdentificationData, fits: dict, path, robot: Robot | None = None, zmp_mode="eq1"):
    """Paper Fig. 2: measured vs model ZMP with the sole's limits; ``fits`` maps a label to theta."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    robot = robot or load_robot()
    fig, ax = plt.subplots(figsize=(8, 4.2))
    ax.plot(data.t, data.zmp * 1e3, color="0.35", lw=1.2, label=f"measured (FSR, {data.description['combine']})")
    for (label, theta), style in zip(fits.items(), ["-", "--", ":", "-."]):
        z = predict(data, theta, zmp_mode, robot)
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
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
