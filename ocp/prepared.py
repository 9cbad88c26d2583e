"""What a stage-wise solve (:class:`ocp.fatrop.FatropOCP`, both backends) computes once per problem,
and the one CasADi call that evaluates a solution for its :class:`ocp.result.StandupResult`
(docs/solvers.md, "Python overhead of a solve").

* :class:`ProblemCache`: per problem content, StandupOCP's bounds, the stage-wise bounds, riccati's
  checked bounds and the stage-wise minimum-jerk start (per :func:`ocp.problem.limits_key`: the
  postures, limits, parameters and duration, the arrays' bytes as they are at the call, so an array
  changed in place is a new problem), and per NLP parameter vector (its bytes: the target, the
  weights, the terms' numbers) riccati's split of it: all read-only, shared by calls and threads.
* :class:`ResultEvaluator`: StandupOCP's f and g, its diagnostic function and the model's ZMP and
  inverse dynamics at the points, as one MX Function of (w, p) calling those same Functions (the same
  numbers as calling each of them), evaluated into one numpy buffer (CasADi's ``Function.buffer``:
  no DM conversions); compiled to C (the disk cache) when the OCP's NLP is compiled.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .evaluate import _mapped
from .problem import cached, limits_key

__all__ = ["Limits", "ProblemData", "ProblemCache", "ResultEvaluator", "frozen"]


def frozen(a) -> np.ndarray:
    """A read-only float copy of ``a`` (what a cache may hand out: nobody can change it in place)."""
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


class Limits:
    """What a stage-wise solve takes of a problem's postures, limits and duration (kept per
    :func:`ocp.problem.limits_key`): ``key``, ``duration``, ``ocp_bounds`` (StandupOCP._bounds),
    ``bounds`` (the stage-wise lbx, ubx, lbg, ubg), ``core`` (riccati's :class:`ocp.riccati.Prepared`
    of these bounds, checked; None for fatrop), :meth:`start` the minimum-jerk start; ``by_p``: the
    :class:`ProblemData` made from them, per NLP parameter vector."""

    __slots__ = ("key", "duration", "ocp_bounds", "bounds", "core", "by_p", "_start", "_make_start")

    def __init__(self, key, duration, ocp_bounds, bounds, core, make_start):
        self.key, self.duration = key, float(duration)
        self.ocp_bounds = tuple(frozen(a) for a in ocp_bounds)
        self.bounds = tuple(frozen(a) for a in bounds)
        self.core, self.by_p = core, {}
        self._start, self._make_start = None, make_start

    def start(self) -> np.ndarray:
        """The stage-wise minimum-jerk starting point (read-only; made on first use: two threads may
        both make it, the same numbers).  It depends on the postures and the duration only (FatropOCP's
        structures are never lifted: a lifted start would need the parameters too)."""
        if self._start is None:
            self._start = frozen(self._make_start())
        return self._start


class ProblemData:
    """One problem's numbers as a stage-wise solve takes them (:meth:`ProblemCache.get`): ``limits``
    (:class:`Limits`), ``duration``, ``ocp_bounds``, ``bounds`` (its), ``pv`` (StandupOCP.parameters),
    ``pvd`` (those and the duration: the stage-wise NLP's parameters), ``core`` (riccati's prepared
    problem: the limits' checked bounds with these parameters split; None for fatrop), ``split`` ((PK,
    pg) of riccati's split, None for fatrop); :meth:`start` the limits' start."""

    __slots__ = ("limits", "duration", "ocp_bounds", "bounds", "pv", "pvd", "core", "split")

    def __init__(self, limits: Limits, pv, core, split):
        self.limits, self.duration = limits, limits.duration
        self.ocp_bounds, self.bounds = limits.ocp_bounds, limits.bounds
        self.pv = frozen(pv)
        self.pvd = frozen(np.r_[pv, limits.duration])
        self.core, self.split = core, split

    def start(self) -> np.ndarray:
        return self.limits.start()


class ProblemCache:
    """A problem's :class:`ProblemData`, made once per content: ``make_limits(problem, key) -> Limits``
    once per :func:`ocp.problem.limits_key` (a new target reuses the bounds, the checks and the
    start), ``make_data(limits, pv) -> ProblemData`` once per parameter vector ``pv`` (its bytes)
    of those limits; ``parameters(problem)``: the NLP parameters (computed at every call: 10 us).
    At most ``size`` of each kept (all dropped when full: a sweep does not grow it); a problem with
    an unhashable field is made afresh at every call (:func:`ocp.problem.cached`)."""

    def __init__(self, make_limits, make_data, parameters, size: int = 16):
        self._make_limits, self._make_data, self._parameters = make_limits, make_data, parameters
        self._size, self._kept = size, {}

    def get(self, problem) -> ProblemData:
        key = limits_key(problem)
        limits = cached(self._kept, key, lambda: self._make_limits(problem, key), self._size)
        pv = np.asarray(self._parameters(problem), dtype=float)
        return cached(limits.by_p, pv.tobytes(), lambda: self._make_data(limits, pv), self._size)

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
        from .cache import cache_dir, compiled_library, loaded
        from .fatrop_lib import _Generator
        fn = self._fn
        ext, why = loaded(lambda: compiled_library(None, cache_dir(folder), build=build,
                                                   make_solver=lambda: _Generator([fn]),
                                                   key_parts=[fn.serialize(), "ocp.prepared.ResultEvaluator"]),
                          lambda lib: ca.external(fn.name(), str(lib)))
        if ext is None:
            self.note = f"CasADi's virtual machine ({why})"
            return
        self._fn = ext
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
