"""Dense clearance check of a solved trajectory against a world (pure).

The trajectory node runs it before flying a mission through a known world: a fold schedule
that leaves the vehicle wider than a passage (or any path that touches a wall) is refused
before anything moves, with the time, the clearance and the wall named.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .clearance import clearance_many, obstacle_name

#: The one range of a planner / clearance margin [m], for `morpho plan`, `morpho run` and the
#: trajectory_generator's ``margin_m``: 0.5 m on each side already closes every gap a fold
#: is for (the vehicle is 0.447 m wide unfolded); beyond it no plan exists.
MARGIN_RANGE_M = (0.0, 0.5)


def check_margin(margin_m, source="<command line>", field: str = "--margin") -> float:
    """``margin_m`` as a float within :data:`MARGIN_RANGE_M`, or ConfigError naming ``field``."""
    from morpho_model.config import ConfigError, check_number

    lo, hi = MARGIN_RANGE_M
    value = check_number(margin_m, source, field)
    if not lo <= value <= hi:
        raise ConfigError(source, field, value, f"must be in [{lo:g}, {hi:g}] m")
    return value


@dataclass(frozen=True)
class ClearanceCheck:
    ok: bool
    min_clearance_m: float
    t_s: float
    obstacle: str
    alpha_rad: float

    def describe(self, margin_m: float) -> str:
        return (f"clearance {1000 * self.min_clearance_m:.1f} mm to {self.obstacle} at t = {self.t_s:.2f} s "
                f"(alpha {self.alpha_rad:.3f} rad); need >= {1000 * margin_m:.1f} mm")


def check_clearance(traj, world, vehicle, margin_m: float = 0.0, dt_s: float = 0.01) -> ClearanceCheck:
    """Sample ``traj`` every ``dt_s`` and compare the real footprint's clearance with the margin."""
    ts = np.arange(0.0, traj.duration_s + dt_s, dt_s)
    s = traj.sample_many(ts)
    c, obs = clearance_many(world, s["pos_ned"], s["yaw_rad"], s["alpha_rad"], vehicle, return_obstacle=True)
    k = int(np.argmin(c))
    return ClearanceCheck(bool(c[k] >= margin_m), float(c[k]), float(ts[k]), obstacle_name(world, int(obs[k])),
                          float(s["alpha_rad"][k]))
