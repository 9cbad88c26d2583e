"""Smoothing differentiation of recorded joint angles, and seat-off detection."""
from __future__ import annotations

import numpy as np
from scipy.signal import savgol_filter

__all__ = ["smooth_derivatives", "seat_off_index"]


def smooth_derivatives(t, q, window_s: float = 0.1, order: int = 3):
    """q, q', q'' by a Savitzky-Golay filter (local least-squares polynomial of ``order`` over a window
    of ``window_s`` seconds, rounded up to an odd number of samples) on a uniform time grid.

    A plain finite difference is useless here: the commanded angles are quantised to 1/209 deg and
    their second difference is noise (ZMP RMSE 158 mm instead of 12 mm on the shared run).
    Returns (q_smooth, qd, qdd), each shaped like q.
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    dt = np.diff(t)
    if t.ndim != 1 or t.size != q.shape[0] or t.size < 3:
        raise ValueError(f"t {t.shape} and q {q.shape}: need t (K,) and q (K, ...) with K >= 3")
    if not np.allclose(dt, dt[0], rtol=1e-6, atol=1e-12) or dt[0] <= 0:
        raise ValueError("smooth_derivatives needs a uniform, increasing time grid")
    h = float(dt[0])
    n = int(np.ceil(window_s / h)) | 1
    if n <= order:
        raise ValueError(f"window {window_s} s = {n} samples is too short for a polynomial of order {order}")
    n = min(n, (t.size - 1) | 1 if t.size % 2 == 0 else t.size)
    kw = dict(window_length=n, polyorder=order, axis=0, mode="interp")
    return savgol_filter(q, deriv=0, **kw), savgol_filter(q, deriv=1, delta=h, **kw), \
        savgol_filter(q, deriv=2, delta=h, **kw)


def seat_off_index(t, zmp, support, hold_s: float = 0.1) -> int:
    """First sample from which the measured ZMP is inside the sole ``support = (heel, toe)`` [m] and
    stays inside for ``hold_s`` seconds.  While seated the chair carries weight and the feet's ZMP lies
    behind the heel; it enters the sole when the feet take the whole body.  Raises ValueError when the
    ZMP never settles inside the sole.
    """
    t, z = np.asarray(t, dtype=float), np.asarray(zmp, dtype=float)
    inside = (z >= support[0]) & (z <= support[1])
    hold = max(1, int(round(hold_s / np.median(np.diff(t)))))
    run = 0
    for k in range(z.size):
        run = run + 1 if inside[k] else 0
        if run >= hold:
            return k - hold + 1
    raise ValueError(f"the measured ZMP never stays inside the sole [{support[0]:+.3f}, {support[1]:+.3f}] m "
                     f"for {hold_s} s: no seat-off found")
