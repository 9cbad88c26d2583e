"""Software in the loop: the compiled controller drives a simulated HOAP-3 pendulum.

Plant: the pendulum's forward dynamics (generated fatip3) at 1 kHz, semi-implicit Euler; each joint's
position servo is a PD loop on the commanded angle (HOAP-3's joint micro-controllers run a local
position loop; gains below), saturated at the joint torque limits; commands arrive one cycle late.
Sensors: encoders quantised to counts plus +-1 count of noise; foot sensors synthesised from the
plant's ZMP and vertical force (both feet equal) by inverting the FSR calibration, plus noise.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from derive import ModelSpec, cached_functions
from .controller import Controller, default_config, trajectory_blob
from .files import SAGITTAL, counts_to_q
from .fsr import load_calibration, raw_from_zmp
from .atomic import save_figure

__all__ = ["SILResult", "run_sil", "plot_sil"]

def _fns():
    return cached_functions(ModelSpec(name="fatip3", n_links=3))


@dataclass
class SILResult:
    t: np.ndarray
    q: np.ndarray           # plant absolute angles (K, 3)
    q_ref: np.ndarray
    u: np.ndarray           # servo torques (K, 3)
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


def run_sil(t_ref, q_ref, qd_ref, qdd_ref, params, u_max, support, seat_off_s: float, hold_counts,
            kp=(500.0, 500.0, 300.0), kd=(8.0, 8.0, 5.0), delay_cycles: int = 1, encoder_noise: int = 1,
            fsr_noise: float = 1.0, seed: int = 0, dt: float = 0.001, settle_s: float = 0.3,
            substeps: int = 10) -> SILResult:
    """Run the closed loop; the servo PD and the plant advance in ``substeps`` per control period (the
    joint micro-controllers run faster than the 1 ms command loop)."""
    f = _fns()
    rng = np.random.default_rng(seed)
    cfg = default_config(params, period_s=dt, seat_off_s=seat_off_s)
    ctl = Controller(trajectory_blob(t_ref, q_ref, qd_ref, qdd_ref, dt), cfg, hold_counts)
    cal_r, cal_l = load_calibration("right"), load_calibration("left")
    n = int(round((t_ref[-1] + settle_s) / dt)) + 1
    q = np.array(q_ref[0], dtype=float)
    qd = np.zeros(3)
    kp, kd = np.asarray(kp), np.asarray(kd)
    cmd_queue = [np.asarray(hold_counts, dtype=np.int64)] * delay_cycles
    out = {k: [] for k in ("q", "u", "zmp", "zm", "st", "fa")}
    enc = np.asarray(hold_counts, dtype=np.int64).copy()
    last_raw = (np.full(4, 400.0), np.full(4, 400.0))
    for k in range(n):
        # servo torques from the command that arrived (delayed)
        c = cmd_queue.pop(0)
        q_cmd = counts_to_q(c[SAGITTAL["r_hip_pitch"]], c[SAGITTAL["r_knee"]], c[SAGITTAL["r_ankle_pitch"]])
        th_cmd = np.r_[q_cmd[0], np.diff(q_cmd)]
        h = dt / substeps
        for _ in range(substeps):
            th, thd = np.r_[q[0], np.diff(q)], np.r_[qd[0], np.diff(qd)]
            u = np.clip(kp * (th_cmd - th) - kd * thd, -u_max, u_max)
            tau = np.array([u[0] - u[1], u[1] - u[2], u[2]])
            qdd = np.asarray(f["fd"](q, qd, tau, params)).ravel()
            qd = qd + qdd * h
            q = q + qd * h
        xz, force = (np.asarray(v).ravel() for v in f["zmp"](q, qd, qdd, params))
        # sensors
        from .files import q_to_counts
        cnt = q_to_counts(q)[0] + rng.integers(-encoder_noise, encoder_noise + 1, 3)
        enc[SAGITTAL["r_hip_pitch"]], enc[SAGITTAL["r_knee"]], enc[SAGITTAL["r_ankle_pitch"]] = cnt
        enc[SAGITTAL["l_hip_pitch"]], enc[SAGITTAL["l_knee"]], enc[SAGITTAL["l_ankle_pitch"]] = -cnt
        # a foot's centre of pressure cannot leave the foot: the sensors see at most the sole's edge
        # (plus 2 cm of calibration slack, as the recording shows while seated)
        y_cop = float(np.clip(xz[0], support[0] - 0.02, support[1] + 0.02))
        try:
            raw_r = raw_from_zmp(cal_r, force[1] / 2, 0.0, y_cop) + rng.normal(0, fsr_noise, 4)
            raw_l = raw_from_zmp(cal_l, force[1] / 2, 0.0, y_cop) + rng.normal(0, fsr_noise, 4)
            last_raw = (raw_r, raw_l)
        except ValueError:
            raw_r, raw_l = last_raw
        step = ctl.step(enc, raw_r, raw_l)
        cmd_queue.append(step.cmd.astype(np.int64))
        out["q"].append(q.copy()); out["u"].append(u); out["zmp"].append(xz[0])
        out["zm"].append(step.diag.zmp_measured); out["st"].append(step.state); out["fa"].append(step.diag.fault)
    t = np.arange(n) * dt
    Q = np.array(out["q"])
    qr = np.column_stack([np.interp(t, t_ref, q_ref[:, j]) for j in range(3)])
    th_err = np.degrees(np.abs(np.column_stack([Q[:, 0], np.diff(Q, axis=1)]) -
                               np.column_stack([qr[:, 0], np.diff(qr, axis=1)])))
    zmp = np.array(out["zmp"])
    after = t >= seat_off_s
    return SILResult(t, Q, qr, np.array(out["u"]), zmp, np.array(out["zm"]), np.array(out["st"]),
                     np.array(out["fa"]), float(th_err[-1].max()), float(np.sqrt(np.mean(th_err ** 2))),
                     float(th_err.max()), np.abs(np.array(out["u"])).max(axis=0),
                     (float(zmp[after].min()), float(zmp[after].max())) if after.any() else (np.nan, np.nan),
                     seat_off_s)


def plot_sil(path, sil: SILResult, problem):
    """The closed loop: planned vs simulated joint angles, and the plant's and the measured ZMP."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pathlib import Path
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    th = np.column_stack([sil.q[:, 0], np.diff(sil.q, axis=1)])
    thr = np.column_stack([sil.q_ref[:, 0], np.diff(sil.q_ref, axis=1)])
    for j, (name, c) in enumerate(zip(("ankle", "knee", "hip"), ("tab:blue", "tab:orange", "tab:green"))):
        a1.plot(sil.t, np.degrees(thr[:, j]), ":", color=c, lw=1.5)
        a1.plot(sil.t, np.degrees(th[:, j]), "-", color=c, lw=1.2, label=f"{name} (dotted: plan)")
    a1.set_ylabel("joint angle (deg)")
    a1.legend(fontsize=8)
    a1.set_title("Software in the loop: C controller + simulated pendulum with position servos")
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
