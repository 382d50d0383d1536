"""Closed loop: scenario regressions at every alpha with noise on, and adaptation matters."""
import csv
import math

import numpy as np
import pytest

from morpho_model.vehicle import load_vehicle
from morpho_sim.closed_loop import Reference, run_closed_loop
from morpho_sim.scenarios import SCENARIOS, ScenarioError, run_scenario
from morpho_sim.step_response import attitude_step

V = load_vehicle()

#: Regression thresholds, set at ~1.5-2x the worst of seeds 0-2 measured with noise on
#: (docs/simulation.md lists the measured values). Short runs: duration_s per scenario.
DURATION_S = {"hover": 4.0, "perturbation": 6.0, "figure8": 6.0, "diamond": 6.0, "morph": 8.0}
THRESHOLDS = {
    #               rmse_xy  rmse_z  max_err  min frac_within_0_1m  max saturation
    "hover":        (0.040, 0.002, 0.050, 0.99, 0.01),
    "perturbation": (0.130, 0.015, 0.350, 0.65, 0.05),
    "figure8":      (0.045, 0.002, 0.070, 0.99, 0.01),
    "diamond":      (0.050, 0.003, 0.110, 0.99, 0.01),
    "morph":        (0.035, 0.002, 0.050, 0.99, 0.01),
    "gap":          (0.040, 0.002, 0.080, 0.99, 0.01),
}
GAP_MIN_CLEARANCE_M = 0.010          # planned with a 30 mm margin; measured 22 mm in the closed loop
CASES = [(name, a) for name in DURATION_S for a in (SCENARIOS[name].alphas or (None,))]


def check(m, name):
    rmse_xy, rmse_z, max_err, frac, sat = THRESHOLDS[name]
    assert not m["crashed"], m["crash_reason"]
    assert m["rmse_xy_m"] <= rmse_xy, m
    assert m["rmse_z_m"] <= rmse_z, m
    assert m["max_err_m"] <= max_err, m
    assert m["frac_within_0_1m"] >= frac, m
    assert m["motor_saturation_frac"] <= sat, m


@pytest.mark.parametrize("name,alpha", CASES)
def test_scenario_within_regression_thresholds(name, alpha):
    run = run_scenario(name, alpha, "adaptive", seed=0, duration_s=DURATION_S[name])
    m = run.metrics()
    check(m, name)
    if alpha is not None:      # the fold reaches the commanded alpha (or the linkage's stop)
        from morpho_control.fold import FoldServo

        assert m["alpha_max_flown_rad"] == pytest.approx(min(alpha, FoldServo(V).alpha_max_rad), abs=1e-3)
    else:                                           # morph folds to pi/2 and back
        assert m["alpha_max_flown_rad"] > 1.5


@pytest.mark.parametrize("controller", ["fixed", "allocation"])
def test_other_controllers_fly_folded(controller):
    m = run_scenario("figure8", math.pi / 2, controller, seed=1, duration_s=4.0).metrics()
    check(m, "figure8")


def test_adaptation_matters_at_pi_2():
    """Roll step of 10 deg at alpha = pi/2: the fixed baseline (alpha = 0 gains through PX4's
    fixed mixer) overshoots and settles far worse than the paper's adaptive law."""
    ad = attitude_step(V, math.pi / 2, "adaptive").metrics
    fx = attitude_step(V, math.pi / 2, "fixed").metrics
    assert fx["overshoot_frac"] > 0.10 > 3 * ad["overshoot_frac"]
    assert fx["settling_time_s"] > 3 * ad["settling_time_s"]
    assert fx["iae_rad_s"] > 1.3 * ad["iae_rad_s"]
    assert fx["rise_time_s"] > 1.05 * ad["rise_time_s"]
    # at alpha = 0 the two laws are the same law
    a0 = attitude_step(V, 0.0, "adaptive").metrics
    f0 = attitude_step(V, 0.0, "fixed").metrics
    assert a0 == pytest.approx(f0)
    # the adaptive response at pi/2 matches the one at alpha = 0 (the point of eq. 25)
    assert ad["rise_time_s"] == pytest.approx(a0["rise_time_s"], rel=0.05)
    assert ad["iae_rad_s"] == pytest.approx(a0["iae_rad_s"], rel=0.05)


def test_adaptation_still_matters_with_noise():
    ad = attitude_step(V, math.pi / 2, "adaptive", noise=True, seed=2).metrics
    fx = attitude_step(V, math.pi / 2, "fixed", noise=True, seed=2).metrics
    assert fx["iae_rad_s"] > 1.2 * ad["iae_rad_s"]
    assert fx["overshoot_frac"] > 2 * ad["overshoot_frac"]


def test_deterministic_per_seed_and_seed_matters():
    a = run_scenario("hover", 0.0, seed=5, duration_s=1.0).metrics()
    b = run_scenario("hover", 0.0, seed=5, duration_s=1.0).metrics()
    c = run_scenario("hover", 0.0, seed=6, duration_s=1.0).metrics()
    assert a == b
    assert a["rmse_xy_m"] != c["rmse_xy_m"]


def test_callable_reference_servo_mismatch_and_csv(tmp_path):
    def ref(t):      # slow climb while folding
        return Reference(np.array([0.0, 0.0, -1.0 - 0.1 * t]), np.array([0, 0, -0.1]),
                         np.zeros(3), 0.0, min(1.5, 0.5 * t))
    res = run_closed_loop(V, ref, 3.0, plant_kwargs={"servo_rate_scale": 0.8})
    m = res.metrics()
    assert not m["crashed"] and m["max_err_m"] < 0.1
    assert np.max(np.abs(res.alpha_est_rad - res.alpha_rad)) > 0.01     # the estimate is a model
    path = tmp_path / "run.csv"
    res.to_csv(path)
    rows = list(csv.reader(path.open()))
    assert rows[0][:7] == ["t", "x", "y", "z", "x_des", "y_des", "z_des"]
    assert {"alpha", "thrust0", "roll"} <= set(rows[0])
    assert len(rows) == len(res.t) + 1


def test_crash_is_detected():
    res = run_closed_loop(V, lambda t: Reference(np.array([0.0, 0.0, 2.0])), 5.0,
                          initial_pos_ned=[0, 0, -1.0])
    assert res.crashed and res.metrics()["crashed"]
    assert res.t[-1] < 5.0


def test_gap_course_is_flown_through_both_gaps():
    run = run_scenario("gap", None, "adaptive", seed=0)        # 24 s, the whole course
    m = run.metrics()
    check(m, "gap")
    assert m["min_clearance_m"] >= GAP_MIN_CLEARANCE_M
    from morpho_model.paths import config_path
    from morpho_trajectory.world import load_world

    goal = load_world(config_path("worlds/gap_course.yaml")).goal_ned
    p = run.result.pos_ned
    assert p[-1] == pytest.approx(goal, abs=0.05)               # beyond both walls
    assert m["alpha_max_flown_rad"] > 0.9                        # the 330 mm entrance needs >= 0.86 rad


def test_the_unfolded_vehicle_hits_the_first_gap():
    """Same course without folding: the 447 mm quad cannot pass 330 mm -- a crash."""
    from dataclasses import replace

    from morpho_model.paths import config_path
    from morpho_sim.scenarios import load_scenario_file
    from morpho_trajectory.trajectory import solve_mission

    world, mission = load_scenario_file(config_path("scenarios/gap.yaml"))
    flat = replace(mission, waypoints=[replace(w, alpha_rad=None) for w in mission.waypoints],
                   alpha_rad=0.0)
    res = run_closed_loop(V, solve_mission(flat, V), 9.0, world=world)
    assert res.crashed and "collision" in res.crash_reason
    assert 4.0 < res.crash_time_s < 7.0


def test_scenario_file_validation(tmp_path):
    from morpho_model.config import ConfigError
    from morpho_sim.scenarios import load_scenario_file

    bad = tmp_path / "s.yaml"
    bad.write_text("world:\n  boxes:\n    - {min_ned: [0, 0, 0], max_ned: [1, 1, -1]}\n"
                   "mission:\n  waypoints:\n    - {pos: [0, 0, -1]}\n")
    with pytest.raises(ConfigError, match="max_ned"):
        load_scenario_file(bad)
    bad.write_text("world:\n  boxes: []\nmission: {}\n")
    with pytest.raises(ConfigError, match="boxes"):
        load_scenario_file(bad)


def test_bad_arguments():
    ref = lambda t: Reference(np.zeros(3) + [0, 0, -1])
    with pytest.raises(ValueError):
        run_closed_loop(V, ref, 1.0, attitude_hz=300.0)
    with pytest.raises(ValueError):
        run_closed_loop(V, ref, None)
    with pytest.raises(ValueError):
        run_closed_loop(V, ref, 1.0, controller="pid")
    with pytest.raises(ScenarioError):
        run_scenario("nope")
    with pytest.raises(ScenarioError):
        run_scenario("morph", 1.0)
    with pytest.raises(ScenarioError):
        run_scenario("hover", 2.0)


def test_physics_rate_is_converged_at_500_hz():
    """Noise-free, the default 500 Hz physics flies the same path as 2 kHz to < 1 mm."""
    a = run_scenario("perturbation", 0.0, noise=False, duration_s=4.0, physics_hz=500.0).result
    b = run_scenario("perturbation", 0.0, noise=False, duration_s=4.0, physics_hz=2000.0).result
    assert np.max(np.abs(a.pos_ned - b.pos_ned)) < 1e-3
