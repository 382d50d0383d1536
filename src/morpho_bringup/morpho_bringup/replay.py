"""Rosbag replay regression tests: a node's recorded inputs through its logic, compared with
the outputs recorded in the same bag.

Two drivers share one comparison (:func:`compare_output`, per-topic and per-field
:class:`Tolerance`, a :class:`ReplayReport` with the first divergence and a summary):

* **pure core** (:func:`replay_bag`): the recorded inputs go into the functional core the node
  runs -- :class:`~morpho_control.loops.PositionLoop` and :class:`~morpho_control.loops.AttitudeLoop`
  (adaptive | fixed | allocation) built by the nodes' own builders
  (:mod:`morpho_control.params`), :class:`~morpho_control.estimator.MocapEstimator`, the
  trajectory generator's take-off, :class:`~morpho_trajectory.table.SetpointTable` and
  :class:`~morpho_trajectory.takeoff.MissionClock` -- through the node's own message
  converters (:mod:`morpho_msgs_py.convert`, which read the rosbags-deserialised messages as
  they read rclpy's);
* **DDS** (:func:`replay_dds`): the real node runs as a process. It computes on arrival, so
  the harness publishes, per triggering sample, the side inputs the pure replay matched to
  it, waits until the node has acknowledged them, publishes the sample and waits for the
  answer (the bag's CDR bytes, never re-encoded). ``/clock`` only drives the node's
  watchdog timers. This module does not import rclpy at load time; only :func:`replay_dds` does.

**Parameters** (:func:`node_parameters`): defaults, ranges and choices come from the node's
own parameter specs (:mod:`morpho_control.params`, :mod:`morpho_trajectory.generator`) and
are resolved and validated by
:func:`morpho_msgs_py.param_spec.resolve`: defaults < parameter file < overrides.

**Matching outputs to inputs.** The position and attitude controllers answer every sample of
their trigger topic (odometry, IMU) with one output stamped with the sample's stamp, so each
recorded output is paired with the recorded sample of the same stamp (samples that share a
stamp are paired in order). What is not recorded is which *side* inputs (trajectory or
attitude setpoint, fold state, PX4 armed status) the node held when the sample came. The
default guess is the newest of each that the recorder had received before the sample (the
bag's order: recorder and node subscribe to the same publishers); unless that reproduces
the output (within 5 % of the tolerance), the harness searches the side messages stamped in
[t - ``window_s``, t + ``lead_s``] around the sample's stamp t and the default's neighbours in
receive order (a node that answers a sample late holds newer ones), never older than the one
already held. Side inputs are fed with their header stamps, as the nodes do. A sample whose
output the bag lacks is replayed with the default guess and not compared (the recorder
missed the output: the sample advanced the node's integrators all the same), unless the
next output is reproduced better by the node never having had it (its queue overflowed
while it was busy, e.g. starting up). A behaviour change (a gain, a law, a limit) changes
the output for every candidate, so it still diverges; what the search absorbs is only
*which* recorded message the node had seen. The estimator's outputs are paired with the
pose of the same stamp or taken as watchdog predictions (:func:`replay_estimator`); the
trajectory generator's with its timer ticks (the stamps), its clock replayed tick by tick.

**Unknown initial state.** A bag that starts mid-flight does not show the integrators'
values. With ``warm_start`` (default) the harness infers the integral state of the position
and attitude loops from the first ``warm_start_ticks`` outputs (the output is affine in the
integral: a numeric Jacobian and a median over the outputs) and then replays everything from
the first output with it -- predicting, not tracking. The estimator starts from the state
its first recorded odometry shows (position, velocity, attitude, rates, variances); outputs
in its first 0.5 s are not compared (what the bag cannot show, e.g. outlier counts).
The trajectory generator needs its start (time and odometry position at the start, which
shape the take-off segment, and the trajectory time lost to stalls before the bag begins):
inferred from the bag when it contains the start, else given (:class:`TrajectoryStart`, e.g.
from a golden bag's ``replay.yaml``).
"""
from __future__ import annotations

import abc
import copy
import itertools
import math
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from morpho_model.config import ConfigError
from morpho_msgs_py.param_spec import ParameterError, ParamSpec, resolve

NODES = ("position_controller", "attitude_controller", "state_estimator", "trajectory_generator")
MODULES = {
    "position_controller": "morpho_control.position_controller_node",
    "attitude_controller": "morpho_control.attitude_controller_node",
    "state_estimator": "morpho_control.state_estimator_node",
    "trajectory_generator": "morpho_trajectory.trajectory_generator_node",
}
ODOM, TRAJ_SP, ATT_SP, WRENCH = ("/morpho/odometry", "/morpho/trajectory/setpoint",
                                 "/morpho/attitude/setpoint", "/morpho/wrench/setpoint")
IMU, FOLD_STATE, FOLD_SP, PX4_STATUS = ("/morpho/imu", "/morpho/fold/state", "/morpho/fold/setpoint",
                                        "/morpho/px4/status")
MOCAP, TRAJ_STATUS = "/mocap/pose", "/morpho/trajectory/status"

#: Which recorded topics each node reads and writes.
NODE_TOPICS = {
    "position_controller": ((ODOM, TRAJ_SP, PX4_STATUS), (ATT_SP,)),
    "attitude_controller": ((IMU, ATT_SP, FOLD_STATE, PX4_STATUS), (WRENCH,)),
    "state_estimator": ((MOCAP, FOLD_STATE), (ODOM,)),
    "trajectory_generator": ((ODOM, PX4_STATUS), (TRAJ_SP, FOLD_SP)),
}

#: Fields compared as rotations (angle of the relative rotation) or as angles (wrapped).
ROTATION_FIELDS = ("R_des", "attitude")
ANGLE_FIELDS = ("yaw_rad",)
AXES = ("x", "y", "z")


# --------------------------------------------------------------------------------------------
# tolerances and comparison
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Tolerance:
    """|got - expected| <= atol + rtol |expected| per component (angle for rotations)."""

    atol: float
    rtol: float = 0.0

    def allowed(self, expected: float) -> float:
        return self.atol + self.rtol * abs(expected)


#: Default tolerances per (topic, field) (docs/rosbags.md, "Measured mismatch"). Set when the
#: controllers ran on timers and which inputs a tick had seen was a guess; now that every
#: output names its triggering sample, the golden bags replay far inside them (estimator and
#: trajectory generator to 1e-7 or better, the controllers to 3 % of these at most). They
#: are kept as the margin for bags of real flights, and a 10 % gain change still fails. A
#: replay passes with at most ``ReplayReport.max_glitch_fraction`` of its outputs over them
#: (none by more than ``max_glitch_ratio`` times).
DEFAULT_TOLERANCES: dict[tuple[str, str], Tolerance] = {
    (ATT_SP, "f_des_over_m_ned"): Tolerance(0.03),         # m/s^2
    (ATT_SP, "R_des"): Tolerance(0.004),                   # rad
    (WRENCH, "thrust_n"): Tolerance(0.02),                 # N
    (WRENCH, "torque_frd"): Tolerance(0.003),              # N m
    (ODOM, "pos_ned"): Tolerance(1e-6),                    # m
    (ODOM, "vel_ned"): Tolerance(1e-5),                    # m/s
    (ODOM, "attitude"): Tolerance(1e-6),                   # rad
    (ODOM, "omega_frd"): Tolerance(0.05),                  # rad/s (filtered differences of attitudes)
    (TRAJ_SP, "pos_ned"): Tolerance(1e-6),
    (TRAJ_SP, "vel_ned"): Tolerance(1e-5),
    (TRAJ_SP, "acc_ned"): Tolerance(1e-4),
    (TRAJ_SP, "yaw_rad"): Tolerance(1e-6),
    (TRAJ_SP, "yaw_rate_rad_s"): Tolerance(1e-5),
    (FOLD_SP, "alpha_rad"): Tolerance(1e-6),
    (FOLD_SP, "alpha_rate_rad_s"): Tolerance(1e-5),
}


@dataclass
class Check:
    """One compared component of one output message."""

    topic: str
    t: float
    field: str
    expected: Any
    got: Any
    error: float
    allowed: float

    @property
    def ok(self) -> bool:
        return self.error <= self.allowed

    @staticmethod
    def shown(v):
        """Rotation matrices are shown as quaternions (x, y, z, w)."""
        a = np.asarray(v) if isinstance(v, (list, tuple, np.ndarray)) else None
        if a is not None and a.shape == (3, 3):
            return Rotation.from_matrix(a).as_quat()
        return v

    def text(self) -> str:
        def fmt(v):
            v = self.shown(v)
            if isinstance(v, (list, tuple, np.ndarray)):
                return "[" + ", ".join(f"{float(x):.6g}" for x in v) + "]"
            return f"{float(v):.6g}" if isinstance(v, (int, float, np.floating)) else str(v)
        return (f"{self.topic} t={self.t:.3f} s field {self.field}: expected {fmt(self.expected)}, "
                f"got {fmt(self.got)} (error {self.error:.3g}, allowed {self.allowed:.3g})")


def _rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    c = (np.trace(R_a.T @ R_b) - 1.0) / 2.0
    return float(math.acos(max(-1.0, min(1.0, c))))


def compare_output(topic: str, t: float, expected: dict, got: dict | None,
                   tolerances: dict) -> list[Check]:
    """Checks of every field (vector fields per component) of one output message."""
    if got is None:
        return [Check(topic, t, "<message>", "published", "no output", math.inf, 0.0)]
    checks = []
    for name, exp in expected.items():
        tol = tolerances.get((topic, name), Tolerance(1e-6))
        val = got[name]
        if name in ROTATION_FIELDS:
            err = _rotation_angle(np.asarray(exp), np.asarray(val))
            checks.append(Check(topic, t, name + " (angle)", exp, val, err, tol.allowed(0.0)))
            continue
        e, g = np.atleast_1d(np.asarray(exp, float)), np.atleast_1d(np.asarray(val, float))
        for i in range(len(e)):
            d = g[i] - e[i]
            if name in ANGLE_FIELDS:
                d = (d + math.pi) % (2 * math.pi) - math.pi
            label = name if len(e) == 1 else f"{name}.{AXES[i] if len(e) == 3 else i}"
            checks.append(Check(topic, t, label, float(e[i]), float(g[i]), abs(float(d)), tol.allowed(e[i])))
    return checks


def _score(checks: list[Check]) -> float:
    """Largest error relative to what is allowed (inf for a missing output)."""
    s = 0.0
    for c in checks:
        if c.allowed <= 0.0:
            return math.inf if c.error > 0 else s
        s = max(s, c.error / c.allowed)
    return s


# --------------------------------------------------------------------------------------------
# report
# --------------------------------------------------------------------------------------------

@dataclass
class FieldStats:
    count: int = 0
    max_error: float = 0.0
    sum_sq: float = 0.0
    t_max: float | None = None
    allowed_min: float = math.inf
    exceeded: int = 0

    def add(self, c: Check) -> None:
        self.count += 1
        if math.isfinite(c.error):
            self.sum_sq += c.error ** 2
        if c.error > self.max_error or self.t_max is None:
            self.max_error, self.t_max = max(self.max_error, c.error), c.t
        self.allowed_min = min(self.allowed_min, c.allowed)
        self.exceeded += 0 if c.ok else 1

    @property
    def rms(self) -> float:
        return math.sqrt(self.sum_sq / self.count) if self.count else 0.0


@dataclass
class ReplayReport:
    """What a replay compared, where it first diverged, and per-field error statistics."""

    node: str
    bag: str
    driver: str                                   # "core" or "dds"
    outputs: dict = field(default_factory=dict)   # topic -> {"recorded", "compared", "skipped", "missing"}
    fields: dict = field(default_factory=dict)    # (topic, field) -> FieldStats
    first: Check | None = None
    divergences: int = 0
    alignment: dict = field(default_factory=dict)  # {"ticks", "off_default", "unrecorded", "dropped"}
    notes: list = field(default_factory=list)
    max_missing_fraction: float = 0.02
    #: isolated outputs over tolerance that still pass (unobservable node timing: a stall, a
    #: message the recorder missed); a behaviour change exceeds on many outputs
    max_glitch_fraction: float = 0.005
    max_glitch_ratio: float = 5.0
    #: and the RMS error of every field must stay below this fraction of its tolerance (the
    #: unchanged stack's golden bags stay below 0.003; a small but systematic change does not)
    max_rms_fraction: float = 0.25
    glitches: int = 0
    worst_ratio: float = 0.0

    def add(self, checks: list[Check]) -> None:
        over = [c for c in checks if not c.ok and c.field != "<message>"]
        if over:
            self.glitches += 1
            self.worst_ratio = max(self.worst_ratio, max(c.error / c.allowed if c.allowed > 0 else math.inf
                                                         for c in over))
        for c in checks:
            if c.field == "<message>":
                self.outputs[c.topic]["missing"] += 1
            else:
                self.fields.setdefault((c.topic, c.field), FieldStats()).add(c)
            if not c.ok and c.field != "<message>":
                self.divergences += 1
                if self.first is None:
                    self.first = c

    def missing_fraction(self, topic: str) -> float:
        o = self.outputs[topic]
        return o["missing"] / max(1, o["compared"])

    @property
    def compared(self) -> int:
        return sum(o["compared"] for o in self.outputs.values())

    @property
    def within_glitch_allowance(self) -> bool:
        return (self.glitches <= int(self.max_glitch_fraction * self.compared)
                and self.worst_ratio <= self.max_glitch_ratio)

    def rms_exceeded(self) -> list:
        return [(k, s) for k, s in self.fields.items() if s.rms > self.max_rms_fraction * s.allowed_min]

    @property
    def ok(self) -> bool:
        return (self.compared > 0 and (self.first is None or self.within_glitch_allowance)
                and not self.rms_exceeded()
                and all(self.missing_fraction(t) <= self.max_missing_fraction for t in self.outputs))

    def first_divergence(self) -> str:
        if self.first is not None:
            return self.first.text()
        for (t, f), s in self.rms_exceeded():
            return (f"{t} field {f}: RMS error {s.rms:.3g} over {s.count} outputs exceeds "
                    f"{self.max_rms_fraction:g} x the tolerance {s.allowed_min:.3g} (largest {s.max_error:.3g} "
                    f"at t={s.t_max:.3f} s)")
        for t in self.outputs:
            if self.missing_fraction(t) > self.max_missing_fraction:
                o = self.outputs[t]
                return (f"{t}: the replay produced no output for {o['missing']} of {o['compared']} "
                        f"recorded messages")
        if not sum(o["compared"] for o in self.outputs.values()):
            return "nothing was compared (no recorded outputs of this node in the bag)"
        return "none"

    def summary(self) -> str:
        lines = [f"replay of {self.node} ({self.driver}) on {self.bag}: "
                 f"{'OK' if self.ok else 'DIVERGED'}"]
        for t, o in self.outputs.items():
            lines.append(f"  {t}: {o['recorded']} recorded, {o['compared']} compared, "
                         f"{o['skipped']} skipped (warm-up/outside), {o['missing']} without a replayed output")
        if "off_default" in self.alignment:
            a = self.alignment
            lines.append(f"  input alignment: of {a['ticks']} outputs, {a['off_default']} matched side inputs other "
                         f"than the newest the recorder had received before the triggering sample")
            if a.get("unrecorded") or a.get("dropped"):
                lines.append(f"  triggering samples between them without a recorded output: {a['unrecorded']} "
                             f"replayed (not compared), {a['dropped']} taken as never received by the node")
        lines.append(f"  {'field':42s} {'max error':>11s} {'rms':>11s} {'allowed':>10s} {'over':>5s}  at t")
        for (t, f), s in self.fields.items():
            lines.append(f"  {t + ' ' + f:42s} {s.max_error:11.3g} {s.rms:11.3g} {s.allowed_min:10.3g} "
                         f"{s.exceeded:5d}  {s.t_max if s.t_max is not None else float('nan'):.3f}")
        lines.append(f"  first divergence: {self.first_divergence()}")
        if self.glitches:
            lines.append(f"  outputs over tolerance: {self.glitches} of {self.compared} (worst {self.worst_ratio:.2g}x "
                         f"the tolerance; {'within' if self.within_glitch_allowance else 'beyond'} the allowance of "
                         f"{100 * self.max_glitch_fraction:.1f} % isolated glitches up to {self.max_glitch_ratio:g}x)")
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        f = self.first
        return {
            "node": self.node, "bag": self.bag, "driver": self.driver, "ok": self.ok,
            "outputs": self.outputs, "alignment": self.alignment, "notes": self.notes,
            "first_divergence": None if f is None else {
                "topic": f.topic, "t": f.t, "field": f.field, "expected": _jsonable(Check.shown(f.expected)),
                "got": _jsonable(Check.shown(f.got)), "error": f.error, "allowed": f.allowed},
            "divergences": self.divergences, "outputs_over_tolerance": self.glitches,
            "worst_ratio": self.worst_ratio,
            "fields": {f"{t} {name}": {"count": s.count, "max_error": s.max_error, "rms": s.rms,
                                       "allowed": s.allowed_min, "exceeded": s.exceeded, "t_max": s.t_max}
                       for (t, name), s in self.fields.items()},
        }


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return v




# --------------------------------------------------------------------------------------------
# reading a bag
# --------------------------------------------------------------------------------------------

@dataclass
class Recorded:
    """One recorded message: bag (receive) time, header stamp (bag time if none), CDR, message,
    and ``seq``, its place in the bag (the order the recorder received the messages in: bag
    times are only as fine as the recorder's clock, e.g. 20 ms steps of a 50 Hz /clock)."""

    bag_t: float
    stamp: float
    raw: bytes
    msg: Any
    msgtype: str
    stamp_ns: int = 0
    seq: int = 0

    @property
    def clock_s(self) -> float:
        """The stamp as a node's clock gives it (``nanoseconds * 1e-9``, which can differ in the
        last bit from ``sec + nanosec * 1e-9``: it matters where a timeout is compared)."""
        return self.stamp_ns * 1e-9


def read_topics(bag: str | Path, topics) -> dict[str, list[Recorded]]:
    """Messages of ``topics`` in recording order (per topic: the order they were published)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(bag)
    if not path.exists():
        raise FileNotFoundError(f"bag {path} does not exist")
    wanted = set(topics)
    out: dict[str, list[Recorded]] = {t: [] for t in topics}
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY))
        reader.open()
    except Exception as exc:  # rosbags raises its own error types for broken bags
        raise ValueError(f"{path}: not a readable rosbag2 ({exc})") from None
    try:
        conns = [c for c in reader.connections if c.topic in wanted]
        # messages come sorted by bag time; among equal bag times in the order written
        for seq, (conn, bag_t_ns, raw) in enumerate(reader.messages(connections=conns)):
            msg = reader.deserialize(raw, conn.msgtype)
            hdr = getattr(msg, "header", None)
            ns = hdr.stamp.sec * 1_000_000_000 + hdr.stamp.nanosec if hdr is not None else bag_t_ns
            stamp = hdr.stamp.sec + hdr.stamp.nanosec * 1e-9 if hdr is not None else bag_t_ns * 1e-9
            out[conn.topic].append(Recorded(bag_t_ns * 1e-9, stamp, bytes(raw), msg, conn.msgtype, int(ns), seq))
    finally:
        reader.close()
    return out


# --------------------------------------------------------------------------------------------
# node parameters: the node's own specs, its parameter file and overrides, resolved as it does
# --------------------------------------------------------------------------------------------

def node_specs(node: str, vehicle) -> tuple[ParamSpec, ...]:
    """Every parameter ``node`` declares (the specs the node itself declares)."""
    from morpho_control.params import ESTIMATOR_SPECS, VEHICLE_FILE, attitude_specs, position_specs

    if node == "position_controller":
        return (VEHICLE_FILE,) + position_specs(vehicle)
    if node == "attitude_controller":
        return (VEHICLE_FILE,) + attitude_specs(vehicle)
    if node == "state_estimator":
        return ESTIMATOR_SPECS
    if node == "trajectory_generator":
        from morpho_trajectory.generator import generator_specs

        return generator_specs()
    raise ConfigError("<command line>", "--node", node, f"must be one of {list(NODES)}")


def _parameter_sources(node: str, params_file, overrides) -> list[tuple[str, dict]]:
    from morpho_model.config import load_yaml_mapping
    from morpho_model.paths import config_dir

    if params_file is None:
        candidate = config_dir() / "params" / f"{node}.yaml"
        params_file = candidate if candidate.exists() else None
    sources = []
    if params_file is not None:
        data = load_yaml_mapping(params_file)
        for key in ("/**", node, f"/{node}"):
            block = data.get(key)
            if isinstance(block, dict) and isinstance(block.get("ros__parameters"), dict):
                sources.append((str(params_file), _flatten(block["ros__parameters"])))
    if overrides:
        sources.append(("<overrides>", dict(overrides)))
    return sources


def node_parameters(node: str, params_file: str | Path | None = None, overrides: dict | None = None,
                    vehicle=None) -> dict:
    """The parameters the node runs with: its specs' defaults < ``params_file`` < ``overrides``.

    ``params_file`` is a ROS parameter file (``/**:`` or ``<node>:`` -> ``ros__parameters``);
    default: the shipped ``config/params/<node>.yaml`` (what ``morpho run`` uses). A name the
    node does not declare is a ConfigError naming its source (the node refuses it too); a bad
    value a :class:`~morpho_msgs_py.param_spec.ParameterError` naming source and parameter.
    ``vehicle``: the vehicle the gain defaults come from (default: the one ``vehicle_file``
    names).
    """
    return node_setup(node, params_file, overrides, vehicle=vehicle)[1]


def node_setup(node: str, params_file=None, overrides: dict | None = None, vehicle_file=None, vehicle=None):
    """(vehicle, :func:`node_parameters`) of ``node``; the vehicle is ``vehicle``, else the one
    ``vehicle_file`` names, else the one the node's parameters name."""
    from morpho_control.params import VEHICLE_FILE

    sources = _parameter_sources(node, params_file, overrides)
    if vehicle is None:
        from morpho_model.vehicle import load_vehicle

        if not vehicle_file and node != "state_estimator":
            vehicle_file = resolve(node, (VEHICLE_FILE,), *sources)[0][VEHICLE_FILE.name]
        vehicle = load_vehicle(vehicle_file or None)
    values, unknown = resolve(node, node_specs(node, vehicle), *sources)
    for name, (src, value) in unknown.items():
        raise ConfigError(src, name, value, f"not a parameter of {node} (known: {sorted(values)})")
    return vehicle, values


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, name + "."))
        else:
            out[name] = v
    return out


def parse_overrides(items) -> dict:
    """``["gains.xy.kp=5", "controller=fixed"]`` -> {name: YAML-parsed value}."""
    out = {}
    for item in items or ():
        if "=" not in item:
            raise ConfigError("<command line>", "--param", item, "must be NAME=VALUE")
        k, v = item.split("=", 1)
        out[k.strip()] = yaml.safe_load(v)
    return out


# --------------------------------------------------------------------------------------------
# the controllers: one output per triggering sample (odometry, IMU), computed on arrival
# --------------------------------------------------------------------------------------------

class ControllerModel(abc.ABC):
    """A node that answers each sample of ``trigger_topic`` with one output stamped with the
    sample's stamp, from the newest message of each ``side_topics`` topic it holds."""

    node: str
    output_topic: str
    trigger_topic: str
    side_topics: tuple
    required_inputs: tuple        # no output is expected before the first message of each
    integral_field: str           # output field that is affine in the integral state
    #: side messages stamped in [t - window_s, t + lead_s] around the trigger's stamp t are
    #: the candidates of the alignment search (besides the one held and the default)
    window_s: float = 0.04
    lead_s: float = 0.006

    def __init__(self, vehicle, params: dict):
        self.vehicle, self.params = vehicle, params

    @property
    def input_topics(self) -> tuple:
        return (self.trigger_topic,) + tuple(self.side_topics)

    @abc.abstractmethod
    def make(self):
        """The node's loop, built by the node's own builder from the parameters."""

    @abc.abstractmethod
    def decode_input(self, topic: str, msg):
        """The decoded message as the node's callback passes it on (None: rejected)."""

    @abc.abstractmethod
    def feed(self, core, topic: str, item) -> None:
        """Hand a side input to the loop as the node's callback does."""

    @abc.abstractmethod
    def step(self, core, item) -> dict | None:
        """The loop's answer to one triggering sample (None: the node publishes nothing)."""

    @abc.abstractmethod
    def decode_output(self, msg) -> dict:
        """The compared fields of a recorded output."""

    @abc.abstractmethod
    def get_integral(self, core) -> np.ndarray:
        """The loop's integral state."""

    @abc.abstractmethod
    def set_integral(self, core, value) -> None:
        """Overwrite the loop's integral state."""

    @abc.abstractmethod
    def integral_limit(self) -> float:
        """The anti-windup limit of the integral state."""

    def clone(self, core):
        return copy.deepcopy(core, {id(self.vehicle): self.vehicle})


def _armed_of(msg):
    from morpho_msgs_py.diagnostics import status_values

    armed = status_values(msg).get("armed")
    return None if armed is None else armed == "true"


class PositionModel(ControllerModel):
    """``position_controller``: odometry (trigger) + trajectory setpoint + PX4 armed -> attitude setpoint."""

    node = "position_controller"
    output_topic = ATT_SP
    trigger_topic = ODOM
    side_topics = (TRAJ_SP, PX4_STATUS)
    required_inputs = (ODOM,)          # without setpoints the loop holds position
    integral_field = "f_des_over_m_ned"
    # a trajectory setpoint is stamped with the generator's clock when it is published; the
    # odometry it meets is stamped with the mocap sample's time, older by the mocap latency
    # (and the estimator's delay): a held setpoint can carry a later stamp than the odometry
    lead_s = 0.03

    def make(self):
        from morpho_control.params import build_position_loop

        return build_position_loop(self.vehicle, self.params)

    def decode_input(self, topic, msg):
        from morpho_control.loops import PositionTargets
        from morpho_msgs_py import convert

        try:
            if topic == ODOM:
                o = convert.odometry_from_msg(msg)
                return (o.t, o.pos_ned, o.vel_ned, o.quat_xyzw)
            if topic == TRAJ_SP:
                s = convert.trajectory_setpoint_from_msg(msg)
                return (s.t, PositionTargets(s.pos_ned, s.vel_ned, s.acc_ned, s.yaw_rad))
        except convert.NonFiniteMessage:
            return None
        return _armed_of(msg)

    def feed(self, core, topic, item):
        if item is None:
            return
        if topic == TRAJ_SP:
            core.on_setpoint(*item)
        else:
            core.on_armed(item)

    def step(self, core, item):
        try:
            cmd = core.on_odometry(*item)
        except ValueError:
            cmd = None            # the node logs and publishes nothing
        core.events.clear()
        if cmd is None:
            return None
        return {"R_des": cmd.R_des, "f_des_over_m_ned": cmd.f_des_over_m_ned}

    def decode_output(self, msg):
        from morpho_msgs_py import convert

        sp = convert.attitude_setpoint_from_msg(msg)
        return {"R_des": sp.R_des, "f_des_over_m_ned": sp.f_des_over_m_ned}

    def get_integral(self, core):
        return core.ctrl.e_i.copy()

    def set_integral(self, core, value):
        core.ctrl.e_i = np.asarray(value, float).copy()

    def integral_limit(self):
        return self.vehicle.gains.integral_limit_position_m_s


class AttitudeModel(ControllerModel):
    """``attitude_controller``: IMU (trigger) + attitude setpoint + fold + PX4 armed -> wrench setpoint."""

    node = "attitude_controller"
    output_topic = WRENCH
    trigger_topic = IMU
    side_topics = (ATT_SP, FOLD_STATE, PX4_STATUS)
    required_inputs = (IMU, ATT_SP)    # the fold angle starts at 0
    integral_field = "torque_frd"

    def make(self):
        from morpho_control.params import build_attitude_loop

        return build_attitude_loop(self.vehicle, self.params)

    def decode_input(self, topic, msg):
        from morpho_msgs_py import convert

        try:
            if topic == IMU:
                return convert.imu_from_msg(msg)          # (stamp, q, w, a)
            if topic == ATT_SP:
                sp = convert.attitude_setpoint_from_msg(msg)
                return (sp.t, sp.R_des, sp.f_des_over_m_ned)
            if topic == FOLD_STATE:
                return convert.fold_from_msg(msg)[1]
        except convert.NonFiniteMessage:
            return None
        return _armed_of(msg)

    def feed(self, core, topic, item):
        if item is None:
            return
        if topic == ATT_SP:
            core.on_setpoint(*item)
        elif topic == FOLD_STATE:
            core.on_fold(item)
        else:
            core.on_armed(item)

    def step(self, core, item):
        try:
            cmd = core.on_imu(*item)
        except ValueError:
            cmd = None
        core.events.clear()
        if cmd is None:
            return None
        return {"thrust_n": float(cmd.thrust_n), "torque_frd": np.asarray(cmd.torque_frd, float)}

    def decode_output(self, msg):
        from morpho_msgs_py import convert

        _, thrust, torque = convert.wrench_from_msg(msg)
        return {"thrust_n": thrust, "torque_frd": torque}

    def get_integral(self, core):
        return core.ctrl.e_int.copy()

    def set_integral(self, core, value):
        core.ctrl.e_int = np.asarray(value, float).copy()

    def integral_limit(self):
        return self.vehicle.gains.integral_limit_attitude_rad_s


def controller_model(node: str, vehicle, params: dict) -> ControllerModel:
    return (PositionModel if node == "position_controller" else AttitudeModel)(vehicle, params)


@dataclass
class _Stream:
    topic: str
    items: list
    stamps: np.ndarray
    pub_lo: np.ndarray        # earliest possible publication time (running max of stamps)
    seqs: np.ndarray          # place in the bag (receive order)
    records: list


def _stream(model: ControllerModel, topic: str, recs: list[Recorded]) -> _Stream:
    stamps = np.array([r.stamp for r in recs], float)
    pub_lo = np.maximum.accumulate(stamps) if len(stamps) else stamps
    seqs = np.array([r.seq for r in recs], np.int64)
    return _Stream(topic, [model.decode_input(topic, r.msg) for r in recs], stamps, pub_lo, seqs, recs)


@dataclass
class Step:
    """One triggering sample the replay fed: its index in the trigger stream, the newest side
    message of each side topic the node held (-1: none yet), the recorded output it is
    compared with (None: the bag has none) and whether the replay produced an output."""

    trigger: int
    used: tuple
    record: Recorded | None
    produced: bool


@dataclass
class ControllerReplay:
    """Result of a controller replay: the checks per compared output and every step fed."""

    checks: list                 # list[list[Check]] per compared output
    steps: list                  # list[Step], in order
    off_default: int
    integral0: np.ndarray | None
    unrecorded: int = 0          # samples without a recorded output, replayed
    dropped: int = 0             # samples without a recorded output the node never had


def _received_before(s: _Stream, seq: int) -> int:
    """How many messages of the stream the recorder had received before bag position ``seq``."""
    return int(np.searchsorted(s.seqs, seq, side="left"))


def _item_key(item):
    """A hashable key equal for identical decoded inputs (to try each distinct one once)."""
    if item is None or isinstance(item, (bool, int, float, str)):
        return item
    if isinstance(item, np.ndarray):
        return item.tobytes()
    if isinstance(item, (tuple, list)):
        return tuple(_item_key(x) for x in item)
    if hasattr(item, "__dict__"):
        return tuple(_item_key(x) for x in vars(item).values())
    return repr(item)


def _options(s: _Stream, held: int, default: int, t: float, window_s: float, lead_s: float) -> list[int]:
    """Candidate newest-message indices of one side topic for a sample stamped ``t``: the one
    held, the default, the one before it and the two after it in receive order, and those stamped in
    [t - window_s, t + lead_s]; never older than the one held. Of identical messages in a
    row only the newest is kept."""
    hi = int(np.searchsorted(s.pub_lo, t + lead_s + 1e-7, side="right"))
    lo = max(held, int(np.searchsorted(s.pub_lo, t - window_s, side="left")))
    # a node that processes the sample late has taken side messages the recorder got after it
    near = {i for i in range(default - 1, default + 3) if held <= i < len(s.items)}
    cands = sorted(set(range(lo, hi)) | {held, default} | near)
    out = []
    for i in cands:
        if i < 0:
            out.append(i)
            continue
        if out and out[-1] >= 0 and out[-1] == i - 1 and _item_key(s.items[i]) == _item_key(s.items[i - 1]) \
                and out[-1] not in (held, default):
            out[-1] = i
        else:
            out.append(i)
    return out


def _try(model: ControllerModel, core, streams, held, chosen, item):
    """A clone of ``core`` given the chosen side messages, then the triggering sample."""
    c = model.clone(core)
    for s, h, i in zip(streams, held, chosen):
        if i != h and i >= 0:
            model.feed(c, s.topic, s.items[i])
    return c, model.step(c, item)


class _Pairing:
    """Which recorded output answers which triggering sample: the output of the same stamp;
    of several samples sharing a stamp, in order (when the bag lacks some of their outputs,
    a sample takes the next one only if it reproduces it, or if there are as many outputs
    left as samples)."""

    def __init__(self, trigger: _Stream, outputs: list[Recorded], i0: int, i1: int):
        from collections import Counter, deque

        self.outs: dict[int, deque] = {}
        for r in outputs:
            self.outs.setdefault(r.stamp_ns, deque()).append(r)
        self.left = Counter(trigger.records[i].stamp_ns for i in range(i0, i1 + 1))

    def candidate(self, stamp_ns: int) -> tuple[Recorded | None, bool]:
        """(the next output of this stamp or None, whether the sample must take it)."""
        q = self.outs.get(stamp_ns)
        n = self.left[stamp_ns]
        self.left[stamp_ns] -= 1
        if not q:
            return None, False
        return q[0], len(q) >= n

    def take(self, stamp_ns: int) -> None:
        self.outs[stamp_ns].popleft()


def _trigger_range(trigger: _Stream, outputs: list[Recorded]) -> tuple[int, int] | None:
    """Indices of the first and last triggering samples whose stamp one of ``outputs`` has."""
    stamps = {r.stamp_ns for r in outputs}
    idx = [i for i, r in enumerate(trigger.records) if r.stamp_ns in stamps]
    return (idx[0], idx[-1]) if idx else None


def _search(model: ControllerModel, core, held, streams, trig: Recorded, item, rec: Recorded, tolerances,
            good: float):
    """The side-input alignment that best reproduces ``rec`` for the sample ``trig``, from the
    state (``core``, ``held``): (score, state after, checks, chosen indices, output, default)."""
    default = [max(_received_before(s, trig.seq) - 1, h) for s, h in zip(streams, held)]
    expected = model.decode_output(rec.msg)
    best_c, got = _try(model, core, streams, held, default, item)
    best_chk = compare_output(model.output_topic, rec.stamp, expected, got, tolerances)
    best_sc, best = _score(best_chk), list(default)
    if best_sc > good:
        options = [_options(s, h, d, trig.stamp, model.window_s, model.lead_s)
                   for s, h, d in zip(streams, held, default)]
        trials = sorted(itertools.product(*options),
                        key=lambda c: (sum(abs(a - b) for a, b in zip(c, default)), sum(c)))
        for trial in trials:
            if list(trial) == best:
                continue
            c, g = _try(model, core, streams, held, trial, item)
            chk = compare_output(model.output_topic, rec.stamp, expected, g, tolerances)
            sc = _score(chk)
            if sc < best_sc - 1e-9:
                best_sc, best_c, best_chk, best, got = sc, c, chk, list(trial), g
                if sc <= 1e-6:
                    break
    return best_sc, best_c, best_chk, best, got, default


def _run_controller(model: ControllerModel, trigger: _Stream, streams: list[_Stream], outputs: list[Recorded],
                    tolerances: dict, *, integral0=None, good: float = 0.05) -> ControllerReplay:
    """Replay every triggering sample from the first compared output's to the last one's,
    searching the side-input alignment of each output (module docstring).

    Per side topic the default is the newest message the recorder had received before the
    sample; when it reproduces the output within ``good`` of the tolerance it is taken.
    Otherwise every combination of the candidates (:func:`_options`) is tried, nearest the
    default first, and the best kept. Samples without a recorded output get the default;
    at the next recorded output, the harness also tries the hypothesis that the node never
    received them (its queue overflowed while it was busy, e.g. starting up) and keeps the
    one that reproduces the output better.
    """
    core = model.make()
    if integral0 is not None:
        model.set_integral(core, integral0)
    result = ControllerReplay([], [], 0, integral0)
    rng = _trigger_range(trigger, outputs)
    if rng is None:
        return result
    pairing = _Pairing(trigger, outputs, *rng)
    held = [-1] * len(streams)
    gap = None          # (state, held, steps so far) before the current run of samples without output
    for i in range(rng[0], rng[1] + 1):
        trig, item = trigger.records[i], trigger.items[i]
        rec, must = pairing.candidate(trig.stamp_ns)
        if item is None:               # non-finite: the node rejects it, nothing changes
            continue
        if rec is not None:
            best = _search(model, core, held, streams, trig, item, rec, tolerances, good) + (None,)
            if gap is not None:        # ... or the node never had the samples since the gap began
                alt = _search(model, gap[0], gap[1], streams, trig, item, rec, tolerances, good) + (gap,)
                if alt[0] < 0.9 * best[0] - 1e-6:      # clearly better: not numerical noise
                    best = alt
            sc, c, chk, chosen, got, default, skipped = best
            if must or sc <= 1.0:
                if skipped is not None:
                    result.dropped += len(result.steps) - skipped[2]
                    result.unrecorded -= len(result.steps) - skipped[2]
                    del result.steps[skipped[2]:]
                gap = None
                pairing.take(trig.stamp_ns)
                result.checks.append(chk)
                result.off_default += int(chosen != default)
                core, held = c, chosen         # the node's state after the sample
                result.steps.append(Step(i, tuple(chosen), rec, got is not None))
                continue
            # else: a sample sharing its stamp with the one whose output this is
        if gap is None:
            gap = (model.clone(core), list(held), len(result.steps))
        default = [max(_received_before(s, trig.seq) - 1, h) for s, h in zip(streams, held)]
        for s, h, d in zip(streams, held, default):
            if d != h and d >= 0:
                model.feed(core, s.topic, s.items[d])
        got = model.step(core, item)
        held = default
        result.unrecorded += 1
        result.steps.append(Step(i, tuple(default), None, got is not None))
    return result


def _estimate_integral(model: ControllerModel, trigger: _Stream, streams: list[_Stream],
                       outputs: list[Recorded], *, n: int):
    """Integral state at the first output, one estimate per output of the first ``n``.

    Replays from a zero integral with the default alignment; at each output the integral
    that would reproduce the recorded output, minus what the replay itself has integrated
    since the first output, estimates the initial one.
    """
    core = model.make()
    implied = []
    rng = _trigger_range(trigger, outputs)
    if rng is None:
        return implied
    pairing = _Pairing(trigger, outputs, *rng)
    held = [-1] * len(streams)
    for i in range(rng[0], rng[1] + 1):
        trig, item = trigger.records[i], trigger.items[i]
        rec, _ = pairing.candidate(trig.stamp_ns)
        if item is None:
            continue
        for j, s in enumerate(streams):
            k = _received_before(s, trig.seq) - 1
            if k > held[j]:
                model.feed(core, s.topic, s.items[k])
                held[j] = k
        if rec is not None:
            pairing.take(trig.stamp_ns)
            est = _implied_integral(model, core, item, model.decode_output(rec.msg))
            if est is not None:
                implied.append(est - model.get_integral(core))
        model.step(core, item)
        if len(implied) >= n:
            break
    return implied


def _implied_integral(model: ControllerModel, core, item, expected: dict):
    """The integral state (before this sample) that makes the output match ``expected``.

    The output field ``model.integral_field`` is affine in the integral (until a limit
    clips): three probes give the Jacobian, a least-squares solve the state.
    """
    f = model.integral_field
    base = model.clone(core)
    model.set_integral(base, np.zeros(3))
    y0 = model.step(base, item)
    if y0 is None:
        return None
    y0 = np.asarray(y0[f], float)
    delta = 1e-3 * model.integral_limit()
    J = np.zeros((3, 3))
    for i in range(3):
        probe = model.clone(core)
        e = np.zeros(3)
        e[i] = delta
        model.set_integral(probe, e)
        yi = model.step(probe, item)
        if yi is None:
            return None
        J[:, i] = (np.asarray(yi[f], float) - y0) / delta
    if np.linalg.matrix_rank(J, tol=1e-9) < 3:
        return None
    x, *_ = np.linalg.lstsq(J, np.asarray(expected[f], float) - y0, rcond=None)
    lim = model.integral_limit()
    return np.clip(x, -lim, lim)


def replay_controller(model: ControllerModel, messages: dict[str, list[Recorded]], tolerances: dict,
                      *, t_range=None, warm_start: bool = True, warm_start_ticks: int = 20,
                      report: ReplayReport) -> ControllerReplay:
    """Replay a position or attitude controller; fills ``report``; returns the steps fed."""
    trigger = _stream(model, model.trigger_topic, messages.get(model.trigger_topic, []))
    streams = [_stream(model, t, messages.get(t, [])) for t in model.side_topics]
    recs = messages.get(model.output_topic, [])
    by_topic = {s.topic: s for s in [trigger] + streams}
    # outputs computed from inputs the bag does not have (a recorder that subscribed late, a
    # recording started mid-flight) cannot be replayed: start once every input has appeared
    req = [by_topic[t] for t in model.required_inputs]
    t_inputs = (max(s.stamps[0] for s in req) + model.window_s) if all(len(s.stamps) for s in req) else math.inf
    outputs = [r for r in recs if r.stamp >= t_inputs and (t_range is None or t_range[0] <= r.stamp <= t_range[1])]
    if len(outputs) < len(recs) and t_inputs > (recs[0].stamp if recs else 0.0):
        report.notes.append(f"outputs before t = {t_inputs:.3f} s ({1e3 * model.window_s:.0f} ms after the first "
                            f"message of {', '.join(model.required_inputs)}) are not compared")
    integral0 = None
    if warm_start and outputs:
        implied = _estimate_integral(model, trigger, streams, outputs, n=warm_start_ticks)
        if implied:
            integral0 = np.median(np.array(implied), axis=0)
            report.notes.append("warm start: integral state at the first output inferred as "
                                + np.array2string(integral0, precision=4) + f" from {len(implied)} outputs")
    result = _run_controller(model, trigger, streams, outputs, tolerances, integral0=integral0)
    compared = len(result.checks)
    report.outputs[model.output_topic] = {"recorded": len(recs), "compared": compared,
                                          "skipped": len(recs) - compared, "missing": 0}
    if compared < len(outputs):
        report.notes.append(f"{len(outputs) - compared} outputs have no triggering sample of their stamp in the "
                            f"bag ({model.trigger_topic}): not compared")
    for chk in result.checks:
        report.add(chk)
    report.alignment = {"ticks": compared, "off_default": result.off_default, "unrecorded": result.unrecorded,
                        "dropped": result.dropped}
    return result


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
        from morpho_control.estimator import MocapEstimator

        return MocapEstimator(self.est_params)

    def decode_pose(self, msg):
        from morpho_msgs_py import convert, frames

        try:
            t, pos, q = convert.pose_from_msg(msg)
        except convert.NonFiniteMessage:
            return None
        conv = self.params["mocap_convention"]
        return t, frames.position_to_ned(pos, conv), frames.quat_to_ned_frd(q, conv)

    def decode_fold(self, msg):
        from morpho_msgs_py import convert

        try:
            return convert.fold_from_msg(msg)[1]
        except convert.NonFiniteMessage:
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


def _adopt_state(est, msg, pose_dt_s: float) -> None:
    """Give the filter the state a recorded odometry shows (the estimate at its pose's stamp):
    position, velocity, attitude, rates and the two variances; the position-velocity
    covariance, which the message does not carry, at the filter's steady-state correlation
    for samples ``pose_dt_s`` apart."""
    from morpho_model.frames import quat_xyzw_to_R
    from morpho_msgs_py import convert

    o = convert.odometry_from_msg(msg)
    P = np.array([[est.params.pos_noise_m ** 2, 0.0], [0.0, 1.0]])
    r2 = est.params.pos_noise_m ** 2
    for _ in range(200):                  # the covariance recursion of MocapEstimator.on_pose
        est.P = P
        Pp = est._predict_cov(pose_dt_s)
        k0, k1 = Pp[0, 0] / (Pp[0, 0] + r2), Pp[0, 1] / (Pp[0, 0] + r2)
        P = np.array([[(1 - k0) * Pp[0, 0], (1 - k0) * Pp[0, 1]], [(1 - k0) * Pp[0, 1], Pp[1, 1] - k1 * Pp[0, 1]]])
    rho = P[0, 1] / math.sqrt(P[0, 0] * P[1, 1])
    pv, vv = float(msg.pose.covariance[0]), float(msg.twist.covariance[0])
    est.P = np.array([[pv, rho * math.sqrt(pv * vv)], [rho * math.sqrt(pv * vv), vv]])
    est.pos, est.vel, est.omega = o.pos_ned.copy(), o.vel_ned.copy(), o.omega_frd.copy()
    est.R_body = quat_xyzw_to_R(o.quat_xyzw)


def replay_estimator(model: EstimatorModel, messages: dict[str, list[Recorded]], tolerances: dict, *,
                     t_range=None, warmup_s: float = 0.5, adopt_first: bool = True, lead_s: float = 0.03,
                     window_s: float = 0.06, report: ReplayReport) -> None:
    """Replay the state estimator: each odometry is the estimate at an accepted pose's stamp
    (or a watchdog prediction at its own stamp); the fold angle's alignment is searched
    among the fold states published in [t - ``window_s``, t + ``lead_s``] (a pose arrives
    after its stamp: the mocap latency). The filter starts at the pose of the first recorded
    odometry and, with ``adopt_first``, takes that odometry's state (:func:`_adopt_state`:
    the node had usually been filtering for a while before the bag shows it)."""
    from morpho_control.estimator import STATUS_PREDICTING

    mocap_topic = model.input_topics[0]
    poses = [(r.stamp, model.decode_pose(r.msg)) for r in messages.get(mocap_topic, [])]
    pose_ns = np.array([round(p[0] * 1e9) for p in poses], dtype=np.int64)
    folds = messages.get(FOLD_STATE, [])
    fold_items = [model.decode_fold(r.msg) for r in folds]
    fold_pub = np.maximum.accumulate(np.array([r.stamp for r in folds], float)) if folds else np.zeros(0)
    fold_seq = np.array([r.seq for r in folds], np.int64)
    recs = messages.get(ODOM, [])
    est = model.make()
    pp = pf = 0
    # start at the pose of the first recorded odometry: a node started during the recording
    # initialised its filter there (outputs in the warm-up cover one that ran before)
    t_first = recs[0].stamp if recs else math.inf
    if recs:
        first_ns = round(recs[0].stamp * 1e9)
        hits = np.nonzero(pose_ns == first_ns)[0]
        pp = int(hits[0]) if len(hits) else int(np.searchsorted(pose_ns, first_ns, side="right"))
    counts = {"recorded": len(recs), "compared": 0, "skipped": 0, "missing": 0}
    report.outputs[ODOM] = counts
    ticks = 0
    for r in recs:
        t = r.stamp
        expected = model.decode_output(r.msg)
        t_ns = round(t * 1e9)
        j = None
        hi_p = int(np.searchsorted(pose_ns, t_ns, side="right"))
        for cand in range(hi_p - 1, pp - 1, -1):
            if pose_ns[cand] == t_ns:
                j = cand
                break
        compare = t >= t_first + warmup_s and (t_range is None or t_range[0] <= t <= t_range[1])
        # Hypotheses, most natural first; a later one replaces the best only if it is better
        # by a margin (numerical noise must not steer the alignment). A watchdog tick can
        # coincide with a pose stamp, so the prediction is scored too; poses between the
        # last matched one and j were either rejected by the node (fed) or never reached it
        # (a full subscription queue after a burst: skipped); the fold state is the newest
        # the recorder had received before the pose, or one published around it.
        hyps = []
        if j is not None:
            hi_f = max(int(np.searchsorted(fold_pub, t + lead_s + 1e-7, side="right")), pf)
            lo_f = max(pf, int(np.searchsorted(fold_pub, t - window_s, side="left")))
            arrival = messages[mocap_topic][j].seq       # the recorder's receive order
            d_nf = min(max(int(np.searchsorted(fold_seq, arrival, side="left")), lo_f), hi_f)
            feeds = [range(pp, j + 1)] + ([range(j, j + 1)] if j > pp else [])
            for nf in sorted(range(lo_f, hi_f + 1), key=lambda n: (abs(n - d_nf), n)):
                hyps += [(nf, feed) for feed in feeds]
        hyps.insert(0 if (j is None or j != pp) else len(hyps), (None, None))
        warm = not compare and j is not None and not (adopt_first and ticks)
        if warm:
            # a filter not started from a recorded state: in the warm-up its transient dominates
            # the position and rate errors: a pose event with all poses fed, the fold state
            # chosen by the attitude alone
            hyps = [h for h in hyps if h[0] is not None and h[1] is feeds[0]]
        best = None
        for nf, feed in hyps:
            if nf is None:
                e = est.estimate(r.clock_s)
                got, c = (model.out_of(e) if e.status == STATUS_PREDICTING else None), est
            else:
                c = copy.deepcopy(est)
                for i in range(pf, nf):
                    if fold_items[i] is not None and model.params["marker_on_lower_arm"]:
                        c.set_alpha(fold_items[i])
                ok = False
                for i in feed:
                    if poses[i][1] is None:
                        c.counts["non_finite"] += 1
                        continue
                    ok, _ = c.on_pose(*poses[i][1])
                got = model.out_of(c.estimate(t)) if ok else None
            chk = compare_output(ODOM, t, expected, got, tolerances)
            sc = _score([x for x in chk if x.field.startswith(("attitude", "<"))] if warm else chk)
            if best is None or sc < 0.999 * best[0] - 1e-3:
                best = (sc, nf, c, chk)
        _, nf, est, chk = best
        if nf is not None:
            if ticks == 0 and adopt_first:
                _adopt_state(est, r.msg, float(np.median(np.diff(pose_ns))) * 1e-9 if len(pose_ns) > 1 else 0.01)
                chk = compare_output(ODOM, t, expected, model.out_of(est.estimate(t)), tolerances)
            ticks += 1
            pp, pf = j + 1, nf
        if compare:
            report.add(chk)
            counts["compared"] += 1
        else:
            counts["skipped"] += 1
    report.alignment = {"ticks": ticks}
    if warmup_s > 0:
        report.notes.append(f"estimator warm-up: outputs in the first {warmup_s:.2f} s after the first odometry "
                            "are not compared (the filter forgets its initial state)")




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


def infer_trajectory_start(model: TrajectoryModel, messages: dict[str, list[Recorded]]) -> TrajectoryStart | None:
    """The start (time, odometry position) of the recorded trajectory, from the bag.

    The node starts in a callback (no tick), at ``t_start = status stamp - t_s`` of its first
    ``running`` status (t_s has 1 ms resolution); the take-off starts at the newest odometry
    it had then. The status gives the clock's time at the node's last tick before it, so the
    start lies up to one period before. Of the three odometry messages published from 0.5 s
    before to 20 ms after nearest to the first setpoint (the take-off starts at rest), the
    one whose trajectory matches the first 3 s of recorded setpoints best is taken, with
    t_start scanned in 1 ms steps over that range and refined
    by a bounded scalar fit (trajectory times from the node's MissionClock over the recorded
    ticks: a stall in the first seconds is flown late).
    None when the bag does not contain the start.
    """
    from scipy.optimize import minimize_scalar

    from morpho_msgs_py import convert
    from morpho_msgs_py.diagnostics import status_values

    sps = messages.get(TRAJ_SP, [])
    if not sps:
        return None
    t0 = None
    for r in messages.get(TRAJ_STATUS, []):
        v = status_values(r.msg)
        if v.get("state") == "running" and "t_s" in v:
            t0 = r.stamp - float(v["t_s"])
            break
    first = sps[0].stamp
    period = model.period_s
    if t0 is None or t0 > first + 1e-9:
        t0 = first - 0.5 * period
    if first - t0 > 2.0 * period + 0.05:
        return None                     # the bag starts after the trajectory did
    odo = messages.get(ODOM, [])
    pub = np.maximum.accumulate(np.array([r.stamp for r in odo], float)) if odo else np.zeros(0)
    hi = int(np.searchsorted(pub, t0 + 0.02, side="right"))
    lo = int(np.searchsorted(pub, t0 - 0.5, side="left"))
    if hi == 0:
        return None
    # the take-off starts at rest from the odometry position: the nearest to the first
    # setpoint are the candidates (the node can take long to plan: its odometry is older)
    p_first = _decode_traj_sp(sps[0].msg)["pos_ned"]
    cands = []
    for i in range(min(lo, hi - 1), hi):
        try:
            p = convert.odometry_from_msg(odo[i].msg).pos_ned
        except convert.NonFiniteMessage:
            continue
        cands.append((float(np.linalg.norm(p - p_first)), i, p))
    fit = [r for r in sps if r.stamp <= first + 3.0]
    ts = np.array([r.clock_s for r in fit])
    exp_p = np.array([_decode_traj_sp(r.msg)["pos_ned"] for r in fit])
    exp_v = np.array([_decode_traj_sp(r.msg)["vel_ned"] for r in fit])
    best = None
    # the status reports the clock's time at the node's last tick before it: t0 is the start
    # or up to one period after it (1 ms resolution)
    lo_b, hi_b = max(t0 - period - 0.002, first - 2.0 * period), min(t0 + 0.002, first)
    lo_b = min(lo_b, hi_b - period)      # a first setpoint up to 50 ms late: still a range to scan
    grid = np.linspace(lo_b, hi_b, max(3, int(round((hi_b - lo_b) / 0.001)) + 1))
    step = grid[1] - grid[0]
    for _, i, p in sorted(cands, key=lambda c: c[:2])[:3]:
        try:
            table = model.table(model.trajectory(p))
        except (ValueError, ConfigError):
            continue

        def cost(ts0, table=table):
            s = model.setpoints(table, model.mission_times(TrajectoryStart(ts0, tuple(p)), ts, True)[0])
            return float(np.sum((s["pos_ned"] - exp_p) ** 2) + 1e-2 * np.sum((s["vel_ned"] - exp_v) ** 2))

        costs = [cost(g) for g in grid]         # a scan (the cost has several minima), then a fit
        k = int(np.argmin(costs))
        res = minimize_scalar(cost, bounds=(max(lo_b, grid[k] - step), min(hi_b, grid[k] + step)),
                              method="bounded", options={"xatol": 1e-7})
        x, fun = (float(res.x), float(res.fun)) if res.fun < costs[k] else (float(grid[k]), costs[k])
        if best is None or fun < best[0]:
            best = (fun, TrajectoryStart(x, tuple(float(v) for v in p)))
    return None if best is None else best[1]


def _running_ticks(model: TrajectoryModel, messages, start: TrajectoryStart):
    """Stamps (ns -> s) of the ticks after the start: every tick that published a trajectory
    setpoint, and every fold setpoint tick from half a period after the start on."""
    traj_ns = {r.stamp_ns for r in messages.get(TRAJ_SP, [])}
    ticks = {}
    for topic in (TRAJ_SP, FOLD_SP):
        for r in messages.get(topic, []):
            if (r.stamp_ns in traj_ns and r.stamp >= start.t_s - 0.5 * model.period_s) \
                    or r.stamp >= start.t_s + 0.5 * model.period_s:
                ticks[r.stamp_ns] = r.clock_s          # the node's now, bit for bit
    return dict(sorted(ticks.items()))


def trajectory_paused_s(model: TrajectoryModel, messages, start: TrajectoryStart, t_first: float) -> float:
    """The trajectory time the node's clock had given up to stalls before ``t_first``, from a
    recording that contains the start (what a bag cropped at ``t_first`` needs to be told)."""
    ticks = [t for t in _running_ticks(model, messages, start).values() if t < t_first]
    if not ticks:
        return 0.0
    c = model.clock(start, ticks[0], True)
    for now in ticks:
        c.update(now)
    return c.paused_s


def replay_trajectory(model: TrajectoryModel, messages: dict[str, list[Recorded]], tolerances: dict, *,
                      start: TrajectoryStart | None, t_range=None, report: ReplayReport) -> TrajectoryStart | None:
    """Replay the trajectory generator's setpoint and fold setpoint streams."""
    if start is None:
        start = infer_trajectory_start(model, messages)
    if start is None:
        report.notes.append("the trajectory start is neither in the bag nor given: only the fold "
                            "setpoint before the start can be compared")
        tau_of, table = {}, None
    else:
        report.notes.append(f"trajectory start t = {start.t_s:.4f} s from pos_ned "
                            + np.array2string(np.asarray(start.pos_ned), precision=4)
                            + (f", {start.paused_s:.3f} s paused before the bag" if start.paused_s else ""))
        table = model.table(model.trajectory(start.pos_ned))
        ticks = _running_ticks(model, messages, start)
        all_stamps = [r.stamp for t in (TRAJ_SP, FOLD_SP) for r in messages.get(t, [])]
        contains_start = bool(all_stamps) and min(all_stamps) < start.t_s - 0.5 * model.period_s
        taus, jumps = model.mission_times(start, list(ticks.values()), contains_start)
        tau_of = dict(zip(ticks, taus))
        if jumps:
            report.notes.append(f"the node's clock jumped beyond max_clock_step_s {len(jumps)} times (first "
                                f"{jumps[0][1]:.3f} s at t = {jumps[0][0]:.3f} s): the trajectory paused, as the node's")
    for topic, decode in ((TRAJ_SP, _decode_traj_sp), (FOLD_SP, _decode_fold_sp)):
        recs = messages.get(topic, [])
        counts = {"recorded": len(recs), "compared": 0, "skipped": 0, "missing": 0}
        report.outputs[topic] = counts
        sel = [r for r in recs if t_range is None or t_range[0] <= r.stamp <= t_range[1]]
        counts["skipped"] = len(recs) - len(sel)
        running = [r for r in sel if r.stamp_ns in tau_of]
        pred = model.setpoints(table, [tau_of[r.stamp_ns] for r in running]) if running else None
        index = {id(r): n for n, r in enumerate(running)}
        for r in sel:
            expected = decode(r.msg)
            n = index.get(id(r))
            if n is not None:
                got = {k: pred[k][n] for k in expected}
            elif topic == TRAJ_SP:
                got = None                    # no setpoints before the start
            else:
                got = {"alpha_rad": model.alpha0, "alpha_rate_rad_s": 0.0}
            report.add(compare_output(topic, r.stamp, expected, got, tolerances))
            counts["compared"] += 1
    return start


# --------------------------------------------------------------------------------------------
# the run context of a bag (which mission, which controller) and the front door
# --------------------------------------------------------------------------------------------

@dataclass
class BagContext:
    """What the bag does not say: how the nodes were configured when it was recorded.

    Read from ``replay.yaml`` next to the bag (golden bags) or from a ``morpho run``
    directory (``metrics.json`` + ``mission.yaml``); every field may be overridden.
    """

    mission_file: Path | None = None
    controller: str | None = None
    trajectory_start: TrajectoryStart | None = None
    window_s: tuple | None = None
    source: str = ""

    @classmethod
    def for_bag(cls, bag: str | Path) -> "BagContext":
        bag = Path(bag)
        run_dir = bag.parent
        side = run_dir / "replay.yaml"
        if side.is_file():
            from morpho_model.config import load_yaml_mapping

            d = load_yaml_mapping(side)
            st = d.get("trajectory_start")
            return cls(mission_file=(run_dir / d["mission"]) if d.get("mission") else None,
                       controller=d.get("controller"),
                       trajectory_start=TrajectoryStart(float(st["t_s"]), tuple(st["pos_ned"]),
                                                        float(st.get("paused_s", 0.0))) if st else None,
                       window_s=tuple(d["window_s"]) if d.get("window_s") else None, source=str(side))
        ctx = cls(source="")
        if (run_dir / "mission.yaml").is_file():
            ctx.mission_file = run_dir / "mission.yaml"
            ctx.source = str(run_dir)
        if (run_dir / "metrics.json").is_file():
            import json

            try:
                ctx.controller = json.loads((run_dir / "metrics.json").read_text()).get("controller")
            except ValueError:
                pass
        return ctx


def replay_bag(bag: str | Path, node: str, *, params_file=None, overrides: dict | None = None,
               mission_file=None, trajectory_start: TrajectoryStart | None = None,
               tolerances: dict | None = None, t_range=None, warm_start: bool = True,
               vehicle_file=None) -> ReplayReport:
    """Replay ``node``'s pure core on ``bag`` and compare; see the module docstring.

    ``overrides`` are node parameters (e.g. ``{"controller": "fixed", "gains.xy.kp": 5.0}``);
    without a ``controller`` override the attitude controller uses the bag's context.
    """
    if node not in NODES:
        raise ConfigError("<command line>", "--node", node, f"must be one of {list(NODES)}")
    ctx = BagContext.for_bag(bag)
    overrides = dict(overrides or {})
    if node == "attitude_controller" and "controller" not in overrides and ctx.controller:
        overrides["controller"] = ctx.controller
    vehicle, params = node_setup(node, params_file, overrides, vehicle_file)
    tol = dict(DEFAULT_TOLERANCES)
    tol.update(tolerances or {})
    report = ReplayReport(node, str(bag), "core")
    inputs, outputs = NODE_TOPICS[node]
    topics = set(inputs) | set(outputs)
    if node == "state_estimator":
        topics.add(params["mocap_topic"])
    if node == "trajectory_generator":
        topics.add(TRAJ_STATUS)
    messages = read_topics(bag, sorted(topics))
    if node in ("position_controller", "attitude_controller"):
        if node == "attitude_controller":
            report.notes.append(f"attitude law: {params['controller']}")
        replay_controller(controller_model(node, vehicle, params), messages, tol, t_range=t_range,
                          warm_start=warm_start, report=report)
    elif node == "state_estimator":
        replay_estimator(EstimatorModel(params), messages, tol, t_range=t_range,
                         warmup_s=0.5 if warm_start else 0.0, adopt_first=warm_start, report=report)
    else:
        from morpho_trajectory.mission import load_mission

        mfile = mission_file or params.get("mission_file") or ctx.mission_file
        if not mfile:
            raise ConfigError("<command line>", "--mission", None,
                              "the trajectory generator replay needs the mission file it flew "
                              "(not in the bag; a morpho run directory has mission.yaml)")
        model = TrajectoryModel(vehicle, load_mission(mfile), params)
        replay_trajectory(model, messages, tol, start=trajectory_start or ctx.trajectory_start,
                          t_range=t_range, report=report)
    return report



# --------------------------------------------------------------------------------------------
# DDS: the real node as a process, fed the recorded inputs one triggering sample at a time
# --------------------------------------------------------------------------------------------

def _param_arg(v) -> str:
    """A value for ``-p name:=value`` (rcl parses it as YAML): strings are quoted."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return "'" + v.replace("'", "''") + "'"
    return str(v)


#: Consecutive triggering samples without the expected output after which a DDS replay
#: gives up (bounds its time).
MAX_SILENT_STEPS = 25
#: /clock is published (the triggering sample's stamp) at most this often, like the simulator's
#: 50 Hz: the node's outputs do not depend on it, only its watchdog timers do.
CLOCK_STEP_S = 0.02


def replay_dds(bag: str | Path, node: str, *, params_file=None, overrides: dict | None = None,
               tolerances: dict | None = None, t_range=None, timeout_s: float = 60.0,
               step_timeout_s: float = 0.5, ack_timeout_s: float = 1.0,
               log_path: str | Path | None = None) -> ReplayReport:
    """Run the real ``node`` process on the bag's inputs over DDS and compare its outputs.

    Supported for the controllers (position_controller, attitude_controller), which compute
    on arrival. The pure replay first decides, per triggering sample, which side inputs the
    node held; the harness then publishes those it has not published yet (the bag's CDR
    bytes), waits until the node has acknowledged them (reliable QoS, up to
    ``ack_timeout_s``: then they are in its reader queues, ahead of the sample), publishes
    the sample and waits for the node's answer (up to ``step_timeout_s``) before the next
    one: "as fast as the node keeps up". Integrators start at zero (a fresh process): use
    bags that start on the ground, before arming (the golden ``hover_a0`` bag does).

    Acknowledgements follow the writer's heartbeats, so this process and the node use the
    stack's Fast DDS profile (20 ms heartbeats, ``config/dds``); with Fast DDS's 3 s default
    a lost sample would hold back the inputs for seconds. Samples whose side inputs were not
    acknowledged in time are counted in the report's notes.
    """
    if node not in ("position_controller", "attitude_controller"):
        raise ConfigError("<command line>", "--node", node,
                          "DDS replay supports position_controller and attitude_controller")
    ctx = BagContext.for_bag(bag)
    overrides = dict(overrides or {})
    if node == "attitude_controller" and "controller" not in overrides and ctx.controller:
        overrides["controller"] = ctx.controller
    vehicle, params = node_setup(node, params_file, overrides)
    tol = dict(DEFAULT_TOLERANCES)
    tol.update(tolerances or {})
    model = controller_model(node, vehicle, params)
    messages = read_topics(bag, sorted(set(model.input_topics) | {model.output_topic}))
    plan = ReplayReport(node, str(bag), "core")
    steps = replay_controller(model, messages, tol, t_range=t_range, warm_start=False, report=plan).steps

    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosbags.typesys import Stores, get_typestore
    from rosgraph_msgs.msg import Clock

    from morpho_msgs_py.convert import sec_to_stamp
    from morpho_msgs_py.qos import qos_for

    from .dds_profile import apply_to_this_process
    from .recorder import message_class

    report = ReplayReport(node, str(bag), "dds")
    recorded = len(messages[model.output_topic])
    compared = sum(1 for s in steps if s.record is not None)
    report.outputs[model.output_topic] = {"recorded": recorded, "compared": compared,
                                          "skipped": recorded - compared, "missing": 0}
    typestore = get_typestore(Stores.ROS2_JAZZY)
    args = [sys.executable, "-m", MODULES[node], "--ros-args"]
    pfile = params_file
    if pfile is None:
        from morpho_model.paths import config_dir

        cand = config_dir() / "params" / f"{node}.yaml"
        pfile = cand if cand.exists() else None
    if pfile is not None:
        args += ["--params-file", str(pfile)]
    if node == "state_estimator":      # the recorded poses, all of them (its default is best effort)
        from morpho_msgs_py.qos import reliable_subscription

        overrides = {**reliable_subscription(model.input_topics[0]), **overrides}
    for k, v in {**overrides, "use_sim_time": True}.items():
        args += ["-p", f"{k}:={_param_arg(v)}"]
    apply_to_this_process()   # this harness (if it has no DDS participant yet) and the node below
    env = dict(os.environ)
    # a private DDS domain: no other test's (or a leftover) node on these topics
    import random

    domain = random.Random().randint(150, 230)
    env["ROS_DOMAIN_ID"] = str(domain)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    env["PYTHONUNBUFFERED"] = "1"
    log = open(log_path, "wb") if log_path else subprocess.DEVNULL
    proc = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    rnode = rclpy.create_node("morpho_replay_harness", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(rnode)
    got: list[bytes] = []
    trigger_recs = messages[model.trigger_topic]
    try:
        pubs = {t: rnode.create_publisher(message_class(messages[t][0].msgtype if messages[t] else
                                                        _TOPIC_TYPES[t]), t, qos_for(t))
                for t in model.input_topics}
        clock_pub = rnode.create_publisher(Clock, "/clock", qos_for("/clock"))
        sub_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
        out_cls = message_class(_TOPIC_TYPES[model.output_topic])
        rnode.create_subscription(out_cls, model.output_topic, lambda data: got.append(data), sub_qos, raw=True)

        def spin(seconds):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=min(0.002, max(0.0, end - time.monotonic())))

        def alive(during):
            if proc.poll() is not None:
                raise RuntimeError(f"{node} exited with code {proc.returncode} during {during}")

        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            spin(0.05)
            alive("start-up")
            if (all(p.get_subscription_count() > 0 for p in pubs.values()) and clock_pub.get_subscription_count() > 0
                    and rnode.count_publishers(model.output_topic) > 0):
                break
        else:
            raise RuntimeError(f"{node} did not match the harness's topics within {timeout_s:.0f} s")
        spin(0.2)
        side = {t: messages.get(t, []) for t in model.side_topics}
        # the node starts with the newest side input of each topic the first sample met
        ptrs = {t: max(0, i) for t, i in zip(model.side_topics, steps[0].used)} if steps else {}
        silent = 0
        clock_t = -math.inf
        unacked: list[float] = []       # stamps of samples whose side inputs were not acknowledged
        ack_waits: list[float] = []
        for step in steps:
            trig = trigger_recs[step.trigger]
            sent = []
            for t, newest in zip(model.side_topics, step.used):
                for i in range(ptrs[t], newest + 1):     # in order, up to the one the node had seen
                    pubs[t].publish(side[t][i].raw)
                    sent.append(t)
                ptrs[t] = max(ptrs[t], newest + 1)
            if trig.stamp - clock_t >= CLOCK_STEP_S:     # the watchdogs' clock: never ahead of the samples
                clock_t = trig.stamp
                clock_pub.publish(Clock(clock=sec_to_stamp(clock_t)))
            # acknowledged: the side inputs sit in the node's reader queues before the sample
            t_sent = time.monotonic()
            pending = set(sent)
            while pending and time.monotonic() < t_sent + ack_timeout_s:
                pending = {t for t in pending if not pubs[t].wait_for_all_acked(Duration(seconds=0))}
                if pending:
                    executor.spin_once(timeout_sec=0.0005)
            if sent:
                ack_waits.append(time.monotonic() - t_sent)
            if pending:
                unacked.append(trig.stamp)
            before = len(got)
            pubs[model.trigger_topic].publish(trig.raw)
            end = time.monotonic() + (step_timeout_s if step.produced else 0.0)
            while len(got) == before and time.monotonic() < end:
                executor.spin_once(timeout_sec=0.001)
                alive("the replay")
            if step.produced:
                silent = silent + 1 if len(got) == before else 0
            if silent >= MAX_SILENT_STEPS:   # bounded: a node that stopped answering ends the replay
                raise RuntimeError(f"{node} answered none of {silent} samples in a row "
                                   f"(t = {trig.stamp:.3f} s); see its log")
        spin(0.1)
    finally:
        executor.shutdown()
        rnode.destroy_node()
        rclpy.shutdown(context=context)
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
        if log_path:
            log.close()
    answers: dict[int, list] = {}     # stamp (ns) -> the node's outputs of that stamp, in order
    for raw in got:
        msg = typestore.deserialize_cdr(raw, _TOPIC_TYPES[model.output_topic])
        answers.setdefault(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec, []).append(
            model.decode_output(msg))
    taken: dict[int, int] = {}
    for step in steps:
        ns = trigger_recs[step.trigger].stamp_ns
        k = taken.get(ns, 0)
        if step.produced:
            taken[ns] = k + 1
        if step.record is None:
            continue
        mine = answers.get(ns, [])
        out = mine[k] if step.produced and k < len(mine) else None
        report.add(compare_output(model.output_topic, step.record.stamp, model.decode_output(step.record.msg),
                                  out, tol))
    report.alignment = dict(plan.alignment)
    if ack_waits:
        report.notes.append(f"side-input acknowledgement: median {1e3 * float(np.median(ack_waits)):.1f} ms, "
                            f"max {1e3 * max(ack_waits):.1f} ms over {len(ack_waits)} samples")
    if unacked:
        report.notes.append(f"side inputs of {len(unacked)} samples were not acknowledged by the node within "
                            f"{ack_timeout_s:g} s (first at t = {unacked[0]:.3f} s): the node may have "
                            "answered those samples without them; is a Fast DDS profile with a 3 s "
                            f"heartbeat in use ({os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', 'none')})?")
    report.notes.append(f"node process: {' '.join(args[2:])}")
    return report


_TOPIC_TYPES = {
    ODOM: "nav_msgs/msg/Odometry", TRAJ_SP: "trajectory_msgs/msg/MultiDOFJointTrajectory",
    ATT_SP: "trajectory_msgs/msg/MultiDOFJointTrajectory", WRENCH: "geometry_msgs/msg/WrenchStamped",
    IMU: "sensor_msgs/msg/Imu", FOLD_STATE: "sensor_msgs/msg/JointState", FOLD_SP: "sensor_msgs/msg/JointState",
    PX4_STATUS: "diagnostic_msgs/msg/DiagnosticArray", MOCAP: "geometry_msgs/msg/PoseStamped",
}
