"""The C controller module: its own C tests (plain and sanitized), the replay of the real run, and the
software-in-the-loop mechanics."""
import re
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import generated
from hoap3 import load_robot
from derive import Model
from hoap3.controller import (CONTROLLER_DIR, MAX_SAMPLES, BlobError, Controller, binding, default_config,
                              joint_ranges_counts, sagittal_order,
                              load_trajectory_blob, trajectory_blob, write_trajectory_blob)
from hoap3.files import q_to_counts, read_encoders, read_sensors, read_sequence, read_zmp_file
from hoap3.fsr import load_calibration, raw_from_zmp
from hoap3.signals import smooth_derivatives
from derive import pack_params
from derive import Model
SPEC = Model.load().spec  # the default model
from conftest import PROPERTY_EXAMPLES, need_shared


def _passed(out):
    m = re.search(r"^(\d+) passed, (\d+) failed$", out, re.M)
    assert m, out
    return int(m.group(1)), int(m.group(2))


def _model_for(which, chain4_model):
    return Model.load() if which == "default" else chain4_model


@pytest.mark.parametrize("which", ["default", "chain4"])
def test_c_unit_tests_with_cmake_and_ctest(tmp_path, which, chain4_model):
    """ctest of the controller built for the default model and for a 4-link model (-DSTANDUP_MODEL)."""
    if shutil.which("cmake") is None:
        pytest.fail("cmake is required (the controller's build)")
    model = _model_for(which, chain4_model)
    b = tmp_path / "build"
    subprocess.run(["cmake", "-S", str(CONTROLLER_DIR), "-B", str(b), f"-DSTANDUP_MODEL={model.name}",
                    f"-DSTANDUP_GENERATED_DIR={model.root}"], check=True, capture_output=True)
    build = subprocess.run(["cmake", "--build", str(b)], capture_output=True, text=True)
    assert build.returncode == 0, build.stdout + build.stderr
    assert (b / "libstandup_controller.a").is_file()
    ct = subprocess.run(["ctest", "--test-dir", str(b), "--output-on-failure"], capture_output=True, text=True)
    assert ct.returncode == 0, ct.stdout
    out = subprocess.run([str(b / "test_controller")], capture_output=True, text=True).stdout
    ok, bad = _passed(out)
    assert bad == 0 and ok >= 20


def _model_lib(model) -> list[str]:
    """Link arguments for the model's generated C, compiled once (the per-user cache) without
    sanitizers: the instrumented code is the controller's (the generated C has its own fuzzing)."""
    lib = model.build_shared()
    return [str(lib), f"-Wl,-rpath,{lib.parent}"]


@pytest.mark.parametrize("which", ["default", "chain4"])
def test_c_unit_tests_under_sanitizers(tmp_path, which, chain4_model):
    model = _model_for(which, chain4_model)
    exe = tmp_path / "tc"
    subprocess.run(["gcc", *generated.STRICT_CFLAGS, "-O1", "-g", "-fsanitize=address,undefined",
                    "-fno-sanitize-recover=all", f"-I{model.c_dir}", f"-I{CONTROLLER_DIR}",
                    str(CONTROLLER_DIR / "test_controller.c"), str(CONTROLLER_DIR / "test_watchdogs.c"),
                    str(CONTROLLER_DIR / "standup_controller.c"), *_model_lib(model), "-o", str(exe), "-lm"],
                   check=True)
    proc = subprocess.run([str(exe)], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    assert _passed(proc.stdout)[1] == 0


FUZZ = Path(__file__).resolve().parent / "fuzz"


@pytest.mark.parametrize("target", ["blob", "step"])
@pytest.mark.parametrize("which", ["default", "chain4"])
def test_fuzz_corpus_replays_clean_under_sanitizers(tmp_path, target, which, chain4_model):
    """The libFuzzer targets' seed corpus and the crashes found (tests/fuzz/corpus/<target>/, regressions
    named regression_*) run clean with gcc -fsanitize=address,undefined: no crash, no UB, every invariant
    of the target holds.  (tests/fuzz/run.sh fuzzes them with clang for a bounded time.)"""
    model = _model_for(which, chain4_model)
    exe = tmp_path / f"replay_{target}"
    subprocess.run(["gcc", "-std=c99", "-O1", "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
                    f"-I{model.c_dir}", f"-I{CONTROLLER_DIR}", f"-I{FUZZ}",
                    str(FUZZ / f"fuzz_{target}.c"), str(FUZZ / "replay_main.c"),
                    str(CONTROLLER_DIR / "standup_controller.c"), *_model_lib(model), "-o", str(exe), "-lm"],
                   check=True)
    inputs = sorted((FUZZ / "corpus" / target).iterdir())
    if which == "chain4" and target == "blob":       # that model's own blob seeds too
        subprocess.run([sys.executable, str(FUZZ / "make_corpus.py"), "--model", model.name, "--root", str(model.root),
                        "--out", str(tmp_path / "corpus")], check=True, capture_output=True)
        inputs += sorted((tmp_path / "corpus" / "blob").iterdir())
    assert len(inputs) >= 5
    proc = subprocess.run([str(exe), *map(str, inputs)], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    assert proc.stdout.strip() == f"replayed {len(inputs)} inputs"


def test_no_malloc_and_no_mutable_globals(tmp_path):
    obj = tmp_path / "c.o"
    subprocess.run(["gcc", *generated.STRICT_CFLAGS, "-O2", "-c", f"-I{Model.load().c_dir}",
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


def zmp_eq1(p, q, qd, qdd):
    """Eq. 1 by hand for point masses at the link tips (heights from the sole, ankle ``h`` above it):
    x_zmp = sum m_i (x_i (z_i'' + g) - (z_i + h) x_i'') / sum m_i (z_i'' + g); rows of (q, qd, qdd)."""
    g, h, m, ln = p[0], p[1], np.asarray(p[2:5]), np.asarray(p[5:8])
    s, c = np.sin(q), np.cos(q)
    x, z = np.cumsum(ln * s, axis=1), np.cumsum(ln * c, axis=1)
    xa = np.cumsum(ln * (c * qdd - s * qd ** 2), axis=1)
    za = np.cumsum(ln * (-s * qdd - c * qd ** 2), axis=1)
    return (m * (x * (za + g) - (z + h) * xa)).sum(axis=1) / (m * (za + g)).sum(axis=1)


def test_replay_model_zmp_is_eq1_of_the_reference(replay):
    """The controller's model ZMP of each step equals eq. 1 computed here by hand from the samples the
    blob holds (the reference at step k is sample k: dt = the period)."""
    d, seq, steps = replay
    q, qd, qdd = smooth_derivatives(seq.t, seq.q, 0.1, 3)
    p = pack_params(SPEC, load_robot().params())
    tg = np.arange(len(steps)) * 0.002
    tg = np.minimum(tg, np.floor(seq.t[-1] / 0.002 + 1e-9) * 0.002)
    rs = [np.column_stack([np.interp(tg, seq.t, a[:, j]) for j in range(3)]) for a in (q, qd, qdd)]
    want = zmp_eq1(p, *rs)
    got = np.array([s.diag.zmp_model for s in steps])
    assert np.max(np.abs(got - want)) < 1e-9, np.max(np.abs(got - want))
    assert 0.0 < np.max(want) < 0.1 and np.min(want) < np.max(want) - 0.02      # the reference moves the ZMP


def test_blob_for_another_model_is_refused():
    t = np.linspace(0, 1, 11)
    q = np.tile([0.48, -0.93, 0.2], (11, 1))
    blob = trajectory_blob(t, q, 0 * q, 0 * q, 0.1, model_hash="f" * 64)
    p = pack_params(SPEC, load_robot().params())
    with pytest.raises(ValueError, match="another model"):
        Controller(blob, default_config(p), np.zeros(23))
    bad = bytearray(trajectory_blob(t, q, 0 * q, 0 * q, 0.1))
    bad[100] ^= 0xFF
    with pytest.raises(ValueError, match="checksum.*corrupted"):
        Controller(bytes(bad), default_config(p, period_s=0.1), np.zeros(23))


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
    assert not stopped.summary(prob)["success"], "the bare plan must fail in the loop: the watchdog test needs it"
    assert stopped.faults.any(), "the bare plan drives the ZMP out of the sole: the watchdog must stop it"
    k = int(np.argmax(stopped.faults > 0))
    assert stopped.faults[k] == 6 and stopped.states[-1] == 3 and np.all(stopped.states[k:] == 3)



# --- the blob writer, the config and the binding refuse bad input, naming it -------------------------

P = pack_params(SPEC, load_robot().params())
T = np.arange(0, 0.6 + 1e-9, 0.001)
Q = np.tile([0.48, -0.93, 0.2], (T.size, 1))


def _bad(**kw):
    a = {"t": T, "q": Q, "qd": 0 * Q, "qdd": 0 * Q, "dt": 0.001}
    a.update(kw)
    return a


@pytest.mark.parametrize("kw, match", [
    (_bad(q=np.where(np.arange(T.size)[:, None] == 5, np.nan, Q)), r"^q: sample 5 is not finite"),
    (_bad(qd=np.where(np.arange(T.size)[:, None] == 7, np.inf, Q)), r"^qd: sample 7 is not finite"),
    (_bad(qdd=np.where(np.arange(T.size)[:, None] == 0, -np.inf, Q)), r"^qdd: sample 0 is not finite"),
    (_bad(t=np.r_[T[:3], T[4], T[3], T[5:]]), r"^t is not strictly increasing: t\[3\]"),
    (_bad(t=np.r_[T[:3], T[2], T[4:]]), r"^t is not strictly increasing"),
    (_bad(t=np.r_[T[:-1], np.nan]), r"^t: time 600 is not finite"),
    (_bad(t=T + 0.5), r"^t\[0\] = 0.5: the plan must start at t = 0"),
    (_bad(q=Q[:-3]), r"^q: shape \(598, 3\), need \(601, 3\)"),
    (_bad(qd=Q[:, :2]), r"^qd: shape"),
    (_bad(dt=np.nan), r"^dt = nan"), (_bad(dt=0.0), r"^dt = 0.0"), (_bad(dt=-0.001), r"^dt = -0.001"),
    (_bad(dt=np.inf), r"^dt = inf"), (_bad(t=T[:1], q=Q[:1], qd=Q[:1], qdd=Q[:1]), r"^t: shape \(1,\)"),
])
def test_blob_writer_refuses_bad_plans(kw, match, tmp_path):
    with pytest.raises(ValueError, match=match):
        trajectory_blob(**kw)
    out = tmp_path / "traj.bin"
    out.write_bytes(b"the user's previous blob")
    with pytest.raises(ValueError, match=match):
        write_trajectory_blob(out, **kw)
    assert out.read_bytes() == b"the user's previous blob" and [f.name for f in tmp_path.iterdir()] == ["traj.bin"]


def test_blob_writer_refuses_plans_longer_than_the_controller_holds():
    """8192 samples at 1 kHz (8.191 s) fit; a 9.3 s plan needs 9301 and is refused at write time."""
    assert MAX_SAMPLES == 8192
    t = np.linspace(0, 8.191, 50)
    q = np.tile([0.48, -0.93, 0.2], (50, 1))
    dt, q_l, _, _ = load_trajectory_blob(trajectory_blob(t, q, 0 * q, 0 * q, 0.001), 0.001)
    assert len(q_l) == 8192 and dt == 0.001
    t = np.linspace(0, 9.3, 50)
    with pytest.raises(ValueError, match=r"^plan of 9.3 s needs 9301 samples at dt = 0.001 s; the controller holds "
                                         r"at most 8192 \(8.19 s at 1000 Hz\)$"):
        trajectory_blob(t, q, 0 * q, 0 * q, 0.001)


def _reseal(b: bytearray) -> bytes:
    from hoap3.controller import blob_checksum
    struct.pack_into("<I", b, 60, blob_checksum(b))
    return bytes(b)


def _field(b, fmt, at, v):
    b = bytearray(b)
    struct.pack_into(fmt, b, at, v)
    return _reseal(b)


GOOD = trajectory_blob(T, Q, 0 * Q, 0 * Q, 0.001)


@pytest.mark.parametrize("blob, match", [
    (_field(GOOD, "<d", 16, 1e-300), "dt"), (_field(GOOD, "<d", 16, 0.1), "dt"),
    (_field(GOOD, "<d", 16, np.inf), "dt"), (_field(GOOD, "<d", 16, np.nan), "dt"),
    (_field(GOOD, "<d", 16, 0.001 + 2e-9), "dt"),
    (_field(GOOD, "<I", 8, T.size + 5), "size"), (_field(GOOD, "<I", 8, 1), "count"),
    (_field(GOOD, "<I", 8, MAX_SAMPLES + 1), "count"), (_field(GOOD, "<I", 12, 80), "size"),
    (_field(GOOD, "<I", 40, 65), "size"), (_field(GOOD, "<B", 50, 1), "reserved"),
        (_field(GOOD, "<I", 44, 4), "nq"), (_field(GOOD, "<I", 44, 2), "nq"),
    (_field(GOOD, "8s", 0, b"SUTRAJ01"), "magic"), (_field(GOOD, "16s", 24, b"f" * 16), "hash"),
    (_field(GOOD, "<d", 64 + 72 * 50 + 8, np.nan), "sample"), (_field(GOOD, "<d", 64 + 72 * 3 + 64, -np.inf), "sample"),
    (GOOD[:-1], "size"), (GOOD[:-72], "size"), (GOOD[:10], "size"), (b"", "size"),
    (GOOD[:17] + bytes([GOOD[17] ^ 0x40]) + GOOD[18:], "checksum"),
    (GOOD[:-1] + bytes([GOOD[-1] ^ 1]), "checksum"),
])
def test_bad_blobs_are_refused_naming_the_field(blob, match):
    with pytest.raises(ValueError, match=rf"^trajectory blob refused: {match}:"):
        Controller(blob, default_config(P), np.zeros(23))


def test_blob_dt_must_be_the_controller_period():
    blob = trajectory_blob(T, Q, 0 * Q, 0 * Q, 0.002)
    with pytest.raises(ValueError, match=r"dt: .*the controller's period is 0.001 s"):
        Controller(blob, default_config(P, period_s=0.001), np.zeros(23))
    Controller(blob, default_config(P, period_s=0.002), np.zeros(23))


@pytest.mark.parametrize("arg, values", [
    ("max_step_deg", [np.nan, np.inf, 0.0, -1.0, 181.0]), ("tracking_limit_deg", [np.nan, np.inf, 0.0, -1.0, 91.0]),
    ("zmp_out_time_s", [np.nan, np.inf, -0.01, 1.5]), ("stale_time_s", [np.nan, -np.inf, -0.01, 2.0]),
    ("seat_off_s", [np.nan, np.inf, -1.0]), ("start_blend_s", [np.nan, -1.0, 11.0]),
    ("period_s", [np.nan, 0.0, -0.001, 0.5]), ("zmp_window", [(np.nan, 0.06), (0.06, -0.03), (-0.03, np.inf)]),
    ("fsr_range", [(np.nan, 4095.0), (0.0, np.nan), (5000.0, 4095.0), (0.0, np.inf)]),
    ("params", [np.r_[P[:2], np.nan, P[3:]], np.r_[P[:6], -0.26, P[7:]], np.r_[np.inf, P[1:]], P[:7]]),
])
def test_default_config_refuses_bad_arguments_naming_them(arg, values):
    for v in values:
        kw = {"params": P, arg: v}
        with pytest.raises(ValueError, match=rf"^{arg}"):
            default_config(**kw)
    with pytest.raises(ValueError, match=r"^max_step_deg = 'fast': not a number"):
        default_config(P, max_step_deg="fast")


def test_joint_ranges_from_robot_toml():
    """robot.toml's DH ranges (hip [-82, 71], knee [-1, 130], ankle [-61, 61] deg) times the encoder
    signs (hip -209, knee +209, ankle +209 counts per degree), left leg mirrored; by hand."""
    lo, hi = joint_ranges_counts()
    # servo slots in the model's joint order (ankle, knee, hip), right leg then left
    assert sagittal_order() == ["r_ankle_pitch", "r_knee", "r_hip_pitch", "l_ankle_pitch", "l_knee", "l_hip_pitch"]
    assert lo == [-61 * 209, -209, -71 * 209, -61 * 209, -130 * 209, -82 * 209]
    assert hi == [61 * 209, 130 * 209, 82 * 209, 61 * 209, 209, 71 * 209]
    cfg = default_config(P)
    assert list(cfg.joint_lo) == lo and list(cfg.joint_hi) == hi and cfg.encoder_limit == 209 * 200
    # the servo map: columns of the data README, counts per degree of theta = -DH (ankle, knee +209 per
    # DH degree, hip -209), the left leg mirrored, no offsets
    assert list(cfg.servo_col) == [4, 3, 2, 14, 13, 12]
    assert list(cfg.servo_counts_per_deg) == [-209.0, -209.0, 209.0, 209.0, 209.0, -209.0]
    assert list(cfg.servo_offset) == [0] * 6


def _seated_hold():
    hold = np.zeros(23, dtype=np.int64)
    hold[[2, 3, 4]] = q_to_counts(Q[0])[0]
    hold[[12, 13, 14]] = -hold[[2, 3, 4]]
    return hold


@pytest.mark.parametrize("hold, match", [
    (np.r_[np.zeros(3), np.nan, np.zeros(19)], r"^hold\[3\] = nan: not a whole, finite count"),
    (np.r_[np.zeros(3), 0.5, np.zeros(19)], r"^hold\[3\] = 0.5: not a whole"),
    (np.zeros(22), r"^hold: shape \(22,\)"), (np.zeros((23, 1)), r"^hold: shape"),
    ([0] * 3 + [2 ** 32 + 5] + [0] * 19, r"^hold\[3\] = 4294967301: beyond the int32 range"),
    ([0] * 3 + [2 ** 70] + [0] * 19, r"^hold\[3\] = 1180591620717411303424: beyond the int32 range"),
    ([0] * 7 + [-2 ** 31 - 1] + [0] * 15, r"^hold\[7\] = -2147483649: beyond"),
    (["a"] * 23, r"^hold"), ([0] * 13 + [1000] + [0] * 9, r"hold: a hold count outside its joint's range"),
])
def test_binding_refuses_bad_hold(hold, match):
    with pytest.raises(ValueError, match=match):
        Controller(GOOD, default_config(P), hold)


def test_binding_refuses_bad_step_inputs():
    ctl = Controller(GOOD, default_config(P), _seated_hold())
    fr, fl = [400.0] * 4, [380.0] * 4
    for enc, match in [([0] * 7 + [2 ** 32 + 5] + [0] * 15, r"^encoders\[7\] = 4294967301: beyond"),
                       (np.r_[np.zeros(7), np.nan, np.zeros(15)], r"^encoders\[7\] = nan"),
                       (np.zeros(24), r"^encoders: shape \(24,\)")]:
        with pytest.raises(ValueError, match=match):
            ctl.step(enc, fr, fl)
    with pytest.raises(ValueError, match=r"^fsr_right: shape \(3,\)"):
        ctl.step(_seated_hold(), fr[:3], fl)
    with pytest.raises(ValueError, match=r"^fsr_left: not 4 numbers"):
        ctl.step(_seated_hold(), fr, ["x"] * 4)
    # a NaN sensor value is passed on: the controller's watchdog faults on it
    st = ctl.step(_seated_hold(), [np.nan, 400, 400, 400], fl)
    assert st.state == 3 and st.diag.fault == 1


# --- the watchdogs through the binding: exact timing, reset, per foot, seat-off, both legs -------------

CAL = {foot: load_calibration(foot) for foot in ("right", "left")}
UNLOADED = np.array([10.0, 11.0, 12.0, 13.0])       # both feet's force far below the threshold


def _feet(y, k, force=24.0):
    """Raw FSR values of both feet whose ZMP is ``y`` [m] (None: unloaded), a +-0.5 count jitter on one
    channel so that the sensors are never frozen."""
    out = []
    for j, foot in enumerate(("right", "left")):
        raw = UNLOADED.copy() if y is None else raw_from_zmp(CAL[foot], force, 0.0, y).copy()
        raw[(k + j) % 4] += 0.5 if k % 2 else -0.5
        out.append(raw)
    return out


def _run(ctl, ys, enc_fn=None, k0=0):
    """Steps with perfect encoders (the last command) and foot ZMPs ``ys``; states and faults."""
    out = []
    for i, y in enumerate(ys):
        k = k0 + i
        enc = ctl._last.copy()
        if enc_fn:
            enc_fn(k, enc)
        r, l_ = _feet(y, k)
        s = ctl.step(enc, r, l_)
        ctl._last = s.cmd.astype(np.int64)
        out.append((s.state, s.diag.fault, s.diag.zmp_measured))
    return out


def _ctl(**kw):
    kw = {"start_blend_s": 0.0, **kw}
    ctl = Controller(GOOD, default_config(P, **kw), _seated_hold())
    ctl._last = _seated_hold()
    return ctl


TOE, HEEL, IN = 0.075, -0.050, 0.010      # default window: -38 .. +66 mm


def test_measured_zmp_follows_the_feet():
    """The synthesised sensor values give the ZMP asked for (raw_from_zmp inverts the calibration):
    the watchdog tests below then place the ZMP where they say."""
    for y in (TOE, HEEL, IN):
        z = [r[2] for r in _run(_ctl(seat_off_s=100.0), [y] * 5)]
        assert np.allclose(z, y, atol=1.5e-3), (y, z)


@pytest.mark.parametrize("seat_off, y", [(0.0, TOE), (0.0, HEEL), (0.0, None), (100.0, TOE)])
def test_zmp_watchdog_exact_timing(seat_off, y):
    """zmp_out_time_s = 0.1 s at 1 ms: 100 periods outside are tolerated, the 101st faults (after seat-off
    either edge, and an undefined ZMP counts as outside; before seat-off the toe edge)."""
    ctl = _ctl(seat_off_s=seat_off, zmp_out_time_s=0.1)
    r = _run(ctl, [IN] * 20 + [y] * 100)
    assert all(s == 1 for s, _, _ in r)
    r = _run(ctl, [y], k0=120)
    assert r[0][:2] == (3, 6)


@pytest.mark.parametrize("seat_off, y, back", [(0.0, TOE, IN), (0.0, HEEL, IN), (100.0, TOE, HEEL)])
def test_zmp_watchdog_resets_on_return_inside(seat_off, y, back):
    ctl = _ctl(seat_off_s=seat_off, zmp_out_time_s=0.1)
    r = _run(ctl, [IN] * 20 + [y] * 90 + [back] + [y] * 100)
    assert all(s == 1 for s, _, _ in r), "one period back inside resets the count"
    assert _run(ctl, [y], k0=211)[0][:2] == (3, 6)


def test_zmp_watchdog_before_and_after_seat_off():
    """Before seat-off (0.3 s) a ZMP behind the heel is the chair's doing, an unloaded foot neither starts
    nor resets the count; from seat-off on the heel edge counts too."""
    ctl = _ctl(seat_off_s=0.3, zmp_out_time_s=0.1)
    assert all(s == 1 for s, _, _ in _run(ctl, [HEEL] * 300))                 # steps 0..299: t < 0.3 s
    r = _run(ctl, [HEEL] * 101, k0=300)
    assert [s for s, _, _ in r[:100]] == [1] * 100 and r[100][:2] == (3, 6)
    ctl = _ctl(seat_off_s=100.0, zmp_out_time_s=0.1)
    r = _run(ctl, [TOE] * 60 + [None] * 50 + [TOE] * 40)
    assert all(s == 1 for s, _, _ in r)
    assert _run(ctl, [TOE], k0=150)[0][:2] == (3, 6)


@pytest.mark.parametrize("foot", ["right", "left", "both"])
def test_stale_sensors_per_foot(foot):
    """stale_time_s = 0.05 s at 1 ms: one foot's four sensors unchanged for 50 periods are tolerated, the
    51st faults (either foot alone)."""
    ctl = _ctl(seat_off_s=100.0)
    _run(ctl, [IN] * 10)
    frozen = _feet(IN, 9)
    for k in range(10, 62):
        r, l_ = _feet(IN, k)
        if foot in ("right", "both"):
            r = frozen[0]
        if foot in ("left", "both"):
            l_ = frozen[1]
        s = ctl.step(ctl._last, r, l_)
        ctl._last = s.cmd.astype(np.int64)
        assert (s.state, s.diag.fault) == ((1, 0) if k < 60 else (3, 3)), k


SAG = {"r_hip_pitch": 2, "r_knee": 3, "r_ankle_pitch": 4, "l_hip_pitch": 12, "l_knee": 13, "l_ankle_pitch": 14}
#: each servo's slot in sc_config (the model's joints ankle, knee, hip; right leg, then left)
SLOT = {"r_ankle_pitch": 0, "r_knee": 1, "r_hip_pitch": 2, "l_ankle_pitch": 3, "l_knee": 4, "l_hip_pitch": 5}


@pytest.mark.parametrize("name", list(SAG))
def test_tracking_and_range_on_both_legs(name):
    col = SAG[name]
    lo, hi = joint_ranges_counts()
    j = SLOT[name]

    def fault_with(value, relative=True, **kw):
        ctl = _ctl(seat_off_s=100.0, **kw)
        _run(ctl, [IN] * 3)
        r = _run(ctl, [IN], enc_fn=lambda k, e: e.__setitem__(col, e[col] + value if relative else value), k0=3)
        return r[0][1]

    assert fault_with(2090) == 0 and fault_with(-2090) == 0            # 10 deg = 2090 counts tolerated
    assert fault_with(2091) == 5 and fault_with(-2091) == 5
    assert fault_with(hi[j] + 1, False, tracking_limit_deg=90.0) == 4
    assert fault_with(lo[j] - 1, False, tracking_limit_deg=90.0) == 4
    assert fault_with(hi[j], False, tracking_limit_deg=90.0) != 4 and fault_with(lo[j], False, tracking_limit_deg=90.0) != 4
    assert fault_with(-2 ** 31, False) == 4 and fault_with(2 ** 31 - 1, False) == 4


def test_every_fault_code_is_reachable():
    """1 sensor NaN, 2 sensor range, 3 stale, 4 encoder range, 5 tracking, 6 ZMP, 7 non-finite reference."""
    def first_fault(fsr_fn=None, enc_fn=None, blob=GOOD, n=200, **kw):
        ctl = Controller(blob, default_config(P, start_blend_s=0.0, seat_off_s=0.0, **kw), _seated_hold())
        last = _seated_hold()
        for k in range(n):
            r, l_ = _feet(IN, k)
            if fsr_fn:
                fsr_fn(k, r, l_)
            enc = last.copy()
            if enc_fn:
                enc_fn(k, enc)
            s = ctl.step(enc, r, l_)
            last = s.cmd.astype(np.int64)
            if s.state == 3:
                return s.diag.fault, k
        return 0, n

    def freeze(k, r, l_):
        r[:], l_[:] = 400.0, 380.0

    def toe(k, r, l_):
        r[:], l_[:] = _feet(TOE, k)

    assert first_fault(lambda k, r, l_: r.__setitem__(2, np.nan) if k >= 5 else None) == (1, 5)
    assert first_fault(lambda k, r, l_: l_.__setitem__(1, 5000.0) if k >= 5 else None) == (2, 5)
    assert first_fault(freeze) == (3, 51)
    assert first_fault(enc_fn=lambda k, e: e.__setitem__(7, 209 * 250) if k >= 5 else None) == (4, 5)
    assert first_fault(enc_fn=lambda k, e: e.__setitem__(13, e[13] + 209 * 15) if k >= 5 else None) == (5, 5)
    assert first_fault(toe) == (6, 100)
    q = Q.copy()
    q[300:, 0], q[300:, 1] = -1e308, 1e308         # finite samples whose relative angle overflows
    blob = trajectory_blob(T, q, 0 * Q, 0 * Q, 0.001)
    fault, k = first_fault(blob=blob, n=400)
    assert fault == 7 and 298 <= k <= 300


# --- property tests of the blob (Hypothesis): round trip, and mutated bytes refused by name ------------

from hypothesis import given, settings, strategies as st  # noqa: E402

from hoap3.controller import BlobError  # noqa: E402

#: examples per property (HYPOTHESIS_PROFILE=deep for a deeper run)
PROP = settings(max_examples=PROPERTY_EXAMPLES(60))
NAMED = {"magic", "hash", "size", "checksum", "count", "dt", "sample", "reserved", "nq"}
finite = st.floats(allow_nan=False, allow_infinity=False, min_value=-1e6, max_value=1e6, width=64)


@st.composite
def plans(draw):
    n = draw(st.integers(2, 30))
    dt = draw(st.sampled_from([0.001, 0.002, 0.0005]))
    arrays = [np.array(draw(st.lists(finite, min_size=3 * n, max_size=3 * n))).reshape(n, 3) for _ in range(3)]
    return np.arange(n) * dt, arrays, dt


def _refused_by_name(blob, period):
    with pytest.raises(BlobError) as e:
        load_trajectory_blob(blob, period)
    field = str(e.value).removeprefix("trajectory blob refused: ").split(":")[0]
    assert field in NAMED and e.value.code < 0, str(e.value)
    return field


@PROP
@given(plans())
def test_property_blob_round_trip(plan):
    """Write -> C load -> the same samples, bit for bit (the plan's times are the grid's)."""
    t, (q, qd, qdd), dt = plan
    got_dt, gq, gqd, gqdd = load_trajectory_blob(trajectory_blob(t, q, qd, qdd, dt), dt)
    assert got_dt == dt and np.array_equal(gq, q) and np.array_equal(gqd, qd) and np.array_equal(gqdd, qdd)


@PROP
@given(plans(), st.data())
def test_property_any_changed_byte_is_refused_by_name(plan, data):
    """One changed byte anywhere (header, checksum or payload) is refused with a named code: CRC-32
    detects every error burst of up to 32 bits, so a single changed byte always changes the checksum."""
    t, (q, qd, qdd), dt = plan
    blob = bytearray(trajectory_blob(t, q, qd, qdd, dt))
    i = data.draw(st.integers(0, len(blob) - 1))
    blob[i] ^= data.draw(st.integers(1, 255))
    _refused_by_name(bytes(blob), dt)


@PROP
@given(plans(), st.data())
def test_property_resealed_changes_give_a_named_error_or_the_right_samples(plan, data):
    """Bytes changed and the checksum recomputed (a buggy writer): either a named refusal, or the blob
    loads and holds exactly what its bytes say (decoded here with NumPy), every sample finite."""
    t, (q, qd, qdd), dt = plan
    blob = bytearray(trajectory_blob(t, q, qd, qdd, dt))
    for _ in range(data.draw(st.integers(1, 3))):
        i = data.draw(st.integers(0, len(blob) - 1))
        blob[i] = data.draw(st.integers(0, 255))
    blob = _reseal(blob)
    try:
        got_dt, gq, gqd, gqdd = load_trajectory_blob(blob, dt)
    except BlobError:
        _refused_by_name(blob, dt)
        return
    payload = np.frombuffer(blob[64:], dtype="<f8").reshape(-1, 9)
    orig = trajectory_blob(t, q, qd, qdd, dt)
    assert blob[:16] == orig[:16] and blob[24:60] == orig[24:60]     # every other header field unchanged
    head_dt = struct.unpack_from("<d", blob, 16)[0]                  # dt may move within 1e-9 s
    assert got_dt == head_dt and abs(head_dt - dt) <= 1e-9 and np.array_equal(gq, payload[:, :3]) and np.array_equal(gqd, payload[:, 3:6])
    assert np.array_equal(gqdd, payload[:, 6:]) and np.all(np.isfinite(payload))


@PROP
@given(st.binary(max_size=600))
def test_property_arbitrary_bytes_are_refused_by_name(data):
    _refused_by_name(data, 0.001)


@PROP
@given(st.lists(st.floats(width=64), min_size=6, max_size=6), st.floats(width=64))
def test_property_writer_refuses_or_writes_a_blob_that_loads(vals, dt):
    """Any numbers, NaN and huge included: a ValueError from the writer, or a blob the C loader takes."""
    t = np.array([0.0, 0.05])
    q = np.array(vals).reshape(2, 3)
    try:
        blob = trajectory_blob(t, q, q, q, dt)
    except ValueError as e:
        assert re.match(r"^(q|dt|plan|resampled)", str(e)), str(e)
        return
    try:
        load_trajectory_blob(blob, dt)
    except BlobError as e:      # only an unusable period (the loader takes 0 < period <= 0.1 s)
        assert e.code == -1 and not 0 < dt <= 0.1, str(e)


# --- the controller for another model (a 4-link chain) -------------------------------------------------
def _chain4_params(model):
    """Human-scaled HOAP-3-like numbers for the 4-link chain (the COM at each link's tip when it has
    offsets: the point-mass chain)."""
    named = {"g": 9.80665, "h": 0.04, "m": [0.505, 0.5, 1.9, 2.0], "l": [0.167, 0.26, 0.13, 0.134]}
    if "c_1" in model.param_names:
        named["c"] = named["l"]
    if "d_1" in model.param_names:
        named["d"] = [0.0] * 4
    if "I_1" in model.param_names:
        named["I"] = [1e-3] * 4
    return model.pack(named)


def _chain4_plan(n=300, dt=0.001):
    t = np.arange(n) * dt
    s = t / t[-1]
    q = np.column_stack([0.48 - 0.08 * s, -0.93 + 0.6 * s, 0.2 - 0.2 * s, 0.25 - 0.2 * s])
    return t, q, 0 * q, 0 * q


def test_a_blob_for_another_model_is_refused(chain4_model):
    """A fatip3 blob fed to the chain4 controller: refused by its joint count (nq); a 4-joint blob with
    another model's hash: refused by the hash; and the other way round."""
    t, q, qd, qdd = _chain4_plan()
    b4 = trajectory_blob(t, q, qd, qdd, 0.001, chain4_model)
    b3 = trajectory_blob(t, q[:, :3], qd[:, :3], qdd[:, :3], 0.001)
    assert struct.unpack_from("<I", b4, 44)[0] == 4 and struct.unpack_from("<I", b3, 44)[0] == 3
    assert b4[24:40] == chain4_model.hash[:16].encode()
    with pytest.raises(BlobError, match=r"^trajectory blob refused: nq: .*built for chain4, 4 joints") as e:
        load_trajectory_blob(b3, 0.001, model=chain4_model)
    assert e.value.code == -11
    with pytest.raises(BlobError, match=r"^trajectory blob refused: nq:") as e:
        load_trajectory_blob(b4, 0.001)
    assert e.value.code == -11
    other = trajectory_blob(t, q, qd, qdd, 0.001, chain4_model, model_hash="e" * 64)
    with pytest.raises(BlobError, match=r"^trajectory blob refused: hash:") as e:
        load_trajectory_blob(other, 0.001, model=chain4_model)
    assert e.value.code == -3
    dt, gq, gqd, _ = load_trajectory_blob(b4, 0.001, model=chain4_model)
    assert dt == 0.001 and gq.shape == (300, 4) and np.array_equal(gq, q)


def test_chain4_needs_a_servo_for_every_joint(chain4_model, tmp_path):
    """A model joint robot.toml has no servo for: the configuration names the joint and the table (no
    HOAP-3 joint in [sagittal]; or one without a range or a [servos.*] table, as HOAP-3's waist pitch
    today)."""
    from hoap3.robot import ROBOT_TOML
    p4 = _chain4_params(chain4_model)
    with pytest.raises(ValueError, match=r"'lumbar' of model chain4"):
        default_config(chain4_model, p4)
    text = ROBOT_TOML.read_text()
    (tmp_path / "no_lumbar.toml").write_text("\n".join(ln for ln in text.splitlines() if not ln.startswith("lumbar =")))
    with pytest.raises(ValueError, match=r"\[sagittal\]: HOAP-3 has no joint for the model's joint 'lumbar'"):
        default_config(chain4_model, p4, load_robot(tmp_path / "no_lumbar.toml"))
    (tmp_path / "range.toml").write_text(text.replace("margin_deg = 1.0\n", "margin_deg = 1.0\nwaist_pitch_deg = [-30.0, 30.0]\n"))
    with pytest.raises(ValueError, match=r"\[servos\.waist_pitch\]: no servo table for HOAP-3 joint 'waist_pitch' "
                                         r"\(the joint 'lumbar' of model chain4, \[sagittal\] lumbar = 'waist_pitch'\)"):
        default_config(chain4_model, p4, load_robot(tmp_path / "range.toml"))


def test_chain4_controller_runs_on_a_robot_that_maps_lumbar(chain4_model, tmp_path):
    """With a robot.toml that maps lumbar to the waist servo (column 20, +209 counts per DH degree, one
    servo): sizes from the library, the map in the config, and the commands of a clean run: the last
    sample in counts, by hand (theta = -DH)."""
    from conftest import hoap3_with_lumbar
    robot = load_robot(hoap3_with_lumbar(tmp_path))
    b = binding(chain4_model)
    assert (b.nq, b.n_params, b.n_sagittal) == (4, chain4_model.n_params, 8)
    cfg = default_config(chain4_model, _chain4_params(chain4_model), robot, start_blend_s=0.0, max_step_deg=90.0)
    assert list(cfg.servo_col) == [4, 3, 2, 20, 14, 13, 12, -1]
    assert list(cfg.servo_counts_per_deg)[:4] == [-209.0, -209.0, 209.0, -209.0]
    assert list(cfg.joint_lo)[3] == -30 * 209 and list(cfg.joint_hi)[3] == 30 * 209
    assert np.degrees(cfg.theta_hi[3]) == pytest.approx(29.0)
    with pytest.raises(ValueError, match="config: a controller configuration"):
        Controller(GOOD, {"period_s": 0.001}, np.zeros(23))          # not a binding's struct: refused by name
    t, q, qd, qdd = _chain4_plan()
    hold = np.zeros(23, dtype=np.int64)
    th0 = np.degrees(np.r_[q[0, 0], np.diff(q[0])])
    hold[[4, 3, 2, 20]] = np.rint(th0 * [-209, -209, 209, -209])
    hold[[14, 13, 12]] = -hold[[4, 3, 2]]
    hold[7] = 321
    ctl = Controller(trajectory_blob(t, q, qd, qdd, 0.001, chain4_model), cfg, hold)
    assert ctl.model is chain4_model
    enc = hold.copy()
    fr, fl = [400.0, 350.0, 410.0, 360.0], [380.0, 340.0, 390.0, 350.0]
    for k in range(305):
        fr[k % 4] += 0.5 if k % 2 else -0.5           # live sensors (never frozen)
        fl[(k + 1) % 4] += 0.5 if k % 2 else -0.5
        st = ctl.step(enc, fr, fl)
        enc = st.cmd.astype(np.int64)
    assert st.state == 2 and st.diag.fault == 0
    th = np.degrees(np.r_[q[-1, 0], np.diff(q[-1])])
    assert list(st.cmd[[4, 3, 2, 20]]) == [round(-209 * th[0]), round(-209 * th[1]), round(209 * th[2]),
                                           round(-209 * th[3])]
    assert list(st.cmd[[14, 13, 12]]) == list(-st.cmd[[4, 3, 2]]) and st.cmd[7] == 321
    assert len(st.diag.u_model) == 4 and np.all(np.isfinite(st.diag.u_model))


def test_fsr_calibration_record_is_fsr_toml_and_no_module_uses_the_controllers_private_names():
    """hoap3.controller.fsr_calibration: the fields of hoap3/fsr.toml read here directly (lengths mm -> m);
    outside hoap3/controller.py (and tests) nothing imports a private name of hoap3.controller (sim/c did: _cal)."""
    import ast
    import tomllib
    from hoap3.controller import ScCalibration, fsr_calibration
    root = Path(__file__).resolve().parents[1]
    toml = tomllib.loads((root / "hoap3" / "fsr.toml").read_text())
    for foot in ("left", "right"):
        rec, want = fsr_calibration(foot), toml[foot]
        assert isinstance(rec, ScCalibration)
        for k in ("a", "b", "c", "L"):
            assert list(getattr(rec, k)) == want[k], (foot, k)
        for k in ("LX", "LY", "MX", "MY"):
            assert getattr(rec, k) == want[f"{k}_mm"] / 1000.0, (foot, k)
        assert (rec.kgf, rec.threshold) == (toml["kgf"], toml["force_threshold"])
    private = []
    for path in sorted(root.glob("*/**/*.py")):
        if {".venv", "tests"} & set(path.relative_to(root).parts) or path == root / "hoap3" / "controller.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom) and node.module in ("hoap3.controller", "controller") and \
                    (node.module == "hoap3.controller" or node.level == 1 and path.parent.name == "hoap3"):
                private += [f"{path.relative_to(root)}: {a.name}" for a in node.names if a.name.startswith("_")]
    assert private == []


def _crc32_bits(data: bytes, crc: int = 0) -> int:
    """CRC-32 (IEEE, reflected 0xEDB88320) bit by bit, independent of zlib and of the controller's table."""
    crc ^= 0xFFFFFFFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ (0xEDB88320 if crc & 1 else 0)
    return crc ^ 0xFFFFFFFF


def test_blob_checksum_is_crc32_of_the_header_and_samples_and_an_old_format_is_named():
    from hoap3.controller import blob_checksum
    assert _crc32_bits(b"123456789") == 0xCBF43926           # the published check value of CRC-32
    t = np.arange(5) * 0.001
    q = np.tile([0.48, -0.93, 0.2], (5, 1))
    blob = trajectory_blob(t, q, 0 * q, 0 * q, 0.001)
    assert blob[:8] == b"SUTRAJ04"
    want = _crc32_bits(blob[64:], _crc32_bits(blob[:60]))
    assert blob_checksum(blob) == want == struct.unpack_from("<I", blob, 60)[0]
    assert load_trajectory_blob(blob, 0.001)[0] == 0.001
    bad = bytearray(blob)                                     # a corrupted sample: the C loader refuses it
    bad[64 + 3 * 8 + 2] ^= 0x10
    with pytest.raises(BlobError, match="checksum: mismatch, the blob is corrupted") as info:
        load_trajectory_blob(bytes(bad), 0.001)
    assert info.value.code == -5
    old = bytearray(blob)                                     # format 3 (FNV-1a), as earlier versions wrote it
    old[:8] = b"SUTRAJ03"
    h = 2166136261
    for byte in bytes(old[:60]) + bytes(old[64:]):
        h = ((h ^ byte) * 16777619) & 0xFFFFFFFF
    struct.pack_into("<I", old, 60, h)
    with pytest.raises(BlobError, match=r"magic: .*SUTRAJ04 \(it is SUTRAJ03, an older or newer format: write it again"):
        load_trajectory_blob(bytes(old), 0.001)


@pytest.mark.parametrize("blob, says", [
    (GOOD[:-1], rf"\({len(GOOD) - 1} bytes; its header says {T.size} samples of 72 bytes after a 64-byte header: "
                rf"{len(GOOD)} bytes"),
    (GOOD[:10], r"\(10 bytes, shorter than the 64-byte header\)"),
    (GOOD[:6] + b"\xff4" + GOOD[8:], r"its first bytes are b'SUTRAJ\\xff4', not b'SUTRAJ04': not a trajectory blob, or corrupted"),
    (_field(GOOD, "8s", 0, b"SUTRAJ03"), r"it is SUTRAJ03, an older or newer format"),
])
def test_size_and_magic_refusals_say_what_the_blob_is(blob, says):
    """A size refusal gives the blob's length and the one its header implies; a corrupted magic is not
    called 'an older or newer format' (probe findings)."""
    with pytest.raises(BlobError, match=says):
        load_trajectory_blob(blob, 0.001)
