"""Node decision logic (shared by the nodes and the replay harness): timeouts, hold, failsafe."""
import math

import numpy as np
import pytest

from morpho_control.attitude import AttitudeController
from morpho_control.loops import AttitudeLoop, PositionLoop, PositionTargets
from morpho_control.position import PositionController
from morpho_model.geometry import effectiveness_matrix
from morpho_model.vehicle import load_vehicle

V = load_vehicle()
LEVEL = [0.0, 0.0, 0.0, 1.0]


def test_position_loop_needs_fresh_odometry_and_holds_without_setpoints():
    loop = PositionLoop(PositionController(V), 100.0, odometry_timeout_s=0.1, setpoint_timeout_s=0.2)
    assert loop.tick(0.0) is None
    loop.on_odometry(0.0, [1.0, 2.0, -1.0], np.zeros(3), LEVEL)
    cmd = loop.tick(0.01)
    assert cmd is not None and loop.hold.pos_ned == pytest.approx([1.0, 2.0, -1.0])
    assert cmd.f_des_over_m_ned == pytest.approx([0, 0, -V.gravity_mps2], abs=1e-6)  # hover, no error
    assert loop.tick(0.2) is None                                   # odometry 0.2 s old
    loop.on_odometry(0.3, [1.0, 2.0, -1.0], np.zeros(3), LEVEL)
    loop.on_setpoint(0.3, PositionTargets(np.array([1.0, 2.0, -2.0]), np.zeros(3), np.zeros(3), 0.0))
    up = loop.tick(0.31)
    assert up.f_des_over_m_ned[2] < -V.gravity_mps2                 # climb towards -2 m
    assert loop.hold is None
    loop.on_odometry(0.7, [1.0, 2.0, -1.0], np.zeros(3), LEVEL)
    loop.tick(0.71)                                                 # setpoint 0.41 s old: hold it
    assert loop.hold.pos_ned == pytest.approx([1.0, 2.0, -2.0])


def test_position_loop_resets_the_integral_while_disarmed():
    loop = PositionLoop(PositionController(V), 100.0)
    loop.on_setpoint(0.0, PositionTargets(np.array([0.0, 0.0, -1.2]), np.zeros(3), np.zeros(3), 0.0))
    loop.on_armed(False)
    for k in range(100):
        loop.on_odometry(k * 0.01, [0.0, 0.0, 0.0], np.zeros(3), LEVEL)
        loop.on_setpoint(k * 0.01, PositionTargets(np.array([0.0, 0.0, -1.2]), np.zeros(3), np.zeros(3), 0.0))
        loop.tick(k * 0.01 + 0.001)
    assert np.allclose(loop.ctrl.e_int[:2], 0.0) and abs(loop.ctrl.e_int[2]) <= 0.012 + 1e-9
    loop.on_armed(True)
    for k in range(100, 200):
        loop.on_odometry(k * 0.01, [0.0, 0.0, 0.0], np.zeros(3), LEVEL)
        loop.on_setpoint(k * 0.01, PositionTargets(np.array([0.0, 0.0, -1.2]), np.zeros(3), np.zeros(3), 0.0))
        loop.tick(k * 0.01 + 0.001)
    assert abs(loop.ctrl.e_int[2]) > 2 * 0.012   # integrates once armed (until the thrust saturates)


def make_att(mode="adaptive"):
    return AttitudeLoop(AttitudeController(V, mode), 250.0, effectiveness_matrix(0.0, V),
                        setpoint_timeout_s=0.1, imu_timeout_s=0.05, failsafe_thrust_fraction=0.9)


def test_attitude_loop_outputs_nothing_without_imu_or_setpoint():
    loop = make_att()
    assert loop.tick(0.0) is None
    loop.on_imu(0.0, LEVEL, np.zeros(3))
    assert loop.tick(0.001) is None          # nothing commanded yet
    loop.on_setpoint(0.0, np.eye(3), np.array([0, 0, -V.gravity_mps2]))
    cmd = loop.tick(0.002)
    assert cmd.thrust_n == pytest.approx(V.weight_n) and not cmd.failsafe
    assert loop.tick(0.2) is None            # IMU 0.2 s old


def test_attitude_loop_safe_output_when_setpoints_stop():
    loop = make_att()
    yaw = 0.7
    q_yaw = [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]
    loop.on_imu(0.0, q_yaw, np.zeros(3))
    loop.on_setpoint(0.0, np.eye(3), np.array([3.0, 0.0, -V.gravity_mps2]))
    loop.on_imu(0.5, q_yaw, np.zeros(3))
    cmd = loop.tick(0.5)
    assert cmd.failsafe and cmd.thrust_n == pytest.approx(0.9 * V.weight_n)
    assert np.allclose(cmd.torque_frd, 0.0, atol=1e-9)     # already level at its own yaw
    assert any("stale" in e for e in loop.events)


def test_allocation_publishes_the_wrench_px4_must_be_asked_for():
    loop = make_att("allocation")
    loop.on_fold(math.pi / 2)
    loop.on_imu(0.0, LEVEL, np.zeros(3))
    R_des = np.array([[1, 0, 0], [0, math.cos(0.1), -math.sin(0.1)], [0, math.sin(0.1), math.cos(0.1)]])
    loop.on_setpoint(0.0, R_des, np.array([0, 0, -V.gravity_mps2]))
    cmd = loop.tick(0.004)
    fresh = AttitudeController(V, "allocation")
    out = fresh.update(loop.dt, np.eye(3), np.zeros(3), math.pi / 2, R_des, np.array([0, 0, -V.weight_n]))
    # what PX4's alpha = 0 mixer would turn this wrench into: the thrusts the allocation chose
    thrusts = np.linalg.solve(effectiveness_matrix(0.0, V), np.array([cmd.thrust_n, *cmd.torque_frd]))
    assert thrusts == pytest.approx(out.rotor_thrusts_n, rel=1e-6)


# --- the state estimator's sample rules ------------------------------------------------------

def _estimator_loop(fold_meter=False, marker_on_lower_arm=True):
    from morpho_control.estimator import ArmFoldMeter, EstimatorParams
    from morpho_control.loops import EstimatorLoop

    return EstimatorLoop(EstimatorParams(), marker_on_lower_arm, ArmFoldMeter() if fold_meter else None)


Q0 = np.array([0.0, 0.0, 0.0, 1.0])


def test_estimator_loop_publishes_accepted_poses_unless_they_arrive_stale():
    loop = _estimator_loop()
    p = np.array([1.0, 2.0, -1.0])
    e, why = loop.on_pose(0.005, 0.0, p, Q0)
    assert why == "" and e.t == 0.0 and e.pos_ned == pytest.approx(p)
    # accepted by the filter, but 0.3 s old when it arrives (stale_s 0.25): not published
    e, why = loop.on_pose(0.31, 0.01, p, Q0)
    assert e is None and "0.300 s old" in why
    e, why = loop.on_pose(0.32, 0.3, p, np.array([np.nan, 0, 0, 1.0]))
    assert e is None and why.startswith("mocap pose rejected")


def test_estimator_loop_watchdog_predicts_only_between_predict_and_stale():
    loop = _estimator_loop()
    loop.on_pose(0.0, 0.0, np.zeros(3), Q0)
    assert loop.on_watchdog(0.01)[0] is None                 # fresh: the pose itself was published
    e, _ = loop.on_watchdog(0.1)                              # 0.02 < age < 0.25: a prediction
    assert e is not None and e.status == "predicting"
    e, line = loop.on_watchdog(0.3)                           # stale: nothing, and it is logged
    assert e is None and line is not None and "stale" in line[1]
    assert loop.status(0.3)[:2] == ("error", "stale")                # odometry stopped: ERROR


def test_estimator_loop_marker_rule_and_fold_meter_status():
    loop = _estimator_loop(fold_meter=True)
    loop.on_fold_state(0.8)
    assert loop.est.alpha_rad == pytest.approx(0.8)
    off = _estimator_loop(marker_on_lower_arm=False)
    off.on_fold_state(0.8)
    assert off.est.alpha_rad == 0.0                           # body on the midline: no alpha/2
    assert off.status(0.0)[2]["fold_mocap"] == "off"
    loop.on_pose(0.0, 0.0, np.zeros(3), Q0)
    m, why = loop.on_upper_pose(0.001, 0.0, Q0)
    assert why == "" and m.alpha_rad == pytest.approx(0.0, abs=1e-9)
    m, why = loop.on_upper_pose(0.5, 0.01, Q0)                # arrived 0.49 s late
    assert m is None and loop.fold_meter.counts["fold_stale"] == 1
    loop.on_pose(0.4, 0.4, np.zeros(3), Q0)
    level, text, values = loop.status(0.4)                    # odometry fine, fold measurement stale
    assert (level, values["fold_mocap"]) == ("warn", "stale") and "fold mocap stale" in text


def test_one_future_trigger_stamp_does_not_move_the_loops_clock_but_a_real_gap_does():
    """A single IMU / odometry sample stamped 60 s ahead is refused (the fresh setpoints would
    otherwise look stale: a safe-output sample, a position hold); a gap the next sample confirms
    (a link that returns after 3 s) is taken from that next sample on."""
    att = make_att()
    sp_force = np.array([0.0, 0.0, -V.gravity_mps2])
    outs = []
    for k in range(200):
        t = k * 0.004
        att.on_setpoint(t, np.eye(3), sp_force)
        outs.append(att.on_imu(t + 60.0 if k == 100 else t, LEVEL, np.zeros(3)))
    assert outs[100] is None
    assert all(c is not None and not c.failsafe for i, c in enumerate(outs) if i != 100)
    assert att.rejections.counts == {"imu.stamp": 1}
    assert "taken once the next sample confirms it" in att.rejections.last
    # a real gap: the first sample after it is refused, the second (4 ms later) taken
    t0 = 200 * 0.004 + 3.0
    att.on_setpoint(t0, np.eye(3), sp_force)
    assert att.on_imu(t0, LEVEL, np.zeros(3)) is None
    assert att.on_imu(t0 + 0.004, LEVEL, np.zeros(3)) is not None and att.imu[0] == t0 + 0.004
    att.on_setpoint(t0 + 0.008, np.eye(3), sp_force)      # the setpoints go on from the new time too
    cmd = att.on_imu(t0 + 0.008, LEVEL, np.zeros(3))
    assert cmd is not None and not cmd.failsafe

    pos = PositionLoop(PositionController(V), 100.0, odometry_timeout_s=0.1, setpoint_timeout_s=0.2)
    hold = PositionTargets(np.array([0.0, 0.0, -1.0]), np.zeros(3), np.zeros(3), 0.0)
    for k in range(100):
        t = k * 0.01
        pos.on_setpoint(t, hold)
        cmd = pos.on_odometry(t + 60.0 if k == 50 else t, hold.pos_ned, np.zeros(3), LEVEL)
        assert (cmd is None) == (k == 50), k
    assert pos.rejections.counts == {"odometry.stamp": 1}
    assert not any("holding" in e for e in pos.events), pos.events
