"""Software in the loop: the compiled controller drives a simulated HOAP-3 pendulum.

Plant: the model's forward dynamics (``model.functions["fd"]`` of any chain, COM offsets and inertias
included) at 1 kHz, semi-implicit Euler; each joint's position servo is a PD loop on the commanded
angle (HOAP-3's joint micro-controllers run a local position loop; gains below), saturated at the joint
torque limits; commands arrive one cycle late.  Sensors: encoders quantised to counts (the model's
joints' servos, robot.toml [servos.*]) plus +-1 count of noise; foot sensors synthesised from the
plant's ZMP and vertical force (both feet equal) by inverting the FSR calibration, plus noise.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from derive import Model
from .controller import N_JOINTS, Controller, default_config, trajectory_blob
from .fsr import load_calibration, raw_from_zmp
from .atomic import save_figure
from .robot import load_robot

__all__ = ["SILResult", "run_sil", "plot_sil", "default_servo_gains", "write_sil_run", "check_loop_settings"]

#: the longest closed-loop run either simulator accepts [s] (plan + settling): a bound on the arrays
MAX_SIMULATED_S = 600.0


def _real(name, v, lo, hi, integer=False):
    """A real number (an integer when ``integer``) with lo <= v <= hi, else a ValueError naming ``name``
    (NaN fails the comparison, so it is refused)."""
    ok = isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))
    if ok and integer:
        ok = float(v).is_integer() if np.isfinite(float(v)) else False
    if not (ok and lo <= v <= hi):
        kind = "a whole number" if integer else "a number"
        raise ValueError(f"{name} = {v!r}: need {kind} in [{lo:g}, {hi:g}]")
    return int(v) if integer else float(v)


def check_loop_settings(model, u_max, support, kp, kd, delay_cycles, encoder_noise, fsr_noise, seed, dt,
                        settle_s, t_end, hold_counts=None) -> None:
    """The closed loops' settings (the SIL's and MuJoCo's), checked before anything is built: per-joint
    ``u_max`` finite and > 0, ``kp`` finite and > 0, ``kd`` finite and >= 0 (None: the default gains),
    ``support`` two finite numbers heel < toe, ``delay_cycles`` 1..1000, ``encoder_noise`` 0..1000 counts,
    ``fsr_noise`` 0..1000 raw units, ``seed`` a whole number >= 0, ``dt`` 1e-5..0.1 s, ``settle_s``
    0..60 s, the run (``t_end`` + ``settle_s``) at most :data:`MAX_SIMULATED_S`, ``hold_counts`` (when
    given) the 23 finite whole joint counts of a sequence line.  ValueError naming the setting."""
    nq = model.n
    for name, v, strict in (("u_max", u_max, True), ("kp", kp, True), ("kd", kd, False)):
        if v is None and name != "u_max":
            continue
        a = np.asarray(v, dtype=float)
        if a.shape != (nq,):
            raise ValueError(f"{name}: shape {a.shape}, need one value per joint of model {model.name} ({nq})")
        bad = ~(np.isfinite(a) & ((a > 0) if strict else (a >= 0)))
        if bad.any():
            j = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{name}[{j}] ({model.joint_names[j]}) = {float(a[j])!r}: must be finite and "
                             + ("> 0" if strict else ">= 0"))
    sup = np.asarray(support, dtype=float)
    if not (sup.shape == (2,) and np.all(np.isfinite(sup)) and sup[0] < sup[1]):
        raise ValueError(f"support = {support!r}: need (heel, toe) [m] about the ankle, finite, heel < toe")
    _real("delay_cycles", delay_cycles, 1, 1000, integer=True)
    _real("encoder_noise", encoder_noise, 0, 1000, integer=True)
    _real("fsr_noise", fsr_noise, 0, 1000)
    _real("seed", seed, 0, 2**63 - 1, integer=True)
    _real("dt", dt, 1e-5, 0.1)
    _real("settle_s", settle_s, 0, 60)
    if not (float(t_end) + float(settle_s) <= MAX_SIMULATED_S):
        raise ValueError(f"the run lasts {float(t_end) + float(settle_s):g} s (plan + settle_s): at most "
                         f"{MAX_SIMULATED_S:g} s")
    if hold_counts is not None:
        h = np.asarray(hold_counts, dtype=float)
        if h.shape != (N_JOINTS,) or not np.all(np.isfinite(h)) or not np.all(h == np.rint(h)):
            raise ValueError(f"hold_counts: need the {N_JOINTS} whole joint counts of a sequence line, got "
                             f"shape {h.shape}" + ("" if h.shape != (N_JOINTS,) else " with a value that is not a "
                                                   "finite whole number"))


@dataclass
class SILResult:
    t: np.ndarray
    q: np.ndarray           # plant absolute angles (K, N)
    q_ref: np.ndarray
    u: np.ndarray           # servo torques (K, N)
    zmp: np.ndarray         # plant ZMP (K,)
    zmp_measured: np.ndarray
    states: np.ndarray
    faults: np.ndarray
    final_error_deg: float
    tracking_rms_deg: float
    tracking_max_deg: float
    torque_peak: np.ndarray
    zmp_after_seat_off: tuple
    seat_off_s: float = 0.0
    joint_names: tuple = ()
    # what the robot's logs would hold (:func:`write_sil_run`): per control period the 23 joint counts
    # the controller commanded and the encoders read, and the raw FSR values CH0..CH3 of each foot
    commands: np.ndarray | None = None      # (K, 23)
    encoders: np.ndarray | None = None      # (K, 23)
    fsr_right_raw: np.ndarray | None = None  # (K, 4)
    fsr_left_raw: np.ndarray | None = None   # (K, 4)

    def summary(self, problem) -> dict:
        """Pass/fail against the deployment criteria: no controller fault, final posture within 1 deg,
        torques within the limits, the plant's ZMP inside the sole after seat-off."""
        faults = sorted({int(f) for f in self.faults if f})
        from .controller import FAULTS
        lo, hi = self.zmp_after_seat_off
        ok_zmp = problem.support[0] <= lo and hi <= problem.support[1]
        ok_u = bool(np.all(self.torque_peak <= problem.u_max + 1e-9))
        return {"success": (not faults) and self.final_error_deg <= 1.0 and ok_u and ok_zmp,
                "fault": ", ".join(FAULTS[f] for f in faults) or "none",
                "final_error_deg": self.final_error_deg, "tracking_rms_deg": self.tracking_rms_deg,
                "tracking_max_deg": self.tracking_max_deg, "torque_peak_Nm": self.torque_peak.tolist(),
                "zmp_after_seat_off_mm": [lo * 1e3, hi * 1e3], "zmp_inside_sole": ok_zmp, "torques_within_limits": ok_u}


def default_servo_gains(model) -> tuple[np.ndarray, np.ndarray]:
    """The SIL's servo PD gains per joint (kp [N m/rad], kd [N m s/rad]): the legs' (below the hip)
    500 / 8, the hip's and those above it 300 / 5."""
    below = np.arange(model.n) < model.hip_joint
    return np.where(below, 500.0, 300.0), np.where(below, 8.0, 5.0)


def run_sil(t_ref, q_ref, qd_ref, qdd_ref, params, u_max, support, seat_off_s: float, hold_counts,
            kp=None, kd=None, delay_cycles: int = 1, encoder_noise: int = 1,
            fsr_noise: float = 1.0, seed: int = 0, dt: float = 0.001, settle_s: float = 0.3,
            substeps: int = 10, model=None, robot=None, loop: str = "c",
            noise_upfront: bool | None = None) -> SILResult:
    """Run the closed loop; the servo PD and the plant advance in ``substeps`` per control period (the
    joint micro-controllers run faster than the 1 ms command loop).

    ``model``: the :class:`derive.Model` (or its name; default: the default model) of the plan (q (K, N)
    absolute angles), of ``params`` and of the plant; the controller is the one compiled for it, its
    servos ``robot``'s (default :func:`hoap3.load_robot`).
    ``u_max``, ``kp``, ``kd``: per joint (gains default: :func:`default_servo_gains`).

    ``loop``: ``"c"`` (default: the whole loop in C, ``sim/c/sil_loop.c``, one call) or ``"python"`` (the
    reference).  The C loop takes the noise of every period drawn up front from ``seed``;
    ``noise_upfront=True`` makes the Python loop take the same draws (then both give the same run: equal
    to the last bit where the C arithmetic is numpy's, docs/simulation.md), else it draws per period
    as it always did."""
    if loop not in ("c", "python"):
        raise ValueError(f"loop must be 'c' or 'python', not {loop!r}")
    if loop == "c" and noise_upfront is False:
        raise ValueError("noise_upfront=False: the C loop takes the noise of every period drawn up front")
    upfront = loop == "c" or bool(noise_upfront)
    model = Model.load(model)
    nq = model.n
    params = model.check_p(params, "params")
    q_ref = np.asarray(q_ref, dtype=float)
    if q_ref.ndim != 2 or q_ref.shape[1] != nq:
        raise ValueError(f"q_ref: shape {q_ref.shape}, model {model.name} has {nq} joints ({', '.join(model.joint_names)})")
    check_loop_settings(model, u_max, support, kp, kd, delay_cycles, encoder_noise, fsr_noise, seed, dt, settle_s,
                        np.asarray(t_ref, dtype=float)[-1] if np.size(t_ref) else 0.0, hold_counts)
    kp0, kd0 = default_servo_gains(model)
    kp, kd = (np.asarray(v if v is not None else v0, dtype=float) for v, v0 in ((kp, kp0), (kd, kd0)))
    u_max = np.asarray(u_max, dtype=float)
    for name, v in (("kp", kp), ("kd", kd), ("u_max", u_max)):
        if v.shape != (nq,):
            raise ValueError(f"{name}: {v.shape}, need one value per joint of model {model.name} ({nq})")
    robot = robot or load_robot()
    servos = robot.servo_map(model)
    left_sign = np.sign(servos.counts_per_deg[1] * servos.counts_per_deg[0]).astype(int)
    rng = np.random.default_rng(seed)
    cfg = default_config(model, params, robot, period_s=dt, seat_off_s=seat_off_s)
    ctl = Controller(trajectory_blob(t_ref, q_ref, qd_ref, qdd_ref, dt, model), cfg, hold_counts)
    n = int(round((t_ref[-1] + settle_s) / dt)) + 1
    if not (isinstance(delay_cycles, (int, np.integer)) and delay_cycles >= 1):
        raise ValueError(f"delay_cycles must be a whole number >= 1 (the command arrives a cycle late), "
                         f"got {delay_cycles!r}")
    if not (isinstance(substeps, (int, np.integer)) and substeps >= 1):
        raise ValueError(f"substeps must be a whole number >= 1, got {substeps!r}")
    noise = None
    if upfront:     # the noise of every period, drawn before the loop (what the C loop takes)
        noise = (rng.integers(-encoder_noise, encoder_noise + 1, (n, nq)), rng.normal(0, fsr_noise, (n, 8)))
    run = _loop_c if loop == "c" else _loop_python
    out = run(model, servos, ctl, q_ref, hold_counts, params, kp, kd, u_max, support, dt, n, substeps, delay_cycles,
              encoder_noise, fsr_noise, rng, left_sign, noise)
    t = np.arange(n) * dt
    Q = out["q"]
    qr = np.column_stack([np.interp(t, t_ref, q_ref[:, j]) for j in range(nq)])
    th_err = np.degrees(np.abs(model.relative_angles(Q) - model.relative_angles(qr)))
    zmp = out["zmp"]
    after = t >= seat_off_s
    return SILResult(t, Q, qr, out["u"], zmp, out["zm"], out["st"],
                     out["fa"], float(th_err[-1].max()), float(np.sqrt(np.mean(th_err ** 2))),
                     float(th_err.max()), np.abs(out["u"]).max(axis=0),
                     (float(zmp[after].min()), float(zmp[after].max())) if after.any() else (np.nan, np.nan),
                     seat_off_s, tuple(model.joint_names), out["cmd"], out["enc"], out["raw_r"], out["raw_l"])


def _loop_python(model, servos, ctl, q_ref, hold_counts, params, kp, kd, u_max, support, dt, n, substeps,
                 delay_cycles, encoder_noise, fsr_noise, rng, left_sign, noise) -> dict:
    """The 1 kHz loop in Python (``loop="python"``, the C loop's reference).  ``noise``: None (drawn per
    period from ``rng``) or the (encoder, FSR) noise of every period drawn up front."""
    nq, f = model.n, model.functions
    cal_r, cal_l = load_calibration("right"), load_calibration("left")
    q = np.array(q_ref[0], dtype=float)
    qd = np.zeros(nq)
    cmd_queue = [np.asarray(hold_counts, dtype=np.int64)] * delay_cycles
    out = {k: [] for k in ("q", "u", "zmp", "zm", "st", "fa", "cmd", "enc", "raw_r", "raw_l")}
    enc = np.asarray(hold_counts, dtype=np.int64).copy()
    last_raw = (np.full(4, 400.0), np.full(4, 400.0))
    for k in range(n):
        # servo torques from the command that arrived (delayed)
        th_cmd = model.relative_angles(servos.counts_to_q(cmd_queue.pop(0)))
        h = dt / substeps
        for _ in range(substeps):
            th, thd = model.relative_angles(q), model.relative_angles(qd)
            u = np.clip(kp * (th_cmd - th) - kd * thd, -u_max, u_max)
            tau = u - np.r_[u[1:], 0.0]         # generalised forces of joint torques (u = A^T tau)
            qdd = np.asarray(f["fd"](q, qd, tau, params)).ravel()
            qd = qd + qdd * h
            q = q + qd * h
        xz, force = (np.asarray(v).ravel() for v in f["zmp"](q, qd, qdd, params))
        # sensors
        cnt = servos.q_to_counts(q)[0]
        e_noise = rng.integers(-encoder_noise, encoder_noise + 1, nq) if noise is None else noise[0][k]
        for leg, sign in ((0, np.ones(nq, dtype=int)), (1, left_sign)):
            for j in range(nq):
                if servos.columns[leg, j] >= 0:
                    enc[servos.columns[leg, j]] = cnt[leg, j] + sign[j] * e_noise[j]
        # a foot's centre of pressure cannot leave the foot: the sensors see at most the sole's edge
        # (plus 2 cm of calibration slack, as the recording shows while seated)
        y_cop = float(np.clip(xz[0], support[0] - 0.02, support[1] + 0.02))
        try:
            if noise is None:
                raw_r = raw_from_zmp(cal_r, force[1] / 2, 0.0, y_cop) + rng.normal(0, fsr_noise, 4)
                raw_l = raw_from_zmp(cal_l, force[1] / 2, 0.0, y_cop) + rng.normal(0, fsr_noise, 4)
            else:
                raw_r = raw_from_zmp(cal_r, force[1] / 2, 0.0, y_cop)
                raw_l = raw_from_zmp(cal_l, force[1] / 2, 0.0, y_cop)
                raw_r, raw_l = raw_r + noise[1][k, :4], raw_l + noise[1][k, 4:]
            last_raw = (raw_r, raw_l)
        except ValueError:
            raw_r, raw_l = last_raw
        step = ctl.step(enc, raw_r, raw_l)
        cmd_queue.append(step.cmd.astype(np.int64))
        out["q"].append(q.copy()); out["u"].append(u); out["zmp"].append(xz[0])
        out["zm"].append(step.diag.zmp_measured); out["st"].append(step.state); out["fa"].append(step.diag.fault)
        out["cmd"].append(step.cmd.astype(np.int64)); out["enc"].append(enc.copy())
        out["raw_r"].append(np.asarray(raw_r, dtype=float)); out["raw_l"].append(np.asarray(raw_l, dtype=float))
    return {k: np.array(v) for k, v in out.items()}


def _loop_c(model, servos, ctl, q_ref, hold_counts, params, kp, kd, u_max, support, dt, n, substeps, delay_cycles,
            encoder_noise, fsr_noise, rng, left_sign, noise) -> dict:
    """The same loop in C (sim/c/sil_loop.c): one call, the log preallocated here."""
    import ctypes
    from sim.c import calibration_struct, servos_struct, sil_loop
    lp = sil_loop(model)
    nq = model.n
    d = ctypes.c_double
    s = lp.Setup(n_periods=n, substeps=int(substeps), delay_cycles=int(delay_cycles), fsr_noise_on=1, dt=float(dt),
                 params=(d * model.n_params)(*params), kp=(d * nq)(*kp), kd=(d * nq)(*kd), u_max=(d * nq)(*u_max),
                 support=(d * 2)(*support), servos=servos_struct(lp.Servos, servos))
    s.cal[0], s.cal[1] = calibration_struct("right"), calibration_struct("left")
    out = {"q": np.empty((n, nq)), "u": np.empty((n, nq)), "zmp": np.empty(n), "zm": np.empty(n),
           "st": np.empty(n, dtype=np.int32), "fa": np.empty(n, dtype=np.int32),
           "cmd": np.empty((n, N_JOINTS), dtype=np.int32), "enc": np.empty((n, N_JOINTS), dtype=np.int32),
           "raw": np.empty((n, 8))}
    log = lp.Log(*(out[k].ctypes.data for k in ("q", "u", "zmp", "zm", "st", "fa", "cmd", "enc", "raw")))
    q = np.array(q_ref[0], dtype=float)
    hold = np.asarray(hold_counts, dtype=np.int64)
    enc = hold.astype(np.int32)
    fifo = np.tile(enc, (int(delay_cycles), 1))
    enc_noise = np.ascontiguousarray(noise[0], dtype=np.int32)
    fsr = np.ascontiguousarray(noise[1], dtype=float)
    rc = lp.lib.sl_sil_run(ctypes.byref(s), ctypes.addressof(ctl._ctl), q.ctypes.data, enc.ctypes.data,
                           fifo.ctypes.data, enc_noise.ctypes.data, fsr.ctypes.data, ctypes.byref(log))
    if rc != n:
        raise RuntimeError(f"the C SIL loop refused its set-up (code {rc}) for model {model.name}")
    for k in ("st", "fa", "cmd", "enc"):
        out[k] = out[k].astype(np.int64)
    raw = out.pop("raw")
    out["raw_r"], out["raw_l"] = raw[:, :4].copy(), raw[:, 4:].copy()
    return out


def write_sil_run(folder, sil: SILResult, **kw):
    """Write a SIL run as the robot's logs (:func:`hoap3.runs.write_run`): the controller's commands as
    the sequence file, the simulated encoders as ``readsequence.csv``, the raw FSR values the
    controller read as ``readsensors.csv`` (rounded to the converter's integers), one line every 2 ms
    of the SIL's 1 kHz; ``kw`` to write_run (e.g. ``meta`` with the plant's parameters: the known
    truth).  Returns the folder's :class:`hoap3.runs.RunFiles`."""
    from .runs import write_run
    if sil.commands is None or sil.encoders is None or sil.fsr_right_raw is None or sil.fsr_left_raw is None:
        raise ValueError("this SILResult does not hold the commands, encoders and raw FSR values a run's logs need "
                         "(made by an older run_sil)")
    return write_run(folder, sil.t, sil.commands, sil.encoders, sil.fsr_left_raw, sil.fsr_right_raw, **kw)


def plot_sil(path, sil: SILResult, problem):
    """The closed loop: planned vs simulated joint angles, and the plant's and the measured ZMP."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pathlib import Path
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    th = np.column_stack([sil.q[:, 0], np.diff(sil.q, axis=1)])
    thr = np.column_stack([sil.q_ref[:, 0], np.diff(sil.q_ref, axis=1)])
    names = tuple(sil.joint_names) or tuple(f"joint {j + 1}" for j in range(th.shape[1]))
    for j, (name, c) in enumerate(zip(names, ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple"))):
        a1.plot(sil.t, np.degrees(thr[:, j]), ":", color=c, lw=1.5)
        a1.plot(sil.t, np.degrees(th[:, j]), "-", color=c, lw=1.2, label=f"{name} (dotted: plan)")
    a1.set_ylabel("joint angle (deg)")
    a1.legend(fontsize=8)
    a1.set_title("Software in the loop: C controller + simulated chain with position servos")
    a2.plot(sil.t, sil.zmp * 1e3, lw=1.2, label="plant ZMP")
    a2.plot(sil.t, sil.zmp_measured * 1e3, lw=0.8, alpha=0.7, label="measured by the controller (FSR)")
    for lim in problem.support:
        a2.axhline(lim * 1e3, color="m", ls=":")
    a2.axvline(sil.seat_off_s, color="k", ls="--", lw=0.8)
    a2.set_ylim(-150, 120)
    a2.set_ylabel("ZMP (mm)")
    a2.set_xlabel("time (s)")
    a2.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    return Path(path)
