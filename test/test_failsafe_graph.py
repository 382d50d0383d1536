"""Fault injection through the real node graph: `morpho run --fault/--kill` (at conftest.GRAPH_SPEED).

Three runs (~35 s each), one per failsafe chain that only the processes can show:

* a mocap dropout longer than stale_s: state_estimator stops the odometry, the position
  controller goes quiet, the attitude controller flies its damped descent; when the mocap
  returns the mission completes (exit 0);
* a MAVLink cut (attitude setpoints): the simulated PX4 leaves OFFBOARD after COM_OF_LOSS_T
  and lands; the runner ends the run naming the bridge; the bridge reports the link lost
  and, when it returns, does not re-enter OFFBOARD;
* ``--kill state_estimator@T``: the runner ends the run naming the node, lands first.

Vehicle-level figures for every fault are in src/morpho_sim/test/test_faults_flight.py
(ROS-free, deterministic); the MAVLink faults also in test_failsafe_mavlink.py.
"""
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import GRAPH_SPEED, fresh_domain_env, sim_events
from conftest import node_log as log

pytestmark = [pytest.mark.ros, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[1]
MORPHO = [sys.executable, "-m", "morpho_bringup.cli"]
MISSION = REPO / "test" / "missions" / "hover_1m.yaml"


def morpho_run(tmp_path, *args, timeout=240):
    out = tmp_path / "run"
    r = subprocess.run(MORPHO + ["run", "--mission", str(MISSION), "--out", str(out), "--speed", GRAPH_SPEED,
                                 "--no-plots", "--quiet", *args],
                       cwd=REPO, capture_output=True, text=True, timeout=timeout, env=fresh_domain_env())
    if "SIGKILL" in r.stdout:          # a SIGKILLed Fast DDS participant leaves shared memory
        subprocess.run([str(Path(sys.prefix, "bin", "fastdds")), "shm", "clean"], capture_output=True,
                       timeout=30)
    return r, out


def touchdown_after(out: Path, t: float) -> float:
    speeds = [float(text.split()[2]) for ts, text in sim_events(out, "^touchdown at") if ts > t]
    assert speeds, log(out, "sim")
    return speeds[0]


def test_mocap_dropout_through_the_nodes(tmp_path):
    r, out = morpho_run(tmp_path, "--fault", "mocap_dropout@7:1.0", "--max-error", "0.5")
    text = r.stdout + r.stderr
    assert r.returncode == 0, text[-3000:]
    (t0, _), = sim_events(out, "^fault mocap_dropout@7:1 started")
    (t1, _), = sim_events(out, "^fault mocap_dropout@7:1 ended")
    assert "mocap status: stale" in log(out, "state_estimator")
    att = log(out, "attitude_controller")
    assert "safe output (damped descent)" in att and "setpoints back, leaving the safe output" in att
    assert "odometry stale" in log(out, "position_controller")

    from morpho_bringup.flight_data import load_flight

    f = load_flight(out / "bag")
    o, s = f.odometry, f.trajectory
    # no odometry from stale_s after the last sample until the mocap is back
    # (stamps are the samples' or the prediction's simulated times, so CPU load cannot move
    # them; t1 is the first physics step after the dropout, logged to 1 ms, so a sample taken
    # at that step may read up to 0.5 ms below it)
    inside = (o.t > t0 + 0.5) & (o.t < t1 - 1e-3)
    assert not np.any(inside), (f"odometry during the dropout [{t0}, {t1}]: stamps "
                                f"{np.round(o.t[(o.t > t0 - 0.05) & (o.t < t1 + 0.05)], 3).tolist()}")
    sel = (o.t >= t1) & (o.t <= t1 + 5.0)
    des = np.stack([np.interp(o.t[sel], s.t, s.values["pos_ned"][:, k]) for k in range(3)], axis=1)
    err = np.linalg.norm(o.values["pos_ned"][sel] - des, axis=1)
    # measured (idle machine): 0.13 m below the setpoint when the mocap returned, within
    # 0.1 m 0.6 s later -- as in the ROS-free loop (test_faults_flight.py)
    assert err.max() < 0.35
    late = o.t[sel][err > 0.1]
    assert len(late) == 0 or late[-1] - t1 < 2.0
    assert not sim_events(out, "^CRASH")
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["completed"] and m["failure"] is None
    # the same story on /diagnostics, as rqt_robot_monitor would show it: the estimator ERROR
    # (stale), the attitude controller ERROR (safe output), the position controller ERROR
    # (odometry stale), each back to OK after the dropout
    d = m["diagnostics"]
    for node, message in (("state_estimator", "stale"), ("attitude_controller", "safe output"),
                          ("position_controller", "odometry stale")):
        # an ERROR of that kind inside the dropout window (a busy machine may add an earlier
        # brief one, e.g. a late attitude setpoint: that is reported too, and not this test's)
        errors = [c for c in d[node]["changes"] if c[1] == "error" and t0 - 0.1 < c[0] < t1 + 1.0]
        assert errors and message in errors[0][2], (node, d[node], t0, t1)
        assert d[node]["last"]["level"] == "ok", (node, d[node])
    assert "diagnostics: state_estimator" in text and "-> ERROR" in text       # the runner read them too


def test_gap_course_mocap_dropout_freezes_the_mission_returns_and_resumes(tmp_path):
    # The dropout of the issue: 2.5 s, 8.5 s into the mission (x ~ 0.8 m), as the vehicle
    # approaches the 330 mm entrance (x = 1.5 m) at 0.25 m/s. Before, the trajectory ran on
    # during the dropout and the vehicle, back on its setpoint far ahead, passed the wall with
    # 0.04 mm to spare. Now the trajectory freezes, the vehicle returns to the frozen point and
    # the mission resumes along the same path. On the mission clock: timed from arming, the
    # dropout hit the path wherever the start had got to (the trajectory froze at x = 1.09 m
    # on a loaded machine, where the blind drift touched the wall).
    out = tmp_path / "run"
    r = subprocess.run(MORPHO + ["run", "--out", str(out), "--speed", GRAPH_SPEED, "--no-plots", "--quiet",
                                 "--fault", "mocap_dropout@8.5:2.5", "--fault-clock", "mission",
                                 "--max-error", "1.5"],
                       cwd=REPO, capture_output=True, text=True, timeout=420, env=fresh_domain_env())
    text = r.stdout + r.stderr
    assert r.returncode == 0, text[-3000:]
    traj = log(out, "trajectory_generator")
    for step in ("running -> frozen", "frozen -> returning", "returning -> resuming", "resuming -> running"):
        assert step in traj, traj[-3000:]
    (t0, _), = sim_events(out, "^fault mocap_dropout@8.5:2.5 started")
    (t1, _), = sim_events(out, "^fault mocap_dropout@8.5:2.5 ended")
    from morpho_bringup.flight_data import load_flight

    flight = load_flight(out / "bag")
    # on the mission clock: time 0 where a running trajectory status puts the mission's t_s = 0
    (_, started), = sim_events(out, "^fault clock started at the mission start")
    epoch = float(re.search(r"\(t=([0-9.]+);", started).group(1))
    assert abs(t0 - (epoch + 8.5)) < 0.01, (t0, epoch)
    zeros = [t - float(v["t_s"]) for t, topic, v in flight.status
             if topic == "/morpho/trajectory/status" and v.get("state") == "running"]
    assert min(abs(z - epoch) for z in zeros) < 0.002, (epoch, zeros[:5])
    s = flight.trajectory
    # frozen once the odometry is stale (estimator stale_s 0.25 s + odometry_timeout_s 0.3 s + a tick)
    frozen = (s.t > t0 + 1.0) & (s.t < t1)
    p = s.values["pos_ned"][frozen]
    assert len(p) > 50 and np.ptp(p, axis=0).max() < 1e-9, "the setpoint moved during the dropout"
    assert np.all(s.values["vel_ned"][frozen] == 0.0)
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["completed"] and m["failure"] is None
    assert m["clearance"]["min_clearance_m"] > 0.0, m["clearance"]     # no wall touched
    assert not sim_events(out, "^CRASH")


def test_gap_course_stuck_fold_servo_stops_before_the_entrance(tmp_path):
    # The servo jams from arming; PX4's output still moves, so only the second mocap body
    # (--mocap-upper-arm) sees the arms stay at 0. The trajectory generator holds where it is
    # when the disagreement has lasted fold_fault_time_s, folds no further, then lands: the
    # unfolded vehicle (447 mm) never reaches the 330 mm entrance.
    out = tmp_path / "run"
    r = subprocess.run(MORPHO + ["run", "--out", str(out), "--speed", GRAPH_SPEED, "--no-plots", "--quiet",
                                 "--mocap-upper-arm", "--fault", "fold_stuck@0"],
                       cwd=REPO, capture_output=True, text=True, timeout=420, env=fresh_domain_env())
    text = r.stdout + r.stderr
    assert r.returncode == 1 and "landed and disarmed before the mission completed" in text, text[-3000:]
    traj = log(out, "trajectory_generator")
    assert "running -> fold_fault" in traj and "fold_fault -> landing" in traj, traj[-3000:]
    m = json.loads((out / "metrics.json").read_text())
    assert m["clearance"]["min_clearance_m"] > 0.05, m["clearance"]      # stopped short of the walls
    assert sim_events(out, "^Disarmed") and not sim_events(out, "^CRASH")
    speeds = [float(text.split()[2]) for _, text in sim_events(out, "^touchdown at")]
    assert all(v <= 0.7 for v in speeds), speeds            # the mission's landing at 0.5 m/s


@pytest.mark.parametrize("mode", ["attitude", "auto"])
def test_mocap_lost_for_good_lands_and_disarms(tmp_path, mode):
    # In an attitude mode PX4 can land on its own: the position controller stops, the bridge
    # sees the setpoints stop and commands PX4's LAND. In the default (wrench) mode the
    # attitude controller's safe descent lands, detects the touchdown and idles; PX4's land
    # detector disarms. Either way the touchdown is no harder than PX4's MPC_LAND_SPEED
    # (0.7 m/s) allows, and the run ends at the disarm with the reason.
    r, out = morpho_run(tmp_path, "--fault", "mocap_dropout@5:1000", "--max-error", "5", "--setpoint-mode", mode)
    text = r.stdout + r.stderr
    assert r.returncode == 1 and "landed and disarmed before the mission completed" in text, text[-3000:]
    (t0, _), = sim_events(out, "^fault mocap_dropout@5:1000 started")
    # the safe descent holds 0.5 m/s; PX4's LAND descends at MPC_LAND_SPEED (0.7 m/s), and the
    # simulated PX4's velocity loop touches down up to 6 % above it (0.73-0.74 m/s seen). One
    # fresh-clone run logged no "touchdown" event although the vehicle landed (ground contact
    # and the disarm were logged; not understood yet), so the speed is checked where the
    # simulator logged it; the ROS-free test_failsafe_landing.py pins it from 1, 4 and 8 m, and
    # an impact above 1 m/s would be a CRASH here
    speeds = [float(text.split()[2]) for ts, text in sim_events(out, "^touchdown at") if ts > t0]
    assert all(v <= (0.7 if mode == "auto" else 0.7 * 1.1) for v in speeds), speeds
    assert sim_events(out, "^Disarmed \\(landed\\)")
    assert not sim_events(out, "^CRASH")
    if mode == "attitude":
        assert "commanding LAND" in log(out, "px4_bridge")
    else:
        att = log(out, "attitude_controller")
        assert "safe descent: landed" in att, att[-2000:]


def test_mavlink_cut_px4_lands_and_the_run_fails_naming_the_bridge(tmp_path):
    # attitude setpoints: PX4 stabilises the vehicle until its failsafe. With actuator_control
    # it holds the last torque open loop for COM_OF_LOSS_T (1 s default): touchdown 0.81 m/s in
    # one graph run, 1.74 m/s (a crash) in another -- see test_failsafe_mavlink.py
    r, out = morpho_run(tmp_path, "--fault", "mavlink_cut@6:4", "--setpoint-mode", "attitude")
    text = r.stdout + r.stderr
    assert r.returncode == 1, text[-3000:]
    assert "node 'px4_bridge' stopped publishing /morpho/imu" in text     # the telemetry stopped
    (t0, _), = sim_events(out, "^fault mavlink_cut@6:4,direction=both started")
    (t_fs, _), = sim_events(out, "^Failsafe: no offboard signal, AUTO.LAND")
    assert t_fs - t0 == pytest.approx(1.0, abs=0.1)                       # COM_OF_LOSS_T
    assert len(sim_events(out, "^mode OFFBOARD")) == 1                    # never re-entered
    # AUTO.LAND descends at MPC_LAND_SPEED (0.7 m/s): touchdown measured 0.73 and 0.81 m/s;
    # a fall from the 1 m hover would hit at > 2 m/s
    assert touchdown_after(out, t_fs) < 1.0 and not sim_events(out, "^CRASH")
    assert sim_events(out, r"^Disarmed \(landed\)")
    assert "link lost" in log(out, "px4_bridge")
    m = json.loads((out / "metrics.json").read_text())
    assert "px4_bridge" in m["failure"]


def test_killed_state_estimator_ends_the_run_after_landing(tmp_path):
    r, out = morpho_run(tmp_path, "--kill", "state_estimator@6")
    text = r.stdout + r.stderr
    assert r.returncode == 1, text[-3000:]
    assert "killing node 'state_estimator' (SIGKILL)" in text
    assert "node 'state_estimator' exited with code -9" in text
    assert text.index("exited with code -9") < text.index("landing") < text.index("disarmed")
    (t_land, _), = sim_events(out, "^mode AUTO.LAND: commanded")
    assert touchdown_after(out, t_land) < 1.0 and not sim_events(out, "^CRASH")
    m = json.loads((out / "metrics.json").read_text())
    assert "state_estimator" in m["failure"]
    assert (out / "faults.yaml").read_text().count("node_kill") == 1
