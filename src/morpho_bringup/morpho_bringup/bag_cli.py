"""`morpho bag info|metrics|plot BAG`: inspect, measure and plot any bag with the stack's topics."""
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
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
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
        rows = {t: {"type": i["type"], "count": i["count"], "rate_hz": loop_rate(i["bag_t"])["rate_hz"]}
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
        return 0
    from .plots import plot_flight

    for p in plot_flight(flight, args.out, world):
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
