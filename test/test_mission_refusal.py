"""A mission beyond the vehicle's limits is refused before anything flies, naming segment and limit.

Waypoint times given by the user are flown as given (``solve_mission`` allocates only missing
times), so a too-short time asks for more speed, tilt, thrust or fold rate than the vehicle
has. ``morpho run`` refuses it before it starts the graph, and the trajectory node refuses it
at start-up (exit 2, the same message): a lab that starts the nodes with ``ros2 run`` is
protected too.
"""
from __future__ import annotations

import contextlib
import io
import sys

import pytest

from morpho_model.vehicle import load_vehicle
from morpho_trajectory.mission import load_mission
from morpho_trajectory.trajectory import solve_mission

V = load_vehicle()
FAST = """order: snap
alpha: 0.0
waypoints:
  - {t: 0.0, pos: [0.0, 0.0, -1.0], yaw: 0.0}
  - {t: 1.0, pos: [0.0, 0.0, -1.0]}
  - {t: 2.0, pos: [4.0, 0.0, -1.0]}
"""
FOLD = """order: snap
waypoints:
  - {t: 0.0, pos: [0.0, 0.0, -1.0], yaw: 0.0, alpha: 0.0}
  - {t: 0.3, pos: [0.0, 0.0, -1.0], alpha: 1.5}
"""


def write(tmp_path, text, name="m.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def run_main(argv):
    from morpho_bringup.runner import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv)
    return rc, err.getvalue()


def test_morpho_run_refuses_naming_segment_and_limit(tmp_path):
    mission = write(tmp_path, FAST)
    traj = solve_mission(load_mission(mission), V)          # it solves: only the limits refuse it
    assert traj.duration_s > 0
    rc, msg = run_main(["--mission", str(mission), "--out", str(tmp_path / "run")])
    assert rc == 2, msg
    assert "infeasible trajectory" in msg and "speed" in msg and "segment 1" in msg and "limit" in msg, msg
    assert "m.yaml" in msg, msg
    assert not (tmp_path / "run").exists()


def test_morpho_run_refuses_a_fold_faster_than_the_servo(tmp_path):
    # the fold schedule is checked when the mission is solved (FoldError), before the limits
    mission = write(tmp_path, FOLD)
    rc, msg = run_main(["--mission", str(mission), "--out", str(tmp_path / "run")])
    assert rc == 2 and "waypoints[1]" in msg and "fold" in msg and "rad/s" in msg, msg
    assert not (tmp_path / "run").exists()


@pytest.mark.ros
def test_trajectory_node_refuses_at_start_up(processes, tmp_path):
    mission = write(tmp_path, FAST)
    node = processes.start([sys.executable, "-m", "morpho_trajectory.trajectory_generator_node", "--ros-args",
                            "-p", f"mission_file:={mission}"], "node")
    assert node.wait(timeout=60) == 2, processes.log_text(node)
    log = processes.log_text(node)
    fatal = [line for line in log.splitlines() if line.startswith("[FATAL]")]
    assert len(fatal) == 1 and "mission_file" in fatal[0] and "speed" in fatal[0] and "segment 1" in fatal[0], log
    assert "Traceback" not in log
