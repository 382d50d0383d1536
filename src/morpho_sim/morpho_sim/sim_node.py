"""ROS 2 node `sim`: the simulated PX4 on UDP (like PX4 SITL) plus the mocap and the clock.

Thin shell over :class:`morpho_sim.px4_sitl.Px4Sitl` (simulated PX4 flying the plant) and
:class:`morpho_sim.sensors.Mocap`:

* MAVLink 2 on UDP: listens on ``listen_port`` (14580), sends to ``remote_port`` (14540),
  like PX4 SITL's offboard link -- ``px4_bridge`` with ``fcu_url udpin:127.0.0.1:14540``
  talks to it unchanged;
* ``/mocap/pose`` (geometry_msgs/PoseStamped) at ``mocap_rate_hz`` with noise, latency and
  dropouts, in the convention a mocap driver would use (``mocap_convention``: ENU z-up by
  default, NED, Y-up); the rigid body is on the lower arm with the flight controller;
* ``/clock``: the simulated time. The simulation runs in lockstep on its own clock,
  ``speed`` = simulated seconds per wall second. ``/mocap/pose`` is stamped in simulated
  time, so every other node runs with ``use_sim_time:=true``. If the machine cannot keep
  up, simulated time slows down; it never skips physics.

Fault injection (:mod:`morpho_sim.faults`): ``fault_file`` (a fault file; ``morpho run``
writes ``<run>/faults.yaml`` from its ``--fault``/``--fault-file`` options) and ``faults``
(specs separated by ';') are injected into the mocap, the plant and the UDP link, on the
fault clock (``fault_clock``: 'armed' = seconds since the first arming, 'sim' = simulated
time). Fault starts and ends, touchdowns (with their speed) and a crash are logged.
"""
from __future__ import annotations

import math
import sys
import time

from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from morpho_model.config import ConfigError
from morpho_model.vehicle import load_vehicle
from morpho_msgs_py import convert, frames
from morpho_msgs_py.node_params import ParameterError, declare, run_node
from morpho_msgs_py.qos import qos_for

from .faults import FaultInjector, FaultSchedule, load_fault_file, parse_fault_spec
from .mavlink_link import UdpMavlinkLink
from .px4_sitl import FAULT_CLOCKS, LOSS_ACTIONS, PX4_VERSIONS, Px4Sitl, SitlConfig
from .sensors import Mocap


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
        try:
            cfg = SitlConfig(
                system_id=declare(self, "system_id", d.system_id, "PX4's MAVLink system id", lo=1, hi=255),
                component_id=declare(self, "component_id", d.component_id, "PX4's component id", lo=1, hi=255),
                px4_version=declare(self, "px4_version", d.px4_version,
                                    "1.13: SET_ACTUATOR_CONTROL_TARGET and DO_SET_SERVO honoured; "
                                    "1.14: both gone (as in PX4)", choices=PX4_VERSIONS),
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
                                    "fault time 0: the first arming (armed) or the simulator's start (sim)",
                                    choices=FAULT_CLOCKS),
            )
        except ParameterError:
            raise
        except ValueError as exc:                     # a combination SitlConfig refuses
            raise ParameterError(self.get_name(), "(sim parameters)", None, str(exc)) from None
        if len(cfg.initial_pos_ned) != 3 or cfg.initial_pos_ned[2] > 0.0:
            raise ParameterError(self.get_name(), "initial_pos_ned", list(cfg.initial_pos_ned),
                                 "needs three numbers with D <= 0 (the ground is at D = 0)")
        self.convention = declare(self, "mocap_convention", "enu",
                                  "/mocap/pose convention: enu (z up), ned, or yup", choices=frames.CONVENTIONS)
        self.mocap_frame = declare(self, "mocap_frame_id", "mocap", "header.frame_id of /mocap/pose")
        mocap_topic = declare(self, "mocap_topic", "/mocap/pose", "topic of the mocap pose")
        self.mocap = Mocap(
            rate_hz=declare(self, "mocap_rate_hz", 120.0, "mocap rate [Hz]", lo=10.0, hi=500.0),
            pos_noise_m=declare(self, "mocap_pos_noise_m", 0.0005, "mocap position noise, 1 sigma [m]", lo=0.0, hi=0.1),
            att_noise_rad=declare(self, "mocap_att_noise_rad", math.radians(0.1), "mocap attitude noise [rad]",
                                  lo=0.0, hi=0.2),
            latency_s=declare(self, "mocap_latency_s", 0.01, "mocap latency [s]", lo=0.0, hi=0.5),
            dropout_prob=declare(self, "mocap_dropout_prob", 0.005, "probability a dropout starts, per sample",
                                 lo=0.0, hi=1.0),
            dropout_mean_s=declare(self, "mocap_dropout_mean_s", 0.05, "mean dropout length [s]", lo=0.0, hi=5.0),
            noise=cfg.sensor_noise, seed=seed + 2)
        self.faults = self._declare_faults(seed)
        self.mocap.faults = self.faults
        tick_hz = declare(self, "tick_rate_hz", 250.0, "wall-clock rate of the simulation loop [Hz]", lo=20.0, hi=1000.0)
        self.max_lag_s = declare(self, "max_lag_s", 0.1, "simulated time may fall behind by this much before "
                                 "the simulation slows down [s]", lo=0.01, hi=5.0)

        self.sitl = Px4Sitl(vehicle, cfg, seed=seed, faults=self.faults)
        impair = None
        if any(f.kind in ("mavlink_loss", "mavlink_cut") for f in self.faults.schedule):
            impair = lambda direction: self.faults.drop_packet(self.sitl.t, direction)  # noqa: E731
        try:
            self.link = UdpMavlinkLink((host, listen_port), (host, remote_port), cfg.system_id, cfg.component_id,
                                       impair=impair)
        except OSError as exc:
            raise ParameterError(self.get_name(), "listen_port", listen_port, f"cannot bind UDP: {exc}") from None
        self.clock_pub = self.create_publisher(Clock, "/clock", qos_for("/clock"))
        self.pose_pub = self.create_publisher(PoseStamped, mocap_topic, qos_for("/mocap/pose"))
        self.wall0 = time.monotonic()
        self.sim_wall_offset = 0.0
        self.create_timer(1.0 / tick_hz, self.on_tick)
        self._n_events = 0
        self.get_logger().info(f"simulated PX4 {cfg.px4_version}: UDP {host}:{listen_port} -> {remote_port}, "
                               f"speed {self.speed}, mocap {mocap_topic} ({self.convention})")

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

    def on_tick(self) -> None:
        sitl = self.sitl
        for msg in self.link.receive():
            sitl.handle(msg)
        target = self.speed * (time.monotonic() - self.wall0) - self.sim_wall_offset
        if target - sitl.t > self.max_lag_s:          # cannot keep up: slow the simulated clock
            self.sim_wall_offset += target - sitl.t - self.max_lag_s
            target = sitl.t + self.max_lag_s
        pl = sitl.plant
        while sitl.t + 0.5 * sitl.dt <= target:
            sitl.step(1)
            if self.mocap.due(sitl.t):
                self.mocap.measure(sitl.t, pl.pivot_pos_ned, pl.R_fc)
        for msg in sitl.drain():
            self.link.send(msg)
        for s in self.mocap.poll(sitl.t):
            pos = frames.position_from_ned(s.pos_ned, self.convention)
            q = frames.quat_from_ned_frd(s.quat_xyzw, self.convention)
            self.pose_pub.publish(convert.pose_to_msg(s.stamp_s, pos, q, self.mocap_frame))
        self.clock_pub.publish(Clock(clock=convert.sec_to_stamp(sitl.t)))
        for t, text in sitl.events[self._n_events:]:
            self.get_logger().info(f"[t={t:.3f}] {text}")
        self._n_events = len(sitl.events)
        if self._n_events > 1000:
            del sitl.events[:]
            self._n_events = 0

    def on_shutdown(self) -> None:
        self.link.close()


def main(args=None) -> int:
    return run_node(SimNode, args)


if __name__ == "__main__":
    sys.exit(main())
