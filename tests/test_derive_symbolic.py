"""The Lagrangian model against the paper's appendix and against closed-form identities."""
import numpy as np
import pytest
import sympy as sp

from derive import pack_params
from conftest import derived, random_params, random_states, rel_err


def test_matches_paper_appendix_entry_by_entry():
    spec, sym, _ = derived(name="fatip3", n_links=3)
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
    for i in range(3):
        assert sp.simplify(sym.G[i] - G[i]) == 0, f"g_{i + 1}"
        for j in range(3):
            assert sp.simplify(sym.H[i, j] - H[i, j]) == 0, f"h_{i + 1}{j + 1}"
            assert sp.simplify(sym.Cp[i, j] - C[i, j]) == 0, f"c_{i + 1}{j + 1}"
    # eq. 31: the velocity terms are C times the squared velocities, nothing else
    squares = sym.qd.applyfunc(lambda v: v**2)
    assert (sym.bias - sym.Cp * squares).applyfunc(sp.simplify) == sp.zeros(3, 1)


@pytest.mark.parametrize("kw", [dict(n_links=3), dict(n_links=2, com_offset=True, inertia=True),
                                dict(n_links=4, com_offset=True, inertia=True)])
def test_static_zmp_is_com_and_u1_is_minus_g_m_xcom(kw, rng):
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
def test_zmp_equals_minus_ankle_moment_over_vertical_force(kw, rng):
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

    Link k's COM: r_k = sum_{j<k} l_j e(q_j) + c_k e(q_k), e(a) = (sin a, cos a).  The torque at
    joint i balances the rate of angular momentum of links i..N about joint i and their weight.
    """
    n = spec.n_links
    names = spec.param_names()
    val = dict(zip(names, p))
    g, m = val["g"], np.array([val[f"m_{i + 1}"] for i in range(n)])
    ln = np.array([val[f"l_{i + 1}"] for i in range(n)])
    c = np.array([val[f"c_{i + 1}"] for i in range(n)]) if spec.com_offset else ln
    inertia = np.array([val[f"I_{i + 1}"] for i in range(n)]) if spec.inertia else np.zeros(n)
    e = np.stack([np.sin(q), np.cos(q)], axis=1)
    e_perp = np.stack([np.cos(q), -np.sin(q)], axis=1)
    e_acc = qdd[:, None] * e_perp - (qd ** 2)[:, None] * e      # d^2/dt^2 of e(q_j)
    joints = np.vstack([np.zeros(2), np.cumsum(ln[:, None] * e, axis=0)])[:n]
    com = joints + c[:, None] * e
    joint_acc = np.vstack([np.zeros(2), np.cumsum(ln[:, None] * e_acc, axis=0)])[:n]
    com_acc = joint_acc + c[:, None] * e_acc
    force = m[:, None] * (com_acc - np.array([0.0, -g]))        # net force needed on each link
    u = np.zeros(n)
    for i in range(n):
        r = com[i:] - joints[i]
        u[i] = np.sum(r[:, 1] * force[i:, 0] - r[:, 0] * force[i:, 1]) + np.sum(inertia[i:] * qdd[i:])
    return u


@pytest.mark.parametrize("kw", [dict(n_links=3), dict(n_links=3, com_offset=True, inertia=True),
                                dict(n_links=5, com_offset=True, inertia=True), dict(n_links=1)])
def test_inverse_dynamics_matches_independent_newton_euler(kw, rng):
    spec, sym, f = derived(name="m", **kw)
    n = spec.n_links
    q, qd, qdd = random_states(n, 1000, rng)
    worst = 0.0
    for k in range(1000):
        p = random_params(spec, rng)
        tau, u = (np.asarray(v).ravel() for v in f["id"](q[k], qd[k], qdd[k], p))
        ref = newton_euler(spec, p, q[k], qd[k], qdd[k])
        worst = max(worst, rel_err(u, ref))
        # tau = A^-T u: (u1 - u2, u2 - u3, ..., uN)
        assert np.allclose(tau, ref - np.append(ref[1:], 0.0), rtol=0, atol=1e-10 * np.abs(ref).max())
    assert worst <= 1e-10


def test_energy_is_conserved_without_torques(rng):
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


def test_forward_dynamics_inverts_inverse_dynamics(rng):
    spec, sym, f = derived(name="m", n_links=4, com_offset=True, inertia=True)
    q, qd, qdd = random_states(4, 200, rng)
    for k in range(200):
        p = random_params(spec, rng)
        tau = f["id"](q[k], qd[k], qdd[k], p)[0]
        assert rel_err(np.asarray(f["fd"](q[k], qd[k], tau, p)).ravel(), qdd[k]) < 1e-9


def test_h_is_symmetric_positive_definite(rng):
    spec, sym, f = derived(name="m", n_links=5, com_offset=True, inertia=True)
    for _ in range(100):
        p = random_params(spec, rng)
        H = np.asarray(f["terms"](rng.uniform(-3, 3, 5), np.zeros(5), p)[0])
        assert np.allclose(H, H.T, atol=0)
        assert np.linalg.eigvalsh(H).min() > 0


def test_linearisation_matches_finite_differences(rng):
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


def test_max_acceleration_point_and_linearize():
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
