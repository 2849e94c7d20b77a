r"""One fourth-order step of a chain whose configuration lives on a Lie group (the object's joint).

Classical RK4 with stage positions q ⊕ c h k (:func:`coopreach.sim.integrators.rk4_step`) is
fourth order only where q is a vector space. For the carried object's planar joint (SE(2)) and
free flyer (SE(3)) the velocity v is a body-frame twist and q ⊕ ξ = q · exp(ξ); adding the
stages' twists as if they commuted leaves an error of O(h³) per step (second order: the error
falls 4× per halving of h on a spinning body).

:func:`lie_rk4_step` is Runge–Kutta–Munthe-Kaas (RKMK4, Munthe-Kaas 1998; Iserles et al. 2000,
§3.3) with the **exact** inverse differential of the exponential: it runs classical RK4 on the
local coordinates ξ of q around the step's start q_n, q(t) = q_n ⊕ ξ(t), whose equation is

.. math::

    \dot\xi = \operatorname{dexp}^{-1}_{\xi}\, v = J_\text{log}(q_n, q_n \oplus \xi)\, v,
    \qquad \dot v = a(t, q_n \oplus \xi, v),

with J_log = ``pin.dDifference(model, q_n, q, ARG1)``, the Jacobian of ξ = q ⊖ q_n with respect
to q (the inverse of ``pin.dIntegrate(model, q_n, ξ, ARG1)``; block-diagonal per joint, the
identity for revolute and prismatic joints). The ODE in (ξ, v) lives in a vector space, so
classical RK4 is fourth order there, and q_{n+1} = q_n ⊕ ξ_{n+1} is exact; at ξ = 0 the map is
the identity, so the first stage is the classical one. The dissipated energy D is integrated by
the same weights. The compiled engine (``coopreach/_native/carry.cpp``) takes the same stages.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pinocchio as pin

from .._checks import Vector

Acceleration = Callable[[float, Vector, Vector], Vector]
Rate = Callable[[float, Vector, Vector], float]


def local_rate(model: Any, q_n: Vector, q: Vector, v: Vector) -> Vector:
    r"""ξ̇ = dexp⁻¹_ξ v (nv,): the rate of ξ = q ⊖ q_n when q moves with velocity v.

    ``model`` is the ``pin.Model`` of q (nq,) and q_n (nq,); v (nv,) is in Pinocchio's
    convention (a free flyer's twist in its local frame).
    """
    return pin.dDifference(model, q_n, q, pin.ARG1) @ v


def lie_rk4_step(f: Acceleration, rate: Rate, model: Any, t: float, q: Vector, v: Vector,
                 D: float, dt: float) -> tuple[Vector, Vector, float]:
    """One RKMK4 step of (q, v, D) over ``dt`` [s]; fourth order on any Pinocchio joint.

    Parameters
    ----------
    f : callable
        ``f(t, q, v) -> a`` (nv,), the acceleration.
    rate : callable
        ``rate(t, q, v) -> float``, the dissipation rate [W] (called after ``f`` at the same
        stage).
    model : pinocchio.Model
        The model of q: its ``integrate`` and ``dDifference`` move q.
    t, q, v, D, dt
        Time [s], configuration (nq,), velocity (nv,), dissipated energy [J], step [s].

    Returns
    -------
    q, v, D
        The state after the step.
    """
    h2 = 0.5 * dt
    a1 = f(t, q, v)
    r1 = rate(t, q, v)
    k1 = v
    q2 = pin.integrate(model, q, h2 * k1)
    v2 = v + h2 * a1
    a2 = f(t + h2, q2, v2)
    r2 = rate(t + h2, q2, v2)
    k2 = local_rate(model, q, q2, v2)
    q3 = pin.integrate(model, q, h2 * k2)
    v3 = v + h2 * a2
    a3 = f(t + h2, q3, v3)
    r3 = rate(t + h2, q3, v3)
    k3 = local_rate(model, q, q3, v3)
    q4 = pin.integrate(model, q, dt * k3)
    v4 = v + dt * a3
    a4 = f(t + dt, q4, v4)
    r4 = rate(t + dt, q4, v4)
    k4 = local_rate(model, q, q4, v4)
    s = dt / 6.0
    q_next = pin.integrate(model, q, s * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
    v_next = v + s * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return q_next, v_next, D + s * (r1 + 2.0 * r2 + 2.0 * r3 + r4)
