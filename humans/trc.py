"""OpenSim TRC marker files (the common text export of motion capture) and OpenSim ``.mot``/``.sto`` ground
reaction files, read and written.

TRC layout (tab separated)::

    PathFileType  4  (X/Y/Z)  name.trc
    DataRate  CameraRate  NumFrames  NumMarkers  Units  OrigDataRate  OrigDataStartFrame  OrigNumFrames
    100.00    100.00      1000       21          mm     100.00        1                   1000
    Frame#  Time  C7  <tab> <tab>  L_ACRO ...
                  X1  Y1  Z1       X2 ...
    <optional blank line>
    1       0.000 ...

The header keys may come in any order and real exporters add or drop some; ``DataRate`` and ``Units``
(mm, cm or m) are required.  ``NumFrames``/``NumMarkers`` that disagree with the table are ignored (the
rows and the labels count) and said in the notes.  Empty cells are missing samples; trailing empty
columns, CRLF line ends and blank trailing lines are accepted; a space-separated file is refused naming
the line (it cannot hold an empty cell).  ``Frame#`` must count up by one and each ``Time`` must be
T0 + k / DataRate within the rounding of the digits it is written with (``_check_time``); the first
Time T0 is kept (``meta["first_time"]``: a ``.mot`` on the same clock is shifted with it).

GRF ``.mot``/``.sto``: a header ending in ``endheader``, then a tab- or space-separated table with a
``time`` column and, per plate, ``ground_force_v{x,y,z}`` [N] and ``ground_force_p{x,y,z}`` [m] (OpenSim's
names) with any plate tag before or inside them (``1_``, ``r_``, ``L_``, ``ground_force_r_vx``); the plates'
forces are summed and their centres of pressure combined by vertical force.  A plate with only some of
its six columns is refused.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from pathlib import Path

import numpy as np

from hoap3.atomic import write_atomic
from hoap3.userfiles import read_user_text
from .c3d import C3DError, MarkerData, zero_gaps
from .markers import strip_label_prefixes

__all__ = ["read_trc", "write_trc", "ForcePlateData", "read_grf", "write_grf", "TRC_UNITS", "PLATE_LOADED_N"]

TRC_UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}


def _text(path: Path, what: str) -> str:
    return read_user_text(path, what, C3DError)


def _number(path, ln, col, name, v, what):
    v = v.strip()
    if v == "":
        return np.nan
    try:
        x = float(v)
    except ValueError:
        x = np.inf
    if np.isinf(x):
        raise C3DError(f"{path}:{ln}: column {col} ({name}) = {v!r} is not {what}")
    return x


def _need_tabs(path, i: int, line: str, what: str) -> None:
    """A line of several fields without a tab: the file is space-separated (which cannot hold the empty
    cell of a missing sample); said with the line, not as a missing key."""
    if "\t" not in line and len(line.split()) > 1:
        raise C3DError(f"{path}:{i + 1}: no tab in this line ({what}): a TRC file is tab-separated (a "
                       f"space-separated one cannot hold the empty cell of a missing sample); found {line[:50]!r}")


def _frame_number(v: str) -> float:
    """A Frame# cell as a whole number (NaN when it is not one: '1.5', 'abc', '')."""
    try:
        x = float(v)
    except ValueError:
        return np.nan
    return x if np.isfinite(x) and x == round(x) and abs(x) < 2.0 ** 53 else np.nan


def _half_unit(v: str) -> float:
    """Half the last decimal place a number is written to: '0.004' -> 0.0005, '8.3e-03' -> 5e-05, '2' -> 0.5."""
    try:
        e = Decimal(v.strip()).as_tuple().exponent
    except InvalidOperation:
        return 0.0
    return 0.5 * 10.0 ** e if isinstance(e, int) else 0.0


def _check_time(path, cells, t, frames, lnos, rate: float, rate_text: str, notes: list) -> None:
    """The Time column against Frame# and DataRate: every time must be within the rounding of the digits it
    is written with (plus float noise) of T0 + k / DataRate for one start T0, k counting from the first
    row.  A DataRate written with non-zero decimals ('29.97') is taken as rounded too (its error grows
    with k); '100.00' or '120' is exact.  A skipped or repeated frame, or a DataRate that is not the
    Time column's rate, is refused naming the line; a Time column too coarse to show a skipped frame is
    said in the notes (Frame# is then the only check)."""
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        k = int(bad[0])
        raise C3DError(f"{path}:{lnos[k]}: column 2 (Time) = {str(cells[k])!r}: every frame needs its time in s")
    if t.size < 2:
        return
    h = np.array([_half_unit(v) for v in cells])
    try:
        rd = Decimal(rate_text.strip())
        rate_rounded = isinstance(rd.as_tuple().exponent, int) and rd != rd.to_integral_value()
    except InvalidOperation:
        rate_rounded = False
    hr = _half_unit(rate_text) if rate_rounded else 0.0
    dstep = hr / (rate * max(rate - hr, rate / 2))         # bound on |1/rate_true - 1/DataRate|
    k = np.arange(t.size)
    tol = h + k * dstep + 1e-6 + 1.2e-7 * np.abs(t)       # float noise: ~ float32 printing
    r = t - k / rate
    lo, hi = np.maximum.accumulate(r - tol), np.minimum.accumulate(r + tol)
    fail = np.flatnonzero(lo > hi)
    if fail.size:
        j = int(fail[0])
        step = t[j] - t[j - 1]
        if abs(step - 1.0 / rate) > max(0.5 / rate, h[j] + h[j - 1] + dstep + 2e-6 + 2.4e-7 * abs(t[j])):
            raise C3DError(f"{path}:{lnos[j]}: Time steps from {t[j - 1]:g} s to {t[j]:g} s between frames "
                           f"{frames[j - 1]} and {frames[j]}; DataRate = {rate:g} Hz says {1 / rate:g} s (a skipped "
                           "or repeated frame?)")
        implied = (t.size - 1) / (t[-1] - t[0]) if t[-1] != t[0] else float("nan")
        raise C3DError(f"{path}:{lnos[j]}: Time = {t[j]:g} s at frame {frames[j]}, {j} frame(s) after Time "
                       f"{t[0]:g} s: DataRate = {rate:g} Hz says {t[0] + j / rate:g} s (beyond the rounding of the "
                       f"written digits); over the file the Time column runs at {implied:.6g} Hz: fix DataRate or "
                       "Time")
    typ = float(np.median(h))
    if 2 * typ >= 0.5 / rate:
        notes.append(f"{path}: Time is written rounded to {2 * typ:g} s, too coarse at {rate:g} Hz to show a skipped "
                     "or repeated frame: Frame# is the only check")


def read_trc(path) -> MarkerData:
    """Every marker of a TRC file in metres (K, 3), the file's DataRate; refuses what it cannot use with the
    file, line, column and marker named."""
    path = Path(path)
    lines = _text(path, "TRC marker file").replace("\r\n", "\n").replace("\r", "\n").split("\n")
    if not lines[0].startswith("PathFileType"):
        raise C3DError(f"{path}:1: a TRC file starts with 'PathFileType'; this one starts with {lines[0][:30]!r}")
    if len(lines) < 5:
        raise C3DError(f"{path}: {len(lines)} lines: a TRC file has 5 header lines, then one row per frame")
    for i, what in ((1, "header keys"), (2, "header values"), (3, "column names")):
        _need_tabs(path, i, lines[i], what)
    keys = [k.strip() for k in lines[1].split("\t")]
    vals = [v.strip() for v in lines[2].split("\t")]
    head = {k: (vals[i] if i < len(vals) else "") for i, k in enumerate(keys) if k}
    notes = []
    for need in ("DataRate", "Units"):
        if need not in head:
            raise C3DError(f"{path}:2: header key {need} is missing (keys: {', '.join(head) or 'none'})")
    try:
        rate = float(head["DataRate"])
    except ValueError:
        rate = np.nan
    if not (np.isfinite(rate) and rate > 0):
        raise C3DError(f"{path}:3: DataRate = {head['DataRate']!r}: not a positive frame rate in Hz")
    unit = head["Units"].strip().lower()
    if unit not in TRC_UNITS:
        raise C3DError(f"{path}:3: Units = {head['Units']!r}; this tool reads mm, cm or m")
    names = [c.strip() for c in lines[3].split("\t")]
    if len(names) < 2 or names[0] != "Frame#" or names[1] != "Time":
        raise C3DError(f"{path}:4: the column line starts with 'Frame#<tab>Time'; found {lines[3][:40]!r}")
    labels = []
    for j in range(2, len(names), 3):
        if names[j]:
            labels.append(names[j])
        elif any(names[j:]):
            raise C3DError(f"{path}:4: column {j + 1} is empty where a marker name should start a triplet "
                           "(names stand every third column)")
    if not labels:
        raise C3DError(f"{path}:4: no marker names")
    labels = strip_label_prefixes(labels, f"{path}:4", C3DError, notes=notes)
    dup = next((lab for j, lab in enumerate(labels) if lab in labels[:j]), None)
    if dup is not None:
        raise C3DError(f"{path}:4: marker {dup} appears twice")
    if "NumMarkers" in head and head["NumMarkers"] != str(len(labels)):
        notes.append(f"{path}: NumMarkers = {head['NumMarkers']} in the header, {len(labels)} marker names: used the names")
    ncol = 2 + 3 * len(labels)
    rows, lnos = [], []
    for ln, line in enumerate(lines[5:], start=6):
        if not line.strip():
            continue
        r = line.split("\t")
        while len(r) > ncol and not r[-1].strip():
            r.pop()                                              # trailing empty columns
        if len(r) != ncol:
            _need_tabs(path, ln - 1, line, "frame's fields")
            raise C3DError(f"{path}:{ln}: {len(r)} fields, the header has {ncol} (Frame#, Time and 3 per marker; "
                           "a truncated row?)")
        rows.append(r)
        lnos.append(ln)
    if not rows:
        raise C3DError(f"{path}: no frames")
    cells = np.array(rows, dtype=str)
    cells = np.char.strip(cells)
    frames = np.array([_frame_number(v) for v in cells[:, 0]], dtype=float)
    if not np.isfinite(frames).all():
        k = int(np.flatnonzero(~np.isfinite(frames))[0])
        raise C3DError(f"{path}:{lnos[k]}: column 1 (Frame#) = {str(cells[k, 0])!r} is not a frame number")
    frames = frames.astype(np.int64)
    jump = np.flatnonzero(np.diff(frames) != 1)
    if jump.size:
        k = int(jump[0]) + 1
        raise C3DError(f"{path}:{lnos[k]}: frame {frames[k]} follows frame {frames[k - 1]}: Frame# must count up by one")
    num = np.where(cells[:, 1:] == "", "nan", cells[:, 1:])
    try:
        vals = num.astype(float)
    except ValueError:
        vals = None
    if vals is None or np.isinf(vals).any():                # find the first bad cell, for the message
        for i, r in enumerate(cells):
            _number(path, lnos[i], 2, "Time", r[1], "a time in s")
            for j, v in enumerate(r[2:]):
                _number(path, lnos[i], j + 3, f"{labels[j // 3]} {'XYZ'[j % 3]}", v, f"a position in {unit}")
        raise C3DError(f"{path}: a cell is not a number")              # (not reached: a cell above fails)
    times, data = vals[:, 0], vals[:, 1:]
    frames = frames.tolist()
    _check_time(path, cells[:, 1], np.asarray(times), frames, lnos, rate, head["DataRate"], notes)
    if "NumFrames" in head and head["NumFrames"] != str(len(data)):
        notes.append(f"{path}: NumFrames = {head['NumFrames']} in the header, {len(data)} rows: used the rows")
    arr = np.asarray(data) * TRC_UNITS[unit]
    pts = {lab: arr[:, 3 * j:3 * j + 3] for j, lab in enumerate(labels)}
    for xyz in pts.values():
        xyz[zero_gaps(xyz)] = np.nan                    # 0, 0, 0: a gap (as in a C3D)
    return MarkerData(pts, rate, str(path), notes=notes,
                      meta={"units": unit, "first_frame": frames[0], "first_time": float(times[0])})


def write_trc(path, points: dict, rate: float, units: str = "mm", first_frame: int = 1) -> Path:
    """Write markers (K, 3) [m] as a TRC file in ``units`` (NaN: an empty cell)."""
    if units not in TRC_UNITS:
        raise ValueError(f"units {units!r}: use mm, cm or m")
    path = Path(path)
    labels = list(points)
    k = next(iter(points.values())).shape[0]
    scale = 1.0 / TRC_UNITS[units]
    out = [f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
           "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
           f"{rate:.2f}\t{rate:.2f}\t{k}\t{len(labels)}\t{units}\t{rate:.2f}\t{first_frame}\t{k}",
           "Frame#\tTime\t" + "\t".join(f"{lab}\t\t" for lab in labels),
           "\t\t" + "\t".join(f"X{j + 1}\tY{j + 1}\tZ{j + 1}" for j in range(len(labels))),
           ""]
    arr = np.concatenate([points[lab] for lab in labels], axis=1) * scale
    fmt = "%.5f" if units == "m" else "%.3f"
    for i in range(k):
        cells = ["" if not np.isfinite(v) else fmt % v for v in arr[i]]
        out.append(f"{first_frame + i}\t{i / rate:.6f}\t" + "\t".join(cells))
    return write_atomic(path, "\n".join(out) + "\n")


@dataclass
class ForcePlateData:
    """Ground reaction summed over the plates: time [s], force (K, 3) [N], centre of pressure (K, 3) [m]
    (NaN where the vertical force is too small to place it), in the lab frame of the markers."""
    t: np.ndarray
    force: np.ndarray
    cop: np.ndarray
    path: str
    vertical: int = 2             # lab column of the vertical axis (for the CoP weighting)
    notes: list = field(default_factory=list)   # what the reader noticed and how it was read


# OpenSim's ExternalForce reads a force as <identifier>x/y/z: "ground_force_v" and "ground_force_p" with any
# plate or foot tag before or inside them, as exporters write them: 1_ground_force_vx (OpenSim's example
# data), r_/l_/R_/L_ground_force_vx, ground_force_r_vx / ground_force_1_vx (OpenSim 4's C3D export)
_GRF = re.compile(r"^(?:(\w+?)_)?ground_force_(?:(\w+?)_)?([vp])([xyz])$", re.IGNORECASE)


#: N: a plate with less vertical force than this carries nobody (its CoP is not placed; combine_plates)
PLATE_LOADED_N = 20.0


def combine_plates(t, plates: list, path: str, vertical: int, min_force: float = PLATE_LOADED_N) -> ForcePlateData:
    """One force and centre of pressure from several plates [(force (K,3), cop (K,3))]: forces add, the CoP
    is the vertical-force-weighted mean (a plate with < ``min_force`` N under it does not count)."""
    force = sum(f for f, _ in plates)
    num = np.zeros_like(force)
    den = np.zeros(force.shape[0])
    unknown = np.zeros(force.shape[0], bool)
    for f, p in plates:
        w = np.where(np.abs(f[:, vertical]) >= min_force, f[:, vertical], 0.0)
        # a loaded plate without its CoP, or a plate without its force, leaves the combined CoP unknown
        # (not pulled to the origin by nan_to_num, nor placed on the other plates alone)
        unknown |= ((w != 0) & ~np.isfinite(p).all(axis=1)) | ~np.isfinite(f[:, vertical])
        num += np.nan_to_num(p) * w[:, None]
        den += w
    with np.errstate(invalid="ignore", divide="ignore"):
        cop = np.where((np.abs(den)[:, None] >= min_force) & ~unknown[:, None], num / den[:, None], np.nan)
    return ForcePlateData(np.asarray(t, float), force, cop, str(path), vertical)


def read_grf(path, vertical: int | None = None) -> ForcePlateData:
    """An OpenSim GRF ``.mot``/``.sto`` file: plates combined (see :func:`combine_plates`).  ``vertical``: the
    lab column of gravity's axis (found from the largest mean |force| when None)."""
    path = Path(path)
    lines = _text(path, "GRF .mot/.sto file").replace("\r\n", "\n").replace("\r", "\n").split("\n")
    try:
        end = next(i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader")
    except StopIteration:
        raise C3DError(f"{path}: no 'endheader' line: not an OpenSim .mot/.sto file") from None
    hi = next((i for i in range(end + 1, len(lines)) if lines[i].strip()), None)   # the column line
    if hi is None:
        raise C3DError(f"{path}: nothing after 'endheader'")
    cols = lines[hi].split()
    hl = hi + 1
    low = [c.lower() for c in cols]
    dup = next((j for j, c in enumerate(low) if c in low[:j]), None)
    if dup is not None:                   # two plates under one name would be one plate, the other lost
        raise C3DError(f"{path}:{hl}: column {cols[dup]} appears twice (columns {low.index(low[dup]) + 1} and "
                       f"{dup + 1}): each plate's columns need their own names (1_ground_force_vx, ...)")
    if "time" not in low:
        raise C3DError(f"{path}:{hl}: no 'time' column (columns: {', '.join(cols[:8])} ...)")
    plates = {}
    for j, c in enumerate(cols):
        m = _GRF.match(c)
        if m:
            name = f"{m.group(1) + '_' if m.group(1) else ''}ground_force_{m.group(2) + '_' if m.group(2) else ''}"
            plates.setdefault(name, {})[(m.group(3) + m.group(4)).lower()] = j
    need = [a + b for a in "vp" for b in "xyz"]
    for name, v in plates.items():        # a plate left out would move the combined CoP: refused, not dropped
        if not all(n in v for n in need):
            raise C3DError(f"{path}:{hl}: plate {name}*: has {', '.join(name + n for n in need if n in v)} but not "
                           f"{', '.join(name + n for n in need if n not in v)}: each plate needs its force (v) and "
                           "centre of pressure (p); fix or remove this .mot to use the markers alone")
    if not plates:
        raise C3DError(f"{path}:{hl}: no complete plate: need ground_force_vx/vy/vz and ground_force_px/py/pz "
                       "columns (any plate tag before or inside the name: 1_, r_, ground_force_l_ ...)")
    rows, lnos = [], []
    for ln, line in enumerate(lines[hi + 1:], start=hi + 2):
        if not line.strip():
            continue
        r = line.split()
        if len(r) != len(cols):
            raise C3DError(f"{path}:{ln}: {len(r)} fields, the column line has {len(cols)}")
        rows.append(r)
        lnos.append(ln)
    if len(rows) < 2:
        raise C3DError(f"{path}: fewer than 2 rows of data")
    try:
        a = np.array(rows, dtype=str).astype(float)
    except ValueError:
        a = None
    if a is None or np.isinf(a).any():                     # name the first bad cell
        for ln, r in zip(lnos, rows):
            for j, v in enumerate(r):
                _number(path, ln, j + 1, cols[j], v, "a number")
        raise C3DError(f"{path}: a cell is not a number")  # (not reached)
    t = a[:, low.index("time")]
    bad = np.flatnonzero(~(np.isfinite(t[1:]) & (np.diff(t) > 0)))
    if not np.isfinite(t[0]) or bad.size:
        k = 0 if not np.isfinite(t[0]) else int(bad[0]) + 1
        raise C3DError(f"{path}:{lnos[k]}: time = {rows[k][low.index('time')]}"
                       + (f" after {rows[k - 1][low.index('time')]}" if k else "") + ": the time column must increase")
    fp = [(a[:, [v["vx"], v["vy"], v["vz"]]], a[:, [v["px"], v["py"], v["pz"]]]) for v in plates.values()]
    if vertical is None:
        vertical = int(np.argmax(np.abs(sum(f for f, _ in fp)).mean(axis=0)))
    out = combine_plates(t, fp, str(path), vertical)
    cop = out.cop[np.isfinite(out.cop).all(axis=1)][:, [c for c in range(3) if c != vertical]]
    if len(cop):                # OpenSim's ground_force_p* are in metres; a CoP in mm would be 1000x off
        spread = float(np.max(np.subtract(*np.percentile(cop, [99, 1], axis=0))))
        far = float(np.max(np.abs(np.median(cop, axis=0))))
        if spread > 5.0 or far > 50.0:                    # said, not refused: the plates are only a check
            out.notes.append(f"{path}: the centre of pressure spans {spread:.4g} m and lies {far:.4g} m "
                             "from the lab origin: ground_force_p* are read in metres (OpenSim's unit); millimetres? "
                             "the force-plate check is then meaningless")
    # the header's counts, as TRC's NumFrames: a disagreement is noted (the rows and columns are used)
    head = dict(ln.split("=", 1) for ln in (x.strip() for x in lines[:end]) if "=" in ln)
    for key, have, what in (("nRows", len(rows), "rows"), ("nColumns", len(cols), "columns")):
        if key in head and head[key].strip() != str(have):
            out.notes.append(f"{path}: {key} = {head[key].strip()} in the header, {have} {what}: used the {what}")
    return out


def write_grf(path, t, force, cop, plates: int = 1) -> Path:
    """Write a ground reaction (K, 3) [N] with its centre of pressure (K, 3) [m] as an OpenSim ``.mot``;
    ``plates`` > 1 splits it evenly over that many plates (same CoP), as two feet on two plates."""
    path = Path(path)
    k = len(t)
    names = ["time"]
    for i in range(plates):
        pre = "" if i == 0 else f"{i}_"
        names += [f"{pre}ground_force_v{a}" for a in "xyz"] + [f"{pre}ground_force_p{a}" for a in "xyz"]
    out = [path.name, "version=1", f"nRows={k}", f"nColumns={len(names)}", "inDegrees=yes", "endheader",
           "\t".join(names)]
    f = np.asarray(force) / plates
    for i in range(k):
        cells = [f"{t[i]:.6f}"] + ([f"{v:.6f}" for v in f[i]] + [f"{v:.6f}" for v in np.nan_to_num(cop[i])]) * plates
        out.append("\t".join(cells))
    return write_atomic(path, "\n".join(out) + "\n")
