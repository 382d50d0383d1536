"""Publish a node's status where ROS tools look for it (imports rclpy).

Each node's status is one DiagnosticStatus named after the node, on ``/diagnostics`` (the
standard topic: rqt_robot_monitor, diagnostic_aggregator, Foxglove's diagnostics panels,
the runner and ``morpho bag`` read it) and, for the nodes that have one, on the node's own
``/morpho/*/status`` topic, which other nodes of the stack consume (the bridge's armed and
offboard state, the trajectory generator's state). One message object, two publishers.

Levels, as ROS tools read them: OK nominal; WARN degraded but flying as intended (e.g.
mocap dropout bridged by prediction, holding for setpoints); ERROR a fault the node acts on
(failsafe output, stale input, refused configuration); STALE the node has none of the
inputs it reports on yet (nothing to judge).
"""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node

from .diagnostics import DIAGNOSTICS_TOPIC, status_msg
from .qos import qos_for


class StatusPublisher:
    def __init__(self, node: Node, own_topic: str | None = None):
        self.name = node.get_name()
        self.diag = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, qos_for(DIAGNOSTICS_TOPIC))
        self.own = None if own_topic is None else node.create_publisher(DiagnosticArray, own_topic,
                                                                       qos_for(own_topic))

    def publish(self, t: float, level: str, message: str, values: dict) -> None:
        msg = status_msg(t, self.name, level, message, values)
        if self.own is not None:
            self.own.publish(msg)
        self.diag.publish(msg)
