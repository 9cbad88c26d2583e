"""The combined call ``<name>_id_zmp`` (inverse dynamics and ZMP in one pass, issue 15) against the two
separate calls it replaces: the same outputs and the same status codes, for every shipped model and for
chains of N = 1..8 links, at random states and at hand-made bad inputs (docs/codegen.md, "The combined
call").  The separate calls are the independent implementation here: two other kernels, two other sets
of checks."""
import numpy as np
import pytest

import generated
from derive import ModelSpec, ne_functions
from derive.codegen import render_model
from derive.ne_casadi import c_kernels
from conftest import random_params, random_states, rel_err
from test_codegen import build_harness, run_harness, shipped_spec

OK, NO_CONTACT, ARG, NONFINITE = 0, 2, 3, 4
#: columns of the harness's status row: inverse_dynamics, zmp, id_zmp
S_ID, S_ZMP, S_BOTH = 0, 2, 7


def _inputs(spec, rng, k):
    """k random valid states and parameter sets, then rows made bad by hand: a NaN angle, an infinite
    rate, a negative mass (ERR_ARG), a NaN in p, rates whose squares overflow (ERR_NONFINITE from the
    outputs) and accelerations of 1e308 (whatever the separate calls say, the combined one must too)."""
    n = spec.n_links
    q, qd, qdd = random_states(n, k, rng)
    tau = rng.uniform(-10, 10, (k, n))
    p = np.array([random_params(spec, rng) for _ in range(k)])
    names = spec.param_names()
    q[0, 0] = np.nan
    qd[1, -1] = np.inf
    p[2, names.index("m_1")] = -1.0
    p[3, names.index("l_1")] = np.nan
    qd[4, :] = 1e200
    qdd[5, :] = 1e308
    return q, qd, qdd, tau, p


def _check(out, n):
    s = out["status"].astype(int)
    sid, szmp, sboth = s[:, S_ID], s[:, S_ZMP], s[:, S_BOTH]
    # the status: the inverse dynamics' refusal if it refuses, else the ZMP's verdict
    want = np.where(sid != OK, sid, szmp)
    assert np.array_equal(sboth, want), np.flatnonzero(sboth != want)
    assert sboth[:5].tolist() == [NONFINITE, NONFINITE, ARG, NONFINITE, NONFINITE]     # the rows of _inputs
    assert (sboth == OK).sum() > len(sboth) // 4 and (sboth == NO_CONTACT).sum() > 0
    good = (sboth == OK) | (sboth == NO_CONTACT)
    # where it answers: the separate calls' numbers, bit for bit (NaN x_zmp where there is no contact)
    for key in ("tau", "u", "f", "x_zmp"):
        assert np.array_equal(out[f"id_zmp.{key}"][good], out[key][good], equal_nan=True), key
        assert rel_err(out[f"id_zmp.{key}"][sboth == OK], out[key][sboth == OK]) <= 1e-12
    assert np.all(np.isnan(out["id_zmp.x_zmp"][sboth == NO_CONTACT]))
    assert np.all(np.isfinite(out["id_zmp.f"][sboth == NO_CONTACT]))
    assert np.all(out["id_zmp.f"][sboth == NO_CONTACT][:, 1] <= 0)
    # where it refuses: every output NaN
    bad = ~good
    assert bad.sum() >= 5
    for key, size in (("tau", n), ("u", n), ("x_zmp", 1), ("f", 2)):
        assert np.all(np.isnan(out[f"id_zmp.{key}"][bad])), key


@pytest.mark.parametrize("which", ["fatip3", "hoap3seg", "chain4"])
def test_id_zmp_equals_the_separate_calls_for_the_shipped_models(which, tmp_path, rng):
    spec = shipped_spec(which)
    exe = build_harness(which, generated.ROOT, tmp_path, ["-O2"])
    _, out = run_harness(exe, spec, rng, inputs=_inputs(spec, rng, 400))
    _check(out, spec.n_links)


def test_id_zmp_equals_the_separate_calls_for_random_chains(tmp_path, rng):
    """N = 1..8, COM offsets and inertias drawn at random per N (seeded), generated into tmp_path."""
    for n in range(1, 9):
        full = bool(rng.integers(2)) if n not in (3, 8) else n == 8
        spec = ModelSpec(name=f"rand{n}", n_links=n, com_offset=full, inertia=full and bool(rng.integers(2)))
        for rel, text in render_model(spec).items():
            (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
            (tmp_path / rel).write_text(text)
        exe = build_harness(spec.name, tmp_path, tmp_path, ["-O1"])
        _, out = run_harness(exe, spec, rng, inputs=_inputs(spec, rng, 150))
        _check(out, n)


@pytest.mark.parametrize("n, full", [(1, False), (3, True), (5, False), (8, True)])
def test_id_zmp_kernel_forms_equal_the_separate_functions(n, full, rng):
    """Both forms of the kernel (derive.ne_casadi.ID_ZMP_FORMS; "u1" is a benchmark alternative) against
    the CasADi id and zmp functions, 1e-12 (x_zmp through its moment x_zmp F_z, as in test_codegen)."""
    spec = ModelSpec(name="k", n_links=n, com_offset=full, inertia=full)
    ref = ne_functions(spec)
    q, qd, qdd = random_states(n, 50, rng)
    p = np.array([random_params(spec, rng) for _ in range(50)])
    tau, u = (np.asarray(v).T for v in ref["id"].map(50)(q.T, qd.T, qdd.T, p.T))
    xz, f = (np.asarray(v).T for v in ref["zmp"].map(50)(q.T, qd.T, qdd.T, p.T))
    for form in ("shared", "u1"):
        fn = c_kernels(spec, id_zmp_form=form)["id_zmp"].fn
        t2, u2, xz2, f2 = (np.asarray(v).T for v in fn.map(50)(q.T, qd.T, qdd.T, p.T))
        assert rel_err(t2, tau) <= 1e-12 and rel_err(u2, u) <= 1e-12 and rel_err(f2, f) <= 1e-12, form
        assert rel_err((xz2 * f2[:, 1:]).T, (xz * f[:, 1:]).T) <= 1e-12, form
        if form == "shared":
            assert np.array_equal(t2, tau) and np.array_equal(xz2, xz) and np.array_equal(f2, f)
    with pytest.raises(ValueError, match="id_zmp_form"):
        c_kernels(spec, id_zmp_form="fast")
