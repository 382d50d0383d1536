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
from morpho_model.frames import R_body_from_imu, quat_xyzw_to_R
from .landing import GROUND_CONTACT, LANDED, MAYBE_LANDED, ImuVelocity, TouchdownDetector
from .position import PositionController, desired_rotation


@dataclass
class PositionTargets:
    """What the position loop tracks: position, velocity, acceleration (NED), yaw."""

    pos_ned: np.ndarray
    vel_ned: np.ndarray
    acc_ned: np.ndarray
    yaw_rad: float


@dataclass
class AttitudeCommand:
    """Output of the position loop: R_des (body FRD -> NED), f_des / m (NED), and the
    odometry velocity it answers (NED; the attitude loop learns its accelerometer bias from it)."""

    R_des: np.ndarray
    f_des_over_m_ned: np.ndarray
    vel_ned: np.ndarray | None = None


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
        return AttitudeCommand(out.R_des, out.f_des_ned / self.ctrl.mass_kg, vel)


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
    landed: bool = False


class AttitudeLoop:
    """Attitude controller node logic, one step per IMU sample (paper eq. 17-25 inside).

    * no IMU newer than ``imu_timeout_s``: no output (only :meth:`tick` at a later time can
      see that; each IMU sample is fresh when it arrives);
    * no attitude setpoint yet: no output; one older than ``setpoint_timeout_s``: the safe
      output, a damped descent to the ground from any height: level at the current body
      yaw, with the thrust that brings the vertical speed to ``failsafe_descent_mps``
      (:class:`morpho_control.landing.VerticalSpeed`: the accelerometer integrated from the
      last measured vertical speed, its bias learnt from the setpoints' odometry velocity;
      every sample once over its own interval, so the landing shock is never skipped);
      touchdown detected as PX4 does (:class:`morpho_control.landing.TouchdownDetector`),
      the thrust spooled down, then idle, for PX4's land detector to disarm. Without
      accelerometer data: ``failsafe_thrust_fraction`` of the weight, and idle after
      ``failsafe_idle_after_s``;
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
        self.vspeed = ImuVelocity()
        # horizontal velocity damping of the safe descent: stops 0.3 m/s within ~0.12 m (near walls)
        self.failsafe_drift_gain_1_s = 2.5
        self.failsafe_max_tilt_rad = math.radians(10.0)
        self.touchdown = TouchdownDetector()
        self.failsafe_spool_s = 1.0          # weight / s: the thrust ramp down once in ground contact
        self._fs_up_n: float | None = None    # the safe output's last upward force
        self._fs_t: float | None = None
        self._a_ned = np.zeros(3)
        self.imu = None         # (rx_t, quat_fc_xyzw, omega_fc_frd, accel_fc_frd or None)
        self.setpoint = None    # (rx_t, R_des, f_des_over_m)
        self.alpha_rad = 0.0
        self.armed: bool | None = None
        self.in_failsafe = False
        self.events: list[str] = []

    def on_imu(self, t: float, quat_fc_xyzw, omega_fc_frd, accel_fc_frd=None) -> WrenchCommand | None:
        """One IMU sample stamped ``t``: the wrench for it (see :meth:`tick`)."""
        accel = None if accel_fc_frd is None else np.asarray(accel_fc_frd, float)
        q = np.asarray(quat_fc_xyzw, float)
        self.imu = (t, q, np.asarray(omega_fc_frd, float), accel)
        R_fc = quat_xyzw_to_R(q)
        if accel is not None:
            # specific force + gravity, NED: what ImuVelocity integrates
            a = R_fc @ accel
            a[2] += self.ctrl.vehicle.gravity_mps2
            self._a_ned = a
            self.vspeed.on_accel(t, a)
        return self.tick(t, R_fc)

    @property
    def vz_est_mps(self) -> float:
        """The safe descent's vertical speed estimate (NED, down +) [m/s]."""
        return self.vspeed.vz_mps

    def on_setpoint(self, t: float, R_des, f_des_over_m_ned, vel_ned=None) -> None:
        self.setpoint = (t, np.asarray(R_des, float), np.asarray(f_des_over_m_ned, float))
        if vel_ned is not None:
            self.vspeed.on_velocity(t, vel_ned)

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
            values.update(failsafe_since_s=f"{self.failsafe_since:.3f}", descent_stage=self.touchdown.stage,
                          vz_est_mps=f"{self.vz_est_mps:.3f}", accel_bias_mps2=str(np.round(self.vspeed.bias_mps2, 4).tolist()))
            if self.touchdown.stage == LANDED:
                return "error", "attitude setpoint stale: landed by the safe descent, idle", values
            return "error", "attitude setpoint stale: safe output (damped descent)", values
        return "ok", "tracking", values

    def safe_setpoint(self, t: float, R_fc: np.ndarray, accel_fc_frd, omega_fc=None):
        """The damped-descent safe output (class docstring): R_des level, f_des (NED)."""
        R_body = R_body_from_imu(R_fc, self.alpha_rad)
        yaw = math.atan2(R_body[1, 0], R_body[0, 0])
        c, s = math.cos(yaw), math.sin(yaw)
        R_des = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        v = self.ctrl.vehicle
        idle = np.array([0.0, 0.0, -1e-3 * v.weight_n])
        if accel_fc_frd is None:
            if t - self.failsafe_since > self.failsafe_idle_after_s:
                return R_des, idle
            return R_des, np.array([0.0, 0.0, -self.failsafe_thrust_fraction * v.weight_n])
        dt = 0.0 if self._fs_t is None else max(0.0, t - self._fs_t)
        self._fs_t = t
        rate = 0.0 if omega_fc is None else float(np.max(np.abs(omega_fc)))
        prev = self._fs_up_n if self._fs_up_n is not None else v.weight_n
        stage = self.touchdown.update(t, self.vz_est_mps, prev / v.weight_n, rate,
                                      float(self._a_ned[2] - self.vspeed.bias_mps2[2]))
        if stage == LANDED:
            self._fs_up_n = 0.0
            return R_des, idle
        if stage in (GROUND_CONTACT, MAYBE_LANDED):
            up = max(0.0, prev - v.weight_n * dt / self.failsafe_spool_s)   # spool down
        else:
            a_cmd = self.failsafe_gain_1_s * (self.failsafe_descent_mps - self.vz_est_mps)
            up = v.mass_kg * (v.gravity_mps2 - a_cmd)
            up = min(max(up, 0.5 * v.weight_n), 1.3 * v.weight_n)
        self._fs_up_n = up
        up = max(up, 1e-3 * v.weight_n)
        if stage in (GROUND_CONTACT, MAYBE_LANDED):
            return R_des, np.array([0.0, 0.0, -up])
        # damp the horizontal drift: tilt against the estimated horizontal velocity (<= max tilt)
        f_h = -v.mass_kg * self.failsafe_drift_gain_1_s * self.vspeed.vel_ned[:2]
        n, n_max = float(np.hypot(*f_h)), up * math.tan(self.failsafe_max_tilt_rad)
        if n > n_max:
            f_h *= n_max / n
        f = np.array([f_h[0], f_h[1], -up])
        return desired_rotation(f, yaw), f

    def step_s(self, t: float) -> float:
        """Integration step at ``t`` (:func:`_step_s`)."""
        step, self._t_last = _step_s(self._t_last, t, self.dt), t
        return step

    def tick(self, t: float, R_fc: np.ndarray | None = None) -> WrenchCommand | None:
        """The output at time ``t`` from the newest inputs (None: no fresh IMU or no setpoint yet)."""
        if self.imu is None or t - self.imu[0] > self.imu_timeout_s or self.setpoint is None:
            return None
        _, q_fc, w_fc, accel = self.imu
        if R_fc is None:
            R_fc = quat_xyzw_to_R(q_fc)
        if t - self.setpoint[0] <= self.setpoint_timeout_s:
            R_des, f_des = self.setpoint[1], self.setpoint[2] * self.ctrl.vehicle.mass_kg
            if self.in_failsafe:
                self.events.append(f"{t:.3f}: setpoints back, leaving the safe output")
                self.vspeed.stop()
            self.in_failsafe = False
        else:
            if not self.in_failsafe:
                self.failsafe_since = t
                self.vspeed.start(t)
                self.touchdown.reset(t)
                self._fs_up_n, self._fs_t = None, None
                self.events.append(f"{t:.3f}: attitude setpoint stale, safe output (damped descent): from "
                                   f"v {np.round(self.vspeed.vel_ned, 2).tolist()} m/s, accelerometer bias "
                                   f"{np.round(self.vspeed.bias_mps2, 3).tolist()} m/s^2")
            self.in_failsafe = True
            stage = self.touchdown.stage
            R_des, f_des = self.safe_setpoint(t, R_fc, accel, w_fc)
            if self.touchdown.stage != stage:
                self.events.append(f"{t:.3f}: safe descent: {self.touchdown.stage}")
        if self.armed is False:
            self.ctrl.reset()
        out = self.ctrl.update(self.step_s(t), R_fc, w_fc, self.alpha_rad, R_des, f_des)
        landed = self.in_failsafe and self.touchdown.stage == LANDED
        if out.rotor_thrusts_n is not None:
            w = self.B0 @ out.rotor_thrusts_n
            return WrenchCommand(float(w[0]), w[1:], self.in_failsafe, landed)
        return WrenchCommand(out.thrust_n, np.asarray(out.torque_frd, float), self.in_failsafe, landed)


class EstimatorLoop:
    """The state estimator node's sample rules: what it publishes for each input.

    Inputs are already in NED / FRD (the node converts the mocap convention at the edge).
    A pose the filter accepts is published at its own stamp unless it is older than
    ``stale_s`` when it arrives (``now``): a late sample (latency spike, unsynchronised
    mocap clock) must not keep odometry flowing, the watchdog reports the estimator stale
    instead. Between poses the watchdog publishes predictions, only while ``predicting``.
    The fold state sets the marker's alpha/2 when the rigid body is on the lower arm;
    the optional upper-arm body measures the fold (:class:`~morpho_control.estimator.ArmFoldMeter`)
    with the same staleness rule.
    """

    def __init__(self, params, marker_on_lower_arm: bool = True, fold_meter=None):
        from .estimator import MocapEstimator, StatusLog

        self.est = MocapEstimator(params)
        self.marker_on_lower_arm = bool(marker_on_lower_arm)
        self.fold_meter = fold_meter
        self.status_log = StatusLog()

    @property
    def stale_s(self) -> float:
        return self.est.params.stale_s

    def on_fold_state(self, alpha_rad: float) -> None:
        if self.marker_on_lower_arm:
            self.est.set_alpha(alpha_rad)

    def on_non_finite(self) -> None:
        self.est.counts["non_finite"] += 1

    def on_pose(self, now: float, t: float, pos_ned, quat_ned_frd):
        """(estimate to publish or None, why not: '' when published)."""
        ok, why = self.est.on_pose(t, pos_ned, quat_ned_frd)
        if not ok:
            return None, f"mocap pose rejected: {why}"
        if self.fold_meter is not None:
            self.fold_meter.on_lower_arm(t, quat_ned_frd)
        age = now - t
        if age > self.stale_s:
            return None, f"mocap pose {age:.3f} s old (> stale_s): not published"
        return self.est.estimate(t), ""

    def on_upper_non_finite(self) -> None:
        self.fold_meter.counts["fold_non_finite"] += 1

    def on_upper_pose(self, now: float, t: float, quat_ned_frd):
        """(fold measurement to publish or None, why not: '' when published)."""
        m, why = self.fold_meter.on_upper_arm(t, quat_ned_frd)
        if m is None:
            return None, f"upper-arm pose rejected: {why}"
        age = now - t
        if age > self.stale_s:            # as the main body: an old sample measures nothing now
            self.fold_meter.counts["fold_stale"] += 1
            return None, f"upper-arm pose {age:.3f} s old (> stale_s): fold not published"
        return m, ""

    def on_watchdog(self, now: float):
        """(prediction to publish or None, status-change log line (level, text) or None)."""
        from .estimator import STATUS_PREDICTING

        e = self.est.estimate(now)
        line = self.status_log.update(e.t, e.status, e.age_s)
        return (e if e.status == STATUS_PREDICTING else None), line

    def status(self, now: float) -> tuple[str, str, dict]:
        """(level, text, values) of /morpho/estimator/status."""
        from .estimator import FOLD_STATUS_LEVEL, STATUS_LEVEL

        e = self.est.estimate(now)
        level, text, values = STATUS_LEVEL[e.status], e.status, dict(age_s=f"{e.age_s:.3f}", **self.est.counts)
        meter = self.fold_meter
        if meter is None:
            values["fold_mocap"] = "off"
            return level, text, values
        fold = meter.status(now)
        last = meter.last
        values.update(fold_mocap=fold, fold_alpha_measured_rad="" if last is None else f"{last.alpha_rad:.4f}",
                      fold_age_s="" if last is None else f"{now - last.t:.3f}", **meter.counts)
        if FOLD_STATUS_LEVEL[fold] != "ok" and level == "ok":
            level, text = FOLD_STATUS_LEVEL[fold], f"{text}; fold mocap {fold}"
        return level, text, values
