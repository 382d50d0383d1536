"""The view of the folding vehicle, from a recorded bag: the real `visualizer` node and the
recorder on a short flight (odometry, fold state and setpoints from a publisher process); the
markers and the transforms are decoded with the third-party MCAP readers (`mcap`,
`mcap-ros2-support`) and checked against the flight in ENU/FLU computed here independently."""
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

from morpho_model.footprint import length_m, width_m
from morpho_model.vehicle import load_vehicle

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]
WORLD = REPO / "config" / "worlds" / "gap_course.yaml"
MISSION = REPO / "config" / "missions" / "gap_course.yaml"
V = load_vehicle()
N = 300
# the flight: k = 0..N-1 every 10 ms; unfolded, then folding over 1 s, then folded
FLIGHT = r"""
import math
from scipy.spatial.transform import Rotation
def flight(k):
    t = 100.0 + 0.01 * k
    pos_ned = [0.005 * k, 0.2, -1.2]
    q_ned_frd = Rotation.from_euler("ZYX", [0.3 + 0.002 * k, 0.05, -0.04]).as_quat()
    alpha = 0.0 if k < 100 else min(math.pi / 2, (k - 100) / 100 * math.pi / 2)
    return t, pos_ned, q_ned_frd, alpha
"""
exec(FLIGHT)  # defines flight(k), the same function the publisher runs
PUBLISHER = FLIGHT + r"""
import sys, time, numpy as np, rclpy
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory
from morpho_msgs_py import convert
from morpho_msgs_py.qos import qos_for
rclpy.init()
node = rclpy.create_node("fake_flight")
pubs = {t: node.create_publisher(c, t, qos_for(t)) for t, c in (
    ("/morpho/odometry", Odometry), ("/morpho/fold/state", JointState),
    ("/morpho/trajectory/setpoint", MultiDOFJointTrajectory))}
deadline = time.monotonic() + 60
while any(p.get_subscription_count() < 2 for p in pubs.values()) and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)     # the recorder and the visualizer
for k in range(int(sys.argv[1])):
    t, p, q, a = flight(k)
    pubs["/morpho/odometry"].publish(convert.odometry_to_msg(convert.OdometryData(
        t, np.array(p), np.array(q), np.array([0.5, 0, 0]), np.zeros(3))))
    pubs["/morpho/fold/state"].publish(convert.fold_to_msg(t, a))
    pubs["/morpho/trajectory/setpoint"].publish(convert.trajectory_setpoint_to_msg(convert.TrajectorySetpoint(
        t, np.array(p) + [0.0, 0.0, -0.1], np.zeros(3), np.zeros(3), 0.3)))
    time.sleep(0.01)
time.sleep(0.5)
print("published", flush=True)
node.destroy_node(); rclpy.shutdown()
"""
ENU_FROM_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
FLU_FROM_FRD = np.diag([1.0, -1.0, -1.0])


def k_of(t: float) -> int:
    return int(round((t - 100.0) / 0.01))


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    import subprocess
    import time as _time

    from conftest import RosProbe
    from morpho_bringup.recorder import BagRecorder

    tmp = tmp_path_factory.mktemp("viz")
    probe = RosProbe("viz_bag_test")
    rec = BagRecorder(probe.node, tmp / "bag")
    logs = {}
    procs = []

    def start(args, name):
        logs[name] = tmp / f"{name}.log"
        with open(logs[name], "wb") as fh:
            procs.append(subprocess.Popen(args, stdout=fh, stderr=subprocess.STDOUT, cwd=REPO,
                                          start_new_session=True))
        return procs[-1]

    try:
        viz = start([sys.executable, "-m", "morpho_bringup.visualizer_node", "--ros-args",
                     "-p", f"world_file:={WORLD}", "-p", f"mission_file:={MISSION}"], "visualizer")
        assert probe.spin_until(lambda: rec.counts["/morpho/viz/world"].written >= 1
                                and rec.counts["/morpho/viz/path"].written >= 1 or viz.poll() is not None, 90.0), \
            logs["visualizer"].read_text()
        assert viz.poll() is None, logs["visualizer"].read_text()
        pub = start([sys.executable, "-c", PUBLISHER, str(N)], "publisher")
        deadline = _time.monotonic() + 120
        while pub.poll() is None and _time.monotonic() < deadline:
            probe.executor.spin_once(timeout_sec=0.01)
        probe.spin_for(1.5)                       # the last trail (1 Hz)
        assert pub.returncode == 0, logs["publisher"].read_text()
    finally:
        rec.close()
        probe.close()
        for p in procs:
            if p.poll() is None:
                p.send_signal(2)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
    assert viz.returncode == 0, logs["visualizer"].read_text()
    return tmp / "bag"


@pytest.fixture(scope="module")
def decoded(bag):
    """{topic: [(log_time_ns, decoded message)]} read with mcap + mcap-ros2-support (not rosbags)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = {}
    with open(next(bag.glob("*.mcap")), "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for schema, channel, message, msg in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append((message.log_time, msg))
    return out


def stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def quat_matrix(q) -> np.ndarray:
    return Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()


def expected_body_enu(k):
    _, p, q, _ = flight(k)
    R_ned_frd = Rotation.from_quat(q).as_matrix()
    return ENU_FROM_NED @ np.array(p), ENU_FROM_NED @ R_ned_frd @ FLU_FROM_FRD.T


def by_ns(array):
    return {(m.ns, m.id): m for m in array.markers}


def alpha_of_width(w):
    return brentq(lambda a: width_m(a, V) - w, 0.0, math.pi / 2)


def test_every_topic_is_in_the_bag(decoded):
    for topic in ("/morpho/viz/vehicle", "/morpho/viz/world", "/morpho/viz/path", "/morpho/viz/trail",
                  "/tf", "/tf_static", "/morpho/odometry", "/morpho/fold/state"):
        assert decoded.get(topic), topic
    assert len(decoded["/morpho/odometry"]) == N and len(decoded["/morpho/fold/state"]) == N
    assert len(decoded["/tf"]) == 2 * N and len(decoded["/tf_static"]) == 1
    assert len(decoded["/morpho/viz/world"]) == 1 and len(decoded["/morpho/viz/path"]) == 1
    assert len(decoded["/morpho/viz/vehicle"]) >= 20            # 10 Hz for 3 s


def test_latched_topics_are_transient_local_in_the_metadata(bag):
    import yaml

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    qos = {t["topic_metadata"]["name"]: str(t["topic_metadata"]["offered_qos_profiles"]).lower()
           for t in meta["topics_with_message_count"]}
    for topic in ("/morpho/viz/world", "/morpho/viz/path", "/tf_static"):
        assert "transient_local" in qos[topic] or "durability: 1" in qos[topic], (topic, qos[topic])
    for topic in ("/morpho/viz/vehicle", "/tf"):
        assert "volatile" in qos[topic] or "durability: 2" in qos[topic], (topic, qos[topic])


def test_vehicle_markers_follow_the_odometry_in_enu(decoded):
    hidden = 0
    for i, (_, msg) in enumerate(decoded["/morpho/viz/vehicle"]):
        m = by_ns(msg)
        assert all(x.header.frame_id == "map" for x in msg.markers)
        k = k_of(stamp(m[("body", 0)]))
        p, R = expected_body_enu(k)
        for key in (("body", 0), ("footprint", 0), ("arms", 0), ("arms", 1)):
            pose = m[key].pose
            assert [pose.position.x, pose.position.y, pose.position.z] == pytest.approx(p, abs=1e-9)
            assert quat_matrix(pose.orientation) == pytest.approx(R, abs=1e-9)
        sp = m[("setpoint", 0)].pose.position                   # 0.1 m above (NED z - 0.1)
        if m[("setpoint", 0)].scale.x == 0.0:
            # hidden until a setpoint has come (viz.VehicleMarkers): the publisher sends each
            # step's odometry before its setpoint, so the first picture may come without one
            hidden += 1
            assert hidden == i + 1, f"setpoint hidden again in vehicle message {i}"
            continue
        assert sp.z == pytest.approx(1.3, abs=1e-9)
    assert hidden <= 5, f"{hidden} vehicle pictures without the setpoint"   # a lost first setpoint or two


def test_footprint_and_rotors_at_the_recorded_alpha(decoded):
    folded, unfolded = 0, 0
    l = V.geometry.arm_length_m
    for _, msg in decoded["/morpho/viz/vehicle"]:
        m = by_ns(msg)
        k = k_of(stamp(m[("body", 0)]))
        pts = np.array([[q.x, q.y, q.z] for q in m[("footprint", 0)].points])
        assert pts[0] == pytest.approx(pts[-1])                       # closed
        w, length = np.ptp(pts[:, 1]), np.ptp(pts[:, 0])             # base_link FLU: y across
        a = alpha_of_width(w) if w < width_m(0.0, V) - 1e-9 else 0.0
        assert length == pytest.approx(length_m(a, V), abs=1e-9)
        # the fold angle drawn is the one flown at that sample (or the one next to it)
        assert abs(a - flight(k)[3]) <= math.pi / 200 + 2e-3, (k, a)
        if k < 95:
            unfolded += 1
            assert w == pytest.approx(0.447, abs=0.5e-3)
        if k > 205:
            folded += 1
            assert w == pytest.approx(0.1384, abs=1e-6)
        # rotor discs: 0-1 on one arm through the joint (2 l apart), 0-2 across the joint angle
        c = {i: np.array([m[("rotors", i)].pose.position.x, m[("rotors", i)].pose.position.y,
                          m[("rotors", i)].pose.position.z]) for i in range(4)}
        assert np.linalg.norm(c[0] - c[1]) == pytest.approx(2 * l, abs=1e-9)
        dz = V.geometry.rotor_z_lower_m - V.geometry.rotor_z_upper_m
        assert np.linalg.norm(c[0] - c[2]) == pytest.approx(math.hypot(2 * l * math.sin(math.pi / 4 - a / 2), dz),
                                                            abs=1e-6)
        assert m[("rotors", 0)].scale.x == pytest.approx(V.geometry.prop_diameter_m)
        # the arms in base_link (FLU): upper from rotor 1 to rotor 0 (front-right: y < 0), 30 mm up
        (r1, r0), (r3, r2) = ([np.array([q.x, q.y, q.z]) for q in m[("arms", i)].points] for i in (0, 1))
        A = math.pi / 4 - a / 2
        assert r0 == pytest.approx([l * math.cos(A), -l * math.sin(A), 0.030], abs=1e-9)
        assert r2 == pytest.approx([l * math.cos(A), l * math.sin(A), -0.015], abs=1e-9)
        assert r1 == pytest.approx(-r0 * [1, 1, -1]) and r3 == pytest.approx(-r2 * [1, 1, -1])
        assert f"width {1000 * w:.0f} mm" in m[("label", 0)].text
    assert unfolded >= 3 and folded >= 3


def _tfs(decoded, topic):
    out = []
    for _, msg in decoded[topic]:
        for tf in msg.transforms:
            tr, q = tf.transform.translation, tf.transform.rotation
            out.append((stamp(tf), tf.header.frame_id, tf.child_frame_id, np.array([tr.x, tr.y, tr.z]),
                        Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()))
    return out


def test_tf_chain_matches_the_odometry(decoded):
    static = {(p, c): (t, R) for _, p, c, t, R in _tfs(decoded, "/tf_static")}
    assert set(static) == {("map", "map_ned"), ("base_link", "base_link_frd"), ("fc", "imu_frd"),
                           ("upper_arm", "rotor_0"), ("upper_arm", "rotor_1"), ("lower_arm", "rotor_2"),
                           ("lower_arm", "rotor_3")}
    t_mn, R_mn = static[("map", "map_ned")]
    assert R_mn @ [1, 0, 0] == pytest.approx([0, 1, 0]) and R_mn @ [0, 0, 1] == pytest.approx([0, 0, -1])
    _, R_bf = static[("base_link", "base_link_frd")]
    odom = {round(stamp(m), 6): m for _, m in decoded["/morpho/odometry"]}
    n = 0
    for t, parent, child, tr, R in _tfs(decoded, "/tf"):
        if child != "base_link":
            continue
        assert parent == "map"
        o = odom[round(t, 6)].pose.pose                              # map_ned -> base_link_frd
        p_o = np.array([o.position.x, o.position.y, o.position.z])
        R_o = quat_matrix(o.orientation)
        # map -> map_ned -> base_link_frd -> base_link, composed from the bag's own messages
        assert R == pytest.approx(R_mn @ R_o @ R_bf.T, abs=1e-9)
        assert tr == pytest.approx(t_mn + R_mn @ p_o, abs=1e-9)
        p, R_exp = expected_body_enu(k_of(t))
        assert tr == pytest.approx(p, abs=1e-9) and R == pytest.approx(R_exp, abs=1e-9)
        n += 1
    assert n == N


def test_tf_of_the_arms_at_alpha(decoded):
    fold = {round(stamp(m), 6): m.position[0] for _, m in decoded["/morpho/fold/state"]}
    parts = {}
    for t, parent, child, tr, R in _tfs(decoded, "/tf"):
        if parent == "base_link":
            parts.setdefault(round(t, 6), {})[child] = (tr, R)
    assert len(parts) == N
    for t, frames in parts.items():
        a = fold[t]
        assert set(frames) == {"upper_arm", "lower_arm", "fc"}
        A = math.pi / 4 - a / 2
        yaw = {c: math.atan2(R[1, 0], R[0, 0]) for c, (_, R) in frames.items()}
        # FLU (z up): the upper arm points front-right (negative yaw), the lower front-left
        assert yaw["upper_arm"] == pytest.approx(-A, abs=1e-9)
        assert yaw["lower_arm"] == pytest.approx(A, abs=1e-9)
        assert yaw["fc"] == pytest.approx(-a / 2, abs=1e-9)         # eq. 18/22: FRD yaw +alpha/2
        assert frames["upper_arm"][0] == pytest.approx([0, 0, 0.030])   # upper rotor plane, above


def test_world_and_path_markers(decoded):
    from morpho_trajectory.mission import load_mission
    from morpho_trajectory.world import load_world

    world = load_world(WORLD)
    m = by_ns(decoded["/morpho/viz/world"][0][1])
    assert decoded["/morpho/viz/world"][0][1].markers[0].action == 3          # DELETEALL first
    walls = [m[("walls", i)] for i in range(len(world.obstacles))]
    assert ("walls", len(world.obstacles)) not in m
    for box, wall, i in zip(world.obstacles, walls, range(len(walls))):
        lo, hi = np.array(box.min_ned), np.array(box.max_ned)
        c_ned, s_ned = (lo + hi) / 2, hi - lo
        assert [wall.pose.position.x, wall.pose.position.y, wall.pose.position.z] == pytest.approx(
            ENU_FROM_NED @ c_ned)
        assert [wall.scale.x, wall.scale.y, wall.scale.z] == pytest.approx(np.abs(ENU_FROM_NED @ s_ned))
        assert m[("wall_names", i)].text == box.name
    # entrance_west spans east -2.5 .. 1.035, north 1.5 .. 1.7, 0 .. 3 m up
    w0 = walls[0]
    assert w0.pose.position.x - w0.scale.x / 2 == pytest.approx(-2.5)
    assert w0.pose.position.y + w0.scale.y / 2 == pytest.approx(1.7)
    assert w0.pose.position.z + w0.scale.z / 2 == pytest.approx(3.0)
    assert len(m[("bounds", 0)].points) == 24
    path = by_ns(decoded["/morpho/viz/path"][0][1])
    first = load_mission(MISSION).waypoints[0].pos_ned
    p0 = path[("path", 0)].points[0]
    assert [p0.x, p0.y, p0.z] == pytest.approx(ENU_FROM_NED @ np.array(first), abs=1e-6)
    assert len(path[("path", 0)].points) > 100 and len(path[("path_footprints", 0)].points) > 100


def test_trail_lies_on_the_flown_path(decoded):
    last = decoded["/morpho/viz/trail"][-1][1].markers[0]
    pts = np.array([[p.x, p.y, p.z] for p in last.points])
    assert len(pts) >= 20
    assert pts[:, 0] == pytest.approx(0.2) and pts[:, 2] == pytest.approx(1.2)   # east 0.2 m, 1.2 m up
    assert np.all(np.diff(pts[:, 1]) >= 0.02 - 1e-9)                          # north, trail_step_m apart


@pytest.mark.parametrize("param,value,expect", [
    ("world_file", "/nonexistent/world.yaml", "world_file"),
    ("rate_hz", "500.0", "rate_hz"),
])
def test_visualizer_refuses_bad_parameters(param, value, expect):
    import subprocess

    r = subprocess.run([sys.executable, "-m", "morpho_bringup.visualizer_node", "--ros-args", "-p",
                        f"{param}:={value}"], capture_output=True, text=True, timeout=60, cwd=REPO)
    assert r.returncode == 2, r.stdout + r.stderr
    assert expect in r.stderr and "[FATAL]" in r.stderr


def test_animate_reads_the_walls_back_from_the_bag(bag, tmp_path):
    """`morpho bag animate` without --world: the walls are the bag's own /morpho/viz/world."""
    from morpho_bringup.animate import walls_from_bag
    from morpho_trajectory.world import load_world

    world = load_world(WORLD)
    walls = walls_from_bag(bag)
    assert [name for name, _, _ in walls.boxes] == [b.name for b in world.obstacles]
    for (_, lo, hi), b in zip(walls.boxes, world.obstacles):
        assert lo == pytest.approx(b.min_ned) and hi == pytest.approx(b.max_ned)
    assert walls.bounds[0] == pytest.approx(world.bounds_min_ned)
    assert walls.bounds[1] == pytest.approx(world.bounds_max_ned)


def test_foxglove_layout_topics_and_frames_are_in_the_bag(decoded):
    """What the layout's 3D panel draws is in a recorded bag: its marker topics and frames."""
    import json

    layout = json.loads((REPO / "config" / "foxglove" / "morpho_layout.json").read_text())
    scene = layout["configById"]["3D!morpho"]
    for topic in scene["topics"]:
        assert decoded.get(topic), topic
    child = {tf.child_frame_id for topic in ("/tf", "/tf_static") for _, m in decoded[topic] for tf in m.transforms}
    for key in scene["transforms"]:
        frame = key.split(":", 1)[1]
        assert frame == scene["followTf"] or frame in child, frame


def test_visualizer_status_on_diagnostics(decoded, bag, capsys):
    # /diagnostics decoded by the third-party reader: the visualizer's own status, STALE
    # before the first odometry, OK while it flows, WARN once it stopped (the publisher ends
    # 1.5 s before the recording; odometry_stale_s is 1 s); `morpho bag metrics` reads it
    from morpho_bringup.bag_cli import main

    statuses = [st for _, msg in decoded["/diagnostics"] for st in msg.status if st.name == "visualizer"]
    levels = [st.level for st in statuses]
    assert levels[0] == 3 and 0 in levels
    assert 3 not in levels[levels.index(0):]          # never STALE again once drawing
    assert levels[-1] == 1 and "frozen" in statuses[-1].message
    assert main(["metrics", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "diagnostics visualizer" in out and "last WARN" in out
