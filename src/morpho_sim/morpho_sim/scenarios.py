"""The paper's evaluations (section IV) as one-call scenarios on the ROS-free closed loop.

=============  ====================================================  =====================
scenario       what                                                   fold angles (default)
=============  ====================================================  =====================
hover          hover at (0, 0, -1.2) m (IV-A)                        0, pi/2
perturbation   hover in an oscillating fan's wind + rod pushes (IV-B)  0, pi/4, pi/2
figure8        shape-8, 2 m x 1 m at -1.2 m in 20 s (IV-C)            0, pi/4, pi/2
diamond        diamond with stops at the corners (IV-D)               0, 1, pi/2
morph          fold 0 -> pi/2 -> 0 hovering, then while moving        its own schedule
gap            the narrow-gap course with the planned mission (IV-E)  its own schedule
=============  ====================================================  =====================

Missions come from ``config/missions`` (the trajectory generator's files, solved by
:func:`morpho_trajectory.trajectory.solve_mission`); a fixed-alpha scenario overrides the
mission-level ``alpha``. Everything is seeded: the same (scenario, alpha, controller, seed)
gives the same numbers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from morpho_model.paths import config_path

from .closed_loop import ClosedLoopResult, run_closed_loop
from .disturbances import ImpulsePush, OscillatingFan

__all__ = ["Scenario", "SCENARIOS", "ScenarioRun", "run_scenario", "run_mission", "load_trajectory",
           "perturbation_disturbances", "ScenarioError", "load_scenario", "load_scenario_file"]


class ScenarioError(ValueError):
    """A scenario cannot be run as asked (unknown name, alpha not allowed, missing file)."""


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    mission: str                      # file under config/missions
    alphas: tuple = ()                # default fold angles; () = the mission's own schedule
    world: str | None = None          # file under config/worlds
    disturbances: bool = False        # perturbation: fan + pushes
    fallback: str | None = None       # config/scenarios file (world + mission) used while the
                                      # mission/world files above are not in this build


SCENARIOS = {
    "hover": Scenario("hover", "hover at (0, 0, -1.2) m, paper IV-A", "hover.yaml",
                      (0.0, math.pi / 2)),
    "perturbation": Scenario("perturbation", "hover in an oscillating fan's wind with rod "
                             "pushes, paper IV-B", "hover.yaml",
                             (0.0, math.pi / 4, math.pi / 2), disturbances=True),
    "figure8": Scenario("figure8", "shape-8 at constant altitude, paper IV-C", "figure8.yaml",
                        (0.0, math.pi / 4, math.pi / 2)),
    "diamond": Scenario("diamond", "diamond with sharp corners, paper IV-D", "diamond.yaml",
                        (0.0, 1.0, math.pi / 2)),
    "morph": Scenario("morph", "fold 0 -> pi/2 -> 0 while hovering and while moving",
                      "fold_unfold.yaml"),
    "gap": Scenario("gap", "the narrow-gap course flown with the planned mission, paper IV-E",
                    "gap_course.yaml", world="gap_course.yaml", fallback="gap.yaml"),
}


@dataclass
class ScenarioRun:
    scenario: str
    alpha_rad: float | None           # the fixed fold angle, None for a fold schedule
    controller: str
    seed: int
    result: ClosedLoopResult
    trajectory: object = None
    world: object = None
    extra: dict = field(default_factory=dict)

    def metrics(self) -> dict:
        m = {"scenario": self.scenario, "alpha_rad": self.alpha_rad, "seed": self.seed}
        m.update(self.result.metrics())
        e = self.result.errors_m()
        m["frac_within_0_2m"] = float(np.mean(np.hypot(e[:, 0], e[:, 1]) <= 0.2))
        m.update(self.extra)
        return m


def load_trajectory(mission_path, vehicle, alpha_rad: float | None = None):
    """Load a mission file, optionally override its mission-level alpha, and solve it."""
    from morpho_trajectory.mission import load_mission
    from morpho_trajectory.trajectory import solve_mission

    mission = load_mission(mission_path)
    if alpha_rad is not None:
        if any(w.alpha_rad is not None for w in mission.waypoints):
            raise ScenarioError(f"{mission_path}: its waypoints set their own fold angles; "
                                "a fixed --alpha cannot override them")
        mission = replace(mission, alpha_rad=float(alpha_rad))
    return solve_mission(mission, vehicle)


@dataclass(frozen=True)
class Box:
    name: str
    min_ned: tuple
    max_ned: tuple


@dataclass(frozen=True)
class ScenarioWorld:
    """Walls of a scenario file: axis-aligned boxes in map_ned."""

    boxes: tuple
    source: str = "<memory>"


def load_scenario_file(path):
    """A scenario file (config/scenarios/*.yaml): ``world.boxes`` and an inline ``mission``.

    Returns (ScenarioWorld, Mission). Every problem is a ConfigError naming the field.
    """
    world, mission, _ = load_scenario(path)
    return world, mission


def load_scenario(path):
    """A scenario file with its optional ``faults`` list (the fault-file schema, see
    :mod:`morpho_sim.faults`): (ScenarioWorld, Mission, FaultSchedule)."""
    from morpho_model.config import Fields, load_yaml_mapping
    from morpho_trajectory.mission import mission_from_dict

    from .faults import FaultSchedule, parse_fault_list

    data = load_yaml_mapping(path)
    f = Fields(data, path)
    f.string("description", "")
    world = _parse_boxes(f.sub("world"), path, "world.")
    mission = mission_from_dict(f.raw("mission"), path)
    faults = parse_fault_list(f.raw("faults"), path) if f.has("faults") else ()
    f.finish()
    return world, mission, FaultSchedule(faults, source=str(path))


def load_world(path):
    """Load a world file: with the trajectory package's loader when it is in this build
    (``morpho_trajectory.world.load_world``), otherwise as this package's box list -- a
    YAML mapping with ``boxes:`` (or ``world: boxes:``) in the scenario-file schema."""
    try:
        from morpho_trajectory.world import load_world as _load
    except ImportError:
        _load = None
    if _load is not None:
        return _load(path)
    from morpho_model.config import ConfigError, Fields, load_yaml_mapping

    data = load_yaml_mapping(path)
    if "world" in data:
        data = data["world"]
    f = Fields(data, path)
    f.raw("boxes")
    return _parse_boxes(f, path)


def _parse_boxes(wf, path, prefix: str = ""):
    from morpho_model.config import ConfigError, Fields

    raw = wf.raw("boxes")
    name_of = f"{prefix}boxes"
    if not isinstance(raw, list) or not raw:
        raise ConfigError(path, name_of, raw, "must be a non-empty list of boxes")
    boxes = []
    for i, b in enumerate(raw):
        bf = Fields(b, path, f"{name_of}[{i}]")
        name = bf.string("name", f"box{i}")
        lo = bf.vector("min_ned", 3, lo=-1000.0, hi=1000.0)
        hi = bf.vector("max_ned", 3, lo=-1000.0, hi=1000.0)
        bf.finish()
        if not all(a < c for a, c in zip(lo, hi)):
            raise ConfigError(path, f"{name_of}[{i}].max_ned", list(hi),
                              f"must exceed min_ned {list(lo)} on every axis")
        boxes.append(Box(name, lo, hi))
    wf.finish()
    return ScenarioWorld(tuple(boxes), str(path))


def perturbation_disturbances(seed: int, duration_s: float, *, fan: bool = True,
                              push_every_s: float = 4.0, push_force_n: float = 6.0,
                              push_duration_s: float = 0.2):
    """The robustness test of the paper: an oscillating fan 2 m south of the hover point
    blowing north (sweeping +/-35 deg, ~3 m/s at the vehicle) and rod pushes every
    ``push_every_s`` from a seeded random horizontal direction, applied 5 cm off the
    C.O.M. along a random body direction (so they also twist the vehicle)."""
    rng = np.random.default_rng([seed, 4242])
    out = []
    if fan:
        out.append(OscillatingFan(seed=int(rng.integers(1 << 31))))
    t = 1.5
    while t < duration_s - 0.5:
        ang = rng.uniform(0.0, 2.0 * math.pi)
        f = push_force_n * np.array([math.cos(ang), math.sin(ang), rng.uniform(-0.2, 0.2)])
        pa = rng.uniform(0.0, 2.0 * math.pi)
        out.append(ImpulsePush(t, push_duration_s, f, 0.05 * np.array([math.cos(pa), math.sin(pa), 0.0])))
        t += push_every_s
    return out


def run_scenario(name: str, alpha_rad: float | None = None, controller: str = "adaptive",
                 seed: int = 0, duration_s: float | None = None, *, vehicle=None,
                 noise: bool = True, mission_path=None, world_path=None,
                 **closed_loop_kwargs) -> ScenarioRun:
    """Run one scenario at one fold angle (default: the scenario's first default alpha).

    ``mission_path``/``world_path`` override the scenario's files (``morpho sim --mission``).
    Extra keyword arguments go to :func:`morpho_sim.closed_loop.run_closed_loop` (e.g.
    ``faults=FaultSchedule``; a scenario file's own ``faults`` are added to them).
    """
    from morpho_model.vehicle import load_vehicle

    if name not in SCENARIOS:
        raise ScenarioError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}")
    sc = SCENARIOS[name]
    vehicle = vehicle if vehicle is not None else load_vehicle()
    if sc.alphas:
        alpha = sc.alphas[0] if alpha_rad is None else float(alpha_rad)
        f = vehicle.fold
        if not (f.alpha_min_rad - 1e-4 <= alpha <= f.alpha_max_rad + 1e-4):   # 1.5708 is pi/2
            raise ScenarioError(f"alpha {alpha} rad is outside the vehicle's fold range "
                                f"[{f.alpha_min_rad:.4f}, {f.alpha_max_rad:.4f}] rad")
        alpha = min(max(alpha, f.alpha_min_rad), f.alpha_max_rad)
    else:
        if alpha_rad is not None:
            raise ScenarioError(f"scenario {name!r} flies its own fold schedule; --alpha "
                                "does not apply")
        alpha = None
    mpath = mission_path if mission_path is not None else config_path(f"missions/{sc.mission}")
    wfile = world_path if world_path is not None else (
        config_path(f"worlds/{sc.world}") if sc.world else None)
    world = None
    extra = {}
    use_fallback = (sc.fallback is not None and mission_path is None and world_path is None
                    and not (mpath.is_file() and wfile is not None and wfile.is_file()
                             and _world_module_available()))
    if use_fallback:
        from morpho_trajectory.trajectory import solve_mission

        world, mission, sc_faults = load_scenario(config_path(f"scenarios/{sc.fallback}"))
        if sc_faults:
            from .faults import FaultSchedule

            given = closed_loop_kwargs.get("faults")
            closed_loop_kwargs["faults"] = FaultSchedule(
                (tuple(given) if given is not None else ()) + sc_faults.faults, source=sc_faults.source)
        traj = solve_mission(mission, vehicle)
        extra["mission_source"] = f"config/scenarios/{sc.fallback} (hand-written)"
    else:
        if wfile is not None:
            world = load_world(wfile)
        traj = load_trajectory(mpath, vehicle, alpha)
        extra["mission_source"] = str(mpath)
    duration = traj.duration_s if duration_s is None else float(duration_s)
    dist = list(closed_loop_kwargs.pop("disturbances", ()))
    if sc.disturbances:
        dist += perturbation_disturbances(seed, duration)
    res = run_closed_loop(vehicle, traj, duration, controller=controller, seed=seed,
                          noise=noise, disturbances=dist, world=world, **closed_loop_kwargs)
    return ScenarioRun(name, alpha, controller, seed, res, traj, world, extra)


def _world_module_available() -> bool:
    import importlib.util

    try:
        return importlib.util.find_spec("morpho_trajectory.world") is not None
    except ModuleNotFoundError:
        return False


def run_mission(mission_path, world_path=None, alpha_rad: float | None = None,
                controller: str = "adaptive", seed: int = 0, duration_s: float | None = None, *,
                vehicle=None, noise: bool = True, **closed_loop_kwargs) -> ScenarioRun:
    """Fly any mission file (optionally with a world for collisions and clearance)."""
    from pathlib import Path

    from morpho_model.vehicle import load_vehicle

    vehicle = vehicle if vehicle is not None else load_vehicle()
    world = load_world(world_path) if world_path is not None else None
    traj = load_trajectory(mission_path, vehicle, alpha_rad)
    duration = traj.duration_s if duration_s is None else float(duration_s)
    res = run_closed_loop(vehicle, traj, duration, controller=controller, seed=seed,
                          noise=noise, world=world, **closed_loop_kwargs)
    return ScenarioRun(Path(mission_path).stem, alpha_rad, controller, seed, res, traj, world)
