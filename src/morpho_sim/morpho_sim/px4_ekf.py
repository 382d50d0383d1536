"""An EKF2-like vision estimator for the strict simulated PX4 (pure: no I/O, no rclpy).

Not PX4's 24-state EKF: three decoupled constant-velocity Kalman filters (N, E, D; state
position + velocity, driven by the IMU's specific force rotated with the *estimated* yaw) and a
scalar yaw filter. What it reproduces is EKF2's observable behaviour with external vision, each
rule from the PX4-Autopilot source named beside it (read at PX4 main, 2025/26; the EV control
logic has this shape since v1.14):

* **Which ODOMETRY is used** -- ``mavlink_receiver.cpp`` ``handle_message_odometry``:
  estimator_type UNKNOWN / NAIVE / VISION / VIO go to ``vehicle_visual_odometry`` (fused);
  MOCAP goes to ``vehicle_mocap_odometry``, which EKF2 does not fuse; GPS, GPS_INS, LIDAR,
  AUTOPILOT are dropped. Position frames LOCAL_NED / LOCAL_FRD are used (other frames: the
  position is unknown); velocity in LOCAL_NED, LOCAL_FRD or BODY_FRD.
* **Delay** -- ``EKF2.cpp`` / ``estimator_interface.cpp`` ``setExtVisionData``: the sample
  time is the arrival time (no TIMESYNC: the bridge's ``time_usec`` is not used) minus
  ``EKF2_EV_DELAY``; the innovation is taken against the state at that time (EKF2's delayed
  horizon + output predictor; here a state history and a propagated correction).
* **What is fused** -- ``EKF2_EV_CTRL`` bits (``ev_control.cpp``, ``ev_pos_control.cpp``,
  ``ev_vel_control.cpp``, ``ev_height_control.cpp``, ``ev_yaw_control.cpp``): 0 horizontal
  position, 1 vertical position, 2 velocity, 3 yaw. Starting needs two samples less than
  ``EV_MAX_INTERVAL`` (200 ms) apart and quality >= ``EKF2_EV_QMIN``.
* **Yaw** -- ``ev_yaw_control.cpp``: EV yaw in a NED frame starts with a reset to the EV yaw
  when the yaw is not aligned yet, else by fusion, which only starts if the innovation passes
  the gate (``EKF2_HDG_GATE``); without EV yaw (bit 3 clear, FRD frame or rejected) the
  heading is the magnetometer's (``EKF2_MAG_TYPE`` != 5 None): a mag heading that disagrees
  with the mocap frame is kept, i.e. the estimate can be wrong in heading without any
  failure.
* **Loss** -- ``ev_control.cpp``: EV fusion stops when no sample came for 2 x
  ``EV_MAX_INTERVAL``; ``ekf_helper.cpp`` ``updateHorizontalDeadReckoningstatus``: while
  aiding, the last-aiding time is held ``EKF2_NOAID_TOUT`` in the past, and the horizontal
  position is invalid once that time is older than ``valid_timeout_max`` (5 s): with the
  defaults (both 5 s) the local position goes invalid as soon as EV fusion stops, i.e.
  ~0.4 s after the last ODOMETRY.
* **Height** -- the barometer is always fused (``EKF2_BARO_CTRL`` 1); ``EKF2_HGT_REF`` 3
  (vision) makes EV height the reference, otherwise EV height (bit 1) is fused as well.
* **Pre-flight innovation checks** -- ``ekf2/Utility/PreFlightChecker.cpp``: heading
  innovation limit 0.25 rad while aiding with EV position (0.52 rad otherwise), velocity 0.5
  m/s, height 1.5 m, on innovations low-passed as ``updateAidSourceStatus`` does (tau 0.5 s).

The filter's own numbers (noise, gates) are PX4's parameters of the same meaning
(``EKF2_EVP_NOISE``, ``EKF2_EVV_NOISE``, ``EKF2_EVA_NOISE``, ``EKF2_ACC_NOISE``, ...), so the
position error it settles at is a Kalman filter's: :meth:`VisionEkf.pos_std_m`.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

__all__ = ["EkfParams", "VisionEkf", "EvCtrl", "EV_MAX_INTERVAL_S", "VALID_TIMEOUT_S",
           "ESTIMATOR_FLAGS", "MAG_TYPE_NONE", "HGT_REF_VISION"]

EV_MAX_INTERVAL_S = 0.2          # ekf2 common.h EV_MAX_INTERVAL (200 ms)
VALID_TIMEOUT_S = 5.0            # ekf2 common.h _params.valid_timeout_max (5 s)
YAW_START_WAIT_S = 1.0           # ev_yaw_control.cpp: starting needs 1 s since the last fusion
HDG_INNOV_LIM_NAV = 0.25         # PreFlightChecker: heading limit while aiding with NE observations
HDG_INNOV_LIM = 0.52             # ... otherwise
VEL_INNOV_LIM = 0.5              # PreFlightChecker: _vel_innov_test_lim
HGT_INNOV_LIM = 1.5              # PreFlightChecker: _hgt_innov_test_lim
INNOV_TAU_S = 0.5                # updateAidSourceStatus: innovation_filtered time constant
MAG_TYPE_NONE = 5                # EKF2_MAG_TYPE 5 = None
HGT_REF_VISION = 3               # EKF2_HGT_REF 3 = Vision
G = 9.80665


class EvCtrl:
    """EKF2_EV_CTRL bits."""
    HPOS, VPOS, VEL, YAW = 1, 2, 4, 8


#: MAVLink ESTIMATOR_STATUS_FLAGS (common.xml), as EKF2 fills estimator_status.solution_status_flags
ESTIMATOR_FLAGS = dict(ATTITUDE=1, VELOCITY_HORIZ=2, VELOCITY_VERT=4, POS_HORIZ_REL=8, POS_HORIZ_ABS=16,
                       POS_VERT_ABS=32, POS_VERT_AGL=64, CONST_POS_MODE=128, PRED_POS_HORIZ_REL=256,
                       PRED_POS_HORIZ_ABS=512, GPS_GLITCH=1024, ACCEL_ERROR=2048)

# MAVLink enums used here (common.xml)
_FRAME_LOCAL_NED, _FRAME_LOCAL_FRD, _FRAME_BODY_FRD = 1, 20, 12
_EST_FUSED = (0, 1, 2, 3)        # UNKNOWN, NAIVE, VISION, VIO
_EST_MOCAP = 6


@dataclass
class EkfParams:
    """The EKF2 parameters the model reads, with PX4's meaning (units converted to SI)."""
    ev_delay_s: float = 0.0        # EKF2_EV_DELAY [ms] / 1000
    ev_ctrl: int = 15              # EKF2_EV_CTRL
    ev_qmin: int = 0               # EKF2_EV_QMIN
    ev_noise_md: int = 0           # EKF2_EV_NOISE_MD: 0 = the message's covariance if valid, else the params
    evp_noise_m: float = 0.1       # EKF2_EVP_NOISE
    evv_noise_mps: float = 0.1     # EKF2_EVV_NOISE
    eva_noise_rad: float = 0.1     # EKF2_EVA_NOISE
    ev_pos_gate: float = 5.0       # EKF2_EVP_GATE
    ev_vel_gate: float = 3.0       # EKF2_EVV_GATE
    hdg_gate: float = 2.6          # EKF2_HDG_GATE
    hgt_ref: int = 1               # EKF2_HGT_REF (0 baro, 1 GNSS, 2 range, 3 vision)
    baro_noise_m: float = 3.5      # EKF2_BARO_NOISE
    baro_gate: float = 5.0         # EKF2_BARO_GATE
    mag_type: int = 0              # EKF2_MAG_TYPE (0 automatic ... 5 none)
    head_noise_rad: float = 0.3    # EKF2_HEAD_NOISE
    acc_noise: float = 0.35        # EKF2_ACC_NOISE [m/s^2]
    gyr_noise: float = 0.015       # EKF2_GYR_NOISE [rad/s]
    noaid_tout_s: float = 5.0      # EKF2_NOAID_TOUT [us] / 1e6

    @classmethod
    def from_store(cls, p) -> "EkfParams":
        return cls(ev_delay_s=float(p["EKF2_EV_DELAY"]) * 1e-3, ev_ctrl=int(p["EKF2_EV_CTRL"]),
                   ev_qmin=int(p["EKF2_EV_QMIN"]), ev_noise_md=int(p["EKF2_EV_NOISE_MD"]),
                   evp_noise_m=float(p["EKF2_EVP_NOISE"]), evv_noise_mps=float(p["EKF2_EVV_NOISE"]),
                   eva_noise_rad=float(p["EKF2_EVA_NOISE"]), ev_pos_gate=float(p["EKF2_EVP_GATE"]),
                   ev_vel_gate=float(p["EKF2_EVV_GATE"]), hdg_gate=float(p["EKF2_HDG_GATE"]),
                   hgt_ref=int(p["EKF2_HGT_REF"]), baro_noise_m=float(p["EKF2_BARO_NOISE"]),
                   baro_gate=float(p["EKF2_BARO_GATE"]), mag_type=int(p["EKF2_MAG_TYPE"]),
                   head_noise_rad=float(p["EKF2_HEAD_NOISE"]), acc_noise=float(p["EKF2_ACC_NOISE"]),
                   gyr_noise=float(p["EKF2_GYR_NOISE"]), noaid_tout_s=float(p["EKF2_NOAID_TOUT"]) * 1e-6)


@dataclass
class _EvSample:
    t_s: float                    # sample time on the EKF's clock (arrival - EKF2_EV_DELAY)
    pos_ned: np.ndarray           # NaN = unknown
    vel_ned: np.ndarray           # NaN = unknown
    yaw_rad: float                # NaN = unknown
    pos_var: np.ndarray           # NaN = unknown
    vel_var: np.ndarray
    yaw_var: float
    ned: bool                     # position frame LOCAL_NED (else LOCAL_FRD)
    quality: int
    reset_counter: int


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class _Lpf:
    """updateAidSourceStatus' innovation_filtered: alpha = dt / (dt + 0.5 s)."""

    def __init__(self):
        self.value, self.t = math.nan, None

    def update(self, t: float, x: float) -> None:
        if self.t is None or not math.isfinite(self.value):
            self.value = x
        else:
            dt = min(max(t - self.t, 1e-3), 1.0)
            self.value += dt / (dt + INNOV_TAU_S) * (x - self.value)
        self.t = t


class VisionEkf:
    """See the module docstring. Feed :meth:`odometry` with received ODOMETRY messages and
    :meth:`update` once per IMU sample; read :attr:`pos_ned`, :attr:`vel_ned`, :attr:`yaw_rad`,
    :attr:`local_position_valid`, :attr:`flags`."""

    def __init__(self, params: EkfParams | None = None):
        self.p = params or EkfParams()
        self.t: float | None = None
        self.pos_ned = np.zeros(3)
        self.vel_ned = np.zeros(3)
        self.yaw_rad = 0.0
        self.P = np.array([np.diag([1e4, 1e2]) for _ in range(3)])    # per axis: (pos, vel) covariance
        self.yaw_var = 1.0
        self.flags = dict(tilt_align=False, yaw_align=False, ev_pos=False, ev_vel=False, ev_yaw=False,
                          ev_hgt=False, baro_hgt=False, mag_hdg=False, inertial_dead_reckoning=True)
        self.local_position_valid = False        # vehicle_local_position.xy_valid (and v_xy_valid)
        self.z_valid = False
        self.v_z_valid = False
        self.counts = dict(odometry=0, fused=0, mocap_ignored=0, unsupported=0, rejected=0)
        self._buf: deque[_EvSample] = deque()
        self._hist: deque = deque()               # (t, pos, vel) for the delayed horizon
        self._prev: _EvSample | None = None       # EKF2's _ev_sample_prev (last sufficient-quality sample)
        self._t_last_push: float | None = None
        self._t_last_hor_fuse = -math.inf
        self._t_last_yaw_fuse = -math.inf
        self._t_last_hor_aiding = 0.0             # starts as "dead reckoning" (ekf reset)
        self._ev_yaw_resets = 0
        self._hdg_innov = _Lpf()
        self._vel_innov = _Lpf()
        self._hgt_innov = _Lpf()
        self.heading_innov_rad = 0.0
        self._ratio = dict(vel=0.0, pos=0.0, hgt=0.0, hdg=0.0)   # last innovation test ratios
        self.pre_flt_fail_innov_heading = False
        self.pre_flt_fail_innov_vel_horiz = False
        self.pre_flt_fail_innov_height = False
        self.events: list[tuple[float, str]] = []   # ECL_INFO/ECL_WARN-like notes (not sent by PX4)

    # --- input -------------------------------------------------------------------------------
    def odometry(self, t_now: float, m) -> bool:
        """One ODOMETRY (pymavlink message) received at ``t_now``; True if it goes to EKF2."""
        self.counts["odometry"] += 1
        est = int(m.estimator_type)
        if est == _EST_MOCAP:
            self.counts["mocap_ignored"] += 1      # -> vehicle_mocap_odometry: not fused by EKF2
            return False
        if est not in _EST_FUSED:
            self.counts["unsupported"] += 1
            return False
        nan3 = np.full(3, math.nan)
        pos, yaw, pos_var, yaw_var = nan3.copy(), math.nan, nan3.copy(), math.nan
        ned = int(m.frame_id) == _FRAME_LOCAL_NED
        if int(m.frame_id) in (_FRAME_LOCAL_NED, _FRAME_LOCAL_FRD):
            p = np.array([m.x, m.y, m.z], dtype=float)
            if np.all(np.isfinite(p)):
                pos = p
                c = float(m.pose_covariance[0])
                if math.isfinite(c):      # row-major upper triangle: x 0, y 6, z 11, yaw 20
                    pos_var = np.array([m.pose_covariance[0], m.pose_covariance[6], m.pose_covariance[11]],
                                       dtype=float)
                    yaw_var = float(m.pose_covariance[20])
            w, x, y, z = (float(v) for v in m.q)
            if all(math.isfinite(v) for v in (w, x, y, z)) and abs(w * w + x * x + y * y + z * z - 1.0) < 0.1:
                yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        vel, vel_var = nan3.copy(), nan3.copy()
        v = np.array([m.vx, m.vy, m.vz], dtype=float)
        if np.all(np.isfinite(v)):
            vf = int(m.child_frame_id) if int(m.child_frame_id) in (_FRAME_BODY_FRD,) else int(m.frame_id)
            if vf == _FRAME_BODY_FRD and math.isfinite(yaw):
                w, x, y, z = (float(q) for q in m.q)
                R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                              [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                              [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
                vel = R @ v
            elif vf in (_FRAME_LOCAL_NED, _FRAME_LOCAL_FRD):
                vel = v
            c = float(m.velocity_covariance[0])
            if math.isfinite(c):
                vel_var = np.array([m.velocity_covariance[0], m.velocity_covariance[6],
                                    m.velocity_covariance[11]], dtype=float)
        self._buf.append(_EvSample(t_now - self.p.ev_delay_s, pos, vel, yaw, pos_var, vel_var, yaw_var, ned,
                                   int(m.quality), int(m.reset_counter)))
        self._t_last_push = t_now
        return True

    # --- the filter -------------------------------------------------------------------------------
    def update(self, t: float, R_fc: np.ndarray, accel_frd: np.ndarray, baro_alt_m: float, mag_yaw_rad: float,
               yaw_true_rad: float) -> None:
        """One IMU period ending at ``t``. ``R_fc``: the true attitude (the tilt estimate is taken as
        exact); ``accel_frd``: the IMU's specific force; ``mag_yaw_rad``: the heading the
        magnetometer gives; ``yaw_true_rad``: the true heading (to apply the estimated one)."""
        if self.t is None:
            self.t = t
            self.flags["tilt_align"] = True
            if self.p.mag_type != MAG_TYPE_NONE:       # initial heading from the magnetometer
                self.yaw_rad = _wrap(mag_yaw_rad)
                self.yaw_var = self.p.head_noise_rad ** 2
                self.flags.update(yaw_align=True, mag_hdg=True)
            self.flags["baro_hgt"] = True
            self.pos_ned[2] = -baro_alt_m
            self.P[2] = np.diag([self.p.baro_noise_m ** 2, 0.25])
            self._hist.append((t, self.pos_ned.copy(), self.vel_ned.copy()))
            return
        dt = t - self.t
        self.t = t
        if dt <= 0.0:
            return
        # predict: specific force to NED with the *estimated* heading (a wrong yaw rotates it)
        R_est = _rot_z(self.yaw_rad - yaw_true_rad) @ R_fc
        acc = R_est @ np.asarray(accel_frd, dtype=float) + np.array([0.0, 0.0, G])
        self.pos_ned += self.vel_ned * dt + 0.5 * acc * dt * dt
        self.vel_ned += acc * dt
        # P <- F P F^T + Q for F = [[1, dt], [0, 1]], all three axes at once (written out)
        q = self.p.acc_noise ** 2
        P = self.P
        p00, p01, p11 = P[:, 0, 0].copy(), P[:, 0, 1].copy(), P[:, 1, 1].copy()
        P[:, 0, 0] = p00 + 2.0 * dt * p01 + dt * dt * p11 + q * dt ** 3 / 3.0
        P[:, 0, 1] = P[:, 1, 0] = p01 + dt * p11 + q * dt * dt / 2.0
        P[:, 1, 1] = p11 + q * dt
        self.yaw_var += (self.p.gyr_noise * dt) ** 2
        self._hist.append((t, self.pos_ned.copy(), self.vel_ned.copy()))
        while self._hist and self._hist[0][0] < t - 2.0:
            self._hist.popleft()
        # magnetometer heading while EV yaw is not fused (EKF2 stops mag fusion when EV yaw runs)
        if self.p.mag_type != MAG_TYPE_NONE and not self.flags["ev_yaw"]:
            self.flags["mag_hdg"] = True
            self._fuse_yaw(t, mag_yaw_rad, self.p.head_noise_rad ** 2, gate=None)
        else:
            self.flags["mag_hdg"] = False
        # barometer (always fused; the height reference unless EKF2_HGT_REF is vision)
        if not (self.p.hgt_ref == HGT_REF_VISION and self.flags["ev_hgt"]):
            self._fuse_axis(2, -baro_alt_m, self.p.baro_noise_m ** 2, t, t, self.p.baro_gate, vel=False)
        # external vision: samples whose (delayed) time has come
        while self._buf and self._buf[0].t_s <= t:
            self._ev_sample(t, self._buf.popleft())
        if (self.flags["ev_pos"] or self.flags["ev_vel"] or self.flags["ev_yaw"] or self.flags["ev_hgt"]) \
                and self._prev is not None and t - self._prev.t_s > 2.0 * EV_MAX_INTERVAL_S:
            self.flags.update(ev_pos=False, ev_vel=False, ev_yaw=False, ev_hgt=False)
            self._prev = None
            self.events.append((t, "EKF2: vision data stopped"))
        self._dead_reckoning(t)

    def _ev_sample(self, t: float, s: _EvSample) -> None:
        p, f = self.p, self.flags
        ctrl = p.ev_ctrl
        quality_ok = p.ev_qmin <= 0 or s.quality >= p.ev_qmin
        starting = (quality_ok and self._prev is not None and s.t_s - self._prev.t_s < EV_MAX_INTERVAL_S
                    and (p.ev_qmin <= 0 or self._prev.quality >= p.ev_qmin)
                    and self._t_last_push is not None and t - self._t_last_push < EV_MAX_INTERVAL_S)
        # yaw (ev_yaw_control.cpp)
        yaw_obs_var = max(s.yaw_var if (p.ev_noise_md == 0 and math.isfinite(s.yaw_var)) else 0.0,
                          p.eva_noise_rad ** 2, 0.01 ** 2)
        if math.isfinite(s.yaw_rad) and ctrl & EvCtrl.YAW and s.ned and quality_ok:
            if f["ev_yaw"]:
                if self._fuse_yaw(t, s.yaw_rad, yaw_obs_var, gate=max(p.hdg_gate, 1.0)):
                    self._t_last_yaw_fuse = t
                elif t - self._t_last_yaw_fuse > p.noaid_tout_s and self._ev_yaw_resets > 0:
                    self._reset_yaw(t, s.yaw_rad, yaw_obs_var, "EV yaw fusion failing, resetting")
            elif starting and t - self._t_last_yaw_fuse > YAW_START_WAIT_S:
                if not f["yaw_align"]:
                    self._reset_yaw(t, s.yaw_rad, yaw_obs_var, "starting EV yaw fusion, resetting state")
                    f.update(yaw_align=True, ev_yaw=True)
                elif self._fuse_yaw(t, s.yaw_rad, yaw_obs_var, gate=max(p.hdg_gate, 1.0), active=False):
                    self._t_last_yaw_fuse = t
                    f["ev_yaw"] = True
                    self.events.append((t, "EKF2: starting EV yaw fusion"))
                if f["ev_yaw"]:
                    self._ev_yaw_resets = 5
        # velocity
        vel_var = s.vel_var if (p.ev_noise_md == 0 and np.all(np.isfinite(s.vel_var))) else np.full(3, math.nan)
        vel_var = np.maximum(np.nan_to_num(vel_var, nan=0.0), p.evv_noise_mps ** 2)
        if np.all(np.isfinite(s.vel_ned)) and ctrl & EvCtrl.VEL and quality_ok and f["yaw_align"]:
            if not f["ev_vel"] and starting and not (f["ev_pos"] or self._t_last_hor_fuse > t - p.noaid_tout_s):
                # ev_vel_control.cpp: starting without other horizontal aiding resets the velocity
                # to the EV velocity (no fusion against a dead-reckoned state and its covariance)
                f["ev_vel"] = True
                self._reset_vel(s, vel_var)
                self._t_last_hor_fuse = t
                self.events.append((t, "EKF2: starting EV velocity fusion, resetting velocity"))
            elif f["ev_vel"] or starting:
                if not f["ev_vel"]:
                    f["ev_vel"] = True
                    self.events.append((t, "EKF2: starting EV velocity fusion"))
                innov = s.vel_ned[:2] - self._hist_at(s.t_s)[1][:2]
                self._vel_innov.update(t, float(np.hypot(*innov)))
                for i in range(3):
                    if self._fuse_axis(i, s.vel_ned[i], vel_var[i], t, s.t_s, p.ev_vel_gate, vel=True) and i < 2:
                        self._t_last_hor_fuse = t
        # position
        pos_var = s.pos_var if (p.ev_noise_md == 0 and np.all(np.isfinite(s.pos_var))) else np.full(3, math.nan)
        pos_var = np.maximum(np.nan_to_num(pos_var, nan=0.0), p.evp_noise_m ** 2)
        if np.all(np.isfinite(s.pos_ned)) and quality_ok:
            if ctrl & EvCtrl.HPOS and f["yaw_align"] and (s.ned or f["ev_yaw"]):
                if not f["ev_pos"] and starting:
                    # ev_pos_control.cpp: no other horizontal aiding -> reset the position to EV
                    f["ev_pos"] = True
                    self._reset_axes((0, 1), s, pos_var, t)
                    self._t_last_hor_fuse = t
                    self.events.append((t, "EKF2: starting EV position fusion, resetting"))
                elif f["ev_pos"]:
                    ok = [self._fuse_axis(i, s.pos_ned[i], pos_var[i], t, s.t_s, p.ev_pos_gate, vel=False)
                          for i in (0, 1)]
                    if all(ok):
                        self._t_last_hor_fuse = t
                    else:
                        self.counts["rejected"] += 1
            if ctrl & EvCtrl.VPOS:
                if not f["ev_hgt"] and starting:
                    f["ev_hgt"] = True
                    if p.hgt_ref == HGT_REF_VISION:
                        self._reset_axes((2,), s, pos_var, t)
                elif f["ev_hgt"]:
                    self._hgt_innov.update(t, float(s.pos_ned[2] - self._hist_at(s.t_s)[0][2]))
                    self._fuse_axis(2, s.pos_ned[2], pos_var[2], t, s.t_s, p.ev_pos_gate, vel=False)
        if quality_ok:
            self._prev = s
            self.counts["fused"] += 1

    def _hist_at(self, ts: float):
        """The (pos, vel) estimate at time ``ts`` (the delayed fusion horizon)."""
        if not self._hist:
            return self.pos_ned, self.vel_ned
        for t_h, p_h, v_h in reversed(self._hist):
            if t_h <= ts + 1e-9:
                return p_h, v_h
        return self._hist[0][1], self._hist[0][2]

    def _fuse_axis(self, i: int, z: float, r: float, t: float, ts: float, gate: float, vel: bool) -> bool:
        """Kalman update of axis ``i`` with a position (or velocity) measured at ``ts``; the
        correction of the state at ``ts`` is carried to ``t`` by the constant-velocity model."""
        p_h, v_h = self._hist_at(ts)
        H = np.array([0.0, 1.0]) if vel else np.array([1.0, 0.0])
        innov = z - (v_h[i] if vel else p_h[i])
        P = self.P[i]
        s = float(H @ P @ H) + r
        kind = "vel" if vel else ("hgt" if i == 2 else "pos")
        prev = self._ratio[kind] if ((vel and i > 0) or (not vel and i == 1)) else 0.0
        self._ratio[kind] = max(prev, innov * innov / (gate * gate * s))
        if innov * innov > gate * gate * s:
            return False
        K = P @ H / s
        self.P[i] = (np.eye(2) - np.outer(K, H)) @ P
        dp, dv = K * innov
        lag = max(t - ts, 0.0)
        self.pos_ned[i] += dp + dv * lag
        self.vel_ned[i] += dv
        return True

    def _reset_axes(self, axes, s: _EvSample, pos_var: np.ndarray, t: float) -> None:
        """ev_pos_control.cpp / ev_height_control.cpp reset: the position at the sample's time is
        the EV position (carried to now with the current velocity); its covariance the EV
        variance, uncorrelated. The stored history moves with it."""
        lag = max(t - s.t_s, 0.0)
        delta = np.zeros(3)
        for i in axes:
            new = float(s.pos_ned[i] + self.vel_ned[i] * lag)
            delta[i] = new - self.pos_ned[i]
            self.pos_ned[i] = new
            self.P[i] = np.diag([pos_var[i], self.P[i][1, 1]])
        self._hist = deque((th, ph + delta, vh) for th, ph, vh in self._hist)

    def _reset_vel(self, s: _EvSample, vel_var: np.ndarray) -> None:
        for i in range(3):
            self.vel_ned[i] = float(s.vel_ned[i])
            self.P[i] = np.diag([self.P[i][0, 0], vel_var[i]])
        self._hist = deque((th, ph, self.vel_ned.copy()) for th, ph, _ in self._hist)

    def _fuse_yaw(self, t: float, obs: float, r: float, gate: float | None, active: bool = True) -> bool:
        """Scalar yaw update. Only the heading source in use (``active``) is what EKF2 reports as
        the heading innovation (ekf_helper.cpp getHeadingInnov: mag, else EV yaw)."""
        innov = _wrap(self.yaw_rad - obs)            # EKF2's sign: state - observation
        s = self.yaw_var + r
        if active:
            self.heading_innov_rad = innov
            self._ratio["hdg"] = innov * innov / ((gate or self.p.hdg_gate) ** 2 * s)
            self._hdg_innov.update(t, innov)
        if gate is not None and innov * innov > gate * gate * s:
            return False
        k = self.yaw_var / s
        self.yaw_rad = _wrap(self.yaw_rad - k * innov)
        self.yaw_var *= (1.0 - k)
        return True

    def _reset_yaw(self, t: float, obs: float, r: float, why: str) -> None:
        self.yaw_rad = _wrap(obs)
        self.yaw_var = r
        self._t_last_yaw_fuse = t
        self._hdg_innov = _Lpf()
        if self.flags["ev_yaw"] and self.flags.get("in_air"):
            self._ev_yaw_resets -= 1
        self.events.append((t, f"EKF2: {why}"))

    def _dead_reckoning(self, t: float) -> None:
        f, p = self.flags, self.p
        aiding = (f["ev_pos"] or f["ev_vel"]) and t - self._t_last_hor_fuse < p.noaid_tout_s
        f["inertial_dead_reckoning"] = not aiding
        if aiding:
            self._t_last_hor_aiding = max(self._t_last_hor_aiding, t - p.noaid_tout_s)
        exceeded = (not aiding) and (t - self._t_last_hor_aiding > VALID_TIMEOUT_S)
        if aiding:
            exceeded = False
        was = self.local_position_valid
        self.local_position_valid = f["tilt_align"] and self._t_last_hor_fuse > -math.inf and not exceeded
        if was and not self.local_position_valid:
            self.events.append((t, "EKF2: horizontal dead reckon time exceeded"))
        self.z_valid = self.v_z_valid = f["tilt_align"] and (f["baro_hgt"] or f["ev_hgt"])
        ne_aiding = f["ev_pos"]
        lim = HDG_INNOV_LIM_NAV if ne_aiding else HDG_INNOV_LIM
        hv = self._hdg_innov.value
        self.pre_flt_fail_innov_heading = math.isfinite(hv) and abs(hv) > lim
        vv = self._vel_innov.value
        self.pre_flt_fail_innov_vel_horiz = f["ev_vel"] and math.isfinite(vv) and vv > VEL_INNOV_LIM
        hh = self._hgt_innov.value
        self.pre_flt_fail_innov_height = f["ev_hgt"] and math.isfinite(hh) and abs(hh) > HGT_INNOV_LIM

    # --- outputs ----------------------------------------------------------------------------------
    def test_ratios(self) -> dict:
        """The last innovation test ratios (innovation^2 / (gate^2 * innovation variance)) of
        velocity, horizontal position, height and heading: ESTIMATOR_STATUS' *_ratio fields."""
        return dict(self._ratio)

    def pos_std_m(self) -> np.ndarray:
        """1-sigma position uncertainty per axis (N, E, D) from the filter's covariance."""
        return np.sqrt(np.array([self.P[i][0, 0] for i in range(3)]))

    @property
    def eph(self) -> float:
        return float(math.sqrt(max(self.P[0][0, 0], self.P[1][0, 0])))

    @property
    def epv(self) -> float:
        return float(math.sqrt(self.P[2][0, 0]))

    @property
    def v_xy_valid(self) -> bool:
        return self.local_position_valid

    def solution_status_flags(self) -> int:
        """estimator_status.solution_status_flags (ekf2 ``get_ekf_soln_status``), as ESTIMATOR_STATUS
        carries it (ESTIMATOR_STATUS.hpp copies the field)."""
        f, F = self.flags, ESTIMATOR_FLAGS
        hor_aid = not f["inertial_dead_reckoning"]
        bits = 0
        if f["tilt_align"] and f["yaw_align"]:
            bits |= F["ATTITUDE"]
        if hor_aid and self.local_position_valid:
            bits |= F["VELOCITY_HORIZ"]
        if self.v_z_valid:
            bits |= F["VELOCITY_VERT"]
        if hor_aid and f["ev_pos"] and self.local_position_valid:
            bits |= F["POS_HORIZ_REL"] | F["PRED_POS_HORIZ_REL"]
        if self.z_valid:
            bits |= F["POS_VERT_ABS"]
        if f["inertial_dead_reckoning"]:
            bits |= F["CONST_POS_MODE"]
        return bits
