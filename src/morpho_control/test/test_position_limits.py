"""The position controller's speed and acceleration limits (known answers of the P-V form of eq. 11)."""
import math

import numpy as np
import pytest

from morpho_control.position import PositionController, desired_force
from morpho_model.vehicle import load_vehicle

V = load_vehicle()


def ctrl(**kw):
    return PositionController(V, **kw)


def test_near_the_setpoint_the_limits_change_nothing():
    c = ctrl()
    out = c.update(0.01, [0.0, 0.0, -1.0], [0.3, 0.0, 0.0], [0.1, 0.05, -1.02], [0.5, 0.0, 0.0], [0.2, 0.0, 0.0], 0.0)
    expect = desired_force(V.mass_kg, V.gravity_mps2, [0.2, 0.0, 0.0], out.e_p, out.e_v, out.e_int, c.gains)
    np.testing.assert_allclose(out.f_des_ned, expect, rtol=1e-12)
    np.testing.assert_allclose(out.e_p, [0.1, 0.05, -0.02])


def test_a_far_setpoint_is_approached_at_the_speed_limit():
    c = ctrl(max_speed_xy_mps=1.0, max_accel_xy_mps2=30.0)
    # 10 m away, already moving at the limit towards it: no more horizontal force
    out = c.update(0.01, [0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [10.0, 0.0, -1.0], [0.0] * 3, [0.0] * 3, 0.0)
    assert abs(out.f_des_ned[0]) < 1e-3 * V.weight_n
    # faster than the limit: braking, i.e. a force against the motion although the setpoint is ahead
    c.reset()
    out = c.update(0.01, [0.0, 0.0, -1.0], [2.0, 0.0, 0.0], [10.0, 0.0, -1.0], [0.0] * 3, [0.0] * 3, 0.0)
    kv = c.gains.kv[0]
    assert out.f_des_ned[0] == pytest.approx(V.mass_kg * kv * (1.0 - 2.0), rel=1e-3)


def test_vertical_speed_limit():
    c = ctrl(max_speed_z_mps=0.5)
    out = c.update(0.01, [0.0, 0.0, -5.0], [0.0, 0.0, 0.5], [0.0, 0.0, 0.0], [0.0] * 3, [0.0] * 3, 0.0)
    assert -out.f_des_ned[2] == pytest.approx(V.weight_n, rel=1e-3)   # descending at the limit: just the weight


def test_horizontal_acceleration_is_cut():
    c = ctrl(max_accel_xy_mps2=2.0, max_tilt_rad=math.radians(60))
    out = c.update(0.01, [0.0, 0.0, -1.0], [-3.0, 2.0, 0.0], [0.5, 0.0, -1.0], [0.0] * 3, [0.0] * 3, 0.0)
    assert math.hypot(*out.f_des_ned[:2]) == pytest.approx(2.0 * V.mass_kg, rel=1e-9)


def test_limits_must_be_positive():
    with pytest.raises(ValueError, match="max_speed_xy_mps"):
        ctrl(max_speed_xy_mps=0.0)


def test_an_approach_at_the_speed_limit_does_not_wind_up_the_integral():
    c = ctrl(max_speed_xy_mps=1.0)
    for _ in range(500):
        out = c.update(0.01, [0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [10.0, 0.0, -1.0], [0.0] * 3, [0.0] * 3, 0.0)
    assert out.e_int[0] == 0.0
