"""Translate SymPy expressions into CasADi SX by walking the expression tree (no string eval)."""
from __future__ import annotations

import casadi as ca
import sympy as sp

__all__ = ["to_casadi", "TranslationError"]


class TranslationError(TypeError):
    """A SymPy construct with no CasADi counterpart here; the message names it."""


_UNARY = {
    sp.sin: ca.sin, sp.cos: ca.cos, sp.tan: ca.tan, sp.exp: ca.exp, sp.log: ca.log,
    sp.asin: ca.asin, sp.acos: ca.acos, sp.atan: ca.atan, sp.sinh: ca.sinh, sp.cosh: ca.cosh,
    sp.tanh: ca.tanh, sp.Abs: ca.fabs, sp.sign: ca.sign,
}


def to_casadi(exprs, symbols: dict):
    """Translate a SymPy expression, or a Matrix of them, to CasADi SX.

    Parameters
    ----------
    exprs : sympy.Expr or sympy.Matrix
    symbols : dict sympy.Symbol -> casadi.SX (scalar)
        Every free symbol of ``exprs`` must be a key; a missing one is an error naming it.

    A memo shared over the whole call keeps common sub-expressions shared in the SX graph.
    """
    memo: dict = {}

    def walk(e):
        hit = memo.get(e)
        if hit is not None:
            return hit
        if e.is_Symbol:
            if e not in symbols:
                raise TranslationError(f"symbol {e} has no CasADi counterpart (not an input)")
            out = symbols[e]
        elif e.is_Integer or e.is_Float:
            out = ca.SX(float(e))
        elif e.is_Rational:
            out = ca.SX(float(e.p)) / float(e.q)
        elif e.is_Add:
            args = [walk(a) for a in e.args]
            out = args[0]
            for a in args[1:]:
                out = out + a
        elif e.is_Mul:
            args = [walk(a) for a in e.args]
            out = args[0]
            for a in args[1:]:
                out = out * a
        elif e.is_Pow:
            base, expo = e.args
            b = walk(base)
            if expo == 2:
                out = b ** 2
            elif expo == sp.Rational(1, 2):
                out = ca.sqrt(b)
            elif expo == -1:
                out = 1 / b
            elif expo.is_Integer and expo > 0:
                out = ca.constpow(b, float(expo))
            elif expo.is_Integer and expo < 0:
                out = 1 / ca.constpow(b, float(-expo))
            else:
                out = ca.power(b, walk(expo))
        elif e.func in _UNARY:
            out = _UNARY[e.func](walk(e.args[0]))
        elif e.func is sp.atan2:
            out = ca.atan2(walk(e.args[0]), walk(e.args[1]))
        else:
            raise TranslationError(f"no CasADi translation for {e.func.__name__} in {e}")
        memo[e] = out
        return out

    if isinstance(exprs, sp.MatrixBase):
        rows, cols = exprs.shape
        out = ca.SX(rows, cols)
        for i in range(rows):
            for j in range(cols):
                out[i, j] = walk(sp.sympify(exprs[i, j]))
        return out
    return walk(sp.sympify(exprs))
