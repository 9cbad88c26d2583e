"""Reward matching as a direct-collocation optimal control problem (paper eq. 18 subject to eq. 19).

States x = (q, q') (absolute angles), controls a = q'' (accelerations: the dynamics become linear and
the joint torques u = ID(q, q', a) are explicit, no forward-dynamics solve); at every collocation point
the constraints of eq. 19 hold: |u_i| <= u_max_i, relative joint angles inside their ranges, the ZMP
inside the sole from seat-off on (before it the chair carries weight, which the pendulum does not
model), and a vertical ground force of at least 5 % of the weight.  Start seated and end standing,
both at rest (q' = q'' = 0).

Objective: KL(target, robot reward) on normalised time (``ocp.kl``) + reg * int |d q''/ds|^2 ds, a
small regularisation for the directions the reward does not see (it stops the accelerations from
chattering between collocation points).

Transcriptions: ``trapezoidal`` (points = the N + 1 nodes) and ``hermite_simpson`` (separated form:
nodes and interval midpoints, 2N + 1 points).  The NLP is built once; the target profile and the
model parameters are NLP parameters, postures and limits are bounds: all change without a rebuild.
"""
from __future__ import annotations

import contextlib
import functools
import os
import threading
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from derive import Model
from .evaluate import CONTACT_MARGIN, evaluate_trajectory
from .interpolate import _min_jerk, interpolate_solution
from .kl import DEFAULT_VARIANT
from .config_checks import check_ipopt_options, check_ocp_config, lifts_by_default
from .precheck import precheck
from .problem import ProblemError, StandupProblem, relative_angles
from .outcome import nlp_violation, solver_result
from .result import StandupResult
from .threads import BUILD_LOCK, _call, on_threads
from .terms import Points, RewardKL, check_terms

__all__ = ["OCPConfig", "StandupOCP", "precheck", "interpolate_solution"]

_ZMP_SCALE = 0.1  # m: the ZMP constraint rows are x_zmp / 0.1 m, of order one
ENV_COMPILED = "STANDUP_OCP_COMPILED"   # the default of OCPConfig.compiled (the test suite: "no")


@dataclass(frozen=True)
class OCPConfig:
    n_intervals: int = 100
    transcription: str = "trapezoidal"
    free_time: bool = False
    duration_bounds: tuple = (1.0, 6.0)
    kl_variant: str = DEFAULT_VARIANT
    regularisation: float = 1e-5
    tol: float = 1e-8
    max_iter: int = 500
    print_level: int = 0
    chair: bool = False
    friction: float = 0.5
    seat_clearance_m: float = 0.005     # chair model: the hip clears the seat by this much ...
    seat_clearance_after: float = 0.05  # ... from this fraction of T after seat-off (a clean lift-off)
    lifted: bool | None = None          # joint torques and ZMP as variables (StandupOCP._build); None:
    #                                     lifted for models with COM offsets or inertias, not for point masses
    ipopt: dict = field(default_factory=dict)   # Ipopt options, over the defaults of StandupOCP.solver_options
    workers: int = 0                    # solve_multistart's threads; 0: one per CPU core
    compiled: str = field(default_factory=lambda: os.environ.get(ENV_COMPILED) or "yes")
    #                                     the NLP's functions: "yes" compiled C from the disk cache, compiled
    #                                     on a miss (a few s, once per structure); "cached": only if cached;
    #                                     "no": CasADi's virtual machine.  Default "yes" ($STANDUP_OCP_COMPILED
    #                                     overrides the default); the VM whenever there is no library
    cache_dir: str | None = None        # the compiled NLPs' folder (ocp.cache.cache_dir; $STANDUP_CACHE_DIR wins)
    coarse_intervals: int = 0           # riccati, trapezoidal: > 0, a cold solve first solves on this many intervals,
    #                                     its solution refined to the full grid starts a warm solve there (mesh
    #                                     sequencing, docs/solvers.md: ~1.9x faster, but another local optimum on
    #                                     some problems; solver "riccati" or "auto", trapezoidal only); 0: off
    solver: str = "ipopt"               # "ipopt"; "fatrop" (ocp.fatrop) or "riccati" (ocp.riccati, the project's
    #                                     own Riccati interior-point method): the default structure only, else a
    #                                     ProblemError naming what it lacks; "auto": riccati where it applies,
    #                                     Ipopt where it does not or where riccati fails (extra["fallback"])

    def __post_init__(self):
        check_ocp_config(self, ENV_COMPILED)        # a ValueError naming the field (ocp/config_checks.py)

    def lifted_for(self, model: Model) -> bool:
        """Whether the OCP of ``model`` is lifted: ``lifted``, or when None, for COM offsets or inertias."""
        return bool(self.lifted) if self.lifted is not None else lifts_by_default(model)

    @property
    def n_points(self) -> int:
        return 2 * self.n_intervals + 1 if self.transcription == "hermite_simpson" else self.n_intervals + 1

    def point_s(self) -> np.ndarray:
        return np.linspace(0.0, 1.0, self.n_points)


def _fallback_note(res: StandupResult) -> dict:
    """What a failed stage-wise solve of solver "auto" left before Ipopt re-solved the problem: the
    result's ``extra["fallback"]`` (the stage-wise solver, its status and message, its wall time)."""
    return {"solver": res.extra.get("solver", "riccati"), "status": res.status, "message": res.message,
            "wall_time_s": res.wall_time}


def _own_copy(w: dict) -> dict:
    """A warm start point of the OCP's own (a result's ``extra["w"]`` changed by the caller later does not
    change the next ``warm_start=True``)."""
    return {k: np.array(v) if isinstance(v, np.ndarray) else v for k, v in w.items()}


def _leased(method):
    """A method (of StandupOCP, or of an object whose ``_lease`` is its StandupOCP's) whose first argument
    is a problem, run holding that problem's structure (:meth:`StandupOCP._lease`)."""
    @functools.wraps(method)
    def run(self, problem, *args, **kwargs):
        with self._lease(problem):
            return method(self, problem, *args, **kwargs)
    return run


class StandupOCP:
    """The OCP, built for a mesh and transcription (``config``), a model and a structure of objective
    terms and path constraints; :meth:`solve` any problem.  A problem of another model or term
    structure is built for on first use (and kept: switching back costs nothing); everything else
    (postures, limits, parameters, targets, term weights, references and bounds) changes without a
    rebuild.  Threads may share one: its calls run one at a time (another thread's call waits,
    :meth:`_lease`); to solve in parallel use one StandupOCP per thread, or :meth:`solve_multistart`'s
    workers (its own solver instances)."""

    _STATE = ("model", "solver", "_warm_solver", "_nlp", "_opts", "_diag", "_slices", "_layout", "_nw", "_np", "_p_slices",
              "_s", "_warm", "_terms", "_constraints", "_key", "build_time",
              "_lift", "_lifted", "_pool", "_library", "library_note", "derivatives")

    def __init__(self, config: OCPConfig = OCPConfig(), model: Model | str | None = None, objective=None,
                 constraints=()):
        self.config = config
        self._built: dict = {}
        # the structure's lease (_lease): one call at a time (re-entrant in its thread), this thread's depth
        self._lease_lock = threading.RLock()
        self._lease_users = 0
        self._lease_local = threading.local()
        model = Model.load(model)
        objective = (RewardKL(),) if objective is None else tuple(objective)
        constraints = tuple(constraints)
        try:
            check_terms(objective, constraints, model)
        except ValueError as exc:
            raise ProblemError(str(exc)) from None
        if config.ipopt:                        # a ValueError naming an option Ipopt refuses, before the build
            check_ipopt_options(self.solver_options(config))
        self._build(model, objective, constraints)

    @classmethod
    def for_problem(cls, problem: StandupProblem, config: OCPConfig = OCPConfig()) -> "StandupOCP":
        """The OCP built for ``problem``'s model, objective terms and path constraints."""
        return cls(config, problem.model, problem.objective, problem.constraints)

    @staticmethod
    def structure(model: Model, objective, constraints) -> tuple:
        """What an NLP is built for: the model and the terms' structures (not their numbers)."""
        return (model, tuple(t.structure() for t in objective), tuple(c.structure() for c in constraints))

    @contextlib.contextmanager
    def _lease(self, problem: StandupProblem):
        """Hold the OCP, on ``problem``'s structure (selected, built if needed), while the calls inside
        run: one call at a time (another thread's call waits; re-entrant in this thread).  The OCP holds
        one structure's NLP and one solver instance per structure, which two threads must not call at
        once (Ipopt's instance crashed; a structure switched under a running call evaluated its answer
        with the other structure's functions).  In one thread, a call of another structure inside a
        call is a RuntimeError.  Parallel solves: one StandupOCP per thread, or solve_multistart."""
        if not isinstance(problem, StandupProblem):
            raise TypeError(f"problem: {type(problem).__name__}: need an ocp.problem.StandupProblem "
                            f"(ocp.problem.hoap3_problem, or a problem's with_())")
        key = self.structure(problem.model, problem.objective, problem.constraints)
        held = self._lease_local.__dict__.setdefault("depth", 0)
        if held and key != self._key:          # this thread holds the OCP: _key cannot change under it
            raise RuntimeError("StandupOCP: a call for another model or term structure inside a call on the same "
                               "thread (the OCP holds one structure at a time): use another StandupOCP")
        with self._lease_lock:
            self._select(problem, key)
            self._lease_users += 1
            self._lease_local.depth = held + 1
            try:
                yield
            finally:
                self._lease_local.depth = held
                self._lease_users -= 1

    def _select(self, problem: StandupProblem, key: tuple | None = None) -> None:
        """Switch to (building if needed) the NLP of the problem's model and term structure (``key``: its
        :meth:`structure`, when the caller has it)."""
        if key is None:
            key = self.structure(problem.model, problem.objective, problem.constraints)
        if key == self._key:
            return
        self._built[self._key] = {k: getattr(self, k) for k in self._STATE}
        if key in self._built:
            for k, v in self._built.pop(key).items():
                setattr(self, k, v)
        else:
            self._build(problem.model, problem.objective, problem.constraints)

    def _build(self, model: Model, objective: tuple, constraints: tuple, symbolic=None) -> None:
        """Build the NLP of this structure (under ocp.threads.BUILD_LOCK: CasADi's constructions are not
        thread-safe, and OCPs are built inside solves on threads too)."""
        with BUILD_LOCK:
            self._build_unlocked(model, objective, constraints, symbolic)

    def _build_unlocked(self, model: Model, objective: tuple, constraints: tuple, symbolic=None) -> None:
        t0 = time.perf_counter()
        cfg = self.config
        self.model = model
        n = model.n
        N, K = cfg.n_intervals, cfg.n_points
        s_pts = cfg.point_s()
        nx = 2 * n
        # CasADi's scalar graph (SX) for the virtual machine; for the compiled library a matrix graph
        # (MX) whose model functions stay mapped calls of one point's code (compact C, ocp/cache.py)
        S = symbolic or (ca.MX if cfg.compiled != "no" else ca.SX)
        # states: RELATIVE joint angles and rates (theta, theta'), so joint limits are plain bounds;
        # q = A theta (cumulative sum) feeds the model.  Controls: theta''.
        Xn = S.sym("Xn", nx, N + 1)
        An = S.sym("An", n, N + 1)
        if cfg.transcription == "hermite_simpson":
            Xm = S.sym("Xm", nx, N)
            Am = S.sym("Am", n, N)
        T = S.sym("T")
        p_target = S.sym("target", K)
        p_model = S.sym("params", model.n_params)
        h = T / N

        # the defects of all intervals as matrix expressions (one column per interval; vec() stacks
        # them interval by interval: the same rows, in the same order, as one interval at a time)
        if cfg.transcription == "hermite_simpson":
            # separated Hermite-Simpson: midpoint states are variables (sparser than the compressed form)
            X0, X1 = Xn[:, :N], Xn[:, 1:]
            g_dyn = ca.vec(self._defects(X0, An[:, :N], X1, An[:, 1:], h, Xm, Am))
            # the points in time order: node, midpoint, node, ...
            Xp = ca.horzcat(ca.reshape(ca.vertcat(X0, Xm), nx, 2 * N), Xn[:, N])
            Ap = ca.horzcat(ca.reshape(ca.vertcat(An[:, :N], Am), n, 2 * N), An[:, N])
        else:
            g_dyn = ca.vec(self._defects(Xn[:, :N], An[:, :N], Xn[:, 1:], An[:, 1:], h))
            Xp, Ap = Xn, An
        Lc = ca.DM(np.tril(np.ones((n, n))))
        Xp = ca.vertcat(ca.mtimes(Lc, Xp[0:n, :]), ca.mtimes(Lc, Xp[n:nx, :]))
        Ap = ca.mtimes(Lc, Ap)
        Q, QD = Xp[0:n, :], Xp[n:nx, :]
        p_umax = S.sym("u_max", n)
        # support and u_max enter the reward, so they are parameters too (limits proper are bounds)
        p_support = S.sym("support", 2)
        self._s = s_pts
        p_wz = S.sym("w_zmp", K)       # eq. 17's ZMP weight at each point, and its overall factor
        p_half = S.sym("factor")
        self._lifted = lifted = cfg.lifted_for(model)
        Uv, Zv = (S.sym("Uv", n, K), S.sym("Zv", 1, K)) if lifted else (S.zeros(n, K), S.zeros(1, K))
        Fs = S.sym("Fs", 2, K) if cfg.chair else S.zeros(2, K)
        args = (Q, QD, Ap, ca.repmat(p_model, 1, K), ca.repmat(p_umax, 1, K), ca.repmat(p_support, 1, K), p_wz.T,
                ca.repmat(p_half, 1, K), Uv, Zv, Fs)
        if S is ca.SX:
            outs = self._point_quantities(*args)
        else:
            # one point's quantities as one SX function (compact code), called on all points by map
            one = [ca.SX.sym(f"a{i}", v.shape[0]) for i, v in enumerate(args)]
            outs = ca.Function("point", one, list(self._point_quantities(*one))).map(K)(*args)
        U, zmp, fz, reward, g_lift_u, g_lift_z, lift_u, lift_z, x_hip, z_hip = outs
        reward = ca.vec(reward)
        weight = model.total_mass(p_model) * model.gravity(p_model)
        lift = {"U": lift_u, "zmp": lift_z}          # the model's own values, for the lifted variables' guess
        # the objective: the terms' weighted sum; weights and the terms' numbers are NLP parameters
        pts = Points(model, s_pts, cfg.transcription, T, Q, QD, Ap, U, zmp, reward.T, p_target.T, p_umax, p_model,
                     cfg.kl_variant)
        p_weights = S.sym("term_weights", len(objective))
        term_syms, term_exprs = [], []
        for j, term in enumerate(objective):
            sym = S.sym(f"term{j}", term.n_values(n, K))
            term_syms.append(sym)
            term_exprs.append(term.expression(pts, sym))
        J = sum((p_weights[j] * e for j, e in enumerate(term_exprs)), S(0))
        # regularisation: int |d q'' / ds|^2 ds by differences between consecutive points; it damps the
        # control chattering between points that neither the reward nor the constraints see
        reg = self._regularisation(Ap, ca.DM(1.0 / np.diff(s_pts)))
        kl = next((e for t, e in zip(objective, term_exprs) if isinstance(t, RewardKL)), S(np.nan))
        rows = self._point_rows(U, zmp, fz, weight, g_lift_u, g_lift_z, x_hip, z_hip)
        groups = [("dynamics", g_dyn), ("torque", ca.vec(rows["torque"])), ("zmp", ca.vec(rows["zmp"])),
                  ("contact", ca.vec(rows["contact"]))]
        if lifted:
            groups.append(("lifted", ca.vertcat(ca.vec(rows["lifted_u"]), ca.vec(rows["lifted_z"]))))
        if cfg.chair:
            mu = cfg.friction
            groups.append(("friction", ca.vertcat(ca.vec(Fs[0, :] - mu * Fs[1, :]), ca.vec(-Fs[0, :] - mu * Fs[1, :]))))
            # a rigid seat carries the hip only where the hip rests on it: until seat-off the hip stays
            # where it sat (height and, without sliding, place); with the feet on the floor the legs
            # therefore keep their posture and only the trunk moves, as in a human's flexion phase;
            # after seat-off the hip may rise but not sink into the seat
            groups.append(("seat", ca.vertcat(ca.vec(rows["seat_z"]), ca.vec(rows["seat_x"]))))
        for c in constraints:
            groups.append((f"user:{c.name}", ca.vec(pts.per_point(c.fn, c.name))))
        g = ca.vertcat(*[e for _, e in groups])
        self._slices = {}
        off = 0
        for name, expr in groups:
            self._slices[name] = slice(off, off + expr.shape[0])
            off += expr.shape[0]
        parts = [ca.vec(Xn), ca.vec(An)]
        if cfg.transcription == "hermite_simpson":
            parts += [ca.vec(Xm), ca.vec(Am)]
        if cfg.chair:
            parts.append(ca.vec(Fs))
        if lifted:
            parts += [ca.vec(Uv), ca.vec(Zv)]
        parts.append(T)
        w = ca.vertcat(*parts)
        self._nw = w.shape[0]
        self._layout = {"Xn": (nx, N + 1), "An": (n, N + 1)}
        if cfg.transcription == "hermite_simpson":
            self._layout.update({"Xm": (nx, N), "Am": (n, N)})
        if cfg.chair:
            self._layout["Fs"] = (2, K)
        if lifted:
            self._layout.update({"Uv": (n, K), "Zv": (1, K)})
        # the NLP parameters' layout, in :meth:`parameters`' order; ocp.separable and ocp.fatrop read it
        p_parts = [("target", p_target), ("params", p_model), ("support", p_support), ("u_max", p_umax),
                   ("w_zmp", p_wz), ("factor", p_half), ("term_weights", p_weights),
                   *((f"term{j}", sym) for j, sym in enumerate(term_syms))]
        pvec = ca.vertcat(*[sym for _, sym in p_parts])
        self._np = pvec.shape[0]
        self._p_slices, off = {}, 0
        for name, sym in p_parts:
            self._p_slices[name] = slice(off, off + sym.shape[0])
            off += sym.shape[0]
        opts = self.solver_options(cfg)
        self._nlp, self._opts = {"x": w, "f": J + reg, "g": g, "p": pvec}, opts
        self._library, self.library_note = None, "CasADi's virtual machine"
        self.derivatives = "CasADi's of the scalar graph"     # how grad f, jac g and the Hessian are made
        if S is ca.MX:
            from .cache import cache_dir, compiled_library
            from .separable import Blocks, unsupported
            why = unsupported(self, objective, constraints)
            if why:                              # CasADi's own derivatives of the matrix graph: no faster
                self._build(model, objective, constraints, symbolic=ca.SX)
                self.library_note = ("CasADi's virtual machine: the compiled NLP needs a structure separable "
                                     f"point by point (not {why})")
                self.build_time = time.perf_counter() - t0
                return
            blocks = Blocks(self, objective, constraints)

            def generate():
                fns = blocks.functions()                 # the same f and g, as maps of one point's functions
                nlp = fns.pop("nlp")
                return ca.nlpsol("standup", "ipopt", nlp, {**opts, **fns}), tuple(fns.values())

            from .cache import loaded
            made, self.library_note = loaded(      # the library and its solver (rebuilt once if it does not load)
                lambda: compiled_library(None, cache_dir(cfg.cache_dir), build=cfg.compiled == "yes",
                                         make_solver=generate, key_parts=blocks.key_parts()),
                lambda lib: (lib, ca.nlpsol("standup", "ipopt", str(lib), opts)))
            if made is None:                    # no library: the scalar graph in the virtual machine
                note = self.library_note
                self._library = None
                self._build(model, objective, constraints, symbolic=ca.SX)
                self.library_note = note
                self.build_time = time.perf_counter() - t0
                return
            self._library, self.solver = made
            self.derivatives = "assembled point by point (ocp/separable.py)"
        else:
            self.solver = self._make_solver("standup", opts)
        self._warm_solver = None
        self._pool = []
        self._diag = ca.Function("diag", [w, pvec], [kl, reg, zmp, U, reward, Q, QD, Ap, ca.vertcat(*term_exprs)])
        self._lift = ca.Function("lift", [w, pvec], [lift["U"], lift["zmp"]]) if lifted else None
        self._terms, self._constraints = objective, constraints
        self._key = self.structure(model, objective, constraints)
        self._warm = None
        self.build_time = time.perf_counter() - t0

    def _stage_backend(self) -> str | None:
        """The stage-wise solver of the current structure (``config.solver``): "fatrop", "riccati" or
        None (Ipopt); "fatrop" or "riccati" on a structure they do not take is a ProblemError naming
        what it lacks; "auto": riccati where the structure allows."""
        name = self.config.solver
        if name == "ipopt":
            return None
        from .fatrop import supported
        why = supported(self, "riccati" if name == "auto" else name)
        if why is not None and name != "auto":
            raise ProblemError(f"solver {name!r} takes the default structure only; this OCP has {why} "
                               f"(use solver = 'ipopt', or 'auto' for riccati where it applies)")
        if why is not None:
            return None
        return "riccati" if name == "auto" else name

    def _use_fatrop(self) -> bool:
        """Whether a stage-wise solver (fatrop or riccati) solves the current structure."""
        return self._stage_backend() is not None

    @staticmethod
    def solver_options(cfg: OCPConfig, warm: bool = False) -> dict:
        """Ipopt's options: the config's tolerance, iteration cap and print level, then ``cfg.ipopt``.
        The barrier parameter's update: ``monotone`` for cold solves and the multi-start (adaptive
        takes 15 instead of 21 iterations from the minimum-jerk guess, but as many over the 8 starts
        at a higher cost per iteration, and 4x as many with the chair); ``adaptive`` for warm
        re-solves (4 iterations instead of 10, the same optimum to < 1e-7 in KL) but with the chair
        (docs/method.md, "Speed")."""
        adaptive = warm and not cfg.chair
        # no iterative refinement of the KKT solves unless their residual asks for it (Ipopt's default
        # is at least one step): the same iterates on the reference problems, 5-15 % less CPU
        return {"ipopt.print_level": cfg.print_level, "print_time": False, "ipopt.tol": cfg.tol,
                "ipopt.max_iter": cfg.max_iter, "ipopt.sb": "yes", "ipopt.min_refinement_steps": 0,
                "ipopt.mu_strategy": "adaptive" if adaptive else "monotone", **cfg.ipopt}

    def _make_solver(self, name: str, opts: dict):
        """An Ipopt instance of the built NLP with ``opts`` (of its compiled library when there is one)."""
        return ca.nlpsol(name, "ipopt", str(self._library) if self._library else self._nlp, opts)

    def _defects(self, X0, A0, X1, A1, h, Xm=None, Am=None):
        """The collocation defects of intervals (one column each: from node X0, A0 to node X1, A1; with
        the midpoints Xm, Am: Hermite-Simpson's midpoint rows, then Simpson's), step h."""
        n = self.model.n
        F0, F1 = ca.vertcat(X0[n:, :], A0), ca.vertcat(X1[n:, :], A1)     # f(x, a) = (theta', theta'')
        if Xm is None:
            return X1 - X0 - h / 2 * (F0 + F1)
        Fm = ca.vertcat(Xm[n:, :], Am)
        return ca.vertcat(Xm - (X0 + X1) / 2 - h / 8 * (F0 - F1), X1 - X0 - h / 6 * (F0 + 4 * Fm + F1))

    def _regularisation(self, Ap, inv_ds):
        """reg * int |d q'' / ds|^2 ds by differences between consecutive points (absolute q'' at the
        points, ``inv_ds`` 1 / the steps of s between them)."""
        dA = Ap[:, 1:] - Ap[:, :-1]
        return self.config.regularisation * ca.dot(inv_ds, ca.sum1(dA**2).T)

    @staticmethod
    def _point_rows(U, zmp, fz, weight, g_lift_u, g_lift_z, x_hip, z_hip) -> dict:
        """The nonlinear constraint rows at the points (rows x points), by group: torques, ZMP / 0.1 m,
        F_z / weight, the lifted rows, the hip's height and place (chair)."""
        return {"torque": U, "zmp": zmp / _ZMP_SCALE, "contact": fz / weight, "lifted_u": g_lift_u,
                "lifted_z": g_lift_z, "seat_z": z_hip, "seat_x": x_hip}

    def _point_quantities(self, Q, QD, Ap, P, umax, support, wz, half, Uv, Zv, Fs):
        """What the constraints and terms need at the points, from the columns of absolute angles, rates,
        accelerations, parameters (repeated per column), the lifted variables and the chair's force:
        (U, zmp, F_z, reward (1, K), lifted rows (torques, ZMP), the model's own U and ZMP,
        hip x, z).  Per-column arithmetic only, so it serves one point (the compiled NLP's mapped
        function) and all points at once (the virtual machine's flat graph) alike."""
        model, cfg, n = self.model, self.config, self.model.n
        f = model.functions
        K = Q.shape[1]
        S = type(Q)
        zmp, force = f["zmp"].map(K)(Q, QD, Ap, P)     # eq. 1, with the I alpha terms when the model has them
        TAU, U = f["id"].map(K)(Q, QD, Ap, P)
        p_model, p_umax = P[:, 0], umax[:, 0]
        weight = model.total_mass(p_model) * model.gravity(p_model)
        lift_u, lift_z = U, zmp
        g_lift_u, g_lift_z = S.zeros(n, K), S.zeros(1, K)
        if self._lifted:
            # lifted: the joint torques and the ZMP are variables, defined by equality rows (the torques
            # of the inverse dynamics; the ZMP by the foot's moment balance x_zmp F_z = -(u_1 + h F_x),
            # which is eq. 1 without its division); the reward, the torque and the ZMP rows are then
            # simple functions of variables, and the exact Hessian stays small for any model
            g_lift_u = (Uv - U) / ca.repmat(p_umax, 1, K)
            g_lift_z = (Zv * force[1, :] + Uv[0, :] + model.ankle_height(p_model) * force[0, :]) / (weight * _ZMP_SCALE)
            U, zmp = Uv, Zv
            TAU = ca.vertcat(U[:-1, :] - U[1:, :], U[-1, :])
        fz = force[1, :]
        # the reward is made of the chair-less pendulum's ZMP and torques, the quantities the human
        # profiles are computed from; the chair model changes the constraints, not the reward
        reward = self._reward_expr(zmp, U, support[:, 0], p_umax, ca.vec(wz), half[0, 0])
        x_hip, z_hip = S.zeros(1, K), S.zeros(1, K)
        if cfg.chair:
            # the chair's force (f_x, f_z) on the hip point before seat-off: controls; u = A^T (ID - J_hip^T f)
            ls = model.lengths(p_model)
            rows = [ls[j] * (ca.cos(Q[j, :]) * Fs[0, :] - ca.sin(Q[j, :]) * Fs[1, :]) if j < model.hip_joint
                    else S.zeros(1, K) for j in range(n)]
            TC = TAU - ca.vertcat(*rows)
            U = ca.vertcat(*[ca.sum1(TC[i:, :]) for i in range(n)])
            fz = force[1, :] - Fs[1, :]
            # the feet's centre of pressure (the foot's moment balance about the ankle)
            zmp = -(U[0, :] + model.ankle_height(p_model) * (force[0, :] - Fs[0, :])) / fz
            x_hip, z_hip = model.joint_position(Q, p_model, model.hip_joint)
        return (U, zmp, fz, reward.T, g_lift_u, g_lift_z, lift_u, lift_z,
                ca.reshape(x_hip, 1, K), ca.reshape(z_hip, 1, K))

    @staticmethod
    def _reward_expr(zmp, U, support, u_max, w_zmp, factor):
        """Eq. 17 at the points, with ``ocp.reward``'s base function; weights and factor are parameters."""
        from .reward import base_reward
        n = U.shape[0]
        rz = ca.vec(base_reward(zmp, support[0], support[1]))
        acc = base_reward(U[0, :], -u_max[0], u_max[0])
        for i in range(1, n):
            acc = acc + base_reward(U[i, :], -u_max[i], u_max[i])
        rt = ca.vec(acc / n)
        return (w_zmp * rz + rt) * factor

    # layout helpers -------------------------------------------------------------------------------
    def _pack(self, parts: dict, T: float) -> np.ndarray:
        out = []
        for key in self._layout:
            out.append(np.asarray(parts[key], dtype=float).reshape(-1, order="F"))
        out.append([T])
        return np.concatenate(out)

    def _unpack(self, w) -> tuple[dict, float]:
        w = np.asarray(w).ravel()
        parts, off = {}, 0
        for key, shape in self._layout.items():
            n = shape[0] * shape[1]
            parts[key] = w[off:off + n].reshape(shape, order="F")
            off += n
        return parts, float(w[off])

    def _point(self, x, what: str) -> np.ndarray:
        """``x`` as this OCP's packed decision vector (ValueError naming ``what`` when it is not one)."""
        if x is None:
            raise ValueError(f"{what} is missing (a result's extra['w'] has x, lam_x and lam_g)")
        try:
            a = np.asarray(x, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{what} is not a vector of numbers ({type(x).__name__})") from None
        if a.shape != (self._nw,):
            got = f"{a.size} entries" if a.ndim == 1 else f"shape {a.shape}"
            raise ValueError(f"{what} has {got}; this OCP takes a vector of {self._nw} decision variables")
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise ValueError(f"{what} has {bad.size} non-finite numbers (the first, {a[bad[0]]}, at index {bad[0]}): "
                             f"need finite numbers")
        return a

    def _warm_point(self, warm: dict) -> dict:
        """A warm start dict (a result's ``extra["w"]``) checked: x, lam_x and lam_g of this OCP's sizes,
        finite (ValueError naming the key)."""
        out = dict(warm, x=self._point(warm.get("x"), 'warm_start["x"]'))
        for key, n in (("lam_x", self._nw), ("lam_g", self._nlp["g"].numel())):
            if warm.get(key) is None:
                raise ValueError(f'warm_start["{key}"] is missing (a result\'s extra["w"] has x, lam_x and lam_g)')
            try:
                v = np.asarray(warm[key], dtype=float).ravel()
            except (TypeError, ValueError):
                raise ValueError(f'warm_start["{key}"] is not a vector of numbers ({type(warm[key]).__name__})') from None
            if v.size != n or not np.all(np.isfinite(v)):
                raise ValueError(f'warm_start["{key}"]: need {n} finite numbers (a result\'s extra["w"]), got '
                                 f'{v.size}{"" if np.all(np.isfinite(v)) else " with NaN or inf"}')
        return out

    @_leased
    def initial_guess(self, problem: StandupProblem, bump=None) -> np.ndarray:
        """Minimum-jerk motion between the postures over the problem's duration; ``bump`` (N,) [rad]
        adds b_j sin^2(pi s) to each relative joint angle (zero value and slope at both ends, with
        consistent rates and accelerations): the other starting points of :meth:`solve_multistart`."""
        self._select(problem)
        N, T = self.config.n_intervals, problem.duration
        th0, th1 = relative_angles(problem.q_start), relative_angles(problem.q_end)
        dq = th1 - th0
        n = self.model.n
        b = np.zeros(n) if bump is None else np.asarray(bump, dtype=float).reshape(n)

        def at(s):
            q = th0[:, None] + dq[:, None] * _min_jerk(s)[None, :] + b[:, None] * np.sin(np.pi * s)[None, :] ** 2
            qd = (dq[:, None] * (30 * s**2 - 60 * s**3 + 30 * s**4)[None, :]
                  + b[:, None] * np.pi * np.sin(2 * np.pi * s)[None, :]) / T
            a = (dq[:, None] * (60 * s - 180 * s**2 + 120 * s**3)[None, :]
                 + b[:, None] * 2 * np.pi**2 * np.cos(2 * np.pi * s)[None, :]) / T**2
            return np.vstack([q, qd]), a

        sn = np.linspace(0, 1, N + 1)
        parts = {}
        parts["Xn"], parts["An"] = at(sn)
        if self.config.transcription == "hermite_simpson":
            parts["Xm"], parts["Am"] = at((sn[:-1] + sn[1:]) / 2)
        if self.config.chair:
            parts["Fs"] = np.zeros((2, self.config.n_points))
        if self._lifted:
            parts["Uv"], parts["Zv"] = np.zeros((n, self.config.n_points)), np.zeros((1, self.config.n_points))
            w = self._pack(parts, T)
            u, z = self._lift(w, self.parameters(problem))
            parts["Uv"], parts["Zv"] = np.asarray(u), np.asarray(z)
        return self._pack(parts, T)

    def _bounds(self, problem: StandupProblem):
        cfg = self.config
        K = cfg.n_points
        lbx, ubx = np.full(self._nw, -np.inf), np.full(self._nw, np.inf)
        lo_parts, hi_parts = self._unpack(lbx)[0], self._unpack(ubx)[0]
        n = self.model.n
        for key in ("Xn", "Xm"):
            if key in lo_parts:
                lo_parts[key][0:n, :] = problem.theta_limits[:, :1]
                hi_parts[key][0:n, :] = problem.theta_limits[:, 1:]
        for parts in (lo_parts, hi_parts):
            parts["Xn"][:, 0] = np.r_[relative_angles(problem.q_start), np.zeros(n)]
            parts["Xn"][:, -1] = np.r_[relative_angles(problem.q_end), np.zeros(n)]
            parts["An"][:, 0] = 0.0
            parts["An"][:, -1] = 0.0
        if cfg.free_time:
            T_lo, T_hi = cfg.duration_bounds
        else:
            T_lo = T_hi = problem.duration
        if cfg.chair:
            seated = self._s < problem.seat_off
            cap = 3 * problem.total_mass * problem.gravity
            lo_parts["Fs"][0, :] = np.where(seated, -cap, 0.0)
            hi_parts["Fs"][0, :] = np.where(seated, cap, 0.0)
            lo_parts["Fs"][1, :] = 0.0
            hi_parts["Fs"][1, :] = np.where(seated, cap, 0.0)
        lbx, ubx = self._pack(lo_parts, T_lo), self._pack(hi_parts, T_hi)
        sl = self._slices
        ng = max(v.stop for v in sl.values())
        lbg, ubg = np.zeros(ng), np.zeros(ng)
        lbg[sl["torque"]] = -np.tile(problem.u_max_planned, K)
        ubg[sl["torque"]] = np.tile(problem.u_max_planned, K)
        after = self._s >= problem.seat_off if not cfg.chair else np.ones(K, dtype=bool)
        lo, hi = problem.support_planned
        lbg[sl["zmp"]] = np.where(after, lo / _ZMP_SCALE, -np.inf)
        ubg[sl["zmp"]] = np.where(after, hi / _ZMP_SCALE, np.inf)
        lbg[sl["contact"]] = CONTACT_MARGIN
        ubg[sl["contact"]] = np.inf
        if cfg.chair:
            lbg[sl["friction"]] = -np.inf
            ubg[sl["friction"]] = 0.0
            x_seat, z_seat = (float(v) for v in self.model.joint_position(problem.q_start, problem.params,
                                                                           self.model.hip_joint))
            on = self._s < problem.seat_off
            tol = 1e-4
            # after seat-off the chair is still there: the hip may rise, not sink into it
            lifted = self._s >= problem.seat_off + cfg.seat_clearance_after
            z_lo = np.where(lifted, z_seat + cfg.seat_clearance_m, z_seat - tol)
            lbg[sl["seat"]] = np.r_[z_lo, np.where(on, x_seat - tol, -np.inf)]
            ubg[sl["seat"]] = np.r_[np.where(on, z_seat + tol, np.inf), np.where(on, x_seat + tol, np.inf)]
        for c in self._constraints:
            lo_c, hi_c = c.bounds(self.model, self._s)
            sl_c = sl[f"user:{c.name}"]
            lbg[sl_c], ubg[sl_c] = lo_c.reshape(-1, order="F"), hi_c.reshape(-1, order="F")
        return lbx, ubx, lbg, ubg

    @_leased
    def parameters(self, problem: StandupProblem) -> np.ndarray:
        w = problem.weights
        cfg = self.config
        try:
            values = [np.asarray(t.values(problem, self._s, cfg.free_time), dtype=float).reshape(-1)
                      for t in problem.objective]
        except ValueError as exc:
            raise ProblemError(f"{problem.name}: {exc}") from None
        return np.concatenate([problem.target_at(self._s), problem.params, problem.support, problem.u_max,
                               w.w_zmp(self._s), [0.5 if w.halve else 1.0], [t.weight for t in problem.objective],
                               *values])

    @_leased
    def solve_multistart(self, problem: StandupProblem, starts: int = 8, amplitude_deg: float = 20.0,
                         seed: int = 0, verify: bool = True, workers: int | None = None) -> StandupResult:
        """The problem is not convex: solve it from the minimum-jerk guess and ``starts - 1`` others
        (seeded random bumps of up to ``amplitude_deg`` on each joint, :meth:`initial_guess`) and
        return the successful solution of lowest KL (of lowest objective when the objective has a term
        besides the reward KL, e.g. a tracking term), with every start's outcome in
        ``extra["multistart"]`` (the wall time is the whole call's).  If none succeeds, the first
        start's result (with its message) is returned.

        The starts run on ``workers`` threads (default ``config.workers``; 0: one per CPU core, at
        most ``starts``): CasADi releases the GIL inside a solver call, and each thread has its own
        solver instance (the second and later are built once per OCP, on first use: 0.5 s each, 10 ms
        from a compiled library).  The starting points and the choice of the best do not depend on
        the thread count."""
        if not (isinstance(starts, int) and starts >= 1):
            raise ValueError(f"starts = {starts!r}: need an integer >= 1")
        precheck(problem, self.config.chair)
        self._select(problem)
        backend = self._stage_backend()
        t0 = time.perf_counter()
        fallback = None
        if backend:                                       # (no start succeeded under "auto": Ipopt runs them)
            res, fallback = self._stagewise_first(problem, backend, verify, multistart=starts, seed=seed,
                                                  amplitude_deg=amplitude_deg,
                                                  workers=self.config.workers if workers is None else workers)
            if res is not None:
                return res
        by = "kl" if all(isinstance(t, RewardKL) for t in problem.objective) else "objective"
        bumps = self.start_bumps(starts, amplitude_deg, seed)
        bounds, pv = self._bounds(problem), self.parameters(problem)
        guesses = [self.initial_guess(problem, b) for b in bumps]
        workers = self.config.workers if workers is None else workers
        if not (isinstance(workers, int) and workers >= 0):
            raise ValueError(f"workers = {workers!r}: need an integer >= 0 (0: one per CPU core)")
        workers = min(starts, workers or os.cpu_count() or 1)
        raw = self._run_parallel([dict(x0=x0, lbx=bounds[0], ubx=bounds[1], lbg=bounds[2], ubg=bounds[3], p=pv)
                                  for x0 in guesses], workers)
        runs, best, best_k = [], None, 0
        for k, (sol, stats, wall) in enumerate(raw):
            res = self._result(problem, sol, stats, wall, bounds, pv)
            runs.append({"start": k, "bump_deg": [0.0] * self.model.n if bumps[k] is None else np.degrees(bumps[k]).tolist(),
                         "success": res.success, "kl": res.kl, "objective": res.objective, "iterations": res.nit,
                         "wall_time_s": res.wall_time})
            if k == 0 or (res.success and (not best.success or getattr(res, by) < getattr(best, by))):
                best, best_k = res, k
        if verify and best.success:
            best.extra.update(self.verify(problem, best))
        best.wall_time = time.perf_counter() - t0
        best.extra["multistart"] = runs
        best.extra["multistart_best_start"] = best_k
        best.extra["multistart_workers"] = workers
        self._keep_ipopts(problem, backend, best, fallback)   # the next warm start continues from the best one
        return best

    def _worker_solver(self, i: int):
        """Worker ``i``'s own solver instance (0: :attr:`solver`); built on first use."""
        while len(self._pool) <= i:
            self._pool.append(None)
        if i == 0:
            return self.solver
        if self._pool[i] is None:
            self._pool[i] = self._make_solver(f"standup_w{i}", self._opts)
        return self._pool[i]

    def _run_parallel(self, calls: list, workers: int) -> list:
        """Run the solver on each of ``calls`` (keyword dicts), on ``workers`` threads; results in order."""
        # the solvers are built here, in this thread: building one derives CasADi expressions, which
        # are not safe to touch from two threads; calling built ones concurrently is
        solvers = [self._worker_solver(i) for i in range(max(1, workers))]
        return on_threads(lambda solver, kw: _call(solver, kw), calls, solvers)

    def start_bumps(self, starts: int, amplitude_deg: float, seed: int) -> list:
        """The multi-start's bumps (:meth:`initial_guess`'s ``bump``): None (the minimum-jerk guess)
        and ``starts - 1`` seeded uniform draws of up to ``amplitude_deg`` on each joint [rad]."""
        if not (isinstance(amplitude_deg, (int, float)) and 0 <= amplitude_deg <= 180):    # NaN fails
            raise ValueError(f"amplitude_deg = {amplitude_deg!r}: need a number of degrees in [0, 180]")
        rng = np.random.default_rng(seed)
        return [None] + [np.radians(rng.uniform(-amplitude_deg, amplitude_deg, self.model.n)) for _ in range(starts - 1)]

    @_leased
    def solve(self, problem: StandupProblem, warm_start: bool | dict = False, verify: bool = True,
              initial_guess=None) -> StandupResult:
        """Solve ``problem``: cold from a minimum-jerk guess (or ``initial_guess``, a packed decision
        vector as :meth:`initial_guess` returns), or warm (``True``: from this OCP's last successful
        solution; or a result's ``extra["w"]``: its primal point and multipliers).  With
        ``config.solver`` "fatrop" (or "auto" on the default structure) fatrop solves it
        (:func:`ocp.fatrop.solve_fatrop`; ``extra["solver"]`` says which solver did)."""
        if not isinstance(warm_start, (bool, np.bool_, dict)):
            raise TypeError(f"warm_start = {type(warm_start).__name__}: use True / False or a result's extra['w'] "
                            f"(a dict with x, lam_x and lam_g)")
        warm_start = warm_start if isinstance(warm_start, dict) else bool(warm_start)
        precheck(problem, self.config.chair)
        self._select(problem)
        backend = self._stage_backend()
        t0 = time.perf_counter()
        fallback = None
        if backend:                                       # (a failure under "auto": Ipopt takes over)
            res, fallback = self._stagewise_first(problem, backend, verify, warm_start=warm_start,
                                                  initial_guess=initial_guess)
            if res is not None:
                return res
        bounds = self._bounds(problem)
        lbx, ubx, lbg, ubg = bounds
        pv = self.parameters(problem)
        warm = None
        if isinstance(warm_start, dict):
            warm = self._warm_point(warm_start)
        elif warm_start is True and self._warm is not None:
            warm = self._warm
        if warm is not None:
            # a warm start of an interior-point method needs the multipliers too, and a small mu
            if self._warm_solver is None:
                self._warm_solver = self._make_solver("standup_warm", {
                    **self.solver_options(self.config, warm=True), "ipopt.warm_start_init_point": "yes",
                    # mu_init 1e-7 and pushes 1e-8 (were 1e-5, 1e-6): the same optima, and over 18 re-solves
                    # (targets, torque limits, duration, seat-off; with and without the chair) 210
                    # iterations instead of 257 (docs/method.md, "Speed")
                    "ipopt.warm_start_bound_push": 1e-8,
                    "ipopt.warm_start_mult_bound_push": 1e-8, "ipopt.mu_init": 1e-7})
            sol, stats, _ = _call(self._warm_solver, dict(x0=warm["x"], lam_x0=warm["lam_x"], lam_g0=warm["lam_g"],
                                                          lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=pv))
        else:
            x0 = self.initial_guess(problem) if initial_guess is None else self._point(initial_guess, "initial_guess")
            sol, stats, _ = _call(self.solver, dict(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=pv))
        res = self._result(problem, sol, stats, time.perf_counter() - t0, bounds, pv)
        self._keep_ipopts(problem, backend, res, fallback)
        if verify:
            res.extra.update(self.verify(problem, res))
        return res

    def _stagewise_first(self, problem: StandupProblem, backend: str, verify: bool, **kw):
        """A solve (or multi-start) through the stage-wise ``backend`` (``ocp.fatrop._solve_stagewise``'s
        keywords ``kw``; the problem prechecked): (its result, None) to return; or, solver "auto" and it
        failed, (None, what it left for the Ipopt result's ``extra["fallback"]``).  Under "auto" only the
        result returned is verified, and a success is also the next Ipopt fallback's warm start
        (``warm_start=True`` is this OCP's last successful solution, whichever solver found it)."""
        from .fatrop import _solve_stagewise
        auto = self.config.solver == "auto"
        res = _solve_stagewise(self, problem, backend, verify=verify and not auto, **kw)
        if auto and not res.success:
            return None, _fallback_note(res)
        if auto:
            if verify:
                res.extra.update(self.verify(problem, res))
            self._warm = _own_copy(res.extra["w"])
        return res, None

    def _keep_ipopts(self, problem: StandupProblem, backend: str | None, res: StandupResult, fallback) -> None:
        """An Ipopt result: ``fallback`` (a failed stage-wise attempt's, or None) in its extra; a success
        the next ``warm_start=True``, and, after a fallback, the stage-wise solver's next one too (its
        primal point, as a warm start from Ipopt's ``extra["w"]`` takes)."""
        if fallback:
            res.extra["fallback"] = fallback
        if not res.success:
            return
        self._warm = _own_copy(res.extra["w"])
        if fallback:
            from .fatrop import fatrop_for
            fo = fatrop_for(self, problem, backend)
            parts, _ = self._unpack(res.extra["w"]["x"])
            fo._warm = {"x": fo._stage_point(parts)}

    def _result(self, problem: StandupProblem, sol: dict, stats: dict, wall: float, bounds, pv,
                evaluation: dict | None = None) -> StandupResult:
        """The result of one solver call (``ocp.outcome.solver_result``)."""
        return solver_result(self, problem, sol, stats, wall, bounds, pv, evaluation)

    def _nlp_violation(self, g, lbg, ubg, t_pts):
        """Worst violated NLP constraint row (``ocp.outcome.nlp_violation``)."""
        return nlp_violation(self, g, lbg, ubg, t_pts)

    @_leased
    def verify(self, problem: StandupProblem, res: StandupResult, refine: int = 10, dt: float = 0.001) -> dict:
        """Re-check the constraints on a grid ``refine`` x finer than the mesh (the transcription's own
        interpolants), and re-simulate: the pendulum's forward dynamics at 1 kHz driven by the baseline's
        PD + feed-forward tracking controller (``ocp/c/rollout.c``) with the solution as reference;
        report how far the simulated motion drifts from the plan.  (An open-loop re-simulation of
        an inverted pendulum diverges whatever the accuracy of the plan, so it measures nothing.)"""
        from .baseline import BaselineConfig
        from .rollout import run_rollout
        t_fine = np.linspace(0, res.duration, self.config.n_intervals * refine + 1)
        q, qd, a = interpolate_solution(res.t, res.q, res.qd, res.qdd, self.config.transcription, t_fine)
        seat = None
        if self.config.chair:
            sf = res.extra["seat_force"]
            seat = np.column_stack([np.interp(t_fine, res.t, sf[:, j]) for j in range(2)])
        fine = evaluate_trajectory(problem, t_fine, q, qd, a, self.config.kl_variant, seat=seat)
        if self.config.chair:       # the 1 kHz tracking re-simulation has no chair: not applicable
            return {"fine_grid_max_violation": fine.max_violation,
                    "fine_grid_worst": str(fine.worst()) if fine.worst() else "none", "fine_grid_kl": float(fine.kl),
                    "tracking_drift_max_deg": float("nan"), "tracking_drift_final_deg": float("nan"),
                    "tracking_max_abs_u": None}
        t_sim = np.arange(0.0, res.duration + dt / 2, dt)
        qs, qds, qdds = interpolate_solution(res.t, res.q, res.qd, res.qdd, self.config.transcription, t_sim)
        kp, kd = BaselineConfig().gains(problem.model)
        ro = run_rollout(problem.params, kp, kd, problem.q_start, np.zeros(problem.model.n),
                         relative_angles(qs), relative_angles(qds), relative_angles(qdds), dt, True, model=problem.model)
        drift = np.degrees(np.max(np.abs(relative_angles(ro.q) - relative_angles(qs)), axis=1)) \
            if ro.status == 0 else np.array([np.inf])
        return {"fine_grid_max_violation": fine.max_violation,
                "fine_grid_worst": str(fine.worst()) if fine.worst() else "none",
                "fine_grid_kl": float(fine.kl),
                "tracking_drift_max_deg": float(drift.max()), "tracking_drift_final_deg": float(drift[-1]),
                "tracking_max_abs_u": np.max(np.abs(ro.u), axis=0).tolist() if ro.status == 0 else None}
