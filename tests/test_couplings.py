"""Couplings τ̄ of SPEC §3.2: springs are gradients, dampers dissipate ėᵀD_cė, 000-eq12.

Bad input: the theorem's gain conditions, unknown kinds and sign maps (STYLE §5).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import joint_vectors

from coopreach import (
    Coupling,
    DimensionError,
    GainError,
    JointRegulation,
    MirrorMapError,
    ScenarioError,
    TaskSpaceReaching,
    check_mirror_map,
    make_coupling,
    no_coupling,
    scenarios,
)
from coopreach.couplings import COUPLING_KINDS
from coopreach.model.mirror import as_sign_map, mirror_residual

H = 1e-4
"""Central-difference step [rad]. The storages are quadratic, so a central difference has no
truncation error; the round-off error is ~eps·V/H ≤ 2.2e-16·3e3 J/1e-4 ≈ 7e-9 N·m."""
FD_ATOL = 1e-7
"""Tolerance of the central differences [N·m or W]: 10× the round-off bound above."""
ROUNDOFF = dict(rtol=1e-12, atol=1e-12)
"""Products of O(100) numbers in double precision: ~1e-14 relative."""

SIGN_MAPS = {
    2: {"S=+I": [1.0, 1.0], "S=-I": [-1.0, -1.0], "S=(+,-)": [1.0, -1.0]},
    4: {"S=+I": [1.0] * 4, "S=-I": [-1.0] * 4, "S=(+,-,-,+)": [1.0, -1.0, -1.0, 1.0]},
}
"""The sign maps tried: plain synchronisation, the decks' mirror and a mixed pattern."""


def _regulation_pair(n):
    """Joint-space laws with non-diagonal symmetric positive definite gains, equal on both arms,
    so that K_c = K_p λ and D_c = K_d λ are full symmetric matrices."""
    rng = np.random.default_rng(n)
    A = rng.normal(size=(n, n))
    Kp = A @ A.T + n * np.eye(n)
    B = rng.normal(size=(n, n))
    Kd = 0.1 * (B @ B.T) + np.eye(n)
    law = JointRegulation.create(Kp, Kd, np.zeros(n), n)
    return law, JointRegulation.create(Kp, Kd, np.zeros(n), n)


def _cases(kinds):
    return [(kind, n, label) for kind in kinds for n in (2, 4) for label in SIGN_MAPS[n]]


def _coupling(kind, n, label, lam=0.5):
    law_l, law_r = _regulation_pair(n)
    Lambda = np.diag(np.linspace(5.0, 2.0, n))
    if kind == "output":
        # D_c Λ must be symmetric PSD: take D_c diagonal via a scalar-damping pair.
        law_l = JointRegulation.create(law_l.Kp, np.diag(np.linspace(1.5, 0.01, n)),
                                       np.zeros(n), n)
        law_r = JointRegulation.create(law_r.Kp, law_l.Kd, np.zeros(n), n)
    c = make_coupling(kind, law_l, law_r, lam, None, SIGN_MAPS[n][label], Lambda)
    expected_gain = lam * (law_l.Kp if kind == "spring" else law_l.Kd)  # K_p λ or K_d λ
    np.testing.assert_allclose(c.K_c, expected_gain, **ROUNDOFF)
    return c


def _states(n):
    return st.tuples(joint_vectors(n), joint_vectors(n), joint_vectors(n), joint_vectors(n))


def _grad(f, x, h=H):
    g = np.empty_like(x)
    for i in range(x.size):
        dx = np.zeros_like(x)
        dx[i] = h
        g[i] = (f(x + dx) - f(x - dx)) / (2 * h)
    return g


# ---- springs are gradients; dampers dissipate ėᵀD_cė ----------------------------------------
@pytest.mark.parametrize("kind, n, label", _cases(["spring"]))
@settings(max_examples=25, deadline=None, database=None)
@given(data=st.data())
def test_spring_torques_are_minus_the_gradient_of_its_storage(kind, n, label, data):
    """τ̄_L = −∂V_c/∂q_L and τ̄_R = −∂V_c/∂q_R (central differences on each arm)."""
    c = _coupling(kind, n, label)
    q_l, q_r, v_l, v_r = data.draw(_states(n))
    tau_l, tau_r = c.torques(q_l, q_r, v_l, v_r)
    grad_l = _grad(lambda x: c.storage(x, q_r), q_l)
    grad_r = _grad(lambda x: c.storage(q_l, x), q_r)
    np.testing.assert_allclose(tau_l, -grad_l, rtol=0, atol=FD_ATOL)
    np.testing.assert_allclose(tau_r, -grad_r, rtol=0, atol=FD_ATOL)
    e = q_l - c.sign_map * q_r
    assert c.storage(q_l, q_r) == pytest.approx(0.5 * e @ c.K_c @ e, rel=1e-12, abs=1e-300)
    assert c.dissipation(v_l, v_r) == 0.0  # a spring stores, it does not dissipate


@pytest.mark.parametrize("kind, n, label", _cases(["velocity", "output"]))
@settings(max_examples=25, deadline=None, database=None)
@given(data=st.data())
def test_damper_dissipates_exactly_edot_Dc_edot(kind, n, label, data):
    """−(τ̄_L·v_L + τ̄_R·v_R) − dV_c/dt = ėᵀ D_c ė with ė = v_L − S v_R, D_c = K_dL λ_LR."""
    c = _coupling(kind, n, label)
    q_l, q_r, v_l, v_r = data.draw(_states(n))
    tau_l, tau_r = c.torques(q_l, q_r, v_l, v_r)
    # dV_c/dt along (v_L, v_R): a central difference of the quadratic storage, exact.
    dVc = (c.storage(q_l + H * v_l, q_r + H * v_r)
           - c.storage(q_l - H * v_l, q_r - H * v_r)) / (2 * H)
    de = v_l - c.sign_map * v_r
    D_c = c.K_c  # = K_dL λ_LR, checked in _coupling
    injected = -(tau_l @ v_l + tau_r @ v_r) - dVc
    assert injected == pytest.approx(de @ D_c @ de, rel=1e-9, abs=FD_ATOL)
    assert c.dissipation(v_l, v_r) == pytest.approx(de @ D_c @ de, rel=1e-12, abs=1e-12)
    assert c.dissipation(v_l, v_r) >= 0.0


@settings(max_examples=25, deadline=None, database=None)
@given(q_l=joint_vectors(2), q_r=joint_vectors(2), v_l=joint_vectors(2), v_r=joint_vectors(2))
def test_mirror_spring_is_000_eq12(q_l, q_r, v_l, v_r):
    """S = −I: τ̄_L = −K_pL λ_LR (q_L + q_R), τ̄_R = −K_pR λ_RL (q_R + q_L) (000-eq12).

    Unequal task stiffnesses and λs that still satisfy the theorem's condition check each
    factor: K_pL λ_LR = diag(40, 20) diag(0.5, 1) = diag(20, 20) = diag(20, 40) diag(1, 0.5).
    """
    Kd = np.diag([4.0, 1.0])
    Kp_l, Kp_r = np.diag([40.0, 20.0]), np.diag([20.0, 40.0])
    lam_lr, lam_rl = np.diag([0.5, 1.0]), np.diag([1.0, 0.5])
    law_l = TaskSpaceReaching.create(Kp_l, Kd, [0.3, 0.0], 2, 2)
    law_r = TaskSpaceReaching.create(Kp_r, Kd, [0.3, 0.0], 2, 2)
    c = make_coupling("spring", law_l, law_r, lam_lr, lam_rl, sign_map=-1.0)
    assert c.proof_applies
    tau_l, tau_r = c.torques(q_l, q_r, v_l, v_r)
    np.testing.assert_allclose(tau_l, -Kp_l @ lam_lr @ (q_l + q_r), **ROUNDOFF)
    np.testing.assert_allclose(tau_r, -Kp_r @ lam_rl @ (q_r + q_l), **ROUNDOFF)
    np.testing.assert_allclose(tau_l, tau_r, **ROUNDOFF)  # both arms receive −K_c (q_L + q_R)
    np.testing.assert_array_equal(c.K_c, np.diag([20.0, 20.0]))
    s = q_l + q_r
    # 000-eq13: V_LR + V_RL = ¼ + ¼ of sᵀK_c s = ½ sᵀK_c s.
    assert c.storage(q_l, q_r) == pytest.approx(0.5 * s @ c.K_c @ s, rel=1e-12, abs=1e-300)


def test_seed_000_coupling_gain():
    """Seed 000: K_c = K_p λ = diag(40, 40) · 0.5 = diag(20, 20) N·m/rad (SPEC §4)."""
    law = TaskSpaceReaching.create(np.diag([40.0, 40.0]), np.diag([4.0, 1.0]), [0.3, 0.0], 2, 2)
    c = make_coupling("spring", law, law, 0.5)
    np.testing.assert_array_equal(c.K_left, np.diag([20.0, 20.0]))
    np.testing.assert_array_equal(c.K_right, np.diag([20.0, 20.0]))
    np.testing.assert_array_equal(c.sign_map, [-1.0, -1.0])  # default: the decks' mirror
    v = make_coupling("velocity", law, law, 0.5)
    np.testing.assert_array_equal(v.K_c, np.diag([2.0, 0.5]))  # D_c = K_d λ


def test_no_coupling_is_inert():
    """'none': zero torques, zero storage, zero dissipation ("no information sharing")."""
    law = JointRegulation.create(np.eye(3), np.eye(3), np.zeros(3), 3)
    for c in (no_coupling(3), make_coupling("none", law, law)):
        assert isinstance(c, Coupling) and c.kind == "none" and c.proof_applies
        tl, tr = c.torques(np.ones(3), -np.ones(3), np.ones(3), np.ones(3))
        np.testing.assert_array_equal(tl, np.zeros(3))
        np.testing.assert_array_equal(tr, np.zeros(3))
        assert c.storage(np.ones(3), np.ones(3)) == 0.0
        assert c.dissipation(np.ones(3), -np.ones(3)) == 0.0


# ---- the theorem's conditions -----------------------------------------------------------------
KP_TASK = np.diag([40.0, 40.0])
"""Seed 000's task stiffness [N/m]."""
KD_JOINT = np.diag([4.0, 1.0])
"""Seed 000's joint damping [N·m·s/rad]."""


def _task_pair(Kp_r=KP_TASK, Kd_r=KD_JOINT):
    law_l = TaskSpaceReaching.create(KP_TASK, KD_JOINT, [0.3, 0.0], 2, 2)
    return law_l, TaskSpaceReaching.create(Kp_r, Kd_r, [0.3, 0.0], 2, 2)


@pytest.mark.parametrize("kind, pair, lam_rl, match", [
    ("spring", dict(Kp_r=np.diag([40.0, 30.0])), None,
     r"the theorem needs K_pL λ_LR = K_pR λ_RL; received \[\[20.0, 0.0\], \[0.0, 20.0\]\] and "
     r"\[\[20.0, 0.0\], \[0.0, 15.0\]\]"),
    ("spring", {}, 0.4, r"the theorem needs K_pL λ_LR = K_pR λ_RL"),
    ("velocity", dict(Kd_r=np.diag([4.0, 2.0])), None,
     r"the theorem needs K_dL λ_LR = K_dR λ_RL; received \[\[2.0, 0.0\], \[0.0, 0.5\]\] and "
     r"\[\[2.0, 0.0\], \[0.0, 1.0\]\]"),
    ("output", {}, 0.25, r"the theorem needs K_dL λ_LR = K_dR λ_RL"),
])
def test_theorem_condition_violated(kind, pair, lam_rl, match):
    """K_pL λ_LR ≠ K_pR λ_RL (springs) or K_dL λ_LR ≠ K_dR λ_RL (dampers): GainError by
    default; with enforce_theorem=False the coupling is built and proof_applies is False."""
    law_l, law_r = _task_pair(**pair)
    with pytest.raises(GainError, match=match + r".*pass enforce_theorem=False"):
        make_coupling(kind, law_l, law_r, 0.5, lam_rl, -1.0, 5.0)
    c = make_coupling(kind, law_l, law_r, 0.5, lam_rl, -1.0, 5.0, enforce_theorem=False)
    assert c.proof_applies is False
    assert "the theorem needs" in c.note


def test_gain_condition_holds_to_round_off():
    """Gains equal to round-off (0.1·3 vs 0.3) satisfy the condition (rtol 1e-9)."""
    law_l = JointRegulation.create(np.diag([0.1 * 3, 1.0]), np.eye(2), np.zeros(2), 2)
    law_r = JointRegulation.create(np.diag([0.3, 1.0]), np.eye(2), np.zeros(2), 2)
    assert make_coupling("spring", law_l, law_r, 0.5).proof_applies


def test_other_gain_errors():
    """λ not PSD, output coupling without Λ or with D_cΛ not PSD, arms with unequal n."""
    law_l, law_r = _task_pair()
    with pytest.raises(GainError, match=r"lambda_LR must be positive semi-definite; its "
                                        r"smallest eigenvalue is -0.5"):
        make_coupling("spring", law_l, law_r, [0.5, -0.5])
    with pytest.raises(GainError, match=r"lambda_RL must be symmetric"):
        make_coupling("spring", law_l, law_r, 0.5, [[0.5, 0.1], [0.0, 0.5]])
    with pytest.raises(GainError, match=r"the output coupling needs Lambda"):
        make_coupling("output", law_l, law_r, 0.5)
    with pytest.raises(GainError, match=r"D_c Λ must be positive semi-definite"):
        make_coupling("output", law_l, law_r, 0.5, Lambda=[5.0, -1.0])
    law3 = JointRegulation.create(np.eye(3), np.eye(3), np.zeros(3), 3)
    with pytest.raises(GainError, match=r"the arms have 2 and 3 joints; couplings need equal n"):
        make_coupling("spring", law_l, law3)
    with pytest.raises(DimensionError, match=r"lambda_LR has shape \(3,\), expected \(2, 2\)"):
        make_coupling("spring", law_l, law_r, [0.5, 0.5, 0.5])


def test_unknown_coupling_kind():
    """An unknown kind raises ScenarioError listing the kinds."""
    law_l, law_r = _task_pair()
    with pytest.raises(ScenarioError, match=r"no coupling kind 'magnet'; kinds: "
                                            r"\['none', 'spring', 'velocity', 'output', 'wave'\]"):
        make_coupling("magnet", law_l, law_r)
    assert COUPLING_KINDS == ("none", "spring", "velocity", "output", "wave")  # wave: delayed only


# ---- sign maps --------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def planar_pair():
    """Seed 000's pair: two 2-link arms A on one base, mirror line the x axis."""
    return scenarios.get("planar2-shared-base").system


@pytest.fixture(scope="module")
def planar4_pair():
    """Seed 001's redundant pair at the shoulders (0, ∓0.15) m."""
    return scenarios.get("planar4-shoulders").system


def test_mirror_map_of_the_planar_pairs(planar_pair, planar4_pair):
    """S = −I mirrors the planar pairs about the x axis (to round-off)."""
    for system in (planar_pair, planar4_pair):
        n = system.left.nv
        np.testing.assert_array_equal(check_mirror_map(system, -1.0), -np.ones(n))
        assert mirror_residual(system, -np.ones(n)) < 1e-12  # fk of < 1 m arms: round-off


@pytest.mark.parametrize("S", [[-1, 1], [1, -1], [1, 1]])
def test_wrong_sign_map(planar_pair, S):
    """A sign pattern that is not the mirror (e.g. (−1, +1) on the planar pair) raises
    MirrorMapError naming S, the miss distance and the tolerance."""
    with pytest.raises(MirrorMapError, match=r"S = \[" + ", ".join(str(s) for s in S)
                       + r"\] does not mirror the right arm onto the left arm .* by up to "
                         r"[0-9.e-]+ m \(tolerance 1e-09 m\)"):
        check_mirror_map(planar_pair, S)


@pytest.mark.parametrize("S, received", [
    ([0.5, -1.0], r"\[0.5, -1.0\]"),
    ([2, 1], r"\[2, 1\]"),
    ([-1.0, -1.0, -1.0], r"\[-1.0, -1.0, -1.0\]"),
    (0.0, r"0.0"),
])
def test_sign_map_entries_must_be_plus_or_minus_one(planar_pair, S, received):
    """Entries other than ±1 (or the wrong length) raise DimensionError, everywhere."""
    match = r"sign map S must be 2 entries of \+1 or -1 \(the diagonal of S\); received " + received
    with pytest.raises(DimensionError, match=match):
        as_sign_map(S, 2)
    with pytest.raises(DimensionError, match=match):
        check_mirror_map(planar_pair, S)
    law_l, law_r = _task_pair()
    with pytest.raises(DimensionError, match=match):
        make_coupling("spring", law_l, law_r, 0.5, sign_map=S)


def test_sign_map_accepts_diagonal_matrix():
    """S may be given as its diagonal matrix."""
    np.testing.assert_array_equal(as_sign_map(np.diag([1.0, -1.0]), 2), [1.0, -1.0])
