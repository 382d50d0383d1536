"""Recorder options: sqlite3 storage, topic selection by exact name and by pattern, zstd MCAP
chunks, offered QoS in metadata.yaml; golden bags open in third-party MCAP readers."""
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parent / "data"
N = 40


def _publish_and_record(tmp_path, **recorder_kwargs):
    """Publish N messages on four topics from a second node and record them."""
    from conftest import RosProbe
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from morpho_bringup.recorder import BagRecorder
    from morpho_msgs_py import convert
    from morpho_msgs_py.diagnostics import status_msg
    from morpho_msgs_py.qos import qos_for

    probe = RosProbe("bag_recorder_test")
    rec = BagRecorder(probe.node, tmp_path / "bag", **recorder_kwargs)
    pub_node = probe.rclpy.create_node("bag_recorder_test_pub", context=probe.context)
    probe.executor.add_node(pub_node)
    pubs = {
        "/morpho/odometry": pub_node.create_publisher(Odometry, "/morpho/odometry", qos_for("/morpho/odometry")),
        "/morpho/fold/state": pub_node.create_publisher(JointState, "/morpho/fold/state", qos_for("/morpho/fold/state")),
        "/morpho/px4/status": pub_node.create_publisher(DiagnosticArray, "/morpho/px4/status",
                                                         qos_for("/morpho/px4/status")),
        "/other/chatter": pub_node.create_publisher(String, "/other/chatter", 10),
    }
    try:
        wanted = [t for t in pubs if rec.wants(t)]
        assert probe.spin_until(lambda: all(pubs[t].get_subscription_count() > 0 for t in wanted), 30.0)
        for k in range(N):
            t = 10.0 + 0.01 * k
            pubs["/morpho/odometry"].publish(convert.odometry_to_msg(convert.OdometryData(
                t, np.array([k * 0.01, 0.0, -1.0]), np.array([0, 0, 0, 1.0]), np.zeros(3), np.zeros(3))))
            pubs["/morpho/fold/state"].publish(convert.fold_to_msg(t, 0.01 * k))
            pubs["/morpho/px4/status"].publish(status_msg(t, "px4_bridge", "ok", "x", {"armed": "true"}))
            pubs["/other/chatter"].publish(String(data=f"m{k}"))
            probe.spin_for(0.004)
        probe.spin_until(lambda: all(rec.counts[t].received >= N for t in wanted if t in rec.counts), 10.0)
    finally:
        counts = rec.close()
        pub_node.destroy_node()
        probe.close()
    return tmp_path / "bag", counts


@pytest.mark.ros
def test_sqlite3_storage_and_patterns(tmp_path):
    bag, counts = _publish_and_record(tmp_path, storage="sqlite3",
                                      patterns=("/morpho/odometry", "/morpho/fold/*"))
    assert sorted(counts) == ["/morpho/fold/measured", "/morpho/fold/setpoint", "/morpho/fold/state",
                              "/morpho/odometry"]
    for t in ("/morpho/odometry", "/morpho/fold/state"):
        assert counts[t].received == counts[t].written == N
    assert counts["/morpho/fold/setpoint"].received == 0     # subscribed up front, nobody published
    assert counts["/morpho/fold/measured"].received == 0
    assert (bag / "metadata.yaml").is_file() and list(bag.glob("*.db3"))
    from morpho_bringup.replay import read_topics

    msgs = read_topics(bag, ["/morpho/odometry", "/morpho/fold/state", "/morpho/px4/status"])
    assert len(msgs["/morpho/odometry"]) == N and len(msgs["/morpho/fold/state"]) == N
    assert msgs["/morpho/px4/status"] == []                  # not selected
    assert [round(m.stamp, 3) for m in msgs["/morpho/odometry"]] == [round(10.0 + 0.01 * k, 3) for k in range(N)]


@pytest.mark.ros
def test_compressed_mcap_with_qos_and_a_pattern_for_other_topics(tmp_path):
    bag, counts = _publish_and_record(tmp_path, compress=True, patterns=("/morpho/px4/*", "/other/*"))
    assert counts["/morpho/px4/status"].written == N
    assert counts["/other/chatter"].written == N             # not in the contract: found by discovery
    assert "/morpho/odometry" not in counts
    import yaml

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
           for t in meta["topics_with_message_count"]}
    assert "transient_local" in str(qos["/morpho/px4/status"]).lower() or "durability: 1" in str(qos["/morpho/px4/status"])
    _third_party_read(next(bag.glob("*.mcap")), expect_compression="zstd")


def test_bad_recorder_options(tmp_path):
    pytest.importorskip("rclpy")
    from morpho_bringup.recorder import BagRecorder

    with pytest.raises(ValueError, match="storage"):
        BagRecorder(None, tmp_path / "a", storage="rosbag1")
    with pytest.raises(ValueError, match="compress"):
        BagRecorder(None, tmp_path / "b", storage="sqlite3", compress=True)


def _third_party_read(path: Path, expect_compression=None) -> dict:
    """Decode every message with the mcap + mcap-ros2-support readers (not rosbags)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    seen = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        if expect_compression:
            chunks = reader.get_summary().chunk_indexes
            assert chunks and all(c.compression == expect_compression for c in chunks)
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
    return seen


@pytest.mark.parametrize("name", ["hover_a0", "fold_allocation"])
def test_golden_bags_open_in_third_party_readers(name):
    bag = DATA / name / "bag"
    assert (bag / "metadata.yaml").is_file()
    seen = _third_party_read(next(bag.glob("*.mcap")), expect_compression="zstd")
    import yaml

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert seen == {t: n for t, n in counts.items() if n}
    for t in ("/mocap/pose", "/morpho/odometry", "/morpho/imu", "/morpho/wrench/setpoint",
              "/morpho/attitude/setpoint", "/morpho/trajectory/setpoint", "/morpho/fold/state"):
        assert seen.get(t, 0) > 0, t


@pytest.mark.ros
def test_best_effort_publishers_are_recorded(tmp_path):
    """A mocap driver publishes best effort (vrpn_mocap's sensor-data QoS): a reliable
    subscription would match nothing. The recorder matches the offered reliability as
    `ros2 bag record` does: on a contract topic it subscribed reliably up front (it
    re-subscribes), and on a topic it discovers."""
    from conftest import RosProbe
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    import yaml

    from morpho_bringup.recorder import BagRecorder
    from morpho_msgs_py import convert

    probe = RosProbe("bag_recorder_be")
    rec = BagRecorder(probe.node, tmp_path / "bag", transforms=False)
    pub_node = probe.rclpy.create_node("bag_recorder_be_pub", context=probe.context)
    probe.executor.add_node(pub_node)
    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    topics = ("/mocap/pose", "/mocap/rigid_body_1/pose")
    pubs = [pub_node.create_publisher(PoseStamped, t, best_effort) for t in topics]
    try:
        # a reliable reader never matches a best-effort writer: this waits for the re-subscription
        assert probe.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs), 30.0), \
            {t: p.get_subscription_count() for t, p in zip(topics, pubs)}
        for k in range(N):
            for p in pubs:
                p.publish(convert.pose_to_msg(1.0 + 0.01 * k, [k * 0.01, 0.0, 1.0], [0, 0, 0, 1.0], "mocap"))
            probe.spin_for(0.004)
        probe.spin_until(lambda: all(rec.counts[t].received >= N for t in topics), 5.0)
    finally:
        counts = rec.close()
        pub_node.destroy_node()
        probe.close()
    for t in topics:
        # best effort may drop a sample under load; none is what a reliable subscription gets
        assert counts[t].written >= N - 2, (t, counts[t])
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    qos = {x["topic_metadata"]["name"]: str(x["topic_metadata"]["offered_qos_profiles"]).lower()
           for x in meta["topics_with_message_count"]}
    assert "best_effort" in qos["/mocap/rigid_body_1/pose"] or "reliability: 2" in qos["/mocap/rigid_body_1/pose"]


def test_adapted_qos_follows_the_publishers():
    pytest.importorskip("rclpy")
    from rclpy.qos import DurabilityPolicy as D, QoSProfile, ReliabilityPolicy as R

    from morpho_bringup.recorder import RECORD_QOS, adapted_qos, compatible

    rel_tl = QoSProfile(depth=1, reliability=R.RELIABLE, durability=D.TRANSIENT_LOCAL)
    be_vol = QoSProfile(depth=1, reliability=R.BEST_EFFORT, durability=D.VOLATILE)
    assert adapted_qos([], RECORD_QOS) is RECORD_QOS
    q = adapted_qos([rel_tl], RECORD_QOS)
    assert (q.reliability, q.durability) == (R.RELIABLE, D.TRANSIENT_LOCAL)
    q = adapted_qos([rel_tl, be_vol], RECORD_QOS)                  # one of each: what matches both
    assert (q.reliability, q.durability) == (R.BEST_EFFORT, D.VOLATILE)
    assert compatible(q, rel_tl) and compatible(q, be_vol)
    assert not compatible(RECORD_QOS, be_vol) and not compatible(rel_tl, be_vol)


def test_transforms_are_made_up_unless_a_real_tf_can_be_recorded(tmp_path):
    """With patterns matching /tf but no tf2_msgs Python package (a wheel install), the
    recorder still writes its own /tf; a topic whose message class is missing is skipped."""
    pytest.importorskip("rclpy")
    from conftest import RosProbe

    from morpho_bringup.recorder import BagRecorder, _importable

    assert _importable("nav_msgs/msg/Odometry") and not _importable("no_such_msgs/msg/X")
    probe = RosProbe("bag_recorder_tf")
    try:
        rec = BagRecorder(probe.node, tmp_path / "bag", patterns=("*",))
        try:
            has_tf2 = _importable("tf2_msgs/msg/TFMessage")
            assert (rec.tf is None) == has_tf2
            if not has_tf2:
                assert rec.connections["/tf"] is None and "/tf" not in rec.counts
        finally:
            rec.close()
    finally:
        probe.close()
