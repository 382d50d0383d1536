"""Mocap state estimator: velocity, outliers, frozen tracker, staleness, the alpha/2 marker."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from morpho_control.estimator import (STATUS_FROZEN, STATUS_OK, STATUS_PREDICTING, STATUS_STALE,
                                      STATUS_UNINITIALISED, EstimatorParams, MocapEstimator)

Q_LEVEL = np.array([0.0, 0.0, 0.0, 1.0])


def feed_line(est, v=(1.0, -0.5, 0.2), rate=120.0, n=240, noise=0.002, seed=0, t0=0.0):
    rng = np.random.default_rng(seed)
    for k in range(n):
        t = t0 + k / rate
        est.on_pose(t, np.array(v) * t + rng.normal(0, noise, 3), Q_LEVEL)
    return t0 + (n - 1) / rate


def test_velocity_converges_on_a_noisy_straight_line():
    est = MocapEstimator()
    t = feed_line(est)
    e = est.estimate(t)
    assert e.status == STATUS_OK
    assert e.vel_ned == pytest.approx([1.0, -0.5, 0.2], abs=0.05)
    assert e.pos_ned == pytest.approx(np.array([1.0, -0.5, 0.2]) * t, abs=0.01)


def test_outlier_rejected_then_reinitialised_if_it_persists():
    p = EstimatorParams(reinit_after=5)
    est = MocapEstimator(p)
    t = feed_line(est, v=(0, 0, 0), n=60)
    ok, why = est.on_pose(t + 1 / 120, [2.0, 0.0, 0.0], Q_LEVEL)
    assert not ok and "outlier" in why
    assert est.estimate(t + 1 / 120).pos_ned == pytest.approx([0, 0, 0], abs=0.01)
    for k in range(2, 6):
        est.on_pose(t + k / 120, [2.0, 0.0, 0.0 + 1e-6 * k], Q_LEVEL)
    assert est.estimate(t + 6 / 120).pos_ned == pytest.approx([2.0, 0, 0], abs=0.01)
    assert est.counts["outlier"] == 4


def test_non_finite_and_bad_quaternion_rejected():
    est = MocapEstimator()
    assert est.on_pose(0.0, [np.nan, 0, 0], Q_LEVEL) == (False, "non-finite or invalid pose")
    assert not est.on_pose(0.0, [0, 0, 0], [0, 0, 0, 0])[0]
    assert not est.on_pose(math.inf, [0, 0, 0], Q_LEVEL)[0]
    assert est.estimate(0.0).status == STATUS_UNINITIALISED


def test_frozen_tracker_detected_and_cleared():
    est = MocapEstimator(EstimatorParams(freeze_samples=5))
    feed_line(est, n=20)
    for k in range(6):
        est.on_pose(1.0 + k / 120, [0.5, 0.5, -1.0], Q_LEVEL)
    assert est.estimate(1.05).status == STATUS_FROZEN
    est.on_pose(1.06, [0.5, 0.5, -1.001], Q_LEVEL)
    assert est.estimate(1.06).status == STATUS_OK


def test_status_ages():
    est = MocapEstimator(EstimatorParams(predict_s=0.02, stale_s=0.2))
    t = feed_line(est, n=30)
    assert est.estimate(t + 0.01).status == STATUS_OK
    assert est.estimate(t + 0.05).status == STATUS_PREDICTING
    e = est.estimate(t + 0.5)
    assert e.status == STATUS_STALE and e.age_s == pytest.approx(0.5)
    assert e.pos_var_m2 > est.estimate(t).pos_var_m2     # uncertainty grows while predicting


def test_marker_on_lower_arm_is_rotated_by_half_alpha():
    est = MocapEstimator()
    alpha = 1.2
    est.set_alpha(alpha)
    yaw_fc = 0.3
    R_fc = Rotation.from_euler("ZYX", [yaw_fc, 0.1, -0.05]).as_matrix()
    est.on_pose(0.0, [0, 0, -1], Rotation.from_matrix(R_fc).as_quat())
    R_body = Rotation.from_quat(est.estimate(0.0).quat_xyzw).as_matrix()
    # the FC frame is the body frame yawed by +alpha/2: R_fc = R_body Rz(alpha/2)
    assert R_body @ Rotation.from_euler("z", alpha / 2).as_matrix() == pytest.approx(R_fc)


def test_angular_rate_from_attitude_differences():
    est = MocapEstimator(EstimatorParams(omega_filter_tau_s=0.001))
    w = np.array([0.3, -0.2, 0.5])
    for k in range(100):
        t = k / 120
        est.on_pose(t, [0, 0, -1], Rotation.from_rotvec(w * t).as_quat())
    assert est.estimate(t).omega_frd == pytest.approx(w, abs=1e-3)


@pytest.mark.parametrize("kw", [{"stale_s": 0.01, "predict_s": 0.02}, {"jump_m": -1.0},
                                {"gate_sigma": float("nan")}, {"reinit_after": 0}])
def test_bad_parameters(kw):
    with pytest.raises(ValueError):
        EstimatorParams(**kw)


def test_status_log_keeps_quiet_about_late_samples_and_reports_what_matters():
    from morpho_control.estimator import STATUS_UNINITIALISED, StatusLog

    log = StatusLog(bridged_log_s=0.1)
    assert log.update(0.00, STATUS_UNINITIALISED, math.inf) == ("warn", "mocap status: uninitialised (age inf s)")
    assert log.update(0.01, STATUS_OK, 0.01)[0] == "info"             # tracking starts
    # late samples: ok -> predicting -> ok within 30 ms, again and again: nothing logged
    for k in range(50):
        t = 0.1 + 0.05 * k
        assert log.update(t, STATUS_PREDICTING, 0.021) is None
        assert log.update(t + 0.03, STATUS_OK, 0.012) is None
    # a 0.2 s dropout bridged by prediction: one line when it ends
    assert log.update(3.00, STATUS_PREDICTING, 0.021) is None
    level, text = log.update(3.20, STATUS_OK, 0.01)
    assert level == "info" and "0.200 s bridged by prediction" in text
    # a longer one goes stale: stale and the return are logged
    assert log.update(4.00, STATUS_PREDICTING, 0.021) is None
    assert log.update(4.23, STATUS_STALE, 0.25) == ("warn", "mocap status: stale (age 0.250 s)")
    assert log.update(5.00, STATUS_OK, 0.01) == ("info", "mocap status: ok (age 0.010 s)")
    assert log.update(5.00, STATUS_OK, 0.01) is None                  # no change, no line
    assert log.update(6.00, STATUS_FROZEN, 0.0)[0] == "warn"
    assert log.update(6.50, STATUS_PREDICTING, 0.03) == ("warn", "mocap status: predicting (age 0.030 s)")


# --- the fold measured from two arm bodies -------------------------------------------------------

from morpho_control.estimator import ArmFoldMeter, fold_angle_from_arm_attitudes  # noqa: E402
from morpho_model.geometry import arm_directions_frd  # noqa: E402


def _arm_bodies(R_body, alpha):
    """World attitudes of the two arm bodies at fold ``alpha``, built from the model's arm
    directions: each body is aligned with the body frame at alpha = 0 and turns with its arm
    (rotor 0 is on the upper arm, rotor 2 on the lower; morpho_model.geometry)."""
    def yaw_of(d):
        return math.atan2(d[1], d[0])
    d0, d = arm_directions_frd(0.0), arm_directions_frd(alpha)
    turn_upper = yaw_of(d[0]) - yaw_of(d0[0])
    turn_lower = yaw_of(d[2]) - yaw_of(d0[2])
    Rz = lambda a: Rotation.from_euler("z", a).as_matrix()  # noqa: E731
    return R_body @ Rz(turn_lower), R_body @ Rz(turn_upper)


R_TILTED = Rotation.from_euler("ZYX", [1.0, -0.17, 0.35]).as_matrix()     # yaw, pitch, roll


@pytest.mark.parametrize("alpha", [0.0, 0.4, math.pi / 4, 1.2, math.pi / 2])
@pytest.mark.parametrize("R_body", [np.eye(3), R_TILTED], ids=["level", "tilted"])
def test_two_arm_bodies_give_alpha(alpha, R_body):
    R_lower, R_upper = _arm_bodies(R_body, alpha)
    a, tilt = fold_angle_from_arm_attitudes(R_lower, R_upper)
    assert a == pytest.approx(alpha, abs=1e-12)
    assert tilt == pytest.approx(0.0, abs=1e-7)


def test_the_main_body_is_the_lower_arm_the_fc_frame():
    """The lower-arm body is the FC frame the estimator already corrects (R_body Rz(alpha/2))."""
    from morpho_model.frames import R_imu_from_body
    R_lower, _ = _arm_bodies(R_TILTED, 1.1)
    assert R_lower == pytest.approx(R_imu_from_body(R_TILTED, 1.1), abs=1e-12)


def test_fold_from_noisy_bodies_has_the_noise_of_two_yaws():
    """0.1 deg (1 sigma per axis) attitude noise on each body: the relative yaw has
    sqrt(2) x 0.1 deg of noise and no bias; tilt noise does not leak into alpha."""
    rng = np.random.default_rng(4)
    sigma = math.radians(0.1)
    meter = ArmFoldMeter((0.0, math.pi / 2))
    errs = []
    for k in range(2000):
        t = k / 120.0
        R_lower, R_upper = _arm_bodies(R_TILTED, 1.0)
        nl, nu = (Rotation.from_rotvec(rng.normal(0.0, sigma, 3)).as_matrix() for _ in range(2))
        assert meter.on_lower_arm(t, Rotation.from_matrix(nl @ R_lower).as_quat())
        m, why = meter.on_upper_arm(t + 0.002, Rotation.from_matrix(nu @ R_upper).as_quat())
        assert why == "ok"
        errs.append(m.alpha_rad - 1.0)
    errs = np.array(errs)
    assert abs(errs.mean()) < 4 * math.sqrt(2) * sigma / math.sqrt(len(errs))
    assert errs.std() == pytest.approx(math.sqrt(2) * sigma, rel=0.1)


def test_fold_meter_rejects_a_missing_stale_or_wrong_body():
    meter = ArmFoldMeter((0.0, math.pi / 2), max_skew_s=0.02, stale_s=0.25)
    R_lower, R_upper = _arm_bodies(np.eye(3), 0.8)
    q_l, q_u = Rotation.from_matrix(R_lower).as_quat(), Rotation.from_matrix(R_upper).as_quat()
    assert meter.status(0.0) == "waiting"
    m, why = meter.on_upper_arm(0.0, q_u)
    assert m is None and "no lower-arm" in why                # the main body missing
    meter.on_lower_arm(0.0, q_l)
    m, why = meter.on_upper_arm(0.05, q_u)
    assert m is None and "ms apart" in why                    # the main body 50 ms old
    meter.on_lower_arm(0.05, q_l)
    m, why = meter.on_upper_arm(0.05, q_u)
    assert why == "ok" and m.alpha_rad == pytest.approx(0.8)
    assert meter.status(0.05 + 0.2) == "ok" and meter.status(0.05 + 0.3) == "stale"
    m, why = meter.on_upper_arm(0.06, [float("nan"), 0.0, 0.0, 1.0])
    assert m is None and "non-finite" in why
    m, why = meter.on_upper_arm(0.05, q_u)
    assert m is None and "out-of-order" in why
    tilted = Rotation.from_matrix(R_upper @ Rotation.from_euler("x", 0.5).as_matrix()).as_quat()
    m, why = meter.on_upper_arm(0.06, tilted)
    assert m is None and "tilted" in why                      # not an arm on the same joint
    meter.on_lower_arm(0.07, q_u)                             # bodies swapped: alpha = -0.8
    m, why = meter.on_upper_arm(0.07, q_l)
    assert m is None and "outside" in why
    assert meter.counts["fold_accepted"] == 1
    assert sum(v for k, v in meter.counts.items() if k != "fold_accepted") == 6


def test_fold_meter_rate_follows_a_moving_arm():
    meter = ArmFoldMeter((0.0, math.pi / 2), rate_filter_tau_s=0.02)
    rate = 0.9                                               # rad/s, below the servo's limit
    for k in range(120):
        t = k / 120.0
        R_lower, R_upper = _arm_bodies(R_TILTED, 0.2 + rate * t)
        meter.on_lower_arm(t, Rotation.from_matrix(R_lower).as_quat())
        m, _ = meter.on_upper_arm(t, Rotation.from_matrix(R_upper).as_quat())
    assert m.alpha_rate_rad_s == pytest.approx(rate, rel=1e-6)


@pytest.mark.parametrize("kw", [dict(max_skew_s=0.0), dict(stale_s=float("nan")), dict(rate_filter_tau_s=-1.0),
                                dict(alpha_range_rad=(1.0, 0.0))])
def test_fold_meter_bad_parameters(kw):
    with pytest.raises(ValueError, match="ArmFoldMeter"):
        ArmFoldMeter(**kw)
