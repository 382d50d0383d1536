"""Micro-benchmark of the per-message converters (``convert``) and edge conversions (``frames``).

Prints microseconds per call, the best of
``--repeat`` timeit runs of ``--number`` calls each, for the inputs the nodes pass (numpy
arrays; messages as the ``*_to_msg`` of the same module builds them).

    .venv/bin/python bench/bench_convert.py [--against DIR:PACKAGE] [--json out.json] [--quick]

``--against DIR:NAME`` also measures another copy of the package (e.g. the code before a
change, copied to DIR/NAME), interleaved with this one in the same process, and prints the
two side by side. Nothing is asserted.
"""
from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import sys
import tempfile
import timeit

import numpy as np

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="bench_convert_"))
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)


def cases(c, f):
    """(name, zero-argument callable) for every converter of the real-time path."""
    from geometry_msgs.msg import PoseStamped, Transform, Twist, WrenchStamped
    from nav_msgs.msg import Odometry
    from scipy.spatial.transform import Rotation
    from sensor_msgs.msg import Imu, JointState
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

    q = Rotation.from_euler("ZYX", [0.7, 0.1, -0.2]).as_quat()
    R = Rotation.from_quat(q).as_matrix()
    pos, vel, acc = np.array([1.0, 2.0, -1.2]), np.array([0.5, -0.3, 0.1]), np.array([0.0, 0.2, 0.0])
    omega, accel, torque = np.array([0.01, 0.02, 0.3]), np.array([0.1, -0.2, -9.7]), np.array([0.1, -0.2, 0.01])
    t = 12.345678
    od = c.OdometryData(t, pos, q, vel, omega, 1e-4, 1e-2)
    tsp = c.TrajectorySetpoint(t, pos, vel, acc, -2.5, 0.1)
    asp = c.AttitudeSetpoint(t, R, np.array([0.5, 0.0, -9.8]))
    m_imu = c.imu_to_msg(t, q, omega, accel)
    m_wrench = c.wrench_to_msg(t, 17.6, torque)
    m_odom = c.odometry_to_msg(od)
    m_pose = c.pose_to_msg(t, pos, q, "world")
    m_att = c.attitude_setpoint_to_msg(asp)
    m_traj = c.trajectory_setpoint_to_msg(tsp)
    m_fold = c.fold_to_msg(t, 0.8, 0.2)
    p_enu, q_enu = f.position_from_ned(pos, "enu"), f.quat_from_ned_frd(q, "enu")
    return [
        ("imu_to_msg", lambda: c.imu_to_msg(t, q, omega, accel)),
        ("imu_from_msg", lambda: c.imu_from_msg(m_imu)),
        ("wrench_to_msg", lambda: c.wrench_to_msg(t, 17.6, torque)),
        ("wrench_from_msg", lambda: c.wrench_from_msg(m_wrench)),
        ("odometry_to_msg", lambda: c.odometry_to_msg(od)),
        ("odometry_from_msg", lambda: c.odometry_from_msg(m_odom)),
        ("pose_to_msg", lambda: c.pose_to_msg(t, pos, q, "world")),
        ("pose_from_msg", lambda: c.pose_from_msg(m_pose)),
        ("attitude_setpoint_to_msg", lambda: c.attitude_setpoint_to_msg(asp)),
        ("attitude_setpoint_from_msg", lambda: c.attitude_setpoint_from_msg(m_att)),
        ("trajectory_setpoint_to_msg", lambda: c.trajectory_setpoint_to_msg(tsp)),
        ("trajectory_setpoint_from_msg", lambda: c.trajectory_setpoint_from_msg(m_traj)),
        ("fold_to_msg", lambda: c.fold_to_msg(t, 0.8, 0.2)),
        ("fold_from_msg", lambda: c.fold_from_msg(m_fold)),
        ("sec_to_stamp", lambda: c.sec_to_stamp(t)),
        ("frames.position_to_ned enu", lambda: f.position_to_ned(p_enu, "enu")),
        ("frames.position_from_ned enu", lambda: f.position_from_ned(pos, "enu")),
        ("frames.quat_to_ned_frd enu", lambda: f.quat_to_ned_frd(q_enu, "enu")),
        ("frames.quat_from_ned_frd enu", lambda: f.quat_from_ned_frd(q, "enu")),
        ("frames.quat_to_ned_frd ned", lambda: f.quat_to_ned_frd(q, "ned")),
        ("frames.quat_to_ned_frd yup", lambda: f.quat_to_ned_frd(q, "yup")),
        # the floor of the *_to_msg: rosidl's generated constructors alone (the same code for
        # both sides of a comparison, so also a check that the load hit both alike)
        ("(rosidl) Imu()", Imu),
        ("(rosidl) Odometry()", Odometry),
        ("(rosidl) PoseStamped()", PoseStamped),
        ("(rosidl) WrenchStamped()", WrenchStamped),
        ("(rosidl) JointState()", JointState),
        ("(rosidl) setpoint msg + 2 Twist()", lambda: (MultiDOFJointTrajectory(), MultiDOFJointTrajectoryPoint(),
                                                    Transform(), Twist(), Twist())),
    ]


def _load(spec: str):
    """'PACKAGE' or 'DIR:PACKAGE' -> (label, convert module, frames module)."""
    path, _, package = spec.rpartition(":")
    if path:
        sys.path.insert(0, path)
    try:
        return spec, importlib.import_module(f"{package}.convert"), importlib.import_module(f"{package}.frames")
    finally:
        if path:
            sys.path.remove(path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--package", default="morpho_msgs_py", help="'PACKAGE' or 'DIR:PACKAGE' to measure")
    ap.add_argument("--against", help="'DIR:PACKAGE', e.g. a copy of the code before a change: measured "
                                      "in the same process, its runs interleaved with --package's, so "
                                      "a change of the machine's load hits both alike")
    ap.add_argument("--number", type=int, default=3000)
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--json", help="write {name: microseconds} of --package here")
    ap.add_argument("--quick", action="store_true", help="100 calls x 3 repeats (a smoke run)")
    args = ap.parse_args()
    if args.quick:
        args.number, args.repeat = 100, 3
    subjects = [_load(args.package)] + ([_load(args.against)] if args.against else [])
    all_cases = [dict(cases(c, f)) for _, c, f in subjects]
    res = {}
    if args.against:
        print(f"{'converter':32s} {'before':>9s} {'after':>9s}   (us per call, best of {args.repeat} x {args.number}; "
              f"before = {args.against}, after = {args.package})")
    for name in all_cases[0]:
        fns = [cs[name] for cs in all_cases]
        best = [math.inf] * len(fns)
        for fn in fns:
            fn()
        for _ in range(args.repeat):
            for k, fn in enumerate(fns):
                best[k] = min(best[k], timeit.timeit(fn, number=args.number) / args.number * 1e6)
        res[name] = best[0]
        if args.against:
            print(f"{name:32s} {best[1]:9.2f} {best[0]:9.2f}   x{best[1] / best[0]:.1f}")
        else:
            print(f"{name:32s} {best[0]:9.2f} us")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=1)


if __name__ == "__main__":
    main()
