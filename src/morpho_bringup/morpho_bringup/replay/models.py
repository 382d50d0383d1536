"""The replayed nodes: how each decodes its inputs and outputs and builds its loop from the
node's own pure core (morpho_control.loops, morpho_trajectory.generator)."""
from __future__ import annotations

import abc
import copy
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from morpho_model.config import ConfigError
from morpho_msgs_py.param_spec import ParameterError

from .topics import ATT_SP, FOLD_STATE, IMU, ODOM, PX4_STATUS, TRAJ_SP, WRENCH


# --------------------------------------------------------------------------------------------
# the controllers: one output per triggering sample (odometry, IMU), computed on arrival
# --------------------------------------------------------------------------------------------

class ControllerModel(abc.ABC):
    """A node that answers each sample of ``trigger_topic`` with one output stamped with the
    sample's stamp, from the newest message of each side topic it holds.

    ``inputs`` wires each input topic, the trigger first, to the node's own message adapter
    (:mod:`morpho_control.adapters`) and the loop method the node's callback hands it to."""

    node: str
    output_topic: str
    inputs: dict                  # topic -> (adapter name, loop method name); the trigger first
    builder: str                  # the node's loop builder in morpho_control.params
    required_inputs: tuple        # no output is expected before the first message of each
    integral_field: str           # output field that is affine in the integral state
    integral_limit_field: str     # the anti-windup limit in vehicle.gains
    #: side messages stamped in [t - window_s, t + lead_s] around the trigger's stamp t are
    #: the candidates of the alignment search (besides the one held and the default)
    window_s: float = 0.04
    lead_s: float = 0.006

    def __init__(self, vehicle, params: dict):
        self.vehicle, self.params = vehicle, params

    @property
    def trigger_topic(self) -> str:
        return next(iter(self.inputs))

    @property
    def side_topics(self) -> tuple:
        return tuple(self.inputs)[1:]

    @property
    def input_topics(self) -> tuple:
        return tuple(self.inputs)

    def make(self):
        """The node's loop, built by the node's own builder from the parameters."""
        from morpho_control import params

        return getattr(params, self.builder)(self.vehicle, self.params)

    def decode_input(self, topic: str, msg):
        """The loop method's arguments, as the node's callback passes them (None: rejected or empty)."""
        from morpho_control import adapters

        try:
            return getattr(adapters, self.inputs[topic][0])(msg)
        except adapters.NonFiniteMessage:
            return None

    def feed(self, core, topic: str, item) -> None:
        """Hand a side input to the loop as the node's callback does."""
        if item is not None:
            getattr(core, self.inputs[topic][1])(*item)

    def step(self, core, item) -> dict | None:
        """The loop's answer to one triggering sample (None: the node publishes nothing)."""
        try:
            cmd = getattr(core, self.inputs[self.trigger_topic][1])(*item)
        except ValueError:
            cmd = None            # the node logs and publishes nothing
        core.events.clear()
        return None if cmd is None else self.answer(cmd)

    @staticmethod
    @abc.abstractmethod
    def answer(cmd) -> dict:
        """The compared fields of the loop's answer."""

    @staticmethod
    @abc.abstractmethod
    def decode_output(msg) -> dict:
        """The compared fields of a recorded output."""

    def get_integral(self, core) -> np.ndarray:
        """The loop's integral state."""
        return core.ctrl.e_int.copy()

    def set_integral(self, core, value) -> None:
        """Overwrite the loop's integral state."""
        core.ctrl.e_int = np.asarray(value, float).copy()

    def integral_limit(self) -> float:
        """The anti-windup limit of the integral state."""
        return getattr(self.vehicle.gains, self.integral_limit_field)

    def clone(self, core):
        return copy.deepcopy(core, {id(self.vehicle): self.vehicle})


class PositionModel(ControllerModel):
    """``position_controller``: odometry (trigger) + trajectory setpoint + PX4 armed -> attitude setpoint."""

    node = "position_controller"
    output_topic = ATT_SP
    inputs = {ODOM: ("odometry_args", "on_odometry"), TRAJ_SP: ("trajectory_setpoint_args", "on_setpoint"),
              PX4_STATUS: ("armed_args", "on_armed")}
    builder = "build_position_loop"
    required_inputs = (ODOM,)          # without setpoints the loop holds position
    integral_field = "f_des_over_m_ned"
    integral_limit_field = "integral_limit_position_m_s"
    # a trajectory setpoint is stamped with the generator's clock when it is published; the
    # odometry it meets is stamped with the mocap sample's time, older by the mocap latency
    # (and the estimator's delay): a held setpoint can carry a later stamp than the odometry
    lead_s = 0.03

    @staticmethod
    def answer(cmd):
        return {"R_des": cmd.R_des, "f_des_over_m_ned": cmd.f_des_over_m_ned}

    @staticmethod
    def decode_output(msg):
        from morpho_msgs_py import convert

        sp = convert.attitude_setpoint_from_msg(msg)
        return {"R_des": sp.R_des, "f_des_over_m_ned": sp.f_des_over_m_ned}


class AttitudeModel(ControllerModel):
    """``attitude_controller``: IMU (trigger) + attitude setpoint + fold + PX4 armed -> wrench setpoint."""

    node = "attitude_controller"
    output_topic = WRENCH
    inputs = {IMU: ("imu_args", "on_imu"), ATT_SP: ("attitude_setpoint_args", "on_setpoint"),
              FOLD_STATE: ("fold_args", "on_fold"), PX4_STATUS: ("armed_args", "on_armed")}
    builder = "build_attitude_loop"
    required_inputs = (IMU, ATT_SP)    # the fold angle starts at 0
    integral_field = "torque_frd"
    integral_limit_field = "integral_limit_attitude_rad_s"

    @staticmethod
    def answer(cmd):
        return {"thrust_n": float(cmd.thrust_n), "torque_frd": np.asarray(cmd.torque_frd, float)}

    @staticmethod
    def decode_output(msg):
        from morpho_msgs_py import convert

        _, thrust, torque = convert.wrench_from_msg(msg)
        return {"thrust_n": thrust, "torque_frd": torque}


def controller_model(node: str, vehicle, params: dict) -> ControllerModel:
    return (PositionModel if node == "position_controller" else AttitudeModel)(vehicle, params)

# --------------------------------------------------------------------------------------------
# the state estimator (event-driven: one odometry per accepted mocap pose, plus predictions)
# --------------------------------------------------------------------------------------------

class EstimatorModel:
    """``state_estimator``: mocap pose + fold state -> odometry, one per accepted pose (stamped
    with the pose's stamp) plus the watchdog's predictions (stamped with its clock)."""

    node = "state_estimator"
    output_topic = ODOM

    def __init__(self, params: dict):
        from morpho_control.params import estimator_params

        self.params = params
        self.est_params = estimator_params(params)
        self.input_topics = (params["mocap_topic"], FOLD_STATE)

    def make(self):
        """The node's sample rules (:class:`~morpho_control.loops.EstimatorLoop`) around its filter.
        The replay feeds poses to the filter directly: a recorded odometry was published, so
        the arrival-age rule let it through."""
        from morpho_control.loops import EstimatorLoop

        return EstimatorLoop(self.est_params, self.params["marker_on_lower_arm"])

    def decode_pose(self, msg):
        from morpho_control import adapters

        try:
            return adapters.mocap_pose_args(msg, self.params["mocap_convention"])
        except adapters.NonFiniteMessage:
            return None

    def decode_fold(self, msg):
        from morpho_control import adapters

        try:
            return adapters.fold_args(msg)[0]
        except adapters.NonFiniteMessage:
            return None

    @staticmethod
    def out_of(e) -> dict:
        return {"pos_ned": e.pos_ned, "vel_ned": e.vel_ned, "attitude": Rotation.from_quat(e.quat_xyzw).as_matrix(),
                "omega_frd": e.omega_frd}

    def decode_output(self, msg) -> dict:
        from morpho_msgs_py import convert

        o = convert.odometry_from_msg(msg)
        return {"pos_ned": o.pos_ned, "vel_ned": o.vel_ned, "attitude": Rotation.from_quat(o.quat_xyzw).as_matrix(),
                "omega_frd": o.omega_frd}


# --------------------------------------------------------------------------------------------
# the trajectory generator (deterministic given the mission, its start and its clock's ticks)
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class TrajectoryStart:
    """When the trajectory generator started, the odometry position it took off from, and the
    trajectory time its clock had given up to stalls before the bag's first tick
    (:attr:`~morpho_trajectory.takeoff.MissionClock.paused_s`; for a bag that starts after
    the start)."""

    t_s: float
    pos_ned: tuple
    paused_s: float = 0.0

    def to_dict(self) -> dict:
        return {"t_s": float(self.t_s), "pos_ned": [float(x) for x in self.pos_ned],
                "paused_s": float(self.paused_s)}


class TrajectoryModel:
    """``trajectory_generator``: the mission with the take-off from the start position, sampled
    once (:class:`~morpho_trajectory.table.SetpointTable`, grid 1 / ``rate_hz``) and read back
    at each tick's trajectory time (:class:`~morpho_trajectory.takeoff.MissionClock`): the
    node's own pieces (:mod:`morpho_trajectory.generator`)."""

    node = "trajectory_generator"

    def __init__(self, vehicle, mission, params: dict):
        from morpho_trajectory.generator import GeneratorParams, first_alpha

        self.vehicle, self.params = vehicle, params
        try:
            self.gp = GeneratorParams.from_values(params)
        except ParameterError as exc:
            raise ConfigError("<parameters>", exc.name, exc.value, str(exc)) from None
        self.period_s = self.gp.period_s
        if self.gp.alpha_rad >= 0.0:
            mission = mission.with_default_alpha(self.gp.alpha_rad)
        self.mission = mission
        self.alpha0 = first_alpha(mission, vehicle)

    def trajectory(self, pos_ned):
        from morpho_trajectory.generator import takeoff_trajectory

        return takeoff_trajectory(self.mission, self.vehicle, pos_ned, self.gp)[1]

    def table(self, traj):
        """The node's table of ``traj`` (sampled every 1 / rate_hz)."""
        from morpho_trajectory.table import SetpointTable

        return SetpointTable(traj, self.period_s)

    def takeoff_duration(self, pos_ned) -> float:
        """Length of the take-off segment from ``pos_ned`` (the mission proper starts then)."""
        from morpho_trajectory.generator import takeoff_trajectory

        return float(takeoff_trajectory(self.mission, self.vehicle, pos_ned, self.gp)[0].waypoints[1].t)

    def clock(self, start: TrajectoryStart, first_tick: float, contains_start: bool):
        """The node's MissionClock, as it was just before ``first_tick``: started at the start,
        or (a bag that begins later) one regular period before the bag's first tick, with the
        trajectory time lost before it (``start.paused_s``) already given up."""
        c = self.gp.clock()
        if contains_start:
            c.start(start.t_s)
        else:
            c.start(first_tick - self.period_s)
            c.paused_s = start.paused_s
            c.t = first_tick - self.period_s - start.t_s - start.paused_s
        return c

    def mission_times(self, start: TrajectoryStart, ticks, contains_start: bool):
        """Trajectory time at each tick (sorted stamps after the start) and the clock's jumps
        [(tick, jump_s)]."""
        ticks = np.asarray(ticks, float)
        if not len(ticks):
            return np.zeros(0), []
        c = self.clock(start, ticks[0], contains_start)
        taus, jumps = [], []
        for now in ticks:
            taus.append(c.update(now))
            if c.last_jump_s is not None:
                jumps.append((float(now), c.last_jump_s))
        return np.array(taus), jumps

    @staticmethod
    def setpoints(table, taus) -> dict:
        """What the node publishes at trajectory times ``taus``: the table's samples, held
        (zero rates) from the end on."""
        taus = np.asarray(taus, float)
        dur = table.duration_s
        rows = [table.at(min(tau, dur)) for tau in taus]
        live = taus < dur
        z = live[:, None]
        stack = lambda name: np.array([getattr(s, name) for s in rows], float)   # noqa: E731
        return {"pos_ned": stack("pos_ned").reshape(-1, 3), "vel_ned": stack("vel_ned").reshape(-1, 3) * z,
                "acc_ned": stack("acc_ned").reshape(-1, 3) * z, "yaw_rad": stack("yaw_rad"),
                "yaw_rate_rad_s": stack("yaw_rate_rad_s") * live, "alpha_rad": stack("alpha_rad"),
                "alpha_rate_rad_s": stack("alpha_rate_rad_s") * live}


def _decode_traj_sp(msg) -> dict:
    from morpho_msgs_py import convert

    s = convert.trajectory_setpoint_from_msg(msg)
    return {"pos_ned": s.pos_ned, "vel_ned": s.vel_ned, "acc_ned": s.acc_ned, "yaw_rad": s.yaw_rad,
            "yaw_rate_rad_s": s.yaw_rate_rad_s}


def _decode_fold_sp(msg) -> dict:
    from morpho_msgs_py import convert

    _, alpha, rate = convert.fold_from_msg(msg)
    return {"alpha_rad": alpha, "alpha_rate_rad_s": rate}
