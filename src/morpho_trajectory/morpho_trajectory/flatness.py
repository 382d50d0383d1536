r"""Differential flatness of the multirotor: attitude and body rates from a flat trajectory.

Frames: world NED, body FRD, thrust along -z_body. The flat outputs are position and yaw;
the attitude the position controller will command for a perfectly tracked trajectory is the
paper's construction with zero feedback terms (equation numbers by counting the
``\begin{equation}`` environments of the paper):

    f     = a + [0, 0, -g]^T                      eq. (11) per unit mass (e_p = e_v = e_int = 0)
    z_b   = -f / |f|                              eq. (12)
    x_c   = [cos psi, sin psi, 0]^T               eq. (13)
    y_b   = z_b x x_c / |z_b x x_c|               eq. (14)
    x_b   = y_b x z_b                             eq. (15)
    R     = [x_b, y_b, z_b]                       eq. (16)

Body rates follow by differentiating with R' = R [omega]_x (derivation in
:func:`body_rates_from_flatness`). The mass cancels, so everything is per unit mass.
"""
from __future__ import annotations

import numpy as np


def specific_thrust_ned(acc_ned, gravity_mps2: float) -> np.ndarray:
    """f = a + [0, 0, -g]: thrust per unit mass the rotors must give (eq. 11 without feedback)."""
    acc = np.atleast_2d(np.asarray(acc_ned, dtype=float))
    return acc - np.array([0.0, 0.0, gravity_mps2])


def attitude_from_flatness(acc_ned, yaw_rad, gravity_mps2: float) -> np.ndarray:
    """R_des (N, 3, 3), columns x_b, y_b, z_b in NED, from acceleration and yaw (eq. 11-16)."""
    f = specific_thrust_ned(acc_ned, gravity_mps2)
    yaw = np.atleast_1d(np.asarray(yaw_rad, dtype=float))
    z_b = -f / np.linalg.norm(f, axis=1, keepdims=True)
    x_c = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=1)
    y_b = np.cross(z_b, x_c)
    y_b /= np.linalg.norm(y_b, axis=1, keepdims=True)
    x_b = np.cross(y_b, z_b)
    return np.stack([x_b, y_b, z_b], axis=2)


def body_rates_from_flatness(acc_ned, jerk_ned, yaw_rad, yaw_rate_rad_s,
                             gravity_mps2: float) -> np.ndarray:
    """Feed-forward body rates omega (N, 3) in FRD implied by jerk and yaw rate.

    With R = [x_b, y_b, z_b] and R' = R [omega]_x:

    * z_b = -f/|f| gives z_b' = -(I - f^ f^T) j / |f| (f' = jerk), and z_b' = R (omega x e3)
      = omega_y x_b - omega_x y_b, so omega_x = -y_b . z_b' and omega_y = x_b . z_b'.
    * eq. (14) keeps y_b orthogonal to x_c: d/dt (y_b . x_c) = 0 with
      y_b' = -omega_z x_b + omega_x z_b and x_c' = psi' y_c, y_c = [-sin psi, cos psi, 0], so
      omega_z = (omega_x z_b . x_c + psi' y_b . y_c) / (x_b . x_c).

    Where the commanded thrust vanishes (free fall) the attitude is undefined and the result
    is NaN; such a trajectory also fails the thrust check of the feasibility module.
    """
    f = specific_thrust_ned(acc_ned, gravity_mps2)
    jerk = np.atleast_2d(np.asarray(jerk_ned, dtype=float))
    yaw = np.atleast_1d(np.asarray(yaw_rad, dtype=float))
    yaw_rate = np.atleast_1d(np.asarray(yaw_rate_rad_s, dtype=float))
    with np.errstate(invalid="ignore", divide="ignore"):
        R = attitude_from_flatness(acc_ned, yaw, gravity_mps2)
        x_b, y_b, z_b = R[:, :, 0], R[:, :, 1], R[:, :, 2]
        norm_f = np.linalg.norm(f, axis=1)
        f_hat = f / norm_f[:, None]
        z_dot = -(jerk - f_hat * np.sum(f_hat * jerk, axis=1, keepdims=True)) / norm_f[:, None]
        wx = -np.sum(y_b * z_dot, axis=1)
        wy = np.sum(x_b * z_dot, axis=1)
        x_c = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=1)
        y_c = np.stack([-np.sin(yaw), np.cos(yaw), np.zeros_like(yaw)], axis=1)
        wz = (wx * np.sum(z_b * x_c, axis=1) + yaw_rate * np.sum(y_b * y_c, axis=1)) / np.sum(x_b * x_c, axis=1)
    out = np.stack([wx, wy, wz], axis=1)
    out[norm_f < 1e-9] = np.nan
    return out


def tilt_angle_rad(acc_ned, gravity_mps2: float) -> np.ndarray:
    """Angle between the thrust axis -z_b and straight up, from eq. (12): arccos(-f_z / |f|)."""
    f = specific_thrust_ned(acc_ned, gravity_mps2)
    return np.arccos(np.clip(-f[:, 2] / np.linalg.norm(f, axis=1), -1.0, 1.0))


__all__ = ["attitude_from_flatness", "body_rates_from_flatness", "specific_thrust_ned", "tilt_angle_rad"]
