"""Probe 10 (hostile): today's compile cache (ocp/cache.py: generate_into, entries, clear, the CLI's
``standup cache``), StandupOCP's structure lease (``_lease``, the ``_leased`` methods) and
identification compiled through the cache (hoap3/identify.py).

A case marked ``xfail(strict=True)`` is a finding: it asserts the good behaviour, so it flips (and
fails as XPASS) once the bug is fixed.  The other cases guard what is likely to regress.  Longer
reproducers (two processes racing, the shared run's ``standup identify`` twice):
bench/probe10_reproducers.py.
"""
from __future__ import annotations

import fcntl
import json
import math
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import ocp.cache as cache
from ocp.cache import clear, compiled_library, compiler, entries
from ocp.collocation import OCPConfig, StandupOCP
from ocp.problem import ProblemError
from ocp.terms import ControlEffort, PathConstraint

from conftest import need_shared, synthetic_problem, synthetic_target

ROOT = Path(__file__).resolve().parents[1]
N = 6
CLI = "import sys; from standup.cli import main; sys.exit(main(sys.argv[1:]))"
KEY = "ab" * 32                       # a name like a cache entry's (64 hex digits)


_target = synthetic_target


@pytest.fixture(scope="module")
def problem():
    return synthetic_problem()


def _run_threads(run, names, timeout=120.0):
    """``run(name)`` on one thread per name, all started then joined; none may still be running."""
    threads = [threading.Thread(target=run, args=(name,)) for name in names]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=timeout)
    assert not any(t.is_alive() for t in threads), "a thread still runs: a deadlock?"


def _hip_rate():
    return PathConstraint(lambda t, q, qd, qdd, u, zmp: qd[2], -5.0, 5.0, name="hip rate")


def _entry(folder: Path, key: str = KEY, so: bytes = b"\x7fELF not really") -> None:
    """A cache entry's .so and its (matching) .json record, as compiled_library writes them."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{key}.so").write_bytes(so)
    (folder / f"{key}.json").write_text(json.dumps({"size": len(so), "sha256": cache._sha256(folder / f"{key}.so")}))


def _tiny():
    """A small function and compiled_library's arguments to compile it into a cache (0.1 s)."""
    from ocp.fatrop_lib import _Generator
    x = ca.SX.sym("x", 2)
    fn = ca.Function("probe10_tiny", [x], [ca.sin(x[0]) * x[1]])
    return fn, dict(make_solver=lambda: _Generator([fn]), key_parts=[fn.serialize(), "tests/test_probe10"])


def _evaluates(fn, lib) -> bool:
    f = ca.external(fn.name(), str(lib))
    return abs(float(f([1.0, 2.0])) - 2.0 * math.sin(1.0)) < 1e-12


# ---------------------------------------------------------------------------------------------------
# 1. the compile cache: only its own files, never through a symlink, busy entries kept
# ---------------------------------------------------------------------------------------------------

# fixed (a63a170), was finding 1: the test guards it
def test_clear_keeps_a_users_file_whose_name_ends_in_a_newline(tmp_path):
    user = tmp_path / f"{KEY}.so\n"
    user.write_text("the user's notes")
    assert entries(tmp_path) == []
    clear(tmp_path)
    assert user.read_text() == "the user's notes"


def test_clear_keeps_users_files_of_other_names_extensions_case_and_folders(tmp_path):
    """Only <64 lowercase hex>.so/.json/.lock regular files go: upper case, other extensions, a
    folder or a symlink named like an entry's file stay (and the entry's own files go)."""
    _entry(tmp_path)
    kept = [tmp_path / f"{KEY.upper()}.so", tmp_path / f"{KEY}.SO", tmp_path / f"{KEY}.so.bak",
            tmp_path / f"{KEY[:-1]}.so", tmp_path / f"{KEY}.txt"]
    for p in kept:
        p.write_text("user")
    other = "cd" * 32
    (tmp_path / f"{other}.so").mkdir()                       # a folder named like an entry's library
    (tmp_path / f"{other}.so" / "inside.txt").write_text("user")
    target = tmp_path / "elsewhere.txt"
    target.write_text("user")
    (tmp_path / f"{other}.json").symlink_to(target)
    assert [e.key for e in entries(tmp_path)] == [KEY]
    removed, busy = clear(tmp_path)
    assert [e.key for e in removed] == [KEY] and busy == []
    assert all(p.read_text() == "user" for p in kept)
    assert (tmp_path / f"{other}.so" / "inside.txt").read_text() == "user"
    assert (tmp_path / f"{other}.json").is_symlink() and target.read_text() == "user"
    assert not (tmp_path / f"{KEY}.so").exists() and not (tmp_path / f"{KEY}.json").exists()


# fixed (a63a170), was finding 2: the test guards it
def test_clear_neither_writes_through_nor_removes_a_symlink_named_like_a_lock(tmp_path):
    folder = tmp_path / "cache"
    _entry(folder)
    outside = tmp_path / "outside" / "created-by-clear"
    outside.parent.mkdir()
    (folder / f"{KEY}.lock").symlink_to(outside)              # the user's (dangling) symlink
    clear(folder)
    assert not outside.exists()                               # nothing written through the symlink
    assert (folder / f"{KEY}.lock").is_symlink()              # and the symlink is not the cache's to remove


# fixed (a63a170), was finding 3: the test guards it
def test_clear_skips_a_folder_named_like_a_lock_and_clears_the_other_entries(tmp_path):
    _entry(tmp_path, KEY)
    (tmp_path / f"{KEY}.lock").mkdir()
    for k in ("00" * 32, "ff" * 32):
        _entry(tmp_path, k)
    removed, _ = clear(tmp_path)
    assert sorted(e.key for e in removed) == ["00" * 32, "ff" * 32]
    assert (tmp_path / f"{KEY}.lock").is_dir()


# fixed (a63a170), was finding 4: the test guards it
def test_clear_keeps_user_folders_named_like_build_leftovers(tmp_path):
    old = time.time() - 7 * 3600
    mine = [tmp_path / ".build.my-notes", tmp_path / ".config.so.old.tmp"]
    for d in mine:
        d.mkdir()
        (d / "mine.txt").write_text("user data")
        os.utime(d, (old, old))
    clear(tmp_path)
    assert all((d / "mine.txt").read_text() == "user data" for d in mine)


# fixed (a63a170), was finding 5: the test guards it
def test_entries_tolerate_a_file_another_process_removes_while_listing(tmp_path, monkeypatch):
    _entry(tmp_path, KEY)
    _entry(tmp_path, "00" * 32)
    is_symlink = Path.is_symlink

    def racing(self):       # another process's clear removes the file between the listing and the stat
        answer = is_symlink(self)
        if self.name == f"{KEY}.so":
            os.unlink(self)
        return answer

    monkeypatch.setattr(Path, "is_symlink", racing)
    got = entries(tmp_path)
    assert "00" * 32 in [e.key for e in got]


@pytest.mark.skipif(compiler() is None, reason="no C compiler")
# fixed (a63a170), was finding 6: the test guards it
def test_a_build_that_waited_for_a_clear_keeps_its_entry(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    folder.mkdir()
    fn, kw = _tiny()
    real_flock = fcntl.flock
    state = {"first": True}

    class Shim:                      # the real fcntl, and the other process's clear at the builder's flock
        LOCK_EX, LOCK_NB, LOCK_UN = fcntl.LOCK_EX, fcntl.LOCK_NB, fcntl.LOCK_UN

        @staticmethod
        def flock(fd, op):
            if op == fcntl.LOCK_EX and state["first"]:
                state["first"] = False
                clear(folder)         # a clear that found the lock file the builder just opened
            return real_flock(fd, op)

    real_write = cache.write_atomic

    def write_then_clear(path, content, *a, **k):
        out = real_write(path, content, *a, **k)
        if Path(path).suffix == ".so":
            clear(folder)             # the next clear, while the builder still holds its lock
        return out

    monkeypatch.setattr(cache, "fcntl", Shim)
    monkeypatch.setattr(cache, "write_atomic", write_then_clear)
    lib, why = compiled_library(None, folder, **kw)
    assert lib is not None, why
    assert why == "built" and cache._valid(lib, lib.with_suffix(".json"))


@pytest.mark.skipif(compiler() is None, reason="no C compiler")
# fixed (a63a170), was finding 2b: the test guards it
def test_a_build_does_not_truncate_a_file_through_a_symlinked_lock(tmp_path):
    fn, kw = _tiny()
    folder = tmp_path / "cache"
    folder.mkdir()
    mine = tmp_path / "thesis.tex"
    mine.write_text("two years of work")
    (folder / f"{cache._key_of(compiler(), kw['key_parts'])}.lock").symlink_to(mine)
    compiled_library(None, folder, **kw)
    assert mine.read_text() == "two years of work"


@pytest.mark.skipif(compiler() is None, reason="no C compiler")
# fixed (this commit), was finding 9: the test guards it
def test_a_library_cleared_between_lookup_and_load_is_rebuilt_or_interpreted(tmp_path, monkeypatch):
    from hoap3 import identify
    x = ca.SX.sym("x")
    fn = ca.Function("probe10_vanishing", [x], [3 * x])
    folder = tmp_path / "cache"
    from ocp.fatrop_lib import _Generator
    lib, why = compiled_library(None, folder, make_solver=lambda: _Generator([fn]),
                                key_parts=[fn.serialize(), "hoap3.identify"])        # built, not loaded here
    assert why == "built"
    monkeypatch.setenv("STANDUP_CACHE_DIR", str(folder))
    real_used = cache._used

    def used_then_cleared(meta):            # another process's `standup cache --clear` right after the check
        real_used(meta)
        clear(meta.parent)

    monkeypatch.setattr(cache, "_used", used_then_cleared)
    f = identify._compiled_function(fn)
    assert float(f(2.0)) == 6.0


# fixed (this commit), was finding 11: the test guards it
def test_standup_cache_does_not_count_a_failed_builds_lock_as_a_library(tmp_path, monkeypatch, capsys):
    from standup.cli import main
    fn, kw = _tiny()
    monkeypatch.setenv("STANDUP_CC", "/bin/false")
    monkeypatch.setenv("STANDUP_CACHE_DIR", str(tmp_path))
    lib, why = compiled_library(None, tmp_path, **kw)
    assert lib is None and "compiling failed" in why
    assert main(["cache"]) == 0
    out = capsys.readouterr().out
    assert "1 libraries" not in out and "empty" in out, out


@pytest.mark.skipif(compiler() is None, reason="no C compiler")
# fixed (this commit), was finding 12: the test guards it
def test_a_cache_folder_named_like_an_option_still_gives_a_working_library(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    fn, kw = _tiny()
    lib, why = compiled_library(None, Path("-dash"), **kw)
    assert lib is None or _evaluates(fn, lib), why


# fixed (this commit), was finding 12b: the test guards it
def test_a_compiler_that_writes_garbage_falls_back_to_the_virtual_machine(tmp_path, monkeypatch):
    from hoap3 import identify
    fake = tmp_path / "fakecc"
    fake.write_text('#!/bin/sh\nwhile [ "$1" != "-o" ]; do shift; done\necho garbage > "$2"\n')
    fake.chmod(0o755)
    monkeypatch.setenv("STANDUP_CC", str(fake))
    monkeypatch.setenv("STANDUP_CACHE_DIR", str(tmp_path / "cache"))
    x = ca.SX.sym("x")
    fn = ca.Function("probe10_garbage", [x], [5 * x])
    f = identify._compiled_function(fn)
    assert float(f(2.0)) == 10.0


@pytest.mark.skipif(compiler() is None, reason="no C compiler")
def test_cache_folder_odd_places_fall_back_or_hit_never_crash(tmp_path, monkeypatch):
    """A cache folder that is a file, an entry's .so that is a folder: no library, a reason, no crash;
    a corrupt record: rebuilt; a cache folder that cannot be written (simulated: we are root): a hit
    still works (its use not recorded)."""
    fn, kw = _tiny()
    afile = tmp_path / "afile"
    afile.write_text("user")
    lib, why = compiled_library(None, afile, **kw)
    assert lib is None and why.startswith("compiling failed") and afile.read_text() == "user"
    folder = tmp_path / "cache"
    lib, why = compiled_library(None, folder, **kw)
    assert why == "built" and _evaluates(fn, lib)
    meta = lib.with_suffix(".json")
    meta.write_text("{not json")                                        # a corrupt record: rebuilt
    lib2, why = compiled_library(None, folder, **kw)
    assert why == "built" and lib2 == lib and cache._valid(lib, meta)

    def refuse(*a, **k):
        raise PermissionError(13, "Read-only file system")

    monkeypatch.setattr(cache.os, "utime", refuse)
    monkeypatch.setattr(cache, "write_atomic", refuse)
    lib3, why = compiled_library(None, folder, **kw)
    assert why == "hit" and lib3 == lib
    monkeypatch.undo()
    other = tmp_path / "other"
    bad_key = cache._key_of(compiler(), kw["key_parts"])
    (other / f"{bad_key}.so").mkdir(parents=True)                       # a folder named like the library
    lib4, why = compiled_library(None, other, **kw)
    assert lib4 is None and "compiling failed" in why and (other / f"{bad_key}.so").is_dir()


def test_clear_older_than_edges(tmp_path):
    _entry(tmp_path)
    for bad in (-1.0, float("nan"), -float("inf")):
        with pytest.raises(ValueError, match="older_than_s"):
            clear(tmp_path, bad)
    assert clear(tmp_path, float("inf"))[0] == [] and clear(tmp_path, 1e308 * 86400.0)[0] == []
    assert [e.key for e in clear(tmp_path, 0.0)[0]] == [KEY]


# ---------------------------------------------------------------------------------------------------
# 2. the structure lease
# ---------------------------------------------------------------------------------------------------

def _same(r, want):
    assert r.success == want.success
    assert r.extra["terms"].keys() == want.extra["terms"].keys()
    for term, value in want.extra["terms"].items():
        assert r.extra["terms"][term] == pytest.approx(value, rel=1e-8, abs=1e-12), term
    assert r.objective == pytest.approx(want.objective, rel=1e-8)
    assert r.kl == pytest.approx(want.kl, rel=1e-8)


def test_exceptions_inside_leased_calls_release_the_lease(problem, monkeypatch):
    """A ProblemError, a KeyboardInterrupt from the solver call and one from the build of a new
    structure: the lease is back at 0, a thread of another structure waiting for it goes on, and the
    OCP gives its serial answers afterwards."""
    import ocp.collocation as collocation
    pe = problem.with_(objective=(ControlEffort(),))
    serial = StandupOCP(OCPConfig(n_intervals=N))
    want = {"kl": serial.solve(problem, verify=False), "effort": serial.solve(pe, verify=False)}
    ocp = StandupOCP(OCPConfig(n_intervals=N))
    ocp.solve(pe, verify=False)
    weak = problem.with_(u_max=problem.u_max * 1e-3)                    # infeasible: a ProblemError
    with pytest.raises(ProblemError):
        ocp.solve(weak, verify=False)
    assert ocp._lease_users == 0
    real_call = collocation._call
    entered = threading.Event()

    def interrupted(*a, **k):
        entered.set()
        time.sleep(0.2)                                  # the other thread is waiting by now
        raise KeyboardInterrupt

    monkeypatch.setattr(collocation, "_call", interrupted)
    other = {}
    waiter = threading.Thread(target=lambda: other.update(r=_wait_then_solve(ocp, pe, entered, real_call)))
    waiter.start()
    with pytest.raises(KeyboardInterrupt):
        ocp.solve(problem, verify=False)
    waiter.join(timeout=60)
    assert not waiter.is_alive() and "r" in other
    _same(other["r"], want["effort"])
    monkeypatch.setattr(collocation, "_call", real_call)
    calls = {"n": 0}

    def breaks_in_the_build(t, q, qd, qdd, u, zmp):     # fine for the precheck, interrupted in the build
        calls["n"] += 1
        if calls["n"] >= 2:
            raise KeyboardInterrupt
        return qd[2]

    with pytest.raises(KeyboardInterrupt):
        ocp.solve(problem.with_(constraints=(PathConstraint(breaks_in_the_build, -5.0, 5.0, name="x"),)),
                  verify=False)
    assert ocp._lease_users == 0
    _same(ocp.solve(problem, verify=False), want["kl"])
    _same(ocp.solve(pe, verify=False), want["effort"])
    assert ocp._lease_users == 0


def _wait_then_solve(ocp, pe, entered, real_call):
    import ocp.collocation as collocation
    entered.wait(timeout=30)
    collocation._call = real_call          # this thread's solve: the real solver (monkeypatch restores it)
    return ocp.solve(pe, verify=False)


def test_threads_of_three_structures_get_their_serial_answers(problem):
    """One thread per structure (KL, ControlEffort, a PathConstraint), three solves each, one OCP: every
    call waits for the others' structure and gets its serial answer (the cross-structure lease)."""
    probs = {"kl": problem, "effort": problem.with_(objective=(ControlEffort(),)),
             "path": problem.with_(constraints=(_hip_rate(),))}
    serial = StandupOCP(OCPConfig(n_intervals=N))
    want = {k: serial.solve(p, verify=False) for k, p in probs.items()}
    ocp = StandupOCP(OCPConfig(n_intervals=N))
    got, errors = [], []
    start = threading.Barrier(3)

    def run(name):
        try:
            start.wait(timeout=30)
            for _ in range(3):
                got.append((name, ocp.solve(probs[name], verify=False)))
        except Exception as exc:                          # noqa: BLE001 - reported below
            errors.append(exc)

    _run_threads(run, probs)
    assert not errors, errors
    assert len(got) == 9
    for name, r in got:
        _same(r, want[name])
        assert r.nit == want[name].nit
    assert ocp._lease_users == 0


SAME_STRUCTURE = """
import sys, threading, numpy as np
from ocp.collocation import OCPConfig, StandupOCP
from ocp.problem import hoap3_problem
s = np.linspace(0, 1, 41)
p = hoap3_problem(s, 0.45 + 0.15 * np.sin(np.pi * s) ** 2)
ocp = StandupOCP(OCPConfig(n_intervals=6))
want = ocp.solve(p, verify=False)
bar, bad = threading.Barrier(3), []
def run():
    bar.wait()
    for _ in range(4):
        r = ocp.solve(p, verify=False)
        if abs(r.kl - want.kl) > 1e-9 * abs(want.kl) or r.nit != want.nit:
            bad.append((r.kl, r.nit))
ts = [threading.Thread(target=run) for _ in range(3)]
[t.start() for t in ts]
[t.join() for t in ts]
print("bad", len(bad), bad[:3])
"""


# fixed (a63a170), was finding 0 (critical): the test guards it
def test_threads_of_one_structure_on_ipopt_do_not_crash_and_get_the_serial_answer():
    r = subprocess.run([sys.executable, "-c", SAME_STRUCTURE], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 0 and "bad 0 " in r.stdout, (r.returncode, r.stdout, r.stderr[-600:])


# fixed (a63a170), was finding 7: the test guards it
def test_a_call_of_another_structure_is_not_starved_by_a_busy_structure(problem):
    pe = problem.with_(objective=(ControlEffort(),))
    ocp = StandupOCP(OCPConfig(n_intervals=N))
    ocp.parameters(pe)
    ocp.parameters(problem)
    stop = time.perf_counter() + 2.0

    def busy():                                         # overlapping calls of the selected structure
        while time.perf_counter() < stop:
            with ocp._lease(problem):
                time.sleep(0.02)

    ts = [threading.Thread(target=busy) for _ in range(2)]
    ts[0].start()
    time.sleep(0.01)
    ts[1].start()
    time.sleep(0.05)
    t0 = time.perf_counter()
    with ocp._lease(pe):
        waited = time.perf_counter() - t0
    for t in ts:
        t.join(timeout=10)
    assert waited < 0.5, f"waited {waited:.2f} s"


def test_ipopt_multistart_with_two_workers_beside_a_waiting_structure(problem):
    """solve_multistart (Ipopt, 2 worker threads of its own) holding the KL structure while another
    thread's ControlEffort solve waits for it: both equal their serial answers, the lease back at 0."""
    pe = problem.with_(objective=(ControlEffort(),))
    serial = StandupOCP(OCPConfig(n_intervals=N))
    want_multi = serial.solve_multistart(problem, starts=3, verify=False, workers=2)
    want_effort = serial.solve(pe, verify=False)
    ocp = StandupOCP(OCPConfig(n_intervals=N))
    ocp.solve(pe, verify=False)
    got = {}
    with ocp._lease(problem):                 # the waiter starts while the KL structure is held
        waiter = threading.Thread(target=lambda: got.update(effort=ocp.solve(pe, verify=False)))
        waiter.start()
        got["multi"] = ocp.solve_multistart(problem, starts=3, verify=False, workers=2)
        assert "effort" not in got
    waiter.join(timeout=60)
    assert not waiter.is_alive()
    _same(got["multi"], want_multi)
    assert [r["kl"] for r in got["multi"].extra["multistart"]] == pytest.approx(
        [r["kl"] for r in want_multi.extra["multistart"]], rel=1e-8)
    _same(got["effort"], want_effort)
    assert ocp._lease_users == 0


# fixed (a63a170), was finding 10 (minor): the test guards it
def test_a_leased_call_of_a_non_problem_says_what_it_needs():
    ocp = StandupOCP(OCPConfig(n_intervals=N))
    for bad in (None, {"model": "fatip3"}):
        with pytest.raises(TypeError, match="StandupProblem"):
            ocp.solve(bad)
    assert ocp._lease_users == 0


def test_lease_overhead_does_not_grow_with_calls(problem):
    ocp = StandupOCP(OCPConfig(n_intervals=N))
    ocp.parameters(problem)

    def per_call(n):
        t0 = time.perf_counter()
        for _ in range(n):
            with ocp._lease(problem):
                pass
        return (time.perf_counter() - t0) / n

    first = min(per_call(2000) for _ in range(3))
    for _ in range(10):
        per_call(2000)
    later = min(per_call(2000) for _ in range(3))
    assert later < 2.0 * first + 5e-6 and later < 100e-6, (first, later)
    assert ocp._lease_users == 0 and ocp._lease_local.depth == 0


def test_riccati_from_two_threads_beside_ipopt_of_another_structure(problem):
    """riccati (the default structure) on two threads and a path-constrained problem (Ipopt) on a
    third, one OCP: each gets its serial answer; then solve_multistart with 2 workers beside it."""
    cfg = OCPConfig(n_intervals=N, solver="auto")       # riccati where it applies, else Ipopt
    pp = problem.with_(constraints=(_hip_rate(),))
    p2 = problem.with_(duration=2.8)
    serial = StandupOCP(cfg)
    want = {"a": serial.solve(problem, verify=False), "b": serial.solve(p2, verify=False),
            "path": serial.solve(pp, verify=False)}
    multi = serial.solve_multistart(problem, starts=3, verify=False, workers=2)
    ocp = StandupOCP(cfg)
    probs = {"a": problem, "b": p2, "path": pp}
    got, errors = [], []

    def run(name):
        try:
            for _ in range(2):
                got.append((name, ocp.solve(probs[name], verify=False)))
            if name == "a":
                got.append(("multi", ocp.solve_multistart(problem, starts=3, verify=False, workers=2)))
        except Exception as exc:                          # noqa: BLE001 - reported below
            errors.append(exc)

    _run_threads(run, probs)
    assert not errors, errors
    want["multi"] = multi
    assert len(got) == 7
    for name, r in got:
        _same(r, want[name])
        if name != "path":
            assert r.extra["solver"] == "riccati"
    assert ocp._lease_users == 0


def test_fatrop_bounds_hold_their_structure(problem):
    """FatropOCP.bounds (public, not leased): the stage-wise bounds of the default-structure problem
    even when the OCP has switched to another structure since (another thread's call, or this one's)."""
    from ocp.fatrop import fatrop_for
    ocp = StandupOCP(OCPConfig(n_intervals=N))
    fo = fatrop_for(ocp, problem, "riccati")
    before = fo.bounds(problem)
    ocp.solve(problem.with_(constraints=(_hip_rate(),)), verify=False)          # the OCP switches
    after = fo.bounds(problem)
    for a, b in zip(before, after):
        assert a.shape == b.shape and np.array_equal(a, b)


# ---------------------------------------------------------------------------------------------------
# 3. identification through the cache
# ---------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def window():
    from hoap3.identify import load_identification_data
    return load_identification_data(need_shared() / "data" / "hoap3", window=(0.5, 1.1))


def test_identification_without_a_working_compiler_runs_in_the_virtual_machine(window, tmp_path, monkeypatch):
    from hoap3 import identify
    monkeypatch.setattr(identify, "COMPILED", False)
    identify._PROBLEMS.clear()
    vm = identify.identify_lsq(window)
    monkeypatch.setattr(identify, "COMPILED", True)
    for i, cc in enumerate(("", "/bin/false", str(tmp_path / "no-such-cc"))):
        monkeypatch.setenv("STANDUP_CC", cc)
        monkeypatch.setenv("STANDUP_CACHE_DIR", str(tmp_path / f"cache{i}"))
        identify._PROBLEMS.clear()
        fit = identify.identify_lsq(window)
        assert fit.success and np.array_equal(fit.theta, vm.theta) and fit.rmse == vm.rmse, cc
        assert not list((tmp_path / f"cache{i}").glob("*.so"))
    identify._PROBLEMS.clear()


@pytest.mark.skipif(compiler() is None, reason="no C compiler")
# fixed (a63a170), was finding 8: the test guards it
def test_identification_compiles_into_the_configured_cache_folder(tmp_path):
    need_shared()
    (tmp_path / "xdg").mkdir()
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(f'[ocp]\ncache_dir = "{tmp_path / "configured"}"\n[identification]\nbootstrap = 2\ncv = false\n')
    env = {k: v for k, v in os.environ.items() if k != "STANDUP_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "xdg")
    r = subprocess.run([sys.executable, "-c", CLI, "identify", "--config", str(cfg), "--runs",
                        str(tmp_path / "runs")], capture_output=True, text=True, env=env, cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert len(list((tmp_path / "configured").glob("*.so"))) == 2
    assert not list((tmp_path / "xdg").rglob("*.so"))


@pytest.mark.skipif(compiler() is None, reason="no C compiler")
# fixed (this commit), was finding 13: the test guards it
def test_identification_compiled_off_after_a_compiled_fit_uses_the_virtual_machine(window, tmp_path, monkeypatch):
    from hoap3 import identify
    monkeypatch.setenv("STANDUP_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(identify, "COMPILED", True)
    identify._PROBLEMS.clear()
    identify.identify_lsq(window)
    monkeypatch.setattr(identify, "COMPILED", False)
    identify.identify_lsq(window)
    try:       # the fit with COMPILED off ran on a problem of its own (the last made), interpreted
        kinds = [pr._rmse_and_u.class_name() for pr in identify._PROBLEMS.values()]
    finally:
        identify._PROBLEMS.clear()
    assert kinds == ["External", "MXFunction"], kinds
