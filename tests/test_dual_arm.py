"""coopreach.system.dual_arm: two arms in one model agree with the two arms on their own.

Scales (q in [-pi, pi] rad, v, a, tau in [-5, 5]): planar |M| <= 0.34 kg·m², Panda |M| <= 3.7
kg·m², Talos arms |M| <= 2.4 kg·m²; |x| <= 1.2 m; |tau| <= 171 N·m (Panda pair). Every worst
error quoted below was measured over 1000 random states per dual arm.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import joint_vectors, joint_velocities

from coopreach.exceptions import CoopreachError, DimensionError
from coopreach.model.planar import END_POINT_FRAME
from coopreach.model.robot_model import load_robot_model
from coopreach.system.arm import load_arm
from coopreach.system.dual_arm import LEFT_PREFIX, RIGHT_PREFIX, DualArm

# --- tolerances ---------------------------------------------------------------------------
SAME_RECURSION_ATOL = 1e-12
"""Combined vs single-arm M [kg·m²], x [m], J [m/rad], h, g [N·m]: the same recursions on the
same subtree, so equal up to round-off on entries <= 171 (measured worst 2.8e-14)."""
ABA_ATOL = 1e-9
"""aba(rnea(a)) - a and two-arm vs one-arm accelerations [rad/s²]: round-off eps · cond(M) · |τ|
with |τ| <= 171 N·m (measured worst 7.4e-13, Panda pair), 1000x margin."""
FD_STEP = 1e-6
"""Central-difference step along pin.integrate [rad]: truncation h² ~ 1e-12 below round-off."""
JACOBIAN_FD_ATOL = 1e-8
"""J vs central FD of x [m/rad]: round-off eps·|x|/h ~ 3e-10 (measured worst 2.4e-10)."""

EXAMPLES = 25
"""Hypothesis examples per property: each costs < 2 ms."""
HYPOTHESIS = settings(max_examples=EXAMPLES, deadline=None, database=None)

TALOS_LEFT = [f"arm_left_{i}_joint" for i in range(1, 8)]
TALOS_RIGHT = [f"arm_right_{i}_joint" for i in range(1, 8)]
TALOS_EE = ("gripper_left_base_link", "gripper_right_base_link")


# --------------------------------------------------------------------------------------------
# Fixtures
# --------------------------------------------------------------------------------------------
COPIES = ("planar_2link_b", "planar_4link", "panda")
"""The URDFs combined with two copies of themselves by DualArm.from_arms."""
_BUILT: dict[str, DualArm] = {}


def _two_copies(name: str, planar_dual_arm: DualArm) -> DualArm:
    """Two copies of one URDF combined with DualArm.from_arms, built once per module.

    planar_2link_b: the conftest pair at the shoulders (0, ∓0.15); planar_4link: both bases at
    the origin (seed 000's layout); panda: two 3-D arms at (0, ∓0.4, 0), the right one turned
    by 180° about z.
    """
    if name == "planar_2link_b":
        return planar_dual_arm
    if name not in _BUILT:
        if name == "planar_4link":
            left = load_arm("planar_4link", END_POINT_FRAME, name="left")
            right = load_arm("planar_4link", END_POINT_FRAME, name="right")
        else:
            fingers = {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
            left = load_arm("panda", "panda_hand", name="left", locked_joints=fingers,
                            base_placement=(0.0, -0.4, 0.0))
            turned = pin.SE3(pin.utils.rotate("z", math.pi), np.array([0.0, 0.4, 0.0]))
            right = load_arm("panda", "panda_hand", name="right", locked_joints=fingers,
                             base_placement=turned)
        _BUILT[name] = DualArm.from_arms(left, right)
    return _BUILT[name]


def _talos() -> DualArm:
    """Talos's two 7-joint arms (everything else locked at the SRDF posture), built once."""
    if "talos" not in _BUILT:
        robot = load_robot_model("talos", active_joints=TALOS_LEFT + TALOS_RIGHT)
        _BUILT["talos"] = DualArm.from_robot(robot, TALOS_LEFT, TALOS_RIGHT, *TALOS_EE)
    return _BUILT["talos"]


@pytest.fixture(scope="module", params=COPIES)
def copies(request, planar_dual_arm) -> DualArm:
    """Each pair of copies of one URDF (see :func:`_two_copies`)."""
    return _two_copies(request.param, planar_dual_arm)


@pytest.fixture(scope="module")
def talos() -> DualArm:
    """Talos's two arms via DualArm.from_robot."""
    return _talos()


@pytest.fixture(scope="module", params=[*COPIES, "talos"])
def dual(request, planar_dual_arm) -> DualArm:
    """Every dual arm above: the from_arms copies, then Talos."""
    return _talos() if request.param == "talos" else _two_copies(request.param, planar_dual_arm)


def _stacked(data: st.DataObject, dual: DualArm, strategy, label: str):
    left = data.draw(strategy(dual.left.nq), label=f"{label}_left")
    right = data.draw(strategy(dual.right.nq), label=f"{label}_right")
    return left, right, dual.join(left, right, kind="q")


def _block_diag(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    out = np.zeros((A.shape[0] + B.shape[0], A.shape[1] + B.shape[1]))
    out[: A.shape[0], : A.shape[1]] = A
    out[A.shape[0]:, A.shape[1]:] = B
    return out


# --------------------------------------------------------------------------------------------
# Structure
# --------------------------------------------------------------------------------------------
def test_from_arms_prefixes_names_and_stacks_left_then_right(copies):
    n = copies.left.nv
    assert copies.nq == copies.nv == 2 * n == copies.left.nv + copies.right.nv
    assert copies.q_slices == (slice(0, n), slice(n, 2 * n)) == copies.v_slices
    names = list(copies.model.names)[1:]
    assert names == ([LEFT_PREFIX + j for j in list(copies.left.model.names)[1:]]
                     + [RIGHT_PREFIX + j for j in list(copies.right.model.names)[1:]])
    assert copies.ee_frames == (LEFT_PREFIX + copies.left.ee_frame,
                                RIGHT_PREFIX + copies.right.ee_frame)
    assert copies.task_dim == copies.left.task_dim == copies.right.task_dim
    assert copies.planar == copies.left.planar


def test_talos_arms_are_two_seven_joint_arms(talos):
    assert (talos.nq, talos.nv, talos.task_dim) == (14, 14, 3)
    assert talos.q_slices == (slice(0, 7), slice(7, 14))
    assert not talos.planar
    assert list(talos.model.names)[1:] == TALOS_LEFT + TALOS_RIGHT


# --------------------------------------------------------------------------------------------
# Combined quantities equal the single arms'
# --------------------------------------------------------------------------------------------
@HYPOTHESIS
@given(data=st.data())
def test_mass_matrix_is_block_diagonal_of_single_arms(dual, data):
    """M(q) = blockdiag(M_left(q_L), M_right(q_R)): the arms share no moving body."""
    qL, qR, q = _stacked(data, dual, joint_vectors, "q")
    M = dual.mass_matrix(q)
    expected = _block_diag(dual.left.mass_matrix(qL), dual.right.mass_matrix(qR))
    np.testing.assert_allclose(M, expected, rtol=0, atol=SAME_RECURSION_ATOL)
    n = dual.left.nv
    np.testing.assert_array_equal(M[:n, n:], 0.0)  # no shared body: exactly zero
    np.testing.assert_array_equal(M, M.T)


@HYPOTHESIS
@given(data=st.data())
def test_end_points_and_jacobians_equal_single_arms(dual, data):
    """x_i and J_i of the combined model are those of arm i on its own."""
    qL, qR, q = _stacked(data, dual, joint_vectors, "q")
    xL, xR = dual.end_points(q)
    JL, JR = dual.jacobians(q)
    assert xL.shape == (dual.task_dim,) and JL.shape == (dual.task_dim, dual.left.nv)
    np.testing.assert_allclose(xL, dual.left.end_point(qL), rtol=0, atol=SAME_RECURSION_ATOL)
    np.testing.assert_allclose(xR, dual.right.end_point(qR), rtol=0, atol=SAME_RECURSION_ATOL)
    np.testing.assert_allclose(JL, dual.left.jacobian(qL), rtol=0, atol=SAME_RECURSION_ATOL)
    np.testing.assert_allclose(JR, dual.right.jacobian(qR), rtol=0, atol=SAME_RECURSION_ATOL)


@HYPOTHESIS
@given(data=st.data())
def test_dynamics_equal_single_arms(dual, data):
    """h, g and one ABA call of the combined model equal the stacked single-arm ones."""
    qL, qR, q = _stacked(data, dual, joint_vectors, "q")
    vL, vR, v = _stacked(data, dual, joint_velocities, "v")
    tL, tR, tau = _stacked(data, dual, joint_velocities, "tau")
    np.testing.assert_allclose(
        dual.nonlinear_effects(q, v),
        dual.join(dual.left.nonlinear_effects(qL, vL), dual.right.nonlinear_effects(qR, vR)),
        rtol=0, atol=SAME_RECURSION_ATOL)
    np.testing.assert_allclose(dual.gravity(q),
                               dual.join(dual.left.gravity(qL), dual.right.gravity(qR)),
                               rtol=0, atol=SAME_RECURSION_ATOL)
    np.testing.assert_allclose(
        dual.forward_dynamics(q, v, tau),
        dual.join(dual.left.forward_dynamics(qL, vL, tL),
                  dual.right.forward_dynamics(qR, vR, tR)),
        rtol=0, atol=ABA_ATOL)


def test_planar_pair_end_points_are_shifted_by_the_shoulders(planar_dual_arm):
    """At q = 0 both arms of the shoulder pair point along +x from (0, ∓0.15)."""
    xL, xR = planar_dual_arm.end_points(np.zeros(4))
    # 1e-15 m: a sum of two 0.28 m links and one offset.
    np.testing.assert_allclose(xL, [0.56, -0.15], rtol=0, atol=1e-15)
    np.testing.assert_allclose(xR, [0.56, 0.15], rtol=0, atol=1e-15)


# --------------------------------------------------------------------------------------------
# Identities on the combined model
# --------------------------------------------------------------------------------------------
@HYPOTHESIS
@given(data=st.data())
def test_aba_inverts_rnea_on_combined_model(dual, data):
    """aba(q, v, rnea(q, v, a)) == a for both arms at once."""
    _, _, q = _stacked(data, dual, joint_vectors, "q")
    _, _, v = _stacked(data, dual, joint_velocities, "v")
    _, _, a = _stacked(data, dual, joint_velocities, "a")
    tau = pin.rnea(dual.model, dual.model.createData(), q, v, a)
    np.testing.assert_allclose(dual.forward_dynamics(q, v, tau), a, rtol=0, atol=ABA_ATOL)


@HYPOTHESIS
@given(data=st.data())
def test_jacobians_are_derivatives_of_end_points(dual, data):
    """Central FD of (x_L, x_R) along every stacked joint: [[J_L, 0], [0, J_R]]."""
    _, _, q = _stacked(data, dual, joint_vectors, "q")

    def x(qq):
        return np.concatenate(dual.end_points(qq))

    fd = np.column_stack([
        (x(dual.integrate(q, FD_STEP * e)) - x(dual.integrate(q, -FD_STEP * e))) / (2 * FD_STEP)
        for e in np.eye(dual.nv)
    ])
    np.testing.assert_allclose(fd, _block_diag(*dual.jacobians(q)), rtol=0,
                               atol=JACOBIAN_FD_ATOL)


# --------------------------------------------------------------------------------------------
# Stacked state: split / join
# --------------------------------------------------------------------------------------------
@HYPOTHESIS
@given(data=st.data(), kind=st.sampled_from(["q", "v"]))
def test_split_join_round_trip(dual, data, kind):
    """join(split(x)) == x and split(join(l, r)) == (l, r), exactly, for q and v."""
    left = data.draw(joint_vectors(dual.left.nq), label="left")
    right = data.draw(joint_vectors(dual.right.nq), label="right")
    x = dual.join(left, right, kind=kind)
    assert x.shape == (dual.nq if kind == "q" else dual.nv,)
    back = dual.split(x, kind=kind)
    np.testing.assert_array_equal(back[0], left)
    np.testing.assert_array_equal(back[1], right)
    np.testing.assert_array_equal(dual.join(*back, kind=kind), x)


@HYPOTHESIS
@given(data=st.data(), steps=st.integers(1, 5))
def test_split_of_a_time_series(dual, data, steps):
    """split works on the last axis of a (T, nv) trajectory array."""
    rows = [dual.join(data.draw(joint_velocities(dual.left.nv)),
                      data.draw(joint_velocities(dual.right.nv))) for _ in range(steps)]
    X = np.array(rows)
    L, R = dual.split(X)
    assert L.shape == (steps, dual.left.nv) and R.shape == (steps, dual.right.nv)
    for row, left, right in zip(X, L, R, strict=True):
        np.testing.assert_array_equal(np.concatenate([left, right]), row)


def test_join_copies_its_inputs(planar_dual_arm):
    left, right = np.array([0.1, 0.2]), np.array([0.3, 0.4])
    x = planar_dual_arm.join(left, right)
    x[0] = 9.0
    assert left[0] == 0.1


# --------------------------------------------------------------------------------------------
# Wrong shapes
# --------------------------------------------------------------------------------------------
def _check(excinfo) -> None:
    assert isinstance(excinfo.value, CoopreachError) and isinstance(excinfo.value, ValueError)


@pytest.mark.parametrize("kind", ["q", "v"])
@pytest.mark.parametrize(
    "left, right, side, shape",
    [([0.1, 0.2, 0.3], [0.1, 0.2], "left", r"\(3,\)"),
     ([0.1, 0.2], [0.1], "right", r"\(1,\)"),
     ([[0.1, 0.2]], [0.1, 0.2], "left", r"\(1, 2\)")],
)
def test_join_rejects_wrong_shapes(planar_dual_arm, kind, left, right, side, shape):
    with pytest.raises(DimensionError,
                       match=rf"^{kind} for arm '{side}' has shape {shape}, expected \(2,\)"
                       ) as exc:
        planar_dual_arm.join(left, right, kind=kind)
    _check(exc)


def test_join_rejects_non_finite(planar_dual_arm):
    with pytest.raises(DimensionError, match=r"v for arm 'right' must be finite") as exc:
        planar_dual_arm.join([0.0, 0.0], [math.nan, 0.0])
    _check(exc)


STACKED_CALLS = {
    "end_points": lambda d, q, v: d.end_points(q),
    "jacobians": lambda d, q, v: d.jacobians(q),
    "mass_matrix": lambda d, q, v: d.mass_matrix(q),
    "gravity": lambda d, q, v: d.gravity(q),
    "nonlinear_effects_q": lambda d, q, v: d.nonlinear_effects(q, np.zeros(4)),
    "nonlinear_effects_v": lambda d, q, v: d.nonlinear_effects(np.zeros(4), v),
    "forward_dynamics_tau": lambda d, q, v: d.forward_dynamics(np.zeros(4), np.zeros(4), v),
}


@pytest.mark.parametrize("bad, message", [
    (np.zeros(3), r"has shape \(3,\), expected \(4,\) = n[qv]_left \+ n[qv]_right"),
    (np.zeros(5), r"has shape \(5,\), expected \(4,\)"),
    (np.zeros((2, 2)), r"has shape \(2, 2\), expected \(4,\)"),
    (np.array([0.0, 0.0, 0.0, math.inf]), r"must be finite"),
], ids=["short", "long", "matrix", "inf"])
@pytest.mark.parametrize("method", sorted(STACKED_CALLS))
def test_stacked_methods_reject_wrong_shapes(planar_dual_arm, method, bad, message):
    what = "stacked tau" if method.endswith("tau") else (
        "stacked v" if method.endswith("_v") else "stacked q")
    with pytest.raises(DimensionError, match=rf"^{what} {message}") as exc:
        STACKED_CALLS[method](planar_dual_arm, bad, bad)
    _check(exc)


@pytest.mark.parametrize("size", [3, 5])
def test_split_rejects_wrong_length(planar_dual_arm, size):
    with pytest.raises(DimensionError, match=r"expected \(\.\.\., 4\)"):
        planar_dual_arm.split(np.zeros(size))


def test_integrate_rejects_wrong_shapes(planar_dual_arm):
    with pytest.raises(DimensionError, match=r"stacked q has shape \(3,\)"):
        planar_dual_arm.integrate(np.zeros(3), np.zeros(4))


@pytest.mark.parametrize("name", ["panda-pair", "talos-arms", "baxter-arms"])
def test_gravity_potentials_sum_the_arms_bodies(name):
    """P_L + P_R equals Pinocchio's potential energy of the whole model up to a constant (the
    bodies no arm joint moves), and each P_i is the direct sum −Σ m g·c over the arm's
    bodies. 1e-12 relative: a sum of 7-14 products of O(10) kg, O(1) m, 9.81 m/s²."""
    import pinocchio as pin

    from coopreach import scenarios

    system = scenarios.get(name).system
    model, model_data = system.model, system.model.createData()
    rng = np.random.default_rng(5)
    offsets = []
    for _ in range(8):
        q = pin.randomConfiguration(model, -np.ones(system.nq), np.ones(system.nq))
        q = q + 0.01 * rng.standard_normal(system.nq)
        P = system.gravity_potentials(q)
        pin.forwardKinematics(model, model_data, q)
        g = np.asarray(model.gravity.linear)
        for side, joints in enumerate(system.joint_names):
            direct = 0.0
            for jname in joints:
                j = model.getJointId(jname)
                inertia = model.inertias[j]
                direct -= inertia.mass * float(g @ model_data.oMi[j].act(inertia.lever))
            assert P[side] == pytest.approx(direct, rel=1e-12, abs=1e-12)
        offsets.append(pin.computePotentialEnergy(model, model_data, q) - sum(P))
    assert np.ptp(offsets) <= 1e-12 * max(1.0, np.abs(offsets).max())
