"""The loops' message adapters: what one loop sends is what the next loop's method gets."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from morpho_control import adapters
from morpho_control.estimator import Estimate
from morpho_control.loops import AttitudeCommand, WrenchCommand
from morpho_control.params import attitude_specs, build_attitude_loop
from morpho_model.vehicle import load_vehicle
from morpho_msgs_py import convert
from morpho_msgs_py.diagnostics import status_msg
from morpho_msgs_py.param_spec import defaults

V = load_vehicle()
R_TILT = Rotation.from_euler("xyz", [0.1, -0.05, 0.3]).as_matrix()


def test_position_answer_reaches_the_attitude_loop_with_its_velocity():
    cmd = AttitudeCommand(R_TILT, np.array([0.5, -0.2, -9.9]), np.array([0.3, -0.1, 0.05]))
    t, R_des, f, vel = adapters.attitude_setpoint_args(adapters.attitude_setpoint_msg(12.5, cmd))
    assert t == pytest.approx(12.5) and R_des == pytest.approx(R_TILT, abs=1e-9)
    assert f == pytest.approx(cmd.f_des_over_m_ned) and vel == pytest.approx(cmd.vel_ned)
    # the attitude loop's safe descent learns from that velocity (the replay used to drop it)
    loop = build_attitude_loop(V, defaults(attitude_specs(V)))
    loop.on_setpoint(t, R_des, f, vel)
    loop.vspeed.start(t + 0.2)                  # the safe descent starts from the last velocity
    assert loop.vspeed.vel_ned == pytest.approx(cmd.vel_ned)


def test_wrench_odometry_and_imu_round_trip():
    t, thrust, torque = convert.wrench_from_msg(adapters.wrench_msg(3.25, WrenchCommand(7.5, np.array([0.1, -0.2, 0.03]), False)))
    assert (t, thrust) == pytest.approx((3.25, 7.5)) and torque == pytest.approx([0.1, -0.2, 0.03])
    q = Rotation.from_matrix(R_TILT).as_quat()
    e = Estimate(4.0, "tracking", np.array([1.0, 2.0, -1.5]), np.array([0.2, 0.0, -0.1]), q,
                 np.array([0.01, 0.02, -0.03]), 1e-6, 1e-4, 0.0)
    t, pos, vel, quat = adapters.odometry_args(adapters.odometry_msg(e))
    assert t == pytest.approx(4.0) and pos == pytest.approx(e.pos_ned) and vel == pytest.approx(e.vel_ned)
    assert abs(float(np.dot(quat, q))) == pytest.approx(1.0, abs=1e-9)
    t, q_fc, w, a = adapters.imu_args(convert.imu_to_msg(5.0, q, [0.1, 0.2, 0.3], [0.0, 0.0, -9.8]))
    assert t == pytest.approx(5.0) and w == pytest.approx([0.1, 0.2, 0.3]) and a == pytest.approx([0, 0, -9.8])


def test_armed_fold_and_mocap_inputs():
    assert adapters.armed_args(status_msg(1.0, "px4", "ok", "", {"armed": "true"})) == (True,)
    assert adapters.armed_args(status_msg(1.0, "px4", "ok", "", {"armed": "false"})) == (False,)
    assert adapters.armed_args(status_msg(1.0, "px4", "ok", "", {"mode": "OFFBOARD"})) is None
    assert adapters.fold_args(convert.fold_to_msg(2.0, 0.7)) == pytest.approx((0.7,))
    with pytest.raises(adapters.NonFiniteMessage):
        adapters.fold_args(convert.fold_to_msg(2.0, math.nan))
    # ENU pose 1 m east, 2 m up, facing east -> NED (0, 1, -2), yaw 90 deg east of north
    msg = convert.pose_to_msg(6.0, [1.0, 0.0, 2.0], [0.0, 0.0, 0.0, 1.0], "map")
    t, pos_ned, q_ned_frd = adapters.mocap_pose_args(msg, "enu")
    assert t == pytest.approx(6.0) and pos_ned == pytest.approx([0.0, 1.0, -2.0])
    yaw = Rotation.from_quat(q_ned_frd).as_euler("ZYX")[0]
    assert yaw == pytest.approx(math.pi / 2)
