"""Message <-> numpy converters for every topic of the contract.

Standard ROS messages only. Every ``*_from_msg`` returns plain numpy data and raises
:class:`NonFiniteMessage` when a field the stack uses is NaN or infinite, so a node can
reject and log it instead of forwarding it. Message classes are imported from their
packages, never rclpy, so this module is usable in pure tests.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import (Point, PoseStamped, Quaternion, Transform, Twist, Vector3,
                               WrenchStamped)
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from .topics import CHILD_BASE_LINK, FOLD_JOINT, FRAME_BASE_LINK_FRD, FRAME_IMU_FRD, FRAME_MAP_NED


class NonFiniteMessage(ValueError):
    """A message carries NaN/inf (or an invalid quaternion) in a field the stack uses."""


def _finite(name: str, *arrays) -> None:
    for a in arrays:
        if not np.all(np.isfinite(a)):
            raise NonFiniteMessage(f"{name}: non-finite value in {np.asarray(a).tolist()}")


def stamp_to_sec(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def sec_to_stamp(t: float) -> Time:
    sec = int(np.floor(t))
    return Time(sec=sec, nanosec=int(round((t - sec) * 1e9)) % 1_000_000_000)


def _vec3(v) -> Vector3:
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _arr3(m) -> np.ndarray:
    return np.array([m.x, m.y, m.z], dtype=float)


def _quat_msg(q_xyzw) -> Quaternion:
    return Quaternion(x=float(q_xyzw[0]), y=float(q_xyzw[1]), z=float(q_xyzw[2]), w=float(q_xyzw[3]))


def _quat_arr(m, name: str) -> np.ndarray:
    q = np.array([m.x, m.y, m.z, m.w], dtype=float)
    _finite(name, q)
    n = np.linalg.norm(q)
    if not 0.9 < n < 1.1:
        raise NonFiniteMessage(f"{name}: quaternion norm {n:.3f} is not ~1")
    return q / n


# --- /mocap/pose ---------------------------------------------------------------------------

def pose_from_msg(msg: PoseStamped):
    """(t, position (3,), quaternion xyzw (4,)) in the message's own convention."""
    p = np.array([msg.pose.position.x, msg.pose.position.y, msg.pose.position.z])
    _finite("PoseStamped.pose.position", p)
    return stamp_to_sec(msg.header.stamp), p, _quat_arr(msg.pose.orientation, "PoseStamped.pose.orientation")


def pose_to_msg(t: float, pos, q_xyzw, frame_id: str) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = sec_to_stamp(t)
    msg.header.frame_id = frame_id
    msg.pose.position = Point(x=float(pos[0]), y=float(pos[1]), z=float(pos[2]))
    msg.pose.orientation = _quat_msg(q_xyzw)
    return msg


# --- /morpho/odometry ------------------------------------------------------------------------

@dataclass
class OdometryData:
    t: float
    pos_ned: np.ndarray
    quat_xyzw: np.ndarray       # body FRD -> NED
    vel_ned: np.ndarray         # world-frame velocity (see odometry_to_msg)
    omega_frd: np.ndarray
    pos_var_m2: float = 1e-4
    vel_var: float = 1e-2


def odometry_to_msg(d: OdometryData) -> Odometry:
    """nav_msgs/Odometry in map_ned / base_link_frd.

    REP 147 puts the twist in the child frame; this stack publishes the linear velocity in
    the child frame as REP 147 asks (body FRD) and recovers the world velocity on reading.
    """
    msg = Odometry()
    msg.header.stamp = sec_to_stamp(d.t)
    msg.header.frame_id = FRAME_MAP_NED
    msg.child_frame_id = FRAME_BASE_LINK_FRD
    msg.pose.pose.position = Point(x=float(d.pos_ned[0]), y=float(d.pos_ned[1]), z=float(d.pos_ned[2]))
    msg.pose.pose.orientation = _quat_msg(d.quat_xyzw)
    R = Rotation.from_quat(d.quat_xyzw).as_matrix()
    msg.twist.twist.linear = _vec3(R.T @ np.asarray(d.vel_ned, dtype=float))
    msg.twist.twist.angular = _vec3(d.omega_frd)
    pc = np.zeros(36)
    pc[[0, 7, 14]] = d.pos_var_m2
    pc[[21, 28, 35]] = 1e-3
    msg.pose.covariance = pc.tolist()
    tc = np.zeros(36)
    tc[[0, 7, 14]] = d.vel_var
    tc[[21, 28, 35]] = 1e-2
    msg.twist.covariance = tc.tolist()
    return msg


def odometry_from_msg(msg: Odometry) -> OdometryData:
    pos = _arr3(msg.pose.pose.position)
    q = _quat_arr(msg.pose.pose.orientation, "Odometry.pose.orientation")
    v_body = _arr3(msg.twist.twist.linear)
    w = _arr3(msg.twist.twist.angular)
    _finite("Odometry", pos, v_body, w)
    R = Rotation.from_quat(q).as_matrix()
    return OdometryData(stamp_to_sec(msg.header.stamp), pos, q, R @ v_body, w,
                        float(msg.pose.covariance[0]), float(msg.twist.covariance[0]))


# --- /morpho/imu ------------------------------------------------------------------------------

def imu_to_msg(t: float, quat_fc_xyzw, omega_fc_frd, accel_fc_frd) -> Imu:
    msg = Imu()
    msg.header.stamp = sec_to_stamp(t)
    msg.header.frame_id = FRAME_IMU_FRD
    msg.orientation = _quat_msg(quat_fc_xyzw)
    msg.angular_velocity = _vec3(omega_fc_frd)
    msg.linear_acceleration = _vec3(accel_fc_frd)
    return msg


def imu_from_msg(msg: Imu):
    """(t, quat xyzw of the flight controller FRD -> NED, omega_fc_frd, accel_fc_frd)."""
    q = _quat_arr(msg.orientation, "Imu.orientation")
    w = _arr3(msg.angular_velocity)
    a = _arr3(msg.linear_acceleration)
    _finite("Imu", w, a)
    return stamp_to_sec(msg.header.stamp), q, w, a


# --- fold: /morpho/fold/state and /morpho/fold/setpoint ----------------------------------------

def fold_to_msg(t: float, alpha_rad: float, alpha_rate_rad_s: float = 0.0) -> JointState:
    msg = JointState()
    msg.header.stamp = sec_to_stamp(t)
    msg.name = [FOLD_JOINT]
    msg.position = [float(alpha_rad)]
    msg.velocity = [float(alpha_rate_rad_s)]
    return msg


def fold_from_msg(msg: JointState):
    """(t, alpha_rad, alpha_rate_rad_s) from a JointState carrying ``fold_joint``."""
    try:
        i = list(msg.name).index(FOLD_JOINT)
    except ValueError:
        raise NonFiniteMessage(f"JointState has no '{FOLD_JOINT}' (names: {list(msg.name)})") from None
    if i >= len(msg.position):
        raise NonFiniteMessage("JointState fold_joint has no position")
    alpha = float(msg.position[i])
    rate = float(msg.velocity[i]) if i < len(msg.velocity) else 0.0
    _finite("JointState.fold_joint", np.array([alpha, rate]))
    return stamp_to_sec(msg.header.stamp), alpha, rate


# --- /morpho/trajectory/setpoint ---------------------------------------------------------------

@dataclass
class TrajectorySetpoint:
    t: float
    pos_ned: np.ndarray
    vel_ned: np.ndarray
    acc_ned: np.ndarray
    yaw_rad: float
    yaw_rate_rad_s: float = 0.0


def trajectory_setpoint_to_msg(sp: TrajectorySetpoint) -> MultiDOFJointTrajectory:
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = sec_to_stamp(sp.t)
    msg.header.frame_id = FRAME_MAP_NED
    msg.joint_names = [CHILD_BASE_LINK]
    pt = MultiDOFJointTrajectoryPoint()
    q = Rotation.from_euler("z", sp.yaw_rad).as_quat()
    pt.transforms = [Transform(translation=_vec3(sp.pos_ned), rotation=_quat_msg(q))]
    pt.velocities = [Twist(linear=_vec3(sp.vel_ned), angular=_vec3([0.0, 0.0, sp.yaw_rate_rad_s]))]
    pt.accelerations = [Twist(linear=_vec3(sp.acc_ned), angular=_vec3([0.0, 0.0, 0.0]))]
    pt.time_from_start = Duration(sec=0, nanosec=0)
    msg.points = [pt]
    return msg


def _single_point(msg: MultiDOFJointTrajectory, what: str) -> MultiDOFJointTrajectoryPoint:
    if len(msg.points) < 1 or len(msg.points[0].transforms) < 1:
        raise NonFiniteMessage(f"{what}: needs one point with one transform")
    return msg.points[0]


def trajectory_setpoint_from_msg(msg: MultiDOFJointTrajectory) -> TrajectorySetpoint:
    pt = _single_point(msg, "trajectory setpoint")
    pos = _arr3(pt.transforms[0].translation)
    q = _quat_arr(pt.transforms[0].rotation, "trajectory setpoint rotation")
    vel = _arr3(pt.velocities[0].linear) if pt.velocities else np.zeros(3)
    yaw_rate = float(pt.velocities[0].angular.z) if pt.velocities else 0.0
    acc = _arr3(pt.accelerations[0].linear) if pt.accelerations else np.zeros(3)
    _finite("trajectory setpoint", pos, vel, acc, np.array([yaw_rate]))
    yaw = float(Rotation.from_quat(q).as_euler("ZYX")[0])
    return TrajectorySetpoint(stamp_to_sec(msg.header.stamp), pos, vel, acc, yaw, yaw_rate)


# --- /morpho/attitude/setpoint ------------------------------------------------------------------

@dataclass
class AttitudeSetpoint:
    t: float
    R_des: np.ndarray           # body FRD -> NED
    f_des_over_m_ned: np.ndarray


def attitude_setpoint_to_msg(sp: AttitudeSetpoint) -> MultiDOFJointTrajectory:
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = sec_to_stamp(sp.t)
    msg.header.frame_id = FRAME_MAP_NED
    msg.joint_names = [CHILD_BASE_LINK]
    pt = MultiDOFJointTrajectoryPoint()
    q = Rotation.from_matrix(sp.R_des).as_quat()
    pt.transforms = [Transform(translation=_vec3([0.0, 0.0, 0.0]), rotation=_quat_msg(q))]
    pt.velocities = [Twist()]
    pt.accelerations = [Twist(linear=_vec3(sp.f_des_over_m_ned), angular=_vec3([0.0, 0.0, 0.0]))]
    msg.points = [pt]
    return msg


def attitude_setpoint_from_msg(msg: MultiDOFJointTrajectory) -> AttitudeSetpoint:
    pt = _single_point(msg, "attitude setpoint")
    q = _quat_arr(pt.transforms[0].rotation, "attitude setpoint rotation")
    if not pt.accelerations:
        raise NonFiniteMessage("attitude setpoint: accelerations[0].linear (f_des / m) missing")
    f = _arr3(pt.accelerations[0].linear)
    _finite("attitude setpoint f_des/m", f)
    return AttitudeSetpoint(stamp_to_sec(msg.header.stamp), Rotation.from_quat(q).as_matrix(), f)


# --- /morpho/wrench/setpoint ----------------------------------------------------------------------

def wrench_to_msg(t: float, thrust_n: float, torque_frd) -> WrenchStamped:
    """force.z = -T (thrust acts along -z of FRD), torque = tau_des, frame base_link_frd."""
    msg = WrenchStamped()
    msg.header.stamp = sec_to_stamp(t)
    msg.header.frame_id = FRAME_BASE_LINK_FRD
    msg.wrench.force = _vec3([0.0, 0.0, -float(thrust_n)])
    msg.wrench.torque = _vec3(torque_frd)
    return msg


def wrench_from_msg(msg: WrenchStamped):
    """(t, thrust_n >= 0, torque_frd (3,))."""
    f = _arr3(msg.wrench.force)
    tq = _arr3(msg.wrench.torque)
    _finite("WrenchStamped", f, tq)
    return stamp_to_sec(msg.header.stamp), float(-f[2]), tq
