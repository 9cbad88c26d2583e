"""The Python around a stage-wise solve (ocp/prepared.py; docs/solvers.md, "Python overhead of a
solve"): the per-problem caches never serve a stale answer, and the one-call evaluation gives the
numbers the separate functions give."""
import dataclasses

import numpy as np
import pytest


@pytest.fixture(scope="module")
def problem():
    from ocp.problem import hoap3_problem
    s = np.linspace(0, 1, 41)
    return hoap3_problem(s, 0.45 + 0.15 * np.sin(np.pi * s) ** 2)      # a target of the humans' shape


@pytest.fixture(scope="module")
def ric():
    from ocp.collocation import OCPConfig, StandupOCP
    return StandupOCP(OCPConfig(solver="riccati"))


def _fields(res) -> dict:
    """Every StandupResult field but the times."""
    out = {f.name: getattr(res, f.name) for f in dataclasses.fields(res) if f.name != "wall_time"}
    out["extra"] = {k: v for k, v in res.extra.items() if k not in ("build_time_s", "library", "core_time_s")}
    if "sequence" in out["extra"]:                       # a sequenced solve's record, but its C core's time
        out["extra"]["sequence"] = {k: v for k, v in out["extra"]["sequence"].items() if k != "core_time"}
    return out


def _same(a, b, path="result"):
    """a and b equal to the last bit (arrays, floats, dicts of them, Violations)."""
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            _same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (np.ndarray, float)):
        np.testing.assert_array_equal(a, b, err_msg=path)
    elif dataclasses.is_dataclass(a):
        _same(dataclasses.asdict(a), dataclasses.asdict(b), path)
    else:
        assert a == b, path


def _copy(problem):
    """``problem`` with a copy of every array (a problem of its own)."""
    return problem.with_(**{k: np.array(getattr(problem, k)) for k in ("q_start", "q_end", "params", "u_max",
                                                                        "theta_limits", "target_s", "target")})


def _fresh(problem):
    """``problem`` solved by a new OCP (nothing cached on it) from a copy of every array."""
    from ocp.collocation import OCPConfig, StandupOCP
    return StandupOCP(OCPConfig(solver="riccati")).solve(_copy(problem), verify=False)


def test_a_changed_problem_gets_its_own_answer(ric, problem):
    """Solved after another problem (its bounds, parameters and start cached), a problem of a new target
    and new bounds gives what a fresh OCP gives it, and what StandupOCP's separate functions give
    (the uncached path: its own bounds, parameters, _diag and evaluate_trajectory's model calls)."""
    from ocp.fatrop import fatrop_for
    first = ric.solve(problem, verify=False)
    changed = problem.with_(target=problem.target * (1 + 0.1 * np.sin(3 * problem.target_s)),
                            u_max=problem.u_max * 0.9, theta_limits=problem.theta_limits * 0.97, duration=2.8)
    res = ric.solve(changed, verify=False)
    assert res.success and first.success and abs(res.kl - first.kl) > 1e-4
    _same(_fields(res), _fields(_fresh(changed)))
    fo = fatrop_for(ric, changed, "riccati")
    out = fo.solve(changed)
    data = fo._problems.get(changed)
    np.testing.assert_array_equal(data.pv, ric.parameters(changed))
    for a, b in zip(data.ocp_bounds, ric._bounds(changed)):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(data.bounds, fo.bounds(changed)):
        np.testing.assert_array_equal(a, b)
    # the uncached evaluation: StandupOCP._result from its own bounds and parameters, _diag, the model's maps
    sol = fo.to_ocp_point(changed, dict(out, evaluation=None))
    stats = {"success": out["success"], "return_status": str(out["status"]), "iter_count": out["iterations"],
             "n_call_nlp_f": out["nfev"]}
    plain = ric._result(changed, sol, stats, out["wall_time"], ric._bounds(changed), ric.parameters(changed))
    cached = fo.to_result(changed, out, verify=False)
    plain.extra.update({"solver": "riccati", "build_time_s": fo.build_time, "library": fo.library_note})
    plain.extra["w"]["stage_point"] = {**out["stage_point"], "backend": "riccati"}
    _same(_fields(cached), _fields(plain))
    # the solution of `changed` evaluated against `problem`: not `changed`'s evaluation of it
    other = fo.to_result(problem, out, verify=False)
    plain = ric._result(problem, fo.to_ocp_point(problem, dict(out, evaluation=None)), stats, out["wall_time"],
                        ric._bounds(problem), ric.parameters(problem))
    assert other.objective != cached.objective
    assert other.objective == plain.objective and other.kl == plain.kl
    np.testing.assert_array_equal(other.reward, plain.reward)
    # back to the first problem: its own answer again
    _same(_fields(ric.solve(problem, verify=False)), _fields(first))


def test_an_array_changed_in_place_is_not_served_stale(ric, problem):
    """StandupProblem is frozen, its arrays are not: a target, a torque limit or a posture changed in
    place is a new problem to every cache (the prechecks included)."""
    from ocp.problem import ProblemError
    prob = _copy(problem)
    before = ric.solve(prob, verify=False)
    prob.target[:] = prob.target * (1 + 0.05 * np.cos(2 * prob.target_s))      # in place
    mid = ric.solve(prob, verify=False)
    assert abs(mid.kl - before.kl) > 1e-5
    _same(_fields(mid), _fields(_fresh(prob)))
    prob.u_max[:] *= 0.95                                                       # in place
    after = ric.solve(prob, verify=False)
    assert abs(after.kl - mid.kl) > 1e-7
    _same(_fields(after), _fields(_fresh(prob)))
    q_end = prob.q_end.copy()
    prob.q_end[-1] += 2.0                        # the standing posture far outside the hip's range
    with pytest.raises(ProblemError, match="standing \\(end\\) posture violates the hip joint limit"):
        ric.solve(prob, verify=False)
    prob.q_end[:] = q_end
    _same(_fields(ric.solve(prob, verify=False)), _fields(after))


def test_limits_key_is_the_content(ric, problem):
    """limits_key: equal for equal content, another for any posture, limit, margin, duration (one ulp
    in place too); the target and the objective reach a solve through the NLP parameters instead,
    keyed by their bytes: a new term weight under the same limits gets its own answer."""
    from ocp.problem import limits_key
    from ocp.terms import RewardKL
    a, b = _copy(problem), _copy(problem)
    assert limits_key(a) == limits_key(b) and a is not b
    for changed in (a.with_(duration=3.1), a.with_(seat_off=0.3), a.with_(zmp_margin=0.01), a.with_(torque_margin=0.9),
                    a.with_(support=(a.support[0], a.support[1] + 1e-9)), a.with_(params=a.params * 1.01)):
        assert limits_key(changed) != limits_key(a)
    assert limits_key(a.with_(target=a.target * 1.1)) == limits_key(a)
    b.theta_limits[0, 0] = np.nextafter(b.theta_limits[0, 0], -np.inf)      # one ulp, in place
    assert limits_key(a) != limits_key(b)
    ric.solve(a, verify=False)
    heavier = a.with_(objective=(RewardKL(weight=2.0),))
    res = ric.solve(heavier, verify=False)
    _same(_fields(res), _fields(_fresh(heavier)))
    assert res.objective != ric.solve(a, verify=False).objective


def test_result_evaluator_is_the_separate_functions(ric, problem):
    """ResultEvaluator's one call: the same numbers, to the last bit, as StandupOCP's f and g, its _diag
    and the model's ZMP and inverse dynamics as evaluate_trajectory calls them."""
    import casadi as ca
    from ocp.evaluate import _mapped
    from ocp.prepared import ResultEvaluator
    res = ric.solve(problem, verify=False)
    w, pv = res.extra["w"]["x"], ric.parameters(problem)
    ev = ResultEvaluator(ric)(w, pv)
    fg = ca.Function("fg", [ric._nlp["x"], ric._nlp["p"]], [ric._nlp["f"], ric._nlp["g"]])
    f, g = (np.asarray(v).ravel() for v in fg(w, pv))
    np.testing.assert_array_equal(ev["f"], f)
    np.testing.assert_array_equal(ev["g"], g)
    diag = [np.asarray(v) for v in ric._diag(w, pv)]
    assert len(ev["diag"]) == len(diag)
    for a, b in zip(ev["diag"], diag):
        assert a.shape == b.shape
        np.testing.assert_array_equal(a, b)
    K = ric.config.n_points
    Q, QD, A = diag[5], diag[6], diag[7]
    P = np.tile(problem.params[:, None], (1, K))
    xz, force = (np.asarray(v) for v in _mapped(ric.model, "zmp", K)(Q, QD, A, P))
    tau, u = (np.asarray(v).T for v in _mapped(ric.model, "id", K)(Q, QD, A, P))
    for a, b in zip(ev["dynamics"], (xz.ravel(), force, tau, u)):
        assert a.shape == b.shape
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="ResultEvaluator: w has 3 numbers"):
        ResultEvaluator(ric)(np.zeros(3), pv)
    # each call its own memory: a later evaluation does not change an earlier one
    kept = ev["diag"][5].copy()
    ResultEvaluator(ric)(w * 0.5, pv)
    np.testing.assert_array_equal(ev["diag"][5], kept)


def test_prepared_problem_solves_as_the_arrays(ric, problem):
    """RiccatiSolver.prepare: the same solution as the arrays themselves; read-only; refused when both
    are given or its dimensions are another solver's."""
    from ocp.fatrop import fatrop_for
    fo = fatrop_for(ric, problem, "riccati")
    lbx, ubx, lbg, ubg = fo.bounds(problem)
    p = np.r_[ric.parameters(problem), problem.duration]
    x0 = fo._stage_point(ric._unpack(ric.initial_guess(problem))[0])
    a = fo.solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=p)
    prep = fo.solver.prepare(lbx, ubx, lbg, ubg, p)
    lbx[5] = -123.0                              # the caller's arrays change: the prepared copy does not
    b = fo.solver(x0=x0, problem=prep)
    for k in ("x", "g", "lam_x", "lam_g", "f"):
        np.testing.assert_array_equal(a[k], b[k])
    assert all(not arr.flags.writeable for arr in prep.arrays)
    with pytest.raises(ValueError, match="either problem .* not both"):
        fo.solver(x0=x0, problem=prep, p=p)
    with pytest.raises(TypeError, match="need RiccatiSolver.prepare's result"):
        fo.solver(x0=x0, problem=(lbx, ubx))
    from ocp.riccati import Prepared
    with pytest.raises(ValueError, match="the prepared problem is of dimensions"):
        fo.solver(x0=x0, problem=Prepared(prep.arrays, (1,) + prep.shape[1:]))
    bad = ubx.copy()
    bad[7] = lbx[7] - 1.0
    with pytest.raises(ValueError, match="riccati: variable 7"):
        fo.solver.prepare(lbx, bad, lbg, ubg, p)


def test_bad_bounds_are_refused_at_every_call(ric, problem):
    """A problem whose bounds the solver refuses (a torque limit made NaN in place, past the problem's
    own checks) is refused again at the next call: a failed preparation (or precheck) is not kept."""
    from ocp.problem import ProblemError
    prob = _copy(problem)
    prob.u_max[1] = np.nan
    for _ in range(2):
        with pytest.raises(ProblemError, match="the knee torque limit is nan N m: need a finite number > 0"):
            ric.solve(prob, verify=False)
    prob.u_max[1] = problem.u_max[1]
    prob.theta_limits[1, 0] = np.nan
    for _ in range(2):
        with pytest.raises(ProblemError, match=r"the knee joint range is \[nan, "):
            ric.solve(prob, verify=False)


def test_compiled_evaluator_equals_the_machine(problem):
    """Compiled (the OCP's NLP compiled: its matrix graph's 40 KB of C from the disk cache), the
    evaluation gives the virtual machine's numbers to the last bit."""
    from ocp.collocation import OCPConfig, StandupOCP
    from ocp.prepared import ResultEvaluator
    o = StandupOCP.for_problem(problem, OCPConfig(n_intervals=6, compiled="yes"))
    if o._library is None:
        pytest.skip(f"no compiled NLP here: {o.library_note}")
    res = o.solve(problem, verify=False)
    w, pv = res.extra["w"]["x"], o.parameters(problem)
    cc, vm = ResultEvaluator(o, compiled=True), ResultEvaluator(o)
    assert cc.note.startswith("compiled") and vm.note == "CasADi's virtual machine"
    a, b = cc(w, pv), vm(w, pv)
    for x, y in zip([a["f"], a["g"], *a["diag"], *a["dynamics"]], [b["f"], b["g"], *b["diag"], *b["dynamics"]]):
        np.testing.assert_array_equal(x, y)
