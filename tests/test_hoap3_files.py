"""HOAP-3 readers, writers and the foot-sensor ZMP, on the real recordings of ../shared/data/hoap3."""
import numpy as np
import pytest

from hoap3.files import (HoapFileError, counts_to_q, q_to_counts, read_encoders, read_sensors, read_sequence,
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
    with pytest.raises(HoapFileError, match="not a text file"):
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
        with pytest.raises(HoapFileError, match=f"is a directory, not a {what} file"):
            reader(tmp_path)
    (tmp_path / "nul.csv").write_bytes(b"2,2,\x00\x00\n")
    with pytest.raises(HoapFileError, match=r"nul.csv:1: \d+ columns"):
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
    bad = {"nan period": (Sequence(np.array([0.002, np.nan]), ok.mode, ok.joints), "line 2: period nan s"),
           "zero period": (Sequence(np.array([0.0, 0.002]), ok.mode, ok.joints), "line 1: period 0 s"),
           "float joints": (Sequence(ok.period, ok.mode, ok.joints + 0.5), "joint counts must be 32-bit integers"),
           "short": (Sequence(ok.period, ok.mode, ok.joints[:, :22]), r"joints \(K, 23\)"),
           "flags": (Sequence(ok.period, ok.mode, ok.joints, flags=[["R"], ["7"]]), r"line 2: flags \['7'\]")}
    for name, (seq, msg) in bad.items():
        with pytest.raises(HoapFileError, match=msg):
            write_sequence(tmp_path / "ok.csv", seq)
    assert (tmp_path / "ok.csv").read_bytes() == (_LINE + "\n" + _LINE + "\n").encode()    # untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.csv"]                        # no temp file left
