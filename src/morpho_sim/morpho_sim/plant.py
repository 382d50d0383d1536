"""6-DoF plant of the morphing MorphoCopter(4-2). Pure numpy (hot path in plain floats).

World NED, body FRD with x on the arms' midline (the paper's frames). The state is
integrated with classical RK4 at a fixed step (``rate_hz``, default 1000 Hz); ``step(dt)``
with a longer dt runs several physics steps with the commands held. Deterministic for a
seed (the plant itself has no randomness; its sensors and disturbances are seeded).

The physics (rigid body with a changing shape, C.O.M., rotors, gyroscopic terms, model
mismatch, overlapped propellers, fold, disturbances, faults, ground and walls, the alpha
tables) is described in docs/simulation.md, "Plant".
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from morpho_model.fold_servo import FoldServo
from morpho_model.geometry import (inertia_tensor_frd, rotor_positions_frd,
                                   rotor_thrust_axes_frd, arm_angle_A)

from .disturbances import Drag, total_force_torque, total_wind

__all__ = ["Plant", "PlantState", "overlap_fraction", "world_boxes", "ROTOR_INERTIA_KGM2",
           "ROTOR_SPEED_MAX_RAD_S"]

#: rotor (propeller + motor bell) inertia, estimate: a 4.9 in tri-blade (~6 g, ~6e-6 kg m^2
#: as three thin blades of radius 62 mm) + a 2207 motor's bell (~15 g at 13 mm, ~3e-6)
ROTOR_INERTIA_KGM2 = 9.0e-6
#: rotor speed at thrust_max_n, estimate: 2500 KV on 4S (14.8 V) ~ 3900 rad/s unloaded,
#: about 80 % of it under load
ROTOR_SPEED_MAX_RAD_S = 3100.0

_TABLE_N = 1025
#: tables already built, keyed by the vehicle's repr and the options that shape them
_TABLE_CACHE: dict = {}


def overlap_fraction(distance_m: float, diameter_m: float) -> float:
    """Overlap area of two equal discs (diameter D, centres ``distance_m`` apart) / disc area."""
    r = 0.5 * diameter_m
    d = float(distance_m)
    if d >= 2.0 * r:
        return 0.0
    if d <= 0.0:
        return 1.0
    lens = 2.0 * r * r * math.acos(d / (2.0 * r)) - 0.5 * d * math.sqrt(4.0 * r * r - d * d)
    return lens / (math.pi * r * r)


def world_boxes(world) -> np.ndarray:
    """(n, 2, 3) array of axis-aligned boxes [min_ned, max_ned] from a world description.

    Accepts None, an array-like (n, 2, 3), or an object with ``boxes`` whose items are
    pairs (min, max) or have ``min_ned``/``max_ned`` attributes.
    """
    if world is None:
        return np.zeros((0, 2, 3))
    items = getattr(world, "boxes", world)
    out = []
    for b in items:
        if hasattr(b, "min_ned"):
            lo, hi = b.min_ned, b.max_ned
        else:
            lo, hi = b
        lo = np.asarray(lo, dtype=float)
        hi = np.asarray(hi, dtype=float)
        out.append([np.minimum(lo, hi), np.maximum(lo, hi)])
    arr = np.asarray(out, dtype=float).reshape(-1, 2, 3)
    if not np.all(np.isfinite(arr)):
        raise ValueError("world boxes must be finite")
    return arr


@dataclass(frozen=True)
class PlantState:
    t: float
    pos_ned: np.ndarray           # C.O.M., m
    vel_ned: np.ndarray           # m/s
    quat_xyzw: np.ndarray         # body (arms' midline FRD) -> NED
    omega_frd: np.ndarray         # body rates, rad/s
    alpha_rad: float
    alpha_rate_rad_s: float
    servo_rad: float
    rotor_thrusts_n: np.ndarray   # actual (lagged) thrusts before the overlap loss
    crashed: bool
    on_ground: bool


class Plant:
    """The simulated vehicle. See the module docstring for the physics.

    Parameters: ``vehicle`` (morpho_model Vehicle), ``rate_hz`` physics rate (>= 500 Hz),
    ``seed`` (kept for the sensors built by the closed loop; seeds the wake fluctuation), and options:
    ``linkage`` ('vehicle' | Linkage | None), ``servo_rate_scale``, ``drag`` (Drag or None),
    ``disturbances`` (iterable), ``world`` (boxes, see :func:`world_boxes`),
    ``overlap_lift_loss`` (0..1), ``arm_com_offsets_m``, ``upper_arm_mass_fraction``,
    ``motor_time_constant_s`` (override), ``ground`` (bool), ``crash_speed_mps``,
    ``crash_tilt_rad``, ``faults`` (FaultInjector or None), and the true vehicle's
    differences from the controllers' model: ``mass_scale``, ``inertia_scale``,
    ``motor_constant_scale`` (4 factors on the thrust per command), ``thrust_scale`` (one
    factor on every rotor's thrust per command: a thrust map the stack has wrong, what
    ``morpho calibrate thrust`` measures), ``motor_time_constants_s``
    (None: the vehicle's, or ``motor_time_constant_s``, for all four; else 4 values),
    ``battery`` (None = ideal, or a :class:`morpho_sim.battery.Battery`, copied),
    ``rotor_gyro`` with ``rotor_inertia_kgm2`` and ``rotor_speed_max_rad_s``.
    """

    def __init__(self, vehicle, rate_hz: float = 1000.0, seed: int = 0, *,
                 linkage="vehicle", servo_rate_scale: float = 1.0, drag: Drag | None = Drag(),
                 disturbances=(), world=None, overlap_lift_loss: float = 0.0,
                 arm_com_offsets_m=(0.0, 0.0), upper_arm_mass_fraction: float = 0.35,
                 motor_time_constant_s: float | None = None, ground: bool = True,
                 crash_speed_mps: float = 1.0, crash_tilt_rad: float = math.radians(45.0),
                 faults=None, mass_scale: float = 1.0, inertia_scale: float = 1.0,
                 motor_constant_scale=(1.0, 1.0, 1.0, 1.0), motor_time_constants_s=None,
                 thrust_scale: float = 1.0, battery=None, rotor_gyro: bool = False,
                 rotor_inertia_kgm2: float = ROTOR_INERTIA_KGM2,
                 rotor_speed_max_rad_s: float = ROTOR_SPEED_MAX_RAD_S,
                 wake_thrust_rms: float = 0.0, wake_correlation_s: float = 0.1):
        rate_hz = float(rate_hz)
        if not (math.isfinite(rate_hz) and rate_hz >= 500.0):
            raise ValueError(f"rate_hz must be >= 500 Hz (a fixed physics step), got {rate_hz!r}")
        if not 0.0 <= overlap_lift_loss <= 1.0:
            raise ValueError(f"overlap_lift_loss must be in [0, 1], got {overlap_lift_loss!r}")
        if not 0.0 < upper_arm_mass_fraction < 1.0:
            raise ValueError(f"upper_arm_mass_fraction must be in (0, 1), got {upper_arm_mass_fraction!r}")
        self.vehicle = vehicle
        self.rate_hz = rate_hz
        self.h = 1.0 / rate_hz
        self.seed = int(seed)
        self.drag = drag
        self.disturbances = list(disturbances)
        self.boxes = world_boxes(world)
        self._n_boxes = len(self.boxes)
        self._drag_coeffs = ((drag.linear_n_per_mps, drag.quadratic_n_per_mps2)
                             if drag is not None else (0.0, 0.0))
        self.ground = bool(ground)
        self.crash_speed = float(crash_speed_mps)
        self.crash_tilt = float(crash_tilt_rad)
        for name, v in (("mass_scale", mass_scale), ("inertia_scale", inertia_scale)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"Plant: {name} must be a finite number > 0, got {v!r}")
        self.mass_scale = float(mass_scale)
        self.inertia_scale = float(inertia_scale)
        self.mass = float(vehicle.mass_kg) * self.mass_scale
        self.g = float(vehicle.gravity_mps2)
        r = vehicle.rotors
        self.t_min, self.t_max = float(r.thrust_min_n), float(r.thrust_max_n)
        k = np.asarray(motor_constant_scale, dtype=float).reshape(-1)
        if k.shape != (4,) or not np.all(np.isfinite(k)) or np.any(k <= 0):
            raise ValueError(f"Plant: motor_constant_scale must be 4 finite numbers > 0, "
                             f"got {motor_constant_scale!r}")
        self.motor_constant_scale = k
        ts = thrust_scale
        if isinstance(ts, bool) or not (isinstance(ts, (int, float, np.floating)) and math.isfinite(ts)
                                        and 0.0 < ts <= 3.0):
            raise ValueError(f"Plant: thrust_scale must be a finite number in (0, 3], got {thrust_scale!r}")
        self.thrust_scale = float(ts)
        self.tau_m = float(motor_time_constant_s if motor_time_constant_s is not None
                           else r.time_constant_s)
        if not (math.isfinite(self.tau_m) and self.tau_m > 0):
            raise ValueError(f"motor time constant must be > 0, got {self.tau_m!r}")
        if motor_time_constants_s is None:
            self.tau_rotors = np.full(4, self.tau_m)
        else:
            self.tau_rotors = np.asarray(motor_time_constants_s, dtype=float).reshape(-1)
            if (self.tau_rotors.shape != (4,) or not np.all(np.isfinite(self.tau_rotors))
                    or np.any(self.tau_rotors <= 0)):
                raise ValueError(f"Plant: motor_time_constants_s must be None or 4 finite "
                                 f"numbers > 0 (s), got {motor_time_constants_s!r}")
        # one time constant: the scalar path (bit-identical to the plant before per-rotor lags)
        self._uniform_tau = bool(np.all(self.tau_rotors == self.tau_rotors[0]))
        if self._uniform_tau:
            self.tau_m = float(self.tau_rotors[0])
        self._e_half = math.exp(-0.5 * self.h / self.tau_m)
        self._e_full = math.exp(-self.h / self.tau_m)
        self._e_half_v = np.exp(-0.5 * self.h / self.tau_rotors)
        self._e_full_v = np.exp(-self.h / self.tau_rotors)
        if battery is not None:
            import copy

            from .battery import Battery
            if not isinstance(battery, Battery):
                raise ValueError(f"Plant: battery must be None or a morpho_sim.battery.Battery, "
                                 f"got {battery!r}")
            battery = copy.deepcopy(battery)     # the plant drains its own copy
        self.battery = battery
        self._disc_area = math.pi * (0.5 * float(vehicle.geometry.prop_diameter_m)) ** 2
        self._batt_factor = 1.0
        self._wake_factor = np.ones(4)
        self.rotor_gyro = bool(rotor_gyro)
        j_r, w_max = float(rotor_inertia_kgm2), float(rotor_speed_max_rad_s)
        if not (math.isfinite(j_r) and j_r >= 0 and math.isfinite(w_max) and w_max > 0):
            raise ValueError(f"Plant: rotor_inertia_kgm2 must be >= 0 and rotor_speed_max_rad_s "
                             f"> 0, got {rotor_inertia_kgm2!r}, {rotor_speed_max_rad_s!r}")
        self.rotor_inertia = j_r
        self._k_f = self.t_max / (w_max * w_max)     # thrust per (rad/s)^2 at full voltage
        self.wake_thrust_rms = float(wake_thrust_rms)
        if not (math.isfinite(self.wake_thrust_rms) and 0.0 <= self.wake_thrust_rms < 1.0):
            raise ValueError(f"Plant: wake_thrust_rms must be in [0, 1), got {wake_thrust_rms!r}")
        self._wake = None
        if self.wake_thrust_rms > 0.0:
            from .disturbances import DrydenGust
            tc = float(wake_correlation_s)
            if not (math.isfinite(tc) and tc > 0):
                raise ValueError(f"Plant: wake_correlation_s must be > 0, got {wake_correlation_s!r}")
            # u component of a Dryden field = exponentially correlated, time constant L / V
            self._wake = DrydenGust(sigma_mps=1.0, length_scale_m=tc, airspeed_mps=1.0,
                                    seed=[int(seed), 5150], dt_s=min(0.005, tc / 10.0))
        self.fold = FoldServo(vehicle, linkage, rate_scale=servo_rate_scale)
        self.overlap_lift_loss = float(overlap_lift_loss)
        i = vehicle.inertia
        self._dI = ((i.I_lx + i.I_ly) - (i.I_ux + i.I_uy)) * self.inertia_scale
        self._com_offsets = tuple(float(x) for x in arm_com_offsets_m)
        self._mu = float(upper_arm_mass_fraction)
        self._build_tables()
        self.faults = faults
        if faults is not None and getattr(faults, "has_wind", False):
            self.disturbances.append(faults)
        self.motor_health = np.ones(4)
        self._update_gain()
        self.fold_stuck = False
        self._servo_rate_nominal = self.fold.servo_rate_rad_s
        self._fault_state = None
        self.reset()

    def _update_gain(self) -> None:
        """Thrust per command of each rotor: fault health x motor constant x thrust scale x
        battery sag (x the lower rotors' wake fluctuation)."""
        # x 1.0 is exact in IEEE arithmetic: the default thrust_scale leaves the plant bit-identical
        self._gain = self.motor_health * self.motor_constant_scale * self.thrust_scale * self._batt_factor
        if self._wake is not None:
            self._gain = self._gain * self._wake_factor

    def _wake_step(self) -> None:
        g = self.vehicle.geometry
        d = 2.0 * g.arm_length_m * math.sin(float(arm_angle_A(self.fold.alpha_rad)))
        ov = overlap_fraction(d, g.prop_diameter_m)
        n = self._wake.gust_uvw(self.t)
        f = np.ones(4)
        f[2:] = 1.0 + self.wake_thrust_rms * ov * n[:2]
        self._wake_factor = f
        self._update_gain()
        self.rotor_cmd = self._cmd_ok * self._gain
        self._wc = None

    # -- alpha tables ------------------------------------------------------------------
    def com_offset_frd(self, alpha_rad: float) -> np.ndarray:
        """System C.O.M. relative to the joint pivot, body FRD (m)."""
        o_u, o_l = self._com_offsets
        A = float(arm_angle_A(alpha_rad))
        c, s = math.cos(A), math.sin(A)
        return np.array([self._mu * o_u * c + (1 - self._mu) * o_l * c,
                         self._mu * o_u * s - (1 - self._mu) * o_l * s, 0.0])

    def lift_factors(self, alpha_rad: float) -> np.ndarray:
        """Per-rotor thrust multipliers (overlap loss on the lower-arm rotors 2, 3)."""
        f = np.ones(4)
        if self.overlap_lift_loss > 0.0:
            g = self.vehicle.geometry
            d = 2.0 * g.arm_length_m * math.sin(float(arm_angle_A(alpha_rad)))
            f[2:] = 1.0 - self.overlap_lift_loss * overlap_fraction(d, g.prop_diameter_m)
        return f

    def wrench_matrix(self, alpha_rad: float) -> np.ndarray:
        """6x4: rotor thrusts (N) -> [force_frd (N), moment about the C.O.M. (N m)], exact."""
        v = self.vehicle
        rc = self.com_offset_frd(alpha_rad)
        r = rotor_positions_frd(alpha_rad, v) - rc
        a = rotor_thrust_axes_frd(alpha_rad, v)
        s = np.asarray(v.rotors.spin, dtype=float)
        km = v.rotors.moment_coefficient_m
        moments = np.cross(r, a) - (s * km)[:, None] * a
        return np.vstack([a.T, moments.T]) * self.lift_factors(alpha_rad)[None, :]

    def inertia_frd(self, alpha_rad: float) -> np.ndarray:
        """Inertia about the C.O.M., body FRD (parallel-axis shift from the pivot)."""
        rc = self.com_offset_frd(alpha_rad)
        J = inertia_tensor_frd(alpha_rad, self.vehicle) * self.inertia_scale
        return J - self.mass * (float(rc @ rc) * np.eye(3) - np.outer(rc, rc))

    def _build_tables(self) -> None:
        lo, hi = self.vehicle.fold.alpha_min_rad, self.vehicle.fold.alpha_max_rad
        self._a_lo, self._a_hi = lo, hi
        self._a_step = (hi - lo) / (_TABLE_N - 1)
        key = (repr(self.vehicle), self.overlap_lift_loss, self._com_offsets, self._mu,
               self.mass_scale, self.inertia_scale)
        if key not in _TABLE_CACHE:
            grid = np.linspace(lo, hi, _TABLE_N)
            _TABLE_CACHE[key] = (
                np.stack([self.wrench_matrix(a) for a in grid]),
                np.stack([np.linalg.inv(self.inertia_frd(a)) for a in grid]),
                np.stack([self.com_offset_frd(a) for a in grid]),
                np.stack([rotor_thrust_axes_frd(a, self.vehicle) for a in grid]))
            if len(_TABLE_CACHE) > 32:
                _TABLE_CACHE.pop(next(iter(_TABLE_CACHE)))
        self._W_tab, self._Jinv_tab, self._rc_tab, self._ax_tab = _TABLE_CACHE[key]
        self._alpha_cached = None

    def _tables_at(self, alpha: float):
        if alpha == self._alpha_cached:
            return
        x = (min(max(alpha, self._a_lo), self._a_hi) - self._a_lo) / self._a_step
        k = min(int(x), _TABLE_N - 2)
        f = x - k
        self._W = self._W_tab[k] + f * (self._W_tab[k + 1] - self._W_tab[k])
        Jinv = self._Jinv_tab[k] + f * (self._Jinv_tab[k + 1] - self._Jinv_tab[k])
        self._Jinv_f = Jinv.ravel().tolist()
        self._rc = self._rc_tab[k] + f * (self._rc_tab[k + 1] - self._rc_tab[k])
        self._alpha_cached = alpha

    # -- state -------------------------------------------------------------------------
    def reset(self, pos_ned=(0.0, 0.0, -1.2), yaw_rad: float = 0.0, alpha_rad: float = 0.0, *,
              vel_ned=(0.0, 0.0, 0.0), quat_xyzw=None, omega_frd=(0.0, 0.0, 0.0),
              rotor_thrusts_n=None, t: float = 0.0) -> None:
        """Place the vehicle. Default rotor thrusts: the hover split at alpha (if airborne)."""
        p = np.asarray(pos_ned, dtype=float)
        v = np.asarray(vel_ned, dtype=float)
        w = np.asarray(omega_frd, dtype=float)
        if quat_xyzw is None:
            q = np.array([0.0, 0.0, math.sin(0.5 * yaw_rad), math.cos(0.5 * yaw_rad)])
        else:
            q = np.asarray(quat_xyzw, dtype=float)
            q = q / np.linalg.norm(q)
        for name, arr, n in (("pos_ned", p, 3), ("vel_ned", v, 3), ("omega_frd", w, 3), ("quat", q, 4)):
            if arr.shape != (n,) or not np.all(np.isfinite(arr)):
                raise ValueError(f"reset: {name} must be {n} finite numbers, got {arr!r}")
        self.fold.reset(alpha_rad)
        alpha = self.fold.alpha_rad
        self._tables_at(alpha)
        if rotor_thrusts_n is None:
            rotor_thrusts_n = self.hover_thrusts(alpha) if p[2] < 0.0 else np.full(4, self.t_min)
        self.thrusts = np.clip(np.asarray(rotor_thrusts_n, dtype=float), self.t_min, self.t_max)
        self._cmd_ok = self.thrusts.copy()        # command of healthy motors (before faults)
        if self.battery is not None:
            self.battery.reset()
            self._batt_factor = 1.0
        self._update_gain()
        self.rotor_cmd = self._cmd_ok * self._gain
        self._wc = None
        self._fault_state = None
        J = np.linalg.inv(np.asarray(self._Jinv_f).reshape(3, 3))
        hvec = J @ w
        self.t = float(t)
        self.y = [*p.tolist(), *v.tolist(), *q.tolist(), *hvec.tolist()]
        self.h_int = 0.0
        self.crashed = False
        self.crash_reason = ""
        self.on_ground = bool(self.ground and p[2] >= 0.0)
        self.max_impact_speed = 0.0
        self.last_impact_speed = 0.0
        self._contact_dv_ned = None            # velocity the ground took away since the last read
        self._sf_read_t = self.t

    def hover_thrusts(self, alpha_rad: float | None = None) -> np.ndarray:
        """Rotor thrusts that hold the weight with zero moment at alpha (this plant's wrench)."""
        a = self.fold.alpha_rad if alpha_rad is None else float(alpha_rad)
        W = self.wrench_matrix(a)
        # rows: -force_z (up) and the three moments
        B = np.vstack([-W[2], W[3:]])
        return np.linalg.solve(B, np.array([self.mass * self.g, 0.0, 0.0, 0.0]))

    @property
    def R(self) -> np.ndarray:
        """Body (midline FRD) -> NED rotation."""
        qx, qy, qz, qw = self.y[6:10]
        return np.array([
            [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
            [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
            [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)]])

    @property
    def R_fc(self) -> np.ndarray:
        """Flight controller (IMU, lower arm) FRD -> NED: R_body Rz(alpha/2)."""
        a = 0.5 * self.fold.alpha_rad
        c, s = math.cos(a), math.sin(a)
        return self.R @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    @property
    def omega_frd(self) -> np.ndarray:
        self._tables_at(self.fold.alpha_rad)
        Ji = np.asarray(self._Jinv_f).reshape(3, 3)
        hv = np.array(self.y[10:13])
        hv[2] -= self.h_int
        return Ji @ hv

    @property
    def omega_fc(self) -> np.ndarray:
        """Body rates expressed in the flight-controller frame (what its gyro sees)."""
        a = 0.5 * self.fold.alpha_rad
        c, s = math.cos(a), math.sin(a)
        w = self.omega_frd
        return np.array([c * w[0] + s * w[1], -s * w[0] + c * w[1], w[2]])

    @property
    def angular_momentum_ned(self) -> np.ndarray:
        """Total angular momentum about the C.O.M. in the world frame (kg m^2/s)."""
        return self.R @ np.array(self.y[10:13])

    @property
    def pivot_pos_ned(self) -> np.ndarray:
        self._tables_at(self.fold.alpha_rad)
        return np.array(self.y[0:3]) - self.R @ self._rc

    @property
    def state(self) -> PlantState:
        y = self.y
        return PlantState(self.t, np.array(y[0:3]), np.array(y[3:6]), np.array(y[6:10]),
                          self.omega_frd, self.fold.alpha_rad, self.fold.alpha_rate_rad_s,
                          self.fold.servo_rad, self.thrusts.copy(), self.crashed, self.on_ground)

    def specific_force_frd(self) -> np.ndarray:
        """What an accelerometer at the C.O.M. reads: (total non-gravity force) / m, body FRD."""
        self._tables_at(self.fold.alpha_rad)
        f_body = self._W[:3] @ self.thrusts
        R = self.R
        v = np.array(self.y[3:6])
        F_ext = np.zeros(3)
        if self.drag is not None:
            F_ext += self.drag.force_ned(v, total_wind(self.disturbances, self.t, self.y[0:3]))
        F_ext += total_force_torque(self.disturbances, self.t, self.y[0:3], R)[0]
        if self.on_ground:      # resting on the ground: the contact force holds the weight
            f = R.T @ np.array([0.0, 0.0, -self.g])
        else:
            f = (f_body + R.T @ F_ext) / self.mass
        if self._contact_dv_ned is not None:   # a touchdown since the last read: its impulse / interval
            f = f + R.T @ (self._contact_dv_ned / max(self.t - self._sf_read_t, 1e-6))
            self._contact_dv_ned = None
        self._sf_read_t = self.t
        return f

    def imu_sample(self, imu=None):
        """One sample of the flight controller's IMU (attitude estimate, gyro, accel in the
        FC frame, with noise and bias); ``imu`` defaults to a :class:`morpho_sim.sensors.Imu`
        seeded from this plant's seed."""
        if imu is None:
            if getattr(self, "imu", None) is None:
                from .sensors import Imu

                self.imu = Imu(seed=self.seed)
            imu = self.imu
        return imu.sample(self.t, self.R_fc, self.omega_fc, self.specific_force_fc())

    def specific_force_fc(self) -> np.ndarray:
        a = 0.5 * self.fold.alpha_rad
        c, s = math.cos(a), math.sin(a)
        f = self.specific_force_frd()
        return np.array([c * f[0] + s * f[1], -s * f[0] + c * f[1], f[2]])

    # -- dynamics ----------------------------------------------------------------------
    def _rhs(self, y, w, fext, text, wind, lin, quad, h_int):
        """Time derivative of the 13-state (pos, vel, quat xyzw, body angular momentum);
        ``w`` is the rotors' body wrench at the stage's time."""
        _, _, _, vx, vy, vz, qx, qy, qz, qw, hx, hy, hz = y
        fbx, fby, fbz = w[0], w[1], w[2]
        mx = w[3] + text[0]
        my = w[4] + text[1]
        mz = w[5] + text[2]
        # rotation body -> world
        r00 = 1 - 2 * (qy * qy + qz * qz)
        r01 = 2 * (qx * qy - qz * qw)
        r02 = 2 * (qx * qz + qy * qw)
        r10 = 2 * (qx * qy + qz * qw)
        r11 = 1 - 2 * (qx * qx + qz * qz)
        r12 = 2 * (qy * qz - qx * qw)
        r20 = 2 * (qx * qz - qy * qw)
        r21 = 2 * (qy * qz + qx * qw)
        r22 = 1 - 2 * (qx * qx + qy * qy)
        fx = r00 * fbx + r01 * fby + r02 * fbz + fext[0]
        fy = r10 * fbx + r11 * fby + r12 * fbz + fext[1]
        fz = r20 * fbx + r21 * fby + r22 * fbz + fext[2]
        if lin or quad:
            ux, uy, uz = vx - wind[0], vy - wind[1], vz - wind[2]
            k = lin + quad * math.sqrt(ux * ux + uy * uy + uz * uz)
            fx -= k * ux
            fy -= k * uy
            fz -= k * uz
        m = self.mass
        ax, ay, az = fx / m, fy / m, fz / m + self.g
        J = self._Jinv_f
        hz_rigid = hz - h_int
        wx = J[0] * hx + J[1] * hy + J[2] * hz_rigid
        wy = J[3] * hx + J[4] * hy + J[5] * hz_rigid
        wz = J[6] * hx + J[7] * hy + J[8] * hz_rigid
        return (vx, vy, vz, ax, ay, az,
                0.5 * (qw * wx + qy * wz - qz * wy),
                0.5 * (qw * wy + qz * wx - qx * wz),
                0.5 * (qw * wz + qx * wy - qy * wx),
                -0.5 * (qx * wx + qy * wy + qz * wz),
                mx - (wy * hz - wz * hy),
                my - (wz * hx - wx * hz),
                mz - (wx * hy - wy * hx))

    def _apply_faults(self) -> None:
        st = self.faults.state(self.t)
        if st is self._fault_state:
            return
        self._fault_state = st
        self.motor_health = np.asarray(st.motor_health, dtype=float)
        self._update_gain()
        self.rotor_cmd = self._cmd_ok * self._gain
        self._wc = None
        self.fold_stuck = bool(st.fold_stuck)
        self.fold.servo_rate_rad_s = self._servo_rate_nominal * st.fold_rate_scale

    def _physics_step(self) -> None:
        h = self.h
        if self.faults is not None:
            self._apply_faults()
        if self._wake is not None:
            self._wake_step()
        # fold: kinematic, rate limited; the wrench/inertia use the mid-step alpha
        a0 = self.fold.alpha_rad
        if self.fold_stuck:
            a1 = a0
            self.fold.alpha_rate_rad_s = 0.0
        else:
            a1 = self.fold.step(h)
        self.h_int = 0.5 * self.fold.alpha_rate_rad_s * self._dI
        a_mid = 0.5 * (a0 + a1)
        if a_mid != self._alpha_cached or self._wc is None:
            self._tables_at(a_mid)
            W = self._W
            self._wc = (W @ self.rotor_cmd).tolist()
            self._wt = (W @ self.thrusts).tolist()
        # body wrench(s) = wc + (w0 - wc) exp(-s / tau_m): the exact first-order motor response
        wc = self._wc
        if self._uniform_tau:
            dw = [a - b for a, b in zip(self._wt, wc)]
            eh, ef = self._e_half, self._e_full
            w1 = [a + b * 1.0 for a, b in zip(wc, dw)]
            wh = [a + b * eh for a, b in zip(wc, dw)]
            wf = [a + b * ef for a, b in zip(wc, dw)]
        else:     # per-rotor lags: the thrusts at each stage time, through W
            d_thr = self.thrusts - self.rotor_cmd
            W = self._W
            w1 = self._wt
            wh = (W @ (self.rotor_cmd + d_thr * self._e_half_v)).tolist()
            wf = (W @ (self.rotor_cmd + d_thr * self._e_full_v)).tolist()
        y = self.y
        if self.disturbances:
            pos = y[0:3]
            R = self.R
            fext, text = total_force_torque(self.disturbances, self.t, pos, R)
            fext, text = fext.tolist(), text.tolist()
            wind = total_wind(self.disturbances, self.t, pos).tolist()
        else:
            fext = text = wind = (0.0, 0.0, 0.0)
        if self.rotor_gyro:
            g = self.rotor_gyro_torque_frd()
            text = [a + b for a, b in zip(text, g)]
        lin, quad = self._drag_coeffs
        hi = self.h_int
        rhs = self._rhs
        hh = 0.5 * h
        k1 = rhs(y, w1, fext, text, wind, lin, quad, hi)
        y2 = [a + hh * b for a, b in zip(y, k1)]
        k2 = rhs(y2, wh, fext, text, wind, lin, quad, hi)
        y3 = [a + hh * b for a, b in zip(y, k2)]
        k3 = rhs(y3, wh, fext, text, wind, lin, quad, hi)
        y4 = [a + h * b for a, b in zip(y, k3)]
        k4 = rhs(y4, wf, fext, text, wind, lin, quad, hi)
        h6 = h / 6.0
        y = [a + h6 * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(y, k1, k2, k3, k4)]
        n = math.sqrt(y[6] * y[6] + y[7] * y[7] + y[8] * y[8] + y[9] * y[9])
        y[6] /= n
        y[7] /= n
        y[8] /= n
        y[9] /= n
        self.y = y
        if self._uniform_tau:
            ef = self._e_full
            self._wt = [c + d * ef for c, d in zip(wc, dw)]
            self.thrusts = self.rotor_cmd + (self.thrusts - self.rotor_cmd) * ef
        else:
            self.thrusts = self.rotor_cmd + (self.thrusts - self.rotor_cmd) * self._e_full_v
            self._wt = wf
        self.t += h
        if self.battery is not None:
            self._battery_step(h)
        if self.ground and (y[2] >= 0.0 or self.on_ground):
            self._ground_contact()
        if self._n_boxes and not self.crashed:
            self._check_world()

    def _battery_step(self, h: float) -> None:
        """Drain the pack for one step; a changed sag rescales every rotor's command."""
        f = self.battery.draw(self.thrusts.tolist(), self._disc_area, h)
        if f != self._batt_factor:
            self._batt_factor = f
            self._update_gain()
            self.rotor_cmd = self._cmd_ok * self._gain
            self._wc = None

    def rotor_gyro_torque_frd(self) -> np.ndarray:
        """Reaction of the rotors' angular momentum on the body (a 3-tuple, N m, FRD, C.O.M.):
        -sum_i (omega x h_i + s_i J_r Omega_i (da_i/dalpha) alpha_dot), h_i = s_i J_r Omega_i a_i.

        Euler's law for the body plus spinning rotors (the rotors' momentum turns with the
        body and with the folding arms); the rotors' spin-up torque is left out."""
        alpha = self.fold.alpha_rad
        if getattr(self, "_gyro_alpha", None) != alpha:     # axes and their alpha slope, cached
            x = (min(max(alpha, self._a_lo), self._a_hi) - self._a_lo) / self._a_step
            k = min(int(x), _TABLE_N - 2)
            f = x - k
            d = self._ax_tab[k + 1] - self._ax_tab[k]
            self._gyro_ax = self._ax_tab[k] + f * d
            self._gyro_dax = d / self._a_step
            self._gyro_alpha = alpha
            self._gyro_sJ = np.asarray(self.vehicle.rotors.spin, dtype=float) * self.rotor_inertia
        sJW = self._gyro_sJ * np.sqrt(np.maximum(self.thrusts, 0.0) / self._k_f)
        hx, hy, hz = (sJW @ self._gyro_ax).tolist()
        dx, dy, dz = ((sJW @ self._gyro_dax) * self.fold.alpha_rate_rad_s).tolist()
        # body rates from the current tables (omega_frd would re-point them at another alpha)
        J = self._Jinv_f
        y = self.y
        bx, by, bz = y[10], y[11], y[12] - self.h_int
        wx = J[0] * bx + J[1] * by + J[2] * bz
        wy = J[3] * bx + J[4] * by + J[5] * bz
        wz = J[6] * bx + J[7] * by + J[8] * bz
        return (-(wy * hz - wz * hy) - dx, -(wz * hx - wx * hz) - dy, -(wx * hy - wy * hx) - dz)

    def _ground_contact(self) -> None:
        y = self.y
        if y[2] < 0.0:
            self.on_ground = False
            return
        speed = math.sqrt(y[3] * y[3] + y[4] * y[4] + y[5] * y[5])
        if not self.on_ground:
            self.last_impact_speed = speed
            self.max_impact_speed = max(self.max_impact_speed, speed)
            R = self.R
            tilt = math.acos(max(-1.0, min(1.0, R[2, 2])))
            if speed > self.crash_speed or tilt > self.crash_tilt:
                self.crashed = True
                self.crash_reason = (f"ground impact at {speed:.2f} m/s, tilt "
                                     f"{math.degrees(tilt):.0f} deg")
        if not self.on_ground:      # the impact (resting contact is the weight branch of specific_force_frd)
            dv = -np.array([y[3], y[4], max(y[5], 0.0)])
            self._contact_dv_ned = dv if self._contact_dv_ned is None else self._contact_dv_ned + dv
        self.on_ground = True
        # unilateral contact: no penetration, no sliding, no spinning
        y[2] = 0.0
        y[3] = y[4] = 0.0
        if y[5] > 0.0:
            y[5] = 0.0
        y[10] = y[11] = 0.0
        y[12] = self.h_int

    def rotor_hubs_ned(self) -> np.ndarray:
        """World positions (4x3) of the rotor hubs."""
        self._tables_at(self.fold.alpha_rad)
        r = rotor_positions_frd(self.fold.alpha_rad, self.vehicle) - self._rc
        return np.array(self.y[0:3]) + r @ self.R.T

    def clearance_m(self) -> float:
        """Smallest horizontal gap between a rotor's envelope disc and a world box it overlaps
        in height (m, negative = contact); +inf without a world."""
        if not len(self.boxes):
            return math.inf
        hubs = self.rotor_hubs_ned()
        radius = 0.5 * self.vehicle.geometry.footprint_diameter_m
        lo, hi = self.boxes[:, 0, :], self.boxes[:, 1, :]
        best = math.inf
        for p in hubs:
            dz_ok = (p[2] >= lo[:, 2] - 0.01) & (p[2] <= hi[:, 2] + 0.01)
            if not np.any(dz_ok):
                continue
            dx = np.maximum(0.0, np.maximum(lo[dz_ok, 0] - p[0], p[0] - hi[dz_ok, 0]))
            dy = np.maximum(0.0, np.maximum(lo[dz_ok, 1] - p[1], p[1] - hi[dz_ok, 1]))
            best = min(best, float(np.min(np.hypot(dx, dy))) - radius)
        return best

    def _check_world(self) -> None:
        c = self.clearance_m()
        if c < 0.0:
            self.crashed = True
            self.crash_reason = f"collision with the world (rotor disc {-c * 1000:.0f} mm into a box)"

    def step(self, rotor_cmd_n, alpha_cmd_rad=None, dt: float | None = None, *,
             servo_cmd_rad: float | None = None) -> None:
        """Advance by ``dt`` (default one physics step) holding the commands.

        ``rotor_cmd_n``: four rotor thrust commands (N, PX4 order), clipped to the motor
        range; non-finite entries are treated as the minimum thrust (a motor that gets no
        valid command idles). ``alpha_cmd_rad``: fold command (None = keep the last);
        ``servo_cmd_rad``: servo angle command instead. ``dt`` is rounded to a whole number
        of physics steps (at least one). A crashed plant does not move.
        """
        self.set_command(rotor_cmd_n, alpha_cmd_rad, servo_cmd_rad=servo_cmd_rad)
        n = 1 if dt is None else max(1, int(round(float(dt) * self.rate_hz)))
        self.advance(n)

    def set_command(self, rotor_cmd_n, alpha_cmd_rad=None, *, servo_cmd_rad=None) -> None:
        """Set the commands held by the following physics steps (see :meth:`step`)."""
        cmd = np.asarray(rotor_cmd_n, dtype=float).reshape(-1)
        if cmd.shape != (4,):
            raise ValueError(f"rotor_cmd_n must have 4 entries, got {rotor_cmd_n!r}")
        cmd = np.where(np.isfinite(cmd), cmd, self.t_min)
        self._cmd_ok = np.clip(cmd, self.t_min, self.t_max)
        self.rotor_cmd = self._cmd_ok * self._gain
        self._wc = None
        if servo_cmd_rad is not None:
            self.fold.command_servo(servo_cmd_rad)
        elif alpha_cmd_rad is not None:
            self.fold.command_alpha(alpha_cmd_rad)

    def advance(self, n_steps: int = 1) -> None:
        """Run ``n_steps`` physics steps with the current commands (stops on a crash)."""
        for _ in range(int(n_steps)):
            if self.crashed:
                break
            self._physics_step()
