"""A HOAP-3 run for identification: its files, found in any folder by their content (:func:`find_run`),
the checks a recording must pass before a fit (:func:`check_run`), the samples a fit uses
(:func:`load_run` -> :class:`IdentificationData`), and a simulated run written as the robot's tools
write a real one (:func:`write_run`).

A run folder holds, as the robot's tools write them (``../shared/data/hoap3/README.md``):

* a sequence file (what ``sendseq`` plays; any name): period [ms], mode, 23 joint counts, optional
  letter flags, separated by ``,`` or ``;``;
* the ``readsequence`` encoder log: the 23 measured joint counts per line;
* the ``readsensors`` raw log: 25 integer columns, the FSR values in columns 1-4 (right foot) and
  7-10 (left foot); column 25 is the right knee's encoder count (it is not a time column);
* optionally the per-foot ZMP files (``ZMP_left_leg``, ``ZMP_right_leg``): ``x_mm y_mm force``.

The files are searched in the folder and its immediate subfolders; the content decides the role, the
name only breaks ties.  ``docs/identification.md`` ("Run folders and data checks") says how.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .files import (COUNTS_PER_DEG, FSR_COLUMNS, JOINTS, SAGITTAL, HoapFileError, Sequence, read_encoders,
                    read_sensors, read_sequence, read_zmp_file, write_encoders, write_sensors, write_sequence,
                    write_zmp_file)
from .fsr import combine_feet, foot_zmp, load_calibration, raw_range
from .robot import Robot, load_robot
from .signals import seat_off_index, smooth_derivatives
from .userfiles import decode_user_text

__all__ = ["IdentificationData", "load_identification_data", "check_run", "RunFiles", "find_run", "load_run",
           "load_runs", "write_run", "ROLES", "LOG_PERIOD_S"]

#: the recording's sagittal joints, in the order of its angles q (ankle, knee, hip: hoap3.files.counts_to_q)
_RECORDED = ("ankle_pitch", "knee", "hip_pitch")

# Data checks before a fit (the recorded run spans: FSR channels constant for at most 47 lines in a row,
# i.e. 3 % of the run; the sagittal joints move 1182..10681 counts; the hip rises by 0.093 m; the ZMP
# files agree with the raw sensors to 1e-3 mm).
# an FSR channel constant for this long is frozen or disconnected (the recorded run's longest constant
# stretch is 47 lines, 94 ms; a raw ADC value with its noise never holds still for half a second)
_FROZEN_S = 0.5
_MIN_JOINT_MOTION_DEG = 2.0  # the largest sagittal joint excursion of a stand-up is tens of degrees
_MIN_HIP_RISE = 0.02       # [m] with Table I's lengths; a stand-up raises the hip
_ZMP_FILE_TOL_MM = 1.0     # the ZMP files are computed from the raw sensors by the author's code
# the recorded encoders follow the sequence within 0.18 deg (37 counts) and the sensor log's column 25
# the encoder log's knee within 3 counts; a log of other lines (shifted, reversed, another run's) is
# tens of degrees off somewhere
_MAX_TRACKING_DEG = 10.0
_MAX_KNEE_COLUMN_DEG = 2.0

#: the roles of a run's files; the first three are needed, the ZMP files are optional
ROLES = ("sequence", "encoders", "sensors", "zmp_left", "zmp_right")
_REQUIRED = ROLES[:3]
_WHAT = {"sequence": "a sequence file (period ms, mode, 23 joint counts, optional letter flags; ',' or ';')",
         "encoders": "a readsequence encoder log (23 integer joint counts per line)",
         "sensors": "a readsensors raw log (25 integer columns, raw FSR values in columns 1-4 and 7-10)",
         "zmp_left": "the left foot's ZMP file (3 numbers per line: x_mm y_mm force)",
         "zmp_right": "the right foot's ZMP file (3 numbers per line: x_mm y_mm force)"}
_KIND = {"sequence": "a sequence file", "encoders": "an encoder log", "sensors": "a raw sensor log", "zmp": "a ZMP file"}
#: the names the robot's tools (and the author's code) give each file: a tie-break, never a role
_TOOL_NAMES = {"encoders": ("readsequence.csv",), "sensors": ("readsensors.csv",),
               "zmp_left": ("zmp_left_leg",), "zmp_right": ("zmp_right_leg",)}
#: how the robot logs: one line every 2 ms (the shared run: period 2 ms, 1487 lines)
LOG_PERIOD_S = 0.002
_SNIFF_BYTES = 1 << 16
_SNIFF_LINES = 200
_MIRROR_DEG = 0.25         # a sequence drives both legs alike: each left sagittal servo within this of the right


def _option(role: str) -> str:
    if role.startswith("zmp"):
        return "zmp=(LEFT, RIGHT) (or zmp=False: none; the ZMP files are optional)"
    return f"{role}=PATH (--{role} PATH at the command line)"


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


@dataclass
class RunFiles:
    """The files of one run: ``paths`` role -> path (:data:`ROLES`; the ZMP files may be absent), ``how``
    role -> how the file was recognised (or that it was given), ``notes``: choices made (a preferred
    copy among files holding the same data)."""
    folder: Path
    paths: dict
    how: dict
    notes: list = field(default_factory=list)

    @property
    def label(self) -> str:
        """The run's name: its folder's."""
        return self.folder.name or str(self.folder)

    def __getitem__(self, role: str) -> Path:
        return self.paths[role]


# --------------------------------------------------------------------------------------------- discovery

def _sniff(path: Path):
    """(role or None, why): what the first lines of ``path`` look like.  ``role`` is ``zmp`` for a ZMP
    file (the foot is the name's); None with the reason for anything else."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(_SNIFF_BYTES)
    except OSError as exc:
        return None, f"cannot be read ({exc.strerror or exc})"
    text, why = decode_user_text(head, cut=len(head) == _SNIFF_BYTES)
    if why is not None:
        return None, why
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if len(head) == _SNIFF_BYTES and len(lines) > 1:
        lines = lines[:-1]                     # the last sniffed line may be cut
    lines = lines[:_SNIFF_LINES]
    if not lines:
        return None, "empty"
    if all(len(ln.split()) == 3 and not re.search(r"[;,]", ln) for ln in lines):
        try:
            [float(v) for ln in lines for v in ln.split()]
            return "zmp", "3 whitespace-separated numbers per line (x_mm y_mm force)"
        except ValueError:
            return None, "3 columns that are not all numbers"
    shapes, rows, first_bad = [], [], None
    for i, ln in enumerate(lines):
        toks = [t.strip() for t in re.split(r"[;,]", ln.strip()) if t.strip()]
        n = next((i for i, t in enumerate(toks) if not re.fullmatch(r"[+-]?[0-9]+", t)), len(toks))
        flags = toks[n:]
        if flags and not all(re.fullmatch(r"[A-Za-z]+", f) for f in flags):
            # a bad field (NaN, a decimal): the layout is the other lines'; the file's reader names it
            first_bad = first_bad or f"line {i + 1}: fields {flags[:3]} are neither integers nor letter flags"
            continue
        shapes.append((n, bool(flags)))
        rows.append([int(t) for t in toks[:n]])
    if not shapes or len(shapes) < 0.5 * len(lines):
        return None, first_bad or "no integer columns"
    n, flagged = max(set(shapes), key=shapes.count)
    if flagged and n >= 24:
        return "sequence", f"{n} integer columns and trailing letter flags (a sequence line)"
    if n == len(JOINTS) and not flagged:
        return "encoders", f"{n} integer columns (the readsequence layout)"
    if n == 25 and not flagged:
        a = np.array([r for r in rows if len(r) == 25], dtype=float)
        if _mirrored(a[:, 2:]):
            return "sequence", ("25 integer columns whose left-leg joints mirror the right leg's (a sequence: period, "
                                "mode, 23 joints)")
        return "sensors", "25 integer columns whose columns 3.. are not mirrored legs (the readsensors layout)"
    return None, f"{n} integer columns{' and flags' if flagged else ''}: no HOAP-3 log has that layout"


def _mirrored(joints) -> bool:
    """Whether (K, 23) counts drive the left leg's sagittal servos (hip pitch, knee, ankle pitch) to the
    right leg's angles, as every sequence does (robot.toml [servos.*])."""
    from .files import _servos
    by_name = {v[0]: (col, v[2], v[3]) for col, v in _servos().items()}
    pairs = [(by_name[n], by_name["l_" + n[2:]]) for n in by_name if n.startswith("r_") and "l_" + n[2:] in by_name]
    if not pairs:
        return False
    for (cr, kr, offr), (cl, kl, offl) in pairs:
        if not np.all(np.abs((joints[:, cr] - offr) / kr - (joints[:, cl] - offl) / kl) <= _MIRROR_DEG):
            return False
    return True


def _zmp_foot(path: Path):
    name = path.name.lower()
    left, right = "left" in name, "right" in name
    return "zmp_left" if left and not right else "zmp_right" if right and not left else None


def _resolve_given(folder: Path, given) -> Path:
    p = Path(given)
    if not p.is_absolute() and not p.exists() and (folder / p).exists():
        p = folder / p
    return p


def _data_of(role: str, path: Path):
    """The data a file holds for its role (what two candidates are compared on)."""
    if role == "sequence":
        s = read_sequence(path)
        return (s.period, s.mode, s.joints)
    if role == "encoders":
        return (read_encoders(path),)
    if role == "sensors":
        s = read_sensors(path)
        return (s.fsr_right, s.fsr_left, s.accel, s.gyro, s.knee)
    return (read_zmp_file(path),)


def _same_data(a, b) -> bool:
    return len(a) == len(b) and all(np.shape(x) == np.shape(y) and np.array_equal(x, y) for x, y in zip(a, b))


def _has_flags(path: Path) -> bool:
    with open(path, encoding="utf-8-sig", errors="replace") as fh:
        first = next((ln for ln in fh if ln.strip()), "")
    return bool(re.search(r"[;,]\s*[A-Za-z]+\s*$", first))


def _preference(role: str, path: Path, folder: Path) -> tuple:
    """Sort key among candidates holding the same data: the tool's own name first; for sequences the
    copy without trailing flags (``levantate_sinRs.csv``, "sin Rs": the one the author's identification
    code read); then the shallower and the alphabetically first path."""
    named = path.name.lower() in _TOOL_NAMES.get(role, ())
    flagged = role == "sequence" and _has_flags(path)
    rel = path.relative_to(folder) if path.is_relative_to(folder) else path
    return (not named, flagged, len(rel.parts), str(rel))


def find_run(folder, *, sequence=None, encoders=None, sensors=None, zmp=None) -> RunFiles:
    """The files of the HOAP-3 run in ``folder`` (searched with its immediate subfolders), by content.

    ``sequence``, ``encoders``, ``sensors``: a path naming that file (relative paths also from
    ``folder``), checked the same way; ``zmp``: a (left, right) pair of ZMP files, or False to use none.
    Two files for one role: if they hold the same data the preferred one is used (said in ``notes``),
    else HoapFileError naming both and the option that picks one; a missing role: HoapFileError naming
    the folder, what was looked for and the option.  The ZMP files are optional."""
    folder = Path(folder)
    if not folder.is_dir():
        raise HoapFileError(f"{folder}: {'no such folder' if not folder.exists() else 'not a folder'} (a run folder "
                            "holds a sequence file, readsequence.csv and readsensors.csv)")
    given = {"sequence": sequence, "encoders": encoders, "sensors": sensors}
    if zmp not in (None, False):
        if not (isinstance(zmp, (tuple, list)) and len(zmp) == 2):
            raise HoapFileError(f"zmp = {zmp!r}: give the (left, right) ZMP files (None: none for that foot), or "
                                "False to use none")
        given["zmp_left"], given["zmp_right"] = zmp
    paths, how, notes, skipped = {}, {}, [], []
    for role, g in given.items():
        if g is None:
            continue
        p = _resolve_given(folder, g)
        if not p.is_file():
            raise HoapFileError(f"{p}: {'no such file' if not p.exists() else 'not a file'} (given as the {role} file)")
        kind, why = _sniff(p)
        if (kind or "") != ("zmp" if role.startswith("zmp") else role):
            raise HoapFileError(f"{p}: given as {_WHAT[role]}, but " + (f"it holds {why}: {_KIND[kind]}" if kind
                                                                        else f"it is not one ({why})"))
        paths[role], how[role] = p, f"given; {why}"
    candidates = {r: [] for r in ROLES}
    def listing(d: Path) -> list:
        try:
            return sorted(p for p in d.iterdir() if not p.name.startswith("."))
        except OSError as exc:               # an unreadable subfolder is skipped and said, the folder refused
            if d == folder:
                raise HoapFileError(f"{folder}: cannot be listed ({exc.strerror or exc})") from None
            skipped.append(f"{d.relative_to(folder)}/: cannot be listed ({exc.strerror or exc})")
            return []

    top = listing(folder)
    files = [p for p in top if p.is_file()]
    for sub in (p for p in top if p.is_dir()):
        if sub.is_symlink():                 # a link to a folder elsewhere (/tmp, /): not part of this run
            skipped.append(f"{sub.relative_to(folder)}/: a symbolic link to a folder, not searched")
            continue
        files += [p for p in listing(sub) if p.is_file()]
    for p in files:
        kind, why = _sniff(p)
        if kind == "zmp":
            kind = _zmp_foot(p)
            if kind is None:
                skipped.append(f"{p.name}: a ZMP file whose name says neither left nor right")
                continue
        if kind is None:
            skipped.append(f"{p.relative_to(folder)}: {why}")
            named = next((r for r, ns in _TOOL_NAMES.items() if p.name.lower() in ns), None)
            if named is None and "zmp" in p.name.lower():
                named = "zmp_left"
            if named is not None:       # e.g. a damaged optional ZMP file: never dropped without a word
                notes.append(f"{p.relative_to(folder)}: named like {_WHAT[named].split(' (')[0]}, but not "
                             f"read: {why}")
            continue
        names = {n for r, ns in _TOOL_NAMES.items() if r != kind for n in ns}
        if p.name.lower() in names:
            why += " (named like another role's file: its content decides)"
        candidates[kind].append((p, why))
    for role in ROLES:
        if role in paths or (role.startswith("zmp") and zmp is not None):      # given (or False: none)
            continue
        found = candidates[role]
        if not found:
            if role in _REQUIRED:
                seen = "; ".join(skipped[:8]) + ("; ..." if len(skipped) > 8 else "")
                raise HoapFileError(f"{folder}: none of its files (nor its subfolders') is {_WHAT[role]}"
                                    + (f" (other files: {seen})" if seen else "") + f"; name it with {_option(role)}")
            continue
        if len(found) > 1:
            data = [_data_of(role, p) for p, _ in found]
            differ = [found[i][0] for i in range(1, len(found)) if not _same_data(data[0], data[i])]
            if differ:
                raise HoapFileError(f"{folder}: {found[0][0]} and {differ[0]} are both {_WHAT[role].split(' (')[0]} and "
                                    f"hold different data; pick one with {_option(role)}")
            found = sorted(found, key=lambda c: _preference(role, c[0], folder))
            notes.append(f"{', '.join(str(c[0].relative_to(folder)) for c in found)} hold the same "
                         f"{'periods, modes and joint counts' if role == 'sequence' else 'data'}: using "
                         f"{found[0][0].relative_to(folder)}")
        paths[role], how[role] = found[0]
    return RunFiles(folder, paths, how, notes)


# ---------------------------------------------------------------------------------------------- loading

def load_run(run, *, robot: Robot | None = None, model=None, angles: str = "commanded",
             combine: str = "force_weighted", window: str | tuple = "after_seat_off", diff_window_s: float = 0.1,
             diff_order: int = 3, **file_options) -> IdentificationData:
    """One HOAP-3 run (a folder, or the :class:`RunFiles` of :func:`find_run`) for identification, checked
    (:func:`check_run`), with its own seat-off window.

    model : the :class:`derive.Model` (or its name; default: the default model) whose angles the data
        hold: its joints must be the recording's (ankle pitch, knee, hip pitch, robot.toml [sagittal]).
    angles : ``commanded`` (the sequence file) or ``encoders`` (measured).
    combine : two feet ``force_weighted`` (physically right) or ``mean`` (the original code).
    window : ``after_seat_off`` (default: the chair no longer carries weight, see
        :func:`hoap3.signals.seat_off_index`), ``all``, or (t_start, t_end) in seconds.
    file_options : :func:`find_run`'s ``sequence``, ``encoders``, ``sensors``, ``zmp``.

    ``description["run"]`` is the run's label (its folder's name), ``description["files"]`` role -> path.
    """
    from .files import counts_to_q
    from derive import Model
    if isinstance(run, RunFiles):
        if file_options:
            raise TypeError(f"load_run: {', '.join(file_options)} apply to a folder, not to the RunFiles given")
        files = run
    else:
        files = find_run(run, **file_options)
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
    seq = read_sequence(files["sequence"])
    t = seq.t
    enc_path = str(files["encoders"])
    encoders = read_encoders(enc_path)
    _same_length(enc_path, len(encoders), seq.path, len(t))
    joints, joints_path = (seq.joints, seq.path) if angles == "commanded" else (encoders, enc_path)
    q = counts_to_q(joints[:, SAGITTAL["r_hip_pitch"]], joints[:, SAGITTAL["r_knee"]], joints[:, SAGITTAL["r_ankle_pitch"]])
    sensors = read_sensors(files["sensors"])
    _same_length(sensors.path, len(sensors.fsr_left), seq.path, len(t))
    left, right = foot_zmp(sensors.fsr_left, load_calibration("left")), foot_zmp(sensors.fsr_right, load_calibration("right"))
    check_run(seq, joints, joints_path, q, sensors, robot)
    for foot, z in (("left", left), ("right", right)):
        if f"zmp_{foot}" in files.paths:
            _check_zmp_file(Path(files[f"zmp_{foot}"]), z, sensors.path)
    feet = combine_feet(left, right, mode=combine)
    qs, qd, qdd = smooth_derivatives(t, q, diff_window_s, diff_order)
    try:
        k0 = seat_off_index(t, feet.y, robot.support)
    except ValueError as exc:
        raise HoapFileError(f"{sensors.path}: {exc} (the foot sensors never carry the robot on its soles)") from None
    _check_logs_agree(seq, encoders, enc_path, sensors)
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
            "samples": int(mask.sum()), "seat_off_s": float(t[k0]), "run": files.label,
            "files": {r: str(p) for r, p in files.paths.items()}, "file_notes": list(files.notes)}
    return IdentificationData(t, q, qd, qdd, feet.y, mask, float(t[k0]), desc)


def load_runs(folders, **kw) -> list[IdentificationData]:
    """:func:`load_run` of each folder (or :class:`RunFiles`), same options; each run its own seat-off
    window.  Labels (``description["run"]``) are made unique: a repeated folder name gets its parent's
    name in front, then ``#2``, ``#3``."""
    out = [load_run(f, **kw) for f in folders]
    paths = [Path(f.folder if isinstance(f, RunFiles) else f) for f in folders]
    # one recording given twice (the same folder, or a copy) would count twice in the joint fit and make
    # a leave-one-run-out cross-validation predict a run it was fitted on
    for i in range(len(out)):
        for j in range(i):
            a, b = out[i], out[j]
            if a.q.shape == b.q.shape and np.array_equal(a.q, b.q) and np.array_equal(a.zmp, b.zmp, equal_nan=True):
                raise HoapFileError(f"{paths[i]} and {paths[j]} hold the same recording (equal angles and ZMP): "
                                    "give each run once")
    labels = [d.description["run"] for d in out]
    dup = {lab for lab in labels if labels.count(lab) > 1}
    labels = [f"{paths[i].resolve().parent.name}/{lab}" if lab in dup else lab for i, lab in enumerate(labels)]
    seen: dict = {}
    for i, lab in enumerate(labels):
        seen[lab] = seen.get(lab, 0) + 1
        if seen[lab] > 1:
            labels[i] = f"{lab}#{seen[lab]}"
    for d, lab in zip(out, labels):
        d.description["run"] = lab
    return out


def load_identification_data(data_dir, robot: Robot | None = None, angles: str = "commanded",
                             combine: str = "force_weighted", window: str | tuple = "after_seat_off",
                             diff_window_s: float = 0.1, diff_order: int = 3, model=None) -> IdentificationData:
    """The HOAP-3 run in ``data_dir`` (e.g. the shared ``.../shared/data/hoap3``) for identification:
    :func:`load_run` with the same options (see there).  A folder of the shared layout
    (``identification/levantate_sinRs.csv``, ``standup_levantate/readsequence.csv`` and
    ``readsensors.csv``, the ZMP files in ``identification/`` if there) is read from those files, as
    before discovery existed; any other folder by :func:`find_run`."""
    d = Path(data_dir)
    pinned = {"sequence": d / "identification" / "levantate_sinRs.csv",
              "encoders": d / "standup_levantate" / "readsequence.csv",
              "sensors": d / "standup_levantate" / "readsensors.csv"}
    opts = {}
    if all(p.is_file() for p in pinned.values()):
        zmp = tuple(d / "identification" / f"ZMP_{foot}_leg" for foot in ("left", "right"))
        opts = {**pinned, "zmp": tuple(p if p.exists() else None for p in zmp)}
    return load_run(data_dir, robot=robot, model=model, angles=angles, combine=combine, window=window,
                    diff_window_s=diff_window_s, diff_order=diff_order, **opts)


# ------------------------------------------------------------------------------------------- data checks

def _same_length(path, n, ref_path, n_ref) -> None:
    if n != n_ref:
        raise HoapFileError(f"{path} has {n} line{'s' if n != 1 else ''}, {ref_path} has {n_ref} (line "
                            f"{min(n, n_ref) + 1} of the longer "
                            "has no counterpart): one line per sequence line is needed")


def check_run(seq, joints, joints_path, q, sensors, robot: Robot) -> None:
    """Refuse a recording that would give a garbage fit: a frozen FSR channel, raw FSR values the
    calibration cannot read, joint values far too small for encoder counts (degrees or radians written
    as counts), a non-uniform period, or a run that is not a stand-up (the hip must rise: a
    time-reversed sequence lowers it).  Messages name file, line and channel."""
    period = np.asarray(seq.period)
    step = np.flatnonzero(period != period[0])
    if step.size:
        raise HoapFileError(f"{seq.path}:{step[0] + 1}: period {period[step[0]] * 1e3:g} ms after "
                            f"{period[0] * 1e3:g} ms: identification needs one period for the whole run")
    k = len(period)
    for foot, cols in FSR_COLUMNS.items():
        raw = sensors.fsr_right if foot == "right" else sensors.fsr_left
        lo, hi = raw_range(load_calibration(foot))
        for ch in range(4):
            x = raw[:, ch]
            out = np.flatnonzero((x < lo[ch]) | (x > hi[ch]))
            if out.size:
                i = int(out[0])
                raise HoapFileError(f"{sensors.path}:{i + 1}: column {cols[ch] + 1} ({foot} FSR CH{ch}) = {x[i]} is outside "
                                    f"{lo[ch]}..{hi[ch]}, the raw values the calibration reads (hoap3/fsr.toml; past "
                                    f"{hi[ch]} a larger value would mean a smaller load)")
            change = np.flatnonzero(np.diff(x) != 0)
            edges = np.concatenate([[0], change + 1, [k]])
            j = int(np.argmax(np.diff(edges)))
            a, b = int(edges[j]), int(edges[j + 1])
            if (b - a) * float(period[0]) >= _FROZEN_S and b - a >= 3:
                raise HoapFileError(f"{sensors.path}:{a + 1}..{b}: column {cols[ch] + 1} ({foot} FSR CH{ch}) stays at "
                                    f"{x[a]} for {b - a} of {k} lines ({(b - a) * float(period[0]):.2f} s; a working "
                                    f"sensor never holds still for {_FROZEN_S:g} s): a frozen or disconnected sensor")
    _check_counts(joints, joints_path, seq)
    l1, l2 = robot.length[0], robot.length[1]
    hip = l1 * np.cos(q[:, 0]) + l2 * np.cos(q[:, 1])
    n = max(1, k // 20)
    z0, z1 = float(np.median(hip[:n])), float(np.median(hip[-n:]))
    if not (z1 - z0 >= _MIN_HIP_RISE):
        cols = ", ".join(str(c) for c in _columns(joints_path, seq))
        raise HoapFileError(f"{joints_path}: the hip goes from {z0 * 1e3:.0f} mm to {z1 * 1e3:.0f} mm above the ankle "
                            f"over the run (median of lines 1..{n}, of lines {k - n + 1}..{k}; from columns {cols}); a "
                            f"stand-up raises it by at least {_MIN_HIP_RISE * 1e3:.0f} mm (time running backwards, or not "
                            "a stand-up?)")


def _check_counts(joints, joints_path, seq) -> None:
    """The right leg's sagittal joints must move like counts do over a stand-up (tens of degrees, 209
    counts each): a few units of motion are degrees (or radians) written where counts belong."""
    names = ("r_hip_pitch", "r_knee", "r_ankle_pitch")
    sag = joints[:, [SAGITTAL[n] for n in names]]
    ptp = np.ptp(sag, axis=0)
    j = int(np.argmax(ptp))
    motion = int(ptp[j])
    if not (motion >= _MIN_JOINT_MOTION_DEG * COUNTS_PER_DEG):
        line = int(np.argmax(np.abs(sag[:, j] - sag[0, j]))) + 1
        cols = _columns(joints_path, seq)
        raise HoapFileError(f"{joints_path}: the right leg's hip pitch, knee and ankle pitch (columns "
                            f"{', '.join(str(c) for c in cols)}) move by at most {motion} counts "
                            f"({motion / COUNTS_PER_DEG:.2f} deg) over the run (the most: column {cols[j]}, {names[j]}, "
                            f"{sag[0, j]} at line 1 to {sag[line - 1, j]} at line {line}): values in degrees or radians, "
                            f"not counts ({COUNTS_PER_DEG:g} per degree)?")


def _check_logs_agree(seq, encoders, enc_path, sensors) -> None:
    """The three logs must be of the same lines: the encoders follow the commanded sequence, and the
    sensor log's column 25 (the right knee's count, logged beside the sensors) the encoder log's knee.
    A log shifted, reversed in time or of another run is refused at its first line that is off."""
    _check_counts(encoders, enc_path, seq)
    names = ("r_hip_pitch", "r_knee", "r_ankle_pitch")
    cols = [SAGITTAL[n] for n in names]
    diff = np.abs(encoders[:, cols] - seq.joints[:, cols]) / COUNTS_PER_DEG
    bad = np.argwhere(~(diff <= _MAX_TRACKING_DEG))
    if bad.size:
        i, j = bad[0]
        raise HoapFileError(f"{enc_path}:{i + 1}: column {cols[j] + 1} ({names[j]}) = {encoders[i, cols[j]]}, the sequence "
                            f"{seq.path}:{i + 1} commands {seq.joints[i, cols[j]]} ({diff[i, j]:.1f} deg apart; a robot "
                            f"follows within {_MAX_TRACKING_DEG:g}): the logs are not of the same lines (shifted, "
                            "time running backwards in one, or of another run)")
    knee = getattr(sensors, "knee", None)
    if knee is not None and np.any(knee != 0):
        kc = SAGITTAL["r_knee"]
        d = np.abs(knee - encoders[:, kc]) / COUNTS_PER_DEG
        bad = np.flatnonzero(~(d <= _MAX_KNEE_COLUMN_DEG))
        if bad.size:
            i = int(bad[0])
            raise HoapFileError(f"{sensors.path}:{i + 1}: column 25 (the right knee's count, logged with the sensors) = "
                                f"{knee[i]}, the encoder log {enc_path}:{i + 1} column {kc + 1} reads {encoders[i, kc]}: "
                                "the sensor log is not of the same lines (shifted, time running backwards, or of "
                                "another run)")
        lag, at0, best = _best_lag(knee.astype(float), encoders[:, kc].astype(float))
        if lag:
            raise HoapFileError(f"{sensors.path}: the sensor log is {abs(lag)} line(s) {'behind' if lag > 0 else 'ahead of'} "
                                f"the encoder log {enc_path}: its column 25 (the right knee's count) matches the "
                                f"encoder log's column {kc + 1} best shifted by {lag} lines (mean difference "
                                f"{best:.1f} counts, {at0:.1f} as the lines stand); the logs must be of the same lines")


def _best_lag(a, b, max_lag: int = 250) -> tuple[int, float, float]:
    """(lag, mean |a - b| as they stand, at the lag): the shift L in -max_lag..max_lag (lines; a[k] vs
    b[k - L]) that makes two logs of one signal agree best, 0 unless it is clearly better (its mean
    difference below half of the unshifted one's less 1 count: a knee that does not move matches at every
    lag, and the real recording agrees within 3 counts as it stands)."""
    n = a.size
    at0 = float(np.mean(np.abs(a - b)))
    best, lag = at0, 0
    for L in range(-min(max_lag, n // 3), min(max_lag, n // 3) + 1):
        if L == 0:
            continue
        d = float(np.mean(np.abs(a[L:] - b[:n - L]))) if L > 0 else float(np.mean(np.abs(a[:n + L] - b[-L:])))
        if d < best:
            best, lag = d, L
    return (lag, at0, best) if best < 0.5 * at0 - 1.0 else (0, at0, at0)


def _columns(joints_path, seq):
    """1-based file columns of the right leg's sagittal joints (sequence files have 2 leading fields)."""
    off = 2 if str(joints_path) == str(seq.path) else 0
    return [SAGITTAL[n] + off + 1 for n in ("r_hip_pitch", "r_knee", "r_ankle_pitch")]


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


# ---------------------------------------------------------------------------------------------- writing

def _at_log_times(t, x, period_s: float):
    """Samples of x (K, ...) at the log's lines t[0] + j period (j = 0.. while within t): the sample at
    that time when t is a uniform grid the period is a multiple of, else linear interpolation."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    n = int(np.floor((t[-1] - t[0]) / period_s + 1e-9)) + 1
    tl = t[0] + period_s * np.arange(n)
    dt = np.diff(t)
    step = period_s / dt[0] if dt.size else 0.0
    if dt.size and np.allclose(dt, dt[0], rtol=1e-9, atol=0) and abs(step - round(step)) < 1e-6:
        return tl, x[np.arange(n) * int(round(step))]
    flat = x.reshape(x.shape[0], -1)
    return tl, np.column_stack([np.interp(tl, t, flat[:, j]) for j in range(flat.shape[1])]).reshape((n,) + x.shape[1:])


def write_run(folder, t, joints_commanded, joints_measured, fsr_left_raw, fsr_right_raw, *,
              period_s: float = LOG_PERIOD_S, mode: int | None = None, zmp_files: bool = True,
              sequence_name: str = "sequence.csv", meta: dict | None = None, robot: Robot | None = None) -> RunFiles:
    """Write a run folder as the robot's tools write a real run, atomically (the folder appears complete
    or not at all; an existing non-empty folder is refused, never overwritten).

    t (K,) [s] the simulation's times (e.g. 1 kHz); joints_commanded, joints_measured (K, 23) counts
    (:data:`hoap3.files.JOINTS`; :func:`hoap3.files.q_to_joints` makes them from angles); fsr_left_raw,
    fsr_right_raw (K, 4) raw FSR values (e.g. :func:`hoap3.fsr.raw_from_loads`).  Written one line
    every ``period_s`` (2 ms, as the robot logs): ``sequence_name`` (the commanded counts, period and
    ``mode`` (default robot.toml [sequence_template]) per line), ``readsequence.csv`` (measured
    counts), ``readsensors.csv`` (raw values rounded to integers, column 25 the measured right knee),
    and with ``zmp_files`` ``ZMP_left_leg`` / ``ZMP_right_leg`` computed from the written raw values by
    the calibration (as the author's code computed the recorded ones); ``meta`` (e.g. the simulated
    parameters: the known truth) as ``run.json``.  Returns the written folder's :class:`RunFiles`."""
    folder = Path(folder)
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
        raise ValueError(f"t: need (K,) finite increasing times with K >= 2, got shape {t.shape}")
    arrays = {"joints_commanded": (joints_commanded, len(JOINTS)), "joints_measured": (joints_measured, len(JOINTS)),
              "fsr_left_raw": (fsr_left_raw, 4), "fsr_right_raw": (fsr_right_raw, 4)}
    for name, (a, width) in arrays.items():
        if np.shape(a) != (t.size, width):
            raise ValueError(f"{name}: shape {np.shape(a)}, need ({t.size}, {width}) like t")
    period_ms = period_s * 1e3
    if not (period_ms >= 1 and abs(period_ms - round(period_ms)) < 1e-9):
        raise ValueError(f"period_s = {period_s}: a sequence line lasts a whole number of ms (>= 1)")
    if folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
        raise FileExistsError(f"{folder}: exists and is {'not a folder' if not folder.is_dir() else 'not empty'}; "
                              "a run is written into a new or empty folder")
    robot = robot or load_robot()
    mode = int(robot.raw["sequence_template"]["mode"]) if mode is None else int(mode)
    _, cmd = _at_log_times(t, joints_commanded, period_s)
    _, meas = _at_log_times(t, joints_measured, period_s)
    _, left = _at_log_times(t, fsr_left_raw, period_s)
    _, right = _at_log_times(t, fsr_right_raw, period_s)
    cmd, meas = np.rint(cmd).astype(np.int64), np.rint(meas).astype(np.int64)
    k = cmd.shape[0]
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".partial", dir=folder.parent))
    try:
        write_sequence(tmp / sequence_name, Sequence(np.full(k, period_s), np.full(k, mode, dtype=np.int64), cmd,
                                                     [], ",", sequence_name))
        write_encoders(tmp / "readsequence.csv", meas)
        write_sensors(tmp / "readsensors.csv", left, right, knee_counts=meas[:, SAGITTAL["r_knee"]])
        if zmp_files:
            sens = read_sensors(tmp / "readsensors.csv")
            for foot, raw in (("left", sens.fsr_left), ("right", sens.fsr_right)):
                z = foot_zmp(raw, load_calibration(foot), mask_below_threshold=False)
                write_zmp_file(tmp / f"ZMP_{foot}_leg", z.x * 1e3, z.y * 1e3, z.force)
        if meta is not None:
            (tmp / "run.json").write_text(json.dumps(meta, indent=2, default=_jsonable) + "\n")
        os.replace(tmp, folder)              # onto a missing or empty folder: the complete run appears at once
    except HoapFileError as exc:             # name the file the user asked for, not the temporary one
        raise HoapFileError(str(exc).replace(str(tmp), str(folder))) from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return find_run(folder)


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    raise TypeError(f"{type(v).__name__} is not JSON serialisable")
