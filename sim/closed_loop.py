"""The stand-up in MuJoCo with the compiled controller in the loop at 1 kHz.

Each control period: the simulated encoders (joint angles -> counts, +-noise) and the four pads'
contact forces (-> raw FSR values by inverting the calibration, each foot taking half of the lumped
foot's load) go into the C controller (``hoap3.controller``); its commands (counts) become the
position servos' targets after ``delay_cycles`` periods.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hoap3.controller import Controller, default_config, trajectory_blob
from hoap3.files import SAGITTAL, counts_to_q, q_to_counts
from hoap3.fsr import load_calibration, raw_from_loads
from .mjcf import FSR_X, build_mjcf

__all__ = ["SimResult", "simulate_standup"]


@dataclass
class SimResult:
    """Time series of a MuJoCo stand-up (1 kHz) and its pass/fail ``summary``."""
    t: np.ndarray
    theta: np.ndarray          # joint angles (K, 3) [rad]
    theta_ref: np.ndarray
    u: np.ndarray              # servo torques (K, 3)
    zmp: np.ndarray            # from the pads, about the ankle axis [m] (NaN without load)
    zmp_measured: np.ndarray   # what the controller computed from the raw FSR values
    fz: np.ndarray             # total pad force [N]
    seat_force: np.ndarray     # [N]
    foot: np.ndarray           # (K, 3) foot x, z [m], pitch [rad]
    states: np.ndarray
    faults: np.ndarray
    seat_off_t: float
    summary: dict = field(default_factory=dict)


def _contact_forces(m, d, mujoco, pad_ids, seat_id, hip_id):
    pads = np.zeros(4)
    seat = 0.0
    f6 = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        mujoco.mj_contactForce(m, d, i, f6)
        g = {c.geom1, c.geom2}
        for k, pid in enumerate(pad_ids):
            if pid in g:
                pads[k] += f6[0]
        if seat_id in g and hip_id in g:
            seat += f6[0]
    return pads, seat


def simulate_standup(t_ref, q_ref, qd_ref, qdd_ref, params, u_max, support, seat_off_s, hold_counts,
                     chair_offset=0.0, delay_cycles=1, encoder_noise=1, fsr_noise=1.0, seed=0,
                     kp=(2000.0, 2000.0, 1200.0), kd=(25.0, 25.0, 15.0), plant_params=None, settle_s=0.5,
                     dt=0.001, contact: str = "fsr", foot_mass: float = 0.3) -> SimResult:
    """Run the stand-up; ``plant_params`` (default: ``params``) lets the simulated robot differ from the
    controller's model (robustness studies).  ``summary["stood_up"]``: seat contact lost, final posture
    within 2 deg, no foot lift (< 2 mm) or tip (< 1 deg), no controller fault; the ZMP from the pads and
    the torque peaks are reported beside it."""
    import mujoco
    rng = np.random.default_rng(seed)
    plant = np.asarray(plant_params if plant_params is not None else params, dtype=float)
    sm = build_mjcf(plant, q_ref[0], support, u_max=u_max, kp=kp, kd=kd, chair_offset=chair_offset,
                    contact=contact, foot_mass=foot_mass)
    cx = FSR_X if contact == "fsr" else (support[1], support[0])
    m = mujoco.MjModel.from_xml_string(sm.xml)
    d = mujoco.MjData(m)
    theta0 = np.r_[q_ref[0][0], np.diff(q_ref[0])]
    d.qpos[3:6] = theta0
    d.ctrl[:] = theta0
    mujoco.mj_forward(m, d)
    pad_ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"fsr{k}") for k in range(4)]
    seat_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "seat")
    hip_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "hip_mass")
    substeps = int(round(dt / m.opt.timestep))
    # settle on the chair with the servos holding the seated posture
    for _ in range(int(0.2 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    cfg = default_config(params, period_s=dt, seat_off_s=seat_off_s)
    ctl = Controller(trajectory_blob(t_ref, q_ref, qd_ref, qdd_ref, dt), cfg, hold_counts)
    cal = {"right": load_calibration("right"), "left": load_calibration("left")}
    n = int(round((t_ref[-1] + settle_s) / dt)) + 1
    queue = [theta0.copy()] * delay_cycles
    enc = np.asarray(hold_counts, dtype=np.int64).copy()
    rec = {k: [] for k in ("th", "u", "zmp", "zm", "fz", "seat", "foot", "st", "fa")}
    last_raw = None
    for k in range(n):
        th = d.qpos[3:6].copy()
        q = np.cumsum(th)
        cnt = q_to_counts(q)[0] + rng.integers(-encoder_noise, encoder_noise + 1, 3)
        for side, sign in (("r_", 1), ("l_", -1)):
            enc[SAGITTAL[side + "hip_pitch"]], enc[SAGITTAL[side + "knee"]], enc[SAGITTAL[side + "ankle_pitch"]] = \
                sign * cnt
        pads, seat = _contact_forces(m, d, mujoco, pad_ids, seat_id, hip_id)
        front, back = pads[0] + pads[1], pads[2] + pads[3]
        loads = np.array([front / 4, front / 4, back / 4, back / 4])     # per foot, per channel
        try:
            raw_r = raw_from_loads(cal["right"], loads) + rng.normal(0, fsr_noise, 4)
            raw_l = raw_from_loads(cal["left"], loads) + rng.normal(0, fsr_noise, 4)
            last_raw = (raw_r, raw_l)
        except ValueError:
            raw_r, raw_l = last_raw if last_raw is not None else (np.full(4, 400.0), np.full(4, 400.0))
        step = ctl.step(enc, raw_r, raw_l)
        c = step.cmd
        qc = counts_to_q(c[SAGITTAL["r_hip_pitch"]], c[SAGITTAL["r_knee"]], c[SAGITTAL["r_ankle_pitch"]])
        queue.append(np.r_[qc[0], np.diff(qc)])
        d.ctrl[:] = queue.pop(0)
        total = pads.sum()
        zmp = (cx[0] * front + cx[1] * back) / total if total > 1e-6 else np.nan
        rec["th"].append(th); rec["u"].append(d.actuator_force.copy()); rec["zmp"].append(zmp)
        rec["zm"].append(step.diag.zmp_measured); rec["fz"].append(total); rec["seat"].append(seat)
        rec["foot"].append(d.qpos[0:3].copy()); rec["st"].append(step.state); rec["fa"].append(step.diag.fault)
        for _ in range(substeps):
            mujoco.mj_step(m, d)
    t = np.arange(n) * dt
    th_ref = np.column_stack([np.interp(t, t_ref, q_ref[:, j]) for j in range(3)])
    th_ref = np.column_stack([th_ref[:, 0], np.diff(th_ref, axis=1)])
    seat = np.array(rec["seat"])
    off = np.flatnonzero(seat > 0.5)
    seat_off_t = float(t[off[-1] + 1]) if off.size and off[-1] + 1 < t.size else (0.0 if not off.size else np.inf)
    res = SimResult(t, np.array(rec["th"]), th_ref, np.array(rec["u"]), np.array(rec["zmp"]), np.array(rec["zm"]),
                    np.array(rec["fz"]), seat, np.array(rec["foot"]), np.array(rec["st"]), np.array(rec["fa"]),
                    seat_off_t)
    res.summary = _summary(res, u_max, support, q_ref[-1])
    return res


def _summary(r: SimResult, u_max, support, q_end) -> dict:
    th_end = np.r_[q_end[0], np.diff(q_end)]
    final_err = float(np.degrees(np.abs(r.theta[-1] - th_end)).max())
    after = r.t > r.seat_off_t + 0.05
    z = r.zmp[after]
    lift = float(np.max(np.abs(r.foot[:, 1])))
    tip = float(np.degrees(np.max(np.abs(r.foot[:, 2]))))
    faults = sorted({int(f) for f in r.faults if f})
    # the pads sit at the sole's edges: a centre of pressure there means the foot pivots on that edge
    span = support[1] - support[0]
    edge = (z <= support[0] + 0.02 * span) | (z >= support[1] - 0.02 * span) | ~np.isfinite(z)
    seated = bool(r.seat_force[0] > 0.5)
    ok = (np.isfinite(r.seat_off_t) and final_err <= 2.0 and lift < 0.002 and tip < 1.0 and not faults)
    return {"stood_up": bool(ok), "seated_at_start": seated, "seat_off_s": r.seat_off_t, "final_error_deg": final_err,
            "foot_lift_mm": lift * 1e3, "foot_tip_deg": tip, "faults": faults,
            "zmp_after_seat_off_mm": [float(np.nanmin(z) * 1e3), float(np.nanmax(z) * 1e3)] if z.size else None,
            "zmp_at_sole_edge_fraction": float(edge.mean()) if z.size else 1.0,
            "torque_peak_Nm": np.abs(r.u).max(axis=0).tolist(),
            "torques_within_limits": bool(np.all(np.abs(r.u).max(axis=0) <= np.asarray(u_max) + 1e-9)),
            "tracking_rms_deg": float(np.degrees(np.sqrt(np.mean((r.theta - r.theta_ref) ** 2))))}
