"""Recursive (Newton-Euler) equations of motion of a planar chain, built straight from a ModelSpec.

The same chain as :mod:`derive.lagrange` (``docs/conventions.md``): link i from joint i to joint i+1 at
the absolute angle q_i from the vertical, COM_i = joint_i + c_i e_i + d_i n_i with e_i = (sin q_i,
cos q_i) along the link and n_i = de_i/dq_i = (cos q_i, -sin q_i) across it (c_i = l_i, d_i = 0
without COM offsets), inertia I_i about the COM.  No Lagrangian is formed and nothing is simplified
symbolically, so building the expressions costs O(N) (O(N^3) for the forward dynamics' factorisation)
arithmetic nodes: milliseconds at N = 8, where the SymPy derivation takes seconds.

* Forward pass: the acceleration of each joint and COM from q, q', q'' (a_{i+1} = a_i + l_i e_i'').
* Backward pass: F_i = sum_{j >= i} m_j (a_j + g z^), the force link i-1 exerts on link i; the
  generalised force conjugate to q_i is the moment balance of link i about its base joint,
  tau_i = (c_i e_i + d_i n_i) x f_i + I_i q_i'' + l_i e_i x F_{i+1}, with a x F = a_z F_x - a_x F_z
  (the moment about +y, the sense of positive q).  The joint torques are u_i = sum_{j >= i} tau_j
  (the moment about joint i of everything above it), the ground reaction is F_1, and the ZMP of
  eq. 1 (with its I alpha term) is x_zmp = -(u_1 + h F_x) / F_z (conventions.md).
* The inertia matrix, for the forward dynamics and ``terms``: H = sum_k m_k J_k^T J_k + diag(I), the
  same definition the Lagrangian form reads off as the kinetic energy's Hessian, evaluated entry by
  entry from the link directions (H_ij = l_i n_i . w_j for i < j, w_j = m_j (c_j n_j - d_j e_j) +
  (sum_{k > j} m_k) l_j n_j), and solved by an unrolled LDL^T factorisation (H is symmetric positive
  definite for valid parameters; no pivoting).

The functions are written on scalars with ``+ - * /`` only, given sin q_i and cos q_i, so the same
code runs on CasADi SX (the generated C) and on SymPy symbols (the tests prove it equal to the
appendix's Lagrangian equations symbolically).  ``derive.lagrange`` stays the reference.
"""
from __future__ import annotations

__all__ = ["Chain", "chain_of", "rnea", "inertia_matrix", "ldl_solve", "com", "zmp_of"]


def _is_zero(v) -> bool:
    return isinstance(v, (int, float)) and v == 0


def _mul(a, b):
    """a * b, leaving an exact 0 for a literal zero factor (keeps the expression graphs free of 0 * x)."""
    if _is_zero(a) or _is_zero(b):
        return 0
    return a * b


def _add(*terms):
    out = 0
    for t in terms:
        if _is_zero(t):
            continue
        out = t if _is_zero(out) else out + t
    return out


def _sub(a, b):
    if _is_zero(b):
        return a
    if _is_zero(a):
        return -b
    return a - b


class Chain:
    """The numbers of one chain as scalars of some backend: g, h and per link (m, l, c, d, I)."""

    def __init__(self, g, h, links):
        self.g, self.h, self.links = g, h, list(links)

    @property
    def n(self) -> int:
        return len(self.links)


def chain_of(spec, value) -> Chain:
    """The :class:`Chain` of ``spec`` with each parameter ``value(name)`` (a runtime symbol, or the
    ``fixed`` constant: call it for every name of :meth:`ModelSpec._all_param_names`)."""
    n = spec.n_links
    links = []
    for i in range(1, n + 1):
        m, length = value(f"m_{i}"), value(f"l_{i}")
        c = value(f"c_{i}") if spec.com_offset else length
        d = value(f"d_{i}") if spec.com_offset else 0
        inertia = value(f"I_{i}") if spec.inertia else 0
        links.append((m, length, c, d, inertia))
    return Chain(value("g"), value("h"), links)


def _second_derivatives(s, c, qd, qdd):
    """e'' and n'' of every link: e = (s, c), n = (c, -s), e' = n q', n' = -e q'."""
    out = []
    for si, ci, w, al in zip(s, c, qd, qdd):
        w2 = _mul(w, w)
        ex, ez, nx, nz = si, ci, ci, -si
        edd = (_sub(_mul(nx, al), _mul(ex, w2)), _sub(_mul(nz, al), _mul(ez, w2)))
        ndd = (_sub(_mul(-ex, al), _mul(nx, w2)), _sub(_mul(-ez, al), _mul(nz, w2)))
        out.append((edd, ndd))
    return out


def link_forces(chain: Chain, s, c, qd, qdd, gravity: bool = True):
    """m_i (a_i + g z^) of every link's COM (forward pass)."""
    ax, az = 0, 0
    forces = []
    for (m, length, cc, dd, _), (edd, ndd) in zip(chain.links, _second_derivatives(s, c, qd, qdd)):
        gx = _add(ax, _mul(cc, edd[0]), _mul(dd, ndd[0]))
        gz = _add(az, _mul(cc, edd[1]), _mul(dd, ndd[1]), chain.g if gravity else 0)
        forces.append((_mul(m, gx), _mul(m, gz)))
        ax, az = _add(ax, _mul(length, edd[0])), _add(az, _mul(length, edd[1]))
    return forces


def rnea(chain: Chain, s, c, qd, qdd, gravity: bool = True):
    """Inverse dynamics: (tau, u, (F_x, F_z)), the generalised forces conjugate to the absolute angles,
    the joint torques u_i = sum_{j >= i} tau_j and the ground reaction force F_1 (backward pass)."""
    n = chain.n
    forces = link_forces(chain, s, c, qd, qdd, gravity)
    fx, fz = 0, 0
    tau = [0] * n
    for i in reversed(range(n)):
        m, length, cc, dd, inertia = chain.links[i]
        ex, ez, nx, nz = s[i], c[i], c[i], -s[i]
        rx, rz = _add(_mul(cc, ex), _mul(dd, nx)), _add(_mul(cc, ez), _mul(dd, nz))
        f_x, f_z = forces[i]
        if cc is length and _is_zero(dd):     # COM at the tip: tau_i = l_i e_i x F_i (one cross product)
            fx, fz = _add(fx, f_x), _add(fz, f_z)
            tau[i] = _add(_mul(length, _sub(_mul(ez, fx), _mul(ex, fz))), _mul(inertia, qdd[i]))
            continue
        tau[i] = _add(_sub(_mul(rz, f_x), _mul(rx, f_z)), _mul(inertia, qdd[i]),
                      _mul(length, _sub(_mul(ez, fx), _mul(ex, fz))))
        fx, fz = _add(fx, f_x), _add(fz, f_z)
    u = [0] * n
    acc = 0
    for i in reversed(range(n)):
        acc = _add(acc, tau[i])
        u[i] = acc
    return tau, u, (fx, fz)


def zmp_of(chain: Chain, u1, force):
    """x_zmp = -(u_1 + h F_x) / F_z: eq. 1 from the sole, h below the ankle (conventions.md)."""
    fx, fz = force
    return -_add(u1, _mul(chain.h, fx)) / fz


def com(chain: Chain, s, c, qd):
    """Whole-body COM (x, z) and its velocity (x', z')."""
    px = pz = vx = vz = 0
    mx = mz = mvx = mvz = 0
    total = 0
    for (m, length, cc, dd, _), si, ci, w in zip(chain.links, s, c, qd):
        ex, ez, nx, nz = si, ci, ci, -si
        rx, rz = _add(px, _mul(cc, ex), _mul(dd, nx)), _add(pz, _mul(cc, ez), _mul(dd, nz))
        # d/dt (c e + d n) = (c n - d e) q'
        wx, wz = _mul(_sub(_mul(cc, nx), _mul(dd, ex)), w), _mul(_sub(_mul(cc, nz), _mul(dd, ez)), w)
        mx, mz = _add(mx, _mul(m, rx)), _add(mz, _mul(m, rz))
        mvx, mvz = _add(mvx, _mul(m, _add(vx, wx))), _add(mvz, _mul(m, _add(vz, wz)))
        total = _add(total, m)
        px, pz = _add(px, _mul(length, ex)), _add(pz, _mul(length, ez))
        vx, vz = _add(vx, _mul(_mul(length, nx), w)), _add(vz, _mul(_mul(length, nz), w))
    return (mx / total, mz / total), (mvx / total, mvz / total)


def inertia_matrix(chain: Chain, s, c):
    """H = sum_k m_k J_k^T J_k + diag(I) as a list of rows (symmetric)."""
    n = chain.n
    heavier = [0] * (n + 1)                     # sum_{k > j} m_k
    for j in reversed(range(n)):
        heavier[j] = _add(heavier[j + 1], chain.links[j][0])
    H = [[0] * n for _ in range(n)]
    for j in range(n):
        m, length, cc, dd, inertia = chain.links[j]
        ex, ez, nx, nz = s[j], c[j], c[j], -s[j]
        above = heavier[j + 1]
        # diagonal: m_j (c_j^2 + d_j^2) + M_{>j} l_j^2 + I_j
        H[j][j] = _add(_mul(m, _add(_mul(cc, cc), _mul(dd, dd))), _mul(above, _mul(length, length)), inertia)
        if j == 0:
            continue
        wx = _add(_mul(m, _sub(_mul(cc, nx), _mul(dd, ex))), _mul(_mul(above, length), nx))
        wz = _add(_mul(m, _sub(_mul(cc, nz), _mul(dd, ez))), _mul(_mul(above, length), nz))
        for i in range(j):
            li = chain.links[i][1]
            nix, niz = c[i], -s[i]
            H[i][j] = H[j][i] = _mul(li, _add(_mul(nix, wx), _mul(niz, wz)))
    return H


def ldl_factor(H):
    """H = L D L^T of a symmetric positive definite matrix (list of rows): (L strictly lower, 1/D)."""
    n = len(H)
    L = [[0] * n for _ in range(n)]
    inv_d = [0] * n
    d = [0] * n
    for j in range(n):
        dj = H[j][j]
        for k in range(j):
            dj = _sub(dj, _mul(_mul(L[j][k], L[j][k]), d[k]))
        d[j] = dj
        inv_d[j] = 1 / dj
        for i in range(j + 1, n):
            v = H[i][j]
            for k in range(j):
                v = _sub(v, _mul(_mul(L[i][k], L[j][k]), d[k]))
            L[i][j] = _mul(v, inv_d[j])
    return L, inv_d


def ldl_solve(factor, b):
    """x = H^-1 b from :func:`ldl_factor`'s (L, 1/D)."""
    L, inv_d = factor
    n = len(b)
    y = list(b)
    for i in range(n):
        for k in range(i):
            y[i] = _sub(y[i], _mul(L[i][k], y[k]))
    x = [_mul(y[i], inv_d[i]) for i in range(n)]
    for i in reversed(range(n)):
        for k in range(i + 1, n):
            x[i] = _sub(x[i], _mul(L[k][i], x[k]))
    return x
