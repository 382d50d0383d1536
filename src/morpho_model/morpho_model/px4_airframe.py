"""The MorphoCopter as PX4's control allocator and rate controller see it, at a fold angle.

Pure numpy, no PX4 code: what the bridge needs to schedule PX4's own parameters to the fold
(``rates_scheduled`` mode, docs/px4_bridge.md "Gain and geometry scheduling").

* :func:`ca_rotor_params` -- the ``CA_ROTORn_*`` geometry of the true vehicle at alpha, in
  the flight controller's frame (PX4's body frame is the FC's: it sits on the lower arm,
  yawed by +alpha/2 from the body midline), as *equivalent vertical rotors* (see there).
* :func:`px4_mix` -- PX4's allocation of that geometry: the effectiveness of each rotor
  column (ActuatorEffectivenessRotors), its pseudo-inverse and PX4's normalisation
  (ControlAllocationPseudoInverse), i.e. which motor outputs a normalised torque command
  of 1 asks for.
* :func:`rate_gain_factors` -- eq. (25)'s k_roll(alpha), k_pitch(alpha) for PX4's roll and
  pitch rate axes: the factor on ``MC_ROLLRATE_K`` / ``MC_PITCHRATE_K`` that keeps each
  axis' loop gain (authority per unit command over inertia) what it was at alpha = 0.

The paper's factors (:func:`morpho_model.geometry.adaptation_factors`) assume the fixed X
mixing of its PX4 v1.13 and the body axes. PX4 v1.14+ normalises its allocation matrix
(the unit command depends on the geometry it was given), and its axes are the FC's, which
turn by alpha/2 against the body's; the factors here follow both. At alpha = 0 the frames
coincide and every factor is 1.
"""
from __future__ import annotations

import math

import numpy as np

from .geometry import effectiveness_matrix, inertia_tensor_frd
from .vehicle import Vehicle

__all__ = ["fc_from_body", "ca_rotor_params", "ca_param_names", "px4_mix", "rate_gain_factors",
           "ROTOR_COUNT"]

ROTOR_COUNT = 4
_CA_FIELDS = ("PX", "PY", "PZ", "AX", "AY", "AZ", "CT", "KM")


def fc_from_body(alpha_rad: float) -> np.ndarray:
    """R_fc_body: maps body-FRD vectors into the flight controller's frame, Rz(alpha/2)^T."""
    a = 0.5 * float(alpha_rad)
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def ca_param_names() -> list[str]:
    """Every parameter :func:`ca_rotor_params` sets, in a fixed order."""
    return ["CA_ROTOR_COUNT"] + [f"CA_ROTOR{i}_{f}" for i in range(ROTOR_COUNT) for f in _CA_FIELDS]


def ca_rotor_params(alpha_rad: float, vehicle: Vehicle) -> dict[str, float]:
    """PX4 control-allocator geometry of the vehicle at fold angle alpha (FC frame).

    The MorphoCopter's rotors are tilted inward by 25 deg, but PX4's multirotor
    effectiveness keeps the x/y thrust rows for tilted axes (only the tiltrotor types
    disable 3-D thrust: ActuatorEffectivenessRotors ``enableThreeDimensionalThrust``): its
    pseudo-inverse would then trade roll and pitch torque against a lateral force four
    rotors cannot null, and flag the torque as unallocated (which freezes the rate
    integrators on that side). So the geometry given to PX4 is the *equivalent vertical*
    one: each rotor gets the axis (0, 0, -1) and the position and KM that reproduce its true
    column of B(alpha) in the four rows PX4 controls (thrust z, roll, pitch, yaw):
    CT = T_max cos(delta) (the upward thrust at full output), PX = tau_y / up, PY = -tau_x / up,
    PZ = 0, KM = tau_z / up per rotor, in the FC frame. The tilt's inward forces cancel
    between opposite rotors and PX4 never sees them.

    Rotor n is the model's rotor n (PX4's quad-X order). KM comes out positive for a
    counter-clockwise rotor, PX4's sign.
    """
    B = effectiveness_matrix(alpha_rad, vehicle)             # [up, tau_x, tau_y, tau_z] per newton
    tau_fc = fc_from_body(alpha_rad) @ B[1:4]
    up = B[0]
    out: dict[str, float] = {"CA_ROTOR_COUNT": float(ROTOR_COUNT)}
    for i in range(ROTOR_COUNT):
        ct = float(vehicle.rotors.thrust_max_n) * float(up[i])
        vals = (tau_fc[1, i] / up[i], -tau_fc[0, i] / up[i], 0.0, 0.0, 0.0, -1.0, ct, tau_fc[2, i] / up[i])
        out.update({f"CA_ROTOR{i}_{f}": float(v) for f, v in zip(_CA_FIELDS, vals)})
    return out


def px4_mix(params: dict[str, float]) -> np.ndarray:
    """PX4's normalised allocation: motor outputs per [roll, pitch, yaw, thrust_z] command (n x 4).

    Effectiveness column of rotor i (ActuatorEffectivenessRotors): moment
    CT (p_i x a_i) - CT KM a_i, thrust CT a_i, all six rows (a plain multirotor keeps 3-D
    thrust). Then the pseudo-inverse, and PX4's scales
    (ControlAllocationPseudoInverse::updateControlAllocationMatrixScale): roll and pitch
    columns both divided by sqrt(max(|col_roll|^2, |col_pitch|^2) / (n/2)), yaw by the
    column's largest entry, thrust by the mean norm of each rotor's thrust-row entries;
    entries below 1e-3 set to 0. The x/y thrust columns are left out of the result.
    """
    n = int(round(params["CA_ROTOR_COUNT"]))
    B = np.zeros((6, n))
    for i in range(n):
        g = lambda f: float(params[f"CA_ROTOR{i}_{f}"])  # noqa: E731
        p = np.array([g("PX"), g("PY"), g("PZ")])
        a = np.array([g("AX"), g("AY"), g("AZ")])
        a = a / np.linalg.norm(a)
        ct, km = g("CT"), g("KM")
        B[:3, i] = ct * np.cross(p, a) - ct * km * a
        B[3:, i] = ct * a
    mix = np.linalg.pinv(B)
    scale_rp = math.sqrt(max(mix[:, 0] @ mix[:, 0], mix[:, 1] @ mix[:, 1]) / (n / 2.0))
    mix[:, 0:2] /= scale_rp
    mix[:, 2] /= mix[:, 2].max()
    norms = np.linalg.norm(mix[:, 3:6], axis=1)
    mix[:, 3:6] /= float(np.mean(norms[norms > np.finfo(np.float32).eps]))
    mix[np.abs(mix) < 1e-3] = 0.0
    return mix[:, [0, 1, 2, 5]]


def _authority(alpha_rad: float, vehicle: Vehicle, mix: np.ndarray) -> np.ndarray:
    """Torque about the FC's x, y axes per unit roll/pitch command of ``mix`` at the true alpha."""
    span = vehicle.rotors.thrust_max_n - vehicle.rotors.thrust_min_n
    B = effectiveness_matrix(alpha_rad, vehicle)              # [T, tau_body] per rotor thrust
    tau_fc = fc_from_body(alpha_rad) @ B[1:4]
    return np.array([tau_fc[0] @ mix[:, 0], tau_fc[1] @ mix[:, 1]]) * span


def _inertia_fc(alpha_rad: float, vehicle: Vehicle) -> np.ndarray:
    R = fc_from_body(alpha_rad)
    J = R @ inertia_tensor_frd(alpha_rad, vehicle) @ R.T
    return np.array([J[0, 0], J[1, 1]])


def _diag_factors(alpha_rad: float, vehicle: Vehicle, geometry_alpha_rad: float) -> np.ndarray:
    """Eq. (25)'s ratio per FC axis: [J(alpha) / J(0)] [a(0 | geometry 0) / a(alpha | geometry g)]."""
    a_now = _authority(alpha_rad, vehicle, px4_mix(ca_rotor_params(geometry_alpha_rad, vehicle)))
    a_ref = _authority(0.0, vehicle, px4_mix(ca_rotor_params(0.0, vehicle)))
    return (_inertia_fc(alpha_rad, vehicle) / _inertia_fc(0.0, vehicle)) * (a_ref / a_now)


def rate_gain_factors(alpha_rad: float, vehicle: Vehicle, geometry_alpha_rad: float = 0.0) -> tuple[float, float]:
    """(k_roll, k_pitch) for PX4's FC-frame rate axes: eq. (25) under PX4's allocation.

    Eq. (25)'s structure per axis, k = [J(alpha) / J(0)] [a(0) / a(alpha)] (J the FC-frame
    inertia's diagonal, a the torque one unit of command produces through the allocation
    PX4 holds, flown at the true alpha), taken relative to the same ratio for a PX4 whose
    geometry matches: k = f(alpha, g) / f(g, g), g = ``geometry_alpha_rad``. With the geometry
    at the fold (g = alpha) the factors are 1: PX4's normalised allocation of the true
    geometry already gives the alpha = 0 response (measured in the simulated PX4 v1.15: a
    10 deg roll step at alpha = pi/2 rises in 0.180 s and settles in 0.236 s, as at alpha = 0;
    ``morpho px4-step``). With the alpha = 0 geometry (stock PX4 v1.14/v1.15 in flight) they
    are eq. (25)'s ratio itself (k_roll 1.60 at alpha = 1 rad). The inertia's FC-frame product
    term and the cross-coupling of a mismatched allocation are not compensable by two
    diagonal gains.
    """
    k = _diag_factors(alpha_rad, vehicle, geometry_alpha_rad) / _diag_factors(geometry_alpha_rad, vehicle,
                                                                              geometry_alpha_rad)
    return float(k[0]), float(k[1])
