"""Demonstrations to the OCP's target: a folder of trials (C3D or the documented CSV) plus a subject
table -> per-trial reward profiles -> per-subject means -> the all-subject mean and std (Fig. 5).

The built-in cohort (:func:`build_cohort`) writes the SYNTHETIC trials of ``humans.synthetic`` as real
C3D files and runs this same reading path on them.  Per subject the torque range of eq. 16 is the
largest |u_i| over that subject's trials (paper: "we used (6) to obtain the maximum and minimum
torque"), symmetric about zero so that zero torque is the best reward.
"""
from __future__ import annotations

import hashlib

import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hoap3.signals import smooth_derivatives
from ocp.reward import RewardWeights
from .anthropometry import COHORT, Subject
from .c3d import read_markers
from .markers import load_marker_table
from .profiles import SubjectProfile, TargetProfile, subject_profile, target_profile, trial_dynamics, trial_profile
from .c3d import C3DError
from .reader import fit_subject_pendulum, read_markers_csv, read_subject_rows, sagittal_trial, trial_files
from .synthetic import SYNTHETIC_LABEL, write_synthetic_cohort

__all__ = ["CohortResult", "build_cohort", "process_folder", "detect_onset_end", "ONSET_SPEED"]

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
    trials: dict = field(default_factory=dict)   # file name -> (t, q, onset, end)
    notes: list = field(default_factory=list)    # what the reader changed (e.g. a mirrored trial), for the log


def _refuse_duplicate_trials(files: dict) -> None:
    """The same recording twice (a copy under another name) would weigh its subject's profile silently;
    C3D and CSV exports of one trial have different bytes, so the markers are not compared."""
    seen = {}
    for subject, paths in files.items():
        for path in paths:
            digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()
            if digest in seen:
                raise C3DError(f"{path}: the same bytes as {seen[digest]}: a trial counted twice would weigh "
                               f"subject {subject}'s profile; remove one")
            seen[digest] = path


def process_folder(folder, subjects: list[Subject] | None = None, table=None,
                   weights: RewardWeights = RewardWeights(), progress=None, label: str = "") -> CohortResult:
    """Target reward profile of the trials in ``folder`` (``subjects.csv`` there unless given)."""
    t0 = time.perf_counter()
    folder = Path(folder)
    if not folder.is_dir():
        raise C3DError(f"{folder}: no such folder of trials")
    if subjects:
        rows = [("", s) for s in subjects]
    else:
        table_path = folder / "subjects.csv"
        rows = [(f"{table_path}:{ln}", s) for ln, s in read_subject_rows(table_path)]
    table = table or load_marker_table()
    files = {s.id: trial_files(folder, s, where) for where, s in rows}   # every subject has trials, before any work
    _refuse_duplicate_trials(files)
    profiles, pendulums, trials_out, notes = [], {}, {}, []
    for _, subj in rows:
        sag = []
        for f in files[subj.id]:
            md = read_markers(f) if f.suffix == ".c3d" else read_markers_csv(f, table.frame_rate_hz)
            sag.append(sagittal_trial(md, table))
            notes.extend(sag[-1].notes)
        pend = fit_subject_pendulum(subj, sag)
        pendulums[subj.id] = pend
        prepared = []
        for tr in sag:
            q, qd, qdd = smooth_derivatives(tr.t, tr.angles(), 0.05, 3)
            try:
                onset, end = detect_onset_end(tr.t, qd)
            except ValueError as exc:
                raise C3DError(f"{tr.path}: {exc}") from None
            prepared.append((tr, q, qd, qdd, onset, end))
            trials_out[Path(tr.path).name] = (tr.t, q, onset, end)
        u_max = np.zeros(3)
        for tr, q, qd, qdd, onset, end in prepared:
            sel = (tr.t >= onset) & (tr.t <= end)
            _, _, u = trial_dynamics(q[sel], qd[sel], qdd[sel], pend.m, pend.l, pend.ankle_height)
            u_max = np.maximum(u_max, np.abs(u).max(axis=0))
        tps = [trial_profile(tr.t, q, qd, qdd, onset, end, pend.as_dict(), pend.support, u_max, weights)
               for tr, q, qd, qdd, onset, end in prepared]
        profiles.append(subject_profile(subj.id, tps))
        if progress:
            progress(subj.id, len(tps))
    if not label:
        descs = {tr.description for tr in sag}
        label = SYNTHETIC_LABEL if any("SYNTHETIC" in d for d in descs) else f"recorded trials in {folder}"
    return CohortResult(target_profile(profiles, label=label), profiles, pendulums, time.perf_counter() - t0, label,
                        trials_out, notes)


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
