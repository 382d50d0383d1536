"""Flight-controller frame <-> midline body frame (eq. 18 corrected, eq. 22)."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from morpho_model.frames import (R_body_from_imu, R_imu_from_body, R_to_quat_xyzw, cross3,
                                   euler_frd_from_R, fc_to_body_rotation, hat,
                                   omega_body_from_imu, omega_imu_from_body, quat_xyzw_to_R,
                                   vee)

ALPHAS = np.linspace(0.0, math.pi / 2, 5)


def test_eq22_matrix_as_printed():
    a = 1.1
    c, s = math.cos(a / 2), math.sin(a / 2)
    assert fc_to_body_rotation(a) == pytest.approx(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]))
    # x of the flight controller expressed in the body frame
    assert fc_to_body_rotation(a)[:, 0] == pytest.approx([c, s, 0])


@pytest.mark.parametrize("alpha", ALPHAS)
def test_attitude_and_rate_transforms_are_consistent(alpha):
    """If the FC frame turns with omega_fc, the body frame turns with Rz(alpha/2) omega_fc."""
    rng = np.random.default_rng(1)
    R_b = Rotation.from_rotvec(rng.normal(0, 0.5, 3)).as_matrix()
    w_b = rng.normal(0, 1, 3)
    dt = 1e-6
    R_b2 = R_b @ Rotation.from_rotvec(w_b * dt).as_matrix()
    R_fc, R_fc2 = R_imu_from_body(R_b, alpha), R_imu_from_body(R_b2, alpha)
    w_fc = Rotation.from_matrix(R_fc.T @ R_fc2).as_rotvec() / dt
    assert omega_body_from_imu(w_fc, alpha) == pytest.approx(w_b, rel=1e-5, abs=1e-6)
    assert omega_imu_from_body(w_b, alpha) == pytest.approx(w_fc, rel=1e-5, abs=1e-6)
    assert R_body_from_imu(R_fc, alpha) == pytest.approx(R_b)


def test_printed_eq18_agrees_only_in_level_flight():
    a = 1.2
    Rz_m = fc_to_body_rotation(a).T          # the printed matrix [[c, s], [-s, c]]
    level = Rotation.from_euler("z", 0.4).as_matrix()
    assert Rz_m @ level == pytest.approx(R_body_from_imu(level, a))
    tilted = Rotation.from_euler("ZYX", [0.4, 0.3, -0.2]).as_matrix()
    printed = Rz_m @ tilted
    correct = R_body_from_imu(tilted, a)
    # same heading, different roll/pitch: the printed product rotates about world z
    assert not np.allclose(printed, correct, atol=1e-3)
    assert euler_frd_from_R(correct)[:2] != pytest.approx(euler_frd_from_R(printed)[:2], abs=1e-3)


def test_helpers():
    rng = np.random.default_rng(0)
    for _ in range(20):
        a, b = rng.normal(size=3), rng.normal(size=3)
        assert cross3(a, b) == pytest.approx(np.cross(a, b))
        assert vee(hat(a)) == pytest.approx(a)
        q = Rotation.random(random_state=int(rng.integers(1000))).as_quat()
        R = quat_xyzw_to_R(q)
        assert R == pytest.approx(Rotation.from_quat(q).as_matrix())
        q2 = R_to_quat_xyzw(R)
        assert abs(abs(np.dot(q2, q)) - 1) < 1e-12 and q2[3] >= 0
    with pytest.raises(ValueError):
        quat_xyzw_to_R([0, 0, 0, 0])
    rpy = euler_frd_from_R(Rotation.from_euler("ZYX", [0.3, 0.2, 0.1]).as_matrix())
    assert rpy == pytest.approx([0.1, 0.2, 0.3])
