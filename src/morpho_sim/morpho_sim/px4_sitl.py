"""A simulated PX4 that flies the MorphoCopter plant: the functional core of the `sim` node.

Pure Python/numpy (no rclpy, no sockets): MAVLink message objects in (:meth:`Px4Sitl.handle`),
MAVLink message objects out (:meth:`Px4Sitl.drain`), time advanced by :meth:`Px4Sitl.step`
in fixed controller periods (lockstep: the simulation has its own clock and never reads
the wall clock). The node puts this on UDP like PX4 SITL's offboard link.

What it emulates of PX4 (versions, setpoints, mixing, rate/attitude loops, parameters,
commands, failsafes, telemetry, servo outputs) and what it does not: docs/px4_bridge.md,
"The simulated PX4". Simulation events (not PX4's) are in :attr:`Px4Sitl.events`.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from morpho_model.mavlink import mavlink2, mavutil  # noqa: E402

from morpho_model.fold_servo import FoldServo, FoldWiringConfig, ServoCalibration  # noqa: E402
from morpho_model.frames import R_to_quat_xyzw, quat_xyzw_to_R, rot_z  # noqa: E402
from morpho_model.px4_mixer import Px4Mixer  # noqa: E402

from . import px4_allocation as _v115  # noqa: E402
from . import px4_commander as _cmdr  # noqa: E402
from .absurd import PX4_INPUTS, Injector  # noqa: E402
from .plant import Plant  # noqa: E402
from .px4_ekf import EkfParams, VisionEkf  # noqa: E402
from .px4_params import ParamProtocol, ParamSubscription, store_for  # noqa: E402
from .sensors import Imu  # noqa: E402

__all__ = ["SitlConfig", "Px4Sitl", "RateControl", "AttitudeControl", "PositionHold",
           "NAV_OFFBOARD", "NAV_LOITER", "NAV_LAND", "PX4_VERSIONS", "FAULT_CLOCKS",
           "FIRMWARE_VERSIONS", "CAPABILITIES", "flight_sw_version"]

PX4_VERSIONS = ("1.13", "1.14", "1.15", "1.16")

#: The release each ``px4_version`` reports in AUTOPILOT_VERSION.
FIRMWARE_VERSIONS = {"1.13": (1, 13, 3), "1.14": (1, 14, 3), "1.15": (1, 15, 4), "1.16": (1, 16, 0)}

_C = mavlink2
#: MAV_PROTOCOL_CAPABILITY bits of Mavlink::send_autopilot_capabilities(). 1024 is
#: MAV_PROTOCOL_CAPABILITY_SET_ACTUATOR_TARGET in the MAVLink PX4 v1.13/v1.14 were built with
#: (RESERVED3 in today's common.xml): PX4 kept setting it in v1.14 after removing the message;
#: main dropped it in July 2023, before v1.15. PARAM_ENCODE_BYTEWISE and FLIGHT_TERMINATION
#: arrived after v1.13.
_CAP_COMMON = (_C.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | _C.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
               | _C.MAV_PROTOCOL_CAPABILITY_MISSION_INT | _C.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
               | _C.MAV_PROTOCOL_CAPABILITY_FTP | _C.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
               | _C.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED | _C.MAV_PROTOCOL_CAPABILITY_MAVLINK2
               | _C.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | _C.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
_CAP_SET_ACTUATOR_TARGET = 1024
_CAP_114_ON = _C.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE | _C.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION
CAPABILITIES = {"1.13": _CAP_COMMON | _CAP_SET_ACTUATOR_TARGET,
                "1.14": _CAP_COMMON | _CAP_SET_ACTUATOR_TARGET | _CAP_114_ON,
                "1.15": _CAP_COMMON | _CAP_114_ON,
                "1.16": _CAP_COMMON | _CAP_114_ON}     # 1.16: not checked beyond v1.15's set


def flight_sw_version(px4_version: str) -> int:
    """PX4's packing (version.c): major << 24 | minor << 16 | patch << 8 | FIRMWARE_VERSION_TYPE."""
    major, minor, patch = FIRMWARE_VERSIONS[px4_version]
    return (major << 24) | (minor << 16) | (patch << 8) | mavlink2.FIRMWARE_VERSION_TYPE_OFFICIAL

LOSS_ACTIONS = ("land", "hold")
FAULT_CLOCKS = ("armed", "mission", "sim")

# PX4 custom modes (main, sub)
NAV_OFFBOARD = (mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD, 0)
NAV_LOITER = (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LOITER)
NAV_LAND = (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LAND)
_NAV_NAMES = {NAV_OFFBOARD: "OFFBOARD", NAV_LOITER: "AUTO.LOITER", NAV_LAND: "AUTO.LAND"}
#: strict: commander modes -> (main, sub) as px4_custom_mode.h get_px4_custom_mode reports them
#: (DESCEND shows as AUTO.LAND, TERMINATION as MANUAL)
_STRICT_NAV = {_cmdr.OFFBOARD: NAV_OFFBOARD, _cmdr.LOITER: NAV_LOITER, _cmdr.LAND: NAV_LAND,
               _cmdr.DESCEND: NAV_LAND, _cmdr.RTL: (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, 5),
               _cmdr.POSCTL: (3, 0), _cmdr.ALTCTL: (2, 0), _cmdr.STAB: (7, 0), _cmdr.TERMINATION: (1, 0)}
#: MAVLink Onboard mode's default streams (mavlink_main.cpp configure_streams_to_default,
#: MAVLINK_MODE_ONBOARD, v1.14): message id -> rate [Hz]
ONBOARD_RATES_HZ = {mavlink2.MAVLINK_MSG_ID_HEARTBEAT: 1.0, mavlink2.MAVLINK_MSG_ID_ATTITUDE: 100.0,
                    mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0, mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0,
                    mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5, mavlink2.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 1.0,
                    mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0, mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
                    mavlink2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 10.0, mavlink2.MAVLINK_MSG_ID_SYS_STATUS: 5.0}


_STREAMS = {  # message id -> name
    mavlink2.MAVLINK_MSG_ID_HEARTBEAT: "HEARTBEAT",
    mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: "ATTITUDE_QUATERNION",
    mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU: "HIGHRES_IMU",
    mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS: "BATTERY_STATUS",
}


@dataclass
class SitlConfig(FoldWiringConfig):   # + the fold servo's wiring (fold_*)
    system_id: int = 1
    component_id: int = 1
    px4_version: str = "1.13"
    com_of_loss_t_s: float = 1.0          # COM_OF_LOSS_T
    offboard_loss_action: str = "land"    # what COM_OBL_RC_ACT does without RC: land | hold
    disarm_land_s: float = 2.0            # COM_DISARM_LAND
    disarm_preflight_s: float = 10.0      # COM_DISARM_PRFLT
    land_speed_mps: float = 0.7           # MPC_LAND_SPEED
    control_rate_hz: float = 250.0
    physics_rate_hz: float = 1000.0
    attitude_rate_hz: float = 250.0
    imu_rate_hz: float = 250.0
    battery_rate_hz: float = 1.0
    sensor_noise: bool = True
    initial_pos_ned: tuple = (0.0, 0.0, 0.0)
    initial_yaw_rad: float = 0.0
    initial_alpha_rad: float = 0.0
    battery_cells: int = 4
    battery_capacity_mah: float = 3300.0
    fault_clock: str = "armed"           # fault time 0: first arming ('armed'), t = 0 ('sim'), or
                                         # 'mission': the shell calls start_fault_clock at the mission start
    ca_apply_armed: bool = False         # 1.14/1.15: apply CA_* changes while armed (a modified PX4)
    airframe_file: str = ""              # 1.14/1.15: .params to start from ('' = config/px4/morphocopter_4_2.params)
    param_interval_s: float = 1.0        # PX4 modules take parameter_update at most this often (0 = at once)
    servo_output_telemetry: bool = True  # SERVO_OUTPUT_RAW / ACTUATOR_OUTPUT_STATUS streams exist
    fold_output_pwm_min_us: float = 1000.0   # the fold output's PWM min/max: DO_SET_ACTUATOR -1 / +1
    fold_output_pwm_max_us: float = 2000.0
    #: PX4 v1.14-v1.16 as it is, not as kind: EKF2-like vision estimator (position control and
    #: LOCAL_POSITION_NED from it), HealthAndArmingChecks, disarmed servo outputs, the failsafe
    #: framework, Onboard-mode streams. docs/strict-px4.md. Default off (the kinder stand-in).
    strict: bool = False
    mag_yaw_error_rad: float = 0.0       # strict: the magnetometer's heading minus the mocap/NED heading
    safety_button: str = "none"          # strict: 'none' (PX4 SITL), 'on' (safety engaged) or 'off'
    #: PX4 parameters set after the airframe file, ((name, value), ...): a bench set-up (e.g.
    #: COM_PREARM_MODE 2) without writing a .params file; an unknown name is refused
    param_overrides: tuple = ()

    def __post_init__(self):
        if self.px4_version not in PX4_VERSIONS:
            raise ValueError(f"px4_version must be one of {PX4_VERSIONS}, got {self.px4_version!r}")
        if self.offboard_loss_action not in LOSS_ACTIONS:
            raise ValueError(f"offboard_loss_action must be one of {LOSS_ACTIONS}")
        self.fold_wiring()                        # validates the fold_* fields
        if not self.com_of_loss_t_s > 0:
            raise ValueError("com_of_loss_t_s must be > 0")
        ratio = self.physics_rate_hz / self.control_rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or ratio < 1:
            raise ValueError("physics_rate_hz must be a whole multiple of control_rate_hz")
        if self.fault_clock not in FAULT_CLOCKS:
            raise ValueError(f"fault_clock must be one of {FAULT_CLOCKS}, got {self.fault_clock!r}")
        if not (math.isfinite(self.param_interval_s) and self.param_interval_s >= 0.0):
            raise ValueError("param_interval_s must be >= 0")
        if not 500.0 <= self.fold_output_pwm_min_us < self.fold_output_pwm_max_us <= 2500.0:
            raise ValueError("fold_output_pwm_min_us < fold_output_pwm_max_us, both in [500, 2500]")
        for item in self.param_overrides:
            if len(item) != 2 or not isinstance(item[0], str) or not math.isfinite(float(item[1])):
                raise ValueError(f"param_overrides: {item!r} is not (NAME, finite number)")
        if self.strict and self.px4_version == "1.13":
            raise ValueError("strict needs px4_version 1.14, 1.15 or 1.16 (it follows v1.14+'s commander "
                             "failsafe framework and HealthAndArmingChecks)")
        if self.safety_button not in ("none", "on", "off"):
            raise ValueError("safety_button must be 'none', 'on' or 'off'")
        if not math.isfinite(self.mag_yaw_error_rad):
            raise ValueError("mag_yaw_error_rad must be finite")


# --- PX4-like controllers ---------------------------------------------------------------------

def _quat_imag_error(R: np.ndarray, R_sp: np.ndarray) -> np.ndarray:
    """2 * imag(q_e), q_e = q^-1 q_sp with w >= 0 (PX4's attitude error, body frame)."""
    x, y, z, w = R_to_quat_xyzw(R.T @ R_sp)
    s = 1.0 if w >= 0.0 else -1.0
    return 2.0 * s * np.array([x, y, z])


def _rot_axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    n = np.linalg.norm(axis)
    if n < 1e-12 or abs(angle) < 1e-12:
        return np.eye(3)
    k = axis / n
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


class AttitudeControl:
    """PX4 mc_att_control: rate setpoint (FC frame) from attitude and attitude setpoint.

    Reduced attitude first: the shortest rotation that aligns the thrust axis, then the
    remaining yaw rotation weighted by yaw_w = clip(K_yaw / K_roll, 0, 1); the error is
    2 imag(q^-1 q_sp) times the P gains (MC_ROLL_P, MC_PITCH_P, MC_YAW_P), clipped to the
    rate limits (MC_*RATE_MAX).
    """

    def __init__(self, kp=(6.5, 6.5, 2.8), rate_max=(math.radians(220), math.radians(220), math.radians(200))):
        self.kp = np.asarray(kp, dtype=float)
        self.rate_max = np.asarray(rate_max, dtype=float)
        self.yaw_w = float(np.clip(self.kp[2] / self.kp[0], 0.0, 1.0))

    def update(self, R: np.ndarray, R_sp: np.ndarray, yawspeed_ff: float = 0.0) -> np.ndarray:
        e_z, e_zd = R[:, 2], R_sp[:, 2]
        c = float(np.clip(np.dot(e_z, e_zd), -1.0, 1.0))
        axis = np.cross(e_z, e_zd)
        if np.linalg.norm(axis) < 1e-9 and c < 0.0:        # upside down: full attitude error
            R_d = R_sp
        else:
            R_red = _rot_axis_angle(axis, math.acos(c)) @ R
            M = R_red.T @ R_sp                              # rotation about (reduced) body z
            psi = math.atan2(M[1, 0], M[0, 0])
            R_d = R_red @ rot_z(self.yaw_w * psi)
        rate_sp = self.kp * _quat_imag_error(R, R_d)
        rate_sp[2] += yawspeed_ff
        return np.clip(rate_sp, -self.rate_max, self.rate_max)


class RateControl:
    """PX4 mc_rate_control: normalised torque from the rate error (FC frame).

    torque = K_P e + I + K_D (-d omega/dt, low-passed) + K_FF omega_sp; the integrator is
    clamped to +-int_lim (MC_RR_INT_LIM), frozen while the mixer saturates, reset on the
    ground. The gains stand in for a PX4 tuned on this airframe at alpha = 0 (the rate loop
    crossover ~ 20 rad/s against the 30 ms motor lag).
    """

    def __init__(self, kp=(0.07, 0.085, 0.25), ki=(0.1, 0.12, 0.1), kd=(0.0015, 0.0018, 0.0),
                 int_lim=(0.3, 0.3, 0.3), d_cutoff_hz: float = 30.0):
        self.kp, self.ki, self.kd = (np.asarray(v, dtype=float) for v in (kp, ki, kd))
        self.int_lim = np.asarray(int_lim, dtype=float)
        self.d_cutoff_hz = float(d_cutoff_hz)
        self.reset()

    def reset(self) -> None:
        self.integral = np.zeros(3)
        self._prev_rate = None
        self._accel = np.zeros(3)

    def update(self, rate_sp: np.ndarray, rate: np.ndarray, dt: float, landed: bool,
               saturated: bool) -> np.ndarray:
        if self._prev_rate is not None:
            raw = (rate - self._prev_rate) / dt
            a = dt / (dt + 1.0 / (2.0 * math.pi * self.d_cutoff_hz))
            self._accel = self._accel + a * (raw - self._accel)
        self._prev_rate = rate.copy()
        err = rate_sp - rate
        if landed:
            self.integral[:] = 0.0
        elif not saturated:
            self.integral = np.clip(self.integral + self.ki * err * dt, -self.int_lim, self.int_lim)
        return self.kp * err + self.integral - self.kd * self._accel


class PositionHold:
    """PX4 mc_pos_control, reduced: position P -> velocity PID -> tilt + collective thrust.

    MPC_XY_P 0.95, MPC_Z_P 1.0, MPC_XY_VEL_P/I 1.8/0.4, MPC_Z_VEL_P/I 4.0/2.0 (per s^2),
    tilt limit MPC_TILTMAX_AIR 35 deg, horizontal speed 2 m/s, vertical 1 m/s. ``vz_sp``
    overrides the vertical velocity (AUTO.LAND descends at MPC_LAND_SPEED).
    Returns the FC attitude setpoint (keeping the FC heading) and thrust in newtons.
    """

    def __init__(self, mass_kg: float, g: float, max_tilt_rad: float = math.radians(35.0)):
        self.m, self.g = float(mass_kg), float(g)
        self.kp = np.array([0.95, 0.95, 1.0])
        self.kv = np.array([1.8, 1.8, 4.0])
        self.ki = np.array([0.4, 0.4, 2.0])
        self.vmax = np.array([2.0, 2.0, 1.0])
        self.tan_tilt = math.tan(max_tilt_rad)
        self.integral = np.zeros(3)

    def reset(self) -> None:
        self.integral = np.zeros(3)

    def update(self, dt: float, pos, vel, pos_sp, yaw_sp: float, vz_sp: float | None = None):
        vel_sp = np.clip(self.kp * (np.asarray(pos_sp) - pos), -self.vmax, self.vmax)
        if vz_sp is not None:
            vel_sp[2] = vz_sp
        e_v = vel_sp - vel
        self.integral = np.clip(self.integral + self.ki * e_v * dt, -3.0, 3.0)
        acc = self.kv * e_v + self.integral
        f = acc - np.array([0.0, 0.0, self.g])           # specific thrust, NED (up = -z)
        up = max(-f[2], 0.1 * self.g)
        h = f[:2]
        hn = float(np.hypot(h[0], h[1]))
        if hn > up * self.tan_tilt:
            h = h * (up * self.tan_tilt / hn)
        f = np.array([h[0], h[1], -up])
        z_b = -f / np.linalg.norm(f)
        x_c = np.array([math.cos(yaw_sp), math.sin(yaw_sp), 0.0])
        y_b = np.cross(z_b, x_c)
        y_b /= np.linalg.norm(y_b)
        x_b = np.cross(y_b, z_b)
        return np.column_stack([x_b, y_b, z_b]), self.m * float(np.linalg.norm(f))


# --- the simulated autopilot -----------------------------------------------------------------------

@dataclass
class _Setpoint:
    t: float
    kind: str            # actuator | attitude | rates
    values: tuple
    yawspeed: float = math.nan     # 1.14/1.15 attitude: body_yaw_rate as yaw_sp_move_rate


class Px4Sitl:
    """The PX4 stand-in. See the module docstring for its semantics."""

    def __init__(self, vehicle, cfg: SitlConfig | None = None, seed: int = 0, plant: Plant | None = None,
                 faults=None):
        self.cfg = cfg = cfg or SitlConfig()
        self.vehicle = vehicle
        self.faults = faults
        self._absurd = Injector(PX4_INPUTS)      # the fuzz flight's extra MAVLink (absurd_input faults)
        self._has_absurd = faults is not None and any(f.kind == "absurd_input" for f in faults.schedule)
        if faults is not None and cfg.fault_clock == "sim":
            faults.start(0.0)
        self.plant = plant or Plant(vehicle, rate_hz=cfg.physics_rate_hz, seed=seed, faults=faults)
        if plant is not None and faults is not None:          # a given plant gets the faults too
            plant.faults = faults
            if faults.has_wind and faults not in plant.disturbances:
                plant.disturbances.append(faults)
        self.plant.reset(cfg.initial_pos_ned, cfg.initial_yaw_rad, cfg.initial_alpha_rad)
        self.imu = Imu(rate_hz=cfg.control_rate_hz, noise=cfg.sensor_noise, seed=seed + 1)
        self.legacy = cfg.px4_version == "1.13"          # legacy mixer; else the control allocator
        #: CA_* changes while armed: stock v1.14/v1.15 keep them pending until disarm; v1.16's
        #: ControlAllocator dropped that guard (and ``ca_apply_armed`` models a modified PX4)
        self.ca_apply_armed = cfg.ca_apply_armed or cfg.px4_version == "1.16"
        self.mixer = Px4Mixer(vehicle)
        self.hover_throttle = self.mixer.hover_throttle
        self.com_of_loss_t_s = cfg.com_of_loss_t_s
        self.land_speed_mps = cfg.land_speed_mps
        overrides = {"COM_OF_LOSS_T": cfg.com_of_loss_t_s, "MPC_LAND_SPEED": cfg.land_speed_mps}
        if cfg.strict:   # offboard_loss_action is the bench set-up's COM_OBL_RC_ACT: 4 Land, 5 Hold
            overrides["COM_OBL_RC_ACT"] = 4 if cfg.offboard_loss_action == "land" else 5
        overrides.update({str(k): float(v) for k, v in cfg.param_overrides})
        self.params, self.param_notes = store_for(cfg.px4_version, vehicle, cfg.airframe_file, overrides,
                                                  strict=cfg.strict)
        unknown = [k for k, _ in cfg.param_overrides if k not in self.params.defs]
        if unknown:
            raise ValueError(f"param_overrides: PX4 {cfg.px4_version}{' (strict)' if cfg.strict else ''} of the "
                             f"stand-in has no parameter {', '.join(unknown)}")
        self._param_subs = {m: ParamSubscription(self.params, cfg.param_interval_s)
                            for m in ("nav", "rate", "att", "sensors", "alloc")}
        if self.legacy:
            self.rate_ctrl = RateControl()
            self.att_ctrl = AttitudeControl()
        else:
            self.rate_ctrl = _v115.RateControl(self.params)
            self.att_ctrl = _v115.AttitudeControl(self.params)
            self.ang_vel = _v115.AngularVelocityFilter(cfg.control_rate_hz, self.params["IMU_GYRO_CUTOFF"],
                                                       self.params["IMU_DGYRO_CUTOFF"])
            self.allocator = _v115.ControlAllocator(self.params)
            self.last_outputs = np.zeros(self.allocator.n)
            self.ca_applied: list[tuple[float, bool]] = []     # (time, armed) of each geometry update
            self._ca_status = None
            self._thrust_map()
        self.pos_ctrl = PositionHold(vehicle.mass_kg, vehicle.gravity_mps2)
        self.enc = mavlink2.MAVLink(None, srcSystem=cfg.system_id, srcComponent=cfg.component_id)
        self.param_protocol = ParamProtocol(self.params, self.enc, cfg.system_id, cfg.component_id)
        self.dt = 1.0 / cfg.control_rate_hz
        self.t = 0.0
        self.armed = False
        self.nav = NAV_LOITER
        self.setpoint: _Setpoint | None = None
        self.hold_pos: np.ndarray | None = None
        self.hold_yaw = 0.0
        self.took_off = False
        self.armed_t = 0.0
        self.landed_since: float | None = None
        self.failsafe = False
        self.servo_cmd_rad: float | None = None
        self.last_imu = None
        self.last_controls = np.zeros(4)
        self.consumed_mah = 0.0
        self.out: deque = deque()
        self.events: list[tuple[float, str]] = []
        self.counts = dict(setpoints=0, ignored_setpoints=0, commands=0, bad=0, unknown=0)
        self._intervals = {mavlink2.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
                           mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 1.0 / cfg.attitude_rate_hz,
                           mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU: 1.0 / cfg.imu_rate_hz,
                           mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0 / cfg.battery_rate_hz}
        if cfg.servo_output_telemetry:
            self._intervals[mavlink2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW] = 1.0
            self._intervals[mavlink2.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS] = math.inf
        self._defaults = dict(self._intervals)
        self._next_due = {k: 0.0 for k in self._intervals}
        self._was_on_ground = self.plant.on_ground
        self._alt_max = max(0.0, -float(self.plant.y[2]))
        self._crash_reported = False
        self._servo_cal = ServoCalibration(FoldServo(vehicle).servo_max, cfg.fold_wiring())
        #: PX4's output on the fold servo's channel (PWM us); starts where the servo is
        self.servo_output_us = self._servo_cal.pwm_us(self.plant.fold.servo_rad)
        if not self.legacy:
            self.events.extend((0.0, note) for note in self.param_notes)
        #: strict: the EKF2-like estimator (pos_ned, vel_ned, yaw_rad, local_position_valid, flags);
        #: None in the kind mode, which flies on the true state
        self.ekf: VisionEkf | None = None
        if cfg.strict:
            self._strict_init()

    # --- helpers --------------------------------------------------------------------------
    @property
    def mode_name(self) -> str:
        if self.ekf is not None:
            return self.strict_mode
        return _NAV_NAMES[self.nav]

    def offboard_signal(self) -> bool:
        """PX4's offboard availability: a setpoint newer than COM_OF_LOSS_T."""
        sp = self.setpoint
        return sp is not None and self.t - sp.t < self.com_of_loss_t_s

    def _event(self, text: str, severity: int = mavlink2.MAV_SEVERITY_INFO) -> None:
        self.events.append((self.t, text))
        if self.ekf is not None and len(text) > 50:
            self._statustext_chunks(text, severity)
            return
        self.out.append(self.enc.statustext_encode(severity, text[:50].encode()))

    def _statustext_chunks(self, text: str, severity: int) -> None:
        """A long mavlink_log message as PX4's STATUSTEXT stream sends it (MAVLink 2): 50-character
        chunks sharing a non-zero id, chunk_seq 0, 1, ...; the last one shorter (or empty)."""
        self._statustext_id = getattr(self, "_statustext_id", 0) % 65535 + 1
        raw = text.encode()
        chunks = [raw[i:i + 50] for i in range(0, len(raw), 50)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")
        for seq, chunk in enumerate(chunks):
            self.out.append(self.enc.statustext_encode(severity, chunk, self._statustext_id, seq))

    def _set_nav(self, nav: tuple[int, int], why: str = "") -> None:
        if nav == self.nav:
            return
        self.nav = nav
        if nav in (NAV_LOITER, NAV_LAND):
            self.hold_pos = self._nav_pv()[0].copy()
            self.hold_yaw = self._yaw_est()
            self.pos_ctrl.reset()
        self._event(f"mode {_NAV_NAMES[nav]}{': ' + why if why else ''}")

    def _ack(self, msg, command: int, result: int) -> None:
        self.out.append(self.enc.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(),
                                                    msg.get_srcComponent()))

    def _for_me(self, target_system: int, target_component: int) -> bool:
        return (target_system in (0, self.cfg.system_id)
                and target_component in (0, self.cfg.component_id))

    # --- MAVLink in ------------------------------------------------------------------------------
    def handle(self, msg) -> None:
        """Process one received MAVLink message at the current simulation time."""
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.counts["bad"] += 1
            return
        try:
            if mtype == "SET_ACTUATOR_CONTROL_TARGET":
                self._on_actuator_target(msg)
            elif mtype == "SET_ATTITUDE_TARGET":
                self._on_attitude_target(msg)
            elif mtype in ("COMMAND_LONG", "COMMAND_INT"):
                self._on_command(msg)
            elif mtype in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
                self.out.extend(self.param_protocol.handle(msg))
            elif mtype == "ODOMETRY" and self.ekf is not None:
                self.ekf.odometry(self.t, msg)
            elif mtype == "SET_GPS_GLOBAL_ORIGIN" and self.ekf is not None:
                if msg.target_system in (0, self.cfg.system_id):
                    self.global_origin = True     # EKF2: VEHICLE_CMD_SET_GPS_GLOBAL_ORIGIN sets the origin
            elif mtype.startswith("UNKNOWN"):
                self.counts["unknown"] += 1
        except (AttributeError, TypeError, ValueError, IndexError):
            self.counts["bad"] += 1

    def _on_actuator_target(self, m) -> None:
        if self.cfg.px4_version != "1.13" or not self._for_me(m.target_system, m.target_component):
            self.counts["ignored_setpoints"] += 1      # removed in PX4 v1.14 (PR #20837)
            return
        c = np.asarray(m.controls, dtype=float)
        if m.group_mlx != 0 or c.shape != (8,) or not np.all(np.isfinite(c)):
            self.counts["ignored_setpoints"] += 1
            return
        self.setpoint = _Setpoint(self.t, "actuator", tuple(c[:4]))
        self.counts["setpoints"] += 1

    def _on_attitude_target(self, m) -> None:
        if not self._for_me(m.target_system, m.target_component):
            self.counts["ignored_setpoints"] += 1
            return
        mask = int(m.type_mask)
        thrust = None if mask & mavlink2.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE else float(m.thrust)
        if not mask & mavlink2.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE:
            w, x, y, z = (float(v) for v in m.q)
            n = math.sqrt(w * w + x * x + y * y + z * z)
            if not (math.isfinite(n) and n > 0.5) or (thrust is not None and not math.isfinite(thrust)):
                self.counts["ignored_setpoints"] += 1
                return
            self.setpoint = _Setpoint(self.t, "attitude", (quat_xyzw_to_R([x, y, z, w]), thrust))
            if (not self.legacy and not mask & mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
                    and math.isfinite(m.body_yaw_rate)):
                self.setpoint.yawspeed = float(m.body_yaw_rate)
        elif not mask & (mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                         | mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE):
            rates = np.array([m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate], dtype=float)
            if not np.all(np.isfinite(rates)) or (thrust is not None and not math.isfinite(thrust)):
                self.counts["ignored_setpoints"] += 1
                return
            if not self.legacy and mask & mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE:
                rates[2] = math.nan                      # mc_rate_control holds the current yaw rate
            self.setpoint = _Setpoint(self.t, "rates", (rates, thrust))
        else:
            self.counts["ignored_setpoints"] += 1
            return
        self.counts["setpoints"] += 1

    def _on_command(self, m) -> None:
        cmd = int(m.command)
        if cmd == mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:   # PX4 ignores its target component
            if m.target_system not in (0, self.cfg.system_id):
                return
        elif not self._for_me(m.target_system, m.target_component):
            return
        self.counts["commands"] += 1
        if m.get_type() == "COMMAND_INT":
            p = [float(v) for v in (m.param1, m.param2, m.param3, m.param4, m.x, m.y, m.z)]
        else:
            p = [float(v) for v in (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)]
        if self.ekf is not None and cmd in (mavlink2.MAV_CMD_DO_SET_MODE, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM,
                                            mavlink2.MAV_CMD_NAV_LAND):
            self._ack(m, cmd, self._strict_command(cmd, p))
        elif cmd == mavlink2.MAV_CMD_DO_SET_MODE:
            self._ack(m, cmd, self._do_set_mode(p))
        elif cmd == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            self._ack(m, cmd, self._arm_disarm(p))
        elif cmd == mavlink2.MAV_CMD_NAV_LAND:
            self._set_nav(NAV_LAND, "commanded")
            self.failsafe = False
            self._ack(m, cmd, mavlink2.MAV_RESULT_ACCEPTED)
        elif cmd == mavlink2.MAV_CMD_DO_SET_ACTUATOR:
            if int(round(p[6])) == 0:
                v = p[self.cfg.fold_actuator_set - 1]
                if math.isfinite(v):
                    c = self.cfg            # PX4: [-1, 1] onto the output's PWM min..max
                    u = min(1.0, max(-1.0, v))
                    pwm = c.fold_output_pwm_min_us + 0.5 * (u + 1.0) * (
                        c.fold_output_pwm_max_us - c.fold_output_pwm_min_us)
                    if self.ekf is not None:        # strict: the output follows it only armed/prearmed
                        self.actuator_set_us = pwm
                    else:
                        self.servo_cmd_rad = self._servo_cal.servo_from_value(v)
                        self.servo_output_us = pwm
            self._ack(m, cmd, mavlink2.MAV_RESULT_ACCEPTED)
        elif cmd == mavlink2.MAV_CMD_DO_SET_SERVO:
            if self.cfg.px4_version != "1.13":
                self._ack(m, cmd, mavlink2.MAV_RESULT_UNSUPPORTED)
            else:
                if int(round(p[0])) == self.cfg.fold_servo_output and math.isfinite(p[1]):
                    self.servo_cmd_rad = self._servo_cal.servo_from_pwm(p[1])
                    self.servo_output_us = float(p[1])
                self._ack(m, cmd, mavlink2.MAV_RESULT_ACCEPTED)
        elif cmd == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL:
            self._ack(m, cmd, self._set_interval(p))
        elif cmd == mavlink2.MAV_CMD_REQUEST_MESSAGE:
            self._ack(m, cmd, self._request_message(_lround(p[0])))
        elif cmd == mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._ack(m, cmd, self._request_message(mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION))
        else:
            self._ack(m, cmd, mavlink2.MAV_RESULT_UNSUPPORTED)

    def _do_set_mode(self, p) -> int:
        base, main, sub = int(p[0]), int(round(p[1])), int(round(p[2]))
        if not base & 1:                                # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            return mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
        if main == 6:
            if not self.offboard_signal():
                self._event("Switching to Offboard is currently not available", mavlink2.MAV_SEVERITY_CRITICAL)
                return mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
            self.failsafe = False
            self._set_nav(NAV_OFFBOARD)
            return mavlink2.MAV_RESULT_ACCEPTED
        if main == 4 and sub in (3, 6):
            self.failsafe = False
            self._set_nav(NAV_LOITER if sub == 3 else NAV_LAND, "commanded")
            return mavlink2.MAV_RESULT_ACCEPTED
        # manual modes need RC, which SITL here has not; other AUTO modes are not emulated
        return mavlink2.MAV_RESULT_TEMPORARILY_REJECTED

    def _arm_disarm(self, p) -> int:
        action = _lround(p[0])              # PX4: lroundf(param1), 0.5 -> 1
        forced = _lround(p[1]) == 21196
        if action == 1:
            if self.armed:
                return mavlink2.MAV_RESULT_ACCEPTED
            if self.plant.crashed:
                return mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
            if self.nav == NAV_OFFBOARD and not self.offboard_signal() and not forced:
                self._event("Arming denied: no offboard signal", mavlink2.MAV_SEVERITY_CRITICAL)
                return mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
            self.armed, self.armed_t, self.took_off = True, self.t, not self.plant.on_ground
            self.rate_ctrl.reset()
            self.pos_ctrl.reset()
            self._event("Armed")
            if self.cfg.fault_clock == "armed":
                self.start_fault_clock(self.t, "at arming")
            return mavlink2.MAV_RESULT_ACCEPTED
        if action == 0:
            if not self.armed:
                return mavlink2.MAV_RESULT_ACCEPTED
            if not (self._landed() or forced):
                self._event("Disarming denied: not landed", mavlink2.MAV_SEVERITY_CRITICAL)
                return mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
            self._disarm("commanded")
            return mavlink2.MAV_RESULT_ACCEPTED
        return mavlink2.MAV_RESULT_DENIED

    def _set_interval(self, p) -> int:
        msg_id = int(round(p[0])) if math.isfinite(p[0]) else -1
        if msg_id not in self._intervals:
            return mavlink2.MAV_RESULT_FAILED
        us = p[1]
        if not math.isfinite(us):
            return mavlink2.MAV_RESULT_FAILED
        if us == 0:
            self._intervals[msg_id] = self._defaults[msg_id]
        elif us < 0:
            self._intervals[msg_id] = math.inf
        else:
            self._intervals[msg_id] = max(us * 1e-6, self.dt)
        if self.ekf is not None and msg_id == mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU:
            # one HIGHRES_IMU per integrated IMU sample: at most IMU_INTEG_RATE
            self._intervals[msg_id] = max(self._intervals[msg_id], self._imu_min_interval())
        self._next_due[msg_id] = self.t
        return mavlink2.MAV_RESULT_ACCEPTED

    def _request_message(self, msg_id) -> int:
        """MavlinkReceiver::handle_request_message_command: the message (queued before the ACK)
        and ACCEPTED, or DENIED when there is no such stream or nothing to send yet."""
        if msg_id == mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self.out.append(self.autopilot_version())
            return mavlink2.MAV_RESULT_ACCEPTED
        if msg_id in self._intervals and (self.last_imu is not None or msg_id not in (
                mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU)):
            msg = self._telemetry_message(msg_id)
            if msg is None:
                return mavlink2.MAV_RESULT_DENIED
            self.out.append(msg)
            return mavlink2.MAV_RESULT_ACCEPTED
        return mavlink2.MAV_RESULT_DENIED

    def autopilot_version(self):
        """AUTOPILOT_VERSION as Mavlink::send_autopilot_capabilities() fills it (SITL: no board ids)."""
        c = self.cfg
        sw = flight_sw_version(c.px4_version)
        uid2 = [0] * 18
        uid2[0] = (c.system_id - 1) & 0xFF                  # SITL: + sysid - 1
        return self.enc.autopilot_version_encode(CAPABILITIES[c.px4_version], sw, sw, 0, 0, [0] * 8, [0] * 8,
                                                 [0] * 8, 0, 0, c.system_id - 1, uid2)

    # --- arming state ---------------------------------------------------------------------------
    def _landed(self) -> bool:
        return self.plant.on_ground and self.last_controls[3] < 0.9 * self.hover_throttle

    def _disarm(self, why: str) -> None:
        self.armed = False
        self.landed_since = None
        self._event(f"Disarmed ({why})")

    # --- time ---------------------------------------------------------------------------------------
    def step(self, n_periods: int = 1) -> None:
        """Advance ``n_periods`` controller periods (1 / control_rate_hz each)."""
        for _ in range(int(n_periods)):
            self._control_step()
            self._telemetry()

    def _control_step(self) -> None:
        dt = self.dt
        pl = self.plant
        imu = self.imu.sample(self.t, pl.R_fc, pl.omega_fc, pl.specific_force_fc())
        self.last_imu = imu
        self._apply_params()
        if self.ekf is not None:
            self._strict_step(imu)
        # failsafe: OFFBOARD without signal
        elif self.nav == NAV_OFFBOARD and not self.offboard_signal():
            action = NAV_LAND if self.cfg.offboard_loss_action == "land" else NAV_LOITER
            self.failsafe = True
            self._event(f"Failsafe: no offboard signal, {_NAV_NAMES[action]}", mavlink2.MAV_SEVERITY_WARNING)
            self._set_nav(action, "offboard signal lost")
        if self.legacy:
            controls = np.zeros(4)
            if self.armed:
                controls = self._controls(imu, dt)
            self.last_controls = controls
            cmd = self.mixer.mix(controls) if self.armed else np.zeros(4)
        else:
            cmd = self._control_v115(imu, dt)
        if self.ekf is not None and self.strict_mode == _cmdr.TERMINATION:
            cmd = np.zeros(4)            # flight termination: outputs at their failsafe (off) values
        servo = self.servo_cmd_rad
        self.servo_cmd_rad = None
        pl.step(cmd, None, dt, servo_cmd_rad=servo)
        self.t = round(self.t + dt, 9)
        self._battery(dt)
        self._land_detector()
        self._sim_events()

    def _sim_events(self) -> None:
        """Touchdowns, a crash and fault transitions into :attr:`events` (simulation only)."""
        pl = self.plant
        if not pl.on_ground:
            self._alt_max = max(self._alt_max, -float(pl.y[2]))
        elif not self._was_on_ground:
            if self._alt_max > 0.1:                     # a landing, not a hop during take-off
                self.events.append((self.t, f"touchdown at {pl.last_impact_speed:.2f} m/s"))
            self._alt_max = 0.0
        self._was_on_ground = pl.on_ground
        if pl.crashed and not self._crash_reported:
            self._crash_reported = True
            self.events.append((self.t, f"CRASH: {pl.crash_reason}"))
        if self.faults is not None:
            for text in self.faults.transitions(self.t):
                self.events.append((self.t, text))

    def _controls(self, imu, dt: float) -> np.ndarray:
        landed = self._landed()
        sat = self.mixer.last_saturated
        if self.nav == NAV_OFFBOARD and self.setpoint is not None:
            sp = self.setpoint
            if sp.kind == "actuator":
                return np.asarray(sp.values, dtype=float)
            if sp.kind == "attitude":
                R_sp, thrust = sp.values
                rate_sp = self.att_ctrl.update(self._R_att(imu), R_sp)
            else:
                rate_sp, thrust = sp.values
            thrust = self.last_controls[3] if thrust is None else thrust
            torque = self.rate_ctrl.update(rate_sp, imu.gyro_frd, dt, landed, sat)
            return np.array([*torque, min(1.0, max(0.0, thrust))])
        # AUTO.LOITER / AUTO.LAND: position hold (kind: the true state; strict: the EKF's)
        sp_auto = self._auto_setpoint(dt)
        if sp_auto is None:
            return np.zeros(4)                                     # armed on the ground: idle
        R_sp, thrust_n = sp_auto
        rate_sp = self.att_ctrl.update(self._R_att(imu), R_sp)
        torque = self.rate_ctrl.update(rate_sp, imu.gyro_frd, dt, landed, sat)
        thr = float(self.mixer.normalize(thrust_n, np.zeros(3))[3])
        return np.array([*torque, thr])

    # --- shared by both modes (kind: the true state, bit-identical to before) --------------------
    def _nav_pv(self):
        """(pos_ned, vel_ned) the position controller flies on: the true state, or strict the EKF's."""
        if self.ekf is not None:
            return self.ekf.pos_ned, self.ekf.vel_ned
        s = self.plant.state
        return s.pos_ned, s.vel_ned

    def _yaw_est(self) -> float:
        return self.ekf.yaw_rad if self.ekf is not None else _yaw(self.plant.R_fc)

    def _R_att(self, imu) -> np.ndarray:
        """The attitude PX4's controllers see: strict, the true tilt with the EKF's heading."""
        if self.ekf is None:
            return imu.R_fc
        return rot_z(self.ekf.yaw_rad - _yaw(imu.R_fc)) @ imu.R_fc

    def _auto_setpoint(self, dt: float):
        """AUTO.LOITER / AUTO.LAND (strict also RTL, DESCEND): (R_sp, thrust N), or None = idle."""
        pos, vel = self._nav_pv()
        if self.hold_pos is None:
            self.hold_pos, self.hold_yaw = pos.copy(), self._yaw_est()
        if self.nav == NAV_LOITER and not self.took_off:
            return None
        if self.nav == NAV_LAND and self.plant.on_ground:
            return None
        if self.ekf is not None:
            mode = self.strict_mode
            if mode == _cmdr.DESCEND:
                return self._descend_setpoint(dt)
            if mode == _cmdr.ALTCTL:
                return self._altctl_setpoint(dt)
            if mode == _cmdr.STAB:
                # mc_att_control_main.cpp generate_attitude_setpoint, no manual input: centred
                # sticks = level, throttle stick centre -> MPC_THR_HOVER (throttle_curve)
                return rot_z(self.hold_yaw), self.pos_ctrl.m * self.pos_ctrl.g
            if mode == _cmdr.RTL and self.home_ned is not None:
                # reduced RTL: to home at the current altitude, then land there
                target = np.array([self.home_ned[0], self.home_ned[1], self.hold_pos[2]])
                if float(np.hypot(*(pos[:2] - target[:2]))) < 0.3:
                    return self.pos_ctrl.update(dt, pos, vel, target, self.hold_yaw, self.land_speed_mps)
                return self.pos_ctrl.update(dt, pos, vel, target, self.hold_yaw, None)
        vz = self.land_speed_mps if self.nav == NAV_LAND else None
        return self.pos_ctrl.update(dt, pos, vel, self.hold_pos, self.hold_yaw, vz)

    def _altctl_setpoint(self, dt: float):
        """FlightTaskManualAltitude.cpp with no manual input (centred sticks): the horizontal stick
        is a tilt setpoint, zero = level, so there is no horizontal position or velocity control
        (the vehicle drifts with whatever velocity it had); the heading is held; the height is
        held on the estimator's height (the barometer without vision) by mc_pos_control's
        vertical loop (MPC_Z_P, MPC_Z_VEL_P/I)."""
        pc, g = self.pos_ctrl, self.pos_ctrl.g
        z, vz = float(self.ekf.pos_ned[2]), float(self.ekf.vel_ned[2])
        vz_sp = float(np.clip(pc.kp[2] * (self.hold_pos[2] - z), -pc.vmax[2], pc.vmax[2]))
        e = vz_sp - vz
        pc.integral[2] = float(np.clip(pc.integral[2] + pc.ki[2] * e * dt, -3.0, 3.0))
        acc_z = pc.kv[2] * e + pc.integral[2]
        up = max(g - acc_z, 0.1 * g)
        return rot_z(self.hold_yaw), pc.m * up

    def _descend_setpoint(self, dt: float):
        """FlightTaskDescend.cpp: level (zero horizontal acceleration), heading kept; descend at
        MPC_LAND_SPEED if the vertical velocity is valid, else at a constant 0.3 m/s^2 downward
        acceleration setpoint. No horizontal position control: the vehicle drifts."""
        pc, g = self.pos_ctrl, self.pos_ctrl.g
        if self.ekf.v_z_valid:
            vz = float(self.ekf.vel_ned[2])
            e = self.land_speed_mps - vz
            pc.integral[2] = float(np.clip(pc.integral[2] + pc.ki[2] * e * dt, -3.0, 3.0))
            acc_z = pc.kv[2] * e + pc.integral[2]
        else:
            acc_z = 0.3
        up = max(g - acc_z, 0.1 * g)
        R_sp = rot_z(self.hold_yaw)
        return R_sp, pc.m * up

    # --- strict: estimator, commander, outputs ------------------------------------------------------
    def _strict_init(self) -> None:
        p = self.params
        self.ekf = VisionEkf(EkfParams.from_store(p))
        self.global_origin = False
        self.home_ned: np.ndarray | None = None
        self.user_mode = _cmdr.LOITER            # commander's user intended mode
        self.strict_mode = _cmdr.LOITER          # the mode flown (after failsafe selection)
        self.failsafe_action = _cmdr.Action.NONE
        self._failsafe = _cmdr.Failsafe()
        self._lpos_validity = _cmdr.PosVelValidity()
        self.flags = _cmdr.Flags()
        self.prearmed = False
        self.actuator_set_us: float | None = None    # FunctionActuatorSet's value (PWM), NaN until set
        self.servo_output_us = self._disarmed_us()
        self._servo_applied_us: float | None = None
        self._ekf_cfg_seen = -1
        self._ekf_events_seen = 0
        # Onboard-mode default streams; HIGHRES_IMU at most IMU_INTEG_RATE
        self._intervals = {k: 1.0 / v for k, v in ONBOARD_RATES_HZ.items()}
        if not self.cfg.servo_output_telemetry:
            self._intervals.pop(mavlink2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW)
        else:
            self._intervals[mavlink2.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS] = math.inf
        self._defaults = dict(self._intervals)
        self._next_due = {k: 0.0 for k in self._intervals}

    def _disarmed_us(self) -> float:
        """The fold output's disarmed value: PWM_MAIN_DISn (outputs 1-8) or PWM_AUX_DISn (9-16)."""
        n = self.cfg.fold_servo_output
        return float(self.params[f"PWM_MAIN_DIS{n}" if n <= 8 else f"PWM_AUX_DIS{n - 8}"])

    def _imu_min_interval(self) -> float:
        return 1.0 / max(1.0, float(self.params["IMU_INTEG_RATE"]))

    def _strict_step(self, imu) -> None:
        """One control period of the strict PX4: EKF2, HealthAndArmingChecks' flags, the failsafe
        framework, the prearm state and the fold output."""
        t, pl, p, e = self.t, self.plant, self.params, self.ekf
        if self._param_subs["nav"].store.generation != self._ekf_cfg_seen:
            hgt_ref = e.p.hgt_ref                         # EKF2_HGT_REF: taken at boot only (reboot)
            e.p = EkfParams.from_store(p)
            e.p.hgt_ref = hgt_ref
            self._ekf_cfg_seen = self._param_subs["nav"].store.generation
        yaw_true = _yaw(pl.R_fc)
        alt = -float(pl.state.pos_ned[2])
        e.flags["in_air"] = self.took_off and not pl.on_ground
        e.update(t, pl.R_fc, imu.accel_frd, alt, yaw_true + self.cfg.mag_yaw_error_rad, yaw_true)
        if len(e.events) > self._ekf_events_seen:        # EKF2's console notes (ECL_INFO/WARN): logged
            self.events.extend(e.events[self._ekf_events_seen:])   # by the sim, not sent over MAVLink
            self._ekf_events_seen = len(e.events)
        f = self.flags
        f.attitude_invalid = False
        f.local_position_invalid = not self._lpos_validity.update(t, e.local_position_valid, e.eph,
                                                                    float(p["COM_POS_FS_EPH"]))
        f.global_position_invalid = f.local_position_invalid or not self.global_origin
        f.local_altitude_invalid = not e.z_valid
        f.offboard_control_signal_lost = not self.offboard_signal()
        f.home_position_invalid = self.home_ned is None or f.global_position_invalid
        mode, action, text = self._failsafe.update(self.armed, self.user_mode, f, int(p["COM_OBL_RC_ACT"]),
                                                   int(p["NAV_RCL_ACT"]), com_posctl_navl=int(p["COM_POSCTL_NAVL"]))
        self.failsafe = action > _cmdr.Action.WARN
        self.failsafe_action = action
        if text:
            self.events.append((t, self._failsafe.notes[-1]))
            self.out.append(self.enc.statustext_encode(mavlink2.MAV_SEVERITY_CRITICAL, text.encode()))
        if action == _cmdr.Action.DISARM and self.armed:
            self._disarm("failsafe")
        self._fly_mode(mode)
        # prearm (Commander::getPrearmState) and the fold output (mixer_module.cpp)
        pm = int(p["COM_PREARM_MODE"])
        self.prearmed = ((pm == 2 and t > 5.0) or (pm == 1 and self.cfg.safety_button == "off"))
        disarmed_us = self._disarmed_us()
        live = self.armed or self.prearmed        # FunctionActuatorSet allows prearm control
        out = self.actuator_set_us if (live and self.actuator_set_us is not None) else disarmed_us
        self.servo_output_us = out
        if out != self._servo_applied_us:
            self._servo_applied_us = out
            if out > 0.0:                        # 0 us = no pulses: the servo holds where it is
                self.servo_cmd_rad = self._servo_cal.servo_from_pwm(out)

    def _fly_mode(self, mode: str) -> None:
        if mode == self.strict_mode:
            return
        self.strict_mode = mode
        nav = _STRICT_NAV[mode]
        self.nav = nav
        if nav != NAV_OFFBOARD:
            self.hold_pos = self.ekf.pos_ned.copy()
            self.hold_yaw = self.ekf.yaw_rad
            self.pos_ctrl.reset()
        self.events.append((self.t, f"mode {mode}"))

    def _strict_can_arm(self, mode: str) -> tuple[bool, list[str]]:
        """HealthAndArmingChecks for arming in ``mode``: (can arm, the legacy STATUSTEXTs)."""
        e, texts = self.ekf, []
        # modeCheck.cpp: a mode whose requirements fail cannot arm (events only, no STATUSTEXT);
        # checkArmingRequirement: Land/Descend/RTL/Termination prevent arming
        ok = _cmdr.mode_can_run(self.flags, mode) and mode not in _cmdr.PREVENT_ARMING
        # estimatorCheck.cpp checkEstimatorStatus: the first failing innovation check, for every
        # mode needing an attitude (required_groups = mode_req_attitude), with its legacy text
        if e.pre_flt_fail_innov_heading:
            texts.append("Preflight Fail: heading estimate not stable")
        elif e.pre_flt_fail_innov_vel_horiz:
            texts.append("Preflight Fail: horizontal velocity unstable")
        elif e.pre_flt_fail_innov_height:
            texts.append("Preflight Fail: height estimate not stable")
        return ok and not texts, texts

    def _strict_command(self, cmd: int, p) -> int:
        if cmd == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            action, forced = _lround(p[0]), _lround(p[1]) == 21196
            if action == 1 and not self.armed:
                if self.plant.crashed:
                    return mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
                ok, texts = self._strict_can_arm(self.user_mode)
                if not ok and not forced:
                    for text in texts:
                        self._event(text, mavlink2.MAV_SEVERITY_CRITICAL)
                    # Commander::arm
                    self._event("Arming denied: Resolve system health failures first", mavlink2.MAV_SEVERITY_CRITICAL)
                    return mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
                result = self._arm_disarm(p)
                if self.armed:
                    self.home_ned = self.ekf.pos_ned.copy() if not self.flags.global_position_invalid else None
                return result
            return self._arm_disarm(p)
        if cmd == mavlink2.MAV_CMD_NAV_LAND:
            target = _cmdr.LAND
        else:
            base, main, sub = int(p[0]), int(round(p[1])), int(round(p[2]))
            if not base & 1:
                return mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
            target = {(6, 0): _cmdr.OFFBOARD, (4, 3): _cmdr.LOITER, (4, 6): _cmdr.LAND,
                      (4, 5): _cmdr.RTL}.get((main, 0 if main == 6 else sub))
            if target is None:                 # manual modes need RC, others are not emulated
                return mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
        if not _cmdr.mode_can_run(self.flags, target):
            name = "Offboard" if target == _cmdr.OFFBOARD else target
            self._event(f"Switching to {name} is currently not available", mavlink2.MAV_SEVERITY_CRITICAL)
            failing = sorted(_cmdr.REQUIREMENTS[target] & self.flags.failing())
            self.events.append((self.t, f"(sim) {target} needs {', '.join(failing)}"))   # the sim's log only
            return mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
        self.user_mode = target
        self._failsafe.selected = _cmdr.Action.NONE      # a mode change clears OnModeChange actions
        self._fly_mode(target)
        return mavlink2.MAV_RESULT_ACCEPTED

    def landed_state(self) -> int:
        """EXTENDED_SYS_STATE.landed_state from the land detector."""
        if not self.armed or self.plant.on_ground:
            return mavlink2.MAV_LANDED_STATE_ON_GROUND
        if self.nav == NAV_LAND:
            return mavlink2.MAV_LANDED_STATE_LANDING
        return mavlink2.MAV_LANDED_STATE_IN_AIR

    def sys_status_bits(self) -> tuple[int, int, int]:
        """(present, enabled, health) as SYS_STATUS.hpp fillOutComponent fills them from the
        health report: IMU, mag, baro, attitude estimate, local position estimate, battery; the
        PREARM_CHECK health bit when arming in the current mode would pass."""
        S = mavlink2
        sensors = (S.MAV_SYS_STATUS_SENSOR_3D_GYRO | S.MAV_SYS_STATUS_SENSOR_3D_ACCEL | S.MAV_SYS_STATUS_SENSOR_3D_MAG
                   | S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                   | S.MAV_SYS_STATUS_AHRS | S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
                   | S.MAV_SYS_STATUS_SENSOR_BATTERY)
        present = sensors
        health = sensors
        e = self.ekf
        if not self.armed and (e.pre_flt_fail_innov_heading or e.pre_flt_fail_innov_vel_horiz
                               or e.pre_flt_fail_innov_height):
            health &= ~S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL    # local_position_estimate error
        enabled = present | (sensors & ~health)
        if not self.armed and self._strict_can_arm(self.user_mode)[0]:
            health |= S.MAV_SYS_STATUS_PREARM_CHECK
        return present, enabled, health

    def _strict_telemetry(self, msg_id: int):
        """Strict-only streams; None = nothing to send this time."""
        e, ms = self.ekf, int(round(self.t * 1e3))
        imu = self.last_imu
        if msg_id == mavlink2.MAVLINK_MSG_ID_ATTITUDE:
            R = self._R_att(imu)
            roll = math.atan2(R[2, 1], R[2, 2])
            pitch = -math.asin(max(-1.0, min(1.0, R[2, 0])))
            g = imu.gyro_frd
            return self.enc.attitude_encode(ms, roll, pitch, math.atan2(R[1, 0], R[0, 0]), g[0], g[1], g[2])
        if msg_id == mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            if not (e.local_position_valid and e.v_xy_valid):      # LOCAL_POSITION_NED.hpp
                return None
            x, y, z = (float(v) for v in e.pos_ned)
            vx, vy, vz = (float(v) for v in e.vel_ned)
            # time_boot_ms = the estimate's time (vehicle_local_position.timestamp)
            return self.enc.local_position_ned_encode(int(round(e.t * 1e3)), x, y, z, vx, vy, vz)
        if msg_id == mavlink2.MAVLINK_MSG_ID_SYS_STATUS:
            present, enabled, health = self.sys_status_bits()
            soc = max(0.0, 1.0 - self.consumed_mah / self.cfg.battery_capacity_mah)
            current = self.battery_current_a()
            volt = self.cfg.battery_cells * (3.5 + 0.7 * soc - 0.004 * current)
            return self.enc.sys_status_encode(present, enabled, health, 0, int(round(volt * 1000)),
                                              int(round(current * 100)), int(math.ceil(100 * soc)),
                                              0, 0, 0, 0, 0, 0)
        if msg_id == mavlink2.MAVLINK_MSG_ID_ESTIMATOR_STATUS:
            r = e.test_ratios()
            return self.enc.estimator_status_encode(int(round(self.t * 1e6)), e.solution_status_flags(),
                                                    r["vel"], r["pos"], r["hgt"], r["hdg"], 0.0, 0.0,
                                                    e.eph, e.epv)
        if msg_id == mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return self.enc.extended_sys_state_encode(mavlink2.MAV_VTOL_STATE_UNDEFINED, self.landed_state())
        return None

    # --- parameters ------------------------------------------------------------------------------
    def _apply_params(self) -> None:
        """Each modelled PX4 module takes a parameter_update on its own 1 s interval subscription;
        the control allocator only while disarmed (unless ``ca_apply_armed``)."""
        t, p, subs = self.t, self.params, self._param_subs
        if subs["nav"].poll(t):
            self.com_of_loss_t_s = float(p["COM_OF_LOSS_T"])
            self.land_speed_mps = float(p["MPC_LAND_SPEED"])
        if self.legacy:
            if subs["rate"].poll(t):
                rc = self.rate_ctrl
                k = np.array([p["MC_ROLLRATE_K"], p["MC_PITCHRATE_K"], p["MC_YAWRATE_K"]], dtype=float)
                rc.kp = k * np.array([p["MC_ROLLRATE_P"], p["MC_PITCHRATE_P"], p["MC_YAWRATE_P"]], dtype=float)
                rc.ki = k * np.array([p["MC_ROLLRATE_I"], p["MC_PITCHRATE_I"], p["MC_YAWRATE_I"]], dtype=float)
                rc.kd = k * np.array([p["MC_ROLLRATE_D"], p["MC_PITCHRATE_D"], p["MC_YAWRATE_D"]], dtype=float)
                rc.int_lim = np.array([p["MC_RR_INT_LIM"], p["MC_PR_INT_LIM"], p["MC_YR_INT_LIM"]], dtype=float)
            if subs["att"].poll(t):
                ac = self.att_ctrl
                ac.kp = np.array([p["MC_ROLL_P"], p["MC_PITCH_P"], p["MC_YAW_P"]], dtype=float)
                ac.rate_max = np.radians([p["MC_ROLLRATE_MAX"], p["MC_PITCHRATE_MAX"], p["MC_YAWRATE_MAX"]])
                ac.yaw_w = float(np.clip(ac.kp[2] / ac.kp[0], 0.0, 1.0)) if ac.kp[0] != 0 else 0.0
            return
        if subs["rate"].poll(t):
            self.rate_ctrl.configure(p)
        if subs["att"].poll(t):
            self.att_ctrl.configure(p)
        if subs["sensors"].poll(t):
            self.ang_vel.configure(p)
        if (not self.armed or self.ca_apply_armed) and subs["alloc"].poll(t):
            self.allocator.configure(p)
            self._thrust_map()
            self.ca_applied.append((t, self.armed))
            self.events.append((t, f"control allocator: parameters applied ({self.allocator.n} rotors"
                                   f"{', armed' if self.armed else ''})"))

    @property
    def ca_pending(self) -> bool:
        """1.14/1.15: a parameter change the control allocator has not taken yet (armed: until disarm)."""
        return not self.legacy and self._param_subs["alloc"].store.generation != self._param_subs["alloc"]._seen

    # --- 1.14 / 1.15: rate controller + control allocator ---------------------------------------------
    def _thrust_map(self) -> None:
        """Collective thrust [N] = idle + gain * thrust command, for the allocator's current geometry,
        at alpha = 0 (what the hold/land fallbacks' thrust in newtons maps to); and the hover command."""
        from morpho_model.geometry import effectiveness_matrix

        v = self.vehicle
        n = min(self.allocator.n, 4)
        up = effectiveness_matrix(0.0, v)[0]
        span = v.rotors.thrust_max_n - v.rotors.thrust_min_n
        col = np.zeros(4)
        col[:n] = -self.allocator.mix[:n, 5]
        self._thrust_idle_n = float(up[:n].sum() * v.rotors.thrust_min_n)
        self._thrust_gain_n = float(up @ col * span)
        if self._thrust_gain_n > 1e-9:
            self.hover_throttle = (v.weight_n - self._thrust_idle_n) / self._thrust_gain_n

    def _thrust_command(self, thrust_n: float) -> float:
        g = self._thrust_gain_n
        return min(1.0, max(0.0, (thrust_n - self._thrust_idle_n) / g)) if g > 1e-9 else 0.0

    def _control_v115(self, imu, dt: float) -> np.ndarray:
        """One gyro cycle of sensors -> mc_att_control -> mc_rate_control -> control_allocator;
        returns the rotor thrust commands [N]."""
        rate, accel = self.ang_vel.update(imu.gyro_frd, dt)
        rc, alloc = self.rate_ctrl, self.allocator
        if self._ca_status is not None:                  # the allocator's status from the last cycle
            rc.set_saturation(*self._ca_status)
            self._ca_status = None
        if not self.armed:
            rc.reset_integral()
            rc.yaw_lpf.reset(0.0)
            self.last_controls = np.zeros(4)
            self.last_outputs = np.zeros(alloc.n)
            return np.zeros(4)
        torque, collective = self._setpoints_v115(imu, rate, accel, dt)
        self.last_controls = np.array([*torque, collective])
        u = alloc.allocate([torque[0], torque[1], torque[2], 0.0, 0.0, -collective])
        self._ca_status = alloc.status(self.t)
        self.last_outputs = u.copy()
        v = self.vehicle
        cmd = np.zeros(4)
        k = min(alloc.n, 4)
        cmd[:k] = v.rotors.thrust_min_n + u[:k] * (v.rotors.thrust_max_n - v.rotors.thrust_min_n)
        return cmd

    def _setpoints_v115(self, imu, rate, accel, dt: float):
        """(torque setpoint, collective thrust 0..1) for the current mode."""
        landed = self._landed()
        rc, ac = self.rate_ctrl, self.att_ctrl
        q = _v115.quat_from_R(self._R_att(imu))
        if self.nav == NAV_OFFBOARD and self.setpoint is not None:
            sp = self.setpoint
            if sp.kind == "attitude":
                R_sp, thrust = sp.values
                rate_sp = ac.update(q, _v115.quat_from_R(R_sp), sp.yawspeed)
            else:
                rate_sp, thrust = sp.values
            thrust = 0.0 if thrust is None else float(thrust)   # PX4: zero-initialised setpoint
            return rc.update(rate, rate_sp, accel, dt, landed), thrust
        sp_auto = self._auto_setpoint(dt)
        if sp_auto is None:
            return np.zeros(3), 0.0
        R_sp, thrust_n = sp_auto
        rate_sp = ac.update(q, _v115.quat_from_R(R_sp))
        return rc.update(rate, rate_sp, accel, dt, landed), self._thrust_command(thrust_n)

    def _land_detector(self) -> None:
        if not self.armed:
            return
        if not self.plant.on_ground:
            self.took_off = True
            self.landed_since = None
            return
        if not self._landed():
            self.landed_since = None
            return
        if self.landed_since is None:
            self.landed_since = self.t
        if self.took_off and self.t - self.landed_since >= self.cfg.disarm_land_s:
            self._disarm("landed")
        elif not self.took_off and self.t - self.armed_t >= self.cfg.disarm_preflight_s:
            self._disarm("no takeoff")

    def _battery(self, dt: float) -> None:
        current = self.battery_current_a()
        self.consumed_mah += current * dt / 3.6

    def battery_current_a(self) -> float:
        """Simple power model: 0.5 A avionics + 1.1 A per newton of rotor thrust when armed."""
        return 0.5 + (1.1 * float(np.sum(self.plant.thrusts)) if self.armed else 0.0)

    # --- telemetry ------------------------------------------------------------------------------------
    def _telemetry(self) -> None:
        for msg_id, interval in self._intervals.items():
            if not math.isfinite(interval) or self.t + 1e-9 < self._next_due[msg_id]:
                continue
            self._next_due[msg_id] = max(self._next_due[msg_id] + interval, self.t)
            msg = self._telemetry_message(msg_id)
            if msg is not None:
                self.out.append(msg)
        if self._has_absurd and self.faults.started:
            absurd = self.faults.state(self.t).absurd
            if absurd:
                for name, variant in self._absurd.due(self.t, absurd):
                    self.out.append(self._absurd_message(name, variant))

    _ABSURD_IDS = {"px4_imu": mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU,
                   "px4_attitude": mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
                   "px4_battery": mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS}

    def _absurd_message(self, name: str, variant):
        """An extra message of the fuzz flight: the real telemetry message with the variant's
        fields overridden (or an unsolicited PARAM_VALUE), tagged ``absurd_label`` so that the
        sim node's lockstep does not await an answer to it."""
        if name == "px4_param":
            f = variant.fields
            msg = self.enc.param_value_encode(f["param_id"].encode(), float(f["param_value"]),
                                              mavlink2.MAV_PARAM_TYPE_REAL32, len(self.params), 65535)
        else:
            msg = self._telemetry_message(self._ABSURD_IDS[name])
            for field_name, value in variant.fields.items():
                setattr(msg, field_name, value)
        msg.absurd_label = f"{name}: {variant.label}"
        return msg

    def heartbeat(self):
        base = 1 | 4 | 8 | 16 | (128 if self.armed else 0)   # custom, auto, guided, stabilize, armed
        main, sub = self.nav
        status = (mavlink2.MAV_STATE_CRITICAL if self.failsafe and self.armed else
                  mavlink2.MAV_STATE_ACTIVE if self.armed else mavlink2.MAV_STATE_STANDBY)
        return self.enc.heartbeat_encode(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4, base,
                                         (main << 16) | (sub << 24), status)

    def _telemetry_message(self, msg_id: int):
        imu = self.last_imu
        ms = int(round(self.t * 1e3))
        if msg_id == mavlink2.MAVLINK_MSG_ID_HEARTBEAT:
            return self.heartbeat()
        if self.ekf is not None and msg_id in (mavlink2.MAVLINK_MSG_ID_ATTITUDE, mavlink2.MAVLINK_MSG_ID_SYS_STATUS,
                                               mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                                               mavlink2.MAVLINK_MSG_ID_ESTIMATOR_STATUS,
                                               mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE):
            return self._strict_telemetry(msg_id)
        if msg_id == mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            x, y, z, w = R_to_quat_xyzw(imu.R_fc)
            g = imu.gyro_frd
            return self.enc.attitude_quaternion_encode(ms, w, x, y, z, g[0], g[1], g[2], [0.0] * 4)
        if msg_id == mavlink2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW:
            raw = [0] * 16                      # uint16 us, as PX4 casts actuator_outputs' floats
            raw[self.cfg.fold_servo_output - 1] = int(self.servo_output_us)
            return self.enc.servo_output_raw_encode(int(round(self.t * 1e6)) & 0xFFFFFFFF, 0, *raw)
        if msg_id == mavlink2.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS:
            act = [0.0] * 32
            act[self.cfg.fold_servo_output - 1] = float(self.servo_output_us)
            return self.enc.actuator_output_status_encode(int(round(self.t * 1e6)), 16, act)
        if msg_id == mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU:
            a, g = imu.accel_frd, imu.gyro_frd
            alt = -float(self.plant.state.pos_ned[2])
            pressure = 1013.25 * (1.0 - 2.25577e-5 * alt) ** 5.25588
            return self.enc.highres_imu_encode(int(round(self.t * 1e6)), a[0], a[1], a[2], g[0], g[1], g[2],
                                               0.21, 0.0, 0.43, pressure, 0.0, alt, 25.0,
                                               0b1101111111111, 0)
        soc = max(0.0, 1.0 - self.consumed_mah / self.cfg.battery_capacity_mah)
        current = self.battery_current_a()
        cell_v = 3.5 + 0.7 * soc - 0.004 * current
        cells = [int(round(cell_v * 1000))] * self.cfg.battery_cells
        cells += [0xFFFF] * (10 - len(cells))
        return self.enc.battery_status_encode(0, mavlink2.MAV_BATTERY_FUNCTION_ALL,
                                              mavlink2.MAV_BATTERY_TYPE_LIPO, 0x7FFF, cells,
                                              int(round(current * 100)), int(round(self.consumed_mah)), -1,
                                              int(round(100 * soc)), 0, 0, [0, 0, 0, 0], 0, 0)

    def start_fault_clock(self, epoch_s: float, when: str) -> None:
        """Fault time 0 at ``epoch_s`` (simulation time; ``when`` says what happened then, for
        the event log). Only the first call counts."""
        if self.faults is not None and not self.faults.started:
            self.faults.start(epoch_s)
            if self.faults.schedule:
                self.events.append((self.t, f"fault clock started {when} (t={epoch_s:.3f}; "
                                            f"{len(self.faults.schedule)} fault(s) scheduled)"))

    def drain(self) -> list:
        """Messages produced since the last call (ACKs, telemetry, STATUSTEXT), oldest first."""
        out = list(self.out)
        self.out.clear()
        return out


def _lround(x: float) -> int | None:
    """C's lroundf: nearest integer, halves away from zero (None for NaN/inf)."""
    if not math.isfinite(x):
        return None
    return int(math.copysign(math.floor(abs(x) + 0.5), x))


def _yaw(R: np.ndarray) -> float:
    return math.atan2(R[1, 0], R[0, 0])
