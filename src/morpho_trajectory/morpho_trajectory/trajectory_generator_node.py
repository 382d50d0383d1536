"""ROS 2 node `trajectory_generator`: mission (or planned world) -> setpoints at a fixed rate.

Thin shell over :mod:`morpho_trajectory`. On start-up it loads ``mission_file`` or plans
one from ``world_file`` (a bad file stops the node with exit code 2, naming the field).
Before the start it streams only the fold setpoint of the mission's first waypoint (fold
on the ground). It starts on the ``/morpho/trajectory/start`` service (std_srvs/Trigger)
or, with ``auto_start``, once the PX4 status reports armed and OFFBOARD. At the start it
prepends a take-off segment from the current odometry position to the first waypoint,
streams ``/morpho/trajectory/setpoint`` and ``/morpho/fold/setpoint`` at ``rate_hz``,
holds the final point at the end and reports ``complete`` on ``/morpho/trajectory/status``.

In flight the mission logic is :class:`morpho_trajectory.supervisor.MissionSupervisor`:
odometry stale freezes the trajectory, odometry back returns to the frozen point and resumes
(or lands after ``max_outage_s``), and an observed fold (``/morpho/fold/measured`` from a
second mocap body, ``/morpho/fold/state`` when it comes from PX4's servo output) that
disagrees with the command holds and lands. A mission beyond the vehicle's thrust, tilt,
speed or fold-rate limits is refused at start-up (exit 2), naming the segment and the limit.

The trajectory is sampled once at the start (:class:`morpho_trajectory.table.SetpointTable`,
vectorised) and read back per tick. ``rate_hz`` only has to be what the position loop
needs: it takes each setpoint to its odometry's time along the setpoint's velocity and
acceleration.
"""
from __future__ import annotations

import math
import sys
from dataclasses import replace

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from morpho_model.config import ConfigError
from morpho_model.vehicle import load_vehicle
from morpho_msgs_py import convert
from morpho_msgs_py.diagnostics import status_values
from morpho_msgs_py.node_params import clock_ready, ParameterError, declare, declare_specs, run_node
from morpho_msgs_py.qos import qos_for
from morpho_msgs_py.status_pub import StatusPublisher

from .mission import load_mission, resolved_yaw_alpha
from .feasibility import InfeasibleTrajectory, check_feasibility
from .safety import check_clearance
from .supervisor import SUPERVISOR_SPECS, MissionSupervisor, supervisor_params
from .table import SetpointTable
from .takeoff import MissionClock, with_takeoff
from .trajectory import solve_mission

WAITING = "waiting"


class TrajectoryGeneratorNode(Node):
    def __init__(self, **node_options):
        super().__init__("trajectory_generator", **node_options)
        vehicle_file = declare(self, "vehicle_file", "", "vehicle YAML ('' = the shipped MorphoCopter 4-2)")
        mission_file = declare(self, "mission_file", "", "mission YAML to fly (or set world_file)")
        world_file = declare(self, "world_file", "", "world YAML: plan through it (without mission_file), "
                             "and refuse any trajectory whose footprint comes closer than margin_m to its walls")
        margin = declare(self, "margin_m", 0.06, "planner safety margin around the real footprint [m]", lo=0.0, hi=1.0)
        alpha = declare(self, "alpha_rad", -1.0, "mission-level fold angle override (-1 = use the file's)", lo=-1.0, hi=math.pi / 2 + 1e-4)
        rate = declare(self, "rate_hz", 50.0, "setpoint rate [Hz] (the position loop holds each setpoint to "
                       "second order until the next)", lo=10.0, hi=1000.0)
        self.auto_start = declare(self, "auto_start", True, "start once PX4 reports armed + OFFBOARD")
        self.takeoff_speed = declare(self, "takeoff_speed_mps", 0.5, "average speed of the take-off segment [m/s]", lo=0.05, hi=5.0)
        self.takeoff_min_s = declare(self, "takeoff_min_time_s", 3.0, "shortest take-off segment [s]", lo=0.5, hi=60.0)
        self.max_clock_step_s = declare(self, "max_clock_step_s", 0.1, "a clock advance between two ticks beyond "
                                        "this counts as one period: after a stall the trajectory is flown late, "
                                        "never skipped [s]", lo=0.002, hi=5.0)
        self.sup_params_values = declare_specs(self, SUPERVISOR_SPECS)
        if self.max_clock_step_s < 1.0 / rate:
            raise ParameterError(self.get_name(), "max_clock_step_s", self.max_clock_step_s,
                                 f"must be at least one period (1 / rate_hz = {1.0 / rate:.4f} s)")
        try:
            self.vehicle = load_vehicle(vehicle_file or None)
        except ConfigError as exc:
            raise ParameterError(self.get_name(), "vehicle_file", vehicle_file, str(exc)) from None
        self.sup_params = replace(supervisor_params(self.sup_params_values),
                                  fold_rate_rad_s=float(self.vehicle.fold.max_rate_rad_s))
        if not mission_file and not world_file:
            raise ParameterError(self.get_name(), "mission_file", mission_file,
                                 "set mission_file, world_file, or both (fly the mission, checked against the world)")
        self.world = None
        self.margin_m = margin
        try:
            if world_file:
                from .world import load_world

                self.world = load_world(world_file)
            if mission_file:
                self.mission = load_mission(mission_file)
                source = mission_file
            else:
                from .planner import plan

                self.mission = plan(self.world, self.vehicle, margin_m=margin)
                source = f"plan of {world_file}"
            if alpha >= 0.0:
                self.mission = self.mission.with_default_alpha(alpha)
            self.trajectory = solve_mission(self.mission, self.vehicle)   # validates it flies
            check_feasibility(self.trajectory, self.vehicle)              # user-given times can ask too much
        except InfeasibleTrajectory as exc:
            name = "mission_file" if mission_file else "world_file"
            raise ParameterError(self.get_name(), name, mission_file or world_file, str(exc)) from None
        except (ConfigError, ValueError) as exc:
            name = "mission_file" if mission_file else "world_file"
            raise ParameterError(self.get_name(), name, mission_file or world_file, str(exc)) from None
        if self.world is not None:
            check = check_clearance(self.trajectory, self.world, self.vehicle, margin)
            if not check.ok:
                raise ParameterError(self.get_name(), "mission_file", mission_file,
                                     f"unsafe in {world_file}: {check.describe(margin)}")
        _, alphas = resolved_yaw_alpha(self.mission, self.vehicle.fold.alpha_min_rad)
        self.alpha0 = float(alphas[0])
        self.state = WAITING
        self.sup: MissionSupervisor | None = None  # the mission logic, from the start
        self.odom = None
        self.px4 = {}
        self.dt = 1.0 / rate
        self.sp_pub = self.create_publisher(MultiDOFJointTrajectory, "/morpho/trajectory/setpoint",
                                            qos_for("/morpho/trajectory/setpoint"))
        self.fold_pub = self.create_publisher(JointState, "/morpho/fold/setpoint", qos_for("/morpho/fold/setpoint"))
        self.status_pub = StatusPublisher(self, "/morpho/trajectory/status")
        self.odom_sub = self.create_subscription(Odometry, "/morpho/odometry", self.on_odom,
                                                 qos_for("/morpho/odometry"))
        self.table: SetpointTable | None = None
        self.create_subscription(DiagnosticArray, "/morpho/px4/status", self.on_px4, qos_for("/morpho/px4/status"))
        self.fold_measured = False           # a mocap-measured fold outranks the bridge's
        self.create_subscription(JointState, "/morpho/fold/state", self.on_fold_state, qos_for("/morpho/fold/state"))
        self.create_subscription(JointState, "/morpho/fold/measured", self.on_fold_measured,
                                 qos_for("/morpho/fold/measured"))
        self.create_service(Trigger, "/morpho/trajectory/start", self.on_start_srv)
        self.create_timer(self.dt, self.on_timer)
        self.create_timer(0.5, self.publish_status)
        self.get_logger().info(f"{source}: {len(self.mission.waypoints)} waypoints, "
                               f"{self.trajectory.duration_s:.1f} s; waiting for start")

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def on_odom(self, msg) -> None:
        try:
            self.odom = convert.odometry_from_msg(msg)
        except convert.NonFiniteMessage as exc:
            self.get_logger().warn(f"odometry rejected: {exc}", throttle_duration_sec=1.0)
            return
        if self.sup is not None:
            self.sup.on_odometry(self.odom.t, self.odom.pos_ned)

    def _fold_observed(self, msg, what: str) -> None:
        try:
            t, alpha, _ = convert.fold_from_msg(msg)
        except convert.NonFiniteMessage as exc:
            self.get_logger().warn(f"{what} rejected: {exc}", throttle_duration_sec=1.0)
            return
        if self.sup is not None:
            self.sup.on_fold_observed(self.now_s(), alpha)

    def on_fold_state(self, msg) -> None:
        # the bridge's alpha is an observation only when it comes from PX4's reported servo output
        if not self.fold_measured and convert.fold_source_from_msg(msg) == "px4_output":
            self._fold_observed(msg, "fold state")

    def on_fold_measured(self, msg) -> None:
        self.fold_measured = True
        self._fold_observed(msg, "measured fold")

    def on_px4(self, msg) -> None:
        self.px4 = status_values(msg)
        if (self.auto_start and self.state == WAITING and self.px4.get("armed") == "true"
                and self.px4.get("offboard") == "true"):
            ok, why = self.start()
            if not ok:
                self.get_logger().warn(f"auto start failed: {why}", throttle_duration_sec=2.0)

    def on_start_srv(self, request, response):
        response.success, response.message = self.start()
        return response

    def start(self) -> tuple[bool, str]:
        if self.state != WAITING:
            return False, f"already {self.state}"
        if not clock_ready(self):
            return False, "no /clock yet"
        if self.odom is None:
            return False, "no odometry yet: cannot plan the take-off"
        mission = with_takeoff(self.mission, self.odom.pos_ned, self.takeoff_speed, self.takeoff_min_s,
                               self.vehicle.fold.alpha_min_rad)
        try:
            trajectory = solve_mission(mission, self.vehicle)
            check_feasibility(trajectory, self.vehicle)
        except (ConfigError, ValueError) as exc:
            msg = f"refused: the take-off segment does not fly: {exc}"
            self.get_logger().error(msg)
            return False, msg
        if self.world is not None:
            check = check_clearance(trajectory, self.world, self.vehicle, 0.0)
            if not check.ok:
                msg = f"refused: the trajectory from the current position is unsafe: {check.describe(0.0)}"
                self.get_logger().error(msg)
                return False, msg
        self.trajectory = trajectory
        self.table = SetpointTable(trajectory, self.dt)
        clearance = None
        if self.world is not None:
            from .clearance import clearance_many

            def clearance(pos_ned, yaw, alpha):
                n = len(pos_ned)
                return float(np.min(clearance_many(self.world, pos_ned, np.full(n, yaw), np.full(n, alpha),
                                                   self.vehicle)))
        self.sup = MissionSupervisor(self.table, trajectory.duration_s, MissionClock(self.dt, self.max_clock_step_s),
                                     self.now_s(), float(self.odom.pos_ned[2]), self.sup_params, clearance)
        self.sup.on_odometry(self.odom.t, self.odom.pos_ned)
        self.state = self.sup.state
        msg = f"started: {self.trajectory.duration_s:.1f} s including take-off"
        self.get_logger().info(msg)
        return True, msg

    def on_timer(self) -> None:
        if not clock_ready(self):   # use_sim_time before the first /clock
            return
        now = self.now_s()
        if self.state == WAITING:
            self.fold_pub.publish(convert.fold_to_msg(now, self.alpha0, 0.0))
            return
        c = self.sup.step(now)
        clock = self.sup.clock
        if clock.last_jump_s is not None:
            self.get_logger().warn(f"clock advanced {clock.last_jump_s:.3f} s between two ticks (node stalled "
                                   f"or catching up): trajectory paused, not skipped; {clock.paused_s:.3f} s "
                                   f"late in all", throttle_duration_sec=1.0)
        if self.sup.events:
            level = self.sup.status()[0]
            for event in self.sup.events:       # one call site per severity (rclpy requires it)
                if level == "error":
                    self.get_logger().error(event)
                elif level == "warn":
                    self.get_logger().warn(event)
                else:
                    self.get_logger().info(event)
            self.sup.events.clear()
            self.state = self.sup.state
            self.publish_status()
        self.sp_pub.publish(convert.trajectory_setpoint_to_msg(convert.TrajectorySetpoint(
            now, c.pos_ned, c.vel_ned, c.acc_ned, c.yaw_rad, c.yaw_rate_rad_s)))
        self.fold_pub.publish(convert.fold_to_msg(now, c.alpha_rad, c.alpha_rate_rad_s))


    def publish_status(self) -> None:
        if not clock_ready(self):
            return
        now = self.now_s()
        if self.sup is None:
            dur = self.trajectory.duration_s
            self.status_pub.publish(now, "ok", WAITING, {"state": WAITING, "t_s": "0.000", "duration_s": f"{dur:.3f}",
                                                         "progress": "0.000"})
            return
        self.status_pub.publish(now, *self.sup.status())


def main(args=None) -> int:
    return run_node(TrajectoryGeneratorNode, args)


if __name__ == "__main__":
    sys.exit(main())
