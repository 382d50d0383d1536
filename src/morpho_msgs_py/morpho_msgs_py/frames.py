"""Frame conversions at the edges of the stack: ENU/NED, FLU/FRD, Y-up mocap.

Inside the stack everything is world NED and body FRD. These functions are the only place
where other conventions are translated (mavros' conventions):

* ENU -> NED: (x, y, z) -> (y, x, -z)
* FLU -> FRD: (x, y, z) -> (x, -y, -z)
* Y-up mocap (x north, y up, z east; right-handed) -> NED: (x, y, z) -> (x, z, -y), body
  (x forward, y up, z right) -> FRD: (x, y, z) -> (x, z, -y)

Quaternions are (x, y, z, w) arrays, scipy's order, and always body -> world. The
flight controller's alpha/2 yaw (paper eq. 18, 22) is vehicle math and lives in
``morpho_control.frames``.
Pure numpy/scipy; no rclpy.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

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


def vec_frd_to_flu(v):
    return FRD_FROM_FLU.T @ np.asarray(v, dtype=float)


def position_to_ned(pos, convention: str) -> np.ndarray:
    """A world position in ``convention`` ('enu', 'ned', 'yup') expressed in NED."""
    _check(convention)
    return _WORLD[convention] @ np.asarray(pos, dtype=float)


def position_from_ned(pos_ned, convention: str) -> np.ndarray:
    _check(convention)
    return _WORLD[convention].T @ np.asarray(pos_ned, dtype=float)


def rotation_to_ned_frd(R_src: np.ndarray, convention: str) -> np.ndarray:
    """Body->world rotation in a source convention -> body(FRD)->world(NED) rotation.

    R_ned_frd = W R_src B^T, where W maps world vectors and B body vectors to NED/FRD.
    """
    _check(convention)
    return _WORLD[convention] @ np.asarray(R_src, dtype=float) @ _BODY[convention].T


def rotation_from_ned_frd(R_ned_frd: np.ndarray, convention: str) -> np.ndarray:
    _check(convention)
    return _WORLD[convention].T @ np.asarray(R_ned_frd, dtype=float) @ _BODY[convention]


def quat_to_ned_frd(q_xyzw, convention: str) -> np.ndarray:
    """Quaternion (x, y, z, w) body->world in ``convention`` -> body FRD -> world NED."""
    R = Rotation.from_quat(np.asarray(q_xyzw, dtype=float)).as_matrix()
    return Rotation.from_matrix(rotation_to_ned_frd(R, convention)).as_quat()


def quat_from_ned_frd(q_xyzw_ned_frd, convention: str) -> np.ndarray:
    R = Rotation.from_quat(np.asarray(q_xyzw_ned_frd, dtype=float)).as_matrix()
    return Rotation.from_matrix(rotation_from_ned_frd(R, convention)).as_quat()
