"""`morpho bag metrics` on a run's bag gives the run's own metrics.json (the golden hover_a0
bag is a whole `morpho run` with the metrics.json the runner wrote), and `morpho bag plot`
draws the paper's figures from it."""
import json
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parent / "data"
RUNNER_ONLY = ("recorder", "mission", "controller", "setpoint_mode", "failure", "plots", "crash", "sim")


def _approx_equal(a, b, path="metrics"):
    if isinstance(a, dict):
        assert set(a) == set(b), f"{path}: keys {sorted(set(a) ^ set(b))} differ"
        for k in a:
            _approx_equal(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), f"{path}: {len(a)} vs {len(b)} items"
        for i, (x, y) in enumerate(zip(a, b)):
            _approx_equal(x, y, f"{path}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-12), path
    else:
        assert a == b, path


def test_bag_metrics_matches_the_runs_metrics_json(capsys):
    from morpho_bringup.bag_cli import main

    run = json.loads((DATA / "hover_a0" / "metrics.json").read_text())
    assert main(["metrics", str(DATA / "hover_a0" / "bag"), "--json"]) == 0
    from_bag = json.loads(capsys.readouterr().out)
    expected = {k: v for k, v in run.items() if k not in RUNNER_ONLY}
    _approx_equal(from_bag, expected)
    # and the recorder wrote every message it received during that run
    for topic, c in run["recorder"].items():
        assert c["received"] == c["written"], topic
        assert from_bag["topics"].get(topic, {"count": 0})["count"] == c["written"], topic


def test_bag_info_and_plot(capsys, tmp_path):
    from morpho_bringup.bag_cli import main

    assert main(["info", str(DATA / "fold_adaptive" / "bag")]) == 0
    out = capsys.readouterr().out
    assert "/morpho/wrench/setpoint" in out and "Hz" in out
    assert main(["plot", str(DATA / "fold_adaptive" / "bag"), "--out", str(tmp_path)]) == 0
    for name in ("timeseries.png", "xy.png", "error_histogram.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    assert main(["metrics", str(DATA / "fold_adaptive" / "bag")]) == 0
    assert "fold" in capsys.readouterr().out


def test_sample_times_are_the_header_stamps():
    """Rates and gaps are measured on the samples' stamps, read straight from the CDR bytes
    (the recorder's receive times move in /clock steps in simulation)."""
    from rosbags.highlevel import AnyReader

    from morpho_bringup.flight_data import load_flight

    bag = Path(__file__).resolve().parent / "data" / "hover_a0" / "bag"
    f = load_flight(bag)
    for topic in ("/mocap/pose", "/morpho/imu", "/morpho/wrench/setpoint"):
        with AnyReader([bag]) as r:
            conns = [c for c in r.connections if c.topic == topic]
            stamps = [r.deserialize(raw, c.msgtype).header.stamp for c, _, raw in r.messages(connections=conns)]
        expected = np.array([s.sec + s.nanosec * 1e-9 for s in stamps])
        np.testing.assert_allclose(f.sample_times(topic), expected, rtol=0, atol=1e-9)
        assert len(np.unique(f.sample_times(topic))) > 0.9 * len(expected) > 100


def test_flight_data_leaves_out_and_counts_non_finite_samples(tmp_path):
    """A fold state with NaN (a broken driver) is rejected as the nodes reject it, not read as
    a number: the series holds the finite samples, the topic counts the rejected one."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    from morpho_bringup.flight_data import load_flight

    ts = get_typestore(Stores.ROS2_JAZZY)
    JointState, Header, Time = (ts.types[t] for t in ("sensor_msgs/msg/JointState", "std_msgs/msg/Header",
                                                      "builtin_interfaces/msg/Time"))
    with Writer(tmp_path / "nan", version=8) as w:
        c = w.add_connection("/morpho/fold/state", "sensor_msgs/msg/JointState", typestore=ts)
        for k, alpha in enumerate((0.1, float("nan"), 0.3)):
            msg = JointState(header=Header(stamp=Time(sec=k, nanosec=0), frame_id="command_model"),
                             name=["fold_joint"], position=np.array([alpha]), velocity=np.array([0.0]),
                             effort=np.array([], dtype=float))
            w.write(c, (k + 1) * 1_000_000_000, ts.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
    f = load_flight(tmp_path / "nan")
    assert f.fold_state.values["alpha_rad"].tolist() == [0.1, 0.3] and f.fold_state.t.tolist() == [0.0, 2.0]
    info = f.topics["/morpho/fold/state"]
    assert info["count"] == 3 and info["rejected"] == 1 and info["stamp_t"].tolist() == [0.0, 1.0, 2.0]
