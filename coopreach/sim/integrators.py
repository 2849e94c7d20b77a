"""One fixed step of the closed loop on the configuration manifold.

Each step advances (q, v, D), where D is the dissipation integral ∫ (Σ vᵀK_d v + ėᵀD_cė) dt
[J], used to check the power balance V(t) + D(t) = V(0). Positions move with
``pin.integrate`` (q ⊕ dq), so the steps are valid on any joint manifold.
"""

from __future__ import annotations

from collections.abc import Callable

from .._checks import Vector

Acceleration = Callable[[float, Vector, Vector], Vector]
"""(t, q, v) -> a, shape (nv,) [rad/s²]."""
Rate = Callable[[float, Vector, Vector], float]
"""(t, q, v) -> dissipation rate [W]."""
Integrate = Callable[[Vector, Vector], Vector]
"""(q, dq) -> q ⊕ dq."""
Record = Callable[[float, Vector, Vector, Vector], None] | None
"""(t, q, v, a) -> None: records the step point for delayed terms (before later stages read
the past)."""


def semi_implicit_euler_step(f: Acceleration, rate: Rate, integrate: Integrate, t: float,
                             q: Vector, v: Vector, D: float, dt: float, record: Record = None
                             ) -> tuple[Vector, Vector, float]:
    """Symplectic (semi-implicit) Euler: v⁺ = v + dt a(q, v), q⁺ = q ⊕ dt v⁺. First order."""
    a = f(t, q, v)
    if record is not None:
        record(t, q, v, a)
    v1 = v + dt * a
    return integrate(q, dt * v1), v1, D + dt * rate(t, q, v1)


def rk4_step(f: Acceleration, rate: Rate, integrate: Integrate, t: float, q: Vector,
             v: Vector, D: float, dt: float, record: Record = None
             ) -> tuple[Vector, Vector, float]:
    """Classical fourth-order Runge-Kutta with stage positions q ⊕ c dt k_q. Fourth order."""
    h2 = 0.5 * dt
    a1 = f(t, q, v)
    if record is not None:
        record(t, q, v, a1)
    r1 = rate(t, q, v)
    q2 = integrate(q, h2 * v)
    v2 = v + h2 * a1
    a2 = f(t + h2, q2, v2)
    r2 = rate(t + h2, q2, v2)
    q3 = integrate(q, h2 * v2)
    v3 = v + h2 * a2
    a3 = f(t + h2, q3, v3)
    r3 = rate(t + h2, q3, v3)
    q4 = integrate(q, dt * v3)
    v4 = v + dt * a3
    a4 = f(t + dt, q4, v4)
    r4 = rate(t + dt, q4, v4)
    s = dt / 6.0
    q_next = integrate(q, s * (v + 2.0 * v2 + 2.0 * v3 + v4))
    v_next = v + s * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return q_next, v_next, D + s * (r1 + 2.0 * r2 + 2.0 * r3 + r4)


FIXED_STEP_METHODS = {"rk4": rk4_step, "euler": semi_implicit_euler_step}
