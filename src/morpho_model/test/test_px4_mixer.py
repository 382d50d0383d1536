"""PX4 quad-X mixer model at the alpha = 0 geometry, and its saturation handling."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from morpho_model.px4_mixer import Px4Mixer
from morpho_model.geometry import effectiveness_matrix
from morpho_model.vehicle import load_vehicle

V = load_vehicle()
M = Px4Mixer(V)


def test_scales_are_quad_x_with_the_vehicle_spins():
    s = 0.7071067811865476
    assert M.roll_scale == pytest.approx([-s, s, s, -s])     # FR, RL, FL, RR
    assert M.pitch_scale == pytest.approx([s, -s, s, -s])
    assert M.yaw_scale == pytest.approx(V.rotors.spin)       # reversed from PX4's default
    assert M.thrust_scale == pytest.approx(np.ones(4))


def check_mixer_reproduces_wrench(mixer, wrench) -> list[str]:
    """Problems with PX4's mix of normalize(T, tau) for a wrench the rotors can give.

    Known answer: the rotor thrusts u that give [T, tau] at alpha = 0 solve B(0) u = wrench
    (the model's effectiveness matrix, independent of the mixer's own tables); when they
    lie inside [thrust_min_n, thrust_max_n] PX4 must not saturate and must produce them.
    """
    B0 = effectiveness_matrix(0.0, V)
    u_known = np.linalg.solve(B0, wrench)
    r = V.rotors
    if not np.all((u_known > r.thrust_min_n) & (u_known < r.thrust_max_n)):
        return [f"test input {wrench} is not feasible (rotor thrusts {u_known})"]
    u = mixer.mix(mixer.normalize(wrench[0], wrench[1:]))
    problems = []
    if mixer.last_saturated:
        problems.append(f"feasible wrench {wrench} saturated")
    if not np.allclose(u, u_known, atol=1e-9):
        problems.append(f"rotor thrusts {u} != B(0)^-1 wrench {u_known}")
    if not np.allclose(B0 @ u, wrench, atol=1e-9):
        problems.append(f"B(0) u = {B0 @ u} != wrench {wrench}")
    return problems


#: feasible wrenches [T, tau_x, tau_y, tau_z] around hover (rotor thrusts 2.5..7.5 N)
FEASIBLE = [[V.weight_n, 0, 0, 0], [V.weight_n, 0.3, 0, 0], [V.weight_n, 0, -0.4, 0],
            [V.weight_n, 0, 0, 0.05], [V.weight_n, 0.2, -0.1, 0.03], [0.6 * V.weight_n, -0.1, 0.1, -0.04]]


@pytest.mark.parametrize("wrench", FEASIBLE)
def test_normalize_is_the_inverse_of_mix_at_alpha0(wrench):
    assert check_mixer_reproduces_wrench(M, np.array(wrench, dtype=float)) == []


def test_an_infeasible_wrench_saturates():
    """Known answer: at hover the roll torque is limited by one pair of rotors reaching
    thrust_max_n (the other at thrust_min_n); twice that torque cannot be given, a little
    less than half of it can."""
    B0 = effectiveness_matrix(0.0, V)
    r = V.rotors
    # roll torque per newton of differential: B0's roll row; max = hover pair at the limits
    roll_row = B0[1]
    u_max = np.where(roll_row > 0, r.thrust_max_n, r.thrust_min_n)
    tau_roll_max = float(roll_row @ u_max)
    for factor, saturates in ((2.0, True), (0.4, False)):
        M.mix(M.normalize(V.weight_n, [factor * tau_roll_max, 0.0, 0.0]))
        assert M.last_saturated is saturates, (factor, tau_roll_max)
    # and the saturated output never exceeds the rotors' range
    u = M.mix(M.normalize(V.weight_n, [2.0 * tau_roll_max, 0.0, 0.0]))
    assert np.all(u <= r.thrust_max_n + 1e-9) and np.all(u >= r.thrust_min_n - 1e-9)


def test_hover_throttle():
    t = M.hover_throttle
    assert 0.3 < t < 0.6
    thr = M.mix([0, 0, 0, t])
    assert thr == pytest.approx(np.full(4, V.weight_n / 4 / np.cos(V.geometry.motor_tilt_rad)))


def test_roll_command_direction_at_every_alpha():
    """PX4's fixed roll pattern still rolls the folded vehicle the right way (spins matter).

    It also pitches the nose down: the inward-tilted rotors' horizontal forces act at the
    two arms' heights (rotor_z_upper/lower_m), a coupling that grows to ~40 % of the roll
    torque at pi/2, which only the 'allocation' law removes.
    """
    up = M.mix([0.2, 0, 0, 0.5]) - M.mix([0, 0, 0, 0.5])
    for alpha in np.linspace(0, np.pi / 2, 7):
        tau = effectiveness_matrix(alpha, V) @ up
        assert tau[1] > 0 and abs(tau[3]) < 1e-9
        assert -0.5 * tau[1] < tau[2] < 0


def test_airmode_off_never_raises_thrust_and_keeps_roll_over_yaw():
    # low throttle + big roll: thrust is not raised to make room (airmode off)
    out = M.outputs([1.0, 0.0, 0.0, 0.05])
    assert M.last_saturated
    assert np.mean(out) <= 0.05 + 1e-9
    # big yaw with moderate roll: roll differential kept, yaw cut
    ref = M.outputs([0.3, 0.0, 0.0, 0.5])
    out = M.outputs([0.3, 0.0, 1.0, 0.5])
    roll = lambda u: float(np.dot(M.roll_scale, u))
    assert roll(out) == pytest.approx(roll(ref), rel=1e-6)
    yaw = float(np.dot(M.yaw_scale, out))
    assert 0 < yaw < 4.0                               # 4.0 = the unsaturated yaw of 1.0
    # full throttle + roll: thrust reduced to keep the roll differential
    out = M.outputs([0.5, 0, 0, 1.0])
    assert roll(out) == pytest.approx(roll(M.outputs([0.5, 0, 0, 0.5])), rel=1e-6)
    assert np.max(out) <= 1.0


@given(st.lists(st.floats(-5, 5), min_size=4, max_size=4))
@settings(max_examples=200, deadline=None)
def test_outputs_always_in_range(c):
    thr = M.mix(c)
    assert np.all(np.isfinite(thr))
    assert np.all(thr >= V.rotors.thrust_min_n - 1e-9) and np.all(thr <= V.rotors.thrust_max_n + 1e-9)


def test_nan_controls_and_bad_input():
    assert M.mix([np.nan, 0, 0, 0.5]) == pytest.approx(M.mix([0, 0, 0, 0.5]))
    with pytest.raises(ValueError):
        M.mix([0, 0, 0])
    with pytest.raises(ValueError):
        M.normalize(np.nan, [0, 0, 0])
    c = M.normalize(1e6, [1e3, -1e3, 1e3])
    assert c[3] == 1.0 and np.all(np.abs(c[:3]) <= 1.0)
