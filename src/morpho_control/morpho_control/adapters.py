"""Message adapters of the loops in :mod:`morpho_control.loops`: each input message as the
arguments of the loop method it feeds, each answer as the message that goes out.

The nodes and the rosbag replay both call these, so a replayed loop gets what the node's
loop got. Frames and units are :mod:`morpho_msgs_py.convert`'s (NED / FRD). A message with
NaN or inf raises :class:`morpho_msgs_py.convert.NonFiniteMessage`; the caller logs and
drops it. No rclpy here: message classes only.
"""
from __future__ import annotations

from morpho_msgs_py import convert, frames
from morpho_msgs_py.diagnostics import status_values

from .loops import AttitudeCommand, PositionTargets, WrenchCommand

NonFiniteMessage = convert.NonFiniteMessage


# --- position loop ----------------------------------------------------------------------------

def odometry_args(msg) -> tuple:
    """nav_msgs/Odometry -> :meth:`PositionLoop.on_odometry` arguments (t, pos_ned, vel_ned, quat_xyzw)."""
    o = convert.odometry_from_msg(msg)
    return o.t, o.pos_ned, o.vel_ned, o.quat_xyzw


def trajectory_setpoint_args(msg) -> tuple:
    """MultiDOFJointTrajectory (trajectory setpoint) -> :meth:`PositionLoop.on_setpoint` arguments."""
    s = convert.trajectory_setpoint_from_msg(msg)
    return s.t, PositionTargets(s.pos_ned, s.vel_ned, s.acc_ned, s.yaw_rad)


def attitude_setpoint_msg(t: float, cmd: AttitudeCommand):
    """The position loop's answer to the odometry stamped ``t``, stamped ``t``."""
    return convert.attitude_setpoint_to_msg(convert.AttitudeSetpoint(t, cmd.R_des, cmd.f_des_over_m_ned, cmd.vel_ned))


# --- attitude loop ----------------------------------------------------------------------------

def imu_args(msg) -> tuple:
    """sensor_msgs/Imu -> :meth:`AttitudeLoop.on_imu` arguments (t, quat_fc_xyzw, omega_fc_frd, accel_fc_frd)."""
    return convert.imu_from_msg(msg)


def attitude_setpoint_args(msg) -> tuple:
    """MultiDOFJointTrajectory (attitude setpoint) -> :meth:`AttitudeLoop.on_setpoint` arguments
    (t, R_des, f_des_over_m_ned, vel_ned: the odometry velocity the safe descent starts from)."""
    sp = convert.attitude_setpoint_from_msg(msg)
    return sp.t, sp.R_des, sp.f_des_over_m_ned, sp.vel_ned


def wrench_msg(t: float, cmd: WrenchCommand):
    """The attitude loop's answer to the IMU sample stamped ``t``, stamped ``t``."""
    return convert.wrench_to_msg(t, cmd.thrust_n, cmd.torque_frd)


# --- shared inputs ----------------------------------------------------------------------------

def fold_args(msg) -> tuple:
    """sensor_msgs/JointState (fold state) -> (alpha_rad,) for ``on_fold`` / ``on_fold_state``."""
    return (convert.fold_from_msg(msg)[1],)


def armed_args(msg) -> tuple | None:
    """PX4 status (diagnostic_msgs/DiagnosticArray) -> (armed,) for ``on_armed``; None when
    the status does not say."""
    armed = status_values(msg).get("armed")
    return None if armed is None else (armed == "true",)


# --- state estimator --------------------------------------------------------------------------

def mocap_pose_ned(t: float, pos, quat_xyzw, convention: str) -> tuple:
    """A mocap pose in its ``convention`` (enu | ned | yup) -> (t, pos_ned, quat_ned_frd)."""
    return t, frames.position_to_ned(pos, convention), frames.quat_to_ned_frd(quat_xyzw, convention)


def mocap_pose_args(msg, convention: str) -> tuple:
    """geometry_msgs/PoseStamped -> (t, pos_ned, quat_ned_frd) for :meth:`EstimatorLoop.on_pose`
    (after the node's arrival time)."""
    return mocap_pose_ned(*convert.pose_from_msg(msg), convention)


def odometry_msg(e):
    """An estimate of :mod:`morpho_control.estimator` as nav_msgs/Odometry, stamped with its time."""
    return convert.odometry_to_msg(convert.OdometryData(
        e.t, e.pos_ned, e.quat_xyzw, e.vel_ned, e.omega_frd, e.pos_var_m2, e.vel_var))
