"""coopreach.model: bad input raises the package's own exceptions, with useful messages.

Every error must be a :class:`CoopreachError` *and* the natural built-in exception
(``ValueError`` for bad values, ``LookupError`` for unknown names), and its message must say
what was received (checked with ``match=``).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from coopreach.arm import load_arm
from coopreach.exceptions import CoopreachError, DimensionError, FrameNotFoundError, ModelError
from coopreach.model import (
    as_placement,
    builtin_urdf_path,
    example_robot_names,
    frame_id,
    load_robot_model,
)

NATURAL_BUILTIN = {ModelError: ValueError, DimensionError: ValueError,
                   FrameNotFoundError: LookupError}
"""The built-in exception each coopreach error must also be."""


def assert_coopreach_error(excinfo: pytest.ExceptionInfo, kind: type) -> None:
    """The raised error is exactly ``kind``, a CoopreachError and the natural built-in."""
    assert type(excinfo.value) is kind
    assert isinstance(excinfo.value, CoopreachError)
    assert isinstance(excinfo.value, NATURAL_BUILTIN[kind])


def test_exception_hierarchy():
    """Each error class derives from CoopreachError and its natural built-in."""
    for kind, builtin in NATURAL_BUILTIN.items():
        assert issubclass(kind, CoopreachError) and issubclass(kind, builtin)


# --------------------------------------------------------------------------------------------
# Small URDFs written into tmp_path
# --------------------------------------------------------------------------------------------
GOOD_LINK1 = """<inertial>
      <origin xyz="0.1 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>"""
GOOD_LINK2 = GOOD_LINK1.replace('value="1.0"', 'value="0.5"')


def two_link_urdf(link1: str = GOOD_LINK1, link2: str = GOOD_LINK2) -> str:
    """A planar two-link arm whose link bodies (the <inertial> blocks) can be swapped."""
    return f"""<?xml version="1.0"?>
<robot name="tiny">
  <link name="base"/>
  <link name="link1">
    {link1}
  </link>
  <link name="link2">
    {link2}
  </link>
  <link name="tip"/>
  <joint name="joint1" type="revolute">
    <parent link="base"/><child link="link1"/>
    <axis xyz="0 0 1"/><limit effort="1" velocity="1" lower="-3" upper="3"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0.2 0 0"/>
    <axis xyz="0 0 1"/><limit effort="1" velocity="1" lower="-3" upper="3"/>
  </joint>
  <joint name="tip_joint" type="fixed">
    <parent link="link2"/><child link="tip"/><origin xyz="0.2 0 0"/>
  </joint>
</robot>
"""


def write(tmp_path: Path, text: str, name: str = "tiny.urdf") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_valid_small_urdf_loads(tmp_path):
    """The template the bad cases are derived from is itself valid (so each case fails for
    the one reason it is built for)."""
    robot = load_robot_model(write(tmp_path, two_link_urdf()))
    assert robot.model.nq == 2 and robot.name == "tiny"
    arm = load_arm(robot.urdf_path, "tip")
    # 1e-15 m: one sum of two 0.2 m links.
    np.testing.assert_allclose(arm.end_point([0.0, 0.0]), [0.4, 0.0], rtol=0, atol=1e-15)


def test_missing_urdf_file(tmp_path):
    missing = tmp_path / "nowhere" / "arm.urdf"
    with pytest.raises(ModelError, match=r"URDF file not found: .*nowhere.*arm\.urdf") as exc:
        load_robot_model(missing)
    assert_coopreach_error(exc, ModelError)
    with pytest.raises(ModelError, match="URDF file not found") as exc:
        load_arm(str(missing), "tip")
    assert_coopreach_error(exc, ModelError)


def test_broken_xml(tmp_path):
    path = write(tmp_path, '<?xml version="1.0"?>\n<robot name="tiny"><link name="base">\n')
    with pytest.raises(ModelError, match=r"is not well-formed XML") as exc:
        load_robot_model(path)
    assert_coopreach_error(exc, ModelError)


def test_root_element_is_not_robot(tmp_path):
    path = write(tmp_path, '<?xml version="1.0"?>\n<sdf version="1.6"/>\n')
    with pytest.raises(ModelError, match=r"root element <sdf>, expected <robot>") as exc:
        load_robot_model(path)
    assert_coopreach_error(exc, ModelError)


def test_negative_mass(tmp_path):
    path = write(tmp_path, two_link_urdf(link2=GOOD_LINK2.replace('"0.5"', '"-0.5"')))
    with pytest.raises(ModelError, match=r"link 'link2' in tiny\.urdf has mass -0\.5") as exc:
        load_robot_model(path)
    assert_coopreach_error(exc, ModelError)


@pytest.mark.parametrize(
    "inertia",
    [
        # A negative principal moment: not positive semi-definite.
        'ixx="-0.001" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"',
        # Off-diagonal larger than the diagonal: eigenvalues (0.01 ± 0.02), one negative.
        'ixx="0.01" ixy="0.02" ixz="0" iyy="0.01" iyz="0" izz="0.01"',
        # PSD but ixx + iyy < izz: no rigid body has these moments (triangle inequality).
        'ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.01"',
    ],
    ids=["negative_moment", "indefinite", "triangle_inequality"],
)
def test_invalid_inertia_tensor(tmp_path, inertia):
    body = GOOD_LINK1.replace('ixx="0.0001" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"',
                              inertia)
    assert body != GOOD_LINK1
    path = write(tmp_path, two_link_urdf(link1=body))
    with pytest.raises(ModelError, match=r"link 'link1' in tiny\.urdf has an invalid inertia "
                                         r"tensor with principal moments") as exc:
        load_robot_model(path)
    assert_coopreach_error(exc, ModelError)


def test_non_numeric_mass(tmp_path):
    path = write(tmp_path, two_link_urdf(link1=GOOD_LINK1.replace('"1.0"', '"heavy"')))
    with pytest.raises(ModelError, match=r"link 'link1'.*mass") as exc:
        load_robot_model(path)
    assert_coopreach_error(exc, ModelError)


def test_link_without_inertia_makes_mass_matrix_singular(tmp_path):
    """joint2 moves only link2, which has no <inertial>: M[1, 1] = 0."""
    path = write(tmp_path, two_link_urdf(link2=""))
    with pytest.raises(ModelError, match=r"the mass matrix of 'tiny' is singular: "
                                         r"joint\(s\) \['joint2'\] move no inertia") as exc:
        load_robot_model(path)
    assert_coopreach_error(exc, ModelError)


def test_zero_mass_link_makes_mass_matrix_singular(tmp_path):
    """A moving link with mass 0 and inertia 0 (explicit) is caught the same way."""
    massless = ('<inertial><mass value="0"/>'
                '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>')
    path = write(tmp_path, two_link_urdf(link2=massless))
    with pytest.raises(ModelError, match=r"joint\(s\) \['joint2'\] move no inertia") as exc:
        load_arm(path, "tip")
    assert_coopreach_error(exc, ModelError)


# --------------------------------------------------------------------------------------------
# Names: frames, robots, joints
# --------------------------------------------------------------------------------------------
def test_unknown_end_effector_frame_lists_frames():
    with pytest.raises(FrameNotFoundError,
                       match=r"frame 'hand' not in model 'planar_2link_a'; available frames: "
                             r"\[.*'end_point'.*\]") as exc:
        load_arm("planar_2link_a", "hand")
    assert_coopreach_error(exc, FrameNotFoundError)
    assert "'link2'" in str(exc.value) and "'base'" in str(exc.value)


def test_frame_id_rejects_non_string():
    model = load_robot_model("planar_2link_a").model
    with pytest.raises(FrameNotFoundError, match=r"frame 3 not in model") as exc:
        frame_id(model, 3)  # type: ignore[arg-type]
    assert_coopreach_error(exc, FrameNotFoundError)


def test_unknown_example_robot_lists_names():
    with pytest.raises(FrameNotFoundError,
                       match=r"no example-robot-data robot 'not_a_robot'; known robots: "
                             r"\[.*'panda'.*\]") as exc:
        load_robot_model("not_a_robot")
    assert_coopreach_error(exc, FrameNotFoundError)
    assert "'talos'" in str(exc.value)
    assert {"panda", "talos"} <= set(example_robot_names())


def test_unknown_builtin_arm_lists_builtin_arms():
    with pytest.raises(FrameNotFoundError,
                       match=r"no built-in arm 'planar_9link'; built-in arms: "
                             r"\['planar_2link_a', 'planar_2link_b', 'planar_4link'\]") as exc:
        builtin_urdf_path("planar_9link")
    assert_coopreach_error(exc, FrameNotFoundError)


def test_unknown_joint_to_lock_lists_joints():
    with pytest.raises(FrameNotFoundError,
                       match=r"joint 'elbow' not in model 'planar_2link_a'; "
                             r"joints: \['joint1', 'joint2'\]") as exc:
        load_robot_model("planar_2link_a", locked_joints={"elbow": 0.0})
    assert_coopreach_error(exc, FrameNotFoundError)


def test_unknown_active_joint():
    with pytest.raises(FrameNotFoundError, match=r"joint 'wrist' not in model") as exc:
        load_arm("planar_2link_a", "end_point", active_joints=["joint1", "wrist"])
    assert_coopreach_error(exc, FrameNotFoundError)


def test_joint_both_active_and_locked():
    with pytest.raises(ModelError, match=r"joints \['joint2'\] are both active and locked") as exc:
        load_robot_model("planar_2link_a", active_joints=["joint1", "joint2"],
                         locked_joints={"joint2": 0.0})
    assert_coopreach_error(exc, ModelError)


def test_locking_leaves_the_other_joints():
    """Locking joint2 at 90° leaves a one-joint arm whose end point is L1 u(q1) + L2 u(q1+90°)."""
    arm = load_arm("planar_2link_a", "end_point", locked_joints={"joint2": math.pi / 2})
    assert arm.nq == 1
    # 1e-15 m: two products of 0.2 m with cos/sin.
    np.testing.assert_allclose(arm.end_point([0.0]), [0.2, 0.2], rtol=0, atol=1e-15)


# --------------------------------------------------------------------------------------------
# Base placements
# --------------------------------------------------------------------------------------------
def _matrix(R=None, t=(0.0, 0.0, 0.0), last=(0.0, 0.0, 0.0, 1.0)) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.eye(3) if R is None else R
    T[:3, 3], T[3] = t, last
    return T


@pytest.mark.parametrize(
    "placement",
    [
        _matrix(R=np.diag([2.0, 1.0, 1.0])),  # scaling
        _matrix(R=np.diag([1.0, 1.0, -1.0])),  # reflection, det -1
        _matrix(R=np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])),  # shear
        _matrix(last=(0.0, 0.0, 0.1, 1.0)),  # projective last row
        _matrix(R=pin.utils.rotate("z", 0.3) * (1 + 1e-6)),  # 1e-6 off orthonormal (> 1e-9)
    ],
    ids=["scaling", "reflection", "shear", "last_row", "slightly_scaled"],
)
def test_base_placement_not_rigid(placement):
    with pytest.raises(ModelError, match=r"base placement is not a rigid transform") as exc:
        load_arm("planar_2link_a", "end_point", base_placement=placement)
    assert_coopreach_error(exc, ModelError)


@pytest.mark.parametrize("placement", [np.zeros(2), np.zeros((3, 3)), np.zeros((4, 4, 1))],
                         ids=["vector2", "matrix3x3", "rank3"])
def test_base_placement_wrong_shape(placement):
    expected = ("base placement must be a pin.SE3, a 4x4 homogeneous matrix or a translation "
                f"(3,); received an array of shape {placement.shape}")
    with pytest.raises(ModelError, match=re.escape(expected)) as exc:
        as_placement(placement)
    assert_coopreach_error(exc, ModelError)


def test_base_placement_rigid_forms_agree():
    """A translation, a 4x4 matrix and a pin.SE3 of the same rigid transform are accepted."""
    R, t = pin.utils.rotate("z", 0.7), np.array([0.1, -0.15, 0.0])
    forms = [pin.SE3(R, t), _matrix(R=R, t=t)]
    for form in forms:
        np.testing.assert_array_equal(as_placement(form).homogeneous, _matrix(R=R, t=t))
    np.testing.assert_array_equal(as_placement(t).homogeneous, _matrix(t=t))
    assert as_placement(None).isIdentity()


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_base_translation_not_finite(bad):
    with pytest.raises(ModelError, match=r"base placement") as exc:
        load_arm("planar_2link_a", "end_point", base_placement=(bad, 0.0, 0.0))
    assert_coopreach_error(exc, ModelError)


def test_base_se3_not_rigid():
    scaled = pin.SE3(np.diag([2.0, 1.0, 1.0]), np.zeros(3))
    with pytest.raises(ModelError, match=r"base placement is not a rigid transform") as exc:
        load_arm("planar_2link_a", "end_point", base_placement=scaled)
    assert_coopreach_error(exc, ModelError)


# --------------------------------------------------------------------------------------------
# q, v, a, tau: shape and finiteness at the Arm boundary
# --------------------------------------------------------------------------------------------
ARM_CALLS = {
    # method -> (which argument is bad, how the method is called with that argument)
    "end_point": ("q", lambda arm, q, v: arm.end_point(q)),
    "placement": ("q", lambda arm, q, v: arm.placement(q)),
    "jacobian": ("q", lambda arm, q, v: arm.jacobian(q)),
    "mass_matrix": ("q", lambda arm, q, v: arm.mass_matrix(q)),
    "gravity": ("q", lambda arm, q, v: arm.gravity(q)),
    "nonlinear_effects_q": ("q", lambda arm, q, v: arm.nonlinear_effects(q, v)),
    "nonlinear_effects_v": ("v", lambda arm, q, v: arm.nonlinear_effects(q, v)),
    "coriolis_matrix_v": ("v", lambda arm, q, v: arm.coriolis_matrix(q, v)),
    "kinetic_energy_v": ("v", lambda arm, q, v: arm.kinetic_energy(q, v)),
    "forward_dynamics_tau": ("tau", lambda arm, q, v: arm.forward_dynamics(q, np.zeros(2), v)),
    "inverse_dynamics_a": ("a", lambda arm, q, v: arm.inverse_dynamics(q, np.zeros(2), v)),
    "integrate_dq": ("dq", lambda arm, q, v: arm.integrate(q, v)),
}
BAD_VECTORS = {
    "too_long": ([0.1, 0.2, 0.3], r"has shape \(3,\), expected \(2,\)"),
    "too_short": ([0.1], r"has shape \(1,\), expected \(2,\)"),
    "row_matrix": ([[0.1, 0.2]], r"has shape \(1, 2\), expected \(2,\)"),
    "scalar": (0.1, r"has shape \(\), expected \(2,\)"),
    "nan": ([0.1, math.nan], r"must be finite; received \[0\.1, nan\]"),
    "inf": ([-math.inf, 0.2], r"must be finite; received \[-inf, 0\.2\]"),
    "not_numeric": (["a", "b"], r"must be numeric"),
}


@pytest.fixture(scope="module")
def left_arm():
    """planar_2link_a labelled "left", so the messages name the arm."""
    return load_arm("planar_2link_a", "end_point", name="left")


@pytest.mark.parametrize("bad", sorted(BAD_VECTORS))
@pytest.mark.parametrize("method", sorted(ARM_CALLS))
def test_arm_rejects_bad_vectors(left_arm, method, bad):
    arm = left_arm
    what, call = ARM_CALLS[method]
    value, message = BAD_VECTORS[bad]
    good = np.array([0.1, 0.2])
    q, v = (value, good) if what == "q" else (good, value)
    with pytest.raises(DimensionError, match=rf"^{what} for arm 'left' {message}") as exc:
        call(arm, q, v)
    assert_coopreach_error(exc, DimensionError)
    if bad.startswith("too") or bad in ("row_matrix", "scalar"):
        assert "nq of 'planar_2link_a'" in str(exc.value) or "nv of" in str(exc.value)
