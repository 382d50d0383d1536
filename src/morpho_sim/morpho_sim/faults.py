"""Fault injection: a validated schedule of faults and what each does at a given time. Pure.

A :class:`FaultSchedule` is a tuple of :class:`Fault` (kind, start, duration, parameters),
parsed from command-line specs (``KIND@START[:DURATION][,KEY=VALUE]...``), fault files
(``config/faults/*.yaml``: ``faults:`` a list of mappings or spec strings) or scenario files;
every problem is a :class:`morpho_model.config.ConfigError` naming the source, the field and
the value. A :class:`FaultInjector` binds a schedule to a clock (fault time = t - epoch); the
simulator's parts (sensors.Mocap, plant.Plant, the sim node's UDP link, the runner) consult it.

The kinds, their parameters and effects, where each works and when fault time starts:
docs/failure-modes.md ("Injecting faults"); ``FAULT_KINDS`` is the one definition, and
:func:`fault_help` prints it for ``--help``.
"""
from __future__ import annotations

import bisect
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from morpho_model.config import ConfigError, Fields, check_integer, check_number, check_string, load_yaml_mapping

from .absurd import ABSURD_INPUTS

__all__ = ["FAULT_KINDS", "FaultKind", "ParamSpec", "Fault", "FaultSchedule", "FaultState",
           "FaultInjector", "NOMINAL", "parse_fault_spec", "parse_kill_spec", "fault_from_mapping",
           "parse_fault_list", "load_fault_file", "save_fault_file", "schedule_from_cli",
           "fault_help"]

MAX_TIME_S = 3600.0
_NODE_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class ParamSpec:
    """One parameter of a fault kind: 'number' (lo..hi), 'int' (lo..hi) or 'choice'/'name'.

    The rules are :mod:`morpho_model.config`'s, as for every file and spec; a fault spec only
    says which rule applies."""

    type: str
    help: str
    default: object = None           # None = required
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple = ()

    def check(self, value, source, field_name):
        if self.type == "number":
            return check_number(value, source, field_name, lo=self.lo, hi=self.hi, lo_open=self.lo_open)
        if self.type == "int":
            return check_integer(value, source, field_name, lo=self.lo, hi=self.hi)
        value = check_string(value, source, field_name, choices=self.choices if self.type == "choice" else None)
        if self.type == "name" and not _NODE_RE.match(value):
            raise ConfigError(source, field_name, value, "must be a node name (letters, digits, _)")
        return value


@dataclass(frozen=True)
class FaultKind:
    name: str
    help: str
    params: dict = field(default_factory=dict)
    duration: str = "open"           # open: default inf | required | none (instantaneous)
    where: tuple = ("sim", "graph")  # sim: morpho sim; graph: morpho run (sim node / runner)


_DIRECTION = ParamSpec("choice", "up (to the vehicle), down (from it) or both", "both",
                       choices=("both", "up", "down"))

FAULT_KINDS: dict[str, FaultKind] = {k.name: k for k in (
    FaultKind("mocap_dropout", "no mocap samples"),
    FaultKind("mocap_freeze", "the mocap repeats its last pose (identical values)"),
    FaultKind("mocap_latency", "extra mocap latency",
              {"latency_s": ParamSpec("number", "added latency [s]", lo=0.0, hi=5.0, lo_open=True)}),
    FaultKind("motor_loss", "a rotor loses part of its thrust",
              {"motor": ParamSpec("int", "rotor 0 FR upper, 1 RL upper, 2 FL lower, 3 RR lower", lo=0, hi=3),
               "loss": ParamSpec("number", "fraction of thrust lost (1 = motor out)", lo=0.0, hi=1.0)}),
    FaultKind("fold_stuck", "the fold servo does not move"),
    FaultKind("fold_slow", "the fold servo is slow",
              {"rate_scale": ParamSpec("number", "servo speed factor", lo=0.0, hi=1.0, lo_open=True)}),
    FaultKind("wind_gust", "a gust of wind", {
        "speed_mps": ParamSpec("number", "peak air speed [m/s]", lo=0.0, hi=30.0),
        "heading_deg": ParamSpec("number", "the air moves toward this heading (0 north, 90 east) [deg]",
                                 0.0, lo=-360.0, hi=360.0),
        "shape": ParamSpec("choice", "one_minus_cos (smooth, peak at mid-gust) or step", "one_minus_cos",
                           choices=("one_minus_cos", "step"))}, duration="required"),
    FaultKind("mavlink_loss", "random MAVLink packet loss",
              {"prob": ParamSpec("number", "loss probability per datagram", lo=0.0, hi=1.0),
               "direction": _DIRECTION}, where=("graph",)),
    FaultKind("mavlink_cut", "the MAVLink link is cut", {"direction": _DIRECTION}, where=("graph",)),
    FaultKind("absurd_input", "absurd values (finite but impossible, NaN, a stamp 60 s ahead) injected on one "
              "input besides its real traffic, cycling through morpho_sim.absurd.VARIANTS",
              {"input": ParamSpec("choice", "the input: " + ", ".join(ABSURD_INPUTS), choices=ABSURD_INPUTS),
               "rate_hz": ParamSpec("number", "injections per second", 20.0, lo=0.0, hi=250.0, lo_open=True)},
              duration="required", where=("graph",)),
    FaultKind("node_kill", "the runner kills a node (SIGKILL)",
              {"node": ParamSpec("name", "runner node name, e.g. position_controller")},
              duration="none", where=("runner",)),
)}

#: kinds handled inside the simulator (everything but the runner's node kills)
SIM_KINDS = tuple(k for k, v in FAULT_KINDS.items() if "runner" not in v.where)


def fault_help() -> str:
    """The kinds and their parameters, for --help texts."""
    lines = ["faults: KIND@START[:DURATION][,KEY=VALUE]... (seconds; DURATION omitted = until the end)"]
    for k in FAULT_KINDS.values():
        ps = ", ".join(f"{n}={'<' + p.type + '>' if p.default is None else p.default}" for n, p in k.params.items())
        extra = {"required": " (DURATION required)", "none": " (no DURATION)"}.get(k.duration, "")
        where = "" if "sim" in k.where else " [morpho run only]"
        lines.append(f"  {k.name:<14} {k.help}{extra}{where}" + (f"; {ps}" if ps else ""))
    lines.append("  motor: 0 FR upper, 1 RL upper, 2 FL lower, 3 RR lower (PX4 quad-X order)")
    return "\n".join(lines)


def _fmt_num(x: float) -> str:
    return "inf" if math.isinf(x) else f"{x:g}"


@dataclass(frozen=True)
class Fault:
    """One fault: ``kind`` from ``start_s`` for ``duration_s`` (inf = to the end; 0 = instant)."""

    kind: str
    start_s: float
    duration_s: float
    params: tuple = ()               # sorted ((name, value), ...): hashable

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    def param(self, name: str):
        for k, v in self.params:
            if k == name:
                return v
        raise KeyError(name)

    def active(self, t: float) -> bool:
        return self.start_s <= t < self.end_s

    @property
    def spec(self) -> str:
        """The canonical command-line spec (parses back to an equal Fault)."""
        s = f"{self.kind}@{_fmt_num(self.start_s)}"
        if FAULT_KINDS[self.kind].duration != "none" and not math.isinf(self.duration_s):
            s += f":{_fmt_num(self.duration_s)}"
        for k, v in self.params:
            s += f",{k}={_fmt_num(v) if isinstance(v, float) else v}"
        return s

    def to_dict(self) -> dict:
        d = {"kind": self.kind, "start_s": self.start_s}
        if FAULT_KINDS[self.kind].duration != "none" and not math.isinf(self.duration_s):
            d["duration_s"] = self.duration_s
        d.update(dict(self.params))
        return d


def _make(kind_name: str, start, duration, raw_params: dict, source, field_of) -> Fault:
    """Validate one fault's parts; ``field_of(name)`` gives the field path for errors."""
    if kind_name not in FAULT_KINDS:
        raise ConfigError(source, field_of("kind"), kind_name,
                          f"unknown fault kind (known: {', '.join(FAULT_KINDS)})")
    kind = FAULT_KINDS[kind_name]
    start = check_number(start, source, field_of("start_s"), lo=0.0, hi=MAX_TIME_S)
    if kind.duration == "none":
        if duration is not None:
            raise ConfigError(source, field_of("duration_s"), duration, f"{kind_name} is instantaneous: no duration")
        duration = 0.0
    elif duration is None or (isinstance(duration, (int, float)) and not isinstance(duration, bool)
                              and math.isinf(duration) and duration > 0):
        if kind.duration == "required":
            raise ConfigError(source, field_of("duration_s"), duration,
                              f"{kind_name} needs a finite duration")
        duration = math.inf
    else:
        duration = check_number(duration, source, field_of("duration_s"), lo=0.0, hi=MAX_TIME_S, lo_open=True)
    params = {}
    for name, spec in kind.params.items():
        if name in raw_params:
            params[name] = spec.check(raw_params[name], source, field_of(name))
        elif spec.default is None:
            raise ConfigError(source, field_of(name), None,
                              f"{kind_name} needs {name} ({spec.help})")
        else:
            params[name] = spec.default
    unknown = sorted(set(raw_params) - set(kind.params))
    if unknown:
        raise ConfigError(source, field_of(unknown[0]), raw_params[unknown[0]],
                          f"unknown parameter of {kind_name} (known: {sorted(kind.params) or 'none'})")
    return Fault(kind_name, start, float(duration), tuple(sorted(params.items())))


#: A number of a spec as a person types it: Python's float() also takes '1_0' (10) and
#: full-width or other Unicode digits, which no user means and no other tool reads alike.
_NUMBER_RE = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$", re.ASCII)
_INT_RE = re.compile(r"^[+-]?\d{1,18}$", re.ASCII)


def _spec_number(text: str, source, field_name, spec_text, allow_inf=False) -> float:
    t = text.strip()
    if allow_inf and t.lower() in ("inf", "+inf"):   # explicit "to the end", as when left out
        return math.inf
    if not _NUMBER_RE.match(t):
        if t.lower().lstrip("+-") in ("inf", "infinity", "nan"):
            raise ConfigError(source, field_name, spec_text, f"{t!r} must be finite")
        raise ConfigError(source, field_name, spec_text, f"{t[:40]!r} is not a number")
    try:
        v = float(t)
    except ValueError:
        raise ConfigError(source, field_name, spec_text, f"{t!r} is not a number") from None
    if not math.isfinite(v):
        raise ConfigError(source, field_name, spec_text, f"{t!r} must be finite")
    return v


def parse_fault_spec(text: str, source="<command line>", field_name: str = "--fault") -> Fault:
    """``KIND@START[:DURATION][,KEY=VALUE]...`` -> Fault (ConfigError naming the spec)."""
    if not isinstance(text, str) or not text.strip():
        raise ConfigError(source, field_name, text, "empty fault spec (KIND@START[:DURATION][,KEY=VALUE])")
    spec_text = text.strip()
    head, *pairs = [p.strip() for p in spec_text.split(",")]
    if "@" not in head:
        raise ConfigError(source, field_name, spec_text, "expected KIND@START[:DURATION][,KEY=VALUE]...")
    kind_name, when = (s.strip() for s in head.split("@", 1))
    if kind_name not in FAULT_KINDS:
        raise ConfigError(source, field_name, spec_text,
                          f"unknown fault kind {kind_name!r} (known: {', '.join(FAULT_KINDS)})")
    parts = when.split(":")
    if len(parts) > 2 or not parts[0].strip():
        raise ConfigError(source, field_name, spec_text, "time must be START or START:DURATION (seconds)")
    start = _spec_number(parts[0], source, field_name, spec_text)
    duration = _spec_number(parts[1], source, field_name, spec_text, allow_inf=True) if len(parts) == 2 else None
    kind = FAULT_KINDS[kind_name]
    raw = {}
    for p in pairs:
        if "=" not in p:
            raise ConfigError(source, field_name, spec_text, f"{p!r}: parameters are KEY=VALUE")
        k, v = (s.strip() for s in p.split("=", 1))
        if k in raw:
            raise ConfigError(source, field_name, spec_text, f"parameter {k!r} given twice")
        ps = kind.params.get(k)
        if ps is None:
            raise ConfigError(source, field_name, spec_text,
                              f"unknown parameter {k!r} of {kind_name} (known: {sorted(kind.params) or 'none'})")
        if ps.type == "number":
            raw[k] = _spec_number(v, source, field_name, spec_text)
        elif ps.type == "int":
            if not _INT_RE.match(v):
                raise ConfigError(source, field_name, spec_text, f"{k}={v[:40]!r} is not an integer")
            raw[k] = int(v)
        else:
            raw[k] = v
    try:
        return _make(kind_name, start, duration, raw, source, lambda n: n)
    except ConfigError as exc:       # name the whole spec, keep the precise reason
        raise ConfigError(source, field_name, spec_text, _detail(exc)) from None


def _detail(exc: ConfigError) -> str:
    got = "" if exc.value is None else f" (got {exc.value!r})"
    return f"{exc.field}: {exc.reason}{got}"


def parse_kill_spec(text: str, source="<command line>", field_name: str = "--kill") -> Fault:
    """``NODE@T`` (``morpho run --kill``) -> a node_kill Fault."""
    if not isinstance(text, str) or "@" not in text:
        raise ConfigError(source, field_name, text, "expected NODE@T (node name, seconds after arming)")
    node, when = (s.strip() for s in text.split("@", 1))
    if not _NODE_RE.match(node):
        raise ConfigError(source, field_name, text, f"{node!r} is not a node name")
    t = _spec_number(when, source, field_name, text)
    try:
        return _make("node_kill", t, None, {"node": node}, source, lambda n: n)
    except ConfigError as exc:
        raise ConfigError(source, field_name, text, _detail(exc)) from None


def fault_from_mapping(data, source, prefix: str) -> Fault:
    """One fault of a file: ``{kind, start_s, duration_s?, <params>}`` or a spec string."""
    if isinstance(data, str):
        return parse_fault_spec(data, source, prefix)
    f = Fields(data, source, prefix)
    kind = f.string("kind")
    start = f.raw("start_s")
    duration = f.raw("duration_s", None)
    if isinstance(duration, str) and duration.strip().lower() in ("inf", ".inf"):
        duration = math.inf
    raw = {k: f.raw(k) for k in list(data) if k not in ("kind", "start_s", "duration_s")}
    f.finish()
    return _make(kind, start, duration, raw, source, lambda n: f"{prefix}.{n}")


def parse_fault_list(items, source, prefix: str = "faults") -> tuple[Fault, ...]:
    """A YAML list of faults (mappings or spec strings)."""
    if not isinstance(items, list):
        raise ConfigError(source, prefix, items, "must be a list of faults")
    return tuple(fault_from_mapping(it, source, f"{prefix}[{i}]") for i, it in enumerate(items))


def load_fault_file(path) -> "FaultSchedule":
    """A fault file (``description`` optional, ``faults`` list); ConfigError on any problem."""
    data = load_yaml_mapping(path)
    f = Fields(data, path)
    description = f.string("description", "")
    faults = parse_fault_list(f.raw("faults"), path)
    f.finish()
    return FaultSchedule(faults, description=description, source=str(path))


def save_fault_file(schedule: "FaultSchedule", path, header: str = "") -> Path:
    """Write a schedule as a fault file that :func:`load_fault_file` reads back equal."""
    import yaml

    path = Path(path)
    doc = {"description": schedule.description or header, "faults": [f.to_dict() for f in schedule]}
    text = (f"# {header}\n" if header else "") + yaml.safe_dump(doc, sort_keys=False)
    path.write_text(text, encoding="utf-8")
    return path


def schedule_from_cli(specs=(), files=(), kills=(), description: str = "") -> "FaultSchedule":
    """Merge ``--fault`` specs, ``--fault-file`` files and ``--kill NODE@T`` into one schedule."""
    faults = [parse_fault_spec(s) for s in specs or ()]
    for p in files or ():
        faults.extend(load_fault_file(p).faults)
    faults.extend(parse_kill_spec(k) for k in kills or ())
    return FaultSchedule(tuple(faults), description=description, source="<command line>")


@dataclass(frozen=True)
class FaultState:
    """Every effect at one instant (the nominal vehicle: all defaults)."""

    mocap_dropout: bool = False
    mocap_freeze: bool = False
    mocap_extra_latency_s: float = 0.0
    motor_health: tuple = (1.0, 1.0, 1.0, 1.0)   # thrust multipliers per rotor
    fold_stuck: bool = False
    fold_rate_scale: float = 1.0
    link_cut_up: bool = False
    link_cut_down: bool = False
    link_loss_up: float = 0.0
    link_loss_down: float = 0.0
    absurd: tuple = ()                            # (input, rate_hz) of the active absurd_input faults
    active: tuple = ()                            # specs of the active faults

    @property
    def nominal(self) -> bool:
        return not self.active


NOMINAL = FaultState()


class FaultSchedule:
    """An immutable, validated list of faults."""

    def __init__(self, faults=(), description: str = "", source: str = "<memory>"):
        self.faults = tuple(faults)
        for f in self.faults:
            if not isinstance(f, Fault):
                raise TypeError(f"FaultSchedule takes Fault objects, got {f!r}")
        self.description = description
        self.source = source

    def __iter__(self):
        return iter(self.faults)

    def __len__(self) -> int:
        return len(self.faults)

    def __bool__(self) -> bool:
        return bool(self.faults)

    def __eq__(self, other) -> bool:
        return isinstance(other, FaultSchedule) and self.faults == other.faults

    def __repr__(self) -> str:
        return f"FaultSchedule({[f.spec for f in self.faults]})"

    @property
    def specs(self) -> list[str]:
        return [f.spec for f in self.faults]

    def without(self, *kinds) -> "FaultSchedule":
        return FaultSchedule(tuple(f for f in self.faults if f.kind not in kinds), self.description, self.source)

    def node_kills(self) -> list[tuple[str, float]]:
        """(node, time) of every node_kill, earliest first."""
        return sorted(((f.param("node"), f.start_s) for f in self.faults if f.kind == "node_kill"),
                      key=lambda x: x[1])

    def check_supported(self, where: str, source="<command line>", field_name="--fault") -> None:
        """Raise ConfigError for the first fault ``where`` ('sim', 'graph') cannot inject."""
        for f in self.faults:
            kind = FAULT_KINDS[f.kind]
            if where == "graph" and "runner" in kind.where:
                continue
            if where not in kind.where:
                need = ("the MAVLink link of the node graph: use morpho run --fault" if "graph" in kind.where
                        else "the runner's node graph: use morpho run --kill")
                raise ConfigError(source, field_name, f.spec,
                                  f"{f.kind} needs {need} (morpho sim flies without MAVLink or nodes)")

    def boundaries(self) -> list[float]:
        """Sorted times where some fault starts or ends."""
        ts = set()
        for f in self.faults:
            ts.add(f.start_s)
            if math.isfinite(f.end_s):
                ts.add(f.end_s)
        return sorted(ts)

    def state(self, t: float) -> FaultState:
        """The combined effect at fault time ``t``: motor losses multiply, latencies take the
        largest, loss probabilities combine as independent losses, slow-downs multiply."""
        act = [f for f in self.faults if f.kind != "node_kill" and f.active(t)]
        if not act:
            return NOMINAL
        health = [1.0] * 4
        st = dict(mocap_dropout=False, mocap_freeze=False, mocap_extra_latency_s=0.0, fold_stuck=False,
                  fold_rate_scale=1.0, link_cut_up=False, link_cut_down=False)
        keep_up, keep_down = 1.0, 1.0
        absurd = []
        for f in act:
            k = f.kind
            if k == "mocap_dropout":
                st["mocap_dropout"] = True
            elif k == "mocap_freeze":
                st["mocap_freeze"] = True
            elif k == "mocap_latency":
                st["mocap_extra_latency_s"] = max(st["mocap_extra_latency_s"], f.param("latency_s"))
            elif k == "motor_loss":
                health[f.param("motor")] *= 1.0 - f.param("loss")
            elif k == "fold_stuck":
                st["fold_stuck"] = True
            elif k == "fold_slow":
                st["fold_rate_scale"] *= f.param("rate_scale")
            elif k == "absurd_input":
                absurd.append((f.param("input"), f.param("rate_hz")))
            elif k in ("mavlink_loss", "mavlink_cut"):
                d = f.param("direction")
                p = 1.0 if k == "mavlink_cut" else f.param("prob")
                if d in ("both", "up"):
                    keep_up *= 1.0 - p
                    st["link_cut_up"] |= k == "mavlink_cut"
                if d in ("both", "down"):
                    keep_down *= 1.0 - p
                    st["link_cut_down"] |= k == "mavlink_cut"
        return FaultState(motor_health=tuple(health), link_loss_up=1.0 - keep_up,
                          link_loss_down=1.0 - keep_down, absurd=tuple(absurd), active=tuple(f.spec for f in act), **st)

    def gust_wind_ned(self, t: float) -> np.ndarray:
        """Air velocity (m/s, NED) of the active gusts at fault time ``t`` (uniform in space).

        one_minus_cos: V/2 (1 - cos(2 pi tau / D)) for tau in [0, D] (the discrete gust of
        MIL-F-8785C, peak V at mid-gust); step: V over [0, D).
        """
        w = np.zeros(3)
        for f in self.faults:
            if f.kind != "wind_gust" or not f.active(t):
                continue
            tau = (t - f.start_s) / f.duration_s
            v = f.param("speed_mps")
            if f.param("shape") == "one_minus_cos":
                v *= 0.5 * (1.0 - math.cos(2.0 * math.pi * tau))
            h = math.radians(f.param("heading_deg"))
            w += v * np.array([math.cos(h), math.sin(h), 0.0])
        return w


class FaultInjector:
    """A schedule on a clock: fault time = t - ``epoch_s`` (None: not started, all nominal).

    The simulator's parts call :meth:`state` (cached between the schedule's boundaries, so
    the 1 kHz physics pays one comparison), :meth:`wind_ned` (a plant disturbance) and
    :meth:`drop_packet` (seeded, deterministic).
    """

    def __init__(self, schedule: FaultSchedule | None = None, seed: int = 0, epoch_s: float | None = 0.0):
        self.schedule = schedule if schedule is not None else FaultSchedule()
        self.epoch_s = None if epoch_s is None else float(epoch_s)
        self._rng = np.random.default_rng([int(seed), 8])
        self._bounds = self.schedule.boundaries()
        self._valid = (math.inf, -math.inf)     # [lo, hi) of fault time where _state holds
        self._state = NOMINAL
        self._last_t: float | None = None
        self.has_wind = any(f.kind == "wind_gust" for f in self.schedule)
        self.dropped = {"up": 0, "down": 0}

    def __bool__(self) -> bool:
        return bool(self.schedule)

    @property
    def started(self) -> bool:
        return self.epoch_s is not None

    def start(self, epoch_s: float) -> None:
        """Start the fault clock at ``epoch_s`` (simulation time); later calls do nothing."""
        if self.epoch_s is None:
            self.epoch_s = float(epoch_s)
            self._valid = (math.inf, -math.inf)

    def fault_time(self, t: float) -> float | None:
        return None if self.epoch_s is None else float(t) - self.epoch_s

    def state(self, t: float) -> FaultState:
        tf = self.fault_time(t)
        if tf is None:
            return NOMINAL
        lo, hi = self._valid
        if lo <= tf < hi:
            return self._state
        i = bisect.bisect_right(self._bounds, tf)
        lo = self._bounds[i - 1] if i > 0 else -math.inf
        hi = self._bounds[i] if i < len(self._bounds) else math.inf
        self._valid = (lo, hi)
        self._state = self.schedule.state(tf)
        return self._state

    def wind_ned(self, t: float, pos_ned=None) -> np.ndarray:
        """Disturbance protocol of :mod:`morpho_sim.disturbances` (the gusts' air velocity)."""
        tf = self.fault_time(t)
        if tf is None or not self.has_wind:
            return np.zeros(3)
        return self.schedule.gust_wind_ned(tf)

    def drop_packet(self, t: float, direction: str) -> bool:
        """Is one MAVLink datagram travelling ``direction`` ('up' = to the vehicle, 'down')
        at time ``t`` lost?"""
        st = self.state(t)
        if direction == "up":
            cut, p = st.link_cut_up, st.link_loss_up
        elif direction == "down":
            cut, p = st.link_cut_down, st.link_loss_down
        else:
            raise ValueError(f"direction must be 'up' or 'down', got {direction!r}")
        lost = cut or (p > 0.0 and self._rng.random() < p)
        if lost:
            self.dropped[direction] += 1
        return lost

    def transitions(self, t: float) -> list[str]:
        """'fault SPEC started' / 'ended' for every boundary crossed since the last call, in
        time order."""
        tf = self.fault_time(t)
        if tf is None:
            return []
        last = self._last_t if self._last_t is not None else -math.inf
        self._last_t = tf
        out = []
        for f in self.schedule:
            if last < f.start_s <= tf:
                out.append((f.start_s, f"fault {f.spec} started" if f.kind != "node_kill"
                            else f"fault {f.spec} (runner)"))
            if f.kind != "node_kill" and math.isfinite(f.end_s) and last < f.end_s <= tf:
                out.append((f.end_s, f"fault {f.spec} ended"))
        return [text for _, text in sorted(out, key=lambda x: x[0])]
