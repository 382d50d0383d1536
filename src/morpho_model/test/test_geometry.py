"""Alpha geometry, inertia, eq. (6)-(7), adaptation (eq. 25; eq. 26 in the issue numbering) and B(alpha) against the paper."""
import math
from dataclasses import replace

import numpy as np
import pytest

from morpho_model import geometry as g
from morpho_model.effectiveness import attainable_torque_nm, effectiveness_report
from morpho_model.vehicle import load_vehicle

V = load_vehicle()
ALPHAS = np.linspace(0.0, math.pi / 2, 9)
ROLL_PATTERN = np.array([-1.0, 1.0, 1.0, -1.0])    # left side up: FR-, RL+, FL+, RR-
PITCH_PATTERN = np.array([1.0, -1.0, 1.0, -1.0])   # front up


def flat(v=V):
    """The vehicle with both rotor planes through the C.O.M. (the paper's eq. 6-7 setting)."""
    return replace(v, geometry=replace(v.geometry, rotor_z_upper_m=0.0, rotor_z_lower_m=0.0))


def test_arm_angle():
    assert g.arm_angle_A(0.0) == pytest.approx(math.pi / 4)
    assert g.arm_angle_A(math.pi / 2) == pytest.approx(0.0)


def test_inertia_eq3_eq4_and_tensor():
    Ix0 = (V.inertia.I_uy + V.inertia.I_ly + V.inertia.I_ux + V.inertia.I_lx) / 2
    assert g.inertia_x(math.pi / 4, V) == pytest.approx(Ix0)
    assert g.inertia_x(0.0, V) == pytest.approx(V.inertia.I_ux + V.inertia.I_lx)
    assert g.inertia_y(0.0, V) == pytest.approx(V.inertia.I_uy + V.inertia.I_ly)
    for a in ALPHAS:
        A = g.arm_angle_A(a)
        J = g.inertia_tensor_frd(a, V)
        assert J[0, 0] == pytest.approx(g.inertia_x(A, V))
        assert J[1, 1] == pytest.approx(g.inertia_y(A, V))
        assert J[2, 2] == pytest.approx(g.inertia_z(V))
        assert np.allclose(J, J.T)
        assert np.all(np.linalg.eigvalsh(J) > 0)
    # the product of inertia the paper drops: non-zero between the ends, zero at pi/2
    assert abs(g.inertia_tensor_frd(0.0, V)[0, 1]) > 0.05 * g.inertia_x(math.pi / 4, V)
    assert g.inertia_tensor_frd(math.pi / 2, V)[0, 1] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("alpha", ALPHAS)
def test_B_roll_agrees_with_eq6(alpha):
    """The roll pattern of B(alpha) (1 N per rotor) gives 4x eq. (6) with T/4 = 1 N."""
    B = g.effectiveness_matrix(alpha, flat())
    A = g.arm_angle_A(alpha)
    assert B[1] @ ROLL_PATTERN == pytest.approx(4 * g.tau_x_paper(A, 4.0, V), rel=1e-12)
    assert B[1] @ PITCH_PATTERN == pytest.approx(0.0, abs=1e-12)     # decoupled
    assert B[0] @ ROLL_PATTERN == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("alpha", ALPHAS)
def test_B_pitch_agrees_with_corrected_eq7(alpha):
    """Pitch: B gives eq. (7) with the reaction term's sign flipped, never eq. (7) as printed."""
    B = g.effectiveness_matrix(alpha, flat())
    A = g.arm_angle_A(alpha)
    assert B[2] @ PITCH_PATTERN == pytest.approx(4 * g.tau_y_consistent(A, 4.0, V), rel=1e-12)
    if alpha < math.pi / 2 - 1e-9:   # at A = 0 the reaction term vanishes and both agree
        assert B[2] @ PITCH_PATTERN != pytest.approx(4 * g.tau_y_paper(A, 4.0, V), rel=1e-3)


def test_no_spin_choice_satisfies_both_printed_signs():
    reversed_spin = replace(V, rotors=replace(V.rotors, spin=tuple(-s for s in V.rotors.spin)))
    A = g.arm_angle_A(0.5)
    B = g.effectiveness_matrix(0.5, flat(reversed_spin))
    # with the other spins the tilt helps pitch but now hurts roll: eq. (6) fails instead
    assert B[2] @ PITCH_PATTERN == pytest.approx(4 * g.tau_y_paper(A, 4.0, V), rel=1e-12)
    assert B[1] @ ROLL_PATTERN < 4 * g.tau_x_paper(A, 4.0, V) - 1e-3


def test_hover_thrust_is_mg_over_cos_delta_split_evenly_at_every_alpha():
    for a in ALPHAS:
        t = g.hover_thrusts(a, V)
        assert t == pytest.approx(np.full(4, V.weight_n / (4 * math.cos(V.geometry.motor_tilt_rad))))
        force, moment = g.wrench_from_thrusts(a, t, V)
        assert force[2] == pytest.approx(-V.weight_n)
        assert np.allclose(force[:2], 0.0, atol=1e-12) and np.allclose(moment, 0.0, atol=1e-12)


def test_wrench_matches_B():
    rng = np.random.default_rng(3)
    for a in ALPHAS:
        t = rng.uniform(1, 8, 4)
        force, moment = g.wrench_from_thrusts(a, t, V)
        assert np.allclose(g.effectiveness_matrix(a, V) @ t, [-force[2], *moment])


def test_adaptation_reproduces_the_paper():
    k_roll_0, k_pitch_0 = g.adaptation_factors(0.0, V)
    assert (k_roll_0, k_pitch_0) == pytest.approx((1.0, 1.0))
    k_roll_90, _ = g.adaptation_factors(math.pi / 2, V)
    assert k_roll_90 == pytest.approx(1.877, abs=1e-3)            # "around double"
    k_roll_078, _ = g.adaptation_factors(0.78, V)
    assert k_roll_078 == pytest.approx(0.789, abs=1e-3)           # paper reads 0.75 off its figure
    k_pitch = np.array([g.adaptation_factors(a, V)[1] for a in ALPHAS])
    assert k_pitch.max() < 1.09 and k_pitch.min() >= 1.0 - 1e-12  # "almost constant"
    k_pitch_printed = np.array([g.adaptation_factors(a, V, pitch="paper")[1] for a in ALPHAS])
    assert k_pitch_printed.max() == pytest.approx(1.360, abs=1e-3)  # eq. (7) as printed is not
    with pytest.raises(ValueError):
        g.adaptation_factors(0.1, V, pitch="typo")


def test_effectiveness_rank_condition_and_roll_from_tilt():
    for a in ALPHAS:
        r = effectiveness_report(a, V)
        assert r.rank == 4 and np.isfinite(r.condition_number)
    folded, unfolded = effectiveness_report(math.pi / 2, V), effectiveness_report(0.0, V)
    assert folded.roll_without_tilt_nm_per_n == pytest.approx(0.0, abs=1e-12)
    assert unfolded.roll_without_tilt_nm_per_n > 0.1
    assert 0.3 < folded.attainable_torque_nm[0] < 0.25 * unfolded.attainable_torque_nm[0]
    untilted = replace(V, geometry=replace(V.geometry, motor_tilt_rad=0.0))
    assert np.linalg.matrix_rank(g.effectiveness_matrix(math.pi / 2, untilted)) == 3
    assert attainable_torque_nm(0.0, V, 0, thrust_n=1000.0) == 0.0   # infeasible thrust


def test_rotor_layout_is_px4_quad_x_at_alpha_zero():
    r = g.rotor_positions_frd(0.0, V)
    signs = np.sign(r[:, :2])
    assert signs.tolist() == [[1, 1], [-1, -1], [1, -1], [-1, 1]]   # FR, RL, FL, RR
    axes = g.rotor_thrust_axes_frd(0.3, V)
    assert np.allclose(np.linalg.norm(axes, axis=1), 1.0)
    # inward: the horizontal thrust component points back toward the pivot
    assert np.all(np.einsum("ij,ij->i", axes[:, :2], r[:, :2]) < 0)
