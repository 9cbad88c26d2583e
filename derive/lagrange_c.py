"""The C of the Lagrangian form through CasADi's own code generator (the generator before Newton-Euler).

Not what ``python -m derive`` writes (:mod:`derive.c_source` is): kept so that ``bench/bench_codegen.py``
can time the old and the new form in one run, and as a second, independent implementation.  The same
public API and checks; CasADi's calling convention (``arg``/``res`` arrays, work vector) inside.
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import casadi as ca

from .c_source import c_helpers, output_checks
from .casadi_model import FUNCTION_IO, casadi_functions
from .lagrange import derive
from .spec import ModelSpec, param_rule

__all__ = ["render_lagrange_c"]

_ROW_MAJOR = {"A": (2, 2), "B": (2, 1)}  # outputs stored transposed by CasADi: (rows, cols) in units of N

# CasADi gives every evaluation function the same signature (arg, res, iw, w, mem); functions that
# need no work vectors leave some of them unused.  That is the only warning of a strict build.
_CASADI_PRAGMA = """#if defined(__GNUC__)
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif
"""


def _id_zmp(name: str, up: str, sizes: dict, function_io: dict) -> list[str]:
    """``<name>_id_zmp`` of this generator: the kernels of ``id`` and ``zmp`` one after the other (CasADi's
    code generator shares nothing between functions), the checks once."""
    ins, outs = function_io["id_zmp"]
    args = [f"const double *{a}" for a in ins] + [f"double *{a}" for a in outs]
    body = [f"int {name}_id_zmp({', '.join(args)}) {{"]
    for key in ("id", "zmp"):
        f = f"{name}_cs_{key}"
        body += [f"  const double *arg_{key}[{f}_SZ_ARG + 1];", f"  double *res_{key}[{f}_SZ_RES + 1];",
                 f"  casadi_int iw_{key}[{f}_SZ_IW + 1];", f"  double w_{key}[{f}_SZ_W + 1];"]
    body.append("  int flag;")
    fail = " ".join(f"{name}_nan_({o}, {sizes[o]});" for o in outs)
    finite_in = " || ".join(f"!{name}_finite_({a}, {sizes[a]})" for a in ins if a != "p")
    body.append(f"  if ({finite_in}) {{ {fail} return {up}_ERR_NONFINITE; }}")
    body.append(f"  if ({name}_check_params(p) != -1) {{ {fail} "
                f"return {name}_finite_(p, {sizes['p']}) ? {up}_ERR_ARG : {up}_ERR_NONFINITE; }}")
    for key, res in (("id", ("tau", "u")), ("zmp", ("x_zmp", "f"))):
        body += [f"  arg_{key}[{i}] = {a};" for i, a in enumerate(ins)]
        body += [f"  res_{key}[{i}] = {o};" for i, o in enumerate(res)]
    body.append(f"  flag = {name}_cs_id(arg_id, res_id, iw_id, w_id, 0) || "
                f"{name}_cs_zmp(arg_zmp, res_zmp, iw_zmp, w_zmp, 0);")
    body.append(f"  if (flag) {{ {fail} return {up}_ERR_EVAL; }}")
    return body + output_checks("id_zmp", name, up, fail, outs, sizes)


def _source(spec: ModelSpec, stamp: str, sizes: dict, function_io: dict, public_api: dict) -> str:
    name, up, n = spec.name, spec.name.upper(), spec.n_links
    cs = f"{name}_cs_"
    out = [stamp.rstrip("\n"), f'#include "{name}.h"', f'#include "{name}_casadi.h"', "",
           "#include <math.h>", ""] + c_helpers(name)
    for key, cname in public_api.items():
        if key == "id_zmp":
            out += _id_zmp(name, up, sizes, function_io)
            continue
        ins, outs = function_io[key]
        f = f"{cs}{key}"
        args = [f"const double *{a}" for a in ins] + [f"double *{a}" for a in outs]
        body = [f"int {name}_{cname}({', '.join(args)}) {{",
                f"  const double *arg[{f}_SZ_ARG + 1];", f"  double *res[{f}_SZ_RES + 1];",
                f"  casadi_int iw[{f}_SZ_IW + 1];", f"  double w[{f}_SZ_W + 1];"]
        transposed = [o for o in outs if o in _ROW_MAJOR]
        for o in transposed:
            r, c = _ROW_MAJOR[o]
            body.append(f"  double {o}_cm[{r * c * n * n}];")
        body.append("  int flag;")
        for i, a in enumerate(ins):
            body.append(f"  arg[{i}] = {a};")
        for i, o in enumerate(outs):
            body.append(f"  res[{i}] = {o + '_cm' if o in transposed else o};")
        fail = " ".join(f"{name}_nan_({o}, {sizes[o]});" for o in outs)
        # p is checked by check_params (which refuses NaN and Inf too); only then is it told apart
        finite_in = " || ".join(f"!{name}_finite_({a}, {sizes[a]})" for a in ins if a != "p")
        body.append(f"  if ({finite_in}) {{ {fail} return {up}_ERR_NONFINITE; }}")
        body.append(f"  if ({name}_check_params(p) != -1) {{ {fail} "
                    f"return {name}_finite_(p, {sizes['p']}) ? {up}_ERR_ARG : {up}_ERR_NONFINITE; }}")
        body.append(f"  flag = {f}(arg, res, iw, w, 0);")
        body.append(f"  if (flag) {{ {fail} return {up}_ERR_EVAL; }}")
        for o in transposed:
            r, c = _ROW_MAJOR[o]
            body += [f"  {{ int i, j; for (i = 0; i < {r * n}; ++i) for (j = 0; j < {c * n}; ++j)",
                     f"      {o}[i * {c * n} + j] = {o}_cm[i + j * {r * n}]; }}"]
        body += output_checks(key, name, up, fail, outs, sizes)
        out += body
    checks = []
    units = spec.param_names()
    for k, pname in enumerate(units):
        low = {"positive": "> 0.0", "nonnegative": ">= 0.0", "finite": "> -HUGE_VAL"}[param_rule(pname)]
        cond = f"!(p[{k}] {low}) || !(p[{k}] < HUGE_VAL)"
        checks.append(f"  if ({cond}) return {k}; /* {pname} */")
    out += [f"int {name}_check_params(const double *p) {{"] + checks + ["  return -1;", "}", ""]
    return "\n".join(out)


def render_lagrange_c(spec: ModelSpec, stamp: str, sizes: dict, function_io: dict,
                      public_api: dict) -> dict[str, str]:
    """{file name: text} of ``<name>_casadi.c``, ``<name>_casadi.h`` and ``<name>.c`` of the Lagrangian
    form (SymPy derivation, CasADi's code generator)."""
    fns = casadi_functions(derive(spec), prefix=f"{spec.name}_cs_")
    base = f"{spec.name}_casadi"
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(base, {"with_header": True, "prefix": f"{spec.name}_cs_",
                                      "casadi_real": "double", "casadi_int": "long long int"})
        for key in FUNCTION_IO:
            gen.add(fns[key])
        gen.generate(tmp + "/")
        files = {f"{base}{ext}": stamp + (_CASADI_PRAGMA if ext == ".c" else "") + Path(tmp, base + ext).read_text()
                 for ext in (".c", ".h")}
    files[f"{spec.name}.c"] = _source(spec, stamp, sizes, function_io, public_api)
    return files
