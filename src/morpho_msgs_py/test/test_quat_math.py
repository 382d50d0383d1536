"""The plain-float quaternion math of ``frames`` against scipy's Rotation, its reference.

scipy gave these results before (``Rotation`` objects per message); the replacements must
give the same numbers -- including the quaternion's sign, which scipy does not canonicalise
by default -- and raise where scipy raised.
"""
import itertools
import math
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from morpho_msgs_py import frames as f

EXACT = dict(rtol=0.0, atol=1e-15)      # the same numbers (in practice bit for bit), sign included


def random_quats(n, seed):
    rng = np.random.default_rng(seed)
    return Rotation.random(n, random_state=rng).as_quat()


def near_half_turns(seed):
    """Rotations of pi - eps about random and about axis-aligned axes (w ~ 0: Shepperd's
    non-trace branches, where a naive w-based formula loses all precision)."""
    rng = np.random.default_rng(seed)
    axes = list(rng.normal(size=(20, 3))) + [np.eye(3)[i] for i in range(3)] + [np.array([1.0, 1.0, 0.0]),
                                                                               np.array([1.0, -1.0, 1.0])]
    out = []
    for axis, eps in itertools.product(axes, (0.0, 1e-12, 1e-8, 1e-4)):
        axis = axis / np.linalg.norm(axis)
        out += [Rotation.from_rotvec((math.pi - eps) * axis).as_quat(),
                Rotation.from_rotvec(-(math.pi - eps) * axis).as_quat()]
    return out


def cube_rotations():
    """The 24 proper signed permutation matrices: exact ties between the diagonal and trace."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            M = np.zeros((3, 3))
            M[range(3), perm] = signs
            if np.linalg.det(M) > 0:
                out.append(M)
    assert len(out) == 24
    return out


def special_quats():
    s = math.sqrt(0.5)
    return [np.array(q, dtype=float) for q in (
        [0, 0, 0, 1], [0, 0, 0, -1], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 2.5],
        [s, s, 0, 0], [0.5, 0.5, 0.5, 0.5], [-0.5, 0.5, -0.5, 0.5], [0, 0, s, s], [0, 0, s, -s],
        [1e-9, 0, 0, 1], [0, 0, 1, 1e-9], [3.0, -4.0, 12.0, 0.0])]


ALL_QUATS = (list(random_quats(300, 0)) + [q * k for q, k in zip(random_quats(100, 1), np.geomspace(1e-3, 1e3, 100))]
             + list(-random_quats(50, 2)) + near_half_turns(3) + special_quats())


def test_quat_to_matrix_matches_scipy_incl_non_normalised():
    for q in ALL_QUATS:
        np.testing.assert_allclose(f.quat_to_matrix(q), Rotation.from_quat(q).as_matrix(), **EXACT)
    assert f.quat_to_matrix([0, 0, 0, 1]).tolist() == np.eye(3).tolist()       # a list works too
    qs = np.array(ALL_QUATS)                                                    # and a stack
    np.testing.assert_allclose(f.quat_to_matrix(qs), Rotation.from_quat(qs).as_matrix(), **EXACT)


@pytest.mark.parametrize("canonical", [False, True])
def test_matrix_to_quat_matches_scipy_including_sign(canonical):
    mats = [Rotation.from_quat(q).as_matrix() for q in ALL_QUATS] + cube_rotations() + [np.eye(3)]
    for R in mats:
        q = f.matrix_to_quat(R, canonical=canonical)
        np.testing.assert_allclose(q, Rotation.from_matrix(R).as_quat(canonical=canonical), **EXACT)
        assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-15)
        np.testing.assert_allclose(f.quat_to_matrix(q), R, rtol=0, atol=1e-14)      # and it is R's
    stack = np.array(mats)
    np.testing.assert_allclose(f.matrix_to_quat(stack, canonical=canonical),
                               Rotation.from_matrix(stack).as_quat(canonical=canonical), **EXACT)


def test_matrix_to_quat_keeps_scipys_sign_not_w_positive():
    """scipy's as_quat() (>= 1.x default canonical=False) returns the sign Shepperd's branch
    gives -- the largest-magnitude component positive -- so w can be negative. Kept."""
    R = Rotation.from_rotvec([0.0, 0.0, 3.0]).as_matrix()        # 172 deg about z: z largest
    assert f.matrix_to_quat(R)[2] > 0 and f.matrix_to_quat(R)[3] > 0
    R = Rotation.from_quat([0.9, 0.1, 0.1, -0.3]).as_matrix()
    q = f.matrix_to_quat(R)
    assert q[0] > 0 and q[3] < 0 and f.matrix_to_quat(R, canonical=True)[3] > 0


def test_matrix_to_quat_of_non_orthogonal_matrices_as_scipy():
    """scipy orthogonalises (SVD) a matrix whose M M^T is not within rtol 1e-5 / atol 1e-12
    of I, and converts the others as they are: both sides of both tolerances."""
    rng = np.random.default_rng(4)
    for R in Rotation.random(30, random_state=rng).as_matrix():
        for M in (R * (1 + 3e-6), R * (1 + 1e-2), R * 2.0,
                  R + 1e-14 * rng.normal(size=(3, 3)), R + 1e-9 * rng.normal(size=(3, 3)),
                  R + 1e-3 * rng.normal(size=(3, 3))):
            np.testing.assert_allclose(f.matrix_to_quat(M), Rotation.from_matrix(M).as_quat(), rtol=0, atol=1e-14)


@pytest.mark.parametrize("M", [np.diag([1.0, 1.0, -1.0]), np.zeros((3, 3)), -np.eye(3)])
def test_matrix_to_quat_rejects_reflections_like_scipy(M):
    with pytest.raises(ValueError, match="Non-positive determinant"):
        Rotation.from_matrix(M)
    with pytest.raises(ValueError, match="Non-positive determinant"):
        f.matrix_to_quat(M)


def test_non_finite_and_zero_inputs_raise_like_scipy():
    for q in ([0, 0, 0, 0], [math.nan, 0, 0, 1]):
        with pytest.raises(ValueError, match="zero norm"):
            f.quat_to_matrix(q)
        for conv in f.CONVENTIONS:
            with pytest.raises(ValueError, match="zero norm"):
                f.quat_to_ned_frd(q, conv)
    assert np.isnan(f.quat_to_matrix([math.inf, 0, 0, 1])).all()          # scipy: NaN, no error
    with pytest.raises(np.linalg.LinAlgError):                             # scipy: SVD fails on NaN
        f.matrix_to_quat(np.full((3, 3), math.nan))
    with pytest.raises(np.linalg.LinAlgError):
        f.quat_to_ned_frd([math.inf, 0, 0, 1], "enu")
    with pytest.raises(ValueError, match="unknown mocap convention"):
        f.quat_to_ned_frd([0, 0, 0, 1], "zup")


@pytest.mark.parametrize("conv", f.CONVENTIONS)
def test_quat_frame_changes_match_the_scipy_pipeline(conv):
    """The former implementation, term for term: from_quat -> matrix -> W R B^T -> from_matrix."""
    def ref_to(q):
        return Rotation.from_matrix(f.rotation_to_ned_frd(Rotation.from_quat(q).as_matrix(), conv)).as_quat()

    def ref_from(q):
        return Rotation.from_matrix(f.rotation_from_ned_frd(Rotation.from_quat(q).as_matrix(), conv)).as_quat()

    for q in ALL_QUATS + [Rotation.from_matrix(M).as_quat() for M in cube_rotations()]:
        np.testing.assert_allclose(f.quat_to_ned_frd(q, conv), ref_to(q), **EXACT)
        np.testing.assert_allclose(f.quat_from_ned_frd(q, conv), ref_from(q), **EXACT)
        back = f.quat_from_ned_frd(f.quat_to_ned_frd(q, conv), conv)
        assert Rotation.from_quat(back).approx_equal(Rotation.from_quat(q), atol=1e-12)
    qs = np.array(ALL_QUATS[:20])                                         # stacks, as before
    np.testing.assert_allclose(f.quat_to_ned_frd(qs, conv), np.array([ref_to(q) for q in qs]), **EXACT)


@pytest.mark.parametrize("conv", f.CONVENTIONS)
def test_positions_match_the_matrix_products(conv):
    rng = np.random.default_rng(5)
    for p in list(rng.normal(size=(50, 3))) + [[1, 2, 3], (0.5, -1.0, 2.0), np.arange(3)]:
        out = f.position_to_ned(p, conv)
        assert out.dtype == np.float64 and out.shape == (3,)
        np.testing.assert_array_equal(out, f._WORLD[conv] @ np.asarray(p, dtype=float))
        np.testing.assert_array_equal(f.position_from_ned(p, conv), f._WORLD[conv].T @ np.asarray(p, dtype=float))
    p = rng.normal(size=3)
    assert f.position_to_ned(p, conv) is not p                            # a new array, always
    P = rng.normal(size=(3, 7))                                           # (3, N) stacks, as before
    np.testing.assert_array_equal(f.position_to_ned(P, conv), f._WORLD[conv] @ P)


def test_quat_from_yaw_matches_scipy():
    for yaw in list(np.linspace(-7.0, 7.0, 141)) + [math.pi, -math.pi, 0.0, -0.0]:
        np.testing.assert_allclose(f.quat_from_yaw(yaw), Rotation.from_euler("z", yaw).as_quat(), **EXACT)
    assert np.isnan(f.quat_from_yaw(math.nan)[2:]).all() and np.isnan(f.quat_from_yaw(math.inf)[2:]).all()


def test_yaw_of_quat_matches_scipy_zyx_euler():
    with warnings.catch_warnings():
        warnings.simplefilter("error")                                    # no gimbal lock here
        for q in list(random_quats(300, 6)) + [q * 3.0 for q in random_quats(20, 7)] + near_half_turns(8)[:40]:
            ref = Rotation.from_quat(q).as_euler("ZYX")[0]
            assert f.yaw_of_quat(q) == pytest.approx(ref, abs=1e-14) or abs(abs(ref) - math.pi) < 1e-12


@pytest.mark.parametrize("pitch", [math.pi / 2, -math.pi / 2, math.pi / 2 - 5e-8, -math.pi / 2 + 5e-8])
def test_yaw_of_quat_in_gimbal_lock_as_scipy(pitch):
    q = Rotation.from_euler("ZYX", [0.3, pitch, 0.2]).as_quat()
    with pytest.warns(UserWarning, match="Gimbal lock"):
        ref = Rotation.from_quat(q).as_euler("ZYX")[0]
    with pytest.warns(UserWarning, match="Gimbal lock"):
        assert f.yaw_of_quat(q) == pytest.approx(ref, abs=1e-12)
