"""ROS 2 node `position_controller`: odometry + trajectory setpoint -> attitude setpoint, one per odometry sample.

Thin shell over :class:`morpho_control.position.PositionController` (paper eq. 11-16).
Without a fresh trajectory setpoint it holds the position where the setpoint stream was
last seen (or the first odometry); without fresh odometry it publishes nothing, so the
attitude controller's timeout takes over. Integrators are reset while the vehicle is not
armed (PX4 status from the bridge), so nothing winds up on the ground.

Compute on arrival: each odometry sample is answered at once with an attitude setpoint
stamped with the sample's stamp (the trajectory setpoint is taken to that time along its
velocity and acceleration, :class:`morpho_control.loops.PositionLoop`). The only timer is a
10 Hz watchdog that reports odometry gone stale; the status goes to ``/diagnostics`` at 2 Hz.
"""
from __future__ import annotations

import sys

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from nav_msgs.msg import Odometry
from rclpy.node import Node
from trajectory_msgs.msg import MultiDOFJointTrajectory

from morpho_model.config import ConfigError
from morpho_model.vehicle import load_vehicle
from morpho_msgs_py.node_params import clock_ready, ParameterError, declare, declare_specs, run_node
from morpho_msgs_py.qos import publisher, subscription
from morpho_msgs_py.status_pub import StatusPublisher

from . import adapters
from .params import VEHICLE_FILE, build_position_loop, check_position_gains, position_gains, position_specs


#: loop events that are warnings (implausible input, a burst of it over)
_WARN_EVENTS = ("input rejected", "inputs accepted again")


class PositionControllerNode(Node):
    def __init__(self, **node_options):
        super().__init__("position_controller", **node_options)
        vehicle_file = declare(self, VEHICLE_FILE.name, VEHICLE_FILE.default, VEHICLE_FILE.description)
        try:
            self.vehicle = load_vehicle(vehicle_file or None)
        except ConfigError as exc:
            raise ParameterError(self.get_name(), "vehicle_file", vehicle_file, str(exc)) from None
        specs = position_specs(self.vehicle)
        self.values = declare_specs(self, specs, on_tune=self._set_gain)
        check_position_gains(self.values, node=self.get_name())   # the start values: ParameterError -> [FATAL], exit 2
        # Added after declare_specs' callback, so rclpy runs it first: an unstable combination
        # is refused before any gain is applied.
        self.add_on_set_parameters_callback(self._check_gains)
        self.loop = build_position_loop(self.vehicle, self.values)
        self.ctrl = self.loop.ctrl
        self.was_publishing = False
        self.pub = publisher(self, MultiDOFJointTrajectory, "/morpho/attitude/setpoint")
        subscription(self, Odometry, "/morpho/odometry", self.on_odom)
        subscription(self, MultiDOFJointTrajectory, "/morpho/trajectory/setpoint", self.on_sp)
        subscription(self, DiagnosticArray, "/morpho/px4/status", self.on_status)
        self.create_timer(0.1, self.on_watchdog)
        self.status_pub = StatusPublisher(self)
        self.create_timer(0.5, self.on_diagnostics)

    def _check_gains(self, params) -> SetParametersResult:
        """Refuse a set_parameters call whose gains together are unstable (with the reason)."""
        changed = {p.name: p.value for p in params if p.name.startswith("gains.")}
        if changed:
            try:
                check_position_gains(self.values, changed, self.get_name())
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            except (TypeError, ValueError):
                pass        # a wrongly typed value: declare_specs' own callback says why
        return SetParametersResult(successful=True)

    def _set_gain(self, name: str, value: float) -> None:
        self.values[name] = float(value)
        self.ctrl.gains = position_gains(self.vehicle, self.values)
        self.get_logger().info(f"gain {name} = {value}")

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def on_odom(self, msg: Odometry) -> None:
        try:
            args = adapters.odometry_args(msg)
        except adapters.NonFiniteMessage as exc:
            self.loop.on_unusable_message("odometry", str(exc))
            self._log_events()
            return
        try:
            cmd = self.loop.on_odometry(*args)
        except ValueError as exc:
            self.get_logger().error(f"position controller rejected its input: {exc}", throttle_duration_sec=1.0)
            self.loop.on_unusable_message("odometry", str(exc))
            return
        self._log_events()
        if cmd is not None:
            self.pub.publish(adapters.attitude_setpoint_msg(args[0], cmd))
            if not self.was_publishing:
                self.was_publishing = True
                self.get_logger().info("attitude setpoints flowing")

    def _log_events(self) -> None:
        if self.loop.events:
            for event in self.loop.events:
                # two call sites: rclpy refuses one call site logging at two severities
                if event.startswith(_WARN_EVENTS) or "unusable" in event or "no attitude setpoint output" in event:
                    self.get_logger().warn(event)
                else:
                    self.get_logger().info(event)
            self.loop.events.clear()

    def on_sp(self, msg: MultiDOFJointTrajectory) -> None:
        try:
            self.loop.on_setpoint(*adapters.trajectory_setpoint_args(msg))
        except adapters.NonFiniteMessage as exc:
            self.loop.on_unusable_message("trajectory_setpoint", str(exc))
        self._log_events()

    def on_status(self, msg: DiagnosticArray) -> None:
        armed = adapters.armed_args(msg)
        if armed is not None:
            self.loop.on_armed(*armed)

    def on_watchdog(self) -> None:
        """Report odometry gone stale (no output then: the attitude controller's safe output)."""
        if not clock_ready(self) or not self.was_publishing:
            return
        if not self.loop.odometry_fresh(self.now_s()):
            self.get_logger().error("odometry stale: attitude setpoints stopped")
            self.was_publishing = False

    def on_diagnostics(self) -> None:
        if clock_ready(self):
            t = self.now_s()
            self.status_pub.publish(t, *self.loop.status(t))


def main(args=None) -> int:
    return run_node(PositionControllerNode, args)


if __name__ == "__main__":
    sys.exit(main())
