"""A StandupOCP solver call's outcome: the :class:`ocp.result.StandupResult` of its point, evaluated
against the problem by the independent check (``ocp.evaluate.evaluate_trajectory``) and the NLP's own rows
(the worst violated one named by its group and point); a failure's message with the limits its last point
sits at (``ocp.precheck.active_limits``).  Shared by every backend (Ipopt, fatrop, riccati)."""
from __future__ import annotations

import numpy as np

from .evaluate import Violation, evaluate_trajectory
from .precheck import active_limits
from .problem import StandupProblem, relative_angles
from .result import StandupResult

__all__ = ["solver_result", "nlp_violation"]


def solver_result(ocp, problem: StandupProblem, sol: dict, stats: dict, wall: float, bounds, pv,
                  evaluation: dict | None = None) -> StandupResult:
    """The result of one solver call of ``ocp`` (a StandupOCP; ``sol``: its outputs as arrays), evaluated
    against ``problem`` (``evaluation``: ``ocp.prepared.ResultEvaluator``'s at ``sol["x"]`` and ``pv``, when
    made already)."""
    lbx, ubx, lbg, ubg = bounds
    w = sol["x"]
    if evaluation is None:
        kl, reg, zmp, U, reward, Q, QD, A, terms = (np.asarray(v) for v in ocp._diag(w, pv))
        dynamics = None
    else:
        kl, reg, zmp, U, reward, Q, QD, A, terms = evaluation["diag"]
        dynamics = evaluation["dynamics"]
    parts_sol, T = ocp._unpack(w)
    t_pts = ocp._s * T
    q, qd, a = Q.T, QD.T, A.T
    seat = parts_sol["Fs"].T if ocp.config.chair else None
    ev = evaluate_trajectory(problem, t_pts, q, qd, a, ocp.config.kl_variant, tol=1e-6, seat=seat,
                             dynamics=dynamics)
    nlp_worst = nlp_violation(ocp, sol["g"], lbg, ubg, t_pts)
    if nlp_worst is not None and nlp_worst.constraint == "dynamics (collocation defect)":
        ev.violations["dynamics"] = nlp_worst
    success = bool(stats["success"]) and ev.max_violation <= 1e-6
    warm_point = {"x": w, "lam_x": sol["lam_x"], "lam_g": sol["lam_g"]}
    if success:
        message = f"{stats['return_status']}"
    else:
        worst = ev.worst()
        message = (f"{stats['return_status']}: " + (f"cannot meet {worst}" if worst else
                                                    "the solver stopped without converging"))
        active = active_limits(problem, ocp._s, relative_angles(q), ev.u, ev.zmp, ocp.config.chair)
        message += f"; {active}" if active else ""
    return StandupResult("ocp_" + ocp.config.transcription, t_pts, q, qd, a, ev.u, ev.zmp, ocp._s.copy(),
                         ev.reward, float(ev.kl), float(sol["f"][0]), ev.max_violation, success,
                         stats["return_status"], message, int(stats["iter_count"]),
                         int(stats["n_call_nlp_f"]), wall, T, ev.violations,
                         {"kl_without_regularisation": float(kl.squeeze()), "regularisation_term": float(reg.squeeze()),
                          "build_time_s": ocp.build_time, "w": warm_point, "solver": "ipopt",
                          "terms": {t.label: float(v) for t, v in zip(problem.objective, terms.ravel())},
                          **({"seat_force": seat} if seat is not None else {})})

def nlp_violation(ocp, g, lbg, ubg, t_pts):
    """Worst violated NLP constraint row, named by its group and point (None if all hold to 1e-6)."""
    exc = np.maximum(lbg - g, g - ubg)
    exc = np.where(np.isfinite(exc), exc, 0.0)
    worst = None
    for name, sl in ocp._slices.items():
        e = exc[sl]
        if e.size and e.max() > 1e-6 and (worst is None or e.max() > worst[1]):
            worst = (name, float(e.max()), int(np.argmax(e)))
    if worst is None:
        return None
    name, amount, row = worst
    if name == "dynamics":
        # rows per interval: 2N (trapezoidal); 4N (Hermite-Simpson: midpoint and Simpson equations)
        step = 2 if ocp.config.transcription == "hermite_simpson" else 1
        k = row // (2 * ocp.model.n * step)
        return Violation("dynamics (collocation defect)", amount, "rad or rad/s", float(t_pts[min(k * step, t_pts.size - 1)]),
                         f"interval {k}")
    return None
