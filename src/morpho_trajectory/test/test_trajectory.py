"""Mission -> trajectory: allocation, sampling, hold at the ends, flatness feed-forward."""
import math

import numpy as np
import pytest

from morpho_model.config import ConfigError
from morpho_trajectory.flatness import attitude_from_flatness
from morpho_trajectory.feasibility import evaluate_feasibility
from morpho_trajectory.mission import Mission, Waypoint, mission_from_dict
from morpho_trajectory.trajectory import solve_mission


def square_mission(**kw):
    wps = [{"pos": [0, 0, -1.2]}, {"pos": [2, 0, -1.2]}, {"pos": [2, 2, -1.0], "yaw": 1.2},
           {"pos": [0, 2, -1.2]}, {"pos": [0, 0, -1.2], "yaw": 0.0}]
    return mission_from_dict({"waypoints": wps, **kw})


def test_sample_matches_sample_many_and_finite_differences(vehicle):
    traj = solve_mission(square_mission(), vehicle)
    ts = np.linspace(0.3, traj.duration_s - 0.3, 37)
    many = traj.sample_many(ts)
    for i in (0, 10, 36):
        s = traj.sample(ts[i])
        assert np.allclose(s.pos_ned, many["pos_ned"][i]) and np.allclose(s.omega_ff_frd, many["omega_ff_frd"][i])
        assert s.yaw_rad == pytest.approx(many["yaw_rad"][i])
    h = 1e-4
    a, b = traj.sample_many(ts - h), traj.sample_many(ts + h)
    for lower, upper in (("pos_ned", "vel_ned"), ("vel_ned", "acc_ned"), ("acc_ned", "jerk_ned"),
                         ("jerk_ned", "snap_ned"), ("yaw_rad", "yaw_rate_rad_s"), ("alpha_rad", "alpha_rate_rad_s")):
        fd = (b[lower] - a[lower]) / (2 * h)
        assert np.allclose(fd, many[upper], atol=1e-5), upper


def test_feed_forward_body_rates_match_attitude_derivative(vehicle):
    traj = solve_mission(square_mission(), vehicle)
    g = vehicle.gravity_mps2
    ts = np.linspace(0.5, traj.duration_s - 0.5, 25)
    h = 1e-5
    s0, sm, sp = traj.sample_many(ts), traj.sample_many(ts - h), traj.sample_many(ts + h)
    R = attitude_from_flatness(s0["acc_ned"], s0["yaw_rad"], g)
    Rdot = (attitude_from_flatness(sp["acc_ned"], sp["yaw_rad"], g)
            - attitude_from_flatness(sm["acc_ned"], sm["yaw_rad"], g)) / (2 * h)
    W = np.einsum("nji,njk->nik", R, Rdot)          # R^T R' = [omega]_x
    omega = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=1)
    assert np.abs(omega).max() > 0.05                # the test is not trivial
    assert np.allclose(omega, s0["omega_ff_frd"], atol=1e-6)


def test_attitude_construction_is_the_paper_frame(vehicle):
    R = attitude_from_flatness(np.array([[1.0, 0.0, 0.0]]), np.array([0.0]), vehicle.gravity_mps2)[0]
    assert np.allclose(R.T @ R, np.eye(3)) and np.linalg.det(R) == pytest.approx(1.0)
    # accelerating north: nose pitched down, thrust (-z_b) tilted north, z_b points down-south
    assert R[2, 2] > 0 and R[0, 2] < 0 and R[0, 0] > 0


def test_clamped_outside_the_duration_and_rest_at_the_ends(vehicle):
    traj = solve_mission(square_mission(), vehicle)
    before, after = traj.sample(-5.0), traj.sample(traj.duration_s + 5.0)
    assert np.allclose(before.pos_ned, [0, 0, -1.2]) and np.allclose(after.pos_ned, [0, 0, -1.2])
    for s in (before, after, traj.sample(0.0), traj.sample(traj.duration_s)):
        assert np.allclose(s.vel_ned, 0, atol=1e-9) and np.allclose(s.acc_ned, 0, atol=1e-9)
        assert np.allclose(s.omega_ff_frd, 0, atol=1e-9)


def test_given_start_and_end_velocity_are_held_and_hold_after_end_is_rest(vehicle):
    m = square_mission(start_vel=[0.3, 0.0, 0.0], end_vel=[0.0, -0.2, 0.0])
    traj = solve_mission(m, vehicle)
    assert np.allclose(traj.sample(0.0).vel_ned, [0.3, 0, 0])
    assert np.allclose(traj.sample(traj.duration_s).vel_ned, [0, -0.2, 0])
    assert np.allclose(traj.sample(traj.duration_s + 1.0).vel_ned, 0.0)


def test_times_are_allocated_and_reported_and_the_result_is_feasible(vehicle):
    traj = solve_mission(square_mission(), vehicle)
    assert traj.times_s[0] == 0.0 and np.all(np.diff(traj.times_s) > 0)
    assert list(traj.time_allocated) == [False, True, True, True, True]
    report = evaluate_feasibility(traj, vehicle)
    assert report.ok
    assert report.max_speed_mps <= 0.5 * vehicle.limits.max_speed_mps + 1e-6


def test_mission_speed_is_respected_and_slower_missions_last_longer(vehicle):
    slow = solve_mission(square_mission(speed=0.3), vehicle)
    fast = solve_mission(square_mission(speed=1.5), vehicle)
    assert evaluate_feasibility(slow, vehicle).max_speed_mps <= 0.3 + 1e-6
    assert evaluate_feasibility(fast, vehicle).max_speed_mps <= 1.5 + 1e-6
    assert slow.duration_s > fast.duration_s


def test_partial_times_keep_the_given_ones(vehicle):
    wps = [Waypoint((0, 0, -1), 0.0), Waypoint((1, 0, -1)), Waypoint((3, 0, -1), 8.0),
           Waypoint((3, 1, -1)), Waypoint((3, 2, -1))]
    traj = solve_mission(Mission("snap", wps), vehicle)
    assert traj.times_s[0] == 0.0 and traj.times_s[2] == 8.0
    assert 0.0 < traj.times_s[1] < 8.0 < traj.times_s[3] < traj.times_s[4]
    # shared in proportion to the distance: 1 m of 3 m
    assert traj.times_s[1] < 4.0
    assert list(traj.time_allocated) == [False, True, False, True, True]


def test_repeated_position_is_a_hover(vehicle):
    wps = [Waypoint((0, 0, -1), 0.0), Waypoint((1, 0, -1), 3.0), Waypoint((1, 0, -1), 6.0),
           Waypoint((2, 0, -1), 9.0)]
    traj = solve_mission(Mission("snap", wps), vehicle)
    s = traj.sample_many(np.linspace(3.0, 6.0, 31))
    assert np.allclose(s["pos_ned"], [1, 0, -1], atol=1e-9) and np.allclose(s["vel_ned"], 0, atol=1e-9)


def test_jerk_order_is_fifth_degree(vehicle):
    traj = solve_mission(square_mission(order="jerk"), vehicle)
    assert traj.poly.degree == 5 and traj.order == "jerk"
    assert solve_mission(square_mission(), vehicle).poly.degree == 7


def test_yaw_is_unwrapped_to_the_short_way(vehicle):
    m = mission_from_dict({"waypoints": [{"pos": [0, 0, -1], "yaw": 3.0, "t": 0},
                                         {"pos": [1, 0, -1], "yaw": -3.0, "t": 4}]})
    traj = solve_mission(m, vehicle)
    assert traj.sample(4.0).yaw_rad == pytest.approx(2 * math.pi - 3.0)


def test_alpha_hold_and_mission_default(vehicle):
    m = mission_from_dict({"alpha": 0.5, "waypoints": [
        {"pos": [0, 0, -1]}, {"pos": [1, 0, -1]}, {"pos": [2, 0, -1], "alpha": 1.0}, {"pos": [3, 0, -1]}]})
    traj = solve_mission(m, vehicle)
    assert list(traj.waypoint_alpha_rad) == [0.5, 0.5, 1.0, 1.0]
    assert traj.sample(traj.times_s[1]).alpha_rad == pytest.approx(0.5)
    assert traj.sample(traj.duration_s).alpha_rad == pytest.approx(1.0)
    plain = mission_from_dict({"waypoints": [{"pos": [0, 0, -1]}, {"pos": [1, 0, -1]}]})
    assert solve_mission(plain, vehicle).waypoint_alpha_rad.tolist() == [0.0, 0.0]
    assert solve_mission(plain.with_default_alpha(1.2), vehicle).sample(0.5).alpha_rad == pytest.approx(1.2)
    with pytest.raises(ValueError, match="waypoints\\[0\\] sets its own alpha"):
        m2 = mission_from_dict({"waypoints": [{"pos": [0, 0, -1], "alpha": 0.2}, {"pos": [1, 0, -1]}]})
        m2.with_default_alpha(1.0)


def test_vehicle_range_errors_name_the_waypoint(vehicle):
    from dataclasses import replace
    narrow = replace(vehicle, fold=replace(vehicle.fold, alpha_max_rad=1.0))
    m = mission_from_dict({"waypoints": [{"pos": [0, 0, -1]}, {"pos": [1, 0, -1], "alpha": 1.3}]}, "m.yaml")
    with pytest.raises(ConfigError, match=r"m.yaml: field 'waypoints\[1\].alpha'"):
        solve_mission(m, narrow)
    fast = mission_from_dict({"speed": 5.0, "waypoints": [{"pos": [0, 0, -1]}, {"pos": [1, 0, -1]}]}, "m.yaml")
    with pytest.raises(ConfigError, match="speed"):
        solve_mission(fast, vehicle)
