"""A mission turned into a flyable trajectory: polynomials for x, y, z, yaw plus the fold schedule.

``solve_mission(mission, vehicle)``:

1. resolves per-waypoint yaw and alpha (hold rules of :mod:`morpho_trajectory.mission`) and
   checks alpha against the vehicle's fold range;
2. allocates the times of waypoints that have none (:func:`allocate_times`);
3. solves x, y, z and yaw as minimum-snap (7th order, default) or minimum-jerk (5th order)
   piecewise polynomials in one sparse system (:mod:`morpho_trajectory.polynomial`). The
   paper's "minimum-snap trajectory of the 5th-order polynomial" is self-contradictory: a
   5th-order polynomial is the minimum-*jerk* solution. Both are offered; 'snap' is 7th order;
4. builds the fold schedule alpha(t) (:mod:`morpho_trajectory.fold`);
5. where times were allocated, stretches the segments that break a vehicle limit (or the
   mission's ``speed``) and solves again, so an allocated trajectory is feasible.

Sampling (:meth:`Trajectory.sample`, :meth:`Trajectory.sample_many`) gives position,
velocity, acceleration, jerk, snap (NED), yaw and yaw rate, alpha and alpha rate, and the
feed-forward body rates from differential flatness (body FRD, thrust along -z_body). Time is
clamped to [0, duration]: before 0 and after the end the vehicle holds the end point at rest.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from morpho_model.config import ConfigError
from morpho_model.vehicle import Vehicle

from .feasibility import rotor_share_table, segment_limit_ratios
from .flatness import body_rates_from_flatness
from .fold import (DEFAULT_RAMP_S, DEFAULT_RATE_FRACTION, FoldSchedule, plan_fold_schedule,
                   transition_duration)
from .mission import ALPHA_TOLERANCE_RAD, Mission, resolved_yaw_alpha
from .polynomial import DERIVATIVE_OF_ORDER, PiecewisePolynomial, solve_min_derivative

#: Shortest segment the allocator makes [s].
MIN_SEGMENT_S = 0.5
#: Default allocation speed limit as a fraction of the vehicle's max speed.
DEFAULT_SPEED_FRACTION = 0.5
#: Nominal acceleration for the allocator's first guess [m/s^2].
NOMINAL_ACCEL_MPS2 = 1.0
#: Nominal yaw rate for the allocator's first guess [rad/s].
NOMINAL_YAW_RATE_RAD_S = 1.0
#: The allocator's first guess uses this fraction of the speed limit (the polynomial's
#: velocity peaks above the trapezoid's cruise speed).
FIRST_GUESS_SPEED_FRACTION = 0.6
MAX_STRETCH_ITERATIONS = 25


@dataclass(frozen=True)
class TrajectorySample:
    """The trajectory at one time (NED world, FRD body, SI units)."""

    t_s: float
    pos_ned: np.ndarray
    vel_ned: np.ndarray
    acc_ned: np.ndarray
    jerk_ned: np.ndarray
    snap_ned: np.ndarray
    yaw_rad: float
    yaw_rate_rad_s: float
    alpha_rad: float
    alpha_rate_rad_s: float
    omega_ff_frd: np.ndarray
    segment_index: int


class Trajectory:
    """Piecewise-polynomial x, y, z, yaw (axes 0..3 of ``poly``) and a fold schedule."""

    def __init__(self, poly: PiecewisePolynomial, fold: FoldSchedule, order: str,
                 yaw_rad, alpha_rad, time_allocated, vehicle: Vehicle, source: str = "<memory>",
                 mission: Mission | None = None):
        self.poly = poly
        self.fold = fold
        self.order = order
        self.waypoint_yaw_rad = np.asarray(yaw_rad, dtype=float)
        self.waypoint_alpha_rad = np.asarray(alpha_rad, dtype=float)
        self.time_allocated = np.asarray(time_allocated, dtype=bool)
        self.vehicle = vehicle
        self.source = source
        self.mission = mission

    @property
    def times_s(self) -> np.ndarray:
        """Knot (waypoint) times, given or allocated [s]."""
        return self.poly.times

    @property
    def duration_s(self) -> float:
        return float(self.poly.times[-1])

    @property
    def waypoint_pos_ned(self) -> np.ndarray:
        return self.poly.knot_derivs[:, 0, :3]

    @property
    def fold_events(self) -> tuple:
        return self.fold.transitions

    def segment_index(self, t) -> np.ndarray:
        return self.poly.segment_index(t)

    def cost(self) -> np.ndarray:
        """Integral of the squared r-th derivative per axis (x, y, z, yaw)."""
        return self.poly.cost()

    def sample_many(self, ts) -> dict:
        """Vectorised sampling: dict of arrays (N,) or (N, 3); see :class:`TrajectorySample`."""
        ts = np.atleast_1d(np.asarray(ts, dtype=float))
        tc = np.clip(ts, 0.0, self.duration_s)
        moving = (ts >= 0.0) & (ts <= self.duration_s)
        derivs = []
        for k in range(5):
            d = self.poly.evaluate(tc, k)
            if k > 0:
                d = d * moving[:, None]
            derivs.append(d)
        alpha, alpha_rate, _ = self.fold.evaluate(tc)
        alpha_rate = alpha_rate * moving
        g = self.vehicle.gravity_mps2
        omega = body_rates_from_flatness(derivs[2][:, :3], derivs[3][:, :3], derivs[0][:, 3],
                                         derivs[1][:, 3], g)
        return {
            "t_s": ts,
            "pos_ned": derivs[0][:, :3], "vel_ned": derivs[1][:, :3], "acc_ned": derivs[2][:, :3],
            "jerk_ned": derivs[3][:, :3], "snap_ned": derivs[4][:, :3],
            "yaw_rad": derivs[0][:, 3], "yaw_rate_rad_s": derivs[1][:, 3],
            "alpha_rad": alpha, "alpha_rate_rad_s": alpha_rate,
            "omega_ff_frd": omega, "segment": self.poly.segment_index(tc),
        }

    def sample(self, t: float) -> TrajectorySample:
        s = self.sample_many([float(t)])
        return TrajectorySample(
            t_s=float(t), pos_ned=s["pos_ned"][0], vel_ned=s["vel_ned"][0], acc_ned=s["acc_ned"][0],
            jerk_ned=s["jerk_ned"][0], snap_ned=s["snap_ned"][0], yaw_rad=float(s["yaw_rad"][0]),
            yaw_rate_rad_s=float(s["yaw_rate_rad_s"][0]), alpha_rad=float(s["alpha_rad"][0]),
            alpha_rate_rad_s=float(s["alpha_rate_rad_s"][0]), omega_ff_frd=s["omega_ff_frd"][0],
            segment_index=int(s["segment"][0]))


def _trapezoid_time(distance: float, speed: float, accel: float) -> float:
    """Time to cover ``distance`` from rest to rest with a speed and acceleration limit."""
    if distance <= 0.0:
        return 0.0
    if distance >= speed * speed / accel:
        return distance / speed + speed / accel
    return 2.0 * math.sqrt(distance / accel)


def nominal_segment_durations(pos, yaw, alpha, vehicle: Vehicle, speed_mps: float, *,
                              rate_fraction: float = DEFAULT_RATE_FRACTION,
                              ramp_s: float = DEFAULT_RAMP_S) -> np.ndarray:
    """First-guess duration per segment: travel (trapezoid), yaw change and fold all fit."""
    pos = np.asarray(pos, dtype=float)
    dist = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    accel = min(NOMINAL_ACCEL_MPS2, 0.5 * vehicle.gravity_mps2 * math.tan(vehicle.limits.max_tilt_rad))
    v = FIRST_GUESS_SPEED_FRACTION * speed_mps
    peak = rate_fraction * vehicle.fold.max_rate_rad_s
    out = np.empty(len(dist))
    for i, d in enumerate(dist):
        travel = _trapezoid_time(d, v, accel)
        turn = abs(yaw[i + 1] - yaw[i]) / NOMINAL_YAW_RATE_RAD_S
        fold = transition_duration(alpha[i + 1] - alpha[i], peak, ramp_s)
        out[i] = max(travel, turn, fold, MIN_SEGMENT_S)
    return out


def allocate_times(mission: Mission, yaw, alpha, vehicle: Vehicle, speed_mps: float, *,
                   rate_fraction: float = DEFAULT_RATE_FRACTION,
                   ramp_s: float = DEFAULT_RAMP_S) -> tuple[np.ndarray, np.ndarray]:
    """Waypoint times (given ones kept) and a mask of which were allocated.

    Between two waypoints with given times, the span is shared in proportion to the nominal
    durations (:func:`nominal_segment_durations`); after the last given time the nominal
    durations are used as they are.
    """
    wps = mission.waypoints
    pos = np.array([w.pos_ned for w in wps], dtype=float)
    nominal = nominal_segment_durations(pos, yaw, alpha, vehicle, speed_mps,
                                        rate_fraction=rate_fraction, ramp_s=ramp_s)
    n = len(wps)
    given = [w.t for w in wps]
    given[0] = 0.0 if given[0] is None else given[0]
    times = np.full(n, np.nan)
    allocated = np.array([g is None for g in given])
    anchors = [i for i, g in enumerate(given) if g is not None]
    for i in anchors:
        times[i] = given[i]
    for a, b in zip(anchors[:-1], anchors[1:]):
        if b - a > 1:
            share = np.cumsum(nominal[a:b]) / nominal[a:b].sum()
            times[a + 1:b] = times[a] + share[:-1] * (times[b] - times[a])
    last = anchors[-1]
    times[last + 1:] = times[last] + np.cumsum(nominal[last:])
    return times, allocated


def _stop_mask(pos: np.ndarray, mission: Mission) -> np.ndarray:
    stop = np.array([w.stop for w in mission.waypoints], dtype=bool)
    same = np.all(np.abs(np.diff(pos, axis=0)) < 1e-9, axis=1)
    stop[:-1] |= same
    stop[1:] |= same
    return stop


def solve_mission(mission: Mission, vehicle: Vehicle, *, rate_fraction: float = DEFAULT_RATE_FRACTION,
                  ramp_s: float = DEFAULT_RAMP_S) -> Trajectory:
    """Allocate missing times, solve the polynomials, build the fold schedule (module docstring).

    Raises ConfigError (alpha out of the vehicle's range, speed above its limit) and
    :class:`morpho_trajectory.fold.FoldError` (a fold that does not fit its segment).
    """
    src = mission.source
    fold = vehicle.fold
    tol = ALPHA_TOLERANCE_RAD
    for i, w in enumerate(mission.waypoints):
        if w.alpha_rad is not None and not (fold.alpha_min_rad - tol <= w.alpha_rad <= fold.alpha_max_rad + tol):
            raise ConfigError(src, f"waypoints[{i}].alpha", w.alpha_rad,
                              f"outside the vehicle's fold range [{fold.alpha_min_rad:.4f}, "
                              f"{fold.alpha_max_rad:.4f}] rad ({vehicle.source})")
    if mission.alpha_rad is not None and not (fold.alpha_min_rad - tol <= mission.alpha_rad <= fold.alpha_max_rad + tol):
        raise ConfigError(src, "alpha", mission.alpha_rad,
                          f"outside the vehicle's fold range [{fold.alpha_min_rad:.4f}, {fold.alpha_max_rad:.4f}] rad")
    if mission.speed_mps is not None and mission.speed_mps > vehicle.limits.max_speed_mps:
        raise ConfigError(src, "speed", mission.speed_mps,
                          f"above the vehicle's max_speed_mps {vehicle.limits.max_speed_mps}")
    speed = mission.speed_mps or DEFAULT_SPEED_FRACTION * vehicle.limits.max_speed_mps
    yaw, alpha = resolved_yaw_alpha(mission, fold.alpha_min_rad)
    alpha = list(np.clip(alpha, fold.alpha_min_rad, fold.alpha_max_rad))
    pos = np.array([w.pos_ned for w in mission.waypoints], dtype=float)
    values = np.column_stack([pos, yaw])
    r = DERIVATIVE_OF_ORDER[mission.order]
    start = np.zeros((r - 1, 4))
    end = np.zeros((r - 1, 4))
    if mission.start_vel_ned is not None:
        start[0, :3] = mission.start_vel_ned
    if mission.end_vel_ned is not None:
        end[0, :3] = mission.end_vel_ned
    stop = _stop_mask(pos, mission)
    times, allocated = allocate_times(mission, yaw, alpha, vehicle, speed,
                                      rate_fraction=rate_fraction, ramp_s=ramp_s)

    def build(ts):
        poly = solve_min_derivative(ts, values, r, start_derivs=start, end_derivs=end, stop=stop)
        sched = plan_fold_schedule(ts, alpha, fold.max_rate_rad_s, rate_fraction=rate_fraction,
                                   ramp_s=ramp_s, source=src)
        return Trajectory(poly, sched, mission.order, yaw, alpha, allocated, vehicle, src, mission)

    traj = build(times)
    # Stretch the allocated tail (segments after the last given time) uniformly until every
    # limit holds. Uniform scaling by k is exact for a fully allocated mission (speed / k,
    # acceleration / k^2, same path); stretching single segments is not monotone for
    # minimum-snap polynomials (a longer segment bulges further and can get faster).
    given_idx = [i for i, w in enumerate(mission.waypoints) if w.t is not None] or [0]
    free_from = max(given_idx)              # segments >= free_from end at an allocated time
    if free_from < len(times) - 1:
        table = rotor_share_table(vehicle)
        for _ in range(MAX_STRETCH_ITERATIONS):
            ratios = segment_limit_ratios(traj, vehicle, speed, table=table)[free_from:]
            worst = float(np.max(ratios))
            if worst <= 1.0:
                break
            k = min(max(worst, 1.0 + 1e-3) * 1.01, 10.0)
            durations = np.diff(times)
            durations[free_from:] *= k
            times = np.concatenate([[times[0]], times[0] + np.cumsum(durations)])
            traj = build(times)
    return traj


__all__ = ["Trajectory", "TrajectorySample", "solve_mission", "allocate_times",
           "nominal_segment_durations"]
