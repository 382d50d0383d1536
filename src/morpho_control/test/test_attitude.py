"""Attitude controller, eqs. 17-25: e_R sign, stabilising law, T, scaling, allocation, NaN-free."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from morpho_control.attitude import (CONTROLLERS, AttitudeController, allocate_thrusts,
                                     attitude_error, collective_thrust)
from morpho_model.frames import R_imu_from_body
from morpho_model.geometry import adaptation_factors, effectiveness_matrix
from morpho_model.vehicle import load_vehicle

V = load_vehicle()
HOVER_F = np.array([0.0, 0.0, -V.weight_n])
I3 = np.eye(3)


def rot(axis, angle):
    return Rotation.from_rotvec(np.eye(3)[axis] * angle).as_matrix()


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_e_R_sign_and_small_angle(axis):
    """R = R_des exp(theta e_axis): e_R = +theta e_axis (Lee's error), to first order."""
    R_des = Rotation.from_euler("ZYX", [0.4, -0.1, 0.2]).as_matrix()
    R = R_des @ rot(axis, 0.05)
    e = attitude_error(R, R_des)
    assert e == pytest.approx(0.05 * np.eye(3)[axis], abs=1e-4)
    assert attitude_error(R_des, R_des) == pytest.approx(np.zeros(3))


def test_printed_eq19_is_not_an_attitude_error():
    """(R_des R^T - R^T R_des) is not skew-symmetric, so its vee map is undefined; Lee's
    R_des^T R - R^T R_des always is."""
    R_des = Rotation.from_euler("ZYX", [0.8, 0.3, -0.2]).as_matrix()
    R = R_des @ rot(0, 0.1)
    printed = R_des @ R.T - R.T @ R_des
    lee = R_des.T @ R - R.T @ R_des
    assert np.max(np.abs(printed + printed.T)) > 1e-3
    assert np.max(np.abs(lee + lee.T)) < 1e-12


@pytest.mark.parametrize("mode", CONTROLLERS)
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_torque_opposes_the_error_and_damps_the_rate(mode, axis):
    ac = AttitudeController(V, mode)
    R = rot(axis, 0.1)                                 # rotated positively past R_des = I
    out = ac.update(0.004, R, np.zeros(3), 0.0, I3, HOVER_F)
    assert out.torque_frd[axis] < 0
    ac = AttitudeController(V, mode)
    w = np.zeros(3)
    w[axis] = 1.0
    out = ac.update(0.004, I3, w, 0.0, I3, HOVER_F)
    assert out.torque_frd[axis] < 0


def test_collective_thrust_frd_sign():
    assert collective_thrust(HOVER_F, I3) == pytest.approx(V.weight_n)       # positive
    tilted = rot(0, math.radians(20))
    assert collective_thrust(HOVER_F, tilted) == pytest.approx(V.weight_n * math.cos(math.radians(20)))
    assert collective_thrust(-HOVER_F, I3) == 0.0                          # never negative


def test_fc_frame_is_rotated_into_the_body_frame():
    """The same body attitude seen through the lower-arm FC at alpha gives the same e_R."""
    R_body = Rotation.from_euler("ZYX", [0.2, 0.05, -0.08]).as_matrix()
    for alpha in (0.0, 0.7, math.pi / 2):
        ac = AttitudeController(V, "fixed")
        out = ac.update(0.004, R_imu_from_body(R_body, alpha), np.zeros(3), alpha, I3, HOVER_F)
        assert out.e_R == pytest.approx(attitude_error(R_body, I3))


@pytest.mark.parametrize("alpha", [0.0, 0.78, 1.2, math.pi / 2])
def test_adaptive_scaling_eq25(alpha):
    R = rot(0, 0.1) @ rot(1, -0.05)
    w = np.array([0.3, -0.2, 0.1])
    fixed = AttitudeController(V, "fixed").update(0.004, R, w, alpha, I3, HOVER_F)
    adap = AttitudeController(V, "adaptive").update(0.004, R, w, alpha, I3, HOVER_F)
    kr, kp = adaptation_factors(alpha, V)
    assert fixed.tau_prime == pytest.approx(adap.tau_prime)
    assert adap.torque_frd == pytest.approx(fixed.torque_frd * np.array([kr, kp, 1.0]))
    assert adap.gain_factors == pytest.approx((kr, kp))
    if alpha == math.pi / 2:
        assert 1.7 < kr < 2.1                              # "around double" at pi/2 (paper)


@pytest.mark.parametrize("alpha", [0.0, 0.9, math.pi / 2])
def test_allocation_meets_the_wrench_and_respects_bounds(alpha):
    ac = AttitudeController(V, "allocation")
    out = ac.update(0.004, rot(0, 0.05), np.zeros(3), alpha, I3, HOVER_F)
    B = effectiveness_matrix(alpha, V)
    assert not out.saturated
    assert B @ out.rotor_thrusts_n == pytest.approx(np.concatenate([[out.thrust_n], out.torque_frd]))
    # a demand beyond the motors: bounded, roll/pitch kept in sign
    lo, hi = V.rotors.thrust_min_n, V.rotors.thrust_max_n
    u, sat = allocate_thrusts(B, np.array([30.0, 3.0, -2.0, 1.0]), lo, hi, np.ones(4))
    assert sat and np.all(u >= lo - 1e-9) and np.all(u <= hi + 1e-9)
    w = B @ u
    assert w[1] > 0 and w[2] < 0


def test_allocation_reshapes_with_the_true_inertia():
    """Same tau' -> torque scaled by J(alpha) J(0)^-1 (at zero rate)."""
    from morpho_model.geometry import inertia_tensor_frd

    ac = AttitudeController(V, "allocation")
    out = ac.update(0.004, rot(0, 0.1), np.zeros(3), math.pi / 2, I3, HOVER_F)
    J, J0 = inertia_tensor_frd(math.pi / 2, V), inertia_tensor_frd(0.0, V)
    assert out.torque_frd == pytest.approx(J @ np.linalg.solve(J0, out.tau_prime))


def test_yaw_error_takes_the_short_way():
    ac = AttitudeController(V, "adaptive")
    R_des = rot(2, math.radians(179))
    R = rot(2, math.radians(-179))                     # 2 deg away through +-180
    out = ac.update(0.004, R, np.zeros(3), 0.0, R_des, HOVER_F)
    assert abs(out.e_R[2]) == pytest.approx(math.sin(math.radians(2)), rel=1e-6)
    assert out.e_R[2] > 0 and out.torque_frd[2] < 0    # R is past R_des positively


def test_integral_anti_windup():
    from morpho_control.attitude import INTEGRAL_ERROR_FULL_RAD, INTEGRAL_MIN_FACTOR

    ac = AttitudeController(V)
    e = 0.5 * INTEGRAL_ERROR_FULL_RAD                  # a trim-sized error: integrated at 75 %
    out = ac.update(0.004, rot(0, e), np.zeros(3), 0.0, I3, HOVER_F)
    f = 1.0 - (out.e_R[0] / INTEGRAL_ERROR_FULL_RAD) ** 2     # e_R = sin(e) ~ e: f ~ 0.75
    assert ac.e_int[0] == pytest.approx(f * out.e_R[0] * 0.004, rel=1e-9) and 0.74 < f < 0.76
    lim = ac.gains.integral_limit_rad_s
    for _ in range(int(2 * lim / (0.75 * e * 0.004))):   # twice the time to reach the clamp
        ac.update(0.004, rot(0, e), np.zeros(3), 0.0, I3, HOVER_F)
    assert ac.e_int[0] == pytest.approx(lim)
    big = AttitudeController(V)                        # a manoeuvre-sized error: the floor only
    out = big.update(0.004, rot(0, 0.5), np.zeros(3), 0.0, I3, HOVER_F)
    assert big.e_int[0] == pytest.approx(INTEGRAL_MIN_FACTOR * out.e_R[0] * 0.004, rel=1e-9)
    ac2 = AttitudeController(V)                        # not integrating on the ground
    for _ in range(100):
        ac2.update(0.004, rot(0, 0.05), np.zeros(3), 0.0, I3, 0.1 * HOVER_F)
    assert np.all(ac2.e_int == 0)
    ac.reset()
    assert np.all(ac.e_int == 0)


def test_integral_limit_trims_a_2cm_com_offset_and_a_30pc_motor_loss():
    """The trim torque the integral can hold (ki x limit) covers, with a 2x margin, the
    first-order size of issue 14's worst cases: a 2 cm lower-arm C.O.M. offset moves the
    C.O.M. 0.65 x 2 cm (upper-arm mass fraction 0.35), i.e. weight x 13 mm = 0.23 N m at most
    on one axis; a rotor at 70 % loses 0.3 x the hover thrust (weight / 4 / cos 25 deg) at
    the lever l sin 45 deg (roll and pitch) and its reaction moment K_m x that (yaw). The
    exact trims (model, with the other rotors' response: 0.345 / 0.104 N m for the loss)
    are checked in the closed loop (test_closed_loop.py, test_a_30pc_motor_loss_is_trimmed)."""
    from morpho_control.attitude import AttitudeGains

    g = AttitudeGains.from_vehicle(V)
    held = g.ki * g.integral_limit_rad_s
    com = V.weight_n * 0.65 * 0.02
    t_hover = V.weight_n / 4 / math.cos(V.geometry.motor_tilt_rad)
    loss_rp = 0.3 * t_hover * V.geometry.arm_length_m * math.sin(math.pi / 4)
    loss_yaw = 0.3 * t_hover * V.rotors.moment_coefficient_m
    assert held[0] >= 2.0 * max(com, loss_rp) and held[1] >= 2.0 * max(com, loss_rp)
    assert held[2] >= 2.0 * loss_yaw


finite = st.floats(-1e3, 1e3, allow_nan=False)


@given(st.lists(finite, min_size=3, max_size=3), st.lists(finite, min_size=3, max_size=3),
       st.lists(finite, min_size=3, max_size=3), st.floats(-1.0, 3.0),
       st.sampled_from(CONTROLLERS), st.integers(0, 10_000))
@settings(max_examples=120, deadline=None)
def test_nan_free_on_random_finite_inputs(rv, w, f, alpha, mode, seed):
    R = Rotation.from_rotvec(np.array(rv) % 6.0).as_matrix()
    R_des = Rotation.random(random_state=seed).as_matrix()
    ac = AttitudeController(V, mode)
    for _ in range(3):
        out = ac.update(0.004, R, w, alpha, R_des, f)
    assert np.isfinite(out.thrust_n) and out.thrust_n >= 0
    assert np.all(np.isfinite(out.torque_frd)) and np.all(np.isfinite(out.e_R))
    if out.rotor_thrusts_n is not None:
        assert np.all(np.isfinite(out.rotor_thrusts_n))
        assert np.all(out.rotor_thrusts_n >= V.rotors.thrust_min_n - 1e-9)
        assert np.all(out.rotor_thrusts_n <= V.rotors.thrust_max_n + 1e-9)


@pytest.mark.parametrize("bad", [dict(R=np.full((3, 3), np.nan)), dict(w=[0, np.inf, 0]),
                                 dict(alpha=np.nan), dict(dt=0.0), dict(f=[0, 0])])
def test_rejects_bad_input(bad):
    kw = dict(dt=0.004, R=I3, w=np.zeros(3), alpha=0.0, R_des=I3, f=HOVER_F)
    kw.update(bad)
    with pytest.raises(ValueError):
        AttitudeController(V).update(kw["dt"], kw["R"], kw["w"], kw["alpha"], kw["R_des"], kw["f"])


def test_bad_mode():
    with pytest.raises(ValueError):
        AttitudeController(V, "pid")
    with pytest.raises(ValueError):
        AttitudeController(V, pitch="nope")


def test_the_integral_rate_at_alpha_is_the_papers():
    """Held at the mixer, the integral still builds torque at the paper's rate at every alpha:
    one step of error e adds k ki f e dt at the mixer, as k (ki int e_R) of eq. (25) does."""
    a = 1.0
    kr, kp = adaptation_factors(a, V)
    ac = AttitudeController(V)
    R_fc = R_imu_from_body(rot(0, 0.01) @ rot(1, 0.01), a)
    out = ac.update(0.004, R_fc, np.zeros(3), a, I3, HOVER_F)
    g = ac.gains
    f = 1.0 - (out.e_R[:2] / 0.1) ** 2
    assert ac.e_int[:2] == pytest.approx(np.array([kr, kp]) * f * out.e_R[:2] * 0.004, rel=1e-9)
    # at the mixer: -ki e_int, i.e. k times the paper's -ki f e dt
    assert ac.integral_tau_prime()[:2] * np.array([kr, kp]) == pytest.approx(-g.ki[:2] * ac.e_int[:2])


def test_the_integral_is_not_wound_up_while_the_axis_turns():
    """Known answers of the rate weight: at half INTEGRAL_RATE_FULL_RAD_S an axis integrates
    75 % of what it would still, beyond it only INTEGRAL_MIN_FACTOR; a still axis fully."""
    from morpho_control.attitude import (INTEGRAL_ERROR_FULL_RAD, INTEGRAL_MIN_FACTOR,
                                         INTEGRAL_RATE_FULL_RAD_S, integrate_attitude_error)

    e = np.array([0.01, 0.01, 0.01])
    f_e = 1.0 - (0.01 / INTEGRAL_ERROR_FULL_RAD) ** 2
    w = np.array([0.0, 0.5 * INTEGRAL_RATE_FULL_RAD_S, 3.0 * INTEGRAL_RATE_FULL_RAD_S])
    got = integrate_attitude_error(np.zeros(3), e, 0.004, 1.0, omega=w)
    assert got == pytest.approx(f_e * 0.01 * 0.004 * np.array([1.0, 0.75, INTEGRAL_MIN_FACTOR]))
    # the controller passes its body rates: a turning axis integrates less than a still one
    still, turning = AttitudeController(V), AttitudeController(V)
    still.update(0.004, rot(0, 0.01), np.zeros(3), 0.0, I3, HOVER_F)
    turning.update(0.004, rot(0, 0.01), np.array([2.0, 0.0, 0.0]), 0.0, I3, HOVER_F)
    assert turning.e_int[0] == pytest.approx(INTEGRAL_MIN_FACTOR * still.e_int[0])
