"""Joint identification over several runs, cross-validation, not-identified parameters and the prior."""
from dataclasses import replace

import numpy as np
import pytest

from hoap3 import load_robot
from hoap3.crossval import cross_validate, plot_cv
from hoap3.identify import (IdentificationData, Prior, bootstrap, identifiability, identify_lsq,
                            load_identification_data, predict, rmse)
from conftest import need_shared

WINDOWS = ((0.4, 1.3), (1.3, 2.2), (2.2, 3.0))


@pytest.fixture(scope="module")
def shared():
    return need_shared() / "data" / "hoap3"


@pytest.fixture(scope="module")
def table1():
    r = load_robot()
    return np.r_[r.length, r.mass]


@pytest.fixture(scope="module")
def truth():
    return np.array([0.15, 0.24, 0.25, 1.0, 1.2, load_robot().mass.sum() - 2.2])


@pytest.fixture(scope="module")
def windows(shared):
    """Three 'runs': contiguous time windows of the shared run, labelled."""
    runs = []
    for a, b in WINDOWS:
        d = load_identification_data(shared, window=(a, b))
        d.description["run"] = f"{a}-{b} s"
        runs.append(d)
    return runs


@pytest.fixture(scope="module")
def synthetic(windows, truth):
    """The same windows with the model ZMP of known parameters (noise-free)."""
    return [replace(d, zmp=predict(d, truth)) for d in windows]


def _concatenated(runs):
    w = [r.window & np.isfinite(r.zmp) for r in runs]
    cat = lambda a: np.concatenate([getattr(r, a)[m] for r, m in zip(runs, w)])   # noqa: E731
    k = sum(int(m.sum()) for m in w)
    return IdentificationData(np.arange(k) * 0.002, cat("q"), cat("qd"), cat("qdd"), cat("zmp"),
                              np.ones(k, bool), 0.0, {"combine": "force_weighted"})


def test_joint_fit_is_the_fit_of_the_stacked_samples(windows):
    """Per-sample weights: the joint fit of three runs is the fit of one run made of their windowed
    samples end to end; each run's RMSE is reported and the pooled one is their sample-weighted RMS."""
    joint = identify_lsq(windows)
    one = identify_lsq(_concatenated(windows))
    assert joint.success and one.success
    assert joint.theta == pytest.approx(one.theta, abs=1e-7)
    runs = joint.extra["runs"]
    assert list(runs) == ["0.4-1.3 s", "1.3-2.2 s", "2.2-3.0 s"]
    k = np.array([r["samples"] for r in runs.values()])
    e = np.array([r["rmse_mm"] for r in runs.values()])
    assert k.sum() == sum(int(d.window.sum()) for d in windows)
    assert np.sqrt(np.sum(k * e ** 2) / k.sum()) == pytest.approx(joint.rmse * 1e3, rel=1e-9)
    eq = identify_lsq(windows, run_weights="run")        # runs of different lengths: a different fit
    assert eq.success and np.abs(eq.theta - joint.theta).max() > 1e-6


def test_leave_one_run_out_predicts_noise_free_runs_exactly(synthetic, truth, table1):
    """Noise-free runs of one pendulum: each fold (fitted on the two others) predicts its held-out run
    to ~0 and recovers the truth; Table I's column is its RMSE on that run alone."""
    cv = cross_validate(synthetic)
    assert cv.kind == "leave-one-run-out" and len(cv.folds) == 3
    for f, d in zip(cv.folds, synthetic):
        assert f.rmse_identified_mm < 1e-3
        assert f.theta == pytest.approx(truth, abs=1e-4)
        assert f.rmse_reference_mm == pytest.approx(rmse(d, table1) * 1e3, rel=1e-9)
    assert cv.rows()[-1]["held_out"] == "all" and "identified" in cv.markdown()


def test_single_run_is_split_into_labelled_contiguous_blocks(windows, tmp_path):
    run = windows[1]
    cv = cross_validate([run], blocks=3)
    assert "contiguous blocks" in cv.kind and [f.kind for f in cv.folds] == ["block"] * 3
    assert sum(f.samples for f in cv.folds) == int(run.window.sum())
    assert all(f.label.startswith(f"block {i + 1}/3") for i, f in enumerate(cv.folds))
    assert cv.folds[0].t.max() < cv.folds[1].t.min()           # contiguous, in order
    assert "NOT independent" not in cv.csv() and "block" in cv.csv()
    assert plot_cv(cv, tmp_path / "cv.png").stat().st_size > 10_000
    with pytest.raises(ValueError, match="blocks"):
        cross_validate([run], blocks=1)


def test_prior_limits(windows, table1):
    """A prior of huge spread changes nothing; a very tight one returns the reference (Table I, same
    total mass) for every parameter."""
    free = identify_lsq(windows)
    loose = identify_lsq(windows, prior=Prior(spread=1e3))
    assert loose.theta == pytest.approx(free.theta, abs=1e-5)
    tight = identify_lsq(windows, prior=Prior(spread=1e-5))
    assert tight.theta == pytest.approx(table1, rel=1e-3)
    assert tight.extra["prior"]["noise_mm"] == pytest.approx(free.rmse * 1e3, rel=1e-9)
    cv = cross_validate(windows, prior=Prior(spread=0.1))
    assert all(f.rmse_prior_mm is not None for f in cv.folds) and "the prior" in cv.verdict()


def test_prior_parse_and_bad_values():
    assert Prior.parse("none") is None
    assert Prior.parse("table1:20%") == Prior("table1", 0.2)
    assert Prior.parse("table1:0.05").spread == 0.05
    with pytest.raises(ValueError, match="spread"):
        Prior.parse("table1:abc")
    with pytest.raises(ValueError, match="spread"):
        Prior.parse("table1:nan")
    with pytest.raises(ValueError, match="spread"):
        Prior(spread=-0.1)


def test_not_identified_parameters_are_said_with_their_intervals(shared):
    """Encoder angles: m1 and m2 land on mass_min, so m3 is fixed by the total mass, not by the data;
    each on-bound mass gets a one-sided interval from its bound; the mass scale is not identified."""
    data = load_identification_data(shared, angles="encoders")
    res = identify_lsq(data)
    assert {"m1", "m2"} <= set(res.not_identified)
    iv = identifiability(data, res.theta)["intervals"]
    for k in ("m1", "m2"):
        assert not iv[k]["identified"] and iv[k]["lo"] == pytest.approx(0.5) and iv[k]["hi"] > 0.5
        assert "one-sided" in iv[k]["method"]
    assert not iv["m3"]["identified"] and "constraints" in iv["m3"]["why"]
    assert all(iv[k]["identified"] and iv[k]["lo"] < iv[k]["value"] < iv[k]["hi"] for k in ("l1", "l2", "l3"))
    info = identifiability(data, res.theta)
    assert not info["mass_scale"]["identified"]


def test_weights_are_checked(windows):
    with pytest.raises(ValueError, match="weights"):
        identify_lsq(windows, weights=np.ones(5))
    k = sum(int(d.window.sum()) for d in windows)
    with pytest.raises(ValueError, match="weights"):
        identify_lsq(windows, weights=np.full(k, np.nan))


def test_bootstrap_runs_through_the_given_map(windows):
    calls = []

    def my_map(f, jobs):
        jobs = list(jobs)
        calls.append(len(jobs))
        return [f(j) for j in jobs]

    theta0 = identify_lsq(windows).theta
    a = bootstrap(windows, theta0, n=3, seed=2, map=my_map)
    b = bootstrap(windows, theta0, n=3, seed=2)
    assert calls == [3] and a["n"] == b["n"] == 3
    assert a["mean"] == pytest.approx(b["mean"], rel=1e-9)


def test_bootstrap_jobs_are_plain_data(windows):
    """What an executor sends to a worker is pickled: a bootstrap job survives it and refits the same."""
    import pickle
    from hoap3.identifiability import _bootstrap_fit
    jobs = []

    def grab(f, js):
        jobs.extend(js)
        return [f(j) for j in jobs]
    theta0 = identify_lsq(windows).theta
    bootstrap(windows, theta0, n=2, seed=4, map=grab)
    again = pickle.loads(pickle.dumps(jobs[0]))
    assert _bootstrap_fit(again) == pytest.approx(_bootstrap_fit(jobs[0]), abs=1e-12)


def test_compiled_fit_equals_the_virtual_machines_and_never_changes_the_working_directory(shared, tmp_path,
                                                                                           monkeypatch):
    """Identification's solver and evaluation are compiled through the project's compile cache (built
    into an empty cache here, then loaded from it): the fit equals CasADi's virtual machine's, and no
    build changes the process's working directory or writes into it."""
    import os

    from hoap3 import identify
    from ocp.cache import compiler
    if compiler() is None:
        pytest.skip("no C compiler")
    d = load_identification_data(shared, window=(0.5, 1.1))
    monkeypatch.setattr(identify, "COMPILED", False)
    identify._PROBLEMS.clear()
    vm = identify_lsq(d)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setenv("STANDUP_CACHE_DIR", str(tmp_path / "cache"))

    def refuse(path):
        raise AssertionError(f"os.chdir({path!r}) during identification")

    monkeypatch.setattr(os, "chdir", refuse)
    monkeypatch.setattr(identify, "COMPILED", True)
    fits = []
    for _ in range(2):                      # built, then (a new problem object) loaded from the cache
        identify._PROBLEMS.clear()
        fits.append(identify_lsq(d))
    built = sorted(p.name for p in (tmp_path / "cache").glob("*.so"))
    assert len(built) == 2                  # the solver's library and the evaluation's
    assert sorted(p.name for p in (tmp_path / "cache").glob("*.so")) == built
    for fit in fits:
        assert fit.success and vm.success
        assert fit.theta == pytest.approx(vm.theta, abs=1e-9)
        assert fit.rmse == pytest.approx(vm.rmse, rel=1e-9)
    assert os.getcwd() == str(work) and list(work.iterdir()) == []
    identify._PROBLEMS.clear()
