"""Properties of the control-effectiveness matrix B(alpha) across the fold range."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

from .geometry import effectiveness_matrix
from .vehicle import Vehicle

AXES = ("roll", "pitch", "yaw")


def attainable_torque_nm(alpha_rad: float, vehicle: Vehicle, axis: int,
                         thrust_n: float | None = None) -> float:
    """Largest torque about body ``axis`` (0 roll, 1 pitch, 2 yaw) at collective ``thrust_n``.

    A linear programme over the four rotor thrusts within [thrust_min, thrust_max] with the
    collective thrust held (default: hover, m g) and the other two torques zero. Returns
    0.0 when the thrust cannot be held at all (infeasible programme).
    """
    if axis not in (0, 1, 2):
        raise ValueError(f"axis must be 0, 1 or 2, got {axis}")
    B = effectiveness_matrix(alpha_rad, vehicle)
    thrust = vehicle.weight_n if thrust_n is None else float(thrust_n)
    others = [k for k in (0, 1, 2) if k != axis]
    a_eq = np.vstack([B[0], B[1 + others[0]], B[1 + others[1]]])
    b_eq = np.array([thrust, 0.0, 0.0])
    bounds = [(vehicle.rotors.thrust_min_n, vehicle.rotors.thrust_max_n)] * 4
    res = linprog(-B[1 + axis], A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs")
    if res.status != 0:
        return 0.0
    return float(-res.fun)


@dataclass(frozen=True)
class EffectivenessReport:
    alpha_rad: float
    rank: int
    condition_number: float
    attainable_torque_nm: tuple[float, float, float]   # roll, pitch, yaw at hover thrust
    roll_without_tilt_nm_per_n: float                   # roll moment per newton, untilted copy


def effectiveness_report(alpha_rad: float, vehicle: Vehicle) -> EffectivenessReport:
    """Rank, condition number and attainable torque per axis of B(alpha) at hover thrust.

    ``roll_without_tilt_nm_per_n`` is the largest roll moment per newton of rotor thrust
    of an otherwise identical vehicle with untilted motors (and no arm offset): it is 0 at
    alpha = pi/2, so the roll authority left there comes only from the tilt.
    """
    from dataclasses import replace

    B = effectiveness_matrix(alpha_rad, vehicle)
    torques = tuple(attainable_torque_nm(alpha_rad, vehicle, k) for k in (0, 1, 2))
    untilted = replace(vehicle, geometry=replace(vehicle.geometry, motor_tilt_rad=0.0,
                                                  rotor_z_upper_m=0.0, rotor_z_lower_m=0.0))
    no_tilt_roll = float(np.max(np.abs(effectiveness_matrix(alpha_rad, untilted)[1])))
    return EffectivenessReport(float(alpha_rad), int(np.linalg.matrix_rank(B)),
                               float(np.linalg.cond(B)), torques, no_tilt_roll)
