"""The compiled-NLP disk cache (ocp/cache.py) and the OCP's speed levers (threads, compiled library).

Expected values are hand-computed (a quadratic program's closed-form optimum) or come from the other
path (the virtual machine's solution against the compiled library's, serial against threaded)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from ocp.cache import cache_dir, compiled_library, compiler, structure_key
from ocp.collocation import OCPConfig, StandupOCP
from ocp.problem import hoap3_problem

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler")


def _qp(c: float = 1.0) -> dict:
    """min (x0 - p0)^2 + c (x1 - p1)^2 s.t. x0 + x1 = 1 (closed-form optimum: _qp_optimum)."""
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 2)
    return {"x": x, "p": p, "f": (x[0] - p[0]) ** 2 + c * (x[1] - p[1]) ** 2, "g": x[0] + x[1]}


def _qp_optimum(p, c):
    # Lagrange: 2 (x0 - p0) = 2 c (x1 - p1) = lambda, x0 + x1 = 1  =>  x1 = (1 - p0 + c p1) / (1 + c)
    x1 = (1 - p[0] + c * p[1]) / (1 + c)
    return np.array([1 - x1, x1])


def _solve_lib(lib, p):
    s = ca.nlpsol("t", "ipopt", str(lib), {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"})
    return np.asarray(s(x0=[0, 0], lbg=1, ubg=1, p=p)["x"]).ravel()


def test_cache_hit_miss_and_corrupt_files_rebuilt(tmp_path):
    lib, how = compiled_library(_qp(), tmp_path)
    assert how == "built" and lib.exists() and lib.parent == tmp_path
    assert _solve_lib(lib, [0.2, 0.3]) == pytest.approx(_qp_optimum([0.2, 0.3], 1.0), abs=1e-7)   # (0.45, 0.55)
    # the numbers are parameters: another p is the same library
    assert compiled_library(_qp(), tmp_path) == (lib, "hit")
    assert _solve_lib(lib, [2.0, -1.0]) == pytest.approx([2.0, -1.0], abs=1e-7)
    # a structure change (another expression) is another key
    lib2, how2 = compiled_library(_qp(3.0), tmp_path)
    assert how2 == "built" and lib2 != lib
    assert _solve_lib(lib2, [0.2, 0.3]) == pytest.approx(_qp_optimum([0.2, 0.3], 3.0), abs=1e-7)
    # build=False never compiles
    assert compiled_library(_qp(5.0), tmp_path, build=False) == (None, "not cached")
    # a partial library (truncated) and a corrupt one (same size, other bytes) are detected and rebuilt
    data = lib.read_bytes()
    lib.write_bytes(data[: len(data) // 2])
    assert compiled_library(_qp(), tmp_path) == (lib, "built")
    good = lib.read_bytes()
    lib.write_bytes(good[:-16] + bytes(16) if good[-16:] != bytes(16) else good[:-16] + b"x" * 16)
    assert compiled_library(_qp(), tmp_path) == (lib, "built")
    # a garbled or missing record too
    meta = lib.with_suffix(".json")
    meta.write_text("{not json")
    assert compiled_library(_qp(), tmp_path)[1] == "built"
    meta.unlink()
    assert compiled_library(_qp(), tmp_path)[1] == "built"
    assert json.loads(meta.read_text())["size"] == lib.stat().st_size
    assert _solve_lib(lib, [0.2, 0.3]) == pytest.approx(_qp_optimum([0.2, 0.3], 1.0), abs=1e-7)
    # no temporary files left
    assert sorted(p.suffix for p in tmp_path.iterdir()) == [".json", ".json", ".lock", ".lock", ".so", ".so"]


def test_two_processes_building_one_key_at_once(tmp_path):
    code = ("import sys, casadi as ca; sys.path.insert(0, sys.argv[1]); from pathlib import Path;"
            "from ocp.cache import compiled_library;"
            "x, p = ca.SX.sym('x', 2), ca.SX.sym('p', 2);"
            "nlp = {'x': x, 'p': p, 'f': (x[0] - p[0])**2 + 7 * (x[1] - p[1])**2, 'g': x[0] + x[1]};"
            "lib, how = compiled_library(nlp, Path(sys.argv[2])); print(how, lib)")
    procs = [subprocess.Popen([sys.executable, "-c", code, str(ROOT), str(tmp_path)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    hows = sorted(o[0].split()[0] for o in outs)
    libs = {o[0].split()[1] for o in outs}
    assert hows == ["built", "hit"] and len(libs) == 1          # one compiled it, the other waited and found it
    assert _solve_lib(libs.pop(), [0.2, 0.3]) == pytest.approx(_qp_optimum([0.2, 0.3], 7.0), abs=1e-7)


def test_cache_folder_and_no_compiler(tmp_path, monkeypatch):
    monkeypatch.delenv("STANDUP_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "standup" / "ocp"
    assert cache_dir(tmp_path / "cfg") == tmp_path / "cfg"
    monkeypatch.setenv("STANDUP_CACHE_DIR", str(tmp_path / "env"))
    assert cache_dir(tmp_path / "cfg") == tmp_path / "env"
    monkeypatch.setenv("STANDUP_CC", "")
    lib, how = compiled_library(_qp(), tmp_path)
    assert lib is None and how.startswith("no C compiler")
    # the OCP falls back to the virtual machine and says so
    ocp = StandupOCP(OCPConfig(n_intervals=2, compiled="yes"))
    assert ocp._library is None and ocp.library_note.startswith("no C compiler")
    monkeypatch.setenv("STANDUP_CC", "false")                 # a "compiler" that fails
    lib, how = compiled_library(_qp(), tmp_path)
    assert lib is None and how.startswith("compiling failed (false exited with 1")
    with pytest.raises(ValueError, match=r"^compiled = 'always': use 'no', 'yes' or 'cached'$"):
        OCPConfig(compiled="always")


def test_key_is_the_structure_not_the_numbers():
    a, b = _qp(), _qp()
    assert structure_key(a, "gcc") == structure_key(b, "gcc")
    assert structure_key(a, "gcc") != structure_key(_qp(2.0), "gcc") != structure_key(a, "clang")


def test_compiled_ocp_has_the_same_solution_on_different_problems(tmp_path, monkeypatch):
    monkeypatch.setenv("STANDUP_CACHE_DIR", str(tmp_path))
    s = np.linspace(0, 1, 41)
    base = hoap3_problem(s, 0.45 + 0.15 * np.sin(np.pi * s) ** 2)
    problems = [base, base.with_(target=0.5 + 0.1 * s, u_max=base.u_max * 1.2),
                base.with_(params=base.model.scaled(base.params, 1.1, 0.95), duration=3.5)]
    vm = StandupOCP(OCPConfig(n_intervals=4))
    cc = StandupOCP(OCPConfig(n_intervals=4, compiled="yes"))
    assert cc.library_note == "built" and cc._library.parent == tmp_path
    for prob in problems:
        a, b = vm.solve(prob, verify=False), cc.solve(prob, verify=False)
        assert a.success and b.success and a.nit == b.nit
        assert b.q == pytest.approx(a.q, abs=1e-9) and b.kl == pytest.approx(a.kl, abs=1e-12)
    again = StandupOCP(OCPConfig(n_intervals=4, compiled="cached"))
    assert again.library_note == "hit" and again._library == cc._library
    # another structure (N) is another library; "cached" does not compile it
    other = StandupOCP(OCPConfig(n_intervals=5, compiled="cached"))
    assert other._library is None and other.library_note == "not cached"


def test_threaded_multistart_equals_serial():
    s = np.linspace(0, 1, 41)
    prob = hoap3_problem(s, 0.45 + 0.15 * np.sin(np.pi * s) ** 2)
    ocp = StandupOCP(OCPConfig(n_intervals=6))
    one = ocp.solve_multistart(prob, starts=4, seed=3, verify=False, workers=1)
    two = ocp.solve_multistart(prob, starts=4, seed=3, verify=False, workers=2)
    assert one.extra["multistart_workers"] == 1 and two.extra["multistart_workers"] == 2
    for a, b in zip(one.extra["multistart"], two.extra["multistart"]):
        assert (a["start"], a["success"], a["iterations"], a["bump_deg"]) == (b["start"], b["success"], b["iterations"],
                                                                                b["bump_deg"])
        assert a["kl"] == pytest.approx(b["kl"], rel=1e-12)
    assert one.extra["multistart_best_start"] == two.extra["multistart_best_start"]
    assert two.q == pytest.approx(one.q, abs=1e-12)
    with pytest.raises(ValueError, match=r"^workers = -1: need an integer >= 0 \(0: one per CPU core\)$"):
        ocp.solve_multistart(prob, starts=2, workers=-1)
    with pytest.raises(ValueError, match=r"^workers = 1.5: need an integer >= 0 \(0: one per CPU core\)$"):
        OCPConfig(workers=1.5)


def test_a_killed_builds_leftovers_are_removed_when_old(tmp_path):
    import os
    import time
    # the names the module's own temporaries get (tempfile's 8 characters of [a-z0-9_])
    old, old_tmp = tmp_path / ".build.k2_9xq0a", tmp_path / f".{'0' * 64}.so.ab12_cd3.tmp"
    new = tmp_path / f".{'1' * 64}.json.zz00yy11.tmp"                      # recent: a build running
    keep = tmp_path / "mine.txt"                                          # not the cache's: never touched
    users = [tmp_path / ".build.my-notes", tmp_path / ".config.so.old.tmp", tmp_path / ".build.abc"]
    for d in (old, old_tmp, new, *users):
        d.mkdir()
        (d / "nlp.c").write_text("/* partial */")
    keep.write_text("x")
    past = time.time() - 7 * 3600
    for p in (old, old_tmp, keep, *users):
        os.utime(p, (past, past))
    compiled_library(_qp(11.0), tmp_path)
    assert not old.exists() and not old_tmp.exists() and new.exists() and keep.read_text() == "x"
    assert all((d / "nlp.c").read_text() == "/* partial */" for d in users)


def test_compiled_is_the_default_and_the_environment_overrides_it(monkeypatch):
    monkeypatch.delenv("STANDUP_OCP_COMPILED", raising=False)
    assert OCPConfig().compiled == "yes"
    monkeypatch.setenv("STANDUP_OCP_COMPILED", "no")
    assert OCPConfig().compiled == "no" and OCPConfig(compiled="cached").compiled == "cached"
    monkeypatch.setenv("STANDUP_OCP_COMPILED", "fast")
    with pytest.raises(ValueError, match=r"^compiled = 'fast' \(from \$STANDUP_OCP_COMPILED\): use 'no', 'yes' or 'cached'$"):
        OCPConfig()


@pytest.mark.parametrize("kw", [dict(), dict(transcription="hermite_simpson"), dict(lifted=True), dict(chair=True),
                                dict(free_time=True, chair=True, lifted=True, transcription="hermite_simpson"),
                                dict(model="hoap3seg"), dict(tracking=True),
                                dict(tracking=True, transcription="hermite_simpson", chair=True),
                                dict(effort=True, free_time=True), dict(effort=True, transcription="hermite_simpson"),
                                dict(user=True), dict(user=True, chair=True, free_time=True, transcription="hermite_simpson")])
def test_assembled_derivatives_equal_casadis_own(kw):
    """ocp/separable.py's f, g, gradient, Jacobian and Lagrangian Hessian (one point's and one interval's
    SX derivatives, scattered) against CasADi's AD of the flat scalar graph, at a perturbed point and
    random multipliers: the same sparsity and values to 1e-13 (1e-12 relative with a Tracking term,
    whose relative angles the flat graph takes as differences of absolute ones)."""
    from ocp.separable import derivative_functions
    kw = dict(kw)
    model = kw.pop("model", None)
    s = np.linspace(0, 1, 41)
    prob = hoap3_problem(s, 0.45 + 0.15 * np.sin(np.pi * s) ** 2, model=model)
    if kw.pop("tracking", False):                    # a kinematic-similarity term beside the KL
        from ocp.terms import RewardKL, Tracking
        ref = np.column_stack([np.linspace(0.3, 0.0, 5), np.linspace(-1.5, 0.0, 5), np.linspace(1.2, 0.1, 5)])
        prob = prob.with_(objective=(RewardKL(), Tracking(theta_ref=ref, s_ref=np.linspace(0, 1, 5),
                                                          joint_weights=(1.0, 2.0, 0.5), weight=0.3)))
    if kw.pop("effort", False):                      # terms integrated over time t: T is a point's variable too
        from ocp.terms import ControlEffort, RewardKL, Tracking
        ref = np.column_stack([np.linspace(0.3, 0.0, 5), np.linspace(-1.5, 0.0, 5), np.linspace(1.2, 0.1, 5)])
        terms = (RewardKL(), ControlEffort(weight=0.2))
        if not kw.get("free_time"):
            terms += (Tracking(theta_ref=ref, t_ref=np.linspace(0, prob.duration, 5), weight=0.1),)
        prob = prob.with_(objective=terms)
    superset = kw.get("user", False)                 # s_k T with s_0 = 0: a structural zero in the flat graph only
    if kw.pop("user", False):                        # a user's terms and path constraint (functions of t too)
        from ocp.terms import Expression, PathConstraint, RewardKL
        prob = prob.with_(
            objective=(RewardKL(), Expression(fn=lambda t, q, qd, qdd, u, zmp: qd[0] ** 2 + t * zmp, weight=0.3),
                       Expression(fn=lambda t, q, qd, qdd, u, zmp: (q[2] - q[1]) ** 2, over="end", name="end")),
            constraints=(PathConstraint(fn=lambda t, q, qd, qdd, u, zmp: ca.vertcat(u[0] * t, ca.sin(q[1]) * qdd[2]),
                                        lower=-5.0, upper=5.0, name="mine", s_from=0.2),))
    o = StandupOCP.for_problem(prob, OCPConfig(n_intervals=5, compiled="no", **kw))
    fns = derivative_functions(o, o._terms)
    nlp, mine = o._nlp, fns["nlp"]
    lam, sigma = ca.SX.sym("lam", nlp["g"].shape[0]), ca.SX.sym("sigma")
    lag = sigma * nlp["f"] + ca.dot(lam, nlp["g"])
    ref = {"fg": ca.Function("r", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]]),
           "grad_f": ca.Function("r", [nlp["x"], nlp["p"]], [nlp["f"], ca.gradient(nlp["f"], nlp["x"])]),
           "jac_g": ca.Function("r", [nlp["x"], nlp["p"]], [nlp["g"], ca.jacobian(nlp["g"], nlp["x"])]),
           "hess_lag": ca.Function("r", [nlp["x"], nlp["p"], sigma, lam], [ca.triu(ca.hessian(lag, nlp["x"])[0])])}
    fns["fg"] = ca.Function("m", [mine["x"], mine["p"]], [mine["f"], mine["g"]])
    rng = np.random.default_rng(7)
    x = o.initial_guess(prob) + rng.normal(0, 0.05, o._nw)
    pv = o.parameters(prob)
    lg = rng.normal(0, 1, nlp["g"].shape[0])
    for name, r in ref.items():
        args = (x, pv, 0.7, lg) if name == "hess_lag" else (x, pv)
        a, b = fns[name](*args), r(*args)
        a, b = (a, b) if isinstance(a, tuple) else ((a,), (b,))
        for u, v in zip(a, b):
            if name != "grad_f":                                                       # grad: densified
                assert u.sparsity().nnz() == v.sparsity().nnz() or (superset and u.sparsity().nnz() > v.sparsity().nnz()), name
            np.testing.assert_allclose(np.array(ca.densify(u)), np.array(ca.densify(v)), rtol=1e-12, atol=1e-13,
                                       err_msg=name)


def test_compiled_ocp_equals_the_virtual_machine_with_chair_and_hermite_simpson(tmp_path, monkeypatch):
    monkeypatch.setenv("STANDUP_CACHE_DIR", str(tmp_path))
    s = np.linspace(0, 1, 41)
    prob = hoap3_problem(s, 0.45 + 0.15 * np.sin(np.pi * s) ** 2)
    cfg = dict(n_intervals=6, transcription="hermite_simpson", chair=True)
    vm, cc = StandupOCP(OCPConfig(compiled="no", **cfg)), StandupOCP(OCPConfig(compiled="yes", **cfg))
    assert cc.library_note == "built" and cc.derivatives.startswith("assembled point by point")
    a, b = vm.solve(prob, verify=False), cc.solve(prob, verify=False)
    assert a.success and b.success and a.nit == b.nit
    assert b.kl == pytest.approx(a.kl, abs=1e-9) and b.q == pytest.approx(a.q, abs=1e-7)
    w = cc.solve(prob.with_(target=np.clip(prob.target * 1.03, 1e-3, 1)), warm_start=True, verify=False)
    assert w.success


def test_a_structure_not_separable_point_by_point_stays_in_the_virtual_machine(tmp_path, monkeypatch):
    monkeypatch.setenv("STANDUP_CACHE_DIR", str(tmp_path))
    o = StandupOCP(OCPConfig(n_intervals=4, compiled="yes", kl_variant="normalised"))
    assert o._library is None and list(tmp_path.iterdir()) == []
    assert o.library_note == ("CasADi's virtual machine: the compiled NLP needs a structure separable point by "
                              "point (not KL variant 'normalised' (not separable over the points))")


def test_the_key_is_made_without_the_derivatives_and_follows_the_structure():
    from ocp.separable import Blocks
    parts = {}
    for name, kw in (("a", {}), ("b", {}), ("chair", {"chair": True}), ("N", {"n_intervals": 5})):
        cfg = OCPConfig(n_intervals=kw.pop("n_intervals", 4), compiled="no", **kw)
        o = StandupOCP(cfg)
        parts[name] = Blocks(o, o._terms).key_parts()
    assert parts["a"] == parts["b"]
    assert parts["chair"] != parts["a"] and parts["N"] != parts["a"]


def test_compiled_ocp_with_a_tracking_term_equals_the_virtual_machine(tmp_path, monkeypatch):
    from ocp.terms import RewardKL, Tracking
    monkeypatch.setenv("STANDUP_CACHE_DIR", str(tmp_path))
    s = np.linspace(0, 1, 41)
    prob = hoap3_problem(s, 0.45 + 0.15 * np.sin(np.pi * s) ** 2)
    ref = np.column_stack([np.linspace(0.3, 0.0, 5), np.linspace(-1.5, 0.0, 5), np.linspace(1.2, 0.1, 5)])
    prob = prob.with_(objective=(RewardKL(), Tracking(theta_ref=ref, s_ref=np.linspace(0, 1, 5), weight=0.05)))
    vm = StandupOCP.for_problem(prob, OCPConfig(n_intervals=6, compiled="no"))
    cc = StandupOCP.for_problem(prob, OCPConfig(n_intervals=6, compiled="yes"))
    assert cc.library_note == "built"
    a, b = vm.solve(prob, verify=False), cc.solve(prob, verify=False)
    assert a.success and b.success and a.nit == b.nit
    assert b.objective == pytest.approx(a.objective, abs=1e-12) and b.kl == pytest.approx(a.kl, abs=1e-12)


@pytest.mark.parametrize("chair", [False, True])
def test_the_main_jobs_structures_compiled_equal_the_virtual_machine(tmp_path, monkeypatch, chair):
    """The suite runs the virtual machine (tests/conftest.py); users get the compiled NLP by default.
    At the main job's size (N = 100, trapezoidal; without and with the chair model) on the built-in
    cohort's target: the same iterations, optimum and trajectory, a cold solve and a warm re-solve."""
    from humans import build_cohort
    monkeypatch.setenv("STANDUP_CACHE_DIR", str(tmp_path))
    tg = build_cohort(n_trials=5).target
    prob = hoap3_problem(tg.s, tg.mean)
    vm, cc = StandupOCP(OCPConfig(compiled="no", chair=chair)), StandupOCP(OCPConfig(compiled="yes", chair=chair))
    assert cc.library_note == "built" and vm._library is None
    a, b = vm.solve(prob, verify=False), cc.solve(prob, verify=False)
    assert a.success and b.success and a.nit == b.nit
    assert b.kl == pytest.approx(a.kl, abs=1e-10) and b.q == pytest.approx(a.q, abs=1e-8)
    new = prob.with_(target=np.clip(tg.mean * 1.03, 1e-3, 1))
    wa, wb = vm.solve(new, warm_start=True, verify=False), cc.solve(new, warm_start=True, verify=False)
    assert wa.success and wb.success and wa.nit == wb.nit and wb.kl == pytest.approx(wa.kl, abs=1e-10)


def _generated_in_cwd(folder: Path, solver, extra=()) -> dict:
    """What CasADi's own generators write into the working directory (``folder``): its files' bytes."""
    import os
    old = os.getcwd()
    os.chdir(folder)
    try:
        solver.generate_dependencies("nlp.c")
        for i, e in enumerate(extra):
            e.generate(f"extra{i}.c")
    finally:
        os.chdir(old)
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def _nlpsol_with_derivatives():
    """An nlpsol handed its own gradient, Jacobian and Hessian (as StandupOCP's compiled NLP is) and those
    Functions, under the names CasADi's Ipopt interface gives them."""
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 2)
    f, g = (x[0] - p[0]) ** 2 + ca.sin(x[1]) * p[1], ca.vertcat(x[0] * x[1], x[0] + x[1])
    sig, lam = ca.SX.sym("sigma"), ca.SX.sym("lam", 2)
    grad_f = ca.Function("nlp_grad_f", [x, p], [f, ca.gradient(f, x)], ["x", "p"], ["f", "grad_f_x"])
    jac_g = ca.Function("nlp_jac_g", [x, p], [g, ca.jacobian(g, x)], ["x", "p"], ["g", "jac_g_x"])
    H = ca.triu(ca.hessian(sig * f + ca.dot(lam, g), x)[0])
    hess = ca.Function("nlp_hess_l", [x, p, sig, lam], [H], ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
    solver = ca.nlpsol("standup", "ipopt", {"x": x, "p": p, "f": f, "g": g},
                       {"grad_f": grad_f, "jac_g": jac_g, "hess_lag": hess, "print_time": False})
    return solver, (grad_f, jac_g, hess)


@pytest.mark.parametrize("handed", [False, True], ids=["plain nlpsol", "derivatives handed in"])
def test_generated_into_a_folder_is_what_casadi_writes_into_the_working_directory(tmp_path, handed):
    """ocp.cache.generate_into writes the files CasADi's generate_dependencies / generate would write
    into the working directory, byte for byte, without changing it (os.chdir is process-wide)."""
    from ocp.cache import generate_into
    solver, extra = _nlpsol_with_derivatives() if handed else (ca.nlpsol("nlp", "ipopt", _qp()), ())
    (tmp_path / "cwd").mkdir()
    (tmp_path / "into").mkdir()
    want = _generated_in_cwd(tmp_path / "cwd", solver, extra)
    assert set(want) == {"nlp.c"} | {f"extra{i}.c" for i in range(len(extra))}
    generate_into(tmp_path / "into", solver, extra)
    got = {p.name: p.read_bytes() for p in (tmp_path / "into").iterdir()}
    assert got.keys() == want.keys()
    for name in want:
        assert got[name] == want[name], name


def test_a_build_never_changes_the_working_directory(tmp_path, monkeypatch):
    """A library is generated and compiled inside the cache's folder: the process's working directory
    is not changed (another thread's relative paths stay the user's) and nothing is written into it."""
    import os
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)

    def refuse(path):
        raise AssertionError(f"os.chdir({path!r}) during a build")

    monkeypatch.setattr(os, "chdir", refuse)
    lib, how = compiled_library(_qp(7.0), tmp_path / "cache")
    assert how == "built" and lib.parent == tmp_path / "cache"
    assert _solve_lib(lib, [0.2, 0.3]) == pytest.approx(_qp_optimum([0.2, 0.3], 7.0), abs=1e-7)
    solver, extra = _nlpsol_with_derivatives()
    lib2, how2 = compiled_library(None, tmp_path / "cache", make_solver=lambda: (solver, extra), key_parts=["handed"])
    assert how2 == "built" and lib2.exists()
    assert os.getcwd() == str(work) and list(work.iterdir()) == []


def _fake_entry(folder: Path, key: str, mtime: float, size: int = 100) -> None:
    """An entry's three files (a library's bytes, its record, its lock) last touched at ``mtime``."""
    import os
    for ext, data in (("so", b"\x7fELF" + bytes(size)), ("json", b"{}"), ("lock", b"")):
        p = folder / f"{key}.{ext}"
        p.write_bytes(data)
        os.utime(p, (mtime, mtime))


def test_entries_and_clear_touch_only_the_caches_own_files(tmp_path):
    """The cache lists and removes only its own files (<sha256>.so / .json / .lock), least recently used
    first; a user's files in the folder, other names, a symbolic link named like an entry are kept."""
    import os
    from ocp.cache import clear, entries
    now = 1_800_000_000.0
    a, b, c = "a" * 64, "b" * 64, "c" * 64
    _fake_entry(tmp_path, a, now - 10 * 86400)
    _fake_entry(tmp_path, b, now - 2 * 86400, size=300)
    _fake_entry(tmp_path, c, now - 60)
    mine = {"notes.txt": b"keep", f"{'d' * 63}.so": b"x", f"{'E' * 64}.so": b"x", f"{a}.so.bak": b"x", f"{a}.c": b"x"}
    for name, data in mine.items():
        (tmp_path / name).write_bytes(data)
    (tmp_path / "elsewhere.so").write_bytes(b"target")
    os.symlink(tmp_path / "elsewhere.so", tmp_path / f"{'f' * 64}.so")
    es = entries(tmp_path)
    assert [e.key for e in es] == [a, b, c]
    assert es[1].size == 4 + 300 + 2 and [f.name for f in es[1].files] == [f"{b}.json", f"{b}.lock", f"{b}.so"]
    assert es[0].last_used == pytest.approx(now - 10 * 86400)
    # only those not used for 3 days
    removed, busy = clear(tmp_path, older_than_s=3 * 86400, now=now)
    assert [e.key for e in removed] == [a] and busy == []
    assert not any((tmp_path / f"{a}.{x}").exists() for x in ("so", "json", "lock"))
    assert [e.key for e in entries(tmp_path)] == [b, c]
    # all of them; everything not the cache's is still there
    removed, _ = clear(tmp_path, now=now)
    assert sorted(e.key for e in removed) == [b, c] and entries(tmp_path) == []
    for name, data in mine.items():
        assert (tmp_path / name).read_bytes() == data
    assert (tmp_path / f"{'f' * 64}.so").is_symlink() and (tmp_path / "elsewhere.so").read_bytes() == b"target"
    assert clear(tmp_path / "missing") == ([], []) and entries(tmp_path / "missing") == []
    with pytest.raises(ValueError, match="older_than_s"):
        clear(tmp_path, older_than_s=float("nan"))


def test_clear_keeps_an_entry_being_built_and_a_hit_records_its_use(tmp_path):
    """An entry whose lock is held (a build running in another process) is kept; a cache hit moves the
    entry's last use to now, so --older-than counts uses, not builds."""
    import fcntl
    import os
    import time as _time
    from ocp.cache import clear, entries
    lib, how = compiled_library(_qp(11.0), tmp_path)
    assert how == "built"
    key = lib.stem
    old = _time.time() - 30 * 86400
    for p in tmp_path.glob(f"{key}.*"):
        os.utime(p, (old, old))
    assert entries(tmp_path)[0].last_used == pytest.approx(old)
    assert compiled_library(_qp(11.0), tmp_path) == (lib, "hit")
    assert _time.time() - entries(tmp_path)[0].last_used < 60
    with open(tmp_path / f"{key}.lock", "w") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        removed, busy = clear(tmp_path)
    assert removed == [] and [e.key for e in busy] == [key] and lib.exists()
    removed, busy = clear(tmp_path)
    assert [e.key for e in removed] == [key] and busy == [] and not lib.exists()
    # rebuilt when next needed
    assert compiled_library(_qp(11.0), tmp_path) == (lib, "built")


def test_standup_cache_command(tmp_path, monkeypatch, capsys):
    """`standup cache` lists the folder's libraries, `--clear` removes them and nothing else; bad
    arguments and a cache path that is a file are exit 2 with the reason."""
    from standup.cli import main
    monkeypatch.setenv("STANDUP_CACHE_DIR", str(tmp_path / "c"))
    assert main(["cache"]) == 0
    assert "empty (no such folder yet)" in capsys.readouterr().out
    (tmp_path / "c").mkdir()
    now = __import__("time").time()
    _fake_entry(tmp_path / "c", "1" * 64, now - 5 * 86400, size=2_000_000)
    _fake_entry(tmp_path / "c", "2" * 64, now)
    (tmp_path / "c" / "mine.txt").write_text("keep")
    assert main(["cache", "--older-than", "1"]) == 0
    out = capsys.readouterr().out
    assert "2 libraries, 2.0 MB" in out and "not used for 1 days: 1 (2.0 MB)" in out
    assert main(["cache", "--clear", "--older-than", "1"]) == 0
    assert "removed 1 libraries (2.0 MB); 1 left" in capsys.readouterr().out
    assert main(["cache", "--clear"]) == 0
    assert "removed 1 libraries" in capsys.readouterr().out
    assert [p.name for p in (tmp_path / "c").iterdir()] == ["mine.txt"]
    assert main(["cache", "--older-than", "nan"]) == 2
    assert "--older-than" in capsys.readouterr().err
    (tmp_path / "f").write_text("x")
    monkeypatch.setenv("STANDUP_CACHE_DIR", str(tmp_path / "f"))
    assert main(["cache", "--clear"]) == 2
    assert "not a folder" in capsys.readouterr().err and (tmp_path / "f").read_text() == "x"


def _cleared_after_first_lookup(real):
    """(the answers seen, a compiled_library that removes the first library it finds right after finding
    it: another process's clear between the cache's check and the caller's load)."""
    calls = []

    def lookup(*args, **kwargs):
        lib, why = real(*args, **kwargs)
        calls.append(why)
        if len(calls) == 1 and lib is not None:
            lib.unlink()
        return lib, why
    return calls, lookup


def test_a_library_removed_between_lookup_and_load_is_rebuilt(tmp_path, monkeypatch):
    """Another process's `standup cache --clear` between the cache's check and the load: the OCP's
    library is looked up again (rebuilt) instead of failing; the solve is the virtual machine's."""
    import ocp.cache as cache
    real = cache.compiled_library
    calls, cleared_after_lookup = _cleared_after_first_lookup(real)

    monkeypatch.setattr(cache, "compiled_library", cleared_after_lookup)
    monkeypatch.setenv("STANDUP_CACHE_DIR", str(tmp_path))      # (the environment's folder wins over cache_dir)
    pr = hoap3_problem(np.linspace(0, 1, 41), np.linspace(0.2, 0.8, 41))
    o = StandupOCP(OCPConfig(n_intervals=6, compiled="yes", cache_dir=str(tmp_path)))
    assert calls == ["built", "built"] and o._library is not None and o._library.exists()
    monkeypatch.setattr(cache, "compiled_library", real)
    vm = StandupOCP(OCPConfig(n_intervals=6, compiled="no"))
    r, rv = o.solve(pr, verify=False), vm.solve(pr, verify=False)
    assert r.success and r.kl == pytest.approx(rv.kl, rel=1e-7)


@pytest.mark.parametrize("solver", ["riccati", "fatrop"])
def test_a_stagewise_library_removed_between_lookup_and_load_is_rebuilt(tmp_path, monkeypatch, solver):
    """The same for riccati's and fatrop's libraries: rebuilt once, the solve is the solver's own from an
    untouched build (fatrop ends in another local optimum than Ipopt's on this target, either way)."""
    import ocp.cache as cache
    real = cache.compiled_library
    calls, cleared_after_lookup = _cleared_after_first_lookup(real)

    monkeypatch.setenv("STANDUP_CACHE_DIR", str(tmp_path))
    pr = hoap3_problem(np.linspace(0, 1, 41), np.linspace(0.2, 0.8, 41))
    o = StandupOCP(OCPConfig(n_intervals=12, solver=solver, compiled="yes"))
    o._select(pr)
    monkeypatch.setattr(cache, "compiled_library", cleared_after_lookup)
    from ocp.fatrop import fatrop_for
    fo = fatrop_for(o, pr, solver)
    monkeypatch.setattr(cache, "compiled_library", real)
    assert calls == ["built", "built"] and fo.backend == solver and fo._library is not None and fo._library.exists()
    ref = StandupOCP(OCPConfig(n_intervals=12, solver=solver, compiled="yes")).solve(pr, verify=False)
    r = o.solve(pr, verify=False)
    assert ref.extra["library"] == "hit" and ref.extra["solver"] == solver
    assert r.success and r.extra["solver"] == solver and r.kl == pytest.approx(ref.kl, rel=1e-9)


def test_a_cleared_cache_under_a_running_process(tmp_path, monkeypatch):
    """`standup cache --clear` while a process runs: the riccati OCP that has loaded its library keeps
    solving (warm, cold, its threaded multi-start: the system keeps an unlinked library mapped), and a
    new OCP in the same process rebuilds the entry and gets the same numbers."""
    from ocp.cache import clear, entries
    monkeypatch.setenv("STANDUP_CACHE_DIR", str(tmp_path))
    pr = hoap3_problem(np.linspace(0, 1, 41), np.linspace(0.2, 0.8, 41))
    cfg = OCPConfig(n_intervals=12, solver="riccati", compiled="yes")
    o = StandupOCP(cfg)
    first = o.solve(pr, verify=False)
    assert first.success and first.extra["solver"] == "riccati"
    removed, kept = clear(tmp_path)
    assert removed and not kept and entries(tmp_path) == [] and not any(tmp_path.glob("*.so"))
    again = o.solve(pr, verify=False)
    warm = o.solve(pr, verify=False, warm_start=True)
    multi = o.solve_multistart(pr, starts=3, workers=2, verify=False)
    assert again.kl == first.kl and np.array_equal(again.q, first.q)
    assert warm.success and warm.kl == pytest.approx(first.kl, rel=1e-9)
    assert multi.success and multi.kl <= first.kl + 1e-12
    fresh = StandupOCP(cfg).solve(pr, verify=False)
    assert fresh.extra["solver"] == "riccati" and fresh.extra["library"] != "hit"
    assert fresh.kl == first.kl and np.array_equal(fresh.q, first.q)
    assert entries(tmp_path)
