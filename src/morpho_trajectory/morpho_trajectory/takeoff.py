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


class MissionClock:
    """Trajectory time for a node that samples the trajectory on a timer.

    ``start(now)`` then ``update(now)`` at every tick gives the time into the trajectory.
    A node's clock can jump: a process starved of CPU, or catching up on a backlog of
    /clock messages, sees tens of periods pass between two ticks (seen: 1.5 s right after
    the start, so the first setpoint was already 0.7 m up the take-off). Following such a
    jump would skip part of the trajectory and step the setpoint; near walls that is a
    collision. So an advance beyond ``max_step_s`` counts as one nominal period
    (``period_s``): the trajectory is flown late, never skipped. :attr:`paused_s` totals
    the time given up; :attr:`last_jump_s` is the latest jump (None if the last tick was
    regular). A clock going backwards does not move the trajectory back.
    """

    def __init__(self, period_s: float, max_step_s: float):
        if not (period_s > 0.0 and max_step_s >= period_s):
            raise ValueError(f"need 0 < period_s <= max_step_s (got {period_s}, {max_step_s})")
        self.period_s, self.max_step_s = float(period_s), float(max_step_s)
        self.t = 0.0
        self._last: float | None = None
        self.paused_s = 0.0
        self.last_jump_s: float | None = None

    def start(self, now: float) -> None:
        self.t, self._last, self.paused_s, self.last_jump_s = 0.0, float(now), 0.0, None

    def update(self, now: float) -> float:
        if self._last is None:
            raise RuntimeError("MissionClock.update before start")
        step = float(now) - self._last
        self._last = max(self._last, float(now))
        self.last_jump_s = None
        if step > self.max_step_s:
            self.last_jump_s = step
            self.paused_s += step - self.period_s
            step = self.period_s
        self.t += max(step, 0.0)
        return self.t
