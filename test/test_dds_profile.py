"""The stack's Fast DDS profile (config/dds/fastdds_profiles.xml): what it sets, who gets it,
and that Fast DDS applies it (reliable samples acknowledged within one heartbeat, 20 ms,
instead of Fast DDS's 3 s default)."""
import json
import os
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from argparse import Namespace
from pathlib import Path

import pytest

from morpho_bringup import dds_profile

REPO = Path(__file__).resolve().parents[1]
NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def _heartbeat_s(path: Path) -> float:
    root = ET.parse(path).getroot()
    (writer,) = [w for w in root.iterfind("f:profiles/f:data_writer", NS) if w.get("is_default_profile") == "true"]
    hb = writer.find("f:times/f:heartbeatPeriod", NS)
    return int(hb.find("f:sec", NS).text) + int(hb.find("f:nanosec", NS).text) * 1e-9


def test_shipped_profile_is_a_default_writer_profile_with_a_short_heartbeat():
    path = dds_profile.profile_path()
    assert path == (REPO / "config" / "dds" / "fastdds_profiles.xml").resolve()
    # shorter than the stack's shortest timeout (0.1 s), so a repair fits inside it
    assert 0 < _heartbeat_s(path) <= 0.05
    # nothing but writer timing: transports, discovery and QoS stay the nodes' and ROS's
    root = ET.parse(path).getroot()
    assert [child.tag.split("}")[1] for child in root.find("f:profiles", NS)] == ["data_writer"]


def test_the_user_profile_wins_and_ours_fills_in(tmp_path):
    ours = str(dds_profile.profile_path())
    assert dds_profile.with_profile({})[dds_profile.ENV_VAR] == ours
    for var in dds_profile.USER_VARS:
        env = dds_profile.with_profile({var: "/my/profile.xml"})
        assert env[var] == "/my/profile.xml" and set(env) == {var}
    # a config directory of the user's own: its profile when it has one, else the shipped one
    assert dds_profile.with_profile({}, tmp_path)[dds_profile.ENV_VAR] == ours
    (tmp_path / "dds").mkdir()
    (tmp_path / "dds" / "fastdds_profiles.xml").write_text((REPO / "config/dds/fastdds_profiles.xml").read_text())
    assert dds_profile.with_profile({}, tmp_path)[dds_profile.ENV_VAR] == str((tmp_path / "dds/fastdds_profiles.xml").resolve())


def test_missing_profile_names_where_it_looked(tmp_path, monkeypatch):
    monkeypatch.setattr(dds_profile, "PROFILE", "dds/nope.xml")
    with pytest.raises(FileNotFoundError, match="nope.xml"):
        dds_profile.profile_path(tmp_path)


def test_runner_gives_its_nodes_and_itself_the_profile(tmp_path, monkeypatch):
    from morpho_bringup.runner import Runner

    env_copy = {k: v for k, v in os.environ.items() if k not in dds_profile.USER_VARS}
    monkeypatch.setattr(os, "environ", env_copy)
    r = object.__new__(Runner)
    r.args, r.cfg, r.run_dir, r.split = Namespace(bench=False), REPO / "config", tmp_path, None
    env = r.make_env()
    assert env[dds_profile.ENV_VAR] == str(dds_profile.profile_path())
    assert os.environ[dds_profile.ENV_VAR] == env[dds_profile.ENV_VAR]   # the runner's own rclpy


PROBE = textwrap.dedent(r"""
    import json, sys, time
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Header

    rclpy.init()
    node = rclpy.create_node("dds_profile_probe_" + sys.argv[1])
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    if sys.argv[1] == "sub":
        node.create_subscription(Header, "/dds_profile_probe", lambda m: None, qos)
        end = time.monotonic() + 60
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        sys.exit(0)
    pub = node.create_publisher(Header, "/dds_profile_probe", qos)
    end = time.monotonic() + 30
    while pub.get_subscription_count() == 0 and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(0.5)
    acked = []
    for _ in range(int(sys.argv[2])):
        pub.publish(Header(frame_id="probe"))
        acked.append(pub.wait_for_all_acked(Duration(seconds=float(sys.argv[3]))))
        time.sleep(0.02)
    print(json.dumps({"matched": pub.get_subscription_count(), "acked": acked}))
""")


def _acks(tmp_path, profile_file: str, n: int, wait_s: float) -> list[bool]:
    from conftest import fresh_domain_env

    script = tmp_path / "probe.py"
    script.write_text(PROBE)
    env = {k: v for k, v in fresh_domain_env().items() if k not in dds_profile.USER_VARS}
    env[dds_profile.ENV_VAR] = profile_file
    sub = subprocess.Popen([sys.executable, str(script), "sub"], env=env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        out = subprocess.run([sys.executable, str(script), "pub", str(n), str(wait_s)], env=env,
                             capture_output=True, text=True, timeout=120)
    finally:
        sub.kill()
        sub.wait(timeout=10)
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["matched"] == 1
    return result["acked"]


@pytest.mark.ros
def test_fast_dds_applies_the_profile(tmp_path):
    """With the profile every sample is acknowledged within 1 s (heartbeat 20 ms); with Fast
    DDS's defaults (an XML without the writer profile: heartbeat 3 s) some are not, which
    shows that the profile, not luck, makes the difference."""
    ours = _acks(tmp_path, str(dds_profile.profile_path()), 20, 1.0)
    assert all(ours), f"{ours.count(False)} of {len(ours)} samples not acknowledged within 1 s"
    bare = tmp_path / "bare.xml"
    bare.write_text('<?xml version="1.0" encoding="UTF-8"?>\n<dds xmlns="http://www.eprosima.com/XMLSchemas/'
                    'fastRTPS_Profiles"><profiles><data_writer profile_name="unused"/></profiles></dds>\n')
    default = _acks(tmp_path, str(bare), 20, 0.3)
    assert not all(default), "Fast DDS defaults acknowledged every sample within 0.3 s: is the 3 s heartbeat gone?"

