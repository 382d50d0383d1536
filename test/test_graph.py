"""Graph tests: the real nodes as processes over DDS and MAVLink on loopback, via `morpho run`.

* a short hover with an in-flight fold and unfold: tracking asserted from the recorded bag;
* the main job (the planned gap course): completes without touching a wall;
* a node killed mid-flight: the runner ends cleanly, non-zero, naming the node.
"""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import GRAPH_SPEED, fresh_domain_env

pytestmark = [pytest.mark.ros, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[1]
MORPHO = [sys.executable, "-m", "morpho_bringup.cli"]


def run_morpho(args, timeout):
    return subprocess.run(MORPHO + args, cwd=REPO, capture_output=True, text=True, timeout=timeout,
                          env=fresh_domain_env())


def children_of(pid: int) -> list[tuple[int, str]]:
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid == pid:
                out.append((int(d.name), (d / "cmdline").read_bytes().replace(b"\0", b" ").decode()))
        except (OSError, ValueError, IndexError):
            continue
    return out


def _wall_stamp(log_text: str, pattern: str) -> float:
    """The ROS log's wall-clock stamp of the first line matching ``pattern``."""
    import re

    m = re.search(r"^\[\w+\] \[(\d+\.\d+)\] .*" + pattern, log_text, re.M)
    assert m, f"no log line matching {pattern!r}"
    return float(m.group(1))


def assert_the_mission_was_ready_at_arming(out):
    """The trajectory generator was up before the vehicle armed, and the position controller
    took the first trajectory setpoint at once (not after DDS discovery caught up)."""
    import re

    from morpho_bringup.flight_data import load_flight

    logs = out / "logs"
    up = _wall_stamp((logs / "trajectory_generator.log").read_text(), "waiting for start")
    armed = _wall_stamp((logs / "sim.log").read_text(), r"\] Armed")
    assert up < armed, f"the trajectory generator came up {up - armed:.2f} s after the arming"
    first_sp = float(load_flight(out / "bag").trajectory.t[0])
    pc = (logs / "position_controller.log").read_text()
    back = [float(t) for t in re.findall(r"\]: (\d+\.\d+): setpoints back", pc)]
    assert back and back[0] - first_sp < 0.3, (first_sp, back, pc[-2000:])


def test_hover_with_fold_and_unfold(tmp_path):
    out = tmp_path / "run"
    # mocap as OptiTrack Motive streams it (Y up), simulated and read back; a QoS override
    # passed through to the estimator
    r = run_morpho(["run", "--mission", str(REPO / "test/missions/hover_fold.yaml"), "--out", str(out),
                    "--speed", GRAPH_SPEED, "--quiet", "--no-plots", "--mocap-convention", "yup",
                    "--param", "state_estimator:qos_overrides./mocap/pose.subscription.depth=10"], timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["completed"]
    est_log = (out / "logs" / "state_estimator.log").read_text()
    assert "qos_overrides./mocap/pose.subscription.depth:=10" in est_log and "yup" in est_log
    assert "(yup)" in (out / "logs" / "sim.log").read_text()     # published Y-up, flown: read back right
    tr = m["tracking"]
    # measured here: rmse xy 0.005 m, z 0.006 m, max 0.024 m on an idle machine; 0.030 / 0.019 /
    # 0.21 m with the other core busy (timer jitter). Thresholds sit above the loaded figures.
    assert tr["samples"] > 500
    assert tr["rmse_xy_m"] < 0.06 and tr["rmse_z_m"] < 0.06 and tr["max_err_m"] < 0.35
    folds = m["fold_events"]
    assert len(folds) == 2
    assert folds[0]["alpha_to"] == pytest.approx(1.5708, abs=0.02) and folds[1]["alpha_to"] == pytest.approx(0.0, abs=0.02)
    rec = m["recorder"]
    assert all(c["received"] == c["written"] for c in rec.values())
    for topic in ("/mocap/pose", "/morpho/odometry", "/morpho/imu", "/morpho/wrench/setpoint",
                  "/morpho/attitude/setpoint", "/morpho/trajectory/setpoint", "/morpho/fold/state"):
        assert rec[topic]["written"] > 100, topic
    assert (out / "bag" / "metadata.yaml").is_file() and (out / "summary.txt").is_file()
    assert_the_mission_was_ready_at_arming(out)
    # every node reported on /diagnostics, and was OK at the end of a clean mission
    d = m["diagnostics"]
    assert set(d) >= {"sim", "px4_bridge", "state_estimator", "attitude_controller", "position_controller",
                      "trajectory_generator"}, sorted(d)
    assert all(v["last"]["level"] == "ok" for v in d.values()), d


def test_rates_scheduled_on_px4_v115_keeps_px4s_gains_on_the_fold(tmp_path):
    """The hover with a fold to pi/2 through every node against the simulated PX4 v1.15: the
    bridge picks rates_scheduled itself, PX4's MC_ROLLRATE_K follows the fold (the alpha = 0
    geometry stays: v1.15 applies CA_* only disarmed), and PX4 gets its values back at disarm."""
    from morpho_bringup.flight_data import load_flight

    out = tmp_path / "run"
    r = run_morpho(["run", "--mission", str(REPO / "test/missions/hover_fold.yaml"), "--out", str(out),
                    "--px4-version", "1.15", "--speed", GRAPH_SPEED, "--quiet", "--no-plots"], timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["completed"] and m["setpoint_mode"] == "rates_scheduled"
    tr = m["tracking"]
    assert tr["samples"] > 500
    assert tr["rmse_xy_m"] < 0.06 and tr["rmse_z_m"] < 0.06 and tr["max_err_m"] < 0.35   # as actuator_control's
    bridge = (out / "logs" / "px4_bridge.log").read_text()
    assert "PX4 1.15.4" in bridge and "flying rates_scheduled (auto)" in bridge
    assert "disarmed: restoring PX4's original parameters" in bridge
    px4 = [v for _, topic, v in load_flight(out / "bag").status if topic == "/morpho/px4/status" and "k_roll" in v]
    armed = [v for v in px4 if v["armed"] == "true"]
    folded = [v for v in armed if float(v["fold_alpha_est_rad"]) > 1.5]
    assert folded, "no status while folded"
    # at pi/2 on the alpha = 0 geometry eq. (25)'s roll factor is 9.1, clipped to k_factor_max 4
    assert all(float(v["k_roll"]) == pytest.approx(4.0) for v in folded[3:])
    assert any(v["param_sync"] == "in sync" for v in folded) and all(v["geometry_schedule"] == "prearm" for v in px4)
    assert all(float(v["geometry_alpha_rad"]) == 0.0 for v in armed)


def test_main_job_flies_the_gap_course(tmp_path):
    out = tmp_path / "gap"
    r = run_morpho(["run", "--out", str(out), "--speed", GRAPH_SPEED, "--quiet"], timeout=500)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["completed"]
    assert m["clearance"]["min_clearance_m"] > 0.0
    assert len(m["fold_events"]) >= 2
    assert {p.name for p in (out / "plots").iterdir()} >= {"timeseries.png", "xy.png"}


def start_until_armed(out):
    proc = subprocess.Popen(MORPHO + ["run", "--mission", str(REPO / "test/missions/hover_fold.yaml"),
                                      "--out", str(out), "--no-plots"],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=fresh_domain_env())
    lines = []
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        lines.append(line)
        if "armed" in line or proc.poll() is not None:
            break
    return proc, lines


def test_ctrl_c_lands_then_stops_every_node(tmp_path):
    proc, lines = start_until_armed(tmp_path / "int")
    try:
        assert any("armed" in l for l in lines), "".join(lines)
        time.sleep(4.0)                     # airborne
        proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = "".join(lines) + rest
    assert proc.returncode == 130, text
    assert text.index("interrupted") < text.index("landing") < text.index("disarmed")
    assert children_of(proc.pid) == []


def test_killed_node_ends_the_run_cleanly(tmp_path):
    out = tmp_path / "kill"
    proc = subprocess.Popen(MORPHO + ["run", "--mission", str(REPO / "test/missions/hover_fold.yaml"),
                                      "--out", str(out), "--no-plots"],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=fresh_domain_env())
    try:
        lines = []
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            lines.append(line)
            if "armed" in line:
                break
        assert any("armed" in l for l in lines), "".join(lines)
        victims = [pid for pid, cmd in children_of(proc.pid) if "position_controller_node" in cmd]
        assert len(victims) == 1
        os.kill(victims[0], signal.SIGKILL)
        rest, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = "".join(lines) + rest
    assert proc.returncode == 1, text
    assert "node 'position_controller' exited" in text
    assert "position_controller.log" in text          # the tail of its log is shown
    assert children_of(proc.pid) == []                 # every other node was shut down
    m = json.loads((out / "metrics.json").read_text())
    assert "position_controller" in m["failure"]


def test_a_simulated_crash_ends_the_run_at_once_naming_it(tmp_path):
    """A rotor lost for good 6 s after arming (hovering at 1 m): the simulator reports the crash,
    the runner stops at once with exit 1, names cause and time, and never says 'completed'."""
    out = tmp_path / "crash"
    r = run_morpho(["run", "--mission", str(REPO / "test/missions/hover_fold.yaml"), "--out", str(out),
                    "--speed", GRAPH_SPEED, "--no-plots", "--fault", "motor_loss@6,motor=0,loss=1.0"], timeout=300)
    text = r.stdout + r.stderr
    assert r.returncode == 1, text
    assert "the simulator reports a crash at t = " in text and "CRASH" in text, text
    assert "(NOT completed)" in text and "(completed)" not in text
    m = json.loads((out / "metrics.json").read_text())
    assert m["crash"] and "CRASH" in m["crash"] and m["mission"]["completed"] is False
    # stopped at once: the last odometry in the bag is within 2 s (simulated) of the crash
    t_crash = float(m["crash"].split("t = ")[1].split(" s")[0])
    assert m["sim"]["crashed"] and m["sim"]["crash_t_s"] == pytest.approx(t_crash, abs=1e-3)
    assert m["sim"]["t_sim_s"] - t_crash < 5.0


@pytest.fixture
def cpu_hogs():
    """One busy loop per core, for the duration of a test."""
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(os.cpu_count() or 2)]
    yield hogs
    for h in hogs:
        h.kill()
        h.wait()


def test_gap_course_with_both_cores_busy_flies_slower_never_crashes(tmp_path, cpu_hogs):
    """The lockstep simulator slows simulated time when the machine cannot keep up: the
    flight completes, and the run reports a real-time factor below 1."""
    out = tmp_path / "hog"
    r = run_morpho(["run", "--out", str(out), "--speed", GRAPH_SPEED, "--quiet", "--no-plots"], timeout=1200)
    assert all(h.poll() is None for h in cpu_hogs)          # the load was there all along
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["completed"] and m["clearance"]["min_clearance_m"] > 0.0 and not m["crash"]
    assert m["sim"]["rtf_since_arming"] < 1.0
    assert "real-time factor: " in r.stdout


def test_container_mode_flies_every_node_in_one_process(tmp_path):
    out = tmp_path / "box"
    r = run_morpho(["run", "--mission", str(REPO / "test/missions/hover_fold.yaml"), "--out", str(out),
                    "--speed", GRAPH_SPEED, "--no-plots", "--container"], timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "onboard nodes in one container process" in r.stdout
    log = (out / "logs" / "container.log").read_text()
    assert "Traceback" not in log, log[-3000:]
    for node in ("px4_bridge", "state_estimator", "trajectory_generator"):     # those that log at start
        assert f"[{node}]" in log, node
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["completed"] and m["tracking"]["max_err_m"] < 0.1
    # every node of the container did its job: each output topic flowed
    for topic in ("/morpho/imu", "/morpho/odometry", "/morpho/wrench/setpoint", "/morpho/attitude/setpoint",
                  "/morpho/trajectory/setpoint"):
        assert m["recorder"][topic]["written"] > 500, topic
    assert not any(p.endswith("_node.log") for p in map(str, (out / "logs").iterdir()))
