"""`morpho design`: the vehicle design report (tilt, adaptation, width, linkage, B(alpha))."""
from __future__ import annotations

import argparse
import json
import sys

from .config import ConfigError
from .design import design_report, format_report, write_plots
from .vehicle import load_vehicle


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="morpho design",
        description="Print the design report of a MorphoCopter vehicle file: motor tilt design "
                    "(eq. 8-10), gain adaptation factors (eq. 25), width and length against the "
                    "fold, four-bar linkage synthesis and as-built check, and the control "
                    "effectiveness B(alpha).")
    p.add_argument("--config", metavar="PATH", default=None,
                   help="vehicle YAML (default: config/vehicles/morphocopter_4_2.yaml)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument("--plots", metavar="DIR", default=None,
                   help="also write adaptation.png, width.png and linkage.png into DIR")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        vehicle = load_vehicle(args.config)
    except ConfigError as exc:
        print(f"morpho design: {exc}", file=sys.stderr)
        return 2
    report = design_report(vehicle)
    if args.plots:
        try:
            report["plots"] = [str(p) for p in write_plots(vehicle, args.plots)]
        except OSError as exc:      # unwritable or missing parent: a bad --plots, not a crash
            print(f"morpho design: --plots {args.plots}: cannot write ({exc.strerror or exc})",
                  file=sys.stderr)
            return 2
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(format_report(report))
        for path in report.get("plots", []):
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
