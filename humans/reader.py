"""From marker recordings to pendulum trials (paper section II): checks, gap filling, zero-lag
filtering, sagittal projection, the pendulum fitted per subject, angles and their derivatives.

Rules (docs/method.md):
* every one of the 21 markers must be present; a gap (missing samples) of at most ``max_gap_frames``
  is filled by a cubic spline through the valid samples (at either end of the trial, by holding the
  nearest valid value); a longer gap is refused, naming file, marker and frames;
* the frame rate must equal the lab's (``markers.toml``); C7 must rise to a human height
  (0.9..2.3 m) or the units are wrong;
* markers are low-passed by a zero-lag 4th-order Butterworth (``cutoff_hz``, 6 Hz by default);
* sagittal plane: the lab's forward axis and z; left and right markers are averaged;
* pendulum links: ankle (LMAL) -> knee (LEPI) -> hip (GTRO) -> mid-chest (halfway between GTRO and
  ACRO); lengths are the per-subject medians over all frames of all trials; masses from body mass by
  Dempster's table; foot length from the metatarsal markers (``anthropometry.FOOT``);
* movement onset and end: the fastest link's angular speed crosses 5 deg/s (``cohort.detect_onset_end``).

Data checks (a wrong trial is refused with file, marker and frames rather than turned into a profile):
no marker may move faster than ``MAX_MARKER_SPEED`` between two frames (a spike or a swapped label);
frames that repeat the previous one exactly while the markers move on both sides (a doubled
recording) are refused; the hip must rise by ``MIN_HIP_RISE`` (a sit-down, a time-reversed trial or a
trial without movement is not a stand-up); a participant who faces the other way along the forward
axis (metatarsals behind the ankle) is mirrored, and the trial's ``notes`` say so.  In the CSV layout
the frame column must count up by one.
"""
from __future__ import annotations

import csv
import io
import logging
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import butter, filtfilt

from .anthropometry import DEMPSTER_WINTER, FOOT, Subject, support_from_foot_length
from .c3d import C3DError, MarkerData
from .markers import MARKERS, MarkerTable, load_marker_table

__all__ = ["SagittalTrial", "prepare_markers", "sagittal_trial", "fit_subject_pendulum", "read_markers_csv",
           "read_subject_table", "read_subject_rows", "trial_files", "SubjectPendulum", "SubjectTableError",
           "MAX_MARKER_SPEED", "MIN_HIP_RISE"]

log = logging.getLogger(__name__)

#: m/s: no marker on a person rising from a chair moves this fast (a hand swing peaks near 3 m/s)
MAX_MARKER_SPEED = 10.0
#: m: the hip (GTRO) must be this much higher at the end of a stand-up than at its start
MIN_HIP_RISE = 0.10
#: subject ids: they name the trial files <id>_*.c3d, so no glob characters and no '_'
_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9.-]*\Z")


class SubjectTableError(C3DError):
    """A subject table (``subjects.csv``) that cannot be used; the message names file, line and column."""


def _runs(mask):
    """(start, stop) index pairs of the True runs of a boolean array."""
    d = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def prepare_markers(md: MarkerData, table: MarkerTable) -> dict:
    """The 21 markers by this tool's names, gaps filled and low-passed, in metres (K, 3)."""
    if not (abs(md.rate - table.frame_rate_hz) <= 1e-3 * table.frame_rate_hz):
        raise C3DError(f"{md.path}: frame rate {md.rate:g} Hz, the lab's is {table.frame_rate_hz:g} Hz "
                       "(markers.toml [lab] frame_rate_hz)")
    k = md.n_frames
    if k < 3 * table.frame_rate_hz * 0.25:
        raise C3DError(f"{md.path}: {k} frames is too short for a stand-up (needs >= 0.75 s)")
    raw = {}
    for name in MARKERS:
        label = table.labels[name]
        if label not in md.points:
            raise C3DError(f"{md.path}: marker {name} (label {label!r}) is missing; labels in the file: "
                           f"{', '.join(sorted(md.points)[:30])}")
        raw[name] = np.asarray(md.points[label], dtype=float)
        _check_speed(md.path, name, raw[name], md.rate)
    _check_doubled_frames(md.path, raw)
    out = {}
    t = np.arange(k)
    fs = md.rate
    b, a = butter(2, table.cutoff_hz / (fs / 2))        # run forward and back: 4th order, zero lag
    for name in MARKERS:
        xyz = raw[name].copy()
        bad = np.any(~np.isfinite(xyz), axis=1)
        if bad.all():
            raise C3DError(f"{md.path}: marker {name} has no valid sample (all {k} frames missing)")
        for s, e in _runs(bad):
            if e - s > table.max_gap_frames:
                raise C3DError(f"{md.path}: marker {name} is missing in frames {s + 1}..{e} ({e - s} frames); "
                               f"gaps of at most {table.max_gap_frames} frames are filled")
        if bad.any():
            good = ~bad
            spline = CubicSpline(t[good], xyz[good], axis=0)
            inner = bad & (t > t[good][0]) & (t < t[good][-1])
            xyz[inner] = spline(t[inner])
            xyz[t < t[good][0]] = xyz[good][0]
            xyz[t > t[good][-1]] = xyz[good][-1]
        out[name] = filtfilt(b, a, xyz, axis=0)
    c7_top = float(np.max(out["C7"][:, 2]))
    if not 0.9 <= c7_top <= 2.3:
        raise C3DError(f"{md.path}: C7 rises to {c7_top:.3g} m, not a human height (0.9..2.3 m): wrong units?")
    return out


def _check_speed(path, name, xyz, rate) -> None:
    """Refuse a marker that jumps faster than MAX_MARKER_SPEED between two consecutive valid frames."""
    with np.errstate(invalid="ignore", over="ignore"):
        speed = np.linalg.norm(np.diff(xyz, axis=0), axis=1) * rate
    fast = np.flatnonzero(speed > MAX_MARKER_SPEED)                  # NaN (a missing sample) is no jump
    if fast.size:
        k = int(fast[0])
        raise C3DError(f"{path}: marker {name} jumps by {speed[k] / rate:.3g} m from frame {k + 1} to frame {k + 2} "
                       f"({speed[k]:.3g} m/s; no marker on a person moves faster than {MAX_MARKER_SPEED:g} m/s): "
                       "a spike or a swapped label")


def _check_doubled_frames(path, raw: dict) -> None:
    """Refuse a recording in which frames repeat the previous one exactly while the markers move on both
    sides (every frame written twice, or a lower rate padded by repetition).  Quiet standing repeats in
    long runs, and measured markers never repeat to the bit in single frames."""
    same = None
    for xyz in raw.values():
        eq = np.all((xyz[1:] == xyz[:-1]) | (np.isnan(xyz[1:]) & np.isnan(xyz[:-1])), axis=1)
        same = eq if same is None else same & eq
    if same is None or same.size < 3:
        return
    iso = np.flatnonzero(same[1:-1] & ~same[:-2] & ~same[2:]) + 1      # index into same: frame k + 1 repeats k
    if iso.size >= 3 and iso.size > 0.05 * (same.size + 1):
        frames = ", ".join(str(int(k) + 2) for k in iso[:5])
        raise C3DError(f"{path}: {iso.size} single frames (frames {frames}, ...) repeat the frame before them "
                       "exactly while the markers move on both sides: a doubled or padded recording, not "
                       "the lab's frame rate")


def _sagittal(p, axis: str):
    sign = -1.0 if axis.startswith("-") else 1.0
    col = {"x": 0, "y": 1}[axis[-1]]
    return np.column_stack([sign * p[:, col], p[:, 2]])


@dataclass
class SagittalTrial:
    """Sagittal joint centres (K, 2) [m], the frame rate and where they came from."""
    points: dict       # ankle, knee, hip, midchest, shoulder, metatarsals
    rate: float
    path: str
    description: str = ""
    notes: list = field(default_factory=list)    # what the reader changed (e.g. mirrored), for the log

    @property
    def t(self):
        return np.arange(self.points["ankle"].shape[0]) / self.rate

    def link_vectors(self):
        p = self.points
        return [p["knee"] - p["ankle"], p["hip"] - p["knee"], p["midchest"] - p["hip"]]

    def angles(self) -> np.ndarray:
        """Absolute link angles q (K, 3) [rad] from vertical, forward positive."""
        return np.column_stack([np.arctan2(v[:, 0], v[:, 1]) for v in self.link_vectors()])


def sagittal_trial(md: MarkerData, table: MarkerTable | None = None) -> SagittalTrial:
    """Checked, filled and filtered markers -> sagittal joint centres (L/R averaged) of one trial."""
    table = table or load_marker_table()
    m = prepare_markers(md, table)
    s = {n: _sagittal(v, table.forward_axis) for n, v in m.items()}

    def mean(name):
        return (s[f"L_{name}"] + s[f"R_{name}"]) / 2

    hip, shoulder = mean("GTRO"), mean("ACRO")
    pts = {"ankle": mean("LMAL"), "knee": mean("LEPI"), "hip": hip, "shoulder": shoulder,
           "midchest": (hip + shoulder) / 2, "metatarsals": (mean("MT1") + mean("MT5")) / 2}
    notes = []
    toe = float(np.median(pts["metatarsals"][:, 0] - pts["ankle"][:, 0]))
    if toe < 0:                         # the participant faces the other way along the forward axis
        for v in pts.values():
            v[:, 0] *= -1.0
        axis = table.forward_axis
        other = axis[1:] if axis.startswith("-") else "-" + axis
        notes.append(f"{md.path}: the participant faces {other}, not {axis} (metatarsals {-toe * 1e3:.0f} mm "
                     f"behind the ankle along {axis}): mirrored the forward axis for this trial")
        log.warning(notes[-1])
    n = max(1, pts["hip"].shape[0] // 20)
    z0, z1 = float(np.median(pts["hip"][:n, 1])), float(np.median(pts["hip"][-n:, 1]))
    if not (z1 - z0 >= MIN_HIP_RISE):
        raise C3DError(f"{md.path}: the hip (GTRO) goes from {z0:.2f} m to {z1:.2f} m high over the trial; a "
                       f"stand-up raises it by at least {MIN_HIP_RISE:g} m (a sit-down, a time-reversed trial or "
                       "no movement?)")
    return SagittalTrial(pts, md.rate, md.path, md.description, notes)


@dataclass
class SubjectPendulum:
    """A subject's pendulum: masses [kg] and lengths [m] (both legs lumped), ankle height, foot, support."""
    subject: Subject
    m: np.ndarray
    l: np.ndarray
    ankle_height: float
    foot_length: float
    support: tuple
    n_frames: int = 0

    def as_dict(self) -> dict:
        return {"m": self.m, "l": self.l, "ankle_height": self.ankle_height, "foot_length": self.foot_length}


def fit_subject_pendulum(subject: Subject, trials: list[SagittalTrial], table=DEMPSTER_WINTER) -> SubjectPendulum:
    """Link lengths: medians over every frame of every trial; masses from body mass (Dempster)."""
    lengths = [np.concatenate([np.linalg.norm(tr.link_vectors()[i], axis=1) for tr in trials]) for i in range(3)]
    l_ = np.array([np.median(v) for v in lengths])
    mf = table["mass_fraction"]
    m = np.array([2 * (mf["foot"] + mf["shank"]), 2 * mf["thigh"], mf["hat"]]) * subject.mass
    ankle_h = float(np.median(np.concatenate([tr.points["ankle"][:, 1] for tr in trials])))
    d = float(np.median(np.concatenate([tr.points["metatarsals"][:, 0] - tr.points["ankle"][:, 0] for tr in trials])))
    if d <= 0:
        raise C3DError(f"{subject.id}: the metatarsal markers are not in front of the ankle (forward axis wrong?)")
    foot = d / FOOT["metatarsals"]
    return SubjectPendulum(subject, m, l_, ankle_h, foot, support_from_foot_length(foot),
                           int(sum(v.size for v in lengths[:1])))


def _read_text(path: Path, what: str, error) -> str:
    """The text of a user's file (UTF-8, a byte-order mark allowed), or ``error`` naming what is wrong."""
    if path.is_dir():
        raise error(f"{path}: is a directory, not a {what}")
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except OSError as exc:
        raise error(f"{path}: cannot be read ({exc.strerror or exc})") from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not a text file (byte {exc.start + 1} is not UTF-8); expected a {what}") from None


def _csv_rows(text: str, delimiter: str = ","):
    """(line number, fields) of the non-blank rows of a CSV text."""
    rdr = csv.reader(io.StringIO(text, newline=""), delimiter=delimiter)
    out = []
    try:
        for row in rdr:
            if any(f.strip() for f in row):
                out.append((rdr.line_num, row))
    except csv.Error as exc:
        raise ValueError(f"{rdr.line_num}: {exc}") from None
    return out


def read_markers_csv(path, rate: float) -> MarkerData:
    """The documented CSV layout: a header ``frame,<label>_x,<label>_y,<label>_z,...`` then one row per
    frame, positions in millimetres, empty or NaN for a missing sample; ``rate`` in Hz.  The frame
    column must count up by one (shuffled, repeated or missing frames are refused)."""
    path = Path(path)
    if not (np.isfinite(rate) and rate > 0):
        raise C3DError(f"{path}: frame rate {rate!r} Hz: must be a positive number")
    text = _read_text(path, "marker CSV file", C3DError)
    try:
        rows = _csv_rows(text)
    except ValueError as exc:
        raise C3DError(f"{path}:{exc}") from None
    if len(rows) < 2 or rows[0][1][0].strip() != "frame":
        raise C3DError(f"{path}: a marker CSV starts with a header 'frame,<label>_x,<label>_y,<label>_z,...' "
                       "and has one row per frame")
    head = [h.strip() for h in rows[0][1][1:]]
    if not head or len(head) % 3 or any(not h.endswith(ax) or len(h) < 3
                                        for h, ax in zip(head, ["_x", "_y", "_z"] * (len(head) // 3))) \
            or any(head[j][:-2] != head[j + 1][:-2] or head[j][:-2] != head[j + 2][:-2] for j in range(0, len(head), 3)):
        raise C3DError(f"{path}:{rows[0][0]}: header columns must come in <label>_x, <label>_y, <label>_z triples")
    labels = [head[j][:-2] for j in range(0, len(head), 3)]
    dup = sorted({lab for lab in labels if labels.count(lab) > 1})
    if dup:
        raise C3DError(f"{path}:{rows[0][0]}: marker {dup[0]} appears twice in the header")
    data = np.empty((len(rows) - 1, len(head)))
    frames = np.empty(len(rows) - 1, dtype=np.int64)
    for k, (ln, r) in enumerate(rows[1:]):
        if len(r) != len(head) + 1:
            raise C3DError(f"{path}:{ln}: {len(r)} fields, the header has {len(head) + 1} (a truncated row?)")
        try:
            frames[k] = int(r[0])
        except (ValueError, OverflowError):
            raise C3DError(f"{path}:{ln}: column 1 (frame) = {r[0]!r} is not a frame number") from None
        for j, v in enumerate(r[1:]):
            v = v.strip()
            if v in ("", "nan", "NaN", "NAN"):
                data[k, j] = np.nan
                continue
            try:
                x = float(v)
            except ValueError:
                x = np.nan
                v = v or "''"
            if not np.isfinite(x):
                raise C3DError(f"{path}:{ln}: column {j + 2} ({head[j]}) = {v!r} is not a position in mm")
            data[k, j] = x
        if k and frames[k] != frames[k - 1] + 1:
            raise C3DError(f"{path}:{ln}: frame {frames[k]} follows frame {frames[k - 1]}: the frame column must count "
                           "up by one (shuffled, repeated or missing frames are refused)")
    pts = {lab: data[:, 3 * j:3 * j + 3] * 1e-3 for j, lab in enumerate(labels)}
    return MarkerData(pts, float(rate), str(path))


_COLUMNS = ("id", "mass_kg", "height_m")
#: (low, high, unit, [(low, high, what it probably is)]) of the numeric columns
_RANGES = {"mass_kg": (20.0, 250.0, "kg", [(20e3, 250e3, "grams")]),
           "height_m": (1.0, 2.5, "m", [(100.0, 250.0, "centimetres"), (1000.0, 2500.0, "millimetres")])}


def read_subject_rows(path) -> list[tuple[int, Subject]]:
    """The subjects of a table with their line numbers: CSV with header ``id,mass_kg,height_m`` (other
    columns ignored; ``,`` or ``;`` separated; a UTF-8 byte-order mark allowed)."""
    path = Path(path)
    text = _read_text(path, "subject table (CSV id,mass_kg,height_m)", SubjectTableError)
    first = next((ln for ln in text.splitlines() if ln.strip()), "")
    sep = ";" if first.count(";") > first.count(",") else ","
    try:
        rows = _csv_rows(text, sep)
    except ValueError as exc:
        raise SubjectTableError(f"{path}:{exc}") from None
    if not rows:
        raise SubjectTableError(f"{path}: empty; a subject table has the header id,mass_kg,height_m and one line "
                                "per subject")
    hline, header = rows[0]
    names = [h.strip() for h in header]
    for need in _COLUMNS:
        if need not in names:
            raise SubjectTableError(f"{path}:{hline}: column {need!r} is missing from the header {names} (need "
                                    "id,mass_kg,height_m)")
        if names.count(need) > 1:
            raise SubjectTableError(f"{path}:{hline}: column {need!r} appears twice in the header")
    col = {n: names.index(n) for n in _COLUMNS}
    out, seen = [], {}
    for ln, r in rows[1:]:
        if len(r) != len(names):
            raise SubjectTableError(f"{path}:{ln}: {len(r)} fields, the header has {len(names)}")
        sid = r[col["id"]].strip()
        where = f"{path}:{ln}: column {col['id'] + 1} (id)"
        if not sid:
            raise SubjectTableError(f"{where} is empty")
        if not _ID.match(sid):
            raise SubjectTableError(f"{where} = {sid!r}: an id is letters, digits, '.' and '-' starting with a letter "
                                    "or digit (it names the trial files <id>_*.c3d; '*', '?', '_' or a space would "
                                    "match other subjects' files)")
        if sid in seen:
            raise SubjectTableError(f"{where} = {sid!r} is already on line {seen[sid]}")
        seen[sid] = ln
        vals = {}
        for name, (lo, hi, unit, hints) in _RANGES.items():
            v = r[col[name]].strip()
            where = f"{path}:{ln}: column {col[name] + 1} ({name})"
            try:
                x = float(v)
            except ValueError:
                raise SubjectTableError(f"{where} = {v!r} is not a number") from None
            if not (lo <= x <= hi):
                hint = next((h for a, b, h in hints if a <= x <= b and h), "")
                raise SubjectTableError(f"{where} = {v} is not a human {'body mass' if unit == 'kg' else 'stature'} "
                                        f"in {unit} ({lo:g}..{hi:g})" + (f": {hint}?" if hint else ""))
            vals[name] = x
        out.append((ln, Subject(sid, vals["mass_kg"], vals["height_m"])))
    if not out:
        raise SubjectTableError(f"{path}: no subjects (only the header)")
    return out


def read_subject_table(path) -> list[Subject]:
    """CSV with header ``id,mass_kg,height_m``; trials of subject ``id`` are the files ``<id>_*.c3d``
    (see :func:`read_subject_rows` for what is checked)."""
    return [s for _, s in read_subject_rows(path)]


def trial_files(folder, subject: Subject, where: str = "") -> list[Path]:
    """The trial files ``<id>_*.c3d`` / ``<id>_*.csv`` of a subject in ``folder``; ``where`` (e.g. the
    subject table's file:line) is put in front of the message when there are none."""
    folder = Path(folder)
    if not folder.is_dir():
        raise C3DError(f"{folder}: no such folder of trials")
    files = sorted(folder.glob(f"{subject.id}_*.c3d")) + sorted(folder.glob(f"{subject.id}_*.csv"))
    if not files:
        raise SubjectTableError(f"{where + ': ' if where else ''}no trial files {subject.id}_*.c3d or "
                                f"{subject.id}_*.csv for subject {subject.id} in {folder}")
    return files
