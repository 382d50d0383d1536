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
