"""The fuzz flight of issue 26: the whole graph (`morpho run`) hovering while the simulator
injects absurd values on each input in turn (`absurd_input` faults, morpho_sim.absurd): PX4's
HIGHRES_IMU, ATTITUDE_QUATERNION, BATTERY_STATUS and PARAM_VALUE to the bridge; /mocap/pose,
/morpho/odometry, /morpho/imu, /morpho/fold/state, /morpho/trajectory/setpoint and
/morpho/attitude/setpoint to the nodes. Each injection is an extra message beside the real
traffic; the receivers' checks are all that stands between it and the vehicle.

The promise, per run: the mission completes and lands, the vehicle's *true* position (the
simulator's, not the estimate) stays within 0.1 m of the setpoint, every input's absurd
values were refused by its receivers and counted, and nothing the stack published (the
/morpho/imu and /morpho/battery the bridge relays, the wrench and odometry the nodes publish)
carries an absurd value. Two runs: the default graph (PX4 v1.13, actuator_control) and the
strict PX4 v1.15 (rates_scheduled: the bridge schedules PX4's gains and forwards its vision
ODOMETRY, so a NaN gain from PX4 and an absurd odometry both meet the bridge).
"""
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import GRAPH_SPEED, fresh_domain_env
from conftest import node_log as log

from morpho_bringup.bags import read_topics
from morpho_bringup.flight_data import load_flight
from morpho_mavlink_bridge import core as BC
from morpho_model.limits import WORLD_COORD_MAX_M
from morpho_model.vehicle import load_vehicle
from morpho_msgs_py import convert
from morpho_sim.absurd import ABSURD_INPUTS, VARIANTS
from morpho_sim.faults import load_fault_file


REPO = Path(__file__).resolve().parents[1]
MORPHO = [sys.executable, "-m", "morpho_bringup.cli"]
FUZZ = REPO / "config" / "faults" / "fuzz_flight.yaml"      # the shipped fuzz flight, as a user runs it
SCHEDULE = load_fault_file(FUZZ)
ENVELOPE_M = 0.1          # the true position's largest distance from the setpoint (nominal hover: ~0.02 m)
HOVER = """order: snap
description: "fuzz flight: hover at 1 m while each input in turn gets absurd values"
alpha: 0.0
waypoints:
  - {t: 0.0, pos: [0.0, 0.0, -1.0], yaw: 0.0}
  - {t: %.1f, pos: [0.0, 0.0, -1.0]}
"""


def test_the_shipped_fuzz_flight_covers_every_input():
    faults = [f for f in SCHEDULE if f.kind == "absurd_input"]
    assert sorted(f.param("input") for f in faults) == sorted(ABSURD_INPUTS)
    ends = sorted((f.start_s, f.end_s) for f in faults)
    assert all(a[1] <= b[0] + 1e-9 for a, b in zip(ends, ends[1:])), "one input at a time"


def fly(tmp_path: Path, *extra):
    mission = tmp_path / "hover.yaml"
    mission.write_text(HOVER % (max(f.end_s for f in SCHEDULE) + 2.0))
    out = tmp_path / "run"
    r = subprocess.run(MORPHO + ["run", "--mission", str(mission), "--out", str(out), "--speed", GRAPH_SPEED,
                                 "--no-plots", "--no-viz", "--quiet", "--fault-clock", "mission",
                                 "--fault-file", str(FUZZ), *extra],
                       cwd=REPO, capture_output=True, text=True, timeout=600, env=fresh_domain_env())
    return r, out


def last_status(out: Path) -> dict:
    last = {}
    for _, _, values in load_flight(out / "bag").status:
        last[values["_name"]] = values
    return last


def count(values: dict, key: str) -> int:
    return int(values.get(key, 0))


def assert_nothing_absurd_published(out: Path) -> None:
    """What the stack itself published: unmarked messages only (the marked ones are the injections)."""
    topics = read_topics(out / "bag", ["/morpho/imu", "/morpho/battery", "/morpho/wrench/setpoint",
                                       "/morpho/odometry"])
    mine = {t: [r.msg for r in recs if r.msg.header.frame_id != convert.INJECTED_FRAME_ID]
            for t, recs in topics.items()}
    assert mine["/morpho/imu"] and mine["/morpho/wrench/setpoint"] and mine["/morpho/odometry"]
    lim = BC.SetpointLimits.of(load_vehicle())          # the bridge's own bounds, not copies of them
    for m in mine["/morpho/imu"]:
        w, a = m.angular_velocity, m.linear_acceleration
        assert max(abs(w.x), abs(w.y), abs(w.z)) <= BC.GYRO_MAX_RAD_S, m
        assert max(abs(a.x), abs(a.y), abs(a.z)) <= BC.ACCEL_MAX_MPS2, m
    for m in mine["/morpho/battery"]:
        assert 0.0 < m.voltage <= BC.BATTERY_VOLTAGE_MAX_V and m.percentage <= BC.BATTERY_REMAINING_MAX, m
    for m in mine["/morpho/wrench/setpoint"]:
        f, tq = m.wrench.force, m.wrench.torque
        assert all(math.isfinite(x) for x in (f.x, f.y, f.z, tq.x, tq.y, tq.z)), m
        assert abs(f.z) <= BC.SETPOINT_MARGIN * lim.thrust_n, m
        assert max(abs(tq.x), abs(tq.y), abs(tq.z)) <= BC.SETPOINT_MARGIN * lim.torque_nm, m
    for m in mine["/morpho/odometry"]:
        p = m.pose.pose.position
        assert max(abs(p.x), abs(p.y), abs(p.z)) <= WORLD_COORD_MAX_M, m


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("px4", ["kind", "strict"])
def test_absurd_values_on_every_input_in_turn_never_reach_the_vehicle(tmp_path, px4):
    r, out = fly(tmp_path, *(["--strict-px4"] if px4 == "strict" else []))
    text = r.stdout + r.stderr
    assert r.returncode == 0, text[-3000:]
    m = json.loads((out / "metrics.json").read_text())
    assert m["mission"]["completed"] and not m["crash"], text[-2000:]
    # every input got its injections, every variant several times (simulated time: not the machine's speed)
    injected = m["absurd"]["injected"]
    for f in SCHEDULE:
        name = f.param("input")
        assert injected.get(name, 0) >= int(f.duration_s * f.param("rate_hz")) - 1, (name, injected)
        assert injected[name] >= 3 * len(VARIANTS[name]), (name, injected)
    # what the vehicle did: the simulator's true position, not the estimate the stack was fed
    tt = m["absurd"]["true_tracking"]
    assert tt["samples"] > 100 and tt["max_err_m"] <= ENVELOPE_M, tt
    print(f"{px4}: injected {injected}; true tracking {tt}; estimated {m['tracking']}")
    # every receiver refused and counted what it got
    st = last_status(out)
    est, pos, att, br = st["state_estimator"], st["position_controller"], st["attitude_controller"], st["px4_bridge"]
    assert count(est, "non_finite") > 0 and count(est, "future_stamp") > 0 and count(est, "implausible") > 0, est
    for key in ("rejected.odometry.pos_ned", "rejected.odometry.vel_ned", "rejected.odometry.stamp",
                "rejected.trajectory.acc_ned", "rejected.trajectory.pos_ned", "rejected.trajectory.vel_ned"):
        assert count(pos, key) > 0, (key, pos)
    for key in ("rejected.imu.omega_fc_frd", "rejected.imu.accel_fc_frd", "rejected.imu.stamp",
                "rejected.fold.alpha_rad", "rejected.setpoint.f_des_over_m_ned", "rejected.setpoint.vel_ned",
                "rejected.setpoint.stamp"):
        assert count(att, key) > 0, (key, att)
    assert count(br, "implausible_mavlink") > 0 and count(br, "bad_mavlink") > 0 and count(br, "rejected_params") > 0, br
    bridge = log(out, "px4_bridge")
    for what in ("PX4's HIGHRES_IMU implausible, dropped", "PX4's ATTITUDE_QUATERNION implausible, dropped",
                 "PX4's BATTERY_STATUS implausible, dropped", "PX4 parameter COM_PREARM_MODE"):
        assert what in bridge, what
    if px4 == "strict":                  # the bridge forwards odometry to EKF2 and schedules PX4's gains
        assert count(br, "rejected_odometry") > 0, br
        assert "PX4 parameter MC_ROLLRATE_K" in bridge
        # the scheduled gains stayed PX4's true ones (a NaN "original" would fail the sync or the factor)
        assert br["param_sync"] != "FAILED" and math.isfinite(float(br["k_roll"])), br
    assert_nothing_absurd_published(out)
