"""HOAP-3 sequence export: layout, round trip, refusals."""
import numpy as np
import pytest

from hoap3.export import ExportError, template_sequence, trajectory_to_sequence
from hoap3.files import read_sequence, write_sequence
from conftest import need_shared


def test_export_of_the_recorded_run_reproduces_levantate_byte_for_byte(tmp_path):
    src = need_shared() / "data" / "hoap3" / "identification" / "levantate.csv"
    seq = read_sequence(src)
    out = tmp_path / "x.csv"
    write_sequence(out, trajectory_to_sequence(seq.t, seq.q, template=template_sequence(path=src)))
    assert out.read_text() == src.read_text()


def test_builtin_template_is_the_recorded_first_line():
    src = need_shared() / "data" / "hoap3" / "identification" / "levantate.csv"
    rec, builtin = read_sequence(src), template_sequence()
    assert np.array_equal(builtin.joints[0], rec.joints[0]) and builtin.flags[0] == rec.flags[0]


def test_round_trip_within_one_count(tmp_path, rng):
    t = np.linspace(0, 2, 401)
    q = np.column_stack([0.48 + 0.05 * np.sin(t), -0.93 + 0.3 * t, 0.2 - 0.1 * t])
    out = tmp_path / "seq.csv"
    write_sequence(out, trajectory_to_sequence(t, q, period_ms=5))
    back = read_sequence(out)
    assert np.all(back.period == 0.005)
    qi = np.column_stack([np.interp(back.t, t, q[:, j]) for j in range(3)])
    assert np.max(np.abs(back.q - qi)) <= 1.5 * np.radians(1 / 209) * 2
    assert np.array_equal(back.joints[:, 12:15], -back.joints[:, 2:5])      # left leg mirrored


def test_refusals_name_joint_time_and_value():
    t = np.linspace(0, 1, 101)
    q = np.column_stack([0.48 + 0 * t, -0.93 + 0 * t, 0.2 + 0 * t])
    bad = q.copy()
    bad[60:, 2] = bad[60:, 1] + np.radians(85)       # hip 85 deg > 81
    with pytest.raises(ExportError, match=r"hip pitch at t = 0\.[56]\d\d s: \+8[45]\.\d+ deg is outside"):
        trajectory_to_sequence(t, bad)
    fast = q.copy()
    fast[:, 0] = 0.48 + 0.2 * t                       # 11.5 deg/s: 0.023 deg per 2 ms line is fine
    trajectory_to_sequence(t, fast)
    tf = np.linspace(0, 1, 1001)
    jump = np.column_stack([0.48 + 0 * tf, -0.93 + 0 * tf, 0.2 + 0 * tf])
    jump[501:, 0] += np.radians(3)                    # 3 deg within 1 ms
    with pytest.raises(ExportError, match=r"(knee|ankle pitch) at t = 0.50. s: a step of [123]\.\d+ deg in one 2 ms line"):
        trajectory_to_sequence(tf, jump)
    with pytest.raises(ExportError, match="line period 0 ms"):
        trajectory_to_sequence(t, q, period_ms=0)
