"""Nothing implausible passes the estimator and the controllers (issue 26 items 1-3, 8).

The first tests are the reviewer's loopback findings, one each, run through the same loops
the nodes run (morpho_control.loops); the properties after them feed the loops any finite or
non-finite input and check the outputs stay finite and within the vehicle's limits, nothing
raises, and every rejection is counted.
"""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from morpho_control import plausibility as P
from morpho_control.attitude import AttitudeController
from morpho_control.estimator import STATUS_OK, STATUS_PREDICTING, EstimatorParams, MocapEstimator
from morpho_control.landing import ImuVelocity
from morpho_control.loops import AttitudeLoop, EstimatorLoop, PositionLoop, PositionTargets
from morpho_control.params import build_position_loop, check_position_gains, position_specs
from morpho_control.position import PositionController, position_gains_unstable
from morpho_model.geometry import effectiveness_matrix
from morpho_model.vehicle import load_vehicle
from morpho_msgs_py.param_spec import ParameterError, defaults

V = load_vehicle()
B0 = effectiveness_matrix(0.0, V)
Q0 = np.array([0.0, 0.0, 0.0, 1.0])
G = np.array([0.0, 0.0, -V.gravity_mps2])       # f_des / m of a hover (NED, up is -z)
R_LEVEL = np.eye(3)
ACC_HOVER = np.array([0.0, 0.0, -V.gravity_mps2])   # accelerometer at rest, FRD: specific force up


# --------------------------------------------------------------------------- the estimator

def _track(loop, t0, n, pos=(0.0, 0.0, -1.0), rate=120.0, latency=0.0, seed=0):
    """n poses of a still body with mocap noise; the loop's clock ``latency`` after each stamp."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        t = t0 + k / rate
        out.append(loop.on_pose(t + latency, t, np.asarray(pos) + rng.normal(0, 0.001, 3), Q0))
    return t0 + n / rate, out


def test_a_pose_stamped_60_s_ahead_is_rejected_and_does_not_blind_the_estimator():
    loop = EstimatorLoop(EstimatorParams())
    t, _ = _track(loop, 0.0, 120)
    e, why = loop.on_pose(t, t + 60.0, [0.0, 0.0, -1.0], Q0)
    assert e is None and "ahead of the clock" in why
    assert loop.est.counts["future_stamp"] == 1
    assert loop.status(t)[0] != "ok"                     # rejecting: not OK
    t, outs = _track(loop, t + 1 / 120, 60, seed=1)
    assert all(e is not None for e, _ in outs), [w for e, w in outs if e is None][:3]
    assert loop.est.estimate(t).status in (STATUS_OK, STATUS_PREDICTING)
    assert loop.est.counts["out_of_order"] == 0
    t_last = t - 1 / 120
    level, text, _ = loop.status(t_last)
    assert level == "warn" and "ahead of the clock" in text      # within 1 s of the rejection
    t, outs = _track(loop, t, 80, seed=2)                        # > 1 s without one: OK again
    t_last = t - 1 / 120
    assert loop.status(t_last)[:2] == ("ok", "ok")
    assert any(e.startswith("inputs accepted again") for e in loop.events)


def test_without_a_clock_a_future_stamp_taken_is_given_up_after_a_run_behind_it():
    """The core alone (closed loop, replay) has no clock to refuse it: a run of in-order
    samples all behind the adopted stamp restarts the filter on them."""
    p = EstimatorParams()
    est = MocapEstimator(p)
    for k in range(60):
        est.on_pose(k / 120, [0.0, 0.0, -1.0 + 1e-4 * k], Q0)
    assert est.on_pose(60.0, [0.0, 0.0, -1.0], Q0)[0]          # > stale_s ahead: taken as a restart
    results = [est.on_pose((60 + k) / 120, [0.0, 0.0, -1.0 + 1e-4 * k], Q0) for k in range(p.reinit_after + 5)]
    assert [ok for ok, _ in results[:p.reinit_after - 1]] == [False] * (p.reinit_after - 1)
    assert results[p.reinit_after - 1][0] and "behind the filter's time" in results[p.reinit_after - 1][1]
    assert all(ok for ok, _ in results[p.reinit_after:])
    assert est.t == pytest.approx((60 + p.reinit_after + 4) / 120)


def test_before_the_node_has_a_clock_poses_are_judged_on_their_own():
    """use_sim_time before the first /clock: the node's time reads 0 and it passes no clock;
    every sim-stamped pose would otherwise be 'ahead of the clock'."""
    loop = EstimatorLoop(EstimatorParams())
    outs = [loop.on_pose(None, 100.0 + k / 120, [0.0, 0.0, -1.0 + 1e-4 * k], Q0) for k in range(5)]
    assert all(e is not None for e, _ in outs), outs
    assert loop.est.counts["future_stamp"] == 0 and loop.rejections.total == 0


@pytest.mark.parametrize("far", [5000.0, 1e300])
def test_outliers_beyond_the_volume_never_reinitialise(far):
    loop = EstimatorLoop(EstimatorParams())
    t, _ = _track(loop, 0.0, 120)
    for k in range(30):                       # three times reinit_after
        e, why = loop.on_pose(t + k / 120, t + k / 120, [far, 0.0, -1.0], Q0)
        assert e is None and "outside" in why
    assert loop.est.counts["implausible"] == 30 and loop.est.counts["reinit"] == 0
    assert loop.est.estimate(t + 0.25).pos_ned == pytest.approx([0.0, 0.0, -1.0], abs=0.01)
    level, text, values = loop.status(t + 29 / 120)
    assert level != "ok" and "outside" in text and values["implausible"] == 30


def test_scattered_outliers_never_reinitialise_a_consistent_run_does():
    p = EstimatorParams()
    est = MocapEstimator(p)
    for k in range(120):
        est.on_pose(k / 120, [0.0, 0.0, -1.0], Q0 if k % 2 else np.array([0, 0, 1e-6, 1.0]))
    rng = np.random.default_rng(3)
    t = 1.0
    for k in range(100):          # each 2..50 m from the track and from the one before: no track
        t += 1 / 120
        ok, why = est.on_pose(t, rng.uniform(-50, 50, 3), Q0)
        assert not ok, why
    assert est.counts["reinit"] == 0
    for k in range(60):           # the track again (the gate had widened over the 0.8 s without it)
        t += 1 / 120
        assert est.on_pose(t, [0.0, 0.0, -1.0 + 1e-4 * (k % 2)], Q0)[0]
    # an isolated jump between good samples: rejected, never adopted
    t += 1 / 120
    assert not est.on_pose(t, [3.0, 0.0, -1.0], Q0)[0]
    for k in range(p.reinit_after):
        t += 1 / 120
        ok, _ = est.on_pose(t, [0.0, 0.0, -1.0 + 1e-4 * (k % 2)], Q0)
        assert ok
    assert est.counts["reinit"] == 0
    # the body re-acquired 2 m away, moving slowly: one track of reinit_after samples
    for k in range(p.reinit_after):
        t += 1 / 120
        ok, why = est.on_pose(t, [2.0 + 0.001 * k, 0.0, -1.0], Q0)
        assert ok == (k == p.reinit_after - 1), why
    assert est.counts["reinit"] == 1
    assert est.estimate(t).pos_ned == pytest.approx([2.0 + 0.001 * (p.reinit_after - 1), 0.0, -1.0])


# --------------------------------------------------------------------------- the attitude loop

def _attitude_loop(mode="adaptive"):
    return AttitudeLoop(AttitudeController(V, mode), 250.0, B0)


def _fly_attitude(loop, t0, n, omega=(0.0, 0.0, 0.0), f=G, vel=(0.0, 0.0, 0.0), sp_every=2):
    outs = []
    for k in range(n):
        t = t0 + k / 250
        if k % sp_every == 0:
            loop.on_setpoint(t, R_LEVEL, f, np.asarray(vel, float))
        outs.append(loop.on_imu(t, Q0, np.asarray(omega, float), ACC_HOVER))
    return t0 + n / 250, outs


def test_a_gyro_of_1e300_is_rejected_not_turned_into_torque():
    loop = _attitude_loop()
    t, _ = _fly_attitude(loop, 0.0, 50)
    cmd = loop.on_imu(t, Q0, np.array([1e300, 0.0, 0.0]), ACC_HOVER)
    assert cmd is None
    assert loop.rejections.counts["imu.omega_fc_frd"] == 1
    assert any("imu.omega_fc_frd" in e and "1e+300" in e for e in loop.events)
    level, text, _ = loop.status(t)
    assert level == "warn" and "imu.omega_fc_frd" in text and "tracking" not in text
    t, outs = _fly_attitude(loop, t + 1 / 250, 10)
    assert all(o is not None and np.all(np.abs(o.torque_frd) < 0.1) for o in outs)


def test_torque_and_thrust_stay_within_the_rotors_limits():
    """A plausible but violent rate (1900 deg/s): the torque saturates at what the rotors
    can give about each axis through PX4's alpha = 0 mixer, sum |B(0)_k| T_max."""
    lim = np.abs(B0).sum(axis=1) * V.rotors.thrust_max_n
    for mode in ("adaptive", "fixed", "allocation"):
        loop = _attitude_loop(mode)
        loop.on_fold(math.pi / 2)
        _, outs = _fly_attitude(loop, 0.0, 20, omega=(math.radians(1900), -math.radians(1900), 30.0),
                                f=np.array([0.0, 0.0, -P.thrust_accel_max_mps2(V)]))
        for o in outs:
            assert 0.0 <= o.thrust_n <= lim[0] + 1e-9
            assert np.all(np.abs(o.torque_frd) <= lim[1:] + 1e-9), (mode, o.torque_frd, lim)
        assert np.any(np.isclose(np.abs(outs[-1].torque_frd), lim[1:])) or mode == "allocation"


def test_a_setpoint_force_of_1e308_is_rejected_and_the_safe_output_takes_over():
    loop = _attitude_loop()
    t, _ = _fly_attitude(loop, 0.0, 50)
    outs = []
    for k in range(100):                       # 0.4 s of absurd setpoints, IMU at 250 Hz
        tk = t + k / 250
        loop.on_setpoint(tk, R_LEVEL, np.array([0.0, 0.0, -1e308]), np.zeros(3))
        outs.append(loop.on_imu(tk, Q0, np.zeros(3), ACC_HOVER))
    assert loop.rejections.counts["setpoint.f_des_over_m_ned"] == 100
    assert all(o is not None for o in outs)                  # output never stops
    assert outs[-1].failsafe and loop.in_failsafe            # the held setpoint aged into the safe output
    assert outs[-1].thrust_n < V.weight_n                    # descending
    level, text, _ = loop.status(t + 99 / 250)
    assert level == "error" and "safe output" in text and "setpoint.f_des_over_m_ned" in text


def test_a_setpoint_velocity_of_1e308_never_reaches_the_safe_descent():
    loop = _attitude_loop()
    t, _ = _fly_attitude(loop, 0.0, 1500)           # 6 s: the accelerometer bias window is learnt
    loop.on_setpoint(t, R_LEVEL, G, np.array([0.0, 0.0, 1e308]))
    assert loop.rejections.counts["setpoint.vel_ned"] == 1
    outs = [loop.on_imu(t + k / 250, Q0, np.zeros(3), ACC_HOVER) for k in range(1, 200)]
    assert outs[-1].failsafe
    assert np.all(np.isfinite(loop.vspeed.vel_ned)) and np.all(np.isfinite(loop.vspeed.bias_mps2))
    assert np.linalg.norm(loop.vspeed.vel_ned) < 1.0 and np.all(np.abs(loop.vspeed.bias_mps2) < 0.1)
    # the damped descent from hover asks for less than the weight (the bug held 22.96 N: a climb)
    assert all(o.thrust_n < V.weight_n for o in outs[30:])


def test_imu_velocity_stores_only_validated_state():
    iv = ImuVelocity(max_speed_mps=P.speed_max_mps(V))
    for k in range(400):
        t = k / 100
        iv.on_accel(t, np.zeros(3))
        iv.on_velocity(t, np.zeros(3))
    iv.on_velocity(4.0, np.array([0.0, 0.0, 1e308]))
    iv.on_velocity(4.01, np.array([math.nan, 0.0, 0.0]))
    iv.on_accel(4.02, np.array([0.0, 0.0, math.inf]))
    iv.on_accel(4.03, np.array([0.0, 0.0, 1e6]))
    assert iv.rejected["velocity"] == 2 and iv.rejected["accel"] == 2
    iv.start(4.05)
    assert np.all(iv.vel_ned == 0.0) and np.all(iv.bias_mps2 == 0.0)
    # a learnt "bias" of 3 m/s^2 (velocity samples contradicting the accelerometer) is no bias
    iv2 = ImuVelocity()
    for k in range(400):
        iv2.on_accel(k / 100, np.zeros(3))
        iv2.on_velocity(k / 100, np.array([0.0, 0.0, -3.0 * k / 100 % 20.0]))
    iv2.start(4.0)
    assert iv2.rejected["bias"] == 1 and np.all(iv2.bias_mps2 == 0.0)


def test_a_controller_failure_engages_the_safe_output_and_says_so(monkeypatch):
    loop = _attitude_loop()
    t, _ = _fly_attitude(loop, 0.0, 20)
    real = loop.ctrl.update

    def broken(dt, R, w, alpha, R_des, f_des):       # NaN out of the law for the setpoint's force
        out = real(dt, R, w, alpha, R_des, f_des)
        if f_des[2] < -0.99 * V.weight_n:
            return out.__class__(math.nan, out.torque_frd, None, out.e_R, out.tau_prime, out.gain_factors, False)
        return out

    monkeypatch.setattr(loop.ctrl, "update", broken)
    cmd = loop.on_imu(t, Q0, np.zeros(3), ACC_HOVER)
    assert cmd is not None and cmd.failsafe and math.isfinite(cmd.thrust_n)
    level, text, _ = loop.status(t)
    assert level == "error" and "unusable" in text and "non-finite" in text
    assert any("unusable" in e for e in loop.events)


def test_the_position_loop_rejects_an_absurd_trajectory_acceleration_and_keeps_output():
    loop = PositionLoop(PositionController(V), 100.0)
    for k in range(20):
        t = k / 100
        loop.on_setpoint(t, PositionTargets(np.array([0, 0, -1.0]), np.zeros(3), np.zeros(3), 0.0))
        assert loop.on_odometry(t, [0, 0, -1.0], np.zeros(3), Q0) is not None
    for k in range(20, 60):
        t = k / 100
        loop.on_setpoint(t, PositionTargets(np.array([0, 0, -1.0]), np.zeros(3), np.array([0, 0, 1e308]), 0.0))
        cmd = loop.on_odometry(t, [0, 0, -1.0], np.zeros(3), Q0)
        assert cmd is not None and np.all(np.isfinite(cmd.f_des_over_m_ned))
    assert loop.rejections.counts["trajectory.acc_ned"] == 40
    level, text, values = loop.status(0.59)
    assert level == "warn" and "trajectory.acc_ned" in text and values["rejected.trajectory.acc_ned"] == "40"
    assert "tracking" not in text


def test_the_position_loop_holds_when_the_controller_fails_on_a_setpoint(monkeypatch):
    loop = PositionLoop(PositionController(V), 100.0)
    real = loop.ctrl.update

    def broken(dt, p, v, p_d, v_d, a_d, yaw):
        if p_d[0] > 0.5:
            raise ValueError("synthetic failure")
        return real(dt, p, v, p_d, v_d, a_d, yaw)

    monkeypatch.setattr(loop.ctrl, "update", broken)
    loop.on_setpoint(0.0, PositionTargets(np.array([1.0, 0, -1.0]), np.zeros(3), np.zeros(3), 0.0))
    cmd = loop.on_odometry(0.0, [0, 0, -1.0], np.zeros(3), Q0)
    assert cmd is not None and loop.hold is not None and loop.hold.pos_ned == pytest.approx([0, 0, -1.0])
    level, text, _ = loop.status(0.0)
    assert level == "error" and "unusable" in text and "synthetic failure" in text
    loop.on_setpoint(0.01, PositionTargets(np.array([0.2, 0, -1.0]), np.zeros(3), np.zeros(3), 0.0))
    assert loop.on_odometry(0.01, [0, 0, -1.0], np.zeros(3), Q0) is not None
    assert loop.hold is None and loop.status(0.01)[:2] == ("ok", "tracking")


# --------------------------------------------------------------------------- gains at run time

def test_the_loaders_unstable_combination_is_refused_for_the_node():
    from morpho_model.vehicle import PID, _check_position_gains
    from morpho_model.config import ConfigError

    values = defaults(position_specs(V))
    bad = {"gains.xy.kp": 1.0, "gains.xy.kv": 0.1, "gains.xy.ki": 50.0}
    with pytest.raises(ConfigError):          # the vehicle loader's own rule refuses it ...
        _check_position_gains("vehicle.yaml", "position_xy", PID(kp=1.0, ki=50.0, kd=0.1))
    with pytest.raises(ParameterError, match=r"kv \* kp > ki"):     # ... and so does the node's
        check_position_gains(values, bad)
    with pytest.raises(ParameterError, match="gains.xy.ki"):
        build_position_loop(V, {**values, **bad})
    check_position_gains(values)              # the shipped gains are stable
    # the same verdict as the loader's on a grid (equality included: marginal is refused)
    for kp in (0.0, 0.5, 2.0):
        for kv in (0.0, 1.0, 4.0):
            for ki in (0.0, 1.0, 2.0):
                try:
                    _check_position_gains(None, "x", PID(kp=kp, ki=ki, kd=kv))
                    loader_ok = True
                except ConfigError:
                    loader_ok = False
                assert (position_gains_unstable(kp, kv, ki) is None) == loader_ok, (kp, kv, ki)


# --------------------------------------------------------------------------- properties

SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
wild = st.one_of(st.floats(-50.0, 50.0), st.floats(allow_nan=True, allow_infinity=True),
                 st.sampled_from([1e308, -1e308, 1e300, 5000.0, math.nan, math.inf]))
vec3 = st.lists(wild, min_size=3, max_size=3).map(lambda v: np.array(v, dtype=float))
quat4 = st.one_of(st.just(Q0), st.lists(wild, min_size=4, max_size=4).map(lambda v: np.array(v, dtype=float)))
gap = st.floats(0.0, 0.06)

LIM = np.abs(B0).sum(axis=1) * V.rotors.thrust_max_n


def _finite(*a):
    return all(np.all(np.isfinite(np.asarray(x, dtype=float))) for x in a)


def _imu_ok(t, q, w, a):
    return (math.isfinite(t) and abs(np.linalg.norm(q) - 1.0) <= P.QUAT_NORM_TOL
            and np.all(np.abs(w) <= P.GYRO_MAX_RAD_S) and np.all(np.abs(a) <= P.ACCEL_MAX_MPS2))


@pytest.mark.parametrize("mode", ["adaptive", "allocation"])
@SETTINGS
@given(events=st.lists(st.tuples(gap, st.integers(0, 3), quat4, vec3, vec3, vec3, wild), min_size=1, max_size=25))
def test_attitude_loop_any_input_bounded_output_every_rejection_counted(mode, events):
    loop = _attitude_loop(mode)
    t = 0.0
    imu_t = None
    for dt, kind, q, w, a, f, alpha in events:
        t += dt
        before = loop.rejections.total
        with np.errstate(all="ignore"):
            if kind == 0:
                # mostly plausible IMU samples, some wild
                q_in, w_in = (Q0, 0.01 * np.nan_to_num(w, posinf=1, neginf=-1)) if alpha == alpha and alpha > 0 else (q, w)
                expect_ok = _imu_ok(t, q_in, w_in, a)
                cmd = loop.on_imu(t, q_in, w_in, a)
                assert loop.rejections.total == before + (0 if expect_ok else 1)
                if expect_ok:
                    imu_t = t
                else:
                    assert cmd is None
                if cmd is not None:
                    assert _finite(cmd.thrust_n, cmd.torque_frd)
                    assert 0.0 <= cmd.thrust_n <= LIM[0] + 1e-9
                    assert np.all(np.abs(cmd.torque_frd) <= LIM[1:] + 1e-9)
            elif kind == 1:
                f_in = G + 0.2 * np.nan_to_num(f) if alpha == alpha and alpha > 0 else f
                ok = (np.linalg.norm(f_in) <= P.thrust_accel_max_mps2(V)
                      and np.linalg.norm(a) <= P.speed_max_mps(V))
                loop.on_setpoint(t, R_LEVEL, f_in, a)
                assert loop.rejections.total == before + (0 if ok else 1)
            elif kind == 2:
                loop.on_fold(alpha)
                ok = loop.alpha_range_rad[0] <= alpha <= loop.alpha_range_rad[1]
                assert loop.rejections.total == before + (0 if ok else 1)
            else:
                cmd = loop.tick(t)
                if cmd is not None:
                    assert _finite(cmd.thrust_n, cmd.torque_frd) and 0.0 <= cmd.thrust_n <= LIM[0] + 1e-9
                    assert np.all(np.abs(cmd.torque_frd) <= LIM[1:] + 1e-9)
        level, text, _ = loop.status(t)
        if loop.rejections.total and loop.rejections.active(imu_t):
            assert level != "ok", text
    assert sum(loop.rejections.counts.values()) == loop.rejections.total
    assert _finite(loop.vspeed.vel_ned, loop.vspeed.bias_mps2, loop.ctrl.e_int)


@SETTINGS
@given(events=st.lists(st.tuples(gap, st.integers(0, 2), vec3, vec3, vec3, quat4, wild), min_size=1, max_size=25))
def test_position_loop_any_input_bounded_output_every_rejection_counted(events):
    loop = PositionLoop(PositionController(V), 100.0)
    t = 0.0
    f_max = loop.ctrl.thrust_max_n / V.mass_kg
    for dt, kind, a, b, c, q, yaw in events:
        t += dt
        before = loop.rejections.total
        with np.errstate(all="ignore"):
            if kind == 0:
                q_in = Q0 if yaw == yaw and yaw > 0 else q
                ok = (np.all(np.abs(a) <= P.POSITION_MAX_M) and np.linalg.norm(b) <= P.speed_max_mps(V)
                      and abs(np.linalg.norm(q_in) - 1.0) <= P.QUAT_NORM_TOL)
                cmd = loop.on_odometry(t, a, b, q_in)
                assert loop.rejections.total == before + (0 if ok else 1)
                if not ok:
                    assert cmd is None
            elif kind == 1:
                ok = (np.all(np.abs(a) <= P.POSITION_MAX_M) and np.linalg.norm(b) <= P.speed_max_mps(V)
                      and np.linalg.norm(c) <= P.trajectory_accel_max_mps2(V) and abs(yaw) <= P.YAW_MAX_RAD)
                loop.on_setpoint(t, PositionTargets(a, b, c, yaw))
                assert loop.rejections.total == before + (0 if ok else 1)
                cmd = loop.tick(t)
            else:
                cmd = loop.tick(t)
            if cmd is not None:
                assert _finite(cmd.R_des, cmd.f_des_over_m_ned)
                assert np.linalg.norm(cmd.f_des_over_m_ned) <= f_max + 1e-6
                assert np.allclose(cmd.R_des.T @ cmd.R_des, np.eye(3), atol=1e-9)
        loop.status(t)
    assert sum(loop.rejections.counts.values()) == loop.rejections.total


@SETTINGS
@given(events=st.lists(st.tuples(st.floats(-0.1, 2.0), vec3, quat4, st.booleans()), min_size=1, max_size=40))
def test_estimator_any_pose_plausible_estimate_every_sample_counted(events):
    loop = EstimatorLoop(EstimatorParams())
    now = 0.0
    n = 0
    for dt, pos, q, near in events:
        now += 1 / 120
        stamp = now + (dt if not near else 0.0)             # some stamps ahead of the clock
        p_in = np.clip(np.nan_to_num(pos), -2, 2) if near else pos
        with np.errstate(all="ignore"):
            e, why = loop.on_pose(now, stamp, p_in, Q0 if near else q)
        n += 1
        if e is not None:
            assert _finite(e.pos_ned, e.vel_ned, e.quat_xyzw, e.omega_frd)
            assert np.all(np.abs(e.pos_ned) <= P.POSITION_MAX_M + 1e-6)
            assert stamp - now <= P.FUTURE_STAMP_MAX_S
        loop.on_watchdog(now)
        level, _, _ = loop.status(now)
    c = loop.est.counts
    assert sum(c.values()) - c["reinit"] == n           # every sample accepted or rejected for one reason
    e = loop.est.estimate(now)
    if loop.est.t is not None:
        assert loop.est.t <= now + P.FUTURE_STAMP_MAX_S
        assert _finite(e.pos_ned, e.vel_ned)


# --------------------------------------------------------------------------- the documented ranges

def test_the_vehicle_agnostic_speed_bound_covers_the_shipped_vehicle():
    # the estimator and ImuVelocity have no vehicle: their default must not refuse a speed the
    # shipped vehicle's own loops accept
    assert P.TRACK_SPEED_MAX_MPS >= P.speed_max_mps(V)
    assert EstimatorParams().max_speed_mps == P.TRACK_SPEED_MAX_MPS == ImuVelocity().max_speed_mps


def test_the_docs_table_is_the_generated_one():
    """docs/bad-input.md's "Plausibility of topic inputs" table is what the loops check
    (``python -m morpho_control.plausibility`` prints it)."""
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[3] / "docs" / "bad-input.md").read_text(encoding="utf-8")
    head = "## Plausibility of topic inputs"
    assert head in doc
    section = doc.split(head, 1)[1].split("\n## ", 1)[0]
    table = "".join(line + "\n" for line in section.splitlines() if line.startswith("|"))
    assert table == P.markdown_table(V), "regenerate with: python -m morpho_control.plausibility"
