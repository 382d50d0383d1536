"""The decision logic of the control nodes, without ROS: what to output for each input.

The cascade computes on arrival: :class:`PositionLoop` runs once per odometry sample,
:class:`AttitudeLoop` once per IMU sample (:meth:`PositionLoop.on_odometry`,
:meth:`AttitudeLoop.on_imu` return the output). Time is the triggering sample's stamp, and
each output carries that stamp, so a setpoint says which measurement it answers (the
simulator's lockstep and the replay harness both rely on it) and every freshness rule
compares stamps, not the moments a process happened to run. The ROS nodes only convert
messages and call these; the rosbag replay harness calls them with the recorded inputs,
so a replay runs exactly the code that flew.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .attitude import AttitudeController
from .frames import R_body_from_imu, quat_xyzw_to_R
from .position import PositionController


@dataclass
class PositionTargets:
    """What the position loop tracks: position, velocity, acceleration (NED), yaw."""

    pos_ned: np.ndarray
    vel_ned: np.ndarray
    acc_ned: np.ndarray
    yaw_rad: float


@dataclass
class AttitudeCommand:
    """Output of the position loop: R_des (body FRD -> NED) and f_des / m (NED)."""

    R_des: np.ndarray
    f_des_over_m_ned: np.ndarray


def _step_s(last: float | None, t: float, nominal: float) -> float:
    """The interval from the previous step at ``last`` to ``t``, clamped to (0, 2 nominal];
    the nominal period for the first step or a repeated stamp."""
    if last is None or not t > last:
        return nominal
    return min(t - last, 2.0 * nominal)


def _yaw_of_quat(q_xyzw) -> float:
    x, y, z, w = q_xyzw
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class PositionLoop:
    """Position controller node logic, one step per odometry sample (paper eq. 11-16 inside).

    * no odometry newer than ``odometry_timeout_s``: no output (the attitude loop's own
      timeout then gives the safe output);
    * the trajectory setpoint is taken to the odometry's time along its own velocity and
      acceleration (a second-order hold over at most ``setpoint_timeout_s``), so the
      setpoint stream's rate and phase do not matter to the tracking;
    * no trajectory setpoint newer than ``setpoint_timeout_s``: hold the last setpoint's
      position (or the first odometry position), zero velocity and acceleration;
    * not armed: the integral is reset every step, so nothing winds up on the ground;
    * the integration step is the odometry interval, at most ``2 / rate_hz`` (``rate_hz``:
      the nominal odometry rate; also the first step).
    """

    def __init__(self, controller: PositionController, rate_hz: float,
                 odometry_timeout_s: float = 0.1, setpoint_timeout_s: float = 0.2):
        self.ctrl = controller
        self.dt = 1.0 / rate_hz
        self._t_last: float | None = None
        self.odometry_timeout_s = odometry_timeout_s
        self.setpoint_timeout_s = setpoint_timeout_s
        self.odom = None            # (rx_t, pos_ned, vel_ned, quat_xyzw)
        self.setpoint = None        # (rx_t, PositionTargets)
        self.hold: PositionTargets | None = None
        self.armed: bool | None = None
        self.events: list[str] = []

    def on_odometry(self, t: float, pos_ned, vel_ned, quat_xyzw) -> AttitudeCommand | None:
        """One odometry sample stamped ``t``: the attitude command for it (see :meth:`tick`)."""
        self.odom = (t, np.asarray(pos_ned, float), np.asarray(vel_ned, float), np.asarray(quat_xyzw, float))
        return self.tick(t)

    def on_setpoint(self, t: float, targets: PositionTargets) -> None:
        self.setpoint = (t, targets)

    def on_armed(self, armed: bool) -> None:
        self.armed = bool(armed)

    def odometry_fresh(self, t: float) -> bool:
        return self.odom is not None and t - self.odom[0] <= self.odometry_timeout_s

    def status(self, t: float) -> tuple[str, str, dict]:
        """(level, message, values) for the node's diagnostics at time ``t``."""
        values = {"armed": _tristate(self.armed),
                  "odometry_age_s": _age(t, self.odom), "setpoint_age_s": _age(t, self.setpoint)}
        if self.odom is None:
            return "stale", "no odometry yet", values
        if not self.odometry_fresh(t):
            return "error", "odometry stale: no attitude setpoints", values
        if self.hold is not None:
            values["hold_ned"] = str(np.round(self.hold.pos_ned, 3).tolist())
            return "warn", "no trajectory setpoint: holding position", values
        return "ok", "tracking", values

    def step_s(self, t: float) -> float:
        """Integration step at ``t`` (:func:`_step_s`)."""
        step, self._t_last = _step_s(self._t_last, t, self.dt), t
        return step

    def tick(self, t: float) -> AttitudeCommand | None:
        """The output at time ``t`` from the newest inputs (None: no fresh odometry)."""
        if not self.odometry_fresh(t):
            return None
        _, pos, vel, quat = self.odom
        if self.setpoint is not None and abs(t - self.setpoint[0]) <= self.setpoint_timeout_s:
            target = _extrapolated(self.setpoint[1], t - self.setpoint[0])
            if self.hold is not None:
                self.events.append(f"{t:.3f}: setpoints back")
            self.hold = None
        else:
            if self.hold is None:
                if self.setpoint is not None:
                    last = self.setpoint[1]
                    self.hold = PositionTargets(last.pos_ned.copy(), np.zeros(3), np.zeros(3), last.yaw_rad)
                else:
                    self.hold = PositionTargets(pos.copy(), np.zeros(3), np.zeros(3), _yaw_of_quat(quat))
                self.events.append(f"{t:.3f}: holding {np.round(self.hold.pos_ned, 3).tolist()}")
            target = self.hold
        if self.armed is False:
            self.ctrl.reset()
        out = self.ctrl.update(self.step_s(t), pos, vel, target.pos_ned, target.vel_ned, target.acc_ned,
                               target.yaw_rad)
        return AttitudeCommand(out.R_des, out.f_des_ned / self.ctrl.mass_kg)


def _tristate(flag: bool | None) -> str:
    return "unknown" if flag is None else str(flag).lower()


def _age(t: float, sample) -> str:
    """Age of a ``(stamp, ...)`` input at ``t`` [s], '' before the first one."""
    return "" if sample is None else f"{t - sample[0]:.3f}"


def _extrapolated(sp: PositionTargets, dt: float) -> PositionTargets:
    """The setpoint ``dt`` seconds on, at constant acceleration: p + v dt + a dt^2 / 2, v + a dt."""
    if dt == 0.0:
        return sp
    return PositionTargets(sp.pos_ned + sp.vel_ned * dt + 0.5 * dt * dt * sp.acc_ned,
                           sp.vel_ned + sp.acc_ned * dt, sp.acc_ned, sp.yaw_rad)


@dataclass
class WrenchCommand:
    thrust_n: float
    torque_frd: np.ndarray
    failsafe: bool


class AttitudeLoop:
    """Attitude controller node logic, one step per IMU sample (paper eq. 17-25 inside).

    * no IMU newer than ``imu_timeout_s``: no output (only :meth:`tick` at a later time can
      see that; each IMU sample is fresh when it arrives);
    * no attitude setpoint yet: no output; one older than ``setpoint_timeout_s``: the safe
      output, a damped descent: level at the current body yaw, with the thrust that brings
      the vertical speed to ``failsafe_descent_mps`` (estimated by integrating the IMU's
      specific force from the moment the setpoints stopped, every sample once over its
      own interval, so that the landing shock is never skipped; without accelerometer data,
      ``failsafe_thrust_fraction`` of the weight), and idle thrust after
      ``failsafe_idle_after_s`` (on the ground by then; PX4's land detector disarms);
    * ``allocation`` mode outputs B(0) T_alloc, the wrench PX4's fixed alpha = 0 mixer
      turns into the allocated rotor thrusts T_alloc;
    * the integration step is the IMU interval, at most ``2 / rate_hz`` (``rate_hz``: the
      nominal IMU rate; also the first step).
    """

    def __init__(self, controller: AttitudeController, rate_hz: float, B0: np.ndarray,
                 setpoint_timeout_s: float = 0.1, imu_timeout_s: float = 0.05,
                 failsafe_thrust_fraction: float = 0.9, failsafe_descent_mps: float = 0.5,
                 failsafe_gain_1_s: float = 2.0, failsafe_idle_after_s: float = 10.0):
        self.ctrl = controller
        self.dt = 1.0 / rate_hz
        self._t_last: float | None = None
        self.B0 = np.asarray(B0, float)
        self.setpoint_timeout_s = setpoint_timeout_s
        self.imu_timeout_s = imu_timeout_s
        self.failsafe_thrust_fraction = failsafe_thrust_fraction
        self.failsafe_descent_mps = failsafe_descent_mps
        self.failsafe_gain_1_s = failsafe_gain_1_s
        self.failsafe_idle_after_s = failsafe_idle_after_s
        self.failsafe_since: float | None = None
        self.vz_est_mps = 0.0   # vertical speed (NED, down +) integrated during the failsafe
        self._vz_int_t: float | None = None   # time of the last IMU sample integrated into it
        self.imu = None         # (rx_t, quat_fc_xyzw, omega_fc_frd, accel_fc_frd or None)
        self.setpoint = None    # (rx_t, R_des, f_des_over_m)
        self.alpha_rad = 0.0
        self.armed: bool | None = None
        self.in_failsafe = False
        self.events: list[str] = []

    def on_imu(self, t: float, quat_fc_xyzw, omega_fc_frd, accel_fc_frd=None) -> WrenchCommand | None:
        """One IMU sample stamped ``t``: the wrench for it (see :meth:`tick`)."""
        accel = None if accel_fc_frd is None else np.asarray(accel_fc_frd, float)
        self.imu = (t, np.asarray(quat_fc_xyzw, float), np.asarray(omega_fc_frd, float), accel)
        if self.in_failsafe and accel is not None:
            self._integrate_vz(t, quat_xyzw_to_R(self.imu[1]), accel)
        return self.tick(t)

    def _integrate_vz(self, t_sample: float, R_fc: np.ndarray, accel_fc_frd: np.ndarray) -> None:
        """vz_est += a_down dt over the interval since the previous sample (at most 50 ms: a
        gap in the IMU stream is not integrated as if the last reading had lasted)."""
        v = self.ctrl.vehicle
        a_down = float((R_fc @ accel_fc_frd)[2]) + v.gravity_mps2   # specific force + gravity, NED
        if self._vz_int_t is not None:
            dt = min(max(t_sample - self._vz_int_t, 0.0), 0.05)
            self.vz_est_mps += a_down * dt
        self._vz_int_t = t_sample

    def on_setpoint(self, t: float, R_des, f_des_over_m_ned) -> None:
        self.setpoint = (t, np.asarray(R_des, float), np.asarray(f_des_over_m_ned, float))

    def on_fold(self, alpha_rad: float) -> None:
        if math.isfinite(alpha_rad):
            self.alpha_rad = float(alpha_rad)

    def on_armed(self, armed: bool) -> None:
        self.armed = bool(armed)

    def status(self, t: float) -> tuple[str, str, dict]:
        """(level, message, values) for the node's diagnostics at time ``t``."""
        values = {"armed": _tristate(self.armed), "alpha_rad": f"{self.alpha_rad:.3f}",
                  "mode": self.ctrl.mode, "imu_age_s": _age(t, self.imu), "setpoint_age_s": _age(t, self.setpoint)}
        if self.imu is None:
            return "stale", "no IMU yet", values
        if t - self.imu[0] > self.imu_timeout_s:
            return "error", "IMU stale: no wrench output", values
        if self.setpoint is None:
            return "stale", "no attitude setpoint yet", values
        if self.in_failsafe:
            values["failsafe_since_s"] = f"{self.failsafe_since:.3f}"
            return "error", "attitude setpoint stale: safe output (damped descent)", values
        return "ok", "tracking", values

    def safe_setpoint(self, t: float, R_fc: np.ndarray, accel_fc_frd):
        """The damped-descent safe output (class docstring): R_des level, f_des (NED)."""
        R_body = R_body_from_imu(R_fc, self.alpha_rad)
        yaw = math.atan2(R_body[1, 0], R_body[0, 0])
        c, s = math.cos(yaw), math.sin(yaw)
        R_des = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        v = self.ctrl.vehicle
        if t - self.failsafe_since > self.failsafe_idle_after_s:
            return R_des, np.array([0.0, 0.0, -1e-3 * v.weight_n])
        if accel_fc_frd is None:
            return R_des, np.array([0.0, 0.0, -self.failsafe_thrust_fraction * v.weight_n])
        a_cmd = self.failsafe_gain_1_s * (self.failsafe_descent_mps - self.vz_est_mps)
        up = v.mass_kg * (v.gravity_mps2 - a_cmd)
        up = min(max(up, 0.5 * v.weight_n), 1.3 * v.weight_n)
        return R_des, np.array([0.0, 0.0, -up])

    def step_s(self, t: float) -> float:
        """Integration step at ``t`` (:func:`_step_s`)."""
        step, self._t_last = _step_s(self._t_last, t, self.dt), t
        return step

    def tick(self, t: float) -> WrenchCommand | None:
        """The output at time ``t`` from the newest inputs (None: no fresh IMU or no setpoint yet)."""
        if self.imu is None or t - self.imu[0] > self.imu_timeout_s or self.setpoint is None:
            return None
        _, q_fc, w_fc, accel = self.imu
        R_fc = quat_xyzw_to_R(q_fc)
        if t - self.setpoint[0] <= self.setpoint_timeout_s:
            R_des, f_des = self.setpoint[1], self.setpoint[2] * self.ctrl.vehicle.mass_kg
            if self.in_failsafe:
                self.events.append(f"{t:.3f}: setpoints back, leaving the safe output")
            self.in_failsafe = False
        else:
            if not self.in_failsafe:
                self.events.append(f"{t:.3f}: attitude setpoint stale, safe output (damped descent)")
                self.failsafe_since = t
                self.vz_est_mps = 0.0
                self._vz_int_t = None
            self.in_failsafe = True
            R_des, f_des = self.safe_setpoint(t, R_fc, accel)
        if self.armed is False:
            self.ctrl.reset()
        out = self.ctrl.update(self.step_s(t), R_fc, w_fc, self.alpha_rad, R_des, f_des)
        if out.rotor_thrusts_n is not None:
            w = self.B0 @ out.rotor_thrusts_n
            return WrenchCommand(float(w[0]), w[1:], self.in_failsafe)
        return WrenchCommand(out.thrust_n, np.asarray(out.torque_frd, float), self.in_failsafe)
