"""The attitude integral through a fold, against the plant's physics (issue 14 item 5,
docs/paper-notes.md item 19): a trim learnt unfolded must still be the right one folded."""
import numpy as np
import pytest

from morpho_control.attitude import AttitudeController
from morpho_model.frames import R_imu_from_body
from morpho_model.geometry import effectiveness_matrix
from morpho_model.vehicle import load_vehicle
from morpho_sim.plant import Plant

V = load_vehicle()
HOVER_F = np.array([0.0, 0.0, -V.weight_n])
I3 = np.eye(3)


def _mixer_trim(alpha, motor_constant_scale):
    """Known answer from the plant's physics: the mixer-input torque [roll, pitch, yaw] that
    holds a vehicle whose rotors give ``motor_constant_scale`` times their command still at
    ``alpha`` (PX4's mixer B(0)^-1, the plant's exact wrench matrix)."""
    W = Plant(V, 500.0).wrench_matrix(alpha)
    mix = np.diag(motor_constant_scale) @ np.linalg.inv(effectiveness_matrix(0.0, V))
    return np.linalg.solve(W[2:] @ mix, [-V.weight_n, 0.0, 0.0, 0.0])[1:]


@pytest.mark.parametrize("mode", ["adaptive", "allocation"])
def test_a_motor_trim_learnt_unfolded_holds_through_a_fold(mode):
    """A rotor at 90 % needs the same command at the mixer's input at every alpha (plant
    physics, checked first); the integral learnt at alpha = 0 must give exactly that at
    alpha = 1.0 with no new error to integrate. The paper's plain integral scaled by eq. (25)
    gives k(1.0) = 0.79 of it in roll."""
    kmc = (0.9, 1.0, 1.0, 1.0)
    need0, need1 = _mixer_trim(0.0, kmc), _mixer_trim(1.0, kmc)
    assert need1 == pytest.approx(need0, rel=1e-6)
    ac = AttitudeController(V, mode)
    B0 = effectiveness_matrix(0.0, V)
    ac.update(0.004, I3, np.zeros(3), 0.0, I3, HOVER_F)
    ac.e_int = -need0 / ac.gains.ki              # the trim the integral holds at alpha = 0
    out0 = ac.update(0.004, I3, np.zeros(3), 0.0, I3, HOVER_F)
    out1 = ac.update(0.004, R_imu_from_body(I3, 1.0), np.zeros(3), 1.0, I3, HOVER_F)

    if mode == "adaptive":      # the command at the mixer's input
        assert out0.torque_frd == pytest.approx(need0, rel=1e-6)
        assert out1.torque_frd == pytest.approx(need1, rel=1e-6)
    else:       # the allocation's torque is physical: what the 90 % rotor's error makes at alpha
        rotor_err = np.linalg.solve(B0, np.concatenate([[0.0], need0]))
        for out, a in ((out0, 0.0), (out1, 1.0)):
            made = (effectiveness_matrix(a, V) @ rotor_err)[1:3]
            assert out.torque_frd[:2] == pytest.approx(made, rel=0.1)
