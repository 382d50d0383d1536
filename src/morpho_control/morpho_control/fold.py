"""The fold servo: commanded alpha -> servo angle -> rate-limited servo -> alpha. Pure numpy.

The servo has no encoder (DESIGN.md section 5), so the stack *estimates* the fold angle by
running this same model on the command; the simulator runs it as the truth (optionally
with a different servo speed to test the mismatch).

Path (paper section II-C): the commanded alpha is turned into a servo angle through the
four-bar linkage's inverse kinematics (:func:`morpho_model.linkage.inverse`), the servo
slews toward it at a constant angular speed (rate limit), and the arm angle follows from
the forward kinematics (:func:`morpho_model.linkage.forward`). The linkage is a
crank-rocker, so the arm is mechanically held in [0, alpha_max of the linkage]; commands
outside the reachable range are clipped to it. Because d alpha / d servo vanishes at the
two toggle positions, the arm moves slowly near alpha = 0 and alpha_max and fastest in
between, even though the servo turns at constant speed.

Servo speed: the vehicle file's ``fold.full_fold_time_s`` is the time for the whole servo
travel (the linkage's input range), i.e. servo rate = input_range / full_fold_time_s.

With ``linkage=None`` the model is an ideal rate-limited alpha (``fold.max_rate_rad_s``).
Forward kinematics are tabulated on 2001 points at construction and interpolated
(error < 1e-6 rad), so a servo step costs a few microseconds.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["FoldServo", "vehicle_linkage"]

_TABLE_POINTS = 2001


def vehicle_linkage(vehicle):
    """The vehicle file's four-bar (``linkage`` section) as a morpho_model Linkage."""
    from morpho_model.linkage import Linkage

    lk = vehicle.linkage
    return Linkage.from_lengths(lk.a_m, lk.b_m, lk.c_m, lk.d_m)


class FoldServo:
    """Kinematic fold model. ``linkage``: 'vehicle' (default, the file's four-bar), a
    :class:`morpho_model.linkage.Linkage`, or None (ideal rate-limited alpha).

    ``rate_scale`` multiplies the servo speed (1.0 = the vehicle file's).
    """

    def __init__(self, vehicle, linkage="vehicle", *, rate_scale: float = 1.0):
        if not (math.isfinite(rate_scale) and rate_scale > 0.0):
            raise ValueError(f"rate_scale must be positive, got {rate_scale!r}")
        self.vehicle = vehicle
        fold = vehicle.fold
        if isinstance(linkage, str):
            if linkage != "vehicle":
                raise ValueError(f"linkage must be 'vehicle', a Linkage or None, got {linkage!r}")
            linkage = vehicle_linkage(vehicle)
        self.linkage = linkage
        if linkage is None:
            self.servo_min, self.servo_max = fold.alpha_min_rad, fold.alpha_max_rad
            self.servo_rate_rad_s = fold.max_rate_rad_s * rate_scale
            self.alpha_min_rad, self.alpha_max_rad = fold.alpha_min_rad, fold.alpha_max_rad
            self._servo_tab = None
        else:
            from morpho_model import linkage as lk

            self.servo_min, self.servo_max = 0.0, float(linkage.input_range_rad)
            self.servo_rate_rad_s = self.servo_max / fold.full_fold_time_s * rate_scale
            self._servo_tab = np.linspace(0.0, self.servo_max, _TABLE_POINTS)
            self._alpha_tab = np.asarray(lk.forward(linkage, self._servo_tab), dtype=float)
            # Mechanical range: the linkage's, intersected with the vehicle's allowed range.
            self.alpha_min_rad = max(fold.alpha_min_rad, float(self._alpha_tab[0]))
            self.alpha_max_rad = min(fold.alpha_max_rad, float(self._alpha_tab[-1]))
        self.servo_rad = self.servo_min
        self.servo_target_rad = self.servo_min
        self.alpha_rad = self._alpha_of(self.servo_rad)
        self.alpha_rate_rad_s = 0.0
        self._last_cmd = None

    # -- kinematics -----------------------------------------------------------------
    def _alpha_of(self, servo: float) -> float:
        if self._servo_tab is None:
            return servo
        return float(np.interp(servo, self._servo_tab, self._alpha_tab))

    def servo_for_alpha(self, alpha_rad: float) -> float:
        """Servo angle that puts the arm at ``alpha_rad`` (clipped to the reachable range)."""
        a = min(max(float(alpha_rad), self.alpha_min_rad), self.alpha_max_rad)
        if self.linkage is None:
            return a
        from morpho_model import linkage as lk

        return float(lk.inverse(self.linkage, a))

    # -- commands and motion ----------------------------------------------------------
    def reset(self, alpha_rad: float = 0.0) -> None:
        """Put the servo at rest where the arm is at ``alpha_rad`` (clipped to the range)."""
        if not math.isfinite(float(alpha_rad)):
            raise ValueError(f"alpha_rad must be finite, got {alpha_rad!r}")
        self.servo_rad = self.servo_target_rad = self.servo_for_alpha(alpha_rad)
        self.alpha_rad = self._alpha_of(self.servo_rad)
        self.alpha_rate_rad_s = 0.0
        self._last_cmd = float(alpha_rad)

    def command_alpha(self, alpha_cmd_rad: float) -> None:
        """New fold setpoint (rad); non-finite commands are ignored (servo holds)."""
        a = float(alpha_cmd_rad)
        if not math.isfinite(a) or a == self._last_cmd:
            return
        self._last_cmd = a
        self.servo_target_rad = self.servo_for_alpha(a)

    def command_servo(self, servo_rad: float) -> None:
        """Direct servo setpoint (rad from the alpha = 0 toggle), clipped to the travel."""
        s = float(servo_rad)
        if not math.isfinite(s):
            return
        self._last_cmd = None
        self.servo_target_rad = min(max(s, self.servo_min), self.servo_max)

    def step(self, dt: float) -> float:
        """Advance the servo by ``dt`` seconds at its rate limit; returns the new alpha."""
        err = self.servo_target_rad - self.servo_rad
        if err == 0.0:
            self.alpha_rate_rad_s = 0.0
            return self.alpha_rad
        max_step = self.servo_rate_rad_s * dt
        self.servo_rad = self.servo_target_rad if abs(err) <= max_step else (
            self.servo_rad + math.copysign(max_step, err))
        alpha = self._alpha_of(self.servo_rad)
        self.alpha_rate_rad_s = (alpha - self.alpha_rad) / dt
        self.alpha_rad = alpha
        return alpha

    @property
    def moving(self) -> bool:
        return self.servo_target_rad != self.servo_rad
