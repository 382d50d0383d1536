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
How PX4 drives the servo (:class:`ServoWiring`, :class:`ServoCalibration`) is described once
here, for the bridge (what it commands, how it reads PX4's reported output back) and the
simulated PX4 (what a received command does to the servo).

Forward kinematics are tabulated on 2001 points at construction and interpolated
(error < 1e-6 rad), so a servo step costs a few microseconds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

__all__ = ["FoldServo", "FoldWiringConfig", "SERVO_WIRING", "ServoCalibration", "ServoWiring", "vehicle_linkage"]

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


@dataclass(frozen=True)
class ServoWiring:
    """Where the fold servo hangs on PX4's outputs and its two calibration endpoints.

    ``actuator_set``: the Peripheral via Actuator Set (DO_SET_ACTUATOR index) PX4 maps onto
    the servo's output; ``servo_output``: that output's number (servoN_raw of
    SERVO_OUTPUT_RAW); ``value_at_alpha_*`` / ``pwm_at_alpha_*_us``: the actuator value and
    pulse width that put the horn at the alpha = 0 toggle and at the other end of the
    linkage's input range (swap them for a reversed servo). The bridge's and the simulator's
    ``fold_<field>`` parameters are these fields.
    """

    actuator_set: int = 1
    servo_output: int = 9
    value_at_alpha_min: float = -1.0
    value_at_alpha_max: float = 1.0
    pwm_at_alpha_min_us: float = 1000.0
    pwm_at_alpha_max_us: float = 2000.0

    def __post_init__(self):
        if not 1 <= self.actuator_set <= 6:
            raise ValueError(f"fold_actuator_set = {self.actuator_set} must be 1..6 (Peripheral via "
                             "Actuator Set 1..6)")
        if not 1 <= self.servo_output <= 16:
            raise ValueError(f"fold_servo_output = {self.servo_output} must be 1..16 (SERVO_OUTPUT_RAW "
                             "servo1_raw..servo16_raw)")
        for name in ("value_at_alpha_min", "value_at_alpha_max"):
            v = getattr(self, name)
            if not -1.0 <= v <= 1.0:
                raise ValueError(f"fold_{name} = {v} must be in [-1, 1] (DO_SET_ACTUATOR range)")
        if self.value_at_alpha_min == self.value_at_alpha_max:
            raise ValueError("fold_value_at_alpha_min and fold_value_at_alpha_max must differ")
        for name in ("pwm_at_alpha_min_us", "pwm_at_alpha_max_us"):
            v = getattr(self, name)
            if not 500.0 <= v <= 2500.0:
                raise ValueError(f"fold_{name} = {v} must be in [500, 2500] us")
        if self.pwm_at_alpha_min_us == self.pwm_at_alpha_max_us:
            raise ValueError("fold_pwm_at_alpha_min_us and fold_pwm_at_alpha_max_us must differ")

    @classmethod
    def of(cls, cfg) -> "ServoWiring":
        """The wiring of a configuration with ``fold_<field>`` attributes (bridge, simulated PX4)."""
        return cls(**{f.name: getattr(cfg, "fold_" + f.name) for f in fields(cls)})


#: the wiring the shipped configuration assumes (the configurations' defaults)
SERVO_WIRING = ServoWiring()


@dataclass
class FoldWiringConfig:
    """The fold servo's wiring as a configuration's flat ``fold_*`` fields (the names of the
    bridge's and the simulated PX4's parameters): both configurations derive from this."""

    fold_actuator_set: int = SERVO_WIRING.actuator_set
    fold_servo_output: int = SERVO_WIRING.servo_output
    fold_value_at_alpha_min: float = SERVO_WIRING.value_at_alpha_min
    fold_value_at_alpha_max: float = SERVO_WIRING.value_at_alpha_max
    fold_pwm_at_alpha_min_us: float = SERVO_WIRING.pwm_at_alpha_min_us
    fold_pwm_at_alpha_max_us: float = SERVO_WIRING.pwm_at_alpha_max_us

    def fold_wiring(self) -> ServoWiring:
        """The fields as a validated :class:`ServoWiring` (ValueError naming the field)."""
        return ServoWiring.of(self)


class ServoCalibration:
    """Servo angle (rad, 0 at the alpha = 0 toggle) <-> actuator value in [-1, 1] and PWM (us).

    A hobby servo's angle is linear in its pulse width, so both maps are linear between the
    :class:`ServoWiring`'s endpoints over ``input_range_rad`` (the linkage's input range,
    :attr:`FoldServo.servo_max`); angles and inverses are clipped to the travel.
    """

    def __init__(self, input_range_rad: float, wiring: ServoWiring = SERVO_WIRING):
        if not input_range_rad > 0:
            raise ValueError("servo input range must be positive")
        self.input_range_rad = float(input_range_rad)
        self.wiring = wiring
        self.v0, self.v1 = float(wiring.value_at_alpha_min), float(wiring.value_at_alpha_max)
        self.p0, self.p1 = float(wiring.pwm_at_alpha_min_us), float(wiring.pwm_at_alpha_max_us)

    def _fraction(self, servo_rad: float) -> float:
        return min(1.0, max(0.0, float(servo_rad) / self.input_range_rad))

    def actuator_value(self, servo_rad: float) -> float:
        return self.v0 + self._fraction(servo_rad) * (self.v1 - self.v0)

    def pwm_us(self, servo_rad: float) -> float:
        return self.p0 + self._fraction(servo_rad) * (self.p1 - self.p0)

    def servo_from_value(self, value: float) -> float:
        """Inverse of :meth:`actuator_value` (what a servo does with a received value)."""
        s = (float(value) - self.v0) / (self.v1 - self.v0)
        return min(1.0, max(0.0, s)) * self.input_range_rad

    def servo_from_pwm(self, pwm_us: float) -> float:
        s = (float(pwm_us) - self.p0) / (self.p1 - self.p0)
        return min(1.0, max(0.0, s)) * self.input_range_rad
