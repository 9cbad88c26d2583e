"""The command line: exit codes and messages a script can rely on."""
import subprocess
import sys

from conftest import ROOT


def standup(*args):
    return subprocess.run([sys.executable, "-m", "standup.cli", *args], capture_output=True, text=True, cwd=ROOT)


def test_run_main_job_prints_summary():
    proc = standup("run")
    assert proc.returncode == 0, proc.stderr
    assert "generated C code is up to date" in proc.stdout
    assert "ZMP =" in proc.stdout


def test_derive_check_passes_and_no_command_is_usage_error():
    assert standup("derive", "--check").returncode == 0
    proc = standup()
    assert proc.returncode == 2 and "usage" in proc.stdout
