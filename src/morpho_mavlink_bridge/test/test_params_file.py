"""config/params/px4_bridge.yaml lists every parameter of the node, at its default, and loads."""
import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.ros
REPO = Path(__file__).resolve().parents[3]

SCRIPT = r"""
import json, sys, rclpy
rclpy.init(args=sys.argv)
from morpho_mavlink_bridge.px4_bridge_node import Px4BridgeNode
node = Px4BridgeNode()
names = [n for n in node._parameters if n not in ("use_sim_time", "start_type_description_service")]
print("PARAMS " + json.dumps({n: node.get_parameter(n).value for n in names}), flush=True)
node.on_shutdown(); node.destroy_node(); rclpy.shutdown()
"""


def test_params_file_matches_the_node():
    path = REPO / "config" / "params" / "px4_bridge.yaml"
    data = yaml.safe_load(path.read_text())
    file_params = data["/**"]["ros__parameters"]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = subprocess.run([sys.executable, "-c", SCRIPT, "--ros-args", "--params-file", str(path),
                          "-p", f"fcu_url:=udpin:127.0.0.1:{port}"],
                         capture_output=True, text=True, timeout=60)
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("PARAMS ")]
    assert line, out.stdout + out.stderr
    declared = json.loads(line[0][len("PARAMS "):])
    assert set(file_params) == set(declared)
    for name, value in file_params.items():
        if name == "fcu_url":
            continue
        assert declared[name] == pytest.approx(value, rel=1e-6) if isinstance(value, float) else declared[name] == value, name


def test_every_parameter_is_documented():
    doc = (REPO / "docs" / "px4_bridge.md").read_text()
    section = doc[doc.index("## `px4_bridge` parameters"):doc.index("## `sim` parameters")]
    data = yaml.safe_load((REPO / "config" / "params" / "px4_bridge.yaml").read_text())
    missing = [n for n in data["/**"]["ros__parameters"] if f"`{n}`" not in section]
    assert missing == []
