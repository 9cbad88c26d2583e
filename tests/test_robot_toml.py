"""robot.toml read by hoap3.load_robot: every bad entry is a ValueError naming the file, table and key
(never a KeyError or a silently wrong number)."""
import re

import numpy as np
import pytest

from derive import Model
from hoap3 import load_robot
from hoap3.robot import ROBOT_TOML

TEXT = ROBOT_TOML.read_text()


def _edited(tmp_path, old, new, count=1):
    assert old in TEXT, old
    p = tmp_path / "robot.toml"
    p.write_text(TEXT.replace(old, new, count))
    return p


def _line(key):
    m = re.search(rf"^{re.escape(key)}\s*=.*$", TEXT, flags=re.M)
    assert m, key
    return m.group(0)


def test_the_shipped_file_gives_the_manuals_numbers():
    r = load_robot()
    # robot.toml [foot], [gravity], [torque] (manual tables quoted there)
    assert r.g == pytest.approx(9.80665)
    assert r.support[0] < 0 < r.support[1]
    assert np.all(r.torque_limit_peak > 0)


@pytest.mark.parametrize("key, value, field", [
    ("ankle_height_m", None, r"\[foot\] ankle_height_m"),
    ("g_m_s2", None, r"\[gravity\] g_m_s2"),
    ("g_m_s2", '"9.81"', r"\[gravity\] g_m_s2 = '9.81'"),
    ("ankle_height_m", "true", r"\[foot\] ankle_height_m = True"),
    ("ankle_height_m", "nan", r"\[foot\] ankle_height_m = nan"),
    ("legs", '"two"', r"\[torque\] legs = 'two'"),
])
def test_a_missing_or_non_numeric_entry_names_table_and_key(tmp_path, key, value, field):
    line = _line(key)
    p = _edited(tmp_path, line + "\n", "\n" if value is None else f"{key} = {value}\n")
    with pytest.raises(ValueError, match=field) as exc:
        load_robot(p)
    assert str(p) in str(exc.value)


def test_a_torque_given_as_a_string_is_named(tmp_path):
    key = next(m.group(1) for m in re.finditer(r"^(\w+_peak_Nm)\s*=", TEXT, flags=re.M))
    p = _edited(tmp_path, _line(key), f'{key} = "3 N m"')
    with pytest.raises(ValueError, match=rf"\[torque\] {key} = '3 N m': need a number"):
        load_robot(p)


def test_a_boolean_mass_is_not_one_kilogram(tmp_path):
    t = load_robot().raw["models"]["fatip3"]["table1"]
    old = "m = [" + ", ".join(str(v) for v in t["m"]) + "]"
    if old not in TEXT:
        pytest.skip("table1 masses are not written on one line in robot.toml")
    p = _edited(tmp_path, old, "m = [true, " + ", ".join(str(v) for v in t["m"][1:]) + "]")
    with pytest.raises(ValueError, match=r"\[models.fatip3.table1\] m = .*True is not a number"):
        load_robot(p).model_params(Model.load("fatip3"), "table1")


def test_two_model_joints_on_one_hoap3_joint_are_refused(tmp_path):
    p = _edited(tmp_path, _line("knee"), 'knee = "hip_pitch"')
    with pytest.raises(ValueError, match=r"\[sagittal\]: (knee and hip|hip and knee) are both mapped to HOAP-3's 'hip_pitch'"):
        load_robot(p)


def test_invalid_toml_names_the_file_and_line(tmp_path):
    p = tmp_path / "robot.toml"
    p.write_text(TEXT + "\n[foot\n")
    with pytest.raises(ValueError, match=r"robot.toml: not valid TOML: .*line"):
        load_robot(p)
