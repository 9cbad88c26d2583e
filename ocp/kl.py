"""The fitness of eq. 18 between a target reward profile p (the humans' mean) and the robot's q.

The paper writes g = sum_k sum_i p(i) log(p(i) / q(i)).  Reward profiles are not probability
distributions, and taken literally that sum falls without bound as q grows (its minimum over q in
(0, 1] is at q = 1 everywhere: maximal reward, not imitation).  Variants, all integrated over
normalised time s in [0, 1] with the trapezoidal rule so the value does not depend on the mesh:

``literal``      int p log(p / q) ds                            (the paper's formula, as written)
``normalised``   int p~ log(p~ / q~) ds, p~ = p / int p ds       (a true KL between the profiles'
                 shapes over time; blind to a common scale factor: q = 2 p scores 0)
``generalised``  int (p log(p / q) - p + q) ds                   (the generalised KL / I-divergence:
                 >= 0, and 0 only where q = p)

Default: ``generalised``: the only one of the three whose minimum is exactly "the robot's reward
equals the humans'", which is what imitation in reward space means; it keeps the paper's p log(p/q)
term, so its gradient near the optimum is the paper's.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["VARIANTS", "DEFAULT_VARIANT", "SEPARABLE", "kl_divergence", "kl_integrand", "trapezoid_weights"]

VARIANTS = ("literal", "normalised", "generalised")
DEFAULT_VARIANT = "generalised"
SEPARABLE = ("literal", "generalised")     # the variants that are an integral of a function of (p(s), q(s))


def trapezoid_weights(s) -> np.ndarray:
    """Weights w with sum_k w_k f(s_k) = trapezoidal integral of f over the samples s."""
    s = np.asarray(s, dtype=float)
    if s.ndim != 1 or s.size < 2 or not np.all(np.diff(s) > 0):      # NaN fails too
        raise ValueError("trapezoid_weights needs increasing samples s (K >= 2)")
    h = np.diff(s)
    w = np.zeros_like(s)
    w[:-1] += h / 2
    w[1:] += h / 2
    return w


def kl_integrand(p, q, variant: str = DEFAULT_VARIANT):
    """The integrand of a separable variant (``SEPARABLE``) at samples p, q (NumPy or CasADi)."""
    log = ca.log if isinstance(q, (ca.SX, ca.MX, ca.DM)) or isinstance(p, (ca.SX, ca.MX, ca.DM)) else np.log
    if variant == "literal":
        return p * log(p / q)
    if variant == "generalised":
        return p * log(p / q) - p + q
    raise ValueError(f"KL variant {variant!r} is not an integral of a pointwise function: "
                     f"use one of {', '.join(SEPARABLE)}")


def kl_divergence(p, q, s, variant: str = DEFAULT_VARIANT):
    """Eq. 18 variant between profiles p and q sampled at normalised times s (NumPy or CasADi q).

    p and q must be finite and > 0 (the rewards of eq. 16 are; NaN or inf is refused, not propagated).  Returns a float (NumPy) or an expression.
    """
    if variant not in VARIANTS:
        raise ValueError(f"KL variant {variant!r}: choose one of {', '.join(VARIANTS)}")
    w = trapezoid_weights(s)
    cas = isinstance(q, (ca.SX, ca.MX, ca.DM)) or isinstance(p, (ca.SX, ca.MX, ca.DM))
    log = ca.log if cas else np.log

    def integral(f):
        return ca.dot(ca.DM(w), ca.vec(f)) if cas else float(np.dot(w, f))

    if not cas:
        p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
        if p.shape != q.shape or p.shape != w.shape:
            raise ValueError(f"profiles p {p.shape}, q {q.shape} and samples s {w.shape} must match")
        if not (np.all(p > 0) and np.all(q > 0) and np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
            raise ValueError("reward profiles must be finite and > 0 for the KL divergence")
    else:
        p, q = ca.vec(p), ca.vec(q)
    if variant in SEPARABLE:
        return integral(kl_integrand(p, q, variant))
    pn, qn = p / integral(p), q / integral(q)
    return integral(pn * log(pn / qn))
