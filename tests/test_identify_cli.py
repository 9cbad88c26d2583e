"""`standup identify RUN_DIR [RUN_DIR ...]`: bad input exits 2 naming what is wrong; two run folders are
fitted jointly, cross-validated and written into one run folder."""
import json
import shutil

import pytest

from conftest import need_shared
from standup.cli import main


def _run(capsys, *args):
    rc = main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.fixture(scope="module")
def two_copies(tmp_path_factory):
    """The shared run copied into two run folders (as the robot's tools leave them)."""
    src = need_shared() / "data" / "hoap3"
    root = tmp_path_factory.mktemp("runs")
    for name in ("first", "second"):
        shutil.copytree(src, root / name, ignore=shutil.ignore_patterns("*.md"))
    return root / "first", root / "second"


@pytest.mark.parametrize("args,needle", [
    (("identify", "{tmp}/missing"), "missing: no such folder"),
    (("identify", "{a}", "{b}", "--sequence", "x.csv"), "exactly one RUN_DIR (2 given)"),
    (("identify", "{a}", "--data", "{b}"), "not both"),
    (("identify", "{a}", "--prior", "table1:abc"), "prior"),
    (("identify", "{a}", "--prior", "nosuchset:10%"), "prior reference 'nosuchset'"),
])
def test_bad_input_exits_2_and_names_it(tmp_path, capsys, two_copies, args, needle):
    a, b = two_copies
    args = [x.format(tmp=tmp_path, a=a, b=b) for x in args] + ["--runs", tmp_path / "out", "--no-cv"]
    rc, _, err = _run(capsys, *args)
    assert rc == 2, err
    assert needle in err and "Traceback" not in err
    assert not any((tmp_path / "out").glob("*-identify")) if (tmp_path / "out").exists() else True


def test_two_run_folders_fitted_jointly_and_cross_validated(tmp_path, capsys, two_copies):
    """Two copies of one run: the joint fit is the single run's fit (same samples twice, per-sample
    weights), and each leave-one-run-out fold, fitted on the other copy, predicts its run with exactly
    that fit's RMSE."""
    a, b = two_copies
    rc, out, err = _run(capsys, "identify", a, b, "--runs", tmp_path)
    assert rc == 0, err
    folder = next(tmp_path.glob("*-identify"))
    ident = json.loads((folder / "identification.json").read_text())
    assert [r["run"] for r in ident["runs"]] == ["first", "second"]
    res = json.loads((folder / "results.json").read_text())["identification"]
    single = ident["least_squares"]["rmse_mm"]
    cv = res["cross_validation"]
    assert cv["kind"] == "leave-one-run-out" and [r["held_out"] for r in cv["rows"]] == ["first", "second", "all"]
    for row in cv["rows"][:2]:
        assert row["identified_mm"] == pytest.approx(single, rel=1e-6)
    assert "NOT IDENTIFIED" in out and "mass scale" in out and "| first | run |" in out
    for name in ("identification_cv.png", "identification_cv.csv", "fig2_identification_zmp.png"):
        assert (folder / name).stat().st_size > 100
