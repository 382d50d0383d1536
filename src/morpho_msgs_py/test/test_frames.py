"""Edge conversions: ENU/NED, FLU/FRD and Y-up, positions and attitudes."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from morpho_msgs_py import frames as f


def test_enu_ned_mavros_convention():
    assert f.vec_enu_to_ned([1, 2, 3]).tolist() == [2, 1, -3]
    assert f.vec_ned_to_enu(f.vec_enu_to_ned([1, 2, 3])).tolist() == [1, 2, 3]
    assert f.vec_flu_to_frd([1, 2, 3]).tolist() == [1, -2, -3]
    assert f.position_to_ned([1.0, 2.0, 3.0], "yup").tolist() == [1.0, 3.0, -2.0]


@pytest.mark.parametrize("conv", f.CONVENTIONS)
def test_round_trips(conv):
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = Rotation.random(random_state=rng).as_quat()
        p = rng.normal(size=3)
        back = f.quat_from_ned_frd(f.quat_to_ned_frd(q, conv), conv)
        assert Rotation.from_quat(back).approx_equal(Rotation.from_quat(q), atol=1e-12)
        assert f.position_from_ned(f.position_to_ned(p, conv), conv) == pytest.approx(p)


def test_identity_attitudes_and_headings():
    # level, facing east in ENU (FLU x = east) -> NED yaw +90 deg (east), level
    q_enu_east = Rotation.identity().as_quat()
    R = Rotation.from_quat(f.quat_to_ned_frd(q_enu_east, "enu")).as_matrix()
    assert R[:, 0] == pytest.approx([0, 1, 0], abs=1e-12)   # body forward = east
    assert R[:, 2] == pytest.approx([0, 0, 1], abs=1e-12)   # body down = world down
    # Y-up: identity means forward = north, up = up
    R = f.rotation_to_ned_frd(np.eye(3), "yup")
    assert R == pytest.approx(np.eye(3))
    # a body vector rotated into the world agrees in every convention
    rng = np.random.default_rng(1)
    R_ned = Rotation.random(random_state=rng).as_matrix()
    v_frd = rng.normal(size=3)
    for conv in f.CONVENTIONS:
        R_src = f.rotation_from_ned_frd(R_ned, conv)
        v_src_body = f._BODY[conv].T @ v_frd
        assert f._WORLD[conv] @ (R_src @ v_src_body) == pytest.approx(R_ned @ v_frd)


def test_unknown_convention():
    with pytest.raises(ValueError, match="unknown mocap convention"):
        f.position_to_ned([0, 0, 0], "zup")


def test_body_pose_frd_to_flu():
    """A part's pose in the body, FRD-style -> FLU-style: the same physical frame."""
    # +30 deg yaw FRD (clockwise from above, toward the right) is -30 deg yaw FLU
    R_frd = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    R_flu, t_flu = f.body_pose_frd_to_flu(R_frd, [0.1, 0.2, -0.03])
    assert Rotation.from_matrix(R_flu).as_euler("ZYX", degrees=True) == pytest.approx([-30, 0, 0])
    assert t_flu.tolist() == pytest.approx([0.1, -0.2, 0.03])     # right -> -y, above (z -0.03) -> +z
    # any pose: a point p_child maps to the same physical point both ways
    rng = np.random.default_rng(3)
    for _ in range(10):
        R = Rotation.random(random_state=rng).as_matrix()
        t, p_child_frd = rng.normal(size=3), rng.normal(size=3)
        R2, t2 = f.body_pose_frd_to_flu(R, t)
        p_parent_frd = R @ p_child_frd + t
        flu = f.FRD_FROM_FLU.T       # FRD -> FLU
        assert R2 @ (flu @ p_child_frd) + t2 == pytest.approx(flu @ p_parent_frd)
        assert np.linalg.det(R2) == pytest.approx(1.0)
