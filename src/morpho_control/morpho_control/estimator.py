"""Motion-capture state estimator: pose samples -> position, velocity, attitude, rates. Pure numpy.

The paper's position controller uses the position and velocity "estimated by the motion
capture cameras" (section III-A). This is the functional core of the ``state_estimator``
node (and of the simulator's closed loop):

* position/velocity: a per-axis constant-velocity Kalman filter (discrete white-noise
  acceleration: a constant acceleration of 1 sigma ``accel_noise_mps2`` over each
  interval, measurement noise ``pos_noise_m``); the three axes share one 2x2
  covariance. The filter runs in measurement time; :meth:`MocapEstimator.estimate`
  extrapolates to the asked time (latency compensation, coasting through dropouts) and
  the position variance grows while it does;
* outliers: an innovation beyond ``gate_sigma`` standard deviations *and* farther than
  ``jump_m`` is rejected; ``reinit_after`` consecutive outliers mean the object really
  moved (or the tracker re-acquired it elsewhere): the filter restarts there;
* a frozen tracker (``freeze_samples`` bit-identical poses in a row) is reported as
  ``frozen`` -- real mocap always jitters;
* status by sample age: ``ok`` (<= ``predict_s``), ``predicting`` (<= ``stale_s``), ``stale``;
* the rigid body is defined on the lower arm (with the flight controller), whose frame is
  the body frame yawed by +alpha/2: R_body = R_marker Rz(alpha/2)^T (corrected eq. 18,
  see :mod:`morpho_control.frames`); :meth:`set_alpha` gives the current fold angle;
* body rates from successive attitudes, omega = log(R_prev^T R)/dt, first-order filtered
  with ``omega_filter_tau_s``.

Tests: src/morpho_control/test/test_estimator.py; the node: state_estimator_node.py.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .frames import R_body_from_imu, R_to_quat_xyzw, quat_xyzw_to_R

__all__ = ["STATUS_UNINITIALISED", "STATUS_OK", "STATUS_PREDICTING", "STATUS_STALE",
           "STATUS_FROZEN", "EstimatorParams", "Estimate", "MocapEstimator", "StatusLog"]

STATUS_UNINITIALISED = "uninitialised"
STATUS_OK = "ok"
STATUS_PREDICTING = "predicting"
STATUS_STALE = "stale"
STATUS_FROZEN = "frozen"
#: The diagnostic level of each status (morpho_msgs_py.status_pub): no pose yet is STALE
#: (nothing to judge), a bridged dropout WARN, odometry stopped ERROR.
STATUS_LEVEL = {STATUS_UNINITIALISED: "stale", STATUS_OK: "ok", STATUS_PREDICTING: "warn",
                STATUS_STALE: "error", STATUS_FROZEN: "error"}


@dataclass(frozen=True)
class EstimatorParams:
    pos_noise_m: float = 0.002          # mocap position noise, 1 sigma
    accel_noise_mps2: float = 4.0       # process noise: 1 sigma acceleration, constant over each interval
    gate_sigma: float = 6.0             # outlier gate, innovation standard deviations
    jump_m: float = 0.15                # never reject a sample closer than this to the prediction
    reinit_after: int = 10              # consecutive outliers before re-initialising
    freeze_samples: int = 25            # identical poses in a row that mean a frozen tracker
    predict_s: float = 0.02             # sample age beyond which the estimate is a prediction
    stale_s: float = 0.25               # sample age beyond which the estimate is stale
    omega_filter_tau_s: float = 0.02    # time constant of the body-rate filter

    def __post_init__(self):
        for name in ("pos_noise_m", "accel_noise_mps2", "gate_sigma", "jump_m", "predict_s",
                     "stale_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"EstimatorParams.{name} must be a positive finite number, got {v!r}")
        tau = self.omega_filter_tau_s
        if isinstance(tau, bool) or not isinstance(tau, (int, float)) or not math.isfinite(tau) or tau < 0:
            raise ValueError(f"EstimatorParams.omega_filter_tau_s must be >= 0, got {tau!r}")
        for name, lo in (("reinit_after", 1), ("freeze_samples", 2)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ValueError(f"EstimatorParams.{name} must be an integer >= {lo}, got {v!r}")
        if self.stale_s <= self.predict_s:
            raise ValueError(f"EstimatorParams.stale_s ({self.stale_s}) must exceed "
                             f"predict_s ({self.predict_s})")


@dataclass(frozen=True)
class Estimate:
    t: float
    status: str
    pos_ned: np.ndarray
    vel_ned: np.ndarray
    quat_xyzw: np.ndarray     # body (arms' midline) FRD -> NED
    omega_frd: np.ndarray     # body rates
    pos_var_m2: float
    vel_var: float
    age_s: float


def _log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector of R (axis * angle), robust near 0 and pi."""
    c = max(-1.0, min(1.0, 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)))
    angle = math.acos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-6:
        return 0.5 * w
    if math.pi - angle < 1e-4:
        # near pi: axis from the symmetric part
        M = 0.5 * (R + np.eye(3))
        axis = M[:, int(np.argmax(np.diag(M)))]
        axis /= np.linalg.norm(axis)
        return axis * angle
    return w * (angle / (2.0 * math.sin(angle)))


class MocapEstimator:
    """See the module docstring. ``on_pose`` -> (accepted, reason); ``estimate(t)`` -> Estimate."""

    def __init__(self, params: EstimatorParams | None = None):
        self.params = params if params is not None else EstimatorParams()
        self.alpha_rad = 0.0
        self.counts = {"accepted": 0, "non_finite": 0, "outlier": 0, "reinit": 0,
                       "frozen": 0, "out_of_order": 0}
        self.reset()

    def reset(self) -> None:
        self.t = None
        self.pos = np.zeros(3)
        self.vel = np.zeros(3)
        self.P = np.zeros((2, 2))
        self.R_body = np.eye(3)
        self.omega = np.zeros(3)
        self._outliers = 0
        self._last_raw = None
        self._same = 0

    def set_alpha(self, alpha_rad: float) -> None:
        """Fold angle used to turn the lower-arm marker's attitude into the body attitude."""
        a = float(alpha_rad)
        if math.isfinite(a):
            self.alpha_rad = a

    # -- filter ------------------------------------------------------------------------
    def _init(self, t: float, pos: np.ndarray, R_body: np.ndarray) -> None:
        p = self.params
        self.t = t
        self.pos = pos.copy()
        self.vel = np.zeros(3)
        self.P = np.array([[p.pos_noise_m ** 2, 0.0], [0.0, 1.0]])
        self.R_body = R_body
        self.omega = np.zeros(3)
        self._outliers = 0

    def _predict_cov(self, dt: float) -> np.ndarray:
        # Discrete white-noise acceleration: a constant acceleration of 1 sigma
        # ``accel_noise_mps2`` over each interval, Q = sigma^2 G G^T, G = [dt^2/2, dt].
        q = self.params.accel_noise_mps2 ** 2
        P = self.P
        p00 = P[0, 0] + dt * (2.0 * P[0, 1] + dt * P[1, 1]) + q * dt ** 4 / 4.0
        p01 = P[0, 1] + dt * P[1, 1] + q * dt ** 3 / 2.0
        p11 = P[1, 1] + q * dt ** 2
        return np.array([[p00, p01], [p01, p11]])

    def on_pose(self, t: float, pos_ned, quat_xyzw) -> tuple[bool, str]:
        """Offer one mocap sample (stamp s, NED position, marker quaternion FRD -> NED)."""
        try:
            t = float(t)
            z = np.asarray(pos_ned, dtype=float).reshape(3)
            q = np.asarray(quat_xyzw, dtype=float).reshape(4)
        except (TypeError, ValueError):
            self.counts["non_finite"] += 1
            return False, "non-finite or invalid pose"
        qn = float(np.linalg.norm(q)) if np.all(np.isfinite(q)) else 0.0
        if not (math.isfinite(t) and np.all(np.isfinite(z)) and qn > 1e-6):
            self.counts["non_finite"] += 1
            return False, "non-finite or invalid pose"
        p = self.params
        raw = (t, *z.tolist(), *(q / qn).tolist())
        # frozen tracker: identical poses in a row (the stamp may advance)
        if self._last_raw is not None and raw[1:] == self._last_raw[1:]:
            self._same += 1
        else:
            self._same = 1
        self._last_raw = raw
        if self._same >= p.freeze_samples:
            self.counts["frozen"] += 1
            return False, "frozen tracker (identical poses)"

        R_body = R_body_from_imu(quat_xyzw_to_R(q), self.alpha_rad)
        if self.t is None or t - self.t > p.stale_s:
            self._init(t, z, R_body)
            self.counts["accepted"] += 1
            return True, "initialised"
        dt = t - self.t
        if dt <= 0.0:
            self.counts["out_of_order"] += 1
            return False, "out-of-order or repeated stamp"

        P = self._predict_cov(dt)
        pos_pred = self.pos + self.vel * dt
        innov = z - pos_pred
        s = P[0, 0] + p.pos_noise_m ** 2
        if (float(np.max(np.abs(innov))) > p.gate_sigma * math.sqrt(s)
                and float(np.linalg.norm(innov)) > p.jump_m):
            self._outliers += 1
            if self._outliers >= p.reinit_after:
                self.counts["reinit"] += 1
                self._init(t, z, R_body)
                self.counts["accepted"] += 1
                return True, "re-initialised after persistent outliers"
            self.counts["outlier"] += 1
            return False, f"outlier: innovation {np.linalg.norm(innov):.3f} m"
        self._outliers = 0
        k0, k1 = P[0, 0] / s, P[0, 1] / s
        self.pos = pos_pred + k0 * innov
        self.vel = self.vel + k1 * innov
        self.P = np.array([[(1.0 - k0) * P[0, 0], (1.0 - k0) * P[0, 1]],
                           [(1.0 - k0) * P[0, 1], P[1, 1] - k1 * P[0, 1]]])
        w = _log_so3(self.R_body.T @ R_body) / dt
        a = dt / (p.omega_filter_tau_s + dt)
        self.omega = self.omega + a * (w - self.omega)
        self.R_body = R_body
        self.t = t
        self.counts["accepted"] += 1
        return True, "ok"

    def estimate(self, t: float) -> Estimate:
        """State at time ``t`` (extrapolated from the last accepted sample)."""
        if self.t is None:
            return Estimate(float(t), STATUS_UNINITIALISED, np.zeros(3), np.zeros(3),
                            np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), math.inf, math.inf,
                            math.inf)
        p = self.params
        age = max(0.0, float(t) - self.t)
        if self._same >= p.freeze_samples:
            status = STATUS_FROZEN
        elif age <= p.predict_s:
            status = STATUS_OK
        elif age <= p.stale_s:
            status = STATUS_PREDICTING
        else:
            status = STATUS_STALE
        P = self._predict_cov(age) if age > 0.0 else self.P
        pos = self.pos + self.vel * age
        return Estimate(float(t), status, pos, self.vel.copy(), R_to_quat_xyzw(self.R_body),
                        self.omega.copy(), float(P[0, 0]), float(P[1, 1]), age)


class StatusLog:
    """Which status changes of the estimator are worth a log line.

    ``ok`` <-> ``predicting`` flips all the time in normal tracking: a 120 Hz tracker with
    10 ms latency delivers samples 10-18 ms old, and scheduling jitter pushes some past
    ``predict_s`` (0.02 s). A gap-course run logged about 900 such lines. So a prediction
    is logged only when it ends after at least ``bridged_log_s`` ("a gap bridged"), or
    when it turns into something worse. Every change into or out of ``stale``, ``frozen``
    or ``uninitialised`` is logged, as before.
    """

    TRACKING = (STATUS_OK, STATUS_PREDICTING)

    def __init__(self, bridged_log_s: float = 0.1):
        self.bridged_log_s = bridged_log_s
        self.status: str | None = None
        self.predicting_since: float | None = None

    def update(self, t: float, status: str, age_s: float) -> tuple[str, str] | None:
        """(level 'info' | 'warn', text) to log for this status at time ``t``, or None."""
        prev, self.status = self.status, status
        if status == prev:
            return None
        if status == STATUS_PREDICTING:
            self.predicting_since = t
            if prev in self.TRACKING:
                return None                      # a late sample, most likely; decided when it ends
            return "warn", f"mocap status: {status} (age {age_s:.3f} s)"
        since, self.predicting_since = self.predicting_since, None
        if status == STATUS_OK:
            if prev == STATUS_PREDICTING:      # (entering predicting set ``since``)
                if t - since >= self.bridged_log_s:
                    return "info", f"mocap status: ok after {t - since:.3f} s bridged by prediction"
                return None
            return "info", f"mocap status: {status} (age {age_s:.3f} s)"
        return "warn", f"mocap status: {status} (age {age_s:.3f} s)"
