"""Rosbag replay regression tests: a node's recorded inputs through its logic, compared with
the outputs recorded in the same bag.

Two drivers share one comparison (:func:`compare_output`, per-topic and per-field
:class:`Tolerance`, a :class:`ReplayReport` with the first divergence and a summary):

* **pure core** (:func:`replay_bag`): the recorded inputs go into the functional core the node
  runs -- :class:`~morpho_control.loops.PositionLoop`, :class:`~morpho_control.loops.AttitudeLoop`
  (adaptive | fixed | allocation), :class:`~morpho_control.estimator.MocapEstimator`, the
  trajectory generator's take-off + sampling -- through the node's own message converters
  (:mod:`morpho_msgs_py.convert`, which read the rosbags-deserialised messages as they read
  rclpy's);
* **DDS** (:func:`replay_dds`): the real node runs as a process with ``use_sim_time``; the
  harness publishes ``/clock`` and the recorded inputs (the bag's CDR bytes, never re-encoded)
  in lock-step with the node's timer and collects what it publishes. This module does not
  import rclpy at load time; only :func:`replay_dds` does.

**Matching outputs to inputs.** A recorded output is stamped with the node's clock at its
timer tick; the inputs it was computed from are not recorded as such. The inputs reach the
recorder and the node at slightly different instants (and a loaded node reads its queue
late), so for each recorded output at ``t`` the harness starts from the newest message of
each input topic the recorder had received by ``t`` and, unless that reproduces the output
(within 5 % of the tolerance), searches the messages published in [t - ``window_s``,
t + ``lead_s``] (``lead_s``: clock skew between processes) for the ones the node had seen. A behaviour change (a gain, a law, a limit)
changes the output for every candidate, so it still diverges; what the search absorbs is
only *which* recorded message the node had seen.

**Unknown initial state.** A bag that starts mid-flight does not show the integrators'
values. With ``warm_start`` (default) the harness infers the integral state of the position
and attitude loops from the first ``warm_start_ticks`` outputs (the output is affine in the
integral: a numeric Jacobian and a median over the ticks) and then replays everything from
the first output with it -- predicting, not tracking. The estimator's filter forgets its
initial state in a few samples: outputs in the first ``estimator_warmup_s`` are not compared.
The trajectory generator needs its start (time and odometry position at the start, which
shape the take-off segment): inferred from the bag when it contains the start, else given
(:class:`TrajectoryStart`, e.g. from a golden bag's ``replay.yaml``).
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


#: Default tolerances per (topic, field), from the residual mismatch measured on the golden
#: bags (docs/rosbags.md, "Measured mismatch"). The estimator and the trajectory generator
#: replay to 1e-7 or better; the controllers' residual comes from inputs the node saw but
#: the recorder did not (and the reverse): 99.9 % of their outputs are within these, and a
#: replay passes with at most ``ReplayReport.max_glitch_fraction`` of its outputs over them
#: (none by more than ``max_glitch_ratio`` times). A 10 % gain change fails.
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
    alignment: dict = field(default_factory=dict)  # {"ticks", "off_default"}
    notes: list = field(default_factory=list)
    max_missing_fraction: float = 0.02
    #: isolated outputs over tolerance that still pass (unobservable node timing: a stall, a
    #: message the recorder missed); a behaviour change exceeds on many outputs
    max_glitch_fraction: float = 0.005
    max_glitch_ratio: float = 5.0
    #: and the RMS error of every field must stay below this fraction of its tolerance (the
    #: unchanged stack stays below 0.15; a small but systematic change does not)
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
            lines.append(f"  input alignment: of {a['ticks']} outputs, {a['off_default']} matched inputs other "
                         f"than the newest the recorder had received by the output's stamp")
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
    """One recorded message: bag (receive) time, header stamp (bag time if none), CDR, message."""

    bag_t: float
    stamp: float
    raw: bytes
    msg: Any
    msgtype: str
    stamp_ns: int = 0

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
        for conn, bag_t_ns, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            hdr = getattr(msg, "header", None)
            ns = hdr.stamp.sec * 1_000_000_000 + hdr.stamp.nanosec if hdr is not None else bag_t_ns
            stamp = hdr.stamp.sec + hdr.stamp.nanosec * 1e-9 if hdr is not None else bag_t_ns * 1e-9
            out[conn.topic].append(Recorded(bag_t_ns * 1e-9, stamp, bytes(raw), msg, conn.msgtype, int(ns)))
    finally:
        reader.close()
    return out


def crop(messages: dict[str, list[Recorded]], t0: float, t1: float) -> dict[str, list[Recorded]]:
    """Messages whose stamp is in [t0, t1]."""
    return {k: [m for m in v if t0 <= m.stamp <= t1] for k, v in messages.items()}


# --------------------------------------------------------------------------------------------
# node parameters (the node's parameter file + overrides, validated like the node does)
# --------------------------------------------------------------------------------------------

def _node_defaults(node: str, vehicle) -> dict:
    """The node's declared parameters and defaults (mirrors its ``declare`` calls)."""
    g = vehicle.gains
    if node == "position_controller":
        d = {"vehicle_file": "", "rate_hz": 100.0, "odometry_timeout_s": 0.1, "setpoint_timeout_s": 0.2}
        for axis, pid in (("xy", g.position_xy), ("z", g.position_z)):
            d.update({f"gains.{axis}.kp": float(pid.kp), f"gains.{axis}.ki": float(pid.ki),
                      f"gains.{axis}.kv": float(pid.kd)})
        return d
    if node == "attitude_controller":
        d = {"vehicle_file": "", "controller": "adaptive", "rate_hz": 250.0, "setpoint_timeout_s": 0.1,
             "imu_timeout_s": 0.05, "failsafe_thrust_fraction": 0.9, "failsafe_descent_mps": 0.5,
             "failsafe_idle_after_s": 10.0}
        for axis, pid in (("roll_pitch", g.attitude_roll_pitch), ("yaw", g.attitude_yaw)):
            d.update({f"gains.{axis}.kp": float(pid.kp), f"gains.{axis}.ki": float(pid.ki),
                      f"gains.{axis}.kd": float(pid.kd)})
        return d
    if node == "state_estimator":
        return {"mocap_topic": "/mocap/pose", "mocap_convention": "enu", "marker_on_lower_arm": True,
                "pos_noise_m": 0.002, "accel_noise_mps2": 4.0, "gate_sigma": 6.0, "jump_m": 0.15,
                "reinit_after": 10, "freeze_samples": 25, "predict_s": 0.02, "stale_s": 0.25,
                "watchdog_rate_hz": 100.0}
    if node == "trajectory_generator":
        return {"vehicle_file": "", "mission_file": "", "world_file": "", "margin_m": 0.03,
                "alpha_rad": -1.0, "rate_hz": 100.0, "auto_start": True, "takeoff_speed_mps": 0.5,
                "takeoff_min_time_s": 3.0}
    raise ConfigError("<command line>", "--node", node, f"must be one of {list(NODES)}")


def node_parameters(node: str, params_file: str | Path | None = None, overrides: dict | None = None,
                    vehicle=None) -> dict:
    """The parameters the node runs with: defaults < ``params_file`` < ``overrides``.

    ``params_file`` is a ROS parameter file (``/**:`` or ``<node>:`` -> ``ros__parameters``);
    default: the shipped ``config/params/<node>.yaml`` (what ``morpho run`` uses). Unknown
    names and values of the wrong type are ConfigErrors naming the file and the parameter.
    """
    from morpho_model.paths import config_dir
    from morpho_model.vehicle import load_vehicle

    vehicle = vehicle if vehicle is not None else load_vehicle()
    params = _node_defaults(node, vehicle)
    if params_file is None:
        candidate = config_dir() / "params" / f"{node}.yaml"
        params_file = candidate if candidate.exists() else None
    sources = []
    if params_file is not None:
        from morpho_model.config import load_yaml_mapping

        data = load_yaml_mapping(params_file)
        for key in ("/**", node, f"/{node}"):
            block = data.get(key)
            if isinstance(block, dict) and isinstance(block.get("ros__parameters"), dict):
                sources.append((str(params_file), _flatten(block["ros__parameters"])))
    if overrides:
        sources.append(("<overrides>", dict(overrides)))
    for src, values in sources:
        for k, v in values.items():
            if k == "use_sim_time":
                continue
            if k not in params:
                if src == "<overrides>":
                    raise ConfigError(src, k, v, f"not a parameter of {node} (known: {sorted(params)})")
                params.setdefault("_unmodelled", {})[k] = v   # passed to a DDS replay's node only
                continue
            default = params[k]
            if isinstance(default, bool):
                ok = isinstance(v, bool)
            elif isinstance(default, (int, float)):
                ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v))
                v = float(v) if ok and isinstance(default, float) else v
            else:
                ok = isinstance(v, str)
            if not ok:
                raise ConfigError(src, k, v, f"must be a {type(default).__name__} like the default {default!r}")
            params[k] = v
    return params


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
# timer-driven nodes: position and attitude controller
# --------------------------------------------------------------------------------------------

class TimerModel(abc.ABC):
    """A node whose output is computed at a fixed-rate tick from the newest inputs."""

    node: str
    output_topic: str
    input_topics: tuple
    integral_fields: str          # output field that is affine in the integral state
    vehicle: Any

    @abc.abstractmethod
    def make(self):
        """Implemented by each node model."""

    @abc.abstractmethod
    def decode_input(self, topic: str, msg):
        """Implemented by each node model."""

    @abc.abstractmethod
    def feed(self, core, topic: str, rx_t: float, item) -> None:
        """Implemented by each node model."""

    @abc.abstractmethod
    def tick(self, core, t: float) -> dict | None:
        """Implemented by each node model."""

    @abc.abstractmethod
    def decode_output(self, msg) -> dict:
        """Implemented by each node model."""

    @abc.abstractmethod
    def get_integral(self, core) -> np.ndarray:
        """Implemented by each node model."""

    @abc.abstractmethod
    def set_integral(self, core, value) -> None:
        """Implemented by each node model."""

    @abc.abstractmethod
    def integral_limit(self) -> float:
        """Implemented by each node model."""

    def clone(self, core):
        return copy.deepcopy(core, {id(self.vehicle): self.vehicle})


def _armed_of(msg):
    from morpho_msgs_py.diagnostics import status_values

    armed = status_values(msg).get("armed")
    return None if armed is None else armed == "true"


class PositionModel(TimerModel):
    """``position_controller``: odometry + trajectory setpoint + PX4 armed -> attitude setpoint."""

    node = "position_controller"
    output_topic = ATT_SP
    input_topics = (ODOM, TRAJ_SP, PX4_STATUS)
    required_inputs = (ODOM,)          # without setpoints the loop holds position
    integral_fields = "f_des_over_m_ned"

    def __init__(self, vehicle, params: dict):
        self.vehicle, self.params = vehicle, params

    def make(self):
        from morpho_control.loops import PositionLoop
        from morpho_control.position import PositionController, PositionGains

        P = self.params
        gains = PositionGains(kp=np.array([P["gains.xy.kp"]] * 2 + [P["gains.z.kp"]]),
                              kv=np.array([P["gains.xy.kv"]] * 2 + [P["gains.z.kv"]]),
                              ki=np.array([P["gains.xy.ki"]] * 2 + [P["gains.z.ki"]]),
                              integral_limit_m_s=self.vehicle.gains.integral_limit_position_m_s)
        return PositionLoop(PositionController(self.vehicle, gains), P["rate_hz"],
                            P["odometry_timeout_s"], P["setpoint_timeout_s"])

    def decode_input(self, topic, msg):
        from morpho_control.loops import PositionTargets
        from morpho_msgs_py import convert

        try:
            if topic == ODOM:
                o = convert.odometry_from_msg(msg)
                return (o.pos_ned, o.vel_ned, o.quat_xyzw)
            if topic == TRAJ_SP:
                s = convert.trajectory_setpoint_from_msg(msg)
                return PositionTargets(s.pos_ned, s.vel_ned, s.acc_ned, s.yaw_rad)
        except convert.NonFiniteMessage:
            return None
        return _armed_of(msg)

    def feed(self, core, topic, rx_t, item):
        if item is None:
            return
        if topic == ODOM:
            core.on_odometry(rx_t, *item)
        elif topic == TRAJ_SP:
            core.on_setpoint(rx_t, item)
        else:
            core.on_armed(item)

    def tick(self, core, t):
        try:
            cmd = core.tick(t)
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


class AttitudeModel(TimerModel):
    """``attitude_controller``: IMU + attitude setpoint + fold + PX4 armed -> wrench setpoint."""

    node = "attitude_controller"
    output_topic = WRENCH
    input_topics = (IMU, ATT_SP, FOLD_STATE, PX4_STATUS)
    required_inputs = (IMU, ATT_SP)    # the fold angle starts at 0
    integral_fields = "torque_frd"

    def __init__(self, vehicle, params: dict):
        from morpho_control.attitude import CONTROLLERS

        if params["controller"] not in CONTROLLERS:
            raise ConfigError("<parameters>", "controller", params["controller"], f"must be one of {list(CONTROLLERS)}")
        self.vehicle, self.params = vehicle, params

    def make(self):
        from morpho_control.attitude import AttitudeController, AttitudeGains
        from morpho_control.loops import AttitudeLoop
        from morpho_model.geometry import effectiveness_matrix

        P = self.params
        rp, y = "gains.roll_pitch.", "gains.yaw."
        gains = AttitudeGains(kp=np.array([P[rp + "kp"]] * 2 + [P[y + "kp"]]),
                              ki=np.array([P[rp + "ki"]] * 2 + [P[y + "ki"]]),
                              kd=np.array([P[rp + "kd"]] * 2 + [P[y + "kd"]]),
                              integral_limit_rad_s=self.vehicle.gains.integral_limit_attitude_rad_s)
        ctrl = AttitudeController(self.vehicle, P["controller"], gains)
        return AttitudeLoop(ctrl, P["rate_hz"], effectiveness_matrix(0.0, self.vehicle),
                            P["setpoint_timeout_s"], P["imu_timeout_s"], P["failsafe_thrust_fraction"],
                            P["failsafe_descent_mps"], failsafe_idle_after_s=P["failsafe_idle_after_s"])

    def decode_input(self, topic, msg):
        from morpho_msgs_py import convert

        try:
            if topic == IMU:
                stamp, q, w, a = convert.imu_from_msg(msg)
                return (q, w, a, stamp)
            if topic == ATT_SP:
                sp = convert.attitude_setpoint_from_msg(msg)
                return (sp.R_des, sp.f_des_over_m_ned)
            if topic == FOLD_STATE:
                return convert.fold_from_msg(msg)[1]
        except convert.NonFiniteMessage:
            return None
        return _armed_of(msg)

    def feed(self, core, topic, rx_t, item):
        if item is None:
            return
        if topic == IMU:
            q, w, a, stamp = item
            core.on_imu(rx_t, q, w, a, stamp_s=stamp)     # as the node: the safe output integrates by stamp
        elif topic == ATT_SP:
            core.on_setpoint(rx_t, *item)
        elif topic == FOLD_STATE:
            core.on_fold(item)
        else:
            core.on_armed(item)

    def tick(self, core, t):
        try:
            cmd = core.tick(t)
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


@dataclass
class _Stream:
    topic: str
    items: list
    stamps: np.ndarray
    pub_lo: np.ndarray        # earliest possible publication time (running max of stamps)
    records: list
    rx_by: np.ndarray         # latest receive time: the bag time (running max)


def _stream(model: TimerModel, topic: str, recs: list[Recorded]) -> _Stream:
    stamps = np.array([r.stamp for r in recs], float)
    pub_lo = np.maximum.accumulate(stamps) if len(stamps) else stamps
    bag_t = np.array([r.bag_t for r in recs], float)
    rx_by = np.maximum.accumulate(bag_t) if len(bag_t) else bag_t
    return _Stream(topic, [model.decode_input(topic, r.msg) for r in recs], stamps, pub_lo, recs, rx_by)


@dataclass
class TimerReplay:
    """Result of a timer-node replay: the checks and, per output, the index of the newest
    message of each input topic the matched computation used (-1: none yet)."""

    checks: list                 # list[list[Check]] per output
    used: list                   # per output: tuple of message indices per input topic
    off_default: int
    integral0: np.ndarray | None
    records: list = field(default_factory=list)   # the recorded outputs compared, in order


def _published(s: _Stream, t: float) -> int:
    """How many messages of the stream were (at the earliest) published by ``t``."""
    return int(np.searchsorted(s.pub_lo, t + 1e-7, side="right"))


def _received(s: _Stream, t: float) -> int:
    """How many messages the recorder had received by ``t`` (its clock; the default guess of
    what the node had received: both subscribe to the same publishers)."""
    return int(np.searchsorted(s.rx_by, t + 1e-7, side="right"))


def _choose(model: TimerModel, core, streams, cur, default, cands, prev_t, t, expected, tolerances):
    """Evaluate one alignment: a clone of ``core`` given the chosen newest messages, ticked."""
    c = model.clone(core)
    for s, held, i in zip(streams, cur, default if cands is None else cands):
        if i != held and i >= 0:
            model.feed(c, s.topic, min(max(s.stamps[i], prev_t), t), s.items[i])
    got = model.tick(c, t)
    chk = compare_output(model.output_topic, t, expected, got, tolerances)
    return _score(chk), c, chk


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
    """Candidate newest-message indices of one input topic for a tick at ``t``: the one held,
    the default, and those published in [t - window_s, t + lead_s]; of identical messages in
    a row only the newest (freshest) is kept."""
    hi = _published(s, t + lead_s)
    lo = max(held, int(np.searchsorted(s.pub_lo, t - window_s, side="left")))
    cands = sorted(set(range(lo, hi)) | {held, default})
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


def _run_timer(model: TimerModel, streams: list[_Stream], outputs: list[tuple[float, dict]],
               tolerances: dict, *, lead_s: float, window_s: float, integral0=None,
               good: float = 0.05) -> TimerReplay:
    """Replay ``outputs`` in order, searching the input alignment of each (module docstring).

    Per input topic the default is the newest message the recorder had received by ``t``;
    when it reproduces the output within ``good`` of the tolerance it is taken. Otherwise
    the candidates are the message held so far and those published in
    [t - ``window_s``, t + ``lead_s``] (never older than the one held: a node never
    un-receives a message, and an older ``armed`` status would reset the integrators);
    every combination is tried, nearest the default first, and the best kept.
    """
    core = model.make()
    if integral0 is not None:
        model.set_integral(core, integral0)
    cur = [-1] * len(streams)
    prev_t = -math.inf
    checks_all, used, off_default = [], [], 0
    for t, expected in outputs:
        default = [max(_received(s, t) - 1, h) for s, h in zip(streams, cur)]
        best_sc, best_c, best_chk = _choose(model, core, streams, cur, default, None, prev_t, t,
                                            expected, tolerances)
        best = list(default)
        if best_sc > good:
            options = [_options(s, h, d, t, window_s, lead_s) for s, h, d in zip(streams, cur, default)]
            trials = sorted(itertools.product(*options),
                            key=lambda c: (sum(abs(a - b) for a, b in zip(c, default)), sum(c)))
            for trial in trials:
                if list(trial) == best:
                    continue
                sc, c, chk = _choose(model, core, streams, cur, None, trial, prev_t, t, expected, tolerances)
                if sc < best_sc - 1e-9:
                    best_sc, best_c, best_chk, best = sc, c, chk, list(trial)
                    if sc <= 1e-6:
                        break
        off_default += int(best != default)
        core, cur = best_c, best   # the chosen candidate has ticked: the node's state after t
        checks_all.append(best_chk)
        used.append(tuple(best))
        prev_t = t
    return TimerReplay(checks_all, used, off_default, integral0)


def _estimate_integral(model: TimerModel, streams: list[_Stream], outputs, *, n: int):
    """Integral state at the first output, one estimate per output of the first ``n``.

    Replays from a zero integral with the default alignment (newest inputs published by
    the tick); at each tick the integral that would reproduce the recorded output, minus
    what the replay itself has integrated since the first tick, estimates the initial one.
    """
    core = model.make()
    cur = [-1] * len(streams)
    prev_t = -math.inf
    implied = []
    for t, expected in outputs:
        for j, s in enumerate(streams):
            i = _received(s, t) - 1
            if i > cur[j]:
                model.feed(core, s.topic, min(max(s.stamps[i], prev_t), t), s.items[i])
                cur[j] = i
        est = _implied_integral(model, core, t, expected)
        if est is not None:
            implied.append(est - model.get_integral(core))
        model.tick(core, t)
        prev_t = t
        if len(implied) >= n:
            break
    return implied


def _implied_integral(model: TimerModel, core, t: float, expected: dict):
    """The integral state (before this tick) that makes the tick's output match ``expected``.

    The output field ``model.integral_fields`` is affine in the integral (until a limit
    clips): three probes give the Jacobian, a least-squares solve the state.
    """
    f = model.integral_fields
    base = model.clone(core)
    model.set_integral(base, np.zeros(3))
    y0 = model.tick(base, t)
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
        yi = model.tick(probe, t)
        if yi is None:
            return None
        J[:, i] = (np.asarray(yi[f], float) - y0) / delta
    if np.linalg.matrix_rank(J, tol=1e-9) < 3:
        return None
    x, *_ = np.linalg.lstsq(J, np.asarray(expected[f], float) - y0, rcond=None)
    lim = model.integral_limit()
    return np.clip(x, -lim, lim)


def replay_timer_node(model: TimerModel, messages: dict[str, list[Recorded]], tolerances: dict,
                      *, t_range=None, lead_s: float = 0.006, window_s: float = 0.04, warm_start: bool = True,
                      warm_start_ticks: int = 20, report: ReplayReport) -> TimerReplay:
    """Replay a position or attitude controller; fills ``report``; returns the alignment."""
    streams = [_stream(model, t, messages.get(t, [])) for t in model.input_topics]
    recs = messages.get(model.output_topic, [])
    outputs = []
    compared_recs = []
    skipped = 0
    # outputs computed from inputs the bag does not have (a recorder that subscribed late, a
    # recording started mid-flight) cannot be replayed: start once every input has appeared
    req = [s for s in streams if s.topic in model.required_inputs]
    t_inputs = (max(s.stamps[0] for s in req) + window_s) if all(len(s.stamps) for s in req) else math.inf
    for r in recs:
        if (t_range is not None and not (t_range[0] <= r.stamp <= t_range[1])) or r.stamp < t_inputs:
            skipped += 1
            continue
        outputs.append((r.clock_s, model.decode_output(r.msg)))
        compared_recs.append(r)
    if skipped and t_inputs > (recs[0].stamp if recs else 0.0):
        report.notes.append(f"outputs before t = {t_inputs:.3f} s ({1e3 * window_s:.0f} ms after the first message "
                            f"of {', '.join(model.required_inputs)}) are not compared")
    report.outputs[model.output_topic] = {"recorded": len(recs), "compared": len(outputs),
                                          "skipped": skipped, "missing": 0}
    integral0 = None
    if warm_start and outputs:
        implied = _estimate_integral(model, streams, outputs, n=warm_start_ticks)
        if implied:
            integral0 = np.median(np.array(implied), axis=0)
            report.notes.append("warm start: integral state at the first output inferred as "
                                + np.array2string(integral0, precision=4) + f" from {len(implied)} outputs")
    result = _run_timer(model, streams, outputs, tolerances, lead_s=lead_s, window_s=window_s,
                         integral0=integral0)
    result.records = compared_recs
    for chk in result.checks:
        report.add(chk)
    report.alignment = {"ticks": len(outputs), "off_default": result.off_default}
    return result


# --------------------------------------------------------------------------------------------
# the state estimator (event-driven: one odometry per accepted mocap pose, plus predictions)
# --------------------------------------------------------------------------------------------

class EstimatorModel:
    node = "state_estimator"
    output_topic = ODOM

    def __init__(self, params: dict):
        from morpho_control.estimator import EstimatorParams

        P = params
        self.params = P
        self.est_params = EstimatorParams(
            pos_noise_m=P["pos_noise_m"], accel_noise_mps2=P["accel_noise_mps2"], gate_sigma=P["gate_sigma"],
            jump_m=P["jump_m"], reinit_after=int(P["reinit_after"]), freeze_samples=int(P["freeze_samples"]),
            predict_s=P["predict_s"], stale_s=P["stale_s"])
        self.input_topics = (P["mocap_topic"], FOLD_STATE)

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


def replay_estimator(model: EstimatorModel, messages: dict[str, list[Recorded]], tolerances: dict, *,
                     t_range=None, warmup_s: float = 0.5, lead_s: float = 0.03, window_s: float = 0.06,
                     report: ReplayReport) -> None:
    """Replay the state estimator: each odometry is the estimate at an accepted pose's stamp
    (or a watchdog prediction at its own stamp); the fold angle's alignment is searched
    among the fold states published in [t - ``window_s``, t + ``lead_s``] (a pose arrives
    after its stamp: the mocap latency)."""
    from morpho_control.estimator import STATUS_PREDICTING

    mocap_topic = model.input_topics[0]
    poses = [(r.stamp, model.decode_pose(r.msg)) for r in messages.get(mocap_topic, [])]
    pose_ns = np.array([round(p[0] * 1e9) for p in poses], dtype=np.int64)
    folds = messages.get(FOLD_STATE, [])
    fold_items = [model.decode_fold(r.msg) for r in folds]
    fold_pub = np.maximum.accumulate(np.array([r.stamp for r in folds], float)) if folds else np.zeros(0)
    fold_rx = np.maximum.accumulate(np.array([r.bag_t for r in folds], float)) if folds else np.zeros(0)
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
        # the recorder had when the pose arrived, or one published around it.
        hyps = []
        if j is not None:
            hi_f = max(int(np.searchsorted(fold_pub, t + lead_s + 1e-7, side="right")), pf)
            lo_f = max(pf, int(np.searchsorted(fold_pub, t - window_s, side="left")))
            arrival = messages[mocap_topic][j].bag_t
            d_nf = min(max(int(np.searchsorted(fold_rx, arrival + 1e-7, side="right")), lo_f), hi_f)
            feeds = [range(pp, j + 1)] + ([range(j, j + 1)] if j > pp else [])
            for nf in sorted(range(lo_f, hi_f + 1), key=lambda n: (abs(n - d_nf), n)):
                hyps += [(nf, feed) for feed in feeds]
        hyps.insert(0 if (j is None or j != pp) else len(hyps), (None, None))
        warm = not compare and j is not None
        if warm:
            # in the warm-up the filter's transient dominates the position and rate errors:
            # a pose event with all poses fed, the fold state chosen by the attitude alone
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
# the trajectory generator (deterministic given the mission and its start)
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class TrajectoryStart:
    """When the trajectory generator started and the odometry position it took off from."""

    t_s: float
    pos_ned: tuple

    def to_dict(self) -> dict:
        return {"t_s": float(self.t_s), "pos_ned": [float(x) for x in self.pos_ned]}


class TrajectoryModel:
    node = "trajectory_generator"

    def __init__(self, vehicle, mission, params: dict):
        from morpho_trajectory.mission import resolved_yaw_alpha

        self.vehicle, self.params = vehicle, params
        if params["alpha_rad"] >= 0.0:
            mission = mission.with_default_alpha(params["alpha_rad"])
        self.mission = mission
        _, alphas = resolved_yaw_alpha(mission, vehicle.fold.alpha_min_rad)
        self.alpha0 = float(alphas[0])

    def trajectory(self, pos_ned):
        from morpho_trajectory.takeoff import with_takeoff
        from morpho_trajectory.trajectory import solve_mission

        m = with_takeoff(self.mission, np.asarray(pos_ned, float), self.params["takeoff_speed_mps"],
                         self.params["takeoff_min_time_s"], self.vehicle.fold.alpha_min_rad)
        return solve_mission(m, self.vehicle)

    def takeoff_duration(self, pos_ned) -> float:
        """Length of the take-off segment from ``pos_ned`` (the mission proper starts then)."""
        from morpho_trajectory.takeoff import with_takeoff

        m = with_takeoff(self.mission, np.asarray(pos_ned, float), self.params["takeoff_speed_mps"],
                         self.params["takeoff_min_time_s"], self.vehicle.fold.alpha_min_rad)
        return float(m.waypoints[1].t)

    @staticmethod
    def setpoints(traj, t_start: float, ts: np.ndarray) -> dict:
        """What the node publishes at ticks ``ts``: samples, held (zero rates) after the end."""
        ts = np.asarray(ts, float)
        tau = ts - t_start
        dur = traj.duration_s
        s = traj.sample_many(np.minimum(tau, dur))
        hold = tau >= dur
        z = (~hold)[:, None]
        return {"pos_ned": s["pos_ned"], "vel_ned": s["vel_ned"] * z, "acc_ned": s["acc_ned"] * z,
                "yaw_rad": s["yaw_rad"], "yaw_rate_rad_s": s["yaw_rate_rad_s"] * (~hold),
                "alpha_rad": s["alpha_rad"], "alpha_rate_rad_s": s["alpha_rate_rad_s"] * (~hold)}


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
    it had then. Among the odometry messages published from 100 ms before to 20 ms after,
    the one whose trajectory matches the first 3 s of recorded setpoints best is taken, and
    t_start is refined within +/- 2 ms by a bounded scalar fit. None when the bag does not
    contain the start.
    """
    from scipy.optimize import minimize_scalar

    sps = messages.get(TRAJ_SP, [])
    if not sps:
        return None
    t0 = None
    for r in messages.get(TRAJ_STATUS, []):
        from morpho_msgs_py.diagnostics import status_values

        v = status_values(r.msg)
        if v.get("state") == "running" and "t_s" in v:
            t0 = r.stamp - float(v["t_s"])
            break
    first = sps[0].stamp
    if t0 is None or t0 > first + 1e-9:
        t0 = first - 0.5 / model.params["rate_hz"]
    if first - t0 > 2.0 / model.params["rate_hz"] + 0.05:
        return None                     # the bag starts after the trajectory did
    odo = messages.get(ODOM, [])
    pub = np.maximum.accumulate(np.array([r.stamp for r in odo], float)) if odo else np.zeros(0)
    hi = int(np.searchsorted(pub, t0 + 0.02, side="right"))
    lo = int(np.searchsorted(pub, t0 - 0.1, side="left"))
    if hi == 0:
        return None
    ts = np.array([r.stamp for r in sps if r.stamp <= first + 3.0])
    exp_p = np.array([_decode_traj_sp(r.msg)["pos_ned"] for r in sps[:len(ts)]])
    exp_v = np.array([_decode_traj_sp(r.msg)["vel_ned"] for r in sps[:len(ts)]])
    best = None
    lo_b, hi_b = max(t0 - 0.002, first - 2.0 / model.params["rate_hz"]), min(t0 + 0.002, first)
    for i in range(min(lo, hi - 1), hi):
        from morpho_msgs_py import convert

        try:
            p = convert.odometry_from_msg(odo[i].msg).pos_ned
            traj = model.trajectory(p)
        except (ValueError, ConfigError):
            continue

        def cost(ts0, traj=traj):
            s = model.setpoints(traj, ts0, ts)
            return float(np.sum((s["pos_ned"] - exp_p) ** 2) + 1e-2 * np.sum((s["vel_ned"] - exp_v) ** 2))

        res = minimize_scalar(cost, bounds=(lo_b, hi_b), method="bounded", options={"xatol": 1e-7})
        if best is None or res.fun < best[0]:
            best = (res.fun, TrajectoryStart(float(res.x), tuple(float(x) for x in p)))
    return None if best is None else best[1]


def replay_trajectory(model: TrajectoryModel, messages: dict[str, list[Recorded]], tolerances: dict, *,
                      start: TrajectoryStart | None, t_range=None, report: ReplayReport) -> TrajectoryStart | None:
    """Replay the trajectory generator's setpoint and fold setpoint streams."""
    if start is None:
        start = infer_trajectory_start(model, messages)
    if start is None:
        report.notes.append("the trajectory start is neither in the bag nor given: only the fold "
                            "setpoint before the start can be compared")
    else:
        report.notes.append(f"trajectory start t = {start.t_s:.4f} s from pos_ned "
                            + np.array2string(np.asarray(start.pos_ned), precision=4))
    traj = model.trajectory(start.pos_ned) if start is not None else None
    for topic, decode in ((TRAJ_SP, _decode_traj_sp), (FOLD_SP, _decode_fold_sp)):
        recs = messages.get(topic, [])
        counts = {"recorded": len(recs), "compared": 0, "skipped": 0, "missing": 0}
        report.outputs[topic] = counts
        sel = [r for r in recs if t_range is None or t_range[0] <= r.stamp <= t_range[1]]
        counts["skipped"] = len(recs) - len(sel)
        ts = np.array([r.stamp for r in sel])
        before = np.ones(len(ts), bool) if start is None else ts < start.t_s
        pred = model.setpoints(traj, start.t_s, ts) if (traj is not None and len(ts)) else None
        for n, r in enumerate(sel):
            expected = decode(r.msg)
            if before[n]:
                if topic == TRAJ_SP:
                    got = None                    # no setpoints before the start
                else:
                    got = {"alpha_rad": model.alpha0, "alpha_rate_rad_s": 0.0}
            else:
                got = {k: pred[k][n] for k in expected}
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
                       trajectory_start=TrajectoryStart(float(st["t_s"]), tuple(st["pos_ned"])) if st else None,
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
    from morpho_model.vehicle import load_vehicle

    if node not in NODES:
        raise ConfigError("<command line>", "--node", node, f"must be one of {list(NODES)}")
    ctx = BagContext.for_bag(bag)
    overrides = dict(overrides or {})
    if node == "attitude_controller" and "controller" not in overrides and ctx.controller:
        overrides["controller"] = ctx.controller
    vfile = vehicle_file or overrides.get("vehicle_file") or None
    vehicle = load_vehicle(vfile)
    params = node_parameters(node, params_file, overrides, vehicle)
    tol = dict(DEFAULT_TOLERANCES)
    tol.update(tolerances or {})
    report = ReplayReport(node, str(bag), "core")
    if params.get("_unmodelled"):
        report.notes.append(f"parameters not modelled by the core replay (the node may use them): "
                            f"{params['_unmodelled']}")
    inputs, outputs = NODE_TOPICS[node]
    topics = set(inputs) | set(outputs)
    if node == "state_estimator":
        topics.add(params["mocap_topic"])
    if node == "trajectory_generator":
        topics.add(TRAJ_STATUS)
    messages = read_topics(bag, sorted(topics))
    if node == "position_controller":
        replay_timer_node(PositionModel(vehicle, params), messages, tol, t_range=t_range,
                          warm_start=warm_start, report=report)
    elif node == "attitude_controller":
        report.notes.append(f"attitude law: {params['controller']}")
        replay_timer_node(AttitudeModel(vehicle, params), messages, tol, t_range=t_range,
                          warm_start=warm_start, report=report)
    elif node == "state_estimator":
        replay_estimator(EstimatorModel(params), messages, tol, t_range=t_range,
                         warmup_s=0.5 if warm_start else 0.0, report=report)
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
# DDS: the real node as a process, the recorded inputs published in lock-step
# --------------------------------------------------------------------------------------------

def _param_arg(v) -> str:
    """A value for ``-p name:=value`` (rcl parses it as YAML): strings are quoted."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return "'" + v.replace("'", "''") + "'"
    return str(v)


#: Consecutive ticks without an output after which a DDS replay gives up (bounds its time).
MAX_SILENT_TICKS = 25


def replay_dds(bag: str | Path, node: str, *, params_file=None, overrides: dict | None = None,
               tolerances: dict | None = None, t_range=None, timeout_s: float = 60.0,
               tick_timeout_s: float = 0.5, ack_timeout_s: float = 1.0,
               log_path: str | Path | None = None) -> ReplayReport:
    """Run the real ``node`` process on the bag's inputs over DDS and compare its outputs.

    Supported for the timer-driven nodes (position_controller, attitude_controller). The pure
    replay first decides, per recorded output, which input messages the node had consumed;
    the harness then publishes exactly those (the bag's CDR bytes), then ``/clock`` = the
    output's stamp, and waits for the node's output before the next tick ("as fast as the
    node keeps up"). Integrators start at zero (a fresh process): use bags that start on the
    ground, before arming (the golden ``hover_a0`` bag does).

    Lock-step needs the inputs in the node's DDS reader queues before ``/clock`` releases its
    timer: the harness waits, up to ``ack_timeout_s``, until the node has acknowledged them
    (reliable QoS). Acknowledgements follow the writer's heartbeats, so this process and the
    node use the stack's Fast DDS profile (20 ms heartbeats, ``config/dds``); with Fast DDS's
    3 s default a lost sample would hold back the inputs for seconds. Ticks whose inputs were
    not acknowledged in time are counted in the report's notes.
    """
    if node not in ("position_controller", "attitude_controller"):
        raise ConfigError("<command line>", "--node", node,
                          "DDS replay supports position_controller and attitude_controller")
    from morpho_model.vehicle import load_vehicle

    ctx = BagContext.for_bag(bag)
    overrides = dict(overrides or {})
    if node == "attitude_controller" and "controller" not in overrides and ctx.controller:
        overrides["controller"] = ctx.controller
    vehicle = load_vehicle(overrides.get("vehicle_file") or None)
    params = node_parameters(node, params_file, overrides, vehicle)
    tol = dict(DEFAULT_TOLERANCES)
    tol.update(tolerances or {})
    model = PositionModel(vehicle, params) if node == "position_controller" else AttitudeModel(vehicle, params)
    messages = read_topics(bag, sorted(set(model.input_topics) | {model.output_topic}))
    plan = ReplayReport(node, str(bag), "core")
    alignment = replay_timer_node(model, messages, tol, t_range=t_range, warm_start=False, report=plan)
    outs = alignment.records

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosbags.typesys import Stores, get_typestore
    from rosgraph_msgs.msg import Clock

    from morpho_msgs_py.convert import sec_to_stamp
    from morpho_msgs_py.qos import qos_for

    from .recorder import message_class

    report = ReplayReport(node, str(bag), "dds")
    report.outputs[model.output_topic] = {"recorded": len(messages[model.output_topic]), "compared": len(outs),
                                          "skipped": len(messages[model.output_topic]) - len(outs), "missing": 0}
    typestore = get_typestore(Stores.ROS2_JAZZY)
    args = [sys.executable, "-m", MODULES[node], "--ros-args"]
    pfile = params_file
    if pfile is None:
        from morpho_model.paths import config_dir

        cand = config_dir() / "params" / f"{node}.yaml"
        pfile = cand if cand.exists() else None
    if pfile is not None:
        args += ["--params-file", str(pfile)]
    for k, v in {**overrides, "use_sim_time": True}.items():
        args += ["-p", f"{k}:={_param_arg(v)}"]
    from .dds_profile import apply_to_this_process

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
    got: list[tuple[float, bytes]] = []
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

        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            spin(0.05)
            if proc.poll() is not None:
                raise RuntimeError(f"{node} exited with code {proc.returncode} during start-up")
            if (all(p.get_subscription_count() > 0 for p in pubs.values()) and clock_pub.get_subscription_count() > 0
                    and rnode.count_publishers(model.output_topic) > 0):
                break
        else:
            raise RuntimeError(f"{node} did not match the harness's topics within {timeout_s:.0f} s")
        spin(0.2)
        streams = {t: messages.get(t, []) for t in model.input_topics}
        # the node starts with the newest input of each topic the first output was computed from
        ptrs = {t: max(0, i) for t, i in zip(model.input_topics, alignment.used[0])} if outs else {}
        from rclpy.duration import Duration

        if outs:   # a clock just before the first tick: inputs are received "now", not at time 0
            clock_pub.publish(Clock(clock=sec_to_stamp(outs[0].stamp - 0.001)))
            # acknowledged before the first inputs go out: a setpoint the node took before its
            # first /clock would carry receive time 0 and be stale at once (seen twice: the
            # attitude controller's safe output at t = 8.508 s, 8 ms into the window)
            acked_by = time.monotonic() + ack_timeout_s
            while not clock_pub.wait_for_all_acked(Duration(seconds=0)) and time.monotonic() < acked_by:
                executor.spin_once(timeout_sec=0.0005)
            spin(0.05)

        silent = 0
        unacked: list[float] = []       # stamps of ticks whose inputs the node had not acknowledged
        ack_waits: list[float] = []
        for n, rec in enumerate(outs):
            sent = []
            for t, newest in zip(model.input_topics, alignment.used[n]):
                for i in range(ptrs[t], newest + 1):     # in order, up to the one the node had seen
                    pubs[t].publish(streams[t][i].raw)
                    sent.append(t)
                ptrs[t] = max(ptrs[t], newest + 1)
            # reliable delivery acknowledged: the inputs sit in the node's reader queues before
            # the clock does, and its executor takes them before the timer the clock releases
            t_sent = time.monotonic()
            pending = set(sent)
            while pending and time.monotonic() < t_sent + ack_timeout_s:
                pending = {t for t in pending if not pubs[t].wait_for_all_acked(Duration(seconds=0))}
                if pending:
                    executor.spin_once(timeout_sec=0.0005)
            if sent:
                ack_waits.append(time.monotonic() - t_sent)
            if pending:
                unacked.append(rec.stamp)
            before = len(got)
            clock_pub.publish(Clock(clock=sec_to_stamp(rec.stamp)))
            end = time.monotonic() + tick_timeout_s
            while len(got) == before and time.monotonic() < end:
                executor.spin_once(timeout_sec=0.001)
                if proc.poll() is not None:
                    raise RuntimeError(f"{node} exited with code {proc.returncode} during the replay")
            silent = silent + 1 if len(got) == before else 0
            if silent >= MAX_SILENT_TICKS:   # bounded: a node that stopped answering ends the replay
                raise RuntimeError(f"{node} produced no output for {silent} ticks in a row "
                                   f"(t = {rec.stamp:.3f} s); see its log")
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
    by_stamp = {}
    for raw in got:
        msg = typestore.deserialize_cdr(raw, _TOPIC_TYPES[model.output_topic])
        st = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        by_stamp[round(st * 1e9)] = model.decode_output(msg)
    for rec in outs:
        expected = model.decode_output(rec.msg)
        report.add(compare_output(model.output_topic, rec.stamp, expected, by_stamp.get(round(rec.stamp * 1e9)), tol))
    report.alignment = dict(plan.alignment)
    if ack_waits:
        report.notes.append(f"input acknowledgement: median {1e3 * float(np.median(ack_waits)):.1f} ms, "
                            f"max {1e3 * max(ack_waits):.1f} ms over {len(ack_waits)} ticks")
    if unacked:
        report.notes.append(f"inputs of {len(unacked)} ticks were not acknowledged by the node within "
                            f"{ack_timeout_s:g} s (first at t = {unacked[0]:.3f} s): the node may have "
                            "computed those ticks without them; is a Fast DDS profile with a 3 s "
                            f"heartbeat in use ({os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', 'none')})?")
    report.notes.append(f"node process: {' '.join(args[2:])}")
    return report


_TOPIC_TYPES = {
    ODOM: "nav_msgs/msg/Odometry", TRAJ_SP: "trajectory_msgs/msg/MultiDOFJointTrajectory",
    ATT_SP: "trajectory_msgs/msg/MultiDOFJointTrajectory", WRENCH: "geometry_msgs/msg/WrenchStamped",
    IMU: "sensor_msgs/msg/Imu", FOLD_STATE: "sensor_msgs/msg/JointState", FOLD_SP: "sensor_msgs/msg/JointState",
    PX4_STATUS: "diagnostic_msgs/msg/DiagnosticArray", MOCAP: "geometry_msgs/msg/PoseStamped",
}
