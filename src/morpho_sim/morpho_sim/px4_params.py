"""PX4's parameters in the simulated PX4, and the MAVLink parameter protocol they are served by.

Pure Python (pymavlink message objects; no rclpy, no sockets).

* :class:`ParamStore` -- PX4's parameters by name, with PX4's MAVLink type
  (``MAV_PARAM_TYPE_REAL32`` or ``INT32``), PX4's default and the current value. Values are
  stored as PX4 stores them: float32 or int32. Indexes follow the names' order (PX4 sorts
  its parameters by name). A change is "notified" (PX4 publishes ``parameter_update``) only
  if it is one by PX4's test: any difference for INT32, more than FLT_EPSILON for REAL32 --
  so a NaN is stored, but not notified.
* :class:`ParamSubscription` -- how a PX4 module sees those notifications: a
  ``uORB::SubscriptionInterval`` on ``parameter_update`` with a 1 s interval (every module
  the stand-in models uses one): a change is picked up on the module's next cycle once 1 s
  has passed since the last one it took, so changes in quick succession reach it at most
  once a second.
* :class:`ParamProtocol` -- ``src/modules/mavlink/mavlink_parameters.cpp``: PARAM_REQUEST_LIST
  (first a ``_HASH_CHECK`` PARAM_VALUE with index -1, i.e. 65535 in PARAM_VALUE's uint16,
  then every parameter with param_index/param_count), PARAM_REQUEST_READ by name (param_index -1) or by index,
  PARAM_SET (answered with PARAM_VALUE holding the stored value, armed or not). INT32 values
  travel bytewise in the float field (``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE``). No
  answer at all, as PX4: an unknown name or index, a PARAM_SET whose type is not the
  parameter's, a message for another system or component. A non-finite REAL32 is stored
  and echoed (PX4 checks neither finiteness nor range).
* :func:`store_for` -- the store of one ``px4_version``: on '1.13' (legacy mixer,
  ``SYS_CTRL_ALLOC`` = 0) the rate/attitude parameters hold the gains the 1.13 stand-in
  flies and there are no ``CA_*`` parameters; on '1.14'/'1.15' also the control
  allocator's (``CA_ROTOR_COUNT``, ``CA_ROTOR0..11_*``, ``CA_METHOD``, ``CA_AIRFRAME``,
  ``MC_AIRMODE``), the gyro filters, ``MC_YAW_WEIGHT`` and ``MC_YAW_TQ_CUTOFF``, loaded from
  the MorphoCopter airframe file ``config/px4/morphocopter_4_2.params`` (QGroundControl's
  format). ``CA_ROTOR*`` come from :func:`morpho_model.px4_airframe.ca_rotor_params` at
  alpha = 0 for the vehicle flown (the shipped file holds exactly those of the shipped
  vehicle; a given ``airframe_file`` overrides them).

Regenerate the shipped airframe file (tune table below + ``ca_rotor_params(0.0, vehicle)``)::

    .venv/bin/python -m morpho_sim.px4_params --write      # --check: exit 1 if it differs
"""
from __future__ import annotations

import math
import re
import struct
import sys
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from morpho_model.mavlink import mavlink2  # noqa: E402

__all__ = ["REAL32", "INT32", "ParamDef", "ParamStore", "ParamSubscription", "ParamProtocol",
           "store_for", "param_defs", "MORPHOCOPTER_TUNE", "AIRFRAME_FILE", "airframe_path",
           "read_params_file", "airframe_file_text", "f32", "int32_as_float", "float_as_int32"]

REAL32 = mavlink2.MAV_PARAM_TYPE_REAL32       # 9
INT32 = mavlink2.MAV_PARAM_TYPE_INT32         # 6
UINT32 = mavlink2.MAV_PARAM_TYPE_UINT32       # 5 (the _HASH_CHECK value)
FLT_EPSILON = 1.1920929e-07
AIRFRAME_FILE = "px4/morphocopter_4_2.params"
HASH_CHECK = "_HASH_CHECK"


#: the largest finite float32 (PX4's REAL32 parameters)
FLOAT32_MAX = 3.4028234663852886e38
#: a number as QGroundControl writes it: decimal, optional sign, fraction and exponent; the
#: special words (nan, inf) and Python's extras (1_0, hexadecimal) are not
_PLAIN_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")
_PLAIN_INT = re.compile(r"[+-]?\d{1,12}")


def f32(x: float) -> float:
    """``x`` rounded to float32 (what PX4 stores), as a Python float."""
    return struct.unpack("<f", struct.pack("<f", float(x)))[0]


def int32_as_float(v: int) -> float:
    """INT32 value -> PARAM_VALUE/PARAM_SET float field, bytewise (PX4's encoding)."""
    return struct.unpack("<f", struct.pack("<i", int(v)))[0]


def float_as_int32(x: float) -> int:
    """The float field's four bytes read as the INT32 they carry."""
    return struct.unpack("<i", struct.pack("<f", float(x)))[0]


@dataclass(frozen=True)
class ParamDef:
    name: str
    ptype: int            # REAL32 | INT32
    default: float        # PX4's default (the firmware's)
    unit: str = ""
    text: str = ""


def _r(name, default, unit="", text=""):
    return ParamDef(name, REAL32, float(default), unit, text)


def _i(name, default, text=""):
    return ParamDef(name, INT32, int(default), "", text)


def _rate_defs() -> list[ParamDef]:
    """mc_rate_control_params.c (identical v1.13 - v1.15)."""
    out = []
    for axis, short, p, i, d in (("ROLL", "RR", 0.15, 0.2, 0.003), ("PITCH", "PR", 0.15, 0.2, 0.003),
                                 ("YAW", "YR", 0.2, 0.1, 0.0)):
        out += [_r(f"MC_{axis}RATE_P", p, "", f"{axis.lower()} rate P (torque per rad/s)"),
                _r(f"MC_{axis}RATE_I", i, "", f"{axis.lower()} rate I"),
                _r(f"MC_{axis}RATE_D", d, "", f"{axis.lower()} rate D (on the measured angular acceleration)"),
                _r(f"MC_{axis}RATE_FF", 0.0, "", f"{axis.lower()} rate feed-forward (not times K)"),
                _r(f"MC_{axis}RATE_K", 1.0, "", f"{axis.lower()} rate gain K (multiplies P, I and D)"),
                _r(f"MC_{short}_INT_LIM", 0.3, "", f"{axis.lower()} rate integrator limit")]
    return out


def _attitude_defs() -> list[ParamDef]:
    """mc_att_control_params.c."""
    return [_r("MC_ROLL_P", 6.5, "1/s"), _r("MC_PITCH_P", 6.5, "1/s"), _r("MC_YAW_P", 2.8, "1/s"),
            _r("MC_ROLLRATE_MAX", 220.0, "deg/s"), _r("MC_PITCHRATE_MAX", 220.0, "deg/s"),
            _r("MC_YAWRATE_MAX", 200.0, "deg/s")]


def _common_defs() -> list[ParamDef]:
    return [_r("COM_OF_LOSS_T", 1.0, "s", "offboard signal timeout"),
            _r("MPC_LAND_SPEED", 0.7, "m/s", "AUTO.LAND descent speed")]


def _allocator_defs() -> list[ParamDef]:
    """control_allocator module.yaml + the v1.14/v1.15 extras the model reads."""
    out = [_i("CA_AIRFRAME", 0, "0 = multirotor (the only one modelled)"),
           _i("CA_METHOD", 2, "0 pseudo-inverse + clipping, 1 sequential desaturation, 2 automatic"),
           _i("CA_ROTOR_COUNT", 0), _i("MC_AIRMODE", 0, "0 off, 1 roll/pitch, 2 roll/pitch/yaw"),
           _r("MC_YAW_WEIGHT", 0.4, "", "share of the yaw error commanded"),
           _r("MC_YAW_TQ_CUTOFF", 2.0, "Hz", "yaw torque setpoint low-pass"),
           _r("IMU_GYRO_CUTOFF", 40.0, "Hz", "gyro low-pass"),
           _r("IMU_DGYRO_CUTOFF", 30.0, "Hz", "angular acceleration (D term) low-pass")]
    for i in range(12):
        out += [_r(f"CA_ROTOR{i}_PX", 0.0, "m"), _r(f"CA_ROTOR{i}_PY", 0.0, "m"), _r(f"CA_ROTOR{i}_PZ", 0.0, "m"),
                _r(f"CA_ROTOR{i}_AX", 0.0), _r(f"CA_ROTOR{i}_AY", 0.0), _r(f"CA_ROTOR{i}_AZ", -1.0),
                _r(f"CA_ROTOR{i}_CT", 6.5, "N"), _r(f"CA_ROTOR{i}_KM", 0.05, "m")]
    return out


def _strict_defs() -> list[ParamDef]:
    """The strict stand-in's estimator, commander and output parameters (PX4 v1.14-v1.16 defaults:
    ekf2 module.yaml / ekf2_params.c, commander_params.c, sensors, pwm_out module.yaml)."""
    out = [_r("EKF2_EV_DELAY", 0.0, "ms", "vision measurement delay relative to IMU"),
           _i("EKF2_EV_CTRL", 15, "vision aiding bits: 0 hor. pos, 1 vert. pos, 2 vel, 3 yaw"),
           _i("EKF2_EV_QMIN", 0, "minimum vision quality"),
           _i("EKF2_EV_NOISE_MD", 0, "0 = use the message's covariance, 1 = the EKF2_EV*_NOISE params"),
           _r("EKF2_EVP_NOISE", 0.1, "m", "vision position noise (minimum)"),
           _r("EKF2_EVV_NOISE", 0.1, "m/s", "vision velocity noise (minimum)"),
           _r("EKF2_EVA_NOISE", 0.1, "rad", "vision angle noise (minimum)"),
           _r("EKF2_EVP_GATE", 5.0, "SD", "vision position innovation gate"),
           _r("EKF2_EVV_GATE", 3.0, "SD", "vision velocity innovation gate"),
           _r("EKF2_HDG_GATE", 2.6, "SD", "heading innovation gate"),
           _i("EKF2_HGT_REF", 1, "height reference: 0 baro, 1 GNSS, 2 range, 3 vision (reboot)"),
           _r("EKF2_BARO_NOISE", 3.5, "m"), _r("EKF2_BARO_GATE", 5.0, "SD"),
           _i("EKF2_MAG_TYPE", 0, "0 automatic, 1 heading, 2 3-axis, 5 none, 6 init only"),
           _r("EKF2_HEAD_NOISE", 0.3, "rad", "magnetic heading noise"),
           _r("EKF2_ACC_NOISE", 0.35, "m/s^2"), _r("EKF2_GYR_NOISE", 0.015, "rad/s"),
           _i("EKF2_NOAID_TOUT", 5000000, "us without aiding before the aiding source counts as lost"),
           _r("COM_FAIL_ACT_T", 5.0, "s", "hold before a failsafe action (user takeover window)"),
           _i("COM_OBL_RC_ACT", 0, "offboard loss: 0 Position, 1 Altitude, 2 Stabilized, 3 Return, "
                                   "4 Land, 5 Hold, 6 Terminate, 7 Disarm"),
           _i("COM_POSCTL_NAVL", 0, "Position mode without position: 0 Altitude/Manual, 1 Land/Descend (v1.14-v1.16)"),
           _i("NAV_RCL_ACT", 2, "manual control loss: 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm"),
           _i("COM_PREARM_MODE", 0, "0 disabled, 1 safety button, 2 always"),
           _r("COM_POS_FS_EPH", 5.0, "m", "horizontal position error above which it is invalid"),
           _i("IMU_INTEG_RATE", 200, "IMU integration (and HIGHRES_IMU) rate [Hz]")]
    out += [_i(f"PWM_MAIN_DIS{n}", 900, f"PWM MAIN output {n} disarmed value [us]") for n in range(1, 9)]
    out += [_i(f"PWM_AUX_DIS{n}", 900, f"PWM AUX output {n} (output {n + 8}) disarmed value [us]")
            for n in range(1, 9)]
    return out


def param_defs(px4_version: str, strict: bool = False) -> list[ParamDef]:
    """Every parameter the stand-in of ``px4_version`` has, with PX4's defaults (``strict``: also
    the strict stand-in's EKF2/commander/output parameters)."""
    base = _rate_defs() + _attitude_defs() + _common_defs()
    if strict:
        base += _strict_defs()
    if px4_version == "1.13":
        return base + [_i("SYS_CTRL_ALLOC", 0, "0 = legacy mixer (the 1.13 stand-in)")]
    return base + _allocator_defs()


#: The gains the 1.13 stand-in flies (morpho_sim.px4_sitl.RateControl / AttitudeControl
#: defaults), so that its store tells the truth; they act in the legacy mixer's units.
LEGACY_113_GAINS = {
    "MC_ROLLRATE_P": 0.07, "MC_PITCHRATE_P": 0.085, "MC_YAWRATE_P": 0.25,
    "MC_ROLLRATE_I": 0.1, "MC_PITCHRATE_I": 0.12, "MC_YAWRATE_I": 0.1,
    "MC_ROLLRATE_D": 0.0015, "MC_PITCHRATE_D": 0.0018, "MC_YAWRATE_D": 0.0,
}

#: The MorphoCopter(4-2) tune for PX4 v1.14/v1.15 (control allocator normalisation, CA_*
#: geometry at alpha = 0). Roll: PX4's defaults times 0.67 (the roll axis has 1.46 times the
#: pitch axis' authority per unit command under PX4's normalisation), so both cross over at
#: ~27 rad/s with >= 64 deg phase margin; pitch: PX4's defaults; yaw: P 0.15, I 0.05 with the
#: yaw torque filter at 5 Hz (PX4's 2 Hz costs 27-45 deg of phase at this vehicle's yaw
#: crossover). How: docs/simulation.md "PX4 v1.14/v1.15 mode".
MORPHOCOPTER_TUNE = {
    "MC_ROLLRATE_P": 0.13, "MC_ROLLRATE_I": 0.18, "MC_ROLLRATE_D": 0.0026, "MC_ROLLRATE_FF": 0.0,
    "MC_ROLLRATE_K": 1.0, "MC_RR_INT_LIM": 0.3,
    "MC_PITCHRATE_P": 0.13, "MC_PITCHRATE_I": 0.18, "MC_PITCHRATE_D": 0.0026, "MC_PITCHRATE_FF": 0.0,
    "MC_PITCHRATE_K": 1.0, "MC_PR_INT_LIM": 0.3,
    "MC_YAWRATE_P": 0.15, "MC_YAWRATE_I": 0.05, "MC_YAWRATE_D": 0.0, "MC_YAWRATE_FF": 0.0,
    "MC_YAWRATE_K": 1.0, "MC_YR_INT_LIM": 0.3, "MC_YAW_TQ_CUTOFF": 5.0,
    "MC_ROLL_P": 6.5, "MC_PITCH_P": 6.5, "MC_YAW_P": 2.8, "MC_YAW_WEIGHT": 0.4,
    "MC_ROLLRATE_MAX": 220.0, "MC_PITCHRATE_MAX": 220.0, "MC_YAWRATE_MAX": 200.0,
    "IMU_GYRO_CUTOFF": 40.0, "IMU_DGYRO_CUTOFF": 30.0,
    "COM_OF_LOSS_T": 1.0, "MPC_LAND_SPEED": 0.7,
    "CA_AIRFRAME": 0, "CA_METHOD": 2, "MC_AIRMODE": 0,
}

_SECTIONS = ("rate controller (mc_rate_control)", "attitude controller (mc_att_control)",
             "gyro filters (sensors)", "offboard loss and landing (commander, mc_pos_control)",
             "control allocator", "rotor geometry: ca_rotor_params(0.0, vehicle)")


def _section(name: str) -> int:
    """Which section of the airframe file a parameter is written in."""
    if name.endswith("RATE_MAX") or name in ("MC_ROLL_P", "MC_PITCH_P", "MC_YAW_P", "MC_YAW_WEIGHT"):
        return 1
    if name.startswith("MC_") and name != "MC_AIRMODE":
        return 0
    if name.startswith("IMU_"):
        return 2
    if name.startswith(("COM_", "MPC_")):
        return 3
    if name.startswith("CA_ROTOR") and name != "CA_ROTOR_COUNT":
        return 5
    return 4


# --- the store ---------------------------------------------------------------------------------

class ParamStore(Mapping):
    """PX4 parameters by name (a read-only Mapping name -> value; change with :meth:`set`)."""

    def __init__(self, defs: list[ParamDef]):
        self.defs = {d.name: d for d in defs}
        self.names = sorted(self.defs)
        self._index = {n: i for i, n in enumerate(self.names)}
        self._values = {d.name: self._coerce(d, d.default) for d in defs}
        self.generation = 0               # parameter_update publications so far
        self.log: list[tuple[str, float]] = []

    @staticmethod
    def _coerce(d: ParamDef, value) -> float:
        if d.ptype == INT32:
            return int(value)
        return f32(value)

    # Mapping
    def __getitem__(self, name: str):
        return self._values[name]

    def __iter__(self):
        return iter(self.names)

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self._index[name]

    def ptype(self, name: str) -> int:
        return self.defs[name].ptype

    def default(self, name: str):
        return self.defs[name].default

    def set(self, name: str, value) -> bool:
        """Store ``value`` (as float32/int32); True (and a parameter_update) if PX4 counts it a change."""
        d = self.defs[name]
        new = self._coerce(d, value)
        old = self._values[name]
        changed = (new != old) if d.ptype == INT32 else (abs(old - new) > FLT_EPSILON)
        self._values[name] = new
        if changed:
            self.generation += 1
            self.log.append((name, new))
        return changed

    def update(self, values: Mapping, notify: bool = True) -> None:
        for k, v in values.items():
            if k in self.defs:
                if notify:
                    self.set(k, v)
                else:
                    self._values[k] = self._coerce(self.defs[k], v)

    def hash_check(self) -> int:
        """A CRC32 over names and value bytes in index order (PX4's _HASH_CHECK idea; not its exact value)."""
        h = 0
        for n in self.names:
            h = zlib.crc32(n.encode(), h)
            h = zlib.crc32(self._bytes(n), h)
        return h & 0xFFFFFFFF

    def _bytes(self, name: str) -> bytes:
        v = self._values[name]
        return struct.pack("<i", v) if self.defs[name].ptype == INT32 else struct.pack("<f", v)

    def wire_value(self, name: str) -> float:
        """The PARAM_VALUE float field for ``name`` (INT32 bytewise)."""
        v = self._values[name]
        return int32_as_float(v) if self.defs[name].ptype == INT32 else v

    def load(self, path, notify: bool = False) -> list[str]:
        """Apply a QGroundControl .params file; returns the lines it skipped (unknown name, bad type)."""
        skipped = []
        for lineno, (name, value, ptype) in read_params_file(path):
            if name not in self.defs:
                skipped.append(f"{path}:{lineno}: {name}: not a parameter of this PX4")
                continue
            if ptype != self.defs[name].ptype:
                skipped.append(f"{path}:{lineno}: {name}: type {ptype}, PX4 has {self.defs[name].ptype}")
                continue
            self.update({name: value}, notify=notify)
        return skipped


class ParamSubscription:
    """One module's ``uORB::SubscriptionInterval`` on ``parameter_update`` (PX4's 1 s interval).

    ``updated(t)``: a change not yet taken and at least ``interval_s`` since the last one taken
    (the first one counts from boot, t = 0). ``copy(t)`` takes it and moves the last-update
    time on by one interval, kept within [t - interval, t], as PX4 does.
    """

    def __init__(self, store: ParamStore, interval_s: float = 1.0):
        self.store = store
        self.interval_s = float(interval_s)
        self._seen = store.generation
        self._last = 0.0

    def updated(self, t: float) -> bool:
        return self.store.generation != self._seen and t - self._last >= self.interval_s - 1e-9

    def copy(self, t: float) -> None:
        self._seen = self.store.generation
        iv = self.interval_s
        self._last = min(max(self._last + iv, t - iv), t) if t > iv else t

    def poll(self, t: float) -> bool:
        """updated() and, if so, copy(): True when the module should re-read its parameters."""
        if self.updated(t):
            self.copy(t)
            return True
        return False


# --- the MAVLink side -----------------------------------------------------------------------------

class ParamProtocol:
    """PX4's MavlinkParametersManager over a :class:`ParamStore` (see the module docstring).

    ``handle(msg)`` returns the PARAM_VALUE messages to send (possibly none); ``sets`` counts
    accepted PARAM_SETs, ``refused`` the ones PX4 would drop silently.
    """

    def __init__(self, store: ParamStore, enc, system_id: int, component_id: int, on_set=None):
        self.store = store
        self.enc = enc
        self.system_id, self.component_id = int(system_id), int(component_id)
        self.on_set = on_set
        self.sets = 0
        self.refused = 0

    def _for_me(self, m) -> bool:
        return m.target_system == self.system_id and m.target_component in (self.component_id, 0)

    def value_msg(self, name: str):
        s = self.store
        return self.enc.param_value_encode(name.encode(), s.wire_value(name), s.ptype(name), len(s), s.index(name))

    def hash_msg(self):
        return self.enc.param_value_encode(HASH_CHECK.encode(), int32_as_float(self.store.hash_check()),
                                           UINT32, len(self.store), 0xFFFF)    # -1 in a uint16

    @staticmethod
    def _name(param_id) -> str:
        if isinstance(param_id, bytes):
            param_id = param_id.decode(errors="replace")
        return str(param_id).split("\x00", 1)[0][:16]

    def handle(self, m) -> list:
        mtype = m.get_type()
        if not self._for_me(m):
            return []
        if mtype == "PARAM_REQUEST_LIST":
            return [self.hash_msg()] + [self.value_msg(n) for n in self.store.names]
        if mtype == "PARAM_REQUEST_READ":
            idx = int(m.param_index)
            if idx < 0:
                name = self._name(m.param_id)
                if name == HASH_CHECK:
                    return [self.hash_msg()]
                return [self.value_msg(name)] if name in self.store else []
            return [self.value_msg(self.store.names[idx])] if idx < len(self.store) else []
        if mtype == "PARAM_SET":
            name = self._name(m.param_id)
            if name == HASH_CHECK:
                return []                   # stops a running list transfer; ours are sent at once
            if name not in self.store or int(m.param_type) != self.store.ptype(name):
                self.refused += 1           # PX4: "unknown param" / "param types mismatch", no reply
                return []
            value = float_as_int32(m.param_value) if self.store.ptype(name) == INT32 else float(m.param_value)
            self.store.set(name, value)
            self.sets += 1
            if self.on_set is not None:
                self.on_set(name)
            return [self.value_msg(name)]
        return []


# --- the airframe file ---------------------------------------------------------------------------------

def airframe_path() -> Path:
    """config/px4/morphocopter_4_2.params (MORPHO_CONFIG_DIR, the checkout or the share dir)."""
    from morpho_model.paths import config_path

    return config_path(AIRFRAME_FILE)


def read_params_file(path) -> list[tuple[int, tuple[str, float, int]]]:
    """(line number, (name, value, MAV_PARAM_TYPE)) of a QGroundControl .params file.

    Lines: ``vehicle-id <TAB> component-id <TAB> NAME <TAB> value <TAB> type``; '#' starts a
    comment; blank lines are skipped. A malformed line raises ValueError naming it.
    """
    out = []
    for lineno, raw in enumerate(Path(path).read_text().splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        cols = line.split()
        if len(cols) != 5:
            raise ValueError(f"{path}:{lineno}: expected 'sysid compid NAME value type', got {raw!r}")
        _, _, name, value, ptype = cols
        try:
            t = int(ptype)
            if not _PLAIN_NUMBER.fullmatch(value) or (t == INT32 and not _PLAIN_INT.fullmatch(value)):
                raise ValueError
            v = int(value) if t == INT32 else float(value)
        except ValueError:
            raise ValueError(f"{path}:{lineno}: bad value or type in {raw!r}") from None
        # PX4 stores REAL32 / INT32: what does not fit (nan, inf, 1e39, a 400-digit integer) is
        # not a parameter value PX4 could hold; QGroundControl writes neither
        if t == INT32 and not -2**31 <= v < 2**31:
            raise ValueError(f"{path}:{lineno}: {name} = {value[:40]}: outside INT32")
        if t != INT32 and not (math.isfinite(v) and abs(v) <= FLOAT32_MAX):
            raise ValueError(f"{path}:{lineno}: {name} = {value[:40]}: not a finite REAL32 "
                             f"(|value| <= {FLOAT32_MAX:.7g})")
        out.append((lineno, (name, v, t)))
    return out


def _fmt(value, ptype: int) -> str:
    """INT32 as an integer, REAL32 as the shortest text that reads back as the same float32."""
    if ptype == INT32:
        return str(int(value))
    import numpy as np

    return str(np.float32(value))


_HEADER = """\
# MorphoCopter(4-2) airframe parameters for PX4 v1.14 / v1.15 (control allocator).
#
# QGroundControl's parameter file format: one parameter per line,
#   vehicle-id <TAB> component-id <TAB> NAME <TAB> value <TAB> type   (type 9 = REAL32, 6 = INT32)
# Load it in QGroundControl (Vehicle Setup > Parameters > Tools > Load from file) on a PX4
# v1.14/v1.15 with the multicopter airframe (CA_AIRFRAME 0), disarmed: PX4's control allocator
# takes CA_* changes only while disarmed.
#
# The simulated PX4 (morpho_sim, px4_version 1.14 / 1.15) starts from this file. Its CA_ROTOR*
# lines are morpho_model.px4_airframe.ca_rotor_params(0.0, vehicle): the unfolded vehicle in the
# flight controller's frame (FRD, origin at the centre of mass; CT = thrust at full output [N],
# KM = reaction torque per newton, + for counter-clockwise). The MC_* gains are the tune chosen
# for this geometry under PX4's allocation normalisation (docs/simulation.md, "PX4 v1.14/v1.15
# mode", with PX4's own defaults beside them). Regenerate after changing the vehicle or the tune:
#   .venv/bin/python -m morpho_sim.px4_params --write
#
# Vehicle-Id	Component-Id	Name	Value	Type
"""


def airframe_values(vehicle) -> dict:
    """Every value the airframe file sets: the tune and ``ca_rotor_params(0.0, vehicle)``."""
    from morpho_model.px4_airframe import ca_rotor_params

    out = dict(MORPHOCOPTER_TUNE)
    out.update({k: (int(round(v)) if k == "CA_ROTOR_COUNT" else v) for k, v in ca_rotor_params(0.0, vehicle).items()})
    return out


def airframe_file_text(vehicle, system_id: int = 1, component_id: int = 1) -> str:
    defs = {d.name: d for d in param_defs("1.15")}
    values = airframe_values(vehicle)
    order = list(MORPHOCOPTER_TUNE) + [n for n in values if n not in MORPHOCOPTER_TUNE]
    lines = []
    for k, title in enumerate(_SECTIONS):
        names = [n for n in order if _section(n) == k]
        if names:
            lines.append(f"# --- {title}")
            lines += [f"{system_id}\t{component_id}\t{n}\t{_fmt(values[n], defs[n].ptype)}\t{defs[n].ptype}"
                      for n in names]
    return _HEADER + "\n".join(lines) + "\n"


# --- one version's store ------------------------------------------------------------------------------------

def store_for(px4_version: str, vehicle, airframe_file: str = "", overrides: Mapping | None = None,
              strict: bool = False) -> tuple:
    """(store, notes) of the stand-in of ``px4_version`` flying ``vehicle`` (see the module docstring).

    ``overrides`` (e.g. the SitlConfig mirrors COM_OF_LOSS_T, MPC_LAND_SPEED) are applied last.
    ``strict``: the store has the strict stand-in's parameters too (:func:`param_defs`).
    """
    store = ParamStore(param_defs(px4_version, strict))
    notes: list[str] = []
    if px4_version == "1.13":
        store.update(LEGACY_113_GAINS, notify=False)
    else:
        from morpho_model.px4_airframe import ca_rotor_params

        path = Path(airframe_file) if airframe_file else None
        if path is None:
            try:
                path = airframe_path()
            except FileNotFoundError:
                path = None
        if path is not None and path.is_file():
            skipped = store.load(path)
            notes += skipped
            notes.append(f"airframe parameters from {path}")
        elif airframe_file:
            raise FileNotFoundError(f"airframe_file {airframe_file!r} not found")
        else:
            store.update(MORPHOCOPTER_TUNE, notify=False)
            notes.append(f"{AIRFRAME_FILE} not found: built-in MorphoCopter tune")
        if not airframe_file:              # the shipped file is the shipped vehicle's: fly this vehicle's
            ca = ca_rotor_params(0.0, vehicle)
            store.update({k: (int(round(v)) if k == "CA_ROTOR_COUNT" else v) for k, v in ca.items()}, notify=False)
    if overrides:
        store.update(overrides, notify=False)
    store.generation = 0
    store.log.clear()
    return store, notes


def _main(argv=None) -> int:
    import argparse

    from morpho_model.vehicle import load_vehicle

    ap = argparse.ArgumentParser(prog="python -m morpho_sim.px4_params",
                                 description="Write or check config/px4/morphocopter_4_2.params.")
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", action="store_true", help="regenerate the file")
    g.add_argument("--check", action="store_true", help="exit 1 if the file differs from what --write writes")
    ap.add_argument("--vehicle", default="", help="vehicle YAML ('' = the shipped MorphoCopter 4-2)")
    args = ap.parse_args(argv)
    text = airframe_file_text(load_vehicle(args.vehicle or None))
    path = airframe_path() if not args.vehicle else None
    if path is None:
        sys.stdout.write(text)
        return 0
    if args.write:
        path.write_text(text)
        print(f"wrote {path}")
        return 0
    same = path.is_file() and path.read_text() == text
    print(f"{path}: {'up to date' if same else 'DIFFERS from the generator'}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(_main())
