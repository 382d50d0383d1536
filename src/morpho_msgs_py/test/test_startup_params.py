"""Parameter overrides that rclpy itself refuses inside a node's constructor (issue 26, item 7).

``use_sim_time:=maybe`` (checked in ``Node.__init__``), a topic name rclpy rejects, a QoS
override rclpy cannot map (``reliability:=sometimes``) or that rcl fails on (``depth:=-1``,
``reliability:=unknown``): each used to end in a Python traceback and exit 1. Started here
as ``ros2 run`` starts them, the console scripts in the venv's bin with ``--ros-args``, each
must exit 2 with exactly one line naming the node, the parameter and the value.

The pure part: :func:`topic_name_problem` is held against rclpy's own validators
(validate_topic_name, expand_topic_name, validate_full_topic_name).
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

from morpho_msgs_py.param_spec import ParameterError, check_value, topic_name_problem

BIN = Path(sys.prefix) / "bin"
QOS = "qos_overrides./mocap/pose.subscription."

# (console script, argument after --ros-args or a params-file body, node, parameter, value shown)
CASES = [
    ("state_estimator", ["-p", "use_sim_time:=maybe"], "state_estimator", "use_sim_time", "'maybe'"),
    ("px4_bridge", ["-p", "use_sim_time:=maybe"], "px4_bridge", "use_sim_time", "'maybe'"),
    ("position_controller", ["-p", "use_sim_time:=1"], "position_controller", "use_sim_time", "= 1:"),
    ("state_estimator", ["-p", "mocap_topic:=bad topic!"], "state_estimator", "mocap_topic", "'bad topic!'"),
    ("state_estimator", ["-p", "mocap_upper_arm_topic:=/upper/9"], "state_estimator", "mocap_upper_arm_topic",
     "'/upper/9'"),
    ("sim", ["-p", "mocap_topic:=/mocap//pose"], "sim", "mocap_topic", "'/mocap//pose'"),
    ("state_estimator", 'mocap_topic: ""', "state_estimator", "mocap_topic", "''"),
    ("state_estimator", ["-p", QOS + "reliability:=sometimes"], "state_estimator", QOS + "reliability",
     "'sometimes'"),
    ("state_estimator", ["-p", QOS + "reliability:=unknown"], "state_estimator", QOS + "reliability", "'unknown'"),
    ("state_estimator", ["-p", QOS + "depth:=-1"], "state_estimator", QOS + "depth", "= -1:"),
    ("state_estimator", ["-p", QOS + "depth:=0"], "state_estimator", QOS + "depth", "= 0:"),
    ("state_estimator", ["-p", QOS + "depth:=deep"], "state_estimator", QOS + "depth", "'deep'"),
]


@pytest.mark.ros
@pytest.mark.parametrize("script,args,node,param,shown", CASES,
                         ids=[f"{c[0]}:{c[1] if isinstance(c[1], str) else c[1][1]}" for c in CASES])
def test_override_refused_by_rclpy_is_one_line_and_exit_2(processes, tmp_path, script, args, node, param, shown):
    if isinstance(args, str):                       # a params file (an empty string cannot be given by -p)
        params = tmp_path / "params.yaml"
        params.write_text(f"/**:\n  ros__parameters:\n    {args}\n")
        args = ["--params-file", str(params)]
    proc = processes.start([str(BIN / script), "--ros-args", *args], "node")
    try:
        rc = proc.wait(timeout=30)
    except subprocess.TimeoutExpired:               # still running: the override was accepted
        rc = None
    log = processes.log_text(proc)
    lines = [line for line in log.splitlines() if line.strip()]
    assert rc == 2, log
    assert len(lines) == 1 and lines[0].startswith(f"[FATAL] {node}: parameter '{param}'"), log
    assert shown in lines[0], log
    assert "Traceback" not in log


# --------------------------------------------------------------------------- topic names, pure

def _rclpy_problem(name: str, node: str, namespace: str) -> str | None:
    """What rclpy's create_subscription would say of ``name`` (Node._validate_topic_or_service_name)."""
    from rclpy.expand_topic_name import expand_topic_name
    from rclpy.validate_full_topic_name import validate_full_topic_name
    from rclpy.validate_topic_name import validate_topic_name

    try:
        validate_topic_name(name)
        validate_full_topic_name(expand_topic_name(name, node, namespace))
    except Exception as exc:         # InvalidTopicNameException, ValueError (unknown substitution)
        return str(exc)
    return None


PIECES = ["a", "Z", "7", "_", "/", "~", "{", "}", "node", "ns", "namespace", " ", "-", ".", "é", "a" * 120]


@given(st.lists(st.sampled_from(PIECES), max_size=8).map("".join),
       st.sampled_from(["/", "/uav1", "/lab/uav_2"]))
@settings(max_examples=3000, deadline=None)
def test_topic_names_are_judged_as_rclpy_judges_them(name, namespace):
    ours = topic_name_problem(name, "state_estimator", namespace)
    theirs = _rclpy_problem(name, "state_estimator", namespace)
    if len(name) == 2 and name[0] == "~" and name[1] != "/":
        # rcl lets '~a' through (it becomes '/ns/state_estimatora'); a typo of '~/a', refused here
        assert ours is not None
        return
    assert (ours is None) == (theirs is None), (name, namespace, ours, theirs)


@pytest.mark.parametrize("name", ["/mocap/pose", "mocap/pose", "~/pose", "/vrpn_mocap/Body_1/pose", "{node}/pose",
                                  "/a" * 100])
def test_usual_topic_names_pass(name):
    assert topic_name_problem(name) is None


def test_a_substitution_is_expanded_in_the_node_namespace():
    assert topic_name_problem("{ns}", namespace="/uav1") is None      # -> /uav1
    assert "end with '/'" in topic_name_problem("{ns}")                # -> '/' in the root namespace
    assert check_value("state_estimator", "mocap_topic", "{ns}/pose", "/mocap/pose", namespace="/uav1")


def test_empty_topic_only_where_the_default_is_empty():
    assert check_value("state_estimator", "mocap_upper_arm_topic", "", "") == ""
    with pytest.raises(ParameterError, match=r"'mocap_topic' = '': not a ROS topic name: is empty"):
        check_value("state_estimator", "mocap_topic", "", "/mocap/pose")


# --------------------------------------------------------------------------- QoS overrides, pure

def test_qos_override_problems():
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from morpho_msgs_py.qos import MAX_DEPTH, qos_override_problem

    assert qos_override_problem(QoSProfile(depth=5)) == ""
    assert qos_override_problem(QoSProfile(depth=0, history=HistoryPolicy.KEEP_ALL)) == ""
    assert qos_override_problem(QoSProfile(depth=MAX_DEPTH + 1)).startswith(f"depth = {MAX_DEPTH + 1}:")
    assert qos_override_problem(QoSProfile(depth=5, reliability=ReliabilityPolicy.UNKNOWN)).startswith(
        "reliability = unknown:")


# --------------------------------------------------------------------------- rclpy's words in ours

# rclpy refuses these in declare_parameter (a descriptor's range, the default's type); the line
# used to carry rclpy's own text ("Trying to set parameter 'px4_version' to '1.15' of type
# 'DOUBLE', expecting type 'STRING': px4_version", "Invalid parameter value (0) for parameter.
# Reason: ... out of range. Min: 1, Max: 255, value: 0: system_id")
WORDS = [
    ("sim", "px4_version:=1.15", "px4_version",
     "= 1.15: must be a string (ROS reads 1.15 as a double: quote it, -p px4_version:=\"'1.15'\")"),
    ("px4_bridge", "system_id:=0", "system_id", "= 0: must be in [1, 255]"),
    ("state_estimator", "gate_sigma:=1000.0", "gate_sigma", "= 1000.0: must be in [1.0, 100.0]"),
]


@pytest.mark.ros
@pytest.mark.parametrize("script,arg,param,tail", WORDS, ids=[w[1] for w in WORDS])
def test_rclpy_refusal_in_declare_is_said_in_our_words(processes, script, arg, param, tail):
    proc = processes.start([str(BIN / script), "--ros-args", "-p", arg], "node")
    assert proc.wait(timeout=30) == 2
    lines = [line for line in processes.log_text(proc).splitlines() if line.strip()]
    assert lines == [f"[FATAL] {script}: parameter '{param}' {tail}"], lines


def test_a_huge_integer_is_refused_in_one_short_line():
    # a 400-digit integer for a float parameter (a params file read by the replay harness)
    # raised OverflowError in float(); ROS integers are 64-bit anyway
    with pytest.raises(ParameterError, match=r"= 9{40}\.\.\. \(400 digits\): must fit in 64 bits"):
        check_value("position_controller", "gains.z.kp", int("9" * 400), 1.0)
    with pytest.raises(ParameterError, match="must fit in 64 bits"):
        check_value("px4_bridge", "system_id", 2 ** 63, 1, lo=1, hi=255)
    assert check_value("px4_bridge", "system_id", 1, 1, lo=1, hi=255) == 1
