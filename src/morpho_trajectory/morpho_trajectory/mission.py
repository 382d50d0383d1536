"""Mission files: waypoints in ``map_ned`` with optional times, yaw and fold angle.

A mission is a YAML mapping (metres, seconds, radians)::

    order: snap              # 'snap' (7th-order polynomials, default) or 'jerk' (5th order)
    alpha: 0.0               # optional: fold angle of waypoints before the first explicit alpha
    speed: 0.8               # optional: peak speed [m/s] allowed when times are allocated
    start_vel: [0, 0, 0]     # optional: velocity at the first waypoint (default rest)
    end_vel: [0, 0, 0]       # optional: velocity at the last waypoint (default rest)
    description: "..."       # optional free text
    waypoints:
      - {t: 0.0, pos: [0.0, 0.0, -1.2], yaw: 0.0, alpha: 0.0}
      - {pos: [2.0, 0.0, -1.2], alpha: 1.5708, stop: true}

Per waypoint ``pos`` is required; ``t``, ``yaw``, ``alpha`` and ``stop`` are optional:

* ``t`` absent: the solver allocates it (see :func:`morpho_trajectory.trajectory.solve_mission`);
  the first waypoint's ``t`` is 0 (absent means 0); given times must increase strictly.
* ``yaw`` absent: held from the previous waypoint (0 for the first).
* ``alpha`` absent: held from the previous waypoint; before the first explicit ``alpha`` the
  mission-level ``alpha`` applies (default: the vehicle's ``alpha_min``). So a mission whose
  waypoints carry no alpha flies entirely at the mission-level ``alpha``, which is what
  ``morpho traj --alpha A`` overrides ("shape-8 at alpha = pi/4").
* ``stop: true``: the vehicle is at rest at this waypoint (velocity and higher derivatives
  zero). Consecutive waypoints at the same position are hover segments and stop implicitly.

Loading validates everything and raises :class:`morpho_model.config.ConfigError` naming the
file, the field (``waypoints[3].pos``) and the value.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Optional

import yaml

from morpho_model.config import ConfigError, Fields, check_number, check_vector, load_yaml_mapping
from morpho_model.limits import WORLD_COORD_MAX_M

ORDERS = ("snap", "jerk")
#: Position coordinates beyond this are rejected as typos (metres).
MAX_COORD_M = WORLD_COORD_MAX_M
#: Tolerance on fold angles: 1.5708 means pi/2 (values this close to a limit are clipped).
ALPHA_TOLERANCE_RAD = 1e-4
#: Largest fold angle a mission may request before the vehicle is known.
ALPHA_LIMIT_RAD = math.pi / 2 + ALPHA_TOLERANCE_RAD
#: Shortest time between two waypoints [s], per segment. 1 ms is one period of the fastest
#: setpoint stream (trajectory_generator ``rate_hz`` <= 1000 Hz): a shorter segment is never
#: commanded, and its T^-7 weight in the minimum-snap system swamps the other segments' in
#: double precision (t = 1e-300 next to 10 s gave NaN polynomials called "feasible").
MIN_STEP_S = 1e-3


@dataclass(frozen=True)
class Waypoint:
    """One waypoint: position in map_ned [m], optional time [s], yaw and fold angle [rad]."""

    pos_ned: tuple
    t: Optional[float] = None
    yaw_rad: Optional[float] = None
    alpha_rad: Optional[float] = None
    stop: bool = False


@dataclass
class Mission:
    """A validated list of waypoints and how to join them.

    ``order`` is 'snap' (piecewise 7th-order polynomials minimising the integral of squared
    snap) or 'jerk' (5th order, minimising squared jerk). The paper's phrase "minimum-snap
    trajectory of the 5th-order polynomial" mixes the two: a 5th-order polynomial is the
    minimum-jerk solution; minimum snap needs 7th order.
    """

    order: str
    waypoints: list
    start_vel_ned: Optional[tuple] = None
    end_vel_ned: Optional[tuple] = None
    source: str = "<memory>"
    alpha_rad: Optional[float] = None
    speed_mps: Optional[float] = None
    description: str = ""

    def __post_init__(self):
        self.waypoints = list(self.waypoints)
        validate_mission(self)

    def with_default_alpha(self, alpha_rad: float) -> "Mission":
        """A copy whose mission-level default fold angle is ``alpha_rad`` (``--alpha``).

        Raises ValueError when the first waypoint sets its own alpha: the default would then
        apply to no waypoint at all and the override would be silently ignored.
        """
        if self.waypoints[0].alpha_rad is not None:
            raise ValueError(
                f"{self.source}: the mission-level alpha is not used because waypoints[0] sets "
                f"its own alpha ({self.waypoints[0].alpha_rad:.4f} rad); edit the file instead")
        check_number(alpha_rad, self.source, "alpha", lo=0.0, hi=ALPHA_LIMIT_RAD)
        return replace(self, alpha_rad=float(alpha_rad))


def validate_mission(m: Mission) -> None:
    """Check a mission's consistency; raise ConfigError naming source, field and value."""
    src = m.source
    if m.order not in ORDERS:
        raise ConfigError(src, "order", m.order, f"must be one of {list(ORDERS)}")
    if len(m.waypoints) < 2:
        raise ConfigError(src, "waypoints", len(m.waypoints),
                          "need at least 2 waypoints (for a hover, repeat the position with a later t)")
    for name, vel in (("start_vel", m.start_vel_ned), ("end_vel", m.end_vel_ned)):
        if vel is not None:
            check_vector(list(vel), 3, src, name, lo=-50.0, hi=50.0)
    if m.alpha_rad is not None:
        check_number(m.alpha_rad, src, "alpha", lo=0.0, hi=ALPHA_LIMIT_RAD)
    if m.speed_mps is not None:
        check_number(m.speed_mps, src, "speed", lo=0.0, lo_open=True, hi=50.0)
    last_t, last_i = None, None
    for i, w in enumerate(m.waypoints):
        if not isinstance(w, Waypoint):
            raise ConfigError(src, f"waypoints[{i}]", w, "must be a Waypoint")
        check_vector(list(w.pos_ned), 3, src, f"waypoints[{i}].pos", lo=-MAX_COORD_M, hi=MAX_COORD_M)
        if w.yaw_rad is not None:
            check_number(w.yaw_rad, src, f"waypoints[{i}].yaw", lo=-100.0, hi=100.0)
        if w.alpha_rad is not None:
            check_number(w.alpha_rad, src, f"waypoints[{i}].alpha", lo=0.0, hi=ALPHA_LIMIT_RAD)
        if w.t is not None:
            t = check_number(w.t, src, f"waypoints[{i}].t", lo=0.0, hi=1e6)
            if i == 0 and t != 0.0:
                raise ConfigError(src, "waypoints[0].t", w.t, "the first waypoint is at t = 0 "
                                  "(leave t out or set it to 0)")
            if last_t is not None and t <= last_t:
                raise ConfigError(src, f"waypoints[{i}].t", w.t,
                                  f"times must increase: waypoints[{last_i}].t = {last_t}")
            # waypoints without t in between share the span: each segment needs MIN_STEP_S
            if last_t is not None and t - last_t < MIN_STEP_S * (i - last_i):
                raise ConfigError(src, f"waypoints[{i}].t", w.t,
                                  f"at least {MIN_STEP_S * 1000:g} ms per segment after "
                                  f"waypoints[{last_i}].t = {last_t} (one period of the fastest setpoint rate)")
            last_t, last_i = t, i
        elif i == 0:
            last_t, last_i = 0.0, 0
        if not isinstance(w.stop, bool):
            raise ConfigError(src, f"waypoints[{i}].stop", w.stop, "must be true or false")


def _optional(f: Fields, key: str, reader, **limits):
    """Read an optional field with ``reader`` (None when absent; marks the key as known)."""
    if not f.has(key):
        f.raw(key, None)
        return None
    return reader(key, **limits)


def mission_from_dict(data: Any, file: str | Path | None = None) -> Mission:
    """Build a validated Mission from a parsed YAML mapping (see the module docstring)."""
    f = Fields(data, file)
    order = f.string("order", "snap", choices=ORDERS)
    alpha = _optional(f, "alpha", f.number, lo=0.0, hi=ALPHA_LIMIT_RAD)
    speed = _optional(f, "speed", f.number, lo=0.0, lo_open=True, hi=50.0)
    start_vel = _optional(f, "start_vel", lambda k, **kw: f.vector(k, 3, **kw), lo=-50.0, hi=50.0)
    end_vel = _optional(f, "end_vel", lambda k, **kw: f.vector(k, 3, **kw), lo=-50.0, hi=50.0)
    description = f.string("description", "")
    raw_wps = f.raw("waypoints")
    if not isinstance(raw_wps, list):
        raise ConfigError(file, "waypoints", raw_wps, "must be a list of waypoint mappings")
    waypoints = []
    for i, item in enumerate(raw_wps):
        w = Fields(item, file, f"waypoints[{i}]")
        pos = w.vector("pos", 3, lo=-MAX_COORD_M, hi=MAX_COORD_M)
        t = _optional(w, "t", w.number, lo=0.0, hi=1e6)
        yaw = _optional(w, "yaw", w.number, lo=-100.0, hi=100.0)
        a = _optional(w, "alpha", w.number, lo=0.0, hi=ALPHA_LIMIT_RAD)
        stop = w.raw("stop", False)
        if not isinstance(stop, bool):
            raise ConfigError(file, f"waypoints[{i}].stop", stop, "must be true or false")
        w.finish()
        waypoints.append(Waypoint(pos, t, yaw, a, stop))
    f.finish()
    return Mission(order, waypoints, start_vel, end_vel,
                   str(file) if file is not None else "<memory>", alpha, speed, description)


def load_mission(path: str | Path) -> Mission:
    """Load and validate a mission YAML file."""
    return mission_from_dict(load_yaml_mapping(path), path)


def _num(x: float, digits: int = 6) -> float:
    return float(round(float(x), digits))


def mission_to_dict(m: Mission) -> dict:
    """The YAML mapping of a mission (inverse of :func:`mission_from_dict`)."""
    out: dict = {"order": m.order}
    if m.description:
        out["description"] = m.description
    if m.alpha_rad is not None:
        out["alpha"] = _num(m.alpha_rad)
    if m.speed_mps is not None:
        out["speed"] = _num(m.speed_mps)
    if m.start_vel_ned is not None:
        out["start_vel"] = [_num(v) for v in m.start_vel_ned]
    if m.end_vel_ned is not None:
        out["end_vel"] = [_num(v) for v in m.end_vel_ned]
    wps = []
    for w in m.waypoints:
        d: dict = {}
        if w.t is not None:
            d["t"] = _num(w.t, 3)
        d["pos"] = [_num(v, 4) for v in w.pos_ned]
        if w.yaw_rad is not None:
            d["yaw"] = _num(w.yaw_rad, 4)
        if w.alpha_rad is not None:
            d["alpha"] = _num(w.alpha_rad, 4)
        if w.stop:
            d["stop"] = True
        wps.append(d)
    out["waypoints"] = wps
    return out


class _FlowList(list):
    """A list dumped in YAML flow style (one waypoint per line)."""


def _flow_dict_representer(dumper, data):
    return dumper.represent_mapping("tag:yaml.org,2002:map", data.items(), flow_style=True)


class _MissionDumper(yaml.SafeDumper):
    pass


class _FlowDict(dict):
    pass


_MissionDumper.add_representer(_FlowDict, _flow_dict_representer)
_MissionDumper.add_representer(
    _FlowList, lambda d, data: d.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=True))


def save_mission(m: Mission, path: str | Path, header: str = "") -> Path:
    """Write a mission YAML file (one waypoint per line); ``header`` lines become comments.

    Times are rounded to 1 ms, positions to 0.1 mm and angles to 1e-4 rad.
    """
    data = mission_to_dict(m)
    wps = data.pop("waypoints")
    data = {k: (_FlowList(v) if isinstance(v, list) else v) for k, v in data.items()}
    body = yaml.dump(data, Dumper=_MissionDumper, sort_keys=False, default_flow_style=False,
                     width=1000)
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    lines.append(body.rstrip("\n"))
    lines.append("waypoints:")
    for d in wps:
        flow = _FlowDict({k: (_FlowList(v) if isinstance(v, list) else v) for k, v in d.items()})
        text = yaml.dump(flow, Dumper=_MissionDumper, sort_keys=False, width=1000).strip()
        lines.append(f"  - {text}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def resolved_yaw_alpha(m: Mission, alpha_default: float) -> tuple[list, list]:
    """Per-waypoint yaw and alpha after the hold rules (radians).

    Yaw: absent = previous (0 for the first); each yaw is then unwrapped to within pi of the
    previous one, so a mission written with yaw in (-pi, pi] never spins the long way round.
    Alpha: absent = previous; before the first explicit value, the mission-level ``alpha``
    (``alpha_default`` when that is absent too).
    """
    yaws, alphas = [], []
    yaw_prev = 0.0
    alpha_prev = m.alpha_rad if m.alpha_rad is not None else alpha_default
    for i, w in enumerate(m.waypoints):
        if w.yaw_rad is None:
            yaw = yaw_prev
        else:
            yaw = float(w.yaw_rad)
            if i > 0:
                yaw = yaw_prev + math.remainder(yaw - yaw_prev, 2.0 * math.pi)
        alpha = alpha_prev if w.alpha_rad is None else float(w.alpha_rad)
        yaws.append(yaw)
        alphas.append(alpha)
        yaw_prev, alpha_prev = yaw, alpha
    return yaws, alphas


__all__ = ["Mission", "Waypoint", "load_mission", "mission_from_dict", "mission_to_dict",
           "save_mission", "validate_mission", "resolved_yaw_alpha", "ORDERS", "MIN_STEP_S"]
