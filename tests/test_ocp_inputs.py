"""StandupProblem and OCPConfig refuse malformed settings with a named error (never a traceback deep in
the build, never a NaN tolerance that Ipopt silently uses)."""
import numpy as np
import pytest

from ocp.collocation import OCPConfig
from ocp.problem import ProblemError, hoap3_problem


@pytest.fixture(scope="module")
def problem():
    s = np.linspace(0, 1, 5)
    return hoap3_problem(s, np.ones(5))


@pytest.mark.parametrize("support", ["abc", (0.1,), (np.nan, 0.1), (0.05, -0.04), None])
def test_a_malformed_support_is_named(problem, support):
    with pytest.raises(ProblemError, match=r"support (must be \(heel, toe\)|interval)"):
        problem.with_(support=support)


@pytest.mark.parametrize("index, value, message", [(2, -0.5, r"m_1 = -0.5 must be > 0"), (5, 0.0, r"l_1 = 0.0 must be > 0")])
def test_parameters_against_the_models_rules(problem, index, value, message):
    p = problem.params.copy()
    p[index] = value
    with pytest.raises(ProblemError, match=message):
        problem.with_(params=p)


@pytest.mark.parametrize("kw, message", [({"tol": float("nan")}, r"tol = nan"), ({"tol": 0.0}, r"tol = 0.0"),
                                         ({"max_iter": -1}, r"max_iter = -1"), ({"max_iter": 2.5}, r"max_iter = 2.5"),
                                         ({"duration_bounds": (2.0, 1.0)}, r"duration_bounds = \(2.0, 1.0\)"),
                                         ({"duration_bounds": (0.0, np.inf)}, r"duration_bounds"),
                                         ({"friction": float("nan")}, r"friction = nan")])
def test_ocp_settings_out_of_range_are_named(kw, message):
    with pytest.raises(ValueError, match=message):
        OCPConfig(**kw)
    OCPConfig()                                  # the defaults pass
