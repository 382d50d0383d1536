"""World files: a start, a goal and axis-aligned box obstacles in ``map_ned`` (metres).

::

    description: "..."                       # optional
    start: [0.0, 0.0, -1.2]
    start_yaw: 0.0                           # optional [rad]
    goal: [6.0, 1.0, -1.2]
    bounds: {min: [-1, -3, -3], max: [7, 3, 0]}   # optional flight area; its sides are walls
    obstacles:
      - {name: wall_a, min: [2.0, -3.0, -3.0], max: [2.2, -0.165, 0.0]}

``bounds`` defaults to the bounding box of start, goal and obstacles grown by
``DEFAULT_BOUNDS_MARGIN_M``. Obstacles are solid boxes; ``name`` is optional (default
``obstacles[i]``) and is what error messages and plots use. Validation raises
:class:`morpho_model.config.ConfigError` naming the file and the field.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from morpho_model.config import ConfigError, Fields, load_yaml_mapping
from morpho_model.limits import WORLD_COORD_MAX_M

DEFAULT_BOUNDS_MARGIN_M = 1.0
MAX_COORD_M = WORLD_COORD_MAX_M


@dataclass(frozen=True)
class Box:
    """A solid axis-aligned box, corners in map_ned [m]."""

    min_ned: tuple
    max_ned: tuple
    name: str = ""

    def contains(self, p) -> bool:
        p = np.asarray(p, dtype=float)
        return bool(np.all(p >= np.asarray(self.min_ned)) and np.all(p <= np.asarray(self.max_ned)))


@dataclass(frozen=True)
class World:
    start_ned: tuple
    goal_ned: tuple
    obstacles: tuple
    bounds_min_ned: tuple
    bounds_max_ned: tuple
    start_yaw_rad: float = 0.0
    description: str = ""
    source: str = "<memory>"

    @property
    def boxes(self) -> tuple:
        """The obstacles (alias used by the simulator's collision model)."""
        return self.obstacles

    @property
    def name(self) -> str:
        return Path(self.source).stem if self.source != "<memory>" else "world"

    def obstacle_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(mins, maxs) of the obstacles, each (n, 3)."""
        if not self.obstacles:
            return np.zeros((0, 3)), np.zeros((0, 3))
        return (np.array([b.min_ned for b in self.obstacles], dtype=float),
                np.array([b.max_ned for b in self.obstacles], dtype=float))


def _box(f: Fields, file, field: str, default_name: str) -> Box:
    lo = f.vector("min", 3, lo=-MAX_COORD_M, hi=MAX_COORD_M)
    hi = f.vector("max", 3, lo=-MAX_COORD_M, hi=MAX_COORD_M)
    name = f.string("name", default_name)
    f.finish()
    for axis, (a, b) in enumerate(zip(lo, hi)):
        if not a < b:
            raise ConfigError(file, f"{field}.max[{axis}]", b,
                              f"must be greater than min[{axis}] = {a} (a box needs positive size)")
    return Box(lo, hi, name)


def world_from_dict(data: Any, file: str | Path | None = None) -> World:
    """Build a validated World from a parsed YAML mapping (see the module docstring)."""
    f = Fields(data, file)
    description = f.string("description", "")
    start = f.vector("start", 3, lo=-MAX_COORD_M, hi=MAX_COORD_M)
    start_yaw = f.number("start_yaw", 0.0, lo=-100.0, hi=100.0)
    goal = f.vector("goal", 3, lo=-MAX_COORD_M, hi=MAX_COORD_M)
    raw_obs = f.raw("obstacles", [])
    if not isinstance(raw_obs, list):
        raise ConfigError(file, "obstacles", raw_obs, "must be a list of boxes {min, max, name}")
    obstacles = []
    names = set()
    for i, item in enumerate(raw_obs):
        box = _box(Fields(item, file, f"obstacles[{i}]"), file, f"obstacles[{i}]", f"obstacles[{i}]")
        if box.name in names:
            raise ConfigError(file, f"obstacles[{i}].name", box.name, "duplicate obstacle name")
        names.add(box.name)
        obstacles.append(box)
    if f.has("bounds"):
        bounds = _box(f.sub("bounds"), file, "bounds", "bounds")
        bmin, bmax = bounds.min_ned, bounds.max_ned
    else:
        f.raw("bounds", None)
        pts = [start, goal] + [b.min_ned for b in obstacles] + [b.max_ned for b in obstacles]
        arr = np.array(pts, dtype=float)
        bmin = tuple(float(v) for v in arr.min(axis=0) - DEFAULT_BOUNDS_MARGIN_M)
        bmax = tuple(float(v) for v in arr.max(axis=0) + DEFAULT_BOUNDS_MARGIN_M)
    f.finish()
    for key, p in (("start", start), ("goal", goal)):
        if not all(lo < v < hi for v, lo, hi in zip(p, bmin, bmax)):
            raise ConfigError(file, key, list(p), f"outside the bounds {list(bmin)} .. {list(bmax)}")
        for i, b in enumerate(obstacles):
            if b.contains(p):
                raise ConfigError(file, key, list(p), f"inside obstacle '{b.name}' (obstacles[{i}])")
    return World(start, goal, tuple(obstacles), bmin, bmax, start_yaw, description,
                 str(file) if file is not None else "<memory>")


def load_world(path: str | Path) -> World:
    """Load and validate a world YAML file."""
    return world_from_dict(load_yaml_mapping(path), path)


__all__ = ["Box", "World", "load_world", "world_from_dict"]
