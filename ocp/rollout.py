"""Python side of ``ocp/c/rollout.c``: a compiled 1 kHz PD-tracking rollout of the pendulum."""
from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import generated

__all__ = ["Rollout", "load_rollout", "ROLLOUT_C"]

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


def load_rollout():
    """Compile (once per process; the library is cached by source hash) and return the C function."""
    if "fn" not in _LIB:
        lib = generated.load_library(generated.build_shared("fatip3", extra_sources=[ROLLOUT_C]))
        fn = lib.standup_rollout
        d = ctypes.POINTER(ctypes.c_double)
        fn.argtypes = [ctypes.c_int, ctypes.c_double] + [d] * 8 + [ctypes.c_int] + [d] * 6
        fn.restype = ctypes.c_int
        _LIB["fn"], _LIB["lib"] = fn, lib
    return _LIB["fn"]


def _ptr(a):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def run_rollout(params, kp, kd, q0, qd0, theta_ref, thetad_ref, thetadd_ref, dt, feedforward=True) -> Rollout:
    """Roll out len(theta_ref) steps of ``dt`` seconds tracking the relative-angle reference
    (K, 3 each); returns q, q', q'', u (K, 3) and ZMP, F_z (K,) at each step."""
    fn = load_rollout()
    k = theta_ref.shape[0]
    c = [np.ascontiguousarray(a, dtype=float) for a in (params, kp, kd, q0, qd0, theta_ref, thetad_ref, thetadd_ref)]
    out = [np.empty((k, 3)) for _ in range(4)] + [np.empty(k), np.empty(k)]
    status = fn(k, dt, *map(_ptr, c), int(bool(feedforward)), *map(_ptr, out))
    return Rollout(status, *out)
