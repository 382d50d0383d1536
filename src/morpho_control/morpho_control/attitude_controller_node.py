"""ROS 2 node `attitude_controller`: attitude setpoint + IMU + fold -> wrench setpoint, 250 Hz.

Thin shell over :class:`morpho_control.attitude.AttitudeController` (paper eq. 17-25).
``controller``: adaptive (the paper's eq. 25 gain scaling, default) | fixed (no scaling)
| allocation (true inertia and B(alpha)). PX4 mixes every wrench with its fixed alpha = 0
X geometry, so in ``allocation`` mode the node publishes the wrench *PX4 must be asked
for* to produce the allocated rotor thrusts, B(0) T_alloc, and says so in the log.

Safety: a non-finite input is rejected and logged. When the attitude setpoint is older
than ``setpoint_timeout_s`` the node outputs the defined safe wrench: level attitude at
the current yaw with ``failsafe_thrust_fraction`` of hover thrust (a slow descent); when
the IMU is stale it publishes nothing (the bridge then stops forwarding and lands).
"""
from __future__ import annotations

import math
import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import Imu, JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from morpho_model.config import ConfigError
from morpho_model.geometry import effectiveness_matrix
from morpho_model.vehicle import load_vehicle
from morpho_msgs_py import convert
from morpho_msgs_py.diagnostics import status_values
from morpho_msgs_py.node_params import ParameterError, declare, on_set, run_node
from morpho_msgs_py.qos import qos_for

from .attitude import CONTROLLERS, AttitudeController, AttitudeGains
from .frames import R_body_from_imu


class AttitudeControllerNode(Node):
    def __init__(self):
        super().__init__("attitude_controller")
        vehicle_file = declare(self, "vehicle_file", "", "vehicle YAML ('' = the shipped MorphoCopter 4-2)")
        try:
            self.vehicle = load_vehicle(vehicle_file or None)
        except ConfigError as exc:
            raise ParameterError(self.get_name(), "vehicle_file", vehicle_file, str(exc)) from None
        self.mode = declare(self, "controller", "adaptive", "attitude law: adaptive | fixed | allocation", choices=CONTROLLERS)
        rate = declare(self, "rate_hz", 250.0, "control rate [Hz]", lo=50.0, hi=2000.0)
        self.sp_timeout = declare(self, "setpoint_timeout_s", 0.1, "attitude setpoint older than this: safe output [s]", lo=0.005, hi=5.0)
        self.imu_timeout = declare(self, "imu_timeout_s", 0.05, "IMU older than this: no output [s]", lo=0.002, hi=5.0)
        self.failsafe_thrust = declare(self, "failsafe_thrust_fraction", 0.9, "safe output thrust as a fraction of hover thrust", lo=0.0, hi=1.0)
        g = self.vehicle.gains
        self.gain_specs, self.gains = {}, {}
        for axis, pid in (("roll_pitch", g.attitude_roll_pitch), ("yaw", g.attitude_yaw)):
            for name, default in (("kp", pid.kp), ("ki", pid.ki), ("kd", pid.kd)):
                pname = f"gains.{axis}.{name}"
                self.gains[pname] = declare(self, pname, float(default), f"attitude gain {name} for {axis} at alpha = 0 (eq. 23) [N m ...]", lo=0.0, hi=100.0)
                self.gain_specs[pname] = {"default": float(default), "lo": 0.0, "hi": 100.0}
        self.ctrl = AttitudeController(self.vehicle, self.mode, self._gains())
        on_set(self, {k: (lambda v, k=k: self._set_gain(k, v)) for k in self.gain_specs}, self.gain_specs)
        self.B0 = effectiveness_matrix(0.0, self.vehicle)
        self.dt = 1.0 / rate
        self.imu = None
        self.imu_rx = None
        self.sp = None
        self.sp_rx = None
        self.alpha = 0.0
        self.armed = None
        self.in_failsafe = False
        self.pub = self.create_publisher(WrenchStamped, "/morpho/wrench/setpoint", qos_for("/morpho/wrench/setpoint"))
        self.create_subscription(MultiDOFJointTrajectory, "/morpho/attitude/setpoint", self.on_sp, qos_for("/morpho/attitude/setpoint"))
        self.create_subscription(Imu, "/morpho/imu", self.on_imu, qos_for("/morpho/imu"))
        self.create_subscription(JointState, "/morpho/fold/state", self.on_fold, qos_for("/morpho/fold/state"))
        self.create_subscription(DiagnosticArray, "/morpho/px4/status", self.on_status, qos_for("/morpho/px4/status"))
        self.create_timer(self.dt, self.on_timer)
        if self.mode == "allocation":
            self.get_logger().info("allocation: publishing B(0) T_alloc, the wrench PX4's fixed mixer turns into T_alloc")

    def _gains(self) -> AttitudeGains:
        G = self.gains
        rp, y = "gains.roll_pitch.", "gains.yaw."
        return AttitudeGains(kp=np.array([G[rp + "kp"]] * 2 + [G[y + "kp"]]),
                             ki=np.array([G[rp + "ki"]] * 2 + [G[y + "ki"]]),
                             kd=np.array([G[rp + "kd"]] * 2 + [G[y + "kd"]]),
                             integral_limit_rad_s=self.vehicle.gains.integral_limit_attitude_rad_s)

    def _set_gain(self, name: str, value: float) -> None:
        self.gains[name] = float(value)
        self.ctrl.gains = self._gains()
        self.get_logger().info(f"gain {name} = {value}")

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def on_sp(self, msg) -> None:
        try:
            self.sp = convert.attitude_setpoint_from_msg(msg)
            self.sp_rx = self.now_s()
        except convert.NonFiniteMessage as exc:
            self.get_logger().warn(f"attitude setpoint rejected: {exc}", throttle_duration_sec=1.0)

    def on_imu(self, msg) -> None:
        try:
            self.imu = convert.imu_from_msg(msg)
            self.imu_rx = self.now_s()
        except convert.NonFiniteMessage as exc:
            self.get_logger().warn(f"IMU rejected: {exc}", throttle_duration_sec=1.0)

    def on_fold(self, msg) -> None:
        try:
            _, self.alpha, _ = convert.fold_from_msg(msg)
        except convert.NonFiniteMessage as exc:
            self.get_logger().warn(f"fold state rejected: {exc}", throttle_duration_sec=1.0)

    def on_status(self, msg) -> None:
        armed = status_values(msg).get("armed")
        if armed is not None:
            self.armed = armed == "True"

    def _safe_setpoint(self, R_fc: np.ndarray):
        """Level attitude at the current body yaw, failsafe_thrust_fraction of hover."""
        R_body = R_body_from_imu(R_fc, self.alpha)
        yaw = math.atan2(R_body[1, 0], R_body[0, 0])
        R_des = Rotation.from_euler("z", yaw).as_matrix()
        f = np.array([0.0, 0.0, -self.failsafe_thrust * self.vehicle.weight_n])
        return R_des, f

    def on_timer(self) -> None:
        now = self.now_s()
        if self.imu is None or now - self.imu_rx > self.imu_timeout:
            return
        _, q_fc, w_fc, _ = self.imu
        R_fc = Rotation.from_quat(q_fc).as_matrix()
        if self.sp is not None and now - self.sp_rx <= self.sp_timeout:
            R_des, f_des = self.sp.R_des, self.sp.f_des_over_m_ned * self.vehicle.mass_kg
            if self.in_failsafe:
                self.get_logger().info("attitude setpoints back: leaving the safe output")
                self.in_failsafe = False
        else:
            if self.sp is None:
                return          # nothing commanded yet: no output before the first setpoint
            if not self.in_failsafe:
                self.get_logger().error(f"attitude setpoint stale (> {self.sp_timeout} s): level, "
                                        f"{self.failsafe_thrust:.2f} x hover thrust")
                self.in_failsafe = True
            R_des, f_des = self._safe_setpoint(R_fc)
        if self.armed is False:
            self.ctrl.reset()
        try:
            out = self.ctrl.update(self.dt, R_fc, w_fc, self.alpha, R_des, f_des)
        except ValueError as exc:
            self.get_logger().error(f"attitude controller rejected its input: {exc}", throttle_duration_sec=1.0)
            return
        if out.rotor_thrusts_n is not None:
            w = self.B0 @ out.rotor_thrusts_n
            thrust, torque = float(w[0]), w[1:]
        else:
            thrust, torque = out.thrust_n, out.torque_frd
        self.pub.publish(convert.wrench_to_msg(now, thrust, torque))


def main(args=None) -> int:
    return run_node(AttitudeControllerNode, args)


if __name__ == "__main__":
    sys.exit(main())
