"""What the visualizer and ``morpho bag animate`` draw, as data: the world's boxes, the planned
path with the footprint along it, the flown trail, the vehicle's shape per fold angle, and
the visualizer's parameters. Pure (numpy, the model and trajectory packages); no rclpy.

Positions are ``map_ned`` and yaw / alpha radians, as everywhere in the stack; the
conversion to ROS viewers' ENU happens in :mod:`morpho_msgs_py.viz`.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from morpho_model.parts import VehicleShape, footprint_outline_ned, vehicle_shape
from morpho_model.vehicle import Vehicle
from morpho_msgs_py.param_spec import ParamSpec

VISUALIZER_SPECS = (
    ParamSpec("vehicle_file", "", "vehicle YAML ('' = the shipped MorphoCopter 4-2)"),
    ParamSpec("world_file", "", "world YAML: its walls and bounds on /morpho/viz/world; without mission_file "
              "the path is planned through it, as the trajectory generator plans it ('' = no world)"),
    ParamSpec("mission_file", "", "mission YAML whose trajectory is drawn on /morpho/viz/path ('' = none, "
              "or the plan of world_file)"),
    ParamSpec("margin_m", 0.06, "planner safety margin when the path is planned from world_file [m]", 0.0, 1.0),
    ParamSpec("rate_hz", 10.0, "rate of /morpho/viz/vehicle, from the newest odometry and fold state [Hz]",
              1.0, 60.0),
    ParamSpec("trail_rate_hz", 1.0, "rate of /morpho/viz/trail [Hz]", 0.1, 10.0),
    ParamSpec("trail_step_m", 0.02, "a trail point is added when the vehicle moved this far [m]", 0.001, 1.0),
    ParamSpec("trail_max_points", 5000, "longest trail kept (the oldest points are dropped)", 10, 100000),
    ParamSpec("path_footprint_spacing_m", 0.4, "footprint outlines drawn along the planned path every this "
              "many metres (0 = none) [m]", 0.0, 100.0),
    ParamSpec("show_setpoint", True, "subscribe /morpho/trajectory/setpoint and mark the setpoint"),
    ParamSpec("odometry_stale_s", 1.0, "odometry older than this makes the status WARN: the picture is "
              "frozen [s]", 0.05, 60.0),
)


def visualizer_status(t: float, last_odometry_t: float | None, stale_s: float) -> tuple[str, str]:
    """(level, message) of the visualizer's diagnostics at ``t``: STALE before any odometry,
    WARN when the newest is older than ``stale_s`` (the viewers show a frozen vehicle), OK."""
    if last_odometry_t is None:
        return "stale", "no odometry yet"
    if t - last_odometry_t > stale_s:
        return "warn", f"no odometry for {t - last_odometry_t:.1f} s: the picture is frozen"
    return "ok", "drawing"


def world_boxes(world) -> list[tuple[str, tuple, tuple]]:
    """[(name, min_ned, max_ned)] of a :class:`morpho_trajectory.world.World`'s obstacles."""
    return [(b.name, tuple(b.min_ned), tuple(b.max_ned)) for b in world.obstacles]


@dataclass(frozen=True)
class PathView:
    """A planned path: positions (N, 3), waypoints (M, 3), footprint outlines [(ring (K, 2), z)]."""

    pos_ned: np.ndarray
    waypoints_ned: np.ndarray
    footprints: list
    duration_s: float


def path_view(trajectory, vehicle: Vehicle, step_s: float = 0.05, footprint_spacing_m: float = 0.4,
              max_points: int = 4000) -> PathView:
    """Sample a :class:`morpho_trajectory.trajectory.Trajectory` for drawing.

    Positions every ``step_s`` (coarser if that would exceed ``max_points``); a footprint
    outline at the trajectory's yaw and fold every ``footprint_spacing_m`` of path length
    (none for 0), so the fold through a gap shows along the path.
    """
    if not (step_s > 0 and math.isfinite(step_s)):
        raise ValueError(f"step_s must be > 0, got {step_s!r}")
    dur = float(trajectory.duration_s)
    n = max(2, min(int(max_points), int(math.ceil(dur / step_s)) + 1))
    ts = np.linspace(0.0, dur, n)
    s = trajectory.sample_many(ts)
    pos = np.asarray(s["pos_ned"], dtype=float)
    rings = []
    if footprint_spacing_m > 0:
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pos, axis=0), axis=1))])
        marks = np.arange(0.0, arc[-1] + 1e-9, footprint_spacing_m)
        for i in np.unique(np.searchsorted(arc, marks).clip(0, n - 1)):
            rings.append((footprint_outline_ned(pos[i], float(s["yaw_rad"][i]), float(s["alpha_rad"][i]),
                                                vehicle), float(pos[i, 2])))
    return PathView(pos, np.asarray(trajectory.waypoint_pos_ned, dtype=float), rings, dur)


def load_path(vehicle: Vehicle, mission_file: str = "", world=None, margin_m: float = 0.03,
              footprint_spacing_m: float = 0.4) -> PathView | None:
    """The path the trajectory generator flies (without its take-off segment): the mission
    file's trajectory, else the plan through ``world``; None when there is neither.
    Raises ConfigError / ValueError (bad file, no plan) as the trajectory generator does."""
    from morpho_trajectory.trajectory import solve_mission

    if mission_file:
        from morpho_trajectory.mission import load_mission

        mission = load_mission(mission_file)
    elif world is not None:
        from morpho_trajectory.planner import plan

        mission = plan(world, vehicle, margin_m=margin_m)
    else:
        return None
    return path_view(solve_mission(mission, vehicle), vehicle, footprint_spacing_m=footprint_spacing_m)


class Trail:
    """The flown positions: a point is kept when it is ``step_m`` from the last one kept; at
    most ``max_points`` (the oldest dropped)."""

    def __init__(self, step_m: float = 0.02, max_points: int = 5000):
        if not step_m > 0 or max_points < 2:
            raise ValueError(f"need step_m > 0 and max_points >= 2, got {step_m!r}, {max_points!r}")
        self.step2 = float(step_m) ** 2
        self.points: deque = deque(maxlen=int(max_points))
        self.changed = False

    def add(self, pos_ned) -> bool:
        x, y, z = (float(v) for v in pos_ned)
        if self.points:
            lx, ly, lz = self.points[-1]
            if (x - lx) ** 2 + (y - ly) ** 2 + (z - lz) ** 2 < self.step2:
                return False
        self.points.append((x, y, z))
        self.changed = True
        return True

    def array(self) -> np.ndarray:
        return np.array(self.points, dtype=float).reshape(-1, 3)


class ShapeCache:
    """The vehicle's :class:`~morpho_model.parts.VehicleShape`, recomputed only when alpha
    moved more than ``eps_rad`` (the same object otherwise, so the markers keep their points)."""

    def __init__(self, vehicle: Vehicle, eps_rad: float = 1e-3):
        self.vehicle, self.eps = vehicle, float(eps_rad)
        self.shape: VehicleShape | None = None

    def at(self, alpha_rad: float) -> VehicleShape:
        if self.shape is None or abs(alpha_rad - self.shape.alpha_rad) > self.eps:
            self.shape = vehicle_shape(alpha_rad, self.vehicle)
        return self.shape
