"""Readers and writers of HOAP-3's files (layout: ``../shared/data/hoap3/README.md``).

* sequence files (``levantate.csv``): what ``sendseq`` plays, one command line per period;
* measured encoders (``readsequence.csv``): the 23 joint counts read back while playing;
* raw sensors (``readsensors.csv``): foot FSRs, accelerometer, gyro;
* per-foot ZMP files (``ZMP_left_leg``): ``x_mm y_mm force``.

Joint values are encoder counts (209 per degree).  Which columns are which model joint, with which
sign, offset and counts per degree, is robot.toml's [sagittal] and [servos.*] (read through
:meth:`hoap3.robot.Robot.servo_map`): :func:`joints_to_q` and :func:`q_to_joints` map the 23 columns to
any model's absolute angles and back; :func:`counts_to_q` and :func:`q_to_counts` are the same for
the default model's right leg (hip pitch, knee, ankle pitch).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from .atomic import write_atomic
from .userfiles import read_user_text

__all__ = ["HoapFileError", "JOINTS", "Sequence", "read_sequence", "write_sequence", "read_encoders",
           "write_encoders", "SensorLog", "read_sensors", "write_sensors", "read_zmp_file", "write_zmp_file", "counts_to_q", "q_to_counts", "SAGITTAL", "FSR_COLUMNS",
           "FSR_RAW_RANGE", "SENSORS_KNEE_COLUMN", "joints_to_q", "q_to_joints", "COUNTS_PER_DEG"]

#: the 23 joint columns of a sequence line (columns 3..25) and of readsequence.csv (columns 1..23)
JOINTS = (["r_hip_yaw", "r_hip_roll", "r_hip_pitch", "r_knee", "r_ankle_pitch", "r_ankle_roll"]
          + [f"r_arm{i}" for i in range(1, 5)]
          + ["l_hip_yaw", "l_hip_roll", "l_hip_pitch", "l_knee", "l_ankle_pitch", "l_ankle_roll"]
          + [f"l_arm{i}" for i in range(1, 5)] + ["waist_pitch", "aux24", "aux25"])
_ANY_RANGE = 209 * 200  # no HOAP-3 joint turns more than 200 deg from zero


@lru_cache(maxsize=1)
def _robot():
    from .robot import load_robot
    return load_robot()


def _servos() -> dict:
    """robot.toml's servos (column -> name, DH range, counts per DH degree, offset), checked on every read."""
    return _robot().servo_ranges()


def __getattr__(name):
    """``SAGITTAL`` (HOAP-3 servo name -> column, every servo of robot.toml [servos.*]: r_hip_pitch,
    r_knee, r_ankle_pitch, l_...) and ``COUNTS_PER_DEG``, read from robot.toml when first asked for."""
    if name == "SAGITTAL":
        return {v[0]: col for col, v in _servos().items()}
    if name == "COUNTS_PER_DEG":
        return _robot().counts_per_deg
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
_INT32 = 2**31          # counts and raw sensor values are 32-bit integers on the robot
#: raw A/D values of the foot sensors (CH0..CH3 of each foot): a 12-bit converter's range at most
#: (the shared run spans 206..482); anything outside is not a sensor reading
FSR_RAW_RANGE = (0, 4095)
#: no per-foot ZMP coordinate [mm] or force of a ZMP file reaches this (the sole is 108 mm long)
_ZMP_ABS_MAX = 1e4


class HoapFileError(ValueError):
    """A malformed HOAP-3 file; the message names the file, the line (1-based) and the field."""


def _servo_map(model=None, robot=None):
    from derive import DEFAULT_MODEL, Model
    return (robot or _robot()).servo_map(Model.load(DEFAULT_MODEL if model is None else model))


def joints_to_q(joints, model=None, robot=None) -> np.ndarray:
    """Counts of the 23 columns (..., 23) -> the model's absolute angles (..., N) [rad], from each
    model joint's right-leg servo (robot.toml [sagittal], [servos.*]); ValueError naming robot.toml
    for a model joint HOAP-3 has no servo for."""
    joints = np.asarray(joints)
    if joints.shape[-1:] != (len(JOINTS),):
        raise ValueError(f"joints: shape {joints.shape}, need (..., {len(JOINTS)}) counts")
    return _servo_map(model, robot).counts_to_q(joints)


def q_to_joints(q, model=None, robot=None, template=None) -> np.ndarray:
    """The model's absolute angles q (K, N) [rad] -> counts (K, 23): every mapped servo (both legs)
    from q, rounded; the other columns from ``template`` (23 counts; default zeros)."""
    sm = _servo_map(model, robot)
    q = np.atleast_2d(np.asarray(q, dtype=float))
    if q.ndim != 2 or q.shape[1] != sm.n:
        raise ValueError(f"q: shape {q.shape}, need (K, {sm.n}) angles of model joints {', '.join(sm.joint_names)}")
    base = np.zeros(len(JOINTS), dtype=np.int64) if template is None else np.asarray(template, dtype=np.int64)
    return sm.write(np.repeat(base[None, :], q.shape[0], axis=0), q)


def counts_to_q(hip, knee, ankle) -> np.ndarray:
    """Right-leg counts (hip pitch, knee, ankle pitch) -> absolute angles q (K, 3) [rad] of the default
    model (its joints ankle, knee, hip: the arguments last to first), through robot.toml's servo table.

    With HOAP-3's table (+-209 counts per degree, theta = -DH): q1 = -ankle k, q2 = (-knee - ankle) k,
    q3 = (hip - knee - ankle) k with k = pi / 180 / 209 (data README, manual Table 6.4-1).
    """
    sm = _servo_map()
    c = np.stack([np.asarray(v, dtype=float) for v in (ankle, knee, hip)], axis=-1)
    if c.shape[-1] != sm.n:
        raise ValueError(f"counts_to_q: the default model has {sm.n} joints; use joints_to_q")
    theta = (c - sm.offset[0]) / sm.counts_per_deg[0]
    return np.cumsum(np.radians(theta), axis=-1)


def q_to_counts(q) -> np.ndarray:
    """Absolute angles q (K, 3) [rad] of the default model -> right-leg counts (K, 3) (hip pitch, knee,
    ankle pitch), rounded."""
    return _servo_map().q_to_counts(q)[:, 0, ::-1]


_SEPARATOR = re.compile(r"[;,]")
_INTEGER = re.compile(r"[+-]?[0-9]+")
_FLAG = re.compile(r"[A-Za-z]+")


def _split(line: str) -> list[str]:
    return [t for t in (tok.strip() for tok in _SEPARATOR.split(line.strip())) if t]


def _check_ranges(path, joints: np.ndarray, line_numbers) -> None:
    for col, (name, (lo, hi), k, off) in _servos().items():
        dh = (joints[:, col] - off) / k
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
    text = read_user_text(path, f"{what} file", HoapFileError)
    rows, flags, numbers = [], [], []
    for i, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        toks = _split(line)
        nums, rest = toks[:n_numeric], toks[n_numeric:]
        if len(nums) < n_numeric or (rest and not allow_flags):
            raise HoapFileError(f"{path}:{i}: {len(toks)} columns, {'an' if what[0] in 'aeiou' else 'a'} {what} line has "
                                f"{n_numeric}{' plus optional flags' if allow_flags else ''}")
        if not all(map(_INTEGER.fullmatch, nums)):
            bad = next(j for j, v in enumerate(nums) if not _INTEGER.fullmatch(v))
            raise HoapFileError(f"{path}:{i}: column {bad + 1} = {nums[bad]!r} is not an integer count")
        vals = list(map(int, nums))
        if not -_INT32 <= min(vals) or not max(vals) < _INT32:
            big = next(j for j, v in enumerate(vals) if not -_INT32 <= v < _INT32)
            raise HoapFileError(f"{path}:{i}: column {big + 1} = {nums[big]} does not fit the robot's 32-bit integers")
        rows.append(vals)
        if rest and not all(map(_FLAG.fullmatch, rest)):
            raise HoapFileError(f"{path}:{i}: trailing fields {rest} are not flags")
        flags.append(rest)
        numbers.append(i)
    if not rows:
        raise HoapFileError(f"{path}: empty {what} file")
    first = text.splitlines()[numbers[0] - 1]
    return np.array(rows, dtype=np.int64), flags, numbers, first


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
        """Absolute angles of the default model from the right leg (K, N) [rad]; :func:`joints_to_q` for
        another model."""
        return joints_to_q(self.joints)


def read_sequence(path) -> Sequence:
    """Read a HOAP-3 sequence file (separators ``,`` or ``;``; trailing letter flags kept)."""
    rows, flags, numbers, first = _read_rows(path, 2 + len(JOINTS), "sequence", allow_flags=True)
    if np.any(rows[:, 0] < 1):
        k = int(np.flatnonzero(rows[:, 0] < 1)[0])
        raise HoapFileError(f"{path}:{numbers[k]}: period {rows[k, 0]} ms; sendseq needs >= 1 ms per line")
    joints = rows[:, 2:]
    _check_ranges(path, joints, numbers)
    sep = ";" if ";" in first else ","
    return Sequence(period=rows[:, 0] / 1000.0, mode=rows[:, 1], joints=joints, flags=flags, separator=sep,
                    path=str(path))


def write_sequence(path, seq: Sequence) -> None:
    """Write ``seq`` in the exact layout it was read in (separator and flags kept); atomic."""
    path = Path(path)
    period = np.asarray(seq.period, dtype=float)
    joints, mode = np.asarray(seq.joints), np.asarray(seq.mode)
    k = period.size
    if period.ndim != 1 or k == 0 or joints.shape != (k, len(JOINTS)) or mode.shape != (k,):
        raise HoapFileError(f"{path}: a sequence needs period (K,), mode (K,) and joints (K, {len(JOINTS)}) with K >= 1; "
                            f"got {period.shape}, {mode.shape}, {joints.shape}")
    if seq.separator not in (",", ";"):
        raise HoapFileError(f"{path}: separator {seq.separator!r}: sendseq reads ',' or ';'")
    if seq.flags and len(seq.flags) != k:
        raise HoapFileError(f"{path}: {len(seq.flags)} lines of flags for {k} lines")
    period_ms = np.rint(period * 1000)                       # what the file will say
    bad = np.flatnonzero(~(period_ms >= 1) | ~(period_ms < _INT32))
    if bad.size:
        raise HoapFileError(f"{path}: line {bad[0] + 1}: period {float(period[bad[0]]):g} s is {period_ms[bad[0]]:g} ms "
                            "in whole ms; sendseq needs >= 1 ms per line")
    period_ms = period_ms.astype(np.int64)
    for name, arr in (("mode", mode), ("joint counts", joints)):
        if not np.issubdtype(arr.dtype, np.integer) or np.any(np.abs(arr.astype(np.int64)) >= _INT32):
            raise HoapFileError(f"{path}: {name} must be 32-bit integers")
    lines = []
    for i in range(k):
        flags = list(seq.flags[i]) if seq.flags else []
        if not all(isinstance(f, str) and re.fullmatch(r"[A-Za-z]+", f) for f in flags):
            raise HoapFileError(f"{path}: line {i + 1}: flags {flags} are not letters")
        fields = [str(period_ms[i]), str(mode[i]), *map(str, joints[i]), *flags]
        lines.append(seq.separator.join(fields))
    write_atomic(path, "\n".join(lines) + "\n")


def read_encoders(path) -> np.ndarray:
    """Measured joint counts (K, 23) of ``readsequence.csv`` (same joint order as :data:`JOINTS`)."""
    rows, _, numbers, _ = _read_rows(path, len(JOINTS), "encoder log")
    _check_ranges(path, rows, numbers)
    return rows


def _int_table(path, name: str, a, width: int) -> np.ndarray:
    """``a`` as a (K, width) table of 32-bit integers for a log file, or HoapFileError naming the line."""
    a = np.asarray(a)
    if a.ndim != 2 or a.shape[1] != width or a.shape[0] == 0:
        raise HoapFileError(f"{path}: {name} must be (K, {width}) with K >= 1, got {a.shape}")
    if not np.issubdtype(a.dtype, np.integer):
        bad = np.argwhere(~np.isfinite(a.astype(float)) | (a != np.rint(a)))
        if bad.size:
            k, c = bad[0]
            raise HoapFileError(f"{path}: line {k + 1}: {name} column {c + 1} = {a[k, c]!r} is not an integer count")
    a = a.astype(np.int64)
    bad = np.argwhere(np.abs(a) >= _INT32)
    if bad.size:
        k, c = bad[0]
        raise HoapFileError(f"{path}: line {k + 1}: {name} column {c + 1} = {a[k, c]} does not fit 32 bits")
    return a


def _write_table(path, rows: np.ndarray, sep: str = ",") -> None:
    write_atomic(Path(path), "".join(sep.join(map(str, r)) + "\n" for r in rows.tolist()))


def write_encoders(path, counts) -> None:
    """Write measured joint counts (K, 23) (integers; :data:`JOINTS` order) as ``readsequence`` logs them:
    one comma-separated line per period, no period column; atomic.  Counts outside a joint's range
    are refused (the reader would refuse them)."""
    rows = _int_table(path, "counts", counts, len(JOINTS))
    _check_ranges(path, rows, np.arange(1, rows.shape[0] + 1))
    _write_table(path, rows)


#: 0-based column of readsensors.csv that holds the right knee's encoder count (the recorded log's
#: column 25 follows readsequence.csv's column 4 within 3 counts: it is not a time column)
SENSORS_KNEE_COLUMN = 24


@dataclass
class SensorLog:
    """Raw sensor log: FSR channels CH0..CH3 per foot (K, 4), accelerometer and gyro (K, 3), raw units."""
    fsr_right: np.ndarray
    fsr_left: np.ndarray
    accel: np.ndarray
    gyro: np.ndarray
    path: str = ""
    #: column 25: the right knee's encoder count (:data:`SENSORS_KNEE_COLUMN`), (K,)
    knee: np.ndarray | None = None


#: 0-based columns of readsensors.csv: right foot FSR CH0..CH3, left foot FSR CH0..CH3
FSR_COLUMNS = {"right": (0, 1, 2, 3), "left": (6, 7, 8, 9)}


def read_sensors(path) -> SensorLog:
    """Read ``readsensors.csv`` (25 columns: 1-4 right FSR, 7-10 left FSR, 13-15 accel, 16-18 gyro); refuse
    raw FSR values outside :data:`FSR_RAW_RANGE`."""
    rows, _, numbers, _ = _read_rows(path, 25, "sensor log")
    lo, hi = FSR_RAW_RANGE
    for foot, cols in FSR_COLUMNS.items():
        bad = np.argwhere((rows[:, cols] < lo) | (rows[:, cols] > hi))
        if bad.size:
            k, c = bad[0]
            raise HoapFileError(f"{path}:{numbers[k]}: column {cols[c] + 1} ({foot} FSR CH{c}) = {rows[k, cols[c]]} is "
                                f"not a raw sensor value ({lo}..{hi})")
    return SensorLog(fsr_right=rows[:, 0:4], fsr_left=rows[:, 6:10], accel=rows[:, 12:15], gyro=rows[:, 15:18],
                     path=str(path), knee=rows[:, SENSORS_KNEE_COLUMN])



def write_sensors(path, fsr_left_raw, fsr_right_raw, accel=None, gyro=None, knee_counts=None) -> None:
    """Write a raw sensor log in the ``readsensors`` layout (25 comma-separated integer columns per line):
    right FSR CH0..CH3 in columns 1-4, left in 7-10 (raw values, rounded to the converter's integers),
    accelerometer 13-15 and gyro 16-18 (raw; default 0), column 25 the right knee's encoder count as the
    recorded log holds it (default 0), the other columns 0; atomic.  A raw value that is not finite or
    outside :data:`FSR_RAW_RANGE` is refused naming the line and channel."""
    path = Path(path)
    lo, hi = FSR_RAW_RANGE
    feet = {}
    for foot, raw in (("left", fsr_left_raw), ("right", fsr_right_raw)):
        raw = np.asarray(raw, dtype=float)
        if raw.ndim != 2 or raw.shape[1] != 4 or raw.shape[0] == 0:
            raise HoapFileError(f"{path}: the {foot} FSR values must be (K, 4) with K >= 1, got {raw.shape}")
        r = np.rint(raw)
        bad = np.argwhere(~((r >= lo) & (r <= hi)))
        if bad.size:
            k, c = bad[0]
            raise HoapFileError(f"{path}: line {k + 1}: {foot} FSR CH{c} = {raw[k, c]:g} is not a raw sensor value "
                                f"({lo}..{hi})")
        feet[foot] = r.astype(np.int64)
    k = feet["left"].shape[0]
    if feet["right"].shape[0] != k:
        raise HoapFileError(f"{path}: {k} lines of left FSR values, {feet['right'].shape[0]} of right")
    rows = np.zeros((k, 25), dtype=np.int64)
    rows[:, list(FSR_COLUMNS["right"])] = feet["right"]
    rows[:, list(FSR_COLUMNS["left"])] = feet["left"]
    for name, v, c0, width in (("accel", accel, 12, 3), ("gyro", gyro, 15, 3),
                               ("knee_counts", knee_counts, SENSORS_KNEE_COLUMN, 1)):
        if v is None:
            continue
        v = np.asarray(v)
        v = _int_table(path, name, v.reshape(-1, 1) if width == 1 and v.ndim == 1 else v, width)
        if v.shape[0] != k:
            raise HoapFileError(f"{path}: {name} has {v.shape[0]} lines, the FSR values {k}")
        rows[:, c0:c0 + width] = v
    _write_table(path, rows)


def read_zmp_file(path) -> np.ndarray:
    """A per-foot ZMP file (K, 3): lateral x [mm], sagittal y [mm] (forward of the ankle), force; whitespace
    separated.  Refuses non-numbers, NaN, infinities and values beyond any foot (|v| > 1e4)."""
    path = Path(path)
    text = read_user_text(path, "ZMP file", HoapFileError)
    rows = []
    for i, line in enumerate(text.splitlines(), start=1):
        toks = line.split()
        if not toks:
            continue
        if len(toks) != 3:
            raise HoapFileError(f"{path}:{i}: {len(toks)} columns, a ZMP file has 3 (x_mm y_mm force)")
        vals = []
        for j, tok in enumerate(toks):
            try:
                v = float(tok)
            except ValueError:
                v = math.nan
            if not (abs(v) <= _ZMP_ABS_MAX):
                raise HoapFileError(f"{path}:{i}: column {j + 1} ({('x_mm', 'y_mm', 'force')[j]}) = {tok!r} is not a "
                                    f"ZMP value (a finite number within +-{_ZMP_ABS_MAX:g})")
            vals.append(v)
        rows.append(vals)
    if not rows:
        raise HoapFileError(f"{path}: empty ZMP file")
    return np.array(rows)


def write_zmp_file(path, x_mm, y_mm, force) -> None:
    """Write a per-foot ZMP file (whitespace separated ``x_mm y_mm force`` per line, 6 significant
    digits as the author's files); atomic.  A value :func:`read_zmp_file` would refuse (not finite,
    beyond +-1e4) is refused naming the line and column."""
    path = Path(path)
    a = np.column_stack([np.asarray(v, dtype=float).ravel() for v in (x_mm, y_mm, force)])
    bad = np.argwhere(~(np.abs(a) <= _ZMP_ABS_MAX))
    if bad.size:
        k, c = bad[0]
        raise HoapFileError(f"{path}: line {k + 1}: {('x_mm', 'y_mm', 'force')[c]} = {a[k, c]:g} is not a ZMP value "
                            f"(a finite number within +-{_ZMP_ABS_MAX:g})")
    write_atomic(path, "".join(f"{x:.6g} {y:.6g} {f:.6g}\n" for x, y, f in a.tolist()))
