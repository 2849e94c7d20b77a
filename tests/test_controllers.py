"""The primary laws u_i of SPEC §3.1: formulas, storage parts and bad input (STYLE §5-6)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference.planar import fk, jacobian
from strategies import joint_states, joint_vectors

from coopreach import (
    ClosedLoop,
    DimensionError,
    DualArm,
    GainError,
    JointRegulation,
    JointTracking,
    TaskSpaceReaching,
    UnreachableTargetError,
    load_arm,
    reaching_loop,
    scenarios,
)
from coopreach.model.planar import PLANAR_ARMS
from coopreach.system.arm import check_reachable, reach_bound
from coopreach.terms import GravityCompensation

KP_TASK = np.diag([40.0, 40.0])
"""Seed 000's task stiffness [N/m]."""
KD_JOINT = np.diag([4.0, 1.0])
"""Seed 000's joint damping [N·m·s/rad]."""
X_D = np.array([0.3, 0.0])
"""Seed 000's target [m]."""

ROUNDOFF = dict(rtol=1e-12, atol=1e-12)
"""The laws are a few products of O(100) numbers: double round-off is ~1e-14 of the terms."""


@pytest.fixture(scope="module")
def arm_a():
    """Planar 2-link arm A (seed 000), base at the origin."""
    return load_arm("planar_2link_a", "end_point")


@pytest.fixture(scope="module")
def arm_4():
    """Planar 4-link arm (seed 001), base at the origin."""
    return load_arm("planar_4link", "end_point")


def _sine_reference(center, amp, omega):
    """q_d(t) = center + amp sin(ω t) with its exact derivatives."""
    center, amp = np.asarray(center, float), np.asarray(amp, float)

    def ref(t):
        s, c = np.sin(omega * t), np.cos(omega * t)
        return center + amp * s, amp * omega * c, -amp * omega ** 2 * s

    return ref


@pytest.fixture(scope="module")
def pair_4():
    """Two copies of the 4-link arm on one base."""
    left = load_arm("planar_4link", "end_point", name="left")
    right = load_arm("planar_4link", "end_point", name="right")
    return DualArm.from_arms(left, right)


@pytest.fixture(scope="module")
def pair_a(arm_a):
    """Two copies of arm A on one base: the laws are evaluated on the left arm."""
    left = load_arm("planar_2link_a", "end_point", name="left")
    right = load_arm("planar_2link_a", "end_point", name="right")
    return DualArm.from_arms(left, right)


def evaluate(system, law, t, q, v):
    """The left arm's torque, potential, dissipation and kinetic velocity under ``law``,
    from the terms the law is made of (the right arm runs the same law)."""
    loop = ClosedLoop.from_laws(system, law, law)
    s = loop.state(t, np.concatenate([q, q]), np.concatenate([v, v]), everything=True)
    mine = [term for term in loop.terms if term.part == "left"]
    n = len(q)
    tau = sum(term.torque(s) for term in mine)[:n]
    potential = sum(term.storage(s) for term in mine)
    dissipation = sum(term.dissipation(s) for term in mine)
    w = v - next((r for term in mine if (r := term.reference_velocity(0, t)) is not None), 0.0)
    return tau, potential, dissipation, w


# ---- formulas ------------------------------------------------------------------------------
@settings(max_examples=40, deadline=None, database=None)
@given(state=joint_states(2))
def test_task_space_law_is_arimotos(arm_a, pair_a, state):
    """u = −K_d v − Jᵀ K_p (x − x_d) with x, J from the closed forms 000-eq14/15."""
    q, v = state
    L = PLANAR_ARMS["planar_2link_a"].lengths
    law = TaskSpaceReaching.create(KP_TASK, KD_JOINT, X_D, n=2, k=2)
    np.testing.assert_allclose(arm_a.end_point(q), fk(q, L), rtol=0, atol=1e-14)  # round-off
    expected = -KD_JOINT @ v - jacobian(q, L).T @ KP_TASK @ (fk(q, L) - X_D)
    tau, potential, dissipation, w = evaluate(pair_a, law, 0.0, q, v)
    np.testing.assert_allclose(tau, expected, **ROUNDOFF)
    dx = fk(q, L) - X_D
    assert potential == pytest.approx(0.5 * dx @ KP_TASK @ dx, rel=1e-12, abs=1e-300)
    assert dissipation == pytest.approx(v @ KD_JOINT @ v, rel=1e-12, abs=1e-300)
    np.testing.assert_array_equal(w, v)


def test_gravity_compensation_adds_g():
    """In space the laws add g(q) (a gravity-compensation term) unless told not to; on planar
    arms g ≡ 0 and no term is added."""
    system = scenarios.get("panda-pair").system
    n, k = system.left.nv, system.task_dim
    rng = np.random.default_rng(0)
    q, v = rng.uniform(-1, 1, system.nq), rng.uniform(-1, 1, system.nv)
    g = system.gravity(q)
    for comp in (True, False):
        laws = [TaskSpaceReaching.create(60.0, np.ones(n), [0.5, 0.0, 0.6], n, k,
                                         gravity_compensation=comp),
                JointRegulation.create(np.eye(n), np.ones(n), np.zeros(n), n,
                                       gravity_compensation=comp)]
        for law in laws:
            grav = [t for t in law.terms(system, 0) if isinstance(t, GravityCompensation)]
            assert len(grav) == int(comp)
            loop = ClosedLoop.from_laws(system, law, law)
            without = ClosedLoop(system, [t for t in loop.terms
                                          if not isinstance(t, GravityCompensation)])
            np.testing.assert_allclose(loop.torques(0.0, q, v) - without.torques(0.0, q, v),
                                       g if comp else np.zeros(system.nv), **ROUNDOFF)
    planar = TaskSpaceReaching.create(KP_TASK, KD_JOINT, X_D, 2, 2)
    pair = scenarios.get("planar2-shared-base").system
    assert not any(isinstance(t, GravityCompensation) for t in planar.terms(pair, 0))


@settings(max_examples=40, deadline=None, database=None)
@given(state=joint_states(4), q_d=joint_vectors(4))
def test_joint_regulation_law(pair_4, state, q_d):
    """u = −K_d v − K_p (q − q_d); potential ½ eᵀK_p e; dissipation vᵀK_d v."""
    q, v = state
    Kp = np.array([[20.0, 2.0, 0, 0], [2.0, 10.0, 0, 0], [0, 0, 1.0, 0.1], [0, 0, 0.1, 0.5]])
    Kd = np.diag([1.5, 0.6, 0.05, 0.01])
    law = JointRegulation.create(Kp, Kd, q_d, 4)
    e = q - q_d
    tau, potential, dissipation, _ = evaluate(pair_4, law, 0.0, q, v)
    np.testing.assert_allclose(tau, -Kd @ v - Kp @ e, **ROUNDOFF)
    assert potential == pytest.approx(0.5 * e @ Kp @ e, rel=1e-12, abs=1e-300)
    assert dissipation == pytest.approx(v @ Kd @ v, rel=1e-12, abs=1e-300)


@settings(max_examples=40, deadline=None, database=None)
@given(state=joint_states(2), t=st.floats(0.0, 10.0))
def test_joint_tracking_law(arm_a, pair_a, state, t):
    """u = M q̈_d + C q̇_d − K_d ė − K_p e (001-eq2); storage uses ė = v − v_d."""
    q, v = state
    Kp, Kd = np.diag([20.0, 5.0]), KD_JOINT
    ref = _sine_reference([0.3, 0.4], [0.3, 0.2], 2.0)
    law = JointTracking.create(Kp, Kd, ref, 2)
    q_d, v_d, a_d = ref(t)
    M, C = arm_a.mass_matrix(q), arm_a.coriolis_matrix(q, v)
    expected = M @ a_d + C @ v_d - Kd @ (v - v_d) - Kp @ (q - q_d)
    tau, potential, dissipation, w = evaluate(pair_a, law, t, q, v)
    np.testing.assert_allclose(tau, expected, **ROUNDOFF)
    np.testing.assert_allclose(w, v - v_d, **ROUNDOFF)
    e = q - q_d
    assert potential == pytest.approx(0.5 * e @ Kp @ e, rel=1e-12, abs=1e-300)
    de = v - v_d
    assert dissipation == pytest.approx(de @ Kd @ de, rel=1e-12, abs=1e-300)


def test_coupling_stiffness_products():
    """K_p λ: a matrix product when n = k, k_p λ for isotropic K_p with n ≠ k (SPEC §3.2)."""
    lam = np.diag([0.5, 0.25])
    law = TaskSpaceReaching.create(np.diag([40.0, 20.0]), KD_JOINT, X_D, 2, 2)
    np.testing.assert_array_equal(law.coupling_stiffness(lam), np.diag([20.0, 5.0]))
    law4 = TaskSpaceReaching.create(100.0, np.ones(4), [0.45, 0.0], 4, 2)
    np.testing.assert_array_equal(law4.coupling_stiffness(0.5 * np.eye(4)), 50.0 * np.eye(4))
    aniso = TaskSpaceReaching.create(np.diag([100.0, 50.0]), np.ones(4), [0.45, 0.0], 4, 2)
    with pytest.raises(GainError, match=r"K_p must be isotropic \(k_p I\)"):
        aniso.coupling_stiffness(0.5 * np.eye(4))


def test_create_broadcasts_scalars_and_diagonals():
    """A scalar gain is k I and a vector is its diagonal; the stored gains are read-only."""
    law = TaskSpaceReaching.create(40.0, [4.0, 1.0], X_D, 2, 2)
    np.testing.assert_array_equal(law.Kp, KP_TASK)
    np.testing.assert_array_equal(law.Kd, KD_JOINT)
    with pytest.raises(ValueError, match="read-only"):
        law.Kp[0, 0] = 1.0


# ---- bad input -----------------------------------------------------------------------------
def _task(Kp=KP_TASK, Kd=KD_JOINT, x_d=X_D):
    return TaskSpaceReaching.create(Kp, Kd, x_d, 2, 2)


EYE2 = np.eye(2)
"""A valid 2x2 joint stiffness [N·m/rad]."""
SMALL_SINE = _sine_reference([0, 0], [0.1, 0.1], 1.0)
"""A valid tracking reference for two joints."""


def _reg(Kp=EYE2, Kd=KD_JOINT, q_d=(0.0, 0.0)):
    return JointRegulation.create(Kp, Kd, q_d, 2)


def _track(Kp=EYE2, Kd=KD_JOINT, ref=SMALL_SINE):
    return JointTracking.create(Kp, Kd, ref, 2)


LAW_BUILDERS = {"task": _task, "regulation": _reg, "tracking": _track}


@pytest.mark.parametrize("law", LAW_BUILDERS)
@pytest.mark.parametrize("which, value, match", [
    ("Kp", np.diag([40.0, 0.0]), r"Kp \(\w+ stiffness\) must be positive definite; its smallest "
                                 r"eigenvalue is 0"),
    ("Kp", np.diag([40.0, -1.0]), r"Kp \(\w+ stiffness\) must be positive definite"),
    ("Kd", np.diag([4.0, -1.0]), r"Kd \(joint damping\) must be positive definite; its smallest "
                                 r"eigenvalue is -1"),
    ("Kd", 0.0, r"Kd \(joint damping\) must be positive definite"),
    ("Kp", np.array([[40.0, 5.0], [0.0, 40.0]]), r"Kp \(\w+ stiffness\) must be symmetric; "
                                                 r"received \[\[40.0, 5.0\], \[0.0, 40.0\]\]"),
    ("Kd", np.array([[4.0, 0.0], [1.0, 1.0]]), r"Kd \(joint damping\) must be symmetric"),
])
def test_gains_not_positive_definite_or_asymmetric(law, which, value, match):
    """Gains must be symmetric positive definite (GainError, with the offending numbers)."""
    with pytest.raises(GainError, match=match):
        LAW_BUILDERS[law](**{which: value})


@pytest.mark.parametrize("law", LAW_BUILDERS)
@pytest.mark.parametrize("which, value, match", [
    ("Kp", np.eye(3), r"Kp \(\w+ stiffness\) has shape \(3, 3\), expected \(2, 2\), a scalar, "
                      r"or a diagonal of length 2"),
    ("Kd", np.ones(3), r"Kd \(joint damping\) has shape \(3,\), expected \(2, 2\)"),
    ("Kd", np.ones((2, 3)), r"Kd \(joint damping\) has shape \(2, 3\), expected \(2, 2\)"),
    ("Kp", np.diag([np.nan, 1.0]), r"Kp \(\w+ stiffness\) must be finite"),
    ("Kp", "stiff", r"Kp \(\w+ stiffness\) must be numeric; received 'stiff'"),
])
def test_gains_of_wrong_shape(law, which, value, match):
    """Gains of the wrong shape or non-finite raise DimensionError naming the gain."""
    with pytest.raises(DimensionError, match=match):
        LAW_BUILDERS[law](**{which: value})


def test_targets_and_references_of_wrong_shape():
    """x_d, q_d and the reference's outputs must have k, n and n entries."""
    with pytest.raises(DimensionError, match=r"x_d \(target\) has shape \(3,\), expected "
                                             r"\(2,\) = task dimension k"):
        _task(x_d=[0.3, 0.0, 0.0])
    with pytest.raises(DimensionError, match=r"q_d \(desired configuration\) has shape \(1,\), "
                                             r"expected \(2,\) = n joints"):
        _reg(q_d=[0.1])
    with pytest.raises(DimensionError, match=r"reference v_d\(0\) has shape \(3,\), expected"):
        _track(ref=lambda t: (np.zeros(2), np.zeros(3), np.zeros(2)))
    with pytest.raises(DimensionError, match=r"x_d \(target\) must be finite"):
        _task(x_d=[np.inf, 0.0])


def test_unreachable_target(arm_a, arm_4):
    """A target beyond the arm's reach (0.4 m for arm A) raises UnreachableTargetError."""
    origin, reach = reach_bound(arm_a)
    np.testing.assert_allclose(origin, [0.0, 0.0], atol=1e-15)  # base at the world origin
    assert reach == pytest.approx(0.4, rel=1e-12)  # L1 + L2 of arm A (SPEC §2)
    check_reachable(arm_a, np.array([0.4, 0.0]))  # on the boundary: reachable (stretched)
    law = _task(x_d=[0.5, 0.0])
    with pytest.raises(UnreachableTargetError,
                       match=r"target x_d = \[0.5, 0.0\] m is 0.5000 m from the first joint of "
                             r"arm .* reaches at most 0.4000 m; move the target closer"):
        law.check_reachable(arm_a)
    assert reach_bound(arm_4)[1] == pytest.approx(0.745, rel=1e-12)  # 0.28+0.28+0.095+0.09
    with pytest.raises(UnreachableTargetError, match=r"reaches at most 0.7450 m"):
        check_reachable(arm_4, np.array([0.0, -0.8]))


def test_unreachable_target_through_reaching_loop():
    """reaching_loop checks the target against both arms before anything runs."""
    from coopreach import scenarios

    system = scenarios.get("planar2-shared-base").system
    with pytest.raises(UnreachableTargetError, match=r"reaches at most 0.4000 m"):
        reaching_loop(system, [0.3, 0.3], KP_TASK, KD_JOINT)
