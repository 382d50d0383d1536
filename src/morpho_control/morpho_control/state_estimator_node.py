"""ROS 2 node `state_estimator`: /mocap/pose -> /morpho/odometry (map_ned / base_link_frd).

Thin shell over :mod:`morpho_control.estimator`: converts the mocap convention at the edge
(``mocap_convention``: enu | ned | yup), applies the marker's alpha/2 (the rigid body is on
the lower arm), publishes odometry on every accepted sample, bridges dropouts by
prediction from a watchdog timer, and stops publishing when the mocap is stale or frozen
(the position controller then fails safe). Rejected samples are logged, never forwarded.
"""
from __future__ import annotations

import sys

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import JointState

from morpho_msgs_py import convert, frames
from morpho_msgs_py.diagnostics import status_msg
from morpho_msgs_py.node_params import ParameterError, clock_ready, declare_specs, run_node
from morpho_msgs_py.qos import qos_for

from .estimator import STATUS_OK, STATUS_PREDICTING, MocapEstimator, StatusLog
from .params import ESTIMATOR_SPECS, estimator_params


class StateEstimatorNode(Node):
    def __init__(self, **node_options):
        super().__init__("state_estimator", **node_options)
        v = declare_specs(self, ESTIMATOR_SPECS)
        self.convention = v["mocap_convention"]
        mocap_topic = v["mocap_topic"]
        self.marker_on_lower_arm = v["marker_on_lower_arm"]
        try:
            self.est = MocapEstimator(estimator_params(v))
        except ValueError as exc:
            raise ParameterError(self.get_name(), "stale_s/predict_s", None, str(exc)) from None
        watchdog_hz = v["watchdog_rate_hz"]

        self.pub = self.create_publisher(Odometry, "/morpho/odometry", qos_for("/morpho/odometry"))
        self.status_pub = self.create_publisher(DiagnosticArray, "/morpho/estimator/status",
                                                qos_for("/morpho/estimator/status"))
        self.create_subscription(PoseStamped, mocap_topic, self.on_pose, qos_for("/mocap/pose"))
        self.create_subscription(JointState, "/morpho/fold/state", self.on_fold, qos_for("/morpho/fold/state"))
        self.create_timer(1.0 / watchdog_hz, self.on_watchdog)
        self.create_timer(0.5, self.on_status)
        self.status_log = StatusLog()
        self.get_logger().info(f"mocap {mocap_topic} ({self.convention}) -> /morpho/odometry")

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def on_fold(self, msg: JointState) -> None:
        try:
            _, alpha, _ = convert.fold_from_msg(msg)
        except convert.NonFiniteMessage as exc:
            self.get_logger().warn(f"fold state rejected: {exc}", throttle_duration_sec=1.0)
            return
        if self.marker_on_lower_arm:
            self.est.set_alpha(alpha)

    def on_pose(self, msg: PoseStamped) -> None:
        try:
            t, pos, q = convert.pose_from_msg(msg)
        except convert.NonFiniteMessage as exc:
            self.est.counts["non_finite"] += 1
            self.get_logger().warn(f"mocap pose rejected: {exc}", throttle_duration_sec=1.0)
            return
        ok, why = self.est.on_pose(t, frames.position_to_ned(pos, self.convention),
                                   frames.quat_to_ned_frd(q, self.convention))
        if not ok:
            self.get_logger().warn(f"mocap pose rejected: {why}", throttle_duration_sec=1.0)
            return
        age = self.now_s() - t
        if age > self.est.params.stale_s:
            # a sample this old (latency spike, or a mocap clock not synchronised with ours)
            # must not keep odometry flowing: the watchdog reports the estimator stale
            self.get_logger().warn(f"mocap pose {age:.3f} s old (> stale_s): not published",
                                   throttle_duration_sec=1.0)
            return
        self.publish(self.est.estimate(t))

    def publish(self, e) -> None:
        self.pub.publish(convert.odometry_to_msg(convert.OdometryData(
            e.t, e.pos_ned, e.quat_xyzw, e.vel_ned, e.omega_frd, e.pos_var_m2, e.vel_var)))

    def on_watchdog(self) -> None:
        if not clock_ready(self):   # use_sim_time before the first /clock
            return
        e = self.est.estimate(self.now_s())
        line = self.status_log.update(e.t, e.status, e.age_s)
        if line is not None:
            level, text = line
            # two call sites: rclpy refuses one call site logging at two severities
            if level == "info":
                self.get_logger().info(text)
            else:
                self.get_logger().warn(text)
        if e.status == STATUS_PREDICTING:
            self.publish(e)

    def on_status(self) -> None:
        if not clock_ready(self):   # use_sim_time before the first /clock
            return
        e = self.est.estimate(self.now_s())
        level = "ok" if e.status == STATUS_OK else ("warn" if e.status == STATUS_PREDICTING else "error")
        self.status_pub.publish(status_msg(self.now_s(), "state_estimator", level, e.status,
                                           dict(age_s=f"{e.age_s:.3f}", **self.est.counts)))


def main(args=None) -> int:
    return run_node(StateEstimatorNode, args)


if __name__ == "__main__":
    sys.exit(main())
