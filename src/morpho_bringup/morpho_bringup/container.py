"""Several nodes of the stack in one process, one executor: a component container.

``launch`` and ``rclcpp_components`` are not available with the PyPI wheels, so this is the
Python equivalent of a component container: every node is still its own ``Node`` (own
name, parameters, parameter file, ``ros2 run`` entry), they share one process, one DDS
participant and one executor. ``morpho run --container`` starts the onboard nodes this way.

    python -m morpho_bringup.container \\
        --node morpho_control.attitude_controller_node:AttitudeControllerNode \\
            --params-file config/params/attitude_controller.yaml -p use_sim_time:=true \\
        --node morpho_control.position_controller_node:PositionControllerNode ...

Everything after a ``--node MODULE:CLASS`` up to the next ``--node`` is that node's ROS
arguments (what would follow ``--ros-args`` under ``ros2 run``). Exit codes as a node's: 2
for a bad parameter of any node (the message names node and parameter).
"""
from __future__ import annotations

import functools
import importlib
import sys


def parse(argv: list[str]) -> list[tuple[str, str, list[str]]]:
    """``[(module, class, ros_args)]`` from the command line; ValueError on a malformed one."""
    groups: list[tuple[str, str, list[str]]] = []
    i = 0
    if not argv or argv[0] != "--node":
        raise ValueError("expected --node MODULE:CLASS [ROS arguments] ... (see --help)")
    while i < len(argv):
        if argv[i] != "--node":
            groups[-1][2].append(argv[i])
            i += 1
            continue
        if i + 1 >= len(argv) or ":" not in argv[i + 1]:
            raise ValueError(f"--node needs MODULE:CLASS, got {argv[i + 1] if i + 1 < len(argv) else 'nothing'!r}")
        module, cls = argv[i + 1].split(":", 1)
        groups.append((module, cls, []))
        i += 2
    return groups


def main(argv: list[str] | None = None) -> int:
    from morpho_msgs_py.node_params import run_nodes

    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0 if argv else 2
    try:
        groups = parse(argv)
        factories = []
        for module, cls, ros_args in groups:
            node_class = getattr(importlib.import_module(module), cls)
            factories.append(functools.partial(node_class, cli_args=["--ros-args", *ros_args]))
    except (ValueError, ImportError, AttributeError) as exc:
        print(f"[FATAL] morpho_bringup.container: {exc}", file=sys.stderr, flush=True)
        return 2
    return run_nodes(factories)


if __name__ == "__main__":
    sys.exit(main())
