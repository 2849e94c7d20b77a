"""The contract every term keeps, as checks that take any Term on any DualArm.

The checks of :func:`coopreach.testing.check_term` (and of the project's own tests, through
``tests/term_contract.py``). Each raises :class:`AssertionError` naming what fails:

1. torque = conservative + dissipative + feedforward + delayed, and add_torque adds exactly
   that;
2. conservative = −∂(storage)/∂q, by central differences through pin.integrate;
3. dissipation ≥ 0 and = −wᵀ (dissipative + delayed) − storage_time_rate + supply,
   w = v − v_ref (the storage's velocity);
4. storage_samples equals storage at each sample (terms without delays: a delayed term's
   storage reads the run's past, which samples do not hold; tests/test_delays.py checks
   it along runs);
5. a term with primitives: the compiled engine's torque and dissipation rate equal the
   Python term's;
6. along a short run of the plant with this term (plus light joint damping), the storage
   V(t) + ∫ dissipation = V(0) to integration accuracy; a delayed term's run starts at rest
   with joint springs that set the arms moving (+ ∫ supply), and every run must move.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..closed_loop import ClosedLoop
from ..sim import available, compile_loop, simulate
from ..terms import GravityCompensation, JointDamping, JointSpring, Samples, Term

FD_STEP = 1e-6
"""Central-difference step along each tangent direction [rad]."""
FD_ATOL = 2e-7
"""Central differences err by h²/6 · V''' (~1e-12 · 1e3 for O(100) stiffness over O(1) m)
plus round-off eps·V/h ~ 2e-16 · 100 J / 1e-6 = 2e-8: 2e-7 is ten times that."""
ROUNDOFF = 1e-10
"""Sums of a few O(100) products: double round-off is ~1e-13; 1e-10 leaves margin for the
gravity terms of a 7-DOF arm (O(50) N·m)."""
COMPILED_ATOL = 1e-12
"""Compiled and Python evaluations differ by summation order only (measured ≤ 4e-15)."""
ENERGY_RTOL = 1e-9
"""Power-balance residual relative to the storage's scale, DOP853 at rtol 1e-10 (the loops'
own residuals measure ≤ 2.2e-12 of V(0))."""
RUN_T = 0.5
"""Duration of the power-balance run [s]."""


def random_state(system, rng, t=0.7):
    """A random (t, q, v) within joint bounds, q clipped to ±1.2 rad plus noise.

    Pinocchio's random configuration draws from a generator of its own, shared by every
    caller: it is seeded from ``rng`` first, so a check's states depend on its seed only (not
    on which tests ran before it in the process).
    """
    pin.seed(int(rng.integers(0, 2**31 - 1)))
    q = pin.randomConfiguration(system.model, -np.ones(system.nq), np.ones(system.nq))
    q = np.clip(q, -1.2, 1.2) + 0.1 * rng.standard_normal(system.nq)
    v = rng.uniform(-1.0, 1.0, system.nv)
    return t, q, v


PAST_STEP = 1e-3
"""Step of the synthetic past a delayed term reads [s]."""


def synthetic_past(system, t_end=0.7, seed=7):
    """A smooth past q(t) = q_c + A sin(ω t + φ) (q, v, a exact) up to t_end [s]."""
    rng = np.random.default_rng(seed)
    qc = rng.uniform(-0.5, 0.5, system.nq)
    A = rng.uniform(0.05, 0.3, system.nq)
    w = rng.uniform(1.0, 4.0, system.nq)
    ph = rng.uniform(0, 2 * np.pi, system.nq)
    ts = np.arange(0.0, t_end + PAST_STEP / 2, PAST_STEP)
    return [(t, qc + A * np.sin(w * t + ph), A * w * np.cos(w * t + ph),
             -A * w * w * np.sin(w * t + ph)) for t in ts]


def loop_of(system, term, fast=None):
    """A loop of ``term`` alone; a delayed term gets the synthetic past (also in ``fast``)."""
    loop = ClosedLoop(system, [term], enforce_theorem=False)
    if loop.has_delays:
        past = synthetic_past(system)
        loop.start_history(past[0][1], past[0][2])
        if fast is not None:
            fast.start_history(past[0][1], past[0][2], 3)
        for t, q, v, a in past:
            loop.record(t, q, v, a)
            if fast is not None:
                fast.record(t, q, v, a)
    return loop


def check_split(system, term, rng):
    """1. torque = the sum of its parts, and add_torque adds exactly that."""
    loop = loop_of(system, term)
    for _ in range(5):
        t, q, v = random_state(system, rng)
        s = loop.state(t, q, v, everything=True)
        parts = (term.conservative(s) + term.dissipative(s) + term.feedforward(s)
                 + term.delayed(s))
        np.testing.assert_allclose(term.torque(s), parts, rtol=0, atol=ROUNDOFF)
        tau = np.zeros(system.nv)
        term.add_torque(s, tau)
        np.testing.assert_allclose(tau, parts, rtol=0, atol=ROUNDOFF)
        assert tau.shape == (system.nv,) and np.all(np.isfinite(tau))


def check_gradient(system, term, rng):
    """2. conservative = −∂(storage)/∂q by central differences (:data:`FD_STEP`)."""
    loop = loop_of(system, term)
    for _ in range(5):
        t, q, v = random_state(system, rng)
        s = loop.state(t, q, v, everything=True)
        grad = np.empty(system.nv)
        for i in range(system.nv):
            dq = np.zeros(system.nv)
            dq[i] = FD_STEP
            up = term.storage(loop.state(t, pin.integrate(system.model, q, dq), v, True))
            down = term.storage(loop.state(t, pin.integrate(system.model, q, -dq), v, True))
            grad[i] = (up - down) / (2 * FD_STEP)
        np.testing.assert_allclose(term.conservative(s), -grad, rtol=0,
                                   atol=FD_ATOL * max(1.0, float(np.abs(grad).max())))


def check_dissipation(system, term, rng):
    """3. dissipation ≥ 0 and equal to its power balance."""
    loop = loop_of(system, term)
    for _ in range(5):
        t, q, v = random_state(system, rng)
        s = loop.state(t, q, v, everything=True)
        w = v.copy()
        for side in (0, 1):
            v_ref = term.reference_velocity(side, t)
            if v_ref is not None:
                w[system.v_slices[side]] -= v_ref
        d = term.dissipation(s)
        assert d >= 0.0
        balance = (-float(w @ (term.dissipative(s) + term.delayed(s)))
                   - term.storage_time_rate(s) + term.supply(s))
        assert abs(d - balance) <= ROUNDOFF * max(1.0, abs(d))


def check_samples(system, term, rng):
    """4. storage_samples equals storage at each sample."""
    if term.delays():
        return
    loop = loop_of(system, term)
    states = [random_state(system, rng) for _ in range(4)]
    t = np.array([s[0] for s in states])
    Q = np.array([s[1] for s in states])
    V = np.array([s[2] for s in states])
    X = [np.array([system.end_points(q)[i] for q in Q]) for i in (0, 1)]
    samples = Samples(t, Q, V, (X[0], X[1]), system,
                      lambda j: loop.state(float(t[j]), Q[j], V[j], everything=True))
    one_by_one = [term.storage(samples.state(j)) for j in range(len(t))]
    np.testing.assert_allclose(term.storage_samples(samples), one_by_one, rtol=1e-12,
                               atol=1e-12)


def check_compiled(system, term, rng):
    """True if the term compiled (and agreed), False if it has no compiled form.

    A term whose primitives only the closed-chain engine runs (the carrying terms) is checked
    on that engine (tests/test_carry_compiled.py), not on the free arms'.
    """
    prims = term.primitives(system)
    if prims is None or not available() or any(p.closed_chain_only
                                                for p in prims):
        return False
    fast = compile_loop(ClosedLoop(system, [term], enforce_theorem=False))
    assert fast is not None
    loop = loop_of(system, term, fast)
    for _ in range(5):
        t, q, v = random_state(system, rng)
        np.testing.assert_allclose(fast.torques_at(t, q, v), loop.torques(t, q, v), rtol=0,
                                   atol=COMPILED_ATOL * max(1.0, float(np.abs(q).max())) * 1e2)
        rate = loop.dissipation_rate(t, q, v)
        assert abs(fast.rate(v) - rate) <= COMPILED_ATOL * max(1.0, abs(rate)) * 1e2
    return True


def check_power_balance(system, term, rng):
    """6. V(t) + ∫ dissipation = V(0) along a short run, per backend; the residuals."""
    n = (system.left.nv, system.right.nv)
    # light damping on the arms whose storage velocity is v (a tracking arm's is v − v_d,
    # against which plain joint damping is not dissipative)
    damping = [JointDamping(i, 0.2 * np.eye(n[i])) for i in (0, 1)
               if term.reference_velocity(i, 0.0) is None]
    # a tracking arm in space needs its gravity compensated (the term's own condition)
    gravity = [GravityCompensation(i) for i in (0, 1) if not system.planar
               and term.reference_velocity(i, 0.0) is not None]
    _, q0, v0 = random_state(system, rng, t=0.0)
    q0 = np.clip(q0, -0.8, 0.8)
    # a delayed term's balance is checked from rest (below); joint springs towards q = 0 set
    # the arms moving, which a damper or a wave channel alone would not
    M = np.diag(system.mass_matrix(q0))
    springs = [JointSpring(i, np.diag(DELAYED_OMEGA**2 * M[system.v_slices[i]]),
                           np.zeros(n[i])) for i in (0, 1) if term.delays()]
    loop = ClosedLoop(system, [*gravity, *damping, *springs, term], enforce_theorem=False)
    # a term with a supply (a miscalibrated camera's skew stiffness) may leave its damping
    # hypothesis open: its run checks the balance with the supply, not a decreasing storage
    supplies = type(term).supply is not Term.supply
    assert loop.proof_applies or supplies, loop.proof_note
    backends = ["python"] + (["compiled"] if check_compiled(system, term, rng) else [])
    out = {}
    for backend in backends:
        if term.delays() or supplies:
            out[backend] = check_delayed_balance(loop, q0, 0.3 * v0, backend)
            continue
        traj = simulate(loop, q0, 0.3 * v0, RUN_T, backend=backend, dt_out=0.05)
        assert_moves(traj)
        scale = max(1.0, float(np.abs(traj.storage).max()))
        residual = float(np.abs(traj.power_balance_residual()).max())
        assert residual <= ENERGY_RTOL * scale, (backend, residual, scale)
        assert float(np.diff(traj.storage).max()) <= ENERGY_RTOL * scale
        out[backend] = residual / scale
    return out


DELAYED_OMEGA = 2 * np.pi
"""Natural frequency [rad/s] of the joint springs (stiffness ω² M_jj at the start) that pull
the arms from their start towards q = 0 in a delayed term's run: 1 Hz, slow against the
delays (1/T ≥ 14 Hz) and the light links of the redundant arm alike."""
DELAYED_RUN_T = 0.2
"""Duration of a delayed term's run [s]: three of the longest example delay (70 ms), so the
term's window storage reads a past the run wrote; the Python path's delayed DOP853 restarts
at about a thousand delay breakpoints per simulated second (about 1 ms per evaluation)."""
MOVED = 1e-2
"""Smallest peak joint speed [rad/s] of a balance run: a run that does not move checks
nothing."""


def assert_moves(traj):
    """Assert that some joint of ``traj`` reaches MOVED."""
    peak = max(np.abs(traj.v_left).max(), np.abs(traj.v_right).max())
    assert peak >= MOVED, f"the balance run does not move (peak joint speed {peak:.3g} rad/s)"

DELAYED_RTOL = 1e-4
"""A delayed term's balance V + ∫dissipation − V(0) = ∫supply, relative to V. The past is
interpolated to fourth order (cubic Hermite) over steps up to the smallest delay (30 ms
here): error h⁴/384 · v⁽⁴⁾ ≈ 2e-9 · 1e4 for the redundant arm's light last links; the
supply and the compiled path's window storage are integrated from the 5 ms samples by
Simpson's rule (≈ 6e-10 · f⁽⁴⁾). Measured ≤ 6.5e-6 (planar 4-link, delayed damper, compiled;
2026-12-23, with the joint springs that set the arms moving)."""


WAVE_STEP = 2.5e-4
"""The wave channel's RK4 step [s] unless its damping asks for less (:func:`wave_step`)."""
RK4_STABLE = 2.78
"""RK4 is stable for h·λ up to 2.78 on the negative real axis."""


def wave_step(loop, q0):
    """RK4 step [s] for a loop with a wave channel.

    WAVE_STEP, or half RK4's stability limit for the fastest damped mode, the largest
    eigenvalue of M(q0)⁻¹ (b + joint damping) of either arm (the redundant arm's light links:
    1.2e4 1/s, so 1e-4 s), as a divisor of 1 ms.
    """
    system = loop.system
    M = system.mass_matrix(q0)
    rates = []
    for i, sl in enumerate(system.v_slices):
        B = sum(t.Kd for t in loop.terms if isinstance(t, JointDamping) and t.side == i)
        B = B + sum((t.K_left, t.K_right)[i] for t in loop.terms
                    if t.signals_size)
        rates.append(np.linalg.eigvals(np.linalg.solve(M[sl, sl], B)).real.max())
    h = min(WAVE_STEP, 0.5 * RK4_STABLE / max(rates))
    return 1e-3 / np.ceil(1e-3 / h)  # divides the samples' 1 ms and 5 ms


def check_delayed_balance(loop, q0, v0, backend):
    """V(t) + ∫dissipation − V(0) − ∫supply ≈ 0 along a run at 5 ms output.

    DOP853: the redundant arm's last links are too light for a fixed 1 ms step under a
    delayed damper.
    """
    # from rest, as SPEC §6.1 assumes (a wave channel would otherwise start with a step);
    # a wave channel runs fixed-step, 0.25 ms for the redundant arm's light last links
    waves = any(t.signals_size for t in loop.terms)
    kw = dict(method="rk4", dt=wave_step(loop, q0)) if waves else {}
    # an undelayed supply (a camera's skew stiffness on the redundant arm's light links)
    # varies faster: its Simpson quadrature needs 1 ms samples (5 ms: 1e-3 of V, measured)
    delayed = any(t.delays() for t in loop.terms)
    dt_out = 5e-3 if delayed else 1e-3
    duration = DELAYED_RUN_T if delayed else RUN_T
    traj = simulate(loop, q0, 0.0 * v0, duration, backend=backend, dt_out=dt_out, **kw)
    assert_moves(traj)
    scale = max(1.0, float(np.abs(traj.storage).max()))
    residual = traj.info["power_balance_with_supply_max_J"]
    assert residual <= DELAYED_RTOL * scale, (backend, residual, scale)
    return residual / scale


def check_term_on(system, term, seed=0):
    """Every check above; returns the power-balance residuals (relative) per backend."""
    rng = np.random.default_rng(seed)
    check_split(system, term, rng)
    check_gradient(system, term, rng)
    check_dissipation(system, term, rng)
    check_samples(system, term, rng)
    return check_power_balance(system, term, rng)
