"""Tests of coopreach.robots: Talos, Baxter and the Panda pair as DualArm models.

Scales behind the tolerances (measured over the random configurations used here):
end points |x| <= 1.3 m, |M| <= 3.7 kg m^2 with cond(M) <= 1.1e3, |g| <= 60 N m.
float64 round-off is eps = 2.2e-16; central differences use H = 1e-6 rad.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from coopreach.exceptions import FrameNotFoundError, MirrorMapError, UnknownNameError
from coopreach.model.mirror import MIRROR_TOLERANCE, check_mirror_map, mirror_residual
from coopreach.model.robot_model import load_robot_model, mimic_locks
from coopreach.robots import catalogue as robots

NAMES = ["baxter", "panda_pair", "talos"]

# The mirror maps, by the rule of coopreach.robots: an axis in the sagittal plane flips its
# angle (-1), an axis normal to it keeps it (+1).
EXPECTED_S = {
    # Talos axes z x z y z x y: only the pitch joints 4 and 7 are normal to the x-z plane.
    "talos": [-1, -1, -1, 1, -1, -1, 1],
    # Baxter s0 is vertical; s1 e0 e1 w0 w1 w2 alternate between an axis normal to the arm's
    # own vertical plane (+1) and one in it (-1); the +-45 deg mounts are mirror images.
    "baxter": [-1, 1, -1, 1, -1, 1, -1],
    # Panda joints 1 3 5 7 roll about axes in its x-z plane, joints 2 4 6 pitch about y.
    "panda_pair": [-1, 1, -1, 1, -1, 1, -1],
}
# URDF effort limits [N m], shoulder to wrist, the same on both arms.
EXPECTED_EFFORT = {
    "talos": [44.64, 22.32, 17.86, 17.86, 3.0, 6.6, 6.6],
    "baxter": [50.0, 50.0, 50.0, 50.0, 15.0, 15.0, 15.0],
    "panda_pair": [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0],
}

# Same kinematics through two pin.Model objects: round-off ~ eps * |x| ~ 3e-16 m.
FK_ATOL = 1e-12
# Central difference: round-off eps*|x|/H ~ 3e-10 m/rad, truncation H^2/6*|x'''| ~ 2e-13.
H = 1e-6
FD_ATOL = 1e-8
# aba(rnea(a)) round trip: error ~ cond(M) * eps * |a| ~ 1e3 * 2e-16 * 1 ~ 2e-13 rad/s^2.
ABA_ATOL = 1e-10
# gravity vs rnea(q, 0, 0): the same recursion summed in another order, ~ eps * |g| ~ 1e-14.
GRAVITY_ATOL = 1e-10
# Smallest |g| of one arm over the samples is 2.5 N m (Talos); 1 N m rules out g = 0.
GRAVITY_MIN = 1.0
# IK: the bound on the reaching residual [m].
IK_RESIDUAL = 1e-6
# The IK solutions keep >= 0.66 rad from every limit (Talos joint 1; Baxter 0.98, Panda
# 1.25); 0.1 rad flags a solver that slid onto a limit.
IK_LIMIT_MARGIN = 0.1


@pytest.fixture(scope="module", params=NAMES)
def name(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture(scope="module")
def systems() -> dict:
    return {n: robots.build_dual_arm(n) for n in NAMES}


@pytest.fixture(scope="module")
def system(systems: dict, name: str):
    return systems[name]


def random_q(system, rng: np.random.Generator) -> np.ndarray:
    return system.join(system.left.random_configuration(rng),
                       system.right.random_configuration(rng), "q")


def dls_ik(arm, x_d, q0, iters: int = 400, mu: float = 1e-2, k0: float = 0.1):
    """Damped least squares, clipped to the joint limits.

    The first half of the iterations also pulls toward mid-range in the null space of J
    (keeps the 7-DOF arm away from its limits); the second half polishes the residual.
    """
    lo, hi = arm.model.lowerPositionLimit, arm.model.upperPositionLimit
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    q = np.array(q0, dtype=float)
    for k in range(iters):
        e = x_d - arm.end_point(q)
        if k >= iters // 2 and np.linalg.norm(e) < 1e-12:
            break
        J = arm.jacobian(q)
        J_pinv = J.T @ np.linalg.inv(J @ J.T + mu**2 * np.eye(3))
        pull = k0 * (np.eye(arm.nv) - J_pinv @ J) @ (-(q - mid) / half**2) if k < iters // 2 else 0
        q = np.clip(q + J_pinv @ e + pull, lo, hi)
    return q, float(np.linalg.norm(x_d - arm.end_point(q)))


# --------------------------------------------------------------------------------------
# The registry and the reduced models
# --------------------------------------------------------------------------------------
def test_registry_names():
    assert robots.names() == NAMES


def test_only_the_arm_joints_are_free(system, name):
    spec = robots.get_robot(name)
    assert list(system.model.names)[1:] == list(spec.left_joints + spec.right_joints)
    assert system.nq == system.nv == 14
    assert system.ee_frames == (spec.left_ee, spec.right_ee)


def test_talos_torso_head_legs_grippers_locked(systems):
    free = set(systems["talos"].model.names)
    for locked in ("torso_1_joint", "torso_2_joint", "head_1_joint", "head_2_joint",
                   "leg_left_4_joint", "gripper_left_joint", "gripper_right_joint"):
        assert locked not in free


def test_effort_limits_from_urdf(system, name):
    np.testing.assert_array_equal(system.model.effortLimit, EXPECTED_EFFORT[name] * 2)


def test_shoulders_come_from_the_robot_tree(system, name):
    """The shoulder joint sits where the robot's own tree (at its SRDF posture) puts it."""
    spec = robots.get_robot(name)
    for side, joints in (("left", spec.left_joints), ("right", spec.right_joints)):
        placed = system.model.jointPlacements[system.model.getJointId(joints[0])]
        if spec.base_poses is None:
            full = load_robot_model(spec.source, locked_joints=mimic_locks(spec.source))
            data = full.model.createData()
            pin.forwardKinematics(full.model, data, full.q_reference)
            jid = full.model.getJointId(joints[0])
            expected = data.oMi[full.model.parents[jid]] * full.model.jointPlacements[jid]
        else:  # the Panda pair: the chosen base pose, then the Panda's own joint-1 origin
            panda = load_robot_model(spec.source, locked_joints=mimic_locks(spec.source)).model
            pose = spec.base_poses[0 if side == "left" else 1]
            expected = pose.se3() * panda.jointPlacements[panda.getJointId("panda_joint1")]
        # Two products of the same rigid transforms: round-off ~ eps * 1 m.
        assert placed.isApprox(expected, 1e-12)


def test_shoulders_are_mirror_images(system, name):
    spec = robots.get_robot(name)
    data = system.model.createData()
    pin.forwardKinematics(system.model, data, np.zeros(system.nq))
    for jl, jr in zip(spec.left_joints, spec.right_joints, strict=True):
        p_left = data.oMi[system.model.getJointId(jl)].translation
        p_right = data.oMi[system.model.getJointId(jr)].translation
        # The URDFs print mirrored origins to the same digits: equal to the mirror tolerance.
        np.testing.assert_allclose(p_left, system.mirror_plane.reflect(p_right),
                                   atol=MIRROR_TOLERANCE)


def test_with_visuals_passthrough():
    for n in ("talos", "panda_pair"):
        system = robots.build_dual_arm(n, with_visuals=True)
        assert system.visual_model is not None and system.visual_model.ngeoms > 0
    assert robots.build_dual_arm("talos").visual_model is None


# --------------------------------------------------------------------------------------
# Kinematics and dynamics of the combined models
# --------------------------------------------------------------------------------------
def test_fk_of_dual_model_equals_single_arms(system):
    rng = np.random.default_rng(1)
    for _ in range(10):
        q = random_q(system, rng)
        q_left, q_right = system.split(q, "q")
        x_left, x_right = system.end_points(q)
        np.testing.assert_allclose(x_left, system.left.end_point(q_left), atol=FK_ATOL)
        np.testing.assert_allclose(x_right, system.right.end_point(q_right), atol=FK_ATOL)


def test_jacobian_matches_central_difference(system):
    rng = np.random.default_rng(2)
    for _ in range(3):
        q = random_q(system, rng)
        J_fd = np.empty((2, 3, system.nv))
        for i in range(system.nv):
            dv = np.zeros(system.nv)
            dv[i] = H
            plus = system.end_points(pin.integrate(system.model, q, dv))
            minus = system.end_points(pin.integrate(system.model, q, -dv))
            J_fd[:, :, i] = (np.array(plus) - np.array(minus)) / (2 * H)
        J_left, J_right = system.jacobians(q)
        (sl_left, sl_right) = system.v_slices
        np.testing.assert_allclose(J_left, J_fd[0][:, sl_left], atol=FD_ATOL)
        np.testing.assert_allclose(J_right, J_fd[1][:, sl_right], atol=FD_ATOL)
        # Each hand ignores the other arm's joints.
        np.testing.assert_allclose(J_fd[0][:, sl_right], 0.0, atol=FD_ATOL)
        np.testing.assert_allclose(J_fd[1][:, sl_left], 0.0, atol=FD_ATOL)


def test_aba_inverts_rnea(system):
    rng = np.random.default_rng(3)
    data = system.model.createData()
    for _ in range(10):
        q = random_q(system, rng)
        v, a = rng.uniform(-1, 1, system.nv), rng.uniform(-1, 1, system.nv)
        tau = pin.rnea(system.model, data, q, v, a)
        np.testing.assert_allclose(system.forward_dynamics(q, v, tau), a, atol=ABA_ATOL)


def test_mass_matrix_is_block_diagonal(system):
    """With the torso locked the arms share no moving joint: CRBA leaves exact zeros."""
    rng = np.random.default_rng(4)
    sl_left, sl_right = system.v_slices
    for _ in range(5):
        q = random_q(system, rng)
        M = system.mass_matrix(q)
        assert np.all(M[sl_left, sl_right] == 0.0) and np.all(M[sl_right, sl_left] == 0.0)
        q_left, q_right = system.split(q, "q")
        # Same CRBA on the same links in two models: round-off ~ eps * |M| ~ 1e-15 kg m^2.
        np.testing.assert_allclose(M[sl_left, sl_left], system.left.mass_matrix(q_left),
                                   atol=1e-12)
        np.testing.assert_allclose(M[sl_right, sl_right], system.right.mass_matrix(q_right),
                                   atol=1e-12)


def test_gravity_equals_rnea_at_rest_and_is_not_zero(system):
    rng = np.random.default_rng(5)
    data = system.model.createData()
    zero = np.zeros(system.nv)
    for _ in range(10):
        q = random_q(system, rng)
        g = system.gravity(q)
        np.testing.assert_allclose(g, pin.rnea(system.model, data, q, zero, zero),
                                   atol=GRAVITY_ATOL)
        for g_arm in system.split(g):
            assert np.linalg.norm(g_arm) > GRAVITY_MIN


# --------------------------------------------------------------------------------------
# Mirror maps
# --------------------------------------------------------------------------------------
def test_mirror_map_derived_and_checked(system, name):
    S = robots.sign_map(name)
    np.testing.assert_array_equal(S, EXPECTED_S[name])
    np.testing.assert_array_equal(robots.derive_mirror_map(system), S)
    np.testing.assert_array_equal(check_mirror_map(system, S, samples=64, seed=7), S)
    assert robots.mirror_orientation_residual(system, S) < robots.MIRROR_ORIENTATION_TOLERANCE


def test_mirror_map_maps_the_joint_limits(system, name):
    """S maps the right arm's joint box onto the left arm's: a mirrored posture is feasible."""
    S = robots.sign_map(name)
    lo, hi = system.model.lowerPositionLimit, system.model.upperPositionLimit
    (lo_left, lo_right), (hi_left, hi_right) = system.split(lo, "q"), system.split(hi, "q")
    # Limits are copied between the arms' URDF entries digit for digit.
    np.testing.assert_allclose(lo_left, np.minimum(S * lo_right, S * hi_right), atol=1e-12)
    np.testing.assert_allclose(hi_left, np.maximum(S * lo_right, S * hi_right), atol=1e-12)


@pytest.mark.parametrize("joint", range(7))
def test_a_flipped_sign_is_caught(system, name, joint):
    S = robots.sign_map(name)
    S[joint] *= -1
    # A wrong sign moves the hand by centimetres (measured >= 0.11 m), or, for a joint whose
    # axis passes through the end point, turns it by ~ 2.8 in Frobenius norm.
    if mirror_residual(system, S) > MIRROR_TOLERANCE:
        with pytest.raises(MirrorMapError, match=r"misses the mirror image of x_R\(q\) by up to"):
            check_mirror_map(system, S)
    else:
        assert joint == 6  # only a wrist roll about the hand's own axis (Baxter, Panda)
    assert robots.mirror_orientation_residual(system, S) > 1.0


@pytest.mark.parametrize(
    "pose",
    [robots.BasePose((0.0, 0.3, 0.0), (0.0, 0.0, 0.3)),  # left base yawed 0.3 rad
     robots.BasePose((0.1, 0.3, 0.0))],                  # left base 0.1 m ahead
)
def test_no_sign_mirror_for_an_asymmetric_panda_pair(pose):
    spec = robots.get_robot("panda_pair")
    skewed = dataclasses.replace(spec, base_poses=(pose, spec.base_poses[1]))
    with pytest.raises(MirrorMapError, match=r"no sign-only mirror map: joint \d .*S = \+I"):
        robots.sign_map(skewed)


# --------------------------------------------------------------------------------------
# Start postures and targets
# --------------------------------------------------------------------------------------
def test_start_posture_inside_limits_and_not_mirrored(system, name):
    spec = robots.get_robot(name)
    q0 = spec.start_configuration(system)
    lo, hi = system.model.lowerPositionLimit, system.model.upperPositionLimit
    assert np.all(q0 > lo) and np.all(q0 < hi)
    q_left, q_right = system.split(q0, "q")
    # The synchronisation error starts at ~0.4 rad: there is something to synchronise.
    assert np.linalg.norm(q_left - robots.sign_map(name) * q_right) > 0.2


def test_target_on_mirror_plane_and_reachable(system, name):
    spec = robots.get_robot(name)
    x_d = np.array(spec.x_target)
    np.testing.assert_allclose(system.mirror_plane.reflect(x_d), x_d, atol=1e-15)
    for arm, q0 in ((system.left, spec.q_start_left), (system.right, spec.q_start_right)):
        q, residual = dls_ik(arm, x_d, q0)
        assert residual < IK_RESIDUAL
        lo, hi = arm.model.lowerPositionLimit, arm.model.upperPositionLimit
        assert np.min(np.minimum(q - lo, hi - q)) > IK_LIMIT_MARGIN


# --------------------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------------------
def test_unknown_robot():
    with pytest.raises(UnknownNameError,
                       match=r"no bimanual robot 'atlas'; registered robots: "
                             r"\['baxter', 'panda_pair', 'talos'\]"):
        robots.build_dual_arm("atlas")
    with pytest.raises(UnknownNameError, match="no bimanual robot"):
        robots.sign_map("atlas")
    with pytest.raises(LookupError):  # an unknown name is a lookup error, not a frame error
        robots.get_robot("atlas")


def test_unknown_frame():
    spec = dataclasses.replace(robots.get_robot("talos"), left_ee="gripper_left_tool")
    with pytest.raises(FrameNotFoundError, match=r"frame 'gripper_left_tool' not in model"):
        robots.build_dual_arm(spec)
    spec = dataclasses.replace(robots.get_robot("panda_pair"), right_ee="right/panda_tool")
    with pytest.raises(FrameNotFoundError, match=r"frame 'panda_tool' not in model 'panda'"):
        robots.build_dual_arm(spec)


def test_unknown_joint_to_lock():
    spec = dataclasses.replace(robots.get_robot("baxter"), locked_joints=(("head_tilt", 0.0),))
    with pytest.raises(FrameNotFoundError, match=r"joint 'head_tilt' not in model 'baxter'"):
        robots.build_dual_arm(spec)
    spec = dataclasses.replace(robots.get_robot("panda_pair"),
                               locked_joints=(("panda_finger_joint3", 0.0),))
    with pytest.raises(FrameNotFoundError, match=r"joint 'panda_finger_joint3' not in model"):
        robots.build_dual_arm(spec)


def test_unknown_arm_joint():
    spec = robots.get_robot("talos")
    spec = dataclasses.replace(spec, left_joints=spec.left_joints[:6] + ("arm_left_8_joint",))
    with pytest.raises(FrameNotFoundError, match=r"joint 'arm_left_8_joint' not in model"):
        robots.build_dual_arm(spec)
