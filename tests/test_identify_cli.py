"""`standup identify RUN_DIR [RUN_DIR ...]`: bad input exits 2 naming what is wrong; two run folders are
fitted jointly, cross-validated and written into one run folder."""
import json
import re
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
    """The shared run copied into two run folders (as the robot's tools leave them); the second without
    its first 100 lines in every file (the same recording twice is refused: a fake cross-validation)."""
    src = need_shared() / "data" / "hoap3"
    root = tmp_path_factory.mktemp("runs")
    for name in ("first", "second"):
        shutil.copytree(src, root / name, ignore=shutil.ignore_patterns("*.md"))
    for f in (root / "second").rglob("*"):
        if f.is_file():
            lines = f.read_text().splitlines()
            f.write_text("\n".join(lines[100:]) + "\n")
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
    """Two run folders (one recording, the second without its first 0.2 s): fitted jointly, each
    leave-one-run-out fold predicts its held-out run within twice the joint fit's RMSE (the runs overlap),
    with the reference's RMSE beside it; the table, figure and CSV are written."""
    a, b = two_copies
    rc, out, err = _run(capsys, "identify", a, b, "--runs", tmp_path)
    assert rc == 0, err
    folder = next(tmp_path.glob("*-identify"))
    ident = json.loads((folder / "identification.json").read_text())
    assert [r["run"] for r in ident["runs"]] == ["first", "second"]
    res = json.loads((folder / "results.json").read_text())["identification"]
    single = ident["fit"]["rmse_mm"]
    cv = res["cross_validation"]
    assert cv["kind"] == "leave-one-run-out" and [r["held_out"] for r in cv["rows"]] == ["first", "second", "all"]
    first, second = cv["rows"][:2]
    assert 0 < second["identified_mm"] < 2 * single and 0 < first["identified_mm"] < 2 * single
    assert all(row["reference_mm"] > 0 for row in cv["rows"])
    assert "NOT IDENTIFIED" in out and "mass scale" in out and "| first | run |" in out
    for name in ("identification_cv.png", "identification_cv.csv", "fig2_identification_zmp.png"):
        assert (folder / name).stat().st_size > 100


def test_de_result_is_stored_as_the_fit_and_old_least_squares_results_still_read(tmp_path, capsys, two_copies,
                                                                                 monkeypatch):
    """`identify --method de` stores its fit under "fit" (with its method), not under "least_squares"
    (what earlier versions did, whatever the method); the readers take "fit" and an old "least_squares"."""
    import hoap3.identify as hi
    from standup.runfiles import identification_fit
    real = hi.identify_de
    monkeypatch.setattr(hi, "identify_de", lambda *a, **kw: real(*a, **{**kw, "maxiter": 3, "popsize": 5}))
    cfg = tmp_path / "c.toml"
    cfg.write_text("[identification]\ncv = false\nbootstrap = 2\n")
    rc, out, err = _run(capsys, "identify", two_copies[0], "--method", "de", "--config", cfg, "--runs", tmp_path / "runs")
    assert rc == 0, err
    folder = next((tmp_path / "runs").glob("*-identify"))
    ident = json.loads((folder / "results.json").read_text())["identification"]
    assert ident["method"] == "de" and ident["fit"]["method"] == "differential_evolution"
    assert "least_squares" not in ident
    assert "(differential_evolution; ZMP RMSE" in out
    old = {k: v for k, v in ident.items() if k != "fit"} | {"least_squares": ident["fit"]}
    assert identification_fit(old) == identification_fit(ident) == ident["fit"]
    assert identification_fit({}) == {}


@pytest.mark.parametrize("ident, field", [
    ([1], '"identification" must be an object, got list'),
    ({"fit": "garbage"}, "identification.fit must be an object"),
    ({"fit": None, "least_squares": {"l1": 0.1}}, "identification.fit must be an object"),
    ({"fit": {"l1": float("nan")}}, "identification.fit.l1 = nan: expected a finite number"),
    ({"fit": {"l1": "0.12"}}, "identification.fit.l1 = '0.12': expected a finite number"),
    ({"least_squares": {"rmse_mm": "x"}}, "identification.least_squares.rmse_mm = 'x'"),
])
def test_a_malformed_fit_in_results_is_named_not_read_as_not_identified(ident, field):
    """A results.json whose fit is of the wrong kind is an InputError naming the field (the report
    used to say "Not identified" of an identified run)."""
    from standup.pipeline import InputError
    from standup.runfiles import identification_fit
    with pytest.raises(InputError, match=re.escape("r/results.json: " + field)):
        identification_fit(ident, "r/results.json")
