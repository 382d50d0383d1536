"""Physics invariants of the plant: free fall, torque-free spin, hover thrust, motors, contact."""
import math
from dataclasses import replace

import numpy as np
import pytest

from morpho_model.geometry import hover_thrusts, inertia_tensor_frd, wrench_from_thrusts
from morpho_model.vehicle import load_vehicle
from morpho_sim.disturbances import Drag
from morpho_sim.plant import Plant, overlap_fraction

V = load_vehicle()
ALPHAS = np.linspace(0.0, math.pi / 2, 7)


def no_idle(v=V):
    """The vehicle with motors that can stop completely (for a true free fall)."""
    return replace(v, rotors=replace(v.rotors, thrust_min_n=0.0))


def test_free_fall_is_exact():
    p = Plant(no_idle(), drag=None)
    p.reset((1.0, -2.0, -100.0), 0.3, 0.4, vel_ned=(0.5, 0.0, -1.0), rotor_thrusts_n=np.zeros(4))
    p.step(np.zeros(4), None, 2.0)
    g = V.gravity_mps2
    s = p.state
    assert s.t == pytest.approx(2.0)
    assert s.pos_ned == pytest.approx([2.0, -2.0, -100.0 - 2.0 + 0.5 * g * 4.0], abs=1e-9)
    assert s.vel_ned == pytest.approx([0.5, 0.0, -1.0 + 2.0 * g], abs=1e-9)
    assert s.omega_frd == pytest.approx(np.zeros(3), abs=1e-12)


@pytest.mark.parametrize("fold", [False, True])
def test_torque_free_spin_conserves_angular_momentum(fold):
    """No thrust, no drag: the world angular momentum is constant -- also while the arms fold
    (internal motion), and the kinetic energy is constant when they do not."""
    p = Plant(no_idle(), drag=None, linkage=None)
    w0 = np.array([2.0, -1.5, 3.0])
    p.reset((0, 0, -1000.0), 0.0, 0.2, omega_frd=w0, rotor_thrusts_n=np.zeros(4))
    H0 = p.angular_momentum_ned
    J = inertia_tensor_frd(0.2, V)
    assert H0 == pytest.approx(J @ w0)
    E0 = 0.5 * w0 @ J @ w0
    p.step(np.zeros(4), math.pi / 2 if fold else None, 3.0)
    H1 = p.angular_momentum_ned
    assert np.linalg.norm(H1 - H0) < 1e-8 * np.linalg.norm(H0)
    w1 = p.omega_frd
    if fold:
        assert p.state.alpha_rad > 1.0
        assert not np.allclose(w1, w0, atol=0.1)         # the spin changed as the shape did
    else:
        assert 0.5 * w1 @ J @ w1 == pytest.approx(E0, rel=1e-8)
        assert not np.allclose(w1, w0, atol=0.1)         # an asymmetric body precesses


def test_folding_from_rest_yaws_the_body():
    """The arms' relative rotation is internal: the body counter-rotates so that H stays 0."""
    p = Plant(no_idle(), drag=None, linkage=None)
    p.reset((0, 0, -1000.0), 0.0, 0.0, rotor_thrusts_n=np.zeros(4))
    p.step(np.zeros(4), math.pi / 2, 0.5)
    assert p.state.alpha_rate_rad_s > 0
    assert np.linalg.norm(p.angular_momentum_ned) < 1e-12
    i = V.inertia
    dI = (i.I_lx + i.I_ly) - (i.I_ux + i.I_uy)
    Jzz = inertia_tensor_frd(p.state.alpha_rad, V)[2, 2]
    assert p.state.omega_frd[2] == pytest.approx(-0.5 * p.state.alpha_rate_rad_s * dI / Jzz, rel=1e-3)


@pytest.mark.parametrize("alpha", ALPHAS)
def test_hover_thrust_is_mg_over_cos_delta_split_over_four_rotors(alpha):
    p = Plant(V)
    p.reset((0, 0, -5.0), 0.2, alpha)
    T = p.hover_thrusts()
    d = V.geometry.motor_tilt_rad
    assert T.sum() == pytest.approx(V.weight_n / math.cos(d))
    assert T == pytest.approx(hover_thrusts(alpha, V))
    assert np.all(T > 0)
    p.step(T, alpha, 2.0)
    s = p.state
    assert s.pos_ned == pytest.approx([0, 0, -5.0], abs=1e-9)
    assert s.vel_ned == pytest.approx(np.zeros(3), abs=1e-9)
    assert s.omega_frd == pytest.approx(np.zeros(3), abs=1e-9)


@pytest.mark.parametrize("alpha", [0.0, 0.37, 1.0, 1.5])
def test_wrench_tables_match_the_model(alpha):
    p = Plant(V)
    p.reset((0, 0, -5.0), 0.0, alpha)
    p._tables_at(alpha)
    u = np.array([3.0, 5.0, 4.0, 6.5])
    F, M = wrench_from_thrusts(alpha, u, V)
    w = p._W @ u
    assert w[:3] == pytest.approx(F, rel=1e-5, abs=1e-9)
    assert w[3:] == pytest.approx(M, rel=1e-4, abs=1e-7)
    Jinv = np.asarray(p._Jinv_f).reshape(3, 3)
    assert Jinv == pytest.approx(np.linalg.inv(inertia_tensor_frd(alpha, V)), rel=1e-4)


def test_motor_lag_and_limits():
    p = Plant(V, drag=None)
    p.reset((0, 0, -100.0), 0.0, 0.0, rotor_thrusts_n=np.full(4, 2.0))
    tau = V.rotors.time_constant_s
    p.step(np.full(4, 6.0), None, tau)
    assert p.thrusts == pytest.approx(6.0 - 4.0 * math.exp(-1.0), rel=1e-6)
    p.step(np.full(4, 100.0), None, 1.0)
    assert p.thrusts == pytest.approx(np.full(4, V.rotors.thrust_max_n), rel=1e-6)
    p.step([np.nan, -5, 0, 0], None, 1.0)
    assert p.thrusts == pytest.approx(np.full(4, V.rotors.thrust_min_n), rel=1e-6)
    with pytest.raises(ValueError):
        p.step([1, 2, 3], None)


def test_drag_slows_and_wind_pushes():
    from morpho_sim.disturbances import ConstantWind

    p = Plant(V, drag=Drag(0.5, 0.0), disturbances=[ConstantWind((2.0, 0, 0))])
    p.reset((0, 0, -50.0), 0.0, 0.0)
    p.step(p.hover_thrusts(), None, 1.0)
    assert p.state.vel_ned[0] > 0.1                      # blown north


def test_ground_contact_and_crash():
    p = Plant(V)
    p.reset((0, 0, 0.0), 0.0, 0.0)                       # resting on the ground
    assert p.on_ground
    p.step(np.full(4, V.rotors.thrust_min_n), None, 1.0)
    assert p.state.pos_ned[2] == 0.0 and not p.crashed
    acc = p.specific_force_frd()
    assert acc == pytest.approx([0, 0, -V.gravity_mps2])
    p.step(np.full(4, 8.0), None, 0.5)                   # lift off
    assert p.state.pos_ned[2] < -0.05 and not p.on_ground
    p = Plant(V)
    p.reset((0, 0, -3.0), 0.0, 0.0, rotor_thrusts_n=np.full(4, 0.2))
    p.step(np.full(4, 0.2), None, 2.0)                   # drops from 3 m
    assert p.crashed and "ground impact" in p.crash_reason
    t = p.t
    p.step(np.full(4, 9.0), None, 1.0)                   # a crashed plant stays put
    assert p.t == t


def test_world_collision_with_the_rotor_discs():
    box = ([1.0, -1.0, -3.0], [1.5, 1.0, 0.0])           # a wall 1 m north
    p = Plant(V, world=[box])
    p.reset((0.5, 0, -1.0), 0.0, 0.0)
    c0 = p.clearance_m()
    reach = V.geometry.arm_length_m * math.cos(math.pi / 4) + V.geometry.footprint_diameter_m / 2
    assert c0 == pytest.approx(0.5 - reach, abs=1e-9)
    p.reset((0.5, 0, -1.0), 0.0, 0.0, vel_ned=(1.0, 0, 0))
    p.step(p.hover_thrusts(), None, 1.0)
    assert p.crashed and "collision" in p.crash_reason


def test_deterministic_and_rate_checks():
    def run():
        p = Plant(V)
        p.reset((0, 0, -2.0), 0.1, 0.3, omega_frd=(0.2, 0.1, -0.3))
        p.step(p.hover_thrusts() + [0.1, -0.1, 0.05, 0.0], 1.2, 1.5)
        return p.y
    assert run() == run()
    with pytest.raises(ValueError):
        Plant(V, rate_hz=200)
    with pytest.raises(ValueError):
        Plant(V, overlap_lift_loss=2.0)


def test_overlap_lift_loss():
    D = V.geometry.prop_diameter_m
    assert overlap_fraction(0.0, D) == 1.0 and overlap_fraction(D, D) == 0.0
    assert overlap_fraction(D / 2, D) == pytest.approx(0.3910, abs=1e-3)   # lens of half-offset discs
    p = Plant(V, overlap_lift_loss=0.3)
    assert p.lift_factors(0.0) == pytest.approx(np.ones(4))
    f = p.lift_factors(math.pi / 2)
    assert f == pytest.approx([1, 1, 0.7, 0.7])
    p.reset((0, 0, -5.0), 0.0, math.pi / 2)
    T = p.hover_thrusts()
    assert T.sum() > V.weight_n / math.cos(V.geometry.motor_tilt_rad)   # costs thrust
    p.step(T, None, 1.0)
    assert p.state.vel_ned == pytest.approx(np.zeros(3), abs=1e-9)


def test_centre_of_mass_moves_with_alpha():
    p = Plant(V, arm_com_offsets_m=(0.0, 0.02), upper_arm_mass_fraction=0.3)
    c0, c1 = p.com_offset_frd(0.0), p.com_offset_frd(math.pi / 2)
    assert not np.allclose(c0, c1)
    assert c1 == pytest.approx([0.7 * 0.02, 0, 0])
    p.reset((0, 0, -5.0), 0.0, 0.6)
    T = p.hover_thrusts()
    assert not np.allclose(T, hover_thrusts(0.6, V), atol=1e-3)          # lever arms changed
    p.step(T, None, 1.0)
    assert p.state.omega_frd == pytest.approx(np.zeros(3), abs=1e-7)     # table interpolation
    assert p.pivot_pos_ned == pytest.approx(p.state.pos_ned - p.R @ p.com_offset_frd(0.6))


def test_servo_command_path_and_imu_helper():
    from morpho_model.fold_servo import vehicle_linkage
    from morpho_model import linkage as lk

    p = Plant(V)
    p.reset((0, 0, -5.0), 0.4, 0.0)
    servo = 1.0
    p.step(p.hover_thrusts(), None, 2.0, servo_cmd_rad=servo)
    assert p.state.servo_rad == pytest.approx(servo)
    assert p.state.alpha_rad == pytest.approx(lk.forward(vehicle_linkage(V), servo), abs=1e-6)
    s = p.imu_sample()
    # FC frame = body yawed by +alpha/2; at hover the accelerometer reads -g along FC z
    assert s.R_fc @ np.array([1.0, 0, 0]) == pytest.approx(
        p.R @ np.array([math.cos(p.state.alpha_rad / 2), math.sin(p.state.alpha_rad / 2), 0]), abs=0.02)
    assert s.accel_frd == pytest.approx([0, 0, -V.gravity_mps2], abs=0.3)
