r"""The functions an energy term's expressions use (:class:`coopreach.terms.EnergyTerm`).

A term's ``potential(a)`` and ``rayleigh(a)`` are written with Python arithmetic on the
symbols of ``a`` (column vectors) and these functions, thin wrappers of CasADi's
(https://web.casadi.org), so that coopreach can differentiate them exactly and generate C:

- ``sum(x)``: Σ x_i over a vector (a scalar); ``dot(x, y)``: xᵀ y;
- ``sqrt``, ``exp``, ``log``, ``sin``, ``cos``, ``tanh``, ``cosh``: elementwise;
- ``fmin(x, y)``, ``fmax(x, y)``: elementwise minimum and maximum;
- ``if_else(c, a, b)``: ``a`` where the condition ``c`` (e.g. ``x > 0``) holds, else ``b``
  (both are evaluated).

Plain floats and numpy arrays are accepted wherever a symbol is (they are constants).
A kink (``fmin``, ``if_else``, ``sqrt`` at 0) has no derivative there: the term reports a
non-finite torque where it is evaluated at one; smooth it (``sqrt(x² + ε²)``).
"""

from .functions import (
    cos,
    cosh,
    dot,
    exp,
    fmax,
    fmin,
    if_else,
    log,
    sin,
    sqrt,
    sum,
    tanh,
)

__all__ = ["cos", "cosh", "dot", "exp", "fmax", "fmin", "if_else", "log", "sin", "sqrt",
           "sum", "tanh"]
