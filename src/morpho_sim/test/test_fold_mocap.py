"""The simulator's upper-arm rigid body and the estimator's fold measured from it.

The truth is the plant's alpha; the chain under test is sim (true upper-arm pose, ENU, its
own noise) -> state_estimator (two bodies -> relative yaw) -> /morpho/fold/measured.
"""
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from morpho_model.geometry import arm_directions_frd
from morpho_sim.sim_node import R_upper_arm

BIN = Path(sys.executable).parent


@pytest.mark.parametrize("alpha", [0.0, 0.7, math.pi / 2])
def test_the_upper_arm_turns_with_its_arm(alpha):
    """R_upper_arm turns body x by as much as the model's upper arm (rotor 0) turned from alpha = 0."""
    R_body = Rotation.from_euler("ZYX", [0.4, 0.1, -0.2]).as_matrix()
    d0, d = arm_directions_frd(0.0)[0], arm_directions_frd(alpha)[0]
    turn = math.atan2(d[1], d[0]) - math.atan2(d0[1], d0[0])
    expected = R_body @ Rotation.from_euler("z", turn).as_matrix()
    np.testing.assert_allclose(R_upper_arm(R_body, alpha), expected, atol=1e-12)


@pytest.mark.ros
def test_sim_upper_arm_body_gives_the_plants_alpha_through_the_estimator(processes, ros_probe):
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState

    from morpho_model.fold_servo import FoldServo
    from morpho_model.vehicle import load_vehicle
    from morpho_msgs_py import convert
    from morpho_msgs_py.qos import qos_for
    from morpho_sim.mavlink_link import free_udp_port

    alpha0 = 1.0
    servo = FoldServo(load_vehicle())
    servo.reset(alpha0)                      # the plant's start: where its linkage puts alpha0
    truth = servo.alpha_rad
    sim = processes.start([str(BIN / "sim"), "--ros-args", "-p", f"listen_port:={free_udp_port()}",
                           "-p", f"remote_port:={free_udp_port()}", "-p", f"initial_alpha_rad:={alpha0}",
                           "-p", "mocap_upper_arm_topic:=/mocap/upper_arm", "-p", "mocap_dropout_prob:=0.0"],
                          "sim")
    est = processes.start([sys.executable, "-m", "morpho_control.state_estimator_node", "--ros-args",
                           "-p", "use_sim_time:=true", "-p", "mocap_upper_arm_topic:=/mocap/upper_arm"],
                          "state_estimator")
    uppers, measured = [], []
    ros_probe.node.create_subscription(PoseStamped, "/mocap/upper_arm", uppers.append, qos_for("/mocap/pose"))
    ros_probe.node.create_subscription(JointState, "/morpho/fold/measured", measured.append,
                                       qos_for("/morpho/fold/measured"))
    ok = ros_probe.spin_until(lambda: len(measured) >= 120 and len(uppers) >= 120, 60.0)
    assert ok, processes.log_text(sim) + processes.log_text(est)
    assert sim.poll() is None and est.poll() is None
    # the upper-arm body: ENU, on the pivot, at the mocap rate, in simulated time
    stamps = np.array([convert.stamp_to_sec(p.header.stamp) for p in uppers])
    assert 1.0 / float(np.median(np.diff(stamps))) == pytest.approx(120.0, rel=0.05)
    alphas = np.array([convert.fold_from_msg(m)[1] for m in measured])
    assert {convert.fold_source_from_msg(m) for m in measured} == {"mocap"}
    # 0.1 deg per-axis attitude noise on each body (sim default): relative yaw noise
    # sqrt(2) x 0.1 deg; the mean of >= 120 samples is within 4 sigma / sqrt(n) of the truth
    sigma = math.sqrt(2) * math.radians(0.1)
    assert abs(alphas.mean() - truth) < 4 * sigma / math.sqrt(len(alphas))
    assert alphas.std() < 2 * sigma


def _start_sim_and_bridge(processes, *sim_params):
    from morpho_sim.mavlink_link import free_udp_port

    p_px4, p_onboard = free_udp_port(), free_udp_port()
    sim = processes.start([str(BIN / "sim"), "--ros-args", "-p", f"listen_port:={p_px4}",
                           "-p", f"remote_port:={p_onboard}", "-p", "mocap_dropout_prob:=0.0",
                           *[a for p in sim_params for a in ("-p", p)]], "sim")
    bridge = processes.start([str(BIN / "px4_bridge"), "--ros-args", "-p", f"fcu_url:=udpin:127.0.0.1:{p_onboard}",
                              "-p", "use_sim_time:=true", "-p", "odometry_rate_hz:=0.0"], "px4_bridge")
    return sim, bridge


@pytest.mark.ros
def test_a_stuck_servo_is_seen_by_the_mocap_not_by_px4s_output(processes, ros_probe):
    """fold_stuck: PX4 still drives the servo output, so the bridge's observed fold (from
    SERVO_OUTPUT_RAW / ACTUATOR_OUTPUT_STATUS) follows the command, while the arm bodies show
    the arm where it stuck. The two observations disagree: what the fold monitor acts on."""
    from sensor_msgs.msg import JointState

    from morpho_msgs_py import convert
    from morpho_msgs_py.qos import qos_for

    sim, bridge = _start_sim_and_bridge(processes, "faults:=fold_stuck@0", "fault_clock:=sim",
                                        "mocap_upper_arm_topic:=/mocap/upper_arm")
    est = processes.start([sys.executable, "-m", "morpho_control.state_estimator_node", "--ros-args",
                           "-p", "use_sim_time:=true", "-p", "mocap_upper_arm_topic:=/mocap/upper_arm"],
                          "state_estimator")
    state, measured = [], []
    ros_probe.node.create_subscription(JointState, "/morpho/fold/state", state.append, qos_for("/morpho/fold/state"))
    ros_probe.node.create_subscription(JointState, "/morpho/fold/measured", measured.append,
                                       qos_for("/morpho/fold/measured"))
    setpoint = ros_probe.node.create_publisher(JointState, "/morpho/fold/setpoint", qos_for("/morpho/fold/setpoint"))
    logs = lambda: "".join(processes.log_text(p) for p in (sim, bridge, est))  # noqa: E731
    assert ros_probe.spin_until(lambda: state and convert.fold_source_from_msg(state[-1]) == "px4_output"
                                and measured, 60.0), logs()
    target = 1.2
    last = lambda msgs: convert.fold_from_msg(msgs[-1])[1]  # noqa: E731

    def publish_until(cond, timeout):
        deadline = ros_probe.node.get_clock().now().nanoseconds * 1e-9 + timeout
        while not cond() and ros_probe.node.get_clock().now().nanoseconds * 1e-9 < deadline:
            setpoint.publish(convert.fold_to_msg(ros_probe.node.get_clock().now().nanoseconds * 1e-9, target))
            ros_probe.spin_for(0.05)
        return cond()

    # the full fold takes 2 s of simulated time; the sim may run slower than real time here
    assert publish_until(lambda: abs(last(state) - target) < 0.01, 60.0), logs()
    assert convert.fold_source_from_msg(state[-1]) == "px4_output"
    assert abs(last(measured)) < 0.02                     # the arm did not move (0.1 deg noise)
    assert sim.poll() is None and bridge.poll() is None and est.poll() is None


@pytest.mark.ros
def test_a_px4_without_output_streams_leaves_the_command_model(processes, ros_probe):
    from sensor_msgs.msg import JointState

    from morpho_msgs_py import convert
    from morpho_msgs_py.qos import qos_for

    sim, bridge = _start_sim_and_bridge(processes, "servo_output_telemetry:=false")
    state = []
    ros_probe.node.create_subscription(JointState, "/morpho/fold/state", state.append, qos_for("/morpho/fold/state"))
    assert ros_probe.spin_until(lambda: len(state) > 100, 60.0), processes.log_text(bridge)
    ros_probe.spin_for(1.0)                               # link up, intervals refused, well past the timeout
    assert {convert.fold_source_from_msg(m) for m in state[-20:]} == {"command_model"}
    assert sim.poll() is None and bridge.poll() is None
