"""ROS 2 node `attitude_controller`: attitude setpoint + IMU + fold -> wrench setpoint, one per IMU sample.

Thin shell over :class:`morpho_control.attitude.AttitudeController` (paper eq. 17-25).
``controller``: adaptive (the paper's eq. 25 gain scaling, default) | fixed (no scaling)
| allocation (true inertia and B(alpha)). PX4 mixes every wrench with its fixed alpha = 0
X geometry, so in ``allocation`` mode the node publishes the wrench *PX4 must be asked
for* to produce the allocated rotor thrusts, B(0) T_alloc, and says so in the log.

Safety: a non-finite input is rejected and logged. When the attitude setpoint is older
than ``setpoint_timeout_s`` the node outputs the defined safe wrench (:class:`morpho_control.loops.AttitudeLoop`):
level attitude at the current yaw, with the thrust that holds a ``failsafe_descent_mps``
descent estimated from the integrated accelerometer (``failsafe_thrust_fraction`` of hover
thrust only when the IMU carries no acceleration), idle after ``failsafe_idle_after_s``;
when the IMU is stale it publishes nothing (the bridge then stops forwarding and lands).

Compute on arrival: each IMU sample is answered at once with a wrench stamped with the
sample's stamp; setpoint freshness compares stamps. The only timer is a 10 Hz watchdog that
reports a stale IMU (no output then); the status goes to ``/diagnostics`` at 2 Hz.
"""
from __future__ import annotations

import sys

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from morpho_model.config import ConfigError
from morpho_model.vehicle import load_vehicle
from morpho_msgs_py.node_params import clock_ready, ParameterError, declare, declare_specs, run_node
from morpho_msgs_py.qos import publisher, subscription
from morpho_msgs_py.status_pub import StatusPublisher

from . import adapters
from .params import VEHICLE_FILE, attitude_gains, attitude_specs, build_attitude_loop


class AttitudeControllerNode(Node):
    def __init__(self, **node_options):
        super().__init__("attitude_controller", **node_options)
        vehicle_file = declare(self, VEHICLE_FILE.name, VEHICLE_FILE.default, VEHICLE_FILE.description)
        try:
            self.vehicle = load_vehicle(vehicle_file or None)
        except ConfigError as exc:
            raise ParameterError(self.get_name(), "vehicle_file", vehicle_file, str(exc)) from None
        specs = attitude_specs(self.vehicle)
        self.values = declare_specs(self, specs, on_tune=self._set_gain)
        self.mode = self.values["controller"]
        self.imu_timeout = self.values["imu_timeout_s"]
        self.loop = build_attitude_loop(self.vehicle, self.values)
        self.ctrl = self.loop.ctrl
        self.pub = publisher(self, WrenchStamped, "/morpho/wrench/setpoint")
        subscription(self, MultiDOFJointTrajectory, "/morpho/attitude/setpoint", self.on_sp)
        subscription(self, Imu, "/morpho/imu", self.on_imu)
        subscription(self, JointState, "/morpho/fold/state", self.on_fold)
        subscription(self, DiagnosticArray, "/morpho/px4/status", self.on_status)
        self.imu_stale_reported = False
        self.create_timer(0.1, self.on_watchdog)
        self.status_pub = StatusPublisher(self)
        self.create_timer(0.5, self.on_diagnostics)
        if self.mode == "allocation":
            self.get_logger().info("allocation: publishing B(0) T_alloc, the wrench PX4's fixed mixer turns into T_alloc")

    def _set_gain(self, name: str, value: float) -> None:
        self.values[name] = float(value)
        self.ctrl.gains = attitude_gains(self.vehicle, self.values)
        self.get_logger().info(f"gain {name} = {value}")

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _log_events(self) -> None:
        if self.loop.events:
            for event in self.loop.events:
                self.get_logger().warn(event)
            self.loop.events.clear()

    def on_sp(self, msg) -> None:
        try:
            self.loop.on_setpoint(*adapters.attitude_setpoint_args(msg))
        except adapters.NonFiniteMessage as exc:
            self.loop.on_unusable_message("attitude_setpoint", str(exc))
        self._log_events()

    def on_imu(self, msg) -> None:
        try:
            args = adapters.imu_args(msg)
        except adapters.NonFiniteMessage as exc:
            self.loop.on_unusable_message("imu", str(exc))
            self._log_events()
            return
        try:
            cmd = self.loop.on_imu(*args)
        except ValueError as exc:
            self.get_logger().error(f"attitude controller rejected its input: {exc}", throttle_duration_sec=1.0)
            self.loop.on_unusable_message("imu", str(exc))
            return
        self._log_events()
        if cmd is not None:
            self.pub.publish(adapters.wrench_msg(args[0], cmd))
        if self.imu_stale_reported:
            self.imu_stale_reported = False
            self.get_logger().info("IMU back")

    def on_fold(self, msg) -> None:
        try:
            self.loop.on_fold(*adapters.fold_args(msg))
        except adapters.NonFiniteMessage as exc:
            self.loop.on_unusable_message("fold_state", str(exc))
        self._log_events()

    def on_status(self, msg) -> None:
        armed = adapters.armed_args(msg)
        if armed is not None:
            self.loop.on_armed(*armed)

    def on_watchdog(self) -> None:
        """Report an IMU gone stale (there is no output without one)."""
        if not clock_ready(self) or self.loop.imu is None or self.imu_stale_reported:
            return
        age = self.now_s() - self.loop.imu[0]
        if age > self.imu_timeout:
            self.imu_stale_reported = True
            self.get_logger().error(f"IMU stale ({age:.2f} s): no wrench output")

    def on_diagnostics(self) -> None:
        if clock_ready(self):
            t = self.now_s()
            self.status_pub.publish(t, *self.loop.status(t))


def main(args=None) -> int:
    return run_node(AttitudeControllerNode, args)


if __name__ == "__main__":
    sys.exit(main())
