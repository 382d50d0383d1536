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
