"""The generated C and the generator: CONSISTENCY and CONTRACTS, not correctness.

Consistency: the generated C, the CasADi functions and SymPy lambdify come from the *same* derivation,
so their agreement (to 1e-12) proves the translation SymPy -> CasADi -> C and the code generation
(layout, prefixes, strict C99, no heap), not the physics; a wrong equation of motion would pass here.
Correctness rests on tests/test_derive_symbolic.py (appendix, hand-derived closed forms, an independent
Newton-Euler, energy conservation).  Contracts: the C status codes on hand-chosen bad inputs, the
header, the staleness check, `--out` never touching a user's files, bad models files, the build cache's
ownership checks, the doctest of generated/, and the fuzz target over its seeds (docs/codegen.md,
"What each test proves")."""
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
import sympy as sp

import generated
from derive import ModelSpec, SpecError, casadi_functions, derive, load_specs
from derive.codegen import check_generated, model_hash, write_generated
from conftest import ROOT, random_params, random_states, rel_err

HARNESS = ROOT / "tests" / "c" / "generated_harness.c"
K = 1000


def gcc(args, **kw):
    proc = subprocess.run(["gcc", *map(str, args)], capture_output=True, text=True, **kw)
    assert proc.returncode == 0, f"gcc {' '.join(map(str, args))}\n{proc.stderr}"
    return proc


def shipped_spec(name):
    """The committed model ``name`` of derive/models.toml (fatip3; hoap3seg and chain4: 2-D COM offsets
    and inertias, 3 and 4 links)."""
    return {s.name: s for s in load_specs(ROOT / "derive" / "models.toml")}[name]


def build_harness(name, root, out, flags):
    man = generated.manifest(name, root)
    exe = out / f"harness_{name}_{abs(hash(tuple(flags)))}"
    gcc([*generated.STRICT_CFLAGS, *flags, f"-I{generated.model_dir(name, root)}", f"-DMODEL={name}",
         f'-DMODEL_H="{name}.h"', f"-DNQ={man['spec']['n_links']}", f"-DNP={len(man['params'])}",
         HARNESS, *generated.sources(name, root), "-o", exe, "-lm"])
    return exe


def run_harness(exe, spec, rng, k=K, inputs=None):
    """Every public function at k random states (or at ``inputs`` = (q, qd, qdd, tau, p), k rows each)."""
    n = spec.n_links
    if inputs is None:
        q, qd, qdd = random_states(n, k, rng)
        tau = rng.uniform(-10, 10, (k, n))
        p = np.array([random_params(spec, rng) for _ in range(k)])
    else:
        q, qd, qdd, tau, p = inputs
        k = q.shape[0]
    text = "\n".join(" ".join(f"{v:.17g}" for v in row) for row in np.hstack([q, qd, qdd, tau, p]))
    env = dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=1", UBSAN_OPTIONS="halt_on_error=1")
    proc = subprocess.run([str(exe)], input=text + "\n", capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    rows = np.array([[float(v) for v in line.split()] for line in proc.stdout.splitlines()])
    assert rows.shape[0] == k
    sizes = [("status", 8), ("tau", n), ("u", n), ("qdd", n), ("x_zmp", 1), ("f", 2), ("com", 2),
             ("com_vel", 2), ("H", n * n), ("bias", n), ("G", n), ("A", 4 * n * n), ("B", 2 * n * n),
             ("id_zmp.tau", n), ("id_zmp.u", n), ("id_zmp.x_zmp", 1), ("id_zmp.f", 2)]
    out, c = {}, 0
    for key, size in sizes:
        out[key] = rows[:, c:c + size]
        c += size
    assert c == rows.shape[1]
    return (q, qd, qdd, tau, p), out


def casadi_reference(fns, inputs):
    q, qd, qdd, tau, p = inputs
    k, n = q.shape
    x = np.empty((k, 2 * n))
    x[:, 0::2], x[:, 1::2] = q, qd

    def ev(key, *args):
        res = fns[key].map(k)(*[a.T for a in args])
        res = res if isinstance(res, (list, tuple)) else [res]
        return [np.asarray(v).T for v in res]

    def matrix(key, out, *args):     # row-major flattening of a matrix output, state by state
        return np.stack([np.asarray(fns[key](*[a[i] for a in args])[out]).reshape(-1) for i in range(k)])

    ref = {}
    ref["tau"], ref["u"] = ev("id", q, qd, qdd, p)
    ref["qdd"], = ev("fd", q, qd, tau, p)
    ref["x_zmp"], ref["f"] = ev("zmp", q, qd, qdd, p)
    ref["com"], ref["com_vel"] = ev("com", q, qd, p)
    _, ref["bias"], ref["G"] = ev("terms", q, qd, p)
    ref["H"] = matrix("terms", 0, q, qd, p)
    ref["A"] = matrix("lin", 0, x, tau, p)
    ref["B"] = matrix("lin", 1, x, tau, p)
    return ref


def sympy_reference(sym, inputs):
    q, qd, qdd, tau, p = inputs
    args = [*sym.q, *sym.qd, *sym.qdd, *sym.runtime_params()]
    cols = [*q.T, *qd.T, *qdd.T, *p.T]

    def lam(exprs):
        exprs = list(exprs) if isinstance(exprs, sp.MatrixBase) else [exprs]
        return np.column_stack([np.broadcast_to(sp.lambdify(args, e, "numpy")(*cols), (q.shape[0],))
                                for e in exprs])

    xc, zc, xcd, zcd = sym.com
    return {"tau": lam(sym.tau), "u": lam(sym.joint_torques), "x_zmp": lam(sym.zmp),
            "f": lam(sp.Matrix(sym.ground_force)), "com": lam(sp.Matrix([xc, zc])),
            "com_vel": lam(sp.Matrix([xcd, zcd])), "H": lam(sym.H), "bias": lam(sym.bias), "G": lam(sym.G)}


def assert_outputs_close(c_out, ref, ok_zmp, tol=1e-12, solve_tol=None):
    """Every output of the C within ``tol`` of ``ref`` relative to its largest entry (per state); the ZMP
    through its moment x_zmp F_z, relative to the sample's largest moment (x_zmp = moment / F_z divides
    by F_z, which passes near 0 at random accelerations and would amplify any rounding difference);
    the forward dynamics and the linearisation within ``solve_tol`` (default ``tol``)."""
    for key, val in ref.items():
        if key == "x_zmp":
            mom_c = (c_out["x_zmp"] * c_out["f"][:, 1:])[ok_zmp].reshape(1, -1)
            mom_r = (val * ref["f"][:, 1:])[ok_zmp].reshape(1, -1)
            assert rel_err(mom_c, mom_r) <= tol, "x_zmp F_z"
        else:
            limit = solve_tol if solve_tol is not None and key in ("qdd", "A", "B") else tol
            assert rel_err(c_out[key], val) <= limit, key


@pytest.mark.parametrize("which", ["fatip3", "hoap3seg", "chain4"])
def test_consistency_generated_c_equals_casadi_and_sympy(which, tmp_path, rng):
    """The C (Newton-Euler kernels, derive/c_source.py) against the CasADi functions it is generated from
    (the same expression graphs: 1e-12), and against the SymPy Lagrangian reference through CasADi and
    through lambdify (another derivation: 1e-12, the solves 1e-10 for H's conditioning)."""
    from derive.ne_casadi import ne_functions
    spec, root = shipped_spec(which), generated.ROOT
    exe = build_harness(which, root, tmp_path, ["-O2"])
    inputs, c_out = run_harness(exe, spec, rng)
    sym = derive(spec)
    ok_zmp = c_out["f"][:, 1] > 0
    assert np.all(c_out["status"][:, [0, 1, 3, 4, 5]] == 0)
    assert np.all(c_out["status"][:, 6] == -1)          # every random parameter set is valid
    assert np.array_equal(c_out["status"][:, 2] == 0, ok_zmp) and np.all(c_out["status"][~ok_zmp, 2] == 2)
    assert np.all(np.isnan(c_out["x_zmp"][~ok_zmp]))
    assert 0 < ok_zmp.sum() < K                         # both branches exercised
    assert_outputs_close(c_out, casadi_reference(ne_functions(spec), inputs), ok_zmp)
    assert_outputs_close(c_out, casadi_reference(casadi_functions(sym), inputs), ok_zmp, solve_tol=1e-10)
    assert_outputs_close(c_out, sympy_reference(sym, inputs), ok_zmp)


SINCOS_TEST = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "fatip3_casadi.c"
int main(void) {
  double worst = 0.0, big = 0.0, s, c;
  long i;
  srand(11);
  for (i = 0; i < 2000000; ++i) {
    double x = (rand() / (double)RAND_MAX - 0.5) * (i < 1000000 ? 20.0 : 2.0e5);
    fatip3_sincos_(x, &s, &c);
    if (fabs(s - sin(x)) > worst) worst = fabs(s - sin(x));
    if (fabs(c - cos(x)) > worst) worst = fabs(c - cos(x));
  }
  for (i = 0; i < 6; ++i) {          /* beyond the fast range: libm's values exactly */
    double x = (double[]){1e5, -1e5, 3.5e7, -1e300, 1e300, 1.0e5 + 0.5}[i];
    fatip3_sincos_(x, &s, &c);
    if (s != sin(x) || c != cos(x)) big = 1.0;
  }
  printf("%.3g %g\n", worst, big);
  return 0;
}
"""


def test_sincos_coefficients_are_the_chebyshev_fits_they_claim():
    """derive/emit_c.py's polynomial coefficients recomputed from their definition (mpmath, 40 digits)."""
    import mpmath as mp
    from derive.emit_c import COS_COEFS, SIN_COEFS
    with mp.workdps(40):
        top = (mp.pi / 4) ** 2

        def s_fn(y):
            return mp.mpf(-1) / 6 if y == 0 else (mp.sin(mp.sqrt(y)) - mp.sqrt(y)) / mp.sqrt(y) ** 3

        def c_fn(y):
            return mp.mpf(1) / 24 if y == 0 else (mp.cos(mp.sqrt(y)) - 1 + y / 2) / y ** 2
        for fn, want in ((s_fn, SIN_COEFS), (c_fn, COS_COEFS)):
            coefs, err = mp.chebyfit(fn, [0, top], 6, error=True)
            assert tuple(float(c) for c in reversed(coefs)) == want
            assert err * (mp.pi / 4) ** 3 < 1e-17


def test_inline_sincos_agrees_with_libm(tmp_path):
    """The generated code's own sin/cos (derive/emit_c.py: Cody-Waite reduction, Taylor polynomials)
    within 2.5e-16 of libm on |x| <= 1e5 (random angles of a few turns and far out), libm itself beyond."""
    src = tmp_path / "sincos_test.c"
    src.write_text(SINCOS_TEST)
    exe = tmp_path / "sincos_test"
    gcc(["-std=c99", "-O2", f"-I{generated.model_dir('fatip3')}", src, "-o", exe, "-lm"])
    worst, big = map(float, subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split())
    assert worst <= 2.5e-16 and big == 0.0


def test_generated_c_clean_under_address_and_undefined_sanitizers(tmp_path, rng):
    spec = load_specs(ROOT / "derive" / "models.toml")[0]
    exe = build_harness(spec.name, generated.ROOT, tmp_path,
                        ["-O1", "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all"])
    _, out = run_harness(exe, spec, rng, k=200)
    assert np.all(out["status"][:, [0, 1, 3, 4, 5]] == 0)


def test_no_dynamic_memory_in_generated_objects(tmp_path):
    for name in generated.models():
        for src in generated.sources(name):
            obj = tmp_path / (src.stem + ".o")
            gcc([*generated.STRICT_CFLAGS, "-O2", "-c", src, "-o", obj])
            syms = subprocess.run(["nm", "-u", str(obj)], capture_output=True, text=True, check=True).stdout
            undefined = {line.split()[-1] for line in syms.splitlines() if line.strip()}
            assert not undefined & {"malloc", "calloc", "realloc", "free", "aligned_alloc"}, src
            assert undefined <= {"sin", "cos", "sincos", "sqrt", "tan", "exp", "log", "fabs", "pow"} | \
                {s for s in undefined if s.startswith(f"{name}_")}, undefined
            defined = subprocess.run(["nm", "--defined-only", "-g", str(obj)], capture_output=True, text=True,
                                     check=True).stdout
            for line in defined.splitlines():
                assert line.split()[-1].startswith(f"{name}_"), f"unprefixed symbol in {src}: {line}"


def test_public_header_macros_are_prefixed():
    for name in generated.models():
        text = (generated.model_dir(name) / f"{name}.h").read_text()
        for line in text.splitlines():
            if line.startswith("#define"):
                assert line.split()[1].startswith(name.upper() + "_"), line


def test_ctypes_api_and_error_codes():
    lib = generated.load("fatip3")
    p = np.array([9.80665, 0.04, 0.505, 0.5, 3.9, 0.167, 0.26, 0.264])
    q = np.radians([27.5, -53.3, 11.5])
    status, (tau, u) = lib.call("id", q, np.zeros(3), np.zeros(3), p)
    assert status == 0 and u[0] == pytest.approx(tau.sum())
    # free fall faster than g: no contact, no number
    status, (xz, f) = lib.call("zmp", q, np.zeros(3), np.full(3, -200.0), p)
    assert status == 2 and np.isnan(xz[0]) and f[1] <= 0
    assert lib.check_params(p) == -1
    for idx, bad in [(2, 0.0), (5, -0.1), (0, np.nan), (1, -1e-3), (7, np.inf)]:
        pb = p.copy()
        pb[idx] = bad
        assert lib.check_params(pb) == idx
    with pytest.raises(ValueError, match="input q needs 3 values"):
        lib.call("id", [0.0, 1.0], np.zeros(3), np.zeros(3), p)


def _hoap3seg_p():
    """hoap3seg's parameters by name (hand-written, SI): g, h, then per link m, l, c, d, I."""
    from derive import Model
    model = Model.load("hoap3seg")
    return model, model.pack({"g": 9.80665, "h": 0.04, "m": [0.656, 1.038, 6.41], "l": [0.105, 0.105, 0.18],
                              "c": [0.054, 0.035, 0.147], "d": [0.005, 0.006, -0.004], "I": [5e-4, 1.3e-3, 7e-2]})


def test_layout_and_macros_of_the_2d_com_offsets():
    """The layout g, h, m_*, l_*, c_*, d_*, I_* and one macro per entry, named by link (HOAP3SEG_P_D_TRUNK)."""
    model, p = _hoap3seg_p()
    assert model.param_names == ["g", "h", "m_1", "m_2", "m_3", "l_1", "l_2", "l_3", "c_1", "c_2", "c_3",
                                 "d_1", "d_2", "d_3", "I_1", "I_2", "I_3"]
    text = model.header.read_text()
    for k, macro in enumerate(["G", "H", "M_SHANK", "M_THIGH", "M_TRUNK", "L_SHANK", "L_THIGH", "L_TRUNK",
                               "C_SHANK", "C_THIGH", "C_TRUNK", "D_SHANK", "D_THIGH", "D_TRUNK",
                               "I_SHANK", "I_THIGH", "I_TRUNK"]):
        assert f"#define HOAP3SEG_P_{macro} {k} " in text, macro
    assert "#define HOAP3SEG_NP 17" in text and "#define SM_NP HOAP3SEG_NP" in (model.c_dir / "standup_model.h").read_text()
    man = model.manifest
    assert [e["name"] for e in man["params"]] == model.param_names and man["params"][11]["unit"] == "m"
    chain4 = generated.manifest("chain4")
    assert chain4["spec"]["joint_names"] == ["ankle", "knee", "hip", "lumbar"] and len(chain4["params"]) == 22


@pytest.mark.parametrize("name, value, index", [
    ("c_1", -0.02, -1), ("c_3", 0.5, -1), ("d_3", -0.06, -1), ("d_1", 0.0, -1),     # signed offsets: valid
    ("I_2", -1e-6, 15), ("I_3", 0.0, -1), ("m_3", 0.0, 4), ("l_3", -0.1, 7),
    ("c_2", np.nan, 9), ("d_2", np.inf, 12), ("d_3", -np.inf, 13)])
def test_check_params_of_a_model_with_com_offsets(name, value, index):
    """c_i and d_i may be any finite number (a COM below the joint or behind the line is physical); inertias
    must be >= 0, masses and lengths > 0; NaN and +-Inf never pass.  The C, pack_params and the symbols agree."""
    from derive import ParamError
    model, p = _hoap3seg_p()
    lib = model.load_c()
    pb = p.copy()
    pb[model.index(name)] = value
    assert lib.check_params(pb) == index
    status, (tau, u) = lib.call("id", np.radians([27.5, -53.3, 11.5]), np.zeros(3), np.zeros(3), pb)
    assert status == (OK if index == -1 else (ERR_ARG if np.isfinite(value) else ERR_NONFINITE))
    named = model.unpack(p)
    named[name] = value
    if index == -1:
        assert np.array_equal(model.pack(named), pb)
    else:
        with pytest.raises(ParamError, match=f"{name} = "):
            model.pack(named)


def test_fixed_offsets_may_be_negative_but_not_inertias():
    assert ModelSpec(name="fx", n_links=2, com_offset=True, fixed={"d_1": -0.01, "c_2": -0.02}).n_params == 8
    with pytest.raises(SpecError, match="fixed.I_1 = -0.1: inertias and h must be >= 0"):
        ModelSpec(name="fx", n_links=2, inertia=True, fixed={"I_1": -0.1})
    with pytest.raises(SpecError, match="fixed.d_1 = nan must be finite"):
        ModelSpec(name="fx", n_links=2, com_offset=True, fixed={"d_1": float("nan")})


def test_hoap3_parameter_sets_of_the_shipped_models():
    """Robot.model_params gives p for both new models from robot.toml [models.*]; the chain4 split of the
    trunk at the waist gives back hoap3seg's trunk when the lumbar joint is straight (same mass, COM and
    inertia about it, by the parallel-axis theorem written here), and both equal the robot's 8.80 kg
    minus the feet."""
    from derive import Model
    from hoap3.robot import load_robot
    robot = load_robot()
    seg, ch4 = (robot.model_params(Model.load(n)) for n in ("hoap3seg", "chain4"))
    a = Model.load("hoap3seg").unpack(seg)
    b = Model.load("chain4").unpack(ch4)
    assert robot.joint("lumbar") == "waist_pitch"
    # HOAP-3's waist pitch has no range or torque limit in robot.toml yet: a clear refusal, not a KeyError
    with pytest.raises(ValueError, match=r"\[joints\]: no range waist_pitch_deg .*'lumbar' of model chain4"):
        robot.joint_limits(Model.load("chain4"))
    with pytest.raises(ValueError, match=r"\[torque\]: no waist_pitch_peak_Nm for model chain4"):
        robot.torque_limits(Model.load("chain4"))
    assert robot.joint_limits(Model.load("hoap3seg")).shape == (3, 2)
    for k in ("m", "l", "c", "d", "I"):
        assert [a[f"{k}_{i}"] for i in (1, 2)] == [b[f"{k}_{i}"] for i in (1, 2)], k
    m3, m4 = b["m_3"], b["m_4"]
    r3 = np.array([b["c_3"], b["d_3"]])
    r4 = np.array([b["l_3"] + b["c_4"], b["d_4"]])      # straight waist: torso frame = pelvis frame + l_3
    mt = m3 + m4
    rt = (m3 * r3 + m4 * r4) / mt
    it = b["I_3"] + b["I_4"] + m3 * np.sum((r3 - rt) ** 2) + m4 * np.sum((r4 - rt) ** 2)
    assert a["m_3"] == pytest.approx(mt, abs=1e-4)
    assert [a["c_3"], a["d_3"]] == pytest.approx(list(rt), abs=2e-6)
    assert a["I_3"] == pytest.approx(it, rel=2e-4)
    assert a["l_3"] == pytest.approx(b["l_3"] + b["l_4"])
    feet = 2 * (0.195 + 0.154)                           # manual mass table: ankle roll link + sole, per foot
    assert a["m_1"] + a["m_2"] + a["m_3"] + feet == pytest.approx(8.8024, abs=1e-3)


def test_hoap3_estimates_follow_from_the_manual_table():
    """Every number of robot.toml [models.hoap3seg.estimate], recomputed here from the HOAP-3 manual's link
    table (mass [kg], COM in the link's DH frame [mm], pitch-axis inertia about the COM [kg mm^2]; left and
    right legs averaged) by the lumping the table's notes describe."""
    from derive import Model
    from hoap3.robot import load_robot
    got = Model.load("hoap3seg").unpack(load_robot().model_params(Model.load("hoap3seg")))
    leg = 105.0                                           # LEG_LINK2 = LEG_LINK3 [mm]
    shank_m, shank_x, shank_y, shank_i = 0.328, -50.84535, 5.36908, 273.5
    thigh_m, thigh_x, thigh_y, thigh_i = 0.519, -69.8716, 6.22075, 669.3515
    expect = {"m_1": 2 * shank_m, "c_1": (leg + shank_x) / 1e3, "d_1": shank_y / 1e3, "I_1": 2 * shank_i * 1e-6,
              "m_2": 2 * thigh_m, "c_2": (leg + thigh_x) / 1e3, "d_2": thigh_y / 1e3, "I_2": 2 * thigh_i * 1e-6,
              "l_1": 0.105, "l_2": 0.105, "l_3": 0.180}
    # trunk parts: mass, height above the hip pitch axis [mm], forward [mm], own inertia [kg mm^2]
    waist, shoulder = 55.0, 55.0 + 125.0
    hip_m = [0.0587, 0.210]
    hip_z = 0.0587 * 33.5846 / sum(hip_m)
    hips = (2 * sum(hip_m), hip_z, 0.0, 2 * ((43.2083 + 59.8222) / 2 + (58.5697 + 69.3238) / 2
                                           + 0.0587 * (33.5846 - hip_z) ** 2 + 0.210 * hip_z ** 2))
    elbow = np.radians(8801 / 209)                        # recorded elbow angle (counts / counts per degree)
    arm_m = np.array([0.210, 0.234, 0.1965, 0.216])
    arm_r = np.array([[0.0, 0.0], [46.36, 0.0], [111.0, 0.0], [111.0 + 66.45 * np.cos(elbow), 66.45 * np.sin(elbow)]])
    arm_c = arm_m @ arm_r / arm_m.sum()
    arm_i = 86.676 + 190.701 + 68.1049 + 359.070 + np.sum(arm_m * np.sum((arm_r - arm_c) ** 2, axis=1))
    arms = (2 * arm_m.sum(), shoulder + arm_c[1], arm_c[0], 2 * arm_i)
    head_z = (0.071 * (shoulder + 56.4034) + 0.412 * (shoulder + 103.0)) / 0.483
    head = (0.483, head_z, 0.0, 64.1244 + 732.140 + 0.071 * (shoulder + 56.4034 - head_z) ** 2
            + 0.412 * (shoulder + 103.0 - head_z) ** 2)
    parts = [(3.26, waist + 84.1741, -49.4890, 17564.4), (0.417, waist, 0.0, 170.178), hips, head, arms]
    mt = sum(pt[0] for pt in parts)
    ct = sum(pt[0] * pt[1] for pt in parts) / mt
    dt = sum(pt[0] * pt[2] for pt in parts) / mt
    it = sum(pt[3] + pt[0] * ((pt[1] - ct) ** 2 + (pt[2] - dt) ** 2) for pt in parts)
    expect.update({"m_3": mt, "c_3": ct / 1e3, "d_3": dt / 1e3, "I_3": it * 1e-6})
    for key, value in expect.items():
        assert got[key] == pytest.approx(value, rel=1e-4, abs=1e-6), key


# error codes of the public C API (fatip3.h): hand-chosen invalid inputs, one per rule
OK, ERR_NO_CONTACT, ERR_ARG, ERR_NONFINITE = 0, 2, 3, 4
P_GOOD = np.array([9.80665, 0.04, 0.505, 0.5, 3.9, 0.167, 0.26, 0.264])


def _call_all(lib, q, qd, acc, p):
    """Status and outputs of every public function at one state (acc = qdd, and tau for fd / lin)."""
    x = np.column_stack([q, qd]).ravel()
    return {key: lib.call(key, *args) for key, args in {
        "id": (q, qd, acc, p), "fd": (q, qd, acc, p), "zmp": (q, qd, acc, p), "com": (q, qd, p),
        "terms": (q, qd, p), "lin": (x, acc, p)}.items()}


@pytest.mark.parametrize("index, value", [(4, 0.0), (5, 0.0), (2, -0.5), (1, -0.01), (6, -0.2)])
def test_invalid_parameters_give_err_arg_and_nan_outputs(index, value):
    """m3 = 0, l1 = 0, a negative mass, a negative h or length: ERR_ARG from every function, never OK."""
    lib = generated.load("fatip3")
    p = P_GOOD.copy()
    p[index] = value
    q, qd, acc = np.radians([27.5, -53.3, 11.5]), np.array([0.1, -0.2, 0.3]), np.array([1.0, -2.0, 0.5])
    for key, (status, outs) in _call_all(lib, q, qd, acc, p).items():
        assert status == ERR_ARG, key
        assert all(np.all(np.isnan(o)) for o in outs), key


@pytest.mark.parametrize("where, value", [("q", np.nan), ("q", np.inf), ("qd", -np.inf), ("acc", np.nan),
                                          ("p", np.nan), ("p", np.inf), ("p", -np.inf)])
def test_non_finite_inputs_give_err_nonfinite(where, value):
    lib = generated.load("fatip3")
    args = {"q": np.radians([27.5, -53.3, 11.5]), "qd": np.array([0.1, -0.2, 0.3]),
            "acc": np.array([1.0, -2.0, 0.5]), "p": P_GOOD.copy()}
    args[where][1 if where != "p" else 4] = value
    uses = {"id": "q qd acc p", "fd": "q qd acc p", "zmp": "q qd acc p", "com": "q qd p", "terms": "q qd p",
            "lin": "q qd acc p"}
    for key, (status, outs) in _call_all(lib, args["q"], args["qd"], args["acc"], args["p"]).items():
        if where in uses[key].split():
            assert status == ERR_NONFINITE, (key, status)     # zmp: not ERR_NO_CONTACT for a NaN input
            assert all(np.all(np.isnan(o)) for o in outs), key
        else:
            assert status == OK, key


def test_overflowing_outputs_give_err_nonfinite_and_valid_calls_stay_ok():
    lib = generated.load("fatip3")
    q = np.radians([27.5, -53.3, 11.5])
    fast = np.array([1e200, 0.0, 0.0])             # finite input, q'^2 overflows to Inf
    for key in ("id", "zmp", "terms", "fd"):
        args = {"id": (q, fast, np.zeros(3), P_GOOD), "zmp": (q, fast, np.zeros(3), P_GOOD),
                "terms": (q, fast, P_GOOD), "fd": (q, fast, np.zeros(3), P_GOOD)}[key]
        status, outs = lib.call(key, *args)
        assert status == ERR_NONFINITE and all(np.all(np.isnan(o)) for o in outs), key
    for key, (status, outs) in _call_all(lib, q, np.array([0.1, -0.2, 0.3]), np.array([1.0, -2.0, 0.5]),
                                         P_GOOD).items():
        assert status == OK and all(np.all(np.isfinite(o)) for o in outs), key


def test_header_template_is_filled_and_error_codes_documented():
    text = (generated.model_dir("fatip3") / "fatip3.h").read_text()
    assert "<NAME>" not in text
    assert "layout FATIP3_P_* below" in text and "returns FATIP3_OK" in text
    for code, value in [("FATIP3_OK", OK), ("FATIP3_ERR_NO_CONTACT", ERR_NO_CONTACT), ("FATIP3_ERR_ARG", ERR_ARG),
                        ("FATIP3_ERR_NONFINITE", ERR_NONFINITE)]:
        assert f"#define {code} {value} " in text or f"#define {code} {value}\n" in text, code


def test_committed_generated_is_up_to_date():
    report = check_generated(load_specs(ROOT / "derive" / "models.toml"), generated.ROOT)
    assert report.ok, str(report)


def test_check_names_stale_missing_and_extra_files(tmp_path):
    specs = load_specs(ROOT / "derive" / "models.toml")
    root = tmp_path / "gen"
    shutil.copytree(generated.ROOT, root, ignore=shutil.ignore_patterns("__pycache__", "*.py"))
    cli = [sys.executable, "-m", "derive", "--out", str(root), "--check"]
    assert subprocess.run(cli, capture_output=True, text=True, cwd=ROOT).returncode == 0
    src = root / "fatip3" / "fatip3_casadi.c"
    src.write_text(src.read_text().replace("cos(", "sin(", 1))
    (root / "fatip3" / "fatip3.json").unlink()
    (root / "fatip3" / "old_model.h").write_text(      # a file an earlier derive wrote (its stamp)
        "/* generated by derive (model old_model, hash 0000000000000000, ...); do not edit */\n")
    proc = subprocess.run(cli, capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 1
    assert "stale: fatip3/fatip3_casadi.c" in proc.stderr
    assert "missing: fatip3/fatip3.json" in proc.stderr
    assert "fatip3/old_model.h" in proc.stderr
    report = check_generated(specs, root)
    assert report.changed == ["fatip3/fatip3_casadi.c"] and report.missing == ["fatip3/fatip3.json"]
    with pytest.warns(UserWarning, match=r"removed file\(s\) an earlier derive wrote .*fatip3/old_model.h"):
        write_generated(specs, root)                      # regeneration repairs all three, saying so
    assert check_generated(specs, root).ok


def test_every_file_records_hash_and_versions():
    import casadi as ca
    spec = load_specs(ROOT / "derive" / "models.toml")[0]
    digest = model_hash(spec)
    for path in generated.model_dir(spec.name).iterdir():
        if path.suffix in (".c", ".h"):
            first = path.read_text().splitlines()[0]
            assert digest[:16] in first and f"sympy {sp.__version__}" in first and f"casadi {ca.__version__}" in first
    assert generated.manifest(spec.name)["hash"] == digest
    # the hash moves with the model definition
    assert model_hash(ModelSpec(name=spec.name, n_links=3, link_names=spec.link_names, inertia=True)) != digest


def test_generation_is_deterministic_across_hash_seeds(tmp_path):
    code = ("import hashlib,sys; from derive.codegen import render_all; from derive import load_specs; "
            "f=render_all(load_specs('derive/models.toml')); "
            "print(hashlib.sha256(''.join(k+v for k,v in sorted(f.items())).encode()).hexdigest())")
    outs = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True,
                           env=dict(os.environ, PYTHONHASHSEED=seed)).stdout for seed in ("1", "12345")}
    assert len(outs) == 1


@pytest.mark.parametrize("kw, msg", [
    (dict(n_links=0), "n_links = 0"),
    (dict(n_links=-2), "n_links = -2"),
    (dict(name="3link"), "not a valid C identifier"),
    (dict(name="my-model"), "not a valid C identifier"),
    (dict(name="double"), "reserved word"),
    (dict(link_names=("shank", "thigh", "trunk!")), "link_names\\[2\\]"),
    (dict(fixed={"m_1": -0.5}), "fixed.m_1 = -0.5"),
    (dict(fixed={"l_2": 0.0}), "fixed.l_2 = 0.0"),
    (dict(fixed={"mass": 1.0}), "fixed.mass: unknown parameter"),
])
def test_bad_model_definitions_are_refused(kw, msg):
    with pytest.raises(SpecError, match=msg):
        ModelSpec(**kw)


def test_bad_models_file_refused_before_anything_is_written(tmp_path):
    bad = tmp_path / "models.toml"
    bad.write_text('[[model]]\nname = "fatip3"\nn_links = 3\n\n[[model]]\nname = "two"\nn_links = 2\n'
                   'fixed = { m_2 = -1.0 }\n')
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "derive", "--models", str(bad), "--out", str(out)],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2
    assert "model[1]" in proc.stderr and "fixed.m_2 = -1.0" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()
    bad.write_text('[[model]]\nname = "x"\nn_link = 3\n')
    proc = subprocess.run([sys.executable, "-m", "derive", "--models", str(bad), "--out", str(out)],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2 and "unknown key(s) n_link" in proc.stderr


def test_fixed_parameters_are_baked_in(tmp_path, rng):
    spec = ModelSpec(name="fixg", n_links=3, fixed={"g": 9.81, "h": 0.0})
    assert spec.param_names()[:1] == ["m_1"] and spec.n_params == 6
    write_generated([spec], tmp_path)
    lib = generated.load("fixg", root=tmp_path, out_dir=tmp_path)
    free = ModelSpec(name="free", n_links=3)
    f = casadi_functions(derive(free))
    p6 = np.array([0.5, 0.5, 3.9, 0.17, 0.26, 0.26])
    q, qd, qdd = (r[0] for r in random_states(3, 1, rng))
    _, (tau, _) = lib.call("id", q, qd, qdd, p6)
    ref = np.asarray(f["id"](q, qd, qdd, np.concatenate([[9.81, 0.0], p6]))[0]).ravel()
    assert rel_err(tau, ref) < 1e-13


# --- derive --out DIR never touches the user's files (issue 12, item 3) ------------------------------
ONE = '[[model]]\nname = "one"\nn_links = 1\n'      # a 1-link model derives in well under a second


def _tree(root):
    """{relative path: bytes} of every file under root (what the user would lose)."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _derive_cli(*args, capsys=None):
    from derive.__main__ import main
    rc = main(list(map(str, args)))
    return rc, (capsys.readouterr().err if capsys else "")


@pytest.fixture
def models_one(tmp_path):
    path = tmp_path / "one.toml"
    path.write_text(ONE)
    return path


@pytest.fixture
def user_folder(tmp_path):
    """A folder holding a user's own files of every kind the old derive deleted or overwrote."""
    root = tmp_path / "mine"
    (root / "sub" / "deeper").mkdir(parents=True)
    files = {"notes.txt": b"keep me\n", "main.c": b"int main(void) { return 0; }\n", "config.json": b"{}\n",
             "sub/helper.h": b"#define HELPER 1\n", "sub/deeper/data.json": b"[1, 2]\n"}
    for rel, data in files.items():
        (root / rel).write_bytes(data)
    return root


def test_derive_refuses_a_folder_with_user_files_and_changes_nothing(models_one, user_folder, capsys):
    before = _tree(user_folder)
    rc, err = _derive_cli("--models", models_one, "--out", user_folder, capsys=capsys)
    assert rc == 2
    assert "5 file(s) that derive did not write" in err and "main.c" in err and "--force" in err
    assert _tree(user_folder) == before


def test_derive_force_writes_beside_user_files_and_never_removes_them(models_one, user_folder, capsys):
    before = _tree(user_folder)
    assert _derive_cli("--models", models_one, "--out", user_folder, "--force", capsys=capsys)[0] == 0
    after = _tree(user_folder)
    assert {k: after[k] for k in before} == before                       # byte for byte
    assert {"one/one.c", "one/one.h", "one/one.json", "CMakeLists.txt"} <= set(after)
    # regenerating a different model set removes derive's old files only, not the user's
    two = models_one.with_name("two.toml")
    two.write_text(ONE.replace('"one"', '"two"'))
    (user_folder / "one" / "my_notes.txt").write_text("mine, inside a model folder\n")
    assert _derive_cli("--models", two, "--out", user_folder, "--force", capsys=capsys)[0] == 0
    after = _tree(user_folder)
    assert {k: after[k] for k in before} == before
    assert "one/my_notes.txt" in after and not any(k.startswith("one/one") for k in after)
    assert "two/two.c" in after


def test_derive_never_overwrites_an_unstamped_file_even_with_force(models_one, tmp_path, capsys):
    root = tmp_path / "out"
    root.mkdir()
    (root / "CMakeLists.txt").write_text("project(mine)\n")
    for extra in ((), ("--force",)):
        rc, err = _derive_cli("--models", models_one, "--out", root, *extra, capsys=capsys)
        assert rc == 2 and "CMakeLists.txt exists and was not written by derive" in err
        assert (root / "CMakeLists.txt").read_text() == "project(mine)\n" and _tree(root).keys() == {"CMakeLists.txt"}
    (root / "CMakeLists.txt").unlink()
    (root / "one").write_text("a file where the model folder goes\n")
    rc, err = _derive_cli("--models", models_one, "--out", root, "--force", capsys=capsys)
    assert rc == 2 and "one is in the way" in err


def test_derive_rewrites_its_own_folder_without_force(models_one, tmp_path, capsys):
    root = tmp_path / "out"
    assert _derive_cli("--models", models_one, "--out", root, capsys=capsys)[0] == 0
    first = _tree(root)
    (root / "one" / "one.c").write_text("/* generated by derive (model one, hash stale); hand-edited */\n")
    assert _derive_cli("--models", models_one, "--out", root, capsys=capsys)[0] == 0
    assert _tree(root) == first
    assert not [p for p in root.rglob("*.tmp")]                        # no temporary file left behind


def test_generated_package_docstring_example_runs():
    """The example in generated/__init__.py is a doctest; its numbers are hand-computed (point masses
    at the link tips, 10 deg lean: x_com = 0.10595 m, u_1 = -g M x_com = -5.0963 N m, F_z = g M)."""
    import doctest
    result = doctest.testmod(generated, verbose=False)
    assert result.attempted >= 8 and result.failed == 0


# --- the build cache (issue 12, item 4): per-user, 0700, checked before loading ------------------------
PLANT = r"""
#include <stdio.h>
__attribute__((constructor)) static void planted(void) { FILE *f = fopen(MARKER, "w"); if (f) fclose(f); }
int fatip3_check_params(const double *p) { (void)p; return -1; }
"""


@pytest.fixture
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    return tmp_path / "xdg" / "standup" / "build"


def _plant(tmp_path, where):
    """A library with a constructor that leaves a marker file, at ``where``."""
    marker = tmp_path / "planted-library-ran"
    src = tmp_path / "plant.c"
    src.write_text(PLANT)
    gcc(["-shared", "-fPIC", f'-DMARKER="{marker}"', src, "-o", where])
    return marker


def test_build_cache_is_private_and_keyed_by_sources(private_cache, tmp_path):
    lib = generated.build_shared("fatip3")
    assert lib.parent == private_cache
    st = private_cache.stat()
    assert st.st_uid == os.getuid() and (st.st_mode & 0o777) == 0o700
    assert generated.load_library(lib).fatip3_check_params is not None
    # a header change (not only a .c change) gives another library
    root = tmp_path / "copy"
    shutil.copytree(generated.ROOT, root, ignore=shutil.ignore_patterns("__pycache__", "*.py"))
    (root / "fatip3" / "fatip3.h").write_text((root / "fatip3" / "fatip3.h").read_text() + "\n/* changed */\n")
    assert generated.build_shared("fatip3", root=root) != lib


def test_planted_library_in_the_old_shared_location_is_never_used(private_cache, tmp_path, monkeypatch):
    shared = tmp_path / "tmp"
    (shared / "standup-build").mkdir(parents=True)
    monkeypatch.setattr("tempfile.tempdir", str(shared))
    real = generated.build_shared("fatip3")
    marker = _plant(tmp_path, shared / "standup-build" / real.name)   # the name another user could predict
    assert generated.build_shared("fatip3") == real
    generated.load_library(real)
    assert not marker.exists()


@pytest.mark.parametrize("mode", [0o777, 0o770, 0o755])
def test_a_cache_folder_others_can_write_or_read_is_refused(private_cache, tmp_path, mode):
    lib = generated.build_shared("fatip3")
    marker = _plant(tmp_path, lib)                  # same name, now the planted code
    os.chmod(private_cache, mode)
    if mode & 0o022:
        with pytest.raises(generated.BuildError, match="mode 0"):
            generated.build_shared("fatip3")
        with pytest.raises(generated.BuildError, match="refusing"):
            generated.load_library(lib)
        assert not marker.exists()
    else:                                            # ours, not writable by others: tightened to 0700
        generated.build_shared("fatip3")
        assert (private_cache.stat().st_mode & 0o777) == 0o700


def test_a_library_writable_by_others_or_owned_by_another_user_is_refused(private_cache, tmp_path):
    lib = generated.build_shared("fatip3")
    marker = _plant(tmp_path, lib)
    os.chmod(lib, 0o777)
    with pytest.raises(generated.BuildError, match="refusing to load"):
        generated.build_shared("fatip3")
    with pytest.raises(generated.BuildError, match="refusing to load"):
        generated.load_library(lib)
    os.chmod(lib, 0o755)
    if os.getuid() == 0:                             # as root (CI) the other-owner case can be made
        os.chown(lib, 12345, 12345)
        with pytest.raises(generated.BuildError, match="refusing to load"):
            generated.load_library(lib)
        os.chown(lib, 0, 0)
        os.chown(private_cache, 12345, 12345)
        with pytest.raises(generated.BuildError, match="belongs to uid 12345"):
            generated.build_shared("fatip3")
    assert not marker.exists()


# --- bad model files: a named error (file, model, key), exit 2, no traceback (issue 12) ----------------
BAD_MODELS = [
    ('fixed = { g = inf }', "model[0] (fatip3): fixed.g = inf must be finite"),
    ('fixed = { g = nan }', "model[0] (fatip3): fixed.g = nan"),
    ('fixed = 5', "model[0] (fatip3): fixed = 5 must be a table"),
    ('fixed = { g = true }', "model[0] (fatip3): fixed.g = True must be a number"),
    ('link_names = "abc"', "model[0] (fatip3): link_names = 'abc' must be a list"),
    ('link_names = ["a", 3, "c"]', "model[0] (fatip3): link_names[1] = 3 is not a valid C identifier"),
    ('description = 3', "model[0] (fatip3): description = 3 must be a string"),
    ('com_offset = "yes"', "model[0] (fatip3): com_offset = 'yes' must be true or false"),
]


def _models_text(extra, n_links="3"):
    return f'[[model]]\nname = "fatip3"\nn_links = {n_links}\n{extra}\n'


@pytest.mark.parametrize("extra, msg", BAD_MODELS)
def test_bad_model_keys_are_named(extra, msg, tmp_path, capsys):
    path = tmp_path / "models.toml"
    path.write_text(_models_text(extra))
    rc, err = _derive_cli("--models", path, "--out", tmp_path / "out", capsys=capsys)
    assert rc == 2 and f"{path}: {msg}" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("n_links, msg", [("25", "n_links = 25: at most 12 links"), ("2.5", "n_links = 2.5"),
                                          ('"3"', "n_links = '3'"), ("true", "n_links = True")])
def test_n_links_out_of_range_or_not_an_integer_is_refused_at_once(n_links, msg, tmp_path, capsys):
    path = tmp_path / "models.toml"
    path.write_text(_models_text("", n_links))
    rc, err = _derive_cli("--models", path, "--out", tmp_path / "out", capsys=capsys)
    assert rc == 2 and msg in err and "model[0] (fatip3)" in err


def test_models_file_syntax_bom_folder_and_binary(tmp_path, capsys):
    path = tmp_path / "models.toml"
    path.write_text('[[model]]\nname = "fatip3"\nn_links = = 3\n')
    rc, err = _derive_cli("--models", path, "--check", capsys=capsys)
    assert rc == 2 and f"{path}: not valid TOML" in err and "line 3" in err
    path.write_bytes(b"\xef\xbb\xbf" + ONE.encode())               # a UTF-8 byte-order mark is fine
    rc, err = _derive_cli("--models", path, "--out", tmp_path / "bom", capsys=capsys)
    assert rc == 0 and (tmp_path / "bom" / "one" / "one.h").is_file()
    path.write_bytes(b"\x00\xff\xfe binary")
    rc, err = _derive_cli("--models", path, "--check", capsys=capsys)
    assert rc == 2 and "not UTF-8 text (byte 1)" in err
    rc, err = _derive_cli("--models", tmp_path, "--check", capsys=capsys)
    assert rc == 2 and "is a folder, not a model file" in err
    path.write_text("model = [1, 2]\n")
    rc, err = _derive_cli("--models", path, "--check", capsys=capsys)
    assert rc == 2 and "model[0]: 1 is not a table" in err


def test_both_command_lines_exit_2_without_traceback(tmp_path, user_folder, capsys):
    from standup.cli import main as standup_main
    path = tmp_path / "models.toml"
    path.write_text(_models_text("fixed = { g = inf }"))
    proc = subprocess.run([sys.executable, "-m", "derive", "--models", str(path), "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 2 and "fixed.g = inf must be finite" in proc.stderr and "Traceback" not in proc.stderr
    assert standup_main(["derive", "--models", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "fixed.g = inf must be finite" in capsys.readouterr().err
    path.write_text(ONE)
    before = _tree(user_folder)
    assert standup_main(["derive", "--models", str(path), "--out", str(user_folder)]) == 2
    assert "did not write" in capsys.readouterr().err and _tree(user_folder) == before
    assert standup_main(["derive", "--models", str(path), "--out", str(user_folder), "--force"]) == 0
    after = _tree(user_folder)
    assert {k: after[k] for k in before} == before and "one/one.c" in after


def test_fuzz_target_of_the_generated_api_passes_its_seed_corpus(tmp_path):
    """tests/fuzz/generated_fuzz.c (the libFuzzer property: OK with finite outputs or a documented code)
    run once over the committed seeds, one per documented error; tests/fuzz/run_generated.sh fuzzes."""
    if shutil.which("clang") is None:
        if os.environ.get("CI"):
            pytest.fail("clang (with libFuzzer) is missing but CI is set: apt-get install clang")
        pytest.skip("needs clang with libFuzzer (apt-get install clang)")
    fuzz = ROOT / "tests" / "fuzz"
    corpus = fuzz / "corpus" / "generated"
    from importlib.util import module_from_spec, spec_from_file_location
    spec = spec_from_file_location("generated_corpus", fuzz / "generated_corpus.py")
    mod = module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert {p.name: p.read_bytes() for p in corpus.iterdir()} == mod.seeds()    # committed = what the script writes
    d = generated.model_dir("fatip3")
    exe = tmp_path / "generated_fuzz"
    proc = subprocess.run(["clang", "-g", "-O1", "-std=c99", "-Wall", "-Wextra", "-Werror",
                           "-fsanitize=fuzzer,address,undefined", "-fno-sanitize-recover=all", f"-I{d}",
                           str(fuzz / "generated_fuzz.c"), *map(str, generated.sources("fatip3")), "-o", str(exe),
                           "-lm"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    proc = subprocess.run([str(exe), "-runs=0", f"-artifact_prefix={tmp_path}/", str(corpus)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "INITED" in proc.stderr


def test_a_hand_edited_or_missing_generated_file_is_refused_by_model_load(tmp_path):
    """The manifest lists the sha256 of every generated file: a copy of generated/ with one changed
    character in the CasADi C (stamp and manifest untouched), or with a file deleted, is refused by name
    instead of being compiled (a silent wrong model otherwise: the probe's finding)."""
    import shutil
    from derive import Model, ModelError
    root = tmp_path / "gen"
    shutil.copytree(generated.ROOT / "fatip3", root / "fatip3")
    Model.load("fatip3", root)                                  # the untouched copy loads
    src = root / "fatip3" / "fatip3_casadi.c"
    text = src.read_text()
    i = text.index("cos(")
    src.write_text(text[:i] + "sin(" + text[i + 4:])
    with pytest.raises(ModelError, match=r"fatip3_casadi.c differs from what derive generated"):
        Model.load("fatip3", root)                              # also when it was loaded before the edit
    (root / "fatip3" / "fatip3.c").unlink()
    src.write_text(text)
    with pytest.raises(ModelError, match=r"fatip3.c cannot be read"):
        Model.load("fatip3", root)
    assert not Model(Model.load().spec, root).has_c
