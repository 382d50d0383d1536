"""Motor tilt design: the inward tilt delta that keeps a fraction of the roll agility
when fully folded (paper section II-D, eq. 8-10)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .geometry import inertia_x, tau_x_paper
from .vehicle import Vehicle


def roll_agility(A_rad, delta_rad: float, vehicle: Vehicle):
    """tau_x(A) / I_x(A) per unit thrust for a given tilt: the roll acceleration of eq. (8)."""
    from dataclasses import replace

    v = replace(vehicle, geometry=replace(vehicle.geometry, motor_tilt_rad=float(delta_rad)))
    return tau_x_paper(A_rad, 1.0, v) / inertia_x(A_rad, v)


def tilt_for_roll_fraction(fraction: float, vehicle: Vehicle) -> float:
    """delta solving tau_x(0)/I_x(0) = fraction * tau_x(pi/4)/I_x(pi/4) (eq. 8-10).

    fraction = 1 is eq. (8)-(9) (44.30 deg in the paper); fraction = 0.5 is eq. (10)
    (23.49 deg). Raises ValueError when no tilt in (0, 90 deg) achieves the fraction.
    """
    if not np.isfinite(fraction) or fraction <= 0:
        raise ValueError(f"roll fraction must be a positive number, got {fraction}")

    def residual(delta):
        return roll_agility(0.0, delta, vehicle) - fraction * roll_agility(np.pi / 4, delta, vehicle)

    lo, hi = 1e-9, np.pi / 2 - 1e-9
    if residual(lo) * residual(hi) > 0:
        raise ValueError(f"no motor tilt in (0, 90) deg gives roll fraction {fraction}")
    return float(brentq(residual, lo, hi, xtol=1e-14))


@dataclass(frozen=True)
class TiltDesign:
    roll_fraction: float
    delta_deg: float
    upward_thrust_fraction: float


def tilt_design(fraction: float, vehicle: Vehicle) -> TiltDesign:
    """The tilt for a roll fraction and the upward thrust fraction cos(delta) it leaves."""
    delta = tilt_for_roll_fraction(fraction, vehicle)
    return TiltDesign(fraction, float(np.degrees(delta)), float(np.cos(delta)))
