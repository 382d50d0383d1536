"""Width and length of the vehicle against alpha, and the smallest fold that fits a gap.

The footprint is four envelope discs (diameter ``geometry.footprint_diameter_m``) centred
on the rotor hubs. Width is the extent across body y, length along body x.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .geometry import arm_angle_A
from .vehicle import Vehicle


def width_m(alpha_rad, vehicle: Vehicle):
    """w(alpha) = 2 l sin A + D: 447 mm at alpha = 0, D = 138 mm at alpha = pi/2 (section II)."""
    g = vehicle.geometry
    return 2.0 * g.arm_length_m * np.sin(arm_angle_A(alpha_rad)) + g.footprint_diameter_m


def length_m(alpha_rad, vehicle: Vehicle):
    """Extent along body x: 2 l cos A + D. A folded vehicle is long (574 mm at pi/2)."""
    g = vehicle.geometry
    return 2.0 * g.arm_length_m * np.cos(arm_angle_A(alpha_rad)) + g.footprint_diameter_m


class NoFoldFits(ValueError):
    """No joint angle in the fold range makes the vehicle narrow enough for a gap."""

    def __init__(self, gap_m: float, margin_m: float, narrowest_m: float):
        self.gap_m, self.margin_m, self.narrowest_m = gap_m, margin_m, narrowest_m
        self.needed_gap_m = narrowest_m + 2.0 * margin_m
        super().__init__(
            f"gap of {gap_m * 1000:.1f} mm is too narrow: even fully folded the vehicle is "
            f"{narrowest_m * 1000:.1f} mm wide and needs {self.needed_gap_m * 1000:.1f} mm "
            f"with a {margin_m * 1000:.1f} mm margin on each side")


def alpha_for_width(gap_m: float, vehicle: Vehicle, margin_m: float = 0.0) -> float:
    """Smallest alpha with w(alpha) + 2 margin <= gap (the least fold that fits).

    Returns alpha_min when the unfolded vehicle already fits; raises NoFoldFits when even
    alpha_max does not.
    """
    if not np.isfinite(gap_m) or gap_m <= 0 or not np.isfinite(margin_m) or margin_m < 0:
        raise ValueError(f"gap must be > 0 and margin >= 0 (finite), got gap={gap_m}, margin={margin_m}")
    lo, hi = vehicle.fold.alpha_min_rad, vehicle.fold.alpha_max_rad
    need = gap_m - 2.0 * margin_m
    if width_m(lo, vehicle) <= need:
        return lo
    if width_m(hi, vehicle) > need:
        raise NoFoldFits(gap_m, margin_m, float(width_m(hi, vehicle)))
    return float(brentq(lambda a: width_m(a, vehicle) - need, lo, hi, xtol=1e-12))


@dataclass(frozen=True)
class WidthSummary:
    alpha0_mm: float
    folded_mm: float
    reduction_pct: float
    folded_length_mm: float


def width_summary(vehicle: Vehicle) -> WidthSummary:
    w0 = float(width_m(vehicle.fold.alpha_min_rad, vehicle))
    w1 = float(width_m(vehicle.fold.alpha_max_rad, vehicle))
    return WidthSummary(w0 * 1e3, w1 * 1e3, 100.0 * (w0 - w1) / w0,
                        float(length_m(vehicle.fold.alpha_max_rad, vehicle)) * 1e3)
