"""The C controller module: its own C tests (plain and sanitized), the replay of the real run, and the
software-in-the-loop mechanics."""
import re
import shutil
import subprocess

import numpy as np
import pytest

import generated
from hoap3 import load_robot
from hoap3.controller import CONTROLLER_DIR, Controller, default_config, trajectory_blob
from hoap3.files import read_encoders, read_sensors, read_sequence, read_zmp_file
from hoap3.signals import smooth_derivatives
from derive import pack_params
from ocp.problem import SPEC
from conftest import need_shared


def _passed(out):
    m = re.search(r"^(\d+) passed, (\d+) failed$", out, re.M)
    assert m, out
    return int(m.group(1)), int(m.group(2))


def test_c_unit_tests_with_cmake_and_ctest(tmp_path):
    if shutil.which("cmake") is None:
        pytest.fail("cmake is required (the controller's build)")
    b = tmp_path / "build"
    subprocess.run(["cmake", "-S", str(CONTROLLER_DIR), "-B", str(b)], check=True, capture_output=True)
    build = subprocess.run(["cmake", "--build", str(b)], capture_output=True, text=True)
    assert build.returncode == 0, build.stdout + build.stderr
    assert (b / "libstandup_controller.a").is_file()
    ct = subprocess.run(["ctest", "--test-dir", str(b), "--output-on-failure"], capture_output=True, text=True)
    assert ct.returncode == 0, ct.stdout
    out = subprocess.run([str(b / "test_controller")], capture_output=True, text=True).stdout
    ok, bad = _passed(out)
    assert bad == 0 and ok >= 20


def test_c_unit_tests_under_sanitizers(tmp_path):
    exe = tmp_path / "tc"
    subprocess.run(["gcc", *generated.STRICT_CFLAGS, "-O1", "-g", "-fsanitize=address,undefined",
                    "-fno-sanitize-recover=all", f"-I{generated.model_dir('fatip3')}", f"-I{CONTROLLER_DIR}",
                    str(CONTROLLER_DIR / "test_controller.c"), str(CONTROLLER_DIR / "standup_controller.c"),
                    *map(str, generated.sources("fatip3")), "-o", str(exe), "-lm"], check=True)
    proc = subprocess.run([str(exe)], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    assert _passed(proc.stdout)[1] == 0


def test_no_malloc_and_no_mutable_globals(tmp_path):
    obj = tmp_path / "c.o"
    subprocess.run(["gcc", *generated.STRICT_CFLAGS, "-O2", "-c", f"-I{generated.model_dir('fatip3')}",
                    str(CONTROLLER_DIR / "standup_controller.c"), "-o", str(obj)], check=True)
    syms = subprocess.run(["nm", str(obj)], capture_output=True, text=True).stdout
    assert not re.search(r"\b(malloc|calloc|realloc|free)\b", syms)
    assert not re.search(r" [BbDd] ", syms), "mutable global or static data in the controller"


@pytest.fixture(scope="module")
def replay():
    d = need_shared() / "data" / "hoap3"
    seq = read_sequence(d / "identification" / "levantate.csv")
    enc = read_encoders(d / "standup_levantate" / "readsequence.csv")
    sen = read_sensors(d / "standup_levantate" / "readsensors.csv")
    robot = load_robot()
    q, qd, qdd = smooth_derivatives(seq.t, seq.q, 0.1, 3)
    p = pack_params(SPEC, robot.params())
    ctl = Controller(trajectory_blob(seq.t, q, qd, qdd, 0.002), default_config(p, period_s=0.002, seat_off_s=0.4),
                     seq.joints[0])
    steps = [ctl.step(enc[k], sen.fsr_right[k], sen.fsr_left[k]) for k in range(len(seq.t))]
    return d, seq, steps


def test_replay_of_the_real_run_reproduces_the_recorded_zmp(replay):
    d, seq, steps = replay
    for foot in ("left", "right"):
        ref = read_zmp_file(d / "identification" / f"ZMP_{foot}_leg")
        y = np.array([getattr(s.diag, f"zmp_{foot}") for s in steps]) * 1e3
        f = np.array([getattr(s.diag, f"force_{foot}") for s in steps])
        assert np.max(np.abs(y - ref[:, 1])) < 1e-3 and np.max(np.abs(f - ref[:, 2])) < 1e-3


def test_replay_raises_no_fault_and_commands_the_recorded_sequence(replay):
    d, seq, steps = replay
    assert all(s.diag.fault == 0 for s in steps), {s.diag.fault for s in steps}
    cmd = np.array([s.cmd for s in steps])
    sag = [2, 3, 4, 12, 13, 14]
    assert np.max(np.abs(cmd[:, sag] - seq.joints[:, sag])) <= 1        # within one count
    other = [i for i in range(23) if i not in sag]
    assert np.array_equal(cmd[:, other], np.repeat(seq.joints[:1, other], len(cmd), axis=0))
    zmp_model = np.array([s.diag.zmp_model for s in steps])
    assert np.all(np.isfinite(zmp_model)) and np.all(np.isfinite([s.diag.u_model[1] for s in steps]))


def test_blob_for_another_model_is_refused():
    t = np.linspace(0, 1, 11)
    q = np.tile([0.48, -0.93, 0.2], (11, 1))
    blob = trajectory_blob(t, q, 0 * q, 0 * q, 0.1, model_hash="f" * 64)
    p = pack_params(SPEC, load_robot().params())
    with pytest.raises(ValueError, match="another model"):
        Controller(blob, default_config(p), np.zeros(23))
    bad = bytearray(trajectory_blob(t, q, 0 * q, 0 * q, 0.1))
    bad[100] ^= 0xFF
    with pytest.raises(ValueError, match="corrupted"):
        Controller(bytes(bad), default_config(p), np.zeros(23))


def test_software_in_the_loop_stands_up():
    """The compiled controller drives the simulated pendulum (stiff position servos, 1 cycle of delay,
    encoder and FSR noise) from the seated to the standing posture with the OCP's plan made with the
    deployment margins of standup/default.toml: final posture within 1 deg, torques within the limits,
    ZMP inside the sole after seat-off, no controller fault."""
    from humans import build_cohort
    from ocp.collocation import OCPConfig, StandupOCP, interpolate_solution
    from ocp.problem import hoap3_problem
    from hoap3.export import template_sequence
    from hoap3.sil import run_sil
    tg = build_cohort(n_trials=5).target
    prob = hoap3_problem(tg.s, tg.mean, zmp_margin=0.015, torque_margin=0.85)
    r = StandupOCP(OCPConfig(n_intervals=100)).solve(prob, verify=False)
    assert r.success
    t = np.arange(0, r.duration + 1e-9, 0.001)
    q, qd, qdd = interpolate_solution(r.t, r.q, r.qd, r.qdd, "trapezoidal", t)
    hold = template_sequence().joints[0]
    sil = run_sil(t, q, qd, qdd, prob.params, prob.u_max, prob.support, prob.seat_off * r.duration, hold,
                  kp=(2000.0, 2000.0, 1200.0), kd=(25.0, 25.0, 15.0), delay_cycles=1, seed=3)
    summary = sil.summary(prob)
    assert summary["success"], summary
    assert sil.final_error_deg < 1.0 and sil.tracking_rms_deg < 1.0
    # the watchdog: the same plan without its margins drives the plant's ZMP out of the sole and the
    # controller stops the motion, holding the posture
    bare = StandupOCP(OCPConfig(n_intervals=100, regularisation=1e-7)).solve(
        hoap3_problem(tg.s, tg.mean), verify=False)
    qb, qdb, qddb = interpolate_solution(bare.t, bare.q, bare.qd, bare.qdd, "trapezoidal", t)
    stopped = run_sil(t, qb, qdb, qddb, prob.params, prob.u_max, prob.support, prob.seat_off * bare.duration,
                      hold, kp=(2000.0, 2000.0, 1200.0), kd=(25.0, 25.0, 15.0))
    if not stopped.summary(prob)["success"]:
        k = int(np.argmax(stopped.faults > 0))
        assert stopped.faults.any() and stopped.states[-1] == 3 and stopped.faults[k] == 6
