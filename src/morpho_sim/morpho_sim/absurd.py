"""Absurd inputs for the fuzz flight (issue 26): what the ``absurd_input`` fault puts on one
input of the graph, besides the real traffic. Pure (no rclpy, no sockets).

Each input has a short list of variants, every one outside the range its receiver accepts
(docs/bad-input.md): finite-but-absurd values, NaN, a stamp 60 s ahead. (Not a heading: the
setpoints carry it as a quaternion, so any yaw arrives as a valid one.) An injection is an
*extra* message (the real sample still goes out), so the lockstep keeps answering the real
samples and the receivers' checks are what stands between the absurd value and the vehicle.
:class:`Injector` says when the next injection is due and which variant it is; the sim node
builds the ROS messages (``ROS_INPUTS``), the simulated PX4 the MAVLink ones (``PX4_INPUTS``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["PX4_INPUTS", "ROS_INPUTS", "ABSURD_INPUTS", "VARIANTS", "Variant", "Injector", "STAMP_AHEAD_S"]

#: a stamp this far ahead of the sender's clock: a clock error, not a sample
STAMP_AHEAD_S = 60.0
FLT_MAX = 3.4028234663852886e38


@dataclass(frozen=True)
class Variant:
    """One absurd message: ``fields`` overrides the real message's values (names as the sender
    builds them: NED/FRD vectors, ``alpha_rad``, MAVLink field names), ``stamp_ahead_s`` moves
    its stamp."""

    label: str
    fields: dict
    stamp_ahead_s: float = 0.0


def _v(label: str, stamp_ahead_s: float = 0.0, **fields) -> Variant:
    return Variant(label, fields, stamp_ahead_s)


#: what the simulated PX4 sends (MAVLink, to the bridge)
PX4_INPUTS = ("px4_imu", "px4_attitude", "px4_battery", "px4_param")
#: what the sim node publishes on ROS topics (as a mocap driver, or as a broken node would)
ROS_INPUTS = ("mocap", "odometry", "imu", "fold_state", "trajectory_setpoint", "attitude_setpoint")
ABSURD_INPUTS = PX4_INPUTS + ROS_INPUTS

VARIANTS: dict[str, tuple[Variant, ...]] = {
    # HIGHRES_IMU: gyro at FLT_MAX (a corrupted frame with a valid CRC), 1e30 specific force, NaN
    "px4_imu": (_v("gyro FLT_MAX", xgyro=FLT_MAX), _v("accel 1e30", zacc=-1e30), _v("gyro NaN", ygyro=math.nan),
                _v("gyro 500 rad/s", zgyro=500.0)),
    # ATTITUDE_QUATERNION: body rates no gyro measures, a zero quaternion
    "px4_attitude": (_v("rates 1e30", rollspeed=1e30), _v("zero quaternion", q1=0.0, q2=0.0, q3=0.0, q4=0.0)),
    # BATTERY_STATUS: ten cells of 65534 mV (655 V), 127 % remaining
    "px4_battery": (_v("655 V", voltages=[65534] * 10), _v("127 %", battery_remaining=127)),
    # PARAM_VALUE, unsolicited: NaN for a gain the bridge schedules, a PX4 parameter at 1e30
    "px4_param": (_v("MC_ROLLRATE_K NaN", param_id="MC_ROLLRATE_K", param_value=math.nan),
                  _v("COM_PREARM_MODE 1e30", param_id="COM_PREARM_MODE", param_value=1e30),
                  _v("MC_PITCHRATE_K inf", param_id="MC_PITCHRATE_K", param_value=math.inf)),
    # /mocap/pose (NED here; the sim node converts to the mocap's convention)
    "mocap": (_v("5 km away", pos_ned=(5000.0, 0.0, -1.0)), _v("1e300 m", pos_ned=(0.0, 0.0, -1e300)),
              _v("stamp +60 s", STAMP_AHEAD_S), _v("NaN position", pos_ned=(math.nan, 0.0, -1.0))),
    "odometry": (_v("5 km away", pos_ned=(5000.0, 0.0, -1.0)), _v("1e308 m/s", vel_ned=(0.0, 1e308, 0.0)),
                 _v("stamp +60 s", STAMP_AHEAD_S), _v("1e300 rad/s", omega_frd=(1e300, 0.0, 0.0))),
    "imu": (_v("gyro 1e300", omega_fc_frd=(1e300, 0.0, 0.0)), _v("accel 1e300", accel_fc_frd=(0.0, 0.0, -1e300)),
            _v("stamp +60 s", STAMP_AHEAD_S)),
    "fold_state": (_v("alpha 1e308", alpha_rad=1e308), _v("alpha -5 rad", alpha_rad=-5.0)),
    "trajectory_setpoint": (_v("acc 1e308", acc_ned=(0.0, 0.0, 1e308)), _v("5 km away", pos_ned=(5000.0, 0.0, -1.0)),
                            _v("vel 1e308", vel_ned=(1e308, 0.0, 0.0)), _v("vel NaN", vel_ned=(math.nan, 0.0, 0.0))),
    "attitude_setpoint": (_v("force 1e308", f_des_over_m_ned=(0.0, 0.0, -1e308)),
                          _v("velocity 1e308", vel_ned=(0.0, 0.0, 1e308)), _v("stamp +60 s", STAMP_AHEAD_S)),
}
assert set(VARIANTS) == set(ABSURD_INPUTS)


class Injector:
    """When injections are due, for the inputs one sender owns. Call :meth:`due` each step
    with the simulation time and the active ``absurd_input`` faults ((input, rate_hz) pairs);
    it returns the variants to send now, cycling through each input's list."""

    def __init__(self, inputs):
        self.inputs = tuple(inputs)
        self._next: dict[str, float] = {}
        self._k: dict[str, int] = {}
        self.sent: dict[str, int] = {}

    def due(self, t: float, active) -> list[tuple[str, Variant]]:
        out = []
        live = set()
        for name, rate_hz in active:
            if name not in self.inputs or name in live:
                continue
            live.add(name)
            nxt = self._next.get(name)
            if nxt is None:
                nxt = t
            if t + 1e-9 < nxt:
                self._next[name] = nxt
                continue
            k = self._k.get(name, 0)
            variants = VARIANTS[name]
            out.append((name, variants[k % len(variants)]))
            self._k[name] = k + 1
            self.sent[name] = self.sent.get(name, 0) + 1
            self._next[name] = max(nxt + 1.0 / rate_hz, t)
        for name in list(self._next):          # an input whose fault ended starts afresh next time
            if name not in live:
                del self._next[name]
        return out
