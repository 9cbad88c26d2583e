"""bench/mutation.py without running mutmut: its argument checks, its table, its statistics and the
throw-away copy it works in (the mutation run itself is a benchmark, docs/testing.md)."""
import importlib.util
import subprocess
import sys

import pytest

from conftest import ROOT

RUNNER = ROOT / "bench" / "mutation.py"


def _runner():
    spec = importlib.util.spec_from_file_location("mutation_runner", RUNNER)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("args, words", [
    (["nope.py"], "module 'nope.py': no such Python file"),
    (["ocp/problem.py"], "module ocp/problem.py: not in the table of default tests; pass --tests"),
    (["ocp/kl.py", "--tests", "tests/nope.py"], "--tests tests/nope.py: no such test file"),
    (["ocp/kl.py", "--max-seconds", "0"], "--max-seconds 0.0: must be > 0"),
    (["ocp/kl.py", "--max-seconds", "nan"], "--max-seconds nan: must be > 0"),
    (["ocp/kl.py", "--jobs", "0"], "--jobs 0: must be >= 1"),
    (["ocp/kl.py", "--sample", "0"], "--sample 0: must be >= 1"),
    ([], "give a module"),
])
def test_bad_arguments_exit_2_with_the_reason(args, words):
    p = subprocess.run([sys.executable, str(RUNNER), *args], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 2 and words in p.stderr and "Traceback" not in p.stderr, p.stderr


def test_table_lists_the_core_modules():
    p = subprocess.run([sys.executable, str(RUNNER), "--list"], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0
    rows = dict(line.split(None, 1) for line in p.stdout.splitlines())
    assert set(rows) == {"derive/lagrange.py", "ocp/kl.py", "ocp/reward.py", "ocp/collocation.py", "hoap3/fsr.py",
                         "hoap3/files.py", "hoap3/export.py", "humans/reader.py"}
    for mod, tests in rows.items():
        assert (ROOT / mod).is_file() and all((ROOT / t).is_file() for t in tests.split()), (mod, tests)


def test_wilson_interval():
    # 45 of 50: p = 0.9, z^2 = 3.8416; centre (0.9 + 3.8416 / 100) / (1 + 3.8416 / 50) = 0.871459,
    # half-width 1.96 sqrt(0.9 * 0.1 / 50 + 3.8416 / 10000) / 1.076832 = 0.085065
    lo, hi = _runner()._wilson(45, 50)
    assert (lo, hi) == pytest.approx((0.786394, 0.956524), abs=2e-6)


def test_the_copy_is_configured_and_the_tree_untouched(tmp_path):
    before = (ROOT / "pyproject.toml").read_text()
    proj = _runner().prepare_copy(tmp_path, "ocp/kl.py", ["tests/test_reward_kl.py"])
    assert (ROOT / "pyproject.toml").read_text() == before and not (ROOT / "mutants").exists()
    text = (proj / "pyproject.toml").read_text()
    assert text.startswith(before) and '\n[tool.mutmut]\n' in text
    assert 'only_mutate = ["ocp/kl.py"]' in text and 'pytest_add_cli_args_test_selection = ["tests/test_reward_kl.py"]' in text
    assert (proj / "ocp" / "kl.py").read_text() == (ROOT / "ocp" / "kl.py").read_text()
    assert not (proj / ".git").exists() and not (proj / ".venv").exists()
    if (ROOT.parent / "shared").is_dir():
        assert (proj / "shared").resolve() == (ROOT.parent / "shared").resolve()
