"""The closed chain on the compiled engine (coopreach.sim.carry_engine, coopreach/_native/carry.cpp)
against the Python path: the carrying terms' compiled forms, the constraint dynamics, whole
runs and their audit, the fall-back and the bad-input errors."""

from __future__ import annotations

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.carry import HandOrientation, Squeeze
from coopreach.closed_loop import ClosedLoop
from coopreach.exceptions import CoopreachError, OptionError, SimulationDiverged
from coopreach.sim import available, simulate_carry, why_not_compiled
from coopreach.sim.carry_engine import compile_chain, why_not_chain_compiled
from coopreach.terms import CouplingDamper, CouplingSpring, JointCoulombFriction

pytestmark = pytest.mark.skipif(not available(), reason="the compiled engine was not built")

SCENARIOS = tuple(scenarios.names("carry"))  # the bar, the Pandas' box, Talos's box
TERM_ATOL = 1e-12
"""Compiled against Python torques [N·m] and rates [W] of one evaluation, relative to
max(1, scale): the same formulas, summed in another order (blocks summed before the
Jacobian products) and with the Jacobians of the chain's model instead of the arms' (the
same joint recursion); measured ≤ 2e-15."""
DYNAMICS_ATOL = 1e-11
"""Compiled against Python a [m/s², rad/s²] and λ [N, N·m] of one constraint-dynamics call,
relative to max(1, scale): both call Pinocchio's constraintDynamics with the same settings
(its proximal iterations restart from λ = 0 at every call, so they run the same arithmetic);
only the torque's round-off (TERM_ATOL) enters, amplified by the Delassus solve
(condition ~1e3 with μ = 1e-8). Measured ≤ 2e-13."""
RUN_RTOL = 1e-10
"""Compiled against Python runs: largest difference of q, v, hand forces, storage,
dissipated energy, object centre and squeeze relative to max(1, the quantity's largest
magnitude), over 0.5 s (500 RK4 steps). The engine takes the same stages in the same order
(test_the_engine_is_simulate_carrys_loop: bitwise), so only the per-evaluation round-off of
the torques (≤ 2e-15) differs, and the run amplifies it: measured ≤ 1e-14 relative for the
bare carries, and up to 1.2e-14 rad in q, 2.3e-13 N in the hand forces with a coupling spring
on top (8e-13 rad, 5e-11 N with the old second-order step), where perturbing q0 by 1e-15 rad
changes a run as much (the difference lies along the constraint drift, which the Baumgarte
correction then pulls back)."""
DRIFT_ATOL = 1e-11
"""Drift [m, rad] of both paths (the drift itself ≤ 1e-11 m): it moves with the q difference
along the constraint, ≤ RUN_RTOL × 1 m; measured ≤ 2.4e-16 bare, 1.7e-14 with the spring."""
POWER_ATOL = 1e-10
"""Constraint power λᵀ J_c v [W] of both paths: λ O(10) N times the difference of J_c v,
which follows the drift's rate (≤ DRIFT_ATOL × 40 /s Baumgarte); measured ≤ 1.2e-14 bare,
7.5e-13 with the spring."""
ENERGY_RTOL = 1e-7
"""The compiled run's energy balance relative to max(1, V) (test_carry.py's bound: RK4 at 1 ms
on the fastest mode)."""
STORAGE_RISE = 1e-10
"""Largest storage increase between samples [J] (test_carry.py's bound)."""
DRIFT_MAX = 1e-6
"""The constraint drift bound of the issue [m]."""
CONSTRAINT_POWER_MAX = 1e-5
"""|λᵀ J_c v| bound along a run [W] (test_carry.py's)."""


@pytest.fixture(scope="module", params=SCENARIOS)
def scenario(request):
    return scenarios.get(request.param)


def _random_chain_state(chain, q0, rng):
    """Arms at random near the grasp, object where it was, random velocities."""
    q = q0.copy()
    q[: chain.nq_arms] += 0.3 * rng.standard_normal(chain.nq_arms)
    return q, rng.uniform(-1.0, 1.0, chain.nv)


def test_every_carrying_term_compiles_and_agrees(scenario):
    """Each term of the carrying loop alone, and the whole loop: the engine's torque and
    dissipation rate equal the Python term's at random states."""
    chain, q0 = scenario.chain_and_start
    loop = scenario.closed_loop()
    assert why_not_chain_compiled(chain, loop) is None
    rng = np.random.default_rng(3)
    loops = [loop] + [ClosedLoop(loop.system, [t], enforce_theorem=False) for t in loop.terms]
    for lp in loops:
        fast = compile_chain(chain, lp)
        for _ in range(4):
            q, v = _random_chain_state(chain, q0, rng)
            qa, va = q[: chain.nq_arms], v[: chain.nv_arms]
            tau = lp.torques(0.0, qa, va)
            got = fast.torques(q, v)
            np.testing.assert_allclose(got, tau, rtol=0,
                                       atol=TERM_ATOL * max(1.0, float(np.abs(tau).max())))
            rate = lp.dissipation_rate(0.0, qa, va)
            assert abs(fast.rate() - rate) <= TERM_ATOL * max(1.0, abs(rate)), lp.terms


def test_constraint_dynamics_agrees(scenario):
    """One call: a and λ of the engine equal ClosedChain.acceleration's."""
    chain, q0 = scenario.chain_and_start
    loop = scenario.closed_loop()
    fast = compile_chain(chain, loop)
    rng = np.random.default_rng(5)
    for _ in range(4):
        q, v = _random_chain_state(chain, q0, rng)
        tau = loop.torques(0.0, q[: chain.nq_arms], v[: chain.nv_arms])
        a_py = chain.acceleration(q, v, tau)
        a, lam, iters = fast.acceleration(q, v)
        assert 1 <= iters <= chain.prox.max_iter
        np.testing.assert_allclose(a, a_py, rtol=0,
                                   atol=DYNAMICS_ATOL * max(1.0, float(np.abs(a_py).max())))
        np.testing.assert_allclose(lam, chain.lam, rtol=0,
                                   atol=DYNAMICS_ATOL * max(1.0, float(np.abs(chain.lam).max())))


def _agree(py, cc):
    for name in ("q", "v", "hand_forces", "storage", "dissipated", "x_object", "squeeze"):
        x, y = getattr(py, name), getattr(cc, name)
        scale = max(1.0, float(np.abs(x).max()))
        assert float(np.abs(x - y).max()) <= RUN_RTOL * scale, name
    for name in ("drift_m", "drift_rad"):
        assert float(np.abs(getattr(py, name) - getattr(cc, name)).max()) <= DRIFT_ATOL, name
    assert float(np.abs(py.constraint_power - cc.constraint_power).max()) <= POWER_ATOL
    np.testing.assert_array_equal(py.t, cc.t)
    np.testing.assert_array_equal(py.x_d, cc.x_d)
    assert py.squeeze_command == cc.squeeze_command


def test_compiled_run_agrees_with_the_python_run(scenario):
    """0.5 s of both paths: the trajectory and every audited quantity."""
    py = scenario.simulate(t_final=0.5, backend="python")
    cc = scenario.simulate(t_final=0.5)  # auto: compiled
    assert py.info["backend"] == "python" and cc.info["backend"] == "compiled"
    assert "compiled_fallback" not in py.info
    _agree(py, cc)
    mp, mc = py.metrics(), cc.metrics()
    assert mp.keys() == mc.keys()


@pytest.mark.parametrize("coupling", ["spring", "damper"])
def test_a_synchronisation_coupling_on_top_compiles_and_agrees(coupling):
    """SPEC §3.2's couplings (linear joint blocks) on the carrying arms run compiled too."""
    bar = scenarios.get("planar2-shoulders-carry")
    n = bar.system.left.nv
    S, K = -np.ones(n), 2.0 * np.eye(n)
    term = (CouplingSpring(S, K, K.copy()) if coupling == "spring"
            else CouplingDamper(S, 0.3 * K, 0.3 * K))
    py = bar.simulate(t_final=0.5, extra=[term], backend="python")
    cc = bar.simulate(t_final=0.5, extra=[term], backend="compiled")
    _agree(py, cc)


def test_the_engine_is_simulate_carrys_loop():
    """Python's lie_rk4_step with the engine's acceleration and rate, sample by sample, gives
    the compiled run bit for bit: the C++ loop takes the same stages, integrate and dDifference
    calls and dissipation sums (so every difference from the Python run is the torques'
    round-off; tests/test_carry_lie_rk4.py covers the boxes)."""
    from test_carry_lie_rk4 import engine_and_python_steps

    run, steps = engine_and_python_steps(scenarios.get("planar2-shoulders-carry"))
    for j, q, v, D in steps:
        np.testing.assert_array_equal(run["Q"][j], q)
        np.testing.assert_array_equal(run["V"][j], v)
        assert run["D"][j] == D


def test_compiled_run_keeps_the_constraints_and_the_energy_balance(scenario):
    """2 s on the engine: drift, energy balance, storage never rising, constraint power."""
    traj = scenario.simulate(t_final=2.0, backend="compiled")
    m = traj.metrics()
    assert m["constraint_drift_max_m"] <= DRIFT_MAX
    assert m["energy_balance_residual_over_V"] <= ENERGY_RTOL
    assert float(np.diff(traj.storage).max()) <= STORAGE_RISE
    assert m["constraint_power_max_W"] <= CONSTRAINT_POWER_MAX
    assert traj.object_error()[-1] < 0.5 * traj.object_error()[0]


def test_progress_chunks_do_not_change_the_run():
    """With progress the engine runs in chunks; the samples are the same (the dissipation
    integral restarts per chunk: round-off 1e-15 of D)."""
    bar = scenarios.get("planar2-shoulders-carry")
    seen = []
    a = bar.simulate(t_final=0.5, backend="compiled")
    b = bar.simulate(t_final=0.5, backend="compiled", progress=seen.append)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.v, b.v)
    np.testing.assert_allclose(b.dissipated, a.dissipated, rtol=0, atol=1e-14)
    assert len(seen) >= 10 and seen[-1] == pytest.approx(0.5)


def test_a_term_without_a_chain_form_falls_back_with_its_reason():
    bar = scenarios.get("planar2-shoulders-carry")
    friction = JointCoulombFriction.create(bar.system, 0, np.full(bar.system.left.nv, 0.01))
    chain, q0 = bar.chain_and_start
    loop = bar.closed_loop(extra=[friction])
    why = why_not_chain_compiled(chain, loop)
    assert why is not None and "JointTanhBlock" in why and friction.kind in why
    assert compile_chain(chain, loop) is None
    traj = simulate_carry(chain, loop, q0, np.zeros(chain.nv), 0.02)
    assert traj.info["backend"] == "python" and traj.info["compiled_fallback"] == why
    with pytest.raises(OptionError, match="JointTanhBlock"):
        simulate_carry(chain, loop, q0, np.zeros(chain.nv), 0.02, backend="compiled")
    with pytest.raises(OptionError, match="backend"):
        simulate_carry(chain, loop, q0, np.zeros(chain.nv), 0.02, backend="fast")


def test_the_free_arms_engine_refuses_the_carrying_terms():
    """Their primitives act on hands of a closed chain: the free arms' engine says so, and a
    reaching run of them takes the Python path."""
    system = scenarios.get("panda-pair-carry").system
    for term in (Squeeze(5.0), HandOrientation.example(system)):
        why = why_not_compiled(ClosedLoop(system, [term], enforce_theorem=False))
        assert why is not None and "closed chain only" in why


@pytest.mark.filterwarnings("ignore:overflow encountered")
def test_divergence_is_reported_alike():
    """A step far too long for the gains: both paths raise at the same sample, with the last
    finite sample as the last state (its values, ~1e117, are round-off grown unbounded)."""
    bar = scenarios.get("planar2-shoulders-carry")
    errors = []
    for backend in ("python", "compiled"):
        with pytest.raises(SimulationDiverged) as err:
            bar.simulate(t_final=5.0, dt=0.1, dt_out=0.1, backend=backend)
        errors.append(err.value)
    assert errors[0].t == errors[1].t == pytest.approx(0.5)
    for err in errors:
        assert all(np.all(np.isfinite(x)) for x in err.last_state)


def test_bad_input_raises_coopreach_errors_not_a_crash():
    bar = scenarios.get("planar2-shoulders-carry")
    chain, q0 = bar.chain_and_start
    loop = bar.closed_loop()
    with pytest.raises(CoopreachError):
        simulate_carry(chain, loop, q0[:-1], np.zeros(chain.nv), 0.1, backend="compiled")
    with pytest.raises(CoopreachError):
        simulate_carry(chain, loop, q0, np.zeros(chain.nv + 1), 0.1, backend="compiled")
    with pytest.raises(CoopreachError):
        simulate_carry(chain, loop, q0, np.zeros(chain.nv), -1.0, backend="compiled")
    fast = compile_chain(chain, loop)  # the engine itself checks sizes too (no crash)
    with pytest.raises(ValueError, match="nq"):
        fast.run(q0[:-1], np.zeros(chain.nv), 1e-3, 1, 2)
    with pytest.raises(ValueError, match="nq"):
        fast.acceleration(q0, np.zeros(chain.nv - 1))
    with pytest.raises(ValueError, match="hand block"):
        fast.set_hands(np.zeros((3, 3)), np.zeros((4, 4)), np.zeros(4))
    with pytest.raises(ValueError, match="dt"):
        fast.run(q0, np.zeros(chain.nv), 0.0, 1, 2)


@pytest.mark.parametrize("backend", ["compiled", "python"])
def test_a_carrying_run_has_a_budget(backend):
    """Samples and RK4 evaluations are refused before the run starts, and the wall time stops
    it while it goes, on both paths (before: t_final = 1e300 overflowed the engine's int,
    and the Python loop ran without a wall-time bound)."""
    import time

    from coopreach.exceptions import BudgetExceeded
    sc = scenarios.get("planar2-shoulders-carry")
    with pytest.raises(BudgetExceeded, match=r"needs 1e\+302 output samples"):  # not 302 digits
        sc.simulate(t_final=1e300, backend=backend)
    with pytest.raises(BudgetExceeded, match="8000 evaluations"):  # 4 stages x 2000 steps
        sc.simulate(t_final=2.0, backend=backend, max_evaluations=100)
    started = time.perf_counter()
    with pytest.raises(BudgetExceeded, match="wall time"):
        sc.simulate(t_final=600.0, backend=backend, max_wall_s=0.2)
    # stops within a sample (Python) or a chunk of 1/50 of the run (compiled: 12 s
    # simulated, ~0.2 s of engine time); 5 s bounds it on a busy 2-core machine
    assert time.perf_counter() - started < 5.0
