"""Translate sympy expressions into CasADi SX, keeping shared subtrees shared."""

import casadi as ca
import sympy as sp

__all__ = ["to_casadi"]

_FUNCS = {
    sp.sin: ca.sin, sp.cos: ca.cos, sp.tan: ca.tan, sp.exp: ca.exp, sp.log: ca.log,
    sp.asin: ca.asin, sp.acos: ca.acos, sp.atan: ca.atan, sp.atan2: ca.atan2,
}


def to_casadi(expr, symbols, memo=None):
    """Return the CasADi SX of a sympy expression.

    Parameters
    ----------
    expr : sympy.Expr or sympy.Matrix
        Expression to translate.
    symbols : dict
        Maps every free sympy symbol to a CasADi SX scalar.
    memo : dict, optional
        Cache of translated subtrees; pass the same dict to several calls so that
        common subexpressions become one CasADi node.
    """
    memo = {} if memo is None else memo
    if isinstance(expr, sp.MatrixBase):
        out = ca.SX(*expr.shape)
        for i in range(expr.rows):
            for j in range(expr.cols):
                out[i, j] = to_casadi(expr[i, j], symbols, memo)
        return out
    return _tr(sp.sympify(expr), symbols, memo)


def _tr(e, symbols, memo):
    if e in memo:
        return memo[e]
    if e.is_Symbol:
        out = symbols[e]
    elif e.is_Integer or e.is_Rational or e.is_Float or e.is_NumberSymbol:
        out = ca.SX(float(e))
    elif e.is_Add:
        out = _tr(e.args[0], symbols, memo)
        for a in e.args[1:]:
            out = out + _tr(a, symbols, memo)
    elif e.is_Mul:
        out = _tr(e.args[0], symbols, memo)
        for a in e.args[1:]:
            out = out * _tr(a, symbols, memo)
    elif e.is_Pow:
        base, ex = e.args
        b = _tr(base, symbols, memo)
        if ex == sp.Rational(1, 2):
            out = ca.sqrt(b)
        elif ex == -1:
            out = 1 / b
        elif ex.is_Integer and 0 < ex <= 4:
            out = b
            for _ in range(int(ex) - 1):
                out = out * b
        elif ex.is_Integer and -4 <= ex < 0:
            out = b
            for _ in range(-int(ex) - 1):
                out = out * b
            out = 1 / out
        else:
            out = b ** _tr(ex, symbols, memo)
    elif e.func in _FUNCS:
        out = _FUNCS[e.func](*[_tr(a, symbols, memo) for a in e.args])
    else:
        raise TypeError(f"cannot translate {e.func.__name__} to CasADi: {e}")
    memo[e] = out
    return out
