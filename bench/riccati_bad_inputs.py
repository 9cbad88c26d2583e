"""Hostile inputs to the riccati solver through Python (RiccatiSolver, FatropOCP(backend="riccati"),
StandupOCP(OCPConfig(solver="riccati")), the CLI with [ocp] solver = "riccati") and its disk cache;
each case in its own process (a crash or a hang is seen as one), with its outcome in one line:

    .venv/bin/python bench/riccati_bad_inputs.py            # every case
    .venv/bin/python bench/riccati_bad_inputs.py CASE ...   # some (names: --list)

Outcome: "error: <type>: <message>" (a clear refusal), "status: <solver status> ..." (the call
returned), "CRASH (signal n)", "HANG (> t s)".  The cache folder is $STANDUP_CACHE_DIR, else a
temporary folder of its own (shared by the cases; the cache cases use folders of their own).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
CASES: dict = {}


def case(fn):
    CASES[fn.__name__] = fn
    return fn


# ---- RiccatiSolver on the double integrator of tests/test_riccati_c.py ---------------------------
def _di(N=10, **kw):
    import test_riccati_c as T
    from ocp import riccati
    stage, term = T._di()
    lib, note = riccati.compiled_library(stage, term)
    assert lib is not None, note
    s = riccati.RiccatiSolver(lib, N, 2, 1, 1, T._split(N), kw.pop("options", None), warm=kw.pop("warm", False),
                              gap_pattern=riccati.gap_pattern(stage))
    return s, T._di_call(N, u_max=1.5), T


def _run(s, call):
    import numpy as np
    out = s(**call)
    st = s.stats()
    fin = all(np.all(np.isfinite(out[k])) for k in ("x", "lam_x", "lam_g", "g"))
    return f"status: {st['return_status'].split(' ')[0]} iter {st['iter_count']} f {float(out['f'][0]):.6g} " \
           f"outputs finite {fin}"


@case
def opt_max_iter_neg():
    s, call, _ = _di(options={"max_iter": -5})
    return _run(s, call)


@case
def opt_max_iter_huge():
    s, call, _ = _di(options={"max_iter": 1e30})
    return _run(s, call)


@case
def opt_tol_nan():
    s, call, _ = _di(options={"tol": float("nan"), "max_iter": 50})
    return _run(s, call)


@case
def opt_tol_negative():
    s, call, _ = _di(options={"tol": -1.0, "max_iter": 50})
    return _run(s, call)


@case
def opt_mu_init_zero():
    s, call, _ = _di(options={"mu_init": 0.0})
    return _run(s, call)


@case
def opt_mu_init_nan():
    s, call, _ = _di(options={"mu_init": float("nan")})
    return _run(s, call)


@case
def opt_bound_push_zero():
    s, call, _ = _di(options={"bound_push": 0.0})
    return _run(s, call)


@case
def opt_bound_push_one():
    s, call, _ = _di(options={"bound_push": 1.0})
    return _run(s, call)


@case
def opt_string_value():
    s, call, _ = _di(options={"max_iter": "7"})
    return _run(s, call)


@case
def warm_nan_lam_g():
    import numpy as np
    s, call, _ = _di()
    sol = s(**call)
    w, call, _ = _di(options={"mu_init": 1e-7, "bound_push": 1e-8}, warm=True)
    call["x0"] = sol["x"]
    return _run(w, dict(call, lam_x0=sol["lam_x"], lam_g0=np.full(sol["lam_g"].size, np.nan)))


@case
def warm_inf_lam_x():
    import numpy as np
    s, call, _ = _di()
    sol = s(**call)
    w, call, _ = _di(options={"mu_init": 1e-7, "bound_push": 1e-8}, warm=True)
    call["x0"] = sol["x"]
    return _run(w, dict(call, lam_x0=np.full(sol["lam_x"].size, np.inf), lam_g0=sol["lam_g"]))


@case
def warm_lam_wrong_length():
    s, call, _ = _di()
    sol = s(**call)
    w, call, _ = _di(warm=True)
    return _run(w, dict(call, lam_x0=sol["lam_x"][:-1], lam_g0=sol["lam_g"]))


@case
def threads_one_instance():
    """One RiccatiSolver instance called from 8 threads at once (each with its own parameters)."""
    import threading
    import numpy as np
    s, call, T = _di(N=30)
    call = T._di_call(30, u_max=1.5)
    params = [T._params(30, T=2.0 + 0.1 * i) for i in range(8)]
    serial = [s(**dict(call, p=p))["x"] for p in params]
    out = [None] * 8

    def run(i):
        for _ in range(20):
            out[i] = s(**dict(call, p=params[i]))["x"]
    th = [threading.Thread(target=run, args=(i,)) for i in range(8)]
    for t in th:
        t.start()
    for t in th:
        t.join()
    return f"status: equal to serial {all(np.array_equal(a, b) for a, b in zip(serial, out))}"


@case
def p_wrong_length():
    s, call, _ = _di()
    return _run(s, dict(call, p=call["p"][:-1]))


@case
def p_scalar():
    s, call, _ = _di()
    return _run(s, dict(call, p=0.2))


@case
def x0_2d():
    s, call, _ = _di()
    return _run(s, dict(call, x0=call["x0"].reshape(-1, 1)))


@case
def gap_row_bound_nonzero():
    s, call, _ = _di()
    call["ubg"][0] = 1.0
    return _run(s, call)


@case
def gap_pattern_wrong_shape():
    import numpy as np
    import test_riccati_c as T
    from ocp import riccati
    stage, term = T._di()
    lib, _ = riccati.compiled_library(stage, term)
    s = riccati.RiccatiSolver(lib, 10, 2, 1, 1, T._split(10), gap_pattern=np.ones(5))
    return _run(s, T._di_call(10))


@case
def gap_pattern_too_sparse():
    """A pattern missing a structural nonzero: the recursion uses a wrong Jacobian."""
    import numpy as np
    import test_riccati_c as T
    from ocp import riccati
    stage, term = T._di()
    lib, _ = riccati.compiled_library(stage, term)
    s = riccati.RiccatiSolver(lib, 10, 2, 1, 1, T._split(10), gap_pattern=np.eye(2, 3))
    ref = riccati.RiccatiSolver(lib, 10, 2, 1, 1, T._split(10))
    call = T._di_call(10, u_max=1.5)
    a, b = _run(s, call), ref(**call)
    return f"{a}; dense ref f {float(b['f'][0]):.6g} {ref.stats()['return_status'][:15]}"


@case
def dims_mismatch_library():
    """A solver built with nx, nu that are not the library's (RiccatiSolver cannot check)."""
    import test_riccati_c as T
    from ocp import riccati
    stage, term = T._di()
    lib, _ = riccati.compiled_library(stage, term)
    import numpy as np
    s = riccati.RiccatiSolver(lib, 10, 3, 1, 1, T._split(10))
    lbg, ubg = np.zeros(s.nr), np.zeros(s.nr)
    lbg[s._path_rows], ubg[s._path_rows] = -np.inf, np.inf
    return _run(s, dict(x0=np.zeros(s.nw), lbx=np.full(s.nw, -1.0), ubx=np.full(s.nw, 1.0), lbg=lbg, ubg=ubg,
                        p=T._params(10)))


@case
def dims_smaller_than_library():
    """nx = 1 on the nx = 2 library (finding 7): the stage functions write past the core's buffers."""
    import numpy as np
    import test_riccati_c as T
    from ocp import riccati
    stage, term = T._di()
    lib, _ = riccati.compiled_library(stage, term)
    s = riccati.RiccatiSolver(lib, 30, 1, 1, 1, T._split(30))
    lbg, ubg = np.zeros(s.nr), np.zeros(s.nr)
    lbg[s._path_rows], ubg[s._path_rows] = -np.inf, np.inf
    return _run(s, dict(x0=np.zeros(s.nw), lbx=np.full(s.nw, -1.0), ubx=np.full(s.nw, 1.0), lbg=lbg, ubg=ubg,
                        p=T._params(30)))


@case
def split_of_another_N():
    """A solver for N = 30 with the split of N = 10 (finding 9): the core reads past PK."""
    import test_riccati_c as T
    from ocp import riccati
    stage, term = T._di()
    lib, _ = riccati.compiled_library(stage, term)
    s = riccati.RiccatiSolver(lib, 30, 2, 1, 1, T._split(10))
    return _run(s, dict(T._di_call(30), p=T._params(10)))


# ---- the default OCP ---------------------------------------------------------------------------
def _default(**cfg):
    os.environ.setdefault("STANDUP_OCP_COMPILED", "no")
    from humans import build_cohort
    from ocp.collocation import OCPConfig, StandupOCP
    from ocp.problem import hoap3_problem
    tg = build_cohort().target
    return StandupOCP(OCPConfig(solver="riccati", **cfg)), tg, hoap3_problem


def _res(r, t0):
    return (f"status: success {r.success} kl {r.kl:.6g} solver {r.extra.get('solver')} "
            f"status {r.status!r} msg {str(r.message)[:60]!r} nit {r.nit} "
            f"violations {bool(r.extra.get('violations'))} {time.perf_counter() - t0:.2f} s")


@case
def ocp_default():
    o, tg, hp = _default()
    t0 = time.perf_counter()
    return _res(o.solve(hp(tg.s, tg.mean)), t0)


@case
def ocp_torque_far_too_tight():
    import numpy as np
    o, tg, hp = _default()
    base = hp(tg.s, tg.mean)
    prob = base.with_(u_max=np.asarray(base.u_max) * 0.02)
    t0 = time.perf_counter()
    return _res(o.solve(prob), t0)


@case
def ocp_torque_tight_no_precheck():
    """Limits that pass the static precheck (the seated knee needs 6.99 of 9 N m) but are tight for the motion."""
    import numpy as np
    o, tg, hp = _default()
    base = hp(tg.s, tg.mean)
    prob = base.with_(u_max=np.asarray(base.u_max) * 0.8)
    t0 = time.perf_counter()
    return _res(o.solve(prob), t0)


@case
def ocp_tight_torque_vs_ipopt():
    """riccati against Ipopt on torque limits 0.8x and 0.75x (a silent wrong number would show)."""
    import numpy as np
    o, tg, hp = _default()
    from ocp.collocation import OCPConfig, StandupOCP
    ip = StandupOCP(OCPConfig())
    base = hp(tg.s, tg.mean)
    out = []
    for f in (0.8, 0.75, 0.72):
        prob = base.with_(u_max=np.asarray(base.u_max) * f)
        try:
            a, b = o.solve(prob), ip.solve(prob)
            out.append(f"{f}: riccati {a.success} {a.kl:.8g} ({a.status[:20]}), ipopt {b.success} {b.kl:.8g}")
        except Exception as exc:
            out.append(f"{f}: {type(exc).__name__}: {str(exc)[:80]}")
    return "status: " + "; ".join(out)


@case
def ocp_end_outside_joint_limits():
    import numpy as np
    o, tg, hp = _default()
    base = hp(tg.s, tg.mean)
    q = np.array(base.q_end, dtype=float)
    q[1] += 2.5
    t0 = time.perf_counter()
    return _res(o.solve(base.with_(q_end=q)), t0)


@case
def ocp_duration_tiny():
    o, tg, hp = _default()
    t0 = time.perf_counter()
    return _res(o.solve(hp(tg.s, tg.mean, duration=0.05)), t0)


@case
def ocp_duration_tiny_ipopt():
    """The same problem with Ipopt (the reference behaviour)."""
    o, tg, hp = _default()
    from ocp.collocation import OCPConfig, StandupOCP
    o = StandupOCP(OCPConfig())
    t0 = time.perf_counter()
    return _res(o.solve(hp(tg.s, tg.mean, duration=0.05)), t0)


@case
def ocp_hip_torque_zero():
    import numpy as np
    o, tg, hp = _default()
    base = hp(tg.s, tg.mean)
    u = np.array(base.u_max, dtype=float)
    u[-1] = 0.0
    t0 = time.perf_counter()
    return _res(o.solve(base.with_(u_max=u)), t0)


@case
def ocp_zmp_margin_past_the_sole():
    o, tg, hp = _default()
    t0 = time.perf_counter()
    return _res(o.solve(hp(tg.s, tg.mean, zmp_margin=0.5)), t0)


@case
def ocp_duration_zero():
    o, tg, hp = _default()
    t0 = time.perf_counter()
    return _res(o.solve(hp(tg.s, tg.mean, duration=0.0)), t0)


@case
def ocp_max_iter_0():
    o, tg, hp = _default(max_iter=0)
    t0 = time.perf_counter()
    return _res(o.solve(hp(tg.s, tg.mean)), t0)


@case
def ocp_nan_param():
    import numpy as np
    o, tg, hp = _default()
    base = hp(tg.s, tg.mean)
    p = np.array(base.params, dtype=float)
    p[2] = np.nan
    t0 = time.perf_counter()
    return _res(o.solve(base.with_(params=p)), t0)


@case
def ocp_target_nan():
    import numpy as np
    o, tg, hp = _default()
    t = np.array(tg.mean, dtype=float)
    t[5] = np.nan
    t0 = time.perf_counter()
    return _res(o.solve(hp(tg.s, t)), t0)


@case
def ocp_multistart_workers():
    o, tg, hp = _default()
    prob = hp(tg.s, tg.mean)
    out = []
    ref = None
    for w in (1, 2, 3, 4, 8):
        t0 = time.perf_counter()
        r = o.solve_multistart(prob, 8, workers=w, verify=False)
        kls = [m["kl"] for m in r.extra["multistart"]]
        ref = ref or kls
        out.append(f"w{w}: {time.perf_counter() - t0:.2f}s same {kls == ref}")
    return "status: " + ", ".join(out)


@case
def fatrop_riccati_options_bad():
    o, tg, hp = _default()
    from ocp.fatrop import FatropOCP
    fo = FatropOCP(o, options={"max_iter": -1, "tol": float("nan")}, backend="riccati")
    r = fo.solve(hp(tg.s, tg.mean))
    return f"status: success {r['success']} {r.get('iterations')} {str(r.get('status', r.get('return_status')))[:40]}"


# ---- the CLI -----------------------------------------------------------------------------------
def _cli(toml: str, tmp: Path):
    cfg = tmp / "my.toml"
    cfg.write_text(textwrap.dedent(toml))
    env = dict(os.environ, STANDUP_OCP_COMPILED=os.environ.get("STANDUP_OCP_COMPILED", "no"))
    run = subprocess.run([str(ROOT / ".venv" / "bin" / "standup"), "run", "--config", str(cfg), "--runs",
                          str(tmp / "runs")], capture_output=True, text=True, timeout=900, env=env, cwd=tmp)
    tail = (run.stderr.strip().splitlines() or [""])[-1][:200]
    return f"status: exit {run.returncode}; stderr: {tail!r}"


@case
def cli_solver_riccati_max_iter_0():
    with tempfile.TemporaryDirectory() as d:
        return _cli("""
        [ocp]
        solver = "riccati"
        max_iter = 0
        starts = 1
        [baseline]
        enabled = false
        [identification]
        enabled = false
        """, Path(d))


@case
def cli_solver_riccati_default_deploy():
    """[ocp] solver = "riccati" with the rest default: [deploy] chair_model = true needs the chair OCP."""
    with tempfile.TemporaryDirectory() as d:
        return _cli("""
        [ocp]
        solver = "riccati"
        starts = 1
        [baseline]
        enabled = false
        [identification]
        enabled = false
        """, Path(d))


@case
def cli_solver_riccati_no_chair():
    with tempfile.TemporaryDirectory() as d:
        return _cli("""
        [ocp]
        solver = "riccati"
        starts = 2
        [deploy]
        chair_model = false
        [baseline]
        enabled = false
        [identification]
        enabled = false
        [mujoco]
        enabled = false
        """, Path(d))


@case
def cli_solver_riccati_tiny_duration():
    with tempfile.TemporaryDirectory() as d:
        return _cli("""
        [problem]
        duration_s = 0.05
        [ocp]
        solver = "riccati"
        starts = 1
        [deploy]
        chair_model = false
        [mujoco]
        enabled = false
        [baseline]
        enabled = false
        [identification]
        enabled = false
        """, Path(d))


# ---- the cache ---------------------------------------------------------------------------------
def _fresh_lib(folder):
    import test_riccati_c as T
    from ocp import riccati
    os.environ.pop("STANDUP_CACHE_DIR", None)
    stage, term = T._di()
    return riccati.compiled_library(stage, term, folder), (stage, term)


@case
def cache_truncated_library():
    import test_riccati_c as T
    from ocp import riccati
    with tempfile.TemporaryDirectory() as d:
        (lib, note), (st, te) = _fresh_lib(d)
        data = lib.read_bytes()
        lib.write_bytes(data[:len(data) // 3])
        lib2, note2 = riccati.compiled_library(st, te, d)
        s = riccati.RiccatiSolver(lib2, 10, 2, 1, 1, T._split(10))
        return f"{note} -> truncated -> {note2}; " + _run(s, T._di_call(10, u_max=1.5))


@case
def cache_corrupted_same_size():
    import test_riccati_c as T
    from ocp import riccati
    with tempfile.TemporaryDirectory() as d:
        (lib, note), (st, te) = _fresh_lib(d)
        data = bytearray(lib.read_bytes())
        for i in range(len(data) // 2, len(data) // 2 + 4096):
            data[i] = 0xCC
        lib.write_bytes(bytes(data))
        lib2, note2 = riccati.compiled_library(st, te, d)
        s = riccati.RiccatiSolver(lib2, 10, 2, 1, 1, T._split(10))
        return f"{note} -> corrupted -> {note2}; " + _run(s, T._di_call(10, u_max=1.5))


@case
def cache_truncated_with_matching_record():
    """The .so truncated and its .json rewritten to match (what ocp.cache cannot tell from a good
    file): ctypes refuses to load it (OSError), named?"""
    import hashlib
    import test_riccati_c as T
    from ocp import riccati
    with tempfile.TemporaryDirectory() as d:
        (lib, note), (st, te) = _fresh_lib(d)
        data = lib.read_bytes()[:2000]
        lib.write_bytes(data)
        meta = lib.with_suffix(".json")
        rec = json.loads(meta.read_text())
        rec.update(size=len(data), sha256=hashlib.sha256(data).hexdigest())
        meta.write_text(json.dumps(rec))
        lib2, note2 = riccati.compiled_library(st, te, d)
        s = riccati.RiccatiSolver(lib2, 10, 2, 1, 1, T._split(10))
        return _run(s, T._di_call(10))


@case
def cache_read_only_folder():
    import stat
    with tempfile.TemporaryDirectory() as d:
        ro = Path(d) / "ro"
        ro.mkdir()
        ro.chmod(stat.S_IRUSR | stat.S_IXUSR)
        (lib, note), _ = _fresh_lib(ro)
        root = os.geteuid() == 0
        ro.chmod(stat.S_IRWXU)
        why = " (as root: permissions do not bind)" if root else ""
        return f"status: lib {lib is not None}; note {note[:120]!r}{why}"


@case
def cache_dir_unwritable_fs():
    """A cache folder that cannot be made (under /proc: read-only even for root)."""
    (lib, note), _ = _fresh_lib("/proc/standup-riccati-cache")
    return f"status: lib {lib is not None}; note {note[:160]!r}"


@case
def ocp_riccati_cache_unwritable():
    """solver = "riccati" with no library possible: what the user is told, what solves instead."""
    os.environ["STANDUP_CACHE_DIR"] = "/proc/standup-riccati-cache"
    o, tg, hp = _default()
    t0 = time.perf_counter()
    r = o.solve(hp(tg.s, tg.mean))
    return _res(r, t0) + f" library note {str(r.extra.get('library'))[:160]!r}"


@case
def cache_two_processes_build():
    with tempfile.TemporaryDirectory() as d:
        code = ("import sys; sys.path[:0] = [%r, %r]; import os; os.environ.pop('STANDUP_CACHE_DIR', None); "
                "import test_riccati_c as T; from ocp import riccati; s, t = T._di(); "
                "print(riccati.compiled_library(s, t, %r)[1])" % (str(ROOT), str(ROOT / "tests"), d))
        procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True) for _ in range(2)]
        outs = [p.communicate(timeout=300) for p in procs]
        notes = sorted(o[0].strip() for o in outs)
        files = sorted(p.name.split(".")[-1] for p in Path(d).iterdir())
        return f"status: notes {notes}; files {files}; stderr {[o[1][-100:] for o in outs if o[1]]}"


def run_case(name: str, timeout: float) -> str:
    t0 = time.perf_counter()
    try:
        run = subprocess.run([sys.executable, __file__, "--one", name], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return f"HANG (> {timeout:.0f} s)"
    dt = time.perf_counter() - t0
    if run.returncode < 0:
        return f"CRASH (signal {-run.returncode}) {run.stderr.strip()[-300:]}"
    lines = run.stdout.strip().splitlines()
    last = lines[-1] if lines else f"(no output; exit {run.returncode}) {run.stderr.strip()[-300:]}"
    return f"{last}  [{dt:.1f} s]"


def main(argv):
    if argv[:1] == ["--list"]:
        print("\n".join(CASES))
        return 0
    if argv[:1] == ["--one"]:
        own = Path(tempfile.gettempdir()) / f"standup-riccati-probe-{os.getuid()}"
        os.environ.setdefault("STANDUP_CACHE_DIR", str(own))
        try:
            print(CASES[argv[1]]())
        except Exception as exc:        # the outcome being probed: which error, with which message
            print(f"error: {type(exc).__name__}: {str(exc)[:300]}")
        return 0
    names = argv or list(CASES)
    for n in names:
        print(f"{n}: {run_case(n, 900 if n.startswith(('cli', 'ocp_multi')) else 300)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
