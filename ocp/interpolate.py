"""The transcriptions' own interpolants between the collocation points, and the minimum-jerk profile
of the OCP's initial guess."""
from __future__ import annotations

import numpy as np

__all__ = ["interpolate_solution"]


def _min_jerk(s):
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def interpolate_solution(t_pts, q, qd, a, transcription: str, t_fine):
    """The transcription's own interpolants between its points, sampled at ``t_fine``.

    Hermite-Simpson: q'' quadratic through node, midpoint, node, q' its integral, q cubic through the
    node and midpoint velocities (Betts); trapezoidal: q'' linear, q' and q quadratic (Betts).
    """
    step = 2 if transcription == "hermite_simpson" else 1
    nodes = np.arange(0, t_pts.size, step)
    out_q, out_qd, out_a = (np.empty((t_fine.size, q.shape[1])) for _ in range(3))
    idx = np.clip(np.searchsorted(t_pts[nodes], t_fine, side="right") - 1, 0, nodes.size - 2)
    for i in range(nodes.size - 1):
        sel = idx == i
        if not np.any(sel):
            continue
        k0, k1 = nodes[i], nodes[i + 1]
        h = t_pts[k1] - t_pts[k0]
        tau = (t_fine[sel] - t_pts[k0])[:, None]
        if transcription == "hermite_simpson":
            km = k0 + 1
            # a(tau) quadratic through (0, a0), (h/2, am), (h, a1)
            a0, am, a1 = a[k0], a[km], a[k1]
            c0, c1, c2 = a0, (-3 * a0 + 4 * am - a1) / h, (2 * a0 - 4 * am + 2 * a1) / h**2
            # q'(tau) quadratic through node and midpoint velocities (HS uses the Simpson quadrature)
            v0, vm, v1 = qd[k0], qd[km], qd[k1]
            d0, d1, d2 = v0, (-3 * v0 + 4 * vm - v1) / h, (2 * v0 - 4 * vm + 2 * v1) / h**2
            out_a[sel] = c0 + c1 * tau + c2 * tau**2
            out_qd[sel] = qd[k0] + c0 * tau + c1 * tau**2 / 2 + c2 * tau**3 / 3
            out_q[sel] = q[k0] + d0 * tau + d1 * tau**2 / 2 + d2 * tau**3 / 3
        else:
            # Betts: controls linear, states quadratic (x_k + f_k tau + (f_k+1 - f_k) tau^2 / 2h)
            a0, a1 = a[k0], a[k1]
            out_a[sel] = a0 + (a1 - a0) * tau / h
            out_qd[sel] = qd[k0] + a0 * tau + (a1 - a0) * tau**2 / (2 * h)
            out_q[sel] = q[k0] + qd[k0] * tau + (qd[k1] - qd[k0]) * tau**2 / (2 * h)
    return out_q, out_qd, out_a
