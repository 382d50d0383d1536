"""Frames of the MorphoCopter: flight controller (IMU) frame <-> arms'-midline body frame.

Pure numpy; never imports rclpy.

The flight controller (and its IMU) sits on the lower arm. The body frame of the paper
keeps x on the midline between the arms (section II-B), so as the joint opens by alpha the
lower arm -- and the flight controller with it -- turns by +alpha/2 about body z relative
to the body frame. The flight controller's axes expressed in the body frame are

    x_fc = (cos(alpha/2), sin(alpha/2), 0),   i.e.   R_body_fc = Rz(+alpha/2).

Hence (paper eq. 22, exactly as printed)

    omega_body = Rz(alpha/2) omega_fc

and, for the attitude (paper eq. 18 -- the 18th ``equation`` environment of the .tex,
the one the issue calls eq. 19)

    R_world_body = R_world_fc Rz(alpha/2)^T.

**Paper discrepancy.** Eq. 18 as printed *left*-multiplies R_IMU by Rz(-alpha/2), which is
a rotation of the *world* frame about world z. That equals the correct right-multiplication
only when the vehicle is level (then both are a pure yaw offset); with any roll or pitch the
printed product mixes world and body axes and yields a wrong roll/pitch split. We implement
the right-multiplication, which is what eq. 22 (the rates) implies.

Equation numbers in this package follow the order of the ``equation`` environments in
``reference/morphocopter-paper.tex``: (11) f_des, (12)-(16) R_des, (17)-(18) R, (19) e_R,
(20) integral, (21) e_W, (22) omega, (23) tau', (24) T, (25) tau_des. The issue text
numbers the same equations one higher in places (e.g. "eq. 25 thrust", "eq. 26 scaling").
"""
from __future__ import annotations

import math

import numpy as np

__all__ = [
    "rot_z",
    "fc_to_body_rotation",
    "R_body_from_imu",
    "R_imu_from_body",
    "omega_body_from_imu",
    "omega_imu_from_body",
    "vee",
    "hat",
    "cross3",
    "quat_xyzw_to_R",
    "R_to_quat_xyzw",
    "yaw_of_R",
    "euler_frd_from_R",
    "attitude_error",
    "collective_thrust",
]


def rot_z(angle_rad: float) -> np.ndarray:
    """Rotation matrix about z by ``angle_rad`` (right-handed, active)."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def fc_to_body_rotation(alpha_rad: float) -> np.ndarray:
    """R_body_fc = Rz(+alpha/2): maps vectors in the flight-controller (IMU) frame to body FRD.

    Its matrix is the one printed in eq. (22) of the paper.
    """
    return rot_z(0.5 * float(alpha_rad))


def R_body_from_imu(R_imu: np.ndarray, alpha_rad: float) -> np.ndarray:
    """Body (midline FRD -> NED) attitude from the flight controller's (FC FRD -> NED) attitude.

    R_world_body = R_world_fc Rz(alpha/2)^T -- the corrected eq. (18): the paper's printed
    left-multiplication ``Rz(-alpha/2) R_IMU`` is only right in level flight.
    """
    return np.asarray(R_imu, dtype=float) @ fc_to_body_rotation(alpha_rad).T


def R_imu_from_body(R_body: np.ndarray, alpha_rad: float) -> np.ndarray:
    """Inverse of :func:`R_body_from_imu`: R_world_fc = R_world_body Rz(alpha/2)."""
    return np.asarray(R_body, dtype=float) @ fc_to_body_rotation(alpha_rad)


def omega_body_from_imu(omega_imu, alpha_rad: float) -> np.ndarray:
    """Body rates (FRD, rad/s) from the IMU's rates: omega = Rz(alpha/2) omega_IMU -- eq. (22)."""
    return fc_to_body_rotation(alpha_rad) @ np.asarray(omega_imu, dtype=float)


def omega_imu_from_body(omega_body, alpha_rad: float) -> np.ndarray:
    """Inverse of :func:`omega_body_from_imu`: omega_IMU = Rz(alpha/2)^T omega."""
    return fc_to_body_rotation(alpha_rad).T @ np.asarray(omega_body, dtype=float)


def vee(M: np.ndarray) -> np.ndarray:
    """The vee map so(3) -> R^3: inverse of :func:`hat` (takes the skew part's axial vector)."""
    M = np.asarray(M, dtype=float)
    return np.array([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]]) * 0.5


def hat(v) -> np.ndarray:
    """The hat map R^3 -> so(3): hat(a) b = a x b."""
    x, y, z = (float(c) for c in v)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def cross3(a, b) -> np.ndarray:
    """a x b for 3-vectors (much cheaper than np.cross on single vectors)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def quat_xyzw_to_R(q) -> np.ndarray:
    """Rotation matrix of a unit quaternion (x, y, z, w), scipy's order; normalises first."""
    x, y, z, w = (float(c) for c in q)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0.0 or not math.isfinite(n):
        raise ValueError(f"quaternion must be finite and non-zero, got {q!r}")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def R_to_quat_xyzw(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) with w >= 0 of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(max(1.0 + R[0, 0] - R[1, 1] - R[2, 2], 1e-300))
        q = [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(max(1.0 + R[1, 1] - R[0, 0] - R[2, 2], 1e-300))
        q = [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(max(1.0 + R[2, 2] - R[0, 0] - R[1, 1], 1e-300))
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s]
    q = np.asarray(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def yaw_of_R(R: np.ndarray) -> float:
    """Heading (rad) of a body->NED rotation: angle of body x projected on the N-E plane."""
    R = np.asarray(R, dtype=float)
    return math.atan2(R[1, 0], R[0, 0])


def euler_frd_from_R(R: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) in rad, aerospace Z-Y-X convention, of a body FRD -> NED rotation."""
    R = np.asarray(R, dtype=float)
    pitch = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    roll = math.atan2(R[2, 1], R[2, 2])
    yaw = math.atan2(R[1, 0], R[0, 0])
    return np.array([roll, pitch, yaw])


def attitude_error(R: np.ndarray, R_des: np.ndarray) -> np.ndarray:
    """e_R = 1/2 vee(R_des^T R - R^T R_des) -- eq. (19), corrected to Lee's geometric error.

    Positive along an axis when R is rotated positively about it past R_des, so the
    restoring torque is -kp e_R.
    """
    E = (R_des.T @ R).tolist()
    return 0.5 * np.array([E[2][1] - E[1][2], E[0][2] - E[2][0], E[1][0] - E[0][1]])


def collective_thrust(f_des_ned: np.ndarray, R: np.ndarray) -> float:
    """T = f_des . (-z_b), >= 0 -- eq. (24) with the FRD sign (thrust acts along -z_b)."""
    return max(0.0, -float(np.dot(f_des_ned, R[:, 2])))
