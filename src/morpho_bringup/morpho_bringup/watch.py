"""The runner's view of the graph: every node's status (from /diagnostics), odometry and fold.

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
from morpho_msgs_py.diagnostics import DIAGNOSTICS_TOPIC, level_name, mission_epoch, status_values
from morpho_msgs_py.qos import qos_for


class GraphWatch:
    """Subscriptions (and recorder taps) that keep ``state`` (a dict shared with the runner) current.

    ``state['px4']``, ``['traj']``, ``['sim']``: the key/values of the bridge's, trajectory
    generator's and simulator's statuses; ``state['mission_epoch_s']``: where the mission clock
    was 0 (from the first running trajectory status); ``state['levels']``: ``{node: (level, message)}``
    of every node that reported on /diagnostics; ``on_level_change(node, old, new,
    message)`` is called when a node's level changes.
    """

    KEYS = {"px4_bridge": "px4", "trajectory_generator": "traj", "sim": "sim"}

    def __init__(self, node, state: dict, recorder, decimate: int = 6, on_level_change=None):
        self.state = state
        state.setdefault("levels", {})
        self.on_level_change = on_level_change
        node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self.on_diagnostics, qos_for(DIAGNOSTICS_TOPIC))
        recorder.tap("/morpho/odometry", Odometry, self.on_odom, decimate)
        recorder.tap("/morpho/fold/state", JointState, self.on_fold, max(1, decimate // 2))

    def on_diagnostics(self, msg) -> None:
        for st in msg.status:
            key = self.KEYS.get(st.name)
            if key is not None:
                self.state[key] = status_values(msg, st.name)
                if key == "traj" and self.state.get("mission_epoch_s") is None:
                    self.state["mission_epoch_s"] = mission_epoch(convert.stamp_to_sec(msg.header.stamp),
                                                                  self.state[key])
                if key == "sim":
                    self.state["sim_rx_wall"] = time.monotonic()
            level = level_name(st.level)
            old = self.state["levels"].get(st.name)
            self.state["levels"][st.name] = (level, st.message)
            if self.on_level_change is not None and (old is None or old[0] != level):
                self.on_level_change(st.name, None if old is None else old[0], level, st.message)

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
