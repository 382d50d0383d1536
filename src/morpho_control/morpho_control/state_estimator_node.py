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
from morpho_msgs_py.node_params import clock_ready, declare, run_node
from morpho_msgs_py.qos import qos_for

from .estimator import STATUS_OK, STATUS_PREDICTING, EstimatorParams, MocapEstimator, StatusLog


class StateEstimatorNode(Node):
    def __init__(self):
        super().__init__("state_estimator")
        self.convention = declare(self, "mocap_convention", "enu",
                                  "world/body convention of the mocap pose: enu (z up, FLU body), "
                                  "ned, or yup (x north, y up, z east)", choices=frames.CONVENTIONS)
        mocap_topic = declare(self, "mocap_topic", "/mocap/pose", "PoseStamped topic of the mocap rigid body")
        self.marker_on_lower_arm = declare(
            self, "marker_on_lower_arm", True,
            "the rigid body is defined on the lower arm (yawed +alpha/2 from the body frame)")
        params = EstimatorParams(
            pos_noise_m=declare(self, "pos_noise_m", 0.002, "mocap position noise, 1 sigma [m]", lo=1e-5, hi=0.5),
            accel_noise_mps2=declare(self, "accel_noise_mps2", 4.0, "process noise: white acceleration [m/s^2]", lo=0.01, hi=100.0),
            gate_sigma=declare(self, "gate_sigma", 6.0, "outlier gate in innovation standard deviations", lo=1.0, hi=100.0),
            jump_m=declare(self, "jump_m", 0.15, "never reject a sample closer than this to the prediction [m]", lo=0.001, hi=10.0),
            reinit_after=declare(self, "reinit_after", 10, "consecutive outliers before re-initialising", lo=1, hi=1000),
            freeze_samples=declare(self, "freeze_samples", 25, "identical poses in a row that mean a frozen tracker", lo=2, hi=10000),
            predict_s=declare(self, "predict_s", 0.02, "sample age beyond which odometry is a prediction [s]", lo=0.001, hi=1.0),
            stale_s=declare(self, "stale_s", 0.25, "sample age beyond which odometry stops [s]", lo=0.002, hi=10.0),
        )
        try:
            self.est = MocapEstimator(params)
        except ValueError as exc:
            from morpho_msgs_py.node_params import ParameterError

            raise ParameterError(self.get_name(), "stale_s/predict_s", None, str(exc)) from None
        watchdog_hz = declare(self, "watchdog_rate_hz", 50.0, "rate of dropout prediction and staleness checks [Hz]", lo=5.0, hi=1000.0)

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
