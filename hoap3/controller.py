"""Python side of the C controller (``hoap3/controller/``): its configuration from robot.toml and
fsr.toml, the trajectory blob the tool writes, and a ctypes binding for tests and simulation."""
from __future__ import annotations

import ctypes
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import generated
from .fsr import load_calibration
from .robot import Robot, load_robot

__all__ = ["CONTROLLER_DIR", "write_trajectory_blob", "trajectory_blob", "default_config", "Controller",
           "FAULTS", "SC_STATES", "ScConfig", "ScDiagnostics"]

CONTROLLER_DIR = Path(__file__).resolve().parent / "controller"
MAGIC = b"SUTRAJ01"
HEADER = 64
FAULTS = {0: "none", 1: "sensor NaN", 2: "sensor range", 3: "sensor stale", 4: "encoder range", 5: "tracking",
          6: "ZMP outside the sole"}
SC_STATES = {0: "idle", 1: "running", 2: "done", 3: "fault"}


def _fnv1a(data: bytes) -> int:
    h = 2166136261
    for b in data:
        h = ((h ^ b) * 16777619) & 0xFFFFFFFF
    return h


def trajectory_blob(t, q, qd, qdd, dt: float, model_hash: str | None = None) -> bytes:
    """Resample (q, qd, qdd)(t) every ``dt`` seconds into the controller's checked binary format:
    magic, sample count, dt, the model hash's first 16 characters, an FNV-1a checksum, then
    n x (q[3], qd[3], qdd[3]) little-endian doubles."""
    model_hash = model_hash or generated.manifest("fatip3")["hash"]
    t = np.asarray(t, dtype=float)
    tg = np.arange(0.0, t[-1] + 1e-9, dt)
    cols = [np.column_stack([np.interp(tg, t, a[:, j]) for j in range(3)]) for a in (q, qd, qdd)]
    payload = np.hstack(cols).astype("<f8").tobytes()
    n = tg.size
    head = MAGIC + struct.pack("<Id", n, dt) + model_hash[:16].encode() + struct.pack("<I", _fnv1a(payload))
    return head + b"\0" * (HEADER - len(head)) + payload


def write_trajectory_blob(path, t, q, qd, qdd, dt: float = 0.001, model_hash=None) -> Path:
    """:func:`trajectory_blob` written to ``path`` (atomically)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(trajectory_blob(t, q, qd, qdd, dt, model_hash))
    tmp.replace(path)
    return path


class ScCalibration(ctypes.Structure):
    _fields_ = [("a", ctypes.c_double * 4), ("b", ctypes.c_double * 4), ("c", ctypes.c_double * 4),
                ("L", ctypes.c_double * 3), ("LX", ctypes.c_double), ("LY", ctypes.c_double),
                ("MX", ctypes.c_double), ("MY", ctypes.c_double), ("kgf", ctypes.c_double),
                ("threshold", ctypes.c_double)]


class ScConfig(ctypes.Structure):
    """ctypes mirror of ``sc_config`` (standup_controller.h); layout checked against the C sizeof."""
    _fields_ = [("period_s", ctypes.c_double), ("params", ctypes.c_double * 8),
                ("theta_lo", ctypes.c_double * 3), ("theta_hi", ctypes.c_double * 3),
                ("max_step_deg", ctypes.c_double), ("support_lo", ctypes.c_double), ("support_hi", ctypes.c_double),
                ("seat_off_s", ctypes.c_double), ("zmp_out_time_s", ctypes.c_double),
                ("tracking_limit_deg", ctypes.c_double), ("stale_time_s", ctypes.c_double),
                ("fsr_min", ctypes.c_double), ("fsr_max", ctypes.c_double), ("encoder_limit", ctypes.c_int32),
                ("fsr_right", ScCalibration), ("fsr_left", ScCalibration), ("start_blend_s", ctypes.c_double)]


class ScDiagnostics(ctypes.Structure):
    """ctypes mirror of ``sc_diagnostics``."""
    _fields_ = [("t", ctypes.c_double), ("state", ctypes.c_int), ("fault", ctypes.c_int),
                ("zmp_model", ctypes.c_double), ("u_model", ctypes.c_double * 3),
                ("zmp_measured", ctypes.c_double), ("zmp_right", ctypes.c_double), ("zmp_left", ctypes.c_double),
                ("force_right", ctypes.c_double), ("force_left", ctypes.c_double),
                ("theta_cmd", ctypes.c_double * 3)]


def _cal(foot: str) -> ScCalibration:
    c = load_calibration(foot)
    return ScCalibration((ctypes.c_double * 4)(*c.a), (ctypes.c_double * 4)(*c.b), (ctypes.c_double * 4)(*c.c),
                         (ctypes.c_double * 3)(*c.L), c.LX, c.LY, c.MX, c.MY, c.kgf, c.threshold)


def default_config(params, robot: Robot | None = None, period_s: float = 0.001, seat_off_s: float = 0.5,
                   max_step_deg: float = 0.5, zmp_out_time_s: float = 0.1, tracking_limit_deg: float = 10.0,
                   stale_time_s: float = 0.05, start_blend_s: float = 0.3, zmp_window=None) -> ScConfig:
    """The controller's configuration for HOAP-3 #0035 (limits from robot.toml, FSR calibration from
    fsr.toml) and pendulum parameters ``params``.  Documented defaults: slew 0.5 deg per 1 ms period
    (500 deg/s), ZMP outside the sole for 0.1 s after seat-off stops, encoders 10 deg off their
    command or foot sensors frozen for 50 ms are faults; the commands start at the measured posture
    (``hold``) and blend into the plan over ``start_blend_s`` = 0.3 s (a robot seated a little off the
    plan's first posture, e.g. on a higher chair, is not jerked to it).

    ``zmp_window`` (lo, hi) [m]: the watchdog's ZMP interval.  Default: the sole (-40 .. +68 mm) inset
    by 2 mm: a centre of pressure on the sole's edge means the foot is pivoting on its heel or toe,
    and the MuJoCo study shows a watchdog at the very edge missing a fall (the measured ZMP flickers
    just inside it).  The recorded real run peaks at +65.3 mm (both feet, force-weighted): inside."""
    robot = robot or load_robot()
    lim = robot.theta_limits
    if zmp_window is None:
        zmp_window = (robot.support[0] + 0.002, robot.support[1] - 0.002)
    if not zmp_window[0] < zmp_window[1]:
        raise ValueError(f"zmp_window {zmp_window}: need lo < hi [m]")
    return ScConfig(period_s, (ctypes.c_double * 8)(*params), (ctypes.c_double * 3)(*lim[:, 0]),
                    (ctypes.c_double * 3)(*lim[:, 1]), max_step_deg, zmp_window[0], zmp_window[1],
                    seat_off_s, zmp_out_time_s, tracking_limit_deg, stale_time_s, 0.0, 4095.0, 209 * 200,
                    _cal("right"), _cal("left"), start_blend_s)


_LIB: dict = {}


def _lib(cflags=("-O2",)):
    key = tuple(cflags)
    if key not in _LIB:
        src = CONTROLLER_DIR / "standup_controller.c"
        path = generated.build_shared("fatip3", extra_sources=[src], cflags=(*cflags, f"-I{CONTROLLER_DIR}"))
        lib = generated.load_library(path)
        lib.sc_load_trajectory.argtypes = [ctypes.c_char_p, ctypes.c_size_t, ctypes.c_char_p, ctypes.c_void_p]
        lib.sc_init.argtypes = [ctypes.c_void_p, ctypes.POINTER(ScConfig), ctypes.c_void_p,
                                ctypes.POINTER(ctypes.c_int32)]
        lib.sc_step.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_int32), ctypes.POINTER(ctypes.c_double),
                                ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int32),
                                ctypes.POINTER(ScDiagnostics)]
        for name in ("sc_sizeof_controller", "sc_sizeof_trajectory", "sc_sizeof_config", "sc_sizeof_diagnostics"):
            getattr(lib, name).restype = ctypes.c_size_t
        assert lib.sc_sizeof_config() == ctypes.sizeof(ScConfig), "ScConfig layout differs from the C struct"
        assert lib.sc_sizeof_diagnostics() == ctypes.sizeof(ScDiagnostics), "ScDiagnostics layout differs"
        _LIB[key] = lib
    return _LIB[key]


@dataclass
class Step:
    cmd: np.ndarray
    state: int
    diag: ScDiagnostics


class Controller:
    """One controller instance (its C struct owned here)."""

    def __init__(self, blob: bytes, config: ScConfig, hold, model_hash: str | None = None):
        self.lib = lib = _lib()
        self._traj = ctypes.create_string_buffer(lib.sc_sizeof_trajectory())
        self._ctl = ctypes.create_string_buffer(lib.sc_sizeof_controller())
        h = (model_hash or generated.manifest("fatip3")["hash"])[:16].encode()
        rc = lib.sc_load_trajectory(blob, len(blob), h, self._traj)
        if rc != 0:
            raise ValueError({-1: "bad argument", -2: "corrupted trajectory blob", -3: "trajectory made for another "
                              "model (hash)", -4: "trajectory blob size"}.get(rc, f"error {rc}"))
        self.config = config
        self._hold = (ctypes.c_int32 * 23)(*np.asarray(hold, dtype=np.int64))
        rc = lib.sc_init(self._ctl, ctypes.byref(config), self._traj, self._hold)
        if rc != 0:
            raise ValueError("controller refused its configuration (invalid pendulum parameters?)")
        self._enc = (ctypes.c_int32 * 23)()
        self._fr = (ctypes.c_double * 4)()
        self._fl = (ctypes.c_double * 4)()
        self._cmd = (ctypes.c_int32 * 23)()
        self._diag = ScDiagnostics()

    def step(self, encoders, fsr_right, fsr_left) -> Step:
        self._enc[:] = [int(v) for v in encoders]
        self._fr[:] = [float(v) for v in fsr_right]
        self._fl[:] = [float(v) for v in fsr_left]
        st = self.lib.sc_step(self._ctl, self._enc, self._fr, self._fl, self._cmd, ctypes.byref(self._diag))
        d = ScDiagnostics.from_buffer_copy(self._diag)
        return Step(np.frombuffer(self._cmd, dtype=np.int32).copy(), st, d)
