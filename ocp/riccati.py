"""The project's own interior-point solver for stage-wise NLPs: Ipopt's method (barrier, filter line
search, inertia correction) with its KKT systems solved by a Riccati recursion over the stages, in
C (``ocp/c/riccati_kkt.c``: the recursion; ``ocp/c/riccati_ip.c``: the method), compiled once with
the problem's stage functions into one library in the disk cache (``ocp/cache.py``).
docs/solvers.md, "riccati".

The NLP (:class:`ocp.fatrop.FatropOCP`'s stage-wise form, the same numbers fatrop gets)::

    min  sum_k f_k(x_k, u_k) + f_N(x_N)
    s.t. x_k+1 = F_k(x_k, u_k),  lbg <= g_k(x_k, u_k) <= ubg,  lbg <= g_N(x_N) <= ubg,  lbz <= z <= ubz

with f, F, g given as SX functions of one stage (``stage(x, u, pk, pg) -> (f, F, g)``,
``terminal(x, pk, pg) -> (f, g)``); ``pk`` a stage's own numbers (a column of ``PK``), ``pg`` the
problem's.  Fixed variables (``lbz == ubz``) are held; of x_0 and the controls inside the recursion,
of a later state (the terminal posture) by a Schur complement.

:class:`RiccatiSolver` is called like a CasADi ``nlpsol`` (``solver(x0=..., lbx=..., ubx=..., lbg=...,
ubg=..., p=..., lam_x0=..., lam_g0=...)`` -> ``{"x", "f", "g", "lam_x", "lam_g"}``, ``solver.stats()``)
with fatrop's row layout (per stage the gap rows x_k+1 - F_k, then the path rows; the last point's
path rows), so :class:`ocp.fatrop.FatropOCP` drives either solver.  Unlike fatrop through CasADi it
takes the multipliers of a previous solution (a warm start of the primal-dual point).  The call
releases the GIL (ctypes), so solver instances run in parallel threads.
"""
from __future__ import annotations

import ctypes
import hashlib
import numbers
import os
import re
import threading
from pathlib import Path

import casadi as ca
import numpy as np

from .fatrop_lib import _Generator as _FunctionsGenerator

__all__ = ["RiccatiSolver", "Prepared", "stage_ip_functions", "gap_pattern", "check_options", "compiled_library",
           "DEFAULT_OPTIONS", "WARM_OPTIONS", "STATUS", "CORE", "MAX_NZ", "check_stage_size"]

#: the solver's C core, appended in this order to the generated stage functions: the linear algebra
#: (the recursion, its solves, the Schur rows), then the interior-point method
CORE = tuple(Path(__file__).resolve().parent / "c" / name for name in ("riccati_kkt.c", "riccati_ip.c"))
#: -O2: the core's loops are the hot path (the generated stage functions compile as fast at -O1 or -O2)
FLAGS = ("-O2", "-fPIC", "-shared", "-pthread")

#: options (names as Ipopt's where they mean the same): tol, max_iter, mu_init, bound_push (the
#: start pushed into the bounds), mult_bound_push (a warm start's bound multipliers at least this),
#: acceptable_tol / acceptable_iter (0: off), mu_min (0: min(tol, 1e-4) / 10, 1e-4 the convergence test's
#: absolute bound on the complementarity, Ipopt's compl_inf_tol)
DEFAULT_OPTIONS: dict = {"tol": 1e-8, "max_iter": 3000, "mu_init": 0.1, "bound_push": 1e-2, "mult_bound_push": 1e-8,
                         "acceptable_tol": 0.0, "acceptable_iter": 0, "mu_min": 0.0, "fixed_penalty": 1e4,
                         "mu_linear_decrease_factor": 0.2, "mu_superlinear_decrease_power": 1.5,
                         "bound_relax_factor": 1e-8}
#: over those, for a re-solve from a previous primal-dual solution
WARM_OPTIONS: dict = {"mu_init": 1e-7, "bound_push": 1e-8}
#: the convergence test's absolute bound on the complementarity (Ipopt's compl_inf_tol; SIP_COMPL_TOL in
#: ocp/c/riccati_ip.c)
COMPL_TOL = 1e-4
#: the largest stage (nx + nu) the C core takes: its SIP_MAX_NZ (ocp/c/riccati_kkt.c), read from there
MAX_NZ = int(re.search(r"#define SIP_MAX_NZ (\d+)", CORE[0].read_text()).group(1))


def check_stage_size(nx: int, nu: int) -> None:
    """ValueError when a stage of nx states and nu controls is over the C core's limit (MAX_NZ), before
    anything is compiled (the core would refuse every solve)."""
    if nx + nu > MAX_NZ:
        raise ValueError(f"riccati: a stage of nx + nu = {nx} + {nu} = {nx + nu} variables: the C core takes at "
                         f"most {MAX_NZ} (SIP_MAX_NZ, ocp/c/riccati_kkt.c); use Ipopt for this problem")


def mu_floor(options: dict) -> float:
    """The barrier parameter's floor of the C core for ``options`` (riccati_ip.c's mu_min): the given
    mu_min, else min(tol, COMPL_TOL) / 10, at least 1e-11; below tol 1e-10 Ipopt's tol / 22."""
    tol = options["tol"]
    return options.get("mu_min") or (max(min(tol, COMPL_TOL) / 10, 1e-11) if tol >= 1e-10 else 0.5 * tol / 11)

_OPT_ORDER = ("tol", "max_iter", "mu_init", "bound_push", "warm", "mult_bound_push", "fixed_penalty", "acceptable_tol",
              "acceptable_iter", "mu_min", "mu_linear_decrease_factor", "mu_superlinear_decrease_power",
              "bound_relax_factor")
_STATS = ("iter_count", "status", "objective", "inf_pr", "inf_du", "complementarity", "mu", "regularisation",
          "t_eval", "t_total", "n_regularised", "n_soc", "fixed_residual", "alpha_at_failure",
          "t_factor", "t_schur", "t_solve", "t_line_search", "n_eval", "n_eval_fg", "n_eval_hess",
          "n_restarts", "n_restoration")
#: the C core's status codes
STATUS = {0: "Solve_Succeeded", 1: "Maximum_Iterations_Exceeded", 2: "Line_Search_Failed (no acceptable step "
          "was found from a point that meets the constraints to tol, where no feasibility restoration runs: the "
          "problem may be feasible (try another start or mu_init 1))", 3: "Fixed_Variable_Unreachable (a fixed state cannot be met "
          "from the others: infeasible)", 4: "Invalid_Number_Detected (an evaluation gave NaN or inf)",
          5: "Invalid_Input (a bound is NaN, or a lower bound above its upper one, or inconsistent dimensions)",
          6: "Out_Of_Memory", 7: "Regularisation_Failed (the Hessian could not be made positive definite)",
          8: "Solved_To_Acceptable_Level",
          9: "Diverging_Iterates (a variable passed 1e20 in magnitude: the problem may be unbounded)",
          10: "Numerical_Error (a number the solver computed became NaN or inf; every evaluation was finite)",
          11: "Restoration_Failed (the feasibility restoration phase found no point the filter accepts: it ended "
          "at a local minimum of the constraint violation, or its line search failed: locally infeasible; "
          "worst_row names the row furthest from its bounds)"}   # success, as CasADi counts Ipopt's (docs/solvers.md, "Endings")


def stage_ip_functions(stage: ca.Function, terminal: ca.Function) -> list[ca.Function]:
    """The six SX functions the C core calls, by its names (dense outputs, column-major):
    sip_stage_eval (x, u, pk, pg) -> (f, grad f, F, dF/dz, g, dg/dz); sip_stage_fg -> (f, F, g);
    sip_stage_hess (x, u, pk, pg, sigma, lam_F, y) -> the Hessian of sigma f + lam_F . F + y . g in z = (x, u);
    and the terminal point's: sip_term_eval (x, pk, pg) -> (f, grad, g, dg/dx), sip_term_fg, sip_term_hess."""
    nx, nu = stage.size1_in(0), stage.size1_in(1)
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    pk, pg = ca.SX.sym("pk", stage.size1_in(2)), ca.SX.sym("pg", stage.size1_in(3))
    obj, gap, path = stage(x, u, pk, pg)
    ng = path.numel()
    z = ca.vertcat(x, u)
    sig, lF, y = ca.SX.sym("sigma"), ca.SX.sym("lam_F", nx), ca.SX.sym("y", ng)
    d = ca.densify
    lag = sig * obj + ca.dot(lF, gap) + ca.dot(y, path)
    fns = [ca.Function("sip_stage_eval", [x, u, pk, pg], [obj, d(ca.gradient(obj, z)), gap, d(ca.jacobian(gap, z)), path,
                                                          d(ca.jacobian(path, z))]),
           ca.Function("sip_stage_fg", [x, u, pk, pg], [obj, gap, path]),
           ca.Function("sip_stage_hess", [x, u, pk, pg, sig, lF, y], [d(ca.hessian(lag, z)[0])])]
    objN, pathN = terminal(x, pk, pg)
    if pathN.numel() != ng:
        raise ValueError(f"riccati: the terminal point has {pathN.numel()} path rows, a stage {ng}: they must match")
    lagN = sig * objN + ca.dot(y, pathN)
    fns += [ca.Function("sip_term_eval", [x, pk, pg], [objN, d(ca.gradient(objN, x)), pathN, d(ca.jacobian(pathN, x))]),
            ca.Function("sip_term_fg", [x, pk, pg], [objN, pathN]),
            ca.Function("sip_term_hess", [x, pk, pg, sig, y], [d(ca.hessian(lagN, x)[0])])]
    return fns


def gap_pattern(stage: ca.Function) -> np.ndarray:
    """The structural pattern of the gap's Jacobian dF/d(x, u) of ``stage`` (nx x nz, 0/1)."""
    x, u = ca.SX.sym("x", stage.size1_in(0)), ca.SX.sym("u", stage.size1_in(1))
    pk, pg = ca.SX.sym("pk", stage.size1_in(2)), ca.SX.sym("pg", stage.size1_in(3))
    gap = stage(x, u, pk, pg)[1]
    sp = ca.jacobian(gap, ca.vertcat(x, u)).sparsity()
    return _pattern(sp)


def _pattern(sp: ca.Sparsity) -> np.ndarray:
    out = np.zeros((sp.size1(), sp.size2()))
    rows, cols = sp.get_triplet()
    out[rows, cols] = 1.0
    return out


class _Generator(_FunctionsGenerator):
    """What ``ocp.cache.compiled_library`` calls on a miss: the stage functions' C, then the core's."""

    def generate_dependencies(self, filename: str) -> None:
        super().generate_dependencies(filename)
        with open(filename, "a") as fh:
            for path in CORE:
                fh.write(f"\n/* ---- ocp/c/{path.name} ---- */\n")
                fh.write(path.read_text())


def compiled_library(stage: ca.Function, terminal: ca.Function, folder=None, build: bool = True):
    """(path of the library of the stage functions and the C core, or None; what happened), through
    ``ocp.cache`` (folder, locking, atomic writes; no compiler or a failed compile: None and why).
    Key: the six functions (serialised) and the core's source."""
    from .cache import cache_dir, compiled_library as cached
    check_stage_size(stage.size1_in(0), stage.size1_in(1))
    fns = stage_ip_functions(stage, terminal)
    parts = [f.serialize() for f in fns] + [hashlib.sha256(p.read_bytes()).hexdigest() for p in CORE] + ["riccati_ip"]
    return cached(None, cache_dir(folder), build=build, make_solver=lambda: _Generator(fns), key_parts=parts,
                  flags=FLAGS)


class RiccatiSolver:
    """The C core on one stage-wise NLP structure, called like a CasADi nlpsol (module docstring).
    ``gap_pattern``: the structural nonzeros of dF/dz (nx x nz, :func:`gap_pattern`) for the
    recursion's sparse products; default dense.

    ``library``: :func:`compiled_library`'s path; ``N``, ``nx``, ``nu``, ``ng``: stages, state,
    control, path rows per point; ``split(p) -> (PK (npk, N + 1), pg)``: a Function of the NLP
    parameter vector; ``options``: over :data:`DEFAULT_OPTIONS` (``warm``: take ``lam_x0``/``lam_g0``)."""

    def __init__(self, library, N: int, nx: int, nu: int, ng: int, split: ca.Function, options: dict | None = None,
                 warm: bool = False, gap_pattern=None):
        if not (isinstance(N, numbers.Integral) and not isinstance(N, bool) and 1 <= N <= 10_000_000):
            raise ValueError(f"riccati: N = {N!r}: need an integer in [1, 1e7]")
        N = int(N)
        check_stage_size(nx, nu)
        self.options = check_options({**DEFAULT_OPTIONS, **(options or {})})
        self.warm = bool(warm)
        self._lib = ctypes.CDLL(str(library))
        fn = self._lib.sip_solve
        dp = ctypes.c_void_p                     # double *: the arrays' addresses (_ptr), the arrays kept alive by the caller
        fn.argtypes = [ctypes.POINTER(ctypes.c_int)] + [dp] * 14
        fn.restype = ctypes.c_int
        self._fn = fn
        batch = self._lib.sip_solve_batch
        batch.argtypes = [ctypes.POINTER(ctypes.c_int)] + [dp] * 7 + [ctypes.c_int, ctypes.c_int] + [dp] * 7
        batch.restype = ctypes.c_int
        self._batch = batch
        self.N, self.nx, self.nu, self.ng = N, nx, nu, ng
        self.npk, self.npg = split.size1_out(0), split.numel_out(1)
        self._check_library(N)
        if split.size2_out(0) != N + 1 or split.n_out() != 2:
            raise ValueError(f"riccati: split must give (PK ({self.npk} x {N + 1}), pg): it gives PK "
                             f"{split.size1_out(0)} x {split.size2_out(0)} for N = {N} stages")
        self._split, self._n_p = split, split.size1_in(0)
        self._dims = (ctypes.c_int * 7)(N, nx, nu, ng, ng, self.npk, self.npg)
        self.nw = N * (nx + nu) + nx
        self.nr = N * (nx + ng) + ng
        rows = np.arange(self.nr)
        self._gap_rows = np.concatenate([k * (nx + ng) + np.arange(nx) for k in range(N)])
        self._path_rows = np.setdiff1d(rows, self._gap_rows)
        self._local = threading.local()          # stats(): the calling thread's last call's (threads share a solver)
        # the gap Jacobian's structural pattern (nx x nz, column-major), the same at every stage; dense if not given
        jm = np.ones((nx, nx + nu)) if gap_pattern is None else np.asarray(gap_pattern, dtype=float)
        if jm.shape != (nx, nx + nu) or not np.all(np.isfinite(jm)):
            raise ValueError(f"riccati: gap_pattern has shape {jm.shape}, need ({nx}, {nx + nu}) finite numbers "
                             f"(dF/d(x, u)'s structural nonzeros: gap_pattern(stage))")
        self._jmask = np.ascontiguousarray(jm.reshape(-1, order="F"))

    def _check_library(self, N: int) -> None:
        """ValueError when the dimensions given are not the library's (its stage functions' own)."""
        lib = self._lib
        have = {}
        for name, fn, i, out in (("nx", "sip_stage_eval_sparsity_in", 0, 0), ("nu", "sip_stage_eval_sparsity_in", 1, 0),
                                 ("npk", "sip_stage_eval_sparsity_in", 2, 0), ("npg", "sip_stage_eval_sparsity_in", 3, 0),
                                 ("ng", "sip_stage_eval_sparsity_out", 4, 1)):
            f = getattr(lib, fn)
            f.restype = ctypes.POINTER(ctypes.c_longlong)
            f.argtypes = [ctypes.c_longlong]
            sp = f(i)
            have[name] = int(sp[0]) * int(sp[1])
        want = {"nx": self.nx, "nu": self.nu, "npk": self.npk, "npg": self.npg, "ng": self.ng}
        bad = [f"{k} = {want[k]} (the library's: {have[k]})" for k in want if want[k] != have[k]]
        if bad:
            raise ValueError("riccati: dimensions not the library's stage functions': " + ", ".join(bad))

    def _opts(self) -> np.ndarray:
        o = dict(self.options, warm=1.0 if self.warm else 0.0)
        return np.array([float(o[k]) for k in _OPT_ORDER])

    def prepare(self, lbx=None, ubx=None, lbg=None, ubg=None, p=None) -> "Prepared":
        """The problem's arrays checked, split and laid out for the C core once (:class:`Prepared`,
        read-only): pass it as ``problem=`` to :meth:`__call__` or :meth:`solve_batch` (of any solver
        of these dimensions) instead of ``lbx, ubx, lbg, ubg, p`` to solve it again without the
        checks, the split of ``p`` and the copies.  The same errors as a call with those arrays."""
        return Prepared(self._problem(lbx, ubx, lbg, ubg, p), self._shape())

    def prepare_parameters(self, prepared: "Prepared", p) -> "Prepared":
        """``prepared``'s bounds (checked when it was made) with the NLP parameters ``p`` split: a new
        :class:`Prepared` sharing the bounds' arrays (a new target without the bounds' checks again)."""
        prepared = self._prepared(prepared, None, None, None, None, None)
        return Prepared(self._split_p(p), self._shape(), bounds_of=prepared)

    def _split_p(self, p) -> tuple:
        """(PK column-major, pg) of the parameter vector ``p`` (the split Function)."""
        PK, pg = self._split(_vector_or(p, self._split.size1_in(0), 0.0, "p"))
        return np.asarray(PK, dtype=float).reshape(-1, order="F"), np.asarray(pg, dtype=float).ravel()

    def _shape(self) -> tuple:
        return (self.N, self.nx, self.nu, self.ng, self.npk, self.npg)

    def _prepared(self, problem, lbx, ubx, lbg, ubg, p) -> "Prepared":
        """``problem`` (a :class:`Prepared` of this solver's dimensions), or the arrays prepared now."""
        if problem is None:
            return self.prepare(lbx, ubx, lbg, ubg, p)
        if not isinstance(problem, Prepared):
            raise TypeError(f"riccati: problem = {type(problem).__name__}: need RiccatiSolver.prepare's result")
        if any(v is not None for v in (lbx, ubx, lbg, ubg, p)):
            raise ValueError("riccati: give either problem (prepared) or lbx, ubx, lbg, ubg, p, not both")
        if problem.shape != self._shape():
            raise ValueError(f"riccati: the prepared problem is of dimensions (N, nx, nu, ng, npk, npg) = "
                             f"{problem.shape}, this solver's are {self._shape()}")
        return problem

    def _problem(self, lbx, ubx, lbg, ubg, p) -> list:
        """The C core's problem arrays (PK, pg, lbz, ubz, lbp, ubp), checked."""
        nw, nr = self.nw, self.nr
        lbz, ubz = _vector_or(lbx, nw, -np.inf, "lbx"), _vector_or(ubx, nw, np.inf, "ubx")
        # left out: the gap rows 0 (equalities), the path rows free (-inf, inf), as nlpsol leaves its rows
        gr = self._gap_rows
        lg = _vector(lbg, nr, "lbg") if lbg is not None else _free_rows(nr, gr, -np.inf)
        ug = _vector(ubg, nr, "ubg") if ubg is not None else _free_rows(nr, gr, np.inf)
        if np.any(lg[gr] != 0) or np.any(ug[gr] != 0):
            raise ValueError("riccati: the gap rows x_k+1 - F_k are equalities (bounds 0, 0)")
        pr = self._path_rows
        lbp, ubp = lg[pr], ug[pr]
        self._check_bounds(lbz, ubz, lbp, ubp)
        PK, pg = self._split_p(p)
        return [np.ascontiguousarray(a, dtype=float) for a in (PK, pg, lbz, ubz, lbp, ubp)]

    def _start(self, x0, lam_x0, lam_g0):
        """(z, lam, y, lam_z) of a starting point: the multipliers when warm and given, else zeros."""
        nw, nr = self.nw, self.nr
        z = np.array(_vector_or(x0, nw, 0.0, "x0"), dtype=float)
        bad = np.flatnonzero(~np.isfinite(z))
        if bad.size:
            raise ValueError(f"riccati: x0 has {z[bad[0]]} at {bad[0]} ({self.where(bad[0])}): need finite numbers")
        lam, y, lz = np.zeros(self.N * self.nx), np.zeros(self._path_rows.size), np.zeros(nw)
        if self.warm and (lam_x0 is not None or lam_g0 is not None):   # one left out: zeros (as nlpsol)
            lgv = _vector_or(lam_g0, nr, 0.0, "lam_g0")
            for what, v in (("lam_g0", lgv), ("lam_x0", np.asarray(0.0 if lam_x0 is None else lam_x0, dtype=float).ravel())):
                if not np.all(np.isfinite(v)):
                    raise ValueError(f"riccati: {what} has {np.sum(~np.isfinite(v))} non-finite numbers (a warm "
                                     f"start's multipliers must be finite)")
            lam = -lgv[self._gap_rows]                 # CasADi's rows are x_k+1 - F_k, the core's F_k - x_k+1
            y = lgv[self._path_rows]
            lz = np.array(_vector_or(lam_x0, nw, 0.0, "lam_x0"), dtype=float)
        return z, lam, y, lz

    def _finish(self, z, lam, y, lz, gout, stats, prob: "Prepared | None" = None) -> tuple[dict, dict]:
        st = dict(zip(_STATS, np.asarray(stats).tolist()))
        code = int(st["status"])
        st.update(iter_count=int(st["iter_count"]), status_code=code, return_status=STATUS.get(code, f"status {code}"),
                  success=code in (0, 8), t_wall_total=st["t_total"], t_wall_evaluations=st["t_eval"])
        if not st["success"] and prob is not None:
            st["worst_row"] = self.worst_row(gout, prob)
        # CasADi's row order: per stage the gap rows (the core's lam, negated), then the path rows; the last
        # point's path rows (the same as lam_g[gap_rows] = -lam, lam_g[path_rows] = y, without index arrays)
        N, nx, ng = self.N, self.nx, self.ng
        lam_g = np.empty(self.nr)
        blocks = lam_g[:N * (nx + ng)].reshape(N, nx + ng)
        np.negative(lam.reshape(N, nx), out=blocks[:, :nx])
        blocks[:, nx:] = y[:N * ng].reshape(N, ng)
        lam_g[N * (nx + ng):] = y[N * ng:]
        return ({"x": z, "f": np.array([st["objective"]]), "g": gout, "lam_x": lz, "lam_g": lam_g,
                 "lam_p": np.zeros(self._n_p)}, st)

    def __call__(self, x0=None, lbx=None, ubx=None, lbg=None, ubg=None, p=None, lam_x0=None, lam_g0=None,
                 problem: "Prepared | None" = None) -> dict:
        """Solve from ``x0`` (``problem``: :meth:`prepare`'s result instead of lbx, ubx, lbg, ubg, p)."""
        prob = self._prepared(problem, lbx, ubx, lbg, ubg, p)
        z, lam, y, lz = (np.ascontiguousarray(a) for a in self._start(x0, lam_x0, lam_g0))
        gout, stats, opts = np.zeros(self.nr), np.zeros(len(_STATS)), self._opts()   # (alive through the call)
        self._fn(self._dims, _ptr(self._jmask), *prob.pointers, _ptr(z), _ptr(lam), _ptr(y), _ptr(lz),
                 _ptr(gout), _ptr(opts), _ptr(stats))
        sol, self._local.stats = self._finish(z, lam, y, lz, gout, stats, prob)
        return sol

    def solve_batch(self, x0s, lbx=None, ubx=None, lbg=None, ubg=None, p=None, threads: int = 0,
                    lam_x0s=None, lam_g0s=None, problem: "Prepared | None" = None) -> list[tuple[dict, dict]]:
        """One problem from several starting points, solved in one C call on ``threads`` threads (0:
        one per CPU core; at most one per start): [(solution, stats)] in the starts' order, each what
        :meth:`__call__` returns for that start alone.  No Python runs while they solve.
        ``problem``: :meth:`prepare`'s result instead of lbx, ubx, lbg, ubg, p."""
        if not (isinstance(threads, int) and threads >= 0):
            raise ValueError(f"threads = {threads!r}: need an integer >= 0 (0: one per CPU core)")
        x0s = list(x0s)
        n = len(x0s)
        if n == 0:
            return []
        prob = self._prepared(problem, lbx, ubx, lbg, ubg, p)
        starts = [self._start(x0, None if lam_x0s is None else lam_x0s[i], None if lam_g0s is None else lam_g0s[i])
                  for i, x0 in enumerate(x0s)]
        Z, L, Y, LZ = (np.ascontiguousarray(np.concatenate([s[j] for s in starts])) for j in range(4))
        G, ST, opts = np.zeros(n * self.nr), np.zeros(n * len(_STATS)), self._opts()   # (alive through the call)
        threads = min(n, threads or os.cpu_count() or 1)
        self._batch(self._dims, _ptr(self._jmask), *prob.pointers, ctypes.c_int(n), ctypes.c_int(threads),
                    _ptr(Z), _ptr(L), _ptr(Y), _ptr(LZ), _ptr(G), _ptr(opts), _ptr(ST))
        nw, nl, ny, nr, ns = self.nw, L.size // n, Y.size // n, self.nr, len(_STATS)
        out = [self._finish(Z[i * nw:(i + 1) * nw], L[i * nl:(i + 1) * nl], Y[i * ny:(i + 1) * ny],
                            LZ[i * nw:(i + 1) * nw], G[i * nr:(i + 1) * nr], ST[i * ns:(i + 1) * ns], prob)
               for i in range(n)]
        self._local.stats = out[-1][1]
        return out

    def worst_row(self, g, problem: "Prepared", tol: float = 1e-6) -> str:
        """The row of the constraints ``g`` (CasADi's layout: per stage the gap rows x_k+1 - F_k, then the
        path rows; the last point's path rows) furthest from its bounds in ``problem``, in words (what a
        failed solve's stats give as "worst_row"); or that every row holds to ``tol``."""
        g = np.asarray(g, dtype=float).ravel()
        gap, path = g[self._gap_rows], g[self._path_rows]
        lbp, ubp = problem.arrays[4], problem.arrays[5]
        with np.errstate(invalid="ignore"):
            exc = np.maximum(lbp - path, path - ubp)
        exc = np.where(np.isnan(path), np.inf, exc)
        agap = np.where(np.isnan(gap), np.inf, np.abs(gap))
        jg = int(np.argmax(agap)) if agap.size else -1
        jp = int(np.argmax(exc)) if exc.size else -1
        worst_gap = agap[jg] if jg >= 0 else 0.0
        worst_path = exc[jp] if jp >= 0 else 0.0
        if not (max(worst_gap, worst_path) > tol):
            return (f"every row holds to {tol:g} at the last point: not an infeasibility of the rows (the "
                    "objective's or the multipliers' conditions were not met)")
        if worst_gap >= worst_path:
            k, c = divmod(jg, self.nx)
            return f"the dynamics x_{k + 1}[{c}] = F(x_{k}, u_{k})[{c}]: off by {worst_gap:.3g}"
        k, r = divmod(jp, self.ng) if self.ng else (self.N, jp)
        return (f"path row {r} of point {k}: g = {path[jp]:.6g}, bounds [{lbp[jp]:g}, {ubp[jp]:g}]: violated by "
                f"{worst_path:.3g}")

    def where(self, i: int) -> str:
        """Variable ``i`` of the stage-wise vector, in words: "x_k[c]" or "u_k[c]"."""
        nz = self.nx + self.nu
        k, c = divmod(int(i), nz)
        return f"x_{k}[{c}]" if c < self.nx else f"u_{k}[{c - self.nx}]"

    def _check_bounds(self, lbz, ubz, lbp, ubp) -> None:
        """ValueError naming the first variable or path row whose bounds are not usable."""
        bad = np.flatnonzero(~(lbz <= ubz) | (lbz == np.inf) | (ubz == -np.inf))
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"riccati: variable {i} ({self.where(i)}): bounds [{lbz[i]}, {ubz[i]}] (need lower <= upper, "
                             f"no NaN){f'; {bad.size - 1} more' if bad.size > 1 else ''}")
        bad = np.flatnonzero(~(lbp < ubp) | (lbp == np.inf) | (ubp == -np.inf))
        if bad.size:
            j = int(bad[0])
            k, r = divmod(j, self.ng)
            kind = "an equality path row (not supported: no interior for its slack)" \
                if lbp[j] == ubp[j] and np.isfinite(lbp[j]) else \
                "need lower < upper, no NaN"
            raise ValueError(f"riccati: path row {r} of point {k}: bounds [{lbp[j]}, {ubp[j]}]: {kind}"
                             f"{f'; {bad.size - 1} more' if bad.size > 1 else ''}")

    def stats(self) -> dict:
        """The stats of this thread's last call (``{}`` before one): a thread's call is not reported to
        another that shares the solver."""
        return dict(getattr(self._local, "stats", {}))


class Prepared:
    """One problem's arrays as the C core takes them (:meth:`RiccatiSolver.prepare`): ``arrays`` (PK,
    pg, lbz, ubz, lbp, ubp; read-only, so a prepared problem never changes), their ``pointers`` and
    the solver dimensions ``shape`` they were made for.  Shared by any number of calls and threads.
    ``bounds_of``: another Prepared whose bounds these share (then ``arrays`` is (PK, pg) alone)."""

    __slots__ = ("arrays", "pointers", "shape")

    def __init__(self, arrays, shape: tuple, bounds_of: "Prepared | None" = None):
        arrays = tuple(np.array(a, dtype=float, order="C") for a in arrays)    # own copies, then frozen
        for a in arrays:
            a.setflags(write=False)
        pointers = tuple(_ptr(a) for a in arrays)
        if bounds_of is not None:
            arrays, pointers = arrays + bounds_of.arrays[2:], pointers + bounds_of.pointers[2:]
        self.arrays, self.shape = arrays, tuple(shape)
        self.pointers = pointers


#: each option's check: (test, what it must be)
_OPTION_CHECKS = {
    "tol": (lambda v: 0 < v < 1, "a number in (0, 1)"),
    "max_iter": (lambda v: float(v).is_integer() and 0 <= v <= 1e9, "an integer in [0, 1e9]"),
    "mu_init": (lambda v: 0 < v < 1e10, "a number > 0"),
    "bound_push": (lambda v: 0 < v <= 0.5, "a number in (0, 0.5]"),
    "mult_bound_push": (lambda v: 0 < v < 1e10, "a number > 0"),
    "acceptable_tol": (lambda v: 0 <= v < 1e10, "a number >= 0 (0: off)"),
    "acceptable_iter": (lambda v: float(v).is_integer() and 0 <= v <= 1e9, "an integer in [0, 1e9] (0: off)"),
    "mu_min": (lambda v: 0 <= v < 1, "a number in [0, 1) (0: min(tol, 1e-4) / 10)"),
    "fixed_penalty": (lambda v: 0 < v < 1e15, "a number > 0"),
    "mu_linear_decrease_factor": (lambda v: 0 < v < 1, "a number in (0, 1)"),
    "mu_superlinear_decrease_power": (lambda v: 1 < v < 2, "a number in (1, 2)"),
    "bound_relax_factor": (lambda v: 0 <= v < 1, "a number in [0, 1)"),
}


def check_options(options: dict) -> dict:
    """``options`` checked (names and values; ValueError naming the option): a new dict."""
    unknown = set(options) - set(DEFAULT_OPTIONS)
    if unknown:
        raise ValueError(f"riccati: unknown options {sorted(unknown)} (known: {sorted(DEFAULT_OPTIONS)})")
    out = {}
    for key, value in options.items():
        test, what = _OPTION_CHECKS[key]
        ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
        if not (ok and np.isfinite(value) and test(value)):
            raise ValueError(f"riccati: option {key} = {value!r}: need {what}")
        out[key] = float(value)
    tol, mu_min = out.get("tol", DEFAULT_OPTIONS["tol"]), out.get("mu_min", 0.0)
    if mu_min > 0 and not mu_min < min(tol, COMPL_TOL):
        # the complementarity settles near the barrier's floor, and the convergence test asks it below tol
        # and below 1e-4 (Ipopt's compl_inf_tol): a floor at or above either can never converge
        raise ValueError(f"riccati: option mu_min = {mu_min!r}: need 0 (the floor min(tol, 1e-4) / 10) or a number "
                         f"below min(tol = {tol:g}, 1e-4), which the convergence test asks of the complementarity")
    return out


def _ptr(a: np.ndarray) -> int:
    """The address of a C-contiguous float64 array's data, for a ``double *`` argument (``c_void_p``; a
    third of ``data_as``'s cost, 32 of them a solve); the caller keeps ``a`` alive through the call."""
    return a.ctypes.data


def _vector_or(v, n: int, fill: float, what: str) -> np.ndarray:
    """``v`` as n numbers (``fill`` when None)."""
    return np.full(n, fill) if v is None else _vector(v, n, what)


def _free_rows(n: int, gap_rows: np.ndarray, fill: float) -> np.ndarray:
    """n row bounds: ``fill`` (a free path row), 0 at ``gap_rows`` (the dynamics' equalities)."""
    a = np.full(n, fill)
    a[gap_rows] = 0.0
    return a


def _vector(v, n: int, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=float).ravel()
    if a.size == 1 and n != 1:
        a = np.full(n, float(a[0]))
    if a.size != n:
        raise ValueError(f"riccati: {what} has {a.size} numbers, the NLP needs {n}")
    return a
