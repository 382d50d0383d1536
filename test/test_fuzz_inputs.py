"""The fuzz suite of issue 26, item 4: every input edge driven by Hypothesis, as the nodes drive it.

What the neighbouring suites already hold is not repeated here: test_properties.py (any
mapping into the vehicle/mission/world ``*_from_dict``, the bare controllers on in-range
input), test_fuzz_files.py (one hostile leaf of a shipped file, repeated keys, .params
files), test_fuzz_bridge.py (10^5 random frames leave the bridge's *state* alone),
morpho_control/test/test_plausibility.py (the loops fed numpy arguments directly, stamps
always increasing). This file goes through the *messages* and the edges between them:

1. **Converters** (morpho_msgs_py.convert, frames): every ROS message a node receives
   (PoseStamped, Imu, Odometry, JointState, MultiDOFJointTrajectory as trajectory and as
   attitude setpoint, WrenchStamped) with any field finite, non-finite, huge or subnormal
   and any stamp its types allow. The converter returns finite numbers (unit quaternions,
   a rotation matrix) or raises NonFiniteMessage, which it must raise exactly when a used
   field is non-finite or the quaternion is not ~unit; and the frame conversions keep
   finite input finite and unit quaternions unit.
2. **Loops through their messages** (morpho_control.loops with morpho_control.adapters, as
   the nodes call them): sequences of input messages with absurd-but-finite values and odd
   stamps (backwards, repeated, far past, ahead, int32 extremes) into EstimatorLoop,
   PositionLoop and AttitudeLoop (all three controller modes). Every output message is
   finite, within the vehicle's limits (from the vehicle file: rotor thrust, B(0), mass)
   and is accepted by the next node's converter and plausibility check; a rejected input
   is counted exactly once and the status is not OK while rejections go on.
3. **The bridge's MAVLink decode path** (BridgeCore.on_mavlink, through pymavlink's packer
   and parser so every float is what a float32 wire carries): a scripted PX4 whose parameter
   table, version and telemetry Hypothesis chooses, with HIGHRES_IMU, ATTITUDE_QUATERNION,
   BATTERY_STATUS, PARAM_VALUE, AUTOPILOT_VERSION, HEARTBEAT, COMMAND_ACK, STATUSTEXT and
   SERVO_OUTPUT_RAW of arbitrary fields injected. No exception; nothing non-finite or
   outside the documented ranges on /morpho/imu or /morpho/battery; no PARAM_SET (and no
   backup entry) of a non-finite or out-of-range value; each refused message counted; the
   setpoint mode decided once.
4. **File loaders** (vehicle, mission, world, fault, campaign): Hypothesis-built YAML
   mappings -- the shipped file with several subtrees replaced, dropped, retyped, unknown
   or non-string keys added, and free mappings over each loader's own keys -- written to
   disk and loaded: a valid object without NaN/inf, or one ConfigError naming the file
   and a field, on one line; nothing else escapes.

Reproducible and bounded: ``derandomize=True`` and a fixed ``max_examples`` per property
(``docs/bad-input.md``, "The fuzz suite", gives the measured time). No rclpy node, no
socket: message classes only.
"""
from __future__ import annotations

import dataclasses
import math
import os
import struct
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, Phase, assume, example, given, settings
from hypothesis import strategies as st

os.environ.setdefault("MAVLINK20", "1")

from geometry_msgs.msg import PoseStamped, Transform, Twist, WrenchStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from sensor_msgs.msg import Imu, JointState  # noqa: E402
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint  # noqa: E402

from morpho_control import adapters  # noqa: E402
from morpho_control import plausibility as PL  # noqa: E402
from morpho_control.attitude import CONTROLLERS  # noqa: E402
from morpho_control.estimator import EstimatorParams  # noqa: E402
from morpho_control.loops import EstimatorLoop  # noqa: E402
from morpho_control.params import attitude_specs, build_attitude_loop, build_position_loop, position_specs  # noqa: E402
from morpho_model.config import ConfigError  # noqa: E402
from morpho_model.geometry import effectiveness_matrix  # noqa: E402
from morpho_model.paths import config_dir  # noqa: E402
from morpho_model.vehicle import load_vehicle  # noqa: E402
from morpho_msgs_py import convert as C  # noqa: E402
from morpho_msgs_py import frames as FR  # noqa: E402
from morpho_msgs_py.param_spec import defaults  # noqa: E402
from morpho_msgs_py.topics import FOLD_JOINT  # noqa: E402

V = load_vehicle()
CFG = config_dir()


def _settings(n: int):
    # no shrinking phase: a failure is reported as found (derandomize makes it reproducible), so
    # even a failing run stays within the suite's time budget
    return settings(max_examples=n, deadline=None, derandomize=True, database=None,
                    phases=(Phase.explicit, Phase.generate),
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                           HealthCheck.filter_too_much, HealthCheck.data_too_large])


# --------------------------------------------------------------------------- the vehicle's limits
# (from the vehicle file, not from the code under test)

T_MAX = float(V.rotors.thrust_max_n)
B0 = effectiveness_matrix(0.0, V)
#: what the four rotors can give through PX4's alpha = 0 mixer, per wrench axis (thrust, torque x/y/z)
WRENCH_MAX = np.abs(B0).sum(axis=1) * T_MAX
#: |f / m| of all four rotors at full thrust
FORCE_MAX_MPS2 = 4.0 * T_MAX / float(V.mass_kg)
INT32 = (-(2 ** 31), 2 ** 31 - 1)
UINT32 = (0, 2 ** 32 - 1)

# --------------------------------------------------------------------------- value strategies

NAN, INF = math.nan, math.inf
ODD = [0.0, -0.0, 1e308, -1e308, 1.7976931348623157e308, 5e-324, -5e-324, 1e154, 1.5e154, 1e-160,
       3.4028234663852886e38, 1e30, 5000.0, NAN, INF, -INF]
#: any float a float64 message field can carry, biased toward the values that break arithmetic
any_f64 = st.one_of(st.floats(-3.0, 3.0), st.sampled_from(ODD), st.floats(allow_nan=True, allow_infinity=True))
finite_f64 = st.one_of(st.floats(-3.0, 3.0), st.sampled_from([x for x in ODD if math.isfinite(x)]),
                       st.floats(allow_nan=False, allow_infinity=False))


def _normalised(v):
    n = math.sqrt(sum(x * x for x in v))
    return tuple(x / n for x in v)


unit_quat = st.tuples(*[st.floats(-1.0, 1.0)] * 4).filter(lambda q: sum(x * x for x in q) > 0.01).map(_normalised)
#: quaternions: unit, scaled near the ~unit tolerance, or any four floats
any_quat = st.one_of(
    unit_quat,
    st.tuples(unit_quat, st.floats(0.8, 1.2)).map(lambda a: tuple(x * a[1] for x in a[0])),
    st.tuples(any_f64, any_f64, any_f64, any_f64))
vec3 = st.tuples(any_f64, any_f64, any_f64)
stamps = st.tuples(st.one_of(st.integers(*INT32), st.sampled_from([0, 1, -1, INT32[0], INT32[1], 100])),
                   st.one_of(st.integers(*UINT32), st.sampled_from([0, 999_999_999, 1_000_000_000, UINT32[1]])))


def _all_finite(*xs) -> bool:
    return all(math.isfinite(float(x)) for x in xs)


def _qnorm(q) -> float:
    """|q| without overflow (the oracle, not the code's own formula)."""
    return float(np.linalg.norm(np.asarray(q, dtype=float))) if _all_finite(*q) else math.nan


def _quat_verdict(q) -> bool | None:
    """True: a ~unit quaternion the converters must take (norm within 0.9..1.1, with a margin);
    False: one they must refuse; None: too close to the documented bound to say."""
    if not _all_finite(*q):
        return False
    n = _qnorm(q)
    if 0.901 < n < 1.099:
        return True
    if n < 0.899 or n > 1.101:
        return False
    return None


def _stamp(msg_stamp, sec_ns) -> None:
    msg_stamp.sec, msg_stamp.nanosec = sec_ns


def _set3(m, v) -> None:
    m.x, m.y, m.z = (float(x) for x in v)


def _set4(m, q) -> None:
    m.x, m.y, m.z, m.w = (float(x) for x in q)


def _finite_array(*arrays) -> bool:
    return all(np.all(np.isfinite(np.asarray(a, dtype=float))) for a in arrays)


def _is_rotation(R) -> bool:
    R = np.asarray(R, dtype=float)
    return R.shape == (3, 3) and np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0


# =========================================================================== 1. converters

def _pose_msg(stamp, p, q) -> PoseStamped:
    m = PoseStamped()
    _stamp(m.header.stamp, stamp)
    _set3(m.pose.position, p)
    _set4(m.pose.orientation, q)
    return m


def _imu_msg(stamp, q, w, a) -> Imu:
    m = Imu()
    _stamp(m.header.stamp, stamp)
    _set4(m.orientation, q)
    _set3(m.angular_velocity, w)
    _set3(m.linear_acceleration, a)
    return m


def _odom_msg(stamp, p, q, v, w) -> Odometry:
    m = Odometry()
    _stamp(m.header.stamp, stamp)
    _set3(m.pose.pose.position, p)
    _set4(m.pose.pose.orientation, q)
    _set3(m.twist.twist.linear, v)
    _set3(m.twist.twist.angular, w)
    return m


def _traj_msg(stamp, p, q, v=None, a=None, yaw_rate=0.0) -> MultiDOFJointTrajectory:
    m = MultiDOFJointTrajectory()
    _stamp(m.header.stamp, stamp)
    pt, tf = MultiDOFJointTrajectoryPoint(), Transform()
    _set3(tf.translation, p)
    _set4(tf.rotation, q)
    pt.transforms = [tf]
    if v is not None:
        vel = Twist()
        _set3(vel.linear, v)
        vel.angular.z = float(yaw_rate)
        pt.velocities = [vel]
    if a is not None:
        acc = Twist()
        _set3(acc.linear, a)
        pt.accelerations = [acc]
    m.points = [pt]
    return m


def _wrench_msg(stamp, f, tq) -> WrenchStamped:
    m = WrenchStamped()
    _stamp(m.header.stamp, stamp)
    _set3(m.wrench.force, f)
    _set3(m.wrench.torque, tq)
    return m


def _converted_or_rejected(convert, msg, must_reject: bool | None):
    """The converter's result, or None after NonFiniteMessage; any other exception fails.
    ``must_reject``: the documented verdict (None: either is allowed). A stamp that is no
    normalised time an answer could carry again (nanosec >= 1e9, or sec at int32's end) is
    refused too."""
    stamp = getattr(getattr(msg, "header", None), "stamp", None)
    if stamp is not None and (stamp.nanosec >= 1_000_000_000 or stamp.sec > INT32[1] - 1):
        must_reject = True
    try:
        out = convert(msg)
    except C.NonFiniteMessage:
        assert must_reject is not False, "a finite, ~unit message was refused"
        return None
    assert must_reject is not True, f"{convert.__name__} accepted a message with a non-finite or non-unit field"
    return out


def _verdict(quat_ok: bool | None, *fields_finite: bool) -> bool | None:
    """must_reject from the quaternion verdict and the other used fields' finiteness."""
    if not all(fields_finite) or quat_ok is False:
        return True
    return None if quat_ok is None else False


def _stamp_refused(stamp) -> bool:
    """The converters refuse a stamp that is no normalised time an answer could carry again."""
    sec, nanosec = stamp
    return nanosec >= 1_000_000_000 or sec > INT32[1] - 1


def _stamp_ok(t) -> bool:
    return math.isfinite(t)


@_settings(100)
@given(stamp=stamps, p=vec3, q=any_quat)
def test_pose_converter_finite_or_rejected(stamp, p, q):
    out = _converted_or_rejected(C.pose_from_msg, _pose_msg(stamp, p, q), _verdict(_quat_verdict(q), _all_finite(*p)))
    if out is not None:
        t, pos, quat = out
        assert _stamp_ok(t) and _finite_array(pos, quat) and abs(np.linalg.norm(quat) - 1.0) < 1e-9


@_settings(100)
@given(stamp=stamps, q=any_quat, w=vec3, a=vec3)
def test_imu_converter_finite_or_rejected(stamp, q, w, a):
    out = _converted_or_rejected(C.imu_from_msg, _imu_msg(stamp, q, w, a),
                                 _verdict(_quat_verdict(q), _all_finite(*w), _all_finite(*a)))
    if out is not None:
        t, quat, omega, acc = out
        assert _stamp_ok(t) and _finite_array(quat, omega, acc) and abs(np.linalg.norm(quat) - 1.0) < 1e-9


def _ned_velocity_overflows(q, v) -> bool:
    """The oracle: does the body velocity ``v`` rotated by ``q`` (normalised) leave the float
    range? Computed scaled by 2^-1000, so the oracle itself cannot overflow."""
    from scipy.spatial.transform import Rotation

    R = Rotation.from_quat(np.asarray(q, dtype=float) / _qnorm(q)).as_matrix()
    scale = 2.0 ** -1000
    r = R @ (np.asarray(v, dtype=float) * scale)
    return bool(np.any(np.abs(r) > np.finfo(float).max * scale * (1 - 1e-12)))


@_settings(100)
@given(stamp=stamps, p=vec3, q=any_quat, v=vec3, w=vec3)
@example(stamp=(0, 0), p=(0.0, 0.0, 0.0), q=(0.0, 0.0, 0.3826834323650898, 0.9238795325112867),
         v=(1.7976931348623157e308, -1.7976931348623157e308, 0.0), w=(0.0, 0.0, 0.0))
def test_odometry_converter_finite_or_rejected(stamp, p, q, v, w):
    verdict = _verdict(_quat_verdict(q), _all_finite(*p), _all_finite(*v), _all_finite(*w))
    if verdict is False and _ned_velocity_overflows(q, v):
        verdict = True          # finite in the body frame, but no float in NED
    out = _converted_or_rejected(C.odometry_from_msg, _odom_msg(stamp, p, q, v, w), verdict)
    if out is not None:
        assert _stamp_ok(out.t) and abs(np.linalg.norm(out.quat_xyzw) - 1.0) < 1e-9
        assert _finite_array(out.pos_ned, out.quat_xyzw, out.omega_frd), out
        assert _finite_array(out.vel_ned), f"Odometry twist {v} became vel_ned {out.vel_ned}"


@_settings(100)
@given(stamp=stamps, p=vec3, q=any_quat, v=vec3, w=vec3)
def test_odometry_converter_of_plausible_speeds_is_finite_or_rejected(stamp, p, q, v, w):
    """The same contract for the twists a vehicle can have (|v| <= 1e150 m/s): passes today."""
    v = tuple(x if not math.isfinite(x) else math.copysign(min(abs(x), 1e150), x) for x in v)
    out = _converted_or_rejected(C.odometry_from_msg, _odom_msg(stamp, p, q, v, w),
                                 _verdict(_quat_verdict(q), _all_finite(*p), _all_finite(*v), _all_finite(*w)))
    if out is not None:
        assert _finite_array(out.pos_ned, out.quat_xyzw, out.vel_ned, out.omega_frd) and _stamp_ok(out.t)


fold_names = st.lists(st.sampled_from([FOLD_JOINT, "other", "", "fold"]), max_size=4)


@_settings(100)
@given(stamp=stamps, names=fold_names, pos=st.lists(any_f64, max_size=4), vel=st.lists(any_f64, max_size=4),
       source=st.sampled_from(["", "mocap", "px4_output", "command_model", "x" * 40]))
def test_fold_converter_finite_or_rejected(stamp, names, pos, vel, source):
    m = JointState()
    _stamp(m.header.stamp, stamp)
    m.header.frame_id = source
    m.name, m.position, m.velocity = names, [float(x) for x in pos], [float(x) for x in vel]
    if FOLD_JOINT in names:
        i = names.index(FOLD_JOINT)
        used = ([pos[i]] if i < len(pos) else [NAN]) + ([vel[i]] if i < len(vel) else [])
        must = not _all_finite(*used)
    else:
        must = True
    out = _converted_or_rejected(C.fold_from_msg, m, must)
    if out is not None:
        assert _all_finite(*out)
    assert C.fold_source_from_msg(m) in ("",) + C.FOLD_SOURCES


@_settings(100)
@given(stamp=stamps, p=vec3, q=any_quat, v=st.one_of(st.none(), vec3), a=st.one_of(st.none(), vec3), yr=any_f64)
def test_trajectory_setpoint_converter_finite_or_rejected(stamp, p, q, v, a, yr):
    used_v = v if v is not None else (0.0,) * 3
    used_a = a if a is not None else (0.0,) * 3
    must = _verdict(_quat_verdict(q), _all_finite(*p), _all_finite(*used_v), _all_finite(*used_a),
                    v is None or math.isfinite(yr))
    out = _converted_or_rejected(C.trajectory_setpoint_from_msg, _traj_msg(stamp, p, q, v, a, yr), must)
    if out is not None:
        assert _finite_array(out.pos_ned, out.vel_ned, out.acc_ned) and _all_finite(out.t, out.yaw_rad, out.yaw_rate_rad_s)
        assert -math.pi - 1e-12 <= out.yaw_rad <= math.pi + 1e-12


@_settings(100)
@given(stamp=stamps, q=any_quat, f=st.one_of(st.none(), vec3), v=st.one_of(st.none(), vec3), p=vec3)
def test_attitude_setpoint_converter_finite_or_rejected(stamp, q, f, v, p):
    must = _verdict(_quat_verdict(q), f is not None and _all_finite(*f), v is None or _all_finite(*v))
    out = _converted_or_rejected(C.attitude_setpoint_from_msg, _traj_msg(stamp, p, q, v, f), must)
    if out is not None:
        assert _stamp_ok(out.t) and _is_rotation(out.R_des) and _finite_array(out.f_des_over_m_ned)
        assert out.vel_ned is None or _finite_array(out.vel_ned)


@_settings(100)
@given(stamp=stamps, f=vec3, tq=vec3)
def test_wrench_converter_finite_or_rejected(stamp, f, tq):
    out = _converted_or_rejected(C.wrench_from_msg, _wrench_msg(stamp, f, tq), not (_all_finite(*f) and _all_finite(*tq)))
    if out is not None:
        assert _all_finite(out[0], out[1]) and _finite_array(out[2])


@pytest.mark.filterwarnings("ignore:Gimbal lock detected")
@_settings(100)
@given(which=st.integers(0, 3), n_points=st.integers(0, 2), n_tf=st.integers(0, 2), q=unit_quat)
def test_setpoint_converters_refuse_a_malformed_trajectory_with_nonfinite_message(which, n_points, n_tf, q):
    """Missing points / transforms / accelerations: NonFiniteMessage, never IndexError."""
    m = MultiDOFJointTrajectory()
    pts = []
    for _ in range(n_points):
        pt = MultiDOFJointTrajectoryPoint()
        tfs = []
        for _ in range(n_tf):
            tf = Transform()
            _set4(tf.rotation, q)
            tfs.append(tf)
        pt.transforms = tfs
        pts.append(pt)
    m.points = pts
    convert = (C.trajectory_setpoint_from_msg, C.attitude_setpoint_from_msg,
               adapters.trajectory_setpoint_args, adapters.attitude_setpoint_args)[which]
    try:
        convert(m)
    except C.NonFiniteMessage:
        return
    # only a trajectory setpoint may omit velocities/accelerations
    assert which in (0, 2) and n_points >= 1 and n_tf >= 1


@_settings(100)
@given(conv=st.sampled_from(FR.CONVENTIONS), p=st.tuples(finite_f64, finite_f64, finite_f64), q=unit_quat)
def test_frame_conversions_keep_finite_finite_and_unit_unit(conv, p, q):
    pn = FR.position_to_ned(p, conv)
    assert _finite_array(pn) and np.array_equal(np.abs(np.sort(np.abs(pn))), np.sort(np.abs(np.asarray(p))))
    assert np.array_equal(FR.position_from_ned(pn, conv), np.asarray(p, dtype=float))
    qn = FR.quat_to_ned_frd(np.asarray(q), conv)
    assert _finite_array(qn) and abs(np.linalg.norm(qn) - 1.0) < 1e-9
    assert np.allclose(np.abs(FR.quat_from_ned_frd(qn, conv) @ np.asarray(q)), 1.0, atol=1e-9)
    t, pos, quat = adapters.mocap_pose_ned(0.0, np.asarray(p), np.asarray(q), conv)
    assert _finite_array(pos, quat)


# =========================================================================== 2. loops through their messages

REL_STAMP = st.one_of(st.floats(-0.02, 0.02), st.sampled_from([0.0, -1e-9, 0.45, 0.55, 0.6, 60.0, -60.0, -1e6, 1e6,
                                                               3e8, -3e8]))


def _stamp_of(t: float) -> tuple[int, int]:
    """(sec, nanosec) of time t, within the message's int32 sec (clamped, as a message must be)."""
    sec = math.floor(t)
    ns = int(round((t - sec) * 1e9))
    if ns >= 1_000_000_000:
        sec, ns = sec + 1, ns - 1_000_000_000
    return min(max(sec, INT32[0]), INT32[1]), ns


def _msg_t(stamp) -> float:
    return stamp[0] + stamp[1] * 1e-9


def _not_ok_while_rejecting(loop, t_loop, level, text):
    if loop.rejections.total and loop.rejections.active(t_loop):
        assert level != "ok", f"rejecting ({loop.rejections.last}) but status ok: {text}"


def _check_counts(rej):
    assert sum(rej.counts.values()) == rej.total


# ----- attitude loop: /morpho/imu, /morpho/attitude/setpoint, /morpho/fold/state -> /morpho/wrench/setpoint

imu_event = st.tuples(st.just("imu"), REL_STAMP, any_quat, st.one_of(vec3, st.tuples(*[st.floats(-40, 40)] * 3)),
                      st.one_of(vec3, st.tuples(*[st.floats(-200, 200)] * 3)))
sp_event = st.tuples(st.just("sp"), REL_STAMP, any_quat, st.one_of(vec3, st.tuples(*[st.floats(-30, 30)] * 3)),
                     st.one_of(st.none(), vec3, st.tuples(*[st.floats(-30, 30)] * 3)))
fold_event = st.tuples(st.just("fold"), REL_STAMP, any_f64, st.just(None), st.just(None))
raw_stamp_event = st.tuples(st.just("raw"), stamps, st.sampled_from(["imu", "sp"]), st.just(None), st.just(None))
attitude_events = st.lists(st.one_of(imu_event, imu_event, sp_event, sp_event, fold_event, raw_stamp_event),
                           min_size=1, max_size=30)


def _check_wrench_out(t, cmd, loop):
    msg = adapters.wrench_msg(t, cmd)                       # what the node publishes
    _, thrust, torque = C.wrench_from_msg(msg)              # what the bridge reads
    assert _all_finite(thrust) and _finite_array(torque)
    assert 0.0 <= thrust <= WRENCH_MAX[0] + 1e-9, thrust
    assert np.all(np.abs(torque) <= WRENCH_MAX[1:] + 1e-9), (torque, WRENCH_MAX[1:])
    if cmd.failsafe:
        # the safe descent: at most 1.3 x the weight upward, within 10 deg of level
        assert thrust <= 1.3 * V.weight_n / math.cos(math.radians(10.0)) + 1e-6 or loop.ctrl.mode == "allocation"
        level, text, _ = loop.status(t)
        assert level == "error", text


class _StampJumpModel:
    """The trigger stamp rule, written from its spec (loops.StampJump's docstring), not imported:
    a stamp more than FUTURE_STAMP_MAX_S after the newest accepted one is refused unless it
    comes within FUTURE_STAMP_MAX_S after the refused one just before it."""

    def __init__(self):
        self.pending = None

    def accepts(self, t, newest):
        if newest is None or t - newest <= PL.FUTURE_STAMP_MAX_S:
            self.pending = None
            return True
        ok = self.pending is not None and 0.0 < t - self.pending <= PL.FUTURE_STAMP_MAX_S
        self.pending = None if ok else t
        return ok


@pytest.mark.parametrize("mode", CONTROLLERS)
@_settings(60)
@given(events=attitude_events)
def test_attitude_node_path_any_messages_bounded_wrench_every_rejection_counted(mode, events):
    loop = build_attitude_loop(V, {**defaults(attitude_specs(V)), "controller": mode})
    clock = 1000.0
    imu_t = None                         # the loop's time: the newest accepted IMU stamp
    jump = _StampJumpModel()
    for kind, rel, a, b, c in events:
        clock += 0.004
        if kind == "raw":                # a stamp from anywhere in the int32 range
            stamp, kind = rel, a
            a, b, c = (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, -V.gravity_mps2)
            if kind == "sp":
                b, c = (0.0, 0.0, -V.gravity_mps2), None
        else:
            stamp = _stamp_of(clock + rel)
        before = loop.rejections.total
        if kind == "imu":
            try:
                args = adapters.imu_args(_imu_msg(stamp, a, b, c))
            except C.NonFiniteMessage:
                assert _verdict(_quat_verdict(a), _all_finite(*b), _all_finite(*c)) is not False or _stamp_refused(stamp)
                continue
            t, q, w, acc = args
            plausible = (abs(np.linalg.norm(q) - 1.0) <= PL.QUAT_NORM_TOL and np.all(np.abs(w) <= PL.GYRO_MAX_RAD_S)
                         and np.all(np.abs(acc) <= PL.ACCEL_MAX_MPS2))
            plausible = plausible and jump.accepts(t, imu_t)
            cmd = loop.on_imu(*args)
            assert loop.rejections.total == before + (0 if plausible else 1), (w, acc, loop.rejections.last)
            if plausible:
                imu_t = t
            if cmd is not None:
                assert plausible
                _check_wrench_out(t, cmd, loop)
            elif plausible:
                level, text, _ = loop.status(t)
                assert level != "ok", f"no wrench for an accepted IMU sample, status ok: {text}"
        elif kind == "sp":
            try:
                t, R, f, vel = adapters.attitude_setpoint_args(_traj_msg(stamp, (0.0, 0.0, 0.0), a, c, b))
            except C.NonFiniteMessage:
                continue
            ahead = imu_t is not None and t - imu_t > PL.FUTURE_STAMP_MAX_S
            clearly_ok = (not ahead and PL.norm3(f) <= FORCE_MAX_MPS2 * (1 - 1e-9)
                          and (vel is None or PL.norm3(vel) <= PL.speed_max_mps(V) * (1 - 1e-9)))
            clearly_bad = ahead or PL.norm3(f) > FORCE_MAX_MPS2 * (1 + 1e-9) or (
                vel is not None and PL.norm3(vel) > PL.speed_max_mps(V) * (1 + 1e-9))
            loop.on_setpoint(t, R, f, vel)
            if clearly_ok:
                assert loop.rejections.total == before, loop.rejections.last
            if clearly_bad:
                assert loop.rejections.total == before + 1
        else:
            m = JointState()
            _stamp(m.header.stamp, stamp)
            m.name, m.position = [FOLD_JOINT], [float(a)]
            try:
                (alpha,) = adapters.fold_args(m)
            except C.NonFiniteMessage:
                assert not math.isfinite(a) or _stamp_refused(stamp)
                continue
            loop.on_fold(alpha)
            lo, hi = V.fold.alpha_min_rad - math.radians(10), V.fold.alpha_max_rad + math.radians(10)
            assert loop.rejections.total == before + (0 if lo <= alpha <= hi else 1)
        assert loop.rejections.total - before in (0, 1)
        level, text, _ = loop.status(clock)
        _not_ok_while_rejecting(loop, loop.imu[0] if loop.imu else None, level, text)
    _check_counts(loop.rejections)
    assert _finite_array(loop.vspeed.vel_ned, loop.vspeed.bias_mps2, loop.ctrl.e_int)


# ----- position loop: /morpho/odometry, /morpho/trajectory/setpoint -> /morpho/attitude/setpoint

odom_event = st.tuples(st.just("odom"), REL_STAMP, st.one_of(st.tuples(*[st.floats(-20, 20)] * 3), vec3), any_quat,
                       st.one_of(st.tuples(*[st.floats(-10, 10)] * 3), vec3))
traj_event = st.tuples(st.just("traj"), REL_STAMP, st.one_of(st.tuples(*[st.floats(-20, 20)] * 3), vec3), any_quat,
                       st.tuples(st.one_of(st.none(), st.tuples(*[st.floats(-10, 10)] * 3), vec3),
                                 st.one_of(st.none(), st.tuples(*[st.floats(-30, 30)] * 3), vec3), any_f64))
armed_event = st.tuples(st.just("armed"), st.just(0.0), st.booleans(), st.just(None), st.just(None))
position_events = st.lists(st.one_of(odom_event, odom_event, traj_event, traj_event, armed_event),
                           min_size=1, max_size=30)


@_settings(80)
@given(events=position_events)
def test_position_node_path_any_messages_attitude_setpoint_the_attitude_loop_accepts(events):
    loop = build_position_loop(V, defaults(position_specs(V)))
    downstream = build_attitude_loop(V, defaults(attitude_specs(V)))      # the next node's checks
    speed_max = PL.speed_max_mps(V)
    clock = 500.0
    jump = _StampJumpModel()
    for kind, rel, a, b, c in events:
        clock += 0.01
        stamp = _stamp_of(clock + rel)
        before = loop.rejections.total
        if kind == "armed":
            loop.on_armed(a)
            continue
        if kind == "odom":
            try:
                args = adapters.odometry_args(_odom_msg(stamp, a, b, c, (0.0, 0.0, 0.0)))
            except C.NonFiniteMessage:
                continue
            t, pos, vel, q = args
            plausible = (PL.max_abs3(pos) <= PL.POSITION_MAX_M and PL.norm3(vel) <= speed_max
                         and abs(np.linalg.norm(q) - 1.0) <= PL.QUAT_NORM_TOL)
            plausible = plausible and jump.accepts(t, loop.odom[0] if loop.odom else None)
            cmd = loop.on_odometry(*args)
            assert loop.rejections.total == before + (0 if plausible else 1)
            if cmd is None:
                if plausible:
                    level, text, _ = loop.status(t)
                    assert level != "ok", text
                continue
            assert plausible
            out = adapters.attitude_setpoint_msg(t, cmd)                    # published
            t2, R, f, v = adapters.attitude_setpoint_args(out)             # read by attitude_controller
            assert t2 == pytest.approx(t, abs=1e-6) and _is_rotation(R) and _finite_array(f, v)
            assert PL.norm3(f) <= FORCE_MAX_MPS2 + 1e-9, f
            n = downstream.rejections.total
            downstream.on_setpoint(t2, R, f, v)
            assert downstream.rejections.total == n, f"attitude_controller refuses it: {downstream.rejections.last}"
        else:
            v, acc, yr = c
            try:
                t, tg = adapters.trajectory_setpoint_args(_traj_msg(stamp, a, b, v, acc, yr))
            except C.NonFiniteMessage:
                continue
            plausible = (PL.max_abs3(tg.pos_ned) <= PL.POSITION_MAX_M and PL.norm3(tg.vel_ned) <= speed_max
                         and PL.norm3(tg.acc_ned) <= PL.trajectory_accel_max_mps2(V) and abs(tg.yaw_rad) <= PL.YAW_MAX_RAD)
            loop.on_setpoint(t, tg)
            assert loop.rejections.total == before + (0 if plausible else 1)
        level, text, _ = loop.status(clock)
        _not_ok_while_rejecting(loop, loop.odom[0] if loop.odom else None, level, text)
    _check_counts(loop.rejections)
    assert _finite_array(loop.ctrl.e_int)


# ----- estimator: /mocap/pose (+ fold state) -> /morpho/odometry

pose_event = st.tuples(st.just("pose"), REL_STAMP,
                       st.one_of(st.tuples(*[st.floats(-3, 3)] * 3), st.tuples(*[st.floats(-3, 3)] * 3), vec3),
                       st.one_of(st.just((0.0, 0.0, 0.0, 1.0)), any_quat), st.booleans())
raw_pose_event = st.tuples(st.just("raw"), stamps, st.just((0.0, 0.0, 1.0)), st.just((0.0, 0.0, 0.0, 1.0)),
                           st.booleans())
est_fold_event = st.tuples(st.just("fold"), st.just(0.0), any_f64, st.just(None), st.just(False))
estimator_events = st.lists(st.one_of(pose_event, pose_event, pose_event, raw_pose_event, est_fold_event),
                            min_size=1, max_size=40)


def _check_odometry_out(e, now, loop):
    out = adapters.odometry_msg(e)                          # published
    o = C.odometry_from_msg(out)                            # read by position_controller / the bridge
    assert _finite_array(o.pos_ned, o.vel_ned, o.quat_xyzw, o.omega_frd)
    assert PL.max_abs3(o.pos_ned) <= PL.POSITION_MAX_M + 1e-6, o.pos_ned
    assert PL.norm3(o.vel_ned) <= loop.est.params.max_speed_mps + 1e-6, o.vel_ned
    if now is not None:
        assert e.t <= now + PL.FUTURE_STAMP_MAX_S + 1e-9


@pytest.mark.parametrize("convention", FR.CONVENTIONS)
@_settings(50)
@given(events=estimator_events)
def test_estimator_node_path_any_poses_plausible_odometry_every_sample_counted(convention, events):
    loop = EstimatorLoop(EstimatorParams())
    now = 200.0
    n = 0
    for kind, rel, p, q, no_clock in events:
        now += 1 / 120
        if kind == "fold":
            m = JointState()
            m.name, m.position = [FOLD_JOINT], [float(p)]
            try:
                args = adapters.fold_args(m)
            except C.NonFiniteMessage:
                continue
            loop.on_fold_state(*args)          # the node catches nothing else: this must not raise
            continue
        stamp = rel if kind == "raw" else _stamp_of(now + rel)
        n += 1
        try:
            t, pos, quat = adapters.mocap_pose_args(_pose_msg(stamp, p, q), convention)
        except C.NonFiniteMessage:
            loop.on_non_finite()                     # what the node does
            continue
        clock = None if no_clock else now
        e, why = loop.on_pose(clock, t, pos, quat)
        if e is not None:
            assert why == ""
            _check_odometry_out(e, clock, loop)
        pred, _ = loop.on_watchdog(now)
        if pred is not None:
            _check_odometry_out(pred, now, loop)
        level, text, _ = loop.status(now)
        _not_ok_while_rejecting(loop, loop.est.t, level, text)
    c = loop.est.counts
    assert sum(v for k, v in c.items() if k != "reinit") == n, c      # every pose accepted or refused once
    _check_counts(loop.rejections)



FOLD_STATE_RANGE = (V.fold.alpha_min_rad - math.radians(10.0), V.fold.alpha_max_rad + math.radians(10.0))


@_settings(60)
@given(alpha=st.one_of(st.floats(-1e308, 1e308), st.sampled_from([1e308, -5.0, 100.0, 2 * math.pi])))
@example(alpha=1e308)
def test_estimator_refuses_and_counts_a_fold_state_outside_the_fold_range(alpha):
    loop = EstimatorLoop(EstimatorParams())
    m = JointState()
    m.name, m.position = [FOLD_JOINT], [float(alpha)]
    before, total = loop.est.alpha_rad, loop.rejections.total
    loop.on_fold_state(*adapters.fold_args(m))
    if FOLD_STATE_RANGE[0] <= alpha <= FOLD_STATE_RANGE[1]:
        assert loop.est.alpha_rad == alpha and loop.rejections.total == total
    else:
        assert loop.est.alpha_rad == before, f"fold state {alpha!r} rad adopted by the estimator"
        assert loop.rejections.total == total + 1, "fold state outside the fold range not counted"


# ----- the stamps the loops answer with

@_settings(100)
@given(stamp=stamps)
@example(stamp=(INT32[1], 999_999_999))
@example(stamp=(INT32[1], UINT32[1]))
def test_an_accepted_input_stamp_is_the_output_stamp_on_the_wire(stamp):
    """Each loop answers a sample with its own stamp (wrench for an IMU sample, attitude
    setpoint for odometry, odometry for a pose): an input stamp the converter accepts comes
    back out on the wire as the same instant (1 us), or the converter refuses it."""
    from rclpy.serialization import deserialize_message, serialize_message

    try:
        t = C.imu_from_msg(_imu_msg(stamp, (0.0, 0.0, 0.0, 1.0), (0.0,) * 3, (0.0,) * 3))[0]
    except C.NonFiniteMessage:
        return
    wire = deserialize_message(serialize_message(C.wrench_to_msg(t, 1.0, np.zeros(3))), WrenchStamped)
    assert C.stamp_to_sec(wire.header.stamp) == pytest.approx(t, abs=1e-6), (stamp, wire.header.stamp)


@_settings(100)
@given(stamp=st.tuples(st.integers(INT32[0], INT32[1] - 1), st.integers(0, 999_999_999)))
def test_a_normalised_stamp_before_2038_is_the_output_stamp_on_the_wire(stamp):
    """The same over the stamps a clock gives (sec < 2^31 - 1, nanosec < 1e9): passes today."""
    from rclpy.serialization import deserialize_message, serialize_message

    t = C.imu_from_msg(_imu_msg(stamp, (0.0, 0.0, 0.0, 1.0), (0.0,) * 3, (0.0,) * 3))[0]
    for msg, cls in ((C.wrench_to_msg(t, 1.0, np.zeros(3)), WrenchStamped),
                     (C.pose_to_msg(t, np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), "map"), PoseStamped)):
        wire = deserialize_message(serialize_message(msg), cls)
        assert C.stamp_to_sec(wire.header.stamp) == pytest.approx(t, abs=1e-6)


# =========================================================================== 3. the bridge's MAVLink decode path

from pymavlink.dialects.v20 import common as mav  # noqa: E402

from morpho_mavlink_bridge import core as BC  # noqa: E402
from morpho_mavlink_bridge import protocol as MP  # noqa: E402
from morpho_mavlink_bridge.param_sync import param_range  # noqa: E402
from morpho_model.px4_airframe import ca_rotor_params  # noqa: E402

MAV_CLASSES = {c.msgname: c for c in mav.mavlink_map.values()}
FUZZ_TYPES = ["HIGHRES_IMU", "ATTITUDE_QUATERNION", "BATTERY_STATUS", "PARAM_VALUE", "AUTOPILOT_VERSION",
              "HEARTBEAT", "COMMAND_ACK", "STATUSTEXT", "SERVO_OUTPUT_RAW"]
REAL32, INT32_T = mav.MAV_PARAM_TYPE_REAL32, mav.MAV_PARAM_TYPE_INT32
PX4_PARAMS = {"MC_ROLLRATE_K": 1.0, "MC_PITCHRATE_K": 1.0, "COM_PREARM_MODE": 2.0,
              **{k: float(v) for k, v in ca_rotor_params(0.0, V).items()}}
#: what a float field of a MAVLink frame can carry: any float32, NaN, +-inf
f32_wire = st.one_of(st.floats(width=32, allow_nan=True, allow_infinity=True),
                     st.sampled_from([0.0, -0.0, 1.0, -1.0, 3.4028234663852886e38, -3.4028234663852886e38, 1e30,
                                      1e-45, NAN, INF, -INF, 7.0, 100.0, 4000.0]),
                     st.floats(-50.0, 50.0, width=32))


def _sw_version(major, minor, patch, fw_type=mav.FIRMWARE_VERSION_TYPE_OFFICIAL):
    return (major << 24) | (minor << 16) | (patch << 8) | fw_type


def _int_range(ftype: str) -> tuple[int, int]:
    bits = int("".join(ch for ch in ftype if ch.isdigit()) or 8)
    return (0, 2 ** bits - 1) if ftype.startswith("u") else (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1)


def _field_strategy(cls, name):
    ftype = cls.fieldtypes[cls.fieldnames.index(name)]
    n = cls.array_lengths[cls.ordered_fieldnames.index(name)]
    if ftype == "char":
        return st.text(st.characters(min_codepoint=32, max_codepoint=126), max_size=max(n, 1)).map(str.encode)
    one = f32_wire if ftype in ("float", "double") else st.one_of(st.integers(*_int_range(ftype)),
                                                                     st.sampled_from(list(_int_range(ftype)) + [0, 1]))
    return st.lists(one, min_size=n, max_size=n) if n else one


def _base_fields(name: str, t_ms: int) -> dict:
    """A plausible message of each type, as PX4 sends it (then fields are overwritten)."""
    return {
        "HIGHRES_IMU": dict(time_usec=t_ms * 1000, xacc=0.0, yacc=0.0, zacc=-9.81, xgyro=0.01, ygyro=-0.02,
                            zgyro=0.0, temperature=30.0, abs_pressure=1013.0),
        "ATTITUDE_QUATERNION": dict(time_boot_ms=t_ms, q1=1.0, q2=0.0, q3=0.0, q4=0.0, rollspeed=0.0,
                                    pitchspeed=0.0, yawspeed=0.0, repr_offset_q=[0.0] * 4),
        "BATTERY_STATUS": dict(voltages=[4000] * 4 + [65535] * 6, current_battery=1200, current_consumed=300,
                               battery_remaining=80, temperature=2500, voltages_ext=[0] * 4),
        "PARAM_VALUE": dict(param_id=b"MC_ROLLRATE_K", param_value=1.0, param_type=REAL32, param_count=20),
        "AUTOPILOT_VERSION": dict(flight_sw_version=_sw_version(1, 15, 4), capabilities=0xFFFF),
        "HEARTBEAT": dict(type=2, autopilot=12, base_mode=1, custom_mode=MP.encode_custom_mode(4, 3),
                          system_status=3, mavlink_version=3),
        "COMMAND_ACK": dict(command=MP.MAV_CMD_COMPONENT_ARM_DISARM, result=0, target_system=255),
        "STATUSTEXT": dict(severity=6, text=b"[cmd] fuzz"),
        "SERVO_OUTPUT_RAW": dict(time_usec=t_ms * 1000, port=0, **{f"servo{i}_raw": 1500 for i in range(1, 17)}),
    }[name]


def _build(cls, fields: dict):
    args = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
        n = cls.array_lengths[cls.ordered_fieldnames.index(name)]
        default = b"" if ftype == "char" else ([0] * n if n else 0)
        args.append(fields.get(name, default))
    return cls(*args)


@st.composite
def hostile_message(draw, t_ms: int = 0):
    """(type, srcSystem, srcComponent, message): a plausible PX4 message of a fuzzed type with
    some fields overwritten by anything its wire type allows, or every field random."""
    name = draw(st.sampled_from(FUZZ_TYPES), label="type")
    cls = MAV_CLASSES[name]
    fields = dict(_base_fields(name, t_ms))
    if name == "PARAM_VALUE":
        fields["param_id"] = draw(st.sampled_from(sorted(PX4_PARAMS) + ["SYS_AUTOSTART", ""]), label="param").encode()
        fields["param_type"] = INT32_T if fields["param_id"] == b"CA_ROTOR_COUNT" else REAL32
    if draw(st.booleans(), label="all random"):
        keys = list(cls.fieldnames)
    else:
        keys = draw(st.lists(st.sampled_from(cls.fieldnames), min_size=1, max_size=4, unique=True), label="fields")
    for k in keys:
        fields[k] = draw(_field_strategy(cls, k), label=k)
    src = draw(st.sampled_from([(1, 1)] * 6 + [(1, 0), (2, 1), (255, 190)]), label="source")
    return name, src, _build(cls, fields)


class HostilePx4:
    """A PX4 over bytes (fake clock) whose parameter table, version and telemetry the test
    chooses: it answers PARAM_REQUEST_READ / PARAM_SET with its table (a set value is taken
    and echoed, or answered with ``set_echo`` when that is given), AUTOPILOT_VERSION with its
    version, commands with ACCEPTED, and streams a level attitude and IMU."""

    def __init__(self, core, params: dict, version: int, set_echo=None):
        self.core, self.params, self.version, self.set_echo = core, dict(params), version, set_echo
        self.enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        self.dec = mav.MAVLink(None)
        self.dec.robust_parsing = True
        self.t = 0.0
        self.armed = False
        self.sets: list[tuple[str, float, int]] = []        # every PARAM_SET received (name, value, type)
        self.events: list[tuple] = []

    def to_core(self, msg, src=(1, 1)):
        """``msg`` packed as PX4 (or ``src``) would and parsed as the bridge node parses it."""
        enc = self.enc if src == (1, 1) else mav.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
        parser = mav.MAVLink(None)
        parser.robust_parsing = True
        out = []
        for m in parser.parse_buffer(msg.pack(enc)) or []:
            evs = self.core.on_mavlink(self.t, m)
            out += evs
        self.events += out
        return out

    def _value(self, name):
        v = self.params[name]
        if name == "CA_ROTOR_COUNT" and math.isfinite(v) and abs(v) < 2 ** 31:
            return struct.unpack("<f", struct.pack("<i", int(v)))[0], INT32_T
        return v, REAL32

    def deliver(self, msgs):
        for msg in msgs:
            for m in self.dec.parse_buffer(msg.pack(self.core.enc)) or []:
                self._handle(m)

    def _handle(self, m):
        kind = m.get_type()
        if kind == "COMMAND_LONG":
            self.to_core(self.enc.command_ack_encode(m.command, 0, 0, 0, 1, 191))
            if m.command == MP.MAV_CMD_REQUEST_MESSAGE and self.version is not None:
                self.to_core(self.enc.autopilot_version_encode(0xFFFF, self.version, 0, 0, 0, [0] * 8, [0] * 8,
                                                               [0] * 8, 0, 0, 0, [0] * 18))
            if m.command == MP.MAV_CMD_COMPONENT_ARM_DISARM:
                self.armed = m.param1 == 1.0
        elif kind in ("PARAM_REQUEST_READ", "PARAM_SET"):
            name = m.param_id
            if kind == "PARAM_SET":
                v = m.param_value
                if m.param_type == INT32_T:
                    v = float(struct.unpack("<i", struct.pack("<f", v))[0])
                self.sets.append((name, v, m.param_type))
                if name in self.params:
                    self.params[name] = v if self.set_echo is None else self.set_echo
            if name in self.params:
                value, ptype = self._value(name)
                self.to_core(self.enc.param_value_encode(name.encode(), value, ptype, len(self.params), 0))

    def step(self, dt: float, k: int):
        self.t = round(self.t + dt, 9)
        if k % 50 == 0:
            base = 1 | (128 if self.armed else 0)
            self.to_core(self.enc.heartbeat_encode(2, 12, base, MP.encode_custom_mode(6 if self.armed else 4,
                                                                                       0 if self.armed else 3), 3))
        ms = int(self.t * 1000)
        self.to_core(self.enc.attitude_quaternion_encode(ms, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, [0.0] * 4))
        self.to_core(self.enc.highres_imu_encode(ms * 1000, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0, 0, 0, 0, 1013, 0, 0,
                                                 30.0, 0x3F, 0))
        self.deliver(self.core.on_attitude_setpoint(self.t, self.t, np.eye(3), np.array([0.0, 0.0, -9.81])) or [])
        self.deliver(self.core.tick(self.t))
        self.deliver(self.core.fold_tick(self.t)[0])          # the node's fold timer


px4_value = st.one_of(st.none(), st.none(), st.none(),               # None: the true value
                      st.sampled_from([NAN, INF, -INF, 1e30, -1e30, 3.4e38, 0.0, -1.0, 6.0, 101.0, 0.005]),
                      st.floats(-200.0, 200.0, width=32))
versions = st.one_of(st.sampled_from([_sw_version(1, 15, 4), _sw_version(1, 14, 3), _sw_version(1, 13, 3),
                                      _sw_version(0, 0, 0), _sw_version(255, 255, 255), _sw_version(1, 15, 4, 7)]),
                     st.integers(*UINT32), st.none())


def _bad_param(name: str, value: float) -> str | None:
    """Why a PARAM_SET value (or a backed-up original) is not one PX4 can hold (PX4's ranges)."""
    if not math.isfinite(value):
        return "not finite"
    r = param_range(name)
    if r is not None and not r[0] <= value <= r[1]:
        return f"outside {r[0]}..{r[1]}"
    return None


def _check_bridge_events(events, core):
    for kind, payload in events:
        if kind == "imu":
            q, gyro, acc, stamp = payload
            assert _finite_array(q, gyro, acc) and math.isfinite(stamp), payload
            assert abs(np.linalg.norm(q) - 1.0) < 1e-6
            assert np.all(np.abs(gyro) <= BC.GYRO_MAX_RAD_S) and np.all(np.abs(acc) <= BC.ACCEL_MAX_MPS2), payload
        else:
            assert kind == "battery", kind
            b = payload
            for key in ("voltage", "current", "charge", "consumed_ah", "percentage", "temperature"):
                assert not math.isinf(b[key]), (key, b)         # NaN: 'unknown' (BatteryState's convention)
            assert math.isnan(b["voltage"]) or 0.0 <= b["voltage"] <= BC.BATTERY_VOLTAGE_MAX_V, b
            assert math.isnan(b["percentage"]) or 0.0 <= b["percentage"] <= BC.BATTERY_REMAINING_MAX, b
            assert all(math.isfinite(c) for c in b["cell_voltage"]), b


def _counted(core) -> int:
    c = core.counts
    return (c["bad_mavlink"] + c["implausible_mavlink"] + c["ignored_mavlink"] + c["rejected_params"]
            + c["ignored_versions"] + c["fold_output_unusable"])


@_settings(30)
@given(data=st.data())
def test_bridge_any_px4_any_telemetry_nothing_implausible_published_or_written(data):
    mode = data.draw(st.sampled_from(["rates_scheduled", "auto"]), label="setpoint_mode")
    core = BC.BridgeCore(BC.BridgeConfig(setpoint_mode=mode), V, 0.0)
    table = {k: (v if (x := data.draw(px4_value, label=k)) is None else float(x)) for k, v in PX4_PARAMS.items()}
    px4 = HostilePx4(core, table, data.draw(versions, label="version"),
                     data.draw(st.one_of(st.none(), st.none(), px4_value.filter(lambda x: x is not None)),
                               label="set echo"))
    steps = 200
    injections = data.draw(st.lists(st.tuples(st.integers(0, steps - 1), hostile_message()), max_size=25),
                           label="injected")
    at = {}
    for k, msg in injections:
        at.setdefault(k, []).append(msg)
    arm_at = data.draw(st.one_of(st.none(), st.integers(20, steps - 1)), label="arm at")
    fold = data.draw(st.lists(st.tuples(st.integers(0, steps - 1), st.one_of(st.floats(-0.5, 2.0), any_f64)),
                              max_size=3), label="fold setpoints")
    fold_at = dict(fold)
    mode_decided = core.mode
    for k in range(steps):
        if k in fold_at:
            core.on_fold_setpoint(px4.t, fold_at[k])
        px4.step(0.01, k)
        if arm_at == k:
            core.request("arm", px4.t)
        for name, src, msg in at.get(k, []):
            before, ev_before, wanted = _counted(core), len(px4.events), core._version_wanted
            att = core.att_fc
            imu_expected = att is not None and px4.t - att[0] <= core.cfg.attitude_max_age_s
            evs = px4.to_core(msg, src)
            counted = _counted(core) - before
            assert counted >= 0
            if src != (1, 1) and name != "HEARTBEAT":
                assert counted == 1 and not evs, (name, src)            # another system's: ignored, counted
            elif name == "HIGHRES_IMU" and imu_expected:
                assert (len(evs) == 1) != (counted == 1), (msg, evs, counted)   # published xor counted
            elif name == "BATTERY_STATUS":
                assert (len(evs) == 1) != (counted == 1), (msg, evs, counted)
            elif name == "ATTITUDE_QUATERNION":
                assert (core.att_fc is not att and core.att_fc[0] == px4.t) != (counted == 1), msg
            elif name == "SERVO_OUTPUT_RAW" and int(msg.port) == core.cfg.fold_output_port:
                assert core.fold_output is not None and core.fold_output[0] == px4.t or counted == 1, msg
            elif name == "AUTOPILOT_VERSION" and not wanted:
                assert counted == 1 and core.mode == mode_decided, (msg, core.mode, mode_decided)
            elif name == "PARAM_VALUE":
                pname = msg.param_id
                tracked = pname == "COM_PREARM_MODE" or (core.sync is not None and pname in core.sync.params)
                from morpho_mavlink_bridge.param_sync import decode_value, implausible
                if tracked and implausible(pname, decode_value(msg.param_value, msg.param_type)) is not None:
                    assert counted >= 1, msg
            assert len(px4.events) - ev_before == len(evs)
        _check_bridge_events(px4.events, core)
        px4.events.clear()
        if core.fatal:                  # the node exits 2 with this line (a PX4 the mode cannot fly)
            assert core.status(px4.t)[0] == "error"
            break
        if mode_decided is None and core.mode is not None:
            mode_decided = core.mode
        assert core.mode == mode_decided, f"the setpoint mode changed from {mode_decided} to {core.mode}"
        _check_bridge_events(px4.events, core)
        px4.events.clear()
    px4.deliver(core.restore_now(px4.t))
    for name, value, _ in px4.sets:
        why = _bad_param(name, value)
        assert why is None, f"PARAM_SET {name} = {value!r}: {why}"
    backup = core.backup()
    for name, value in (backup or {}).items():
        assert _bad_param(name, value) is None, f"backup {name} = {value!r}"
    level, text, values = core.status(px4.t)
    assert level in ("ok", "warn", "error", "stale") and isinstance(text, str), (level, text)
    assert values["rejected_params"] == core.counts["rejected_params"]       # the count is on /diagnostics


implausible_telemetry = st.one_of(
    st.tuples(st.just("HIGHRES_IMU"), st.sampled_from(["xgyro", "ygyro", "zgyro", "xacc", "yacc", "zacc"]),
              st.sampled_from([3.4028234663852886e38, -3.4028234663852886e38, 1e30, 500.0, -1000.0])),
    st.tuples(st.just("BATTERY_STATUS"), st.sampled_from(["battery_remaining"]), st.integers(101, 127)),
    st.tuples(st.just("PARAM_VALUE"), st.sampled_from(["MC_ROLLRATE_K", "MC_PITCHRATE_K", "CA_ROTOR0_PX"]),
              st.sampled_from([NAN, INF, 1e30, 0.0, -500.0])))


@_settings(20)
@given(bad=st.lists(implausible_telemetry, min_size=1, max_size=5))
@example(bad=[("HIGHRES_IMU", "xgyro", 3.4028234663852886e38)])
def test_bridge_status_is_not_ok_while_it_refuses_px4_input(bad):
    core = BC.BridgeCore(BC.BridgeConfig(setpoint_mode="rates_scheduled"), V, 0.0)
    px4 = HostilePx4(core, PX4_PARAMS, _sw_version(1, 15, 4))
    for k in range(120):                       # link up, streaming, PX4's true parameters read
        px4.step(0.01, k)
    assert core.status(px4.t)[0] == "ok"
    before = _counted(core)
    for name, field, value in bad:
        fields = dict(_base_fields(name, int(px4.t * 1000)))
        if name == "PARAM_VALUE":
            fields.update(param_id=field.encode(), param_value=value)
        else:
            fields[field] = value
        px4.to_core(_build(MAV_CLASSES[name], fields))
    assert _counted(core) - before == len(bad)
    level, text, _ = core.status(px4.t)
    assert level != "ok", f"{len(bad)} PX4 messages refused just now, status {level}: {text}"


# =========================================================================== 4. file loaders


def _loaders():
    from morpho_sim.campaign import load_campaign_config
    from morpho_sim.faults import load_fault_file
    from morpho_trajectory.mission import load_mission
    from morpho_trajectory.world import load_world

    return {
        "vehicle": (CFG / "vehicles" / "morphocopter_4_2.yaml", load_vehicle),
        "mission": (CFG / "missions" / "gap_course.yaml", load_mission),
        "world": (CFG / "worlds" / "gap_course.yaml", load_world),
        "faults": (CFG / "faults" / "wind_gust.yaml", load_fault_file),
        "campaign": (CFG / "campaign" / "default.yaml", load_campaign_config),
    }


LOADERS = _loaders()
SHIPPED = {k: yaml.safe_load(src.read_text()) for k, (src, _) in LOADERS.items()}


def _keys(node, out):
    if isinstance(node, dict):
        for k, v in node.items():
            out.add(k)
            _keys(v, out)
    elif isinstance(node, list):
        for v in node:
            _keys(v, out)
    return out


#: every key a shipped file of each kind uses (the loader's own vocabulary) + fault parameters
KNOWN_KEYS = {k: sorted(_keys(doc, set()) | ({"kind", "start_s", "duration_s", "motor", "loss", "latency_s",
                                                "rate_scale", "node", "prob", "direction", "shape"}
                                               if k == "faults" else set()), key=str)
              for k, doc in SHIPPED.items()}

leaf = st.one_of(
    st.none(), st.booleans(), st.integers(), st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([int("9" * 400), -(2 ** 63), 2 ** 64, 1e308, -1e308, 1e-300, NAN, INF, -INF, "", "inf", "nan",
                     "1_0", "\uff11", "0x10", "motor_loss", "wind_gust", "node_kill", "snap", "jerk", "step", "up",
                     "2.0", "5"]),
    st.text(max_size=8))
yaml_keys = lambda kind: st.one_of(st.sampled_from(KNOWN_KEYS[kind]), st.text(max_size=6),  # noqa: E731
                                   st.integers(-3, 3), st.booleans(), st.none(), st.floats(allow_nan=False))
#: any YAML-representable value (keys include non-strings: YAML allows `1: x`, `null: y`, `true: z`)
def yaml_values(kind):
    return st.recursive(leaf, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                     st.dictionaries(yaml_keys(kind), inner, max_size=4)),
                        max_leaves=16)


def _paths(node, path=()):
    yield path
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, path + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, path + (i,))


def _at(doc, path):
    for k in path:
        doc = doc[k]
    return doc


@st.composite
def mutated_document(draw, kind):
    """The shipped file with 1..4 edits anywhere: a subtree replaced by any value, a key or
    list item dropped, an unknown / non-string key added, a list emptied or extended."""
    import copy

    doc = copy.deepcopy(SHIPPED[kind])
    for _ in range(draw(st.integers(1, 4), label="edits")):
        paths = list(_paths(doc))
        path = draw(st.sampled_from(paths), label="path")
        op = draw(st.sampled_from(["replace", "replace", "drop", "add", "extend"]), label="op")
        if not path:
            if op == "replace" and draw(st.booleans()):
                doc = draw(yaml_values(kind), label="root")
                if not isinstance(doc, dict):
                    return doc
            continue
        parent = _at(doc, path[:-1])
        if op == "replace":
            parent[path[-1]] = draw(yaml_values(kind), label="value")
        elif op == "drop":
            del parent[path[-1]]
        elif op == "add" and isinstance(parent, dict):
            parent[draw(yaml_keys(kind), label="key")] = draw(yaml_values(kind), label="value")
        elif op == "extend" and isinstance(parent, list):
            parent.append(draw(st.one_of(st.just(copy.deepcopy(parent[-1])) if parent else st.none(),
                                         yaml_values(kind)), label="item"))
        if not isinstance(doc, dict):
            return doc
    return doc


def _floats_of(obj, name="", seen=None):
    """(field, value) of every float reachable in a loader's result."""
    seen = set() if seen is None else seen
    if id(obj) in seen or obj is None or isinstance(obj, (bool, str, bytes, Path)):
        return
    seen.add(id(obj))
    if isinstance(obj, (float, np.floating)):
        yield name, float(obj)
    elif isinstance(obj, np.ndarray):
        if obj.dtype.kind == "f":
            yield from ((name, float(x)) for x in obj.ravel())
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            yield from _floats_of(getattr(obj, f.name), f.name, seen)
    elif isinstance(obj, dict):
        for k, v in obj.items():
            yield from _floats_of(v, str(k), seen)
    elif isinstance(obj, (list, tuple, set, frozenset)):
        for v in obj:
            yield from _floats_of(v, name, seen)
    elif hasattr(obj, "__dict__") and type(obj).__module__.startswith("morpho"):
        for k, v in vars(obj).items():
            yield from _floats_of(v, k, seen)


#: fields whose +inf is the loader's own 'unbounded' (a fault without a duration lasts to the end)
UNBOUNDED = {"duration_s", "end_s", "duration"}


def _write(tmp_path, kind, doc) -> Path:
    target = tmp_path / f"{kind}.yaml"
    try:
        text = yaml.safe_dump(doc, sort_keys=False, allow_unicode=True, width=4096)
    except yaml.YAMLError:
        assume(False)
    target.write_text(text, encoding="utf-8")
    return target


def _result_or_one_config_error(kind, path):
    _, load = LOADERS[kind]
    try:
        result = load(path)
    except ConfigError as exc:
        text = str(exc)
        assert exc.file == str(path) and text.startswith(f"{path}: field '"), text
        assert exc.field and "\n" not in text.strip(), text
        return None
    bad = [(n, x) for n, x in _floats_of(result) if math.isnan(x) or (math.isinf(x) and n not in UNBOUNDED)]
    assert not bad, f"{kind}: the loader accepted non-finite values {bad[:3]}"
    return result


#: examples per loader: the mission loader plans a trajectory per example (~0.3 s), the rest are cheap
EXAMPLES = {"mission": 10, "vehicle": 20, "world": 20, "faults": 30, "campaign": 25}


def _mutated(kind):
    @_settings(EXAMPLES[kind])
    @given(data=st.data())
    def run(path, data):
        _result_or_one_config_error(kind, _write(path, kind, data.draw(mutated_document(kind), label="document")))
    return run


def _free(kind):
    @_settings(max(10, EXAMPLES[kind] // 2))
    @given(data=st.data())
    def run(path, data):
        doc = data.draw(st.dictionaries(yaml_keys(kind), yaml_values(kind), min_size=1, max_size=6), label="document")
        _result_or_one_config_error(kind, _write(path, kind, doc))
    return run


@pytest.mark.parametrize("kind", sorted(LOADERS))
def test_loader_of_a_mutated_file_gives_a_valid_object_or_one_config_error(tmp_path, kind):
    _mutated(kind)(tmp_path)


@pytest.mark.parametrize("kind", sorted(LOADERS))
def test_loader_of_a_free_mapping_over_its_keys_gives_a_valid_object_or_one_config_error(tmp_path, kind):
    _free(kind)(tmp_path)


@pytest.mark.parametrize("kind", sorted(LOADERS))
def test_the_shipped_files_are_valid_objects(kind):
    """The starting points of the mutations load as they are (the property is not vacuous)."""
    src, _ = LOADERS[kind]
    assert _result_or_one_config_error(kind, src) is not None



# ----- a mission the loader accepts is a trajectory with finite samples (issue 26 item 3 of "What was found")

t_gap = st.one_of(st.sampled_from([0.02, 0.0200001, 0.05, 1e-3, 1e-300, 5e-324]), st.floats(0.02, 30.0))
mission_waypoint = st.fixed_dictionaries(
    {"pos": st.lists(st.one_of(st.floats(-5.0, 5.0), st.sampled_from([0.0, -1.0, 999.0, -999.0, 1e-300])),
                     min_size=3, max_size=3)},
    optional={"yaw": st.one_of(st.floats(-100.0, 100.0), st.sampled_from([99.9, -99.9])),
              "alpha": st.floats(0.0, math.pi / 2), "stop": st.booleans()})


@_settings(8)
@given(wps=st.lists(st.tuples(mission_waypoint, st.one_of(st.none(), t_gap)), min_size=2, max_size=4),
       order=st.sampled_from(["snap", "jerk"]), speed=st.one_of(st.none(), st.floats(0.05, 3.0)))
def test_a_mission_the_loader_accepts_solves_to_finite_samples_or_a_config_error(tmp_path, wps, order, speed):
    from morpho_trajectory.feasibility import sample_times
    from morpho_trajectory.fold import FoldError
    from morpho_trajectory.trajectory import solve_mission

    t = 0.0
    waypoints = []
    for i, (w, gap) in enumerate(wps):
        w = dict(w)
        if i == 0:
            w["t"] = 0.0
        elif gap is not None and all("t" in x for x in waypoints):
            t += gap
            w["t"] = t
        waypoints.append(w)
    doc = {"order": order, "waypoints": waypoints, **({"speed": speed} if speed is not None else {})}
    path = _write(tmp_path, "mission", doc)
    mission = _result_or_one_config_error("mission", path)
    if mission is None:
        return
    try:
        traj = solve_mission(mission, V)
    except (ConfigError, FoldError) as exc:
        assert "\n" not in str(exc).strip(), str(exc)
        return
    ts = sample_times(traj)
    assert _all_finite(traj.duration_s) and traj.duration_s > 0.0
    samples = traj.sample_many(ts)
    bad = [k for k, v in samples.items() if isinstance(v, np.ndarray) and v.dtype.kind == "f" and not np.all(np.isfinite(v))]
    assert not bad, f"the trajectory of an accepted mission has non-finite {bad}: {doc}"
