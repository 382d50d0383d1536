"""PX4 v1.14/v1.15's multicopter attitude, rate and allocation chain, for the simulated PX4.

Pure numpy, no PX4 code: an independent Python model of what these PX4 sources do (read in
PX4-Autopilot at the v1.15 line, see docs/simulation.md "PX4 v1.14/v1.15 mode"):

* :class:`AngularVelocityFilter` -- ``src/modules/sensors/vehicle_angular_velocity``: the gyro
  low-passed at ``IMU_GYRO_CUTOFF`` and its derivative low-passed at ``IMU_DGYRO_CUTOFF``
  (second-order Butterworth, PX4's ``math::LowPassFilter2p``), the angular acceleration the
  rate controller's D term acts on.
* :class:`AttitudeControl` -- ``src/modules/mc_att_control/AttitudeControl``: reduced
  attitude first (the tilt), the remaining yaw scaled by ``MC_YAW_WEIGHT`` with the yaw
  gain divided by it, ``2 imag(q^-1 q_d)`` times ``MC_*_P``, clipped to ``MC_*RATE_MAX``.
* :class:`RateControl` -- ``src/lib/rate_control/rate_control.cpp`` and
  ``src/modules/mc_rate_control/MulticopterRateControl.cpp``: per axis
  ``torque = K P e + I_int - K D accel + FF rate_sp``; the integrator gains ``K I`` with
  PX4's i_factor ``max(0, 1 - (e / 400 deg/s)^2)``, clamped to ``MC_*_INT_LIM``, updated
  only when not landed, with the error clipped towards the unsaturated side while the
  allocator reports the axis saturated; the yaw torque low-passed at ``MC_YAW_TQ_CUTOFF``.
* :class:`ControlAllocator` -- ``src/modules/control_allocator``: the effectiveness of each
  rotor (``ActuatorEffectivenessRotors``: moment ``CT (p x a) - CT KM a``, thrust ``CT a``,
  all six rows: PX4's multicopter keeps the x/y thrust rows), rows of marginal authority
  (every entry <= 0.05) zeroed, the pseudo-inverse and PX4's normalisation
  (``ControlAllocationPseudoInverse``: one roll/pitch scale from the larger of
  ``sqrt(|col|^2 / (n_nonzero / 2))``, yaw by the column's largest entry, each thrust axis
  by its mean non-zero ``|entry|``; recomputed only on a configuration update), then
  ``ControlAllocationSequentialDesaturation`` (``MC_AIRMODE`` 0, 1, 2) or plain clipping
  (``CA_METHOD`` 0), and the ``control_allocator_status`` the rate controller's
  anti-windup reads (unallocated = setpoint - (B u) * scale, at most every 5 ms).

Everything works in PX4's normalised units: torque setpoints in [-1, 1], the thrust
setpoint along body z (negative = up), motor outputs in [0, 1].
"""
from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

__all__ = ["LowPass2p", "AlphaFilter", "AngularVelocityFilter", "AttitudeControl", "RateControl",
           "ControlAllocator", "ROTORS_MAX", "rotor_param_names"]

ROTORS_MAX = 12                       # ActuatorEffectivenessRotors::NUM_ROTORS_MAX
FLT_EPSILON = 1.1920929e-07
_ROTOR_FIELDS = ("PX", "PY", "PZ", "AX", "AY", "AZ", "CT", "KM")


def rotor_param_names(i: int) -> list[str]:
    return [f"CA_ROTOR{i}_{f}" for f in _ROTOR_FIELDS]


# --- filters -----------------------------------------------------------------------------------

class LowPass2p:
    """Second-order Butterworth low-pass (bilinear transform, direct form II).

    Pass-through when the cutoff is <= 0 or not below half the sample rate, as PX4's
    ``LowPassFilter2p`` disables itself then. ``reset(x)`` starts it settled at ``x``.
    """

    def __init__(self, sample_hz: float, cutoff_hz: float, shape=3):
        self.shape = shape
        self.set_cutoff(sample_hz, cutoff_hz)

    def set_cutoff(self, sample_hz: float, cutoff_hz: float) -> None:
        self.enabled = (sample_hz > 0.0 and math.isfinite(cutoff_hz) and 0.0 < cutoff_hz < 0.5 * sample_hz)
        self._d1 = np.zeros(self.shape)
        self._d2 = np.zeros(self.shape)
        if not self.enabled:
            return
        w = math.tan(math.pi * cutoff_hz / sample_hz)
        k = 2.0 * math.cos(math.pi / 4.0) * w
        c = 1.0 + k + w * w
        self.b0 = w * w / c
        self.b1 = 2.0 * self.b0
        self.b2 = self.b0
        self.a1 = 2.0 * (w * w - 1.0) / c
        self.a2 = (1.0 - k + w * w) / c

    def reset(self, x) -> None:
        x = np.asarray(x, dtype=float)
        if self.enabled:
            d = x / (self.b0 + self.b1 + self.b2)
            self._d1 = d.copy()
            self._d2 = d.copy()

    def apply(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if not self.enabled:
            return x.copy()
        d0 = x - self._d1 * self.a1 - self._d2 * self.a2
        y = d0 * self.b0 + self._d1 * self.b1 + self._d2 * self.b2
        self._d2 = self._d1
        self._d1 = d0
        return y


class AlphaFilter:
    """First-order low-pass ``y += alpha (x - y)``, alpha = dt / (dt + 1 / (2 pi fc)); fc <= 0: pass."""

    def __init__(self, cutoff_hz: float = 0.0):
        self.cutoff_hz = float(cutoff_hz)
        self.state = 0.0

    def reset(self, x: float = 0.0) -> None:
        self.state = float(x)

    def update(self, x: float, dt: float) -> float:
        if self.cutoff_hz > FLT_EPSILON and dt > 0.0:
            tau = 1.0 / (2.0 * math.pi * self.cutoff_hz)
            alpha = dt / (dt + tau)
        else:
            alpha = 1.0
        self.state = self.state + alpha * (float(x) - self.state)
        return self.state


class AngularVelocityFilter:
    """vehicle_angular_velocity: filtered rate (IMU_GYRO_CUTOFF) and its filtered derivative
    (IMU_DGYRO_CUTOFF), from the FC-frame gyro at the control rate."""

    def __init__(self, sample_hz: float, gyro_cutoff_hz: float = 40.0, dgyro_cutoff_hz: float = 30.0):
        self.sample_hz = float(sample_hz)
        self._rate_lp = LowPass2p(sample_hz, gyro_cutoff_hz)
        self._accel_lp = LowPass2p(sample_hz, dgyro_cutoff_hz)
        self._prev = None
        self.rate = np.zeros(3)
        self.accel = np.zeros(3)

    def configure(self, params: Mapping) -> None:
        """New cutoffs (PX4 resets the filters at their current output when they change)."""
        rate, accel = self.rate.copy(), self.accel.copy()
        self._rate_lp.set_cutoff(self.sample_hz, float(params["IMU_GYRO_CUTOFF"]))
        self._accel_lp.set_cutoff(self.sample_hz, float(params["IMU_DGYRO_CUTOFF"]))
        self._rate_lp.reset(rate)
        self._accel_lp.reset(accel)

    def update(self, gyro, dt: float) -> tuple[np.ndarray, np.ndarray]:
        g = np.asarray(gyro, dtype=float)
        if self._prev is None:                 # first sample: settle the filters on it
            self._rate_lp.reset(g)
            self._accel_lp.reset(np.zeros(3))
            self._prev = g.copy()
        raw_accel = (g - self._prev) / dt
        self._prev = g.copy()
        self.rate = self._rate_lp.apply(g)
        self.accel = self._accel_lp.apply(raw_accel)
        return self.rate, self.accel


# --- quaternions (w, x, y, z), Hamilton, body -> world ---------------------------------------------

def _qmul(a, b) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _qinv(q) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]]) / float(np.dot(q, q))


def _qnormalize(q) -> np.ndarray:
    return np.asarray(q, dtype=float) / float(np.linalg.norm(q))


def _qcanonical(q) -> np.ndarray:
    """The quaternion with w >= 0 (the first non-zero component positive)."""
    for v in q:
        if abs(v) > 1e-12:
            return q if v > 0 else -q
    return q


def _qdcm_z(q) -> np.ndarray:
    w, x, y, z = q
    return np.array([2.0 * (w * y + x * z), 2.0 * (y * z - w * x), w * w - x * x - y * y + z * z])


def _qbetween(src, dst) -> np.ndarray:
    """Shortest rotation taking direction ``src`` onto ``dst`` (half-way construction)."""
    src = np.asarray(src, dtype=float)
    dst = np.asarray(dst, dtype=float)
    cr = np.cross(src, dst)
    dt = float(np.dot(src, dst))
    if np.linalg.norm(cr) < 1e-5 and dt < 0.0:      # opposite: any perpendicular axis, 180 deg
        a = np.abs(src)
        if a[0] < a[1]:
            cr = np.array([0.0, src[2], -src[1]]) if a[0] < a[2] else np.array([src[1], -src[0], 0.0])
        else:
            cr = np.array([-src[2], 0.0, src[0]]) if a[1] < a[2] else np.array([src[1], -src[0], 0.0])
        cr = cr / np.linalg.norm(cr)
        w = 0.0
    else:
        w = dt + math.sqrt(float(np.dot(src, src)) * float(np.dot(dst, dst)))
    return _qnormalize(np.array([w, *cr]))


def quat_from_R(R: np.ndarray) -> np.ndarray:
    """(w, x, y, z) of a rotation matrix (body -> world)."""
    R = np.asarray(R, dtype=float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2.0
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2.0
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2.0
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    return _qnormalize(np.array(q))


# --- attitude ------------------------------------------------------------------------------------------

class AttitudeControl:
    """mc_att_control's AttitudeControl (v1.13+): rate setpoint (FC frame) from attitudes.

    The desired thrust axis is reached first; of the remaining rotation about it only the
    fraction ``MC_YAW_WEIGHT`` is commanded, and the yaw gain is ``MC_YAW_P / MC_YAW_WEIGHT``
    so that a small yaw error still sees ``MC_YAW_P``. Rates are clipped to ``MC_*RATE_MAX``.
    """

    def __init__(self, params: Mapping | None = None):
        self.gain = np.array([6.5, 6.5, 2.8 / 0.4])
        self.yaw_w = 0.4
        self.rate_limit = np.radians([220.0, 220.0, 200.0])
        if params is not None:
            self.configure(params)

    def configure(self, params: Mapping) -> None:
        self.yaw_w = min(1.0, max(0.0, float(params["MC_YAW_WEIGHT"])))
        self.gain = np.array([float(params["MC_ROLL_P"]), float(params["MC_PITCH_P"]), float(params["MC_YAW_P"])])
        if self.yaw_w > 1e-4:
            self.gain[2] /= self.yaw_w
        self.rate_limit = np.radians([float(params["MC_ROLLRATE_MAX"]), float(params["MC_PITCHRATE_MAX"]),
                                      float(params["MC_YAWRATE_MAX"])])

    def update(self, q, q_sp, yawspeed_sp: float = 0.0) -> np.ndarray:
        """Rate setpoint [rad/s] for attitude ``q`` and setpoint ``q_sp`` (w, x, y, z, body -> NED)."""
        q = _qnormalize(q)
        qd = _qnormalize(q_sp)
        qd_red = _qbetween(_qdcm_z(q), _qdcm_z(qd))
        if abs(qd_red[1]) > 1.0 - 1e-5 or abs(qd_red[2]) > 1.0 - 1e-5:
            qd_red = qd                         # thrust axes opposite: full attitude, no yaw split
        else:
            qd_red = _qmul(qd_red, q)
        q_mix = _qcanonical(_qmul(_qinv(qd_red), qd))
        w0 = min(1.0, max(-1.0, float(q_mix[0])))
        w3 = min(1.0, max(-1.0, float(q_mix[3])))
        qd = _qmul(qd_red, np.array([math.cos(self.yaw_w * math.acos(w0)), 0.0, 0.0,
                                     math.sin(self.yaw_w * math.asin(w3))]))
        qe = _qcanonical(_qmul(_qinv(q), qd))
        rate_sp = 2.0 * qe[1:] * self.gain
        if math.isfinite(yawspeed_sp):
            rate_sp = rate_sp + _qdcm_z(_qinv(q)) * yawspeed_sp
        return np.clip(rate_sp, -self.rate_limit, self.rate_limit)


# --- rate controller ------------------------------------------------------------------------------------

class RateControl:
    """mc_rate_control + lib/rate_control (v1.14/v1.15). See the module docstring.

    :meth:`configure` applies a parameter update: new P, I, D (each times K), FF, limits and
    yaw torque cutoff; the integrator is kept. :meth:`update` returns the torque setpoint.
    """

    _AXES = (("ROLLRATE", "RR"), ("PITCHRATE", "PR"), ("YAWRATE", "YR"))

    def __init__(self, params: Mapping | None = None):
        self.p = np.array([0.15, 0.15, 0.2])
        self.i = np.array([0.2, 0.2, 0.1])
        self.d = np.array([0.003, 0.003, 0.0])
        self.ff = np.zeros(3)
        self.int_lim = np.full(3, 0.3)
        self.yaw_lpf = AlphaFilter(2.0)
        self.integral = np.zeros(3)
        self.sat_pos = np.zeros(3, dtype=bool)
        self.sat_neg = np.zeros(3, dtype=bool)
        if params is not None:
            self.configure(params)

    def configure(self, params: Mapping) -> None:
        g = lambda n: float(params[n])  # noqa: E731
        k = np.array([g(f"MC_{a}_K") for a, _ in self._AXES])
        self.p = k * np.array([g(f"MC_{a}_P") for a, _ in self._AXES])
        self.i = k * np.array([g(f"MC_{a}_I") for a, _ in self._AXES])
        self.d = k * np.array([g(f"MC_{a}_D") for a, _ in self._AXES])
        self.ff = np.array([g(f"MC_{a}_FF") for a, _ in self._AXES])
        self.int_lim = np.array([g(f"MC_{s}_INT_LIM") for _, s in self._AXES])
        self.yaw_lpf.cutoff_hz = g("MC_YAW_TQ_CUTOFF") if "MC_YAW_TQ_CUTOFF" in params else 0.0

    def reset_integral(self) -> None:
        self.integral = np.zeros(3)

    def reset(self) -> None:
        """Integrator and yaw torque filter to zero (the state while disarmed)."""
        self.reset_integral()
        self.yaw_lpf.reset(0.0)

    def set_saturation(self, positive, negative) -> None:
        self.sat_pos = np.asarray(positive, dtype=bool).copy()
        self.sat_neg = np.asarray(negative, dtype=bool).copy()

    def update(self, rate, rate_sp, accel, dt: float, landed: bool) -> np.ndarray:
        rate = np.asarray(rate, dtype=float)
        rate_sp = np.where(np.isfinite(rate_sp), rate_sp, rate)      # NaN axis: hold its rate
        err = rate_sp - rate
        torque = self.p * err + self.integral - self.d * np.asarray(accel, dtype=float) + self.ff * rate_sp
        if not landed:
            self._integrate(err, dt)
        torque[2] = self.yaw_lpf.update(torque[2], dt)
        return np.where(np.isfinite(torque), torque, 0.0)

    def _integrate(self, err: np.ndarray, dt: float) -> None:
        e = err.copy()
        e = np.where(self.sat_pos, np.minimum(e, 0.0), e)
        e = np.where(self.sat_neg, np.maximum(e, 0.0), e)
        i_factor = np.maximum(0.0, 1.0 - (e / math.radians(400.0)) ** 2)
        new = self.integral + i_factor * self.i * e * dt
        ok = np.isfinite(new)
        self.integral = np.where(ok, np.clip(new, -self.int_lim, self.int_lim), self.integral)


# --- control allocation ---------------------------------------------------------------------------------

class ControlAllocator:
    """control_allocator for a multirotor (v1.14/v1.15). See the module docstring.

    :meth:`configure` is a CONFIGURATION_UPDATE (new CA_* geometry: effectiveness,
    pseudo-inverse, normalisation scale); :meth:`allocate` takes ``c`` = [roll, pitch, yaw,
    thrust_x, thrust_y, thrust_z] and returns the motor outputs in [0, 1], one per
    configured rotor. ``thrust_3d=False`` drops the x/y thrust rows (what a tiltrotor's
    ``three_dimensional_thrust_disabled`` does; a multirotor keeps them) -- for comparisons.
    """

    STATUS_PERIOD_S = 0.005

    def __init__(self, params: Mapping | None = None, thrust_3d: bool = True):
        self.thrust_3d = bool(thrust_3d)
        self.n = 0
        self.B = np.zeros((6, 0))
        self.mix = np.zeros((0, 6))
        self.scale = np.ones(6)
        self.method = 2
        self.airmode = 0
        self.u = np.zeros(0)
        self.control_sp = np.zeros(6)
        self.unallocated = np.zeros(6)
        self.torque_achieved = True
        self._last_status_t = -math.inf
        self.status_seq = 0
        if params is not None:
            self.configure(params)

    # configuration ------------------------------------------------------------------------
    def effectiveness(self, params: Mapping) -> np.ndarray:
        """ActuatorEffectivenessRotors: 6 x n (moment rows, thrust rows), before row pruning."""
        n = max(0, min(ROTORS_MAX, int(round(float(params["CA_ROTOR_COUNT"])))))
        B = np.zeros((6, n))
        for i in range(n):
            px, py, pz, ax, ay, az, ct, km = (float(params[k]) for k in rotor_param_names(i))
            a = np.array([ax, ay, az])
            na = float(np.linalg.norm(a))
            if not na > FLT_EPSILON or abs(ct) < FLT_EPSILON:
                continue                                  # bad axis or no thrust: zero column
            a = a / na
            p = np.array([px, py, pz])
            B[:3, i] = ct * np.cross(p, a) - ct * km * a
            B[3:, i] = ct * a
        if not self.thrust_3d:
            B[3:5] = 0.0
        return B

    def configure(self, params: Mapping) -> None:
        B = self.effectiveness(params)
        for r in range(6):                                # marginal authority: drop the axis
            if B.shape[1] and np.all(np.abs(B[r]) <= 0.05):
                B[r] = 0.0
        self.B = B
        self.n = B.shape[1]
        self.method = int(round(float(params.get("CA_METHOD", 2))))
        self.airmode = int(round(float(params.get("MC_AIRMODE", 0))))
        raw = np.linalg.pinv(B) if self.n else np.zeros((0, 6))
        self.scale = self._scale(raw)                     # configuration update: new scale
        self.mix = self._normalize(raw)
        if self.u.shape != (self.n,):
            self.u = np.zeros(self.n)

    def _scale(self, mix: np.ndarray) -> np.ndarray:
        s = np.ones(6)
        if not self.n:
            return s
        norms = []
        for col in (0, 1):
            nz = int(np.sum(np.abs(mix[:, col]) > 1e-3))
            norms.append(math.sqrt(float(mix[:, col] @ mix[:, col]) / (nz / 2.0)) if nz else 1.0)
        s[0] = s[1] = max(norms)
        s[2] = float(mix[:, 2].max())
        s[5] = 1.0
        for axis in (5, 4, 3):                            # z first: x and y fall back to it
            a = np.abs(mix[:, axis])
            nz = a > FLT_EPSILON
            s[axis] = float(a[nz].mean()) if nz.any() else s[5]
        return s

    def _normalize(self, mix: np.ndarray) -> np.ndarray:
        m = mix.copy()
        if self.scale[0] > FLT_EPSILON:
            m[:, 0] /= self.scale[0]
            m[:, 1] /= self.scale[1]
        if self.scale[2] > FLT_EPSILON:
            m[:, 2] /= self.scale[2]
        if self.scale[3] > FLT_EPSILON:
            m[:, 3:] /= self.scale[3:]
        m[np.abs(m) < 1e-3] = 0.0
        return m

    # allocation -------------------------------------------------------------------------------
    def allocate(self, c) -> np.ndarray:
        c = np.asarray(c, dtype=float).copy()
        c[~np.isfinite(c)] = 0.0
        self.control_sp = c
        m = self.mix
        if not self.n:
            self.u = np.zeros(0)
            return self.u
        if self.method == 0:                              # pseudo-inverse, then clipping
            u = m @ c
        elif self.airmode == 2:
            u = m @ c
            self._desaturate(u, m[:, 5])
            self._desaturate(u, m[:, 2])
        else:
            u = m[:, [0, 1, 3, 4, 5]] @ c[[0, 1, 3, 4, 5]]
            if self.airmode == 1:
                self._desaturate(u, m[:, 5])
            else:
                self._desaturate(u, m[:, 5], increase_only=True)   # only ever reduce thrust
                self._desaturate(u, m[:, 0])
                self._desaturate(u, m[:, 1])
            u += m[:, 2] * c[2]                           # yaw last, 15 % headroom above full
            self._desaturate(u, m[:, 2], hi=1.15)
            self._desaturate(u, m[:, 5], increase_only=True)
        self.u = np.clip(u, 0.0, 1.0)
        return self.u

    @staticmethod
    def _gain(vec, u, lo: float, hi: float) -> float:
        k_min = k_max = 0.0
        for v, x in zip(vec, u):
            if abs(v) < 0.2:                              # weak actuator: not used to desaturate
                continue
            if x < lo:
                k = (lo - x) / v
                k_min, k_max = min(k_min, k), max(k_max, k)
            if x > hi:
                k = (hi - x) / v
                k_min, k_max = min(k_min, k), max(k_max, k)
        return k_min + k_max

    def _desaturate(self, u: np.ndarray, vec: np.ndarray, increase_only: bool = False,
                    lo: float = 0.0, hi: float = 1.0) -> None:
        k = self._gain(vec, u, lo, hi)
        if increase_only and k < 0.0:
            return
        u += k * vec
        u += 0.5 * self._gain(vec, u, lo, hi) * vec

    # status ---------------------------------------------------------------------------------------
    def allocated(self) -> np.ndarray:
        """(B u) * scale: what the outputs achieve, in the setpoint's normalised units."""
        return (self.B @ self.u) * self.scale if self.n else np.zeros(6)

    def status(self, t: float):
        """control_allocator_status if one is due at ``t`` (at most every 5 ms), else None:
        (positive, negative) torque saturation flags as mc_rate_control derives them."""
        if t - self._last_status_t < self.STATUS_PERIOD_S - 1e-9:
            return None
        self._last_status_t = t
        self.status_seq += 1
        self.unallocated = self.control_sp - self.allocated()
        tq = self.unallocated[:3]
        self.torque_achieved = bool(float(tq @ tq) < 1e-6)
        pos = np.zeros(3, dtype=bool)
        neg = np.zeros(3, dtype=bool)
        if not self.torque_achieved:
            pos = tq > FLT_EPSILON
            neg = tq < -FLT_EPSILON
        return pos, neg
