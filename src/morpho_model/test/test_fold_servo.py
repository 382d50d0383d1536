"""Fold servo model: command -> linkage inverse -> rate-limited servo -> linkage forward."""
import math

import numpy as np
import pytest

from morpho_model.fold_servo import FoldServo, ServoCalibration, ServoWiring, vehicle_linkage
from morpho_model import linkage as lk
from morpho_model.vehicle import load_vehicle

V = load_vehicle()


def run_until_still(f, dt=0.001, t_max=10.0):
    t = 0.0
    alphas = [f.alpha_rad]
    while f.moving and t < t_max:
        f.step(dt)
        t += dt
        alphas.append(f.alpha_rad)
    return t, np.array(alphas)


def test_full_fold_takes_the_servo_time_and_is_monotonic():
    f = FoldServo(V)
    f.reset(0.0)
    f.command_alpha(math.pi / 2)
    t, alphas = run_until_still(f)
    assert t == pytest.approx(V.fold.full_fold_time_s, abs=0.01)
    assert f.alpha_rad == pytest.approx(min(math.pi / 2, f.alpha_max_rad), abs=1e-6)
    assert np.all(np.diff(alphas) >= -1e-12)
    # the linkage makes the arm slow near the toggles and fastest in between
    rates = np.diff(alphas) / 0.001
    assert rates[5] < 0.3 * rates.max() and rates[-5] < 0.3 * rates.max()


def test_path_goes_through_the_linkage():
    f = FoldServo(V)
    link = vehicle_linkage(V)
    f.reset(0.0)
    f.command_alpha(0.8)
    assert f.servo_target_rad == pytest.approx(lk.inverse(link, 0.8))
    for _ in range(300):
        f.step(0.001)
    assert f.alpha_rad == pytest.approx(lk.forward(link, f.servo_rad), abs=1e-6)


def test_limits_and_bad_commands():
    f = FoldServo(V)
    f.reset(0.0)
    f.command_alpha(5.0)                      # beyond the mechanism: clipped
    run_until_still(f)
    assert f.alpha_rad <= f.alpha_max_rad + 1e-12
    f.command_alpha(-1.0)
    run_until_still(f)
    assert f.alpha_rad == pytest.approx(f.alpha_min_rad, abs=1e-6)
    a = f.alpha_rad
    f.command_alpha(float("nan"))             # ignored: the servo holds
    f.step(0.01)
    assert f.alpha_rad == a
    f.command_servo(1e3)
    assert f.servo_target_rad == f.servo_max
    with pytest.raises(ValueError):
        FoldServo(V, "bogus")
    with pytest.raises(ValueError):
        FoldServo(V, rate_scale=0.0)


def test_ideal_rate_limited_fold():
    f = FoldServo(V, None)
    f.reset(0.0)
    f.command_alpha(math.pi / 2)
    f.step(0.5)
    assert f.alpha_rad == pytest.approx(V.fold.max_rate_rad_s * 0.5)
    assert f.alpha_rate_rad_s == pytest.approx(V.fold.max_rate_rad_s)
    t, _ = run_until_still(f)
    assert f.alpha_rad == pytest.approx(math.pi / 2)


def test_servo_values_across_the_fold_range():
    vehicle = V
    link = vehicle.linkage.mechanism()
    cal = ServoCalibration(link.input_range_rad)
    alphas = np.linspace(0.0, vehicle.fold.alpha_max_rad, 31)
    servo = np.asarray(lk.inverse(link, alphas))
    values = np.array([cal.actuator_value(s) for s in servo])
    pwm = np.array([cal.pwm_us(s) for s in servo])
    # alpha = 0 and alpha_max are the linkage's toggles, where d alpha / d servo = 0: the servo
    # angle for an alpha right at a toggle is only defined to a fraction of a degree
    assert values[0] == pytest.approx(-1.0, abs=5e-3) and values[-1] == pytest.approx(1.0, abs=5e-3)
    assert pwm[0] == pytest.approx(1000.0, abs=2.5) and pwm[-1] == pytest.approx(2000.0, abs=2.5)
    assert np.all(np.diff(values) > 0) and np.all(np.diff(pwm) > 0)
    # linear in servo angle, and the servo's received value puts the arm back at alpha
    np.testing.assert_allclose(values, -1.0 + 2.0 * servo / link.input_range_rad, atol=1e-12)
    back = np.asarray(lk.forward(link, np.array([cal.servo_from_value(v) for v in values])))
    np.testing.assert_allclose(back, alphas, atol=1e-7)
    # the linkage makes the map non-linear in alpha: mid-fold is not mid-travel
    mid = cal.actuator_value(float(lk.inverse(link, vehicle.fold.alpha_max_rad / 2)))
    assert abs(mid) > 0.01


def test_reversed_servo_calibration():
    cal = ServoCalibration(2.0, ServoWiring(value_at_alpha_min=0.8, value_at_alpha_max=-0.6,
                                            pwm_at_alpha_min_us=1900, pwm_at_alpha_max_us=1100))
    assert cal.actuator_value(0.0) == pytest.approx(0.8) and cal.actuator_value(2.0) == pytest.approx(-0.6)
    assert cal.pwm_us(1.0) == pytest.approx(1500.0)
    assert cal.actuator_value(5.0) == pytest.approx(-0.6)            # clipped to the travel
    for bad in (dict(value_at_alpha_min=-1.5), dict(value_at_alpha_min=0.3, value_at_alpha_max=0.3),
                dict(pwm_at_alpha_max_us=3000), dict(actuator_set=7), dict(servo_output=0)):
        with pytest.raises(ValueError, match="fold_" + next(iter(bad))):
            ServoWiring(**bad)
    with pytest.raises(ValueError):
        ServoCalibration(0.0)

