"""Demonstrations to the OCP's target: a folder of trials (C3D or the documented CSV) plus a subject
table -> per-trial reward profiles -> per-subject means -> the all-subject mean and std (Fig. 5).

The built-in cohort (:func:`build_cohort`) writes the SYNTHETIC trials of ``humans.synthetic`` as real
C3D files and runs this same reading path on them.  Per subject the torque range of eq. 16 is the
largest |u_i| over that subject's trials (paper: "we used (6) to obtain the maximum and minimum
torque"), symmetric about zero so that zero torque is the best reward.
"""
from __future__ import annotations

import hashlib
import logging
import tempfile
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hoap3.signals import smooth_derivatives
from ocp.reward import RewardWeights
from .anthropometry import COHORT, Subject
from .c3d import C3DError, MarkerData, read_markers
from .markers import MarkerTable, MarkerTableError, labels_matched_note, load_marker_table
from .profiles import (S_GRID, SubjectProfile, TargetProfile, subject_profile, target_profile, trial_dynamics,
                       trial_profile)
from .reader import (TRIAL_SUFFIXES, SubjectTableError, check_subject_meta, fit_subject_pendulum, read_markers_csv,
                     read_subject_rows, sagittal_trial, subject_from_meta, trial_files)
from .segment import find_rises
from .synthetic import SYNTHETIC_LABEL, write_synthetic_cohort
from .trc import read_grf, read_trc

log = logging.getLogger(__name__)

__all__ = ["CohortResult", "build_cohort", "process_folder", "detect_onset_end", "ONSET_SPEED", "read_trial_file",
           "ForcePlateCheck"]

ONSET_SPEED = np.radians(5.0)   # rad/s: movement starts/ends when the fastest link passes this speed


def detect_onset_end(t, qd, threshold: float = ONSET_SPEED) -> tuple[float, float]:
    """Onset: first sample where max_i |q_i'| exceeds ``threshold``; end: last such sample."""
    fast = np.max(np.abs(qd), axis=1) > threshold
    if not np.any(fast):
        raise ValueError(f"no movement: no link moves faster than {np.degrees(threshold):.1f} deg/s")
    idx = np.flatnonzero(fast)
    return float(t[idx[0]]), float(t[idx[-1]])


@dataclass
class CohortResult:
    target: TargetProfile
    subjects: list[SubjectProfile]
    pendulums: dict
    wall_time: float
    label: str = ""
    trials: dict = field(default_factory=dict)   # trial name (file name, #k for the k-th rise) -> (t, q, onset, end)
    notes: list = field(default_factory=list)    # what the reader changed (e.g. a mirrored trial), for the log
    segmentation: dict = field(default_factory=dict)   # file name -> segment.Segmentation
    force_plates: dict = field(default_factory=dict)   # trial name -> ForcePlateCheck
    rises: dict = field(default_factory=dict)          # trial name -> segment.Rise (onset, seat-off, end)


def _refuse_duplicate_trials(files: dict) -> None:
    """The same recording twice (a copy under another name) would weigh its subject's profile silently;
    C3D and CSV exports of one trial have different bytes, so the markers are not compared."""
    seen = {}
    for subject, paths in files.items():
        for path in paths:
            if not Path(path).is_file():                 # a directory or a broken link: the reader names it
                continue
            digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()
            if digest in seen:
                raise C3DError(f"{path}: the same bytes as {seen[digest]}: a trial counted twice would weigh "
                               f"subject {subject}'s profile; remove one")
            seen[digest] = path


def _labels_matched(tr) -> tuple[str | None, tuple | None]:
    """(the note an ``auto`` table's match wrote in this trial's notes, the match as a key) from the
    trial's metadata (``meta["labels_matched"]``, landmark -> label); (None, None) without a match."""
    labels = tr.meta.get("labels_matched")
    if labels is None:
        return None, None
    return labels_matched_note(tr.path, labels), tuple(sorted(labels.items()))


def _matched_once(notes: list, matched: dict) -> list:
    """``notes`` with each distinct match of the auto table (a key of ``matched``, standing in ``notes``
    where its first file's note stood) said once, with the number of files and the first of them."""
    out = []
    for n in notes:
        if isinstance(n, tuple):
            paths = matched[n]
            where = paths[0] if len(paths) == 1 else f"{paths[0]} and {len(paths) - 1} more file(s)"
            n = labels_matched_note(where, dict(n))
        out.append(n)
    return out


# one recording exported several ways (P1_01.c3d + P1_01.trc, the OpenSim workflow): the first suffix here is
# used; the C3D is the recording itself (with its plates and subject metadata), the others are exports
_EXPORT_ORDER = (".c3d", ".trc", ".csv")


def _one_file_per_trial(files: dict) -> list:
    """Files of a subject that share a stem but differ in suffix are one trial: the first by _EXPORT_ORDER
    is kept in ``files`` (in place), the others are dropped and said.  Returns the notes."""
    notes = []
    for subject, paths in files.items():
        by_stem = {}
        for f in paths:
            by_stem.setdefault(Path(f).stem, []).append(Path(f))
        drop = set()
        for stem, same in by_stem.items():
            if len(same) < 2:
                continue
            same = sorted(same, key=lambda f: (_EXPORT_ORDER.index(f.suffix.lower())
                                               if f.suffix.lower() in _EXPORT_ORDER else len(_EXPORT_ORDER), f.name))
            keep, rest = same[0], same[1:]
            drop.update(rest)
            others = ", ".join(f.name for f in rest)
            notes.append(f"{keep}: one trial with {others} (the same name in another format or case: an export or "
                         f"a copy of it): {keep.name} used, {others} not (nor a .mot beside it); move a file out of "
                         "the folder to use another")
            log.info(notes[-1])
        files[subject] = [f for f in paths if Path(f) not in drop]
    return notes


def _forces_on_the_trc_clock(md: MarkerData, path: Path) -> None:
    """A TRC's Time starts at ``first_time`` (a trimmed trial: 0.2 s) and a .mot beside it is on the same
    clock (OpenSim reads them together): the plate's time is shifted with the markers', which the analysis
    counts from the first frame.  A .mot that does not cover the recording's time span is said; one as long
    as the recording but starting a frame or more before or after it (a TRC timed Frame# / DataRate, its
    first frame at 1 / DataRate, against a .mot from 0; or a .mot re-zeroed) is said with the offset, both
    files named, and read on the same clock all the same: which file's clock is off the data cannot tell."""
    t0 = float(md.meta.get("first_time", 0.0))           # a CSV has no time column: its first frame is 0 s
    f = md.forces
    span = (t0, t0 + (md.n_frames - 1) / md.rate)
    tf = (float(f.t[0]), float(f.t[-1]))
    tol = 1.0 / md.rate
    where = f"{path.name}'s frames ({span[0]:g}..{span[1]:g} s{', its Time column' if 'first_time' in md.meta else ''})"
    offset = tf[0] - span[0]
    if tf[0] > span[1] or tf[1] < span[0]:
        md.notes.append(f"{f.path}: its time ({tf[0]:g}..{tf[1]:g} s) does not overlap {where}: not on the same "
                        "clock? the plate cannot be matched in time")
    elif abs((tf[1] - tf[0]) - (span[1] - span[0])) < tol and abs(offset) >= 0.5 * tol:
        n = abs(offset) * md.rate
        frames = f"{n:.0f}" if abs(n - round(n)) < 0.01 else f"{n:.3g}"
        md.notes.append(f"{f.path}: its time ({tf[0]:g}..{tf[1]:g} s) covers only part of {where}: as long as the "
                        f"recording but starting {abs(offset):g} s ({frames} TRC frame(s) at {md.rate:g} Hz) "
                        f"{'before' if offset < 0 else 'after'} it: the two files' clocks may be that far apart (a TRC "
                        "timed Frame#/DataRate, its first frame at 1/DataRate, or a .mot re-zeroed); read on the same "
                        f"clock (OpenSim's), not shifted: if the two start together, make {Path(f.path).name}'s time "
                        f"column and {path.name}'s Time agree")
    elif tf[0] > span[0] + tol or tf[1] < span[1] - tol:
        md.notes.append(f"{f.path}: its time ({tf[0]:g}..{tf[1]:g} s) covers only part of {where}; read on the "
                        "same clock (OpenSim's)")
    f.t = f.t - t0


def read_trial_file(path, table) -> MarkerData:
    """One recording by its suffix: C3D, TRC (with a GRF ``.mot``/``.sto`` beside it: ``<stem>.mot``,
    ``<stem>_grf.mot``, ...) or the documented CSV (at the table's ``frame_rate_hz``)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".c3d":
        md = read_markers(path)
    elif suffix == ".trc":
        md = read_trc(path)
    elif suffix == ".csv":
        md = read_markers_csv(path, table.frame_rate_hz)
    else:
        raise C3DError(f"{path}: not a .c3d, .trc or .csv recording")
    if md.forces is None and suffix != ".c3d":
        for name in (f"{path.stem}.mot", f"{path.stem}.sto", f"{path.stem}_grf.mot", f"{path.stem}_grf.sto"):
            if os.path.lexists(path.parent / name):     # a folder, FIFO or broken link there is refused, not skipped
                md.forces = read_grf(path.parent / name)
                md.notes.extend(md.forces.notes)
                _forces_on_the_trc_clock(md, path)
                break
    return md


@dataclass
class ForcePlateCheck:
    """The measured centre of pressure against the pendulum's ZMP over one rise (both from the ankle)."""
    trial: str
    s: np.ndarray            # normalised time of the rise
    cop: np.ndarray          # [m] forward of the ankle, measured
    zmp: np.ndarray          # [m] forward of the ankle, the pendulum's
    rmse: float              # [m] over the whole rise
    rmse_after_seat_off: float
    seat_off_s: float


def _force_plate_check(name, tr, rise, xz) -> ForcePlateCheck | None:
    """``xz``: the pendulum's ZMP [m] on the samples onset..end of the rise."""
    tf, x_cop, f_up = tr.cop
    t = tr.t
    sel = (t >= rise.onset) & (t <= rise.end)
    cop = np.interp(t[sel], tf, x_cop, left=np.nan, right=np.nan) - tr.points["ankle"][sel, 0]
    s = (t[sel] - rise.onset) / (rise.end - rise.onset)
    ok = np.isfinite(cop) & np.isfinite(xz)
    if ok.sum() < 10 or not np.isfinite(cop).all():      # the plate must cover the whole rise
        return None
    after = ok & (t[sel] >= rise.seat_off)
    rm = float(np.sqrt(np.mean((cop[ok] - xz[ok]) ** 2)))
    ra = float(np.sqrt(np.mean((cop[after] - xz[after]) ** 2))) if after.any() else float("nan")
    return ForcePlateCheck(name, S_GRID, np.interp(S_GRID, s[ok], cop[ok]), np.interp(S_GRID, s[ok], xz[ok]), rm, ra,
                           float((rise.seat_off - rise.onset) / (rise.end - rise.onset)))


def _subjects_from_files(folder: Path, table) -> list:
    """No subject table: subjects from the files' metadata (C3D SUBJECTS:MASS/HEIGHT), id from the file
    name ``<id>_*``."""
    rows = {}
    for f in sorted(folder.iterdir()):
        if f.suffix.lower() not in TRIAL_SUFFIXES or "_" not in f.name:
            continue
        sid = f.name.split("_", 1)[0]
        if sid in rows:
            continue
        md = read_trial_file(f, table) if f.suffix.lower() == ".c3d" else None
        meta = md.meta if md else {}
        if "mass" not in meta or "height" not in meta:
            raise SubjectTableError(f"{folder / 'subjects.csv'}: no such subject table, and {f} carries no body mass "
                                    "and height (C3D SUBJECTS:MASS/HEIGHT): write subjects.csv (id,mass_kg,height_m)")
        rows[sid] = ("", subject_from_meta(sid, meta, str(f)))
    if not rows:
        raise SubjectTableError(f"{folder}: no subjects.csv and no trial files <id>_*.c3d/.trc/.csv")
    return list(rows.values())


def process_folder(folder, subjects: list[Subject] | None = None, table=None,
                   weights: RewardWeights = RewardWeights(), progress=None, label: str = "") -> CohortResult:
    """Target reward profile of the trials in ``folder`` (``subjects.csv`` there unless given; without one,
    subjects from the C3D files' metadata).  ``table``: a :class:`MarkerTable`, a preset name or a TOML
    path; default ``markers.toml`` in the folder if there is one, else the ``auto`` table (the labels matched
    by name: the paper's, Plug-in Gait's, OpenSim's and Qualisys' names among them).  Each rise of a
    recording is one trial; sit-downs are skipped (the notes say how many)."""
    t0 = time.perf_counter()
    folder = Path(folder)
    if not folder.is_dir():
        raise C3DError(f"{folder}: no such folder of trials")
    if table is None:
        table = folder / "markers.toml" if os.path.lexists(folder / "markers.toml") else None   # not skipped when bad
    if not isinstance(table, MarkerTable):
        try:
            table = load_marker_table("auto") if table is None else load_marker_table(table)
        except MarkerTableError as exc:
            raise C3DError(str(exc)) from None
    if subjects:
        rows = [("", s) for s in subjects]
    elif (folder / "subjects.csv").exists():
        table_path = folder / "subjects.csv"
        rows = [(f"{table_path}:{ln}", s) for ln, s in read_subject_rows(table_path)]
    else:
        rows = _subjects_from_files(folder, table)
    files = {s.id: trial_files(folder, s, where) for where, s in rows}   # every subject has trials, before any work
    _refuse_duplicate_trials(files)
    used = {f for fs in files.values() for f in fs}        # (before the exports of one trial are dropped)
    profiles, pendulums, trials_out, notes, segs, plates, rises_out = [], {}, {}, [], {}, {}, {}
    matched = {}                        # the auto table's distinct matches -> their files, in order
    notes.extend(_one_file_per_trial(files))
    descs = set()
    for f in sorted(folder.iterdir()):        # a recording of a subject the table does not list is said, not lost
        if f.suffix.lower() in TRIAL_SUFFIXES and "_" in f.name and f not in used and f.name != "subjects.csv":
            notes.append(f"{f}: not used: no subject {f.name.split('_')[0]!r} in the subject table")
    for _, subj in rows:
        sag = []
        for f in files[subj.id]:
            md = read_trial_file(f, table)
            check_subject_meta(subj, md)
            sag.append(sagittal_trial(md, table))
            said, key = _labels_matched(sag[-1])
            for n in sag[-1].notes:
                if key is None or n != said:
                    notes.append(n)
                else:                                     # said once per distinct match, at its first file
                    if key not in matched:
                        notes.append(key)
                    matched.setdefault(key, []).append(sag[-1].path)
            descs.add(sag[-1].description)
        pend = fit_subject_pendulum(subj, sag)
        pendulums[subj.id] = pend
        prepared = []
        for tr in sag:
            q, qd, qdd = smooth_derivatives(tr.t, tr.angles(), 0.05, 3)
            seg = find_rises(tr.t, tr.points["hip"][:, 1], qd, ONSET_SPEED, trunk=q[:, 2])
            name = Path(tr.path).name
            for when, side in seg.cut:
                notes.append(f"{tr.path}: the rise at {when:.2f} s is cut by the recording's {side} (moving at its "
                             f"{'first' if side == 'start' else 'last'} sample): left out, not a trial")
                log.warning(notes[-1])
            if not seg.rises and seg.cut:
                raise C3DError(f"{tr.path}: no whole rise: {len(seg.cut)} rise(s) cut by the recording's start or end "
                               "(the capture started after the participant began to rise, or stopped before they "
                               "stood still)")
            if not seg.rises:
                raise C3DError(f"{tr.path}: no rise found: the hip never goes from seated (below "
                               f"{seg.levels[0]:.2f} m) to standing (above {seg.levels[1]:.2f} m) with a link moving "
                               f"faster than {np.degrees(ONSET_SPEED):.1f} deg/s")
            segs[name] = seg
            if seg.sit_downs or len(seg.rises) > 1:
                notes.append(f"{tr.path}: {len(seg.rises)} rise(s) used as trials, {seg.sit_downs} sit-down(s) skipped")
                log.info(notes[-1])
            for j, rise in enumerate(seg.rises):
                key = name if len(seg.rises) == 1 else f"{name}#{j + 1}"
                prepared.append((key, tr, q, qd, qdd, rise))
                trials_out[key] = (tr.t, q, rise.onset, rise.end)
                rises_out[key] = rise
        u_max, dyn = np.zeros(3), []
        for _, tr, q, qd, qdd, rise in prepared:                 # the dynamics once per trial
            sel = (tr.t >= rise.onset) & (tr.t <= rise.end)
            dyn.append(trial_dynamics(q[sel], qd[sel], qdd[sel], pend.m, pend.l, pend.ankle_height))
            u_max = np.maximum(u_max, np.abs(dyn[-1][2]).max(axis=0))
        tps = [trial_profile(tr.t, q, qd, qdd, rise.onset, rise.end, pend.as_dict(), pend.support, u_max, weights,
                             dynamics=d) for (_, tr, q, qd, qdd, rise), d in zip(prepared, dyn)]
        for (key, tr, q, qd, qdd, rise), d in zip(prepared, dyn):
            if tr.cop is not None:
                chk = _force_plate_check(key, tr, rise, d[0])
                if chk is not None:
                    plates[key] = chk
                else:                         # a plate that does not cover the rise: said, not silently dropped
                    tf = tr.cop[0]
                    notes.append(f"{key}: no force-plate check: the plate's samples ({tf[0]:.2f}..{tf[-1]:.2f} s) "
                                 f"do not cover the rise ({rise.onset:.2f}..{rise.end:.2f} s)"
                                 if len(tf) else f"{key}: no force-plate check: the plate has no samples")
        profiles.append(subject_profile(subj.id, tps))
        if progress:
            progress(subj.id, len(tps))
    if not label:
        label = SYNTHETIC_LABEL if any("SYNTHETIC" in d for d in descs) else f"recorded trials in {folder}"
    notes = _matched_once(notes, matched)
    return CohortResult(target_profile(profiles, label=label), profiles, pendulums, time.perf_counter() - t0, label,
                        trials_out, notes, segs, plates, rises_out)


def build_cohort(seed: int = 2013, n_trials: int = 20, subjects: tuple[Subject, ...] = COHORT,
                 weights: RewardWeights = RewardWeights(), progress=None, folder=None) -> CohortResult:
    """The built-in SYNTHETIC cohort: written as C3D files (into ``folder``, or a temporary one) and
    read back through :func:`process_folder`."""
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        where = Path(folder) if folder else Path(tmp)
        write_synthetic_cohort(where, seed=seed, n_trials=n_trials, subjects=subjects)
        res = process_folder(where, list(subjects), weights=weights, progress=progress, label=SYNTHETIC_LABEL)
    res.wall_time = time.perf_counter() - t0
    return res
