"""The closed loop τ_i = u_i + τ̄_i (SPEC §3): torques, the storage theorem, seed 000's reach.

The storage theorem (SPEC §3.3): along every trajectory of every primary law with every
coupling, dV/dt = −(Σ vᵀK_d v + ėᵀD_cė), so V never increases and
V(t) + ∫dissipation − V(0) = 0. It is checked pointwise (a central difference of V along the
flow) and along simulated runs, where the residual is the integration error.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from hypothesis import given, settings
from reference.planar import fk, jacobian
from report_table import print_table
from strategies import joint_states

from coopreach import (
    ClosedLoop,
    DimensionError,
    GainError,
    JointRegulation,
    JointTracking,
    TaskSpaceReaching,
    make_coupling,
    no_coupling,
    reaching_loop,
    scenarios,
    simulate,
)
from coopreach.model.planar import PLANAR_ARMS

ENERGY_RTOL = 1e-9
"""Bound on the storage increase between samples and on the power-balance residual, relative
to V(0), for DOP853 at rtol 1e-10: the largest measured ratio over every law × coupling ×
pair below is 2.2e-12 (and ~8e-11 over the scenario runs of test_scenarios.py); 1e-9 leaves
a margin of ≥ 10 over both."""
SIM_RTOL = 1e-10
"""Tolerance of the runs (the brief's and simulate's default)."""

ROUNDOFF = dict(rtol=1e-11, atol=1e-11)
"""Torques are sums of products of O(100) numbers (K_p ≤ 40, ‖q‖ ≤ 2π): ~1e-13 relative."""


# ---- the systems and the loops of the theorem test ---------------------------------------------
PAIRS = {
    "2linkA": dict(
        scenario="planar2-shared-base", t_final=3.0, x_d=[0.3, 0.0],
        Kp_task=np.diag([40.0, 40.0]), Kd=np.diag([4.0, 1.0]), Kp_joint=np.diag([20.0, 5.0]),
        q0_left=np.radians([-90.0, 0.0]), q0_right=np.radians([80.0, 0.0]),
        v0_left=np.array([-0.3, 0.8]), v0_right=np.array([0.5, -1.0]),
        amp=np.array([0.3, 0.2])),
    # 1.5 s only: the light distal links (7e-5 kg·m² at joint 4) make ~10^4 evaluations/s.
    "4link": dict(
        scenario="planar4-shoulders", t_final=1.5, x_d=[0.45, 0.0],
        Kp_task=100.0 * np.eye(2), Kd=np.diag([1.5, 0.6, 0.05, 0.01]),
        Kp_joint=np.diag([20.0, 5.0, 0.5, 0.1]),
        q0_left=-np.radians([100.0, -110.0, -10.0, -20.0]),
        q0_right=np.radians([120.0, -120.0, -15.0, -15.0]),
        v0_left=np.array([-0.3, 0.8, 0.5, 1.0]), v0_right=np.array([0.5, -1.0, 1.0, -2.0]),
        amp=np.array([0.3, 0.2, 0.2, 0.2])),
}
"""The planar pairs, their gains and start states (at speed, so that every term works)."""

COUPLING_CASES = {"none": ("none", -1.0), "spring+I": ("spring", 1.0),
                  "spring-I": ("spring", -1.0), "velocity": ("velocity", -1.0),
                  "output": ("output", -1.0)}
"""Coupling label -> (kind, S). Dampers use the mirror S = −I (the decks' design)."""
LAWS = ("task", "regulation", "tracking")
OMEGA = 2.0
"""Angular frequency of the tracking reference [rad/s]."""

_SYSTEMS: dict[str, object] = {}


def _system(pair):
    if pair not in _SYSTEMS:
        _SYSTEMS[pair] = scenarios.get(PAIRS[pair]["scenario"]).system
    return _SYSTEMS[pair]


def _sine_reference(center, amp, omega, S=1.0):
    """t -> S (q_d, q̇_d, q̈_d) with q_d = center + amp sin(ω t)."""
    center, amp = np.asarray(center, float), np.asarray(amp, float)

    def ref(t):
        s, c = np.sin(omega * t), np.cos(omega * t)
        return S * (center + amp * s), S * (amp * omega * c), S * (-amp * omega ** 2 * s)

    return ref


def build_loop(pair, law, coupling):
    """The closed loop of ``law`` on both arms of ``pair`` with ``coupling``, and (q0, v0).

    Tracking references are mirror-consistent, q_dL(t) = S q_dR(t), which the coupling proof
    needs (otherwise the coupling does work on the reference: (v_dL − S v_dR)ᵀ τ̄ ≠ 0).
    """
    P, system = PAIRS[pair], _system(pair)
    n, k = system.left.nv, system.task_dim
    kind, S = COUPLING_CASES[coupling]
    if law == "task":
        laws = [TaskSpaceReaching.create(P["Kp_task"], P["Kd"], P["x_d"], n, k) for _ in "LR"]
    elif law == "regulation":
        laws = [JointRegulation.create(P["Kp_joint"], P["Kd"], 0.5 * P[f"q0_{side}"], n)
                for side in ("left", "right")]
    else:
        laws = [JointTracking.create(P["Kp_joint"], P["Kd"],
                                     _sine_reference(P["q0_right"], P["amp"], OMEGA, s), n)
                for s in (S, 1.0)]
    cpl = make_coupling(kind, laws[0], laws[1], 0.5, None, S, 5.0)
    q0 = system.join(P["q0_left"], P["q0_right"], "q")
    v0 = system.join(P["v0_left"], P["v0_right"], "v")
    return ClosedLoop.from_laws(system, laws[0], laws[1], cpl), q0, v0


@pytest.fixture(scope="module")
def report(request):
    """Collects the measured figures and prints them as a table after the module."""
    rows: list[str] = []
    yield rows
    print_table(request, "test_closed_loop.py: measured figures (DOP853, rtol 1e-10)", rows)


def _backends(law):
    # joint tracking is not compiled: simulate runs it in Python whatever the backend
    if law == "tracking":
        return ["python"]
    from coopreach.sim import available

    return ["python", "compiled"] if available() else ["python"]


CASES = [pytest.param(p, law, c, b, id=f"{p}-{law}-{c}-{b}")
         for p in PAIRS for law in LAWS for c in COUPLING_CASES for b in _backends(law)]
"""Each case takes 0.05-2 s (4-link tracking: crba + Coriolis matrix at every evaluation)."""


@pytest.mark.parametrize("pair, law, coupling, backend", CASES)
def test_storage_never_increases_and_power_balances(pair, law, coupling, backend, report,
                                                    record_property):
    """V never increases (up to integration error) and V(t) + ∫dissipation − V(0) ≈ 0.

    Both bounds: 1e-9 V(0) (ENERGY_RTOL). Measured (DOP853, rtol 1e-10): the storage
    decreases between every pair of samples (largest difference < 0), and the residual
    stays at or below 2.2e-12 V(0) in every case.
    """
    loop, q0, v0 = build_loop(pair, law, coupling)
    t0 = time.perf_counter()
    traj = simulate(loop, q0, v0, PAIRS[pair]["t_final"], rtol=SIM_RTOL, backend=backend)
    wall = time.perf_counter() - t0
    assert traj.info["proof_applies"] is True and traj.info["backend"] == backend
    V0 = float(traj.storage[0])
    dV_max = float(np.diff(traj.storage).max())
    residual = float(np.abs(traj.power_balance_residual()).max())
    m = traj.metrics()
    assert np.all(np.isfinite(traj.storage)) and V0 > 0
    assert m["storage_max_increase_J"] == max(dV_max, 0.0)
    assert m["power_balance_residual_max_J"] == residual
    assert dV_max <= ENERGY_RTOL * V0, f"storage rose by {dV_max:.3g} J"
    assert residual <= ENERGY_RTOL * V0, f"power-balance residual {residual:.3g} J"
    assert traj.storage[-1] < V0  # it dissipates: every law damps
    figures = dict(V0_J=V0, max_dV_J=dV_max, residual_J=residual,
                   residual_over_V0=residual / V0, evaluations=traj.info["n_evaluations"],
                   wall_s=round(wall, 3))
    for key, value in figures.items():
        record_property(key, value)
    report.append(f"{pair:6s} {law:10s} {coupling:9s} {backend:8s} V0={V0:9.4g} J  "
                  f"max dV={dV_max:+.2e} J  "
                  f"max|residual|={residual:.2e} J ({residual / V0:.1e} V0)  "
                  f"evals={traj.info['n_evaluations']:6d}  wall={wall:.2f} s")


@pytest.mark.parametrize("coupling", ["spring+I", "spring-I", "velocity"])
def test_tracking_needs_mirror_consistent_references(coupling):
    """The condition q_dL = S q_dR is necessary: with q_dL = −S q_dR instead, the coupling
    does work (v_dL − S v_dR)ᵀ τ̄ on the references, and the power balance fails by ~10 % of
    V(0) (measured 8.5 J of 88 J for spring −I over 3 s) — while proof_applies, which only
    audits the gain conditions, used to say True. Now the loop checks the references and says
    the proof does not apply, naming the mismatch."""
    P, system = PAIRS["2linkA"], _system("2linkA")
    kind, S = COUPLING_CASES[coupling]
    laws = [JointTracking.create(P["Kp_joint"], P["Kd"],
                                 _sine_reference(P["q0_right"], P["amp"], OMEGA, s), 2)
            for s in (-S, 1.0)]
    loop = ClosedLoop.from_laws(system, laws[0], laws[1],
                                make_coupling(kind, *laws, 0.5, None, S, 5.0))
    traj = simulate(loop, system.join(P["q0_left"], P["q0_right"], "q"),
                    system.join(P["v0_left"], P["v0_right"], "v"), 3.0)
    assert not loop.proof_applies and "q_dL(t) = S q_dR(t)" in loop.proof_note
    assert traj.info["proof_applies"] is False
    residual = np.abs(traj.power_balance_residual()).max()
    assert residual > 1e-2 * traj.storage[0]  # 10^7 × the consistent case's residual


FLOW_H = 1e-5
"""Time step of the central difference of V along the flow [s]. Its truncation error is
h²/6 · d³V/dt³: measured ≤ 1.3e-6 of the dissipation rate over 450 random states (all laws ×
couplings), so rel = 1e-4 leaves an 80× margin; abs covers V's round-off, eps·V/h."""


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("coupling", COUPLING_CASES)
@settings(max_examples=15, deadline=None, database=None)
@given(state_l=joint_states(2), state_r=joint_states(2))
def test_dissipation_rate_is_minus_dV_dt(law, coupling, state_l, state_r):
    """Pointwise theorem: −dV/dt = Σ vᵀK_d v + ėᵀD_cė at random states (2-link A pair)."""
    loop, _, _ = build_loop("2linkA", law, coupling)
    system = loop.system
    q = system.join(state_l[0], state_r[0], "q")
    v = system.join(state_l[1], state_r[1], "v")
    t, h = 0.3, FLOW_H
    a = loop.acceleration(t, q, v)
    V_plus = loop.storage(t + h, q + h * v + 0.5 * h * h * a, v + h * a).total
    V_minus = loop.storage(t - h, q - h * v + 0.5 * h * h * a, v - h * a).total
    dV = (V_plus - V_minus) / (2 * h)
    rate = loop.dissipation_rate(t, q, v)
    V = loop.storage(t, q, v).total
    assert rate >= 0.0
    # abs: ~5e3 x the round-off eps·V/h, for near-rest states whose rate is ~0
    assert -dV == pytest.approx(rate, rel=1e-4, abs=1e-12 * max(V, 1.0) / h)


# ---- the torque of the closed loop ------------------------------------------------------------
@pytest.fixture(scope="module")
def seed000():
    """Seed 000's scenario object (its system is built once)."""
    return scenarios.get("planar2-shared-base")


@settings(max_examples=40, deadline=None, database=None)
@given(state_l=joint_states(2), state_r=joint_states(2))
def test_closed_loop_torque_is_reaching_plus_mirror_spring(seed000, state_l, state_r):
    """τ_L = −K_d v_L − J_Lᵀ K_p Δx_L + τ̄_L with τ̄_L = −K_c (q_L + q_R) (000-eq7 + eq12);
    x and J from the closed forms 000-eq14/15 (both bases at the origin)."""
    loop = seed000.closed_loop("mirror")
    system = loop.system
    (q_l, v_l), (q_r, v_r) = state_l, state_r
    q, v = system.join(q_l, q_r, "q"), system.join(v_l, v_r, "v")
    L = PLANAR_ARMS["planar_2link_a"].lengths
    Kp, Kd, K_c = np.diag([40.0, 40.0]), np.diag([4.0, 1.0]), np.diag([20.0, 20.0])
    x_d = np.array([0.3, 0.0])
    tau_l, tau_r = system.split(loop.torques(0.0, q, v), "v")
    bar = -K_c @ (q_l + q_r)
    np.testing.assert_allclose(
        tau_l, -Kd @ v_l - jacobian(q_l, L).T @ Kp @ (fk(q_l, L) - x_d) + bar, **ROUNDOFF)
    np.testing.assert_allclose(
        tau_r, -Kd @ v_r - jacobian(q_r, L).T @ Kp @ (fk(q_r, L) - x_d) + bar, **ROUNDOFF)
    xl, xr = loop.end_points(q)
    np.testing.assert_allclose(xl, fk(q_l, L), rtol=0, atol=1e-14)  # 0.4 m arm: round-off
    np.testing.assert_allclose(xr, fk(q_r, L), rtol=0, atol=1e-14)


@settings(max_examples=20, deadline=None, database=None)
@given(state_l=joint_states(2), state_r=joint_states(2))
def test_acceleration_solves_the_dynamics(seed000, state_l, state_r):
    """a = M⁻¹(τ − h) for τ the closed-loop torque: M a + h = τ (one ABA on both arms)."""
    loop = seed000.closed_loop("mirror")
    system = loop.system
    q = system.join(state_l[0], state_r[0], "q")
    v = system.join(state_l[1], state_r[1], "v")
    a = loop.acceleration(0.0, q, v)
    tau = loop.torques(0.0, q, v)
    residual = system.mass_matrix(q) @ a + system.nonlinear_effects(q, v) - tau
    # ‖M‖ ~ 1 kg·m², |a| up to ~1e3 rad/s² at 5 rad/s: round-off ~1e-12 N·m
    np.testing.assert_allclose(residual, 0.0, atol=1e-9)


def test_storage_parts(seed000):
    """V_i = ½ vᵀMv + ½ Δxᵀ K_p Δx (000-eq13) and V_c = ½ (q_L + q_R)ᵀ K_c (q_L + q_R)."""
    loop = seed000.closed_loop("mirror")
    system = loop.system
    q_l, q_r = np.array([0.3, 0.7]), np.array([-0.2, 0.4])
    v_l, v_r = np.array([0.5, -0.1]), np.array([0.2, 0.3])
    q, v = system.join(q_l, q_r, "q"), system.join(v_l, v_r, "v")
    s = loop.storage(0.0, q, v)
    L = PLANAR_ARMS["planar_2link_a"].lengths
    for part, qi, vi, arm in ((s.left, q_l, v_l, system.left), (s.right, q_r, v_r, system.right)):
        dx = fk(qi, L) - [0.3, 0.0]
        expected = 0.5 * vi @ arm.mass_matrix(qi) @ vi + 0.5 * dx @ (40.0 * dx)
        assert part == pytest.approx(expected, rel=1e-12)  # round-off
    assert s.coupling == pytest.approx(0.5 * 20.0 * np.sum((q_l + q_r) ** 2), rel=1e-12)
    assert s.total == s.left + s.right + s.coupling
    assert loop.dissipation_rate(0.0, q, v) == pytest.approx(
        v_l @ np.diag([4.0, 1.0]) @ v_l + v_r @ np.diag([4.0, 1.0]) @ v_r, rel=1e-12)


# ---- seed 000: the mirror spring reaches the target ----------------------------------------------
FINAL_ERROR_BOUND_M = 1e-8
"""Final reaching error at 60 s [m]: measured 7.4e-10 m; the slowest mode decays as ~e^{−0.29 t}
(4.3e-6 m at 30 s), so 1e-8 m is a 13× margin that still fails if the loop settles slower
or elsewhere."""
MIRROR_BOUND_RAD = 1e-9
"""|q_L + q_R| at 60 s [rad]: measured 0.0 (the mirror error decays far below round-off)."""


def test_seed000_mirror_spring_reaches_the_target(seed000, record_property):
    """Seed 000's setting, 60 s, default DOP853: both end points at x_d = (0.3, 0) and
    q_L + q_R → 0 (000-eq11/12, the mirror)."""
    traj = seed000.simulate("mirror")
    m = traj.metrics()
    for key in ("final_error_left_m", "final_error_right_m", "settle_time_1mm_left_s",
                "settle_time_0p1mm_left_s", "sync_error_final_rad"):
        record_property(key, m[key])
    assert traj.t[-1] == 60.0
    assert m["final_error_left_m"] < FINAL_ERROR_BOUND_M
    assert m["final_error_right_m"] < FINAL_ERROR_BOUND_M
    np.testing.assert_allclose(traj.q_left[-1] + traj.q_right[-1], 0.0, atol=MIRROR_BOUND_RAD)
    assert m["sync_error_final_rad"] < MIRROR_BOUND_RAD
    # the mirror error starts at |(−90° + 80°, 0)| = 10° and only shrinks on the whole
    assert m["sync_error_max_rad"] == pytest.approx(np.radians(10.0), rel=1e-12)
    assert np.isfinite(m["settle_time_0p1mm_left_s"]) and m["settle_time_0p1mm_left_s"] < 60
    assert traj.storage[-1] < 1e-12 * traj.storage[0]  # all energy dissipated (at rest)
    # a regular final posture, mirrored: the right arm ends at (θ, −2θ)-like elbow posture
    assert abs(traj.q_right[-1][1]) > 0.1  # not the stretched singular set (q2 = 0)


# ---- bad input and the proof status ---------------------------------------------------------
def test_waived_theorem_condition_is_recorded(seed000):
    """enforce_theorem=False builds the loop with proof_applies False, and simulate's
    Trajectory.info says so; by default the same gains raise GainError."""
    system = seed000.system
    kw = dict(coupling="spring", lam=0.5, Kp_right=np.diag([40.0, 30.0]))
    with pytest.raises(GainError, match=r"the theorem needs K_pL λ_LR = K_pR λ_RL"):
        reaching_loop(system, [0.3, 0.0], np.diag([40.0, 40.0]), [4.0, 1.0], **kw)
    loop = reaching_loop(system, [0.3, 0.0], np.diag([40.0, 40.0]), [4.0, 1.0],
                         enforce_theorem=False, **kw)
    assert loop.proof_applies is False
    traj = simulate(loop, seed000.q0(), np.zeros(4), 0.1)
    assert traj.info["proof_applies"] is False
    assert "the theorem needs K_pL λ_LR = K_pR λ_RL" in traj.info["proof_note"]
    kw = dict(coupling="velocity", lam=0.5, Kd_right=[4.0, 2.0])
    with pytest.raises(GainError, match=r"the theorem needs K_dL λ_LR = K_dR λ_RL"):
        reaching_loop(system, [0.3, 0.0], 40.0, [4.0, 1.0], **kw)
    loop = reaching_loop(system, [0.3, 0.0], 40.0, [4.0, 1.0], enforce_theorem=False, **kw)
    assert simulate(loop, seed000.q0(), np.zeros(4), 0.1).info["proof_applies"] is False
    ok = simulate(seed000.closed_loop("mirror"), seed000.q0(), np.zeros(4), 0.1)
    assert ok.info["proof_applies"] is True and ok.info["proof_note"] == ""


def test_loop_parts_of_the_wrong_size(seed000):
    """Laws and couplings sized for other arms raise DimensionError naming the arm."""
    system = seed000.system
    law2 = TaskSpaceReaching.create(40.0, [4.0, 1.0], [0.3, 0.0], 2, 2)
    law4 = JointRegulation.create(np.eye(4), np.eye(4), np.zeros(4), 4)
    with pytest.raises(DimensionError, match=r"the left law is sized for 4 joints, but the left "
                                             r"arm has nv = 2; build the law with n = 2"):
        ClosedLoop.from_laws(system, law4, law2, no_coupling(2))
    law3d = TaskSpaceReaching.create(40.0, [4.0, 1.0], [0.3, 0.0, 0.0], 2, 3)
    with pytest.raises(DimensionError, match=r"the right law's Kp is \(3, 3\), but the arm has "
                                             r"k = 2 task coordinates"):
        ClosedLoop.from_laws(system, law2, law3d, no_coupling(2))
    with pytest.raises(DimensionError, match=r"the coupling is sized for 4 joints per arm, the "
                                             r"arms have 2"):
        ClosedLoop.from_laws(system, law2, law2, no_coupling(4))
