"""Frame conversions on every edge the simulated PX4 and the bridge touch.

* mocap out (sim): NED/FRD -> ENU/FLU (z up), the rigid body on the lower arm;
* PX4 telemetry (sim): attitude and gyro of the flight controller, i.e. the body yawed by alpha/2;
* PX4 setpoints and ODOMETRY (bridge): body -> FC frame, so that EKF2's own IMU and the
  vision attitude agree.
"""
import math
import os

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from morpho_model.vehicle import load_vehicle  # noqa: E402
from morpho_msgs_py import frames  # noqa: E402
from morpho_mavlink_bridge.scaling import odometry_fc  # noqa: E402
from morpho_sim.px4_sitl import Px4Sitl, SitlConfig  # noqa: E402


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


def test_enu_flu_mocap_of_a_known_attitude():
    """Heading east, nose 10 deg up, 2 m up: ENU position (E, N, U), FLU axes in ENU."""
    p_ned = np.array([1.0, 3.0, -2.0])
    R_ned_frd = Rotation.from_euler("ZYX", [math.pi / 2, math.radians(10), 0.0]).as_matrix()
    p_enu = frames.position_from_ned(p_ned, "enu")
    np.testing.assert_allclose(p_enu, [3.0, 1.0, 2.0])
    q_enu_flu = frames.quat_from_ned_frd(Rotation.from_matrix(R_ned_frd).as_quat(), "enu")
    R = Rotation.from_quat(q_enu_flu).as_matrix()
    nose, left, up = R[:, 0], R[:, 1], R[:, 2]
    c, s = math.cos(math.radians(10)), math.sin(math.radians(10))
    np.testing.assert_allclose(nose, [c, 0.0, s], atol=1e-12)          # east and up
    np.testing.assert_allclose(left, [0.0, 1.0, 0.0], atol=1e-12)      # heading east: left is north
    np.testing.assert_allclose(up, [-s, 0.0, c], atol=1e-12)
    # and back, as the state estimator reads it
    back = frames.quat_to_ned_frd(q_enu_flu, "enu")
    assert abs(abs(np.dot(back, Rotation.from_matrix(R_ned_frd).as_quat())) - 1.0) < 1e-12
    np.testing.assert_allclose(frames.position_to_ned(p_enu, "enu"), p_ned)


@pytest.mark.parametrize("convention", frames.CONVENTIONS)
def test_every_mocap_convention_round_trips(convention):
    rng = np.random.default_rng(4)
    for _ in range(20):
        q = Rotation.random(random_state=rng).as_quat()
        p = rng.normal(size=3)
        q2 = frames.quat_to_ned_frd(frames.quat_from_ned_frd(q, convention), convention)
        assert abs(abs(np.dot(q, q2)) - 1.0) < 1e-12
        np.testing.assert_allclose(frames.position_to_ned(frames.position_from_ned(p, convention), convention), p)


def telemetry(sitl):
    p = mav.MAVLink(None)
    out = {}
    for m in sitl.drain():
        for d in p.parse_buffer(m.pack(sitl.enc)) or []:
            out[d.get_type()] = d
    return out


@pytest.mark.parametrize("alpha", [0.0, 0.8, math.pi / 2])
def test_px4_telemetry_is_in_the_flight_controller_frame(vehicle, alpha):
    yaw_body = 0.3
    s = Px4Sitl(vehicle, SitlConfig(sensor_noise=False, initial_alpha_rad=alpha, initial_yaw_rad=yaw_body,
                                    initial_pos_ned=(0.0, 0.0, -5.0)))
    s.plant.reset((0.0, 0.0, -5.0), yaw_body, alpha, omega_frd=(0.5, 0.0, 0.0))
    s.step(1)
    tel = telemetry(s)
    a = tel["ATTITUDE_QUATERNION"]
    yaw_fc = Rotation.from_quat([a.q2, a.q3, a.q4, a.q1]).as_euler("ZYX")[0]
    assert yaw_fc == pytest.approx(yaw_body + alpha / 2, abs=1e-3)
    imu = tel["HIGHRES_IMU"]
    # a body roll rate p shows on the FC gyro as Rz(alpha/2)^T (p, 0, 0)
    expected = 0.5 * np.array([math.cos(alpha / 2), -math.sin(alpha / 2), 0.0])
    np.testing.assert_allclose([imu.xgyro, imu.ygyro, imu.zgyro], expected, atol=2e-3)
    np.testing.assert_allclose([a.rollspeed, a.pitchspeed, a.yawspeed], expected, atol=2e-3)


@pytest.mark.parametrize("alpha", [0.0, 0.8, math.pi / 2])
def test_bridge_odometry_attitude_is_what_px4s_own_imu_sees(vehicle, alpha):
    """EKF2 fuses the vision attitude with its IMU: the ODOMETRY quaternion must be the FC's."""
    s = Px4Sitl(vehicle, SitlConfig(sensor_noise=False, initial_alpha_rad=alpha))
    R_body = Rotation.from_euler("ZYX", [0.7, 0.2, -0.1]).as_matrix()
    s.plant.reset((0.0, 0.0, -3.0), 0.0, alpha, quat_xyzw=Rotation.from_matrix(R_body).as_quat())
    alpha = s.plant.state.alpha_rad          # the servo model's alpha (linkage table, ~1e-6 off)
    f = odometry_fc(s.plant.state.pos_ned, s.plant.state.quat_xyzw, [0, 0, 0], s.plant.omega_frd, alpha)
    w, x, y, z = f["q"]
    np.testing.assert_allclose(Rotation.from_quat([x, y, z, w]).as_matrix(), s.plant.R_fc, atol=1e-9)
    # the mocap marker (lower arm) is the FC frame too: the sim publishes plant.R_fc
    np.testing.assert_allclose(s.plant.R_fc, R_body @ Rotation.from_euler("z", alpha / 2).as_matrix(), atol=1e-9)
