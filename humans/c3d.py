"""C3D files (what Qualisys and every other motion-capture system exports), through ezc3d."""
from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path

import numpy as np

__all__ = ["C3DError", "MarkerData", "read_markers", "write_markers"]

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
        return next(iter(self.points.values())).shape[0]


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
    [N] is the reaction on the person, ``cop`` (K, 3) [m] in the lab: the moments about the plate centre
    are those of that force at the CoP (the plate's corners tell a reader its axes: ezc3d's convention)."""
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
    moment = np.cross(cop - centre, force)                          # N mm about the plate centre (free moment 0)
    a = np.zeros((1, 6, k))
    a[0, :3, :] = (force @ rot).T                                   # lab -> plate axes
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


def _check_complete(path: Path) -> None:
    """Refuse a truncated file: ezc3d reads whatever frames are there without complaint.

    The C3D header (first 512 bytes, 16-bit words) gives the parameter block, the number of 3D points,
    analog samples per frame, first and last frame, the scale (negative: float storage) and the first
    data block; the file must hold all those frames.  Checked for Intel byte order (what Qualisys,
    Vicon and ezc3d write); other processor types are left to ezc3d.
    """
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise C3DError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if len(raw) < 512 or raw[1] != 0x50:
        raise C3DError(f"{path}: not a readable C3D file (no C3D header)")
    w = np.frombuffer(raw[:20], dtype="<i2")
    n_points, n_analog, first, last = int(w[1]), int(w[2]), int(w[3]), int(w[4])
    scale = float(np.frombuffer(raw[12:16], dtype="<f4")[0])
    data_start = int(np.frombuffer(raw[16:18], dtype="<u2")[0])
    param_start = (raw[0] - 1) * 512
    if len(raw) < param_start + 4 or raw[param_start + 3] != 84:       # 84: Intel
        return
    rate = float(np.frombuffer(raw[20:24], dtype="<f4")[0])
    if not (np.isfinite(rate) and rate > 0):     # ezc3d fails on it with "vector::_M_default_append"
        raise C3DError(f"{path}: the header's frame rate is {rate:g} Hz: not a positive number")
    frames = last - first + 1
    width = 4 if scale < 0 else 2
    need = (data_start - 1) * 512 + frames * (4 * n_points + n_analog) * width
    if frames > 0 and len(raw) < need:
        have = max(0, (len(raw) - (data_start - 1) * 512) // max(1, (4 * n_points + n_analog) * width))
        raise C3DError(f"{path}: truncated: the header announces {frames} frames, the file holds {have}")


def read_markers(path) -> MarkerData:
    """Read every labelled marker of a C3D file into metres; refuse unknown units and truncated files."""
    import ezc3d
    path = Path(path)
    if path.is_dir():
        raise C3DError(f"{path}: is a folder, not a C3D file")
    if not path.is_file():
        if os.path.lexists(path) and not path.is_symlink() or path.exists():
            raise C3DError(f"{path}: not a regular file (a device, FIFO or socket); expected a C3D file")
        if path.is_symlink():
            raise C3DError(f"{path}: a broken or looping symbolic link; expected a C3D file")
        raise C3DError(f"{path}: no such C3D file")
    _check_complete(path)
    try:
        c = ezc3d.c3d(str(path))
    except Exception as exc:                     # ezc3d raises plain RuntimeError/IOError on bad files
        raise C3DError(f"{path}: not a readable C3D file ({exc})") from None
    forces = None
    if _plates_used(c):
        plates = _plain_type2(c)
        if plates is None:                        # anything but the plain case: ezc3d's own conventions
            try:
                plates = _ezc3d_plates(ezc3d.c3d(str(path), extract_forceplat_data=True))
            except Exception as exc:
                raise C3DError(f"{path}: its FORCE_PLATFORM parameters cannot be used ({exc})") from None
        forces = _forces(c, plates, str(path))
    pts = c["data"]["points"]
    labels = list(c["parameters"]["POINT"]["LABELS"]["value"])
    units = c["parameters"]["POINT"].get("UNITS", {}).get("value", [""])
    unit = (units[0] if len(units) else "").strip().lower()
    if unit not in _UNITS:
        raise C3DError(f"{path}: POINT:UNITS = {unit!r}; this tool reads 'mm', 'cm' or 'm'")
    rate = float(c["parameters"]["POINT"]["RATE"]["value"][0])
    if not (np.isfinite(rate) and rate > 0):
        raise C3DError(f"{path}: POINT:RATE = {rate:g} Hz: not a positive number")
    if pts.shape[2] == 0:
        raise C3DError(f"{path}: no frames")
    resid = c["data"]["meta_points"]["residuals"]
    out = {}
    for j, lab in enumerate(labels):
        xyz = pts[:3, j, :].T * _UNITS[unit]
        bad = np.any(~np.isfinite(xyz), axis=1) | (resid[0, j, :] < 0)
        xyz[bad] = np.nan
        out[lab] = xyz
    desc = ""
    try:
        desc = " ".join(c["parameters"]["SUBJECTS"]["DESCRIPTION"]["value"])
    except (KeyError, TypeError):
        pass
    return MarkerData(out, rate, str(path), desc, meta={"units": unit, **_subject_meta(c)}, forces=forces)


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


def _plain_type2(c):
    """The plates of a file whose plates are all type 2 with the transducer at the surface centre (ORIGIN
    0) and unscaled analog channels (what :func:`write_markers` writes): [(force (K,3) [N], cop (K,3) [m])]
    in the lab frame, computed here in a vectorised way; None for anything else (ezc3d then reads it,
    its computation is some 40 ms a file).  The plate's axes come from its corners as ezc3d takes them:
    x along corner 1 - corner 2, y along corner 1 - corner 4, z = x * y."""
    n = int(_plates_used(c))
    types = _param(c, "FORCE_PLATFORM", "TYPE")
    origin, corners, chan = (_param(c, "FORCE_PLATFORM", k) for k in ("ORIGIN", "CORNERS", "CHANNEL"))
    scale, offset = _param(c, "ANALOG", "SCALE", np.ones(1)), _param(c, "ANALOG", "OFFSET", np.zeros(1))
    gen = _param(c, "ANALOG", "GEN_SCALE", np.ones(1))
    try:
        ok = (types is not None and np.all(types.ravel()[:n] == 2) and origin is not None and
              np.all(np.asarray(origin, float) == 0) and np.all(np.asarray(scale, float) == 1) and
              np.all(np.asarray(offset, float) == 0) and np.all(np.asarray(gen, float) == 1))
    except (TypeError, ValueError):
        return None
    if not ok or corners is None or chan is None:
        return None
    a = np.asarray(c["data"]["analogs"], float)[0]
    corners = np.asarray(corners, float).reshape(3, 4, -1, order="F") if corners.ndim < 3 else np.asarray(corners, float)
    chan = np.asarray(chan, int).reshape(6, -1, order="F") if chan.ndim < 2 else np.asarray(chan, int)
    out = []
    for i in range(n):
        cr = corners[:, :, i]
        x = cr[:, 0] - cr[:, 1]
        y = cr[:, 0] - cr[:, 3]
        x, y = x / np.linalg.norm(x), y / np.linalg.norm(y)
        rot = np.column_stack([x, y, np.cross(x, y)])             # plate -> lab
        ch = a[chan[:, i] - 1]                                      # (6, K): Fx Fy Fz Mx My Mz, plate axes
        f, m = ch[:3].T, ch[3:].T
        with np.errstate(invalid="ignore", divide="ignore"):
            local = np.column_stack([-m[:, 1] / f[:, 2], m[:, 0] / f[:, 2], np.zeros(len(f))])
        cop = (cr.mean(axis=1) + local @ rot.T) * 1e-3
        out.append((f @ rot.T, cop))
    return out


def _ezc3d_plates(c) -> list:
    scale = {"mm": 1e-3, "m": 1.0}
    out = []
    for p in c["data"]["platform"]:
        unit = str(p.get("unit_position", "mm")).strip().lower()
        out.append((np.asarray(p["force"], float).T, np.asarray(p["center_of_pressure"], float).T
                    * scale.get(unit, 1e-3)))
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


def _subject_meta(c) -> dict:
    """Body mass [kg] and height [m] where the file has them (SUBJECTS:MASS/HEIGHT, Vicon PROCESSING:
    Bodymass/Height in mm); raw values, checked by the reader against the subject table."""
    out = {}
    for group, name, key in (("SUBJECTS", "MASS", "mass"), ("SUBJECTS", "HEIGHT", "height"),
                             ("PROCESSING", "Bodymass", "mass"), ("PROCESSING", "Height", "height")):
        try:
            v = float(np.asarray(c["parameters"][group][name]["value"]).ravel()[0])
        except (KeyError, IndexError, TypeError, ValueError):
            continue
        if np.isfinite(v) and key not in out:
            out[key] = v
    return out
