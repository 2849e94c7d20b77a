"""A ROS 2 bridge: the sampled controller as a node, coopreach as simulated hardware, bags.

Modules: :mod:`~.names` (joint names, topics, stamps: no ROS needed), :mod:`~.plant` (the
plant's side of the sampled-data loop, over any link), :mod:`~.controller` (the controller's
side), :mod:`~.node` (both sides over real ROS 2 topics, with ``rclpy``) and :mod:`~.bag`
(runs recorded as ROS 2 bags with ``rosbags``). The commands are ``coopreach ros plant`` and
``coopreach ros controller`` (:mod:`coopreach.cli.ros`); ``docs/guide/real_robot.rst`` says
how they meet ros2_control.

Only :mod:`~.node` and :mod:`~.bag` need the optional extra (``pip install
"coopreach[ros]"``); importing this package does not.
"""

from .names import ROS_INSTALL, require_ros

__all__ = ["ROS_INSTALL", "require_ros"]
