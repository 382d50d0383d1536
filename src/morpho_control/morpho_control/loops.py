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
from .plausibility import (ACCEL_MAX_MPS2, FUTURE_STAMP_MAX_S, GYRO_MAX_RAD_S, POSITION_MAX_M, QUAT_NORM_TOL,
                           fold_state_range_rad,
                           ROTATION_TOL, YAW_MAX_RAD, Rejections, max_abs3, norm3, speed_max_mps,
                           thrust_accel_max_mps2, trajectory_accel_max_mps2)
from .position import PositionController, desired_rotation

#: An output beyond this many times the vehicle's limit is no saturation but a broken
#: intermediate (validated inputs give at most ~20x: 2000 deg/s times kd at full fold): the
#: safe output takes over instead of clipping it.
ABSURD_OUTPUT_FACTOR = 100.0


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


# --- plausibility checks of the loops' inputs: (field, value, reason) of the first failure, or None --

def _stamp_bad(field: str, t, newest: float | None):
    """Not a finite stamp, or more than FUTURE_STAMP_MAX_S after ``newest`` (the loop's own time)."""
    if not math.isfinite(t):
        return field, t, "not a finite stamp"
    if newest is not None and t - newest > FUTURE_STAMP_MAX_S:
        return field, t, f"{t - newest:.3f} s ahead of the loop's newest sample (> {FUTURE_STAMP_MAX_S:g} s)"
    return None


class StampJump:
    """A trigger stream's stamp that leaps ahead of its previous sample by more than
    FUTURE_STAMP_MAX_S is taken only once the next sample confirms it (stamped after it, within
    FUTURE_STAMP_MAX_S): after a real gap (a link that returns) the stream goes on from the new
    time, while one sample stamped in the future does not move the loop's clock, which would
    make the fresh setpoints look stale (one safe-output sample, or a position hold)."""

    __slots__ = ("field", "_pending")

    def __init__(self, field: str):
        self.field = field
        self._pending: float | None = None

    def check(self, t: float, prev: float | None):
        """(field, value, reason) to reject ``t`` for, or None to take it."""
        if prev is None or t - prev <= FUTURE_STAMP_MAX_S:
            self._pending = None
            return None
        pending, self._pending = self._pending, t
        if pending is not None and 0.0 < t - pending <= FUTURE_STAMP_MAX_S:
            self._pending = None
            return None
        return (self.field, t, f"{t - prev:.3f} s after the previous sample (> {FUTURE_STAMP_MAX_S:g} s): "
                               "taken once the next sample confirms it")


def _abs_bad(field: str, a, limit: float, unit: str):
    m = max_abs3(a)
    return None if m <= limit else (field, a, f"|component| {m:.4g} {unit} beyond {limit:.4g}")


def _norm_bad(field: str, a, limit: float, unit: str):
    n = norm3(a)
    return None if n <= limit else (field, a, f"norm {n:.4g} {unit} beyond {limit:.4g}")


def _quat_bad(field: str, q):
    x, y, z, w = q
    n = math.sqrt(x * x + y * y + z * z + w * w)
    return None if abs(n - 1.0) <= QUAT_NORM_TOL else (field, q, f"norm {n:.4g}: not a unit quaternion")


def _rotation_bad(field: str, R: np.ndarray):
    if R.shape != (3, 3):
        return field, R.shape, "not a 3x3 matrix"
    e = float(np.max(np.abs(R.T @ R - _I3))) if math.isfinite(float(R.sum())) else math.nan
    if not e <= ROTATION_TOL or np.linalg.det(R) <= 0.0:
        return field, "R", f"not a rotation (|R^T R - I| = {e:.3g})"
    return None


_I3 = np.eye(3)


class _RejectingLoop:
    """What every loop does with an input it refuses: count it in ``rejections`` (on the loop's
    own time, :meth:`_t_loop`) and log the first of a burst through ``events``."""

    def _t_loop(self) -> float | None:
        raise NotImplementedError

    def _reject(self, bad) -> None:
        line = self.rejections.reject(self._t_loop(), *bad)
        if line is not None:
            self.events.append(line)

    def on_unusable_message(self, field: str, why: str) -> None:
        """A message its converter refused (NaN/inf, no rotation, a bad stamp): counted with
        the loop's other rejections, so the node's status says it is rejecting input."""
        self._reject((field, "", why))


class PositionLoop(_RejectingLoop):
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
      the nominal odometry rate; also the first step);
    * implausible input (:mod:`morpho_control.plausibility`: position beyond 1 km, speed beyond
      the vehicle's, trajectory acceleration beyond full thrust plus gravity, a non-finite stamp,
      a non-unit quaternion) is rejected, not used:
      counted in :attr:`rejections`, the first of a burst in :attr:`events`, the status WARN
      while it goes on. An odometry sample rejected gets no output;
    * a trajectory setpoint the controller cannot use (ValueError or a non-finite output)
      is dropped until the next one: the loop holds the current position and reports ERROR;
      if even that fails it publishes nothing (the attitude loop's safe output) and says why.
    """

    def __init__(self, controller: PositionController, rate_hz: float,
                 odometry_timeout_s: float = 0.1, setpoint_timeout_s: float = 0.2):
        self.ctrl = controller
        self.dt = 1.0 / rate_hz
        self._t_last: float | None = None
        self.odometry_timeout_s = odometry_timeout_s
        self.setpoint_timeout_s = setpoint_timeout_s
        self.odom = None            # (rx_t, pos_ned, vel_ned, quat_xyzw)
        self._odom_jump = StampJump("odometry.stamp")
        self.setpoint = None        # (rx_t, PositionTargets)
        self.hold: PositionTargets | None = None
        self.armed: bool | None = None
        self.events: list[str] = []
        vehicle = controller.vehicle
        self.speed_max_mps = speed_max_mps(vehicle)
        self.accel_max_mps2 = trajectory_accel_max_mps2(vehicle)
        self.rejections = Rejections()
        self.fault: str | None = None      # why the newest setpoint (or every output) is unusable
        self._sp_bad = False                # the newest trajectory setpoint made the controller fail
        self._no_output = False             # the last tick with fresh odometry gave nothing

    def _t_loop(self) -> float | None:
        return None if self.odom is None else self.odom[0]

    def on_odometry(self, t: float, pos_ned, vel_ned, quat_xyzw) -> AttitudeCommand | None:
        """One odometry sample stamped ``t``: the attitude command for it (see :meth:`tick`);
        None when it is rejected (implausible)."""
        try:
            t = float(t)
            pos, vel, quat = np.asarray(pos_ned, float), np.asarray(vel_ned, float), np.asarray(quat_xyzw, float)
            bad = (_stamp_bad("odometry.stamp", t, None) or _abs_bad("odometry.pos_ned", pos, POSITION_MAX_M, "m")
                   or _norm_bad("odometry.vel_ned", vel, self.speed_max_mps, "m/s")
                   or _quat_bad("odometry.quat_xyzw", quat)
                   or self._odom_jump.check(t, None if self.odom is None else self.odom[0]))
        except (TypeError, ValueError) as exc:
            bad = ("odometry", "", f"malformed: {exc}")
        if bad is not None:
            self._reject(bad)
            return None
        self.odom = (t, pos, vel, quat)
        line = self.rejections.end_of_burst(t)
        if line is not None:
            self.events.append(line)
        return self.tick(t)

    def on_setpoint(self, t: float, targets: PositionTargets) -> None:
        """A trajectory setpoint; an implausible one is rejected (not stored)."""
        try:
            t = float(t)
            yaw = float(targets.yaw_rad)
            tg = PositionTargets(np.asarray(targets.pos_ned, float), np.asarray(targets.vel_ned, float),
                                 np.asarray(targets.acc_ned, float), yaw)
            # no future bound here: the odometry may be stale while setpoints flow, and a stamp
            # beyond setpoint_timeout_s either way already makes tick() hold position
            bad = (_stamp_bad("trajectory.stamp", t, None)
                   or _abs_bad("trajectory.pos_ned", tg.pos_ned, POSITION_MAX_M, "m")
                   or _norm_bad("trajectory.vel_ned", tg.vel_ned, self.speed_max_mps, "m/s")
                   or _norm_bad("trajectory.acc_ned", tg.acc_ned, self.accel_max_mps2, "m/s^2")
                   or (None if abs(yaw) <= YAW_MAX_RAD else ("trajectory.yaw_rad", yaw, f"beyond {YAW_MAX_RAD:g} rad")))
        except (TypeError, ValueError, AttributeError) as exc:
            bad = ("trajectory", "", f"malformed: {exc}")
        if bad is not None:
            self._reject(bad)
            return
        self.setpoint = (t, tg)
        if self._sp_bad:
            self._sp_bad, self.fault = False, None

    def on_armed(self, armed: bool) -> None:
        self.armed = bool(armed)

    def odometry_fresh(self, t: float) -> bool:
        return self.odom is not None and t - self.odom[0] <= self.odometry_timeout_s

    def status(self, t: float) -> tuple[str, str, dict]:
        """(level, message, values) for the node's diagnostics at time ``t``."""
        values = {"armed": _tristate(self.armed),
                  "odometry_age_s": _age(t, self.odom), "setpoint_age_s": _age(t, self.setpoint)}
        values.update(self.rejections.values())
        rejecting = self.rejections.active(self._t_loop())
        suffix = f"; rejecting input: {self.rejections.last}" if rejecting else ""
        if self.odom is None:
            return "stale", "no odometry yet" + suffix, values
        if not self.odometry_fresh(t):
            return "error", "odometry stale: no attitude setpoints" + suffix, values
        if self._no_output:
            return "error", f"no attitude setpoint output: {self.fault}" + suffix, values
        if self.hold is not None:
            values["hold_ned"] = str(np.round(self.hold.pos_ned, 3).tolist())
            if self._sp_bad:
                return "error", f"trajectory setpoint unusable ({self.fault}): holding position" + suffix, values
            return "warn", "no trajectory setpoint: holding position" + suffix, values
        if rejecting:
            # not "tracking": the reviewer found rejected input reported as such
            return "warn", f"rejecting input: {self.rejections.last}; flying the newest plausible input", values
        return "ok", "tracking", values

    def step_s(self, t: float) -> float:
        """Integration step at ``t`` (:func:`_step_s`)."""
        step, self._t_last = _step_s(self._t_last, t, self.dt), t
        return step

    def tick(self, t: float) -> AttitudeCommand | None:
        """The output at time ``t`` from the newest inputs (None: no fresh odometry, or the
        controller failed even on a position hold)."""
        if not self.odometry_fresh(t):
            return None
        _, pos, vel, quat = self.odom
        if (self.setpoint is not None and not self._sp_bad
                and abs(t - self.setpoint[0]) <= self.setpoint_timeout_s):
            target = _extrapolated(self.setpoint[1], t - self.setpoint[0])
            if self.hold is not None:
                self.events.append(f"{t:.3f}: setpoints back")
            self.hold = None
        else:
            target = self._hold_target(t, pos, quat)
        if self.armed is False:
            self.ctrl.reset()
        dt = self.step_s(t)
        out, why = self._update(dt, pos, vel, target)
        if out is None and self.hold is None:
            # the setpoint made the controller fail: drop it, hold here (status ERROR)
            self._sp_bad, self.fault = True, why
            self.events.append(f"{t:.3f}: trajectory setpoint unusable ({why}): holding position")
            target = self._hold_target(t, pos, quat, here=True)
            out, why = self._update(dt, pos, vel, target)
        if out is None:
            if not self._no_output:
                self.events.append(f"{t:.3f}: no attitude setpoint output: {why}")
            self._no_output, self.fault = True, why
            return None
        self._no_output = False
        return AttitudeCommand(out.R_des, out.f_des_ned / self.ctrl.mass_kg, vel)

    def _hold_target(self, t: float, pos, quat, here: bool = False) -> PositionTargets:
        if self.hold is None:
            if self.setpoint is not None and not here:
                last = self.setpoint[1]
                self.hold = PositionTargets(last.pos_ned.copy(), np.zeros(3), np.zeros(3), last.yaw_rad)
            else:
                self.hold = PositionTargets(pos.copy(), np.zeros(3), np.zeros(3), _yaw_of_quat(quat))
            self.events.append(f"{t:.3f}: holding {np.round(self.hold.pos_ned, 3).tolist()}")
        return self.hold

    def _update(self, dt: float, pos, vel, target: PositionTargets):
        """(controller output, '') or (None, why) when it raises or gives a non-finite output."""
        try:
            out = self.ctrl.update(dt, pos, vel, target.pos_ned, target.vel_ned, target.acc_ned, target.yaw_rad)
        except (ValueError, FloatingPointError, OverflowError) as exc:
            out, why = None, str(exc)
        else:
            if math.isfinite(float(out.f_des_ned.sum()) + float(out.R_des.sum())):
                return out, ""
            out, why = None, "non-finite controller output"
        if not math.isfinite(float(self.ctrl.e_int.sum())):
            self.ctrl.reset()
        return out, why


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


class AttitudeLoop(_RejectingLoop):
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
      nominal IMU rate; also the first step);
    * implausible input (:mod:`morpho_control.plausibility`: gyro beyond 2000 deg/s, accelerometer
      beyond 16 g, a non-unit quaternion; a setpoint force beyond the rotors' total thrust, a
      velocity beyond the vehicle's, R_des no rotation, a stamp more than 0.5 s ahead of the
      newest IMU sample; alpha 10 deg outside the fold range) is rejected, not used: counted
      in :attr:`rejections`, the first of a burst in :attr:`events`, the status WARN while it
      goes on. A rejected IMU sample gets no output; a rejected setpoint is not stored (the
      held one ages into the safe output);
    * the output is bounded by the vehicle: thrust within the four rotors' total, each torque
      within what the rotors can give about that axis at alpha = 0 (the mixer PX4 applies);
      a non-finite output, or one beyond :data:`ABSURD_OUTPUT_FACTOR` times those, engages the
      safe output (status ERROR, saying why) until the next setpoint; if even the safe output
      fails, nothing is published and the status says so.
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
        vehicle = controller.vehicle
        self.speed_max_mps = speed_max_mps(vehicle)
        self.force_max_mps2 = thrust_accel_max_mps2(vehicle)
        t_max = float(vehicle.rotors.thrust_max_n)
        # |B(0) u| <= sum_i |B(0)_ki| T_max for rotor thrusts 0 <= u <= T_max: the most the
        # rotors can give on each axis through PX4's alpha = 0 mixer
        lim = np.abs(self.B0).sum(axis=1) * t_max
        self.thrust_max_n, self.torque_max_frd = float(lim[0]), lim[1:].copy()
        self.alpha_range_rad = fold_state_range_rad(vehicle.fold)
        self.rejections = Rejections()
        self.fault: str | None = None      # why the newest setpoint (or every output) is unusable
        self._sp_bad = False
        self._no_output = False
        self.vspeed = ImuVelocity(max_speed_mps=self.speed_max_mps)
        # horizontal velocity damping of the safe descent: stops 0.3 m/s within ~0.12 m (near walls)
        self.failsafe_drift_gain_1_s = 2.5
        self.failsafe_max_tilt_rad = math.radians(10.0)
        self.touchdown = TouchdownDetector()
        self.failsafe_spool_s = 1.0          # weight / s: the thrust ramp down once in ground contact
        self._fs_up_n: float | None = None    # the safe output's last upward force
        self._fs_t: float | None = None
        self._a_ned = np.zeros(3)
        self.imu = None         # (rx_t, quat_fc_xyzw, omega_fc_frd, accel_fc_frd or None)
        self._imu_jump = StampJump("imu.stamp")
        self.setpoint = None    # (rx_t, R_des, f_des_over_m)
        self.alpha_rad = 0.0
        self.armed: bool | None = None
        self.in_failsafe = False
        self.events: list[str] = []

    def _t_loop(self) -> float | None:
        return None if self.imu is None else self.imu[0]

    def on_imu(self, t: float, quat_fc_xyzw, omega_fc_frd, accel_fc_frd=None) -> WrenchCommand | None:
        """One IMU sample stamped ``t``: the wrench for it (see :meth:`tick`); None when it is
        rejected (implausible)."""
        try:
            t = float(t)
            accel = None if accel_fc_frd is None else np.asarray(accel_fc_frd, float)
            q = np.asarray(quat_fc_xyzw, float)
            w = np.asarray(omega_fc_frd, float)
            bad = (_stamp_bad("imu.stamp", t, None) or _quat_bad("imu.quat_fc_xyzw", q)
                   or _abs_bad("imu.omega_fc_frd", w, GYRO_MAX_RAD_S, "rad/s")
                   or (None if accel is None else _abs_bad("imu.accel_fc_frd", accel, ACCEL_MAX_MPS2, "m/s^2"))
                   or self._imu_jump.check(t, None if self.imu is None else self.imu[0]))
        except (TypeError, ValueError) as exc:
            bad = ("imu", "", f"malformed: {exc}")
        if bad is not None:
            self._reject(bad)
            return None
        self.imu = (t, q, w, accel)
        line = self.rejections.end_of_burst(t)
        if line is not None:
            self.events.append(line)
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
        """An attitude setpoint; an implausible one is rejected (not stored, its velocity not
        learnt from)."""
        try:
            t = float(t)
            R = np.asarray(R_des, float)
            f = np.asarray(f_des_over_m_ned, float)
            vel = None if vel_ned is None else np.asarray(vel_ned, float)
            bad = (_stamp_bad("setpoint.stamp", t, self._t_loop()) or _rotation_bad("setpoint.R_des", R)
                   # the position loop's output is within its thrust_max_n < 4 T_max
                   or _norm_bad("setpoint.f_des_over_m_ned", f, self.force_max_mps2, "m/s^2")
                   or (None if vel is None else _norm_bad("setpoint.vel_ned", vel, self.speed_max_mps, "m/s")))
        except (TypeError, ValueError) as exc:
            bad = ("setpoint", "", f"malformed: {exc}")
        if bad is not None:
            self._reject(bad)
            return
        self.setpoint = (t, R, f)
        if self._sp_bad:
            self._sp_bad, self.fault = False, None
        if vel is not None:
            self.vspeed.on_velocity(t, vel)

    def on_fold(self, alpha_rad: float) -> None:
        try:
            a = float(alpha_rad)
        except (TypeError, ValueError):
            a = math.nan
        lo, hi = self.alpha_range_rad
        if not lo <= a <= hi:
            self._reject(("fold.alpha_rad", a, f"outside the fold range [{lo:.3f}, {hi:.3f}] rad"))
            return
        self.alpha_rad = a

    def on_armed(self, armed: bool) -> None:
        self.armed = bool(armed)

    def status(self, t: float) -> tuple[str, str, dict]:
        """(level, message, values) for the node's diagnostics at time ``t``."""
        values = {"armed": _tristate(self.armed), "alpha_rad": f"{self.alpha_rad:.3f}",
                  "mode": self.ctrl.mode, "imu_age_s": _age(t, self.imu), "setpoint_age_s": _age(t, self.setpoint)}
        if self.imu is None:
            values.update(self.rejections.values())
            return "stale", "no IMU yet", values
        if t - self.imu[0] > self.imu_timeout_s:
            return "error", "IMU stale: no wrench output", values
        values.update(self.rejections.values())
        values.update({f"safe_descent.{k}": str(v) for k, v in self.vspeed.rejected.items() if v})
        rejecting = self.rejections.active(self._t_loop())
        suffix = f"; rejecting input: {self.rejections.last}" if rejecting else ""
        if self.setpoint is None:
            return "stale", "no attitude setpoint yet" + suffix, values
        if self._no_output:
            return "error", f"no wrench output: {self.fault}" + suffix, values
        if self.in_failsafe:
            values.update(failsafe_since_s=f"{self.failsafe_since:.3f}", descent_stage=self.touchdown.stage,
                          vz_est_mps=f"{self.vz_est_mps:.3f}", accel_bias_mps2=str(np.round(self.vspeed.bias_mps2, 4).tolist()))
            why = f"attitude setpoint unusable ({self.fault})" if self._sp_bad else "attitude setpoint stale"
            if self.touchdown.stage == LANDED:
                return "error", f"{why}: landed by the safe descent, idle" + suffix, values
            return "error", f"{why}: safe output (damped descent)" + suffix, values
        if rejecting:
            # not "tracking": the reviewer found rejected input reported as such
            return "warn", f"rejecting input: {self.rejections.last}; flying the newest plausible input", values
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
        """The output at time ``t`` from the newest inputs (None: no fresh IMU or no setpoint
        yet, or even the safe output failed)."""
        if self.imu is None or t - self.imu[0] > self.imu_timeout_s or self.setpoint is None:
            return None
        _, q_fc, w_fc, accel = self.imu
        if R_fc is None:
            R_fc = quat_xyzw_to_R(q_fc)
        age = t - self.setpoint[0]
        use_setpoint = age <= self.setpoint_timeout_s and age >= -FUTURE_STAMP_MAX_S and not self._sp_bad
        if use_setpoint:
            R_des, f_des = self.setpoint[1], self.setpoint[2] * self.ctrl.vehicle.mass_kg
            if self.in_failsafe:
                self.events.append(f"{t:.3f}: setpoints back, leaving the safe output")
                self.vspeed.stop()
            self.in_failsafe = False
        else:
            R_des, f_des = self._safe_output(t, R_fc, accel, w_fc)
        if self.armed is False:
            self.ctrl.reset()
        dt = self.step_s(t)
        out, why = self._control(dt, R_fc, w_fc, R_des, f_des)
        if out is None and use_setpoint:
            # the setpoint made the controller fail: drop it until the next one, fly the safe output
            self._sp_bad, self.fault = True, why
            self.events.append(f"{t:.3f}: attitude setpoint unusable ({why}): safe output")
            R_des, f_des = self._safe_output(t, R_fc, accel, w_fc)
            out, why = self._control(dt, R_fc, w_fc, R_des, f_des)
        if out is None:
            if not self._no_output:
                self.events.append(f"{t:.3f}: no wrench output: {why}")
            self._no_output, self.fault = True, why
            return None
        self._no_output = False
        thrust, torque = out
        landed = self.in_failsafe and self.touchdown.stage == LANDED
        return WrenchCommand(thrust, torque, self.in_failsafe, landed)

    def _safe_output(self, t: float, R_fc: np.ndarray, accel, w_fc):
        """(R_des, f_des) of the safe output, entering it at ``t`` if not in it yet."""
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
        return R_des, f_des

    def _control(self, dt: float, R_fc, w_fc, R_des, f_des):
        """((thrust_n, torque_frd) within the vehicle's limits, '') or (None, why): the controller
        raised, or its output is non-finite or absurd (module constant ABSURD_OUTPUT_FACTOR)."""
        try:
            out = self.ctrl.update(dt, R_fc, w_fc, self.alpha_rad, R_des, f_des)
        except (ValueError, FloatingPointError, OverflowError, np.linalg.LinAlgError) as exc:
            out, why = None, str(exc)
        else:
            if out.rotor_thrusts_n is not None:
                w = self.B0 @ out.rotor_thrusts_n
                thrust, torque = float(w[0]), w[1:]
            else:
                thrust, torque = float(out.thrust_n), np.asarray(out.torque_frd, float)
            lim_t, lim_q = self.thrust_max_n, self.torque_max_frd
            tx, ty, tz = torque.tolist()
            if not (math.isfinite(thrust + tx + ty + tz)):
                out, why = None, f"non-finite output (thrust {thrust!r} N, torque {[tx, ty, tz]!r} N m)"
            elif (thrust > ABSURD_OUTPUT_FACTOR * lim_t or abs(tx) > ABSURD_OUTPUT_FACTOR * lim_q[0]
                  or abs(ty) > ABSURD_OUTPUT_FACTOR * lim_q[1] or abs(tz) > ABSURD_OUTPUT_FACTOR * lim_q[2]):
                out, why = None, (f"absurd output (thrust {thrust:.4g} N, torque {[tx, ty, tz]!r} N m; limits "
                                  f"{lim_t:.3g} N, {np.round(lim_q, 3).tolist()} N m)")
            else:
                # saturate at the vehicle's limits (a no-op within them: normal flight unchanged)
                if thrust > lim_t or thrust < 0.0:
                    thrust = min(max(thrust, 0.0), lim_t)
                if abs(tx) > lim_q[0] or abs(ty) > lim_q[1] or abs(tz) > lim_q[2]:
                    torque = np.clip(torque, -lim_q, lim_q)
                return (thrust, torque), ""
        if not math.isfinite(float(self.ctrl.e_int.sum())):
            self.ctrl.reset()
        return None, why


class EstimatorLoop(_RejectingLoop):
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

    def __init__(self, params, marker_on_lower_arm: bool = True, fold_meter=None, fold=None):
        """``fold``: the vehicle's ``Fold`` whose range bounds a plausible fold state (None: the
        shipped vehicle's; the estimator is otherwise vehicle-agnostic)."""
        from .estimator import MocapEstimator, StatusLog

        if fold is None:
            from morpho_model.vehicle import load_vehicle
            fold = load_vehicle().fold
        self.alpha_range_rad = fold_state_range_rad(fold)
        self.est = MocapEstimator(params)
        self.marker_on_lower_arm = bool(marker_on_lower_arm)
        self.fold_meter = fold_meter
        self.status_log = StatusLog()
        self.rejections = Rejections()     # every rejected pose but a frozen tracker's (its own status)
        self.events: list[str] = []

    @property
    def stale_s(self) -> float:
        return self.est.params.stale_s

    def on_fold_state(self, alpha_rad: float) -> None:
        if not self.marker_on_lower_arm:
            return
        lo, hi = self.alpha_range_rad
        a = float(alpha_rad)
        if not lo <= a <= hi:      # a wrong alpha/2 would turn every later mocap attitude
            self._reject(("fold_state", a, f"outside the fold range [{lo:.3f}, {hi:.3f}] rad"))
            return
        self.est.set_alpha(a)

    def _t_loop(self) -> float | None:
        return self.est.t

    def on_non_finite(self) -> None:
        self.est.counts["non_finite"] += 1
        self._reject(("mocap_pose", "", "non-finite or invalid message"))

    def on_pose(self, now: float | None, t: float, pos_ned, quat_ned_frd):
        """(estimate to publish or None, why not: '' when published). ``now`` None: the node
        has no clock yet (use_sim_time before the first /clock, when its time reads 0): no
        future-stamp or arrival-age check can be made, the sample is judged on its own (a
        future stamp taken then is given up by the filter's run-behind rule)."""
        ok, why = self.est.on_pose(t, pos_ned, quat_ned_frd, now=now)
        if not ok:
            if not why.startswith("frozen"):
                self._reject(("mocap_pose", pos_ned, f"{why} (stamp {t!r})"))
            return None, f"mocap pose rejected: {why}"
        line = self.rejections.end_of_burst(self.est.t)
        if line is not None:
            self.events.append(line)
        if self.fold_meter is not None:
            self.fold_meter.on_lower_arm(t, quat_ned_frd)
        age = 0.0 if now is None else now - t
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
        if self.rejections.last:
            values["rejected_last"] = self.rejections.last
        if self.rejections.active(self.est.t):
            text = f"{text}; rejecting mocap poses: {self.rejections.last}"
            if level == "ok":
                level = "warn"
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
