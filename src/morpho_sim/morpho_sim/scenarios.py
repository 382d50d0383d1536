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

``realistic=True`` (``morpho sim --realistic``) flies a scenario in :data:`LAB`, the
conditions of the paper's indoor flights (see :class:`LabConditions`); off by default, so
every scenario's default is the ideal vehicle the regression thresholds were set with.
:func:`hover_evaluation` gives the paper's hover figure (fraction of time within 0.1 m at
alpha = 0 and pi/2) over seeds, for the adaptive and the fixed law.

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
from .disturbances import DrydenGust, ImpulsePush, OscillatingFan

__all__ = ["Scenario", "SCENARIOS", "ScenarioRun", "run_scenario", "run_mission", "load_trajectory",
           "perturbation_disturbances", "ScenarioError", "load_scenario", "load_scenario_file",
           "LabConditions", "LAB", "hover_evaluation"]


@dataclass(frozen=True)
class LabConditions:
    """The paper's flights in a motion-capture lab (section IV), as plant/sensor settings.

    What the paper gives: hover at (0, 0, -1.2) m on a 4S 3300 mAh LiPo from full charge
    to the minimum voltage, 200.75 s unfolded and 171.56 s folded (IV-A); mocap position
    feedback. Everything else is an estimate, stated here:

    * ``turbulence_sigma_mps`` (u, v, w) / ``turbulence_length_m`` / ``turbulence_speed_mps``:
      Dryden turbulence of the room's air. A hovering 1.8 kg vehicle blows its own jet
      (induced velocity sqrt(T / (2 rho A)) ~ 13 m/s per rotor) into a closed room, which
      comes back as recirculation; sigma 1.35 m/s horizontal (~10 % of that jet speed),
      0.5 m/s vertical, eddies of 1.5 m (the height above the floor) convected at 1 m/s.
      **Calibrated**: the horizontal sigma is set so the unfolded hover with the flown
      gains lands near the paper's 0.90 within 0.1 m (1.3 m/s gives 0.93, 1.5 m/s 0.82).
    * ``mocap_latency_s`` / ``mocap_jitter_s``: 10 ms (camera exposure, processing, the
      ROS + MAVLink path) plus an exponential 3 ms per sample.
    * ``motor_constant_sigma`` / ``motor_tau_sigma``: 3 % (1 sigma) spread of thrust per
      command between the four motor/prop/ESC sets, 10 % of their time constants; drawn
      per seed.
    * ``battery``: the paper's pack from full (:class:`morpho_sim.battery.Battery`).
    * ``rotor_gyro``: rotor gyroscopic terms on.
    * ``overlap_lift_loss`` 0.07: the lower propellers' loss in the upper ones' downwash,
      from the paper's flight times -- with this battery model the folded hover reaches
      the empty voltage after 0.85 x the unfolded time (171.56 / 200.75) at 0.07
      (test_realism checks it).
    * ``wake_thrust_rms`` 0.06 / ``wake_correlation_s`` 0.1: the unsteadiness of that
      downwash on the lower rotors (6 % of their thrust, 0.1 s). **Calibrated** too (the
      paper gives no number): the one alpha-dependent disturbance here, zero unfolded,
      set so the folded hover loses about the paper's 0.08 within 0.1 m.
    * ``warmup_s`` 10: the paper's hover is measured after take-off, with the integrators
      settled on the true vehicle and the sagging pack; the simulated flight starts in the
      air with them empty, so it hovers at the first reference point for 10 s (three time
      constants of the slowest, vertical integral mode) before the reference and the
      metrics start.
    """

    turbulence_sigma_mps: tuple = (1.35, 1.35, 0.5)
    turbulence_length_m: float = 1.5
    turbulence_speed_mps: float = 1.0
    mocap_latency_s: float = 0.01
    mocap_jitter_s: float = 0.003
    motor_constant_sigma: float = 0.03
    motor_tau_sigma: float = 0.10
    battery: bool = True
    rotor_gyro: bool = True
    overlap_lift_loss: float = 0.07
    wake_thrust_rms: float = 0.06
    wake_correlation_s: float = 0.1
    warmup_s: float = 10.0

    def draw(self, seed: int, vehicle) -> tuple[dict, dict, list]:
        """(plant_kwargs, mocap_kwargs, disturbances) for one flight, deterministic in seed."""
        from .battery import Battery

        rng = np.random.default_rng([int(seed), 1404])
        k = 1.0 + self.motor_constant_sigma * rng.standard_normal(4)
        tau = float(vehicle.rotors.time_constant_s) * (1.0 + self.motor_tau_sigma * rng.standard_normal(4))
        plant_kwargs = {"motor_constant_scale": tuple(np.clip(k, 0.5, 1.5)),
                        "motor_time_constants_s": tuple(np.maximum(tau, 1e-3)),
                        "battery": Battery() if self.battery else None,
                        "rotor_gyro": self.rotor_gyro,
                        "overlap_lift_loss": self.overlap_lift_loss,
                        "wake_thrust_rms": self.wake_thrust_rms,
                        "wake_correlation_s": self.wake_correlation_s}
        mocap_kwargs = {"latency_s": self.mocap_latency_s, "jitter_s": self.mocap_jitter_s}
        dist = []
        if any(x > 0 for x in self.turbulence_sigma_mps):
            dist.append(DrydenGust(sigma_mps=self.turbulence_sigma_mps,
                                   length_scale_m=self.turbulence_length_m,
                                   airspeed_mps=self.turbulence_speed_mps,
                                   seed=int(rng.integers(1 << 31))))
        return plant_kwargs, mocap_kwargs, dist


#: the conditions of the paper's lab flights (``--realistic``)
LAB = LabConditions()


def _with_conditions(realistic, seed, vehicle, plant_kwargs, mocap_kwargs, disturbances):
    """Merge the lab conditions (if asked) under the caller's own settings (which win);
    also the closed loop's warm-up (0 without the lab conditions)."""
    pk, mk, dist, warm = {}, {}, list(disturbances), 0.0
    if realistic:
        cond = LAB if realistic is True else realistic
        if not isinstance(cond, LabConditions):
            raise ScenarioError(f"realistic must be a bool or a LabConditions, got {realistic!r}")
        pk, mk, lab_dist = cond.draw(seed, vehicle)
        dist = lab_dist + dist
        warm = cond.warmup_s
    pk.update(plant_kwargs or {})
    mk.update(mocap_kwargs or {})
    return pk, mk, dist, warm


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
    from morpho_model.config import Fields, load_yaml_mapping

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
                 plant_kwargs: dict | None = None, mocap_kwargs: dict | None = None,
                 disturbances=(), realistic=False, **closed_loop_kwargs) -> ScenarioRun:
    """Run one scenario at one fold angle (default: the scenario's first default alpha).

    ``mission_path``/``world_path`` override the scenario's files (``morpho sim --mission``).
    ``plant_kwargs`` (Plant options: model mismatch, battery, C.O.M. offsets...),
    ``mocap_kwargs`` (Mocap options) and ``disturbances`` are passed through;
    ``realistic`` (True = :data:`LAB`, or a :class:`LabConditions`) adds the lab
    conditions drawn for ``seed`` under them.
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
    pk, mk, dist, warm = _with_conditions(realistic, seed, vehicle, plant_kwargs, mocap_kwargs,
                                          disturbances)
    closed_loop_kwargs.setdefault("warmup_s", warm)
    if sc.disturbances:
        dist += perturbation_disturbances(seed, duration)
    if realistic:
        extra["realistic"] = True
    res = run_closed_loop(vehicle, traj, duration, controller=controller, seed=seed,
                          noise=noise, disturbances=dist, world=world, plant_kwargs=pk or None,
                          mocap_kwargs=mk or None, **closed_loop_kwargs)
    return ScenarioRun(name, alpha, controller, seed, res, traj, world, extra)


def _world_module_available() -> bool:
    import importlib.util

    try:
        return importlib.util.find_spec("morpho_trajectory.world") is not None
    except ModuleNotFoundError:
        return False


def run_mission(mission_path, world_path=None, alpha_rad: float | None = None,
                controller: str = "adaptive", seed: int = 0, duration_s: float | None = None, *,
                vehicle=None, noise: bool = True, plant_kwargs: dict | None = None,
                mocap_kwargs: dict | None = None, disturbances=(), realistic=False,
                **closed_loop_kwargs) -> ScenarioRun:
    """Fly any mission file (optionally with a world for collisions and clearance).

    ``plant_kwargs``, ``mocap_kwargs``, ``disturbances`` and ``realistic`` as in
    :func:`run_scenario`."""
    from pathlib import Path

    from morpho_model.vehicle import load_vehicle

    vehicle = vehicle if vehicle is not None else load_vehicle()
    world = load_world(world_path) if world_path is not None else None
    traj = load_trajectory(mission_path, vehicle, alpha_rad)
    duration = traj.duration_s if duration_s is None else float(duration_s)
    pk, mk, dist, warm = _with_conditions(realistic, seed, vehicle, plant_kwargs, mocap_kwargs,
                                          disturbances)
    closed_loop_kwargs.setdefault("warmup_s", warm)
    res = run_closed_loop(vehicle, traj, duration, controller=controller, seed=seed,
                          noise=noise, world=world, plant_kwargs=pk or None,
                          mocap_kwargs=mk or None, disturbances=dist, **closed_loop_kwargs)
    return ScenarioRun(Path(mission_path).stem, alpha_rad, controller, seed, res, traj, world,
                       extra={"realistic": True} if realistic else {})


def hover_evaluation(alphas=(0.0, math.pi / 2), controllers=("adaptive", "fixed"),
                     seeds=(0, 1, 2), duration_s: float = 30.0, *, conditions=True,
                     vehicle=None) -> dict:
    """The paper's hover figure (IV-A, the cumulative probability of the X-Y error at 0.1 m)
    in the lab conditions, over seeds: {(alpha, controller): summary}.

    A summary holds the per-seed ``frac_within_0_1m`` and ``rmse_xy_m`` lists, their
    ``mean``/``std`` and ``runs`` (the ScenarioRuns). Seeds are paired: the same seed gives
    both laws the same turbulence, motors and sensor noise, so a law's difference shows
    against the seed-to-seed spread.
    """
    from morpho_model.vehicle import load_vehicle

    vehicle = vehicle if vehicle is not None else load_vehicle()
    out = {}
    for a in alphas:
        for c in controllers:
            runs = [run_scenario("hover", a, c, s, duration_s, vehicle=vehicle, realistic=conditions)
                    for s in seeds]
            frac = [r.result.metrics()["frac_within_0_1m"] for r in runs]
            rmse = [r.result.metrics()["rmse_xy_m"] for r in runs]
            out[(float(a), c)] = {
                "frac_within_0_1m": frac, "rmse_xy_m": rmse,
                "frac_mean": float(np.mean(frac)), "frac_std": float(np.std(frac, ddof=1)) if len(frac) > 1 else 0.0,
                "rmse_mean": float(np.mean(rmse)), "rmse_std": float(np.std(rmse, ddof=1)) if len(rmse) > 1 else 0.0,
                "crashed": any(r.result.crashed for r in runs), "runs": runs}
    return out


_ALPHA_NAMES = {0.0: "0", math.pi / 4: "pi/4", math.pi / 2: "pi/2"}

#: the columns of :func:`figures_table`: (header, metric, how the alphas combine, unit)
_TABLE_COLUMNS = (("rmse_xy", "rmse_xy_m", max, "mm"), ("rmse_z", "rmse_z_m", max, "mm"),
                  ("max err", "max_err_m", max, "mm"), ("within 0.1 m", "frac_within_0_1m", min, ""),
                  ("within 0.2 m", "frac_within_0_2m", min, ""), ("saturation", "motor_saturation_frac", max, ""),
                  ("min clearance", "min_clearance_m", min, "mm"))


def _cell(value, unit: str) -> str:
    if value is None:
        return "-"
    return f"{1e3 * value:.3g} mm" if unit == "mm" else f"{value:.2f}"


def figures_table(seed: int = 0, progress=None) -> str:
    """The measured-figures table of docs/simulation.md: each scenario at its default alphas
    (seed ``seed``, full length, adaptive law, noise on), the worst alpha per column (largest
    error, smallest fraction within). ``progress(text)`` is told of each run."""
    rows = ["| scenario | alphas | " + " | ".join(c[0] for c in _TABLE_COLUMNS) + " |",
            "|---" * (len(_TABLE_COLUMNS) + 2) + "|"]
    for name, sc in SCENARIOS.items():
        runs = []
        for a in (sc.alphas or (None,)):
            if progress is not None:
                progress(f"{name}" + ("" if a is None else f" alpha {a:.4f}"))
            runs.append(run_scenario(name, a, "adaptive", seed))
        ms = [r.metrics() for r in runs]
        crashed = [m for m in ms if m["crashed"]]
        if crashed:
            raise ScenarioError(f"{name}: crashed at alpha {crashed[0]['alpha_rad']} "
                                f"({crashed[0]['crash_reason']}); no figures")
        alphas = (", ".join(_ALPHA_NAMES.get(a, f"{a:g}") for a in sc.alphas) if sc.alphas else
                  f"schedule {ms[0]['alpha_min_flown_rad']:.2f}-{ms[0]['alpha_max_flown_rad']:.2f} rad")
        cells = []
        for _, key, worst, unit in _TABLE_COLUMNS:
            vals = [m[key] for m in ms if m.get(key) is not None]
            cells.append(_cell(worst(vals) if vals else None, unit))
        rows.append(f"| {name} ({ms[0]['duration_s']:.0f} s) | {alphas} | " + " | ".join(cells) + " |")
    return "\n".join(rows)
