"""From marker recordings to pendulum trials (paper section II): checks, gap filling, zero-lag
filtering, lab axes, the marker set's points, sagittal projection, the pendulum fitted per subject.

Rules (docs/method.md):
* the points the pendulum needs (ankle, knee, hip, shoulder, foot) come from the marker table's
  alternatives (``humans.markers``); the markers of the chosen alternatives must be present (with
  ``require_all_labels``, every labelled marker); a gap of at most ``max_gap_frames`` is filled by a
  cubic spline through the valid samples (at either end, by holding the nearest valid value); a
  longer gap is refused, naming file, marker and frames;
* the frame rate is the file's (the table's ``frame_rate_hz`` for CSV), 50..1000 Hz; markers are
  low-passed by a zero-lag 4th-order Butterworth (``cutoff_hz`` in Hz, 6 Hz by default) at that rate,
  then resampled onto the analysis grid (``ANALYSIS_RATE_HZ``);
* lab axes: given in the table or found from the data (vertical: the axis along which the markers
  spread most; forward: heel to toe); a given axis the data contradict is refused with the evidence;
  C7 (or the shoulder) must rise to a human height (0.9..2.3 m) or the units are wrong;
* sagittal plane: the forward and vertical axes; left and right markers are averaged;
* pendulum links: ankle -> knee -> hip -> mid-chest (halfway between hip and shoulder); lengths are the
  per-subject medians over all frames of all trials; masses from body mass by Dempster's table; foot
  length from the foot landmarks (``humans.markers.FOOT_LANDMARKS``, positions in ``anthropometry.FOOT``).

Data checks (a wrong trial is refused with file, marker and frames rather than turned into a profile):
no marker may move faster than ``MAX_MARKER_SPEED`` between two frames (a spike or a swapped label);
frames that repeat the previous one exactly while the markers move on both sides (a doubled
recording) are refused; the hip must rise by ``MIN_HIP_RISE`` somewhere in the recording (a sit-down,
a time-reversed trial or a trial without movement is not a stand-up); a participant who faces the
other way along the forward axis (toes behind the ankle) is mirrored, and the trial's ``notes`` say
so.  In the CSV layout the frame column must count up by one.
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

from hoap3.userfiles import read_user_text

from .anthropometry import DEMPSTER_WINTER, FOOT, Subject, support_from_foot_length
from .c3d import C3DError, MarkerData
from .markers import MarkerTable, alternative_landmarks, load_marker_table
from .pelvis import harrington_hjc

__all__ = ["SagittalTrial", "prepare_markers", "sagittal_trial", "fit_subject_pendulum", "read_markers_csv",
           "read_subject_table", "read_subject_rows", "trial_files", "SubjectPendulum", "SubjectTableError",
           "MAX_MARKER_SPEED", "MIN_HIP_RISE", "ANALYSIS_RATE_HZ", "RATE_RANGE_HZ", "select_points", "lab_axes",
           "sagittal_heading", "lateral_axis", "HEADING_NOTE_DEG",
           "TRIAL_SUFFIXES", "subject_from_meta", "check_subject_meta"]

log = logging.getLogger(__name__)

#: m/s: no marker on a person rising from a chair moves this fast (a hand swing peaks near 3 m/s)
MAX_MARKER_SPEED = 10.0
#: m: the hip must rise by this much somewhere in a recording of stand-ups
MIN_HIP_RISE = 0.10
#: Hz: every trial is resampled onto this grid after filtering (the synthetic cohort's rate)
ANALYSIS_RATE_HZ = 240.0
#: Hz: the frame rates read
RATE_RANGE_HZ = (50.0, 1000.0)
#: where each foot landmark lies along the foot from the ankle, as a fraction of foot length
FOOT_AT = {"HEEL": -FOOT["heel"], "TOE": FOOT["toe"], "MT1": FOOT["metatarsals"], "MT2": FOOT["metatarsals"],
           "MT5": FOOT["metatarsals"]}
#: subject ids: they name the trial files <id>_*.c3d, so no glob characters and no '_'
_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9.-]*\Z")
_COL = {"x": 0, "y": 1, "z": 2}


class SubjectTableError(C3DError):
    """A subject table (``subjects.csv``) that cannot be used; the message names file, line and column."""


def _runs(mask):
    """(start, stop) index pairs of the True runs of a boolean array."""
    d = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _sides(md: MarkerData, table: MarkerTable, landmark: str) -> list[str]:
    """The tool names of ``landmark``'s markers (L_/R_ or single) that the table labels and the file has."""
    names = [landmark] if landmark in ("C7", "SACR") else [f"L_{landmark}", f"R_{landmark}"]
    return [n for n in names if table.labels.get(n) in md.points]


def _note(md: MarkerData, text: str) -> None:
    """``text`` in the recording's notes once (select_points runs for each step that needs the points)."""
    if text not in md.notes:
        md.notes.append(text)


def select_points(md: MarkerData, table: MarkerTable) -> dict:
    """For each point the pendulum needs, the alternative used and its markers (tool names):
    {point: (alternative, [markers])}; refuses a recording in which no alternative is complete."""
    table = table.for_labels(md.points, md.path, C3DError)[0]
    if table.require_all:
        for name, label in table.labels.items():
            if label not in md.points:
                raise C3DError(f"{md.path}: marker {name} (label {label!r}) is missing; labels in the file: "
                               f"{', '.join(sorted(md.points)[:30])}{table.missing_hint()}")
    out = {}
    for point, alts in table.points.items():
        if point == "foot":
            have = [(a, _sides(md, table, a)) for a in alts]
            have = [(a, s) for a, s in have if s]
            if len(have) >= 2:
                out[point] = ("+".join(a for a, _ in have), [n for _, s in have for n in s])
                continue
        else:
            for alt in alts:
                if alt == "ASIS+PSIS":
                    asis, psis, sacr = (_sides(md, table, "ASIS"), _sides(md, table, "PSIS"),
                                        _sides(md, table, "SACR"))
                    if len(asis) == 2 and (len(psis) == 2 or sacr):
                        out[point] = (alt, asis + (psis if len(psis) == 2 else sacr))
                        break
                elif _sides(md, table, alt):
                    out[point] = (alt, _sides(md, table, alt))
                    break
        if point in out:                          # one side of a bilateral landmark only: said (no left/right mean)
            for a in out[point][0].split("+"):
                if a not in ("C7", "SACR", "ASIS+PSIS") and len(_sides(md, table, a)) == 1:
                    missing = [n for n in _names(a) if n not in _sides(md, table, a)]
                    _note(md, f"{md.path}: the {point} from one side only ({_sides(md, table, a)[0]}): "
                                    + ", ".join(f"{n} (label {table.labels.get(n)!r})" for n in missing)
                                    + " not in the file")
        if point in out and point != "foot":      # a preferred alternative the table names but the file lacks: said
            skipped = [a for a in alts[:alts.index(out[point][0])]
                       if any(n in table.labels for n in _names(a))]
            if skipped:
                labels = [repr(table.labels[n]) for a in skipped for n in _names(a) if n in table.labels]
                _note(md, f"{md.path}: the {point} from {out[point][0]}: the table's preferred "
                                f"{', '.join(skipped)} ({', '.join(labels)}) not complete in the file")
        if point not in out:
            tried = "; ".join(f"{a} (labels {', '.join(repr(table.labels[n]) for n in _names(a) if n in table.labels) or 'none in the table'})"
                              for a in alts)
            need = "any two of " if point == "foot" else ""
            raise C3DError(f"{md.path}: no markers for the {point}: tried {need}{tried}; labels in the file: "
                           f"{', '.join(sorted(md.points)[:30])}{table.missing_hint()}")
    return out


def _names(alt: str) -> list[str]:
    parts = alternative_landmarks(alt)
    return [n for p in parts for n in ([p] if p in ("C7", "SACR") else [f"L_{p}", f"R_{p}"])]


def prepare_markers(md: MarkerData, table: MarkerTable) -> dict:
    """The markers the pendulum's points use (plus C7 when the file has it), by this tool's names, gaps
    filled and low-passed, in metres (K, 3), at the file's frame rate."""
    if not (RATE_RANGE_HZ[0] <= md.rate <= RATE_RANGE_HZ[1]):
        raise C3DError(f"{md.path}: frame rate {md.rate:g} Hz is outside {RATE_RANGE_HZ[0]:g}..{RATE_RANGE_HZ[1]:g} Hz")
    k = md.n_frames
    if k < 0.75 * md.rate:
        raise C3DError(f"{md.path}: {k} frames is too short for a stand-up (needs >= 0.75 s)")
    table = table.for_labels(md.points, md.path, C3DError)[0]
    chosen = select_points(md, table)
    names = list(dict.fromkeys([n for _, ns in chosen.values() for n in ns] + _sides(md, table, "C7")))
    if table.require_all:
        names += [n for n in table.labels if n not in names]
    raw = {}
    for name in names:
        raw[name] = np.asarray(md.points[table.labels[name]], dtype=float)
        _check_speed(md.path, name, raw[name], md.rate)
    _check_doubled_frames(md.path, raw)
    out = {}
    t = np.arange(k)
    gap_limit = table.gap_limit(md.rate)
    if not table.cutoff_hz < 0.99 * md.rate / 2:
        raise C3DError(f"{md.path}: the marker table's cutoff_hz = {table.cutoff_hz:g} Hz is not below the Nyquist "
                       f"frequency of this {md.rate:g} Hz recording ({md.rate / 2:g} Hz): lower it (6 Hz is usual)")
    b, a = butter(2, table.cutoff_hz / (md.rate / 2))   # run forward and back: 4th order, zero lag
    for name in names:
        xyz = raw[name].copy()
        bad = np.any(~np.isfinite(xyz), axis=1)
        if bad.all():
            raise C3DError(f"{md.path}: marker {name} has no valid sample (all {k} frames missing)")
        for s, e in _runs(bad):
            if e - s > gap_limit:
                raise C3DError(f"{md.path}: marker {name} is missing in frames {s + 1}..{e} ({e - s} frames); "
                               f"gaps of at most {gap_limit} frames are filled")
        if bad.any():
            good = ~bad
            spline = CubicSpline(t[good], xyz[good], axis=0)
            inner = bad & (t > t[good][0]) & (t < t[good][-1])
            xyz[inner] = spline(t[inner])
            xyz[t < t[good][0]] = xyz[good][0]
            xyz[t > t[good][-1]] = xyz[good][-1]
        out[name] = filtfilt(b, a, xyz, axis=0)
    return out


def _check_speed(path, name, xyz, rate) -> None:
    """Refuse a marker that moves faster than MAX_MARKER_SPEED between two consecutive valid frames,
    across a gap too (the distance over the frames between them: a label swapped during an occlusion,
    the marker back on another landmark after the gap, is a jump the gap must not hide)."""
    valid = np.flatnonzero(~np.any(np.isnan(xyz), axis=1))     # NaN: missing; inf: a jump
    if valid.size < 2:
        return
    frames = np.diff(valid)
    with np.errstate(invalid="ignore", over="ignore"):
        dist = np.linalg.norm(np.diff(xyz[valid], axis=0), axis=1)
    speed = dist * rate / frames
    fast = np.flatnonzero(speed > MAX_MARKER_SPEED)
    if fast.size:
        k = int(fast[0])
        a, b = int(valid[k]) + 1, int(valid[k + 1]) + 1
        across = "" if b == a + 1 else f" across a gap of {b - a - 1} missing frames"
        raise C3DError(f"{path}: marker {name} jumps by {dist[k]:.3g} m from frame {a} to frame {b}{across} "
                       f"({speed[k]:.3g} m/s; no marker on a person moves faster than {MAX_MARKER_SPEED:g} m/s): "
                       "a spike or a swapped label")


def _check_doubled_frames(path, raw: dict) -> None:
    """Refuse a recording in which frames repeat the previous one exactly while the markers move on both
    sides (every frame written twice, or a lower rate padded by repetition).  Quiet standing repeats in
    long runs, and measured markers never repeat to the bit in single frames."""
    same = np.logical_and.reduce([np.all((xyz[1:] == xyz[:-1]) | (np.isnan(xyz[1:]) & np.isnan(xyz[:-1])), axis=1)
                                  for xyz in raw.values()])
    iso = np.flatnonzero(same[1:-1] & ~same[:-2] & ~same[2:]) + 1      # index into same: frame k + 1 repeats k
    if iso.size > 0.05 * (same.size + 1):                # (a trial has >= 180 frames: that is >= 9 repeats)
        frames = ", ".join(str(int(k) + 2) for k in iso[:5])
        raise C3DError(f"{path}: {iso.size} single frames (frames {frames}, ...) repeat the frame before them "
                       "exactly while the markers move on both sides: a doubled or padded recording, not "
                       "the lab's frame rate")


def _mean(m: dict, names: list[str]):
    return sum(m[n] for n in names) / len(names)


def _points3d(m: dict, chosen: dict, up) -> dict:
    """Lab positions (K, 3) of ankle, knee, hip, shoulder and each foot landmark (sides averaged; a foot
    landmark of one side only is taken against that side's own ankle, then put on the ankles' mean: a
    side's missing heel or toe must not turn the foot by half the ankles' spacing)."""
    out = {}
    ankle = chosen.get("ankle", ("", []))[1]
    own = {n[0]: m[n] for n in ankle if n[:2] in ("L_", "R_")}
    for point, (alt, names) in chosen.items():
        if point == "foot":
            for lm in alt.split("+"):
                ns = [n for n in names if n.endswith(lm)]
                if ankle and all(n[0] in own for n in ns):
                    out["foot_" + lm] = _mean(m, ankle) + sum(m[n] - own[n[0]] for n in ns) / len(ns)
                else:
                    out["foot_" + lm] = _mean(m, ns)
        elif alt == "ASIS+PSIS":
            back = [n for n in names if not n.endswith("ASIS")]            # L/R PSIS, or the sacrum
            hjc = harrington_hjc(m["L_ASIS"], m["R_ASIS"], _mean(m, back), up)
            out[point] = (hjc["L"] + hjc["R"]) / 2
        else:
            out[point] = _mean(m, names)
    return out


def _foot_vector(p3: dict):
    """Per frame, the foot's heel-to-toe vector scaled as foot length (K, 3): least squares of
    landmark - ankle = a_i * foot over the foot landmarks at fractions a_i (``FOOT_AT``)."""
    lms = [k[5:] for k in p3 if k.startswith("foot_")]
    num = sum(FOOT_AT[lm] * (p3["foot_" + lm] - p3["ankle"]) for lm in lms)
    return num / sum(FOOT_AT[lm] ** 2 for lm in lms)


def _axis_name(col: int, sign: float) -> str:
    return ("-" if sign < 0 else "") + "xyz"[col]


def lab_axes(path, p3: dict, table: MarkerTable, markers: dict) -> tuple:
    """(vertical column, sign, forward column, sign, notes): from the table, or found from the data where
    it says "auto"; a given axis the data contradict is refused with the evidence."""
    allm = np.stack([v for v in markers.values()])                     # (M, K, 3)
    spread = np.median(allm.max(axis=0) - allm.min(axis=0), axis=0)    # per lab axis, over frames
    vcol = int(np.argmax(spread))
    vsign = 1.0 if np.median(p3["shoulder"][:, vcol] - p3["ankle"][:, vcol]) >= 0 else -1.0
    ev = ", ".join(f"{'xyz'[c]}: {spread[c]:.2f} m" for c in range(3))
    found_v = _axis_name(vcol, vsign)
    if table.vertical_axis != "auto":
        if table.vertical_axis != found_v:
            raise C3DError(f"{path}: the marker table says vertical_axis = {table.vertical_axis}, but the markers of "
                           f"this trial are spread most along {found_v} (lowest to highest marker, median over frames: "
                           f"{ev}; shoulder above ankle along {found_v}): set vertical_axis = \"{found_v}\" or \"auto\"")
    foot = np.median(_foot_vector(p3), axis=0)
    horiz = [c for c in range(3) if c != vcol]
    fcol = max(horiz, key=lambda c: abs(foot[c]))
    fsign = 1.0 if foot[fcol] >= 0 else -1.0
    notes = []
    if table.forward_axis == "auto":
        return vcol, vsign, fcol, fsign, notes
    gcol, gsign = _COL[table.forward_axis[-1]], (-1.0 if table.forward_axis.startswith("-") else 1.0)
    fev = ", ".join(f"{'xyz'[c]}: {foot[c] * 1e3:+.0f} mm" for c in range(3))
    if gcol == vcol or (gcol != fcol and abs(foot[gcol]) < 0.5 * abs(foot[fcol])):
        raise C3DError(f"{path}: the marker table says forward_axis = {table.forward_axis}, but heel to toe points "
                       f"along {_axis_name(fcol, fsign)} (foot vector {fev}; vertical {found_v}): set forward_axis = "
                       f"\"{_axis_name(fcol, fsign)}\" or \"auto\"")
    if foot[gcol] * gsign < 0:                 # the participant faces the other way along the forward axis
        axis = table.forward_axis
        other = axis[1:] if axis.startswith("-") else "-" + axis
        notes.append(f"{path}: the participant faces {other}, not {axis} (metatarsals {abs(foot[gcol]) * FOOT['metatarsals'] * 1e3:.0f} "
                     f"mm behind the ankle along {axis}): mirrored the forward axis for this trial")
        log.warning(notes[-1])
        gsign = -gsign
    return vcol, vsign, gcol, gsign, notes


#: a participant facing further than this off the lab's forward axis gets a note (the sagittal plane is
#: taken along the feet whatever the angle)
HEADING_NOTE_DEG = 10.0


def lateral_axis(m: dict, chosen: dict) -> tuple[np.ndarray | None, str]:
    """(right-minus-left vector (3,), median over frames, and what it is of) of the first left/right pair
    among the hip's markers (the pelvis: ASIS, trochanters or hip centres), else the ankles'; (None, "")
    when neither point has both sides."""
    for point in ("hip", "ankle"):
        names = chosen.get(point, ("", []))[1]
        for lm in dict.fromkeys(n[2:] for n in names if n[:2] in ("L_", "R_")):
            if f"L_{lm}" in names and f"R_{lm}" in names:
                return np.median(m[f"R_{lm}"] - m[f"L_{lm}"], axis=0), f"{point} ({lm})"
    return None, ""


def sagittal_heading(p3: dict, vcol: int, fcol: int, fsign: float, lateral=None, vsign: float = 1.0
                     ) -> tuple[np.ndarray, float]:
    """(forward unit vector (3,), its angle [deg] from the lab axis ``fsign`` * ``fcol``) of a trial,
    signed along the forward axis: perpendicular to the body's ``lateral`` axis (right minus left,
    :func:`lateral_axis`: the pelvis) in the horizontal plane when given, else the horizontal direction of
    the heel-to-toe vector (median over frames, the two feet averaged, so their toe-out cancels).  The
    sagittal plane is this and the vertical: a participant not facing a lab axis is not projected onto
    one (at 30 deg off that shortened the thigh by 6 % and bent the angles by 4 deg), and a foot turned
    out alone does not turn the plane when the pelvis gives it."""
    lat = None if lateral is None else np.asarray(lateral, float).copy()
    if lat is not None:
        lat[vcol] = 0.0
    if lat is not None and np.linalg.norm(lat) > 0.05:     # a pair at least 5 cm apart across the body
        up = np.zeros(3)
        up[vcol] = vsign
        h = np.cross(up, lat)
    else:
        h = np.median(_foot_vector(p3), axis=0)
    h[vcol] = 0.0
    norm = float(np.linalg.norm(h))
    axis = np.zeros(3)
    axis[fcol] = fsign
    if not norm > 0:                       # no horizontal foot (cannot happen past lab_axes): the lab axis
        return axis, 0.0
    h /= norm
    if h @ axis < 0:
        h = -h
    across = h.copy()
    across[fcol] = 0.0
    return h, float(np.degrees(np.arctan2(np.linalg.norm(across), abs(h[fcol]))))


@dataclass
class SagittalTrial:
    """Sagittal joint centres (K, 2) [m] (forward, up), the analysis rate and where they came from."""
    points: dict       # ankle, knee, hip, midchest, shoulder, metatarsals
    rate: float
    path: str
    description: str = ""
    notes: list = field(default_factory=list)    # what the reader changed (e.g. mirrored), for the log
    meta: dict = field(default_factory=dict)     # axes and alternatives used, the file's metadata
    cop: tuple | None = None                     # measured centre of pressure: (t [s], forward [m], F_up [N])

    @property
    def t(self):
        return np.arange(self.points["ankle"].shape[0]) / self.rate

    def link_vectors(self):
        p = self.points
        return [p["knee"] - p["ankle"], p["hip"] - p["knee"], p["midchest"] - p["hip"]]

    def angles(self) -> np.ndarray:
        """Absolute link angles q (K, 3) [rad] from vertical, forward positive."""
        return np.column_stack([np.arctan2(v[:, 0], v[:, 1]) for v in self.link_vectors()])


def _max_rise(z) -> tuple[float, int, int]:
    """The largest rise of z (a later sample above an earlier one): (rise, index low, index high)."""
    low = np.minimum.accumulate(z)
    k = int(np.argmax(z - low))
    return float(z[k] - low[k]), int(np.argmin(z[:k + 1])), k


def sagittal_trial(md: MarkerData, table: MarkerTable | None = None) -> SagittalTrial:
    """Checked, filled and filtered markers -> sagittal joint centres (L/R averaged) of one recording, on
    the analysis grid (``ANALYSIS_RATE_HZ``)."""
    table, matched = (table or load_marker_table()).for_labels(md.points, md.path, C3DError)
    m = prepare_markers(md, table)
    chosen = select_points(md, table)
    used = {n: m[n] for _, ns in chosen.values() for n in ns}
    # the vertical for the Harrington frame's sign: found from the spread first (the sign of 'up' only)
    p3 = _points3d(m, {k: v for k, v in chosen.items() if v[0] != "ASIS+PSIS"}, np.zeros(3))
    if "hip" not in p3:
        p3["hip"] = np.zeros_like(p3["ankle"])
    allm = np.stack(list(used.values()))
    vcol0 = int(np.argmax(np.median(allm.max(axis=0) - allm.min(axis=0), axis=0)))
    up = np.zeros(3)
    up[vcol0] = 1.0 if np.median(p3["shoulder"][:, vcol0] - p3["ankle"][:, vcol0]) >= 0 else -1.0
    p3 = _points3d(m, chosen, up)
    vcol, vsign, fcol, fsign, notes = lab_axes(md.path, p3, table, used)
    top = m["C7"] if "C7" in m else p3["shoulder"]
    top_h = float(np.max(vsign * top[:, vcol]))
    if not 0.9 <= top_h <= 2.3:
        which = "C7" if "C7" in m else "the shoulder"
        raise C3DError(f"{md.path}: {which} rises to {top_h:.3g} m, not a human height (0.9..2.3 m): wrong units?")

    lateral, lat_from = lateral_axis(m, chosen)
    fwd, heading = sagittal_heading(p3, vcol, fcol, fsign, lateral, vsign)
    if heading > HEADING_NOTE_DEG:
        notes.append(f"{md.path}: the participant faces {heading:.0f} deg off the lab's {_axis_name(fcol, fsign)} "
                     f"axis ({'across the ' + lat_from if lat_from else 'heel to toe'}): the sagittal plane is "
                     "taken along it")

    def sag(p):
        return np.column_stack([p @ fwd, vsign * p[:, vcol]])

    foot = _foot_vector(p3)
    pts = {"ankle": sag(p3["ankle"]), "knee": sag(p3["knee"]), "hip": sag(p3["hip"]),
           "shoulder": sag(p3["shoulder"])}
    pts["midchest"] = (pts["hip"] + pts["shoulder"]) / 2
    foot_h = np.mean([vsign * p3[k][:, vcol] for k in p3 if k.startswith("foot_")], axis=0)
    pts["metatarsals"] = np.column_stack([pts["ankle"][:, 0] + (foot @ fwd) * FOOT["metatarsals"], foot_h])
    notes = list(md.notes) + matched + notes
    hip_from = chosen["hip"][0]
    rise, i0, i1 = _max_rise(pts["hip"][:, 1])
    if not (rise >= MIN_HIP_RISE):
        n = max(1, pts["hip"].shape[0] // 20)
        z0, z1 = float(np.median(pts["hip"][:n, 1])), float(np.median(pts["hip"][-n:, 1]))
        raise C3DError(f"{md.path}: the hip ({hip_from}) goes from {z0:.2f} m to {z1:.2f} m high over the trial; a "
                       f"stand-up raises it by at least {MIN_HIP_RISE:g} m (a sit-down, a time-reversed trial or "
                       "no movement?)")
    rate = md.rate
    if abs(rate - ANALYSIS_RATE_HZ) > 1e-3 * ANALYSIS_RATE_HZ:           # onto the analysis grid
        t_old = np.arange(md.n_frames) / rate
        t_new = np.arange(0.0, t_old[-1] + 1e-9, 1.0 / ANALYSIS_RATE_HZ)
        pts = {k: CubicSpline(t_old, v, axis=0)(t_new) for k, v in pts.items()}
        rate = ANALYSIS_RATE_HZ
    cop = None
    if md.forces is not None:
        f = md.forces
        cop = (f.t, f.cop @ fwd, vsign * f.force[:, vcol])
    meta = dict(md.meta, vertical=_axis_name(vcol, vsign), forward=_axis_name(fcol, fsign), heading_deg=heading,
                points={k: v[0] for k, v in chosen.items()}, rate_in=md.rate)
    if matched:                       # the auto table's match (landmark -> label), said in ``notes`` too
        meta["labels_matched"] = dict(table.labels)
    return SagittalTrial(pts, rate, md.path, md.description, notes, meta, cop)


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
    text = read_user_text(path, "marker CSV file", C3DError)
    try:
        rows = _csv_rows(text)
    except ValueError as exc:
        raise C3DError(f"{path}:{exc}") from None
    if len(rows) < 2 or rows[0][1][0].strip() != "frame":
        raise C3DError(f"{path}: a marker CSV starts with a header 'frame,<label>_x,<label>_y,<label>_z,...' "
                       "and has one row per frame")
    head = [h.strip() for h in rows[0][1][1:]]
    labels = [h[:-2] for h in head[::3]]
    if not head or any(not lab or head[3 * j:3 * j + 3] != [f"{lab}_x", f"{lab}_y", f"{lab}_z"]
                       for j, lab in enumerate(labels)):
        raise C3DError(f"{path}:{rows[0][0]}: header columns must come in <label>_x, <label>_y, <label>_z triples")
    dup = next((lab for j, lab in enumerate(labels) if lab in labels[:j]), None)
    if dup is not None:
        raise C3DError(f"{path}:{rows[0][0]}: marker {dup} appears twice in the header")
    data = np.empty((len(rows) - 1, len(head)))
    frames = []
    for k, (ln, r) in enumerate(rows[1:]):
        if len(r) != len(head) + 1:
            raise C3DError(f"{path}:{ln}: {len(r)} fields, the header has {len(head) + 1} (a truncated row?)")
        try:
            frames.append(int(r[0]))
        except ValueError:
            raise C3DError(f"{path}:{ln}: column 1 (frame) = {r[0]!r} is not a frame number") from None
        for j, v in enumerate(r[1:]):
            v = v.strip()
            try:
                x = np.nan if v == "" else float(v)            # "nan" in any case is NaN too
            except ValueError:
                x = np.inf
            if np.isinf(x):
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
    columns ignored; ``,`` or ``;`` separated, a ``;`` table's numbers with a decimal point or a decimal
    comma; a UTF-8 byte-order mark allowed)."""
    path = Path(path)
    text = read_user_text(path, "subject table (CSV id,mass_kg,height_m)", SubjectTableError)
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if not lines:
        raise SubjectTableError(f"{path}: empty; a subject table has the header id,mass_kg,height_m and one line "
                                "per subject")
    sep = ";" if lines[0].count(";") > lines[0].count(",") else ","
    try:
        rows = _csv_rows(text, sep)
    except ValueError as exc:
        raise SubjectTableError(f"{path}:{exc}") from None
    if not rows:
        raise SubjectTableError(f"{path}: no header (only separators)")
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
                # a ';'-separated table may write decimal commas (68,3: Excel in much of Europe)
                x = float(v.replace(",", ".", 1) if sep == ";" and v.count(",") == 1 and "." not in v else v)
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


TRIAL_SUFFIXES = (".c3d", ".trc", ".csv")


def trial_files(folder, subject: Subject, where: str = "") -> list[Path]:
    """The trial files ``<id>_*.c3d`` / ``<id>_*.trc`` / ``<id>_*.csv`` of a subject in ``folder`` (the
    suffix in any case: ``.C3D`` is what older Vicon and Motion Analysis systems write); ``where`` (e.g.
    the subject table's file:line) is put in front of the message when there are none."""
    folder = Path(folder)
    if not folder.is_dir():
        raise C3DError(f"{folder}: no such folder of trials")
    mine = sorted(f for f in folder.iterdir() if f.name.startswith(f"{subject.id}_"))
    files = [f for suf in TRIAL_SUFFIXES for f in mine if f.suffix.lower() == suf]
    if not files:
        raise SubjectTableError(f"{where + ': ' if where else ''}no trial files {subject.id}_*.c3d, {subject.id}_*.trc "
                                f"or {subject.id}_*.csv for subject {subject.id} in {folder}")
    return files


def _meta_value(v: float, what: str, path: str) -> tuple[float, str]:
    """A body mass [kg] or stature [m] from a file's metadata, its unit told by its size (kg or g; m, cm
    or mm); (value, note) or a C3DError when it fits none."""
    ranges = _RANGES["mass_kg" if what == "mass" else "height_m"]
    lo, hi = ranges[0], ranges[1]
    if lo <= v <= hi:
        return v, ""
    for scale, unit in ((1e-3, "grams" if what == "mass" else "millimetres"), (1e-2, "centimetres")):
        if what == "mass" and unit == "centimetres":
            continue
        if lo <= v * scale <= hi:
            return v * scale, f"{path}: the file's {what} {v:g} is in {unit}: read as {v * scale:g}"
    raise C3DError(f"{path}: the file's {what} = {v:g} is not a human {'body mass' if what == 'mass' else 'stature'} "
                   f"in any unit ({lo:g}..{hi:g} {ranges[2]})")


def subject_from_meta(sid: str, meta: dict, path: str) -> Subject:
    """A subject from a file's metadata (``MarkerData.meta`` mass/height), units checked."""
    mass, n1 = _meta_value(float(meta["mass"]), "mass", path)
    height, n2 = _meta_value(float(meta["height"]), "height", path)
    for n in (n1, n2):
        if n:
            log.info(n)
    return Subject(sid, mass, height)


def check_subject_meta(subject: Subject, md: MarkerData) -> None:
    """A file whose metadata gives another mass or height (> 5 %) than the subject table: said in its notes
    (the table is used)."""
    for key, have in (("mass", subject.mass), ("height", subject.height)):
        if key in md.meta:
            v, _ = _meta_value(float(md.meta[key]), key, md.path)
            if abs(v - have) > 0.05 * have:
                md.notes.append(f"{md.path}: the file's {key} {v:g} differs from the subject table's {have:g} for "
                                f"{subject.id}: used the table's")
