"""Position controller, eqs. 11-16: hover, R_des geometry, yaw, limits, anti-windup, NaN-free."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from morpho_control.position import PositionController, desired_rotation
from morpho_model.vehicle import load_vehicle

V = load_vehicle()
Z3 = np.zeros(3)


def step(pc, pos=Z3, vel=Z3, pos_des=Z3, vel_des=Z3, acc=Z3, yaw=0.0, dt=0.01):
    return pc.update(dt, pos, vel, pos_des, vel_des, acc, yaw)


def test_hover_force_and_level_attitude():
    out = step(PositionController(V), yaw=0.7)
    assert out.f_des_ned == pytest.approx([0, 0, -V.weight_n])          # eq. 11 at zero error
    assert out.thrust_n == pytest.approx(V.weight_n)
    Rz = np.array([[math.cos(0.7), -math.sin(0.7), 0], [math.sin(0.7), math.cos(0.7), 0], [0, 0, 1]])
    assert out.R_des == pytest.approx(Rz)
    assert out.tilt_rad == pytest.approx(0.0)


def test_error_directions():
    pc = PositionController(V)
    out = step(pc, pos=np.array([-0.1, 0.0, 0.0]))      # 10 cm south of the setpoint
    assert out.f_des_ned[0] > 0                          # push north
    z_b = out.R_des[:, 2]
    assert z_b[0] < 0                                    # body z tilts so that -z_b points north
    out = step(PositionController(V), pos=np.array([0.0, 0.0, 0.2]))   # 20 cm too low
    assert -out.f_des_ned[2] > V.weight_n


@given(st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3), st.floats(-20, 20))
@settings(max_examples=60, deadline=None)
def test_R_des_is_a_rotation_with_the_heading(f, yaw):
    f = np.array(f)
    f[2] = -abs(f[2]) - 1.0                              # upward force
    R = desired_rotation(f, yaw)
    assert R.T @ R == pytest.approx(np.eye(3), abs=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0)
    assert R[:, 2] == pytest.approx(-f / np.linalg.norm(f))              # eq. 12
    x_c = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    assert abs(R[:, 1] @ x_c) < 1e-9                    # eq. 14: y_b is perpendicular to x_c
    assert R[:, 0] @ x_c > 0                            # body x keeps the heading


def test_yaw_wraps_without_a_jump():
    a = step(PositionController(V), yaw=math.pi - 1e-3).R_des
    b = step(PositionController(V), yaw=-math.pi + 1e-3).R_des
    assert np.linalg.norm(a - b) < 5e-3
    c = step(PositionController(V), yaw=0.3 + 4 * math.pi).R_des
    assert c == pytest.approx(step(PositionController(V), yaw=0.3).R_des)


def test_tilt_and_thrust_limits():
    # the speed and acceleration limits off: the tilt and thrust limits alone
    unlimited = dict(max_speed_xy_mps=1e6, max_speed_z_mps=1e6, max_accel_xy_mps2=1e6)
    pc = PositionController(V, **unlimited)
    out = step(pc, pos=np.array([-50.0, 0, 0]))
    assert out.tilt_rad == pytest.approx(V.limits.max_tilt_rad)
    assert out.saturated_xy
    up = step(PositionController(V, **unlimited), pos=np.array([0, 0, 50.0]))
    assert -up.f_des_ned[2] == pytest.approx(pc.thrust_max_n)
    assert up.thrust_n <= pc.thrust_max_n + 1e-9 and up.saturated_z
    down = step(PositionController(V, **unlimited), pos=np.array([0, 0, -50.0]))
    assert -down.f_des_ned[2] == pytest.approx(pc.thrust_min_n) and down.saturated_z
    both = step(PositionController(V, **unlimited), pos=np.array([-50.0, 30.0, 50.0]))
    assert both.thrust_n <= pc.thrust_max_n + 1e-9
    assert both.tilt_rad <= V.limits.max_tilt_rad + 1e-9


def test_anti_windup_clamp_and_conditional_integration():
    pc = PositionController(V)
    for _ in range(1000):          # 10 s of 0.2 m (not saturating): 2 m s, beyond the clamp
        out = step(pc, pos=np.array([-0.2, 0.0, 0.0]))
    assert out.e_int[0] == pytest.approx(pc.gains.integral_limit_m_s) and not out.saturated_xy
    assert out.e_int[1:] == pytest.approx([0.0, 0.0])
    pc = PositionController(V)
    for _ in range(300):                                # saturated: x is not integrated
        out = step(pc, pos=np.array([-50.0, 0.0, 0.0]))
    assert out.e_int[0] == 0.0
    pc.reset()
    assert np.all(pc.e_int == 0)
    # a small error integrates
    pc = PositionController(V)
    out = step(pc, pos=np.array([-0.1, 0, 0]))
    assert out.e_int[0] == pytest.approx(0.001)


finite = st.floats(-1e4, 1e4, allow_nan=False)
vec = st.lists(finite, min_size=3, max_size=3)


@given(vec, vec, vec, vec, vec, finite, st.floats(1e-4, 1.0))
@settings(max_examples=150, deadline=None)
def test_nan_free_on_random_finite_inputs(p, v, pd, vd, a, yaw, dt):
    pc = PositionController(V)
    for _ in range(3):
        out = pc.update(dt, p, v, pd, vd, a, yaw)
    for x in (out.f_des_ned, out.R_des, out.thrust_n, out.e_int):
        assert np.all(np.isfinite(x))
    assert out.thrust_n <= pc.thrust_max_n + 1e-6
    assert out.tilt_rad <= V.limits.max_tilt_rad + 1e-6
    assert out.R_des.T @ out.R_des == pytest.approx(np.eye(3), abs=1e-9)


@pytest.mark.parametrize("bad", [
    dict(pos=[np.nan, 0, 0]), dict(vel=[0, np.inf, 0]), dict(acc=[0, 0]), dict(yaw=np.nan),
    dict(dt=0.0), dict(dt=-1.0), dict(dt="x")])
def test_rejects_bad_input(bad):
    kw = dict(pos=Z3, vel=Z3, pos_des=Z3, vel_des=Z3, acc=Z3, yaw=0.0, dt=0.01)
    kw.update(bad)
    with pytest.raises(ValueError):
        step(PositionController(V), **kw)


def test_bad_limits_rejected():
    with pytest.raises(ValueError):
        PositionController(V, thrust_min_n=10.0, thrust_max_n=5.0)
    with pytest.raises(ValueError):
        PositionController(V, max_tilt_rad=math.radians(95))
