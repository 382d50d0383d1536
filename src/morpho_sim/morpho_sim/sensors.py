"""Sensors: the flight controller's IMU (on the lower arm) and motion capture. Pure numpy.

Both are seeded and deterministic. With ``noise=False`` they return the truth (still with
the mocap's rate and latency), which the physics tests use.

IMU (PX4 on the lower arm, FC frame = body yawed by +alpha/2)
    Rates: gyro = omega_fc + bias + white noise. Specific force: accel = f_fc + bias + noise
    (the IMU is taken at the joint pivot, on the C.O.M. axis: no lever-arm terms).
    Attitude: PX4's EKF2 output is modelled, not re-derived -- the true FC attitude
    rotated by a small random error (white per sample plus a constant offset drawn at
    start), which is how an estimator's output looks to the controller. The defaults are
    typical of a Pixhawk with mocap yaw fusion: 0.005 rad/s gyro noise, 0.003 rad/s
    residual bias, 0.2 deg attitude noise, 0.3 deg attitude offset.

Mocap
    Samples at its own rate (default 120 Hz) the marker's pose -- the rigid body is on the
    lower arm with the flight controller, position at the joint pivot -- with Gaussian
    noise, a fixed latency and dropouts (a two-state burst model: a dropout starts with
    probability ``dropout_prob`` per sample and lasts an exponentially distributed time of
    mean ``dropout_mean_s``). :meth:`Mocap.poll` returns the samples that have *arrived*
    by time t, each with its measurement stamp. ``jitter_s`` > 0 adds to each sample a
    random extra latency, exponentially distributed with mean ``jitter_s`` (processing and
    network delays are skewed: mostly small, sometimes long); delivery stays in order (a
    sample never overtakes an earlier one: its arrival is at least the previous one's).

    Injected faults (``faults``: a :class:`morpho_sim.faults.FaultInjector`): a dropout
    loses the samples; a freeze sends the last sample's pose again, bit-identical, with
    new stamps (a tracker that lost the body and repeats its last solution); a latency
    spike adds to the latency. Delivery stays in order, so when a spike ends the newer
    samples queue behind the late ones.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from morpho_model.frames import R_to_quat_xyzw

__all__ = ["Imu", "ImuSample", "Mocap", "MocapSample", "small_rotation"]


def small_rotation(rotvec) -> np.ndarray:
    """Rotation matrix exp(hat(rotvec)) (Rodrigues), plain-float arithmetic."""
    x, y, z = float(rotvec[0]), float(rotvec[1]), float(rotvec[2])
    th2 = x * x + y * y + z * z
    if th2 < 1e-24:
        return np.eye(3)
    th = math.sqrt(th2)
    a = math.sin(th) / th
    b = (1.0 - math.cos(th)) / th2
    return np.array([
        [1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y],
        [b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x],
        [b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y)]])


def _nonneg(name, v) -> float:
    x = float(v)
    if not (math.isfinite(x) and x >= 0):
        raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    return x


#: the full scale PX4 configures its common IMUs at (ICM-42688-P, ICM-20602: +-2000 deg/s, +-16 g),
#: as their 16-bit output reaches it (32767 of 32768 LSB): a reading saturates there, as the
#: sensor's does (a hard touchdown reads 16 g, not 20)
GYRO_FULL_SCALE_RAD_S = math.radians(2000.0) * 32767.0 / 32768.0
ACCEL_FULL_SCALE_MPS2 = 16.0 * 9.80665 * 32767.0 / 32768.0


@dataclass(frozen=True)
class ImuSample:
    t: float
    R_fc: np.ndarray          # attitude estimate, FC FRD -> NED
    gyro_frd: np.ndarray      # rad/s, FC frame
    accel_frd: np.ndarray | None   # specific force m/s^2, FC frame (None if not asked)

    @property
    def quat_fc_xyzw(self) -> np.ndarray:
        return R_to_quat_xyzw(self.R_fc)


class Imu:
    """Flight-controller IMU + attitude estimate (see module docstring)."""

    def __init__(self, rate_hz: float = 250.0, *, gyro_noise_rad_s: float = 0.005,
                 gyro_bias_rad_s: float = 0.003, accel_noise_mps2: float = 0.05,
                 accel_bias_mps2: float = 0.03, attitude_noise_rad: float = math.radians(0.2),
                 attitude_offset_rad: float = math.radians(0.3), noise: bool = True,
                 seed: int = 0):
        self.rate_hz = float(rate_hz)
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"Imu.rate_hz must be > 0, got {rate_hz!r}")
        self.noise = bool(noise)
        self.gyro_noise = _nonneg("gyro_noise_rad_s", gyro_noise_rad_s)
        self.accel_noise = _nonneg("accel_noise_mps2", accel_noise_mps2)
        self.att_noise = _nonneg("attitude_noise_rad", attitude_noise_rad)
        rng = np.random.default_rng(seed)
        self._rng = rng
        g_b = _nonneg("gyro_bias_rad_s", gyro_bias_rad_s)
        a_b = _nonneg("accel_bias_mps2", accel_bias_mps2)
        a_o = _nonneg("attitude_offset_rad", attitude_offset_rad)
        self.gyro_bias = rng.normal(0.0, g_b, 3) if self.noise else np.zeros(3)
        self.accel_bias = rng.normal(0.0, a_b, 3) if self.noise else np.zeros(3)
        # roll/pitch offset (the yaw offset is held by mocap yaw fusion: half as large)
        off = rng.normal(0.0, a_o, 3) * np.array([1.0, 1.0, 0.5]) if self.noise else np.zeros(3)
        self._R_offset = small_rotation(off)

    def sample(self, t: float, R_fc_true: np.ndarray, omega_fc_true,
               specific_force_fc=None) -> ImuSample:
        """One IMU + attitude-estimate sample from the true FC-frame quantities.

        ``specific_force_fc`` may be None when the accelerometer is not needed (the
        controllers use attitude and rates only); ``accel_frd`` is then None.
        """
        if not self.noise:
            return ImuSample(t, np.array(R_fc_true, dtype=float), _clip(omega_fc_true, GYRO_FULL_SCALE_RAD_S),
                             None if specific_force_fc is None else _clip(specific_force_fc, ACCEL_FULL_SCALE_MPS2))
        n = self._rng.normal(0.0, 1.0, 9)
        gyro = _clip(np.asarray(omega_fc_true) + self.gyro_bias + self.gyro_noise * n[0:3], GYRO_FULL_SCALE_RAD_S)
        acc = (None if specific_force_fc is None else
               _clip(np.asarray(specific_force_fc) + self.accel_bias + self.accel_noise * n[3:6], ACCEL_FULL_SCALE_MPS2))
        R = self._R_offset @ small_rotation(self.att_noise * n[6:9]) @ np.asarray(R_fc_true)
        # (error expressed in the world frame, like an EKF's tilt error)
        return ImuSample(t, R, gyro, acc)


def _clip(v, limit: float) -> np.ndarray:
    """Per axis at the sensor's full scale (a copy; values inside it unchanged, bit for bit)."""
    return np.clip(np.asarray(v, dtype=float), -limit, limit)


@dataclass(frozen=True)
class MocapSample:
    stamp_s: float            # time of measurement
    arrival_s: float          # time it reaches the estimator (stamp + latency)
    pos_ned: np.ndarray
    quat_xyzw: np.ndarray     # marker (FC / lower-arm frame) -> NED


class Mocap:
    """Motion capture of the lower-arm rigid body (see module docstring)."""

    def __init__(self, rate_hz: float = 120.0, *, pos_noise_m: float = 0.0005,
                 att_noise_rad: float = math.radians(0.1), latency_s: float = 0.01,
                 dropout_prob: float = 0.005, dropout_mean_s: float = 0.05,
                 noise: bool = True, seed: int = 0, faults=None, jitter_s: float = 0.0):
        self.rate_hz = float(rate_hz)
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"Mocap.rate_hz must be > 0, got {rate_hz!r}")
        self.pos_noise = _nonneg("pos_noise_m", pos_noise_m)
        self.att_noise = _nonneg("att_noise_rad", att_noise_rad)
        self.latency = _nonneg("latency_s", latency_s)
        self.jitter = _nonneg("jitter_s", jitter_s)
        # its own stream, so a jitter leaves the noise and dropouts of a seed unchanged
        self._jitter_rng = np.random.default_rng([seed, 7919])
        self._last_arrival = -math.inf
        self.dropout_prob = _nonneg("dropout_prob", dropout_prob)
        if self.dropout_prob > 1.0:
            raise ValueError(f"dropout_prob must be in [0, 1], got {dropout_prob!r}")
        self.dropout_mean = _nonneg("dropout_mean_s", dropout_mean_s)
        self.noise = bool(noise)
        self._rng = np.random.default_rng(seed)
        self._queue: deque = deque()
        self._next_t = 0.0
        self._dropout_until = -math.inf
        self.n_sampled = 0
        self.n_dropped = 0
        self.n_frozen = 0
        self.faults = faults
        self._last_sample = None

    def reset(self, t0: float = 0.0) -> None:
        self._queue.clear()
        self._next_t = float(t0)
        self._dropout_until = -math.inf
        self._last_sample = None
        self._last_arrival = -math.inf

    def due(self, t: float) -> bool:
        """True when a measurement should be taken at time ``t`` (its own clock)."""
        return t >= self._next_t - 1e-9

    def measure(self, t: float, pos_ned, R_marker: np.ndarray) -> None:
        """Take one measurement of the true marker pose at ``t`` (queued for latency)."""
        self._next_t += 1.0 / self.rate_hz
        if self._next_t <= t:                     # caller skipped samples: resync
            self._next_t = t + 1.0 / self.rate_hz
        self.n_sampled += 1
        latency = self.latency
        if self.jitter > 0.0:
            latency += self._jitter_rng.exponential(self.jitter)
        if self.faults is not None:
            st = self.faults.state(t)
            if not st.nominal:
                if st.mocap_dropout:
                    self.n_dropped += 1
                    return
                latency += st.mocap_extra_latency_s
                if st.mocap_freeze:
                    last = self._last_sample
                    if last is None:
                        self.n_dropped += 1
                    else:
                        self.n_frozen += 1
                        self._queue.append(MocapSample(t, self._arrival(t + latency), last.pos_ned,
                                                       last.quat_xyzw))
                    return
        if t < self._dropout_until:
            self.n_dropped += 1
            return
        if self.noise and self.dropout_prob > 0.0 and self._rng.random() < self.dropout_prob:
            self._dropout_until = t + self._rng.exponential(self.dropout_mean)
            self.n_dropped += 1
            return
        pos = np.array(pos_ned, dtype=float)
        R = np.asarray(R_marker, dtype=float)
        if self.noise:
            n = self._rng.normal(0.0, 1.0, 6)
            pos = pos + self.pos_noise * n[:3]
            R = small_rotation(self.att_noise * n[3:]) @ R
        sample = MocapSample(t, self._arrival(t + latency), pos, R_to_quat_xyzw(R))
        self._last_sample = sample
        self._queue.append(sample)

    def _arrival(self, t_arrive: float) -> float:
        """In-order delivery: not before the previous sample's arrival."""
        if t_arrive < self._last_arrival:
            t_arrive = self._last_arrival
        self._last_arrival = t_arrive
        return t_arrive

    def poll(self, t: float) -> list:
        """Samples that have arrived by ``t`` (oldest first)."""
        out = []
        q = self._queue
        while q and q[0].arrival_s <= t + 1e-12:
            out.append(q.popleft())
        return out
