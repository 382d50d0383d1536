"""A trajectory sampled once, read back cheaply: the trajectory generator's per-tick lookup.

Sampling a :class:`morpho_trajectory.trajectory.Trajectory` point by point costs a full
vectorised evaluation (polynomials, fold schedule, flatness) per call. The node instead
samples the whole trajectory once on a regular grid with
:meth:`~morpho_trajectory.trajectory.Trajectory.sample_many` and interpolates linearly
between grid points: one small array operation per tick. With a grid step h the position
error is at most |a| h^2 / 8 (0.05 mm at 1 m/s^2 and h = 20 ms); velocity and acceleration
likewise at second order. Time is clamped to [0, duration] as in ``Trajectory.sample``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: columns of the table
_COLUMNS = (("pos_ned", 3), ("vel_ned", 3), ("acc_ned", 3), ("yaw_rad", 1), ("yaw_rate_rad_s", 1),
            ("alpha_rad", 1), ("alpha_rate_rad_s", 1))


@dataclass(frozen=True)
class Setpoint:
    """What the node publishes at one time (NED, SI)."""

    pos_ned: np.ndarray
    vel_ned: np.ndarray
    acc_ned: np.ndarray
    yaw_rad: float
    yaw_rate_rad_s: float
    alpha_rad: float
    alpha_rate_rad_s: float


class SetpointTable:
    """``trajectory`` sampled every ``step_s`` (at most ``max_points`` points: longer
    trajectories get a proportionally coarser grid)."""

    def __init__(self, trajectory, step_s: float, max_points: int = 200_000):
        if not (math.isfinite(step_s) and step_s > 0.0):
            raise ValueError(f"step_s must be a positive number of seconds, got {step_s!r}")
        self.duration_s = float(trajectory.duration_s)
        n = max(2, min(int(max_points), int(math.ceil(self.duration_s / step_s)) + 1))
        self.ts = np.linspace(0.0, self.duration_s, n)
        self.step_s = self.ts[1] - self.ts[0] if self.duration_s > 0.0 else step_s
        s = trajectory.sample_many(self.ts)
        cols = [np.asarray(s[name], float).reshape(n, width) for name, width in _COLUMNS]
        self._rows = np.hstack(cols)

    def at(self, t: float) -> Setpoint:
        """The setpoint at trajectory time ``t`` (clamped to [0, duration])."""
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t!r}")
        if self.duration_s <= 0.0 or t <= 0.0:
            row = self._rows[0]
        elif t >= self.duration_s:
            row = self._rows[-1]
        else:
            x = t / self.step_s
            i = min(int(x), len(self._rows) - 2)
            f = x - i
            row = self._rows[i] + f * (self._rows[i + 1] - self._rows[i])
        return Setpoint(row[0:3], row[3:6], row[6:9], float(row[9]), float(row[10]), float(row[11]),
                        float(row[12]))
