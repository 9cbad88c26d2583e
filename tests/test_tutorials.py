"""The tutorials of docs/tutorials are executable scripts: run each as a user would."""
import os
import subprocess
import sys


from conftest import ROOT

TUT = ROOT / "docs" / "tutorials"


def run(script, *args):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, str(TUT / script), *map(str, args)], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=600)


def test_tutorial_1_change_the_model(tmp_path):
    proc = run("01_change_model.py", tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "C and CasADi agree" in proc.stdout
    assert (tmp_path / "chain4i" / "chain4i.h").is_file() and (tmp_path / "CMakeLists.txt").is_file()


def test_tutorial_2_own_ocp(tmp_path):
    proc = run("02_custom_ocp.py", tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "Solve_Succeeded" in proc.stdout and "refused: infeasible" in proc.stdout
    assert (tmp_path / "rewards.png").is_file() and (tmp_path / "zmp.png").is_file()


def test_tutorial_3_firmware_build(tmp_path):
    proc = run("03_embed_in_firmware.py", tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "state 2 (done)" in proc.stdout and (tmp_path / "firmware").is_file()


def test_tutorial_4_check_in_mujoco_and_replan(tmp_path):
    import pytest
    pytest.importorskip("mujoco", reason="MuJoCo is the optional extra [sim] (installed with [test])")
    proc = run("04_check_in_mujoco.py", tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "MuJoCo: stood up" in proc.stdout and "chair +1 cm, nominal plan: FAILED" in proc.stdout
    assert "chair +1 cm, re-planned: stood up" in proc.stdout and (tmp_path / "mujoco.png").is_file()


def test_api_reference_is_up_to_date_and_complete():
    proc = subprocess.run([sys.executable, str(ROOT / "docs" / "make_api.py"), "--check"], capture_output=True,
                          text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout
    text = (ROOT / "docs" / "api.md").read_text()
    assert "(no docstring)" not in text and "### `solve_baseline(" in text
