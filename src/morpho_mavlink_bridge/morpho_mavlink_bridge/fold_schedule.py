"""The ``rates_scheduled`` mode's schedule: PX4 parameters as functions of the fold angle.

Pure (no rclpy). Eq. (25)'s adaptation done inside PX4: ``MC_ROLLRATE_K`` and
``MC_PITCHRATE_K`` (global gains on P, I and D of PX4's rate controller) become
K0 * k(alpha), and the control allocator's ``CA_ROTOR*`` geometry the vehicle's at alpha
(:mod:`morpho_model.px4_airframe`). Stock PX4 v1.14-1.16 applies a geometry change only
while disarmed (ControlAllocator::Run), so by default (``prearm``) the geometry follows the
fold on the ground and stays where the vehicle armed; ``inflight`` keeps it moving (for a
PX4 build that applies it armed); ``off`` leaves the allocator alone. The gain factors
always account for the geometry PX4 holds.

Bounded: a new schedule at most ``max_rate_hz``, only when alpha moved by more than
``hysteresis_rad`` (or reached an end of its range), factors clipped to
[1 / k_factor_max, k_factor_max].
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morpho_model.px4_airframe import ca_param_names, ca_rotor_params, rate_gain_factors

K_NAMES = ("MC_ROLLRATE_K", "MC_PITCHRATE_K")
GEOMETRY_SCHEDULES = ("prearm", "inflight", "off")


@dataclass
class ScheduleConfig:
    geometry: str = "prearm"
    hysteresis_rad: float = 0.02
    max_rate_hz: float = 10.0
    k_factor_max: float = 4.0

    def __post_init__(self):
        if self.geometry not in GEOMETRY_SCHEDULES:
            raise ValueError(f"geometry schedule must be one of {GEOMETRY_SCHEDULES}, got {self.geometry!r}")
        if not (self.hysteresis_rad >= 0.0 and self.max_rate_hz > 0.0 and self.k_factor_max >= 1.0):
            raise ValueError("schedule: hysteresis_rad >= 0, max_rate_hz > 0, k_factor_max >= 1")


class FoldSchedule:
    def __init__(self, vehicle, cfg: ScheduleConfig | None = None):
        self.vehicle = vehicle
        self.cfg = cfg or ScheduleConfig()
        self.alpha_min = float(vehicle.fold.alpha_min_rad)
        self.alpha_max = float(vehicle.fold.alpha_max_rad)
        self.alpha_q: float | None = None         # the alpha of the current schedule
        self.geometry_alpha: float = 0.0          # the geometry PX4 holds (prearm: frozen when armed)
        self.factors = (1.0, 1.0)
        self.clipped = False
        self._t: float | None = None

    @property
    def names(self) -> list[str]:
        ca = [n for n in ca_param_names() if n != "CA_ROTOR_COUNT"] if self.cfg.geometry != "off" else []
        return list(K_NAMES) + ca

    @property
    def read_names(self) -> list[str]:
        """What to read at link-up: the scheduled names, and CA_ROTOR_COUNT to check the allocator."""
        return self.names + ["CA_ROTOR_COUNT"]

    def _moved(self, alpha: float) -> bool:
        if self.alpha_q is None:
            return True
        at_end = (alpha <= self.alpha_min + 1e-6 or alpha >= self.alpha_max - 1e-6) and alpha != self.alpha_q
        return abs(alpha - self.alpha_q) > self.cfg.hysteresis_rad or at_end

    def update(self, t: float, alpha_rad: float, armed: bool, originals: dict[str, float]) -> dict[str, float] | None:
        """New targets, or None when the schedule stands (hysteresis, rate bound)."""
        alpha = min(max(float(alpha_rad), self.alpha_min), self.alpha_max)
        geometry_moves = self.cfg.geometry == "inflight" or (self.cfg.geometry == "prearm" and not armed)
        if not self._moved(alpha) and not (geometry_moves and self.geometry_alpha != self.alpha_q):
            return None
        if self._t is not None and t - self._t < 1.0 / self.cfg.max_rate_hz:
            return None
        self._t, self.alpha_q = t, alpha
        if self.cfg.geometry == "off":
            self.geometry_alpha = 0.0
        elif geometry_moves:
            self.geometry_alpha = alpha
        return self.targets(originals)

    def targets(self, originals: dict[str, float]) -> dict[str, float]:
        alpha = 0.0 if self.alpha_q is None else self.alpha_q
        k = np.array(rate_gain_factors(alpha, self.vehicle, self.geometry_alpha))
        lim = self.cfg.k_factor_max
        self.clipped = bool(np.any((k > lim) | (k < 1.0 / lim)))
        k = np.clip(k, 1.0 / lim, lim)
        self.factors = (float(k[0]), float(k[1]))
        out = {name: originals[name] * f for name, f in zip(K_NAMES, self.factors)}
        if self.cfg.geometry != "off":
            geo = ca_rotor_params(self.geometry_alpha, self.vehicle)
            out.update({n: geo[n] for n in self.names if n in geo})
        return out

    def reset(self) -> None:
        self.alpha_q, self._t = None, None
