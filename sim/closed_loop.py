"""The stand-up in MuJoCo with the compiled controller in the loop at 1 kHz (the loop itself in C by default:
``sim/c/mj_loop.c``, one call per run; ``loop="python"`` is the reference it is tested against).

Each control period: the simulated encoders (joint angles -> counts, +-noise) and the four FSRs of each
foot (the sole plate's measured wrench split onto the sensors at their real positions, each foot
carrying half of the lumped foot's load, turned into raw values by inverting the calibration, +-noise)
go into the C controller (``hoap3.controller``); its commands (counts) become the position servos'
targets after ``delay_cycles`` periods.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hoap3.controller import Controller, default_config, trajectory_blob
from hoap3.fsr import load_calibration, raw_from_loads
from .mjcf import FSR_X, R_HIP, _hip, _model, build_mjcf, default_gains, fsr_loads, seated_posture

__all__ = ["SimResult", "simulate_standup", "default_foot_mass", "measured_rewards", "read_foot_sensors",
           "FAULT_NAMES"]

FALLEN_TIP = np.radians(30.0)     # the run stops when the foot tips this far ...
FALLEN_LIFT = 0.03                # ... or lifts this high [m]: the robot has fallen
FAULT_NAMES = {1: "sensor NaN", 2: "sensor range", 3: "sensor stale", 4: "encoder range", 5: "tracking", 6: "ZMP"}


def default_foot_mass() -> float:
    """Both feet lumped [kg], from hoap3/robot.toml [simulation] (see its source line)."""
    from hoap3 import load_robot
    return float(load_robot().raw["simulation"]["feet_mass_kg"])


@dataclass
class SimResult:
    """Time series of a MuJoCo stand-up (1 kHz) and its pass/fail ``summary``."""
    t: np.ndarray
    theta: np.ndarray          # joint angles (K, N) [rad]
    theta_ref: np.ndarray      # the plan's joint angles at the same times
    u: np.ndarray              # servo torques (K, N) [N m]
    cop: np.ndarray            # the floor's centre of pressure under the sole, about the ankle axis [m]
    zmp_measured: np.ndarray   # what the controller computed from the raw FSR values [m] (NaN: no load)
    fz: np.ndarray             # normal force the sole plate passes to the foot (the sensors' total) [N]
    fsr_loads: np.ndarray      # (K, 2) front / back row loads [N] (lumped foot)
    seat_force: np.ndarray     # normal force of the seat on the hip [N]
    seat_xz: np.ndarray        # (K, 2) the seat's force on the hip, world x and z [N]
    foot: np.ndarray           # (K, 3) foot x, z [m], pitch [rad]
    states: np.ndarray
    faults: np.ndarray
    seat_off_t: float          # last seat contact (inf: never lost; 0: never seated)
    q_start: np.ndarray        # the simulated robot's seated posture (absolute angles)
    t_end: float               # the planned end of the run (plan + settling) [s]
    summary: dict = field(default_factory=dict)
    joint_names: tuple = ()    # the model's joints (the columns of theta)

    @property
    def q(self) -> np.ndarray:
        """Measured absolute angles (K, N)."""
        return np.cumsum(self.theta, axis=1)


def read_foot_sensors(m, d, cal: dict, rng=None, noise: float = 0.0):
    """The FSRs of both feet in the simulation: the sole plate's wrench (MuJoCo force/torque sensor),
    split onto the sensor rows (:func:`sim.mjcf.fsr_loads`), each foot taking half of the lumped foot's
    load and each row's load shared by its two sensors, then raw values by inverting each channel's
    calibration (``cal``: {"right": ..., "left": ...}), plus Gaussian noise [raw units].
    Returns (raw_right (4,), raw_left (4,), normal force [N], (front, back) row loads [N])."""
    sf, st = m.sensor("sole_force").adr[0], m.sensor("sole_torque").adr[0]
    fz, my = -d.sensordata[sf + 2], -d.sensordata[st + 1]      # what the plate passes to the foot
    front, back = fsr_loads(fz, my)
    loads = np.array([front / 4, front / 4, back / 4, back / 4])     # per foot, per channel
    raw = []
    for foot in ("right", "left"):
        r = raw_from_loads(cal[foot], loads)
        raw.append(r + (rng.normal(0, noise, 4) if rng is not None and noise else 0.0))
    return raw[0], raw[1], fz, (front, back)


def _contacts(m, d, mujoco, floor_id, seat_id, hip_id):
    """Seat's normal force on the hip [N], its (x, z) force on the hip [N] and the floor's centre of
    pressure [m, world x]."""
    seat, fz, mx = 0.0, 0.0, 0.0
    sxz = np.zeros(2)
    f6 = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        g = (c.geom1, c.geom2)
        if floor_id in g or (seat_id in g and hip_id in g):
            mujoco.mj_contactForce(m, d, i, f6)
            fw = f6[:3] @ c.frame.reshape(3, 3)
            if floor_id in g:
                fz += abs(fw[2])
                mx += abs(fw[2]) * c.pos[0]
            else:
                seat += f6[0]
                sxz += np.sign(fw[2]) * fw[[0, 2]]       # the force on the hip points up
    return seat, sxz, (mx / fz if fz > 1e-6 else np.nan)


def simulate_standup(t_ref, q_ref, qd_ref, qdd_ref, params, u_max, support, seat_off_s, hold_counts=None,
                     chair_offset=0.0, delay_cycles=1, encoder_noise=1, fsr_noise=1.0, seed=0,
                     kp=None, kd=None, plant_params=None, settle_s=0.5,
                     dt=0.001, contact: str = "sole", foot_mass: float | None = None,
                     start_blend_s: float = 0.3, mjcf_options: dict | None = None, replan=None,
                     model=None, robot=None, loop: str = "c", noise_upfront: bool | None = None) -> SimResult:
    """Seat the simulated robot on its chair, then run the stand-up through the C controller.

    ``model``: the :class:`derive.Model` (or its name; default: the default model) of the plan
    (q: (K, N) absolute angles), of ``params`` and of the MuJoCo robot (:func:`sim.mjcf.build_mjcf`);
    the controller is the one compiled for it, the encoders and commands are its joints' servos
    (robot.toml [servos.*]; ``robot``: a :class:`hoap3.Robot`, default :func:`hoap3.load_robot`).  ``kp``,
    ``kd``: servo gains per joint (default :func:`sim.mjcf.default_gains`).

    ``plant_params`` (default: ``params``) lets the simulated robot differ from the controller's model
    (robustness studies); the chair carries the simulated robot's hip at the plan's first posture, and
    ``chair_offset`` [m] raises (+) or lowers it: the robot then sits in the posture that seat gives it
    (:func:`sim.mjcf.seated_posture`) and the controller blends from there into the plan.
    ``hold_counts``: the 23 joint counts of the joints the plan does not drive (default: the recorded
    HOAP-3 sequence's first line).  ``summary["stood_up"]``: seat contact lost, final posture within 2 deg,
    no foot lift (>= 2 mm) or tip (>= 1 deg), no controller fault; the ZMP measured by the foot sensors,
    the floor's centre of pressure and the torque peaks are reported beside it.

    ``replan``: a callable ``f(q_seated) -> (t, q, qd, qdd)`` called once the robot sits, with the
    seated posture its encoders measure (absolute angles); the controller then plays what it returns
    (e.g. the OCP re-solved from that posture, ~0.1 s) instead of the given plan.

    Refused with ``ValueError`` before anything is simulated: a plan that is not finite or whose time
    does not increase, parameters (model or plant) that are not finite or not positive.  MuJoCo's
    warnings go to ``summary["mujoco_warnings"]``, not to a ``MUJOCO_LOG.TXT`` in the working folder.

    ``loop``: ``"c"`` (default: the 1 kHz loop in C, :mod:`sim.c`, one call per run, ~0.25 s of CPU for
    a 3.5 s stand-up) or ``"python"`` (the reference, ~10x slower).  The C loop takes the noise of every
    period drawn up front from ``seed`` (numpy); ``noise_upfront=True`` gives the Python loop the same
    draws (both then give the same run, to the last bit: ``tests/test_sim_c.py``), else it draws per
    period as it always did (the same verdicts within the noise).  For another process (a pool), pass
    numbers, arrays and the model's name: all picklable (``replan`` is a callable)."""
    import mujoco
    from hoap3.sil import check_loop_settings
    model = _model(model)
    _check_inputs(t_ref, q_ref, qd_ref, qdd_ref, params, plant_params, model)
    check_loop_settings(model, u_max, support, kp, kd, delay_cycles, encoder_noise, fsr_noise, seed, dt, settle_s,
                        float(np.asarray(t_ref, dtype=float)[-1]), hold_counts)
    warnings = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(warnings.append)        # MuJoCo's default writes MUJOCO_LOG.TXT into the cwd
    try:
        res = _simulate(mujoco, t_ref, q_ref, qd_ref, qdd_ref, params, u_max, support, seat_off_s, hold_counts,
                        chair_offset, delay_cycles, encoder_noise, fsr_noise, seed, kp, kd, plant_params, settle_s,
                        dt, contact, foot_mass, start_blend_s, mjcf_options, replan, model, robot, loop,
                        noise_upfront)
    finally:
        mujoco.set_mju_user_warning(previous)
    res.summary["mujoco_warnings"] = warnings
    return res


def _check_inputs(t_ref, q_ref, qd_ref, qdd_ref, params, plant_params, model) -> None:
    t = np.asarray(t_ref, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"the plan's time must be a vector of >= 2 samples, got shape {t.shape}")
    for name, a in (("q", q_ref), ("qd", qd_ref), ("qdd", qdd_ref)):
        a = np.asarray(a, dtype=float)
        if a.shape != (t.size, model.n):
            raise ValueError(f"the plan's {name} must be ({t.size}, {model.n}) like its time (model {model.name}: "
                             f"{', '.join(model.joint_names)}), got {a.shape}")
        if not np.all(np.isfinite(a)):
            k = int(np.flatnonzero(~np.isfinite(a).all(axis=1))[0])
            raise ValueError(f"the plan's {name} is not finite at sample {k} (t = {t[k]:.3f} s): {a[k]}")
    if not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
        k = int(np.flatnonzero(~(np.isfinite(t[1:]) & (np.diff(t) > 0)))[0])
        raise ValueError(f"the plan's time must be finite and increase: t[{k + 1}] = {t[k + 1]} s after "
                         f"t[{k}] = {t[k]} s")
    for name, p in (("params", params), ("plant_params", plant_params)):
        if p is None:
            continue
        p = np.asarray(p, dtype=float).ravel()
        if p.size != model.n_params:
            raise ValueError(f"{name}: {p.size} values, model {model.name} takes {model.n_params} "
                             f"({', '.join(model.param_names)})")
        positive = np.r_[model.masses(p), model.lengths(p)]
        if not np.all(np.isfinite(p)) or not np.all(positive > 0):
            raise ValueError(f"{name} = {p.tolist()}: the masses and lengths must be finite and > 0 (every value finite)")


def _simulate(mujoco, t_ref, q_ref, qd_ref, qdd_ref, params, u_max, support, seat_off_s, hold_counts, chair_offset,
              delay_cycles, encoder_noise, fsr_noise, seed, kp, kd, plant_params, settle_s, dt, contact, foot_mass,
              start_blend_s, mjcf_options, replan, model, robot, loop="c", noise_upfront=None) -> SimResult:
    if loop not in ("c", "python"):
        raise ValueError(f"loop must be 'c' or 'python', not {loop!r}")
    if loop == "c" and noise_upfront is False:
        raise ValueError("noise_upfront=False: the C loop takes the noise of every period drawn up front")
    upfront = loop == "c" or bool(noise_upfront)
    if delay_cycles < 1:
        raise ValueError(f"delay_cycles must be >= 1 (the command reaches the servos the next period), got {delay_cycles}")
    from hoap3 import load_robot
    rng = np.random.default_rng(seed)
    nq = model.n
    links = slice(3, 3 + nq)             # qpos / qvel of the link hinges (after foot x, z, pitch)
    plant = np.asarray(plant_params if plant_params is not None else params, dtype=float)
    foot_mass = default_foot_mass() if foot_mass is None else foot_mass
    q0 = seated_posture(plant, q_ref[0], chair_offset, model)
    chair_top = _hip(plant, q_ref[0], model)[1] - R_HIP + chair_offset
    kp0, kd0 = default_gains(model)
    sm = build_mjcf(plant, q0, support, u_max=u_max, kp=kp0 if kp is None else kp, kd=kd0 if kd is None else kd,
                    chair_top=chair_top, contact=contact, foot_mass=foot_mass, model=model, **(mjcf_options or {}))
    m = mujoco.MjModel.from_xml_string(sm.xml)
    d = mujoco.MjData(m)
    robot = robot or load_robot()
    servos = robot.servo_map(model)
    # the left leg's servo counts the other way round for a mirrored joint: its noise too
    left_sign = np.sign(servos.counts_per_deg[1] * servos.counts_per_deg[0])
    theta0 = model.relative_angles(q0)
    d.qpos[links] = theta0
    d.ctrl[:] = theta0
    mujoco.mj_forward(m, d)
    ids = {n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("floor", "seat", "hip_mass")}
    substeps = int(round(dt / m.opt.timestep))
    # settle on the chair with the servos holding the seated posture
    mujoco.mj_step(m, d, nstep=int(0.2 / m.opt.timestep))
    if hold_counts is None:
        from hoap3.export import template_sequence
        hold_counts = template_sequence().joints[0]
    enc = np.asarray(hold_counts, dtype=np.int64).copy()

    def encoders(noise=None):
        cnt = servos.q_to_counts(np.cumsum(d.qpos[links]))[0]
        if noise is None:
            noise = rng.integers(-encoder_noise, encoder_noise + 1, nq)
        for leg, sign in ((0, np.ones(nq)), (1, left_sign)):
            for j in range(nq):
                if servos.columns[leg, j] >= 0:
                    enc[servos.columns[leg, j]] = cnt[leg, j] + int(sign[j]) * noise[j]
        return enc

    if replan is not None:
        t_ref, q_ref, qd_ref, qdd_ref = replan(servos.counts_to_q(encoders()))
    cfg = default_config(model, params, robot, period_s=dt, seat_off_s=seat_off_s, start_blend_s=start_blend_s)
    ctl = Controller(trajectory_blob(t_ref, q_ref, qd_ref, qdd_ref, dt, model), cfg, encoders().copy())
    n = int(round((t_ref[-1] + settle_s) / dt)) + 1
    noise = None
    if upfront:     # the noise of every period, drawn before the loop (what the C loop takes)
        noise = (rng.integers(-encoder_noise, encoder_noise + 1, (n, nq)),
                 rng.normal(0.0, fsr_noise, (n, 8)) if fsr_noise else None)
    if loop == "c":
        rec = _loop_c(m, d, model, servos, ctl, enc, theta0, n, substeps, delay_cycles, noise, ids)
    else:
        rec = _loop_python(m, d, mujoco, model, servos, ctl, encoders, theta0, n, substeps, delay_cycles,
                           rng, fsr_noise, noise, ids, links)
    n = len(rec["th"])
    t = np.arange(n) * dt
    th_ref = model.relative_angles(np.column_stack([np.interp(t, t_ref, q_ref[:, j]) for j in range(nq)]))
    seat = np.array(rec["seat"])
    on = np.flatnonzero(seat > 0.5)
    seat_off_t = (0.0 if not on.size else float(t[on[-1] + 1]) if on[-1] + 1 < t.size else np.inf)
    res = SimResult(t, rec["th"], th_ref, rec["u"], rec["cop"], rec["zm"], rec["fz"], rec["ld"], seat, rec["sxz"],
                    rec["foot"], rec["st"], rec["fa"], seat_off_t, q0, float(round((t_ref[-1] + settle_s) / dt) * dt),
                    joint_names=tuple(model.joint_names))
    res.summary = _summary(res, u_max, support, q_ref[-1])
    return res


def _loop_python(m, d, mujoco, model, servos, ctl, encoders, theta0, n, substeps, delay_cycles, rng, fsr_noise,
                 noise, ids, links) -> dict:
    """The 1 kHz loop in Python (``loop="python"``, the reference of the C loop).  ``noise``: None (each
    period draws its own from ``rng``, as this loop always did) or the (encoder, FSR) noise of every
    period drawn up front (the C loop's)."""
    cal = {"right": load_calibration("right"), "left": load_calibration("left")}
    queue = [theta0.copy()] * delay_cycles
    rec = {k: [] for k in ("th", "u", "cop", "zm", "fz", "ld", "seat", "sxz", "foot", "st", "fa")}
    last_raw = None
    for k in range(n):
        e = encoders(None if noise is None else noise[0][k])
        fz = front = back = np.nan
        try:
            if noise is None:
                raw_r, raw_l, fz, (front, back) = read_foot_sensors(m, d, cal, rng, fsr_noise)
            else:
                raw_r, raw_l, fz, (front, back) = read_foot_sensors(m, d, cal)
                if noise[1] is not None:
                    raw_r, raw_l = raw_r + noise[1][k, :4], raw_l + noise[1][k, 4:]
            last_raw = (raw_r, raw_l)
        except ValueError:           # a load beyond the sensors' calibrated range: they saturate
            raw_r, raw_l = last_raw if last_raw is not None else (np.full(4, 400.0), np.full(4, 400.0))
        step = ctl.step(e, raw_r, raw_l)
        queue.append(model.relative_angles(servos.counts_to_q(step.cmd)))
        d.ctrl[:] = queue.pop(0)
        seat, sxz, cop = _contacts(m, d, mujoco, ids["floor"], ids["seat"], ids["hip_mass"])
        rec["th"].append(d.qpos[links].copy()); rec["u"].append(d.actuator_force.copy())
        rec["cop"].append(cop - d.qpos[0]); rec["zm"].append(step.diag.zmp_measured); rec["fz"].append(fz)
        rec["ld"].append((front, back)); rec["seat"].append(seat)
        rec["sxz"].append(sxz)
        rec["foot"].append(d.qpos[0:3].copy()); rec["st"].append(step.state); rec["fa"].append(step.diag.fault)
        for _ in range(substeps):
            mujoco.mj_step(m, d)
        if abs(d.qpos[2]) > FALLEN_TIP or d.qpos[1] > FALLEN_LIFT:      # fallen: nothing more to learn
            break
    return {k: np.array(v) for k, v in rec.items()}


def _loop_c(m, d, model, servos, ctl, enc, theta0, n, substeps, delay_cycles, noise, ids) -> dict:
    """The same loop in C (sim/c/mj_loop.c): one call; the log preallocated here."""
    import ctypes
    from .c import calibration_struct, mujoco_loop, servos_struct
    lp = mujoco_loop(model)
    nq = model.n
    s = lp.Setup(n_periods=n, substeps=substeps, delay_cycles=delay_cycles,
                 adr_force=int(m.sensor("sole_force").adr[0]), adr_torque=int(m.sensor("sole_torque").adr[0]),
                 geom_floor=ids["floor"], geom_seat=ids["seat"], geom_hip=ids["hip_mass"], link_qpos=3,
                 fsr_noise_on=int(noise[1] is not None), fallen_tip=FALLEN_TIP, fallen_lift=FALLEN_LIFT,
                 fsr_x=(ctypes.c_double * 2)(*FSR_X), servos=servos_struct(lp.Servos, servos))
    s.cal[0], s.cal[1] = calibration_struct("right"), calibration_struct("left")
    rec = {"th": np.empty((n, nq)), "u": np.empty((n, nq)), "cop": np.empty(n), "zm": np.empty(n), "fz": np.empty(n),
           "ld": np.empty((n, 2)), "seat": np.empty(n), "sxz": np.empty((n, 2)), "foot": np.empty((n, 3)),
           "st": np.empty(n, dtype=np.int32), "fa": np.empty(n, dtype=np.int32)}
    log = lp.Log(*(rec[k].ctypes.data for k in ("th", "u", "cop", "zm", "fz", "ld", "seat", "sxz", "foot", "st", "fa")))
    enc32 = np.ascontiguousarray(enc, dtype=np.int32)
    fifo = np.tile(np.asarray(theta0, dtype=float), (delay_cycles, 1))
    enc_noise = np.ascontiguousarray(noise[0], dtype=np.int32)
    fsr_noise = None if noise[1] is None else np.ascontiguousarray(noise[1], dtype=float)
    done = lp.lib.sl_mj_run(ctypes.byref(s), m._address, d._address, lp.mj_step, lp.mj_contact_force,
                            ctypes.addressof(ctl._ctl), enc32.ctypes.data, fifo.ctypes.data, enc_noise.ctypes.data,
                            None if fsr_noise is None else fsr_noise.ctypes.data, ctypes.byref(log))
    if done < 0:
        raise RuntimeError(f"the C loop refused its set-up (code {done}): the MuJoCo model does not match model "
                           f"{model.name} ({nq} joints)")
    enc[:] = enc32
    rec["st"], rec["fa"] = rec["st"].astype(np.int64), rec["fa"].astype(np.int64)
    return {k: v[:done] for k, v in rec.items()}


def _summary(r: SimResult, u_max, support, q_end) -> dict:
    th_end = np.r_[q_end[0], np.diff(q_end)]        # relative angles of the plan's last posture
    final_err = float(np.degrees(np.abs(r.theta[-1] - th_end)).max())
    after = r.t > r.seat_off_t + 0.05
    z, zm = r.cop[after], r.zmp_measured[after]
    lift = float(np.max(np.abs(r.foot[:, 1])))
    tip = float(np.degrees(np.max(np.abs(r.foot[:, 2]))))
    faults = sorted({int(f) for f in r.faults if f})
    # a centre of pressure within 2 % of the sole's length of its edge: the foot pivots on that edge
    span = support[1] - support[0]
    edge = (z <= support[0] + 0.02 * span) | (z >= support[1] - 0.02 * span) | ~np.isfinite(z)
    seated = bool(r.seat_force[0] > 0.5)
    peaks = np.abs(r.u).max(axis=0)
    fallen = r.t[-1] < r.t_end - 1e-9
    ok = (not fallen and seated and np.isfinite(r.seat_off_t) and final_err <= 2.0 and lift < 0.002 and tip < 1.0 and not faults)
    why = [f"fell at {r.t[-1]:.2f} s"] if fallen else []
    if not seated:
        why.append("not seated at the start")
    if not np.isfinite(r.seat_off_t):
        why.append("never left the seat")
    if final_err > 2.0:
        why.append(f"final posture {final_err:.1f} deg off")
    if lift >= 0.002:
        why.append(f"foot lifted {lift * 1e3:.1f} mm")
    if tip >= 1.0:
        why.append(f"foot tipped {tip:.1f} deg")
    if faults:
        why.append("controller fault: " + ", ".join(FAULT_NAMES.get(f, str(f)) for f in faults))
    rng = (lambda x: [float(np.nanmin(x) * 1e3), float(np.nanmax(x) * 1e3)] if np.isfinite(x).any() else None)
    fault_at = float(r.t[np.argmax(r.faults != 0)]) if faults else None
    return {"stood_up": bool(ok), "why_not": "; ".join(why), "fell": bool(fallen), "fault_at_s": fault_at,
            "seated_at_start": seated, "seat_off_s": r.seat_off_t,
            "final_error_deg": final_err, "foot_lift_mm": lift * 1e3, "foot_tip_deg": tip, "faults": faults,
            "zmp_measured_after_seat_off_mm": rng(zm) if zm.size else None,
            "zmp_measured_inside_sole": bool(zm.size and np.all((zm >= support[0]) & (zm <= support[1]))),
            "cop_after_seat_off_mm": rng(z) if z.size else None,
            "cop_at_sole_edge_fraction": float(edge.mean()) if z.size else 1.0,
            "torque_peak_Nm": peaks.tolist(), "torque_limit_Nm": np.asarray(u_max, float).tolist(),
            "torques_within_limits": bool(np.all(peaks <= np.asarray(u_max) + 1e-9)),
            "tracking_rms_deg": float(np.degrees(np.sqrt(np.mean((r.theta - r.theta_ref) ** 2))))}


def measured_rewards(sim: SimResult, problem, duration: float) -> dict:
    """The reward profile (eq. 17) of the simulated motion over the plan's duration, two ways:

    ``sensors``: what the robot itself measures: the ZMP from the foot FSRs and the servo torques;
    ``model``: the pendulum's reward of the measured joint angles (Savitzky-Golay derivatives), with the
    simulated seat force carried by the joint torques, as the plan's reward is computed.  Both with
    their KL to the problem's target (``kl_sensors``, ``kl_model``); the sensors' ZMP is undefined
    (NaN, KL inf) where the feet carry less than the sensors' threshold.  A run that ended early (the
    robot fell) has a partial profile and NaN KLs (``complete`` False)."""
    from hoap3.signals import smooth_derivatives
    from ocp.evaluate import evaluate_trajectory
    from ocp.kl import kl_divergence
    from ocp.reward import total_reward
    k = sim.t <= duration + 1e-9
    t = sim.t[k]
    s = t / duration
    zm = sim.zmp_measured[k]
    with np.errstate(invalid="ignore"):
        r_sens = total_reward(s, zm, sim.u[k], problem.support, problem.u_max, problem.weights)
    p = problem.target_at(s)
    kl_s = kl_divergence(p, r_sens, s) if np.all(np.isfinite(r_sens)) else float("inf")
    q, qd, qdd = smooth_derivatives(t, sim.q[k], 0.05, 3)
    ev = evaluate_trajectory(problem, t, q, qd, qdd, seat=sim.seat_xz[k])
    complete = bool(sim.t[-1] >= duration - 1e-9)
    if not complete:
        kl_s = kl_m = float("nan")
    else:
        kl_m = float(ev.kl)
    return {"s": s, "sensors": r_sens, "model": ev.reward, "kl_sensors": float(kl_s), "kl_model": kl_m,
            "complete": complete}
