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
#: (docs/simulation.md lists the measured values): they catch a drift of the simulator, not
#: a wrong controller. The paper's figures, which the simulator must beat, are checked on top
#: (check_paper_bounds); hover has its own longer run with explicit conditions below.
DURATION_S = {"perturbation": 6.0, "figure8": 6.0, "diamond": 6.0, "morph": 8.0}
THRESHOLDS = {
    #               rmse_xy  rmse_z  max_err  min frac_within_0_1m  max saturation
    "perturbation": (0.130, 0.015, 0.350, 0.65, 0.05),
    "figure8":      (0.045, 0.002, 0.070, 0.99, 0.01),
    "diamond":      (0.050, 0.003, 0.110, 0.99, 0.01),
    "morph":        (0.035, 0.002, 0.050, 0.99, 0.01),
    "gap":          (0.040, 0.002, 0.080, 0.99, 0.01),
}
GAP_MIN_CLEARANCE_M = 0.010          # planned with a 30 mm margin; measured 22 mm in the closed loop

#: The paper's experiments (section IV-A, Fig. hover_RMSE_histogram): the probability of
#: hovering within 0.1 m (x-y) is 0.90 at alpha = 0 and 0.82 at alpha = pi/2; IV-B: under fan
#: wind and rod pushes it stays "mostly within 0.2 m". The simulator (sensor noise, no
#: battery sag, no unmodelled aerodynamics) must do at least as well.
PAPER_HOVER_FRAC_WITHIN_0_1M = {0.0: 0.90, math.pi / 2: 0.82}
PAPER_PERTURBATION_RADIUS_M = 0.2
CASES = [(name, a) for name in DURATION_S for a in (SCENARIOS[name].alphas or (None,))]


def check(m, name):
    rmse_xy, rmse_z, max_err, frac, sat = THRESHOLDS[name]
    assert not m["crashed"], m["crash_reason"]
    assert m["rmse_xy_m"] <= rmse_xy, m
    assert m["rmse_z_m"] <= rmse_z, m
    assert m["max_err_m"] <= max_err, m
    assert m["frac_within_0_1m"] >= frac, m
    assert m["motor_saturation_frac"] <= sat, m


def paper_hover_fraction(alpha) -> float:
    """The paper's within-0.1 m probability for the nearest configuration it flew."""
    a = 0.0 if alpha is None else float(alpha)
    return PAPER_HOVER_FRAC_WITHIN_0_1M[min(PAPER_HOVER_FRAC_WITHIN_0_1M, key=lambda k: abs(k - a))]


def check_paper_bounds(result, name: str, alpha) -> list[str]:
    """Problems against the paper's section IV figures (see PAPER_* above).

    Tracking (figure 8, diamond, morph, gap) is held to the hover figure: the paper's
    trajectories are slow (<= 0.5 m/s) and it reports them as flown "well"."""
    m = result.metrics()
    if m["crashed"]:
        return [f"{name}: crashed: {m['crash_reason']}"]
    problems = []
    if name == "perturbation":
        e = result.errors_m()
        frac = float(np.mean(np.hypot(e[:, 0], e[:, 1]) <= PAPER_PERTURBATION_RADIUS_M))
        if frac < 0.9:       # "mostly": 90 % of the time
            problems.append(f"perturbation: within {PAPER_PERTURBATION_RADIUS_M} m only {frac:.3f} of the time")
    else:
        need = paper_hover_fraction(alpha)
        if m["frac_within_0_1m"] < need:
            problems.append(f"{name}: within 0.1 m {m['frac_within_0_1m']:.3f} < the paper's {need}")
        if m["rmse_xy_m"] > 0.1:
            problems.append(f"{name}: rmse_xy {m['rmse_xy_m']:.3f} m > the paper's 0.1 m")
    return problems


@pytest.mark.parametrize("name,alpha", CASES)
def test_scenario_within_regression_thresholds(name, alpha):
    run = run_scenario(name, alpha, "adaptive", seed=0, duration_s=DURATION_S[name])
    m = run.metrics()
    assert check_paper_bounds(run.result, name, alpha) == []
    check(m, name)
    if alpha is not None:      # the fold reaches the commanded alpha (or the linkage's stop)
        from morpho_model.fold_servo import FoldServo

        assert m["alpha_max_flown_rad"] == pytest.approx(min(alpha, FoldServo(V).alpha_max_rad), abs=1e-3)
    else:                                           # morph folds to pi/2 and back
        assert m["alpha_max_flown_rad"] > 1.5


@pytest.mark.parametrize("controller", ["fixed", "allocation"])
def test_other_controllers_fly_folded(controller):
    m = run_scenario("figure8", math.pi / 2, controller, seed=1, duration_s=4.0).metrics()
    check(m, "figure8")


def check_adaptation_equalises(ad, a0) -> list[str]:
    """Problems with the adaptive law at pi/2 against the same law at alpha = 0 (10 deg
    roll step metrics): eq. (25)'s point is that the folded response matches the X-quad
    one (rise time and IAE within 5 %), and a well-damped PID (kd / kp tuned at alpha = 0)
    overshoots < 10 % / 3 (the fixed law's > 10 % is the contrast below)."""
    problems = []
    for k in ("rise_time_s", "iae_rad_s"):
        if not ad[k] == pytest.approx(a0[k], rel=0.05):
            problems.append(f"{k} at pi/2 {ad[k]:.4f} != {a0[k]:.4f} at alpha = 0 (5 %)")
    if not 3 * ad["overshoot_frac"] < 0.10:
        problems.append(f"overshoot at pi/2 {ad['overshoot_frac']:.3f} >= 0.033")
    return problems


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
    assert check_adaptation_equalises(ad, a0) == []


def test_adaptation_still_matters_with_noise():
    ad = attitude_step(V, math.pi / 2, "adaptive", noise=True, seed=2).metrics
    fx = attitude_step(V, math.pi / 2, "fixed", noise=True, seed=2).metrics
    assert fx["iae_rad_s"] > 1.2 * ad["iae_rad_s"]
    assert fx["overshoot_frac"] > 2 * ad["overshoot_frac"]


def test_deterministic_per_seed_and_seed_matters():
    a = run_closed_loop(V, _hover_ref(0.0), 1.0, seed=5).metrics()
    b = run_closed_loop(V, _hover_ref(0.0), 1.0, seed=5).metrics()
    c = run_closed_loop(V, _hover_ref(0.0), 1.0, seed=6).metrics()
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
    assert check_paper_bounds(run.result, "gap", None) == []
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


# --- hover and trim: explicit conditions, long enough for the integrators -------------------

HOVER_POS_NED = np.array([0.0, 0.0, -1.2])        # the paper's hover point (section IV-A)
HOVER_S = 20.0          # the slowest closed-loop integrator mode (position ki/kp) is ~7 s
TRIM_S = 36.0
STEADY_S = 5.0          # the window at the end where the integrators have converged
COM_OFFSETS_M = (0.0, 0.02)     # 2 cm C.O.M. offset of the lower arm (issue 14, item 5)


def _hover_ref(alpha):
    return lambda t: Reference(HOVER_POS_NED, alpha_rad=alpha)


def fly_recording(monkeypatch, *args, **kwargs):
    """run_closed_loop, also returning the attitude and position controllers it built
    (their integral states are not logged)."""
    import morpho_sim.closed_loop as cl

    made = {}

    class RecAtt(cl.AttitudeController):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            made["att"] = self

    class RecPos(cl.PositionController):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            made["pos"] = self

    monkeypatch.setattr(cl, "AttitudeController", RecAtt)
    monkeypatch.setattr(cl, "PositionController", RecPos)
    res = run_closed_loop(*args, **kwargs)
    return res, made["att"], made["pos"]


def trim_wrench(alpha, com_offsets_m=COM_OFFSETS_M):
    """(tau', a_h): the eq. (23) torque before the eq. (25) scaling that holds the vehicle
    still, and the horizontal body acceleration (m/s^2) its rotors then give.

    Known answer from the plant's physics: rotor thrusts u = B(0)^-1 [T, diag(k_r, k_p, 1)
    tau'] (PX4's mixer, unsaturated) must give zero moment about the displaced C.O.M. and an
    upward force equal to the weight through the plant's exact wrench matrix. The rotors
    then thrust unequally, so their 25 deg inward tilts leave a horizontal force that only
    a small tilt -- held by the position integral -- can cancel."""
    from morpho_model.geometry import adaptation_factors, effectiveness_matrix
    from morpho_sim.plant import Plant

    W = Plant(V, 500.0, arm_com_offsets_m=com_offsets_m).wrench_matrix(alpha)
    kr, kp = adaptation_factors(alpha, V)
    mix = np.linalg.inv(effectiveness_matrix(0.0, V)) @ np.diag([1.0, kr, kp, 1.0])
    x = np.linalg.solve(W[2:] @ mix, [-V.weight_n, 0.0, 0.0, 0.0])
    return x[1:], (W[:2] @ mix @ x) / V.mass_kg


def trim_torque_prime(alpha, com_offsets_m=COM_OFFSETS_M):
    return trim_wrench(alpha, com_offsets_m)[0]


def pivot_errors_m(res, alpha, com_offsets_m=COM_OFFSETS_M):
    """Joint pivot (what the mocap tracks and the controller holds) minus the setpoint.
    pos_ned is the C.O.M., which sits R r_c away from the pivot (a known offset)."""
    from morpho_model.frames import quat_xyzw_to_R
    from morpho_sim.plant import Plant

    rc = Plant(V, 500.0, arm_com_offsets_m=com_offsets_m).com_offset_frd(alpha)
    piv = np.array([p - quat_xyzw_to_R(q) @ rc for p, q in zip(res.pos_ned, res.quat_xyzw)])
    return piv - res.pos_des_ned


#: The trim run starts in the air with empty integrators (a takeoff would not: they
#: integrate from 30 % of the weight on); the paper's 0.1 m is checked after this.
TRIM_TRANSIENT_S = 5.0


def check_trim(res, att, pos, alpha, com_offsets_m=COM_OFFSETS_M) -> list[str]:
    """Problems with trimming a C.O.M. offset in a noise-free hover.

    Physics: with an integrator in both loops the steady-state error under constant
    disturbances is zero (< 1.5 mm in the last second: the slowest mode, position ki/kp,
    is ~7 s, run for 5 of them); the attitude integral holds exactly the trim torque
    (ki e_int = -tau'_trim of :func:`trim_wrench`, within 3 %) and the position integral
    the rotors' horizontal force (ki e_int = -a_h within 5 %). Paper: within 0.1 m."""
    if res.crashed:
        return [f"crashed: {res.crash_reason}"]
    problems = []
    e = pivot_errors_m(res, alpha, com_offsets_m)
    exy = np.hypot(e[:, 0], e[:, 1])[res.t >= TRIM_TRANSIENT_S]
    if exy.max() > 0.1:
        problems.append(f"pivot left the paper's 0.1 m after {TRIM_TRANSIENT_S} s: {exy.max():.3f} m")
    last = res.t >= res.t[-1] - 1.0
    if np.abs(e[last]).max() > 1.5e-3:
        problems.append(f"steady error {np.abs(e[last]).max(axis=0)} m, not ~0 (integrators)")
    tau_trim, a_h = trim_wrench(alpha, com_offsets_m)
    held = -att.integral_tau_prime()
    for i, axis in enumerate(("roll", "pitch")):
        if abs(tau_trim[i]) > 0.02 and abs(held[i] + tau_trim[i]) > 0.03 * abs(tau_trim[i]):
            problems.append(f"{axis} integral holds {held[i]:+.4f} N m, trim needs {-tau_trim[i]:+.4f} N m")
    acc_i = pos.gains.ki[:2] * pos.e_int[:2]
    if np.abs(acc_i + a_h).max() > 0.05 * np.abs(a_h).max():
        problems.append(f"position integral holds {acc_i} m/s^2, the rotors' tilt needs {-a_h}")
    return problems


def check_hover(res, alpha) -> list[str]:
    """Problems with a hover under sensor noise, no disturbance: the paper's bounds
    (check_paper_bounds), and in the last STEADY_S no bias beyond the mocap noise (mean
    error < 5 mm: integrators, nothing to trim) and the commanded heading 0 held (< 2 deg:
    a yaw integrator, no yaw disturbance)."""
    problems = check_paper_bounds(res, "hover", alpha)
    if res.crashed:
        return problems
    steady = res.t >= res.t[-1] - STEADY_S
    mean_err = res.errors_m()[steady].mean(axis=0)
    if np.any(np.abs(mean_err) > 5e-3):
        problems.append(f"hover bias {mean_err} m")
    yaw = np.abs(res.euler_rad[steady, 2]).max()
    if yaw > math.radians(2.0):
        problems.append(f"heading {math.degrees(yaw):.1f} deg off the commanded 0")
    return problems


@pytest.mark.parametrize("alpha", [0.0, math.pi / 2])
def test_hover_beats_the_paper_and_holds_the_setpoint(alpha):
    """20 s hover with sensor noise at the paper's hover point."""
    res = run_closed_loop(V, _hover_ref(alpha), HOVER_S, seed=0)
    assert check_hover(res, alpha) == []


@pytest.mark.parametrize("alpha", [0.0, math.pi / 2])
def test_a_2cm_com_offset_is_trimmed(monkeypatch, alpha):
    res, att, pos = fly_recording(monkeypatch, V, _hover_ref(alpha), TRIM_S, noise=False,
                                  plant_kwargs={"arm_com_offsets_m": COM_OFFSETS_M})
    assert check_trim(res, att, pos, alpha) == []


def test_trim_torque_is_the_weight_times_the_com_offset():
    """Cross-check of the known answer: at alpha = pi/2 both arms lie along body x and the
    C.O.M. moves (1 - upper-arm mass fraction 0.35) x 2 cm forward; about the joint pivot
    the trim thrusts must give a nose-up moment of the weight times that lever, nothing
    in roll and yaw."""
    from morpho_model.geometry import adaptation_factors, effectiveness_matrix
    from morpho_sim.plant import Plant

    alpha = math.pi / 2
    tau, _ = trim_wrench(alpha)
    kr, kp = adaptation_factors(alpha, V)
    u = np.linalg.inv(effectiveness_matrix(0.0, V)) @ np.array([V.weight_n, kr * tau[0], kp * tau[1], tau[2]])
    moment_about_pivot = Plant(V, 500.0).wrench_matrix(alpha)[3:] @ u     # no offset: pivot = C.O.M.
    assert moment_about_pivot == pytest.approx([0.0, V.weight_n * 0.65 * 0.02, 0.0], abs=2e-3)


MOTOR_LOSS = 0.3        # issue 14: "a 30 % motor loss (0.27 m steady error)" before the fix
MOTOR_LOSS_S = 25.0


def motor_loss_trim(alpha, motor, loss=MOTOR_LOSS):
    """(tau', T): what the controller must command to hover still with rotor ``motor`` at
    1 - loss of its command. Known answer from the plant's physics, as trim_wrench."""
    from morpho_model.geometry import adaptation_factors, effectiveness_matrix
    from morpho_sim.plant import Plant

    W = Plant(V, 500.0).wrench_matrix(alpha)
    health = np.ones(4)
    health[motor] = 1.0 - loss
    kr, kp = adaptation_factors(alpha, V)
    mix = np.diag(health) @ np.linalg.inv(effectiveness_matrix(0.0, V)) @ np.diag([1.0, kr, kp, 1.0])
    x = np.linalg.solve(W[2:] @ mix, [-V.weight_n, 0.0, 0.0, 0.0])
    return x[1:], x[0]


def check_motor_loss_trim(res, att, pos, alpha, motor) -> list[str]:
    """Problems with a noise-free hover after a 30 % loss of one rotor (from t = 3 s).

    Physics: the attitude integral must end up holding the known trim torque of
    motor_loss_trim (within 3 %, all three axes). The z position integral must hold the
    thrust deficit a_z = (T - weight) / m (within 3 %) when it fits its authority ki x limit;
    otherwise it sits at the clamp and the P term holds the rest with a steady z error
    (a_z - ki limit) / kp (within 5 mm). The horizontal error decays (the slow position
    ki/kp mode, ~7 s, unwinds the xy integral the loss first pushed to its clamp) to the
    paper's 0.1 m: the error in the last 5 s is within it."""
    if res.crashed:
        return [f"crashed: {res.crash_reason}"]
    problems = []
    tau, T = motor_loss_trim(alpha, motor)
    held = -att.integral_tau_prime()
    for i, axis in enumerate(("roll", "pitch", "yaw")):
        if abs(held[i] + tau[i]) > 0.03 * abs(tau[i]):
            problems.append(f"{axis} integral holds {held[i]:+.4f} N m, trim needs {-tau[i]:+.4f} N m")
    g = pos.gains
    need_z = (T - V.weight_n) / V.mass_kg            # upward, NED z negative
    authority_z = g.ki[2] * g.integral_limit_m_s
    held_z = -g.ki[2] * pos.e_int[2]
    last = res.t >= res.t[-1] - 1.0
    e_up = -float(np.mean(res.pos_ned[last, 2] - res.pos_des_ned[last, 2]))   # > 0: too high
    if need_z <= authority_z:
        if abs(held_z - need_z) > 0.03 * need_z:
            problems.append(f"z integral holds {held_z:.3f} m/s^2, the lost thrust needs {need_z:.3f}")
    else:
        sag = (need_z - authority_z) / g.kp[2]
        if abs(held_z - authority_z) > 1e-6 or abs(e_up + sag) > 5e-3:
            problems.append(f"z integral {held_z:.3f} m/s^2 (clamp {authority_z:.3f}), sag {-e_up:.4f} m, "
                            f"physics says {sag:.4f} m")
    e = np.linalg.norm(res.errors_m(), axis=1)[res.t >= res.t[-1] - STEADY_S]
    if e.max() > 0.1:
        problems.append(f"error {e.max():.3f} m in the last {STEADY_S} s > the paper's 0.1 m")
    return problems


def fly_motor_loss(monkeypatch, alpha, motor, **kwargs):
    from morpho_sim.faults import FaultSchedule, parse_fault_spec

    faults = FaultSchedule([parse_fault_spec(f"motor_loss@3,motor={motor},loss={MOTOR_LOSS}")])
    return fly_recording(monkeypatch, V, _hover_ref(alpha), MOTOR_LOSS_S, noise=False, faults=faults, **kwargs)


@pytest.mark.parametrize("alpha,motor", [(0.0, 0), (math.pi / 2, 2)])
def test_a_30pc_motor_loss_is_trimmed(monkeypatch, alpha, motor):
    res, att, pos = fly_motor_loss(monkeypatch, alpha, motor)
    assert check_motor_loss_trim(res, att, pos, alpha, motor) == []


def check_steady_push_error(res, expected_m, tol_m) -> list[str]:
    """Problems with the steady north error under a constant push (last second)."""
    if res.crashed:
        return [f"crashed: {res.crash_reason}"]
    last = res.t >= res.t[-1] - 1.0
    e_north = float(np.mean(res.pos_ned[last, 0] - res.pos_des_ned[last, 0]))
    if abs(e_north - expected_m) > tol_m:
        return [f"steady north error {e_north:.4f} m, physics says {expected_m:.4f} +/- {tol_m} m"]
    return []


@pytest.mark.parametrize("integrator,push_mps2", [(False, 0.9), (True, 0.5), (True, 0.9)])
def test_a_steady_push_leaves_the_error_physics_predicts(integrator, push_mps2):
    """Known answers (noise-free, alpha = 0, a constant push north): eq. (11) without its
    integral is a PD loop on a double integrator, steady error a / kp (0.225 m for 0.9 m/s^2);
    with the integral it is zero while the push fits the integral's authority ki x limit
    (0.6 m/s^2), beyond it (a - ki limit) / kp (0.075 m). The slow ki/kp mode is ~7 s."""
    from dataclasses import replace

    from morpho_control.position import PositionGains
    from morpho_sim.disturbances import ImpulsePush

    gains = PositionGains.from_vehicle(V)
    if not integrator:
        gains = replace(gains, ki=np.zeros(3))
    push = ImpulsePush(0.0, 1e6, [push_mps2 * V.mass_kg, 0.0, 0.0])          # for the whole run
    res = run_closed_loop(V, _hover_ref(0.0), 30.0 if integrator else 10.0, noise=False,
                          drag=None, disturbances=[push], position_gains=gains)
    held = gains.ki[0] * gains.integral_limit_m_s
    expected = max(0.0, push_mps2 - held) / gains.kp[0] if integrator else push_mps2 / gains.kp[0]
    assert check_steady_push_error(res, expected, 0.005) == []
