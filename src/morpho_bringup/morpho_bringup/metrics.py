"""Flight metrics from recorded topics (pure numpy): the same figures for a simulated run,
a replayed bag or a bench flight.

* tracking: odometry against the trajectory setpoint interpolated at the odometry times,
  over the span where setpoints were streamed: RMSE in x-y and z, max error, and the
  fraction of samples within 0.1 m in x-y (the paper's cumulative-probability figure);
* clearance: the real footprint (four rotor discs at the fold and yaw) against the world's
  boxes, smallest over the flight;
* fold events: commanded fold transitions (start, end, from, to);
* loop rates: per topic mean rate, median and p99 period, and missed periods (gaps longer
  than 1.5 median periods, counted in periods);
* dropouts: mocap gaps longer than 3 median periods.
"""
from __future__ import annotations


import numpy as np

from morpho_msgs_py.diagnostics import DIAGNOSTICS_TOPIC, mission_epoch

from .flight_data import FlightData

RATE_TOPICS = ("/mocap/pose", "/morpho/odometry", "/morpho/imu", "/morpho/fold/state",
               "/morpho/trajectory/setpoint", "/morpho/attitude/setpoint", "/morpho/wrench/setpoint")


def loop_rate(times: np.ndarray) -> dict:
    """Mean rate, median/p99 period and missed periods of a message time series."""
    t = np.sort(np.asarray(times, dtype=float))
    if len(t) < 3:
        return {"count": int(len(t)), "rate_hz": 0.0, "period_p50_ms": None, "period_p99_ms": None,
                "missed_periods": 0}
    dt = np.diff(t)
    med = float(np.median(dt))
    long = dt[dt > 1.5 * med] if med > 0 else np.zeros(0)
    missed = int(np.sum(np.round(long / med) - 1)) if med > 0 else 0
    return {"count": int(len(t)), "rate_hz": float((len(t) - 1) / (t[-1] - t[0])) if t[-1] > t[0] else 0.0,
            "period_p50_ms": 1e3 * med, "period_p99_ms": 1e3 * float(np.percentile(dt, 99)),
            "max_gap_ms": 1e3 * float(dt.max()), "missed_periods": missed}


def dropouts(times: np.ndarray, factor: float = 3.0) -> list[dict]:
    t = np.sort(np.asarray(times, dtype=float))
    if len(t) < 3:
        return []
    dt = np.diff(t)
    med = float(np.median(dt))
    idx = np.nonzero(dt > factor * med)[0]
    return [{"t_start": float(t[i]), "duration_s": float(dt[i])} for i in idx]


def fold_events(t: np.ndarray, alpha: np.ndarray, min_rate_rad_s: float = 0.02) -> list[dict]:
    """Intervals where the fold angle moves faster than ``min_rate_rad_s``, with end values."""
    t, alpha = np.asarray(t, float), np.asarray(alpha, float)
    if len(t) < 2:
        return []
    moving = np.abs(np.diff(alpha)) / np.maximum(np.diff(t), 1e-9) > min_rate_rad_s
    events, start = [], None
    for i, m in enumerate(moving):
        if m and start is None:
            start = i
        if (not m or i == len(moving) - 1) and start is not None:
            end = i + 1 if m else i
            if abs(alpha[end] - alpha[start]) > 0.01:
                events.append({"t_start": float(t[start]), "t_end": float(t[end]),
                               "alpha_from": float(alpha[start]), "alpha_to": float(alpha[end])})
            start = None
    return events


_NO_TRACKING = {"samples": 0, "rmse_xy_m": None, "rmse_z_m": None, "max_err_m": None, "frac_within_0_1m": None}


def _position_errors(t, pos_ned, setpoints, t_start: float | None, t_end: float | None) -> dict:
    """Positions (``t``, ``pos_ned``) against the trajectory setpoint interpolated at their
    times, over the setpoint span narrowed to [t_start, t_end]."""
    s = setpoints
    if len(t) < 2 or len(s) < 2:
        return dict(_NO_TRACKING)
    lo = s.t[0] if t_start is None else max(s.t[0], t_start)
    hi = s.t[-1] if t_end is None else min(s.t[-1], t_end)
    sel = (t >= lo) & (t <= hi)
    t = t[sel]
    if len(t) == 0:
        return dict(_NO_TRACKING)
    des = np.stack([np.interp(t, s.t, s.values["pos_ned"][:, k]) for k in range(3)], axis=1)
    err = pos_ned[sel] - des
    exy = np.hypot(err[:, 0], err[:, 1])
    return {"samples": int(len(t)), "rmse_xy_m": float(np.sqrt(np.mean(exy ** 2))),
            "rmse_z_m": float(np.sqrt(np.mean(err[:, 2] ** 2))),
            "max_err_m": float(np.max(np.linalg.norm(err, axis=1))),
            "frac_within_0_1m": float(np.mean(exy < 0.1))}


def tracking_errors(flight: FlightData, t_start: float | None = None, t_end: float | None = None) -> dict:
    """Odometry vs setpoint over the setpoint span (optionally narrowed to [t_start, t_end])."""
    o = flight.odometry
    return _position_errors(o.t, o.values["pos_ned"], flight.trajectory, t_start, t_end)


def truth_tracking(truth_rows, trajectory, t_start: float | None = None, t_end: float | None = None) -> dict:
    """The simulator's true position (rows t, n, e, d at 50 Hz; the fuzz flight's stats) against
    the trajectory setpoint, as :func:`tracking_errors`: what the vehicle did, whatever the
    stack was told on its topics."""
    rows = np.asarray(truth_rows, dtype=float).reshape(-1, 4)
    return _position_errors(rows[:, 0], rows[:, 1:], trajectory, t_start, t_end)


def min_clearance(flight: FlightData, world, vehicle, t_start: float | None = None,
                  t_end: float | None = None) -> dict:
    """Smallest clearance of the real footprint to the world's boxes along the flight."""
    from morpho_trajectory.clearance import clearance_many

    o = flight.odometry
    if len(o) == 0:
        return {"min_clearance_m": None, "t": None}
    sel = np.ones(len(o), dtype=bool)
    if t_start is not None:
        sel &= o.t >= t_start
    if t_end is not None:
        sel &= o.t <= t_end
    if not np.any(sel):
        return {"min_clearance_m": None, "t": None}
    q = o.values["quat_xyzw"][sel]
    yaw = np.arctan2(2 * (q[:, 3] * q[:, 2] + q[:, 0] * q[:, 1]), 1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2))
    fs = flight.fold_state
    t = o.t[sel]
    alpha = np.interp(t, fs.t, fs.values["alpha_rad"]) if len(fs) else np.zeros(len(t))
    c = clearance_many(world, o.values["pos_ned"][sel], yaw, alpha, vehicle)   # one vectorised pass
    k = int(np.argmin(c))
    return {"min_clearance_m": float(c[k]), "t": float(t[k])}


def mission_window(flight: FlightData) -> tuple[float | None, float | None]:
    """(start, end) of the mission from /morpho/trajectory/status: running -> complete.

    (None, None) when the bag has no trajectory status (e.g. a bag of other topics).
    """
    start = end = None
    for t, topic, values in flight.status:
        if topic != "/morpho/trajectory/status":
            continue
        state = values.get("state")
        if start is None:
            start = mission_epoch(t, values)
        if state == "complete" and end is None:
            end = t - (float(values.get("t_s", 0.0)) - float(values.get("duration_s", 0.0)))
    return start, end


_SEVERITY = {"ok": 0, "warn": 1, "stale": 2, "error": 3}


def diagnostics_summary(flight: FlightData, t_start: float | None = None, t_end: float | None = None) -> dict:
    """Per node, from /diagnostics within [t_start, t_end]: the first status, the worst level
    (error > stale > warn > ok) with its first message and time, the last status, and every
    level change after the first status ([t, new level, message])."""
    out: dict = {}
    for t, topic, values in flight.status:
        if topic != DIAGNOSTICS_TOPIC or (t_start is not None and t < t_start) or (t_end is not None and t > t_end):
            continue
        name, level, message = values["_name"], values["_level"], values["_message"]
        d = out.setdefault(name, {"first": {"level": level, "message": message, "t": round(t, 3)},
                                  "worst": None, "last": None, "changes": []})
        if d["worst"] is None or _SEVERITY.get(level, 3) > _SEVERITY.get(d["worst"]["level"], 3):
            d["worst"] = {"level": level, "message": message, "t": round(t, 3)}
        if d["last"] is not None and d["last"]["level"] != level:
            d["changes"].append([round(t, 3), level, message])
        d["last"] = {"level": level, "message": message, "t": round(t, 3)}
    return out


def compute_metrics(flight: FlightData, vehicle=None, world=None) -> dict:
    """All metrics of a flight as a JSON-ready dict.

    Tracking and clearance cover the mission (take-off included, landing excluded) when
    the bag has the trajectory generator's status, else every streamed setpoint.
    """
    t_start, t_end = mission_window(flight)
    out = {"duration_s": flight.duration_s, "mission_window_s": [t_start, t_end],
           "tracking": tracking_errors(flight, t_start, t_end)}
    if world is not None and vehicle is not None:
        out["clearance"] = min_clearance(flight, world, vehicle, t_start, t_end)
    fsp = flight.fold_setpoint if len(flight.fold_setpoint) else flight.fold_state
    out["fold_events"] = fold_events(fsp.t, fsp.values["alpha_rad"])
    out["loop_rates"] = {t: loop_rate(flight.sample_times(t)) for t in RATE_TOPICS if t in flight.topics}
    out["mocap_dropouts"] = dropouts(flight.sample_times("/mocap/pose"))
    if DIAGNOSTICS_TOPIC in flight.topics:         # bags recorded before /diagnostics have none
        out["diagnostics"] = diagnostics_summary(flight, t_start, t_end)
    out["topics"] = {t: {"type": i["type"], "count": i["count"]} for t, i in sorted(flight.topics.items())}
    return out
