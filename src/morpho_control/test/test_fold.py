"""Fold servo model: command -> linkage inverse -> rate-limited servo -> linkage forward."""
import math

import numpy as np
import pytest

from morpho_control.fold import FoldServo, vehicle_linkage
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
