"""External disturbances for the plant: wind, the paper's oscillating fan, rod pushes, drag.

Pure numpy; deterministic (random parts are drawn once from a seed at construction, so the
disturbance is a pure function of time and position whatever the call pattern).

A disturbance offers either or both of

* ``wind_ned(t, pos_ned) -> (3,)``: air velocity (m/s, NED) at a point -- summed over all
  disturbances and fed to :class:`Drag` (the air-relative velocity makes the force);
* ``force_torque(t, pos_ned, R_body) -> (force_ned (3,), torque_frd (3,))``: a direct load.

The plant evaluates them once per physics step (held over the step).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Drag", "ConstantWind", "OscillatingFan", "ImpulsePush", "total_wind",
           "total_force_torque"]


def _vec3(name: str, v) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be 3 finite numbers, got {v!r}")
    return a


def _nonneg(name: str, v) -> float:
    x = float(v)
    if not (math.isfinite(x) and x >= 0.0):
        raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    return x


@dataclass(frozen=True)
class Drag:
    """Aerodynamic drag on the air-relative velocity v_rel = v - wind (world NED).

    F = -linear v_rel - quadratic |v_rel| v_rel. The linear term stands for rotor
    (induced) drag, which dominates for a small multirotor at low speed; the quadratic
    term for the frame's parasitic drag. Defaults: 0.3 N s/m and 0.03 N s^2/m^2 (a 1.8 kg
    quad loses ~0.7 m/s^2 at 2 m/s; estimates, the paper gives none).
    """

    linear_n_per_mps: float = 0.3
    quadratic_n_per_mps2: float = 0.03

    def __post_init__(self):
        _nonneg("Drag.linear_n_per_mps", self.linear_n_per_mps)
        _nonneg("Drag.quadratic_n_per_mps2", self.quadratic_n_per_mps2)

    def force_ned(self, vel_ned, wind_ned=(0.0, 0.0, 0.0)) -> np.ndarray:
        v = np.asarray(vel_ned, dtype=float) - np.asarray(wind_ned, dtype=float)
        return -(self.linear_n_per_mps + self.quadratic_n_per_mps2 * float(np.linalg.norm(v))) * v


class ConstantWind:
    """Uniform, steady wind (air velocity, m/s, NED)."""

    def __init__(self, wind_ned):
        self.wind = _vec3("ConstantWind.wind_ned", wind_ned)

    def wind_ned(self, t: float, pos_ned) -> np.ndarray:
        return self.wind


class OscillatingFan:
    """A large fan on oscillation mode (the paper's robustness test, section IV-B).

    The fan stands at ``position_ned`` and blows horizontally; its heading sweeps
    sinusoidally ``heading_rad +/- sweep_rad`` with ``period_s``. At a point at distance r
    and angle phi off the current fan axis, the air speed is

        peak_speed * exp(-(phi / beam_half_width)^2) * r0 / max(r, r0) * (1 + gust(t))

    (a Gaussian beam whose speed falls off inversely with distance beyond ``r0_m``), along
    the direction from the fan to the point. ``gust`` is a zero-mean turbulence made of a
    few sinusoids with seeded random phases, relative amplitude ``turbulence``.
    Defaults give ~3 m/s at 2 m, comparable to a 50 cm floor fan.
    """

    def __init__(self, position_ned=(-2.0, 0.0, -1.2), heading_rad: float = 0.0,
                 sweep_rad: float = math.radians(35.0), period_s: float = 8.0,
                 peak_speed_mps: float = 4.0, beam_half_width_rad: float = math.radians(25.0),
                 r0_m: float = 1.5, turbulence: float = 0.3, seed: int = 0):
        self.position = _vec3("OscillatingFan.position_ned", position_ned)
        self.heading = float(heading_rad)
        self.sweep = _nonneg("OscillatingFan.sweep_rad", sweep_rad)
        self.period = float(period_s)
        if not (math.isfinite(self.period) and self.period > 0):
            raise ValueError(f"OscillatingFan.period_s must be > 0, got {period_s!r}")
        self.peak = _nonneg("OscillatingFan.peak_speed_mps", peak_speed_mps)
        self.beam = float(beam_half_width_rad)
        if not (math.isfinite(self.beam) and self.beam > 0):
            raise ValueError(f"OscillatingFan.beam_half_width_rad must be > 0, got {beam_half_width_rad!r}")
        self.r0 = float(r0_m)
        if not (math.isfinite(self.r0) and self.r0 > 0):
            raise ValueError(f"OscillatingFan.r0_m must be > 0, got {r0_m!r}")
        self.turbulence = _nonneg("OscillatingFan.turbulence", turbulence)
        rng = np.random.default_rng(seed)
        self._gust_w = 2.0 * math.pi * np.array([0.3, 0.7, 1.3, 2.9, 4.1])   # rad/s
        self._gust_phase = rng.uniform(0.0, 2.0 * math.pi, self._gust_w.size)
        self._gust_amp = np.array([0.45, 0.3, 0.15, 0.07, 0.03])
        self._gust_amp = self._gust_amp / math.sqrt(0.5 * float(np.sum(self._gust_amp ** 2)))

    def axis_heading(self, t: float) -> float:
        """Current heading of the fan axis (rad from north toward east)."""
        return self.heading + self.sweep * math.sin(2.0 * math.pi * t / self.period)

    def gust(self, t: float) -> float:
        return self.turbulence * float(np.dot(self._gust_amp,
                                              np.sin(self._gust_w * t + self._gust_phase)))

    def wind_ned(self, t: float, pos_ned) -> np.ndarray:
        d = np.asarray(pos_ned, dtype=float) - self.position
        r = math.hypot(d[0], d[1])
        if r < 1e-6:
            return np.zeros(3)
        bearing = math.atan2(d[1], d[0])
        phi = math.remainder(bearing - self.axis_heading(t), 2.0 * math.pi)
        speed = self.peak * math.exp(-(phi / self.beam) ** 2) * self.r0 / max(r, self.r0)
        speed *= max(0.0, 1.0 + self.gust(t))
        return np.array([d[0] / r * speed, d[1] / r * speed, 0.0])


class ImpulsePush:
    """A push with a rod: constant force ``force_ned`` (N) during [t_start, t_start + duration].

    Applied at ``point_frd`` (m, body, relative to the C.O.M.), so an off-centre push also
    twists the vehicle: torque = point x (R^T force).
    """

    def __init__(self, t_start_s: float, duration_s: float, force_ned, point_frd=(0.0, 0.0, 0.0)):
        self.t0 = float(t_start_s)
        self.duration = _nonneg("ImpulsePush.duration_s", duration_s)
        if not math.isfinite(self.t0):
            raise ValueError(f"ImpulsePush.t_start_s must be finite, got {t_start_s!r}")
        self.force = _vec3("ImpulsePush.force_ned", force_ned)
        self.point = _vec3("ImpulsePush.point_frd", point_frd)

    def active(self, t: float) -> bool:
        return self.t0 <= t < self.t0 + self.duration

    def force_torque(self, t: float, pos_ned, R_body) -> tuple[np.ndarray, np.ndarray]:
        if not self.active(t):
            return np.zeros(3), np.zeros(3)
        f_body = np.asarray(R_body).T @ self.force
        return self.force, np.cross(self.point, f_body)


def total_wind(disturbances, t: float, pos_ned) -> np.ndarray:
    """Sum of the wind of every disturbance that has one."""
    w = np.zeros(3)
    for d in disturbances:
        f = getattr(d, "wind_ned", None)
        if f is not None:
            w = w + f(t, pos_ned)
    return w


def total_force_torque(disturbances, t: float, pos_ned, R_body):
    """Sum of the direct loads (force NED, torque FRD) of every disturbance that has one."""
    F = np.zeros(3)
    M = np.zeros(3)
    for d in disturbances:
        f = getattr(d, "force_torque", None)
        if f is not None:
            df, dm = f(t, pos_ned, R_body)
            F = F + df
            M = M + dm
    return F, M
