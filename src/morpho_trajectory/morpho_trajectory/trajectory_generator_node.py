"""ROS 2 node `trajectory_generator`: mission (or planned world) -> setpoints at a fixed rate.

Thin shell over :mod:`morpho_trajectory.generator` (parameters, plan and state machine:
messages in, setpoints out). On start-up it loads ``mission_file`` or plans
one from ``world_file`` (a bad file stops the node with exit code 2, naming the field).
Before the start it streams only the fold setpoint of the mission's first waypoint (fold
on the ground). It starts on the ``/morpho/trajectory/start`` service (std_srvs/Trigger)
or, with ``auto_start``, once the PX4 status reports armed and OFFBOARD; either way only once
``setpoint_consumer`` (the position controller) subscribes to the setpoints. At the start it
prepends a take-off segment from the current odometry position to the first waypoint,
streams ``/morpho/trajectory/setpoint`` and ``/morpho/fold/setpoint`` at ``rate_hz``,
holds the final point at the end and reports ``complete`` on ``/morpho/trajectory/status``.

In flight the mission logic is :class:`morpho_trajectory.supervisor.MissionSupervisor`:
odometry stale freezes the trajectory, odometry back returns to the frozen point and resumes
(or lands after ``max_outage_s``), and an observed fold (``/morpho/fold/measured`` from a
second mocap body, ``/morpho/fold/state`` when it comes from PX4's servo output) that
disagrees with the command holds and lands. A mission beyond the vehicle's thrust, tilt,
speed or fold-rate limits is refused at start-up (exit 2), naming the segment and the limit.

The trajectory is sampled once at the start (:class:`morpho_trajectory.table.SetpointTable`,
vectorised) and read back per tick. ``rate_hz`` only has to be what the position loop
needs: it takes each setpoint to its odometry's time along the setpoint's velocity and
acceleration.
"""
from __future__ import annotations

import sys

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from morpho_model.config import ConfigError
from morpho_model.vehicle import load_vehicle
from morpho_msgs_py import convert
from morpho_msgs_py.diagnostics import status_values
from morpho_msgs_py.node_params import clock_ready, ParameterError, declare_specs, run_node
from morpho_msgs_py.qos import publisher, subscription
from morpho_msgs_py.status_pub import StatusPublisher

from .generator import NODE, GeneratorParams, TrajectoryGenerator, generator_specs, load_plan


class TrajectoryGeneratorNode(Node):
    def __init__(self, **node_options):
        super().__init__(NODE, **node_options)
        values = declare_specs(self, generator_specs())
        params = GeneratorParams.from_values(values)
        try:
            vehicle = load_vehicle(values["vehicle_file"] or None)
        except ConfigError as exc:
            raise ParameterError(self.get_name(), "vehicle_file", values["vehicle_file"], str(exc)) from None
        plan = load_plan(values, vehicle)
        self.gen = TrajectoryGenerator(vehicle, plan, params, values)
        self.sp_pub = publisher(self, MultiDOFJointTrajectory, "/morpho/trajectory/setpoint")
        self.fold_pub = publisher(self, JointState, "/morpho/fold/setpoint")
        self.status_pub = StatusPublisher(self, "/morpho/trajectory/status")
        subscription(self, Odometry, "/morpho/odometry", self.on_odom)
        subscription(self, DiagnosticArray, "/morpho/px4/status", self.on_px4)
        subscription(self, JointState, "/morpho/fold/state", self.on_fold_state)
        subscription(self, JointState, "/morpho/fold/measured", self.on_fold_measured)
        self.create_service(Trigger, "/morpho/trajectory/start", self.on_start_srv)
        self.create_timer(params.period_s, self.on_timer)
        self.create_timer(0.5, self.publish_status)
        self.get_logger().info(f"{plan.source}: {len(plan.mission.waypoints)} waypoints, "
                               f"{plan.duration_s:.1f} s; waiting for start")

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def on_odom(self, msg) -> None:
        try:
            odom = convert.odometry_from_msg(msg)
        except convert.NonFiniteMessage as exc:
            self.get_logger().warn(f"odometry rejected: {exc}", throttle_duration_sec=1.0)
            return
        self.gen.on_odometry(odom.t, odom.pos_ned)

    def _fold_of(self, msg, what: str):
        try:
            return convert.fold_from_msg(msg)[1]
        except convert.NonFiniteMessage as exc:
            self.get_logger().warn(f"{what} rejected: {exc}", throttle_duration_sec=1.0)
            return None

    def on_fold_state(self, msg) -> None:
        alpha = self._fold_of(msg, "fold state")
        if alpha is not None:
            self.gen.on_fold_state(self.now_s(), alpha, convert.fold_source_from_msg(msg))

    def on_fold_measured(self, msg) -> None:
        alpha = self._fold_of(msg, "measured fold")
        if alpha is not None:
            self.gen.on_fold_measured(self.now_s(), alpha)

    def on_px4(self, msg) -> None:
        if self.gen.wants_auto_start(status_values(msg)):
            ok, why = self.start()
            if not ok:
                self.get_logger().warn(f"auto start failed: {why}", throttle_duration_sec=2.0)

    def on_start_srv(self, request, response):
        response.success, response.message = self.start()
        return response

    def start(self) -> tuple[bool, str]:
        if self.gen.sup is None and not clock_ready(self):
            return False, "no /clock yet"
        r = self.gen.start(self.now_s(), self.consumer_listening())
        if r.refused:
            self.get_logger().error(r.message)
        elif r.ok:
            self.get_logger().info(r.message)
            self.publish_status()        # the start at once: its stamp is the mission's time 0
        return r.ok, r.message

    def consumer_listening(self) -> bool:
        """``setpoint_consumer`` is in this process's graph as a subscriber of the setpoints
        (discovered, so matched to this publisher), and the publisher has a match."""
        name = self.gen.params.setpoint_consumer
        if not name:
            return True
        infos = self.get_subscriptions_info_by_topic("/morpho/trajectory/setpoint")
        return self.sp_pub.get_subscription_count() > 0 and any(i.node_name == name for i in infos)

    def on_timer(self) -> None:
        if not clock_ready(self):   # use_sim_time before the first /clock
            return
        now = self.now_s()
        tick = self.gen.tick(now)
        if tick.clock_jump_s is not None:
            self.get_logger().warn(f"clock advanced {tick.clock_jump_s:.3f} s between two ticks (node stalled "
                                   f"or catching up): trajectory paused, not skipped; {tick.paused_s:.3f} s "
                                   f"late in all", throttle_duration_sec=1.0)
        for level, event in tick.events:       # one call site per severity (rclpy requires it)
            if level == "error":
                self.get_logger().error(event)
            elif level == "warn":
                self.get_logger().warn(event)
            else:
                self.get_logger().info(event)
        if tick.events:
            self.publish_status()
        c = tick.setpoint
        if c is not None:
            self.sp_pub.publish(convert.trajectory_setpoint_to_msg(convert.TrajectorySetpoint(
                now, c.pos_ned, c.vel_ned, c.acc_ned, c.yaw_rad, c.yaw_rate_rad_s)))
        self.fold_pub.publish(convert.fold_to_msg(now, tick.alpha_rad, tick.alpha_rate_rad_s))

    def publish_status(self) -> None:
        if clock_ready(self):
            self.status_pub.publish(self.now_s(), *self.gen.status())


def main(args=None) -> int:
    return run_node(TrajectoryGeneratorNode, args)


if __name__ == "__main__":
    sys.exit(main())
