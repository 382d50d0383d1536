"""`morpho traj` and `morpho plan`: thin command-line shells over the trajectory core.

Both take an argv list and return an exit code: 0 success, 2 bad input (a file, field or
flag, an infeasible trajectory, no path), with one clear message on stderr.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

from morpho_model.config import ConfigError
from morpho_model.vehicle import load_vehicle

CSV_COLUMNS = ("t", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "yaw", "alpha")
#: Most rows --csv writes: a tiny --sample would otherwise exhaust memory (1e-9 s: 224 GiB).
MAX_CSV_ROWS = 10_000_000


class _Parser(argparse.ArgumentParser):
    """argparse that raises instead of exiting, so the functions return exit codes."""

    def error(self, message):
        raise _UsageError(f"{self.prog}: error: {message}")

    def exit(self, status=0, message=None):
        if message:
            (sys.stderr if status else sys.stdout).write(message)
        raise _Exit(status)


class _UsageError(Exception):
    pass


class _Exit(Exception):
    def __init__(self, status):
        self.status = status


def _run(parser, argv, body) -> int:
    try:
        args = parser.parse_args(argv)
        return body(args)
    except _Exit as e:
        return int(e.status)
    except _UsageError as e:
        print(f"{parser.format_usage().rstrip()}\n{e}", file=sys.stderr)
        return 2
    except (ConfigError, ValueError, OSError) as e:
        print(f"{parser.prog}: error: {e}", file=sys.stderr)
        return 2


def _check_outputs(files=(), dirs=()) -> None:
    """Output paths checked before any work: (flag, path or None) pairs."""
    from morpho_model.cli_args import check_output_dir, check_output_file

    for flag, path in files:
        if path is not None:
            check_output_file(path, flag)
    for flag, path in dirs:
        if path is not None:
            check_output_dir(path, flag)


# ------------------------------------------------------------------------------ traj

def _traj_parser() -> _Parser:
    p = _Parser(
        prog="morpho traj",
        description="Solve a mission file's minimum-snap (or minimum-jerk) trajectory and fold schedule, "
                    "check it against the vehicle, and print a summary.",
        epilog="examples:\n"
               "  morpho traj config/missions/figure8.yaml\n"
               "  morpho traj config/missions/figure8.yaml --alpha 1.5708 --plots /tmp/plots\n"
               "  morpho traj config/missions/fold_unfold.yaml --sample 0.01 --csv /tmp/fold.csv\n"
               "  morpho traj config/missions/diamond.yaml --json\n"
               "exit codes: 0 ok, 2 bad input or an infeasible trajectory",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mission", help="mission YAML file (map_ned, metres, seconds, radians)")
    p.add_argument("--vehicle", metavar="FILE", help="vehicle YAML file (default: the shipped MorphoCopter 4-2)")
    p.add_argument("--alpha", type=float, metavar="A",
                   help="fold angle [rad] for waypoints without their own alpha (overrides the mission-level alpha)")
    p.add_argument("--plots", metavar="DIR", help="write <mission>_xy.png and <mission>_time.png into DIR")
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of text")
    p.add_argument("--sample", type=float, metavar="DT", help="sampling step [s] for --csv")
    p.add_argument("--csv", metavar="OUT", help=f"write samples every DT seconds; columns {','.join(CSV_COLUMNS)}")
    return p


def _summary(traj, report, vehicle, mission_path) -> dict:
    wps = []
    for i, t in enumerate(traj.times_s):
        wps.append({"index": i, "t_s": round(float(t), 4), "time_allocated": bool(traj.time_allocated[i]),
                    "pos_ned": [round(float(v), 4) for v in traj.waypoint_pos_ned[i]],
                    "yaw_rad": round(float(traj.waypoint_yaw_rad[i]), 4),
                    "alpha_rad": round(float(traj.waypoint_alpha_rad[i]), 4)})
    lim = vehicle.limits
    return {
        "mission": str(mission_path), "vehicle": vehicle.name, "order": traj.order,
        "polynomial_degree": traj.poly.degree, "duration_s": round(traj.duration_s, 4),
        "waypoints": wps,
        "max_speed_mps": round(report.max_speed_mps, 4), "max_speed_limit_mps": lim.max_speed_mps,
        "max_thrust_fraction": round(report.max_thrust_fraction, 4),
        "max_thrust_fraction_limit": lim.max_thrust_fraction,
        "min_thrust_fraction": round(report.min_thrust_fraction, 4),
        "max_collective_thrust_n": round(report.max_collective_thrust_n, 3),
        "max_tilt_rad": round(report.max_tilt_rad, 4), "max_tilt_limit_rad": round(lim.max_tilt_rad, 4),
        "max_body_rate_rad_s": round(report.max_body_rate_rad_s, 4),
        "max_fold_rate_rad_s": round(report.max_fold_rate_rad_s, 4),
        "fold_rate_limit_rad_s": round(vehicle.fold.max_rate_rad_s, 4),
        "fold_events": [{"waypoint_index": e.waypoint_index, "start_s": round(e.start_s, 4), "end_s": round(e.end_s, 4),
                         "alpha_from_rad": round(e.alpha_from_rad, 4), "alpha_to_rad": round(e.alpha_to_rad, 4),
                         "peak_rate_rad_s": round(e.peak_rate_rad_s, 4)} for e in traj.fold_events],
        "feasible": report.ok,
        "violations": [v.message() for v in report.violations],
    }


def _print_summary(d: dict) -> None:
    alloc = [w for w in d["waypoints"] if w["time_allocated"]]
    print(f"mission    {d['mission']}")
    print(f"vehicle    {d['vehicle']}")
    print(f"order      {d['order']} (piecewise degree-{d['polynomial_degree']} polynomials, "
          f"{len(d['waypoints'])} waypoints)")
    print(f"duration   {d['duration_s']:.2f} s")
    if alloc:
        print(f"times      allocated for {len(alloc)} of {len(d['waypoints'])} waypoints:")
        for w in d["waypoints"]:
            mark = "allocated" if w["time_allocated"] else "given"
            print(f"             waypoints[{w['index']}]  t = {w['t_s']:8.3f} s  ({mark})")
    else:
        print("times      all given")
    print(f"max speed  {d['max_speed_mps']:.3f} m/s (limit {d['max_speed_limit_mps']:.2f})")
    print(f"thrust     largest rotor at {d['max_thrust_fraction']:.3f} of its maximum (limit "
          f"{d['max_thrust_fraction_limit']:.2f}), smallest at {d['min_thrust_fraction']:.3f}; "
          f"collective up to {d['max_collective_thrust_n']:.2f} N")
    print(f"max tilt   {math.degrees(d['max_tilt_rad']):.1f} deg (limit {math.degrees(d['max_tilt_limit_rad']):.1f})")
    print(f"body rate  up to {d['max_body_rate_rad_s']:.3f} rad/s (feed-forward)")
    if d["fold_events"]:
        print(f"fold       {len(d['fold_events'])} change(s), peak rate {d['max_fold_rate_rad_s']:.3f} rad/s "
              f"(limit {d['fold_rate_limit_rad_s']:.3f}):")
        for e in d["fold_events"]:
            print(f"             t {e['start_s']:7.2f} .. {e['end_s']:7.2f} s  alpha {e['alpha_from_rad']:.3f} -> "
                  f"{e['alpha_to_rad']:.3f} rad ({math.degrees(e['alpha_from_rad']):.1f} -> "
                  f"{math.degrees(e['alpha_to_rad']):.1f} deg), reached by waypoints[{e['waypoint_index']}]")
    else:
        alpha = d["waypoints"][0]["alpha_rad"]
        print(f"fold       none (alpha {alpha:.3f} rad throughout)")
    print(f"feasible   {'yes' if d['feasible'] else 'NO'}")


def write_csv(traj, path, dt_s: float) -> Path:
    """Samples every dt_s from 0 to the end (inclusive): t,x,y,z,vx,vy,vz,ax,ay,az,yaw,alpha."""
    n = int(math.floor(traj.duration_s / dt_s + 1e-9))
    ts = np.append(np.arange(n + 1) * dt_s, [] if abs(n * dt_s - traj.duration_s) < 1e-9 else [traj.duration_s])
    s = traj.sample_many(ts)
    data = np.column_stack([ts, s["pos_ned"], s["vel_ned"], s["acc_ned"], s["yaw_rad"], s["alpha_rad"]])
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for row in data:
            w.writerow([f"{v:.6f}" for v in row])
    return path


def traj_main(argv: list[str] | None = None) -> int:
    """`morpho traj MISSION.yaml [--plots DIR] [--json] [--sample DT --csv OUT.csv] [--alpha A]`."""
    parser = _traj_parser()

    def body(args) -> int:
        from .feasibility import evaluate_feasibility
        from .mission import load_mission
        from .trajectory import solve_mission

        if (args.sample is None) != (args.csv is None):
            raise _UsageError(f"{parser.prog}: error: --sample DT and --csv OUT go together")
        if args.sample is not None and not (math.isfinite(args.sample) and args.sample > 0):
            raise _UsageError(f"{parser.prog}: error: --sample must be > 0 s, got {args.sample}")
        _check_outputs(files=[("--csv", args.csv)], dirs=[("--plots", args.plots)])
        if args.alpha is not None:          # the flag's fault, not the file's field 'alpha'
            from morpho_model.config import check_number

            from .mission import ALPHA_LIMIT_RAD

            check_number(args.alpha, "<command line>", "--alpha", lo=0.0, hi=ALPHA_LIMIT_RAD)
        vehicle = load_vehicle(args.vehicle)
        mission = load_mission(args.mission)
        if args.alpha is not None:
            mission = mission.with_default_alpha(args.alpha)
        traj = solve_mission(mission, vehicle)
        if args.sample is not None and traj.duration_s / args.sample > MAX_CSV_ROWS:
            raise _UsageError(f"{parser.prog}: error: --sample {args.sample} s gives more than "
                              f"{MAX_CSV_ROWS} rows for {traj.duration_s:.1f} s; use a larger step")
        report = evaluate_feasibility(traj, vehicle)
        summary = _summary(traj, report, vehicle, args.mission)
        if args.plots:
            from .plots import plot_trajectory

            files = plot_trajectory(traj, vehicle, args.plots, Path(args.mission).stem)
            summary["plots"] = [str(f) for f in files]
        if args.csv:
            summary["csv"] = str(write_csv(traj, args.csv, args.sample))
        if args.json:
            print(json.dumps(summary, indent=2))
        else:
            _print_summary(summary)
            for key in ("plots", "csv"):
                if key in summary:
                    print(f"wrote      {', '.join(summary[key]) if key == 'plots' else summary[key]}")
        if not report.ok:
            from .feasibility import InfeasibleTrajectory

            print(f"{parser.prog}: error: {InfeasibleTrajectory(report.violations, mission.source)}", file=sys.stderr)
            return 2
        return 0

    return _run(parser, argv, body)


# ------------------------------------------------------------------------------ plan

def _plan_parser() -> _Parser:
    p = _Parser(
        prog="morpho plan",
        description="Plan a collision-free narrow-gap mission through a world file for the real, "
                    "fold-dependent footprint, verify it densely, and write it as a mission file.",
        epilog="example:\n"
               "  morpho plan config/worlds/gap_course.yaml -o config/missions/gap_course.yaml --plots docs/img\n"
               "exit codes: 0 ok, 2 bad input or no path",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("world", help="world YAML file (start, goal, box obstacles in map_ned)")
    p.add_argument("-o", "--output", required=True, metavar="MISSION", help="mission YAML file to write")
    p.add_argument("--margin", type=float, default=None, metavar="M",
                   help="clearance between the footprint and every obstacle [m], in [0, 0.5] "
                        "(default 0.06)")
    p.add_argument("--plots", metavar="DIR", help="write the configuration-space plot <world>_plan.png into DIR")
    p.add_argument("--vehicle", metavar="FILE", help="vehicle YAML file (default: the shipped MorphoCopter 4-2)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    return p


def plan_main(argv: list[str] | None = None) -> int:
    """`morpho plan WORLD.yaml -o MISSION.yaml [--margin M] [--plots DIR]`."""
    parser = _plan_parser()

    def body(args) -> int:
        from .mission import save_mission
        from .planner import DEFAULT_MARGIN_M, check_margin, plan_with_details
        from .world import load_world

        margin = check_margin(DEFAULT_MARGIN_M if args.margin is None else args.margin)
        _check_outputs(files=[("-o/--output", args.output)], dirs=[("--plots", args.plots)])
        vehicle = load_vehicle(args.vehicle)
        world = load_world(args.world)
        result = plan_with_details(world, vehicle, margin)
        header = (f"Planned by `morpho plan {args.world} -o {args.output} --margin {margin}`.\n"
                  f"Verified: the trajectory keeps the footprint (rotor discs + arms) at least "
                  f"{result.min_clearance_m * 1000:.1f} mm from every obstacle (margin {margin * 1000:.0f} mm).\n"
                  "Regenerate instead of editing by hand.")
        save_mission(result.mission, args.output, header=header)
        out = {"world": args.world, "mission": args.output, "margin_m": margin,
               "duration_s": round(result.trajectory.duration_s, 3), "waypoints": len(result.mission.waypoints),
               "min_clearance_m": round(result.min_clearance_m, 4), "repairs": result.repairs,
               "passages": [{"width_m": round(p.width_m, 4), "location_xy": [round(v, 3) for v in p.location_xy],
                             "between": list(p.obstacles), "alpha_rad": p.alpha_rad,
                             "heading_rad": round(p.heading_rad, 4)} for p in result.passages]}
        if args.plots:
            from .plots import plot_configuration_space

            f = plot_configuration_space(world, vehicle, result.trajectory, Path(args.plots) / f"{world.name}_plan.png",
                                         margin_m=margin, passages=result.passages, route_xy=result.route_xy)
            out["plot"] = str(f)
        if args.json:
            print(json.dumps(out, indent=2))
        else:
            print(f"world      {args.world}")
            print(f"mission    {args.output} ({out['waypoints']} waypoints, {out['duration_s']:.2f} s)")
            for p in result.passages:
                print(f"passage    {p.width_m * 1000:.0f} mm between {' and '.join(p.obstacles)} at "
                      f"({p.location_xy[0]:.2f}, {p.location_xy[1]:.2f}) m: fold to {p.alpha_rad:.3f} rad "
                      f"({math.degrees(p.alpha_rad):.1f} deg), heading {math.degrees(p.heading_rad):.0f} deg")
            if not result.passages:
                print("passage    none needs folding")
            print(f"clearance  at least {out['min_clearance_m'] * 1000:.1f} mm everywhere (margin "
                  f"{margin * 1000:.0f} mm; sampled every {result.settings.verify_dt_s * 1000:.0f} ms, "
                  f"bounded in between)")
            if "plot" in out:
                print(f"wrote      {out['plot']}")
        return 0

    return _run(parser, argv, body)


__all__ = ["CSV_COLUMNS", "plan_main", "traj_main", "write_csv"]
