"""C from a CasADi SX Function's instruction list: flat, typed, no work arrays, row-major outputs.

CasADi's own code generator wraps every function in its calling convention (``arg``/``res`` pointer
arrays checked for NULL on each read, a work vector, a dozen helper entry points and sparsity tables
per function); for the small dense functions of a chain that frame is most of the file and part of
the time.  Here each SX instruction becomes one C statement on a local double (one short line each:
about 13 bytes per operation); inputs are read and outputs written in place (matrices row-major, as
the public API promises); sin and cos of a value go to one call of the model's own inline
:func:`sincos_c` (one range reduction shared by both, see there).  The
expression graph (and its common subexpressions) is CasADi's, evaluated in CasADi's order.
"""
from __future__ import annotations

import math
from fractions import Fraction

import casadi as ca

__all__ = ["emit_function", "sincos_c", "EmitError"]


class EmitError(ValueError):
    """An SX operation this emitter has no C for (the message names it)."""


_BINARY = {ca.OP_ADD: "{0}+{1}", ca.OP_SUB: "{0}-{1}", ca.OP_MUL: "{0}*{1}", ca.OP_DIV: "{0}/{1}"}
_UNARY = {ca.OP_NEG: "-{0}", ca.OP_SQ: "{0}*{0}", ca.OP_TWICE: "2.0*{0}", ca.OP_INV: "1.0/{0}",
          ca.OP_ASSIGN: "{0}", ca.OP_SQRT: "sqrt({0})", ca.OP_FABS: "fabs({0})"}


def _const(v: float) -> str:
    if not math.isfinite(v):
        raise EmitError(f"constant {v!r} in an expression: the generated code has no non-finite constants")
    text = repr(float(v))
    return text if any(ch in text for ch in ".en") else text + ".0"


def emit_function(f: ca.Function, cname: str, in_names, out_names, row_major=(), sincos: str = "",
                  static: bool = False) -> str:
    """The C definition ``int cname(const double *in..., double *out...)`` of SX Function ``f``.

    ``row_major``: names of matrix outputs to store row by row (CasADi's are column-major);
    ``sincos``: name of the ``void sincos(double x, double *s, double *c)`` to call for sin and cos
    (empty: libm's).  Returns 0 (the evaluation cannot fail)."""
    if not f.is_a("SXFunction"):
        raise EmitError(f"{f.name()}: only SX functions can be emitted")
    shapes_out = [f.size_out(i) for i in range(f.n_out())]
    for i in range(f.n_out()):
        if f.nnz_out(i) != shapes_out[i][0] * shapes_out[i][1]:
            raise EmitError(f"{f.name()}: output {out_names[i]} is sparse; densify it")
    args = [f"const double *{a}" for a in in_names] + [f"double *{o}" for o in out_names]
    lines = [f"{'static ' if static else ''}int {cname}({', '.join(args)}) {{"]
    nw = f.sz_w()
    names = [f"w{k}" for k in range(nw)]
    for k in range(0, nw, 16):
        lines.append(" double " + ",".join(names[k:k + 16]) + ";")
    lines.append(" " + "".join(f"(void){a};" for a in in_names))
    # sin and cos of one value: one call computing both (keyed by work slot and its version, since
    # CasADi reuses slots)
    version = [0] * max(nw, 1)
    trig = {}
    n = f.n_instructions()
    written = set()
    for k in range(n):
        op, ins, outs = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_INPUT:
            lines.append(f" w{outs[0]}={in_names[ins[0]]}[{ins[1]}];")
        elif op == ca.OP_OUTPUT:
            o, nz = outs
            r, c = shapes_out[o]
            pos = (nz % r) * c + nz // r if out_names[o] in row_major else nz
            lines.append(f" {out_names[o]}[{pos}]=w{ins[0]};")
            written.add((o, pos))
            continue                      # writes no work slot
        elif op == ca.OP_CONST:
            lines.append(f" w{outs[0]}={_const(f.instruction_constant(k))};")
        elif op in _BINARY:
            lines.append(f" w{outs[0]}=" + _BINARY[op].format(f"w{ins[0]}", f"w{ins[1]}") + ";")
        elif op in _UNARY:
            lines.append(f" w{outs[0]}=" + _UNARY[op].format(f"w{ins[0]}") + ";")
        elif op in (ca.OP_SIN, ca.OP_COS) and not sincos:
            lines.append(f" w{outs[0]}={'sin' if op == ca.OP_SIN else 'cos'}(w{ins[0]});")
        elif op in (ca.OP_SIN, ca.OP_COS):
            key = (ins[0], version[ins[0]])
            if key not in trig:
                trig[key] = (f"s{len(trig)}", f"c{len(trig)}")
                lines.append(f" double {trig[key][0]},{trig[key][1]};")
                lines.append(f" {sincos}(w{ins[0]},&{trig[key][0]},&{trig[key][1]});")
            lines.append(f" w{outs[0]}={trig[key][0 if op == ca.OP_SIN else 1]};")
        else:
            raise EmitError(f"{f.name()}: no C for CasADi operation {op} (instruction {k})")
        version[outs[0]] += 1
    for o in range(f.n_out()):
        r, c = shapes_out[o]
        for pos in range(r * c):
            if (o, pos) not in written:
                raise EmitError(f"{f.name()}: output {out_names[o]}[{pos}] is never written")
    lines += ["  return 0;", "}", ""]
    return "\n".join(lines)


def sincos_c(name: str) -> str:
    """``static void name(double x, double *s, double *c)``: sin x and cos x to about one ulp for
    |x| < 1e5 (libm beyond), inline.

    x = k pi/2 + r with k the nearest integer of 2x/pi (the 1.5 * 2^52 rounding trick: needs IEEE
    double arithmetic in round-to-nearest, no -ffast-math) and r = x - k pi/2 by a three-part
    Cody-Waite split of pi/2 (P1 and P2 carry 33 bits each, so k P1 and k P2 are exact for |k| <
    2^20), |r| <= pi/4; then sin r = r + r^3 S(r^2) and cos r = 1 - r^2/2 + r^4 C(r^2) with S, C the
    degree-5 polynomials :data:`SIN_COEFS`, :data:`COS_COEFS` (errors below 1e-17 on |r| <= pi/4), in
    Estrin's scheme; the quadrant k mod 4 picks (+-sin r, +-cos r)
    without a branch.  Tested against
    libm in tests/test_codegen.py."""
    # P1, P2: pi/2 with the low 20 bits cleared, twice; P3 the rest (all three exact doubles)
    p1 = _chop(float(_HALF_PI))
    p2 = _chop(float(_HALF_PI - Fraction(p1)))
    p3 = float(_HALF_PI - Fraction(p1) - Fraction(p2))
    s_coef = [_const(v) for v in SIN_COEFS]
    c_coef = [_const(v) for v in COS_COEFS]

    def estrin(c):
        """c[0] + c[1] y + ... + c[5] y^5 (y = r2) in Estrin's scheme: (c0 + c1 y) + y^2 (c2 + c3 y) +
        y^4 (c4 + c5 y), independent products instead of Horner's chain of six."""
        pairs = [f"({c[i]} + r2 * {c[i + 1]})" for i in range(0, 6, 2)]
        return f"(({pairs[0]} + r4 * {pairs[1]}) + r8 * {pairs[2]})"

    inline = f"{name.upper()}INLINE"
    return "\n".join([
        "/* always inlined where GCC or Clang compile it: the kernels then interleave the N reductions */",
        "#if defined(__GNUC__)",
        f"#define {inline} static inline __attribute__((always_inline))",
        "#else",
        f"#define {inline} static inline",
        "#endif",
        f"{inline} void {name}(double x, double *s, double *c) {{",
        "  static const double sign_s[4] = {1.0, 1.0, -1.0, -1.0}, sign_c[4] = {1.0, -1.0, -1.0, 1.0};",
        "  double k, r, r2, r4, r8, v[2];",
        "  int quadrant;",
        "  if (!(x < 1.0e5 && x > -1.0e5)) { *s = sin(x); *c = cos(x); return; }",
        f"  k = (x * {_const(2 / math.pi)} + 6755399441055744.0) - 6755399441055744.0;",
        f"  r = ((x - k * {_const(p1)}) - k * {_const(p2)}) - k * {_const(p3)};",
        "  r2 = r * r;",
        "  r4 = r2 * r2;",
        "  r8 = r4 * r4;",
        f"  v[0] = r + r * r2 * {estrin(s_coef)};",
        f"  v[1] = 1.0 - 0.5 * r2 + r4 * {estrin(c_coef)};",
        "  quadrant = (int)k & 3;           /* sin(r + k pi/2), cos(r + k pi/2): swap on odd k, signs by table */",
        "  *s = v[quadrant & 1] * sign_s[quadrant];",
        "  *c = v[1 - (quadrant & 1)] * sign_c[quadrant];",
        "}", ""])


#: S(y) ~ (sin(sqrt y) - sqrt y) / y^1.5 and C(y) ~ (cos(sqrt y) - 1 + y/2) / y^2 on y in [0, (pi/4)^2],
#: lowest degree first: Chebyshev fits of degree 5 (``mpmath.chebyfit(f, [0, (pi/4)^2], 6)`` at 40
#: digits, rounded to doubles; tests/test_codegen.py recomputes them).  Their errors, times r^3 and r^4,
#: are below 1e-17 and 5e-19 (Taylor series would need degree 7 for the same).
SIN_COEFS = (-0.16666666666666666, 0.008333333333330948, -0.00019841269836758574, 2.755731610255244e-06,
             -2.5051131845003624e-08, 1.5918129294866608e-10)
COS_COEFS = (0.041666666666666664, -0.0013888888888887398, 2.480158729876569e-05, -2.7557317271729793e-07,
             2.08761462684032e-09, -1.1382632425521717e-11)

#: pi/2 to 52 decimal places, as an exact rational (the split P1 + P2 + P3 is computed from it)
_HALF_PI = Fraction("1.5707963267948966192313216916397514420985846996875529")


def _chop(v: float, bits: int = 20) -> float:
    """v with the low ``bits`` bits of its 52-bit mantissa cleared (an exact double)."""
    m, e = math.frexp(v)
    scale = 2.0 ** (53 - bits)
    return math.floor(m * scale) / scale * 2.0 ** e
