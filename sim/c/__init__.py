"""The closed loops in C, compiled per model: the MuJoCo stand-up (``mj_loop.c``, used by
:func:`sim.closed_loop.simulate_standup`) and the software-in-the-loop pendulum (``sil_loop.c``, used
by :func:`hoap3.sil.run_sil`).  Each is one shared library with the model's generated C and the
controller (``hoap3/controller/standup_controller.c``), built like the controller's own
(:meth:`derive.Model.build_shared`: strict warnings, the per-user cache, keyed by a hash of the
compiler, flags, sources and headers) and loaded through :func:`generated.load_library`; the sizes of
the structs shared with Python are read from the library and checked against the ctypes mirrors here.

The MuJoCo loop includes MuJoCo's headers (shipped in the wheel, ``mujoco/include``) and calls
``mj_step`` and ``mj_contactForce`` through pointers taken from the ``libmujoco`` the Python bindings
loaded, so the ``MjModel``/``MjData`` it steps are the bindings' own.
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path

import numpy as np

C_DIR = Path(__file__).resolve().parent

__all__ = ["C_DIR", "mujoco_loop", "sil_loop", "servos_struct", "calibration_struct", "MuJoCoLoop", "SILLoop"]

_D, _I32, _P = ctypes.c_double, ctypes.c_int32, ctypes.c_void_p


def _servos_type(nq: int):
    class Servos(ctypes.Structure):
        _fields_ = [("columns", _I32 * (2 * nq)), ("offset", _I32 * (2 * nq)), ("counts_per_deg", _D * (2 * nq)),
                    ("left_sign", _I32 * nq)]
    return Servos


def servos_struct(Servos, servo_map):
    """The ``sl_servos`` of a :class:`hoap3.robot.ServoMap` (the encoders' and commands' conversions)."""
    sm = servo_map
    left = np.sign(sm.counts_per_deg[1] * sm.counts_per_deg[0]).astype(int)
    left[sm.columns[1] < 0] = 1
    return Servos((_I32 * sm.columns.size)(*sm.columns.ravel().tolist()),
                  (_I32 * sm.offset.size)(*sm.offset.ravel().tolist()),
                  (_D * sm.counts_per_deg.size)(*sm.counts_per_deg.ravel().tolist()),
                  (_I32 * sm.n)(*left.tolist()))


def calibration_struct(foot: str):
    """The controller's ``sc_fsr_calibration`` of one foot (hoap3/fsr.toml)."""
    from hoap3.controller import fsr_calibration
    return fsr_calibration(foot)


def _check_library(lib, model, what: str) -> None:
    lib.sl_nq.restype = ctypes.c_int
    lib.sl_model_hash.restype = ctypes.c_char_p
    if lib.sl_nq() != model.n or lib.sl_model_hash().decode() != model.hash:
        raise RuntimeError(f"the {what} library for {model.name} reports nq {lib.sl_nq()}, hash "
                           f"{lib.sl_model_hash().decode()[:16]}; the model has {model.n}, {model.hash[:16]}")


def _sizes(lib, pairs, model, what) -> None:
    for cname, cls in pairs:
        fn = getattr(lib, cname)
        fn.restype = ctypes.c_size_t
        if fn() != ctypes.sizeof(cls):
            raise RuntimeError(f"the ctypes mirror {cls.__name__} ({ctypes.sizeof(cls)} bytes) differs from the C "
                               f"struct ({fn()} bytes) of the {what} library built for {model.name}")


def _controller_size(lib, controller_lib, model, what) -> None:
    lib.sl_sizeof_controller.restype = ctypes.c_size_t
    controller_lib.sc_sizeof_controller.restype = ctypes.c_size_t
    if lib.sl_sizeof_controller() != controller_lib.sc_sizeof_controller():
        raise RuntimeError(f"the {what} library built for {model.name} has another sc_controller than the "
                           "controller's library (rebuild both)")


@dataclass(frozen=True)
class MuJoCoLoop:
    """The MuJoCo loop compiled for one model: library, struct types, MuJoCo's function pointers."""
    model: object
    lib: ctypes.CDLL
    Setup: type
    Log: type
    Servos: type
    mj_step: int
    mj_contact_force: int


@dataclass(frozen=True)
class SILLoop:
    """The software-in-the-loop loop compiled for one model."""
    model: object
    lib: ctypes.CDLL
    Setup: type
    Log: type
    Servos: type


_CACHE: dict = {}


def _mujoco_files():
    import mujoco
    pkg = Path(mujoco.__file__).resolve().parent
    libs = sorted(pkg.glob("libmujoco.so*"))
    inc = pkg / "include"
    if not libs or not (inc / "mujoco" / "mujoco.h").is_file():
        raise RuntimeError(f"the mujoco package at {pkg} ships no libmujoco.so or include/mujoco/mujoco.h; the C loop "
                           "needs both (use loop='python')")
    return libs[-1], inc, mujoco.__version__


def mujoco_loop(model) -> MuJoCoLoop:
    """The MuJoCo closed loop (``mj_loop.c``) built for ``model`` (a :class:`derive.Model`), cached."""
    from hoap3.controller import CONTROLLER_DIR, binding
    libmj, inc, version = _mujoco_files()
    key = ("mj", model.name, model.hash, str(model.root), version)
    if key in _CACHE:
        return _CACHE[key]
    flags = ("-O2", f"-I{CONTROLLER_DIR}", f"-I{C_DIR}", f"-isystem{inc}",
             f"-DSL_MUJOCO_VERSION_{version.replace('.', '_')}")
    path = model.build_shared(extra_sources=[CONTROLLER_DIR / "standup_controller.c", C_DIR / "mj_loop.c"],
                              cflags=flags)
    import generated
    lib = generated.load_library(path)
    _check_library(lib, model, "MuJoCo loop")
    nq = model.n
    Servos = _servos_type(nq)
    from hoap3.controller import ScCalibration as Cal

    class Setup(ctypes.Structure):
        _fields_ = [("n_periods", _I32), ("substeps", _I32), ("delay_cycles", _I32), ("adr_force", _I32),
                    ("adr_torque", _I32), ("geom_floor", _I32), ("geom_seat", _I32), ("geom_hip", _I32),
                    ("link_qpos", _I32), ("fsr_noise_on", _I32), ("fallen_tip", _D), ("fallen_lift", _D),
                    ("fsr_x", _D * 2), ("servos", Servos), ("cal", Cal * 2)]

    class Log(ctypes.Structure):
        _fields_ = [(k, _P) for k in ("theta", "u", "cop", "zmp", "fz", "loads", "seat", "seat_xz", "foot",
                                      "state", "fault")]

    _sizes(lib, (("sl_sizeof_mj_setup", Setup), ("sl_sizeof_mj_log", Log)), model, "MuJoCo loop")
    _controller_size(lib, binding(model).lib, model, "MuJoCo loop")
    lib.sl_mj_version.restype = ctypes.c_int
    mj = ctypes.CDLL(str(libmj))          # the library the bindings loaded (dlopen returns the same one)
    lib.sl_mj_run.restype = ctypes.c_int
    lib.sl_mj_run.argtypes = [ctypes.POINTER(Setup), _P, _P, _P, _P, _P, _P, _P, _P, _P, ctypes.POINTER(Log)]
    out = MuJoCoLoop(model, lib, Setup, Log, Servos, ctypes.cast(mj.mj_step, _P).value,
                     ctypes.cast(mj.mj_contactForce, _P).value)
    _CACHE[key] = out
    return out


def sil_loop(model) -> SILLoop:
    """The software-in-the-loop loop (``sil_loop.c``) built for ``model``, cached."""
    from hoap3.controller import CONTROLLER_DIR, binding
    key = ("sil", model.name, model.hash, str(model.root))
    if key in _CACHE:
        return _CACHE[key]
    path = model.build_shared(extra_sources=[CONTROLLER_DIR / "standup_controller.c", C_DIR / "sil_loop.c"],
                              cflags=("-O2", f"-I{CONTROLLER_DIR}", f"-I{C_DIR}"))
    import generated
    lib = generated.load_library(path)
    _check_library(lib, model, "SIL loop")
    nq = model.n
    Servos = _servos_type(nq)
    from hoap3.controller import ScCalibration as Cal

    class Setup(ctypes.Structure):
        _fields_ = [("n_periods", _I32), ("substeps", _I32), ("delay_cycles", _I32), ("fsr_noise_on", _I32),
                    ("dt", _D), ("params", _D * model.n_params), ("kp", _D * nq), ("kd", _D * nq),
                    ("u_max", _D * nq), ("support", _D * 2), ("servos", Servos), ("cal", Cal * 2)]

    class Log(ctypes.Structure):
        _fields_ = [(k, _P) for k in ("q", "u", "zmp", "zmp_measured", "state", "fault", "commands", "encoders",
                                      "fsr_raw")]

    _sizes(lib, (("sl_sizeof_sil_setup", Setup), ("sl_sizeof_sil_log", Log)), model, "SIL loop")
    _controller_size(lib, binding(model).lib, model, "SIL loop")
    lib.sl_sil_run.restype = ctypes.c_int
    lib.sl_sil_run.argtypes = [ctypes.POINTER(Setup), _P, _P, _P, _P, _P, _P, ctypes.POINTER(Log)]
    # the sensor model's pieces, for the tests: (calibration, loads[4], raw[4]), (servos, q, noise, enc),
    # (servos, cmd, theta)
    lib.sl_fsr_raw.restype = ctypes.c_int
    lib.sl_fsr_raw.argtypes = [_P, _P, _P]
    lib.sl_encoder_counts.restype = None
    lib.sl_encoder_counts.argtypes = [ctypes.POINTER(Servos), _P, _P, _P]
    lib.sl_command_relative.restype = None
    lib.sl_command_relative.argtypes = [ctypes.POINTER(Servos), _P, _P]
    out = SILLoop(model, lib, Setup, Log, Servos)
    _CACHE[key] = out
    return out
