"""The closed loops in C (sim/c/, issue 15): the MuJoCo stand-up (``simulate_standup(loop="c")``) and the
software in the loop (``run_sil(loop="c")``) against their Python loops, kept as the reference.

Both loops take the same noise (drawn up front from the seed: ``noise_upfront=True`` for the Python
loop), so the C loop must give the same run: every joint angle, torque, foot pose, seat force, sensor
load, measured ZMP, state and fault equal to the last bit; the floor's centre of pressure and the
seat's force components within 1e-12 (numpy's ``f6[:3] @ frame`` may go through BLAS, which may fuse
multiply-adds; seen equal on this machine).  Short plans (0.3-0.8 s) keep the Python references under a few seconds."""
import ctypes

import numpy as np
import pytest

from conftest import need_module

mujoco = need_module("mujoco", "the optional extra [sim], installed with [test]")

from derive import Model  # noqa: E402
from hoap3 import load_robot  # noqa: E402
from hoap3.export import template_sequence  # noqa: E402
from hoap3.fsr import load_calibration, raw_from_loads  # noqa: E402
from sim import closed_loop  # noqa: E402
from sim.closed_loop import simulate_standup  # noqa: E402
from sim.plans import posture_plan  # noqa: E402

EXACT = ("theta", "u", "foot", "seat_force", "fz", "fsr_loads", "zmp_measured", "states", "faults", "t")
CLOSE = ("cop", "seat_xz")


def _setup(name, tmp_path, duration=0.8):
    model = Model.load(name)
    if name == "chain4":
        from conftest import hoap3_with_lumbar
        robot = load_robot(hoap3_with_lumbar(tmp_path))
    else:
        robot = load_robot()
    plan = posture_plan(model, duration=duration, t_lean=duration / 2, robot=robot)
    return model, robot, plan, (robot.model_params(model), robot.torque_limits(model, "peak"), robot.support, 0.5)


def _same_run(a, b):
    for f in EXACT:
        x, y = getattr(a, f), getattr(b, f)
        assert x.shape == y.shape and np.array_equal(x, y, equal_nan=True), f
    for f in CLOSE:
        x, y = getattr(a, f), getattr(b, f)
        assert x.shape == y.shape and np.array_equal(np.isnan(x), np.isnan(y)), f
        assert np.nanmax(np.abs(x - y), initial=0.0) <= 1e-12, f
    keys = set(a.summary) - {"mujoco_warnings"}
    for k in keys:
        if k != "cop_after_seat_off_mm":
            assert a.summary[k] == b.summary[k], k


@pytest.mark.parametrize("name", ["fatip3", "hoap3seg", "chain4"])
def test_c_loop_gives_the_python_loops_run(name, tmp_path):
    """Any model (3 links, COM offsets and inertias, 4 links on the lumbar test robot), with the
    default noise (and, for the pendulum, with none): the C loop's run is the Python loop's."""
    model, robot, plan, args = _setup(name, tmp_path, duration=0.5)
    runs = []
    for noise in ({}, {"encoder_noise": 0, "fsr_noise": 0.0})[:2 if name == "fatip3" else 1]:
        kw = dict(model=model, robot=robot, settle_s=0.05, seed=7, **noise)
        c = simulate_standup(*plan, *args, **kw)
        py = simulate_standup(*plan, *args, loop="python", noise_upfront=True, **kw)
        assert c.t.size == int(round((plan[0][-1] + 0.05) / 0.001)) + 1      # the whole run, no early stop
        assert np.ptp(c.theta, axis=0).max() > 0.05                          # the robot moved (not a held pose)
        _same_run(c, py)
        runs.append(c)
    if len(runs) == 2:      # the noise is there (the noisy run is not the quiet one)
        assert not np.array_equal(runs[0].zmp_measured, runs[1].zmp_measured, equal_nan=True)


def test_c_loop_stops_where_the_python_loop_does_when_the_robot_falls(monkeypatch, tmp_path):
    """The fall test ends both loops in the same period: with the tip threshold at half the largest
    foot pitch of the run both stop early, there, with the same log."""
    model, robot, plan, args = _setup("fatip3", tmp_path)
    full = simulate_standup(*plan, *args, settle_s=0.05, seed=3)
    tip = np.abs(full.foot[:, 2]).max()
    assert tip > 0
    monkeypatch.setattr(closed_loop, "FALLEN_TIP", tip / 2)
    c = simulate_standup(*plan, *args, settle_s=0.05, seed=3)
    py = simulate_standup(*plan, *args, settle_s=0.05, seed=3, loop="python", noise_upfront=True)
    assert c.summary["fell"] and c.t.size < full.t.size
    # the log holds each period's pose before its physics: the first pose past the threshold is the
    # one after the last period run
    k = int(np.argmax(np.abs(full.foot[:, 2]) > tip / 2))
    assert c.t.size == k
    _same_run(c, py)


def test_sil_c_loop_gives_the_python_loops_run():
    """The SIL (plant: the generated forward dynamics in C; the Python loop: the CasADi function) for
    the pendulum and the model with COM offsets and inertias: equal runs, the discrete signals (states,
    faults, commands, encoder counts) exactly and the continuous ones to rounding (1e-12: the generated
    C is the Newton-Euler form with its own sin/cos, CasADi's function evaluates the same expressions in
    another order; measured 2e-15 N m on the torques).  (A plant that falls over, its vertical force
    <= 0, differs: the generated ZMP is then NaN, CasADi's a number.)"""
    from types import SimpleNamespace
    from hoap3.sil import run_sil
    r = load_robot()
    for name in ("fatip3", "hoap3seg"):
        model = Model.load(name)
        t, q, qd, qdd = (a[:251] for a in posture_plan(model))      # its first 0.25 s (the trunk leans)
        args = (t, q, qd, qdd, r.model_params(model), r.torque_limits(model, "peak"), r.support, 0.2,
                template_sequence().joints[0])
        kw = dict(model=model, seed=5, settle_s=0.05, delay_cycles=2)
        c = run_sil(*args, **kw)
        py = run_sil(*args, loop="python", noise_upfront=True, **kw)
        for f in ("t", "states", "faults", "commands", "encoders"):
            assert np.array_equal(getattr(c, f), getattr(py, f), equal_nan=True), (name, f)
        for f in ("q", "u", "zmp", "zmp_measured", "fsr_right_raw", "fsr_left_raw"):
            np.testing.assert_allclose(getattr(c, f), getattr(py, f), rtol=1e-12, atol=1e-12, err_msg=f"{name} {f}")
        assert np.ptp(c.q[:, -1]) > 0.01 and np.all(np.isfinite(c.zmp))      # the trunk moved, the plant stood
        pr = SimpleNamespace(support=r.support, u_max=r.torque_limits(model, "peak"))
        sc, sp = c.summary(pr), py.summary(pr)
        assert sc.keys() == sp.keys()
        for k in sc:
            if isinstance(sc[k], (bool, str)):
                assert sc[k] == sp[k], k
            else:
                np.testing.assert_allclose(sc[k], sp[k], rtol=1e-12, atol=1e-12, err_msg=k)


def test_c_sensor_model_is_the_python_one():
    """The C encoders, commands and FSR inversion (sim/c/sensors.h) against hoap3's Python: 1000 random
    per-channel loads (-30 .. 400 N: some beyond the calibration, refused by both), raw values to 1e-9;
    random postures' counts (with noise) and counts' angles exactly."""
    from hoap3.controller import fsr_calibration
    from sim.c import servos_struct, sil_loop
    model = Model.load()
    lp = sil_loop(model)
    rng = np.random.default_rng(0)
    refused = 0
    for foot in ("right", "left"):
        cal, ccal = load_calibration(foot), fsr_calibration(foot)
        for loads in rng.uniform(-30, 400, (500, 4)):
            raw = np.zeros(4)
            rc = lp.lib.sl_fsr_raw(ctypes.addressof(ccal), loads.ctypes.data, raw.ctypes.data)
            try:
                ref = raw_from_loads(cal, loads)
            except ValueError:
                assert rc == -1, loads
                refused += 1
                continue
            assert rc == 0 and np.allclose(raw, ref, rtol=1e-12, atol=1e-9), (loads, raw, ref)
    assert 50 < refused < 950                         # both kinds of load were tried
    servos = load_robot().servo_map(model)
    s = servos_struct(lp.Servos, servos)
    for _ in range(200):
        q = rng.uniform(-1.5, 1.5, model.n)
        noise = rng.integers(-5, 6, model.n).astype(np.int32)
        enc = np.asarray(template_sequence().joints[0], dtype=np.int32)
        ref = enc.astype(np.int64)
        lp.lib.sl_encoder_counts(ctypes.byref(s), q.ctypes.data, noise.ctypes.data, enc.ctypes.data)
        cnt = servos.q_to_counts(q)[0]
        left = np.sign(servos.counts_per_deg[1] * servos.counts_per_deg[0])
        for leg, sign in ((0, np.ones(model.n)), (1, left)):
            for j in range(model.n):
                if servos.columns[leg, j] >= 0:
                    ref[servos.columns[leg, j]] = cnt[leg, j] + int(sign[j]) * noise[j]
        assert np.array_equal(enc, ref)
        th = np.zeros(model.n)
        lp.lib.sl_command_relative(ctypes.byref(s), enc.ctypes.data, th.ctypes.data)
        assert np.array_equal(th, model.relative_angles(servos.counts_to_q(enc)))


def test_bad_inputs_are_refused_before_the_c_call(tmp_path):
    """A plan that is not finite, of the wrong shape, an unknown loop or contradictory options: a
    ValueError naming it, before anything runs; the C loop itself refuses a MuJoCo model that is not
    its model's (another number of joints) and NULL arguments with a negative code, running nothing."""
    from hoap3.sil import run_sil
    model, robot, (t, q, qd, qdd), args = _setup("fatip3", tmp_path, duration=0.3)
    bad = q.copy()
    bad[10, 1] = np.nan
    with pytest.raises(ValueError, match="not finite at sample 10"):
        simulate_standup(t, bad, qd, qdd, *args)
    with pytest.raises(ValueError, match=r"the plan's qd must be \(301, 3\)"):
        simulate_standup(t, q, qd[:, :2], qdd, *args)
    with pytest.raises(ValueError, match="loop must be 'c' or 'python'"):
        simulate_standup(t, q, qd, qdd, *args, loop="fortran")
    with pytest.raises(ValueError, match="noise_upfront=False"):
        simulate_standup(t, q, qd, qdd, *args, noise_upfront=False)
    with pytest.raises(ValueError, match="loop must be 'c' or 'python'"):
        run_sil(t, q, qd, qdd, *args, template_sequence().joints[0], loop="fortran")
    with pytest.raises(ValueError, match="delay_cycles"):
        run_sil(t, q, qd, qdd, *args, template_sequence().joints[0], delay_cycles=0)
    from sim.c import mujoco_loop, servos_struct
    from sim.mjcf import build_mjcf
    from hoap3.controller import Controller, default_config, trajectory_blob
    lp = mujoco_loop(model)
    four = Model.load("chain4")
    m = mujoco.MjModel.from_xml_string(build_mjcf(robot.model_params(four), np.zeros(4), model=four,
                                                  u_max=np.full(4, 9.0)).xml)
    d = mujoco.MjData(m)
    ctl = Controller(trajectory_blob(t, q, qd, qdd, 0.001, model), default_config(model, args[0], robot),
                     template_sequence().joints[0])
    s = lp.Setup(n_periods=10, substeps=10, delay_cycles=1, adr_force=0, adr_torque=3, geom_floor=0, geom_seat=1,
                 geom_hip=2, link_qpos=3, fallen_tip=1.0, fallen_lift=1.0,
                 fsr_x=(ctypes.c_double * 2)(0.0555, -0.0275), servos=servos_struct(lp.Servos, robot.servo_map(model)))
    enc = np.asarray(template_sequence().joints[0], dtype=np.int32)
    fifo, noise = np.zeros((1, 3)), np.zeros((10, 3), dtype=np.int32)
    qpos = d.qpos.copy()
    call = lambda mm, dd, st: lp.lib.sl_mj_run(ctypes.byref(s), mm, dd, st, lp.mj_contact_force,  # noqa: E731
                                               ctypes.addressof(ctl._ctl), enc.ctypes.data, fifo.ctypes.data,
                                               noise.ctypes.data, None, ctypes.byref(lp.Log()))
    assert call(m._address, d._address, lp.mj_step) == -2          # 4 actuators, the loop is for 3
    assert call(m._address, d._address, None) == -1                # no mj_step
    assert call(None, d._address, lp.mj_step) == -1
    assert np.array_equal(d.qpos, qpos) and d.time == 0.0          # nothing ran


def test_c_loop_steps_the_bindings_mujoco_and_its_warnings_reach_the_summary_hook():
    """One libmujoco in the process (the C loop's mj_step is the bindings' own); a MuJoCo warning
    raised inside the C loop (a NaN velocity: MuJoCo resets the state) reaches the Python warning
    handler that simulate_standup installs (the loop runs with the GIL released)."""
    from hoap3.controller import Controller, default_config, trajectory_blob
    from sim.c import mujoco_loop, servos_struct
    from sim.mjcf import build_mjcf
    model, r = Model.load(), load_robot()
    t, q, qd, qdd = posture_plan(model, duration=0.3, t_lean=0.15)
    p = r.model_params(model)
    lp = mujoco_loop(model)
    libs = {line.split()[-1] for line in open("/proc/self/maps") if "libmujoco" in line}
    assert len(libs) == 1, libs
    m = mujoco.MjModel.from_xml_string(build_mjcf(p, q[0]).xml)
    d = mujoco.MjData(m)
    d.qvel[3] = np.nan
    ctl = Controller(trajectory_blob(t, q, qd, qdd, 0.001, model), default_config(model, p, r),
                     template_sequence().joints[0])
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("floor", "seat", "hip_mass")]
    s = lp.Setup(n_periods=3, substeps=10, delay_cycles=1, adr_force=0, adr_torque=3, geom_floor=ids[0],
                 geom_seat=ids[1], geom_hip=ids[2], link_qpos=3, fallen_tip=1.0, fallen_lift=1.0,
                 fsr_x=(ctypes.c_double * 2)(0.0555, -0.0275), servos=servos_struct(lp.Servos, r.servo_map(model)))
    enc = np.asarray(template_sequence().joints[0], dtype=np.int32)
    fifo, noise = np.tile(model.relative_angles(q[0]), (1, 1)), np.zeros((3, 3), dtype=np.int32)
    seen = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(seen.append)
    try:
        rc = lp.lib.sl_mj_run(ctypes.byref(s), m._address, d._address, lp.mj_step, lp.mj_contact_force,
                              ctypes.addressof(ctl._ctl), enc.ctypes.data, fifo.ctypes.data, noise.ctypes.data,
                              None, ctypes.byref(lp.Log()))
    finally:
        mujoco.set_mju_user_warning(previous)
    assert rc == 3 and any("QVEL" in w for w in seen), seen
    assert np.all(np.isfinite(d.qvel)) and d.time > 0


BAD_SETTINGS = [
    ("u_max", np.full(3, np.nan), r"u_max\[0\] \(ankle\) = nan: must be finite and > 0"),
    ("u_max", np.array([9.0, -1.0, 6.0]), r"u_max\[1\] \(knee\) = -1.0: must be finite and > 0"),
    ("kp", np.array([np.nan, 1.0, 1.0]), r"kp\[0\] \(ankle\) = nan"),
    ("kd", np.array([1.0, 1.0, -0.1]), r"kd\[2\] \(hip\) = -0.1: must be finite and >= 0"),
    ("support", (0.1, -0.1), r"support = \(0.1, -0.1\): need \(heel, toe\)"),
    ("support", (np.nan, 0.1), r"support = .*heel < toe"),
    ("delay_cycles", 10**9, r"delay_cycles = 1000000000: need a whole number in \[1, 1000\]"),
    ("delay_cycles", 1.5, r"delay_cycles = 1.5: need a whole number"),
    ("delay_cycles", float("nan"), r"delay_cycles = nan"),
    ("settle_s", 1e9, r"settle_s = 1000000000.0: need a number in \[0, 60\]"),
    ("settle_s", -10, r"settle_s = -10"),
    ("settle_s", float("nan"), r"settle_s = nan"),
    ("encoder_noise", -1, r"encoder_noise = -1: need a whole number in \[0, 1000\]"),
    ("encoder_noise", 10**7, r"encoder_noise = 10000000"),
    ("fsr_noise", float("nan"), r"fsr_noise = nan"),
    ("fsr_noise", -1.0, r"fsr_noise = -1.0"),
    ("seed", -1, r"seed = -1: need a whole number"),
    ("dt", float("nan"), r"dt = nan: need a number in \[1e-05, 0.1\]"),
    ("hold_counts", np.zeros(10), r"hold_counts: need the 23 whole joint counts of a sequence line, got shape \(10,\)"),
    ("hold_counts", np.full(23, np.nan), r"hold_counts: .* not a finite whole number"),
]


@pytest.mark.parametrize("simulator", ["sil", "mujoco"])
@pytest.mark.parametrize("key, value, message", BAD_SETTINGS, ids=[f"{k}={v!r}"[:40] for k, v, _ in BAD_SETTINGS])
def test_bad_loop_settings_are_refused_naming_the_setting(simulator, key, value, message):
    """Both closed loops refuse a setting out of range before anything runs (probe: a NaN u_max used to
    run the SIL with no torque limit, a huge delay to allocate the FIFO until memory ran out)."""
    from hoap3.sil import run_sil
    r = load_robot()
    model = Model.load("fatip3")
    t, q, qd, qdd = (a[:201] for a in posture_plan(model))
    kw = dict(params=r.model_params(model), u_max=r.torque_limits(model, "peak"), support=r.support, seat_off_s=0.1,
              hold_counts=template_sequence().joints[0], model=model)
    kw[key] = value
    run = run_sil if simulator == "sil" else simulate_standup
    with pytest.raises(ValueError, match=message):
        run(t, q, qd, qdd, **kw)
