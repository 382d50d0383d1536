"""px4_bridge flies the `sim` node's simulated PX4 in each setpoint mode, from ROS topics.

Processes: ``sim`` (PX4 stand-in + mocap) and ``px4_bridge`` over loopback UDP. This test
process is the rest of the stack: it reads /mocap/pose and /morpho/imu, runs the stack's
position (and, for ``actuator_control``, attitude) controller, publishes the setpoints,
asks for OFFBOARD and arming through the bridge's services, hovers, and lands.
"""
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from morpho_sim.mavlink_link import free_udp_port

pytestmark = [pytest.mark.ros, pytest.mark.slow]
BIN = Path(sys.executable).parent
START_NED = np.array([0.5, -0.3, 0.0])
HOVER_NED = START_NED + np.array([0.0, 0.0, -1.0])


class Flyer:
    def __init__(self, mode, sim_time=False):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped, WrenchStamped
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import Imu, JointState
        from trajectory_msgs.msg import MultiDOFJointTrajectory

        from morpho_control.attitude import AttitudeController
        from morpho_control.estimator import MocapEstimator
        from morpho_control.position import PositionController
        from morpho_model.vehicle import load_vehicle
        from morpho_msgs_py.diagnostics import status_values
        from morpho_msgs_py.qos import qos_for

        self.rclpy, self.mode = rclpy, mode
        self.ctx = Context()
        rclpy.init(context=self.ctx)
        from rclpy.parameter import Parameter
        self.node = rclpy.create_node("test_flyer", context=self.ctx, parameter_overrides=[
            Parameter("use_sim_time", Parameter.Type.BOOL, sim_time)])
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.vehicle = load_vehicle()
        self.est = MocapEstimator()
        self.pos_ctrl = PositionController(self.vehicle)
        self.att_ctrl = AttitudeController(self.vehicle)
        self.alpha = 0.0
        self.imu = None
        self.out = None
        self.flying = False
        self.poses, self.status = [], []
        self.target = HOVER_NED.copy()
        n = self.node
        n.create_subscription(PoseStamped, "/mocap/pose", self.on_pose, qos_for("/mocap/pose"))
        n.create_subscription(Imu, "/morpho/imu", self.on_imu, qos_for("/morpho/imu"))
        n.create_subscription(JointState, "/morpho/fold/state", self.on_fold, qos_for("/morpho/fold/state"))
        n.create_subscription(DiagnosticArray, "/morpho/px4/status",
                              lambda m: self.status.append(status_values(m)), qos_for("/morpho/px4/status"))
        if mode == "actuator_control":
            self.pub = n.create_publisher(WrenchStamped, "/morpho/wrench/setpoint", qos_for("/morpho/wrench/setpoint"))
        else:
            self.pub = n.create_publisher(MultiDOFJointTrajectory, "/morpho/attitude/setpoint",
                                          qos_for("/morpho/attitude/setpoint"))
        from nav_msgs.msg import Odometry
        self.odom_pub = n.create_publisher(Odometry, "/morpho/odometry", qos_for("/morpho/odometry"))
        n.create_timer(0.01, self.on_position_step)

    def now(self):
        return self.node.get_clock().now().nanoseconds * 1e-9

    def on_pose(self, msg):
        from morpho_msgs_py import convert, frames
        _, pos, q = convert.pose_from_msg(msg)
        t = self.now()                                         # receipt time: one clock for all
        pos_ned = frames.position_to_ned(pos, "enu")
        self.est.set_alpha(self.alpha)
        self.est.on_pose(t, pos_ned, frames.quat_to_ned_frd(q, "enu"))
        self.poses.append((t, pos_ned))

    def on_fold(self, msg):
        from morpho_msgs_py import convert
        self.alpha = convert.fold_from_msg(msg)[1]

    def on_imu(self, msg):
        from morpho_model.frames import quat_xyzw_to_R
        from morpho_msgs_py import convert
        t, q, w, _ = convert.imu_from_msg(msg)
        self.imu = (self.now(), quat_xyzw_to_R(q), w)
        if self.mode == "actuator_control" and self.out is not None and self.flying:
            a = self.att_ctrl.update(1.0 / 250.0, self.imu[1], w, self.alpha, self.out.R_des, self.out.f_des_ned)
            # stamped with the IMU sample it answers, as the attitude controller node does
            # (with sim time the bridge passes it on and the simulator's lockstep waits for it)
            self.pub.publish(convert.wrench_to_msg(t, a.thrust_n, a.torque_frd))

    def on_position_step(self):
        from morpho_msgs_py import convert
        if not self.flying or self.imu is None:
            return
        t = self.now()
        e = self.est.estimate(t)
        if not np.isfinite(e.age_s) or e.age_s > 0.1:
            return
        self.odom_pub.publish(convert.odometry_to_msg(convert.OdometryData(
            t, e.pos_ned, e.quat_xyzw, e.vel_ned, e.omega_frd, e.pos_var_m2, e.vel_var)))
        self.out = self.pos_ctrl.update(0.01, e.pos_ned, e.vel_ned, self.target, np.zeros(3), np.zeros(3), 0.0)
        if self.mode != "actuator_control":
            self.pub.publish(convert.attitude_setpoint_to_msg(
                convert.AttitudeSetpoint(t, self.out.R_des, self.out.f_des_ned / self.vehicle.mass_kg)))

    def spin(self, seconds, until=None):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.ex.spin_once(timeout_sec=0.002)
            if until is not None and until():
                return True
        return until() if until is not None else True

    def call(self, name, timeout=20.0):
        from std_srvs.srv import Trigger
        cli = self.node.create_client(Trigger, name)
        assert self.spin(timeout, until=cli.service_is_ready), f"{name} not available"
        fut = cli.call_async(Trigger.Request())
        assert self.spin(timeout, until=fut.done), f"{name}: no answer"
        return fut.result()

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.ctx)


@pytest.mark.parametrize("mode,sim_time", [("actuator_control", True), ("attitude", False),
                                           ("attitude_rates", False)])
def test_bridge_flies_the_simulated_px4(processes, mode, sim_time):
    p_px4, p_bridge = free_udp_port(), free_udp_port()
    sim = processes.start([str(BIN / "sim"), "--ros-args", "-p", f"listen_port:={p_px4}",
                           "-p", f"remote_port:={p_bridge}", "-p", "initial_pos_ned:="
                           f"[{START_NED[0]}, {START_NED[1]}, 0.0]", "-p", "seed:=3"], "sim")
    bridge = processes.start([str(BIN / "px4_bridge"), "--ros-args", "-p",
                              f"fcu_url:=udpin:127.0.0.1:{p_bridge}", "-p", f"setpoint_mode:={mode}",
                              "-p", f"use_sim_time:={str(sim_time).lower()}"], "bridge")
    f = Flyer(mode, sim_time)
    logs = lambda: processes.log_text(sim) + "\n--- bridge ---\n" + processes.log_text(bridge)  # noqa: E731
    try:
        # an operator asks for OFFBOARD once the bridge reports the link up (a HEARTBEAT seen:
        # 1 Hz, while IMU data can arrive up to a second earlier; asking before is refused)
        assert f.spin(40.0, until=lambda: f.imu is not None and len(f.poses) > 10 and bool(f.status)
                      and f.status[-1].get("link") == "up"), logs()
        f.flying = True
        off = f.call("/morpho/px4/offboard")
        assert off.success, off.message + logs()
        arm = f.call("/morpho/px4/arm")
        assert arm.success, arm.message + logs()
        # take off and settle for 4 s, then hover for 300 mocap samples (~2.5 s at 120 Hz),
        # counted in samples, not wall time: the simulator slows down on a busy machine
        n0 = len(f.poses)
        assert f.spin(120.0, until=lambda: len(f.poses) >= n0 + 480), logs()
        t0 = f.poses[-1][0]
        assert f.spin(120.0, until=lambda: len(f.poses) >= n0 + 780), logs()
        hover = np.array([p for t, p in f.poses if t >= t0])
        err = np.linalg.norm(hover - HOVER_NED, axis=1)
        assert err.max() < 0.15, f"{mode}: hover error up to {err.max():.3f} m\n" + logs()
        st = f.status[-1]
        assert st["mode"] == "OFFBOARD" and st["armed"] == "true" and st["streaming"] == "true"
        assert int(st["sent_odometry"]) > 100                  # /morpho/odometry -> ODOMETRY to EKF2
        # this test's stack runs on timers in the test process, outside the simulator's
        # lockstep: on a busy machine a setpoint can come late and is dropped, never forwarded
        assert int(st["stale_setpoints"]) <= 0.02 * int(st["sent_setpoints"])
        land = f.call("/morpho/px4/land")
        assert land.success, land.message
        assert f.spin(120.0, until=lambda: f.status and f.status[-1]["armed"] == "false"), logs()
        assert f.poses[-1][1][2] == pytest.approx(0.0, abs=0.02)       # on the ground
        assert sim.poll() is None and bridge.poll() is None
    finally:
        f.close()
