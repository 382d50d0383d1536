"""ROS 2 node `state_estimator`: /mocap/pose -> /morpho/odometry (map_ned / base_link_frd).

Thin shell over :mod:`morpho_control.estimator`: converts the mocap convention at the edge
(``mocap_convention``: enu | ned | yup), applies the marker's alpha/2 (the rigid body is on
the lower arm), publishes odometry on every accepted sample, bridges dropouts by
prediction from a watchdog timer, and stops publishing when the mocap is stale or frozen
(the position controller then fails safe). Rejected samples are logged, never forwarded.

Mocap is subscribed with the sensor-data QoS (best effort), which matches best-effort and
reliable drivers alike; QoS overrides are enabled on that subscription
(``qos_overrides.<mocap_topic>.subscription.reliability`` etc.). The input is a
PoseStamped, or with ``mocap_message:=mocap4r2_rigid_bodies`` one body of mocap4r2's
RigidBodies (mocap4r2_msgs imported only then). Where tf2_msgs is installed, each
published odometry sample also goes out as ``map -> base_link`` on ``/tf`` (ENU / FLU, REP-105).

The fold measured (optional): with ``mocap_upper_arm_topic`` set, a second rigid body on the
upper arm (same message type, convention and QoS as the main one; with mocap4r2 the body
``mocap_upper_arm_rigid_body``) gives alpha as the two arms' relative yaw
(:class:`morpho_control.estimator.ArmFoldMeter`), published on ``/morpho/fold/measured``
(header.frame_id ``mocap``) for every accepted pair; rejected or stale samples are counted
in the status and logged, never published.
"""
from __future__ import annotations

import sys

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import JointState

from morpho_msgs_py import convert, frames, viz
from morpho_msgs_py.node_params import ParameterError, clock_ready, declare_specs, run_node
from morpho_msgs_py.qos import MOCAP_SUBSCRIPTION, TF, overridable, publisher, subscription
from morpho_msgs_py.status_pub import StatusPublisher

try:
    from tf2_msgs.msg import TFMessage
except ImportError:     # no tf2_msgs wheel on PyPI: no live /tf there (bags get theirs from the recorder)
    TFMessage = None

from . import adapters
from .estimator import ArmFoldMeter
from .loops import EstimatorLoop
from .params import ESTIMATOR_SPECS, estimator_params


class StateEstimatorNode(Node):
    def __init__(self, **node_options):
        super().__init__("state_estimator", **node_options)
        v = declare_specs(self, ESTIMATOR_SPECS)
        self.convention = v["mocap_convention"]
        mocap_topic = v["mocap_topic"]
        try:
            self.loop = EstimatorLoop(estimator_params(v), v["marker_on_lower_arm"])
        except ValueError as exc:
            raise ParameterError(self.get_name(), "stale_s/predict_s", None, str(exc)) from None
        watchdog_hz = v["watchdog_rate_hz"]

        self.pub = publisher(self, Odometry, "/morpho/odometry")
        self.tf_pub = None
        if v["publish_tf"] and TFMessage is not None:
            self.tf_pub = self.create_publisher(TFMessage, "/tf", TF)
        self.status_pub = StatusPublisher(self, "/morpho/estimator/status")
        self.rigid_body = v["mocap_rigid_body"]
        if v["mocap_message"] == "mocap4r2_rigid_bodies":
            try:
                from mocap4r2_msgs.msg import RigidBodies
            except ImportError:
                raise ParameterError(self.get_name(), "mocap_message", v["mocap_message"],
                                     "mocap4r2_msgs is not installed (apt install "
                                     "ros-jazzy-mocap4r2-msgs)") from None
            self.mocap_sub = self.create_subscription(RigidBodies, mocap_topic, self.on_rigid_bodies, MOCAP_SUBSCRIPTION,
                                     qos_overriding_options=overridable())
        else:
            self.mocap_sub = self.create_subscription(PoseStamped, mocap_topic, self.on_pose, MOCAP_SUBSCRIPTION,
                                     qos_overriding_options=overridable())
        subscription(self, JointState, "/morpho/fold/state", self.on_fold)
        upper_topic = v["mocap_upper_arm_topic"]
        if upper_topic:
            self._start_fold_meter(v, upper_topic, mocap_topic)
        self.create_timer(1.0 / watchdog_hz, self.on_watchdog)
        self.create_timer(0.5, self.on_status)
        self.get_logger().info(f"mocap {mocap_topic} ({v['mocap_message']}, {self.convention}, QoS "
                               f"{self.mocap_sub.qos_profile.reliability.name.lower()}) -> /morpho/odometry")

    def _start_fold_meter(self, v: dict, upper_topic: str, mocap_topic: str) -> None:
        if not self.loop.marker_on_lower_arm:
            raise ParameterError(self.get_name(), "mocap_upper_arm_topic", upper_topic,
                                 "needs the main rigid body on the lower arm (marker_on_lower_arm: true): alpha "
                                 "is the relative yaw of the two arm bodies")
        rigid_bodies = v["mocap_message"] == "mocap4r2_rigid_bodies"
        self.upper_rigid_body = v["mocap_upper_arm_rigid_body"]
        if upper_topic == mocap_topic and not (rigid_bodies and self.upper_rigid_body != self.rigid_body):
            raise ParameterError(self.get_name(), "mocap_upper_arm_topic", upper_topic,
                                 "is mocap_topic: the upper arm needs its own body (its own topic, or with "
                                 "mocap4r2_rigid_bodies its own mocap_upper_arm_rigid_body)")
        from morpho_model.vehicle import load_vehicle

        fold = load_vehicle().fold       # the shipped vehicle's range: only a plausibility gate
        self.loop.fold_meter = ArmFoldMeter((fold.alpha_min_rad, fold.alpha_max_rad), stale_s=self.loop.stale_s)
        self.fold_pub = publisher(self, JointState, "/morpho/fold/measured")
        if rigid_bodies:
            from mocap4r2_msgs.msg import RigidBodies
            self.upper_sub = self.create_subscription(RigidBodies, upper_topic, self.on_upper_rigid_bodies,
                                                      MOCAP_SUBSCRIPTION)
        else:
            self.upper_sub = self.create_subscription(PoseStamped, upper_topic, self.on_upper_pose,
                                                      MOCAP_SUBSCRIPTION)
        self.get_logger().info(f"upper-arm body {upper_topic} -> /morpho/fold/measured")

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def on_fold(self, msg: JointState) -> None:
        try:
            self.loop.on_fold_state(*adapters.fold_args(msg))
        except convert.NonFiniteMessage as exc:
            self.loop.on_unusable_message("fold_state", str(exc))

    def on_rigid_bodies(self, msg) -> None:
        try:
            sample = convert.rigid_body_pose_from_msg(msg, self.rigid_body)
        except convert.NonFiniteMessage as exc:
            self.loop.on_non_finite()
            self.get_logger().warn(f"mocap pose rejected: {exc}", throttle_duration_sec=1.0)
            return
        if sample is None:      # not tracked in this frame: the watchdog bridges or goes stale
            self.get_logger().warn(f"mocap frame without rigid body {self.rigid_body!r} (mocap_rigid_body); "
                                   f"it has {[rb.rigid_body_name for rb in msg.rigidbodies]}",
                                   throttle_duration_sec=2.0)
            return
        self.on_sample(*sample)

    def on_pose(self, msg: PoseStamped) -> None:
        try:
            t, pos, q = convert.pose_from_msg(msg)
        except convert.NonFiniteMessage as exc:
            self.loop.on_non_finite()
            self.get_logger().warn(f"mocap pose rejected: {exc}", throttle_duration_sec=1.0)
            return
        self.on_sample(t, pos, q)

    def on_sample(self, t: float, pos, q) -> None:
        # before the first /clock a use_sim_time node's time is 0: every stamp would look
        # "ahead of the clock", so no clock is given (the filter's own rules still apply)
        now = self.now_s() if clock_ready(self) else None
        e, why = self.loop.on_pose(now, *adapters.mocap_pose_ned(t, pos, q, self.convention))
        if self.loop.events:            # the first rejection of a burst and its end, with field and value
            for event in self.loop.events:
                self.get_logger().warn(event)
            self.loop.events.clear()
        if e is None:
            self.get_logger().warn(why, throttle_duration_sec=1.0)
            return
        self.publish(e)

    # --- the upper arm: the fold measured ------------------------------------------------------
    def on_upper_pose(self, msg: PoseStamped) -> None:
        try:
            t, _, q = convert.pose_from_msg(msg)
        except convert.NonFiniteMessage as exc:
            self.loop.on_upper_non_finite()
            self.get_logger().warn(f"upper-arm pose rejected: {exc}", throttle_duration_sec=1.0)
            return
        self.on_upper_sample(t, q)

    def on_upper_rigid_bodies(self, msg) -> None:
        try:
            sample = convert.rigid_body_pose_from_msg(msg, self.upper_rigid_body)
        except convert.NonFiniteMessage as exc:
            self.loop.on_upper_non_finite()
            self.get_logger().warn(f"upper-arm pose rejected: {exc}", throttle_duration_sec=1.0)
            return
        if sample is not None:          # not tracked in this frame: the status goes stale
            self.on_upper_sample(sample[0], sample[2])

    def on_upper_sample(self, t: float, q) -> None:
        m, why = self.loop.on_upper_pose(self.now_s(), t, frames.quat_to_ned_frd(q, self.convention))
        if m is None:
            self.get_logger().warn(why, throttle_duration_sec=1.0)
            return
        self.fold_pub.publish(convert.fold_to_msg(m.t, m.alpha_rad, m.alpha_rate_rad_s, source="mocap"))

    def publish(self, e) -> None:
        self.pub.publish(adapters.odometry_msg(e))
        if self.tf_pub is not None:
            self.tf_pub.publish(TFMessage(transforms=[
                viz.transform_stamped(e.t, viz.body_transform(e.pos_ned, e.quat_xyzw))]))

    def on_watchdog(self) -> None:
        if not clock_ready(self):   # use_sim_time before the first /clock
            return
        e, line = self.loop.on_watchdog(self.now_s())
        if line is not None:
            level, text = line
            # two call sites: rclpy refuses one call site logging at two severities
            if level == "info":
                self.get_logger().info(text)
            else:
                self.get_logger().warn(text)
        if e is not None:
            self.publish(e)

    def on_status(self) -> None:
        if clock_ready(self):   # use_sim_time before the first /clock
            now = self.now_s()
            self.status_pub.publish(now, *self.loop.status(now))


def main(args=None) -> int:
    return run_node(StateEstimatorNode, args)


if __name__ == "__main__":
    sys.exit(main())
