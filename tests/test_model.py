"""coopreach.model: bad input raises the package's own exceptions, with useful messages.

Every error must be a :class:`CoopreachError` *and* the natural built-in exception
(``ValueError`` for bad values, ``LookupError`` for unknown names), and its message must say
what was received (checked with ``match=``).
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from coopreach.exceptions import (
    CoopreachError,
    DimensionError,
    FrameNotFoundError,
    ModelError,
    UnknownNameError,
)
from coopreach.model.robot_model import (
    as_placement,
    builtin_urdf_path,
    example_robot_names,
    frame_id,
    load_robot_model,
    mimic_locks,
)
from coopreach.model.urdf_guard import check_urdf
from coopreach.system.arm import load_arm

NATURAL_BUILTIN = {ModelError: ValueError, DimensionError: ValueError,
                   FrameNotFoundError: LookupError, UnknownNameError: LookupError}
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
    with pytest.raises(UnknownNameError,
                       match=r"no example-robot-data robot 'not_a_robot'; known robots: "
                             r"\[.*'panda'.*\]") as exc:
        load_robot_model("not_a_robot")
    assert_coopreach_error(exc, UnknownNameError)
    assert not isinstance(exc.value, FrameNotFoundError)  # a robot is not a frame
    assert "'talos'" in str(exc.value)
    assert {"panda", "talos"} <= set(example_robot_names())


def test_unknown_builtin_arm_lists_builtin_arms():
    with pytest.raises(UnknownNameError,
                       match=r"no built-in arm 'planar_9link'; built-in arms: "
                             r"\['planar_2link_a', 'planar_2link_b', 'planar_4link'\]") as exc:
        builtin_urdf_path("planar_9link")
    assert_coopreach_error(exc, UnknownNameError)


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


# --------------------------------------------------------------------------------------------
# Issue 12: size guards before Pinocchio parses a URDF (crashes, memory)
# --------------------------------------------------------------------------------------------
ROOT = Path(__file__).resolve().parent.parent
CHILD_MEMORY = 2 << 30
"""Address-space limit of a child that loads a URDF [bytes]: Python with Pinocchio maps
~0.45 GB; the models the default guards let through need < 0.6 GB per pin.Data."""
CHILD_TIMEOUT = 120.0
"""Wall time allowed to a child [s]: a refusal takes < 2 s (mostly the imports); generous
for a shared 2-core machine."""


def tree_urdf(n: int, branch: bool = False, kind: str = "revolute", loose_links: int = 0,
              pad: int = 0) -> str:
    """A robot whose root ``link0`` carries a revolute ``j1`` to ``link1``, then ``n`` more
    joints of ``kind`` below ``link1`` (one chain, or ``n`` one-joint branches); every link
    has a mass. ``loose_links`` adds links no joint connects; ``pad`` a comment of that many
    bytes."""
    body = ('<inertial><mass value="0.1"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" '
            'iyz="0" izz="0.001"/></inertial>')
    joint = ('<joint name="j{i}" type="{kind}"><parent link="link{p}"/><child link="link{i}"/>'
             '<origin xyz="0.01 0 0"/><axis xyz="0 0 1"/>'
             '<limit effort="1" velocity="1" lower="-1" upper="1"/></joint>\n')
    parts = ['<?xml version="1.0"?>\n<robot name="tree">\n', f'<link name="link0">{body}</link>\n',
             f'<link name="link1">{body}</link>\n', joint.format(i=1, p=0, kind="revolute")]
    for i in range(2, n + 2):
        parts.append(f'<link name="link{i}">{body}</link>\n')
        parts.append(joint.format(i=i, p=1 if branch else i - 1, kind=kind))
    parts += [f'<link name="loose{i}"/>\n' for i in range(loose_links)]
    if pad:
        parts.append("<!--" + "x" * pad + "-->\n")
    parts.append("</robot>\n")
    return "".join(parts)


def _limit_child() -> None:  # runs in the child between fork and exec
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (CHILD_MEMORY, CHILD_MEMORY))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    hard = resource.getrlimit(resource.RLIMIT_STACK)[1]
    soft = 8 << 20 if hard == resource.RLIM_INFINITY else min(8 << 20, hard)
    resource.setrlimit(resource.RLIMIT_STACK, (soft, hard))  # Linux's usual 8 MB


def load_in_child(path: Path, env: dict[str, str] | None = None) -> tuple[int, str]:
    """Load ``path`` in a child with an 8 MB stack and a 2 GB address space, so a crash
    cannot take the test session with it; returns (exit status, "Kind: message" or the
    traceback)."""
    code = ("import sys\n"
            "from coopreach.exceptions import CoopreachError\n"
            "from coopreach.model import load_robot_model\n"
            "try:\n"
            "    robot = load_robot_model(sys.argv[1])\n"
            "except CoopreachError as exc:\n"
            "    print(f'{type(exc).__name__}: {exc}')\n"
            "else:\n"
            "    print(f'loaded nv = {robot.model.nv}')\n")
    env = dict(os.environ, **(env or {}), PYTHONPATH=os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
    proc = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True,
                          text=True, timeout=CHILD_TIMEOUT, env=env, preexec_fn=_limit_child)
    return proc.returncode, (proc.stdout + proc.stderr[-500:]).strip()


@pytest.mark.parametrize(("env", "message"), [
    ({}, r"has 4000 <joint> elements, more than the limit of 1000; .*max_joints=4000\)\) or "
     r"the environment variable COOPREACH_URDF_MAX_JOINTS=4000"),
    ({"COOPREACH_URDF_MAX_JOINTS": "5000", "COOPREACH_URDF_MAX_LINKS": "5000"},
     r"has a chain of 4000 joints, more than the limit of 200 \(Pinocchio's parser .*\); if "
     r"the robot really is that large, raise the limit: load_robot_model\(\.\.\., "
     r"urdf_limits=UrdfLimits\(max_depth=4000\)\) or the environment variable "
     r"COOPREACH_URDF_MAX_DEPTH=4000"),
], ids=["joint_count", "depth"])
def test_long_chain_refused_before_pinocchio_parses_it(tmp_path, env, message):
    """A 4,000-joint chain overflows the 8 MB stack of Pinocchio's recursive parseTree (a
    segfault on 3da80a2; the threshold on this machine lies between 3,760 and 3,780). With
    the count limits raised, the depth guard still refuses it."""
    path = write(tmp_path, tree_urdf(3999), "chain.urdf")
    status, out = load_in_child(path, env)
    assert status == 0, f"child died with status {status}: {out}"
    assert re.fullmatch(rf"ModelError: URDF file 'chain\.urdf' {message}", out), out


def test_chain_deeper_than_limit_refused(tmp_path):
    """250 joints in a chain (fixed, so only one DOF) loaded on 3da80a2; the default depth
    limit is 200."""
    path = write(tmp_path, tree_urdf(249, kind="fixed"), "chain.urdf")
    with pytest.raises(ModelError, match=r"URDF file 'chain\.urdf' has a chain of 250 joints, "
                                         r"more than the limit of 200") as exc:
        load_robot_model(path)
    assert_coopreach_error(exc, ModelError)


def test_many_dofs_refused_before_create_data(tmp_path):
    """400 one-joint branches: 400 DOFs, and createData allocates ~32·nv³ bytes = 2 GB (a
    MemoryError under the child's 2 GB limit on 3da80a2; without a limit, a 1,000-DOF chain
    needs 32 GB and was SIGKILLed after 77 s on this 23 GB machine)."""
    path = write(tmp_path, tree_urdf(399, branch=True), "wide.urdf")
    status, out = load_in_child(path)
    assert status == 0, f"child died with status {status}: {out}"
    assert re.fullmatch(
        r"ModelError: URDF file 'wide\.urdf' has 400 degrees of freedom, more than the limit "
        r"of 256 \(pin\.Data would need about 2\.05 GB\); .*UrdfLimits\(max_dofs=400\).*"
        r"COOPREACH_URDF_MAX_DOFS=400", out), out


def test_too_many_joints_refused(tmp_path):
    path = write(tmp_path, tree_urdf(1100, branch=True, kind="fixed"), "many.urdf")
    with pytest.raises(ModelError, match=r"URDF file 'many\.urdf' has 1101 <joint> elements, "
                                         r"more than the limit of 1000; .*max_joints=1101"
                       ) as exc:
        load_robot_model(path)
    assert_coopreach_error(exc, ModelError)


def test_too_many_links_refused(tmp_path):
    path = write(tmp_path, tree_urdf(1, loose_links=1500), "loose.urdf")
    with pytest.raises(ModelError, match=r"URDF file 'loose\.urdf' has 1503 <link> elements, "
                                         r"more than the limit of 1000; .*max_links=1503"
                       ) as exc:
        load_robot_model(path)
    assert_coopreach_error(exc, ModelError)


def test_huge_file_refused_before_reading(tmp_path):
    """21 MiB (a comment pads a valid arm) is above the 20 MiB default."""
    path = write(tmp_path, tree_urdf(1, pad=21 << 20), "huge.urdf")
    size = path.stat().st_size
    with pytest.raises(ModelError, match=rf"URDF file 'huge\.urdf' has {size} bytes, more "
                                         rf"than the limit of 20971520; .*max_bytes={size}"
                       ) as exc:
        load_robot_model(path)
    assert_coopreach_error(exc, ModelError)


def test_size_limits_can_be_raised_and_lowered(tmp_path, monkeypatch):
    """The message's two ways to raise a limit work; a bad environment value is refused."""
    from coopreach.model.urdf_guard import UrdfLimits

    path = write(tmp_path, tree_urdf(1100, branch=True, kind="fixed"), "many.urdf")
    robot = load_robot_model(path, urdf_limits=UrdfLimits(max_joints=1101, max_links=1102))
    assert robot.model.nv == 1
    monkeypatch.setenv("COOPREACH_URDF_MAX_JOINTS", "1101")
    monkeypatch.setenv("COOPREACH_URDF_MAX_LINKS", "1102")
    assert load_robot_model(path).model.nv == 1
    # planar_2link_a: joint1, joint2 and the fixed end_point_joint.
    with pytest.raises(ModelError, match=r"has a chain of 3 joints, more than the limit of 1"):
        load_robot_model("planar_2link_a", urdf_limits=UrdfLimits(max_depth=1))
    monkeypatch.setenv("COOPREACH_URDF_MAX_DEPTH", "lots")
    with pytest.raises(ModelError, match=r"COOPREACH_URDF_MAX_DEPTH must be an integer >= 1; "
                                         r"received 'lots'") as exc:
        load_robot_model("planar_2link_a")
    assert_coopreach_error(exc, ModelError)


def test_deep_xml_nesting_refused(tmp_path):
    path = write(tmp_path, two_link_urdf().replace("</robot>", "<n>" * 1000 + "</n>" * 1000
                                                   + "</robot>"))
    with pytest.raises(ModelError, match=r"'tiny\.urdf' nests elements more than 100 deep"):
        load_robot_model(path)


# --------------------------------------------------------------------------------------------
# Issue 12: nonsense that urdfdom drops or Pinocchio accepts
# --------------------------------------------------------------------------------------------
INERTIA = 'ixx="0.0001" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"'


@pytest.mark.parametrize("body", [GOOD_LINK1.replace('<mass value="1.0"/>', ""),
                                  GOOD_LINK1.replace('<mass value="1.0"/>', "<mass/>")],
                         ids=["no_mass_element", "mass_without_value"])
def test_inertial_without_mass(tmp_path, body):
    """urdfdom drops such an <inertial> (stderr only): link1 became a 0 kg link."""
    path = write(tmp_path, two_link_urdf(link1=body))
    with pytest.raises(ModelError, match=r"link 'link1' in tiny\.urdf has an <inertial> "
                                         r"without <mass value=\.\.\.>; urdfdom would make it a "
                                         r"0 kg link") as exc:
        load_robot_model(path)
    assert_coopreach_error(exc, ModelError)


def test_inertia_with_missing_component(tmp_path):
    path = write(tmp_path, two_link_urdf(link1=GOOD_LINK1.replace(' ixy="0"', "")))
    with pytest.raises(ModelError, match=r"link 'link1' in tiny\.urdf has an <inertial> whose "
                                         r"<inertia> lacks \['ixy'\]") as exc:
        load_robot_model(path)
    assert_coopreach_error(exc, ModelError)


@pytest.mark.parametrize(("value", "why"), [
    ("inf", "expected a decimal number"), ("nan", "expected a decimal number"),
    ("-inf", "expected a decimal number"), ("1e400", "which overflows a double"),
])
@pytest.mark.parametrize("attr", ["ixx", "ixy"])
def test_inertia_not_finite(tmp_path, attr, value, why):
    """NaN eigenvalues compare False, so the PSD check of 3da80a2 let NaN or inf through."""
    body = GOOD_LINK1.replace(INERTIA, INERTIA.replace(f'{attr}="', f'{attr}="{value}" x="'))
    path = write(tmp_path, two_link_urdf(link1=body.replace(' x="0.0001"', "").replace(
        ' x="0"', "")))
    with pytest.raises(ModelError, match=rf"link 'link1' in tiny\.urdf has <inertia {attr}> = "
                                         rf"'{re.escape(value)}'[;,] {why}") as exc:
        load_robot_model(path)
    assert_coopreach_error(exc, ModelError)


@pytest.mark.parametrize(("attr", "value"), [("xyz", "nan 0 0"), ("xyz", "0.1 inf 0"),
                                             ("rpy", "0 0 1e400"), ("xyz", "0.1 0")])
def test_inertial_origin_not_finite(tmp_path, attr, value):
    """urdfdom drops an <inertial> whose origin it cannot read: a 0 kg link on 3da80a2."""
    body = GOOD_LINK1.replace('<origin xyz="0.1 0 0"/>', f'<origin {attr}="{value}"/>')
    path = write(tmp_path, two_link_urdf(link1=body))
    with pytest.raises(ModelError, match=rf"link 'link1' in tiny\.urdf has <origin {attr}> = "
                                         rf"'{value}'.*expected 3 finite numbers") as exc:
        load_robot_model(path)
    assert_coopreach_error(exc, ModelError)


JOINT2 = ('<origin xyz="0.2 0 0"/>\n    <axis xyz="0 0 1"/><limit effort="1" velocity="1" '
          'lower="-3" upper="3"/>')


@pytest.mark.parametrize(("old", "new", "message"), [
    ('<origin xyz="0.2 0 0"/>', '<origin xyz="0.2 nan 0"/>', r"has <origin xyz> = '0\.2 nan 0'"),
    ('<origin xyz="0.2 0 0"/>', '<origin rpy="0 inf 0"/>', r"has <origin rpy> = '0 inf 0'"),
    ('<axis xyz="0 0 1"/>', '<axis xyz="0 0 nan"/>', r"has <axis xyz> = '0 0 nan'"),
    ('lower="-3"', 'lower="nan"', r"has <limit lower> = 'nan'; expected a decimal number"),
    ('upper="3"', 'upper="inf"', r"has <limit upper> = 'inf'; expected a decimal number"),
    ('effort="1"', 'effort="1e400"', r"has <limit effort> = '1e400', which overflows"),
    ('velocity="1"', 'velocity="-1"', r"has <limit velocity> = '-1'; expected a number >= 0"),
], ids=["origin_xyz_nan", "origin_rpy_inf", "axis_nan", "lower_nan", "upper_inf",
        "effort_1e400", "velocity_negative"])
def test_joint_numbers_not_finite(tmp_path, old, new, message):
    """3da80a2 said only "does not contain a valid URDF model" (urdfdom's reason on stderr)."""
    path = write(tmp_path, two_link_urdf().replace(JOINT2, JOINT2.replace(old, new)))
    with pytest.raises(ModelError, match=rf"joint 'joint2' in tiny\.urdf {message}") as exc:
        load_robot_model(path)
    assert_coopreach_error(exc, ModelError)


@pytest.mark.parametrize(("old", "new", "message"), [
    ('<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>',
     r"joint 'joint2' in tiny\.urdf has the zero axis '0 0 0'; expected a non-zero direction"),
    ('lower="-3" upper="3"', 'lower="3" upper="-3"',
     r"joint 'joint2' in tiny\.urdf has lower limit 3 above upper limit -3; swap them"),
], ids=["zero_axis", "lower_above_upper"])
def test_joint_nonsense_accepted_by_pinocchio(tmp_path, old, new, message):
    """Both loaded silently on 3da80a2 (a zero axis gives a NaN joint axis)."""
    path = write(tmp_path, two_link_urdf().replace(JOINT2, JOINT2.replace(old, new)))
    with pytest.raises(ModelError, match=message) as exc:
        load_robot_model(path)
    assert_coopreach_error(exc, ModelError)


STRUCTURE_CASES = {
    # name: (old, new, message)
    "loop": ('<parent link="link2"/><child link="tip"/>', '<parent link="link2"/><child '
             'link="base"/>', r"the joints of tiny\.urdf form a kinematic loop through links "
             r"\['base', 'link1', 'link2'\]"),
    "self_loop": ('<parent link="link2"/><child link="tip"/>', '<parent link="link2"/><child '
                  'link="link2"/>', r"joint 'tip_joint' in tiny\.urdf connects link 'link2' "
                  "to itself"),
    "missing_link": ('<child link="tip"/>', '<child link="hand"/>',
                     r"joint 'tip_joint' in tiny\.urdf has child link 'hand', which is not a "
                     r"<link> of the file"),
    "two_parents": ('<parent link="link2"/><child link="tip"/>', '<parent link="link1"/><child '
                    'link="link2"/>', r"link 'link2' in tiny\.urdf is the child of joints "
                    r"'joint2' and 'tip_joint'"),
    "unknown_type": ('name="joint2" type="revolute"', 'name="joint2" type="spherical"',
                     r"joint 'joint2' in tiny\.urdf has type 'spherical'; expected one of "
                     r"\['continuous', 'fixed', 'floating', 'planar', 'prismatic', "
                     r"'revolute'\]"),
    "no_limit": ('<limit effort="1" velocity="1" lower="-3" upper="3"/>\n  </joint>\n  '
                 '<joint name="tip_joint"', '\n  </joint>\n  <joint name="tip_joint"',
                 r"joint 'joint2' in tiny\.urdf is revolute but has no <limit>"),
    "duplicate_link": ('<link name="tip"/>', '<link name="link1"/>',
                       r"URDF file 'tiny\.urdf' has two <link> named 'link1'"),
}


@pytest.mark.parametrize("case", sorted(STRUCTURE_CASES))
def test_link_and_joint_graph_is_one_tree(tmp_path, case):
    """A loop gave a 0-DOF model and a bare ValueError on 3da80a2; the others a ModelError
    that only said "does not contain a valid URDF model"."""
    old, new, message = STRUCTURE_CASES[case]
    text = two_link_urdf()
    assert old in text
    path = write(tmp_path, text.replace(old, new, 1))
    with pytest.raises(ModelError, match=message) as exc:
        load_robot_model(path)
    assert_coopreach_error(exc, ModelError)


def test_no_moving_joint(tmp_path):
    text = two_link_urdf().replace('type="revolute"', 'type="fixed"')
    with pytest.raises(ModelError, match=r"'tiny' has no moving joint \(nv = 0\)") as exc:
        load_robot_model(write(tmp_path, text))
    assert_coopreach_error(exc, ModelError)


def test_mass_matrix_overflow(tmp_path):
    """1e200 m links: M ~ m·r² = 1e400 overflows; 3da80a2 raised a bare LinAlgError."""
    text = two_link_urdf().replace('<origin xyz="0.2 0 0"/>', '<origin xyz="1e200 0 0"/>')
    with pytest.raises(ModelError, match=r"the mass matrix of 'tiny' is not finite .*overflow "
                                         r"a double") as exc:
        load_robot_model(write(tmp_path, text))
    assert_coopreach_error(exc, ModelError)


def test_gravity_accelerations_overflow(tmp_path):
    """20 links 1e308 m along the z axes of their joints: M(q) stays finite (the offsets lie on
    the rotation axes) but ABA overflows; 3da80a2 loaded the model, whose aba gives NaN."""
    branches = tree_urdf(20, branch=True).replace('<origin xyz="0.01 0 0"/>',
                                                  '<origin xyz="0.01 0 -1e308"/>')
    text = branches.replace('<origin xyz="0.01 0 -1e308"/>', '<origin xyz="0.01 0 0"/>', 1)
    with pytest.raises(ModelError, match=r"the accelerations of 'tree' under gravity are not "
                                         r"finite at q = \[.*, \.\.\. \(21 entries\)\]: its "
                                         r"masses, inertias or link lengths overflow") as exc:
        load_robot_model(write(tmp_path, text, "tree.urdf"))
    assert_coopreach_error(exc, ModelError)


def test_entity_declarations_refused(tmp_path):
    """ElementTree expands &m; to 1.0, urdfdom reads "&m;" and drops the <inertial>: the
    check and Pinocchio saw different files on 3da80a2 (link1 loaded with 0 kg)."""
    text = two_link_urdf().replace('<robot name="tiny">',
                                   '<!DOCTYPE robot [<!ENTITY m "1.0">]>\n<robot name="tiny">')
    path = write(tmp_path, text.replace('<mass value="1.0"/>', '<mass value="&m;"/>', 1))
    with pytest.raises(ModelError, match=r"'.*tiny\.urdf' declares XML entities") as exc:
        load_robot_model(path)
    assert_coopreach_error(exc, ModelError)


def test_pinocchio_parses_the_checked_text(tmp_path):
    """A tab inside xyz: XML normalises it to a space, urdfdom does not and dropped the
    <inertial> (0 kg on 3da80a2). Pinocchio now parses the checked, re-serialised tree."""
    path = write(tmp_path, two_link_urdf(link1=GOOD_LINK1.replace('xyz="0.1 0 0"',
                                                                  'xyz="0.1\t0\t0"')))
    inertia = load_robot_model(path).model.inertias[1]
    # Exact: 1.0 kg and 0.1 m are parsed, not computed; link2 (0.5 kg) is on joint2.
    assert inertia.mass == 1.0
    np.testing.assert_array_equal(inertia.lever, [0.1, 0.0, 0.0])


@pytest.mark.parametrize("name", ["panda", "talos", "planar_4link"])
def test_checked_text_gives_the_same_model(name):
    """Re-serialising the URDF changes nothing: same joints, frames, inertias, limits as
    Pinocchio's own parse of the file (mimic joints, which load_robot_model refuses to leave
    free, are locked there: the checked text is parsed here as load_robot_model parses it)."""
    robot = load_robot_model(name, locked_joints=mimic_locks(name))
    direct = pin.buildModelFromUrdf(str(robot.urdf_path))
    model = pin.buildModelFromXML(check_urdf(robot.urdf_path))
    assert list(model.names) == list(direct.names)
    assert [f.name for f in model.frames] == [f.name for f in direct.frames]
    for j in range(direct.njoints):
        assert model.jointPlacements[j] == direct.jointPlacements[j]
        np.testing.assert_array_equal(model.inertias[j].toDynamicParameters(),
                                      direct.inertias[j].toDynamicParameters())
    for attr in ("lowerPositionLimit", "upperPositionLimit", "effortLimit", "velocityLimit"):
        np.testing.assert_array_equal(getattr(model, attr), getattr(direct, attr))


# --------------------------------------------------------------------------------------------
# Issue 12: bad arguments, and no foreign exception out of the loader
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, "abc", [1.0, 2.0]],
                         ids=["nan", "inf", "-inf", "text", "list"])
def test_locked_joint_value_not_finite(value):
    """nan gave NaN end points on 3da80a2; "abc" and a list raised bare ValueError/TypeError."""
    with pytest.raises(ModelError, match=rf"locked joint 'joint2' has value "
                                         rf"{re.escape(repr(value))}; expected a finite "
                                         r"number \[rad or m\]") as exc:
        load_arm("planar_2link_a", "end_point", locked_joints={"joint2": value})
    assert_coopreach_error(exc, ModelError)


@pytest.mark.parametrize("task_dim", [7, 0, 1, True, "3", 2.5])
def test_task_dim_must_be_2_or_3(task_dim):
    with pytest.raises(ModelError, match=rf"task_dim for arm 'planar_2link_a' is "
                                         rf"{re.escape(repr(task_dim))}; expected 2 \(x, y: "
                                         r"planar arms\), 3 \(x, y, z\) or None") as exc:
        load_arm("planar_2link_a", "end_point", task_dim=task_dim)
    assert_coopreach_error(exc, ModelError)


def test_task_dim_2_and_3_accepted():
    assert load_arm("planar_2link_a", "end_point", task_dim=3).end_point([0.0, 0.0]).shape == (3,)
    assert load_arm("planar_2link_a", "end_point", task_dim=2).task_dim == 2


def _bogus_encoding(tmp_path: Path) -> Path:
    text = two_link_urdf().replace('<?xml version="1.0"?>',
                                   '<?xml version="1.0" encoding="bogus"?>')
    return write(tmp_path, text)


FOREIGN_CASES = {
    # name: (source from tmp_path, keyword arguments, message); the error each raised on
    # 3da80a2 is in the comment.
    "bogus_encoding": (_bogus_encoding, {},  # LookupError
                       r"URDF file '.*tiny\.urdf' is not well-formed XML \(unknown encoding"),
    "source_not_a_path": (lambda tmp: 42, {},  # TypeError
                          r"the robot source must be a URDF path, .*; received 42"),
    "inertia_minus_1e400": (
        lambda tmp: write(tmp, two_link_urdf(link1=GOOD_LINK1.replace(
            'iyy="0.01"', 'iyy="-1e400"'))), {},  # LinAlgError: Eigenvalues did not converge
        r"link 'link1' in tiny\.urdf has <inertia iyy> = '-1e400', which overflows a double"),
    "locked_joints_not_a_mapping": (lambda tmp: "planar_2link_a",
                                    {"locked_joints": ["joint2"]},  # ValueError
                                    r"locked_joints must be a mapping of joint name to value"),
}


@pytest.mark.parametrize("case", sorted(FOREIGN_CASES))
def test_loader_raises_no_foreign_exception(tmp_path, case):
    make_source, kwargs, message = FOREIGN_CASES[case]
    with pytest.raises(CoopreachError, match=message) as exc:
        load_robot_model(make_source(tmp_path), **kwargs)
    assert_coopreach_error(exc, ModelError)


def test_pinocchio_errors_become_model_errors_naming_the_file(tmp_path):
    """What the checks leave to Pinocchio (here a mesh that does not exist) is wrapped (as
    on 3da80a2, whose message differed)."""
    text = two_link_urdf().replace(
        "<inertial>", '<visual><geometry><mesh filename="no_such_mesh.stl"/></geometry>'
        "</visual><inertial>", 1)
    path = write(tmp_path, text)
    load_robot_model(path)  # the dynamics do not need the mesh
    with pytest.raises(ModelError, match=r"'.*tiny\.urdf'.*no_such_mesh\.stl") as exc:
        load_robot_model(path, with_visuals=True)
    assert_coopreach_error(exc, ModelError)
