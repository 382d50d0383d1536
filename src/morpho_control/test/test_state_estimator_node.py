"""The state_estimator node over DDS: ENU mocap in, NED odometry out; bad input handled."""
import math
import sys

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from scipy.spatial.transform import Rotation

from morpho_msgs_py import convert
from morpho_msgs_py.qos import qos_for

pytestmark = pytest.mark.ros

NODE = [sys.executable, "-m", "morpho_control.state_estimator_node"]


def _start_matched(processes, ros_probe, *params):
    """The node (marker on the body, no alpha/2), a list collecting its odometry, and a
    /mocap/pose publisher the node has matched."""
    args = NODE + ["--ros-args", "-p", "marker_on_lower_arm:=false"] + [a for p in params for a in ("-p", p)]
    node = processes.start(args, "state_estimator")
    got = []
    ros_probe.node.create_subscription(Odometry, "/morpho/odometry", got.append, qos_for("/morpho/odometry"))
    pub = ros_probe.node.create_publisher(PoseStamped, "/mocap/pose", qos_for("/mocap/pose"))
    assert ros_probe.spin_until(lambda: pub.get_subscription_count() > 0, 30.0), processes.log_text(node)
    return node, got, pub


def test_enu_pose_becomes_ned_odometry_and_nan_is_dropped(processes, ros_probe):
    # the poses are stamped 1/120 s apart whatever the machine's speed: a large stale_s
    # keeps a slow publishing loop from making them too old to publish
    node, got, pub = _start_matched(processes, ros_probe, "stale_s:=10.0", "predict_s:=1.0")
    # ENU: 1 m east, 2 m north, 1.2 m up; body facing east (FLU x = east)
    t0 = ros_probe.node.get_clock().now().nanoseconds * 1e-9
    for k in range(40):
        pos = [1.0 + 0.01 * k, 2.0, 1.2]
        pub.publish(convert.pose_to_msg(t0 + k / 120, pos, [0, 0, 0, 1], "world"))
        ros_probe.spin_for(1 / 120)
    bad = convert.pose_to_msg(t0 + 41 / 120, [math.nan, 0, 0], [0, 0, 0, 1], "world")
    stamps = lambda: {round(convert.odometry_from_msg(o).t, 6) for o in got}
    assert ros_probe.spin_until(lambda: round(t0 + 39 / 120, 6) in stamps(), 10.0), processes.log_text(node)
    pub.publish(bad)
    ros_probe.spin_for(0.2)
    assert node.poll() is None, processes.log_text(node)
    t_last = t0 + 39 / 120   # the odometry stamped with the last pose (others are predictions)
    d = next(o for o in map(convert.odometry_from_msg, got) if abs(o.t - t_last) < 1e-6)
    assert got[-1].header.frame_id == "map_ned" and got[-1].child_frame_id == "base_link_frd"
    assert d.pos_ned[1] == pytest.approx(1.39, abs=0.02)                         # east (last pose)
    assert d.pos_ned[0] == pytest.approx(2.0, abs=0.01)                          # north
    assert d.pos_ned[2] == pytest.approx(-1.2, abs=0.01)                         # up = -down
    assert d.vel_ned[1] == pytest.approx(1.2, abs=0.3)                           # 0.01 m per 1/120 s
    yaw = Rotation.from_quat(d.quat_xyzw).as_euler("ZYX")[0]
    assert yaw == pytest.approx(math.pi / 2, abs=1e-6)                            # facing east
    assert all(np.isfinite(convert.odometry_from_msg(m).pos_ned).all() for m in got)
    node.terminate()
    node.wait(timeout=10)
    assert "non-finite" in processes.log_text(node)


def test_samples_older_than_stale_s_are_not_published(processes, ros_probe):
    # a mocap whose samples arrive 0.5 s late (> stale_s 0.25): the node must not keep
    # odometry flowing with them; it reports the mocap stale instead
    node, got, pub = _start_matched(processes, ros_probe)
    now = lambda: ros_probe.node.get_clock().now().nanoseconds * 1e-9  # noqa: E731
    for k in range(60):                                   # 0.5 s of fresh samples: published
        pub.publish(convert.pose_to_msg(now(), [1e-4 * k, 0.0, 1.0], [0, 0, 0, 1], "world"))   # moving: not frozen
        ros_probe.spin_for(1 / 120)
    assert ros_probe.spin_until(lambda: len(got) > 20, 10.0), processes.log_text(node)
    ros_probe.spin_for(0.5)                               # the watchdog declares them stale
    got.clear()
    for k in range(120):                                  # 1 s of samples 0.5 s old
        pub.publish(convert.pose_to_msg(now() - 0.5, [6e-3 + 1e-4 * k, 0.0, 1.0], [0, 0, 0, 1], "world"))
        ros_probe.spin_for(1 / 120)
    ros_probe.spin_for(0.2)
    assert got == [], f"{len(got)} odometry messages from samples older than stale_s"
    node.terminate()
    node.wait(timeout=10)
    log = processes.log_text(node)
    assert "old (> stale_s): not published" in log and "mocap status: stale" in log


def test_a_pose_stamped_60_s_ahead_is_refused_and_odometry_goes_on(processes, ros_probe):
    # issue 26: one pose 60 s ahead was adopted as the filter's time, every later pose was
    # "out of order", no odometry for the rest of the run, and the status stayed OK
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    node, got, pub = _start_matched(processes, ros_probe)
    statuses = []
    ros_probe.node.create_subscription(DiagnosticArray, "/morpho/estimator/status", statuses.append,
                                       qos_for("/morpho/estimator/status"))
    now = lambda: ros_probe.node.get_clock().now().nanoseconds * 1e-9  # noqa: E731
    pose = lambda t, k: convert.pose_to_msg(t, [1e-4 * k, 0.0, 1.0], [0, 0, 0, 1], "world")  # noqa: E731
    for k in range(60):
        pub.publish(pose(now(), k))
        ros_probe.spin_for(1 / 120)
    assert ros_probe.spin_until(lambda: len(got) > 20, 10.0), processes.log_text(node)
    pub.publish(pose(now() + 60.0, 60))
    t_after = now()
    warned = []
    for k in range(61, 181):                  # 1 s of good poses after it
        pub.publish(pose(now(), k))
        ros_probe.spin_for(1 / 120)
        warned += [s for a in statuses for s in a.status if s.level == DiagnosticStatus.WARN]
        statuses.clear()
    ros_probe.spin_for(0.2)
    after = [o for o in map(convert.odometry_from_msg, got) if o.t > t_after]
    assert len(after) > 60, f"{len(after)} odometry messages after the future-stamped pose; " + processes.log_text(node)
    assert all(o.t < t_after + 5.0 for o in map(convert.odometry_from_msg, got))   # the 60 s stamp never published
    assert any("ahead of the clock" in s.message for s in warned), [s.message for s in warned]
    node.terminate()
    node.wait(timeout=10)
    log = processes.log_text(node)
    assert "ahead of the clock" in log and "out-of-order" not in log


def test_bad_parameter_stops_the_node_naming_it(processes):
    node = processes.start(NODE + ["--ros-args", "-p", "mocap_convention:=zup"], "bad")
    assert node.wait(timeout=30) == 2
    log = processes.log_text(node)
    assert "mocap_convention" in log and "zup" in log


# A best-effort publisher like vrpn_mocap's (sensor_data_qos: true, REP-2003's sensor data).
BEST_EFFORT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE)


def _publish_until_odometry(ros_probe, pub, got, make_msg, n_max=600):
    """Publish poses 1/120 s apart until odometry arrives; the number sent."""
    now = lambda: ros_probe.node.get_clock().now().nanoseconds * 1e-9  # noqa: E731
    for k in range(n_max):
        pub.publish(make_msg(now(), k))
        ros_probe.spin_for(1 / 120)
        if len(got) >= 20:
            return k + 1
    return n_max


def test_best_effort_yup_driver_is_received(processes, ros_probe):
    # vrpn_mocap streaming an OptiTrack Motive body with Y up: topic /vrpn_mocap/<body>/pose,
    # best effort, frame 'world', x north, y up, z east; body x forward, y up, z right
    topic = "/vrpn_mocap/morpho/pose"
    args = NODE + ["--ros-args", "-p", "marker_on_lower_arm:=false", "-p", f"mocap_topic:={topic}",
                   "-p", "mocap_convention:=yup", "-p", "stale_s:=10.0", "-p", "predict_s:=1.0"]
    node = processes.start(args, "state_estimator")
    got = []
    ros_probe.node.create_subscription(Odometry, "/morpho/odometry", got.append, qos_for("/morpho/odometry"))
    pub = ros_probe.node.create_publisher(PoseStamped, topic, BEST_EFFORT)
    assert ros_probe.spin_until(lambda: pub.get_subscription_count() > 0, 30.0), processes.log_text(node)
    # 2 m north, 1.5 m up, 0.5 m east; yawed 90 deg to the east: about Y-up's y (up) by -90 deg
    q_yup = Rotation.from_euler("y", -90, degrees=True).as_quat()
    sent = _publish_until_odometry(ros_probe, pub, got,
                                   lambda t, k: convert.pose_to_msg(t, [2.0, 1.5, 0.5 + 1e-4 * k], q_yup, "world"))
    assert len(got) >= 20, f"{sent} best-effort poses, {len(got)} odometry\n" + processes.log_text(node)
    d = convert.odometry_from_msg(got[-1])
    assert d.pos_ned[0] == pytest.approx(2.0, abs=0.01)                 # north
    assert d.pos_ned[1] == pytest.approx(0.5 + 1e-4 * sent, abs=0.01)   # east
    assert d.pos_ned[2] == pytest.approx(-1.5, abs=0.01)                # down = -up
    yaw = Rotation.from_quat(d.quat_xyzw).as_euler("ZYX")
    assert yaw[0] == pytest.approx(math.pi / 2, abs=1e-3) and abs(yaw[1]) < 1e-3 and abs(yaw[2]) < 1e-3
    assert ros_probe.spin_until(lambda: "QoS best_effort" in processes.log_text(node), 10.0)


def test_qos_override_makes_the_subscription_reliable(processes, ros_probe):
    # --ros-args -p qos_overrides./mocap/pose.subscription.reliability:=reliable is applied:
    # the reliable subscription no longer matches a best-effort publisher, and says so
    args = NODE + ["--ros-args", "-p", "marker_on_lower_arm:=false",
                   "-p", "qos_overrides./mocap/pose.subscription.reliability:=reliable"]
    node = processes.start(args, "state_estimator")
    got = []
    ros_probe.node.create_subscription(Odometry, "/morpho/odometry", got.append, qos_for("/morpho/odometry"))
    assert ros_probe.spin_until(lambda: "QoS reliable" in processes.log_text(node), 30.0), processes.log_text(node)
    # the graph sees it reliable (earlier tests' estimators may linger in discovery, best effort)
    reliable_sub = lambda: [i for i in ros_probe.node.get_subscriptions_info_by_topic("/mocap/pose")  # noqa: E731
                            if i.node_name == "state_estimator"
                            and i.qos_profile.reliability == ReliabilityPolicy.RELIABLE]
    assert ros_probe.spin_until(lambda: bool(reliable_sub()), 30.0)
    node.terminate()
    node.wait(timeout=10)


def test_qos_override_for_a_topic_without_overrides_is_an_error(processes):
    # rclpy alone would accept and ignore it
    node = processes.start(NODE + ["--ros-args", "-p", "qos_overrides./morpho/imu.subscription.reliability:="
                                   "best_effort"], "bad")
    assert node.wait(timeout=30) == 2
    log = processes.log_text(node)
    assert "qos_overrides./morpho/imu.subscription.reliability" in log
    assert "qos_overrides./mocap/pose.subscription.reliability" in log      # what does take overrides


def test_mocap4r2_without_its_messages_is_refused(processes):
    node = processes.start(NODE + ["--ros-args", "-p", "mocap_message:=mocap4r2_rigid_bodies"], "bad")
    assert node.wait(timeout=30) == 2
    assert "mocap4r2_msgs is not installed" in processes.log_text(node)


def test_fold_measured_from_two_arm_bodies(processes, ros_probe):
    """Two ENU bodies (main = lower arm, mocap_upper_arm_topic = upper arm) -> alpha on
    /morpho/fold/measured. ENU/FLU yaw is counter-clockwise seen from above, FRD yaw
    clockwise: opening the fold by alpha turns the lower arm by +alpha/2 (FRD), i.e. its
    ENU yaw by -alpha/2, and the upper arm's ENU yaw by +alpha/2."""
    from sensor_msgs.msg import JointState

    args = NODE + ["--ros-args", "-p", "mocap_upper_arm_topic:=/mocap/upper_arm", "-p", "stale_s:=10.0",
                   "-p", "predict_s:=1.0"]
    node = processes.start(args, "state_estimator")
    got = []
    ros_probe.node.create_subscription(JointState, "/morpho/fold/measured", got.append,
                                       qos_for("/morpho/fold/measured"))
    lower = ros_probe.node.create_publisher(PoseStamped, "/mocap/pose", qos_for("/mocap/pose"))
    upper = ros_probe.node.create_publisher(PoseStamped, "/mocap/upper_arm", qos_for("/mocap/pose"))
    assert ros_probe.spin_until(lambda: lower.get_subscription_count() > 0 and upper.get_subscription_count() > 0,
                                30.0), processes.log_text(node)
    alpha, heading = 0.8, 0.3
    q_lower = Rotation.from_euler("z", heading - alpha / 2).as_quat()
    q_upper = Rotation.from_euler("z", heading + alpha / 2).as_quat()
    t0 = ros_probe.node.get_clock().now().nanoseconds * 1e-9
    for k in range(30):
        t = t0 + k / 120
        lower.publish(convert.pose_to_msg(t, [1e-4 * k, 0.0, 1.0], q_lower, "world"))
        ros_probe.spin_for(0.002)
        upper.publish(convert.pose_to_msg(t, [1e-4 * k, 0.0, 1.0], q_upper, "world"))
        ros_probe.spin_for(1 / 120)
    assert ros_probe.spin_until(lambda: len(got) >= 10, 10.0), processes.log_text(node)
    upper.publish(convert.pose_to_msg(t0 + 31 / 120, [0, 0, 1.0], [math.nan, 0, 0, 1], "world"))
    ros_probe.spin_for(0.2)
    assert node.poll() is None, processes.log_text(node)
    for m in got:
        t, a, _ = convert.fold_from_msg(m)
        assert a == pytest.approx(alpha, abs=1e-6)
        assert convert.fold_source_from_msg(m) == "mocap"
    node.terminate()
    node.wait(timeout=10)
    assert "upper-arm pose rejected" in processes.log_text(node)
