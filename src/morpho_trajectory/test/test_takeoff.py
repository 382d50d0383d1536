"""The take-off segment put in front of a mission by the trajectory node."""
import numpy as np
import pytest

from morpho_model.vehicle import load_vehicle
from morpho_trajectory.mission import mission_from_dict
from morpho_trajectory.takeoff import with_takeoff
from morpho_trajectory.trajectory import solve_mission

V = load_vehicle()


def test_takeoff_shifts_given_times_and_starts_at_the_vehicle():
    m = mission_from_dict({"order": "snap", "alpha": 0.5, "waypoints": [
        {"t": 0.0, "pos": [1.0, 0.0, -1.2], "yaw": 0.3}, {"t": 6.0, "pos": [2.0, 0.0, -1.2]}]})
    m2 = with_takeoff(m, [1.0, 0.0, 0.0], takeoff_speed_mps=0.5, min_time_s=3.0)
    assert [w.t for w in m2.waypoints] == pytest.approx([0.0, 3.6, 9.6])   # 1.5 * 1.2 m / 0.5 m/s
    assert m2.waypoints[0].pos_ned == (1.0, 0.0, 0.0)
    assert m2.waypoints[0].yaw_rad == pytest.approx(0.3) and m2.waypoints[0].alpha_rad == pytest.approx(0.5)
    traj = solve_mission(m2, V)
    s0, s1 = traj.sample(0.0), traj.sample(3.6)
    assert s0.pos_ned == pytest.approx([1.0, 0.0, 0.0]) and s1.pos_ned == pytest.approx([1.0, 0.0, -1.2])
    assert np.allclose(s0.vel_ned, 0.0) and s1.alpha_rad == pytest.approx(0.5)


def test_short_hop_uses_the_minimum_time():
    m = mission_from_dict({"order": "jerk", "waypoints": [{"pos": [0, 0, -1.2]}, {"pos": [1, 0, -1.2]}]})
    m2 = with_takeoff(m, [0.0, 0.0, -1.15], takeoff_speed_mps=0.5, min_time_s=3.0)
    assert m2.waypoints[1].t == pytest.approx(3.0)
    assert m2.waypoints[2].t is None


def test_a_mission_without_alpha_takes_off_at_the_given_default():
    # the node passes the vehicle's alpha_min, as solve_mission resolves an absent alpha;
    # with the old fallback (0.0) a vehicle whose alpha_min > 0 took off at 0
    m = mission_from_dict({"order": "snap", "waypoints": [{"pos": [0, 0, -1.0]}, {"pos": [1, 0, -1.0]}]})
    assert m.alpha_rad is None
    m2 = with_takeoff(m, [0.0, 0.0, 0.0], takeoff_speed_mps=0.5, min_time_s=3.0, alpha_default_rad=0.2)
    assert m2.waypoints[0].alpha_rad == pytest.approx(0.2)
    m3 = with_takeoff(m, [0.0, 0.0, 0.0], takeoff_speed_mps=0.5, min_time_s=3.0,
                      alpha_default_rad=V.fold.alpha_min_rad)
    assert m3.waypoints[0].alpha_rad == pytest.approx(V.fold.alpha_min_rad)


def test_mission_clock_follows_regular_ticks():
    from morpho_trajectory.takeoff import MissionClock

    c = MissionClock(0.01, 0.1)
    c.start(5.0)
    ts = [c.update(5.0 + 0.01 * k) for k in range(1, 101)]
    assert ts[-1] == pytest.approx(1.0) and c.paused_s == 0.0 and c.last_jump_s is None


def test_mission_clock_flies_late_instead_of_skipping_after_a_stall():
    from morpho_trajectory.takeoff import MissionClock

    c = MissionClock(0.01, 0.1)
    c.start(10.0)
    assert c.update(11.5) == pytest.approx(0.01)        # 1.5 s jump right after the start
    assert c.last_jump_s == pytest.approx(1.5) and c.paused_s == pytest.approx(1.49)
    assert c.update(11.51) == pytest.approx(0.02) and c.last_jump_s is None
    assert c.update(11.59) == pytest.approx(0.10)       # 8 periods late: followed (< max_step)
    assert c.update(11.58) == pytest.approx(0.10)       # backwards: the trajectory does not go back
    assert c.update(11.60) == pytest.approx(0.11)


def test_mission_clock_rejects_bad_settings_and_use_before_start():
    from morpho_trajectory.takeoff import MissionClock

    with pytest.raises(ValueError):
        MissionClock(0.0, 0.1)
    with pytest.raises(ValueError):
        MissionClock(0.02, 0.01)
    with pytest.raises(RuntimeError):
        MissionClock(0.01, 0.1).update(1.0)
