"""Cross-checks of the closed-form planar-arm reference models against each other.

Scales that the tolerances below are built on (measured over the sampled
ranges q in [-pi, pi] rad, v in [-5, 5] rad/s):

* two-link |M| <= 0.44 kg m^2, |C| <= 0.43 kg m^2/s;
* four-link |M| <= 0.5 kg m^2, |dM/dq| <= 0.14 kg m^2/rad,
  |Mdot| <= 0.7 kg m^2/s, |C v| <= 5 N m, T <= 7.5 J, |fk| <= 0.745 m.

float64 machine epsilon is eps = 2.2e-16.  Finite differences are central with
step H = 1e-6: the truncation error ~ H^2/6 * |f'''| ~ 1e-13 is negligible next
to the round-off ~ eps * |f| / H, so each FD tolerance is ~100x that round-off.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from .planar import (
    coriolis,
    fk,
    jacobian,
    kinetic_energy,
    mass_matrix,
    mass_matrix_derivatives,
    two_link_coriolis,
    two_link_mass_matrix,
)

# --------------------------------------------------------------------------
# arm parameters: (L [m], m [kg], I [kg m^2])
# --------------------------------------------------------------------------
TWO_LINK_ARMS = [
    pytest.param((0.2, 0.2), (12.27, 2.083), (0.1149, 0.0144), id="heavy-2link"),
    pytest.param((0.28, 0.28), (1.407, 1.108), (9.758e-3, 7.73e-3), id="light-2link"),
]
L4 = (0.28, 0.28, 0.095, 0.09)
M4 = (1.407, 1.078, 0.242, 0.0255)
I4 = (9.758e-3, 7.73e-3, 2.004e-4, 1.78e-5)

# central finite-difference step in rad (see module docstring)
H = 1e-6

# Same quantity evaluated through two different algebraic routes in float64:
# round-off is a few eps * |M| ~ 1e-16; 1e-12 leaves 1e4x margin while any
# formula error would show up at >= 1e-4.
ALGEBRA_ATOL = 1e-12

# Central FD of mass_matrix: round-off eps * |M| / H ~ 0.5 * 2.2e-16 / 1e-6
# ~ 1.1e-10 (measured 1.1e-10); truncation ~1e-13; 1e-8 is ~100x the round-off.
DM_FD_ATOL = 1e-8

# Central FD of fk: round-off eps * |fk| / H ~ 0.745 * 2.2e-16 / 1e-6 ~ 1.7e-10
# (measured 2.0e-10); truncation ~1e-13; 1e-8 is ~50x the round-off.
JAC_FD_ATOL = 1e-8

# Central FD of T and of M along v: round-off eps * T / H ~ 7.5 * 2.2e-16 / 1e-6
# ~ 1.6e-9 (measured 1.7e-9); truncation ~1e-11; 1e-7 is ~60x the round-off.
LAGRANGE_FD_ATOL = 1e-7

# Eigenvalue round-off of eigvalsh is ~ eps * |M| ~ 1e-16; 1e-12 is far below
# the lower bound lambda_min(M_rot) = 1.6e-5 that it relaxes.
EIG_ATOL = 1e-12

# --------------------------------------------------------------------------
# hypothesis strategies
# --------------------------------------------------------------------------
angle = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False)
rate = st.floats(min_value=-5.0, max_value=5.0, allow_nan=False)


def joint_angles(n: int) -> st.SearchStrategy[np.ndarray]:
    """Joint-angle vectors of length n in rad."""
    return st.lists(angle, min_size=n, max_size=n).map(np.array)


def joint_rates(n: int) -> st.SearchStrategy[np.ndarray]:
    """Joint-velocity vectors of length n in rad/s."""
    return st.lists(rate, min_size=n, max_size=n).map(np.array)


# --------------------------------------------------------------------------
# helpers (test-side, independent of planar.py internals)
# --------------------------------------------------------------------------
def fd_mass_matrix_derivatives(q, L, m, I):
    """Central finite difference of mass_matrix, shape (n, n, n), index [l]."""
    n = len(q)
    return np.stack(
        [
            (mass_matrix(q + H * e, L, m, I) - mass_matrix(q - H * e, L, m, I)) / (2 * H)
            for e in np.eye(n)
        ]
    )


def fd_jacobian(q, L):
    """Central finite difference of fk, shape (2, n)."""
    return np.stack(
        [(fk(q + H * e, L) - fk(q - H * e, L)) / (2 * H) for e in np.eye(len(q))], axis=1
    )


def mdot(q, v, L, m, I):
    """Mdot = sum_l dM/dq_l v_l from the analytic derivatives, shape (n, n)."""
    return np.einsum("lij,l->ij", mass_matrix_derivatives(q, L, m, I), v)


def link_kinetic_energy(q, v, L, m, I):
    """T = sum_k (1/2 m_k |c_k dot|^2 + 1/2 I_k omega_k^2) from link velocities.

    Derived directly from the geometry (no mass matrix): omega_k = theta_k dot
    = v_1 + ... + v_k, and c_k dot = sum_{j<k} L_j omega_j u'(theta_j)
    + L_k/2 omega_k u'(theta_k) with u'(t) = (-sin t, cos t).
    """
    theta = np.cumsum(q)
    omega = np.cumsum(v)
    du = np.stack([-np.sin(theta), np.cos(theta)])  # (2, n)
    T = 0.0
    for k in range(len(q)):
        arms = np.array(L[:k] + (0.5 * L[k],))
        cdot = du[:, : k + 1] @ (arms * omega[: k + 1])
        T += 0.5 * m[k] * cdot @ cdot + 0.5 * I[k] * omega[k] ** 2
    return T


# --------------------------------------------------------------------------
# (a) two-link: general n-link model == textbook closed form
# --------------------------------------------------------------------------
@pytest.mark.parametrize("L, m, I", TWO_LINK_ARMS)
@settings(max_examples=50, deadline=None, database=None)
@given(q=joint_angles(2))
def test_two_link_mass_matrix_matches_closed_form(L, m, I, q):
    np.testing.assert_allclose(
        mass_matrix(q, L, m, I), two_link_mass_matrix(q, L, m, I), rtol=0, atol=ALGEBRA_ATOL
    )


@pytest.mark.parametrize("L, m, I", TWO_LINK_ARMS)
@settings(max_examples=50, deadline=None, database=None)
@given(q=joint_angles(2), v=joint_rates(2))
def test_two_link_coriolis_matches_closed_form(L, m, I, q, v):
    np.testing.assert_allclose(
        coriolis(q, v, L, m, I), two_link_coriolis(q, v, L, m, I), rtol=0, atol=ALGEBRA_ATOL
    )


@pytest.mark.parametrize("L, m, I", TWO_LINK_ARMS)
def test_two_link_closed_form_seeded_batch(L, m, I):
    """Same comparison as above on 500 seeded uniform random states."""
    rng = np.random.default_rng(20240611)
    for _ in range(500):
        q = rng.uniform(-np.pi, np.pi, 2)
        v = rng.uniform(-5.0, 5.0, 2)
        np.testing.assert_allclose(
            mass_matrix(q, L, m, I), two_link_mass_matrix(q, L, m, I), rtol=0, atol=ALGEBRA_ATOL
        )
        np.testing.assert_allclose(
            coriolis(q, v, L, m, I), two_link_coriolis(q, v, L, m, I), rtol=0, atol=ALGEBRA_ATOL
        )


@settings(max_examples=50, deadline=None, database=None)
@given(q=joint_angles(2))
def test_two_link_kinematics_match_closed_form(q):
    L1, L2 = L = (0.28, 0.28)
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
    # fk values are O(0.5 m); round-off a few eps; ALGEBRA_ATOL as above.
    np.testing.assert_allclose(
        fk(q, L), [L1 * c1 + L2 * c12, L1 * s1 + L2 * s12], rtol=0, atol=ALGEBRA_ATOL
    )
    np.testing.assert_allclose(
        jacobian(q, L),
        [[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12]],
        rtol=0,
        atol=ALGEBRA_ATOL,
    )


# --------------------------------------------------------------------------
# (b) four-link arm: structural properties and finite-difference checks
# --------------------------------------------------------------------------
@settings(max_examples=50, deadline=None, database=None)
@given(q=joint_angles(4))
def test_four_link_mass_matrix_symmetric_positive_definite(q):
    M = mass_matrix(q, L4, M4, I4)
    assert M.shape == (4, 4)
    # M is a sum of Gram matrices; asymmetry is pure round-off ~ eps * |M|.
    np.testing.assert_allclose(M, M.T, rtol=0, atol=ALGEBRA_ATOL)
    np.linalg.cholesky(M)  # raises LinAlgError unless positive definite
    # M >= M_rot = Jw^T diag(I) Jw (the translational part is PSD), so by Weyl
    # lambda_min(M) >= lambda_min(M_rot), a q-independent positive bound.
    Jw = np.tril(np.ones((4, 4)))
    lam_rot = np.linalg.eigvalsh(Jw.T @ np.diag(I4) @ Jw).min()
    assert lam_rot > 1e-5  # sanity: the bound itself is clearly positive (1.6e-5)
    assert np.linalg.eigvalsh(M).min() >= lam_rot - EIG_ATOL


@settings(max_examples=50, deadline=None, database=None)
@given(q=joint_angles(4))
def test_four_link_mass_matrix_derivatives_match_finite_difference(q):
    dM = mass_matrix_derivatives(q, L4, M4, I4)
    assert dM.shape == (4, 4, 4)
    np.testing.assert_allclose(
        dM, fd_mass_matrix_derivatives(q, L4, M4, I4), rtol=0, atol=DM_FD_ATOL
    )


@settings(max_examples=50, deadline=None, database=None)
@given(q=joint_angles(4), v=joint_rates(4))
def test_four_link_mdot_minus_2c_is_skew_symmetric(q, v):
    S = mdot(q, v, L4, M4, I4) - 2.0 * coriolis(q, v, L4, M4, I4)
    # Exact identity of the Christoffel form; entries O(1), round-off ~ few eps.
    np.testing.assert_allclose(S + S.T, 0.0, rtol=0, atol=ALGEBRA_ATOL)


@settings(max_examples=50, deadline=None, database=None)
@given(q=joint_angles(4))
def test_four_link_jacobian_matches_finite_difference(q):
    J = jacobian(q, L4)
    assert J.shape == (2, 4)
    np.testing.assert_allclose(J, fd_jacobian(q, L4), rtol=0, atol=JAC_FD_ATOL)


def test_four_link_finite_difference_seeded_batch():
    """dM/dq and J against FD on 200 seeded uniform random configurations."""
    rng = np.random.default_rng(7)
    for _ in range(200):
        q = rng.uniform(-np.pi, np.pi, 4)
        np.testing.assert_allclose(
            mass_matrix_derivatives(q, L4, M4, I4),
            fd_mass_matrix_derivatives(q, L4, M4, I4),
            rtol=0,
            atol=DM_FD_ATOL,
        )
        np.testing.assert_allclose(jacobian(q, L4), fd_jacobian(q, L4), rtol=0, atol=JAC_FD_ATOL)


@settings(max_examples=50, deadline=None, database=None)
@given(q=joint_angles(4), v=joint_rates(4))
def test_four_link_kinetic_energy_matches_link_sum(q, v):
    T = kinetic_energy(q, v, L4, M4, I4)
    assert isinstance(T, float)
    # T <= 7.5 J; two float64 routes differ by a few eps * T ~ 1e-15 J.
    assert T == pytest.approx(link_kinetic_energy(q, v, L4, M4, I4), rel=0, abs=ALGEBRA_ATOL)


# --------------------------------------------------------------------------
# (c) C(q, v) v == Lagrangian Coriolis vector  Mdot v - 1/2 d(v^T M v)/dq
# --------------------------------------------------------------------------
@settings(max_examples=50, deadline=None, database=None)
@given(q=joint_angles(4), v=joint_rates(4))
def test_four_link_coriolis_vector_matches_lagrangian(q, v):
    dM = mass_matrix_derivatives(q, L4, M4, I4)
    lagrange = np.einsum("lij,l,j->i", dM, v, v) - 0.5 * np.einsum("i,lij,j->l", v, dM, v)
    # Same analytic dM contracted two ways; |Cv| <= 5 N m, round-off ~ 1e-15.
    np.testing.assert_allclose(coriolis(q, v, L4, M4, I4) @ v, lagrange, rtol=0, atol=ALGEBRA_ATOL)


@settings(max_examples=50, deadline=None, database=None)
@given(q=joint_angles(4), v=joint_rates(4))
def test_four_link_coriolis_vector_matches_lagrangian_by_finite_difference(q, v):
    """Independent of mass_matrix_derivatives: derivatives by central FD.

    Mdot v = d/dt M(q + t v) v at t = 0 and d(1/2 v^T M v)/dq = dT/dq.
    """
    Mdot_v = (mass_matrix(q + H * v, L4, M4, I4) - mass_matrix(q - H * v, L4, M4, I4)) / (2 * H) @ v
    dT_dq = np.array(
        [
            (kinetic_energy(q + H * e, v, L4, M4, I4) - kinetic_energy(q - H * e, v, L4, M4, I4))
            / (2 * H)
            for e in np.eye(4)
        ]
    )
    np.testing.assert_allclose(
        coriolis(q, v, L4, M4, I4) @ v, Mdot_v - dT_dq, rtol=0, atol=LAGRANGE_FD_ATOL
    )


@pytest.mark.parametrize("L, m, I", TWO_LINK_ARMS)
@settings(max_examples=50, deadline=None, database=None)
@given(q=joint_angles(2), v=joint_rates(2))
def test_two_link_coriolis_vector_matches_hand_derived_lagrangian(L, m, I, q, v):
    # From T = 1/2 v^T M v with M from two_link_mass_matrix and h = -m2 L1 lc2 sin q2:
    # Mdot v - dT/dq = [h (2 v1 v2 + v2^2), -h v1^2].
    h = -m[1] * L[0] * (0.5 * L[1]) * math.sin(q[1])
    expected = [h * (2 * v[0] * v[1] + v[1] ** 2), -h * v[0] ** 2]
    # |Cv| <= ~3 N m here; round-off a few eps * |Cv| ~ 1e-15.
    np.testing.assert_allclose(coriolis(q, v, L, m, I) @ v, expected, rtol=0, atol=ALGEBRA_ATOL)


# --------------------------------------------------------------------------
# misc: simple exact values and input validation
# --------------------------------------------------------------------------
def test_straight_arm_values():
    q0 = np.zeros(4)
    # exact sums of a few floats; ALGEBRA_ATOL covers their round-off.
    np.testing.assert_allclose(fk(q0, L4), [sum(L4), 0.0], rtol=0, atol=ALGEBRA_ATOL)
    np.testing.assert_allclose(
        jacobian(q0, L4)[1], [sum(L4[i:]) for i in range(4)], rtol=0, atol=ALGEBRA_ATOL
    )
    np.testing.assert_allclose(coriolis(q0, np.ones(4), L4, M4, I4), 0.0, rtol=0, atol=ALGEBRA_ATOL)


def test_single_link():
    L, m, I = (0.3,), (2.0,), (0.01,)
    # Pendulum about its end: M = m (L/2)^2 + I exactly; C = 0.
    np.testing.assert_allclose(
        mass_matrix([0.4], L, m, I), [[2.0 * 0.15**2 + 0.01]], rtol=0, atol=ALGEBRA_ATOL
    )
    np.testing.assert_array_equal(mass_matrix_derivatives([0.4], L, m, I), np.zeros((1, 1, 1)))


@pytest.mark.parametrize(
    "call",
    [
        lambda: fk([0.1, 0.2], (0.2,)),
        lambda: fk([[0.1, 0.2]], (0.2, 0.2)),
        lambda: fk([], ()),
        lambda: jacobian([0.1, 0.2, 0.3], (0.2, 0.2)),
        lambda: mass_matrix([0.1, 0.2], (0.2, 0.2), (1.0,), (0.1, 0.1)),
        lambda: mass_matrix_derivatives([0.1, 0.2], (0.2, 0.2), (1.0, 1.0), (0.1,)),
        lambda: coriolis([0.1, 0.2], [1.0], (0.2, 0.2), (1.0, 1.0), (0.1, 0.1)),
        lambda: kinetic_energy([0.1, 0.2], [1.0, 2.0, 3.0], (0.2, 0.2), (1.0, 1.0), (0.1, 0.1)),
        lambda: two_link_mass_matrix([0.1, 0.2, 0.3], L4[:3], M4[:3], I4[:3]),
        lambda: two_link_coriolis([0.1], [1.0], (0.2,), (1.0,), (0.1,)),
    ],
)
def test_shape_validation_raises_value_error(call):
    with pytest.raises(ValueError):
        call()


def test_planar_module_does_not_import_pinocchio():
    """The reference models must stay numpy-only (checked in a fresh interpreter)."""
    import subprocess
    import sys
    from pathlib import Path

    path = Path(__file__).with_name("planar.py")
    code = (
        "import importlib.util, sys\n"
        f"spec = importlib.util.spec_from_file_location('planar_ref', {str(path)!r})\n"
        "mod = importlib.util.module_from_spec(spec)\n"
        "spec.loader.exec_module(mod)\n"
        "bad = sorted(k for k in sys.modules if k.split('.')[0] in {'pinocchio', 'coopreach'})\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-B", "-c", code], check=True)
