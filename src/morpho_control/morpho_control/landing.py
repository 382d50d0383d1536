"""The safe descent's two estimators, without ROS: vertical speed from the IMU, and touchdown.

When the attitude setpoints stop (mocap lost, position controller gone), the attitude loop
flies a damped descent on the IMU alone (:class:`morpho_control.loops.AttitudeLoop`). It
needs the vertical speed, and it must know when it is on the ground.

:class:`ImuVelocity` integrates the accelerometer's specific force plus gravity (NED).
Integration alone drifts with the accelerometer bias and the attitude estimate's offset
(0.03 m/s^2 and 0.3 deg are typical residuals: 0.5 m/s and 0.8 m/s after 16 s, the descent
from 8 m), so while the setpoints flow it learns that bias from the odometry velocity each
setpoint carries: over a window ``W`` the integral of the measured acceleration minus the
change of the measured velocity is ``bias * W``. The descent then starts from the last
measured velocity, not from zero, and integrates ``a - bias``; the loop uses it to hold the
descent rate and to damp the horizontal drift.

:class:`TouchdownDetector` follows PX4's multicopter land detector
(``src/modules/land_detector/MulticopterLandDetector.cpp``): three stages, each held for a
third of ``LNDMC_TRIG_TIME`` (1 s):

1. *ground contact*: descending is commanded but the vertical speed stays below
   ``LNDMC_Z_VEL_MAX`` (0.25 m/s), after the vehicle was seen descending faster (or,
   when it never was -- the descent began on the ground -- after ``settle_s``): a descent
   begun in a hover passes through zero speed, which is no contact;
2. *maybe landed*: ground contact and the thrust at the low level (the loop spools the
   thrust down once in contact: on the ground that changes nothing, in the air the
   vehicle starts to fall, which the accelerometer sees and which cancels the detection),
   and rotation below ``LNDMC_ROT_MAX`` (20 deg/s);
3. *landed*: then idle thrust, for PX4 to disarm (COM_DISARM_LAND).
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np

from .plausibility import ACCEL_MAX_MPS2, TRACK_SPEED_MAX_MPS

__all__ = ["ImuVelocity", "TouchdownDetector", "DESCENDING", "GROUND_CONTACT", "MAYBE_LANDED", "LANDED"]

DESCENDING, GROUND_CONTACT, MAYBE_LANDED, LANDED = "descending", "ground_contact", "maybe_landed", "landed"


class ImuVelocity:
    """Velocity (NED) from the accelerometer, its bias learnt from odometry (module docstring).

    ``on_accel(t, a_ned)`` for every IMU sample (``a_ned``: specific force + gravity, NED,
    m/s^2); ``on_velocity(t, vel_ned)`` for every measured velocity while flying normally;
    ``start(t)`` when the descent begins; :attr:`vel_ned` is the estimate, :attr:`vz_mps` its
    vertical (down +) part.

    Only validated state is stored (the safe output is computed from nothing else): a
    velocity sample that is non-finite or faster than ``max_speed_mps``, an acceleration
    non-finite or beyond ``max_accel_mps2`` on an axis (default: a 16 g IMU reading on all
    three axes, rotated, plus gravity), or a stamp that is not finite is ignored and
    counted in :attr:`rejected`; a learnt bias beyond ``max_bias_mps2`` on an axis is not
    used (zero instead: integration without bias correction drifts, a wrong bias of that
    size would be worse), and the velocity the descent starts from and integrates is kept
    within ``max_speed_mps``.
    """

    #: 1 m/s^2 (~0.1 g) per axis: ten times a calibrated MEMS accelerometer's bias plus a
    #: 0.3 deg attitude offset (module docstring); beyond it the learnt value is no bias.
    MAX_BIAS_MPS2 = 1.0

    def __init__(self, bias_window_s: float = 5.0, max_step_s: float = 0.05, max_speed_mps: float = TRACK_SPEED_MAX_MPS,
                 max_accel_mps2: float = math.sqrt(3.0) * ACCEL_MAX_MPS2 + 9.81):
        if not bias_window_s > 0.0:
            raise ValueError(f"bias_window_s must be > 0, got {bias_window_s!r}")
        self.window_s = float(bias_window_s)
        self.max_step_s = float(max_step_s)
        self.max_speed_mps = float(max_speed_mps)
        self.max_accel_mps2 = float(max_accel_mps2)
        self.max_bias_mps2 = self.MAX_BIAS_MPS2
        self.rejected = {"velocity": 0, "accel": 0, "bias": 0, "start_velocity": 0}
        self._t_acc: float | None = None
        self._int_a = np.zeros(3)     # integral of a since the first sample [m/s]
        self._hist: deque = deque()   # (t, integral at t, velocity measured at t)
        self.bias_mps2 = np.zeros(3)
        self.vel_ned = np.zeros(3)
        self.active = False

    @property
    def vz_mps(self) -> float:
        return float(self.vel_ned[2])

    def _speed_ok(self, v) -> bool:
        x, y, z = v
        return math.hypot(x, y, z) <= self.max_speed_mps      # False for NaN too, no overflow

    def on_accel(self, t: float, a_ned) -> None:
        ax, ay, az = a_ned
        lim = self.max_accel_mps2
        if not (math.isfinite(t) and abs(ax) <= lim and abs(ay) <= lim and abs(az) <= lim):
            self.rejected["accel"] += 1
            return
        if self._t_acc is not None:
            dt = min(max(t - self._t_acc, 0.0), self.max_step_s)   # a gap is not integrated as if it lasted
            self._int_a = self._int_a + a_ned * dt
            if self.active:
                self.vel_ned = self.vel_ned + (a_ned - self.bias_mps2) * dt
                if not self._speed_ok(self.vel_ned):       # integrated drift: never beyond the plausible
                    self.vel_ned = self.vel_ned * (self.max_speed_mps / float(np.linalg.norm(self.vel_ned)))
        self._t_acc = t

    def on_velocity(self, t: float, vel_ned) -> None:
        h = self._hist
        if self.active or (h and t <= h[-1][0]):
            return
        v = np.array(vel_ned, dtype=float)
        if v.shape != (3,) or not (math.isfinite(t) and self._speed_ok(v)):
            self.rejected["velocity"] += 1
            return
        h.append((t, self._int_a, v))
        while len(h) > 2 and t - h[1][0] >= self.window_s:
            h.popleft()

    def bias_estimate(self) -> np.ndarray:
        """(integral of a - change of measured velocity) / span, over the window; 0 until half of it is seen."""
        h = self._hist
        if len(h) < 2:
            return np.zeros(3)
        (t0, a0, v0), (t1, a1, v1) = h[0], h[-1]
        span = t1 - t0
        if span < 0.5 * self.window_s:
            return np.zeros(3)
        return ((a1 - a0) - (v1 - v0)) / span

    def start(self, t: float) -> None:
        """Begin the descent at ``t``: from the last measured velocity, with the bias frozen."""
        bias = self.bias_estimate()
        if not float(np.max(np.abs(bias))) <= self.max_bias_mps2:
            self.rejected["bias"] += 1
            bias = np.zeros(3)
        self.bias_mps2 = bias
        if self._hist:
            t_v, a_v, vel_v = self._hist[-1]
            # the accelerometer has run on since the last measurement
            since = max(0.0, (self._t_acc if self._t_acc is not None else t_v) - t_v)
            self.vel_ned = vel_v + (self._int_a - a_v) - self.bias_mps2 * since
            if not self._speed_ok(self.vel_ned):
                self.rejected["start_velocity"] += 1
                self.vel_ned = vel_v.copy()         # validated on the way in
        else:
            self.vel_ned = np.zeros(3)
        self.active = True

    def stop(self) -> None:
        """Setpoints are back: learn again from fresh measurements."""
        self.active = False
        self._hist.clear()


class TouchdownDetector:
    """PX4-style three-stage land detection for the safe descent (module docstring).

    ``update(t, vz_mps, thrust_fraction, rate_rad_s, a_down_mps2)`` per IMU sample during
    the descent returns the stage; ``thrust_fraction`` is the commanded thrust over the
    weight, ``rate_rad_s`` the largest body rate, ``a_down_mps2`` the bias-corrected
    vertical acceleration.
    """

    def __init__(self, trigger_time_s: float = 1.0, vz_max_mps: float = 0.25,
                 rot_max_rad_s: float = math.radians(20.0), low_thrust_fraction: float = 0.3,
                 fall_accel_mps2: float = 2.0, settle_s: float = 2.0):
        self.settle_s = float(settle_s)
        self.stage_s = float(trigger_time_s) / 3.0
        self.vz_max = float(vz_max_mps)
        self.rot_max = float(rot_max_rad_s)
        self.low_thrust = float(low_thrust_fraction)
        self.fall_accel = float(fall_accel_mps2)
        self.reset()

    def reset(self, t: float | None = None) -> None:
        """Back to descending; with ``t``, a new descent begins at ``t``."""
        self.stage = DESCENDING
        self._since: float | None = None   # the current stage's conditions have held since
        if t is not None or not hasattr(self, "_t0"):
            self._t0 = t
            self._seen_descent = False

    def _hold(self, t: float, ok: bool) -> bool:
        if not ok:
            self._since = None
            return False
        if self._since is None:
            self._since = t
        return t - self._since >= self.stage_s

    def update(self, t: float, vz_mps: float, thrust_fraction: float, rate_rad_s: float,
               a_down_mps2: float) -> str:
        if self.stage == LANDED:
            return self.stage
        if self.stage != DESCENDING and (a_down_mps2 > self.fall_accel or abs(vz_mps) > self.vz_max):
            self.reset()                    # falling or moving: still in the air
            return self.stage
        if self._t0 is None:
            self._t0 = t
        if vz_mps > self.vz_max:
            self._seen_descent = True
        if self.stage == DESCENDING:
            may = self._seen_descent or t - self._t0 >= self.settle_s
            if self._hold(t, may and abs(vz_mps) < self.vz_max):
                self.stage, self._since = GROUND_CONTACT, None
        elif self.stage == GROUND_CONTACT:
            if self._hold(t, thrust_fraction <= self.low_thrust and rate_rad_s < self.rot_max):
                self.stage, self._since = MAYBE_LANDED, None
        elif self.stage == MAYBE_LANDED:
            if self._hold(t, thrust_fraction <= self.low_thrust and rate_rad_s < self.rot_max):
                self.stage = LANDED
        return self.stage
