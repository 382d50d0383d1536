"""`morpho`: one command for the whole stack.

Each subcommand lives in the package that owns it and is imported only when used, so
``morpho design`` works without ROS. Exit codes: 0 success, 1 failure of the job itself
(e.g. a crashed simulation), 2 bad input (file, field or flag).
"""
from __future__ import annotations

import importlib
import importlib.util
import sys

#: subcommand -> (module, function, one-line help)
SUBCOMMANDS = {
    "design": ("morpho_model.design_cli", "main", "vehicle design report: tilt, adaptation, width, linkage, B(alpha)"),
    "traj": ("morpho_trajectory.cli", "traj_main", "solve and check a mission file's trajectory"),
    "plan": ("morpho_trajectory.cli", "plan_main", "plan a narrow-gap mission from a world file"),
    "sim": ("morpho_sim.cli", "main", "fly the paper's evaluation scenarios in the ROS-free simulator"),
    "run": ("morpho_bringup.runner", "main", "start the node graph (simulation or bench)"),
    "bag": ("morpho_bringup.bag_cli", "main", "inspect, measure and plot rosbags"),
    "netns": ("morpho_bringup.netns", "main", "network namespaces to rehearse the onboard/ground split (root)"),
    "calibrate": ("morpho_bringup.calibrate", "main", "thrust calibration (rotors.thrust_scale, MPC_THR_HOVER) from a hover bag"),
    "px4-step": ("morpho_bringup.px4_step", "main",
                 "roll step at a fold through the simulated PX4 v1.15, PX4 gain/geometry scheduling on and off"),
}


def _usage() -> str:
    lines = ["usage: morpho <command> [options]   (morpho <command> --help for details)", "", "commands:"]
    for name, (module, _, text) in SUBCOMMANDS.items():
        available = importlib.util.find_spec(module.rsplit(".", 1)[0]) is not None
        try:
            available = available and importlib.util.find_spec(module) is not None
        except ModuleNotFoundError:
            available = False
        lines.append(f"  {name:<8} {text}{'' if available else '  [not available in this build]'}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(_usage())
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in SUBCOMMANDS:
        print(f"morpho: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    module_name, func_name, _ = SUBCOMMANDS[name]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name):
            print(f"morpho: command {name!r} is not available in this build ({exc.name} missing)",
                  file=sys.stderr)
            return 2
        raise
    return int(getattr(module, func_name)(rest) or 0)


if __name__ == "__main__":
    sys.exit(main())
