"""A HOAP-3 run for identification: the run's files (sequence, encoder log, raw sensor log, ZMP files),
the checks a recording must pass before a fit, and the samples a fit uses (:class:`IdentificationData`)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .files import COUNTS_PER_DEG, FSR_COLUMNS, SAGITTAL, HoapFileError, read_sensors, read_sequence, read_zmp_file
from .fsr import combine_feet, foot_zmp, load_calibration
from .robot import Robot, load_robot
from .signals import seat_off_index, smooth_derivatives

__all__ = ["IdentificationData", "load_identification_data", "check_run"]

#: the recording's sagittal joints, in the order of its angles q (ankle, knee, hip: hoap3.files.counts_to_q)
_RECORDED = ("ankle_pitch", "knee", "hip_pitch")

# Data checks before a fit (the recorded run spans: FSR channels constant for at most 47 lines in a row,
# i.e. 3 % of the run; the sagittal joints move 1182..10681 counts; the hip rises by 0.093 m; the ZMP
# files agree with the raw sensors to 1e-3 mm).
_FROZEN_SHARE = 0.5        # an FSR channel constant over this share of the run is frozen
_MIN_JOINT_MOTION_DEG = 2.0  # the largest sagittal joint excursion of a stand-up is tens of degrees
_MIN_HIP_RISE = 0.02       # [m] with Table I's lengths; a stand-up raises the hip
_ZMP_FILE_TOL_MM = 1.0     # the ZMP files are computed from the raw sensors by the author's code


@dataclass
class IdentificationData:
    """Samples used for a fit: angles and derivatives (K, N), measured ZMP (K,) [m] about the ankle."""
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    zmp: np.ndarray
    window: np.ndarray          # boolean (K,): samples the fit uses
    seat_off_t: float
    description: dict = field(default_factory=dict)

    def windowed(self):
        w = self.window & np.isfinite(self.zmp)
        return self.q[w], self.qd[w], self.qdd[w], self.zmp[w]


def load_identification_data(data_dir, robot: Robot | None = None, angles: str = "commanded",
                             combine: str = "force_weighted", window: str | tuple = "after_seat_off",
                             diff_window_s: float = 0.1, diff_order: int = 3, model=None) -> IdentificationData:
    """Read the shared HOAP-3 run (``data_dir`` = ``.../shared/data/hoap3``) for identification.

    model : the :class:`derive.Model` (or its name; default: the default model) whose angles the data
        hold: its joints must be the recording's (ankle pitch, knee, hip pitch, robot.toml [sagittal]).
    angles : ``commanded`` (the sequence file the author used) or ``encoders`` (measured).
    combine : two feet ``force_weighted`` (physically right) or ``mean`` (the original code).
    window : ``after_seat_off`` (default: the chair no longer carries weight, see
        :func:`hoap3.signals.seat_off_index`), ``all``, or (t_start, t_end) in seconds.
    """
    from .files import counts_to_q, read_encoders
    from derive import Model
    robot = robot or load_robot()
    model = Model.load() if model is None else Model.load(model)
    try:
        mapped = tuple(robot.joint(j) for j in model.joint_names)
    except ValueError as exc:
        raise ValueError(f"model {model.name}: {exc}; the recording has the sagittal {', '.join(_RECORDED)}") from None
    if mapped != _RECORDED:
        raise ValueError(f"model {model.name}: joints {', '.join(model.joint_names)} are HOAP-3's {', '.join(mapped)}; the "
                         f"recording has the sagittal {', '.join(_RECORDED)} (in this order)")
    if angles not in ("commanded", "encoders"):
        raise ValueError(f"angles = {angles!r}: use 'commanded' or 'encoders'")
    d = Path(data_dir)
    seq = read_sequence(d / "identification" / "levantate_sinRs.csv")
    t = seq.t
    joints, joints_path = seq.joints, seq.path
    if angles == "encoders":
        joints_path = str(d / "standup_levantate" / "readsequence.csv")
        joints = read_encoders(joints_path)
        _same_length(joints_path, len(joints), seq.path, len(t))
    q = counts_to_q(joints[:, SAGITTAL["r_hip_pitch"]], joints[:, SAGITTAL["r_knee"]], joints[:, SAGITTAL["r_ankle_pitch"]])
    sensors = read_sensors(d / "standup_levantate" / "readsensors.csv")
    _same_length(sensors.path, len(sensors.fsr_left), seq.path, len(t))
    left, right = foot_zmp(sensors.fsr_left, load_calibration("left")), foot_zmp(sensors.fsr_right, load_calibration("right"))
    check_run(seq, joints, joints_path, q, sensors, robot)
    for foot, z in (("left", left), ("right", right)):
        _check_zmp_file(d / "identification" / f"ZMP_{foot}_leg", z, sensors.path)
    feet = combine_feet(left, right, mode=combine)
    qs, qd, qdd = smooth_derivatives(t, q, diff_window_s, diff_order)
    try:
        k0 = seat_off_index(t, feet.y, robot.support)
    except ValueError as exc:
        raise HoapFileError(f"{sensors.path}: {exc} (the foot sensors never carry the robot on its soles)") from None
    if window == "after_seat_off":
        mask = t >= t[k0]
    elif window == "all":
        mask = np.ones_like(t, dtype=bool)
    else:
        t0, t1 = window
        mask = (t >= t0) & (t <= t1)
        if mask.sum() < 20:
            raise ValueError(f"window {window} s holds {mask.sum()} samples; the run spans 0..{t[-1]:.2f} s")
    desc = {"model": model.name, "angles": angles, "combine": combine, "window": window if isinstance(window, str) else list(window),
            "differentiation": f"Savitzky-Golay, {diff_window_s} s window, order {diff_order}",
            "samples": int(mask.sum()), "seat_off_s": float(t[k0])}
    return IdentificationData(t, q, qd, qdd, feet.y, mask, float(t[k0]), desc)


def _same_length(path, n, ref_path, n_ref) -> None:
    if n != n_ref:
        raise HoapFileError(f"{path} has {n} lines, {ref_path} has {n_ref}: one line per sequence line is needed")


def check_run(seq, joints, joints_path, q, sensors, robot: Robot) -> None:
    """Refuse a recording that would give a garbage fit: a frozen FSR channel, joint values far too small
    for encoder counts (degrees written as counts), a non-uniform period, or a run that is not a stand-up
    (the hip must rise: a time-reversed sequence lowers it).  Messages name file, line and channel."""
    period = np.asarray(seq.period)
    step = np.flatnonzero(period != period[0])
    if step.size:
        raise HoapFileError(f"{seq.path}:{step[0] + 1}: period {period[step[0]] * 1e3:g} ms after "
                            f"{period[0] * 1e3:g} ms: identification needs one period for the whole run")
    k = len(period)
    for foot, cols in FSR_COLUMNS.items():
        raw = sensors.fsr_right if foot == "right" else sensors.fsr_left
        for ch in range(4):
            x = raw[:, ch]
            change = np.flatnonzero(np.diff(x) != 0)
            edges = np.concatenate([[0], change + 1, [k]])
            j = int(np.argmax(np.diff(edges)))
            a, b = int(edges[j]), int(edges[j + 1])
            if b - a >= _FROZEN_SHARE * k:
                raise HoapFileError(f"{sensors.path}:{a + 1}..{b}: column {cols[ch] + 1} ({foot} FSR CH{ch}) stays at "
                                    f"{x[a]} for {b - a} of {k} lines: a frozen or disconnected sensor")
    sag = joints[:, [SAGITTAL["r_hip_pitch"], SAGITTAL["r_knee"], SAGITTAL["r_ankle_pitch"]]]
    motion = int(np.ptp(sag, axis=0).max())
    if not (motion >= _MIN_JOINT_MOTION_DEG * COUNTS_PER_DEG):
        raise HoapFileError(f"{joints_path}: the right leg's hip pitch, knee and ankle pitch (columns "
                            f"{', '.join(str(c + 1) for c in _columns(joints_path, seq))}) move by at most {motion} "
                            f"counts ({motion / COUNTS_PER_DEG:.2f} deg) over the run: values in degrees, not "
                            f"counts ({COUNTS_PER_DEG:g} per degree)?")
    l1, l2 = robot.length[0], robot.length[1]
    hip = l1 * np.cos(q[:, 0]) + l2 * np.cos(q[:, 1])
    n = max(1, k // 20)
    z0, z1 = float(np.median(hip[:n])), float(np.median(hip[-n:]))
    if not (z1 - z0 >= _MIN_HIP_RISE):
        raise HoapFileError(f"{joints_path}: the hip goes from {z0 * 1e3:.0f} mm to {z1 * 1e3:.0f} mm above the ankle "
                            f"over the run; a stand-up raises it by at least {_MIN_HIP_RISE * 1e3:.0f} mm "
                            "(time-reversed or not a stand-up?)")


def _columns(joints_path, seq):
    """1-based file columns of the right leg's sagittal joints (sequence files have 2 leading fields)."""
    off = 2 if str(joints_path) == str(seq.path) else 0
    return [SAGITTAL[n] + off for n in ("r_hip_pitch", "r_knee", "r_ankle_pitch")]


def _check_zmp_file(path: Path, z, sensors_path) -> None:
    """When the run's per-foot ZMP file is there (computed by the author's code from the same raw
    sensors), it must agree with the calibration's ZMP; a disagreement means one of the two is corrupt."""
    if not path.exists():
        return
    ref = read_zmp_file(path)
    _same_length(path, len(ref), sensors_path, len(z.y))
    mine = np.column_stack([z.x * 1e3, z.y * 1e3, z.force])
    with np.errstate(invalid="ignore"):
        diff = np.abs(ref - mine)
    bad = np.argwhere(z.valid[:, None] & ~(diff <= _ZMP_FILE_TOL_MM))
    if bad.size:
        k, c = bad[0]
        raise HoapFileError(f"{path}:{k + 1}: column {c + 1} ({('x_mm', 'y_mm', 'force')[c]}) = {ref[k, c]:g}, the raw "
                            f"sensors of {sensors_path}:{k + 1} give {mine[k, c]:.4g}: the ZMP file and the sensor log "
                            "disagree")
