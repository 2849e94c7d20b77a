r"""Real bimanual robots (Talos, Baxter, a pair of Pandas) and their mirror maps S.

A :class:`BimanualRobot` is a frozen record of one robot: which example-robot-data model, which
14 joints stay free, the end-effector frames, the mirror plane, a start posture and a target.
:func:`build_dual_arm` turns it into a :class:`~coopreach.system.dual_arm.DualArm`;
:func:`sign_map` derives its sign map S from the joint screws and checks it numerically.

Deriving S (SPEC §3.2). Write the right arm as a product of exponentials about the joint
screws at q = 0, :math:`x_R(q) = e^{\hat\xi_1 q_1} \cdots e^{\hat\xi_n q_n} x_R(0)`. A
reflection P (about the mirror plane) conjugates a rotation by θ about the line (a, p) into a
rotation by −θ about the reflected line (P a, reflect(p)), and a translation along d into one
along P d. So x_L(S q) = reflect(x_R(q)) for every q exactly when, at q = 0, every left joint
line is the reflected right joint line and x_L(0) = reflect(x_R(0)); then

.. math:: S_j = -\,a_{L,j} \cdot P a_{R,j} \ (\text{revolute}), \qquad
          S_j = +\,d_{L,j} \cdot P d_{R,j} \ (\text{prismatic}).

A joint whose axis lies in the plane keeps its direction under P, so its angle flips
(S_j = −1); a joint whose axis is normal to the plane has P a = −a and keeps its angle
(S_j = +1). When some left line is not a reflected right line there is no sign-only mirror
and :func:`sign_map` raises :class:`~coopreach.exceptions.MirrorMapError`.

All three registered robots have one: Talos S = (−, −, −, +, −, −, +) (axes z x z y z x y:
only the pitch joints 4 and 7 are normal to the plane); Baxter and the Panda pair
S = (−, +, −, +, −, +, −) (each arm at q = 0 lies in its own vertical plane, joints 1, 3, 5, 7
roll about axes in it and 2, 4, 6 pitch about its normal; Baxter's ±45° mounts are mirror
images). A Panda pair placed asymmetrically (one base yawed or ahead) has none.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
import pinocchio as pin

from .._checks import Vector
from ..exceptions import UnknownNameError
from ..model.mirror import (
    MIRROR_ORIENTATION_TOLERANCE,
    check_mirror_map,
    derive_mirror_map,
    mirror_orientation_residual,
)
from ..model.robot_model import joint_id, load_robot_model
from ..system.arm import load_arm
from ..system.dual_arm import LEFT_PREFIX, RIGHT_PREFIX, DualArm, MirrorPlane

SAGITTAL_PLANE = MirrorPlane(point=(0.0, 0.0, 0.0), normal=(0.0, 1.0, 0.0))
"""The world x-z plane (normal +y): the sagittal plane of Talos and Baxter through the torso
(their root link is the world frame), and the plane y = 0 between the two Pandas."""

@dataclass(frozen=True)
class BasePose:
    """Placement of an arm's root link in the world: translation [m] and roll-pitch-yaw [rad]."""

    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def se3(self) -> pin.SE3:
        """Return the placement as a ``pin.SE3`` (``transform_base_to_world``)."""
        return pin.SE3(pin.rpy.rpyToMatrix(*self.rpy), np.array(self.xyz, dtype=float))


@dataclass(frozen=True)
class BimanualRobot:
    """One bimanual robot: model source, free joints, frames, mirror plane, start and target.

    Attributes
    ----------
    name : str
        Registry name (``"talos"``, ``"baxter"``, ``"panda_pair"``).
    source : str
        example-robot-data name of the model (``"talos"``, ``"baxter"``, ``"panda"``).
    left_joints, right_joints : tuple of str
        The 7 joints of each arm, shoulder to wrist, as named in the combined model.
    left_ee, right_ee : str
        End-effector frames in the combined model (world-frame positions are x_L, x_R).
    mirror_plane : MirrorPlane
        The sagittal plane, world frame.
    q_start_left, q_start_right : tuple of float
        Start posture of each arm [rad], inside the joint limits; deliberately not a mirror
        pair (q_L ≠ S q_R), so synchronisation has work to do.
    x_target : tuple of float
        Common target, world frame [m], on the mirror plane and reachable by both hands.
    locked_joints : tuple of (str, float)
        Joints locked at a value [rad or m]; for ``lock_others`` robots the rest of the
        non-arm joints are locked at the SRDF reference posture.
    lock_others : bool
        Lock every joint that is not an arm joint (Talos: legs, torso, head, grippers).
    base_poses : tuple of BasePose, optional
        (left, right) root placements for a pair of separate arms, whose joint and frame
        names then carry the prefixes ``left/`` and ``right/``; ``None`` for one robot, whose
        root link is the world frame and whose shoulders come from its own URDF tree.
    """

    name: str
    source: str
    left_joints: tuple[str, ...]
    right_joints: tuple[str, ...]
    left_ee: str
    right_ee: str
    mirror_plane: MirrorPlane
    q_start_left: tuple[float, ...]
    q_start_right: tuple[float, ...]
    x_target: tuple[float, float, float]
    locked_joints: tuple[tuple[str, float], ...] = ()
    lock_others: bool = False
    base_poses: tuple[BasePose, BasePose] | None = None

    def start_configuration(self, system: DualArm) -> Vector:
        """Stacked start configuration ``q0`` of ``system`` (its joint order) [rad]."""
        return system.join(self.q_start_left, self.q_start_right, "q")


def _talos() -> BimanualRobot:
    joints = [[f"arm_{side}_{i}_joint" for i in range(1, 8)] for side in ("left", "right")]
    return BimanualRobot(
        name="talos", source="talos",
        left_joints=tuple(joints[0]), right_joints=tuple(joints[1]),
        left_ee="gripper_left_base_link", right_ee="gripper_right_base_link",
        mirror_plane=SAGITTAL_PLANE,
        # Elbows out, hands 0.47 / 0.40 m from the target: near an IK solution of the
        # target, offset by 0.2-0.6 rad per joint. From half_sitting (arms hanging at the
        # sides) the reaching law swings the hands inwards and drives arm_*_2_joint
        # (shoulder roll, limited to [0, 2.88] rad) 0.6 rad past its limit.
        q_start_left=(-0.511, 1.208, -0.622, -1.13, 0.027, -0.05, -0.039),
        q_start_right=(0.711, -1.308, 0.422, -1.33, -0.027, 0.05, -0.039),
        x_target=(0.30, 0.0, 0.0),
        lock_others=True,
    )


def _baxter() -> BimanualRobot:
    short = ("s0", "s1", "e0", "e1", "w0", "w1", "w2")
    fingers = ("l_gripper_l_finger_joint", "l_gripper_r_finger_joint",
               "r_gripper_l_finger_joint", "r_gripper_r_finger_joint")
    return BimanualRobot(
        name="baxter", source="baxter",
        left_joints=tuple(f"left_{n}" for n in short),
        right_joints=tuple(f"right_{n}" for n in short),
        left_ee="left_gripper", right_ee="right_gripper",
        mirror_plane=SAGITTAL_PLANE,
        # Elbows bent (e1 1.8-2.0 rad): with Baxter's usual untucked pose (s1 -0.55, e1 0.75)
        # gravity alone needs 50.2 N·m at s1, above its 50 N·m effort limit (the real robot
        # carries that with a spring the URDF does not model); here g_s1 is 34-38 N·m.
        q_start_left=(-0.25, -0.75, 0.15, 1.80, -0.10, 0.80, 0.20),
        q_start_right=(0.0, -0.90, 0.0, 2.00, 0.0, 0.60, 0.0),
        x_target=(0.65, 0.0, 0.15),
        locked_joints=(("head_pan", 0.0),) + tuple((f, 0.0) for f in fingers),
    )


PANDA_PAIR_HALF_SPACING = 0.3
"""Half the distance between the two Panda bases [m]: bases at y = ±0.3 m, both facing +x,
so the shared workspace in front (x ≈ 0.3-0.7 m, y = 0) lies at ~70 % of each arm's reach."""


def _panda_pair() -> BimanualRobot:
    joints = [f"panda_joint{i}" for i in range(1, 8)]
    return BimanualRobot(
        name="panda_pair", source="panda",
        left_joints=tuple("left/" + j for j in joints),
        right_joints=tuple("right/" + j for j in joints),
        left_ee="left/panda_hand", right_ee="right/panda_hand",
        mirror_plane=SAGITTAL_PLANE,
        # right: the SRDF "default" posture; left: moved by 0.1-0.2 rad per joint.
        q_start_left=(0.20, -0.60, -0.10, -2.20, 0.10, 1.70, -0.60),
        q_start_right=(0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398),
        x_target=(0.50, 0.0, 0.40),
        locked_joints=(("panda_finger_joint1", 0.0), ("panda_finger_joint2", 0.0)),
        base_poses=(BasePose((0.0, PANDA_PAIR_HALF_SPACING, 0.0)),
                    BasePose((0.0, -PANDA_PAIR_HALF_SPACING, 0.0))),
    )


ROBOTS: MappingProxyType[str, BimanualRobot] = MappingProxyType(
    {r.name: r for r in (_talos(), _baxter(), _panda_pair())}
)
"""The registered bimanual robots, by name (read-only)."""


def names() -> list[str]:
    """Names of the registered bimanual robots, sorted."""
    return sorted(ROBOTS)


def get_robot(robot: str | BimanualRobot) -> BimanualRobot:
    """Return the record of a registered robot (a record passes through unchanged).

    Raises
    ------
    UnknownNameError
        If no robot of that name is registered; the message lists the valid names.
    """
    if isinstance(robot, BimanualRobot):
        return robot
    if not isinstance(robot, str) or robot not in ROBOTS:
        raise UnknownNameError(
            f"no bimanual robot {robot!r}; registered robots: {names()}"
        )
    return ROBOTS[robot]


def build_dual_arm(robot: str | BimanualRobot, *, with_visuals: bool = False) -> DualArm:
    """Load the robot's 14 arm joints as a :class:`DualArm` (everything else locked).

    Parameters
    ----------
    robot : str or BimanualRobot
        A registered name (see :func:`names`) or a record.
    with_visuals : bool
        Also load the visual meshes (for the viewer).

    Raises
    ------
    UnknownNameError
        Unknown robot name (a :class:`FrameNotFoundError`, its subclass, for an unknown
        end-effector frame or joint to keep or lock).
    ModelError
        The locked model does not leave exactly the two arms free.
    """
    spec = get_robot(robot)
    locked = dict(spec.locked_joints)
    if spec.base_poses is not None:
        arms = [load_arm(spec.source, ee.removeprefix(prefix), name=side,
                         base_placement=pose.se3(), locked_joints=locked,
                         with_visuals=with_visuals)
                for side, prefix, ee, pose in zip(
                    ("left", "right"), (LEFT_PREFIX, RIGHT_PREFIX),
                    (spec.left_ee, spec.right_ee), spec.base_poses, strict=True)]
        system = DualArm.from_arms(arms[0], arms[1], spec.mirror_plane)
        for j in spec.left_joints + spec.right_joints:  # unknown -> FrameNotFoundError
            joint_id(system.model, j)
        return system
    active = spec.left_joints + spec.right_joints if spec.lock_others else None
    model = load_robot_model(spec.source, active_joints=active, locked_joints=locked,
                             with_visuals=with_visuals)
    return DualArm.from_robot(model, spec.left_joints, spec.right_joints, spec.left_ee,
                              spec.right_ee, spec.mirror_plane)


@functools.lru_cache(maxsize=None)
def _sign_map_cached(spec: BimanualRobot) -> tuple[float, ...]:
    return _sign_map(spec)


def _sign_map(spec: BimanualRobot) -> tuple[float, ...]:
    system = build_dual_arm(spec)
    S = check_mirror_map(system, derive_mirror_map(system))
    return tuple(S.tolist())


def sign_map(robot: str | BimanualRobot) -> Vector:
    """Return the sign map S of a robot, derived (:func:`derive_mirror_map`) and checked.

    The check is :func:`coopreach.model.mirror.check_mirror_map` (end points, random q) plus
    :func:`mirror_orientation_residual` (hand orientations). Results are cached per record.

    Raises
    ------
    MirrorMapError
        If the robot has no sign-only mirror map; mirror couplings must then be refused.
    UnknownNameError
        If the robot name is unknown.
    """
    spec = get_robot(robot)
    try:
        hash(spec)
    except TypeError:  # a record built with list fields: no cache
        return np.array(_sign_map(spec))
    return np.array(_sign_map_cached(spec))


__all__ = [
    "MIRROR_ORIENTATION_TOLERANCE",
    "PANDA_PAIR_HALF_SPACING",
    "ROBOTS",
    "SAGITTAL_PLANE",
    "BasePose",
    "BimanualRobot",
    "build_dual_arm",
    "derive_mirror_map",
    "get_robot",
    "sign_map",
    "mirror_orientation_residual",
    "names",
]
