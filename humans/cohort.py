"""The built-in cohort: 8 participants x 20 seeded SYNTHETIC trials -> reward profiles -> the target.

This is the pendulum-level path (angles -> ZMP, torques -> rewards).  Trials are smoothed and
differentiated like recorded data (zero-lag 4th-order Butterworth low-pass, then Savitzky-Golay
derivatives), movement onset and end are detected from the angles, and per subject the torque range of
eq. 16 is the largest |u_i| over that subject's trials (paper: "we used (6) to obtain the maximum and
minimum torque"), symmetric about zero so that zero torque is the best reward.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.signal import butter, filtfilt

from hoap3.signals import smooth_derivatives
from ocp.reward import RewardWeights
from .anthropometry import COHORT, Subject, pendulum_from_subject
from .profiles import S_GRID, SubjectProfile, TargetProfile, subject_profile, trial_dynamics, trial_profile
from .synthetic import SYNTHETIC_LABEL, synthetic_pendulum_trials

__all__ = ["CohortResult", "build_cohort", "lowpass", "detect_onset_end", "human_support"]

CUTOFF_HZ = 6.0          # Butterworth cut-off for sit-to-stand kinematics (Winter's habit: 4-8 Hz)
ONSET_SPEED = np.radians(5.0)   # rad/s: movement starts/ends when the fastest link passes this speed


def lowpass(t, x, cutoff_hz: float = CUTOFF_HZ, order: int = 4):
    """Zero-lag (forward-backward) Butterworth low-pass along axis 0."""
    fs = 1.0 / float(np.median(np.diff(t)))
    b, a = butter(order // 2, cutoff_hz / (fs / 2))   # filtfilt doubles the order: 4th order overall
    return filtfilt(b, a, x, axis=0)


def detect_onset_end(t, qd, threshold: float = ONSET_SPEED) -> tuple[float, float]:
    """Onset: first sample where max_i |q_i'| exceeds ``threshold``; end: last such sample."""
    fast = np.max(np.abs(qd), axis=1) > threshold
    if not np.any(fast):
        raise ValueError(f"no movement: no link moves faster than {np.degrees(threshold):.1f} deg/s")
    idx = np.flatnonzero(fast)
    return float(t[idx[0]]), float(t[idx[-1]])


def human_support(pend: dict) -> tuple[float, float]:
    """Sagittal support of a human foot about the ankle: heel 20 % and toe 80 % of the foot length
    (the lateral malleolus sits about a fifth of the foot length in front of the heel)."""
    fl = pend["foot_length"]
    return (-0.2 * fl, 0.8 * fl)


@dataclass
class CohortResult:
    target: TargetProfile
    subjects: list[SubjectProfile]
    wall_time: float
    label: str = SYNTHETIC_LABEL


def build_cohort(seed: int = 2013, n_trials: int = 20, subjects: tuple[Subject, ...] = COHORT,
                 weights: RewardWeights = RewardWeights(), progress=None) -> CohortResult:
    """The target reward profile of the built-in synthetic cohort (paper Fig. 5)."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    profiles = []
    for subj in subjects:
        pend = pendulum_from_subject(subj)
        support = human_support(pend)
        trials = synthetic_pendulum_trials(subj.id, n_trials, rng)
        prepared = []
        for tr in trials:
            qf = lowpass(tr.t, tr.q)
            q, qd, qdd = smooth_derivatives(tr.t, qf, 0.05, 3)
            onset, end = detect_onset_end(tr.t, qd)
            prepared.append((tr, q, qd, qdd, onset, end))
        u_max = np.zeros(3)
        for tr, q, qd, qdd, onset, end in prepared:
            sel = (tr.t >= onset) & (tr.t <= end)
            _, _, u = trial_dynamics(q[sel], qd[sel], qdd[sel], pend["m"], pend["l"], pend["ankle_height"])
            u_max = np.maximum(u_max, np.abs(u).max(axis=0))
        tps = [trial_profile(tr.t, q, qd, qdd, onset, end, pend, support, u_max, weights)
               for tr, q, qd, qdd, onset, end in prepared]
        profiles.append(subject_profile(subj.id, tps))
        if progress:
            progress(subj.id, len(tps))
    target = target_profile_from(profiles)
    return CohortResult(target, profiles, time.perf_counter() - t0)


def target_profile_from(profiles):
    from .profiles import target_profile
    return target_profile(profiles, label=SYNTHETIC_LABEL)
