"""The stand-up problem's necessary conditions checked before any solve: a problem that provably has no
solution is refused naming the constraint, where and by how much (:func:`precheck`; every solver
of ``ocp.collocation.StandupOCP`` calls it first)."""
from __future__ import annotations

import numpy as np

from .problem import ProblemError, StandupProblem, cached, limits_key, relative_angles

__all__ = ["precheck", "active_limits"]

#: the keys (ocp.problem.limits_key: what the checks read) of problems that passed :func:`precheck`; 64 kept
_PRECHECKED: dict = {}


def precheck(problem: StandupProblem, chair: bool = False) -> None:
    """Refuse problems that provably have no solution, naming the constraint, where and by how much:
    postures outside the joint ranges, static torques beyond the limits at the (resting) postures,
    the standing ZMP (= centre of mass) outside the sole.  A problem whose postures, limits and
    parameters (the arrays' bytes: :func:`ocp.problem.limits_key`) passed before is not checked again.

    ``chair`` (the OCP's chair model, ``OCPConfig.chair``) with ``seat_off`` > 0: the seat's force on
    the hip point carries the seated posture, so holding it unaided is not required: of the seated
    posture only the torques of the joints at and above the one the seat carries
    (``Model.hip_joint``: the seat's force does not reach them) and the joint ranges are checked; the
    seated ZMP not at all (the seat changes the feet's centre of pressure)."""
    chair = bool(chair) and problem.seat_off > 0
    cached(_PRECHECKED, (limits_key(problem), chair), lambda: _precheck(problem, chair) or True)


def _precheck(problem: StandupProblem, chair: bool = False) -> None:
    problem.check_params()        # again: the array may have been changed in place since the problem was made
    model = problem.model
    f = model.functions
    names = model.joint_names
    lo, hi = problem.theta_limits[:, 0], problem.theta_limits[:, 1]
    z3 = np.zeros(model.n)
    for j in range(model.n):                              # (limits changed in place, past the problem's checks)
        if not (np.isfinite(lo[j]) and np.isfinite(hi[j]) and lo[j] < hi[j]):
            raise ProblemError(f"the {names[j]} joint range is [{lo[j]}, {hi[j]}] rad: need finite numbers, lower < upper")
    for label, q in (("seated (start)", problem.q_start), ("standing (end)", problem.q_end)):
        th = relative_angles(q)
        for j in range(model.n):
            if not lo[j] <= th[j] <= hi[j]:
                side = lo[j] - th[j] if th[j] < lo[j] else th[j] - hi[j]
                raise ProblemError(f"infeasible: {label} posture violates the {names[j]} joint limit by "
                                   f"{np.degrees(side):.2f} deg ({np.degrees(th[j]):+.2f} deg, range "
                                   f"[{np.degrees(lo[j]):+.1f}, {np.degrees(hi[j]):+.1f}] deg)")
        u = np.asarray(f["id"](q, z3, z3, problem.params)[1]).ravel()
        umax = problem.u_max_planned
        seat = chair and label.startswith("seated")     # the seat's force carries the joints below the hip
        for j in range(model.n):
            if not (np.isfinite(umax[j]) and umax[j] > 0):  # (a limit changed in place, past the problem's checks)
                raise ProblemError(f"the {names[j]} torque limit is {umax[j]} N m: need a finite number > 0")
            if seat and j < model.hip_joint:
                continue
            if not abs(u[j]) <= umax[j]:
                raise ProblemError(f"infeasible: holding the {label} posture at rest needs {names[j]} torque "
                                   f"|u| = {abs(u[j]):.3f} N m, above its limit {umax[j]:.3f} N m by "
                                   f"{abs(u[j]) - umax[j]:.3f} N m")
        xz = float(f["zmp"](q, z3, z3, problem.params)[0])
        need = label.startswith("standing") or problem.seat_off == 0.0
        zlo, zhi = problem.support_planned
        if need and not zlo <= xz <= zhi:
            side = zlo - xz if xz < zlo else xz - zhi
            raise ProblemError(f"infeasible: at the {label} posture the ZMP (= centre of mass at rest) is "
                               f"{xz * 1e3:+.1f} mm, outside the sole [{zlo * 1e3:+.1f}, "
                               f"{zhi * 1e3:+.1f}] mm (less the margin) by {side * 1e3:.1f} mm")


def active_limits(problem: StandupProblem, s, theta, u, zmp, zmp_everywhere: bool = False, rel: float = 1e-3) -> str:
    """After a failed solve: the limits its last point sits at or beyond (within ``rel`` of the limit's
    span), with how many of its points each, e.g. "knee torque limit at 16 of 21 points" (a stand-up the
    torque limits make impossible ends with its torques there, whatever constraint the solver names
    as the worst violated); "" when none is.  ``s``: the points' normalised times (K,); ``theta``
    (K, N) relative joint angles [rad]; ``u`` (K, N) joint torques [N m]; ``zmp`` (K,) [m], held to
    the sole from seat-off on (everywhere: ``zmp_everywhere``, the chair model)."""
    names = problem.model.joint_names
    s, theta, u, zmp = (np.asarray(a, dtype=float) for a in (s, theta, u, zmp))
    k = s.size
    out = []
    umax = problem.u_max_planned
    for j, name in enumerate(names):
        at = int(np.sum(np.abs(u[:, j]) >= (1 - rel) * umax[j]))
        if at:
            out.append(f"{name} torque limit ({umax[j]:.3g} N m) at {at} of {k} points")
    lo, hi = problem.theta_limits[:, 0], problem.theta_limits[:, 1]
    for j, name in enumerate(names):
        span = rel * (hi[j] - lo[j])
        for side, at in (("lower", theta[:, j] <= lo[j] + span), ("upper", theta[:, j] >= hi[j] - span)):
            if np.any(at):
                out.append(f"{name} joint range's {side} end at {_points(int(np.sum(at)))}")
    zlo, zhi = problem.support_planned
    held = np.ones(k, dtype=bool) if zmp_everywhere else s >= problem.seat_off
    span = rel * (zhi - zlo)
    for side, at in (("heel", zmp <= zlo + span), ("toe", zmp >= zhi - span)):
        if np.any(at & held):
            out.append(f"ZMP at the sole's {side} at {_points(int(np.sum(at & held)))}")
    return ("limits the last point sits at: " + ", ".join(out)) if out else ""


def _points(n: int) -> str:
    return f"{n} point" + ("" if n == 1 else "s")
