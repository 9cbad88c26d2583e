"""Python side of the C controller (``hoap3/controller/``): its configuration from robot.toml and
fsr.toml, the trajectory blob the tool writes, and a ctypes binding for tests and simulation.

The controller C is written once for any model and compiled per model (one shared library each,
against ``generated/<name>/standup_model.h``); every size here (joints, parameters, servo slots) is read
from that compiled library (``sc_nq``, ``sc_np``, ``sc_n_sagittal``, ``sc_sizeof_*``), never re-declared.
Every function takes the model (a :class:`derive.Model` or its name; default
:data:`derive.DEFAULT_MODEL`):

    cfg = default_config(model, params)                  # robot.toml + fsr.toml, checked by the C
    blob = trajectory_blob(t, q, qd, qdd, 0.001, model)  # names the model (hash prefix and NQ)
    ctl = Controller(blob, cfg, hold)                    # the model of cfg; refuses another's blob
"""
from __future__ import annotations

import ctypes
import math
import operator
import re
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import generated
from derive import DEFAULT_MODEL, Model
from .files import _ANY_RANGE, JOINTS
from .atomic import write_atomic
from .fsr import load_calibration
from .robot import Robot, load_robot

__all__ = ["CONTROLLER_DIR", "write_trajectory_blob", "trajectory_blob", "default_config", "Controller",
           "FAULTS", "SC_STATES", "ScConfig", "ScDiagnostics", "MAX_SAMPLES", "joint_ranges_counts",
           "error_name", "load_trajectory_blob", "BlobError", "binding", "Binding", "sagittal_order",
           "ScCalibration", "fsr_calibration", "blob_checksum"]

CONTROLLER_DIR = Path(__file__).resolve().parent / "controller"
FAULTS = {0: "none", 1: "sensor NaN", 2: "sensor range", 3: "sensor stale", 4: "encoder range", 5: "tracking",
          6: "ZMP outside the sole", 7: "reference not finite"}
SC_STATES = {0: "idle", 1: "running", 2: "done", 3: "fault"}


def _header_macros() -> dict:
    """The blob layout and capacity as the C header defines them (one place: standup_controller.h)."""
    text = (CONTROLLER_DIR / "standup_controller.h").read_text()
    out = {}
    for name, val in re.findall(r"^#define (SC_\w+) (\S+)", text, re.M):
        if val.startswith('"'):
            out[name] = val.strip('"').encode()
        elif re.fullmatch(r"\d+", val):
            out[name] = int(val)
        elif re.fullmatch(r"[\d.e+-]+", val):
            out[name] = float(val)
    return out


_H = _header_macros()
MAGIC = _H["SC_BLOB_MAGIC"]
HEADER = _H["SC_BLOB_HEADER_BYTES"]
#: bytes of one joint in a sample (q, qd, qdd); a sample is this times the model's NQ
BYTES_PER_JOINT = _H["SC_BLOB_BYTES_PER_JOINT"]
#: the most samples an sc_trajectory holds (SC_MAX_SAMPLES)
MAX_SAMPLES = _H["SC_MAX_SAMPLES"]
N_JOINTS = _H["SC_N_JOINTS"]
if N_JOINTS != len(JOINTS):
    raise RuntimeError(f"standup_controller.h SC_N_JOINTS = {N_JOINTS}, hoap3/files.py JOINTS has {len(JOINTS)}")


def _model(model) -> Model:
    """A :class:`derive.Model` from a Model, a name or None (the default model)."""
    return Model.load(DEFAULT_MODEL if model is None else model)


def blob_checksum(blob) -> int:
    """The checksum a trajectory blob carries at ``SC_BLOB_AT_CHECKSUM``: CRC-32 (zlib's, as
    standup_controller.c's ``crc32_update``) of the header before it, then of the samples.  ``blob``:
    bytes, bytearray or memoryview of a whole blob (its checksum field is not read)."""
    mv = memoryview(blob)
    return zlib.crc32(mv[HEADER:], zlib.crc32(mv[:_H["SC_BLOB_AT_CHECKSUM"]]))


def _finite_array(name, a, shape) -> np.ndarray:
    try:
        a = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: not an array of numbers") from None
    if a.shape != shape:
        raise ValueError(f"{name}: shape {a.shape}, need {shape}")
    bad = np.flatnonzero(~np.isfinite(a.reshape(len(a), -1)).all(axis=1)) if a.size else []
    if len(bad):
        raise ValueError(f"{name}: sample {bad[0]} is not finite ({a[bad[0]]})")
    return a


def trajectory_blob(t, q, qd, qdd, dt: float, model=None, model_hash: str | None = None) -> bytes:
    """Resample (q, qd, qdd)(t) every ``dt`` seconds (from t = 0, linear interpolation) into the
    controller's checked binary format (standup_controller.h: magic, count, sizes, dt, the model
    hash's first 16 characters, the model's NQ, then n x (q[NQ], qd[NQ], qdd[NQ]) little-endian
    doubles, and a CRC-32 checksum over all of it: :func:`blob_checksum`).

    ``model``: the :class:`derive.Model` (or name) the plan is for (default: the default model); a
    controller built for another refuses the blob.  ``model_hash`` overrides the hash written (tests).
    ``dt`` must be the controller's period (it refuses a blob of any other).  Raises ValueError,
    naming the argument, for a non-finite or non-positive ``dt``, ``t`` not 1-D, not finite, not
    starting at 0 or not strictly increasing, arrays not of shape (len(t), NQ) or not finite, and a
    plan that needs more than :data:`MAX_SAMPLES` samples."""
    model = _model(model)
    nq = model.n
    model_hash = model_hash or model.hash
    if not (isinstance(model_hash, str) and len(model_hash) >= 16 and model_hash[:16].isascii()):
        raise ValueError(f"model_hash {model_hash!r}: need at least 16 ASCII characters")
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise ValueError(f"dt {dt!r}: not a number") from None
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt = {dt}: the sample interval must be finite and > 0 [s]")
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"t: shape {t.shape}, need at least 2 times")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"t: time {int(np.flatnonzero(~np.isfinite(t))[0])} is not finite")
    if not abs(t[0]) <= 1e-9:
        raise ValueError(f"t[0] = {t[0]}: the plan must start at t = 0")
    steps = np.diff(t)
    if not np.all(steps > 0):
        k = int(np.flatnonzero(~(steps > 0))[0])
        raise ValueError(f"t is not strictly increasing: t[{k}] = {t[k]}, t[{k + 1}] = {t[k + 1]}")
    arrays = [_finite_array(name, a, (t.size, nq)) for name, a in (("q", q), ("qd", qd), ("qdd", qdd))]
    with np.errstate(over="ignore"):
        steps_f = float(t[-1] / dt)
    if not steps_f + 1 <= MAX_SAMPLES + 1e-9:
        need = f"{int(math.floor(steps_f + 1e-9)) + 1}" if math.isfinite(steps_f) else "too many"
        raise ValueError(f"plan of {t[-1]:.3g} s needs {need} samples at dt = {dt:g} s; the controller holds at most "
                         f"{MAX_SAMPLES} ({(MAX_SAMPLES - 1) * dt:.2f} s at {1 / dt:g} Hz)")
    n = int(math.floor(steps_f + 1e-9)) + 1
    if n < 2:
        raise ValueError(f"dt = {dt:g} s: a plan of {t[-1]:.3g} s gives {n} sample; the controller needs at least 2")
    tg = np.arange(n) * dt
    cols = [np.column_stack([np.interp(tg, t, a[:, j]) for j in range(nq)]) for a in arrays]
    samples = np.hstack(cols)
    if not np.all(np.isfinite(samples)):
        k = int(np.flatnonzero(~np.isfinite(samples).all(axis=1))[0])
        raise ValueError(f"resampled sample {k} (t = {k * dt:g} s) is not finite: values too large to interpolate")
    payload = samples.astype("<f8").tobytes()
    head = bytearray(HEADER)
    head[:8] = MAGIC
    struct.pack_into("<II", head, _H["SC_BLOB_AT_COUNT"], n, BYTES_PER_JOINT * nq)
    struct.pack_into("<d", head, _H["SC_BLOB_AT_DT"], dt)
    head[_H["SC_BLOB_AT_HASH"]:_H["SC_BLOB_AT_HASH"] + 16] = model_hash[:16].encode()
    struct.pack_into("<I", head, _H["SC_BLOB_AT_HEADER_BYTES"], HEADER)
    struct.pack_into("<I", head, _H["SC_BLOB_AT_NQ"], nq)
    blob = bytearray(head + payload)
    struct.pack_into("<I", blob, _H["SC_BLOB_AT_CHECKSUM"], blob_checksum(blob))
    return bytes(blob)


def write_trajectory_blob(path, t, q, qd, qdd, dt: float = 0.001, model=None, model_hash=None) -> Path:
    """:func:`trajectory_blob` written to ``path`` atomically (a temporary file in the same folder,
    then renamed): on any error ``path`` is left as it was."""
    path = Path(path)
    write_atomic(path, trajectory_blob(t, q, qd, qdd, dt, model, model_hash))
    return path


class ScCalibration(ctypes.Structure):
    """The C ``sc_fsr_calibration`` of one foot (standup_controller.h): polynomial coefficients a, b, c
    of the four FSRs, L of the force, the sensor geometry LX, LY, MX, MY [m], kgf and the force
    threshold; made by :func:`fsr_calibration`."""
    _fields_ = [("a", ctypes.c_double * 4), ("b", ctypes.c_double * 4), ("c", ctypes.c_double * 4),
                ("L", ctypes.c_double * 3), ("LX", ctypes.c_double), ("LY", ctypes.c_double),
                ("MX", ctypes.c_double), ("MY", ctypes.c_double), ("kgf", ctypes.c_double),
                ("threshold", ctypes.c_double)]


def _structs(nq: int, n_params: int, ns: int, max_samples: int):
    """ctypes mirrors of sc_config, sc_diagnostics and sc_trajectory for a controller compiled for a
    model of ``nq`` joints, ``n_params`` parameters and ``ns`` servo slots (checked against the C
    sizeof by :func:`binding`)."""
    d, i32 = ctypes.c_double, ctypes.c_int32

    class ScConfig(ctypes.Structure):
        """ctypes mirror of ``sc_config`` (standup_controller.h) for one model."""
        _fields_ = [("period_s", d), ("params", d * n_params), ("theta_lo", d * nq), ("theta_hi", d * nq),
                    ("max_step_deg", d), ("support_lo", d), ("support_hi", d), ("seat_off_s", d),
                    ("zmp_out_time_s", d), ("tracking_limit_deg", d), ("stale_time_s", d), ("fsr_min", d),
                    ("fsr_max", d), ("encoder_limit", i32), ("servo_col", i32 * ns), ("servo_offset", i32 * ns),
                    ("servo_counts_per_deg", d * ns), ("joint_lo", i32 * ns), ("joint_hi", i32 * ns),
                    ("fsr_right", ScCalibration), ("fsr_left", ScCalibration), ("start_blend_s", d)]

    class ScDiagnostics(ctypes.Structure):
        """ctypes mirror of ``sc_diagnostics`` for one model."""
        _fields_ = [("t", d), ("state", ctypes.c_int), ("fault", ctypes.c_int), ("zmp_model", d),
                    ("u_model", d * nq), ("zmp_measured", d), ("zmp_right", d), ("zmp_left", d),
                    ("force_right", d), ("force_left", d), ("theta_cmd", d * nq)]

    class Trajectory(ctypes.Structure):
        _fields_ = [("n", ctypes.c_int), ("dt", d), ("q", d * nq * max_samples), ("qd", d * nq * max_samples),
                    ("qdd", d * nq * max_samples)]

    return ScConfig, ScDiagnostics, Trajectory


@dataclass(frozen=True)
class Binding:
    """The controller compiled for one model: the loaded library and its struct types (sizes read from
    the library).  ``Config`` is what :func:`default_config` returns for this model."""
    model: Model
    lib: ctypes.CDLL
    nq: int
    n_params: int
    n_sagittal: int
    Config: type
    Diagnostics: type
    Trajectory: type


_BINDINGS: dict = {}


def binding(model=None, cflags=("-O2",)) -> Binding:
    """The controller C compiled against ``model``'s generated code (one library per model and flags,
    cached), its sizes read from the library (sc_nq, sc_np, sc_n_sagittal, sc_sizeof_*) and checked
    against the model and the ctypes mirrors."""
    model = _model(model)
    key = (model.name, model.hash, str(model.root), tuple(cflags))
    if key in _BINDINGS:
        return _BINDINGS[key]
    src = CONTROLLER_DIR / "standup_controller.c"
    lib = generated.load_library(model.build_shared(extra_sources=[src], cflags=(*cflags, f"-I{CONTROLLER_DIR}")))
    for name in ("sc_nq", "sc_np", "sc_n_sagittal", "sc_max_samples"):
        getattr(lib, name).restype = ctypes.c_int
        getattr(lib, name).argtypes = []
    for name in ("sc_model_name", "sc_model_hash"):
        getattr(lib, name).restype = ctypes.c_char_p
        getattr(lib, name).argtypes = []
    nq, n_params, ns, cap = lib.sc_nq(), lib.sc_np(), lib.sc_n_sagittal(), lib.sc_max_samples()
    if (nq, n_params, lib.sc_model_hash().decode()) != (model.n, model.n_params, model.hash) or cap != MAX_SAMPLES:
        raise RuntimeError(f"the controller library for {model.name} reports nq {nq}, np {n_params}, hash "
                           f"{lib.sc_model_hash().decode()[:16]}, capacity {cap}; the model has {model.n}, "
                           f"{model.n_params}, {model.hash[:16]}, {MAX_SAMPLES}")
    Config, Diagnostics, Trajectory = _structs(nq, n_params, ns, cap)
    Config._binding = Diagnostics._binding = None   # set below (the class knows its model)
    lib.sc_load_trajectory.argtypes = [ctypes.c_char_p, ctypes.c_size_t, ctypes.c_char_p, ctypes.c_double,
                                       ctypes.c_void_p]
    lib.sc_init.argtypes = [ctypes.c_void_p, ctypes.POINTER(Config), ctypes.c_void_p, ctypes.POINTER(ctypes.c_int32)]
    lib.sc_check_config.argtypes = [ctypes.POINTER(Config)]
    lib.sc_step.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_int32), ctypes.POINTER(ctypes.c_double),
                            ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int32),
                            ctypes.POINTER(Diagnostics)]
    lib.sc_error_name.restype = ctypes.c_char_p
    lib.sc_error_name.argtypes = [ctypes.c_int]
    for name in ("sc_sizeof_controller", "sc_sizeof_trajectory", "sc_sizeof_config", "sc_sizeof_diagnostics"):
        getattr(lib, name).restype = ctypes.c_size_t
    for what, cls, size in (("sc_config", Config, lib.sc_sizeof_config()),
                            ("sc_diagnostics", Diagnostics, lib.sc_sizeof_diagnostics()),
                            ("sc_trajectory", Trajectory, lib.sc_sizeof_trajectory())):
        if ctypes.sizeof(cls) != size:
            raise RuntimeError(f"the ctypes mirror of {what} ({ctypes.sizeof(cls)} bytes) differs from the C struct "
                               f"({size} bytes) of the controller built for {model.name}")
    b = Binding(model, lib, nq, n_params, ns, Config, Diagnostics, Trajectory)
    Config._binding = Diagnostics._binding = b
    _BINDINGS[key] = b
    return b


def __getattr__(name):
    """``ScConfig`` / ``ScDiagnostics``: the default model's struct types (binding().Config ...)."""
    if name == "ScConfig":
        return binding().Config
    if name == "ScDiagnostics":
        return binding().Diagnostics
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def fsr_calibration(foot: str) -> ScCalibration:
    """The controller's ``sc_fsr_calibration`` record of one foot (``left`` or ``right``) from
    ``hoap3/fsr.toml`` (lengths in metres), as ``sc_config`` and the C loops (sim/c) take it."""
    c = load_calibration(foot)
    return ScCalibration((ctypes.c_double * 4)(*c.a), (ctypes.c_double * 4)(*c.b), (ctypes.c_double * 4)(*c.c),
                         (ctypes.c_double * 3)(*c.L), c.LX, c.LY, c.MX, c.MY, c.kgf, c.threshold)


def sagittal_order(model=None, robot: Robot | None = None) -> list[str]:
    """The HOAP-3 joint of each servo slot of sc_config (the order of joint_lo/hi, servo_col...): the
    right leg's for the model's joints in order, then the left leg's (``-`` for none), e.g. fatip3:
    r_ankle_pitch, r_knee, r_hip_pitch, l_ankle_pitch, l_knee, l_hip_pitch."""
    sm = (robot or load_robot()).servo_map(_model(model))
    return [JOINTS[c] if c >= 0 else "-" for c in sm.columns.ravel()]


def joint_ranges_counts(robot: Robot | None = None, model=None) -> tuple[list[int], list[int]]:
    """Encoder ranges [counts] of the model's servo slots (order :func:`sagittal_order`; a slot
    without a servo: 0, 0), from robot.toml: the manual's DH ranges ``[joints]`` through each joint's
    ``[servos.*]`` table (counts per degree, offset, the left leg mirrored).  The manual's ranges
    themselves (no margin): an encoder beyond them is a broken sensor or a joint past its stop."""
    sm = (robot or load_robot()).servo_map(_model(model))
    return [int(v) for v in sm.lo.ravel()], [int(v) for v in sm.hi.ravel()]


def _number(name, v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {v!r}: not a number") from None


def default_config(model=None, params=None, robot: Robot | None = None, period_s: float = 0.001,
                   seat_off_s: float = 0.5, max_step_deg: float = 0.5, zmp_out_time_s: float = 0.1,
                   tracking_limit_deg: float = 10.0, stale_time_s: float = 0.05, start_blend_s: float = 0.3,
                   zmp_window=None, fsr_range=(0.0, 4095.0)):
    """The controller's configuration for HOAP-3 #0035 and ``model`` (a :class:`derive.Model` or its
    name): joint limits and the joint-to-servo mapping from robot.toml ([sagittal], [joints],
    [servos.*]), FSR calibration from fsr.toml, and the model's parameters ``params``.  (The form
    ``default_config(params, ...)``, an array first, means the default model.)  Documented defaults:
    slew 0.5 deg per 1 ms period (500 deg/s), ZMP outside the sole for 0.1 s after seat-off stops,
    encoders 10 deg off their command or a foot's sensors frozen for 50 ms are faults; the commands
    start at the measured posture (``hold``) and blend into the plan over ``start_blend_s`` = 0.3 s (a
    robot seated a little off the plan's first posture, e.g. on a higher chair, is not jerked to it).

    ``zmp_window`` (lo, hi) [m]: the watchdog's ZMP interval.  Default: the sole (-40 .. +68 mm) inset
    by 2 mm: a centre of pressure on the sole's edge means the foot is pivoting on its heel or toe,
    and the MuJoCo study shows a watchdog at the very edge missing a fall (the measured ZMP flickers
    just inside it).  The recorded real run peaks at +65.3 mm (both feet, force-weighted): inside.
    ``fsr_range`` (min, max): plausible raw FSR values (the 12-bit converter's 0..4095).

    Returns an instance of ``binding(model).Config``.  Every value is checked by the controller's own
    sc_check_config (the ranges live in one place, standup_controller.h); an invalid one raises
    ValueError naming the argument and the rule; a model joint HOAP-3 has no servo for raises
    ValueError naming the joint and robot.toml [sagittal]."""
    if params is None and not (model is None or isinstance(model, (Model, str))):
        model, params = None, model
    if params is None:
        raise ValueError("params: the model's parameter vector is required (e.g. robot.model_params(model))")
    model = _model(model)
    robot = robot or load_robot()
    lim = robot.joint_limits(model)
    sm = robot.servo_map(model)
    b = binding(model)
    if zmp_window is None:
        zmp_window = (robot.support[0] + 0.002, robot.support[1] - 0.002)
    args = {"period_s": period_s, "seat_off_s": seat_off_s, "max_step_deg": max_step_deg,
            "zmp_out_time_s": zmp_out_time_s, "tracking_limit_deg": tracking_limit_deg,
            "stale_time_s": stale_time_s, "start_blend_s": start_blend_s}
    v = {k: _number(k, x) for k, x in args.items()}
    try:
        win = [_number("zmp_window", x) for x in zmp_window]
        fsr = [_number("fsr_range", x) for x in fsr_range]
        p = np.asarray(params, dtype=float).ravel()
    except TypeError:
        raise ValueError("zmp_window, fsr_range: need two numbers (lo, hi); params: numbers") from None
    if len(win) != 2 or len(fsr) != 2:
        raise ValueError(f"zmp_window {tuple(zmp_window)} / fsr_range {tuple(fsr_range)}: need (lo, hi)")
    if p.size != b.n_params:
        raise ValueError(f"params: {p.size} values, the {model.name} model takes {b.n_params} "
                         f"({', '.join(model.param_names)})")
    ns, nq = b.n_sagittal, b.nq
    d, i32 = ctypes.c_double, ctypes.c_int32
    cfg = b.Config(v["period_s"], (d * b.n_params)(*p), (d * nq)(*lim[:, 0]), (d * nq)(*lim[:, 1]),
                   v["max_step_deg"], win[0], win[1], v["seat_off_s"], v["zmp_out_time_s"],
                   v["tracking_limit_deg"], v["stale_time_s"], fsr[0], fsr[1], _ANY_RANGE,
                   (i32 * ns)(*sm.columns.ravel().tolist()), (i32 * ns)(*sm.offset.ravel().tolist()),
                   (d * ns)(*sm.counts_per_deg.ravel().tolist()), (i32 * ns)(*sm.lo.ravel().tolist()),
                   (i32 * ns)(*sm.hi.ravel().tolist()), fsr_calibration("right"), fsr_calibration("left"), v["start_blend_s"])
    rc = b.lib.sc_check_config(ctypes.byref(cfg))
    if rc != 0:
        field = error_name(rc, model)
        which = {"support_lo/support_hi": ("zmp_window", tuple(win)), "fsr_min/fsr_max": ("fsr_range", tuple(fsr)),
                 "params": ("params", tuple(float(x) for x in p))}
        for key, (arg, val) in which.items():
            if field.startswith(f"config {key}:"):
                raise ValueError(f"{arg} = {val}: {field.split(': ', 1)[1]}")
        for arg, val in v.items():
            if field.startswith(f"config {arg}:"):
                raise ValueError(f"{arg} = {val}: {field.split(': ', 1)[1]}")
        raise ValueError(f"controller configuration refused: {field}")
    return cfg


def error_name(code: int, model=None) -> str:
    """The controller's description of a return code of sc_load_trajectory / sc_init (sc_error_name)."""
    return binding(model).lib.sc_error_name(int(code)).decode()


_I32 = (-2 ** 31, 2 ** 31 - 1)


def _counts(name: str, v, n: int) -> np.ndarray:
    """``v`` as n int32 counts, or ValueError naming ``name``: wrong length, not finite, not whole or
    beyond the int32 range (never wrapped: 2**32 + 5 is not 5)."""
    try:
        a = np.asarray(v)
    except (TypeError, ValueError, OverflowError):
        a = np.asarray(list(v) if np.iterable(v) else [v], dtype=object)
    if a.shape != (n,):
        raise ValueError(f"{name}: shape {a.shape}, need ({n},) counts")
    if a.dtype == object:
        try:
            a = np.array([operator.index(x) for x in a], dtype=object)
        except TypeError:
            raise ValueError(f"{name}: not {n} integer counts") from None
    elif a.dtype.kind == "f":
        bad = np.flatnonzero(~np.isfinite(a) | (a != np.round(a)))
        if bad.size:
            raise ValueError(f"{name}[{bad[0]}] = {a[bad[0]]}: not a whole, finite count")
    elif a.dtype.kind not in "iu":
        raise ValueError(f"{name}: dtype {a.dtype}, need integer counts")
    out = [i for i in range(n) if not _I32[0] <= a[i] <= _I32[1]]
    if out:
        raise ValueError(f"{name}[{out[0]}] = {a[out[0]]}: beyond the int32 range [{_I32[0]}, {_I32[1]}]")
    return a.astype(np.int32)


def _fsr(name: str, v) -> np.ndarray:
    """Four raw FSR values as doubles (NaN passes: the controller's sensor watchdog faults on it)."""
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: not 4 numbers") from None
    if a.shape != (4,):
        raise ValueError(f"{name}: shape {a.shape}, need (4,) raw values CH0..CH3")
    return a


class BlobError(ValueError):
    """A trajectory blob the controller refuses; ``code`` is its sc_error code, the message names the field."""

    def __init__(self, code: int, message: str):
        super().__init__(message)
        self.code = code


def _load(b: Binding, blob: bytes, period_s: float, model_hash, traj) -> None:
    h = None if model_hash is False else (model_hash or b.model.hash)[:16].encode()
    rc = b.lib.sc_load_trajectory(blob, len(blob), h, period_s, traj)
    if rc != 0:
        extra = {-7: f" (the controller's period is {period_s} s)",
                 -11: f" (the controller is built for {b.model.name}, {b.nq} joints)",
                 -3: f" (the controller is built for {b.model.name}, hash {b.model.hash[:16]})"}.get(rc, "")
        if rc == -2:
            if blob[:6] == MAGIC[:6] and blob[6:8].isdigit():
                extra = (f" (it is {blob[:8].decode('ascii')}, an older or newer format: write it again with "
                         "this version, e.g. standup export)")
            else:
                extra = f" (its first bytes are {bytes(blob[:8])!r}, not {MAGIC!r}: not a trajectory blob, or corrupted)"
        elif rc == -4 and len(blob) >= HEADER:
            import struct
            count, sample = struct.unpack_from("<II", blob, _H["SC_BLOB_AT_COUNT"])
            extra = (f" ({len(blob)} bytes; its header says {count} samples of {sample} bytes after a "
                     f"{HEADER}-byte header: {HEADER + count * sample} bytes; truncated, extended or a size field wrong)")
        elif rc == -4:
            extra = f" ({len(blob)} bytes, shorter than the {HEADER}-byte header)"
        raise BlobError(rc, f"trajectory blob refused: {error_name(rc, b.model)}{extra}")


def load_trajectory_blob(blob: bytes, period_s: float, model_hash: str | None | bool = None, model=None):
    """Load ``blob`` with the C loader (sc_load_trajectory) of the controller built for ``model`` with
    period ``period_s``: (dt, q, qd, qdd) as the controller holds them, or :class:`BlobError` naming
    the field at fault (a blob for another model: ``nq`` or ``hash``).  ``model_hash=False`` skips
    the hash check."""
    b = binding(model)
    traj = b.Trajectory()
    _load(b, bytes(blob), float(period_s), model_hash, ctypes.byref(traj))
    n = traj.n
    arr = [np.ctypeslib.as_array(getattr(traj, k))[:n].copy() for k in ("q", "qd", "qdd")]
    return traj.dt, *arr


@dataclass
class Step:
    cmd: np.ndarray
    state: int
    diag: object      # the model's ScDiagnostics (binding(model).Diagnostics)


class Controller:
    """One controller instance (its C struct owned here), of the model ``config`` was made for
    (:func:`default_config`).  The blob is loaded for the period of ``config`` (a blob with another
    dt is refused, and one made for another model: its NQ or hash); every refusal raises ValueError
    with the controller's own description of the field at fault."""

    def __init__(self, blob: bytes, config, hold, model_hash: str | None = None):
        b = getattr(type(config), "_binding", None)
        if not isinstance(b, Binding):
            raise ValueError(f"config: a controller configuration (see default_config), not {type(config).__name__}")
        self.binding, self.model = b, b.model
        self.lib = lib = b.lib
        hold = _counts("hold", hold, N_JOINTS)
        blob = bytes(blob)
        self._traj = ctypes.create_string_buffer(lib.sc_sizeof_trajectory())
        self._ctl = ctypes.create_string_buffer(lib.sc_sizeof_controller())
        _load(b, blob, config.period_s, model_hash, self._traj)
        self.config = config
        self._hold = (ctypes.c_int32 * N_JOINTS)(*hold.tolist())
        rc = lib.sc_init(self._ctl, ctypes.byref(config), self._traj, self._hold)
        if rc != 0:
            raise ValueError(f"controller refused its start: {error_name(rc, b.model)}")
        self._enc = (ctypes.c_int32 * N_JOINTS)()
        self._fr = (ctypes.c_double * 4)()
        self._fl = (ctypes.c_double * 4)()
        self._cmd = (ctypes.c_int32 * N_JOINTS)()
        self._diag = b.Diagnostics()

    def step(self, encoders, fsr_right, fsr_left) -> Step:
        """One period: ``encoders`` 23 counts (whole numbers within int32, else ValueError), ``fsr_right``
        and ``fsr_left`` 4 raw values each (NaN allowed: the controller faults on it)."""
        self._enc[:] = _counts("encoders", encoders, N_JOINTS).tolist()
        self._fr[:] = _fsr("fsr_right", fsr_right).tolist()
        self._fl[:] = _fsr("fsr_left", fsr_left).tolist()
        st = self.lib.sc_step(self._ctl, self._enc, self._fr, self._fl, self._cmd, ctypes.byref(self._diag))
        d = self.binding.Diagnostics.from_buffer_copy(self._diag)
        return Step(np.frombuffer(self._cmd, dtype=np.int32).copy(), st, d)
