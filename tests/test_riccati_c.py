"""The riccati core (ocp/c/riccati_kkt.c + riccati_ip.c) under AddressSanitizer and UndefinedBehaviorSanitizer.

A small driver (tests/c/riccati_driver.c) reads one call's inputs from a file, calls ``sip_solve``
and writes its outputs; it is compiled with the C that ``ocp.riccati._Generator`` writes for a
small problem's stage functions (the core appended) under ``-fsanitize=address,undefined``, every
array malloc'ed with exactly the length the call is given.  Each case: no sanitizer report, and the
outputs equal those of the same call through ctypes on the library ``ocp.riccati.compiled_library``
builds (the same code; the timings aside).  The inputs are the ones ``RiccatiSolver`` hands the core
(recorded from a real call), or raw ones where the Python layer would refuse them first.

Needs a C compiler with the sanitizers' runtime (gcc's libasan/libubsan, Debian's libgcc-12-dev, or
clang's, libclang-rt-14-dev); skipped with the reason otherwise.
"""
from __future__ import annotations

import ctypes
import os
import shutil
import struct
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from ocp import riccati
from ocp.cache import compiler

HERE = Path(__file__).resolve().parent
DRIVER = HERE / "c" / "riccati_driver.c"
MAGIC = 0x52494331
SAN = ("-fsanitize=address,undefined,float-cast-overflow", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer",
       "-g", "-O0")
#: what a sanitizer prints (ASan, LSan, UBSan)
REPORTS = ("ERROR: AddressSanitizer", "ERROR: LeakSanitizer", "runtime error:", "SUMMARY: UndefinedBehaviorSanitizer")
TIMINGS = [i for i, name in enumerate(riccati._STATS) if name.startswith("t_")]   # timings: differ run to run
STATUS = {v.split(" ")[0]: k for k, v in riccati.STATUS.items()}


def _sanitizer_cc() -> tuple[str | None, str]:
    """(a compiler whose -fsanitize=address,undefined links and runs, or None; why not)."""
    cands = [c for c in (compiler(), shutil.which("gcc"), shutil.which("clang")) if c]
    if not cands:
        return None, "no C compiler"
    why = []
    for cc in dict.fromkeys(cands):
        probe = Path(os.environ.get("TMPDIR", "/tmp")) / f"riccati_san_probe_{os.getpid()}"
        src = probe.with_suffix(".c")
        src.write_text("int main(void){return 0;}\n")
        try:
            run = subprocess.run([cc, *SAN, str(src), "-o", str(probe)], capture_output=True, text=True, timeout=60)
            if run.returncode == 0 and subprocess.run([str(probe)], capture_output=True, timeout=30).returncode == 0:
                return cc, ""
            why.append(f"{Path(cc).name}: {run.stderr.strip()[-200:] or 'the probe did not run'}")
        except (OSError, subprocess.SubprocessError) as exc:
            why.append(f"{Path(cc).name}: {exc}")
        finally:
            for f in (src, probe):
                f.unlink(missing_ok=True)
    return None, "no sanitizer runtime (Debian: apt-get install libgcc-12-dev or libclang-rt-14-dev): " + "; ".join(why)


SAN_CC = None                                # set by the module's fixture (probed once, not at collection)
pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler: the riccati solver is compiled C")


@pytest.fixture(scope="module", autouse=True)
def sanitizer_cc():
    global SAN_CC
    cc, why = _sanitizer_cc()
    if cc is None:
        pytest.skip(why)
    SAN_CC = cc
    return cc


# ---- problems (small stage-wise NLPs) ---------------------------------------------------------
def _di(nonlinear=False):
    """The double integrator of tests/test_riccati.py: x = (position, velocity), u = force;
    pk = (position target,), pg = (step h, end target); one path row u + x_1 / 2, terminal x_1."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    pk, pg = ca.SX.sym("pk", 1), ca.SX.sym("pg", 2)
    h = pg[0]
    acc = u[0] - ca.sin(x[0]) if nonlinear else u[0]
    F = ca.vertcat(x[0] + h * x[1] + h ** 2 / 2 * acc, x[1] + h * acc)
    f = (x[0] - pk[0]) ** 2 + 0.1 * x[1] ** 2 + 0.01 * u[0] ** 2
    stage = ca.Function("stage", [x, u, pk, pg], [f, F, ca.vertcat(u[0] + 0.5 * x[1])])
    terminal = ca.Function("terminal", [x, pk, pg], [10 * (x[0] - pg[1]) ** 2, ca.vertcat(x[1])])
    return stage, terminal


def _no_control():
    """nu = 0: x_k+1 = (1 - h) x_k, a decay; one path row x (bounded), cost to the stage's target."""
    x, u = ca.SX.sym("x", 1), ca.SX.sym("u", 0)
    pk, pg = ca.SX.sym("pk", 1), ca.SX.sym("pg", 2)
    decay = ca.vertcat(x[0] * (1 - pg[0]))
    stage = ca.Function("stage", [x, u, pk, pg], [(x[0] - pk[0]) ** 2, decay, ca.vertcat(x[0])])
    terminal = ca.Function("terminal", [x, pk, pg], [x[0] ** 2, ca.vertcat(x[0])])
    return stage, terminal


def _no_path():
    """ng = 0: a nonlinear pendulum-like chain, no path rows."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    pk, pg = ca.SX.sym("pk", 1), ca.SX.sym("pg", 2)
    h = pg[0]
    F = ca.vertcat(x[0] + h * x[1], x[1] + h * (u[0] - ca.sin(x[0])))
    stage = ca.Function("stage", [x, u, pk, pg], [(x[0] - pk[0]) ** 2 + 0.01 * u[0] ** 2, F, ca.SX(0, 1)])
    terminal = ca.Function("terminal", [x, pk, pg], [10 * (x[0] - pg[1]) ** 2, ca.SX(0, 1)])
    return stage, terminal


def _offset(C=1e8):
    """x_k+1 = u_k, no path rows, a constant C in each stage's objective (it moves nothing)."""
    x, u = ca.SX.sym("x", 1), ca.SX.sym("u", 1)
    pk, pg = ca.SX.sym("pk", 1), ca.SX.sym("pg", 2)
    stage = ca.Function("stage", [x, u, pk, pg], [C + (x[0] - pk[0]) ** 2 + 0.01 * u[0] ** 2, ca.vertcat(u[0]),
                                                  ca.SX(0, 1)])
    terminal = ca.Function("terminal", [x, pk, pg], [(x[0] - pg[1]) ** 2, ca.SX(0, 1)])
    return stage, terminal


PROBLEMS = {"di": _di, "nu0": _no_control, "ng0": _no_path,      # ng0: the nonlinear one
            "offset": _offset, "offset0": lambda: _offset(0.0)}


class Built:
    """One problem: the ctypes library (the cache's build) and the sanitized driver."""

    def __init__(self, name, folder: Path):
        self.stage, self.terminal = PROBLEMS[name]()
        self.nx, self.nu = self.stage.size1_in(0), self.stage.size1_in(1)
        self.ng = self.stage.size1_out(2)
        self.lib, note = riccati.compiled_library(self.stage, self.terminal, folder / "cache")
        assert self.lib is not None, note
        src = folder / f"{name}.c"
        gen = riccati._Generator(riccati.stage_ip_functions(self.stage, self.terminal))
        cwd = os.getcwd()
        try:                                    # CodeGenerator writes into the working folder
            os.chdir(folder)
            gen.generate_dependencies(src.name)
        finally:
            os.chdir(cwd)
        self.folder, self.src, self._exe = folder, src, None

    @property
    def exe(self) -> Path:
        """The sanitized driver (compiled on first use)."""
        if self._exe is None:
            self._exe = self.driver()
        return self._exe

    def driver(self, *defines: str) -> Path:
        """A sanitized driver built with ``defines`` (e.g. "SIP_FILTER=1")."""
        exe = self.folder / (f"{self.src.stem}_driver" + "".join("_" + d.replace("=", "") for d in defines))
        run = subprocess.run([SAN_CC, *SAN, *(f"-D{d}" for d in defines), str(DRIVER), str(self.src), "-o", str(exe),
                              "-lm"], capture_output=True, text=True, timeout=240)
        assert run.returncode == 0, run.stderr[-2000:]
        return exe

    def solver(self, N, options=None, warm=False, dense=False):
        return riccati.RiccatiSolver(self.lib, N, self.nx, self.nu, self.ng, _split(N), options, warm=warm,
                                     gap_pattern=None if dense else riccati.gap_pattern(self.stage))


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("riccati_san")
    cache = {}

    def get(name):
        if name not in cache:
            d = root / name
            d.mkdir()
            cache[name] = Built(name, d)
        return cache[name]
    return get


def _split(N, npk=1, npg=2):
    p = ca.SX.sym("p", npk * (N + 1) + npg)
    return ca.Function("split", [p], [ca.reshape(p[:npk * (N + 1)], npk, N + 1), p[npk * (N + 1):]])


def _params(N, T=2.0):
    s = np.linspace(0, 1, N + 1)
    return np.r_[s ** 2, T / N, 1.0]


# ---- one call's raw inputs --------------------------------------------------------------------
def record(solver: riccati.RiccatiSolver, call_real=True, **call) -> tuple[list, list]:
    """(dims, the 14 arrays) that ``solver(**call)`` hands sip_solve (copied before the call;
    ``call_real``: then the call is made, else skipped)."""
    seen = {}
    N, nx, ng = solver.N, solver.nx, solver.ng
    nw, nlam, ngt, nr = solver.nw, N * nx, (N + 1) * ng, solver.nr
    PK, pg = (np.asarray(v) for v in solver._split(call.get("p", 0.0)))    # the lengths of the buffers it passes
    sizes = [nx * (nx + solver.nu), PK.size, pg.size, nw, nw, ngt, ngt, nw, nlam, ngt, nw, nr,
             len(riccati._OPT_ORDER), len(riccati._STATS)]
    real = solver._fn

    def fake(dims, *ptrs):
        seen["dims"] = list(dims)
        dp = ctypes.POINTER(ctypes.c_double)          # (RiccatiSolver passes the addresses as ints: c_void_p)
        seen["arrays"] = [np.ctypeslib.as_array(ctypes.cast(p, dp), shape=(n,)).copy() if n else np.zeros(0)
                          for p, n in zip(ptrs, sizes)]
        return real(dims, *ptrs) if call_real else 0
    solver._fn = fake
    try:
        solver(**call)
    finally:
        solver._fn = real
    return seen["dims"], seen["arrays"]


def run_driver(exe: Path, dims, arrays, tmp: Path, timeout=60) -> tuple[int, list]:
    """The sanitized call: (status, the 14 arrays after it); fails the test on a sanitizer report."""
    inp, out = tmp / "in.bin", tmp / "out.bin"
    with open(inp, "wb") as fh:
        fh.write(struct.pack("<i7i", MAGIC, *dims))
        for a in arrays:
            if a is None:
                fh.write(struct.pack("<q", -1))
            else:
                a = np.ascontiguousarray(a, dtype="<f8")
                fh.write(struct.pack("<q", a.size) + a.tobytes())
    env = dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=0:exitcode=86",
               UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:exitcode=86")
    run = subprocess.run([str(exe), str(inp), str(out)], capture_output=True, text=True, timeout=timeout, env=env)
    if "LeakSanitizer has encountered a fatal error" in run.stderr:     # no ptrace (some containers): no leak check
        env["ASAN_OPTIONS"] = env["ASAN_OPTIONS"].replace("detect_leaks=1", "detect_leaks=0")
        run = subprocess.run([str(exe), str(inp), str(out)], capture_output=True, text=True, timeout=timeout, env=env)
    report = [r for r in REPORTS if r in run.stderr]
    assert not report and run.returncode == 0, f"sanitizer / driver (exit {run.returncode}):\n{run.stderr[-3000:]}"
    data = out.read_bytes()
    magic, status = struct.unpack_from("<ii", data, 0)
    assert magic == MAGIC
    pos, res = 8, []
    for _ in arrays:
        (n,) = struct.unpack_from("<q", data, pos)
        pos += 8
        if n < 0:
            res.append(None)
            continue
        res.append(np.frombuffer(data, "<f8", n, pos).copy())
        pos += 8 * n
    return status, res


def run_ctypes(lib: Path, dims, arrays) -> tuple[int, list]:
    """The same call in this process (the cache's library, as RiccatiSolver makes it)."""
    fn = ctypes.CDLL(str(lib)).sip_solve
    dp = ctypes.POINTER(ctypes.c_double)
    fn.argtypes = [ctypes.POINTER(ctypes.c_int)] + [dp] * 14
    fn.restype = ctypes.c_int
    work = [None if a is None else np.array(a, dtype=float) for a in arrays]
    ptrs = [None if a is None else a.ctypes.data_as(dp) for a in work]
    status = fn((ctypes.c_int * 7)(*dims), *ptrs)
    return status, work


def check_case(b: Built, dims, arrays, tmp: Path, compare=True) -> tuple[int, list]:
    """Sanitized run (no report), then the ctypes run: equal outputs (timings aside)."""
    status, out = run_driver(b.exe, dims, arrays, tmp)
    if compare:
        status2, out2 = run_ctypes(b.lib, dims, arrays)
        assert status == status2
        for i, (a, c) in enumerate(zip(out, out2)):
            if a is None:
                continue
            if i == 13:
                a, c = np.delete(a, TIMINGS), np.delete(c, TIMINGS)
            if Path(SAN_CC).name == Path(compiler()).name:
                assert np.array_equal(a, c, equal_nan=True), (i, np.max(np.abs(a - c)))
            else:                               # another compiler: the same arithmetic up to rounding
                assert np.allclose(a, c, rtol=1e-9, atol=1e-12, equal_nan=True), i
    stats = out[13]
    assert int(stats[1]) == status
    return status, out


def _bounds_di(N, fixed_end=True, box=True, u_max=2.0):
    nz, nw = 3, N * 3 + 2
    lbx, ubx = np.full(nw, -np.inf), np.full(nw, np.inf)
    if box:
        lbx[0:nw:3], ubx[0:nw:3] = -0.2, 1.05
    lbx[0:2] = ubx[0:2] = 0.0
    if fixed_end:
        lbx[N * nz:] = ubx[N * nz:] = (1.0, 0.0)
    nr = N * 3 + 1
    lbg, ubg = np.zeros(nr), np.zeros(nr)
    rows = np.r_[[k * 3 + 2 for k in range(N)], N * 3]
    lbg[rows], ubg[rows] = -u_max, u_max
    return lbx, ubx, lbg, ubg


def _di_call(N, **over):
    lbx, ubx, lbg, ubg = _bounds_di(N, **{k: over.pop(k) for k in ("fixed_end", "box", "u_max") if k in over})
    call = dict(x0=np.zeros(N * 3 + 2), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=_params(N))
    call.update(over)
    return call


def _status(out) -> str:
    return riccati.STATUS[int(out[13][1])].split(" ")[0]


# ---- good problems ----------------------------------------------------------------------------
@pytest.mark.parametrize("name,N", [("di", 20), ("di", 1), ("ng0", 10), ("ng0", 1), ("nu0", 6)])
def test_good_problems_are_clean_and_equal_ctypes(built, tmp_path, name, N):
    b = built(name)
    s = b.solver(N)
    nw, nr = s.nw, s.nr
    if name == "di":
        call = _di_call(N, u_max=1.5, fixed_end=N > 1)         # N = 1: x_1 = (1, 0) from rest is unreachable
    elif name == "ng0":
        lbx, ubx = np.full(nw, -np.inf), np.full(nw, np.inf)
        lbx[:2] = ubx[:2] = 0.0
        lbx[2:nw - 2:3], ubx[2:nw - 2:3] = -3.0, 3.0          # force limits as variable bounds
        call = dict(x0=np.zeros(nw), lbx=lbx, ubx=ubx, lbg=np.zeros(nr), ubg=np.zeros(nr), p=_params(N))
    else:                                                    # nu0: x_0 fixed at 1, path rows x in [0.1, 2]
        lbx, ubx = np.full(nw, -np.inf), np.full(nw, np.inf)
        lbx[0] = ubx[0] = 1.0
        lbg, ubg = np.zeros(nr), np.zeros(nr)
        lbg[1::2], ubg[1::2] = 0.1, 2.0                      # rows 1, 3, .. 2N - 1 and the last, 2N
        lbg[-1], ubg[-1] = 0.1, 2.0
        call = dict(x0=np.zeros(nw), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=np.r_[np.zeros(N + 1), 0.3, 0.0])
    dims, arrays = record(s, **call)
    # what the core was handed is the solver's own (the addresses go as ints: a temporary freed before the
    # call once handed it zeros for its options)
    assert np.array_equal(arrays[12], s._opts()) and np.array_equal(arrays[3], np.asarray(call["lbx"], dtype=float))
    status, out = check_case(b, dims, arrays, tmp_path)
    assert status == 0, riccati.STATUS[status]
    if name == "nu0":                                         # no freedom: x_k = 0.7^k, clipped by nothing
        assert np.allclose(out[7], 0.7 ** np.arange(N + 1), atol=1e-12)


def test_warm_start_is_clean(built, tmp_path):
    b = built("di")
    N = 15
    cold = b.solver(N)
    sol = cold(**_di_call(N, u_max=1.5))
    assert cold.stats()["success"]
    warm = b.solver(N, options=riccati.WARM_OPTIONS, warm=True)
    dims, arrays = record(warm, **_di_call(N, u_max=1.5, x0=sol["x"]), lam_x0=sol["lam_x"], lam_g0=sol["lam_g"])
    status, out = check_case(b, dims, arrays, tmp_path)
    assert status == 0 and out[13][0] <= 5


# ---- hostile inputs ---------------------------------------------------------------------------
HOSTILE = {
    # name: (expected status (a set), the call's changes)
    "nan_in_p": ({"Invalid_Number_Detected"}, lambda N: {"p": np.r_[np.full(N + 1, np.nan), 0.1, 1.0]}),
    "inf_in_pg": ({"Invalid_Number_Detected"}, lambda N: {"p": np.r_[np.zeros(N + 1), np.inf, 1.0]}),
    "no_fixed": ({"Solve_Succeeded"}, lambda N: {"fixed_end": False, "lbx": None}),
    "max_iter_0": ({"Maximum_Iterations_Exceeded"}, lambda N: {"options": {"max_iter": 0}}),
    "max_iter_1": ({"Maximum_Iterations_Exceeded"}, lambda N: {"options": {"max_iter": 1}}),
    "tol_tiny": ({"Maximum_Iterations_Exceeded", "Solve_Succeeded", "Line_Search_Failed", "Restoration_Failed"},
                 lambda N: {"options": {"tol": 1e-300, "max_iter": 40}}),
    "empty_path_bounds": ({"Solve_Succeeded"}, lambda N: {"u_max": np.inf}),
    "huge_bounds": ({"Solve_Succeeded"}, lambda N: {"box": False, "huge": 1e300}),
    "huger_bounds": ({"Solve_Succeeded"}, lambda N: {"box": False, "huge": 1.7e308}),
    "huge_path_bounds": ({"Solve_Succeeded"}, lambda N: {"u_max": 1e20}),
    "tiny_width_bound": ({"Solve_Succeeded"}, lambda N: {"width": 1e-10}),
    "tiny_width_path": ({"Solve_Succeeded"}, lambda N: {"path_width": 1e-13}),
    "infeasible_path": ({"Line_Search_Failed", "Maximum_Iterations_Exceeded", "Regularisation_Failed",
                         "Restoration_Failed"},
                        lambda N: {"u_max": 1e-3, "options": {"max_iter": 200}}),
}


def _hostile_call(b, N, spec):
    spec = dict(spec)
    opts = spec.pop("options", None)
    huge, width, pw = spec.pop("huge", None), spec.pop("width", None), spec.pop("path_width", None)
    drop_lbx = "lbx" in spec and spec.pop("lbx") is None
    call = _di_call(N, **spec)
    if drop_lbx:                                             # no fixed variable at all: x_0 only bounded
        call["lbx"][:2], call["ubx"][:2] = -1e-3, 1e-3
    if huge:
        free = ~(call["lbx"] == call["ubx"])
        call["lbx"][free], call["ubx"][free] = -huge, huge
    if width:                                                # the middle position boxed in [0.5, 0.5 + width]
        i = (N // 2) * 3
        call["lbx"][i], call["ubx"][i] = 0.5, 0.5 + width
    if pw:                                                   # a path row with [0.3, 0.3 + width]
        call["lbg"][2], call["ubg"][2] = 0.3, 0.3 + pw
    return b.solver(N, options=opts), call


@pytest.mark.parametrize("case", ["infeasible_path", "tol_tiny"])
def test_the_filter_grows_clean(built, tmp_path, case):
    """The filter starts with room for SIP_FILTER entries and doubles when full.  Built with room for
    one, it grows in these two cases (they hold up to 3 and 2 entries at once: counted by an
    instrumented build, 2026-12-15), clean under the sanitizers and with the default build's numbers."""
    b = built("di")
    solver, call = _hostile_call(b, 10, HOSTILE[case][1](10))
    dims, arrays = record(solver, call_real=False, **call)
    status1, out1 = run_driver(b.driver("SIP_FILTER=1"), dims, arrays, tmp_path)
    status, out = run_driver(b.exe, dims, arrays, tmp_path)
    assert status1 == status and riccati.STATUS[status].split(" ")[0] in HOSTILE[case][0]
    for i, (x, y) in enumerate(zip(out1, out)):
        if x is not None:
            if i == 13:
                x, y = np.delete(x, TIMINGS), np.delete(y, TIMINGS)
            assert np.array_equal(x, y, equal_nan=True), i


#: the cases that need a fix in the core (docs: the probe's report)
XFAIL: dict = {}          # findings 4 and 5 fixed (bounds >= 1e19 are none; bound relaxation, Schur refinement)


@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.xfail(strict=True, reason=XFAIL[c])) if c in XFAIL
                                  else c for c in sorted(HOSTILE)])
def test_hostile_inputs_are_clean(built, tmp_path, case):
    b = built("di")
    N = 10
    expect, make = HOSTILE[case]
    s, call = _hostile_call(b, N, make(N))
    dims, arrays = record(s, **call)
    status, out = check_case(b, dims, arrays, tmp_path)
    assert _status(out) in expect, (case, riccati.STATUS[status])
    z = out[7]
    if status == 0:                                          # a success: finite, within the bounds
        assert np.all(np.isfinite(z)) and np.all(np.isfinite(out[10])) and np.all(np.isfinite(out[11]))
        assert np.all(z >= arrays[3]) and np.all(z <= arrays[4])


def test_every_variable_fixed(built, tmp_path):
    """All of z fixed: consistent values (a trajectory of the dynamics) solve in no step;
    inconsistent ones are reported unreachable."""
    b = built("di")
    N = 5
    s = b.solver(N)
    h = _params(N)[-2]
    z = np.zeros(N * 3 + 2)
    x = np.array([0.0, 0.0])
    for k in range(N):                                       # u = 1: x_k+1 = A x_k + B
        z[3 * k:3 * k + 2], z[3 * k + 2] = x, 1.0
        x = np.array([x[0] + h * x[1] + h ** 2 / 2, x[1] + h])
    z[3 * N:] = x
    call = _di_call(N, u_max=5.0)
    call["lbx"], call["ubx"] = z.copy(), z.copy()
    status, out = check_case(b, *record(s, **call), tmp_path)
    assert _status(out) == "Solve_Succeeded", riccati.STATUS[status]
    assert np.array_equal(out[7], z)
    bad = z.copy()
    bad[3 * N] += 0.5
    call["lbx"], call["ubx"] = bad, bad.copy()
    status, out = check_case(b, *record(s, **call), tmp_path)
    assert _status(out) == "Fixed_Variable_Unreachable", riccati.STATUS[status]


def test_raw_bad_inputs_are_refused(built, tmp_path):
    """What the Python layer refuses first, straight to the core: a NaN bound, lbz == ubz == inf, an
    equality path row, bad dims; the core answers Invalid_Input, reads nothing it was not given."""
    b = built("di")
    N = 4
    dims, arrays = record(b.solver(N), **_di_call(N))
    for idx, pos, val in ((3, 4, np.nan), (3, 4, np.inf), (4, 5, -np.inf), (5, 0, 0.5)):
        a = [x.copy() for x in arrays]
        a[idx][pos] = val
        if idx == 3 and val == np.inf:
            a[4][pos] = np.inf                               # lbz == ubz == inf
        if idx == 5:
            a[6][0] = 0.5                                    # lbg == ubg: an equality path row
        status, _ = check_case(b, dims, a, tmp_path)
        assert status == STATUS["Invalid_Input"]
    for bad in ([0, 2, 1, 1, 1, 1, 2], [N, 0, 1, 1, 1, 1, 2], [N, 2, -1, 1, 1, 1, 2], [N, 2, 1, 1, 0, 1, 2],
                [N, 2, 1, -1, -1, 1, 2]):
        tiny = [np.zeros(0) for _ in arrays[:13]] + [np.zeros(len(riccati._STATS))]
        status, _ = check_case(b, bad, tiny, tmp_path)
        assert status == STATUS["Invalid_Input"]


def test_dense_pattern_null_jmask(built, tmp_path):
    """jmask NULL (documented: dense) gives the dense pattern's solve (and the sparse pattern the same point)."""
    b = built("ng0")
    N = 8
    nw, nr = 3 * N + 2, 2 * N
    lbx, ubx = np.full(nw, -np.inf), np.full(nw, np.inf)
    lbx[:2] = ubx[:2] = 0.0
    lbx[2:nw - 2:3], ubx[2:nw - 2:3] = -3.0, 3.0
    call = dict(x0=np.zeros(nw), lbx=lbx, ubx=ubx, lbg=np.zeros(nr), ubg=np.zeros(nr), p=_params(N))
    dims, arrays = record(b.solver(N, dense=True), **call)
    s1, o1 = check_case(b, dims, arrays, tmp_path)
    a = list(arrays)
    a[0] = None
    s2, o2 = check_case(b, dims, a, tmp_path)
    assert s1 == s2 == 0
    assert np.array_equal(o1[7], o2[7])
    s3, o3 = check_case(b, *record(b.solver(N), **call), tmp_path)
    assert s3 == 0 and np.max(np.abs(o3[7] - o1[7])) < 1e-8


def test_dims_whose_sizes_overflow_int_are_refused(built, tmp_path):
    """N * (nx + nu) past INT_MAX wraps to a small nw: the core must refuse the dims (Invalid_Input)
    before it reads an array (each given here at the wrapped, tiny length)."""
    b = built("di")
    N = 1431655766                                           # 3 N = 2^32 + 2: nw wraps to 4
    tiny = [np.zeros(6), np.zeros(4), np.zeros(2)] + [np.zeros(4)] * 10 + [np.zeros(len(riccati._STATS))]
    status, _ = run_driver(b.exe, [N, 2, 1, 1, 1, 1, 2], tiny, tmp_path)
    assert status == STATUS["Invalid_Input"]


def test_max_iter_out_of_int_range_is_refused(built, tmp_path):
    b = built("di")
    N = 4
    dims, arrays = record(b.solver(N), **_di_call(N))
    a = [x.copy() for x in arrays]
    a[12][riccati._OPT_ORDER.index("max_iter")] = 1e30
    status, _ = run_driver(b.exe, dims, a, tmp_path)
    assert status == STATUS["Invalid_Input"]


def test_nan_warm_multipliers_are_not_a_success(built, tmp_path):
    """A warm start at the optimum with NaN gap multipliers: the dual infeasibility is NaN, so the
    test must not call it solved (it does, at iteration 0, and returns the NaN multipliers)."""
    b = built("di")
    N = 10
    cold = b.solver(N)
    sol = cold(**_di_call(N, u_max=1.5))
    assert cold.stats()["success"]
    warm = b.solver(N, options=riccati.WARM_OPTIONS, warm=True)
    lam_g = sol["lam_g"].copy()
    lam_g[:] = np.nan
    with pytest.raises(ValueError, match="lam_g0 has 31 non-finite numbers"):      # Python refuses first
        warm(**_di_call(N, u_max=1.5, x0=sol["x"]), lam_x0=sol["lam_x"], lam_g0=lam_g)
    # the core alone: the same call with finite multipliers recorded, then NaN in them
    dims, arrays = record(warm, **_di_call(N, u_max=1.5, x0=sol["x"]), lam_x0=sol["lam_x"], lam_g0=sol["lam_g"])
    for idx in (8, 9):                                       # lam (the gap rows'), y (the path rows')
        a = [x.copy() if x is not None else None for x in arrays]
        a[idx][:] = np.nan
        status, out = check_case(b, dims, a, tmp_path)
        assert status == STATUS["Invalid_Input"]


def test_a_non_finite_start_is_refused(built, tmp_path):
    """NaN / inf in x0: a ValueError naming the entry (Python); the core alone: Invalid_Input."""
    b = built("di")
    N = 10
    call = _di_call(N)
    dims, arrays = record(b.solver(N), **call)
    bad = dict(call, x0=np.where(np.arange(3 * N + 2) % 2, np.nan, np.inf))
    with pytest.raises(ValueError, match=r"x0 has inf at 0 \(x_0\[0\]\)"):
        b.solver(N)(**bad)
    a = [x.copy() if x is not None else None for x in arrays]
    a[7][3] = np.nan
    status, _ = check_case(b, dims, a, tmp_path)
    assert status == STATUS["Invalid_Input"]


def test_dims_other_than_the_librarys_are_refused(built, tmp_path):
    """The double integrator's library (nx 2, nu 1, ng 1, npk 1, npg 2) called with nx = 1: the
    stage functions write 2 numbers of F per stage into a workspace sized for 1.  The core knows
    its functions' sizes (CasADi's *_sparsity_in/out): it must answer Invalid_Input."""
    b = built("di")
    N = 6
    with pytest.raises(ValueError, match=r"dimensions not the library's stage functions': nx = 1 \(the library's: 2\)"):
        riccati.RiccatiSolver(b.lib, N, 1, 1, 1, _split(N))
    # the core alone: a correct call recorded, then handed with nx = 1 (it must refuse before reading)
    dims, arrays = record(b.solver(N), **_di_call(N))
    for bad in ((N, 1) + tuple(dims[2:]), tuple(dims[:5]) + (dims[5] + 1, dims[6]), tuple(dims[:6]) + (dims[6] - 1,)):
        status, _ = run_driver(b.exe, list(bad), arrays, tmp_path)
        assert status == STATUS["Invalid_Input"]


@pytest.mark.skipif(shutil.which("valgrind") is None,
                    reason="valgrind is not installed (Debian: apt-get install valgrind)")
def test_memcheck_finds_no_uninitialised_read(built, tmp_path):
    """valgrind's memcheck on the driver built without sanitizers (what ASan does not see: a read
    of uninitialised memory), one nonlinear problem with a warm start, fixed ends and path limits."""
    b = built("di")
    exe = tmp_path / "plain_driver"
    src = b.src
    run = subprocess.run([SAN_CC, "-O0", "-gdwarf-4", str(DRIVER), str(src), "-o", str(exe), "-lm"],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-1000:]
    N = 8
    cold = b.solver(N)
    sol = cold(**_di_call(N, u_max=1.5))
    warm = b.solver(N, options=riccati.WARM_OPTIONS, warm=True)
    dims, arrays = record(warm, **_di_call(N, u_max=1.5, x0=sol["x"]), lam_x0=sol["lam_x"], lam_g0=sol["lam_g"])
    status0, ref = run_ctypes(b.lib, dims, arrays)
    inp, out = tmp_path / "in.bin", tmp_path / "out.bin"
    with open(inp, "wb") as fh:
        fh.write(struct.pack("<i7i", MAGIC, *dims))
        for a in arrays:
            fh.write(struct.pack("<q", a.size) + np.ascontiguousarray(a, dtype="<f8").tobytes())
    vg = subprocess.run(["valgrind", "--error-exitcode=99", "--track-origins=yes", "--leak-check=full",
                         "--errors-for-leak-kinds=definite", str(exe), str(inp), str(out)], capture_output=True,
                        text=True, timeout=120)
    assert vg.returncode == 0, vg.stderr[-3000:]
    assert "ERROR SUMMARY: 0 errors" in vg.stderr
    assert status0 == 0 and struct.unpack_from("<ii", out.read_bytes(), 0)[1] == 0


@pytest.mark.parametrize("name", ["offset0", "offset"])      # finding 8 (fixed: Ipopt's Compare_le)
def test_a_constant_in_the_objective_changes_nothing(built, name):
    """x_k+1 = u_k, x in [-10, 10], x_0 = 0: the same optimum with and without a constant 1e8 per stage
    (Ipopt on the same NLP: Solve_Succeeded in 6 iterations either way)."""
    b = built(name)
    N = 10
    s = riccati.RiccatiSolver(b.lib, N, 1, 1, 0, _split(N), gap_pattern=riccati.gap_pattern(b.stage))
    nw = s.nw
    lbx, ubx = np.full(nw, -10.0), np.full(nw, 10.0)
    lbx[0] = ubx[0] = 0.0
    out = s(x0=np.zeros(nw), lbx=lbx, ubx=ubx, lbg=np.zeros(s.nr), ubg=np.zeros(s.nr),
            p=np.r_[np.linspace(0, 1, N + 1), 0.1, 2.0])
    st = s.stats()
    assert st["success"], st["return_status"]
    # by hand: u_k-1 = x_k, so x_j (0 < j < N) appears in (x_j - t_j)^2 + 0.01 x_j^2 alone: x_j = t_j / 1.01;
    # x_N in 0.01 x_N^2 + (x_N - 2)^2: x_N = 2 / 1.01 (the bounds +-10 inactive)
    t = np.linspace(0, 1, N + 1)
    assert np.max(np.abs(out["x"][2::2] - np.r_[t[1:N], 2.0] / 1.01)) < 1e-6


@pytest.mark.parametrize("opts", [pytest.param(o, id=i)            # finding 6 (fixed: values checked)
    for i, o in (("tol_nan", {"tol": float("nan")}), ("tol_negative", {"tol": -1.0}),
                 ("max_iter_negative", {"max_iter": -5}), ("max_iter_huge", {"max_iter": 1e30}),
                 ("mu_init_zero", {"mu_init": 0.0}))])
def test_bad_option_values_are_named(built, opts):
    b = built("di")
    with pytest.raises(ValueError, match=list(opts)[0]):
        b.solver(4, options=opts)


def test_nan_warm_multipliers_through_python(built):
    """The Python side of finding 3: a refusal naming lam_g0, or at least no success with NaN in lam_g."""
    b = built("di")
    N = 10
    sol = b.solver(N)(**_di_call(N, u_max=1.5))
    warm = b.solver(N, options=riccati.WARM_OPTIONS, warm=True)
    try:
        out = warm(**_di_call(N, u_max=1.5, x0=sol["x"]), lam_x0=sol["lam_x"],
                   lam_g0=np.full(sol["lam_g"].size, np.nan))
    except ValueError as exc:
        assert "lam_g0" in str(exc)
        return
    assert not warm.stats()["success"] or np.all(np.isfinite(out["lam_g"]))


def test_a_split_of_another_N_is_refused(built, tmp_path):
    """A solver for N = 6 handed the split of N = 4: PK has 5 columns, the core reads 7.  The core
    cannot tell (a pointer); RiccatiSolver can: a ValueError naming split / PK before the call."""
    b = built("di")
    with pytest.raises(ValueError, match=r"split must give \(PK \(1 x 7\), pg\): it gives PK 1 x 5 for N = 6"):
        riccati.RiccatiSolver(b.lib, 6, 2, 1, 1, _split(4))


def test_the_restoration_phase_is_clean(built, tmp_path):
    """An end the force limit cannot reach (the double integrator with |u| <= 1e-3, HOSTILE's
    infeasible_path): the line search fails, the feasibility restoration phase (its own workspace, the
    extended recursion) runs under the sanitizers and ends Restoration_Failed."""
    b = built("di")
    s, call = _hostile_call(b, 10, {"u_max": 1e-3, "options": {"max_iter": 200}})
    status, out = check_case(b, *record(s, **call), tmp_path)
    assert _status(out) == "Restoration_Failed", riccati.STATUS[status]
    assert out[13][riccati._STATS.index("n_restoration")] >= 1
