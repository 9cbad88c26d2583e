"""Foot force sensors to ZMP: the calibration of HOAP-3 #0035 (``fsr.toml``), per foot and combined."""
from __future__ import annotations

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


def raw_from_loads(cal: FSRCalibration, loads) -> np.ndarray:
    """Raw FSR values CH0..CH3 for per-channel loads [N]: inverts q_i = L0 p^3 + L1 p^2 + L2 p with
    q_i = load_i / kgf (Newton), then p_i = a s^2 + b s + c (the root in the sensor's working range).
    For simulating the sensors; the total force the calibration then reports differs from sum(loads)
    by the load linearisation's curvature (0.1 % at 15 N, 2.8 % at 40 N on the left foot).  Loads beyond
    the linearisation's peak (about 250 N per channel) or the channel polynomial's reach are refused."""
    qn = np.asarray(loads, dtype=float) / cal.kgf
    L0, L1, L2 = cal.L
    p = qn / L2
    with np.errstate(all="ignore"):
        for _ in range(30):
            f = L0 * p**3 + L1 * p**2 + L2 * p - qn
            p = p - f / (3 * L0 * p**2 + 2 * L1 * p + L2)
        resid = np.abs(L0 * p**3 + L1 * p**2 + L2 * p - qn)
    # NaN, no convergence, or the root on the far side of zero (the linearisation peaks near 250 N)
    bad = np.flatnonzero(~(resid <= 1e-9 * np.maximum(np.abs(qn), 1.0)) | (p * qn < 0))
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"no raw FSR value gives load {qn[i] * cal.kgf:.4g} N on channel {i} (beyond the load "
                         "linearisation's range)")
    raw = np.empty(4)
    for i in range(4):
        A, B, C = cal.a[i], cal.b[i], cal.c[i] - p[i]
        if abs(A) < 1e-15:
            raw[i] = -C / B
            continue
        disc = B * B - 4 * A * C
        if not (disc >= 0):
            raise ValueError(f"no raw FSR value gives load {qn[i] * cal.kgf:.4g} N on channel {i} (its polynomial "
                             f"a s^2 + b s + c never reaches {p[i]:.1f})")
        roots = np.array([(-B + np.sqrt(disc)) / (2 * A), (-B - np.sqrt(disc)) / (2 * A)])
        raw[i] = roots[np.argmin(np.abs(roots - 400.0))]
    return raw


def raw_from_zmp(cal: FSRCalibration, force: float, x: float, y: float) -> np.ndarray:
    """Raw FSR values CH0..CH3 whose calibration gives (about) this foot force and ZMP: loads split as
    q0 = Q a b, q1 = Q a (1 - b), q2 = Q (1 - a) b, q3 = Q (1 - a)(1 - b) with a = (y + MY) / LY (front
    share), b = (x + MX) / LX, then :func:`raw_from_loads`."""
    a = (y + cal.MY) / cal.LY
    b = (x + cal.MX) / cal.LX
    return raw_from_loads(cal, force * np.array([a * b, a * (1 - b), (1 - a) * b, (1 - a) * (1 - b)]))
