"""MuJoCo model and closed loop (experimental, issue 7): what already holds."""
import numpy as np
import pytest

from conftest import need_shared

mujoco = pytest.importorskip("mujoco", reason="MuJoCo is the optional extra [sim] (installed with [test])")

from derive import pack_params  # noqa: E402
from hoap3 import load_robot  # noqa: E402
from ocp.problem import SPEC, robot_postures  # noqa: E402
from sim.closed_loop import simulate_standup  # noqa: E402
from sim.mjcf import build_mjcf  # noqa: E402

IDENTIFIED = np.array([0.12703, 0.25715, 0.31582, 1.81358, 0.50000, 2.59247])   # bench/bench_identify.py


def test_seated_robot_rests_on_the_chair():
    r = load_robot()
    p = pack_params(SPEC, r.params())
    seated, _ = robot_postures(r)
    m = mujoco.MjModel.from_xml_string(build_mjcf(p, seated).xml)
    d = mujoco.MjData(m)
    th = np.r_[seated[0], np.diff(seated)]
    d.qpos[3:6] = th
    d.ctrl[:] = th
    for _ in range(4000):                      # 2 s with the servos holding the seated posture
        mujoco.mj_step(m, d)
    assert np.abs(d.qpos[:3]).max() < 1e-3     # the foot neither slides, lifts nor tips
    assert np.degrees(np.abs(d.qpos[3:6] - th)).max() < 0.5
    names = {(m.geom(c.geom1).name, m.geom(c.geom2).name) for c in d.contact[:d.ncon]}
    assert ("hip_mass", "seat") in names or ("seat", "hip_mass") in names


def test_recorded_trajectory_in_the_loop_reaches_the_standing_posture():
    """The real robot's own stand-up, played through the C controller on the MuJoCo robot (identified
    pendulum, 1.5 kg lumped feet, sole contact): it ends within 1 deg of the standing posture, no
    controller fault, feet kept (lift < 2 mm)."""
    from hoap3.files import read_sequence
    from hoap3.signals import smooth_derivatives
    r = load_robot()
    seq = read_sequence(need_shared() / "data" / "hoap3" / "identification" / "levantate.csv")
    q, qd, qdd = smooth_derivatives(seq.t, seq.q, 0.1, 3)
    p = pack_params(SPEC, r.params(mass=IDENTIFIED[3:], length=IDENTIFIED[:3]))
    s = simulate_standup(seq.t, q, qd, qdd, p, r.torque_limit_peak, r.support, 0.6, seq.joints[0],
                         contact="sole", foot_mass=1.5)
    assert s.summary["final_error_deg"] < 1.0 and s.summary["faults"] == []
    assert s.summary["foot_lift_mm"] < 2.0


def test_ocp_plan_with_the_chair_model_stands_up_in_mujoco():
    """The OCP with the chair model (seat force before seat-off, hip kept on the seat, feet CoP in the
    sole throughout) and the deployment margins, played by the C controller on the MuJoCo robot
    (identified pendulum, 1.5 kg lumped feet): seat contact lost, final posture within 2 deg, no foot
    lift or tip, no fault, torques within the limits."""
    from humans import build_cohort
    from hoap3.export import template_sequence
    from ocp.collocation import OCPConfig, StandupOCP, interpolate_solution
    from ocp.problem import hoap3_problem
    r = load_robot()
    p = pack_params(SPEC, r.params(mass=IDENTIFIED[3:], length=IDENTIFIED[:3]))
    tg = build_cohort(n_trials=5).target
    prob = hoap3_problem(tg.s, tg.mean, params=p, zmp_margin=0.015, torque_margin=0.85)
    plan = StandupOCP(OCPConfig(chair=True)).solve(prob, verify=False)
    assert plan.success
    t = np.arange(0, plan.duration + 1e-9, 0.001)
    q, qd, qdd = interpolate_solution(plan.t, plan.q, plan.qd, plan.qdd, "trapezoidal", t)
    s = simulate_standup(t, q, qd, qdd, prob.params, prob.u_max, prob.support, prob.seat_off * plan.duration,
                         template_sequence().joints[0], contact="sole", foot_mass=1.5)
    assert s.summary["stood_up"], s.summary
    assert s.summary["torques_within_limits"]
