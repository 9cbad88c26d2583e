"""Probe 12: "a user's own model", end to end (derive -> generated C -> OCP -> CLI).

A hostile user's view: models of 2, 4, 5, 6 links with and without COM offsets / inertias, written
with derive's public API into a folder of their own; the generated dynamics against an independent
Lagrangian written here (the COM kinematics and energies only; nothing from derive/); the generated C
as firmware builds it (gcc and clang, strict C99, -O0 and -O2, the header alone, two models in one
binary, NaN / Inf inputs); OCPs on those models from a script; the CLI on a user's configuration.

Cases marked ``xfail(strict=True, reason="finding N: ...")`` assert the right behaviour and fail
today; they flip (and then fail as XPASS) when the finding is fixed.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import generated
from derive import Model, ModelSpec
from derive.codegen import render_model, write_generated
from derive.params import ParamError, pack_params
from derive.spec import SpecError, load_specs

ROOT = Path(__file__).resolve().parents[1]
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]

USER_SPECS = (
    ModelSpec(name="dp2", n_links=2),                                               # textbook double pendulum
    ModelSpec(name="c4o", n_links=4, com_offset=True),                              # offsets, no inertia
    ModelSpec(name="c5", n_links=5, com_offset=True, inertia=True),                 # both
    ModelSpec(name="c6i", n_links=6, inertia=True, joint_names=("ankle", "knee", "hip", "l1", "l2", "neck")),
    ModelSpec(name="fx3", n_links=3, com_offset=True, fixed={"g": 9.81, "h": 0.03}),   # baked-in constants
)


@pytest.fixture(scope="module")
def user_root(tmp_path_factory):
    """The user's models generated into a folder of their own (derive's public API, as tutorial 1)."""
    root = tmp_path_factory.mktemp("usermodels")
    write_generated(list(USER_SPECS), root)
    return root


# --------------------------------------------------------------------------------------------------
# an independent Lagrangian: COM kinematics of docs/conventions.md and ModelSpec's docstring, energies
# T = sum 1/2 m_i |v_i|^2 + 1/2 I_i q_i'^2, V = g sum m_i z_i, and Lagrange's equations written out
# (M, its derivatives dM/dq in closed form, the Christoffel form of the bias)
# --------------------------------------------------------------------------------------------------
def _geometry(spec: ModelSpec, p, q):
    """COM of link i = sum_j a_ij (sin th_ij, cos th_ij), j <= i (th_ij = q_j, a_ij = l_j for j < i;
    for j = i the 2-D offset (c_i, d_i) in polar form)."""
    n = spec.n_links
    P = dict(zip(spec.param_names(), np.asarray(p, dtype=float)))
    P.update(spec.fixed)
    m = np.array([P[f"m_{i + 1}"] for i in range(n)])
    l = np.array([P[f"l_{i + 1}"] for i in range(n)])
    c = np.array([P[f"c_{i + 1}"] for i in range(n)]) if spec.com_offset else l.copy()
    d = np.array([P[f"d_{i + 1}"] for i in range(n)]) if spec.com_offset else np.zeros(n)
    inertia = np.array([P[f"I_{i + 1}"] for i in range(n)]) if spec.inertia else np.zeros(n)
    a, th = np.zeros((n, n)), np.zeros((n, n))
    for i in range(n):
        a[i, :i], th[i, :i] = l[:i], q[:i]
        a[i, i], th[i, i] = np.hypot(c[i], d[i]), q[i] + np.arctan2(d[i], c[i])
    return P["g"], P["h"], m, inertia, a, th


def independent_dynamics(spec, p, q, qd, qdd):
    """(M, bias, G, tau, u, x_zmp, (F_x, F_z)) of the chain, from its energies alone."""
    n = spec.n_links
    g, h, m, inertia, a, th = _geometry(spec, p, q)
    M = np.diag(inertia).astype(float)
    dM = np.zeros((n, n, n))                       # dM[j, k, l] = d M_jk / d q_l
    for i in range(n):
        for j in range(i + 1):
            for k in range(i + 1):
                M[j, k] += m[i] * a[i, j] * a[i, k] * np.cos(th[i, j] - th[i, k])
                s = -m[i] * a[i, j] * a[i, k] * np.sin(th[i, j] - th[i, k])
                dM[j, k, j] += s
                dM[j, k, k] -= s
    bias = np.einsum("jkl,l,k->j", dM, qd, qd) - 0.5 * np.einsum("kli,k,l->i", dM, qd, qd)
    G = np.array([-g * sum(m[i] * a[i, j] * np.sin(th[i, j]) for i in range(j, n)) for j in range(n)])
    tau = M @ qdd + bias + G
    u = np.cumsum(tau[::-1])[::-1]                 # u = A^T tau (conventions.md)
    fx = sum(m[i] * a[i, j] * (np.cos(th[i, j]) * qdd[j] - np.sin(th[i, j]) * qd[j] ** 2)
             for i in range(n) for j in range(i + 1))
    fz = sum(-m[i] * a[i, j] * (np.sin(th[i, j]) * qdd[j] + np.cos(th[i, j]) * qd[j] ** 2)
             for i in range(n) for j in range(i + 1)) + g * m.sum()
    return M, bias, G, tau, u, -(u[0] + h * fx) / fz, np.array([fx, fz])


def _random_params(spec, rng, mass=1.0, length=1.0):
    draw = {"g": lambda: 9.81, "h": lambda: 0.04 * length, "m": lambda: rng.uniform(0.2, 3.0) * mass,
            "l": lambda: rng.uniform(0.1, 0.5) * length, "c": lambda: rng.uniform(-0.1, 0.4) * length,
            "d": lambda: rng.uniform(-0.1, 0.1) * length, "I": lambda: rng.uniform(0.0, 0.05) * mass * length**2}
    return np.array([draw[k.split("_")[0]]() for k in spec.param_names()])


def _rel(got, want):
    got, want = np.ravel(got), np.ravel(want)
    return float(np.max(np.abs(got - want)) / max(np.max(np.abs(want)), 1e-300))


def test_double_pendulum_matches_the_textbook(user_root):
    """dp2 against the textbook double pendulum (point masses at the tips, absolute angles from the
    vertical), written out by hand: M, C q'^2, G, joint torques, to 1e-9 relative."""
    lib = generated.load("dp2", root=user_root)
    rng = np.random.default_rng(12)
    for _ in range(25):
        m1, m2, l1, l2 = rng.uniform(0.1, 5.0, 2).tolist() + rng.uniform(0.05, 1.0, 2).tolist()
        g = 9.80665
        p = pack_params(USER_SPECS[0], {"g": g, "h": 0.04, "m": [m1, m2], "l": [l1, l2]})
        q, qd, qdd = rng.uniform(-2, 2, 2), rng.uniform(-4, 4, 2), rng.uniform(-8, 8, 2)
        c12, s12 = np.cos(q[0] - q[1]), np.sin(q[0] - q[1])
        M = np.array([[(m1 + m2) * l1**2, m2 * l1 * l2 * c12], [m2 * l1 * l2 * c12, m2 * l2**2]])
        bias = m2 * l1 * l2 * s12 * np.array([qd[1] ** 2, -qd[0] ** 2])
        G = -g * np.array([(m1 + m2) * l1 * np.sin(q[0]), m2 * l2 * np.sin(q[1])])
        tau = M @ qdd + bias + G
        st, (H, b, Gc) = lib.call("terms", q, qd, p)
        st2, (tc, uc) = lib.call("id", q, qd, qdd, p)
        assert st == st2 == lib.OK
        assert _rel(H, M) < 1e-9 and _rel(b, bias) < 1e-9 and _rel(Gc, G) < 1e-9
        assert _rel(tc, tau) < 1e-9 and _rel(uc, [tau[0] + tau[1], tau[1]]) < 1e-9


@pytest.mark.parametrize("name", [s.name for s in USER_SPECS] + ["chain4", "hoap3seg"])
@pytest.mark.parametrize("mass,length", [(1.0, 1.0), (1e-4, 1e-3), (1e4, 10.0)],
                         ids=["human", "tiny", "huge"])
def test_generated_dynamics_match_an_independent_lagrangian(user_root, name, mass, length):
    """The C (terms, id, zmp, fd) and the CasADi functions of every user model, at nominal, very
    small (tenths of a gram, 0.1 mm) and very large (tonnes, metres) but physical values, against the
    Lagrangian above: 1e-9 relative (the forward dynamics relative to cond(M)); today ~1e-15."""
    model = Model.load(name, None if name in ("chain4", "hoap3seg") else user_root)
    spec, lib = model.spec, model.load_c()
    rng = np.random.default_rng(7)
    n = spec.n_links
    for _ in range(10):
        p = _random_params(spec, rng, mass, length)
        q, qd, qdd = rng.uniform(-1.5, 1.5, n), rng.uniform(-3, 3, n), rng.uniform(-5, 5, n)
        M, bias, G, tau, u, x_zmp, f = independent_dynamics(spec, p, q, qd, qdd)
        st, (H, b, Gc) = lib.call("terms", q, qd, p)
        assert st == lib.OK
        assert _rel(H, M) < 1e-9 and _rel(Gc, G) < 1e-9
        assert np.max(np.abs(b - bias)) <= 1e-9 * max(np.max(np.abs(bias)), np.max(np.abs(M)) * np.max(qd**2))
        st, (tc, uc) = lib.call("id", q, qd, qdd, p)
        assert st == lib.OK and _rel(tc, tau) < 1e-9 and _rel(uc, u) < 1e-9
        st, (xz, fc) = lib.call("zmp", q, qd, qdd, p)
        assert _rel(fc, f) < 1e-9
        if f[1] > 0:
            assert st == lib.OK and abs(xz[0] - x_zmp) <= 1e-9 * max(abs(x_zmp), length)
        else:
            assert st == lib.ERR_NO_CONTACT and np.isnan(xz[0])
        st, (qdd_c,) = lib.call("fd", q, qd, tau, p)
        assert st == lib.OK and np.max(np.abs(qdd_c - qdd)) <= 1e-9 * np.linalg.cond(M) * np.max(np.abs(qdd))
        tau_cs, u_cs = (np.asarray(v).ravel() for v in model.functions["id"](q, qd, qdd, p))
        assert _rel(tau_cs, tau) < 1e-9 and _rel(u_cs, u) < 1e-9


# --------------------------------------------------------------------------------------------------
# models.toml and ModelSpec: a user's typos
# --------------------------------------------------------------------------------------------------
def _toml(tmp_path, body: str) -> Path:
    path = tmp_path / "my_models.toml"
    path.write_text(textwrap.dedent(body))
    return path


def test_models_toml_typo_and_wrong_type_name_the_file_and_key(tmp_path):
    for body, key in [('[[model]]\nname = "two"\nn_link = 2\n', "n_link"),
                      ('[[model]]\nname = "two"\nn_links = "2"\n', "n_links"),
                      ('[[model]]\nname = "two"\nn_links = 2\ncom_offset = "yes"\n', "com_offset"),
                      ('[[model]]\nname = "two"\nn_links = 2\nlink_names = ["a-b", "c"]\n', "link_names[0]")]:
        path = _toml(tmp_path, body)
        with pytest.raises(SpecError) as err:
            load_specs(path)
        assert str(path) in str(err.value) and key in str(err.value), str(err.value)


@pytest.mark.parametrize("body,key", [('[[model]]\nn_links = 2\ndescription = "my leg"\n', "name"),
                                      ('[[model]]\nname = "myleg"\ncom_offset = true\n', "n_links")],
                         ids=["no-name", "no-n_links"])
def test_models_toml_missing_key_is_an_error_naming_it(tmp_path, body, key):
    path = _toml(tmp_path, body)
    with pytest.raises(SpecError, match=key) as err:
        load_specs(path)
    assert str(path) in str(err.value)


def test_link_names_equal_up_to_case_are_refused_or_compile(tmp_path):
    try:
        spec = ModelSpec(name="cased", n_links=2, link_names=("leg", "LEG"))
    except SpecError as exc:                     # refused, naming the names
        assert "leg" in str(exc) and "LEG" in str(exc), str(exc)
        return
    header = render_model(spec)["cased/cased.h"]
    macros = [ln.split()[1] for ln in header.splitlines() if ln.startswith("#define ")]
    assert len(macros) == len(set(macros)), "duplicate macros in the header"


@pytest.mark.parametrize("names", [("Two", "two"), ("a", "a_id"), ("a", "a_cs"), ("standup_model",), ("sm",)],
                         ids=["case", "a_id", "a_cs", "generic-header", "sm"])
def test_colliding_model_names_are_refused(tmp_path, names):
    """Either load_specs refuses the file naming the models, or the generated code of all of them
    compiles and links into one binary with every model's API declared."""
    body = "".join(f'[[model]]\nname = "{n}"\nn_links = 2\n' for n in names)
    path = _toml(tmp_path, body)
    try:
        specs = load_specs(path)
    except SpecError as exc:
        assert all(n in str(exc) for n in names)
        return
    out = tmp_path / "gen"
    write_generated(specs, out)
    generic = len(names) == 1                    # one model: its generic header too, as the controller uses it
    main = "".join(f'#include "{n}.h"\n' for n in names) + ('#include "standup_model.h"\n' if generic else "") + \
        "int main(void) { double p[6] = {0};\n return " + " + ".join(f"{n}_check_params(p)" for n in names) + \
        (" + SM_NQ + sm_check_params(p)" if generic else "") + "; }\n"
    (tmp_path / "main.c").write_text(main)
    srcs = [str(s) for n in names for s in generated.sources(n, out)]
    inc = [f"-I{out / n}" for n in names]
    r = subprocess.run(["gcc", *STRICT, *inc, str(tmp_path / "main.c"), *srcs, "-lm", "-o", str(tmp_path / "a.out")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]


def test_model_parameters_refused_with_the_field_named(user_root):
    """Zero mass / length, NaN, negative inertia: refused by pack_params naming the parameter, and by
    the C's check_params (index of the entry) with ERR_ARG / ERR_NONFINITE and NaN outputs."""
    spec = USER_SPECS[2]                     # c5: offsets and inertias
    lib = generated.load("c5", root=user_root)
    good = {"g": 9.81, "h": 0.04, "m": [1.0] * 5, "l": [0.2] * 5, "c": [0.1] * 5, "d": [0.0] * 5, "I": [0.01] * 5}
    z = np.zeros(5)
    for kind, idx, value, status in [("m", 2, 0.0, lib.ERR_ARG), ("l", 0, 0.0, lib.ERR_ARG),
                                     ("I", 4, -1e-6, lib.ERR_ARG), ("c", 1, np.nan, lib.ERR_NONFINITE),
                                     ("m", 3, np.inf, lib.ERR_NONFINITE)]:
        vals = {k: (list(v) if isinstance(v, list) else v) for k, v in good.items()}
        vals[kind][idx] = value
        with pytest.raises(ParamError, match=f"{kind}_{idx + 1} = "):
            pack_params(spec, vals)
        p = pack_params(spec, good)
        p[spec.param_names().index(f"{kind}_{idx + 1}")] = value
        assert lib.check_params(p) == spec.param_names().index(f"{kind}_{idx + 1}")
        st, (tau, u) = lib.call("id", z, z, z, p)
        assert st == status and np.all(np.isnan(tau)) and np.all(np.isnan(u))


# --------------------------------------------------------------------------------------------------
# the generated C as firmware builds it
# --------------------------------------------------------------------------------------------------
_FIRMWARE = r"""
#include <math.h>
#include <stdio.h>
#include "dp2.h"
#include "c5.h"
static int fails = 0;
#define EXPECT(c) do { if (!(c)) { printf("FAIL line %d: %s\n", __LINE__, #c); fails++; } } while (0)
int main(void) {
    double q[5] = {0.1, 0.2, 0.3, 0.1, 0.0}, z[5] = {0}, tau[5], u[5], x[1], f[2];
    double p2[DP2_NP] = {9.81, 0.04, 1.0, 1.0, 0.5, 0.5};   /* g h m1 m2 l1 l2 */
    double p5[C5_NP];
    int i;
    for (i = 0; i < C5_NP; i++) p5[i] = 0.1;
    p5[C5_P_G] = 9.81;
    /* still, dp2: u1 = -g (m1 l1 sin q1 + m2 (l1 sin q1 + l2 sin q2)) */
    EXPECT(dp2_inverse_dynamics(q, z, z, p2, tau, u) == DP2_OK);
    EXPECT(fabs(u[0] + 9.81 * (0.5 * sin(0.1) + 0.5 * sin(0.1) + 0.5 * sin(0.2))) < 1e-12);
    EXPECT(c5_inverse_dynamics(q, z, z, p5, tau, u) == C5_OK);
    q[0] = NAN;
    EXPECT(dp2_inverse_dynamics(q, z, z, p2, tau, u) == DP2_ERR_NONFINITE && isnan(u[0]) && isnan(tau[1]));
    EXPECT(c5_id_zmp(q, z, z, p5, tau, u, x, f) == C5_ERR_NONFINITE && isnan(x[0]) && isnan(f[1]));
    q[0] = INFINITY;
    EXPECT(dp2_zmp(q, z, z, p2, x, f) == DP2_ERR_NONFINITE && isnan(x[0]));
    q[0] = 0.1;
    z[0] = 1e200;                                 /* finite input, overflowing output */
    EXPECT(dp2_inverse_dynamics(q, z, z, p2, tau, u) == DP2_ERR_NONFINITE && isnan(u[0]));
    z[0] = 0.0;
    p2[DP2_P_M_LINK1] = 0.0;
    EXPECT(dp2_check_params(p2) == DP2_P_M_LINK1);
    EXPECT(dp2_inverse_dynamics(q, z, z, p2, tau, u) == DP2_ERR_ARG && isnan(u[1]));
    printf("%d failed\n", fails);
    return fails != 0;
}
"""


def _compile_and_run(cc, flags, root, tmp_path, tag):
    src = tmp_path / f"fw_{tag}.c"
    src.write_text(_FIRMWARE)
    exe = tmp_path / f"fw_{tag}"
    srcs = [str(s) for n in ("dp2", "c5") for s in generated.sources(n, root)]
    r = subprocess.run([cc, *STRICT, *flags, f"-I{root / 'dp2'}", f"-I{root / 'c5'}", str(src), *srcs, "-lm",
                        "-o", str(exe)], capture_output=True, text=True, timeout=120)
    if r.returncode != 0:
        return r.returncode, r.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=30)
    return run.returncode, run.stdout


@pytest.mark.parametrize("cc", ["gcc", "clang"])
@pytest.mark.parametrize("opt", ["-O0", "-O3"])   # -O2: generated.load's own build
def test_two_user_models_in_one_firmware_binary(user_root, tmp_path, cc, opt):
    """Two user models (2 and 5 links) compiled strictly into one binary; NaN / Inf / overflow / bad
    parameter inputs give the documented status codes and NaN outputs (never a crash or a number)."""
    if shutil.which(cc) is None:
        pytest.skip(f"{cc} not installed")
    rc, out = _compile_and_run(cc, [opt], user_root, tmp_path, f"{cc}{opt}")
    assert rc == 0, out[-2000:]


def test_each_user_header_is_self_contained(user_root, tmp_path):
    for spec in USER_SPECS:
        src = tmp_path / f"only_{spec.name}.c"
        src.write_text(f'#include "{spec.name}.h"\nint f(void) {{ return {spec.name.upper()}_NQ; }}\n')
        for cc in ("gcc", "clang"):
            r = subprocess.run([cc, *STRICT, f"-I{user_root / spec.name}", "-c", str(src), "-o", "/dev/null"],
                               capture_output=True, text=True, timeout=60)
            assert r.returncode == 0, (cc, spec.name, r.stderr)


def test_fast_math_build_is_refused_or_correct(user_root, tmp_path):
    rc, out = _compile_and_run("gcc", ["-O3", "-ffast-math"], user_root, tmp_path, "fastmath")
    assert rc == 0 or "fast-math" in out.lower() or "fast_math" in out.lower(), out[-2000:]


# --------------------------------------------------------------------------------------------------
# OCPs on the user's models, from a script
# --------------------------------------------------------------------------------------------------
def _target(k=21):
    s = np.linspace(0.0, 1.0, k)
    return s, 0.2 + 0.6 * (3 * s**2 - 2 * s**3)


@pytest.fixture(scope="module")
def dp2_problem(user_root):
    from ocp.problem import StandupProblem, absolute_angles
    model = Model.load("dp2", root=user_root)
    s, target = _target()
    return StandupProblem(q_start=absolute_angles(np.radians([20.0, -60.0])), q_end=np.zeros(2),
                          params=model.pack({"g": 9.81, "h": 0.04, "m": [1.0, 3.0], "l": [0.3, 0.4]}),
                          u_max=np.array([30.0, 20.0]), support=(-0.05, 0.12),
                          theta_limits=np.radians([[-60.0, 60.0], [-150.0, 10.0]]), target_s=s, target=target,
                          duration=2.0, seat_off=0.3, model=model, name="my leg")


def _solve(problem, **cfg):
    from ocp.collocation import OCPConfig, StandupOCP
    config = OCPConfig(**{"n_intervals": 10, "compiled": "no", **cfg})
    return StandupOCP.for_problem(problem, config).solve(problem)


@pytest.mark.parametrize("transcription", ["trapezoidal", "hermite_simpson"])
def test_user_two_link_ocp_riccati_equals_ipopt(dp2_problem, transcription):
    """A 2-link model of the user's own (not in derive/models.toml): the default objective with both
    solvers, the same optimum (KL within 1e-6); a custom objective with Ipopt, and riccati refusing
    it by name (it takes the reward KL alone)."""
    from ocp.problem import ProblemError
    from ocp.terms import ControlEffort, RewardKL
    a = _solve(dp2_problem, solver="ipopt", transcription=transcription)
    b = _solve(dp2_problem, solver="riccati", transcription=transcription)
    assert a.success and b.success, (a.message, b.message)
    assert abs(a.kl - b.kl) < 1e-6 and a.kl > 0
    if transcription != "trapezoidal":
        return
    custom = dp2_problem.with_(objective=(RewardKL(), ControlEffort(weight=0.01)))
    c = _solve(custom, solver="ipopt")
    assert c.success and c.kl >= a.kl - 1e-9                  # the KL alone was optimal for the KL
    assert c.extra["terms"]["ControlEffort"] > 0
    with pytest.raises(ProblemError, match="ControlEffort"):
        _solve(custom, solver="riccati")


def _static_need(problem):
    """max over the two resting postures of |u_j| [N m], from the model's own inverse dynamics."""
    z = np.zeros(problem.model.n)
    return np.maximum(*(np.abs(np.asarray(problem.model.functions["id"](q, z, z, problem.params)[1]).ravel())
                        for q in (problem.q_start, problem.q_end)))


@pytest.mark.xfail(strict=True, reason="finding 6 (low, maybe local optima): riccati and Ipopt do not always end at "
                   "the same point from the same start: fatip3 with u_max = 1.02 x the static need, 10 intervals: "
                   "Ipopt Solve_Succeeded (KL 0.507, 208 iterations), riccati Restoration_Failed since session 12 (its "
                   "restoration has no elastic variables on the path rows, the torque limits; Line_Search_Failed in "
                   "150 before; solver 'auto' hands it to Ipopt); also chain4 unlifted (Ipopt KL 0.0081916, riccati "
                   "0.0080116: bench/probe12_reproducers.py, 12 s cold)")
def test_riccati_and_ipopt_agree_near_the_torque_margin():
    from ocp.problem import hoap3_problem
    s, target = _target()
    base = hoap3_problem(s, target, duration=2.5)
    prob = base.with_(u_max=_static_need(base) * 1.02 + 1e-3)
    a, b = _solve(prob, solver="ipopt"), _solve(prob, solver="riccati")
    assert a.success == b.success and (not a.success or abs(a.kl - b.kl) < 1e-6), \
        (a.success, a.kl, a.message[:80], b.success, b.kl, b.message[:80])


@pytest.mark.parametrize("solver", ["ipopt", "riccati"])
def test_torque_infeasible_stand_up_names_the_torque_limit(solver):
    from ocp.problem import ProblemError, hoap3_problem
    s, target = _target()
    base = hoap3_problem(s, target, duration=2.5)
    prob = base.with_(u_max=_static_need(base) * 1.02 + 1e-3)
    try:
        r = _solve(prob, solver=solver, n_intervals=20)
    except ProblemError as exc:
        assert "torque" in str(exc)
        return
    assert not r.success and "torque" in r.message, r.message


def test_user_problem_edges_are_reported_by_name(dp2_problem):
    """Torque limits too small to hold the seat: a ProblemError naming the joint and the torque;
    seat-off at 1: refused naming seat_off; at 0: the seated ZMP outside the sole named; a target on
    7 (or 2) samples on a 10-interval grid: solved."""
    from ocp.problem import ProblemError
    with pytest.raises(ProblemError, match=r"joint2 torque .*above its limit"):
        _solve(dp2_problem.with_(u_max=np.array([30.0, 0.5])))
    with pytest.raises(ProblemError, match="seat_off"):
        dp2_problem.with_(seat_off=1.0)
    with pytest.raises(ProblemError, match=r"seated \(start\) posture the ZMP .* outside the sole"):
        _solve(dp2_problem.with_(seat_off=0.0))       # its seated COM is 90 mm behind the ankle
    for k in (7, 2):
        s, target = _target(k)
        r = _solve(dp2_problem.with_(target_s=s, target=target))
        assert r.success and np.isfinite(r.kl), r.message


def test_infinite_duration_is_refused_by_name(dp2_problem):
    from ocp.problem import ProblemError
    with pytest.raises(ProblemError, match="duration"):
        dp2_problem.with_(duration=float("inf"))


@pytest.mark.parametrize("bounds", [{"lower": np.inf}, {"upper": -np.inf}], ids=["lower+inf", "upper-inf"])
def test_path_constraint_with_an_impossible_infinite_bound_is_refused(dp2_problem, bounds):
    from ocp.problem import ProblemError
    from ocp.terms import PathConstraint
    knee = PathConstraint(lambda t, q, qd, qdd, u, zmp: qd[1], name="knee rate", **bounds)
    with pytest.raises(ProblemError, match="knee rate"):
        _solve(dp2_problem.with_(constraints=(knee,)))


def test_tracking_with_an_infinite_joint_weight_is_refused(dp2_problem):
    from ocp.problem import ProblemError
    from ocp.terms import Tracking
    track = Tracking(theta_ref=np.zeros((3, 2)), s_ref=(0.0, 0.5, 1.0), joint_weights=(np.inf, 1.0))
    with pytest.raises(ProblemError, match="joint_weights"):
        dp2_problem.with_(objective=(track,))


def test_target_length_mismatch_message_names_the_lengths(dp2_problem):
    from ocp.problem import ProblemError
    s7 = np.linspace(0, 1, 7)
    with pytest.raises(ProblemError, match=r"7.*21|21.*7"):
        dp2_problem.with_(target_s=s7)


# --------------------------------------------------------------------------------------------------
# regenerating: python -m derive with the user's model file; the generated CMake
# --------------------------------------------------------------------------------------------------
def test_derive_with_a_user_model_file_keeps_the_shipped_models(tmp_path, monkeypatch):
    import derive.__main__ as cli
    pkg = tmp_path / "generated"
    shutil.copytree(generated.ROOT, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(cli, "default_out", lambda: pkg)        # the package folder, in a copy
    user = _toml(tmp_path, '[[model]]\nname = "myleg"\nn_links = 2\n')
    rc = cli.main(["--models", str(user), "-q"])
    shipped = [n for n in ("fatip3", "hoap3seg", "chain4") if (pkg / n / f"{n}.json").is_file()]
    assert rc == 2 or shipped == ["fatip3", "hoap3seg", "chain4"], (rc, shipped, sorted(p.name for p in pkg.iterdir()))


@pytest.mark.parametrize("name", ["all", "m"])
def test_generated_cmake_builds_for_any_accepted_model_name(tmp_path, name):
    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed")
    try:
        spec = ModelSpec(name=name, n_links=2)
    except SpecError as exc:
        assert name in str(exc)
        return
    gen = tmp_path / "gen"
    write_generated([spec], gen)
    proj = tmp_path / "fw"
    proj.mkdir()
    (proj / "CMakeLists.txt").write_text(f"cmake_minimum_required(VERSION 3.13)\nproject(fw C)\n"
                                         f"add_subdirectory({gen} generated)\nadd_executable(fw main.c)\n"
                                         f"target_link_libraries(fw PRIVATE {name})\n")
    (proj / "main.c").write_text(f'#include "{name}.h"\nint main(void) {{ double p[6] = {{0}}; '
                                 f'return {name}_check_params(p) != 0 ? 0 : 1; }}\n')
    r = subprocess.run(["cmake", "-S", str(proj), "-B", str(proj / "build")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-1500:]
    r = subprocess.run(["cmake", "--build", str(proj / "build")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, (r.stdout + r.stderr)[-1500:]


# --------------------------------------------------------------------------------------------------
# the CLI on a user's configuration naming their own model
# --------------------------------------------------------------------------------------------------
def _standup(args, cwd, timeout=120):
    return subprocess.run([sys.executable, "-m", "standup.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)


def test_cli_user_model_config_errors_exit_2_naming_the_field(user_root, tmp_path):
    """[model] name/root at a user's generated folder: a posture of the wrong length, then gains of
    the wrong length, then a model whose joints HOAP-3 lacks: exit 2, the file and [table] key named."""
    cases = [("", "[problem] q_start_deg"),
             ('[problem]\nq_start_deg = [20.0, -40.0]\nq_end_deg = [0.0, 0.0]\n', "[baseline] kp_Nm_per_rad"),
             ('[problem]\nq_start_deg = [20.0, -40.0]\nq_end_deg = [0.0, 0.0]\n'
              '[baseline]\nkp_Nm_per_rad = [60.0, 60.0]\nkd_Nms_per_rad = [2.0, 2.0]\n'
              '[sil]\nservo_kp_Nm_per_rad = [2000.0, 2000.0]\nservo_kd_Nms_per_rad = [25.0, 25.0]\n', "joint1")]
    for extra, named in cases:
        cfg = tmp_path / "mine.toml"
        cfg.write_text(f'[model]\nname = "dp2"\nroot = "{user_root}"\n{extra}[ocp]\nn_intervals = 10\nstarts = 1\n')
        r = _standup(["solve", "--config", str(cfg), "--runs", str(tmp_path / "runs")], cwd=tmp_path)
        assert r.returncode == 2, r.stderr[-1500:]
        assert "Traceback" not in r.stderr and str(cfg.name) in r.stderr and named in r.stderr, r.stderr
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


def test_hoap3_problem_refuses_postures_it_cannot_map(user_root):
    from ocp.problem import ProblemError, hoap3_problem
    model = Model.load("dp2", root=user_root)
    s, target = _target()
    with pytest.raises(ProblemError, match="joint1"):
        hoap3_problem(s, target, model=model, params=model.pack({"g": 9.81, "h": 0.04, "m": [1.0, 3.0], "l": [0.3, 0.4]}),
                      u_max=np.array([30.0, 20.0]), theta_limits=np.radians([[-60.0, 60.0], [-150.0, 10.0]]))


def test_chair_problem_is_not_refused_for_the_unsupported_seated_torque():
    from ocp.problem import hoap3_problem
    s, target = _target()
    base = hoap3_problem(s, target)
    r = _solve(base.with_(u_max=base.u_max * 0.6), chair=True)
    assert r.success, r.message


@pytest.mark.parametrize("extra,named", [('[model]\nname = "hoap3seg"\n', "[model] name"),
                                         ("", "similarity_weight")], ids=["hoap3seg", "similarity"])
def test_cli_riccati_clash_is_a_config_error(tmp_path, extra, named):
    cfg = tmp_path / "mine.toml"
    sim = "similarity_weight = 0.1\n" if named == "similarity_weight" else ""
    cfg.write_text(f'{extra}[cohort]\ntrials = 1\n[identification]\nenabled = false\n[baseline]\nenabled = false\n'
                   f'[deploy]\nchair_model = false\n[ocp]\nn_intervals = 10\nstarts = 1\nsolver = "riccati"\n{sim}')
    r = _standup(["solve", "--config", str(cfg), "--runs", str(tmp_path / "runs")], cwd=tmp_path)
    assert r.returncode == 2 and named in r.stderr and "Traceback" not in r.stderr, (r.returncode, r.stderr[-800:])


def test_model_spec_is_hashable():
    a, b = ModelSpec(name="x", n_links=2), ModelSpec(name="x", n_links=2)
    assert len({a, b}) == 1


def test_firmware_project_builds_for_a_two_link_user_model(user_root, tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed")
    build = tmp_path / "build"
    r = subprocess.run(["cmake", "-S", str(ROOT / "docs" / "tutorials" / "firmware"), "-B", str(build),
                        "-DSTANDUP_MODEL=dp2", f"-DSTANDUP_GENERATED_DIR={user_root}"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-1500:]
    r = subprocess.run(["cmake", "--build", str(build)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, (r.stdout + r.stderr)[-1500:]


@pytest.mark.parametrize("field,value", [("dt", 0.0), ("dt", float("nan")), ("dt", 5.0), ("popsize", 0),
                                         ("maxiter", -1), ("tol", float("nan")), ("via_time_bounds", (0.9, 0.1))])
def test_baseline_config_refuses_bad_values_by_name(field, value):
    from ocp.baseline import BaselineConfig
    with pytest.raises(ValueError, match=field):
        BaselineConfig(**{field: value})


@pytest.mark.parametrize("field,value", [("chair", "no"), ("free_time", "no"), ("lifted", "no"),
                                         ("regularisation", float("inf"))])
def test_ocp_config_refuses_wrong_types_by_name(field, value):
    from ocp.collocation import OCPConfig
    with pytest.raises(ValueError, match=field):
        OCPConfig(**{field: value})


def test_ocp_ipopt_option_errors_name_the_option(dp2_problem):
    with pytest.raises(ValueError, match="max_iter"):
        _solve(dp2_problem, ipopt={"max_iter": 5})


def test_hoap3_problem_without_robot_data_raises_problem_error(user_root):
    from ocp.problem import ProblemError, hoap3_problem
    model = Model.load("dp2", root=user_root)
    s, target = _target()
    with pytest.raises(ProblemError, match="joint1"):
        hoap3_problem(s, target, model=model, params=model.pack({"g": 9.81, "h": 0.04, "m": [1.0, 3.0], "l": [0.3, 0.4]}),
                      q_start=np.zeros(2), q_end=np.zeros(2))


def test_multistart_nan_amplitude_is_refused_by_name(dp2_problem):
    from ocp.collocation import OCPConfig, StandupOCP
    ocp = StandupOCP.for_problem(dp2_problem, OCPConfig(n_intervals=10, compiled="no"))
    with pytest.raises(ValueError, match="amplitude_deg"):
        ocp.solve_multistart(dp2_problem, starts=2, amplitude_deg=float("nan"), verify=False)
