"""The bridge's functional core: ROS-side inputs and MAVLink messages in, MAVLink messages out.

Pure (no rclpy, no sockets): the node feeds it the time, decoded ROS messages and received
MAVLink messages, and sends what it returns. Everything PX4-facing is decided here, so the
byte-level behaviour is testable with a fake clock (``msg.pack(core.enc)`` gives the bytes).

Setpoints are forwarded on arrival (:meth:`BridgeCore.on_wrench`, :meth:`BridgeCore.on_attitude_setpoint`
return the MAVLink message at once), while the offboard stream is on; a stale or
non-finite one never. Per watchdog tick (:meth:`BridgeCore.tick`, ``watchdog_rate_hz``):

1. link monitor (vehicle HEARTBEAT) -> found/lost transitions; on 'found' the telemetry
   rates are requested with SET_MESSAGE_INTERVAL; on 'lost' the stream stops and pending
   commands are abandoned;
2. offboard manager -> stream on/off, commands (mode, arm, land, the LAND on setpoint loss)
   -> command tracker -> COMMAND_LONGs with retries. Once PX4 has left OFFBOARD unasked while
   armed (a failsafe) or the link was lost while PX4 was armed in OFFBOARD, the stream stays
   off until the operator asks for OFFBOARD again (status ERROR, ``offboard_failsafe``): PX4
   v1.14+ would otherwise return to OFFBOARD by itself on the resumed stream.

The fold (:meth:`BridgeCore.fold_tick`): the commanded alpha is rate limited and turned into
a servo value (DO_SET_ACTUATOR or DO_SET_SERVO). What the arm does is estimated from what
PX4 *reports* it drives the servo output with: SERVO_OUTPUT_RAW (port ``fold_output_port``,
servoN_raw of ``fold_servo_output``) or ACTUATOR_OUTPUT_STATUS (actuator[N-1], PX4's first
output driver only). Both carry PX4's ``actuator_outputs`` topic, in the output's natural
unit: PWM microseconds on a PWM output, for the 'Peripheral via Actuator Set' function too
(PX4 maps its [-1, 1] through the output's PWM min/max). The PWM is turned back into a servo
angle (:meth:`ServoCalibration.servo_from_pwm`) and the servo + linkage model
(:class:`morpho_model.fold_servo.FoldServo`) runs forward from it (``fold_source`` px4_output).
While the output shows the bridge's recent commands on time (``fold_output_confirms``), PX4
drove each command when it arrived, so the estimate is the model run on the commands at the
times they were sent: the observed servo without the report's delay (up to one report
period). A command still missing from the output two report periods (+ 50 ms) after it
was sent ends that, and the estimate follows PX4's reported output alone.
Without a report newer than ``fold_output_timeout_s`` (old firmware, stream off) the
estimate is the same model run on the bridge's own command (``fold_source``
command_model). A report that disagrees with every command the bridge sent within the
last ``fold_output_mismatch_s`` by more than ``fold_output_mismatch_rad`` (in alpha) for
that long is a fold-output mismatch: status ERROR with both values (PX4 not passing the
command: wrong output function, outputs disarmed, a calibration that does not match PX4's
PWM min/max).

Time stamps (``fcu_clock_is_ros_time``): with a real PX4, whose clock is its boot time, an
IMU sample is stamped with the ROS time it arrived and setpoints carry the bridge's time
since start. In simulation (the simulated PX4's clock is /clock, as PX4 SITL's is the
simulator's) an IMU sample keeps its measurement time and each setpoint carries the stamp
of the sample it answers, which the simulator's lockstep waits for.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from morpho_model.fold_servo import FoldServo, FoldWiringConfig, ServoCalibration
from morpho_model.px4_airframe import ca_rotor_params
from morpho_model.frames import R_imu_from_body, R_to_quat_xyzw, quat_xyzw_to_R, yaw_of_R
from morpho_model.limits import WORLD_COORD_MAX_M

from . import protocol as P
from .fold_schedule import K_NAMES, FoldSchedule, ScheduleConfig
from .mav import encoder, mavlink2
from .param_sync import ParamSync, SyncConfig, same
from .px4_info import MODE_CHOICES, AutopilotInfo, implausible_version, info_from_msg, resolve_mode, usable_modes
from .scaling import ActuatorScaling, RateLimiter, RatePGains, attitude_target, odometry_fc, rates_target

#: modes whose setpoint is /morpho/attitude/setpoint (the others: /morpho/wrench/setpoint)
ATTITUDE_INPUT_MODES = ("attitude_rates", "attitude", "rates_scheduled")
FOLD_OUTPUTS = ("actuator_set", "servo_pwm")
#: where the bridge's fold estimate comes from (status ``fold_source``, /morpho/fold/state frame_id)
FOLD_SOURCE_PX4 = "px4_output"
FOLD_SOURCE_MODEL = "command_model"
ODOMETRY_FRAMES = {"local_ned": mavlink2.MAV_FRAME_LOCAL_NED, "local_frd": mavlink2.MAV_FRAME_LOCAL_FRD}
#: the bridge's own pre-arm checks (docs/px4_bridge.md "First flight"): require = every check,
#: missing telemetry is a failure; available = each check once its telemetry has come since
#: link-up (today's simulator sends no EKF2 state); none = no check
PREARM_CHECKS = ("require", "available", "none")   # not "off": YAML and -p read off as false
#: EKF2's solution_status_flags a vision-only estimate must have before arming: attitude and a
#: relative horizontal position (PX4 sends estimator_status.solution_status_flags as
#: ESTIMATOR_STATUS.flags, streams/ESTIMATOR_STATUS.hpp)
EKF_FLAGS_FOR_ARMING = {mavlink2.ESTIMATOR_ATTITUDE: "attitude", mavlink2.ESTIMATOR_POS_HORIZ_REL: "horizontal position"}
#: COM_PREARM_MODE (Commander::getPrearmState): 0 disabled, 1 with the safety button off, 2 always
COM_PREARM_ALWAYS = 2

# --- plausibility: what PX4 reports and what the controllers ask for (issue 26, item 3) ---------------
#: HIGHRES_IMU / ATTITUDE_QUATERNION body rates: PX4 runs its common IMUs (ICM-42688-P,
#: ICM-20689, BMI088) at their +-2000 deg/s full scale; a rate beyond twice that is no
#: measurement (3.4e38 is FLT_MAX, a broken encoder or a corrupted frame with a valid CRC)
GYRO_MAX_RAD_S = math.radians(4000.0)
#: HIGHRES_IMU specific force: those IMUs measure up to +-16 g (BMI088's accelerometer +-24 g);
#: beyond 32 g no measurement
ACCEL_MAX_MPS2 = 32.0 * 9.80665
#: BATTERY_STATUS.battery_remaining is a percentage (PX4 sends roundf(remaining * 100), 0..100,
#: -1 unknown; streams/BATTERY_STATUS.hpp): 101..127 is not a charge
BATTERY_REMAINING_MAX = 1.0
#: the pack voltage (the sum of voltages[], PX4 puts an unknown-cell pack's total in the first
#: fields): a 16S LiHV pack at full charge is 16 x 4.35 = 69.6 V, far above the 4S pack this
#: vehicle flies (16.8 V); above 70 V (e.g. 655 V = ten fields of 65534 mV) it is no battery
BATTERY_VOLTAGE_MAX_V = 70.0
#: /morpho/odometry the bridge forwards to PX4's EKF2 as vision ODOMETRY (EKF2 fuses what it is
#: given): a position beyond the mocap volume (morpho_model.limits), a speed beyond 100 m/s (four
#: times the fastest tracked body the estimator allows, 25 m/s), body rates beyond GYRO_MAX_RAD_S
#: or a quaternion off unit by more than 0.1 (the converters' bound) is no vehicle's state
ODOMETRY_SPEED_MAX_MPS = 100.0
ODOMETRY_QUAT_NORM_TOL = 0.1
#: a wrench or acceleration setpoint beyond this multiple of what the four rotors can produce is
#: not a saturation (clipped and counted) but a broken controller: refused, with a log line
SETPOINT_MARGIN = 2.0


@dataclass(frozen=True)
class SetpointLimits:
    """The largest thrust, torque and thrust acceleration the vehicle's rotors can produce."""

    thrust_n: float
    torque_nm: float
    accel_mps2: float

    @classmethod
    def of(cls, vehicle) -> "SetpointLimits":
        g, r = vehicle.geometry, vehicle.rotors
        t_all = 4.0 * float(r.thrust_max_n)
        # each rotor: at most T_max at its distance from the pivot, plus its drag moment K_m T_max
        arm = math.hypot(g.arm_length_m, max(abs(g.rotor_z_upper_m), abs(g.rotor_z_lower_m)))
        return cls(t_all, t_all * (arm + abs(float(r.moment_coefficient_m))), t_all / float(vehicle.mass_kg))


#: SET_ATTITUDE_TARGET type_mask: quaternion + thrust (the rates ignored), body rates + thrust
#: (the attitude ignored); DESIGN.md section 5
TYPE_MASK_ATTITUDE = (mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                      | mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                      | mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
TYPE_MASK_RATES = mavlink2.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE


@dataclass
class BridgeConfig(FoldWiringConfig):   # + the fold servo's wiring (fold_*)
    setpoint_mode: str = "auto"               # by AUTOPILOT_VERSION: works against any PX4 (v1.15: rates_scheduled)
    system_id: int = 1
    component_id: int = P.MAV_COMP_ID_ONBOARD_COMPUTER
    target_system: int = 1
    target_component: int = P.MAV_COMP_ID_AUTOPILOT1
    link_timeout_s: float = 3.0
    watchdog_rate_hz: float = 50.0
    fcu_clock_is_ros_time: bool = False
    setpoint_max_age_s: float = 0.1
    setpoint_timeout_s: float = 0.5
    pre_stream_s: float = 1.0
    offboard_request_timeout_s: float = 5.0
    ack_timeout_s: float = 0.5
    command_retries: int = 3
    auto_arm: bool = False
    odometry_rate_hz: float = 50.0
    odometry_frame: str = "local_ned"
    odometry_max_age_s: float = 0.1
    attitude_rate_hz: float = 250.0
    imu_rate_hz: float = 250.0
    battery_rate_hz: float = 1.0
    attitude_max_age_s: float = 0.1
    fold_output: str = "actuator_set"
    fold_rate_limit_rad_s: float = 0.0        # 0: the vehicle's fold.max_rate_rad_s
    fold_refresh_s: float = 1.0
    fold_initial_alpha_rad: float = 0.0
    fold_output_port: int = 0                  # SERVO_OUTPUT_RAW port of the fold servo's output
    fold_output_rate_hz: float = 20.0          # requested SERVO_OUTPUT_RAW / ACTUATOR_OUTPUT_STATUS rate
    fold_output_timeout_s: float = 0.5         # no output report this long: back to the command model
    fold_output_mismatch_rad: float = 0.1      # PX4's output vs the bridge's command, in alpha
    fold_output_mismatch_s: float = 0.5        # ... for this long: status ERROR
    rates_kp_roll_pitch: float = 6.5
    rates_kp_yaw: float = 2.8
    rates_max_roll_pitch_rad_s: float = math.radians(220.0)
    rates_max_yaw_rad_s: float = math.radians(200.0)
    invert_yaw_control: bool = False          # true for PX4's stock quad_x mixer (its spins are the vehicle's reversed); false: a mixer with the vehicle's spins (and the simulated PX4)
    # rates_scheduled: PX4's own parameters follow the fold (fold_schedule.py, param_sync.py)
    geometry_schedule: str = "auto"
    schedule_hysteresis_rad: float = 0.02
    schedule_rate_hz: float = 10.0
    k_factor_max: float = 4.0
    param_timeout_s: float = 0.3
    param_retries: int = 5
    # pre-arm checks in the bridge (the node's 'auto' is require unless fcu_url is loopback)
    prearm_checks: str = "available"
    prearm_pos_tolerance_m: float = 0.05       # PX4's LOCAL_POSITION_NED vs the mocap sent
    prearm_yaw_tolerance_deg: float = 5.0      # PX4's yaw (FC frame) vs the mocap's
    prearm_max_age_s: float = 1.0              # telemetry older than this does not count
    prearm_telemetry_rate_hz: float = 5.0      # ESTIMATOR_STATUS, LOCAL_POSITION_NED requested

    def __post_init__(self):
        if self.setpoint_mode not in MODE_CHOICES:
            raise ValueError(f"setpoint_mode must be one of {MODE_CHOICES}")
        self.schedule_config()                     # validates the rates_scheduled fields (ScheduleConfig's rules)
        if self.fold_output not in FOLD_OUTPUTS:
            raise ValueError(f"fold_output must be one of {FOLD_OUTPUTS}")
        if self.odometry_frame not in ODOMETRY_FRAMES:
            raise ValueError(f"odometry_frame must be one of {tuple(ODOMETRY_FRAMES)}")
        self.fold_wiring()                        # validates the fold_* fields
        if self.watchdog_rate_hz < 10.0:
            raise ValueError("watchdog_rate_hz must be >= 10 Hz (offboard sequence and setpoint-loss checks)")
        if not 0 < self.setpoint_max_age_s < self.setpoint_timeout_s:
            raise ValueError("setpoint_max_age_s must be > 0 and below setpoint_timeout_s")
        if not 0 <= self.fold_output_port <= 1:
            raise ValueError("fold_output_port must be 0 or 1 (PX4's SERVO_OUTPUT_RAW_0 / _1)")
        if self.fold_output_timeout_s * self.fold_output_rate_hz < 2.0:
            raise ValueError(f"fold_output_timeout_s ({self.fold_output_timeout_s}) must span at least two "
                             f"reports at fold_output_rate_hz ({self.fold_output_rate_hz})")
        if not (self.fold_output_mismatch_rad > 0 and self.fold_output_mismatch_s > 0):
            raise ValueError("fold_output_mismatch_rad and fold_output_mismatch_s must be positive")
        if self.prearm_checks not in PREARM_CHECKS:
            raise ValueError(f"prearm_checks must be one of {PREARM_CHECKS}")
        if not (self.prearm_pos_tolerance_m > 0 and self.prearm_yaw_tolerance_deg > 0 and self.prearm_max_age_s > 0):
            raise ValueError("prearm tolerances and prearm_max_age_s must be positive")


    def schedule_config(self) -> ScheduleConfig:
        return ScheduleConfig(self.geometry_schedule, self.schedule_hysteresis_rad, self.schedule_rate_hz,
                              self.k_factor_max)


@dataclass
class Setpoint:
    rx_t: float
    stamp_t: float
    value: tuple

    def age(self, t: float) -> float:
        return t - min(self.rx_t, self.stamp_t)


#: a node refusing its inputs is not OK: /morpho/px4/status is WARN for this long after the
#: last refused input (PX4's implausible telemetry or a PARAM_VALUE it cannot hold, an
#: implausible /morpho/odometry), as the
#: control loops' ``Rejections`` quiet time
REFUSING_QUIET_S = 1.0


class BridgeCore:
    """All of px4_bridge except ROS and the socket."""

    def __init__(self, cfg: BridgeConfig, vehicle, t0: float):
        self.cfg = cfg
        self.vehicle = vehicle
        self.t0 = float(t0)
        self.enc = encoder(cfg.system_id, cfg.component_id)
        self.scaling = ActuatorScaling(vehicle)
        self.limits = SetpointLimits.of(vehicle)
        self.rate_gains = RatePGains(cfg.rates_kp_roll_pitch, cfg.rates_kp_yaw,
                                     cfg.rates_max_roll_pitch_rad_s, cfg.rates_max_yaw_rad_s)
        self.link = P.LinkMonitor(cfg.link_timeout_s, cfg.target_system, cfg.target_component)
        self.tracker = P.CommandTracker(cfg.ack_timeout_s, 1 + cfg.command_retries)
        self.offboard = P.OffboardManager(P.OffboardConfig(cfg.pre_stream_s, cfg.offboard_request_timeout_s,
                                                           cfg.setpoint_timeout_s, cfg.auto_arm))
        # fold: commanded alpha -> rate limit -> servo angle (linkage IK) -> value. No encoder:
        # the estimate runs the servo model on PX4's reported output (fold_obs), or on our
        # own command (fold) when PX4 reports none
        self.fold = FoldServo(vehicle)
        self.fold.reset(cfg.fold_initial_alpha_rad)
        self.fold_obs = FoldServo(vehicle)
        self.fold_obs.reset(cfg.fold_initial_alpha_rad)
        self.fold_source = FOLD_SOURCE_MODEL
        self.fold_confirmed = False                 # PX4's output shows our recent commands
        self.fold_output: tuple[float, float, str] | None = None     # (rx t, PWM us, message) last report
        self.fold_output_note = "no report yet"
        self._fold_cmd_history: deque = deque()                       # (t, alpha the command asks for)
        self._mismatch_since: float | None = None
        self.fold_mismatch: tuple[float, float, float] | None = None  # (PWM, alpha PX4, alpha ours) while on
        rate = cfg.fold_rate_limit_rad_s or vehicle.fold.max_rate_rad_s
        self.fold_limiter = RateLimiter(rate)
        self.servo_cal = ServoCalibration(self.fold.servo_max, cfg.fold_wiring())
        self.fold_target: float | None = None
        self._fold_last_sent: tuple[float, float] | None = None     # (value, t)
        self._fold_t: float | None = None
        # latest inputs
        self.wrench: Setpoint | None = None
        self.attitude_sp: Setpoint | None = None
        self.odom: Setpoint | None = None
        self._odom_sent_rx: float | None = None
        self.att_fc: tuple[float, np.ndarray, np.ndarray] | None = None   # (t, R_fc, omega_fc)
        self.counts = dict(rejected_setpoints=0, stale_setpoints=0, saturated=0, sent_setpoints=0,
                           bad_mavlink=0, unknown_mavlink=0, ignored_mavlink=0, sent_odometry=0,
                           fold_commands=0, fold_output_reports=0, fold_output_unusable=0, rejected_params=0,
                           ignored_versions=0, implausible_mavlink=0, implausible_setpoints=0, rejected_odometry=0)
        self.last_controls: list[float] | None = None
        self.log: list[str] = []
        #: lines for the node's log at WARN and ERROR level (implausible input, refusals),
        #: rate limited per kind (:meth:`_report`)
        self.warnings: list[str] = []
        self.errors: list[str] = []
        self._reported: dict[str, list] = {}        # key -> [last t, suppressed since]
        self._refused: tuple[float, str] | None = None   # (t, what) of the newest refused PX4 input
        # PX4's STATUSTEXT: reassembled, relayed (px4_log, drained by the node), kept for the
        # reason of a refusal (texts) and counted by severity
        self.statustext = P.StatusTextAssembler()
        self.px4_log: list[P.StatusText] = []
        self.px4_texts: deque = deque(maxlen=32)
        self.statustext_counts: dict[str, int] = {}
        self.offboard.reason_for = self._refusal_reason
        # telemetry for the pre-arm checks: (rx t, values)
        self.est_status: tuple[float, int] | None = None          # ESTIMATOR_STATUS flags
        self.local_pos: tuple[float, np.ndarray] | None = None    # LOCAL_POSITION_NED x, y, z
        self.att_yaw: tuple[float, float] | None = None           # ATTITUDE yaw (FC frame)
        self.landed_state: int | None = None                      # EXTENDED_SYS_STATE
        self.prearm_failures: list[str] = []
        # PX4 drives outputs disarmed only when prearmed (COM_PREARM_MODE): None = not known
        self.prearm_mode: int | None = None
        self._prearm_param = ParamSync(["COM_PREARM_MODE"], SyncConfig(cfg.param_timeout_s, cfg.param_retries))
        self.fold_hold: str | None = None                         # why a fold command is held
        self._prearm_unknown_logged = False
        # the autopilot: mode resolved from AUTOPILOT_VERSION ('auto' waits for it)
        self.px4: AutopilotInfo | None = None
        self.version_state = "unknown"           # unknown | requested | known | unanswered | refused
        self._version_wanted = False             # this link-up's AUTOPILOT_VERSION not yet taken
        self.mode: str | None = None if cfg.setpoint_mode == "auto" else cfg.setpoint_mode
        self.fatal: str | None = None             # a mode this PX4 cannot fly: the node exits 2
        self.schedule: FoldSchedule | None = None
        self.sync: ParamSync | None = None
        self._was_armed = False
        self._landed_latch = False
        self._failsafe_reported: str | None = None    # the offboard manager's stop last logged
        if self.mode == "rates_scheduled":
            self._start_schedule()

    def _start_schedule(self) -> None:
        cfg = self.cfg
        self.schedule = FoldSchedule(self.vehicle, cfg.schedule_config())
        self.sync = ParamSync(self.schedule.read_names, SyncConfig(cfg.param_timeout_s, cfg.param_retries))
        if self.link.up:
            self.sync.start()

    # --- time ------------------------------------------------------------------------------------
    def _usec(self, t: float) -> int:
        return max(0, int(round((t - self.t0) * 1e6)))

    def _ms(self, t: float) -> int:
        return max(0, int(round((t - self.t0) * 1e3))) & 0xFFFFFFFF

    # --- ROS-side inputs ------------------------------------------------------------------------
    def on_wrench(self, t: float, stamp_t: float, thrust_n: float, torque_frd) -> list | None:
        """A wrench setpoint received at ``t``: the messages to send now (None: rejected or stale)."""
        if self.mode is not None and self.mode != "actuator_control":
            return []                                   # not this mode's input ('auto' took both)
        tq = np.asarray(torque_frd, dtype=float).reshape(-1)
        if tq.shape != (3,) or not (np.all(np.isfinite(tq)) and math.isfinite(thrust_n)):
            self.counts["rejected_setpoints"] += 1
            return None
        lim, k = self.limits, SETPOINT_MARGIN
        if abs(thrust_n) > k * lim.thrust_n or float(np.max(np.abs(tq))) > k * lim.torque_nm:
            self.counts["rejected_setpoints"] += 1
            self.counts["implausible_setpoints"] += 1
            self._report(t, "wrench", f"wrench setpoint refused: thrust {thrust_n:.4g} N, torque "
                         f"[{', '.join(f'{v:.4g}' for v in tq)}] N m is more than {k:g} x what the rotors can "
                         f"produce (|T| <= {lim.thrust_n:.1f} N, |tau| <= {lim.torque_nm:.2f} N m): not a "
                         "saturation, a broken controller; nothing forwarded")
            return None
        if t - stamp_t > self.cfg.setpoint_max_age_s:
            self.counts["stale_setpoints"] += 1
            return None
        self.wrench = Setpoint(t, stamp_t, (max(0.0, float(thrust_n)), tq.copy()))
        return self._forward(t) if self.mode == "actuator_control" else []

    def on_attitude_setpoint(self, t: float, stamp_t: float, R_des: np.ndarray, f_over_m_ned) -> list | None:
        """An attitude setpoint received at ``t``: the messages to send now (None: rejected or stale)."""
        if self.mode is not None and self.mode not in ATTITUDE_INPUT_MODES:
            return []
        R = np.asarray(R_des, dtype=float)
        f = np.asarray(f_over_m_ned, dtype=float).reshape(-1)
        if R.shape != (3, 3) or f.shape != (3,) or not (np.all(np.isfinite(R)) and np.all(np.isfinite(f))):
            self.counts["rejected_setpoints"] += 1
            return None
        f_mag = float(np.max(np.abs(f)))                # (no overflow in a norm of 1e308s)
        f_mag = f_mag if f_mag > SETPOINT_MARGIN * self.limits.accel_mps2 else float(np.linalg.norm(f))
        if f_mag > SETPOINT_MARGIN * self.limits.accel_mps2:
            self.counts["rejected_setpoints"] += 1
            self.counts["implausible_setpoints"] += 1
            self._report(t, "attitude_sp", f"attitude setpoint refused: f_des/m {f_mag:.4g} m/s^2 "
                         f"is more than {SETPOINT_MARGIN:g} x the rotors' {self.limits.accel_mps2:.1f} m/s^2; "
                         "nothing forwarded")
            return None
        if t - stamp_t > self.cfg.setpoint_max_age_s:
            self.counts["stale_setpoints"] += 1
            return None
        self.attitude_sp = Setpoint(t, stamp_t, (R.copy(), f.copy()))
        return self._forward(t) if self.mode in ATTITUDE_INPUT_MODES else []

    def _forward(self, t: float) -> list:
        """The setpoint just received, on the wire if the stream is on (compute on arrival)."""
        if not (self.offboard.streaming and self.setpoint_fresh(t)):
            return []
        self.counts["sent_setpoints"] += 1
        return [self._setpoint_message(t)]

    def on_fold_setpoint(self, t: float, alpha_rad: float) -> bool:
        if not math.isfinite(alpha_rad):
            self.counts["rejected_setpoints"] += 1
            return False
        self.fold_target = min(max(float(alpha_rad), self.fold.alpha_min_rad), self.fold.alpha_max_rad)
        return True

    def on_odometry(self, t: float, stamp_t: float, pos_ned, quat_xyzw, vel_ned, omega_frd,
                    pose_cov6=None, twist_cov6=None) -> bool:
        """The estimator's odometry, forwarded as vision ODOMETRY by :meth:`odometry_tick`; an
        implausible one (non-finite, or beyond the bounds above) is refused: False, counted in
        ``rejected_odometry``, logged, and the status names it."""
        vals = [np.asarray(v, dtype=float) for v in (pos_ned, quat_xyzw, vel_ned, omega_frd)]
        if not all(np.all(np.isfinite(v)) for v in vals):
            return False
        pos, q, vel, w = vals
        why = None
        if float(np.max(np.abs(pos))) > WORLD_COORD_MAX_M:
            why = f"position {pos.tolist()} m beyond the {WORLD_COORD_MAX_M:g} m volume"
        elif float(np.linalg.norm(vel)) > ODOMETRY_SPEED_MAX_MPS:
            why = f"speed {float(np.linalg.norm(vel)):.4g} m/s beyond {ODOMETRY_SPEED_MAX_MPS:g} m/s"
        elif abs(float(np.linalg.norm(q)) - 1.0) > ODOMETRY_QUAT_NORM_TOL:
            why = f"quaternion norm {float(np.linalg.norm(q)):.4g} (not a rotation)"
        elif float(np.max(np.abs(w))) > GYRO_MAX_RAD_S:
            why = f"body rates {w.tolist()} rad/s beyond {math.degrees(GYRO_MAX_RAD_S):.0f} deg/s"
        if why is not None:
            self.counts["rejected_odometry"] += 1
            self._refused = (t, f"/morpho/odometry: {why}")
            self._report(t, "implausible:odometry", f"/morpho/odometry implausible, not sent to PX4: {why}",
                         level="warn")
            return False
        self.odom = Setpoint(t, stamp_t, (*vals, pose_cov6, twist_cov6))
        return True

    def request(self, kind: str, t: float, on_done=None) -> P.OperatorRequest:
        """Operator request (arm, disarm, offboard, land); answered through ``on_done``.
        With a mode this PX4 refuses, arm and offboard are answered at once (land and disarm
        still go to PX4)."""
        if self.fatal and kind in ("arm", "offboard"):
            req = P.OperatorRequest(kind, float(t), on_done)
            req.finish(False, f"not {'arming' if kind == 'arm' else 'entering OFFBOARD'}: {self.fatal}")
            return req
        req = self.offboard.request(kind, t, on_done)
        if kind == "kill":
            self.offboard.killed = True            # no setpoint leaves from now on, not from the next tick
            self.offboard.streaming = False
        return req

    # --- STATUSTEXT ------------------------------------------------------------------------------
    def _on_statustext(self, texts: list) -> None:
        for st in texts:
            name = P.severity_name(st.severity)
            self.statustext_counts[name] = self.statustext_counts.get(name, 0) + 1
            self.px4_texts.append(st)
            self.px4_log.append(st)

    def _refusal_reason(self, cmd: P.CommandRequest) -> str | None:
        """What PX4 said (STATUSTEXT, WARNING or worse) between sending ``cmd`` and its ACK:
        Commander reports a refused arm as "Preflight Fail: ..." just before the ACK."""
        t0 = cmd.first_sent_t if cmd.first_sent_t is not None else cmd.submitted_t
        t1 = cmd.acked_t if cmd.acked_t is not None else math.inf
        seen: list[str] = []
        for st in self.px4_texts:
            if t0 - 1e-9 <= st.t <= t1 + 1e-9 and st.severity <= P.MAV_SEVERITY_WARNING and st.text not in seen:
                seen.append(st.text)
        return "; ".join(seen) or None

    def arm_blocker(self, t: float | None = None) -> str | None:
        """Why arming must wait (None: it need not): the mode, PX4's parameters, the pre-arm checks."""
        if self.fatal:
            return self.fatal
        if self.link.vehicle.armed:
            return None                            # already armed: PX4 answers ACCEPTED again
        if self.mode is None:
            return "the setpoint mode is not chosen yet (waiting for AUTOPILOT_VERSION)"
        if self.sync is not None:
            failed = self.sync.failed()
            if failed:
                return "PX4 parameters could not be read or set: " + "; ".join(failed[:3]) + (
                    f" (and {len(failed) - 3} more)" if len(failed) > 3 else "")
            if not self.sync.originals_known:
                return "PX4's parameters are still being read"
            if not self.sync.in_sync():
                return ("PX4's parameters are not yet matched to the fold: "
                        + "; ".join(self.sync.out_of_sync()[:3]))
        if t is not None:
            self.prearm_failures = self.prearm_check(t)
            if self.prearm_failures:
                return "pre-arm check failed: " + "; ".join(self.prearm_failures)
        return None

    # --- pre-arm checks ------------------------------------------------------------------------
    def _fresh(self, item, t: float) -> bool:
        return item is not None and t - item[0] <= self.cfg.prearm_max_age_s

    def prearm_check(self, t: float) -> list[str]:
        """The bridge's own checks before it asks PX4 to arm: [] = pass, else one reason each.

        EKF2 fuses the vision data (ESTIMATOR_STATUS flags), PX4's local position and yaw
        agree with the mocap the bridge sends, and the fold output is as commanded. Under
        ``available`` a check counts once its telemetry came; under ``require`` missing
        telemetry fails. Position, yaw and EKF2 need the mocap forwarded (odometry_rate_hz > 0).
        """
        cfg = self.cfg
        if cfg.prearm_checks == "none":
            return []
        need = cfg.prearm_checks == "require"
        out: list[str] = []
        mocap = cfg.odometry_rate_hz > 0.0
        odom_fresh = self.odom is not None and self.odom.age(t) <= cfg.prearm_max_age_s
        if need and not mocap:
            out.append("odometry_rate_hz is 0: no mocap goes to EKF2 (prearm_checks require needs it)")
        if mocap:
            # EKF2 fusing the vision estimate
            if self._fresh(self.est_status, t):
                missing = [name for bit, name in EKF_FLAGS_FOR_ARMING.items() if not self.est_status[1] & bit]
                if missing:
                    out.append(f"EKF2 has no {' or '.join(missing)} solution (ESTIMATOR_STATUS flags "
                               f"0x{self.est_status[1]:x}): vision not fused?")
            elif need or self.est_status is not None:
                out.append(self._no_telemetry("ESTIMATOR_STATUS", self.est_status, t))
            if not odom_fresh and (need or self.odom is not None):
                out.append("no fresh /morpho/odometry (mocap) to compare PX4's estimate with")
        if mocap and odom_fresh:
            pos_ned, q_body = self.odom.value[0], self.odom.value[1]
            if cfg.odometry_frame == "local_ned":       # local_frd: EKF2 turns the frame; not comparable
                if self._fresh(self.local_pos, t):
                    err = float(np.linalg.norm(self.local_pos[1] - pos_ned))
                    if err > cfg.prearm_pos_tolerance_m:
                        out.append(f"PX4's local position is {err * 100:.1f} cm from the mocap "
                                   f"(> {cfg.prearm_pos_tolerance_m * 100:.1f} cm)")
                elif need or self.local_pos is not None:
                    out.append(self._no_telemetry("LOCAL_POSITION_NED", self.local_pos, t))
            yaw_px4 = self._px4_yaw(t)
            if yaw_px4 is not None:
                # PX4 estimates its own IMU's frame: the body yawed by alpha/2 (as the ODOMETRY sent)
                yaw_mocap = yaw_of_R(R_imu_from_body(quat_xyzw_to_R(q_body), self.alpha_est))
                err = math.degrees(abs(math.remainder(yaw_px4 - yaw_mocap, 2.0 * math.pi)))
                if err > cfg.prearm_yaw_tolerance_deg:
                    out.append(f"PX4's yaw is {err:.1f} deg from the mocap's (> {cfg.prearm_yaw_tolerance_deg:.1f} deg)")
            elif need or self.att_fc is not None or self.att_yaw is not None:
                out.append(self._no_telemetry("ATTITUDE_QUATERNION", self.att_fc, t))
        fold = self._fold_prearm(t, need)
        if fold:
            out.append(fold)
        return out

    def _no_telemetry(self, name: str, item, t: float) -> str:
        if item is None:
            return f"no {name} from PX4"
        return f"{name} from PX4 is {t - item[0]:.1f} s old"

    def _px4_yaw(self, t: float) -> float | None:
        if self.att_fc is not None and t - self.att_fc[0] <= self.cfg.prearm_max_age_s:
            return yaw_of_R(self.att_fc[1])
        if self._fresh(self.att_yaw, t):
            return self.att_yaw[1]
        return None

    def _fold_prearm(self, t: float, need: bool) -> str | None:
        """The fold output as commanded: PX4's output (the servo follows it, the disarmed PWM
        too) at the alpha the bridge commands, so arming does not move the arms."""
        if self.fold_mismatch is not None:
            return "fold: " + self._mismatch_text()
        rep = self.fold_output
        if rep is None or t - rep[0] > self.cfg.fold_output_timeout_s:
            return f"no servo output report from PX4 ({self.fold_output_note})" if need else None
        if self.fold_target is None:
            return None
        alpha_px4 = _alpha_of_servo(self.fold_obs, self.servo_cal.servo_from_pwm(rep[1]))
        if abs(alpha_px4 - self.fold_target) > self.cfg.fold_output_mismatch_rad:
            held = f" (fold command held: {self.fold_hold})" if self.fold_hold else ""
            return (f"fold: PX4 drives output {self.cfg.fold_servo_output} at {rep[1]:.0f} us = alpha "
                    f"{alpha_px4:.3f} rad, the fold setpoint is {self.fold_target:.3f} rad{held}: arming would "
                    "move the arms")
        return None

    def px4_drives_outputs(self) -> bool | None:
        """Does PX4 drive its outputs now? Armed: yes; disarmed only when prearmed
        (COM_PREARM_MODE 2 'Always'; 1 needs the safety button, which MAVLink does not show,
        so it counts as no); None = COM_PREARM_MODE not known."""
        if self.link.vehicle.armed:
            return True
        if self.prearm_mode is None:
            return None
        return self.prearm_mode == COM_PREARM_ALWAYS

    # --- MAVLink input -------------------------------------------------------------------------------
    def on_mavlink(self, t: float, msg) -> list[tuple]:
        """Handle one received message; returns telemetry events for ROS:
        ('imu', (quat_fc_xyzw, omega_fc, accel_fc, stamp_s)), ('battery', fields dict)."""
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.counts["bad_mavlink"] += 1
            return []
        if mtype.startswith("UNKNOWN"):
            self.counts["unknown_mavlink"] += 1
            return []
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        if mtype == "HEARTBEAT":
            for ev in self.link.on_heartbeat(t, sysid, compid, msg.type, msg.autopilot, msg.base_mode,
                                             msg.custom_mode, msg.system_status):
                self._on_link_event(t, ev)
            return []
        if sysid != self.cfg.target_system or compid != self.cfg.target_component:
            self.counts["ignored_mavlink"] += 1
            return []
        try:
            if mtype == "COMMAND_ACK":
                if getattr(msg, "target_system", 0) not in (0, self.cfg.system_id):
                    return []
                self.tracker.on_ack(t, msg.command, msg.result)
            elif mtype == "AUTOPILOT_VERSION":
                self._on_version(t, info_from_msg(msg))
            elif mtype == "STATUSTEXT":
                self._on_statustext(self.statustext.on_statustext(
                    t, int(msg.severity), msg.text, getattr(msg, "id", 0), getattr(msg, "chunk_seq", 0)))
            elif mtype == "PARAM_VALUE":
                name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
                name = name.rstrip("\x00")
                if self._prearm_param.on_param_value(name, float(msg.param_value), int(msg.param_type)):
                    self._on_prearm_mode()
                if self.sync is not None:
                    self.sync.on_param_value(name, float(msg.param_value), int(msg.param_type))
                self._drain_param_rejections(t)
            elif mtype == "ESTIMATOR_STATUS":
                self.est_status = (t, int(msg.flags))
            elif mtype == "LOCAL_POSITION_NED":
                pos = np.array([msg.x, msg.y, msg.z], dtype=float)
                if np.all(np.isfinite(pos)):
                    self.local_pos = (t, pos)
                else:
                    self.counts["bad_mavlink"] += 1
            elif mtype == "ATTITUDE":
                if math.isfinite(msg.yaw):
                    self.att_yaw = (t, float(msg.yaw))
            elif mtype == "EXTENDED_SYS_STATE":
                self.landed_state = int(msg.landed_state)
            elif mtype == "ATTITUDE_QUATERNION":
                q = np.array([msg.q2, msg.q3, msg.q4, msg.q1], dtype=float)
                w = np.array([msg.rollspeed, msg.pitchspeed, msg.yawspeed], dtype=float)
                if not (np.all(np.isfinite(q)) and np.all(np.isfinite(w)) and 0.5 < np.linalg.norm(q) < 1.5):
                    self.counts["bad_mavlink"] += 1
                elif float(np.max(np.abs(w))) > GYRO_MAX_RAD_S:
                    self._implausible(t, "ATTITUDE_QUATERNION", f"body rates {w.tolist()} rad/s beyond "
                                      f"{GYRO_MAX_RAD_S:.1f} rad/s (4000 deg/s)")
                else:
                    self.att_fc = (t, quat_xyzw_to_R(q), w)
            elif mtype == "HIGHRES_IMU":
                if self.att_fc is None or t - self.att_fc[0] > self.cfg.attitude_max_age_s:
                    return []
                gyro = np.array([msg.xgyro, msg.ygyro, msg.zgyro], dtype=float)
                acc = np.array([msg.xacc, msg.yacc, msg.zacc], dtype=float)
                if not (np.all(np.isfinite(gyro)) and np.all(np.isfinite(acc))):
                    self.counts["bad_mavlink"] += 1
                    return []
                if float(np.max(np.abs(gyro))) > GYRO_MAX_RAD_S or float(np.max(np.abs(acc))) > ACCEL_MAX_MPS2:
                    self._implausible(t, "HIGHRES_IMU", f"gyro {gyro.tolist()} rad/s, accel {acc.tolist()} m/s^2 "
                                      f"beyond {GYRO_MAX_RAD_S:.1f} rad/s / {ACCEL_MAX_MPS2:.0f} m/s^2 (no IMU "
                                      "measures that): not on /morpho/imu")
                    return []
                stamp = msg.time_usec * 1e-6 if self.cfg.fcu_clock_is_ros_time else t
                return [("imu", (R_to_quat_xyzw(self.att_fc[1]), gyro, acc, stamp))]
            elif mtype == "BATTERY_STATUS":
                b = battery_fields(msg)
                why = []
                if math.isfinite(b["voltage"]) and not 0.0 <= b["voltage"] <= BATTERY_VOLTAGE_MAX_V:
                    why.append(f"{b['voltage']:.1f} V (no pack above {BATTERY_VOLTAGE_MAX_V:.0f} V)")
                if math.isfinite(b["percentage"]) and not 0.0 <= b["percentage"] <= BATTERY_REMAINING_MAX:
                    why.append(f"{b['percentage'] * 100:.0f} % remaining")
                if why:
                    self._implausible(t, "BATTERY_STATUS", " and ".join(why) + ": not on /morpho/battery")
                    return []
                return [("battery", b)]
            elif mtype in ("SERVO_OUTPUT_RAW", "ACTUATOR_OUTPUT_STATUS"):
                self._on_fold_output(t, mtype, msg)
        except (AttributeError, TypeError, ValueError) as exc:   # malformed content
            self.counts["bad_mavlink"] += 1
            self.log.append(f"bad {mtype}: {exc}")
        return []

    def _on_fold_output(self, t: float, mtype: str, msg) -> None:
        """PX4's reported output of the fold servo's channel (PWM us), when the report has it."""
        cfg = self.cfg
        n = cfg.fold_servo_output
        if mtype == "SERVO_OUTPUT_RAW":
            if int(msg.port) != cfg.fold_output_port:
                return                                   # another output driver's channels
            value = float(getattr(msg, f"servo{n}_raw"))
        else:                                             # PX4: actuator_outputs instance 0 only
            if cfg.fold_output_port != 0:
                return
            if n > int(msg.active):
                self._fold_output_unusable(f"{mtype} reports {int(msg.active)} active outputs, "
                                           f"not output {n}")
                return
            value = float(msg.actuator[n - 1])
        if value == 0.0:                                  # MAVLink: 0 = unused channel
            self._fold_output_unusable(f"{mtype} output {n} is 0 (unused: no function on that output?)")
            return
        if not (math.isfinite(value) and 500.0 <= value <= 2500.0):
            self._fold_output_unusable(f"{mtype} output {n} = {value} is not a servo PWM (500..2500 us)")
            return
        self.counts["fold_output_reports"] += 1
        self.fold_output = (t, value, mtype)
        self.fold_output_note = f"{mtype} output {n}"

    def _fold_output_unusable(self, why: str) -> None:
        self.counts["fold_output_unusable"] += 1
        if why != self.fold_output_note:
            self.log.append(f"fold: {why}")
        self.fold_output_note = why

    def _on_version(self, t: float, info: AutopilotInfo) -> None:
        """AUTOPILOT_VERSION: taken once per link-up (the answer to the bridge's request); the
        first accepted one decides the setpoint mode for the whole run. Any other is logged
        and changes nothing; an implausible one is refused (before a mode is chosen: fatal)."""
        if not self._version_wanted:
            self.counts["ignored_versions"] += 1
            agrees = self.px4 is not None and info == self.px4
            self._report(t, "version", f"AUTOPILOT_VERSION {info.text} not asked for"
                         + (" (as at link-up)" if agrees else
                            f" (link-up said {self.px4.text if self.px4 else 'nothing yet'})")
                         + f": ignored, the setpoint mode stays {self.mode or 'undecided'}",
                         level="warn" if agrees else "error")
            return
        self._version_wanted = False
        why = implausible_version(info)
        if why is not None:
            self.counts["ignored_versions"] += 1
            if self.px4 is None:
                self.version_state = "refused"
                self.fatal = why
                if self.cfg.setpoint_mode == "auto":
                    self.mode = None
            else:
                self._report(t, "version", f"{why}; the bridge keeps flying {self.mode} (PX4 {self.px4.text} "
                                           "at the first link-up)")
            return
        if self.px4 is not None:                      # a later link-up: the mode was decided before
            if info != self.px4:
                self.counts["ignored_versions"] += 1
                self._report(t, "version", f"PX4 now reports {info.text}, {self.px4.text} at the first link-up: "
                                           f"the bridge keeps flying {self.mode} (restart it after a firmware change)")
            return
        self.px4, self.version_state = info, "known"
        mode, error = resolve_mode(self.cfg.setpoint_mode, info)
        if error:
            self.fatal = error
            self.mode = None
            return
        self.log.append(f"PX4 {info.text}; setpoint modes that work: {', '.join(usable_modes(info))}; "
                        f"flying {mode}" + (" (auto)" if self.cfg.setpoint_mode == "auto" else ""))
        if mode != self.mode:
            self.mode = mode
            if mode == "rates_scheduled" and self.sync is None:
                self._start_schedule()
        if self.schedule is not None and self.cfg.geometry_schedule == "auto":
            self.schedule.set_version(info.version)

    def _report(self, t: float, key: str, text: str, level: str = "error", every_s: float = 5.0) -> None:
        """One log line per ``key`` at most every ``every_s`` (a flood of bad input must not
        flood the log); the next line says how many were not logged in between."""
        last = self._reported.get(key)
        if last is not None and t - last[0] < every_s:
            last[1] += 1
            return
        more = f" ({last[1]} more since the last report)" if last is not None and last[1] else ""
        self._reported[key] = [t, 0]
        (self.errors if level == "error" else self.warnings).append(text + more)

    def _implausible(self, t: float, mtype: str, why: str) -> None:
        """A well-formed message whose values no vehicle produces: dropped, counted, logged (rate limited)."""
        self.counts["implausible_mavlink"] += 1
        self._refused = (t, f"PX4's {mtype}: {why}")
        self._report(t, f"implausible:{mtype}", f"PX4's {mtype} implausible, dropped: {why}", level="warn")

    def _drain_param_rejections(self, t: float) -> None:
        for sync in (self.sync, self._prearm_param):
            if sync is None:
                continue
            for name, value, why in sync.rejections:
                self.counts["rejected_params"] += 1
                self._refused = (t, f"PX4's PARAM_VALUE {name}: {why}")
                self._report(t, f"param:{name}", f"PX4 parameter {name}: {why}")
            sync.rejections.clear()

    def _on_prearm_mode(self) -> None:
        p = self._prearm_param.params["COM_PREARM_MODE"]
        if p.confirmed is not None and p.confirmed != self.prearm_mode:
            self.prearm_mode = int(p.confirmed)
            self.log.append(f"PX4 COM_PREARM_MODE = {self.prearm_mode}: outputs driven disarmed "
                            + ("(prearmed)" if self.prearm_mode == COM_PREARM_ALWAYS else
                               "only with the safety button off" if self.prearm_mode == 1 else "never"))

    def _version_unanswered(self, req: P.CommandRequest) -> None:
        self._version_wanted = False
        if self.px4 is not None:
            return
        self.version_state = "unanswered"
        if self.cfg.setpoint_mode == "auto":
            _, self.fatal = resolve_mode("auto", None)
        else:
            self.log.append(f"PX4 did not answer AUTOPILOT_VERSION ({req.outcome}): its version is unknown; "
                            f"flying {self.mode} as configured")

    def _on_link_event(self, t: float, ev: str) -> None:
        if ev == "found":
            self.log.append(f"link to system {self.cfg.target_system} up")
            # every link-up: which PX4 answers now (the first answer decides the mode)
            self._version_wanted = True
            if self.px4 is None:
                self.version_state = "requested"
            self.tracker.submit(P.CommandRequest(
                P.MAV_CMD_REQUEST_MESSAGE, (float(mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION),) + (0.0,) * 6,
                label="REQUEST AUTOPILOT_VERSION",
                on_done=lambda r: None if r.outcome == "accepted" else self._version_unanswered(r)), t)
            if self.sync is not None:
                self.sync.start()
            self._prearm_param.start()
            for msg_id, rate in stream_requests(self.cfg):
                self.tracker.submit(P.CommandRequest(P.MAV_CMD_SET_MESSAGE_INTERVAL,
                                                     P.message_interval(msg_id, rate),
                                                     label=f"SET_MESSAGE_INTERVAL({msg_id})"), t)
        elif ev == "lost":
            self.log.append(f"link lost: no HEARTBEAT for {self.link.silence_s(t):.1f} s")
            self.offboard.on_link_lost(t)
            self._report_failsafe()
            self.tracker.cancel_all("link lost")
            self.att_fc = None
            self.est_status = self.local_pos = self.att_yaw = None
            self._fold_last_sent = None
            self._prearm_param.on_link_lost()
            if self.sync is not None:
                self.sync.on_link_lost()

    # --- setpoints ----------------------------------------------------------------------------------
    def _report_failsafe(self) -> None:
        """The offboard manager stopped the stream after PX4 left OFFBOARD unasked: one ERROR line."""
        why = self.offboard.failsafe
        if why is not None and why != self._failsafe_reported:
            self.errors.append("offboard failsafe: " + why)
        self._failsafe_reported = why

    def _attitude_fresh(self, t: float) -> bool:
        return self.att_fc is not None and t - self.att_fc[0] <= self.cfg.attitude_max_age_s

    def setpoint_source(self) -> Setpoint | None:
        if self.mode is None:
            return None
        return self.wrench if self.mode == "actuator_control" else self.attitude_sp

    def setpoint_fresh(self, t: float) -> bool:
        if self.fatal:
            return False
        sp = self.setpoint_source()
        if sp is None or sp.age(t) > self.cfg.setpoint_max_age_s:
            return False
        return self.mode == "actuator_control" or self._attitude_fresh(t)

    def setpoint_age(self, t: float) -> float:
        sp = self.setpoint_source()
        return math.inf if sp is None else sp.age(t)

    def _setpoint_message(self, t: float):
        cfg = self.cfg
        alpha = self.alpha_est
        if cfg.fcu_clock_is_ros_time:       # the stamp of the sample this setpoint answers
            stamp = self.setpoint_source().stamp_t
            usec, ms = int(round(stamp * 1e6)), int(round(stamp * 1e3)) & 0xFFFFFFFF
        else:
            usec, ms = self._usec(t), self._ms(t)
        if self.mode == "actuator_control":
            thrust, torque = self.wrench.value
            c, sat = self.scaling.controls(thrust, torque)
            self.counts["saturated"] += int(sat)
            controls = [float(v) for v in c] + [0.0, 0.0, 0.0, 0.0]
            if cfg.invert_yaw_control:
                controls[2] = -controls[2]
            self.last_controls = controls
            return self.enc.set_actuator_control_target_encode(usec, 0, cfg.target_system,
                                                               cfg.target_component, controls)
        R_des, f_over_m = self.attitude_sp.value
        R_fc = self.att_fc[1]
        if self.mode == "attitude":
            q, thrust = attitude_target(R_des, f_over_m, R_fc, alpha, self.scaling)
            self.last_controls = q + [thrust]
            return self.enc.set_attitude_target_encode(ms, cfg.target_system, cfg.target_component,
                                                       TYPE_MASK_ATTITUDE, q, 0.0, 0.0, 0.0, thrust)
        rates, thrust = rates_target(R_des, f_over_m, R_fc, alpha, self.scaling, self.rate_gains)
        self.last_controls = rates + [thrust]
        return self.enc.set_attitude_target_encode(ms, cfg.target_system, cfg.target_component,
                                                   TYPE_MASK_RATES, [1.0, 0.0, 0.0, 0.0],
                                                   rates[0], rates[1], rates[2], thrust)

    def tick(self, t: float) -> list:
        """The watchdog step: link, offboard sequence (stream on/off, setpoint loss), commands.
        Messages to send (setpoints go out on arrival, not here)."""
        for ev in self.link.update(t):
            self._on_link_event(t, ev)
        self._on_statustext(self.statustext.flush(t))
        fresh = self.setpoint_fresh(t)
        self.offboard.arm_blocker = self.arm_blocker(t)
        for cmd in self.offboard.update(t, self.link.up, self.link.vehicle, self.link.last_heartbeat_t,
                                        fresh, self.setpoint_age(t)):
            if cmd.label == "KILL":                 # not behind an arm or disarm still retrying
                self.tracker.preempt(P.MAV_CMD_COMPONENT_ARM_DISARM, "superseded by KILL")
            self.tracker.submit(cmd, t)
        self._report_failsafe()
        return self._commands(t) + self._param_messages(t) + self._prearm_param_messages(t)

    def _prearm_param_messages(self, t: float) -> list:
        if not self.link.up or not self._prearm_param.started:
            return []
        out = [self._param_message(item) for item in self._prearm_param.poll(t) if item[0] == "read"]
        p = self._prearm_param.params["COM_PREARM_MODE"]
        if p.failed and self.prearm_mode is None and not getattr(self, "_prearm_unknown_logged", False):
            self._prearm_unknown_logged = True
            self.log.append("PX4 did not answer COM_PREARM_MODE: whether it drives the fold servo disarmed is unknown")
        return out

    # --- rates_scheduled: PX4's parameters follow the fold ------------------------------------------
    def _param_messages(self, t: float) -> list:
        s = self.sync
        if s is None or not self.link.up:
            return []
        if s.originals_known:
            armed = self.link.vehicle.armed
            if self._was_armed and not armed:
                self._landed_latch = True           # disarmed: restore, until a new stream starts
                self.log.append("disarmed: restoring PX4's original parameters")
            if not self.offboard.streaming:
                self._landed_latch = False
            self._was_armed = armed
            if armed or (self.offboard.streaming and not self._landed_latch):
                targets = self.schedule.update(t, self.alpha_est, armed, s.originals())
                if targets is not None:
                    s.set_targets(targets)
            else:
                self.schedule.reset()
                s.restore_targets()
        out = [self._param_message(item) for item in s.poll(t)]
        self._drain_param_rejections(t)
        if s.params["CA_ROTOR_COUNT"].failed.startswith("no answer") and not self.fatal:
            version = self.px4.text if self.px4 else "(version unknown)"
            self.fatal = (f"setpoint_mode rates_scheduled does not work on PX4 {version}: it has no "
                          "CA_ROTOR_COUNT parameter (no control allocator; PX4 v1.14+ has one); "
                          "modes that work: attitude_rates, attitude")
        return out

    def _param_message(self, item: tuple):
        cfg = self.cfg
        if item[0] == "read":
            return self.enc.param_request_read_encode(cfg.target_system, cfg.target_component,
                                                      item[1].encode(), -1)
        _, name, value, ptype = item
        return self.enc.param_set_encode(cfg.target_system, cfg.target_component, name.encode(), value, ptype)

    def backup(self) -> dict[str, float] | None:
        """The originals while PX4 holds scheduled values (to survive a bridge that dies), else None."""
        s = self.sync
        if s is None or not s.originals_known:
            return None
        orig = s.originals()
        changed = any(p.confirmed is not None and not same(p.confirmed, orig[n])
                      for n, p in s.params.items() if n in orig)
        pending = any(p.sent_value is not None for p in s.params.values())
        return orig if changed or pending else None

    def restore_now(self, t: float) -> list:
        """Shutdown: PARAM_SETs bringing PX4 back to its originals (repeat until :meth:`restored`)."""
        if self.sync is None or not self.sync.originals_known or not self.link.up:
            return []
        self.sync.restore_targets()
        out = [self._param_message(item) for item in self.sync.poll(t)]
        self._drain_param_rejections(t)
        return out

    def restored(self) -> bool:
        """PX4 confirmed its original value for every parameter the schedule touches."""
        s = self.sync
        return s is None or not s.originals_known or all(
            same(p.confirmed, p.original) for n, p in s.params.items() if n in self.schedule.names)

    def _commands(self, t: float) -> list:
        if not self.link.up:
            return []
        send, _ = self.tracker.poll(t)
        return [self.enc.command_long_encode(self.cfg.target_system, self.cfg.target_component,
                                             tx.request.command, tx.confirmation, *tx.request.params)
                for tx in send]

    def heartbeat(self) -> object:
        """Our HEARTBEAT (1 Hz): an onboard controller, not an autopilot."""
        return self.enc.heartbeat_encode(P.MAV_TYPE_ONBOARD_CONTROLLER, P.MAV_AUTOPILOT_INVALID, 0, 0,
                                         P.MAV_STATE_ACTIVE)

    # --- fold --------------------------------------------------------------------------------------------
    @property
    def alpha_est(self) -> float:
        """The fold angle the bridge believes (rad): from PX4's output, else from its command."""
        return (self.fold_obs if self.fold_source == FOLD_SOURCE_PX4 else self.fold).alpha_rad

    def fold_tick(self, t: float) -> tuple[list, float, float]:
        """Advance the fold command and its estimate; returns (messages, alpha_est, alpha_rate_est);
        :attr:`fold_source` says which model the estimate is."""
        dt = 0.0 if self._fold_t is None else max(0.0, t - self._fold_t)
        self._fold_t = t
        out = []
        hold = self._fold_hold_reason()
        if hold != self.fold_hold:
            self.log.append(f"fold: command held: {hold}" if hold else "fold: command released")
            self.fold_hold = hold
        if self.fold_target is not None and hold is None:
            if self.fold_limiter.value is None:          # start from where the arm is believed to be
                self.fold_limiter.reset(self.alpha_est, t)
            alpha_cmd = self.fold_limiter.update(self.fold_target, t)
            self.fold.command_alpha(alpha_cmd)
            servo = self.fold.servo_target_rad
            if self.cfg.fold_output == "actuator_set":
                value = self.servo_cal.actuator_value(servo)
            else:
                value = self.servo_cal.pwm_us(servo)
            last = self._fold_last_sent
            tol = 1e-4 if self.cfg.fold_output == "actuator_set" else 0.5
            if self.link.up and (last is None or abs(value - last[0]) > tol
                                 or t - last[1] >= self.cfg.fold_refresh_s):
                self._fold_last_sent = (value, t)
                self.tracker.submit(self._fold_command(value), t)
                self.counts["fold_commands"] += 1
                out.extend(self._commands(t))
        self._observe_fold(t)
        if dt > 0.0:
            self.fold.step(dt)
            self.fold_obs.step(dt)
        if self.fold_confirmed:          # PX4 passes our commands on: time them by our sends
            obs, cmd = self.fold_obs, self.fold
            obs.servo_rad, obs.alpha_rad, obs.alpha_rate_rad_s = cmd.servo_rad, cmd.alpha_rad, cmd.alpha_rate_rad_s
        est = self.fold_obs if self.fold_source == FOLD_SOURCE_PX4 else self.fold
        return out, est.alpha_rad, est.alpha_rate_rad_s

    def _fold_hold_reason(self) -> str | None:
        """Disarmed, PX4 drives the servo only when prearmed: a fold command sent then would
        be a command PX4 holds back and applies at arming (the arms jump). Held instead,
        with the reason, until PX4 is armed or known to be prearmed. COM_PREARM_MODE not
        answered: held under prearm_checks require, sent otherwise (today's simulator)."""
        if self.fold_target is None or not self.link.up:
            return None
        drives = self.px4_drives_outputs()
        if drives is True or (drives is None and self.cfg.prearm_checks != "require"):
            return None
        if drives is None:
            return "disarmed, and PX4's COM_PREARM_MODE is unknown (is it prearmed?)"
        return (f"disarmed and not prearmed (COM_PREARM_MODE {self.prearm_mode}; 2 = Always drives outputs "
                "disarmed): PX4 holds the servo at its disarmed PWM")

    def _observe_fold(self, t: float) -> None:
        """PX4's reported servo output -> the observed servo model's command; source switch;
        the output-vs-command mismatch check."""
        cfg = self.cfg
        rep = self.fold_output
        fresh = rep is not None and t - rep[0] <= cfg.fold_output_timeout_s
        source = FOLD_SOURCE_PX4 if fresh else FOLD_SOURCE_MODEL
        if source != self.fold_source:
            if source == FOLD_SOURCE_PX4:
                # take over where the arm is believed to be; the servo then slews toward PX4's output
                self.fold_obs.reset(self.fold.alpha_rad)
                self.log.append(f"fold: alpha from PX4's output ({self.fold_output_note})")
            else:
                self.log.append(f"fold: no servo output report from PX4 for {cfg.fold_output_timeout_s:.1f} s: "
                                "alpha from the command model")
                self._mismatch_since, self.fold_mismatch = None, None
            self.fold_source = source
        window = cfg.fold_output_mismatch_s
        hist = self._fold_cmd_history
        if self.fold_target is not None:
            servo_cmd = self.fold.servo_target_rad
            hist.append((t, _alpha_of_servo(self.fold, servo_cmd), self.servo_cal.pwm_us(servo_cmd)))
        while hist and t - hist[0][0] > window and len(hist) > 1:
            hist.popleft()
        self.fold_confirmed = source == FOLD_SOURCE_PX4 and self._output_confirms(t, rep[1])
        if source == FOLD_SOURCE_PX4:
            self.fold_obs.command_servo(self.servo_cal.servo_from_pwm(rep[1]))
        # the mismatch: PX4's output against every command of the last fold_output_mismatch_s;
        # not while PX4 holds its outputs disarmed (the disarmed PWM is no command of ours)
        if source != FOLD_SOURCE_PX4 or not hist or self.px4_drives_outputs() is not True:
            self._mismatch_since = None
            self.fold_mismatch = None
            return
        alpha_px4 = _alpha_of_servo(self.fold_obs, self.fold_obs.servo_target_rad)
        gap = min(abs(alpha_px4 - a) for _, a, _ in hist)
        if gap <= cfg.fold_output_mismatch_rad:
            if self.fold_mismatch is not None:
                self.log.append("fold: PX4's output follows the command again")
            self._mismatch_since, self.fold_mismatch = None, None
            return
        if self._mismatch_since is None:
            self._mismatch_since = t
        if t - self._mismatch_since >= window:
            first = self.fold_mismatch is None
            self.fold_mismatch = (rep[1], alpha_px4, hist[-1][1])
            if first:
                self.log.append("fold: " + self._mismatch_text())

    def _output_confirms(self, t: float, pwm_us: float) -> bool:
        """PX4's output is one of our recent commands, and no later command of ours is overdue.

        Then PX4 passes the commands on and drove each when it arrived: the command model
        (timed by our sends) is the observed servo without the report's delay. Overdue: a
        later, different command sent more than two report periods (plus 50 ms of link) ago
        that PX4's output still does not show. Match: within 2 us (SERVO_OUTPUT_RAW truncates
        to whole microseconds).
        """
        hist = self._fold_cmd_history
        last = next((i for i in range(len(hist) - 1, -1, -1) if abs(hist[i][2] - pwm_us) <= 2.0), None)
        if last is None:
            return False
        later = next((e for e in list(hist)[last + 1:] if abs(e[2] - pwm_us) > 2.0), None)
        return later is None or t - later[0] <= 2.0 / self.cfg.fold_output_rate_hz + 0.05

    def _mismatch_text(self) -> str:
        pwm, a_px4, a_cmd = self.fold_mismatch
        return (f"PX4 drives output {self.cfg.fold_servo_output} at {pwm:.0f} us = alpha {a_px4:.3f} rad, "
                f"the bridge commands alpha {a_cmd:.3f} rad (PX4 not passing the fold command: output "
                "function, outputs disarmed, or calibration)")

    def _fold_status(self, t: float) -> dict:
        rep = self.fold_output
        cmd = self._fold_cmd_history[-1][1] if self._fold_cmd_history else None
        confirmed = str(self.fold_confirmed).lower()
        return dict(
            fold_source=self.fold_source, fold_output=self.fold_output_note,
            fold_output_us="" if rep is None else f"{rep[1]:.0f}",
            fold_output_age_s="" if rep is None else f"{t - rep[0]:.2f}",
            fold_alpha_px4_rad="" if rep is None else
            f"{_alpha_of_servo(self.fold_obs, self.servo_cal.servo_from_pwm(rep[1])):.4f}",
            fold_alpha_cmd_rad="" if cmd is None else f"{cmd:.4f}",
            fold_alpha_model_rad=f"{self.fold.alpha_rad:.4f}",
            fold_output_confirms=confirmed, fold_output_mismatch=str(self.fold_mismatch is not None).lower())

    def _fold_command(self, value: float) -> P.CommandRequest:
        nan = float("nan")
        if self.cfg.fold_output == "actuator_set":
            params = [nan] * 6 + [0.0]
            params[self.cfg.fold_actuator_set - 1] = value
            return P.CommandRequest(P.MAV_CMD_DO_SET_ACTUATOR, tuple(params), reliable=False, label="FOLD")
        return P.CommandRequest(P.MAV_CMD_DO_SET_SERVO,
                                (float(self.cfg.fold_servo_output), value, 0.0, 0.0, 0.0, 0.0, 0.0),
                                reliable=False, label="FOLD")

    # --- mocap -> PX4 ------------------------------------------------------------------------------------
    def odometry_tick(self, t: float) -> list:
        """ODOMETRY (331) for EKF2 from the newest fresh, not yet sent /morpho/odometry sample."""
        od = self.odom
        if (od is None or not self.link.up or od.rx_t == self._odom_sent_rx
                or od.age(t) > self.cfg.odometry_max_age_s):
            return []
        self._odom_sent_rx = od.rx_t
        pos, q, vel, omega, pose_cov, twist_cov = od.value
        f = odometry_fc(pos, q, vel, omega, self.alpha_est, pose_cov, twist_cov)
        self.counts["sent_odometry"] += 1
        return [self.enc.odometry_encode(
            self._usec(t), ODOMETRY_FRAMES[self.cfg.odometry_frame], mavlink2.MAV_FRAME_BODY_FRD,
            f["x"], f["y"], f["z"], f["q"], f["vx"], f["vy"], f["vz"],
            f["rollspeed"], f["pitchspeed"], f["yawspeed"], f["pose_covariance"], f["velocity_covariance"],
            0, mavlink2.MAV_ESTIMATOR_TYPE_VISION, 100)]

    # --- status ---------------------------------------------------------------------------------------------
    def status(self, t: float) -> tuple[str, str, dict]:
        v = self.link.vehicle
        if not self.link.up:
            # never heard PX4: nothing to judge yet (STALE); a link that was up and is lost: ERROR
            level = "stale" if self.link.state == P.LINK_NEVER else "error"
            text = f"link {self.link.state}" + (f"; {self.offboard.failsafe}" if self.offboard.failsafe else "")
        elif self.offboard.failsafe is not None:
            level, text = "error", f"{v.mode_name}, {'armed' if v.armed else 'disarmed'}: {self.offboard.failsafe}"
        elif self.offboard.offboard_believed and not self.offboard.streaming:
            level, text = "error", f"{v.mode_name} without a fresh setpoint"
        elif not self.offboard.streaming:
            level, text = "warn", f"{v.mode_name}, {'armed' if v.armed else 'disarmed'}, no setpoint stream"
        else:
            level, text = "ok", f"{v.mode_name}, {'armed' if v.armed else 'disarmed'}, streaming"
        if self.fatal:
            level, text = "error", self.fatal
        elif self.sync is not None and self.sync.failed():
            level, text = "error", "PX4 parameters: " + "; ".join(self.sync.failed())
        elif self.sync is not None and v.armed and not self.sync.in_sync() and level == "ok":
            level, text = "warn", text + "; PX4 gains lag the fold"
        if self.fold_mismatch is not None and not self.fatal:
            level, text = "error", "fold output mismatch: " + self._mismatch_text() + "; " + text
        if self._refused is not None and t - self._refused[0] <= REFUSING_QUIET_S:
            text += f"; refusing input: {self._refused[1]}"
            if level == "ok":
                level = "warn"
        acks = ", ".join(f"{P.command_name(c)}={P.result_name(r)}@{t - ta:.1f}s"
                         for c, (r, ta) in self.tracker.last_acks.items())
        finished = [r for r in self.tracker.history if r.reliable][-4:]
        values = dict(
            link=self.link.state, heartbeat_age_s=f"{self.link.silence_s(t):.2f}",
            armed=str(v.armed).lower(), main_mode=v.main_mode, sub_mode=v.sub_mode, mode=v.mode_name,
            offboard=str(self.offboard.offboard_believed).lower(),
            streaming=str(self.offboard.streaming).lower(),
            stream_s=f"{self.offboard.stream_duration(t):.2f}", setpoint_mode=self.cfg.setpoint_mode,
            setpoint_age_s=f"{self.setpoint_age(t):.3f}", last_acks=acks,
            last_commands="; ".join(f"{r.name}:{r.outcome}" for r in finished),
            pending_commands=len(self.tracker.pending()),
            fold_alpha_est_rad=f"{self.alpha_est:.4f}", **self._fold_status(t),
            px4_version=self.px4.text if self.px4 else self.version_state,
            usable_modes=" ".join(usable_modes(self.px4)) if self.px4 else "",
            flying_mode=self.mode or "", **self._schedule_status(),
            last_controls="" if self.last_controls is None else " ".join(f"{c:.4f}" for c in self.last_controls),
            statustext_last="" if not self.px4_texts else
            f"[{P.severity_name(self.px4_texts[-1].severity)}] {self.px4_texts[-1].text}",
            statustext_counts=" ".join(f"{k}={v}" for k, v in sorted(self.statustext_counts.items())),
            prearm_checks=self.cfg.prearm_checks,
            prearm="; ".join(self.prearm_failures) if self.prearm_failures else "pass",
            com_prearm_mode="unknown" if self.prearm_mode is None else self.prearm_mode,
            fold_hold=self.fold_hold or "", killed=str(self.offboard.killed).lower(),
            offboard_failsafe=self.offboard.failsafe or "",
            **self.counts)
        return level, text, values


    def _schedule_status(self) -> dict:
        s = self.sync
        if s is None:
            return {"param_sync": "off"}
        state = ("FAILED" if s.failed() else "reading" if not s.originals_known
                 else "in sync" if s.in_sync() else f"{len(s.out_of_sync())} pending")
        k = self.schedule.factors
        return {"param_sync": state, "k_roll": f"{k[0]:.3f}", "k_pitch": f"{k[1]:.3f}",
                "k_clipped": str(self.schedule.clipped).lower(),
                "geometry_alpha_rad": f"{self.schedule.geometry_alpha:.3f}", "geometry_schedule": self.schedule.mode,
                "param_sets": s.sets_sent, "param_resends": s.resends}


# --- the stream plan and the link's byte budget ------------------------------------------------------

#: MAVLink 2 framing around a payload: 10 header bytes (magic, len, incompat/compat flags, seq,
#: sysid, compid, 24-bit msgid) + 2 checksum bytes; unsigned frames
MAVLINK2_OVERHEAD = 12
#: the contract's fastest mocap (/mocap/pose 100-240 Hz): in the attitude modes one setpoint
#: goes out per odometry sample, so this bounds their setpoint rate
MOCAP_RATE_MAX_HZ = 240.0
#: PX4 streams HIGHRES_IMU only on a new integrated IMU sample: at most IMU_INTEG_RATE (200 Hz
#: by default; src/modules/mavlink/streams/HIGHRES_IMU.hpp, sensors/vehicle_imu)
PX4_IMU_INTEG_RATE_HZ = 200.0
#: the share of a UART the bridge's own streams may fill (issue 25): the rest is headroom for
#: PX4's Onboard-mode default streams, STATUSTEXT bursts and parameter reads; above it PX4
#: scales its stream rates down (Mavlink::update_rate_mult) and the IMU the controller runs on
#: arrives late and thinned
LINK_BUDGET_FRACTION = 0.8


def plausibility_rows(vehicle) -> list[tuple[str, str, str, str]]:
    """(edge, field, accepted range, what happens otherwise) of every input the bridge judges:
    the rows of docs/bad-input.md's "Plausibility of MAVLink and bridge inputs" table, built
    from the constants the checks use (so the page cannot drift)."""
    from .param_sync import PX4_RANGES
    from .px4_info import PX4_VERSION_MAX, PX4_VERSION_MIN

    lim = SetpointLimits.of(vehicle)
    gyro = f"per axis <= {math.degrees(GYRO_MAX_RAD_S):.0f} deg/s"
    rows = [
        ("PX4 HIGHRES_IMU -> `/morpho/imu`", "xgyro, ygyro, zgyro", gyro, "dropped, counted (implausible_mavlink)"),
        ("PX4 HIGHRES_IMU -> `/morpho/imu`", "xacc, yacc, zacc", f"per axis <= {ACCEL_MAX_MPS2 / 9.80665:.0f} g",
         "dropped, counted (implausible_mavlink)"),
        ("PX4 ATTITUDE_QUATERNION (FC attitude)", "rollspeed, pitchspeed, yawspeed", gyro,
         "not taken, counted (implausible_mavlink)"),
        ("PX4 BATTERY_STATUS -> `/morpho/battery`", "voltages (sum)", f"<= {BATTERY_VOLTAGE_MAX_V:g} V",
         "dropped, counted (implausible_mavlink)"),
        ("PX4 BATTERY_STATUS -> `/morpho/battery`", "battery_remaining", f"-1 (unknown) or 0..{100 * BATTERY_REMAINING_MAX:.0f} %",
         "dropped, counted (implausible_mavlink)"),
        ("PX4 AUTOPILOT_VERSION", "flight_sw_version",
         f"a release type dev/alpha/beta/rc/official, v{'.'.join(map(str, PX4_VERSION_MIN))}.."
         f"v{'.'.join(map(str, PX4_VERSION_MAX))}; once per link-up",
         "before a mode is chosen: the node exits 2; later: ignored, counted (ignored_versions)"),
    ]
    rows += [("PX4 PARAM_VALUE", "`" + pattern.replace("|", "\\|") + "`", f"finite, {lo:g} .. {hi:g}", f"never used or written back, "
              f"counted (rejected_params); {where}") for pattern, lo, hi, where in PX4_RANGES]
    rows += [
        ("`/morpho/odometry` -> PX4 ODOMETRY (vision)", "position", f"per axis <= {WORLD_COORD_MAX_M:g} m",
         "not sent, counted (rejected_odometry)"),
        ("`/morpho/odometry` -> PX4 ODOMETRY (vision)", "velocity", f"\\|v\\| <= {ODOMETRY_SPEED_MAX_MPS:g} m/s",
         "not sent, counted (rejected_odometry)"),
        ("`/morpho/odometry` -> PX4 ODOMETRY (vision)", "orientation, angular velocity",
         f"\\|q\\| within 1 +/- {ODOMETRY_QUAT_NORM_TOL:g}; {gyro}", "not sent, counted (rejected_odometry)"),
        ("`/morpho/wrench/setpoint` -> SET_ACTUATOR_CONTROL_TARGET", "thrust, torque",
         f"\\|T\\| <= {SETPOINT_MARGIN * lim.thrust_n:.1f} N, \\|tau\\| <= {SETPOINT_MARGIN * lim.torque_nm:.1f} N m "
         f"({SETPOINT_MARGIN:g} x the rotors' capability)", "refused, counted (implausible_setpoints)"),
        ("`/morpho/attitude/setpoint` -> SET_ATTITUDE_TARGET", "f_des / m",
         f"\\|f\\| <= {SETPOINT_MARGIN * lim.accel_mps2:.1f} m/s^2 ({SETPOINT_MARGIN:g} x the rotors' capability)",
         "refused, counted (implausible_setpoints)"),
    ]
    return rows


def plausibility_markdown(vehicle) -> str:
    """:func:`plausibility_rows` as the Markdown table of docs/bad-input.md."""
    lines = ["| edge | field | accepted | otherwise |", "|---|---|---|---|"]
    lines += [f"| {e} | {f} | {r} | {o} |" for e, f, r, o in plausibility_rows(vehicle)]
    return "\n".join(lines) + "\n"


def frame_bytes(msg_id: int) -> int:
    """Bytes of one MAVLink 2 frame of ``msg_id`` with its full payload (extensions included;
    MAVLink 2 may trim trailing zeros, so this is the upper bound)."""
    return mavlink2.mavlink_map[msg_id].unpacker.size + MAVLINK2_OVERHEAD


def stream_requests(cfg: BridgeConfig) -> list[tuple[int, float]]:
    """What the bridge asks PX4 to stream (SET_MESSAGE_INTERVAL), and nothing else: the
    FC attitude and IMU (/morpho/imu; the attitude modes' FC attitude), the battery, one servo
    output report (SERVO_OUTPUT_RAW: PX4 sends it on every output driver; ACTUATOR_OUTPUT_STATUS
    carries the same values and is still read when PX4 sends it), and EKF2's state for the
    pre-arm checks only where they apply (mocap forwarded, checks not 'none')."""
    out = [(mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, cfg.attitude_rate_hz),
           (mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU, cfg.imu_rate_hz),
           (mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS, cfg.battery_rate_hz),
           (mavlink2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, cfg.fold_output_rate_hz)]
    if cfg.prearm_checks != "none" and cfg.odometry_rate_hz > 0.0:
        out += [(mavlink2.MAVLINK_MSG_ID_ESTIMATOR_STATUS, cfg.prearm_telemetry_rate_hz),
                (mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED, cfg.prearm_telemetry_rate_hz)]
    return out


@dataclass(frozen=True)
class BudgetRow:
    direction: str           # 'in' (PX4 -> bridge) or 'out'
    name: str
    rate_hz: float
    frame_bytes: int

    @property
    def bytes_per_s(self) -> float:
        return self.rate_hz * self.frame_bytes


def link_budget(cfg: BridgeConfig, vehicle, mode: str | None = None,
                fold_rate_hz: float = 50.0) -> list[BudgetRow]:
    """Bytes per second each way for ``mode`` (None: the configured one; 'auto' counts the
    heavier of what it may pick, actuator_control or rates_scheduled), with every stream at the
    rate requested, the setpoints at their highest rate and the fold moving all the time
    (a fold command per ``fold_rate_hz`` tick, the node's ``fold_rate_hz``). Only what the
    mode sends: SET_ACTUATOR_CONTROL_TARGET in actuator_control, SET_ATTITUDE_TARGET in the
    attitude modes, the parameter traffic in rates_scheduled only."""
    mode = mode or cfg.setpoint_mode
    if mode == "auto":
        rows = [link_budget(cfg, vehicle, m, fold_rate_hz) for m in ("actuator_control", "rates_scheduled")]
        return max(rows, key=lambda r: max(_total(r, "in"), _total(r, "out")))
    m = mavlink2
    rows = [BudgetRow("in", m.mavlink_map[i].msgname, r, frame_bytes(i)) for i, r in stream_requests(cfg)]
    rows += [BudgetRow("in", "HEARTBEAT", 1.0, frame_bytes(m.MAVLINK_MSG_ID_HEARTBEAT)),
             BudgetRow("out", "HEARTBEAT", 1.0, frame_bytes(m.MAVLINK_MSG_ID_HEARTBEAT))]
    if mode == "actuator_control":      # one wrench per IMU sample (the attitude controller on arrival)
        rows.append(BudgetRow("out", "SET_ACTUATOR_CONTROL_TARGET", cfg.imu_rate_hz,
                              frame_bytes(m.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET)))
    else:                               # one per odometry sample (the position controller on arrival)
        rows.append(BudgetRow("out", "SET_ATTITUDE_TARGET", MOCAP_RATE_MAX_HZ,
                              frame_bytes(m.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET)))
    if cfg.odometry_rate_hz > 0.0:
        rows.append(BudgetRow("out", "ODOMETRY", cfg.odometry_rate_hz, frame_bytes(m.MAVLINK_MSG_ID_ODOMETRY)))
    # the fold: a COMMAND_LONG per fold tick while it moves, each answered by a COMMAND_ACK
    rows += [BudgetRow("out", "COMMAND_LONG (fold)", fold_rate_hz, frame_bytes(m.MAVLINK_MSG_ID_COMMAND_LONG)),
             BudgetRow("in", "COMMAND_ACK (fold)", fold_rate_hz, frame_bytes(m.MAVLINK_MSG_ID_COMMAND_ACK))]
    if mode == "rates_scheduled":
        # per schedule: the two gains, and the CA_ROTOR* values the fold changes (ParamSync sends
        # only a target that differs from PX4's value) where the geometry follows the fold (on
        # the ground; in flight too on v1.16+); in flight before v1.16 only the two gains
        n = len(K_NAMES)
        if cfg.geometry_schedule != "off":
            a0, a1 = vehicle.fold.alpha_min_rad, vehicle.fold.alpha_max_rad
            geo = [ca_rotor_params(a0 + f * (a1 - a0), vehicle) for f in (0.0, 0.25, 0.5, 0.75, 1.0)]
            n += sum(1 for k in geo[0] if k != "CA_ROTOR_COUNT"
                     and any(not math.isclose(g[k], geo[0][k], abs_tol=1e-9) for g in geo[1:]))
        rows += [BudgetRow("out", f"PARAM_SET ({n} per schedule)", n * cfg.schedule_rate_hz,
                           frame_bytes(m.MAVLINK_MSG_ID_PARAM_SET)),
                 BudgetRow("in", "PARAM_VALUE (echoes)", n * cfg.schedule_rate_hz,
                           frame_bytes(m.MAVLINK_MSG_ID_PARAM_VALUE))]
    return rows


def _total(rows: list[BudgetRow], direction: str) -> float:
    return sum(r.bytes_per_s for r in rows if r.direction == direction)


def budget_check(rows: list[BudgetRow], link_baud: int) -> tuple[list[str], str | None]:
    """(lines to print, None or the one-line refusal): each direction against
    ``LINK_BUDGET_FRACTION`` of a UART's bytes per second (8N1: 10 bits a byte; full duplex).
    ``link_baud`` 0: a network link, printed without a limit."""
    cap = link_baud / 10.0 if link_baud > 0 else None
    lines = [f"{r.direction:>3} {r.name:<32} {r.rate_hz:7.1f} Hz x {r.frame_bytes:3d} B = {r.bytes_per_s:8.0f} B/s"
             for r in rows]
    refusal = None
    for d in ("in", "out"):
        total = _total(rows, d)
        share = f" = {100.0 * total / cap:.0f} % of {link_baud} baud ({cap:.0f} B/s)" if cap else " (no link_baud: not limited)"
        lines.append(f"{d:>3} total {total:.0f} B/s{share}")
        if cap and total > LINK_BUDGET_FRACTION * cap and refusal is None:
            refusal = (f"the MAVLink streams need {total:.0f} B/s {'from' if d == 'in' else 'to'} PX4, more than "
                       f"{LINK_BUDGET_FRACTION:.0%} of {link_baud} baud ({cap:.0f} B/s): lower the rates "
                       "(imu_rate_hz, attitude_rate_hz, odometry_rate_hz, ...) or raise the baud")
    imu = next((r for r in rows if r.name == "HIGHRES_IMU"), None)
    if imu is not None and imu.rate_hz > PX4_IMU_INTEG_RATE_HZ:
        lines.append(f"HIGHRES_IMU asked at {imu.rate_hz:.0f} Hz: PX4 sends it at most at IMU_INTEG_RATE "
                     f"({PX4_IMU_INTEG_RATE_HZ:.0f} Hz by default)")
    if cap:
        lines.append("PX4 adds its own Onboard-mode streams on that link (bounded by MAV_x_RATE)")
    return lines, refusal


def _alpha_of_servo(fold: FoldServo, servo_rad: float) -> float:
    """The arm angle a servo angle puts the linkage at (the model's forward kinematics)."""
    if fold.linkage is None:
        return min(max(float(servo_rad), fold.alpha_min_rad), fold.alpha_max_rad)
    from morpho_model import linkage as lk

    return float(lk.forward(fold.linkage, float(servo_rad)))


def battery_fields(msg) -> dict:
    """BATTERY_STATUS -> BatteryState fields (SI units; NaN where MAVLink says unknown)."""
    cells = [v / 1000.0 for v in list(msg.voltages) if v != 0xFFFF]
    ext = [v / 1000.0 for v in list(getattr(msg, "voltages_ext", []) or []) if v not in (0, 0xFFFF)]
    cells += ext
    nan = float("nan")
    return dict(
        voltage=sum(cells) if cells else nan,
        cell_voltage=cells,
        current=(-msg.current_battery / 100.0) if msg.current_battery != -1 else nan,   # ROS: negative discharging
        charge=nan,
        consumed_ah=(msg.current_consumed / 1000.0) if msg.current_consumed != -1 else nan,
        percentage=(msg.battery_remaining / 100.0) if msg.battery_remaining != -1 else nan,
        temperature=(msg.temperature / 100.0) if msg.temperature != 0x7FFF else nan,
    )


if __name__ == "__main__":       # docs/bad-input.md's table
    from morpho_model.vehicle import load_vehicle

    print(plausibility_markdown(load_vehicle()), end="")
