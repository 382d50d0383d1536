"""Physical ranges of the loops' inputs, and the one place each loop counts what it rejects. Pure.

A finite number is not yet a measurement: a gyro of 1e300 rad/s or a mocap position 5 km
away passes every NaN check and then drives the controllers to absurd outputs. Each loop
input has a range here, next to why it is that number; the loops (:mod:`morpho_control.loops`)
and the estimator (:mod:`morpho_control.estimator`) check their inputs against these at
the one entry of each edge, reject what is outside (the value is not used), count it per
field, log the first of a burst (:class:`Rejections`) and report a non-OK status while
rejections go on.

The checks are mostly scalar comparisons (no objects per sample); their cost, measured, is
in ``src/morpho_control/README.md`` (a few us against rclpy's ~0.5-1 ms per callback).

``python -m morpho_control.plausibility`` prints :func:`ranges` as the table of
``docs/bad-input.md``.
"""
from __future__ import annotations

import math

from morpho_model.limits import WORLD_COORD_MAX_M

__all__ = ["GYRO_MAX_RAD_S", "ACCEL_MAX_MPS2", "POSITION_MAX_M", "FUTURE_STAMP_MAX_S", "QUAT_NORM_TOL",
           "FALL_HEIGHT_M", "TRACK_SPEED_MAX_MPS", "YAW_MAX_RAD", "ROTATION_TOL", "speed_max_mps", "thrust_accel_max_mps2",
           "trajectory_accel_max_mps2", "max_abs3", "norm3", "Rejections"]

#: 2000 deg/s: the largest full-scale range of the IMUs PX4 flight controllers carry
#: (ICM-20602/20689/42688-P, BMI055/088 gyros: +/-2000 dps), which PX4 configures; a reading
#: beyond it cannot come from the sensor.
GYRO_MAX_RAD_S = math.radians(2000.0)
#: 16 g: the accelerometers' largest range as PX4 configures them (ICM-20602/42688-P: +/-16 g;
#: PX4 sets the BMI088 to 24 g, but clips it at the same order); per axis, as the sensor clips.
ACCEL_MAX_MPS2 = 16.0 * 9.80665
#: 1 km: the mocap/world volume, the same bound the mission loader puts on waypoints
#: (docs/bad-input.md); per axis.
POSITION_MAX_M = WORLD_COORD_MAX_M
#: A stamp ahead of the receiving node's clock by more than this is a clock error, not a
#: sample: a synchronised mocap host (chrony/PTP) is ms off, a use_sim_time node lags /clock
#: by a few of its periods; 0.5 s is far beyond both and far below a clock error that matters
#: (the reviewer's 60 s blinded the estimator for the rest of the run).
FUTURE_STAMP_MAX_S = 0.5
#: |q| of a quaternion the loops take (the message converters already refuse outside 0.9..1.1).
QUAT_NORM_TOL = 0.1
#: The highest free fall a plausible velocity allows for (an indoor hall, a net cage): 20 m.
FALL_HEIGHT_M = 20.0
#: Where no vehicle is at hand (the estimator is vehicle-agnostic): the fastest a tracked
#: body plausibly moves, :func:`speed_max_mps` of the shipped vehicle (22.3 m/s) rounded up.
#: A vehicle with a faster position loop needs a larger one (EstimatorParams.max_speed_mps).
TRACK_SPEED_MAX_MPS = 25.0
#: An unwrapped heading beyond ~160 turns is no heading (and cos/sin lose their precision).
YAW_MAX_RAD = 1000.0
#: R^T R - I of a rotation setpoint, largest element (a quaternion's matrix is exact to 1e-15).
ROTATION_TOL = 1e-3


#: A reported fold angle may lie this far outside the vehicle's fold range (servo calibration,
#: the linkage's end play); beyond it the report is no fold angle of this vehicle.
FOLD_STATE_MARGIN_RAD = math.radians(10.0)


def fold_state_range_rad(fold) -> tuple[float, float]:
    """The fold angles a `/morpho/fold/state` may report [rad]: the vehicle's fold range
    (``vehicle.fold``) widened by :data:`FOLD_STATE_MARGIN_RAD` on each side."""
    return (float(fold.alpha_min_rad) - FOLD_STATE_MARGIN_RAD, float(fold.alpha_max_rad) + FOLD_STATE_MARGIN_RAD)


def speed_max_mps(vehicle) -> float:
    """The fastest the vehicle can plausibly move [m/s]: its position loop's speed limit
    (1.25 x ``limits.max_speed_mps``) plus a free fall from :data:`FALL_HEIGHT_M`
    (2.5 + 19.8 = 22.3 m/s for the shipped vehicle)."""
    return 1.25 * float(vehicle.limits.max_speed_mps) + math.sqrt(2.0 * vehicle.gravity_mps2 * FALL_HEIGHT_M)


def thrust_accel_max_mps2(vehicle) -> float:
    """The largest |f_des / m| the rotors can give: four rotors at full thrust along the body
    axis, 4 T_max / m (an upper bound: the tilt cos(delta) only lowers it) [m/s^2]."""
    return 4.0 * float(vehicle.rotors.thrust_max_n) / float(vehicle.mass_kg)


def trajectory_accel_max_mps2(vehicle) -> float:
    """The largest kinematic acceleration a trajectory can ask of the vehicle: full thrust plus
    gravity (diving at full thrust) [m/s^2]."""
    return thrust_accel_max_mps2(vehicle) + float(vehicle.gravity_mps2)


def max_abs3(a) -> float:
    """max |a_i| of a 3-vector (NaN-safe: a NaN gives NaN, which fails every ``<=``)."""
    x, y, z = a
    return max(abs(x), abs(y), abs(z)) if x == x and y == y and z == z else math.nan


def norm3(a) -> float:
    """|a| of a 3-vector, without overflow (1e300 gives 1e300, not inf); NaN when any is NaN
    and none infinite (IEEE hypot: inf wins), which fails every ``<=`` either way."""
    x, y, z = a
    return math.hypot(x, y, z)


class Rejections:
    """Counts of rejected inputs per field, the first of each burst as a log line, and whether
    rejections are going on.

    Time is the loop's own (the newest accepted trigger stamp, given by the caller), so a
    rejected sample with an absurd stamp cannot move it. A burst ends after ``quiet_s`` of the
    loop's time without a rejection; while one lasts :meth:`active` is True (the status is
    then not OK). ``reject`` returns the line to log for the first rejection of a burst (field,
    value, reason), None for the rest, which are only counted.
    """

    __slots__ = ("counts", "total", "last", "quiet_s", "_last_t", "_burst", "_in_burst")

    def __init__(self, quiet_s: float = 1.0):
        self.counts: dict[str, int] = {}
        self.total = 0
        self.last = ""
        self.quiet_s = float(quiet_s)
        self._last_t: float | None = None
        self._burst = 0
        self._in_burst = False

    def reject(self, t_loop: float | None, field: str, value, reason: str) -> str | None:
        self.counts[field] = self.counts.get(field, 0) + 1
        self.total += 1
        self.last = f"{field} = {_fmt(value)}: {reason}"
        if self._in_burst and self._last_t is not None and t_loop is not None and t_loop - self._last_t > self.quiet_s:
            self._in_burst = False
        self._last_t = t_loop if t_loop is not None else self._last_t
        self._burst += 1
        if self._in_burst:
            return None
        self._in_burst, self._burst = True, 1
        return f"input rejected: {self.last} (further rejections counted, not logged, until {self.quiet_s:g} s without one)"

    def active(self, t_loop: float | None) -> bool:
        """Rejections within ``quiet_s`` of the loop time ``t_loop`` (or no accepted time since)."""
        if not self._in_burst:
            return False
        if self._last_t is None or t_loop is None or t_loop - self._last_t <= self.quiet_s:
            return True
        return False

    def end_of_burst(self, t_loop: float | None) -> str | None:
        """The line to log once a burst is over (call with each accepted trigger's stamp)."""
        if self._in_burst and self._last_t is None:
            self._last_t = t_loop        # rejected before any accepted time: quiet from the first one
        if self._in_burst and not self.active(t_loop):
            self._in_burst = False
            return f"inputs accepted again after {self._burst} rejected (last: {self.last})"
        return None

    def values(self) -> dict:
        """Diagnostic values: the count per field and the last rejection."""
        out = {f"rejected.{k}": str(v) for k, v in sorted(self.counts.items())}
        out["rejected_total"] = str(self.total)
        if self.last:
            out["rejected_last"] = self.last
        return out


def _fmt(value) -> str:
    try:
        return repr([float(v) for v in value])
    except TypeError:
        return repr(value)
    except ValueError:
        return repr(value)


def ranges(vehicle) -> list[tuple[str, str, str, str]]:
    """(edge, field, accepted range, why) of every input the loops check, read from loops
    built as the nodes build them (their defaults), so ``docs/bad-input.md`` cannot drift
    from the code: the section there is this table (``python -m morpho_control.plausibility``,
    checked by ``test_plausibility.py::test_the_docs_table_is_the_generated_one``)."""
    from morpho_msgs_py.param_spec import defaults

    from .estimator import EstimatorParams
    from .landing import ImuVelocity
    from .params import attitude_specs, build_attitude_loop, build_position_loop, position_specs

    att = build_attitude_loop(vehicle, defaults(attitude_specs(vehicle)))
    pos = build_position_loop(vehicle, defaults(position_specs(vehicle)))
    est, iv = EstimatorParams(), ImuVelocity()
    lo, hi = att.alpha_range_rad
    tq = ", ".join(f"{x:.3g}" for x in att.torque_max_frd)
    volume = f"\\|x\\|, \\|y\\|, \\|z\\| <= {POSITION_MAX_M:g} m"
    unit_q = f"\\|q\\| within 1 +/- {QUAT_NORM_TOL:g}"
    return [
        ("`/mocap/pose` -> state_estimator", "pose.position", volume, "the lab/world volume, the mission loader's bound"),
        ("`/mocap/pose` -> state_estimator", "pose.orientation", unit_q, "a rotation, not a scaled one"),
        ("`/mocap/pose` -> state_estimator", "header.stamp",
         f"<= {FUTURE_STAMP_MAX_S:g} s ahead of the node's clock",
         "a synchronised mocap host is ms off; a stamp adopted from the future made every later pose 'out of order'"),
        ("`/mocap/pose` -> state_estimator", "innovation",
         f"> {est.gate_sigma:g} sigma and > {est.jump_m:g} m: outlier; restart only after {est.reinit_after} outliers "
         f"forming one track (<= {est.max_speed_mps:g} m/s x interval + {est.jump_m:g} m)",
         "an isolated jump or scattered outliers are the tracker's, not the body's"),
        ("`/morpho/fold/state` -> state_estimator", "fold_joint position",
         f"[{lo:.3f}, {hi:.3f}] rad", "the fold range +/- 10 deg (it turns the lower-arm marker's attitude)"),
        ("`/morpho/imu` -> attitude_controller", "angular_velocity",
         f"per axis <= {GYRO_MAX_RAD_S:.4g} rad/s ({math.degrees(GYRO_MAX_RAD_S):.0f} deg/s)",
         "full scale of the gyros PX4 boards carry"),
        ("`/morpho/imu` -> attitude_controller", "linear_acceleration", f"per axis <= {ACCEL_MAX_MPS2:.4g} m/s^2 (16 g)",
         "full scale of the accelerometers as PX4 configures them"),
        ("`/morpho/imu` -> attitude_controller", "orientation", unit_q, "a rotation"),
        ("`/morpho/imu` -> attitude_controller", "header.stamp",
         f"<= {FUTURE_STAMP_MAX_S:g} s after the previous sample, or confirmed by the next one",
         "one sample from the future would make the fresh setpoints look stale; a real gap is taken at its second sample"),
        ("`/morpho/attitude/setpoint` -> attitude_controller", "rotation",
         f"\\|R^T R - I\\| <= {ROTATION_TOL:g}, det R > 0", "a rotation matrix"),
        ("`/morpho/attitude/setpoint` -> attitude_controller", "f_des / m",
         f"\\|f\\| <= {att.force_max_mps2:.4g} m/s^2", "4 T_max / m: all four rotors at full thrust"),
        ("`/morpho/attitude/setpoint` -> attitude_controller", "velocity",
         f"\\|v\\| <= {att.speed_max_mps:.4g} m/s",
         f"1.25 x the vehicle's max speed plus a fall from {FALL_HEIGHT_M:g} m; the safe descent starts from it"),
        ("`/morpho/attitude/setpoint` -> attitude_controller", "header.stamp",
         f"<= {FUTURE_STAMP_MAX_S:g} s ahead of the newest IMU sample", "as the mocap stamp"),
        ("`/morpho/fold/state` -> attitude_controller", "fold_joint position",
         f"[{lo:.3f}, {hi:.3f}] rad", "the fold range +/- 10 deg"),
        ("attitude_controller -> `/morpho/wrench/setpoint`", "thrust, torque",
         f"thrust [0, {att.thrust_max_n:.4g}] N; \\|torque\\| per axis <= [{tq}] N m (saturated); beyond "
         f"{_absurd_factor():g} x: safe output", "what the rotors can give through PX4's alpha = 0 mixer"),
        ("safe descent (attitude_controller)", "learnt accelerometer bias",
         f"per axis <= {iv.max_bias_mps2:g} m/s^2, else 0", "ten times a calibrated MEMS bias"),
        ("`/morpho/odometry` -> position_controller", "pose.position", volume, "as the mocap"),
        ("`/morpho/odometry` -> position_controller", "twist.linear", f"\\|v\\| <= {pos.speed_max_mps:.4g} m/s",
         "as the attitude setpoint's velocity"),
        ("`/morpho/odometry` -> position_controller", "pose.orientation", unit_q, "a rotation"),
        ("`/morpho/odometry` -> position_controller", "header.stamp",
         f"<= {FUTURE_STAMP_MAX_S:g} s after the previous sample, or confirmed by the next one", "as the IMU stamp"),
        ("`/morpho/trajectory/setpoint` -> position_controller", "position", volume, "the mission loader's bound"),
        ("`/morpho/trajectory/setpoint` -> position_controller", "velocity", f"\\|v\\| <= {pos.speed_max_mps:.4g} m/s",
         "as the odometry"),
        ("`/morpho/trajectory/setpoint` -> position_controller", "acceleration",
         f"\\|a\\| <= {pos.accel_max_mps2:.4g} m/s^2", "full thrust plus gravity (a dive at full thrust)"),
        ("`/morpho/trajectory/setpoint` -> position_controller", "yaw", f"\\|yaw\\| <= {YAW_MAX_RAD:g} rad",
         "an unwrapped heading, not ~160 turns"),
    ]


def _absurd_factor() -> float:
    from .loops import ABSURD_OUTPUT_FACTOR

    return ABSURD_OUTPUT_FACTOR


def markdown_table(vehicle) -> str:
    """:func:`ranges` as the Markdown table of ``docs/bad-input.md``."""
    lines = ["| edge | field | accepted | why |", "|---|---|---|---|"]
    lines += [f"| {e} | {f} | {r} | {w} |" for e, f, r, w in ranges(vehicle)]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    from morpho_model.vehicle import load_vehicle

    print(markdown_table(load_vehicle()), end="")
