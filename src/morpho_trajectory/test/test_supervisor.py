"""The mission supervisor's states on a straight-line trajectory (known answers, no ROS)."""
import numpy as np
import pytest

from morpho_trajectory.supervisor import (COMPLETE, FOLD_FAULT, FROZEN, LANDING, RESUMING, RETURNING, RUNNING,
                                          MissionSupervisor, SupervisorParams, min_jerk)
from morpho_trajectory.table import Setpoint
from morpho_trajectory.takeoff import MissionClock

V = 1.0          # the line: x = V t, z = -1, alpha ramps 0 -> 1 rad over 10 s
DUR = 10.0
DT = 0.02


class Line:
    def at(self, t):
        return Setpoint(pos_ned=np.array([V * t, 0.0, -1.0]), vel_ned=np.array([V, 0.0, 0.0]), acc_ned=np.zeros(3),
                        yaw_rad=0.0, yaw_rate_rad_s=0.0, alpha_rad=0.1 * t, alpha_rate_rad_s=0.1)


def make(**kw):
    return MissionSupervisor(Line(), DUR, MissionClock(DT, 0.1), 0.0, 0.0, SupervisorParams(**kw))


def fly(sup, t0, t1, odom=True, pos=None, fold=None):
    t, c = t0, None
    while t < t1 - 1e-9:
        t += DT
        if odom:
            sup.on_odometry(t, pos if pos is not None else (c.pos_ned if c is not None else sup._sample(sup.clock.t).pos_ned))
        if fold is not None:
            sup.on_fold_observed(t, fold(t))
        c = sup.step(t)
    return c, t


def test_runs_and_completes_at_rest():
    sup = make()
    c, t = fly(sup, 0.0, 5.0)
    assert sup.state == RUNNING and abs(c.pos_ned[0] - 5.0) < 0.05
    c, t = fly(sup, t, 11.0)
    assert sup.state == COMPLETE and np.all(c.vel_ned == 0.0) and abs(c.pos_ned[0] - DUR) < 1e-9


def test_stale_odometry_freezes_then_returns_and_resumes_along_the_path():
    sup = make(max_outage_s=3.0, return_speed_mps=0.3, resume_s=1.0)
    c, t = fly(sup, 0.0, 4.0)
    c, t = fly(sup, t, 6.0, odom=False)                  # 2 s outage
    assert sup.state == FROZEN
    x_frozen = c.pos_ned[0]
    assert 3.9 < x_frozen < 4.4 and np.all(c.vel_ned == 0.0)
    below = np.array([x_frozen, 0.0, -0.4])              # the safe descent sank 0.6 m
    c, t = fly(sup, t, t + DT, pos=below)
    assert sup.state == RETURNING
    T = sup._path[2]
    assert T == pytest.approx(1.875 * 0.6 / 0.3)         # peak speed = the return speed
    c, t = fly(sup, t, t + T + DT, pos=below)
    assert sup.state == RESUMING
    assert np.allclose(c.pos_ned, [x_frozen, 0.0, -1.0], atol=0.01)
    c, t = fly(sup, t, t + 0.5)
    assert sup.state == RESUMING and 0.0 < c.vel_ned[0] < V
    c, t = fly(sup, t, t + 0.6)
    assert sup.state == RUNNING and c.vel_ned[0] == V
    assert c.pos_ned[1] == 0.0 and c.pos_ned[2] == -1.0    # on the path all along


def test_a_long_outage_lands_instead():
    sup = make(max_outage_s=1.0, land_speed_mps=0.5)
    c, t = fly(sup, 0.0, 2.0)
    c, t = fly(sup, t, 4.0, odom=False)
    c, t = fly(sup, t, t + DT, pos=np.array([2.0, 0.1, -0.8]))
    assert sup.state == LANDING
    c, t = fly(sup, t, t + 1.0, pos=np.array([2.0, 0.1, -0.8]))
    assert c.pos_ned[0] == 2.0 and c.pos_ned[1] == 0.1        # straight down from where it is
    assert c.pos_ned[2] == pytest.approx(-0.8 + 0.5 * 1.0, abs=0.03) and c.vel_ned[2] == 0.5
    c, t = fly(sup, t, t + 5.0, pos=np.array([2.0, 0.1, 0.0]))
    assert c.pos_ned[2] == pytest.approx(0.2) and c.vel_ned[2] == 0.0   # ends below the ground


def test_a_return_through_a_wall_lands_instead():
    sup = MissionSupervisor(Line(), DUR, MissionClock(DT, 0.1), 0.0, 0.0, SupervisorParams(),
                            clearance=lambda pos, yaw, alpha: -0.01)
    c, t = fly(sup, 0.0, 2.0)
    c, t = fly(sup, t, 3.0, odom=False)
    c, t = fly(sup, t, t + DT, pos=np.array([1.5, 0.0, -0.5]))
    assert sup.state == LANDING


def test_a_stuck_fold_holds_then_lands_and_folds_no_further():
    sup = make(fold_fault_threshold_rad=0.2, fold_fault_time_s=0.5, fold_hold_s=2.0)
    c, t = fly(sup, 0.0, 1.0, fold=lambda t: 0.1 * t)         # following the command
    assert sup.state == RUNNING
    c, t = fly(sup, t, 4.5, fold=lambda t: 0.1)                # stuck at 0.1 rad
    assert sup.state == FOLD_FAULT
    # 0.2 rad disagreement at t = 3 s, plus 0.5 s
    assert 3.4 < float(sup.reason and sup._since) < 3.7
    assert c.alpha_rad == pytest.approx(0.1) and c.alpha_rate_rad_s == 0.0 and np.all(c.vel_ned == 0.0)
    c, t = fly(sup, t, t + 2.0, fold=lambda t: 0.1)
    assert sup.state == LANDING and c.alpha_rad == pytest.approx(0.1)


def test_a_following_fold_never_faults():
    sup = make()
    fly(sup, 0.0, 11.0, fold=lambda t: 0.1 * max(0.0, min(t, DUR) - 0.3))   # 0.3 s lag
    assert sup.state == COMPLETE


def test_min_jerk_ends():
    assert min_jerk(0.0) == (0.0, 0.0, 0.0) and min_jerk(1.0)[0] == 1.0
    assert min_jerk(0.5)[1] == pytest.approx(1.875)


def test_a_stall_of_the_node_itself_is_no_odometry_outage():
    sup = make()
    c, t = fly(sup, 0.0, 1.0)
    t += 1.5                                   # the node was starved for 1.5 s: its clock jumps
    c = sup.step(t)
    assert sup.state == RUNNING
    c, t = fly(sup, t, t + 0.5)                # the queued odometry arrives: still running
    assert sup.state == RUNNING


def test_a_fold_the_servo_is_still_following_is_no_fault():
    # the command jumps to 1.5 rad (the mission's first fold, streamed before the start): the
    # servo needs 1.5 / rate s to get there, the monitor allows it that long
    rate = 0.6
    sup = make(fold_rate_rad_s=rate)
    sup.table = type("Jump", (), {"at": lambda self, t: Setpoint(np.zeros(3), np.zeros(3), np.zeros(3), 0.0, 0.0,
                                                                  1.5, 0.0)})()
    c, t = fly(sup, 0.0, 4.0, fold=lambda t: min(1.5, rate * t))
    assert sup.state == RUNNING
    sup2 = make(fold_rate_rad_s=rate)
    sup2.table = sup.table
    c, t = fly(sup2, 0.0, 2.0, fold=lambda t: 0.0)               # the same command, a jammed servo
    assert sup2.state == FOLD_FAULT
    assert 0.2 / rate + 0.5 - 0.05 < sup2._since < 0.2 / rate + 0.5 + 0.1
