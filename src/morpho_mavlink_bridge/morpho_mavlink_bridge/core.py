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
   -> command tracker -> COMMAND_LONGs with retries.

Time stamps (``fcu_clock_is_ros_time``): with a real PX4, whose clock is its boot time, an
IMU sample is stamped with the ROS time it arrived and setpoints carry the bridge's time
since start. In simulation (the simulated PX4's clock is /clock, as PX4 SITL's is the
simulator's) an IMU sample keeps its measurement time and each setpoint carries the stamp
of the sample it answers, which the simulator's lockstep waits for.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from morpho_control.fold import FoldServo
from morpho_control.frames import R_to_quat_xyzw, quat_xyzw_to_R

from . import protocol as P
from .fold_schedule import FoldSchedule, ScheduleConfig
from .mav import encoder, mavlink2
from .param_sync import ParamSync, SyncConfig, same
from .px4_info import MODE_CHOICES, SETPOINT_MODES, AutopilotInfo, info_from_msg, resolve_mode, usable_modes
from .scaling import (ActuatorScaling, RateLimiter, RatePGains, ServoCalibration,
                      attitude_target, odometry_fc, rates_target)

#: modes whose setpoint is /morpho/attitude/setpoint (the others: /morpho/wrench/setpoint)
ATTITUDE_INPUT_MODES = ("attitude_rates", "attitude", "rates_scheduled")
FOLD_OUTPUTS = ("actuator_set", "servo_pwm")
ODOMETRY_FRAMES = {"local_ned": mavlink2.MAV_FRAME_LOCAL_NED, "local_frd": mavlink2.MAV_FRAME_LOCAL_FRD}

#: SET_ATTITUDE_TARGET type_mask: bits 0-2 ignore body roll/pitch/yaw rate, bit 6 throttle,
#: bit 7 attitude. 7 = quaternion + thrust, 128 = body rates + thrust (DESIGN.md section 5).
TYPE_MASK_ATTITUDE = 7
TYPE_MASK_RATES = 128


@dataclass
class BridgeConfig:
    setpoint_mode: str = "actuator_control"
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
    fold_actuator_set: int = 1
    fold_servo_output: int = 9
    fold_value_at_alpha_min: float = -1.0
    fold_value_at_alpha_max: float = 1.0
    fold_pwm_at_alpha_min_us: float = 1000.0
    fold_pwm_at_alpha_max_us: float = 2000.0
    fold_rate_limit_rad_s: float = 0.0        # 0: the vehicle's fold.max_rate_rad_s
    fold_refresh_s: float = 1.0
    fold_initial_alpha_rad: float = 0.0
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

    def __post_init__(self):
        if self.setpoint_mode not in MODE_CHOICES:
            raise ValueError(f"setpoint_mode must be one of {MODE_CHOICES}")
        self.schedule_config()                     # validates the rates_scheduled fields (ScheduleConfig's rules)
        if self.fold_output not in FOLD_OUTPUTS:
            raise ValueError(f"fold_output must be one of {FOLD_OUTPUTS}")
        if self.odometry_frame not in ODOMETRY_FRAMES:
            raise ValueError(f"odometry_frame must be one of {tuple(ODOMETRY_FRAMES)}")
        if not 1 <= self.fold_actuator_set <= 6:
            raise ValueError("fold_actuator_set must be 1..6 (Peripheral via Actuator Set 1..6)")
        if self.watchdog_rate_hz < 10.0:
            raise ValueError("watchdog_rate_hz must be >= 10 Hz (offboard sequence and setpoint-loss checks)")
        if not 0 < self.setpoint_max_age_s < self.setpoint_timeout_s:
            raise ValueError("setpoint_max_age_s must be > 0 and below setpoint_timeout_s")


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


class BridgeCore:
    """All of px4_bridge except ROS and the socket."""

    def __init__(self, cfg: BridgeConfig, vehicle, t0: float):
        self.cfg = cfg
        self.vehicle = vehicle
        self.t0 = float(t0)
        self.enc = encoder(cfg.system_id, cfg.component_id)
        self.scaling = ActuatorScaling(vehicle)
        self.rate_gains = RatePGains(cfg.rates_kp_roll_pitch, cfg.rates_kp_yaw,
                                     cfg.rates_max_roll_pitch_rad_s, cfg.rates_max_yaw_rad_s)
        self.link = P.LinkMonitor(cfg.link_timeout_s, cfg.target_system, cfg.target_component)
        self.tracker = P.CommandTracker(cfg.ack_timeout_s, 1 + cfg.command_retries)
        self.offboard = P.OffboardManager(P.OffboardConfig(cfg.pre_stream_s, cfg.offboard_request_timeout_s,
                                                           cfg.setpoint_timeout_s, cfg.auto_arm))
        # fold: commanded alpha -> rate limit -> servo angle (linkage IK) -> value; the
        # estimate runs the same servo model (no encoder)
        self.fold = FoldServo(vehicle)
        self.fold.reset(cfg.fold_initial_alpha_rad)
        rate = cfg.fold_rate_limit_rad_s or vehicle.fold.max_rate_rad_s
        self.fold_limiter = RateLimiter(rate)
        self.servo_cal = ServoCalibration(self.fold.servo_max, cfg.fold_value_at_alpha_min,
                                          cfg.fold_value_at_alpha_max, cfg.fold_pwm_at_alpha_min_us,
                                          cfg.fold_pwm_at_alpha_max_us)
        self.fold_target: float | None = None
        self._fold_last_sent: tuple[float, float] | None = None     # (value, t)
        self._fold_t: float | None = None
        # latest inputs
        self.wrench: Setpoint | None = None
        self.attitude_sp: Setpoint | None = None
        self.odom: Setpoint | None = None
        self._odom_sent_rx: float | None = None
        self.att_fc: tuple[float, np.ndarray, np.ndarray] | None = None   # (t, R_fc, omega_fc)
        self.last_setpoint_t: float | None = None                         # last forwarded
        self.counts = dict(rejected_setpoints=0, stale_setpoints=0, saturated=0, sent_setpoints=0,
                           bad_mavlink=0, unknown_mavlink=0, ignored_mavlink=0, sent_odometry=0,
                           fold_commands=0)
        self.last_controls: list[float] | None = None
        self.log: list[str] = []
        # the autopilot: mode resolved from AUTOPILOT_VERSION ('auto' waits for it)
        self.px4: AutopilotInfo | None = None
        self.version_state = "unknown"           # unknown | requested | known | unanswered
        self.mode: str | None = None if cfg.setpoint_mode == "auto" else cfg.setpoint_mode
        self.fatal: str | None = None             # a mode this PX4 cannot fly: the node exits 2
        self.schedule: FoldSchedule | None = None
        self.sync: ParamSync | None = None
        self._was_armed = False
        self._landed_latch = False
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
        if t - stamp_t > self.cfg.setpoint_max_age_s:
            self.counts["stale_setpoints"] += 1
            return None
        self.attitude_sp = Setpoint(t, stamp_t, (R.copy(), f.copy()))
        return self._forward(t) if self.mode in ATTITUDE_INPUT_MODES else []

    def _forward(self, t: float) -> list:
        """The setpoint just received, on the wire if the stream is on (compute on arrival)."""
        if not (self.offboard.streaming and self.setpoint_fresh(t)):
            return []
        self.last_setpoint_t = t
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
        vals = [np.asarray(v, dtype=float) for v in (pos_ned, quat_xyzw, vel_ned, omega_frd)]
        if not all(np.all(np.isfinite(v)) for v in vals):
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
        return self.offboard.request(kind, t, on_done)

    def arm_blocker(self) -> str | None:
        """Why arming must wait (None: it need not): the mode, PX4's parameters."""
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
        return None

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
            elif mtype == "PARAM_VALUE":
                if self.sync is not None:
                    name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
                    self.sync.on_param_value(name.rstrip("\x00"), float(msg.param_value), int(msg.param_type))
            elif mtype == "ATTITUDE_QUATERNION":
                q = np.array([msg.q2, msg.q3, msg.q4, msg.q1], dtype=float)
                w = np.array([msg.rollspeed, msg.pitchspeed, msg.yawspeed], dtype=float)
                if np.all(np.isfinite(q)) and np.all(np.isfinite(w)) and 0.5 < np.linalg.norm(q) < 1.5:
                    self.att_fc = (t, quat_xyzw_to_R(q), w)
                else:
                    self.counts["bad_mavlink"] += 1
            elif mtype == "HIGHRES_IMU":
                if self.att_fc is None or t - self.att_fc[0] > self.cfg.attitude_max_age_s:
                    return []
                gyro = np.array([msg.xgyro, msg.ygyro, msg.zgyro], dtype=float)
                acc = np.array([msg.xacc, msg.yacc, msg.zacc], dtype=float)
                if not (np.all(np.isfinite(gyro)) and np.all(np.isfinite(acc))):
                    self.counts["bad_mavlink"] += 1
                    return []
                stamp = msg.time_usec * 1e-6 if self.cfg.fcu_clock_is_ros_time else t
                return [("imu", (R_to_quat_xyzw(self.att_fc[1]), gyro, acc, stamp))]
            elif mtype == "BATTERY_STATUS":
                return [("battery", battery_fields(msg))]
        except (AttributeError, TypeError, ValueError) as exc:   # malformed content
            self.counts["bad_mavlink"] += 1
            self.log.append(f"bad {mtype}: {exc}")
        return []

    def _on_version(self, t: float, info: AutopilotInfo) -> None:
        first = self.px4 is None
        self.px4, self.version_state = info, "known"
        mode, error = resolve_mode(self.cfg.setpoint_mode, info)
        if error:
            self.fatal = error
            self.mode = None
            return
        if first:
            self.log.append(f"PX4 {info.text}; setpoint modes that work: {', '.join(usable_modes(info))}; "
                            f"flying {mode}" + (" (auto)" if self.cfg.setpoint_mode == "auto" else ""))
        if mode != self.mode:
            self.mode = mode
            if mode == "rates_scheduled" and self.sync is None:
                self._start_schedule()
        if self.schedule is not None and self.cfg.geometry_schedule == "auto":
            self.schedule.set_version(info.version)

    def _version_unanswered(self, req: P.CommandRequest) -> None:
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
            if self.px4 is None:
                self.version_state = "requested"
                self.tracker.submit(P.CommandRequest(
                    P.MAV_CMD_REQUEST_MESSAGE, (float(mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION),) + (0.0,) * 6,
                    label="REQUEST AUTOPILOT_VERSION",
                    on_done=lambda r: None if r.outcome == "accepted" else self._version_unanswered(r)), t)
            if self.sync is not None:
                self.sync.start()
            for msg_id, rate in ((mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, self.cfg.attitude_rate_hz),
                                 (mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU, self.cfg.imu_rate_hz),
                                 (mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS, self.cfg.battery_rate_hz)):
                self.tracker.submit(P.CommandRequest(P.MAV_CMD_SET_MESSAGE_INTERVAL,
                                                     P.message_interval(msg_id, rate),
                                                     label=f"SET_MESSAGE_INTERVAL({msg_id})"), t)
        elif ev == "lost":
            self.log.append(f"link lost: no HEARTBEAT for {self.link.silence_s(t):.1f} s")
            self.offboard.on_link_lost(t)
            self.tracker.cancel_all("link lost")
            self.att_fc = None
            self._fold_last_sent = None
            if self.sync is not None:
                self.sync.on_link_lost()

    # --- setpoints ----------------------------------------------------------------------------------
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
        alpha = self.fold.alpha_rad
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
        fresh = self.setpoint_fresh(t)
        self.offboard.arm_blocker = self.arm_blocker()
        for cmd in self.offboard.update(t, self.link.up, self.link.vehicle, self.link.last_heartbeat_t,
                                        fresh, self.setpoint_age(t)):
            self.tracker.submit(cmd, t)
        return self._commands(t) + self._param_messages(t)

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
                targets = self.schedule.update(t, self.fold.alpha_rad, armed, s.originals())
                if targets is not None:
                    s.set_targets(targets)
            else:
                self.schedule.reset()
                s.restore_targets()
        out = [self._param_message(item) for item in s.poll(t)]
        if s.params["CA_ROTOR_COUNT"].failed and not self.fatal:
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
        return [self._param_message(item) for item in self.sync.poll(t)]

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
    def fold_tick(self, t: float) -> tuple[list, float, float]:
        """Advance the fold command and its estimate; returns (messages, alpha_est, alpha_rate_est)."""
        dt = 0.0 if self._fold_t is None else max(0.0, t - self._fold_t)
        self._fold_t = t
        out = []
        if self.fold_target is not None:
            if self.fold_limiter.value is None:          # start from where the arm is believed to be
                self.fold_limiter.reset(self.fold.alpha_rad, t)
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
        if dt > 0.0:
            self.fold.step(dt)
        return out, self.fold.alpha_rad, self.fold.alpha_rate_rad_s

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
        f = odometry_fc(pos, q, vel, omega, self.fold.alpha_rad, pose_cov, twist_cov)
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
            text = f"link {self.link.state}"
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
            fold_alpha_est_rad=f"{self.fold.alpha_rad:.4f}",
            px4_version=self.px4.text if self.px4 else self.version_state,
            usable_modes=" ".join(usable_modes(self.px4)) if self.px4 else "",
            flying_mode=self.mode or "", **self._schedule_status(),
            last_controls="" if self.last_controls is None else " ".join(f"{c:.4f}" for c in self.last_controls),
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
