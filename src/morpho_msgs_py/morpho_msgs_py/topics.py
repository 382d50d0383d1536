"""The topic contract of the stack: names, types, frames, rates, producers, consumers.

This table is the single source of truth: nodes take names and types from here, the
README's topic table is checked against it by a test, and the recorder uses it to pick
what to record. No rclpy import here (QoS profiles are in :mod:`morpho_msgs_py.qos`).
"""
from __future__ import annotations

from dataclasses import dataclass

FRAME_MAP_NED = "map_ned"
FRAME_BASE_LINK_FRD = "base_link_frd"
FRAME_IMU_FRD = "imu_frd"
FOLD_JOINT = "fold_joint"
CHILD_BASE_LINK = "base_link"


@dataclass(frozen=True)
class Topic:
    name: str
    type: str          # ROS interface name, e.g. 'nav_msgs/msg/Odometry'
    frame: str
    rate: str
    producer: str
    consumers: str
    qos: str           # key into morpho_msgs_py.qos.PROFILES

    @property
    def short_type(self) -> str:
        pkg, _, name = self.type.split("/")
        return f"{pkg}/{name}"


TOPICS: dict[str, Topic] = {t.name: t for t in (
    Topic("/mocap/pose", "geometry_msgs/msg/PoseStamped",
          "mocap world (parameter: ENU z-up default, Y-up, NED)", "120 Hz (sim), 100-240 Hz",
          "mocap driver / sim", "state_estimator", "sensor"),
    Topic("/mocap/upper_arm", "geometry_msgs/msg/PoseStamped",
          "mocap world, as /mocap/pose (a second body on the upper arm; parameter mocap_upper_arm_topic)",
          "mocap rate (optional)", "mocap driver / sim (morpho run --mocap-upper-arm)", "state_estimator", "sensor"),
    Topic("/morpho/odometry", "nav_msgs/msg/Odometry", "map_ned / base_link_frd", "mocap rate",
          "state_estimator", "position_controller, px4_bridge, trajectory_generator, runner, visualizer", "sensor"),
    Topic("/morpho/imu", "sensor_msgs/msg/Imu", "imu_frd (flight controller, lower arm)", "250 Hz",
          "px4_bridge", "attitude_controller", "sensor"),
    Topic("/morpho/fold/state", "sensor_msgs/msg/JointState",
          "fold_joint; header.frame_id = px4_output (PX4's reported servo output) or command_model", "50 Hz",
          "px4_bridge", "attitude_controller, state_estimator, trajectory_generator (fold monitor), runner, visualizer",
          "sensor"),
    Topic("/morpho/fold/measured", "sensor_msgs/msg/JointState",
          "fold_joint (two mocap arm bodies); header.frame_id = mocap", "mocap rate (optional: mocap_upper_arm_topic)",
          "state_estimator", "trajectory_generator (fold monitor)", "sensor"),
    Topic("/morpho/fold/setpoint", "sensor_msgs/msg/JointState", "fold_joint (position + velocity)",
          "50 Hz", "trajectory_generator", "px4_bridge", "setpoint"),
    Topic("/morpho/trajectory/setpoint", "trajectory_msgs/msg/MultiDOFJointTrajectory",
          "map_ned (joint base_link: p, v, a, yaw)", "50 Hz", "trajectory_generator",
          "position_controller, visualizer", "setpoint"),
    Topic("/morpho/attitude/setpoint", "trajectory_msgs/msg/MultiDOFJointTrajectory",
          "map_ned (rotation = R_des, accelerations.linear = f_des / m); stamp = the odometry's",
          "one per odometry sample",
          "position_controller", "attitude_controller, px4_bridge (attitude mode)", "setpoint"),
    Topic("/morpho/wrench/setpoint", "geometry_msgs/msg/WrenchStamped",
          "base_link_frd (force.z = -T, torque = tau_des); stamp = the IMU sample's",
          "one per IMU sample (250 Hz)", "attitude_controller",
          "px4_bridge", "setpoint"),
    Topic("/morpho/px4/status", "diagnostic_msgs/msg/DiagnosticArray", "-", "2 Hz",
          "px4_bridge", "trajectory_generator, position_controller, attitude_controller", "status"),
    Topic("/morpho/battery", "sensor_msgs/msg/BatteryState", "-", "1 Hz", "px4_bridge",
          "operator", "status"),
    Topic("/morpho/trajectory/status", "diagnostic_msgs/msg/DiagnosticArray", "-", "2 Hz",
          "trajectory_generator", "sim (fault_clock mission: faults timed from the mission start), "
          "operator (recorded in the bag; the runner reads /diagnostics)", "status"),
    Topic("/morpho/estimator/status", "diagnostic_msgs/msg/DiagnosticArray", "-", "2 Hz",
          "state_estimator", "operator (recorded in the bag)", "status"),
    Topic("/morpho/sim/status", "diagnostic_msgs/msg/DiagnosticArray", "-", "2 Hz, and at once on a crash",
          "sim", "operator (recorded in the bag; the runner reads /diagnostics)", "status"),
    Topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "-",
          "2 Hz per node (one DiagnosticStatus named after the node)", "every node",
          "runner, morpho bag, rqt_robot_monitor, diagnostic_aggregator, Foxglove", "diagnostics"),
    Topic("/morpho/viz/vehicle", "visualization_msgs/msg/MarkerArray",
          "map (ENU; each marker posed in map, point lists in base_link FLU)", "10 Hz (rate_hz)",
          "visualizer", "RViz2, Foxglove (recorded in the bag)", "setpoint"),
    Topic("/morpho/viz/world", "visualization_msgs/msg/MarkerArray", "map (ENU)",
          "once, latched (transient local)", "visualizer", "RViz2, Foxglove, morpho bag animate", "status"),
    Topic("/morpho/viz/path", "visualization_msgs/msg/MarkerArray", "map (ENU)",
          "once, latched (transient local)", "visualizer", "RViz2, Foxglove", "status"),
    Topic("/morpho/viz/trail", "visualization_msgs/msg/MarkerArray", "map (ENU)", "1 Hz (trail_rate_hz)",
          "visualizer", "RViz2, Foxglove", "setpoint"),
    Topic("/tf", "tf2_msgs/msg/TFMessage", "map -> base_link -> upper_arm, lower_arm, fc (ENU / FLU)",
          "odometry and fold-state rate", "recorder (written into every bag); live where tf2_msgs is installed: "
          "state_estimator (map -> base_link), visualizer (the arms)", "Foxglove, RViz2",
          "sensor"),
    Topic("/tf_static", "tf2_msgs/msg/TFMessage",
          "map -> map_ned, base_link -> base_link_frd, fc -> imu_frd, arms -> rotor_0..3", "once, latched",
          "recorder (written into every bag); live where tf2_msgs is installed: visualizer", "Foxglove, RViz2",
          "status"),
    Topic("/clock", "rosgraph_msgs/msg/Clock", "-", "50 Hz (sim only)", "sim",
          "all nodes (use_sim_time: their watchdog timers)", "clock"),
)}


def topic(name: str) -> Topic:
    """The contract entry for ``name``; KeyError names the known topics."""
    try:
        return TOPICS[name]
    except KeyError:
        raise KeyError(f"unknown topic {name!r}; known: {sorted(TOPICS)}") from None


def markdown_table() -> str:
    """The README topic table, generated from :data:`TOPICS`."""
    rows = ["| topic | type | frame | rate | producer | consumers |", "|---|---|---|---|---|---|"]
    for t in TOPICS.values():
        rows.append(f"| `{t.name}` | {t.short_type} | {t.frame} | {t.rate} | {t.producer} | {t.consumers} |")
    return "\n".join(rows)
