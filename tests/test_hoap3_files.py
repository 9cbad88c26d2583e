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
    # README says -0.5 deg for q3 on the last line; the counts (3537, 9465, -5786) give -0.68
    assert np.degrees(seq.q[-1]) == pytest.approx([27.7, -17.6, -0.68], abs=0.05)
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
        assert out.read_text().split() == src.read_text().split()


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
