"""Fixed-step integrators: their order of convergence, and agreement with the adaptive default.

The order p is measured by halving the step: p = log2(e(h) / e(h/2)), with e the end-point
error at t = 1 s against a DOP853 run at rtol 1e-13 (seed 000's loop), and against the exact
solution of a damped oscillator (no Pinocchio).
"""

from __future__ import annotations

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.sim.integrators import FIXED_STEP_METHODS, rk4_step, semi_implicit_euler_step

RK4_ORDER_BAND = (3.7, 4.3)
"""rk4 is fourth order: measured 4.07 and 4.03 on seed 000 (h = 1/100 → 1/200 → 1/400 s) and
≈4.0 on the oscillator; ±0.3 absorbs the higher-order terms still present at h = 1/100."""
EULER_ORDER_BAND = (0.85, 1.15)
"""Semi-implicit Euler is first order: measured 1.01 and 1.006 on seed 000."""
STEPS = (1 / 100, 1 / 200, 1 / 400)
"""The step sizes [s]: the rk4 errors (4e-9 .. 1.5e-11 m) stay far above the reference's
(~1e-15 m: DOP853 and RK45 at rtol 1e-13 agree to 1.6e-15 m)."""


@pytest.fixture(scope="module")
def seed000():
    """Seed 000's scenario (mirror spring), its system built once."""
    return scenarios.get("planar2-shared-base")


@pytest.fixture(scope="module")
def reference_1s(seed000):
    """DOP853 at rtol 1e-13, atol 1e-15 to t = 1 s."""
    return seed000.simulate(t_final=1.0, dt_out=0.1, rtol=1e-13, atol=1e-15)


def _end_point_error(traj, ref):
    return max(float(np.linalg.norm(traj.x_left[-1] - ref.x_left[-1])),
               float(np.linalg.norm(traj.x_right[-1] - ref.x_right[-1])))


def _backends():
    from coopreach.sim import available

    return ["python", "compiled"] if available() else ["python"]


@pytest.mark.parametrize("backend", _backends())
@pytest.mark.parametrize("method, band", [("rk4", RK4_ORDER_BAND), ("euler", EULER_ORDER_BAND)])
def test_order_of_convergence_on_seed000(seed000, reference_1s, method, band, backend,
                                         record_property):
    """Halving dt divides the end-point error at t = 1 s by 2^p: p ≈ 4 (rk4), 1 (euler),
    for the Python steps of coopreach.integrators and for the compiled loop."""
    errors = np.array([
        _end_point_error(seed000.simulate(t_final=1.0, dt_out=0.1, method=method, dt=dt,
                                          backend=backend), reference_1s) for dt in STEPS])
    orders = np.log2(errors[:-1] / errors[1:])
    record_property("errors_m", errors.tolist())
    record_property("orders", orders.tolist())
    print(f"{method} [{backend}]: errors {errors} m at dt = {STEPS}; orders {orders}")
    assert np.all((band[0] <= orders) & (orders <= band[1])), orders


RK4_VS_DOP853_M = 1e-9
"""rk4 at dt = 1 ms vs default DOP853 over seed 000's first 3 s [m]: measured 7.7e-11 m (the
rk4 error; DOP853's is ~5e-12 m); 1e-9 m is a 13× margin."""


def test_fixed_step_agrees_with_adaptive(seed000, record_property):
    """rk4 at 1 ms and the default DOP853 give the same end points to 1e-9 m over 3 s."""
    fixed = seed000.simulate(t_final=3.0, method="rk4", dt=1e-3)
    adaptive = seed000.simulate(t_final=3.0)
    np.testing.assert_array_equal(fixed.t, adaptive.t)
    gap = max(np.linalg.norm(fixed.x_left - adaptive.x_left, axis=1).max(),
              np.linalg.norm(fixed.x_right - adaptive.x_right, axis=1).max())
    record_property("rk4_vs_dop853_m", float(gap))
    print(f"rk4 (1 ms) vs DOP853 over 3 s: {gap:.3g} m")
    assert gap < RK4_VS_DOP853_M
    # both integrate the dissipation: the power balance closes to the method's error
    assert np.abs(fixed.power_balance_residual()).max() < 1e-7  # rk4 1 ms: measured 7.2e-9 J
    assert fixed.info["dt"] == 1e-3 and fixed.info["method"] == "rk4"
    assert fixed.info["n_evaluations"] == 4 * 3000  # 4 stages per step, 3000 steps


# ---- the steps on a problem with a closed-form solution ----------------------------------------
OMEGA, ZETA = 3.0, 0.1
"""Damped oscillator q̈ = −ω² q − 2ζω q̇ (unit mass) [rad/s, 1]."""


def _oscillator(t, q, v):
    return -OMEGA ** 2 * q - 2 * ZETA * OMEGA * v


def _rate(t, q, v):
    """Power dissipated by the damper, 2ζω v² [W]."""
    return float(2 * ZETA * OMEGA * v @ v)


def _exact(t, q0=1.0):
    wd = OMEGA * np.sqrt(1 - ZETA ** 2)
    s = ZETA * OMEGA
    q = np.exp(-s * t) * q0 * (np.cos(wd * t) + s / wd * np.sin(wd * t))
    v = -np.exp(-s * t) * q0 * (OMEGA ** 2 / wd) * np.sin(wd * t)
    energy = 0.5 * v ** 2 + 0.5 * OMEGA ** 2 * q ** 2
    return q, v, 0.5 * OMEGA ** 2 * q0 ** 2 - energy  # dissipated so far = E(0) − E(t)


def _run(step, dt, t_final=2.0):
    q, v, D = np.array([1.0]), np.array([0.0]), 0.0
    n = int(round(t_final / dt))
    for i in range(n):
        q, v, D = step(_oscillator, _rate, lambda q, dq: q + dq, i * dt, q, v, D, dt)
    return q[0], v[0], D


@pytest.mark.parametrize("step, band", [(rk4_step, RK4_ORDER_BAND),
                                        (semi_implicit_euler_step, EULER_ORDER_BAND)])
def test_step_order_on_damped_oscillator(step, band):
    """The state (energy norm √(ω²Δq² + Δv²)) and the dissipation integral D converge at the
    method's order. Measured at t = 2 s, dt = 1/200 → 1/400 → 1/800 s: rk4 4.002, 4.001 (state)
    and 3.92, 3.96 (D); euler 1.004, 1.002 (state) and 1.06, 1.03 (D). The coarser steps are
    left out: D is not yet asymptotic there (rk4: 3.5 at 1/100 → 1/200)."""
    q_ex, v_ex, D_ex = _exact(2.0)
    errs = []
    for dt in (1 / 200, 1 / 400, 1 / 800):
        q, v, D = _run(step, dt)
        errs.append((np.hypot(OMEGA * (q - q_ex), v - v_ex), abs(D - D_ex)))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((band[0] <= orders) & (orders <= band[1])), orders


def test_registry_of_fixed_step_methods():
    """simulate's method names map to the two steps."""
    assert FIXED_STEP_METHODS == {"rk4": rk4_step, "euler": semi_implicit_euler_step}


def test_semi_implicit_euler_uses_the_new_velocity():
    """v⁺ = v + dt a(q, v), q⁺ = q + dt v⁺ (symplectic Euler), D⁺ = D + dt rate(q, v⁺)."""
    q, v, D = semi_implicit_euler_step(_oscillator, _rate, lambda q, dq: q + dq, 0.0,
                                       np.array([1.0]), np.array([0.5]), 0.25, 0.01)
    v1 = 0.5 + 0.01 * _oscillator(0.0, 1.0, 0.5)
    assert v[0] == pytest.approx(v1, rel=1e-15)
    assert q[0] == pytest.approx(1.0 + 0.01 * v1, rel=1e-15)
    assert D == pytest.approx(0.25 + 0.01 * 2 * ZETA * OMEGA * v1 ** 2, rel=1e-15)
