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
* implausible samples (:mod:`morpho_control.plausibility`): a position outside the 1 km
  volume, a quaternion whose norm is not ~1, or a stamp more than ``FUTURE_STAMP_MAX_S`` ahead of the caller's clock (``now``),
  is rejected and counted, never adopted (a stamp adopted from 60 s ahead made every later
  sample "out of order");
* outliers: an innovation beyond ``gate_sigma`` standard deviations *and* farther than
  ``jump_m`` is rejected; the filter restarts on the outliers only after ``reinit_after``
  consecutive ones that form one track (each within ``max_speed_mps`` x interval +
  ``jump_m`` of the previous and of the first): the object really moved, or the tracker
  re-acquired it elsewhere. An isolated jump or scattered outliers never restart it;
* a run of ``reinit_after`` samples in order among themselves (one track, as above) but
  all older than the filter's time means the filter's time is wrong (a future stamp taken
  where no clock could refuse it): the filter restarts on them;
* a dropout (no sample for ``stale_s``) restarts the filter on the next sample, unless
  outliers were rejected since the last accepted one: then only their consistent track does;
* a frozen tracker (``freeze_samples`` bit-identical poses in a row) is reported as
  ``frozen`` -- real mocap always jitters;
* status by sample age: ``ok`` (<= ``predict_s``), ``predicting`` (<= ``stale_s``), ``stale``;
* the rigid body is defined on the lower arm (with the flight controller), whose frame is
  the body frame yawed by +alpha/2: R_body = R_marker Rz(alpha/2)^T (corrected eq. 18,
  see :mod:`morpho_model.frames`); :meth:`set_alpha` gives the current fold angle;
* body rates from successive attitudes, omega = log(R_prev^T R)/dt, first-order filtered
  with ``omega_filter_tau_s``;
* the fold measured (optional, :class:`ArmFoldMeter`): with a second rigid body on the upper
  arm, alpha is the relative yaw of the two arm bodies about the joint axis
  (:func:`fold_angle_from_arm_attitudes`); the servo is open loop, so this is the only
  direct observation of the arm angle.

Tests: src/morpho_control/test/test_estimator.py; the node: state_estimator_node.py.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from morpho_model.frames import R_body_from_imu, R_to_quat_xyzw, quat_xyzw_to_R

from .plausibility import FUTURE_STAMP_MAX_S, POSITION_MAX_M, QUAT_NORM_TOL, TRACK_SPEED_MAX_MPS

__all__ = ["STATUS_UNINITIALISED", "STATUS_OK", "STATUS_PREDICTING", "STATUS_STALE",
           "STATUS_FROZEN", "EstimatorParams", "Estimate", "MocapEstimator", "StatusLog",
           "fold_angle_from_arm_attitudes", "ArmFoldMeter", "FoldMeasurement", "FOLD_STATUS_LEVEL"]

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
    # fastest plausible motion between two samples of one track (a re-acquired body)
    max_speed_mps: float = TRACK_SPEED_MAX_MPS

    def __post_init__(self):
        for name in ("pos_noise_m", "accel_noise_mps2", "gate_sigma", "jump_m", "predict_s",
                     "stale_s", "max_speed_mps"):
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
                       "frozen": 0, "out_of_order": 0, "implausible": 0, "future_stamp": 0}
        self.reset()

    def reset(self) -> None:
        self.t = None
        self.pos = np.zeros(3)
        self.vel = np.zeros(3)
        self.P = np.zeros((2, 2))
        self.R_body = np.eye(3)
        self.omega = np.zeros(3)
        self._cand = None       # outlier track: [t_first, z_first, t_last, z_last, n]
        self._behind = None     # track of samples older than self.t, same layout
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
        self._cand = None
        self._behind = None

    def _track(self, track, t: float, z: np.ndarray):
        """``track`` extended by the sample (t, z) if it is one more sample of the same moving
        body (later, within max_speed x interval + jump_m of its last and of its first
        sample), else a new track starting at it."""
        p = self.params
        if track is not None:
            t0, z0, t1, z1, n = track
            if (t > t1 and float(np.linalg.norm(z - z1)) <= p.max_speed_mps * (t - t1) + p.jump_m
                    and float(np.linalg.norm(z - z0)) <= p.max_speed_mps * (t - t0) + p.jump_m):
                return [t0, z0, t, z, n + 1]
        return [t, z, t, z, 1]

    def _predict_cov(self, dt: float) -> np.ndarray:
        # Discrete white-noise acceleration: a constant acceleration of 1 sigma
        # ``accel_noise_mps2`` over each interval, Q = sigma^2 G G^T, G = [dt^2/2, dt].
        q = self.params.accel_noise_mps2 ** 2
        P = self.P
        p00 = P[0, 0] + dt * (2.0 * P[0, 1] + dt * P[1, 1]) + q * dt ** 4 / 4.0
        p01 = P[0, 1] + dt * P[1, 1] + q * dt ** 3 / 2.0
        p11 = P[1, 1] + q * dt ** 2
        return np.array([[p00, p01], [p01, p11]])

    def on_pose(self, t: float, pos_ned, quat_xyzw, now: float | None = None) -> tuple[bool, str]:
        """Offer one mocap sample (stamp s, NED position, marker quaternion FRD -> NED);
        ``now``: the receiver's clock, against which a future stamp is refused (None: no
        clock, e.g. a replay of accepted samples)."""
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
        zx, zy, zz = z.tolist()
        if abs(qn - 1.0) > QUAT_NORM_TOL:       # (the message converter refuses these too)
            self.counts["implausible"] += 1
            return False, f"quaternion norm {qn:.4g}: not a unit quaternion"
        if max(abs(zx), abs(zy), abs(zz)) > POSITION_MAX_M:
            self.counts["implausible"] += 1
            return False, f"position {[zx, zy, zz]!r} m outside the {POSITION_MAX_M:g} m volume"
        if now is not None and t - now > FUTURE_STAMP_MAX_S:
            self.counts["future_stamp"] += 1
            return False, f"stamp {t - now:.3f} s ahead of the clock (> {FUTURE_STAMP_MAX_S:g} s)"
        p = self.params
        raw = (t, zx, zy, zz, *(q / qn).tolist())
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
        # after a dropout (stale, no outlier since the last accepted sample) restart on the
        # first sample; when outliers made it stale, only a consistent track restarts it
        if self.t is None or (t - self.t > p.stale_s and self._cand is None):
            self._init(t, z, R_body)
            self.counts["accepted"] += 1
            return True, "initialised"
        dt = t - self.t
        if dt <= 0.0:
            self._behind = self._track(self._behind, t, z)
            if self._behind[4] >= p.reinit_after:
                self.counts["reinit"] += 1
                self._init(t, z, R_body)
                self.counts["accepted"] += 1
                return True, "re-initialised: a run of samples in order, all behind the filter's time"
            self.counts["out_of_order"] += 1
            return False, "out-of-order or repeated stamp"
        self._behind = None

        P = self._predict_cov(dt)
        pos_pred = self.pos + self.vel * dt
        innov = z - pos_pred
        s = P[0, 0] + p.pos_noise_m ** 2
        if (float(np.max(np.abs(innov))) > p.gate_sigma * math.sqrt(s)
                and float(np.linalg.norm(innov)) > p.jump_m):
            self._cand = self._track(self._cand, t, z)
            if self._cand[4] >= p.reinit_after:
                self.counts["reinit"] += 1
                self._init(t, z, R_body)
                self.counts["accepted"] += 1
                return True, "re-initialised after persistent outliers"
            self.counts["outlier"] += 1
            return False, f"outlier: innovation {np.linalg.norm(innov):.3f} m"
        self._cand = None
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


# --- the fold measured by mocap: two rigid bodies, one per arm -------------------------------------

def fold_angle_from_arm_attitudes(R_lower_ned: np.ndarray, R_upper_ned: np.ndarray) -> tuple[float, float]:
    """(alpha_rad, tilt_rad): the fold angle from the attitudes of the two arm bodies.

    Geometry (section II-B, :mod:`morpho_model.geometry`): the upper arm lies at +A and the
    lower arm at -A from body x, A = pi/4 - alpha/2, so opening the joint by alpha turns
    the lower arm by +alpha/2 and the upper arm by -alpha/2 about body z (the joint axis).
    Both rigid bodies are defined aligned with the body frame at alpha = 0, hence
    R_lower = R_body Rz(+alpha/2) (corrected eq. 18) and R_upper = R_body Rz(-alpha/2), and

        R_upper^T R_lower = Rz(alpha).

    alpha is the twist of that relative rotation about z (swing-twist decomposition of
    its quaternion: 2 atan2(q_z, q_w)), which is insensitive to attitude noise about the
    other axes to first order. ``tilt_rad`` is the angle of the remaining swing: zero for
    two rigid arms on one vertical joint; a large value means the bodies are mislabelled or
    one is mistracked. Wrapped to (-pi, pi].
    """
    R_rel = np.asarray(R_upper_ned, dtype=float).T @ np.asarray(R_lower_ned, dtype=float)
    x, y, z, w = R_to_quat_xyzw(R_rel)
    alpha = 2.0 * math.atan2(z, w)
    alpha = math.atan2(math.sin(alpha), math.cos(alpha))
    # swing = R_rel Rz(alpha)^T: its angle is the tilt between the two arms' z axes
    tilt = math.acos(max(-1.0, min(1.0, float(R_rel[2, 2]))))
    return alpha, tilt


FOLD_MOCAP_OFF = "off"
FOLD_MOCAP_WAITING = "waiting"
#: diagnostic level of the fold meter's status (an optional sensor: never worse than WARN)
FOLD_STATUS_LEVEL = {FOLD_MOCAP_OFF: "ok", FOLD_MOCAP_WAITING: "warn", STATUS_OK: "ok", STATUS_STALE: "warn"}


@dataclass(frozen=True)
class FoldMeasurement:
    t: float                  # stamp of the upper-arm sample it was measured from
    alpha_rad: float
    alpha_rate_rad_s: float
    tilt_rad: float
    skew_s: float             # upper-arm stamp minus lower-arm stamp


class ArmFoldMeter:
    """alpha from the lower-arm (main) and upper-arm rigid bodies; pure, no rclpy.

    Feed both bodies' attitudes (marker FRD -> NED, after the convention conversion) with
    their stamps; each upper-arm sample is paired with the newest lower-arm sample. A
    sample is rejected (``counts``, reason returned) when it is non-finite, older than the
    last one, when the pair is further apart in time than ``max_skew_s`` (the arm moves up
    to ~1.5 rad/s, so 20 ms of skew is ~0.03 rad), when the arms' z axes disagree by more
    than ``max_tilt_rad`` (not two arms on one joint: a mislabelled or mistracked body), or
    when alpha is outside [alpha_min - margin, alpha_max + margin] of the vehicle's range.
    :meth:`status` is ``waiting`` before the first measurement, ``stale`` when the last
    one is older than ``stale_s``. The rate is the finite difference of successive
    measurements, first-order filtered with ``rate_filter_tau_s``.
    """

    def __init__(self, alpha_range_rad: tuple[float, float] = (0.0, math.pi / 2), *, max_skew_s: float = 0.02,
                 max_tilt_rad: float = math.radians(10.0), range_margin_rad: float = math.radians(10.0),
                 stale_s: float = 0.25, rate_filter_tau_s: float = 0.05):
        for name, v in (("max_skew_s", max_skew_s), ("max_tilt_rad", max_tilt_rad), ("stale_s", stale_s),
                        ("range_margin_rad", range_margin_rad)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"ArmFoldMeter.{name} must be a positive finite number, got {v!r}")
        if not (math.isfinite(rate_filter_tau_s) and rate_filter_tau_s >= 0):
            raise ValueError(f"ArmFoldMeter.rate_filter_tau_s must be >= 0, got {rate_filter_tau_s!r}")
        lo, hi = (float(v) for v in alpha_range_rad)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"ArmFoldMeter.alpha_range_rad must be (lo, hi) with lo < hi, got {alpha_range_rad!r}")
        self.alpha_lo, self.alpha_hi = lo - range_margin_rad, hi + range_margin_rad
        self.max_skew_s, self.max_tilt_rad, self.stale_s = float(max_skew_s), float(max_tilt_rad), float(stale_s)
        self.rate_filter_tau_s = float(rate_filter_tau_s)
        self.lower: tuple[float, np.ndarray] | None = None        # (stamp, R_lower_ned)
        self.last: FoldMeasurement | None = None
        self.counts = {"fold_accepted": 0, "fold_non_finite": 0, "fold_no_lower_arm": 0, "fold_skew": 0,
                       "fold_tilt": 0, "fold_out_of_range": 0, "fold_out_of_order": 0,
                       "fold_stale": 0}      # fold_stale: counted by the caller (arrived too late to publish)

    @staticmethod
    def _rotation(t, quat_xyzw) -> tuple[float, np.ndarray] | None:
        try:
            t = float(t)
            q = np.asarray(quat_xyzw, dtype=float).reshape(4)
        except (TypeError, ValueError):
            return None
        n = float(np.linalg.norm(q)) if np.all(np.isfinite(q)) else 0.0
        if not (math.isfinite(t) and 1e-6 < n < math.inf):      # (a norm can overflow)
            return None
        return t, quat_xyzw_to_R(q / n)

    def on_lower_arm(self, t: float, quat_xyzw) -> bool:
        """The main (lower-arm) body's attitude; False when non-finite (ignored)."""
        r = self._rotation(t, quat_xyzw)
        if r is None:
            return False
        if self.lower is None or r[0] >= self.lower[0]:
            self.lower = r
        return True

    def on_upper_arm(self, t: float, quat_xyzw) -> tuple[FoldMeasurement | None, str]:
        """The upper-arm body's attitude: (measurement, 'ok') or (None, why rejected)."""
        r = self._rotation(t, quat_xyzw)
        if r is None:
            self.counts["fold_non_finite"] += 1
            return None, "non-finite or invalid upper-arm pose"
        t, R_upper = r
        if self.last is not None and t <= self.last.t:
            self.counts["fold_out_of_order"] += 1
            return None, "out-of-order or repeated upper-arm stamp"
        if self.lower is None:
            self.counts["fold_no_lower_arm"] += 1
            return None, "no lower-arm (main body) pose yet"
        skew = t - self.lower[0]
        if abs(skew) > self.max_skew_s:
            self.counts["fold_skew"] += 1
            return None, f"upper and lower arm samples {skew * 1e3:.1f} ms apart (> {self.max_skew_s * 1e3:.0f} ms)"
        alpha, tilt = fold_angle_from_arm_attitudes(self.lower[1], R_upper)
        if tilt > self.max_tilt_rad:
            self.counts["fold_tilt"] += 1
            return None, (f"arm bodies tilted {math.degrees(tilt):.1f} deg apart (> "
                          f"{math.degrees(self.max_tilt_rad):.0f} deg): not two arms on one joint")
        if not self.alpha_lo <= alpha <= self.alpha_hi:
            self.counts["fold_out_of_range"] += 1
            return None, (f"alpha {alpha:.3f} rad outside [{self.alpha_lo:.3f}, {self.alpha_hi:.3f}] "
                          "(the bodies' frames are not aligned at alpha = 0?)")
        rate = 0.0
        if self.last is not None:
            dt = t - self.last.t
            raw = (alpha - self.last.alpha_rad) / dt
            if dt > self.stale_s:
                rate = 0.0                      # a gap: no meaningful derivative across it
            else:
                a = dt / (self.rate_filter_tau_s + dt)
                rate = self.last.alpha_rate_rad_s + a * (raw - self.last.alpha_rate_rad_s)
        self.last = FoldMeasurement(t, alpha, rate, tilt, skew)
        self.counts["fold_accepted"] += 1
        return self.last, "ok"

    def status(self, t: float) -> str:
        if self.last is None:
            return FOLD_MOCAP_WAITING
        return STATUS_STALE if float(t) - self.last.t > self.stale_s else STATUS_OK
