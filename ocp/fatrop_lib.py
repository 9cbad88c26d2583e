"""The stage-wise NLP's functions for fatrop, written from the stage function's own derivatives
and compiled to C (docs/solvers.md, "Compiled").

CasADi derives the Hessian of an MX NLP over a mapped function by forward-over-reverse sweeps
through the whole graph: 2.7 MB of C (seconds to compile, 0.65 ms per Hessian).  The stage-wise
Lagrangian needs none of that: the gap-closing rows x_k+1 - F(x_k, u_k) are linear in the
variables (F is linear in x, u), so the Hessian of the Lagrangian is block diagonal with stage k's
block the Hessian of  lam_f obj_k + lam_path_k . path_k  in (x_k, u_k), an SX function of one
stage, mapped over the stages; the constraint Jacobian is the stage Jacobians on the block
diagonal plus the identity blocks of x_k+1.  :func:`nlp_functions` builds the functions CasADi's
fatrop interface calls (``nlp_f``, ``nlp_g``, ``nlp_grad_f``, ``nlp_jac_g``, ``nlp_hess_l``,
``nlp_grad`` and ``nlp``, with its input and output names and sparsities), to be code-generated
into one small C file; ``nlpsol(name, "fatrop", library)`` then calls them.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

import casadi as ca
import numpy as np

__all__ = ["nlp_functions", "compiled_library", "TAG"]

#: this file's sha256 (12 hex digits), in the name of the NLP's mapped stage function: the disk
#: cache's key (``ocp.cache.structure_key``, of the NLP's expressions) changes with this file
TAG = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:12]


class _Generator:
    """What ``ocp.cache.compiled_library`` calls on a miss: writes the functions' C into one file."""

    def __init__(self, functions):
        self.functions = functions

    def generate_dependencies(self, filename: str) -> None:
        """Write the functions' C to ``filename`` (a path: its folder, not the working directory)."""
        path = Path(filename)
        cg = ca.CodeGenerator(path.name)
        for fn in self.functions:
            cg.add(fn)
        cg.generate(str(path.parent) + os.sep)


def compiled_library(nlp: dict, stage, terminal, N: int, n: int, np_: int, stage_inputs, folder=None,
                     build: bool = True):
    """(path of the compiled library of :func:`nlp_functions` or None, what happened), through
    ``ocp.cache`` (its folder, key of ``nlp``'s expressions, locking, atomic writes; None with the
    reason when there is no C compiler or compiling failed)."""
    from .cache import cache_dir, compiled_library as cached
    return cached(nlp, cache_dir(folder), build=build,
                  make_solver=lambda: _Generator(nlp_functions(stage, terminal, N, n, np_, stage_inputs)))


def nlp_functions(stage: ca.Function, terminal: ca.Function, N: int, n: int, np_: int, stage_inputs) -> list:
    """[nlp, nlp_f, nlp_g, nlp_grad_f, nlp_jac_g, nlp_hess_l, nlp_grad] over w (N * 4n + 3n), p (np_).

    ``stage_inputs(w, p)`` -> (Xs (3n, N), Us (n, N), PK (4, N + 1), pg, XN (3n)): the NLP's variables
    and parameters as the stage functions' inputs (:class:`ocp.fatrop.FatropOCP`'s layout)."""
    nx, nz, ng = 3 * n, 4 * n, n + 2
    nr = nx + ng                                            # rows per stage: gap, then path
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", n)
    pk, pg = ca.SX.sym("pk", stage.size1_in(2)), ca.SX.sym("pg", stage.size1_in(3))
    lf, lp = ca.SX.sym("lam_f"), ca.SX.sym("lam_path", ng)
    z = ca.vertcat(x, u)
    obj, gap, path = stage(x, u, pk, pg)
    J = ca.densify(ca.jacobian(ca.vertcat(-gap, path), z))               # nr x nz
    # stage k's Jacobian nonzeros in the NLP Jacobian's column-major order: each x_k column is the
    # identity entry of the previous stage's gap row, then this stage's rows; each u_k column its rows
    jnz = ca.vertcat(*[ca.vertcat(1, J[:, i]) for i in range(nx)], *[J[:, i] for i in range(nx, nz)])
    fj = ca.Function("fatrop_stage_jac", [x, u, pk, pg], [jnz])
    fj0 = ca.Function("fatrop_first_jac", [x, u, pk, pg], [ca.vec(J)])     # stage 0: no previous gap rows
    fh = ca.Function("fatrop_stage_hess", [x, u, pk, pg, lf, lp], [ca.vec(ca.densify(ca.hessian(lf * obj + ca.dot(lp, path), z)[0]))])
    objN, pathN = terminal(x, pk, pg)
    JN = ca.densify(ca.jacobian(pathN, x))
    fjN = ca.Function("fatrop_terminal_jac", [x, pk, pg], [ca.vertcat(*[ca.vertcat(1, JN[:, i]) for i in range(nx)])])
    fhN = ca.Function("fatrop_terminal_hess", [x, pk, pg, lf, lp],
                      [ca.vec(ca.densify(ca.hessian(lf * objN + ca.dot(lp, pathN), x)[0]))])
    jmap = fj.map(f"fatrop_stage_jac_map_{TAG}", "serial", N - 1, [3], [])
    hmap = fh.map(f"fatrop_stage_hess_map_{TAG}", "serial", N, [3, 4], [])
    smap = stage.map(f"fatrop_stages_{TAG}", "serial", N, [3], [0])

    w, p = ca.MX.sym("x", N * nz + nx), ca.MX.sym("p", np_)
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", N * nr + ng)
    Xs, Us, PK, PG, XN = stage_inputs(w, p)
    o, gp, pt = smap(Xs, Us, PK[:, :N], PG)
    oN, ptN = terminal(XN, PK[:, N], PG)
    f = o + oN
    g = ca.vertcat(ca.vec(ca.vertcat(ca.horzcat(Xs[:, 1:], XN) - gp, pt)), ptN)
    LG = ca.reshape(lam_g[:N * nr], nr, N)
    # the Jacobian's pattern, entry by entry in the order of the values (checked: column-major)
    rows, cols = [], []
    for k in range(N + 1):
        r0, c0 = k * nr, k * nz
        for i in range(nx if k == N else nz):
            if i < nx:
                rows.append(r0 - nr + i)                    # the identity of x_k in stage k-1's gap rows
                cols.append(c0 + i)
            here = range(r0, r0 + (ng if k == N else nr))
            rows += list(here)
            cols += [c0 + i] * len(here)
    rows, cols = np.array(rows), np.array(cols)
    first = rows >= 0                                       # stage 0 has no previous gap rows
    rows, cols = rows[first], cols[first]
    if not np.all(np.diff(cols * (N * nr + ng) + rows) > 0):
        raise AssertionError("fatrop_lib: the Jacobian's values are not in column-major order")
    jac_sp = ca.Sparsity.triplet(N * nr + ng, N * nz + nx, rows.tolist(), cols.tolist())
    Jv = ca.vertcat(fj0(Xs[:, 0], Us[:, 0], PK[:, 0], PG), ca.vec(jmap(Xs[:, 1:], Us[:, 1:], PK[:, 1:N], PG)),
                    fjN(XN, PK[:, N], PG))
    jac = ca.sparsity_cast(Jv, jac_sp)
    # the Hessian: the dense stage blocks on the diagonal (their column-major values are the block
    # diagonal's); gap rows are linear in the variables and add nothing
    hes_sp = ca.diagcat(*([ca.Sparsity.dense(nz, nz)] * N + [ca.Sparsity.dense(nx, nx)]))
    Hv = ca.vertcat(ca.vec(hmap(Xs, Us, PK[:, :N], PG, lam_f, LG[nx:, :])), fhN(XN, PK[:, N], PG, lam_f, lam_g[N * nr:]))
    hess = ca.sparsity_cast(Hv, hes_sp)
    lag = lam_f * f + ca.dot(lam_g, g)
    grad_x = ca.gradient(lag, w)
    return [
        ca.Function("nlp", [w, p], [f, g], ["x", "p"], ["f", "g"]),
        ca.Function("nlp_f", [w, p], [f], ["x", "p"], ["f"]),
        ca.Function("nlp_g", [w, p], [g], ["x", "p"], ["g"]),
        ca.Function("nlp_grad_f", [w, p], [ca.gradient(f, w)], ["x", "p"], ["grad_f_x"]),
        ca.Function("nlp_jac_g", [w, p], [g, jac], ["x", "p"], ["g", "jac_g_x"]),
        ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [grad_x, hess], ["x", "p", "lam_f", "lam_g"],
                    ["grad_gamma_x", "hess_gamma_x_x"]),
        ca.Function("nlp_grad", [w, p, lam_f, lam_g], [f, g, grad_x, ca.gradient(lag, p)],
                    ["x", "p", "lam_f", "lam_g"], ["f", "g", "grad_gamma_x", "grad_gamma_p"]),
    ]
