"""Every converter of the real-time path: round trips with the rotation math checked against
scipy, NaN/inf rejection of every field each ``*_from_msg`` uses (exception type and text,
naming the field, as before), and messages that pass rosidl's own field checks."""
import math
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from morpho_msgs_py import convert as c

Q = Rotation.from_euler("ZYX", [0.7, 0.1, -0.2]).as_quat()
T = 12.345678


def test_imu_round_trip():
    msg = c.imu_to_msg(T, Q, np.array([0.01, 0.02, 0.3]), [0.1, -0.2, -9.7])
    assert msg.header.frame_id == "imu_frd"
    t, q, w, a = c.imu_from_msg(msg)
    assert t == pytest.approx(T, abs=1e-9)
    np.testing.assert_allclose(q, Q, atol=1e-15)
    assert w.tolist() == [0.01, 0.02, 0.3] and a.tolist() == [0.1, -0.2, -9.7]
    assert all(x.dtype == np.float64 for x in (q, w, a))


def test_pose_round_trip_and_normalisation():
    msg = c.pose_to_msg(T, np.array([1.0, 2.0, -1.2]), 1.05 * Q, "world")
    assert msg.header.frame_id == "world" and msg.pose.orientation.w == pytest.approx(1.05 * Q[3])
    t, p, q = c.pose_from_msg(msg)
    assert p.tolist() == [1.0, 2.0, -1.2] and t == pytest.approx(T, abs=1e-9)
    np.testing.assert_allclose(q, Q, atol=1e-15)          # normalised on reading, as before


@pytest.mark.parametrize("seed", range(5))
def test_odometry_round_trip_against_scipy(seed):
    rng = np.random.default_rng(seed)
    q = Rotation.random(random_state=rng).as_quat()
    d = c.OdometryData(T, rng.normal(size=3), q, rng.normal(size=3), rng.normal(size=3), 2e-4, 3e-2)
    msg = c.odometry_to_msg(d)
    R = Rotation.from_quat(q).as_matrix()
    lin = msg.twist.twist.linear
    np.testing.assert_allclose([lin.x, lin.y, lin.z], R.T @ d.vel_ned, rtol=0, atol=1e-14)
    pc, tc = np.asarray(msg.pose.covariance), np.asarray(msg.twist.covariance)
    assert pc.dtype == np.float64 and pc.shape == (36,) and tc.shape == (36,)
    assert np.diag(pc.reshape(6, 6)).tolist() == [2e-4] * 3 + [1e-3] * 3
    assert np.diag(tc.reshape(6, 6)).tolist() == [3e-2] * 3 + [1e-2] * 3
    assert np.count_nonzero(pc) == 6 and np.count_nonzero(tc) == 6
    back = c.odometry_from_msg(msg)
    np.testing.assert_allclose(back.vel_ned, d.vel_ned, rtol=0, atol=1e-14)
    assert back.pos_ned.tolist() == d.pos_ned.tolist() and back.omega_frd.tolist() == d.omega_frd.tolist()
    np.testing.assert_allclose(back.quat_xyzw, q, atol=1e-15)
    assert (back.pos_var_m2, back.vel_var) == (2e-4, 3e-2)
    # each message owns its covariance arrays
    assert c.odometry_to_msg(d).pose.covariance is not msg.pose.covariance


def test_odometry_to_msg_normalises_for_the_twist_and_rejects_a_zero_quaternion():
    d = c.OdometryData(0.0, np.zeros(3), 2.0 * Q, np.array([1.0, 0, 0]), np.zeros(3))
    lin = c.odometry_to_msg(d).twist.twist.linear
    np.testing.assert_allclose([lin.x, lin.y, lin.z], Rotation.from_quat(Q).as_matrix().T @ [1.0, 0, 0], atol=1e-15)
    with pytest.raises(ValueError, match="zero norm"):                 # as scipy's from_quat did
        c.odometry_to_msg(c.OdometryData(0.0, np.zeros(3), np.zeros(4), np.zeros(3), np.zeros(3)))


@pytest.mark.parametrize("yaw", [-2.5, 0.0, 1.0, 3.5, -4.0])
def test_trajectory_setpoint_round_trip(yaw):
    sp = c.TrajectorySetpoint(3.5, np.array([1.0, 2, -1.2]), np.array([0.1, 0, 0]), np.array([0, 0.2, 0]), yaw, 0.1)
    msg = c.trajectory_setpoint_to_msg(sp)
    pt = msg.points[0]
    r = pt.transforms[0].rotation
    np.testing.assert_allclose([r.x, r.y, r.z, r.w], Rotation.from_euler("z", yaw).as_quat(), rtol=0, atol=1e-15)
    assert pt.velocities[0].angular.z == 0.1 and pt.time_from_start.sec == 0 and pt.time_from_start.nanosec == 0
    assert msg.joint_names == ["base_link"] and msg.header.frame_id == "map_ned"
    back = c.trajectory_setpoint_from_msg(msg)
    assert back.yaw_rad == pytest.approx((yaw + math.pi) % (2 * math.pi) - math.pi, abs=1e-14)
    assert back.pos_ned.tolist() == [1.0, 2, -1.2] and back.vel_ned.tolist() == [0.1, 0, 0]
    assert back.acc_ned.tolist() == [0, 0.2, 0] and back.yaw_rate_rad_s == 0.1


def test_trajectory_setpoint_yaw_of_a_tilted_rotation_is_scipys_zyx_yaw():
    rng = np.random.default_rng(7)
    msg = c.trajectory_setpoint_to_msg(c.TrajectorySetpoint(0.0, np.zeros(3), np.zeros(3), np.zeros(3), 0.0))
    for q in Rotation.random(50, random_state=rng).as_quat():
        r = msg.points[0].transforms[0].rotation
        r.x, r.y, r.z, r.w = q.tolist()
        assert c.trajectory_setpoint_from_msg(msg).yaw_rad == pytest.approx(
            Rotation.from_quat(q).as_euler("ZYX")[0], abs=1e-14)


def test_trajectory_setpoint_without_velocities_or_accelerations():
    msg = c.trajectory_setpoint_to_msg(c.TrajectorySetpoint(0.0, np.ones(3), np.ones(3), np.ones(3), 0.3, 0.2))
    msg.points[0].velocities = []
    msg.points[0].accelerations = []
    back = c.trajectory_setpoint_from_msg(msg)
    assert back.vel_ned.tolist() == [0, 0, 0] and back.acc_ned.tolist() == [0, 0, 0] and back.yaw_rate_rad_s == 0.0


@pytest.mark.parametrize("seed", range(5))
def test_attitude_setpoint_round_trip_against_scipy(seed):
    rng = np.random.default_rng(seed)
    R = Rotation.random(random_state=rng).as_matrix()
    msg = c.attitude_setpoint_to_msg(c.AttitudeSetpoint(1.0, R, np.array([0.5, 0.0, -9.8])))
    pt = msg.points[0]
    r, tr = pt.transforms[0].rotation, pt.transforms[0].translation
    # the same quaternion scipy's from_matrix(R).as_quat() gave, sign included
    np.testing.assert_allclose([r.x, r.y, r.z, r.w], Rotation.from_matrix(R).as_quat(), rtol=0, atol=1e-15)
    assert [tr.x, tr.y, tr.z] == [0.0, 0.0, 0.0] and len(pt.velocities) == 1
    back = c.attitude_setpoint_from_msg(msg)
    np.testing.assert_allclose(back.R_des, R, rtol=0, atol=1e-14)
    assert back.R_des.shape == (3, 3) and back.f_des_over_m_ned.tolist() == [0.5, 0.0, -9.8]


def test_attitude_setpoint_to_msg_rejects_a_reflection_like_scipy():
    with pytest.raises(ValueError, match="Non-positive determinant"):
        c.attitude_setpoint_to_msg(c.AttitudeSetpoint(0.0, np.diag([1.0, 1.0, -1.0]), np.zeros(3)))


def test_wrench_and_fold_round_trips():
    msg = c.wrench_to_msg(2.0, 17.6, np.array([0.1, -0.2, 0.01]))
    f = msg.wrench.force
    assert [f.x, f.y, f.z] == [0.0, 0.0, -17.6] and msg.header.frame_id == "base_link_frd"
    t, thrust, tau = c.wrench_from_msg(msg)
    assert (t, thrust, tau.tolist()) == (2.0, 17.6, [0.1, -0.2, 0.01])
    js = c.fold_to_msg(1.5, 0.8, 0.2)
    assert list(js.name) == ["fold_joint"]
    assert c.fold_from_msg(js) == (1.5, 0.8, 0.2)
    js.velocity = []
    assert c.fold_from_msg(js) == (1.5, 0.8, 0.0)


def test_sec_to_stamp_carries_a_rounded_up_fraction():
    """A time within 0.5 ns below a whole second used to lose that second (sec=k-1, nanosec=0)."""
    for t, (sec, ns) in ((2.9999999999999996, (3, 0)), (1.9999999996, (2, 0)), (1.9999999994, (1, 999999999)),
                         (0.0, (0, 0)), (12.25, (12, 250000000)), (-0.5, (-1, 500000000)), (-1e-10, (0, 0))):
        st = c.sec_to_stamp(t)
        assert (st.sec, st.nanosec) == (sec, ns), t
        assert isinstance(st.sec, int) and isinstance(st.nanosec, int)
    for t in np.linspace(-3.0, 1000.0, 2001):
        assert c.stamp_to_sec(c.sec_to_stamp(t)) == pytest.approx(t, abs=1e-9)


# --- NaN / inf rejection: every field each *_from_msg uses --------------------------------------

def _imu():
    return c.imu_to_msg(T, Q, [0.01, 0.02, 0.3], [0.1, -0.2, -9.7])


def _odom():
    return c.odometry_to_msg(c.OdometryData(T, np.array([1.0, 2, -1.2]), Q, np.array([0.5, -0.3, 0.1]),
                                            np.array([0.01, 0.02, 0.3])))


def _traj():
    return c.trajectory_setpoint_to_msg(c.TrajectorySetpoint(T, np.array([1.0, 2, -1.2]), np.array([0.1, 0, 0]),
                                                             np.array([0, 0.2, 0]), 0.5, 0.1))


def _att():
    return c.attitude_setpoint_to_msg(c.AttitudeSetpoint(T, Rotation.from_quat(Q).as_matrix(), np.array([0.5, 0, -9.8])))


# (message factory, converter, path of the field's sub-message, its components, name in the error)
FIELDS = [
    (_imu, c.imu_from_msg, "orientation", "xyzw", "Imu.orientation"),
    (_imu, c.imu_from_msg, "angular_velocity", "xyz", "Imu"),
    (_imu, c.imu_from_msg, "linear_acceleration", "xyz", "Imu"),
    (_odom, c.odometry_from_msg, "pose.pose.position", "xyz", "Odometry"),
    (_odom, c.odometry_from_msg, "pose.pose.orientation", "xyzw", "Odometry.pose.orientation"),
    (_odom, c.odometry_from_msg, "twist.twist.linear", "xyz", "Odometry"),
    (_odom, c.odometry_from_msg, "twist.twist.angular", "xyz", "Odometry"),
    (lambda: c.pose_to_msg(T, [1.0, 2, 3], Q, "world"), c.pose_from_msg, "pose.position", "xyz",
     "PoseStamped.pose.position"),
    (lambda: c.pose_to_msg(T, [1.0, 2, 3], Q, "world"), c.pose_from_msg, "pose.orientation", "xyzw",
     "PoseStamped.pose.orientation"),
    (_traj, c.trajectory_setpoint_from_msg, "points.0.transforms.0.translation", "xyz", "trajectory setpoint"),
    (_traj, c.trajectory_setpoint_from_msg, "points.0.transforms.0.rotation", "xyzw", "trajectory setpoint rotation"),
    (_traj, c.trajectory_setpoint_from_msg, "points.0.velocities.0.linear", "xyz", "trajectory setpoint"),
    (_traj, c.trajectory_setpoint_from_msg, "points.0.velocities.0.angular", "z", "trajectory setpoint"),
    (_traj, c.trajectory_setpoint_from_msg, "points.0.accelerations.0.linear", "xyz", "trajectory setpoint"),
    (_att, c.attitude_setpoint_from_msg, "points.0.transforms.0.rotation", "xyzw", "attitude setpoint rotation"),
    (_att, c.attitude_setpoint_from_msg, "points.0.accelerations.0.linear", "xyz", "attitude setpoint f_des/m"),
    (lambda: c.wrench_to_msg(T, 17.6, [0.1, -0.2, 0.01]), c.wrench_from_msg, "wrench.force", "xyz", "WrenchStamped"),
    (lambda: c.wrench_to_msg(T, 17.6, [0.1, -0.2, 0.01]), c.wrench_from_msg, "wrench.torque", "xyz", "WrenchStamped"),
]


def _walk(msg, path):
    for step in path.split("."):
        msg = msg[int(step)] if step.isdigit() else getattr(msg, step)
    return msg


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("make, convert, path, comps, name", FIELDS, ids=[f"{f[1].__name__}:{f[2]}" for f in FIELDS])
def test_every_used_field_rejects_non_finite(make, convert, path, comps, name, bad):
    for comp in comps:
        msg = make()
        field = _walk(msg, path)
        setattr(field, comp, bad)
        with pytest.raises(c.NonFiniteMessage) as exc:
            convert(msg)
        # the text names the field and lists its values, exactly as before
        group = [getattr(field, k) for k in comps] if comps != "z" else [getattr(field, "z")]
        assert str(exc.value) == f"{name}: non-finite value in {group}"


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_fold_rejects_non_finite(bad):
    for alpha, rate in ((bad, 0.2), (0.8, bad)):
        with pytest.raises(c.NonFiniteMessage) as exc:
            c.fold_from_msg(c.fold_to_msg(0.0, alpha, rate))
        assert str(exc.value) == f"JointState.fold_joint: non-finite value in {[alpha, rate]}"


def test_the_first_bad_field_is_reported_first():
    msg = _odom()
    msg.pose.pose.position.x = math.nan
    msg.pose.pose.orientation.w = math.nan
    with pytest.raises(c.NonFiniteMessage, match="^Odometry.pose.orientation: "):   # quaternion checked first
        c.odometry_from_msg(msg)
    msg = _odom()
    msg.twist.twist.angular.z = math.inf
    lin = msg.twist.twist.linear
    lin.x, lin.y, lin.z = 0.5, math.nan, 0.1
    with pytest.raises(c.NonFiniteMessage, match=r"^Odometry: non-finite value in \[0.5, nan, 0.1\]$"):
        c.odometry_from_msg(msg)
    msg = c.pose_to_msg(0.0, [math.nan, 0, 0], [0, 0, 0, 0], "world")
    with pytest.raises(c.NonFiniteMessage, match="^PoseStamped.pose.position"):     # position first
        c.pose_from_msg(msg)


def test_quaternion_norm_is_checked():
    msg = _imu()
    msg.orientation.w = 3.0
    with pytest.raises(c.NonFiniteMessage, match=r"^Imu.orientation: quaternion norm 3\.\d{3} is not ~1$"):
        c.imu_from_msg(msg)


def test_messages_pass_rosidls_field_checks(monkeypatch):
    """With ROS_PYTHON_CHECK_FIELDS=1 the generated setters assert every type and range."""
    for name, mod in list(sys.modules.items()):
        if ".msg._" in name and hasattr(mod, "ros_python_check_fields"):
            monkeypatch.setattr(mod, "ros_python_check_fields", "1")
    msgs = [_imu(), _odom(), _traj(), _att(), c.pose_to_msg(T, np.array([1.0, 2, 3]), Q, "w"),
            c.wrench_to_msg(T, 17.6, np.array([0.1, -0.2, 0.01])), c.fold_to_msg(T, 0.8, 0.2), c.sec_to_stamp(T)]
    assert msgs[0]._check_fields and msgs[0].orientation._check_fields and msgs[-1]._check_fields
    assert c.imu_from_msg(msgs[0])[0] == pytest.approx(T, abs=1e-9)
