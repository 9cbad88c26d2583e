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


@pytest.fixture(scope="module")
def solved(default_cohort):
    """A small problem solved once by each solver (N = 10): the OCP and a result."""
    from ocp.collocation import StandupOCP
    tg = default_cohort.target
    prob = hoap3_problem(tg.s, tg.mean)
    out = {}
    for solver in ("ipopt", "riccati"):
        o = StandupOCP.for_problem(prob, OCPConfig(n_intervals=10, solver=solver))
        out[solver] = (o, prob, o.solve(prob, verify=False))
    return out


@pytest.mark.parametrize("solver", ["ipopt", "riccati"])
@pytest.mark.parametrize("change,message", [
    (lambda w: {"y": 1}, r'warm_start\["x"\] is missing'),
    (lambda w: dict(w, x=w["x"][:-1]), r'warm_start\["x"\] has \d+ entries; this OCP takes a vector of \d+ decision variables'),
    (lambda w: dict(w, x="abc"), r'warm_start\["x"\] is not a vector of numbers'),
    (lambda w: dict(w, lam_g=None), r'warm_start\["lam_g"\] is missing'),
    (lambda w: dict(w, lam_x=np.full(np.size(w["lam_x"]), np.nan)), r'warm_start\["lam_x"\]: need \d+ finite numbers'),
    (lambda w: dict(w, lam_g=np.asarray(w["lam_g"])[:-1]), r'warm_start\["lam_g"\]: need \d+ finite numbers'),
])
def test_a_malformed_warm_start_is_named(solved, solver, change, message):
    """A warm start dict that is not a result's extra["w"] of this OCP is refused naming its key, by
    either solver (riccati reads the OCP's point when the dict has no stage-wise point of its own)."""
    o, prob, res = solved[solver]
    w = {k: v for k, v in res.extra["w"].items() if k != "stage_point"}
    with pytest.raises(ValueError, match=message):
        o.solve(prob, warm_start=change(w), verify=False)


@pytest.mark.parametrize("solver", ["ipopt", "riccati"])
def test_a_malformed_initial_guess_is_named(solved, solver):
    o, prob, _ = solved[solver]
    with pytest.raises(ValueError, match=r"initial_guess has 3 entries; this OCP takes a vector of \d+ decision variables"):
        o.solve(prob, initial_guess=np.zeros(3), verify=False)
