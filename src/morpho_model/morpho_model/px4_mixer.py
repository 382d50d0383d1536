"""What PX4 does with normalised torque/thrust on the MorphoCopter: a fixed quad-X mixer.

Pure numpy. The paper sends tau_des and T to PX4 in offboard mode and lets PX4's mixer
drive the motors (section III-B, after eq. 25). PX4 knows nothing of the fold: its mixer
keeps the alpha = 0 X geometry at every alpha, which is exactly what eq. (25)'s gain
scaling compensates for. This module models that mixer and the scaling a bridge needs.

Mixer (PX4 legacy ``MultirotorMixer``, the path that honours SET_ACTUATOR_CONTROL_TARGET
on PX4 <= v1.13). Rotor i at angle theta_i (FRD, from body x toward body y) at alpha = 0
gets the scales

    roll_i = -sin(theta_i),   pitch_i = cos(theta_i),   yaw_i = spin_i,   thrust_i = 1

(for a symmetric X: +-0.7071, +-0.7071, +-1, 1 -- PX4's ``quad_x`` table). Here spin_i is
the *vehicle's* spin direction (+1 counter-clockwise seen from above): the MorphoCopter's
rotors turn opposite to PX4's default quad X so that the tilted rotors' reaction moments
add to roll (eq. 6), and the airframe's yaw scales follow suit. Outputs
``u = roll*roll_i + pitch*pitch_i + thrust`` are desaturated PX4-style with airmode off:

1. reduce (never increase) the thrust to bring outputs under 1;
2. shift along the roll, then the pitch scale vector to unsaturate (reduces those
   accelerations rather than clip unevenly);
3. add yaw, desaturate along the yaw vector (allowing 15 % headroom above full output,
   i.e. yaw has the lowest priority), then reduce thrust again if still above 1;
4. clip to [0, 1] and map to the idle..full range: motor thrust
   ``T_i = T_min + u_i (T_max - T_min)`` (PX4's linear thrust model, THR_MDL_FAC = 0,
   with the idle thrust ``rotors.thrust_min_n``).

``normalize(T, tau)`` is the inverse of the unsaturated mix at the *true* alpha = 0
geometry (tilted rotors, rotor heights, spins: ``effectiveness_matrix(0)``): the controls
that make PX4 produce exactly [T, tau] when the arms are at alpha = 0. This is the scaling
a MAVLink bridge applies for SET_ACTUATOR_CONTROL_TARGET.
"""
from __future__ import annotations

import math

import numpy as np

from morpho_model.geometry import effectiveness_matrix, rotor_positions_frd

__all__ = ["Px4Mixer"]

_EPS = 1e-7


def _desaturation_gain(vec, out, lo: float, hi: float) -> float:
    """Gain k so that out + k vec reduces the worst saturation (PX4's two-sided rule)."""
    k_min = 0.0
    k_max = 0.0
    for v, o in zip(vec, out):
        if -_EPS < v < _EPS:
            continue
        if o < lo:
            k = (lo - o) / v
            k_min, k_max = min(k_min, k), max(k_max, k)
        if o > hi:
            k = (hi - o) / v
            k_min, k_max = min(k_min, k), max(k_max, k)
    return k_min + k_max


def _minimize_saturation(vec, out: list, lo: float = 0.0, hi: float = 1.0,
                         reduce_only: bool = False) -> bool:
    """Shift ``out`` (a list, in place) along ``vec`` to unsaturate; True if it had to move.

    A second half-step balances the saturation when the output spread exceeds the range.
    ``reduce_only`` forbids a positive shift (used for thrust: never raise it to unsaturate).
    """
    if lo <= min(out) and max(out) <= hi:
        return False
    k1 = _desaturation_gain(vec, out, lo, hi)
    if reduce_only and k1 > 0.0:
        return False
    out[:] = [o + k1 * v for o, v in zip(out, vec)]
    k2 = 0.5 * _desaturation_gain(vec, out, lo, hi)
    out[:] = [o + k2 * v for o, v in zip(out, vec)]
    return k1 != 0.0 or k2 != 0.0


class Px4Mixer:
    """PX4's fixed quad-X mixing (alpha = 0 geometry) of normalised controls.

    ``mix(controls)`` -> rotor thrust commands (N); ``controls`` = [roll, pitch, yaw] in
    [-1, 1] and throttle in [0, 1] (values outside are clipped, as PX4 does).
    After each call ``last_saturated`` tells whether PX4 had to desaturate or clip.
    """

    def __init__(self, vehicle):
        self.vehicle = vehicle
        pos = rotor_positions_frd(0.0, vehicle)
        theta = np.arctan2(pos[:, 1], pos[:, 0])
        self.roll_scale = -np.sin(theta)
        self.pitch_scale = np.cos(theta)
        self.yaw_scale = np.asarray(vehicle.rotors.spin, dtype=float)
        self.thrust_scale = np.ones(4)
        #: outputs = M @ [roll, pitch, yaw, throttle] before saturation handling
        self._scales = tuple(tuple(float(x) for x in v) for v in (
            self.roll_scale, self.pitch_scale, self.yaw_scale, self.thrust_scale))
        self.M = np.column_stack([self.roll_scale, self.pitch_scale, self.yaw_scale,
                                  self.thrust_scale])
        self.thrust_min_n = float(vehicle.rotors.thrust_min_n)
        self.thrust_max_n = float(vehicle.rotors.thrust_max_n)
        span = self.thrust_max_n - self.thrust_min_n
        B0 = effectiveness_matrix(0.0, vehicle)
        # [T, tau] = B0 (T_min 1 + span M c)  =>  c = (B0 span M)^-1 ([T, tau] - B0 T_min 1)
        self._N = np.linalg.inv(B0 @ self.M * span)
        self._w_idle = B0 @ np.full(4, self.thrust_min_n)
        self.last_saturated = False
        self.last_outputs = np.zeros(4)

    def outputs(self, controls) -> np.ndarray:
        """Normalised motor outputs in [0, 1] after PX4's airmode-off saturation handling."""
        c = np.asarray(controls, dtype=float).reshape(-1)
        if c.shape != (4,):
            raise ValueError(f"controls must be [roll, pitch, yaw, throttle], got {controls!r}")
        c = [float(x) if math.isfinite(x) else 0.0 for x in c]   # PX4 treats NaN as 0
        roll, pitch, yaw = (min(1.0, max(-1.0, x)) for x in c[:3])
        thrust = min(1.0, max(0.0, c[3]))
        rs, ps, ys, ts = self._scales
        out = [roll * a + pitch * b + thrust * t for a, b, t in zip(rs, ps, ts)]
        full = [o + yaw * y for o, y in zip(out, ys)]
        if 0.0 <= min(out) and max(out) <= 1.0 and 0.0 <= min(full) and max(full) <= 1.0:
            # nothing saturates: every desaturation step below would be a no-op
            self.last_saturated = False
            self.last_outputs = np.array(full)
            return self.last_outputs
        sat = _minimize_saturation(ts, out, reduce_only=True)
        sat |= _minimize_saturation(rs, out)
        sat |= _minimize_saturation(ps, out)
        out = [o + yaw * y for o, y in zip(out, ys)]
        sat |= _minimize_saturation(ys, out, 0.0, 1.15)
        sat |= _minimize_saturation(ts, out, reduce_only=True)
        clipped = [min(1.0, max(0.0, o)) for o in out]
        sat |= any(abs(a - b) > 1e-9 for a, b in zip(clipped, out))
        self.last_saturated = bool(sat)
        self.last_outputs = np.array(clipped)
        return self.last_outputs

    def mix(self, controls) -> np.ndarray:
        """Rotor thrust commands (N, PX4 rotor order) for normalised ``controls``."""
        u = self.outputs(controls)
        return self.thrust_min_n + u * (self.thrust_max_n - self.thrust_min_n)

    def normalize(self, thrust_n: float, torque_frd) -> np.ndarray:
        """Controls [roll, pitch, yaw, throttle] for collective thrust T (N) and body torque (N m).

        Exact inverse of the unsaturated :meth:`mix` at the alpha = 0 geometry, clipped to
        the ranges PX4 accepts ([-1, 1] for torques, [0, 1] for throttle). Non-finite input
        raises ValueError.
        """
        tq = np.asarray(torque_frd, dtype=float).reshape(-1)
        if tq.shape != (3,):
            raise ValueError(f"torque_frd must have 3 entries, got {torque_frd!r}")
        w = np.array([float(thrust_n), tq[0], tq[1], tq[2]])
        if not np.isfinite(w.sum()):
            raise ValueError(f"thrust_n and torque_frd must be finite, got {thrust_n!r}, {torque_frd!r}")
        r, p, y, t = (self._N @ (w - self._w_idle)).tolist()
        return np.array([min(1.0, max(-1.0, r)), min(1.0, max(-1.0, p)),
                         min(1.0, max(-1.0, y)), min(1.0, max(0.0, t))])

    def wrench_at_alpha0(self, controls) -> np.ndarray:
        """[T, tau_x, tau_y, tau_z] the mixed controls would produce at alpha = 0 (for tests)."""
        return effectiveness_matrix(0.0, self.vehicle) @ self.mix(controls)

    @property
    def hover_throttle(self) -> float:
        """Throttle that holds the weight at alpha = 0 with zero torque."""
        return float(self.normalize(self.vehicle.weight_n, np.zeros(3))[3])

