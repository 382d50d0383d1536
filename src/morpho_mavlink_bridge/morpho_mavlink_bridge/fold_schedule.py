"""The ``rates_scheduled`` mode's schedule: PX4 parameters as functions of the fold angle.

Pure (no rclpy). Eq. (25)'s adaptation done inside PX4: ``MC_ROLLRATE_K`` and
``MC_PITCHRATE_K`` (global gains on P, I and D of PX4's rate controller) become
K0 * k(alpha), and the control allocator's ``CA_ROTOR*`` geometry the vehicle's at alpha
(:mod:`morpho_model.px4_airframe`). Stock PX4 v1.14 and v1.15 apply a geometry change only
while disarmed (ControlAllocator::Run reads parameter updates only ``!_armed``); v1.16 dropped
that guard and applies it armed (:data:`V1_16`). So ``prearm`` (``auto`` on v1.14/v1.15) lets
the geometry follow the fold on the ground and stay where the vehicle armed; ``inflight``
(``auto`` on v1.16+) keeps it moving in flight; ``off`` leaves the allocator alone. PX4 reads parameter updates at most once a second (its modules poll
``parameter_update`` with a 1 s interval), so a schedule takes effect up to 1 s late. The gain factors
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
GEOMETRY_SCHEDULES = ("auto", "prearm", "inflight", "off")
#: from v1.16 PX4's control allocator applies CA_* changes armed (the ``!_armed`` guard in
#: ControlAllocator::Run went with commit 940fe45, Dec 2024); v1.14/v1.15 only disarmed
V1_16 = (1, 16, 0)


@dataclass
class ScheduleConfig:
    geometry: str = "auto"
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
        #: the geometry rule in force ('auto' flies 'prearm' until the PX4 version is known)
        self.mode = "prearm" if self.cfg.geometry == "auto" else self.cfg.geometry
        self._t: float | None = None

    @property
    def names(self) -> list[str]:
        ca = [n for n in ca_param_names() if n != "CA_ROTOR_COUNT"] if self.mode != "off" else []
        return list(K_NAMES) + ca

    @property
    def read_names(self) -> list[str]:
        """What to read at link-up: CA_ROTOR_COUNT first (is there an allocator?), then the scheduled names."""
        return ["CA_ROTOR_COUNT"] + self.names

    def set_version(self, version: tuple) -> None:
        """``auto``: inflight where PX4 applies geometry armed (v1.16+), else prearm."""
        self.mode = "inflight" if tuple(version) >= V1_16 else "prearm"

    def _moved(self, alpha: float) -> bool:
        if self.alpha_q is None:
            return True
        at_end = (alpha <= self.alpha_min + 1e-6 or alpha >= self.alpha_max - 1e-6) and alpha != self.alpha_q
        return abs(alpha - self.alpha_q) > self.cfg.hysteresis_rad or at_end

    def update(self, t: float, alpha_rad: float, armed: bool, originals: dict[str, float]) -> dict[str, float] | None:
        """New targets, or None when the schedule stands (hysteresis, rate bound)."""
        alpha = min(max(float(alpha_rad), self.alpha_min), self.alpha_max)
        geometry_moves = self.mode == "inflight" or (self.mode == "prearm" and not armed)
        if not self._moved(alpha) and not (geometry_moves and self.geometry_alpha != self.alpha_q):
            return None
        if self._t is not None and t - self._t < 1.0 / self.cfg.max_rate_hz:
            return None
        self._t, self.alpha_q = t, alpha
        if self.mode == "off":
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
        if self.mode != "off":
            geo = ca_rotor_params(self.geometry_alpha, self.vehicle)
            out.update({n: geo[n] for n in self.names if n in geo})
        return out

    def reset(self) -> None:
        self.alpha_q, self._t = None, None
