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

__all__ = ["Drag", "ConstantWind", "OscillatingFan", "ImpulsePush", "DrydenGust",
           "dryden_psd", "total_wind", "total_force_torque"]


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


def dryden_psd(omega_rad_s, sigma_mps: float, length_scale_m: float, airspeed_mps: float,
               component: str) -> np.ndarray:
    """Dryden one-sided PSD of a gust component over temporal frequency omega (rad/s),
    (m/s)^2 / (rad/s), MIL-F-8785C section 3.7.2.3 / MIL-HDBK-1797 (Taylor's frozen field,
    Omega = omega / V):

        longitudinal u:  sigma^2 (2 L / (pi V)) / (1 + (L omega / V)^2)
        lateral v, w:    sigma^2 (L / (pi V)) (1 + 3 (L omega / V)^2) / (1 + (L omega / V)^2)^2

    Both integrate to sigma^2 over omega in [0, inf).
    """
    w = np.asarray(omega_rad_s, dtype=float)
    x2 = (length_scale_m * w / airspeed_mps) ** 2
    if component == "u":
        return sigma_mps ** 2 * (2.0 * length_scale_m / (math.pi * airspeed_mps)) / (1.0 + x2)
    if component in ("v", "w"):
        return (sigma_mps ** 2 * (length_scale_m / (math.pi * airspeed_mps))
                * (1.0 + 3.0 * x2) / (1.0 + x2) ** 2)
    raise ValueError(f"dryden_psd: component must be 'u', 'v' or 'w', got {component!r}")


class DrydenGust:
    """Dryden turbulence (MIL-F-8785C / MIL-HDBK-1797) on a mean wind: wind_ned(t, pos_ned).

    Components: u along the mean wind's horizontal direction (north if there is none), v
    across it (horizontal), w vertical (down positive, NED). Each is white noise through the
    Dryden shaping filter of :func:`dryden_psd` (u first order, v and w
    (1 + sqrt(3) T s) / (1 + T s)^2 with T = L / V), realised *exactly* on a fixed time
    grid: x_{k+1} = Ad x_k + chol(Qd) n_k with the filter's exact discretisation
    (Van Loan), started from the stationary covariance, scaled so the variance is sigma^2.
    Values between grid points are interpolated linearly. Deterministic from ``seed`` and a
    pure function of time: the grid is extended lazily in blocks in time order, so the
    value at t does not depend on the order of the calls. The field is frozen in time only
    (position is ignored: a vehicle holding station samples it in time).

    ``sigma_mps`` and ``length_scale_m``: one number or three (u, v, w). ``airspeed_mps``
    is V in Taylor's hypothesis (the speed that convects the eddies past the vehicle: the
    mean wind, or for indoor recirculation the air's own speed). ``dt_s``: the grid (default
    min(0.01 s, T_min / 20)).
    """

    _BLOCK = 4096

    def __init__(self, mean_wind_ned=(0.0, 0.0, 0.0), sigma_mps=1.0, length_scale_m=2.0,
                 airspeed_mps: float = 1.0, seed: int = 0, dt_s: float | None = None):
        import scipy.linalg as sla

        self.mean = _vec3("DrydenGust.mean_wind_ned", mean_wind_ned)
        sig = np.broadcast_to(np.asarray(sigma_mps, dtype=float), (3,)).copy()
        L = np.broadcast_to(np.asarray(length_scale_m, dtype=float), (3,)).copy()
        if not np.all(np.isfinite(sig)) or np.any(sig < 0):
            raise ValueError(f"DrydenGust.sigma_mps must be finite and >= 0, got {sigma_mps!r}")
        if not np.all(np.isfinite(L)) or np.any(L <= 0):
            raise ValueError(f"DrydenGust.length_scale_m must be finite and > 0, got {length_scale_m!r}")
        V = float(airspeed_mps)
        if not (math.isfinite(V) and V > 0):
            raise ValueError(f"DrydenGust.airspeed_mps must be > 0, got {airspeed_mps!r}")
        self.sigma, self.length_scale, self.airspeed = sig, L, V
        T = L / V
        self.dt = float(dt_s) if dt_s is not None else min(0.01, float(T.min()) / 20.0)
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"DrydenGust.dt_s must be > 0, got {dt_s!r}")
        h = self.mean[:2]
        n = float(np.hypot(h[0], h[1]))
        e_u = np.array([h[0] / n, h[1] / n, 0.0]) if n > 1e-9 else np.array([1.0, 0.0, 0.0])
        self._axes = np.column_stack([e_u, [-e_u[1], e_u[0], 0.0], [0.0, 0.0, 1.0]])  # u v w -> NED
        # per component: (Ad, chol Qd, C) of the exact discretisation, and the start state
        self._filters = []
        rng = np.random.default_rng(seed)
        self._rng = rng
        x0 = []
        for i, Ti in enumerate(T):
            if i == 0:      # u: 1 / (1 + T s)
                A = np.array([[-1.0 / Ti]])
                B = np.array([[1.0 / Ti]])
                C = np.array([[1.0]])
            else:           # v, w: (1 + sqrt3 T s) / (1 + T s)^2, controllable canonical form
                a1, a0 = 2.0 / Ti, 1.0 / Ti ** 2
                A = np.array([[0.0, 1.0], [-a0, -a1]])
                B = np.array([[0.0], [1.0]])
                C = np.array([[a0, math.sqrt(3.0) * Ti * a0]])
            Qc = B @ B.T
            P = sla.solve_continuous_lyapunov(A, -Qc)      # stationary covariance, unit noise
            scale = sig[i] / math.sqrt((C @ P @ C.T).item()) if sig[i] > 0 else 0.0
            m = A.shape[0]
            M = np.zeros((2 * m, 2 * m))                   # Van Loan: exact Qd of the noise
            M[:m, :m] = -A
            M[:m, m:] = Qc
            M[m:, m:] = A.T
            E = sla.expm(M * self.dt)
            Ad = E[m:, m:].T
            Qd = Ad @ E[:m, m:]
            Qd = 0.5 * (Qd + Qd.T)
            Lq = np.linalg.cholesky(Qd + 1e-300 * np.eye(m))
            self._filters.append((Ad, Lq, C * scale))
            x0.append(np.linalg.cholesky(P) @ rng.standard_normal(m))
        self._x = x0
        self._grid = np.zeros((0, 3))       # gust in (u, v, w) at k dt
        self._extend(1)

    def _extend(self, n_needed: int) -> None:
        """Generate the grid up to index n_needed - 1 (whole blocks, in order)."""
        while len(self._grid) < n_needed:
            blk = np.zeros((self._BLOCK, 3))
            noise = self._rng.standard_normal((self._BLOCK, 3, 2))
            for i, (Ad, Lq, C) in enumerate(self._filters):
                x = self._x[i]
                m = len(x)
                out = blk[:, i]
                for k in range(self._BLOCK):
                    out[k] = (C @ x).item()
                    x = Ad @ x + Lq @ noise[k, i, :m]
                self._x[i] = x
            self._grid = np.vstack([self._grid, blk])

    def gust_uvw(self, t: float) -> np.ndarray:
        """The turbulence (u, v, w) at time t (m/s, without the mean wind)."""
        if not math.isfinite(t) or t < 0.0:
            raise ValueError(f"DrydenGust: t must be finite and >= 0, got {t!r}")
        x = t / self.dt
        k = int(x)
        self._extend(k + 2)
        f = x - k
        g = self._grid
        return g[k] + f * (g[k + 1] - g[k])

    def wind_ned(self, t: float, pos_ned) -> np.ndarray:
        return self.mean + self._axes @ self.gust_uvw(t)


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
