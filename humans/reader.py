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
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import butter, filtfilt

from .anthropometry import DEMPSTER_WINTER, FOOT, Subject, support_from_foot_length
from .c3d import C3DError, MarkerData
from .markers import MARKERS, MarkerTable, load_marker_table

__all__ = ["SagittalTrial", "prepare_markers", "sagittal_trial", "fit_subject_pendulum", "read_markers_csv",
           "read_subject_table", "trial_files", "SubjectPendulum"]


def _runs(mask):
    """(start, stop) index pairs of the True runs of a boolean array."""
    d = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def prepare_markers(md: MarkerData, table: MarkerTable) -> dict:
    """The 21 markers by this tool's names, gaps filled and low-passed, in metres (K, 3)."""
    if abs(md.rate - table.frame_rate_hz) > 1e-3 * table.frame_rate_hz:
        raise C3DError(f"{md.path}: frame rate {md.rate:g} Hz, the lab's is {table.frame_rate_hz:g} Hz "
                       "(markers.toml [lab] frame_rate_hz)")
    k = md.n_frames
    if k < 3 * table.frame_rate_hz * 0.25:
        raise C3DError(f"{md.path}: {k} frames is too short for a stand-up (needs >= 0.75 s)")
    out = {}
    t = np.arange(k)
    fs = md.rate
    b, a = butter(2, table.cutoff_hz / (fs / 2))        # run forward and back: 4th order, zero lag
    for name in MARKERS:
        label = table.labels[name]
        if label not in md.points:
            raise C3DError(f"{md.path}: marker {name} (label {label!r}) is missing; labels in the file: "
                           f"{', '.join(sorted(md.points)[:30])}")
        xyz = md.points[label].copy()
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
    return SagittalTrial(pts, md.rate, md.path, md.description)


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


def read_markers_csv(path, rate: float) -> MarkerData:
    """The documented CSV layout: a header ``frame,<label>_x,<label>_y,<label>_z,...`` then one row per
    frame, positions in millimetres, empty or NaN for a missing sample; ``rate`` in Hz."""
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except FileNotFoundError:
        raise C3DError(f"{path}: no such marker CSV file") from None
    if len(rows) < 2 or rows[0][0] != "frame":
        raise C3DError(f"{path}: a marker CSV starts with a header 'frame,<label>_x,<label>_y,<label>_z,...'")
    head = rows[0][1:]
    if len(head) % 3 or any(not h.endswith(ax) for h, ax in zip(head, ["_x", "_y", "_z"] * (len(head) // 3))):
        raise C3DError(f"{path}: header columns must come in <label>_x, <label>_y, <label>_z triples")
    try:
        data = np.array([[float(v) if v.strip() not in ("", "nan", "NaN") else np.nan for v in r[1:]]
                         for r in rows[1:]])
    except ValueError as exc:
        raise C3DError(f"{path}: not a number ({exc})") from None
    if data.shape[1] != len(head):
        raise C3DError(f"{path}: rows have {data.shape[1]} values, the header {len(head)}")
    pts = {head[3 * j][:-2]: data[:, 3 * j:3 * j + 3] * 1e-3 for j in range(len(head) // 3)}
    return MarkerData(pts, float(rate), str(path))


def read_subject_table(path) -> list[Subject]:
    """CSV with header ``id,mass_kg,height_m``; trials of subject ``id`` are the files ``<id>_*.c3d``."""
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            rows = list(csv.DictReader(fh))
    except FileNotFoundError:
        raise ValueError(f"{path}: no such subject table") from None
    out = []
    for i, r in enumerate(rows, start=2):
        try:
            out.append(Subject(r["id"].strip(), float(r["mass_kg"]), float(r["height_m"])))
        except KeyError as exc:
            raise ValueError(f"{path}: column {exc} is missing (need id,mass_kg,height_m)") from None
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}:{i}: {exc}") from None
    if not out:
        raise ValueError(f"{path}: no subjects")
    return out


def trial_files(folder, subject: Subject) -> list[Path]:
    """The trial files ``<id>_*.c3d`` / ``<id>_*.csv`` of a subject in ``folder``."""
    files = sorted(Path(folder).glob(f"{subject.id}_*.c3d")) + sorted(Path(folder).glob(f"{subject.id}_*.csv"))
    if not files:
        raise ValueError(f"{folder}: no trial files {subject.id}_*.c3d or {subject.id}_*.csv for subject {subject.id}")
    return files
