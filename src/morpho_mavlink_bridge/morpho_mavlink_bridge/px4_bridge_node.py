"""ROS 2 node `px4_bridge`: the stack <-> PX4 over MAVLink 2 (pymavlink).

Thin shell over :class:`morpho_mavlink_bridge.core.BridgeCore`: declares and validates the
parameters, converts ROS messages at the edge, owns the timers and the pymavlink link, and
sends what the core returns. Protocol decisions (offboard sequence, ACKs, retries, link
loss, scaling) are all in the pure modules; see docs/px4_bridge.md.

Services (std_srvs/Trigger; they answer with PX4's COMMAND_ACK, or why nothing was sent):
``/morpho/px4/arm``, ``/morpho/px4/disarm``, ``/morpho/px4/offboard``, ``/morpho/px4/land``,
``/morpho/px4/kill`` (forced disarm, 21196: the motors stop, also in the air).
The response is deferred until PX4 has answered, without blocking the setpoint stream
(see :meth:`Px4BridgeNode._start_services`).

Compute on arrival: a thread blocks on the MAVLink link and handles each message as it
comes (an IMU sample is on /morpho/imu at once); a wrench (or attitude) setpoint is on the
wire as soon as it is received. One watchdog timer runs the offboard sequence, the fold
servo, ODOMETRY to EKF2, the heartbeat, the status and the services. The core is guarded
by one lock shared by the thread and the executor.
"""
from __future__ import annotations

import math
import os
import select
import socket
import sys
import threading
import time
from pathlib import Path

import yaml

from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import BatteryState, Imu, JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from morpho_model.config import ConfigError
from morpho_model.vehicle import load_vehicle
from morpho_msgs_py import convert
from morpho_msgs_py.node_params import ParameterError, declare, run_node
from morpho_msgs_py.qos import publisher, subscription
from morpho_msgs_py.status_pub import StatusPublisher

from . import protocol as P
from .core import (ATTITUDE_INPUT_MODES, FOLD_OUTPUTS, ODOMETRY_FRAMES, PREARM_CHECKS, BridgeConfig, BridgeCore,
                   budget_check, link_budget)
from .fold_schedule import GEOMETRY_SCHEDULES
from .param_sync import implausible
from .px4_info import MODE_CHOICES
from .mav import PeerLockedUdpin, mavutil

SERVICES = ("arm", "disarm", "offboard", "land", "kill")
PREARM_CHOICES = ("auto",) + PREARM_CHECKS


def declare_config(node: Node) -> tuple[BridgeConfig, str, str, dict]:
    """Declare every parameter; returns (config, fcu_url, vehicle_file, node-only settings)."""
    d = BridgeConfig()
    try:
        return _declare_config(node, d)
    except ParameterError:
        raise
    except ValueError as exc:                         # a combination BridgeConfig refuses
        raise ParameterError(node.get_name(), "(bridge parameters)", None, str(exc)) from None


def _declare_config(node: Node, d: BridgeConfig):
    fcu_url = declare(node, "fcu_url", "udpin:127.0.0.1:14540",
                      "link to PX4: udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or "
                      "serial:/dev/DEVICE:BAUD (PX4 SITL's offboard link sends to 14540)")
    try:
        url = P.parse_fcu_url(fcu_url)
    except ValueError as exc:
        raise ParameterError(node.get_name(), "fcu_url", fcu_url, str(exc)) from None
    vehicle_file = declare(node, "vehicle_file", "", "vehicle YAML ('' = the shipped MorphoCopter 4-2)")
    c = BridgeConfig(
        setpoint_mode=declare(node, "setpoint_mode", d.setpoint_mode,
                              "actuator_control: /morpho/wrench/setpoint -> SET_ACTUATOR_CONTROL_TARGET "
                              "(PX4 <= v1.13); attitude_rates / attitude: /morpho/attitude/setpoint -> "
                              "SET_ATTITUDE_TARGET (any PX4); rates_scheduled: body rates, with PX4's "
                              "MC_ROLLRATE_K / MC_PITCHRATE_K and CA_ROTOR* kept matched to the fold "
                              "(PX4 v1.14+); auto: actuator_control up to v1.13, rates_scheduled from "
                              "v1.14 (read from AUTOPILOT_VERSION)", choices=MODE_CHOICES),
        system_id=declare(node, "system_id", d.system_id, "our MAVLink system id", lo=1, hi=255),
        component_id=declare(node, "component_id", d.component_id,
                             "our MAVLink component id (191 = onboard computer)", lo=1, hi=255),
        target_system=declare(node, "target_system", d.target_system, "PX4's system id", lo=1, hi=255),
        target_component=declare(node, "target_component", d.target_component,
                                 "PX4's component id (1 = autopilot)", lo=1, hi=255),
        link_timeout_s=declare(node, "link_timeout_s", d.link_timeout_s,
                               "no vehicle HEARTBEAT for this long = link lost [s]", lo=1.1, hi=60.0),
        watchdog_rate_hz=declare(node, "watchdog_rate_hz", d.watchdog_rate_hz,
                                 "offboard sequence, setpoint-loss and command-retry checks [Hz] "
                                 "(setpoints themselves are forwarded on arrival)", lo=10.0, hi=500.0),
        fcu_clock_is_ros_time=_declare_stamps(node),
        setpoint_max_age_s=declare(node, "setpoint_max_age_s", d.setpoint_max_age_s,
                                   "older setpoints are stale and never forwarded [s]", lo=0.005, hi=0.4),
        setpoint_timeout_s=declare(node, "setpoint_timeout_s", d.setpoint_timeout_s,
                                   "in OFFBOARD without a setpoint this long -> LAND [s] (< COM_OF_LOSS_T)",
                                   lo=0.05, hi=0.95),
        pre_stream_s=declare(node, "pre_stream_s", d.pre_stream_s,
                             "stream setpoints this long before requesting OFFBOARD [s]", lo=1.0, hi=10.0),
        offboard_request_timeout_s=declare(node, "offboard_request_timeout_s", d.offboard_request_timeout_s,
                                           "an OFFBOARD request waits this long for the stream [s]",
                                           lo=1.5, hi=60.0),
        ack_timeout_s=declare(node, "ack_timeout_s", d.ack_timeout_s,
                              "resend a command without COMMAND_ACK after this long [s]", lo=0.05, hi=5.0),
        command_retries=declare(node, "command_retries", d.command_retries,
                                "resends of an unacknowledged or temporarily rejected command", lo=0, hi=10),
        auto_arm=declare(node, "auto_arm", d.auto_arm,
                         "simulation only (loopback fcu_url): enter OFFBOARD and arm once by itself"),
        odometry_rate_hz=declare(node, "odometry_rate_hz", d.odometry_rate_hz,
                                 "ODOMETRY (vision) rate to EKF2 [Hz]; PX4 recommends 30-50; 0 = do not "
                                 "forward the mocap (no /morpho/odometry subscription: a flight controller "
                                 "without EKF2, e.g. the simulated PX4)", lo=0.0, hi=100.0),
        odometry_frame=declare(node, "odometry_frame", d.odometry_frame,
                               "ODOMETRY frame_id: local_ned (mocap aligned with north) or local_frd",
                               choices=tuple(ODOMETRY_FRAMES)),
        odometry_max_age_s=declare(node, "odometry_max_age_s", d.odometry_max_age_s,
                                   "older odometry is not sent [s]", lo=0.005, hi=1.0),
        attitude_rate_hz=declare(node, "attitude_rate_hz", d.attitude_rate_hz,
                                 "requested ATTITUDE_QUATERNION rate [Hz]", lo=1.0, hi=1000.0),
        imu_rate_hz=declare(node, "imu_rate_hz", d.imu_rate_hz, "requested HIGHRES_IMU rate [Hz]",
                            lo=1.0, hi=1000.0),
        battery_rate_hz=declare(node, "battery_rate_hz", d.battery_rate_hz,
                                "requested BATTERY_STATUS rate [Hz]", lo=0.1, hi=50.0),
        attitude_max_age_s=declare(node, "attitude_max_age_s", d.attitude_max_age_s,
                                   "FC attitude older than this is not used [s]", lo=0.005, hi=1.0),
        fold_output=declare(node, "fold_output", d.fold_output,
                            "actuator_set: MAV_CMD_DO_SET_ACTUATOR (PX4 >= v1.13); servo_pwm: "
                            "MAV_CMD_DO_SET_SERVO (old firmware)", choices=FOLD_OUTPUTS),
        fold_actuator_set=declare(node, "fold_actuator_set", d.fold_actuator_set,
                                  "servo output function 'Peripheral via Actuator Set N' (N)", lo=1, hi=6),
        fold_servo_output=declare(node, "fold_servo_output", d.fold_servo_output,
                                  "the fold servo's output number: DO_SET_SERVO's (servo_pwm) and, with either "
                                  "fold_output, the servoN_raw of SERVO_OUTPUT_RAW (actuator[N-1] of "
                                  "ACTUATOR_OUTPUT_STATUS) the bridge reads PX4's servo output from", lo=1, hi=16),
        fold_output_port=declare(node, "fold_output_port", d.fold_output_port,
                                 "SERVO_OUTPUT_RAW port of that output (PX4: the actuator_outputs instance, 0 = "
                                 "its first output driver; ACTUATOR_OUTPUT_STATUS reports port 0 only)", lo=0, hi=1),
        fold_output_rate_hz=declare(node, "fold_output_rate_hz", d.fold_output_rate_hz,
                                    "requested SERVO_OUTPUT_RAW and ACTUATOR_OUTPUT_STATUS rate [Hz]: the "
                                    "fold estimate follows PX4's reported servo output", lo=2.0, hi=100.0),
        fold_output_timeout_s=declare(node, "fold_output_timeout_s", d.fold_output_timeout_s,
                                      "no servo output report from PX4 for this long: the fold estimate runs on "
                                      "the bridge's own command (fold_source command_model) [s]", lo=0.1, hi=5.0),
        fold_output_mismatch_rad=declare(node, "fold_output_mismatch_rad", d.fold_output_mismatch_rad,
                                         "PX4's reported servo output further than this (in alpha) from every "
                                         "fold command of the last fold_output_mismatch_s, for that long: "
                                         "status ERROR [rad]", lo=0.01, hi=1.0),
        fold_output_mismatch_s=declare(node, "fold_output_mismatch_s", d.fold_output_mismatch_s,
                                       "how long PX4's output may lag or differ from the command before it is a "
                                       "mismatch (covers the report period and link latency) [s]",
                                       lo=0.1, hi=5.0),
        fold_value_at_alpha_min=declare(node, "fold_value_at_alpha_min", d.fold_value_at_alpha_min,
                                        "actuator value at the alpha = 0 toggle", lo=-1.0, hi=1.0),
        fold_value_at_alpha_max=declare(node, "fold_value_at_alpha_max", d.fold_value_at_alpha_max,
                                        "actuator value at the other end of the servo range", lo=-1.0, hi=1.0),
        fold_pwm_at_alpha_min_us=declare(node, "fold_pwm_at_alpha_min_us", d.fold_pwm_at_alpha_min_us,
                                         "PWM at the alpha = 0 toggle [us]", lo=500.0, hi=2500.0),
        fold_pwm_at_alpha_max_us=declare(node, "fold_pwm_at_alpha_max_us", d.fold_pwm_at_alpha_max_us,
                                         "PWM at the other end of the servo range [us]", lo=500.0, hi=2500.0),
        fold_rate_limit_rad_s=declare(node, "fold_rate_limit_rad_s", d.fold_rate_limit_rad_s,
                                      "commanded alpha rate limit [rad/s]; 0 = the vehicle's fold rate",
                                      lo=0.0, hi=20.0),
        fold_refresh_s=declare(node, "fold_refresh_s", d.fold_refresh_s,
                               "resend an unchanged fold command after this long [s]", lo=0.05, hi=10.0),
        fold_initial_alpha_rad=declare(node, "fold_initial_alpha_rad", d.fold_initial_alpha_rad,
                                       "fold angle assumed at start (no encoder) [rad]", lo=0.0, hi=1.6),
        rates_kp_roll_pitch=declare(node, "rates_kp_roll_pitch", d.rates_kp_roll_pitch,
                                    "attitude_rates mode: roll/pitch P gain [1/s]", lo=0.1, hi=50.0),
        rates_kp_yaw=declare(node, "rates_kp_yaw", d.rates_kp_yaw, "attitude_rates mode: yaw P gain [1/s]",
                             lo=0.1, hi=50.0),
        rates_max_roll_pitch_rad_s=declare(node, "rates_max_roll_pitch_rad_s", d.rates_max_roll_pitch_rad_s,
                                           "attitude_rates mode: roll/pitch rate limit [rad/s]", lo=0.1, hi=20.0),
        rates_max_yaw_rad_s=declare(node, "rates_max_yaw_rad_s", d.rates_max_yaw_rad_s,
                                    "attitude_rates mode: yaw rate limit [rad/s]", lo=0.1, hi=20.0),
        invert_yaw_control=declare(node, "invert_yaw_control", d.invert_yaw_control,
                                   "actuator_control: negate the yaw control, for PX4's stock quad_x "
                                   "mixer (motors 1, 2 CCW) on the MorphoCopter's reversed spins"),
        geometry_schedule=declare(node, "geometry_schedule", d.geometry_schedule,
                                  "rates_scheduled: CA_ROTOR* follow the fold while disarmed and stay "
                                  "where the vehicle armed (prearm: PX4 v1.14/v1.15 apply them only "
                                  "disarmed), follow it in flight too (inflight: PX4 v1.16+ applies them "
                                  "armed), auto = by the PX4 version, or are left alone (off)",
                                  choices=GEOMETRY_SCHEDULES),
        schedule_hysteresis_rad=declare(node, "schedule_hysteresis_rad", d.schedule_hysteresis_rad,
                                        "rates_scheduled: reschedule when alpha moved this much [rad]",
                                        lo=0.0, hi=0.5),
        schedule_rate_hz=declare(node, "schedule_rate_hz", d.schedule_rate_hz,
                                 "rates_scheduled: at most this many new schedules per second [Hz]",
                                 lo=0.5, hi=50.0),
        k_factor_max=declare(node, "k_factor_max", d.k_factor_max,
                             "rates_scheduled: the gain factors stay within [1/this, this]", lo=1.0, hi=10.0),
        param_timeout_s=declare(node, "param_timeout_s", d.param_timeout_s,
                                "resend a PARAM_SET / PARAM_REQUEST_READ without PARAM_VALUE after this [s]",
                                lo=0.05, hi=5.0),
        param_retries=declare(node, "param_retries", d.param_retries,
                              "resends before a parameter counts as failed", lo=0, hi=20),
        prearm_checks=_declare_prearm(node, url),
        prearm_pos_tolerance_m=declare(node, "prearm_pos_tolerance_m", d.prearm_pos_tolerance_m,
                                       "pre-arm: PX4's LOCAL_POSITION_NED within this of the mocap sent [m]",
                                       lo=0.005, hi=1.0),
        prearm_yaw_tolerance_deg=declare(node, "prearm_yaw_tolerance_deg", d.prearm_yaw_tolerance_deg,
                                         "pre-arm: PX4's yaw within this of the mocap's (in the FC frame) [deg]",
                                         lo=0.5, hi=45.0),
        prearm_max_age_s=declare(node, "prearm_max_age_s", d.prearm_max_age_s,
                                 "pre-arm: PX4 telemetry and mocap older than this do not count [s]", lo=0.1, hi=10.0),
        prearm_telemetry_rate_hz=declare(node, "prearm_telemetry_rate_hz", d.prearm_telemetry_rate_hz,
                                         "requested ESTIMATOR_STATUS and LOCAL_POSITION_NED rate [Hz] (pre-arm "
                                         "checks; not requested with prearm_checks none or odometry_rate_hz 0)",
                                         lo=1.0, hi=50.0),
    )
    extra = dict(
        url=url,
        fold_rate_hz=declare(node, "fold_rate_hz", 50.0, "fold command / fold state rate [Hz]", lo=5.0, hi=200.0),
        status_rate_hz=declare(node, "status_rate_hz", 2.0, "/morpho/px4/status rate [Hz]", lo=0.2, hi=20.0),
        link_baud=declare(node, "link_baud", 0,
                          "the link's UART baud for the byte budget (8N1, each direction): the bridge "
                          "refuses to start (exit 2) when its streams need more than 80 % of it; 0 = from "
                          "fcu_url: a serial URL's baud, a network link (udp/tcp) is not limited. Set it for "
                          "a UART behind a network hop (telemetry radio, mavlink-router)", lo=0, hi=20_000_000),
        param_backup_file=declare(node, "param_backup_file", "",
                                  "rates_scheduled: where PX4's original parameters are kept while it holds "
                                  "scheduled ones, so a bridge restarted after a crash restores them "
                                  "('' = $ROS_HOME/morpho/px4_params_sys<target_system>.yaml)"),
    )
    if 0.0 < c.odometry_rate_hz < 5.0:
        raise ParameterError(node.get_name(), "odometry_rate_hz", c.odometry_rate_hz,
                             "must be 0 (off) or at least 5 Hz (EKF2 rejects slower vision data)")
    if c.auto_arm and not url.is_loopback:
        raise ParameterError(node.get_name(), "auto_arm", True,
                             f"automatic arming is for simulation only; fcu_url {fcu_url!r} is not a "
                             "loopback UDP/TCP link")
    if not c.setpoint_max_age_s < c.setpoint_timeout_s:
        raise ParameterError(node.get_name(), "setpoint_max_age_s", c.setpoint_max_age_s,
                             "must be below setpoint_timeout_s")
    if c.fold_value_at_alpha_min == c.fold_value_at_alpha_max:
        raise ParameterError(node.get_name(), "fold_value_at_alpha_max", c.fold_value_at_alpha_max,
                             "must differ from fold_value_at_alpha_min")
    if c.fold_pwm_at_alpha_min_us == c.fold_pwm_at_alpha_max_us:
        raise ParameterError(node.get_name(), "fold_pwm_at_alpha_max_us", c.fold_pwm_at_alpha_max_us,
                             "must differ from fold_pwm_at_alpha_min_us")
    return c, fcu_url, vehicle_file, extra


STAMP_SOURCES = ("auto", "fcu", "arrival")


def _declare_prearm(node: Node, url) -> str:
    """``prearm_checks``: auto = require on a link that is not loopback (a real PX4: every
    check, missing telemetry fails), available on loopback (a simulator: each check once its
    telemetry comes)."""
    choice = declare(node, "prearm_checks", "auto",
                     "the bridge's own pre-arm checks (EKF2 fusing vision, PX4's position and yaw vs the "
                     "mocap, the fold output as commanded): require = all, missing telemetry fails; "
                     "available = each once its telemetry came; none; auto = require unless fcu_url is a "
                     "loopback link (a simulator), then available", choices=PREARM_CHOICES)
    if choice == "auto":
        return "available" if url.is_loopback else "require"
    return choice


def _declare_stamps(node: Node) -> bool:
    """``imu_stamp``: whether the FCU's clock is the ROS clock (True: stamp by FCU time)."""
    choice = declare(node, "imu_stamp", "auto",
                     "IMU stamps and setpoint times: fcu = the flight controller's clock is the ROS "
                     "clock (a simulated PX4 on /clock, PX4 SITL in lockstep): samples keep their "
                     "measurement time and setpoints carry the sample they answer; arrival = a real "
                     "PX4 (boot-time clock): stamp on arrival; auto = fcu with use_sim_time, else arrival",
                     choices=STAMP_SOURCES)
    if choice == "auto":
        return bool(node.get_parameter("use_sim_time").value)
    return choice == "fcu"


class Px4BridgeNode(Node):
    def __init__(self, **node_options):
        super().__init__("px4_bridge", **node_options)
        cfg, self.fcu_url, vehicle_file, extra = declare_config(self)
        try:
            vehicle = load_vehicle(vehicle_file or None)
        except ConfigError as exc:
            raise ParameterError(self.get_name(), "vehicle_file", vehicle_file, str(exc)) from None
        try:
            self.core = BridgeCore(cfg, vehicle, self.now_s())
        except ValueError as exc:                     # a combination the core refuses
            raise ParameterError(self.get_name(), "(bridge parameters)", None, str(exc)) from None
        self.exit_code = 0
        self._check_link_budget(cfg, vehicle, extra)
        self._backup_path = Path(extra["param_backup_file"] or _default_backup(cfg.target_system))
        self._backup_written: dict | None = None
        backup = _read_backup(self._backup_path, self)
        if backup and self.core.sync is not None:
            self.core.sync.adopt_originals(backup)
            self._backup_written = backup
            self.get_logger().warn(f"{self._backup_path}: PX4's original parameters from an earlier run that "
                                   f"did not restore them ({len(backup)} values): restoring them")
        url = extra["url"]
        if url.kind == "udpin":
            _check_udp_port_free(self, url)
        try:
            if url.kind == "udpin":             # answers the autopilot only, not every UDP sender
                self.conn = PeerLockedUdpin(url.host, url.port, cfg.target_system, cfg.link_timeout_s,
                                            source_system=cfg.system_id, source_component=cfg.component_id)
            else:
                self.conn = mavutil.mavlink_connection(url.pymavlink_device, baud=url.baud or 115200,
                                                       source_system=cfg.system_id,
                                                       source_component=cfg.component_id,
                                                       autoreconnect=True)
        except ImportError as exc:
            raise ParameterError(self.get_name(), "fcu_url", self.fcu_url,
                                 f"serial links need pyserial ({exc})") from None
        except (OSError, ValueError) as exc:
            raise ParameterError(self.get_name(), "fcu_url", self.fcu_url, f"cannot open: {exc}") from None

        self.imu_pub = publisher(self, Imu, "/morpho/imu")
        self.battery_pub = publisher(self, BatteryState, "/morpho/battery")
        self.status_pub = StatusPublisher(self, "/morpho/px4/status")
        self.fold_pub = publisher(self, JointState, "/morpho/fold/state")
        # 'auto' takes both until AUTOPILOT_VERSION has chosen (the core ignores the other)
        self._setpoint_subs = {}
        if cfg.setpoint_mode in ("actuator_control", "auto"):
            self._setpoint_subs["wrench"] = subscription(self, WrenchStamped, "/morpho/wrench/setpoint", self.on_wrench)
        if cfg.setpoint_mode in ATTITUDE_INPUT_MODES + ("auto",):
            self._setpoint_subs["attitude"] = subscription(self, MultiDOFJointTrajectory, "/morpho/attitude/setpoint", self.on_attitude)
        subscription(self, JointState, "/morpho/fold/setpoint", self.on_fold)
        if cfg.odometry_rate_hz > 0.0:
            subscription(self, Odometry, "/morpho/odometry", self.on_odometry)

        # One watchdog timer runs every periodic task when due: every rclpy timer wake-up
        # costs a wait-set rebuild, so fewer timers cost less CPU.
        self._service_wait_s = (cfg.offboard_request_timeout_s
                                + (cfg.command_retries + 1) * cfg.ack_timeout_s + 2.0)
        self._start_services()
        self._periodic = [[1.0 / cfg.watchdog_rate_hz, 0.0, self.on_tick],
                          [1.0 / extra["fold_rate_hz"], 0.0, self.on_fold_tick],
                          [1.0 / cfg.odometry_rate_hz if cfg.odometry_rate_hz > 0.0 else math.inf, 0.0,
                           self.on_odometry_tick],
                          [1.0, 0.0, self.on_heartbeat],
                          [1.0 / extra["status_rate_hz"], 0.0, self.on_status],
                          [0.05, 0.0, self._poll_services]]
        fastest = max(cfg.watchdog_rate_hz, extra["fold_rate_hz"], cfg.odometry_rate_hz, 20.0)
        if cfg.odometry_rate_hz == 0.0:
            self.get_logger().info("odometry_rate_hz 0: the mocap is not forwarded to the flight controller")
        self.create_timer(1.0 / fastest, self.on_periodic)
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._reader = threading.Thread(target=self._receive_loop, name="mavlink_rx", daemon=True)
        self._reader.start()
        self.get_logger().info(f"px4_bridge: {self.fcu_url}, setpoint_mode={cfg.setpoint_mode}, "
                               f"sys/comp {cfg.system_id}/{cfg.component_id} -> "
                               f"{cfg.target_system}/{cfg.target_component}, "
                               f"stamps {'FCU clock' if cfg.fcu_clock_is_ros_time else 'on arrival'}")

    def _check_link_budget(self, cfg: BridgeConfig, vehicle, extra: dict) -> None:
        """The stream plan's bytes per second each way, printed; more than 80 % of a UART: exit 2."""
        url = extra["url"]
        baud = extra["link_baud"] or (url.baud if url.kind == "serial" else 0)
        rows = link_budget(cfg, vehicle, fold_rate_hz=extra["fold_rate_hz"])
        lines, refusal = budget_check(rows, baud)
        if refusal is not None:
            raise ParameterError(self.get_name(), "link_baud" if extra["link_baud"] else "fcu_url",
                                 extra["link_baud"] or self.fcu_url, refusal)
        link = f"UART {baud} baud" if baud else "network link"
        self.get_logger().info(f"link budget ({link}, setpoint_mode {cfg.setpoint_mode}; 'auto' counts the "
                               "heavier mode it may pick):\n  " + "\n  ".join(lines))

    # --- helpers -----------------------------------------------------------------------------
    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _send(self, msgs) -> None:
        for m in msgs:
            try:
                self.conn.mav.send(m)
            except OSError as exc:  # serial unplugged, TCP reset: pymavlink reconnects
                self.get_logger().warn(f"MAVLink send failed: {exc}", throttle_duration_sec=2.0)
                return

    def _flush_log(self) -> None:
        for line in self.core.log:
            self.get_logger().info(line)
        self.core.log.clear()
        for line in self.core.warnings:
            self.get_logger().warn(line)
        self.core.warnings.clear()
        for line in self.core.errors:
            self.get_logger().error(line)
        self.core.errors.clear()
        for st in self.core.px4_log:
            self._log_px4(st)
        self.core.px4_log.clear()
        for _, text in self.core.offboard.events:
            self.get_logger().info(text)
        self.core.offboard.events.clear()
        for text in getattr(self.conn, "events", ()):
            self.get_logger().info(text)
        if getattr(self.conn, "events", None):
            self.conn.events.clear()

    def _log_px4(self, st) -> None:
        """PX4's STATUSTEXT at its own level (one call site per severity: rclpy refuses a call
        site that logs at two). EMERGENCY, ALERT, CRITICAL are ROS's FATAL level."""
        text = f"PX4 [{P.severity_name(st.severity)}]: {st.text}" + ("" if st.complete else " [incomplete]")
        log = self.get_logger()
        if st.severity <= P.MAV_SEVERITY_CRITICAL:
            log.fatal(text)
        elif st.severity == P.MAV_SEVERITY_ERROR:
            log.error(text)
        elif st.severity == P.MAV_SEVERITY_WARNING:
            log.warn(text)
        elif st.severity <= P.MAV_SEVERITY_INFO:
            log.info(text)
        else:
            log.debug(text)

    # --- services: answered when PX4 has answered ------------------------------------------
    def _start_services(self) -> None:
        """std_srvs/Trigger services whose response is sent once the COMMAND_ACK is in.

        The services live on a helper node that no executor spins: the watchdog timer takes
        the requests (``service_take_request``, what the executor itself would do) and the
        response goes out from the protocol's completion callback via ``send_response``.
        So a pending arm/offboard request never blocks the setpoint stream, without an
        ``async`` rclpy callback (which would make the executor busy-poll).
        """
        self._srv_node = Node("px4_bridge_services", context=self.context)
        self._px4_services = {
            kind: self._srv_node.create_service(Trigger, f"/morpho/px4/{kind}", lambda req, resp: resp)
            for kind in SERVICES}
        self._open_requests: list = []

    def _poll_services(self) -> None:
        now = self.now_s()
        for kind, srv in self._px4_services.items():
            while True:
                try:
                    with srv.handle:
                        taken = srv.handle.service_take_request(srv.srv_type.Request)
                except Exception as exc:  # noqa: BLE001 - destroyed at shutdown
                    self.get_logger().warn(f"service {kind}: {exc!r}", throttle_duration_sec=5.0)
                    break
                if taken is None or taken[0] is None:
                    break
                header = taken[1]
                entry = {"srv": srv, "header": header, "kind": kind, "t": time.monotonic(), "sent": False}
                entry["req"] = self.core.request(kind, now, on_done=lambda r, e=entry: self._answer(e, r))
                self._open_requests.append(entry)
        for entry in list(self._open_requests):
            if not entry["sent"] and time.monotonic() - entry["t"] > self._service_wait_s:
                self._reply(entry, False, f"{entry['kind']}: no answer within {self._service_wait_s:.1f} s")
        self._open_requests = [e for e in self._open_requests if not e["sent"]]

    def _answer(self, entry: dict, req) -> None:
        self._reply(entry, req.success, req.message)

    def _reply(self, entry: dict, success: bool, message: str) -> None:
        if entry["sent"]:
            return
        entry["sent"] = True
        resp = Trigger.Response(success=bool(success), message=message)
        try:
            entry["srv"].send_response(resp, entry["header"])
        except Exception as exc:  # noqa: BLE001 - client gone
            self.get_logger().warn(f"service {entry['kind']}: reply failed: {exc!r}")
        # one call site per severity: rclpy refuses a call site that logs at two
        if success:
            self.get_logger().info(f"service {entry['kind']}: ok: {message}")
        else:
            self.get_logger().warn(f"service {entry['kind']}: FAILED: {message}")

    def on_shutdown(self) -> None:
        self._stop.set()
        self._reader.join(timeout=2.0)
        try:
            self._restore_params()
            self._srv_node.destroy_node()
        finally:
            self.conn.close()

    def _restore_params(self, wait_s: float = 2.0) -> None:
        """Exit: PX4's original parameters back (PARAM_SET until PARAM_VALUE confirms), then
        the backup file goes. Wall-clock bounded: the clock may be gone with /clock."""
        core = self.core
        if core.sync is None or core.backup() is None:
            return
        deadline = time.monotonic() + wait_s
        t0 = time.monotonic()
        t_core = self.now_s()
        while time.monotonic() < deadline and not core.restored():
            t = t_core + (time.monotonic() - t0)
            self._send(core.restore_now(t))
            m = self.conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.05)
            if m is not None:
                core.on_mavlink(t, m)
        if core.restored():
            _remove_backup(self._backup_path)
            print(f"[px4_bridge] exit: PX4's original parameters restored", file=sys.stderr, flush=True)
        else:
            print(f"[px4_bridge] exit: could NOT restore PX4's parameters within {wait_s:.0f} s "
                  f"({'; '.join(core.sync.out_of_sync()[:4])}); originals kept in {self._backup_path}",
                  file=sys.stderr, flush=True)

    # --- ROS inputs --------------------------------------------------------------------------
    def on_wrench(self, msg: WrenchStamped) -> None:
        try:
            stamp, thrust, torque = convert.wrench_from_msg(msg)
        except convert.NonFiniteMessage as exc:
            self.core.counts["rejected_setpoints"] += 1
            self.get_logger().warn(f"wrench setpoint rejected: {exc}", throttle_duration_sec=1.0)
            return
        with self.lock:
            stale = self.core.counts["stale_setpoints"]
            out = self.core.on_wrench(self.now_s(), stamp, thrust, torque)
            if out:
                self._send(out)
            stale = self.core.counts["stale_setpoints"] > stale
        if out is None and stale:          # (an implausible one is logged by the core)
            self.get_logger().warn("stale wrench setpoint dropped", throttle_duration_sec=1.0)

    def on_attitude(self, msg: MultiDOFJointTrajectory) -> None:
        try:
            sp = convert.attitude_setpoint_from_msg(msg)
        except convert.NonFiniteMessage as exc:
            self.core.counts["rejected_setpoints"] += 1
            self.get_logger().warn(f"attitude setpoint rejected: {exc}", throttle_duration_sec=1.0)
            return
        with self.lock:
            stale = self.core.counts["stale_setpoints"]
            out = self.core.on_attitude_setpoint(self.now_s(), sp.t, sp.R_des, sp.f_des_over_m_ned)
            if out:
                self._send(out)
            stale = self.core.counts["stale_setpoints"] > stale
        if out is None and stale:
            self.get_logger().warn("stale attitude setpoint dropped", throttle_duration_sec=1.0)

    def on_fold(self, msg: JointState) -> None:
        try:
            _, alpha, _ = convert.fold_from_msg(msg)
        except convert.NonFiniteMessage as exc:
            self.get_logger().warn(f"fold setpoint rejected: {exc}", throttle_duration_sec=1.0)
            return
        with self.lock:
            self.core.on_fold_setpoint(self.now_s(), alpha)

    def on_odometry(self, msg: Odometry) -> None:
        try:
            od = convert.odometry_from_msg(msg)
        except convert.NonFiniteMessage as exc:
            self.get_logger().warn(f"odometry rejected: {exc}", throttle_duration_sec=1.0)
            return
        with self.lock:
            self.core.on_odometry(self.now_s(), od.t, od.pos_ned, od.quat_xyzw, od.vel_ned, od.omega_frd,
                                  list(msg.pose.covariance), list(msg.twist.covariance))

    # --- MAVLink in: a thread that waits on the link -------------------------------------------
    def _receive_loop(self) -> None:
        """Block until the link has data, then handle all of it (under the lock)."""
        while not self._stop.is_set():
            fd = getattr(self.conn, "fd", None)
            if fd is None or fd < 0:                  # reconnecting (TCP, serial)
                self._stop.wait(0.05)
                continue
            try:
                ready, _, _ = select.select([fd], [], [], 0.2)
            except (OSError, ValueError):              # fd closed under us (shutdown, reconnect)
                self._stop.wait(0.05)
                continue
            if ready and not self._stop.is_set():
                with self.lock:
                    try:
                        self.on_receive()
                    except Exception:  # noqa: BLE001 - publishing after the context went down
                        if self.context.ok():
                            raise
                        return                                  # shutting down: nothing to report

    def on_receive(self) -> None:
        events = []
        t = self.now_s()
        before_clock = t <= 0.0       # use_sim_time before the first /clock: no time to stamp with
        for _ in range(400):
            try:
                m = self.conn.recv_msg()
            except Exception as exc:  # noqa: BLE001 - a broken frame must never kill the node
                self.core.counts["bad_mavlink"] += 1
                self.get_logger().warn(f"MAVLink receive error: {exc!r}", throttle_duration_sec=2.0)
                break
            if m is None:
                break
            if before_clock:          # dropped: a heartbeat stamped 0 looks seconds old at the first tick
                continue
            try:
                events.extend(self.core.on_mavlink(t, m))
            except Exception as exc:  # noqa: BLE001
                self.core.counts["bad_mavlink"] += 1
                self.get_logger().warn(f"MAVLink message {m.get_type()} not handled: {exc!r}",
                                       throttle_duration_sec=2.0)
        for kind, payload in events:
            if kind == "imu":
                q, w, a, stamp = payload
                self.imu_pub.publish(convert.imu_to_msg(stamp, q, w, a))
            elif kind == "battery":
                self.battery_pub.publish(battery_msg(t, payload))

    # --- the watchdog timer ----------------------------------------------------------------------
    def on_periodic(self) -> None:
        """Each periodic task whose time has come (average rates exact, jitter below one
        timer period)."""
        if not self.context.ok():                 # shutting down: the clock is gone
            return
        t = self.now_s()
        with self.lock:
            for task in self._periodic:
                period, due, fn = task
                if t >= due - 1e-3:            # a tick on time by the 50 Hz /clock, not a hair early
                    task[1] = t + period if t - due > period else due + period
                    try:
                        fn()
                    except Exception:  # noqa: BLE001 - publishing after the context went down
                        if self.context.ok():
                            raise
                        return

    def on_tick(self) -> None:
        self._send(self.core.tick(self.now_s()))
        if self.core.fatal and not self.exit_code:
            self._exit_bad_config(self.core.fatal)
        if self.core.mode is not None and len(self._setpoint_subs) == 2:
            # 'auto' has chosen: the other setpoint topic costs a deserialisation per message
            unused = "attitude" if self.core.mode == "actuator_control" else "wrench"
            self.destroy_subscription(self._setpoint_subs.pop(unused))
        backup = self.core.backup()
        if backup is not None and backup != self._backup_written:
            _write_backup(self._backup_path, backup, self.core.cfg.target_system)
            self._backup_written = backup
        elif backup is None and self._backup_written is not None and self.core.restored():
            _remove_backup(self._backup_path)
            self._backup_written = None

    def _exit_bad_config(self, why: str) -> None:
        """A configuration the connected PX4 refuses: one error, exit 2."""
        self.exit_code = 2
        self._flush_log()
        self.get_logger().error(f"px4_bridge: {why}")
        self.context.try_shutdown()

    def on_heartbeat(self) -> None:
        self._send([self.core.heartbeat()])

    def on_fold_tick(self) -> None:
        t = self.now_s()
        msgs, alpha, rate = self.core.fold_tick(t)
        self._send(msgs)
        self.fold_pub.publish(convert.fold_to_msg(t, alpha, rate, source=self.core.fold_source))

    def on_odometry_tick(self) -> None:
        self._send(self.core.odometry_tick(self.now_s()))

    def on_status(self) -> None:
        t = self.now_s()
        level, text, values = self.core.status(t)
        if isinstance(self.conn, PeerLockedUdpin):
            peer = self.conn.peer
            values.update(udp_peer="" if peer is None else f"{peer[0]}:{peer[1]}",
                          foreign_datagrams=self.conn.dropped)
        self._flush_log()
        self.status_pub.publish(t, level, text, values)


def _default_backup(system_id: int) -> str:
    home = os.environ.get("ROS_HOME") or os.path.join(os.path.expanduser("~"), ".ros")
    return os.path.join(home, "morpho", f"px4_params_sys{int(system_id)}.yaml")


def _read_backup(path: Path, node: Node) -> dict | None:
    if not path.exists():
        return None
    try:
        data = yaml.safe_load(path.read_text())
        params = {str(k): float(v) for k, v in data["params"].items()}
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ParameterError(node.get_name(), "param_backup_file", str(path),
                             f"unreadable ({exc}); fix or delete it after checking PX4's parameters") from None
    if not all(math.isfinite(v) for v in params.values()):
        raise ParameterError(node.get_name(), "param_backup_file", str(path), "holds a non-finite value")
    return params


def _write_backup(path: Path, params: dict, system_id: int) -> None:
    params = {k: float(v) for k, v in params.items() if implausible(k, v) is None}   # never a NaN "original"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text("# PX4's original parameters, written by px4_bridge while PX4 holds scheduled values;\n"
                   "# a bridge that starts and finds this file restores them, then deletes it.\n"
                   + yaml.safe_dump({"target_system": int(system_id), "params": dict(params)}, sort_keys=True))
    os.replace(tmp, path)


def _remove_backup(path: Path) -> None:
    try:
        path.unlink()
    except FileNotFoundError:
        pass


def _check_udp_port_free(node: Node, url) -> None:
    """pymavlink binds udpin ports with SO_REUSEADDR, so a second bridge (or a stale one) on the
    same port would silently share it and receive nothing; probe without it first."""
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.bind((url.host, url.port))
    except OSError as exc:
        raise ParameterError(node.get_name(), "fcu_url", url.pymavlink_device,
                             f"cannot listen on UDP {url.host}:{url.port}: {exc.strerror} "
                             "(another px4_bridge or MAVLink program is using it?)") from None
    finally:
        probe.close()


def battery_msg(t: float, f: dict) -> BatteryState:
    msg = BatteryState()
    msg.header.stamp = convert.sec_to_stamp(t)
    msg.voltage = float(f["voltage"])
    msg.current = float(f["current"])
    msg.percentage = float(f["percentage"])
    msg.temperature = float(f["temperature"])
    msg.charge = float(f["charge"])
    msg.capacity = float("nan")
    msg.design_capacity = float("nan")
    msg.cell_voltage = [float(v) for v in f["cell_voltage"]]
    msg.power_supply_status = BatteryState.POWER_SUPPLY_STATUS_DISCHARGING
    msg.power_supply_technology = BatteryState.POWER_SUPPLY_TECHNOLOGY_LIPO
    msg.present = True
    return msg


def main(args=None) -> int:
    return run_node(Px4BridgeNode, args)


if __name__ == "__main__":
    sys.exit(main())
