"""Position controller of the cascade (paper section III-A, eqs. 11-16). Pure numpy.

Equation numbers follow the order of the ``equation`` environments in the paper's .tex
(see :mod:`morpho_model.frames`): (11) the desired force, (12) desired body z, (13) the
heading vector, (14)-(15) desired body y and x, (16) R_des. The issue calls these 10-15.

World NED, body FRD. Gains are accelerations per unit error (eq. 11 multiplies them by the
mass). The paper's appendix x/y gains [P, I, D] = [1.4, 1.4, 0.2] cannot be used: on a
double integrator eq. 11 gives s^3 + kv s^2 + kp s + ki, unstable unless kv kp > ki; the
vehicle file's ``gains`` section holds stable flown values.

Beyond the paper (it gives no limits) and as any flight stack needs:

* **thrust limits**: the vertical (upward) force is kept in [thrust_min_n, thrust_max_n],
  vertical first (as PX4's position controller does), the horizontal part gets what is left;
* **tilt limit**: |f_horizontal| <= f_up tan(max_tilt);
* **velocity limit** (PX4's MPC_XY_VEL_MAX / MPC_Z_VEL_MAX): eq. 11's feedback is the P-V
  cascade kv (v_c - v) with the velocity command v_c = v_des + (kp / kv) e_p; a v_c beyond
  ``max_speed_xy_mps`` (horizontal) or ``max_speed_z_mps`` (vertical) is cut to it, so a
  far setpoint (after an outage, a jump) is approached at bounded speed; an axis so limited
  is not integrated (the approach would wind the integral up);
* **acceleration limit** (PX4's MPC_ACC_HOR_MAX): the horizontal acceleration commanded by
  eq. 11 is cut to ``max_accel_xy_mps2``;
* **anti-windup**: the integral is clamped to +/- ``integral_limit_m_s`` per axis and not
  integrated on an axis whose output is saturated in the direction the error pushes.

Every input must be finite (ValueError otherwise), so the outputs are always finite.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PositionGains", "PositionOutput", "PositionController", "desired_force",
           "desired_rotation", "position_gains_unstable"]

_EZ = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class PositionGains:
    """Per-axis (N, E, D) gains of eq. (11): kp [1/s^2], kv [1/s], ki [1/s^3]."""

    kp: np.ndarray
    kv: np.ndarray
    ki: np.ndarray
    integral_limit_m_s: float

    @classmethod
    def from_vehicle(cls, vehicle) -> "PositionGains":
        g = vehicle.gains
        xy, z = g.position_xy, g.position_z
        return cls(np.array([xy.kp, xy.kp, z.kp]), np.array([xy.kd, xy.kd, z.kd]),
                   np.array([xy.ki, xy.ki, z.ki]), float(g.integral_limit_position_m_s))


def position_gains_unstable(kp: float, kv: float, ki: float) -> str | None:
    """Why the gains of one axis make eq. (11)'s nominal loop unstable, or None when stable.

    The rule the vehicle-file loader applies (``morpho_model.vehicle._check_position_gains``):
    on a double integrator, e'' = -kv e' - kp e - ki int e has the characteristic polynomial
    s^3 + kv s^2 + kp s + ki, and Routh-Hurwitz needs kv kp > ki (with all of them >= 0, the
    parameter ranges, that also needs kp > 0 and kv > 0).
    """
    if not kv * kp > ki:
        return (f"unstable: kp = {kp!r}, kv = {kv!r}, ki = {ki!r}: eq. (11) on a double integrator needs "
                f"kv * kp > ki (Routh-Hurwitz on s^3 + kv s^2 + kp s + ki; here {kv * kp:.4g} <= {ki:.4g})")
    return None


@dataclass(frozen=True)
class PositionOutput:
    f_des_ned: np.ndarray     # desired thrust force (N), world NED, after limits
    R_des: np.ndarray         # desired attitude, body FRD -> NED, eq. (16)
    thrust_n: float           # |f_des|
    e_p: np.ndarray           # position error p_des - p (m)
    e_v: np.ndarray           # velocity error (m/s)
    e_int: np.ndarray         # integral of e_p (m s), after anti-windup
    tilt_rad: float           # angle between desired body -z and world up
    saturated_xy: bool        # tilt or thrust limit cut the horizontal force
    saturated_z: bool         # vertical force hit its limit


def _finite_vec(name: str, v, n: int = 3) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (n,) or not math.isfinite(float(a.sum())):   # a finite sum: all finite
        raise ValueError(f"{name} must be {n} finite numbers, got {v!r}")
    return a


def _positive_dt(dt) -> float:
    try:
        value = float(dt)
    except (TypeError, ValueError):
        value = float("nan")
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"dt must be a positive finite number of seconds, got {dt!r}")
    return value


def desired_force(mass_kg: float, gravity_mps2: float, acc_des_ned, e_p, e_v, e_int,
                  gains: PositionGains) -> np.ndarray:
    """f_des = m (a_des + [0, 0, -g] + kp e_p + kv e_v + ki e_int) -- paper eq. (11), NED."""
    return mass_kg * (np.asarray(acc_des_ned) - gravity_mps2 * _EZ + gains.kp * e_p
                      + gains.kv * e_v + gains.ki * e_int)


def desired_rotation(f_des_ned, yaw_des_rad: float) -> np.ndarray:
    """R_des = [x_b, y_b, z_b] from f_des and the heading -- paper eqs. (12)-(16).

    z_b = -f/|f| (12), x_c = [cos psi, sin psi, 0] (13), y_b = z_b x x_c / |.| (14),
    x_b = y_b x z_b (15). ``f_des`` must have a downward-pointing body z, i.e. an upward
    force: f_z < 0 in NED (the caller's tilt limit guarantees |tilt| < 90 deg, so
    z_b x x_c never vanishes).
    """
    fx, fy, fz = (float(c) for c in f_des_ned)
    n = math.sqrt(fx * fx + fy * fy + fz * fz)
    zx, zy, zz = -fx / n, -fy / n, -fz / n                                  # (12)
    cx, cy = math.cos(yaw_des_rad), math.sin(yaw_des_rad)                   # (13), c_z = 0
    yx, yy, yz = -zz * cy, zz * cx, zx * cy - zy * cx                       # z_b x x_c
    n = math.sqrt(yx * yx + yy * yy + yz * yz)
    yx, yy, yz = yx / n, yy / n, yz / n                                     # (14)
    xx, xy, xz = yy * zz - yz * zy, yz * zx - yx * zz, yx * zy - yy * zx    # (15) y_b x z_b
    return np.array([[xx, yx, zx], [xy, yy, zy], [xz, yz, zz]])             # (16)


class PositionController:
    """PID position controller producing f_des and R_des (eqs. 11-16) with limits.

    ``update`` is called at a fixed rate (PX4-like 100 Hz in the simulator) with the state
    estimate and the trajectory sample. Parameters (all optional):

    * ``gains`` -- :class:`PositionGains`; default from the vehicle file.
    * ``max_tilt_rad`` -- default ``vehicle.limits.max_tilt_rad``.
    * ``thrust_max_n`` -- largest upward force; default ``max_thrust_fraction`` of the four
      rotors' full upward thrust 4 T_max cos(delta), leaving headroom for attitude control.
    * ``thrust_min_n`` -- smallest upward force, default 10 % of the weight (keeps the
      attitude controllable while descending).
    """

    def __init__(self, vehicle, gains: PositionGains | None = None, *,
                 max_tilt_rad: float | None = None, thrust_max_n: float | None = None,
                 thrust_min_n: float | None = None, max_speed_xy_mps: float | None = None,
                 max_speed_z_mps: float | None = None, max_accel_xy_mps2: float = 5.0):
        self.vehicle = vehicle
        self.gains = gains if gains is not None else PositionGains.from_vehicle(vehicle)
        self.mass_kg = float(vehicle.mass_kg)
        self.g = float(vehicle.gravity_mps2)
        cos_d = math.cos(vehicle.geometry.motor_tilt_rad)
        full_up = 4.0 * vehicle.rotors.thrust_max_n * cos_d
        self.thrust_max_n = float(thrust_max_n if thrust_max_n is not None
                                  else vehicle.limits.max_thrust_fraction * full_up)
        self.thrust_min_n = float(thrust_min_n if thrust_min_n is not None
                                  else 0.1 * vehicle.weight_n)
        self.max_tilt_rad = float(max_tilt_rad if max_tilt_rad is not None
                                  else vehicle.limits.max_tilt_rad)
        if not (0.0 < self.thrust_min_n < self.thrust_max_n) or not math.isfinite(self.thrust_max_n):
            raise ValueError(f"need 0 < thrust_min_n < thrust_max_n, got {self.thrust_min_n}, "
                             f"{self.thrust_max_n}")
        if not 0.0 < self.max_tilt_rad < math.radians(89.0):
            raise ValueError(f"max_tilt_rad must be in (0, 89 deg), got {self.max_tilt_rad}")
        self._tan_tilt = math.tan(self.max_tilt_rad)
        # above the trajectories' own limit (feasibility), so tracking a feasible one is untouched
        v_lim = 1.25 * float(vehicle.limits.max_speed_mps)
        self.max_speed_xy_mps = float(max_speed_xy_mps if max_speed_xy_mps is not None else v_lim)
        self.max_speed_z_mps = float(max_speed_z_mps if max_speed_z_mps is not None else v_lim)
        self.max_accel_xy_mps2 = float(max_accel_xy_mps2)
        for name in ("max_speed_xy_mps", "max_speed_z_mps", "max_accel_xy_mps2"):
            x = getattr(self, name)
            if not (math.isfinite(x) and x > 0.0):
                raise ValueError(f"{name} must be a positive number, got {x!r}")
        self.e_int = np.zeros(3)

    def reset(self) -> None:
        """Forget the integral (e.g. before take-off or after a mode switch)."""
        self.e_int = np.zeros(3)

    def _limit(self, f: np.ndarray) -> tuple[np.ndarray, bool, bool]:
        """Apply the vertical thrust limits, then tilt and total-thrust limits to the horizontal part."""
        up = -f[2]
        sat_z = False
        if up > self.thrust_max_n:
            up, sat_z = self.thrust_max_n, True
        elif up < self.thrust_min_n:
            up, sat_z = self.thrust_min_n, True
        h = f[:2].copy()
        h_norm = math.hypot(h[0], h[1])
        h_max = min(up * self._tan_tilt, math.sqrt(max(self.thrust_max_n ** 2 - up * up, 0.0)))
        sat_xy = h_norm > h_max
        if sat_xy:
            h *= h_max / h_norm
        return np.array([h[0], h[1], -up]), sat_xy, sat_z

    def _speed_limited(self, e_p: np.ndarray, v_d: np.ndarray) -> tuple[np.ndarray, bool, bool]:
        """e_p, shortened where the velocity command v_d + (kp / kv) e_p exceeds the speed
        limits, and whether the horizontal and the vertical limit cut it."""
        kp, kv = self.gains.kp, self.gains.kv
        if np.any(kv <= 0.0) or np.any(kp <= 0.0):
            return e_p, False, False
        v_c = v_d + kp / kv * e_p
        h, lim_h = math.hypot(v_c[0], v_c[1]), self.max_speed_xy_mps
        cut_xy = h > lim_h
        if cut_xy:
            v_c[:2] *= lim_h / h
        cut_z = abs(v_c[2]) > self.max_speed_z_mps
        if cut_z:
            v_c[2] = math.copysign(self.max_speed_z_mps, v_c[2])
        return ((v_c - v_d) * kv / kp if cut_xy or cut_z else e_p), cut_xy, cut_z

    def _accel_limited(self, f: np.ndarray) -> np.ndarray:
        """f with its horizontal part cut to m * max_accel_xy."""
        h, lim = math.hypot(f[0], f[1]), self.mass_kg * self.max_accel_xy_mps2
        if h > lim:
            f = f.copy()
            f[:2] *= lim / h
        return f

    def update(self, dt: float, pos_ned, vel_ned, pos_des_ned, vel_des_ned, acc_des_ned,
               yaw_des_rad: float) -> PositionOutput:
        """One control step: errors, integral with anti-windup, eq. (11), limits, eqs. (12)-(16)."""
        dt = _positive_dt(dt)
        p = _finite_vec("pos_ned", pos_ned)
        v = _finite_vec("vel_ned", vel_ned)
        p_d = _finite_vec("pos_des_ned", pos_des_ned)
        v_d = _finite_vec("vel_des_ned", vel_des_ned)
        a_d = _finite_vec("acc_des_ned", acc_des_ned)
        yaw = float(yaw_des_rad)
        if not math.isfinite(yaw):
            raise ValueError(f"yaw_des_rad must be finite, got {yaw_des_rad!r}")

        e_p, cut_xy, cut_z = self._speed_limited(p_d - p, v_d)
        e_v = v_d - v
        # Tentative force with the integral as it stands decides the saturation direction.
        f_raw = self._accel_limited(desired_force(self.mass_kg, self.g, a_d, e_p, e_v, self.e_int, self.gains))
        f, sat_xy, sat_z = self._limit(f_raw)

        # Conditional integration (anti-windup): do not integrate an axis whose output is
        # saturated in the direction this error would push it further.
        step = e_p * dt
        if cut_xy:
            step[:2] = 0.0
        if cut_z:
            step[2] = 0.0
        if sat_xy and float(np.dot(f_raw[:2], e_p[:2])) > 0.0:
            step[:2] = 0.0
        if sat_z:
            up_at_max = -f_raw[2] >= self.thrust_max_n
            # e_p[2] < 0: vehicle below the setpoint -> wants more upward force.
            if (up_at_max and e_p[2] < 0.0) or (not up_at_max and e_p[2] > 0.0):
                step[2] = 0.0
        lim = self.gains.integral_limit_m_s
        self.e_int = np.clip(self.e_int + step, -lim, lim)

        f = self._limit(self._accel_limited(desired_force(self.mass_kg, self.g, a_d, e_p, e_v, self.e_int,
                                                          self.gains)))[0]
        R_des = desired_rotation(f, yaw)
        thrust = float(np.linalg.norm(f))
        tilt = math.acos(max(-1.0, min(1.0, -f[2] / thrust)))
        return PositionOutput(f, R_des, thrust, e_p, e_v, self.e_int.copy(), tilt, sat_xy, sat_z)
