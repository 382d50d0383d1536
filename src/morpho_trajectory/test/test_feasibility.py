"""Feasibility errors name the segment, the time, the quantity and by how much."""
import math

import numpy as np
import pytest

from morpho_trajectory.feasibility import InfeasibleTrajectory, check_feasibility, evaluate_feasibility
from morpho_trajectory.mission import Mission, Waypoint
from morpho_trajectory.trajectory import solve_mission


def timed(points, times, **kw):
    return Mission("snap", [Waypoint(tuple(p), t) for p, t in zip(points, times)], **kw)


def test_gentle_trajectory_is_feasible(vehicle):
    traj = solve_mission(timed([(0, 0, -1), (1, 0, -1), (1, 1, -1)], [0, 4, 8]), vehicle)
    report = check_feasibility(traj, vehicle)
    assert report.ok and report.max_speed_mps < 1.0
    hover_fraction = vehicle.weight_n / (4 * math.cos(vehicle.geometry.motor_tilt_rad) * vehicle.rotors.thrust_max_n)
    assert report.max_thrust_fraction >= hover_fraction - 1e-9


def test_too_fast_names_segment_time_and_excess(vehicle):
    traj = solve_mission(timed([(0, 0, -1), (0.5, 0, -1), (4.5, 0, -1), (5, 0, -1)], [0, 1, 3, 4],
                               source="fast.yaml"), vehicle)
    with pytest.raises(InfeasibleTrajectory) as err:
        check_feasibility(traj, vehicle)
    e = err.value
    speed = [v for v in e.violations if v.quantity == "speed"][0]
    assert speed.segment_index == 1 and 1.0 < speed.time_s < 3.0
    assert speed.value > vehicle.limits.max_speed_mps and speed.limit == vehicle.limits.max_speed_mps
    assert "fast.yaml" in str(e) and "segment 1" in str(e) and "speed" in str(e) and "t = " in str(e)


def test_climb_too_hard_for_the_tilted_motors(vehicle):
    traj = solve_mission(timed([(0, 0, -1), (0, 0, -3)], [0, 1.0]), vehicle)
    report = evaluate_feasibility(traj, vehicle)
    thrust = [v for v in report.violations if v.quantity == "rotor thrust fraction"]
    assert thrust and thrust[0].limit == vehicle.limits.max_thrust_fraction and thrust[0].segment_index == 0
    # per rotor T / (4 cos delta): the same collective would fit untilted motors better
    s = traj.sample(thrust[0].time_s)
    collective = vehicle.mass_kg * np.linalg.norm(s.acc_ned - [0, 0, vehicle.gravity_mps2])
    expected = collective / (4 * math.cos(vehicle.geometry.motor_tilt_rad) * vehicle.rotors.thrust_max_n)
    assert thrust[0].value == pytest.approx(expected, rel=1e-3)


def test_fast_descent_hits_minimum_thrust(vehicle):
    traj = solve_mission(timed([(0, 0, -3), (0, 0, -0.5)], [0, 0.9]), vehicle)
    quantities = {v.quantity for v in evaluate_feasibility(traj, vehicle).violations}
    assert "minimum rotor thrust fraction" in quantities


def test_sharp_sideways_move_breaks_the_tilt_limit(vehicle):
    traj = solve_mission(timed([(0, 0, -1), (0, 1.5, -1)], [0, 1.0]), vehicle)
    tilt = [v for v in evaluate_feasibility(traj, vehicle).violations if v.quantity == "tilt"]
    assert tilt and tilt[0].value > vehicle.limits.max_tilt_rad and tilt[0].unit == "rad"


def test_fold_rate_checked_against_the_vehicle(vehicle, slow_servo_vehicle):
    m = Mission("snap", [Waypoint((0, 0, -1), 0.0, alpha_rad=0.0), Waypoint((0, 0, -1), 4.0, alpha_rad=1.5)])
    traj = solve_mission(m, vehicle)            # scheduled for the fast servo
    check_feasibility(traj, vehicle)
    with pytest.raises(InfeasibleTrajectory, match="fold rate") as err:
        check_feasibility(traj, slow_servo_vehicle)
    assert err.value.segment_index == 0
