"""The closed chain's Lie-group RK4 (coopreach.carry.lie_rk4, and its twin in
coopreach/_native/carry.cpp): fourth order on a free flyer, the bar's drift, and the two
paths taking the same stages."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from coopreach import scenarios
from coopreach.carry.lie_rk4 import lie_rk4_step
from coopreach.sim import available
from coopreach.sim.carry_engine import _fastloop, compile_chain, run_chain
from coopreach.sim.integrators import rk4_step

MASS = 2.0
"""The free body's mass [kg]."""
INERTIA = np.diag([0.1, 0.2, 0.35])
"""Its inertia at the centre of mass [kg·m²]: three distinct principal moments, so a spin off
the principal axes tumbles (the angular velocity moves in the body frame)."""
V0 = np.array([0.3, -0.2, 0.1, 1.0, 2.0, 3.0])
"""Its start twist, body frame: linear [m/s] then angular [rad/s], the spin about no
principal axis."""
T_FINAL = 1.0
"""Duration of the order runs [s] (~0.6 turn at |ω| = 3.7 rad/s)."""
STEPS = (16, 32, 64)
"""Steps per second of the order runs: h = 62.5, 31.25, 15.6 ms, in the asymptotic range
(h |ω| ≤ 0.23) and with errors (1e-7 to 4e-5 m) far above the reference's."""
REFERENCE_STEPS = 1024
"""Steps per second of the reference run: its own error (16/1024)⁴ ≈ 2e-8 of the coarsest
run's, ≈ 1e-12 m, negligible against the 1e-7 m of the finest."""
ORDER4_RATIO = (12.0, 20.0)
"""Error ratio per halving of h of a fourth-order step: 2⁴ = 16 asymptotically (measured
16.0-16.1); the interval excludes third (8) and fifth (32) order, and the old step's 4.0."""
ORDER2_RATIO = (3.0, 5.0)
"""The same ratio for classical RK4 (sim.integrators.rk4_step) on this body: 2² = 4 (measured
4.00-4.02), the defect the Lie-group step fixes; it shows the measure tells them apart."""
STRAIGHT_LINE_ATOL = 1e-10
"""The reference run's centre of mass against the exact straight line p0 + ṗ0 t [m] (no force,
no gravity): its truncation error ≈ 1e-12 m plus round-off of ~1e3 steps."""
DRIFT_MAX = 1e-10
"""The issue's bound on the bar's constraint drift at 1 ms [m]: a fourth-order closed-chain
solver drifts 5.6e-12 m; measured 7.0e-12 (Python, 2 s) and 8.1e-12 m (compiled, 10 s) here,
6.8e-9 m (peaking at t = 0.11 s) with the old step."""
DRIFT_T_PYTHON = 2.0
"""The Python run of the drift test [s]: the old step's drift peaked at t = 0.11 s and the new
one's at 0.07 s; 2 s keeps the test fast (the compiled run covers the scenario's 10 s)."""
FREE_BODY_ATOL = 1e-13
"""The compiled free-body step against the Python one after 64 steps, on q and v [m, rad,
m/s, rad/s]: the same stages and Pinocchio calls, but J_log·v's 6-term rows may be summed in
another order by numpy's BLAS and by Eigen (≤ 1 ulp of |v| ~ 4 a stage, ≤ 1e-14 over 64
steps; measured 5.6e-17 on q, 0 on v)."""
ENGINE_ATOL = 1e-13
"""The engine's run against Python's lie_rk4_step with the engine's own acceleration, 100
steps of 1 ms, on q, v [rad, m, rad/s, m/s] and D [J]: bit for bit on the bar (measured: its
planar joint's 3x3 J_log·v sums alike); on the boxes the free flyer's 6x6 J_log·v may be
summed in another order by numpy's BLAS and by Eigen, ~1e-16 a stage, which the chain carries
without growth over 0.1 s (measured 1.7e-21 on the Pandas' box, 2.3e-16 on Talos's)."""

needs_engine = pytest.mark.skipif(
    not available() or not hasattr(_fastloop, "lie_rk4_free_body"),
    reason="the compiled engine (with the Lie-group closed-chain step) was not built")


@pytest.fixture(scope="module")
def free_body():
    """(model, data, q0): one rigid body on a free flyer, no gravity."""
    model = pin.Model()
    model.gravity.linear[:] = 0.0
    j = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "body")
    model.appendBodyToJoint(j, pin.Inertia(MASS, np.zeros(3), INERTIA), pin.SE3.Identity())
    q0 = pin.SE3ToXYZQUAT(pin.SE3(pin.exp3(np.array([0.2, -0.4, 0.3])),
                                  np.array([0.1, 0.2, -0.3])))
    return model, model.createData(), q0


def _python_run(free_body, n_per_s: int, step=lie_rk4_step):
    model, data, q0 = free_body
    f = lambda t, q, v: pin.aba(model, data, q, v, np.zeros(6))  # noqa: E731
    rate = lambda t, q, v: 0.0  # noqa: E731
    q, v, D, h = q0.copy(), V0.copy(), 0.0, 1.0 / n_per_s
    for i in range(int(round(T_FINAL * n_per_s))):
        if step is rk4_step:
            q, v, D = rk4_step(f, rate, lambda q, dq: pin.integrate(model, q, dq), i * h, q, v,
                               D, h)
        else:
            q, v, D = step(f, rate, model, i * h, q, v, D, h)
    return q, v


def _compiled_run(free_body, n_per_s: int):
    _, _, q0 = free_body
    return _fastloop.lie_rk4_free_body(MASS, np.zeros(3), INERTIA, np.zeros(3), q0, V0,
                                       1.0 / n_per_s, int(round(T_FINAL * n_per_s)))


def _ratios(run, reference):
    """Position errors [m] at STEPS against ``reference`` and their ratios per halving."""
    errors = [float(np.linalg.norm(run(n)[0][:3] - reference[:3])) for n in STEPS]
    return errors, [a / b for a, b in zip(errors, errors[1:], strict=False)]


@pytest.fixture(scope="module")
def reference(free_body):
    return _python_run(free_body, REFERENCE_STEPS)[0]


def test_reference_moves_the_centre_on_its_straight_line(free_body, reference):
    """No force: the centre moves at the start's world velocity R0 v0 (checks the reference)."""
    _, _, q0 = free_body
    M0 = pin.XYZQUATToSE3(q0)
    exact = M0.translation + M0.rotation @ V0[:3] * T_FINAL
    assert np.abs(reference[:3] - exact).max() <= STRAIGHT_LINE_ATOL


def test_python_step_is_fourth_order_on_a_tumbling_body(free_body, reference):
    errors, ratios = _ratios(lambda n: _python_run(free_body, n), reference)
    assert all(ORDER4_RATIO[0] <= r <= ORDER4_RATIO[1] for r in ratios), (errors, ratios)
    _, old = _ratios(lambda n: _python_run(free_body, n, rk4_step), reference)
    assert all(ORDER2_RATIO[0] <= r <= ORDER2_RATIO[1] for r in old), old


@needs_engine
def test_compiled_step_is_fourth_order_and_the_python_step(free_body, reference):
    errors, ratios = _ratios(lambda n: _compiled_run(free_body, n), reference)
    assert all(ORDER4_RATIO[0] <= r <= ORDER4_RATIO[1] for r in ratios), (errors, ratios)
    qc, vc = _compiled_run(free_body, STEPS[-1])
    qp, vp = _python_run(free_body, STEPS[-1])
    assert np.abs(qc - qp).max() <= FREE_BODY_ATOL
    assert np.abs(vc - vp).max() <= FREE_BODY_ATOL


@pytest.mark.parametrize("backend", ["python", pytest.param("compiled", marks=needs_engine)])
def test_bar_drift_at_1ms(backend):
    bar = scenarios.get("planar2-shoulders-carry")
    t_final = DRIFT_T_PYTHON if backend == "python" else None
    traj = bar.simulate(t_final=t_final, dt=1e-3, backend=backend)
    assert traj.info["backend"] == backend
    assert traj.metrics()["constraint_drift_max_m"] <= DRIFT_MAX


def engine_and_python_steps(sc, samples=10, per_sample=10, dt=1e-3):
    """The engine's run of carrying scenario ``sc`` (``samples`` samples of ``per_sample``
    steps of ``dt`` [s]) and, sample by sample, ``(j, q, v, D)`` of Python's lie_rk4_step on
    the engine's own acceleration and dissipation rate from the same start."""
    chain, q0 = sc.chain_and_start
    loop = sc.closed_loop()
    run = run_chain(compile_chain(chain, loop), q0, np.zeros(chain.nv), dt, per_sample,
                    samples + 1)
    fast = compile_chain(chain, loop)
    q, v, D, t = q0.copy(), np.zeros(chain.nv), 0.0, 0.0
    steps = []
    for j in range(1, samples + 1):
        for _ in range(per_sample):
            q, v, D = lie_rk4_step(lambda t, q, v: fast.acceleration(q, v)[0],
                                   lambda t, q, v: fast.rate(), chain.model, t, q, v, D, dt)
            t += dt
        steps.append((j, q, v, D))
    return run, steps


@needs_engine
@pytest.mark.parametrize("name", scenarios.names("carry"))
def test_the_engine_takes_the_python_steps(name):
    """Python's lie_rk4_step on the engine's acceleration and rate gives the engine's run."""
    run, steps = engine_and_python_steps(scenarios.get(name))
    for j, q, v, D in steps:
        if name == "planar2-shoulders-carry":
            np.testing.assert_array_equal(run["Q"][j], q)
            np.testing.assert_array_equal(run["V"][j], v)
            assert run["D"][j] == D
        else:
            assert np.abs(run["Q"][j] - q).max() <= ENGINE_ATOL
            assert np.abs(run["V"][j] - v).max() <= ENGINE_ATOL
            assert abs(run["D"][j] - D) <= ENGINE_ATOL
