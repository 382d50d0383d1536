"""`morpho sim`: fly the paper's evaluation scenarios (or any mission) in the ROS-free simulator.

Faults (``--fault SPEC``, ``--fault-file FILE``; :mod:`morpho_sim.faults`) are injected
into the mocap and the plant, at fault times counted from the start of the trajectory.
Exit codes: 0 success, 1 the vehicle crashed, 2 bad input (flag, file or field).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from morpho_model.cli_args import check_output_dir, check_output_file, int_in

__all__ = ["main", "build_parser"]

EPILOG = """scenarios (paper section IV):
  hover         hover at (0, 0, -1.2) m                       default alphas 0, pi/2
  perturbation  hover in an oscillating fan + rod pushes      default alphas 0, pi/4, pi/2
  figure8       shape-8, 2 m x 1 m                            default alphas 0, pi/4, pi/2
  diamond       diamond with stops at the corners             default alphas 0, 1, pi/2
  morph         fold 0 -> pi/2 -> 0 hovering and moving       its own fold schedule
  gap           the narrow-gap course (planned mission)       its own fold schedule
  campaign      N randomized flights with model mismatch      morpho sim campaign --help
  table         the measured-figures table of docs/simulation.md   morpho sim table --help

Without --alpha a fixed-alpha scenario runs at each of its default alphas.
examples:
  morpho sim hover --alpha 1.5708 --json
  morpho sim hover --realistic --seed 1        the paper's lab conditions (docs/simulation.md)
  morpho sim figure8 --controller fixed --plots out/
  morpho sim --mission config/missions/fold_unfold.yaml --log run.csv
  morpho sim --mission my_gap.yaml --world config/worlds/gap_course.yaml --json
  morpho sim hover --alpha 0 --duration 10 --fault mocap_dropout@3:1.0
  morpho sim hover --alpha 0 --fault motor_loss@2,motor=0,loss=0.3 --fault wind_gust@5:2,speed_mps=5
  morpho sim morph --fault-file config/faults/fold_stuck.yaml --json
"""


#: Largest --seed: numpy seeds must be >= 0, and per-run seeds are derived by adding to it.
MAX_SEED = 2**31 - 1


def build_parser() -> argparse.ArgumentParser:
    from morpho_control.attitude import CONTROLLERS

    from .scenarios import SCENARIOS

    p = argparse.ArgumentParser(
        prog="morpho sim", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Fly the paper's evaluation scenarios with the stack's controllers on a "
                    "6-DoF simulation of the morphing vehicle (no ROS).",
        epilog=EPILOG + "\n" + _fault_epilog())
    p.add_argument("scenario", nargs="?", choices=list(SCENARIOS),
                   help="scenario to fly (or use --mission)")
    p.add_argument("--mission", metavar="FILE", help="fly this mission file instead of a scenario")
    p.add_argument("--world", metavar="FILE", help="world file (walls) for collisions and clearance")
    p.add_argument("--alpha", type=float, metavar="A",
                   help="fixed fold angle in rad (scenarios with a fixed alpha, or a mission "
                        "whose waypoints carry no alpha)")
    p.add_argument("--controller", choices=CONTROLLERS, default="adaptive",
                   help="attitude law: adaptive (the paper's eq. 25), fixed (no scaling) or "
                        "allocation (true inertia and B(alpha)); default adaptive")
    p.add_argument("--seed", type=int_in(0, MAX_SEED), default=0,
                   help=f"random seed (sensors, disturbances), 0..{MAX_SEED}; default 0")
    p.add_argument("--duration", type=float, metavar="S",
                   help="simulated seconds (default: the mission's duration)")
    p.add_argument("--no-noise", action="store_true", help="ideal sensors (no noise, no dropouts)")
    p.add_argument("--realistic", action="store_true",
                   help="fly in the paper's lab conditions (scenarios.LAB: Dryden room turbulence, "
                        "mocap latency jitter, motor spread drawn per seed, battery sag, rotor "
                        "gyroscopic terms, folded-propeller wake); default: the ideal vehicle")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON")
    p.add_argument("--plots", metavar="DIR", help="write the scenario's figure (sim_<name>.png) into DIR")
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="inject a fault (repeatable): KIND@START[:DURATION][,KEY=VALUE]..., "
                        "seconds from the start of the trajectory (kinds below)")
    p.add_argument("--fault-file", action="append", default=[], metavar="FILE",
                   help="inject the faults of a fault file (config/faults/*.yaml; repeatable)")
    p.add_argument("--log", metavar="OUT.csv",
                   help="write the time series as CSV (one file per alpha: OUT_a<alpha>.csv "
                        "when several alphas run)")
    return p


def _fault_epilog() -> str:
    from .faults import fault_help

    return fault_help() + "\n  (MAVLink faults and node kills need the node graph: morpho run --fault / --kill)\n"


def _fail(msg: str) -> int:
    print(f"morpho sim: error: {msg}", file=sys.stderr)
    return 2


def _fmt(m: dict) -> str:
    keys = ("rmse_xy_m", "rmse_z_m", "max_err_m", "frac_within_0_1m", "motor_saturation_frac")
    s = "  ".join(f"{k}={m[k]:.4f}" for k in keys)
    if "min_clearance_m" in m:
        s += f"  min_clearance_m={m['min_clearance_m']:.4f}"
    a = m.get("alpha_rad")
    head = f"{m['scenario']:<12} alpha={'schedule' if a is None else f'{a:.4f}':<9} {m['controller']:<10}"
    if m.get("faults"):
        s += (f"  faults={len(m['faults'])} safe_output_frac={m.get('safe_output_frac', 0.0):.3f}"
              f" ground_impact_mps={m['ground_impact_speed_mps']:.2f}")
    return head + s + ("  CRASHED: " + str(m["crash_reason"]) if m["crashed"] else "")


def _table(argv: list[str]) -> int:
    p = argparse.ArgumentParser(
        prog="morpho sim table",
        description="Fly every scenario at its default alphas (full length, adaptive law, noise on) "
                    "and print the Markdown table of docs/simulation.md: the worst alpha per column. "
                    "Progress goes to stderr. test_doc_figures.py checks the doc against it.")
    p.add_argument("--seed", type=int_in(0, MAX_SEED), default=0, help="random seed; default 0 (the doc's)")
    try:
        args = p.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    from .scenarios import ScenarioError, figures_table

    try:
        print(figures_table(args.seed, progress=lambda s: print(f"morpho sim table: {s}", file=sys.stderr, flush=True)))
    except ScenarioError as exc:
        print(f"morpho sim table: {exc}", file=sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "campaign":          # its own parser: N randomized flights
        from .campaign import main as campaign_main

        return campaign_main(argv[1:])
    if argv and argv[0] == "table":             # the measured-figures table of docs/simulation.md
        return _table(argv[1:])
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:           # --help (0) or a usage error (2)
        return int(exc.code or 0)
    from morpho_model.config import ConfigError

    from .scenarios import SCENARIOS, ScenarioError, run_mission, run_scenario

    if (args.scenario is None) == (args.mission is None):
        return _fail("give exactly one of SCENARIO or --mission FILE (see --help)")
    if args.alpha is not None and not math.isfinite(args.alpha):
        return _fail(f"--alpha must be a finite number of radians, got {args.alpha}")
    if args.duration is not None and not (math.isfinite(args.duration) and 0 < args.duration <= 3600):
        return _fail(f"--duration must be in (0, 3600] s, got {args.duration}")
    for name, f in (("--mission", args.mission), ("--world", args.world)):
        if f is not None and not Path(f).is_file():
            return _fail(f"{name} {f}: file does not exist")
    # output paths before the flights: a --log that is a directory failed after minutes of work
    try:
        if args.log:
            check_output_file(args.log, "--log")
        if args.plots:
            check_output_dir(args.plots, "--plots")
    except ConfigError as exc:
        return _fail(str(exc))
    from .faults import schedule_from_cli

    try:
        faults = schedule_from_cli(args.fault, args.fault_file)
        faults.check_supported("sim")
    except ConfigError as exc:
        return _fail(str(exc))
    noise = not args.no_noise
    runs = []
    fkw = {"faults": faults} if faults else {}
    if args.realistic:
        fkw["realistic"] = True
    try:
        if args.mission is not None:
            runs.append(run_mission(args.mission, args.world, args.alpha, args.controller,
                                    args.seed, args.duration, noise=noise, **fkw))
            name = runs[0].scenario
        else:
            name = args.scenario
            sc = SCENARIOS[name]
            kw = {"world_path": args.world} if args.world else {}
            alphas = [args.alpha] if (args.alpha is not None or not sc.alphas) else list(sc.alphas)
            for a in alphas:
                runs.append(run_scenario(name, a, args.controller, args.seed, args.duration,
                                         noise=noise, **kw, **fkw))
    except (ConfigError, ScenarioError) as exc:
        return _fail(str(exc))
    except Exception as exc:             # e.g. a fold that does not fit (FoldError)
        if type(exc).__name__ in ("FoldError", "NoFoldFits", "PlanError", "WorldError"):
            return _fail(str(exc))
        raise

    metrics = [r.metrics() for r in runs]
    if args.log:
        out = Path(args.log)
        out.parent.mkdir(parents=True, exist_ok=True)
        for r in runs:
            path = out if len(runs) == 1 else out.with_name(f"{out.stem}_a{r.alpha_rad:.3f}{out.suffix}")
            r.result.to_csv(path)
    if args.plots:
        from .plots import plot_runs

        path = plot_runs(name, runs, args.plots)
        if not args.json:
            print(f"plot: {path}")
    if args.json:
        print(json.dumps({"scenario": name, "controller": args.controller, "seed": args.seed,
                          "runs": metrics}, indent=2))
    else:
        for m in metrics:
            print(_fmt(m))
    return 1 if any(m["crashed"] for m in metrics) else 0


if __name__ == "__main__":
    sys.exit(main())
