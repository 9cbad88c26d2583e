"""The paper's own method as a baseline (section IV-A): a cubic spline through the seated posture, one
via point and the standing posture (eqs. 13-15), tracked at 1 kHz by a PD controller on the
pendulum's forward dynamics (compiled C: ``ocp/c/rollout.c`` with the problem's model's generated code), the
via point and its time found by Differential Evolution (scipy) minimising the same KL as the OCP
under the same constraints (eq. 19).

Choices (documented in docs/method.md):
* the spline is in relative joint angles, clamped (zero velocity) at both ends: start and end at rest;
* the controller adds the reference's inverse-dynamics torque as feed-forward to the PD (``feedforward``
  on by default; off gives the paper's plain PD, which needs far higher gains to hold the seated
  posture against gravity);
* constraints by scipy's feasibility rules (Lampinen 2002: a feasible point beats an infeasible one,
  two infeasible ones compare by violation), so there are no penalty weights to tune;
* the same constraints as the OCP, evaluated at every 1 ms step, plus: the final posture within
  ``final_tolerance_deg`` of the standing one (tracking error).

Speed (``BaselineConfig.evaluation``, docs/method.md "The baseline's speed"): by default the spline is
evaluated in C inside the rollout, a whole population is rolled out in one C call
(``standup_rollout_spline_batch``) that also keeps the extremes the constraints need, and the reward and
KL are computed only for the rollouts scipy counts feasible (it never asks for the objective of
another).  ``evaluation="python"`` keeps the original per-point path (scipy's CubicSpline, the sampled
arrays) as the reference the fast paths are tested against.
"""
from __future__ import annotations

import inspect
import numbers
import time
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from .evaluate import CONTACT_MARGIN, evaluate_trajectory
from .kl import DEFAULT_VARIANT, VARIANTS, kl_divergence, trapezoid_weights
from .problem import StandupProblem, relative_angles
from .result import StandupResult
from .reward import total_reward
from .rollout import SplineBatch, rollout_stats, run_rollout, run_spline_batch, stats_layout

__all__ = ["BaselineConfig", "Baseline", "solve_baseline"]


#: PD gains (kp [N m / rad], kd [N m s / rad]) by joint name, tuned for HOAP-3's size; a joint of
#: another name (above the hip, e.g. a lumbar joint) gets the hip's
DEFAULT_GAINS = {"ankle": (60.0, 2.0), "knee": (60.0, 2.0), "hip": (40.0, 1.5)}
#: [s] the longest rollout time step :class:`BaselineConfig` takes (the PD loop of a stiff servo needs
#: milliseconds; a movement needs :data:`MIN_STEPS` steps at least)
MAX_DT = 0.1
MIN_STEPS = 10
#: how a fitness is computed (:attr:`BaselineConfig.evaluation`)
EVALUATIONS = ("batch", "c", "python")


@dataclass(frozen=True)
class BaselineConfig:
    """``kp``, ``kd``: one gain per model joint; None: :data:`DEFAULT_GAINS` by joint name (scale them
    for a body of another size)."""
    dt: float = 0.001
    kp: tuple | None = None             # N m / rad, per joint
    kd: tuple | None = None             # N m s / rad
    feedforward: bool = True
    via_time_bounds: tuple = (0.15, 0.85)   # fraction of the movement
    final_tolerance_deg: float = 1.0
    kl_variant: str = DEFAULT_VARIANT
    popsize: int = 15
    maxiter: int = 200
    tol: float = 0.01                   # scipy's convergence criterion (relative spread of the population)
    seed: int = 1
    workers: int = 1                    # scipy's workers (processes); > 1 updates "deferred"
    #: "batch": the spline and rollout in C, the whole population of a generation in one C call
    #: (scipy ``vectorized``; needs ``updating = "deferred"``, and with ``workers`` > 1 each process
    #: evaluates its points one at a time in C); "c": one C call per point; "python": scipy's CubicSpline
    #: and the C rollout per point (the original path, kept as the reference)
    evaluation: str = "batch"
    #: scipy's population update: "immediate" (scipy's default: a better trial replaces its parent at
    #: once) or "deferred" (once per generation); None: "deferred" when ``evaluation`` is "batch" or
    #: ``workers`` > 1, else "immediate"
    updating: str | None = None
    #: threads sharing a batch's rollouts (C, in one process; the numbers do not depend on it)
    threads: int = 1

    def __post_init__(self):
        real = lambda v: isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))      # noqa: E731
        integer = lambda v: isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))  # noqa: E731
        if not (real(self.dt) and 0 < self.dt <= MAX_DT):        # NaN fails
            raise ValueError(f"baseline dt = {self.dt!r} s: need the rollout's time step, a number in (0, {MAX_DT:g}] s "
                             f"(the paper's controller runs at 1 kHz: 0.001)")
        if not (integer(self.popsize) and self.popsize >= 1):
            raise ValueError(f"baseline popsize = {self.popsize!r}: need an integer >= 1 (scipy's population is popsize "
                             f"x the number of parameters, at least 5)")
        if not (integer(self.maxiter) and self.maxiter >= 1):
            raise ValueError(f"baseline maxiter = {self.maxiter!r}: need an integer >= 1 (DE generations)")
        if not (real(self.tol) and 0 <= self.tol < np.inf):
            raise ValueError(f"baseline tol = {self.tol!r}: need a finite number >= 0 (scipy's convergence criterion)")
        try:
            lo, hi = (float(v) if real(v) else np.nan for v in self.via_time_bounds)
        except (TypeError, ValueError):
            lo = hi = np.nan
        if not 0 < lo < hi < 1:
            raise ValueError(f"baseline via_time_bounds = {self.via_time_bounds!r}: need (lower, upper) fractions of the "
                             f"movement with 0 < lower < upper < 1")
        if not (real(self.final_tolerance_deg) and 0 <= self.final_tolerance_deg < np.inf):
            raise ValueError(f"baseline final_tolerance_deg = {self.final_tolerance_deg!r}: need a finite number >= 0 [deg]")
        if self.kl_variant not in VARIANTS:
            raise ValueError(f"baseline kl_variant = {self.kl_variant!r}: choose one of {', '.join(VARIANTS)}")
        if not isinstance(self.feedforward, (bool, np.bool_)):
            raise ValueError(f"baseline feedforward = {self.feedforward!r}: need True or False")
        if not (integer(self.seed) and self.seed >= 0):
            raise ValueError(f"baseline seed = {self.seed!r}: need an integer >= 0")
        if not (integer(self.workers) and (self.workers >= 1 or self.workers == -1)):
            raise ValueError(f"baseline workers = {self.workers!r}: need an integer >= 1 (processes), or -1 (one per "
                             f"CPU core, scipy's convention)")
        if not (isinstance(self.threads, int) and self.threads >= 1):
            raise ValueError(f"baseline threads = {self.threads!r}: need an integer >= 1")
        if self.evaluation not in EVALUATIONS:
            raise ValueError(f"baseline evaluation = {self.evaluation!r}: choose one of {', '.join(EVALUATIONS)}")
        if self.updating not in (None, "immediate", "deferred"):
            raise ValueError(f"baseline updating = {self.updating!r}: choose 'immediate' or 'deferred'")
        if self.updating == "immediate" and (self.evaluation == "batch" or self.workers != 1):
            raise ValueError(f"baseline updating = 'immediate' needs evaluation 'c' or 'python' and workers = 1 "
                             f"(got evaluation {self.evaluation!r}, workers {self.workers}): a population evaluated "
                             "at once is updated once per generation")

    @property
    def scipy_updating(self) -> str:
        """The ``updating`` passed to scipy."""
        if self.updating is not None:
            return self.updating
        return "deferred" if self.evaluation == "batch" or self.workers != 1 else "immediate"

    @property
    def vectorized(self) -> bool:
        """scipy's ``vectorized``: the population in one call (batch evaluation, one process)."""
        return self.evaluation == "batch" and self.workers == 1 and self.scipy_updating == "deferred"

    def gains(self, model) -> tuple[np.ndarray, np.ndarray]:
        """(kp, kd) (N,) for ``model``'s joints; ValueError when a given list has the wrong length."""
        out = []
        for which, given in ((0, self.kp), (1, self.kd)):
            if given is None:
                out.append(np.array([DEFAULT_GAINS.get(j, DEFAULT_GAINS["hip"])[which] for j in model.joint_names]))
                continue
            arr = np.asarray(given, dtype=float).reshape(-1)
            if arr.size != model.n or not np.all(np.isfinite(arr)):
                raise ValueError(f"baseline {'kd' if which else 'kp'} = {given}: need {model.n} finite gains, one per "
                                 f"joint of model {model.name} ({', '.join(model.joint_names)})")
            out.append(arr)
        return out[0], out[1]


class Baseline:
    """A problem bound to the compiled rollout; ``evaluate(x)`` is one DE fitness evaluation."""

    def __init__(self, problem: StandupProblem, config: BaselineConfig = BaselineConfig()):
        self.problem, self.config = problem, config
        T = problem.duration
        self.n = int(round(T / config.dt)) + 1
        if self.n < MIN_STEPS + 1:
            raise ValueError(f"baseline dt = {config.dt} s: the movement ({problem.name}, duration {T} s) would have "
                             f"{self.n - 1} time steps; need at least {MIN_STEPS} (a smaller dt)")
        self.t = np.linspace(0.0, T, self.n)
        self.s = self.t / T
        self.p = problem.target_at(self.s)
        self.w = trapezoid_weights(self.s)
        self.th0, self.th1 = relative_angles(problem.q_start), relative_angles(problem.q_end)
        self.after = self.s >= problem.seat_off
        self.k_after = int(np.argmax(self.after))      # s increases: "after seat-off" is k >= k_after
        self.kp, self.kd = config.gains(problem.model)
        self.weight = problem.total_mass * problem.gravity
        self.nfev = 0
        self._cache: dict = {}

    def bounds(self):
        lim = self.problem.theta_limits
        return [tuple(lim[j]) for j in range(lim.shape[0])] + [tuple(self.config.via_time_bounds)]

    def reference(self, x):
        """theta_ref, theta_ref', theta_ref'' (K, N) of the clamped cubic spline through the via point."""
        n = self.problem.model.n
        s_via = float(x[n])
        spline = CubicSpline([0.0, s_via * self.problem.duration, self.problem.duration],
                             np.vstack([self.th0, x[:n], self.th1]), bc_type="clamped")
        return spline(self.t), spline(self.t, 1), spline(self.t, 2)

    def rollout(self, x):
        th, thd, thdd = self.reference(x)
        return run_rollout(self.problem.params, self.kp, self.kd, self.problem.q_start, np.zeros(self.problem.model.n),
                           th, thd, thdd, self.config.dt, self.config.feedforward, model=self.problem.model)

    def rollout_batch(self, X) -> SplineBatch:
        """The rollouts of the via points X (M, N + 1) in one C call (spline in C too): torques, ZMP and
        the constraints' statistics of each (:func:`ocp.rollout.run_spline_batch`)."""
        pr = self.problem
        return run_spline_batch(X, self.t, pr.duration, self.th0, self.th1, pr.params, self.kp, self.kd, pr.q_start,
                                np.zeros(pr.model.n), self.config.dt, self.config.feedforward, self.k_after,
                                model=pr.model, threads=self.config.threads)

    def score(self, status, stats, u, zmp, kl_for: str = "all"):
        """(KL (M,), constraint violations (M, 5)) of M rollouts: status (M,), their statistics (M, 5 N + 5)
        (:func:`ocp.rollout.rollout_stats`), torques u (M, K, N) and ZMP (M, K); a failed rollout (status
        != 0) scores 1e3 everywhere.  ``kl_for`` "feasible": the KL only of the rollouts scipy counts
        feasible (the sum of the positive violations is not > 0; scipy never asks for the objective of
        another), NaN for the rest."""
        pr = self.problem
        m = status.shape[0]
        kl, viol = np.full(m, 1e3), np.full((m, 5), 1e3)
        ok = np.flatnonzero(status == 0)
        if ok.size == 0:
            return kl, viol
        L = stats_layout(pr.model.n)
        st = stats[ok]
        # each worst case over time from the extremes (max_k f(x_k) = f(extreme) for a monotone f, exactly)
        exc_u = np.max(np.maximum(st[:, L["u_max"]], -st[:, L["u_min"]]) - pr.u_max_planned, axis=1)
        lo, hi = pr.support_planned
        exc_z = np.maximum(lo - st[:, L["z_min"]], st[:, L["z_max"]] - hi)
        exc_z = np.where(st[:, L["lost_after"]] > 0, np.maximum(exc_z, 1.0), exc_z) * 1e3   # ZMP undefined: 1 m
        exc_c = CONTACT_MARGIN * self.weight - st[:, L["fz_min"]]
        lim = pr.theta_limits
        exc_j = np.degrees(np.max(np.maximum(lim[:, 0] - st[:, L["th_min"]], st[:, L["th_max"]] - lim[:, 1]), axis=1))
        exc_f = np.degrees(np.max(np.abs(st[:, L["th_end"]] - self.th1), axis=1)) - self.config.final_tolerance_deg
        viol[ok] = np.column_stack([exc_u, exc_z, exc_c, exc_j, exc_f])
        contact = st[:, L["lost"]] == 0                        # the reward needs the ZMP at every sample
        need = contact.copy()
        if kl_for == "feasible":
            kl[ok[contact]] = np.nan
            need &= ~(np.sum(np.maximum(viol[ok], 0.0), axis=1) > 0)
        rows = ok[need]
        if rows.size:
            r = total_reward(self.s, zmp[rows], u[rows], pr.support, pr.u_max, pr.weights)
            for j, i in enumerate(rows):
                kl[i] = float(kl_divergence(self.p, r[j], self.s, self.config.kl_variant))
        return kl, viol

    def evaluate(self, x):
        """(KL, constraint violations) of via point x = (theta_via (N), s_via); violations <= 0 is feasible:
        torque [N m], ZMP after seat-off [mm], contact [N], joint limits [deg], final posture [deg].
        ``config.evaluation`` "python": scipy's CubicSpline and :func:`ocp.rollout.run_rollout`; else the
        spline and rollout in C (:meth:`rollout_batch` of one point)."""
        return self._evaluate(x, True)

    def _evaluate(self, x, need_kl):
        x = np.asarray(x, dtype=float)
        key = x.tobytes()
        got = self._cache.get(key)
        if got is not None and not (need_kl and np.isnan(got[0])):
            return got
        self.nfev += 1
        if self.config.evaluation == "python":
            ro = self.rollout(x)
            u, zmp = ro.u[None], ro.zmp[None]
            stats = rollout_stats(relative_angles(ro.q)[None], u, zmp, ro.fz[None], self.k_after)
            kl, viol = self.score(np.array([ro.status]), stats, u, zmp)
        else:
            b = self.rollout_batch(x[None, :])
            kl, viol = self.score(b.status, b.stats, b.u, b.zmp, "all" if need_kl else "feasible")
        out = (float(kl[0]), viol[0])
        self._remember(key, out)
        return out

    def evaluate_batch(self, X, need_kl: bool = True):
        """(KL (M,), violations (M, 5)) of the via points X (M, N + 1): the points not cached in one C
        call; ``need_kl`` False: the KL only of the points scipy counts feasible (NaN for the rest)."""
        X = np.ascontiguousarray(X, dtype=float)
        keys = [row.tobytes() for row in X]
        got = [self._cache.get(k) for k in keys]
        todo = [i for i, g in enumerate(got) if g is None or (need_kl and np.isnan(g[0]))]
        if todo:
            b = self.rollout_batch(X[todo])
            kl, viol = self.score(b.status, b.stats, b.u, b.zmp, "all" if need_kl else "feasible")
            self.nfev += len(todo)
            for j, i in enumerate(todo):
                got[i] = (float(kl[j]), viol[j])
                self._remember(keys[i], got[i])
        return np.array([g[0] for g in got]), np.array([g[1] for g in got]).reshape(len(keys), 5)

    def _remember(self, key, out):
        if len(self._cache) > 4096:      # scipy asks for objective and constraints of a point apart
            self._cache.clear()
        self._cache[key] = out


class _Objective:
    """Picklable fitness (scipy's ``workers`` > 1 sends it to other processes); ``vectorized``: x is
    (N + 1, S), the S points scipy asks about at once (one C call), or one point (N + 1,)."""

    def __init__(self, base, index, vectorized=False):
        self.base, self.index, self.vectorized = base, index, vectorized
        self.points = 0           # points asked about (scipy's nfev when not vectorized)

    def __call__(self, x):
        x = np.asarray(x, dtype=float)
        if self.vectorized and x.ndim == 2:
            self.points += x.shape[1]
            out = self.base.evaluate_batch(x.T, self.index == 0)[self.index]
            return out if self.index == 0 else out.T          # constraints: (5, S)
        self.points += 1
        return self.base._evaluate(x, self.index == 0)[self.index]


def solve_baseline(problem: StandupProblem, config: BaselineConfig = BaselineConfig(), progress=None) -> StandupResult:
    """Differential Evolution over the via point; returns the same result type as the OCP."""
    from scipy.optimize import NonlinearConstraint, differential_evolution

    t0 = time.perf_counter()
    if problem.target is None:
        raise ValueError(f"{problem.name}: the DE baseline minimises the reward KL and needs a target profile")
    base = Baseline(problem, config)
    vec = config.vectorized
    objective, constraint = _Objective(base, 0, vec), _Objective(base, 1, vec)
    cons = NonlinearConstraint(constraint, -np.inf, 0.0)
    kw = {"rng": config.seed} if "rng" in inspect.signature(differential_evolution).parameters else {"seed": config.seed}
    gens = [0]

    def cb(intermediate_result):
        gens[0] += 1
        if progress:
            progress(gens[0], intermediate_result)

    res = differential_evolution(objective, base.bounds(), constraints=cons,
                                 popsize=config.popsize, maxiter=config.maxiter, tol=config.tol,
                                 mutation=(0.5, 1.0), recombination=0.7, polish=False, init="sobol",
                                 callback=cb, workers=config.workers, updating=config.scipy_updating,
                                 vectorized=vec, **kw)
    wall = time.perf_counter() - t0
    x = res.x
    ro = base.rollout(x)
    ev = evaluate_trajectory(problem, base.t, ro.q, ro.qd, ro.qdd, config.kl_variant, tol=1e-9,
                             boundary_tol_deg=config.final_tolerance_deg)
    kl, viol = base.evaluate(x)
    feasible = bool(np.all(viol <= 1e-9))
    success = bool(res.success) and feasible
    message = str(res.message) if feasible else f"{res.message}; best via point infeasible: {ev.worst()}"
    return StandupResult("de_spline_pd", base.t, ro.q, ro.qd, ro.qdd, ro.u, ro.zmp, base.s, ev.reward, float(ev.kl),
                         float(kl), ev.max_violation, success, "converged" if res.success else "not converged",
                         message, int(res.nit), int(res.nfev if not vec else objective.points), wall, problem.duration,
                         ev.violations,
                         {"via_theta_deg": np.degrees(x[:-1]).tolist(), "via_s": float(x[-1]),
                          # workers > 1: scipy evaluates the constraints here and the objective in the workers
                          # (their caches do not see ours: one more rollout per objective evaluation)
                          "rollouts": base.nfev + (int(res.nfev) if config.workers != 1 else 0),
                          "evaluation": config.evaluation, "updating": config.scipy_updating,
                          "final_posture_error_deg": float(viol[4] + config.final_tolerance_deg)})
