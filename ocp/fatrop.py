"""The default OCP in stage-wise form for fatrop (a structure-exploiting interior-point solver),
the same problem as :class:`ocp.collocation.StandupOCP` solves with Ipopt (docs/solvers.md).

Only the default structure: trapezoidal, fixed time, no chair, not lifted, the reward KL (generalised
variant: a sum over the points) as the one objective term, no user constraints; with the riccati
backend also Hermite-Simpson (its stage-wise layout in ``ocp/stagewise_hs.py``).  The trapezoidal rule
couples q''_k and q''_k+1 in one interval, which fatrop's x_k+1 = F(x_k, u_k) cannot take directly,
so the stage state carries the acceleration: x_k = (theta_k, theta'_k, theta''_k), u_k = theta''_k+1,
and

    theta'_k+1 = theta'_k + h/2 (theta''_k + u_k),  theta_k+1 = theta_k + h/2 (theta'_k + theta'_k+1),
    theta''_k+1 = u_k,

the same equations as StandupOCP's trapezoidal rows.  The objective (the generalised KL is a sum
over the points; the jerk regularisation couples x_k and u_k only) and the path constraints
(torques, ZMP, contact) are stage-wise: one small SX function of (x_k, u_k) per stage
(:func:`stage_functions`), the NLP built from it in one of two forms:

``mapped``            an MX NLP over the stage function mapped over the N stages (plus the terminal
                      point); compiled (``compiled="yes"``), its derivative functions are written
                      from the stage function's own (``ocp/fatrop_lib.py``: 0.53 MB of C, 2-3 s to
                      compile, cached on disk); in CasADi's virtual machine it is slower than flat;
``flat``              the stage function inlined at every point: one SX NLP over all points, run by
                      CasADi's virtual machine (what :func:`fatrop_for` uses without a compiler).

The NLP parameters are the OCP's own (``StandupOCP.parameters``) plus the duration, so one build
serves every problem of the structure.
"""
from __future__ import annotations

import os
import time
from dataclasses import replace

import casadi as ca
import numpy as np

from .cache import compiler
from .collocation import StandupOCP, _leased, _own_copy
from .threads import BUILD_LOCK as _BUILD_LOCK, _call, on_threads
from .kl import trapezoid_weights
from .prepared import Limits, ProblemCache, ProblemData, ResultEvaluator
from .problem import ProblemError, StandupProblem
from .stagewise_hs import (hs_bounds, hs_midpoint_gradient, hs_multipliers, hs_ocp_parts, hs_stage_functions,
                           hs_stage_inputs, hs_stage_vector, point_terms, stage_symbols)
from .terms import RewardKL

__all__ = ["FatropOCP", "stage_functions", "supported", "fatrop_for", "solve_fatrop", "DEFAULT_OPTIONS", "WARM_OPTIONS",
           "BACKENDS", "RICCATI_OPTIONS"]

#: fatrop's options over its defaults (docs/solvers.md, "Options": what each bought)
DEFAULT_OPTIONS: dict = {"mu_init": 5e-3, "linsol_it_ref": False}
#: over those, for a re-solve from a previous solution
WARM_OPTIONS: dict = {"mu_init": 1e-7}
#: the stage-wise solvers FatropOCP drives: fatrop (CasADi's plugin) and the project's own
#: Riccati interior-point method (ocp/riccati.py)
BACKENDS = ("fatrop", "riccati")
#: the riccati backend's options over ocp.riccati.DEFAULT_OPTIONS (docs/solvers.md, "riccati")
RICCATI_OPTIONS: dict = {}
#: a sequenced cold solve (docs/solvers.md, "Mesh sequencing"): the coarse grid's tolerance (its solution
#: only starts the fine grid's solve), and the fine grid's warm start: its barrier parameter at the core's
#: floor mu_min (min(tol, 1e-4) / 10: the refined point is a converged point's), the start pushed into
#: the bounds as a warm start's (ocp.riccati.WARM_OPTIONS)
SEQUENCE_COARSE_TOL = 1e-4
#: ... and where the fine grid's tolerance is loose, the coarse grid's solve ends at the first point that
#: passes the core's acceptable test at this many times the fine tolerance (at most SEQUENCE_COARSE_ACCEPTABLE_MAX;
#: only when that is looser than its own tolerance): a fine solve to tol 1e-4 needs no tighter start
#: (docs/solvers.md, "Mesh sequencing": from 10 intervals at tol 1e-4, 6 coarse iterations instead of 13,
#: the fine grid's 4 unchanged)
SEQUENCE_COARSE_ACCEPTABLE = 100.0
SEQUENCE_COARSE_ACCEPTABLE_MAX = 0.1


def supported(ocp: StandupOCP, backend: str = "fatrop") -> str | None:
    """None when ``ocp``'s current structure is one FatropOCP takes with ``backend`` ("fatrop" or
    "riccati"), else what is not supported.  Hermite-Simpson: the riccati backend only
    (ocp/stagewise_hs.py), and only with a C compiler."""
    cfg = ocp.config
    why = []
    if cfg.transcription != "trapezoidal" and not (backend == "riccati" and cfg.transcription == "hermite_simpson"):
        why.append(f"transcription {cfg.transcription!r} (only 'trapezoidal'; 'hermite_simpson' riccati only)")
    elif cfg.transcription == "hermite_simpson" and compiler() is None:
        # riccati is compiled C and fatrop (its fallback without one) takes only the trapezoidal rule
        why.append("transcription 'hermite_simpson' without a C compiler (riccati is compiled C; fatrop, its "
                   "fallback, takes only 'trapezoidal')")
    if cfg.free_time:
        why.append("free time (only a fixed duration)")
    if cfg.chair:
        why.append("the chair model")
    if ocp._lifted:
        why.append("the lifted formulation (lifted=False; a model with COM offsets or inertias lifts by default)")
    kinds = tuple(type(t) for t in ocp._terms)
    if kinds != (RewardKL,):
        why.append("objective terms " + ", ".join(k.__name__ for k in kinds) + " (only RewardKL alone)")
    elif (ocp._terms[0].variant or cfg.kl_variant) != "generalised":
        why.append(f"KL variant {(ocp._terms[0].variant or cfg.kl_variant)!r} (only 'generalised': a sum over the points)")
    if ocp._constraints:
        why.append("path constraints " + ", ".join(c.name for c in ocp._constraints))
    return "; ".join(why) or None


def stage_functions(ocp: StandupOCP) -> tuple[ca.Function, ca.Function]:
    """(stage, terminal) SX functions of the default structure (Hermite-Simpson:
    :func:`ocp.stagewise_hs.hs_stage_functions`).

    stage(x (3n), u (n), pk (4), pg) -> (objective_k, gap_k (3n), path_k (n + 2)),
    terminal(x (3n), pk (4), pg) -> (objective_N, path_N (n + 2)),
    pk = (target_k, w_zmp_k, trapezoid weight_k, regularisation / ds_k) the point's numbers,
    pg = (model parameters, support (2), u_max (n), factor, KL weight, step h = duration / N) the problem's
    (the step, not the duration: the functions do not depend on N, so one compiled library serves every
    grid, the coarse one of a sequenced solve too).
    path_k = (joint torques u (n), x_zmp / 0.1 m, vertical ground force / weight), the rows of
    StandupOCP's torque, zmp and contact groups at point k."""
    if ocp.config.transcription == "hermite_simpson":
        return hs_stage_functions(ocp)
    model = ocp.model
    n = model.n
    x, u, pk, (pg, pm, sup, umax, half, wkl, h) = stage_symbols(ocp, n, 4)     # pg's last: the step h
    Lc = ca.DM(np.tril(np.ones((n, n))))
    th, thd, a = x[0:n], x[n:2 * n], x[2 * n:3 * n]
    point_kl, path = point_terms(model, th, thd, a, pk[0], pk[1], pk[2], pm, sup, umax, half)
    thd1 = thd + h / 2 * (a + u)
    gap = ca.vertcat(th + h / 2 * (thd + thd1), thd1, u)       # x_k+1 = gap(x_k, u_k)
    reg = pk[3] * ca.sumsqr(ca.mtimes(Lc, u - a))
    stage = ca.Function("fatrop_stage", [x, u, pk, pg], [wkl * point_kl + reg, gap, path],
                        ["x", "u", "pk", "pg"], ["obj", "gap", "path"])
    terminal = ca.Function("fatrop_terminal", [x, pk, pg], [wkl * point_kl, path], ["x", "pk", "pg"], ["obj", "path"])
    return stage, terminal


class FatropOCP:
    """fatrop on ``ocp``'s default-structure problem (see the module's docstring).

    ``form``: "mapped" or "flat" (default: mapped when compiled, else flat, the faster in the
    virtual machine); ``compiled``: "no" (CasADi's virtual machine), "yes"
    (the mapped NLP's functions compiled to C, cached on disk, :func:`ocp.fatrop_lib.compiled_library`;
    without a C compiler the virtual machine, ``library_note`` says why), "cached" (only if
    cached); ``options``: fatrop's own, over :data:`DEFAULT_OPTIONS`; ``structure``: "manual"
    (the stage dimensions given) or "auto" (CasADi detects them)."""

    def __init__(self, ocp: StandupOCP, options: dict | None = None, form: str | None = None,
                 compiled: str = "no", cache_dir=None, structure: str = "manual", backend: str = "fatrop"):
        why = supported(ocp, backend)
        if why:
            raise ProblemError(f"FatropOCP: not supported: {why}")
        if backend not in BACKENDS:
            raise ValueError(f"backend = {backend!r}: use one of {', '.join(map(repr, BACKENDS))}")
        self.backend = backend
        if backend == "riccati":
            self._init_riccati(ocp, options, cache_dir, build=compiled != "cached")
            return
        form = form or ("flat" if compiled == "no" else "mapped")
        if form not in ("mapped", "flat"):
            raise ValueError(f"form = {form!r}: use 'mapped' or 'flat'")
        if compiled not in ("no", "yes", "cached"):
            raise ValueError(f"compiled = {compiled!r}: use 'no', 'yes' or 'cached'")
        if structure not in ("manual", "auto"):
            raise ValueError(f"structure = {structure!r}: use 'manual' or 'auto'")
        t0 = time.perf_counter()
        cfg, n, N = self._bind(ocp)
        self._hs, self._nu, self._ng = False, n, n + 2
        stage, terminal = stage_functions(ocp)
        sym = ca.MX.sym if form == "mapped" else ca.SX.sym
        w, p = sym("w", N * 4 * n + 3 * n), sym("p", self._np_all)
        Xs, Us, PK, pg, XN = self._stage_inputs(w, p)
        if form == "mapped":
            from .fatrop_lib import TAG
            smap = stage.map(f"fatrop_stages_{TAG}", "serial", N, [3], [0])
            obj, gap, path = smap(Xs, Us, PK[:, :N], pg)
        else:
            outs = [stage(Xs[:, k], Us[:, k], PK[:, k], pg) for k in range(N)]
            obj = sum(o[0] for o in outs)
            gap, path = ca.horzcat(*[o[1] for o in outs]), ca.horzcat(*[o[2] for o in outs])
        objN, pathN = terminal(XN, PK[:, N], pg)
        X1 = ca.horzcat(Xs[:, 1:], XN)
        # per stage: the gap-closing rows x_k+1 - F(x_k, u_k), then the path rows; the last point's path rows
        g = ca.vertcat(ca.vec(ca.vertcat(X1 - gap, path)), pathN)
        self._nlp = {"x": w, "p": p, "f": obj + objN, "g": g}
        self._eq = np.r_[np.tile(np.r_[np.ones(3 * n), np.zeros(n + 2)], N), np.zeros(n + 2)].astype(bool)
        self.options = {"print_level": 0, "tol": cfg.tol, "max_iter": cfg.max_iter, **DEFAULT_OPTIONS, **(options or {})}
        if structure == "manual":
            self._opts = {"structure_detection": "manual", "N": N, "nx": [3 * n] * (N + 1), "nu": [n] * N + [0],
                          "ng": [n + 2] * (N + 1)}
        else:
            self._opts = {"structure_detection": "auto", "equality": self._eq.tolist()}
        self._opts.update({"print_time": False, "fatrop": self.options})
        self._library, self.library_note = None, "CasADi's virtual machine"
        if compiled != "no":
            if form != "mapped":
                raise ValueError("compiled: only the 'mapped' form is compiled (the flat one is megabytes of C)")
            from .fatrop_lib import compiled_library
            # a library removed since the cache's check: looked up (rebuilt) once more, else the virtual machine
            lib, note = self._load(lambda: compiled_library(self._nlp, stage, terminal, N, n, self._np_all,
                                                            self._stage_inputs, cache_dir, build=compiled == "yes"),
                                   "standup_fatrop", t0)
            if lib is not None:
                self.library_note = note
                return
            self._library, self.library_note = None, note
        self._ready("standup_fatrop", t0)

    def _bind(self, ocp: StandupOCP):
        """What both backends keep of ``ocp``: (its config, joints n, intervals N)."""
        self.ocp = ocp
        cfg = ocp.config
        n, N = ocp.model.n, cfg.n_intervals
        self._n, self._N, self._key = n, N, ocp._key
        self._np_all = ocp._np + 1
        return cfg, n, N

    def _load(self, build, name: str, t0: float):
        """(library, why) of ``build()`` (a compiled_library lookup) with this FatropOCP made ready on it
        (:meth:`_ready`; ``ocp.cache.loaded``: a library that does not load is looked up once more)."""
        from .cache import loaded

        def ready(lib):
            self._library = lib
            self._ready(name, t0)
            return lib
        return loaded(build, ready)

    def _lease(self, problem: StandupProblem):
        """The StandupOCP's lease on ``problem``'s structure (:meth:`StandupOCP._lease`; the methods marked
        ``_leased`` hold it)."""
        return self.ocp._lease(problem)

    def _ready(self, name: str, t0: float) -> None:
        """The solver instance, empty worker pool and warm state; the build time since ``t0``."""
        self.solver = self._make_solver(name)
        self._pool: list = []
        self._warm, self._warm_solver, self._evaluator = None, None, None
        self._coarse, self._coarse_note = None, None      # a sequenced cold solve's coarse-grid FatropOCP ...
        self._refined_solver = None                         # ... and the fine grid's solver from its solution
        self._refine_maps = None                            # (nc, the nodes' and the intervals' interpolation)
        # per problem content: parameters, bounds, riccati's prepared problem, the start (ocp/prepared.py)
        self._problems = ProblemCache(self._limits, self._problem_data, self.ocp.parameters)
        self.build_time = time.perf_counter() - t0

    def _init_riccati(self, ocp: StandupOCP, options, cache_dir, build: bool):
        """The riccati backend (ocp/riccati.py): the stage functions and the C core in one library
        (always compiled: it has no virtual-machine form); RuntimeError when there is none."""
        from . import riccati
        t0 = time.perf_counter()
        cfg, n, N = self._bind(ocp)
        # Hermite-Simpson (ocp/stagewise_hs.py): u_k = (theta''_k+1, theta''_m), the midpoint's rows in the stage's
        self._hs = cfg.transcription == "hermite_simpson"
        self._nu, self._ng = (2 * n, 3 * n + 4) if self._hs else (n, n + 2)
        stage, terminal = stage_functions(ocp)
        p, w = ca.SX.sym("p", self._np_all), ca.SX.sym("w", N * (3 * n + self._nu) + 3 * n)
        _, _, PK, pg, _ = self._stage_inputs(w, p)
        self._split = ca.Function("riccati_split", [p], [PK, pg])
        self._mid_grad = hs_midpoint_gradient(ocp) if self._hs else None
        self._pattern = riccati.gap_pattern(stage)
        self.options = {**riccati.DEFAULT_OPTIONS, "tol": cfg.tol, "max_iter": cfg.max_iter, **RICCATI_OPTIONS,
                        **(options or {})}
        # a library removed since the cache's check: looked up (rebuilt) once more
        lib, self.library_note = self._load(lambda: riccati.compiled_library(stage, terminal, cache_dir, build=build),
                                            "standup_riccati", t0)
        if lib is None:
            raise RuntimeError(f"riccati: no library ({self.library_note})")

    def _stage_inputs(self, w, p):
        """(Xs (3n, N), Us (n, N), PK (4, N + 1), pg, XN (3n)): the stage functions' inputs from the
        stage-wise variables w and the parameters p (StandupOCP's own, then the duration); Hermite-Simpson:
        :func:`ocp.stagewise_hs.hs_stage_inputs`."""
        if self._hs:
            return hs_stage_inputs(self.ocp, w, p)
        o, n, N = self.ocp, self._n, self._N
        cfg = o.config
        ds = np.diff(cfg.point_s())
        wq = trapezoid_weights(cfg.point_s())          # ocp.kl's weights over the points
        rs = np.r_[cfg.regularisation / ds, 0.0]
        ps = o._p_slices          # StandupOCP's parameter layout (RewardKL alone: one term weight)
        pg = ca.vertcat(p[ps["params"]], p[ps["support"]], p[ps["u_max"]], p[ps["factor"]], p[ps["term_weights"]],
                        p[o._np] / N)                 # the step h (stage_functions)
        PK = ca.vertcat(p[ps["target"]].T, p[ps["w_zmp"]].T, ca.DM(wq).T, ca.DM(rs).T)
        Z = ca.reshape(w[:N * 4 * n], 4 * n, N)
        return Z[:3 * n, :], Z[3 * n:, :], PK, pg, w[N * 4 * n:]

    def _make_solver(self, name: str, extra: dict | None = None):
        if self.backend == "riccati":       # extra: a warm start's options, over riccati's WARM_OPTIONS
            from . import riccati
            opts = dict(self.options) if extra is None else {**self.options, **riccati.WARM_OPTIONS, **extra}
            return riccati.RiccatiSolver(self._library, self._N, 3 * self._n, self._nu, self._ng, self._split, opts,
                                         warm=extra is not None, gap_pattern=self._pattern)
        opts = dict(self._opts)
        if extra:
            opts["fatrop"] = {**opts["fatrop"], **extra}
        return ca.nlpsol(name, "fatrop", str(self._library) if self._library else self._nlp, opts)

    # layouts ----------------------------------------------------------------------------------------
    def _stage_vector(self, xn, an, am=None) -> np.ndarray:
        """Stage-wise w = (x_0, u_0, ..., x_N-1, u_N-1, x_N) from StandupOCP's Xn (2n, N+1), An (n, N+1)
        (Hermite-Simpson: and Am (n, N))."""
        if self._hs:
            return hs_stage_vector(xn, an, am)
        N = self._N
        Z = np.vstack([xn[:, :N], an[:, :N], an[:, 1:]])
        return np.r_[Z.reshape(-1, order="F"), xn[:, N], an[:, N]]

    def _stage_point(self, parts: dict) -> np.ndarray:
        """Stage-wise w from StandupOCP's unpacked decision vector (its parts)."""
        return self._stage_vector(parts["Xn"], parts["An"], parts.get("Am"))

    def _ocp_parts(self, z, T: float) -> dict:
        """StandupOCP's parts {"Xn", "An"} (Hermite-Simpson: and "Xm", "Am") of a stage-wise vector."""
        if self._hs:
            return hs_ocp_parts(z, self._n, self._N, T)
        xn = self._from_stage(z)
        return {"Xn": xn[:2 * self._n], "An": xn[2 * self._n:]}

    def _from_stage(self, z) -> np.ndarray:
        """The node states (theta, theta', theta'') (3n, N + 1) of a trapezoidal stage-wise vector."""
        n, N = self._n, self._N
        Z = z[:N * 4 * n].reshape(4 * n, N, order="F")
        xn = np.column_stack([Z[:3 * n, :], z[N * 4 * n:]])
        return xn

    def bounds(self, problem: StandupProblem):
        """(lbx, ubx, lbg, ubg) of the stage-wise NLP: StandupOCP's own bounds, reordered."""
        return self._stage_bounds(problem, None)

    def _stage_bounds(self, problem: StandupProblem, ocp_bounds):
        """:meth:`bounds` from StandupOCP's bounds ``ocp_bounds`` (None: computed here)."""
        o = self.ocp
        if self._hs:
            return hs_bounds(o, problem)
        n, N = self._n, self._N
        lbx_o, ubx_o, lbg_o, ubg_o = o._bounds(problem) if ocp_bounds is None else ocp_bounds
        lo, hi = o._unpack(lbx_o)[0], o._unpack(ubx_o)[0]
        lbx, ubx = self._stage_vector(lo["Xn"], lo["An"]), self._stage_vector(hi["Xn"], hi["An"])
        sl = o._slices
        tq, zm, ct = (np.arange(sl[key].start, sl[key].stop) for key in ("torque", "zmp", "contact"))
        rows = np.column_stack([tq.reshape(N + 1, n), zm, ct])           # (N + 1, n + 2) row indices
        lbp, ubp = lbg_o[rows], ubg_o[rows]
        zeros = np.zeros((N, 3 * n))
        lbg = np.r_[np.hstack([zeros, lbp[:N]]).ravel(), lbp[N]]
        ubg = np.r_[np.hstack([zeros, ubp[:N]]).ravel(), ubp[N]]
        return lbx, ubx, lbg, ubg

    def _check(self, problem: StandupProblem):
        self.ocp._select(problem)
        if self.ocp._key != self._key:
            raise ProblemError("FatropOCP: the problem's model or terms differ from the structure this FatropOCP "
                               "was built for")

    def _limits(self, problem: StandupProblem, key) -> Limits:
        """What a solve of ``problem`` needs of its postures, limits and duration
        (:class:`ocp.prepared.Limits`, kept per :func:`ocp.problem.limits_key` by :attr:`_problems`);
        riccati's checks of the bounds run here (its errors)."""
        o = self.ocp
        ob = o._bounds(problem)
        bounds = self._stage_bounds(problem, ob)
        core = self.solver.prepare(*bounds) if self.backend == "riccati" else None

        def start():
            return self._stage_point(o._unpack(o.initial_guess(problem))[0])
        return Limits(key, problem.duration, ob, bounds, core, start)

    def _problem_data(self, limits: Limits, pv) -> ProblemData:
        """:class:`ocp.prepared.ProblemData` of ``limits`` and the NLP parameters ``pv`` (riccati: split)."""
        core = split = None
        if self.backend == "riccati":
            pvd = np.r_[pv, limits.duration]
            core = self.solver.prepare_parameters(limits.core, pvd)
            split = tuple(np.asarray(v) for v in self._split(pvd))
        return ProblemData(limits, pv, core, split)

    def _call(self, solver, x0, data: ProblemData, lam=None):
        if self.backend == "riccati":
            kw = dict(x0=x0, problem=data.core)
        else:
            lbx, ubx, lbg, ubg = data.bounds
            kw = dict(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=data.pvd)
        if lam is not None:
            kw.update(lam_x0=lam[0], lam_g0=lam[1])
        return _call(solver, kw)

    def _evaluate(self, w, data: ProblemData) -> dict:
        """:class:`ocp.prepared.ResultEvaluator`'s outputs at StandupOCP's ``w`` for ``data``'s problem."""
        if self._evaluator is None:
            with _BUILD_LOCK:
                if self._evaluator is None:
                    cfg = self.ocp.config
                    # compiled when the OCP's NLP is (its matrix graph: 40 KB of C); the scalar graph in the machine
                    self._evaluator = ResultEvaluator(self.ocp, compiled=isinstance(self.ocp._nlp["x"], ca.MX),
                                                      build=cfg.compiled == "yes", cache_dir=cfg.cache_dir)
        return self._evaluator(w, data.pv)

    def _out(self, data: ProblemData, sol, st, wall) -> dict:
        o = self.ocp
        z = sol["x"]
        w = o._pack(self._ocp_parts(z, data.duration), data.duration)
        ev = self._evaluate(w, data)
        kl = float(ev["diag"][0][0, 0])
        # evaluations of the objective, as Ipopt's n_call_nlp_f counts them: riccati's own counts (the
        # full evaluations and the line search's trials); fatrop through CasADi: its stats', else -1
        nfev = int(st["n_eval"] + st["n_eval_fg"]) if "n_eval" in st else int(st.get("n_call_nlp_f", -1))
        return {"w": w, "kl": kl, "objective": float(sol["f"][0]), "iterations": int(st.get("iter_count", -1)),
                "nfev": nfev, "core_time": float(st.get("t_total", st.get("t_wall_total", float("nan")))),
                "success": bool(st.get("success")), "status": st.get("return_status"), "wall_time": wall,
                "stage_point": {"x": z, "lam_x": sol["lam_x"], "lam_g": sol["lam_g"]},
                "evaluation": (data, ev)}

    def _evaluation(self, data: ProblemData, out: dict) -> dict:
        """The evaluation at ``out["w"]`` for ``data``'s problem: the one :meth:`_out` made when it was
        for this problem's content (the same data, or an equal key), else made now."""
        kept = out.get("evaluation")
        if kept is not None:
            if kept[0] is data:
                return kept[1]
            try:
                same = kept[0].limits.key == data.limits.key and np.array_equal(kept[0].pv, data.pv)
            except (TypeError, ValueError):        # a key that cannot be compared: evaluate again
                same = False
            if same:
                return kept[1]
        return self._evaluate(np.asarray(out["w"], dtype=float), data)

    @_leased
    def solve(self, problem: StandupProblem, initial_guess=None) -> dict:
        """Solve from the OCP's minimum-jerk guess (or ``initial_guess``, StandupOCP's packed layout):
        {"w" (StandupOCP's layout), "kl", "objective", "iterations", "success", "status",
        "wall_time", "core_time" (the C core's, riccati), "stage_point", "evaluation" (the problem's
        :class:`ocp.prepared.ProblemData` and :class:`ocp.prepared.ResultEvaluator`'s outputs at w, what
        :meth:`to_result` takes for a problem of that content)}; the KL evaluated by the OCP's own
        diagnostic function.  riccati, trapezoidal: by mesh sequencing when the OCP's
        ``coarse_intervals`` is not 0 (the guess solved on the coarse grid first, its primal-dual solution
        refined to this grid starts a warm solve; a failure on either grid falls back to the plain cold
        solve; "sequence" says what ran, "iterations" counts both grids')."""
        self._check(problem)
        t0 = time.perf_counter()
        data = self._problems.get(problem)
        parts = None
        if initial_guess is None:
            x0 = data.start()
        else:
            parts = self.ocp._unpack(self.ocp._point(initial_guess, "initial_guess"))[0]
            x0 = self._stage_point(parts)
        seq = self._sequenced(problem, data, [parts])
        if seq is not None and seq[0][0] is not None:
            sol, st = seq[0][0]
        else:
            sol, st, _ = self._call(self.solver, x0, data)
        out = self._out(data, sol, st, time.perf_counter() - t0)
        if seq is not None:
            self._with_sequence(out, seq[0][1])
        if out["success"]:
            self._warm = out["stage_point"]
        return out

    # mesh sequencing (riccati, trapezoidal) ----------------------------------------------------------
    def _coarse_solver(self, problem: StandupProblem):
        """The riccati FatropOCP of this structure on the coarse grid of a sequenced cold solve
        (``OCPConfig.coarse_intervals``; the same compiled library: the stage functions do not depend
        on N; this solver's riccati options, the tolerance at least SEQUENCE_COARSE_TOL), built on
        first use; None when cold solves are not sequenced (another backend, Hermite-Simpson,
        ``coarse_intervals`` 0, or no coarse solver: ``_coarse_note`` says why)."""
        cfg = self.ocp.config
        nc = cfg.coarse_intervals
        if self.backend != "riccati" or self._hs or not nc or self._coarse_note is not None:
            return None
        with _BUILD_LOCK:
            if self._coarse is None and self._coarse_note is None:
                tol = max(self.options["tol"], SEQUENCE_COARSE_TOL)
                ccfg = replace(cfg, n_intervals=nc, coarse_intervals=0, tol=tol)
                opts = {**self.options, "tol": tol}
                acc = min(SEQUENCE_COARSE_ACCEPTABLE * self.options["tol"], SEQUENCE_COARSE_ACCEPTABLE_MAX)
                if acc > tol and not self.options.get("acceptable_tol"):     # (a user's own acceptable test wins)
                    opts.update(acceptable_tol=acc, acceptable_iter=1)
                try:
                    oc = StandupOCP(ccfg, problem.model, problem.objective, problem.constraints)
                    self._coarse = FatropOCP(oc, options=opts, compiled=ccfg.compiled,
                                             cache_dir=ccfg.cache_dir, backend="riccati")
                except (RuntimeError, ProblemError) as exc:
                    self._coarse_note = f"no coarse grid: {exc}"
            return self._coarse

    def _sequenced(self, problem: StandupProblem, data: ProblemData, guesses: list, threads: int = 1):
        """Cold solves by mesh sequencing, one per guess (StandupOCP's unpacked guess, or None: the
        minimum-jerk guess; many: ``solve_batch`` on ``threads``): each solved on the coarse grid, its
        primal-dual solution refined to this grid (:meth:`_refine`) and solved from there with the warm
        options, the barrier parameter at its floor.  Per guess ((sol, stats) of this grid, or None when
        either grid failed, what ran); None when not sequenced (a record of why, when it was asked for
        and cannot be, in ``_coarse_note``)."""
        fc = self._coarse_solver(problem)
        if fc is None:
            if self._coarse_note is None:
                return None
            return [(None, {"intervals": self.ocp.config.coarse_intervals, "iterations": 0, "success": False, "nfev": 0,
                            "core_time": 0.0, "fallback": self._coarse_note}) for _ in guesses]
        dc = fc._problems.get(problem)
        s_f, s_c = self.ocp.config.point_s(), fc.ocp.config.point_s()
        x0s = [dc.start() if parts is None else
               fc._stage_vector(*(np.array([np.interp(s_c, s_f, r) for r in parts[k]]) for k in ("Xn", "An")))
               for parts in guesses]
        coarse = fc.solver.solve_batch(x0s, problem=dc.core, threads=threads)
        infos = [{"intervals": fc._N, "iterations": int(st["iter_count"]), "success": bool(st["success"]),
                  "nfev": int(st["n_eval"] + st["n_eval_fg"]), "core_time": float(st["t_total"])} for _, st in coarse]
        for (_, st), info in zip(coarse, infos):
            if not info["success"]:
                info["fallback"] = f"the coarse grid's solve: {st['return_status']}"
        ok = [k for k, info in enumerate(infos) if info["success"]]
        refined = [self._refine(coarse[k][0], fc._N) for k in ok]
        fine = self._refined().solve_batch([r[0] for r in refined], problem=data.core, threads=threads,
                                           lam_x0s=[r[1] for r in refined], lam_g0s=[r[2] for r in refined]) \
            if refined else []
        out = [(None, info) for info in infos]
        for k, (sol, st) in zip(ok, fine):
            info = infos[k]
            if st["success"]:
                out[k] = ((sol, st), info)
                continue
            info["fallback"] = f"the refined warm solve: {st['return_status']}"
            info["fine_iterations_failed"] = int(st["iter_count"])
            info["nfev"] += int(st["n_eval"] + st["n_eval_fg"])
            info["core_time"] += float(st["t_total"])
        return out

    def _refined(self):
        """The solver of the fine grid's solve from a refined point: the warm options, the barrier
        parameter starting at the core's floor (:func:`ocp.riccati.mu_floor`)."""
        with _BUILD_LOCK:
            if self._refined_solver is None:
                from .riccati import mu_floor
                self._refined_solver = self._make_solver("standup_riccati_refined", {"mu_init": mu_floor(self.options)})
            return self._refined_solver

    def _with_sequence(self, out: dict, info: dict) -> None:
        """A solve's output with what its sequencing ran: "sequence", and the iterations, evaluations and
        core time of both grids (a failed refined solve's too)."""
        out["sequence"] = info
        out["iterations"] += info["iterations"] + info.get("fine_iterations_failed", 0)
        out["nfev"] += info["nfev"]
        out["core_time"] += info["core_time"]

    def _refine(self, sol: dict, nc: int):
        """A coarse grid's (nc intervals) stage-wise primal-dual solution on this grid: the node states
        and the multipliers interpolated linearly in s (the gap rows' at the intervals' midpoints); the
        multipliers of rows and bounds that a point's weight scales (the path rows, the bounds, the
        acceleration rows u_k = theta''_k+1) scaled by the ratio of the steps.  (The gathers and the
        interpolation matrices are made once per nc: two products and six index operations a call.)"""
        if self._refine_maps is None or self._refine_maps[0] != nc:
            self._refine_maps = (nc, *self._refine_plan(nc))
        _, node_rows, mid_rows, nodes_map, mid_map, scale_nodes, scale_mid, pos = self._refine_maps
        zc, lxc, lgc = (np.asarray(sol[k], dtype=float) for k in ("x", "lam_x", "lam_g"))
        both = np.concatenate([zc, lxc, lgc])
        nodes = both[node_rows] @ nodes_map          # X (nx), LX (nx), Y (ng) rows at the fine nodes
        nodes /= scale_nodes
        mids = both[mid_rows] @ mid_map              # LU (n), L (nx) rows at the fine intervals' midpoints
        mids /= scale_mid
        z, lam_x, lam_g = np.empty(pos["nw"]), np.empty(pos["nw"]), np.empty(pos["nr"])
        nx, n = 3 * self._n, self._n
        X, LX, Y = nodes[:nx], nodes[nx:2 * nx], nodes[2 * nx:]
        z[pos["x"]] = X.ravel(order="F")
        z[pos["u"]] = X[2 * n:, 1:].ravel(order="F")
        lam_x[pos["x"]] = LX.ravel(order="F")
        lam_x[pos["u"]] = mids[:n].ravel(order="F")
        lam_g[pos["gap"]] = mids[n:].ravel(order="F")
        lam_g[pos["path"]] = Y.ravel(order="F")
        return z, lam_x, lam_g

    def _refine_plan(self, nc: int):
        """For :meth:`_refine` from nc coarse intervals: the rows of (coarse z, lam_x, lam_g) that are
        interpolated at the nodes and at the midpoints, the two interpolation matrices (coarse values
        (.., nc + 1) or (.., nc) @ map -> fine (.., N + 1) or (.., N)), the rows' divisors (the step ratio or 1) and
        where each interpolated row lands in the fine vectors."""
        n, N, ng = self._n, self._N, self._ng
        nx, nz, nr = 3 * n, 4 * n, 3 * n + ng
        r = N / nc
        nwc = nc * nz + nx
        s_c, s_f = np.linspace(0.0, 1.0, nc + 1), np.linspace(0.0, 1.0, N + 1)
        m_c, m_f = (s_c[:-1] + s_c[1:]) / 2, (s_f[:-1] + s_f[1:]) / 2
        nodes_map = np.array([np.interp(s_f, s_c, e) for e in np.eye(nc + 1)])
        mid_map = np.array([np.interp(m_f, m_c, e) for e in np.eye(nc)])
        k = np.arange(nc + 1)
        state = np.minimum(k, nc)[None, :] * nz + np.arange(nx)[:, None]          # x_k's rows in z / lam_x
        path = np.where(k < nc, k * nr + nx, nc * nr)[None, :] + np.arange(ng)[:, None]
        node_rows = np.vstack([state, nwc + state, 2 * nwc + path])                # X, LX, Y
        kc = np.arange(nc)
        mid_rows = np.vstack([nwc + kc[None, :] * nz + nx + np.arange(n)[:, None],  # LU (the controls' bounds)
                              2 * nwc + kc[None, :] * nr + np.arange(nx)[:, None]])  # L (the gap rows)
        scale_nodes = np.r_[np.ones(nx), np.full(nx, r), np.full(ng, r)][:, None]      # (divisors)
        scale_mid = np.r_[np.full(n, r), np.ones(2 * n), np.full(n, r)][:, None]
        kf = np.arange(N + 1)
        pos = {"nw": N * nz + nx, "nr": N * nr + ng,
               "x": (kf[None, :] * nz + np.arange(nx)[:, None]).ravel(order="F"),
               "u": (np.arange(N)[None, :] * nz + nx + np.arange(n)[:, None]).ravel(order="F"),
               "gap": (np.arange(N)[None, :] * nr + np.arange(nx)[:, None]).ravel(order="F"),
               "path": (np.where(kf < N, kf * nr + nx, N * nr)[None, :] + np.arange(ng)[:, None]).ravel(order="F")}
        return node_rows, mid_rows, nodes_map, mid_map, scale_nodes, scale_mid, pos

    @_leased
    def solve_warm(self, problem: StandupProblem, start: dict | None = None) -> dict:
        """Re-solve from a previous solution (``start``: a result's ``stage_point``; default this
        FatropOCP's last successful one), with fatrop's warm options (:data:`WARM_OPTIONS`; fatrop
        through CasADi takes no multipliers, only the primal point).  Falls back to a cold solve when
        there is no previous solution."""
        self._check(problem)
        start = self._warm if start is None else start
        if start is None:
            return self.solve(problem)
        t0 = time.perf_counter()
        with _BUILD_LOCK:
            if self._warm_solver is None:
                self._warm_solver = self._make_solver("standup_fatrop_warm", WARM_OPTIONS)
        solver, lam = self._warm_solver, None
        if self.backend == "riccati":
            # the primal-dual point when there is one; a primal point alone: the cold options from it
            if start.get("lam_x") is not None and start.get("lam_g") is not None:
                lam = (np.asarray(start["lam_x"], dtype=float), np.asarray(start["lam_g"], dtype=float))
            else:
                solver = self.solver
        data = self._problems.get(problem)
        sol, st, _ = self._call(solver, np.asarray(start["x"], dtype=float), data, lam)
        out = self._out(data, sol, st, time.perf_counter() - t0)
        if out["success"]:
            self._warm = out["stage_point"]
        return out

    def _fits(self, sp) -> bool:
        """``sp`` is a stage-wise point of this backend's layout ({"x", "lam_x", "lam_g", "backend"}, as a
        stage-wise result's ``extra["w"]["stage_point"]``): finite numbers of this solver's sizes."""
        if not isinstance(sp, dict) or sp.get("backend") != self.backend:
            return False
        nw = self._N * (3 * self._n + self._nu) + 3 * self._n
        nr = self._N * (3 * self._n + self._ng) + self._ng
        try:
            parts = [np.asarray(sp[k], dtype=float).ravel() for k in ("x", "lam_x", "lam_g")]
        except (KeyError, TypeError, ValueError):
            return False
        return ([a.size for a in parts] == [nw, nw, nr]) and all(bool(np.all(np.isfinite(a))) for a in parts)

    def _worker_solver(self, i: int):
        """Worker ``i``'s own solver instance (0: :attr:`solver`), built on first use in the caller's thread."""
        if i == 0:
            return self.solver
        while len(self._pool) < i:
            self._pool.append(self._make_solver(f"standup_fatrop_w{len(self._pool) + 1}"))
        return self._pool[i - 1]

    @_leased
    def solve_multistart(self, problem: StandupProblem, starts: int = 8, amplitude_deg: float = 20.0, seed: int = 0,
                         workers: int = 0) -> dict:
        """StandupOCP.solve_multistart's starting points (the minimum-jerk guess and ``starts - 1``
        seeded bumps, :meth:`StandupOCP.initial_guess`), solved on ``workers`` threads (0: one per CPU
        core, at most ``starts``; fatrop: CasADi releases the GIL in a call; riccati: one C call on
        pthreads, ``solve_batch``); the successful solution of lowest KL (else the first
        start's), with every start's outcome in ``"multistart"`` and the whole call's wall time."""
        if not (isinstance(starts, int) and starts >= 1):
            raise ValueError(f"starts = {starts!r}: need an integer >= 1")
        if not (isinstance(workers, int) and workers >= 0):
            raise ValueError(f"workers = {workers!r}: need an integer >= 0 (0: one per CPU core)")
        self._check(problem)
        t0 = time.perf_counter()
        o = self.ocp
        data = self._problems.get(problem)
        bumps = o.start_bumps(starts, amplitude_deg, seed)          # StandupOCP.solve_multistart's starts
        guesses = [o._unpack(o.initial_guess(problem, b))[0] for b in bumps]
        x0s = [self._stage_point(parts) for parts in guesses]
        workers = min(starts, workers or os.cpu_count() or 1)
        seq = None
        if self.backend == "riccati":
            # by mesh sequencing when asked (each start's coarse and refined solves, batched), else all starts in
            # one C call on pthreads (ocp.riccati.RiccatiSolver.solve_batch): no Python, no GIL between them;
            # each start's result is the one a single solve from it gives
            seq = self._sequenced(problem, data, [None if b is None else g for b, g in zip(bumps, guesses)],
                                  threads=workers)
            todo = [k for k in range(len(x0s)) if seq is None or seq[k][0] is None]
            plain = dict(zip(todo, self.solver.solve_batch([x0s[k] for k in todo], problem=data.core, threads=workers)))
            pairs = [plain[k] if k in plain else seq[k][0] for k in range(len(x0s))]
            raw = [(sol, st, st["t_total"]) for sol, st in pairs]
        else:
            solvers = [self._worker_solver(i) for i in range(workers)]
            raw = on_threads(lambda solver, x0: self._call(solver, x0, data), x0s, solvers)
        outs = [self._out(data, *r) for r in raw]
        if seq is not None:
            for r, (_, info) in zip(outs, seq):
                self._with_sequence(r, info)
        best_k = 0
        for k, r in enumerate(outs):
            if r["success"] and (not outs[best_k]["success"] or r["kl"] < outs[best_k]["kl"]):
                best_k = k
        best = dict(outs[best_k])
        n = o.model.n                                   # the entries StandupOCP.solve_multistart gives
        best["multistart"] = [{"start": k, "bump_deg": [0.0] * n if b is None else np.degrees(b).tolist(),
                               "success": r["success"], "kl": r["kl"], "objective": r["objective"],
                               "iterations": r["iterations"], "wall_time_s": r["wall_time"],
                               **({"sequence": r["sequence"]} if "sequence" in r else {})}
                              for k, (r, b) in enumerate(zip(outs, bumps))]
        best["multistart_best_start"], best["multistart_workers"] = best_k, workers
        best["wall_time"] = time.perf_counter() - t0
        if best["success"]:
            self._warm = best["stage_point"]
        return best

    # StandupOCP's result type --------------------------------------------------------------------
    def to_ocp_point(self, problem: StandupProblem, out: dict) -> dict:
        """StandupOCP's solver outputs {"x", "f", "g", "lam_x", "lam_g"} of a FatropOCP result: the
        decision vector and the OCP's own rows at it (evaluated), the multipliers mapped from the
        stage-wise rows (the theta row x_k+1 - F is the OCP's theta row plus h/2 its theta' row, so
        lam_theta' = lam_s,theta' + h/2 lam_s,theta; the torque, ZMP and contact rows are the
        same rows), so Ipopt can warm-start from it."""
        return self._ocp_point(self._problems.get(problem), out)

    def _ocp_point(self, data: ProblemData, out: dict) -> dict:
        o, n, N = self.ocp, self._n, self._N
        ev = self._evaluation(data, out)
        f, g = ev["f"], ev["g"]
        sp = out["stage_point"]
        if self._hs:
            PK, pg = data.split
            lam_x, lam_g = hs_multipliers(o, sp, data.duration, PK, pg, self._mid_grad, g.size)
            return {"x": out["w"], "f": f, "g": g, "lam_x": lam_x, "lam_g": lam_g}
        lxs = np.asarray(sp["lam_x"], dtype=float)
        lx = self._from_stage(lxs)
        # theta''_k+1 is both u_k and a part of x_k+1 (their gap row ties them): StandupOCP's bound multiplier
        # of theta''_k+1 is the sum of the two (the fixed last acceleration: u_N-1's and x_N's)
        an = lx[2 * n:].copy()
        an[:, 1:] += lxs[:N * 4 * n].reshape(4 * n, N, order="F")[3 * n:]
        lam_x = o._pack({"Xn": lx[:2 * n], "An": an}, 0.0)
        lg = np.asarray(sp["lam_g"], dtype=float)
        L = lg[:N * (4 * n + 2)].reshape(4 * n + 2, N, order="F")
        h = data.duration / N
        lam_th, lam_thd = L[:n], L[n:2 * n] + h / 2 * L[:n]
        lam_g = np.zeros(g.size)
        sl = o._slices
        dyn = np.vstack([lam_th, lam_thd])                     # (2n, N): the OCP's rows per interval
        lam_g[sl["dynamics"]] = dyn.reshape(-1, order="F")
        path = np.column_stack([L[3 * n:], lg[N * (4 * n + 2):]])          # (n + 2, N + 1)
        lam_g[sl["torque"]] = path[:n].reshape(-1, order="F")
        lam_g[sl["zmp"]] = path[n]
        lam_g[sl["contact"]] = path[n + 1]
        return {"x": out["w"], "f": f, "g": g, "lam_x": lam_x, "lam_g": lam_g}

    @_leased
    def to_result(self, problem: StandupProblem, out: dict, verify: bool = True):
        """A :class:`ocp.result.StandupResult` of a FatropOCP result, made by StandupOCP's own
        evaluation (constraints on the samples, KL, success = fatrop's and no violation > 1e-6);
        method "ocp_trapezoidal", ``extra["solver"] = "fatrop"``."""
        return self._to_result(problem, out, self._problems.get(problem), verify)

    def _to_result(self, problem: StandupProblem, out: dict, data: ProblemData, verify: bool):
        """:meth:`to_result` with ``problem``'s data at hand."""
        o = self.ocp
        sol = self._ocp_point(data, out)
        stats = {"success": out["success"], "return_status": str(out["status"]), "iter_count": out["iterations"],
                 "n_call_nlp_f": out.get("nfev", -1)}
        res = o._result(problem, sol, stats, out["wall_time"], data.ocp_bounds, data.pv,
                        evaluation=self._evaluation(data, out))
        res.extra.update({"solver": self.backend, "build_time_s": self.build_time, "library": self.library_note})
        # the stage-wise primal-dual point beside the OCP's (a warm start from this result's extra["w"] then
        # starts riccati from its own multipliers; Ipopt reads x, lam_x and lam_g only)
        res.extra["w"]["stage_point"] = {**_own_copy(out["stage_point"]), "backend": self.backend}   # not the warm state
        for key in ("multistart", "multistart_best_start", "multistart_workers", "sequence"):
            if key in out:
                res.extra[key] = out[key]
        res.extra["core_time_s"] = out.get("core_time", float("nan"))
        if verify:
            res.extra.update(o.verify(problem, res))
        return res


def fatrop_for(ocp: StandupOCP, problem: StandupProblem, backend: str = "fatrop") -> FatropOCP:
    """The FatropOCP of ``ocp``'s NLP for ``problem``'s structure and ``backend``, built on first use
    and kept (per OCP, structure and backend).  fatrop: compiled as ``ocp.config.compiled`` says
    ("no": the flat SX form in CasADi's virtual machine; "yes"/"cached": the mapped form's C library
    from the disk cache, the flat form when there is none).  riccati: its library (built on a miss
    unless ``compiled`` is "cached"); without one (no C compiler, a failed compile) fatrop serves
    instead and its ``library_note`` says why; for Hermite-Simpson, which fatrop does not take, that
    is a ProblemError saying why.  Raises ProblemError naming what is not supported.
    Kept on the OCP object (``ocp._fatrop_solvers``), so they live as long as it does."""
    if backend not in BACKENDS:
        raise ValueError(f"backend = {backend!r}: use one of {', '.join(map(repr, BACKENDS))}")
    with ocp._lease(problem):
        return _fatrop_for(ocp, problem, backend)


def _fatrop_for(ocp: StandupOCP, problem: StandupProblem, backend: str) -> FatropOCP:
    """:func:`fatrop_for` with ``problem``'s structure held."""
    kept = ocp.__dict__.setdefault("_fatrop_solvers", {})
    key = (backend, ocp._key)
    fo = kept.get(key)
    if fo is not None:
        return fo
    with _BUILD_LOCK:                       # one build, never two at once (CasADi's builds are not thread-safe)
        fo = kept.get(key)
        if fo is not None:
            return fo
        cfg = ocp.config
        fo, why = None, None
        if backend == "riccati":
            why = supported(ocp, "riccati")
            if why:
                raise ProblemError(f"FatropOCP: not supported: {why}")
            try:
                fo = FatropOCP(ocp, compiled=cfg.compiled, cache_dir=cfg.cache_dir, backend="riccati")
            except RuntimeError as exc:
                why = str(exc)
                if supported(ocp, "fatrop"):            # Hermite-Simpson: no fallback stage-wise solver
                    raise ProblemError(f"{why}: the {cfg.transcription!r} transcription has no other stage-wise "
                                       f"solver (use solver = 'ipopt')") from None
        if fo is None and cfg.compiled != "no":
            fo = FatropOCP(ocp, compiled=cfg.compiled, cache_dir=cfg.cache_dir)
            if fo._library is None:
                fo = None
        fo = fo or FatropOCP(ocp)
        if why:
            fo.library_note = f"{why}; fatrop instead ({fo.library_note})"
        kept[key] = fo
    return fo


def solve_fatrop(ocp: StandupOCP, problem: StandupProblem, warm_start: bool | dict = False, verify: bool = True,
                 initial_guess=None, multistart: int = 0, workers: int = 0, seed: int = 0,
                 amplitude_deg: float = 20.0, backend: str = "fatrop"):
    """``StandupOCP.solve`` (``multistart`` 0) or ``solve_multistart`` (``multistart`` starts) through
    a stage-wise solver (``backend``: "fatrop" or "riccati"), for the default structure
    (:func:`supported`): a StandupResult.  ``warm_start``: True, from the last solution of this
    OCP's stage-wise solver (riccati: its primal-dual point); or a result's ``extra["w"]`` (Ipopt's
    or a stage-wise solver's: its primal point only); ``initial_guess``: a packed decision vector as
    ``StandupOCP.initial_guess`` returns, for a cold solve."""
    from .collocation import precheck
    precheck(problem)
    with ocp._lease(problem):
        return _solve_stagewise(ocp, problem, backend, warm_start=warm_start, verify=verify,
                                initial_guess=initial_guess, multistart=multistart, workers=workers, seed=seed,
                                amplitude_deg=amplitude_deg)


def _solve_stagewise(ocp: StandupOCP, problem: StandupProblem, backend: str, warm_start: bool | dict = False,
                     verify: bool = True, initial_guess=None, multistart: int = 0, workers: int = 0, seed: int = 0,
                     amplitude_deg: float = 20.0):
    """:func:`solve_fatrop` for a problem already prechecked (StandupOCP.solve and solve_multistart check first)."""
    fo = fatrop_for(ocp, problem, backend)
    if multistart:
        out = fo.solve_multistart(problem, starts=multistart, amplitude_deg=amplitude_deg, workers=workers, seed=seed)
    elif isinstance(warm_start, dict):
        warm_start = ocp._warm_point(warm_start)
        sp = warm_start.get("stage_point")
        if fo._fits(sp):          # a stage-wise result's own point (riccati: with its multipliers)
            out = fo.solve_warm(problem, sp)
        else:                     # another solver's (Ipopt's): its primal point
            parts, _ = ocp._unpack(warm_start["x"])
            out = fo.solve_warm(problem, {"x": fo._stage_point(parts)})
    elif warm_start:
        out = fo.solve_warm(problem)
    else:
        out = fo.solve(problem, initial_guess=initial_guess)
    # the data the solve used (out["evaluation"]): no user code ran since, the problem is the one solved
    return fo._to_result(problem, out, out["evaluation"][0], verify)
