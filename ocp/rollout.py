"""Python side of ``ocp/c/rollout.c``: a compiled 1 kHz PD-tracking rollout of the pendulum, for any
generated model (the C includes ``standup_model.h`` and is compiled against the model's folder)."""
from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import generated
from derive import Model

__all__ = ["Rollout", "SplineBatch", "load_rollout", "run_rollout", "run_spline_batch", "rollout_stats", "stats_layout",
           "ROLLOUT_C"]

ROLLOUT_C = Path(__file__).resolve().parent / "c" / "rollout.c"
_LIB: dict = {}


@dataclass
class Rollout:
    status: int
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    u: np.ndarray
    zmp: np.ndarray
    fz: np.ndarray


def load_rollout(model: Model | str | None = None):
    """Compile (once per process and model; the library is cached by source hash) and return the C
    function for ``model`` (default ``Model.load()``); :class:`derive.ModelError` when it has no
    generated C."""
    model = Model.load(model)
    key = (model.name, model.hash, str(model.root))
    if key not in _LIB:
        lib = generated.load_library(model.build_shared(extra_sources=[ROLLOUT_C]))
        if lib.standup_rollout_nq() != model.n:
            raise RuntimeError(f"rollout library for {model.name}: built with SM_NQ = {lib.standup_rollout_nq()}, "
                               f"the model has {model.n} joints")
        fn = lib.standup_rollout
        d = ctypes.POINTER(ctypes.c_double)
        fn.argtypes = [ctypes.c_int, ctypes.c_double] + [d] * 8 + [ctypes.c_int] + [d] * 6
        fn.restype = ctypes.c_int
        batch = lib.standup_rollout_spline_batch
        batch.argtypes = ([ctypes.c_int, ctypes.c_int, d, ctypes.c_double, d, d, d, ctypes.c_double] + [d] * 5
                          + [ctypes.c_int, ctypes.c_int] + [d] * 3 + [ctypes.POINTER(ctypes.c_int)])
        batch.restype = ctypes.c_int
        if lib.standup_rollout_stats_size() != stats_layout(model.n)["size"]:
            raise RuntimeError(f"rollout library for {model.name}: {lib.standup_rollout_stats_size()} statistics "
                               f"per member, ocp.rollout.stats_layout has {stats_layout(model.n)['size']}")
        _LIB[key] = (fn, lib, batch)
    return _LIB[key][0]


def _ptr(a):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def run_rollout(params, kp, kd, q0, qd0, theta_ref, thetad_ref, thetadd_ref, dt, feedforward=True,
                model: Model | str | None = None) -> Rollout:
    """Roll out len(theta_ref) steps of ``dt`` seconds of ``model`` (default ``Model.load()``) tracking
    the relative-angle reference (K, N each); returns q, q', q'', u (K, N) and ZMP, F_z (K,) at each
    step.  Every array is checked against the model's sizes (ValueError naming it)."""
    model = Model.load(model)
    fn = load_rollout(model)
    n = model.n
    k = np.asarray(theta_ref).shape[0]
    names = ("params", "kp", "kd", "q0", "qd0", "theta_ref", "thetad_ref", "thetadd_ref")
    shapes = ((model.n_params,), (n,), (n,), (n,), (n,), (k, n), (k, n), (k, n))
    c = []
    for name, shape, a in zip(names, shapes, (params, kp, kd, q0, qd0, theta_ref, thetad_ref, thetadd_ref)):
        arr = np.ascontiguousarray(a, dtype=float)
        if arr.shape != shape:
            raise ValueError(f"run_rollout: {name} has shape {arr.shape}, model {model.name} needs {shape}")
        c.append(arr)
    out = [np.empty((k, n)) for _ in range(4)] + [np.empty(k), np.empty(k)]
    status = fn(k, dt, *map(_ptr, c), int(bool(feedforward)), *map(_ptr, out))
    return Rollout(status, *out)


def stats_layout(n: int) -> dict:
    """Slices of a row of rollout statistics (``ocp/c/rollout.c``, RO_* offsets) for N = ``n`` joints."""
    return {"th_min": slice(0, n), "th_max": slice(n, 2 * n), "u_min": slice(2 * n, 3 * n),
            "u_max": slice(3 * n, 4 * n), "th_end": slice(4 * n, 5 * n), "fz_min": 5 * n, "z_min": 5 * n + 1,
            "z_max": 5 * n + 2, "lost": 5 * n + 3, "lost_after": 5 * n + 4, "size": 5 * n + 5}


def rollout_stats(theta, u, zmp, fz, k_after: int) -> np.ndarray:
    """The statistics the C batch computes on the fly (:func:`stats_layout`), from M sampled rollouts
    (theta, u (M, K, N), zmp, fz (M, K)): extremes of theta and u, theta at the end, min F_z, the
    extremes of the ZMP over the samples k >= ``k_after`` where it is defined (F_z > 0), and how many
    samples it is not (all; from ``k_after``).  (M, 5 N + 5)."""
    theta, u, zmp, fz = (np.asarray(a, dtype=float) for a in (theta, u, zmp, fz))
    m, k, n = theta.shape
    lay = stats_layout(n)
    out = np.empty((m, lay["size"]))
    out[:, lay["th_min"]], out[:, lay["th_max"]] = theta.min(axis=1), theta.max(axis=1)
    out[:, lay["u_min"]], out[:, lay["u_max"]] = u.min(axis=1), u.max(axis=1)
    out[:, lay["th_end"]] = theta[:, -1]
    out[:, lay["fz_min"]] = fz.min(axis=1)
    valid = (fz > 0) & ~np.isnan(zmp)
    za = np.where(valid, zmp, np.nan)[:, k_after:]
    with np.errstate(invalid="ignore"):
        out[:, lay["z_min"]] = np.nanmin(za, axis=1, initial=np.inf)
        out[:, lay["z_max"]] = np.nanmax(za, axis=1, initial=-np.inf)
    out[:, lay["lost"]] = np.sum(~valid, axis=1)
    out[:, lay["lost_after"]] = np.sum(~valid[:, k_after:], axis=1)
    return out


@dataclass
class SplineBatch:
    """Outputs of :func:`run_spline_batch` for M via points over K steps: ``status`` (M,) (0 ok; else as
    :class:`Rollout`'s, the member's outputs partial), joint torques ``u`` (M, K, N), ``zmp`` (M, K) and
    ``stats`` (M, 5 N + 5) (:func:`rollout_stats`)."""
    status: np.ndarray
    u: np.ndarray
    zmp: np.ndarray
    stats: np.ndarray


def _pool(threads: int):
    """A thread pool of ``threads`` threads (one per process and size; ctypes releases the GIL in C)."""
    if threads not in _POOLS:
        from concurrent.futures import ThreadPoolExecutor
        _POOLS[threads] = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="standup-rollout")
    return _POOLS[threads]


_POOLS: dict = {}


def run_spline_batch(x, t, duration, theta0, theta1, params, kp, kd, q0, qd0, dt, feedforward=True, k_after=0,
                     model: Model | str | None = None, threads: int = 1) -> SplineBatch:
    """The DE baseline's population in one C call: for each row of ``x`` (M, N + 1) = (theta_via,
    s_via) the clamped cubic spline (relative angles) through ``theta0`` at t = 0, theta_via at
    s_via * ``duration`` and ``theta1`` at ``duration``, sampled at ``t`` (K,) and tracked from (q0,
    qd0) by the PD (+ feed-forward) rollout of :func:`run_rollout`; the ZMP statistics from step
    ``k_after`` on.  ``threads`` > 1: the members split between that many threads, each one C call on
    its share (the same numbers).  Arrays are checked against the model's sizes (ValueError naming the
    one at fault)."""
    model = Model.load(model)
    load_rollout(model)
    batch = _LIB[(model.name, model.hash, str(model.root))][2]
    n = model.n
    x = np.ascontiguousarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != n + 1:
        raise ValueError(f"run_spline_batch: x has shape {x.shape}, model {model.name} needs (M, {n + 1})")
    t = np.ascontiguousarray(t, dtype=float)
    if t.ndim != 1 or t.size < 1:
        raise ValueError(f"run_spline_batch: t has shape {t.shape}, need (K,) with K >= 1")
    m, k = x.shape[0], t.size
    if not 0 <= int(k_after) <= k:
        raise ValueError(f"run_spline_batch: k_after = {k_after} must be in [0, {k}]")
    if not (isinstance(threads, int) and threads >= 1):
        raise ValueError(f"run_spline_batch: threads = {threads!r} must be an integer >= 1")
    names = ("theta0", "theta1", "params", "kp", "kd", "q0", "qd0")
    shapes = ((n,), (n,), (model.n_params,), (n,), (n,), (n,), (n,))
    c = []
    for name, shape, a in zip(names, shapes, (theta0, theta1, params, kp, kd, q0, qd0)):
        arr = np.ascontiguousarray(a, dtype=float)
        if arr.shape != shape:
            raise ValueError(f"run_spline_batch: {name} has shape {arr.shape}, model {model.name} needs {shape}")
        c.append(arr)
    u, zmp = np.empty((m, k, n)), np.empty((m, k))
    stats = np.empty((m, stats_layout(n)["size"]))
    status = np.zeros(m, dtype=np.intc)
    def call(lo, hi):        # members lo..hi-1: row slices of C-contiguous arrays are contiguous
        batch(hi - lo, k, _ptr(t), float(duration), _ptr(x[lo:hi]), _ptr(c[0]), _ptr(c[1]), float(dt),
              *map(_ptr, c[2:]), int(bool(feedforward)), int(k_after), _ptr(u[lo:hi]), _ptr(zmp[lo:hi]),
              _ptr(stats[lo:hi]), status[lo:hi].ctypes.data_as(ctypes.POINTER(ctypes.c_int)))

    parts = min(threads, m)
    if parts <= 1:
        call(0, m)
    else:
        cuts = np.linspace(0, m, parts + 1).round().astype(int)
        for f in [_pool(parts).submit(call, int(a), int(b)) for a, b in zip(cuts[:-1], cuts[1:])]:
            f.result()
    return SplineBatch(status.astype(int), u, zmp, stats)
