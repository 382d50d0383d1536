"""Frame conversions at the edges of the stack: ENU/NED, FLU/FRD, Y-up mocap.

Inside the stack everything is world NED and body FRD. These functions are the only place
where other conventions are translated (mavros' conventions):

* ENU -> NED: (x, y, z) -> (y, x, -z)
* FLU -> FRD: (x, y, z) -> (x, -y, -z)
* Y-up mocap (x north, y up, z east; right-handed) -> NED: (x, y, z) -> (x, z, -y), body
  (x forward, y up, z right) -> FRD: (x, y, z) -> (x, z, -y)

Quaternions are (x, y, z, w) arrays, scipy's order, and always body -> world. The
flight controller's alpha/2 yaw (paper eq. 18, 22) is vehicle math and lives in
``morpho_model.frames``.

The quaternion <-> matrix math (:func:`quat_to_matrix`, :func:`matrix_to_quat`,
:func:`quat_from_yaw`, :func:`yaw_of_quat`) is plain floats for one rotation, numpy for
stacks: it runs per message at 250 Hz, where building a scipy ``Rotation`` cost more than
the rest of the conversion. Each reproduces what scipy's ``Rotation`` gave for the same call
(same formulas, same branch choice and hence the same quaternion sign, same errors); the
tests check that against scipy. Pure numpy; no scipy, no rclpy.
"""
from __future__ import annotations

import math
import warnings

import numpy as np

#: Change-of-basis matrices M with v_target = M @ v_source (all are their own inverse but Y-up).
NED_FROM_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
FRD_FROM_FLU = np.diag([1.0, -1.0, -1.0])
NED_FROM_YUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
FRD_FROM_YUP_BODY = NED_FROM_YUP

CONVENTIONS = ("enu", "ned", "yup")

_WORLD = {"enu": NED_FROM_ENU, "ned": np.eye(3), "yup": NED_FROM_YUP}
_BODY = {"enu": FRD_FROM_FLU, "ned": np.eye(3), "yup": FRD_FROM_YUP_BODY}


def _check(convention: str) -> None:
    if convention not in CONVENTIONS:
        raise ValueError(f"unknown mocap convention {convention!r}; use one of {CONVENTIONS}")


def vec_enu_to_ned(v):
    return NED_FROM_ENU @ np.asarray(v, dtype=float)


def vec_ned_to_enu(v):
    return NED_FROM_ENU.T @ np.asarray(v, dtype=float)


def vec_flu_to_frd(v):
    return FRD_FROM_FLU @ np.asarray(v, dtype=float)


def _signed_permutation(M: np.ndarray) -> tuple[tuple[int, int, int], tuple[float, float, float]]:
    """(index, sign) with (M @ v)[i] == sign[i] * v[index[i]], for a signed permutation matrix M."""
    idx = tuple(int(np.argmax(np.abs(row))) for row in M)
    sgn = tuple(float(M[i, k]) for i, k in enumerate(idx))
    P = np.zeros((3, 3))
    P[range(3), idx] = sgn
    assert np.array_equal(P, M) and sorted(idx) == [0, 1, 2], "not a signed permutation"
    return idx, sgn


def _rotation_table(A: np.ndarray, C: np.ndarray) -> tuple[tuple[int, float], ...]:
    """(k, s) per entry of A R C^T (row-major): (A R C^T).flat[n] == s * R.flat[k] -- exact."""
    (ia, sa), (ic, sc) = _signed_permutation(A), _signed_permutation(C)
    return tuple((3 * ia[i] + ic[j], sa[i] * sc[j]) for i in range(3) for j in range(3))


# The convention matrices are signed permutations, so applying them is picking and negating
# components: exact, and far cheaper than a 3x3 product for one vector.
_POS_TO = {c: _signed_permutation(_WORLD[c]) for c in CONVENTIONS}
_POS_FROM = {c: _signed_permutation(_WORLD[c].T) for c in CONVENTIONS}
_ROT_TO = {c: _rotation_table(_WORLD[c], _BODY[c]) for c in CONVENTIONS}           # W R B^T
_ROT_FROM = {c: _rotation_table(_WORLD[c].T, _BODY[c].T) for c in CONVENTIONS}     # W^T R B
_F64 = np.dtype(np.float64)


def _f64(a) -> np.ndarray:
    """``np.asarray(a, dtype=float)`` without the call when ``a`` already is a float64 array."""
    return a if type(a) is np.ndarray and a.dtype is _F64 else np.asarray(a, dtype=float)


def _permute3(pos, perm: tuple, M: np.ndarray) -> np.ndarray:
    """M @ pos for a signed permutation M given as ``perm`` (see :func:`_signed_permutation`)."""
    a = _f64(pos)
    if a.shape != (3,):                      # (3, N) stacks: as before, one matrix product
        return M @ a
    v = a.tolist()
    (i, j, k), (si, sj, sk) = perm
    return np.array([si * v[i], sj * v[j], sk * v[k]])


def position_to_ned(pos, convention: str) -> np.ndarray:
    """A world position in ``convention`` ('enu', 'ned', 'yup') expressed in NED."""
    _check(convention)
    return _permute3(pos, _POS_TO[convention], _WORLD[convention])


def position_from_ned(pos_ned, convention: str) -> np.ndarray:
    _check(convention)
    return _permute3(pos_ned, _POS_FROM[convention], _WORLD[convention].T)


def rotation_to_ned_frd(R_src: np.ndarray, convention: str) -> np.ndarray:
    """Body->world rotation in a source convention -> body(FRD)->world(NED) rotation.

    R_ned_frd = W R_src B^T, where W maps world vectors and B body vectors to NED/FRD.
    """
    _check(convention)
    return _WORLD[convention] @ np.asarray(R_src, dtype=float) @ _BODY[convention].T


def rotation_from_ned_frd(R_ned_frd: np.ndarray, convention: str) -> np.ndarray:
    _check(convention)
    return _WORLD[convention].T @ np.asarray(R_ned_frd, dtype=float) @ _BODY[convention]


# --- quaternion <-> rotation matrix --------------------------------------------------------------
#
# Scalar versions work on Python floats (one rotation per message); the ``_np`` versions are
# the same formulas on (..., 4) / (..., 3, 3) arrays, for stacks and for the rare inputs that
# need scipy's checks (non-orthogonal matrices, zero / non-finite quaternions).

_ZERO_NORM = "Found zero norm quaternions in `quat`."


def _unit4(x: float, y: float, z: float, w: float) -> tuple[float, float, float, float]:
    """The quaternion divided by its norm; ValueError (scipy's) when the norm is zero or NaN."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0.0:
        raise ValueError(_ZERO_NORM)
    return x / n, y / n, z / n, w / n


def _matrix9(x: float, y: float, z: float, w: float) -> tuple[float, ...]:
    """Row-major rotation matrix of a unit quaternion (scipy's ``as_matrix`` formula)."""
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    return (x2 - y2 - z2 + w2, 2.0 * (xy - zw), 2.0 * (xz + yw),
            2.0 * (xy + zw), -x2 + y2 - z2 + w2, 2.0 * (yz - xw),
            2.0 * (xz - yw), 2.0 * (yz + xw), -x2 - y2 + z2 + w2)


def _quat4(m00: float, m01: float, m02: float, m10: float, m11: float, m12: float,
           m20: float, m21: float, m22: float) -> tuple[float, float, float, float]:
    """Unit quaternion of an orthonormal rotation matrix: Shepperd's method as Markley states it.

    The branch is that of the largest of (m00, m11, m22, trace) -- the first one on a tie, as
    ``np.argmax`` (scipy) picks it -- so the square root is never taken near zero, and the
    sign is scipy's: the component that branch computes from the diagonal (the largest in
    magnitude of x, y, z, w) is positive. No w >= 0 canonicalisation (scipy's
    ``as_quat()`` default neither).
    """
    tr = m00 + m11 + m22
    if m00 >= m11 and m00 >= m22 and m00 >= tr:
        x, y, z, w = 1.0 - tr + 2.0 * m00, m10 + m01, m20 + m02, m21 - m12
    elif m11 >= m22 and m11 >= tr:
        x, y, z, w = m10 + m01, 1.0 - tr + 2.0 * m11, m21 + m12, m02 - m20
    elif m22 >= tr:
        x, y, z, w = m20 + m02, m21 + m12, 1.0 - tr + 2.0 * m22, m10 - m01
    else:
        x, y, z, w = m21 - m12, m02 - m20, m10 - m01, 1.0 + tr
    n = math.sqrt(x * x + y * y + z * z + w * w)
    return x / n, y / n, z / n, w / n


def _canonical4(q: tuple[float, float, float, float]) -> tuple[float, ...]:
    """scipy's canonical sign: w > 0, or the first non-zero of w, x, y, z positive."""
    x, y, z, w = q
    if w < 0 or (w == 0 and (x < 0 or (x == 0 and (y < 0 or (y == 0 and z < 0))))):
        return -x, -y, -z, -w
    return q


def _orthonormal9(a, b, c, d, e, f, g, h, i) -> bool:
    """det > 0 and M M^T close to I as scipy's ``from_matrix`` tests it (rtol 1e-5, atol 1e-12)."""
    if not a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) > 0.0:
        return False
    tol_diag = 1e-12 + 1e-5
    return (abs(a * a + b * b + c * c - 1.0) <= tol_diag and abs(d * d + e * e + f * f - 1.0) <= tol_diag
            and abs(g * g + h * h + i * i - 1.0) <= tol_diag and abs(a * d + b * e + c * f) <= 1e-12
            and abs(a * g + b * h + c * i) <= 1e-12 and abs(d * g + e * h + f * i) <= 1e-12)


def _quat_to_matrix_np(q: np.ndarray) -> np.ndarray:
    n = np.sqrt(np.sum(q * q, axis=-1, keepdims=True))
    if not np.all(n > 0.0):
        raise ValueError(_ZERO_NORM)
    q = q / n
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    m = [x2 - y2 - z2 + w2, 2.0 * (xy - zw), 2.0 * (xz + yw),
         2.0 * (xy + zw), -x2 + y2 - z2 + w2, 2.0 * (yz - xw),
         2.0 * (xz - yw), 2.0 * (yz + xw), -x2 - y2 + z2 + w2]
    return np.stack(m, axis=-1).reshape(q.shape[:-1] + (3, 3))


def _matrix_to_quat_np(m: np.ndarray, canonical: bool) -> np.ndarray:
    """scipy's ``from_matrix(m).as_quat(canonical)`` on (..., 3, 3): determinant check,
    orthogonalisation (SVD) of matrices whose Gramian is not close to I, then Markley."""
    m = np.array(m, dtype=float)             # a copy: the SVD below writes into it
    if m.shape[-2:] != (3, 3):
        raise ValueError(f"Expected `matrix` to have shape (..., 3, 3), got {m.shape}")
    with np.errstate(invalid="ignore"):     # NaN matrices fail in the SVD below, as in scipy
        det = np.linalg.det(m)
    if np.any(det <= 0):
        ind = int(np.flatnonzero(np.atleast_1d(det <= 0))[0])
        raise ValueError("Non-positive determinant (left-handed or null coordinate frame) in "
                         f"rotation matrix {ind}: {m.reshape(-1, 3, 3)[ind]}.")
    gram = m @ np.swapaxes(m, -1, -2)
    ok = np.all(np.isclose(gram, np.eye(3), rtol=1e-5, atol=1e-12), axis=(-2, -1))
    if not np.all(ok):
        U, _, Vt = np.linalg.svd(m[~ok], full_matrices=False)
        m[~ok] = U @ Vt
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = (
        [m[..., i, j] for j in range(3)] for i in range(3))
    tr = m00 + m11 + m22
    choice = np.argmax(np.stack([m00, m11, m22, tr], axis=-1), axis=-1)
    cases = [
        [1 - tr + 2 * m00, m10 + m01, m20 + m02, m21 - m12],
        [m10 + m01, 1 - tr + 2 * m11, m21 + m12, m02 - m20],
        [m20 + m02, m21 + m12, 1 - tr + 2 * m22, m10 - m01],
        [m21 - m12, m02 - m20, m10 - m01, 1 + tr],
    ]
    q = np.empty(m.shape[:-2] + (4,))
    for k, case in enumerate(cases):
        q = np.where((choice == k)[..., None], np.stack(case, axis=-1), q)
    q /= np.sqrt(np.sum(q * q, axis=-1, keepdims=True))
    if canonical:
        x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
        flip = (w < 0) | ((w == 0) & ((x < 0) | ((x == 0) & ((y < 0) | ((y == 0) & (z < 0))))))
        q = np.where(flip[..., None], -q, q)
    return q


def quat_to_matrix(q_xyzw) -> np.ndarray:
    """Rotation matrix of a quaternion (x, y, z, w), normalised first; (..., 4) -> (..., 3, 3).

    ``Rotation.from_quat(q).as_matrix()``: ValueError for a zero (or NaN) norm, NaN entries
    for an infinite one.
    """
    a = _f64(q_xyzw)
    if a.shape != (4,):
        if a.shape[-1:] != (4,):
            raise ValueError(f"Expected `quat` to have shape (..., 4), got {a.shape}.")
        return _quat_to_matrix_np(a)
    return np.array(_matrix9(*_unit4(*a.tolist()))).reshape(3, 3)


def matrix_to_quat(R, canonical: bool = False) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a rotation matrix; (..., 3, 3) -> (..., 4).

    ``Rotation.from_matrix(R).as_quat(canonical)``: ValueError for det <= 0, a matrix not
    orthonormal (to scipy's tolerance) is first replaced by the nearest rotation (SVD), the
    sign is scipy's (see :func:`_quat4`; ``canonical=True``: w >= 0).
    """
    a = _f64(R)
    if a.shape == (3, 3):
        m = a.tolist()
        m9 = (*m[0], *m[1], *m[2])
        if _orthonormal9(*m9):
            q = _quat4(*m9)
            return np.array(_canonical4(q) if canonical else q)
    return _matrix_to_quat_np(a, canonical)


def quat_from_yaw(yaw_rad: float) -> np.ndarray:
    """(0, 0, sin(yaw/2), cos(yaw/2)): ``Rotation.from_euler("z", yaw).as_quat()`` (w < 0 for
    |yaw| > pi, as there; NaN for a non-finite yaw)."""
    yaw = float(yaw_rad)
    if not math.isfinite(yaw):
        return np.array([0.0, 0.0, math.nan, math.nan])
    return np.array([0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)])


_GIMBAL_LOCK = ("Gimbal lock detected. Setting third angle to zero since it is not possible to "
                "uniquely determine all angles.")


def _yaw4(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rad, in [-pi, pi)) of a unit quaternion: ``as_euler("ZYX")[0]``, scipy's algorithm.

    The quaternion method of Bernardes & Viollet (2022) as scipy implements it for the
    intrinsic Z-Y-X sequence; within 1e-7 rad of pitch +-90 deg the roll is taken as zero
    and the yaw carries it, with scipy's warning.
    """
    a, b, c, d = w - y, x + z, y + w, z - x
    half_sum, half_diff = math.atan2(b, a), math.atan2(d, c)
    theta = 2.0 * math.atan2(math.hypot(c, d), math.hypot(a, b))
    if abs(theta) <= 1e-7:
        yaw = 2.0 * half_sum
    elif abs(theta - math.pi) <= 1e-7:
        yaw = 2.0 * half_diff
    else:
        yaw = half_sum + half_diff
        return (yaw + math.pi) % (2.0 * math.pi) - math.pi
    warnings.warn(_GIMBAL_LOCK, UserWarning, stacklevel=3)
    return (yaw + math.pi) % (2.0 * math.pi) - math.pi


def yaw_of_quat(q_xyzw) -> float:
    """Heading (rad) of a body->NED quaternion, Z-Y-X Euler: ``Rotation.from_quat(q).as_euler("ZYX")[0]``."""
    a = _f64(q_xyzw)
    if a.shape != (4,):
        raise ValueError(f"Expected `quat` to have shape (4,), got {a.shape}.")
    return _yaw4(*_unit4(*a.tolist()))


def _quat_change_frames(q_xyzw, table: dict, convention: str, to_ned: bool) -> np.ndarray:
    """The quaternion of the rotation picked and negated through ``table`` (A R C^T)."""
    a = _f64(q_xyzw)
    if a.shape == (4,):
        x, y, z, w = a.tolist()
        n2 = x * x + y * y + z * z + w * w
        if 0.0 < n2 < math.inf:              # finite, non-zero: the float path
            m = _matrix9(*_unit4(x, y, z, w))
            _check(convention)
            return np.array(_quat4(*[s * m[k] for k, s in table[convention]]))
    # stacks, and zero / NaN / infinite quaternions (which raise here as they did in scipy)
    R = quat_to_matrix(a)
    R = rotation_to_ned_frd(R, convention) if to_ned else rotation_from_ned_frd(R, convention)
    return _matrix_to_quat_np(R, False)


def quat_to_ned_frd(q_xyzw, convention: str) -> np.ndarray:
    """Quaternion (x, y, z, w) body->world in ``convention`` -> body FRD -> world NED."""
    return _quat_change_frames(q_xyzw, _ROT_TO, convention, True)


def quat_from_ned_frd(q_xyzw_ned_frd, convention: str) -> np.ndarray:
    return _quat_change_frames(q_xyzw_ned_frd, _ROT_FROM, convention, False)


def body_pose_frd_to_flu(R_frd, origin_frd) -> tuple[np.ndarray, np.ndarray]:
    """A frame fixed in the body (a part: an arm, the flight controller, a rotor), its pose
    given FRD-style (parent and child both x forward, y right, z down) -> the same pose
    FLU-style, as ROS tools (REP-103) see ``base_link`` and its children.

    With F = FRD_FROM_FLU (its own inverse): R_flu = F R_frd F, origin_flu = F origin_frd.
    A yaw of +psi FRD (clockwise seen from above) becomes a yaw of -psi FLU: the same
    physical turn.
    """
    F = FRD_FROM_FLU
    R = F @ np.asarray(R_frd, dtype=float) @ F
    return R, F @ np.asarray(origin_frd, dtype=float)
