"""ROS 2 node `sim`: the simulated PX4 on UDP (like PX4 SITL) plus the mocap and the clock.

Thin shell over :class:`morpho_sim.px4_sitl.Px4Sitl` (simulated PX4 flying the plant) and
:class:`morpho_sim.sensors.Mocap`:

* MAVLink 2 on UDP: listens on ``listen_port`` (14580), sends to ``remote_port`` (14540),
  like PX4 SITL's offboard link -- ``px4_bridge`` with ``fcu_url udpin:127.0.0.1:14540``
  talks to it unchanged;
* ``link`` ``serial:BAUD`` (default ``udp``): the same UDP socket behind a UART model on
  simulated time (:class:`morpho_sim.mavlink_link.SerialMavlinkLink`, docs/serial-link.md):
  the wire's byte budget and serialization latency both ways, PX4's stream-rate scaling,
  transmit-buffer drops; the link load is in the figures (``stats_file``, ``link``);
* ``strict_px4`` (default false): the strict simulated PX4 (``SitlConfig.strict``,
  docs/strict-px4.md) -- EKF2 from the bridge's vision ODOMETRY, PX4's arming checks, outputs
  disarmed unless armed/prearmed, PX4 v1.15's failsafe modes, the Onboard-mode streams;
* ``/mocap/pose`` (geometry_msgs/PoseStamped) at ``mocap_rate_hz`` with noise, latency and
  dropouts, in the convention a mocap driver would use (``mocap_convention``: ENU z-up by
  default, NED, Y-up); the rigid body is on the lower arm with the flight controller;
* ``mocap_upper_arm_topic`` (default '' = off): a second rigid body on the upper arm, from the
  plant's true upper-arm pose (R_body Rz(-alpha/2), origin at the pivot; defined aligned with
  the body at alpha = 0 like the main one), with the same noise, latency, dropout and fault
  model as the main body (its own random draws) -- what the state estimator measures the
  fold from;
* ``/clock``: the simulated time, at ``clock_rate_hz`` (only the nodes' watchdog timers run
  on it; the control loops take their time from the samples' stamps). ``/mocap/pose`` is
  stamped in simulated time, so every other node runs with ``use_sim_time:=true``.
* ``clock`` 'wall' instead (rehearsing the bench path, ``morpho run --bench``, whose nodes run
  on the wall clock and stamp on arrival): the simulation runs free at real time (speed 1,
  no lockstep), ``/mocap/pose`` and the status are stamped with the ROS system clock (the
  pose with its capture time: now minus its latency) and no ``/clock`` is published.
  MAVLink time fields stay PX4's boot time (seconds since the node started), as on a real FC.
* lockstep with the stack (:mod:`morpho_sim.lockstep`, like PX4 SITL with Gazebo): once
  the stack answers samples (setpoints carrying the sample's time; px4_bridge does so with
  ``imu_stamp`` fcu, the default under use_sim_time), physics advances only after the
  answer to the previous sample is in, or after ``lockstep_timeout_s`` of wall time
  (counted). ``speed`` is an upper bound: simulated seconds per wall second. A slow or
  busy machine slows simulated time instead of starving the controllers; it never skips
  physics. The real-time factor achieved is logged and reported.
* ``/morpho/sim/status`` (diagnostic_msgs/DiagnosticArray, 2 Hz and at once on a crash):
  simulated time, real-time factor, lockstep state and timeouts, a crash with its cause
  and time. ``stats_file``: the same figures plus the stack's latencies, written as JSON
  when the node stops.

Fault injection (:mod:`morpho_sim.faults`): ``fault_file`` (a fault file; ``morpho run``
writes ``<run>/faults.yaml`` from its ``--fault``/``--fault-file`` options) and ``faults``
(specs separated by ';') are injected into the mocap, the plant and the UDP link, on the
fault clock (``fault_clock``: 'armed' = seconds since the first arming, 'mission' = since the
trajectory generator's start, read from /morpho/trajectory/status, 'sim' = simulated time). Fault starts and ends, touchdowns (with their speed) and a crash are logged.
"""
from __future__ import annotations

import json
import math
import select
import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from morpho_model.frames import R_to_quat_xyzw, rot_z
from morpho_model.config import ConfigError
from morpho_model.vehicle import load_vehicle
from morpho_msgs_py import convert, frames
from morpho_msgs_py.diagnostics import mission_epoch, status_values
from morpho_msgs_py.node_params import ParameterError, declare, run_node
from morpho_msgs_py.qos import publisher, qos_for, subscription
from morpho_msgs_py.status_pub import StatusPublisher

from .absurd import ROS_INPUTS, Injector
from .faults import FaultInjector, FaultSchedule, load_fault_file, parse_fault_spec
from .lockstep import Lockstep, Pace
from .mavlink_link import SerialMavlinkLink, UdpMavlinkLink, mavlink2
from .px4_params import FLOAT32_MAX
from .px4_sitl import FAULT_CLOCKS, LOSS_ACTIONS, PX4_VERSIONS, Px4Sitl, SitlConfig
from .sensors import Mocap
from .uart_link import LINK_HELP, MAVLINK2_NON_PAYLOAD_BYTES, UartLink, parse_link_spec

CLOCK_MODES = ("sim", "wall")


#: the fuzz flight's ROS inputs besides the mocap: the topic the sim node injects on and its type
ABSURD_TOPICS = {"odometry": ("/morpho/odometry", Odometry), "imu": ("/morpho/imu", Imu),
                 "fold_state": ("/morpho/fold/state", JointState),
                 "trajectory_setpoint": ("/morpho/trajectory/setpoint", MultiDOFJointTrajectory),
                 "attitude_setpoint": ("/morpho/attitude/setpoint", MultiDOFJointTrajectory)}


def parse_param_overrides(text: str) -> tuple:
    """'NAME=VALUE; NAME=VALUE' -> ((NAME, float), ...); '' -> ()."""
    out = []
    for part in (p.strip() for p in text.split(";")):
        if not part:
            continue
        name, sep, value = part.partition("=")
        name = name.strip()
        try:
            v = float(value)
        except ValueError:
            v = math.nan
        if not sep or not name or not math.isfinite(v):
            raise ValueError(f"{part!r} is not NAME=NUMBER")
        if abs(v) > FLOAT32_MAX:              # PX4 stores float32 / int32: it could not hold it
            raise ValueError(f"{part!r}: {v:g} is beyond what a PX4 parameter can hold (float32)")
        out.append((name, v))
    return tuple(out)


class SimNode(Node):
    def __init__(self):
        super().__init__("sim")
        if self.get_parameter("use_sim_time").value:
            raise ParameterError(self.get_name(), "use_sim_time", True,
                                 "the simulator is the clock source (/clock); it runs on the wall clock")
        d = SitlConfig()
        vehicle_file = declare(self, "vehicle_file", "", "vehicle YAML ('' = the shipped MorphoCopter 4-2)")
        try:
            vehicle = load_vehicle(vehicle_file or None)
        except ConfigError as exc:
            raise ParameterError(self.get_name(), "vehicle_file", vehicle_file, str(exc)) from None
        host = declare(self, "host", "127.0.0.1", "address the simulated PX4 binds and sends to")
        listen_port = declare(self, "listen_port", 14580, "UDP port PX4 listens on (SITL: 14580)", lo=1, hi=65535)
        remote_port = declare(self, "remote_port", 14540, "UDP port PX4 sends to (SITL: 14540)", lo=1, hi=65535)
        self.speed = declare(self, "speed", 1.0, "simulated seconds per wall-clock second", lo=0.05, hi=20.0)
        seed = declare(self, "seed", 0, "random seed of the sensors", lo=0, hi=2**31 - 1)
        link_text = declare(self, "link", "udp", "the MAVLink link between PX4 and the companion: " + LINK_HELP)
        try:
            self.link_spec = parse_link_spec(link_text)
        except ValueError as exc:
            raise ParameterError(self.get_name(), "link", link_text, str(exc)) from None
        strict = declare(self, "strict_px4", d.strict,
                         "the strict simulated PX4 (docs/strict-px4.md): EKF2 from the bridge's vision "
                         "ODOMETRY (no position before it), PX4's arming checks and STATUSTEXTs, outputs "
                         "disarmed unless armed/prearmed, PX4's failsafe modes, Onboard-mode streams; "
                         "needs px4_version 1.14-1.16")
        px4_params_text = declare(self, "px4_params", "",
                                  "PX4 parameters set after px4_params_file, 'NAME=VALUE; ...' (e.g. the bench "
                                  "set-up 'COM_PREARM_MODE=2; PWM_AUX_DIS1=1000'); '' = none")
        try:
            overrides = parse_param_overrides(px4_params_text)
        except ValueError as exc:
            raise ParameterError(self.get_name(), "px4_params", px4_params_text, str(exc)) from None
        try:
            cfg = SitlConfig(
                strict=strict, param_overrides=overrides,
                system_id=declare(self, "system_id", d.system_id, "PX4's MAVLink system id", lo=1, hi=255),
                component_id=declare(self, "component_id", d.component_id, "PX4's component id", lo=1, hi=255),
                px4_version=declare(self, "px4_version", d.px4_version,
                                    "1.13: legacy mixer, SET_ACTUATOR_CONTROL_TARGET and DO_SET_SERVO honoured; "
                                    "1.14, 1.15: PX4's rate controller and control allocator (CA_* parameters), "
                                    "both commands gone (as in PX4); they differ in the version they report; "
                                    "1.16: as 1.15, CA_* also applied while armed",
                                    choices=PX4_VERSIONS),
                ca_apply_armed=declare(self, "ca_apply_armed", d.ca_apply_armed,
                                       "1.14/1.15: apply CA_* geometry changes while armed (a modified PX4; "
                                       "stock PX4 keeps them pending until disarm)"),
                airframe_file=declare(self, "px4_params_file", d.airframe_file,
                                      "1.14/1.15: QGroundControl .params file PX4 starts from "
                                      "('' = config/px4/morphocopter_4_2.params)"),
                com_of_loss_t_s=declare(self, "com_of_loss_t_s", d.com_of_loss_t_s,
                                        "COM_OF_LOSS_T: offboard signal timeout [s]", lo=0.1, hi=60.0),
                offboard_loss_action=declare(self, "offboard_loss_action", d.offboard_loss_action,
                                             "after offboard loss: land or hold", choices=LOSS_ACTIONS),
                disarm_land_s=declare(self, "disarm_land_s", d.disarm_land_s,
                                      "COM_DISARM_LAND: auto-disarm after landing [s]", lo=0.1, hi=60.0),
                disarm_preflight_s=declare(self, "disarm_preflight_s", d.disarm_preflight_s,
                                           "COM_DISARM_PRFLT: auto-disarm without takeoff [s]", lo=0.5, hi=600.0),
                land_speed_mps=declare(self, "land_speed_mps", d.land_speed_mps,
                                       "MPC_LAND_SPEED [m/s]", lo=0.1, hi=3.0),
                attitude_rate_hz=declare(self, "attitude_rate_hz", d.attitude_rate_hz,
                                         "default ATTITUDE_QUATERNION rate [Hz]", lo=1.0, hi=250.0),
                imu_rate_hz=declare(self, "imu_rate_hz", d.imu_rate_hz, "default HIGHRES_IMU rate [Hz]",
                                    lo=1.0, hi=250.0),
                battery_rate_hz=declare(self, "battery_rate_hz", d.battery_rate_hz,
                                        "default BATTERY_STATUS rate [Hz]", lo=0.1, hi=50.0),
                sensor_noise=declare(self, "sensor_noise", d.sensor_noise, "IMU and mocap noise on/off"),
                fold_actuator_set=declare(self, "fold_actuator_set", d.fold_actuator_set,
                                          "actuator set slot wired to the fold servo", lo=1, hi=6),
                fold_servo_output=declare(self, "fold_servo_output", d.fold_servo_output,
                                          "DO_SET_SERVO output wired to the fold servo", lo=1, hi=16),
                fold_value_at_alpha_min=declare(self, "fold_value_at_alpha_min", d.fold_value_at_alpha_min,
                                                "servo: actuator value at alpha = 0", lo=-1.0, hi=1.0),
                fold_value_at_alpha_max=declare(self, "fold_value_at_alpha_max", d.fold_value_at_alpha_max,
                                                "servo: actuator value at the end of its range", lo=-1.0, hi=1.0),
                fold_pwm_at_alpha_min_us=declare(self, "fold_pwm_at_alpha_min_us", d.fold_pwm_at_alpha_min_us,
                                                 "servo: PWM at alpha = 0 [us]", lo=500.0, hi=2500.0),
                fold_pwm_at_alpha_max_us=declare(self, "fold_pwm_at_alpha_max_us", d.fold_pwm_at_alpha_max_us,
                                                 "servo: PWM at the end of its range [us]", lo=500.0, hi=2500.0),
                initial_pos_ned=tuple(declare(self, "initial_pos_ned", list(d.initial_pos_ned),
                                              "start position (N, E, D) [m]; D = 0 on the ground")),
                initial_yaw_rad=declare(self, "initial_yaw_rad", d.initial_yaw_rad, "start heading [rad]",
                                        lo=-math.pi, hi=math.pi),
                initial_alpha_rad=declare(self, "initial_alpha_rad", d.initial_alpha_rad,
                                          "start fold angle [rad]", lo=0.0, hi=math.pi / 2),
                fault_clock=declare(self, "fault_clock", d.fault_clock,
                                    "fault time 0: the first arming (armed), the trajectory generator's start "
                                    "(mission, from /morpho/trajectory/status) or the simulator's start (sim)",
                                    choices=FAULT_CLOCKS),
                servo_output_telemetry=declare(self, "servo_output_telemetry", d.servo_output_telemetry,
                                               "PX4 streams SERVO_OUTPUT_RAW / ACTUATOR_OUTPUT_STATUS (what it "
                                               "drives the fold servo's output with); false = a PX4 without them"),
            )
        except ParameterError:
            raise
        except ValueError as exc:                     # a combination SitlConfig refuses
            if strict and self.get_parameter("px4_version").value == "1.13":
                raise ParameterError(self.get_name(), "strict_px4", True, str(exc)) from None
            if str(exc).startswith("param_overrides"):
                raise ParameterError(self.get_name(), "px4_params", px4_params_text, str(exc)) from None
            raise ParameterError(self.get_name(), "(sim parameters)", None, str(exc)) from None
        if len(cfg.initial_pos_ned) != 3 or cfg.initial_pos_ned[2] > 0.0:
            raise ParameterError(self.get_name(), "initial_pos_ned", list(cfg.initial_pos_ned),
                                 "needs three numbers with D <= 0 (the ground is at D = 0)")
        self.convention = declare(self, "mocap_convention", "enu",
                                  "/mocap/pose convention: enu (z up), ned, or yup", choices=frames.CONVENTIONS)
        self.mocap_frame = declare(self, "mocap_frame_id", "mocap", "header.frame_id of /mocap/pose")
        mocap_topic = declare(self, "mocap_topic", "/mocap/pose", "topic of the mocap pose")
        upper_topic = declare(self, "mocap_upper_arm_topic", "",
                              "topic of a second rigid body on the upper arm, for the fold measured by the "
                              "estimator ('' = none)")
        mocap_model = dict(
            rate_hz=declare(self, "mocap_rate_hz", 120.0, "mocap rate [Hz]", lo=10.0, hi=500.0),
            pos_noise_m=declare(self, "mocap_pos_noise_m", 0.0005, "mocap position noise, 1 sigma [m]", lo=0.0, hi=0.1),
            att_noise_rad=declare(self, "mocap_att_noise_rad", math.radians(0.1), "mocap attitude noise [rad]",
                                  lo=0.0, hi=0.2),
            latency_s=declare(self, "mocap_latency_s", 0.01, "mocap latency [s]", lo=0.0, hi=0.5),
            dropout_prob=declare(self, "mocap_dropout_prob", 0.005, "probability a dropout starts, per sample",
                                 lo=0.0, hi=1.0),
            dropout_mean_s=declare(self, "mocap_dropout_mean_s", 0.05, "mean dropout length [s]", lo=0.0, hi=5.0),
            noise=cfg.sensor_noise)
        self.mocap = Mocap(**mocap_model, seed=seed + 2)
        # the upper arm: the same model, its own draws (seed + 4: +3 is the fault injector's)
        self.mocap_upper = Mocap(**mocap_model, seed=seed + 4) if upper_topic else None
        if upper_topic and upper_topic == mocap_topic:
            raise ParameterError(self.get_name(), "mocap_upper_arm_topic", upper_topic,
                                 "must differ from mocap_topic (one body per topic)")
        self.faults = self._declare_faults(seed)
        self.mocap.faults = self.faults
        if self.mocap_upper is not None:
            self.mocap_upper.faults = self.faults
        self.max_lag_s = declare(self, "max_lag_s", 0.1, "simulated time may fall behind its pace by this much "
                                 "(wall) before the simulation slows down instead of catching up [s]",
                                 lo=0.01, hi=5.0)
        self.clock_period_s = 1.0 / declare(self, "clock_rate_hz", 50.0, "/clock rate in simulated time [Hz] "
                                            "(the nodes' watchdog timers run on it)", lo=10.0, hi=1000.0)
        self.clock_mode = declare(self, "clock", "sim", "sim: publish /clock, lockstep, stamps in simulated time; "
                                  "wall: free-running at real time, stamps from the system clock, no /clock "
                                  "(the bench path)", choices=CLOCK_MODES)
        use_lockstep = declare(self, "lockstep", True, "step physics only once the stack answered the previous "
                               "sample (bounded by lockstep_timeout_s)")
        if self.clock_mode == "wall":
            if use_lockstep or self.speed != 1.0:
                self.get_logger().info("clock wall: running at real time (speed 1), lockstep off")
            use_lockstep = False                       # the bench stack stamps on arrival: nothing to match
            self.speed = 1.0
        self.lockstep = Lockstep(declare(self, "lockstep_timeout_s", 1.0, "longest wall-clock wait for the "
                                         "stack's answer before stepping anyway (counted) [s]", lo=0.01, hi=10.0))
        self.lockstep_on = use_lockstep
        self.stats_file = declare(self, "stats_file", "", "write the run's figures (real-time factor, lockstep, "
                                  "latencies) as JSON here when the node stops ('' = no file)")

        try:
            self.sitl = Px4Sitl(vehicle, cfg, seed=seed, faults=self.faults)
        except (FileNotFoundError, ValueError) as exc:    # the airframe .params file, or px4_params
            if str(exc).startswith("param_overrides"):
                raise ParameterError(self.get_name(), "px4_params", px4_params_text, str(exc)) from None
            raise ParameterError(self.get_name(), "px4_params_file", cfg.airframe_file, str(exc)) from None
        impair = None
        if any(f.kind in ("mavlink_loss", "mavlink_cut") for f in self.faults.schedule):
            impair = lambda direction: self.faults.drop_packet(self.sitl.t, direction)  # noqa: E731
        try:
            self.link = UdpMavlinkLink((host, listen_port), (host, remote_port), cfg.system_id, cfg.component_id,
                                       impair=impair)
        except OSError as exc:
            raise ParameterError(self.get_name(), "listen_port", listen_port, f"cannot bind UDP: {exc}") from None
        self.serial = None
        if self.link_spec.kind == "serial":
            sizes = {i: c.unpacker.size + MAVLINK2_NON_PAYLOAD_BYTES for i, c in mavlink2.mavlink_map.items()}
            self.serial = SerialMavlinkLink(self.link, UartLink(self.link_spec, sizes,
                                                                (mavlink2.MAVLINK_MSG_ID_HEARTBEAT,)))
        self.clock_pub = (publisher(self, Clock, "/clock")
                          if self.clock_mode == "sim" else None)
        self.pose_pub = self.create_publisher(PoseStamped, mocap_topic, qos_for("/mocap/pose"))
        self.upper_pub = (self.create_publisher(PoseStamped, upper_topic, qos_for("/mocap/pose"))
                          if self.mocap_upper is not None else None)
        self.status_pub = StatusPublisher(self, "/morpho/sim/status")
        # the fuzz flight (absurd_input faults on ROS inputs): a publisher per input in the schedule,
        # and the true position at 50 Hz of simulated time for the stats file (its yardstick)
        self._absurd = Injector(ROS_INPUTS)
        self._absurd_pubs = {}
        self._truth: list | None = [] if any(f.kind == "absurd_input" for f in self.faults.schedule) else None
        self._next_truth_t = 0.0
        for f in self.faults.schedule:
            if f.kind == "absurd_input" and f.param("input") in ROS_INPUTS and f.param("input") not in self._absurd_pubs:
                topic = mocap_topic if f.param("input") == "mocap" else ABSURD_TOPICS[f.param("input")][0]
                msg_type = PoseStamped if f.param("input") == "mocap" else ABSURD_TOPICS[f.param("input")][1]
                self._absurd_pubs[f.param("input")] = self.create_publisher(msg_type, topic, qos_for(topic))
        if cfg.fault_clock == "mission":
            subscription(self, DiagnosticArray, "/morpho/trajectory/status", self.on_trajectory_status)
        self.pace = Pace(self.speed, self.max_lag_s, time.monotonic())
        self._next_clock_t = 0.0
        self._n_events = 0
        self._crash: tuple[float, str] | None = None
        self._armed_at: tuple[float, float] | None = None      # (wall, sim) at the first arming
        link_text = "UDP" if self.serial is None else f"{self.link_spec.text} (UART model) over UDP"
        self.get_logger().info(f"simulated PX4 {cfg.px4_version}{' (strict)' if cfg.strict else ''}: {link_text} {host}:{listen_port} -> {remote_port}, "
                               f"speed {self.speed} (upper bound), lockstep {'on' if use_lockstep else 'off'}, "
                               f"mocap {mocap_topic} ({self.convention}), clock {self.clock_mode}")

    def _declare_faults(self, seed: int) -> FaultInjector:
        fault_file = declare(self, "fault_file", "", "fault file to inject ('' = none; see morpho_sim.faults)")
        specs = declare(self, "faults", "", "fault specs separated by ';', e.g. 'mocap_dropout@5:1.5; "
                        "motor_loss@6,motor=0,loss=0.3' ('' = none)")
        faults = []
        try:
            if fault_file:
                faults.extend(load_fault_file(fault_file).faults)
            for i, spec in enumerate(x for x in specs.split(";") if x.strip()):
                faults.append(parse_fault_spec(spec, "<parameter faults>", f"faults[{i}]"))
        except ConfigError as exc:
            raise ParameterError(self.get_name(), "fault_file" if fault_file and "faults[" not in exc.field
                                 else "faults", fault_file or specs, str(exc)) from None
        schedule = FaultSchedule(tuple(faults)).without("node_kill")     # node kills are the runner's
        for f in schedule:
            self.get_logger().info(f"fault scheduled: {f.spec}")
        return FaultInjector(schedule, seed=seed + 3, epoch_s=None)

    # --- the simulation loop (no executor timers: it waits on the MAVLink socket) ----------
    def run(self, executor) -> None:
        """Step, publish, wait for the stack's answer (lockstep) or the pace, repeat."""
        sitl, lock, pace = self.sitl, self.lockstep, self.pace
        next_housekeeping = 0.0
        while rclpy.ok(context=self.context):
            self._receive()
            now = time.monotonic()
            if self.lockstep_on and lock.blocked(now):
                wait = lock.deadline() - now
            else:
                wait = pace.due(sitl.t + sitl.dt) - now
            if now >= next_housekeeping:
                next_housekeeping = now + 0.5
                self._housekeeping(executor, now)
            if wait > 0.0:
                select.select([self.link.sock], [], [], min(wait, 0.05))
                continue
            self._step()

    def _receive(self) -> None:
        if self.serial is not None:
            self._receive_serial()
            return
        sitl, lock = self.sitl, self.lockstep
        msgs = self.link.receive()
        if not msgs:
            return
        wall = time.monotonic()
        for msg in msgs:
            before = sitl.counts["setpoints"]
            sitl.handle(msg)
            if sitl.counts["setpoints"] == before:        # not an accepted setpoint
                continue
            mtype = msg.get_type()
            if mtype == "SET_ACTUATOR_CONTROL_TARGET":
                lock.answered("imu", msg.time_usec, wall)
            elif mtype == "SET_ATTITUDE_TARGET":
                lock.answered("mocap", msg.time_boot_ms, wall)

    def _receive_serial(self) -> None:
        """``link`` serial: answers count for the lockstep when they arrive (the stack has
        computed them), PX4 handles them once the UART has delivered them; its replies go
        back through the UART at once."""
        sitl, lock, link = self.sitl, self.lockstep, self.serial
        msgs = link.receive(sitl.t)
        if msgs:
            wall = time.monotonic()
            for msg in msgs:
                mtype = msg.get_type()
                if mtype == "SET_ACTUATOR_CONTROL_TARGET":
                    lock.answered("imu", msg.time_usec, wall)
                elif mtype == "SET_ATTITUDE_TARGET":
                    lock.answered("mocap", msg.time_boot_ms, wall)
        for msg in link.deliver(sitl.t):
            sitl.handle(msg)
        replies = sitl.drain()
        if replies:
            link.offer(sitl.t, replies, streams=False)
        self._release_serial()

    def _release_serial(self) -> None:
        """Send what the UART delivers before the next step; the IMU samples among it are
        the ones the lockstep now waits for."""
        released = self.serial.release(self.sitl.t + self.sitl.dt)
        if released:
            wall = time.monotonic()
            for msg, _ in released:
                if msg.get_msgId() == mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU:
                    self.lockstep.sent("imu", msg.time_usec, wall)

    def _step(self) -> None:
        sitl, pl = self.sitl, self.sitl.plant
        sitl.step(1)
        if self.mocap.due(sitl.t):
            self.mocap.measure(sitl.t, pl.pivot_pos_ned, pl.R_fc)
        upper = self.mocap_upper
        if upper is not None and upper.due(sitl.t):
            upper.measure(sitl.t, pl.pivot_pos_ned, R_upper_arm(pl.R, pl.fold.alpha_rad))
        if self.clock_pub is not None and sitl.t + 1e-9 >= self._next_clock_t:
            self.clock_pub.publish(Clock(clock=convert.sec_to_stamp(sitl.t)))   # the clock first: nodes
            self._next_clock_t = max(self._next_clock_t + self.clock_period_s, sitl.t)  # then see the samples' time
        for s in self.mocap.poll(sitl.t):
            pos = frames.position_from_ned(s.pos_ned, self.convention)
            q = frames.quat_from_ned_frd(s.quat_xyzw, self.convention)
            stamp = s.stamp_s if self.clock_pub is not None else self.wall_now() - (sitl.t - s.stamp_s)
            self.pose_pub.publish(convert.pose_to_msg(stamp, pos, q, self.mocap_frame))
            self.lockstep.sent("mocap", int(round(s.stamp_s * 1e3)), time.monotonic())
        if upper is not None:                     # not a lockstep sample: the loops do not answer it
            for s in upper.poll(sitl.t):
                stamp = s.stamp_s if self.clock_pub is not None else self.wall_now() - (sitl.t - s.stamp_s)
                self.upper_pub.publish(convert.pose_to_msg(
                    stamp, frames.position_from_ned(s.pos_ned, self.convention),
                    frames.quat_from_ned_frd(s.quat_xyzw, self.convention), self.mocap_frame))
        if self._truth is not None and sitl.t + 1e-9 >= self._next_truth_t:
            self._truth.append((round(sitl.t, 4), *(round(float(x), 5) for x in pl.state.pos_ned)))
            self._next_truth_t = sitl.t + 0.02
        if self._absurd_pubs:
            absurd = self.faults.state(sitl.t).absurd
            if absurd:
                for name, variant in self._absurd.due(sitl.t, absurd):
                    self._publish_absurd(name, variant)
        out = sitl.drain()
        if self.serial is not None:
            self.serial.configure_streams(sitl._intervals)   # PX4 rescales when the streams change
            self.serial.offer(sitl.t, out, streams=True)
            self._release_serial()
        elif out:
            self.link.send_many(out)
            wall = time.monotonic()
            for msg in out:      # the fuzz flight's extra messages are answered by nobody
                if msg.get_msgId() == mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU and not hasattr(msg, "absurd_label"):
                    self.lockstep.sent("imu", msg.time_usec, wall)
        wall = time.monotonic()
        self.pace.stepped(wall, sitl.t)
        if sitl.armed and self._armed_at is None:
            self._armed_at = (wall, sitl.t)
        if len(sitl.events) > self._n_events:
            self._log_events()

    def _publish_absurd(self, name: str, variant) -> None:
        """One extra message of the fuzz flight on a ROS input: the vehicle's true state (or a
        hover setpoint at it) with the variant's fields overridden; not a lockstep sample."""
        sitl, pl = self.sitl, self.sitl.plant
        now = sitl.t if self.clock_pub is not None else self.wall_now()
        t = now + variant.stamp_ahead_s
        f = variant.fields
        st = pl.state
        pos = np.asarray(f.get("pos_ned", st.pos_ned), float)
        q_fc = R_to_quat_xyzw(pl.R_fc)
        if name == "mocap":
            msg = convert.pose_to_msg(t, frames.position_from_ned(pos, self.convention),
                                      frames.quat_from_ned_frd(q_fc, self.convention), self.mocap_frame)
        elif name == "odometry":
            msg = convert.odometry_to_msg(convert.OdometryData(
                t, pos, R_to_quat_xyzw(pl.R), np.asarray(f.get("vel_ned", st.vel_ned), float),
                np.asarray(f.get("omega_frd", (0.0, 0.0, 0.0)), float)))
        elif name == "imu":
            msg = convert.imu_to_msg(t, q_fc, f.get("omega_fc_frd", (0.0, 0.0, 0.0)),
                                     f.get("accel_fc_frd", (0.0, 0.0, -pl.vehicle.gravity_mps2)))
        elif name == "fold_state":
            msg = convert.fold_to_msg(t, float(f["alpha_rad"]), 0.0, "sim_absurd")
        elif name == "trajectory_setpoint":
            msg = convert.trajectory_setpoint_to_msg(convert.TrajectorySetpoint(
                t, pos, np.asarray(f.get("vel_ned", (0.0, 0.0, 0.0)), float),
                np.asarray(f.get("acc_ned", (0.0, 0.0, 0.0)), float), float(f.get("yaw_rad", 0.0))))
        else:                                   # attitude_setpoint
            msg = convert.attitude_setpoint_to_msg(convert.AttitudeSetpoint(
                t, pl.R, np.asarray(f.get("f_des_over_m_ned", (0.0, 0.0, -pl.vehicle.gravity_mps2)), float),
                np.asarray(f.get("vel_ned", (0.0, 0.0, 0.0)), float)))
        if name != "mocap":                     # a mocap driver says nothing; the analysis needs no mark there
            msg.header.frame_id = convert.INJECTED_FRAME_ID
        self._absurd_pubs[name].publish(msg)

    def _log_events(self) -> None:
        sitl = self.sitl
        for t, text in sitl.events[self._n_events:]:
            self.get_logger().info(f"[t={t:.3f}] {text}")
            if text.startswith("CRASH") and self._crash is None:
                self._crash = (t, text)
                self.publish_status()
        self._n_events = len(sitl.events)
        if self._n_events > 1000:
            del sitl.events[:]
            self._n_events = 0

    def _housekeeping(self, executor, now: float) -> None:
        for _ in range(4):                             # parameter services, the trajectory status
            executor.spin_once(timeout_sec=0.0)
        for text in self.lockstep.events:
            if "timeout" in text:
                self.get_logger().warn(text)
            else:
                self.get_logger().info(text)
        self.lockstep.events.clear()
        self.publish_status()

    def on_trajectory_status(self, msg) -> None:
        """fault_clock 'mission': fault time 0 where the mission clock was 0 (the first running
        status), as in the ROS-free closed loop, so a fault hits the same point of the path
        however long the start took."""
        if self.faults.started:
            return
        v = status_values(msg)
        epoch = mission_epoch(convert.stamp_to_sec(msg.header.stamp), v)
        if epoch is None:
            if v.get("state") == "running":
                self.get_logger().warn(f"/morpho/trajectory/status without a mission time t_s: {v}",
                                       throttle_duration_sec=2.0)
            return
        if self.clock_pub is None:                     # wall-clock stamps
            epoch -= self.wall_now() - self.sitl.t
        self.sitl.start_fault_clock(epoch, "at the mission start")

    def wall_now(self) -> float:
        """The ROS system clock [s] (the node refuses use_sim_time, so this is the wall clock)."""
        return self.get_clock().now().nanoseconds * 1e-9

    def figures(self) -> dict:
        """Real-time factor, lockstep state and latencies, crash: the run's figures."""
        wall, t = time.monotonic(), self.sitl.t
        out = {"t_sim_s": t, "rtf": self.pace.rtf(wall, t), "rtf_recent": self.pace.rtf_recent(wall, t),
               "rtf_since_arming": self.pace.rtf(wall, t, self._armed_at) if self._armed_at else math.nan,
               "armed_at_s": self._armed_at[1] if self._armed_at else None,
               "speed": self.speed, "lockstep": self.lockstep.summary() if self.lockstep_on else "off",
               "crashed": self._crash is not None,
               "link": (self.link_spec.text if self.serial is None else
                        self.serial.uart.summary(lambda i: mavlink2.mavlink_map[i].msgname
                                                 if i in mavlink2.mavlink_map else "BAD_DATA"))}
        if self._crash is not None:
            out["crash_t_s"], out["crash"] = self._crash
        if self._truth is not None:
            out["absurd_injected"] = {**self._absurd.sent, **self.sitl._absurd.sent}
            out["truth_t_pos_ned"] = self._truth
        return out

    def publish_status(self) -> None:
        f = self.figures()
        lock = f["lockstep"]
        if self._crash is not None:
            level, text = "error", f"{self._crash[1]} at t = {self._crash[0]:.3f} s"
        else:
            level, text = "ok", f"t = {f['t_sim_s']:.2f} s, real-time factor {f['rtf_recent']:.2f}"
        values = {"t_s": f"{f['t_sim_s']:.3f}", "rtf": f"{f['rtf']:.3f}", "rtf_recent": f"{f['rtf_recent']:.3f}",
                  "rtf_since_arming": f"{f['rtf_since_arming']:.3f}", "crashed": str(f["crashed"]).lower(),
                  "crash": self._crash[1] if self._crash else "", "crash_t_s":
                  f"{self._crash[0]:.3f}" if self._crash else "",
                  "lockstep": lock if isinstance(lock, str) else lock["engaged"],
                  "lockstep_timeouts": 0 if isinstance(lock, str) else lock["timeouts"],
                  "armed": str(self.sitl.armed).lower(), "mode": self.sitl.mode_name}
        stamp = f["t_sim_s"] if self.clock_pub is not None else self.wall_now()
        values["clock"] = self.clock_mode
        self.status_pub.publish(stamp, level, text, values)

    def on_shutdown(self) -> None:
        try:
            f = self.figures()
            lock = f["lockstep"]
            self.get_logger().info(
                f"real-time factor {f['rtf']:.3f} overall, {f['rtf_since_arming']:.3f} since arming; lockstep "
                + ("off" if isinstance(lock, str) else
                   f"timeouts {lock['timeouts']}, answered {lock['answered']}, unanswered {lock['unanswered']}"))
            if self.stats_file:
                Path(self.stats_file).write_text(json.dumps(f, indent=2, default=float))
        finally:
            self.link.close()


def R_upper_arm(R_body_ned: np.ndarray, alpha_rad: float) -> np.ndarray:
    """The upper arm's attitude (FRD -> NED): the body yawed by -alpha/2. The upper arm lies at
    +A, A = pi/4 - alpha/2, from body x (morpho_model.geometry), so it turns by -alpha/2 as
    the fold opens, mirroring the lower arm's +alpha/2 (the FC frame, Plant.R_fc)."""
    return np.asarray(R_body_ned, dtype=float) @ rot_z(-0.5 * float(alpha_rad))


def main(args=None) -> int:
    return run_node(SimNode, args, spin=lambda node, executor: node.run(executor))


if __name__ == "__main__":
    sys.exit(main())
