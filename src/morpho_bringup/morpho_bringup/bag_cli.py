"""`morpho bag info|metrics|plot|animate|replay BAG`: inspect, measure, plot, animate and
regression-test any bag with the stack's topics (simulated, or recorded with ``ros2 bag record``
on a real system)."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from morpho_model.config import ConfigError


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="morpho bag", description="Inspect, measure and plot rosbag2 flight "
                                 "recordings (MCAP or sqlite3; simulated or from `ros2 bag record`).")
    sub = ap.add_subparsers(dest="cmd", required=True)
    info = sub.add_parser("info", help="topics, types, counts, rates, duration")
    info.add_argument("bag", type=Path)
    info.add_argument("--json", action="store_true")
    met = sub.add_parser("metrics", help="tracking errors, clearance, fold events, loop rates, dropouts")
    met.add_argument("bag", type=Path)
    met.add_argument("--world", type=Path, help="world YAML for the clearance to the walls")
    met.add_argument("--vehicle", type=Path, help="vehicle YAML (default: the shipped 4-2)")
    met.add_argument("--json", action="store_true")
    pl = sub.add_parser("plot", help="paper-style figures")
    pl.add_argument("bag", type=Path)
    pl.add_argument("--out", type=Path, required=True, help="directory for the PNGs")
    pl.add_argument("--world", type=Path, help="world YAML drawn under the X-Y path")
    an = sub.add_parser("animate", help="render a run to an animated top view (GIF, or MP4 with ffmpeg)",
                        description="Render a run as the map seen from above (east right, north up): walls, "
                        "planned path, flown trail and the vehicle with its real footprint folding at the "
                        "recorded alpha. The walls come from --world, else from the bag's /morpho/viz/world "
                        "markers (recorded when the visualizer runs). Exit 0: written; 2: bad input.",
                        epilog="examples:\n  morpho bag animate runs/20260101-120000 --out gap.gif\n"
                        "  morpho bag animate runs/x/bag --out gap.gif --fps 20 --speed 1 --from 10 --to 25\n"
                        "  morpho bag animate runs/x --out fold.png            # one still, at the deepest fold\n"
                        "  morpho bag animate runs/x --out gap.mp4             # needs ffmpeg",
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    an.add_argument("run", type=Path, metavar="RUN_OR_BAG", help="a `morpho run` directory or a bag (MCAP/sqlite3)")
    an.add_argument("--out", type=Path, required=True, help="output file: .gif (Pillow), .mp4 (needs ffmpeg), "
                    "or .png for one still at --at")
    an.add_argument("--fps", type=float, default=15.0, help="frames per second of the video (1-60; default 15)")
    an.add_argument("--speed", type=float, default=2.0, help="seconds of flight per second of video "
                    "(0.05-100; default 2: a 40 s run is a 20 s video)")
    an.add_argument("--dpi", type=int, default=80,
                    help="resolution: the figure is 9.6 x 5.4 in (20-300; default 80: 768 x 432 pixels)")
    an.add_argument("--from", dest="t_from", type=float, metavar="T",
                    help="start at this time from the first odometry [s]")
    an.add_argument("--to", dest="t_to", type=float, metavar="T", help="end at this time [s]")
    an.add_argument("--at", type=float, metavar="T", help="time of a .png still [s] (default: the deepest fold)")
    an.add_argument("--world", type=Path, help="world YAML for the walls (default: the bag's /morpho/viz/world)")
    an.add_argument("--vehicle", type=Path, help="vehicle YAML (default: the shipped 4-2)")
    rp = sub.add_parser("replay", help="replay a node on the bag's inputs and compare with its recorded outputs",
                        description="Feed the bag's recorded inputs of NODE into its functional core (or, with "
                        "--dds, into the real node process over DDS) and compare what it computes with the "
                        "outputs recorded in the bag, field by field. Exit 0: within tolerance; 1: diverged "
                        "(the first divergence names topic, time, field, expected and got); 2: bad input.",
                        epilog="examples:\n  morpho bag replay runs/x/bag --node position_controller\n"
                        "  morpho bag replay test/data/fold_fixed/bag --node attitude_controller\n"
                        "  morpho bag replay bench/bag --node attitude_controller --controller adaptive "
                        "-p gains.roll_pitch.kp=2.0\n  morpho bag replay runs/x/bag --node trajectory_generator "
                        "--mission runs/x/mission.yaml",
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    rp.add_argument("bag", type=Path)
    rp.add_argument("--node", required=True, choices=("position_controller", "attitude_controller",
                                                      "state_estimator", "trajectory_generator", "all"),
                    help="the node to replay ('all': every node the bag has the topics of)")
    rp.add_argument("--controller", choices=("adaptive", "fixed", "allocation"),
                    help="attitude law (default: the bag's replay.yaml / the run's metrics.json, else adaptive)")
    rp.add_argument("--mission", type=Path, help="mission YAML the trajectory generator flew "
                    "(default: mission.yaml beside the bag)")
    rp.add_argument("--params", type=Path, help="ROS parameter file of the node (default: config/params/<node>.yaml)")
    rp.add_argument("-p", "--param", action="append", default=[], metavar="NAME=VALUE",
                    help="override a node parameter (repeatable), e.g. -p gains.xy.kp=5.0")
    rp.add_argument("--tolerance", action="append", default=[], metavar="TOPIC:FIELD=ATOL",
                    help="override a tolerance, e.g. /morpho/wrench/setpoint:torque_frd=0.01")
    rp.add_argument("--from", dest="t_from", type=float, help="compare outputs stamped from this time [s]")
    rp.add_argument("--to", dest="t_to", type=float, help="... up to this time [s]")
    rp.add_argument("--no-warm-start", action="store_true",
                    help="start integrators and filters from zero instead of inferring them from the first outputs")
    rp.add_argument("--dds", action="store_true", help="run the real node process over DDS (position and "
                    "attitude controller) instead of its pure core")
    rp.add_argument("--json", action="store_true")
    return ap


def _tolerances(items):
    from .replay import Tolerance

    out = {}
    for item in items:
        try:
            key, value = item.rsplit("=", 1)
            topic, fld = key.split(":", 1)
            out[(topic, fld)] = Tolerance(float(value))
        except ValueError:
            raise ConfigError("<command line>", "--tolerance", item, "must be TOPIC:FIELD=ATOL") from None
    return out


def replay_main(args) -> int:
    from . import replay as R

    try:
        overrides = R.parse_overrides(args.param)
        if args.controller:
            overrides["controller"] = args.controller
        tol = _tolerances(args.tolerance)
        t_range = None
        if args.t_from is not None or args.t_to is not None:
            t_range = (args.t_from if args.t_from is not None else -float("inf"),
                       args.t_to if args.t_to is not None else float("inf"))
        nodes = list(R.NODES) if args.node == "all" else [args.node]
        reports = []
        for node in nodes:
            ov = {k: v for k, v in overrides.items() if k != "controller" or node == "attitude_controller"}
            if args.dds:
                reports.append(R.replay_dds(args.bag, node, params_file=args.params, overrides=ov,
                                            tolerances=tol, t_range=t_range))
            else:
                reports.append(R.replay_bag(args.bag, node, params_file=args.params, overrides=ov,
                                            mission_file=args.mission, tolerances=tol, t_range=t_range,
                                            warm_start=not args.no_warm_start))
    except (FileNotFoundError, ValueError, ConfigError) as exc:
        print(f"morpho bag replay: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f"morpho bag replay: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps([r.to_dict() for r in reports] if len(reports) > 1 else reports[0].to_dict(), indent=2))
    else:
        print("\n".join(r.summary() for r in reports))
    return 0 if all(r.ok for r in reports) else 1


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.cmd == "replay":
        return replay_main(args)
    if args.cmd == "animate":
        from .animate import animate_main

        return animate_main(args)
    from .flight_data import load_flight
    from .metrics import compute_metrics, loop_rate

    try:
        flight = load_flight(args.bag)
        world = vehicle = None
        if getattr(args, "world", None):
            from morpho_trajectory.world import load_world

            world = load_world(args.world)
        if args.cmd == "metrics":
            from morpho_model.vehicle import load_vehicle

            vehicle = load_vehicle(args.vehicle)
    except (FileNotFoundError, ValueError, ConfigError) as exc:
        print(f"morpho bag: {exc}", file=sys.stderr)
        return 2
    if args.cmd == "info":
        rows = {t: {"type": i["type"], "count": i["count"], "rate_hz": loop_rate(flight.sample_times(t))["rate_hz"]}
                for t, i in sorted(flight.topics.items())}
        if args.json:
            print(json.dumps({"duration_s": flight.duration_s, "topics": rows}, indent=2))
        else:
            print(f"{args.bag}: {flight.duration_s:.2f} s, {sum(r['count'] for r in rows.values())} messages")
            for t, r in rows.items():
                print(f"  {t:32s} {r['type']:45s} {r['count']:7d}  {r['rate_hz']:7.1f} Hz")
        return 0
    if args.cmd == "metrics":
        m = compute_metrics(flight, vehicle, world)
        if args.json:
            print(json.dumps(m, indent=2))
        else:
            tr = m["tracking"]
            print(f"{args.bag}: {m['duration_s']:.2f} s")
            if tr["samples"]:
                print(f"  tracking: RMSE xy {tr['rmse_xy_m']:.3f} m, z {tr['rmse_z_m']:.3f} m, max "
                      f"{tr['max_err_m']:.3f} m, {100 * tr['frac_within_0_1m']:.1f} % of samples within 0.1 m")
            if "clearance" in m and m["clearance"]["min_clearance_m"] is not None:
                print(f"  min clearance: {1000 * m['clearance']['min_clearance_m']:.1f} mm")
            for ev in m["fold_events"]:
                print(f"  fold {ev['alpha_from']:.2f} -> {ev['alpha_to']:.2f} rad, t {ev['t_start']:.2f}-{ev['t_end']:.2f} s")
            for t, r in m["loop_rates"].items():
                print(f"  {t:32s} {r['rate_hz']:7.1f} Hz, missed {r['missed_periods']}")
            print(f"  mocap dropouts: {len(m['mocap_dropouts'])}")
            for node, d in sorted(m.get("diagnostics", {}).items()):   # from /diagnostics, over the mission
                w = d["worst"]
                print(f"  diagnostics {node:22s} worst {w['level'].upper():5s} ({w['message']}, t {w['t']:.2f} s), "
                      f"{len(d['changes'])} level change(s), last {d['last']['level'].upper()}")
        return 0
    from .plots import plot_flight

    for p in plot_flight(flight, args.out, world):
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
