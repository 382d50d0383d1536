"""Message converters: round trips in the contract's frames, and NaN/inf rejection."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from morpho_msgs_py import convert as c


def test_odometry_round_trip_twist_in_child_frame():
    q = Rotation.from_euler("ZYX", [0.7, 0.1, -0.2]).as_quat()
    d = c.OdometryData(12.25, np.array([1.0, 2.0, -1.2]), q, np.array([0.5, -0.3, 0.1]), np.array([0.01, 0.02, 0.3]))
    msg = c.odometry_to_msg(d)
    assert msg.header.frame_id == "map_ned" and msg.child_frame_id == "base_link_frd"
    R = Rotation.from_quat(q).as_matrix()
    assert [msg.twist.twist.linear.x, msg.twist.twist.linear.y, msg.twist.twist.linear.z] == pytest.approx(R.T @ d.vel_ned)
    back = c.odometry_from_msg(msg)
    assert back.t == pytest.approx(12.25)
    assert back.vel_ned == pytest.approx(d.vel_ned) and back.pos_ned == pytest.approx(d.pos_ned)
    assert back.omega_frd == pytest.approx(d.omega_frd)


def test_setpoints_round_trip():
    sp = c.TrajectorySetpoint(3.5, np.array([1, 2, -1.2]), np.array([0.1, 0, 0]), np.array([0, 0.2, 0]), -2.5, 0.1)
    back = c.trajectory_setpoint_from_msg(c.trajectory_setpoint_to_msg(sp))
    assert back.yaw_rad == pytest.approx(-2.5) and back.acc_ned == pytest.approx(sp.acc_ned)
    assert back.yaw_rate_rad_s == pytest.approx(0.1)
    R = Rotation.from_euler("ZYX", [0.3, 0.2, 0.1]).as_matrix()
    att = c.attitude_setpoint_from_msg(c.attitude_setpoint_to_msg(c.AttitudeSetpoint(1.0, R, np.array([0.5, 0.0, -9.8]))))
    assert att.R_des == pytest.approx(R) and att.f_des_over_m_ned == pytest.approx([0.5, 0.0, -9.8])
    t, T, tau = c.wrench_from_msg(c.wrench_to_msg(2.0, 17.6, [0.1, -0.2, 0.01]))
    assert T == pytest.approx(17.6) and tau == pytest.approx([0.1, -0.2, 0.01])
    assert c.fold_from_msg(c.fold_to_msg(1.0, 0.8, 0.2))[1:] == pytest.approx((0.8, 0.2))


def test_stamp_conversion():
    assert c.stamp_to_sec(c.sec_to_stamp(1234.987654321)) == pytest.approx(1234.987654321, abs=1e-9)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_fields_are_rejected(bad):
    with pytest.raises(c.NonFiniteMessage):
        c.wrench_from_msg(c.wrench_to_msg(0.0, bad, [0, 0, 0]))
    with pytest.raises(c.NonFiniteMessage):
        c.pose_from_msg(c.pose_to_msg(0.0, [0, bad, 0], [0, 0, 0, 1], "world"))
    sp = c.TrajectorySetpoint(0.0, np.zeros(3), np.array([bad, 0, 0]), np.zeros(3), 0.0)
    with pytest.raises(c.NonFiniteMessage):
        c.trajectory_setpoint_from_msg(c.trajectory_setpoint_to_msg(sp))
    with pytest.raises(c.NonFiniteMessage):
        c.fold_from_msg(c.fold_to_msg(0.0, bad))


def test_malformed_messages_are_rejected():
    with pytest.raises(c.NonFiniteMessage, match="quaternion norm"):
        c.pose_from_msg(c.pose_to_msg(0.0, [0, 0, 0], [0, 0, 0, 0], "world"))
    js = c.fold_to_msg(0.0, 0.1)
    js.name = ["other"]
    with pytest.raises(c.NonFiniteMessage, match="fold_joint"):
        c.fold_from_msg(js)
    empty = c.trajectory_setpoint_to_msg(c.TrajectorySetpoint(0.0, np.zeros(3), np.zeros(3), np.zeros(3), 0.0))
    empty.points = []
    with pytest.raises(c.NonFiniteMessage):
        c.trajectory_setpoint_from_msg(empty)


def _rigid_bodies(t, bodies):
    """A stand-in with mocap4r2_msgs/RigidBodies' fields (header, rigidbodies[].rigid_body_name,
    .pose.position, .pose.orientation): the message package is not installable here."""
    from types import SimpleNamespace as NS

    from geometry_msgs.msg import Point, Quaternion

    header = NS(stamp=c.sec_to_stamp(t))
    return NS(header=header, rigidbodies=[
        NS(rigid_body_name=name, pose=NS(position=Point(x=p[0], y=p[1], z=p[2]),
                                         orientation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])))
        for name, p, q in bodies])


def test_rigid_body_pose_is_picked_by_name():
    q = Rotation.from_euler("z", 30, degrees=True).as_quat()
    msg = _rigid_bodies(12.5, [("3", [9.0, 9.0, 9.0], [0, 0, 0, 1]), ("1", [1.0, 2.0, 0.5], q)])
    t, pos, quat = c.rigid_body_pose_from_msg(msg, "1")
    assert t == pytest.approx(12.5) and pos.tolist() == [1.0, 2.0, 0.5]
    assert np.allclose(quat, q)
    assert c.rigid_body_pose_from_msg(msg, "7") is None          # not tracked in this frame
    bad = _rigid_bodies(1.0, [("1", [math.nan, 0.0, 0.0], [0, 0, 0, 1])])
    with pytest.raises(c.NonFiniteMessage, match=r"RigidBodies\[1\]"):
        c.rigid_body_pose_from_msg(bad, "1")
