"""Linearisation of the forward dynamics, eqs. 11-12, about a point of a trajectory."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["OperatingPoint", "max_acceleration_point", "linearize"]


@dataclass(frozen=True)
class OperatingPoint:
    """x0 (paper's interleaved state), u0 (generalised forces tau) and where it lies on the trajectory."""
    index: int
    t: float
    x0: np.ndarray
    tau0: np.ndarray


def max_acceleration_point(fns: dict, t, q, qd, qdd, p) -> OperatingPoint:
    """The sample of largest acceleration norm |q''|_2 along a trajectory (the paper linearises there).

    Parameters
    ----------
    fns : dict of CasADi Functions from :func:`derive.casadi_model.casadi_functions`
    t : (K,) [s];  q, qd, qdd : (K, N) [rad, rad/s, rad/s^2];  p : parameter vector
    """
    t = np.asarray(t, dtype=float)
    q, qd, qdd = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (q, qd, qdd))
    if not (q.shape == qd.shape == qdd.shape and q.shape[0] == t.size):
        raise ValueError(f"t {t.shape}, q {q.shape}, qd {qd.shape}, qdd {qdd.shape}: need t (K,) and (K, N) arrays")
    k = int(np.argmax(np.linalg.norm(qdd, axis=1)))
    tau = np.asarray(fns["id"](q[k], qd[k], qdd[k], p)[0]).reshape(-1)
    x0 = np.column_stack([q[k], qd[k]]).reshape(-1)
    return OperatingPoint(k, float(t[k]), x0, tau)


def linearize(fns: dict, x0, tau0, p) -> tuple[np.ndarray, np.ndarray]:
    """A = df/dx, B = df/dtau (eq. 12) at (x0, tau0); x in the paper's interleaved order."""
    A, B = fns["lin"](x0, tau0, p)
    return np.asarray(A), np.asarray(B)
