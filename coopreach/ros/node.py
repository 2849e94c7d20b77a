"""Both ends of the bridge over real ROS 2 topics (rclpy, the middleware the extra installs).

:class:`RosPlantLink` is the plant's transport (:class:`~.plant.PlantLink`): it publishes
``sensor_msgs/JointState`` on ``/joint_states`` and receives ``std_msgs/Float64MultiArray``
on ``/<controller>/commands``, its callbacks on an executor thread of its own.
:func:`run_controller` spins a :class:`~.controller.ControllerCore` as a node: one command
per new state, at once; when no state has come for ``state_timeout`` seconds it publishes
zero effort once, prints one warning line and stops.

Both use reliable delivery, keep-last :data:`QOS_DEPTH` (ROS's default for topics), their
own ``rclpy`` context, and ROS's environment as given (``ROS_DOMAIN_ID``,
``ROS_AUTOMATIC_DISCOVERY_RANGE``). rclpy is imported inside the functions, so this module
imports without the extra.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .._checks import Vector
from ..exceptions import PeerTimeout, UsageError
from .controller import ControllerCore
from .names import JOINT_STATES, command_label, command_topic, label_stamp, require_ros

QOS_DEPTH = 10
"""History depth of both topics (reliable, keep last)."""
POLL_S = 0.01
"""How often the waits for a peer look again [s]."""
ALONE_EVERY = 10
"""The plant looks for a second plant on ``/joint_states`` every this many samples (a graph
query of a few microseconds), and once before the run."""


def _qos() -> Any:
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QOS_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE)


class _Node:
    """An rclpy node in a context of its own, with its executor (closed by :meth:`close`)."""

    def __init__(self, name: str) -> None:
        rclpy = require_ros()
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def close(self) -> None:
        """Stop the executor, destroy the node, shut the context down."""
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        if self.context.ok():
            self.rclpy.shutdown(context=self.context)


class RosPlantLink:
    """The plant's end: publishes joint states, receives efforts (see the module docstring).

    Parameters
    ----------
    names : sequence of str
        Joint names, stacked (:func:`~.names.urdf_joint_names`).
    controller : str
        Efforts arrive on ``/<controller>/commands``.
    lockstep : bool
        Keep each command by its stamp for :meth:`command` (else only the newest).

    Use it as a context manager (``with RosPlantLink(...) as link:``): the node and its
    thread end on the way out, whatever happens.
    """

    def __init__(self, names: Sequence[str], controller: str, *, lockstep: bool) -> None:
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        self.names = list(names)
        self.nv = len(self.names)
        self.lockstep = lockstep
        self.topic = command_topic(controller)
        self._ros = _Node("coopreach_plant")
        node = self._ros.node
        self._JointState = JointState
        self.pub = node.create_publisher(JointState, JOINT_STATES, _qos())
        self.sub = node.create_subscription(Float64MultiArray, self.topic, self._on_command,
                                            _qos())
        self._cond = threading.Condition()
        self._sent: dict[int, int] = {}
        self._by_stamp: dict[int, Vector] = {}
        self._newest: tuple[int, Vector] | None = None
        self.latencies: dict[int, float] = {}
        self.rejected = 0
        self.received = 0
        self._thread = threading.Thread(target=self._spin, name="coopreach-plant-ros",
                                        daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self._ros.executor.spin()
        except Exception:  # the context shut down under it: the link is closing
            pass

    def __enter__(self) -> RosPlantLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """End the node and its thread."""
        self._ros.close()
        self._thread.join(timeout=2.0)

    def _on_command(self, msg: Any, info: Any) -> None:
        now = info["received_timestamp"]  # the middleware's receipt [ns, system clock]
        data = np.array(msg.data, dtype=float)
        if data.shape != (self.nv,) or not np.all(np.isfinite(data)):
            with self._cond:
                self.rejected += 1
            if self.rejected == 1:
                print(f"coopreach ros plant: warning: ignored a command on {self.topic} with "
                      f"{data.size} values (expected {self.nv} finite efforts, one per joint "
                      f"of {self.names})", file=sys.stderr)
            return
        stamp = label_stamp(msg.layout.dim[0].label) if msg.layout.dim else None
        with self._cond:
            self.received += 1
            if stamp is not None:
                if stamp in self._sent and stamp not in self.latencies:
                    self.latencies[stamp] = (now - self._sent[stamp]) * 1e-9
                if self.lockstep:
                    self._by_stamp[stamp] = data
            if stamp is None:  # another node's command (or the zero effort): by arrival
                self._newest = (self._newest[0] if self._newest else -1, data)
            elif self._newest is None or stamp >= self._newest[0]:
                self._newest = (stamp, data)
            self._cond.notify_all()

    def wait_for_peer(self, wait_s: float) -> None:
        """Return once a node subscribes to the states and one publishes efforts.

        Raises
        ------
        PeerTimeout
            Not within ``wait_s`` [s].
        """
        deadline = time.monotonic() + wait_s
        while not (self.pub.get_subscription_count() and self.sub.get_publisher_count()):
            if time.monotonic() > deadline:
                raise PeerTimeout(
                    f"no controller within {wait_s:g} s: {JOINT_STATES} has "
                    f"{self.pub.get_subscription_count()} subscribers and {self.topic} "
                    f"{self.sub.get_publisher_count()} publishers; start `coopreach ros "
                    "controller` with the same scenario and --controller, in the same "
                    "ROS_DOMAIN_ID (or raise --wait)")
            time.sleep(POLL_S)
        self._alone()

    def _alone(self) -> None:
        """Refuse a second plant on ``/joint_states`` (:class:`UsageError`).

        Its states would get this run's commands (a controller answers one stamp once), and
        this run its commands.
        """
        others = self._ros.node.count_publishers(JOINT_STATES) - 1
        if others > 0:
            raise UsageError(
                f"another node ({others}) publishes on {JOINT_STATES} in this ROS_DOMAIN_ID: "
                "a controller cannot serve two plants; stop the other plant or give each "
                "pair its own ROS_DOMAIN_ID")

    def publish_state(self, stamp: int, q: Vector, v: Vector, effort: Vector) -> None:
        """Publish the state stamped ``stamp`` [ns]; its first publication starts the clock.

        The latency of its command is measured from here (system clock) to the middleware's
        receipt of the command (``received_timestamp`` of its message info), so it holds
        the transport both ways and the controller's work, not the wait for this process's
        executor thread.
        """
        msg = self._JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp), 10**9)
        msg.name = self.names
        msg.position = [float(x) for x in q]
        msg.velocity = [float(x) for x in v]
        msg.effort = [float(x) for x in effort]
        with self._cond:
            first = stamp not in self._sent
            self._sent.setdefault(stamp, time.time_ns())
        if first and len(self._sent) % ALONE_EVERY == 0:
            self._alone()
        self.pub.publish(msg)

    def command(self, stamp: int, timeout: float) -> Vector | None:
        """The command computed from state ``stamp`` (lockstep), waiting up to ``timeout``."""
        with self._cond:
            self._cond.wait_for(lambda: stamp in self._by_stamp, timeout=max(timeout, 0.0))
            return self._by_stamp.pop(stamp, None)

    def latest(self) -> Vector | None:
        """The newest command received, or ``None``."""
        with self._cond:
            return None if self._newest is None else self._newest[1].copy()


def run_controller(core: ControllerCore, controller: str, *, t_final: float | None = None,
                   state_timeout: float = 1.0, wait_s: float = 20.0,
                   say: Callable[[str], Any] = print) -> dict[str, Any]:
    """Spin ``core`` as a ROS 2 node until the states stop (or ``t_final`` is computed).

    Parameters
    ----------
    core : ControllerCore
        The scenario's controller.
    controller : str
        Efforts go on ``/<controller>/commands``.
    t_final : float, optional
        Stop after the command for the state at ``t_final`` [s].
    state_timeout : float
        After the first state: with none for this long [s], publish zero effort once, warn
        in one line and stop.
    wait_s : float
        The longest wait for the first state [s].
    say : callable
        Where the warning line goes (default: print to standard error).

    Returns
    -------
    dict
        ``computed``, ``held`` (late states), ``rate_hz`` (states computed on per second
        of wall time), ``compute_median_s``, ``compute_p99_s`` (the callback's time),
        ``stopped`` (``"t_final"`` or ``"timeout"``).

    Raises
    ------
    PeerTimeout
        No state within ``wait_s``.
    OptionError
        A state this controller cannot read (other joints, another rate).
    """
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    topic = command_topic(controller)
    ros = _Node(f"coopreach_{controller}")
    pub = ros.node.create_publisher(Float64MultiArray, topic, _qos())
    nv = core.nv
    final_ns = None if t_final is None else int(round(t_final * 1e9))
    times: list[float] = []
    seen: list[float] = []
    failure: list[BaseException] = []
    stopped: list[str] = []

    def publish(stamp: int | None, tau: Vector) -> None:
        msg = Float64MultiArray()
        label = "effort" if stamp is None else command_label(stamp)
        msg.layout.dim = [MultiArrayDimension(label=label, size=nv, stride=nv)]
        msg.data = [float(x) for x in tau]
        pub.publish(msg)

    def on_state(msg: Any) -> None:
        if stopped or failure:
            return
        start = time.perf_counter()
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        try:
            out_stamp, tau = core.on_state(stamp, list(msg.name), msg.position, msg.velocity)
        except BaseException as exc:  # raised again from the main loop
            failure.append(exc)
            return
        publish(out_stamp, tau)
        seen.append(start)
        times.append(time.perf_counter() - start)
        if final_ns is not None and stamp >= final_ns:
            stopped.append("t_final")

    ros.node.create_subscription(JointState, JOINT_STATES, on_state, _qos())
    try:
        deadline = time.monotonic() + wait_s
        while not stopped:
            ros.executor.spin_once(timeout_sec=POLL_S)
            if failure:
                raise failure[0]
            if not seen:
                if time.monotonic() > deadline:
                    raise PeerTimeout(f"no state on {JOINT_STATES} within {wait_s:g} s; start "
                                      "`coopreach ros plant` in the same ROS_DOMAIN_ID (or "
                                      "raise --wait)")
            elif time.perf_counter() - seen[-1] > state_timeout:
                publish(None, np.zeros(nv))
                say(f"coopreach ros controller: warning: no state on {JOINT_STATES} for "
                    f"{state_timeout:g} s; commanded zero effort on {topic} and stopped")
                stopped.append("timeout")
        pub.wait_for_all_acked(timeout=_duration(1.0))
    finally:
        ros.close()
    span = seen[-1] - seen[0] if len(seen) > 1 else 0.0
    dt = np.array(times) if times else np.zeros(1)
    return dict(computed=core.computed, held=core.held,
                rate_hz=(len(seen) - 1) / span if span > 0 else 0.0,
                compute_median_s=float(np.median(dt)),
                compute_p99_s=float(np.percentile(dt, 99)), stopped=stopped[0])


def _duration(seconds: float) -> Any:
    from rclpy.duration import Duration

    return Duration(seconds=seconds)
