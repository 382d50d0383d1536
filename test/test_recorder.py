"""The recorder writes every published message, readable by rosbags and by third-party MCAP
readers; flight data and metrics come back out of the bag."""
import json
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.ros

N = 150
PUBLISHER = r"""
import sys, time, numpy as np, rclpy
from nav_msgs.msg import Odometry
from trajectory_msgs.msg import MultiDOFJointTrajectory
from sensor_msgs.msg import JointState
from morpho_msgs_py import convert
from morpho_msgs_py.qos import qos_for
N = int(sys.argv[1])
rclpy.init()
node = rclpy.create_node("fake_flight")
pubs = {t: node.create_publisher(c, t, qos_for(t)) for t, c in (
    ("/morpho/odometry", Odometry), ("/morpho/trajectory/setpoint", MultiDOFJointTrajectory),
    ("/morpho/fold/state", JointState))}
deadline = time.monotonic() + 40
while any(p.get_subscription_count() == 0 for p in pubs.values()) and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
for k in range(N):
    t = 100.0 + k * 0.01
    des = np.array([0.5 * t - 50.0, 0.0, -1.2])
    act = des + np.array([0.03, -0.04, 0.01])
    pubs["/morpho/odometry"].publish(convert.odometry_to_msg(convert.OdometryData(t, act, np.array([0, 0, 0, 1.0]), np.array([0.5, 0, 0]), np.zeros(3))))
    pubs["/morpho/trajectory/setpoint"].publish(convert.trajectory_setpoint_to_msg(convert.TrajectorySetpoint(t, des, np.array([0.5, 0, 0]), np.zeros(3), 0.0)))
    pubs["/morpho/fold/state"].publish(convert.fold_to_msg(t, min(1.5, max(0.0, (k - 50) * 0.03))))
    time.sleep(0.004)
time.sleep(1.0)
print("published", N, flush=True)
node.destroy_node(); rclpy.shutdown()
"""


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    import subprocess
    import time as _time

    from conftest import RosProbe  # root conftest (rootdir on sys.path under importlib mode)
    from morpho_bringup.recorder import BagRecorder

    tmp = tmp_path_factory.mktemp("rec")
    probe = RosProbe("recorder_test")
    rec = BagRecorder(probe.node, tmp / "bag")
    proc = subprocess.Popen([sys.executable, "-c", PUBLISHER, str(N)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)
    try:
        deadline = _time.monotonic() + 90
        while proc.poll() is None and _time.monotonic() < deadline:
            probe.executor.spin_once(timeout_sec=0.01)
        probe.spin_for(0.5)
        out = proc.stdout.read().decode()
        assert proc.returncode == 0, out
    finally:
        if proc.poll() is None:
            proc.kill()
        counts = rec.close()
        probe.close()
    return tmp / "bag", counts


def test_every_published_message_is_written(recorded):
    _, counts = recorded
    for topic in ("/morpho/odometry", "/morpho/trajectory/setpoint", "/morpho/fold/state"):
        assert counts[topic].received == N, (topic, counts[topic])
        assert counts[topic].written == N


def test_bag_layout_and_third_party_mcap_reader(recorded):
    bag, _ = recorded
    assert (bag / "metadata.yaml").is_file()
    mcaps = list(bag.glob("*.mcap"))
    assert len(mcaps) == 1
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    seen = {}
    with open(mcaps[0], "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
            assert schema.name in ("nav_msgs/msg/Odometry", "trajectory_msgs/msg/MultiDOFJointTrajectory",
                                   "sensor_msgs/msg/JointState", "tf2_msgs/msg/TFMessage")
            if channel.topic == "/morpho/odometry":
                assert decoded.header.frame_id == "map_ned"
    # the recorder's transforms: one /tf per odometry and per fold-state sample, /tf_static once
    assert seen == {"/morpho/odometry": N, "/morpho/trajectory/setpoint": N, "/morpho/fold/state": N,
                    "/tf": 2 * N, "/tf_static": 1}


def test_flight_data_and_metrics_from_the_bag(recorded, capsys):
    bag, _ = recorded
    from morpho_bringup.bag_cli import main as bag_main
    from morpho_bringup.flight_data import load_flight
    from morpho_bringup.metrics import compute_metrics

    f = load_flight(bag)
    assert len(f.odometry) == N and len(f.trajectory) == N
    m = compute_metrics(f)
    assert m["tracking"]["rmse_xy_m"] == pytest.approx(0.05, abs=1e-3)
    assert m["tracking"]["rmse_z_m"] == pytest.approx(0.01, abs=1e-3)
    assert m["tracking"]["frac_within_0_1m"] == 1.0
    ev = m["fold_events"]
    assert len(ev) == 1 and ev[0]["alpha_to"] == pytest.approx(1.5)
    assert bag_main(["metrics", str(bag), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["tracking"] == m["tracking"]
    assert bag_main(["info", str(bag)]) == 0
    assert "/morpho/odometry" in capsys.readouterr().out


def test_bag_cli_errors(tmp_path, capsys):
    from morpho_bringup.bag_cli import main as bag_main

    assert bag_main(["info", str(tmp_path / "missing")]) == 2
    assert "does not exist" in capsys.readouterr().err
    (tmp_path / "junk").mkdir()
    assert bag_main(["info", str(tmp_path / "junk")]) == 2
