"""Run folders (hoap3.runs): files found by content in any folder, the data checks before a fit (one bad
copy of the real run per check), and simulated runs written as HOAP-3 logs: the round trip within the
quantisation, and the known-truth identification from two simulated runs of different plans."""
import math
import shutil

import numpy as np
import pytest

from derive import Model
from hoap3 import load_robot
from hoap3.files import HoapFileError, read_encoders, read_sensors, write_encoders, write_sensors
from hoap3.fsr import combine_feet, foot_zmp, load_calibration
from hoap3.runs import find_run, load_run, load_runs, write_run
from conftest import need_shared

FILES = {"sequence": ("identification", "levantate_sinRs.csv"), "encoders": ("standup_levantate", "readsequence.csv"),
         "sensors": ("standup_levantate", "readsensors.csv"), "zmp_left": ("identification", "ZMP_left_leg"),
         "zmp_right": ("identification", "ZMP_right_leg")}


@pytest.fixture(scope="module")
def shared():
    return need_shared() / "data" / "hoap3"


def _flat(shared, folder, names=None):
    """The real run's files in one folder as the robot's tools name them (one sequence: levantate.csv, ','
    separated with trailing flags); ``names``: role -> another name."""
    folder.mkdir(parents=True, exist_ok=True)
    names = names or {}
    for role, parts in {**FILES, "sequence": ("identification", "levantate.csv")}.items():
        dst = folder / names.get(role, parts[1])
        shutil.copyfile(shared.joinpath(*parts), dst)
        dst.chmod(0o644)
    return folder


def _edit(path, fn):
    lines = path.read_text().splitlines()
    path.write_text("\n".join(fn(lines)) + "\n")


def _set_col(lines, col, value):
    return [",".join(value if j == col else v for j, v in enumerate(ln.split(","))) for ln in lines]


def _set(lines, line, col, value, sep=","):
    """``lines`` with field ``col`` (0-based) of line ``line`` (0-based) set to ``value``."""
    out = list(lines)
    f = out[line].split(sep)
    f[col] = value
    out[line] = sep.join(f)
    return out


# --- discovery ---------------------------------------------------------------------------------------------

def test_shared_layout_found_by_content_with_the_equal_sequence_copies_said(shared):
    """The shared folder (identification/ + standup_levantate/): every role found in a subfolder; the two
    sequence files hold the same periods, modes and joint counts (checked here by parsing them by hand:
    they differ only in the separator and the trailing R flags), so the flag-less copy is used and the
    notes say so."""
    run = find_run(shared)
    assert {r: p.relative_to(shared).parts for r, p in run.paths.items()} == FILES
    a = [ln.split(",")[:25] for ln in shared.joinpath("identification", "levantate.csv").read_text().split()]
    b = [ln.split(";") for ln in shared.joinpath("identification", "levantate_sinRs.csv").read_text().split()]
    assert a == b and len(a) == 1487
    assert any("levantate_sinRs.csv, identification/levantate.csv hold the same periods, modes and joint counts: "
               "using identification/levantate_sinRs.csv" in n for n in run.notes)


def test_any_folder_with_any_sequence_name_reads_the_published_angles(shared, tmp_path):
    """A flat folder (the run as the robot's tools write it, the sequence under another name and a copy of
    it without the flags under a third) is read; its
    first line gives the data README's seated posture q = (27.5, -53.3, 11.5) deg (published numbers),
    its label is the folder's name and its files are listed."""
    d = _flat(shared, tmp_path / "chair_2013_05", {"sequence": "standup from chair.csv"})
    shutil.copyfile(shared / "identification" / "levantate_sinRs.csv", d / "sinRs copy.csv")
    data = load_run(d)
    assert np.degrees(data.q[0]) == pytest.approx([27.5, -53.3, 11.5], abs=0.05)
    assert data.t[1] - data.t[0] == pytest.approx(0.002) and data.t.size == 1487
    assert data.description["run"] == "chair_2013_05"
    assert data.description["files"]["sequence"] == str(d / "sinRs copy.csv")          # the copy without flags
    assert "sinRs copy.csv, standup from chair.csv hold the same" in data.description["file_notes"][0]
    assert data.description["files"]["sensors"] == str(d / "readsensors.csv")


def test_names_are_hints_and_content_decides(shared, tmp_path):
    """The encoder log named readsensors.csv and the sensor log named readsequence.csv are each found in
    its role, and the match says the name is another role's."""
    d = _flat(shared, tmp_path / "swapped", {"encoders": "readsensors.csv", "sensors": "readsequence.csv"})
    run = find_run(d)
    assert run["encoders"].name == "readsensors.csv" and run["sensors"].name == "readsequence.csv"
    assert "named like another role's file" in run.how["encoders"]
    assert "23 integer columns" in run.how["encoders"] and "25 integer columns" in run.how["sensors"]


def test_a_readsensors_file_with_23_columns_is_not_a_sensor_log(shared, tmp_path):
    """readsensors.csv holding the encoder log: two equal encoder logs (said), and no sensor log: refused
    naming the folder, what was looked for and the option to name it."""
    d = _flat(shared, tmp_path / "run")
    shutil.copyfile(d / "readsequence.csv", d / "readsensors.csv")
    with pytest.raises(HoapFileError, match=r"run: none of its files .* is a readsensors raw log \(25 integer columns, "
                                            r"raw FSR values in columns 1-4 and 7-10\).*; name it with sensors=PATH"):
        find_run(d)


def test_two_different_candidates_are_refused_naming_both_and_the_option(shared, tmp_path):
    d = _flat(shared, tmp_path / "run")
    shutil.copyfile(d / "levantate.csv", d / "levantate_v2.csv")
    _edit(d / "levantate_v2.csv", lambda ls: _set(ls, 100, 5, "16000"))
    with pytest.raises(HoapFileError, match=r"levantate.csv and .*levantate_v2.csv are both a sequence file and hold "
                                            r"different data; pick one with sequence=PATH"):
        find_run(d)
    run = find_run(d, sequence="levantate_v2.csv")          # relative to the folder
    assert run["sequence"] == d / "levantate_v2.csv" and run.how["sequence"].startswith("given")


def test_a_given_file_is_checked_like_a_found_one(shared, tmp_path):
    d = _flat(shared, tmp_path / "run")
    with pytest.raises(HoapFileError, match=r"readsensors.csv: given as a readsequence encoder log .* but it holds 25 "
                                            r"integer columns .*: a raw sensor log"):
        find_run(d, encoders=d / "readsensors.csv")
    with pytest.raises(HoapFileError, match=r"nothing.csv: no such file \(given as the sensors file\)"):
        find_run(d, sensors=d / "nothing.csv")


def test_several_runs_get_unique_labels_and_their_own_seat_off(shared, tmp_path):
    """Two folders named alike get their parents' names; a run whose sensors start 100 lines later (the
    first 100 lines cut from every log) finds its own seat-off 0.2 s earlier."""
    a = _flat(shared, tmp_path / "a" / "run")
    b = _flat(shared, tmp_path / "b" / "run")
    for name in ("levantate.csv", "readsequence.csv", "readsensors.csv", "ZMP_left_leg", "ZMP_right_leg"):
        _edit(b / name, lambda ls: ls[100:])
    ra, rb = load_runs([a, b])
    assert (ra.description["run"], rb.description["run"]) == ("a/run", "b/run")
    assert ra.seat_off_t - rb.seat_off_t == pytest.approx(0.2, abs=1e-9)


def test_a_damaged_optional_zmp_file_is_said_not_dropped(shared, tmp_path):
    d = _flat(shared, tmp_path / "run")
    (d / "ZMP_left_leg").write_text("1 2\nfoo\n")
    run = find_run(d)
    assert "zmp_left" not in run.paths and "zmp_right" in run.paths
    assert any(n.startswith("ZMP_left_leg: named like the left foot's ZMP file, but not read: ") for n in run.notes), run.notes


def test_the_same_recording_twice_is_refused(shared, tmp_path):
    """The same folder twice, or a copy of it, would count twice in the joint fit and let a leave-one-
    run-out cross-validation predict a run it was fitted on (probe finding)."""
    a = _flat(shared, tmp_path / "a" / "run")
    b = _flat(shared, tmp_path / "b" / "run")
    for pair in ([a, a], [a, b]):
        with pytest.raises(HoapFileError, match=r"hold the same recording \(equal angles and ZMP\): give each run once"):
            load_runs(pair)


def test_a_sensor_log_a_few_lines_out_of_step_is_refused(shared, tmp_path):
    """The sensor log 5 lines (10 ms) ahead of the encoders, same length (its first lines dropped, its
    last repeated) and no ZMP files to compare with: within the knee column's 2 deg everywhere, but its
    column 25 matches the encoders best 5 lines later (probe: a 100 ms shift moved l1 by 4 cm)."""
    d = _flat(shared, tmp_path / "run")
    for z in ("ZMP_left_leg", "ZMP_right_leg"):
        (d / z).unlink()
    assert load_run(d).t.size == 1487
    _edit(d / "readsensors.csv", lambda ls: ls[5:] + ls[-5:])
    with pytest.raises(HoapFileError, match=r"readsensors.csv: the sensor log is 5 line\(s\) ahead of the encoder log"):
        load_run(d)


# --- data checks: one bad copy of the real run per check ------------------------------------------------------

@pytest.mark.parametrize("case, msg", [
    ("frozen", r"readsensors.csv:1..1487: column 9 \(left FSR CH2\) stays at 250 for 1487 of 1487 lines \(2.97 s; "
               r"a working sensor never holds still for 0.5 s\): a frozen"),
    ("frozen 40 %", r"readsensors.csv:701..1300: column 2 \(right FSR CH1\) stays at 300 for 600 of 1487 lines \(1.20 s"),
    ("degrees", r"readsequence.csv: the right leg's hip pitch, knee and ankle pitch \(columns 3, 4, 5\) move by at most "
                r"5\d counts .*column 3, r_hip_pitch, 65 at line 1 to 17 at line 14\d\d\): values in degrees or radians"),
    ("radians", r"levantate.csv: the right leg's .* move by at most [012] counts .*: values in degrees or radians"),
    ("period_zero", r"levantate.csv:300: period 0 ms; sendseq needs >= 1 ms per line"),
    ("period_changes", r"levantate.csv:300: period 4 ms after 2 ms"),
    ("sequence_backwards", r"levantate.csv: the hip goes from 39\d mm to 30\d mm above the ankle over the run \(median "
                           r"of lines 1..74, of lines 1414..1487; from columns 5, 6, 7\).*time running backwards"),
    ("sensors_backwards", r"readsensors.csv:1: column 25 \(the right knee's count, logged with the sensors\) = 94\d\d, the "
                          r"encoder log .*readsequence.csv:1 column 4 reads 16900: the sensor log is not of the same lines"),
    ("encoders_backwards", r"readsequence.csv:1: column 3 \(r_hip_pitch\) = \d+, the sequence .*levantate.csv:1 commands "
                           r"13550 .*the logs are not of the same lines"),
    ("length", r"readsequence.csv has 1486 lines, .*levantate.csv has 1487 \(line 1487 of the longer has no counterpart\)"),
    ("raw_adc", r"readsensors.csv:50: column 4 \(right FSR CH3\) = 4096 is not a raw sensor value \(0..4095\)"),
    ("raw_calibration", r"readsensors.csv:50: column 9 \(left FSR CH2\) = 1600 is outside 0..1501, the raw values the "
                        r"calibration reads"),
    ("zmp_nan", r"ZMP_left_leg:17: column 2 \(y_mm\) = 'nan' is not a ZMP value"),
    ("zmp_huge", r"ZMP_right_leg:18: column 3 \(force\) = '3e5' is not a ZMP value"),
    ("nan_encoders", r"readsequence.csv:10: column 4 = 'nan' is not an integer count"),
    ("nan_sensors", r"readsensors.csv:11: column 2 = 'NaN' is not an integer count"),
])
def test_bad_runs_are_refused_naming_file_line_and_channel(shared, tmp_path, case, msg):
    d = _flat(shared, tmp_path / "run")
    seq, enc, sen = d / "levantate.csv", d / "readsequence.csv", d / "readsensors.csv"
    angles = "commanded"
    if case == "frozen":
        _edit(sen, lambda ls: _set_col(ls, 8, "250"))
    elif case == "frozen 40 %":             # a drop-out of 1.2 s in the middle of the run (probe finding)
        _edit(sen, lambda ls: ls[:700] + _set_col(ls[700:1300], 1, "300") + ls[1300:])
    elif case == "degrees":                 # the encoder log in degrees (counts / 209), read as the angles
        _edit(enc, lambda ls: [",".join(str(round(int(v) / 209)) for v in ln.split(",")) for ln in ls])
        angles = "encoders"
    elif case == "radians":                 # the sequence's joints in radians, rounded by an integer writer
        _edit(seq, lambda ls: [",".join(str(round(math.radians(int(v) / 209))) if 2 <= j < 25 else v
                                        for j, v in enumerate(ln.split(","))) for ln in ls])
    elif case in ("period_zero", "period_changes"):
        _edit(seq, lambda ls: _set(ls, 299, 0, "0" if case == "period_zero" else "4"))
    elif case == "sequence_backwards":
        _edit(seq, lambda ls: ls[::-1])
    elif case == "sensors_backwards":       # the sensor program's whole output (its ZMP files too) reversed
        for path in (sen, d / "ZMP_left_leg", d / "ZMP_right_leg"):
            _edit(path, lambda ls: ls[::-1])
    elif case == "encoders_backwards":
        _edit(enc, lambda ls: ls[::-1])
    elif case == "length":
        _edit(enc, lambda ls: ls[:-1])
    elif case == "raw_adc":
        _edit(sen, lambda ls: _set(ls, 49, 3, "4096"))
    elif case == "raw_calibration":         # within the 12-bit range, past left CH2's calibration peak
        _edit(sen, lambda ls: _set(ls, 49, 8, "1600"))
    elif case in ("zmp_nan", "zmp_huge"):
        path, line, col, new = (d / "ZMP_left_leg", 16, 1, "nan") if case == "zmp_nan" else (d / "ZMP_right_leg", 17, 2, "3e5")
        _edit(path, lambda ls: _set(ls, line, col, new, sep=" ") if " " in ls[line] else ls)
    elif case == "nan_encoders":
        _edit(enc, lambda ls: _set(ls, 9, 3, "nan"))
    elif case == "nan_sensors":
        _edit(sen, lambda ls: _set(ls, 10, 1, "NaN"))
    with pytest.raises(HoapFileError, match=msg):
        load_run(d, angles=angles)


def test_the_real_run_passes_every_check_and_its_logs_agree(shared):
    """The checks refuse none of the real run: its encoders follow the sequence within 37 counts (0.18 deg)
    and the sensor log's column 25 follows the encoder log's knee within 3 counts (read here by hand)."""
    enc = np.loadtxt(shared / "standup_levantate" / "readsequence.csv", delimiter=",")
    sen = np.loadtxt(shared / "standup_levantate" / "readsensors.csv", delimiter=",")
    seq = np.loadtxt(shared / "identification" / "levantate_sinRs.csv", delimiter=";")
    assert np.abs(sen[:, 24] - enc[:, 3]).max() <= 3
    assert np.abs(enc[:, 2:5] - seq[:, 4:7]).max() <= 37
    for angles in ("commanded", "encoders"):
        assert load_run(shared, angles=angles).description["samples"] > 1000


# --- writers -------------------------------------------------------------------------------------------------

def test_log_writers_reproduce_the_recorded_files(shared, tmp_path):
    """write_encoders writes readsequence.csv byte for byte; write_sensors the FSR, accelerometer, gyro and
    knee columns of readsensors.csv (the columns the log's readers use); atomic: no temporary file left."""
    enc = read_encoders(shared / "standup_levantate" / "readsequence.csv")
    write_encoders(tmp_path / "e.csv", enc)
    assert (tmp_path / "e.csv").read_bytes() == (shared / "standup_levantate" / "readsequence.csv").read_bytes()
    s = read_sensors(shared / "standup_levantate" / "readsensors.csv")
    write_sensors(tmp_path / "s.csv", s.fsr_left, s.fsr_right, s.accel, s.gyro, knee_counts=s.knee)
    raw = np.loadtxt(shared / "standup_levantate" / "readsensors.csv", delimiter=",", dtype=int)
    back = np.loadtxt(tmp_path / "s.csv", delimiter=",", dtype=int)
    used = list(range(0, 4)) + list(range(6, 10)) + list(range(12, 18)) + [24]
    assert np.array_equal(back[:, used], raw[:, used])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.csv", "s.csv"]
    with pytest.raises(HoapFileError, match=r"s2.csv: line 3: right FSR CH1 = nan is not a raw sensor value"):
        bad = s.fsr_right.astype(float)
        bad[2, 1] = np.nan
        write_sensors(tmp_path / "s2.csv", s.fsr_left, bad)
    assert not (tmp_path / "s2.csv").exists()


def test_write_run_is_atomic_and_never_overwrites(tmp_path):
    """A run folder that exists with files is refused; a run whose raw values cannot be written leaves no
    folder and no temporary folder behind, and the error names the file the user asked for."""
    t = np.arange(0, 0.1, 0.001)
    hold = np.array(load_robot().raw["sequence_template"]["joints"], dtype=np.int64)
    joints = np.repeat(hold[None], t.size, axis=0)
    raw = np.full((t.size, 4), 300.0)
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="taken: exists and is not empty"):
        write_run(tmp_path / "taken", t, joints, joints, raw, raw)
    assert (tmp_path / "taken" / "notes.txt").read_text() == "mine"
    bad = raw.copy()
    bad[40, 2] = 5000.0
    with pytest.raises(HoapFileError, match=r"new/readsensors.csv: line 21: right FSR CH2 = 5000"):
        write_run(tmp_path / "new", t, joints, joints, raw, bad)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]


def test_mujoco_run_written_with_the_simulations_sensor_split(tmp_path):
    """sim.logs.write_sim_run on a hand-made SimResult: the encoder log holds the simulated angles within
    half a count per joint, the sequence the plan, and the raw values are those of the row loads split
    as the simulation's sensors split them (each sensor a quarter of its row), rounded."""
    from types import SimpleNamespace
    from hoap3.fsr import raw_from_loads
    from sim.logs import write_sim_run
    from sim.plans import posture_plan
    model = Model.load()
    t_plan, q_plan, _, _ = posture_plan(model, duration=1.0, t_lean=0.4)
    t = np.arange(0, 1.1, 0.001)
    q = np.column_stack([np.interp(t, t_plan, q_plan[:, j]) for j in range(3)]) + 0.001 * np.sin(7 * t)[:, None]
    rng = np.random.default_rng(3)
    loads = np.column_stack([20 + 5 * np.sin(3 * t), 25 + rng.normal(0, 1, t.size)])
    sim = SimpleNamespace(t=t, q=q, fsr_loads=loads)
    run = write_sim_run(tmp_path / "mj", sim, (t_plan, q_plan))
    k = np.arange(0, t.size, 2)                        # the log's lines: every 2 ms of the 1 kHz simulation
    enc = read_encoders(run["encoders"])
    theta = np.degrees(np.diff(np.c_[np.zeros(k.size), q[k]], axis=1))     # relative angles, the servos'
    # data README: ankle pitch = -209 theta1, knee = -209 theta2, hip pitch = +209 theta3 (columns 5, 4, 3)
    assert np.abs(enc[:, [4, 3, 2]] - theta * 209 * np.array([-1, -1, 1])).max() <= 0.5 + 1e-6
    s = read_sensors(run["sensors"])
    for i in (0, 137, 549):
        f, b = loads[k[i]]
        per = np.array([f / 4, f / 4, b / 4, b / 4])
        assert np.array_equal(s.fsr_right[i], np.rint(raw_from_loads(load_calibration("right"), per)))
        assert np.array_equal(s.fsr_left[i], np.rint(raw_from_loads(load_calibration("left"), per)))


# --- simulated runs: round trip and known truth ----------------------------------------------------------------

#: the simulated pendulum (not Table I: the fit starts elsewhere; m2 off its 0.5 kg bound)
TRUTH = {"m": [0.70, 0.75, 3.45605], "l": [0.170, 0.255, 0.260]}
#: two plans: the default lean, and a shorter one ending tilted forward
PLANS = ({"lean": 0.25, "t_lean": 1.2, "duration": 3.0}, {"lean": 0.25, "t_lean": 1.2, "duration": 2.6, "tilt": 0.05})


@pytest.fixture(scope="module")
def sil_runs(tmp_path_factory):
    """Two SIL stand-ups of the truth (noise-free sensors: the quantisation is the only error the logs
    add), written as run folders."""
    from hoap3.export import template_sequence
    from hoap3.sil import run_sil, write_sil_run
    from sim.plans import posture_plan
    model, robot = Model.load(), load_robot()
    p = model.pack({"g": robot.g, "h": robot.ankle_height, **TRUTH})
    root = tmp_path_factory.mktemp("sil")
    out = []
    for i, plan in enumerate(PLANS):
        t, q, qd, qdd = posture_plan(model, **plan)
        sil = run_sil(t, q, qd, qdd, p, robot.torque_limits(model, "peak"), robot.support, plan["t_lean"] + 0.2,
                      template_sequence(robot).joints[0], model=model, settle_s=0.1, encoder_noise=0,
                      fsr_noise=0.0)
        run = write_sil_run(root / f"plan{i}", sil, meta={"params": p, "plan": plan})
        out.append((sil, run))
    return model, robot, p, out


def _zmp_quantisation_bound(left, right, combine="force_weighted"):
    """Per sample, how far the combined ZMP [m] can move when each of the 8 raw values moves by up to half
    a count (rounding): first-order term 0.5 sum |dy/ds_i| plus the second-order term 1/8 sum |d2y/ds_i ds_j|,
    both by central differences of the calibration (hoap3.fsr.foot_zmp, combine_feet)."""
    raw = np.hstack([right, left]).astype(float)

    def y(r):
        zr = foot_zmp(r[:, :4], load_calibration("right"))
        zl = foot_zmp(r[:, 4:], load_calibration("left"))
        return combine_feet(zl, zr, mode=combine).y

    h = 0.5
    J, H = [], 0.0
    for i in range(8):
        e = np.zeros(8)
        e[i] = h
        J.append((y(raw + e) - y(raw - e)) / (2 * h))
        for j in range(8):
            f = np.zeros(8)
            f[j] = h
            H = H + np.abs((y(raw + e + f) - y(raw + e - f) - y(raw - e + f) + y(raw - e - f)) / (4 * h * h))
    return 0.5 * np.sum(np.abs(J), axis=0) + 0.125 * H


def test_sil_run_round_trip_within_the_quantisation(sil_runs):
    """A SIL run written as HOAP-3 logs and read back (find_run + load_run) gives the plant's angles within
    half an encoder count per joint (summed along the chain: the angles are absolute) and the plant's ZMP
    within what rounding the raw FSR values to integers can move it (bound computed per sample from the
    calibration's derivatives); the sequence holds the controller's commands exactly."""
    model, robot, p, runs = sil_runs
    sil, run = runs[0]
    data = load_run(run.folder, angles="encoders")
    k = np.arange(0, sil.t.size, 2)
    assert data.t.size == k.size and np.allclose(data.t, sil.t[k] - sil.t[0])
    half = 0.5 / 209 * np.pi / 180 * np.arange(1, 4)            # 0.5, 1.0, 1.5 counts' worth per absolute angle
    err = np.abs(data.q - sil.q[k])
    assert np.all(err <= half + 1e-12), err.max(axis=0)
    assert err.max() > 0.2 * half[0]                              # the quantisation is there (not the plant itself)
    cmd = load_run(run.folder, angles="commanded")
    assert np.array_equal(np.rint(np.degrees(np.diff(np.c_[np.zeros(k.size), cmd.q], axis=1)) * 209).astype(int)[:, 0],
                          -sil.commands[k][:, 4])             # ankle pitch: theta1 = -DH (column 5)
    # the plant's ZMP where the sensors can see it (inside the +-2 cm calibration slack of the sole)
    seen = (sil.zmp[k] > robot.support[0] - 0.02) & (sil.zmp[k] < robot.support[1] + 0.02)
    bound = _zmp_quantisation_bound(left=sil.fsr_left_raw[k], right=sil.fsr_right_raw[k])
    unrounded = combine_feet(foot_zmp(sil.fsr_left_raw[k], load_calibration("left")),
                             foot_zmp(sil.fsr_right_raw[k], load_calibration("right"))).y
    assert np.array_equal(np.isfinite(data.zmp), np.isfinite(unrounded))   # the same samples carry no force
    seen &= np.isfinite(unrounded)
    dz = np.abs(data.zmp - sil.zmp[k])
    assert seen.sum() > 0.7 * k.size
    assert np.all(dz[seen] <= bound[seen] + 1e-9), (dz[seen] - bound[seen]).max()
    assert 1e-5 < np.median(bound[seen]) < 1e-3                  # the bound is a fraction of a mm, not vacuous


def _standard_errors(data_list, theta, fit_rmse, model):
    """What the identifiability analysis predicts for a least-squares fit with the mass scale fixed: the
    linearised covariance (J^T J)^-1 sigma^2 on the plane sum(m) = const (J: the model ZMP's Jacobian
    in theta by central differences of hoap3.identify.predict, sigma: the fit's RMSE), with the sample
    count reduced to the effective one of the residual's autocorrelation (the residual is smooth, not
    white: the differentiation filter's and the quantisation's)."""
    from hoap3.identify import fit_names, predict
    names = fit_names(model)
    J, res, k_eff = [], [], 0.0
    for d in data_list:
        w = d.window & np.isfinite(d.zmp)
        cols = []
        for j in range(theta.size):
            h = 1e-6 * max(abs(theta[j]), 1e-2)
            a, b = theta.copy(), theta.copy()
            a[j] += h
            b[j] -= h
            cols.append((predict(d, a, model=model)[w] - predict(d, b, model=model)[w]) / (2 * h))
        J.append(np.column_stack(cols))
        r = predict(d, theta, model=model)[w] - d.zmp[w]
        rho = [np.corrcoef(r[:-lag], r[lag:])[0, 1] for lag in range(1, 200)]
        n = next((i for i, v in enumerate(rho) if v < 0.05), len(rho))
        k_eff += w.sum() / (1 + 2 * sum(rho[:n]))
        res.append(r)
    J = np.vstack(J)
    masses = np.array([n.startswith("m_") for n in names], dtype=float)
    B = np.linalg.svd(masses[None, :])[2][1:].T                  # basis of the plane sum(m) = const
    C = B @ np.linalg.inv((J @ B).T @ (J @ B)) @ B.T
    return fit_rmse * np.sqrt(np.diag(C) * J.shape[0] / k_eff)


def test_known_truth_recovered_from_two_simulated_runs_within_the_predicted_errors(sil_runs, monkeypatch):
    """The pendulum identified from two SIL runs of different plans (their logs read like a real run's,
    measured angles: in the SIL they are the plant's within the quantisation), the mass scale fixed to
    the truth's and the fit started far from it: every parameter within 3 predicted standard errors of
    the truth, where the start was more than 3 away for several; the fit's RMSE no worse than the
    truth's."""
    from hoap3 import identify
    from hoap3.identify import fit_names, identify_lsq, rmse
    # CasADi's virtual machine, not a compiled build of the problem: the same numbers, 0.9 s instead of 14 s cold
    monkeypatch.setattr(identify, "COMPILED", False)
    model, robot, p, runs = sil_runs
    # a 0.05 s differentiation window: the SIL's servos move the links with content the default 0.1 s
    # smooths away (with it the fit is biased: m1 3.7 predicted errors off; 0.05 s: within 2)
    data = load_runs([run.folder for _, run in runs], angles="encoders", diff_window_s=0.05)
    assert [d.description["run"] for d in data] == ["plan0", "plan1"]
    truth = np.array([p[model.index(n)] for n in fit_names(model)])
    total = float(np.sum(model.masses(p)))
    start = np.array([0.12, 0.30, 0.27, 1.6, 1.2, total - 2.8])
    res = identify_lsq(data, theta0=start, total_mass=total, model=model)      # the joint fit over the runs
    assert res.success
    se = _standard_errors(data, res.theta, res.rmse, model)
    assert np.all(np.abs(res.theta - truth) <= 3 * se), ((res.theta - truth) / se).round(2)
    # the tool's own identifiability analysis predicts the same errors (CasADi's Jacobian, not the
    # differences above; its standard errors without the bounds: m1 and m2 end on mass_min here), and
    # the truth lies within 3 of its standard errors too
    from hoap3.identify import identifiability, labels
    info = identifiability(data, res.theta, model=model, total_mass=total)
    se_tool = np.array([info["intervals"][lab]["se_unconstrained"] for lab in labels(model)])
    np.testing.assert_allclose(se_tool, se, rtol=0.25)
    assert np.all(np.abs(res.theta - truth) <= 3 * se_tool), ((res.theta - truth) / se_tool).round(2)
    assert np.sum(np.abs(start - truth) > 3 * se) >= 3               # the start was not already the answer
    assert res.rmse <= rmse(data, truth, model=model) + 1e-9


def test_differing_zmp_files_are_refused_and_can_be_left_out(shared, tmp_path):
    """A second left-foot ZMP file with other values: refused naming both and the option; zmp=False reads
    the run without ZMP files (they are optional), zmp=(left, None) with the chosen left one only."""
    d = _flat(shared, tmp_path / "run")
    shutil.copyfile(d / "ZMP_left_leg", d / "zmp_left_v2")
    _edit(d / "zmp_left_v2", lambda ls: _set(ls, 5, 1, "-30.5", sep=" "))
    with pytest.raises(HoapFileError, match=r"ZMP_left_leg and .*zmp_left_v2 are both the left foot's ZMP file and hold "
                                            r"different data; pick one with zmp=\(LEFT, RIGHT\)"):
        find_run(d)
    assert set(find_run(d, zmp=False).paths) == {"sequence", "encoders", "sensors"}
    run = find_run(d, zmp=(d / "ZMP_left_leg", None))
    assert run["zmp_left"] == d / "ZMP_left_leg" and "zmp_right" not in run.paths


def test_a_symlinked_subfolder_is_not_searched(shared, tmp_path):
    """A link in the run folder to a folder elsewhere (here: one holding another run's sensor log) is
    not part of the run: its files are not candidates (they were: 'both a readsensors raw log')."""
    d = _flat(shared, tmp_path / "run", {})
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    raw = (d / "readsensors.csv").read_bytes()
    (elsewhere / "x").write_bytes(raw[: len(raw) // 2])             # a different sensor log
    (d / "extra ü.csv").symlink_to(elsewhere, target_is_directory=True)
    run = find_run(d)
    assert run["sensors"] == d / "readsensors.csv"


def test_a_given_file_that_is_no_log_says_so_in_words(tmp_path):
    """--sensors naming an empty file: 'it is not one (empty)' (was 'but it holds empty')."""
    d = tmp_path / "run"
    d.mkdir()
    (d / "empty.csv").write_text("")
    with pytest.raises(HoapFileError, match=r"empty.csv: given as .*, but it is not one \(empty\)"):
        find_run(d, sensors=d / "empty.csv")
