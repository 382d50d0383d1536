"""Each injected fault flown in the ROS-free closed loop, with its expected outcome.

The closed loop runs the nodes' decision logic (morpho_control.loops), so these are the
stack's failsafes at vehicle level: deterministic per seed, ~0.5 s each. The measured
figures (seeds 0-2) are in docs/failure-modes.md; thresholds sit above the worst seed.
Hover at (0, 0, -1.2) m; fault times from the start of the run.
"""
import json
import math

import numpy as np
import pytest

from morpho_sim.cli import main as sim_main
from morpho_sim.faults import FaultSchedule, parse_fault_spec
from morpho_sim.scenarios import run_scenario

pytestmark = pytest.mark.slow

# state estimator stale_s 0.25 (its last, predicted odometry) + attitude controller setpoint
# timeout 0.1 (the nodes' defaults, config/params/*.yaml); the position controller computes
# on each odometry sample, so its own odometry timeout no longer adds to the delay
SAFE_OUTPUT_DELAY_S = 0.35


def fly(scenario, alpha, specs, duration, seed=0):
    faults = FaultSchedule([parse_fault_spec(s) for s in specs])
    run = run_scenario(scenario, alpha, seed=seed, duration_s=duration, faults=faults)
    f = faults.faults[0]
    end = f.end_s if math.isfinite(f.end_s) else f.start_s
    return run.result, run.result.fault_outcome(f.start_s, end), f


def test_short_mocap_dropout_is_bridged_by_prediction():
    _, o, _ = fly("hover", 0.0, ["mocap_dropout@3:0.2"], 6.0)
    assert o["safe_output_s"] is None                      # 0.2 s < stale_s: odometry predicted
    assert o["max_err_m"] < 0.05 and not o["crashed"]


@pytest.mark.parametrize("alpha", [0.0, math.pi / 2])
def test_mocap_dropout_beyond_stale_descends_then_recovers(alpha):
    r, o, f = fly("hover", alpha, ["mocap_dropout@3:1.0"], 8.0)
    first, last = o["safe_output_s"]
    assert first == pytest.approx(f.start_s + SAFE_OUTPUT_DELAY_S, abs=0.03)
    assert f.end_s <= last <= f.end_s + 0.1                # released as soon as odometry is back
    assert not np.any(r.odometry_ok[(r.t > f.start_s + 0.26) & (r.t < f.end_s)])
    # measured: max error 0.13-0.16 m (altitude), back within 0.1 m 0.52-0.62 s after the mocap
    assert not o["crashed"] and o["max_err_m"] < 0.25 and o["recovered_s"] < 1.2
    assert o["max_tilt_deg"] < 3.0                         # the safe output holds the vehicle level


def test_mocap_lost_for_good_lands_softly():
    r, o, _ = fly("hover", 0.0, ["mocap_dropout@3"], 15.0)
    # the damped descent (0.5 m/s from the IMU) reaches the ground in ~2.6 s; measured
    # touchdown 0.45-0.52 m/s (seeds 0-2); the plant's crash threshold is 1 m/s
    assert not o["crashed"], o["crash_reason"]
    assert 0.0 < o["ground_impact_speed_mps"] < 0.8
    # and it stays down, through the idle step at failsafe_idle_after_s (10 s) as well
    down = np.flatnonzero(r.pos_ned[:, 2] >= -1e-6)
    assert len(down) and np.all(r.pos_ned[down[0]:, 2] >= -0.01)
    assert r.safe_output[-1] and o["max_tilt_deg"] < 3.0


def test_mocap_freeze_is_detected_and_recovers():
    r, o, f = fly("hover", 0.0, ["mocap_freeze@3:1.0"], 8.0)
    first, last = o["safe_output_s"]
    # 25 identical poses (0.21 s at 120 Hz) flag the tracker frozen: no odometry from then on
    assert f.start_s + 0.3 < first < f.start_s + SAFE_OUTPUT_DELAY_S + 0.03
    assert f.end_s <= last <= f.end_s + 0.1
    assert not o["crashed"] and o["max_err_m"] < 0.25 and o["recovered_s"] < 1.2


def test_mocap_latency_spike_is_compensated():
    _, o, _ = fly("hover", 0.0, ["mocap_latency@3:3,latency_s=0.1"], 8.0)
    assert o["safe_output_s"] is None and o["max_err_m"] < 0.05


@pytest.mark.parametrize("alpha,motor", [(0.0, 0), (0.0, 3), (math.pi / 2, 2)])
def test_partial_motor_loss_is_survived(alpha, motor):
    r, o, _ = fly("hover", alpha, [f"motor_loss@3,motor={motor},loss=0.3"], 12.0)
    # measured: max error 0.34-0.53 m, tilt 6-10 deg; a steady offset of ~0.27 m remains
    # because the attitude and position integrators reach their clamps (failure-modes.md)
    assert not o["crashed"], o["crash_reason"]
    assert o["max_tilt_deg"] < 15.0 and o["max_err_m"] < 0.7
    assert np.linalg.norm(r.errors_m()[-1]) < 0.35


def test_a_motor_out_is_lost_and_the_cause_is_named(capsys):
    rc = sim_main(["hover", "--alpha", "0", "--duration", "6", "--fault", "motor_loss@3,motor=0,loss=1"])
    out = capsys.readouterr().out
    assert rc == 1 and "CRASHED: ground impact" in out     # no motor-failure mode in this stack


@pytest.mark.parametrize("alpha,spec,max_err,recovered", [
    (0.0, "wind_gust@3:2,speed_mps=5", 0.3, 0.5),                       # measured 0.20 m, 0.01 s
    # measured 0.38 m, 2.56-2.61 s: the 8 m/s gust winds the position integral to its clamp
    # (1 m/s^2), which after the gust pushes 0.19 m the other way and unwinds in the 1 s
    # integral mode (vehicle file)
    (math.pi / 2, "wind_gust@3:2,speed_mps=8,heading_deg=90", 0.5, 3.0),
])
def test_wind_gust_is_rejected(alpha, spec, max_err, recovered):
    _, o, _ = fly("hover", alpha, [spec], 9.0)
    assert not o["crashed"] and o["safe_output_s"] is None
    assert o["max_err_m"] < max_err and o["recovered_s"] < recovered


def test_slow_fold_servo_is_harmless_while_hovering():
    r, o, _ = fly("morph", None, ["fold_slow@0,rate_scale=0.3"], None)
    assert np.max(np.abs(r.alpha_est_rad - r.alpha_rad)) > 1.0        # the estimate runs ahead...
    assert not o["crashed"] and o["max_err_m"] < 0.05                 # ...but the flight holds


def test_stuck_fold_servo_is_not_seen_and_degrades_the_flight():
    r, o, _ = fly("morph", None, ["fold_stuck@2.5"], None)
    # no fold feedback: the stack's alpha follows the commands while the arms stay folded,
    # so the IMU -> body rotation (alpha / 2) is wrong by up to 45 deg
    assert np.max(np.abs(r.alpha_est_rad - r.alpha_rad)) > 1.5
    assert np.ptp(r.alpha_rad[r.t >= 2.51]) < 1e-9                     # the arms do not move
    # measured (seeds 0-2): no crash over the 26 s mission, max error 0.23-0.52 m, tilt up to 36 deg
    assert not o["crashed"] and o["max_err_m"] < 1.0


def test_fold_stuck_at_the_gap_is_a_named_collision():
    faults = FaultSchedule([parse_fault_spec("fold_stuck@0")])
    m = run_scenario("gap", None, faults=faults).metrics()
    assert m["crashed"] and "collision with the world" in m["crash_reason"]
    assert m["alpha_max_flown_rad"] < 1e-6


def test_cli_fault_options(tmp_path, capsys):
    rc = sim_main(["hover", "--alpha", "0", "--duration", "5", "--json", "--fault", "mocap_dropout@2:1.0",
                   "--fault-file", "config/faults/wind_gust.yaml"])
    out = json.loads(capsys.readouterr().out)
    (m,) = out["runs"]
    assert rc == 0 and m["faults"] == ["mocap_dropout@2:1", "wind_gust@5:2,heading_deg=0,shape=one_minus_cos,speed_mps=5"]
    assert 0.05 < m["safe_output_frac"] < 0.2
    for argv, msg in ((["--fault", "mocap_dropout@1:x"], "'x' is not a number"),
                      (["--fault", "mavlink_cut@1:2"], "morpho run --fault"),
                      (["--fault-file", str(tmp_path / "none.yaml")], "does not exist")):
        assert sim_main(["hover", "--alpha", "0", "--duration", "2"] + argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and msg in err
