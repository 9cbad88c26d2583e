"""Readers and writers of HOAP-3's files (layout: ``../shared/data/hoap3/README.md``).

* sequence files (``levantate.csv``): what ``sendseq`` plays, one command line per period;
* measured encoders (``readsequence.csv``): the 23 joint counts read back while playing;
* raw sensors (``readsensors.csv``): foot FSRs, accelerometer, gyro;
* per-foot ZMP files (``ZMP_left_leg``): ``x_mm y_mm force``.

Joint values are encoder counts (209 per degree).  :func:`counts_to_q` and :func:`q_to_counts` map
the right leg's hip pitch, knee and ankle pitch to the pendulum's absolute angles and back; this is
the one place where the robot's signs meet the conventions of ``docs/conventions.md``.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["HoapFileError", "JOINTS", "Sequence", "read_sequence", "write_sequence", "read_encoders",
           "SensorLog", "read_sensors", "read_zmp_file", "counts_to_q", "q_to_counts", "SAGITTAL"]

#: the 23 joint columns of a sequence line (columns 3..25) and of readsequence.csv (columns 1..23)
JOINTS = (["r_hip_yaw", "r_hip_roll", "r_hip_pitch", "r_knee", "r_ankle_pitch", "r_ankle_roll"]
          + [f"r_arm{i}" for i in range(1, 5)]
          + ["l_hip_yaw", "l_hip_roll", "l_hip_pitch", "l_knee", "l_ankle_pitch", "l_ankle_roll"]
          + [f"l_arm{i}" for i in range(1, 5)] + ["waist_pitch", "aux24", "aux25"])
#: the sagittal leg joints, column indices into JOINTS
SAGITTAL = {name: JOINTS.index(name) for name in
            ("r_hip_pitch", "r_knee", "r_ankle_pitch", "l_hip_pitch", "l_knee", "l_ankle_pitch")}
COUNTS_PER_DEG = 209.0
_K = math.pi / 180.0 / COUNTS_PER_DEG
#: right-leg counts per DH degree (manual Table 6.4-1); the left leg mirrors them
_SIGN = {"hip_pitch": -1, "knee": 1, "ankle_pitch": 1}
#: manual DH ranges in degrees (Table 6.4-1), checked on every file read
_DH_RANGE = {"hip_pitch": (-82.0, 71.0), "knee": (-1.0, 130.0), "ankle_pitch": (-61.0, 61.0)}
_ANY_RANGE = 209 * 200  # no HOAP-3 joint turns more than 200 deg from zero


class HoapFileError(ValueError):
    """A malformed HOAP-3 file; the message names the file, the line (1-based) and the field."""


def counts_to_q(hip, knee, ankle) -> np.ndarray:
    """Right-leg counts (hip pitch, knee, ankle pitch) -> absolute pendulum angles q (K, 3) [rad].

    q1 = -ankle k, q2 = (-knee - ankle) k, q3 = (hip - knee - ankle) k with k = pi / 180 / 209: the
    relative joint angles are theta = -DH for all three joints (data README, manual Table 6.4-1).
    """
    hip, knee, ankle = (np.asarray(v, dtype=float) for v in (hip, knee, ankle))
    return np.stack([-ankle * _K, (-knee - ankle) * _K, (hip - knee - ankle) * _K], axis=-1)


def q_to_counts(q) -> np.ndarray:
    """Absolute angles q (K, 3) [rad] -> right-leg counts (K, 3) (hip pitch, knee, ankle pitch), rounded."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    ankle = -q[:, 0] / _K
    knee = -(q[:, 1] - q[:, 0]) / _K
    hip = (q[:, 2] - q[:, 1]) / _K
    return np.rint(np.stack([hip, knee, ankle], axis=-1)).astype(np.int64)


def _split(line: str) -> list[str]:
    return [tok.strip() for tok in re.split(r"[;,]", line.strip()) if tok.strip() != ""]


def _check_ranges(path, joints: np.ndarray, line_numbers) -> None:
    for name, col in SAGITTAL.items():
        kind = name[2:]
        sign = _SIGN[kind] * (1 if name.startswith("r_") else -1)
        dh = joints[:, col] / (COUNTS_PER_DEG * sign)
        lo, hi = _DH_RANGE[kind]
        bad = np.flatnonzero((dh < lo) | (dh > hi))
        if bad.size:
            k = bad[0]
            raise HoapFileError(f"{path}:{line_numbers[k]}: {name} = {joints[k, col]} counts is "
                                f"{dh[k]:.1f} deg, outside the joint range [{lo:g}, {hi:g}] deg")
    bad = np.argwhere(np.abs(joints) > _ANY_RANGE)
    if bad.size:
        k, col = bad[0]
        raise HoapFileError(f"{path}:{line_numbers[k]}: {JOINTS[col]} = {joints[k, col]} counts is out of range")


def _read_rows(path: Path, n_numeric: int, what: str, allow_flags: bool = False):
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise HoapFileError(f"{path}: no such {what} file") from None
    except UnicodeDecodeError:
        raise HoapFileError(f"{path}: not a text file (expected a HOAP-3 {what} file)") from None
    rows, flags, numbers = [], [], []
    for i, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        toks = _split(line)
        nums, rest = toks[:n_numeric], toks[n_numeric:]
        if len(nums) < n_numeric or (rest and not allow_flags):
            raise HoapFileError(f"{path}:{i}: {len(toks)} columns, a {what} line has "
                                f"{n_numeric}{' plus optional flags' if allow_flags else ''}")
        try:
            rows.append([int(v) for v in nums])
        except ValueError:
            bad = next(v for v in nums if not re.fullmatch(r"[+-]?\d+", v))
            raise HoapFileError(f"{path}:{i}: column {nums.index(bad) + 1} = {bad!r} is not an integer count") from None
        if rest and not all(re.fullmatch(r"[A-Za-z]+", r) for r in rest):
            raise HoapFileError(f"{path}:{i}: trailing fields {rest} are not flags")
        flags.append(rest)
        numbers.append(i)
    if not rows:
        raise HoapFileError(f"{path}: empty {what} file")
    return np.array(rows, dtype=np.int64), flags, numbers


@dataclass
class Sequence:
    """A sequence file: per line the period [s], the mode field, 23 joint counts and trailing flags."""
    period: np.ndarray
    mode: np.ndarray
    joints: np.ndarray
    flags: list = field(default_factory=list)
    separator: str = ","
    path: str = ""

    @property
    def t(self) -> np.ndarray:
        """Time of each line from the start of the sequence [s] (line k plays at sum of periods before it)."""
        return np.concatenate([[0.0], np.cumsum(self.period[:-1])])

    @property
    def q(self) -> np.ndarray:
        """Absolute pendulum angles from the right leg (K, 3) [rad]."""
        j = self.joints
        return counts_to_q(j[:, SAGITTAL["r_hip_pitch"]], j[:, SAGITTAL["r_knee"]], j[:, SAGITTAL["r_ankle_pitch"]])


def read_sequence(path) -> Sequence:
    """Read a HOAP-3 sequence file (separators ``,`` or ``;``; trailing letter flags kept)."""
    rows, flags, numbers = _read_rows(path, 2 + len(JOINTS), "sequence", allow_flags=True)
    if np.any(rows[:, 0] < 1):
        k = int(np.flatnonzero(rows[:, 0] < 1)[0])
        raise HoapFileError(f"{path}:{numbers[k]}: period {rows[k, 0]} ms; sendseq needs >= 1 ms per line")
    joints = rows[:, 2:]
    _check_ranges(path, joints, numbers)
    sep = ";" if ";" in Path(path).read_text().splitlines()[0] else ","
    return Sequence(period=rows[:, 0] / 1000.0, mode=rows[:, 1], joints=joints, flags=flags, separator=sep,
                    path=str(path))


def write_sequence(path, seq: Sequence) -> None:
    """Write ``seq`` in the exact layout it was read in (separator and flags kept); atomic."""
    path = Path(path)
    period_ms = np.rint(seq.period * 1000).astype(np.int64)
    lines = []
    for k in range(len(period_ms)):
        fields = [str(period_ms[k]), str(seq.mode[k]), *map(str, seq.joints[k]), *(seq.flags[k] if seq.flags else [])]
        lines.append(seq.separator.join(fields))
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(path)


def read_encoders(path) -> np.ndarray:
    """Measured joint counts (K, 23) of ``readsequence.csv`` (same joint order as :data:`JOINTS`)."""
    rows, _, numbers = _read_rows(path, len(JOINTS), "encoder log")
    _check_ranges(path, rows, numbers)
    return rows


@dataclass
class SensorLog:
    """Raw sensor log: FSR channels CH0..CH3 per foot (K, 4), accelerometer and gyro (K, 3), raw units."""
    fsr_right: np.ndarray
    fsr_left: np.ndarray
    accel: np.ndarray
    gyro: np.ndarray
    path: str = ""


def read_sensors(path) -> SensorLog:
    """Read ``readsensors.csv`` (25 columns: 1-4 right FSR, 7-10 left FSR, 13-15 accel, 16-18 gyro)."""
    rows, _, _ = _read_rows(path, 25, "sensor log")
    return SensorLog(fsr_right=rows[:, 0:4], fsr_left=rows[:, 6:10], accel=rows[:, 12:15], gyro=rows[:, 15:18],
                     path=str(path))


def read_zmp_file(path) -> np.ndarray:
    """A per-foot ZMP file (K, 3): lateral x [mm], sagittal y [mm] (forward of the ankle), force."""
    path = Path(path)
    try:
        data = np.loadtxt(path, ndmin=2)
    except (OSError, ValueError) as exc:
        raise HoapFileError(f"{path}: not a ZMP file ({exc})") from None
    if data.shape[1] != 3:
        raise HoapFileError(f"{path}: {data.shape[1]} columns, a ZMP file has 3 (x_mm y_mm force)")
    return data
