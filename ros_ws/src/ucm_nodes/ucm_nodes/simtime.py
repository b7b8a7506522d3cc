"""A node's clock that follows sim time from the stamps it receives, without a /clock reader.

``use_sim_time: true`` makes rclpy's time source subscribe to ``/clock`` in every node: in
lockstep that is one more delivery and executor wake-up per node per tick (measured in
docs/ros_graph.md, "Cost per tick"), although the plant already reads ``/clock`` for its
ticks and the controller and recorder hold sim time in every stamp they receive. Such a
node runs with ``use_sim_time: false`` and calls `follow_sim_time` with each stamp: its
``get_clock().now()`` is then sim time exactly as rclpy's time source would set it.
"""

from __future__ import annotations

from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.time import Time


def follow_sim_time(node: Node, stamp_ns: int) -> None:
    """Set the node's ROS clock to sim time `stamp_ns` [ns] (as a /clock message would)."""
    clock = node.get_clock()
    if not clock.ros_time_is_active:
        clock._set_ros_time_is_active(True)  # what rclpy's TimeSource does on use_sim_time
    clock.set_ros_time_override(Time(nanoseconds=stamp_ns, clock_type=ClockType.ROS_TIME))
