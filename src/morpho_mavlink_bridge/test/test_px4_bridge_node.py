"""The px4_bridge node as a process against a scripted MAVLink peer on loopback UDP.

The peer plays PX4 (system 1, component 1): heartbeats, telemetry, scripted COMMAND_ACKs,
and records every byte the bridge sends, decoded by its own parser. The test side of ROS
(publishing setpoints, calling services, reading status) runs in this process.
"""
import math
import os
import random
import socket
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from morpho_model.vehicle import load_vehicle  # noqa: E402
from morpho_mavlink_bridge import protocol as P  # noqa: E402
from morpho_mavlink_bridge.scaling import ActuatorScaling  # noqa: E402

pytestmark = pytest.mark.ros
BIN = Path(sys.executable).parent


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Peer(threading.Thread):
    """A scripted PX4 on UDP: sends to the bridge's port, records what comes back."""

    def __init__(self, bridge_port: int):
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.002)
        self.bridge = ("127.0.0.1", bridge_port)
        self.enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        self.dec = mav.MAVLink(None)
        self.dec.robust_parsing = True
        self.lock = threading.Lock()
        self.rx: list[tuple[float, object]] = []
        self.results: dict[int, int | None] = {}     # command -> MAV_RESULT (None: no answer)
        self.heartbeats = True
        self.telemetry = True
        self.main, self.sub, self.armed = 4, 3, False
        self.running = True
        self.start()

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.enc), self.bridge)
        self.enc.seq = (self.enc.seq + 1) % 256

    def send_bytes(self, data: bytes) -> None:
        self.sock.sendto(data, self.bridge)

    def run(self) -> None:
        next_hb = next_tel = next_bat = 0.0
        while self.running:
            now = time.monotonic()
            if self.heartbeats and now >= next_hb:
                base = 1 | 4 | 8 | 16 | (128 if self.armed else 0)
                self.send(self.enc.heartbeat_encode(2, 12, base, P.encode_custom_mode(self.main, self.sub), 3))
                next_hb = now + 0.25
            if self.telemetry and self.heartbeats and now >= next_tel:
                ms = int(now * 1000) & 0xFFFFFFFF
                self.send(self.enc.attitude_quaternion_encode(ms, 1.0, 0, 0, 0, 0.01, 0.02, 0.03, [0] * 4))
                self.send(self.enc.highres_imu_encode(ms * 1000, 0, 0, -9.81, 0.01, 0.02, 0.03,
                                                      0, 0, 0, 0, 0, 0, 0, 0, 0))
                next_tel = now + 0.02
            if self.telemetry and self.heartbeats and now >= next_bat:
                self.send(self.enc.battery_status_encode(0, 0, 1, 2500, [4000] * 4 + [0xFFFF] * 6, 1200, 100,
                                                         -1, 80, 0, 0, [0] * 4, 0, 0))
                next_bat = now + 0.5
            try:
                data, _ = self.sock.recvfrom(65535)
            except socket.timeout:
                continue
            except OSError:
                break
            for m in self.dec.parse_buffer(data) or []:
                t = time.monotonic()
                with self.lock:
                    self.rx.append((t, m))
                if m.get_type() == "COMMAND_LONG":
                    self._answer(m)

    def _answer(self, m) -> None:
        result = self.results.get(m.command, 0)
        if result is None:
            return
        if result == 0 and m.command == P.MAV_CMD_DO_SET_MODE and m.param1 == 1:
            self.main, self.sub = int(m.param2), int(m.param3)
        if result == 0 and m.command == P.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = m.param1 == 1.0
        if result == 0 and m.command == P.MAV_CMD_NAV_LAND:
            self.main, self.sub = 4, 6
        self.send(self.enc.command_ack_encode(m.command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()))

    def of_type(self, name, since=0.0, command=None):
        with self.lock:
            return [(t, m) for t, m in self.rx if m.get_type() == name and t >= since
                    and (command is None or m.command == command)]

    def wait_for(self, name, timeout=10.0, since=0.0, command=None, n=1):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            got = self.of_type(name, since, command)
            if len(got) >= n:
                return got
            time.sleep(0.01)
        return self.of_type(name, since, command)

    def stop(self) -> None:
        self.running = False
        self.join(timeout=2.0)
        self.sock.close()


class Ros:
    """This test's ROS side: publishers, service calls and subscriptions, spun on demand."""

    def __init__(self):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.ctx = Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("test_px4_bridge_peer", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def spin(self, seconds: float, each=None) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.ex.spin_once(timeout_sec=0.005)
            if each is not None:
                each()

    def call(self, name: str, timeout: float = 20.0):
        from std_srvs.srv import Trigger

        cli = self.node.create_client(Trigger, name)
        assert cli.wait_for_service(timeout_sec=timeout), f"service {name} not available"
        fut = cli.call_async(Trigger.Request())
        deadline = time.monotonic() + timeout
        while not fut.done() and time.monotonic() < deadline:
            self.ex.spin_once(timeout_sec=0.01)
        assert fut.done(), f"{name}: no response"
        return fut.result()

    def close(self) -> None:
        self.ex.shutdown()
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.ctx)


@pytest.fixture
def ros():
    r = Ros()
    yield r
    r.close()


def start_bridge(processes, port, *params):
    # the scripted peer sends no AUTOPILOT_VERSION: an explicit mode (the node's default is auto)
    if not any(p.startswith("setpoint_mode:=") for p in params):
        params = ("setpoint_mode:=actuator_control",) + params
    args = [str(BIN / "px4_bridge"), "--ros-args", "-p", f"fcu_url:=udpin:127.0.0.1:{port}",
            "-p", "link_timeout_s:=1.5", *sum((["-p", p] for p in params), [])]
    return processes.start(args, "px4_bridge")


def link_up(peer, proc, processes, timeout=30.0):
    hb = peer.wait_for("HEARTBEAT", timeout=timeout)
    assert hb, "bridge never answered: " + processes.log_text(proc)
    return hb


def test_bridge_against_scripted_px4(processes, ros):
    from geometry_msgs.msg import WrenchStamped  # noqa: F401
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import BatteryState, Imu, JointState

    from morpho_msgs_py import convert
    from morpho_msgs_py.diagnostics import status_values
    from morpho_msgs_py.qos import qos_for
    from diagnostic_msgs.msg import DiagnosticArray

    vehicle = load_vehicle()
    port = free_port()
    proc = start_bridge(processes, port)
    peer = Peer(port)
    try:
        (_, hb), = link_up(peer, proc, processes)[:1]
        assert (hb.type, hb.autopilot, hb.get_srcSystem(), hb.get_srcComponent()) == (18, 8, 1, 191)
        rates = peer.wait_for("COMMAND_LONG", command=P.MAV_CMD_SET_MESSAGE_INTERVAL, n=3)
        assert sorted((m.param1, m.param2) for _, m in rates[:3]) == [(31.0, 4000.0), (105.0, 4000.0),
                                                                    (147.0, 1e6)]
        node = ros.node
        wrench_pub = node.create_publisher(WrenchStamped, "/morpho/wrench/setpoint", qos_for("/morpho/wrench/setpoint"))
        fold_pub = node.create_publisher(JointState, "/morpho/fold/setpoint", qos_for("/morpho/fold/setpoint"))
        odom_pub = node.create_publisher(Odometry, "/morpho/odometry", qos_for("/morpho/odometry"))
        imu, battery, status, fold_state = [], [], [], []
        node.create_subscription(Imu, "/morpho/imu", imu.append, qos_for("/morpho/imu"))
        node.create_subscription(BatteryState, "/morpho/battery", battery.append, qos_for("/morpho/battery"))
        node.create_subscription(DiagnosticArray, "/morpho/px4/status",
                                 lambda m: status.append(status_values(m)), qos_for("/morpho/px4/status"))
        node.create_subscription(JointState, "/morpho/fold/state", fold_state.append, qos_for("/morpho/fold/state"))
        deadline = time.monotonic() + 20.0
        while wrench_pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            ros.spin(0.05)

        # --- nothing is streamed before a setpoint exists
        assert peer.of_type("SET_ACTUATOR_CONTROL_TARGET") == []
        torque = [0.15, -0.2, 0.05]
        thrust = 0.9 * vehicle.weight_n
        publish = lambda: wrench_pub.publish(convert.wrench_to_msg(ros.now(), thrust, torque))  # noqa: E731
        def stream():
            publish()

        # the publisher sees the bridge's subscription before the bridge sees the publisher
        # (discovery is not symmetric): stream until the first setpoint comes through
        deadline = time.monotonic() + 20.0
        while not peer.of_type("SET_ACTUATOR_CONTROL_TARGET") and time.monotonic() < deadline:
            ros.spin(0.05, each=stream)
        ros.spin(0.3, each=stream)
        sp = peer.wait_for("SET_ACTUATOR_CONTROL_TARGET")
        assert sp, processes.log_text(proc)
        expected, _ = ActuatorScaling(vehicle).controls(thrust, torque)
        for _, m in sp[-5:]:
            np.testing.assert_allclose(m.controls[:4], expected, atol=1e-6)
            assert m.group_mlx == 0 and (m.target_system, m.target_component) == (1, 1)

        # --- OFFBOARD: only after >= 1 s of stream, param1 = 1, param2 = 6; ACK -> service success
        t_stream = sp[0][0]
        from std_srvs.srv import Trigger
        cli = node.create_client(Trigger, "/morpho/px4/offboard")
        assert cli.wait_for_service(timeout_sec=10.0)
        fut = cli.call_async(Trigger.Request())
        deadline = time.monotonic() + 10.0
        while not fut.done() and time.monotonic() < deadline:
            ros.spin(0.01, each=stream)
        assert fut.done() and fut.result().success, fut.result() if fut.done() else "no answer"
        (t_mode, m_mode), = peer.of_type("COMMAND_LONG", command=P.MAV_CMD_DO_SET_MODE)
        assert t_mode - t_stream >= 0.95
        assert (m_mode.param1, m_mode.param2, m_mode.param3, m_mode.target_system) == (1.0, 6.0, 0.0, 1)
        times = [t for t, _ in peer.of_type("SET_ACTUATOR_CONTROL_TARGET", t_stream)]
        assert np.mean(np.diff(times)) < 0.015                           # ~100 Hz stream

        # --- arming NACKed: DENIED is final, one transmission, the service says so
        peer.results[P.MAV_CMD_COMPONENT_ARM_DISARM] = P.MAV_RESULT_DENIED
        t0 = time.monotonic()
        cli = node.create_client(Trigger, "/morpho/px4/arm")
        assert cli.wait_for_service(timeout_sec=10.0)
        fut = cli.call_async(Trigger.Request())
        while not fut.done() and time.monotonic() - t0 < 10.0:
            ros.spin(0.01, each=stream)
        assert fut.done() and not fut.result().success and "DENIED" in fut.result().message
        ros.spin(1.0, each=stream)
        assert len(peer.of_type("COMMAND_LONG", t0, P.MAV_CMD_COMPONENT_ARM_DISARM)) == 1
        # accepted on the second try (the operator asks again)
        peer.results[P.MAV_CMD_COMPONENT_ARM_DISARM] = 0
        fut = cli.call_async(Trigger.Request())
        t0 = time.monotonic()
        while not fut.done() and time.monotonic() - t0 < 10.0:
            ros.spin(0.01, each=stream)
        assert fut.result().success and peer.armed

        # --- fold setpoint -> DO_SET_ACTUATOR over the range; estimate published
        t_fold = time.monotonic()
        fold_pub.publish(convert.fold_to_msg(ros.now(), math.pi / 2, 0.0))
        ros.spin(3.0, each=stream)
        folds = peer.of_type("COMMAND_LONG", t_fold, P.MAV_CMD_DO_SET_ACTUATOR)
        vals = [m.param1 for _, m in folds]
        assert len(vals) > 30 and np.all(np.diff(vals) >= 0) and vals[-1] == pytest.approx(1.0, abs=5e-3)
        assert all(math.isnan(m.param2) and m.param7 == 0.0 for _, m in folds)
        _, alpha, _ = convert.fold_from_msg(fold_state[-1])
        assert alpha == pytest.approx(math.pi / 2, abs=0.01)
        # this scripted PX4 reports no servo output: the estimate is the command model, and says so
        assert convert.fold_source_from_msg(fold_state[-1]) == "command_model"

        # --- odometry -> ODOMETRY, vision-typed, in NED, FC frame (yaw + alpha/2)
        od = convert.OdometryData(ros.now(), np.array([1.0, -2.0, -1.0]), np.array([0.0, 0.0, 0.0, 1.0]),
                                  np.array([0.3, 0.0, 0.0]), np.zeros(3))
        t_od = time.monotonic()
        for _ in range(10):
            od.t = ros.now()
            odom_pub.publish(convert.odometry_to_msg(od))
            ros.spin(0.02, each=stream)
        odo = peer.wait_for("ODOMETRY", since=t_od)
        assert odo
        m = odo[-1][1]
        assert (m.frame_id, m.child_frame_id, m.estimator_type) == (1, 12, 2)
        assert (m.x, m.y, m.z) == pytest.approx((1.0, -2.0, -1.0))
        from scipy.spatial.transform import Rotation
        yaw = Rotation.from_quat([m.q[1], m.q[2], m.q[3], m.q[0]]).as_euler("ZYX")[0]
        assert yaw == pytest.approx(math.pi / 4, abs=0.01)
        assert m.pose_covariance[0] == pytest.approx(1e-4)

        # --- telemetry became ROS messages
        assert imu and imu[-1].header.frame_id == "imu_frd"
        assert imu[-1].angular_velocity.z == pytest.approx(0.03, abs=1e-6)
        assert battery and battery[-1].voltage == pytest.approx(16.0)

        # --- setpoints stop while in OFFBOARD and armed -> NAV_LAND after setpoint_timeout_s
        t_stop = time.monotonic()
        ros.spin(1.2)
        lands = peer.of_type("COMMAND_LONG", t_stop, P.MAV_CMD_NAV_LAND)
        assert len(lands) == 1 and 0.45 <= lands[0][0] - t_stop <= 0.8
        last_sp = max(t for t, _ in peer.of_type("SET_ACTUATOR_CONTROL_TARGET"))
        assert last_sp - t_stop < 0.15                                     # no stale setpoint
        ros.spin(0.6)
        st = status[-1]
        assert st["link"] == "up" and st["mode"] == "AUTO.LAND" and "NAV_LAND" in st["last_acks"]
        assert proc.poll() is None
    finally:
        peer.stop()


def test_link_loss_return_and_garbage(processes, ros):
    from geometry_msgs.msg import WrenchStamped
    from diagnostic_msgs.msg import DiagnosticArray

    from morpho_msgs_py import convert
    from morpho_msgs_py.diagnostics import status_values
    from morpho_msgs_py.qos import qos_for

    vehicle = load_vehicle()
    port = free_port()
    proc = start_bridge(processes, port)
    peer = Peer(port)
    peer.main, peer.armed = 6, True                   # PX4 already in OFFBOARD (e.g. from a GCS)
    try:
        link_up(peer, proc, processes)
        node = ros.node
        pub = node.create_publisher(WrenchStamped, "/morpho/wrench/setpoint", qos_for("/morpho/wrench/setpoint"))
        status = []
        node.create_subscription(DiagnosticArray, "/morpho/px4/status",
                                 lambda m: status.append(status_values(m)), qos_for("/morpho/px4/status"))
        stream = lambda: pub.publish(convert.wrench_to_msg(ros.now(), vehicle.weight_n, [0, 0, 0]))  # noqa: E731
        deadline = time.monotonic() + 20.0
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            ros.spin(0.05)
        ros.spin(1.0, each=stream)
        assert peer.wait_for("SET_ACTUATOR_CONTROL_TARGET")

        # --- garbage, unknown ids and malformed content: the node keeps going
        rng = random.Random(7)
        for _ in range(300):
            peer.send_bytes(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 280))))
        peer.send_bytes(bytes([0xFD, 4, 0, 0, 9, 1, 1, 0x50, 0xC3, 0x00, 1, 2, 3, 4, 0x55, 0x66]) * 5)
        peer.send(peer.enc.command_ack_encode(65000, 99, 0, 0, 1, 191))
        peer.send(peer.enc.attitude_quaternion_encode(0, float("nan"), 0, 0, 0, 0, 0, 0, [0] * 4))
        t_g = time.monotonic()
        ros.spin(1.0, each=stream)
        assert proc.poll() is None, processes.log_text(proc)
        assert len(peer.of_type("SET_ACTUATOR_CONTROL_TARGET", t_g)) > 50       # still streaming
        assert int(status[-1]["bad_mavlink"]) > 0 and status[-1]["link"] == "up"

        # PX4 in OFFBOARD and armed with the stream on (again: its OFFBOARD before the first setpoint
        # may have drawn the bridge's setpoint-loss LAND, which PX4 took)
        peer.main, peer.sub, peer.armed = 6, 0, True
        ros.spin(0.6, each=stream)
        # --- PX4 goes silent: link lost after 1.5 s, stream stops although setpoints keep coming
        peer.heartbeats = False
        t_silent = time.monotonic()
        ros.spin(2.5, each=stream)
        sp = [t for t, _ in peer.of_type("SET_ACTUATOR_CONTROL_TARGET", t_silent)]
        assert sp and 1.2 <= max(sp) - t_silent <= 1.9
        assert status[-1]["link"] == "lost" and status[-1]["level"] == 2
        # lost while PX4 was armed in OFFBOARD: PX4 flies its failsafe, the stream stays off
        assert "armed in OFFBOARD" in status[-1]["offboard_failsafe"]
        # --- back, without PX4 in OFFBOARD any more: no automatic re-entry, no arming, and no
        # setpoint (PX4 v1.14+ would return to OFFBOARD on it) until the operator asks
        peer.main, peer.sub, peer.armed = 4, 3, False
        peer.heartbeats = True
        t_back = time.monotonic()
        ros.spin(3.0, each=stream)
        assert status[-1]["link"] == "up" and status[-1]["level"] == 2
        assert "operator asks for OFFBOARD" in status[-1]["offboard_failsafe"]
        cmds = [m.command for _, m in peer.of_type("COMMAND_LONG", t_back)]
        assert P.MAV_CMD_SET_MESSAGE_INTERVAL in cmds
        assert P.MAV_CMD_DO_SET_MODE not in cmds and P.MAV_CMD_COMPONENT_ARM_DISARM not in cmds
        assert peer.of_type("SET_ACTUATOR_CONTROL_TARGET", t_back) == []
        assert "offboard failsafe: the link to PX4 was lost" in processes.log_text(proc)
        # --- the operator asks for OFFBOARD: fresh setpoints, then DO_SET_MODE
        from std_srvs.srv import Trigger
        cli = node.create_client(Trigger, "/morpho/px4/offboard")
        assert cli.wait_for_service(timeout_sec=10.0)
        t_ask = time.monotonic()
        fut = cli.call_async(Trigger.Request())
        while not fut.done() and time.monotonic() - t_ask < 10.0:
            ros.spin(0.01, each=stream)                       # the pre-stream PX4 needs
        assert fut.done() and fut.result().success, fut.result() if fut.done() else "no answer"
        ros.spin(1.0, each=stream)
        assert len(peer.of_type("SET_ACTUATOR_CONTROL_TARGET", t_ask)) > 100   # fresh setpoints only
        assert status[-1]["offboard_failsafe"] == "" and status[-1]["level"] == 0
    finally:
        peer.stop()


@pytest.mark.parametrize("params,fragment", [
    (["fcu_url:=bogus"], "fcu_url"),
    (["fcu_url:=udpout:10.0.0.2:14540", "auto_arm:=true"], "simulation only"),
    (["setpoint_mode:=torque"], "setpoint_mode"),
    (["watchdog_rate_hz:=5.0"], "watchdog_rate_hz"),
    (["imu_stamp:=gps"], "imu_stamp"),
    (["setpoint_max_age_s:=0.3", "setpoint_timeout_s:=0.2"], "setpoint_max_age_s"),
    (["fold_value_at_alpha_min:=0.5", "fold_value_at_alpha_max:=0.5"], "fold_value"),
])
def test_bad_parameters_exit_2_with_one_clear_error(processes, params, fragment):
    args = [str(BIN / "px4_bridge"), "--ros-args", *sum((["-p", p] for p in params), [])]
    if not any(p.startswith("fcu_url") for p in params):
        args += ["-p", f"fcu_url:=udpin:127.0.0.1:{free_port()}"]
    proc = processes.start(args, "bad_bridge")
    assert proc.wait(timeout=30) == 2, processes.log_text(proc)
    log = processes.log_text(proc)
    assert "[FATAL]" in log and fragment in log and "Traceback" not in log


def test_kill_service_forced_disarm_and_a_refused_arm_says_why(processes, ros):
    """/morpho/px4/kill: COMPONENT_ARM_DISARM (0, 21196), the stream stops; /morpho/px4/arm refused
    by PX4 answers with the STATUSTEXT PX4 sent before its ACK."""
    from geometry_msgs.msg import WrenchStamped

    from morpho_msgs_py import convert
    from morpho_msgs_py.qos import qos_for

    vehicle = load_vehicle()
    port = free_port()
    proc = start_bridge(processes, port, "prearm_checks:=none")
    peer = Peer(port)
    try:
        link_up(peer, proc, processes)
        pub = ros.node.create_publisher(WrenchStamped, "/morpho/wrench/setpoint", qos_for("/morpho/wrench/setpoint"))
        stream = lambda: pub.publish(convert.wrench_to_msg(ros.now(), vehicle.weight_n, [0, 0, 0]))  # noqa: E731
        deadline = time.monotonic() + 20.0
        while not peer.of_type("SET_ACTUATOR_CONTROL_TARGET") and time.monotonic() < deadline:
            ros.spin(0.05, each=stream)
        assert peer.of_type("SET_ACTUATOR_CONTROL_TARGET"), processes.log_text(proc)

        # PX4 refuses the arm: its STATUSTEXT, then TEMPORARILY_REJECTED
        answer = peer._answer

        def refuse(m):
            if m.command == P.MAV_CMD_COMPONENT_ARM_DISARM and m.param1 == 1.0:
                peer.send(peer.enc.statustext_encode(mav.MAV_SEVERITY_CRITICAL,
                                                     b"Preflight Fail: No valid position estimate", 0, 0))
                peer.send(peer.enc.command_ack_encode(m.command, P.MAV_RESULT_TEMPORARILY_REJECTED, 0, 0,
                                                      m.get_srcSystem(), m.get_srcComponent()))
                return
            answer(m)

        peer._answer = refuse
        t_arm = time.monotonic()
        resp = ros.call("/morpho/px4/arm")
        assert not resp.success
        assert resp.message.startswith("ARM: rejected by PX4: Preflight Fail: No valid position estimate"), resp.message
        assert len(peer.of_type("COMMAND_LONG", since=t_arm, command=P.MAV_CMD_COMPONENT_ARM_DISARM)) == 1

        peer._answer = answer
        peer.armed = True
        t_kill = time.monotonic()
        resp = ros.call("/morpho/px4/kill")
        assert resp.success and "KILL: ACCEPTED" in resp.message, resp.message
        kills = peer.of_type("COMMAND_LONG", since=t_kill, command=P.MAV_CMD_COMPONENT_ARM_DISARM)
        assert kills and (kills[0][1].param1, kills[0][1].param2) == (0.0, 21196.0)
        ros.spin(0.5, each=stream)
        t_after = time.monotonic()
        ros.spin(1.0, each=stream)
        assert peer.of_type("SET_ACTUATOR_CONTROL_TARGET", since=t_after) == []   # the stream stays off
        assert "PX4 [CRITICAL]: Preflight Fail: No valid position estimate" in processes.log_text(proc)
    finally:
        peer.stop()
