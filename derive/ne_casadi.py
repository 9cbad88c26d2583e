"""CasADi SX functions of the Newton-Euler form (:mod:`derive.newton_euler`), straight from a ModelSpec.

:func:`ne_functions` gives the functions of :data:`derive.casadi_model.FUNCTION_IO` (same names, inputs
and outputs as :func:`derive.casadi_model.casadi_functions` of the Lagrangian form, to which a test
holds them at 1e-12); :func:`c_kernels` the ones the generated C evaluates (docs/codegen.md, "Which
form"): no SymPy is involved, so building them takes milliseconds at N = 8.
"""
from __future__ import annotations

import casadi as ca

from . import newton_euler as ne
from .spec import ModelSpec

__all__ = ["ne_functions", "c_kernels", "Kernel", "FD_FORMS", "ID_ZMP_FORMS"]

#: How the C computes the forward dynamics: "unrolled": one SX expression (H, the bias and an
#: unrolled LDL^T solve), "ldl": the C evaluates H and the bias and solves with a loop.
FD_FORMS = ("unrolled", "ldl")

#: How the combined kernel ``id_zmp`` (inverse dynamics and ZMP in one pass) gets the ZMP: "shared": the
#: ``zmp`` kernel's own expressions in the graph of ``id`` (sin/cos and the forward pass shared by common
#: subexpression elimination, so every output is the same operations as the separate kernels': equal to
#: the bit); "u1": from the backward pass's u_1 and F_1 (fewer operations, x_zmp and f rounded differently).
ID_ZMP_FORMS = ("shared", "u1")


class _Symbols:
    """Inputs and the chain of one spec: q, qd, qdd, tau, p (SX) and sin/cos of q."""

    def __init__(self, spec: ModelSpec):
        n = self.n = spec.n_links
        self.spec = spec
        self.q, self.qd, self.qdd, self.tau = (ca.SX.sym(s, n) for s in ("q", "qd", "qdd", "tau"))
        self.p = ca.SX.sym("p", spec.n_params)
        index = {name: k for k, name in enumerate(spec.param_names())}
        self.chain = ne.chain_of(spec, lambda name: self.p[index[name]] if name in index
                                 else float(spec.fixed[name]))
        self.Q = [self.q[i] for i in range(n)]
        self.QD = [self.qd[i] for i in range(n)]
        self.QDD = [self.qdd[i] for i in range(n)]
        self.s = [ca.sin(v) for v in self.Q]
        self.c = [ca.cos(v) for v in self.Q]
        self.zero = [0] * n

    def rnea(self, qd, qdd, gravity=True):
        return ne.rnea(self.chain, self.s, self.c, qd, qdd, gravity)

    def zmp(self):
        """x_zmp and (F_x, F_z): the moment about the ankle summed link by link (cheaper than the
        backward pass of all N joint torques, equal to u_1 of it)."""
        forces = ne.link_forces(self.chain, self.s, self.c, self.QD, self.QDD)
        moment, px, pz = 0, 0, 0
        fx = fz = 0
        for (m, length, cc, dd, inertia), si, ci, (f_x, f_z), al in zip(self.chain.links, self.s, self.c,
                                                                         forces, self.QDD):
            rx = ne._add(px, ne._mul(cc, si), ne._mul(dd, ci))
            rz = ne._add(pz, ne._mul(cc, ci), ne._mul(dd, -si))
            moment = ne._add(moment, ne._sub(ne._mul(rz, f_x), ne._mul(rx, f_z)), ne._mul(inertia, al))
            fx, fz = ne._add(fx, f_x), ne._add(fz, f_z)
            px, pz = ne._add(px, ne._mul(length, si)), ne._add(pz, ne._mul(length, ci))
        return ne.zmp_of(self.chain, moment, (fx, fz)), (fx, fz)

    def inertia(self):
        return ne.inertia_matrix(self.chain, self.s, self.c)


def _mat(rows) -> ca.SX:
    return ca.densify(ca.vertcat(*[ca.horzcat(*[ca.SX(v) for v in r]) for r in rows]))


def _vec(vals) -> ca.SX:
    return ca.densify(ca.vertcat(*[ca.SX(v) for v in vals]))


def _fd(sym: _Symbols, tau) -> list:
    b = sym.rnea(sym.QD, sym.zero)[0]
    factor = ne.ldl_factor(sym.inertia())
    return ne.ldl_solve(factor, [tau[i] - b[i] for i in range(sym.n)])


def ne_functions(spec: ModelSpec, prefix: str | None = None) -> dict[str, ca.Function]:
    """The functions of :data:`~derive.casadi_model.FUNCTION_IO` (id, fd, zmp, com, terms, lin) in the
    Newton-Euler form, named ``prefix + key`` (default: the model name and "_")."""
    from .casadi_model import FUNCTION_IO, interleave
    prefix = f"{spec.name}_" if prefix is None else prefix
    sym = _Symbols(spec)
    n = sym.n
    tau, u, _ = sym.rnea(sym.QD, sym.QDD)
    x_zmp, force = sym.zmp()
    (xc, zc), (vx, vz) = ne.com(sym.chain, sym.s, sym.c, sym.QD)
    qdd_fd = _vec(_fd(sym, [sym.tau[i] for i in range(n)]))
    x = ca.SX.sym("x", 2 * n)
    f_of_x = ca.substitute([interleave(sym.qd, qdd_fd)], [ca.vertcat(sym.q, sym.qd)],
                           [ca.vertcat(x[0::2], x[1::2])])[0]
    outs = {
        "id": [_vec(tau), _vec(u)],
        "fd": [qdd_fd],
        "zmp": [_vec([x_zmp]), _vec(force)],
        "com": [_vec([xc, zc]), _vec([vx, vz])],
        "terms": [_mat(sym.inertia()), _vec(sym.rnea(sym.QD, sym.zero, gravity=False)[0]),
                  _vec(sym.rnea(sym.zero, sym.zero)[0])],
        "lin": [ca.densify(ca.jacobian(f_of_x, x)), ca.densify(ca.jacobian(f_of_x, sym.tau))],
    }
    inputs = {"q": sym.q, "qd": sym.qd, "qdd": sym.qdd, "tau": sym.tau, "p": sym.p, "x": x}
    return {key: ca.Function(f"{prefix}{key}", [inputs[i] for i in ins], outs[key], ins, outnames, {"cse": True})
            for key, (ins, outnames) in FUNCTION_IO.items()}


class Kernel:
    """One SX function the generated C evaluates: its inputs and outputs by name, the matrix outputs
    stored row-major."""

    def __init__(self, fn: ca.Function, ins, outs, row_major=()):
        self.fn, self.ins, self.outs, self.row_major = fn, list(ins), list(outs), tuple(row_major)


def c_kernels(spec: ModelSpec, fd_form: str = "unrolled", id_zmp_form: str = "shared") -> dict[str, Kernel]:
    """The kernels of the generated C, keyed by name: ``id``, ``zmp``, ``com``, ``terms`` (as the public
    functions), ``fd`` (``fd_form`` "unrolled": the whole forward dynamics; "ldl": H and the bias
    H q'' = tau - bias, the C solves), ``hb`` (H and that bias, for ``lin``) and ``dtau_dx`` (dID/dx at
    given q'', N x 2N in the order of x: column 2j is d/dq_j, 2j+1 d/dq_j'), ``id_zmp`` (both outputs of
    ``id`` and of ``zmp`` from one graph: sin/cos and the kinematics once; ``id_zmp_form``:
    :data:`ID_ZMP_FORMS`)."""
    if fd_form not in FD_FORMS:
        raise ValueError(f"fd_form = {fd_form!r}: one of {', '.join(FD_FORMS)}")
    if id_zmp_form not in ID_ZMP_FORMS:
        raise ValueError(f"id_zmp_form = {id_zmp_form!r}: one of {', '.join(ID_ZMP_FORMS)}")
    sym = _Symbols(spec)
    n = sym.n
    q, qd, qdd, tau, p = sym.q, sym.qd, sym.qdd, sym.tau, sym.p
    opts = {"cse": True}
    t, u, ground = sym.rnea(sym.QD, sym.QDD)
    x_zmp, force = sym.zmp()
    if id_zmp_form == "shared":
        both_zmp, both_force = x_zmp, force
    else:
        both_zmp, both_force = ne.zmp_of(sym.chain, u[0], ground), ground
    (xc, zc), (vx, vz) = ne.com(sym.chain, sym.s, sym.c, sym.QD)
    H = _mat(sym.inertia())
    b = _vec(sym.rnea(sym.QD, sym.zero)[0])
    out = {
        "id": Kernel(ca.Function("id", [q, qd, qdd, p], [_vec(t), _vec(u)], opts), ["q", "qd", "qdd", "p"],
                     ["tau", "u"]),
        "zmp": Kernel(ca.Function("zmp", [q, qd, qdd, p], [_vec([x_zmp]), _vec(force)], opts),
                      ["q", "qd", "qdd", "p"], ["x_zmp", "f"]),
        "id_zmp": Kernel(ca.Function("id_zmp", [q, qd, qdd, p],
                                     [_vec(t), _vec(u), _vec([both_zmp]), _vec(both_force)], opts),
                         ["q", "qd", "qdd", "p"], ["tau", "u", "x_zmp", "f"]),
        "com": Kernel(ca.Function("com", [q, qd, p], [_vec([xc, zc]), _vec([vx, vz])], opts), ["q", "qd", "p"],
                      ["com", "com_vel"]),
        "terms": Kernel(ca.Function("terms", [q, qd, p],
                                    [H, _vec(sym.rnea(sym.QD, sym.zero, gravity=False)[0]),
                                     _vec(sym.rnea(sym.zero, sym.zero)[0])], opts),
                        ["q", "qd", "p"], ["H", "bias", "G"], ["H"]),
        "hb": Kernel(ca.Function("hb", [q, qd, p], [H, b], opts), ["q", "qd", "p"], ["H", "b"], ["H"]),
    }
    if fd_form == "unrolled":
        out["fd"] = Kernel(ca.Function("fd", [q, qd, tau, p], [_vec(_fd(sym, [tau[i] for i in range(n)]))], opts),
                           ["q", "qd", "tau", "p"], ["qdd"])
    xs = ca.vertcat(*[v for i in range(n) for v in (q[i], qd[i])])
    jac = ca.densify(ca.jacobian(_vec(t), xs))
    out["dtau_dx"] = Kernel(ca.Function("dtau_dx", [q, qd, qdd, p], [jac], opts), ["q", "qd", "qdd", "p"], ["J"], ["J"])
    return out
