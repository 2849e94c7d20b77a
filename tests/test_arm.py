"""coopreach.system.arm: one arm's kinematics and dynamics against closed forms and identities.

Scales the tolerances are built on (over q in [-pi, pi] rad, v, a in [-5, 5] rad/s): planar
arms |M| <= 0.44 kg·m², |C| <= 0.64 kg·m²/s, |x| <= 0.745 m, |tau| <= 5 N·m; Panda |M| <= 3.7
kg·m², |g| <= 56 N·m, |tau| <= 162 N·m. float64 eps = 2.2e-16. Every worst error quoted in a
comment was measured over 2000 random states per arm.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import planar as ref
from scipy.integrate import solve_ivp
from strategies import joint_states, joint_vectors, joint_velocities

from coopreach.model.planar import END_POINT_FRAME, PLANAR_ARMS
from coopreach.system.arm import Arm, load_arm

# --- tolerances ---------------------------------------------------------------------------
CLOSED_FORM_ATOL = 1e-13
"""M, C [kg·m², kg·m²/s], x [m], J [m/rad] vs closed form: entries <= 0.7, round-off of a few
dozen flops is ~1e-16 (measured worst 3.5e-16), so 1e-13 leaves a 300x margin."""
TORQUE_ATOL = 1e-12
"""h vs C v [N·m]: |C v| <= 5 N·m, a sum of n products; measured worst 1.8e-15."""
PLANAR_GRAVITY_ATOL = 1e-12
"""g(q) of a planar arm [N·m]: exactly 0 in exact arithmetic (weights along -z have no moment
about z); 1e-12 is round-off on moments |m g r| <= 25 N·m (measured: exactly 0)."""
ENERGY_ATOL = 1e-12
"""½ vᵀ M v [J] vs closed form: T <= 7.5 J; measured worst 2.7e-15."""
ABA_ATOL = 1e-10
"""aba(rnea(a)) - a [rad/s²]: eps · cond(M) · |tau| ~ 1e-12 for the Panda (measured 3.6e-13)."""
MINV_RTOL = 1e-11
"""computeMinverse vs inv(crba), relative to max |M⁻¹|: eps · cond(M) (measured 9e-14)."""
FD_STEP = 1e-6
"""Central-difference step along pin.integrate [rad or s]: truncation h² ~ 1e-12 is below
round-off eps/h ~ 2e-10."""
JACOBIAN_FD_ATOL = 1e-8
"""J vs central FD of x [m/rad]: round-off eps·|x|/h ~ 2e-10 (measured worst 2.6e-10)."""
SKEW_FD_ATOL = 1e-7
"""(Ṁ - 2C) + (Ṁ - 2C)ᵀ [kg·m²/s] with Ṁ by central FD: round-off eps·|M|/h <= 1e-9 for the
Panda (|M| <= 3.7), truncation h²|v|³|M'''| ~ 1e-10 (measured worst 2.8e-9)."""
YOURDFPY_ATOL = 1e-12
"""Homogeneous transform [m, -] from yourdfpy vs Pinocchio: a chain of <= 9 rigid transforms of
unit-size entries, round-off ~1e-15 (measured worst 7.8e-16)."""
YOURDFPY_SNAP = 1e-6
"""Joint angles below this [rad] are set to 0 before comparing with yourdfpy (see the test)."""
ENERGY_DRIFT_RTOL = 1e-8
"""|T(t) - T(0)| / T(0) over 2 s of torque-free motion with DOP853 (rtol 1e-11, atol 1e-12):
~1e3 steps of local error 1e-11 (measured worst 1.3e-10 over 20 random starts per arm)."""

# --- hypothesis budget ----------------------------------------------------------------------
EXAMPLES = 30
"""Examples per property and arm: each costs < 1 ms; 30 keeps the whole file under ~10 s."""
HYPOTHESIS = settings(max_examples=EXAMPLES, deadline=None, database=None)


def _params(arm: Arm):
    return PLANAR_ARMS[arm.robot.name]


def _state(data: st.DataObject, arm: Arm) -> tuple[np.ndarray, np.ndarray]:
    return data.draw(joint_states(arm.nq), label="q, v")


def central_difference(f, model: pin.Model, q: np.ndarray, dq: np.ndarray,
                       h: float = FD_STEP) -> np.ndarray:
    """(f(q ⊕ h dq) - f(q ⊖ h dq)) / 2h, on the configuration manifold."""
    return (f(pin.integrate(model, q, h * dq)) - f(pin.integrate(model, q, -h * dq))) / (2 * h)


def jacobian_fd(arm: Arm, q: np.ndarray) -> np.ndarray:
    """Central-difference Jacobian of the end point, shape (k, nv)."""
    return np.column_stack(
        [central_difference(arm.end_point, arm.model, q, e) for e in np.eye(arm.nv)]
    )


# ============================================================================================
# Planar arms against the closed forms of tests/reference/planar.py
# ============================================================================================
@HYPOTHESIS
@given(data=st.data())
def test_two_link_mass_matrix_matches_textbook_form(two_link_arm, data):
    """CRBA equals the textbook 2x2 M(q) (m_k at mid-link, centroidal I_k)."""
    p = _params(two_link_arm)
    q = data.draw(joint_vectors(2), label="q")
    np.testing.assert_allclose(
        two_link_arm.mass_matrix(q), ref.two_link_mass_matrix(q, p.lengths, p.masses, p.inertias),
        rtol=0, atol=CLOSED_FORM_ATOL,
    )


@HYPOTHESIS
@given(data=st.data())
def test_two_link_coriolis_matches_textbook_form(two_link_arm, data):
    """Pinocchio's C(q, v) equals the textbook Christoffel C of the two-link arm."""
    p = _params(two_link_arm)
    q, v = _state(data, two_link_arm)
    np.testing.assert_allclose(
        two_link_arm.coriolis_matrix(q, v),
        ref.two_link_coriolis(q, v, p.lengths, p.masses, p.inertias),
        rtol=0, atol=CLOSED_FORM_ATOL,
    )


@HYPOTHESIS
@given(data=st.data())
def test_mass_matrix_matches_closed_form(planar_arm, data):
    """M(q) equals sum_k m_k Jv_kᵀ Jv_k + I_k Jw_kᵀ Jw_k, and is symmetric positive definite."""
    p = _params(planar_arm)
    q = data.draw(joint_vectors(planar_arm.nq), label="q")
    M = planar_arm.mass_matrix(q)
    np.testing.assert_allclose(M, ref.mass_matrix(q, p.lengths, p.masses, p.inertias),
                               rtol=0, atol=CLOSED_FORM_ATOL)
    np.testing.assert_array_equal(M, M.T)  # symmetrised by construction: exact
    # Smallest eigenvalue of the arms is >= 1.7e-5 kg·m² (4-link wrist); 0 is a strict bound.
    assert np.linalg.eigvalsh(M).min() > 0


@HYPOTHESIS
@given(data=st.data())
def test_coriolis_matches_christoffel_form(planar_arm, data):
    """Pinocchio's C(q, v) equals the Christoffel-symbol C of the closed-form M(q)."""
    p = _params(planar_arm)
    q, v = _state(data, planar_arm)
    np.testing.assert_allclose(planar_arm.coriolis_matrix(q, v),
                               ref.coriolis(q, v, p.lengths, p.masses, p.inertias),
                               rtol=0, atol=CLOSED_FORM_ATOL)


@HYPOTHESIS
@given(data=st.data())
def test_nonlinear_effects_are_coriolis_without_gravity(planar_arm, data):
    """h(q, v) = C(q, v) v and g(q) = 0 for an arm in the horizontal plane (SPEC §2)."""
    p = _params(planar_arm)
    q, v = _state(data, planar_arm)
    C = ref.coriolis(q, v, p.lengths, p.masses, p.inertias)
    np.testing.assert_allclose(planar_arm.nonlinear_effects(q, v), C @ v,
                               rtol=0, atol=TORQUE_ATOL)
    np.testing.assert_allclose(planar_arm.gravity(q), 0.0, rtol=0, atol=PLANAR_GRAVITY_ATOL)
    assert planar_arm.planar and planar_arm.task_dim == 2


@HYPOTHESIS
@given(data=st.data())
def test_kinetic_energy_matches_closed_form(planar_arm, data):
    """computeKineticEnergy equals ½ vᵀ M(q) v of the closed form."""
    p = _params(planar_arm)
    q, v = _state(data, planar_arm)
    assert planar_arm.kinetic_energy(q, v) == pytest.approx(
        ref.kinetic_energy(q, v, p.lengths, p.masses, p.inertias), rel=0, abs=ENERGY_ATOL)


@HYPOTHESIS
@given(data=st.data())
def test_end_point_and_jacobian_match_closed_form(planar_arm, data):
    """x(q) is 000-eq14 (sum_j L_j u(theta_j)) and J(q) is 000-eq15, world frame."""
    p = _params(planar_arm)
    q = data.draw(joint_vectors(planar_arm.nq), label="q")
    np.testing.assert_allclose(planar_arm.end_point(q), ref.fk(q, p.lengths),
                               rtol=0, atol=CLOSED_FORM_ATOL)
    np.testing.assert_allclose(planar_arm.jacobian(q), ref.jacobian(q, p.lengths),
                               rtol=0, atol=CLOSED_FORM_ATOL)


def test_two_link_end_point_formula_at_known_angles():
    """000-eq14 at the deck's initial postures: (-90°, 0°) -> (0, -0.4), (80°, 0°) -> 0.4 u(80°)."""
    arm = load_arm("planar_2link_a", END_POINT_FRAME)
    np.testing.assert_allclose(arm.end_point(np.radians([-90.0, 0.0])), [0.0, -0.4],
                               rtol=0, atol=CLOSED_FORM_ATOL)
    expected = 0.4 * np.array([math.cos(math.radians(80)), math.sin(math.radians(80))])
    np.testing.assert_allclose(arm.end_point(np.radians([80.0, 0.0])), expected,
                               rtol=0, atol=CLOSED_FORM_ATOL)


# ============================================================================================
# Base placement
# ============================================================================================
@pytest.fixture(scope="module", params=[-0.15, 0.15], ids=["left_shoulder", "right_shoulder"])
def shifted_arm(request, planar_arm) -> tuple[Arm, Arm, np.ndarray]:
    """(arm at the origin, the same arm with its base at (0, ±0.15, 0), the offset)."""
    offset = np.array([0.0, request.param, 0.0])
    moved = load_arm(planar_arm.robot.name, END_POINT_FRAME, base_placement=offset)
    return planar_arm, moved, offset


@HYPOTHESIS
@given(data=st.data())
def test_base_translation_shifts_end_point(shifted_arm, data):
    """With the base at (0, ±0.15, 0) the end point shifts by the offset; J and M do not change."""
    arm, moved, offset = shifted_arm
    q = data.draw(joint_vectors(arm.nq), label="q")
    p = _params(arm)
    np.testing.assert_allclose(moved.end_point(q), ref.fk(q, p.lengths) + offset[:2],
                               rtol=0, atol=CLOSED_FORM_ATOL)
    np.testing.assert_allclose(moved.jacobian(q), arm.jacobian(q), rtol=0, atol=CLOSED_FORM_ATOL)
    np.testing.assert_allclose(moved.mass_matrix(q), arm.mass_matrix(q),
                               rtol=0, atol=CLOSED_FORM_ATOL)
    assert moved.planar and moved.task_dim == 2


@HYPOTHESIS
@given(data=st.data(), yaw=st.floats(-math.pi, math.pi))
def test_base_rotation_about_z_adds_to_first_angle(planar_arm, data, yaw):
    """A base rotated by yaw about z and shifted: x(q) = t + fk(q + yaw e_1) (4x4 input)."""
    q = data.draw(joint_vectors(planar_arm.nq), label="q")
    T = np.eye(4)
    T[:3, :3] = pin.utils.rotate("z", yaw)
    T[:3, 3] = (0.05, -0.15, 0.2)
    moved = load_arm(planar_arm.robot.name, END_POINT_FRAME, base_placement=T)
    q_shift = q.copy()
    q_shift[0] += yaw
    np.testing.assert_allclose(moved.end_point(q),
                               T[:2, 3] + ref.fk(q_shift, _params(planar_arm).lengths),
                               rtol=0, atol=CLOSED_FORM_ATOL)
    assert moved.planar


# ============================================================================================
# Pinocchio identities, on the three planar arms and the Panda
# ============================================================================================
@HYPOTHESIS
@given(data=st.data())
def test_aba_inverts_rnea(serial_arm, data):
    """aba(q, v, rnea(q, v, a)) == a."""
    q, v = _state(data, serial_arm)
    a = data.draw(joint_velocities(serial_arm.nv), label="a")
    tau = serial_arm.inverse_dynamics(q, v, a)
    np.testing.assert_allclose(serial_arm.forward_dynamics(q, v, tau), a, rtol=0, atol=ABA_ATOL)


@HYPOTHESIS
@given(data=st.data())
def test_minverse_is_inverse_of_crba(serial_arm, data):
    """pin.computeMinverse(q) == inv(crba(q))."""
    q = data.draw(joint_vectors(serial_arm.nq), label="q")
    Minv = pin.computeMinverse(serial_arm.model, serial_arm.model.createData(), q)
    expected = np.linalg.inv(serial_arm.mass_matrix(q))
    np.testing.assert_allclose(Minv, expected, rtol=0,
                               atol=MINV_RTOL * np.abs(expected).max())


@HYPOTHESIS
@given(data=st.data())
def test_mdot_minus_two_c_is_skew(serial_arm, data):
    """Ṁ - 2C is skew-symmetric, with Ṁ = dM(q(t))/dt by a central difference along v."""
    q, v = _state(data, serial_arm)
    Mdot = central_difference(serial_arm.mass_matrix, serial_arm.model, q, v)
    S = Mdot - 2.0 * serial_arm.coriolis_matrix(q, v)
    np.testing.assert_allclose(S + S.T, 0.0, rtol=0, atol=SKEW_FD_ATOL)


@HYPOTHESIS
@given(data=st.data())
def test_jacobian_is_derivative_of_end_point(serial_arm, data):
    """J(q) equals the central difference of x(q) along each joint, through pin.integrate."""
    q = data.draw(joint_vectors(serial_arm.nq), label="q")
    np.testing.assert_allclose(serial_arm.jacobian(q), jacobian_fd(serial_arm, q),
                               rtol=0, atol=JACOBIAN_FD_ATOL)


@HYPOTHESIS
@given(data=st.data())
def test_forward_kinematics_agrees_with_yourdfpy(serial_arm, yourdfpy_fk, data):
    """yourdfpy's FK of the same URDF file gives Pinocchio's end-frame placement."""
    q = data.draw(joint_vectors(serial_arm.nq), label="q")
    # trimesh (under yourdfpy) drops every edge transform within 1e-8 of identity when it
    # composes a path, so 0 < |q_i| < 1e-8 reads as q_i = 0 there: snap such angles to 0.
    q = np.where(np.abs(q) < YOURDFPY_SNAP, 0.0, q)
    # Joints locked in the Pinocchio model (Panda's fingers) stay at yourdfpy's default 0.
    cfg = dict(zip(list(serial_arm.model.names)[1:], q, strict=True))
    T = yourdfpy_fk(serial_arm.robot.urdf_path, cfg, serial_arm.ee_frame)
    np.testing.assert_allclose(T, serial_arm.placement(q).homogeneous,
                               rtol=0, atol=YOURDFPY_ATOL)


# ============================================================================================
# Panda: a 3-D arm with gravity
# ============================================================================================
def test_panda_is_a_seven_joint_spatial_arm(panda_arm):
    """The fingers are locked, 7 revolute joints remain, k = 3 and gravity is -9.81 z."""
    assert (panda_arm.nq, panda_arm.nv) == (7, 7)
    assert not panda_arm.planar and panda_arm.task_dim == 3
    assert panda_arm.jacobian(np.zeros(7)).shape == (3, 7)
    np.testing.assert_array_equal(panda_arm.model.gravity.linear, [0.0, 0.0, -9.81])


@HYPOTHESIS
@given(data=st.data())
def test_panda_gravity_and_nonlinear_effects_are_rnea(panda_arm, data):
    """g(q) = rnea(q, 0, 0) and h(q, v) = rnea(q, v, 0); g is not zero for a spatial arm."""
    q, v = _state(data, panda_arm)
    d, zero = panda_arm.model.createData(), np.zeros(7)
    g = panda_arm.gravity(q)
    # 1e-12 N·m: same recursion, round-off on |g| <= 56 N·m (measured exactly equal).
    np.testing.assert_allclose(g, pin.rnea(panda_arm.model, d, q, zero, zero), rtol=0, atol=1e-12)
    # 1e-11 N·m: |h| <= 162 N·m, the same recursion, measured worst 2.8e-14.
    np.testing.assert_allclose(panda_arm.nonlinear_effects(q, v),
                               pin.rnea(panda_arm.model, d, q, v, zero), rtol=0, atol=1e-11)
    # Joint 2 lifts the whole arm: |g_2| >= 1 N·m unless the arm is (nearly) upright; check
    # only that gravity is felt somewhere (Panda's links weigh ~18 kg in total).
    assert np.abs(g).max() > 0.1


# ============================================================================================
# Torque-free motion conserves kinetic energy
# ============================================================================================
@pytest.mark.parametrize("seed", [0, 1])
def test_torque_free_motion_conserves_kinetic_energy(planar_arm, seed):
    """With τ = 0 and g = 0, T = ½ vᵀ M v is constant; DOP853 integrates 2 s from a random state."""
    n = planar_arm.nv
    rng = np.random.default_rng(seed)
    q0, v0 = rng.uniform(-np.pi, np.pi, n), rng.uniform(-5.0, 5.0, n)
    zero = np.zeros(n)

    def rhs(_t, y):
        return np.concatenate([y[n:], planar_arm.forward_dynamics(y[:n], y[n:], zero)])

    sol = solve_ivp(rhs, (0.0, 2.0), np.concatenate([q0, v0]), method="DOP853",
                    rtol=1e-11, atol=1e-12, t_eval=np.linspace(0.0, 2.0, 101))
    assert sol.success, sol.message
    T0 = planar_arm.kinetic_energy(q0, v0)
    T = np.array([planar_arm.kinetic_energy(y[:n], y[n:]) for y in sol.y.T])
    assert np.abs(T - T0).max() / T0 < ENERGY_DRIFT_RTOL
    assert np.ptp(sol.y[:n], axis=1).max() > 1.0  # the arm really moved (> 1 rad)


# ============================================================================================
# One-joint pendulum: a sanity case with gravity in the plane of motion
# ============================================================================================
PENDULUM_MASS, PENDULUM_LENGTH, GRAVITY = 1.3, 0.5, 9.81
PENDULUM_URDF = f"""<?xml version="1.0"?>
<robot name="pendulum">
  <link name="base"/>
  <link name="bob">
    <inertial>
      <origin xyz="0 0 {-PENDULUM_LENGTH}"/>
      <mass value="{PENDULUM_MASS}"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <link name="tip"/>
  <joint name="hinge" type="revolute">
    <parent link="base"/>
    <child link="bob"/>
    <axis xyz="0 1 0"/>
    <limit effort="10" velocity="10" lower="-4" upper="4"/>
  </joint>
  <joint name="tip_joint" type="fixed">
    <parent link="bob"/>
    <child link="tip"/>
    <origin xyz="0 0 {-PENDULUM_LENGTH}"/>
  </joint>
</robot>
"""


@pytest.fixture(scope="module")
def pendulum(tmp_path_factory) -> Arm:
    """A point mass m on a massless rod of length l, hinged about y, hanging along -z."""
    path = tmp_path_factory.mktemp("pendulum") / "pendulum.urdf"
    path.write_text(PENDULUM_URDF)
    return load_arm(path, "tip")


@HYPOTHESIS
@given(q=st.floats(-math.pi, math.pi), v=st.floats(-5, 5), tau=st.floats(-10, 10))
def test_pendulum_aba_matches_closed_form(pendulum, q, v, tau):
    """aba = (τ - m g l sin q) / (m l²) and the tip is at (-l sin q, 0, -l cos q)."""
    m, l, g = PENDULUM_MASS, PENDULUM_LENGTH, GRAVITY
    a = pendulum.forward_dynamics([q], [v], [tau])
    # 1e-12 rad/s²: |a| <= 50 rad/s², a handful of flops (round-off ~1e-14).
    np.testing.assert_allclose(a, [(tau - m * g * l * math.sin(q)) / (m * l**2)],
                               rtol=0, atol=1e-12)
    # 1e-15 m: one rotation of a 0.5 m vector.
    np.testing.assert_allclose(pendulum.end_point([q]),
                               [-l * math.sin(q), 0.0, -l * math.cos(q)], rtol=0, atol=1e-15)
    assert not pendulum.planar and pendulum.task_dim == 3
