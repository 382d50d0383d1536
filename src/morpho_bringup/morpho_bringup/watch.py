"""The runner's view of the graph: PX4, trajectory and simulator status, odometry and fold.

Odometry and fold state come from the recorder's raw messages (one subscription per
topic in the runner, not two), decoded only every ``decimate``-th message: the runner
needs them for progress lines and the in-flight checks, not at their full rate.
"""
from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState

from morpho_msgs_py import convert
from morpho_msgs_py.diagnostics import status_values
from morpho_msgs_py.qos import qos_for


class GraphWatch:
    """Subscriptions (and recorder taps) that keep ``state`` (a dict shared with the runner) current."""

    def __init__(self, node, state: dict, recorder, decimate: int = 6):
        self.state = state
        node.create_subscription(DiagnosticArray, "/morpho/px4/status", self.on_px4, qos_for("/morpho/px4/status"))
        node.create_subscription(DiagnosticArray, "/morpho/trajectory/status", self.on_traj,
                                 qos_for("/morpho/trajectory/status"))
        node.create_subscription(DiagnosticArray, "/morpho/sim/status", self.on_sim, qos_for("/morpho/sim/status"))
        recorder.tap("/morpho/odometry", Odometry, self.on_odom, decimate)
        recorder.tap("/morpho/fold/state", JointState, self.on_fold, max(1, decimate // 2))

    def on_px4(self, msg) -> None:
        self.state["px4"] = status_values(msg)

    def on_traj(self, msg) -> None:
        self.state["traj"] = status_values(msg)

    def on_sim(self, msg) -> None:
        self.state["sim"] = status_values(msg)
        self.state["sim_rx_wall"] = time.monotonic()

    def on_odom(self, msg) -> None:
        try:
            self.state["odom"] = convert.odometry_from_msg(msg)
        except convert.NonFiniteMessage:
            pass

    def on_fold(self, msg) -> None:
        try:
            self.state["alpha"] = convert.fold_from_msg(msg)[1]
        except convert.NonFiniteMessage:
            pass
