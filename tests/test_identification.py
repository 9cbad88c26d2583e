"""Pendulum identification on the real HOAP-3 run: Table I's fit, ours, and what the data determines."""
import numpy as np
import pytest

from hoap3 import load_robot
from hoap3.identify import (Bounds, bootstrap, identifiability, identify_de, identify_lsq,
                            load_identification_data, plot_fit, rmse)
from conftest import need_shared


@pytest.fixture(scope="module")
def shared():
    return need_shared() / "data" / "hoap3"


@pytest.fixture(scope="module")
def window_data(shared):
    return load_identification_data(shared)


@pytest.fixture(scope="module")
def table1():
    r = load_robot()
    return np.r_[r.length, r.mass]


def test_table1_rmse_matches_the_published_measurement(shared, table1):
    """domain.md: with eq. 1, Table I gives about 11.8 mm over the whole run (seated part included)."""
    data = load_identification_data(shared, window="all", combine="mean")
    assert rmse(data, table1) * 1e3 == pytest.approx(11.8, abs=0.15)


def test_seat_off_found_where_the_zmp_enters_the_sole(window_data):
    assert 0.3 < window_data.seat_off_t < 0.5
    z = window_data.zmp[window_data.t < window_data.seat_off_t - 0.1]
    assert np.median(z) < -0.040                   # behind the heel while seated


def test_lsq_fit_is_no_worse_than_table1_and_respects_constraints(window_data, table1):
    res = identify_lsq(window_data)
    assert res.success, res.message
    ref = rmse(window_data, table1)
    assert res.rmse <= ref
    assert res.rmse < 0.9 * ref                    # a real improvement on this window, not a tie
    l, m = res.theta[:3], res.theta[3:]
    assert l.sum() <= 0.70 + 1e-9 and np.all(m >= 0.5 - 1e-7)
    assert m.sum() == pytest.approx(table1[3:].sum(), rel=1e-9)   # the documented scale
    assert res.max_abs_u <= 9.0
    mass, length = load_robot().identified()                      # what robot.toml records
    assert np.abs(res.theta - np.r_[length, mass]).max() < 1e-5


def test_torque_limit_is_enforced_when_active(window_data):
    res = identify_lsq(window_data, bounds=Bounds(torque_max=3.0))
    assert res.success and res.max_abs_u <= 3.0 * (1 + 1e-6)
    assert "then with torque limits" in res.message


def test_de_reaches_the_least_squares_optimum(window_data):
    de = identify_de(window_data, maxiter=120, popsize=12, seed=3)
    ls = identify_lsq(window_data)
    assert de.rmse <= ls.rmse * 1.01 and de.rmse <= rmse(window_data, np.r_[load_robot().length, load_robot().mass])
    assert de.max_abs_u <= 9.0


def test_mass_scale_is_unidentifiable_and_reported(window_data):
    res = identify_lsq(window_data)
    info = identifiability(window_data, res.theta)
    s = np.array(info["singular_values"])
    assert s[-1] < 1e-10 * s[0]                    # one exactly flat direction ...
    assert info["scale_direction_cosine"] == pytest.approx(1.0, abs=1e-6)   # ... the mass scale
    assert np.all(np.array(info["singular_values_scale_fixed"]) > 1e-6 * s[0])
    assert info["condition_scale_fixed"] > 100    # still badly conditioned: report, not hide
    lo, hi = info["weak_range_1pct"]
    assert lo < 0 < hi


def test_paper_mode_shows_table1_masses_sit_on_the_authors_bound(shared, table1):
    data = load_identification_data(shared, window="all", combine="mean")
    res = identify_lsq(data, zmp_mode="paper")
    assert res.success
    assert res.theta[3] == pytest.approx(0.5, abs=1e-6) and res.theta[4] == pytest.approx(0.5, abs=1e-6)
    assert res.theta[:3] == pytest.approx(table1[:3], abs=0.025)
    assert res.rmse <= rmse(data, table1, zmp_mode="paper")


def test_bootstrap_gives_spread(window_data):
    res = identify_lsq(window_data)
    b = bootstrap(window_data, res.theta, n=5, seed=1)
    assert b["n"] == 5 and all(v > 0 for v in b["std"].values())


def test_fig2_plot_written(window_data, table1, tmp_path):
    res = identify_lsq(window_data)
    out = plot_fit(window_data, {"Table I": table1, "least squares": res.theta}, tmp_path / "fig2.png")
    assert out.stat().st_size > 10_000
