"""Numbers in the setpoints: wrench -> controls, attitude targets with the alpha/2 yaw, odometry."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from morpho_model.frames import quat_xyzw_to_R
from morpho_model.geometry import effectiveness_matrix
from morpho_model.vehicle import load_vehicle
from morpho_mavlink_bridge.scaling import (ActuatorScaling, RateLimiter, RatePGains,
                                           attitude_target, odometry_fc, quat_wxyz, rates_target, urt21)


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="module")
def scaling(vehicle):
    return ActuatorScaling(vehicle)


def test_hover_wrench_gives_the_closed_form_throttle(vehicle, scaling):
    """Equal rotor thrusts W / (4 cos delta) hold the weight; PX4's linear thrust model
    T_i = T_min + u (T_max - T_min) then fixes the throttle."""
    r = vehicle.rotors
    per_rotor = vehicle.weight_n / (4.0 * math.cos(vehicle.geometry.motor_tilt_rad))
    expected = (per_rotor - r.thrust_min_n) / (r.thrust_max_n - r.thrust_min_n)
    c, sat = scaling.controls(vehicle.weight_n, [0.0, 0.0, 0.0])
    assert not sat
    np.testing.assert_allclose(c, [0.0, 0.0, 0.0, expected], atol=1e-12)
    assert expected == pytest.approx(0.4766, abs=1e-4)


def test_yaw_torque_gives_the_closed_form_yaw_control(vehicle, scaling):
    """Yaw moves thrust between the spin pairs; only the reaction moments K_m cos(delta) T_i
    make yaw torque, so tau_z = 4 K_m cos(delta) (T_max - T_min) * yaw."""
    r = vehicle.rotors
    k = 4.0 * r.moment_coefficient_m * math.cos(vehicle.geometry.motor_tilt_rad) * (r.thrust_max_n - r.thrust_min_n)
    c, _ = scaling.controls(vehicle.weight_n, [0.0, 0.0, 0.2])
    np.testing.assert_allclose(c[:3], [0.0, 0.0, 0.2 / k], atol=1e-12)


@pytest.mark.parametrize("torque", [[0.3, 0.0, 0.0], [0.0, -0.4, 0.0], [0.2, 0.25, -0.1], [-1.0, 0.5, 0.05]])
def test_known_wrench_round_trips_through_px4_mixing(vehicle, scaling, torque):
    """PX4 mixing the controls at alpha = 0 reproduces the wrench exactly (unsaturated)."""
    thrust = 0.9 * vehicle.weight_n
    c, sat = scaling.controls(thrust, torque)
    assert not sat
    assert np.all(np.abs(c[:3]) <= 1.0) and 0.0 <= c[3] <= 1.0
    got = effectiveness_matrix(0.0, vehicle) @ scaling.mixer.mix(c)
    np.testing.assert_allclose(got, [thrust, *torque], atol=1e-9)


def test_too_large_wrench_is_clipped_and_flagged(vehicle, scaling):
    c, sat = scaling.controls(vehicle.weight_n, [30.0, 0.0, 0.0])
    assert sat and c[0] == 1.0
    c, sat = scaling.controls(10 * vehicle.weight_n, [0.0, 0.0, 0.0])
    assert sat and c[3] == 1.0
    with pytest.raises(ValueError):
        scaling.controls(float("nan"), [0, 0, 0])


def test_throttle_is_monotonic_and_zero_thrust_is_idle(vehicle, scaling):
    thr = [scaling.throttle(T) for T in np.linspace(0, 2 * vehicle.weight_n, 20)]
    assert thr[0] == 0.0 and all(b >= a for a, b in zip(thr, thr[1:]))
    assert scaling.throttle(vehicle.weight_n) == pytest.approx(scaling.hover_throttle)


# --- the flight controller's alpha/2 yaw --------------------------------------------------------------

def yaw_of_wxyz(q):
    w, x, y, z = q
    return Rotation.from_quat([x, y, z, w]).as_euler("ZYX")[0]


@pytest.mark.parametrize("alpha", [0.0, 0.4, math.pi / 2])
@pytest.mark.parametrize("yaw", [0.0, 1.0, -2.5])
def test_attitude_target_quaternion_is_the_fc_frame(vehicle, scaling, alpha, yaw):
    R_des = Rotation.from_euler("ZYX", [yaw, 0.0, 0.0]).as_matrix()
    q, thr = attitude_target(R_des, [0.0, 0.0, -vehicle.gravity_mps2], np.eye(3), alpha, scaling)
    d = (yaw_of_wxyz(q) - (yaw + alpha / 2) + math.pi) % (2 * math.pi) - math.pi
    assert abs(d) < 1e-9
    assert thr == pytest.approx(scaling.hover_throttle)


def test_attitude_target_keeps_the_tilt_and_uses_eq24_thrust(vehicle, scaling):
    alpha = math.pi / 2
    R_des = Rotation.from_euler("ZYX", [0.3, 0.1, -0.2]).as_matrix()
    f_over_m = np.array([1.0, -0.5, -vehicle.gravity_mps2])
    tilt = Rotation.from_euler("X", 0.3).as_matrix()              # current FC attitude
    q, thr = attitude_target(R_des, f_over_m, tilt, alpha, scaling)
    w, x, y, z = q
    R_fc = quat_xyzw_to_R([x, y, z, w])
    np.testing.assert_allclose(R_fc @ Rotation.from_euler("z", -alpha / 2).as_matrix(), R_des, atol=1e-9)
    np.testing.assert_allclose(R_fc[:, 2], R_des[:, 2], atol=1e-12)     # a yaw keeps the thrust axis
    T = max(0.0, -float(np.dot(vehicle.mass_kg * f_over_m, tilt[:, 2])))
    assert thr == pytest.approx(scaling.throttle(T))


def test_rates_target_p_law_and_fc_rotation(vehicle, scaling):
    g = RatePGains()
    alpha = math.pi / 2
    # body rolled by +0.1 rad past the setpoint (level): the P law rolls back, -kp * 0.1
    R_body = Rotation.from_euler("X", 0.1).as_matrix()
    R_fc = R_body @ Rotation.from_euler("z", alpha / 2).as_matrix()
    rates, _ = rates_target(np.eye(3), [0, 0, -9.81], R_fc, alpha, scaling, g)
    w_body = np.array([-g.kp[0] * math.sin(0.1), 0.0, 0.0])
    expected_fc = Rotation.from_euler("z", -alpha / 2).as_matrix() @ w_body
    np.testing.assert_allclose(rates, expected_fc, atol=1e-9)
    assert abs(rates[0]) == pytest.approx(abs(rates[1]))             # 45 deg: split evenly
    # a large error saturates at the rate limit
    rates, _ = rates_target(np.eye(3), [0, 0, -9.81], Rotation.from_euler("X", 2.0).as_matrix(), 0.0,
                            scaling, g)
    assert rates[0] == pytest.approx(-g.max_rate[0])


def test_rate_limiter():
    r = RateLimiter(0.5)
    assert r.update(1.0, 0.0) == 1.0                 # first value passes
    assert r.update(0.0, 1.0) == pytest.approx(0.5)
    assert r.update(0.0, 3.0) == pytest.approx(0.0)
    assert r.update(0.2, 3.1) == pytest.approx(0.05)


# --- mocap -> PX4 -----------------------------------------------------------------------------------------

def test_odometry_fc_frame_rotates_attitude_velocity_rates_and_covariance():
    alpha = math.pi / 2
    R_body = Rotation.from_euler("ZYX", [0.5, 0.1, 0.0]).as_matrix()
    q_body = Rotation.from_matrix(R_body).as_quat()
    vel_ned = np.array([1.0, 2.0, -0.5])
    omega = np.array([0.1, 0.0, 0.3])
    pose_cov = np.diag([1e-4, 2e-4, 3e-4, 1e-3, 2e-3, 3e-3])
    f = odometry_fc([1, 2, -3], q_body, vel_ned, omega, alpha, pose_cov, np.diag([0.01] * 3 + [0.02] * 3))
    w, x, y, z = f["q"]
    R_fc = quat_xyzw_to_R([x, y, z, w])
    Rz = Rotation.from_euler("z", alpha / 2).as_matrix()
    np.testing.assert_allclose(R_fc, R_body @ Rz, atol=1e-12)
    np.testing.assert_allclose([f["vx"], f["vy"], f["vz"]], R_fc.T @ vel_ned, atol=1e-12)
    np.testing.assert_allclose([f["rollspeed"], f["pitchspeed"], f["yawspeed"]], Rz.T @ omega, atol=1e-12)
    assert (f["x"], f["y"], f["z"]) == (1.0, 2.0, -3.0)
    pc = f["pose_covariance"]
    assert len(pc) == 21 and pc[0] == pytest.approx(1e-4) and pc[6] == pytest.approx(2e-4)
    # the roll/pitch variances swap under the 45 deg yaw (mean of 1e-3 and 2e-3), yaw unchanged
    assert pc[15] == pytest.approx(1.5e-3) and pc[18] == pytest.approx(1.5e-3) and pc[20] == pytest.approx(3e-3)


def test_urt21_layout_and_unknown():
    C = np.arange(36, dtype=float).reshape(6, 6)
    C = C + C.T
    u = urt21(C)
    assert u[:6] == list(C[0]) and u[6:11] == list(C[1, 1:]) and u[-1] == C[5, 5]
    unknown = urt21(np.zeros(36))
    assert math.isnan(unknown[0]) and unknown[1:] == [0.0] * 20


def test_quat_wxyz_order():
    q = quat_wxyz(Rotation.from_euler("z", 0.7).as_matrix())
    assert q[0] == pytest.approx(math.cos(0.35)) and q[3] == pytest.approx(math.sin(0.35))


# --- thrust calibration (rotors.thrust_scale) -----------------------------------------------

def _calibrated(vehicle, k):
    from dataclasses import replace

    return replace(vehicle, rotors=replace(vehicle.rotors, thrust_scale=k))


@pytest.mark.parametrize("k", [0.8, 0.93, 1.2])
@pytest.mark.parametrize("torque", [[0.0, 0.0, 0.0], [0.2, -0.3, 0.05]])
def test_calibrated_motors_produce_the_wrench(vehicle, k, torque):
    """Motors that give k x the model's thrust for a command: PX4 mixing the calibrated
    controls then makes exactly the wanted wrench (thrust and torque both scale with k)."""
    s = ActuatorScaling(_calibrated(vehicle, k))
    thrust = 0.95 * vehicle.weight_n
    c, sat = s.controls(thrust, torque)
    assert not sat
    got = k * (effectiveness_matrix(0.0, vehicle) @ s.mixer.mix(c))
    np.testing.assert_allclose(got, [thrust, *torque], atol=1e-9)
    if not any(torque):          # the thrust channel alone: the same map
        assert s.throttle(thrust) == pytest.approx(c[3], abs=1e-12)


def test_calibrated_hover_throttle_is_the_closed_form(vehicle):
    r = vehicle.rotors
    for k in (0.85, 1.0, 1.15):
        s = ActuatorScaling(_calibrated(vehicle, k))
        per_rotor = vehicle.weight_n / (4.0 * math.cos(vehicle.geometry.motor_tilt_rad) * k)
        want = (per_rotor - r.thrust_min_n) / (r.thrust_max_n - r.thrust_min_n)
        assert s.hover_throttle == pytest.approx(want, abs=1e-12)
        assert s.throttle(vehicle.weight_n) == pytest.approx(want, abs=1e-12)


def test_thrust_scale_one_is_bit_identical_to_no_calibration(vehicle, scaling):
    s1 = ActuatorScaling(_calibrated(vehicle, 1.0))
    rng = np.random.default_rng(1)
    for _ in range(50):
        T = float(rng.uniform(0.0, 2.5 * vehicle.weight_n))
        tau = rng.normal(0.0, 0.3, 3)
        a, sa = scaling.controls(T, tau)
        b, sb = s1.controls(T, tau)
        assert a.tolist() == b.tolist() and sa == sb
        assert scaling.throttle(T) == s1.throttle(T)
    assert scaling.hover_throttle == s1.hover_throttle


def test_a_weaker_calibrated_vehicle_saturates_earlier(vehicle, scaling):
    # 0.8: full throttle gives only 80 % of the model's thrust, so 0.9 of the model's maximum
    # collective thrust is beyond it
    full = effectiveness_matrix(0.0, vehicle)[0].sum() * vehicle.rotors.thrust_max_n
    _, sat_nominal = scaling.controls(0.9 * full, [0.0, 0.0, 0.0])
    c, sat = ActuatorScaling(_calibrated(vehicle, 0.8)).controls(0.9 * full, [0.0, 0.0, 0.0])
    assert not sat_nominal and sat and c[3] == 1.0


def _vehicle_dict():
    import yaml
    from morpho_model.paths import default_vehicle_path

    return yaml.safe_load(default_vehicle_path().read_text())


def test_vehicle_file_thrust_scale_is_optional_and_validated():
    from morpho_model.config import ConfigError
    from morpho_model.vehicle import vehicle_from_dict

    d = _vehicle_dict()
    assert vehicle_from_dict(d, "v.yaml").rotors.thrust_scale == 1.0
    d["rotors"]["thrust_scale"] = 0.87
    assert vehicle_from_dict(d, "v.yaml").rotors.thrust_scale == 0.87
    for bad in (0.3, 2.5, "x", float("nan"), None, [1.0]):
        d["rotors"]["thrust_scale"] = bad
        with pytest.raises(ConfigError, match=r"v\.yaml.*rotors\.thrust_scale"):
            vehicle_from_dict(d, "v.yaml")
    # motors that, calibrated, cannot hold the weight: 4.87 N per rotor needed, 6 x 0.7 = 4.2 N there
    d["rotors"]["thrust_max_n"] = 6.0
    d["rotors"]["thrust_scale"] = 0.7
    with pytest.raises(ConfigError, match="cannot hover.*calibrated maximum"):
        vehicle_from_dict(d, "v.yaml")
    d["rotors"]["thrust_scale"] = 1.0
    assert vehicle_from_dict(d, "v.yaml").rotors.thrust_max_n == 6.0
