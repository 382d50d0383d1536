"""Known answers for the safe descent's estimators (morpho_control.landing)."""
import math

import numpy as np

from morpho_control.landing import (DESCENDING, GROUND_CONTACT, LANDED, MAYBE_LANDED, ImuVelocity,
                                    TouchdownDetector)


def test_bias_is_learnt_from_measured_velocity_and_removed_in_the_descent():
    bias = np.array([0.02, -0.01, 0.03])
    est = ImuVelocity(bias_window_s=5.0)
    dt = 0.004
    for k in range(int(6.0 / dt)):          # climbing at a constant 1 m/s^2 for 6 s
        t = k * dt
        est.on_accel(t, np.array([0.0, 0.0, -1.0]) + bias)
        if k % 3 == 0:
            est.on_velocity(t, np.array([0.0, 0.0, -1.0 * t]))
    np.testing.assert_allclose(est.bias_estimate(), bias, atol=2e-3)
    est.start(6.0)
    assert abs(est.vz_mps - (-6.0)) < 0.02          # starts from the measured speed, not 0
    for k in range(int(10.0 / dt)):          # hover on the accelerometer alone for 10 s
        est.on_accel(6.0 + k * dt, bias)
    assert np.all(np.abs(est.vel_ned - np.array([0.0, 0.0, -6.0])) < 0.03)


def test_no_bias_before_half_a_window():
    est = ImuVelocity(bias_window_s=5.0)
    for k in range(100):
        est.on_accel(k * 0.01, np.array([0.0, 0.0, 0.5]))
        est.on_velocity(k * 0.01, np.zeros(3))
    assert np.all(est.bias_estimate() == 0.0)


def run(det, seconds, vz, thrust, a_down=0.0, t0=0.0, dt=0.004):
    t = t0
    while t < t0 + seconds:
        stage = det.update(t, vz, thrust, 0.0, a_down)
        t += dt
    return stage, t


def test_stages_follow_px4_on_the_ground():
    det = TouchdownDetector(trigger_time_s=1.0)
    det.reset(0.0)
    stage, t = run(det, 1.0, 0.5, 0.9)            # descending at 0.5 m/s
    assert stage == DESCENDING
    stage, t = run(det, 0.4, 0.0, 0.9, t0=t)      # stopped on the ground: contact after 1/3 s
    assert stage == GROUND_CONTACT
    stage, t = run(det, 0.2, 0.0, 0.9, t0=t)      # thrust still high: no further
    assert stage == GROUND_CONTACT
    stage, t = run(det, 0.4, 0.0, 0.2, t0=t)
    assert stage == MAYBE_LANDED
    stage, t = run(det, 0.4, 0.0, 0.2, t0=t)
    assert stage == LANDED


def test_a_descent_begun_in_a_hover_is_no_ground_contact():
    det = TouchdownDetector()
    det.reset(0.0)
    stage, _ = run(det, 1.5, 0.0, 0.9)            # speed ~0 at the start of a descent from a hover
    assert stage == DESCENDING


def test_falling_during_the_spool_down_cancels_the_detection():
    det = TouchdownDetector()
    det.reset(0.0)
    _, t = run(det, 1.0, 0.5, 0.9)
    stage, t = run(det, 0.4, 0.0, 0.9, t0=t)
    assert stage == GROUND_CONTACT
    stage, t = run(det, 0.05, 0.0, 0.4, a_down=3.0, t0=t)   # it was hovering on a wall: it falls
    assert stage == DESCENDING
    det2 = TouchdownDetector(rot_max_rad_s=math.radians(20.0))
    det2.reset(0.0)
    _, t = run(det2, 1.0, 0.5, 0.9)
    _, t = run(det2, 0.4, 0.0, 0.9, t0=t)
    t_end = t + 1.0
    while t < t_end:                          # tipping over: rotation keeps it from "landed"
        stage = det2.update(t, 0.0, 0.1, math.radians(40.0), 0.0)
        t += 0.004
    assert stage == GROUND_CONTACT
