"""End-to-end latency of the node graph: mocap pose in -> setpoint out on the MAVLink socket.

Each node runs in its own process exactly as `morpho run` starts it (state_estimator,
position_controller at 100 Hz, attitude_controller at 250 Hz, px4_bridge in
actuator_control mode). This script plays both ends: it publishes /mocap/pose at 250 Hz
and is the flight controller on loopback UDP (HEARTBEAT, ATTITUDE_QUATERNION and
HIGHRES_IMU at 250 Hz, level and still), receiving SET_ACTUATOR_CONTROL_TARGET.

How a setpoint is traced back to its pose: the pose's north position cycles through 8
levels (1 cm apart). With the integral and velocity gains set to 0 and the estimator set to
trust each sample, the pitch control PX4 receives is a monotonic function of the newest
level the graph used, so each change of the pitch control names its pose (the newest pose
of that level published before it arrived). Latency = arrival of the first MAVLink
message carrying the new level - publication of that pose. It includes the timer phases of
the 100 Hz / 250 Hz nodes and the bridge's stream rate, i.e. what the vehicle sees.

Reference measured in the same run: one rclpy hop (publish -> a subscriber in another
process -> republish -> back), halved. Also printed: each node's loop-period jitter and
missed periods, from the message arrival times. Nothing here is asserted.
"""
from __future__ import annotations

import argparse
import math
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 30))
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="bench_graph_"))
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
os.environ["MAVLINK20"] = "1"

REPO = Path(__file__).resolve().parents[1]
LEVELS = 8
STEP_M = 0.01

ECHO = r"""
import rclpy
from geometry_msgs.msg import PoseStamped
rclpy.init()
n = rclpy.create_node("bench_echo")
pub = n.create_publisher(PoseStamped, "/bench/echo", 10)
n.create_subscription(PoseStamped, "/bench/ping", pub.publish, 10)
try:
    rclpy.spin(n)
except Exception:
    pass
"""


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(module_args, log_dir: Path, name: str):
    log = open(log_dir / f"{name}.log", "wb")
    return subprocess.Popen([sys.executable, *module_args], stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)


def pct(a, q):
    return float(np.percentile(a, q)) if len(a) else float("nan")


def period_stats(times, nominal_hz):
    t = np.sort(np.asarray(times))
    if len(t) < 3:
        return "no data"
    dt = np.diff(t) * 1e3
    nominal = 1e3 / nominal_hz
    missed = int(np.sum(np.maximum(np.round(dt / nominal) - 1, 0)))
    return (f"rate {1e3 / np.mean(dt):6.1f} Hz  period p50 {np.median(dt):5.2f} ms  p99 {pct(dt, 99):5.2f} ms  "
            f"jitter (std) {np.std(dt):5.2f} ms  missed {missed}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=10_000, help="mocap cycles at 250 Hz (default 10000 = 40 s)")
    args = ap.parse_args()

    import rclpy
    from geometry_msgs.msg import PoseStamped, WrenchStamped
    from nav_msgs.msg import Odometry
    from pymavlink import mavutil
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from morpho_msgs_py import convert
    from morpho_msgs_py.qos import qos_for

    log_dir = Path(tempfile.mkdtemp(prefix="bench_graph_logs_"))
    port = free_port()
    ros = ["--ros-args"]
    procs = [
        start(["-m", "morpho_control.state_estimator_node", *ros, "-p", "pos_noise_m:=1.0e-5",
               "-p", "accel_noise_mps2:=100.0", "-p", "jump_m:=10.0", "-p", "gate_sigma:=100.0",
               "-p", "marker_on_lower_arm:=false", "-p", "freeze_samples:=10000"], log_dir, "state_estimator"),
        start(["-m", "morpho_control.position_controller_node", *ros, "-p", "gains.xy.ki:=0.0",
               "-p", "gains.xy.kv:=0.0", "-p", "gains.z.ki:=0.0", "-p", "gains.z.kv:=0.0"], log_dir, "position_controller"),
        start(["-m", "morpho_control.attitude_controller_node", *ros, "-p", "gains.roll_pitch.ki:=0.0",
               "-p", "gains.yaw.ki:=0.0"], log_dir, "attitude_controller"),
        start(["-m", "morpho_mavlink_bridge.px4_bridge_node", *ros, "-p", f"fcu_url:=udpin:127.0.0.1:{port}",
               "-p", "setpoint_mode:=actuator_control"], log_dir, "px4_bridge"),
        start(["-c", ECHO], log_dir, "echo"),
    ]
    rclpy.init()
    from rclpy.executors import SingleThreadedExecutor

    node = rclpy.create_node("bench_graph")
    executor = SingleThreadedExecutor()
    executor.add_node(node)

    def spin_pending(budget_s=0.0015):
        """Run every ready callback (spin_once handles one) within a small time budget."""
        end = time.monotonic() + budget_s
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.0)
    pose_pub = node.create_publisher(PoseStamped, "/mocap/pose", qos_for("/mocap/pose"))
    ping_pub = node.create_publisher(PoseStamped, "/bench/ping", 10)
    arrivals = {"/morpho/odometry": [], "/morpho/attitude/setpoint": [], "/morpho/wrench/setpoint": []}
    echo_rtt = []
    node.create_subscription(Odometry, "/morpho/odometry", lambda m: arrivals["/morpho/odometry"].append(time.monotonic()), 50)
    node.create_subscription(MultiDOFJointTrajectory, "/morpho/attitude/setpoint",
                             lambda m: arrivals["/morpho/attitude/setpoint"].append(time.monotonic()), 50)
    node.create_subscription(WrenchStamped, "/morpho/wrench/setpoint",
                             lambda m: arrivals["/morpho/wrench/setpoint"].append(time.monotonic()), 50)
    node.create_subscription(PoseStamped, "/bench/echo",
                             lambda m: echo_rtt.append(time.monotonic() - convert.stamp_to_sec(m.header.stamp)), 10)
    fc = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1, dialect="common")

    def send_telemetry(now):
        fc.mav.attitude_quaternion_send(int(now * 1e3) & 0xFFFFFFFF, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, [0.0] * 4)
        fc.mav.highres_imu_send(int(now * 1e6), 0.0, 0.0, -9.81, 0.0, 0.0, 0.0, 0.2, 0.0, 0.4, 1013.0, 0.0, 0.0,
                                25.0, 0b1101111111111, 0)

    def heartbeat():
        fc.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_QUADROTOR, mavutil.mavlink.MAV_AUTOPILOT_PX4,
                              1, (3 << 16), mavutil.mavlink.MAV_STATE_STANDBY)   # POSCTL, disarmed

    period = 1.0 / 250.0
    print(f"warming up (discovery, link); logs in {log_dir}", flush=True)
    deadline = time.monotonic() + 40.0
    got_setpoint = False
    t_next = time.monotonic()
    k = 0
    last_hb = 0.0
    while time.monotonic() < deadline and not got_setpoint:
        now = time.monotonic()
        if now - last_hb > 0.5:
            heartbeat()
            last_hb = now
        send_telemetry(now)
        pose_pub.publish(convert.pose_to_msg(now, [0.0, 0.0, 1.0], [0, 0, 0, 1], "mocap"))
        while (m := fc.recv_match(blocking=False)) is not None:
            if m.get_type() == "SET_ACTUATOR_CONTROL_TARGET":
                got_setpoint = True
        spin_pending()
        t_next += period
        time.sleep(max(0.0, t_next - time.monotonic()))
    if not got_setpoint:
        print("no SET_ACTUATOR_CONTROL_TARGET from the bridge within 40 s; see the logs", flush=True)
        for p in procs:
            p.terminate()
        return 1
    for key in arrivals:
        arrivals[key].clear()

    pub_times = [[] for _ in range(LEVELS)]
    rx = []            # (arrival time, pitch control)
    print(f"measuring {args.cycles} cycles at 250 Hz ...", flush=True)
    t_next = time.monotonic()
    for k in range(args.cycles):
        now = time.monotonic()
        if now - last_hb > 0.5:
            heartbeat()
            last_hb = now
        send_telemetry(now)
        level = k % LEVELS
        # ENU mocap: north is the y axis
        pose_pub.publish(convert.pose_to_msg(now, [0.0, STEP_M * level, 1.0], [0, 0, 0, 1], "mocap"))
        pub_times[level].append(now)
        if k % 25 == 0:
            ping_pub.publish(convert.pose_to_msg(time.monotonic(), [0, 0, 0], [0, 0, 0, 1], "bench"))
        while (m := fc.recv_match(blocking=False)) is not None:
            if m.get_type() == "SET_ACTUATOR_CONTROL_TARGET":
                rx.append((time.monotonic(), float(m.controls[1])))
        spin_pending()
        if k % 2500 == 0 and k:
            print(f"  {k} cycles", flush=True)
        t_next += period
        time.sleep(max(0.0, t_next - time.monotonic()))
    for p in procs:
        p.terminate()
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()

    t_rx = np.array([r[0] for r in rx])
    pitch = np.array([r[1] for r in rx])
    lo, hi = np.percentile(pitch, 1), np.percentile(pitch, 99)
    if not hi > lo:
        print("the pitch control did not respond to the pose levels; nothing to measure")
        return 1
    # level 0 (north 0) and level 7 set the two ends of the monotonic map pitch -> level
    code = np.clip(np.round((pitch - lo) / (hi - lo) * (LEVELS - 1)), 0, LEVELS - 1).astype(int)
    if pitch[np.argmax(code)] < pitch[np.argmin(code)]:
        code = LEVELS - 1 - code
    lat = []
    for i in range(1, len(code)):
        if code[i] == code[i - 1]:
            continue
        pubs = np.asarray(pub_times[code[i]])
        j = np.searchsorted(pubs, t_rx[i]) - 1
        if j >= 0:
            lat.append(t_rx[i] - pubs[j])
    lat = np.array(lat) * 1e3
    rtt = np.array(echo_rtt) * 1e3 / 2.0
    print()
    print(f"{'measurement':58s} {'n':>6s} {'p50 ms':>8s} {'p99 ms':>8s}")
    print(f"{'end to end: /mocap/pose -> SET_ACTUATOR_CONTROL_TARGET':58s} {len(lat):6d} {pct(lat, 50):8.2f} {pct(lat, 99):8.2f}")
    print(f"{'reference: one rclpy hop (round trip / 2, same run)':58s} {len(rtt):6d} {pct(rtt, 50):8.2f} {pct(rtt, 99):8.2f}")
    print(f"target: p99 <= 4 ms; ratio end-to-end / one hop at p50: {pct(lat, 50) / pct(rtt, 50):.1f}")
    print()
    print("loop periods (arrival times at this process):")
    for topic, hz in (("/morpho/odometry", 250.0), ("/morpho/attitude/setpoint", 100.0), ("/morpho/wrench/setpoint", 250.0)):
        print(f"  {topic:28s} {period_stats(arrivals[topic], hz)}")
    print(f"  {'MAVLink setpoints':28s} {period_stats(t_rx, 100.0)}")
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
