"""Message <-> numpy converters for every topic of the contract.

Standard ROS messages only. Every ``*_from_msg`` returns plain numpy data and raises
:class:`NonFiniteMessage` when a field the stack uses is NaN or infinite, so a node can
reject and log it instead of forwarding it. Message classes are imported from their
packages, never rclpy, so this module is usable in pure tests.

These run per message (up to 250 Hz) on a small machine, so they are written for cost
(``bench_convert.py`` in the tests measures them): the numbers travel as Python floats
(``ndarray.tolist()``, ``math.isfinite``) instead of 3-element numpy arrays, messages are
filled in place (their constructors already build every sub-message) instead of being
rebuilt from keyword-constructed sub-messages, and the rotation math is the plain-float code
of :mod:`.frames` instead of scipy ``Rotation`` objects. numpy arrays are still what the
``*_from_msg`` return.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, Transform, Twist, WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from .frames import _matrix9, _unit4, _yaw4, matrix_to_quat, quat_from_yaw
from .topics import CHILD_BASE_LINK, FOLD_JOINT, FRAME_BASE_LINK_FRD, FRAME_IMU_FRD, FRAME_MAP_NED

_isfinite = math.isfinite
_ndarray = np.ndarray


class NonFiniteMessage(ValueError):
    """A message carries NaN/inf (or an invalid quaternion) in a field the stack uses."""


def _non_finite(name: str, *values) -> NonFiniteMessage:
    """The error for a group of values (one field) of which one is NaN/inf."""
    return NonFiniteMessage(f"{name}: non-finite value in {[float(v) for v in values]}")


def stamp_to_sec(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


#: the last second an output stamp can carry: builtin_interfaces/Time.sec is int32, and an
#: answer is stamped with the sample it answers (an input at 2^31 - 1 s would wrap to 1901)
_STAMP_SEC_MAX = 2**31 - 2


def _input_stamp(stamp: Time, name: str) -> float:
    """An input message's stamp in seconds, refused when it is not a normalised time an output
    can carry again (nanosec < 1e9, as builtin_interfaces/Time requires; sec below int32's end)."""
    if stamp.nanosec >= 1_000_000_000 or stamp.sec > _STAMP_SEC_MAX:
        raise NonFiniteMessage(f"{name}.header.stamp: not a usable time (sec {stamp.sec}, nanosec {stamp.nanosec})")
    return stamp.sec + stamp.nanosec * 1e-9


def _set_stamp(stamp: Time, t: float) -> None:
    """Write time ``t`` (s) into ``stamp``. A fraction that rounds to 1e9 ns carries into sec."""
    sec = math.floor(t)
    nanosec = int(round((t - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec += 1
        nanosec -= 1_000_000_000
    stamp.sec = sec
    stamp.nanosec = nanosec


def sec_to_stamp(t: float) -> Time:
    stamp = Time()
    _set_stamp(stamp, t)
    return stamp


def _floats(v):
    """An indexable of the numbers of ``v``: a 1-D numpy array becomes a list of Python floats."""
    return v.tolist() if type(v) is _ndarray and v.ndim == 1 else v


def _set3(m, v) -> None:
    """m.x, m.y, m.z = v[0], v[1], v[2] as floats (m: Vector3 or Point)."""
    v = _floats(v)
    m.x = float(v[0])
    m.y = float(v[1])
    m.z = float(v[2])


def _set_quat(m, q_xyzw) -> None:
    q = _floats(q_xyzw)
    m.x = float(q[0])
    m.y = float(q[1])
    m.z = float(q[2])
    m.w = float(q[3])


def _xyz(m, name: str) -> tuple[float, float, float]:
    """(m.x, m.y, m.z), or NonFiniteMessage naming ``name`` if one is NaN/inf."""
    x, y, z = m.x, m.y, m.z
    if not (_isfinite(x) and _isfinite(y) and _isfinite(z)):
        raise _non_finite(name, x, y, z)
    return x, y, z


def _unit_quat(m, name: str) -> tuple[float, float, float, float]:
    """The message quaternion (x, y, z, w) normalised; NonFiniteMessage if non-finite or norm not ~1."""
    x, y, z, w = m.x, m.y, m.z, m.w
    if not (_isfinite(x) and _isfinite(y) and _isfinite(z) and _isfinite(w)):
        raise _non_finite(name, x, y, z, w)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not 0.9 < n < 1.1:
        raise NonFiniteMessage(f"{name}: quaternion norm {n:.3f} is not ~1")
    return x / n, y / n, z / n, w / n


# --- /mocap/pose ---------------------------------------------------------------------------

def pose_from_msg(msg: PoseStamped):
    """(t, position (3,), quaternion xyzw (4,)) in the message's own convention."""
    pose = msg.pose
    p = _xyz(pose.position, "PoseStamped.pose.position")
    q = _unit_quat(pose.orientation, "PoseStamped.pose.orientation")
    return _input_stamp(msg.header.stamp, "PoseStamped"), np.array(p, dtype=float), np.array(q)


def rigid_body_pose_from_msg(msg, name: str):
    """(t, position, quaternion xyzw) of the body ``name`` in a mocap4r2_msgs/RigidBodies
    message (header + rigidbodies[].rigid_body_name/.pose), or None when it is absent (the
    body is not tracked in this frame)."""
    for rb in msg.rigidbodies:
        if rb.rigid_body_name == name:
            p = _xyz(rb.pose.position, f"RigidBodies[{name}].pose.position")
            q = _unit_quat(rb.pose.orientation, f"RigidBodies[{name}].pose.orientation")
            return _input_stamp(msg.header.stamp, "RigidBodies"), np.array(p, dtype=float), np.array(q)
    return None


def pose_to_msg(t: float, pos, q_xyzw, frame_id: str) -> PoseStamped:
    msg = PoseStamped()
    header = msg.header
    _set_stamp(header.stamp, t)
    header.frame_id = frame_id
    pose = msg.pose
    _set3(pose.position, pos)
    _set_quat(pose.orientation, q_xyzw)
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
    header = msg.header
    _set_stamp(header.stamp, d.t)
    header.frame_id = FRAME_MAP_NED
    msg.child_frame_id = FRAME_BASE_LINK_FRD
    pwc, twc = msg.pose, msg.twist
    pose, twist = pwc.pose, twc.twist
    _set3(pose.position, d.pos_ned)
    q = _floats(d.quat_xyzw)
    _set_quat(pose.orientation, q)
    # v_body = R^T v_ned, R = R(q) body -> NED (q normalised; ValueError for a zero one)
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = _matrix9(
        *_unit4(float(q[0]), float(q[1]), float(q[2]), float(q[3])))
    v = _floats(d.vel_ned)
    vx, vy, vz = float(v[0]), float(v[1]), float(v[2])
    lin = twist.linear
    lin.x = m00 * vx + m10 * vy + m20 * vz
    lin.y = m01 * vx + m11 * vy + m21 * vz
    lin.z = m02 * vx + m12 * vy + m22 * vz
    _set3(twist.angular, d.omega_frd)
    # the constructors made the covariances zero float64[36]: set the diagonals in place
    pc = pwc.covariance
    pc[0] = pc[7] = pc[14] = d.pos_var_m2
    pc[21] = pc[28] = pc[35] = 1e-3
    tc = twc.covariance
    tc[0] = tc[7] = tc[14] = d.vel_var
    tc[21] = tc[28] = tc[35] = 1e-2
    return msg


def odometry_from_msg(msg: Odometry) -> OdometryData:
    pwc, twc = msg.pose, msg.twist
    pose, twist = pwc.pose, twc.twist
    p, lin, ang = pose.position, twist.linear, twist.angular
    px, py, pz = p.x, p.y, p.z
    q = _unit_quat(pose.orientation, "Odometry.pose.orientation")
    vx, vy, vz = lin.x, lin.y, lin.z
    wx, wy, wz = ang.x, ang.y, ang.z
    if not (_isfinite(px) and _isfinite(py) and _isfinite(pz) and _isfinite(vx) and _isfinite(vy)
            and _isfinite(vz) and _isfinite(wx) and _isfinite(wy) and _isfinite(wz)):
        for group in ((px, py, pz), (vx, vy, vz), (wx, wy, wz)):
            if not all(map(_isfinite, group)):
                raise _non_finite("Odometry", *group)
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = _matrix9(*q)
    vn, ve, vd = (m00 * vx + m01 * vy + m02 * vz, m10 * vx + m11 * vy + m12 * vz, m20 * vx + m21 * vy + m22 * vz)
    if not (_isfinite(vn) and _isfinite(ve) and _isfinite(vd)):    # finite, but overflows when rotated
        raise _non_finite("Odometry.twist in NED", vn, ve, vd)
    v_ned = np.array([vn, ve, vd])
    return OdometryData(_input_stamp(msg.header.stamp, "Odometry"), np.array([px, py, pz], dtype=float), np.array(q),
                        v_ned, np.array([wx, wy, wz], dtype=float),
                        float(pwc.covariance[0]), float(twc.covariance[0]))


# --- /morpho/imu ------------------------------------------------------------------------------

def imu_to_msg(t: float, quat_fc_xyzw, omega_fc_frd, accel_fc_frd) -> Imu:
    msg = Imu()
    header = msg.header
    _set_stamp(header.stamp, t)
    header.frame_id = FRAME_IMU_FRD
    _set_quat(msg.orientation, quat_fc_xyzw)
    _set3(msg.angular_velocity, omega_fc_frd)
    _set3(msg.linear_acceleration, accel_fc_frd)
    return msg


def imu_from_msg(msg: Imu):
    """(t, quat xyzw of the flight controller FRD -> NED, omega_fc_frd, accel_fc_frd)."""
    q = _unit_quat(msg.orientation, "Imu.orientation")
    w = _xyz(msg.angular_velocity, "Imu")
    a = _xyz(msg.linear_acceleration, "Imu")
    return _input_stamp(msg.header.stamp, "Imu"), np.array(q), np.array(w, dtype=float), np.array(a, dtype=float)


# --- fold: /morpho/fold/state and /morpho/fold/setpoint ----------------------------------------

def fold_to_msg(t: float, alpha_rad: float, alpha_rate_rad_s: float = 0.0, source: str = "") -> JointState:
    """JointState of ``fold_joint``. ``source`` goes into header.frame_id and says where alpha
    comes from (``FOLD_SOURCES``: px4_output, command_model, mocap); '' = not said."""
    msg = JointState()
    _set_stamp(msg.header.stamp, t)
    msg.header.frame_id = source
    msg.name = [FOLD_JOINT]
    msg.position = [float(alpha_rad)]
    msg.velocity = [float(alpha_rate_rad_s)]
    return msg


#: header.frame_id of a message the simulator injects in the fuzz flight (morpho_sim.absurd): the
#: receivers judge it by its values like any other; only the flight analysis (flight_data) uses
#: it, to keep the injected values out of the tracking figures
INJECTED_FRAME_ID = "fuzz_injected"


#: what header.frame_id of a fold JointState says about its alpha: PX4's reported servo output
#: through the servo model (px4_bridge), the bridge's own command through the same model
#: (px4_bridge, when PX4 reports no output), or the two arm bodies of the mocap (state_estimator)
FOLD_SOURCES = ("px4_output", "command_model", "mocap")


def fold_source_from_msg(msg: JointState) -> str:
    """The fold JointState's source (one of ``FOLD_SOURCES``, or '' when not said)."""
    return msg.header.frame_id if msg.header.frame_id in FOLD_SOURCES else ""


def fold_from_msg(msg: JointState):
    """(t, alpha_rad, alpha_rate_rad_s) from a JointState carrying ``fold_joint``."""
    try:
        i = list(msg.name).index(FOLD_JOINT)
    except ValueError:
        raise NonFiniteMessage(f"JointState has no '{FOLD_JOINT}' (names: {list(msg.name)})") from None
    position = msg.position
    if i >= len(position):
        raise NonFiniteMessage("JointState fold_joint has no position")
    alpha = float(position[i])
    velocity = msg.velocity
    rate = float(velocity[i]) if i < len(velocity) else 0.0
    if not (_isfinite(alpha) and _isfinite(rate)):
        raise _non_finite("JointState.fold_joint", alpha, rate)
    return _input_stamp(msg.header.stamp, "JointState"), alpha, rate


# --- /morpho/trajectory/setpoint ---------------------------------------------------------------

@dataclass
class TrajectorySetpoint:
    t: float
    pos_ned: np.ndarray
    vel_ned: np.ndarray
    acc_ned: np.ndarray
    yaw_rad: float
    yaw_rate_rad_s: float = 0.0


def _setpoint_msg(t: float) -> tuple[MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint, Transform]:
    """A one-point, one-transform trajectory message in map_ned (time_from_start 0)."""
    msg = MultiDOFJointTrajectory()
    header = msg.header
    _set_stamp(header.stamp, t)
    header.frame_id = FRAME_MAP_NED
    msg.joint_names = [CHILD_BASE_LINK]
    pt = MultiDOFJointTrajectoryPoint()
    tf = Transform()
    pt.transforms = [tf]
    msg.points = [pt]
    return msg, pt, tf


def trajectory_setpoint_to_msg(sp: TrajectorySetpoint) -> MultiDOFJointTrajectory:
    msg, pt, tf = _setpoint_msg(sp.t)
    _set3(tf.translation, sp.pos_ned)
    _set_quat(tf.rotation, quat_from_yaw(sp.yaw_rad))
    vel, acc = Twist(), Twist()
    _set3(vel.linear, sp.vel_ned)
    vel.angular.z = float(sp.yaw_rate_rad_s)
    _set3(acc.linear, sp.acc_ned)
    pt.velocities = [vel]
    pt.accelerations = [acc]
    return msg


def _single_point(msg: MultiDOFJointTrajectory, what: str) -> MultiDOFJointTrajectoryPoint:
    if len(msg.points) < 1 or len(msg.points[0].transforms) < 1:
        raise NonFiniteMessage(f"{what}: needs one point with one transform")
    return msg.points[0]


def trajectory_setpoint_from_msg(msg: MultiDOFJointTrajectory) -> TrajectorySetpoint:
    pt = _single_point(msg, "trajectory setpoint")
    tf = pt.transforms[0]
    tr = tf.translation
    px, py, pz = tr.x, tr.y, tr.z
    q = _unit_quat(tf.rotation, "trajectory setpoint rotation")
    velocities, accelerations = pt.velocities, pt.accelerations
    if velocities:
        lin = velocities[0].linear
        vx, vy, vz = lin.x, lin.y, lin.z
        yaw_rate = float(velocities[0].angular.z)
    else:
        vx = vy = vz = yaw_rate = 0.0
    if accelerations:
        lin = accelerations[0].linear
        ax, ay, az = lin.x, lin.y, lin.z
    else:
        ax = ay = az = 0.0
    if not (_isfinite(px) and _isfinite(py) and _isfinite(pz) and _isfinite(vx) and _isfinite(vy)
            and _isfinite(vz) and _isfinite(ax) and _isfinite(ay) and _isfinite(az) and _isfinite(yaw_rate)):
        for group in ((px, py, pz), (vx, vy, vz), (ax, ay, az), (yaw_rate,)):
            if not all(map(_isfinite, group)):
                raise _non_finite("trajectory setpoint", *group)
    return TrajectorySetpoint(_input_stamp(msg.header.stamp, "trajectory setpoint"), np.array([px, py, pz], dtype=float),
                              np.array([vx, vy, vz], dtype=float), np.array([ax, ay, az], dtype=float),
                              _yaw4(*q), yaw_rate)


# --- /morpho/attitude/setpoint ------------------------------------------------------------------

@dataclass
class AttitudeSetpoint:
    t: float
    R_des: np.ndarray           # body FRD -> NED
    f_des_over_m_ned: np.ndarray
    vel_ned: np.ndarray | None = None   # the odometry velocity the setpoint answers (failsafe's vz start)


def attitude_setpoint_to_msg(sp: AttitudeSetpoint) -> MultiDOFJointTrajectory:
    msg, pt, tf = _setpoint_msg(sp.t)
    # translation stays (0, 0, 0); ValueError for a reflection, as scipy's from_matrix
    _set_quat(tf.rotation, matrix_to_quat(sp.R_des))
    acc = Twist()
    _set3(acc.linear, sp.f_des_over_m_ned)
    vel = Twist()
    if sp.vel_ned is not None:
        _set3(vel.linear, sp.vel_ned)
    pt.velocities = [vel]
    pt.accelerations = [acc]
    return msg


def attitude_setpoint_from_msg(msg: MultiDOFJointTrajectory) -> AttitudeSetpoint:
    pt = _single_point(msg, "attitude setpoint")
    q = _unit_quat(pt.transforms[0].rotation, "attitude setpoint rotation")
    if not pt.accelerations:
        raise NonFiniteMessage("attitude setpoint: accelerations[0].linear (f_des / m) missing")
    f = _xyz(pt.accelerations[0].linear, "attitude setpoint f_des/m")
    vel = np.array(_xyz(pt.velocities[0].linear, "attitude setpoint velocity"), dtype=float) if pt.velocities else None
    return AttitudeSetpoint(_input_stamp(msg.header.stamp, "attitude setpoint"), np.array(_matrix9(*q)).reshape(3, 3),
                            np.array(f, dtype=float), vel)


# --- /morpho/wrench/setpoint ----------------------------------------------------------------------

def wrench_to_msg(t: float, thrust_n: float, torque_frd) -> WrenchStamped:
    """force.z = -T (thrust acts along -z of FRD), torque = tau_des, frame base_link_frd."""
    msg = WrenchStamped()
    header = msg.header
    _set_stamp(header.stamp, t)
    header.frame_id = FRAME_BASE_LINK_FRD
    wrench = msg.wrench
    wrench.force.z = -float(thrust_n)
    _set3(wrench.torque, torque_frd)
    return msg


def wrench_from_msg(msg: WrenchStamped):
    """(t, thrust_n >= 0, torque_frd (3,))."""
    wrench = msg.wrench
    f = wrench.force
    tq = wrench.torque
    fx, fy, fz = f.x, f.y, f.z
    tx, ty, tz = tq.x, tq.y, tq.z
    if not (_isfinite(fx) and _isfinite(fy) and _isfinite(fz) and _isfinite(tx) and _isfinite(ty) and _isfinite(tz)):
        for group in ((fx, fy, fz), (tx, ty, tz)):
            if not all(map(_isfinite, group)):
                raise _non_finite("WrenchStamped", *group)
    return _input_stamp(msg.header.stamp, "WrenchStamped"), float(-fz), np.array([tx, ty, tz], dtype=float)
