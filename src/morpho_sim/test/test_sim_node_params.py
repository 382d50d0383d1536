"""config/params/sim.yaml lists every parameter of the sim node, at its default, and loads."""
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from morpho_sim.mavlink_link import free_udp_port

pytestmark = pytest.mark.ros
REPO = Path(__file__).resolve().parents[3]

SCRIPT = r"""
import json, sys, rclpy
rclpy.init(args=sys.argv)
from morpho_sim.sim_node import SimNode
node = SimNode()
names = [n for n in node._parameters if n not in ("use_sim_time", "start_type_description_service")]
print("PARAMS " + json.dumps({n: node.get_parameter(n).value for n in names}), flush=True)
node.on_shutdown(); node.destroy_node(); rclpy.shutdown()
"""


def test_params_file_matches_the_node():
    path = REPO / "config" / "params" / "sim.yaml"
    file_params = yaml.safe_load(path.read_text())["/**"]["ros__parameters"]
    out = subprocess.run([sys.executable, "-c", SCRIPT, "--ros-args", "--params-file", str(path),
                          "-p", f"listen_port:={free_udp_port()}"], capture_output=True, text=True, timeout=60)
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("PARAMS ")]
    assert line, out.stdout + out.stderr
    declared = json.loads(line[0][len("PARAMS "):])
    assert set(file_params) == set(declared)
    for name, value in file_params.items():
        if name == "listen_port":
            continue
        if isinstance(value, float):
            assert declared[name] == pytest.approx(value, rel=1e-4), name
        else:
            assert declared[name] == value, name


def test_every_parameter_is_documented():
    doc = (REPO / "docs" / "px4_bridge.md").read_text()
    section = doc[doc.index("## `sim` parameters"):doc.index("## Bench setup")]
    link_doc = (REPO / "docs" / "serial-link.md").read_text()      # the link model's own parameters
    section += link_doc[link_doc.index("## `sim` parameters"):]
    strict_doc = (REPO / "docs" / "strict-px4.md").read_text()    # the strict stand-in's own
    section += strict_doc[strict_doc.index("## `sim` parameters"):strict_doc.index("## Parameters")]
    names = yaml.safe_load((REPO / "config" / "params" / "sim.yaml").read_text())["/**"]["ros__parameters"]
    missing = [n for n in names if f"`{n}`" not in section
               and not (n.startswith("fold_") and "`fold_*`" in section)]
    assert missing == []


def test_a_bad_link_spec_stops_the_node_naming_the_parameter():
    out = subprocess.run([sys.executable, "-c", SCRIPT, "--ros-args", "-p", f"listen_port:={free_udp_port()}",
                          "-p", "link:=serial:921601"], capture_output=True, text=True, timeout=60)
    assert out.returncode != 0
    assert "link" in out.stderr and "921601" in out.stderr and "not one PX4 opens" in out.stderr


def test_the_serial_link_is_taken():
    out = subprocess.run([sys.executable, "-c", SCRIPT, "--ros-args", "-p", f"listen_port:={free_udp_port()}",
                          "-p", "link:=serial:921600"], capture_output=True, text=True, timeout=60)
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("PARAMS ")]
    assert line, out.stdout + out.stderr
    assert json.loads(line[0][len("PARAMS "):])["link"] == "serial:921600"
    assert "serial:921600 (UART model)" in out.stderr


def test_strict_px4_is_taken_and_refused_with_px4_113_naming_the_parameter():
    out = subprocess.run([sys.executable, "-c", SCRIPT, "--ros-args", "-p", f"listen_port:={free_udp_port()}",
                          "-p", "strict_px4:=true", "-p", "px4_version:='1.15'"],
                         capture_output=True, text=True, timeout=60)
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("PARAMS ")]
    assert line, out.stdout + out.stderr
    assert json.loads(line[0][len("PARAMS "):])["strict_px4"] is True
    assert "simulated PX4 1.15 (strict)" in out.stderr
    out = subprocess.run([sys.executable, "-c", SCRIPT, "--ros-args", "-p", f"listen_port:={free_udp_port()}",
                          "-p", "strict_px4:=true", "-p", "px4_version:='1.13'"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode != 0
    assert "strict_px4" in out.stderr and "1.14, 1.15 or 1.16" in out.stderr


def test_px4_params_are_applied_and_bad_ones_stop_the_node_naming_the_parameter():
    script = SCRIPT.replace('print("PARAMS "', 'print("PX4 " + json.dumps([float(node.sitl.params[n]) for n in '
                            '("COM_PREARM_MODE", "PWM_AUX_DIS1")]), flush=True)\nprint("PARAMS "')
    out = subprocess.run([sys.executable, "-c", script, "--ros-args", "-p", f"listen_port:={free_udp_port()}",
                          "-p", "px4_version:='1.15'", "-p", "strict_px4:=true",
                          "-p", "px4_params:='COM_PREARM_MODE=2; PWM_AUX_DIS1=1000'"],
                         capture_output=True, text=True, timeout=60)
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("PX4 ")]
    assert line, out.stdout + out.stderr
    assert json.loads(line[0][4:]) == [2.0, 1000.0]          # PX4's defaults are 0 and 900
    out = subprocess.run([sys.executable, "-c", SCRIPT, "--ros-args", "-p", f"listen_port:={free_udp_port()}",
                          "-p", "px4_version:='1.15'", "-p", "px4_params:='COM_OF_LOSS_T=0.8; NO_SUCH_PARAM=1'"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode != 0
    assert "px4_params" in out.stderr and "NO_SUCH_PARAM" in out.stderr
    out = subprocess.run([sys.executable, "-c", SCRIPT, "--ros-args", "-p", f"listen_port:={free_udp_port()}",
                          "-p", "px4_params:='COM_OF_LOSS_T'"], capture_output=True, text=True, timeout=60)
    assert out.returncode != 0 and "px4_params" in out.stderr and "NAME=NUMBER" in out.stderr
