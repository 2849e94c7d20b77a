"""Runs recorded as ROS 2 bags (rosbag2, SQLite storage, CDR messages) and read back.

:func:`write_bag` writes a finished run as ``ros2 bag record`` would have recorded the bridge:
``/joint_states`` (``sensor_msgs/msg/JointState``: the joint names of :mod:`~.names`, q, v
and the applied effort τ at every output sample, stamped with the sample time) and
:data:`INFO_TOPIC` (``std_msgs/msg/String``, one message: JSON naming the scenario, its
coupling and ``--set`` values, so that ``coopreach view`` can draw the arms). The same JSON is
the bag's ``custom_data`` entry ``coopreach``. The messages are serialised by ``rosbags``
(pure Python, no ROS needed) in the Kilted type definitions; ``ros2 bag info`` and ``ros2 bag
play`` read the folder, and rclpy's own ``deserialize_message`` reads its bytes (checked in
tests/test_ros_bag.py). :func:`read_bag` is the way back.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._checks import Vector
from ..exceptions import DataFileError, UsageError
from .names import JOINT_STATES, require_bags, stamp_ns, urdf_joint_names

INFO_TOPIC = "/coopreach/run_info"
"""The topic of the run's description (one ``std_msgs/msg/String`` of JSON)."""
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
STRING_TYPE = "std_msgs/msg/String"


def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(getattr(Stores, "ROS2_KILTED", Stores.LATEST))


def check_bag_path(path: Path) -> None:
    """Refuse ``--bag`` without rosbags or onto an existing path (before the run starts).

    Raises
    ------
    OptionalDependencyError
        rosbags is not installed.
    UsageError
        ``path`` exists (a bag is written into a new folder), or its parent is missing.
    """
    require_bags()
    if path.exists() or path.is_symlink():
        raise UsageError(f"--bag {str(path)!r} exists; a bag is written into a new folder: "
                         "pass a path that does not exist yet")
    if not path.parent.is_dir():
        raise UsageError(f"--bag {str(path)!r}: its folder {str(path.parent)!r} does not "
                         "exist; create it or pass another path")


def write_bag(path: Path, traj: Any, system: Any, run_info: dict[str, Any]) -> Path:
    """Write ``traj`` (t, q, v, τ of ``system``'s arms) as a ROS 2 bag folder at ``path``.

    Parameters
    ----------
    path : Path
        A new folder (rosbag2 writes ``metadata.yaml`` and the ``.db3`` file into it).
    traj : Trajectory
        The run.
    system : DualArm
        Its arms (for the joint names).
    run_info : dict
        JSON-ready description: at least ``scenario``; ``coupling``, ``settings``.

    Returns
    -------
    Path
        ``path``.
    """
    rosbag2 = require_bags()
    store = _typestore()
    JointState = store.types[JOINT_STATE_TYPE]
    String = store.types[STRING_TYPE]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    names = urdf_joint_names(system)
    q = np.hstack([traj.q_left, traj.q_right])
    v = np.hstack([traj.v_left, traj.v_right])
    tau = np.hstack([traj.tau_left, traj.tau_right])
    text = json.dumps({**run_info, "joint_names": names})
    with rosbag2.Writer(path, version=rosbag2.Writer.VERSION_LATEST) as writer:
        writer.set_custom_data("coopreach", text)
        info = writer.add_connection(INFO_TOPIC, STRING_TYPE, typestore=store)
        states = writer.add_connection(JOINT_STATES, JOINT_STATE_TYPE, typestore=store)
        writer.write(info, 0, store.serialize_cdr(String(data=text), STRING_TYPE))
        for k, t in enumerate(traj.t):
            ns = stamp_ns(float(t))
            sec, nanosec = divmod(ns, 10**9)
            msg = JointState(header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=""),
                             name=names, position=q[k], velocity=v[k], effort=tau[k])
            writer.write(states, ns, store.serialize_cdr(msg, JOINT_STATE_TYPE))
    return path


@dataclass(frozen=True)
class BagRun:
    """A run read back from a bag.

    Attributes
    ----------
    info : dict
        The run's description (``scenario``, ``coupling``, ``settings``, ``joint_names``).
    t : ndarray, shape (N,)
        Sample times [s], from the stamps.
    q, v, effort : ndarray, shape (N, n)
        Per joint in ``info["joint_names"]``'s order [rad, rad/s, N·m].
    """

    info: dict[str, Any]
    t: Vector
    q: Vector
    v: Vector
    effort: Vector


def is_bag(path: Path) -> bool:
    """Whether ``path`` is a rosbag2 folder (it holds ``metadata.yaml``)."""
    return path.is_dir() and (path / "metadata.yaml").is_file()


def read_bag(path: Path) -> BagRun:
    """Read a bag written by :func:`write_bag` (or recorded from the bridge's topics).

    Raises
    ------
    DataFileError
        Not a readable bag, no run description, or joint states without the recorded joints.
    """
    rosbag2 = require_bags()
    store = _typestore()
    label = f"bag {str(path)!r}"
    info: dict[str, Any] | None = None
    states: list[Any] = []
    try:
        with rosbag2.Reader(path) as reader:
            for conn, _, raw in reader.messages():
                if conn.topic == INFO_TOPIC and info is None:
                    info = json.loads(store.deserialize_cdr(raw, conn.msgtype).data)
                    if not isinstance(info, dict):
                        raise ValueError(f"its {INFO_TOPIC} message holds "
                                         f"{type(info).__name__} JSON, expected an object")
                elif conn.topic == JOINT_STATES and conn.msgtype == JOINT_STATE_TYPE:
                    states.append(store.deserialize_cdr(raw, conn.msgtype))
        rows = [_state_row(msg, info) for msg in states]
    except (rosbag2.ReaderError, ValueError, KeyError, TypeError) as exc:
        raise DataFileError(f"{label} cannot be read ({exc}); pass a bag folder written by "
                            "coopreach run --bag") from None
    if info is None or "scenario" not in info:
        raise DataFileError(f"{label} has no {INFO_TOPIC} message naming the scenario, so "
                            "the arms to draw are unknown; pass a bag written by coopreach "
                            "run --bag")
    if not rows:
        raise DataFileError(f"{label} holds no {JOINT_STATES} messages")
    t = np.array([r[0] for r in rows])
    if not np.all(np.diff(t) > 0):
        raise DataFileError(f"{label}: the joint states' stamps do not increase")
    return BagRun(info, t, *(np.array([r[i] for r in rows]) for i in (1, 2, 3)))


def _state_row(msg: Any, info: dict[str, Any] | None) -> tuple[float, Vector, Vector, Vector]:
    names = list(msg.name)
    expected = names if info is None else info.get("joint_names", names)
    where = {n: i for i, n in enumerate(names)}
    missing = [n for n in expected if n not in where]
    if missing:
        raise ValueError(f"a joint state lacks joints {missing}")
    order = [where[n] for n in expected]
    for field in ("position", "velocity", "effort"):
        size = len(getattr(msg, field))
        if size not in (0, len(names)):
            raise ValueError(f"a joint state with {len(names)} names carries {size} "
                             f"{field} values, expected one per name (or none)")
    t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9

    def pick(values: Any) -> Vector:
        arr = np.asarray(values, dtype=float)
        return arr[order] if arr.size else np.full(len(order), np.nan)

    return t, pick(msg.position), pick(msg.velocity), pick(msg.effort)
