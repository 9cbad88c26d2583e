"""Rising phases in a recording of one or several sit-to-stand-to-sit cycles (the clinical five-times
sit-to-stand test): each rise is one trial, sit-downs are skipped (and counted).

* Seated and standing: the hip below / above 25 % / 75 % of its range (5th to 95th percentile) over
  the recording; a seated -> standing change is a rise, standing -> seated a sit-down.
* Each rise gets a window reaching back to the seated rest before it and on to the standing rest after
  it (the middle of the quiet samples there, or the lowest / highest hip when nobody rests); a
  recording with one rise and no sit-down is one window, the whole file.
* In its window the rise's onset and end follow the paper's rule (``cohort.detect_onset_end``: the
  fastest link passes 5 deg/s) applied to the movement (run of fast samples, quiet spells under 0.1 s
  bridged, fast spells under 0.05 s ignored) that holds the rise; seat-off is the trunk's largest
  forward lean between onset and the rise (peak trunk flexion comes at seat-off: Schenkman et al. 1990,
  Phys Ther 70:638-648), or without a trunk angle the lowest hip.
* A rise whose movement touches the recording's first or last sample (the capture started after the
  participant began to rise, or stopped before they stood still) is cut: it is not a trial (its onset or
  end, and so its normalised time, would be the recording's, not the person's); ``Segmentation.cut``
  lists it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Rise", "Segmentation", "find_rises", "SEATED", "STANDING"]

SEATED, STANDING = 0.25, 0.75          # fractions of the hip's range


@dataclass
class Rise:
    """One rising phase: onset, seat-off and end of rise [s]; the window [s] it was looked for in."""
    onset: float
    seat_off: float
    end: float
    window: tuple


@dataclass
class Segmentation:
    rises: list
    sit_downs: int
    t: np.ndarray
    hip: np.ndarray                   # hip height [m]
    levels: tuple                     # (seated, standing) thresholds [m]
    cut: list = field(default_factory=list)   # rises cut by the recording: (time [s], "start" or "end")


def _runs(mask):
    d = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _boundary(lo: int, hi: int, quiet, hip, pick) -> int:
    """An index in [lo, hi): the middle of the longest run of quiet samples there, else ``pick`` (argmin or
    argmax) of the hip."""
    runs = [(s + lo, e + lo) for s, e in _runs(quiet[lo:hi])]
    if runs:
        s, e = max(runs, key=lambda r: r[1] - r[0])
        return (s + e) // 2
    return lo + int(pick(hip[lo:hi]))


def _close(mask, gap: int):
    """``mask`` with False runs shorter than ``gap`` samples between True samples set True."""
    out = mask.copy()
    for a, b in _runs(~mask):
        if a > 0 and b < mask.size and b - a < gap:
            out[a:b] = True
    return out


def find_rises(t, hip, qd, threshold: float, trunk=None, merge_s: float = 0.1, min_s: float = 0.05) -> Segmentation:
    """Rises in a recording: ``t`` (K,) [s], hip height (K,) [m], link speeds ``qd`` (K, N) [rad/s];
    onset/end by ``threshold`` [rad/s]; ``trunk``: the trunk's angle from vertical (K,) [rad], forward
    positive, whose maximum before the rise is taken as seat-off (else the lowest hip).  Quiet spells
    shorter than ``merge_s`` inside a movement do not split it; fast spells shorter than ``min_s`` (a
    filter's edge, a twitch) are not a movement."""
    t = np.asarray(t, float)
    hip = np.asarray(hip, float)
    lo, hi = np.percentile(hip, 5), np.percentile(hip, 95)
    seated_h, standing_h = lo + SEATED * (hi - lo), lo + STANDING * (hi - lo)
    state, events = None, []                    # (index, +1 rise / -1 sit-down)
    for k, z in enumerate(hip):
        new = 0 if z < seated_h else (1 if z > standing_h else state)
        if state is not None and new != state:
            events.append((k, +1 if new == 1 else -1))
        state = new
    fast = np.max(np.abs(qd), axis=1) > threshold
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    max_gap = max(1, int(round(merge_s / dt)))
    fast = _close(fast, max_gap)
    for a, b in _runs(fast):
        if b - a < max(1, int(round(min_s / dt))):
            fast[a:b] = False
    quiet = ~fast
    n = t.size
    # boundaries between consecutive events: rests
    bounds = [0]
    for (k0, d0), (k1, _) in zip(events, events[1:]):
        bounds.append(_boundary(k0, k1, quiet, hip, np.argmax if d0 > 0 else np.argmin))
    bounds.append(n)
    rises, cut = [], []
    for j, (k, d) in enumerate(events):
        if d < 0:
            continue
        w0, w1 = bounds[j], bounds[j + 1] if j + 1 < len(bounds) else n
        w1 = max(w1, k + 1)
        runs = [(a + w0, b + w0) for a, b in _runs(_close(fast[w0:w1], max_gap))]
        if not runs:
            continue
        # the movement: the fast run that holds the rise (else the one nearest before it)
        a, b = min(runs, key=lambda r: (0 if r[0] <= k < r[1] else 1, abs(r[0] - k)))
        i0, i1 = int(a), int(b - 1)
        if a == 0 or b == n:                  # moving at the recording's first or last sample: cut
            cut.append((float(t[i0] if a == 0 else t[i1]), "start" if a == 0 else "end"))
            continue
        i_up = min(max(k, i0 + 1), i1)
        if trunk is not None:
            i_off = i0 + int(np.argmax(np.asarray(trunk)[i0:i_up + 1]))
        else:
            i_off = i0 + int(np.argmin(hip[i0:i_up + 1]))
        rises.append(Rise(float(t[i0]), float(t[i_off]), float(t[i1]), (float(t[w0]), float(t[min(w1, n) - 1]))))
    return Segmentation(rises, sum(1 for _, d in events if d < 0), t, hip, (seated_h, standing_h), cut)
