"""Foot force sensors to ZMP: the calibration of HOAP-3 #0035 (``fsr.toml``), per foot and combined."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .files import FSR_RAW_RANGE

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

__all__ = ["FootZMP", "FSRCalibration", "load_calibration", "foot_zmp", "combine_feet", "FSR_TOML", "raw_range",
           "raw_from_loads", "raw_from_zmp"]

FSR_TOML = Path(__file__).resolve().parent / "fsr.toml"


@dataclass(frozen=True)
class FSRCalibration:
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    L: np.ndarray
    LX: float   # [m]
    LY: float
    MX: float
    MY: float
    kgf: float
    threshold: float


def load_calibration(foot: str, path=FSR_TOML) -> FSRCalibration:
    """The FSR calibration of one foot (``left`` or ``right``) from ``fsr.toml``, lengths in metres."""
    data = tomllib.loads(Path(path).read_text())
    if foot not in ("left", "right"):
        raise ValueError(f"foot = {foot!r}: must be 'left' or 'right'")
    d = data[foot]
    return FSRCalibration(*(np.array(d[k], dtype=float) for k in ("a", "b", "c", "L")),
                          *(d[k] / 1000.0 for k in ("LX_mm", "LY_mm", "MX_mm", "MY_mm")),
                          kgf=data["kgf"], threshold=data["force_threshold"])


@dataclass
class FootZMP:
    """ZMP of one foot (or both combined), per sample: lateral x, sagittal y [m] about the ankle axis
    (y forward), force F (the calibration's unit).  x, y are NaN where F is below the threshold."""
    x: np.ndarray
    y: np.ndarray
    force: np.ndarray

    @property
    def valid(self) -> np.ndarray:
        return np.isfinite(self.y)


def foot_zmp(raw, cal: FSRCalibration, mask_below_threshold: bool = True) -> FootZMP:
    """Raw FSR channels CH0..CH3 (K, 4) -> that foot's ZMP, by the calibration polynomials."""
    s = np.asarray(raw, dtype=float)
    if s.ndim != 2 or s.shape[1] != 4:
        raise ValueError(f"raw FSR values must be (K, 4), got {s.shape}")
    p = cal.a * s**2 + cal.b * s + cal.c
    r = p.sum(axis=1)
    L0, L1, L2 = cal.L
    qn = L0 * p**3 + L1 * p**2 + L2 * p
    force = (L0 * r**3 + L1 * r**2 + L2 * r) * cal.kgf
    with np.errstate(divide="ignore", invalid="ignore"):
        x = (qn[:, 0] + qn[:, 2]) * cal.LX * cal.kgf / force - cal.MX
        y = (qn[:, 0] + qn[:, 1]) * cal.LY * cal.kgf / force - cal.MY
    if mask_below_threshold:
        low = ~(force >= cal.threshold)
        x, y = np.where(low, np.nan, x), np.where(low, np.nan, y)
    return FootZMP(x, y, force)


def combine_feet(left: FootZMP, right: FootZMP, mode: str = "force_weighted") -> FootZMP:
    """Whole-body sagittal ZMP from both feet.

    ``force_weighted`` (default, physically right: the centre of pressure of two contacts) uses the
    feet that carry force; ``mean`` is the original code's plain mean and needs both feet.
    """
    if mode == "mean":
        return FootZMP((left.x + right.x) / 2, (left.y + right.y) / 2, left.force + right.force)
    if mode != "force_weighted":
        raise ValueError(f"mode = {mode!r}: use 'force_weighted' or 'mean'")
    wl = np.where(left.valid, left.force, 0.0)
    wr = np.where(right.valid, right.force, 0.0)
    total = wl + wr
    with np.errstate(divide="ignore", invalid="ignore"):
        x = (wl * np.nan_to_num(left.x) + wr * np.nan_to_num(right.x)) / total
        y = (wl * np.nan_to_num(left.y) + wr * np.nan_to_num(right.y)) / total
    none = total <= 0
    return FootZMP(np.where(none, np.nan, x), np.where(none, np.nan, y), left.force + right.force)


#: the largest raw value: the 12-bit converter the readers and the controller assume (hoap3.files.FSR_RAW_RANGE)
_ADC_MAX = FSR_RAW_RANGE[1]


def raw_range(cal: FSRCalibration) -> tuple[np.ndarray, np.ndarray]:
    """Per channel CH0..CH3, the raw values (lo, hi) over which the calibration is a reading: from the
    12-bit converter's 0 up to the last raw value at which the channel's load q_i(p_i(s)) still rises
    (past the polynomial's vertex -b / 2a or the load linearisation's peak, a larger raw value would
    mean a smaller load, so the calibration cannot be inverted there).  For HOAP-3 #0035 (fsr.toml):
    right 0..3199, 0..2321, 0..4095, 0..3283; left 0..2354, 0..3309, 0..1501, 0..1645 (the recorded
    run spans 206..482).  Below the zero-load value (about 214..258) a channel reads a negative load:
    the sensors are preloaded (sim.mjcf.fsr_loads), so those values are readings."""
    s = np.arange(_ADC_MAX + 1, dtype=float)
    L0, L1, L2 = cal.L
    hi = np.empty(4, dtype=np.int64)
    for i in range(4):
        p = cal.a[i] * s**2 + cal.b[i] * s + cal.c[i]
        q = L0 * p**3 + L1 * p**2 + L2 * p
        falls = np.flatnonzero(~(np.diff(q) > 0))
        hi[i] = int(falls[0]) if falls.size else _ADC_MAX
    return np.zeros(4, dtype=np.int64), hi


def _p_of_load(cal: FSRCalibration, qn) -> np.ndarray:
    """The channel polynomial's values p with L0 p^3 + L1 p^2 + L2 p = qn (per channel), by Newton from
    the linear term's root (converged in 2-4 steps in the working range; plain floats: this runs twice
    per simulated millisecond); ValueError beyond the load linearisation's peak (about 250 N per
    channel)."""
    L0, L1, L2 = (float(v) for v in cal.L)
    out = np.empty(len(qn))
    for i, q in enumerate(qn):
        q = float(q)
        p = q / L2
        tol = 1e-9 * max(abs(q), 1.0)
        f = math.nan
        for _ in range(30):
            f = ((L0 * p + L1) * p + L2) * p - q
            if not (abs(f) > 1e-3 * tol):
                break
            p -= f / ((3 * L0 * p + 2 * L1) * p + L2)
        # NaN, no convergence, or the root on the far side of zero (the linearisation peaks near 250 N)
        if not (abs(((L0 * p + L1) * p + L2) * p - q) <= tol) or p * q < 0:
            raise ValueError(f"no raw FSR value gives load {q * cal.kgf:.4g} N on channel {i} (beyond the load "
                             "linearisation's range)")
        out[i] = p
    return out


def _raw_of_p(cal: FSRCalibration, p) -> np.ndarray:
    """Raw values s with a s^2 + b s + c = p per channel (the root in the sensor's working range);
    ValueError naming the channel's load where the polynomial never reaches p."""
    raw = np.empty(4)
    for i in range(4):
        A, B, C = float(cal.a[i]), float(cal.b[i]), float(cal.c[i] - p[i])
        if abs(A) < 1e-15:
            raw[i] = -C / B
            continue
        disc = B * B - 4 * A * C
        if not (disc >= 0):
            load = ((cal.L[0] * p[i] + cal.L[1]) * p[i] + cal.L[2]) * p[i] * cal.kgf
            raise ValueError(f"no raw FSR value gives load {load:.4g} N on channel {i} (its polynomial "
                             f"a s^2 + b s + c never reaches {p[i]:.1f})")
        r1, r2 = (-B + math.sqrt(disc)) / (2 * A), (-B - math.sqrt(disc)) / (2 * A)
        raw[i] = r1 if abs(r1 - 400.0) <= abs(r2 - 400.0) else r2
    return raw


def raw_from_loads(cal: FSRCalibration, loads) -> np.ndarray:
    """Raw FSR values CH0..CH3 for per-channel loads [N]: inverts q_i = L0 p^3 + L1 p^2 + L2 p with
    q_i = load_i / kgf (Newton), then p_i = a s^2 + b s + c (the root in the sensor's working range).
    For simulating the sensors; the total force the calibration then reports differs from sum(loads)
    by the load linearisation's curvature (0.1 % at 15 N, 2.8 % at 40 N on the left foot).  Loads beyond
    the linearisation's peak (about 250 N per channel) or the channel polynomial's reach are refused."""
    return _raw_of_p(cal, _p_of_load(cal, np.asarray(loads, dtype=float) / cal.kgf))


def raw_from_zmp(cal: FSRCalibration, force: float, x: float, y: float) -> np.ndarray:
    """Raw FSR values CH0..CH3 whose calibration (:func:`foot_zmp`) gives this foot force [N] and ZMP
    (x, y) [m], exactly (to 1e-9 relative, before the values are rounded to the converter's integers).

    The channel loads q_i = Lq(p_i) (Lq the load linearisation) are split bilinearly, q0 = Q a b,
    q1 = Q a (1 - b), q2 = Q (1 - a) b, q3 = Q (1 - a)(1 - b), with Q a = (y + MY) F / LY and
    Q b = (x + MX) F / LX (F = force / kgf) so the calibration's x and y come out right for any Q; Q
    (about F) is found by the secant method so that the calibration's force Lq(sum p_i) is F.  (Taking
    Q = F, as a load split does, misses the ZMP by up to 0.7 mm on a stand-up: the linearisation's
    curvature.)"""
    fk = force / cal.kgf
    S = float(_p_of_load(cal, np.array([fk]))[0])       # sum p_i the calibration's force needs
    ay, ax = (y + cal.MY) * fk / cal.LY, (x + cal.MX) * fk / cal.LX

    def p_of(Q):
        c = ay * ax / Q
        return _p_of_load(cal, np.array([c, ay - c, ax - c, Q - ay - ax + c]))

    q0, q1 = fk, fk * (1 + 1e-3) if fk else 1e-3
    p0 = p_of(q0)
    g0 = float(p0.sum()) - S
    p = p0
    for _ in range(30):
        if abs(g0) <= 1e-12 * max(abs(S), 1.0):
            break
        p1 = p_of(q1)
        g1 = float(p1.sum()) - S
        if g1 == g0:
            p = p1
            break
        q0, q1, g0, p = q1, q1 - g1 * (q1 - q0) / (g1 - g0), g1, p1
    else:
        raise ValueError(f"no raw FSR values give force {force:.4g} N at ZMP ({x * 1e3:.1f}, {y * 1e3:.1f}) mm")
    return _raw_of_p(cal, p)
