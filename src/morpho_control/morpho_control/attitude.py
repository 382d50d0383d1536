"""Alpha-aware attitude controller (paper section III-B, eqs. 17-25). Pure numpy.

Equation numbers follow the order of the ``equation`` environments in the paper's .tex:
(18) FC attitude -> body attitude, (19) e_R, (20) its integral, (21) e_W = -omega,
(22) FC rates -> body rates, (23) tau', (24) T, (25) the adaptive gain scaling.

Three laws, selected by name (``CONTROLLERS``):

``adaptive`` (the paper's, default)
    tau_des = diag(k_roll(alpha), k_pitch(alpha), 1) tau' -- eq. (25) with
    :func:`morpho_model.geometry.adaptation_factors` (pitch factor 'consistent').
``fixed``
    tau_des = tau': the same PID without scaling -- what a normal quad would fly.
``allocation`` (beyond the paper)
    tau = J(alpha) J(0)^-1 tau' + omega x J(alpha) omega, allocated to the four rotors with
    the true effectiveness B(alpha) (``rotor_thrusts_n``; needs direct actuator control);
    when it does not fit, a bounded weighted least squares (roll/pitch > thrust > yaw).

Where the printed eqs. (18), (19), (23), (24) are wrong and what is implemented instead:
docs/simulation.md ("Equation numbers and what we changed"). The integral holds its trim at
the mixer's input (enters eq. (23) as ki e_int / k and integrates k e_R, so a fold does not
change its output; ``fixed``: k = 1): docs/paper-notes.md item 19.

Anti-windup (:func:`integrate_attitude_error`): clamped per axis to +/- ``integral_limit_rad_s``,
slower for large errors and fast turns, frozen below 30 % of the weight (ground, free fall).
Inputs must be finite (ValueError otherwise); outputs are then always finite.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear

from morpho_model.geometry import (adaptation_factors, effectiveness_matrix,
                                   inertia_tensor_frd)

from morpho_model.frames import attitude_error, collective_thrust, cross3, fc_to_body_rotation

__all__ = ["CONTROLLERS", "AttitudeGains", "AttitudeOutput", "AttitudeController",
           "attitude_error", "integrate_attitude_error", "collective_thrust",
           "allocate_thrusts", "INTEGRAL_ERROR_FULL_RAD", "INTEGRAL_MIN_FACTOR",
           "INTEGRAL_RATE_FULL_RAD_S"]

CONTROLLERS = ("adaptive", "fixed", "allocation")


@dataclass(frozen=True)
class AttitudeGains:
    """Per-axis (roll, pitch, yaw) gains of eq. (23) at alpha = 0: N m/rad, N m/(rad s), N m s/rad."""

    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    integral_limit_rad_s: float

    @classmethod
    def from_vehicle(cls, vehicle) -> "AttitudeGains":
        g = vehicle.gains
        rp, y = g.attitude_roll_pitch, g.attitude_yaw
        return cls(np.array([rp.kp, rp.kp, y.kp]), np.array([rp.ki, rp.ki, y.ki]),
                   np.array([rp.kd, rp.kd, y.kd]), float(g.integral_limit_attitude_rad_s))


@dataclass(frozen=True)
class AttitudeOutput:
    thrust_n: float                    # collective thrust T >= 0, eq. (24) with the FRD sign
    torque_frd: np.ndarray             # tau_des, body (arms' midline) FRD, N m
    rotor_thrusts_n: np.ndarray | None  # allocation only: the four rotor thrusts (N)
    e_R: np.ndarray                    # geometric attitude error (rad), eq. (19) corrected
    tau_prime: np.ndarray              # eq. (23), before scaling
    gain_factors: tuple                # (k_roll, k_pitch) used (1, 1 for fixed)
    saturated: bool                    # allocation hit a rotor limit


def _finite(name: str, value, shape) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape != shape or not math.isfinite(float(a.sum())):   # a finite sum: all finite
        raise ValueError(f"{name} must be finite with shape {shape}, got {value!r}")
    return a


#: Anti-windup by error size (PX4's rate-controller i-factor, here on the attitude error):
#: an axis integrates its error weighted by max(INTEGRAL_MIN_FACTOR, 1 - (e_R / FULL)^2),
#: so a trim (a small steady error) is integrated fully and a 10 deg step at 20 %: the
#: integral does not wind up during a manoeuvre and overshoot after it. The floor keeps a
#: large *persistent* error (a 30 % motor loss leans the vehicle 0.2 rad off R_des while
#: the position integral is clamped) integrated: without it the P term would hold the trim
#: with that error for ever (measured: 0.34 m steady position error).
INTEGRAL_ERROR_FULL_RAD = 0.1
INTEGRAL_MIN_FACTOR = 0.2
#: ... and by max(INTEGRAL_MIN_FACTOR, 1 - (omega / RATE_FULL)^2) (PX4's rate-controller
#: i-factor on the rate): a trim is an error held while the axis is still, a manoeuvre's
#: error comes with the rotation that removes it. With the trim-sized ki of the vehicle file
#: (kp / ki = 0.73 s) the error weight alone let a 10 deg step wind the integral up (4 %
#: overshoot, 1.05 s to settle within 2 %); with the rate weight: 1.6 %, 0.25 s.
INTEGRAL_RATE_FULL_RAD_S = 0.5


def integrate_attitude_error(e_int: np.ndarray, e_R: np.ndarray, dt: float,
                             limit_rad_s: float, rate_scale=1.0, omega=None) -> np.ndarray:
    """int k e_R dt -- eq. (20), with anti-windup: each axis integrates e_R weighted by
    max(INTEGRAL_MIN_FACTOR, 1 - (e_R / INTEGRAL_ERROR_FULL_RAD)^2), by
    max(INTEGRAL_MIN_FACTOR, 1 - (omega / INTEGRAL_RATE_FULL_RAD_S)^2) when the body rates
    ``omega`` are given, and by ``rate_scale``
    (k of eq. (25) for the integral held at the mixer, see the module docstring), and is clamped
    to +/- ``limit_rad_s``."""
    f = np.maximum(INTEGRAL_MIN_FACTOR, 1.0 - (e_R / INTEGRAL_ERROR_FULL_RAD) ** 2)
    if omega is not None:
        f = f * np.maximum(INTEGRAL_MIN_FACTOR, 1.0 - (omega / INTEGRAL_RATE_FULL_RAD_S) ** 2)
    return np.minimum(np.maximum(e_int + rate_scale * f * e_R * dt, -limit_rad_s), limit_rad_s)


def allocate_thrusts(B: np.ndarray, wrench: np.ndarray, lo: float, hi: float,
                     weights: np.ndarray) -> tuple[np.ndarray, bool]:
    """Rotor thrusts u in [lo, hi] with B u ~= wrench ([T, tau_x, tau_y, tau_z]).

    Exact solve if it fits the bounds; otherwise bounded least squares on the rows scaled
    by ``weights`` (larger = higher priority). Returns (u, saturated).
    """
    u = np.linalg.solve(B, wrench)
    if np.all(u >= lo - 1e-9) and np.all(u <= hi + 1e-9):
        return np.clip(u, lo, hi), False
    W = weights[:, None]
    sol = lsq_linear(W * B, weights * wrench, bounds=(lo, hi), method="bvls")
    return np.clip(sol.x, lo, hi), True


class AttitudeController:
    """Cascade inner loop: FC attitude/rates + alpha + (R_des, f_des) -> (T, tau_des).

    ``mode`` is one of :data:`CONTROLLERS`. ``pitch`` selects the pitch factor of eq. (25)
    ('consistent' or 'paper', see :func:`morpho_model.geometry.adaptation_factors`).
    ``allocation_weights`` are the priorities of [T, roll, pitch, yaw] when the allocation
    saturates (rows are first normalised by the weight and the attainable torques).
    """

    def __init__(self, vehicle, mode: str = "adaptive", gains: AttitudeGains | None = None, *,
                 pitch: str = "consistent", allocation_weights=(3.0, 10.0, 10.0, 1.0)):
        if mode not in CONTROLLERS:
            raise ValueError(f"mode must be one of {CONTROLLERS}, got {mode!r}")
        if pitch not in ("consistent", "paper"):
            raise ValueError(f"pitch must be 'consistent' or 'paper', got {pitch!r}")
        self.vehicle = vehicle
        self.mode = mode
        self.pitch = pitch
        self.gains = gains if gains is not None else AttitudeGains.from_vehicle(vehicle)
        self._weights_priority = np.asarray(allocation_weights, dtype=float)
        self._J0_inv = np.linalg.inv(inertia_tensor_frd(0.0, vehicle))
        self._alpha_cache = None
        self._factors = (1.0, 1.0)
        self._trim = np.ones(3)
        self._k_int = np.ones(3)
        self._B = None
        self._J = None
        self._alloc_weights = None
        self.e_int = np.zeros(3)

    def reset(self) -> None:
        """Forget the attitude integral."""
        self.e_int = np.zeros(3)

    def integral_tau_prime(self) -> np.ndarray:
        """The integral's share of eq. (23)'s tau' at the last update's alpha (N m)."""
        return -self.gains.ki * self._trim * self.e_int

    def _update_alpha(self, alpha: float) -> None:
        if self._alpha_cache is not None and abs(alpha - self._alpha_cache) < 1e-9:
            return
        self._alpha_cache = alpha
        self._Rz = fc_to_body_rotation(alpha)
        if self.mode != "fixed":
            kr, kp = adaptation_factors(alpha, self.vehicle, pitch=self.pitch)
            self._k_int = np.array([float(kr), float(kp), 1.0])  # the integral's rate scale
            self._trim = 1.0 / self._k_int                        # e_int -> its share of tau'
        if self.mode == "adaptive":
            self._factors = (float(kr), float(kp))
        elif self.mode == "allocation":
            v = self.vehicle
            self._B = effectiveness_matrix(alpha, v)
            self._J = inertia_tensor_frd(alpha, v)
            # Row scales: thrust by the weight, torques by what the rotors can give around
            # hover (half the thrust range differential on each rotor).
            span = 0.5 * (v.rotors.thrust_max_n - v.rotors.thrust_min_n)
            torque_scale = np.abs(self._B[1:]).sum(axis=1) * span
            scale = np.concatenate([[v.weight_n], np.maximum(torque_scale, 1e-6)])
            self._alloc_weights = self._weights_priority / scale

    def update(self, dt: float, R_imu, omega_imu_frd, alpha_rad: float, R_des,
               f_des_ned) -> AttitudeOutput:
        """One attitude step (PX4-like 250 Hz in the simulator)."""
        try:
            dt = float(dt)
            alpha = float(alpha_rad)
        except (TypeError, ValueError):
            raise ValueError(f"dt and alpha_rad must be numbers, got {dt!r}, {alpha_rad!r}") from None
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a positive finite number of seconds, got {dt!r}")
        if not math.isfinite(alpha):
            raise ValueError(f"alpha_rad must be finite, got {alpha_rad!r}")
        alpha = min(max(alpha, self.vehicle.fold.alpha_min_rad), self.vehicle.fold.alpha_max_rad)
        R_fc = _finite("R_imu", R_imu, (3, 3))
        w_fc = _finite("omega_imu_frd", omega_imu_frd, (3,))
        Rd = _finite("R_des", R_des, (3, 3))
        f_des = _finite("f_des_ned", f_des_ned, (3,))

        self._update_alpha(alpha)
        Rz = self._Rz                                    # R_body_fc = Rz(alpha/2)
        R = R_fc @ Rz.T                                  # eq. (18), corrected (R_body_from_imu)
        omega = Rz @ w_fc                                # eq. (22) (omega_body_from_imu)
        e_R = attitude_error(R, Rd)                      # eq. (19), corrected
        T = collective_thrust(f_des, R)                  # eq. (24), FRD sign

        g = self.gains
        trim = self._trim
        if T > 0.3 * self.vehicle.weight_n:              # integrate only when flying
            self.e_int = integrate_attitude_error(self.e_int, e_R, dt, g.integral_limit_rad_s,
                                                  rate_scale=self._k_int, omega=omega)
        # eq. (23), e_W = -omega (21), the integral held at the mixer's input (module docstring)
        tau_p = -g.kp * e_R - g.kd * omega - g.ki * trim * self.e_int

        thrusts = None
        saturated = False
        if self.mode == "adaptive":
            kr, kp = self._factors
            tau = np.array([kr * tau_p[0], kp * tau_p[1], tau_p[2]])   # eq. (25)
            factors = self._factors
        elif self.mode == "fixed":
            tau = tau_p
            factors = (1.0, 1.0)
        else:
            J = self._J
            tau = J @ (self._J0_inv @ tau_p) + cross3(omega, J @ omega)
            r = self.vehicle.rotors
            thrusts, saturated = allocate_thrusts(self._B, np.concatenate([[T], tau]),
                                                  r.thrust_min_n, r.thrust_max_n,
                                                  self._alloc_weights)
            factors = (1.0, 1.0)
        return AttitudeOutput(T, tau, thrusts, e_R, tau_p, factors, saturated)
