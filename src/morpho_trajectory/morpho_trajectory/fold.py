"""The fold schedule alpha(t): a smooth, rate-limited profile of its own.

alpha is not a fifth axis of the position polynomial: a polynomial through the waypoints'
alpha values would overshoot the joint range and the servo rate. Instead alpha(t) is held
between waypoints and changed by discrete *transitions*.

Semantics (what a mission author can rely on)
---------------------------------------------
* When waypoint i asks for a different alpha than waypoint i-1, the transition **starts at
  waypoint i-1's time** and is **complete by waypoint i's time** (it reaches the value at or
  before t_i and then holds). So a fold written on the waypoint before a gap is finished
  before the vehicle reaches that waypoint, and an unfold written on the waypoint after a
  gap starts only when the vehicle has left the gap's exit waypoint.
* A transition's rate follows a smooth trapezoid: a raised-cosine ramp up (``ramp_s``), a
  cruise at ``rate_fraction`` x the servo's max rate (``vehicle.fold.max_rate_rad_s``), a
  raised-cosine ramp down. Rate and angular acceleration are continuous; alpha moves
  monotonically from the old to the new value, so it never leaves [alpha_min, alpha_max].
  Small changes use the same ramps at a lower peak rate.
* A transition that cannot fit between its two waypoints is an error
  (:class:`FoldError`) naming the waypoint, the time it needs and the time available.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Default duration of each raised-cosine rate ramp [s].
DEFAULT_RAMP_S = 0.25
#: Default fraction of the servo's max rate used at cruise (headroom for the servo model).
DEFAULT_RATE_FRACTION = 0.9


class FoldError(ValueError):
    """A fold transition does not fit the time between its waypoints."""

    def __init__(self, waypoint_index: int, alpha_from: float, alpha_to: float,
                 needed_s: float, available_s: float, cruise_rate: float, source: str = "<memory>",
                 max_rate: float | None = None):
        self.waypoint_index = waypoint_index
        self.needed_s, self.available_s = needed_s, available_s
        limit = f" of the servo's {max_rate:.3f}" if max_rate is not None else ""
        super().__init__(
            f"{source}: waypoints[{waypoint_index}]: the fold from {alpha_from:.3f} to {alpha_to:.3f} rad "
            f"needs {needed_s:.2f} s (cruising at {cruise_rate:.3f}{limit} rad/s) but the segment "
            f"from waypoints[{waypoint_index - 1}] lasts only {available_s:.2f} s; allow at least "
            f"{needed_s:.2f} s or leave the time out to have it allocated")


def transition_shape(delta_rad: float, peak_rate_rad_s: float, ramp_s: float) -> tuple[float, float, float]:
    """(rate, ramp, cruise) of the smooth trapezoid moving |delta_rad|; duration = 2 ramp + cruise."""
    d = abs(float(delta_rad))
    if d == 0.0:
        return 0.0, 0.0, 0.0
    if d >= peak_rate_rad_s * ramp_s:
        return peak_rate_rad_s, ramp_s, d / peak_rate_rad_s - ramp_s
    return d / ramp_s, ramp_s, 0.0


def transition_duration(delta_rad: float, peak_rate_rad_s: float, ramp_s: float = DEFAULT_RAMP_S) -> float:
    """Shortest smooth transition moving |delta_rad| at ``peak_rate_rad_s`` [s]."""
    _, ramp, cruise = transition_shape(delta_rad, peak_rate_rad_s, ramp_s)
    return 2.0 * ramp + cruise


@dataclass(frozen=True)
class FoldTransition:
    """One change of alpha, reaching waypoint ``waypoint_index``'s value by its time."""

    waypoint_index: int
    start_s: float
    alpha_from_rad: float
    alpha_to_rad: float
    peak_rate_rad_s: float
    ramp_s: float
    cruise_s: float

    @property
    def duration_s(self) -> float:
        return 2.0 * self.ramp_s + self.cruise_s

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    def progress(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(angle moved, rate, angular acceleration) magnitudes at times ``t``."""
        s = np.clip(np.asarray(t, dtype=float) - self.start_s, 0.0, self.duration_s)
        r, tau, c = self.peak_rate_rad_s, self.ramp_s, self.cruise_s
        k = np.pi / tau
        up, down = s < tau, s > tau + c
        u = s - tau - c
        angle = np.where(up, 0.5 * r * (s - np.sin(k * s) / k),
                         np.where(down, 0.5 * r * tau + r * c + 0.5 * r * (u + np.sin(k * u) / k),
                                  0.5 * r * tau + r * (s - tau)))
        rate = np.where(up, 0.5 * r * (1.0 - np.cos(k * s)),
                        np.where(down, 0.5 * r * (1.0 + np.cos(k * u)), r))
        acc = np.where(up, 0.5 * r * k * np.sin(k * s), np.where(down, -0.5 * r * k * np.sin(k * u), 0.0))
        outside = (np.asarray(t) < self.start_s) | (np.asarray(t) > self.end_s)
        return angle, np.where(outside, 0.0, rate), np.where(outside, 0.0, acc)


@dataclass(frozen=True)
class FoldSchedule:
    """alpha(t) = alpha0 + the signed progress of each transition (they never overlap)."""

    alpha0_rad: float
    transitions: tuple

    def evaluate(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(alpha, alpha rate, alpha acceleration) at times ``t`` (arrays)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        alpha = np.full(t.shape, self.alpha0_rad)
        rate = np.zeros(t.shape)
        acc = np.zeros(t.shape)
        for tr in self.transitions:
            sign = np.sign(tr.alpha_to_rad - tr.alpha_from_rad)
            a, r, ac = tr.progress(t)
            alpha += sign * a
            rate += sign * r
            acc += sign * ac
        return alpha, rate, acc

    def alpha(self, t) -> np.ndarray:
        return self.evaluate(t)[0]

    def rate(self, t) -> np.ndarray:
        return self.evaluate(t)[1]


def plan_fold_schedule(times_s, alphas_rad, max_rate_rad_s: float, *,
                       rate_fraction: float = DEFAULT_RATE_FRACTION, ramp_s: float = DEFAULT_RAMP_S,
                       source: str = "<memory>") -> FoldSchedule:
    """Fold schedule through per-waypoint alpha values (see the module docstring)."""
    if not 0.0 < rate_fraction <= 1.0:
        raise ValueError(f"rate_fraction must be in (0, 1], got {rate_fraction}")
    if ramp_s <= 0.0:
        raise ValueError(f"ramp_s must be > 0, got {ramp_s}")
    times = np.asarray(times_s, dtype=float)
    alphas = np.asarray(alphas_rad, dtype=float)
    peak = rate_fraction * max_rate_rad_s
    transitions = []
    for i in range(1, len(times)):
        delta = alphas[i] - alphas[i - 1]
        if delta == 0.0:
            continue
        rate, tau, cruise = transition_shape(delta, peak, ramp_s)
        needed = 2.0 * tau + cruise
        available = times[i] - times[i - 1]
        if needed > available + 1e-9:
            raise FoldError(i, alphas[i - 1], alphas[i], needed, available, peak, source, max_rate_rad_s)
        transitions.append(FoldTransition(i, float(times[i - 1]), float(alphas[i - 1]), float(alphas[i]),
                                          rate, tau, cruise))
    return FoldSchedule(float(alphas[0]), tuple(transitions))


__all__ = ["FoldError", "FoldSchedule", "FoldTransition", "plan_fold_schedule", "transition_duration",
           "transition_shape", "DEFAULT_RAMP_S", "DEFAULT_RATE_FRACTION"]
