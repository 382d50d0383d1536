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


def test_morpho_run_strict_px4_sets_up_the_sim_and_the_bridge_as_the_bench(tmp_path):
    """`morpho run --strict-px4`: the sim node gets strict_px4 and the bench set-up of
    docs/first-flight.md as px4_params (which the sim node accepts), PX4 1.15 by default, and the
    bridge sends its vision ODOMETRY; without it the kind simulation stays as it was (no
    ODOMETRY, 1.13). --strict-px4 with --bench or with 1.13 is refused."""
    from morpho_bringup.runner import _validate, build_parser, build_specs
    from morpho_model.config import ConfigError

    from morpho_sim.sim_node import parse_param_overrides

    hover = str(REPO / "config" / "missions" / "hover.yaml")

    def specs(*extra):
        args = build_parser().parse_args(["--mission", hover, *extra])
        args.start_ned = None
        _validate(args)
        args.start_ned = (0.0, 0.0, 0.0)
        out = build_specs(args, tmp_path, REPO / "config", tmp_path / "mission.yaml", {"px4": 1, "onboard": 2})
        return args, {s.name: s for s in out}

    args, s = specs("--strict-px4")
    assert args.px4_version == "1.15"
    sim, bridge = s["sim"].overrides, s["px4_bridge"].overrides
    assert sim["strict_px4"] is True and sim["px4_version"] == "1.15"
    bench = dict(parse_param_overrides(sim["px4_params"]))
    assert bench["COM_PREARM_MODE"] == 2 and bench["EKF2_HGT_REF"] == 3 and bench["EKF2_MAG_TYPE"] == 5
    file_params = yaml.safe_load((REPO / "config" / "params" / "sim.yaml").read_text())["/**"]["ros__parameters"]
    out = int(file_params["fold_servo_output"])
    dis = f"PWM_MAIN_DIS{out}" if out <= 8 else f"PWM_AUX_DIS{out - 8}"
    assert bench[dis] == pytest.approx(file_params["fold_pwm_at_alpha_min_us"])
    assert bench["EKF2_EV_DELAY"] == pytest.approx(1000.0 * file_params["mocap_latency_s"])
    assert "odometry_rate_hz" not in bridge                 # the bridge's own 50 Hz
    # every name is one the strict stand-in has
    from morpho_model.vehicle import load_vehicle
    from morpho_sim.px4_sitl import Px4Sitl, SitlConfig
    Px4Sitl(load_vehicle(), SitlConfig(strict=True, px4_version="1.15", param_overrides=tuple(bench.items())))

    args, s = specs()
    assert args.px4_version == "1.13" and s["sim"].overrides["strict_px4"] is False
    assert "px4_params" not in s["sim"].overrides and s["px4_bridge"].overrides["odometry_rate_hz"] == 0.0

    for extra in (("--strict-px4", "--bench"), ("--strict-px4", "--px4-version", "1.13")):
        with pytest.raises(ConfigError):
            specs(*extra)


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
