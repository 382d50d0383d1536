"""Fold schedule: passes through the waypoints' alpha, rate limit, smoothness, errors."""
import math

import numpy as np
import pytest

from morpho_trajectory.fold import FoldError, plan_fold_schedule, transition_duration
from morpho_trajectory.mission import Mission, Waypoint, load_mission
from morpho_trajectory.trajectory import solve_mission
from morpho_model.paths import config_path

TIMES = np.array([0.0, 3.0, 6.0, 7.5, 12.0])
ALPHAS = np.array([0.0, math.pi / 2, math.pi / 2, 1.3, 0.0])


def test_schedule_reaches_each_alpha_by_its_waypoint_and_holds(vehicle):
    sched = plan_fold_schedule(TIMES, ALPHAS, vehicle.fold.max_rate_rad_s)
    assert np.allclose(sched.alpha(TIMES), ALPHAS, atol=1e-12)
    for tr in sched.transitions:
        i = tr.waypoint_index
        assert tr.start_s == TIMES[i - 1]                     # starts at the previous waypoint
        assert tr.end_s <= TIMES[i] + 1e-12                   # complete by this waypoint
        hold = np.linspace(tr.end_s, TIMES[i], 7)
        assert np.allclose(sched.alpha(hold), ALPHAS[i], atol=1e-12)


def test_rate_limit_range_and_continuity(vehicle):
    max_rate = vehicle.fold.max_rate_rad_s
    sched = plan_fold_schedule(TIMES, ALPHAS, max_rate)
    t = np.linspace(-1, 13, 140001)
    dt = t[1] - t[0]
    alpha, rate, acc = sched.evaluate(t)
    assert np.abs(rate).max() <= max_rate
    assert np.abs(rate).max() > 0.85 * max_rate                # the limit is actually used
    assert alpha.min() >= 0.0 and alpha.max() <= math.pi / 2 + 1e-12
    # continuous alpha, rate and acceleration: no jumps between neighbouring samples
    assert np.abs(np.diff(alpha)).max() < 1.01 * max_rate * dt
    assert np.abs(np.diff(rate)).max() < 1.01 * np.abs(acc).max() * dt + 1e-12
    assert np.abs(np.diff(acc)).max() < 1e-2
    # rate is the derivative of alpha
    assert np.allclose(np.gradient(alpha, dt)[1:-1], rate[1:-1], atol=1e-4)
    # monotone within each transition
    for tr in sched.transitions:
        inside = (t >= tr.start_s) & (t <= tr.end_s)
        steps = np.diff(alpha[inside]) * np.sign(tr.alpha_to_rad - tr.alpha_from_rad)
        assert steps.min() >= -1e-15


def test_small_changes_use_a_lower_rate(vehicle):
    sched = plan_fold_schedule([0.0, 2.0], [0.0, 0.05], vehicle.fold.max_rate_rad_s)
    tr = sched.transitions[0]
    assert tr.peak_rate_rad_s < 0.5 * vehicle.fold.max_rate_rad_s and tr.cruise_s == 0.0
    assert sched.alpha(2.0)[0] == pytest.approx(0.05)


def test_full_fold_takes_about_the_servo_time(vehicle):
    d = transition_duration(math.pi / 2, 0.9 * vehicle.fold.max_rate_rad_s)
    assert vehicle.fold.full_fold_time_s < d < vehicle.fold.full_fold_time_s / 0.9 + 0.3


def test_fold_that_cannot_fit_names_the_waypoint(vehicle):
    with pytest.raises(FoldError, match=r"waypoints\[2\].*needs 2\.\d+ s \(cruising at 0\.707 of the servo's 0\.785 rad/s\).*lasts only 1\.00 s") as err:
        plan_fold_schedule([0.0, 2.0, 3.0], [0.0, 0.0, math.pi / 2], vehicle.fold.max_rate_rad_s,
                           source="m.yaml")
    assert err.value.waypoint_index == 2
    m = Mission("snap", [Waypoint((0, 0, -1), 0.0, alpha_rad=0.0), Waypoint((1, 0, -1), 1.0, alpha_rad=1.5)],
                source="quick.yaml")
    with pytest.raises(FoldError, match=r"quick.yaml: waypoints\[1\]"):
        solve_mission(m, vehicle)


def test_allocation_leaves_room_for_the_fold(slow_servo_vehicle):
    m = Mission("snap", [Waypoint((0, 0, -1), alpha_rad=0.0), Waypoint((0.2, 0, -1), alpha_rad=1.5)])
    traj = solve_mission(m, slow_servo_vehicle)
    assert traj.times_s[1] >= transition_duration(1.5, 0.9 * slow_servo_vehicle.fold.max_rate_rad_s)
    assert traj.sample(traj.times_s[1]).alpha_rad == pytest.approx(1.5)


def test_shipped_fold_unfold_mission(vehicle):
    traj = solve_mission(load_mission(config_path("missions/fold_unfold.yaml")), vehicle)
    kinds = [(round(e.alpha_from_rad, 3), round(e.alpha_to_rad, 3)) for e in traj.fold_events]
    assert kinds == [(0.0, 1.571), (1.571, 0.0), (0.0, 1.571), (1.571, 0.0)]
    # folds while hovering (first two) and while moving (last two)
    s = traj.sample_many([0.5 * (e.start_s + e.end_s) for e in traj.fold_events])
    speeds = np.linalg.norm(s["vel_ned"], axis=1)
    assert np.all(speeds[:2] < 1e-9) and np.all(speeds[2:] > 0.05)
