"""The take-off segment the trajectory node puts in front of a mission (pure)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from .mission import Mission, Waypoint, resolved_yaw_alpha


def with_takeoff(mission: Mission, pos_ned, takeoff_speed_mps: float, min_time_s: float,
                 alpha_default_rad: float = 0.0) -> Mission:
    """The mission with a first segment from ``pos_ned`` to its first waypoint.

    Given waypoint times are shifted by the take-off duration, max(min_time_s, 1.5 d / v).
    The take-off waypoint keeps the first waypoint's yaw and fold angle (for a mission
    that sets no alpha at all: ``alpha_default_rad``, the vehicle's ``alpha_min``, as
    :func:`morpho_trajectory.trajectory.solve_mission` uses).
    """
    first = mission.waypoints[0]
    d = float(np.linalg.norm(np.asarray(first.pos_ned) - np.asarray(pos_ned)))
    t_to = max(min_time_s, 1.5 * d / takeoff_speed_mps)
    yaw, alpha = resolved_yaw_alpha(mission, alpha_default_rad)
    shifted = [replace(w, t=None if w.t is None else w.t + t_to) for w in mission.waypoints]
    if shifted[0].t is None:
        shifted[0] = replace(shifted[0], t=t_to)
    takeoff = Waypoint(tuple(float(x) for x in pos_ned), t=0.0, yaw_rad=float(yaw[0]), alpha_rad=float(alpha[0]))
    return replace(mission, waypoints=[takeoff] + shifted, start_vel_ned=None)
