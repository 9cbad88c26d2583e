"""What a stage-wise solve (:class:`ocp.fatrop.FatropOCP`, both backends) computes once per problem,
and the one CasADi call that evaluates a solution for its :class:`ocp.result.StandupResult`
(docs/solvers.md, "Python overhead of a solve").

* :class:`ProblemCache`: per problem content (:func:`ocp.problem.problem_key`: every field, the
  arrays' bytes as they are at the call, so an array changed in place is a new problem), the NLP
  parameters, StandupOCP's bounds, the stage-wise bounds, riccati's prepared (checked, split)
  problem and the stage-wise minimum-jerk start: all read-only, shared by calls and threads.
* :class:`ResultEvaluator`: StandupOCP's f and g, its diagnostic function and the model's ZMP and
  inverse dynamics at the points, as one MX Function of (w, p) calling those same Functions (the same
  numbers as calling each of them), evaluated into one numpy buffer (CasADi's ``Function.buffer``:
  no DM conversions); compiled to C (the disk cache) when the OCP's NLP is compiled.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .evaluate import _mapped
from .problem import cached, problem_key

__all__ = ["ProblemData", "ProblemCache", "ResultEvaluator", "frozen"]


def frozen(a) -> np.ndarray:
    """A read-only float copy of ``a`` (what a cache may hand out: nobody can change it in place)."""
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


class ProblemData:
    """One problem's numbers as a stage-wise solve takes them (:meth:`ProblemCache.get`): ``key``
    (its content key), ``duration``, ``pv`` (StandupOCP.parameters), ``pvd`` (those and the duration:
    the stage-wise NLP's parameters), ``ocp_bounds`` (StandupOCP._bounds), ``bounds`` (the stage-wise
    lbx, ubx, lbg, ubg), ``core`` (riccati's :class:`ocp.riccati.Prepared`, None for fatrop),
    ``split`` ((PK, pg) of riccati's split, None for fatrop); :meth:`start` the minimum-jerk start."""

    __slots__ = ("key", "duration", "pv", "pvd", "ocp_bounds", "bounds", "core", "split", "_start", "_make_start")

    def __init__(self, key, duration, pv, ocp_bounds, bounds, core, split, make_start):
        self.key, self.duration = key, float(duration)
        self.pv = frozen(pv)
        self.pvd = frozen(np.r_[pv, duration])
        self.ocp_bounds = tuple(frozen(a) for a in ocp_bounds)
        self.bounds = tuple(frozen(a) for a in bounds)
        self.core, self.split = core, split
        self._start, self._make_start = None, make_start

    def start(self) -> np.ndarray:
        """The stage-wise minimum-jerk starting point (read-only; made on first use: two threads may
        both make it, the same numbers)."""
        if self._start is None:
            self._start = frozen(self._make_start())
        return self._start


class ProblemCache:
    """``make(problem, key) -> ProblemData`` once per problem content; at most ``size`` kept (all
    dropped when full: a sweep over many problems does not grow it).  A problem with an unhashable
    field is made afresh at every call (:func:`ocp.problem.cached`)."""

    def __init__(self, make, size: int = 16):
        self._make, self._size, self._kept = make, size, {}

    def get(self, problem) -> ProblemData:
        key = problem_key(problem)
        return cached(self._kept, key, lambda: self._make(problem, key), self._size)

    def __len__(self) -> int:
        return len(self._kept)


class ResultEvaluator:
    """At a decision vector w of StandupOCP's NLP and its parameters p, in one call: {"f" (1,), "g",
    "diag" (StandupOCP._diag's outputs, each (rows, cols) as ``np.asarray`` of its DM gives),
    "dynamics" (xz (K,), force (2, K), tau (K, n), u (K, n): the model's ZMP and inverse dynamics at
    the points, as :func:`ocp.evaluate.evaluate_trajectory` computes them)}.  Every call fills a new
    buffer (results never share memory) and its own CasADi buffer (thread-safe)."""

    def __init__(self, ocp, compiled: bool = False, build: bool = True, cache_dir=None):
        w, p = ca.MX.sym("w", ocp._nw), ca.MX.sym("p", ocp._np)
        nlp = ocp._nlp
        fg = ca.Function("ocp_fg", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]])
        f, g = fg(w, p)
        diag = ocp._diag(w, p)
        K, model = ocp.config.n_points, ocp.model
        Q, QD, A = diag[5], diag[6], diag[7]
        P = ca.repmat(p[ocp._p_slices["params"]], 1, K)
        xz, force = _mapped(model, "zmp", K)(Q, QD, A, P)
        tau, u = _mapped(model, "id", K)(Q, QD, A, P)
        outs = [f, g, *diag, xz, force, tau, u]
        self._shapes = [(v.shape[0], v.shape[1]) for v in outs]
        # one output, every block column-major one after the other: one buffer, views of it
        self._fn = ca.Function("standup_result", [w, p], [ca.vertcat(*[ca.vec(ca.densify(v)) for v in outs])])
        self.note = "CasADi's virtual machine"
        if compiled:
            self._compile(build, cache_dir)
        self._n_diag = len(diag)
        self._stops = np.cumsum([0] + [r * c for r, c in self._shapes]).tolist()
        self._nw, self._np = ocp._nw, ocp._np

    def _compile(self, build: bool, folder) -> None:
        """The function as C from the disk cache (``ocp.cache``; 40 KB, 0.3 s to compile on a miss): the
        same numbers as the virtual machine's (the same operations in the same order), 5x faster.
        None there (no compiler, a failed compile, not cached with ``build`` False): the machine's."""
        from .cache import cache_dir, compiled_library
        from .fatrop_lib import _Generator
        fn = self._fn
        lib, why = compiled_library(None, cache_dir(folder), build=build, make_solver=lambda: _Generator([fn]),
                                    key_parts=[fn.serialize(), "ocp.prepared.ResultEvaluator"])
        if lib is None:
            self.note = f"CasADi's virtual machine ({why})"
            return
        self._fn = ca.external(fn.name(), str(lib))
        self.note = f"compiled ({why})"

    def __call__(self, w, p) -> dict:
        w = np.ascontiguousarray(w, dtype=float)
        p = np.ascontiguousarray(p, dtype=float)
        if w.shape != (self._nw,) or p.shape != (self._np,):
            raise ValueError(f"ResultEvaluator: w has {w.size} numbers, p {p.size}: need {self._nw} and {self._np}")
        buf, run = self._fn.buffer()
        buf.set_arg(0, memoryview(w))
        buf.set_arg(1, memoryview(p))
        st = self._stops
        flat = np.empty(st[-1])
        buf.set_res(0, memoryview(flat))
        run()
        # column-major blocks: (rows, cols) as the transpose of a C-ordered (cols, rows) view
        arr = [flat[st[i]:st[i + 1]].reshape(c, r).T for i, (r, c) in enumerate(self._shapes)]
        nd = self._n_diag
        xz, force, tau, u = arr[2 + nd:]
        return {"f": arr[0].ravel(), "g": arr[1].ravel(), "diag": tuple(arr[2:2 + nd]),
                "dynamics": (xz.ravel(), force, tau.T, u.T)}
