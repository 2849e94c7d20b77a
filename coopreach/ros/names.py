"""What both ends of the bridge agree on: joint names, topics, stamps and the command's tag.

Joint names are the URDFs' (``joint1``, ``panda_joint4``, ``arm_left_1_joint``), both arms'
in the stacked order (left, then right); when the two arms share a name (two copies of one
URDF) every name gets the prefix ``left_`` or ``right_``. The state goes on
:data:`JOINT_STATES` (``sensor_msgs/JointState``), the efforts on ``/<controller>/commands``
(``std_msgs/Float64MultiArray``, one number per joint in the same order), as a ros2_control
``forward_command_controller`` of the effort interface takes them.

Sample times travel as ROS stamps in nanoseconds: the plant stamps the state at t_k = k T_s
with ``round(t_k · 1e9)`` and the controller recovers k = round(stamp / T_s) and computes at
t_k = k T_s, the same floating-point number (so a lockstep run repeats ``coopreach run``'s
arithmetic). The controller's command carries the stamp of the state it was computed from in
its layout's label (:func:`command_label`): ros2_control ignores the layout, the plant reads it
to pair each command with its state (the latency, and lockstep).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ..exceptions import OptionalDependencyError, OptionError

ROS_INSTALL = 'pip install "coopreach[ros]"'
"""The line that installs the bridge's dependencies (rclpy, messages, Fast DDS, rosbags)."""
JOINT_STATES = "/joint_states"
"""The topic the plant publishes ``sensor_msgs/JointState`` on."""
DEFAULT_CONTROLLER = "effort_controller"
"""The default controller name: efforts on ``/effort_controller/commands``."""
LABEL = "effort"
"""The label of the command's one layout dimension; ``effort@STAMP_NS`` with its stamp."""


def require_ros() -> Any:
    """``rclpy``, after checking that it and the message packages import.

    Raises
    ------
    OptionalDependencyError
        rclpy, std_msgs or sensor_msgs is missing: one line naming the install command.
    """
    try:
        import rclpy
        import sensor_msgs.msg  # noqa: F401
        import std_msgs.msg  # noqa: F401
    except ImportError as exc:
        raise OptionalDependencyError(
            f"the ROS 2 bridge needs rclpy, std_msgs and sensor_msgs, which could not be "
            f"imported ({exc}); install them with: {ROS_INSTALL}") from None
    return rclpy


def require_bags() -> Any:
    """The ``rosbags`` package's ``rosbag2`` module (the bag reader and writer).

    Raises
    ------
    OptionalDependencyError
        rosbags is missing: one line naming the install command.
    """
    try:
        import rosbags.rosbag2 as rosbag2
    except ImportError as exc:
        raise OptionalDependencyError(
            f"ROS 2 bags need rosbags, which could not be imported ({exc}); install it with: "
            f"{ROS_INSTALL}") from None
    return rosbag2


def urdf_joint_names(system: Any) -> list[str]:
    """Both arms' joint names as in their URDFs, stacked, prefixed when they collide.

    The combined model of two copies of one URDF names the joints ``left/joint1``; the URDF
    name is the part after ``left/``. A bimanual robot's names are its URDF's already.
    """
    sides = []
    for side, names in zip(("left", "right"), system.joint_names, strict=True):
        sides.append([n.removeprefix(f"{side}/") for n in names])
    if set(sides[0]) & set(sides[1]):
        sides = [[f"{side}_{n}" for n in names]
                 for side, names in zip(("left", "right"), sides, strict=True)]
    return [*sides[0], *sides[1]]


def check_one_position_per_joint(system: Any) -> None:
    """Refuse arms whose q has more numbers than joints (a JointState has one each).

    Raises
    ------
    OptionError
        nq ≠ nv (a continuous joint stored as cos, sin).
    """
    if system.nq != system.nv:
        raise OptionError(f"a JointState carries one position per joint; these arms have "
                          f"nq = {system.nq} coordinates for nv = {system.nv} joints; use "
                          "arms with revolute or prismatic joints only")


def command_topic(controller: str) -> str:
    """``/<controller>/commands``, checked as a ROS name.

    Raises
    ------
    OptionError
        A name with characters ROS refuses, or empty.
    """
    ok = (controller and controller[0].isalpha() and all(c.isalnum() or c == "_"
                                                         for c in controller))
    if not ok:
        raise OptionError(f"controller name {controller!r} is not a ROS name; use letters, "
                          f"digits and '_', starting with a letter, e.g. {DEFAULT_CONTROLLER}")
    return f"/{controller}/commands"


def stamp_ns(t: float) -> int:
    """The stamp of sample time ``t`` [s], in whole nanoseconds."""
    return int(round(t * 1e9))


def sample_index(stamp: int, period: float) -> int:
    """k with ``stamp_ns(k · period) == stamp``: the sample a stamp names.

    Raises
    ------
    OptionError
        A stamp off the grid of ``period`` by more than 1 µs (a plant at another rate).
    """
    k = int(round(stamp / (period * 1e9)))
    if abs(k * period * 1e9 - stamp) > 1e3:
        raise OptionError(f"state stamp {stamp} ns is not a whole number of sampling periods "
                          f"T_s = {period:g} s; run the plant at the controller's rate_hz "
                          f"({1 / period:g} Hz)")
    return k


def command_label(stamp: int) -> str:
    """The command's layout label: ``effort@STAMP_NS``."""
    return f"{LABEL}@{stamp}"


def label_stamp(label: str) -> int | None:
    """The stamp a command's label carries, or ``None`` (a command from another node)."""
    head, sep, tail = label.partition("@")
    if head != LABEL or not sep or not tail.isdigit():
        return None
    return int(tail)


def order_of(received: Sequence[str], expected: Sequence[str]) -> list[int] | None:
    """Indices that put ``received`` names in ``expected``'s order; ``None`` if one lacks."""
    where = {n: i for i, n in enumerate(received)}
    if any(n not in where for n in expected):
        return None
    return [where[n] for n in expected]
