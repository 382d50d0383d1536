"""Numbers the bridge puts into MAVLink setpoints: controls, attitude targets, odometry.

Pure numpy (no rclpy, no pymavlink). Frames: world NED, body FRD on the arms' midline; the
flight controller (FC) frame is the body frame yawed by +alpha/2 (it sits on the lower arm).
Conversions between the two are :mod:`morpho_model.frames` (paper eq. (18) corrected and
eq. (22); equation numbers count the ``equation`` environments of the paper's .tex).

``actuator_control`` (SET_ACTUATOR_CONTROL_TARGET, group 0)
    PX4's legacy mixer turns controls into motor outputs with the *fixed* alpha = 0 quad-X
    geometry. The scaling is the exact inverse of that unsaturated mix at alpha = 0
    (:meth:`morpho_model.px4_mixer.Px4Mixer.normalize`): thrust T (N) and body torque tau
    (N m) -> [roll, pitch, yaw] in [-1, 1] and throttle in [0, 1]. The torque is *not*
    rotated into the FC frame: the mixer's roll/pitch/yaw are motor patterns (right vs left
    motors, front vs rear, spin pairs), and those patterns act about the *body* axes at any
    alpha with the effectiveness of eq. (6)-(7); the paper's eq. (25) gain scaling
    compensates exactly that, so the wrench on /morpho/wrench/setpoint goes through as is.

Thrust calibration (``rotors.thrust_scale`` = k, measured by ``morpho calibrate thrust``)
    PX4's output u gives the real rotor k (T_min + u (T_max - T_min)): thrust *and* torque
    per unit control are k times the model's. So the wrench is divided by k before the
    inverse mix; k = 1 (no calibration) skips the division and leaves every control as
    before, bit for bit. The simulated PX4 and the plant never read k (it describes the
    real motors, which the simulator models by its own ``thrust_scale`` mismatch).

``attitude`` and ``attitude_rates`` (SET_ATTITUDE_TARGET)
    PX4 runs its own attitude/rate loops on its IMU, i.e. in the FC frame, so the quaternion
    is R_des expressed for the FC (R_des Rz(alpha/2)) and body rates are rotated by
    Rz(alpha/2)^T. Thrust: T from eq. (24) (T = f_des . (-z_b), z_b from the current
    attitude), normalised with the same throttle map as above.
"""
from __future__ import annotations

import math

import numpy as np

from morpho_model.frames import (R_body_from_imu, R_imu_from_body, R_to_quat_xyzw, attitude_error,
                                 collective_thrust, fc_to_body_rotation, omega_imu_from_body,
                                 quat_xyzw_to_R)
from morpho_model.px4_mixer import Px4Mixer
from morpho_model.geometry import effectiveness_matrix

__all__ = ["ActuatorScaling", "attitude_target", "rates_target", "RatePGains",
           "RateLimiter", "odometry_fc", "urt21", "quat_wxyz"]


def quat_wxyz(R: np.ndarray) -> list[float]:
    """MAVLink quaternion order (w, x, y, z) of a rotation matrix."""
    x, y, z, w = R_to_quat_xyzw(R)
    return [float(w), float(x), float(y), float(z)]


class ActuatorScaling:
    """Wrench <-> PX4 group-0 controls with the vehicle's thrust limits and alpha = 0 geometry,
    corrected by the vehicle's thrust calibration ``rotors.thrust_scale`` (module docstring)."""

    def __init__(self, vehicle):
        self.vehicle = vehicle
        self.mixer = Px4Mixer(vehicle)
        self._B0 = effectiveness_matrix(0.0, vehicle)
        self._scale = np.array([vehicle.weight_n, 0.1, 0.1, 0.1])
        self.thrust_scale = float(getattr(vehicle.rotors, "thrust_scale", 1.0))
        if not (math.isfinite(self.thrust_scale) and self.thrust_scale > 0.0):
            raise ValueError(f"rotors.thrust_scale must be a finite number > 0, got {self.thrust_scale!r}")

    def _model_wrench(self, thrust_n: float, torque_frd) -> tuple[float, np.ndarray]:
        """The wrench the *model* motors must make for the real ones to make (T, tau)."""
        tq = np.asarray(torque_frd, dtype=float)
        k = self.thrust_scale
        if k == 1.0:                     # uncalibrated: untouched, bit-identical to before
            return float(thrust_n), tq
        return float(thrust_n) / k, tq / k

    def controls(self, thrust_n: float, torque_frd) -> tuple[np.ndarray, bool]:
        """([roll, pitch, yaw, throttle], saturated) for T (N, >= 0) and tau_frd (N m).

        ``saturated`` is True when PX4 could not produce the wrench at alpha = 0 (a control
        was clipped or the mixer had to desaturate). ValueError on non-finite input.
        """
        T_m, tau_m = self._model_wrench(thrust_n, torque_frd)
        c = self.mixer.normalize(T_m, tau_m)
        want = np.array([T_m, *tau_m.reshape(-1)])
        got = self._B0 @ self.mixer.mix(c)
        saturated = bool(np.any(np.abs(got - want) > 1e-6 * self._scale))
        return c, saturated

    def throttle(self, thrust_n: float) -> float:
        """Throttle in [0, 1] giving collective thrust T with zero torque (PX4's thrust channel)."""
        T_m = self._model_wrench(max(0.0, float(thrust_n)), np.zeros(3))[0]
        return float(self.mixer.normalize(T_m, np.zeros(3))[3])

    @property
    def hover_throttle(self) -> float:
        """Throttle that holds the weight at alpha = 0: PX4's MPC_THR_HOVER for this vehicle
        (the calibrated one when ``rotors.thrust_scale`` is set)."""
        if self.thrust_scale == 1.0:
            return self.mixer.hover_throttle
        return self.throttle(self.vehicle.weight_n)


def attitude_target(R_des_body: np.ndarray, f_des_over_m_ned, R_fc_now: np.ndarray,
                    alpha_rad: float, scaling: ActuatorScaling) -> tuple[list[float], float]:
    """SET_ATTITUDE_TARGET quaternion (w, x, y, z, FC frame) and thrust in [0, 1].

    q: R_des_fc = R_des Rz(alpha/2) (inverse of eq. (18), corrected). Thrust: eq. (24),
    T = m f_des/m . (-z_b) with z_b of the current attitude (the FC's z axis is the body's:
    the two frames differ by a yaw), normalised by :meth:`ActuatorScaling.throttle`.
    """
    R_des_fc = R_imu_from_body(np.asarray(R_des_body, dtype=float), alpha_rad)
    f_des = scaling.vehicle.mass_kg * np.asarray(f_des_over_m_ned, dtype=float)
    T = collective_thrust(f_des, R_body_from_imu(np.asarray(R_fc_now, dtype=float), alpha_rad))
    return quat_wxyz(R_des_fc), scaling.throttle(T)


class RatePGains:
    """P law of the ``attitude_rates`` mode: omega_des = -kp e_R, clipped per axis.

    Defaults are PX4's multicopter defaults (MC_ROLL_P = MC_PITCH_P = 6.5, MC_YAW_P = 2.8 1/s;
    MC_ROLLRATE_MAX = MC_PITCHRATE_MAX = 220 deg/s, MC_YAWRATE_MAX = 200 deg/s), i.e. the
    attitude loop PX4 would have run in the ``attitude`` mode, moved into the bridge.
    """

    def __init__(self, kp_roll_pitch: float = 6.5, kp_yaw: float = 2.8,
                 max_rate_roll_pitch_rad_s: float = math.radians(220.0),
                 max_rate_yaw_rad_s: float = math.radians(200.0)):
        self.kp = np.array([kp_roll_pitch, kp_roll_pitch, kp_yaw], dtype=float)
        self.max_rate = np.array([max_rate_roll_pitch_rad_s, max_rate_roll_pitch_rad_s,
                                  max_rate_yaw_rad_s], dtype=float)
        if not (np.all(self.kp > 0) and np.all(self.max_rate > 0)):
            raise ValueError("rate P gains and rate limits must be positive")


def rates_target(R_des_body: np.ndarray, f_des_over_m_ned, R_fc_now: np.ndarray, alpha_rad: float,
                 scaling: ActuatorScaling, gains: RatePGains) -> tuple[list[float], float]:
    """SET_ATTITUDE_TARGET body rates (FC frame, rad/s) and thrust in [0, 1].

    omega_des_body = clip(-kp e_R), e_R = 1/2 vee(R_des^T R - R^T R_des) (eq. (19) corrected,
    :func:`morpho_model.frames.attitude_error`), with R the current body attitude from
    the FC attitude (eq. (18) corrected); then omega_fc = Rz(alpha/2)^T omega_body (inverse of
    eq. (22)). Thrust as in :func:`attitude_target` (eq. (24)).
    """
    R_body = R_body_from_imu(np.asarray(R_fc_now, dtype=float), alpha_rad)
    e_R = attitude_error(R_body, np.asarray(R_des_body, dtype=float))
    omega_body = np.clip(-gains.kp * e_R, -gains.max_rate, gains.max_rate)
    omega_fc = omega_imu_from_body(omega_body, alpha_rad)
    f_des = scaling.vehicle.mass_kg * np.asarray(f_des_over_m_ned, dtype=float)
    return [float(v) for v in omega_fc], scaling.throttle(collective_thrust(f_des, R_body))


class RateLimiter:
    """First value passes; afterwards the output moves toward the input at most ``rate`` per second."""

    def __init__(self, rate_per_s: float):
        if not rate_per_s > 0:
            raise ValueError("rate limit must be positive")
        self.rate = float(rate_per_s)
        self.value: float | None = None
        self._t: float | None = None

    def reset(self, value: float, t: float) -> None:
        self.value, self._t = float(value), float(t)

    def update(self, target: float, t: float) -> float:
        if self.value is None:
            self.reset(target, t)
            return self.value
        dt = max(0.0, float(t) - self._t)
        self._t = float(t)
        step = self.rate * dt
        self.value += min(step, max(-step, float(target) - self.value))
        return self.value


def urt21(cov6: np.ndarray) -> list[float]:
    """Row-major upper-right triangle (21 values) of a 6x6 covariance, MAVLink's layout.

    An all-zero matrix means "unknown" in ROS; MAVLink says so with NaN in the first element.
    """
    C = np.asarray(cov6, dtype=float).reshape(6, 6)
    if not np.any(C) or not np.all(np.isfinite(C)):
        return [float("nan")] + [0.0] * 20
    return [float(C[i, j]) for i in range(6) for j in range(i, 6)]


def odometry_fc(pos_ned, quat_xyzw_body, vel_ned, omega_body, alpha_rad: float,
                pose_cov6=None, twist_cov6=None) -> dict:
    """ODOMETRY fields for PX4: pose of the *flight controller's* frame, velocity in it.

    EKF2 estimates the attitude of the FC (its IMU), so the body attitude from mocap is
    expressed for the FC: R_fc = R_body Rz(alpha/2); body-frame velocity and rates are rotated
    by Rz(alpha/2)^T (child frame MAV_FRAME_BODY_FRD = the FC's FRD). Position is the same
    point (the FC sits at the pivot within the mocap accuracy). Covariances: the position
    block is world-frame and unchanged; the orientation block and the twist (child-frame)
    blocks are rotated by Rz(alpha/2)^T.
    """
    R_body = quat_xyzw_to_R(quat_xyzw_body)
    R_fc = R_imu_from_body(R_body, alpha_rad)
    v_fc = R_fc.T @ np.asarray(vel_ned, dtype=float)
    w_fc = omega_imu_from_body(np.asarray(omega_body, dtype=float), alpha_rad)
    Rz = fc_to_body_rotation(alpha_rad)            # body <- fc
    out = dict(x=float(pos_ned[0]), y=float(pos_ned[1]), z=float(pos_ned[2]), q=quat_wxyz(R_fc),
               vx=float(v_fc[0]), vy=float(v_fc[1]), vz=float(v_fc[2]),
               rollspeed=float(w_fc[0]), pitchspeed=float(w_fc[1]), yawspeed=float(w_fc[2]))
    pose = np.zeros((6, 6)) if pose_cov6 is None else np.asarray(pose_cov6, dtype=float).reshape(6, 6)
    twist = np.zeros((6, 6)) if twist_cov6 is None else np.asarray(twist_cov6, dtype=float).reshape(6, 6)
    P = np.eye(6)
    P[3:, 3:] = Rz.T
    T = np.zeros((6, 6))
    T[:3, :3] = Rz.T
    T[3:, 3:] = Rz.T
    out["pose_covariance"] = urt21(P @ pose @ P.T)
    out["velocity_covariance"] = urt21(T @ twist @ T.T)
    return out
