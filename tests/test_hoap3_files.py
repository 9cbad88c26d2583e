"""HOAP-3 readers, writers and the foot-sensor ZMP, on the real recordings of ../shared/data/hoap3."""
import re

import numpy as np
import pytest

from hoap3.files import (JOINTS, HoapFileError, counts_to_q, q_to_counts, read_encoders, read_sensors, read_sequence,
                         read_zmp_file, write_sequence)
from hoap3.fsr import combine_feet, foot_zmp, load_calibration
from hoap3 import load_robot
from conftest import need_shared


@pytest.fixture(scope="module")
def data():
    return need_shared() / "data" / "hoap3"


def test_sequence_angles_match_the_data_readme(data):
    seq = read_sequence(data / "identification" / "levantate.csv")
    assert seq.joints.shape == (1487, 23) and seq.separator == ","
    assert np.allclose(seq.period, 0.002) and seq.t[-1] == pytest.approx(2.972)
    assert np.degrees(seq.q[0]) == pytest.approx([27.5, -53.3, 11.5], abs=0.05)
    # The last line by hand, from its raw text and the README's formulas q1 = -c7 k, q2 = (-c6 - c7) k,
    # q3 = (c5 - c6 - c7) k, k = pi/180/209: the counts c5, c6, c7 = 3537, 9465, -5786 give
    # q = (5786, -3679, -142) / 209 deg = (27.68, -17.60, -0.68) deg.  The README's "-0.5" for q3 does
    # not follow from its own formula and counts (a rounding slip there); its 27.7 and -17.6 do.
    last = (data / "identification" / "levantate.csv").read_text().splitlines()[-1].split(",")
    c5, c6, c7 = (int(v) for v in last[4:7])
    assert (c5, c6, c7) == (3537, 9465, -5786)
    assert np.degrees(seq.q[-1]) == pytest.approx(np.array([5786, -3679, -142]) / 209, rel=1e-12)
    assert np.degrees(seq.q[-1][:2]) == pytest.approx([27.7, -17.6], abs=0.05)
    assert abs(np.degrees(seq.q[-1][2]) - (-0.5)) > 0.15            # the README's q3 figure is off
    assert seq.q[-1] == pytest.approx(np.array([-c7, -c6 - c7, c5 - c6 - c7]) * np.pi / 180 / 209, rel=1e-12)
    semi = read_sequence(data / "identification" / "levantate_sinRs.csv")
    assert semi.separator == ";" and np.array_equal(semi.joints, seq.joints)
    assert seq.flags[0] == ["R"] * 4 and semi.flags[0] == []


def test_relative_angles_are_minus_dh_and_within_limits(data):
    seq = read_sequence(data / "identification" / "levantate.csv")
    robot = load_robot()
    theta = np.column_stack([seq.q[:, 0], np.diff(seq.q, axis=1)])
    assert np.all(theta >= robot.theta_limits[:, 0]) and np.all(theta <= robot.theta_limits[:, 1])
    knee_dh = seq.joints[0, 3] / 209.0          # right knee counts = +209 x DH
    assert np.degrees(theta[0, 1]) == pytest.approx(-knee_dh, abs=1e-9)
    # the left leg mirrors the right
    assert np.array_equal(seq.joints[:, 12:15], -seq.joints[:, 2:5])


def test_write_sequence_reproduces_both_files_byte_for_byte(data, tmp_path):
    for name in ("levantate.csv", "levantate_sinRs.csv"):
        src = data / "identification" / name
        out = tmp_path / name
        write_sequence(out, read_sequence(src))
        assert out.read_bytes() == src.read_bytes()


def test_angles_counts_round_trip_within_one_count(data, rng):
    seq = read_sequence(data / "identification" / "levantate.csv")
    counts = seq.joints[:, [2, 3, 4]]
    assert np.array_equal(q_to_counts(seq.q), counts)
    q = rng.uniform(-0.6, 0.6, (500, 3))
    back = counts_to_q(*q_to_counts(q).T)
    assert np.max(np.abs(back - q)) <= np.radians(1 / 209) * 1.5


def test_encoders_follow_the_commands(data):
    enc = read_encoders(data / "standup_levantate" / "readsequence.csv")
    seq = read_sequence(data / "identification" / "levantate.csv")
    assert enc.shape == (1487, 23)
    lag = np.abs(enc[:, [2, 3, 4]] - seq.joints[:, [2, 3, 4]])
    assert np.median(lag) < 209 * 0.5 and lag.max() < 209 * 5


def test_foot_zmp_reproduces_the_recorded_zmp_files(data):
    sensors = read_sensors(data / "standup_levantate" / "readsensors.csv")
    for foot, raw in (("left", sensors.fsr_left), ("right", sensors.fsr_right)):
        ref = read_zmp_file(data / "identification" / f"ZMP_{foot}_leg")
        z = foot_zmp(raw, load_calibration(foot))
        assert np.all(z.valid)                      # the run never drops below the threshold
        assert np.max(np.abs(z.x * 1e3 - ref[:, 0])) < 1e-3
        assert np.max(np.abs(z.y * 1e3 - ref[:, 1])) < 1e-3
        assert np.max(np.abs(z.force - ref[:, 2])) < 1e-3


def test_threshold_and_combination_modes():
    cal = load_calibration("left")
    raw = np.array([[600, 500, 600, 500], [240, 230, 240, 236]])
    z = foot_zmp(raw, cal)
    assert z.force[1] < cal.threshold and np.isnan(z.y[1]) and np.isfinite(z.y[0])
    from hoap3.fsr import FootZMP
    left = FootZMP(np.array([0.0, 0.0]), np.array([0.01, np.nan]), np.array([30.0, 2.0]))
    right = FootZMP(np.array([0.0, 0.0]), np.array([0.04, 0.02]), np.array([10.0, 20.0]))
    w = combine_feet(left, right)
    assert w.y[0] == pytest.approx((30 * 0.01 + 10 * 0.04) / 40) and w.y[1] == pytest.approx(0.02)
    m = combine_feet(left, right, "mean")
    assert m.y[0] == pytest.approx(0.025) and np.isnan(m.y[1])
    with pytest.raises(ValueError, match="mode = 'median'"):
        combine_feet(left, right, "median")


@pytest.mark.parametrize("content, msg", [
    ("2,2," + ",".join(["0"] * 22) + "\n", "sequence.csv:1: 24 columns"),
    ("2,2," + ",".join(["0"] * 23) + "\n2,2," + ",".join(["0"] * 22) + ",x\n", "sequence.csv:2: column 25 = 'x'"),
    ("2,2,0,0,0,30000," + ",".join(["0"] * 19) + "\n", "sequence.csv:1: r_knee = 30000 counts is 143.5 deg"),
    ("0,2," + ",".join(["0"] * 23) + "\n", "sequence.csv:1: period 0 ms"),
    ("", "empty sequence file"),
    ("2,2," + ",".join(["0"] * 23) + ",R,7\n", "trailing fields"),
])
def test_malformed_sequence_files_name_file_and_line(tmp_path, content, msg):
    path = tmp_path / "sequence.csv"
    path.write_text(content)
    with pytest.raises(HoapFileError, match=msg):
        read_sequence(path)


def test_other_bad_files(tmp_path):
    with pytest.raises(HoapFileError, match="no such sequence file"):
        read_sequence(tmp_path / "nope.csv")
    (tmp_path / "enc.csv").write_text(",".join(["0"] * 22) + "\n")
    with pytest.raises(HoapFileError, match="enc.csv:1: 22 columns"):
        read_encoders(tmp_path / "enc.csv")
    (tmp_path / "zmp").write_text("1 2\n3 4\n")
    with pytest.raises(HoapFileError, match="2 columns"):
        read_zmp_file(tmp_path / "zmp")
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00\x01")
    with pytest.raises(HoapFileError, match="bin.csv: not a UTF-8 text file .UTF-16"):
        read_sensors(tmp_path / "bin.csv")


# --- bad logs a user may hand in (issue 12) --------------------------------------------------------------
_LINE = "2,2," + ",".join(["0"] * 23)


def test_huge_integers_directories_and_unreadable_logs(tmp_path):
    for big, col in ((2**31, 5), (10**30, 5), (-(2**31) - 1, 5)):
        (tmp_path / "seq.csv").write_text(_LINE + "\n" + f"2,2,0,0,{big}," + ",".join(["0"] * 20) + "\n")
        with pytest.raises(HoapFileError, match=f"seq.csv:2: column {col} = {big} does not fit the robot's 32-bit"):
            read_sequence(tmp_path / "seq.csv")
    for reader, what in ((read_sequence, "sequence"), (read_encoders, "encoder log"), (read_sensors, "sensor log"),
                         (read_zmp_file, "ZMP")):
        with pytest.raises(HoapFileError, match=f"is a folder, not an? {what} file"):
            reader(tmp_path)
    (tmp_path / "nul.csv").write_bytes(b"2,2,\x00\x00\n")
    with pytest.raises(HoapFileError, match=r"nul.csv: not a UTF-8 text file \(binary: a NUL byte at line 1, byte offset 4\)"):
        read_sequence(tmp_path / "nul.csv")


def test_raw_fsr_outside_the_converter_range_is_refused(tmp_path):
    good = ",".join(["300"] * 25)
    bad = good.split(",")
    bad[7] = "-99999999"                                   # column 8: left foot CH1
    (tmp_path / "s.csv").write_text(good + "\n" + ",".join(bad) + "\n")
    with pytest.raises(HoapFileError, match=r"s.csv:2: column 8 \(left FSR CH1\) = -99999999 is not a raw sensor"):
        read_sensors(tmp_path / "s.csv")
    bad[7] = "4096"
    (tmp_path / "s.csv").write_text(",".join(bad) + "\n")
    with pytest.raises(HoapFileError, match=r"s.csv:1: column 8 \(left FSR CH1\) = 4096"):
        read_sensors(tmp_path / "s.csv")
    bad[7], bad[3], bad[12] = "4095", "0", "-99999999"       # range ends accepted; column 13 is not an FSR
    (tmp_path / "s.csv").write_text(",".join(bad) + "\n")
    log = read_sensors(tmp_path / "s.csv")
    assert log.fsr_left[0, 1] == 4095 and log.fsr_right[0, 3] == 0 and log.accel[0, 0] == -99999999


@pytest.mark.parametrize("line, msg", [
    ("1.0 nan 17.0", r"z:2: column 2 \(y_mm\) = 'nan' is not a ZMP value"),
    ("1.0 -38.0 1e308", r"z:2: column 3 \(force\) = '1e308' is not a ZMP value"),
    ("inf -38.0 17.0", r"z:2: column 1 \(x_mm\) = 'inf'"),
    ("1.0 -38.0 x", r"z:2: column 3 \(force\) = 'x'"),
    ("1.0 -38.0", "z:2: 2 columns, a ZMP file has 3"),
])
def test_zmp_files_with_non_numbers_are_refused(tmp_path, line, msg):
    (tmp_path / "z").write_text("-0.65 -38.42 17.68\n" + line + "\n")
    with pytest.raises(HoapFileError, match=msg):
        read_zmp_file(tmp_path / "z")
    (tmp_path / "z").write_text("-0.65 -38.42 17.68\n\n-0.98  -38.29\t17.89\n")
    assert read_zmp_file(tmp_path / "z").tolist() == [[-0.65, -38.42, 17.68], [-0.98, -38.29, 17.89]]


def test_write_sequence_refuses_what_sendseq_cannot_play_and_leaves_no_file(tmp_path):
    from hoap3.files import Sequence
    ok = Sequence(np.full(2, 0.002), np.full(2, 2), np.zeros((2, 23), dtype=np.int64))
    write_sequence(tmp_path / "ok.csv", ok)
    assert (tmp_path / "ok.csv").read_bytes() == (_LINE + "\n" + _LINE + "\n").encode()
    bad = {"nan period": (Sequence(np.array([0.002, np.nan]), ok.mode, ok.joints), "line 2: period nan s is nan ms"),
           "zero period": (Sequence(np.array([0.0, 0.002]), ok.mode, ok.joints), "line 1: period 0 s is 0 ms"),
           "float joints": (Sequence(ok.period, ok.mode, ok.joints + 0.5), "joint counts must be 32-bit integers"),
           "short": (Sequence(ok.period, ok.mode, ok.joints[:, :22]), r"joints \(K, 23\)"),
           "flags": (Sequence(ok.period, ok.mode, ok.joints, flags=[["R"], ["7"]]), r"line 2: flags \['7'\]")}
    for name, (seq, msg) in bad.items():
        with pytest.raises(HoapFileError, match=msg):
            write_sequence(tmp_path / "ok.csv", seq)
    assert (tmp_path / "ok.csv").read_bytes() == (_LINE + "\n" + _LINE + "\n").encode()    # untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.csv"]                        # no temp file left


# --- edges of the readers, by hand (each pins a behaviour a plausible slip would change) -----------------
def _line(**cols):
    f = ["2", "2"] + ["0"] * 23
    for name, v in cols.items():
        f[2 + (int(name[1:]) if name.startswith("c") else JOINTS_INDEX[name])] = str(v)
    return ",".join(f)


JOINTS_INDEX = {n: i for i, n in enumerate(JOINTS)}


def test_counts_to_q_by_hand_for_scalars_and_arrays():
    # 209 counts of right ankle pitch = 1 deg DH, theta1 = -DH: q1 = -1 deg, and q2 = q3 = q1
    assert np.degrees(counts_to_q(0, 0, 209)) == pytest.approx([-1.0, -1.0, -1.0], abs=1e-12)
    assert counts_to_q(0, 0, 209).shape == (3,)
    assert np.degrees(counts_to_q([418], [209], [0])) == pytest.approx(np.array([[0.0, -1.0, 1.0]]), abs=1e-12)
    c = q_to_counts(np.radians([[-1.0, -1.0, -1.0]]))
    assert c.tolist() == [[0, 0, 209]] and np.issubdtype(c.dtype, np.integer)


def test_joint_ranges_are_the_manuals_to_the_count(tmp_path):
    p = tmp_path / "s.csv"
    ok = [_line(r_knee=-209), _line(r_knee=209 * 130), _line(l_knee=-209 * 130), _line(r_hip_pitch=209 * 82),
          _line(r_hip_pitch=-209 * 71), _line(r_ankle_pitch=-209 * 61), _line(r_arm1=209 * 200), _line(r_arm1=-209 * 200)]
    p.write_text("\n".join(ok) + "\n")
    assert read_sequence(p).joints.shape == (8, 23)
    for line, msg in [(_line(r_knee=-210), "r_knee = -210 counts is -1.0 deg, outside the joint range \\[-1, 130\\]"),
                      (_line(r_knee=209 * 130 + 1), "r_knee = 27171 counts is 130.0 deg"),
                      (_line(l_knee=-30000), "l_knee = -30000 counts is 143.5 deg"),
                      (_line(l_knee=30000), "l_knee = 30000 counts is -143.5 deg"),
                      (_line(r_hip_pitch=209 * 82 + 1), "r_hip_pitch = 17139 counts is -82.0 deg"),
                      (_line(r_arm1=209 * 200 + 1), "r_arm1 = 41801 counts is out of range"),
                      (_line(r_arm1=-209 * 200 - 1), "r_arm1 = -41801 counts is out of range")]:
        p.write_text(_LINE + "\n\n" + line + "\n" + line + "\n")             # reported: the first bad line, 3
        with pytest.raises(HoapFileError, match=f"s.csv:3: {msg}"):
            read_sequence(p)
    p.write_text(",".join(["0"] * 22 + ["41801"]) + "\n")
    with pytest.raises(HoapFileError, match="s.csv:1: aux25 = 41801 counts is out of range"):
        read_encoders(p)
    p.write_text(",".join(["0"] * 3 + ["-30000"] + ["0"] * 19) + "\n")
    with pytest.raises(HoapFileError, match="s.csv:1: r_knee = -30000 counts"):
        read_encoders(p)


def test_reader_details_by_hand(tmp_path, monkeypatch):
    p = tmp_path / "s.csv"
    p.write_text(_LINE + ",R,\n\n" + "1;3;" + ";".join(["0"] * 23) + ";r\n")   # trailing separator, blank line, ';'
    seq = read_sequence(p)
    assert seq.flags == [["R"], ["r"]] and seq.period.tolist() == [0.002, 0.001] and seq.mode.tolist() == [2, 3]
    assert seq.path == str(p) and seq.separator == ","
    p.write_text("1" + _LINE[1:] + "\n" + "0" + _LINE[1:] + "\n")        # 1 ms is fine, 0 ms is not
    with pytest.raises(HoapFileError, match="s.csv:2: period 0 ms; sendseq needs >= 1 ms per line"):
        read_sequence(p)
    p.write_text(_LINE[:-2] + "\n")
    with pytest.raises(HoapFileError, match="s.csv:1: 24 columns, a sequence line has 25 plus optional flags$"):
        read_sequence(p)
    p.write_text(",".join(["0"] * 23) + ",R\n")
    with pytest.raises(HoapFileError, match="s.csv:1: 24 columns, an encoder log line has 23$"):
        read_encoders(p)
    row = ["300"] * 25
    row[12], row[16] = str(-(2**31)), str(2**31 - 1)
    p.write_text(",".join(row) + "\n")
    log = read_sensors(p)
    assert log.accel[0].tolist() == [-(2**31), 300, 300] and log.gyro[0].tolist() == [300, 2**31 - 1, 300]
    assert log.path == str(p) and log.gyro.shape == (1, 3) and log.accel.shape == (1, 3)
    (tmp_path / "z").write_text("1e4 -1e4 0\n")
    assert read_zmp_file(tmp_path / "z").tolist() == [[1e4, -1e4, 0.0]]
    (tmp_path / "z").write_text("\n \n")
    with pytest.raises(HoapFileError, match="z: empty ZMP file"):
        read_zmp_file(tmp_path / "z")
    (tmp_path / "b.csv").write_bytes(b"2,2\xff")
    with pytest.raises(HoapFileError, match=r"b.csv: not a UTF-8 text file \(line 1, byte offset 3: b'\\xff' is not UTF-8\); expected a sequence file"):
        read_sequence(tmp_path / "b.csv")

    def deny(self):
        raise PermissionError(13, "Permission denied")
    monkeypatch.setattr(type(p), "read_bytes", deny)
    with pytest.raises(HoapFileError, match=r"s.csv: cannot be read \(Permission denied\)"):
        read_sensors(p)


def test_write_sequence_edges(tmp_path):
    from hoap3.files import Sequence
    z = np.zeros((1, 23), dtype=np.int64)
    p = tmp_path / "o.csv"
    write_sequence(p, Sequence(np.array([0.0006]), np.array([2**31 - 1]), z, flags=[["r"]], separator=";"))
    assert p.read_text() == "1;2147483647;" + ";".join(["0"] * 23) + ";r\n"
    write_sequence(p, Sequence(np.array([0.5]), np.array([2]), z))
    assert p.read_text() == "500,2," + ",".join(["0"] * 23) + "\n"
    write_sequence(p, Sequence(np.array([(2**31 - 1) / 1000]), np.array([2]), z))
    assert p.read_text().startswith("2147483647,2,")
    for seq, msg in [(Sequence(np.array([0.0005]), np.array([2]), z), "line 1: period 0.0005 s is 0 ms in whole ms"),
                     (Sequence(np.array([np.inf]), np.array([2]), z), "line 1: period inf s"),
                     (Sequence(np.array([2**31 / 1000]), np.array([2]), z), "line 1: period 2.14748e\\+06 s"),
                     (Sequence(np.array([[0.002]]), np.array([2]), z), r"got \(1, 1\), \(1,\), \(1, 23\)"),
                     (Sequence(np.array([0.002]), np.array([2.0]), z), "mode must be 32-bit integers"),
                     (Sequence(np.array([0.002]), np.array([2**31]), z), "mode must be 32-bit integers"),
                     (Sequence(np.array([0.002]), np.array([2]), z - 2**31), "joint counts must be 32-bit integers"),
                     (Sequence(np.array([0.002]), np.array([2]), z, separator="\t"), "separator '\\\\t': sendseq reads"),
                     (Sequence(np.array([0.002]), np.array([2]), z, flags=[["R"], ["R"]]), "2 lines of flags for 1 lines")]:
        with pytest.raises(HoapFileError, match=msg):
            write_sequence(p, seq)


def test_fsr_inverse_reproduces_each_channels_load_exactly():
    """raw_from_loads inverts the per-channel polynomials exactly (checked here with the README's
    formulas written out); raw_from_zmp gives raw values whose calibration (the README's F, x, y
    formulas written out) is the force and ZMP asked for, exactly: its loads' sum differs from F by
    the load linearisation's curvature (0.1..2.8 % at 15..40 N), which it corrects for."""
    from hoap3.fsr import raw_from_loads, raw_from_zmp
    for foot in ("left", "right"):
        cal = load_calibration(foot)
        loads = np.array([12.0, 3.5, 7.25, 0.8])
        s = raw_from_loads(cal, loads)
        assert np.all((s > 200) & (s < 1000))                          # the sensors' working range
        p = cal.a * s**2 + cal.b * s + cal.c
        q = cal.L[0] * p**3 + cal.L[1] * p**2 + cal.L[2] * p
        assert q * 0.00981 == pytest.approx(loads, rel=1e-9)
        s = raw_from_zmp(cal, 30.0, 0.004, 0.012)
        p = cal.a * s**2 + cal.b * s + cal.c
        q = cal.L[0] * p**3 + cal.L[1] * p**2 + cal.L[2] * p
        r = p.sum()
        F = (cal.L[0] * r**3 + cal.L[1] * r**2 + cal.L[2] * r) * 0.00981
        assert F == pytest.approx(30.0, rel=1e-9)
        assert (q[0] + q[2]) * 47.0 * 0.00981 / F - (18.5 if foot == "right" else 28.5) == pytest.approx(4.0, abs=1e-8)
        assert (q[0] + q[1]) * 83.0 * 0.00981 / F - 27.5 == pytest.approx(12.0, abs=1e-8)
        assert abs(q.sum() * 0.00981 - 30.0) > 1e-3          # not the plain load split (its F would be off)
        z = foot_zmp(s[None], cal)
        assert z.force[0] == pytest.approx(30.0, rel=1e-9) and z.y[0] * 1e3 == pytest.approx(12.0, abs=1e-8)
    right = load_calibration("right")
    with pytest.raises(ValueError, match="no raw FSR value gives load 1e\\+06 N on channel 0"):
        raw_from_loads(right, [1e6, 0, 0, 0])                      # beyond the linearisation's peak
    with pytest.raises(ValueError, match="no raw FSR value gives load 200 N on channel 1 .* never reaches 2300"):
        raw_from_loads(right, [0, 200, 0, 0])                      # beyond CH1's quadratic's peak


def test_foot_zmp_and_combination_edges_by_hand():
    from dataclasses import replace
    from hoap3.fsr import FootZMP, FSRCalibration
    with pytest.raises(ValueError, match=r"foot = 'middle': must be 'left' or 'right'"):
        load_calibration("middle")
    cal = load_calibration("left")
    for bad in (np.zeros((2, 3)), np.zeros(4), np.zeros((1, 2, 4))):
        with pytest.raises(ValueError, match=r"raw FSR values must be \(K, 4\), got " + re.escape(str(bad.shape))):
            foot_zmp(bad, cal)
    raw = np.array([[600, 500, 600, 500], [240, 230, 240, 236]])
    z = foot_zmp(raw.tolist(), cal)                                   # a list of ints is fine
    at = replace(cal, threshold=float(z.force[0]))                    # exactly at the threshold: valid
    z2 = foot_zmp(raw, at)
    assert np.isfinite(z2.x[0]) and np.isfinite(z2.y[0]) and np.isnan(z2.x[1]) and np.isnan(z2.y[1])
    # a hand-made calibration: p = s - 1 on CH0, 1 - s on CH1, 0 on CH2 and CH3, L = (0, 0, 1), kgf = 1:
    # raw (1, 1, 0, 0) gives p = 0 everywhere and (2, 2, 0, 0) p = (1, -1, 0, 0): F = 0, x and y are
    # not finite, without a floating-point error
    unit = FSRCalibration(np.zeros(4), np.array([1.0, -1.0, 0, 0]), np.array([-1.0, 1.0, 0, 0]), np.array([0, 0, 1.0]),
                          LX=0.047, LY=0.083, MX=0.0185, MY=0.0275, kgf=1.0, threshold=0.5)
    with np.errstate(all="raise"):
        z = foot_zmp(np.array([[1.0, 1.0, 0, 0], [3.0, 1.0, 0, 0], [3.0, 0.0, 0, 0], [2.0, 2.0, 0, 0]]), unit,
                     mask_below_threshold=False)
    assert z.force.tolist() == [0.0, 2.0, 3.0, 0.0]
    assert not np.any(np.isfinite([z.x[0], z.y[0], z.x[3], z.y[3]]))
    assert z.x[2] == pytest.approx(2 * 0.047 / 3 - 0.0185) and z.y[2] == pytest.approx(0.083 - 0.0275)
    # sample 2: q = (2, 0, 0, 0): x = 2 LX / 2 - MX, y = 2 LY / 2 - MY; sample 3: q = (2, 1, 0, 0) / F = 3
    assert z.x[1] == pytest.approx(0.047 - 0.0185) and z.y[1] == pytest.approx(0.083 - 0.0275)
    left = FootZMP(np.array([0.01, 0.0, np.nan]), np.array([0.02, np.nan, np.nan]), np.array([30.0, 2.0, 1.0]))
    right = FootZMP(np.array([-0.03, 0.005, np.nan]), np.array([0.06, 0.01, np.nan]), np.array([10.0, 20.0, 3.0]))
    with np.errstate(all="raise"):
        w = combine_feet(left, right)
        m = combine_feet(left, right, "mean")
    assert w.x[0] == pytest.approx((30 * 0.01 - 10 * 0.03) / 40) and w.y[0] == pytest.approx((30 * 0.02 + 10 * 0.06) / 40)
    assert w.x[1] == pytest.approx(0.005) and w.y[1] == pytest.approx(0.01)   # only the right foot carries
    assert np.isnan(w.x[2]) and np.isnan(w.y[2])                              # neither foot: undefined
    assert w.force.tolist() == [40.0, 22.0, 4.0] and m.force.tolist() == [40.0, 22.0, 4.0]
    assert m.x[0] == pytest.approx(-0.01) and m.y[0] == pytest.approx(0.04) and np.isnan(m.y[1])


def test_fsr_inverse_on_a_hand_made_calibration():
    """L = (0, 0, 1) and kgf = 1 make p = load; each channel's quadratic is then solved by hand:
    CH0 p = 2 s - 10 (linear): s = (4 + 10) / 2 = 7;  CH1 p = s^2: s = sqrt(0.125);
    CH2 p = -0.25 s^2 + 180 s: s = 360 +- 2 sqrt(180^2 - p), the root nearer 400 for p = 30000;
    CH3 p = s^2 - 700 s: s = 350 +- sqrt(350^2 + p), for p = -100000: 500 (nearer 400 than 200)."""
    from hoap3.fsr import FSRCalibration, raw_from_loads
    cal = FSRCalibration(np.array([0.0, 1.0, -0.25, 1.0]), np.array([2.0, 0.0, 180.0, -700.0]),
                         np.array([-10.0, 0.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]), LX=0.047, LY=0.083, MX=0.0185,
                         MY=0.0275, kgf=1.0, threshold=1.0)
    raw = raw_from_loads(cal, [4.0, 0.125, 30000.0, -100000.0])
    assert raw == pytest.approx([7.0, np.sqrt(0.125), 360 + np.sqrt(9600.0), 500.0], rel=1e-12)
    with pytest.raises(ValueError, match="load -0.1 N on channel 1 .* never reaches -0.1"):
        raw_from_loads(cal, [4.0, -0.1, 30000.0, -100000.0])                 # s^2 = -0.1: no root
    right = load_calibration("right")
    with pytest.raises(ValueError, match="no raw FSR value gives load 252 N on channel 0 \\(beyond the load "
                       "linearisation's range\\)"):
        raw_from_loads(right, [252.0, 0, 0, 0])                              # just past the peak, ~251.8 N
    with np.errstate(all="raise"), pytest.raises(ValueError, match="load 1e\\+200 N on channel 0"):
        raw_from_loads(right, [1e200, 0, 0, 0])                              # no floating-point error escapes
    from hoap3.fsr import FootZMP
    tiny = FootZMP(np.array([0.01]), np.array([0.02]), np.array([0.5]))     # a valid, lightly loaded foot
    none = FootZMP(np.array([np.nan]), np.array([np.nan]), np.array([0.1]))
    w = combine_feet(tiny, none)
    assert w.x[0] == pytest.approx(0.01) and w.y[0] == pytest.approx(0.02)


# --- the joint-to-servo mapping (robot.toml [sagittal], [servos.*]) -------------------------------------
def test_joints_to_q_and_back_by_hand():
    """The default model from the 23 columns: right ankle 4, knee 3, hip 2 at +209, +209, -209 counts per
    DH degree, theta = -DH; 209 counts of ankle pitch is q = -1 deg on every link; the left leg mirrored."""
    from hoap3.files import joints_to_q, q_to_joints
    j = np.zeros((2, 23), dtype=np.int64)
    j[0, 4] = 209
    j[1, [2, 3]] = [418, 209]
    assert np.degrees(joints_to_q(j)) == pytest.approx(np.array([[-1.0, -1.0, -1.0], [0.0, -1.0, 1.0]]), abs=1e-12)
    back = q_to_joints(np.radians([[-1.0, -1.0, -1.0], [0.0, -1.0, 1.0]]), template=np.arange(23))
    assert list(back[0, [2, 3, 4, 12, 13, 14]]) == [0, 0, 209, 0, 0, -209]
    assert list(back[1, [2, 3, 4, 12, 13, 14]]) == [418, 209, 0, -418, -209, 0]
    assert list(back[1, [0, 7, 20]]) == [0, 7, 20]                            # the template elsewhere
    with pytest.raises(ValueError, match=r"joints: shape \(22,\)"):
        joints_to_q(np.zeros(22))
    with pytest.raises(ValueError, match=r"q: shape \(1, 4\), need \(K, 3\) angles of model joints ankle, knee, hip"):
        q_to_joints(np.zeros((1, 4)))


def _robot_with(tmp_path, old, new):
    from hoap3.robot import ROBOT_TOML
    text = ROBOT_TOML.read_text()
    assert old in text
    path = tmp_path / "robot.toml"
    path.write_text(text.replace(old, new, 1))
    return load_robot(path)


def test_servo_offsets_and_unmirrored_legs_come_from_the_table(tmp_path):
    """A knee servo reading 100 counts at DH = 0 and a left knee not mirrored: the counts and the
    ranges follow, by hand."""
    from derive import Model
    from hoap3.files import q_to_joints
    robot = _robot_with(tmp_path, "columns = [3, 13]\ncounts_per_deg = 209.0\noffset_counts = 0\nmirrored = true",
                        "columns = [3, 13]\ncounts_per_deg = 209.0\noffset_counts = 100\nmirrored = false")
    sm = robot.servo_map(Model.load())
    assert list(sm.offset[:, 1]) == [100, 100] and list(sm.counts_per_deg[:, 1]) == [-209.0, -209.0]
    assert (sm.lo[0, 1], sm.hi[0, 1]) == (100 - 209, 100 + 130 * 209) == (sm.lo[1, 1], sm.hi[1, 1])
    j = q_to_joints(np.radians([[0.0, -2.0, -2.0]]), robot=robot)               # knee theta -2 deg: DH +2
    assert list(j[0, [3, 13]]) == [100 + 418, 100 + 418]
    assert np.degrees(sm.counts_to_q(j)) == pytest.approx(np.array([[0.0, -2.0, -2.0]]), abs=1e-12)


@pytest.mark.parametrize("old, new, match", [
    ("columns = [2, 12]", "columns = [2, 2]", r"\[servos\.hip_pitch\] columns = \[2, 2\]: need \[right, left\]"),
    ("columns = [2, 12]", "columns = [2, 23]", r"\[servos\.hip_pitch\] columns = \[2, 23\]: .* integers in 0\.\.22"),
    ("columns = [2, 12]", "columns = [3, 12]", r"\[servos\]: column 3 is driven by two joints"),
    ("counts_per_deg = -209.0", "counts_per_deg = 0.0", r"\[servos\.hip_pitch\] counts_per_deg = 0\.0: need a number"),
    ("counts_per_deg = -209.0", 'counts_per_deg = "-209"', r"\[servos\.hip_pitch\] counts_per_deg = '-209'"),
    ("offset_counts = 0\nmirrored = true\n\n[servos.knee]", "offset_counts = 0.5\nmirrored = true\n\n[servos.knee]",
     r"\[servos\.hip_pitch\] offset_counts = 0\.5: need an integer count"),
    ("offset_counts = 0\nmirrored = true\n\n[servos.knee]", 'offset_counts = 0\nmirrored = "yes"\n\n[servos.knee]',
     r"\[servos\.hip_pitch\] mirrored = 'yes': need true or false"),
    ("[servos.knee]", "[servos.knee_old]", r"\[servos\.knee\]: no servo table for HOAP-3 joint 'knee'"),
])
def test_servo_table_errors_name_the_table_and_key(tmp_path, old, new, match):
    from derive import Model
    with pytest.raises(ValueError, match=match):
        _robot_with(tmp_path, old, new).servo_map(Model.load())
