"""C3D files (what Qualisys and every other motion-capture system exports), through ezc3d."""
from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path

import numpy as np

__all__ = ["C3DError", "MarkerData", "read_markers", "write_markers", "zero_gaps"]

_UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}


class C3DError(ValueError):
    """A C3D file that cannot be used; the message names the file, the marker and the frames."""


@dataclass
class MarkerData:
    """Marker positions (K, 3) [m] by label, the frame rate [Hz] and the file they came from."""
    points: dict
    rate: float
    path: str
    description: str = ""
    notes: list = field(default_factory=list)    # what the reader noticed and let pass, for the log
    meta: dict = field(default_factory=dict)     # e.g. units, the subject's mass/height from the file
    forces: object = None                        # humans.trc.ForcePlateData from the file's force plates

    @property
    def n_frames(self) -> int:
        return next(iter(self.points.values()), np.zeros((0, 3))).shape[0]


def _add_fp_parameter(c, name, value, integer=False) -> None:
    """A FORCE_PLATFORM parameter of the right C3D type (ezc3d's add_parameter stores ints as floats)."""
    from ezc3d import ezc3d as swig
    c.add_parameter("FORCE_PLATFORM", name, [0.0])
    par = c["parameters"]["FORCE_PLATFORM"][name]
    par["value"] = np.asarray(value, dtype=int if integer else float)
    par["type"] = swig.INT if integer else swig.FLOAT


def _write_force_plate(c, force, cop, k: int, rate: float, size=(0.6, 0.4)) -> None:
    """One type-2 plate (C3D: Fx, Fy, Fz, Mx, My, Mz in the plate's axes, z up) lying flat in the lab, its
    surface at the lowest CoP, centred under the median CoP; channels at the point rate.  ``force`` (K, 3)
    [N] is the reaction on the person, ``cop`` (K, 3) [m] in the lab; the channels are, as the C3D spec has
    them, the force ON the plate (minus the reaction) and its moments about the plate centre (the
    plate's corners tell a reader its axes: ezc3d's convention)."""
    force = np.asarray(force, float)
    cop = np.nan_to_num(np.asarray(cop, float)) * 1000.0
    v = int(np.argmax(np.abs(force).mean(axis=0)))                  # the lab's vertical
    z_l = np.zeros(3)
    z_l[v] = 1.0 if np.mean(force[:, v]) >= 0 else -1.0
    x_l = np.zeros(3)
    x_l[0 if v != 0 else 1] = 1.0
    y_l = np.cross(z_l, x_l)
    rot = np.column_stack([x_l, y_l, z_l])                         # plate -> lab
    centre = np.median(cop, axis=0)
    centre[v] = cop[:, v].min() if z_l[v] > 0 else cop[:, v].max()
    on_plate = -force
    moment = np.cross(cop - centre, on_plate)                       # N mm about the plate centre (free moment 0)
    a = np.zeros((1, 6, k))
    a[0, :3, :] = (on_plate @ rot).T                                # lab -> plate axes
    a[0, 3:, :] = (moment @ rot).T
    c["parameters"]["ANALOG"]["RATE"]["value"] = [float(rate)]
    c["parameters"]["ANALOG"]["LABELS"]["value"] = ("Fx1", "Fy1", "Fz1", "Mx1", "My1", "Mz1")
    c["parameters"]["ANALOG"]["UNITS"]["value"] = ("N", "N", "N", "Nmm", "Nmm", "Nmm")
    c["data"]["analogs"] = a
    hx, hy = size[0] * 500.0, size[1] * 500.0
    corners = np.column_stack([centre + sx * hx * x_l + sy * hy * y_l for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))])
    _add_fp_parameter(c, "USED", [1], True)
    _add_fp_parameter(c, "TYPE", [2], True)
    _add_fp_parameter(c, "ZERO", [1, 0], True)
    _add_fp_parameter(c, "CHANNEL", np.arange(1, 7).reshape(6, 1), True)
    _add_fp_parameter(c, "CORNERS", corners.reshape(3, 4, 1))
    _add_fp_parameter(c, "ORIGIN", np.zeros((3, 1)))


def write_markers(path, points: dict, rate: float, description: str = "", forces=None, meta=None) -> Path:
    """Write markers (K, 3) [m] as a C3D file in millimetres; NaN marks a missing sample.  ``forces``:
    (force (K, 3) [N], centre of pressure (K, 3) [m]) in the markers' frame, written as one type-2 force
    plate; ``meta``: {"mass_kg": .., "height_m": ..} as SUBJECTS:MASS / SUBJECTS:HEIGHT (Vicon's
    Bodymass / Height in PROCESSING are read too)."""
    import ezc3d
    if not (np.isfinite(rate) and rate > 0):            # ezc3d aborts the process on a zero rate
        raise C3DError(f"{path}: frame rate {rate!r} Hz: must be a positive number")
    labels = list(points)
    k = next(iter(points.values())).shape[0]
    arr = np.ones((4, len(labels), k))
    for j, lab in enumerate(labels):
        arr[:3, j, :] = points[lab].T * 1000.0
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [float(rate)]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    if description:
        c.add_parameter("SUBJECTS", "DESCRIPTION", [description])
    for key, name in (("mass_kg", "MASS"), ("height_m", "HEIGHT")):
        if meta and key in meta:
            c.add_parameter("SUBJECTS", name, [float(meta[key])])
    c["data"]["points"] = arr
    if forces is not None:
        _write_force_plate(c, forces[0], forces[1], k, rate)
    path = Path(path)
    tmp = path.with_name(path.stem + ".partial.c3d")     # ezc3d insists on the .c3d ending
    c.write(str(tmp))
    tmp.replace(path)
    return path


def _check_complete(path: Path) -> bool:
    """Refuse a truncated file: ezc3d reads whatever frames are there without complaint.

    The C3D header (first 512 bytes, 16-bit words) gives the parameter block, the number of 3D points,
    analog samples per frame, first and last frame, the scale (negative: float storage) and the first
    data block; the file must hold all those frames.  Checked for Intel byte order (what Qualisys,
    Vicon and ezc3d write); other processor types are left to ezc3d.  True when the header is full (its
    16-bit last frame at 65535: the file may be longer, see :func:`_long_file_frames`).
    """
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise C3DError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if len(raw) < 512 or raw[1] != 0x50:
        raise C3DError(f"{path}: not a readable C3D file (no C3D header)")
    w = np.frombuffer(raw[:20], dtype="<u2")          # counts and frame numbers: unsigned words (> 32767 frames)
    n_points, n_analog, first, last = int(w[1]), int(w[2]), int(w[3]), int(w[4])
    scale = float(np.frombuffer(raw[12:16], dtype="<f4")[0])
    data_start = int(np.frombuffer(raw[16:18], dtype="<u2")[0])
    param_start = (raw[0] - 1) * 512
    if len(raw) < param_start + 4 or raw[param_start + 3] != 84:       # 84: Intel
        return False
    rate = float(np.frombuffer(raw[20:24], dtype="<f4")[0])
    if not (np.isfinite(rate) and rate > 0):     # ezc3d fails on it with "vector::_M_default_append"
        raise C3DError(f"{path}: the header's frame rate is {rate:g} Hz: not a positive number")
    frames = last - first + 1
    width = 4 if scale < 0 else 2
    need = (data_start - 1) * 512 + frames * (4 * n_points + n_analog) * width
    if frames > 0 and len(raw) < need:
        have = max(0, (len(raw) - (data_start - 1) * 512) // max(1, (4 * n_points + n_analog) * width))
        raise C3DError(f"{path}: truncated: the header announces {frames} frames, the file holds {have}")
    return last == 0xFFFF


def _long_file_frames(c, n_read: int, path) -> tuple[int, str]:
    """The frames of a file whose header's 16-bit last frame is full (65535): ezc3d then reads every frame
    the bytes hold, the last data block's zero padding too.  TRIAL:ACTUAL_START_FIELD / ACTUAL_END_FIELD
    (two 16-bit words each, low first: the C3D spec's count past 65535) give the number, a file holding
    fewer is truncated; without them trailing frames of nothing but zeros (the padding) are dropped and the
    rest is used, said in the note."""
    start, end = _param(c, "TRIAL", "ACTUAL_START_FIELD"), _param(c, "TRIAL", "ACTUAL_END_FIELD")
    try:
        s0, e0 = (np.asarray(v, int).ravel() & 0xFFFF for v in (start, end))
        want = int(e0[0] + 65536 * e0[1]) - int(s0[0] + 65536 * s0[1]) + 1
    except (TypeError, ValueError, IndexError):
        want = None
    if want is not None and want > 0:
        if n_read < want:
            raise C3DError(f"{path}: truncated: TRIAL:ACTUAL_START_FIELD/END_FIELD announce {want} frames, the file "
                           f"holds {n_read}")
        return want, ""
    pts = c["data"]["points"]
    zero = np.all(pts[:3] == 0.0, axis=(0, 1))
    k = n_read
    while k > 0 and zero[k - 1]:
        k -= 1
    return k, (f"{path}: the header counts up to 65535 frames and there is no TRIAL:ACTUAL_END_FIELD: the {k} "
               "frames the file holds are used, its completeness is not checked")


def zero_gaps(xyz) -> np.ndarray:
    """The samples of a marker (K, 3) at exactly (0, 0, 0): gaps as older exporters write them (C3D with
    residual 0, TRC from Cortex and others) - no marker on a person sits at the lab's origin to the bit."""
    return np.all(np.asarray(xyz) == 0.0, axis=1)


def read_markers(path) -> MarkerData:
    """Read every labelled marker of a C3D file into metres; refuse unknown units and truncated files."""
    import ezc3d
    from .markers import strip_label_prefixes
    path = Path(path)
    if path.is_dir():
        raise C3DError(f"{path}: is a folder, not a C3D file")
    if not path.is_file():
        if os.path.lexists(path) and not path.is_symlink() or path.exists():
            raise C3DError(f"{path}: not a regular file (a device, FIFO or socket); expected a C3D file")
        if path.is_symlink():
            raise C3DError(f"{path}: a broken or looping symbolic link; expected a C3D file")
        raise C3DError(f"{path}: no such C3D file")
    header_full = _check_complete(path)
    try:
        c = ezc3d.c3d(str(path))
    except Exception as exc:                     # ezc3d raises plain RuntimeError/IOError on bad files
        raise C3DError(f"{path}: not a readable C3D file ({exc})") from None
    notes = []
    if header_full:                                      # over 65534 frames: the header cannot count them
        keep, note = _long_file_frames(c, c["data"]["points"].shape[2], path)
        notes += [note] if note else []
        ratio = c["data"]["analogs"].shape[2] // max(1, c["data"]["points"].shape[2])
        c["data"]["points"] = c["data"]["points"][:, :, :keep]
        c["data"]["meta_points"]["residuals"] = c["data"]["meta_points"]["residuals"][:, :, :keep]
        c["data"]["analogs"] = c["data"]["analogs"][:, :, :keep * ratio]
    pts = c["data"]["points"]
    labels = _strings(c, "POINT", "LABELS")
    units = c["parameters"]["POINT"].get("UNITS", {}).get("value", [""])
    unit = (units[0] if len(units) else "").strip().lower()
    if unit not in _UNITS:
        raise C3DError(f"{path}: POINT:UNITS = {unit!r}; this tool reads 'mm', 'cm' or 'm'")
    rate = float(c["parameters"]["POINT"]["RATE"]["value"][0])
    if not (np.isfinite(rate) and rate > 0):
        raise C3DError(f"{path}: POINT:RATE = {rate:g} Hz: not a positive number")
    if pts.shape[1] == 0 or not labels:
        raise C3DError(f"{path}: no 3D points (POINT:USED = {pts.shape[1]}): an analog-only file? This tool reads "
                       "marker trajectories")
    if len(labels) < pts.shape[1]:
        raise C3DError(f"{path}: {pts.shape[1]} 3D points but {len(labels)} POINT:LABELS")
    if pts.shape[2] == 0:
        raise C3DError(f"{path}: no frames")
    uses = _param(c, "SUBJECTS", "USES_PREFIXES")
    prefixes = _strings(c, "SUBJECTS", "LABEL_PREFIXES") if uses is not None and uses.size and _true(uses) else None
    labels = strip_label_prefixes(labels[:pts.shape[1]], path, C3DError, prefixes, notes)
    seen = {}
    for j, lab in enumerate(labels):
        if lab and lab in seen:
            raise C3DError(f"{path}: POINT:LABELS has {lab!r} twice (points {seen[lab] + 1} and {j + 1}): which one "
                           "is the marker is unknown")
        seen.setdefault(lab, j)
    forces = _read_plates(c, path, unit, notes)
    resid = c["data"]["meta_points"]["residuals"]
    out = {}
    for j, lab in enumerate(labels):
        if not lab:                                     # an unnamed point: no table can ask for it
            continue
        xyz = pts[:3, j, :].T * _UNITS[unit]
        # missing: NaN (ezc3d: residual < 0), a negative residual, or exactly 0, 0, 0 (older exporters' gap)
        bad = np.any(~np.isfinite(xyz), axis=1) | (resid[0, j, :] < 0) | zero_gaps(xyz)
        xyz[bad] = np.nan
        out[lab] = xyz
    desc = ""
    try:
        desc = " ".join(c["parameters"]["SUBJECTS"]["DESCRIPTION"]["value"])
    except (KeyError, TypeError):
        pass
    return MarkerData(out, rate, str(path), desc, notes=notes, meta={"units": unit, **_subject_meta(c, path, notes)},
                      forces=forces)


def _true(v) -> bool:
    try:
        return bool(float(np.asarray(v).ravel()[0]))
    except (TypeError, ValueError):
        return False


def _strings(c, group, name) -> list:
    """A parameter's strings, stripped, continued in NAME2, NAME3 ... as C3D does past 255 entries."""
    out = []
    for k in ("", "2", "3", "4", "5", "6", "7", "8", "9"):
        v = _param(c, group, name + k)
        if v is None:
            break
        out += [str(x).strip() for x in np.asarray(v).ravel()]
    return out


def _plates_used(c) -> int:
    try:
        return int(np.asarray(c["parameters"]["FORCE_PLATFORM"]["USED"]["value"]).ravel()[0])
    except (KeyError, IndexError, TypeError, ValueError):
        return 0


def _param(c, group, name, default=None):
    try:
        return np.asarray(c["parameters"][group][name]["value"])
    except (KeyError, TypeError):
        return default


def _per_channel(c, name, n: int, default: float) -> np.ndarray:
    """ANALOG:<name> (continued in <name>2 ...) for each of the ``n`` channels; ``default`` where it is short."""
    vals = []
    for k in ("", "2", "3", "4", "5", "6", "7", "8", "9"):
        v = _param(c, "ANALOG", name + k)
        if v is None:
            break
        try:
            vals += [float(x) for x in np.asarray(v).ravel()]
        except (TypeError, ValueError):
            break
    out = np.full(n, float(default))
    m = min(n, len(vals))
    out[:m] = vals[:m]
    return out


def _analog_offsets(c, n: int):
    """(the offsets ezc3d subtracts, the C3D spec's) per channel, and SCALE * GEN_SCALE.

    The C3D spec (c3d.org, ANALOG:OFFSET and ANALOG:FORMAT): physical = (stored - OFFSET) * SCALE * GEN_SCALE,
    OFFSET a signed integer, read as unsigned (0..65535) when ANALOG:FORMAT is UNSIGNED.  ezc3d 1.7.2
    subtracts |OFFSET| (src/AnalogsInfo.cpp: ``offset = abs(offset)``): wrong for a negative offset."""
    off = _per_channel(c, "OFFSET", n, 0.0)
    fmt = _strings(c, "ANALOG", "FORMAT")
    unsigned = bool(fmt) and fmt[0].upper() == "UNSIGNED"
    gen = _param(c, "ANALOG", "GEN_SCALE")
    try:
        g = float(np.asarray(gen).ravel()[0]) if gen is not None else 1.0
    except (TypeError, ValueError, IndexError):
        g = 1.0
    return np.abs(off), (np.mod(off, 65536.0) if unsigned else off), _per_channel(c, "SCALE", n, 1.0) * g, unsigned


def _stored_analog(path, n_frames: int, n_ch: int):
    """(C, S) analog samples as stored in an Intel file's data blocks (each frame: 4 words per 3D point,
    then the analog samples channel by channel, sample by sample; float32 or int16 by the header's scale
    sign), or None when that cannot be read."""
    try:
        raw = Path(path).read_bytes()
    except (OSError, TypeError):
        return None
    if len(raw) < 512 or n_ch <= 0 or raw[0] < 1:
        return None
    param_start = (raw[0] - 1) * 512
    if len(raw) < param_start + 4 or raw[param_start + 3] != 84:           # 84: Intel
        return None
    w = np.frombuffer(raw[:6], dtype="<u2")
    n_points, n_analog = int(w[1]), int(w[2])
    scale = float(np.frombuffer(raw[12:16], dtype="<f4")[0])
    start = (int(np.frombuffer(raw[16:18], dtype="<u2")[0]) - 1) * 512
    per, width = 4 * n_points + n_analog, (4 if scale < 0 else 2)
    if n_analog % n_ch or start < 0 or len(raw) < start + n_frames * per * width:
        return None
    a = np.frombuffer(raw, dtype="<f4" if scale < 0 else "<i2", count=n_frames * per, offset=start)
    return a.reshape(n_frames, per)[:, 4 * n_points:].reshape(n_frames * (n_analog // n_ch), n_ch).T.astype(float)


def _analog(c, path=None) -> np.ndarray:
    """(C, S) physical analog samples by the C3D spec (see :func:`_analog_offsets`), computed here from the
    stored samples (:func:`_stored_analog`).  Where those cannot be read (not an Intel file), from ezc3d's
    values, which subtract |OFFSET|: the difference (|OFFSET| - OFFSET) * SCALE * GEN_SCALE added back, and
    with ANALOG:FORMAT UNSIGNED in an integer file a stored word ezc3d read as negative is 65536 higher."""
    v = np.asarray(c["data"]["analogs"], float)[0]
    n = v.shape[0]
    if n == 0:
        return v
    ez, spec, sg, unsigned = _analog_offsets(c, n)
    integer = float(_param(c, "POINT", "SCALE", np.ones(1)).ravel()[0]) > 0
    stored = None if path is None else _stored_analog(path, c["data"]["points"].shape[2], n)
    if stored is not None and stored.shape == v.shape:
        if unsigned and integer:
            stored = np.mod(stored, 65536.0)
        return (stored - spec[:, None]) * sg[:, None]
    out = v + ((ez - spec) * sg)[:, None]
    if unsigned and integer:
        with np.errstate(invalid="ignore", divide="ignore"):
            raw = np.round(v / sg[:, None]) + ez[:, None]              # ezc3d: v = (raw - |OFFSET|) * SCALE
        out = np.where((raw < 0) & (sg != 0)[:, None], out + 65536.0 * sg[:, None], out)
    return out


_CHANNELS = {1: 6, 2: 6, 3: 8, 4: 6}                 # analog channels of each plate type (C3D spec)
_OWN_TYPES = (2, 3, 4)                               # computed here; other types through ezc3d
_MOMENT_UNITS = {"nmm": 1e-3, "ncm": 1e-2, "nm": 1.0}


def _read_plates(c, path: Path, unit: str, notes: list):
    """The file's force plates combined (``trc.combine_plates``): the ground reaction on the person [N] and
    the centre of pressure [m] in the lab; None without plates.  A plate whose channels the file does not
    hold (a markers-only export that kept FORCE_PLATFORM) leaves the plates out, said in ``notes``."""
    n = _plates_used(c)
    if n <= 0:
        return None
    a = _analog(c, path)
    types, chan = _plate_channels(c, n, path)
    for i in range(n):
        need = _CHANNELS.get(int(types[i]))
        if need is not None and chan.shape[0] < need:
            raise C3DError(f"{path}: force plate {i + 1} (type {types[i]}) needs {need} FORCE_PLATFORM:CHANNEL "
                           f"entries, the file gives {chan.shape[0]}")
        used = chan[:need, i] if need else chan[:, i]
        if np.any(used < 1) or np.any(used > a.shape[0]):
            notes.append(f"{path}: force plate {i + 1}'s analog channels {used.tolist()} are not among the file's "
                         f"{a.shape[0]} analog channels (a markers-only export?): the force plates are left out")
            return None
    unknown = sorted({int(t) for t in types[:n]} - set(_CHANNELS))
    if unknown:
        notes.append(f"{path}: force plate type {', '.join(map(str, unknown))} is not read by this tool (types 1-4 "
                     "are): the force plates are left out")
        return None
    poly = _param(c, "FORCE_PLATFORM", "FPCOPPOLY")
    zero = _zero_frames(c, path, notes)
    if all(int(t) in _OWN_TYPES for t in types[:n]) and not (poly is not None and np.any(np.asarray(poly, float) != 0)):
        if zero is not None:
            a = _zeroed(c, unit, a, types, chan, n, zero, path, notes)
        plates = _own_plates(c, unit, a, path, notes)
    else:                                 # type 1, a Kistler CoP polynomial: ezc3d's conventions
        bad = _ezc3d_offset_problem(c, types[:n], chan, a.shape[0])
        if bad:
            notes.append(f"{path}: {bad}: the force plates are left out")
            return None
        if zero is not None:              # ezc3d 1.7.2 computes these plates from the raw channels, no baseline
            notes.append(f"{path}: FORCE_PLATFORM:ZERO = {zero[0]}, {zero[1]} is not applied: ezc3d computes this "
                         "plate type (1, or a Kistler CoP polynomial) and subtracts no baseline; the forces are read "
                         "as the file holds them")
        try:
            import ezc3d
            plates = _ezc3d_plates(ezc3d.c3d(str(path), extract_forceplat_data=True), unit)
        except Exception as exc:
            raise C3DError(f"{path}: its FORCE_PLATFORM parameters cannot be used ({exc})") from None
        plates = [(f[:a.shape[1]], p[:a.shape[1]]) for f, p in plates]        # a long file's padding left out
    return _forces(c, plates, str(path))


def _zero_frames(c, path, notes: list) -> tuple[int, int] | None:
    """FORCE_PLATFORM:ZERO as (first, last) 1-based frames of the file (counted from its first frame) whose
    analog samples' mean is the baseline of each plate channel (the C3D spec), or None: absent, 0, 0 or
    1, 0 (no baseline); 0, N is 1, N (the spec: there is no frame 0).  A range that is reversed, reaches
    outside the recording or is not two whole numbers is not guessed at: ignored, said in ``notes``."""
    v = _param(c, "FORCE_PLATFORM", "ZERO")
    if v is None:
        return None
    try:
        z = np.asarray(v, float).ravel()
    except (TypeError, ValueError):
        z = np.array([np.nan])
    shown = ", ".join(str(x) for x in np.asarray(v).ravel()[:4])
    if z.size != 2 or not np.all(np.isfinite(z) & (z == np.round(z))):
        notes.append(f"{path}: FORCE_PLATFORM:ZERO = {shown} is not two frame numbers (first, last): ignored, no "
                     "baseline subtracted from the force plates")
        return None
    first, last = int(z[0]), int(z[1])
    if (first, last) in ((0, 0), (1, 0)):
        return None
    first = 1 if first == 0 else first
    k = c["data"]["points"].shape[2]
    start = int(c["header"]["points"]["first_frame"]) + 1
    numbered = f" (frames 1..{k}, counted from the file's first frame, {start} in its header)" if start != 1 \
        else f" (frames 1..{k})"
    if last < first:
        notes.append(f"{path}: FORCE_PLATFORM:ZERO = {shown} is a reversed range of frames: ignored, no baseline "
                     "subtracted from the force plates")
        return None
    if first < 1 or last > k:
        notes.append(f"{path}: FORCE_PLATFORM:ZERO = {shown} names frames outside the recording{numbered}: ignored, "
                     "no baseline subtracted from the force plates")
        return None
    return first, last


def _zeroed(c, unit: str, a: np.ndarray, types, chan, n: int, zero: tuple[int, int], path, notes: list) -> np.ndarray:
    """The analog channels ``a`` (C, S) with each plate's channels less their mean over the analog samples of
    frames ``zero`` (:func:`_zero_frames`); the other channels (EMG ...) as they are.  The spec asks for an
    unloaded plate over those frames, which the data cannot tell from an offset: a plate whose baseline is a
    force as large as a load (>= ``PLATE_LOADED_N``: a participant already on it, or data already zeroed
    with someone standing there) keeps its channels as they are, said in ``notes`` with the baseline's
    size (subtracting it would take the participant's weight out of every frame).  A missing (NaN) sample is
    left out of its channel's mean; a plate with a channel that has no finite sample there keeps its
    channels as they are, said."""
    from .trc import PLATE_LOADED_N
    ratio = max(1, a.shape[1] // max(1, c["data"]["points"].shape[2]))
    plate_rows = [[int(ch) - 1 for ch in chan[:_CHANNELS[int(types[i])], i]] for i in range(n)]
    rows = sorted({r for pr in plate_rows for r in pr})
    base = np.zeros((a.shape[0], 1))
    seg = a[rows, (zero[0] - 1) * ratio:zero[1] * ratio]
    finite = np.isfinite(seg).any(axis=1)
    # a missing (NaN) sample is left out of its channel's mean; a channel with none finite has no baseline
    base[np.asarray(rows)[finite], 0] = [float(np.mean(r[np.isfinite(r)])) for r in seg[finite]]
    with np.errstate(invalid="ignore", divide="ignore"):
        carried = [float(np.linalg.norm(f[0])) for f, _ in _own_plates(c, unit, base, path)]
    for i, f in enumerate(carried):
        empty = [r + 1 for r in plate_rows[i] if not finite[rows.index(r)]]
        if empty:
            notes.append(f"{path}: force plate {i + 1}: analog channel{'s' if len(empty) > 1 else ''} "
                         f"{', '.join(map(str, empty))} {'have' if len(empty) > 1 else 'has'} no finite sample in "
                         f"FORCE_PLATFORM:ZERO frames {zero[0]}..{zero[1]}: no baseline, not subtracted")
            base[plate_rows[i], 0] = 0.0
        elif not f < PLATE_LOADED_N:                 # NaN too: nothing subtracted
            notes.append(f"{path}: force plate {i + 1}: its baseline over FORCE_PLATFORM:ZERO frames {zero[0]}..{zero[1]} "
                         f"is a force of {f:.0f} N (>= {PLATE_LOADED_N:g} N): a load, not the offset of an empty "
                         "plate (a participant on it then?): not subtracted; for a baseline, set ZERO to frames "
                         "when the plate was empty")
            base[plate_rows[i], 0] = 0.0
    out = a.copy()
    out[rows] -= base[rows]
    return out


def _plate_channels(c, n: int, path):
    """FORCE_PLATFORM:TYPE (n,) and CHANNEL (rows, n), 1-based analog channel numbers."""
    try:
        types = np.asarray(_param(c, "FORCE_PLATFORM", "TYPE"), int).ravel()
        chan = np.asarray(_param(c, "FORCE_PLATFORM", "CHANNEL"), int)
        chan = chan.reshape(chan.shape[0], -1, order="F") if chan.ndim == 2 else chan.reshape(-1, n, order="F")
    except (TypeError, ValueError):
        raise C3DError(f"{path}: FORCE_PLATFORM:USED = {n} but its TYPE / CHANNEL parameters are missing or not "
                       "numbers") from None
    if types.size < n or chan.shape[1] < n:
        raise C3DError(f"{path}: FORCE_PLATFORM:USED = {n} but TYPE gives {types.size} and CHANNEL {chan.shape[1]} "
                       "plate(s)")
    return types, chan


def _ezc3d_offset_problem(c, types, chan, n_analog) -> str:
    """Why ezc3d would compute these plates wrong ("" if it would not): a plate channel whose ANALOG:OFFSET
    ezc3d misreads (it subtracts |OFFSET|), unsigned integer samples (ezc3d 1.7.2 reads them signed)."""
    ez, spec, _, unsigned = _analog_offsets(c, n_analog)
    if unsigned and float(_param(c, "POINT", "SCALE", np.ones(1)).ravel()[0]) > 0:
        return ("ANALOG:FORMAT is UNSIGNED in an integer file: ezc3d, which computes this plate type, reads the "
                "samples as signed")
    for i, t in enumerate(types):
        for ch in chan[:_CHANNELS[int(t)], i]:
            if ez[ch - 1] != spec[ch - 1]:
                return (f"force plate {i + 1} (type {t}) uses analog channel {ch} with ANALOG:OFFSET {spec[ch - 1]:g}; "
                        f"ezc3d, which computes this plate type, would subtract {ez[ch - 1]:g} (|OFFSET|, against "
                        "the C3D spec)")
    return ""


def _geometry(c, n: int, path):
    corners, origin = _param(c, "FORCE_PLATFORM", "CORNERS"), _param(c, "FORCE_PLATFORM", "ORIGIN")
    try:
        corners = np.asarray(corners, float).reshape(3, 4, -1, order="F")
        origin = np.asarray(origin, float).reshape(3, -1, order="F")
    except (TypeError, ValueError):
        corners = origin = None
    if corners is None or origin is None or corners.shape[2] < n or origin.shape[1] < n:
        raise C3DError(f"{path}: FORCE_PLATFORM:CORNERS (3 x 4 per plate) and ORIGIN (3 per plate) must be given "
                       f"for each of the {n} plates")
    return corners, origin


def _own_plates(c, unit: str, a: np.ndarray | None = None, path="", notes: list | None = None) -> list:
    """Plates of types 2 (Fx Fy Fz Mx My Mz), 4 (the same through FORCE_PLATFORM:CAL_MATRIX) and 3 (Kistler:
    fx12 fx34 fy14 fy23 fz1..fz4, ORIGIN = (a, b, az0)) from the spec-scaled analog channels ``a``:
    [(ground reaction (S, 3) [N], centre of pressure (S, 3) [m])] in the lab.  The C3D conventions, as ezc3d
    takes them: the channels are the force ON the plate and the moments about the transducer, in the
    plate's axes (x along corner 1 - corner 2, y along corner 1 - corner 4, z = x * y); ORIGIN is the vector
    from the transducer to the surface centre in those axes (a positive z, which some software writes, is
    negated); CORNERS, ORIGIN and the CoP in POINT:UNITS, the moments in N x POINT:UNITS unless the moment
    channels' ANALOG:UNITS say Nmm or Nm."""
    n = _plates_used(c)
    types, chan = _plate_channels(c, n, path)
    corners, origin = _geometry(c, n, path)
    units = _strings(c, "ANALOG", "UNITS")
    cal = _param(c, "FORCE_PLATFORM", "CAL_MATRIX")
    to_m = _UNITS[unit]
    a = _analog(c) if a is None else a
    out = []
    for i in range(n):
        t = int(types[i])
        ch = a[chan[:_CHANNELS[t], i] - 1]
        o = origin[:, i].copy()
        if t == 3:                     # Kistler: a, b are the sensors' offsets (magnitudes), az0 below the surface
            o[2] = -abs(o[2])
        elif o[2] > 0:
            o = -o
        if t == 3:
            fz = ch[4:8]
            f = np.vstack([ch[0] + ch[1], ch[2] + ch[3], fz.sum(axis=0)])
            m = np.vstack([o[1] * (fz[0] + fz[1] - fz[2] - fz[3]), o[0] * (fz[1] + fz[2] - fz[0] - fz[3]),
                           o[1] * (ch[1] - ch[0]) + o[0] * (ch[2] - ch[3])])
            m = m + np.cross(f.T, [0.0, 0.0, o[2]]).T
        else:
            d = ch
            if t == 4:
                try:
                    d = np.asarray(cal, float).reshape(6, 6, -1, order="F")[:, :, i] @ ch
                except (TypeError, ValueError, IndexError):
                    raise C3DError(f"{path}: force plate {i + 1} is type 4 but FORCE_PLATFORM:CAL_MATRIX is not a "
                                   "6 x 6 matrix per plate") from None
            else:
                mu = [units[k - 1].lower().replace(".", "").replace("*", "").replace(" ", "").replace("-", "")
                      .replace("·", "") if k - 1 < len(units) else "" for k in chan[3:6, i]]
                if mu[0] in _MOMENT_UNITS and len(set(mu)) == 1:
                    d = np.vstack([d[:3], d[3:] * (_MOMENT_UNITS[mu[0]] / to_m)])
                elif any(u not in ("", "v", "mv") for u in mu) and notes is not None:
                    notes.append(f"{path}: force plate {i + 1}'s moment channels' units {sorted(set(mu))} are not "
                                 f"N mm or N m: read as N x POINT:UNITS ({unit})")
            f = d[:3]
            m = d[3:] + np.cross(f.T, o).T
        cr = corners[:, :, i]
        x, y = cr[:, 0] - cr[:, 1], cr[:, 0] - cr[:, 3]
        z = np.cross(x, y)
        if not (np.linalg.norm(z) > 1e-9 * max(1.0, np.linalg.norm(x) * np.linalg.norm(y))):
            raise C3DError(f"{path}: force plate {i + 1}'s FORCE_PLATFORM:CORNERS do not span a plane: its axes are "
                           "unknown")
        y = np.cross(z, x)
        rot = np.column_stack([v / np.linalg.norm(v) for v in (x, y, z)])         # plate -> lab
        with np.errstate(invalid="ignore", divide="ignore"):
            local = np.column_stack([-m[1] / f[2], m[0] / f[2], np.zeros(f.shape[1])])
        cop = (cr.mean(axis=1) + local @ rot.T) * to_m
        out.append((-(f.T @ rot.T), cop))               # the reaction on the person: minus the force on the plate
    return out


def _ezc3d_plates(c, unit: str = "mm") -> list:
    """ezc3d's plates as [(ground reaction (S, 3) [N], centre of pressure (S, 3) [m])]: ezc3d gives the
    force on the plate (the C3D convention), negated here; its CoP is in POINT:UNITS."""
    out = []
    for p in c["data"]["platform"]:
        u = str(p.get("unit_position", unit)).strip().lower()
        out.append((-np.asarray(p["force"], float).T, np.asarray(p["center_of_pressure"], float).T
                    * _UNITS.get(u, _UNITS[unit])))
    return out


def _forces(c, plates: list, path: str):
    """The plates' reaction and centre of pressure, combined (``trc.combine_plates``)."""
    from .trc import combine_plates
    if not plates:
        return None
    rate = float(c["header"]["analogs"]["frame_rate"])
    t = np.arange(plates[0][0].shape[0]) / rate
    vertical = int(np.argmax(np.abs(sum(f for f, _ in plates)).mean(axis=0)))
    return combine_plates(t, plates, path, vertical)


def _subject_meta(c, path="", notes=None) -> dict:
    """Body mass [kg] and height [m] where the file has them (SUBJECTS:MASS/HEIGHT, Vicon PROCESSING:
    Bodymass/Height in mm); raw values, checked by the reader against the subject table.  0 or less is
    what Nexus writes for a value left unset: not a value (the next source is used), said in ``notes``."""
    out = {}
    for group, name, key in (("SUBJECTS", "MASS", "mass"), ("SUBJECTS", "HEIGHT", "height"),
                             ("PROCESSING", "Bodymass", "mass"), ("PROCESSING", "Height", "height")):
        try:
            v = float(np.asarray(c["parameters"][group][name]["value"]).ravel()[0])
        except (KeyError, IndexError, TypeError, ValueError):
            continue
        if not (v > 0):                                  # NaN, 0 or negative: unset
            if notes is not None:
                notes.append(f"{path}: {group}:{name} = {v:g}: unset, ignored")
            continue
        if np.isfinite(v) and key not in out:
            out[key] = v
    return out
