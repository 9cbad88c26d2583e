"""The C files of one model from its Newton-Euler kernels (:func:`derive.ne_casadi.c_kernels`).

``<name>_casadi.c/.h``: the kernels, each SX function emitted as flat C by :mod:`derive.emit_c`
(symbols ``<name>_cs_<kernel>``), and the model's inline sin/cos; ``<name>.c``: the public API, which
checks its inputs, calls the kernels, solves H q'' = b where the forward dynamics or the linearisation
need it (an LDL^T factorisation, loops over N) and checks its outputs.
"""
from __future__ import annotations

from .emit_c import emit_function, sincos_c
from .ne_casadi import c_kernels
from .spec import ModelSpec, param_rule

__all__ = ["render_c", "DEFAULT_FORMS"]

#: Which form each public function's C uses (chosen by measurement, docs/codegen.md "Which form").
DEFAULT_FORMS = {"fd": "unrolled", "sincos": "inline", "id_zmp": "shared"}


def _kernel_c(spec: ModelSpec, forms: dict) -> tuple[str, str, dict]:
    """(definitions, declarations, kernels) of the model's kernels."""
    name = spec.name
    kernels = c_kernels(spec, fd_form=forms["fd"], id_zmp_form=forms["id_zmp"])
    sincos = f"{name}_sincos_" if forms["sincos"] == "inline" else ""
    defs, decls = [], []
    if sincos:
        defs.append(sincos_c(sincos))
    for key, k in kernels.items():
        cname = f"{name}_cs_{key}"
        defs.append(emit_function(k.fn, cname, k.ins, k.outs, k.row_major, sincos=sincos))
        args = [f"const double *{a}" for a in k.ins] + [f"double *{o}" for o in k.outs]
        decls.append(f"int {cname}({', '.join(args)});")
    return "\n".join(defs), "\n".join(decls), kernels


def _ldl_c(name: str, up: str) -> list[str]:
    nq = f"{up}_NQ"
    return [
        "/* H = L D L^T in place (H symmetric positive definite, row-major): L strictly below the diagonal,",
        " * D and 1/D apart; the same operations in the same order as the unrolled form of",
        " * derive/newton_euler.py.  -1 when a pivot is not > 0 (H not positive definite, or NaN). */",
        f"static int {name}_ldl_(double *h, double *d, double *inv_d) {{",
        "  ptrdiff_t i, j, k;",
        f"  for (j = 0; j < {nq}; ++j) {{",
        f"    double dj = h[j * {nq} + j];",
        f"    for (k = 0; k < j; ++k) dj = dj - (h[j * {nq} + k] * h[j * {nq} + k]) * d[k];",
        "    if (!(dj > 0.0)) return -1;",
        "    d[j] = dj;",
        "    inv_d[j] = 1.0 / dj;",
        f"    for (i = j + 1; i < {nq}; ++i) {{",
        f"      double v = h[i * {nq} + j];",
        f"      for (k = 0; k < j; ++k) v = v - (h[i * {nq} + k] * h[j * {nq} + k]) * d[k];",
        f"      h[i * {nq} + j] = v * inv_d[j];",
        "    }", "  }", "  return 0;", "}", "",
        "/* x = H^-1 x from the factors of ldl_. */",
        f"static void {name}_ldl_solve_(const double *l, const double *inv_d, double *x) {{",
        "  ptrdiff_t i, k;",
        f"  for (i = 0; i < {nq}; ++i)",
        f"    for (k = 0; k < i; ++k) x[i] = x[i] - l[i * {nq} + k] * x[k];",
        f"  for (i = 0; i < {nq}; ++i) x[i] = x[i] * inv_d[i];",
        f"  for (i = {nq} - 1; i >= 0; --i)",
        f"    for (k = i + 1; k < {nq}; ++k) x[i] = x[i] - l[k * {nq} + i] * x[k];",
        "}", ""]


def _wrappers(spec: ModelSpec, forms: dict, sizes: dict, function_io: dict, public_api: dict) -> list[str]:
    name, up = spec.name, spec.name.upper()
    n = spec.n_links
    cs = f"{name}_cs_"
    out = []
    for key, cname in public_api.items():
        ins, outs = function_io[key]
        args = [f"const double *{a}" for a in ins] + [f"double *{o}" for o in outs]
        fail = " ".join(f"{name}_nan_({o}, {sizes[o]});" for o in outs)
        body = [f"int {name}_{cname}({', '.join(args)}) {{"]
        if key == "fd" and forms["fd"] == "ldl":
            body += [f"  double h[{n * n}], d[{n}], inv_d[{n}];", "  ptrdiff_t i;"]
        elif key == "lin":
            body += [f"  double q[{n}], qd[{n}], h[{n * n}], b[{n}], d[{n}], inv_d[{n}], J[{2 * n * n}], col[{n}];",
                     "  ptrdiff_t i, j;"]
        body.append("  int flag;")
        finite_in = " || ".join(f"!{name}_finite_({a}, {sizes[a]})" for a in ins if a != "p")
        body.append(f"  if ({finite_in}) {{ {fail} return {up}_ERR_NONFINITE; }}")
        body.append(f"  if ({name}_check_params(p) != -1) {{ {fail} "
                    f"return {name}_finite_(p, {sizes['p']}) ? {up}_ERR_ARG : {up}_ERR_NONFINITE; }}")
        if key == "fd" and forms["fd"] == "ldl":
            body += [f"  flag = {cs}hb(q, qd, p, h, qdd);",
                     f"  for (i = 0; i < {n}; ++i) qdd[i] = tau[i] - qdd[i];",
                     f"  if (flag) {{ {fail} return {up}_ERR_EVAL; }}",
                     f"  if ({name}_ldl_(h, d, inv_d)) {{ {fail} return {up}_ERR_NONFINITE; }}",
                     f"  {name}_ldl_solve_(h, inv_d, qdd);"]
        elif key == "lin":
            body += [f"  for (i = 0; i < {n}; ++i) {{ q[i] = x[2 * i]; qd[i] = x[2 * i + 1]; }}",
                     f"  flag = {cs}hb(q, qd, p, h, b);",
                     f"  for (i = 0; i < {n}; ++i) b[i] = tau[i] - b[i];",
                     f"  if (flag) {{ {fail} return {up}_ERR_EVAL; }}",
                     f"  if ({name}_ldl_(h, d, inv_d)) {{ {fail} return {up}_ERR_NONFINITE; }}",
                     f"  {name}_ldl_solve_(h, inv_d, b);                /* b = q'' */",
                     f"  flag = {cs}dtau_dx(q, qd, b, p, J);",
                     "  /* rows 2i: dq_i/dt = q_i'; rows 2i+1: dq''/dx = -H^-1 dtau/dx, dq''/dtau = H^-1 */",
                     f"  for (j = 0; j < {2 * n}; ++j) {{",
                     f"    for (i = 0; i < {n}; ++i) col[i] = -J[i * {2 * n} + j];",
                     f"    {name}_ldl_solve_(h, inv_d, col);",
                     f"    for (i = 0; i < {n}; ++i) {{ A[2 * i * {2 * n} + j] = j == 2 * i + 1 ? 1.0 : 0.0; "
                     f"A[(2 * i + 1) * {2 * n} + j] = col[i]; }}",
                     "  }",
                     f"  for (j = 0; j < {n}; ++j) {{",
                     f"    for (i = 0; i < {n}; ++i) col[i] = i == j ? 1.0 : 0.0;",
                     f"    {name}_ldl_solve_(h, inv_d, col);",
                     f"    for (i = 0; i < {n}; ++i) {{ B[2 * i * {n} + j] = 0.0; B[(2 * i + 1) * {n} + j] = col[i]; }}",
                     "  }"]
        else:
            body.append(f"  flag = {cs}{key}({', '.join(ins + outs)});")
        body.append(f"  if (flag) {{ {fail} return {up}_ERR_EVAL; }}")
        body += output_checks(key, name, up, fail, outs, sizes)
        out += body
    return out


def fast_math_guard(name: str) -> list[str]:
    """Refuse, at compile time, the flags under which the generated C silently returns wrong numbers:
    -ffast-math (GCC and Clang define __FAST_MATH__), -ffinite-math-only (__FINITE_MATH_ONLY__ = 1) and
    MSVC's /fp:fast (_M_FP_FAST).  They let the compiler assume no NaN or Inf (the finite checks below
    always pass) and reassociate sums (the sin/cos range reduction cancels to ~0: dp2's static ankle
    torque 1e-16 instead of -1.95 N m, probe12 finding 4).  -fassociative-math alone has no macro and
    is not caught (docs/codegen.md)."""
    return ["#if defined(__FAST_MATH__) || (defined(__FINITE_MATH_ONLY__) && __FINITE_MATH_ONLY__) || "
            "defined(_M_FP_FAST)",
            f'#error "{name}: the generated C needs IEEE arithmetic: compile it without -ffast-math, '
            '-ffinite-math-only or /fp:fast (its NaN/Inf checks and sin/cos range reduction break; '
            'docs/codegen.md)"',
            "#endif", ""]


def c_helpers(name: str) -> list[str]:
    """The wrappers' static helpers (both generators): ``<name>_finite_`` and ``<name>_nan_``, after
    :func:`fast_math_guard`."""
    return fast_math_guard(name) + ["/* 1 when all n entries of v are finite: 0 * v is NaN for v = NaN or +-Inf and 0 otherwise, and",
            " * NaN survives the sum (branch-free, no libm call; needs IEEE arithmetic, no -ffast-math). */",
            f"static int {name}_finite_(const double *v, int n) {{",
            "  double z = 0.0;", "  int i;", "  for (i = 0; i < n; ++i) z += 0.0 * v[i];", "  return z == 0.0;", "}", "",
            f"static void {name}_nan_(double *v, int n) {{",
            "  int i;", "  for (i = 0; i < n; ++i) v[i] = NAN;", "}", ""]


def output_checks(key: str, name: str, up: str, fail: str, outs: list, sizes: dict) -> list[str]:
    """The end of a public wrapper (both generators): outputs finite, else ``fail`` and the error code;
    the ZMP's contact rule (``zmp``, ``id_zmp``: F_z decides contact; x_zmp is checked only where the
    ZMP exists)."""
    if "x_zmp" in outs:
        finite_out = " || ".join(f"!{name}_finite_({o}, {sizes[o]})" for o in outs if o != "x_zmp")
        body = [f"  if ({finite_out}) {{ {fail} return {up}_ERR_NONFINITE; }}",
                f"  if (!(f[1] > 0.0)) {{ *x_zmp = NAN; return {up}_ERR_NO_CONTACT; }}",
                f"  if (!{name}_finite_(x_zmp, 1)) {{ {fail} return {up}_ERR_NONFINITE; }}"]
    else:
        finite_out = " || ".join(f"!{name}_finite_({o}, {sizes[o]})" for o in outs)
        body = [f"  if ({finite_out}) {{ {fail} return {up}_ERR_NONFINITE; }}"]
    return body + [f"  return {up}_OK;", "}", ""]


def render_c(spec: ModelSpec, stamp: str, sizes: dict, function_io: dict, public_api: dict,
             forms: dict | None = None) -> dict[str, str]:
    """{file name: text} of ``<name>_casadi.c``, ``<name>_casadi.h`` and ``<name>.c``."""
    forms = {**DEFAULT_FORMS, **(forms or {})}
    name, up = spec.name, spec.name.upper()
    defs, decls, _ = _kernel_c(spec, forms)
    guard = f"{up}_CASADI_H"
    kernel_h = "\n".join([stamp.rstrip("\n"),
                          f"/* {name}: the kernels of the generated C (private; the API is {name}.h). Built from",
                          " * the Newton-Euler form of derive/newton_euler.py with CasADi's expression graphs. */",
                          f"#ifndef {guard}", f"#define {guard}", "", decls, "", f"#endif /* {guard} */", ""])
    kernel_c = "\n".join([stamp.rstrip("\n"), "#include <math.h>", f'#include "{name}_casadi.h"', "",
                          *fast_math_guard(name), defs])
    src = [stamp.rstrip("\n"), f'#include "{name}.h"', f'#include "{name}_casadi.h"', "",
           "#include <math.h>", "#include <stddef.h>", ""] + c_helpers(name)
    src += _ldl_c(name, up)
    src += _wrappers(spec, forms, sizes, function_io, public_api)
    checks = []
    for k, pname in enumerate(spec.param_names()):
        low = {"positive": "> 0.0", "nonnegative": ">= 0.0", "finite": "> -HUGE_VAL"}[param_rule(pname)]
        checks.append(f"  if (!(p[{k}] {low}) || !(p[{k}] < HUGE_VAL)) return {k}; /* {pname} */")
    src += [f"int {name}_check_params(const double *p) {{"] + checks + ["  return -1;", "}", ""]
    return {f"{name}_casadi.c": kernel_c, f"{name}_casadi.h": kernel_h, f"{name}.c": "\n".join(src)}
