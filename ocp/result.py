"""One result type for the OCP and the DE baseline (scipy ``OptimizeResult`` style)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["StandupResult"]


@dataclass
class StandupResult:
    """A stand-up trajectory and how it was obtained.

    t (K,) [s]; q, qd, qdd (K, N) absolute angles and derivatives; u (K, N) joint torques [N m];
    zmp (K,) [m]; s (K,) normalised time; reward (K,) eq. 17; kl: the chosen eq. 18 variant against
    the target on these samples; objective: what the optimiser minimised (KL plus regularisation or
    penalties); max_violation: worst constraint violation on these samples (its unit: see
    ``violations``); success/status/message; nit (iterations or generations), nfev (objective
    evaluations), wall_time [s].
    """
    method: str
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    u: np.ndarray
    zmp: np.ndarray
    s: np.ndarray
    reward: np.ndarray
    kl: float
    objective: float
    max_violation: float
    success: bool
    status: str
    message: str
    nit: int
    nfev: int
    wall_time: float
    duration: float
    violations: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)

    def summary(self) -> dict:
        return {"method": self.method, "kl": self.kl, "objective": self.objective,
                "max_violation": self.max_violation, "success": self.success, "status": self.status,
                "message": self.message, "iterations": self.nit, "evaluations": self.nfev,
                "wall_time_s": self.wall_time, "duration_s": self.duration,
                "violations": {k: str(v) for k, v in self.violations.items()},
                **{k: v for k, v in self.extra.items() if isinstance(v, (int, float, str, bool))},
                **_sequence_summary(self.extra.get("sequence")), **_fallback_summary(self.extra.get("fallback"))}


def _fallback_summary(fb) -> dict:
    """Solver "auto"'s failed stage-wise attempt before Ipopt (``extra["fallback"]``) as flat summary keys:
    the solver, its status and its wall time (none when there was no fallback)."""
    if not isinstance(fb, dict):
        return {}
    return {"fallback_solver": str(fb.get("solver", "")), "fallback_status": str(fb.get("status", "")),
            "fallback_wall_time_s": float(fb.get("wall_time_s", float("nan")))}


def _sequence_summary(seq) -> dict:
    """A mesh-sequenced solve's record (ocp.fatrop, ``extra["sequence"]``) as flat summary keys: the
    coarse grid's intervals and iterations, and why it fell back to the plain cold solve ("" when not)."""
    if not isinstance(seq, dict):
        return {}
    return {"sequence_intervals": int(seq.get("intervals", 0)), "sequence_coarse_iterations": int(seq.get("iterations", 0)),
            "sequence_fallback": str(seq.get("fallback", ""))}
