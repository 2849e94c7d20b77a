"""coopreach.delays.boundary: the exact damping boundary of a delayed spring pair (SPEC §6.1,
§7), checked against an independent root finder, the sufficient condition, and seed 000's arms.

The boundary is computed from the imaginary-axis crossings; :func:`rightmost_roots` (Chebyshev
collocation of the generator plus Newton) never sees those equations.
"""

from __future__ import annotations

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.delays.boundary import (
    LinearPair,
    delay_independent_scale,
    exact_damping_boundary,
    exact_damping_boundary_1dof,
    largest_tolerated_delay,
    linearised_pair,
    rightmost_roots,
    singular_value_ratio,
    sufficient_damping,
    sufficient_scale,
)
from coopreach.exceptions import DimensionError, GainError, ModelError

K_ORACLE, KC_ORACLE = 10.0, 20.0
"""SPEC §7's oracle: arm stiffness k [N·m/rad] and coupling stiffness K_c [N·m/rad]."""
SEED000 = "planar2-shared-base"
SEED000_KC, SEED000_S = 20.0, -1.0
"""Seed 000's mirror spring: K_c = K_p λ = 40 · 0.5 I [N·m/rad], S = −I."""
TABLE_DELAYS = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5)
"""Delays T each way of the seed 000 table [s]."""

MARGIN = 0.02
"""Step either side of s*: 2 % moves the crossing root by ~1e-2 1/s, far above Newton's
round-off (~1e-14) and far below the distance to the next root."""
ROOT_ON_AXIS = 1e-9
"""|Re λ| of the rightmost root at s = s* [1/s]: both computations are converged to ~1e-13."""
SINGULAR = 1e-10
"""σ_min/σ_max of P(iω*) at the crossing [-]: exact singularity up to brentq's ω tolerance
(1e-14 ω_max) times dP/dω; a regular P(iω) has a ratio of order 1e-2 or more."""
SAME_BOUNDARY_RTOL = 1e-9
"""Two routes to one crossing (1-DOF formulas vs generalised eigenvalues) agree to brentq's
tolerance amplified by the conditioning of s(ω) [-]."""
FD_STEP = 1e-6
"""Central-difference step in q [rad]: truncation ~ h² |τ'''| ~ 1e-11, round-off ~ ε|τ|/h."""
FD_ATOL = 1e-6
"""Absolute tolerance on the finite-difference stiffness [N·m/rad] (entries are ~1 to 40)."""
EQUILIBRIUM_ATOL = 1e-6
"""|τ(q_eq, 0)| [N·m]: the 60 s run ends ~1e-9 m from the target, times K_p J ~ 10 N/rad."""
RESIDUAL_RTOL = 1e-12
"""Mode residual at (b*, iω*) relative to k + 2K_c [-]: brentq converges ω to ~1e-15."""
ONE_ROUNDING = 1e-15
"""A quotient of exact decimals (1/20) is off by at most one rounding [-]."""


def oracle(k: float = K_ORACLE, K_c: float = KC_ORACLE) -> LinearPair:
    """The 1-DOF oracle as a LinearPair at b = 1 N·m·s/rad (the scale s is then b)."""
    one = np.eye(1)
    return LinearPair(one, one, k * one, k * one, one, one, K_c * one, np.ones(1))


def rightmost(pair: LinearPair, s: float, T_LR: float, T_RL: float) -> complex:
    return complex(rightmost_roots(*pair.matrices, T_LR, T_RL, s=s, count=1)[0])


def assert_boundary_is_a_sign_change(pair: LinearPair, s_star: float, omega: float,
                                     T_LR: float, T_RL: float) -> None:
    """Re of the rightmost root: < 0 at (1 + MARGIN) s*, > 0 at (1 − MARGIN) s*, and 0 at s*
    where it is ±iω* and P(iω*) is singular."""
    assert rightmost(pair, (1 + MARGIN) * s_star, T_LR, T_RL).real < 0
    assert rightmost(pair, (1 - MARGIN) * s_star, T_LR, T_RL).real > 0
    at = rightmost(pair, s_star, T_LR, T_RL)
    assert abs(at.real) < ROOT_ON_AXIS
    assert abs(abs(at.imag) - omega) < ROOT_ON_AXIS * (1 + omega)
    assert singular_value_ratio(pair, 1j * omega, s_star, T_LR, T_RL) < SINGULAR


# ---- the 1-DOF oracle --------------------------------------------------------------------
@pytest.mark.parametrize("T", [0.01, 0.1, 0.5, 1.0, 2.0])
def test_oracle_boundary_solves_the_crossing_equations(T):
    """At (b*, ω*) the mode λ² + bλ + k + K_c(1 ± e^{−λT}) vanishes at λ = iω*."""
    bd = exact_damping_boundary_1dof(K_ORACLE, KC_ORACLE, T)
    sigma = 1.0 if bd.mode == "difference" else -1.0
    lam = 1j * bd.omega
    residual = lam**2 + bd.critical * lam + K_ORACLE + KC_ORACLE * (1 + sigma * np.exp(-lam * T))
    assert abs(residual) < RESIDUAL_RTOL * (K_ORACLE + 2 * KC_ORACLE)
    assert 0 < bd.omega <= bd.omega_max and bd.static_stable


@pytest.mark.parametrize("T", [0.02, 0.2, 1.0])
def test_oracle_rightmost_root_changes_sign_at_the_boundary(T):
    bd = exact_damping_boundary_1dof(K_ORACLE, KC_ORACLE, T)
    assert_boundary_is_a_sign_change(oracle(), bd.critical, bd.omega, T, T)


@pytest.mark.parametrize("T", [0.05, 0.5, 2.0])
def test_oracle_is_stable_for_every_damping_above_the_boundary(T):
    """No root crosses for b > b*, so stability there equals stability at large b."""
    b_star = exact_damping_boundary_1dof(K_ORACLE, KC_ORACLE, T).critical
    for factor in (1 + MARGIN, 1.5, 3.0, 10.0, 100.0):
        assert rightmost(oracle(), factor * b_star, T, T).real < 0, factor


def test_oracle_without_delay_needs_no_damping():
    bd = exact_damping_boundary_1dof(K_ORACLE, KC_ORACLE, 0.0)
    assert bd.critical == 0.0 and np.isnan(bd.omega)
    assert exact_damping_boundary(*oracle().matrices, 0.0, 0.0).critical == 0.0
    assert rightmost(oracle(), 1e-3, 0.0, 0.0).real < 0  # any damping is enough


@pytest.mark.parametrize("T", [0.01, 0.1, 0.5, 1.0, 2.0])
def test_general_boundary_reduces_to_the_oracle(T):
    """The n-DOF route (generalised eigenvalues) with 1×1 blocks gives the 1-DOF b* and ω*."""
    one = exact_damping_boundary_1dof(K_ORACLE, KC_ORACLE, T)
    general = exact_damping_boundary(*oracle().matrices, T, T)
    np.testing.assert_allclose(general.critical, one.critical, rtol=SAME_BOUNDARY_RTOL)
    np.testing.assert_allclose(general.omega, one.omega, rtol=SAME_BOUNDARY_RTOL)


def test_sufficient_damping_is_never_below_the_exact_boundary():
    """SPEC §6.1's b > k_c (T̄_LR + T̄_RL)/2 against the oracle's b*, T from 5 ms to 2 s.

    No tolerance: b* = K_c sin(ω*T)/ω* < K_c T (sin x < x), by 2e-4 relative at T = 5 ms.
    """
    for T in np.geomspace(0.005, 2.0, 36):
        exact = exact_damping_boundary_1dof(K_ORACLE, KC_ORACLE, T).critical
        assert sufficient_damping(KC_ORACLE, T, T) >= exact, (T, exact)


# ---- a pair that is not symmetric --------------------------------------------------------
def _random_pair(seed: int) -> LinearPair:
    rng = np.random.default_rng(seed)

    def spd(floor: float) -> np.ndarray:
        A = rng.normal(size=(2, 2))
        return A @ A.T + floor * np.eye(2)

    return LinearPair(spd(0.2), spd(0.5), spd(1.0), spd(2.0), spd(0.3), spd(0.6),
                      spd(1.0) + 3.0 * np.eye(2), np.array([1.0, -1.0]))


@pytest.mark.parametrize(("seed", "T_LR", "T_RL"), [(3, 0.05, 0.3), (7, 0.2, 0.0)])
def test_mismatched_pair_boundary_is_a_sign_change(seed, T_LR, T_RL):
    """Unequal arms, unequal delays (one of them zero) and a mixed sign map."""
    pair = _random_pair(seed)
    bd = exact_damping_boundary(*pair.matrices, T_LR, T_RL)
    assert bd.critical > 0 and bd.static_stable
    assert_boundary_is_a_sign_change(pair, bd.critical, bd.omega, T_LR, T_RL)


# ---- seed 000 -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def seed000():
    """Seed 000's scenario, its equilibrium (the last sample of the undelayed 60 s mirror run)
    and its linearised pair (K_d = s diag(4, 1), K_c = 20 I, S = −I)."""
    sc = scenarios.get(SEED000)
    traj = sc.simulate("mirror")
    q_eq = sc.system.join(traj.q_left[-1], traj.q_right[-1], "q")
    pair = linearised_pair(sc.system, q_eq, sc.Kp, sc.Kd, SEED000_KC, SEED000_S)
    return sc, q_eq, pair


def test_seed000_stiffness_is_the_torque_jacobian(seed000):
    """−∂τ/∂q of the scenario's own closed loop (reaching law + mirror spring) at q_eq, by
    central differences, equals P(0) = blockdiag(J_iᵀ K_p J_i) + the coupling blocks."""
    sc, q_eq, pair = seed000
    loop, system = sc.closed_loop("mirror"), sc.system
    v0 = np.zeros(system.nv)
    K_fd = np.empty((system.nv, system.nv))
    for j in range(system.nv):
        dq = np.zeros(system.nv)
        dq[j] = FD_STEP
        plus = loop.torques(0.0, system.integrate(q_eq, dq), v0)
        minus = loop.torques(0.0, system.integrate(q_eq, -dq), v0)
        K_fd[:, j] = -(plus - minus) / (2 * FD_STEP)
    S, Kc = pair.S, pair.K_c
    coupling = np.block([[Kc, -Kc * S[None, :]], [-S[:, None] * Kc, S[:, None] * Kc * S]])
    L, R = system.v_slices
    expected = coupling.copy()
    expected[L, L] += pair.K_L
    expected[R, R] += pair.K_R
    np.testing.assert_allclose(K_fd, expected, rtol=0.0, atol=FD_ATOL)
    np.testing.assert_allclose(loop.torques(0.0, q_eq, v0), 0.0, atol=EQUILIBRIUM_ATOL)
    M = system.mass_matrix(q_eq)
    assert np.array_equal(M[L, L], pair.M_L) and np.array_equal(M[R, R], pair.M_R)
    assert np.all(M[L, R] == 0.0)  # two separate arms


def test_seed000_table(seed000):
    """s*(T) each way below the sufficient s = k_c T / b (b = 1), and the first rows checked
    by the independent roots. Printed (pytest -s) as the issue's table."""
    _, _, pair = seed000
    rows = []
    for T in TABLE_DELAYS:
        bd = exact_damping_boundary(*pair.matrices, T, T)
        suff = sufficient_scale(pair, T, T)
        assert 0 < bd.critical <= suff and bd.static_stable
        rows.append((T, bd.critical, suff, bd.omega))
    print("\n   T [s]    exact s*   sufficient s   ω* [rad/s]")
    for row in rows:
        print("  {:6.3f}  {:10.5f}  {:13.5f}  {:11.4f}".format(*row))
    for T, s_star, _, omega in rows[1:4:2]:  # T = 0.02 and 0.1 s
        assert_boundary_is_a_sign_change(pair, s_star, omega, T, T)


def test_seed000_tolerates_every_constant_delay(seed000):
    """The deck's gains (s = 1) lie above sup_T s*(T): no constant delay destabilises them,
    while the sufficient condition stops at T = b/k_c = 0.05 s."""
    _, _, pair = seed000
    tolerated = largest_tolerated_delay(pair, 1.0)
    assert np.isinf(tolerated.exact)
    assert tolerated.sufficient == pytest.approx(0.05, rel=ONE_ROUNDING)
    s_indep = delay_independent_scale(pair)
    assert s_indep < 1.0
    for T in (0.01, 0.05, 0.2, 0.35, 0.5, 1.0):
        assert exact_damping_boundary(*pair.matrices, T, T).critical <= s_indep
    assert rightmost(pair, 1.0, 0.35, 0.35).real < 0


@pytest.mark.parametrize("scale", [0.5, 0.9])
def test_seed000_largest_tolerated_delay_solves_the_boundary(seed000, scale):
    """T_max(s) from |w(ω)| = 1 is where s*(T) = s, found by the other route."""
    _, _, pair = seed000
    tolerated = largest_tolerated_delay(pair, scale)
    assert tolerated.sufficient <= tolerated.exact < np.inf
    T = tolerated.exact
    np.testing.assert_allclose(exact_damping_boundary(*pair.matrices, T, T).critical, scale,
                               rtol=SAME_BOUNDARY_RTOL)
    assert singular_value_ratio(pair, 1j * tolerated.omega, scale, T, T) < SINGULAR


def test_oracle_largest_tolerated_delay():
    """b = 1 N·m·s/rad: the oracle's exact limit lies just above the sufficient 1/K_c."""
    tolerated = largest_tolerated_delay(oracle(), 1.0)
    assert tolerated.sufficient == pytest.approx(1 / KC_ORACLE, rel=ONE_ROUNDING)
    assert tolerated.sufficient < tolerated.exact < 1.1 * tolerated.sufficient  # 5.1 vs 5.0 ms
    bd = exact_damping_boundary_1dof(K_ORACLE, KC_ORACLE, tolerated.exact)
    np.testing.assert_allclose(bd.critical, 1.0, rtol=SAME_BOUNDARY_RTOL)


# ---- bad input ----------------------------------------------------------------------------
def test_bad_inputs_name_what_was_received():
    with pytest.raises(GainError, match=r"k > 0 .* received k = -1\.0"):
        exact_damping_boundary_1dof(-1.0, KC_ORACLE, 0.1)
    with pytest.raises(DimensionError, match=r"T \[s\] must be finite and >= 0; received -0\.1"):
        exact_damping_boundary_1dof(K_ORACLE, KC_ORACLE, -0.1)
    with pytest.raises(GainError, match=r"k_c must be a finite stiffness >= 0"):
        sufficient_damping(-2.0, 0.1, 0.1)
    args = list(oracle().matrices)
    bad_mass = [np.array([[-1.0]]), *args[1:]]
    with pytest.raises(ModelError, match=r"M_L must be a symmetric positive definite mass"):
        exact_damping_boundary(*bad_mass, 0.1, 0.1)
    no_damping = args[:4] + [np.zeros((1, 1))] + args[5:]
    with pytest.raises(GainError, match=r"Kd_L must be positive definite"):
        exact_damping_boundary(*no_damping, 0.1, 0.1)
    with pytest.raises(DimensionError, match=r"K_c has shape \(2, 2\), expected \(1, 1\)"):
        exact_damping_boundary(*args[:6], np.eye(2), args[7], 0.1, 0.1)
