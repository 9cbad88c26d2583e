"""CasADi Functions of a derived model: the inputs and outputs of the generated C.

Every function takes the runtime parameter vector ``p`` (layout: :meth:`ModelSpec.param_names`)
as its last input, so masses and lengths change without regeneration.

=================  ==========================  ===========================================
function           inputs                      outputs
=================  ==========================  ===========================================
``<name>_id``      q, qd, qdd, p               tau (generalised forces), u (joint torques)
``<name>_fd``      q, qd, tau, p               qdd = H^-1 (tau - C q' - G)
``<name>_zmp``     q, qd, qdd, p               x_zmp [m], f = (F_x, F_z) [N]
``<name>_com``     q, qd, p                    com = (x, z) [m], com_vel [m/s]
``<name>_terms``   q, qd, p                    H (N x N), bias = C q' (N), G (N)
``<name>_lin``     x, tau, p                   A (2N x 2N), B (2N x N) of eqs. 11-12
=================  ==========================  ===========================================

q, qd, qdd: absolute link angles [rad], [rad/s], [rad/s^2], each of length N.  ``x`` is the
paper's interleaved state (q1, q1', q2, q2', ..., qN, qN').  ``x_zmp`` is meaningful only where
F_z > 0 (callers must check; the C API returns an error code).

These are the functions of the SymPy Lagrangian (the reference; ``cached_functions(spec, "lagrange")``).
The Newton-Euler form the generated C and :attr:`derive.Model.functions` use has the same inputs and
outputs (:func:`derive.ne_casadi.ne_functions`, forward dynamics by an unrolled LDL^T solve).

Forward dynamics of the Lagrangian form: ``ca.solve(H, b)`` on SX matrices is not a numeric linear solve at run time.
CasADi expands it symbolically into one closed-form expression, evaluated without pivoting: for
N <= 3 Cramer's rule (cofactor expansion of det H, adjugate entries divided by it); for N >= 4 a
modified Gram-Schmidt QR factorisation of H followed by back substitution.  H is symmetric positive
definite for valid parameters (m_i, l_i > 0), so no pivoting is needed, but a singular H (e.g. a
zero mass) gives a division by zero: the C API refuses such parameters (``<NAME>_ERR_ARG``) and
checks every output (``<NAME>_ERR_NONFINITE``).
"""
from __future__ import annotations

import casadi as ca
import sympy as sp

from .lagrange import SymbolicModel
from .translate import to_casadi

__all__ = ["casadi_functions", "FUNCTION_IO", "FORMS", "interleave", "cached_derive", "cached_functions"]

#: (inputs, outputs) of each generated function, by suffix.
FUNCTION_IO = {
    "id": (["q", "qd", "qdd", "p"], ["tau", "u"]),
    "fd": (["q", "qd", "tau", "p"], ["qdd"]),
    "zmp": (["q", "qd", "qdd", "p"], ["x_zmp", "f"]),
    "com": (["q", "qd", "p"], ["com", "com_vel"]),
    "terms": (["q", "qd", "p"], ["H", "bias", "G"]),
    "lin": (["x", "tau", "p"], ["A", "B"]),
}


def interleave(q, qd):
    """The paper's state x = (q1, q1', ..., qN, qN') from q and q' (CasADi or numpy column)."""
    n = q.shape[0]
    return ca.vertcat(*[v for i in range(n) for v in (q[i], qd[i])])


def casadi_functions(sym: SymbolicModel, prefix: str | None = None) -> dict[str, ca.Function]:
    """Build the CasADi Functions of :data:`FUNCTION_IO` for ``sym``, keyed by suffix and named
    ``prefix + suffix`` (default prefix: the model name and "_")."""
    n = sym.n
    prefix = f"{sym.spec.name}_" if prefix is None else prefix
    q, qd, qdd, tau = (ca.SX.sym(s, n) for s in ("q", "qd", "qdd", "tau"))
    p = ca.SX.sym("p", sym.spec.n_params)
    table = {sym.q[i]: q[i] for i in range(n)}
    table.update({sym.qd[i]: qd[i] for i in range(n)})
    table.update({sym.qdd[i]: qdd[i] for i in range(n)})
    table.update({s: p[k] for k, s in enumerate(sym.runtime_params())})
    fixed = sym.fixed_subs()

    def cas(expr):
        return to_casadi(expr.subs(fixed) if fixed else expr, table)

    H = cas(sym.H)
    bias = cas(sym.bias)
    G = cas(sym.G)
    tau_expr = ca.mtimes(H, qdd) + bias + G
    u_expr = ca.vertcat(*[ca.sum1(tau_expr[i:]) for i in range(n)])
    qdd_fd = ca.solve(H, tau - bias - G)
    fx, fz = (cas(sp.Matrix([e])) for e in sym.ground_force)
    xz = cas(sp.Matrix([sym.zmp]))
    xc, zc, xcd, zcd = (cas(sp.Matrix([e])) for e in sym.com)

    x = ca.SX.sym("x", 2 * n)
    f_expr = interleave(qd, qdd_fd)
    f_of_x = ca.substitute([f_expr], [ca.vertcat(q, qd)], [ca.vertcat(x[0::2], x[1::2])])[0]
    A = ca.jacobian(f_of_x, x)
    B = ca.jacobian(f_of_x, tau)

    outs = {
        "id": [tau_expr, u_expr],
        "fd": [qdd_fd],
        "zmp": [xz, ca.vertcat(fx, fz)],
        "com": [ca.vertcat(xc, zc), ca.vertcat(xcd, zcd)],
        "terms": [H, bias, G],
        "lin": [A, B],
    }
    inputs = {"q": q, "qd": qd, "qdd": qdd, "tau": tau, "p": p, "x": x}
    fns = {}
    for key, (ins, outnames) in FUNCTION_IO.items():
        # densify: the C API promises plain dense arrays, not CasADi's compressed-column storage
        fns[key] = ca.Function(f"{prefix}{key}", [inputs[i] for i in ins], [ca.densify(o) for o in outs[key]],
                               ins, outnames,
                               {"cse": True})
    return fns


_CACHE: dict = {}


def _key(spec) -> str:
    import json
    return json.dumps(spec.as_dict(), sort_keys=True)


def cached_derive(spec) -> SymbolicModel:
    """:func:`derive.derive` of ``spec``, computed once per process (the SymPy derivation is the slow part)."""
    from .lagrange import derive
    k = ("sym", _key(spec))
    if k not in _CACHE:
        _CACHE[k] = derive(spec)
    return _CACHE[k]


#: The forms :func:`cached_functions` builds: "newton_euler" (derive/newton_euler.py, what the generated
#: C evaluates; no SymPy, milliseconds to build) and "lagrange" (the SymPy derivation, the reference).
FORMS = ("newton_euler", "lagrange")


def cached_functions(spec, form: str = "newton_euler") -> dict[str, ca.Function]:
    """The functions of :data:`FUNCTION_IO` of ``spec`` (default names) in ``form`` (:data:`FORMS`),
    built once per process.  The two forms agree to 1e-12 (tests/test_derive_symbolic.py)."""
    if form not in FORMS:
        raise ValueError(f"form = {form!r}: one of {', '.join(FORMS)}")
    k = ("fns", form, _key(spec))
    if k not in _CACHE:
        if form == "lagrange":
            _CACHE[k] = casadi_functions(cached_derive(spec))
        else:
            from .ne_casadi import ne_functions
            _CACHE[k] = ne_functions(spec)
    return _CACHE[k]
