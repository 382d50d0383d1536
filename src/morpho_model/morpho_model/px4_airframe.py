"""The MorphoCopter as PX4's control allocator and rate controller see it, at a fold angle.

Pure numpy, no PX4 code: what the bridge needs to schedule PX4's own parameters to the fold
(``rates_scheduled`` mode, docs/px4_bridge.md "Gain and geometry scheduling").

* :func:`ca_rotor_params` -- the ``CA_ROTORn_*`` geometry of the true vehicle at alpha, in
  the flight controller's frame (PX4's body frame is the FC's: it sits on the lower arm,
  yawed by +alpha/2 from the body midline).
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

from .geometry import effectiveness_matrix, inertia_tensor_frd, rotor_positions_frd, rotor_thrust_axes_frd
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

    CA_ROTORn_PX/PY/PZ: rotor hub relative to the centre of mass [m]; AX/AY/AZ: unit thrust
    axis (up and tilted inward by the motor tilt); CT: thrust at full output [N] (PX4's
    linear model with THR_MDL_FAC = 0); KM: reaction moment per newton, positive for a
    counter-clockwise rotor (PX4's sign, the model's ``spin``). Rotor n is the model's
    rotor n (PX4's quad-X order).
    """
    R = fc_from_body(alpha_rad)
    pos = rotor_positions_frd(alpha_rad, vehicle) @ R.T
    axes = rotor_thrust_axes_frd(alpha_rad, vehicle) @ R.T
    ct = float(vehicle.rotors.thrust_max_n)
    km = float(vehicle.rotors.moment_coefficient_m)
    out: dict[str, float] = {"CA_ROTOR_COUNT": float(ROTOR_COUNT)}
    for i in range(ROTOR_COUNT):
        vals = (*pos[i], *axes[i], ct, float(vehicle.rotors.spin[i]) * km)
        out.update({f"CA_ROTOR{i}_{f}": float(v) for f, v in zip(_CA_FIELDS, vals)})
    return out


def px4_mix(params: dict[str, float]) -> np.ndarray:
    """PX4's normalised allocation (4 x 4: motor outputs per [roll, pitch, yaw, thrust_z] command).

    Effectiveness column of rotor i (ActuatorEffectivenessRotors): moment
    CT (p_i x a_i) - CT KM a_i, thrust CT a_i, with the x/y thrust rows dropped (a
    multicopter's 3-D thrust is disabled). Then the pseudo-inverse, and PX4's scales
    (ControlAllocationPseudoInverse::updateControlAllocationMatrixScale): roll and pitch
    columns both divided by sqrt(max(|col_roll|^2, |col_pitch|^2) / (n/2)), yaw by the
    column's largest entry, thrust by the mean norm of the rotors' thrust coefficients.
    """
    n = int(round(params["CA_ROTOR_COUNT"]))
    B = np.zeros((4, n))
    for i in range(n):
        g = lambda f: float(params[f"CA_ROTOR{i}_{f}"])  # noqa: E731
        p = np.array([g("PX"), g("PY"), g("PZ")])
        a = np.array([g("AX"), g("AY"), g("AZ")])
        a = a / np.linalg.norm(a)
        ct, km = g("CT"), g("KM")
        B[:3, i] = ct * np.cross(p, a) - ct * km * a
        B[3, i] = ct * a[2]
    mix = np.linalg.pinv(B)
    scale_rp = math.sqrt(max(mix[:, 0] @ mix[:, 0], mix[:, 1] @ mix[:, 1]) / (n / 2.0))
    mix[:, 0] /= scale_rp
    mix[:, 1] /= scale_rp
    mix[:, 2] /= mix[:, 2].max()
    mix[:, 3] /= np.mean(np.abs(mix[:, 3]))
    mix[np.abs(mix) < 1e-3] = 0.0
    return mix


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


def rate_gain_factors(alpha_rad: float, vehicle: Vehicle, geometry_alpha_rad: float = 0.0) -> tuple[float, float]:
    """(k_roll, k_pitch) for PX4's FC-frame rate axes: eq. (25) under PX4's allocation.

    k = [J(alpha) / J(0)] * [a(0) / a(alpha)] per axis, J the FC-frame inertia's diagonal and
    a the torque one unit of command produces through the allocation PX4 holds: the
    geometry it was given at ``geometry_alpha_rad`` (stock PX4 v1.14-1.16 only applies
    CA_ROTOR* while disarmed, so in flight this stays where the vehicle armed), flown at the
    true alpha. The reference is the alpha = 0 tune with the alpha = 0 geometry. The
    inertia's FC-frame product term (non-zero once the frames turn) is not compensable by
    two diagonal gains and is left to the integrators.
    """
    mix_now = px4_mix(ca_rotor_params(geometry_alpha_rad, vehicle))
    mix_ref = px4_mix(ca_rotor_params(0.0, vehicle))
    a_now = _authority(alpha_rad, vehicle, mix_now)
    a_ref = _authority(0.0, vehicle, mix_ref)
    J_now, J_ref = _inertia_fc(alpha_rad, vehicle), _inertia_fc(0.0, vehicle)
    k = (J_now / J_ref) * (a_ref / a_now)
    return float(k[0]), float(k[1])
