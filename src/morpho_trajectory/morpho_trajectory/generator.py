"""The trajectory generator without ROS: its parameters, its plan and its state machine.

One definition used by the ``trajectory_generator`` node (which only converts messages,
declares :data:`TRAJECTORY_SPECS` and owns the timers) and by the rosbag replay harness
(:mod:`morpho_bringup.replay`), which re-samples the same take-off and the same table.

* :func:`load_plan`: the mission (``mission_file``) or the plan through ``world_file``, the
  ``alpha_rad`` override, the feasibility check (thrust, tilt, speed, fold rate) and, with a
  world, the clearance check at ``margin_m``; a problem is a
  :class:`~morpho_msgs_py.param_spec.ParameterError` naming the parameter.
* :class:`TrajectoryGenerator`: ``waiting`` (only the fold setpoint of the first waypoint:
  fold on the ground) until :meth:`~TrajectoryGenerator.start` (a service call, or
  ``auto_start`` once PX4 reports armed and OFFBOARD), which prepends a take-off segment from
  the current odometry position, checks it and hands the flight to
  :class:`~morpho_trajectory.supervisor.MissionSupervisor` (running, frozen, returning,
  resuming, fold_fault, landing, complete).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from morpho_msgs_py.param_spec import ParameterError, ParamSpec

from .safety import MARGIN_RANGE_M
from .supervisor import SUPERVISOR_SPECS, Command, MissionSupervisor, supervisor_params
from .table import SetpointTable
from .takeoff import MissionClock, with_takeoff

NODE = "trajectory_generator"
WAITING = "waiting"

TRAJECTORY_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("vehicle_file", "", "vehicle YAML ('' = the shipped MorphoCopter 4-2)"),
    ParamSpec("mission_file", "", "mission YAML to fly (or set world_file)"),
    ParamSpec("world_file", "", "world YAML: plan through it (without mission_file), and refuse any "
              "trajectory whose footprint comes closer than margin_m to its walls"),
    ParamSpec("margin_m", 0.06, "planner safety margin around the real footprint [m]", *MARGIN_RANGE_M),
    ParamSpec("alpha_rad", -1.0, "mission-level fold angle override (-1 = use the file's)", -1.0,
              math.pi / 2 + 1e-4),
    ParamSpec("rate_hz", 50.0, "setpoint rate [Hz] (the position loop holds each setpoint to second "
              "order until the next)", 10.0, 1000.0),
    ParamSpec("auto_start", True, "start once PX4 reports armed + OFFBOARD"),
    ParamSpec("setpoint_consumer", "position_controller", "the start waits until a node of this name "
              "subscribes to /morpho/trajectory/setpoint, so that no take-off setpoint goes to a reader "
              "DDS has not matched yet ('' = do not wait)"),
    ParamSpec("takeoff_speed_mps", 0.5, "average speed of the take-off segment [m/s]", 0.05, 5.0),
    ParamSpec("takeoff_min_time_s", 3.0, "shortest take-off segment [s]", 0.5, 60.0),
    ParamSpec("max_clock_step_s", 0.1, "a clock advance between two ticks beyond this counts as one "
              "period: after a stall the trajectory is flown late, never skipped [s]", 0.002, 5.0),
)


def generator_specs() -> tuple[ParamSpec, ...]:
    """Every parameter the node declares: its own and the mission supervisor's."""
    return TRAJECTORY_SPECS + SUPERVISOR_SPECS


@dataclass(frozen=True)
class GeneratorParams:
    """The values of :data:`TRAJECTORY_SPECS` the flight needs (the file names go to :func:`load_plan`)."""

    rate_hz: float
    auto_start: bool
    takeoff_speed_mps: float
    takeoff_min_time_s: float
    max_clock_step_s: float
    alpha_rad: float
    margin_m: float
    setpoint_consumer: str = ""

    @classmethod
    def from_values(cls, values: dict) -> "GeneratorParams":
        p = cls(**{k: values[k] for k in cls.__dataclass_fields__})
        if p.max_clock_step_s < p.period_s:
            raise ParameterError(NODE, "max_clock_step_s", p.max_clock_step_s,
                                 f"must be at least one period (1 / rate_hz = {p.period_s:.4f} s)")
        return p

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    def clock(self) -> MissionClock:
        return MissionClock(self.period_s, self.max_clock_step_s)


@dataclass(frozen=True)
class Plan:
    mission: object          # morpho_trajectory.mission.Mission (alpha override applied)
    world: object | None     # morpho_trajectory.world.World, or None
    source: str              # what the mission came from (for the log)
    duration_s: float        # of the mission without the take-off


def load_plan(values: dict, vehicle) -> Plan:
    """The mission the node flies, from its parameter ``values``; checked as the node checks it."""
    from morpho_model.config import ConfigError

    from .feasibility import InfeasibleTrajectory, check_feasibility
    from .mission import load_mission
    from .safety import check_clearance
    from .trajectory import solve_mission

    mission_file, world_file = values["mission_file"], values["world_file"]
    margin, alpha = values["margin_m"], values["alpha_rad"]
    if not mission_file and not world_file:
        raise ParameterError(NODE, "mission_file", mission_file,
                             "set mission_file, world_file, or both (fly the mission, checked against the world)")
    name, value = ("mission_file", mission_file) if mission_file else ("world_file", world_file)
    world = None
    try:
        if world_file:
            from .world import load_world

            world = load_world(world_file)
        if mission_file:
            mission, source = load_mission(mission_file), mission_file
        else:
            from .planner import plan

            mission, source = plan(world, vehicle, margin_m=margin), f"plan of {world_file}"
        if alpha >= 0.0:
            mission = mission.with_default_alpha(alpha)
        trajectory = solve_mission(mission, vehicle)   # validates it flies
        check_feasibility(trajectory, vehicle)         # user-given times can ask too much
    except (InfeasibleTrajectory, ConfigError, ValueError) as exc:
        raise ParameterError(NODE, name, value, str(exc)) from None
    if world is not None:
        check = check_clearance(trajectory, world, vehicle, margin)
        if not check.ok:
            raise ParameterError(NODE, "mission_file", mission_file,
                                 f"unsafe in {world_file}: {check.describe(margin)}")
    return Plan(mission, world, source, float(trajectory.duration_s))


def takeoff_trajectory(mission, vehicle, pos_ned, params: GeneratorParams):
    """(mission with the take-off from ``pos_ned`` prepended, its trajectory)."""
    from .trajectory import solve_mission

    m = with_takeoff(mission, np.asarray(pos_ned, float), params.takeoff_speed_mps, params.takeoff_min_time_s,
                     vehicle.fold.alpha_min_rad)
    return m, solve_mission(m, vehicle)


def first_alpha(mission, vehicle) -> float:
    """The fold angle of the mission's first waypoint (what is commanded before the start)."""
    from .mission import resolved_yaw_alpha

    return float(resolved_yaw_alpha(mission, vehicle.fold.alpha_min_rad)[1][0])


@dataclass
class Tick:
    """What the node publishes at one timer tick, and what it logs."""

    setpoint: Command | None        # None while waiting (fold setpoint only)
    alpha_rad: float
    alpha_rate_rad_s: float
    events: list = field(default_factory=list)   # [(level, text)] of the supervisor, this tick
    clock_jump_s: float | None = None            # the mission clock's jump this tick (a stall)
    paused_s: float = 0.0                        # trajectory time given up to stalls, in all


@dataclass(frozen=True)
class StartResult:
    ok: bool
    message: str
    refused: bool = False            # the trajectory from here is unsafe or does not fly


class TrajectoryGenerator:
    """The node's state machine: ``waiting`` until :meth:`start`, then the supervisor's states."""

    def __init__(self, vehicle, plan: Plan, params: GeneratorParams, sup_values: dict):
        self.vehicle, self.plan, self.params = vehicle, plan, params
        self.sup_params = replace(supervisor_params(sup_values), fold_rate_rad_s=float(vehicle.fold.max_rate_rad_s))
        self.alpha0 = first_alpha(plan.mission, vehicle)
        self.duration_s = plan.duration_s
        self.sup: MissionSupervisor | None = None
        self.odom: tuple[float, np.ndarray] | None = None     # (t, pos_ned) of the newest odometry
        self.fold_measured = False       # a mocap-measured fold outranks the bridge's

    @property
    def state(self) -> str:
        return WAITING if self.sup is None else self.sup.state

    # -- inputs ------------------------------------------------------------------------------
    def on_odometry(self, t: float, pos_ned) -> None:
        self.odom = (t, pos_ned)
        if self.sup is not None:
            self.sup.on_odometry(t, pos_ned)

    def on_fold_state(self, now: float, alpha_rad: float, source: str) -> None:
        """The bridge's fold: an observation only when it comes from PX4's reported servo output."""
        if not self.fold_measured and source == "px4_output" and self.sup is not None:
            self.sup.on_fold_observed(now, alpha_rad)

    def on_fold_measured(self, now: float, alpha_rad: float) -> None:
        self.fold_measured = True
        if self.sup is not None:
            self.sup.on_fold_observed(now, alpha_rad)

    def wants_auto_start(self, px4: dict) -> bool:
        return (self.params.auto_start and self.sup is None and px4.get("armed") == "true"
                and px4.get("offboard") == "true")

    # -- the start -----------------------------------------------------------------------------
    def start(self, now: float, consumer_listening: bool = True) -> StartResult:
        """Start the flight at ``now`` from the odometry position. ``consumer_listening``: the
        node's graph shows ``setpoint_consumer`` subscribed to the setpoints (a setpoint sent
        before DDS matched its reader is lost, and the trajectory would run ahead of a vehicle
        still on the ground)."""
        from morpho_model.config import ConfigError

        from .feasibility import check_feasibility
        from .safety import check_clearance

        if self.sup is not None:
            return StartResult(False, f"already {self.state}")
        if self.odom is None:
            return StartResult(False, "no odometry yet: cannot plan the take-off")
        if not consumer_listening:
            return StartResult(False, f"{self.params.setpoint_consumer} has not subscribed to "
                                      "/morpho/trajectory/setpoint yet (parameter setpoint_consumer)")
        pos_ned = self.odom[1]
        try:
            _, trajectory = takeoff_trajectory(self.plan.mission, self.vehicle, pos_ned, self.params)
            check_feasibility(trajectory, self.vehicle)
        except (ConfigError, ValueError) as exc:
            return StartResult(False, f"refused: the take-off segment does not fly: {exc}", True)
        world = self.plan.world
        if world is not None:
            check = check_clearance(trajectory, world, self.vehicle, 0.0)
            if not check.ok:
                return StartResult(False, "refused: the trajectory from the current position is unsafe: "
                                   + check.describe(0.0), True)
        clearance = None if world is None else self._clearance_in(world)
        table = SetpointTable(trajectory, self.params.period_s)
        self.duration_s = float(trajectory.duration_s)
        self.sup = MissionSupervisor(table, trajectory.duration_s, self.params.clock(), now, float(pos_ned[2]),
                                     self.sup_params, clearance)
        self.sup.on_odometry(*self.odom)
        return StartResult(True, f"started: {self.duration_s:.1f} s including take-off")

    def _clearance_in(self, world):
        """clearance(pos_ned (n, 3), yaw, alpha) -> the footprint's least distance to ``world``'s walls."""
        from .clearance import clearance_many

        def clearance(pos, yaw, alpha):
            n = len(pos)
            return float(np.min(clearance_many(world, pos, np.full(n, yaw), np.full(n, alpha), self.vehicle)))
        return clearance

    # -- each tick -----------------------------------------------------------------------------
    def tick(self, now: float) -> Tick:
        if self.sup is None:
            return Tick(None, self.alpha0, 0.0)
        c = self.sup.step(now)
        clock = self.sup.clock
        events = []
        if self.sup.events:
            level = self.sup.status()[0]
            events = [(level, e) for e in self.sup.events]
            self.sup.events.clear()
        return Tick(c, c.alpha_rad, c.alpha_rate_rad_s, events, clock.last_jump_s, clock.paused_s)

    def status(self) -> tuple[str, str, dict]:
        """(level, message, values) of /morpho/trajectory/status."""
        if self.sup is None:
            return "ok", WAITING, {"state": WAITING, "t_s": "0.000", "duration_s": f"{self.duration_s:.3f}",
                                   "progress": "0.000"}
        return self.sup.status()
