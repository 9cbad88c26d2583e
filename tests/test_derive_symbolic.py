"""CORRECTNESS of the derivation (derive/lagrange.py): every expected value comes from a source
independent of it: the paper's appendix (eqs. 32-43), closed forms derived by hand below for the one-
and two-link chain, a Newton-Euler recursion written separately in this file, energy conservation,
and finite differences.  (tests/test_codegen.py checks *consistency*: C = CasADi = SymPy from the same
derivation.)  The mutation score of derive/lagrange.py is measured on this file alone
(docs/codegen.md); the ids ``n4``/``n5`` mark the slow large-chain cases, left out of that run.
"""
import numpy as np
import pytest
import sympy as sp

from derive import pack_params
from conftest import random_params, random_states, rel_err


@pytest.fixture(scope="module")
def derived():
    """derived(**ModelSpec fields) -> (spec, sym, CasADi functions), derived once per module run.

    Not conftest's process-wide lru_cache: under mutation testing the workers are forked from a
    process that already ran the tests, and a process-wide cache would hand them models derived by
    the unmutated code; a fixture's cache is rebuilt in every test session."""
    from derive import ModelSpec, casadi_functions, derive
    cache = {}

    def get(**kw):
        key = repr(sorted(kw.items()))
        if key not in cache:
            spec = ModelSpec(**kw)
            sym = derive(spec)
            cache[key] = (spec, sym, casadi_functions(sym))
        return cache[key]
    return get


def _appendix(sym):
    """H, C, G of the paper's appendix (eqs. 32-43) for the 3-link point-mass chain, in sym's symbols."""
    q1, q2, q3 = sym.q
    m1, m2, m3 = sym.masses
    l1, l2, l3 = (sym.p(f"l_{i}") for i in (1, 2, 3))
    g = sym.p("g")
    H = sp.Matrix([
        [l1**2 * (m1 + m2 + m3), (m2 + m3) * l1 * l2 * sp.cos(q1 - q2), m3 * l1 * l3 * sp.cos(q1 - q3)],
        [(m2 + m3) * l1 * l2 * sp.cos(q1 - q2), l2**2 * (m2 + m3), m3 * l2 * l3 * sp.cos(q2 - q3)],
        [m3 * l1 * l3 * sp.cos(q1 - q3), m3 * l2 * l3 * sp.cos(q2 - q3), l3**2 * m3]])      # eqs. 32-37
    c12 = -(m2 + m3) * l1 * l2 * sp.sin(q2 - q1)                                         # eq. 38
    c13 = -m3 * l1 * l3 * sp.sin(q3 - q1)                                                # eq. 39
    c23 = -m3 * l2 * l3 * sp.sin(q3 - q2)                                                # eq. 40
    C = sp.Matrix([[0, c12, c13], [-c12, 0, c23], [-c13, -c23, 0]])
    G = sp.Matrix([-g * l1 * (m1 + m2 + m3) * sp.sin(q1), -g * l2 * (m2 + m3) * sp.sin(q2),
                   -g * l3 * m3 * sp.sin(q3)])                                           # eqs. 41-43
    return H, C, G


def test_matches_paper_appendix_entry_by_entry(derived):
    spec, sym, _ = derived(name="fatip3", n_links=3)
    H, C, G = _appendix(sym)
    for i in range(3):
        assert sp.simplify(sym.G[i] - G[i]) == 0, f"g_{i + 1}"
        for j in range(3):
            assert sp.simplify(sym.H[i, j] - H[i, j]) == 0, f"h_{i + 1}{j + 1}"
            assert sp.simplify(sym.Cp[i, j] - C[i, j]) == 0, f"c_{i + 1}{j + 1}"
    # eq. 31: the velocity terms are C times the squared velocities, nothing else
    squares = sym.qd.applyfunc(lambda v: v**2)
    assert (sym.bias - sym.Cp * squares).applyfunc(sp.simplify) == sp.zeros(3, 1)


@pytest.mark.parametrize("kw", [dict(n_links=3), dict(n_links=2, com_offset=True, inertia=True),
                                dict(n_links=4, com_offset=True, inertia=True)], ids=["n3", "n2_full", "n4_full"])
def test_static_zmp_is_com_and_u1_is_minus_g_m_xcom(kw, rng, derived):
    spec, sym, f = derived(name="m", **kw)
    n = spec.n_links
    for _ in range(50):
        p = random_params(spec, rng)
        q = rng.uniform(-1.5, 1.5, n)
        z = np.zeros(n)
        x_zmp, force = (np.asarray(v).ravel() for v in f["zmp"](q, z, z, p))
        com = np.asarray(f["com"](q, z, p)[0]).ravel()
        _, u = (np.asarray(v).ravel() for v in f["id"](q, z, z, p))
        big_m = p[2:2 + n].sum()
        assert x_zmp[0] == pytest.approx(com[0], rel=1e-12, abs=1e-14)
        assert u[0] == pytest.approx(-p[0] * big_m * com[0], rel=1e-12, abs=1e-12)
        assert force == pytest.approx([0.0, p[0] * big_m], rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("kw", [dict(n_links=3), dict(n_links=3, com_offset=True, inertia=True)])
def test_zmp_equals_minus_ankle_moment_over_vertical_force(kw, rng, derived):
    """conventions.md: x_zmp = -(u1 + h F_x) / F_z, an identity eq. 1 must satisfy."""
    spec, sym, f = derived(name="m", **kw)
    q, qd, qdd = random_states(spec.n_links, 300, rng)
    for k in range(300):
        p = random_params(spec, rng)
        x_zmp, force = (np.asarray(v).ravel() for v in f["zmp"](q[k], qd[k], qdd[k], p))
        u = np.asarray(f["id"](q[k], qd[k], qdd[k], p)[1]).ravel()
        expect = -(u[0] + p[1] * force[0]) / force[1]
        assert abs(x_zmp[0] - expect) <= 1e-10 * max(1.0, abs(expect))


def newton_euler(spec, p, q, qd, qdd):
    """Joint torques u by Newton-Euler, written independently of the Lagrangian derivation.

    Link k's COM: r_k = sum_{j<k} l_j e(q_j) + c_k e(q_k) + d_k e_perp(q_k), e(a) = (sin a, cos a),
    e_perp(a) = (cos a, -sin a) (forward when the link is vertical).  The torque at joint i balances the
    rate of angular momentum of links i..N about joint i and their weight: for each link the moment
    of m_k a_k about the joint plus its spin I_k q_k''.
    """
    n = spec.n_links
    names = spec.param_names()
    val = dict(zip(names, p))
    g, m = val["g"], np.array([val[f"m_{i + 1}"] for i in range(n)])
    ln = np.array([val[f"l_{i + 1}"] for i in range(n)])
    c = np.array([val[f"c_{i + 1}"] for i in range(n)]) if spec.com_offset else ln
    d = np.array([val[f"d_{i + 1}"] for i in range(n)]) if spec.com_offset else np.zeros(n)
    inertia = np.array([val[f"I_{i + 1}"] for i in range(n)]) if spec.inertia else np.zeros(n)
    e = np.stack([np.sin(q), np.cos(q)], axis=1)
    e_perp = np.stack([np.cos(q), -np.sin(q)], axis=1)
    # second time derivatives: e'' = q'' e_perp - q'^2 e, e_perp'' = -q'' e - q'^2 e_perp
    e_acc = qdd[:, None] * e_perp - (qd ** 2)[:, None] * e
    perp_acc = -qdd[:, None] * e - (qd ** 2)[:, None] * e_perp
    joints = np.vstack([np.zeros(2), np.cumsum(ln[:, None] * e, axis=0)])[:n]
    com = joints + c[:, None] * e + d[:, None] * e_perp
    joint_acc = np.vstack([np.zeros(2), np.cumsum(ln[:, None] * e_acc, axis=0)])[:n]
    com_acc = joint_acc + c[:, None] * e_acc + d[:, None] * perp_acc
    force = m[:, None] * (com_acc - np.array([0.0, -g]))        # net force needed on each link
    u = np.zeros(n)
    for i in range(n):
        r = com[i:] - joints[i]
        u[i] = np.sum(r[:, 1] * force[i:, 0] - r[:, 0] * force[i:, 1]) + np.sum(inertia[i:] * qdd[i:])
    return u


def newton_euler_zmp_com(spec, p, q, qd, qdd):
    """(x_zmp, F_x, F_z, x_com, z_com) of the same chain, from the floor's reaction: the force the floor
    applies is the sum of the links' m_k (a_k + g e_z); its moment about the ankle is u_1; the ZMP on the
    sole, h below the ankle, is where that moment vanishes: x_zmp = -(u_1 + h F_x) / F_z."""
    n = spec.n_links
    val = dict(zip(spec.param_names(), p))
    g, h, m = val["g"], val["h"], np.array([val[f"m_{i + 1}"] for i in range(n)])
    ln = np.array([val[f"l_{i + 1}"] for i in range(n)])
    c = np.array([val[f"c_{i + 1}"] for i in range(n)]) if spec.com_offset else ln
    d = np.array([val[f"d_{i + 1}"] for i in range(n)]) if spec.com_offset else np.zeros(n)
    e = np.stack([np.sin(q), np.cos(q)], axis=1)
    e_perp = np.stack([np.cos(q), -np.sin(q)], axis=1)
    e_acc = qdd[:, None] * e_perp - (qd ** 2)[:, None] * e
    perp_acc = -qdd[:, None] * e - (qd ** 2)[:, None] * e_perp
    joints = np.vstack([np.zeros(2), np.cumsum(ln[:, None] * e, axis=0)])[:n]
    com = joints + c[:, None] * e + d[:, None] * e_perp
    joint_acc = np.vstack([np.zeros(2), np.cumsum(ln[:, None] * e_acc, axis=0)])[:n]
    acc = joint_acc + c[:, None] * e_acc + d[:, None] * perp_acc
    fx, fz = np.sum(m * acc[:, 0]), np.sum(m * (acc[:, 1] + g))
    u1 = newton_euler(spec, p, q, qd, qdd)[0]
    return -(u1 + h * fx) / fz, fx, fz, m @ com[:, 0] / m.sum(), m @ com[:, 1] / m.sum()


@pytest.mark.parametrize("kw", [dict(n_links=3), dict(n_links=3, com_offset=True, inertia=True),
                                dict(n_links=5, com_offset=True, inertia=True), dict(n_links=1)],
                         ids=["n3", "n3_full", "n5_full", "n1"])
def test_inverse_dynamics_matches_independent_newton_euler(kw, rng, derived):
    spec, sym, f = derived(name="m", **kw)
    n = spec.n_links
    q, qd, qdd = random_states(n, 1000, rng)
    worst = worst_zmp = 0.0
    for k in range(1000):
        p = random_params(spec, rng)
        tau, u = (np.asarray(v).ravel() for v in f["id"](q[k], qd[k], qdd[k], p))
        ref = newton_euler(spec, p, q[k], qd[k], qdd[k])
        worst = max(worst, rel_err(u, ref))
        # tau = A^-T u: (u1 - u2, u2 - u3, ..., uN)
        assert np.allclose(tau, ref - np.append(ref[1:], 0.0), rtol=0, atol=1e-10 * np.abs(ref).max())
        if k % 10 == 0:      # ZMP (the I alpha term included), ground force and COM, from the floor's side
            x_zmp, force = (np.asarray(v).ravel() for v in f["zmp"](q[k], qd[k], qdd[k], p))
            com = np.asarray(f["com"](q[k], qd[k], p)[0]).ravel()
            zr, fx, fz, xc, zc = newton_euler_zmp_com(spec, p, q[k], qd[k], qdd[k])
            assert rel_err(force, [fx, fz]) <= 1e-10 and rel_err(com, [xc, zc]) <= 1e-12
            if fz > 1e-3 * abs(fx) and fz > 1e-6:
                worst_zmp = max(worst_zmp, abs(x_zmp[0] - zr) / max(1.0, abs(zr)))
    assert worst <= 1e-10 and worst_zmp <= 1e-10


def _shipped(name):
    """A model shipped in generated/ (derive/models.toml), its CasADi functions and its compiled C."""
    from derive import Model
    model = Model.load(name)
    return model, model.functions, model.load_c()


@pytest.mark.parametrize("name", ["hoap3seg", "chain4"])
def test_shipped_models_c_and_casadi_match_newton_euler(name, rng):
    """The generated C and the CasADi functions of the shipped models with 2-D COM offsets and inertias
    against the Newton-Euler recursion above, at random states and random (signed-offset) parameters."""
    model, f, lib = _shipped(name)
    assert model.spec.com_offset and model.spec.inertia
    n = model.n
    q, qd, qdd = random_states(n, 200, rng)
    for k in range(200):
        p = random_params(model.spec, rng)
        ref = newton_euler(model.spec, p, q[k], qd[k], qdd[k])
        status, (tau_c, u_c) = lib.call("id", q[k], qd[k], qdd[k], p)
        u_cas = np.asarray(f["id"](q[k], qd[k], qdd[k], p)[1]).ravel()
        assert status == lib.OK
        assert rel_err(u_c, ref) <= 1e-10 and rel_err(u_cas, ref) <= 1e-10
        zr, fx, fz, xc, zc = newton_euler_zmp_com(model.spec, p, q[k], qd[k], qdd[k])
        status, (x_zmp, force) = lib.call("zmp", q[k], qd[k], qdd[k], p)
        assert rel_err(force, [fx, fz]) <= 1e-10
        if fz > 0:
            assert status == lib.OK and abs(x_zmp[0] - zr) <= 1e-10 * max(1.0, abs(zr))
        status, (com, _) = lib.call("com", q[k], qd[k], p)
        assert status == lib.OK and rel_err(com, [xc, zc]) <= 1e-12


def energy_rate_oracle(spec):
    """(E, dE/dt) as CasADi functions of (q, q', q'', p), built here from the kinematics alone:
    T = sum 1/2 m_k |r_k'|^2 + 1/2 I_k q_k'^2, V = g sum m_k z_k, with r_k = sum_{j<k} l_j e(q_j) +
    c_k e(q_k) + d_k e_perp(q_k) (not derive's H or G).  dE/dt by CasADi's exact differentiation."""
    import casadi as ca
    n = spec.n_links
    q, qd, qdd = (ca.SX.sym(s, n) for s in ("q", "qd", "qdd"))
    p = ca.SX.sym("p", spec.n_params)
    val = {name: p[i] for i, name in enumerate(spec.param_names())}
    ln = [val[f"l_{i + 1}"] for i in range(n)]
    c = [val[f"c_{i + 1}"] for i in range(n)] if spec.com_offset else ln
    d = [val[f"d_{i + 1}"] for i in range(n)] if spec.com_offset else [0] * n
    inertia = [val[f"I_{i + 1}"] for i in range(n)] if spec.inertia else [0] * n
    kinetic, potential = 0, 0
    for k in range(n):
        x = sum(ln[j] * ca.sin(q[j]) for j in range(k)) + c[k] * ca.sin(q[k]) + d[k] * ca.cos(q[k])
        z = sum(ln[j] * ca.cos(q[j]) for j in range(k)) + c[k] * ca.cos(q[k]) - d[k] * ca.sin(q[k])
        vx, vz = ca.jtimes(x, q, qd), ca.jtimes(z, q, qd)
        kinetic += 0.5 * val[f"m_{k + 1}"] * (vx ** 2 + vz ** 2) + 0.5 * inertia[k] * qd[k] ** 2
        potential += val["g"] * val[f"m_{k + 1}"] * z
    energy = kinetic + potential
    rate = ca.jtimes(energy, q, qd) + ca.jtimes(energy, qd, qdd)
    return ca.Function("rate", [q, qd, qdd, p], [energy, rate])


@pytest.mark.parametrize("kw", [dict(n_links=3, com_offset=True, inertia=True),
                                dict(n_links=4, com_offset=True, inertia=True), dict(n_links=3)],
                         ids=["n3_full", "n4_full", "n3"])
def test_power_balance_de_dt_equals_qdot_tau(kw, rng, derived):
    """Energy oracle: along any motion the power of the generalised forces is the rate of change of the
    energy, dE/dt = q' . tau, at random states and accelerations (not only for tau = 0)."""
    spec, sym, f = derived(name="m", **kw)
    rate = energy_rate_oracle(spec)
    q, qd, qdd = random_states(spec.n_links, 300, rng)
    for k in range(300):
        p = random_params(spec, rng)
        tau = np.asarray(f["id"](q[k], qd[k], qdd[k], p)[0]).ravel()
        energy, de_dt = (float(v) for v in rate(q[k], qd[k], qdd[k], p))
        scale = np.abs(qd[k] * tau).sum() + 1e-12
        assert abs(de_dt - qd[k] @ tau) <= 1e-10 * scale


@pytest.mark.parametrize("name", ["hoap3seg", "chain4"])
def test_shipped_models_power_balance_in_c(name, rng):
    model, f, lib = _shipped(name)
    rate = energy_rate_oracle(model.spec)
    q, qd, qdd = random_states(model.n, 100, rng)
    for k in range(100):
        p = random_params(model.spec, rng)
        status, (tau, _) = lib.call("id", q[k], qd[k], qdd[k], p)
        _, de_dt = (float(v) for v in rate(q[k], qd[k], qdd[k], p))
        assert status == lib.OK and abs(de_dt - qd[k] @ tau) <= 1e-10 * (np.abs(qd[k] * tau).sum() + 1e-12)


def test_energy_is_conserved_without_torques(rng, derived):
    from scipy.integrate import solve_ivp
    spec, sym, f = derived(name="m", n_links=3, com_offset=True, inertia=True)
    p = random_params(spec, rng)
    n = spec.n_links
    zero = np.zeros(n)

    def rhs(_t, y):
        return np.concatenate([y[n:], np.asarray(f["fd"](y[:n], y[n:], zero, p)).ravel()])

    def energy(y):
        H = np.asarray(f["terms"](y[:n], y[n:], p)[0])
        com = np.asarray(f["com"](y[:n], y[n:], p)[0]).ravel()
        return 0.5 * y[n:] @ H @ y[n:] + p[0] * p[2:2 + n].sum() * com[1]

    y0 = np.concatenate([[0.3, -0.8, 0.5], [1.0, -2.0, 0.5]])
    sol = solve_ivp(rhs, (0, 3.0), y0, method="DOP853", rtol=1e-12, atol=1e-12, dense_output=False)
    assert sol.success
    e = np.array([energy(y) for y in sol.y.T])
    swing = np.ptp([0.5 * y[n:] @ np.asarray(f["terms"](y[:n], y[n:], p)[0]) @ y[n:] for y in sol.y.T])
    assert swing > 0.1 * abs(e[0])          # the motion is real: kinetic energy swings a lot
    assert np.max(np.abs(e - e[0])) <= 1e-8 * max(abs(e[0]), swing)


@pytest.mark.parametrize("n", [4], ids=["n4_full"])
def test_forward_dynamics_inverts_inverse_dynamics(n, rng, derived):
    spec, sym, f = derived(name="m", n_links=n, com_offset=True, inertia=True)
    q, qd, qdd = random_states(n, 200, rng)
    for k in range(200):
        p = random_params(spec, rng)
        tau = f["id"](q[k], qd[k], qdd[k], p)[0]
        assert rel_err(np.asarray(f["fd"](q[k], qd[k], tau, p)).ravel(), qdd[k]) < 1e-9


@pytest.mark.parametrize("n", [5], ids=["n5_full"])
def test_h_is_symmetric_positive_definite(n, rng, derived):
    spec, sym, f = derived(name="m", n_links=n, com_offset=True, inertia=True)
    for _ in range(100):
        p = random_params(spec, rng)
        H = np.asarray(f["terms"](rng.uniform(-3, 3, n), np.zeros(n), p)[0])
        assert np.allclose(H, H.T, atol=0)
        assert np.linalg.eigvalsh(H).min() > 0


def test_linearisation_matches_finite_differences(rng, derived):
    spec, sym, f = derived(name="m", n_links=3)
    n = 3
    for _ in range(20):
        p = random_params(spec, rng)
        q, qd, _ = random_states(n, 1, rng)
        tau = rng.uniform(-5, 5, n)
        x = np.column_stack([q[0], qd[0]]).ravel()
        A, B = (np.asarray(v) for v in f["lin"](x, tau, p))

        def fx(xv, tv):
            qdd = np.asarray(f["fd"](xv[0::2], xv[1::2], tv, p)).ravel()
            return np.column_stack([xv[1::2], qdd]).ravel()

        eps = 1e-6
        A_fd = np.column_stack([(fx(x + eps * e, tau) - fx(x - eps * e, tau)) / (2 * eps) for e in np.eye(2 * n)])
        B_fd = np.column_stack([(fx(x, tau + eps * e) - fx(x, tau - eps * e)) / (2 * eps) for e in np.eye(n)])
        assert np.allclose(A, A_fd, rtol=1e-6, atol=1e-6 * np.abs(A).max())
        assert np.allclose(B, B_fd, rtol=1e-6, atol=1e-6 * np.abs(B).max())


def test_max_acceleration_point_and_linearize(derived):
    from derive import linearize, max_acceleration_point
    spec, sym, f = derived(name="m", n_links=3)
    p = pack_params(spec, {"g": 9.81, "h": 0.04, "m": [0.505, 0.5, 3.9], "l": [0.167, 0.26, 0.264]})
    t = np.linspace(0, 2, 201)
    q = np.column_stack([0.5 * np.sin(np.pi * t / 2) ** 2, -0.9 + 0.6 * t / 2, 0.2 * np.cos(t)])
    qd = np.gradient(q, t, axis=0)
    qdd = np.gradient(qd, t, axis=0)
    op = max_acceleration_point(f, t, q, qd, qdd, p)
    assert op.index == int(np.argmax(np.linalg.norm(qdd, axis=1)))
    assert np.allclose(op.x0[0::2], q[op.index]) and np.allclose(op.x0[1::2], qd[op.index])
    A, B = linearize(f, op.x0, op.tau0, p)
    assert A.shape == (6, 6) and B.shape == (6, 3)
    # kinematic rows of A: x1' = x2 etc. (eq. 9)
    assert np.array_equal(A[0::2], np.eye(6)[1::2])
    # the operating point is an equilibrium of the accelerations it came from
    qdd0 = np.asarray(f["fd"](q[op.index], qd[op.index], op.tau0, p)).ravel()
    assert np.allclose(qdd0, qdd[op.index], rtol=1e-9)


# --- closed forms derived by hand (not by the code under test) -----------------------------------------
# Each test below derives under its own model name: the derived fixture caches by arguments, and a test
# served from the cache would never be credited with exercising derive() (mutmut picks the tests to
# run per mutated function from the calls it records).
def _zero(expr):
    return sp.simplify(sp.expand_trig(sp.expand(expr))) == 0


def test_symbols_carry_the_assumptions_the_simplifications_rely_on(derived):
    spec, sym, _ = derived(name="assumptions", n_links=2, com_offset=True, inertia=True)
    for v in [*sym.q, *sym.qd, *sym.qdd]:
        assert v.is_real is True
    for name in ("g", "m_1", "m_2", "l_1", "l_2"):
        assert sym.p(name).is_positive is True, name
    for name in ("h", "I_1", "I_2"):                        # may be 0: nonnegative, not positive
        assert sym.p(name).is_nonnegative is True and sym.p(name).is_positive is None, name
    for name in ("c_1", "c_2", "d_1", "d_2"):               # signed offsets: real, no sign assumed
        assert sym.p(name).is_real is True and sym.p(name).is_nonnegative is None, name


def test_one_link_closed_form(derived):
    """x = c sin q + d cos q, z = c cos q - d sin q (COM at c along the link, d forward of it):
    (m (c^2 + d^2) + I) q'' - m g (c sin q + d cos q) = tau; hand-derived ZMP, energy and COM."""
    spec, sym, _ = derived(name="closed1", n_links=1, com_offset=True, inertia=True)
    q, qd, qdd = sym.q[0], sym.qd[0], sym.qdd[0]
    m, c, d, inertia, g, h = (sym.p(k) for k in ("m_1", "c_1", "d_1", "I_1", "g", "h"))
    r2 = c**2 + d**2
    assert _zero(sym.H[0, 0] - (m * r2 + inertia)) and sym.Cp[0, 0] == 0 and sym.bias[0] == 0
    assert _zero(sym.G[0] + m * g * (c * sp.sin(q) + d * sp.cos(q)))
    assert _zero(sym.tau[0] - ((m * r2 + inertia) * qdd - m * g * (c * sp.sin(q) + d * sp.cos(q))))
    assert _zero(sym.joint_torques[0] - sym.tau[0])
    x, z = c * sp.sin(q) + d * sp.cos(q), c * sp.cos(q) - d * sp.sin(q)
    xdd = c * (qdd * sp.cos(q) - qd**2 * sp.sin(q)) - d * (qdd * sp.sin(q) + qd**2 * sp.cos(q))
    zdd = -c * (qdd * sp.sin(q) + qd**2 * sp.cos(q)) + d * (qd**2 * sp.sin(q) - qdd * sp.cos(q))
    assert _zero(sym.x[0] - x) and _zero(sym.z[0] - z)
    assert _zero(sym.xdd[0] - xdd) and _zero(sym.zdd[0] - zdd)
    fz = m * (zdd + g)
    assert _zero(sym.ground_force[0] - m * xdd) and _zero(sym.ground_force[1] - fz)
    zmp = (m * x * (zdd + g) - m * xdd * (z + h) - inertia * qdd) / fz
    assert _zero(sp.numer(sp.together(sym.zmp - zmp)))
    kinetic, potential = sym.energy()
    assert _zero(kinetic - (m * r2 + inertia) * qd**2 / 2) and _zero(potential - m * g * z)
    xc, zc, xcd, zcd = sym.com
    assert _zero(xc - x) and _zero(zc - z)
    assert _zero(xcd - (c * sp.cos(q) - d * sp.sin(q)) * qd) and _zero(zcd + (c * sp.sin(q) + d * sp.cos(q)) * qd)


def test_two_link_closed_form_with_com_offsets_and_inertias(derived):
    """Derived by hand from L = T - V with x_2 = l_1 sin q_1 + c_2 sin q_2 + d_2 cos q_2 (absolute angles),
    delta = q_1 - q_2, k(delta) = m2 l1 (c2 cos delta + d2 sin delta):
    H = [[m1 (c1^2 + d1^2) + I1 + m2 l1^2, k], [k, m2 (c2^2 + d2^2) + I2]];
    C q' = (-k' q2'^2, k' q1'^2) with k' = dk/ddelta = m2 l1 (d2 cos delta - c2 sin delta);
    G = (-g (m1 (c1 sin q1 + d1 cos q1) + m2 l1 sin q1), -g m2 (c2 sin q2 + d2 cos q2))."""
    spec, sym, _ = derived(name="closed2", n_links=2, com_offset=True, inertia=True)
    q1, q2 = sym.q
    d1, d2 = sym.qd
    a1, a2 = sym.qdd
    m1, m2, l1, c1, c2, e1, e2, i1, i2, g, h = (sym.p(k) for k in ("m_1", "m_2", "l_1", "c_1", "c_2", "d_1", "d_2",
                                                                   "I_1", "I_2", "g", "h"))
    delta = q1 - q2
    k = m2 * l1 * (c2 * sp.cos(delta) + e2 * sp.sin(delta))
    k1 = m2 * l1 * (e2 * sp.cos(delta) - c2 * sp.sin(delta))
    H = sp.Matrix([[m1 * (c1**2 + e1**2) + i1 + m2 * l1**2, k], [k, m2 * (c2**2 + e2**2) + i2]])
    Cp = sp.Matrix([[0, -k1], [k1, 0]])
    G = sp.Matrix([-g * (m1 * (c1 * sp.sin(q1) + e1 * sp.cos(q1)) + m2 * l1 * sp.sin(q1)),
                   -g * m2 * (c2 * sp.sin(q2) + e2 * sp.cos(q2))])
    for i in range(2):
        assert _zero(sym.G[i] - G[i]), f"G{i}"
        for j in range(2):
            assert _zero(sym.H[i, j] - H[i, j]), f"H{i}{j}"
            assert _zero(sym.Cp[i, j] - Cp[i, j]), f"C{i}{j}"
    bias = sp.Matrix([-k1 * d2**2, k1 * d1**2])
    assert all(_zero(sym.bias[i] - bias[i]) for i in range(2))
    tau = H * sym.qdd + bias + G
    assert all(_zero(sym.tau[i] - tau[i]) for i in range(2))
    assert _zero(sym.joint_torques[0] - tau[0] - tau[1]) and _zero(sym.joint_torques[1] - tau[1])
    # kinematics and the energy
    x = [c1 * sp.sin(q1) + e1 * sp.cos(q1), l1 * sp.sin(q1) + c2 * sp.sin(q2) + e2 * sp.cos(q2)]
    z = [c1 * sp.cos(q1) - e1 * sp.sin(q1), l1 * sp.cos(q1) + c2 * sp.cos(q2) - e2 * sp.sin(q2)]
    assert all(_zero(sym.x[i] - x[i]) and _zero(sym.z[i] - z[i]) for i in range(2))
    kinetic, potential = sym.energy()
    t_hand = ((m1 * (c1**2 + e1**2) + i1) * d1**2 + m2 * (l1**2 * d1**2 + (c2**2 + e2**2) * d2**2
              + 2 * l1 * d1 * d2 * (c2 * sp.cos(delta) + e2 * sp.sin(delta))) + i2 * d2**2) / 2
    assert _zero(kinetic - t_hand) and _zero(potential - g * (m1 * z[0] + m2 * z[1]))
    xc, zc, xcd, zcd = sym.com
    assert _zero(xc - (m1 * x[0] + m2 * x[1]) / (m1 + m2)) and _zero(zc - (m1 * z[0] + m2 * z[1]) / (m1 + m2))
    vx = [(c1 * sp.cos(q1) - e1 * sp.sin(q1)) * d1, l1 * sp.cos(q1) * d1 + (c2 * sp.cos(q2) - e2 * sp.sin(q2)) * d2]
    vz = [-(c1 * sp.sin(q1) + e1 * sp.cos(q1)) * d1, -l1 * sp.sin(q1) * d1 - (c2 * sp.sin(q2) + e2 * sp.cos(q2)) * d2]
    assert _zero(xcd - (m1 * vx[0] + m2 * vx[1]) / (m1 + m2)) and _zero(zcd - (m1 * vz[0] + m2 * vz[1]) / (m1 + m2))

    # accelerations of r e(q) + s e_perp(q), ground force and the ZMP of eq. 1 with the I alpha term
    def acc(r, s, a, v, ang):
        return (r * (a * sp.cos(ang) - v**2 * sp.sin(ang)) - s * (a * sp.sin(ang) + v**2 * sp.cos(ang)),
                -r * (a * sp.sin(ang) + v**2 * sp.cos(ang)) + s * (v**2 * sp.sin(ang) - a * sp.cos(ang)))
    (x1dd, z1dd), (e_x, e_z), (f_x, f_z) = acc(c1, e1, a1, d1, q1), acc(l1, 0, a1, d1, q1), acc(c2, e2, a2, d2, q2)
    xdd, zdd = [x1dd, e_x + f_x], [z1dd, e_z + f_z]
    assert all(_zero(sym.xdd[i] - xdd[i]) and _zero(sym.zdd[i] - zdd[i]) for i in range(2))
    fx_hand = m1 * xdd[0] + m2 * xdd[1]
    fz_hand = m1 * (zdd[0] + g) + m2 * (zdd[1] + g)
    assert _zero(sym.ground_force[0] - fx_hand) and _zero(sym.ground_force[1] - fz_hand)
    num = (m1 * x[0] * (zdd[0] + g) + m2 * x[1] * (zdd[1] + g) - m1 * xdd[0] * (z[0] + h) - m2 * xdd[1] * (z[1] + h)
           - i1 * a1 - i2 * a2)
    assert _zero(sp.numer(sp.together(sym.zmp - num / fz_hand)))
    assert sym.total_mass == m1 + m2 and sym.masses == [m1, m2] and sym.inertias == [i1, i2]
    assert sym.n == 2 and sym.runtime_params() == [sym.p(n) for n in spec.param_names()]


def test_point_mass_model_has_no_inertia_and_tip_masses(derived):
    spec, sym, _ = derived(name="pointmass2", n_links=2)
    assert sym.inertias == [0, 0]
    l1, l2 = sym.p("l_1"), sym.p("l_2")
    assert _zero(sym.x[1] - (l1 * sp.sin(sym.q[0]) + l2 * sp.sin(sym.q[1])))
    assert _zero(sym.z[0] - l1 * sp.cos(sym.q[0]))


def test_time_derivative_by_the_chain_rule(derived):
    spec, sym, _ = derived(name="chainrule", n_links=2)
    q1, q2 = sym.q
    expr = sp.sin(q1) * q2**2 + sym.qd[0] * sym.qd[1]
    expect = (sp.cos(q1) * sym.qd[0] * q2**2 + 2 * sp.sin(q1) * q2 * sym.qd[1]
              + sym.qdd[0] * sym.qd[1] + sym.qd[0] * sym.qdd[1])
    assert _zero(sym.time_derivative(expr) - expect)
    assert sym.time_derivative(sp.Integer(7)) == 0


def test_fixed_parameters_are_substituted_exactly():
    from derive import ModelSpec, casadi_functions, derive
    spec = ModelSpec(name="m", n_links=1, fixed={"g": 9.81, "h": 0})
    sym = derive(spec)
    f = casadi_functions(sym)
    subs = sym.fixed_subs()
    # an integer stays an exact Integer (h = 0 then drops its terms from the generated code), a float a Float
    assert subs == {sym.p("g"): sp.Float(9.81), sym.p("h"): sp.Integer(0)}
    assert isinstance(subs[sym.p("h")], sp.Integer) and isinstance(subs[sym.p("g")], sp.Float)
    assert spec.param_names() == ["m_1", "l_1"]
    q = 0.3
    _, _, G = (np.asarray(v).ravel() for v in f["terms"]([q], [0.0], [2.0, 0.5]))
    assert G[0] == pytest.approx(-9.81 * 2.0 * 0.5 * np.sin(q), rel=1e-15)


def test_h_entries_are_folded_into_cosines_of_angle_differences(derived):
    """_compact folds sin a sin b + cos a cos b into cos(a - b) (and the 2-D offsets' sin a cos b - cos a sin b
    into sin(a - b)): the appendix's form, and the reason the generated C stays small.  The unfolded
    products must not remain."""
    spec, sym, _ = derived(name="folded", n_links=3, com_offset=True, inertia=True)
    q1, q2, q3 = sym.q
    for (i, j), (a, b) in {(0, 1): (q1, q2), (0, 2): (q1, q3), (1, 2): (q2, q3)}.items():
        entry = sym.H[i, j]
        assert entry.has(sp.cos(a - b)) or entry.has(sp.cos(b - a)), entry
        for e in (entry, sym.Cp[i, j]):
            assert not e.has(sp.sin(a) * sp.sin(b)) and not e.has(sp.cos(a) * sp.cos(b)), e
            assert not e.has(sp.sin(a) * sp.cos(b)) and not e.has(sp.cos(a) * sp.sin(b)), e
            assert not any(e.has(f(a + b)) for f in (sp.sin, sp.cos)), e      # the sums cancelled
            # folded: l_1 l_2 m_3 cos(q1 - q2) + l_1 m_2 (c_2 cos(q1 - q2) + d_2 sin(q1 - q2)), 15 operations
            # (the unfolded sum of products has 41)
            assert sp.count_ops(e) <= 15, e


def test_folding_is_exact_for_any_product_of_sines_and_cosines(rng):
    """_compact rewrites products of sines and cosines by product-to-sum identities: the value must not
    change, also for products of three factors and powers (which H and C never hold, but a change to the
    derivation might produce); checked at random points against the unfolded expression."""
    from derive.lagrange import _compact
    a, b, c, m = sp.symbols("a b c m_1", real=True)
    exprs = [m * sp.sin(a) * sp.sin(b) * sp.cos(c), m * sp.cos(a) ** 2 * sp.sin(b), m * sp.sin(a) ** 3,
             m * (sp.sin(a) * sp.cos(b) - sp.cos(a) * sp.sin(b)) * sp.cos(c) + 2 * sp.cos(a) * sp.cos(b)]
    for e in exprs:
        folded = _compact(e)
        assert not folded.has(sp.sin(a) * sp.sin(b)), folded
        f0, f1 = sp.lambdify((a, b, c, m), e), sp.lambdify((a, b, c, m), folded)
        for x in rng.uniform(-3, 3, (20, 4)):
            assert f1(*x) == pytest.approx(f0(*x), rel=1e-12, abs=1e-12), (e, folded)
    assert _compact(m * sp.sin(a) * sp.cos(b) - m * sp.cos(a) * sp.sin(b)) == m * sp.sin(a - b)


# ---- the Newton-Euler form of derive/newton_euler.py (what the generated C evaluates) -----------------

def _trig_zero(expr, q) -> bool:
    """expr == 0 as a polynomial in sin q_i, cos q_i (angle sums expanded, cos^2 = 1 - sin^2)."""
    e = sp.expand(sp.expand_trig(expr))
    e = sp.expand(e.subs({sp.cos(v) ** 2: 1 - sp.sin(v) ** 2 for v in q}))
    e = sp.expand(e.subs({sp.cos(v) ** 2: 1 - sp.sin(v) ** 2 for v in q}))
    return e == 0


def test_newton_euler_equals_the_paper_appendix_symbolically(derived):
    """derive/newton_euler.py on SymPy symbols (the same code the C is built from, with sin q_i and
    cos q_i given as symbols' functions): its generalised forces are H q'' + C q'^2 + G of the appendix,
    and its inertia matrix is H (eqs. 32-43), identically."""
    from derive import newton_euler as ne
    _, sym, _ = derived(name="fatip3", n_links=3)
    H, C, G = _appendix(sym)
    chain = ne.chain_of(sym.spec, sym.p)
    s, c = [sp.sin(v) for v in sym.q], [sp.cos(v) for v in sym.q]
    tau, u, (fx, fz) = ne.rnea(chain, s, c, list(sym.qd), list(sym.qdd))
    want = H * sym.qdd + C * sym.qd.applyfunc(lambda v: v ** 2) + G
    for i in range(3):
        assert _trig_zero(tau[i] - want[i], sym.q), f"tau_{i + 1}"
        assert _trig_zero(u[i] - sum(want[i:], sp.Integer(0)), sym.q), f"u_{i + 1}"
    Hn = ne.inertia_matrix(chain, s, c)
    for i in range(3):
        for j in range(3):
            assert _trig_zero(Hn[i][j] - H[i, j], sym.q), f"h_{i + 1}{j + 1}"
    # the ground force and the ZMP of eq. 1 against the Lagrangian module's own expressions
    assert _trig_zero(fx - sym.ground_force[0], sym.q) and _trig_zero(fz - sym.ground_force[1], sym.q)
    num = -(u[0] + chain.h * fx)
    assert _trig_zero(num - sym.zmp * sym.ground_force[1], sym.q)


def _ne_vs_lagrange(spec, lag, rng, k=40):
    """Largest error of every output of the Newton-Euler functions against the Lagrangian ones, each
    relative to a scale that does not vanish with the output: its own magnitude or, for the velocity
    and gravity terms, the size of the terms it is a sum of; x_zmp through its moment x_zmp F_z; the
    forward dynamics and the linearisation relative to cond(H) (an exact solve of two equal systems
    can differ by that much)."""
    from derive.ne_casadi import ne_functions
    new = ne_functions(spec)
    n = spec.n_links
    worst = {}

    def put(key, a, b, scale):
        a, b = np.asarray(a, dtype=float).ravel(), np.asarray(b, dtype=float).ravel()
        worst[key] = max(worst.get(key, 0.0), float(np.max(np.abs(a - b))) / scale)

    for _ in range(k):
        p = random_params(spec, rng)
        q, qd, qdd = (v[0] for v in random_states(n, 1, rng))
        tau = rng.uniform(-10, 10, n)
        x = np.column_stack([q, qd]).ravel()
        H, bias, G = (np.asarray(v) for v in lag["terms"](q, qd, p))
        kin = np.abs(H).max() * (1 + np.abs(qd).max() ** 2 + np.abs(qdd).max())   # N m, the size of each term
        cond = np.linalg.cond(H)
        for key, args in (("id", (q, qd, qdd, p)), ("terms", (q, qd, p)), ("com", (q, qd, p))):
            for i, (a, b) in enumerate(zip(new[key](*args), lag[key](*args))):
                b = np.asarray(b)
                put(f"{key}[{i}]", a, b, max(np.abs(b).max(), kin if key != "com" else 0.0, 1e-300))
        (xz_n, f_n), (xz_l, f_l) = new["zmp"](q, qd, qdd, p), lag["zmp"](q, qd, qdd, p)
        f_l = np.asarray(f_l).ravel()
        put("zmp.f", f_n, f_l, np.abs(f_l).max())
        put("zmp.moment", float(xz_n) * float(f_n[1]), float(xz_l) * f_l[1], kin)
        qdd_l = np.asarray(lag["fd"](q, qd, tau, p)).ravel()
        put("fd", new["fd"](q, qd, tau, p), qdd_l, cond * np.abs(qdd_l).max())
        for i, (a, b) in enumerate(zip(new["lin"](x, tau, p), lag["lin"](x, tau, p))):
            put(f"lin[{i}]", a, b, cond * np.abs(np.asarray(b)).max())
    return worst


@pytest.mark.parametrize("kw", [dict(name="fatip3", n_links=3),
                                dict(name="hoap3seg", n_links=3, com_offset=True, inertia=True),
                                dict(name="chain4", n_links=4, com_offset=True, inertia=True),
                                dict(name="r1", n_links=1, com_offset=True, inertia=True),
                                dict(name="r2", n_links=2, com_offset=True, inertia=True),
                                dict(name="r2o", n_links=2, com_offset=True),
                                dict(name="r5", n_links=5, com_offset=True, inertia=True),
                                dict(name="r6p", n_links=6),
                                dict(name="r8", n_links=8, com_offset=True, inertia=True)],
                         ids=["fatip3", "hoap3seg", "chain4", "n1", "n2", "n2_offsets", "n5_full", "n6", "n8_full"])
def test_newton_euler_functions_equal_the_lagrangian_ones(kw, rng, derived):
    """The CasADi functions of the Newton-Euler form (the form of the generated C) equal those of the
    SymPy Lagrangian (derive/lagrange.py, the reference) to 1e-12 at random states and random signed
    offsets, inertias and masses: every shipped model's structure and random chains up to N = 8."""
    spec, _, lag = derived(**kw)
    worst = _ne_vs_lagrange(spec, lag, rng, k=40 if spec.n_links <= 5 else 15)
    assert max(worst.values()) <= 1e-12, worst
