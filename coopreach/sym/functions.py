"""The symbolic functions of :mod:`coopreach.sym`, thin wrappers of CasADi's (see there)."""

from __future__ import annotations

from typing import Any

import casadi as ca

__all__ = ["cos", "cosh", "dot", "exp", "fmax", "fmin", "if_else", "log", "sin", "sqrt",
           "sum", "tanh"]


def _sx(x: Any) -> Any:
    """``x`` as a CasADi expression (numpy arrays become constant column vectors)."""
    if isinstance(x, ca.SX | ca.MX | ca.DM):
        return x
    return ca.DM(x) if not isinstance(x, int | float) else x


def sum(x: Any) -> Any:  # noqa: A001 (the math's name, as numpy's)
    """Σ x_i over every entry of ``x`` (a scalar)."""
    x = _sx(x)
    if isinstance(x, int | float):
        return x
    return ca.sum1(ca.sum2(x))


def dot(x: Any, y: Any) -> Any:
    """xᵀ y of two vectors of the same size."""
    return ca.dot(_sx(x), _sx(y))


def sqrt(x: Any) -> Any:
    """√x, elementwise (no derivative at 0)."""
    return ca.sqrt(_sx(x))


def exp(x: Any) -> Any:
    """eˣ, elementwise."""
    return ca.exp(_sx(x))


def log(x: Any) -> Any:
    """Natural logarithm, elementwise."""
    return ca.log(_sx(x))


def sin(x: Any) -> Any:
    """sin x, elementwise [x in rad]."""
    return ca.sin(_sx(x))


def cos(x: Any) -> Any:
    """cos x, elementwise [x in rad]."""
    return ca.cos(_sx(x))


def tanh(x: Any) -> Any:
    """tanh x, elementwise."""
    return ca.tanh(_sx(x))


def cosh(x: Any) -> Any:
    """cosh x, elementwise."""
    return ca.cosh(_sx(x))


def fmin(x: Any, y: Any) -> Any:
    """min(x, y), elementwise (no derivative where x = y)."""
    return ca.fmin(_sx(x), _sx(y))


def fmax(x: Any, y: Any) -> Any:
    """max(x, y), elementwise (no derivative where x = y)."""
    return ca.fmax(_sx(x), _sx(y))


def if_else(condition: Any, if_true: Any, if_false: Any) -> Any:
    """``if_true`` where ``condition`` (e.g. ``x > 0``) holds, else ``if_false``.

    Both branches are evaluated; the derivative is the chosen branch's.
    """
    return ca.if_else(_sx(condition), _sx(if_true), _sx(if_false))

