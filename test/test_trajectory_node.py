"""The trajectory_generator node under a jumping clock: after a stall it flies late, never skips.

The test drives the node's simulated clock (/clock) itself: 1 s of regular 10 ms steps
after the start, then one 1.5 s jump (a starved process catching up, as seen in a graph
run right after the start), then regular steps again. The node's trajectory time (its
status ``t_s``) and the setpoints must continue from where they were, not 1.5 s further.
"""
import sys
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from morpho_model.vehicle import load_vehicle
from morpho_msgs_py import convert
from morpho_msgs_py.diagnostics import status_values
from morpho_msgs_py.qos import qos_for
from morpho_trajectory.mission import load_mission
from morpho_trajectory.takeoff import with_takeoff
from morpho_trajectory.trajectory import solve_mission

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]
MISSION = REPO / "test" / "missions" / "hover_fold.yaml"


def test_a_clock_jump_pauses_the_trajectory_instead_of_skipping_it(processes, ros_probe):
    node = processes.start([sys.executable, "-m", "morpho_trajectory.trajectory_generator_node", "--ros-args",
                            "-p", f"mission_file:={MISSION}", "-p", "auto_start:=false",
                            "-p", f"setpoint_consumer:={ros_probe.node.get_name()}",
                            "-p", "use_sim_time:=true"], "trajectory_generator")
    n = ros_probe.node
    clock_pub = n.create_publisher(Clock, "/clock", qos_for("/clock"))
    odom_pub = n.create_publisher(Odometry, "/morpho/odometry", qos_for("/morpho/odometry"))
    sps, status = [], []
    n.create_subscription(MultiDOFJointTrajectory, "/morpho/trajectory/setpoint",
                          lambda m: sps.append(convert.trajectory_setpoint_from_msg(m)),
                          qos_for("/morpho/trajectory/setpoint"))
    n.create_subscription(DiagnosticArray, "/morpho/trajectory/status",
                          lambda m: status.append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
                                                   status_values(m, "trajectory_generator"))),
                          qos_for("/morpho/trajectory/status"))
    start = n.create_client(Trigger, "/morpho/trajectory/start")
    sim_t = [100.0]

    def tick(dt=0.01, steps=1):
        for _ in range(steps):
            sim_t[0] += dt
            clock_pub.publish(Clock(clock=convert.sec_to_stamp(sim_t[0])))
            odom_pub.publish(convert.odometry_to_msg(convert.OdometryData(
                sim_t[0], np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3), 1e-6, 1e-4)))
            ros_probe.spin_for(0.01)

    assert ros_probe.spin_until(lambda: start.service_is_ready() and clock_pub.get_subscription_count() > 0,
                                30.0), processes.log_text(node)
    tick(steps=50)                                     # the node has a clock and odometry
    future = start.call_async(Trigger.Request())
    assert ros_probe.spin_until(future.done, 10.0) and future.result().success, \
        (future.result(), processes.log_text(node))
    t_started = sim_t[0]
    tick(steps=100)                                    # 1 s of trajectory
    tick(dt=1.5)                                       # the jump
    t_jump = sim_t[0]
    tick(steps=60)                                     # 0.6 s more
    ros_probe.spin_for(0.3)

    # the trajectory the node flies (take-off from the origin), sampled at its own time
    v = load_vehicle()
    traj = solve_mission(with_takeoff(load_mission(MISSION), [0.0, 0.0, 0.0], 0.5, 3.0, v.fold.alpha_min_rad), v)
    after = [s for s in sps if s.t > t_jump + 0.3]
    assert after, processes.log_text(node)
    last = after[-1]
    flown = last.t - t_started - 1.5                   # trajectory time if the jump was paused
    assert last.pos_ned[2] == pytest.approx(traj.sample(flown).pos_ned[2], abs=0.02)
    assert abs(last.pos_ned[2] - traj.sample(flown + 1.5).pos_ned[2]) > 0.2   # skipping would be far off
    # no setpoint step at the jump: consecutive setpoints stay within one period's motion
    z = np.array([s.pos_ned[2] for s in sps if s.t > t_started])
    assert np.max(np.abs(np.diff(z))) < 0.02
    runs = [(t, float(vals["t_s"])) for t, vals in status if vals.get("state") == "running" and t > t_jump]
    assert runs and all(ts < t - t_started - 1.4 for t, ts in runs), runs
    node.terminate()
    node.wait(timeout=10)
    assert "trajectory paused, not skipped" in processes.log_text(node)


def test_the_start_waits_for_the_setpoint_consumer(processes, ros_probe):
    """A start before the position controller subscribes would send the take-off to a reader
    DDS has not matched: the service refuses it, naming the missing node."""
    node = processes.start([sys.executable, "-m", "morpho_trajectory.trajectory_generator_node", "--ros-args",
                            "-p", f"mission_file:={MISSION}", "-p", "auto_start:=false",
                            "-p", "setpoint_consumer:=nobody_listens", "-p", "use_sim_time:=true"],
                           "trajectory_generator")
    n = ros_probe.node
    clock_pub = n.create_publisher(Clock, "/clock", qos_for("/clock"))
    odom_pub = n.create_publisher(Odometry, "/morpho/odometry", qos_for("/morpho/odometry"))
    n.create_subscription(MultiDOFJointTrajectory, "/morpho/trajectory/setpoint", lambda m: None,
                          qos_for("/morpho/trajectory/setpoint"))
    start = n.create_client(Trigger, "/morpho/trajectory/start")
    assert ros_probe.spin_until(lambda: start.service_is_ready() and odom_pub.get_subscription_count() > 0,
                                30.0), processes.log_text(node)
    for k in range(20):                                # a clock and odometry: only the consumer is missing
        clock_pub.publish(Clock(clock=convert.sec_to_stamp(100.0 + 0.01 * k)))
        odom_pub.publish(convert.odometry_to_msg(convert.OdometryData(
            100.0 + 0.01 * k, np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3), 1e-6, 1e-4)))
        ros_probe.spin_for(0.02)
    future = start.call_async(Trigger.Request())
    assert ros_probe.spin_until(future.done, 10.0), processes.log_text(node)
    r = future.result()
    assert not r.success and "nobody_listens has not subscribed to /morpho/trajectory/setpoint" in r.message
