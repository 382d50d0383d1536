"""The `sim` node as a process: PX4-SITL-like UDP MAVLink, /mocap/pose in ENU, /clock."""
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from morpho_sim.mavlink_link import UdpMavlinkLink, free_udp_port  # noqa: E402

pytestmark = pytest.mark.ros

BIN = Path(sys.executable).parent


@pytest.fixture
def ros():
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("test_sim_node_probe", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    yield node, ex
    ex.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def spin_until(ex, cond, timeout):
    deadline = time.monotonic() + timeout
    while not cond() and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.02)
    return cond()


def test_sim_node_speaks_mavlink_and_publishes_mocap_and_clock(processes, ros):
    from geometry_msgs.msg import PoseStamped
    from rosgraph_msgs.msg import Clock

    from morpho_msgs_py import convert
    from morpho_msgs_py.qos import qos_for

    node, ex = ros
    p_px4, p_companion = free_udp_port(), free_udp_port()
    proc = processes.start([str(BIN / "sim"), "--ros-args", "-p", f"listen_port:={p_px4}",
                            "-p", f"remote_port:={p_companion}", "-p", "initial_pos_ned:=[1.0, 2.0, 0.0]",
                            "-p", "initial_yaw_rad:=0.5", "-p", "mocap_dropout_prob:=0.0"], "sim")
    poses, clocks = [], []
    node.create_subscription(PoseStamped, "/mocap/pose", poses.append, qos_for("/mocap/pose"))
    node.create_subscription(Clock, "/clock", clocks.append, qos_for("/clock"))
    link = UdpMavlinkLink(("127.0.0.1", p_companion), ("127.0.0.1", p_px4), 1, 191)
    try:
        got = []
        deadline = time.monotonic() + 30.0
        while not any(m.get_type() == "HEARTBEAT" for m in got) and time.monotonic() < deadline:
            got += link.receive()
            ex.spin_once(timeout_sec=0.01)
        assert proc.poll() is None, processes.log_text(proc)
        hb = [m for m in got if m.get_type() == "HEARTBEAT"][0]
        assert (hb.get_srcSystem(), hb.get_srcComponent(), hb.autopilot) == (1, 1, mav.MAV_AUTOPILOT_PX4)
        assert (hb.custom_mode >> 16) & 0xFF == 4                       # AUTO (LOITER) at start
        # a command over UDP gets PX4's ACK, sent back to the companion's port
        link.send(link.mav.command_long_encode(1, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 105, 20000, 0, 0, 0, 0, 0))
        acks = []
        deadline = time.monotonic() + 5.0
        while not acks and time.monotonic() < deadline:
            acks = [m for m in link.receive() if m.get_type() == "COMMAND_ACK"]
            time.sleep(0.01)
        assert acks and acks[0].command == mav.MAV_CMD_SET_MESSAGE_INTERVAL and acks[0].result == 0
        # telemetry keeps streaming
        t0 = time.monotonic()
        stream = []
        while time.monotonic() - t0 < 1.0:
            stream += link.receive()
            ex.spin_once(timeout_sec=0.01)
        n_att = sum(m.get_type() == "ATTITUDE_QUATERNION" for m in stream)
        assert n_att > 150                                              # 250 Hz by default
        assert spin_until(ex, lambda: len(poses) > 150 and len(clocks) > 50, 20.0)
    finally:
        link.close()
    # mocap: ENU z-up of the lower-arm rigid body at the pivot; NED (1, 2, 0) -> ENU (2, 1, 0)
    t, pos, q = convert.pose_from_msg(poses[-1])
    np.testing.assert_allclose(pos, [2.0, 1.0, 0.0], atol=0.005)
    from scipy.spatial.transform import Rotation
    yaw_enu = Rotation.from_quat(q).as_euler("ZYX")[0]
    assert yaw_enu == pytest.approx(math.pi / 2 - 0.5, abs=0.01)       # NED heading 0.5 -> ENU
    assert poses[-1].header.frame_id == "mocap"
    stamps = np.array([convert.stamp_to_sec(p.header.stamp) for p in poses])
    # in simulated time; the median period, because the mocap model drops bursts of samples
    # (dropout_prob 0.005, mean 50 ms): a fresh-clone run counted 111 Hz over its window
    rate = 1.0 / float(np.median(np.diff(stamps)))
    assert rate == pytest.approx(120.0, rel=0.05)
    clock_t = [convert.stamp_to_sec(c.clock) for c in clocks]
    assert all(b >= a for a, b in zip(clock_t, clock_t[1:])) and clock_t[-1] > clock_t[0]
    assert stamps[-1] <= clock_t[-1] + 0.05


def test_sim_node_rejects_bad_parameters(processes):
    p = free_udp_port()
    for bad in (["-p", "px4_version:=2.0"], ["-p", "initial_pos_ned:=[0.0, 0.0, 1.0]"],
                ["-p", "speed:=0.0"], ["-p", "use_sim_time:=true"]):
        proc = processes.start([str(BIN / "sim"), "--ros-args", "-p", f"listen_port:={p}", *bad], "bad_sim")
        assert proc.wait(timeout=30) == 2, processes.log_text(proc)
        assert "[FATAL]" in processes.log_text(proc)
